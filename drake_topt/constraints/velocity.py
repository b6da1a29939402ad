"""Joint velocity limits, as rows linear in b = s'^2.

Joint i moves at q'_i = h'_i(s) s', so |q'_i| <= v_i is

    h'_i(s)^2 b <= v_i^2                                                            (linear in b)

with v_i the upper limit where h'_i >= 0 and |lower limit| where h'_i < 0 (the motion runs forward
along the path, s' >= 0). The rows are written in b rather than c = s' on purpose: the objective only
sees c, so where a velocity limit binds, a row h' c <= v leaves b free to sit above c^2 (the relaxation
c^2 <= b is then not tight) and the *returned* trajectory, whose speed is sqrt(b), would exceed the
limit. The b-rows bound the trajectory itself, and c^2 <= b bounds c with it.

Rows at one point all bound the same b, so the family adds one row per point (the largest weight
over the joints): at the grid points and, with ``PlanOptions.midpoint_rows``, at the segment
midpoints and, within 5 % of either end of the path, at the quarter and three-quarter points too,
and in the segments next to the ends at the odd eighths (:data:`END_POINTS`) as well (b from the
collocation's quadratic interpolant, h' exact there); it checks densely on the returned
trajectory. Without the quarter points the first solve of 4 of 12 benchmark paths
(``analysis/bench_planner.py``, N = 1200) exceeded a velocity limit between the rows by
0.05-0.28 %, each time within 3 % of an end, where the path speed falls to rest and h'^2 b bends
most, and needed a repair solve; on every segment they cost 20 % more solve time at N = 4800.
With ``PlanOptions.inner_rows`` (on grids of at most ``INNER_VELOCITY_ROWS_SEGMENTS`` segments,
by default) every segment has rows at its inner points (quarters, eighths) instead; by default
the coarsest grids (``INNER_VELOCITY_END_EIGHTHS_SEGMENTS``) also have them at the first and last
eighth of every segment, where b bends above the limit on its way to a grid point that rides it.
"""

from __future__ import annotations

import numpy as np

from drake_topt.constraints.base import (ConstraintFamily, band_check, band_ratio_rows, joint_band,
                                         joint_vector, margin_factors)
from drake_topt.errors import InfeasiblePathError
from drake_topt.transcription.rows import pointwise_entries, segment_entries

__all__ = ["VelocityLimits", "add_b_rows"]


def add_b_rows(tp, w_grid, w_mid, extra=()):
    """Rows w b <= 1 with w (N, m) at the grid and (N-1, m) at the midpoints (or None), and at
    ``extra`` points inside segments: triples (theta, segments j (J,), w (J, m)) at
    s_j + theta ds_j.

    All m rows at one point bound the same b (or the same interpolant of a, b at a midpoint), so
    only the largest weight matters: one row per point, whatever m.
    """
    w_grid = np.max(w_grid, axis=1, keepdims=True)
    N = w_grid.shape[0]
    entries = pointwise_entries(tp, 0, None, w_grid, None)
    rows = N
    inside = list(extra)
    if w_mid is not None:
        w_mid = np.max(w_mid, axis=1, keepdims=True)
        inside.insert(0, (0.5, np.arange(N - 1), w_mid))
    if inside:  # all the points inside segments at once, in this order
        seg = np.concatenate([np.asarray(sg) for _, sg, _ in inside])[:, None]
        theta = np.concatenate([np.full(np.size(sg), float(th)) for th, sg, _ in inside])[:, None]
        w = np.concatenate([np.max(w, axis=1, keepdims=True) for _, _, w in inside])
        entries += segment_entries(tp, rows + np.arange(seg.shape[0])[:, None], seg, theta, None,
                                   w, None)
        rows += seg.shape[0]
    tp.add_linear(tp.sparse_rows(rows, entries), np.full(rows, -np.inf), np.ones(rows))
    with np.errstate(divide="ignore"):
        tp.limit_b(1.0 / w_grid[:, 0], None if w_mid is None else 1.0 / w_mid[:, 0])


#: Fractions of a segment, besides its midpoint, where the velocity rows also hold ...
QUARTER_POINTS = (0.25, 0.75)
#: ... in the segments this close to either end of the path (in s); and in the three segments at
#: each end, and those within END_ROWS_NEAR_ENDS of an end, also at END_POINTS (the speed changes
#: fastest there: with the quarter points alone, 7 of 40 random first solves exceeded a velocity
#: limit by 0.1-0.4 % in the second to fourth segment from a rest end).
QUARTER_ROWS_NEAR_ENDS = 0.05
END_ROWS_NEAR_ENDS = 0.005
END_POINTS = (0.125, 0.375, 0.625, 0.875)


