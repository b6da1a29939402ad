"""An independent check of returned plans, for tests and analysis scripts (not part of drake_topt).

What a controller that receives the plan sees, recomputed without drake_topt's dynamics: for a
returned :class:`drake_topt.PlanResult`,

* q, q', q'' are read from ``result.trajectory`` and its derivatives (pydrake's own
  ``MakeDerivative``: the chain rule through the path and the time scaling) at 1 kHz (t = 0, 1 ms,
  2 ms, ..., and the end) and at 20,000 uniform times;
* the torque of model (1), M(q) q'' + C(q, q') q' + g(q) + D q' + Fc sgn(q'), comes from
  Pinocchio's ``rnea`` on Pinocchio's own parse of the same model file (:class:`IndependentModel`),
  plus the reflected rotor inertia and the friction read from the file here, or from the
  caller's overrides, never from the :class:`~drake_topt.Robot`;
* every limit of the plan (the constraint families in ``result.constraints``, whose user-level
  limits are copied into plain :class:`Band` records by :func:`limits_of`) is measured as the
  library measures it, |value - centre| / half-width of the band (1 = on the limit).

Where the numbers come from (what drake_topt's ``Robot`` does, and so what the same file means):

==============================  ============================================================
quantity                        source here
==============================  ============================================================
M, C, g (gravity -9.81 z)       Pinocchio ``rnea`` (``buildModelFromUrdf`` / ``FromMJCF``): its
                                own parse of the file, base fixed where the file's root is
                                (the world link, or the free root link at the identity, as
                                ``Robot.from_file`` welds it)
reflected rotor inertia         URDF: ``J_m r^2`` from ``<transmission><actuator>``
J_m r^2 (Drake adds it to M)    ``<drake:rotor_inertia value>`` and ``<drake:gear_ratio value>``
                                (read here; Drake's parser does the same); MJCF: ``armature``
                                (Pinocchio's parse). Set as Pinocchio's ``model.armature``,
                                which ``rnea`` adds as armature * q''. Overrides
                                ``rotor_inertia=`` / ``gear_ratio=`` replace the file's.
viscous D                       URDF ``<dynamics damping>`` (read here), MJCF ``damping``
                                (Pinocchio's parse); override ``viscous=``
Coulomb Fc                      URDF ``<dynamics friction>`` (read here; Drake ignores it, the
                                Robot reads it too), MJCF ``frictionloss`` (Pinocchio's parse);
                                override ``coulomb=``
gear ratio r (motor torque)     as for the rotor inertia (1 where the file has none)
==============================  ============================================================

``models/<name>/planning.yaml`` carries no friction: the bundled arms' friction is in their URDFs.

Coulomb friction: sgn(q') where |q'| >= :data:`REST_SPEED`; at exact rest (|q'| below it) static
friction may take any value in [-Fc, Fc], so any torque whose band can be reached with such a
friction is accepted (ratio max(|tau0 - centre| - Fc, 0) / half-width, tau0 without the Coulomb
term). A sample within :data:`REVERSAL_WINDOW` s of a reversal of a joint's speed (located by
bisection on q'_i(t)) is left out of that joint's torque measures (the Coulomb term jumps there).

Acceleration limits with a ramp are the library's documented contract: the profile
qdd_max f(s) (+ 1e-6 qdd_max, the library's floor) with s read from ``result.time_scaling``, held at
its value at the first and last interior grid points inside the two end segments (no motion that
leaves rest in finite time can follow a ramp that is linear down to s = 0; see
``drake_topt/constraints/acceleration.py``).

Not measured: torque-rate limits (they are listed in ``unchecked``); the jerk penalty is a cost.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

__all__ = ["IndependentModel", "Band", "limits_of", "check_plan", "drake_torque", "cross_check",
           "erd_robots_dir", "panda_without_fingers", "REST_SPEED", "REVERSAL_WINDOW",
           "TOLERANCE", "RATE_HZ", "UNIFORM_SAMPLES", "Arm", "arm_catalog", "spline_problem",
           "taught_problem", "motor_problem", "check_samples", "sample_times"]

#: |q'| below this (rad/s) is exact rest: static friction anywhere in [-Fc, Fc].
REST_SPEED = 1e-9
#: Samples this close (s) to a reversal of a joint's speed are left out of its torque measures.
REVERSAL_WINDOW = 1e-9
#: The contract: every limit held to this fraction.
TOLERANCE = 1e-3
#: A controller's setpoint rate, Hz, and the number of uniform samples.
RATE_HZ = 1000.0
UNIFORM_SAMPLES = 20_000

_DRAKE_NS = "http://drake.mit.edu"


# ---------------------------------------------------------------------------------------------
# Where example-robot-data keeps its files (the PyPI wheel ships data only: no Python module)
# ---------------------------------------------------------------------------------------------
def erd_robots_dir() -> Path | None:
    """The ``robots/`` folder of the installed ``example-robot-data`` distribution, or None.

    The PyPI wheel (6.0.0) installs the published descriptions under
    ``site-packages/cmeel.prefix/share/example-robot-data/robots`` and no importable module (the
    Python loaders are a separate distribution, ``example-robot-data-loaders``, which pins an older
    data release); this locates the files through the distribution's metadata, offline.
    """
    try:
        from importlib.metadata import PackageNotFoundError, distribution

        dist = distribution("example-robot-data")
    except PackageNotFoundError:
        return None
    root = Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
    return root if root.is_dir() else None


def panda_without_fingers(robots_dir: Path, out_dir: Path | None = None) -> Path:
    """A copy of example-robot-data's ``panda.urdf`` with its two finger joints fixed.

    ``Robot.from_file`` refuses the original: ``panda_finger_joint2`` is a ``<mimic>`` of
    ``panda_finger_joint1`` (the planner would move coupled joints independently). Fixed fingers
    (closed, q = 0) keep their masses on the hand, in both parses of the copy. Mesh URIs stay
    ``package://example-robot-data/...`` (pass ``package_map={"example-robot-data": share}``).
    """
    src = robots_dir / "panda_description" / "urdf" / "panda.urdf"
    text = src.read_text()
    root = ET.fromstring(text)
    fingers = set()
    for joint in root.findall("joint"):
        if joint.get("name", "").startswith("panda_finger_joint"):
            fingers.add(joint.get("name"))
            joint.set("type", "fixed")
            for tag in ("mimic", "limit", "axis", "dynamics", "safety_controller"):
                for child in joint.findall(tag):
                    joint.remove(child)
    for tr in root.findall("transmission"):
        if any(j.get("name") in fingers for j in tr.findall("joint")):
            root.remove(tr)
    out_dir = Path(out_dir or Path(tempfile.gettempdir()) / "independent_suite_models")
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / "panda_fixed_fingers.urdf"
    new = ET.tostring(root, encoding="unicode")
    if not out.is_file() or out.read_text() != new:
        out.write_text(new)
    return out


# ---------------------------------------------------------------------------------------------
# The independent model
# ---------------------------------------------------------------------------------------------
def _per_joint(value, names, what):
    """An override (None, a scalar, a sequence in ``names`` order or a dict by name) as a dict."""
    if value is None:
        return {}
    if isinstance(value, dict):
        unknown = set(value) - set(names)
        if unknown:
            raise ValueError(f"{what}: unknown joints {sorted(unknown)}")
        return {k: float(v) for k, v in value.items()}
    arr = np.asarray(value, float)
    if arr.ndim == 0:
        return {n: float(arr) for n in names}
    if arr.shape != (len(names),):
        raise ValueError(f"{what}: {len(names)} values expected, got shape {arr.shape}")
    return dict(zip(names, map(float, arr)))


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1].split(":")[-1]


def _urdf_joint_data(path: Path):
    """Per joint name: damping, friction, effort, (rotor_inertia, gear_ratio) from the URDF."""
    text = path.read_text()
    try:
        root = ET.fromstring(text)
    except ET.ParseError:  # an undeclared drake: prefix, which Drake accepts
        root = ET.fromstring(re.sub(r"<robot(\s|>)", rf'<robot xmlns:drake="{_DRAKE_NS}"\1',
                                    text, count=1))
    damping, friction, effort, rotor, gear = {}, {}, {}, {}, {}
    for joint in root.findall("joint"):
        name = joint.get("name")
        dyn = joint.find("dynamics")
        if dyn is not None:
            damping[name] = float(dyn.get("damping", 0.0))
            friction[name] = float(dyn.get("friction", 0.0))
        lim = joint.find("limit")
        if lim is not None and lim.get("effort") is not None:
            effort[name] = abs(float(lim.get("effort")))
    for tr in root.findall("transmission"):
        joints = [j.get("name") for j in tr.findall("joint")]
        reductions = [e.text for e in tr.iter() if _local(e.tag) == "mechanicalReduction"]
        for actuator in tr.findall("actuator"):
            values = {_local(c.tag): c.get("value") for c in actuator}
            for j in joints:
                if values.get("rotor_inertia") is not None:
                    rotor[j] = float(values["rotor_inertia"])
                if values.get("gear_ratio") is not None:
                    gear[j] = float(values["gear_ratio"])
        for j in joints:  # ROS's gear ratio, where the file gives no drake:gear_ratio
            if j not in gear and reductions and float(reductions[0]) > 0:
                gear[j] = float(reductions[0])
    return damping, friction, effort, rotor, gear


class IndependentModel:
    """Model (1) of a model file, on Pinocchio's own parse of it.

    Args:
        model_file: a URDF (``.urdf``) or MJCF (``.xml``) file. (SDFormat needs a Pinocchio built
            with SDFormat, which the PyPI wheel is not: refused with ``NotImplementedError``.)
        joint_names: the order of the arrays in and out (``robot.joint_names``: names only).
        overrides: the keyword overrides the robot was loaded with (``viscous``, ``coulomb``,
            ``gear_ratio``, ``rotor_inertia``; others are ignored), in ``Robot.from_file``'s forms.

    Attributes (arrays in ``joint_names`` order): ``viscous``, ``coulomb``, ``gear_ratio``,
    ``rotor_inertia`` (motor side), ``armature`` (link side, J_m r^2 + MJCF armature), ``effort``
    (the file's, nan where it has none).
    """

    def __init__(self, model_file, joint_names, *, overrides=None, locked=None):
        import pinocchio as pin

        self.pin = pin
        path = Path(model_file)
        self.path = path
        names = tuple(joint_names)
        self.joint_names = names
        suffix = path.name.lower()
        if suffix.endswith(".urdf"):
            self.model = pin.buildModelFromUrdf(str(path))
            damping, friction, effort, rotor, gear = _urdf_joint_data(path)
            file_armature = {}
        elif suffix.endswith(".xml"):
            self.model = pin.buildModelFromMJCF(str(path))
            damping, friction, file_armature = {}, {}, {}
            for jid in range(1, self.model.njoints):
                j = self.model.joints[jid]
                nm = self.model.names[jid]
                damping[nm] = float(self.model.damping[j.idx_v])
                friction[nm] = float(self.model.friction[j.idx_v])
                file_armature[nm] = float(self.model.armature[j.idx_v])
            effort, rotor = {}, {}
            # Motor gear (the drive's gear ratio; torque = gear * ctrl), read here: a <motor>'s
            # own gear, else the first default class's motor/general gear, else 1.
            root = ET.parse(path).getroot()
            default_gear = None
            for d in root.iter("default"):
                for tag in ("motor", "general"):
                    el = d.find(tag)
                    if default_gear is None and el is not None and el.get("gear"):
                        default_gear = el.get("gear")
            gear = {}
            for act in root.findall("actuator"):
                for motor in act:
                    if motor.tag == "motor" and motor.get("joint"):
                        g = motor.get("gear") or default_gear or "1"
                        gear[motor.get("joint")] = float(g.split()[0])
        else:
            raise NotImplementedError(f"{path.name}: the independent model reads URDF and MJCF "
                                      "(Pinocchio's PyPI wheel has no SDFormat parser)")
        if locked:  # joints the robot welds at a position: Pinocchio's reduced model
            q_ref = pin.neutral(self.model)
            ids = []
            for name, value in locked.items():
                names_now = list(self.model.names)
                if name not in names_now:
                    raise ValueError(f"{path.name}: Pinocchio's parse has no joint {name!r}")
                jid = names_now.index(name)
                q_ref[self.model.joints[jid].idx_q] = value
                ids.append(jid)
                # A link named like the joint (SO-100: 'gripper') makes Pinocchio's reduction
                # ambiguous: rename the locked joint and its joint frame first.
                self.model.names[jid] = f"{name} (locked)"
                for i in range(len(self.model.frames)):
                    frame = self.model.frames[i]
                    if frame.name == name and frame.type == pin.FrameType.JOINT:
                        frame.name = f"{name} (locked)"
                        self.model.frames[i] = frame
            self.model = pin.buildReducedModel(self.model, ids, q_ref)
        self.data = self.model.createData()
        pin_names = [self.model.names[i] for i in range(self.model.njoints)]
        missing = [n for n in names if n not in pin_names]
        if missing:
            raise ValueError(f"{path.name}: Pinocchio's parse has no joints {missing}")
        extra = [n for n in pin_names[1:] if n not in names and self.model.joints[
            pin_names.index(n)].nv > 0]
        if extra:
            raise ValueError(f"{path.name}: Pinocchio's parse moves joints {extra} the robot "
                             "does not have")
        self._jid = [pin_names.index(n) for n in names]
        self._idx_q = [self.model.joints[j].idx_q for j in self._jid]
        self._idx_v = [self.model.joints[j].idx_v for j in self._jid]
        self._nq = [self.model.joints[j].nq for j in self._jid]
        if any(self.model.joints[j].nv != 1 for j in self._jid):
            raise ValueError(f"{path.name}: joints with other than one degree of freedom")
        ov = overrides or {}
        pick = lambda file, key, default: {  # noqa: E731
            n: _per_joint(ov.get(key), names, key).get(n, file.get(n, default)) for n in names}
        self.viscous = np.array(list(pick(damping, "viscous", 0.0).values()))
        self.coulomb = np.array(list(pick(friction, "coulomb", 0.0).values()))
        self.gear_ratio = np.array(list(pick(gear, "gear_ratio", 1.0).values()))
        self.rotor_inertia = np.array(list(pick(rotor, "rotor_inertia", 0.0).values()))
        self.armature = (self.rotor_inertia * self.gear_ratio**2
                         + np.array([file_armature.get(n, 0.0) for n in names]))
        self.effort = np.array([effort.get(n, np.nan) for n in names])
        self.model.armature[:] = 0.0
        for k, iv in enumerate(self._idx_v):
            self.model.armature[iv] = self.armature[k]
        # Pinocchio's damping/friction fields are not used by rnea; the terms are added below.
        self.nq, self.nv = self.model.nq, self.model.nv

    # -------------------------------------------------------------- evaluation
    def _q(self, q):
        """Pinocchio configuration of joint angles q (n,) in ``joint_names`` order (continuous
        joints are (cos, sin) in Pinocchio)."""
        out = self.pin.neutral(self.model).copy()
        for k, (iq, nq) in enumerate(zip(self._idx_q, self._nq)):
            if nq == 1:
                out[iq] = q[k]
            else:
                out[iq], out[iq + 1] = math.cos(q[k]), math.sin(q[k])
        return out

    def _v(self, v):
        out = np.zeros(self.nv)
        out[self._idx_v] = v
        return out

    def rigid_torque(self, q, v, a):
        """M(q) a + C(q, v) v + g(q) + J_m r^2 a (K, n) for states (K, n), via ``rnea``."""
        q, v, a = (np.atleast_2d(np.asarray(x, float)) for x in (q, v, a))
        out = np.empty_like(q)
        rnea, model, data, iv = self.pin.rnea, self.model, self.data, self._idx_v
        for k in range(q.shape[0]):
            out[k] = rnea(model, data, self._q(q[k]), self._v(v[k]), self._v(a[k]))[iv]
        return out

    def torque(self, q, v, a, sign=None):
        """Model (1), link side: rigid_torque + D v + Fc sign (sign default sgn(v))."""
        v = np.atleast_2d(np.asarray(v, float))
        sign = np.sign(v) if sign is None else sign
        return self.rigid_torque(q, v, a) + self.viscous * v + self.coulomb * sign

    def frame_speed(self, frame, q, v):
        """Speed (m/s) of the origin of the frame named ``frame`` in the world, (K,)."""
        pin = self.pin
        fid = self.model.getFrameId(frame)
        if fid >= self.model.nframes:
            raise ValueError(f"{self.path.name}: Pinocchio's parse has no frame {frame!r}")
        q, v = np.atleast_2d(q), np.atleast_2d(v)
        out = np.empty(q.shape[0])
        for k in range(q.shape[0]):
            pin.forwardKinematics(self.model, self.data, self._q(q[k]), self._v(v[k]))
            out[k] = np.linalg.norm(pin.getFrameVelocity(
                self.model, self.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear)
        return out


# ---------------------------------------------------------------------------------------------
# Cross-check against Drake (the robot's own plant)
# ---------------------------------------------------------------------------------------------
def drake_torque(robot, q, v, a):
    """M a + C v - tau_g + D v from the robot's own Drake plant (``CalcInverseDynamics`` with the
    force elements: gravity and joint damping), link side, without Coulomb friction, (K, n)."""
    from pydrake.multibody.tree import MultibodyForces

    plant = robot.plant
    ctx = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)
    q, v, a = (np.atleast_2d(np.asarray(x, float)) for x in (q, v, a))
    out = np.empty_like(q)
    for k in range(q.shape[0]):
        plant.SetPositions(ctx, q[k])
        plant.SetVelocities(ctx, v[k])
        plant.CalcForceElementsContribution(ctx, forces)
        out[k] = plant.CalcInverseDynamics(ctx, a[k], forces)
    return out


def cross_check(robot, model: IndependentModel, *, states: int = 12, seed: int = 0) -> dict:
    """Pinocchio's torque (with rotor inertia and damping) against Drake's on random states.

    Returns ``{"torque": max relative error, "coulomb": max |Fc - robot.coulomb|, ...}``; the
    relative error of a state is max_i |tau_pin - tau_drake| / max_i |tau_drake|.
    """
    rng = np.random.default_rng(seed)
    n = robot.num_joints
    lo = np.where(np.isfinite(robot.position_lower), robot.position_lower, -np.pi)
    hi = np.where(np.isfinite(robot.position_upper), robot.position_upper, np.pi)
    q = rng.uniform(lo, hi, (states, n))
    v = rng.uniform(-2.0, 2.0, (states, n))
    a = rng.uniform(-10.0, 10.0, (states, n))
    ours = model.rigid_torque(q, v, a) + model.viscous * v
    theirs = drake_torque(robot, q, v, a)
    rel = np.max(np.abs(ours - theirs), axis=1) / np.maximum(np.max(np.abs(theirs), axis=1), 1e-12)
    return {"torque": float(rel.max()),
            "coulomb": float(np.max(np.abs(model.coulomb - robot.coulomb))),
            "viscous": float(np.max(np.abs(model.viscous - robot.viscous))),
            "armature": float(np.max(np.abs(model.armature
                                             - robot.rotor_inertia * robot.gear_ratio**2))),
            "gear_ratio": float(np.max(np.abs(model.gear_ratio - robot.gear_ratio)))}


# ---------------------------------------------------------------------------------------------
# The plan's limits as plain data
# ---------------------------------------------------------------------------------------------
@dataclasses.dataclass
class Band:
    """One limit family, as data: ``kind`` torque | motor_torque | velocity | acceleration |
    cartesian_speed; ``lower``/``upper`` (n,) (torque, velocity: link side; motor_torque: motor
    side, against tau / r); acceleration: ``qdd_max`` (n,), ``ramp`` ("linear" | "power" |
    None, s_lo, s_hi, exponent), ``end_points`` (s of the first and last interior grid points);
    cartesian_speed: ``frame``, ``limit``."""

    kind: str
    name: str
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    qdd_max: np.ndarray | None = None
    ramp: tuple | None = None
    end_points: tuple | None = None
    frame: str | None = None
    limit: float | None = None

    def scaled(self, factor: float) -> "Band":
        """The same band with its limits multiplied by ``factor`` (to test the check itself)."""
        out = dataclasses.replace(self)
        for f in ("lower", "upper", "qdd_max"):
            if getattr(self, f) is not None:
                setattr(out, f, factor * np.asarray(getattr(self, f), float))
        if self.limit is not None:
            out.limit = factor * self.limit
        return out


def limits_of(result):
    """The limits of ``result.constraints`` as :class:`Band` records, and the names of families
    not measured here (torque rate). Cost terms (the jerk penalty) are neither."""
    bands, unchecked = [], []
    for fam in result.constraints:
        kind = type(fam).__name__
        if kind == "MotorTorqueLimits":
            u = np.asarray(fam.u_max, float)
            bands.append(Band("motor_torque", fam.name, lower=-u, upper=u))
        elif kind == "TorqueLimits":
            bands.append(Band("torque", fam.name, lower=np.asarray(fam.lower, float),
                              upper=np.asarray(fam.upper, float)))
        elif kind == "VelocityLimits":
            bands.append(Band("velocity", fam.name, lower=np.asarray(fam.lower, float),
                              upper=np.asarray(fam.upper, float)))
        elif kind == "AccelerationLimits":
            ramp = None
            if fam.ramp is not None:
                shape = type(fam.ramp).__name__
                ramp = ("power" if shape == "PowerRamp" else "linear", float(fam.ramp.s_lo),
                        float(fam.ramp.s_hi), float(getattr(fam.ramp, "exponent", 1.0)))
                if shape not in ("PowerRamp", "LinearRamp"):
                    unchecked.append(f"{fam.name} (ramp shape {shape})")
                    continue
            s = np.asarray(result.s, float)
            bands.append(Band("acceleration", fam.name, qdd_max=np.asarray(fam.qdd_max, float),
                              ramp=ramp, end_points=(float(s[1]), float(s[-2]))))
        elif kind == "CartesianSpeedLimit":
            bands.append(Band("cartesian_speed", fam.name, frame=fam.frame,
                              limit=float(fam.limit)))
        elif kind == "JerkPenalty":
            continue
        else:
            unchecked.append(fam.name)
    return bands, unchecked


def _ramp_fraction(ramp, s):
    if ramp is None:
        return np.ones_like(s)
    shape, s_lo, s_hi, p = ramp
    x = np.clip(np.minimum(s / s_lo, (1.0 - s) / (1.0 - s_hi)), 0.0, 1.0)
    return x if shape == "linear" else x**p


# ---------------------------------------------------------------------------------------------
# The check
# ---------------------------------------------------------------------------------------------
def sample_times(result, rate=RATE_HZ, uniform=UNIFORM_SAMPLES):
    """{"1kHz": t0 + k / rate and the end time, "uniform": ``uniform`` equally spaced times}."""
    traj = result.trajectory
    t0, tf = float(traj.start_time()), float(traj.end_time())
    k = np.arange(int(math.floor((tf - t0) * rate + 1e-9)) + 1)
    khz = t0 + k / rate
    if khz[-1] < tf - 1e-12:
        khz = np.append(khz, tf)
    return {"1kHz": khz, "uniform": np.linspace(t0, tf, int(uniform))}


class _Motion:
    def __init__(self, result, t):
        traj = result.trajectory
        self.t = np.asarray(t, float)
        self.d1, self.d2 = traj.MakeDerivative(1), traj.MakeDerivative(2)
        val = lambda tr, x: np.asarray(tr.vector_values(x)).T  # noqa: E731
        self.q, self.v, self.a = val(traj, self.t), val(self.d1, self.t), val(self.d2, self.t)
        u = val(result.time_scaling, self.t)[:, 0]
        ptraj = result.path.trajectory
        u0, u1 = float(ptraj.start_time()), float(ptraj.end_time())
        self.s = np.clip((u - u0) / (u1 - u0), 0.0, 1.0)

    def reversal_mask(self, window=REVERSAL_WINDOW, rest=REST_SPEED):
        """(K, n) True where a sample lies within ``window`` of a reversal of q'_i: a change of
        sign between consecutive moving samples of joint i (resting samples between them
        skipped), the crossing located by bisection on q'_i(t) to 1e-13 s."""
        mask = np.zeros(self.v.shape, bool)
        brackets = []  # (joint, t_lo, t_hi, sign at t_lo)
        for j in range(self.v.shape[1]):
            idx = np.flatnonzero(np.abs(self.v[:, j]) >= rest)
            sg = np.sign(self.v[idx, j])
            for m in np.flatnonzero(sg[:-1] * sg[1:] < 0):
                brackets.append((j, self.t[idx[m]], self.t[idx[m + 1]], sg[m]))
        if not brackets:
            return mask
        j = np.array([b[0] for b in brackets])
        lo = np.array([b[1] for b in brackets])
        hi = np.array([b[2] for b in brackets])
        s_lo = np.array([b[3] for b in brackets])
        cols = np.arange(j.size)
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            same = np.sign(np.asarray(self.d1.vector_values(mid))[j, cols]) == s_lo
            lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
            if np.all(hi - lo < 1e-13):
                break
        for r, jj in zip(0.5 * (lo + hi), j):
            mask[np.abs(self.t - r) <= window, jj] = True
        return mask


