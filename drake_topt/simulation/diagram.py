"""The closed-loop diagram: a flexible-joint robot tracking a plan under a digital servo.

All torques in N m; "motor side" is before the gearbox, "link side" after it::

    TrajectorySource(q_d) ─[R]──────────────┐
    TrajectorySource(d) ──[R/K]── (opt.) ───┴─► desired_state ┐
                  motor_state ─► estimated_state ─────────────┤ MotorServo (period T: PID + u_ff,
    TrajectorySource(tau_d) ─[R^-1]─► u_ff ─► feedforward ────┘  zero-order hold, saturation)
                                                                    │ control u (motor side)
    FlexibleJointArm (links, springs, motors, stick-slip friction) ◄┘
          └─ link_state, motor_state ─► MotorServo, DivergenceMonitor, logger

The control law is the paper's (12), motor side, evaluated every servo period T at t_k = k T and
applied from t_{k+1} to t_{k+2} (zero-order hold, one period of computation delay, as a drive that
computes u_k in the period after sampling at t_k)::

    u = u_ff + K_P e + K_V e' + K_I int(e),    e = theta_d - theta,    u_ff = R^-1 tau_d

with ``theta_d = R q_d`` or, by default, the deflection-compensated ``theta_d = R (q_d + d / K)``
(:class:`~drake_topt.simulation.DeflectionCompensation`).

**Plant integration** (``plant_time_step``). The stiff parts of the arm are the joint springs
(the unloaded M-16iB wrist resonates at about 260 Hz) and Coulomb friction, which is
discontinuous at zero speed. With ``plant_time_step > 0`` (the default) links, springs and
motors are one discrete system, :class:`~drake_topt.systems.FlexibleJointArm`: a fixed step that
is trapezoidal (A-stable, no numerical damping) on the springs, dampers and motors, and solves
stick-slip Coulomb friction implicitly at every step (a joint under a load below Fc stops and
sticks; there is no smoothing speed and no stiff ODE), at a quarter of the servo period by
default; the step's arithmetic is compiled (:mod:`drake_topt.systems.arm_step`). The servo, the
sources and the loggers are Drake systems; the diagram has no continuous state, so the simulator
only runs periodic events.

With ``plant_time_step = 0`` the plant is Drake's continuous ``MultibodyPlant`` with the motors of
:class:`~drake_topt.systems.FlexibleJointDrive` and Coulomb friction smoothed as
``-Fc tanh(q_dot / coulomb_smoothing)`` (:class:`~drake_topt.systems.CoulombFriction`), for an
error-controlled integrator: the model of earlier versions, kept as an independent cross-check
(it is 10 to 1000 times slower).

The tool accelerometer is computed from the logged link motion afterwards (see
:mod:`~drake_topt.simulation.result`), so neither model needs body accelerations in the loop.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_topt.path_dynamics import static_torque as path_static_torque
from drake_topt.simulation.reference import (DeflectionCompensation, deflection_torque,
                                             extend_with_hold, plan_parts)
from drake_topt.validation import duration

__all__ = ["FlexibleRobotSystems", "add_flexible_robot", "DEFAULT_PLANT_TIME_STEP",
           "DEFAULT_SUBSTEPS"]

#: Default step of the discrete arm: None, a quarter of the servo period (0.25 ms at the default
#: 1 kHz; the rigid-body terms are evaluated once per servo period, the springs, motors and
#: friction at every step). Against a run with a step 40 times shorter than the servo period, one
#: step per period left the peak accelerometer deviation 2.7 % off on the 7-joint fixture (the
#: trapezoidal rule's frequency warping on the spring modes); four keep every metric within
#: 0.3 % on the bundled arms and the fixture, at no measurable cost
#: (``analysis/bench_simulation.py``).
DEFAULT_PLANT_TIME_STEP = None

#: Plant steps per servo period when ``plant_time_step`` is None.
DEFAULT_SUBSTEPS = 4

@dataclasses.dataclass(frozen=True, eq=False)
class FlexibleRobotSystems:
    """What :func:`add_flexible_robot` added to a builder.

    Attributes:
        arm: the :class:`~drake_topt.systems.FlexibleJointArm` (discrete model), or the
            continuous ``MultibodyPlant`` (joint damping Dv, no reflected rotor inertia).
        drive: the :class:`~drake_topt.systems.FlexibleJointDrive` of the continuous model, or
            None (the arm holds the motors).
        friction: the :class:`~drake_topt.systems.CoulombFriction` of the continuous model, or
            None (the arm solves friction itself).
        link_state, motor_state, link_acceleration: output ports of [q, q_dot] (rad, rad/s, link
            side), [theta, theta_dot] (motor side) and q_ddot (rad/s^2, link side).
        servo: the :class:`~drake_topt.systems.MotorServo` (PID + feedforward at ``servo_period``).
        computation_delay: continuous model only: the ``ZeroOrderHold`` that delays the command
            by one servo period, as the discrete arm does (None for the discrete arm).
        feedforward: ``MatrixGain`` whose output is u_ff = R^-1 tau_d (N m, motor side).
        feedforward_hold: ``ZeroOrderHold`` of u_ff at the servo period (what is logged).
        desired_motor_state: system whose output 0 is [theta_d, theta_d_dot] (rad, rad/s, motor
            side), the servo's ``desired_state``.
        motor_torque: output port of the applied motor torque u (N m, motor side, held between
            servo samples, saturated if asked).
        motor_command: output port of the unsaturated command (N m, motor side).
        desired_position: output port of q_d(t) (rad, link side).
        logger: the ``VectorLogSink`` of all logged signals, sampled every ``log_period``.
        log_columns: the logger's columns (slices) by name: ``plant_state`` [q, q_dot],
            ``motor_state`` [theta, theta_dot], ``motor_torque`` (u applied), ``motor_command`` (u unsaturated), ``feedforward`` (u_ff),
            ``desired_motor_state`` [theta_d, theta_d_dot].
        trajectory, torque: the planned q_d(t) and tau_d(t), extended by a hold segment (see
            :func:`add_flexible_robot`); these are what the sources play.
        deflection_torque: the compensated torque trajectory (N m, link side), or None.
        compensation: the :class:`DeflectionCompensation` used.
        traversal_time: end of the planned motion, s.
        static_torque: function q -> -tau_g(q), the torque that holds the links still (N m,
            link side).
        gear_ratio, stiffness, rotor_inertia: r, K (N m/rad, link side), J_m (kg m^2, motor
            side), shape (n,), used for the initial condition.
        motor_torque_limit: u_max, shape (n,), N m, motor side.
        servo_period, plant_time_step: s (``plant_time_step`` 0 for a continuous plant).
    """

    arm: object
    drive: object
    friction: object
    link_state: object
    motor_state: object
    link_acceleration: object
    servo: object
    computation_delay: object
    feedforward: object
    feedforward_hold: object
    desired_motor_state: object
    motor_torque: object
    motor_command: object
    desired_position: object
    logger: object
    log_columns: dict
    trajectory: object
    torque: object
    deflection_torque: object
    compensation: DeflectionCompensation
    traversal_time: float
    static_torque: object
    gear_ratio: np.ndarray
    stiffness: np.ndarray
    rotor_inertia: np.ndarray
    motor_torque_limit: np.ndarray
    servo_period: float
    plant_time_step: float

    def set_initial_state(self, root_context) -> None:
        """Set the state in which the loop would hold the plan's start, at its start time t0.

        The motor sits at its reference, theta = theta_d(t0) = r (q_d(t0) + tau_c(t0) / K) (tau_c
        the compensated torque of :class:`DeflectionCompensation`, zero for ``NONE``), and the link
        where the spring puts it, q = theta / r - tau_s / K, with tau_s the spring torque before the
        start: the static gravity torque g(q_d(t0)) for a plan that starts at rest (the arm stood
        still), else the planned spring torque tau_d(t0) - J_m r^2 q_d''(t0). So with ``GRAVITY``
        compensation (the default) a rest start has q = q_d(t0) exactly and zero tracking error;
        with ``NONE`` the link starts sagged by g / K, as a real arm would.
        Velocities: q_dot = q_d'(t0), theta_dot = r q_d'(t0). The PID integral starts at zero and
        the servo's hold at the command u_0 of that state.
        """
        t0 = self.trajectory.start_time()
        q_d = np.asarray(self.trajectory.value(t0)).reshape(-1)
        v_d = np.asarray(self.trajectory.EvalDerivative(t0, 1)).reshape(-1)
        a_d = np.asarray(self.trajectory.EvalDerivative(t0, 2)).reshape(-1)
        tau_c = (np.zeros_like(q_d) if self.deflection_torque is None
                 else np.asarray(self.deflection_torque.value(t0)).reshape(-1))
        root_context.SetTime(t0)
        if np.all(np.abs(v_d) < 1e-9):
            # A plan that starts at rest: before t0 the arm stood still, so the spring carries the
            # static torque g(q_d(t0)), not the planned tau_d(t0) (which already accelerates).
            tau_s = self.static_torque(q_d)
        else:
            tau_s = (np.asarray(self.torque.value(t0)).reshape(-1)
                     - self.rotor_inertia * self.gear_ratio ** 2 * a_d)
        q = q_d + (tau_c - tau_s) / self.stiffness
        theta = self.gear_ratio * (q_d + tau_c / self.stiffness)
        arm_context = self.arm.GetMyMutableContextFromRoot(root_context)
        if self.drive is None:
            self.arm.set_state(arm_context, q=q, q_dot=v_d, theta=theta,
                               theta_dot=self.gear_ratio * v_d)
        else:
            self.arm.SetPositions(arm_context, q)
            self.arm.SetVelocities(arm_context, v_d)
            self.drive.set_motor_state(self.drive.GetMyMutableContextFromRoot(root_context),
                                       theta, self.gear_ratio * v_d)
        u0 = self.servo.initialize_hold(self.servo.GetMyMutableContextFromRoot(root_context))
        if self.computation_delay is not None:
            self.computation_delay.SetVectorState(
                self.computation_delay.GetMyMutableContextFromRoot(root_context), u0)
        self.feedforward_hold.SetVectorState(
            self.feedforward_hold.GetMyMutableContextFromRoot(root_context),
            np.asarray(self.torque.value(t0)).reshape(-1) / self.gear_ratio)


def add_flexible_robot(*, builder, robot, drive, plan,
                       deflection_compensation=DeflectionCompensation.GRAVITY,
                       saturate_motor_torque: bool = True,
                       plant_time_step: float | None = DEFAULT_PLANT_TIME_STEP,
                       coulomb_smoothing: float = 1e-2,
                       hold_time: float = 1.0, log_period: float = 1e-3) -> FlexibleRobotSystems:
    """Add a flexible-joint robot tracking ``plan`` under the digital servo (12) to ``builder``.

    Args:
        builder: a ``DiagramBuilder``.
        robot: the :class:`~drake_topt.robot.Robot` (gear ratios, friction, limits, URDF).
        drive: :class:`~drake_topt.drive.DriveParameters` (validated against ``robot``); its
            ``servo_rate`` (Hz) sets the servo period.
        plan: the planner's result, or anything with ``trajectory`` (q_d(t), rad, with
            derivatives), ``torque`` (tau_d(t), N m, link side, n x 1) and ``traversal_time`` (s).
        deflection_compensation: a :class:`DeflectionCompensation` (or its value, ``"none"``,
            ``"gravity"``, ``"full"``); default ``GRAVITY``: it removes the static sag without
            turning the torque jumps of a time-optimal plan into reference jumps (on the bundled
            M-16iB time-optimal plan ``FULL`` asked for peak motor torques of about 100 times the
            limit, ``GRAVITY`` and ``NONE`` about 1.2 times; ``GRAVITY`` ends with no static
            TCP error, ``NONE`` with the sag).
        saturate_motor_torque: clip the motor command at +- the motor-side limits
            (``robot.motor_torque_upper``), as a real drive does (default). False keeps the ideal
            drive, which applies whatever the controller asks.
        plant_time_step: step of the discrete arm, s; must divide the servo period (default
            None: the servo period / :data:`DEFAULT_SUBSTEPS`). 0 selects the continuous model
            (see the module docstring).
        coulomb_smoothing: continuous plant only: v_eps of
            :class:`~drake_topt.systems.CoulombFriction`, rad/s.
        hold_time: length of the hold segment appended to the plan, s (beyond it the sources
            keep the final value).
        log_period: sampling period of the loggers, s.

    Returns:
        :class:`FlexibleRobotSystems`; call its ``set_initial_state`` on the root context.
    """
    from pydrake.systems.primitives import (Adder, LogVectorOutput, MatrixGain, Multiplexer,
                                            TrajectorySource, ZeroOrderHold)

    from drake_topt.systems import (CoulombFriction, FlexibleJointArm, FlexibleJointDrive,
                                    MotorServo)

    log_period = duration(log_period, "log_period")
    hold_time = duration(hold_time, "hold_time")
    duration(coulomb_smoothing, "coulomb_smoothing")
    mode = DeflectionCompensation.parse(deflection_compensation)
    params = drive.resolved(robot)
    servo_period = 1.0 / params.servo_rate
    if plant_time_step is None:
        plant_time_step = servo_period / DEFAULT_SUBSTEPS
    plant_time_step = duration(plant_time_step, "plant_time_step", allow_zero=True)
    if plant_time_step > 0:
        ratio = servo_period / plant_time_step
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f"plant_time_step {plant_time_step} s must divide the servo period "
                             f"{servo_period} s (servo_rate {params.servo_rate} Hz)")
    n = robot.num_joints
    r = params.gear_ratio
    trajectory, torque, traversal_time = plan_parts(plan)
    if trajectory.rows() != n or torque.rows() != n:
        raise ValueError(f"plan has {trajectory.rows()} positions and {torque.rows()} torques; "
                         f"robot {robot.name!r} has {n} joints")
    trajectory, torque = extend_with_hold(robot, trajectory, torque, hold_time)

    drive_system = friction = delay = None
    if plant_time_step > 0:
        substeps = int(round(servo_period / plant_time_step))
        arm = builder.AddNamedSystem("flexible_arm", FlexibleJointArm(
            robot.make_plant(reflected_inertia=False, joint_damping=False), gear_ratio=r,
            motor_inertia=params.motor_inertia, stiffness=params.stiffness,
            damping=params.damping, viscous=robot.viscous, coulomb=robot.coulomb,
            motor_viscous=params.motor_viscous, time_step=servo_period / substeps,
            substeps=substeps))
        motor_input = arm.motor_torque_input
        link_state, motor_state = arm.link_state_output, arm.motor_state_output
        link_acceleration = arm.link_acceleration_output
    else:
        arm = builder.AddNamedSystem(f"{robot.name}_plant", robot.make_plant(
            reflected_inertia=False, joint_damping=True))
        drive_system = builder.AddNamedSystem("flexible_drive", FlexibleJointDrive(
            gear_ratio=r, motor_inertia=params.motor_inertia, stiffness=params.stiffness,
            damping=params.damping, motor_viscous=params.motor_viscous))
        friction = builder.AddNamedSystem("coulomb_friction", CoulombFriction(
            robot.coulomb, velocity_smoothing=coulomb_smoothing))
        # The drive works in velocity order; the plant's actuation input in actuator order.
        B = arm.MakeActuationMatrix()  # generalized force = B u
        if np.allclose(B, np.eye(n)):
            builder.Connect(drive_system.actuation_output, arm.get_actuation_input_port())
        else:
            to_actuators = builder.AddNamedSystem("to_actuator_order", MatrixGain(B.T))
            builder.Connect(drive_system.actuation_output, to_actuators.get_input_port())
            builder.Connect(to_actuators.get_output_port(), arm.get_actuation_input_port())
        builder.Connect(arm.get_state_output_port(), friction.state_input)
        builder.Connect(friction.generalized_force_output,
                        arm.get_applied_generalized_force_input_port())
        builder.Connect(arm.get_state_output_port(), drive_system.link_state_input)
        # The discrete arm reads the servo's hold at each sample before the hold updates, so it
        # applies u_k from t_{k+1}: one servo period of computation delay. The same delay here.
        delay = builder.AddNamedSystem("computation_delay", ZeroOrderHold(servo_period, n))
        builder.Connect(delay.get_output_port(), drive_system.motor_torque_input)
        motor_input = delay.get_input_port()
        link_state, motor_state = arm.get_state_output_port(), drive_system.motor_state_output
        link_acceleration = arm.get_generalized_acceleration_output_port()

    # Reference and feedforward.
    trajectory_source = builder.AddNamedSystem(
        "planned_trajectory", TrajectorySource(trajectory, output_derivative_order=1))
    torque_source = builder.AddNamedSystem("planned_torque", TrajectorySource(torque))
    feedforward = builder.AddNamedSystem("feedforward", MatrixGain(np.diag(1.0 / r)))
    builder.Connect(torque_source.get_output_port(), feedforward.get_input_port())
    position_only = builder.AddNamedSystem("planned_position", MatrixGain(
        np.hstack([np.eye(n), np.zeros((n, n))])))
    builder.Connect(trajectory_source.get_output_port(), position_only.get_input_port())

    link_to_motor = builder.AddNamedSystem("link_to_motor_reference",
                                           MatrixGain(np.diag(np.concatenate([r, r]))))
    builder.Connect(trajectory_source.get_output_port(), link_to_motor.get_input_port())
    compensated = None
    if mode is DeflectionCompensation.NONE:
        desired = link_to_motor
    else:
        # A grid of 1 ms (or finer for short plans) resolves g(q_d(t)) and tau_s,d(t) well.
        compensated = deflection_torque(robot, trajectory, torque, mode, params.motor_inertia,
                                        dt=min(1e-3, (trajectory.end_time()
                                                      - trajectory.start_time()) / 200))
        deflection_source = builder.AddNamedSystem(
            "deflection_torque", TrajectorySource(compensated, output_derivative_order=1))
        deflection = builder.AddNamedSystem(
            "deflection_reference", MatrixGain(np.diag(np.concatenate([r, r])
                                                       / np.concatenate([params.stiffness] * 2))))
        builder.Connect(deflection_source.get_output_port(), deflection.get_input_port())
        desired = builder.AddNamedSystem("desired_motor_state", Adder(2, 2 * n))
        builder.Connect(link_to_motor.get_output_port(), desired.get_input_port(0))
        builder.Connect(deflection.get_output_port(), desired.get_input_port(1))

    u_max = np.asarray(robot.motor_torque_upper, dtype=float)
    servo = builder.AddNamedSystem("motor_servo", MotorServo(
        kp=params.kp, kd=params.kd, ki=params.ki, period=servo_period,
        torque_limit=u_max if saturate_motor_torque else None))
    builder.Connect(desired.get_output_port(0), servo.desired_state_input)
    builder.Connect(motor_state, servo.estimated_state_input)
    builder.Connect(feedforward.get_output_port(), servo.feedforward_input)
    builder.Connect(servo.control_output, motor_input)

    # One logger for all signals (each sink's publish event costs about as much as its data).
    # The logger samples the servo's held outputs before the hold updates, i.e. the command of
    # the period that ends at the sample; the feedforward is logged through the same hold so
    # that u - u_ff compares values of the same servo sample.
    sampled_feedforward = builder.AddNamedSystem("sampled_feedforward", ZeroOrderHold(
        servo_period, n))
    builder.Connect(feedforward.get_output_port(), sampled_feedforward.get_input_port())
    logged = (("plant_state", link_state), ("motor_state", motor_state),
              ("motor_torque", servo.control_output),
              ("motor_command", servo.command_output),
              ("feedforward", sampled_feedforward.get_output_port()),
              ("desired_motor_state", desired.get_output_port(0)))
    sizes = [port.size() for _, port in logged]
    log_mux = builder.AddNamedSystem("logged_signals", Multiplexer(sizes))
    log_columns, start = {}, 0
    for i, ((name, port), size) in enumerate(zip(logged, sizes)):
        builder.Connect(port, log_mux.get_input_port(i))
        log_columns[name] = slice(start, start + size)
        start += size
    logger = LogVectorOutput(log_mux.get_output_port(0), builder, publish_period=log_period)
    logger.set_name("log")

    def static_torque(q):
        return path_static_torque(robot, q)[0]

    return FlexibleRobotSystems(
        arm=arm, drive=drive_system, friction=friction, link_state=link_state,
        motor_state=motor_state, link_acceleration=link_acceleration,
        servo=servo, computation_delay=delay, feedforward=feedforward,
        feedforward_hold=sampled_feedforward,
        desired_motor_state=desired,
        motor_torque=servo.control_output, motor_command=servo.command_output,
        desired_position=position_only.get_output_port(), logger=logger,
        log_columns=log_columns,
        static_torque=static_torque, trajectory=trajectory, torque=torque, deflection_torque=compensated,
        compensation=mode, traversal_time=traversal_time, gear_ratio=r,
        stiffness=params.stiffness, rotor_inertia=params.motor_inertia, motor_torque_limit=u_max,
        servo_period=servo_period, plant_time_step=plant_time_step)
