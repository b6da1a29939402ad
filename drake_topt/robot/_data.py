"""Per-robot planning data of the bundled models: ``models/<name>/planning.yaml``.

One source for what the planner, the study and the CLI know of a bundled robot beyond its URDF and
drive: where the model's numbers come from, the Section V smooth-plan settings, and the default
Cartesian path with its IK seed. Loaded with ``pydrake.common.yaml.yaml_load_typed``.

No ``from __future__ import annotations``: the YAML loader reads the field types.
"""

import dataclasses
import functools
import typing

import numpy as np

from drake_topt.constraints.ramps import LinearRamp, PowerRamp

__all__ = ["SmoothPlan", "JerkLimitedPlan", "CartesianPathData", "RobotData",
           "bundled_robot_data"]


@dataclasses.dataclass
class SmoothPlan:
    """The smooth plan of Section V: acceleration limits with a ramp, and the jerk weight."""

    acceleration_limits: list[float] = dataclasses.field(default_factory=list)  # rad/s^2, (n,)
    acceleration_ramp: typing.Union[LinearRamp, PowerRamp, None] = None  # ramp shape (YAML tag)
    jerk_weight: float = 0.0  # lambda of (15), s per unit of normalized acceleration change

    def plan_keywords(self) -> dict:
        """``plan()`` keywords: ``plan(robot, path, **data.smooth.plan_keywords())``."""
        return {"acceleration_limits": tuple(self.acceleration_limits),
                "acceleration_ramp": self.acceleration_ramp, "jerk_weight": self.jerk_weight}


@dataclasses.dataclass
class JerkLimitedPlan:
    """The study's jerk-limited plan: hard joint jerk limits, rad/s^3 (no ramp, no penalty)."""

    jerk_limits: list[float] = dataclasses.field(default_factory=list)  # rad/s^3, (n,)

    def plan_keywords(self) -> dict:
        """``plan()`` keywords: ``plan(robot, path, **data.jerk_limited.plan_keywords())``."""
        return {"jerk_limits": tuple(self.jerk_limits)}


@dataclasses.dataclass
class CartesianPathData:
    """Waypoints of a Cartesian tool path and the IK seed that selects its branch."""

    positions: list[list[float]] = dataclasses.field(default_factory=list)  # m, world, K x 3
    rpy: list[list[float]] = dataclasses.field(default_factory=list)  # rad, K x 3
    q_seed_deg: list[float] = dataclasses.field(default_factory=list)  # deg, (n,)

    @property
    def q_seed(self) -> np.ndarray:
        """The IK seed in rad, shape (n,)."""
        return np.radians(np.asarray(self.q_seed_deg, float))


@dataclasses.dataclass
class RobotData:
    """What ``models/<name>/planning.yaml`` holds."""

    description: str = ""  # where the model's numbers come from (published or estimated)
    smooth: SmoothPlan = dataclasses.field(default_factory=SmoothPlan)
    jerk_limited: JerkLimitedPlan = dataclasses.field(default_factory=JerkLimitedPlan)
    cartesian_path: CartesianPathData = dataclasses.field(default_factory=CartesianPathData)


@functools.cache
def bundled_robot_data(name: str) -> RobotData:
    """The planning data of a bundled robot (``"m16ib"``, ``"puma560"``).

    Raises:
        ValueError: an unknown robot name (the message lists the bundled ones).
    """
    from pydrake.common.yaml import yaml_load_typed

    from drake_topt.robot import bundled_model_path

    path = bundled_model_path(name).parent / "planning.yaml"
    return yaml_load_typed(schema=RobotData, filename=str(path))
