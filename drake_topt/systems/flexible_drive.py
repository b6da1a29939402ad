"""A flexible-joint drive: motor inertia, gearbox and a joint spring/damper, per joint.

Per joint i (all arrays shape ``(n,)``, in the plant's velocity order)::

    tau_s = K (theta / r - q) + D (theta_dot / r - q_dot)         N m, link side (to the plant)
    J_m theta_ddot = u - tau_s / r - b_m theta_dot                 motor side

with ``theta`` the motor angle (rad, motor side), ``q`` the link angle (rad, link side), ``r`` the
gear ratio (``theta = r q`` for a rigid drive), ``K`` / ``D`` the joint stiffness and damping (link
side), ``J_m`` the rotor inertia and ``b_m`` the motor viscous friction (motor side). This is the
joint flexibility the paper's simulator adds to model (1) (Section IV.A). Because the motor inertia
lives here, the ``MultibodyPlant`` driven by this system must *not* also reflect it into ``M``
(``Robot.make_plant(reflected_inertia=False)``).

Both equations are linear, so the drive is built from Drake's C++ primitives (a ``LinearSystem``
for the motors, a ``MatrixGain`` for the spring torque, two ``Multiplexer`` s): no Python runs when
the simulator evaluates it, which made the bundled closed loop several times faster than the same
equations in a Python ``LeafSystem``.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

__all__ = ["FlexibleJointDrive"]


def _vector(name: str, value, n: int | None, *, positive: bool = False,
            nonnegative: bool = False) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if n is not None and arr.shape != (n,):
        raise ValueError(f"{name} must have {n} entries (one per joint), got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr) | ((arr <= 0) if positive else False)
                         | ((arr < 0) if nonnegative else False))
    if bad.size:
        need = "finite and > 0" if positive else ("finite and >= 0" if nonnegative else "finite")
        raise ValueError(f"{name}[{bad[0]}] must be {need}, got {arr[bad[0]]}")
    return arr


class FlexibleJointDrive(Diagram):
    """Motors behind elastic gearboxes, one per joint, vectorized over the joints.

    .. pydrake_system::

        name: FlexibleJointDrive
        input_ports:
        - motor_torque
        - link_state
        output_ports:
        - actuation
        - motor_state

    Ports (n = number of joints):

    - ``motor_torque``: u, shape (n,), N m, motor side.
    - ``link_state``: [q, q_dot], shape (2n,), rad and rad/s, link side (a ``MultibodyPlant``'s
      state output).
    - ``actuation``: tau_s, shape (n,), N m, link side (to the plant's actuation input). Depends on
      the state and on ``link_state``, not on ``motor_torque``.
    - ``motor_state``: [theta, theta_dot], shape (2n,), rad and rad/s, motor side. Depends on the
      state only.

    Continuous state: [theta, theta_dot], shape (2n,), motor side.

    Neither output depends on ``motor_torque``, so a controller that reads ``motor_state`` and
    writes ``motor_torque`` forms no algebraic loop.

    Inside, a Drake ``Diagram`` (all C++): a ``LinearSystem`` ``motors`` with state
    [theta, theta_dot], input [u, q, q_dot] and output [theta, theta_dot] (no feedthrough), and a
    ``MatrixGain`` ``spring`` mapping [theta, theta_dot, q, q_dot] to tau_s.

    Args:
        gear_ratio: r, shape (n,), motor angle per link angle (> 0).
        motor_inertia: J_m, shape (n,), kg m^2, motor side (> 0).
        stiffness: K, shape (n,), N m/rad, link side (> 0).
        damping: D, shape (n,), N m s/rad, link side (>= 0).
        motor_viscous: b_m, shape (n,), N m s/rad, motor side (>= 0); zeros by default.
    """

    def __init__(self, *, gear_ratio, motor_inertia, stiffness, damping, motor_viscous=None):
        from pydrake.systems.primitives import LinearSystem, MatrixGain, Multiplexer

        super().__init__()
        self.gear_ratio = _vector("gear_ratio", gear_ratio, None, positive=True)
        n = self.gear_ratio.size
        self.num_joints = n
        self.motor_inertia = _vector("motor_inertia", motor_inertia, n, positive=True)
        self.stiffness = _vector("stiffness", stiffness, n, positive=True)
        self.damping = _vector("damping", damping, n, nonnegative=True)
        self.motor_viscous = (np.zeros(n) if motor_viscous is None else
                              _vector("motor_viscous", motor_viscous, n, nonnegative=True))

        r, J, K, D, b = (self.gear_ratio, self.motor_inertia, self.stiffness, self.damping,
                         self.motor_viscous)
        I, Z = np.eye(n), np.zeros((n, n))
        # tau_s = S_m [theta, theta_dot] + S_l [q, q_dot]
        S_m = np.hstack([np.diag(K / r), np.diag(D / r)])
        S_l = np.hstack([np.diag(-K), np.diag(-D)])
        # theta_ddot = (u - tau_s / r - b theta_dot) / J
        A = np.block([[Z, I], [np.diag(-K / (r ** 2 * J)), np.diag(-(D / r ** 2 + b) / J)]])
        B = np.block([[Z, Z, Z], [np.diag(1.0 / J), np.diag(K / (r * J)), np.diag(D / (r * J))]])
        C = np.eye(2 * n)
        D_ff = np.zeros((2 * n, 3 * n))

        builder = DiagramBuilder()
        motor_inputs = builder.AddNamedSystem("motor_inputs", Multiplexer([n, 2 * n]))
        motors = builder.AddNamedSystem("motors", LinearSystem(A, B, C, D_ff))
        spring_inputs = builder.AddNamedSystem("spring_inputs", Multiplexer([2 * n, 2 * n]))
        spring = builder.AddNamedSystem("spring", MatrixGain(np.hstack([S_m, S_l])))
        builder.Connect(motor_inputs.get_output_port(0), motors.get_input_port())
        builder.Connect(motors.get_output_port(), spring_inputs.get_input_port(0))
        builder.Connect(spring_inputs.get_output_port(0), spring.get_input_port())
        builder.ExportInput(motor_inputs.get_input_port(0), "motor_torque")
        link_state = builder.ExportInput(motor_inputs.get_input_port(1), "link_state")
        builder.ConnectInput(link_state, spring_inputs.get_input_port(1))
        builder.ExportOutput(spring.get_output_port(), "actuation")
        builder.ExportOutput(motors.get_output_port(), "motor_state")
        builder.BuildInto(self)
        self.set_name("flexible_drive")

        self.motor_torque_input = self.GetInputPort("motor_torque")
        self.link_state_input = self.GetInputPort("link_state")
        self.actuation_output = self.GetOutputPort("actuation")
        self.motor_state_output = self.GetOutputPort("motor_state")

    # ------------------------------------------------------------------ helpers
    def spring_torque(self, motor_state, link_state) -> np.ndarray:
        """tau_s = K (theta / r - q) + D (theta_dot / r - q_dot), shape (n,), N m, link side."""
        n = self.num_joints
        motor_state = np.asarray(motor_state, dtype=float)
        link_state = np.asarray(link_state, dtype=float)
        r = self.gear_ratio
        return (self.stiffness * (motor_state[:n] / r - link_state[:n])
                + self.damping * (motor_state[n:] / r - link_state[n:]))

    def set_motor_state(self, context, theta, theta_dot) -> None:
        """Set [theta, theta_dot] (rad, rad/s, motor side, shape (n,) each) in this system's
        context."""
        n = self.num_joints
        x = np.concatenate([_vector("theta", theta, n), _vector("theta_dot", theta_dot, n)])
        context.SetContinuousState(x)
