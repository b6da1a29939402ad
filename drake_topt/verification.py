"""Verification of a plan against the complete model (1), densely in time.

The torque of the *returned trajectory* is recomputed by recursive inverse dynamics plus friction
(:func:`~drake_topt.path_dynamics.inverse_dynamics`), independently of the coefficients a1..a4, at
the samples of :func:`sample_motion` (per segment, at the controller's rate, graded toward the
path ends, at breaks and reversals, and searched around the largest ratios; :func:`verify` states
the claim exactly), and every constraint family measures its own limit on those samples. Also reported: the relaxation gap max |c - sqrt(b)| / sqrt(b) and
the paper's dynamic-feasibility residual tau_d - tau_feas (Section IV).
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from drake_topt.path_dynamics import inverse_dynamics

__all__ = ["DenseMotion", "Verification", "MotionEvaluator", "sample_motion", "sample_times",
           "motion_at", "verify", "PlanVerificationWarning", "FIGURE_FIELDS"]


class PlanVerificationWarning(UserWarning):
    """The returned trajectory exceeds a limit by more than the verification tolerance."""


@dataclasses.dataclass(frozen=True, eq=False)
class DenseMotion:
    """Dense samples of a planned motion.

    Attributes:
        t: shape (K,), s.   s: shape (K,), path position.
        q, v, vdot: shape (K, n): rad, rad/s, rad/s^2 from the returned trajectory.
        tau: shape (K, n), full-model torque (1) of that motion, N m, link side.
        coulomb_sign: shape (K, n), the sign of the Coulomb term in ``tau`` (sgn h'(s)).
        grid_index: indices into the samples of the N grid points.
        jerk: shape (K, n), d^3 q / dt^3, rad/s^3, or None (then the trajectory's own third
            derivative is evaluated where it is needed).
    """

    t: np.ndarray
    s: np.ndarray
    q: np.ndarray
    v: np.ndarray
    vdot: np.ndarray
    tau: np.ndarray
    coulomb_sign: np.ndarray
    grid_index: np.ndarray
    jerk: np.ndarray | None = None


def _values(traj, t):
    return np.asarray(traj.vector_values(t)).T


class _Derivatives:
    """The path h(u) and the time scaling u(t) with their first three derivatives, made once
    (``MakeDerivative`` costs about 1.7 ms per call on the bundled paths)."""

    def __init__(self, path, time_scaling):
        self.h = [path.trajectory] + [path.trajectory.MakeDerivative(k) for k in (1, 2, 3)]
        self.u = [time_scaling] + [time_scaling.MakeDerivative(k) for k in (1, 2, 3)]


def _composed(path, time_scaling, t, derivatives):
    """q and its first three time derivatives of q(t) = h(u(t)) at times ``t`` (each (K, n)), u(t)
    (K,) and dh/du (K, n); ``None`` when the path or the time scaling has no derivatives
    (``derivatives`` None).

    The returned trajectory is a ``PathParameterizedTrajectory`` of the path h(u) and the time
    scaling u(t). Evaluating each of them once per derivative order and composing by the chain
    rule gives the values of the trajectory's own derivatives (identical to rounding) at about
    40 % of the cost (bundled m16ib, 4800 samples). ``derivatives``: the :class:`_Derivatives` of
    the two, or None.
    """
    if derivatives is None:
        return None
    d = derivatives
    u0, u1 = path.parameter_interval
    u = np.asarray(time_scaling.vector_values(t))[0]
    du1, du2, du3 = (np.asarray(x.vector_values(t))[0][:, None] for x in d.u[1:])
    uc = np.clip(u, u0, u1)
    h0, h1, h2, h3 = (_values(x, uc) for x in d.h)
    v = h1 * du1
    vdot = h2 * du1**2 + h1 * du2
    jerk = h3 * du1**3 + 3.0 * h2 * du1 * du2 + h1 * du3
    return h0, v, vdot, jerk, u, h1


class MotionEvaluator:
    """The returned motion q(t) = h(u(t)) at any times: (q, v, vdot, jerk, s, sgn h'(s)), each
    (K, n) but s (K,); jerk is ``None`` where the path or the time scaling has no derivatives.

    Where both have derivatives the values are composed from them by the chain rule
    (:func:`_composed`; checked against ``trajectory`` at five times), else the trajectory's own
    derivatives are evaluated. The sign is the direction of motion along the path: sgn(q') while
    moving, and its one-sided limit at a start or end at rest, where Coulomb friction acts as the
    motion begins.
    """

    def __init__(self, trajectory, time_scaling, path):
        self.trajectory, self.time_scaling, self.path = trajectory, time_scaling, path
        self.u0, self.u1 = path.parameter_interval
        self.derivatives = (_Derivatives(path, time_scaling) if path.trajectory.has_derivative()
                            and time_scaling.has_derivative() else None)
        if self.derivatives is not None:  # the composition must be the trajectory given
            probe = np.linspace(trajectory.start_time(), trajectory.end_time(), 5)
            q = _composed(path, time_scaling, probe, self.derivatives)[0]
            if not np.allclose(q, _values(trajectory, probe), rtol=1e-9, atol=1e-9):
                self.derivatives = None
        self._rates = None

    def __call__(self, t):
        t = np.asarray(t, float)
        if self.derivatives is not None:
            q, v, vdot, jerk, u, dh_du = _composed(self.path, self.time_scaling, t,
                                                   self.derivatives)
            return q, v, vdot, jerk, (u - self.u0) / (self.u1 - self.u0), np.sign(dh_du)
        if self._rates is None:
            self._rates = [self.trajectory.MakeDerivative(k) for k in (1, 2)]
        s = (_values(self.time_scaling, t)[:, 0] - self.u0) / (self.u1 - self.u0)
        return (_values(self.trajectory, t), _values(self._rates[0], t),
                _values(self._rates[1], t), None, s,
                np.sign(self.path.evaluate(np.clip(s, 0.0, 1.0)).dh))

    def motion(self, robot, t, values=None, t_grid=None) -> DenseMotion:
        """The :class:`DenseMotion` at ``t`` (``values``: this evaluator's values there, if
        known), with the torque (1); ``grid_index`` locates ``t_grid`` (empty without it)."""
        q, v, vdot, jerk, s, sign = self(t) if values is None else values
        tau = inverse_dynamics(robot, q, v, vdot, friction=True, coulomb_sign=sign)
        grid_index = (np.zeros(0, dtype=int) if t_grid is None
                      else np.searchsorted(t, t_grid))
        return DenseMotion(np.asarray(t, float), s, q, v, vdot, tau, sign, grid_index, jerk)


#: Samples per segment, uniform in time, in the two segments at each end of the path ...
END_SEGMENT_SAMPLES = 16
#: ... and in the end segment itself also T_seg 2^-k from the end, k = 1 .. GRADED_LEVELS.
GRADED_LEVELS = 12
#: Sampled local maxima of a family's ratio above this are searched between their neighbours.
SEARCH_ABOVE = 0.99
#: That search evaluates SEARCH_POINTS times across the bracket (two sample intervals), then
#: across the two spacings around the best one, SEARCH_STAGES times in all: the last spacing is
#: 2^(SEARCH_STAGES - 1) (SEARCH_POINTS + 1)^-SEARCH_STAGES (4e-3) of the bracket.
SEARCH_POINTS = 9
SEARCH_STAGES = 3
#: A local maximum is searched when the parabola through it and its neighbours rises above it
#: by more than this (in ratio), or when it is one of the :data:`SEARCH_ALWAYS` largest.
SEARCH_GAIN = 1e-5
SEARCH_ALWAYS = 4


def sample_times(t_grid, *, per_segment: int = 4, control_period: float | None = None,
                 law_breaks=None):
    """The regular sample times of the dense verification (increasing; grid times included,
    repeated where a grid segment has zero length): ``per_segment`` uniform in time per grid
    segment; every ``control_period`` s from the start (the controller's rate; None: none) in
    the segments where those are sparser than that, so that no two samples are further apart;
    :data:`END_SEGMENT_SAMPLES` per segment in the two segments at each end; and in the two end
    segments T_seg 2^-k from the end (k = 1 .. :data:`GRADED_LEVELS`), where a motion that leaves
    or reaches rest (or a slow boundary speed) changes fastest: s' grows like the square root of
    the distance from a rest end, and the end segments are the longest of the motion in time;
    and, given the time law's ``law_breaks`` (``time_scaling.get_segment_times()``), the breaks
    and midpoints of its sub-pieces, which it adds where s'' changes fast inside a segment
    (:mod:`drake_topt.time_law`: there the torque can rise and fall between the per-segment
    samples, seen 1.0017 of a PUMA 560 limit between two samples at 0.998 and 0.992)."""
    t_grid = np.asarray(t_grid, float)
    frac = np.arange(per_segment) / per_segment
    dt = np.diff(t_grid)
    t = np.append((t_grid[:-1, None] + dt[:, None] * frac[None, :]).ravel(), t_grid[-1])
    extra = []
    t0, tf = t_grid[0], t_grid[-1]
    if control_period is not None and tf > t0:
        # the controller's instants, in the segments whose own samples are sparser than them
        tc = t0 + control_period * np.arange(int(np.floor((tf - t0) / control_period)) + 1)
        seg = np.clip(np.searchsorted(t_grid, tc, side="right") - 1, 0, dt.size - 1)
        extra.append(tc[dt[seg] > per_segment * control_period])
    ends = np.unique(np.clip([0, 1, dt.size - 2, dt.size - 1], 0, dt.size - 1))
    fine = np.arange(1, END_SEGMENT_SAMPLES) / END_SEGMENT_SAMPLES
    extra.append((t_grid[ends, None] + dt[ends, None] * fine[None, :]).ravel())
    graded = 2.0 ** -np.arange(1, GRADED_LEVELS + 1)
    extra += [t0 + dt[0] * graded, tf - dt[-1] * graded]
    if law_breaks is not None:
        # the time law's sub-pieces (where s'' changes fast inside a segment): their breaks and
        # midpoints
        tb = np.asarray(law_breaks, float)
        extra += [tb, 0.5 * (tb[:-1] + tb[1:])]
    extra = _new_times(t, np.concatenate(extra))
    return np.sort(np.concatenate([t, extra]), kind="stable")


def _new_times(t, extra, *, index: bool = False):
    """``extra`` (any order) sorted, without the times outside ``t``'s span or within 1e-12 of
    the motion's duration of a time in ``t`` (increasing) or of each other (rate checks divide
    by the sample interval); with ``index``, the indices into ``extra`` of those times instead."""
    extra = np.asarray(extra, float)
    order = np.argsort(extra, kind="stable")
    if extra.size:
        x = extra[order]
        tol = 1e-12 * max(t[-1] - t[0], 1e-300)
        keep = (x >= t[0]) & (x <= t[-1]) & np.concatenate([[True], np.diff(x) > tol])
        k = np.clip(np.searchsorted(t, x), 1, t.size - 1)
        keep &= np.minimum(np.abs(t[k] - x), np.abs(t[k - 1] - x)) > tol
        order = order[keep]
    return order if index else extra[order]


def _merge(motion: DenseMotion, added: DenseMotion, t_grid) -> DenseMotion:
    """The samples of both motions in time order."""
    order = np.argsort(np.concatenate([motion.t, added.t]), kind="stable")
    fields = {}
    for f in ("t", "s", "q", "v", "vdot", "tau", "coulomb_sign", "jerk"):
        a, b = getattr(motion, f), getattr(added, f)
        fields[f] = None if a is None or b is None else np.concatenate([a, b])[order]
    return DenseMotion(grid_index=np.searchsorted(fields["t"], t_grid), **fields)


def sample_motion(robot, trajectory, time_scaling, path, t_grid, *, per_segment: int = 4,
                  control_period: float | None = None, families=()) -> DenseMotion:
    """Dense samples of the returned trajectory, for its verification.

    The samples: the regular times of :func:`sample_times` (``per_segment`` per grid segment,
    every ``control_period`` s, and graded toward both path ends); every break of the path (a
    knot of a joint spline, where the torque and q'' have a kink and can peak between the
    regular samples); both sides of every Coulomb reversal (where a joint's h' changes sign and
    its torque jumps by 2 Fc; the two samples are :data:`REVERSAL_OFFSET` of the sample interval
    from the crossing); and, for each of ``families`` whose ratios are pointwise
    (``ConstraintFamily.pointwise_ratios``), around every sampled local maximum of its ratio
    above :data:`SEARCH_ABOVE` that may hide a higher value between its neighbours, the maximum
    found by a search in time between them (:func:`_search_maxima`).

    ``trajectory`` is h(u(t)) for the ``path`` h and the ``time_scaling`` u(t). The sample times
    are increasing; ``grid_index`` locates the grid points among them.
    """
    ev = MotionEvaluator(trajectory, time_scaling, path)
    t = sample_times(t_grid, per_segment=per_segment, control_period=control_period,
                     law_breaks=(time_scaling.get_segment_times()
                                 if hasattr(time_scaling, "get_segment_times") else None))
    values = ev(t)
    extra, forced = _path_event_times(path, time_scaling, t, values[4], values[5], ev.derivatives)
    if extra.size:
        added = ev(extra)
        added = added[:5] + (np.where(forced != 0, forced, added[5]),)
        order = np.argsort(np.concatenate([t, extra]), kind="stable")
        t = np.concatenate([t, extra])[order]
        values = tuple(None if a is None else np.concatenate([a, b])[order]
                       for a, b in zip(values, added))
    motion = ev.motion(robot, t, values, t_grid)
    found = _search_maxima(ev, robot, motion, families)
    return motion if found is None else _merge(motion, found, t_grid)


def _search_maxima(ev, robot, motion: DenseMotion, families) -> DenseMotion | None:
    """The samples at the maxima found between the samples of ``motion``: for every family with
    pointwise ratios, at each sampled local maximum k of its ratio above :data:`SEARCH_ABOVE`
    that the parabola through samples k - 1, k, k + 1 says may rise by more than
    :data:`SEARCH_GAIN` (and at its :data:`SEARCH_ALWAYS` largest local maxima), a search for the
    largest ratio between t_{k-1} and t_{k+1} (a zoom: :data:`SEARCH_POINTS` times per stage, one
    evaluation of the motion per stage for all brackets at once). ``None`` when nothing is
    searched or found."""
    fams = [f for f in families if getattr(f, "pointwise_ratios", False)]
    t, K = motion.t, motion.t.size
    lo, hi, owner = [], [], []
    for i, fam in enumerate(fams):
        r = fam.ratios(motion)
        if r is None:
            continue
        r = np.where(np.isfinite(r), np.asarray(r, float), -np.inf)
        left = np.concatenate([[-np.inf], r[:-1]])
        right = np.concatenate([r[1:], [-np.inf]])
        k = np.flatnonzero((r >= left) & (r >= right) & (r > SEARCH_ABOVE))
        if k.size == 0:
            continue
        km, kp = np.maximum(k - 1, 0), np.minimum(k + 1, K - 1)
        # vertex of the parabola through the three samples (x relative to t_k)
        x0, x2 = t[km] - t[k], t[kp] - t[k]
        y0, y1, y2 = r[km], r[k], r[kp]
        with np.errstate(divide="ignore", invalid="ignore"):
            d0, d2 = (y0 - y1) / x0, (y2 - y1) / x2
            curv = (d2 - d0) / (x2 - x0)  # second divided difference
            slope = d0 - curv * x0
            rise = np.where(curv < 0, -slope**2 / (4.0 * curv), np.inf)
        rise = np.where(np.isfinite(rise) | (km == k) | (kp == k), rise, np.inf)
        keep = ~(rise <= SEARCH_GAIN)
        keep[np.argsort(-r[k])[:SEARCH_ALWAYS]] = True
        keep &= t[kp] > t[km]
        k = k[keep]
        lo.append(t[np.maximum(k - 1, 0)])
        hi.append(t[np.minimum(k + 1, K - 1)])
        owner.append(np.full(k.size, i))
    if not lo or sum(x.size for x in lo) == 0:
        return None
    a, b, owner = np.concatenate(lo), np.concatenate(hi), np.concatenate(owner)
    rows = np.arange(a.size)[:, None]

    def ratio_at(x):  # x (M, P): the owner family's ratio at each time
        m = ev.motion(robot, x.ravel())
        ratios = np.stack([np.asarray(f.ratios(m), float) for f in fams])
        return ratios[owner[:, None], (rows * x.shape[1] + np.arange(x.shape[1])).reshape(x.shape)]

    # Zoom: SEARCH_POINTS times across the bracket, then across the two spacings around the best
    # of them, SEARCH_STAGES times (one evaluation of the motion per stage for all brackets).
    frac = np.arange(1, SEARCH_POINTS + 1) / (SEARCH_POINTS + 1)
    lo_t, hi_t = a, b
    best, best_r = 0.5 * (a + b), np.full(a.size, -np.inf)
    for _ in range(SEARCH_STAGES):
        x = lo_t[:, None] + (hi_t - lo_t)[:, None] * frac[None, :]
        r = ratio_at(x)
        k = np.argmax(r, axis=1)
        better = r[rows[:, 0], k] > best_r
        best = np.where(better, x[rows[:, 0], k], best)
        best_r = np.where(better, r[rows[:, 0], k], best_r)
        step = (hi_t - lo_t) / (SEARCH_POINTS + 1)
        lo_t, hi_t = np.maximum(best - step, a), np.minimum(best + step, b)
    best = _new_times(t, best)
    return ev.motion(robot, best) if best.size else None


def motion_at(robot, trajectory, time_scaling, path, t) -> DenseMotion:
    """The returned motion at exactly the times ``t`` (s; any order): q, q', q'' and the jerk
    (composed from the path and the time scaling where both have derivatives), the torque (1)
    of that motion with the Coulomb sign sgn h'(s) (its one-sided limit at a rest end), and s.
    No samples are added; ``grid_index`` is empty. This is what a controller that receives the
    motion at those times is sent."""
    return MotionEvaluator(trajectory, time_scaling, path).motion(robot, t)


#: The samples beside a Coulomb reversal sit this fraction of their sample interval from it.
REVERSAL_OFFSET = 1e-6
#: Bisection steps that locate a break or a reversal in time: the bracket, one interval of the
#: regular samples, shrinks to 2^-32 (2e-10) of it.
_BISECTION_STEPS = 32


def _bisect(before, lo, hi):
    """Shrink the brackets [lo, hi] (arrays) by :data:`_BISECTION_STEPS` halvings, keeping the
    half that holds the change: where ``before(mid)`` (bool array) is true the change lies after
    ``mid``. Returns the shrunk (lo, hi)."""
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        b = before(mid)
        lo, hi = np.where(b, mid, lo), np.where(b, hi, mid)
    return lo, hi


def _solve_time(time_scaling, du, target, lo, hi, u_lo, u_hi):
    """Times in [lo, hi] where the non-decreasing u(t) reaches ``target`` (u(lo) = u_lo <= target
    <= u_hi = u(hi); ``du`` its derivative u'(t)): Newton's method from the linear interpolation,
    kept inside the bracket; where it has not converged to 1e-12 of the bracket after 4 steps
    (e.g. where u' vanishes, at a rest end), bisection."""
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(u_hi > u_lo, lo + (hi - lo) * (target - u_lo) / (u_hi - u_lo), 0.5 * (lo + hi))
    for _ in range(4):
        f = np.asarray(time_scaling.vector_values(x))[0] - target
        d = np.asarray(du.vector_values(x))[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.clip(np.where(d > 0, x - f / d, x), lo, hi)
    f = np.asarray(time_scaling.vector_values(x))[0] - target
    bad = np.abs(f) > 1e-12 * np.maximum(np.abs(u_hi - u_lo), 1e-300)
    if np.any(bad):
        tb = target[bad]
        a, b = _bisect(lambda m: np.asarray(time_scaling.vector_values(m))[0] < tb, lo[bad],
                       hi[bad])
        x[bad] = 0.5 * (a + b)
    return x


def _path_event_times(path, time_scaling, t, s, sign, d):
    """Times of the path's breaks and of both sides of every Coulomb reversal (see
    :func:`sample_motion`) between the regular samples ``t`` (increasing; ``s`` and ``sign`` the
    path position and sgn h' there), leaving out any within 1e-12 of the motion's duration of a
    regular sample or of each other: (times (E,) sorted, signs (E, n)), the signs the Coulomb
    term takes at those samples where h' rounds to 0 there (0: none). ``d``: the
    :class:`_Derivatives` of the path and the time scaling, or None (they have no
    derivatives)."""
    u0, u1 = path.parameter_interval
    u = u0 + s * (u1 - u0)
    extra = []
    breaks = path.breaks()
    if breaks is not None and breaks.size:
        # u(t) is non-decreasing: bracket each break between the samples around it.
        ub = u0 + breaks * (u1 - u0)
        k = np.clip(np.searchsorted(u, ub), 1, t.size - 1)
        inside = (ub > u[0]) & (ub < u[-1])
        lo, hi, ub = t[k[inside] - 1], t[k[inside]], ub[inside]
        du = d.u[1] if d is not None else time_scaling.MakeDerivative(1)
        extra.append(_solve_time(time_scaling, du, ub, lo, hi, u[k[inside] - 1], u[k[inside]]))
    k, joint = np.nonzero(sign[:-1] * sign[1:] < 0)
    if k.size:  # a reversal between two samples: locate it
        def before(mid):  # h'_i at mid still has the sign it has at t[k]
            um = np.clip(np.asarray(time_scaling.vector_values(mid))[0], u0, u1)
            if d is not None:
                dm = np.asarray(d.h[1].vector_values(um))[joint, np.arange(k.size)]
            else:
                dm = path.evaluate((um - u0) / (u1 - u0)).dh[np.arange(k.size), joint]
            return np.sign(dm) == sign[k, joint]

        lo, hi = _bisect(before, t[k], t[k + 1])
        width = REVERSAL_OFFSET * (t[k + 1] - t[k])
        extra += [np.maximum(lo - width, t[k]), np.minimum(hi + width, t[k + 1])]
    # A reversal on a sample (h'_i exactly 0 there, e.g. a spline's slope at a peak waypoint):
    # that sample has no Coulomb term; add one just before it and one just after it, on the
    # sides where the joint moves.
    # Where h'' vanishes there too (a flat peak), h'_i a millionth of an interval away rounds
    # to 0 or to the wrong sign: those samples take the side's sign from the neighbouring one.
    zero = sign == 0
    zero[[0, -1]] = False
    left = np.flatnonzero(np.any(zero[1:-1] & (sign[:-2] != 0), axis=1)) + 1
    right = np.flatnonzero(np.any(zero[1:-1] & (sign[2:] != 0), axis=1)) + 1
    n = sign.shape[1]
    forced = [np.zeros((e.size, n)) for e in extra]
    forced += [np.where(zero[left], sign[left - 1], 0.0),
               np.where(zero[right], sign[right + 1], 0.0)]
    extra += [t[left] - REVERSAL_OFFSET * (t[left] - t[left - 1]),
              t[right] + REVERSAL_OFFSET * (t[right + 1] - t[right])]
    extra, forced = np.concatenate(extra), np.concatenate(forced)
    # Leave out an added time that (nearly) repeats another sample: dt would vanish in rate checks.
    keep = _new_times(t, extra, index=True)
    return extra[keep], forced[keep]


#: Figures the families report that are explicit fields of :class:`Verification`.
FIGURE_FIELDS = ("max_velocity_ratio", "max_acceleration_ratio", "max_cartesian_speed",
                 "max_cartesian_speed_ratio", "max_torque_rate_ratio", "max_jerk_ratio",
                 "peak_jerk", "total_jerk", "jerk_penalty")
#: Families whose check's ratio is an explicit field of :class:`Verification`.
_RATIO_FIELDS = {"velocity": "max_velocity_ratio", "acceleration": "max_acceleration_ratio",
                 "cartesian_speed": "max_cartesian_speed_ratio",
                 "torque_rate": "max_torque_rate_ratio", "jerk_limit": "max_jerk_ratio"}
#: JSON keys of the fields that carry a unit.
_JSON_KEYS = {"max_cartesian_speed": "max_cartesian_speed_m_per_s",
              "peak_jerk": "peak_jerk_rad_per_s3", "total_jerk": "total_jerk_rad_per_s2"}


@dataclasses.dataclass(frozen=True, eq=False)
class Verification:
    """The verification record of one plan.

    Attributes:
        max_torque_ratio: max over dense samples and joints of |tau_feas| / limit (1 = on it);
            ``None`` when no torque limit is planned (a kinematics-only robot).
        relaxation_gap: max |c - sqrt(b)| / sqrt(b) over grid points with b > 0.
        feasibility_residual: max |tau_d - tau_feas| at the grid points, N m (Section IV: 0).
        feasibility_residual_dense: the same between grid points against the linear interpolation
            of tau_d through the grid (how far the torque of the motion bends between grid
            points; ``PlanResult.torque`` is the torque itself), N m.
        checks: per constraint family name, a :class:`~drake_topt.constraints.base.LimitCheck`.
        num_samples: dense samples used.
        tolerance: allowed relative excess over a limit for ``passed``.
        passed: every family within ``1 + tolerance``.
        max_velocity_ratio, max_acceleration_ratio, max_cartesian_speed_ratio,
        max_torque_rate_ratio, max_jerk_ratio: the dense ratio of that family (``None`` when it
            is not planned).
        max_cartesian_speed: m/s (``None`` without a Cartesian speed limit).
        peak_jerk: max |d^3 q / dt^3| over samples and joints, rad/s^3.
        total_jerk: sum over joints of the total variation of q'', rad/s^2.
        jerk_penalty: sum |Delta q''| / qdd_max over the grid (``None`` without the penalty).
        figures: every other figure (per-joint jerks, end accelerations and jerks, and what
            user-written families report), name -> value.
    """

    max_torque_ratio: float | None
    relaxation_gap: float
    feasibility_residual: float
    feasibility_residual_dense: float
    checks: dict
    num_samples: int
    tolerance: float
    passed: bool
    max_velocity_ratio: float | None = None
    max_acceleration_ratio: float | None = None
    max_cartesian_speed: float | None = None
    max_cartesian_speed_ratio: float | None = None
    max_torque_rate_ratio: float | None = None
    max_jerk_ratio: float | None = None
    peak_jerk: float | None = None
    total_jerk: float | None = None
    jerk_penalty: float | None = None
    figures: dict = dataclasses.field(default_factory=dict)

    @property
    def start_acceleration(self) -> list:
        """q''(0) per joint, rad/s^2."""
        return self.figures["start_acceleration"]

    @property
    def end_acceleration(self) -> list:
        """q''(t_f) per joint, rad/s^2."""
        return self.figures["end_acceleration"]

    @property
    def worst(self):
        """The :class:`~drake_topt.constraints.base.LimitCheck` with the largest ratio."""
        return max(self.checks.values(), key=lambda c: c.max_ratio)

    def failures(self) -> list:
        """The checks over ``1 + tolerance``, worst first."""
        bad = [ch for ch in self.checks.values() if ch.max_ratio > 1.0 + self.tolerance]
        return sorted(bad, key=lambda c: -c.max_ratio)

    def as_dict(self) -> dict:
        out = {
            "passed": self.passed,
            "tolerance": self.tolerance,
            "max_torque_ratio": self.max_torque_ratio,
            "relaxation_gap": self.relaxation_gap,
            "feasibility_residual_Nm": self.feasibility_residual,
            "feasibility_residual_dense_Nm": self.feasibility_residual_dense,
            "num_samples": self.num_samples,
            "checks": {k: v.as_dict() for k, v in self.checks.items()},
        }
        for name in FIGURE_FIELDS:
            value = getattr(self, name)
            if value is not None:
                out[_JSON_KEYS.get(name, name)] = value
        out.update(self.figures)
        return out

    def __repr__(self):
        worst = self.worst
        torque = ("no torque limit" if self.max_torque_ratio is None
                  else f"max torque ratio {self.max_torque_ratio:.5f}")
        return (f"Verification({'passed' if self.passed else 'FAILED'}: {torque}, worst "
                f"{worst.name} {worst.max_ratio:.5f}, relaxation gap {self.relaxation_gap:.2e})")


def relaxation_gap(b, c) -> float:
    """max |c - sqrt(b)| / sqrt(b) over the points where b is not ~0."""
    b = np.maximum(np.asarray(b, float), 0.0)
    mask = b > 1e-9 * max(b.max(), 1e-300)
    if not np.any(mask):
        return 0.0
    root = np.sqrt(b[mask])
    return float(np.max(np.abs(c[mask] - root) / root))


def verify(robot, motion: DenseMotion, *, families, b, c, tau_plan, t_grid,
           tolerance: float = 1e-3, extra_figures=None, warn: bool = True) -> Verification:
    """Verify a dense motion against every family, and the relaxation and feasibility residuals.

    What is claimed, exactly: every family's limit holds to ``1 + tolerance`` at every sample of
    ``motion``. With the samples of :func:`sample_motion` (as :func:`drake_topt.plan` takes them)
    those are: ``per_segment`` per grid segment; every ``control_period`` s from the start (what a
    controller receives at that rate) where those are sparser than that; 16 per segment in the
    two segments at each end and T_seg 2^-k (k = 1..12) from each end; every break of the path;
    both sides of every Coulomb reversal; and for each family whose ratio is pointwise and cheap (torque, motor torque,
    velocity, acceleration), the largest ratio found by a search in time (a zoom to 4e-3 of the
    bracket) between the neighbours of every sampled local maximum above 0.99 whose parabola
    through its neighbours rises more than 1e-5 above it (and of its 4 largest local maxima).
    Between the samples nothing is proven: where the ratio is smooth (the torque is C0 and
    piecewise smooth in time, with kinks only at grid points, breaks and reversals, all
    sampled) the searched maxima are the supremum to about 1e-5; a peak narrower than the
    sample spacing that rises from below 0.99 is not searched. The torque rate is measured by
    finite differences of consecutive samples (a rate averaged over each sample interval)."""
    checks = {}
    for fam in families:
        check = fam.measure(motion)
        if check is not None:
            checks[check.name] = check
    tau_grid = motion.tau[motion.grid_index]
    residual = float(np.max(np.abs(tau_plan - tau_grid)))
    tau_interp = np.column_stack([np.interp(motion.t, t_grid, tau_plan[:, i])
                                  for i in range(tau_plan.shape[1])])
    residual_dense = float(np.max(np.abs(tau_interp - motion.tau)))
    figures = dict(extra_figures or {})
    for fam in families:
        figures.update(fam.figures(motion))
    named = {name: figures.pop(name) for name in FIGURE_FIELDS if name in figures}
    for family, field in _RATIO_FIELDS.items():  # the ratios the checks already measured
        if family in checks:
            named[field] = checks[family].max_ratio
    result = Verification(
        max_torque_ratio=checks["torque"].max_ratio if "torque" in checks else None,
        relaxation_gap=relaxation_gap(b, c),
        feasibility_residual=residual,
        feasibility_residual_dense=residual_dense,
        checks=checks,
        num_samples=motion.t.size,
        tolerance=tolerance,
        passed=all(ch.max_ratio <= 1.0 + tolerance for ch in checks.values()),
        figures=figures,
        **named,
    )
    if warn and not result.passed:
        warnings.warn("the planned trajectory exceeds its limits by more than "
                      f"{tolerance:.1e}: " + "; ".join(repr(ch) for ch in result.failures()),
                      PlanVerificationWarning, stacklevel=3)
    return result