class VelocityLimits(ConstraintFamily):
    """lower_i <= q'_i <= upper_i (rad/s), lower < 0 < upper.

    Args:
        robot: the :class:`~drake_topt.robot.Robot`.
        limits: ``"model"`` (the URDF's ``<limit velocity>``), an (n,) array of positive rad/s
            (symmetric), or a pair ``(lower, upper)`` of (n,) arrays, rad/s.
    """

    name = "velocity"
    builtin_per_joint = True
    accepts_margins = True
    pointwise_ratios = True
    integrable = True

    def __init__(self, robot, limits="model", *, name: str = "velocity"):
        self.joint_names = robot.joint_names
        self.name = name
        if isinstance(limits, str):
            if limits != "model":
                raise ValueError(f"velocity_limits must be 'model', None or an array of one "
                                 f"positive number per joint (rad/s), got {limits!r}")
            lower, upper = np.asarray(robot.velocity_lower, float), np.asarray(robot.velocity_upper,
                                                                                float)
            bad = np.flatnonzero(~((lower < 0) & (upper > 0)))
            if bad.size:
                i = bad[0]
                raise ValueError(f"the model's velocity limits of joint {robot.joint_names[i]!r} "
                                 f"are [{lower[i]}, {upper[i]}] rad/s, which do not contain 0; "
                                 "pass velocity_limits explicitly")
            self.lower, self.upper = lower, upper
        elif isinstance(limits, tuple) and len(limits) == 2:
            self.lower, self.upper = joint_band(robot, *limits, "velocity")
            if np.any(self.lower >= 0) or np.any(self.upper <= 0):
                raise ValueError("velocity limits (lower, upper) must have lower < 0 < upper")
        else:
            v = joint_vector(robot, limits, "velocity_limits", positive=True)
            self.lower, self.upper = -v, v

    @property
    def unlimited(self) -> bool:
        """True when every limit is infinite (the family adds nothing)."""
        return bool(np.all(np.isinf(self.lower) & np.isinf(self.upper)))

    def _weights(self, dh):
        limit = np.where(dh >= 0.0, self.upper[None, :], -self.lower[None, :])
        return (dh / limit) ** 2

    def add_to(self, tp, data) -> None:
        g, gm = margin_factors(data, self.name)  # the repair's local tightening: |q'| <= g v
        extra = []
        if data.midpoint_rows:  # quarter points near the ends too (see the module docstring)
            s = data.grid.s
            seg = np.flatnonzero((s[:-1] < QUARTER_ROWS_NEAR_ENDS)
                                 | (s[1:] > 1.0 - QUARTER_ROWS_NEAR_ENDS))
            ends = np.union1d(np.clip([0, 1, 2, s.size - 4, s.size - 3, s.size - 2], 0, s.size - 2),
                              np.flatnonzero((s[:-1] < END_ROWS_NEAR_ENDS)
                                             | (s[1:] > 1.0 - END_ROWS_NEAR_ENDS)))
            # PlanOptions.inner_rows: rows at the inner points of every segment instead
            inner = data.velocity_inner_points
            sites = ([(theta, np.arange(s.size - 1)) for theta in inner]
                     if inner else [(theta, seg) for theta in QUARTER_POINTS])
            sites += [(theta, ends) for theta in END_POINTS if theta not in inner]
            dh = data.path.evaluate(np.concatenate(  # h' at all of them in one evaluation
                [s[j] + theta * (s[j + 1] - s[j]) for theta, j in sites])).dh
            start = 0
            for theta, j in sites:
                extra.append((theta, j, self._weights(dh[start:start + j.size]) / gm[j] ** 2))
                start += j.size
        add_b_rows(tp, self._weights(data.dyn.dh) / g**2,
                   self._weights(data.mid.dh) / gm**2 if data.midpoint_rows else None, extra)

    def check_boundary_speeds(self, data) -> None:
        for k, speed, what in data.boundaries():
            qd = data.dyn.dh[k] * speed
            over = np.flatnonzero((qd > self.upper) | (qd < self.lower))
            if over.size:
                i = over[0]
                raise InfeasiblePathError(
                    f"{what} = {speed:.6g} 1/s moves joint {self.joint_names[i]!r} at "
                    f"{qd[i]:.4g} rad/s at s = {data.dyn.s[k]:.6g}, outside its velocity limits "
                    f"[{self.lower[i]:.4g}, {self.upper[i]:.4g}] rad/s", s=float(data.dyn.s[k]),
                    joint=self.joint_names[i], constraint=self.name)

    def measure(self, motion):
        return band_check(self.name, motion.v, self.lower, self.upper, motion.s, motion.t,
                          self.joint_names, "rad/s")

    def ratios(self, motion):
        return band_ratio_rows(motion.v, self.lower, self.upper)

    def describe(self) -> dict:
        return {"lower_rad_per_s": self.lower.tolist(), "upper_rad_per_s": self.upper.tolist()}

    def toppra_form(self):
        return self

    def add_to_toppra(self, toppra, discretization) -> None:
        toppra.AddJointVelocityLimit(self.lower, self.upper)
