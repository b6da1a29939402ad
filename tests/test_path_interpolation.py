"""JointPath.from_waypoints(..., interpolation=...): the shape-preserving pchip interpolant (C1,
no overshoot between waypoints) beside the C2 cubic spline, and the position-limit message for a
spline that swings past a limit between waypoints inside it."""

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from drake_topt import JointPath, Robot, plan


@pytest.fixture(scope="module")
def m16ib():
    return Robot.bundled("m16ib")


@pytest.fixture(scope="module")
def puma560():
    return Robot.bundled("puma560")


def _random_s(rng, K, lo=-1.0, hi=2.0):
    """K increasing values from lo to hi, no two closer than a tenth of the mean step."""
    steps = rng.uniform(0.1, 1.0, K - 1)
    return lo + (hi - lo) * np.concatenate([[0.0], np.cumsum(steps)]) / steps.sum()


def _dense_bounds_hold(path, Q, *, tol=1e-12):
    """Whether every joint, sampled densely, stays between its values at the two waypoints
    around each sample."""
    ws = path.waypoint_s
    s = np.unique(np.concatenate([np.linspace(0.0, 1.0, 20001), ws]))
    h = path.evaluate(s).h
    seg = np.clip(np.searchsorted(ws, s, side="right") - 1, 0, ws.size - 2)
    lo = np.minimum(Q[seg], Q[seg + 1]) - tol * (1.0 + np.abs(Q).max())
    hi = np.maximum(Q[seg], Q[seg + 1]) + tol * (1.0 + np.abs(Q).max())
    return bool(np.all((h >= lo) & (h <= hi)))


@pytest.mark.parametrize("K", [2, 3, 4, 7, 15])
def test_pchip_equals_scipy_pchip_values_and_first_derivative(K):
    rng = np.random.default_rng(K)
    s = _random_s(rng, K)
    Q = rng.normal(size=(K, 6))
    if K > 3:
        Q[2, 1] = Q[1, 1]          # a flat piece
        Q[3, 2] = Q[2, 2] + 0.0    # and another
    path = JointPath.from_waypoints(Q, s=s, interpolation="pchip")
    ref = PchipInterpolator(s, Q, axis=0)
    x = np.concatenate([rng.uniform(0.0, 1.0, 500), [0.0, 1.0], path.waypoint_s])
    u = s[0] + x * (s[-1] - s[0])
    got = path.evaluate(x)
    scale_h = 1.0 + np.abs(Q).max()
    dref = ref(u, 1) * (s[-1] - s[0])  # d/ds of the path position s in [0, 1]
    assert np.abs(got.h - ref(u)).max() <= 1e-12 * scale_h
    assert np.abs(got.dh - dref).max() <= 1e-12 * (1.0 + np.abs(dref).max())
    # the attributes remember the waypoints
    assert path.interpolation == "pchip"
    np.testing.assert_array_equal(path.waypoints, Q)
    np.testing.assert_allclose(path.waypoint_s, (s - s[0]) / (s[-1] - s[0]), rtol=0, atol=1e-15)
    assert path.waypoint_s[0] == 0.0 and path.waypoint_s[-1] == 1.0
    assert path.end_slopes is None
    np.testing.assert_allclose(path.evaluate(path.waypoint_s).h, Q, rtol=0, atol=1e-12 * scale_h)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("monotone", [True, False])
def test_pchip_does_not_overshoot_between_waypoints(seed, monotone):
    rng = np.random.default_rng(100 + seed)
    K = int(rng.integers(3, 12))
    if monotone:  # each joint monotone, some increasing, some decreasing, with flat pieces
        steps = rng.exponential(1.0, size=(K - 1, 5)) * (rng.uniform(size=(K - 1, 5)) > 0.2)
        Q = np.cumsum(np.vstack([rng.normal(size=(1, 5)), steps]), axis=0) * rng.choice([-1, 1], 5)
    else:
        Q = rng.normal(size=(K, 5)) * rng.uniform(0.1, 3.0, 5)
    s = _random_s(rng, K, 0.0, rng.uniform(0.5, 5.0)) if seed % 2 else None
    pchip = JointPath.from_waypoints(Q, s=s, interpolation="pchip")
    assert _dense_bounds_hold(pchip, Q)
    # stationary ends keep the shape
    assert _dense_bounds_hold(JointPath.from_waypoints(Q, s=s, interpolation="pchip",
                                                       end_slopes="zero"), Q)
    if not monotone and K >= 4:  # the C2 spline through such waypoints does overshoot
        assert not _dense_bounds_hold(JointPath.from_waypoints(Q, s=s), Q)


