"""The ``plan()`` keyword vocabulary: one registry of the keyword families.

:data:`KEYWORD_FAMILIES` is the one table of the families that ``plan()``'s limit keywords build:
per family its name, its keywords with their defaults, and the builder that makes the family
from them. Everything else that lists the keywords is derived from it (:data:`LIMIT_KEYWORDS`,
:func:`families_from_keywords`, ``planner._FAMILY_KEYWORDS``, ``config._LIMIT_FIELDS`` and the
problem file's list-to-array conversion) or checked against it by ``tests/constraints/test_registry.py``
(``plan()``'s signature and docstring, :class:`~drake_topt.problem_file.PlanProblem`'s fields,
``config.EXAMPLE``, the verification's figure fields and the README's keyword table).

A new keyword family is one :class:`KeywordFamily` entry here, plus its keywords in those places.
"""

from __future__ import annotations

import dataclasses
import typing

from drake_topt.constraints.acceleration import AccelerationLimits
from drake_topt.constraints.cartesian_speed import CartesianSpeedLimit
from drake_topt.constraints.jerk import JerkPenalty
from drake_topt.constraints.jerk_limits import JerkLimits
from drake_topt.constraints.motor_torque import MotorTorqueLimits
from drake_topt.constraints.torque import TorqueLimits
from drake_topt.constraints.torque_rate import TorqueRateLimits
from drake_topt.constraints.velocity import VelocityLimits
from drake_topt.validation import nonnegative

__all__ = ["families_from_keywords", "LIMIT_KEYWORDS", "KEYWORD_FAMILIES", "KeywordFamily",
           "limit_keywords", "family_keywords", "array_keywords"]


@dataclasses.dataclass(frozen=True)
class KeywordFamily:
    """One family that ``plan()``'s limit keywords build.

    Attributes:
        name: the family's name (its ``ConstraintFamily.name``, its key in
            ``verification.checks``); a family of this name in ``plan(constraints=...)``
            replaces the keyword's family when its keywords are left at their defaults.
        family: the class name of the family (the README's and the docs' tables name it).
        keywords: the keywords and their defaults, in ``plan()``'s order.
        build: ``build(robot, values, built) -> list`` of families (empty: the family is off);
            ``values`` has every limit keyword's value, ``built`` the families built by the
            entries before this one, by name. Raises ``ValueError`` for bad or inconsistent
            values.
        array_keywords: the keywords whose list values in a problem file become float arrays.
        ratio_field: the :class:`~drake_topt.verification.Verification` field that carries the
            family's check ratio (``None``: none).
        figure_fields: the :class:`~drake_topt.verification.Verification` fields its figures fill.
    """

    name: str
    family: str
    keywords: dict
    build: typing.Callable
    array_keywords: tuple = ()
    ratio_field: str | None = None
    figure_fields: tuple = ()


def _torque(robot, values, built):
    lower, upper = values["torque_lower"], values["torque_upper"]
    if getattr(robot, "massless", False):
        if lower is not None or upper is not None:
            raise ValueError(f"robot {robot.name!r} is massless (a kinematics-only model): torque "
                             "limits mean nothing there; plan with velocity_limits and "
                             "acceleration_limits")
        return []
    return [TorqueLimits(robot, lower, upper)]


def _motor_torque(robot, values, built):
    limits = values["motor_torque_limits"]
    if limits is None:
        return []
    if isinstance(limits, str):
        raise ValueError("motor_torque_limits must be None or an array of one positive number "
                         "per joint (N m, motor side); the URDF's effort limits are link "
                         "side, and their motor-side image (robot.motor_torque_upper) is the "
                         f"torque band itself, got {limits!r}")
    return [MotorTorqueLimits(robot, limits)]


def _velocity(robot, values, built):
    if values["velocity_limits"] is None:
        return []
    velocity = VelocityLimits(robot, values["velocity_limits"])
    return [] if velocity.unlimited else [velocity]


def _cartesian_speed(robot, values, built):
    limit, frame = values["cartesian_speed_limit"], values["cartesian_frame"]
    if limit is not None:
        return [CartesianSpeedLimit(robot, limit, frame=frame)]
    if frame is not None:
        raise ValueError("cartesian_frame is given but cartesian_speed_limit is None")
    return []


def _acceleration(robot, values, built):
    limits, ramp = values["acceleration_limits"], values["acceleration_ramp"]
    jerk_weight = nonnegative(values["jerk_weight"], "jerk_weight (lambda)")
    if limits is not None:
        return [AccelerationLimits(robot, limits, ramp)]
    if ramp is not None:
        raise ValueError("acceleration_ramp shapes the acceleration limits: give "
                         "acceleration_limits too (e.g. drake_topt.planner.PAPER_SMOOTH)")
    if jerk_weight > 0:
        raise ValueError("jerk_weight > 0 needs acceleration_limits: the jerk penalty "
                         "(14)-(15) normalizes each joint's acceleration change by its limit "
                         "qdd_max")
    return []


