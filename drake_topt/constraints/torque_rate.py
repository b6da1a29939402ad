"""Joint torque-rate limits |dtau_i/dt| <= r_i (N m/s, link side).

Drives limit how fast their torque may change (current-loop bandwidth, gearbox backlash and wear,
structural excitation), and a time-optimal plan switches torques as fast as the model allows. Along
the path the torque (2) changes between grid points j and j+1 by

    Delta tau_ij = Delta (a1 a + a2 b + a3 c + g)_ij

(the Coulomb term Fc sgn(q') is left out: at a velocity reversal it jumps by 2 Fc whatever the
motion does, a discontinuity of model (1) that no time law can smooth). With tau close to linear
in s inside a segment, d tau / dt = (d tau / ds) s' is largest at the faster end of the segment:

    |Delta tau_ij| / ds_j * sqrt(b_k) <= r_i,     k = j, j+1

(leaving rest with constant s'', the rate grows linearly in time from 0 to twice its segment
average: a limit on the average alone would be broken by up to 2x). With g(b) = 1 / sqrt(b) this
is |Delta tau_ij| <= r_i ds_j g(b_k), and asks for the convex g from *below*, which is not a
convex constraint. It is met in rounds (a sequential convex procedure, as for the convex-concave
limits of Debrouwere et al., IEEE T-RO 2013):

* round 0 (optimistic): g(b_k) is replaced by the objective's time slack e_j of the segment
  (:class:`~drake_topt.transcription.objective.SegmentObjective`; e_j >= 2 / (c_j + c_{j+1})
  >= g(b_k) of the faster end), a relaxation: its motion may change torque faster than allowed;
* round k > 0 (conservative): g(b_k) is replaced by its tangent at the previous round's b, which
  lies below g, so every row that holds implies the limit at the grid; an end at rest needs no row.
  The procedure stops when the optimistic round already holds the limit (to
  ``PlanOptions.verify_tolerance``), or when a conservative round improves the traversal time by
  less than 1e-4 relative (at most ``PlanOptions.max_rounds`` solves).

Rows are divided by r_i ds_j, so they are in units of the time slack (s per unit of s, O(1)).
Dense check: the full-model torque of the returned trajectory without its Coulomb term, differenced
between consecutive dense samples.
"""

from __future__ import annotations

import numpy as np

from drake_topt.constraints.base import (ConstraintFamily, LimitCheck, another_round,
                                         joint_vector, margin_factors)
from drake_topt.transcription.rows import segment_entries

__all__ = ["TorqueRateLimits"]


