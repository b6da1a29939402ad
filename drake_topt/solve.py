"""Solving the transcription with a conic solver, and the record of how it went.

Error policy (as in cvxpy): a solver that reports infeasibility becomes an
:class:`~drake_topt.errors.InfeasiblePathError` (the planner locates it); any other failure is a
:class:`~drake_topt.errors.SolverFailedError` carrying the solver's own status; a solve that only
reached reduced accuracy is accepted when the dense verification passes, and says so in the stats.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time

import numpy as np

__all__ = ["SolveStatus", "SolverStats", "SolveAttempt", "SOLVERS", "solve_program",
           "attempts_for", "solve_with_attempts", "solve_transcription",
           "PREDICTION_MIN_POINTS"]


class SolveStatus(enum.Enum):
    """What a solver's own status text means for the plan."""

    SOLVED = "solved"  # converged to the requested accuracy
    INACCURATE = "inaccurate"  # stopped at reduced accuracy: usable if the verification passes
    INFEASIBLE = "infeasible"  # the solver proved (or nearly proved) primal infeasibility
    FAILED = "failed"  # anything else: no usable solution

    @property
    def usable(self) -> bool:
        return self in (SolveStatus.SOLVED, SolveStatus.INACCURATE)


_STATUS = {
    "clarabel": {"Solved": SolveStatus.SOLVED, "AlmostSolved": SolveStatus.INACCURATE,
                 "PrimalInfeasible": SolveStatus.INFEASIBLE,
                 "AlmostPrimalInfeasible": SolveStatus.INFEASIBLE},
    "scs": {"SOLVED": SolveStatus.SOLVED, "SOLVED_INACCURATE": SolveStatus.INACCURATE,
            "INFEASIBLE": SolveStatus.INFEASIBLE, "INFEASIBLE_INACCURATE": SolveStatus.INFEASIBLE},
}


@dataclasses.dataclass(frozen=True)
class SolverStats:
    """How a solve went.

    Attributes:
        solver: solver name (``"clarabel"``, ``"scs"``).
        status: the solver's own status text (e.g. Clarabel's ``"AlmostSolved"``).
        outcome: :class:`SolveStatus`, what that status means for the plan.
        iterations: solver iterations.
        solve_time: the solver's own reported solve time, s.
        wall_time: wall time of ``Solve`` (conversion from MathematicalProgram included), s.
        num_variables, num_constraint_rows, num_cones: size of the program.
        settings: ``"fast"`` or ``"careful"`` (see :data:`CLARABEL_FAST`).
        fallback_from: the solver that failed first when a fallback was used, else ``None``.
        screening_rounds: solves of the screened program (:func:`solve_transcription`; 0: the
            complete program was solved). ``iterations``, ``solve_time`` and ``wall_time`` are
            then the sums over those solves and ``num_constraint_rows`` the rows of the last one.
        complete_rows: rows of the complete program (equal to ``num_constraint_rows`` unless
            screened).
        predictor_iterations, predictor_wall_time: the screen's prediction: the coarse
            predictor's solve (its iterations, s), or the integrated profile (0 iterations).
        predictor: what predicted the screened rows: ``"integration"`` (the integrated
            time-optimal profile), ``"coarse"`` (a solve on a coarse grid), ``"previous"`` (a
            repair round's previous solution), or ``None`` (the program was not screened).
    """

    solver: str
    status: str
    outcome: SolveStatus
    iterations: int
    solve_time: float
    wall_time: float
    num_variables: int
    num_constraint_rows: int
    num_cones: int
    settings: str = "fast"
    fallback_from: str | None = None
    screening_rounds: int = 0
    complete_rows: int = 0
    predictor_iterations: int = 0
    predictor_wall_time: float = 0.0
    predictor: str | None = None

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["outcome"] = self.outcome.value
        d["solve_time_s"], d["wall_time_s"] = d.pop("solve_time"), d.pop("wall_time")
        d["predictor_wall_time_s"] = d.pop("predictor_wall_time")
        return d


@dataclasses.dataclass(frozen=True)
class SolveAttempt:
    """One try in the chain of :func:`attempts_for`: a solver with fast or careful settings."""

    solver: str
    careful: bool = False
    fallback_from: str | None = None


