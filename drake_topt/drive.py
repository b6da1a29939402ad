"""Drive parameters of the flexible-joint simulator: joint springs, motors and the gains of (12).

A :class:`DriveParameters` is loaded from YAML (``models/<name>/drive.yaml`` for the bundled
robots) with Drake's ``yaml_load_typed``; every field is a list with one entry per joint, in the
robot's joint order::

    stiffness:     [...]   # K, N m/rad, link side
    damping:       [...]   # D, N m s/rad, link side
    motor_inertia: [...]   # J_m, kg m^2, motor side
    motor_viscous: [...]   # b_m, N m s/rad, motor side
    kp:            [...]   # N m/rad, motor side
    kd:            [...]   # N m s/rad, motor side
    ki:            [...]   # N m/(rad s), motor side
    servo_rate:    1000.0  # Hz, rate of the digital servo loop (optional, default 1 kHz)
"""

# (no "from __future__ import annotations": yaml_load_typed needs the real field types)

import dataclasses
from pathlib import Path

import numpy as np

__all__ = ["DriveParameters", "ResolvedDrive", "load_drive_parameters", "bundled_drive_path"]


@dataclasses.dataclass
class DriveParameters:
    """Per-joint drive and controller parameters (lists of length n, the robot's joint order).

    ``motor_inertia`` must equal the robot's ``rotor_inertia`` (the planner's model (1) reflects
    exactly that inertia, ``J_m r^2``, into ``M``), or be left empty to take the robot's value. A
    deliberately different motor inertia (a model-mismatch study) needs
    ``allow_inertia_mismatch: true``.

    ``motor_viscous`` is a motor-side loss *in addition to* the link-side viscous friction ``Dv`` of
    model (1) (which the simulated plant carries as joint damping); the planner does not know it,
    so the feedback must absorb it. Leave it at zero for a simulation that matches model (1).
    """

    stiffness: list[float] = dataclasses.field(default_factory=list)
    """K, joint stiffness, N m/rad, link side (> 0)."""
    damping: list[float] = dataclasses.field(default_factory=list)
    """D, joint damping (parallel to the spring), N m s/rad, link side (>= 0)."""
    motor_inertia: list[float] = dataclasses.field(default_factory=list)
    """J_m, rotor inertia, kg m^2, motor side (> 0); empty = the robot's rotor_inertia."""
    motor_viscous: list[float] = dataclasses.field(default_factory=list)
    """b_m, motor viscous friction, N m s/rad, motor side (>= 0); empty = zeros."""
    kp: list[float] = dataclasses.field(default_factory=list)
    """K_P of (12), N m/rad, motor side (finite)."""
    kd: list[float] = dataclasses.field(default_factory=list)
    """K_V of (12), N m s/rad, motor side (finite)."""
    ki: list[float] = dataclasses.field(default_factory=list)
    """K_I of (12), N m/(rad s), motor side (finite)."""
    allow_inertia_mismatch: bool = False
    """Accept a motor_inertia different from the robot's rotor_inertia."""
    servo_rate: float = 1000.0
    """Rate of the digital servo loop (PID + feedforward, zero-order hold), Hz (> 0)."""

    @classmethod
    def bundled(cls, name: str = "m16ib") -> "DriveParameters":
        """The drive of a bundled robot, ``models/<name>/drive.yaml``."""
        return load_drive_parameters(bundled_drive_path(name))

    def resolved(self, robot) -> "ResolvedDrive":
        """Validate against ``robot`` and return the parameters as float arrays of shape (n,).

        Raises:
            ValueError: naming the field and the joint, when a list has the wrong length, a value
                is not finite, a stiffness or inertia is not positive, a damping or friction is
                negative, or the motor inertia disagrees with the robot's rotor inertia.
        """
        n = robot.num_joints
        names = robot.joint_names

        def arr(field, *, default=None, positive=False, nonnegative=False):
            value = getattr(self, field)
            if len(value) == 0 and default is not None:
                return np.array(default, dtype=float)
            a = np.asarray(value, dtype=float).reshape(-1)
            if a.shape != (n,):
                raise ValueError(f"drive parameter {field!r} must have {n} entries (one per joint "
                                 f"{list(names)}), got {len(value)}")
            for i in range(n):
                if not np.isfinite(a[i]):
                    raise ValueError(f"drive parameter {field!r}, joint {names[i]!r}: must be "
                                     f"finite, got {a[i]}")
                if positive and a[i] <= 0:
                    raise ValueError(f"drive parameter {field!r}, joint {names[i]!r}: must be "
                                     f"> 0, got {a[i]}")
                if nonnegative and a[i] < 0:
                    raise ValueError(f"drive parameter {field!r}, joint {names[i]!r}: must be "
                                     f">= 0, got {a[i]}")
            return a

        rotor = np.asarray(robot.rotor_inertia, dtype=float)
        motor_inertia = arr("motor_inertia", default=rotor if len(self.motor_inertia) == 0 else None,
                            positive=True)
        for i in range(n):
            if not motor_inertia[i] > 0:
                raise ValueError(f"drive parameter 'motor_inertia', joint {names[i]!r}: must be "
                                 f"> 0, got {motor_inertia[i]} (the robot has no rotor inertia "
                                 "there; give motor_inertia explicitly)")
        if not self.allow_inertia_mismatch:
            for i in range(n):
                if not np.isclose(motor_inertia[i], rotor[i], rtol=1e-9, atol=0.0):
                    raise ValueError(
                        f"drive parameter 'motor_inertia', joint {names[i]!r}: {motor_inertia[i]} "
                        f"kg m^2 differs from the robot's rotor_inertia {rotor[i]} kg m^2 that the "
                        "planner reflects into M; set allow_inertia_mismatch to simulate a "
                        "mismatched model on purpose")
        if not (np.isfinite(self.servo_rate) and self.servo_rate > 0):
            raise ValueError(f"drive parameter 'servo_rate' must be finite and > 0 Hz, got "
                             f"{self.servo_rate}")
        gear = np.asarray(robot.gear_ratio, dtype=float)
        for i in range(n):
            if not gear[i] > 0:
                raise ValueError(f"joint {names[i]!r}: the flexible-joint drive needs a gear "
                                 f"ratio > 0, the robot has {gear[i]}")
        return ResolvedDrive(
            stiffness=arr("stiffness", positive=True),
            damping=arr("damping", nonnegative=True),
            motor_inertia=motor_inertia,
            motor_viscous=arr("motor_viscous", default=np.zeros(n), nonnegative=True),
            kp=arr("kp"), kd=arr("kd"), ki=arr("ki"),
            gear_ratio=gear,
            servo_rate=float(self.servo_rate),
        )


