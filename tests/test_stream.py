"""The setpoint stream (drake_topt.stream): times, ends, torques, finite differences, refusal."""

import json
import math
import warnings

import numpy as np
import pytest

from conftest import one_joint_urdf
from drake_topt import JointPath, PlanOptions, Robot, plan
from drake_topt.batched_dynamics import drake_inverse_dynamics
from drake_topt.path_dynamics import static_torque
from drake_topt.planner import PAPER_SMOOTH
from drake_topt.stream import MAX_SAMPLES, StreamCheck

N = 150
#: The README's three waypoints (the refusal case below is the CLI tests' coarse plan).
Q3 = np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2],
               [0.2, 0.4, 0.0, 0.5, -0.9, 0.8],
               [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]])


@pytest.fixture(scope="module")
def rest(m16ib, m16ib_path):
    return plan(m16ib, m16ib_path, num_points=N)


@pytest.fixture(scope="module")
def moving(m16ib, m16ib_path):
    return plan(m16ib, m16ib_path, num_points=N, s_dot_end=0.3)


@pytest.fixture(scope="module")
def smooth(m16ib):
    return plan(m16ib, JointPath.from_waypoints(Q3), num_points=300, **PAPER_SMOOTH)


def _s_of(result, t):
    u0, u1 = result.path.parameter_interval
    return (np.asarray(result.time_scaling.vector_values(t))[0] - u0) / (u1 - u0)


# ---------------------------------------------------------------------------- times and ends
@pytest.mark.parametrize("period", [1e-3, 4e-3, 2e-3, 8e-3])
def test_stream_times_are_exact_multiples_of_the_period(rest, period):
    d = rest.sample(period)
    K = d["t"].size
    ns = round(period * 1e9)
    np.testing.assert_array_equal(d["t_ns"], np.arange(K, dtype=np.int64) * ns)
    np.testing.assert_array_equal(d["t"], d["t_ns"] / 1e9)  # the double nearest to k * period
    np.testing.assert_allclose(d["t"], np.arange(K) * period, rtol=1e-15, atol=0)
    t_f = rest.traversal_time
    # The first multiple at or after t_f (to 1e-6 of a period).
    assert d["t"][-2] < t_f <= d["t"][-1] + 1e-6 * period and d["t"][-1] < t_f + period
    for key in ("q", "qd", "qdd", "tau", "motor_tau"):
        assert d[key].shape == (K, 6) and np.all(np.isfinite(d[key]))


