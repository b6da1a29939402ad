"""The command line on problem files (Drake YAML into dataclasses)."""

import json

from drake_topt.cli import main


PROBLEM = """
robot: m16ib
waypoints:
  - [-0.6, 0.1, -0.2, 0.3, -0.7, 0.2]
  - [0.2, 0.4, 0.0, 0.5, -0.9, 0.8]
  - [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]
num_points: 150
"""


def test_plan_from_a_problem_file(tmp_path):
    problem = tmp_path / "problem.yaml"
    problem.write_text(PROBLEM)
    out = tmp_path / "out"
    code = main(["plan", str(problem), "--out", str(out)])
    data = json.loads((out / "result.json").read_text())
    assert data["num_points"] == 150 and data["traversal_time"] > 0
    assert code == (0 if data["verification"]["passed"] else 3)
    assert abs(data["toppra"]["relative_time_difference"]) < 0.02
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t,q_joint_1")
    for name in ("torques.png", "speed.png", "joint_motion.png"):
        assert (out / name).stat().st_size > 5000


def test_bad_problem_files_exit_with_a_message(tmp_path, capsys):
    problem = tmp_path / "problem.yaml"
    problem.write_text("robot: m16ib\nnum_pointz: 10\n")
    assert main(["plan", str(problem), "--out", str(tmp_path), "--no-toppra"]) == 2
    assert "num_pointz" in capsys.readouterr().err
    problem.write_text(PROBLEM.replace("num_points: 150", "num_points: 2"))
    assert main(["plan", str(problem), "--out", str(tmp_path), "--no-toppra"]) == 2
    assert "num_points" in capsys.readouterr().err
    assert main(["plan", str(tmp_path / "missing.yaml"), "--out", str(tmp_path)]) == 2
