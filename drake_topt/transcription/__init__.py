"""The SOCP of the paper in Drake's ``MathematicalProgram``, one module per constraint family.

``program`` holds the grid, the decision variables and the collocation (8); ``objective`` the two
discretizations of the traversal time; ``torque``, ``motor``, ``velocity`` (joint and Cartesian
speed), ``acceleration`` (13) and ``jerk`` (14)-(15) add their constraints (and costs) and measure
their own violation on dense samples of the returned trajectory.
"""

from drake_topt.transcription.program import Grid, TranscriptionProgram
from drake_topt.transcription.objective import PaperObjective, SegmentObjective
from drake_topt.transcription.torque import TorqueLimits
from drake_topt.transcription.motor import MotorTorqueLimits
from drake_topt.transcription.velocity import CartesianSpeedLimit, VelocityLimits
from drake_topt.transcription.acceleration import AccelerationLimits, acceleration_profile
from drake_topt.transcription.jerk import JerkPenalty, jerk_figures

__all__ = ["Grid", "TranscriptionProgram", "SegmentObjective", "PaperObjective", "TorqueLimits",
           "MotorTorqueLimits", "VelocityLimits", "CartesianSpeedLimit", "AccelerationLimits",
           "acceleration_profile", "JerkPenalty", "jerk_figures"]
