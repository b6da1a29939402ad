"""The stages of one attempt of :func:`drake_topt.plan`, below both the planner and the repair.

An :func:`attempt` on one grid's path data (:mod:`drake_topt.path_data`) runs, in rounds (one,
unless a family linearizes a non-convex limit and asks for more): :func:`transcribe` the SOCP,
:func:`solve` it through the attempt chain, and turn the grid solution into time with
:func:`grid_time_law`; then :func:`assemble` the trajectories and :func:`verify_attempt` them
densely against the complete model (1). The first attempt is the planner's
(:mod:`drake_topt.planner`); the repair (:mod:`drake_topt.repair`) runs more. This module imports
neither.

A plan of a given duration (``Problem.duration``; :func:`duration_round`) solves, in each round,
the program with sum_j ds_j e_j <= T_bound and the user's objective
(:class:`~drake_topt.transcription.objective.DurationObjective`), T_bound calibrated so that the
motion takes T, and scales that motion in time to exactly T (:func:`exact_duration`).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from drake_topt.constraints import PathData
from drake_topt.constraints.jerk import JerkPenalty, jerk_figures
from drake_topt.constraints.torque import TorqueLimits
from drake_topt.errors import InfeasiblePathError, SolverFailedError
from drake_topt.options import PlanOptions
from drake_topt.path import JointPath
from drake_topt.path_data import free_ends
from drake_topt.robot import Robot
from drake_topt.solve import SolveStatus, attempts_for, solve_transcription
from drake_topt.time_law import REST_A_FRACTION, collocate_near_rest, time_scaling
from drake_topt.transcription import PaperObjective, SegmentObjective, TranscriptionProgram
from drake_topt.transcription.objective import DurationObjective
from drake_topt.verification import sample_motion, verify

__all__ = ["Problem", "GridSolution", "Attempt", "attempt", "transcribe", "solve",
           "locate_infeasibility", "grid_time_law", "assemble", "verify_attempt",
           "duration_round", "exact_duration", "torque_reserve", "objective_value",
           "FALLBACK_WINDOW", "RESERVE_NEAR_MINIMUM"]

#: When the program of a duration within this fraction above the time-optimal traversal time
#: turns out infeasible (or fails), the time-optimal motion itself, slowed uniformly, is the plan:
#: there the program's feasible set shrinks to about that motion, and its calibrated bound can
#: fall below what it admits (the time-optimal plan is regularized, so the program can go a little
#: faster, by up to ~3e-4: on the m16ib default path it also solves at the time-optimal time, with
#: 1 % less total jerk than the time-optimal motion; on a random PUMA 560 spline it is infeasible
#: there up to about 1e-5 above it).
FALLBACK_WINDOW = 1e-3
#: A torque-reserve plan within this fraction above the time-optimal traversal time is the
#: time-optimal motion slowed uniformly: there no motion keeps more than ~2e-4 of the torque in
#: reserve, less than what the motions exceed their grid's rows by between grid points, and the
#: program's own motion, riding the limits less regularized than the time-optimal one, exceeded
#: them by more (m16ib default path, N = 300: 6.9e-4 against 1.4e-4). The jerk objective has no
#: such window (at the time-optimal time its program found 1 % less total jerk).
RESERVE_NEAR_MINIMUM = 1e-4
#: Solves of the program of a given duration in one round, when its motion came out longer than
#: the duration (the bound is then lowered by the excess).
CALIBRATION_SOLVES = 3
#: Largest relative excess over the duration that is scaled away (a faster motion by that much).
CALIBRATION_SPEEDUP = 1e-4
#: The bound aims this fraction below the duration, so that the motion comes out a little shorter
#: and is slowed to it (the slacks' sum per second of the motion varies by about 2e-5 between the
#: time-optimal plan, which gives the first ratio, and the plans of a duration: m16ib default
#: path, N = 600); the objective is then that of a motion 5e-5 shorter, slowed.
CALIBRATION_MARGIN = 5e-5


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """A validated planning problem (built by ``planner._validate`` from the arguments of
    :func:`drake_topt.plan`): the robot, the :class:`~drake_topt.path.JointPath`, the constraint
    families, the :class:`~drake_topt.options.PlanOptions` and the boundary speeds (1/s)."""

    robot: Robot
    path: JointPath
    families: tuple
    options: PlanOptions
    s_dot_start: float
    s_dot_end: float
    bisect: bool = True  # search the largest feasible boundary speed (not inside that search)
    # s: the motion takes exactly this long, minimizing ``options.objective`` ("jerk",
    # "torque_reserve"); None: time-optimal
    duration: float | None = None
    # the duration's calibration, kept between the attempts of one plan (duration_round):
    # "ratio" (the program's time bound per second of the motion) and "minimum" (s, the
    # time-optimal traversal time of the first grid)
    calibration: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True, eq=False)
class GridSolution:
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
    load_fraction: float | None = None  # the program's alpha (objective "torque_reserve")
    duration_bound: float | None = None  # s, the program's bound on sum ds_j e_j (a duration)


@dataclasses.dataclass(frozen=True, eq=False)
class Attempt:
    """One transcribe-solve-verify pass on one grid (with the families' rounds)."""

    data: PathData
    solution: GridSolution
    stats: object
    tried: list
    rounds: int
    parts: dict
    motion: object
    verification: object


def attempt(problem: Problem, data: PathData, timings: dict, *,
            prediction: np.ndarray | None = None) -> Attempt:
    """The rounds that the families ask for, then the result and its dense verification.

    ``prediction``: stacked (a, b, c), shape (3N,), of an earlier solution on ``data``'s grid
    (the repair's), from which the solver keeps only the rows that can bind
    (:func:`~drake_topt.solve.solve_transcription`); the optimum is the complete program's."""
    opts = problem.options
    rounds, tried = 0, []
    while True:
        if problem.duration is None:
            _, _, stats, _, solution = _round(problem, data, timings, tried,
                                              prediction=prediction)
        else:
            stats, solution = duration_round(problem, data, timings, tried)
        rounds += 1
        more = [f.name for f in problem.families
                if f.wants_another_round(data, solution, opts.verify_tolerance)]
        if not more or rounds >= opts.max_rounds:
            break
    t_result = time.perf_counter()
    parts = assemble(problem, data, solution)
    timings["result"] += time.perf_counter() - t_result
    t_verify = time.perf_counter()
    motion, verification = verify_attempt(problem, data, solution, parts, stats)
    timings["verification"] += time.perf_counter() - t_verify
    return Attempt(data, solution, stats, tried, rounds, parts, motion, verification)


def _round(problem: Problem, data: PathData, timings: dict, tried: list, *,
           bound: float | None = None, time_optimal: bool = False,
           prediction: np.ndarray | None = None):
    """Transcribe, solve and time one program: ``(tp, result, stats, attempts, solution)``; the
    solve's attempts are appended to ``tried`` and its times to ``timings``."""
    t0 = time.perf_counter()
    tp = transcribe(problem, data, bound=bound, time_optimal=time_optimal)
    t1 = time.perf_counter()
    timings["build"] += t1 - t0
    try:
        result, stats, attempts = solve(problem, data, tp, prediction=prediction)
        tried.extend(attempts)
        solution = grid_time_law(problem, tp, result, stats)
    finally:
        timings["solve"] += time.perf_counter() - t1
    return tp, result, stats, attempts, solution


def transcribe(problem: Problem, data: PathData, *, bound: float | None = None,
               time_optimal: bool = False) -> TranscriptionProgram:
    """The SOCP of ``problem`` on the grid of ``data``: collocation (8), every family's rows, the
    objective and the regularization (a finalized
    :class:`~drake_topt.transcription.TranscriptionProgram`).

    A problem with a ``duration`` is transcribed with the time bound sum_j ds_j e_j <= ``bound``
    (s) and its objective (:class:`~drake_topt.transcription.objective.DurationObjective`), or,
    with ``time_optimal``, as the time-optimal problem of the same limits."""
    opts = problem.options
    stationary, free_start, free_end = free_ends(problem, data)
    # The collocation, the boundary, the time slacks and the s'' regularization: the same for
    # every program of this grid (built once, then copied: TranscriptionProgram.start).
    tp = TranscriptionProgram.start(
        data.grid, s_dot_start=problem.s_dot_start, s_dot_end=problem.s_dot_end,
        stationary=stationary, free_start=free_start, free_end=free_end,
        time_slacks=opts.objective != "paper", regularization=opts.s_ddot_regularization)
    for fam in problem.families:
        fam.check_boundary_speeds(data)
    # The objective first: families may use its time slacks (the torque rate does).
    if problem.duration is not None and not time_optimal:
        obj = DurationObjective(bound=problem.duration if bound is None else bound,
                                kind=opts.objective)
    else:
        obj = PaperObjective(opts.alpha) if opts.objective == "paper" else SegmentObjective()
    obj.add_to(tp)
    tp.objective = obj
    if isinstance(obj, DurationObjective) and obj.kind == "jerk":
        # the total jerk (14)-(15) alone: the penalty's rows and cost, weight 1
        JerkPenalty(problem.robot, 1.0, jerk_normalization(problem)).add_to(tp, data)
    for fam in problem.families:
        fam.add_to(tp, data)
    # Now that the speed limits and the cones c^2 <= b are known, the pointwise rows leave out the
    # sides that the other rows of their point imply (the feasible set is unchanged).
    tp.finalize()
    return tp


def solve(problem: Problem, data: PathData, tp, *, prediction: np.ndarray | None = None):
    """Run the attempt chain (:mod:`drake_topt.solve`) on the program ``tp`` (screened by
    ``prediction``, see :func:`attempt`): returns ``(result, stats, tried)``; raises
    ``InfeasiblePathError`` (located by the families) or ``SolverFailedError`` where no usable
    solution comes out."""
    opts = problem.options
    jerk = any(f.adds_jerk_cost for f in problem.families)
    # the time-optimal program (also a duration plan's shortest-time solve) of integrable rows
    time_optimal = (not isinstance(tp.objective, DurationObjective)
                    and not jerk and all(f.integrable for f in problem.families))
    result, stats, tried = solve_transcription(
        tp, attempts_for(opts.solver, fallback=opts.fallback),
        screening=opts.screens(jerk_penalty=jerk, time_optimal=time_optimal),
        prediction=prediction, restore=False)  # tp is not solved again
    if stats.outcome is SolveStatus.INFEASIBLE:
        raise locate_infeasibility(problem, data, stats)
    if not stats.outcome.usable:
        text = ", ".join(f"{st.solver} ({st.settings}): {st.status} after {st.iterations} "
                         "iterations" for st in tried)
        hint = ("; PlanOptions(fallback=True) also tries SCS (slow: minutes at N = 1200)"
                if opts.solver != "scs" and not opts.fallback else "")
        raise SolverFailedError(f"the solver failed ({text}){hint}", solver=stats.solver,
                                status=stats.status)
    return result, stats, tried


def locate_infeasibility(problem, data, stats) -> InfeasiblePathError:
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


def grid_time_law(problem: Problem, tp, result, stats) -> GridSolution:
    """Grid arrays of the solution and the exact time law of the motion they describe (a
    :class:`GridSolution`; b next to a rest end from
    :func:`~drake_topt.time_law.collocate_near_rest`)."""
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
    collocate_near_rest(tp, a, b)
    t_grid, u_of_t = _time_law(problem, tp, a, b, stats)
    s = tp.grid.s
    obj = tp.objective
    slacks = tp.block_values(x, tp.objective_block)
    paper_time = (PaperObjective.time_recovery(s, slacks)
                  if isinstance(obj, PaperObjective) else None)
    alpha = obj.alpha_value(tp, x) if isinstance(obj, DurationObjective) else None
    return GridSolution(s, a, b, c, t_grid, u_of_t, float(t_grid[-1]),
                         obj.time_estimate(tp, slacks), paper_time, alpha,
                         getattr(obj, "bound", None))


def _time_law(problem: Problem, tp, a, b, stats):
    """``(t_grid, u_of_t)`` of the grid arrays ``a``, ``b`` (``a`` at a rest end that leaves
    rest with zero acceleration set to 0, in place). Scale-invariant: ``(l^2 a, l^2 b)`` takes
    1 / l times as long."""
    u0, u1 = problem.path.parameter_interval
    # A ramp pins q'' = 0 at the ends; at a rest end that is a = 0 (a zero-acceleration start).
    # Without a ramp, an s'' at the rest point that (nearly) vanishes leaves rest the same way:
    # the collocation's time to leave it is then infinite (or badly resolved), and the end
    # segment is timed as under the ramp (time_law.REST_END_KAPPA).
    ramped = any(f.ramp is not None for f in problem.families)
    rest_start = tp.rest_start and (ramped or a[0] <= REST_A_FRACTION * abs(a[1]))
    rest_end = tp.rest_end and (ramped or -a[-1] <= REST_A_FRACTION * abs(a[-2]))
    if rest_start:
        a[0] = 0.0
    if rest_end:
        a[-1] = 0.0
    try:
        return time_scaling(tp.grid.s, a, b, u0=u0, length=u1 - u0, rest_start=rest_start,
                            rest_end=rest_end)
    except ValueError as e:
        raise SolverFailedError(f"{stats.solver} returned an unusable solution ({stats.status}): {e}",
                                solver=stats.solver, status=stats.status) from None


def jerk_normalization(problem: Problem) -> np.ndarray:
    """The per-joint normalization of the total jerk (15), rad/s^2: the acceleration limits of
    the plan when it has them (as the penalty's), else 1 (the plain total variation of q'')."""
    qdd = [f.jerk_normalization for f in problem.families if f.jerk_normalization is not None]
    return np.asarray(qdd[0], float) if qdd else np.ones(problem.robot.num_joints)


def duration_round(problem: Problem, data: PathData, timings: dict, tried: list):
    """One round of a plan of a given duration T (``problem.duration``): ``(stats, solution)``,
    the solution taking exactly T.

    The program bounds sum_j ds_j e_j, which differs from the time law's exact integral by the
    discretization (next to a rest end most), so the bound is T times a calibration ratio: on the
    first attempt of a plan the time-optimal program is solved first (its traversal time is the
    shortest duration, named in the ``InfeasiblePathError`` below it, and its slacks' sum per
    second of its motion is the first ratio); later attempts (the repair's) start from the
    ratio of the last. When the motion comes out longer than T, the bound is lowered by the
    excess and the program solved again (at most :data:`CALIBRATION_SOLVES` times); the motion,
    a little shorter than T, is then slowed uniformly to exactly T (:func:`exact_duration`).
    Where the program turns out infeasible within :data:`FALLBACK_WINDOW` above the shortest time,
    and for the torque reserve within :data:`RESERVE_NEAR_MINIMUM` above it, the time-optimal
    motion slowed to T is the plan."""
    T = problem.duration
    cal = problem.calibration
    ratio = cal.get("ratio")
    fastest = None

    def time_optimal():
        tp, _, stats, _, solution = _round(problem, data, timings, tried, time_optimal=True)
        t_min = solution.traversal_time
        cal.setdefault("minimum", t_min)
        if T < t_min * (1.0 - 1e-9):
            raise below_minimum(T, t_min)
        return tp, stats, solution

    if ratio is None:
        fastest = time_optimal()
        ratio = fastest[2].objective_time / fastest[2].traversal_time
        if problem.options.objective == "torque_reserve" \
                and T <= fastest[2].traversal_time * (1.0 + RESERVE_NEAR_MINIMUM):
            return fastest[1], exact_duration(problem, fastest[0], fastest[2], T, fastest[1])
    for _ in range(CALIBRATION_SOLVES):
        bound = T * ratio * (1.0 - CALIBRATION_MARGIN)
        try:
            tp, _, stats, _, solution = _round(problem, data, timings, tried, bound=bound)
        except (InfeasiblePathError, SolverFailedError):
            # The bound lies below what this grid admits (a repair's tightened bands, or the
            # calibration near the shortest time): the time-optimal motion, if it is short enough.
            fastest = fastest or time_optimal()
            if T <= fastest[2].traversal_time * (1.0 + FALLBACK_WINDOW):
                return fastest[1], exact_duration(problem, fastest[0], fastest[2], T, fastest[1])
            raise
        ratio = cal["ratio"] = bound / solution.traversal_time
        if solution.traversal_time <= T:
            break
    if solution.traversal_time > T * (1.0 + CALIBRATION_SPEEDUP):
        # Speeding the motion up onto T would raise its torque by about the square: say so.
        raise SolverFailedError(
            f"the motion for duration={T:.6g} s still takes {solution.traversal_time:.6g} s after "
            f"{CALIBRATION_SOLVES} calibrated solves of its time bound", solver=stats.solver,
            status=stats.status)
    return stats, exact_duration(problem, tp, solution, T, stats)


def below_minimum(duration: float, minimum: float) -> InfeasiblePathError:
    """The error of a duration below the time-optimal traversal time ``minimum`` (s)."""
    error = InfeasiblePathError(
        f"duration={duration:.6g} s is below the time-optimal traversal time {minimum:.6g} s of "
        "this path and limits", constraint="duration")
    error.minimum_duration = float(minimum)
    return error


def exact_duration(problem: Problem, tp, solution: GridSolution, duration: float,
                   stats) -> GridSolution:
    """``solution`` scaled in time to take exactly ``duration`` s: s'' -> l^2 s'', s'^2 -> l^2
    s'^2, s' -> l s' with l = t_f / duration (l < 1 slows the motion, and its torque moves
    toward the static torque; the dense verification checks every limit of the result). A fixed
    nonzero boundary speed keeps its value (the end segment's s'' follows from (8)), and l is
    then corrected until the time is exact."""
    ds = np.diff(solution.s)
    fixed = [k for k, free, speed in ((0, tp.free_start, problem.s_dot_start),
                                      (-1, tp.free_end, problem.s_dot_end))
             if not free and speed > 0.0]
    lam = solution.traversal_time / duration
    for _ in range(20):
        a, b, c = lam**2 * solution.a, lam**2 * solution.b, lam * solution.c
        for k in fixed:
            b[k], c[k] = solution.b[k], solution.c[k]
        if 0 in fixed:
            a[0] = (b[1] - b[0]) / ds[0] - a[1]
        if -1 in fixed:
            a[-1] = (b[-1] - b[-2]) / ds[-1] - a[-2]
        t_grid, u_of_t = _time_law(problem, tp, a, b, stats)
        took = float(t_grid[-1])
        if not fixed or abs(took / duration - 1.0) <= 1e-13:
            break
        lam *= took / duration
    return dataclasses.replace(
        solution, a=a, b=b, c=c, t=t_grid, time_scaling=u_of_t, traversal_time=took,
        objective_time=solution.objective_time * took / solution.traversal_time,
        paper_time=None)


def torque_reserve(families, motion) -> float | None:
    """1 - the largest fraction alpha of the torque limits that the motion uses (the smallest
    alpha with alpha tau_lower <= tau <= alpha tau_upper on every sample of ``motion`` and every
    torque family: :class:`~drake_topt.constraints.torque.TorqueLimits` and its subclasses, e.g.
    the motor torque), on the dense verification samples; ``None`` without a torque family or
    where a band does not hold 0. For a symmetric band, 1 - the family's verification ratio."""
    fractions = []
    for fam in families:
        if not isinstance(fam, TorqueLimits):
            continue
        values, lower, upper = fam._band(motion)
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        if not (np.all(lower < 0.0) and np.all(upper > 0.0)):
            return None
        fractions.append(float(np.max(np.maximum(values / upper, values / lower))))
    return 1.0 - max(fractions) if fractions else None


def objective_value(problem: Problem, parts: dict, solution: GridSolution,
                    reserve: float | None) -> float | None:
    """The plan's objective measured on the returned motion: its traversal time (s) for the
    time-optimal objectives, the total jerk (15) sum_ij |q''_i(s_{j+1}) - q''_i(s_j)| / w_i for
    ``"jerk"`` (w: :func:`jerk_normalization`; rad/s^2 when w = 1), the load fraction
    1 - ``reserve`` for ``"torque_reserve"``."""
    kind = problem.options.objective
    if problem.duration is None or kind not in ("jerk", "torque_reserve"):
        return float(solution.traversal_time)
    if kind == "jerk":
        w = jerk_normalization(problem)
        return float(np.sum(np.abs(np.diff(parts["qdd"], axis=0)) / w))
    return None if reserve is None else 1.0 - reserve


def assemble(problem: Problem, data: PathData, solution: GridSolution) -> dict:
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


def verify_attempt(problem: Problem, data: PathData, solution: GridSolution, parts: dict, stats):
    """Dense verification against (1); an inaccurate solve that fails it is a solver failure."""
    opts = problem.options
    motion = sample_motion(problem.robot, parts["trajectory"], solution.time_scaling,
                           problem.path, solution.t, per_segment=opts.verify_samples,
                           control_period=opts.control_period, families=problem.families)
    figures = jerk_figures(parts["trajectory"], motion)
    # The normalized total acceleration change of (15), for any plan with acceleration limits
    # (whether or not it is penalized), so jerk sweeps can compare lambda = 0 too.
    qdd_max = [f.jerk_normalization for f in problem.families
               if f.jerk_normalization is not None]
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
