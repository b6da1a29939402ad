"""Torque limits: tau_lo <= a1 a + a2 b + a3 c + a4 <= tau_hi (N m, link side), eq. (2)/(10).

Enforced at every grid point (the paper), plus refinements that keep the *returned* trajectory
within the limits between grid points (with ``PlanOptions.midpoint_rows``, the default):

* at every Coulomb reversal, where a joint's h' changes sign inside a segment, the torque jumps by
  2 Fc; the limit is enforced on both sides of the jump, at the crossing itself;
* at segment midpoints, with the collocation's own interpolants (the torque of a bang-bang
  switch bends between grid points);
* in a first or last segment that starts or ends at rest, at theta = 2^-k (k = 1 .. 10) from the
  resting end (:data:`REST_ROW_DISTANCES`) with s' = c_other sqrt(theta) (exact for constant
  s''): there s' grows like the square root of the distance, which the linear c of the other
  rows misses, and viscous friction would exceed the limit between the grid points (by
  O(sqrt(ds))).
* at every break of the path inside a segment (a knot of a joint spline, where h''' jumps), with
  the path's exact coefficients there: the torque has a kink at a knot and can peak on it
  (:class:`~drake_topt.constraints.base.KnotDynamics`).

Rows are scaled by the half-width of each joint's band so that every row is O(1).

The viscous term a3 c uses the relaxed speed c <= sqrt(b) (c^2 <= b); the returned motion moves at
sqrt(b). On the side of a row where a larger c makes the row harder (the upper side for a3 > 0, the
lower for a3 < 0) a solver may therefore lower c below sqrt(b) to gain time, and the motion breaks
the limit. In ``plan()``'s relaxation repair (``data.tangent``) the family adds, at the points
it names, that side once more with sqrt(b) bounded from above by its tangent at the previous
solution b0, sqrt(b) <= sqrt(b0) + (b - b0) / (2 sqrt(b0)): every motion that satisfies those rows
satisfies the limit with s' = sqrt(b) (a convex-concave step; see :mod:`drake_topt.repair`).

Sides of the grid and midpoint rows that other rows of the same point imply are left out
(:func:`~drake_topt.transcription.rows.dominated_sides`): all rows of one point bound the same
(s'', s'^2, s'), so each side is a bound on s'' affine in (s'^2, s'), and on the box of (s'^2, s')
that the speed limits and c^2 <= b imply most of them lie above another one everywhere (about three
quarters on a 6-joint arm). The feasible set, and so the optimum, is unchanged; the interior-point
solver has a quarter of the rows to factor.

In a plan of a given duration with ``objective="torque_reserve"`` (``tp.load_fraction`` set by
:class:`~drake_topt.transcription.objective.DurationObjective`) every row above, the relaxation
repair's tangent rows included, holds the band scaled by the load fraction alpha that the program
minimizes, alpha tau_lower <= tau <= alpha tau_upper: one row per side, linear in alpha, left out
of the pooled reduction (which knows no alpha), so that program has about four times the torque
rows.
"""

from __future__ import annotations

import numpy as np

from drake_topt.constraints.base import (ConstraintFamily, band_check, band_ratio_rows, joint_band,
                                         margin_factors)
from drake_topt.errors import InfeasiblePathError
from drake_topt.transcription.rows import (KnotRows, add_pointwise_family_rows, lerp,
                                           pointwise_entries, segment_entries)

__all__ = ["TorqueLimits", "coulomb_crossings", "coulomb_reversal_rows"]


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


