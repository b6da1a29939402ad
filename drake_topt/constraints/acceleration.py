"""Joint acceleration limits with the ramp profile of Section V, eq. (13).

Along q = h(s) the joint acceleration is linear in (a, b):

    q''(s) = h''(s) b + h'(s) a                                                     (13)

and is limited by a per-joint profile qdd_max_i(s) = f(s) qdd_max_i, with f a ramp shape
(:mod:`drake_topt.constraints.ramps`: the paper's linear ramp, or a power ramp whose traversal
time converges with the grid) or f = 1 without a ramp. A ramp makes the planned acceleration
exactly zero at both ends.

Rows are enforced at every grid point (the paper), at every segment midpoint and at every break
of the path inside a segment (a spline knot, where q'' has a kink) with the collocation's own
interpolants of a (linear) and b (quadratic) and the path's exact h', h'' there, so the returned
trajectory keeps the profile between grid points as well. Each row is divided by
the profile value at its point (by qdd_max where the profile is zero: those rows are equalities
q'' = 0, which with b = s'(0)^2 fixed pins a at the end, e.g. a_1 = 0 at rest).

Every side is a bound on s'' affine in s'^2, like the torque rows of the same point, so the grid
and midpoint sides that other rows of the point imply -- this family's or the torque's -- are left
out in ``TranscriptionProgram.finalize`` (:func:`~drake_topt.transcription.rows.reduce_pointwise`);
usually only one or two joints' sides can bind at a point. The feasible set is unchanged.

Dense measure: the ratio |q''| / (profile(s) + floor) with ``floor = ZERO_FLOOR * qdd_max``. The
floor keeps the zero-width band at s = 0 and s = 1 from turning round-off into an infinite ratio
(:func:`~drake_topt.constraints.base.band_check` counts any deviation from a zero-width band as
infinite); it is 1e-6 of the limit, far below anything physically meaningful.

Inside the two end segments of a rest-to-rest plan the ramp is measured against its value at the
first interior grid point (s_2, and s_{N-1} at the end). No motion that leaves rest in finite time
can follow a ramp that is linear in s down to s = 0: q'' ~ h' s'' <= K s with b(0) = 0 gives
b <= K s^2, i.e. s' <= sqrt(K) s, and s never leaves 0. The grid enforces the ramp at its points
and midpoints, q''(0) = 0 holds exactly (a_1 = b_1 = 0), and the time scaling of the end segment
(``time_law.REST_END_KAPPA``) lets s'' rise monotonically from 0 to its value at s_2, so |q''| stays
below the ramp's value at s_2 there.
"""

from __future__ import annotations

import copy

import numpy as np

from drake_topt.constraints.base import (ConstraintFamily, band_check, band_ratio_rows,
                                         joint_vector, margin_factors)
from drake_topt.constraints.ramps import LinearRamp, PowerRamp, ramp_from
from drake_topt.errors import InfeasiblePathError
from drake_topt.transcription.rows import (KnotRows, add_pointwise_family_rows,
                                           pointwise_entries, segment_entries)

__all__ = ["AccelerationLimits", "acceleration_profile", "ZERO_FLOOR", "LinearRamp", "PowerRamp"]

#: Absolute floor of the dense acceleration ratio, as a fraction of qdd_max (see module doc).
ZERO_FLOOR = 1e-6


def acceleration_profile(s, qdd_max, ramp=None) -> np.ndarray:
    """The limit profile qdd_max_i(s), shape (K, n), rad/s^2 (``ramp`` a shape, a pair (s_lo, s_hi)
    for the linear ramp, or None for the flat limit)."""
    ramp = ramp_from(ramp)
    s = np.asarray(s, float)
    f = np.ones_like(s) if ramp is None else ramp.fraction(s)
    return f[:, None] * np.asarray(qdd_max, float)[None, :]


