"""The error hierarchy of drake_topt.

Every error a caller can get from the public API is a ``ValueError`` (bad input, an infeasible
problem, a failed solve), so ``except ValueError`` catches all of them; the subclasses say which.
"""

from __future__ import annotations

__all__ = ["PlanningError", "InfeasiblePathError", "SolverFailedError", "PlanVerificationError",
           "SimulationError", "SimulationDivergedError", "SimulationTimeoutError"]


class PlanningError(ValueError):
    """A well-formed planning problem that could not be solved."""


class InfeasiblePathError(PlanningError):
    """No motion along the path satisfies the constraints.

    Attributes:
        s: path position [0, 1] where the violation is found (or ``None`` if it cannot be located).
        joint: name of the offending joint (or ``None``).
        constraint: constraint family, e.g. ``"torque"``.
        boundary: ``"s_dot_start"`` or ``"s_dot_end"`` when that boundary speed is the cause, else
            ``None``.
        feasible_speed: with ``boundary``, the largest speed found feasible there (1/s), else
            ``None``.
    """

    def __init__(self, message: str, *, s: float | None = None, joint: str | None = None,
                 constraint: str | None = None, boundary: str | None = None,
                 feasible_speed: float | None = None):
        super().__init__(message)
        self.s = s
        self.joint = joint
        self.constraint = constraint
        self.boundary = boundary
        self.feasible_speed = feasible_speed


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


class PlanVerificationError(PlanningError):
    """The planned motion breaks a limit of the complete model (1) by more than
    ``PlanOptions.verify_tolerance`` at a dense sample, and the repair could not fix it.

    Attributes:
        result: the best :class:`~drake_topt.result.PlanResult` found, for inspection (its
            ``verification`` and ``repair`` say what fails and what was tried). Do not execute it.
        constraint, joint, s: the worst failing family, its joint (or coordinate) and the path
            position of the worst sample.
        excess: relative excess over the limit there (ratio - 1).
    """

    def __init__(self, message: str, *, result, constraint: str | None = None,
                 joint: str | None = None, s: float | None = None, excess: float | None = None):
        super().__init__(message)
        self.result = result
        self.constraint = constraint
        self.joint = joint
        self.s = s
        self.excess = excess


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
