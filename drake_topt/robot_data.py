"""Per-robot planning data of the bundled models. It lives in :mod:`drake_topt.robot` (module
``drake_topt.robot._data``); this module keeps the old import path."""

from drake_topt.robot._data import (CartesianPathData, RobotData, SmoothPlan,
                                    bundled_robot_data)

__all__ = ["SmoothPlan", "CartesianPathData", "RobotData", "bundled_robot_data"]
