"""Smoothed Coulomb friction, link side, as a generalized force for a ``MultibodyPlant``.

Drake's URDF parser ignores ``<dynamics friction>`` and a continuous ``MultibodyPlant`` has no
joint Coulomb friction, so this system supplies the ``Fc sgn(q')`` term of model (1)::

    tau_f = -Fc tanh(q_dot / v_eps)                                 N m, link side

The discontinuous sign is replaced by ``tanh`` because an ODE integrator cannot step across a
discontinuous right-hand side with error control (it shrinks its step to nothing at every velocity
reversal, and chatters around ``q_dot = 0``). ``tanh`` differs from ``sgn`` by less than 0.1 % once
``|q_dot| > 4 v_eps``, and equals the planner's ``sgn(0) = 0`` at rest. The price is stiffness: near
rest the term acts like a viscous damper of ``Fc / v_eps`` (N m s/rad), so a smaller ``v_eps`` is
more faithful but needs smaller steps. ``v_eps = 1e-3`` rad/s is well below any speed of interest on
a planned motion. The smoothed model has no stiction (a body under a load below ``Fc`` creeps at
about ``v_eps * artanh(load / Fc)``).

The term is evaluated by Drake's ``SymbolicVectorSystem`` (C++), not in Python: it is evaluated
at every derivative evaluation of the simulator, where a Python ``LeafSystem`` cost more than the
whole rest of the diagram.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

__all__ = ["CoulombFriction"]


class CoulombFriction(Diagram):
    """Link-side Coulomb friction ``-Fc tanh(q_dot / v_eps)``, vectorized over the joints.

    .. pydrake_system::

        name: CoulombFriction
        input_ports:
        - state
        output_ports:
        - generalized_force

    Ports (n = number of joints):

    - ``state``: [q, q_dot], shape (2n,), rad and rad/s, link side (the plant's state output).
    - ``generalized_force``: shape (n,), N m, link side (to the plant's
      ``applied_generalized_force`` input).

    Inside, a Drake ``Diagram`` holding one ``SymbolicVectorSystem``. That system carries one
    dummy continuous state with zero derivative (it never changes and adds no integration error):
    a stateless ``SymbolicVectorSystem`` aborts when a ``Diagram`` asks it for time derivatives
    (Drake 1.51).

    Args:
        coulomb: Fc, shape (n,), N m, link side (>= 0).
        velocity_smoothing: v_eps, rad/s, link side (> 0); see the module docstring.
    """

    def __init__(self, coulomb, *, velocity_smoothing: float = 1e-3):
        from pydrake.symbolic import MakeVectorVariable, tanh
        from pydrake.systems.primitives import SymbolicVectorSystem

        super().__init__()
        self.coulomb = np.asarray(coulomb, dtype=float).reshape(-1)
        bad = np.flatnonzero(~np.isfinite(self.coulomb) | (self.coulomb < 0))
        if bad.size:
            raise ValueError(f"coulomb[{bad[0]}] must be finite and >= 0, got {self.coulomb[bad[0]]}")
        if not (np.isfinite(velocity_smoothing) and velocity_smoothing > 0):
            raise ValueError(f"velocity_smoothing must be finite and > 0 rad/s, got {velocity_smoothing}")
        self.velocity_smoothing = float(velocity_smoothing)
        n = self.coulomb.size
        self.num_joints = n

        x = MakeVectorVariable(2 * n, "x")
        inv_eps = 1.0 / self.velocity_smoothing
        force = [-float(self.coulomb[i]) * tanh(x[n + i] * inv_eps) for i in range(n)]
        builder = DiagramBuilder()
        z = MakeVectorVariable(1, "z")
        law = builder.AddNamedSystem("tanh_friction", SymbolicVectorSystem(
            state=z, input=x, dynamics=[0.0 * z[0]], output=force))
        builder.ExportInput(law.get_input_port(0), "state")
        builder.ExportOutput(law.get_output_port(0), "generalized_force")
        builder.BuildInto(self)
        self.set_name("coulomb_friction")
        self.state_input = self.GetInputPort("state")
        self.generalized_force_output = self.GetOutputPort("generalized_force")
