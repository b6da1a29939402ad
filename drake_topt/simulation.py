"""Closed-loop simulation of a planned motion on a flexible-joint robot (paper, Section IV.A).

The diagram (all torques in N m; "motor side" is before the gearbox, "link side" after it)::

    TrajectorySource(q_d) ──[R]──────────────┐
    TrajectorySource(tau_d) ─[R/K]──(opt.)───┴─► desired_state ┐
                                                               PidController ─► Adder ─► (Saturation) ─► motor_torque
                    motor_state ─► estimated_state ────────────┘     ▲                        │
    TrajectorySource(tau_d) ─[R^-1]─► u_ff ──────────────────────────┘                        ▼
    MultibodyPlant (link side, no reflected rotor inertia, joint damping = Dv) ◄─ actuation ─ FlexibleJointDrive
          ▲ applied_generalized_force ─ CoulombFriction ◄─ state ─┘      (state ─► link_state)
          └─ body poses / velocities / accelerations ─► Accelerometer (tool frame)

The control law is the paper's (12), motor side::

    u = u_ff + K_P e + K_V e' + K_I int(e),    e = theta_d - theta,    u_ff = R^-1 tau_d

with ``theta_d = R q_d`` or, by default, the deflection-compensated ``theta_d = R (q_d + tau_d / K)``
(see :func:`add_flexible_robot`).
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import time
from pathlib import Path

import numpy as np

from drake_topt.errors import SimulationDivergedError

__all__ = ["DeflectionCompensation", "FlexibleRobotSystems", "add_flexible_robot",
           "SimulationResult", "simulate", "INTEGRATION_SCHEMES"]

#: Integration schemes accepted by :func:`simulate` (Drake's ``SimulatorConfig`` names).
INTEGRATION_SCHEMES = ("runge_kutta2", "runge_kutta3", "runge_kutta5", "bogacki_shampine3",
                       "radau1", "radau3", "implicit_euler", "velocity_implicit_euler")


class DeflectionCompensation(enum.Enum):
    """Which spring deflection the motor reference theta_d anticipates (``theta_d = R (q_d + d)``).

    The feedforward u_ff = R^-1 tau_d makes the joint spring carry (almost) tau_d, so the motor must
    run ahead of the link by r tau_s / K. A reference that ignores this makes the PID fight the
    feedforward, and the link sags off the path by tau_s / K.

    - ``NONE``: theta_d = R q_d, the paper's (12) read literally. The link sags by tau_s / K.
    - ``GRAVITY`` (default): d = g(q_d) / K. Removes the static sag, the largest steady part of the
      deflection, and stays smooth because g(q_d(t)) is smooth even when tau_d jumps.
    - ``FULL``: d = tau_s,d / K with tau_s,d = tau_d - J_m r^2 q_d'' (the planned spring torque,
      i.e. tau_d without the rotor's share), and theta_d' from its time derivative. Exact for a
      quasi-static spring, but where tau_d jumps (bang-bang plans) the reference jumps by
      r Delta tau / K and its velocity spikes, which the PID turns into torque spikes many times the
      motor limit; use it with smooth plans.
    """

    NONE = "none"
    GRAVITY = "gravity"
    FULL = "full"


def _deflection_torque(robot, trajectory, torque, mode, rotor_inertia, dt):
    """The torque whose deflection theta_d anticipates, as a PiecewisePolynomial on a grid of dt."""
    from pydrake.trajectories import PiecewisePolynomial

    t0, t1 = trajectory.start_time(), trajectory.end_time()
    num = max(int(np.ceil((t1 - t0) / dt)), 2) + 1
    times = np.linspace(t0, t1, num)
    if hasattr(torque, "get_segment_times") and mode is DeflectionCompensation.FULL:
        times = np.union1d(times, [t for t in torque.get_segment_times() if t0 <= t <= t1])
    q = trajectory.vector_values(times).T
    plant = robot.plant
    context = plant.CreateDefaultContext()
    if mode is DeflectionCompensation.GRAVITY:
        values = np.empty_like(q)
        for k in range(times.size):
            plant.SetPositions(context, q[k])
            values[k] = -plant.CalcGravityGeneralizedForces(context)
        return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(times, values.T)
    if mode is DeflectionCompensation.FULL:
        qdd = trajectory.MakeDerivative(2).vector_values(times).T
        values = torque.vector_values(times).T - rotor_inertia * robot.gear_ratio ** 2 * qdd
        return PiecewisePolynomial.FirstOrderHold(times, values.T)
    raise ValueError(f"no deflection torque for {mode}")  # NONE never gets here


# ---------------------------------------------------------------------------------------------
# The diagram
# ---------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class FlexibleRobotSystems:
    """What :func:`add_flexible_robot` added to a builder.

    Attributes:
        plant, scene_graph: the link-side ``MultibodyPlant`` (continuous, joint damping Dv, no
            reflected rotor inertia) and its ``SceneGraph``.
        drive: the :class:`~drake_topt.systems.FlexibleJointDrive`.
        friction: the :class:`~drake_topt.systems.CoulombFriction`.
        controller: Drake's ``PidController`` on the motor-side error.
        feedforward: ``MatrixGain`` whose output is u_ff = R^-1 tau_d (N m, motor side).
        desired_motor_state: system whose output 0 is [theta_d, theta_d_dot] (rad, rad/s, motor
            side), the controller's ``desired_state``.
        control_sum: the ``Adder`` u_ff + PID.
        saturation: Drake's ``Saturation`` at the motor torque limits, or None.
        motor_torque: output port of the applied motor torque u (N m, motor side).
        accelerometer: Drake's ``Accelerometer`` at the tool frame (specific force, m/s^2, tool
            frame coordinates).
        loggers: ``VectorLogSink`` s by name: ``plant_state`` [q, q_dot], ``motor_state``
            [theta, theta_dot], ``motor_torque`` (u applied), ``feedforward`` (u_ff),
            ``desired_motor_state`` [theta_d, theta_d_dot], ``accelerometer``.
        trajectory, torque: the planned q_d(t) and tau_d(t), extended by a hold segment (see
            :func:`add_flexible_robot`); these are what the sources play.
        traversal_time: end of the planned motion, s.
        gear_ratio, stiffness: r and K, shape (n,), used for the initial condition.
    """

    plant: object
    scene_graph: object
    drive: object
    friction: object
    controller: object
    feedforward: object
    desired_motor_state: object
    control_sum: object
    saturation: object
    motor_torque: object
    accelerometer: object
    loggers: dict
    trajectory: object
    torque: object
    deflection_torque: object
    compensation: DeflectionCompensation
    traversal_time: float
    gear_ratio: np.ndarray
    stiffness: np.ndarray
    rotor_inertia: np.ndarray

    def set_initial_state(self, root_context) -> None:
        """Set the state in which the loop would hold the plan's start, at its start time t0.

        The motor sits at its reference, theta = theta_d(t0) = r (q_d(t0) + tau_c(t0) / K) (tau_c
        the compensated torque of :class:`DeflectionCompensation`, zero for ``NONE``), and the link
        where the spring puts it, q = theta / r - tau_s / K, with tau_s the spring torque before the
        start: the static gravity torque g(q_d(t0)) for a plan that starts at rest (the arm stood
        still), else the planned spring torque tau_d(t0) - J_m r^2 q_d''(t0). So with ``GRAVITY``
        compensation (the default) a rest start has q = q_d(t0) exactly and zero tracking error;
        with ``NONE`` the link starts sagged by g / K, as a real arm would.
        Velocities: q_dot = q_d'(t0), theta_dot = r q_d'(t0). The PID integrator starts at zero.
        """
        t0 = self.trajectory.start_time()
        q_d = np.asarray(self.trajectory.value(t0)).reshape(-1)
        v_d = np.asarray(self.trajectory.EvalDerivative(t0, 1)).reshape(-1)
        a_d = np.asarray(self.trajectory.EvalDerivative(t0, 2)).reshape(-1)
        tau_c = (np.zeros_like(q_d) if self.deflection_torque is None
                 else np.asarray(self.deflection_torque.value(t0)).reshape(-1))
        root_context.SetTime(t0)
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        if np.all(np.abs(v_d) < 1e-9):
            # A plan that starts at rest: before t0 the arm stood still, so the spring carries the
            # static torque g(q_d(t0)), not the planned tau_d(t0) (which already accelerates).
            self.plant.SetPositions(plant_context, q_d)
            tau_s = -self.plant.CalcGravityGeneralizedForces(plant_context)
        else:
            tau_s = (np.asarray(self.torque.value(t0)).reshape(-1)
                     - self.rotor_inertia * self.gear_ratio ** 2 * a_d)
        self.plant.SetPositions(plant_context, q_d + (tau_c - tau_s) / self.stiffness)
        self.plant.SetVelocities(plant_context, v_d)
        drive_context = self.drive.GetMyMutableContextFromRoot(root_context)
        self.drive.set_motor_state(drive_context, self.gear_ratio * (q_d + tau_c / self.stiffness),
                                   self.gear_ratio * v_d)


def _plan_parts(plan):
    try:
        trajectory, torque = plan.trajectory, plan.torque
    except AttributeError:
        raise ValueError("plan must have .trajectory (q_d(t)) and .torque (tau_d(t)) "
                         "Trajectory attributes") from None
    traversal_time = float(getattr(plan, "traversal_time", trajectory.end_time()
                                   - trajectory.start_time()))
    return trajectory, torque, traversal_time


def _extend_with_hold(robot, trajectory, torque, hold_time: float):
    """Append a hold segment to q_d(t) and tau_d(t): q_d(T) at rest and its static torque g(q_d(T)).

    A time-optimal plan ends with a nonzero deceleration, so tau_d(T) is not the torque that holds
    the arm; playing it (clamped) after T would push the arm away during the settle phase.
    """
    from pydrake.trajectories import CompositeTrajectory, PiecewisePolynomial

    t_end = trajectory.end_time()
    q_end = np.asarray(trajectory.value(t_end)).reshape(-1)
    plant = robot.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q_end)
    plant.SetVelocities(context, np.zeros(plant.num_velocities()))
    tau_hold = -plant.CalcGravityGeneralizedForces(context)
    breaks = [t_end, t_end + hold_time]
    q_hold = PiecewisePolynomial.FirstOrderHold(breaks, np.column_stack([q_end, q_end]))
    tau_hold = PiecewisePolynomial.FirstOrderHold(breaks, np.column_stack([tau_hold, tau_hold]))
    torque_end = torque.end_time()
    if not np.isclose(torque_end, t_end, rtol=0, atol=1e-9):
        raise ValueError(f"plan.torque ends at {torque_end} s but plan.trajectory at {t_end} s")
    return (CompositeTrajectory([trajectory, q_hold]), CompositeTrajectory([torque, tau_hold]))


def add_flexible_robot(*, builder, robot, drive, plan,
                       deflection_compensation=DeflectionCompensation.GRAVITY,
                       saturate_motor_torque: bool = False, coulomb_smoothing: float = 1e-2,
                       hold_time: float = 1.0, log_period: float = 1e-3) -> FlexibleRobotSystems:
    """Add a flexible-joint robot tracking ``plan`` with the controller (12) to ``builder``.

    Args:
        builder: a ``DiagramBuilder``.
        robot: the :class:`~drake_topt.robot.Robot` (gear ratios, friction, limits, URDF).
        drive: :class:`~drake_topt.drive.DriveParameters` (validated against ``robot``).
        plan: the planner's result, or anything with ``trajectory`` (q_d(t), rad, with
            derivatives), ``torque`` (tau_d(t), N m, link side, n x 1) and ``traversal_time`` (s).
        deflection_compensation: a :class:`DeflectionCompensation` (or its value, ``"none"``,
            ``"gravity"``, ``"full"``); default ``GRAVITY``: it removes the static sag without
            turning the torque jumps of a time-optimal plan into reference jumps (on the bundled
            M-16iB time-optimal plan ``FULL`` asked for peak motor torques of about 100 times the
            limit, ``GRAVITY`` and ``NONE`` about 1.2 times; ``GRAVITY`` ends with no static
            TCP error, ``NONE`` with the sag).
        saturate_motor_torque: clip u at +- the motor-side limits (Drake's ``Saturation``).
        coulomb_smoothing: v_eps of :class:`~drake_topt.systems.CoulombFriction`, rad/s. The
            default 1e-2 rad/s is 4 times faster to integrate than 1e-3 on the bundled M-16iB
            (whose wrist link inertia is only 1.7e-3 kg m^2, so Fc / v_eps makes the friction very
            stiff) and changed its tracking metrics by less than 0.1 %.
        hold_time: length of the hold segment appended to the plan, s (beyond it the sources
            keep the final value).
        log_period: sampling period of the loggers, s.

    Returns:
        :class:`FlexibleRobotSystems`; call its ``set_initial_state`` on the root context.
    """
    from pydrake.systems.controllers import PidController
    from pydrake.systems.primitives import (Adder, LogVectorOutput, MatrixGain, Saturation,
                                            TrajectorySource)
    from pydrake.systems.sensors import Accelerometer

    from drake_topt.systems import CoulombFriction, FlexibleJointDrive

    if not (np.isfinite(log_period) and log_period > 0):
        raise ValueError(f"log_period must be > 0 s, got {log_period}")
    if not (np.isfinite(hold_time) and hold_time > 0):
        raise ValueError(f"hold_time must be > 0 s, got {hold_time}")
    try:
        mode = DeflectionCompensation(deflection_compensation)
    except ValueError:
        raise ValueError(f"unknown deflection_compensation {deflection_compensation!r}; choose "
                         f"one of {[m.value for m in DeflectionCompensation]}") from None
    params = drive.resolved(robot)
    n = robot.num_joints
    r = params.gear_ratio
    trajectory, torque, traversal_time = _plan_parts(plan)
    if trajectory.rows() != n or torque.rows() != n:
        raise ValueError(f"plan has {trajectory.rows()} positions and {torque.rows()} torques; "
                         f"robot {robot.name!r} has {n} joints")
    trajectory, torque = _extend_with_hold(robot, trajectory, torque, hold_time)

    plant, scene_graph = robot.make_plant(builder, reflected_inertia=False, joint_damping=True)
    plant.set_name(f"{robot.name}_plant")

    drive_system = builder.AddNamedSystem("flexible_drive", FlexibleJointDrive(
        gear_ratio=r, motor_inertia=params.motor_inertia, stiffness=params.stiffness,
        damping=params.damping, motor_viscous=params.motor_viscous))
    friction = builder.AddNamedSystem("coulomb_friction", CoulombFriction(
        robot.coulomb, velocity_smoothing=coulomb_smoothing))

    # Actuation: the drive works in velocity order; the plant's actuation input in actuator order.
    B = plant.MakeActuationMatrix()  # generalized force = B u
    if np.allclose(B, np.eye(n)):
        builder.Connect(drive_system.actuation_output, plant.get_actuation_input_port())
    else:
        to_actuators = builder.AddNamedSystem("to_actuator_order", MatrixGain(B.T))
        builder.Connect(drive_system.actuation_output, to_actuators.get_input_port())
        builder.Connect(to_actuators.get_output_port(), plant.get_actuation_input_port())
    builder.Connect(plant.get_state_output_port(), drive_system.link_state_input)
    builder.Connect(plant.get_state_output_port(), friction.state_input)
    builder.Connect(friction.generalized_force_output,
                    plant.get_applied_generalized_force_input_port())

    # Reference and feedforward.
    trajectory_source = builder.AddNamedSystem(
        "planned_trajectory", TrajectorySource(trajectory, output_derivative_order=1))
    torque_source = builder.AddNamedSystem("planned_torque", TrajectorySource(torque))
    feedforward = builder.AddNamedSystem("feedforward", MatrixGain(np.diag(1.0 / r)))
    builder.Connect(torque_source.get_output_port(), feedforward.get_input_port())

    R2 = np.diag(np.concatenate([r, r]))
    link_to_motor = builder.AddNamedSystem("link_to_motor_reference", MatrixGain(R2))
    builder.Connect(trajectory_source.get_output_port(), link_to_motor.get_input_port())
    deflection_torque = None
    if mode is DeflectionCompensation.NONE:
        desired = link_to_motor
    else:
        # A grid of 1 ms (or finer for short plans) resolves g(q_d(t)) and tau_s,d(t) well.
        deflection_torque = _deflection_torque(robot, trajectory, torque, mode,
                                               params.motor_inertia,
                                               dt=min(1e-3, (trajectory.end_time()
                                                             - trajectory.start_time()) / 200))
        deflection_source = builder.AddNamedSystem(
            "deflection_torque", TrajectorySource(deflection_torque, output_derivative_order=1))
        deflection = builder.AddNamedSystem(
            "deflection_reference", MatrixGain(np.diag(np.concatenate([r, r])
                                                       / np.concatenate([params.stiffness] * 2))))
        builder.Connect(deflection_source.get_output_port(), deflection.get_input_port())
        desired = builder.AddNamedSystem("desired_motor_state", Adder(2, 2 * n))
        builder.Connect(link_to_motor.get_output_port(), desired.get_input_port(0))
        builder.Connect(deflection.get_output_port(), desired.get_input_port(1))

    controller = builder.AddNamedSystem("pid", PidController(kp=params.kp, ki=params.ki,
                                                             kd=params.kd))
    builder.Connect(drive_system.motor_state_output, controller.get_input_port_estimated_state())
    builder.Connect(desired.get_output_port(0), controller.get_input_port_desired_state())
    control_sum = builder.AddNamedSystem("control_sum", Adder(2, n))
    builder.Connect(feedforward.get_output_port(), control_sum.get_input_port(0))
    builder.Connect(controller.get_output_port_control(), control_sum.get_input_port(1))
    saturation = None
    motor_torque = control_sum.get_output_port()
    if saturate_motor_torque:
        u_max = robot.motor_torque_upper
        saturation = builder.AddNamedSystem("motor_torque_limit", Saturation(-u_max, u_max))
        builder.Connect(motor_torque, saturation.get_input_port())
        motor_torque = saturation.get_output_port()
    builder.Connect(motor_torque, drive_system.motor_torque_input)

    # Accelerometer at the tool frame: specific force a_WS - g, in tool-frame coordinates.
    tool = plant.GetFrameByName(robot.tool_frame)
    accelerometer = builder.AddNamedSystem("tool_accelerometer", Accelerometer(
        body=tool.body(), X_BS=tool.GetFixedPoseInBodyFrame(),
        gravity_vector=plant.gravity_field().gravity_vector()))
    builder.Connect(plant.get_body_poses_output_port(), accelerometer.get_body_poses_input_port())
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    accelerometer.get_body_velocities_input_port())
    builder.Connect(plant.get_body_spatial_accelerations_output_port(),
                    accelerometer.get_body_accelerations_input_port())

    loggers = {}
    for name, port in (("plant_state", plant.get_state_output_port()),
                       ("motor_state", drive_system.motor_state_output),
                       ("motor_torque", motor_torque),
                       ("feedforward", feedforward.get_output_port()),
                       ("desired_motor_state", desired.get_output_port(0)),
                       ("accelerometer", accelerometer.get_measurement_output_port())):
        loggers[name] = LogVectorOutput(port, builder, publish_period=log_period)
        loggers[name].set_name(f"log_{name}")

    return FlexibleRobotSystems(
        plant=plant, scene_graph=scene_graph, drive=drive_system, friction=friction,
        controller=controller, feedforward=feedforward, desired_motor_state=desired,
        control_sum=control_sum, saturation=saturation, motor_torque=motor_torque,
        accelerometer=accelerometer, loggers=loggers, trajectory=trajectory, torque=torque,
        deflection_torque=deflection_torque, compensation=mode, traversal_time=traversal_time,
        gear_ratio=r, stiffness=params.stiffness, rotor_inertia=params.motor_inertia)


# ---------------------------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class SimulationResult:
    """A closed-loop run. Time series have K samples (every ``log_period``), n joints.

    Attributes:
        robot_name: the robot.
        joint_names: the joints, in the column order of the (K, n) arrays.
        t: shape (K,), s.
        q, q_desired: shape (K, n), link angle and planned link angle, rad, link side.
        link_error: q_desired - q, shape (K, n), rad, link side.
        theta, theta_desired: shape (K, n), motor angle and the controller's reference, rad, motor
            side.
        tracking_error: theta_desired - theta, shape (K, n), rad, motor side (e of (12)).
        tcp_error: p_WT(q_desired) - p_WT(q), shape (K, 3), m, world frame (tool frame origin).
        tcp_error_norm: shape (K,), m.
        u_applied, u_feedforward: shape (K, n), N m, motor side (u and u_ff of (12)).
        motor_torque_limit: shape (n,), N m, motor side (R^-1 tau_max).
        accelerometer: shape (K, 3), m/s^2, tool-frame coordinates: specific force a_WT - g
            (gravity included: at rest it reads 9.81 m/s^2 upwards).
        accelerometer_planned: shape (K, 3), m/s^2: what an ideal accelerometer would read on the
            rigid planned motion (q_d, q_d', q_d''), in the planned tool frame.
        traversal_time, end_time: end of the plan and of the simulation, s.
        metrics: summary numbers (see :func:`simulate`).
    """

    robot_name: str
    joint_names: tuple
    t: np.ndarray
    q: np.ndarray
    q_desired: np.ndarray
    link_error: np.ndarray
    theta: np.ndarray
    theta_desired: np.ndarray
    tracking_error: np.ndarray
    tcp_error: np.ndarray
    tcp_error_norm: np.ndarray
    u_applied: np.ndarray
    u_feedforward: np.ndarray
    motor_torque_limit: np.ndarray
    accelerometer: np.ndarray
    accelerometer_planned: np.ndarray
    traversal_time: float
    end_time: float
    metrics: dict

    def __repr__(self) -> str:
        m = self.metrics
        return (f"SimulationResult({self.robot_name!r}, {self.t.size} samples to "
                f"{self.end_time:.3f} s, peak tracking error {m['peak_tracking_error_max']:.3g} "
                f"rad (motor), peak TCP error {m['peak_tcp_error'] * 1e3:.3g} mm, real-time "
                f"factor {m['real_time_factor']:.2f})")


def _default_drive(robot):
    from drake_topt.drive import DriveParameters, bundled_drive_path
    from drake_topt.robot import BUNDLED_MODELS

    if robot.name in BUNDLED_MODELS and bundled_drive_path(robot.name).is_file():
        return DriveParameters.bundled(robot.name)
    return DriveParameters.for_robot(robot)


#: Longest interval between two divergence checks, s (shorter if ``log_period`` is).
_MONITOR_PERIOD = 1e-3


@functools.cache
def _divergence_monitor_class():
    from pydrake.systems.framework import EventStatus, LeafSystem

    class DivergenceMonitor(LeafSystem):
        """Stops the simulation when the loop has run away (checked every ``period`` s).

        A periodic publish event rather than a per-step ``Simulator`` monitor: the check runs in
        Python, and at every integrator step it cost about a third of the simulation's time. At
        the loggers' period it adds no step boundary. Fills ``divergence`` (time, joint,
        message) and fails the event, which makes the simulator throw.
        """

        def __init__(self, systems, joint_names, *, threshold, period):
            super().__init__()
            n = len(joint_names)
            self._trajectory = systems.trajectory
            self._gear = np.asarray(systems.gear_ratio, dtype=float)
            self._joint_names = tuple(joint_names)
            self._threshold = float(threshold)
            self._n = n
            self.divergence = {}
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
            q_d = self._trajectory.value(t).reshape(-1)
            # Link error, and the motor's deviation expressed link side (the motor runs away
            # first when the motor loop is unstable, filtered from the link by the spring).
            for what, err in (("link", np.abs(q_d - x[:n])),
                              ("motor (link-side equivalent)", np.abs(q_d - theta[:n] / self._gear))):
                j = int(np.argmax(err))
                if err[j] > self._threshold:
                    return self._fail(time=t, joint=self._joint_names[j],
                                      message=f"{what} tracking error {err[j]:.3g} rad > "
                                              f"{self._threshold} rad")
            return EventStatus.Succeeded()

    return DivergenceMonitor


def simulate(robot, result, *, drive=None, settle_time: float = 0.3,
             integration_scheme: str = "radau3", accuracy: float = 1e-3,
             max_step_size: float = 1e-2,
             deflection_compensation=DeflectionCompensation.GRAVITY,
             saturate_motor_torque: bool = False, coulomb_smoothing: float = 1e-2,
             log_period: float = 1e-3, divergence_threshold: float = 1.0,
             meshcat_html=None) -> SimulationResult:
    """Simulate the planned motion ``result`` on the flexible-joint robot under control law (12).

    Runs from the plan's start to ``traversal_time + settle_time`` (the plan is held at its end
    pose after ``traversal_time``), starting from the plan-consistent state of
    :meth:`FlexibleRobotSystems.set_initial_state`.

    Args:
        robot: the :class:`~drake_topt.robot.Robot` the plan was made for.
        result: the planner's result (``trajectory``, ``torque``, ``traversal_time``).
        drive: :class:`~drake_topt.drive.DriveParameters`; default: the bundled robot's
            ``drive.yaml``.
        settle_time: simulated time after the end of the plan, s.
        integration_scheme: a Drake integrator name (one of :data:`INTEGRATION_SCHEMES`). The
            default, the error-controlled implicit ``radau3`` (L-stable), was the fastest on the
            bundled M-16iB: near rest the smoothed Coulomb friction makes the link dynamics stiff
            (about Fc / v_eps / I), which holds an explicit integrator to tiny steps. With
            ``runge_kutta3`` at 1e-4 the bundled time-optimal and smooth plans (N = 300 to 4800)
            ran 1.4 to 2.8 times slower with metrics within 0.03 % of ``radau3`` at 1e-3.
        accuracy: the integrator's target accuracy (Drake's ``SimulatorConfig.accuracy``).
            ``radau3`` at 3e-3 needed ten times more steps on the bundled time-optimal plan
            (Newton failures). ``runge_kutta3`` needs about 1e-4: looser settings (1e-2, 2e-2)
            kept the metrics within 0.4 % but let the friction-stiff modes at rest chatter (the
            accelerometer of a resting test arm read 9.6 instead of 9.81 m/s^2).
        max_step_size: largest integrator step, s.
        deflection_compensation, saturate_motor_torque, coulomb_smoothing, log_period: see
            :func:`add_flexible_robot`.
        divergence_threshold: largest |q_d - q| and |q_d - theta / r| (rad, link side) still
            considered a tracking error rather than a diverged simulation.
        meshcat_html: if given, a path where a self-contained Meshcat HTML recording of the run is
            written (no network resources; open it in any browser).

    Returns:
        :class:`SimulationResult`. Its ``metrics`` (per-joint values are lists in joint order):
        ``peak_tracking_error`` (max_t |theta_d - theta|, rad, motor side) and
        ``peak_tracking_error_max``; ``rms_tracking_error`` (rad, motor side);
        ``peak_link_error`` (max_t |q_d - q|, rad) and ``peak_link_error_max``;
        ``peak_tcp_error`` (max_t ||p_WT(q_d) - p_WT(q)||, m) and ``final_tcp_error`` (at the
        end of the settle phase, m); ``peak_torque_deviation``
        (max_t |u - u_ff|, N m, motor side) and ``peak_torque_deviation_max``;
        ``peak_applied_torque_ratio`` (max_t |u| / u_max, per joint) and
        ``peak_applied_torque_ratio_max`` (> 1 means the unsaturated controller asked for more
        than the motor can give); ``peak_accelerometer_deviation`` (max_t ||a_meas - a_planned||,
        m/s^2, where a_planned is what the accelerometer would read on the rigid planned motion:
        the deviation isolates the vibration the flexible drive adds); ``wall_time`` (s spent in
        the integrator), ``real_time_factor`` (simulated s per wall-clock s), ``num_steps``.

    Raises:
        ValueError: bad arguments or drive parameters.
        SimulationDivergedError: the state became non-finite, |q_d - q| exceeded
            ``divergence_threshold`` (reports time and joint), or the integrator failed.
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder

    if integration_scheme not in INTEGRATION_SCHEMES:
        raise ValueError(f"unknown integration_scheme {integration_scheme!r}; choose one of "
                         f"{list(INTEGRATION_SCHEMES)}")
    for name, value in (("settle_time", settle_time), ("accuracy", accuracy),
                        ("max_step_size", max_step_size),
                        ("divergence_threshold", divergence_threshold)):
        if not np.isfinite(value) or value < 0 or (value == 0 and name != "settle_time"):
            raise ValueError(f"{name} must be finite and > 0, got {value}")
    if drive is None:
        drive = _default_drive(robot)

    builder = DiagramBuilder()
    systems = add_flexible_robot(builder=builder, robot=robot, drive=drive, plan=result,
                                 deflection_compensation=deflection_compensation,
                                 saturate_motor_torque=saturate_motor_torque,
                                 coulomb_smoothing=coulomb_smoothing,
                                 hold_time=max(settle_time, log_period), log_period=log_period)
    monitor = builder.AddNamedSystem("divergence_monitor", _divergence_monitor_class()(
        systems, robot.joint_names, threshold=divergence_threshold,
        period=min(log_period, _MONITOR_PERIOD)))
    builder.Connect(systems.plant.get_state_output_port(), monitor.link_state_input)
    builder.Connect(systems.drive.motor_state_output, monitor.motor_state_input)
    meshcat = visualizer = None
    if meshcat_html is not None:
        from pydrake.geometry import Meshcat, MeshcatVisualizer

        meshcat = Meshcat()
        visualizer = MeshcatVisualizer.AddToBuilder(builder, systems.scene_graph, meshcat)
    diagram = builder.Build()
    diagram.set_name(f"{robot.name}_flexible_closed_loop")

    simulator = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(
        integration_scheme=integration_scheme, max_step_size=max_step_size, accuracy=accuracy,
        use_error_control=True, target_realtime_rate=0.0, publish_every_time_step=False),
        simulator)
    root = simulator.get_mutable_context()
    systems.set_initial_state(root)
    t0 = root.get_time()
    t_end = systems.traversal_time + t0 + settle_time

    divergence = monitor.divergence
    if visualizer is not None:
        visualizer.StartRecording(False)
    wall_start = time.perf_counter()
    try:
        simulator.Initialize()
        simulator.AdvanceTo(t_end)
    except RuntimeError as e:
        t_fail = root.get_time()
        if divergence:
            where = f" at joint {divergence['joint']!r}" if divergence["joint"] else ""
            raise SimulationDivergedError(
                f"simulation diverged at t = {divergence['time']:.4f} s{where}: "
                f"{divergence['message']}") from None
        raise SimulationDivergedError(
            f"simulation failed at t = {t_fail:.4f} s (integrator: {e})") from e
    wall_time = time.perf_counter() - wall_start
    num_steps = simulator.get_num_steps_taken()

    if visualizer is not None:
        visualizer.StopRecording()
        visualizer.PublishRecording()
        Path(meshcat_html).write_text(meshcat.StaticHtml())
        del visualizer, meshcat

    return _collect(robot, systems, root, wall_time=wall_time, num_steps=num_steps,
                    t_end=t_end)


