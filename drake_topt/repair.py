"""Repair of a plan whose dense verification fails: the pieces ``plan()`` loops over.

The single solve of the paper's scheme can return a motion that breaks its limits in two ways that
the planner can repair (with ``PlanOptions.repair``, the default):

* **The relaxation is not tight.** The families with a viscous term a3 c (torque, motor torque) use
  the relaxed speed c <= sqrt(b); where a larger c makes a row harder, the solver may set c below
  sqrt(b), and the returned motion, which moves at sqrt(b), breaks the limit. The repair is a
  convex-concave (sequential convex) procedure, as for the convex-concave constraints of Debrouwere
  et al., IEEE T-RO 2013: at the grid points where the gap |c - sqrt(b)| / sqrt(b) exceeds
  ``PlanOptions.relaxation_gap_tolerance`` (and their neighbours), the families add the harder
  side once more with sqrt(b) replaced by its tangent at the last solution b0 (a
  :class:`RelaxationTangent`), which lies above sqrt(b): every solution of such a round meets the
  limit with s' = sqrt(b) at those points. Rounds re-linearize at the new solution until the
  dense check passes and the traversal time improves by less than
  ``PlanOptions.repair_improvement`` (relative).
* **Between grid points.** Where the dense samples still exceed a limit, the failing families'
  bands (torque, velocity, acceleration) are narrowed at the grid points beside the failing
  segments by 1.5 times the measured excess (``PathData.margins``; ``local_repair="tighten"``,
  the default), or the segments around them are split (:func:`pieces`, :func:`refine_grid`; the
  grid becomes non-uniform; ``local_repair="refine"``), and the problem solved again, until the
  check passes. Either falls back to the other when two rounds in a row leave the excess
  unshrunk (refinement stalls next to Coulomb reversals and inside a ramp's window at a rest end;
  families without margins, e.g. the Cartesian speed, are always refined). On 500 random cases
  (``analysis/robustness.py``, 336 of them repaired) tightening needed 1.29 solves on average
  against 2.01 for refinement, for a traversal time 0.03 % longer (median; at most 0.68 %).

What happened is recorded in a :class:`RepairRecord` (``PlanResult.repair``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["RelaxationTangent", "RepairRecord", "gap_points", "failing_segments", "pieces",
           "refine_grid"]


@dataclasses.dataclass(frozen=True, eq=False)
class RelaxationTangent:
    """The linearization point of the relaxation repair on one grid.

    Attributes:
        s: shape (N,), the grid.
        a0, b0: shape (N,), s'' (1/s^2) and s'^2 (1/s^2) of the previous solution on that grid.
        points: shape (N,) bool, grid points where the families bound sqrt(b) by its tangent at
            b0 (their midpoint and Coulomb-crossing rows in adjacent segments too).
    """

    s: np.ndarray
    a0: np.ndarray
    b0: np.ndarray
    points: np.ndarray

    @property
    def floor(self) -> float:
        """Smallest b at which a tangent is taken, 1/s^2 (any b0 > 0 gives an upper bound)."""
        return 1e-8 * max(float(np.max(self.b0)), 1e-12)

    def b_at(self, ds, seg, theta) -> np.ndarray:
        """b0 of the collocation's quadratic interpolant at s_j + theta ds_j, shape of ``seg``."""
        seg, theta = np.broadcast_arrays(np.asarray(seg), np.asarray(theta, float))
        a, b = self.a0, self.b0
        return np.maximum(b[seg] + ds[seg] * ((2.0 * theta - theta**2) * a[seg]
                                              + theta**2 * a[seg + 1]), 0.0)

    def relinearized(self, a, b, points) -> "RelaxationTangent":
        """The tangent at the solution (a, b) on the same grid, with ``points`` added."""
        return RelaxationTangent(self.s, np.array(a, float), np.array(b, float),
                                 self.points | points)

    def on_grid(self, s_new) -> "RelaxationTangent":
        """The same linearization carried to a refined grid (linear interpolation in s); a new
        point is marked where an old neighbour was."""
        marked = np.interp(s_new, self.s, self.points.astype(float)) > 0.0
        return RelaxationTangent(s_new, np.interp(s_new, self.s, self.a0),
                                 np.interp(s_new, self.s, self.b0), marked)


