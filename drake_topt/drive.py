"""Drive parameters of the flexible-joint simulator: joint springs, motors and the gains of (12).

A :class:`DriveParameters` is derived from the robot (:meth:`DriveParameters.for_robot`, the
default when no drive is given), or loaded from YAML (``models/<name>/drive.yaml`` for the bundled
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
    def for_robot(cls, robot, *, bandwidth_hz: float = 10.0, resonance_ratio: float = 2.0,
                  deflection_at_limit_deg: float = 1.0, spring_damping_ratio: float = 0.05,
                  integral_ratio: float = 0.2,
                  motor_inertia_fraction: float = 0.1, num_postures: int = 20,
                  seed: int = 0) -> "DriveParameters":
        """Default drive parameters derived from the robot's link inertias (no drive file).

        Per joint i, with ``J_l`` the diagonal of the link-side mass matrix *without* reflected
        rotor inertia, over the home posture (q = 0 clipped into the limits) and
        ``num_postures`` random postures within the position limits (wrapped to +-pi):

        * motor inertia ``J_m``: the robot's ``rotor_inertia`` where it is > 0 (then it matches
          the planner's model exactly); where the robot has none, ``motor_inertia_fraction *
          max J_l / r^2`` (the planner did not know it: ``allow_inertia_mismatch`` is set and
          the feedback absorbs it; load the robot with ``rotor_inertia=`` to avoid that);
        * stiffness, N m/rad, link side: ``K = max(max J_l (2 pi resonance_ratio
          bandwidth_hz)^2, tau_max / deflection_at_limit)``: the lowest locked-motor resonance
          ``sqrt(K / J_l) / 2 pi`` is at least ``resonance_ratio`` times the servo bandwidth, and
          the spring deflects at most ``deflection_at_limit_deg`` at the torque limit (about 1 deg
          for industrial reducers; this bound decides for light wrist links);
        * spring damping ``D = 2 spring_damping_ratio sqrt(K J_l(home))``, N m s/rad, link side;
        * PID on the motor angle (motor side), designed for the rigid drive with the largest
          inertia ``J_d = J_m + max J_l / r^2`` and ``w = 2 pi bandwidth_hz``:
          ``kp = J_d w^2``, ``kd = 2 J_d w`` (damping ratio 1), ``ki = integral_ratio kp w``.
          The rigid closed loop is ``J_d s^3 + kd s^2 + kp s + ki``: for ``integral_ratio`` below
          2 (Routh: kd kp > J_d ki) it is stable, with poles near ``-w`` and ``-integral_ratio w``.
          The spring makes it a two-inertia loop with collocated PID, which stays stable (checked
          over postures in ``tests/robot/test_robot_loading.py``); the resonance is lightly damped, as
          on real arms.

        This is the rule the bundled ``m16ib/drive.yaml`` follows (its README, "Drive data"),
        with one bandwidth for all joints. Estimates, not a model of a real drive train.

        Args:
            robot: a :class:`~drake_topt.robot.Robot` with mass (not ``massless``).
            bandwidth_hz: servo design bandwidth, Hz (> 0).
            resonance_ratio: lowest joint resonance / bandwidth (> 0).
            deflection_at_limit_deg: largest spring deflection at the torque limit, deg (> 0).
            spring_damping_ratio: damping ratio of the joint spring at home (>= 0).
            integral_ratio: ``ki / (kp w)`` (in (0, 2)).
            motor_inertia_fraction: ``J_m r^2 / max J_l`` where the robot has no rotor inertia.
            num_postures, seed: the random postures sampled for ``max J_l``.

        Raises:
            ValueError: a bad argument (named), or a robot whose links have no inertia at some
                joint (``massless``) or that has a non-positive gear ratio.
        """
        for what, value, lo, hi in (("bandwidth_hz", bandwidth_hz, 0.0, np.inf),
                                    ("resonance_ratio", resonance_ratio, 0.0, np.inf),
                                    ("deflection_at_limit_deg", deflection_at_limit_deg, 0.0,
                                     np.inf),
                                    ("integral_ratio", integral_ratio, 0.0, 2.0),
                                    ("motor_inertia_fraction", motor_inertia_fraction, 0.0,
                                     np.inf)):
            if not (np.isfinite(value) and lo < value < hi):
                raise ValueError(f"{what} must be in ({lo}, {hi}), got {value}")
        if not (np.isfinite(spring_damping_ratio) and spring_damping_ratio >= 0):
            raise ValueError(f"spring_damping_ratio must be >= 0, got {spring_damping_ratio}")
        if int(num_postures) != num_postures or num_postures < 0:
            raise ValueError(f"num_postures must be an integer >= 0, got {num_postures}")
        names = robot.joint_names
        if getattr(robot, "massless", False):
            raise ValueError(f"robot {robot.name!r} has no link masses; a flexible-joint drive "
                             "cannot be derived from its inertias")
        r = np.asarray(robot.gear_ratio, dtype=float)
        if np.any(r <= 0):
            i = int(np.flatnonzero(r <= 0)[0])
            raise ValueError(f"joint {names[i]!r}: the flexible-joint drive needs a gear ratio "
                             f"> 0, the robot has {r[i]}")
        rotor = np.asarray(robot.rotor_inertia, dtype=float)
        home, postures = _design_postures(robot, int(num_postures), seed)
        plant = robot.plant
        context = plant.CreateDefaultContext()
        reflected = rotor * r ** 2
        link_inertia = []
        for q in np.vstack([home[None, :], postures]):
            plant.SetPositions(context, q)
            link_inertia.append(np.diag(plant.CalcMassMatrix(context)) - reflected)
        link_inertia = np.array(link_inertia)
        J_home, J_max = link_inertia[0], link_inertia.max(axis=0)
        bad = np.flatnonzero(~(J_max > 1e-12))
        if bad.size:
            raise ValueError(f"joint {names[bad[0]]!r}: the links it moves have no inertia about "
                             "its axis; a flexible-joint drive cannot be derived")
        mismatch = rotor <= 0
        motor_inertia = np.where(mismatch, motor_inertia_fraction * J_max / r ** 2, rotor)
        w = 2 * np.pi * bandwidth_hz
        tau_max = np.minimum(np.abs(robot.torque_lower), np.abs(robot.torque_upper))
        stiffness = np.maximum(J_max * (2 * np.pi * resonance_ratio * bandwidth_hz) ** 2,
                               tau_max / np.radians(deflection_at_limit_deg))
        damping = 2 * spring_damping_ratio * np.sqrt(stiffness * np.maximum(J_home, 0.0))
        J_d = motor_inertia + J_max / r ** 2
        kp = J_d * w ** 2
        return cls(stiffness=stiffness.tolist(), damping=damping.tolist(),
                   motor_inertia=motor_inertia.tolist(), motor_viscous=[0.0] * len(names),
                   kp=kp.tolist(), kd=(2 * J_d * w).tolist(), ki=(integral_ratio * kp * w).tolist(),
                   allow_inertia_mismatch=bool(np.any(mismatch)))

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


def _design_postures(robot, count: int, seed: int):
    """Home (0 clipped into the limits) and ``count`` random postures in the limits (+-pi where
    a joint is unlimited), shape (n,) and (count, n), rad."""
    lower = np.maximum(np.asarray(robot.position_lower, dtype=float), -np.pi)
    upper = np.minimum(np.asarray(robot.position_upper, dtype=float), np.pi)
    upper = np.maximum(upper, lower)
    home = np.clip(np.zeros(len(lower)), lower, upper)
    rng = np.random.default_rng(seed)
    return home, lower + (upper - lower) * rng.random((count, len(lower)))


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
