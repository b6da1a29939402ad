"""Batch planning on Dask: many paths, or sweeps of options and robots, in one call.

Needs the ``batch`` extra (``pip install drake_topt[batch]``, which installs
``dask[distributed]``); importing this package does not import Dask.
"""

from drake_topt.batch.description import OVERRIDES, RobotDescription, cached_robot
from drake_topt.batch.runner import (STATUSES, PlanOutcome, PlanTask, plan_many, progress_line,
                                     require_distributed)

__all__ = ["plan_many", "PlanTask", "PlanOutcome", "STATUSES", "RobotDescription", "OVERRIDES",
           "cached_robot", "progress_line", "require_distributed"]
