"""The torque trajectory of a planned motion: tau(t) of the complete model (1) of q(t) = h(u(t)).

:func:`torque_trajectory` turns the returned motion into a pydrake ``PiecewisePolynomial`` tau(t)
(N m, link side) and its motor-side counterpart tau / r. The torque of (1) along the motion is
piecewise smooth in time:

- it **jumps** by 2 Fc_i where a joint's h'_i(s) changes sign (a Coulomb reversal, in general
  inside a grid segment), and where q'' jumps: at a break of a C1 path (two grid points share one
  time there and s'' jumps too);
- it has a **kink** at every grid time t_k and every other break of the time scaling (u(t) is a
  quintic per segment, C2 across its breaks: q''' and so d tau / dt jump) and at every break of
  the path (a spline knot, where h''' jumps);
- it is smooth in between.

So the trajectory has a break at each of these times, and each piece interpolates the torque on
its own side only: the non-Coulomb part of (1) at Chebyshev-Lobatto nodes of the piece (its
left-limit at the right end where q'' jumps), plus Fc sgn h' with the piece's sign (constant
inside it), so both one-sided values at a reversal are exact. The torque at every node comes
from :func:`~drake_topt.verification.motion_at` (the batched Newton-Euler inverse dynamics), in
one call for all pieces. Each piece is checked at the point between its nodes where the
interpolation error peaks, against a fresh evaluation of (1) there; the pieces that miss
``tolerance / CHECK_MARGIN`` of a joint's torque scale are split and fitted again (a few rounds,
one evaluation call each).

The breaks are located in the path parameter and then in time by a bracketed root finder (to the
rounding of t); the reversals from samples of h' on every path segment, hidden pairs of them
(h' dipping through zero between two samples) included.

The interpolant is a cubic (:data:`DEGREE`): 3 evaluations of (1) per piece plus the check. On the
bundled arms' default paths (N = 100 to 4000) every piece meets ``tolerance / CHECK_MARGIN`` in the
first round, the largest error against an independent Drake evaluation at 20,000 samples being
2.5e-8 of the limit; on 32 random problems (N = 100 to 3300) 2.3e-7, four of them with a second
round. At N = 1200 on the bundled m16ib (1557 pieces, 6229 evaluations) it takes about 22 ms,
7 ms of them in ``motion_at`` (the motion evaluated from the coefficients of the path and the time
scaling, :class:`~drake_topt.verification.MotionEvaluator`; 31 ms through Drake's derivative
trajectories before).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["TorqueTrajectory", "torque_trajectory", "TOLERANCE", "DEGREE"]

#: Accuracy asked of tau(t), as a fraction of each joint's torque scale max(|lower|, |upper|).
TOLERANCE = 1e-6
#: Polynomial degree of each piece (Chebyshev-Lobatto interpolation in time).
DEGREE = 3
#: A piece passes when its checked error is below ``tolerance / CHECK_MARGIN``: the check sits
#: where the node polynomial |prod (x - x_j)| peaks, the margin covers the rest of the piece.
CHECK_MARGIN = 4.0
#: Refinement rounds at most (one ``motion_at`` call each; the pieces that still miss stay).
MAX_ROUNDS = 4
#: Samples of h' per piece (before the reversals are known) in which sign changes are searched.
DETECTION_SAMPLES = 4
#: Most steps of the root finder that locates path breaks and reversals (it stops at the
#: rounding of its bracket, usually within 10 steps).
ROOT_STEPS = 100
#: Breaks closer than this fraction of the duration are one break.
MERGE = 1e-12
#: A piece shorter than this fraction of the duration is linear between its end values.
SHORT = 1e-9
#: The left limit at a break where q'' jumps is taken this fraction of the piece before it.
LEFT_LIMIT = 1e-9
#: |h'| below this fraction of its largest value on the path counts as zero (rounding).
SLOPE_ZERO = 1e-12


@dataclasses.dataclass(frozen=True, eq=False)
class TorqueTrajectory:
    """The torque of the complete model (1) along a motion, as pydrake trajectories.

    Attributes:
        torque: ``PiecewisePolynomial`` tau(t), n x 1, N m, link side. At a break the value is
            the right-hand piece's (pydrake's convention); each piece is exact to ``tolerance``
            up to its ends (one-sided values at a Coulomb reversal or where q'' jumps).
        motor_torque: tau(t) / r, N m, motor side, or ``None`` when the robot has no gear data.
        breaks: shape (P + 1,), s, the break times of both.
        reversals: shape (R,), s, the Coulomb reversals found (where a joint's h' changes sign).
        max_error: the largest checked error over the pieces, as a fraction of the joint's scale.
        evaluations: times (1) was evaluated (nodes and checks, all rounds).
        rounds: evaluation rounds (1 when no piece needed a split).
    """

    torque: object
    motor_torque: object
    breaks: np.ndarray
    reversals: np.ndarray
    max_error: float
    evaluations: int
    rounds: int


def torque_trajectory(robot, path, time_scaling, t_grid, *, trajectory=None, scale=None,
                      tolerance: float = TOLERANCE, degree: int = DEGREE,
                      max_rounds: int = MAX_ROUNDS) -> TorqueTrajectory:
    """tau(t) of the complete model (1) along q(t) = h(u(t)), link and motor side.

    Args:
        robot: the :class:`~drake_topt.robot.Robot`.
        path: the :class:`~drake_topt.path.JointPath` h.
        time_scaling: u(t), the path trajectory's own parameter as a function of time (s): a
            ``PiecewisePolynomial`` smooth between the grid times (the planner's quintic).
        t_grid: shape (N,), the grid times, s, increasing; a time given twice is a break where
            q'' jumps (a break of a C1 path).
        trajectory: q(t) = h(u(t)) (default: the ``PathParameterizedTrajectory`` of the two).
        scale: shape (n,), N m, link side: the torque scale of each joint that ``tolerance``
            refers to (default: max(|torque_lower|, |torque_upper|) of the robot; where that is
            not a positive number, the largest |tau| of the joint on the motion).
        tolerance: the accuracy asked, as a fraction of ``scale``.
        degree: polynomial degree of the pieces (>= 1).
        max_rounds: evaluation rounds at most (splits of the pieces that miss the tolerance).

    Returns:
        a :class:`TorqueTrajectory`.
    """
    from pydrake.trajectories import PathParameterizedTrajectory

    if trajectory is None:
        trajectory = PathParameterizedTrajectory(path.trajectory, time_scaling)
    degree = int(degree)
    if degree < 1:
        raise ValueError(f"degree must be at least 1, got {degree}")
    breaks, jumps, t_known, u_known = _smooth_breaks(path, time_scaling,
                                                     np.asarray(t_grid, float))
    reversals = _times_of(path, time_scaling, t_known, u_known,
                          _reversal_positions(path, u_known))
    breaks, jumps = _merged(np.concatenate([breaks, reversals]),
                            np.concatenate([jumps, np.zeros(reversals.size, bool)]),
                            np.concatenate([np.zeros(breaks.size, int),
                                            np.ones(reversals.size, int)]),
                            MERGE * (breaks[-1] - breaks[0]))
    fitter = _Fitter(robot, trajectory, time_scaling, path, degree, breaks[-1] - breaks[0])
    pieces = fitter.fit(breaks[:-1], breaks[1:], jumps[1:])
    if scale is None:
        scale = np.maximum(np.abs(robot.torque_lower), np.abs(robot.torque_upper))
    scale = np.asarray(scale, float) * np.ones(robot.num_joints)
    fallback = np.maximum(np.max(np.abs(pieces.coefficients[:, :, 0]), axis=0), 1.0)
    scale = np.where(np.isfinite(scale) & (scale > 0.0), scale, fallback)
    target = tolerance / CHECK_MARGIN
    rounds = 1
    while rounds < max_rounds:
        # a piece shorter than twice SHORT of the duration stays (linear, within rounding of a
        # reversal or a rest end)
        bad = ((pieces.error(scale) > target)
               & (pieces.end - pieces.start >= 2.0 * SHORT * fitter.duration))
        if not np.any(bad):
            break
        pieces = pieces.refined(fitter, bad, scale, target)
        rounds += 1
    torque = _piecewise_polynomial(pieces.start, pieces.end, pieces.local_coefficients())
    motor = (_piecewise_polynomial(pieces.start, pieces.end, pieces.local_coefficients()
                                   / np.asarray(robot.gear_ratio, float)[None, :, None])
             if robot.has_gears else None)
    return TorqueTrajectory(torque, motor, np.append(pieces.start, pieces.end[-1]), reversals,
                            float(np.max(pieces.error(scale))), fitter.evaluations, rounds)


# ---------------------------------------------------------------------------------- events
def _root(f, a, b, fa, fb):
    """Roots of continuous functions in the brackets [a, b] (arrays; ``fa``, ``fb`` their values
    at the ends, of opposite signs or zero): the Illinois variant of regula falsi, vectorized,
    until each bracket has shrunk to the rounding of its ends (at most :data:`ROOT_STEPS`
    steps). ``f(x, rows)`` evaluates the functions of the brackets ``rows`` at ``x``."""
    a, b, fa, fb = (np.array(x, float) for x in (a, b, fa, fb))
    x = np.where(fa == 0.0, a, b)
    active = (fa != 0.0) & (fb != 0.0)
    side = np.zeros(a.size, int)  # which end moved last: -1 a, +1 b
    for _ in range(ROOT_STEPS):
        rows = np.flatnonzero(active)
        if rows.size == 0:
            break
        ar, br, far, fbr = a[rows], b[rows], fa[rows], fb[rows]
        xr = (ar * fbr - br * far) / (fbr - far)
        xr = np.where((xr > ar) & (xr < br), xr, 0.5 * (ar + br))
        fx = f(xr, rows)
        left = np.sign(fx) == np.sign(far)  # the root lies in [x, b]
        a[rows], fa[rows] = np.where(left, xr, ar), np.where(left, fx, far)
        b[rows], fb[rows] = np.where(left, br, xr), np.where(left, fbr, fx)
        fb[rows] *= np.where(left & (side[rows] == -1), 0.5, 1.0)  # Illinois: an end that
        fa[rows] *= np.where(~left & (side[rows] == 1), 0.5, 1.0)  # stays twice counts half
        side[rows] = np.where(left, -1, 1)
        x[rows] = xr
        width = b[rows] - a[rows]
        active[rows] = (fx != 0.0) & (width > 4.0 * np.finfo(float).eps
                                      * np.maximum(np.abs(a[rows]), np.abs(b[rows])))
    return x


def _path_slopes(path, s):
    """h'(s) and h''(s), each (K, n); ``s`` clipped to [0, 1]."""
    samples = path.evaluate(np.clip(s, 0.0, 1.0))
    return samples.dh, samples.ddh


def _times_of(path, time_scaling, t, ut, s_targets):
    """The times at which the motion passes the path positions ``s_targets``: u(t) is
    non-decreasing, ``ut`` its values at the increasing times ``t`` that span the motion; each
    target is bracketed between two of them and solved for (exactly on a ``t`` it equals). The
    path's ends are its first and last times: at a rest end u(t) is flat, and its rounding
    (2e-16) would move them by 1e-12 s."""
    u0, u1 = path.parameter_interval
    s_targets = np.asarray(s_targets, float)
    target = np.clip(u0 + s_targets * (u1 - u0), ut[0], ut[-1])
    k = np.clip(np.searchsorted(ut, target), 1, t.size - 1)
    times = _root(lambda x, rows: np.asarray(time_scaling.vector_values(x))[0] - target[rows],
                  t[k - 1], t[k], ut[k - 1] - target, ut[k] - target)
    return np.where(s_targets <= 0.0, t[0], np.where(s_targets >= 1.0, t[-1], times))


def _smooth_breaks(path, time_scaling, t_grid):
    """The times between which the torque is smooth apart from Coulomb reversals: the grid
    times, the time scaling's own breaks and the path's breaks, s, increasing; which of them are
    breaks where q'' jumps (a grid time given twice, a path break where h'' jumps); and u(t)
    at the grid and time-scaling times (for locating more events)."""
    from pydrake.trajectories import PiecewisePolynomial

    repeated = np.zeros(t_grid.size, bool)
    repeated[1:] = np.diff(t_grid) <= 0.0
    times, jumps, rank = [t_grid], [repeated | np.roll(repeated, -1)], [np.zeros(t_grid.size, int)]
    if isinstance(time_scaling, PiecewisePolynomial):
        own = np.asarray(time_scaling.get_segment_times(), float)
        times.append(own), jumps.append(np.zeros(own.size, bool))
        rank.append(np.zeros(own.size, int))
    t = np.unique(np.concatenate(times))
    ut = np.asarray(time_scaling.vector_values(t))[0]
    s_breaks = path.breaks()
    if s_breaks is not None and s_breaks.size:
        tb = _times_of(path, time_scaling, t, ut, s_breaks)
        times.append(tb), jumps.append(np.isin(s_breaks, path.curvature_breaks()))
        rank.append(np.ones(tb.size, int))
    times, jumps, rank = np.concatenate(times), np.concatenate(jumps), np.concatenate(rank)
    breaks, jumps = _merged(times, jumps, rank, MERGE * (times.max() - times.min()))
    return breaks, jumps, t, ut


def _merged(times, jumps, rank, tol):
    """``times`` sorted with those within ``tol`` of the previous one merged into one (the one
    of lowest ``rank`` kept: grid times over located events); a merged break has a jump of q''
    when any of its members has."""
    order = np.lexsort((rank, times))
    times, jumps, rank = times[order], jumps[order], rank[order]
    cluster = np.concatenate([[0], np.cumsum(np.diff(times) > tol)])
    best = np.lexsort((rank, cluster))
    _, first = np.unique(cluster[best], return_index=True)
    merged_jumps = np.zeros(first.size, bool)
    merged_jumps[cluster[jumps]] = True
    return times[best[first]], merged_jumps


def _reversal_positions(path, ut):
    """Path positions s of the Coulomb reversals (where a joint's h'(s) changes sign), sorted.

    h' is sampled :data:`DETECTION_SAMPLES` times per segment of a ``PiecewisePolynomial`` path
    (so no sample interval straddles a break), else per grid segment (``ut``: u at the grid
    times). A reversal is a sign change between two samples, solved for (a zero of h' on a
    sample is one), or a hidden pair of them: where |h'| falls and then rises between two
    samples of one sign (h'' changes sign), its minimum is solved for and, where h' has the other
    sign there, both crossings. Exact for cubic segments (h' quadratic: one extremum at most). A
    zero of h' on a sample next to a nonzero value is a position too (a reversal through the
    sample, or where the joint starts or stops moving along the path)."""
    u0, u1 = path.parameter_interval
    knots = path.breaks()
    ends = (np.concatenate([[0.0], knots, [1.0]]) if knots is not None
            else np.unique(np.clip((ut - u0) / (u1 - u0), 0.0, 1.0)))
    frac = np.arange(DETECTION_SAMPLES) / DETECTION_SAMPLES
    s = np.append((ends[:-1, None] + np.diff(ends)[:, None] * frac).ravel(), 1.0)
    d1, d2 = _path_slopes(path, s)
    # h' within rounding of zero is zero (a zero end slope evaluates to +-1e-17, which would
    # put a reversal 1e-12 s from the end)
    d1 = np.where(np.abs(d1) <= SLOPE_ZERO * np.max(np.abs(d1), axis=0), 0.0, d1)
    # A zero of h' on a sample next to a nonzero one: the sign changes there (a reversal
    # through the sample, or the joint stops along the path); a touch of zero adds a harmless break.
    zero = d1 == 0
    beside = np.zeros_like(zero)
    beside[1:] |= ~zero[:-1]
    beside[:-1] |= ~zero[1:]
    found = [s[np.any(zero & beside, axis=1)]]
    k, joint = np.nonzero(d1[:-1] * d1[1:] < 0)
    if k.size:
        found.append(_root(lambda x, rows: _path_slopes(path, x)[0][np.arange(rows.size),
                                                                    joint[rows]],
                           s[k], s[k + 1], d1[k, joint], d1[k + 1, joint]))
    sign = np.sign(d1)
    k, joint = np.nonzero((sign[:-1] == sign[1:]) & (sign[:-1] != 0)
                          & (sign[:-1] * d2[:-1] < 0) & (sign[1:] * d2[1:] > 0))
    if k.size:  # |h'| has a minimum inside: its sign there decides
        sm = _root(lambda x, rows: _path_slopes(path, x)[1][np.arange(rows.size), joint[rows]],
                   s[k], s[k + 1], d2[k, joint], d2[k + 1, joint])
        dm = _path_slopes(path, sm)[0][np.arange(k.size), joint]
        dip = sign[k, joint] * dm < 0
        if np.any(dip):
            k, joint, sm, dm = k[dip], joint[dip], sm[dip], dm[dip]
            for lo, hi, flo, fhi in ((s[k], sm, d1[k, joint], dm),
                                     (sm, s[k + 1], dm, d1[k + 1, joint])):
                found.append(_root(lambda x, rows: _path_slopes(path, x)[0][
                    np.arange(rows.size), joint[rows]], lo, hi, flo, fhi))
    return np.unique(np.concatenate(found))


# ---------------------------------------------------------------------------------- fitting
def _lobatto(degree: int) -> np.ndarray:
    """Chebyshev-Lobatto nodes on [0, 1], shape (degree + 1,)."""
    return 0.5 * (1.0 - np.cos(np.pi * np.arange(degree + 1) / degree))


def _check_points(nodes) -> np.ndarray:
    """Where |prod (x - x_j)| over the nodes peaks on [0, 1] (the largest lobe, or the two
    symmetric largest ones), where the interpolation error of a smooth function is largest."""
    x = np.linspace(0.0, 1.0, 20001)
    w = np.abs(np.prod(x[:, None] - nodes[None, :], axis=1))
    peak = x[np.argmax(w)]
    return np.unique(np.round([peak, 1.0 - peak], 12))


@dataclasses.dataclass(frozen=True, eq=False)
class _Pieces:
    """Fitted pieces: [start, end] (P,) s; ``coefficients`` (P, n, d + 1) of the polynomial in
    x = (t - start) / (end - start) (N m, link side); ``checked`` (P, c, n), the error at the
    check points, N m."""

    start: np.ndarray
    end: np.ndarray
    jump_end: np.ndarray
    coefficients: np.ndarray
    checked: np.ndarray

    def error(self, scale) -> np.ndarray:
        """Each piece's largest checked error as a fraction of the joint's scale, (P,)."""
        return np.max(self.checked / scale, axis=(1, 2))

    def local_coefficients(self) -> np.ndarray:
        """Coefficients in powers of (t - start), (P, n, d + 1), as pydrake stores them."""
        h = self.end - self.start
        powers = np.arange(self.coefficients.shape[2])
        return self.coefficients / h[:, None, None] ** powers

    def refined(self, fitter, bad, scale, target) -> "_Pieces":
        """These pieces with each ``bad`` one split into equal parts, as many as the error's
        convergence rate h^(d + 1) says meet ``target`` (at least 2, at most 64), fitted anew."""
        d = self.coefficients.shape[2] - 1
        ratio = self.error(scale)[bad] / target
        parts = np.clip(np.ceil(1.25 * ratio ** (1.0 / (d + 1))), 2, 64).astype(int)
        j = np.repeat(np.flatnonzero(bad), parts)
        index = np.arange(j.size) - np.repeat(np.cumsum(parts) - parts, parts)
        width = (self.end[j] - self.start[j]) / np.repeat(parts, parts)
        start = self.start[j] + index * width
        last = index == np.repeat(parts, parts) - 1
        end = np.where(last, self.end[j], start + width)
        # A split piece takes the left limit at every right end: whatever made it miss may be
        # a jump there.
        new = fitter.fit(start, end, np.ones(j.size, bool))
        keep = ~bad
        order = np.argsort(np.concatenate([self.start[keep], new.start]), kind="stable")
        cat = lambda a, b: np.concatenate([a[keep], b])[order]  # noqa: E731
        return _Pieces(cat(self.start, new.start), cat(self.end, new.end),
                       cat(self.jump_end, new.jump_end), cat(self.coefficients, new.coefficients),
                       cat(self.checked, new.checked))


class _Fitter:
    """Fits pieces from evaluations of (1) through :func:`~drake_topt.verification.motion_at`."""

    def __init__(self, robot, trajectory, time_scaling, path, degree, duration):
        self.robot, self.trajectory, self.time_scaling, self.path = (robot, trajectory,
                                                                     time_scaling, path)
        self.degree, self.duration = degree, duration
        self.nodes = _lobatto(degree)
        self.checks = _check_points(self.nodes)
        self.solve = np.linalg.inv(self.nodes[:, None] ** np.arange(degree + 1))
        self.check_basis = self.checks[:, None] ** np.arange(degree + 1)
        self.evaluations = 0
        self._evaluator = None  # the motion's evaluator, made once for all rounds

    def _evaluate(self, t):
        """(non-Coulomb part of (1), sgn h') at the times ``t`` (any shape), each t.shape + (n,)."""
        from drake_topt.verification import MotionEvaluator

        if self._evaluator is None:
            self._evaluator = MotionEvaluator(self.trajectory, self.time_scaling, self.path)
        flat, inverse = np.unique(t.ravel(), return_inverse=True)
        m = self._evaluator.motion(self.robot, flat)
        self.evaluations += flat.size
        smooth = m.tau - self.robot.coulomb * m.coulomb_sign
        shape = t.shape + (smooth.shape[1],)
        return smooth[inverse].reshape(shape), m.coulomb_sign[inverse].reshape(shape)

    def fit(self, start, end, jump_end) -> _Pieces:
        """Fit the pieces [start, end] (P,); where ``jump_end`` the right end takes the left
        limit (:data:`LEFT_LIMIT` of the piece before it)."""
        h = end - start
        nodes = start[:, None] + h[:, None] * self.nodes[None, :]
        left = np.minimum(LEFT_LIMIT * h, 0.5 * h)
        nodes[:, -1] = np.where(jump_end, end - left, end)
        checks = start[:, None] + h[:, None] * self.checks[None, :]
        values, signs = self._evaluate(np.concatenate([nodes, checks], axis=1))
        d = self.degree
        inside = np.concatenate([signs[:, 1:d], signs[:, d + 1:]], axis=1)  # off the ends
        piece_sign = np.sign(inside.sum(axis=1))  # constant inside the piece: the majority
        coulomb = self.robot.coulomb * piece_sign  # (P, n)
        node_values = values[:, :d + 1] + coulomb[:, None, :]
        coefficients = np.einsum("kj,pjn->pnk", self.solve, node_values)
        short = h < SHORT * self.duration  # linear between the end values
        if np.any(short):
            coefficients[short] = 0.0
            coefficients[short, :, 0] = node_values[short, 0]
            coefficients[short, :, 1] = node_values[short, -1] - node_values[short, 0]
        # The exact torque at the checks, with the motion's own sign (its piece's where h' is
        # exactly zero on a check: a touch, not a reversal).
        check_sign = np.where(signs[:, d + 1:] != 0, signs[:, d + 1:], piece_sign[:, None, :])
        exact = values[:, d + 1:] + self.robot.coulomb * check_sign
        fitted = np.einsum("ck,pnk->pcn", self.check_basis, coefficients)
        checked = np.abs(fitted - exact)
        # A sign against the piece's inside it is a reversal the search missed: the piece fails
        # by the Coulomb jump, and its parts take their own signs.
        missed = np.any((inside != 0) & (inside != piece_sign[:, None, :]), axis=1)
        checked[:, 0] = np.maximum(checked[:, 0], 2.0 * self.robot.coulomb * missed)
        return _Pieces(start, end, jump_end, coefficients, checked)


def _piecewise_polynomial(start, end, coefficients):
    """The ``PiecewisePolynomial`` of pieces [start, end] with ``coefficients`` (P, n, d + 1)
    in powers of (t - start): set through the Serialize attributes pydrake binds (one
    vectorized copy), else from one ``Polynomial`` per piece and row."""
    from pydrake.trajectories import PiecewisePolynomial

    breaks = np.append(start, end[-1])
    pp = PiecewisePolynomial()
    if hasattr(pp, "_polynomials"):
        pp._breaks = breaks
        pp._polynomials = np.ascontiguousarray(coefficients[:, :, None, :])
        return pp
    from pydrake.polynomial import Polynomial

    P, n, _ = coefficients.shape
    polys = np.empty((P, n, 1), dtype=object)
    polys.ravel()[:] = list(map(Polynomial, coefficients.reshape(P * n, -1)))
    return PiecewisePolynomial(list(polys), list(breaks))
