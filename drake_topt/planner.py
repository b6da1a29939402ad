"""``plan``: robot and path -> path dynamics -> transcription -> solve -> result -> verification.

:func:`plan` reads as its pipeline: :func:`_validate` the public boundary into a :class:`_Problem`,
compute the :func:`_path_data` (coefficients of (2) at the grid points and segment midpoints), then
in rounds (one, unless a family linearizes a non-convex limit and asks for more):
:func:`_transcribe` the SOCP, :func:`_solve` it through the attempt chain, and turn the grid
solution into time with :func:`_time_law`; finally :func:`_assemble` the trajectories and
:func:`_verify` them densely against the complete model (1) (one :func:`_attempt`). When the
check fails, :func:`_repair` runs further attempts (:mod:`drake_topt.repair`) and :func:`plan`
returns only a verified plan or raises ``PlanVerificationError``.
"""

from __future__ import annotations

import dataclasses
import numbers
import time

import numpy as np

from drake_topt._deprecation import torque_midpoints_as_midpoint_rows
from drake_topt.constraints import (AccelerationLimits, ConstraintFamily, PathData,
                                    families_from_keywords)
from drake_topt.constraints.base import KnotDynamics
from drake_topt.constraints.jerk import JerkPenalty, jerk_figures
from drake_topt.constraints.keywords import LIMIT_KEYWORDS
from drake_topt.errors import InfeasiblePathError, PlanVerificationError, SolverFailedError
from drake_topt.options import PlanOptions
from drake_topt.path import JointPath, PathSamples
from drake_topt.path_dynamics import compute_path_dynamics
from drake_topt.repair import (RelaxationTangent, RepairRecord, failing_segments, gap_points,
                               pieces, refine_grid)
from drake_topt.result import PlanResult
from drake_topt.robot import Robot
from drake_topt.solve import SolveStatus, attempts_for, solve_transcription
from drake_topt.time_law import time_scaling
from drake_topt.transcription import Grid, PaperObjective, SegmentObjective, TranscriptionProgram
from drake_topt.validation import nonnegative
from drake_topt.verification import sample_motion, verify

__all__ = ["plan", "PAPER_SMOOTH"]

#: Bisection steps on a boundary speed when the relaxation hid an infeasible problem.
BISECTION_STEPS = 7

#: Relative size of ||h'|| below which a grid point counts as stationary (h' = 0).
STATIONARY_TOLERANCE = 1e-8


def _paper_smooth() -> dict:
    from drake_topt.robot_data import bundled_robot_data

    return bundled_robot_data("m16ib").smooth.plan_keywords()


def __getattr__(name):
    """``PAPER_SMOOTH``: Section V of the paper for the bundled FANUC M-16iB (from
    ``models/m16ib/planning.yaml``): acceleration limits (rad/s^2) with the linear ramp
    (s_lo, s_hi) = (0.02, 0.98) and the total-jerk weight lambda = 0.02:
    ``plan(robot, path, **PAPER_SMOOTH)`` (six joints).

    Read on first access and kept (PEP 562), so that importing the package reads no files.
    """
    if name == "PAPER_SMOOTH":
        value = globals()["PAPER_SMOOTH"] = _paper_smooth()
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), "PAPER_SMOOTH"})


#: Which limit keywords build which family (a family in ``constraints=`` of the same name replaces
#: the keyword's family when these keywords are left at their defaults).
_FAMILY_KEYWORDS = {
    "torque": ("torque_lower", "torque_upper"), "velocity": ("velocity_limits",),
    "motor_torque": ("motor_torque_limits",), "acceleration": ("acceleration_limits",),
    "jerk": ("jerk_weight",), "cartesian_speed": ("cartesian_speed_limit",),
    "torque_rate": ("torque_rate_limits",),
}


@dataclasses.dataclass(frozen=True, eq=False)
class _Problem:
    """A validated planning problem."""

    robot: Robot
    path: JointPath
    families: tuple
    options: PlanOptions
    s_dot_start: float
    s_dot_end: float
    bisect: bool = True  # search the largest feasible boundary speed (not inside that search)


@dataclasses.dataclass(frozen=True, eq=False)
class _GridSolution:
    """One round's solution on the grid and its time law."""

    s: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    t: np.ndarray  # times of the grid points, s
    time_scaling: object  # u(t), the path's own parameter
    traversal_time: float
    objective_time: float
    paper_time: np.ndarray | None


