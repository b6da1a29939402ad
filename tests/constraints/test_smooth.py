"""Section V and the speed limits: acceleration ramps (13), the total-jerk penalty (14)-(15), joint and
Cartesian speed limits, motor-side torque limits, and the jerk figures of the verification."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from drake_topt import InfeasiblePathError, Robot, plan
from drake_topt.cartesian_path import CartesianPath
from drake_topt.constraints import LinearRamp
from drake_topt.planner import PAPER_SMOOTH
from drake_topt.constraints.cartesian_speed import frame_speed

N = 300
TOL = 1e-3
QDD = np.array(PAPER_SMOOTH["acceleration_limits"])


@pytest.fixture(scope="module")
def robot():
    return Robot.bundled("m16ib")


@pytest.fixture(scope="module")
def path(robot):
    cp, q_seed = CartesianPath.default_for("m16ib")
    path, _ = cp.to_joint_path(robot, q_seed=q_seed)
    return path


@pytest.fixture(scope="module")
def sweep(robot, path):
    out = {}
    for lam in (0.0, 0.005, 0.02, 0.08):
        out[lam] = plan(robot, path, num_points=N, **{**PAPER_SMOOTH, "jerk_weight": lam})
    return out


@pytest.fixture(scope="module")
def pure(robot, path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the bang-bang plan grazes its torque limit at N = 300
        return plan(robot, path, num_points=N)


def test_paper_defaults():
    # The paper's Section V values for its M-16iB (its Table of acceleration limits, the ramp
    # window and lambda), read from models/m16ib/planning.yaml.
    assert PAPER_SMOOTH == {"acceleration_limits": (60.0, 60.0, 60.0, 30.0, 30.0, 30.0),
                            "acceleration_ramp": LinearRamp(0.02, 0.98), "jerk_weight": 0.02}


def test_acceleration_is_zero_at_both_ends(sweep):
    r = sweep[0.02]
    v = r.verification
    # Planned (grid) and returned (trajectory) accelerations at t = 0 and t = t_f.
    np.testing.assert_allclose(r.qdd[[0, -1]], 0.0, atol=1e-6 * QDD.max())
    np.testing.assert_allclose(v.start_acceleration, 0.0, atol=1e-6 * QDD.max())
    np.testing.assert_allclose(v.end_acceleration, 0.0, atol=1e-6 * QDD.max())
    qdd = r.sample(num=2001)["qdd"]
    np.testing.assert_allclose(qdd[[0, -1]], 0.0, atol=1e-6 * QDD.max())
    assert r.solver.iterations < 60


def test_ramp_profile_holds_densely_and_is_active(sweep):
    for lam, r in sweep.items():
        v = r.verification
        assert v.passed, (lam, v)
        # active: within 1.5 % (the inner rows of this coarse grid keep q'' a little below the
        # ramp between the rows, 0.9875 of it at its closest with lambda = 0.08)
        assert 0.985 < v.max_acceleration_ratio <= 1 + TOL, (lam, v.checks["acceleration"])
        assert v.relaxation_gap < 1e-5
    # The jerk and end figures reach result.json.
    d = sweep[0.02].summary()["verification"]
    for key in ("max_acceleration_ratio", "peak_jerk_rad_per_s3", "total_jerk_rad_per_s2",
                "start_acceleration",
                "end_acceleration", "start_jerk", "end_jerk", "jerk_penalty"):
        assert key in d


def test_flat_acceleration_limits(robot, path):
    r = plan(robot, path, num_points=N, acceleration_limits=QDD, acceleration_ramp=None)
    v = r.verification
    assert 0.99 < v.max_acceleration_ratio <= 1 + TOL
    assert np.abs(r.qdd).max() > 0.99 * QDD.min()
    assert np.abs(r.qdd[0]).max() > 1.0  # no ramp: the start is not forced to zero acceleration


def test_jerk_weight_trades_time_for_smoothness(sweep):
    lams = sorted(sweep)
    times = [sweep[lam].traversal_time for lam in lams]
    jerks = [sweep[lam].verification.total_jerk for lam in lams]
    penalty = [sweep[lam].verification.jerk_penalty for lam in lams]
    assert all(t1 > t0 for t0, t1 in zip(times, times[1:])), times
    assert all(j1 < j0 for j0, j1 in zip(jerks, jerks[1:])), jerks
    assert all(p1 < p0 for p0, p1 in zip(penalty, penalty[1:])), penalty
    assert sweep[0.08].verification.peak_jerk < sweep[0.0].verification.peak_jerk


@pytest.mark.parametrize("ramp", ["paper", None])
def test_jerk_penalty_in_the_objective_is_lambda_times_the_total_variation(robot, path, monkeypatch,
                                                                            ramp):
    """The program's optimal cost is its time estimate plus the s'' regularization plus exactly
    lambda times the normalized total variation of the returned grid accelerations (computed here
    from q''): the one-sided slacks and the end accelerations' cost term carry the paper's
    penalty (15). Without the ramp the end accelerations are not zero, so that term counts."""
    import drake_topt.stages as stages

    seen = {}
    solve = stages.solve

    def spy(problem, data, tp, **kw):
        out = solve(problem, data, tp, **kw)
        seen["tp"], seen["result"] = tp, out[0]
        return out

    monkeypatch.setattr(stages, "solve", spy)
    lam = 0.02
    kw = {**PAPER_SMOOTH, "jerk_weight": lam}
    if ramp is None:
        kw["acceleration_ramp"] = None
    r = plan(robot, path, num_points=N, **kw)
    if ramp is None:
        assert np.abs(r.qdd[[0, -1]] / QDD).max() > 0.1  # the ends' term is not zero
    tp, result = seen["tp"], seen["result"]
    x = result.GetSolution
    time_estimate = float(np.dot(tp.grid.ds, x(tp.variables(tp.objective_block))))
    a = x(tp.a)
    regularization = tp.s_ddot_weight * float(np.sum(tp.grid.ds * np.diff(a) ** 2))
    independent = lam * float(np.sum(np.abs(np.diff(r.qdd, axis=0)) / QDD))
    assert independent > 1e-2 * time_estimate  # the penalty matters in this plan
    assert result.get_optimal_cost() == pytest.approx(time_estimate + regularization + independent,
                                                      rel=1e-6)
    assert r.verification.jerk_penalty == pytest.approx(independent / lam, rel=1e-9)


def test_velocity_limits_hold_between_grid_points_and_are_active(robot, path, pure):
    v_max = 0.6 * np.abs(pure.qd).max(axis=0)
    r = plan(robot, path, num_points=N, velocity_limits=v_max, **PAPER_SMOOTH)
    check = r.verification.checks["velocity"]
    assert 0.99 < check.max_ratio <= 1 + TOL, check
    assert r.verification.passed
    assert r.options["constraints"]["velocity"]["upper_rad_per_s"] == pytest.approx(v_max.tolist())


def test_model_velocity_limits_are_the_default(robot, path, pure):
    assert "velocity" in pure.verification.checks
    assert pure.verification.checks["velocity"].max_ratio <= 1 + TOL
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        off = plan(robot, path, num_points=N, velocity_limits=None)
    assert set(off.verification.checks) == {"torque"}
    assert "velocity" not in off.options["constraints"]
    # The bundled model's speed limits bind on the default path: switching them off is faster.
    assert off.traversal_time < pure.traversal_time


def test_cartesian_speed_limit_holds_densely_and_is_active(robot, path, pure):
    motion = pure.sample(num=4 * N)
    peak = frame_speed(robot, robot.tool_frame, motion["q"], motion["qd"]).max()
    limit = 0.5 * peak
    r = plan(robot, path, num_points=N, cartesian_speed_limit=limit)
    check = r.verification.checks["cartesian_speed"]
    assert 0.99 < check.max_ratio <= 1 + TOL, check
    assert check.joint == robot.tool_frame
    # An independent check on a finer, uniform time grid.
    motion = r.sample(num=8 * N)
    speed = frame_speed(robot, robot.tool_frame, motion["q"], motion["qd"])
    assert speed.max() <= limit * (1 + TOL)


def test_motor_torque_limits(robot, path):
    u_max = 0.7 * robot.motor_torque_upper
    r = plan(robot, path, num_points=N, motor_torque_limits=u_max)
    check = r.verification.checks["motor_torque"]
    assert 0.99 < check.max_ratio <= 1 + TOL, check
    motor = np.abs(r.tau / robot.gear_ratio).max(axis=0)
    assert np.all(motor <= u_max * (1 + TOL))
    # The URDF's motor-side image of its (link-side) effort limits is the torque band itself:
    # a "model" motor limit would add nothing, so only explicit limits are accepted.
    with pytest.raises(ValueError, match="motor_torque_limits"):
        plan(robot, path, num_points=N, motor_torque_limits="model")


def test_boundary_speed_and_speed_limits(robot, path):
    with pytest.raises(InfeasiblePathError, match="velocity limits"):
        plan(robot, path, num_points=50, s_dot_start=100.0)
    with pytest.raises(InfeasiblePathError, match="h''"):
        plan(robot, path, num_points=50, s_dot_start=0.1, **PAPER_SMOOTH)


@pytest.mark.parametrize("kwargs, match", [
    ({"jerk_weight": -0.01, "acceleration_limits": QDD}, "jerk_weight"),
    ({"jerk_weight": float("nan"), "acceleration_limits": QDD}, "jerk_weight"),
    ({"jerk_weight": 0.02}, "needs acceleration_limits"),
    ({"acceleration_limits": QDD, "acceleration_ramp": (0.5, 0.5)}, "0 < s_lo < s_hi < 1"),
    ({"acceleration_limits": QDD, "acceleration_ramp": (0.6, 0.4)}, "0 < s_lo < s_hi < 1"),
    ({"acceleration_limits": QDD, "acceleration_ramp": (0.0, 0.9)}, "0 < s_lo < s_hi < 1"),
    ({"acceleration_limits": QDD, "acceleration_ramp": (0.1, 1.0)}, "0 < s_lo < s_hi < 1"),
    ({"acceleration_limits": QDD, "acceleration_ramp": (0.1,)}, "pair"),
    ({"acceleration_ramp": (0.1, 0.9)}, "acceleration_limits"),
    ({"acceleration_limits": QDD[:5]}, "one entry per joint"),
    ({"acceleration_limits": -QDD}, "> 0"),
    ({"acceleration_limits": np.zeros(6)}, "> 0"),
    ({"velocity_limits": "urdf"}, "velocity_limits"),
    ({"velocity_limits": np.ones(3)}, "one entry per joint"),
    ({"velocity_limits": -np.ones(6)}, "> 0"),
    ({"cartesian_speed_limit": -1.0}, "cartesian_speed_limit"),
    ({"cartesian_speed_limit": 1.0, "cartesian_frame": "no_such_frame"}, "cartesian_frame"),
    ({"cartesian_frame": "tool0"}, "cartesian_speed_limit is None"),
    ({"motor_torque_limits": "motor"}, "motor_torque_limits"),
    ({"motor_torque_limits": np.ones(7)}, "one entry per joint"),
    ({"motor_torque_limits": np.array([1, 1, 1, 1, 1, -1.0])}, "> 0"),
])
def test_bad_arguments_raise_value_error(robot, path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        plan(robot, path, num_points=20, **kwargs)


def test_b_next_to_a_rest_end_follows_the_collocation():
    """collocate_near_rest replaces b, where it is below REST_B_FRACTION of its maximum next to a
    rest end, by the integral of (8) from that end (closed form: b = K s^2 from a = K s, the
    linear ramp's exit from rest), scaled to meet the solver's b at the first point it keeps; it
    leaves b alone from there on and at ends not at rest."""
    import types

    from drake_topt.time_law import REST_B_FRACTION, collocate_near_rest

    s = np.linspace(0.0, 1.0, 201)
    K = 3.0
    # a = K s, b = K s^2 from the start; a = -K (1 - s), b = K (1 - s)^2 into the end: (8) holds
    # exactly for them (b' = 2a and b quadratic) on both halves.
    a = np.where(s <= 0.5, K * s, -K * (1.0 - s))
    b_exact = np.where(s <= 0.5, K * s**2, K * (1.0 - s) ** 2)
    rng = np.random.default_rng(0)
    noisy = b_exact + 1e-7 * rng.standard_normal(s.size)  # the solver's absolute tolerance
    noisy[[0, -1]] = 0.0
    small = REST_B_FRACTION * noisy.max()
    first = int(np.argmax(noisy[1:] >= small)) + 1  # first point kept from the start
    last = s.size - 2 - int(np.argmax(noisy[-2::-1] >= small))  # ... from the end
    for rest_start, rest_end in ((True, True), (True, False)):
        tp = types.SimpleNamespace(grid=types.SimpleNamespace(s=s), rest_start=rest_start,
                                   rest_end=rest_end)
        b = noisy.copy()
        collocate_near_rest(tp, a, b)
        # from the start: the integral, plus the offset at the first kept point spread from the
        # second point on (the first segment keeps (8) exactly)
        # (in proportion to the growth of b from the first inner point)
        w = (b_exact[1:first] - b_exact[1]) / (b_exact[first] - b_exact[1])
        expect = b_exact[1:first] + (noisy[first] - b_exact[first]) * w
        np.testing.assert_allclose(b[1:first], expect, rtol=1e-12, atol=1e-18)
        assert b[1] == pytest.approx(b_exact[1], rel=1e-12)
        assert np.array_equal(b[first:last + 1], noisy[first:last + 1])  # untouched further in
        end = np.arange(last + 1, s.size - 1)
        if rest_end:
            w = (b_exact[end] - b_exact[-2]) / (b_exact[last] - b_exact[-2])
            expect = b_exact[end] + (noisy[last] - b_exact[last]) * w
            np.testing.assert_allclose(b[end], expect, rtol=1e-12, atol=1e-18)
        else:
            assert np.array_equal(b[end], noisy[end])


@pytest.mark.slow
def test_smooth_plan_on_a_fine_grid_keeps_its_ramp_next_to_rest(robot, path):
    """At N = 4800 the linear ramp's b next to the rest ends is O(1e-5): the returned trajectory
    keeps the ramp there (sampled 400 times per segment) and the first solve passes the dense check
    (it exceeded the ramp by 0.3 % and needed a repair solve while b came from the solver)."""
    from drake_topt.options import PlanOptions

    n = 4800
    r = plan(robot, path, num_points=n, options=PlanOptions(repair=False), **PAPER_SMOOTH)
    assert r.verification.passed, r.verification
    fam = next(f for f in r.constraints if f.name == "acceleration")
    qdd = r.trajectory.MakeDerivative(2)
    worst = 0.0
    for j in [*range(1, 8), *range(n - 9, n - 2)]:
        t = np.linspace(r.t[j], r.t[j + 1], 400)
        u0, u1 = path.parameter_interval
        s = (np.array([r.time_scaling.value(x)[0, 0] for x in t]) - u0) / (u1 - u0)
        worst = max(worst, float(np.max(np.abs(qdd.vector_values(t).T) / fam.dense_limit(s))))
    assert worst < 1.0 + r.verification.tolerance, worst
