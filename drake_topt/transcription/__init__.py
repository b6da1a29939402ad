"""The SOCP of the paper in Drake's ``MathematicalProgram``.

``program`` holds the grid, the decision variables and the collocation (8); ``objective`` the two
discretizations of the traversal time; ``rows`` the row builders the constraint families
(:mod:`drake_topt.constraints`) share, and their pooled reduction.
"""

from drake_topt.transcription.program import Grid, TranscriptionProgram
from drake_topt.transcription.objective import PaperObjective, SegmentObjective

__all__ = ["Grid", "TranscriptionProgram", "SegmentObjective", "PaperObjective"]
