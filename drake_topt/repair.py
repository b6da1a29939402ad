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

Every round from :data:`~drake_topt.solve.PREDICTION_MIN_POINTS` grid points on is solved with
the rows that bind at the previous solve, near it (its (a, b, c) as the row screen's prediction:
:func:`drake_topt.solve.solve_transcription`); the screen is exact, so the round's plan is the
complete program's, in a solve of about half its rows.

What happened is recorded in a :class:`RepairRecord` (``PlanResult.repair``). The loop itself is
:func:`repair_attempt`; its rounds are attempts of :mod:`drake_topt.stages` (below this module and
the planner), and the one call back into the whole pipeline, the boundary-speed search, is handed
in as a callable: the planner imports this module, never the reverse.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from drake_topt.constraints import PathData
from drake_topt.constraints.base import holds
from drake_topt.errors import InfeasiblePathError, PlanVerificationError
from drake_topt.path_data import path_data
from drake_topt.result import PlanResult
from drake_topt.stages import Attempt, Problem, attempt
from drake_topt.transcription import Grid

__all__ = ["RelaxationTangent", "RepairRecord", "gap_points", "failing_segments", "pieces",
           "refine_grid", "repair_attempt", "verification_error", "BISECTION_STEPS"]

#: Bisection steps on a boundary speed when the relaxation hid an infeasible problem.
BISECTION_STEPS = 7

#: The local tightening narrows a failing family's band by this many times the measured excess
#: at the points beside each failing segment and up to TIGHTEN_SPREAD points beyond.
TIGHTEN_FACTOR = 1.5
TIGHTEN_SPREAD = 1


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
        if check is None or holds(check, tolerance):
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


# ------------------------------------------------------------------------------------ loop
def repair_attempt(problem: Problem, first: Attempt, record: RepairRecord, timings: dict, *,
                   replan) -> Attempt:
    """Relaxation, tightening and refinement rounds (see the module docstring) after the attempt
    ``first`` of ``problem`` failed its dense check, until the check passes (and the relaxation
    rounds stop improving t_f); returns the best verified attempt, else the last one. Each round
    is one more :func:`drake_topt.stages.attempt`, logged in ``record``; ``timings`` (s) gathers
    their stages.

    ``replan``: the whole pipeline, ``replan(problem) -> PlanResult`` (the planner's first
    attempt and its repair, never raising for a failed verification), which the boundary-speed
    search runs on probes of ``problem`` when a relaxation round turns out infeasible
    (:func:`_hidden_infeasibility`). It is handed in so that this module needs no import of the
    planner (which imports this one)."""
    opts = problem.options
    if not opts.friction:
        # A rigid-body plan breaks the complete model's limits by its model error, which no
        # repair of the scheme removes: it is returned with repair=False only.
        return first
    families = {f.name: f for f in problem.families}
    current, data, best = first, first.data, None
    tangent, last_kind, previous_time = None, "first", first.solution.traversal_time
    stalled = 0  # refinement rounds in a row that did not shrink the excess by a quarter
    relax_stalled = 0  # relaxation rounds in a row that did not shrink it
    tight_stalled = 0  # tightening rounds in a row that did not shrink it
    for _ in range(opts.max_repair_rounds):
        v, sol = current.verification, current.solution
        failing = [families[ch.name] for ch in v.failures() if ch.name in families]
        fixed = np.zeros(sol.s.size, dtype=bool)
        fixed[[0, -1]] = True  # fixed speeds, or free stationary ends (a3 = 0 there)
        points = gap_points(sol.b, sol.c, opts.relaxation_gap_tolerance, fixed=fixed)
        # A relaxation round pays only where the gap explains the excess (elsewhere it moved t_f
        # by 1e-6 and the excess not at all: two wasted solves before the tightening on long
        # taught paths).
        relaxed = _gap_explains(current, failing, points, opts.verify_tolerance)
        improving = (last_kind == "relaxation" and previous_time - sol.traversal_time
                     > opts.repair_improvement * previous_time)
        if (not v.passed and relaxed and points.any() and relax_stalled < 2) or (
                v.passed and improving):
            kind = "relaxation"
            tangent = (RelaxationTangent(sol.s, sol.a, sol.b, points) if tangent is None
                       else tangent.relinearized(sol.a, sol.b, points))
            data = dataclasses.replace(data, tangent=tangent)
        elif not v.passed and tight_stalled < 2 and any(f.accepts_margins for f in failing) and (
                opts.local_repair == "tighten" or stalled >= 2):
            kind, data = "tightening", _tightened(data, failing, current, opts)
        elif not v.passed and stalled < 2 and (refined := _refined(problem, data, tangent,
                                                                    current)) is not None:
            kind = "refinement"
            data, tangent, refined_spans = refined
        elif not v.passed and tight_stalled < 2 and any(f.accepts_margins for f in failing):
            kind, data = "tightening", _tightened(data, failing, current, opts)  # nothing to split
        else:
            break
        previous_time = sol.traversal_time
        t0 = time.perf_counter()
        try:
            current = attempt(problem, data, timings, prediction=_prediction(sol, data.grid.s))
        except InfeasiblePathError as e:
            if kind == "tightening":
                break  # narrowed too far: what is left is reported as unverified
            if kind != "relaxation":
                raise
            raise _hidden_infeasibility(problem, current, e, replan) from None
        record.count(kind, time.perf_counter() - t0)
        record.log(kind, data.grid.num_points, current.solution.traversal_time,
                   current.verification)
        shrunk = (current.verification.passed or current.verification.worst.max_ratio - 1.0
                  <= 0.75 * (v.worst.max_ratio - 1.0))
        if kind == "relaxation" and not v.passed:
            relax_stalled = 0 if shrunk else relax_stalled + 1
        if kind == "tightening":
            tight_stalled = 0 if shrunk else tight_stalled + 1
        if kind == "refinement":
            # Stalled: the worst sample stays inside the refined segments without shrinking (an
            # excess that moves elsewhere is a new one, and refined in its turn).
            new = current.verification.worst
            inside = np.any((refined_spans[:, 0] <= new.s) & (new.s <= refined_spans[:, 1]))
            stalled = stalled + 1 if inside and not shrunk else 0
        last_kind = kind
        if current.verification.passed and (
                best is None or current.solution.traversal_time <= best.solution.traversal_time
                or not best.verification.passed):
            best = current
    return best if best is not None else current