def _band_ratio(values, lower, upper):
    lower = np.broadcast_to(np.asarray(lower, float), values.shape)
    upper = np.broadcast_to(np.asarray(upper, float), values.shape)
    c, h = 0.5 * (upper + lower), 0.5 * (upper - lower)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.abs(values - c) / h
    r = np.where(np.isfinite(h), r, 0.0)
    return np.where(h > 0, r, np.where(np.abs(values - c) > 0, np.inf, 0.0))


def _worst(ratio, motion, labels, values, limits, name):
    if ratio.size == 0 or not np.any(np.isfinite(ratio) | np.isinf(ratio)):
        return {"ratio": 0.0, "t": None, "joint": None}
    k, j = np.unravel_index(int(np.nanargmax(ratio)), ratio.shape)
    return {"ratio": float(ratio[k, j]), "t": float(motion.t[k]), "s": float(motion.s[k]),
            "joint": str(labels[j]), "value": float(values[k, j]), "limit": float(limits[k, j])}


def check_samples(result, model: IndependentModel, t, bands=None):
    """Worst ratio per limit family at the times ``t``; ``bands`` default :func:`limits_of`."""
    if bands is None:
        bands, unchecked = limits_of(result)
    else:
        unchecked = []
    m = _Motion(result, t)
    names = model.joint_names
    rest = np.abs(m.v) < REST_SPEED
    excluded = m.reversal_mask()
    out = {"samples": int(m.t.size), "rest_samples": int(rest.any(axis=1).sum()),
           "excluded": int(excluded.sum()), "unchecked": unchecked, "families": {}}
    tau0 = None
    for band in bands:
        if band.kind in ("torque", "motor_torque"):
            if tau0 is None:
                tau0 = model.rigid_torque(m.q, m.v, m.a) + model.viscous * m.v
            scale = model.gear_ratio if band.kind == "motor_torque" else np.ones(len(names))
            fc = model.coulomb / scale
            base = tau0 / scale
            moving = base + fc * np.sign(m.v)
            lower = np.broadcast_to(band.lower, base.shape)
            upper = np.broadcast_to(band.upper, base.shape)
            c, h = 0.5 * (upper + lower), 0.5 * (upper - lower)
            r_move = np.abs(moving - c) / h
            r_rest = np.maximum(np.abs(base - c) - fc, 0.0) / h
            ratio = np.where(rest, r_rest, r_move)
            ratio = np.where(excluded, -np.inf, ratio)
            value = np.where(rest, base, moving)
            lim = np.where(value >= c, upper, lower)
            out["families"][band.name] = _worst(ratio, m, names, value, lim, band.name)
        elif band.kind == "velocity":
            ratio = _band_ratio(m.v, band.lower, band.upper)
            lim = np.where(m.v >= 0, np.broadcast_to(band.upper, m.v.shape),
                           np.broadcast_to(band.lower, m.v.shape))
            out["families"][band.name] = _worst(ratio, m, names, m.v, lim, band.name)
        elif band.kind == "acceleration":
            s = m.s if band.ramp is None else np.clip(m.s, *band.end_points)
            prof = (_ramp_fraction(band.ramp, s)[:, None] * band.qdd_max[None, :]
                    + 1e-6 * band.qdd_max[None, :])
            ratio = np.abs(m.a) / prof
            out["families"][band.name] = _worst(ratio, m, names, m.a, prof, band.name)
        elif band.kind == "cartesian_speed":
            speed = model.frame_speed(band.frame, m.q, m.v)[:, None]
            lim = np.full_like(speed, band.limit)
            out["families"][band.name] = _worst(speed / band.limit, m, [band.frame], speed, lim,
                                                band.name)
    fams = out["families"]
    if fams:
        name = max(fams, key=lambda f: fams[f]["ratio"])
        out["worst"] = {"family": name, **fams[name]}
    else:
        out["worst"] = {"family": None, "ratio": 0.0}
    return out


