"""The two discretizations of the traversal time t_f = integral of 1/c(s) ds, and the objective
of a plan with a given duration.

``SegmentObjective`` (the default): one slack per segment,

    minimize  sum_j ds_j e_j     s.t.   e_j (c_j + c_{j+1}) >= 2,   c_k^2 <= b_k  (all k)

which is the exact segment time 2 ds_j / (sqrt(b_j) + sqrt(b_{j+1})) when s'' is constant on the
segment, and stays finite when c_1 = 0 (rest to rest).

``PaperObjective``: the paper's (9) with the alpha-interior end points and d >= 1/c,

    1/2 [ (1-alpha) ds_1 (d(0_alpha) + d_2) + sum_{k=2}^{N-2} ds_k (d_k + d_{k+1})
          + (1-alpha) ds_{N-1} (d_{N-1} + d(1_alpha)) ]

with the cones of (5) at k = 2..N-1 and at 0_alpha, 1_alpha, and its time recovery (11). It is kept
for faithfulness and comparison; near zero boundary speed it is badly conditioned (its d ~ 1/(alpha c_2) is huge and (11) integrates it across a 1/sqrt(s) singularity).

``DurationObjective``: a plan that takes a given time T (``plan(..., duration=T)``). The segment
slacks bound the time from above, so sum_j ds_j e_j <= T_bound (the convex side) with the same
cones, and the cost is the user's objective instead of the time:

* ``"jerk"``: the total jerk (14)-(15) alone (its rows are :class:`~drake_topt.constraints.jerk.
  JerkPenalty`'s, added by :func:`drake_topt.stages.transcribe`);
* ``"torque_reserve"``: the largest fraction alpha in [0, 1] of the torque limits used anywhere,
  a variable of its own (``tp.load_fraction``): the torque families write every row as
  alpha tau_lower <= tau <= alpha tau_upper (:class:`~drake_topt.constraints.torque.TorqueLimits`),
  linear in alpha, so the program stays an SOCP.

T_bound is calibrated so that the motion's true time is T (the slacks' sum differs from the time
law's exact integral by the discretization error), and the motion is then scaled to exactly T
(:func:`drake_topt.stages.exact_duration`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["SegmentObjective", "PaperObjective", "DurationObjective"]


@dataclasses.dataclass
class SegmentObjective:
    """Per-segment time slacks e_j (s / unit of s) with e_j (c_j + c_{j+1}) >= 2."""

    name = "segment"

    def add_to(self, tp) -> None:
        self._add_slacks(tp)
        tp.prog.AddLinearCost(tp.grid.ds, 0.0, tp.variables(self.block))

    def _add_slacks(self, tp) -> None:
        """The slacks e_j and their cones (no cost; the program's own when it has them,
        :meth:`~drake_topt.transcription.program.TranscriptionProgram.add_time_slacks`)."""
        self.block = tp.add_time_slacks()
        tp.objective_block = self.block
        tp.segment_time_block = self.block  # e_j ds_j bounds the segment time from above

    @staticmethod
    def time_estimate(tp, values) -> float:
        """The objective's own estimate of t_f (s) from the solution ``values`` of its slacks."""
        return float(np.dot(tp.grid.ds, values))