def _prediction(sol, s_new) -> np.ndarray:
    """The previous solve's (a, b, c), stacked, on the grid ``s_new`` of the next round (the same
    grid, or a refined one: interpolated): the rows that bind there are the ones the next solve
    keeps (:func:`drake_topt.solve.solve_transcription`)."""
    if sol.s.size == s_new.size and np.array_equal(sol.s, s_new):
        return np.concatenate([sol.a, sol.b, sol.c])
    return np.concatenate([np.interp(s_new, sol.s, x) for x in (sol.a, sol.b, sol.c)])


def _gap_explains(current: Attempt, failing, points, tolerance: float) -> bool:
    """Whether the relaxation gap can explain the excess of a failing family that uses the
    relaxed speed: at a gap point (``points``) within two grid points of a segment where that
    family fails, the family's :meth:`relaxation_error` is at least a quarter of the excess
    there (a family that does not say counts as explained)."""
    sol = current.solution
    for fam in failing:
        if not fam.uses_relaxed_speed:
            continue
        excess = failing_segments(current.motion, [fam], sol.t, tolerance)
        near = np.zeros(sol.s.size)  # the largest excess of a segment within two points
        for shift in range(-2, 4):  # segment j touches points j and j + 1
            idx = np.arange(excess.size) + shift
            ok = (idx >= 0) & (idx < near.size)
            np.maximum.at(near, idx[ok], excess[ok])
        error = fam.relaxation_error(current.data, sol.b, sol.c)
        mask = points & (near > 0)
        if error is None and np.any(mask):
            return True
        if error is not None and np.any(mask & (np.asarray(error) >= 0.25 * near)):
            return True
    return False


def _tightened(data: PathData, failing, current: Attempt, opts) -> PathData:
    """``data`` with the failing families' bands narrowed (``PathData.margins``) at the grid
    points beside each failing segment by 1.5 times its measured excess (at most by half)."""
    sol = current.solution
    excess = failing_segments(current.motion, failing, sol.t, opts.verify_tolerance)
    at_points = np.maximum(np.append(excess, 0.0), np.insert(excess, 0, 0.0))
    # ... and at the points up to TIGHTEN_SPREAD beyond (the peak of a narrowed band moves to
    # its neighbours: one round, where the points beside the segment alone took two on long
    # taught paths)
    spread = at_points.copy()
    for shift in range(1, TIGHTEN_SPREAD + 1):
        spread[shift:] = np.maximum(spread[shift:], at_points[:-shift])
        spread[:-shift] = np.maximum(spread[:-shift], at_points[shift:])
    margins = dict(data.margins or {})
    for fam in failing:
        if fam.accepts_margins:
            margins[fam.name] = margins.get(fam.name, 0.0) + np.minimum(TIGHTEN_FACTOR * spread,
                                                                        0.5)
    return dataclasses.replace(data, margins=margins)


def _refined(problem: Problem, data: PathData, tangent, current: Attempt):
    """The path data on the grid with the failing segments split (:func:`pieces`), the
    relaxation tangent carried over, and the spans (M, 2) of s that were split; ``None`` when no
    segment is to be split. Resets the families (their linearizations belong to the old grid)."""
    opts, sol = problem.options, current.solution
    excess = failing_segments(current.motion, problem.families, sol.t, opts.verify_tolerance)
    if not excess.any():
        return None
    split = pieces(excess, opts.verify_tolerance)
    # Inside the window where an acceleration ramp falls to zero at a rest end, s' decays
    # towards the end (exponentially under the linear ramp) and the end segment is timed by the
    # time law's quintic (time_law.REST_END_KAPPA): split segments there carry b near the
    # solver's tolerance (b ~ 0 inside the path: "the path speed vanishes") and their excess
    # grows instead of shrinking. There the repair tightens instead.
    s_grid = data.grid.s
    for fam in problem.families:
        ramp = fam.ramp
        if ramp is None:
            continue
        if problem.s_dot_start == 0.0:
            split[s_grid[1:] <= ramp.s_lo] = 1
        if problem.s_dot_end == 0.0:
            split[s_grid[:-1] >= ramp.s_hi] = 1
    if not np.any(split > 1):
        return None
    spans = np.column_stack([data.grid.s[:-1], data.grid.s[1:]])[split > 1]
    s_new = refine_grid(data.grid.s, split)
    data = path_data(problem, Grid(s_new))
    if tangent is not None:
        tangent = tangent.on_grid(s_new)
        data = dataclasses.replace(data, tangent=tangent)
    for fam in problem.families:
        fam.reset()
    return data, tangent, spans