@dataclasses.dataclass(frozen=True, eq=False)
class ResolvedDrive:
    """Validated drive parameters as float arrays of shape (n,) (``servo_rate``: Hz, a float);
    units as in DriveParameters."""

    stiffness: np.ndarray
    damping: np.ndarray
    motor_inertia: np.ndarray
    motor_viscous: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray
    gear_ratio: np.ndarray
    servo_rate: float = 1000.0


def bundled_drive_path(name: str) -> Path:
    """Path of a bundled robot's ``drive.yaml`` (next to its URDF)."""
    from drake_topt.robot import bundled_model_path

    return bundled_model_path(name).parent / "drive.yaml"


def load_drive_parameters(path) -> DriveParameters:
    """Load a :class:`DriveParameters` from a YAML file (Drake's ``yaml_load_typed``).

    Raises:
        ValueError: the file is missing, or has unknown fields or values of the wrong type.
    """
    from pydrake.common.yaml import yaml_load_typed

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"drive parameter file not found: {path}")
    try:
        return yaml_load_typed(schema=DriveParameters, filename=str(path))
    except (RuntimeError, AssertionError, TypeError, ValueError) as e:
        # pydrake reports unknown fields as RuntimeError and wrongly shaped values as
        # AssertionError / TypeError.
        raise ValueError(f"malformed drive parameter file {path}: {type(e).__name__}: {e}") from None
