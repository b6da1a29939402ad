"""Solving the transcription with a conic solver, and the record of how it went.

Error policy (as in cvxpy): a solver that reports infeasibility becomes an
:class:`~drake_topt.errors.InfeasiblePathError` (the planner locates it); any other failure is a
:class:`~drake_topt.errors.SolverFailedError` carrying the solver's own status; a solve that only
reached reduced accuracy is accepted when the dense verification passes, and says so in the stats.
"""

from __future__ import annotations

import dataclasses
import time

__all__ = ["SolverStats", "SOLVERS", "solve_program"]


@dataclasses.dataclass(frozen=True)
class SolverStats:
    """How a solve went.

    Attributes:
        solver: solver name (``"clarabel"``, ``"scs"``).
        status: the solver's own status text.
        iterations: solver iterations.
        solve_time: the solver's own reported solve time, s.
        wall_time: wall time of ``Solve`` (conversion from MathematicalProgram included), s.
        num_variables, num_constraints_rows, num_cones: size of the program.
        fallback_from: the solver that failed first when a fallback was used, else ``None``.
    """

    solver: str
    status: str
    iterations: int
    solve_time: float
    wall_time: float
    num_variables: int
    num_constraint_rows: int
    num_cones: int
    fallback_from: str | None = None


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

_INFEASIBLE = ("PrimalInfeasible", "AlmostPrimalInfeasible", "INFEASIBLE", "INFEASIBLE_INACCURATE")


def _details(name, result):
    d = result.get_solver_details()
    if name == "clarabel":
        return str(d.status), int(d.iterations), float(d.solve_time)
    status = {1: "SOLVED", 2: "SOLVED_INACCURATE", -1: "UNBOUNDED", -2: "INFEASIBLE",
              -6: "UNBOUNDED_INACCURATE", -7: "INFEASIBLE_INACCURATE", -4: "FAILED",
              -3: "INDETERMINATE", -5: "SIGINT"}.get(int(d.scs_status), f"status {d.scs_status}")
    return status, int(d.iter), float(d.scs_solve_time) * 1e-3


def solve_program(prog, solver: str, *, num_cones: int = 0, careful: bool = False):
    """Solve ``prog`` with the named solver (``careful``: its default, slower settings).

    Returns:
        (result, stats, infeasible): the Drake ``MathematicalProgramResult``, a
        :class:`SolverStats`, and whether the solver declared the problem infeasible.
    """
    factory = CAREFUL.get(solver, SOLVERS[solver]) if careful else SOLVERS[solver]
    s, options = factory()
    if not s.available() or not s.enabled():
        raise ValueError(f"solver {solver!r} is not available in this Drake build")
    t0 = time.perf_counter()
    result = s.Solve(prog, None, options)
    wall = time.perf_counter() - t0
    status, iterations, solve_time = _details(solver, result)
    rows = sum(b.evaluator().num_constraints()
               for b in [*prog.linear_constraints(), *prog.linear_equality_constraints()])
    stats = SolverStats(solver, status, iterations, solve_time, wall, prog.num_vars(), rows, num_cones)
    infeasible = status in _INFEASIBLE
    return result, stats, infeasible