def _hidden_infeasibility(problem: Problem, attempt: Attempt, error, replan):
    """A relaxation round was infeasible: the relaxed optimum broke the limits (its c below
    sqrt(b)), and with sqrt(b) bounded by its tangent at that optimum no motion is left. The
    tangent rows are conservative (far from the linearization point they exclude motions that
    do meet the limits), so this alone proves nothing; it is the signature of the case where the
    relaxation hides an infeasible boundary speed (seen: an end speed above what viscous friction
    lets the torque band hold). Find which boundary speed it is and the largest one at which the
    problem plans (bisection on that speed, each probe a repaired plan) and report both; without
    a nonzero boundary speed near the failure, the infeasibility as the solver reported it.
    ``replan(problem) -> PlanResult`` runs the whole pipeline on a probe (see
    :func:`repair_attempt`)."""
    worst = attempt.verification.worst
    s_bad = worst.s if error is None or error.s is None else error.s
    ends = [(name, v) for name, v, near in
            (("s_dot_start", problem.s_dot_start, s_bad <= 0.5),
             ("s_dot_end", problem.s_dot_end, s_bad > 0.5)) if v > 0.0 and near]
    if not ends:
        return error
    if not problem.bisect:  # a probe of the search itself: infeasible at this speed
        return error if error is not None else InfeasiblePathError(
            "infeasible at this boundary speed", s=float(s_bad), joint=worst.joint,
            constraint=worst.name)
    which, speed = ends[0]
    lo, hi = 0.0, speed
    for _ in range(BISECTION_STEPS):
        trial = 0.5 * (lo + hi)
        probe = dataclasses.replace(problem, **{which: trial}, bisect=False,
                                    options=problem.options.replace(repair=True))
        try:
            ok = replan(probe).verification.passed
        except InfeasiblePathError:
            ok = False
        lo, hi = (trial, hi) if ok else (lo, trial)
    cause = (f"the {worst.name} limit of joint {worst.joint!r} ({worst.value:.4g} against "
             f"{worst.limit:.4g}) at s = {worst.s:.4g}" if error is None else str(error))
    return InfeasiblePathError(
        f"infeasible: with {which} = {speed:.6g} 1/s no motion meets the limits near that end "
        f"under viscous friction (the relaxation c^2 <= b hid it; {cause}); the largest feasible "
        f"{which} found is {lo:.4g} 1/s (bisection to {speed / 2**BISECTION_STEPS:.2g} 1/s)",
        s=float(s_bad), joint=worst.joint, constraint=worst.name, boundary=which,
        feasible_speed=float(lo))


def verification_error(problem: Problem, result: PlanResult) -> PlanVerificationError:
    """The ``PlanVerificationError`` that :func:`drake_topt.plan` raises for ``result``, whose
    repaired plan still fails its dense check: the worst failure first, the others after it, the
    repair rounds run, and a hint where a rigid-body plan (``friction=False``) fails a torque
    limit; the plan rides along in ``.result``."""
    failures = result.verification.failures()
    worst = failures[0]
    more = "; ".join(repr(ch) for ch in failures[1:])
    return PlanVerificationError(
        f"the planned motion breaks the {worst.name} limit of {worst.joint!r} at s = "
        f"{worst.s:.6g} by {100 * (worst.max_ratio - 1):.3g} % ({worst.value:.6g} against "
        f"{worst.limit:.6g}) beyond the tolerance {problem.options.verify_tolerance:g}, after "
        f"{result.repair.relaxation_rounds} relaxation, {result.repair.refinement_rounds} "
        f"refinement and {result.repair.tightening_rounds} tightening rounds"
        + (f"; also {more}" if more else "") + " (the best plan found is in .result)"
        + (_RIGID_HINT if not problem.options.friction and "torque" in worst.name else ""),
        result=result, constraint=worst.name, joint=worst.joint, s=worst.s,
        excess=worst.max_ratio - 1.0)


#: Appended to a torque failure of a plan made with ``friction=False``: the verification uses the
#: complete model (1), so the friction the plan left out shows up as a torque excess that no
#: repair round removes.
_RIGID_HINT = ("; this plan was made without friction (friction=False) and is verified against "
               "the complete model (1), which has it: plan with friction=True, or pass "
               "repair=False for the rigid-body plan with a warning")