def gap_points(b, c, tolerance: float, *, fixed=None, spread: int = 2) -> np.ndarray:
    """Grid points where the relative relaxation gap (sqrt(b) - c) / sqrt(b) exceeds
    ``tolerance`` (b not ~0), widened by ``spread`` neighbours each side, shape (N,) bool.
    ``fixed`` (N,) bool: points whose speed is fixed (boundary speeds), never marked."""
    b = np.maximum(np.asarray(b, float), 0.0)
    root = np.sqrt(b)
    significant = b > 1e-9 * max(float(b.max()), 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = np.where(significant, (root - np.asarray(c, float)) / root, 0.0)
    bad = gap > tolerance
    if fixed is not None:
        bad &= ~np.asarray(fixed, bool)
    out = bad.copy()
    for k in range(1, spread + 1):
        out[k:] |= bad[:-k]
        out[:-k] |= bad[k:]
    return out


def failing_segments(motion, families, t_grid, tolerance: float) -> np.ndarray:
    """The relative excess (ratio - 1) of the worst dense sample of each grid segment over the
    limits of the families that fail the check, shape (N - 1,) (0 where none exceeds
    ``1 + tolerance / 2``, a margin so that one refinement usually suffices). Samples are assigned
    to segments by their time (the samples at the path's breaks and Coulomb reversals fall between
    the regular ones); a sample at a grid point counts for both segments beside it. A family that
    gives no per-sample :meth:`~drake_topt.constraints.base.ConstraintFamily.ratios` marks its
    worst sample only."""
    K = motion.t.size
    num_seg = t_grid.size - 1
    excess = np.zeros(K)
    for fam in families:
        check = fam.measure(motion)
        if check is None or check.max_ratio <= 1.0 + tolerance:
            continue
        r = fam.ratios(motion)
        if r is None:
            k = int(np.argmin(np.abs(motion.t - check.t)))
            excess[k] = max(excess[k], check.max_ratio - 1.0)
        else:
            excess = np.maximum(excess, np.where(np.asarray(r) > 1.0 + 0.5 * tolerance,
                                                 np.asarray(r) - 1.0, 0.0))
    seg = np.zeros(num_seg)
    own = np.clip(np.searchsorted(t_grid, motion.t, side="right") - 1, 0, num_seg - 1)
    np.maximum.at(seg, own, excess)
    on_point = np.asarray(motion.grid_index)[1:]  # grid point k >= 1 also ends segment k - 1
    np.maximum.at(seg, np.arange(1, t_grid.size) - 1, excess[on_point])
    return seg


def pieces(excess, tolerance: float, *, most: int = 8) -> np.ndarray:
    """How many pieces to split each segment into, shape (N - 1,) int: 1 where ``excess`` is 0;
    else about excess / tolerance (the excess between grid points shrinks at least linearly with
    the segment length, as s' ~ sqrt(distance) near a rest end), from 2 to ``most``; the
    neighbours of a split segment are halved."""
    excess = np.asarray(excess, float)
    k = np.where(excess > 0, np.clip(np.ceil(excess / tolerance), 2, most), 1).astype(int)
    near = np.zeros(k.size, dtype=bool)
    near[1:] |= k[:-1] > 1
    near[:-1] |= k[1:] > 1
    return np.where((k == 1) & near, 2, k)


def refine_grid(s, pieces_per_segment) -> np.ndarray:
    """The grid ``s`` with segment j split into ``pieces_per_segment[j]`` equal pieces (a bool
    array: True splits it in two). Zero-length segments (the two points at a break of a C1
    path) stay as they are."""
    s = np.asarray(s, float)
    k = np.asarray(pieces_per_segment)
    k = np.where(k, 2, 1) if k.dtype == bool else k.astype(int)
    k = np.where(np.diff(s) > 0.0, k, 1)
    new = [s]
    for m in np.unique(k[k > 1]):
        j = np.flatnonzero(k == m)
        frac = np.arange(1, m) / m
        new.append((s[j, None] + np.diff(s)[j, None] * frac[None, :]).ravel())
    return np.sort(np.concatenate(new))


@dataclasses.dataclass
class RepairRecord:
    """What ``plan()`` did after its first solve (``PlanResult.repair``).

    Attributes:
        enabled: ``PlanOptions.repair``.
        first_passed: whether the first solve's motion already passed the dense check.
        passed: whether the returned motion passes it.
        relaxation_rounds: solves of the relaxation repair.
        refinement_rounds: solves on refined grids.
        tightening_rounds: solves with bands narrowed locally by the measured excess (when
            refinement stops shrinking it).
        points_added: grid points added by refinement (the final N minus the first).
        initial_gap, final_gap: relaxation gap max |c - sqrt(b)| / sqrt(b) of the first and the
            returned solve.
        relaxation_time, refinement_time: wall time of those rounds (tightening counted with
            refinement) (transcription, solve, time
            law, result and verification), s.
        history: one entry per solve: kind (``"first"``, ``"relaxation"``, ``"refinement"``),
            N, traversal time (s), worst family and its dense ratio, gap.
    """

    enabled: bool = True
    first_passed: bool = True
    passed: bool = True
    relaxation_rounds: int = 0
    refinement_rounds: int = 0
    tightening_rounds: int = 0
    points_added: int = 0
    initial_gap: float = 0.0
    final_gap: float = 0.0
    relaxation_time: float = 0.0
    refinement_time: float = 0.0
    history: list = dataclasses.field(default_factory=list)

    @property
    def rounds(self) -> int:
        return self.relaxation_rounds + self.refinement_rounds + self.tightening_rounds

    def count(self, kind: str, elapsed: float) -> None:
        """One more round of ``kind`` that took ``elapsed`` s."""
        setattr(self, f"{kind}_rounds", getattr(self, f"{kind}_rounds") + 1)
        if kind == "relaxation":
            self.relaxation_time += elapsed
        else:
            self.refinement_time += elapsed

    def log(self, kind, num_points, traversal_time, verification) -> None:
        worst = verification.worst if verification.checks else None
        self.history.append({
            "kind": kind, "num_points": int(num_points), "traversal_time_s": float(traversal_time),
            "worst": None if worst is None else worst.name,
            "worst_ratio": None if worst is None else float(worst.max_ratio),
            "relaxation_gap": float(verification.relaxation_gap), "passed": verification.passed})

    def line(self) -> str:
        """One line for the command line."""
        if not self.enabled:
            return "repair: off (the single solve of the paper's scheme)"
        if self.first_passed:
            return "repair: none needed (the first solve verified)"
        state = "verified" if self.passed else "NOT verified"
        return (f"repair: {state} after {self.relaxation_rounds} relaxation, "
                f"{self.refinement_rounds} refinement and {self.tightening_rounds} tightening "
                f"rounds (+{self.points_added} grid points, "
                f"gap {self.initial_gap:.1e} -> {self.final_gap:.1e}, "
                f"{self.relaxation_time + self.refinement_time:.2f} s)")

    def as_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["relaxation_time_s"] = out.pop("relaxation_time")
        out["refinement_time_s"] = out.pop("refinement_time")
        return out