def coulomb_reversal_rows(dh):
    """Where and with which Coulomb sign the torque must hold on either side of a reversal of a
    joint's path speed h'_i: inside a segment where h'_i changes sign (both signs, at the
    crossing of :func:`coulomb_crossings`), and at an interior grid point where h'_i is exactly
    zero (a spline's slope at a peak waypoint, a symmetric path's middle), where the grid row
    has no Coulomb term: there the sign of the nonzero neighbour on each side (the ends of a run
    of zeros; inside it the joint does not move).

    Returns:
        (seg, joint, theta, sign): shape (R,) each, one row each at s_j + theta ds_j.
    """
    seg, joint, theta = coulomb_crossings(dh)
    out = [np.repeat(seg, 2), np.repeat(joint, 2), np.repeat(theta, 2),
           np.tile([1.0, -1.0], seg.size)]
    sg = np.sign(dh)
    zero = sg[1:-1] == 0  # interior points only: stationary ends are handled by the planner
    for neighbour in (sg[:-2], sg[2:]):  # the point before, the point after
        k, i = np.nonzero(zero & (neighbour != 0))
        out[0] = np.append(out[0], k + 1)
        out[1] = np.append(out[1], i)
        out[2] = np.append(out[2], np.zeros(k.size))
        out[3] = np.append(out[3], neighbour[k, i])
    return out[0].astype(int), out[1].astype(int), out[2].astype(float), out[3].astype(float)


#: Where the rows of a first or last segment that starts or ends at rest hold, as fractions of
#: the segment from the resting end: 2^-k, k = 1 .. 10 (the torque can peak strictly inside such
#: a segment, where s' grows like the square root of the distance while s'' is still near its
#: end value: 1.005 of a PUMA 560 limit at theta ~ 1/170 with rows at 1/64 .. 1/2 only).
REST_ROW_DISTANCES = tuple(2.0 ** -np.arange(1, 11))


def _rest_end_c(j, theta):
    """In a segment j that starts (j = 0) or ends (j = N - 2) at rest, s' at s_j + theta ds_j
    grows like the square root of the distance from the resting end: sqrt(distance) times the
    moving end's c (exact for constant s''), where the linear c of the other rows falls short
    and viscous friction would exceed the limit by O(sqrt(ds)). Returns (the moving end's grid
    index, that factor)."""
    j, theta = np.asarray(j), np.asarray(theta, float)
    start = j == 0
    return np.where(start, j + 1, j), np.sqrt(np.where(start, theta, 1.0 - theta))


def _add_load_fraction_rows(tp, A, lo, hi, d) -> int:
    """Rows ``lo <= A x <= hi`` of a torque band, whose torque in units of the band's half-width
    is ``A x + d`` (so the band is [L, U] = [lo + d, hi + d] there), as
    ``alpha L <= A x + d <= alpha U`` with the load fraction alpha (column ``tp.load_fraction``):
    one row per finite side, linear in alpha. Not pooled with the other families' rows (their
    reduction does not know alpha). Returns the number of rows added."""
    import scipy.sparse as sp

    A = sp.csr_matrix(A)
    added = 0
    for bound, upper in ((hi, True), (lo, False)):
        rows = np.flatnonzero(np.isfinite(bound))
        if rows.size == 0:
            continue
        limit = bound[rows] + d[rows]  # U or L
        where = (np.arange(rows.size), np.full(rows.size, tp.load_fraction))
        alpha = sp.csr_matrix((-limit, where), shape=(rows.size, A.shape[1]))
        inf = np.full(rows.size, np.inf)
        tp.add_linear(A[rows] + alpha, -inf if upper else -d[rows], -d[rows] if upper else inf)
        added += rows.size
    return added


