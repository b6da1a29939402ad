"""Torque limits: tau_lo <= a1 a + a2 b + a3 c + a4 <= tau_hi (N m, link side), eq. (2)/(10).

Enforced at every grid point (the paper), plus two refinements that keep the *returned* trajectory
within the limits between grid points:

* at every Coulomb reversal, where a joint's h' changes sign inside a segment, the torque jumps by
  2 Fc; the limit is enforced on both sides of the jump, at the crossing itself;
* at segment midpoints, with the collocation's own interpolants (the torque of a bang-bang
  switch bends between grid points);
* in a first or last segment that starts or ends at rest, at theta = 1/64, 1/16, 1/4, 1/2 from the
  resting end with s' = c_other sqrt(theta) (exact for constant s''): there s' grows like the
  square root of the distance, which the linear c of the other rows misses, and viscous friction
  would exceed the limit between the grid points (by O(sqrt(ds))).

Rows are scaled by the half-width of each joint's band so that every row is O(1).

Sides of the grid and midpoint rows that other rows of the same point imply are left out
(:func:`~drake_topt.transcription.family.dominated_sides`): all rows of one point bound the same
(s'', s'^2, s'), so each side is a bound on s'' affine in (s'^2, s'), and on the box of (s'^2, s')
that the speed limits and c^2 <= b imply most of them lie above another one everywhere (about three
quarters on a 6-joint arm). The feasible set, and so the optimum, is unchanged; the interior-point
solver has a quarter of the rows to factor.
"""

from __future__ import annotations

import numpy as np

from drake_topt.transcription.family import (PointwiseRows, band_check, lerp, pointwise_entries,
                                             segment_entries)

__all__ = ["TorqueLimits", "coulomb_crossings"]


def coulomb_crossings(dh):
    """Segments where a joint's path speed h'_i changes sign.

    Returns:
        (seg, joint, theta): shape (R,) each; the crossing is at s_j + theta ds_j (linear
        interpolation of h').
    """
    sg = np.sign(dh)
    seg, joint = np.nonzero(sg[:-1] * sg[1:] < 0)
    d0, d1 = dh[seg, joint], dh[seg + 1, joint]
    return seg, joint, d0 / (d0 - d1)


class TorqueLimits:
    """Link-side joint torque limits, shape (n,) each, N m.

    Args:
        lower, upper: torque band per joint, ``lower < upper``.
        coulomb: ``Fc`` (n,), N m, for the rows at Coulomb reversals (zeros: none).
        midpoints: also enforce the limits at segment midpoints.
        name: family name in reports.
    """

    def __init__(self, lower, upper, *, coulomb=None, midpoints: bool = True, name: str = "torque",
                 reduce: bool = True, mid_dynamics=None):
        self.lower = np.asarray(lower, float)
        self.upper = np.asarray(upper, float)
        self.coulomb = np.zeros_like(self.lower) if coulomb is None else np.asarray(coulomb, float)
        self.midpoints = midpoints
        self.name = name
        self.reduce = reduce
        self.mid_dynamics = mid_dynamics

    def _midpoint_coefficients(self, ca, cb, cc, offset, centre, half):
        """Scaled coefficients at the segment midpoints: the path dynamics evaluated there when
        given (exact where the path's third derivative jumps inside a segment, e.g. at a knot of a
        joint spline), else the linear interpolation of the grid values."""
        md = self.mid_dynamics
        if md is None:
            j = np.arange(ca.shape[0] - 1)
            return tuple(lerp(x, j, 0.5) for x in (ca, cb, cc, offset))
        return md.a1 / half, md.a2 / half, md.a3 / half, (md.a4 - centre) / half

    def add_to(self, tp, dyn) -> None:
        centre = 0.5 * (self.upper + self.lower)
        half = 0.5 * (self.upper - self.lower)
        ca, cb, cc = dyn.a1 / half, dyn.a2 / half, dyn.a3 / half
        offset = (dyn.a4 - centre) / half
        N, n = ca.shape
        entries = pointwise_entries(tp, 0, ca, cb, cc)
        lo, hi = [(-1.0 - offset).ravel()], [(1.0 - offset).ravel()]
        rows = N * n
        if self.midpoints:
            seg = np.arange(N - 1)[:, None]
            r = rows + np.arange((N - 1) * n).reshape(N - 1, n)
            ma, mb, mc, moff = self._midpoint_coefficients(ca, cb, cc, offset, centre, half)
            entries += segment_entries(tp, r, seg, 0.5, ma, mb, mc)
            lo.append((-1.0 - moff).ravel())
            hi.append((1.0 - moff).ravel())
            rows += (N - 1) * n
        if self.midpoints:
            for j, resting_end in ((0, tp.rest_start), (N - 2, tp.rest_end)):
                if not resting_end:
                    continue
                for dist in (1.0 / 64, 1.0 / 16, 0.25, 0.5):
                    theta = dist if j == 0 else 1.0 - dist
                    coef = lambda x: lerp(x, j, theta)  # noqa: E731
                    r = rows + np.arange(n)
                    entries += segment_entries(tp, r, j, theta, coef(ca), coef(cb), None)
                    # c at theta from the moving end's c: sqrt(dist) c_{other}
                    other = j + 1 if j == 0 else j
                    entries.append((r, np.full(n, tp.col(tp.C, other)), np.sqrt(dist) * coef(cc)))
                    lo.append(-1.0 - coef(offset))
                    hi.append(1.0 - coef(offset))
                    rows += n
        seg, joint, theta = coulomb_crossings(dyn.dh)
        keep = self.coulomb[joint] > 0
        seg, joint, theta = seg[keep], joint[keep], theta[keep]
        if seg.size:
            # Both sides of the jump: gravity interpolated, Coulomb term with either sign.
            gravity = (lerp(dyn.gravity, seg, theta[:, None])[np.arange(seg.size), joint]
                       - centre[joint]) / half[joint]
            fc = self.coulomb[joint] / half[joint]
            pick = lambda x: lerp(x, seg, theta[:, None])[np.arange(seg.size), joint]  # noqa: E731
            for sign in (1.0, -1.0):
                r = rows + np.arange(seg.size)
                entries += segment_entries(tp, r, seg, theta, pick(ca), pick(cb), pick(cc))
                lo.append(-1.0 - gravity - sign * fc)
                hi.append(1.0 - gravity - sign * fc)
                rows += seg.size
        self.num_crossings = int(seg.size)
        A = tp.sparse_rows(rows, entries)
        lo, hi = np.concatenate(lo), np.concatenate(hi)
        self.num_rows = int(lo.size)
        binding = tp.add_linear(A, lo, hi)
        if self.reduce:
            mid = (ma, mb, mc) if self.midpoints else None
            tp.add_pointwise_rows(PointwiseRows(binding, A, lo, hi, (ca, cb, cc), mid,
                                                done=lambda k: setattr(self, "num_rows", k)))

    def measure(self, motion, labels):
        """Dense check on the full-model torque of the returned trajectory."""
        return band_check(self.name, motion.tau, self.lower, self.upper, motion.s, motion.t, labels)
