"""``RobotSpec``: a robot as data (YAML, pickle), for problem files, the CLI and batch workers.

Loadable with Drake's ``yaml_load_typed``::

    robot:
      model: my_arm_description/urdf/my_arm.urdf   # or a bundled name: m16ib, puma560
      package_map: {my_arm_description: /opt/ws/src/my_arm_description}
      torque_limits: [150, 150, 80, 30, 30, 20]    # N m, link side, joint order
      base_xyz: [0.0, 0.0, 0.8]                    # m
      base_rpy_deg: [0.0, 0.0, 90.0]               # deg

A ``RobotSpec`` holds only plain data (strings, lists, dicts), so it pickles in a few bytes and
can be shipped to Dask workers, which call :meth:`RobotSpec.build` to make their own
:class:`~drake_topt.robot.Robot` (:func:`drake_topt.batch.cached_robot` builds each spec once per
process). Empty lists mean "as in the model file". The overrides are those of
:meth:`~drake_topt.robot.Robot.from_file` (:data:`drake_topt.robot.OVERRIDES`), under the same
names: one vocabulary for Python, problem files, task files and workers.
"""

# (no "from __future__ import annotations": yaml_load_typed needs the real field types)

import dataclasses
from pathlib import Path

from drake_topt.robot._bundled import resolve_model
from drake_topt.robot._robot import OVERRIDES, Robot

__all__ = ["RobotSpec", "robot_spec"]


def _plain(value, what: str):
    """A per-joint override as plain data (a list of floats, or a dict name -> float), so the
    spec pickles small and hashes stably; numpy arrays and tuples become lists."""
    import numpy as np

    if isinstance(value, dict):
        return {str(k): float(v) if isinstance(v, (int, float, np.number)) else v
                for k, v in value.items()}
    if isinstance(value, (str, bytes)):
        raise ValueError(f"RobotSpec.{what} must be numbers (one per joint) or a dict by joint "
                         f"name, got {value!r}")
    arr = np.asarray(value, dtype=object)
    if arr.ndim == 0:
        return [value]
    return [float(v) if isinstance(v, (int, float, np.number)) and not isinstance(v, bool) else v
            for v in arr.ravel().tolist()]


