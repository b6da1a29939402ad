"""A watchdog that stops a closed-loop simulation once the loop has run away."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

__all__ = ["DivergenceMonitor"]


class DivergenceMonitor(LeafSystem):
    """Fails a periodic event (so ``Simulator.AdvanceTo`` throws) when tracking has diverged.

    .. pydrake_system::

        name: DivergenceMonitor
        input_ports:
        - desired_position
        - link_state
        - motor_state

    Ports (n = number of joints):

    - ``desired_position``: q_d, shape (n,), rad, link side (the planned trajectory).
    - ``link_state``: [q, q_dot], shape (2n,), rad and rad/s, link side (the plant's state).
    - ``motor_state``: [theta, theta_dot], shape (2n,), rad and rad/s, motor side.

    Every ``period`` s it checks that the states are finite and that neither |q_d - q| nor the
    motor's deviation |q_d - theta / r| (expressed link side: an unstable motor loop runs away
    first, filtered from the link by the spring) exceeds ``threshold`` rad. On failure it records
    :attr:`divergence` (``time`` s, ``joint`` name or None, ``message``) and returns a failed
    ``EventStatus``.

    A periodic publish event rather than a per-step ``Simulator`` monitor: the check runs in
    Python, and at every integrator step it cost about a third of the simulation's time.

    Args:
        joint_names: the joints, in the order of the ports' entries.
        gear_ratio: r, shape (n,), motor angle per link angle (> 0).
        threshold: largest tolerated tracking error, rad, link side (> 0).
        period: check period, s (> 0).
    """

    def __init__(self, joint_names, gear_ratio, *, threshold: float, period: float):
        super().__init__()
        self._joint_names = tuple(joint_names)
        n = len(self._joint_names)
        self._gear = np.asarray(gear_ratio, dtype=float).reshape(-1)
        if self._gear.shape != (n,) or not np.all(self._gear > 0):
            raise ValueError(f"gear_ratio must be {n} values > 0, got {gear_ratio}")
        for name, value in (("threshold", threshold), ("period", period)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        self._threshold = float(threshold)
        self._n = n
        self.divergence: dict = {}
        self.desired_position_input = self.DeclareVectorInputPort("desired_position", n)
        self.link_state_input = self.DeclareVectorInputPort("link_state", 2 * n)
        self.motor_state_input = self.DeclareVectorInputPort("motor_state", 2 * n)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._check)

    def _fail(self, **what):
        self.divergence.update(what)
        return EventStatus.Failed(None, what["message"])  # (self: a segfault in pydrake)

    def _check(self, context):
        n, t = self._n, context.get_time()
        x = self.link_state_input.Eval(context)
        theta = self.motor_state_input.Eval(context)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(theta))):
            return self._fail(time=t, joint=None, message="the state became non-finite")
        q_d = self.desired_position_input.Eval(context)
        for what, err in (("link", np.abs(q_d - x[:n])),
                          ("motor (link-side equivalent)", np.abs(q_d - theta[:n] / self._gear))):
            j = int(np.argmax(err))
            if err[j] > self._threshold:
                return self._fail(time=t, joint=self._joint_names[j],
                                  message=f"{what} tracking error {err[j]:.3g} rad > "
                                          f"{self._threshold} rad")
        return EventStatus.Succeeded()