def plan(robot: Robot, path, *, s_dot_start: float = 0.0, s_dot_end: float = 0.0,
         options: PlanOptions | None = None, constraints=(),
         torque_lower=None, torque_upper=None, velocity_limits="model", acceleration_limits=None,
         acceleration_ramp=None, jerk_weight: float = 0.0, cartesian_speed_limit=None,
         cartesian_frame=None, motor_torque_limits=None, torque_rate_limits=None,
         num_points: int | None = None, solver: str | None = None, objective: str | None = None,
         alpha: float | None = None, friction: bool | None = None,
         midpoint_rows: bool | None = None, s_ddot_regularization: float | None = None,
         fallback: bool | None = None, verify_samples: int | None = None,
         verify_tolerance: float | None = None, control_period: float | None = None,
         max_rounds: int | None = None,
         repair: bool | None = None, row_screening: bool | str | None = None,
         torque_midpoints: bool | None = None) -> PlanResult:
    """Plan the time-optimal motion of ``robot`` along ``path`` under the complete model (1).

    Args:
        robot: the :class:`~drake_topt.robot.Robot`.
        path: a :class:`~drake_topt.path.JointPath` (or any pydrake ``Trajectory`` of h(s)).
        s_dot_start, s_dot_end: boundary path speeds s'(0), s'(1) >= 0, 1/s (rest: 0).
        options: :class:`~drake_topt.options.PlanOptions`; the option keywords below override
            its fields (``None``: not given).
        constraints: further constraint families
            (:class:`~drake_topt.constraints.base.ConstraintFamily`, user-written ones included).
            A family named like a keyword's family (``"torque"``, ``"velocity"``, ...) replaces
            it when those keywords are left at their defaults.

    Limit keywords (each builds its family; see :mod:`drake_topt.constraints`):
        torque_lower, torque_upper: link-side torque limits, (n,), N m; default the robot's.
        velocity_limits: joint speed limits: ``"model"`` (the URDF's, default), None (off), an
            (n,) array of rad/s (symmetric) or a pair (lower, upper).
        acceleration_limits: qdd_max, (n,), rad/s^2, eq. (13); None: none.
        acceleration_ramp: the ramp shape of the acceleration limits: a
            :class:`~drake_topt.constraints.ramps.LinearRamp` (the paper's; also given as the pair
            ``(s_lo, s_hi)``), a :class:`~drake_topt.constraints.ramps.PowerRamp` (its traversal
            time converges as N grows), or None (flat).
        jerk_weight: lambda >= 0 of the total-jerk penalty (14)-(15) (needs acceleration_limits).
        cartesian_speed_limit: m/s limit on the speed of ``cartesian_frame`` (default
            ``robot.tool_frame``); None: off.
        motor_torque_limits: motor-side torque limits |tau_i| / r_i <= u_max_i, (n,), N m motor
            side; None: off.
        torque_rate_limits: |d tau_i / dt| <= r_i, (n,) or one number, N m/s, link side; None: off.

    Option keywords (fields of :class:`~drake_topt.options.PlanOptions`): ``num_points``,
    ``solver``, ``objective``, ``alpha``, ``friction``, ``midpoint_rows``,
    ``s_ddot_regularization``, ``fallback``, ``verify_samples``, ``verify_tolerance``,
    ``control_period`` (s: the dense verification samples at least this densely, the rate at
    which a controller receives the motion; default 1e-3), ``max_rounds``, ``repair``,
    ``row_screening``. ``torque_midpoints`` is the deprecated name
    of ``midpoint_rows`` (it warns; giving both is a ``ValueError``).

    The guarantee (``repair=True``, the default): the result is returned only when its dense
    verification against the complete model (1) passes for every family at ``verify_tolerance``.
    A first solve that fails it is repaired (:mod:`drake_topt.repair`: convex-concave rounds where
    the relaxation c^2 <= b is not tight, local grid refinement where limits are exceeded between
    grid points, local tightening where refinement stops helping); ``result.repair`` records what
    was done. ``repair=False`` is the single solve of the paper's scheme, returned with a
    ``PlanVerificationWarning`` when it fails the check (for studies of the scheme itself).

    Returns:
        a :class:`~drake_topt.result.PlanResult`.

    Raises:
        ValueError: bad input (named in the message).
        InfeasiblePathError: no motion satisfies the limits (with s, joint and family when found;
            where a boundary speed is the cause, ``.boundary`` and the largest feasible speed
            found, ``.feasible_speed``).
        PlanVerificationError: the repaired plan still breaks a limit (family, joint, s and
            excess in the message; the best plan in ``.result``).
        SolverFailedError: the solver(s) failed, with their status.
    """
    t_start = time.perf_counter()
    if options is not None and not isinstance(options, PlanOptions):
        raise ValueError(f"options must be a PlanOptions (e.g. PlanOptions(**{{...}})), got "
                         f"{type(options).__name__}")
    if torque_midpoints is not None:
        midpoint_rows = torque_midpoints_as_midpoint_rows(torque_midpoints, midpoint_rows)
    opts = (options or PlanOptions()).replace(
        num_points=num_points, solver=solver, objective=objective, alpha=alpha, friction=friction,
        midpoint_rows=midpoint_rows, s_ddot_regularization=s_ddot_regularization,
        fallback=fallback, verify_samples=verify_samples, verify_tolerance=verify_tolerance,
        control_period=control_period, max_rounds=max_rounds, repair=repair,
        row_screening=row_screening)
    limits = dict(torque_lower=torque_lower, torque_upper=torque_upper,
                  velocity_limits=velocity_limits, acceleration_limits=acceleration_limits,
                  acceleration_ramp=acceleration_ramp, jerk_weight=jerk_weight,
                  cartesian_speed_limit=cartesian_speed_limit, cartesian_frame=cartesian_frame,
                  motor_torque_limits=motor_torque_limits, torque_rate_limits=torque_rate_limits)
    problem = _validate(robot, path, s_dot_start, s_dot_end, opts, limits, constraints)
    result = _plan(problem, t_start)
    if opts.repair and not result.verification.passed:
        raise _verification_error(problem, result)
    return result


