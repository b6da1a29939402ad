"""Batch task files (``drake-topt batch TASKS.yaml``): Drake YAML loaded into dataclasses.

Example ``tasks.yaml``::

    robot:                       # the batch's robot
      model: m16ib               # bundled name, or a URDF file (relative to this file)
    defaults:                    # plan() options for every task (omitted: plan()'s defaults)
      num_points: 800
    tasks:
      - name: pick_a             # folder name of its results (default task_000, task_001, ...)
        waypoints:               # joint waypoints, rad (K x n) ...
          - [0.0, 0.2, -0.1, 0.0, -0.6, 0.0]
          - [0.8, 0.4, 0.1, 0.3, -0.8, 0.5]
          - [1.2, 0.1, -0.2, 0.6, -0.5, 1.0]
        end_slopes: zero         # "" not-a-knot spline, "zero" stationary ends
      - name: place_b
        path_file: paths/b.csv   # ... or a CSV of waypoints, one row each (relative to this file)
        options: {jerk_weight: 0.02, acceleration_limits: [60, 60, 60, 30, 30, 30]}
      - name: place_b_loaded
        path_file: paths/b.csv
        robot: {model: m16ib_payload20.urdf}   # a task's own robot (e.g. a payload sweep)

Units: rad, s, N m (link side) unless a field says otherwise. Every option of a task overrides the
same option of ``defaults``.
"""

# No ``from __future__ import annotations``: yaml_load_typed reads the field types.
import dataclasses
import re
import typing
from pathlib import Path

import numpy as np

__all__ = ["RobotEntry", "PlanOptions", "TaskEntry", "TasksFile", "load_tasks_file"]


@dataclasses.dataclass
class RobotEntry:
    """A robot: model and overrides (empty lists keep the model's values)."""

    model: str = "m16ib"  # bundled model ("m16ib", "puma560") or a URDF file path
    tool_frame: str = ""  # frame for Cartesian limits; "" = tool0 or the last link
    coulomb: list[float] = dataclasses.field(default_factory=list)  # N m, link side, (n,)
    torque_lower: list[float] = dataclasses.field(default_factory=list)  # N m, link side, (n,)
    torque_upper: list[float] = dataclasses.field(default_factory=list)  # N m, link side, (n,)
    velocity_lower: list[float] = dataclasses.field(default_factory=list)  # rad/s, (n,)
    velocity_upper: list[float] = dataclasses.field(default_factory=list)  # rad/s, (n,)

    def description(self, base: Path):
        """The :class:`~drake_topt.batch.RobotDescription`; a URDF file is read here (relative
        to ``base``) and travels as text, so remote workers need not see the file."""
        from drake_topt.batch.description import OVERRIDES, RobotDescription
        from drake_topt.robot import BUNDLED_MODELS

        model = self.model
        if model not in BUNDLED_MODELS:
            file = Path(model) if Path(model).is_absolute() else base / model
            if not file.is_file():
                raise ValueError(f"robot model {model!r} is neither a bundled model "
                                 f"({sorted(BUNDLED_MODELS)}) nor a file (looked for {file})")
            model = file.read_text()
        overrides = {name: getattr(self, name) for name in OVERRIDES if getattr(self, name)}
        return RobotDescription(model, overrides)