# ---------------------------------------------------------------------------------------------
# Post-processing
# ---------------------------------------------------------------------------------------------
def _collect(robot, systems, root, *, wall_time, num_steps, t_end) -> SimulationResult:
    from pydrake.multibody.tree import JacobianWrtVariable

    n = robot.num_joints
    logs = {name: logger.FindLog(root)
            for name, logger in systems.loggers.items()}
    t = logs["plant_state"].sample_times()
    data = {}
    for name, log in logs.items():
        d = log.data().T
        if d.shape[0] != t.size or not np.allclose(log.sample_times(), t):
            raise RuntimeError(f"logger {name!r} sampled at different times")  # internal error
        if not np.all(np.isfinite(d)):
            raise SimulationDivergedError(f"non-finite values logged in {name!r}")
        data[name] = d

    trajectory = systems.trajectory
    q_desired = trajectory.vector_values(t).T
    v_desired = trajectory.MakeDerivative(1).vector_values(t).T
    a_desired = trajectory.MakeDerivative(2).vector_values(t).T
    q = data["plant_state"][:, :n]
    theta = data["motor_state"][:, :n]
    theta_desired = data["desired_motor_state"][:, :n]

    # Cartesian quantities on the rigid kinematics (identical in the simulated plant).
    plant = robot.plant
    context = plant.CreateDefaultContext()
    tool = plant.GetFrameByName(robot.tool_frame)
    world = plant.world_frame()
    gravity = plant.gravity_field().gravity_vector()
    origin = np.zeros(3)
    K = t.size
    p_actual = np.empty((K, 3))
    p_desired = np.empty((K, 3))
    a_planned = np.empty((K, 3))
    for k in range(K):
        plant.SetPositions(context, q[k])
        p_actual[k] = plant.CalcPointsPositions(context, tool, origin, world).reshape(3)
        plant.SetPositions(context, q_desired[k])
        plant.SetVelocities(context, v_desired[k])
        X_WT = plant.CalcRelativeTransform(context, world, tool)
        J = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, tool, origin,
                                                    world, world)
        bias = plant.CalcBiasTranslationalAcceleration(context, JacobianWrtVariable.kV, tool,
                                                       origin, world, world).reshape(3)
        p_desired[k] = X_WT.translation()
        a_planned[k] = X_WT.rotation().inverse().multiply(J @ a_desired[k] + bias - gravity)
    tcp_error = p_desired - p_actual
    tcp_norm = np.linalg.norm(tcp_error, axis=1)

    tracking = theta_desired - theta
    link_error = q_desired - q
    u = data["motor_torque"]
    u_ff = data["feedforward"]
    u_max = np.asarray(robot.motor_torque_upper, dtype=float)
    acc = data["accelerometer"]
    sim_time = float(t_end - t[0])

    def per_joint(x):
        return [float(v) for v in x]

    peak_track = np.max(np.abs(tracking), axis=0)
    peak_link = np.max(np.abs(link_error), axis=0)
    peak_dev = np.max(np.abs(u - u_ff), axis=0)
    peak_ratio = np.max(np.abs(u), axis=0) / u_max
    metrics = {
        "peak_tracking_error": per_joint(peak_track),
        "peak_tracking_error_max": float(peak_track.max()),
        "rms_tracking_error": per_joint(np.sqrt(np.mean(tracking ** 2, axis=0))),
        "peak_link_error": per_joint(peak_link),
        "peak_link_error_max": float(peak_link.max()),
        "peak_tcp_error": float(tcp_norm.max()),
        "final_tcp_error": float(tcp_norm[-1]),
        "peak_torque_deviation": per_joint(peak_dev),
        "peak_torque_deviation_max": float(peak_dev.max()),
        "peak_applied_torque_ratio": per_joint(peak_ratio),
        "peak_applied_torque_ratio_max": float(peak_ratio.max()),
        "peak_accelerometer_deviation": float(np.max(np.linalg.norm(acc - a_planned, axis=1))),
        "wall_time": float(wall_time),
        "real_time_factor": float(sim_time / wall_time) if wall_time > 0 else float("inf"),
        "num_steps": int(num_steps),
    }
    for arr in (t, q, q_desired, link_error, theta, theta_desired, tracking, tcp_error, tcp_norm,
                u, u_ff, u_max, acc, a_planned):
        arr.setflags(write=False)
    return SimulationResult(
        robot_name=robot.name, joint_names=tuple(robot.joint_names), t=t, q=q,
        q_desired=q_desired, link_error=link_error, theta=theta, theta_desired=theta_desired,
        tracking_error=tracking, tcp_error=tcp_error, tcp_error_norm=tcp_norm, u_applied=u,
        u_feedforward=u_ff, motor_torque_limit=u_max, accelerometer=acc,
        accelerometer_planned=a_planned, traversal_time=float(systems.traversal_time),
        end_time=float(t_end), metrics=metrics)
