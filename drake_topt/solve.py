"""Solving the transcription with a conic solver, and the record of how it went.

Error policy (as in cvxpy): a solver that reports infeasibility becomes an
:class:`~drake_topt.errors.InfeasiblePathError` (the planner locates it); any other failure is a
:class:`~drake_topt.errors.SolverFailedError` carrying the solver's own status; a solve that only
reached reduced accuracy is accepted when the dense verification passes, and says so in the stats.
"""

from __future__ import annotations

import dataclasses
import enum
import time

__all__ = ["SolveStatus", "SolverStats", "SolveAttempt", "SOLVERS", "solve_program",
           "attempts_for", "solve_with_attempts"]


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

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["outcome"] = self.outcome.value
        d["solve_time_s"], d["wall_time_s"] = d.pop("solve_time"), d.pop("wall_time")
        return d


@dataclasses.dataclass(frozen=True)
class SolveAttempt:
    """One try in the chain of :func:`attempts_for`: a solver with fast or careful settings."""

    solver: str
    careful: bool = False
    fallback_from: str | None = None


def attempts_for(solver: str, *, fallback: bool) -> list:
    """The attempts for ``solver``: its fast settings, then (Clarabel) its careful defaults, then
    SCS when ``fallback`` and the first solver was not SCS."""
    chain = [SolveAttempt(solver)]
    if solver in CAREFUL:
        chain.append(SolveAttempt(solver, careful=True))
    if fallback and solver != "scs":
        chain.append(SolveAttempt("scs", fallback_from=solver))
    return chain


#: Clarabel settings for the fast first attempt. Iterative refinement of the KKT solves costs
#: about half of each iteration on this problem and changes the solution by ~1e-10 (measured on a
#: 6-joint arm, N = 1200); a solve that does not reach "Solved" is repeated with Clarabel's defaults.
#: A step fraction of 0.99 took 2-5 fewer iterations than 0.995 on the m16ib at N = 1200 and 4800
#: (and reached "Solved" on the smooth plan where 0.995 stopped at "AlmostSolved").
CLARABEL_FAST = {"iterative_refinement_enable": False, "max_step_fraction": 0.99,
                 "tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7}


def _clarabel(settings=CLARABEL_FAST):
    from pydrake.solvers import ClarabelSolver, SolverOptions

    options = SolverOptions()
    for key, value in settings.items():
        options.SetOption(ClarabelSolver.id(), key, value)
    return ClarabelSolver(), options


def _clarabel_careful():
    return _clarabel({})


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
    rows = sum(b.evaluator().num_constraints()
               for b in [*prog.linear_constraints(), *prog.linear_equality_constraints()])
    stats = SolverStats(name, status, outcome, iterations, solve_time, wall, prog.num_vars(), rows,
                        num_cones, "careful" if attempt.careful else "fast", attempt.fallback_from)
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
