"""The dense verification samples where the motion changes fastest, and what the robot is sent is
the collocation's motion (issue 23): sample times, the search around the largest ratios, the time
law inside segments, rest ends, and long taught paths that used to fail next to a rest end."""

import numpy as np
import pytest

from drake_topt import JointPath, Robot, plan
from drake_topt.time_law import (SUBDIVIDE_Z, collocation_motion, quintic_hermite,
                                 segment_durations)
from drake_topt.verification import motion_at, sample_times


def test_sample_times_hold_the_controller_rate_and_grade_toward_both_ends():
    t_grid = np.array([0.0, 0.1, 0.2, 0.2004, 0.2008, 0.3, 0.4])  # two short inner segments
    t = sample_times(t_grid, per_segment=4, control_period=1e-3)
    assert np.all(np.diff(t) >= 0) and np.all(np.isin(t_grid, t))
    assert np.max(np.diff(t)) <= 1e-3 + 1e-15  # no two samples further apart than the period
    for k in range(1, 13):  # T_seg 2^-k from each end
        assert np.min(np.abs(t - 0.1 * 2.0**-k)) < 1e-15
        assert np.min(np.abs(t - (0.4 - 0.1 * 2.0**-k))) < 1e-15
    # where the segments' own samples are denser than the period, no period samples are added
    inner = t[(t > 0.2) & (t < 0.2008)]
    assert inner.size == 2 * 4 - 1


def test_collocation_motion_is_the_solution_of_its_equation():
    from scipy.integrate import solve_ivp

    for a0, c0, kappa in [(0.7, 0.0, 5.0), (0.3, 0.2, -40.0), (-0.5, 0.3, 12.0), (1.0, 0.1, 1e-9)]:
        tau = np.linspace(0.0, 0.2, 7)
        ref = solve_ivp(lambda t, y: [y[1], a0 + kappa * y[0]], (0, 0.2), [0.0, c0],
                        t_eval=tau, rtol=1e-12, atol=1e-14).y
        sigma, sd, sdd = collocation_motion(a0, c0, kappa, tau)
        np.testing.assert_allclose(sigma, ref[0], atol=1e-12)
        np.testing.assert_allclose(sd, ref[1], atol=1e-11)
        np.testing.assert_allclose(sdd, a0 + kappa * ref[0], atol=1e-11)


def test_the_collocation_motion_ends_its_segment_on_the_next_grid_point():
    ds = 0.01
    for a0, c0, a1 in [(0.7, 0.0, 0.75), (0.3, 0.2, -0.1), (2.0, 0.1, 5.0)]:
        s, a = np.array([0.0, ds]), np.array([a0, a1])
        b = np.array([c0**2, c0**2 + ds * (a0 + a1)])
        T = segment_durations(s, a, b)[0]
        sigma, sd, sdd = collocation_motion(a0, c0, (a1 - a0) / ds, T)
        assert sigma == pytest.approx(ds, rel=1e-12)
        assert sd == pytest.approx(np.sqrt(b[1]), rel=1e-10)
        assert sdd == pytest.approx(a1, rel=1e-10)


@pytest.mark.parametrize("a0, c0, kappa", [(1.0, 0.5, 40.0), (1.0, 0.5, -40.0), (-2.0, 1.0, 30.0),
                                           (0.0, 1.0, 25.0), (3.0, 0.05, -400.0)])
def test_one_quintic_follows_the_collocation_up_to_the_subdivision_threshold(a0, c0, kappa):
    # The time law keeps one quintic per segment while z = |kappa| dt^2 <= SUBDIVIDE_Z: there the
    # quintic through the exact ends follows the closed-form motion's s'' to about z^2 / 2000.
    dt = np.sqrt(SUBDIVIDE_Z / abs(kappa))
    ends = collocation_motion(a0, c0, kappa, np.array([0.0, dt]))
    u = quintic_hermite(np.array([0.0, dt]), *ends)
    tau = np.linspace(0.0, dt, 401)
    exact = collocation_motion(a0, c0, kappa, tau)[2]
    sdd = np.asarray(u.MakeDerivative(2).vector_values(tau))[0]
    assert np.max(np.abs(sdd - exact)) <= 1e-3 * SUBDIVIDE_Z**2 * np.max(np.abs(exact))


