"""Hard joint jerk limits (JerkLimits, plan(jerk_limits=...)): every returned plan's q''' within
the limit by checks that do not use the verification's samples (the returned trajectory's own
third derivative on a uniform grid, and the third differences of the 1 kHz stream), rest ends
joined with q'' = 0, the rounds' traversal time against a finer grid, and bad input."""

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from drake_topt import CartesianPath, JerkLimits, JointPath, Robot, plan
from drake_topt.constraints.jerk_limits import rest_quintic_factors
from drake_topt.time_law import REST_END_KAPPA

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from random_problems import random_problem  # noqa: E402

TOL = 1e-3


def independent_jerk_ratio(result, jerk, num=20_000):
    """max |q'''| / limit of the returned trajectory on ``num`` uniform times (its own third
    derivative, not the verification's samples), and of the 1 kHz stream's third differences."""
    t = np.linspace(0.0, result.traversal_time, num)
    third = np.asarray(result.trajectory.MakeDerivative(3).vector_values(t)).T
    dense = float(np.max(np.abs(third) / jerk))
    period = 1e-3
    times = np.arange(0.0, result.traversal_time, period)
    q = np.asarray(result.trajectory.vector_values(times)).T
    fd = float(np.max(np.abs(np.diff(q, n=3, axis=0)) / period**3 / jerk))
    return dense, fd


def _default(name):
    robot = Robot.bundled(name)
    cart, seed = CartesianPath.default_for(name)
    path, _ = cart.to_joint_path(robot, q_seed=seed)
    return robot, path


@pytest.fixture(scope="module")
def m16ib_case():
    robot, path = _default("m16ib")
    pure = plan(robot, path, num_points=300)
    jerk = 0.3 * np.asarray(pure.verification.figures["peak_jerk_per_joint"])
    return robot, path, pure, jerk


def test_the_rest_quintic_factors_are_those_of_the_time_law():
    # the quintic from (0, 0, 0) to (1, K, K^2) over tau in [0, 1]: its third derivative is
    # 6 c3 + 24 c4 tau + 60 c5 tau^2, largest at tau = 1 for K = 3.5: 44.25 / K^3
    F, G, H = rest_quintic_factors(REST_END_KAPPA)
    assert F == pytest.approx(44.25 / 3.5**3, rel=1e-8)
    assert G > 0 and H == pytest.approx(1.0, rel=1e-6)  # s'^3 peaks at the end: (K / K)^3


def test_a_jerk_limited_plan_holds_its_limit_and_joins_rest(m16ib_case):
    robot, path, pure, jerk = m16ib_case
    result = plan(robot, path, num_points=300, jerk_limits=jerk)
    v = result.verification
    assert v.passed and v.max_jerk_ratio <= 1 + TOL and "jerk_limit" in v.checks
    dense, fd = independent_jerk_ratio(result, jerk)
    assert dense <= 1 + TOL and fd <= 1 + TOL
    assert pure.traversal_time < result.traversal_time < 1.1 * pure.traversal_time
    np.testing.assert_allclose(v.start_acceleration, 0.0, atol=1e-9)  # q'' = 0 at rest
    np.testing.assert_allclose(v.end_acceleration, 0.0, atol=1e-9)
    assert 1 <= result.rounds <= 4
    stream = result.verify_stream(0.001)
    assert stream.passed and stream.finite_differences["jerk_limit_fd3"].max_ratio <= 1 + TOL
    # without the limit the same plan's jerk is over it (the limit binds)
    assert independent_jerk_ratio(pure, jerk)[0] > 2.0


def test_the_traversal_time_is_within_one_percent_of_a_finer_grid(m16ib_case):
    robot, path, _, jerk = m16ib_case
    coarse = plan(robot, path, num_points=600, jerk_limits=jerk).traversal_time
    fine = plan(robot, path, num_points=2400, jerk_limits=jerk).traversal_time
    assert abs(coarse - fine) <= 1e-2 * fine


