"""Constraint families: one module per kind of limit, all following
:class:`~drake_topt.constraints.base.ConstraintFamily`.

=========================  ============================================  ======================
family                     limit                                         ``plan()`` keyword
=========================  ============================================  ======================
:class:`TorqueLimits`      link-side joint torque of model (1), N m       ``torque_lower/upper``
:class:`MotorTorqueLimits` motor-side torque tau / r, N m                 ``motor_torque_limits``
:class:`VelocityLimits`    joint speed, rad/s                             ``velocity_limits``
:class:`CartesianSpeedLimit` speed of a frame's origin, m/s               ``cartesian_speed_limit``
:class:`AccelerationLimits` joint acceleration with a ramp, rad/s^2 (13)  ``acceleration_limits``
:class:`JerkPenalty`       total-jerk cost (14)-(15)                      ``jerk_weight``
:class:`TorqueRateLimits`  joint torque rate, N m/s, link side            ``torque_rate_limits``
:class:`JerkLimits`        joint jerk, rad/s^3 (a hard limit)            ``jerk_limits``
=========================  ============================================  ======================

Each is built from user-level data and validated in its constructor; ``plan(robot, path,
constraints=[...])`` takes families built by hand (including user-written ones) beside those the
keywords build (:func:`families_from_keywords`). The keyword families, their keywords, defaults
and builders are one registry, :data:`drake_topt.constraints.keywords.KEYWORD_FAMILIES`; what
the planner asks of a family (a C2 path, a ramp, a jerk cost, one value per joint, the Toppra
torque band) it reads from the family's attributes (:class:`ConstraintFamily`), never its type.
"""

from drake_topt.constraints.base import ConstraintFamily, LimitCheck, PathData, band_check
from drake_topt.constraints.ramps import LinearRamp, PowerRamp
from drake_topt.constraints.torque import TorqueLimits
from drake_topt.constraints.motor_torque import MotorTorqueLimits
from drake_topt.constraints.velocity import VelocityLimits
from drake_topt.constraints.cartesian_speed import CartesianSpeedLimit
from drake_topt.constraints.acceleration import AccelerationLimits, acceleration_profile
from drake_topt.constraints.jerk import JerkPenalty, jerk_figures
from drake_topt.constraints.torque_rate import TorqueRateLimits
from drake_topt.constraints.jerk_limits import JerkLimits
from drake_topt.constraints.keywords import families_from_keywords

__all__ = ["ConstraintFamily", "LimitCheck", "PathData", "band_check", "LinearRamp", "PowerRamp",
           "TorqueLimits", "MotorTorqueLimits", "VelocityLimits", "CartesianSpeedLimit",
           "AccelerationLimits", "acceleration_profile", "JerkPenalty", "jerk_figures",
           "TorqueRateLimits", "JerkLimits", "families_from_keywords"]