def check_plan(result, model: IndependentModel, *, bands=None, rate=RATE_HZ,
               uniform=UNIFORM_SAMPLES) -> dict:
    """The independent check of a returned plan at 1 kHz and at ``uniform`` uniform times.

    Returns ``{"1kHz": {...}, "uniform": {...}, "worst_ratio": max of both, "passed": bool}``,
    each sampling as :func:`check_samples` (per family: worst ratio, t, s, joint, value, limit).
    """
    times = sample_times(result, rate, uniform)
    out = {key: check_samples(result, model, t, bands) for key, t in times.items()}
    out["worst_ratio"] = max(out["1kHz"]["worst"]["ratio"], out["uniform"]["worst"]["ratio"])
    out["passed"] = bool(out["worst_ratio"] <= 1.0 + TOLERANCE)
    return out


# ---------------------------------------------------------------------------------------------
# The arms of the suite and the problems it plans on them
# ---------------------------------------------------------------------------------------------
FIXTURES = Path(__file__).resolve().parent / "fixtures"


@dataclasses.dataclass
class Arm:
    """One arm of the suite: ``file`` parsed by ``Robot.from_file(file, **overrides, **load)``
    and by :class:`IndependentModel` (``overrides`` go to both; ``load`` only to the robot).
    ``group``: bundled | fixture | published. ``skip``: why it is not planned (or None)."""

    name: str
    group: str
    file: Path | None
    overrides: dict = dataclasses.field(default_factory=dict)
    load: dict = dataclasses.field(default_factory=dict)
    skip: str | None = None
    note: str = ""

    def robot(self):
        from drake_topt import Robot

        return Robot.from_file(self.file, **self.overrides, **self.load)

    def model(self, robot):
        return IndependentModel(self.file, robot.joint_names, overrides=self.overrides,
                                locked=robot.locked_joints)


