"""Problem files: Drake YAML (``pydrake.common.yaml``) loaded into dataclasses.

Example ``problem.yaml``::

    robot: m16ib                 # bundled model name, or a URDF path
    waypoints:                   # joint waypoints, rad (K x n); omit for the bundled Cartesian path
      - [0.0, 0.2, -0.1, 0.0, -0.6, 0.0]
      - [0.8, 0.4, 0.1, 0.3, -0.8, 0.5]
      - [1.2, 0.1, -0.2, 0.6, -0.5, 1.0]
    num_points: 1200
    solver: clarabel

Relative paths in a problem file are taken relative to the file.
"""

# No ``from __future__ import annotations`` here: yaml_load_typed reads the field types.
import dataclasses
from pathlib import Path

import numpy as np

__all__ = ["PlanScenario", "load_scenario", "load_robot_and_path", "load_yaml_file"]


@dataclasses.dataclass
class PlanScenario:
    """One planning problem. Units: rad, s, N m, link side unless a field says otherwise."""

    robot: str = "m16ib"  # bundled model ("m16ib", "puma560") or a URDF file path
    waypoints: list[list[float]] = dataclasses.field(default_factory=list)  # rad, K x n
    path_file: str = ""  # CSV of joint waypoints, rad, one row per waypoint (instead of waypoints)
    end_slopes: str = ""  # "" for a not-a-knot spline, "zero" for stationary ends (h' = 0)
    ik_samples: int = 300  # IK samples of the bundled Cartesian path (when no waypoints are given)
    num_points: int = 1200  # grid size N
    s_dot_start: float = 0.0  # 1/s, path speed at s = 0
    s_dot_end: float = 0.0  # 1/s, path speed at s = 1
    solver: str = "clarabel"  # "clarabel" or "scs"
    objective: str = "segment"  # "segment" (default) or "paper" (eq. (9) with alpha)
    alpha: float = 0.01  # the paper's interior end-point offset (objective "paper")
    friction: bool = True  # plan with viscous and Coulomb friction
    acceleration_limits: list[float] = dataclasses.field(default_factory=list)  # rad/s^2, (n,)
    acceleration_ramp: list[float] = dataclasses.field(default_factory=list)  # [s_lo, s_hi]
    jerk_weight: float = 0.0  # lambda of the total-jerk penalty (15)
    toppra_check: bool = True  # cross-check with Drake's Toppra

    def plan_kwargs(self) -> dict:
        """Keyword arguments for :func:`drake_topt.plan`."""
        kw = dict(num_points=self.num_points, s_dot_start=self.s_dot_start,
                  s_dot_end=self.s_dot_end, solver=self.solver, objective=self.objective,
                  alpha=self.alpha, friction=self.friction)
        if self.acceleration_limits:
            kw["acceleration_limits"] = np.asarray(self.acceleration_limits, float)
            kw["acceleration_ramp"] = (tuple(self.acceleration_ramp)
                                       if self.acceleration_ramp else None)
        if self.jerk_weight:
            kw["jerk_weight"] = self.jerk_weight
        return kw


def load_yaml_file(schema, path, *, what: str = "problem file"):
    """``yaml_load_typed(schema=schema, filename=path)`` with a ``ValueError`` naming ``what``
    and the file when it is missing or does not match the schema."""
    from pydrake.common.yaml import yaml_load_typed

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} not found: {path}")
    try:
        return yaml_load_typed(schema=schema, filename=str(path))
    except RuntimeError as e:
        raise ValueError(f"{what} {path}: {e}") from None


def load_scenario(path=None) -> PlanScenario:
    """Load a problem file; ``None`` gives the bundled default."""
    if path is None:
        return PlanScenario()
    path = Path(path)
    scenario = load_yaml_file(PlanScenario, path)
    from drake_topt.robot import BUNDLED_MODELS

    if scenario.path_file and not Path(scenario.path_file).is_absolute():
        scenario.path_file = str(path.parent / scenario.path_file)
    if scenario.robot not in BUNDLED_MODELS and not Path(scenario.robot).is_absolute():
        scenario.robot = str(path.parent / scenario.robot)
    return scenario


def load_robot_and_path(scenario: PlanScenario):
    """The robot and the joint path of a scenario.

    Returns:
        (robot, path, ik_report): ``ik_report`` is None unless the bundled Cartesian path was used.
    """
    from drake_topt.cartesian_path import CartesianPath
    from drake_topt.path import JointPath
    from drake_topt.robot import BUNDLED_MODELS, Robot

    robot = Robot.bundled(scenario.robot) if scenario.robot in BUNDLED_MODELS \
        else Robot.from_urdf(Path(scenario.robot))
    end_slopes = scenario.end_slopes or None
    if scenario.waypoints and scenario.path_file:
        raise ValueError("give either waypoints or path_file, not both")
    if scenario.path_file:
        Q = np.loadtxt(scenario.path_file, delimiter=",", ndmin=2)
        return robot, JointPath.from_waypoints(Q, end_slopes=end_slopes), None
    if scenario.waypoints:
        return robot, JointPath.from_waypoints(np.asarray(scenario.waypoints, float),
                                               end_slopes=end_slopes), None
    if scenario.robot not in BUNDLED_MODELS:
        raise ValueError("a URDF robot needs waypoints or a path_file (the default Cartesian "
                         "path exists only for the bundled models)")
    cartesian, q_seed = CartesianPath.default_for(scenario.robot)
    path, report = cartesian.to_joint_path(robot, q_seed=q_seed, num_samples=scenario.ik_samples)
    return robot, path, report