def test_pchip_is_c1_not_c2_at_its_breaks():
    rng = np.random.default_rng(7)
    Q = rng.normal(size=(6, 6))
    path = JointPath.from_waypoints(Q, interpolation="pchip")
    b = path.waypoint_s[1:-1]
    np.testing.assert_allclose(path.breaks(), b, rtol=0, atol=1e-15)
    delta = 1e-7
    left, right = path.evaluate(b - delta), path.evaluate(b + delta)
    ddh = np.abs(path.evaluate(np.linspace(0, 1, 2001)).ddh).max()
    assert np.abs(left.h - right.h).max() <= 3 * delta * np.abs(path.evaluate(b).dh).max()
    assert np.abs(left.dh - right.dh).max() <= 3 * delta * ddh  # h' continuous
    # h'' jumps: the breaks are curvature breaks, with different sides
    assert path.curvature_breaks().size > 0
    k = np.searchsorted(b, path.curvature_breaks())
    assert np.all(np.abs(path.left_limits(b[k]).ddh - path.evaluate(b[k]).ddh).max(axis=1) > 1e-6)
    # the left limit of h'' is exact (the left piece's value at its end)
    ref = PchipInterpolator(np.asarray(path.waypoint_s), Q, axis=0)
    c, h = ref.c, np.diff(path.waypoint_s)
    exact_left = np.array([6 * c[0, i] * h[i] + 2 * c[1, i] for i in range(b.size)])
    np.testing.assert_allclose(path.left_limits(b).ddh, exact_left, rtol=1e-10,
                               atol=1e-10 * np.abs(exact_left).max())
    # the cubic spline is C2 there
    assert JointPath.from_waypoints(Q).curvature_breaks().size == 0


def test_pchip_on_short_steep_pieces_is_still_accepted_as_c1():
    # a piece 1/1000 of the span with a large step: h'' ~ 1e6 on it; a plain left difference
    # 1e-9 before the break misread its h' as jumping
    s = np.array([0.0, 0.001, 0.5, 1.0])
    Q = np.array([[0.0, 0.0], [1.0, -1.0], [0.0, 0.5], [2.0, 0.0]])
    path = JointPath.from_waypoints(Q, s=s, interpolation="pchip")
    assert path.curvature_breaks().size == 2


def test_pchip_end_slopes_are_honoured():
    Q = np.array([[0.0, 0.0], [1.0, 0.5], [1.5, 2.0], [1.0, 2.5]])
    s = np.array([0.0, 1.0, 2.0, 4.0])
    slopes = np.array([[0.5, 1.0], [-0.2, 0.1]])  # dh/ds in the units of s
    path = JointPath.from_waypoints(Q, s=s, end_slopes=slopes, interpolation="pchip")
    np.testing.assert_allclose(path.evaluate([0.0, 1.0]).dh, slopes * 4.0, atol=1e-12)
    np.testing.assert_allclose(path.end_slopes, slopes * 4.0)
    # interior slopes are pchip's
    ref = PchipInterpolator(s, Q, axis=0)
    np.testing.assert_allclose(path.evaluate(path.waypoint_s[1:-1]).dh, ref(s[1:-1], 1) * 4.0,
                               atol=1e-12)
    zero = JointPath.from_waypoints(Q, s=s, end_slopes="zero", interpolation="pchip")
    assert np.abs(zero.evaluate([0.0, 1.0]).dh).max() < 1e-12
    np.testing.assert_array_equal(zero.end_slopes, np.zeros((2, 2)))


def test_unknown_interpolation_and_trajectory_paths():
    Q = np.array([[0.0, 0.0], [1.0, 0.5], [1.5, 2.0]])
    for bad in ("akima", "PCHIP", None, 3):
        with pytest.raises(ValueError, match=r"interpolation must be one of \['cubic', 'pchip'\]"):
            JointPath.from_waypoints(Q, interpolation=bad)
    cubic = JointPath.from_waypoints(Q)
    assert cubic.interpolation == "cubic" and cubic.waypoints.shape == (3, 2)
    with pytest.raises(ValueError):  # read-only
        cubic.waypoints[0, 0] = 1.0
    from_trajectory = JointPath(cubic.trajectory)
    assert from_trajectory.waypoints is None and from_trajectory.waypoint_s is None
    assert from_trajectory.interpolation is None and from_trajectory.end_slopes is None


_M16IB_Q = np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2],
                     [-0.2, 0.35, 0.0, 0.6, -0.9, 0.6],
                     [0.3, 0.2, -0.3, 0.2, -0.6, 1.0],
                     [0.7, 0.45, 0.1, -0.2, -0.8, 1.2],
                     [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]])
