"""Problem files: Drake YAML (``pydrake.common.yaml``) loaded into :class:`PlanProblem`.

A problem file says everything a Python ``plan()`` call can: the robot, the path, the boundary
speeds, every limit (each builds its constraint family), and the :class:`~drake_topt.options.
PlanOptions`. ``drake-topt plan --print-example`` prints :data:`EXAMPLE`, which sets every field.
Relative paths in a problem file are taken relative to the file.

No ``from __future__ import annotations`` here: ``yaml_load_typed`` reads the field types.
"""

import dataclasses
import typing
from pathlib import Path

import numpy as np

from drake_topt.constraints.keywords import LIMIT_KEYWORDS, array_keywords
from drake_topt.constraints.ramps import LinearRamp, PowerRamp
from drake_topt.options import PlanOptions
from drake_topt.robot import RobotSpec
from drake_topt.serialization import DuplicateKeyError, check_unique_keys, yaml_error_text
from drake_topt.validation import duration as seconds

__all__ = ["PlanProblem", "load_problem", "load_robot", "load_path", "load_robot_and_path",
           "default_postures", "uses_default_postures", "DEFAULT_POSTURES",
           "robot_label", "load_yaml_file", "check_unique_keys", "DuplicateKeyError",
           "resolve_relative_paths", "EXAMPLE"]


@dataclasses.dataclass
class PlanProblem:
    """One planning problem. Units: rad, s, N m, link side unless a field says otherwise.

    The limit fields are ``plan()``'s keywords of the same names (see :func:`drake_topt.plan`);
    ``options`` is a :class:`~drake_topt.options.PlanOptions`.
    """

    # bundled model ("m16ib", "puma560"), a model file path, or a RobotSpec mapping (model file,
    # package_map, overrides: torque_limits, velocity_limits, viscous, coulomb, gear_ratio, ...)
    robot: typing.Union[RobotSpec, str] = "m16ib"
    # --- the path (joint waypoints, or the bundled Cartesian path when none are given)
    waypoints: list[list[float]] = dataclasses.field(default_factory=list)  # rad, K x n
    path_file: str = ""  # CSV of joint waypoints, rad, one row per waypoint (instead of waypoints)
    end_slopes: str = ""  # "" for a not-a-knot spline, "zero" for stationary ends (h' = 0)
    interpolation: str = "cubic"  # through the waypoints: "cubic" (C2) or "pchip" (C1, no overshoot)
    ik_samples: int = 300  # IK samples of the bundled Cartesian path (when no waypoints are given)
    # --- boundary speeds
    s_dot_start: float = 0.0  # 1/s, path speed at s = 0
    s_dot_end: float = 0.0  # 1/s, path speed at s = 1
    # s: the motion takes exactly this long and minimizes options.objective ("jerk" or
    # "torque_reserve"); null: time-optimal
    duration: typing.Optional[float] = None
    # --- limits (each builds its constraint family; null: off, or the robot's where noted)
    torque_lower: typing.Optional[list[float]] = None  # N m, link side, (n,); null: the robot's
    torque_upper: typing.Optional[list[float]] = None  # N m, link side, (n,); null: the robot's
    velocity_limits: typing.Union[list[float], str, None] = "model"  # rad/s (n,), "model" or null
    acceleration_limits: typing.Optional[list[float]] = None  # rad/s^2, (n,)
    acceleration_ramp: typing.Union[LinearRamp, PowerRamp, None] = None  # !LinearRamp/!PowerRamp
    jerk_weight: float = 0.0  # lambda of the total-jerk penalty (15), s
    cartesian_speed_limit: typing.Optional[float] = None  # m/s of cartesian_frame's origin
    cartesian_frame: typing.Optional[str] = None  # frame name; null: the robot's tool frame
    motor_torque_limits: typing.Optional[list[float]] = None  # N m, motor side, (n,)
    torque_rate_limits: typing.Optional[list[float]] = None  # N m/s, link side, (n,)
    jerk_limits: typing.Optional[list[float]] = None  # rad/s^3, (n,): |q'''| <= jerk
    # --- how to plan
    options: PlanOptions = dataclasses.field(default_factory=PlanOptions)
    toppra_check: bool = True  # cross-check with Drake's Toppra (the CLI's plan command)

    def validate(self) -> None:
        """Check what the YAML loader cannot (values, not types); names the field."""
        self.options.validate()
        if self.acceleration_ramp is not None:
            self.acceleration_ramp.validate()
        if self.end_slopes not in ("", "zero"):
            raise ValueError(f"end_slopes must be '' or 'zero', got {self.end_slopes!r}")
        if self.interpolation not in ("cubic", "pchip"):
            raise ValueError(f"interpolation must be 'cubic' or 'pchip', got "
                             f"{self.interpolation!r}")
        if self.ik_samples < 4:  # CartesianPath.to_joint_path's num_samples
            raise ValueError(f"ik_samples must be >= 4, got {self.ik_samples}")
        model = self.robot.model if isinstance(self.robot, RobotSpec) else self.robot
        if not isinstance(model, str):  # pydrake's loader reads a bare number as RobotSpec(model=5)
            raise ValueError(f"robot must be a bundled model's name, a model file or a RobotSpec "
                             f"mapping, got {model!r}")
        if self.waypoints and self.path_file:
            raise ValueError("give either waypoints or path_file, not both")
        if self.duration is not None:
            seconds(self.duration, "duration")

    def plan_keywords(self) -> dict:
        """Keyword arguments for :func:`drake_topt.plan` (limits, boundary speeds, options)."""
        kw = {name: getattr(self, name) for name in _LIMIT_FIELDS}
        for name in array_keywords():
            if isinstance(kw[name], list):
                kw[name] = np.asarray(kw[name], float)
        return {**kw, "s_dot_start": self.s_dot_start, "s_dot_end": self.s_dot_end,
                "duration": self.duration,
                "options": dataclasses.replace(self.options)}

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