def _jerk(robot, values, built):
    # jerk_weight is validated (and a penalty without acceleration limits refused) above.
    weight = nonnegative(values["jerk_weight"], "jerk_weight (lambda)")
    if weight > 0 and "acceleration" in built:
        return [JerkPenalty(robot, weight, built["acceleration"].qdd_max)]
    return []


def _torque_rate(robot, values, built):
    rate = values["torque_rate_limits"]
    return [] if rate is None else [TorqueRateLimits(robot, rate)]


def _jerk_limits(robot, values, built):
    jerk = values["jerk_limits"]
    return [] if jerk is None else [JerkLimits(robot, jerk)]


#: The keyword families, in the order they are built (and appear in ``result.constraints``).
KEYWORD_FAMILIES: list[KeywordFamily] = [
    KeywordFamily("torque", "TorqueLimits", {"torque_lower": None, "torque_upper": None},
                  _torque, array_keywords=("torque_lower", "torque_upper")),
    KeywordFamily("motor_torque", "MotorTorqueLimits", {"motor_torque_limits": None},
                  _motor_torque, array_keywords=("motor_torque_limits",)),
    KeywordFamily("velocity", "VelocityLimits", {"velocity_limits": "model"}, _velocity,
                  array_keywords=("velocity_limits",), ratio_field="max_velocity_ratio"),
    KeywordFamily("cartesian_speed", "CartesianSpeedLimit",
                  {"cartesian_speed_limit": None, "cartesian_frame": None}, _cartesian_speed,
                  ratio_field="max_cartesian_speed_ratio",
                  figure_fields=("max_cartesian_speed",)),
    KeywordFamily("acceleration", "AccelerationLimits",
                  {"acceleration_limits": None, "acceleration_ramp": None}, _acceleration,
                  array_keywords=("acceleration_limits",), ratio_field="max_acceleration_ratio"),
    KeywordFamily("jerk", "JerkPenalty", {"jerk_weight": 0.0}, _jerk,
                  figure_fields=("jerk_penalty",)),
    KeywordFamily("torque_rate", "TorqueRateLimits", {"torque_rate_limits": None},
                  _torque_rate, array_keywords=("torque_rate_limits",),
                  ratio_field="max_torque_rate_ratio"),
    KeywordFamily("jerk_limit", "JerkLimits", {"jerk_limits": None}, _jerk_limits,
                  array_keywords=("jerk_limits",), ratio_field="max_jerk_ratio"),
]


def limit_keywords(registry=None) -> dict:
    """Every limit keyword and its default (``None``: the family is off)."""
    return {k: v for entry in (registry or KEYWORD_FAMILIES) for k, v in entry.keywords.items()}


def family_keywords(registry=None) -> dict:
    """Family name -> the keywords that build it."""
    return {entry.name: tuple(entry.keywords) for entry in (registry or KEYWORD_FAMILIES)}


def array_keywords(registry=None) -> tuple:
    """The keywords whose list values in a problem file become float arrays."""
    return tuple(k for entry in (registry or KEYWORD_FAMILIES) for k in entry.array_keywords)


#: The limit keywords of ``plan()`` and their defaults (``None``: the family is off).
LIMIT_KEYWORDS = limit_keywords()


def families_from_keywords(robot, **keywords) -> list:
    """The families that ``plan()``'s limit keywords describe (see :func:`drake_topt.plan`;
    the keywords and their defaults: :data:`LIMIT_KEYWORDS`, built by :data:`KEYWORD_FAMILIES`).

    The torque family is there (the robot's effort limits unless ``torque_lower`` /
    ``torque_upper`` say otherwise) unless the robot is massless (``Robot.massless``, a
    kinematics-only model loaded with ``allow_massless=True``: torque-limited planning means
    nothing there, so the plan is limited by speeds and accelerations only); the joint velocity
    family is there unless ``velocity_limits=None`` or the model has no finite velocity limit.
    """
    defaults = limit_keywords()
    unknown = sorted(set(keywords) - set(defaults))
    if unknown:
        raise TypeError(f"families_from_keywords() got unexpected keyword argument(s) {unknown}; "
                        f"the limit keywords are {list(defaults)}")
    values = {**defaults, **keywords}
    families, built = [], {}
    for entry in KEYWORD_FAMILIES:
        for fam in entry.build(robot, values, built):
            families.append(fam)
            built[fam.name] = fam
    return families
