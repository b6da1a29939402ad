"""Robot models: a finalized Drake ``MultibodyPlant`` plus the per-joint data the planner needs.

Drake's URDF parser reads joint damping (viscous friction), effort limits, rotor inertia and gear
ratio, but ignores ``<dynamics friction>`` (Coulomb friction); :class:`Robot` reads that attribute
itself, so the complete model (1) of the paper is available:

    M(q) q'' + C(q, q') q' + g(q) + Dv q' + Fc sgn(q') = tau                     (1)

All torques, friction coefficients and limits are **link side** (after the gearbox), in N m,
N m s/rad and rad, rad/s. ``M`` includes the reflected rotor inertia ``J_m r^2`` when the URDF
gives ``<drake:rotor_inertia>`` and ``<drake:gear_ratio>``.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

__all__ = ["Robot", "bundled_model_path", "BUNDLED_MODELS"]

#: Bundled robot models: name -> URDF path relative to the models directory.
BUNDLED_MODELS = {"m16ib": "m16ib/m16ib.urdf", "puma560": "puma560/puma560.urdf"}


def _models_dir() -> Path:
    here = Path(__file__).resolve().parent
    for candidate in (here.parent / "models", here / "_models"):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"the bundled models directory was not found next to {here}")


def bundled_model_path(name: str) -> Path:
    """Path of a bundled model's URDF (``"m16ib"`` or ``"puma560"``)."""
    if name not in BUNDLED_MODELS:
        raise ValueError(f"unknown bundled robot {name!r}; choose one of {sorted(BUNDLED_MODELS)}")
    return _models_dir() / BUNDLED_MODELS[name]


def _ignore_friction_warning(record) -> bool:
    return "'friction' attribute" not in record.getMessage()


def _looks_like_xml(text: str) -> bool:
    return text.lstrip().startswith("<")


