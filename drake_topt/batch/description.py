"""Robots as descriptions that travel to workers and are built there once.

A :class:`RobotDescription` is what a worker needs to rebuild a :class:`~drake_topt.robot.Robot`:
the model (bundled name, URDF file path or URDF text) and a few overrides. It pickles in a few
bytes (or the URDF text); the ``MultibodyPlant`` never travels. :func:`cached_robot` builds each
description once per process (each Dask worker process keeps its own small cache).

This is the one place to point at the robot-loading module's ``RobotSpec`` when it lands (same
shape: ``model``, ``overrides``, ``build()``).
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import json
import pickle
import threading
from pathlib import Path

import numpy as np

__all__ = ["RobotDescription", "PickledRobot", "OVERRIDES", "as_description", "cached_robot"]

#: Overrides a description may carry: ``tool_frame`` (frame name) and per-joint link-side arrays
#: (shape (n,)) that replace the model's: Coulomb friction N m, torque limits N m, speed limits
#: rad/s. (Viscous friction is not among them: the plant carries it as joint damping.)
OVERRIDES = ("tool_frame", "coulomb", "torque_lower", "torque_upper", "velocity_lower",
             "velocity_upper")

#: Robots kept per process (the least recently used is dropped beyond this).
CACHE_SIZE = 16


@dataclasses.dataclass(frozen=True)
class RobotDescription:
    """A picklable recipe for a :class:`~drake_topt.robot.Robot`.

    Attributes:
        model: a bundled model name (``"m16ib"``, ``"puma560"``), a URDF file path (read where
            the robot is built: on a cluster the workers must see the file; pass the text to be
            safe), or the URDF text itself.
        overrides: name -> value, names from :data:`OVERRIDES`; per-joint values are sequences of
            n numbers in the model's joint order, link side (N m, rad/s).

    Raises:
        ValueError: an empty model or an unknown override name.
    """

    model: str
    overrides: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.model, (str, Path)) or not str(self.model).strip():
            raise ValueError(f"RobotDescription.model must be a bundled name, a URDF path or URDF "
                             f"text, got {self.model!r}")
        object.__setattr__(self, "model", str(self.model))
        if not isinstance(self.overrides, dict):
            raise ValueError(f"RobotDescription.overrides must be a dict, got "
                             f"{type(self.overrides).__name__}")
        unknown = sorted(set(self.overrides) - set(OVERRIDES))
        if unknown:
            raise ValueError(f"unknown robot override(s) {unknown}; allowed: {list(OVERRIDES)}")

    @property
    def key(self) -> str:
        """A digest of the model and the overrides (the cache key)."""
        overrides = {k: (v if isinstance(v, str) else np.asarray(v, float).tolist())
                     for k, v in sorted(self.overrides.items())}
        text = json.dumps([self.model, overrides])
        return hashlib.sha256(text.encode()).hexdigest()

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, RobotDescription) and other.key == self.key

    def build(self):
        """A fresh :class:`~drake_topt.robot.Robot` (parses the model)."""
        from drake_topt.robot import Robot, resolve_model

        tool_frame = self.overrides.get("tool_frame")
        if self.model.lstrip().startswith("<"):  # URDF text
            robot = Robot.from_urdf(self.model, tool_frame=tool_frame)
        else:
            robot = Robot.from_urdf(resolve_model(self.model), tool_frame=tool_frame)
        arrays = {}
        for name in OVERRIDES[1:]:
            if name in self.overrides:
                arr = robot.check_joint_vector(self.overrides[name], f"robot override {name!r}")
                arr.setflags(write=False)
                arrays[name] = arr
        if "coulomb" in arrays and np.any(arrays["coulomb"] < 0):
            i = int(np.flatnonzero(arrays["coulomb"] < 0)[0])
            raise ValueError(f"robot override 'coulomb' of joint {robot.joint_names[i]!r} must be "
                             f">= 0, got {arrays['coulomb'][i]}")
        return dataclasses.replace(robot, **arrays) if arrays else robot

    def __repr__(self):
        model = self.model if len(self.model) < 80 else f"<URDF text, {len(self.model)} chars>"
        return f"RobotDescription({model!r}, overrides={sorted(self.overrides)})"


@dataclasses.dataclass(frozen=True, eq=False)
class PickledRobot:
    """A loaded :class:`~drake_topt.robot.Robot` travelling as its pickle (a robot pickles to
    itself, overrides included: the model source, the overrides and its arrays).

    Attributes:
        data: ``pickle.dumps(robot)``.
    """

    data: bytes

    @classmethod
    def of(cls, robot) -> "PickledRobot":
        return cls(pickle.dumps(robot))

    @property
    def key(self) -> str:
        """A digest of the pickle (the cache key)."""
        return hashlib.sha256(self.data).hexdigest()

    @property
    def size(self) -> int:
        return len(self.data)

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, PickledRobot) and other.data == self.data

    def build(self):
        """The robot (parses its model again)."""
        return pickle.loads(self.data)

    def __repr__(self):
        return f"PickledRobot(<{len(self.data)} bytes>)"


def as_description(robot):
    """Something that rebuilds ``robot`` on a worker (``.build()``, a stable ``.key``): a
    :class:`RobotDescription` or a :class:`~drake_topt.robot_spec.RobotSpec` as it is; a model
    string (bundled name, path or URDF text) as a description; a loaded
    :class:`~drake_topt.robot.Robot` (from a file, URDF text, a bundled model or a description,
    overrides included) as its pickle (:class:`PickledRobot`).

    Raises:
        ValueError: anything else, or a ``Robot`` that cannot be pickled (made with
            ``Robot.from_plant`` without ``add_model=``).
    """
    from drake_topt.robot import Robot
    from drake_topt.robot import RobotSpec

    if isinstance(robot, (RobotDescription, RobotSpec, PickledRobot)):
        return robot  # each rebuilds on a worker (.build()) and has a stable .key
    if isinstance(robot, (str, Path)):
        return RobotDescription(str(robot))
    if isinstance(robot, Robot):
        try:
            return PickledRobot.of(robot)
        except TypeError as e:
            raise ValueError(f"robot {robot.name!r} cannot travel to the workers: {e}") from None
    raise ValueError(f"robot must be a RobotDescription, a model name, a URDF path or text, or a "
                     f"drake_topt Robot; got {type(robot).__name__}")


def description_size(description) -> int:
    """About how many bytes ``description`` weighs when it travels (to scatter the big ones)."""
    size = getattr(description, "size", None)
    return size if isinstance(size, int) else len(description.model)


_CACHE: "collections.OrderedDict[str, object]" = collections.OrderedDict()
_LOCK = threading.Lock()
_BUILDS = collections.Counter()


def cached_robot(description):
    """The robot of ``description``, built at most once per process (LRU of :data:`CACHE_SIZE`).

    Returns:
        the :class:`~drake_topt.robot.Robot` (shared: treat it as read-only, as ``plan`` does).
    """
    key = description.key
    with _LOCK:
        robot = _CACHE.get(key)
        if robot is not None:
            _CACHE.move_to_end(key)
            return robot
    robot = description.build()
    with _LOCK:
        _BUILDS[key] += 1
        _CACHE[key] = robot
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
    return robot


def build_count(description) -> int:
    """How often this process has built ``description`` (1 after the first use while cached)."""
    return _BUILDS[description.key]
