"""Robots as recipes that travel to workers and are built there once.

A robot travels as a :class:`~drake_topt.robot.RobotSpec` (the one robot record: bundled name,
model file path or URDF text, and the overrides of ``Robot.from_file`` under their own names),
or, for a robot already loaded, as its pickle (:class:`PickledRobot`: a robot pickles to itself,
overrides included). The ``MultibodyPlant`` never travels. :func:`cached_robot` builds each recipe
once per process (each Dask worker process keeps its own small cache).

``RobotDescription(model, overrides)`` is the deprecated name of that record (with the old
override names ``torque_upper``, ...): it returns the equivalent ``RobotSpec``.
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import pickle
import threading
from pathlib import Path

import numpy as np

from drake_topt._deprecation import warn_deprecated
from drake_topt.robot import OVERRIDES, RobotSpec

__all__ = ["RobotDescription", "PickledRobot", "OVERRIDES", "as_description", "cached_robot"]

#: Robots kept per process (the least recently used is dropped beyond this).
CACHE_SIZE = 16

#: Removal date of ``RobotDescription`` (use ``RobotSpec``).
ROBOT_DESCRIPTION_REMOVAL = "2027-06-01"

_OLD_OVERRIDES = ("tool_frame", "coulomb", "torque_lower", "torque_upper", "velocity_lower",
                  "velocity_upper")


def _symmetric(overrides: dict, what: str):
    """``{what}_lower/_upper`` of the old vocabulary as one symmetric limit (or None)."""
    lower, upper = overrides.get(f"{what}_lower"), overrides.get(f"{what}_upper")
    if lower is None and upper is None:
        return None
    if upper is None:
        return (-np.asarray(lower, dtype=float)).tolist()
    if lower is not None:
        lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if lo.shape != hi.shape or not np.array_equal(lo, -hi):
            raise ValueError(f"RobotDescription overrides {what}_lower and {what}_upper are not "
                             f"symmetric: a robot's limits are symmetric (RobotSpec "
                             f"{what}_limits=); give plan() torque_lower=/torque_upper= for an "
                             f"asymmetric torque band")
    return np.asarray(upper, dtype=float).tolist()


def RobotDescription(model, overrides: dict | None = None) -> RobotSpec:  # noqa: N802
    """Deprecated: use :class:`~drake_topt.robot.RobotSpec` (``RobotSpec(model=...,
    torque_limits=..., coulomb=..., tool_frame=...)``). Returns that spec.

    Args:
        model: a bundled model name, a URDF file path, or the URDF text itself.
        overrides: the old names: ``tool_frame``, ``coulomb`` and symmetric
            ``torque_lower/upper``, ``velocity_lower/upper`` (N m, rad/s, link side).

    Raises:
        ValueError: an empty model, an unknown override name or asymmetric limits (say which
            replaced them).
    """
    warn_deprecated("RobotDescription(model, overrides) is deprecated; use "
                    "drake_topt.robot.RobotSpec(model=..., torque_limits=..., velocity_limits=..., "
                    "coulomb=..., tool_frame=...) instead.", date=ROBOT_DESCRIPTION_REMOVAL)
    overrides = {} if overrides is None else overrides
    if not isinstance(overrides, dict):
        raise ValueError(f"RobotDescription overrides must be a dict, got "
                         f"{type(overrides).__name__}")
    unknown = sorted(set(overrides) - set(_OLD_OVERRIDES))
    if unknown:
        raise ValueError(f"unknown robot override(s) {unknown}; allowed: {list(_OLD_OVERRIDES)} "
                         f"(RobotSpec takes {list(OVERRIDES)})")
    fields = {}
    for what in ("torque", "velocity"):
        value = _symmetric(overrides, what)
        if value is not None:
            fields[f"{what}_limits"] = value
    if overrides.get("coulomb") is not None:
        fields["coulomb"] = overrides["coulomb"]
    if overrides.get("tool_frame"):
        fields["tool_frame"] = overrides["tool_frame"]
    if not isinstance(model, (str, Path)) or not str(model).strip():
        raise ValueError(f"RobotDescription.model must be a bundled name, a URDF path or URDF "
                         f"text, got {model!r}")
    return RobotSpec(model=str(model), **fields)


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
    :class:`~drake_topt.robot.RobotSpec` as it is; a model string (bundled name, path or URDF
    text) as a spec; a loaded :class:`~drake_topt.robot.Robot` (from a file, URDF text, a bundled
    model or a spec, overrides included) as its pickle (:class:`PickledRobot`).

    Raises:
        ValueError: anything else, or a ``Robot`` that cannot be pickled (made with
            ``Robot.from_plant`` without ``add_model=``).
    """
    from drake_topt.robot import Robot

    if isinstance(robot, (RobotSpec, PickledRobot)):
        return robot  # each rebuilds on a worker (.build()) and has a stable .key
    if isinstance(robot, (str, Path)):
        return RobotSpec(model=str(robot))
    if isinstance(robot, Robot):
        try:
            return PickledRobot.of(robot)
        except TypeError as e:
            raise ValueError(f"robot {robot.name!r} cannot travel to the workers: {e}") from None
    raise ValueError(f"robot must be a RobotSpec, a model name, a URDF path or text, or a "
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