@dataclasses.dataclass(frozen=True, eq=False)
class Robot:
    """A manipulator with the complete dynamic model (1).

    Build one with :meth:`from_urdf` or :meth:`bundled`. Arrays have shape ``(n,)`` in the plant's
    velocity order (which is the order of :attr:`joint_names`).

    Attributes:
        name: model name.
        plant: finalized continuous-time ``MultibodyPlant`` (link side, reflected rotor inertia
            included in ``M``), with no SceneGraph. Use :meth:`make_plant` for a fresh plant in a
            diagram.
        joint_names: names of the actuated joints, in velocity order.
        viscous: ``Dv``, viscous friction, N m s/rad, link side (URDF ``<dynamics damping>``).
        coulomb: ``Fc``, Coulomb friction, N m, link side (URDF ``<dynamics friction>``).
        torque_lower, torque_upper: actuator torque limits, N m, link side (URDF ``effort``).
        velocity_lower, velocity_upper: joint speed limits, rad/s (URDF ``velocity``).
        position_lower, position_upper: joint position limits, rad.
        gear_ratio: ``r``, motor angle per link angle (theta = r q); ones where the URDF has none.
        rotor_inertia: ``J_m``, kg m^2, motor side; zeros where the URDF has none.
        tool_frame: name of the frame used for Cartesian quantities (``tool0`` if present).
        urdf_text: the URDF the plant was parsed from (for building more plants).
    """

    name: str
    plant: object
    joint_names: tuple[str, ...]
    viscous: np.ndarray
    coulomb: np.ndarray
    torque_lower: np.ndarray
    torque_upper: np.ndarray
    velocity_lower: np.ndarray
    velocity_upper: np.ndarray
    position_lower: np.ndarray
    position_upper: np.ndarray
    gear_ratio: np.ndarray
    rotor_inertia: np.ndarray
    tool_frame: str
    urdf_text: str
    source: str = ""

    # ------------------------------------------------------------------ construction
    @classmethod
    def bundled(cls, name: str = "m16ib") -> "Robot":
        """One of the bundled models (``"m16ib"``, ``"puma560"``)."""
        return cls.from_urdf(bundled_model_path(name))

    @classmethod
    def from_urdf(cls, path_or_text, *, tool_frame: str | None = None) -> "Robot":
        """Load a URDF, given as a file path or as the XML text itself.

        Raises:
            ValueError: the file is missing or malformed, the robot has no actuators, a joint is not
                actuated or not a single-dof joint, or an actuator has no finite effort limit.
        """
        text, source = cls._read_urdf(path_or_text)
        try:
            root = ET.fromstring(text)
        except ET.ParseError as e:
            raise ValueError(f"malformed URDF ({source}): {e}") from None
        if root.tag != "robot":
            raise ValueError(f"malformed URDF ({source}): root element is <{root.tag}>, not <robot>")
        coulomb_by_joint = {}
        for joint in root.findall("joint"):
            dyn = joint.find("dynamics")
            value = 0.0
            if dyn is not None and dyn.get("friction") is not None:
                try:
                    value = float(dyn.get("friction"))
                except ValueError:
                    raise ValueError(f"joint {joint.get('name')!r}: <dynamics friction> is not a number")
            coulomb_by_joint[joint.get("name")] = value

        plant = cls._parse_plant(text, source)
        return cls._from_plant(plant, root.get("name", "robot"), text, source, coulomb_by_joint,
                               tool_frame)

    @staticmethod
    def _read_urdf(path_or_text) -> tuple[str, str]:
        if isinstance(path_or_text, Path) or (isinstance(path_or_text, str)
                                              and not _looks_like_xml(path_or_text)):
            path = Path(path_or_text)
            if not path.is_file():
                raise ValueError(f"URDF file not found: {path}")
            return path.read_text(), str(path)
        if not isinstance(path_or_text, str):
            raise ValueError(f"path_or_text must be a path or URDF text, got {type(path_or_text).__name__}")
        return path_or_text, "<URDF text>"

    @staticmethod
    def _parse_plant(text: str, source: str, *, plant=None):
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant

        own = plant is None
        if own:
            plant = MultibodyPlant(time_step=0.0)
        parser = Parser(plant)
        parser.SetAutoRenaming(True)
        # Drake warns once per joint that it ignores <dynamics friction>; we carry Coulomb
        # friction ourselves, so that one warning is dropped (all others pass).
        import logging

        drake_logger = logging.getLogger("drake")
        drake_logger.addFilter(_ignore_friction_warning)
        try:
            parser.AddModelsFromString(text, "urdf")
        except RuntimeError as e:
            raise ValueError(f"malformed URDF ({source}): {e}") from None
        finally:
            drake_logger.removeFilter(_ignore_friction_warning)
        if own:
            plant.Finalize()
        return plant

    @classmethod
    def _from_plant(cls, plant, name, text, source, coulomb_by_joint, tool_frame):
        n = plant.num_velocities()
        if plant.num_positions() != n:
            raise ValueError(f"robot {name!r}: only joints with q' = v are supported "
                             f"(num_positions {plant.num_positions()} != num_velocities {n})")
        actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices()]
        if not actuators:
            raise ValueError(f"robot {name!r} has no actuators: give every joint a URDF "
                             "<transmission> with an <actuator>, and an effort limit")
        if n == 0:
            raise ValueError(f"robot {name!r} has no moving joints")
        by_index = {}
        for act in actuators:
            joint = act.joint()
            if joint.num_velocities() != 1:
                raise ValueError(f"joint {joint.name()!r}: only single-dof joints are supported")
            limit = act.effort_limit()
            if not (math.isfinite(limit) and limit > 0):
                raise ValueError(f"joint {joint.name()!r}: actuator {act.name()!r} has no finite "
                                 f"positive effort limit (got {limit}); set <limit effort=...>")
            by_index[joint.velocity_start()] = (joint, act)
        missing = [i for i in range(n) if i not in by_index]
        if missing:
            raise ValueError(f"robot {name!r}: the degrees of freedom {missing} have no actuator")

        joints = [by_index[i][0] for i in range(n)]
        acts = [by_index[i][1] for i in range(n)]
        effort = np.array([a.effort_limit() for a in acts])
        gear = np.array([a.default_gear_ratio() for a in acts])
        rotor = np.array([a.default_rotor_inertia() for a in acts])
        names = tuple(j.name() for j in joints)
        frame = tool_frame
        if frame is None:
            frame = ("tool0" if plant.HasFrameNamed("tool0")
                     else joints[-1].child_body().body_frame().name())
        elif not plant.HasFrameNamed(frame):
            raise ValueError(f"robot {name!r} has no frame named {frame!r}")

        def vec(f):
            return np.array([float(f(j)[0]) for j in joints])

        robot = cls(
            name=name,
            plant=plant,
            joint_names=names,
            viscous=np.array([float(j.default_damping()) for j in joints]),
            coulomb=np.array([coulomb_by_joint.get(nm, 0.0) for nm in names]),
            torque_lower=-effort,
            torque_upper=effort,
            velocity_lower=vec(lambda j: j.velocity_lower_limits()),
            velocity_upper=vec(lambda j: j.velocity_upper_limits()),
            position_lower=vec(lambda j: j.position_lower_limits()),
            position_upper=vec(lambda j: j.position_upper_limits()),
            gear_ratio=gear,
            rotor_inertia=rotor,
            tool_frame=frame,
            urdf_text=text,
            source=source,
        )
        for field in ("viscous", "coulomb"):
            values = getattr(robot, field)
            bad = np.flatnonzero(~np.isfinite(values) | (values < 0))
            if bad.size:
                raise ValueError(f"joint {names[bad[0]]!r}: {field} friction must be finite and "
                                 f">= 0, got {values[bad[0]]}")
        for arr in ("viscous", "coulomb", "torque_lower", "torque_upper", "velocity_lower",
                    "velocity_upper", "position_lower", "position_upper", "gear_ratio",
                    "rotor_inertia"):
            getattr(robot, arr).setflags(write=False)
        return robot

    # ------------------------------------------------------------------ properties
    @property
    def num_joints(self) -> int:
        """Number of actuated joints ``n``."""
        return len(self.joint_names)

    @property
    def has_gears(self) -> bool:
        """True when the URDF gives gear ratios (so motor-side torques are meaningful)."""
        return bool(np.any(self.gear_ratio != 1.0))

    @property
    def motor_torque_upper(self) -> np.ndarray:
        """Motor-side torque limits ``R^-1 tau_max``, N m, motor side."""
        return self.torque_upper / np.abs(self.gear_ratio)

    def __repr__(self) -> str:
        return (f"Robot({self.name!r}, {self.num_joints} joints, tool frame {self.tool_frame!r}, "
                f"from {self.source})")

    # ------------------------------------------------------------------ plants
    def make_plant(self, builder=None, *, time_step: float = 0.0,
                   reflected_inertia: bool = True, joint_damping: bool = True):
        """A fresh plant of this robot.

        Args:
            builder: a ``DiagramBuilder``; when given, the plant is added with a ``SceneGraph``
                (``AddMultibodyPlantSceneGraph``) and ``(plant, scene_graph)`` is returned.
            time_step: plant time step, s (0 = continuous).
            reflected_inertia: keep the rotor inertia reflected into ``M``. Set False for a plant
                whose motors are modelled separately (the flexible-joint simulation).
            joint_damping: keep the URDF joint damping (viscous friction) in the plant.

        Returns:
            the finalized plant, or ``(plant, scene_graph)`` when ``builder`` is given.
        """
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant

        if builder is not None:
            plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
        else:
            plant, scene_graph = MultibodyPlant(time_step=time_step), None
        self._parse_plant(self.urdf_text, self.source, plant=plant)
        if not reflected_inertia:
            for i in plant.GetJointActuatorIndices():
                plant.get_joint_actuator(i).set_default_rotor_inertia(0.0)
        if not joint_damping:
            for name in self.joint_names:
                plant.GetJointByName(name).set_default_damping(0.0)
        plant.Finalize()
        return plant if builder is None else (plant, scene_graph)

    def check_joint_vector(self, value, what: str, *, positive: bool = False) -> np.ndarray:
        """Validate a per-joint vector argument; returns it as a float array of shape (n,)."""
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0:
            arr = np.full(self.num_joints, float(arr))
        if arr.shape != (self.num_joints,):
            raise ValueError(f"{what} must have one entry per joint ({self.num_joints}), "
                             f"got shape {arr.shape}")
        bad = np.flatnonzero(~np.isfinite(arr) | ((arr <= 0) if positive else False))
        if bad.size:
            raise ValueError(f"{what}[{bad[0]}] (joint {self.joint_names[bad[0]]!r}) must be "
                             f"{'finite and > 0' if positive else 'finite'}, got {arr[bad[0]]}")
        return arr
