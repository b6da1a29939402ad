"""Drake systems of the closed-loop simulator, one per module (small ``Diagram`` s of Drake's C++
primitives where the equations allow, so that no Python runs when the simulator steps them).

The systems know nothing about planning: they take plain per-joint arrays, so they can be composed
into any diagram (see :func:`drake_topt.simulation.add_flexible_robot`).
"""

from drake_topt.systems.coulomb_friction import CoulombFriction
from drake_topt.systems.divergence_monitor import DivergenceMonitor
from drake_topt.systems.flexible_arm import FlexibleJointArm
from drake_topt.systems.flexible_drive import FlexibleJointDrive
from drake_topt.systems.motor_servo import MotorServo

__all__ = ["FlexibleJointArm", "FlexibleJointDrive", "CoulombFriction", "MotorServo",
           "DivergenceMonitor"]