@dataclasses.dataclass
class PlanOptions:
    """Options of :func:`drake_topt.plan`; a field left out (null) is not passed."""

    num_points: typing.Optional[int] = None  # grid size N
    s_dot_start: typing.Optional[float] = None  # 1/s, path speed at s = 0
    s_dot_end: typing.Optional[float] = None  # 1/s, path speed at s = 1
    solver: typing.Optional[str] = None  # "clarabel" or "scs"
    objective: typing.Optional[str] = None  # "segment" or "paper"
    friction: typing.Optional[bool] = None  # plan with viscous and Coulomb friction
    torque_lower: typing.Optional[list[float]] = None  # N m, link side, (n,)
    torque_upper: typing.Optional[list[float]] = None  # N m, link side, (n,)
    velocity_limits: typing.Optional[list[float]] = None  # rad/s, (n,); [] turns them off
    acceleration_limits: typing.Optional[list[float]] = None  # rad/s^2, (n,)
    acceleration_ramp: typing.Optional[list[float]] = None  # [s_lo, s_hi]
    jerk_weight: typing.Optional[float] = None  # lambda of the total-jerk penalty (15)
    cartesian_speed_limit: typing.Optional[float] = None  # m/s of the tool frame
    motor_torque_limits: typing.Optional[list[float]] = None  # N m, motor side, (n,)
    s_ddot_regularization: typing.Optional[float] = None  # weight of the s'' smoothing term
    verify_tolerance: typing.Optional[float] = None  # relative excess counted as passed

    def plan_kwargs(self) -> dict:
        """The options given, as :func:`drake_topt.plan` keyword arguments."""
        kw = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if f.name == "velocity_limits" and len(value) == 0:
                kw[f.name] = None
            elif f.name == "acceleration_ramp":
                kw[f.name] = tuple(value)
            elif isinstance(value, list):
                kw[f.name] = np.asarray(value, float)
            else:
                kw[f.name] = value
        return kw


@dataclasses.dataclass
class TaskEntry:
    """One task: a path (waypoints or a CSV file), option overrides, optionally its own robot."""

    name: str = ""  # result folder name; default task_<index>
    waypoints: list[list[float]] = dataclasses.field(default_factory=list)  # rad, K x n
    path_file: str = ""  # CSV of waypoints, rad, one row per waypoint (instead of waypoints)
    end_slopes: str = ""  # "" for a not-a-knot spline, "zero" for stationary ends (h' = 0)
    options: PlanOptions = dataclasses.field(default_factory=PlanOptions)
    robot: typing.Optional[RobotEntry] = None  # this task's robot; null: the batch's

    def joint_path(self, base: Path):
        """The task's :class:`~drake_topt.path.JointPath` (``path_file`` relative to ``base``)."""
        from drake_topt.path import JointPath

        if bool(self.waypoints) == bool(self.path_file):
            raise ValueError("give either waypoints or path_file")
        if self.path_file:
            file = Path(self.path_file)
            file = file if file.is_absolute() else base / file
            if not file.is_file():
                raise ValueError(f"path file not found: {file}")
            Q = np.loadtxt(file, delimiter=",", ndmin=2)
        else:
            Q = np.asarray(self.waypoints, float)
        return JointPath.from_waypoints(Q, end_slopes=self.end_slopes or None)


@dataclasses.dataclass
class TasksFile:
    """A batch: the robot, the options common to all tasks, the tasks."""

    robot: RobotEntry = dataclasses.field(default_factory=RobotEntry)
    defaults: PlanOptions = dataclasses.field(default_factory=PlanOptions)
    tasks: list[TaskEntry] = dataclasses.field(default_factory=list)


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def load_tasks_file(path) -> TasksFile:
    """Load and check a tasks file (names filled in, unique and usable as folder names).

    Raises:
        ValueError: the file is missing, does not match the schema, has no tasks, or a task name
            is repeated or not a plain folder name.
    """
    from drake_topt.config import load_yaml_file

    path = Path(path)
    batch = load_yaml_file(TasksFile, path, what="tasks file")
    if not batch.tasks:
        raise ValueError(f"tasks file {path} lists no tasks")
    seen = set()
    for i, task in enumerate(batch.tasks):
        task.name = task.name or f"task_{i:03d}"
        if not _NAME.match(task.name):
            raise ValueError(f"tasks file {path}: task {i} name {task.name!r} must be a plain "
                             "folder name (letters, digits, '.', '_', '-')")
        if task.name in seen:
            raise ValueError(f"tasks file {path}: task name {task.name!r} is used twice")
        seen.add(task.name)
    return batch
