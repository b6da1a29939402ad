"""The command line on problem files (Drake YAML into dataclasses)."""

import json

import pytest

from drake_topt.cli import main


PROBLEM = """
robot: m16ib
waypoints:
  - [-0.6, 0.1, -0.2, 0.3, -0.7, 0.2]
  - [0.2, 0.4, 0.0, 0.5, -0.9, 0.8]
  - [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]
options:
  num_points: 150
"""

#: Options whose first solve breaks the limits between grid points (velocity by 6 %).
COARSE = "num_points: 12\n  midpoint_rows: false"


def test_plan_from_a_problem_file(tmp_path):
    problem = tmp_path / "problem.yaml"
    problem.write_text(PROBLEM)
    out = tmp_path / "out"
    code = main(["plan", str(problem), "--out", str(out)])
    data = json.loads((out / "result.json").read_text())
    assert data["num_points"] == 150 + data["repair"]["points_added"]
    assert data["traversal_time_s"] > 0 and data["repair"]["passed"]
    assert code == (0 if data["verification"]["passed"] else 3)
    assert abs(data["toppra"]["relative_time_difference"]) < 0.02
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t [s],q_joint_1 [rad]")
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


# ---------------------------------------------------------------------------- problem files
def test_print_example_sets_every_field_and_loads(tmp_path, capsys):
    import dataclasses

    from drake_topt.problem_file import PlanProblem, load_problem
    from drake_topt.options import PlanOptions

    assert main(["plan", "--print-example"]) == 0
    text = capsys.readouterr().out
    for field in dataclasses.fields(PlanProblem):
        assert f"\n{field.name}:" in "\n" + text, field.name
    for field in dataclasses.fields(PlanOptions):
        assert f"\n  {field.name}:" in text, field.name
    problem_file = tmp_path / "example.yaml"
    problem_file.write_text(text)
    problem = load_problem(problem_file)
    assert problem.jerk_weight == 0.02 and problem.cartesian_speed_limit == 2.0
    assert problem.options.num_points == 1200


def test_problem_file_round_trip_of_every_option(tmp_path):
    """Every field set to a non-default value survives dump -> file -> load, and the loaded
    problem plans exactly like the Python call with the same keywords."""
    import dataclasses

    from pydrake.common.yaml import yaml_dump_typed

    from drake_topt import Robot, plan
    from drake_topt.problem_file import PlanProblem, load_problem, load_robot_and_path
    from drake_topt.constraints import PowerRamp
    from drake_topt.options import PlanOptions

    robot = Robot.bundled("m16ib")
    problem = PlanProblem(
        robot="puma560", waypoints=[[0.0, 0.3, -2.8, 0.1, -0.8, 0.0], [0.4, 0.5, -2.9, 0.3, -0.9, 0.4],
                                    [0.8, 0.4, -2.7, 0.5, -0.7, 0.6]],
        end_slopes="zero", ik_samples=120, s_dot_start=0.0, s_dot_end=0.0,
        torque_lower=[-90.0, -150.0, -80.0, -20.0, -18.0, -20.0],
        torque_upper=[95.0, 160.0, 85.0, 21.0, 19.0, 21.0],
        velocity_limits=[3.0, 3.0, 3.0, 5.0, 5.0, 5.0],
        acceleration_limits=[30.0, 30.0, 30.0, 15.0, 15.0, 15.0],
        acceleration_ramp=PowerRamp(0.05, 0.95, 0.5), jerk_weight=0.01,
        cartesian_speed_limit=1.5, cartesian_frame="tool0",
        motor_torque_limits=[1.2, 1.2, 1.2, 0.6, 0.6, 0.6], torque_rate_limits=None,
        options=PlanOptions(num_points=80, midpoint_rows=True, friction=True, objective="segment",
                            alpha=0.02, s_ddot_regularization=2e-4, solver="clarabel",
                            fallback=False, max_rounds=4, verify_samples=3,
                            verify_tolerance=2e-3),
        toppra_check=False)
    path = tmp_path / "problem.yaml"
    path.write_text(yaml_dump_typed(problem))
    loaded = load_problem(path)
    assert dataclasses.asdict(loaded) == dataclasses.asdict(problem)
    robot, joint_path, _ = load_robot_and_path(loaded)
    from_file = plan(robot, joint_path, **loaded.plan_keywords())
    direct = plan(robot, joint_path, s_dot_start=0.0, s_dot_end=0.0, num_points=80, alpha=0.02,
                  s_ddot_regularization=2e-4, fallback=False, max_rounds=4, verify_samples=3,
                  verify_tolerance=2e-3, torque_lower=problem.torque_lower,
                  torque_upper=problem.torque_upper, velocity_limits=problem.velocity_limits,
                  acceleration_limits=problem.acceleration_limits,
                  acceleration_ramp=PowerRamp(0.05, 0.95, 0.5), jerk_weight=0.01,
                  cartesian_speed_limit=1.5, cartesian_frame="tool0",
                  motor_torque_limits=problem.motor_torque_limits)
    assert from_file.traversal_time == direct.traversal_time
    assert set(from_file.verification.checks) == {"torque", "motor_torque", "velocity",
                                                  "cartesian_speed", "acceleration"}
    assert from_file.options == direct.options