def test_the_check_finds_a_speed_peak_next_to_a_rest_end_between_the_regular_samples():
    # tests/independent.py's Finger-Edu, random problem 13006 (N = 1175, a rest end): the speed of
    # one joint peaks at 1.0001 of its limit 0.1 ms after a grid point, between two samples of
    # the 1 kHz stream and per-segment grid (0.99999, 0.99981) whose parabola promises a rise of
    # 5e-6 only. The sub-pieces of the time law (z > SUBDIVIDE_Z) are sampled there; with
    # SUBDIVIDE_Z = 1e-2 instead of 1e-3 the check reported 1.00001.
    from independent import arm_catalog
    from random_problems import random_problem

    found = {a.name: a for a in arm_catalog()}.get("finger_edu")
    if found is None:
        pytest.skip("example-robot-data is not installed")
    robot = found.robot()
    problem = random_problem(robot, 13006)
    result = plan(robot, problem.path, **problem.keywords)
    fam = next(f for f in result.constraints if f.name == "velocity")
    t = np.linspace(0.0, result.traversal_time, 100001)
    t = np.union1d(t, np.linspace(result.traversal_time - 0.02, result.traversal_time, 100001))
    brute = float(np.max(fam.ratios(motion_at(robot, result.trajectory, result.time_scaling,
                                                problem.path, t))))
    assert brute > 1.00005  # the peak this test is about
    assert result.verification.checks["velocity"].max_ratio >= brute - 2e-6


def _s_ddot_error(result):
    """max |s''(t) - a(s(t))| over the motion, a(s) the collocation's linear s'' (1/s^2)."""
    u = result.time_scaling
    t = np.linspace(0.0, result.traversal_time, 20001)
    s = np.asarray(u.vector_values(t))[0]
    sdd = np.asarray(u.MakeDerivative(2).vector_values(t))[0]
    return float(np.max(np.abs(sdd - np.interp(s, result.s, result.a)))) / np.max(np.abs(result.a))


def test_the_returned_motion_follows_the_collocation_between_grid_points(m16ib, m16ib_path):
    result = plan(m16ib, m16ib_path, num_points=150)  # rest to rest, coarse: large kappa dt^2
    assert _s_ddot_error(result) < 1e-4


def test_the_reported_ratio_is_the_supremum_near_the_peak(m16ib, m16ib_path):
    result = plan(m16ib, m16ib_path, num_points=120)
    worst = result.verification.checks["torque"]
    k = int(np.clip(np.searchsorted(result.t, worst.t), 1, result.t.size - 1))
    t = np.linspace(result.t[max(k - 2, 0)], result.t[min(k + 1, result.t.size - 1)], 4001)
    m = motion_at(m16ib, result.trajectory, result.time_scaling, m16ib_path, t)
    fam = next(f for f in result.constraints if f.name == "torque")
    brute = float(np.max(fam.ratios(m)))
    assert brute <= worst.max_ratio + 1e-5


def _taught_path(robot, seed):
    lo, hi = robot.position_lower, robot.position_upper
    rng = np.random.default_rng(1000 + seed)
    K = int(rng.integers(40, 61))
    W = 0.5 * (lo + hi) + rng.uniform(-0.25, 0.25, (K, robot.num_joints)) * (hi - lo)
    return JointPath.from_waypoints(W)


@pytest.mark.slow
def test_long_taught_paths_plan_next_to_a_rest_end():
    # 46 waypoints, t_f 21.7 s: "the planned path speed vanishes inside segment [0.9995, 1]"
    # (the solver's residual of (8) put the root of b inside the rest end segment).
    robot = Robot.bundled("puma560")
    result = plan(robot, _taught_path(robot, 3), num_points=2000)
    assert result.verification.passed
    assert result.traversal_time == pytest.approx(21.66, rel=2e-3)


@pytest.mark.slow
def test_no_relaxation_round_where_the_gap_does_not_explain_the_excess():
    # The first solve is 3.5 % over a torque limit between grid points with a relaxation gap of
    # 1e-5: relaxation rounds moved t_f by 1e-6 and the excess not at all.
    robot = Robot.bundled("puma560")
    result = plan(robot, _taught_path(robot, 9), num_points=1000)
    assert not result.repair.first_passed and result.verification.passed
    assert result.repair.relaxation_rounds == 0 and result.repair.tightening_rounds >= 1


def test_a_rest_end_with_zero_path_acceleration_is_timed_as_leaving_rest_smoothly():
    # s'' = 0 at a rest point without a ramp: the collocation's time to leave rest is infinite
    # (b ~ theta^2), and the quadrature returned a finite, made-up duration. It is timed as under
    # the ramp (time_law.REST_END_KAPPA): the end segment takes KAPPA ds / s'(s_1).
    from drake_topt.time_law import REST_END_KAPPA, time_scaling

    N = 41
    s = np.linspace(0.0, 1.0, N)
    a = np.full(N, 2.0)
    a[0] = 0.0
    b = np.concatenate([[0.0], np.cumsum(np.diff(s) * (a[:-1] + a[1:]))])
    t, u = time_scaling(s, a, b, rest_start=True)
    assert t[1] == pytest.approx(REST_END_KAPPA * s[1] / np.sqrt(b[1]))
    assert u.value(t[1])[0, 0] == pytest.approx(s[1])


def test_plan_takes_control_period_as_a_keyword(m16ib, m16ib_path):
    coarse = plan(m16ib, m16ib_path, num_points=60, control_period=0.5)
    fine = plan(m16ib, m16ib_path, num_points=60)
    assert coarse.options["control_period"] == 0.5 and fine.options["control_period"] == 1e-3
    assert fine.verification.num_samples > coarse.verification.num_samples
