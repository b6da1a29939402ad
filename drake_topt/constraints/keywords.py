"""The ``plan()`` keyword vocabulary, each keyword building its constraint family."""

from __future__ import annotations

from drake_topt.constraints.acceleration import AccelerationLimits
from drake_topt.constraints.cartesian_speed import CartesianSpeedLimit
from drake_topt.constraints.jerk import JerkPenalty
from drake_topt.constraints.motor_torque import MotorTorqueLimits
from drake_topt.constraints.torque import TorqueLimits
from drake_topt.constraints.torque_rate import TorqueRateLimits
from drake_topt.constraints.velocity import VelocityLimits
from drake_topt.validation import nonnegative

__all__ = ["families_from_keywords", "LIMIT_KEYWORDS"]

#: The limit keywords of ``plan()`` and their defaults (``None``: the family is off).
LIMIT_KEYWORDS = {
    "torque_lower": None, "torque_upper": None, "velocity_limits": "model",
    "acceleration_limits": None, "acceleration_ramp": None, "jerk_weight": 0.0,
    "cartesian_speed_limit": None, "cartesian_frame": None, "motor_torque_limits": None,
    "torque_rate_limits": None,
}


def families_from_keywords(robot, *, torque_lower=None, torque_upper=None, velocity_limits="model",
                           acceleration_limits=None, acceleration_ramp=None,
                           jerk_weight: float = 0.0, cartesian_speed_limit=None,
                           cartesian_frame=None, motor_torque_limits=None,
                           torque_rate_limits=None) -> list:
    """The families that ``plan()``'s limit keywords describe (see :func:`drake_topt.plan`).

    The torque family is there (the robot's effort limits unless ``torque_lower`` /
    ``torque_upper`` say otherwise) unless the robot is massless (``Robot.massless``, a
    kinematics-only model loaded with ``allow_massless=True``: torque-limited planning means
    nothing there, so the plan is limited by speeds and accelerations only); the joint velocity
    family is there unless ``velocity_limits=None`` or the model has no finite velocity limit.
    """
    families = []
    if getattr(robot, "massless", False):
        if torque_lower is not None or torque_upper is not None:
            raise ValueError(f"robot {robot.name!r} is massless (a kinematics-only model): torque "
                             "limits mean nothing there; plan with velocity_limits and "
                             "acceleration_limits")
    else:
        families.append(TorqueLimits(robot, torque_lower, torque_upper))
    if motor_torque_limits is not None:
        if isinstance(motor_torque_limits, str):
            raise ValueError("motor_torque_limits must be None or an array of one positive number "
                             "per joint (N m, motor side); the URDF's effort limits are link "
                             "side, and their motor-side image (robot.motor_torque_upper) is the "
                             f"torque band itself, got {motor_torque_limits!r}")
        families.append(MotorTorqueLimits(robot, motor_torque_limits))
    if velocity_limits is not None:
        velocity = VelocityLimits(robot, velocity_limits)
        if not velocity.unlimited:
            families.append(velocity)
    if cartesian_speed_limit is not None:
        families.append(CartesianSpeedLimit(robot, cartesian_speed_limit, frame=cartesian_frame))
    elif cartesian_frame is not None:
        raise ValueError("cartesian_frame is given but cartesian_speed_limit is None")
    jerk_weight = nonnegative(jerk_weight, "jerk_weight (lambda)")
    if acceleration_limits is None:
        if acceleration_ramp is not None:
            raise ValueError("acceleration_ramp shapes the acceleration limits: give "
                             "acceleration_limits too (e.g. drake_topt.planner.PAPER_SMOOTH)")
        if jerk_weight > 0:
            raise ValueError("jerk_weight > 0 needs acceleration_limits: the jerk penalty "
                             "(14)-(15) normalizes each joint's acceleration change by its limit "
                             "qdd_max")
    else:
        acceleration = AccelerationLimits(robot, acceleration_limits, acceleration_ramp)
        families.append(acceleration)
        if jerk_weight > 0:
            families.append(JerkPenalty(robot, jerk_weight, acceleration.qdd_max))
    if torque_rate_limits is not None:
        families.append(TorqueRateLimits(robot, torque_rate_limits))
    return families
