"""The total-jerk penalty of Section V, eqs. (14)-(15), and the jerk of the returned trajectory.

With q''_i(s_k) = h_i''(s_k) b_k + h_i'(s_k) a_k at the grid points, one slack e_ij >= 0 per joint i
and segment j:

    | q''_i(s_{j+1}) - q''_i(s_j) | <= qdd_max_i e_ij,          J_jerk = lambda sum_ij e_ij   (14)-(15)

added to the time objective. sum_ij e_ij is the total variation of q'' over the grid, normalized by
the acceleration limits (hence they are required), so lambda is in seconds per unit of normalized
acceleration change.

In the program the same penalty has one row per slack over (a, b) instead of two: with
D_ij = (q''_i(s_{j+1}) - q''_i(s_j)) / (qdd_max_i ds_j), the slack u_ij
(e_ij = ds_j (2 u_ij + D_ij)) has the rows u_ij >= 0 and u_ij + D_ij >= 0, so
|D_ij| = 2 u_ij + D_ij at the optimum, and sum_j ds_j D_ij telescopes to
(q''_i(1) - q''_i(0)) / qdd_max_i, a cost on a and b at the two ends.

Jerk figures of the returned trajectory (:func:`jerk_figures`), on the dense verification samples:

* ``peak_jerk``: max over samples and joints of |q'''| (rad/s^3), from the trajectory's exact third
  derivative (``PathParameterizedTrajectory.MakeDerivative(3)`` works in drake 1.51; the time
  scaling is a C2 quintic, so q''' jumps at grid points and the samples there take one side);
* ``total_jerk``: sum over joints of integral |dq''_i/dt| dt (rad/s^2), the total variation of the
  sampled q'' (exact when q''' keeps its sign between samples, a lower bound otherwise);
* ``start_acceleration``, ``end_acceleration``, ``start_jerk``, ``end_jerk``: per joint, at t = 0 and
  t = t_f.
"""

from __future__ import annotations

import numpy as np

from drake_topt.constraints.base import ConstraintFamily, joint_vector
from drake_topt.validation import nonnegative

__all__ = ["JerkPenalty", "jerk_figures"]


class JerkPenalty(ConstraintFamily):
    """lambda * sum e_ij with |Delta q''_ij| <= qdd_max_i e_ij (a cost, no limit of its own).

    Args:
        robot: the :class:`~drake_topt.robot.Robot`.
        weight: lambda >= 0, s per unit of normalized acceleration change (0 adds nothing).
        qdd_max: shape (n,), rad/s^2, > 0: the normalization (the acceleration limits).
    """

    name = "jerk"
    builtin_per_joint = True

    @property
    def adds_jerk_cost(self) -> bool:
        """Whether the penalty is on (lambda > 0)."""
        return self.weight > 0.0

    @property
    def jerk_normalization(self):
        """qdd_max: the normalization of the penalty (15) and of its figure."""
        return self.qdd_max

    def __init__(self, robot, weight: float, qdd_max, *, name: str = "jerk"):
        self.weight = nonnegative(weight, "jerk_weight (lambda)")
        self.qdd_max = joint_vector(robot, qdd_max, "acceleration_limits", positive=True)
        self.name = name
        self.block = None

    def add_to(self, tp, data) -> None:
        if self.weight <= 0.0:
            return
        dyn = data.dyn
        N, n = dyn.dh.shape
        # "u", the u_ij of the rows below (Drake formats a name per variable: 3 ms for the 7,194
        # slacks at N = 1200 with this one, 7 ms with "jerk_slack").
        self.block = tp.new_block((N - 1) * n, "u")
        slack = tp.variables(self.block)
        # The slack is per unit of s, u_ij = (e_ij / ds_j - D_ij) / 2 (see the module docstring),
        # of order 1 where e_ij is of order ds_j: with e_ij itself the rows' q'' part is ds_j
        # smaller than the slack's and Clarabel took 15 % more iterations (5 smooth plans of the
        # bundled arms, N = 1200: 234 against 198).
        inv_ds = 1.0 / tp.grid.ds[:, None]
        ca, cb = dyn.dh / self.qdd_max, dyn.ddh / self.qdd_max
        j = np.arange(N - 1)[:, None]
        cells = np.arange((N - 1) * n).reshape(N - 1, n)
        e_col = tp.col(self.block, cells)
        diff = [
            (cells, np.broadcast_to(tp.col(tp.A, j + 1), cells.shape), ca[1:] * inv_ds),
            (cells, np.broadcast_to(tp.col(tp.A, j), cells.shape), -ca[:-1] * inv_ds),
            (cells, np.broadcast_to(tp.col(tp.B, j + 1), cells.shape), cb[1:] * inv_ds),
            (cells, np.broadcast_to(tp.col(tp.B, j), cells.shape), -cb[:-1] * inv_ds),
        ]
        m = cells.size
        # u + D >= 0 over (a, b, u), and u >= 0, a row of one nonzero (docs/benchmarks.md,
        # section 16).
        A = tp.sparse_rows(m, diff + [(cells, e_col, np.ones(cells.shape))])
        tp.add_linear(A, np.zeros(m), np.full(m, np.inf))
        tp.prog.AddBoundingBoxConstraint(0.0, np.inf, slack)
        tp.prog.AddLinearCost(np.broadcast_to(2.0 * self.weight / inv_ds, (N - 1, n)).ravel(), 0.0,
                              slack)
        ends = self.weight * np.array([ca[-1].sum(), cb[-1].sum(), -ca[0].sum(), -cb[0].sum()])
        cols = [tp.col(tp.A, N - 1), tp.col(tp.B, N - 1), tp.col(tp.A, 0), tp.col(tp.B, 0)]
        tp.prog.AddLinearCost(ends, 0.0, tp.x[cols])

    def measure(self, motion):
        return None

    def describe(self) -> dict:
        return {"weight_s": self.weight, "qdd_max_rad_per_s2": self.qdd_max.tolist()}



def jerk_figures(trajectory, motion) -> dict:
    """Jerk and end accelerations of the returned trajectory at the dense samples (see module doc)."""
    t = motion.t
    jerk = (motion.jerk if motion.jerk is not None
            else np.asarray(trajectory.MakeDerivative(3).vector_values(t)).T)
    qdd = motion.vdot
    peak = np.max(np.abs(jerk), axis=0)
    total = np.sum(np.abs(np.diff(qdd, axis=0)), axis=0)
    return {
        "peak_jerk": float(peak.max()),
        "peak_jerk_per_joint": peak.tolist(),
        "total_jerk": float(total.sum()),
        "total_jerk_per_joint": total.tolist(),
        "start_acceleration": qdd[0].tolist(),
        "end_acceleration": qdd[-1].tolist(),
        "start_jerk": jerk[0].tolist(),
        "end_jerk": jerk[-1].tolist(),
    }
