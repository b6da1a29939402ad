"""Joint acceleration limits with the ramp profile of Section V, eq. (13).

Along q = h(s) the joint acceleration is linear in (a, b):

    q''(s) = h''(s) b + h'(s) a                                                     (13)

and is limited by a per-joint profile qdd_max_i(s): with a ramp (s_lo, s_hi) it rises linearly
from 0 at s = 0 to qdd_max_i at s_lo, stays there until s_hi and falls linearly to 0 at s = 1, so
the planned acceleration is exactly zero at both ends. Without a ramp it is the constant qdd_max.

Rows are enforced at every grid point (the paper) and at every segment midpoint with the
collocation's own interpolants of a (linear) and b (quadratic) and the path's exact h', h'' there,
so the returned trajectory keeps the profile between grid points as well. Each row is divided by
the profile value at its point (by qdd_max where the profile is zero: those rows are equalities
q'' = 0, which with b = s'(0)^2 fixed pins a at the end, e.g. a_1 = 0 at rest).

Every side is a bound on s'' affine in s'^2, like the torque rows of the same point, so with
``reduce`` (default) the grid and midpoint sides that other rows of the point imply -- this
family's or the torque's -- are left out in ``TranscriptionProgram.finalize``
(:func:`~drake_topt.transcription.family.reduce_pointwise`); usually only one or two joints' sides
can bind at a point. The feasible set is unchanged.

Dense measure: the ratio |q''| / (profile(s) + floor) with ``floor = ZERO_FLOOR * qdd_max``. The
floor keeps the zero-width band at s = 0 and s = 1 from turning round-off into an infinite ratio
(:func:`~drake_topt.transcription.family.band_check` counts any deviation from a zero-width band as
infinite); it is 1e-6 of the limit, far below anything physically meaningful.

Inside the two end segments of a rest-to-rest plan the ramp is measured against its value at the
first interior grid point (s_2, and s_{N-1} at the end). No motion that leaves rest in finite time
can follow a ramp that is linear in s down to s = 0: q'' ~ h' s'' <= K s with b(0) = 0 gives
b <= K s^2, i.e. s' <= sqrt(K) s, and s never leaves 0. The grid enforces the ramp at its points
and midpoints, q''(0) = 0 holds exactly (a_1 = b_1 = 0), and the time scaling of the end segment
(``time_law.REST_END_KAPPA``) lets s'' rise monotonically from 0 to its value at s_2, so |q''| stays
below the ramp's value at s_2 there. A consequence of the same fact: the traversal time of a ramped
rest-to-rest plan grows like log(N s_lo) / sqrt(K) with the grid (slowly; see the sweep).
"""

from __future__ import annotations

import numpy as np

from drake_topt.transcription.family import (PointwiseRows, band_check, pointwise_entries,
                                             segment_entries)

__all__ = ["AccelerationLimits", "acceleration_profile", "ZERO_FLOOR"]

#: Absolute floor of the dense acceleration ratio, as a fraction of qdd_max (see module doc).
ZERO_FLOOR = 1e-6


def ramp_factor(s, ramp) -> np.ndarray:
    """Fraction of qdd_max allowed at path positions ``s`` (shape (K,)): 1 without a ramp."""
    s = np.asarray(s, float)
    if ramp is None:
        return np.ones_like(s)
    s_lo, s_hi = ramp
    return np.clip(np.minimum(s / s_lo, (1.0 - s) / (1.0 - s_hi)), 0.0, 1.0)


def acceleration_profile(s, qdd_max, ramp=None) -> np.ndarray:
    """The limit profile qdd_max_i(s), shape (K, n), rad/s^2 (``ramp`` = (s_lo, s_hi) or None)."""
    return ramp_factor(s, ramp)[:, None] * np.asarray(qdd_max, float)[None, :]


class AccelerationLimits:
    """|h'' b + h' a| <= qdd_max_i(s) per joint, eq. (13).

    Args:
        qdd_max: shape (n,), rad/s^2, > 0.
        ramp: ``(s_lo, s_hi)`` with 0 < s_lo < s_hi < 1 for the ramp profile, or None (flat).
        mid: :class:`~drake_topt.path.PathSamples` of the path at the segment midpoints, or None
            for grid points only.
        name: family name in reports.
    """

    def __init__(self, qdd_max, ramp=None, *, mid=None, name: str = "acceleration",
                 reduce: bool = True):
        self.qdd_max = np.asarray(qdd_max, float)
        self.reduce = reduce
        self.ramp = None if ramp is None else (float(ramp[0]), float(ramp[1]))
        self.mid = mid
        self.name = name

    def _scaled(self, s, dh, ddh):
        prof = acceleration_profile(s, self.qdd_max, self.ramp)
        zero = prof <= 0.0
        scale = np.where(zero, self.qdd_max[None, :], prof)
        bound = np.where(zero, 0.0, 1.0)
        return dh / scale, ddh / scale, bound

    def add_to(self, tp, dyn) -> None:
        N, n = dyn.dh.shape
        self.end_points = (float(dyn.s[1]), float(dyn.s[-2]))
        ca, cb, bound = self._scaled(dyn.s, dyn.dh, dyn.ddh)
        entries = pointwise_entries(tp, 0, ca, cb, None)
        lo, hi = [-bound.ravel()], [bound.ravel()]
        rows = N * n
        mid = None
        if self.mid is not None:
            ca_m, cb_m, bound_m = self._scaled(self.mid.s, self.mid.dh, self.mid.ddh)
            mid = (ca_m, cb_m, None)
            seg = np.arange(N - 1)[:, None]
            r = rows + np.arange((N - 1) * n).reshape(N - 1, n)
            entries += segment_entries(tp, r, seg, 0.5, ca_m, cb_m, None)
            lo.append(-bound_m.ravel())
            hi.append(bound_m.ravel())
            rows += (N - 1) * n
        A = tp.sparse_rows(rows, entries)
        lo, hi = np.concatenate(lo), np.concatenate(hi)
        self.num_rows = int(lo.size)
        binding = tp.add_linear(A, lo, hi)
        if self.reduce:
            # Pooled with the torque rows of the same point: most sides are implied by others.
            tp.add_pointwise_rows(PointwiseRows(binding, A, lo, hi, (ca, cb, None), mid,
                                                done=lambda k: setattr(self, "num_rows", k)))

    def dense_limit(self, s) -> np.ndarray:
        """The profile plus the absolute floor at dense samples, shape (K, n); with a ramp, held
        at its value at the first and last interior grid points inside the end segments."""
        s = np.asarray(s, float)
        if self.ramp is not None and hasattr(self, "end_points"):
            s = np.clip(s, *self.end_points)
        return acceleration_profile(s, self.qdd_max, self.ramp) + ZERO_FLOOR * self.qdd_max

    def measure(self, motion, labels):
        """Dense check of the returned trajectory's q'' against the profile (with the floor)."""
        lim = self.dense_limit(motion.s)
        return band_check(self.name, motion.vdot, -lim, lim, motion.s, motion.t, labels)

    def figures(self, motion) -> dict:
        check = self.measure(motion, [str(i) for i in range(self.qdd_max.size)])
        return {"max_acceleration_ratio": check.max_ratio}
