"""A digital motor servo: PID plus feedforward sampled at the servo rate, zero-order hold, limits.

Per joint (all arrays shape ``(n,)``, motor side), at the sample times ``t_k = k T`` (``T`` the
servo period)::

    e_k  = theta_d(t_k) - theta(t_k),    e'_k = theta_d'(t_k) - theta'(t_k)
    u_k  = u_ff(t_k) + K_P e_k + K_V e'_k + K_I z_k
    z_{k+1} = z_k + T e_k + (T / K_P) (sat(u_{k-1}) - u_{k-1})        (anti-windup)
    u(t) = sat(u_k) for t_k <= t < t_{k+1}                 (zero-order hold)

which is control law (12) of the paper as a drive runs it: the integral by the forward-Euler sum
of a digital controller, the output held between samples, clipped at the motor torque limits
(``sat``, optional). With saturation the integral has back-calculation anti-windup with tracking
time T_i = K_P / K_I (the last term; from the held command, so it adds no algebraic loop):
without it, a time-optimal plan, which leaves the motors no torque reserve, wound the integral
up and the bundled M-16iB left its path by half a metre. Built from Drake's C++ primitives (``MatrixGain``, a discrete
``LinearSystem`` for the PID, ``Adder``, ``ZeroOrderHold``, ``Saturation``): no Python runs in the
loop, and the simulator steps it by its periodic events, not by a hand-written loop.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

__all__ = ["MotorServo"]


class MotorServo(Diagram):
    """Discrete PID + feedforward servo with zero-order hold and (optional) torque saturation.

    .. pydrake_system::

        name: MotorServo
        input_ports:
        - desired_state
        - estimated_state
        - feedforward
        output_ports:
        - control
        - command

    Ports (n = number of joints, everything motor side):

    - ``desired_state``: [theta_d, theta_d_dot], shape (2n,), rad and rad/s.
    - ``estimated_state``: [theta, theta_dot], shape (2n,), rad and rad/s.
    - ``feedforward``: u_ff, shape (n,), N m.
    - ``control``: the applied motor torque sat(u_k), shape (n,), N m, held between samples.
    - ``command``: the unsaturated u_k, shape (n,), N m, held between samples (equal to
      ``control`` without saturation); compare the two to see when the drive saturates.

    Neither output has direct feedthrough from an input (both come from the hold's state), so a
    plant that feeds ``estimated_state`` forms no algebraic loop.

    State: the PID integral z (n, discrete) and the held command (n, discrete), both with period
    ``period``. Call :meth:`initialize_hold` once the rest of the diagram's state is set, so the
    first period applies u_0 instead of zero.

    Args:
        kp, kd, ki: K_P (N m/rad), K_V (N m s/rad), K_I (N m/(rad s)), shape (n,), motor side.
        period: servo period T, s (> 0); 1e-3 for a 1 kHz servo.
        torque_limit: u_max, shape (n,), N m (> 0), or None for an ideal (unsaturated) drive.
    """

    def __init__(self, *, kp, kd, ki, period: float, torque_limit=None):
        from pydrake.systems.primitives import (Adder, LinearSystem, MatrixGain, Multiplexer,
                                                Saturation, ZeroOrderHold)

        super().__init__()
        kp, kd, ki = (np.asarray(g, dtype=float).reshape(-1) for g in (kp, kd, ki))
        n = kp.size
        for name, g in (("kp", kp), ("kd", kd), ("ki", ki)):
            if g.shape != (n,) or not np.all(np.isfinite(g)):
                raise ValueError(f"{name} must be {n} finite gains, got {g}")
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be finite and > 0 s, got {period}")
        if torque_limit is not None:
            torque_limit = np.asarray(torque_limit, dtype=float).reshape(-1)
            if torque_limit.shape != (n,) or not np.all(torque_limit > 0):
                raise ValueError(f"torque_limit must be {n} values > 0 N m, got {torque_limit}")
        self.num_joints = n
        self.period = float(period)
        self.torque_limit = torque_limit
        I, Z = np.eye(n), np.zeros((n, n))

        builder = DiagramBuilder()
        states = builder.AddNamedSystem("states", Multiplexer([2 * n, 2 * n]))
        error = builder.AddNamedSystem("error", MatrixGain(np.hstack([np.eye(2 * n),
                                                                     -np.eye(2 * n)])))
        # input [e, e', excess]: z+ = z + T e + (T / K_P) excess;  y = K_I z + K_P e + K_V e'
        back = np.divide(self.period, kp, out=np.zeros(n), where=(kp > 0) & (ki != 0))
        pid = builder.AddNamedSystem("pid", LinearSystem(
            A=I, B=np.hstack([self.period * I, Z, np.diag(back)]), C=np.diag(ki),
            D=np.hstack([np.diag(kp), np.diag(kd), Z]), time_period=self.period))
        pid_input = builder.AddNamedSystem("pid_input", Multiplexer([2 * n, n]))
        total = builder.AddNamedSystem("feedforward_plus_pid", Adder(2, n))
        hold = builder.AddNamedSystem("command_hold", ZeroOrderHold(self.period, n))
        builder.Connect(states.get_output_port(0), error.get_input_port())
        builder.Connect(error.get_output_port(), pid_input.get_input_port(0))
        builder.Connect(pid_input.get_output_port(0), pid.get_input_port())
        builder.Connect(pid.get_output_port(), total.get_input_port(1))
        builder.Connect(total.get_output_port(), hold.get_input_port())
        builder.ExportInput(states.get_input_port(0), "desired_state")
        builder.ExportInput(states.get_input_port(1), "estimated_state")
        builder.ExportInput(total.get_input_port(0), "feedforward")
        control = hold.get_output_port()
        excess = builder.AddNamedSystem("saturation_excess", Adder(2, n))  # sat(u) - u
        minus = builder.AddNamedSystem("minus_command", MatrixGain(-I))
        builder.Connect(hold.get_output_port(), minus.get_input_port())
        builder.Connect(minus.get_output_port(), excess.get_input_port(1))
        builder.Connect(excess.get_output_port(), pid_input.get_input_port(1))
        if torque_limit is not None:
            limit = builder.AddNamedSystem("torque_limit", Saturation(-torque_limit, torque_limit))
            builder.Connect(hold.get_output_port(), limit.get_input_port())
            control = limit.get_output_port()
        builder.Connect(control, excess.get_input_port(0))
        builder.ExportOutput(control, "control")
        builder.ExportOutput(hold.get_output_port(), "command")
        builder.BuildInto(self)
        self.set_name("motor_servo")
        self._total, self._hold = total, hold
        self.desired_state_input = self.GetInputPort("desired_state")
        self.estimated_state_input = self.GetInputPort("estimated_state")
        self.feedforward_input = self.GetInputPort("feedforward")
        self.control_output = self.GetOutputPort("control")
        self.command_output = self.GetOutputPort("command")

    def initialize_hold(self, context) -> np.ndarray:
        """Set the held command to u_0 computed from the inputs at the context's time.

        ``context`` is this system's context (in a diagram: ``GetMyMutableContextFromRoot``); the
        inputs must be connected or fixed and the upstream state already set. Returns u_0 (N m).
        """
        u0 = np.array(self._total.get_output_port().Eval(
            self.GetSubsystemContext(self._total, context)))
        self._hold.SetVectorState(self.GetMutableSubsystemContext(self._hold, context), u0)
        return u0