def _plan(problem: _Problem, t_start: float) -> PlanResult:
    """The first solve and, with ``options.repair``, the repair rounds; never raises for a failed
    verification (the caller decides)."""
    opts = problem.options
    data = _path_data(problem, Grid(initial_grid(opts.num_points, problem.path)))
    timings = {"coefficients": time.perf_counter() - t_start, "build": 0.0, "solve": 0.0,
               "result": 0.0, "verification": 0.0}
    attempt = _attempt(problem, data, timings)
    record = RepairRecord(enabled=opts.repair, first_passed=attempt.verification.passed,
                          initial_gap=attempt.verification.relaxation_gap)
    record.log("first", data.grid.num_points, attempt.solution.traversal_time,
               attempt.verification)
    if opts.repair and not attempt.verification.passed:
        t_repair = time.perf_counter()
        attempt = _repair(problem, attempt, record, timings)
        timings["repair"] = time.perf_counter() - t_repair
    record.passed = attempt.verification.passed
    record.final_gap = attempt.verification.relaxation_gap
    record.points_added = attempt.data.grid.num_points - opts.num_points
    timings["plan"] = timings["coefficients"] + timings["build"] + timings["solve"]
    timings["total"] = time.perf_counter() - t_start
    solution, parts = attempt.solution, attempt.parts
    return PlanResult(
        robot_name=problem.robot.name, joint_names=problem.robot.joint_names, s=solution.s,
        a=solution.a, b=solution.b, c=solution.c, t=solution.t, tau=parts["tau"],
        qd=parts["qd"], qdd=parts["qdd"], traversal_time=solution.traversal_time,
        trajectory=parts["trajectory"],
        time_scaling=solution.time_scaling, objective_time=solution.objective_time,
        verification=attempt.verification, solver=attempt.stats, timings=timings,
        options=_options_record(problem, attempt.data), paper_time=solution.paper_time,
        constraints=problem.families, attempts=tuple(attempt.tried), rounds=attempt.rounds,
        repair=record, robot=problem.robot, path=problem.path)


@dataclasses.dataclass(frozen=True, eq=False)
class _Attempt:
    """One transcribe-solve-verify pass on one grid (with the families' rounds)."""

    data: PathData
    solution: _GridSolution
    stats: object
    tried: list
    rounds: int
    parts: dict
    motion: object
    verification: object


def _attempt(problem: _Problem, data: PathData, timings: dict) -> _Attempt:
    """The rounds that the families ask for, then the result and its dense verification."""
    opts = problem.options
    rounds, tried = 0, []
    while True:
        t0 = time.perf_counter()
        tp = _transcribe(problem, data)
        t1 = time.perf_counter()
        result, stats, attempts = _solve(problem, data, tp)
        tried.extend(attempts)
        solution = _time_law(problem, tp, result, stats)
        timings["build"] += t1 - t0
        timings["solve"] += time.perf_counter() - t1
        rounds += 1
        more = [f.name for f in problem.families
                if f.wants_another_round(data, solution, opts.verify_tolerance)]
        if not more or rounds >= opts.max_rounds:
            break
    t_result = time.perf_counter()
    parts = _assemble(problem, data, solution)
    timings["result"] += time.perf_counter() - t_result
    t_verify = time.perf_counter()
    motion, verification = _verify(problem, data, solution, parts, stats)
    timings["verification"] += time.perf_counter() - t_verify
    return _Attempt(data, solution, stats, tried, rounds, parts, motion, verification)


# ------------------------------------------------------------------------------------ repair
def _repair(problem: _Problem, first: _Attempt, record: RepairRecord, timings: dict) -> _Attempt:
    """Relaxation and refinement rounds (:mod:`drake_topt.repair`) until the dense check passes
    (and the relaxation rounds stop improving t_f); returns the best verified attempt, else the
    last one."""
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
            current = _attempt(problem, data, timings)
        except InfeasiblePathError as e:
            if kind == "tightening":
                break  # narrowed too far: what is left is reported as unverified
            if kind != "relaxation":
                raise
            raise _hidden_infeasibility(problem, current, e) from None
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


def _gap_explains(current: _Attempt, failing, points, tolerance: float) -> bool:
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


