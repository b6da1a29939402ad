"""The path data of a plan: the path and the coefficients of (2) on a grid and its midpoints.

:func:`initial_grid` places the first grid, :func:`path_data` evaluates the path and its
dynamics there (the :class:`~drake_topt.constraints.PathData` every family reads), and
:func:`free_ends` finds the stationary points and the free ends of the transcription. Beside
:mod:`drake_topt.path_dynamics` (which computes the coefficients), not in it: the constraint
families import that module, and this one needs them (``PathData``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_topt.constraints import PathData
from drake_topt.constraints.base import KnotDynamics, ReversalDynamics
from drake_topt.constraints.torque import coulomb_reversal_rows
from drake_topt.path import JointPath, PathSamples
from drake_topt.path_dynamics import compute_path_dynamics
from drake_topt.transcription import Grid

__all__ = ["initial_grid", "path_data", "free_ends", "STATIONARY_TOLERANCE"]

#: Relative size of ||h'|| below which a grid point counts as stationary (h' = 0).
STATIONARY_TOLERANCE = 1e-8


def initial_grid(num_points: int, path: JointPath, *, rest_grading: int = 0,
                 rest_start: bool = False, rest_end: bool = False) -> np.ndarray:
    """``num_points`` uniform in s, plus two points at every break where h'' jumps (a C1 path):
    the left one carries the path's left-side h'', the right one its right side, with a
    segment of length zero between them (see :func:`path_data`).

    ``rest_grading`` > 0 adds that many points between a rest end and its neighbour, at
    ds 2^-k (k = 1 .. rest_grading) from the end (a family whose motion leaves rest in a way a
    uniform grid resolves only slowly asks for it: :attr:`ConstraintFamily.rest_grading`)."""
    s = np.linspace(0.0, 1.0, num_points)
    if rest_grading > 0 and num_points > 2:
        step = s[1] - s[0]
        graded = step * 2.0 ** -np.arange(1, rest_grading + 1)
        extra = ([graded] if rest_start else []) + ([1.0 - graded] if rest_end else [])
        if extra:
            s = np.sort(np.concatenate([s, *extra]))
    breaks = path.curvature_breaks()
    if breaks.size == 0:
        return s
    near = np.min(np.abs(s[:, None] - breaks[None, :]), axis=1) < 1e-12
    return np.sort(np.concatenate([s[~near], breaks, breaks]))


def path_data(problem, grid: Grid) -> PathData:
    """The path and the coefficients of (2) at the points of ``grid`` (any non-decreasing s from
    0 to 1) and the segment midpoints, for ``problem`` (a :class:`drake_topt.stages.Problem`:
    its robot, path, options and boundary speeds).

    Two equal grid points s_k = s_{k+1} stand at a break of a C1 path where h'' jumps: point k
    gets the left side's h'', point k + 1 the right side's. The collocation (8) over the
    zero-length segment makes b_k = b_{k+1} (s' is continuous) and leaves a_k, a_{k+1} free
    (s'' may jump); every family's rows hold at both points, and the segment takes no time.
    """
    robot, opts = problem.robot, problem.options
    samples = problem.path.evaluate(grid.s)
    left = np.flatnonzero(np.diff(grid.s) == 0.0)
    if left.size:
        samples.ddh[left] = problem.path.left_limits(grid.s[left]).ddh
    _check_position_limits(robot, problem.path, grid)
    if np.max(np.abs(samples.dh)) <= 1e-12 * max(1.0, float(np.max(np.abs(samples.h)))):
        raise ValueError("the path does not move: h'(s) = 0 at every grid point (the joints stay "
                         f"at {np.round(samples.h[0], 6).tolist()}); there is nothing to plan")
    dyn = compute_path_dynamics(robot, samples, friction=opts.friction)
    inner = opts.inner_points(grid.s.size - 1)
    mid = _midpoint_dynamics(robot, problem.path, grid, dyn, opts.friction, exact=bool(inner))
    knots = (_knot_dynamics(robot, problem.path, grid, opts.friction, inner)
             if opts.midpoint_rows else None)
    reversals = _reversal_dynamics(robot, problem.path, grid, dyn) if opts.friction else None
    return PathData(robot=robot, grid=grid, dyn=dyn, mid=mid, friction=opts.friction,
                    s_dot_start=problem.s_dot_start, s_dot_end=problem.s_dot_end,
                    midpoint_rows=opts.midpoint_rows, path=problem.path, knots=knots,
                    inner_points=inner, reversals=reversals,
                    row_margin=opts.row_margin_for(grid.s.size - 1),
                    velocity_inner_points=opts.inner_points(grid.s.size - 1, velocity=True))


def _check_position_limits(robot, path, grid) -> None:
    """The path must stay within the joint position limits (rad), between grid points too (a
    spline can overshoot its waypoints between them). A piecewise-cubic path is checked exactly,
    on every piece's extremes (:meth:`~drake_topt.path.JointPath.position_extremes`, made once
    per path); any other at 8 points per grid segment (at least 4001 in all) and at every break.
    For a path from :meth:`~drake_topt.path.JointPath.from_waypoints` the message says whether a
    waypoint is outside the limits or the interpolant swings past one between two waypoints
    inside them (and the remedy)."""
    lower, upper = robot.position_lower, robot.position_upper
    # a path that ends exactly on a limit evaluates a few ulps beyond it
    slack = 1e-12 * np.maximum(1.0, np.maximum(np.abs(lower), np.abs(upper)))
    extremes = path.position_extremes()
    if extremes is not None:
        s_min, h_min, s_max, h_max = extremes
        # the candidates: each joint's smallest and largest value over the path, and where
        k_lo, k_hi, cols = np.argmin(h_min, axis=0), np.argmax(h_max, axis=0), np.arange(lower.size)
        s_lo, q_lo = s_min[k_lo, cols], h_min[k_lo, cols]
        s_hi, q_hi = s_max[k_hi, cols], h_max[k_hi, cols]
    else:
        N = grid.s.size
        breaks = path.breaks()
        s = np.unique(np.concatenate([grid.s, np.linspace(0.0, 1.0, max(8 * (N - 1), 4000) + 1),
                                      [] if breaks is None else breaks]))
        h = np.asarray(path.trajectory.vector_values(path.to_parameter(s))).T
        k_lo, k_hi = np.argmin(h, axis=0), np.argmax(h, axis=0)
        cols = np.arange(h.shape[1])
        s_lo, q_lo, s_hi, q_hi = s[k_lo], h[k_lo, cols], s[k_hi], h[k_hi, cols]
    low, high = q_lo < lower - slack, q_hi > upper + slack
    if np.any(low | high):
        excess = np.where(low, lower - q_lo, -np.inf), np.where(high, q_hi - upper, -np.inf)
        side, i = np.unravel_index(int(np.argmax(np.stack(excess))), (2, lower.size))
        s_out, q, bound = ((s_lo[i], q_lo[i], lower[i]) if side == 0 else
                           (s_hi[i], q_hi[i], upper[i]))
        message = (f"the path leaves the position limits of joint {robot.joint_names[i]!r} "
                   f"at s = {s_out:.6g}: q = {q:.6g} rad, limit {bound:.6g} rad")
        if path.waypoints is not None:
            message += _waypoint_diagnosis(robot, path, s_out, i, slack)
        raise ValueError(message)


def _waypoint_diagnosis(robot, path, s_out, i, slack) -> str:
    """The tail of the position-limit message for a path through waypoints whose joint ``i``
    leaves its limits at ``s_out``: the waypoint outside them (preferably of joint ``i``), or,
    all waypoints inside, the two between which the interpolant swings past the limit, and the
    remedy."""
    Q, ws, lo, hi = path.waypoints, path.waypoint_s, robot.position_lower, robot.position_upper
    out = np.maximum(lo - Q, Q - hi)
    outside = out > slack
    if np.any(outside):
        j, jj = ((int(np.argmax(out[:, i])), i) if np.any(outside[:, i])
                 else np.unravel_index(int(np.argmax(out)), out.shape))
        bound = lo[jj] if Q[j, jj] < lo[jj] else hi[jj]
        return (f"; waypoint {j} is outside them (joint {robot.joint_names[jj]!r}: "
                f"q = {Q[j, jj]:.6g} rad, limit {bound:.6g} rad)")
    K = ws.size
    j = int(np.clip(np.searchsorted(ws, s_out, side="right") - 1, 0, K - 2))
    where = (f"between waypoints {j} and {j + 1} (s in [{ws[j]:.4g}, {ws[j + 1]:.4g}]) although "
             "the waypoints are inside")
    # an end slope given for joint i that lets the end piece overshoot (outside the
    # shape-preserving range: the sign of the end chord, at most 3 times its slope)
    steep = None
    if path.end_slopes is not None:
        for end, seg in ((0, 0), (1, K - 2)):
            if j != seg:
                continue
            chord = (Q[seg + 1, i] - Q[seg, i]) / (ws[seg + 1] - ws[seg])
            d = path.end_slopes[end, i]
            if not (d == 0.0 or (chord != 0.0 and 0.0 <= d / chord <= 3.0)):
                steep = ("start", "end")[end]
    if path.interpolation == "pchip":  # no overshoot but from an end slope (or rounding)
        cause = ("add waypoints there" if steep is None else
                 f"the end slope given (end_slopes) at the {steep} makes it overshoot; give "
                 'end_slopes=None or "zero", or end slopes of the sign of the end chords and at '
                 "most 3 times their slope")
        return f": the pchip interpolant swings past the limit {where}: {cause}"
    pchip = 'use JointPath.from_waypoints(..., interpolation="pchip")'
    if steep is not None:
        remedy = (f'{pchip} with end_slopes=None or "zero" (the end slope given at the {steep} '
                  "lets the end piece overshoot too), or add waypoints there")
    else:
        remedy = f"{pchip} (no overshoot between waypoints) or add waypoints there"
    return f": the cubic spline swings past the limit {where}: {remedy}"


def _midpoint_dynamics(robot, path, grid, dyn, friction, exact=False):
    """The coefficients of (2) at the segment midpoints.

    Where the path is smooth inside a segment, the linear interpolation of the grid values is
    accurate to O(ds^2); in a segment that contains a break of a piecewise-polynomial path (where
    the third derivative jumps, e.g. a knot of a joint spline) it is off by O(ds), and the torque
    between grid points would exceed the limits by as much. There the dynamics are evaluated
    exactly (for a path of unknown structure, everywhere; with ``exact``, on the coarse grids of
    the inner rows, everywhere too: there the O(ds^2) of the interpolation put a PUMA 560
    torque 0.2 % over its limit at a midpoint, N = 100). h, h', h'' are always exact.
    """
    mid = path.evaluate(grid.midpoints)
    breaks = path.breaks()
    if breaks is None:
        return compute_path_dynamics(robot, mid, friction=friction)
    if exact:
        seg = np.flatnonzero(grid.ds > 0.0)
    else:
        seg = np.unique(np.clip(np.searchsorted(grid.s, breaks, side="right") - 1, 0,
                                grid.s.size - 2))
    values = {name: 0.5 * (getattr(dyn, name)[:-1] + getattr(dyn, name)[1:])
              for name in ("a1", "a2", "a3", "a4", "gravity")}
    if seg.size:
        exact = compute_path_dynamics(robot, PathSamples(mid.s[seg], mid.h[seg], mid.dh[seg],
                                                         mid.ddh[seg]), friction=friction)
        for name in values:
            values[name][seg] = getattr(exact, name)
    if friction:  # the Coulomb sign at the midpoint itself, not the mean of its neighbours'
        values["a4"] = values["gravity"] + robot.coulomb * np.sign(mid.dh)
    # A zero-length segment at a break of h'' (a C1 path): its "midpoint" rows see the mean of
    # the two sides, whose rows are convex combinations of the two grid points' rows (a1 and the
    # Coulomb sign agree there): implied, harmless.
    zero = np.flatnonzero(grid.ds == 0.0)
    ddh = mid.ddh
    if zero.size:
        ddh = ddh.copy()
        ddh[zero] = 0.5 * (dyn.ddh[zero] + dyn.ddh[zero + 1])
        for name in values:
            values[name][zero] = 0.5 * (getattr(dyn, name)[zero] + getattr(dyn, name)[zero + 1])
    return dataclasses.replace(dyn, s=mid.s, h=mid.h, dh=mid.dh, ddh=ddh, **values)


def _knot_dynamics(robot, path, grid, friction, inner=()):
    """The path's breaks (:meth:`~drake_topt.path.JointPath.breaks`) inside grid segments of
    positive length, more than 1e-9 of the segment from both of its ends, and the ``inner``
    points (fractions of a segment: ``PlanOptions.inner_points``) of every segment of positive
    length, with the exact coefficients of (2) there
    (:class:`~drake_topt.constraints.base.KnotDynamics`); ``None`` when there is none (a path
    whose breaks are unknown has none of its own)."""
    seg, theta, s = path.breaks_inside(grid.s, 1e-9)
    if inner:
        j = np.flatnonzero(np.diff(grid.s) > 0.0)
        qseg = np.tile(j, len(inner))
        qth = np.repeat(np.asarray(inner, float), j.size)
        seg, theta = np.concatenate([seg, qseg]), np.concatenate([theta, qth])
        s = np.concatenate([s, grid.s[qseg] + qth * (grid.s[qseg + 1] - grid.s[qseg])])
    if seg.size == 0:
        return None
    dyn = compute_path_dynamics(robot, path.evaluate(s), friction=friction)
    return KnotDynamics(seg=seg, theta=theta, dyn=dyn)


#: Newton steps on h'_i(s) = 0 that place a Coulomb reversal inside its segment.
REVERSAL_NEWTON_STEPS = 4


def _reversal_dynamics(robot, path, grid, dyn):
    """The :class:`~drake_topt.constraints.base.ReversalDynamics` of the grid's Coulomb reversals
    (``None`` where there is none): the crossings of
    :func:`~drake_topt.constraints.torque.coulomb_reversal_rows`, moved onto the root of h'_i
    inside their segments by :data:`REVERSAL_NEWTON_STEPS` Newton steps kept inside the segment,
    and the coefficients of (2) evaluated exactly there."""
    seg, joint, theta, sign = coulomb_reversal_rows(dyn.dh)
    if seg.size == 0:
        return None
    s0, ds = grid.s[seg], grid.s[np.minimum(seg + 1, grid.s.size - 1)] - grid.s[seg]
    inside = (theta > 0.0) & (ds > 0.0)
    x = theta.copy()
    rows = np.flatnonzero(inside)
    for _ in range(REVERSAL_NEWTON_STEPS):
        if rows.size == 0:
            break
        at = path.evaluate(s0[rows] + x[rows] * ds[rows])
        f = at.dh[np.arange(rows.size), joint[rows]]
        fp = at.ddh[np.arange(rows.size), joint[rows]] * ds[rows]  # d h'_i / d theta
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(fp != 0.0, f / fp, 0.0)
        x[rows] = np.clip(x[rows] - step, 1e-9, 1.0 - 1e-9)
    s = s0 + x * ds
    return ReversalDynamics(seg=seg, joint=joint, theta=x, sign=sign,
                            dyn=compute_path_dynamics(robot, path.evaluate(s), friction=True))


def free_ends(problem, data):
    """Stationary grid points (h' = 0) and whether s' is free at each end: ``(stationary,
    free_start, free_end)``, for ``problem`` (a :class:`drake_topt.stages.Problem`) and its
    path ``data``.

    At a stationary end with a requested rest, the joints rest whatever s' is (q' = h' s'):
    b(0) = 0 would force the singular optimum "s' jumps at s = 0+" onto the grid, and the solver
    then returns huge alternating s'' there; freeing s' gives the same joint motion, well posed.
    """
    speed = np.max(np.abs(data.dyn.dh), axis=1)
    stationary = speed <= STATIONARY_TOLERANCE * max(speed.max(), 1e-300)
    return (stationary, bool(stationary[0]) and problem.s_dot_start == 0.0,
            bool(stationary[-1]) and problem.s_dot_end == 0.0)
