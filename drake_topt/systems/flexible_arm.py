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

(W = h A^-1 / theta, A the step's symmetric positive-definite velocity matrix), found by
projected Gauss-Seidel warm-started from the previous step. This is stick-slip friction solved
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

__all__ = ["FlexibleJointArm"]

#: The theta of the theta-method for the linear part: 0.5, the trapezoidal rule (``_update``
#: has it written out).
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

    State (discrete, period ``time_step * substeps``): [q, q_dot, q_ddot, theta / r,
    theta_dot / r, tau_f] (6n; the motor state link side), tau_f the last friction torque (N m,
    link side; the solver's warm start).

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
        self._Ke, self._den = Ke, den
        self._beta = h * Ke / den
        self._link_diag = h * (Ke * (1.0 - self._beta) + self.viscous)
        self._has_friction = bool(np.any(self.coulomb > 0))
        self._coulomb_list = self.coulomb.tolist()
        self._diagonal = np.diag_indices(n)
        self._hK = h * self.stiffness
        self._inv_den = 1.0 / den
        self._link_diag_matrix = np.diag(self._link_diag)
        self._hKe = h * Ke
        self._c_psi = (self._Jr / th) / den
        self._drive_gain = h * r / den

        self._period = self.time_step * self.substeps
        self._inv_period = 1.0 / self._period
        self._state = self.DeclareDiscreteState(6 * n)
        self.motor_torque_input = self.DeclareVectorInputPort("motor_torque", n)
        self.DeclarePeriodicDiscreteUpdateEvent(self.time_step * self.substeps, 0.0, self._update)
        ticket = {self.xd_ticket()}
        self.link_state_output = self.DeclareVectorOutputPort(
            "link_state", 2 * n, lambda c, y: y.SetFromVector(self._x(c)[:2 * n]),
            prerequisites_of_calc=ticket)
        r2 = np.concatenate([self.gear_ratio, self.gear_ratio])
        self.motor_state_output = self.DeclareVectorOutputPort(
            "motor_state", 2 * n, lambda c, y: y.SetFromVector(self._x(c)[3 * n:5 * n] * r2),
            prerequisites_of_calc=ticket)
        self.link_acceleration_output = self.DeclareVectorOutputPort(
            "link_acceleration", n, lambda c, y: y.SetFromVector(self._x(c)[2 * n:3 * n]),
            prerequisites_of_calc=ticket)
        self.spring_torque_output = self.DeclareVectorOutputPort(
            "spring_torque", n, lambda c, y: y.SetFromVector(self.spring_torque(self._x(c))),
            prerequisites_of_calc=ticket)

    # ------------------------------------------------------------------ state helpers
    def _x(self, context):
        return context.get_discrete_state(self._state).get_value()

    def set_state(self, context, *, q, q_dot, theta, theta_dot) -> None:
        """Set q, q_dot (rad, rad/s, link side) and theta, theta_dot (motor side), shape (n,)
        each; the acceleration and friction memory start at zero."""
        n = self.num_joints
        parts = [np.asarray(v, dtype=float).reshape(-1) for v in (q, q_dot, theta, theta_dot)]
        for name, part in zip(("q", "q_dot", "theta", "theta_dot"), parts):
            if part.shape != (n,) or not np.all(np.isfinite(part)):
                raise ValueError(f"{name} must be {n} finite values, got {part}")
        q, q_dot, theta, theta_dot = parts
        r = self.gear_ratio
        context.SetDiscreteState(self._state, np.concatenate(
            [q, q_dot, np.zeros(n), theta / r, theta_dot / r, np.zeros(n)]))

    def spring_torque(self, x) -> np.ndarray:
        """tau_s (N m, link side) of a state vector x (layout of the class docstring)."""
        n = self.num_joints
        return (self.stiffness * (x[3 * n:4 * n] - x[:n])
                + self.damping * (x[4 * n:5 * n] - x[n:2 * n]))

    # ------------------------------------------------------------------ the step
    def _update(self, context, discrete_state):
        # The trapezoidal rule (theta = 1/2) written out, with the motor state kept link side
        # (phi = theta / r, psi = theta_dot / r): every numpy call costs microseconds here, and
        # this runs once per servo period.
        n, h = self.num_joints, self.time_step
        x = self._x(context)  # read only: every update below makes new arrays
        q, v = x[:n], x[n:2 * n]
        phi, psi, f = x[3 * n:4 * n], x[4 * n:5 * n], x[5 * n:]
        # The rigid-body terms at the predicted middle of the update period, for all its substeps
        # (they change on the time scale of the motion; the springs, which do not, are
        # substepped). The midpoint makes them second-order accurate in the period.
        plant, ctx = self._plant, self._plant_context
        plant.SetPositionsAndVelocities(ctx, x[:2 * n] + (0.5 * self._period) * x[n:3 * n])
        M2 = 2.0 * plant.CalcMassMatrix(ctx)                      # M / theta
        h_rest = h * (plant.CalcGravityGeneralizedForces(ctx) - plant.CalcBiasTerm(ctx))
        G = 2.0 * np.linalg.inv(M2 + self._link_diag_matrix)      # A^-1 / theta
        W = h * G                                                  # h A^-1 / theta
        drive = self.motor_torque_input.Eval(context) * self._drive_gain  # h r u / den
        v_start = v
        for _ in range(self.substeps):
            hS0 = self._hK * (phi - q)
            # theta-velocities: psi_bar = alpha + beta v_bar (motor eliminated per joint)
            alpha = self._c_psi * psi + drive - self._inv_den * hS0
            y = G @ (M2 @ v + hS0 + self._hKe * alpha + h_rest) - v  # v+ if f = 0
            if self._has_friction:
                f = self._friction(W, y, f)
                y = y + W @ f
            v_bar = 0.5 * (v + y)
            psi_bar = alpha + self._beta * v_bar
            psi = 2.0 * psi_bar - psi
            q = q + h * v_bar
            phi = phi + h * psi_bar
            v = y
        discrete_state.set_value(self._state, np.concatenate(
            [q, v, (v - v_start) * self._inv_period, phi, psi, f]))

    def _friction(self, W, y_free, f_warm):
        """The friction torque (N m, link side) of the box problem of the module docstring.

        Two guesses first, each checked against the Coulomb law: (1) every joint with friction
        slides the way its frictionless velocity points; (2) the joints that were stuck at the
        last step (|f_warm| < Fc) stay stuck (their torques from one small linear solve) and the
        others slide. Otherwise projected Gauss-Seidel, warm-started from ``f_warm``, in plain
        floats (for n <= 7 joints several times faster than numpy's per-call overhead)."""
        Fc = self.coulomb
        slide = -Fc * np.sign(y_free)
        if np.all(np.abs(y_free) > np.abs(W) @ Fc):  # no friction torque can reverse a joint
            return slide
        y = y_free + W @ slide
        if np.all((y * y_free > 0) | (Fc == 0)):
            return slide
        stuck = np.abs(f_warm) < Fc
        if stuck.all():
            f = -np.linalg.solve(W, y_free)
            if np.all(np.abs(f) <= Fc):
                return f
        elif stuck.any():
            f = np.where(stuck, 0.0, slide)
            rest = y_free + W @ f
            f[stuck] = -np.linalg.solve(W[np.ix_(stuck, stuck)], rest[stuck])
            y = rest + W[:, stuck] @ f[stuck]
            if (np.all(np.abs(f[stuck]) <= Fc[stuck])
                    and np.all((y * f <= 0)[~stuck])):
                return f
        Fc = self._coulomb_list
        n = len(Fc)
        f_arr = np.clip(f_warm, -self.coulomb, self.coulomb)
        y = (y_free + W @ f_arr).tolist()
        f = f_arr.tolist()
        W = W.tolist()
        for _ in range(100):
            change = 0.0
            for i in range(n):
                c = Fc[i]
                if c == 0.0:
                    continue
                new = min(max(f[i] - y[i] / W[i][i], -c), c)
                delta = new - f[i]
                if delta != 0.0:
                    f[i] = new
                    for j in range(n):
                        y[j] += W[j][i] * delta
                    change = max(change, abs(delta) / c)
            if change < 1e-7:
                break
        return np.array(f)