def _tightened(data: PathData, failing, current: _Attempt, opts) -> PathData:
    """``data`` with the failing families' bands narrowed (``PathData.margins``) at the grid
    points beside each failing segment by 1.5 times its measured excess (at most by half)."""
    sol = current.solution
    excess = failing_segments(current.motion, failing, sol.t, opts.verify_tolerance)
    at_points = np.maximum(np.append(excess, 0.0), np.insert(excess, 0, 0.0))
    margins = dict(data.margins or {})
    for fam in failing:
        if fam.accepts_margins:
            margins[fam.name] = margins.get(fam.name, 0.0) + np.minimum(1.5 * at_points, 0.5)
    return dataclasses.replace(data, margins=margins)


def _refined(problem: _Problem, data: PathData, tangent, current: _Attempt):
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
        ramp = getattr(fam, "ramp", None)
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
    data = _path_data(problem, Grid(s_new))
    if tangent is not None:
        tangent = tangent.on_grid(s_new)
        data = dataclasses.replace(data, tangent=tangent)
    for fam in problem.families:
        fam.reset()
    return data, tangent, spans


def _hidden_infeasibility(problem: _Problem, attempt: _Attempt, error):
    """A relaxation round was infeasible: the relaxed optimum broke the limits (its c below
    sqrt(b)), and with sqrt(b) bounded by its tangent at that optimum no motion is left. The
    tangent rows are conservative (far from the linearization point they exclude motions that
    do meet the limits), so this alone proves nothing; it is the signature of the case where the
    relaxation hides an infeasible boundary speed (seen: an end speed above what viscous friction
    lets the torque band hold). Find which boundary speed it is and the largest one at which the
    problem plans (bisection on that speed, each probe a repaired plan) and report both; without
    a nonzero boundary speed near the failure, the infeasibility as the solver reported it."""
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
            ok = _plan(probe, time.perf_counter()).verification.passed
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


def _verification_error(problem: _Problem, result: PlanResult) -> PlanVerificationError:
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


# ------------------------------------------------------------------------------------ validate
def _validate(robot, path, s_dot_start, s_dot_end, options, limits, constraints) -> _Problem:
    """Check the public arguments and build the families; returns the :class:`_Problem`."""
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a drake_topt.Robot, got {type(robot).__name__}")
    if not isinstance(path, JointPath):
        path = JointPath(path)
    if path.num_joints != robot.num_joints:
        raise ValueError(f"the path has dimension {path.num_joints} but robot {robot.name!r} has "
                         f"{robot.num_joints} joints")
    s_dot_start = nonnegative(s_dot_start, "s_dot_start (path speed ds/dt, 1/s)")
    s_dot_end = nonnegative(s_dot_end, "s_dot_end (path speed ds/dt, 1/s)")
    families = families_from_keywords(robot, **limits)
    extra = list(constraints or ())
    for fam in extra:
        if not isinstance(fam, ConstraintFamily):
            raise ValueError("constraints must be ConstraintFamily objects (see "
                             f"drake_topt.constraints), got {type(fam).__name__}")
    for fam in extra:
        same = [f for f in families if f.name == fam.name]
        if not same:
            continue
        keywords = _FAMILY_KEYWORDS.get(fam.name, ())
        given = [k for k in keywords if not _is_default(limits[k], LIMIT_KEYWORDS[k])]
        if given:
            raise ValueError(f"two {fam.name!r} families: the keyword(s) {given} and a "
                             f"{type(fam).__name__} in constraints; give one of them")
        families = [f for f in families if f.name != fam.name]
    families += extra
    names = [f.name for f in families]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"constraint family names must be unique within a plan; repeated: {dup}")
    breaks = path.curvature_breaks()
    rate = [f.name for f in families if hasattr(f, "grid_rates")]
    if breaks.size and rate:
        raise ValueError(f"torque_rate_limits need a C2 path: the torque jumps where h'' jumps, "
                         f"at s = {breaks[0]:.6g} (of {breaks.size} such breaks), whatever the "
                         "time law")
    from drake_topt import constraints as builtin

    for fam in families:
        names = getattr(fam, "joint_names", None)
        # The library's families carry one value per joint; a user's family may name a subset.
        ours = type(fam).__module__.startswith(builtin.__name__)
        if names is not None and (tuple(names) != tuple(robot.joint_names) if ours
                                  else not set(names) <= set(robot.joint_names)):
            raise ValueError(f"constraint family {fam.name!r} was built for the joints "
                             f"{list(names)}, not this robot's {list(robot.joint_names)}")
        fam.reset()
    return _Problem(robot, path, tuple(families), options, s_dot_start, s_dot_end)


def _is_default(value, default) -> bool:
    if default is None:
        return value is None
    if isinstance(default, str):
        return isinstance(value, str) and value == default
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and value == default


