"""The stages of one attempt of :func:`drake_topt.plan`, below both the planner and the repair.

An :func:`attempt` on one grid's path data (:mod:`drake_topt.path_data`) runs, in rounds (one,
unless a family linearizes a non-convex limit and asks for more): :func:`transcribe` the SOCP,
:func:`solve` it through the attempt chain, and turn the grid solution into time with
:func:`grid_time_law`; then :func:`assemble` the trajectories and :func:`verify_attempt` them
densely against the complete model (1). The first attempt is the planner's
(:mod:`drake_topt.planner`); the repair (:mod:`drake_topt.repair`) runs more. This module imports
neither.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from drake_topt.constraints import PathData
from drake_topt.constraints.jerk import jerk_figures
from drake_topt.errors import InfeasiblePathError, SolverFailedError
from drake_topt.options import PlanOptions
from drake_topt.path import JointPath
from drake_topt.path_data import free_ends
from drake_topt.robot import Robot
from drake_topt.solve import SolveStatus, attempts_for, solve_transcription
from drake_topt.time_law import REST_A_FRACTION, collocate_near_rest, time_scaling
from drake_topt.transcription import PaperObjective, SegmentObjective, TranscriptionProgram
from drake_topt.verification import sample_motion, verify

__all__ = ["Problem", "GridSolution", "Attempt", "attempt", "transcribe", "solve",
           "locate_infeasibility", "grid_time_law", "assemble", "verify_attempt"]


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


def attempt(problem: Problem, data: PathData, timings: dict) -> Attempt:
    """The rounds that the families ask for, then the result and its dense verification."""
    opts = problem.options
    rounds, tried = 0, []
    while True:
        t0 = time.perf_counter()
        tp = transcribe(problem, data)
        t1 = time.perf_counter()
        result, stats, attempts = solve(problem, data, tp)
        tried.extend(attempts)
        solution = grid_time_law(problem, tp, result, stats)
        timings["build"] += t1 - t0
        timings["solve"] += time.perf_counter() - t1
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


def transcribe(problem: Problem, data: PathData) -> TranscriptionProgram:
    """The SOCP of ``problem`` on the grid of ``data``: collocation (8), every family's rows, the
    objective and the regularization (a finalized
    :class:`~drake_topt.transcription.TranscriptionProgram`)."""
    opts = problem.options
    stationary, free_start, free_end = free_ends(problem, data)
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


def solve(problem: Problem, data: PathData, tp):
    """Run the attempt chain (:mod:`drake_topt.solve`) on the program ``tp``: returns ``(result,
    stats, tried)``; raises ``InfeasiblePathError`` (located by the families) or
    ``SolverFailedError`` where no usable solution comes out."""
    opts = problem.options
    jerk = any(f.adds_jerk_cost for f in problem.families)
    result, stats, tried = solve_transcription(
        tp, attempts_for(opts.solver, fallback=opts.fallback),
        screening=opts.screens(jerk_penalty=jerk))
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
    return GridSolution(s, a, b, c, t_grid, u_of_t, float(t_grid[-1]),
                         obj.time_estimate(tp, slacks), paper_time)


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