def arm_catalog() -> list:
    """Every arm the suite knows, with the reason where one is skipped."""
    from drake_topt.robot import bundled_model_path

    arms = [Arm("m16ib", "bundled", bundled_model_path("m16ib")),
            Arm("puma560", "bundled", bundled_model_path("puma560")),
            Arm("iiwa14_class", "fixture", FIXTURES / "iiwa14_class" / "iiwa14_class.urdf",
                note="rotor inertia and gear ratios in drake: tags"),
            Arm("acme_arm", "fixture", FIXTURES / "acme_arm_description" / "urdf" / "acme_arm.urdf",
                note="no world link, package:// meshes, a transmission on joint_1 only"),
            Arm("bare_arm", "fixture", FIXTURES / "bare" / "bare_arm.urdf",
                note="no world link, no transmissions"),
            Arm("zero_effort_arm", "fixture", FIXTURES / "bare" / "zero_effort_arm.urdf",
                overrides={"torque_limits": {"joint_2": 90.0, "joint_3": 35.0}},
                note="effort=0 in the file: torque_limits override"),
            Arm("mjcf_arm", "fixture", FIXTURES / "mjcf_arm" / "mjcf_arm.xml",
                note="MJCF: damping, frictionloss, armature, gear * ctrlrange"),
            Arm("sdf_arm", "fixture", FIXTURES / "sdf_arm" / "sdf_arm.sdf",
                skip="SDFormat: the PyPI Pinocchio has no SDFormat parser, so no independent "
                     "parse"),
            Arm("acme_arm.urdf.xacro", "fixture", None,
                skip="xacro: the same model as acme_arm.urdf (which is in the suite)"),
            Arm("scene.dmd.yaml", "fixture", None,
                skip="model directives: the acme arm on a pedestal (a z rotation and a lift: "
                     "the same torques as acme_arm), not a file Pinocchio parses")]
    erd = erd_robots_dir()
    if erd is None:
        arms.append(Arm("example-robot-data", "published", None,
                        skip="example-robot-data is not installed (pip install "
                             "'drake_topt[test]')"))
        return arms
    pkg = {"package_map": {"example-robot-data": str(erd.parent)}}
    ur = erd / "ur_description" / "urdf"
    arms += [
        Arm("ur3", "published", ur / "ur3_robot.urdf"),
        Arm("ur5", "published", ur / "ur5_robot.urdf"),
        Arm("ur10", "published", ur / "ur10_robot.urdf"),
        Arm("ur5+friction", "published", ur / "ur5_robot.urdf",
            overrides={"viscous": [4.0, 4.0, 3.0, 0.8, 0.8, 0.8],
                       "coulomb": [8.0, 8.0, 6.0, 1.5, 1.5, 1.5],
                       "gear_ratio": 101.0, "rotor_inertia": [6e-5, 6e-5, 6e-5, 1e-5, 1e-5, 1e-5]},
            note="the file has no friction or drives: user overrides (estimates)"),
        Arm("panda", "published", erd / "panda_description" / "urdf" / "panda.urdf", load=pkg,
            note="as shipped: the fingers (one a <mimic> of the other) locked at 0 by default"),
        Arm("panda_fixed_fingers", "published", panda_without_fingers(erd), load=pkg,
            note="panda.urdf with the two finger joints made fixed (a copy written here): the "
                 "same arm as 'panda'"),
        Arm("kinova_j2s6s200", "published", erd / "kinova_description" / "robots" / "kinova.urdf",
            note="continuous joints"),
        Arm("xarm7", "published", erd / "xarm_description" / "urdf" / "xarm7.urdf",
            note="<mechanicalReduction> 100 read as the gear ratio (Drake ignores it)"),
        Arm("z1", "published", erd / "z1_description" / "urdf" / "z1.urdf",
            note="its gripper joint is locked by default (6 arm joints)"),
        Arm("so100", "published", erd / "so_arm_description" / "urdf" / "so100.urdf"),
        Arm("so101", "published", erd / "so_arm_description" / "urdf" / "so101.urdf"),
        Arm("two_dofs", "published", erd / "asr_twodof_description" / "urdf" / "TwoDofs.urdf"),
        Arm("finger_edu", "published",
            erd / "finger_edu_description" / "robots" / "finger_edu.urdf",
            overrides={"torque_limits": 3.0, "velocity_limits": 10.0},
            note="the file's effort and velocity 1000 are placeholders: overrides"),
        Arm("baxter_left", "published", erd / "baxter_description" / "urdf" / "baxter.urdf",
            load={**pkg, "tool_frame": "left_gripper"},
            note="two arms, a head and <mimic> gripper fingers: the chain to left_gripper "
                 "planned, the other 12 joints locked"),
        Arm("talos_left_arm", "published", None,
            skip="talos_left_arm.urdf: Drake cannot parse it (a 0-dof joint mimics a 1-dof one)"),
        Arm("kuka_iiwa", "published", None,
            skip="example-robot-data 6.0.0 ships no KUKA iiwa (Drake's iiwa models are "
                 "downloaded on demand, not in the wheel); iiwa14_class (fixture) stands in"),
    ]
    return arms