class TorqueRateLimits(ConstraintFamily):
    """|d tau_i / dt| <= r_i for each joint (N m/s, link side; Coulomb jumps excluded).

    Args:
        robot: the :class:`~drake_topt.robot.Robot`.
        rate: shape (n,) (or one number for all joints), N m/s, > 0.
    """

    name = "torque_rate"
    builtin_per_joint = True
    needs_c2_path = True
    accepts_margins = True

    def __init__(self, robot, rate, *, name: str = "torque_rate"):
        self.joint_names = robot.joint_names
        self.coulomb = np.asarray(robot.coulomb, float)
        self.rate = joint_vector(robot, rate, "torque_rate_limits", positive=True)
        self._robot = robot
        self.name = name
        self.linearization = None  # b of the previous round, or None for the optimistic round
        self.rounds = 0
        self.num_rows = 0
        self._history = []

    # ------------------------------------------------------------------ rows
    @staticmethod
    def _end_slope_weights(ds):
        """Weights of (tau_j, tau_mid, tau_{j+1}) in the slope d tau / ds at the start (k = 0) and
        the end (k = 1) of each segment, from the quadratic through the three: shape (N-1, 3).
        Zero-length segments (the two sides of a C1 break) get finite dummy weights; their rows
        are left out."""
        ds = np.where(ds > 0.0, ds, 1.0)
        w0 = np.stack([-3.0 / ds, 4.0 / ds, -1.0 / ds], axis=1)
        w1 = np.stack([1.0 / ds, -4.0 / ds, 3.0 / ds], axis=1)
        return w0, w1

    def _break_sites(self, data):
        """Interior breaks of a piecewise-polynomial path (where the third derivative jumps, so
        tau(s) has a kink) inside grid segments: (seg, theta, dynamics there), or None. The
        quadratic through a segment's ends and midpoint misses such a kink by O(1) however fine
        the grid; chords to the break itself converge as the segment shrinks."""
        path = getattr(data, "path", None)
        breaks = None if path is None else path.breaks()
        if breaks is None or not len(breaks):
            return None
        s = data.grid.s
        seg = np.clip(np.searchsorted(s, breaks, side="right") - 1, 0, s.size - 2)
        ds = s[seg + 1] - s[seg]
        with np.errstate(divide="ignore", invalid="ignore"):
            theta = (breaks - s[seg]) / ds
        inner = (ds > 0) & (theta > 1e-6) & (theta < 1.0 - 1e-6)
        if not np.any(inner):
            return None
        seg, theta = seg[inner], theta[inner]
        from drake_topt.path_dynamics import compute_path_dynamics

        point = compute_path_dynamics(self._robot, path.evaluate(breaks[inner]),
                                      friction=data.friction)
        return seg, theta, point

    def _slope_entries(self, tp, data, rows, w, seg, theta, point):
        """Entries of (d tau / ds) / r at rows (S, n) of segments ``seg`` (S,), as weights
        w (S, 3) of (tau_j, tau(theta), tau_{j+1}), with ``point`` the dynamics at theta, and the
        constant part.

        In the conservative rounds the viscous term a3 s' is written with the tangent of sqrt(b)
        at the previous b instead of c: c may sit below sqrt(b) (the relaxation c^2 <= b), and a
        smaller c would make the viscous share of the slope look smaller than the motion, which
        moves at sqrt(b), really has."""
        dyn = data.dyn
        j = seg[:, None]
        th = theta[:, None]
        inv_r = 1.0 / self.rate[None, :]
        w0, wm, w1 = w[:, :1] * inv_r, w[:, 1:2] * inv_r, w[:, 2:] * inv_r
        entries = []
        const = w0 * dyn.gravity[seg] + wm * point.gravity + w1 * dyn.gravity[seg + 1]
        for block, name in ((tp.A, "a1"), (tp.B, "a2")):
            coef = getattr(dyn, name)
            entries.append((rows, np.broadcast_to(tp.col(block, j), rows.shape), w0 * coef[seg]))
            entries.append((rows, np.broadcast_to(tp.col(block, j + 1), rows.shape),
                            w1 * coef[seg + 1]))
        entries += segment_entries(tp, rows, j, th, wm * point.a1, wm * point.a2, None)
        # viscous: a3_j c_j, a3(theta) ((1 - theta) c_j + theta c_{j+1}), a3_{j+1} c_{j+1}
        c_lo = w0 * dyn.a3[seg] + (1.0 - th) * wm * point.a3
        c_hi = w1 * dyn.a3[seg + 1] + th * wm * point.a3
        if self.linearization is None:
            entries.append((rows, np.broadcast_to(tp.col(tp.C, j), rows.shape), c_lo))
            entries.append((rows, np.broadcast_to(tp.col(tp.C, j + 1), rows.shape), c_hi))
        else:
            b0 = np.maximum(self.linearization, 0.0)
            root = np.sqrt(np.maximum(b0, 1e-12 * max(float(b0.max()), 1e-300)))
            # sqrt(b) ~ root / 2 + b / (2 root)
            for coef, k in ((c_lo, seg), (c_hi, seg + 1)):
                entries.append((rows, np.broadcast_to(tp.col(tp.B, k[:, None]), rows.shape),
                                coef / (2.0 * root[k, None])))
                const = const + coef * 0.5 * root[k, None]
        return entries, const

    def _speed_bound(self, tp, rows, seg, k):
        """Entries and constant of the bound g on 1 / s' at end k of the segments ``seg``: the
        segment slack e_j (optimistic round) or the tangent of 1 / sqrt(b) at the previous b."""
        j = seg[:, None]
        if self.linearization is None:
            block = getattr(tp, "segment_time_block", None)
            if block is None:
                raise ValueError("torque_rate_limits need the segment objective "
                                 "(objective='segment')")
            return ([(rows, np.broadcast_to(tp.col(block, j), rows.shape), np.ones(rows.shape))],
                    np.zeros(rows.shape))
        b0 = np.maximum(self.linearization, 0.0)
        b0 = np.maximum(b0, 1e-12 * max(float(b0.max()), 1e-300))
        idx = seg + k
        g0, slope = b0[idx] ** -0.5, -0.5 * b0[idx] ** -1.5
        return ([(rows, np.broadcast_to(tp.col(tp.B, idx[:, None]), rows.shape),
                  np.broadcast_to(slope[:, None], rows.shape))],
                np.broadcast_to((g0 - slope * b0[idx])[:, None], rows.shape))

    def _row_groups(self, data):
        """(seg, theta, point, weights for k = 0 and 1) of every group of slope rows: the
        quadratic end slopes of every segment, and the chords to each path break inside one."""
        N = data.dyn.s.size
        ds = np.diff(data.dyn.s)
        seg = np.arange(N - 1)
        groups = [(seg, np.full(N - 1, 0.5), data.mid, self._end_slope_weights(ds))]
        sites = self._break_sites(data)
        if sites is not None:
            bseg, theta, point = sites
            left = theta * ds[bseg]
            right = (1.0 - theta) * ds[bseg]
            zero = np.zeros_like(left)
            w_left = np.stack([-1.0 / left, 1.0 / left, zero], axis=1)  # chord j -> break
            w_right = np.stack([zero, -1.0 / right, 1.0 / right], axis=1)  # chord break -> j+1
            for w in (w_left, w_right):
                groups.append((bseg, theta, point, (w, w)))
        return groups

    def add_to(self, tp, data) -> None:
        n = data.dyn.a1.shape[1]
        _, gm = margin_factors(data, self.name)
        ds = np.diff(data.dyn.s)
        entries, ub, keep, row0 = [], [], [], 0
        for seg, theta, point, weights in self._row_groups(data):
            cells = np.arange(seg.size * n).reshape(seg.size, n)
            for k, w in enumerate(weights):
                for sign in (1.0, -1.0):
                    rows = row0 + cells
                    slope, const = self._slope_entries(tp, data, rows, sign * w, seg, theta, point)
                    # the repair's local tightening: |d tau / dt| <= g r in these segments
                    widen = 1.0 / gm[seg]
                    slope = [(r, c, np.broadcast_to(v, r.shape) * widen) for r, c, v in slope]
                    const = np.broadcast_to(const, rows.shape) * widen
                    bound, g_const = self._speed_bound(tp, rows, seg, k)
                    # sign * slope / r - g <= g_const - sign * const
                    entries += slope + [(r, c, -v) for r, c, v in bound]
                    ub.append((g_const - const).ravel())
                    mask = np.broadcast_to((ds[seg] > 0.0)[:, None], (seg.size, n)).copy()
                    if self.linearization is not None:
                        # An end fixed at rest has s' = 0 and no rate: no row there.
                        if k == 0 and tp.rest_start:
                            mask[seg == 0] = False
                        if k == 1 and tp.rest_end:
                            mask[seg == ds.size - 1] = False
                    keep.append(mask.ravel())
                    row0 += cells.size
        A = tp.sparse_rows(row0, entries)
        keep = np.concatenate(keep)
        ub = np.concatenate(ub)[keep]
        tp.add_linear(A[keep], np.full(ub.size, -np.inf), ub)
        self.num_rows = int(ub.size) + self._add_rest_rows(tp, data)

    def _add_rest_rows(self, tp, data) -> int:
        """At an end at rest the rate is that of the viscous term alone, d tau / dt = a3 s''
        (s' = 0 there, and so is the collocation's third derivative kappa s'): |a3_i a_k| <= r_i.
        Without these rows the motion left rest 12-15 % over the limit (m16ib, N = 100)."""
        g, _ = margin_factors(data, self.name)
        ends = [k for k, rest in ((0, tp.rest_start), (data.grid.num_points - 1, tp.rest_end))
                if rest]
        if not ends:
            return 0
        n = self.rate.size
        rows = np.arange(len(ends) * n)
        cols = np.repeat(tp.col(tp.A, np.array(ends)), n)
        vals = np.concatenate([data.dyn.a3[k] / (self.rate * g[k]) for k in ends])
        tp.add_linear(tp.sparse_rows(rows.size, [(rows, cols, vals)]), -np.ones(rows.size),
                      np.ones(rows.size))
        return int(rows.size)

    # ------------------------------------------------------------------ rounds
    def grid_rates(self, data, a, b) -> np.ndarray:
        """Largest |d tau_i / dt| the rows see in each segment of a grid solution moving at
        s' = sqrt(b), shape (N-1, n), N m/s (Coulomb jumps excluded)."""
        dyn = data.dyn
        ds = np.diff(dyn.s)
        root = np.sqrt(np.maximum(b, 0.0))
        tau = dyn.a1 * a[:, None] + dyn.a2 * b[:, None] + dyn.a3 * root[:, None] + dyn.gravity
        out = np.zeros((ds.size, dyn.a1.shape[1]))
        for seg, theta, point, weights in self._row_groups(data):
            th = theta
            a_p = (1.0 - th) * a[seg] + th * a[seg + 1]
            b_p = np.maximum(b[seg] + ds[seg] * ((2 * th - th**2) * a[seg] + th**2 * a[seg + 1]),
                             0.0)
            c_p = (1.0 - th) * root[seg] + th * root[seg + 1]
            tau_p = (point.a1 * a_p[:, None] + point.a2 * b_p[:, None] + point.a3 * c_p[:, None]
                     + point.gravity)
            for k, w in enumerate(weights):
                slope = w[:, :1] * tau[seg] + w[:, 1:2] * tau_p + w[:, 2:] * tau[seg + 1]
                rate = np.where((ds[seg] > 0)[:, None], np.abs(slope) * root[seg + k, None], 0.0)
                np.maximum.at(out, seg, rate)
        return out

    def reset(self) -> None:
        self.linearization, self.rounds, self._history = None, 0, []

    def wants_another_round(self, data, solution, tolerance: float) -> bool:
        """Linearize at this round's b for the next round. True while the limit is broken at the
        grid (by more than ``tolerance``), or while the conservative rounds still shorten the
        traversal time by more than 1e-4 relative."""
        b = solution.b
        ratio = float(np.nanmax(self.grid_rates(data, solution.a, b) / self.rate))
        self.linearization = np.array(b, float)
        self._history.append((solution.traversal_time, ratio))
        self.rounds += 1
        return another_round(self._history, tolerance, improvement=1e-4)

    # ------------------------------------------------------------------ checks
    def ratios(self, motion):
        """Per sample, the larger |d tau / dt| / r of the finite differences to its two
        neighbours (largest over the joints), shape (K,)."""
        tau = motion.tau - self.coulomb * motion.coulomb_sign
        dt = np.diff(motion.t)
        with np.errstate(divide="ignore", invalid="ignore"):
            rate = np.where(dt[:, None] > 0, np.diff(tau, axis=0) / dt[:, None], 0.0)
        r = np.max(np.abs(rate) / self.rate, axis=1)
        return np.maximum(np.append(r, 0.0), np.insert(r, 0, 0.0))

    def measure(self, motion):
        """max |d tau_smooth / dt| / r over the dense samples (finite differences)."""
        tau = motion.tau - self.coulomb * motion.coulomb_sign
        dt = np.diff(motion.t)
        keep = dt > 0
        rate = np.diff(tau, axis=0)[keep] / dt[keep, None]
        ratio = np.abs(rate) / self.rate
        k, i = np.unravel_index(int(np.nanargmax(ratio)), ratio.shape)
        idx = np.flatnonzero(keep)[k]
        return LimitCheck(self.name, float(ratio[k, i]), float(motion.s[idx]), float(motion.t[idx]),
                          self.joint_names[i], float(rate[k, i]),
                          float(np.copysign(self.rate[i], rate[k, i])), "N m/s")

    def figures(self, motion) -> dict:
        return {"torque_rate_rounds": self.rounds}

    def describe(self) -> dict:
        return {"rate_Nm_per_s": self.rate.tolist()}
