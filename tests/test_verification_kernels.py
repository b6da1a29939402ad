"""The dense verification's evaluation of the returned motion (issue 27): the compiled loops that
evaluate the path h(u), the time scaling u(t) and the chain rule from their coefficients give
bitwise what Drake's evaluation of each derivative trajectory and the chain rule in numpy gave,
so the verification samples the same times and measures the same ratios as before."""

import numpy as np
import pytest

from drake_topt import JointPath, plan
from drake_topt.verification import (MotionEvaluator, _bisect, _insert_rows, _kernels,
                                     _Polynomials, sample_motion)

pytestmark = pytest.mark.skipif(_kernels() is None, reason="numba is not available")


def _drake(traj, x, order):
    d = traj if order == 0 else traj.MakeDerivative(order)
    return np.asarray(d.vector_values(x)).T


def _probe_times(traj, count=2000, seed=0):
    """Random times, every break, both ends and beyond them (clamped by both evaluations)."""
    t0, t1 = traj.start_time(), traj.end_time()
    rng = np.random.default_rng(seed)
    breaks = np.asarray(traj.get_segment_times())
    return np.concatenate([rng.uniform(t0, t1, count), breaks, np.nextafter(breaks[1:], -np.inf),
                           [t0 - 1.0, t1 + 1.0]])


def _paths(m16ib_path):
    Q = m16ib_path.evaluate(np.linspace(0.0, 1.0, 6)).h
    return {"cubic": m16ib_path, "pchip": JointPath.from_waypoints(Q, interpolation="pchip"),
            "line": JointPath.from_waypoints(Q[[0, -1]]),
            "clamped": JointPath.from_waypoints(Q, end_slopes="zero")}


@pytest.fixture(scope="module")
def planned(m16ib, m16ib_path):
    return plan(m16ib, m16ib_path, num_points=300)


def test_polynomial_values_are_drakes_bitwise(m16ib_path, planned):
    faster = planned.time_scaling.Clone()
    faster.ScaleTime(0.9)
    trajectories = [p.trajectory for p in _paths(m16ib_path).values()]
    for traj in trajectories + [planned.time_scaling, faster]:
        values = _Polynomials.of(traj)
        x = _probe_times(traj)
        ours = values(x, 7)  # up to above the degree of the time scaling's quintics
        for order in range(7):
            np.testing.assert_array_equal(ours[order], _drake(traj, x, order))


def test_composed_motion_is_the_chain_rule_on_drakes_values_bitwise(m16ib, m16ib_path, planned):
    ts = planned.time_scaling
    t = _probe_times(ts, 3000, seed=1)
    path = m16ib_path
    u0, u1 = path.parameter_interval
    ev = MotionEvaluator(planned.trajectory, ts, path)
    q, v, vdot, jerk, s, sign = ev(t)
    # the chain rule as the verification computed it before (numpy on Drake's values)
    u = _drake(ts, t, 0)[:, 0]
    du1, du2, du3 = (_drake(ts, t, k) for k in (1, 2, 3))
    uc = np.clip(u, u0, u1)
    h0, h1, h2, h3 = (_drake(path.trajectory, uc, k) for k in range(4))
    np.testing.assert_array_equal(q, h0)
    np.testing.assert_array_equal(v, h1 * du1)
    np.testing.assert_array_equal(vdot, h2 * du1**2 + h1 * du2)
    np.testing.assert_array_equal(jerk, h3 * du1**3 + 3.0 * h2 * du1 * du2 + h1 * du3)
    np.testing.assert_array_equal(s, (u - u0) / (u1 - u0))
    np.testing.assert_array_equal(sign, np.sign(h1))
    # and the torque of the motion is the one of those values
    from drake_topt.path_dynamics import inverse_dynamics

    m = ev.motion(m16ib, t)
    np.testing.assert_array_equal(m.tau, inverse_dynamics(m16ib, h0, h1 * du1, vdot,
                                                          friction=True, coulomb_sign=sign))