def attempts_for(solver: str, *, fallback: bool) -> list:
    """The attempts for ``solver``: its fast settings, then (Clarabel) its careful settings, then
    SCS when ``fallback`` (``PlanOptions.fallback``, off by default) and the first solver was not
    SCS."""
    chain = [SolveAttempt(solver)]
    if solver in CAREFUL:
        chain.append(SolveAttempt(solver, careful=True))
    if fallback and solver != "scs":
        chain.append(SolveAttempt("scs", fallback_from=solver))
    return chain


#: Clarabel settings for the fast first attempt.
#:
#: - Iterative refinement of the KKT solves off: it costs about half of each iteration on this
#:   problem (85 against 54 ms per iteration on the bundled m16ib's smooth plan at N = 4800) and
#:   changes the solution by ~1e-10 (6-joint arm, N = 1200).
#: - Step fraction 0.95. Over the twelve paths of ``analysis/bench_planner.py`` (the bundled default
#:   and five random paths per arm) it took fewer iterations than 0.99 at N = 1200 and 4800: pure
#:   plans 242 against 268 in all at N = 1200 and 267 against 307 at N = 4800, smooth plans 386
#:   against 410 and 447 against 514 (eleven paths; on the twelfth, PUMA 560 random path 1, the fast
#:   attempt with 0.99 stopped with "InsufficientProgress" after 27 iterations and needed the
#:   careful retry, 0.95 solved it in 44). 0.97 lay between the two; 0.9 took 252 (pure,
#:   N = 1200), 274 (pure, 4800) and 487 (smooth, 4800) against 0.95's 242, 267 and 491.
#:   On the randomized suite (``analysis/robustness.py --cases 500``) 7.5 % fewer iterations, the
#:   same outcome in 499 cases (one plan verified on its first solve with 0.99 needed a tightening
#:   round with 0.95). Earlier transcriptions (before the row screen and the scaled jerk slacks)
#:   stopped at "AlmostSolved" with 0.95 on two smooth PUMA 560 plans at N = 4800.
#: - Duality gap tolerance 1e-6 (feasibility stays at 1e-7, which the limits rely on): 2-3
#:   iterations fewer (8 % of the pure and 5 % of the smooth plans' iterations over the twelve
#:   paths at N = 1200); the traversal times stay within 1.6e-6 of a solve to 1e-10 with iterative
#:   refinement at N = 1200. At N = 4800 the smooth plans' are within 1.7e-5 (the pure ones'
#:   1.8e-6) of such solves, which themselves stop at "AlmostSolved" and differ from each other by
#:   up to 5.7e-6; a gap tolerance of 1e-7 moved them by about 1e-6 (iterative refinement
#:   brought one from 1.2e-5 to 3.7e-6, at 40 % more time).
#: - Duality gap tolerance 1e-5 since 2026-12-20 (issue 27): on 24 paths (the benchmark's 8 and 16
#:   random ones of the bundled arms) 8 % fewer iterations at N = 100, 400 and 1200 (484 -> 443,
#:   510 -> 466, 500 -> 460) and 6-9 % less solver time, with the same verification outcomes and
#:   the same repair solves on every path, traversal times within 2.6e-6 of those at 1e-6.
CLARABEL_FAST = {"iterative_refinement_enable": False, "max_step_fraction": 0.95,
                 "tol_gap_abs": 1e-5, "tol_gap_rel": 1e-5, "tol_feas": 1e-7}


def _clarabel(settings=CLARABEL_FAST):
    from pydrake.solvers import ClarabelSolver, SolverOptions

    options = SolverOptions()
    for key, value in settings.items():
        options.SetOption(ClarabelSolver.id(), key, value)
    return ClarabelSolver(), options