class TorqueLimits(ConstraintFamily):
    """Link-side joint torque limits of model (1), N m.

    Args:
        robot: the :class:`~drake_topt.robot.Robot` (joint count, names, Coulomb friction).
        lower, upper: torque band per joint, shape (n,), N m, link side, ``lower < upper``;
            default the robot's effort limits.
        name: family name in reports.
    """

    name = "torque"
    builtin_per_joint = True
    toppra_torque = True
    unit = "N m"  # of the measured values (link side)
    uses_relaxed_speed = True
    pointwise_ratios = True
    integrable = True
    accepts_margins = True

    def __init__(self, robot, lower=None, upper=None, *, name: str = "torque"):
        self.joint_names = robot.joint_names
        self.coulomb = np.asarray(robot.coulomb, float)
        self.lower, self.upper = joint_band(
            robot, robot.torque_lower if lower is None else lower,
            robot.torque_upper if upper is None else upper, "torque")
        self.name = name
        self.num_rows = 0
        self.num_crossings = 0
        self.num_tangent_rows = 0

    # ------------------------------------------------------------------ rows
    def _coefficients(self, dyn):
        """Rows scaled by the band half-width: (ca, cb, cc, offset) with offset the scaled a4."""
        centre = 0.5 * (self.upper + self.lower)
        half = 0.5 * (self.upper - self.lower)
        return dyn.a1 / half, dyn.a2 / half, dyn.a3 / half, (dyn.a4 - centre) / half

    def add_to(self, tp, data) -> None:
        dyn = data.dyn
        ca, cb, cc, offset = self._coefficients(dyn)
        N, n = ca.shape
        entries = pointwise_entries(tp, 0, ca, cb, cc)
        # the repair's local tightening and PlanOptions.row_margin, else 1
        g, gm = margin_factors(data, self.name, row_margin=True)
        lo, hi = [(-g - offset).ravel()], [(g - offset).ravel()]
        rows = N * n
        mid = None
        if data.midpoint_rows:
            seg = np.arange(N - 1)[:, None]
            r = rows + np.arange((N - 1) * n).reshape(N - 1, n)
            ma, mb, mc, moff = self._coefficients(data.mid)
            entries += segment_entries(tp, r, seg, 0.5, ma, mb, mc)
            lo.append((-gm - moff).ravel())
            hi.append((gm - moff).ravel())
            rows += (N - 1) * n
            mid = (ma, mb, mc)
            ends = [j for j, resting in ((0, tp.rest_start), (N - 2, tp.rest_end)) if resting]
            if ends:  # every distance of every resting end at once (n rows per distance)
                dist = np.asarray(REST_ROW_DISTANCES, float)
                j = np.repeat(ends, dist.size)[:, None]
                theta = np.concatenate([dist if e == 0 else 1.0 - dist for e in ends])[:, None]
                r = rows + np.arange(j.size * n).reshape(j.size, n)
                coef = lambda x: lerp(x, j[:, 0], theta)  # noqa: E731  (J, n) each
                entries += segment_entries(tp, r, j, theta, coef(ca), coef(cb), None)
                other, w = _rest_end_c(j, theta)
                entries.append((r, tp.col(tp.C, other), w * coef(cc)))
                lo.append((-gm[j[:, 0]] - coef(offset)).ravel())
                hi.append((gm[j[:, 0]] - coef(offset)).ravel())
                rows += j.size * n
        knots = knot_rows = None
        if data.midpoint_rows and data.knots is not None:
            kseg, kth = data.knots.seg, data.knots.theta
            ka, kb, kc, koff = self._coefficients(data.knots.dyn)
            r = rows + np.arange(kseg.size * n).reshape(kseg.size, n)
            wc0, wc1 = 1.0 - kth, kth.copy()  # the weights of c_j, c_{j+1} in the rows' c
            # In a segment that starts or ends at rest s' is not linear in s (_rest_end_c).
            rest = ((kseg == 0) & tp.rest_start) | ((kseg == N - 2) & tp.rest_end)
            entries += segment_entries(tp, r[~rest], kseg[~rest, None], kth[~rest, None],
                                       ka[~rest], kb[~rest], kc[~rest])
            if np.any(rest):
                j, th = kseg[rest], kth[rest]
                entries += segment_entries(tp, r[rest], j[:, None], th[:, None], ka[rest],
                                           kb[rest], None)
                other, w = _rest_end_c(j, th)
                cols = np.broadcast_to(tp.col(tp.C, other)[:, None], r[rest].shape)
                entries.append((r[rest], cols, w[:, None] * kc[rest]))
                wc0[rest] = np.where(j == 0, 0.0, w)
                wc1[rest] = np.where(j == 0, w, 0.0)
            knot_rows = KnotRows(rows, kseg, kth, wc0, wc1, (ka, kb, kc))
            lo.append((-gm[kseg] - koff).ravel())
            hi.append((gm[kseg] - koff).ravel())
            rows += kseg.size * n
            knots = (kseg, kth, ka, kb, kc, koff)
        coulomb = self.coulomb if data.friction else np.zeros_like(self.coulomb)
        rev = data.reversals
        if rev is not None:  # the exact crossings and coefficients (path_data)
            seg, joint, theta, side = rev.seg, rev.joint, rev.theta, rev.sign
            ra, rb, rc, _ = self._coefficients(rev.dyn)
            rg = rev.dyn.gravity
        else:
            seg, joint, theta, side = coulomb_reversal_rows(dyn.dh)
            ra, rb, rc, rg = (lerp(x, seg, theta[:, None]) for x in (ca, cb, cc, dyn.gravity))
        keep = coulomb[joint] > 0
        seg, joint, theta, side = seg[keep], joint[keep], theta[keep], side[keep]
        ra, rb, rc, rg = ra[keep], rb[keep], rc[keep], rg[keep]
        if seg.size:
            centre = 0.5 * (self.upper + self.lower)
            half = 0.5 * (self.upper - self.lower)
            # Each side of the jump: gravity there, the Coulomb term with that side's sign.
            gravity = (rg[np.arange(seg.size), joint] - centre[joint]) / half[joint]
            fc = coulomb[joint] / half[joint]
            pa, pb, pc = (x[np.arange(seg.size), joint] for x in (ra, rb, rc))
            r = rows + np.arange(seg.size)
            entries += segment_entries(tp, r, seg, theta, pa, pb, pc)
            lo.append(-gm[seg, 0] - gravity - side * fc)
            hi.append(gm[seg, 0] - gravity - side * fc)
            rows += seg.size
        self.num_crossings = int(seg.size)  # one-sided rows at reversals
        if data.tangent is not None:
            tangent_sites = [(np.minimum(k, N - 2), np.where(k == N - 1, 1.0, 0.0), ca[k], cb[k],
                              cc[k], offset[k]) for k in [np.flatnonzero(data.tangent.points)]]
            if mid is not None:
                j = np.flatnonzero(data.tangent.points[:-1] | data.tangent.points[1:])
                tangent_sites.append((j, np.full(j.size, 0.5), mid[0][j], mid[1][j], mid[2][j],
                                      moff[j]))
            if knots is not None:
                kseg, kth, ka, kb, kc, koff = knots
                near = data.tangent.points[kseg] | data.tangent.points[kseg + 1]
                tangent_sites.append((kseg[near], kth[near], ka[near], kb[near], kc[near],
                                      koff[near]))
            if seg.size:
                near = data.tangent.points[seg] | data.tangent.points[seg + 1]
                full = lambda x: np.where(np.arange(n)[None, :] == joint[near, None],  # noqa
                                          x[near, None], 0.0)
                tangent_sites.append((seg[near], theta[near], full(pa), full(pb), full(pc),
                                      full(gravity + side * fc)))
            self._add_tangent_rows(tp, data, tangent_sites)
        if tp.load_fraction is not None:
            # A torque-reserve plan: every row with the load fraction alpha. The rows of a grid
            # point, a midpoint, a rest row or a knot come one per joint (in joint order, n at a
            # time), the reversal rows one each for their ``joint``.
            joints = np.concatenate([np.arange(rows - seg.size) % n, joint])
            lo, hi = np.concatenate(lo), np.concatenate(hi)
            # The constant torque of each row in units of its band's half-width: lo = -g - off,
            # hi = g - off with off = (a4 - centre) / half.
            d = -0.5 * (lo + hi) + (self._centre() / self._half())[joints]
            self.num_rows = _add_load_fraction_rows(tp, tp.sparse_rows(rows, entries), lo, hi, d)
            return
        add_pointwise_family_rows(tp, self, rows, entries, lo, hi, (ca, cb, cc), mid, knot_rows)

    def _centre(self):
        return 0.5 * (self.upper + self.lower)

    def _half(self):
        return 0.5 * (self.upper - self.lower)

    def _add_tangent_rows(self, tp, data, sites) -> None:
        """The harder side of the rows at ``sites`` [(seg, theta, ca, cb, cc, offset)] with the
        viscous term a3 sqrt(b) bounded by the tangent of sqrt(b) at the previous solution."""
        tangent = data.tangent
        ds = data.grid.ds
        entries, lo, hi, consts, rows = [], [], [], [], 0
        for seg, theta, ca, cb, cc, off in sites:
            if seg.size == 0:
                continue
            b0 = tangent.b_at(ds, seg, theta)[:, None]
            r0 = np.sqrt(np.maximum(b0, tangent.floor))
            active = np.abs(cc) > 0
            r = rows + np.arange(seg.size * ca.shape[1]).reshape(ca.shape)
            entries += segment_entries(tp, r, seg[:, None], theta[:, None], ca,
                                       cb + cc / (2.0 * r0), None)
            # ca A + (cb + cc / (2 r0)) B + cc r0 / 2 + off within [-1, 1] on the harder side only
            const = off + 0.5 * cc * r0
            hi.append(np.where(active & (cc > 0), 1.0 - const, np.inf).ravel())
            lo.append(np.where(active & (cc < 0), -1.0 - const, -np.inf).ravel())
            consts.append(np.broadcast_to(const, ca.shape).ravel())
            rows += ca.size
        if not rows:
            return
        A = tp.sparse_rows(rows, entries)
        lo, hi = np.concatenate(lo), np.concatenate(hi)
        keep = np.isfinite(lo) | np.isfinite(hi)
        if tp.load_fraction is not None:  # with the load fraction alpha (see add_to)
            n = self.lower.size
            d = np.concatenate(consts) + np.tile(self._centre() / self._half(), rows // n)
            self.num_tangent_rows = _add_load_fraction_rows(tp, A[keep], lo[keep], hi[keep],
                                                            d[keep])
            return
        if np.any(keep):
            tp.add_linear(A[keep], lo[keep], hi[keep])
        self.num_tangent_rows = int(keep.sum())

    def relaxation_error(self, data, b, c):
        """|a3_i| (sqrt(b) - c) over the band half-width, largest over the joints, at each grid
        point (N,): the change of the viscous term between the solver's s' = c and the returned
        motion's sqrt(b)."""
        _, _, cc, _ = self._coefficients(data.dyn)
        gap = np.maximum(np.sqrt(np.maximum(b, 0.0)) - c, 0.0)
        return np.max(np.abs(cc), axis=1) * gap

    # ------------------------------------------------------------------ checks
    def ratios(self, motion):
        values, lower, upper = self._band(motion)
        return band_ratio_rows(values, lower, upper)

    def _band(self, motion):
        return motion.tau, self.lower, self.upper

    def measure(self, motion):
        """Dense check on the full-model torque of the returned trajectory."""
        values, lower, upper = self._band(motion)
        return band_check(self.name, values, lower, upper, motion.s, motion.t, self.joint_names,
                          self.unit)

    def describe(self) -> dict:
        return {"lower_Nm": self.lower.tolist(), "upper_Nm": self.upper.tolist()}

    def toppra_form(self):
        return self

    def add_to_toppra(self, toppra, discretization) -> None:
        toppra.AddJointTorqueLimit(self.lower, self.upper, discretization)

    def locate_infeasibility(self, data):
        """Where the torque band cannot be met with the path at rest (gravity and Coulomb friction
        alone), or at a boundary with its fixed speed, or where a rest end cannot be left or
        reached; ``None`` if every point admits some motion at rest."""
        dyn = data.dyn
        lower, upper = self.lower, self.upper
        names = self.joint_names
        N = dyn.s.size
        b = np.zeros(N)
        c = np.zeros(N)
        b[[0, -1]] = [data.s_dot_start**2, data.s_dot_end**2]
        c[[0, -1]] = [data.s_dot_start, data.s_dot_end]
        rest = dyn.a2 * b[:, None] + dyn.a3 * c[:, None] + dyn.a4  # torque without the s'' term
        a1 = dyn.a1
        scale = np.maximum(np.abs(upper), np.abs(lower))
        tiny = np.abs(a1) <= 1e-12 * scale
        with np.errstate(divide="ignore", invalid="ignore"):
            lo_a = np.where(a1 > 0, (lower - rest) / a1, (upper - rest) / a1)
            hi_a = np.where(a1 > 0, (upper - rest) / a1, (lower - rest) / a1)
        out_of_band = tiny & ((rest < lower) | (rest > upper))
        lo_a = np.where(tiny, -np.inf, lo_a)
        hi_a = np.where(tiny, np.inf, hi_a)
        L, U = lo_a.max(axis=1), hi_a.min(axis=1)
        bad_point = out_of_band.any(axis=1) | (L > U)
        # At a rest end the path cannot move backwards: starting needs some s'' >= 0, stopping some
        # s'' <= 0 (e.g. gravity pulling on beyond what the brake torque can hold).
        for k, speed, bad in ((0, data.s_dot_start, U[0] < 0), (N - 1, data.s_dot_end, L[-1] > 0)):
            if speed == 0.0 and bad and not bad_point[:k].any():
                i = int(np.argmin(hi_a[k])) if k == 0 else int(np.argmax(lo_a[k]))
                verb = "start" if k == 0 else "stop"
                return InfeasiblePathError(
                    f"infeasible at s = {dyn.s[k]:.6g}, joint {names[i]!r}: the robot cannot "
                    f"{verb} at rest there; its {self.name} limits [{lower[i]:.4g}, "
                    f"{upper[i]:.4g}] N m do not hold the static torque {rest[k, i]:.4g} N m "
                    f"(gravity and friction) while "
                    f"{'accelerating' if k == 0 else 'braking'} along the path",
                    s=float(dyn.s[k]), joint=names[i], constraint=self.name)
        if not np.any(bad_point):
            return None
        k = int(np.flatnonzero(bad_point)[0])
        where = "start" if k == 0 else "end" if k == N - 1 else "rest"
        if out_of_band[k].any():
            i = int(np.flatnonzero(out_of_band[k])[0])
            msg = (f"infeasible at s = {dyn.s[k]:.6g}, joint {names[i]!r}: the torque needed "
                   f"without path acceleration is {rest[k, i]:.4g} N m, outside its {self.name} "
                   f"limits [{lower[i]:.4g}, {upper[i]:.4g}] N m")
        else:
            i = int(np.argmax(lo_a[k]))
            i2 = int(np.argmin(hi_a[k]))
            msg = (f"infeasible at s = {dyn.s[k]:.6g}: no path acceleration satisfies the "
                   f"{self.name} limits of joints {names[i]!r} (needs s'' >= {L[k]:.4g}) and "
                   f"{names[i2]!r} (needs s'' <= {U[k]:.4g})")
        detail = {"start": " with the start speed s_dot_start", "end": " with the end speed s_dot_end",
                  "rest": " (gravity and Coulomb friction alone exceed the limit there)"}[where]
        return InfeasiblePathError(msg + detail, s=float(dyn.s[k]), joint=names[i],
                                   constraint=self.name)