@pytest.mark.parametrize("name", ["m16ib", "puma560"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_paths_hold_their_jerk_limits(name, seed):
    robot = Robot.bundled(name)
    rng = np.random.default_rng(100 + seed)
    problem = random_problem(robot, seed, max_points=500)
    keywords = {k: v for k, v in problem.keywords.items()
                if k not in ("torque_rate_limits",)}
    jerk = rng.uniform(200.0, 3000.0, robot.num_joints)
    try:
        result = plan(robot, problem.path, jerk_limits=jerk, **keywords)
    except Exception as error:  # an infeasible draw is fine; anything else is not
        from drake_topt import InfeasiblePathError

        assert isinstance(error, InfeasiblePathError), repr(error)
        return
    assert result.verification.passed
    dense, fd = independent_jerk_ratio(result, jerk)
    assert dense <= 1 + TOL and fd <= 1 + TOL, (dense, fd)


def test_moving_ends_and_the_paper_smooth_plan_combine():
    from drake_topt import PAPER_SMOOTH

    robot, path = _default("m16ib")
    jerk = np.full(6, 3000.0)
    moving = plan(robot, path, num_points=300, jerk_limits=jerk, s_dot_start=0.5, s_dot_end=0.5)
    assert moving.verification.passed and independent_jerk_ratio(moving, jerk)[0] <= 1 + TOL
    smooth = plan(robot, path, num_points=300, jerk_limits=jerk, **PAPER_SMOOTH)
    assert smooth.verification.passed and smooth.verification.max_acceleration_ratio <= 1 + TOL
    assert independent_jerk_ratio(smooth, jerk)[0] <= 1 + TOL


@pytest.mark.slow
def test_a_published_arm_holds_its_jerk_limits():
    from independent import arm_catalog, spline_problem

    arm = next(a for a in arm_catalog() if a.name == "ur5")
    if arm.file is None:
        pytest.skip("example-robot-data is not installed")
    robot = arm.robot()
    path, keywords, _ = spline_problem(robot, 3, max_points=400)
    jerk = np.full(robot.num_joints, 400.0)
    result = plan(robot, path, jerk_limits=jerk, **keywords)
    assert result.verification.passed
    assert max(independent_jerk_ratio(result, jerk)) <= 1 + TOL


@pytest.mark.parametrize("value, match", [
    (-1.0, r"jerk_limits\[0\].*must be finite and > 0"),
    (np.inf, r"jerk_limits\[0\].*must be finite and > 0"),
    (0.0, r"jerk_limits\[0\].*must be finite and > 0"),
    ([1.0, 2.0], r"jerk_limits must have one entry per joint"),
    ("fast", r"jerk_limits must be an array"),
])
def test_bad_jerk_limits_are_one_line_errors(value, match):
    robot = Robot.bundled("m16ib")
    path = JointPath.from_waypoints(np.array([[0.0] * 6, [0.5] * 6, [0.2] * 6]))
    with pytest.raises(ValueError, match=match) as error:
        plan(robot, path, num_points=100, jerk_limits=value)
    assert "\n" not in str(error.value)
    with pytest.raises(ValueError, match="jerk_limits"):
        JerkLimits(robot, value)


def test_a_c1_path_is_refused_with_jerk_limits():
    robot = Robot.bundled("m16ib")
    Q = np.array([[0.0] * 6, [0.5] * 6, [0.2] * 6, [0.4] * 6])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path = JointPath.from_waypoints(Q, interpolation="pchip")
    with pytest.raises(ValueError, match="C2 path"):
        plan(robot, path, num_points=100, jerk_limits=1000.0)


def test_problem_files_and_the_cli_take_jerk_limits(tmp_path, capsys):
    import json

    from drake_topt.cli import main

    problem = tmp_path / "p.yaml"
    problem.write_text("jerk_limits: [1500, 1500, 1500, 800, 800, 800]\n"
                       "options: {num_points: 200}\n")
    assert main(["plan", str(problem), "--out", str(tmp_path / "a"), "--no-toppra"]) == 0
    data = json.loads((tmp_path / "a" / "result.json").read_text())
    assert data["verification"]["max_jerk_ratio"] <= 1 + TOL
    assert main(["plan", "--jerk-limits", "1200", "--num-points", "200", "--out",
                 str(tmp_path / "b"), "--no-toppra"]) == 0
    data = json.loads((tmp_path / "b" / "result.json").read_text())
    assert data["options"]["constraints"]["jerk_limit"]["jerk_rad_per_s3"] == [1200.0] * 6
    assert main(["plan", "--jerk-limits", "-1", "--out", str(tmp_path / "c")]) == 2
    assert "jerk_limits[0] (joint 'joint_1') must be finite and > 0" in capsys.readouterr().err


@pytest.mark.slow
def test_plan_many_takes_jerk_limits_as_serial_plan():
    pytest.importorskip("distributed")
    from drake_topt.batch import PlanTask, plan_many

    robot, path = _default("puma560")
    jerk = np.full(6, 800.0)
    serial = plan(robot, path, num_points=200, jerk_limits=jerk)
    outcome, = plan_many("puma560", tasks=[PlanTask(path, {"jerk_limits": jerk})],
                         num_points=200, workers=1)
    assert outcome.status == "ok"
    assert outcome.result.traversal_time == pytest.approx(serial.traversal_time, rel=1e-12)