# ------------------------------------------------------------------------------------ path data
def _check_position_limits(robot, path, grid) -> None:
    """The path must stay within the joint position limits (rad), between grid points too: it is
    checked at 8 points per grid segment (at least 4001 in all) and at every break of the path
    (a spline can overshoot its waypoints between them)."""
    N = grid.s.size
    breaks = path.breaks()
    s = np.unique(np.concatenate([grid.s, np.linspace(0.0, 1.0, max(8 * (N - 1), 4000) + 1),
                                  [] if breaks is None else breaks]))
    h = np.asarray(path.trajectory.vector_values(path.to_parameter(s))).T
    # a path that ends exactly on a limit evaluates a few ulps beyond it
    slack = 1e-12 * np.maximum(1.0, np.maximum(np.abs(robot.position_lower),
                                               np.abs(robot.position_upper)))
    low = h < robot.position_lower - slack
    high = h > robot.position_upper + slack
    if np.any(low | high):
        excess = np.maximum(robot.position_lower - h, h - robot.position_upper)
        k, i = np.unravel_index(int(np.argmax(excess)), excess.shape)
        bound = robot.position_lower[i] if low[k, i] else robot.position_upper[i]
        raise ValueError(f"the path leaves the position limits of joint {robot.joint_names[i]!r} "
                         f"at s = {s[k]:.6g}: q = {h[k, i]:.6g} rad, limit {bound:.6g} rad")


def _midpoint_dynamics(robot, path, grid, dyn, friction):
    """The coefficients of (2) at the segment midpoints.

    Where the path is smooth inside a segment, the linear interpolation of the grid values is
    accurate to O(ds^2); in a segment that contains a break of a piecewise-polynomial path (where
    the third derivative jumps, e.g. a knot of a joint spline) it is off by O(ds), and the torque
    between grid points would exceed the limits by as much. There the dynamics are evaluated
    exactly (for a path of unknown structure, everywhere). h, h', h'' are always exact.
    """
    mid = path.evaluate(grid.midpoints)
    breaks = path.breaks()
    if breaks is None:
        return compute_path_dynamics(robot, mid, friction=friction)
    seg = np.unique(np.clip(np.searchsorted(grid.s, breaks, side="right") - 1, 0, grid.s.size - 2))
    values = {name: 0.5 * (getattr(dyn, name)[:-1] + getattr(dyn, name)[1:])
              for name in ("a1", "a2", "a3", "a4", "gravity")}
    if seg.size:
        exact = compute_path_dynamics(robot, PathSamples(mid.s[seg], mid.h[seg], mid.dh[seg],
                                                         mid.ddh[seg]), friction=friction)
        for name in values:
            values[name][seg] = getattr(exact, name)
    if friction:  # the Coulomb sign at the midpoint itself, not the mean of its neighbours'
        values["a4"] = values["gravity"] + robot.coulomb * np.sign(mid.dh)
    # A zero-length segment at a break of h'' (a C1 path): its "midpoint" rows see the mean of
    # the two sides, whose rows are convex combinations of the two grid points' rows (a1 and the
    # Coulomb sign agree there): implied, harmless.
    zero = np.flatnonzero(grid.ds == 0.0)
    ddh = mid.ddh
    if zero.size:
        ddh = ddh.copy()
        ddh[zero] = 0.5 * (dyn.ddh[zero] + dyn.ddh[zero + 1])
        for name in values:
            values[name][zero] = 0.5 * (getattr(dyn, name)[zero] + getattr(dyn, name)[zero + 1])
    return dataclasses.replace(dyn, s=mid.s, h=mid.h, dh=mid.dh, ddh=ddh, **values)


def initial_grid(num_points: int, path: JointPath) -> np.ndarray:
    """``num_points`` uniform in s, plus two points at every break where h'' jumps (a C1 path):
    the left one carries the path's left-side h'', the right one its right side, with a
    segment of length zero between them (see :func:`_path_data`)."""
    s = np.linspace(0.0, 1.0, num_points)
    breaks = path.curvature_breaks()
    if breaks.size == 0:
        return s
    near = np.min(np.abs(s[:, None] - breaks[None, :]), axis=1) < 1e-12
    return np.sort(np.concatenate([s[~near], breaks, breaks]))


def _path_data(problem: _Problem, grid: Grid) -> PathData:
    """The path and the coefficients of (2) at the points of ``grid`` (any non-decreasing s from
    0 to 1) and the segment midpoints.

    Two equal grid points s_k = s_{k+1} stand at a break of a C1 path where h'' jumps: point k
    gets the left side's h'', point k + 1 the right side's. The collocation (8) over the
    zero-length segment makes b_k = b_{k+1} (s' is continuous) and leaves a_k, a_{k+1} free
    (s'' may jump); every family's rows hold at both points, and the segment takes no time.
    """
    robot, opts = problem.robot, problem.options
    samples = problem.path.evaluate(grid.s)
    left = np.flatnonzero(np.diff(grid.s) == 0.0)
    if left.size:
        samples.ddh[left] = problem.path.left_limits(grid.s[left]).ddh
    _check_position_limits(robot, problem.path, grid)
    if np.max(np.abs(samples.dh)) <= 1e-12 * max(1.0, float(np.max(np.abs(samples.h)))):
        raise ValueError("the path does not move: h'(s) = 0 at every grid point (the joints stay "
                         f"at {np.round(samples.h[0], 6).tolist()}); there is nothing to plan")
    dyn = compute_path_dynamics(robot, samples, friction=opts.friction)
    mid = _midpoint_dynamics(robot, problem.path, grid, dyn, opts.friction)
    knots = _knot_dynamics(robot, problem.path, grid, opts.friction) if opts.midpoint_rows else None
    return PathData(robot=robot, grid=grid, dyn=dyn, mid=mid, friction=opts.friction,
                    s_dot_start=problem.s_dot_start, s_dot_end=problem.s_dot_end,
                    midpoint_rows=opts.midpoint_rows, path=problem.path, knots=knots)