@dataclasses.dataclass
class PaperObjective:
    """The paper's objective (9) with interior end points 0_alpha, 1_alpha (alpha in (0, 1))."""

    alpha: float = 0.01
    name = "paper"

    def __post_init__(self):
        if not (0.0 < self.alpha < 1.0):
            raise ValueError(f"alpha must be in (0, 1), got {self.alpha}")

    def add_to(self, tp) -> None:
        N, ds, al = tp.N, tp.grid.ds, self.alpha
        if N < 4:
            raise ValueError("the paper's objective (9) needs num_points >= 4")
        self.block = tp.new_block(N, "d")
        d = tp.variables(self.block)
        tp.prog.AddBoundingBoxConstraint(0.0, np.inf, d)
        # Cones of (5) at the interior grid points.
        interior = np.arange(1, N - 1)
        tp.add_relaxation_cones(interior)
        # d_k c_k >= 1:  z = (d_k, c_k, 1), z0 z1 >= z2^2.
        A = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
        tp.add_rotated_cones(A, np.array([0.0, 0.0, 1.0]), [[d[k], tp.c[k]] for k in interior])
        # ... and at 0_alpha, 1_alpha with linearly interpolated b, c, d.
        w = np.array([1.0 - al, al])
        A_bc = np.array([[0.0, 0.0] + list(w), [0.0] * 4, list(w) + [0.0, 0.0]])  # (c1,c2,b1,b2)
        A_dc = np.array([list(w) + [0.0, 0.0], [0.0, 0.0] + list(w), [0.0] * 4])  # (d1,d2,c1,c2)
        for (k0, k1) in ((0, 1), (N - 1, N - 2)):
            tp.add_rotated_cones(A_bc, np.array([0.0, 1.0, 0.0]),
                                 [[tp.c[k0], tp.c[k1], tp.b[k0], tp.b[k1]]])
            tp.add_rotated_cones(A_dc, np.array([0.0, 0.0, 1.0]),
                                 [[d[k0], d[k1], tp.c[k0], tp.c[k1]]])
        tp.prog.AddLinearCost(self.weights(ds), 0.0, d)
        tp.objective_block = self.block

    def weights(self, ds: np.ndarray) -> np.ndarray:
        """Coefficients of d in (9), shape (N,)."""
        al = self.alpha
        N = ds.size + 1
        w = np.zeros(N)
        w[1:N - 2] += 0.5 * ds[1:N - 2]  # sum_{k=2}^{N-2} ds_k d_k   (0-based k = 1..N-3)
        w[2:N - 1] += 0.5 * ds[1:N - 2]  # ... ds_k d_{k+1}
        f = 0.5 * (1.0 - al) * ds[0]
        w[0] += f * (1.0 - al)
        w[1] += f * (al + 1.0)
        g = 0.5 * (1.0 - al) * ds[-1]
        w[N - 1] += g * (1.0 - al)
        w[N - 2] += g * (al + 1.0)
        return w

    def time_estimate(self, tp, values) -> float:
        return float(np.dot(self.weights(tp.grid.ds), values))

    @staticmethod
    def time_recovery(s: np.ndarray, d: np.ndarray) -> np.ndarray:
        """The paper's time recovery (11): t_k = t_{k-1} + ds_{k-1} (d_{k-1} + d_k) / 2."""
        return np.concatenate([[0.0], np.cumsum(0.5 * np.diff(s) * (d[:-1] + d[1:]))])


#: The objectives of a plan with a given duration (``PlanOptions.objective``).
DURATION_OBJECTIVES = ("jerk", "torque_reserve")


@dataclasses.dataclass
class DurationObjective(SegmentObjective):
    """sum_j ds_j e_j <= ``bound`` (s) with the segment slacks e_j (c_j + c_{j+1}) >= 2, and the
    cost of ``kind`` (see the module docstring): ``"torque_reserve"`` adds the load fraction
    alpha in [0, 1] (``tp.load_fraction``, its column) and minimizes it; ``"jerk"`` adds no cost
    here (the jerk rows and their cost are added with the families)."""

    bound: float = 1.0
    kind: str = "jerk"
    name = "duration"

    def __post_init__(self):
        if self.kind not in DURATION_OBJECTIVES:
            raise ValueError(f"unknown duration objective {self.kind!r}; choose one of "
                             f"{list(DURATION_OBJECTIVES)}")
        if not (np.isfinite(self.bound) and self.bound > 0):
            raise ValueError(f"the duration bound must be finite and > 0 s, got {self.bound}")

    def add_to(self, tp) -> None:
        import scipy.sparse as sp

        self._add_slacks(tp)
        cols = tp.col(self.block, np.arange(tp.N - 1))
        row = sp.csc_matrix((tp.grid.ds, (np.zeros(cols.size, int), cols)),
                            shape=(1, tp.num_vars))
        self.binding = tp.add_linear(row, [-np.inf], [self.bound])
        if self.kind == "torque_reserve":
            self.load_block = tp.new_block(1, "alpha")
            alpha = tp.variables(self.load_block)
            tp.prog.AddBoundingBoxConstraint(0.0, 1.0, alpha)
            tp.prog.AddLinearCost(np.ones(1), 0.0, alpha)
            tp.load_fraction = int(tp.col(self.load_block, 0))

    def alpha_value(self, tp, x) -> float | None:
        """alpha of the solution ``x`` (stacked), or None (objective "jerk")."""
        if self.kind != "torque_reserve":
            return None
        return float(tp.block_values(x, self.load_block)[0])