# ---------------------------------------------------------------------------- CLI errors
def _one_error_line(capsys):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err
    errors = [ln for ln in lines if ln.startswith("drake-topt: error: ")]
    assert len(errors) == 1, err
    return errors[0]


def test_cli_errors_are_one_line(tmp_path, capsys):
    problem = tmp_path / "bad.yaml"
    problem.write_text("robot: m16ib\nwaypoints: [[0, 1]\n")
    assert main(["plan", str(problem), "--out", str(tmp_path / "o")]) == 2
    line = _one_error_line(capsys)
    assert "bad.yaml" in line and "line 2" in line and "malformed YAML" in line

    problem.write_text("robot: m16ib\njerk_weight: [1, 2]\n")
    assert main(["plan", str(problem), "--out", str(tmp_path / "o")]) == 2
    line = _one_error_line(capsys)
    assert "bad.yaml" in line and "jerk_weight" in line

    problem.write_text("robot: m16ib\nnum_points: 100\n")
    assert main(["plan", str(problem), "--out", str(tmp_path / "o")]) == 2
    assert "go under 'options:'" in _one_error_line(capsys)

    problem.write_text("robot: m16ib\noptions: {num_points: 2}\n")
    assert main(["plan", str(problem), "--out", str(tmp_path / "o")]) == 2
    assert "num_points" in _one_error_line(capsys)

    a_file = tmp_path / "taken"
    a_file.write_text("x")
    assert main(["plan", "--out", str(a_file), "--no-toppra"]) == 2
    assert "is an existing file" in _one_error_line(capsys)

    # a bad drive is refused before planning (no "planning" step is printed)
    assert main(["simulate", "--servo-rate", "-5", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "servo_rate" in err and "planning" not in err and "Traceback" not in err
    assert len([ln for ln in err.splitlines() if ln.startswith("drake-topt: error: ")]) == 1

    # a bad grid for the study is refused before its inverse kinematics
    assert main(["paper", "--num-points", "2", "--out", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert "num_points" in err and "inverse kinematics" not in err and "Traceback" not in err

    for command in ("plan", "simulate", "paper"):
        assert main([command, "--robot", "ur5", "--out", str(tmp_path / "o")]) == 2
        line = _one_error_line(capsys)
        assert "ur5" in line and "m16ib" in line and "puma560" in line


def test_cli_warnings_are_one_line(tmp_path, capsys):
    problem = tmp_path / "coarse.yaml"
    # The paper's single solve (repair off, rows at the grid points only): a coarse grid leaves
    # the velocity above its limits between grid points, and the plan comes back with the warning.
    problem.write_text(PROBLEM.replace("num_points: 150", COARSE + "\n  repair: false"))
    code = main(["plan", str(problem), "--out", str(tmp_path / "o"), "--no-toppra"])
    err = capsys.readouterr().err
    assert code == 3
    warned = [ln for ln in err.splitlines() if "PlanVerificationWarning" in ln or "exceeds" in ln]
    assert warned and all(ln.startswith("drake-topt: warning: ") for ln in warned), err
    assert "verification = " not in err  # no source line echoed


def test_an_unrepaired_plan_is_one_error_line_and_written_for_inspection(tmp_path, capsys):
    problem = tmp_path / "coarse.yaml"
    problem.write_text(PROBLEM.replace("num_points: 150", COARSE + "\n  max_repair_rounds: 0"))
    out = tmp_path / "o"
    assert main(["plan", str(problem), "--out", str(out), "--no-toppra"]) == 3
    err = capsys.readouterr().err
    assert "repair: NOT verified after 0 relaxation" in err
    errors = [ln for ln in err.splitlines() if ln.startswith("drake-topt: error: ")]
    assert len(errors) == 1 and "breaks the" in errors[0] and "Traceback" not in err
    data = json.loads((out / "result.json").read_text())
    assert "breaks the" in data["error"] and not data["verification"]["passed"]
    assert data["repair"]["enabled"] and not data["repair"]["passed"]


def test_plan_prints_the_repair_line(tmp_path, capsys):
    problem = tmp_path / "coarse.yaml"
    problem.write_text(PROBLEM.replace("num_points: 150", COARSE))
    assert main(["plan", str(problem), "--out", str(tmp_path / "o"), "--no-toppra"]) == 0
    err = capsys.readouterr().err
    assert "repair: verified after" in err and "rounds" in err


def test_plan_prints_the_toppra_line(tmp_path, capsys):
    problem = tmp_path / "problem.yaml"
    problem.write_text(PROBLEM)
    main(["plan", str(problem), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert "Drake Toppra (rigid model, same grid, torque, velocity)" in err


# ---------------------------------------------------------------------------- the stream
def test_plan_writes_the_stream_at_its_period_and_exports(tmp_path, capsys):
    import numpy as np
    import yaml

    problem = tmp_path / "problem.yaml"
    problem.write_text(PROBLEM)
    out = tmp_path / "o"
    elsewhere = tmp_path / "elsewhere" / "traj.npz"
    code = main(["plan", str(problem), "--out", str(out), "--no-toppra", "--period", "0.004",
                 "--export", "traj.yaml", "--export", "sub/traj.json", "--export", str(elsewhere)])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "StreamCheck(passed at 0.004 s" in err
    data = json.loads((out / "result.json").read_text())
    check = data["stream_check"]
    assert check["passed"] and check["period_s"] == 0.004 and check["rest_end"]
    assert set(check["finite_differences"]) == {"velocity_fd"}
    assert check["checks"]["torque"]["max_ratio"] <= 1.0 + 1e-3
    trajectory = yaml.safe_load((out / "traj.yaml").read_text())  # relative: in --out
    ns = [p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"]
          for p in trajectory["points"]]
    assert ns == [4_000_000 * k for k in range(len(ns))] and len(ns) == check["num_samples"]
    assert json.loads((out / "sub" / "traj.json").read_text()) == trajectory
    with np.load(elsewhere) as npz:  # absolute: where it says
        assert npz["t_ns"].tolist() == ns
    table = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 0], np.array(ns) / 1e9, rtol=1e-9)  # the same stream


def test_plan_checks_the_stream_arguments_in_one_line(tmp_path, capsys):
    problem = tmp_path / "problem.yaml"
    problem.write_text(PROBLEM)
    out = str(tmp_path / "o")
    # Refused before planning (no planning step printed).
    assert main(["plan", str(problem), "--out", out, "--export", "traj.txt"]) == 2
    err = capsys.readouterr().err
    assert "planning" not in err and "Traceback" not in err
    errors = [ln for ln in err.splitlines() if ln.startswith("drake-topt: error: ")]
    assert len(errors) == 1 and ".csv, .npz, .json, .yaml" in errors[0]
    for period in ("0", "-1", "inf"):
        assert main(["plan", str(problem), "--out", out, "--period", period]) == 2
        assert "--period must be a finite number of seconds > 0" in _one_error_line(capsys)
    assert main(["plan", str(problem), "--out", out, "--period", "0.0003333333"]) == 2
    assert "whole number of nanoseconds" in _one_error_line(capsys)
    # After planning: longer than the motion.
    assert main(["plan", str(problem), "--out", out, "--no-toppra", "--period", "30"]) == 2
    assert "longer than the plan's traversal time" in _one_error_line(capsys)


def test_a_refused_stream_is_one_error_line(tmp_path, capsys):
    problem = tmp_path / "coarse.yaml"
    problem.write_text(PROBLEM.replace("num_points: 150", COARSE + "\n  repair: false"))
    out = tmp_path / "o"
    assert main(["plan", str(problem), "--out", str(out), "--no-toppra",
                 "--export", "traj.yaml"]) == 3
    line = _one_error_line(capsys)
    assert "period = 0.001 s is refused" in line and "finite-difference velocity" in line
    data = json.loads((out / "result.json").read_text())
    assert not data["stream_check"]["passed"]
    assert data["stream_check"]["finite_differences"]["velocity_fd"]["max_ratio"] > 1.03
    assert not (out / "traj.yaml").exists() and not (out / "trajectory.csv").exists()


def test_problem_files_of_the_wrong_form_give_one_line_errors(tmp_path):
    from drake_topt.problem_file import load_problem

    cases = {"acceleration_ramp: [0.1, 0.9]\n": "wrong type or form",
             "robot: 5\n": "robot must be a bundled model's name",
             "ik_samples: 3\n": "ik_samples must be >= 4",
             "num_points: 100\n": "go under 'options:'"}
    for text, match in cases.items():
        f = tmp_path / "p.yaml"
        f.write_text(text)
        with pytest.raises(ValueError, match=match):
            load_problem(f)
    f.write_text("acceleration_ramp: !LinearRamp {s_lo: 0.1, s_hi: 0.9}\nnum_points: 100\n")
    with pytest.raises(ValueError, match="go under 'options:'"):  # with a tagged value too
        load_problem(f)
    f.write_text("options: {num_points: true}\n")
    with pytest.raises(ValueError, match="num_points") as info:
        load_problem(f)
    assert "go under" not in str(info.value)  # it is under options: already


# ---------------------------------------------------------------------------- duplicated keys
@pytest.mark.parametrize("text, key, lines", [
    ("robot: m16ib\njerk_weight: 0.0\ns_dot_end: 0.0\njerk_weight: 0.02\n", "jerk_weight", (2, 4)),
    ("options:\n  num_points: 100\n  friction: false\n  num_points: 300\n", "num_points", (2, 4)),
    ("robot:\n  model: arm.urdf\n  package_map: {pkg: a, pkg: b}\n", "pkg", (3, 3)),
    ("acceleration_ramp: !LinearRamp\n  s_lo: 0.02\n  s_lo: 0.98\n", "s_lo", (2, 3)),
    ("waypoints: [[0, 1], [1, 2]]\noptions: {solver: scs}\nwaypoints: [[0, 1], [2, 3]]\n",
     "waypoints", (1, 3)),
])
def test_a_problem_file_with_a_key_given_twice_is_refused(tmp_path, text, key, lines):
    """At any level (top, options, a robot mapping's package_map, a tagged ramp), naming the key
    and its two lines: the last value used to win silently."""
    from drake_topt.problem_file import load_problem

    f = tmp_path / "problem.yaml"
    f.write_text(text)
    where = f"lines {lines[0]} and {lines[1]}" if lines[0] != lines[1] else f"line {lines[0]}"
    with pytest.raises(ValueError) as info:
        load_problem(f)
    assert str(info.value).startswith(f"problem file {f}: key '{key}' is given twice (")
    assert where in str(info.value) and "\n" not in str(info.value)


def test_the_cli_refuses_a_key_given_twice_in_one_line(tmp_path, capsys):
    assert main(["plan", "--print-example"]) == 0
    lines = capsys.readouterr().out.splitlines()
    first = next(i for i, ln in enumerate(lines) if ln.startswith("  num_points:")) + 1
    last = next(i for i, ln in enumerate(lines) if ln.startswith("  local_repair:")) + 1
    lines.insert(last, "  num_points: 300")  # after the last field of options:, line last + 1
    problem = tmp_path / "dup.yaml"
    problem.write_text("\n".join(lines) + "\n")
    assert main(["plan", str(problem), "--out", str(tmp_path / "o"), "--no-toppra"]) == 2
    line = _one_error_line(capsys)
    assert line == (f"drake-topt: error: problem file {problem}: key 'num_points' is given twice "
                    f"(lines {first} and {last + 1})")
    assert not (tmp_path / "o").exists()


def test_merged_mappings_may_override_keys(tmp_path):
    """YAML merge keys (``<<: *anchor``) are not duplicates: a mapping overrides what it merges;
    only each mapping's own keys must be unique."""
    from drake_topt.problem_file import DuplicateKeyError, check_unique_keys, load_problem

    f = tmp_path / "p.yaml"
    f.write_text("_coarse: &coarse {num_points: 50, friction: false}\n"
                 "options:\n  <<: *coarse\n  num_points: 80\n")
    assert load_problem(f).options.num_points == 80
    check_unique_keys("_a: &a {x: 1}\n_b: &b {<<: *a, x: 2}\nc: {<<: *b, x: 3}\n")
    with pytest.raises(DuplicateKeyError, match=r"key 'q' is given twice \(both on line 1\)"):
        check_unique_keys("<<: {q: 1, q: 2}\n")  # the merged mapping's own keys
    with pytest.raises(DuplicateKeyError) as info:
        check_unique_keys("x:\n  - {p: 1}\n  - p: 1\n    r: 0\n    p: 2\n")  # in a sequence
    assert (info.value.key, info.value.lines) == ("p", (3, 5))
