"""drake_topt: time-optimal trajectories along fixed paths with the complete dynamic model.

Implements Reynoso-Mora, Chen and Tomizuka, "On the Time-optimal Trajectory Planning and Control of
Robotic Manipulators Along Predefined Paths": the model with viscous and Coulomb friction, its SOCP
relaxation by cubic collocation at Lobatto points, acceleration ramps and a total-jerk penalty, and
a closed-loop simulation of the planned motion on a flexible-joint robot.
"""

from drake_topt.errors import (InfeasiblePathError, PlanningError, PlanVerificationError,
                               SimulationDivergedError, SimulationError,
                               SimulationTimeoutError, SolverFailedError)
from drake_topt.cartesian_path import CartesianPath, IkOptions, IkReport
from drake_topt.drive import DriveParameters, load_drive_parameters
from drake_topt.path import JointPath
from drake_topt.options import PlanOptions
from drake_topt.constraints import (AccelerationLimits, CartesianSpeedLimit, ConstraintFamily,
                                    JerkPenalty, LinearRamp, MotorTorqueLimits, PowerRamp,
                                    TorqueLimits, TorqueRateLimits, VelocityLimits, JerkLimits)
from drake_topt.planner import plan
from drake_topt.result import PlanResult
from drake_topt.robot import Robot
from drake_topt.simulation import SimulationResult, add_flexible_robot, simulate
from drake_topt.plotting import plot_simulation
from drake_topt.verification import PlanVerificationWarning, Verification
from drake_topt.constraints.base import LimitCheck
from drake_topt.repair import RepairRecord
from drake_topt.stream import StreamCheck
from drake_topt.toppra_check import compare_with_toppra
from drake_topt.robot import RobotSpec
from drake_topt.problem_file import PlanProblem


def __getattr__(name):
    """``PAPER_SMOOTH`` (the paper's Section V settings for the bundled m16ib) is read from its
    model folder on first use, so that importing the package reads no file."""
    if name == "PAPER_SMOOTH":
        from drake_topt import planner

        return planner.PAPER_SMOOTH
    raise AttributeError(f"module 'drake_topt' has no attribute {name!r}")

__all__ = [
    "Robot",
    "JointPath",
    "CartesianPath",
    "IkOptions",
    "IkReport",
    "DriveParameters",
    "load_drive_parameters",
    "simulate",
    "add_flexible_robot",
    "SimulationResult",
    "plot_simulation",
    "plan",
    "PlanOptions",
    "PlanResult",
    "ConstraintFamily",
    "TorqueLimits",
    "MotorTorqueLimits",
    "VelocityLimits",
    "CartesianSpeedLimit",
    "AccelerationLimits",
    "LinearRamp",
    "PowerRamp",
    "JerkPenalty",
    "TorqueRateLimits",
    "JerkLimits",
    "PlanningError",
    "InfeasiblePathError",
    "SolverFailedError",
    "SimulationError",
    "PlanVerificationError",
    "PlanVerificationWarning",
    "Verification",
    "LimitCheck",
    "RepairRecord",
    "StreamCheck",
    "compare_with_toppra",
    "RobotSpec",
    "PlanProblem",
    "PAPER_SMOOTH",
    "SimulationDivergedError",
    "SimulationTimeoutError",
]
