"""Verification of a plan against the complete model (1), densely in time.

The torque of the *returned trajectory* is recomputed with Drake's recursive inverse dynamics plus
friction (:func:`~drake_topt.path_dynamics.inverse_dynamics`), independently of the coefficients
a1..a4, at several samples per segment (grid points included), and every constraint family measures
its own limit on those samples. Also reported: the relaxation gap max |c - sqrt(b)| / sqrt(b) and
the paper's dynamic-feasibility residual tau_d - tau_feas (Section IV).
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from drake_topt.path_dynamics import inverse_dynamics

__all__ = ["DenseMotion", "Verification", "sample_motion", "motion_at", "verify", "PlanVerificationWarning",
           "FIGURE_FIELDS"]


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


def sample_motion(robot, trajectory, time_scaling, path, t_grid, *, per_segment: int = 4) -> DenseMotion:
    """Sample the returned trajectory ``per_segment`` times per grid segment (grid points included),
    at every break of the path (a knot of a joint spline, where the torque and q'' have a kink and
    can peak between the regular samples) and on both sides of every Coulomb reversal (where a
    joint's h' changes sign and its torque jumps by 2 Fc; the two samples are
    :data:`REVERSAL_OFFSET` of the sample interval from the crossing).

    ``trajectory`` is h(u(t)) for the ``path`` h and the ``time_scaling`` u(t); where both have
    derivatives the samples are composed from them (the same values, fewer evaluations), else the
    trajectory's own derivatives are evaluated. The sample times are increasing; ``grid_index``
    locates the grid points among them.
    """
    frac = np.arange(per_segment) / per_segment
    t = (t_grid[:-1, None] + np.diff(t_grid)[:, None] * frac[None, :]).ravel()
    t = np.append(t, t_grid[-1])
    u0, u1 = path.parameter_interval
    derivatives = (_Derivatives(path, time_scaling) if path.trajectory.has_derivative()
                   and time_scaling.has_derivative() else None)
    composed = _composed(path, time_scaling, t, derivatives)
    if composed is not None:  # the composition must be the trajectory given (spot check)
        probe = np.unique(np.linspace(0, t.size - 1, 5).astype(int))
        q_probe = _values(trajectory, t[probe])
        if not np.allclose(composed[0][probe], q_probe, rtol=1e-9, atol=1e-9):
            composed = None

    def evaluate(t):
        """(q, v, vdot, jerk or None, s, sgn h'(s)) at times ``t``. The sign is the direction of
        motion along the path: sgn(q') while moving, and its one-sided limit at a start or end
        at rest, where Coulomb friction acts as the motion begins."""
        if composed is not None:
            q, v, vdot, jerk, u, dh_du = _composed(path, time_scaling, t, derivatives)
            return q, v, vdot, jerk, (u - u0) / (u1 - u0), np.sign(dh_du)  # ds/du > 0
        s = (_values(time_scaling, t)[:, 0] - u0) / (u1 - u0)
        return (_values(trajectory, t), _values(trajectory.MakeDerivative(1), t),
                _values(trajectory.MakeDerivative(2), t), None, s,
                np.sign(path.evaluate(np.clip(s, 0.0, 1.0)).dh))

    if composed is not None:
        q, v, vdot, jerk, u, dh_du = composed
        regular = (q, v, vdot, jerk, (u - u0) / (u1 - u0), np.sign(dh_du))
    else:
        regular = evaluate(t)
    extra = _path_event_times(path, time_scaling, t, regular[4], regular[5], derivatives)
    if extra.size:
        added = evaluate(extra)
        order = np.argsort(np.concatenate([t, extra]), kind="stable")
        t = np.concatenate([t, extra])[order]
        regular = tuple(None if a is None else np.concatenate([a, b])[order]
                        for a, b in zip(regular, added))
    q, v, vdot, jerk, s, sign = regular
    tau = inverse_dynamics(robot, q, v, vdot, friction=True, coulomb_sign=sign)
    grid_index = np.searchsorted(t, t_grid)
    return DenseMotion(t, s, q, v, vdot, tau, sign, grid_index, jerk)


def motion_at(robot, trajectory, time_scaling, path, t) -> DenseMotion:
    """The returned motion at exactly the times ``t`` (increasing, s): q, q', q'' and the jerk
    from the trajectory (composed from the path and the time scaling where both have
    derivatives), the torque (1) of that motion with the Coulomb sign sgn h'(s) (its one-sided
    limit at a rest end), and s. No samples are added; ``grid_index`` is empty. This is what a
    controller that receives the motion at those times is sent."""
    t = np.asarray(t, float)
    u0, u1 = path.parameter_interval
    derivatives = (_Derivatives(path, time_scaling) if path.trajectory.has_derivative()
                   and time_scaling.has_derivative() else None)
    composed = _composed(path, time_scaling, t, derivatives)
    if composed is not None:
        q, v, vdot, jerk, u, dh_du = composed
        s, sign = (u - u0) / (u1 - u0), np.sign(dh_du)
    else:
        s = (_values(time_scaling, t)[:, 0] - u0) / (u1 - u0)
        q, v, vdot = (_values(trajectory, t), _values(trajectory.MakeDerivative(1), t),
                      _values(trajectory.MakeDerivative(2), t))
        jerk, sign = None, np.sign(path.evaluate(np.clip(s, 0.0, 1.0)).dh)
    tau = inverse_dynamics(robot, q, v, vdot, friction=True, coulomb_sign=sign)
    return DenseMotion(t, s, q, v, vdot, tau, sign, np.zeros(0, dtype=int), jerk)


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
    regular sample or of each other; shape (E,), sorted. ``d``: the :class:`_Derivatives` of the
    path and the time scaling, or None (they have no derivatives)."""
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
    zero = sign == 0
    zero[[0, -1]] = False
    left = np.flatnonzero(np.any(zero[1:-1] & (sign[:-2] != 0), axis=1)) + 1
    right = np.flatnonzero(np.any(zero[1:-1] & (sign[2:] != 0), axis=1)) + 1
    extra += [t[left] - REVERSAL_OFFSET * (t[left] - t[left - 1]),
              t[right] + REVERSAL_OFFSET * (t[right + 1] - t[right])]
    if not any(e.size for e in extra):
        return np.zeros(0)
    # Leave out an added time that (nearly) repeats another sample: dt would vanish in rate checks.
    extra = np.sort(np.concatenate(extra))
    tol = 1e-12 * max(t[-1] - t[0], 1e-300)
    extra = extra[np.concatenate([[True], np.diff(extra) > tol])]
    k = np.clip(np.searchsorted(t, extra), 1, t.size - 1)
    return extra[np.minimum(np.abs(t[k] - extra), np.abs(t[k - 1] - extra)) > tol]


#: Figures the families report that are explicit fields of :class:`Verification`.
FIGURE_FIELDS = ("max_velocity_ratio", "max_acceleration_ratio", "max_cartesian_speed",
                 "max_cartesian_speed_ratio", "max_torque_rate_ratio", "peak_jerk", "total_jerk",
                 "jerk_penalty")
#: Families whose check's ratio is an explicit field of :class:`Verification`.
_RATIO_FIELDS = {"velocity": "max_velocity_ratio", "acceleration": "max_acceleration_ratio",
                 "cartesian_speed": "max_cartesian_speed_ratio",
                 "torque_rate": "max_torque_rate_ratio"}
#: JSON keys of the fields that carry a unit.
_JSON_KEYS = {"max_cartesian_speed": "max_cartesian_speed_m_per_s",
              "peak_jerk": "peak_jerk_rad_per_s3", "total_jerk": "total_jerk_rad_per_s2"}


@dataclasses.dataclass(frozen=True, eq=False)
class Verification:
    """The verification record of one plan.

    Attributes:
        max_torque_ratio: max over dense samples and joints of |tau_feas| / limit (1 = on it).
        relaxation_gap: max |c - sqrt(b)| / sqrt(b) over grid points with b > 0.
        feasibility_residual: max |tau_d - tau_feas| at the grid points, N m (Section IV: 0).
        feasibility_residual_dense: the same between grid points against the linear interpolation
            of tau_d (the interpolation error of the torque trajectory), N m.
        checks: per constraint family name, a :class:`~drake_topt.constraints.base.LimitCheck`.
        num_samples: dense samples used.
        tolerance: allowed relative excess over a limit for ``passed``.
        passed: every family within ``1 + tolerance``.
        max_velocity_ratio, max_acceleration_ratio, max_cartesian_speed_ratio,
        max_torque_rate_ratio: the dense ratio of that family (``None`` when it is not planned).
        max_cartesian_speed: m/s (``None`` without a Cartesian speed limit).
        peak_jerk: max |d^3 q / dt^3| over samples and joints, rad/s^3.
        total_jerk: sum over joints of the total variation of q'', rad/s^2.
        jerk_penalty: sum |Delta q''| / qdd_max over the grid (``None`` without the penalty).
        figures: every other figure (per-joint jerks, end accelerations and jerks, and what
            user-written families report), name -> value.
    """

    max_torque_ratio: float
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
        return (f"Verification({'passed' if self.passed else 'FAILED'}: max torque ratio "
                f"{self.max_torque_ratio:.5f}, worst {worst.name} {worst.max_ratio:.5f}, "
                f"relaxation gap {self.relaxation_gap:.2e})")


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
    """Verify a dense motion against every family, and the relaxation and feasibility residuals."""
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
        max_torque_ratio=checks["torque"].max_ratio if "torque" in checks else float("nan"),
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