def spline_problem(robot, seed: int, *, waypoints: int = 4, min_points: int = 150,
                   max_points: int = 1000):
    """(path, keywords, description): a joint spline through ``waypoints`` random postures in the
    middle half of each joint's range (ranges clipped to [-pi, pi]), N uniform in
    [min_points, max_points], the file's limits."""
    from drake_topt import JointPath

    rng = np.random.default_rng(10_000 + seed)
    lo = np.maximum(np.where(np.isfinite(robot.position_lower), robot.position_lower, -np.pi),
                    -np.pi)
    hi = np.minimum(np.where(np.isfinite(robot.position_upper), robot.position_upper, np.pi),
                    np.pi)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    Q = centre + rng.uniform(-0.5, 0.5, (waypoints, robot.num_joints)) * half
    N = int(rng.integers(min_points, max_points + 1))
    path = JointPath.from_waypoints(Q)
    # The spline may overshoot between waypoints: shrink towards the centre until it stays in
    # the middle 90 % of every range (as random_problem does).
    for _ in range(20):
        h = path.evaluate(np.linspace(0.0, 1.0, 400)).h
        if np.all(np.abs(h - centre) <= 0.9 * half):
            break
        Q = centre + 0.8 * (Q - centre)
        path = JointPath.from_waypoints(Q)
    return (path, {"num_points": N}, f"spline seed {seed}: {waypoints} waypoints, N = {N}")