def _knot_dynamics(robot, path, grid, friction):
    """The path's breaks (:meth:`~drake_topt.path.JointPath.breaks`) inside grid segments of
    positive length, more than 1e-9 of the segment from both of its ends, with the exact
    coefficients of (2) there (:class:`~drake_topt.constraints.base.KnotDynamics`); ``None`` when
    there is none, or for a path whose breaks are unknown."""
    breaks = path.breaks()
    if breaks is None or breaks.size == 0:
        return None
    s_grid = grid.s
    seg = np.clip(np.searchsorted(s_grid, breaks, side="right") - 1, 0, s_grid.size - 2)
    ds = grid.ds[seg]
    with np.errstate(divide="ignore", invalid="ignore"):
        theta = (breaks - s_grid[seg]) / ds
    inside = (ds > 0) & (theta > 1e-9) & (theta < 1.0 - 1e-9)
    if not np.any(inside):
        return None
    dyn = compute_path_dynamics(robot, path.evaluate(breaks[inside]), friction=friction)
    return KnotDynamics(seg=seg[inside], theta=theta[inside], dyn=dyn)


def _free_ends(problem, data):
    """Stationary grid points (h' = 0) and whether s' is free at each end.

    At a stationary end with a requested rest, the joints rest whatever s' is (q' = h' s'):
    b(0) = 0 would force the singular optimum "s' jumps at s = 0+" onto the grid, and the solver
    then returns huge alternating s'' there; freeing s' gives the same joint motion, well posed.
    """
    speed = np.max(np.abs(data.dyn.dh), axis=1)
    stationary = speed <= STATIONARY_TOLERANCE * max(speed.max(), 1e-300)
    return (stationary, bool(stationary[0]) and problem.s_dot_start == 0.0,
            bool(stationary[-1]) and problem.s_dot_end == 0.0)


# ------------------------------------------------------------------------------------ transcribe
def _transcribe(problem: _Problem, data: PathData) -> TranscriptionProgram:
    """The SOCP: collocation (8), every family's rows, the objective and the regularization."""
    opts = problem.options
    stationary, free_start, free_end = _free_ends(problem, data)
    tp = TranscriptionProgram(data.grid, s_dot_start=problem.s_dot_start,
                              s_dot_end=problem.s_dot_end, stationary=stationary,
                              free_start=free_start, free_end=free_end)
    for fam in problem.families:
        fam.check_boundary_speeds(data)
    # The objective first: families may use its time slacks (the torque rate does).
    obj = PaperObjective(opts.alpha) if opts.objective == "paper" else SegmentObjective()
    obj.add_to(tp)
    tp.objective = obj
    for fam in problem.families:
        fam.add_to(tp, data)
    tp.add_s_ddot_regularization(opts.s_ddot_regularization)
    # Now that the speed limits and the cones c^2 <= b are known, the pointwise rows leave out the
    # sides that the other rows of their point imply (the feasible set is unchanged).
    tp.finalize()
    return tp


# ------------------------------------------------------------------------------------ solve
def _solve(problem: _Problem, data: PathData, tp):
    """Run the attempt chain; raise where no usable solution comes out."""
    opts = problem.options
    jerk = any(isinstance(f, JerkPenalty) and f.weight > 0.0 for f in problem.families)
    result, stats, tried = solve_transcription(
        tp, attempts_for(opts.solver, fallback=opts.fallback),
        screening=opts.screens(jerk_penalty=jerk))
    if stats.outcome is SolveStatus.INFEASIBLE:
        raise _locate_infeasibility(problem, data, stats)
    if not stats.outcome.usable:
        text = ", ".join(f"{st.solver} ({st.settings}): {st.status} after {st.iterations} "
                         "iterations" for st in tried)
        hint = ("; PlanOptions(fallback=True) also tries SCS (slow: minutes at N = 1200)"
                if opts.solver != "scs" and not opts.fallback else "")
        raise SolverFailedError(f"the solver failed ({text}){hint}", solver=stats.solver,
                                status=stats.status)
    return result, stats, tried