@dataclasses.dataclass
class RobotSpec:
    """A robot to load: model file or bundled name, packages and overrides."""

    model: str = "m16ib"
    """Bundled model name (``m16ib``, ``puma560``), model file path (.urdf, .sdf, .xml MJCF,
    .xacro, .dmd.yaml), or URDF text (starting with ``<``: the model travels with the spec, for
    workers that do not see your files). A relative path is taken relative to ``base_dir`` (the
    problem file's folder when loaded by :meth:`from_yaml`), else the working directory."""
    package_map: dict[str, str] = dataclasses.field(default_factory=dict)
    """Package name -> folder, for ``package://`` URIs and xacro ``$(find)``; relative folders
    are taken like ``model``."""
    xacro_args: dict[str, str] = dataclasses.field(default_factory=dict)
    """xacro arguments (``name:=value``), for ``.xacro`` models."""
    name: str = ""
    """Robot name; empty = the model's."""
    tool_frame: str = ""
    """Frame for Cartesian quantities; empty = ``tool0`` or the last link."""
    base_xyz: list[float] = dataclasses.field(default_factory=list)
    """Position of the root link in the world, m; empty = origin."""
    base_rpy_deg: list[float] = dataclasses.field(default_factory=list)
    """Roll, pitch, yaw of the root link in the world (Drake RollPitchYaw), deg; empty = 0."""
    torque_limits: list[float] = dataclasses.field(default_factory=list)
    """Symmetric torque limits, N m, link side, one per joint; empty = file."""
    velocity_limits: list[float] = dataclasses.field(default_factory=list)
    """Symmetric joint speed limits, rad/s; empty = file."""
    viscous: list[float] = dataclasses.field(default_factory=list)
    """Viscous friction Dv, N m s/rad, link side; empty = file (joint damping)."""
    coulomb: list[float] = dataclasses.field(default_factory=list)
    """Coulomb friction Fc, N m, link side; empty = file."""
    gear_ratio: list[float] = dataclasses.field(default_factory=list)
    """Gear ratio r (motor angle per link angle); empty = file (1 where none)."""
    rotor_inertia: list[float] = dataclasses.field(default_factory=list)
    """Rotor inertia J_m, kg m^2, motor side; empty = file (0 where none)."""
    allow_massless: bool = False
    """Accept moving links without mass (velocity/acceleration-limited plans)."""
    joints: list[str] = dataclasses.field(default_factory=list)
    """The joints to plan, by name, in the model's order; the others are locked. Empty = the
    default choice (every joint but an end effector's; see ``Robot.from_file``)."""
    locked_joints: dict[str, float] = dataclasses.field(default_factory=dict)
    """Joints to lock and where, rad (m for prismatic joints)."""
    base_dir: str = ""
    """Folder that relative ``model`` and ``package_map`` paths are relative to; empty = the
    working directory."""

    def __post_init__(self):
        if isinstance(self.model, Path):
            self.model = str(self.model)
        if not isinstance(self.joints, list):
            self.joints = [str(n) for n in self.joints]
        if self.locked_joints:
            self.locked_joints = {str(k): (None if v is None else float(v))
                                  for k, v in dict(self.locked_joints).items()}
        if isinstance(self.model, str) and not self.model.strip():
            raise ValueError(f"RobotSpec.model must be a bundled name, a model file path or URDF "
                             f"text, got {self.model!r}")
        for key in OVERRIDES:
            value = getattr(self, key)
            if value is None:
                setattr(self, key, [])
            elif not (isinstance(value, list) and all(type(v) is float for v in value)):
                setattr(self, key, _plain(value, key))

    @classmethod
    def from_yaml(cls, filename, *, child_name: str | None = None) -> "RobotSpec":
        """Load from a YAML file (the whole file, or its ``child_name`` entry); relative paths
        are relative to the file's folder.

        Raises:
            ValueError: missing file, unknown fields or values of the wrong type.
        """
        from pydrake.common.yaml import yaml_load_typed

        path = Path(filename)
        if not path.is_file():
            raise ValueError(f"robot spec file not found: {path}")
        try:
            spec = yaml_load_typed(schema=cls, filename=str(path), child_name=child_name)
        except (RuntimeError, AssertionError, TypeError, ValueError) as e:
            raise ValueError(f"malformed robot spec {path}: {type(e).__name__}: {e}") from None
        if not spec.base_dir:
            spec.base_dir = str(path.resolve().parent)
        return spec

    @property
    def key(self) -> str:
        """A digest of every field: the cache key of batch workers (same spec, same robot)."""
        import hashlib
        import json

        return hashlib.sha256(json.dumps(dataclasses.asdict(self), sort_keys=True).encode()
                              ).hexdigest()

    def __hash__(self):
        return hash(self.key)

    def _path(self, value: str) -> Path:
        path = Path(value).expanduser()
        if not path.is_absolute() and self.base_dir:
            path = Path(self.base_dir) / path
        return path

    def build(self, **overrides):
        """Load the robot (:func:`drake_topt.robot.load_robot`); keywords replace fields.

        Raises:
            ValueError: as :meth:`drake_topt.robot.Robot.from_file`, or a malformed base pose.
        """
        spec = dataclasses.replace(self, **{k: v for k, v in overrides.items()
                                            if k in {f.name for f in dataclasses.fields(self)}})
        extra = {k: v for k, v in overrides.items()
                 if k not in {f.name for f in dataclasses.fields(self)}}
        kwargs = {key: getattr(spec, key) for key in OVERRIDES if len(getattr(spec, key))}
        if spec.name:
            kwargs["name"] = spec.name
        if spec.tool_frame:
            kwargs["tool_frame"] = spec.tool_frame
        if spec.allow_massless:
            kwargs["allow_massless"] = True
        if spec.joints:
            kwargs["joints"] = list(spec.joints)
        if spec.locked_joints:
            kwargs["locked_joints"] = dict(spec.locked_joints)
        base = spec._base()
        if base is not None:
            kwargs["base"] = base
        kwargs.update(extra)
        package_map = {name: str(spec._path(folder)) for name, folder in spec.package_map.items()}
        if spec.model.lstrip().startswith("<"):  # URDF text
            if spec.xacro_args:
                raise ValueError("RobotSpec.xacro_args given with URDF text: xacro arguments "
                                 "apply to .xacro files only")
            return Robot.from_urdf(spec.model, package_map=package_map or None, **kwargs)
        path = resolve_model(spec.model, spec.base_dir)
        return Robot.from_file(path, package_map=package_map or None,
                               xacro_args=dict(spec.xacro_args) or None, **kwargs)

    def __repr__(self):
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                  if getattr(self, f.name) != f.default and f.name != "model"
                  and (f.default_factory is dataclasses.MISSING
                       or getattr(self, f.name) != f.default_factory())}
        model = (self.model if len(self.model) < 80 or not self.model.lstrip().startswith("<")
                 else f"<URDF text, {len(self.model)} chars>")
        rest = "".join(f", {k}={v!r}" for k, v in fields.items())
        return f"RobotSpec({model!r}{rest})"

    def _base(self):
        import numpy as np
        from pydrake.math import RigidTransform, RollPitchYaw

        if not self.base_xyz and not self.base_rpy_deg:
            return None
        xyz = list(self.base_xyz) or [0.0, 0.0, 0.0]
        rpy = list(self.base_rpy_deg) or [0.0, 0.0, 0.0]
        for what, value in (("base_xyz", xyz), ("base_rpy_deg", rpy)):
            if len(value) != 3 or not np.all(np.isfinite(value)):
                raise ValueError(f"{what} must be three finite numbers, got {value}")
        return RigidTransform(RollPitchYaw(np.radians(rpy)), np.asarray(xyz, dtype=float))


def robot_spec(robot) -> RobotSpec:
    """A :class:`RobotSpec` for a problem's robot field: a bundled name or model file path
    (``str``), or a spec (returned as it is)."""
    if isinstance(robot, RobotSpec):
        return robot
    if isinstance(robot, (str, Path)) and str(robot).strip():
        return RobotSpec(model=str(robot))
    raise ValueError(f"robot must be a bundled name, a model file or a RobotSpec, got {robot!r}")
