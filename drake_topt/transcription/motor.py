"""Motor-side torque limits |tau_i / r_i| <= u_max_i (N m, motor side).

The motor torque of a geared joint is the link torque divided by the gear ratio r_i (the reflected
rotor inertia is already in M, so tau of (2) is what the motor delivers through the gearbox). The
limit is therefore a link-side torque band of half-width |r_i| u_max_i: the torque family's rows,
with another band and name, measured on the motor side.
"""

from __future__ import annotations

import numpy as np

from drake_topt.transcription.family import band_check
from drake_topt.transcription.torque import TorqueLimits

__all__ = ["MotorTorqueLimits"]


class MotorTorqueLimits(TorqueLimits):
    """|tau_i| / |r_i| <= u_max_i.

    Args:
        u_max: shape (n,), N m motor side, > 0.
        gear_ratio: shape (n,), r_i (motor angle per link angle), nonzero.
        coulomb, midpoints: as :class:`~drake_topt.transcription.torque.TorqueLimits`.
    """

    def __init__(self, u_max, gear_ratio, *, coulomb=None, midpoints: bool = True,
                 name: str = "motor_torque", mid_dynamics=None):
        self.u_max = np.asarray(u_max, float)
        self.ratio = np.abs(np.asarray(gear_ratio, float))
        super().__init__(-self.u_max * self.ratio, self.u_max * self.ratio, coulomb=coulomb,
                         midpoints=midpoints, name=name, mid_dynamics=mid_dynamics)

    def measure(self, motion, labels):
        """Dense check of the full-model torque, converted to the motor side."""
        return band_check(self.name, motion.tau / self.ratio, -self.u_max, self.u_max, motion.s,
                          motion.t, labels)