def _locate_infeasibility(problem, data, stats) -> InfeasiblePathError:
    """Ask every family where its own limits admit no motion; the first answer is raised."""
    for fam in problem.families:
        err = fam.locate_infeasibility(data)
        if err is not None:
            return InfeasiblePathError(f"{err}; solver status {stats.status}", s=err.s,
                                       joint=err.joint, constraint=err.constraint)
    names = ", ".join(f.name for f in problem.families)
    return InfeasiblePathError(
        f"the problem is infeasible ({stats.solver}: {stats.status}), although every grid point "
        f"admits some motion at rest under each family alone ({names}); the boundary speeds "
        "cannot be reached or left within the limits, or the families together exclude every "
        "motion")


#: Next to an end at rest, b below this fraction of its largest value is taken from the
#: collocation (8) integrated from the rest end (see :func:`_collocate_near_rest`).
REST_B_FRACTION = 1e-2


#: Below this fraction of s'' at the next grid point, s'' at a rest point counts as zero.
REST_A_FRACTION = 1e-2


def _collocate_near_rest(tp, a, b) -> None:
    """Make b consistent with a and (8), b_{k+1} - b_k = ds_k (a_k + a_{k+1}), next to an end at
    rest, in place: from the rest end up to where b reaches :data:`REST_B_FRACTION` of its largest
    value.

    There b is O(ds |a|) or smaller (O(s^2) under the linear ramp), so the solver's absolute
    feasibility tolerance (about 1e-7 of the program's scale) is a large part of it: on the bundled
    m16ib's smooth plan at N = 4800 (8) is off by 1.5e-7, 0.14 % of b_3, and b can even come back
    negative (-1e-6), which would stop the motion in the end segment. The time law then follows a
    motion that the collocation does not describe: its trajectory exceeded the acceleration ramp by
    0.3 % there (the dense check sent the plan to a repair solve), and its traversal time moved by
    2e-4 (3e-3 on a random path) between solver tolerances 1e-7 and 1e-10 (the solver's b carries
    a near-constant offset, 7e-8 there, from the first segment on). a is O(1) there and accurate;
    with b from (8), joined to the solver's b where it is kept, the excess is gone, solves to 1e-7
    and 1e-10 give traversal times within about 1e-5 of each other, and on the 24 benchmark plans
    at N = 1200 the traversal time changed by at most 1.1e-6. An end where the integral would not stay positive keeps the
    solver's b (never below the one-segment integral at its first point)."""
    ds = np.diff(tp.grid.s)
    N = b.size
    if N < 3:
        return
    small = REST_B_FRACTION * b.max()
    for rest, k0, step in ((tp.rest_start, 0, 1), (tp.rest_end, N - 1, -1)):
        if not rest:
            continue
        ks = np.arange(k0 + step, k0 + step * (N - 1), step)  # inner points, from the rest end
        stop = np.flatnonzero(b[ks] >= small)
        if stop.size == 0:
            continue
        if stop[0] == 0:
            # b is large at the first inner point already (a slow motion, b small everywhere):
            # the end segment still takes (8) exactly, else the solver's residual (2e-8 of a
            # b_{N-2} of 1.7e-4 on a long taught PUMA 560 path) puts the root of b inside it.
            seg0 = min(ks[0], ks[0] - step)
            one = b[k0] + step * ds[seg0] * (a[seg0] + a[seg0 + 1])
            if one > 0.0:
                b[ks[0]] = one
            continue
        ks = ks[:stop[0] + 1]  # ... up to the first point at or above ``small`` (kept)
        seg = np.minimum(ks, ks - step)  # segment between ks - step and ks
        integral = b[k0] + step * np.cumsum(ds[seg] * (a[seg] + a[seg + 1]))
        if np.all(integral > 0.0):
            # The offset to the solver's b at the first point kept is spread over the points from
            # the second inner one on in proportion to the growth of b: b stays continuous there,
            # the end segment keeps (8) exactly (b reaches 0 at the rest end), and the other
            # segments keep it to a relative error below the offset's relative size at the kept
            # point (2e-5 on a random m16ib path at N = 4800; a share linear in k instead left
            # the tiny b next to the end with most of it, and the ramp was exceeded by 0.16 %).
            rise = integral - integral[0]
            w = (rise / rise[-1] if rise[-1] > 0.0
                 else np.arange(ks.size) / (ks.size - 1))
            b[ks[:-1]] = integral[:-1] + (b[ks[-1]] - integral[-1]) * w[:-1]
        else:
            b[ks[0]] = max(b[ks[0]], integral[0])


