"""Drake systems of the closed-loop simulator, one per module (small ``Diagram`` s of Drake's C++
primitives, so that no Python runs when the simulator evaluates them).

The systems know nothing about planning: they take plain per-joint arrays, so they can be composed
into any diagram (see :func:`drake_topt.simulation.add_flexible_robot`).
"""

from drake_topt.systems.coulomb_friction import CoulombFriction
from drake_topt.systems.flexible_drive import FlexibleJointDrive

__all__ = ["FlexibleJointDrive", "CoulombFriction"]