#: The limit fields: ``plan()``'s limit keywords (from the registry,
#: :data:`drake_topt.constraints.keywords.KEYWORD_FAMILIES`; tests/constraints/test_registry.py checks that
#: :class:`PlanProblem` has each, with its default, and that :data:`EXAMPLE` sets each).
_LIMIT_FIELDS = tuple(LIMIT_KEYWORDS)

#: A problem file that sets every field (``drake-topt plan --print-example``); it loads as is.
EXAMPLE = """\
# drake-topt problem file (Drake YAML). Units: rad, s, N m, link side unless noted.
robot: m16ib                  # bundled model (m16ib, puma560), a model file path, or a mapping:
                              # {model: arm.urdf, package_map: {pkg: dir}, torque_limits: [...], ...}
waypoints:                    # joint waypoints, rad (K x n); omit for the bundled Cartesian path
  - [-0.6, 0.1, -0.2, 0.3, -0.7, 0.2]
  - [0.2, 0.4, 0.0, 0.5, -0.9, 0.8]
  - [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]
path_file: ""                 # or: a CSV of joint waypoints (rad), one row per waypoint
end_slopes: ""                # "" (not-a-knot spline) or "zero" (the path rests at its ends)
interpolation: cubic          # cubic (C2 spline) or pchip (C1, no overshoot between waypoints)
ik_samples: 300               # IK samples of the bundled Cartesian path (without waypoints)
s_dot_start: 0.0              # path speed at s = 0, 1/s (0: start at rest)
s_dot_end: 0.0                # path speed at s = 1, 1/s
duration: null                # s: the motion takes exactly this long, minimizing options.objective
                              # (jerk or torque_reserve); null: the time-optimal plan
torque_lower: null            # N m per joint, link side; null: the robot's effort limits
torque_upper: null            # N m per joint, link side; null: the robot's effort limits
velocity_limits: model        # rad/s per joint, "model" (the URDF's) or null (off)
acceleration_limits: [60.0, 60.0, 60.0, 30.0, 30.0, 30.0]   # rad/s^2 per joint, or null
acceleration_ramp: !LinearRamp {s_lo: 0.02, s_hi: 0.98}     # or !PowerRamp {..., exponent: 0.333}, or null
jerk_weight: 0.02             # lambda of the total-jerk penalty, s (needs acceleration_limits)
cartesian_speed_limit: 2.0    # m/s of cartesian_frame's origin, or null
cartesian_frame: tool0        # frame name, or null (the robot's tool frame)
motor_torque_limits: null     # N m per joint, motor side, or null
torque_rate_limits: null      # N m/s per joint, link side, or null
jerk_limits: null             # rad/s^3 per joint (|q'''| <= it, the whole motion long), or null
options:
  num_points: 1200            # grid size N
  midpoint_rows: true         # limits also at segment midpoints (and near rest)
  inner_rows: auto            # and at k/m of each segment: m = 2, 4, 8 or auto (4 up to 600 segments)
  row_margin: auto            # torque rows narrowed by this fraction of each band, or auto
                              # (2e-3 at N = 100, like 1/N^2; 0 above 600 segments)
  friction: true              # viscous and Coulomb friction in the plan (false: rigid body)
  objective: segment          # time-optimal: segment (or time) or paper (the paper's (9));
                              # with duration: jerk (total jerk) or torque_reserve
  alpha: 0.01                 # the paper's end-point offset (objective paper only)
  s_ddot_regularization: 0.0001   # s^5, smooths s'' (0: the pure objective)
  solver: clarabel            # clarabel or scs
  fallback: false             # after Clarabel failed twice (fast, careful), also try SCS
  max_rounds: 8               # most solves for families that linearize (torque rate)
  row_screening: auto         # solve with the rows that can bind, re-add violated ones (exact):
                              # true, false or auto (time-optimal and jerk-penalty plans)
  verify_samples: 4           # dense verification samples per segment
  control_period: 0.001       # s; the verification also samples at the controller's rate
  verify_tolerance: 0.001     # relative excess over a limit that still passes
  repair: true                # repair a failed verification (false: the paper's single solve)
  relaxation_gap_tolerance: 1.0e-6  # relative gap (sqrt(b) - c) / sqrt(b) that is repaired
  repair_improvement: 1.0e-4  # relaxation rounds stop below this relative gain in t_f
  max_repair_rounds: 12       # most solves after the first
  local_repair: tighten       # between grid points: tighten the bands there, or refine the grid
toppra_check: true            # cross-check with Drake's Toppra
"""