def taught_problem(robot, seed: int, num_points: int, *, min_waypoints: int = 40,
                   max_waypoints: int = 60):
    """(path, keywords, description): a long taught path, a joint spline through 40-60
    waypoints of a random walk (steps of about 4 % of each joint's range) inside the middle 60 %
    of the ranges."""
    from drake_topt import JointPath

    rng = np.random.default_rng(20_000 + seed)
    lo = np.where(np.isfinite(robot.position_lower), robot.position_lower, -np.pi)
    hi = np.where(np.isfinite(robot.position_upper), robot.position_upper, np.pi)
    span = hi - lo
    box_lo, box_hi = lo + 0.2 * span, hi - 0.2 * span
    K = int(rng.integers(min_waypoints, max_waypoints + 1))
    Q = [rng.uniform(box_lo, box_hi)]
    for _ in range(K - 1):
        step = rng.normal(0.0, 0.04, robot.num_joints) * span
        Q.append(np.clip(Q[-1] + step, box_lo, box_hi))
    return (JointPath.from_waypoints(np.array(Q)), {"num_points": int(num_points)},
            f"taught seed {seed}: {K} waypoints, N = {num_points}")


def motor_problem(robot, seed: int):
    """(path, keywords, description): :func:`spline_problem` with motor-side torque limits
    u_max = f tau_max / r, f in [0.5, 0.9] (for arms whose gear ratios are not all 1)."""
    path, keywords, _ = spline_problem(robot, 30_000 + seed)
    rng = np.random.default_rng(40_000 + seed)
    f = float(rng.uniform(0.5, 0.9))
    keywords["motor_torque_limits"] = (f * np.asarray(robot.torque_upper, float)
                                       / np.abs(np.asarray(robot.gear_ratio, float)))
    return (path, keywords, f"motor seed {seed}: 4 waypoints, N = {keywords['num_points']}, "
            f"motor torque limits x{f:.2f} of tau_max / r")