def _time_law(problem: _Problem, tp, result, stats) -> _GridSolution:
    """Grid arrays of the solution and the exact time law of the motion they describe."""
    x = tp.solution(result)
    a = tp.block_values(x, tp.A).copy()
    b = np.maximum(tp.block_values(x, tp.B), 0.0)
    c = np.maximum(tp.block_values(x, tp.C), 0.0)
    for k, free, value in ((0, tp.free_start, problem.s_dot_start),
                           (-1, tp.free_end, problem.s_dot_end)):
        if not free:
            b[k], c[k] = value**2, value
    # The program holds s'' >= 0 where the motion leaves rest and <= 0 where it reaches rest;
    # a violation at the solver's tolerance would make b vanish inside the end segment.
    if tp.rest_start:
        a[0] = max(a[0], 0.0)
    if tp.rest_end:
        a[-1] = min(a[-1], 0.0)
    _collocate_near_rest(tp, a, b)
    u0, u1 = problem.path.parameter_interval
    # A ramp pins q'' = 0 at the ends; at a rest end that is a = 0 (a zero-acceleration start).
    # Without a ramp, an s'' at the rest point that (nearly) vanishes leaves rest the same way:
    # the collocation's time to leave it is then infinite (or badly resolved), and the end
    # segment is timed as under the ramp (time_law.REST_END_KAPPA).
    ramped = any(getattr(f, "ramp", None) is not None for f in problem.families)
    rest_start = tp.rest_start and (ramped or a[0] <= REST_A_FRACTION * abs(a[1]))
    rest_end = tp.rest_end and (ramped or -a[-1] <= REST_A_FRACTION * abs(a[-2]))
    if rest_start:
        a[0] = 0.0
    if rest_end:
        a[-1] = 0.0
    s = tp.grid.s
    try:
        t_grid, u_of_t = time_scaling(s, a, b, u0=u0, length=u1 - u0, rest_start=rest_start,
                                      rest_end=rest_end)
    except ValueError as e:
        raise SolverFailedError(f"{stats.solver} returned an unusable solution ({stats.status}): {e}",
                                solver=stats.solver, status=stats.status) from None
    obj = tp.objective
    slacks = tp.block_values(x, tp.objective_block)
    paper_time = (PaperObjective.time_recovery(s, slacks)
                  if isinstance(obj, PaperObjective) else None)
    return _GridSolution(s, a, b, c, t_grid, u_of_t, float(t_grid[-1]),
                         obj.time_estimate(tp, slacks), paper_time)


# ------------------------------------------------------------------------------------ result
def _assemble(problem: _Problem, data: PathData, solution: _GridSolution) -> dict:
    """The returned trajectory and the planned grid torques and joint rates (the torque
    trajectory tau(t) of that motion is built on first use: ``PlanResult.torque``)."""
    from pydrake.trajectories import PathParameterizedTrajectory

    dyn = data.dyn
    trajectory = PathParameterizedTrajectory(problem.path.trajectory, solution.time_scaling)
    # The returned motion moves at s' = sqrt(b) (the time law); its torque and speeds are
    # reported for that motion. c differs from sqrt(b) only by the relaxation gap (verified).
    speed = np.sqrt(solution.b)
    return {
        "trajectory": trajectory,
        "tau": dyn.torque(solution.a, solution.b, speed),
        "qd": dyn.dh * speed[:, None],
        "qdd": dyn.joint_acceleration(solution.a, solution.b),
    }


def _options_record(problem: _Problem, data: PathData) -> dict:
    stationary, _, _ = _free_ends(problem, data)
    return {**problem.options.as_dict(), "s_dot_start": problem.s_dot_start,
            "s_dot_end": problem.s_dot_end, "stationary_points": int(stationary.sum()),
            "massless_robot": bool(getattr(problem.robot, "massless", False)),
            "constraints": {f.name: {"family": type(f).__name__, **f.describe()}
                            for f in problem.families}}


# ------------------------------------------------------------------------------------ verify
def _verify(problem: _Problem, data: PathData, solution: _GridSolution, parts: dict, stats):
    """Dense verification against (1); an inaccurate solve that fails it is a solver failure."""
    opts = problem.options
    motion = sample_motion(problem.robot, parts["trajectory"], solution.time_scaling,
                           problem.path, solution.t, per_segment=opts.verify_samples,
                           control_period=opts.control_period, families=problem.families)
    figures = jerk_figures(parts["trajectory"], motion)
    # The normalized total acceleration change of (15), for any plan with acceleration limits
    # (whether or not it is penalized), so jerk sweeps can compare lambda = 0 too.
    qdd_max = [f.qdd_max for f in problem.families if isinstance(f, (JerkPenalty,
                                                                      AccelerationLimits))]
    if qdd_max:
        figures["jerk_penalty"] = float(np.sum(np.abs(np.diff(parts["qdd"], axis=0)) / qdd_max[0]))
    verification = verify(problem.robot, motion, families=problem.families, b=solution.b,
                          c=solution.c, tau_plan=parts["tau"], t_grid=solution.t,
                          tolerance=opts.verify_tolerance, extra_figures=figures,
                          warn=stats.outcome is SolveStatus.SOLVED and not opts.repair)
    if not verification.passed and stats.outcome is not SolveStatus.SOLVED and not opts.repair:
        # An inaccurate solve whose trajectory fails the check is a failure, not a result (with
        # the repair, one more attempt to repair; an unrepaired one raises PlanVerificationError).
        raise SolverFailedError(f"{stats.solver} stopped with {stats.status} after "
                                f"{stats.iterations} iterations and its trajectory fails the "
                                f"verification ({verification!r})", solver=stats.solver,
                                status=stats.status)
    return motion, verification