#: Clarabel settings of the careful retry after a failed fast attempt: the fast settings with
#: iterative refinement on, still shorter steps and a duality gap tolerance of 1e-7.
#:
#: Measured when the fast attempt used step fraction 0.99: of the 72 plans of
#: ``analysis/bench_planner.py``'s twelve paths at N = 2400, 4800 and 9600 (pure and smooth), two
#: fast attempts stopped with "InsufficientProgress" (smooth screened solves). The retry with
#: Clarabel's defaults (refinement on, gap and feasibility 1e-8) and step 0.95 took 70 iterations
#: to "AlmostSolved" (PUMA 560 random path 1, N = 4800; 6.0 s) and 64 to "Solved" (m16ib random
#: path 0, N = 9600; 11.2 s); the fast settings with refinement, step 0.95 and gap 1e-7 took 51 and
#: 57 to "Solved" (4.3 and 10.7 s), traversal times within 1.1e-6 and 9.5e-6 of the defaults' (gap
#: 1e-6 took 42 and 52 but moved the second t_f by 3.7e-5). With the fast attempt at 0.95 no plan
#: of those 72, of the benchmark's 48 at N = 1200 and 4800 or of the randomized suite's 500 needs
#: the retry, so its step (0.9) is a guess at "shorter than the fast attempt": on three random
#: paths at N = 4800, as a first attempt, it took 24-50 iterations, 0.95 with refinement 23-48.
#: An earlier smooth PUMA 560 plan at N = 1200 stopped with "InsufficientProgress" at step 0.99
#: with both the fast settings and Clarabel's defaults and solved at 0.95 (so SCS, 91,000
#: iterations on the bundled default, was not needed).
CLARABEL_CAREFUL = {**CLARABEL_FAST, "iterative_refinement_enable": True,
                    "max_step_fraction": 0.9, "tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7}


def _clarabel_careful():
    return _clarabel(CLARABEL_CAREFUL)


def _scs():
    from pydrake.solvers import ScsSolver, SolverOptions

    options = SolverOptions()
    options.SetOption(ScsSolver.id(), "eps_abs", 1e-7)
    options.SetOption(ScsSolver.id(), "eps_rel", 1e-7)
    options.SetOption(ScsSolver.id(), "max_iters", 200000)
    return ScsSolver(), options


#: Conic solvers by name: a factory returning (solver, SolverOptions).
SOLVERS = {"clarabel": _clarabel, "scs": _scs}
#: A second, more careful attempt with the same solver.
CAREFUL = {"clarabel": _clarabel_careful}


def _details(name, result):
    d = result.get_solver_details()
    if name == "clarabel":
        return str(d.status), int(d.iterations), float(d.solve_time)
    status = {1: "SOLVED", 2: "SOLVED_INACCURATE", -1: "UNBOUNDED", -2: "INFEASIBLE",
              -6: "UNBOUNDED_INACCURATE", -7: "INFEASIBLE_INACCURATE", -4: "FAILED",
              -3: "INDETERMINATE", -5: "SIGINT"}.get(int(d.scs_status), f"status {d.scs_status}")
    return status, int(d.iter), float(d.scs_solve_time) * 1e-3


def _num_rows(prog) -> int:
    return sum(b.evaluator().num_constraints()
               for b in [*prog.linear_constraints(), *prog.linear_equality_constraints()])


def solve_program(prog, attempt: SolveAttempt, *, num_cones: int = 0):
    """Solve ``prog`` with one attempt's solver and settings.

    Returns:
        (result, stats): the Drake ``MathematicalProgramResult`` and a :class:`SolverStats`.
    """
    name = attempt.solver
    factory = CAREFUL.get(name, SOLVERS[name]) if attempt.careful else SOLVERS[name]
    s, options = factory()
    if not s.available() or not s.enabled():
        raise ValueError(f"solver {name!r} is not available in this Drake build")
    t0 = time.perf_counter()
    result = s.Solve(prog, None, options)
    wall = time.perf_counter() - t0
    status, iterations, solve_time = _details(name, result)
    outcome = _STATUS[name].get(status, SolveStatus.FAILED)
    if outcome.usable and not result.is_success():
        outcome = SolveStatus.FAILED
    rows = _num_rows(prog)
    stats = SolverStats(name, status, outcome, iterations, solve_time, wall, prog.num_vars(), rows,
                        num_cones, "careful" if attempt.careful else "fast", attempt.fallback_from,
                        complete_rows=rows)
    return result, stats


def solve_with_attempts(prog, attempts, *, num_cones: int = 0):
    """Run ``attempts`` in order until one is usable or proves infeasibility.

    Returns:
        (result, stats, tried): the last result and its stats, and the stats of every attempt.
    """
    tried = []
    for attempt in attempts:
        result, stats = solve_program(prog, attempt, num_cones=num_cones)
        tried.append(stats)
        if stats.outcome is not SolveStatus.FAILED:
            break
    return result, stats, tried


#: Below this many grid points the row screen does not pay (its predictor costs about as much as
#: the rows it removes; measured on the bundled arms).
SCREENING_MIN_POINTS = 400
#: Most screened solves before the complete program is solved instead.
SCREENING_MAX_ROUNDS = 4


def predictor_points(num_points: int) -> int:
    """Grid points of the screen's coarse predictor for a grid of ``num_points``."""
    return int(min(max(num_points // 8, 100), 400))


#: Fewest grid points at which a repair round is solved with its previous solution's rows
#: (``prediction`` of :func:`solve_transcription`): below, the whole program costs little more
#: (at N = 100 the screened repair rounds of 11 of 24 random paths took 0.93 of the whole call of
#: the complete ones, at N = 400 and 1200 0.85-0.96).
PREDICTION_MIN_POINTS = 50
#: A prediction's rows are kept where they are close to binding at it or at it moved by this many
#: grid points either way (a repair moves the switching points a little).
PREDICTION_SHIFT = 1


#: A profile integrated from the rows (``screening="integration"``) keeps the rows close to
#: binding at it or at it moved by this many grid points either way (and every row next to a
#: slow end: :func:`~drake_topt.transcription.screening.slow_end_points`): on the 19 paths of
#: ``analysis/bench_planner.py`` at N = 50-4800 every screened solve was the last with 1, and 2
#: kept more rows for no fewer solves.
INTEGRATION_SHIFT = 1


def solve_transcription(tp, attempts, *, screening: bool | str = False, prediction=None,
                        restore: bool = True):
    """Solve a finalized :class:`~drake_topt.transcription.program.TranscriptionProgram`.

    With ``screening``, the inequality rows over (a, b, c) that cannot bind at a prediction of the
    optimum are left out and checked on the solution, and the violated ones are put back until
    none is (:mod:`drake_topt.transcription.screening`); the answer is the optimum of the
    complete program. The prediction: ``"integration"``, the time-optimal profile integrated
    from the program's pointwise rows and speed bounds
    (:func:`~drake_topt.transcription.integration_predictor.integration_prediction`; for plans
    without a jerk penalty or a duration, from :data:`PREDICTION_MIN_POINTS` grid points);
    ``"coarse"`` (or True), the program solved on a coarse subset of the grid (from
    :data:`SCREENING_MIN_POINTS` grid points). Where the screen cannot help (its predictor fails,
    or a screened solve fails, or it needs more than :data:`SCREENING_MAX_ROUNDS` solves) the
    complete program is solved. A screened program that is infeasible proves the complete one
    infeasible (it has fewer rows). With ``restore`` the program's rows are the complete ones
    again on return (False leaves the last screened rows in Drake's bindings, 0.3 ms less at
    N = 100: for a caller that solves the program no more, as ``plan()``; a later
    ``solve_transcription`` of the program puts the complete rows back first, from the
    program's record of them, ``tp.rows_of``).

    ``prediction``: stacked (a, b, c), shape (3N,), of an earlier solution of nearly the same
    program on the same grid (a repair round's previous solve): with at least
    :data:`PREDICTION_MIN_POINTS` grid points the rows are screened by it, ``screening`` or not,
    instead of by a predictor (the same exact screen, with a better prediction).

    Returns:
        (result, stats, tried) as :func:`solve_with_attempts`.
    """
    if screening not in (False, True, "coarse", "integration"):
        raise ValueError(f"screening must be False, True, 'coarse' or 'integration', got "
                         f"{screening!r}")
    if tp.screened_rows:  # an earlier solve left them (restore=False): the complete ones again
        for rows in tp.screened_rows:
            rows.restore()
        tp.screened_rows = None
    if not attempts:
        return solve_with_attempts(tp.prog, attempts, num_cones=tp.num_cones)
    from drake_topt.transcription import screening as scr

    if prediction is not None and tp.N >= PREDICTION_MIN_POINTS:
        prediction = np.asarray(prediction, float)
        if prediction.shape != (3 * tp.N,):
            raise ValueError(f"prediction has shape {prediction.shape}, the program needs "
                             f"({3 * tp.N},): a, b, c on its grid")
        return _screened(tp, attempts, scr.screenable_bindings(tp), prediction, PREDICTION_SHIFT,
                         None, 0.0, restore=restore, predictor="previous")
    if screening == "integration" and tp.N >= PREDICTION_MIN_POINTS:
        from drake_topt.transcription.integration_predictor import integration_prediction

        t0 = time.perf_counter()
        abc = integration_prediction(tp)
        pred_wall = time.perf_counter() - t0
        if abc is None:  # e.g. a point admits no motion: the complete program says where
            result, stats, tried = solve_with_attempts(tp.prog, attempts, num_cones=tp.num_cones)
            return result, dataclasses.replace(stats, predictor_wall_time=pred_wall), tried
        return _screened(tp, attempts, scr.screenable_bindings(tp), abc, INTEGRATION_SHIFT,
                         None, pred_wall, scr.slow_end_points(abc[tp.N:2 * tp.N]),
                         restore=restore, predictor="integration")
    if screening in (False, "integration") or tp.N < SCREENING_MIN_POINTS:
        return solve_with_attempts(tp.prog, attempts, num_cones=tp.num_cones)
    screened = scr.screenable_bindings(tp)
    idx = scr.coarse_indices(tp, predictor_points(tp.N))
    t0 = time.perf_counter()
    abc, pred = scr.coarse_prediction(tp, idx, lambda prog: solve_program(prog, attempts[0]))
    pred_wall = time.perf_counter() - t0
    if abc is None:
        result, stats, tried = solve_with_attempts(tp.prog, attempts, num_cones=tp.num_cones)
        return result, dataclasses.replace(stats, predictor_iterations=pred.iterations,
                                           predictor_wall_time=pred_wall), tried
    return _screened(tp, attempts, screened, abc, math.ceil(tp.N / idx.size), pred, pred_wall,
                     restore=restore, predictor="coarse")


def _screened(tp, attempts, screened, abc, shift: int, pred, pred_wall: float,
              keep_points=None, *, restore: bool = True, predictor: str | None = None):
    """The screened solves of :func:`solve_transcription` from the prediction ``abc`` (stacked
    a, b, c on the grid), its rows kept within ``shift`` points and at ``keep_points``;
    ``pred``: the coarse predictor's stats (``None`` for a given prediction); ``restore``: put
    the complete rows back on return (always when an exception leaves); ``predictor``: its name
    for the stats (:attr:`SolverStats.predictor`)."""
    from drake_topt.transcription import screening as scr

    complete_rows = _num_rows(tp.prog)
    tried, rounds, complete = [], 0, False
    try:
        scr.select_rows(screened, abc, tp.N, shift, keep_points)
        while True:
            rounds += 1
            result, stats, att = solve_with_attempts(tp.prog, attempts, num_cones=tp.num_cones)
            tried += att
            if stats.outcome is SolveStatus.INFEASIBLE:
                break
            solved = stats.outcome.usable
            if solved and not scr.add_violated(screened, tp.solution(result)[:3 * tp.N]):
                break
            if not solved or rounds >= SCREENING_MAX_ROUNDS:
                for rows in screened:
                    rows.restore()
                complete = True
                result, stats, att = solve_with_attempts(tp.prog, attempts,
                                                         num_cones=tp.num_cones)
                tried += att
                break
    except BaseException:
        for rows in screened:
            rows.restore()
        raise
    if not complete:
        if restore:
            for rows in screened:
                rows.restore()
        else:  # the next solve_transcription of tp restores them first
            tp.screened_rows = screened
    fine = tried if not complete else tried[-len(att):]
    stats = dataclasses.replace(
        stats, iterations=sum(t.iterations for t in fine),
        solve_time=sum(t.solve_time for t in fine), wall_time=sum(t.wall_time for t in fine),
        screening_rounds=0 if complete else rounds, complete_rows=complete_rows,
        predictor_iterations=0 if pred is None else pred.iterations,
        predictor_wall_time=pred_wall, predictor=None if complete else predictor)
    return result, stats, tried