def load_yaml_file(schema, path, *, what: str = "problem file"):
    """``yaml_load_typed(schema=schema, filename=path)`` with one-line ``ValueError`` s naming
    ``what`` and the file: a missing file, malformed YAML (with its line), a key given twice
    (with its two lines), an unknown field or a field of the wrong type (naming the field)."""
    import yaml
    from pydrake.common.yaml import yaml_load_typed

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} not found: {path}")
    try:
        check_unique_keys(path.read_text())
        return yaml_load_typed(schema=schema, filename=str(path))
    except DuplicateKeyError as e:
        raise ValueError(f"{what} {path}: {e}") from None
    except yaml.YAMLError as e:
        raise ValueError(f"{what} {path}: {yaml_error_text(e)}") from None
    except (RuntimeError, ValueError, TypeError, AssertionError) as e:
        # pydrake's loader fails an assertion (its message: the value) on a value of the wrong
        # form for a field that takes one of several types (e.g. a list for a mapping).
        text = str(e).splitlines()[0] if str(e) else type(e).__name__
        if isinstance(e, AssertionError):
            text = f"a field has a value of the wrong type or form: {text}"
        hint = ""
        if schema is PlanProblem:
            top = _top_level_keys(path)
            for name in PlanOptions.field_names():
                if name in top and name not in PlanProblem.__dataclass_fields__:
                    hint = f" (plan options such as {name!r} go under 'options:')"
                    break
        raise ValueError(f"{what} {path}: {text}{hint}") from None


def _top_level_keys(path) -> set:
    """The keys of a YAML file's top-level mapping (empty if it is not one)."""
    import yaml

    class _Loader(yaml.SafeLoader):
        """Reads Drake's tagged values (``!LinearRamp``, ...) as plain data."""

    _Loader.add_multi_constructor("!", lambda loader, tag, node: None)
    try:
        data = yaml.load(Path(path).read_text(), Loader=_Loader)  # noqa: S506 (a SafeLoader)
    except (OSError, yaml.YAMLError):
        return set()
    return set(data) if isinstance(data, dict) else set()


def load_problem(path=None) -> PlanProblem:
    """Load a problem file; ``None`` gives the bundled default.

    Raises:
        ValueError: a missing file, malformed YAML (with its line), an unknown field, a field of
            the wrong type or value (naming the field), each with the file's name.
    """
    if path is None:
        return PlanProblem()
    path = Path(path)
    problem = load_yaml_file(PlanProblem, path)
    try:
        problem.validate()
    except ValueError as e:
        raise ValueError(f"problem file {path}: {e}") from None
    resolve_relative_paths(problem, path.parent)
    return problem


