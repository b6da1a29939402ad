"""``RobotSpec``: a robot as data (YAML, pickle). It lives in :mod:`drake_topt.robot` (module
``drake_topt.robot._spec``); this module keeps the old import path."""

from drake_topt.robot._spec import RobotSpec, robot_spec

__all__ = ["RobotSpec", "robot_spec"]