_PUMA_Q = np.array([[-0.5, 0.3, -0.4, 0.2, -0.5, 0.1],
                    [0.0, 0.6, -0.9, 0.6, -0.2, 0.5],
                    [0.4, 0.9, -0.6, 0.1, 0.3, 1.0],
                    [0.8, 0.5, -1.1, -0.3, 0.1, 0.6]])


@pytest.mark.parametrize("name, Q", [("m16ib", _M16IB_Q), ("puma560", _PUMA_Q)])
def test_plan_on_a_pchip_path_verifies(name, Q, m16ib, puma560):
    robot = {"m16ib": m16ib, "puma560": puma560}[name]
    path = JointPath.from_waypoints(Q, interpolation="pchip")
    assert path.curvature_breaks().size > 0
    result = plan(robot, path, num_points=200)
    assert result.verification.passed
    # both sides of every curvature break are on the grid (a zero-length segment there)
    k = np.flatnonzero(np.diff(result.s) == 0.0)
    assert result.s[k] == pytest.approx(path.curvature_breaks())


def test_pchip_path_is_refused_with_torque_rate_limits(m16ib):
    path = JointPath.from_waypoints(_M16IB_Q, interpolation="pchip")
    with pytest.raises(ValueError, match="C2 path"):
        plan(m16ib, path, num_points=50, torque_rate_limits=1e4)


# joint_2 of the m16ib (upper limit 2.7925 rad) rises steeply to two waypoints just below its
# limit and turns down: the C2 spline swings past the limit between waypoints 2 and 3 (to 2.808).
_NEAR_LIMIT_Q = np.array([[-0.6 + 0.3 * k, q2, -0.2 - 0.1 * k, 0.3 + 0.1 * k, -0.7 + 0.1 * k,
                           0.2 + 0.1 * k] for k, q2 in enumerate([0.6, 2.3, 2.78, 2.78, 1.2])])


def test_spline_overshooting_a_limit_between_waypoints_names_them_and_pchip(m16ib):
    Q = _NEAR_LIMIT_Q
    assert np.all((Q >= m16ib.position_lower) & (Q <= m16ib.position_upper))
    cubic = JointPath.from_waypoints(Q)
    ws = cubic.waypoint_s
    s = np.linspace(0.0, 1.0, 20001)
    h = cubic.evaluate(s).h[:, 1]
    worst = s[np.argmax(h)]
    assert h.max() > m16ib.position_upper[1] and ws[2] < worst < ws[3]
    with pytest.raises(ValueError) as info:
        plan(m16ib, cubic, num_points=200)
    message = str(info.value)
    assert "\n" not in message
    assert "position limits of joint 'joint_2'" in message
    assert "between waypoints 2 and 3" in message
    assert f"s in [{ws[2]:.4g}, {ws[3]:.4g}]" in message
    assert "although the waypoints are inside" in message
    assert 'interpolation="pchip"' in message
    # the same waypoints, pchip: no overshoot, a verified plan
    pchip = JointPath.from_waypoints(Q, interpolation="pchip")
    assert pchip.evaluate(s).h[:, 1].max() <= Q[:, 1].max() + 1e-12
    assert plan(m16ib, pchip, num_points=200).verification.passed


def test_waypoint_outside_the_limits_is_named(m16ib):
    Q = _NEAR_LIMIT_Q.copy()
    Q[3, 1] = 2.9  # above joint_2's limit 2.7925
    for interpolation in ("cubic", "pchip"):
        with pytest.raises(ValueError, match=r"position limits of joint 'joint_2'.*; waypoint 3 "
                                             r"is outside them \(joint 'joint_2': q = 2\.9 rad"):
            plan(m16ib, JointPath.from_waypoints(Q, interpolation=interpolation), num_points=50)


def test_pchip_overshoot_from_a_steep_end_slope_blames_the_end_slope(m16ib):
    Q = _NEAR_LIMIT_Q[:3]
    slopes = np.zeros((2, 6))
    # joint_2 rises to 2.78 just below its limit 2.7925 at the end; an end slope of the wrong sign
    # makes it come down onto that waypoint from above the limit
    slopes[1, 1] = -5.0
    path = JointPath.from_waypoints(Q, end_slopes=slopes, interpolation="pchip")
    with pytest.raises(ValueError, match=r"pchip interpolant swings past the limit between "
                                         r"waypoints 1 and 2 .*end slope given \(end_slopes\) at "
                                         r"the end"):
        plan(m16ib, path, num_points=50)
