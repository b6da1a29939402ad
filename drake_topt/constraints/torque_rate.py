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

from drake_topt.constraints.base import ConstraintFamily, LimitCheck, joint_vector
from drake_topt.transcription.rows import segment_entries

__all__ = ["TorqueRateLimits"]


class TorqueRateLimits(ConstraintFamily):
    """|d tau_i / dt| <= r_i for each joint (N m/s, link side; Coulomb jumps excluded).

    Args:
        robot: the :class:`~drake_topt.robot.Robot`.
        rate: shape (n,) (or one number for all joints), N m/s, > 0.
    """

    name = "torque_rate"

    def __init__(self, robot, rate, *, name: str = "torque_rate"):
        self.joint_names = robot.joint_names
        self.coulomb = np.asarray(robot.coulomb, float)
        self.rate = joint_vector(robot, rate, "torque_rate_limits", positive=True)
        self.name = name
        self.linearization = None  # b of the previous round, or None for the optimistic round
        self.rounds = 0
        self.num_rows = 0
        self._history = []

    # ------------------------------------------------------------------ rows
    @staticmethod
    def _end_slope_weights(ds):
        """Weights of (tau_j, tau_mid, tau_{j+1}) in the slope d tau / ds at the start (k = 0) and
        the end (k = 1) of each segment, from the quadratic through the three: shape (N-1, 3)."""
        w0 = np.stack([-3.0 / ds, 4.0 / ds, -1.0 / ds], axis=1)
        w1 = np.stack([1.0 / ds, -4.0 / ds, 3.0 / ds], axis=1)
        return w0, w1

    def _slope_entries(self, tp, data, rows, w):
        """Entries of (d tau / ds) / r at one end of every segment (rows (N-1, n)), and the
        constant part.

        In the conservative rounds the viscous term a3 s' is written with the tangent of sqrt(b)
        at the previous b instead of c: c may sit below sqrt(b) (the relaxation c^2 <= b), and a
        smaller c would make the viscous share of the slope look smaller than the motion, which
        moves at sqrt(b), really has."""
        dyn, mid = data.dyn, data.mid
        N = dyn.s.size
        j = np.arange(N - 1)[:, None]
        inv_r = 1.0 / self.rate[None, :]
        w0, wm, w1 = w[:, :1] * inv_r, w[:, 1:2] * inv_r, w[:, 2:] * inv_r
        entries = []
        const = w0 * dyn.gravity[:-1] + wm * mid.gravity + w1 * dyn.gravity[1:]
        for block, name in ((tp.A, "a1"), (tp.B, "a2")):
            coef = getattr(dyn, name)
            entries.append((rows, np.broadcast_to(tp.col(block, j), rows.shape), w0 * coef[:-1]))
            entries.append((rows, np.broadcast_to(tp.col(block, j + 1), rows.shape),
                            w1 * coef[1:]))
        entries += segment_entries(tp, rows, j, 0.5, wm * mid.a1, wm * mid.a2, None)
        # viscous: a3_j c_j, a3_mid (c_j + c_{j+1}) / 2, a3_{j+1} c_{j+1}
        c_lo = w0 * dyn.a3[:-1] + 0.5 * wm * mid.a3
        c_hi = w1 * dyn.a3[1:] + 0.5 * wm * mid.a3
        if self.linearization is None:
            entries.append((rows, np.broadcast_to(tp.col(tp.C, j), rows.shape), c_lo))
            entries.append((rows, np.broadcast_to(tp.col(tp.C, j + 1), rows.shape), c_hi))
        else:
            b0 = np.maximum(self.linearization, 0.0)
            root = np.sqrt(np.maximum(b0, 1e-12 * max(float(b0.max()), 1e-300)))
            # sqrt(b) ~ root / 2 + b / (2 root)
            for coef, k in ((c_lo, j[:, 0]), (c_hi, j[:, 0] + 1)):
                entries.append((rows, np.broadcast_to(tp.col(tp.B, k[:, None]), rows.shape),
                                coef / (2.0 * root[k, None])))
                const = const + coef * 0.5 * root[k, None]
        return entries, const

    def _speed_bound(self, tp, rows, N, k):
        """Entries and constant of the bound g on 1 / s' at end k of every segment: the segment
        slack e_j (optimistic round) or the tangent of 1 / sqrt(b) at the previous b."""
        j = np.arange(N - 1)[:, None]
        if self.linearization is None:
            block = getattr(tp, "segment_time_block", None)
            if block is None:
                raise ValueError("torque_rate_limits need the segment objective "
                                 "(objective='segment')")
            return ([(rows, np.broadcast_to(tp.col(block, j), rows.shape), np.ones(rows.shape))],
                    np.zeros(rows.shape))
        b0 = np.maximum(self.linearization, 0.0)
        b0 = np.maximum(b0, 1e-12 * max(float(b0.max()), 1e-300))
        idx = np.arange(N - 1) + k
        g0, slope = b0[idx] ** -0.5, -0.5 * b0[idx] ** -1.5
        return ([(rows, np.broadcast_to(tp.col(tp.B, idx[:, None]), rows.shape),
                  np.broadcast_to(slope[:, None], rows.shape))],
                np.broadcast_to((g0 - slope * b0[idx])[:, None], rows.shape))

    def add_to(self, tp, data) -> None:
        dyn = data.dyn
        N, n = dyn.a1.shape
        cells = np.arange((N - 1) * n).reshape(N - 1, n)
        m = cells.size
        entries, ub, keep, row0 = [], [], [], 0
        for k, w in enumerate(self._end_slope_weights(np.diff(dyn.s))):
            for sign in (1.0, -1.0):
                rows = row0 + cells
                slope, const = self._slope_entries(tp, data, rows, sign * w)
                bound, g_const = self._speed_bound(tp, rows, N, k)
                # sign * slope / r - g <= g_const - sign * const
                entries += slope + [(r, c, -v) for r, c, v in bound]
                ub.append((g_const - const).ravel())
                mask = np.ones((N - 1, n), dtype=bool)
                if self.linearization is not None:
                    # An end fixed at rest has s' = 0 and no rate: no row there.
                    if k == 0 and tp.rest_start:
                        mask[0] = False
                    if k == 1 and tp.rest_end:
                        mask[-1] = False
                keep.append(mask.ravel())
                row0 += m
        A = tp.sparse_rows(row0, entries)
        keep = np.concatenate(keep)
        ub = np.concatenate(ub)[keep]
        tp.add_linear(A[keep], np.full(ub.size, -np.inf), ub)
        self.num_rows = int(ub.size)

    # ------------------------------------------------------------------ rounds
    def grid_rates(self, data, a, b) -> np.ndarray:
        """Largest |d tau_i / dt| at the two ends of each segment of a grid solution moving at
        s' = sqrt(b), shape (N-1, n), N m/s (Coulomb jumps excluded)."""
        dyn, mid = data.dyn, data.mid
        ds = np.diff(dyn.s)
        root = np.sqrt(np.maximum(b, 0.0))
        a_m = 0.5 * (a[:-1] + a[1:])
        b_m = np.maximum(b[:-1] + ds * (0.75 * a[:-1] + 0.25 * a[1:]), 0.0)
        c_m = 0.5 * (root[:-1] + root[1:])
        tau = dyn.a1 * a[:, None] + dyn.a2 * b[:, None] + dyn.a3 * root[:, None] + dyn.gravity
        tau_m = mid.a1 * a_m[:, None] + mid.a2 * b_m[:, None] + mid.a3 * c_m[:, None] + mid.gravity
        out = np.zeros_like(tau_m)
        for k, w in enumerate(self._end_slope_weights(ds)):
            slope = w[:, :1] * tau[:-1] + w[:, 1:2] * tau_m + w[:, 2:] * tau[1:]
            out = np.maximum(out, np.abs(slope) * root[k:root.size - 1 + k, None])
        return out

    def reset(self) -> None:
        self.linearization, self.rounds, self._history = None, 0, []

    def wants_another_round(self, data, solution, tolerance: float) -> bool:
        """Linearize at this round's b for the next round. True while the limit is broken at the
        grid (by more than ``tolerance``), or while the conservative rounds still shorten the
        traversal time by more than 1e-4 relative."""
        b = solution.b
        ratio = float(np.nanmax(self.grid_rates(data, solution.a, b) / self.rate))
        conservative = self.linearization is not None
        self.linearization = np.array(b, float)
        self._history.append((solution.traversal_time, ratio))
        self.rounds += 1
        if ratio > 1.0 + tolerance:
            return True
        if not conservative:
            return False  # the optimistic round already holds the limit: it is the optimum
        previous_time, previous_ratio = self._history[-2]
        if previous_ratio > 1.0 + tolerance:
            return True  # the first conservative round: linearized at an infeasible point
        return previous_time - solution.traversal_time > 1e-4 * previous_time

    # ------------------------------------------------------------------ checks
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
