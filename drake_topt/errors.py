"""The error hierarchy of drake_topt.

Every error a caller can get from the public API is a ``ValueError`` (bad input, an infeasible
problem, a failed solve), so ``except ValueError`` catches all of them; the subclasses say which.
"""

from __future__ import annotations

__all__ = ["PlanningError", "InfeasiblePathError", "SolverFailedError", "SimulationError",
           "SimulationDivergedError", "SimulationTimeoutError"]


class PlanningError(ValueError):
    """A well-formed planning problem that could not be solved."""


class InfeasiblePathError(PlanningError):
    """No motion along the path satisfies the constraints.

    Attributes:
        s: path position [0, 1] where the violation is found (or ``None`` if it cannot be located).
        joint: name of the offending joint (or ``None``).
        constraint: constraint family, e.g. ``"torque"``.
    """

    def __init__(self, message: str, *, s: float | None = None, joint: str | None = None,
                 constraint: str | None = None):
        super().__init__(message)
        self.s = s
        self.joint = joint
        self.constraint = constraint


class SolverFailedError(PlanningError):
    """The conic solver stopped without a usable solution.

    Attributes:
        solver: the solver's name.
        status: the solver's own status text.
    """

    def __init__(self, message: str, *, solver: str, status: str):
        super().__init__(message)
        self.solver = solver
        self.status = status


class SimulationError(ValueError):
    """A closed-loop simulation that did not reach its end time.

    Attributes:
        time: simulated time reached, s (or ``None`` if unknown).
    """

    def __init__(self, message: str, *, time: float | None = None):
        super().__init__(message)
        self.time = time


class SimulationDivergedError(SimulationError):
    """A closed-loop simulation left the physically meaningful range (e.g. unstable gains)."""


class SimulationTimeoutError(SimulationError):
    """A closed-loop simulation ran out of its wall-clock budget (``max_wall_time``).

    Attributes:
        time: simulated time reached, s.
        wall_time: wall-clock time spent, s.
    """

    def __init__(self, message: str, *, time: float, wall_time: float):
        super().__init__(message, time=time)
        self.wall_time = wall_time
