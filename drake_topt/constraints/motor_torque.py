"""Motor-side torque limits |tau_i / r_i| <= u_max_i (N m, motor side).

The motor torque of a geared joint is the link torque divided by the gear ratio r_i (the reflected
rotor inertia is already in M, so tau of (2) is what the motor delivers through the gearbox). The
limit is therefore a link-side torque band of half-width |r_i| u_max_i: the torque family's rows,
with another band and name, measured on the motor side.
"""

from __future__ import annotations

import numpy as np

from drake_topt.constraints.base import joint_vector
from drake_topt.constraints.torque import TorqueLimits

__all__ = ["MotorTorqueLimits"]


class MotorTorqueLimits(TorqueLimits):
    """|tau_i| / |r_i| <= u_max_i.

    Args:
        robot: the :class:`~drake_topt.robot.Robot` (its gear ratios r_i must be nonzero).
        u_max: shape (n,), N m motor side, > 0. The URDF's effort limits are link side; their
            motor-side image (``robot.motor_torque_upper``) is the torque band itself, so there is
            no "model" default here.
    """

    name = "motor_torque"
    builtin_per_joint = True
    toppra_torque = False  # the motor-side band is not the link-side one Toppra reports
    unit = "N m, motor side"

    def __init__(self, robot, u_max, *, name: str = "motor_torque"):
        self.u_max = joint_vector(robot, u_max, "motor_torque_limits", positive=True)
        if np.any(robot.gear_ratio == 0):
            raise ValueError("motor_torque_limits need nonzero gear ratios")
        self.ratio = np.abs(np.asarray(robot.gear_ratio, float))
        super().__init__(robot, -self.u_max * self.ratio, self.u_max * self.ratio, name=name)

    def _band(self, motion):
        """The full-model torque converted to the motor side, against +-u_max."""
        return motion.tau / self.ratio, -self.u_max, self.u_max

    def describe(self) -> dict:
        return {"u_max_Nm_motor_side": self.u_max.tolist()}

    def add_to_toppra(self, toppra, discretization) -> None:
        toppra.AddJointTorqueLimit(self.lower, self.upper, discretization)
