"""Batch planning on Dask: many paths, or sweeps of options and robots, in one call.

Needs the ``batch`` extra (``pip install drake_topt[batch]``, which installs
``dask[distributed]``); importing this package does not import Dask.
"""

from drake_topt.batch.description import OVERRIDES, RobotDescription, cached_robot
from drake_topt.batch.runner import (STATUSES, PlanOutcome, PlanTask, local_cluster, plan_iter,
                                     plan_many, progress_line, require_distributed)
from drake_topt.robot import RobotSpec

__all__ = ["plan_many", "plan_iter", "PlanTask", "PlanOutcome", "STATUSES", "RobotSpec",
           "OVERRIDES", "cached_robot", "local_cluster", "progress_line", "require_distributed",
           "RobotDescription"]