def test_a_rest_end_is_padded_with_a_hold_at_rest(rest, m16ib):
    period = 4e-3
    d = rest.sample(period)
    t_f = rest.traversal_time
    q_f = rest.trajectory.value(t_f)[:, 0]
    assert d["t_ns"][-1] == math.ceil(t_f / period) * 4_000_000
    np.testing.assert_allclose(d["q"][-1], q_f, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(d["qd"][-1], 0.0)
    np.testing.assert_array_equal(d["qdd"][-1], 0.0)
    # The static holding torque: gravity (sgn(0) = 0, no Coulomb term at rest).
    np.testing.assert_allclose(d["tau"][-1], static_torque(m16ib, q_f)[0], rtol=1e-12, atol=1e-9)
    # Before the hold, the returned motion at exactly those times.
    inner = d["t"][:-1]
    np.testing.assert_allclose(d["q"][:-1], rest.trajectory.vector_values(inner).T, atol=1e-12)
    np.testing.assert_allclose(d["qd"][:-1],
                               rest.trajectory.MakeDerivative(1).vector_values(inner).T,
                               atol=1e-9)
    np.testing.assert_allclose(d["qdd"][:-1],
                               rest.trajectory.MakeDerivative(2).vector_values(inner).T,
                               atol=1e-7)
    check = rest.verify_stream(period)
    assert check.rest_end and check.t_end == d["t"][-1] and check.num_samples == d["t"].size


def test_a_moving_end_stops_at_t_f(moving):
    d = moving.sample(1e-3)
    t_f = moving.traversal_time
    assert d["t"][-1] == t_f and d["t"][-2] < t_f and d["t_ns"][-1] == round(t_f * 1e9)
    np.testing.assert_array_equal(d["t_ns"][:-1], np.arange(d["t"].size - 1) * 1_000_000)
    v_f = moving.trajectory.MakeDerivative(1).value(t_f)[:, 0]
    assert np.abs(v_f).max() > 0.01
    np.testing.assert_allclose(d["qd"][-1], v_f, rtol=1e-9, atol=1e-12)
    check = moving.verify_stream(1e-3)
    assert not check.rest_end and check.t_end == t_f


def test_stream_torque_is_the_exact_torque_of_the_motion(rest, m16ib):
    """tau of (1) from Drake's own inverse dynamics, one sample at a time, with the Coulomb
    sign of the direction of motion sgn h'(s) (independent of the batched model)."""
    d = rest.sample(2e-3)
    inner = slice(0, -1)
    q, v, vdot = d["q"][inner], d["qd"][inner], d["qdd"][inner]
    s = _s_of(rest, d["t"][inner])
    sign = np.sign(rest.path.evaluate(np.clip(s, 0.0, 1.0)).dh)
    exact = drake_inverse_dynamics(m16ib.plant, q, v, vdot) + m16ib.coulomb * sign
    scale = np.abs(exact).max(axis=0)
    np.testing.assert_allclose(d["tau"][inner], exact, rtol=0, atol=1e-9 * scale.max())
    np.testing.assert_allclose(d["motor_tau"], d["tau"] / m16ib.gear_ratio, rtol=1e-15)
    # The planned torque tau_d (first-order hold through the grid) agrees to its interpolation.
    planned = rest.torque.vector_values(d["t"][inner]).T
    assert np.abs(planned - d["tau"][inner]).max() < 0.05 * scale.max()


def test_a_robot_without_gears_has_no_motor_torque():
    robot = Robot.from_urdf(one_joint_urdf(gear=1.0))
    assert not robot.has_gears
    result = plan(robot, JointPath.from_waypoints(np.array([[0.0], [1.0], [1.5]])),
                  num_points=100)
    d = result.sample(1e-3)
    assert "motor_tau" not in d and d["q"].shape == (d["t"].size, 1)
    geared = Robot.from_urdf(one_joint_urdf(gear=50.0))
    r = plan(geared, JointPath.from_waypoints(np.array([[0.0], [1.0], [1.5]])), num_points=100)
    g = r.sample(1e-3)
    np.testing.assert_allclose(g["motor_tau"], g["tau"] / 50.0, rtol=1e-15)


# ---------------------------------------------------------------------------- checks
def test_finite_differences_against_a_hand_computation(rest):
    period = 2e-3
    d = rest.sample(period)
    check = rest.verify_stream(period)
    assert isinstance(check, StreamCheck) and check.period == period
    assert check.tolerance == rest.options["verify_tolerance"]
    velocity = next(f for f in rest.constraints if f.name == "velocity")
    fd = np.diff(d["q"], axis=0) / period
    ratio = np.abs(fd) / velocity.upper  # symmetric limits
    k, j = np.unravel_index(np.argmax(ratio), ratio.shape)
    got = check.finite_differences["velocity_fd"]
    assert got.max_ratio == pytest.approx(ratio[k, j], rel=1e-12)
    assert (got.joint, got.t, got.value) == (rest.joint_names[j], d["t"][k],
                                             pytest.approx(fd[k, j], rel=1e-12))
    jerk = np.abs(np.diff(d["qdd"], axis=0)) / period
    assert check.peak_jerk_fd == pytest.approx(jerk.max(), rel=1e-12)
    assert check.peak_jerk_fd_joint == rest.joint_names[np.unravel_index(jerk.argmax(),
                                                                         jerk.shape)[1]]
    # The families measured on the stream's own samples.
    torque = next(f for f in rest.constraints if f.name == "torque")
    assert check.checks["torque"].max_ratio == pytest.approx(
        (np.abs(d["tau"]) / torque.upper).max(), rel=1e-12)  # symmetric limits
    assert check.checks["velocity"].max_ratio == pytest.approx(
        (np.abs(d["qd"]) / velocity.upper).max(), rel=1e-12)
    assert "acceleration_fd" not in check.finite_differences  # no acceleration limits planned
    assert check.passed and check.failures() == []
    json.dumps(check.as_dict())  # JSON-ready


def test_acceleration_differences_take_the_ramp_band(smooth):
    """Under a ramp an interval is held to the larger band of its two samples; the band of one
    sample would refuse the stream of a plan that rides the ramp."""
    period = 1e-3
    d = smooth.sample(period)
    check = smooth.verify_stream(period)
    family = next(f for f in smooth.constraints if f.name == "acceleration")
    s = _s_of(smooth, d["t"])
    s[-1] = 1.0 if check.rest_end else s[-1]
    band = family.dense_limit(s)
    fd = np.diff(d["qd"], axis=0) / period
    ratio = np.abs(fd) / np.maximum(band[:-1], band[1:])
    got = check.finite_differences["acceleration_fd"]
    assert got.max_ratio == pytest.approx(ratio.max(), rel=1e-9)
    assert got.max_ratio <= 1.0 + check.tolerance
    left = (np.abs(fd) / band[:-1]).max()
    assert left > 1.005  # why the single-sample band is not used (the ramp grows 1 % per ms)
    assert check.passed, check


def test_a_velocity_limited_plan_at_a_coarse_period_is_not_refused(m16ib, m16ib_path):
    """A finite difference of exact samples is the mean of the derivative over its interval: a
    coarse period cannot push it above a flat limit that the motion keeps."""
    r = plan(m16ib, m16ib_path, num_points=N, velocity_limits=np.full(6, 1.0))
    dense = r.verification.checks["velocity"].max_ratio
    for period in (0.02, 0.1):
        check = r.verify_stream(period)
        fd = check.finite_differences["velocity_fd"].max_ratio
        assert 0.9 < fd <= dense + 1e-6, (period, fd, dense)
        r.sample(period)  # not refused


def test_a_stream_that_breaks_its_limits_is_refused(m16ib, tmp_path):
    """The coarse single solve of the CLI tests breaks the velocity limit between its grid
    points by 6 %: every stream of it is refused, naming the period, the ratio, joint and time."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bad = plan(m16ib, JointPath.from_waypoints(Q3),
                   options=PlanOptions(num_points=12, midpoint_rows=False, repair=False))
    assert not bad.verification.passed
    for period in (1e-3, 4e-3, 0.05):
        check = bad.verify_stream(period)  # reported, not refused
        fd = check.finite_differences["velocity_fd"]
        assert not check.passed and fd.max_ratio > 1.03
        pattern = (rf"period = {period:g} s is refused: the stream's finite-difference velocity "
                   rf"reaches {fd.max_ratio:.6g} of its limit, above 1 \+ verify_tolerance = "
                   rf"1.001, on joint '{fd.joint}' at t = {fd.t:.6g} s")
        with pytest.raises(ValueError, match=pattern):
            bad.sample(period)
        target = tmp_path / f"refused_{period:g}.yaml"
        with pytest.raises(ValueError, match="is refused"):
            bad.write_trajectory(target, period)
        assert not target.exists()


# ---------------------------------------------------------------------------- arguments
@pytest.mark.parametrize("period, message", [
    (0.0, "period must be a finite number of seconds > 0, got 0.0"),
    (-1e-3, "period must be a finite number"),
    (float("nan"), "period must be a finite number"),
    (float("inf"), "period must be a finite number"),
    (True, "period must be a finite number"),
    ("0.001", "period must be a finite number"),
    (1 / 3000, "not a whole number of nanoseconds"),
    (5.0, "period = 5 s is longer than the plan's traversal time"),
    (2e-9, f"more than {MAX_SAMPLES}"),
])
def test_the_period_is_checked(rest, period, message):
    with pytest.raises(ValueError, match=message):
        rest.sample(period)
    with pytest.raises(ValueError, match=message):
        rest.verify_stream(period)


def test_old_keywords_still_work(rest):
    np.testing.assert_array_equal(rest.sample(dt=4e-3)["q"], rest.sample(4e-3)["q"])
    uniform = rest.sample()  # plots: 4 N uniform samples over [0, t_f], not padded
    assert uniform["t"].size == 4 * rest.num_points
    assert uniform["t"][-1] == rest.traversal_time and "t_ns" not in uniform
    np.testing.assert_allclose(uniform["qdd"],
                               rest.trajectory.MakeDerivative(2).vector_values(uniform["t"]).T,
                               atol=1e-7)
    assert rest.sample(num=50)["t"].size == 50
    with pytest.raises(ValueError, match="not both"):
        rest.sample(1e-3, dt=1e-3)
    with pytest.raises(ValueError, match="not both"):
        rest.sample(1e-3, num=10)
    with pytest.raises(ValueError, match="num must be an integer >= 2"):
        rest.sample(num=1)


def test_a_nan_check_is_a_failure_ranked_first(rest):
    """A NaN check (a NaN sample) fails the stream and comes first in failures() and worst,
    as in the plan's Verification."""
    import dataclasses

    check = rest.verify_stream(1e-3)
    assert check.passed and check.failures() == []
    name, first = next(iter(check.finite_differences.items()))
    broken_check = dataclasses.replace(first, max_ratio=float("nan"))
    broken = dataclasses.replace(check, finite_differences={**check.finite_differences,
                                                            name: broken_check}, passed=False)
    assert broken.worst is broken_check
    assert broken.failures()[0] is broken_check
