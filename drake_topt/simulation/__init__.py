"""Closed-loop simulation of a planned motion on a flexible-joint robot (paper, Section IV.A).

The modules, in the order they are used:

- :mod:`~drake_topt.simulation.reference`: what the controller follows (the plan with its hold
  segment, :class:`DeflectionCompensation`);
- :mod:`~drake_topt.simulation.diagram`: :func:`add_flexible_robot`, the Drake diagram (a discrete
  flexible-joint arm with implicit springs and stick-slip friction, digital servo);
- :mod:`~drake_topt.simulation.runner`: :func:`simulate`, which runs it under a wall-clock budget;
- :mod:`~drake_topt.simulation.result`: :class:`SimulationResult` and its metrics.
"""

from drake_topt.simulation.diagram import (DEFAULT_PLANT_TIME_STEP, FlexibleRobotSystems,
                                           add_flexible_robot)
from drake_topt.simulation.reference import DeflectionCompensation
from drake_topt.simulation.result import SimulationResult
from drake_topt.simulation.runner import (PLANNED_PATH_NAME, default_simulator_config,
                                          record_meshcat_html, simulate)

__all__ = ["DeflectionCompensation", "FlexibleRobotSystems", "add_flexible_robot",
           "SimulationResult", "simulate", "default_simulator_config", "DEFAULT_PLANT_TIME_STEP",
           "PLANNED_PATH_NAME", "record_meshcat_html"]