class AccelerationLimits(ConstraintFamily):
    """|h'' b + h' a| <= qdd_max_i f(s) per joint, eq. (13).

    Args:
        robot: the :class:`~drake_topt.robot.Robot`.
        qdd_max: shape (n,), rad/s^2, > 0.
        ramp: a :class:`~drake_topt.constraints.ramps.LinearRamp` (the paper's) or
            :class:`~drake_topt.constraints.ramps.PowerRamp`, the pair ``(s_lo, s_hi)`` for the
            linear ramp, or None (flat profile).
    """

    name = "acceleration"
    builtin_per_joint = True

    @property
    def jerk_normalization(self):
        """qdd_max: the normalization of the ``jerk_penalty`` figure (15)."""
        return self.qdd_max
    pointwise_ratios = True
    integrable = True
    accepts_margins = True

    def __init__(self, robot, qdd_max, ramp=None, *, name: str = "acceleration"):
        self.joint_names = robot.joint_names
        self.qdd_max = joint_vector(robot, qdd_max, "acceleration_limits", positive=True)
        self.ramp = ramp_from(ramp)
        self.name = name
        self.end_points = None
        self.num_rows = 0

    def _scaled(self, s, dh, ddh):
        prof = acceleration_profile(s, self.qdd_max, self.ramp)
        zero = prof <= 0.0
        scale = np.where(zero, self.qdd_max[None, :], prof)
        bound = np.where(zero, 0.0, 1.0)
        return dh / scale, ddh / scale, bound

    def add_to(self, tp, data) -> None:
        dyn = data.dyn
        N, n = dyn.dh.shape
        self.end_points = (float(dyn.s[1]), float(dyn.s[-2]))
        ca, cb, bound = self._scaled(dyn.s, dyn.dh, dyn.ddh)
        g, gm = margin_factors(data, self.name)  # the repair's local tightening, else 1
        bound = bound * g
        entries = pointwise_entries(tp, 0, ca, cb, None)
        lo, hi = [-bound.ravel()], [bound.ravel()]
        rows = N * n
        mid = knot_rows = None
        if data.midpoint_rows:
            ca_m, cb_m, bound_m = self._scaled(data.mid.s, data.mid.dh, data.mid.ddh)
            bound_m = bound_m * gm
            mid = (ca_m, cb_m, None)
            seg = np.arange(N - 1)[:, None]
            r = rows + np.arange((N - 1) * n).reshape(N - 1, n)
            entries += segment_entries(tp, r, seg, 0.5, ca_m, cb_m, None)
            lo.append(-bound_m.ravel())
            hi.append(bound_m.ravel())
            rows += (N - 1) * n
            if data.knots is not None:  # the path's breaks inside segments, where q'' has a kink
                kseg, kth, kdyn = data.knots.seg, data.knots.theta, data.knots.dyn
                ca_k, cb_k, bound_k = self._scaled(kdyn.s, kdyn.dh, kdyn.ddh)
                bound_k = bound_k * gm[kseg]
                r = rows + np.arange(kseg.size * n).reshape(kseg.size, n)
                entries += segment_entries(tp, r, kseg[:, None], kth[:, None], ca_k, cb_k, None)
                knot_rows = KnotRows(rows, kseg, kth, 1.0 - kth, kth, (ca_k, cb_k, None))
                lo.append(-bound_k.ravel())
                hi.append(bound_k.ravel())
                rows += kseg.size * n
        # Pooled with the torque rows of the same point: most sides are implied by others.
        add_pointwise_family_rows(tp, self, rows, entries, lo, hi, (ca, cb, None), mid,
                                  knot_rows)

    def check_boundary_speeds(self, data) -> None:
        """With a ramp, q'' = h'' b + h' a = 0 at an end with b = speed^2 > 0 fixes a only when
        h'' is parallel to h' there."""
        if self.ramp is None:
            return
        for k, speed, what in data.boundaries():
            dh, ddh = data.dyn.dh[k], data.dyn.ddh[k]
            target = -ddh * speed**2
            a_ls = float(dh @ target / max(dh @ dh, 1e-300))
            residual = np.abs(dh * a_ls - target)
            if residual.max() > 1e-9 * max(np.abs(target).max(), 1e-300) + 1e-12:
                raise InfeasiblePathError(
                    f"acceleration_ramp makes the joint acceleration zero at s = "
                    f"{data.dyn.s[k]:.6g}, which with {what} = {speed:.6g} 1/s needs h''(s) "
                    "parallel to h'(s) there (not so on this path); plan that end from rest, or "
                    "pass acceleration_ramp=None", s=float(data.dyn.s[k]), constraint=self.name)

    def dense_limit(self, s) -> np.ndarray:
        """The profile plus the absolute floor at dense samples, shape (K, n); with a ramp, held
        at its value at the first and last interior grid points inside the end segments."""
        s = np.asarray(s, float)
        if self.ramp is not None and self.end_points is not None:
            s = np.clip(s, *self.end_points)
        return acceleration_profile(s, self.qdd_max, self.ramp) + ZERO_FLOOR * self.qdd_max

    def measure(self, motion):
        """Dense check of the returned trajectory's q'' against the profile (with the floor)."""
        lim = self.dense_limit(motion.s)
        return band_check(self.name, motion.vdot, -lim, lim, motion.s, motion.t, self.joint_names,
                          "rad/s^2")

    def ratios(self, motion):
        lim = self.dense_limit(motion.s)
        return band_ratio_rows(motion.vdot, -lim, lim)

    def describe(self) -> dict:
        ramp = None if self.ramp is None else {"shape": type(self.ramp).__name__,
                                               **vars(self.ramp)}
        return {"qdd_max_rad_per_s2": self.qdd_max.tolist(), "ramp": ramp}

    def toppra_form(self):
        """Toppra states a flat acceleration limit only: the ramp is left out on both sides."""
        if self.ramp is None:
            return self
        flat = copy.copy(self)
        flat.ramp, flat.end_points = None, None
        return flat

    def add_to_toppra(self, toppra, discretization) -> None:
        toppra.AddJointAccelerationLimit(-self.qdd_max, self.qdd_max, discretization)
