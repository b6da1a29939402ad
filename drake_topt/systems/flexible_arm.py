"""A discrete-time flexible-joint arm: links, joint springs, motors and stick-slip friction, stepped
by one fixed-step scheme that is implicit where the arm is stiff.

Per joint i (link side unless noted; n joints, all per-joint arrays shape ``(n,)``)::

    M(q) q'' + c(q, q') = tau_g(q) + tau_s - Dv q' + tau_f        links (model (1) without J_m r^2)
    tau_s = K (theta / r - q) + D (theta' / r - q')                 joint spring and damper
    J_m theta'' = u - tau_s / r - b_m theta'                        motors, motor side
    |tau_f| <= Fc,  tau_f = -Fc sgn(q') when q' != 0                Coulomb friction with stiction

**The step** (length h, ``substeps`` of them per update period, with the motor torque u held, as
the servo's zero-order hold does): M, c and tau_g are evaluated once per update period, at its
predicted midpoint (q + H q'/2, q' + H q''/2, H the period), and kept for its substeps (explicit
and multirate: they change on the time scale of the motion, not of the springs); the linear, stiff part (springs, dampers Dv, D, b_m, and the motors) by the
trapezoidal rule, which is A-stable and adds no numerical damping to the spring resonances (the
unloaded M-16iB wrist resonates at about 260 Hz); the friction torque is the one that satisfies the
Coulomb law at the *end* of the step, i.e. the solution of the box-constrained problem

    v+ = v_free + W tau_f,   |tau_f,i| <= Fc_i,   tau_f,i = -Fc_i sgn(v+_i) where v+_i != 0

(W = h A^-1 / theta, A the step's symmetric positive-definite velocity matrix), found by block
principal pivoting started from the previous step's stuck / sliding partition
(:func:`~drake_topt.systems.arm_step.coulomb_friction_step`). This is stick-slip friction solved
implicitly: a joint whose load stays below Fc stops exactly and stays stuck, with no smoothing
speed and no stiff ODE, so the step size is set by the accuracy wanted on the spring modes only.
The motor equations are diagonal, so they are eliminated per joint and the step solves one n x n
system.

Why not Drake's discrete ``MultibodyPlant``: it has no joint Coulomb friction. Modelling the
springs and the friction as PD-controlled actuators solved by SAP (a clamped damper for the
friction) works, but on the bundled M-16iB it cost 0.40-0.43 ms per plant step on the
development machine (0.08-0.09 ms for the same plant without those actuators), and the stiff
wrist springs would need several plant steps per 1 ms servo period: slower than real time.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_topt.systems import step_loader
from drake_topt.systems.arm_step import PARAM_ROWS

__all__ = ["FlexibleJointArm"]

#: The theta of the theta-method for the linear part: 0.5, the trapezoidal rule
#: (:func:`~drake_topt.systems.arm_step.arm_update` has it written out).
_THETA = 0.5


def _per_joint(name, value, n, *, positive=False):
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have {n} entries (one per joint), got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr) | ((arr <= 0) if positive else (arr < 0)))
    if bad.size:
        raise ValueError(f"{name}[{bad[0]}] must be finite and {'> 0' if positive else '>= 0'}, "
                         f"got {arr[bad[0]]}")
    return arr


class FlexibleJointArm(LeafSystem):
    """Links, joint springs, motors and stick-slip friction as one discrete system.

    .. pydrake_system::

        name: FlexibleJointArm
        input_ports:
        - motor_torque
        output_ports:
        - link_state
        - motor_state
        - link_acceleration
        - spring_torque

    Ports (n = number of joints):

    - ``motor_torque``: u, shape (n,), N m, motor side (held over each update period).
    - ``link_state``: [q, q_dot], shape (2n,), rad and rad/s, link side.
    - ``motor_state``: [theta, theta_dot], shape (2n,), rad and rad/s, motor side.
    - ``link_acceleration``: mean q_ddot over the last update period, shape (n,), rad/s^2, link
      side.
    - ``spring_torque``: tau_s, shape (n,), N m, link side (at the state).

    No output depends on the input (all come from the state), so a controller that reads the
    states and writes ``motor_torque`` forms no algebraic loop.

    State (discrete, period ``time_step * substeps``), three groups: [q, q_dot] (the
    ``link_state`` port), [theta, theta_dot] (the ``motor_state`` port) and [q_ddot, tau_f,
    q_mid, q_dot_mid] (4n): the mean acceleration of the last period, the last friction torque
    (N m, link side; the solver's warm start) and the predicted middle of the next period, where
    M, c and tau_g are evaluated.

    Args:
        plant: a finalized ``MultibodyPlant`` of the links whose mass matrix holds no reflected
            rotor inertia (the motors are modelled here); only its M(q), c(q, q') and tau_g(q)
            are used (not its joint damping: that is ``viscous``). Velocity order = joint order.
        gear_ratio: r, motor angle per link angle (> 0).
        motor_inertia: J_m, kg m^2, motor side (> 0).
        stiffness: K, N m/rad, link side (> 0).
        damping: D, N m s/rad, link side (>= 0).
        viscous: Dv, the joints' viscous friction, N m s/rad, link side (>= 0).
        coulomb: Fc, N m, link side (>= 0).
        motor_viscous: b_m, N m s/rad, motor side (>= 0); zeros by default.
        time_step: h, s (> 0).
        substeps: steps per update event (>= 1); the motor torque is read once per event.
    """

    def __init__(self, plant, *, gear_ratio, motor_inertia, stiffness, damping, viscous, coulomb,
                 motor_viscous=None, time_step: float, substeps: int = 1):
        super().__init__()
        n = plant.num_velocities()
        if plant.num_positions() != n:
            raise ValueError("the plant must have one position per velocity (revolute or "
                             "prismatic joints only)")
        self.num_joints = n
        self.gear_ratio = _per_joint("gear_ratio", gear_ratio, n, positive=True)
        self.motor_inertia = _per_joint("motor_inertia", motor_inertia, n, positive=True)
        self.stiffness = _per_joint("stiffness", stiffness, n, positive=True)
        self.damping = _per_joint("damping", damping, n)
        self.viscous = _per_joint("viscous", viscous, n)
        self.coulomb = _per_joint("coulomb", coulomb, n)
        self.motor_viscous = (np.zeros(n) if motor_viscous is None
                              else _per_joint("motor_viscous", motor_viscous, n))
        if not (np.isfinite(time_step) and time_step > 0):
            raise ValueError(f"time_step must be finite and > 0 s, got {time_step}")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps}")
        self.time_step = float(time_step)
        self.substeps = int(substeps)
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()

        h, th = self.time_step, _THETA
        r = self.gear_ratio
        self._Jr = self.motor_inertia * r ** 2          # motor inertia, link side
        Ke = th * h * self.stiffness + self.damping    # spring/damper on the theta-velocities
        den = self._Jr / th + h * (Ke + self.motor_viscous * r ** 2)
        beta = h * Ke / den
        params = {"link_diag": h * (Ke * (1.0 - beta) + self.viscous), "hK": h * self.stiffness,
                  "hKe": h * Ke, "c_psi": (self._Jr / th) / den, "inv_den": 1.0 / den,
                  "beta": beta, "coulomb": self.coulomb, "drive_gain": h * r / den,
                  "gear_ratio": r}
        self._params = np.array([params[row] for row in PARAM_ROWS])
        self._period = self.time_step * self.substeps
        self._middle = slice(2 * n, 4 * n)
        # Three discrete groups, the first two the state output ports the loop reads (no Python
        # runs to evaluate them): [q, q_dot] (link side), [theta, theta_dot] (motor side), and
        # aux = [mean q_ddot of the last period, the last friction torque (the solver's warm
        # start), the predicted middle of the next period (2n)].
        self._link_group = self.DeclareDiscreteState(2 * n)
        self._motor_group = self.DeclareDiscreteState(2 * n)
        self._aux_group = self.DeclareDiscreteState(4 * n)
        self.motor_torque_input = self.DeclareVectorInputPort("motor_torque", n)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.link_state_output = self.DeclareStateOutputPort("link_state", self._link_group)
        self.motor_state_output = self.DeclareStateOutputPort("motor_state", self._motor_group)
        ticket = {self.xd_ticket()}
        self.link_acceleration_output = self.DeclareVectorOutputPort(
            "link_acceleration", n, lambda c, y: y.SetFromVector(
                c.get_discrete_state(self._aux_group).get_value()[:n]),
            prerequisites_of_calc=ticket)
        self.spring_torque_output = self.DeclareVectorOutputPort(
            "spring_torque", n, lambda c, y: y.SetFromVector(self.spring_torque(c)),
            prerequisites_of_calc=ticket)
        self._load_compiled_step()

    def _load_compiled_step(self) -> None:
        """Get the step (:mod:`~drake_topt.systems.step_loader`): the compiled one, loaded here
        and not inside the first simulated period, where it would count against the run's
        real-time factor; or, right after installing, the uncompiled one while a background
        process compiles it (checked every ``POLL_PERIODS`` updates). A compiled step is run
        once on a scratch context, with arrays from the same calls as in :meth:`_update`."""
        self._step, compiled = step_loader.arm_update_function()
        self._polls_left = None if compiled else step_loader.POLL_PERIODS
        if compiled:
            n = self.num_joints
            context = self.CreateDefaultContext()
            self.set_state(context, q=np.zeros(n), q_dot=np.zeros(n), theta=np.zeros(n),
                           theta_dot=np.zeros(n))
            self.motor_torque_input.FixValue(context, np.zeros(n))
            self._update(context, context.get_mutable_discrete_state().Clone())

    @property
    def step_compiled(self) -> bool:
        """Whether the arm steps with the compiled step (False: still the uncompiled one, until
        the background compilation after installing has finished)."""
        return self._polls_left is None

    # ------------------------------------------------------------------ state helpers
    def set_state(self, context, *, q, q_dot, theta, theta_dot) -> None:
        """Set q, q_dot (rad, rad/s, link side) and theta, theta_dot (motor side), shape (n,)
        each; the acceleration and friction memory start at zero."""
        n = self.num_joints
        parts = [np.asarray(v, dtype=float).reshape(-1) for v in (q, q_dot, theta, theta_dot)]
        for name, part in zip(("q", "q_dot", "theta", "theta_dot"), parts):
            if part.shape != (n,) or not np.all(np.isfinite(part)):
                raise ValueError(f"{name} must be {n} finite values, got {part}")
        q, q_dot, theta, theta_dot = parts
        context.SetDiscreteState(self._link_group, np.concatenate([q, q_dot]))
        context.SetDiscreteState(self._motor_group, np.concatenate([theta, theta_dot]))
        context.SetDiscreteState(self._aux_group, np.concatenate([np.zeros(2 * n), q, q_dot]))

    def spring_torque(self, context) -> np.ndarray:
        """tau_s = K (theta / r - q) + D (theta' / r - q') (N m, link side) at the context's
        state."""
        n = self.num_joints
        link = context.get_discrete_state(self._link_group).get_value()
        motor = context.get_discrete_state(self._motor_group).get_value() / np.concatenate(
            [self.gear_ratio, self.gear_ratio])
        return (self.stiffness * (motor[:n] - link[:n])
                + self.damping * (motor[n:] - link[n:]))

    # ------------------------------------------------------------------ the step
    def _update(self, context, discrete_state):
        # The step itself is compiled (drake_topt.systems.arm_step; uncompiled only until the
        # background compilation after installing has finished); here only the plant's three
        # calls for the rigid-body terms.
        if self._polls_left is not None:  # uncompiled: is the compiled step ready?
            self._polls_left -= 1
            if self._polls_left <= 0:
                step = step_loader.compiled_if_ready()
                if step is None:
                    self._polls_left = step_loader.POLL_PERIODS
                else:
                    self._step, self._polls_left = step, None
        link = context.get_discrete_state(self._link_group).get_value()
        motor = context.get_discrete_state(self._motor_group).get_value()
        aux = context.get_discrete_state(self._aux_group).get_value()
        # The rigid-body terms at the predicted middle of the update period (kept in aux), for
        # all its substeps: they change on the time scale of the motion; the springs, which do
        # not, are substepped. The midpoint makes them second-order accurate in the period.
        plant, ctx = self._plant, self._plant_context
        plant.SetPositionsAndVelocities(ctx, aux[self._middle])
        link, motor, aux = self._step(
            link, motor, aux, plant.CalcMassMatrix(ctx), plant.CalcGravityGeneralizedForces(ctx),
            plant.CalcBiasTerm(ctx), self.motor_torque_input.Eval(context), self._params,
            self.time_step, self.substeps, self._period)
        discrete_state.set_value(self._link_group, link)
        discrete_state.set_value(self._motor_group, motor)
        discrete_state.set_value(self._aux_group, aux)