def test_reversal_brackets_are_the_numpy_bisection_bitwise(m16ib_path, planned):
    ts, path = planned.time_scaling, m16ib_path
    u0, u1 = path.parameter_interval
    ev = MotionEvaluator(planned.trajectory, ts, path)
    t = np.linspace(0.0, planned.traversal_time, 400)
    sign = ev(t)[5]
    k, joint = np.nonzero(sign[:-1] * sign[1:] < 0)
    assert k.size > 0
    side = sign[k, joint]
    lo, hi = ev.reversal_brackets(t[k], t[k + 1], joint, side)

    def before(mid):
        um = np.clip(_drake(ts, mid, 0)[:, 0], u0, u1)
        return np.sign(_drake(path.trajectory, um, 1)[np.arange(k.size), joint]) == side

    ref_lo, ref_hi = _bisect(before, t[k], t[k + 1])
    np.testing.assert_array_equal(lo, ref_lo)
    np.testing.assert_array_equal(hi, ref_hi)


def test_insert_rows_is_numpys_insert():
    """Into a new stack (no room) and in place (room after the K samples): numpy's insert."""
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(6, 50, 4)), rng.normal(size=(6, 7, 4))
    for at in (np.array([0, 0, 3, 3, 20, 50, 50]), np.array([5, 6, 7, 8, 9, 10, 11]),
               np.zeros(7, int), np.full(7, 50), np.array([49, 49, 49, 50, 50, 50, 50])):
        expected = np.insert(a, at, b, axis=1)
        copied = _insert_rows(a, 50, b, at)
        assert copied is not a and copied.shape[1] >= 57
        np.testing.assert_array_equal(copied[:, :57], expected)
        room = np.full((6, 60, 4), np.nan)
        room[:, :50] = a
        moved = _insert_rows(room, 50, b, at)
        assert moved is room
        np.testing.assert_array_equal(moved[:, :57], expected)
        assert np.isnan(moved[:, 57:]).all()  # nothing written past the samples


def test_samples_of_other_trajectories_come_from_drake(m16ib, m16ib_path, planned):
    from pydrake.math import BsplineBasis
    from pydrake.trajectories import BsplineTrajectory

    Q = m16ib_path.evaluate(np.linspace(0.0, 1.0, 8)).h
    path = JointPath(BsplineTrajectory(BsplineBasis(4, 8), [row.reshape(-1, 1) for row in Q]))
    result = plan(m16ib, path, num_points=200)
    motion = sample_motion(m16ib, result.trajectory, result.time_scaling, path, result.t,
                           control_period=1e-3, families=result.constraints)
    traj = result.trajectory
    for k, values in enumerate((motion.q, motion.v, motion.vdot, motion.jerk)):
        own = _drake(traj, motion.t, k)
        np.testing.assert_allclose(values, own, rtol=1e-9, atol=1e-9 * np.abs(own).max())
    assert result.verification.passed


def test_motion_at_takes_read_only_times_and_values_serve_two_motions(m16ib, m16ib_path, planned):
    from drake_topt.verification import motion_at

    t = np.linspace(0.0, planned.traversal_time, 64)
    frozen = t.copy()
    frozen.setflags(write=False)
    a = motion_at(m16ib, planned.trajectory, planned.time_scaling, m16ib_path, frozen)
    b = motion_at(m16ib, planned.trajectory, planned.time_scaling, m16ib_path, t)
    np.testing.assert_array_equal(a.tau, b.tau)
    ev = MotionEvaluator(planned.trajectory, planned.time_scaling, m16ib_path)
    values = ev(t)
    first, second = ev.motion(m16ib, t, values), ev.motion(m16ib, t, values)
    np.testing.assert_array_equal(first.tau, b.tau)
    np.testing.assert_array_equal(second.tau, b.tau)
