"""The SOCP of the paper in Drake's ``MathematicalProgram``, one module per constraint family.

``program`` holds the grid, the decision variables and the collocation (8); ``objective`` the two
discretizations of the traversal time; ``torque`` (and later families) add their constraints and
measure their own violation on dense samples of the returned trajectory.
"""

from drake_topt.transcription.program import Grid, TranscriptionProgram
from drake_topt.transcription.objective import PaperObjective, SegmentObjective
from drake_topt.transcription.torque import TorqueLimits

__all__ = ["Grid", "TranscriptionProgram", "SegmentObjective", "PaperObjective", "TorqueLimits"]