def resolve_relative_paths(problem: PlanProblem, folder, *, check_robot: bool = False) -> None:
    """Take a problem's relative path file and robot model file relative to ``folder`` (the
    problem file's); with ``check_robot``, a robot model file that does not exist is an error."""
    from drake_topt.robot import BUNDLED_MODELS, resolve_model

    folder = Path(folder)
    if problem.path_file and not Path(problem.path_file).is_absolute():
        problem.path_file = str(folder / problem.path_file)
    if isinstance(problem.robot, RobotSpec):
        if not problem.robot.base_dir:
            problem.robot.base_dir = str(folder.resolve())
        model, base_dir = problem.robot.model, problem.robot.base_dir
    else:
        if problem.robot not in BUNDLED_MODELS and not Path(problem.robot).is_absolute():
            problem.robot = str(folder / problem.robot)
        model, base_dir = problem.robot, None
    if check_robot:
        resolve_model(model, base_dir)  # raises for neither a bundled name nor a file


def robot_label(robot) -> str:
    """The name a problem's robot goes by in messages (its model for a RobotSpec)."""
    return robot.model if isinstance(robot, RobotSpec) else str(robot)


def load_robot(robot):
    """A problem's robot: a bundled name, a model file (URDF, SDFormat, MJCF, xacro, directives)
    or a :class:`~drake_topt.robot_spec.RobotSpec` (:func:`drake_topt.robot.load_robot`); an
    unknown name gets an error listing the bundled ones."""
    from drake_topt.robot import load_robot as load

    return load(robot)


def load_path(problem: PlanProblem, robot=None):
    """The joint path of a problem: its waypoints or path file, else (with ``robot``, a bundled
    model's :class:`~drake_topt.robot.Robot`) the bundled Cartesian path through IK.

    Returns:
        (path, ik_report): ``ik_report`` is None unless the bundled Cartesian path was used.
    """
    from drake_topt.cartesian_path import CartesianPath
    from drake_topt.path import JointPath
    from drake_topt.robot import BUNDLED_MODELS

    end_slopes = problem.end_slopes or None
    interpolation = problem.interpolation
    if problem.waypoints and problem.path_file:
        raise ValueError("give either waypoints or path_file, not both")
    if problem.path_file:
        if not Path(problem.path_file).is_file():
            raise ValueError(f"path file not found: {problem.path_file}")
        try:
            Q = np.loadtxt(problem.path_file, delimiter=",", ndmin=2)
        except ValueError as e:
            raise ValueError(f"path file {problem.path_file}: not a CSV of numbers (one row of "
                             f"joint positions, rad, per waypoint): {e}") from None
        return JointPath.from_waypoints(Q, end_slopes=end_slopes,
                                        interpolation=interpolation), None
    if problem.waypoints:
        return JointPath.from_waypoints(np.asarray(problem.waypoints, float),
                                        end_slopes=end_slopes,
                                        interpolation=interpolation), None
    name = robot_label(problem.robot)
    robot = load_robot(problem.robot) if robot is None else robot
    if uses_default_postures(problem):
        return JointPath.from_waypoints(default_postures(robot), end_slopes=end_slopes,
                                        interpolation=interpolation), None
    cartesian, q_seed = CartesianPath.default_for(name)
    return cartesian.to_joint_path(robot, q_seed=q_seed, num_samples=problem.ik_samples)


#: Postures of the default path of a model file: offsets from the middle of each joint's range,
#: in quarters of its half-range (joint i alternates its sign, so neighbouring joints move apart).
DEFAULT_POSTURES = (0.0, 0.5, -0.5, 0.25)


def default_postures(robot) -> np.ndarray:
    """The waypoints (rad, ``(4, n)``) of the default path for a robot without a path: 4 postures
    inside the middle half of each joint's range (``[-pi, pi]`` for a joint without limits)."""
    lower = np.where(np.isfinite(robot.position_lower), robot.position_lower, -np.pi)
    upper = np.where(np.isfinite(robot.position_upper), robot.position_upper, np.pi)
    mid, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    sign = np.where(np.arange(robot.num_joints) % 2 == 0, 1.0, -1.0)
    return mid + 0.5 * half * sign * np.asarray(DEFAULT_POSTURES)[:, None]


def uses_default_postures(problem: PlanProblem) -> bool:
    """The problem has no path and its robot is a model file (no bundled Cartesian path)."""
    from drake_topt.robot import BUNDLED_MODELS

    return (not problem.waypoints and not problem.path_file
            and robot_label(problem.robot) not in BUNDLED_MODELS)


def load_robot_and_path(problem: PlanProblem):
    """The robot and the joint path of a problem.

    Returns:
        (robot, path, ik_report): ``ik_report`` is None unless the bundled Cartesian path was used.
    """
    robot = load_robot(problem.robot)
    path, report = load_path(problem, robot)
    return robot, path, report
