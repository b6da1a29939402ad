"""Running the closed loop: :func:`simulate` builds the diagram, advances it under a wall-clock
budget with progress reports, optionally records it for Meshcat, and returns the result."""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path

import numpy as np

from drake_topt.errors import SimulationDivergedError, SimulationTimeoutError
from drake_topt.simulation.diagram import DEFAULT_PLANT_TIME_STEP, add_flexible_robot
from drake_topt.simulation.reference import DeflectionCompensation
from drake_topt.validation import duration, nonnegative, positive
from drake_topt.simulation.result import SimulationResult, collect_result, tool_kinematics

__all__ = ["simulate", "default_simulator_config", "default_drive", "record_meshcat_html",
           "PLANNED_PATH_NAME"]

#: Interval between two divergence checks, s.
_MONITOR_PERIOD = 1e-2

#: Simulated time advanced between two wall-clock checks, s.
_CHUNK = 0.02


def default_simulator_config():
    """The ``SimulatorConfig`` :func:`simulate` uses when given none.

    ``radau3`` (L-stable, error-controlled) at accuracy 1e-3 and steps of at most 1 ms, no
    real-time pacing, no publish at every step. It matters only for a continuous plant
    (``plant_time_step=0``): with the default discrete plant the diagram has no continuous state
    and the simulator only runs periodic events, so the integrator fields are unused (and
    ``target_realtime_rate`` / ``publish_every_time_step`` keep their meaning). On the continuous
    bundled M-16iB, ``runge_kutta3`` at 1e-4 was 1.4 to 2.8 times slower than ``radau3`` at 1e-3
    with metrics within 0.03 %.
    """
    from pydrake.systems.analysis import SimulatorConfig

    return SimulatorConfig(integration_scheme="radau3", max_step_size=1e-3, accuracy=1e-3,
                           use_error_control=True, target_realtime_rate=0.0,
                           publish_every_time_step=False)


def default_drive(robot):
    """The bundled robot's ``drive.yaml`` as :class:`~drake_topt.drive.DriveParameters`; for any
    other robot, the drive derived from its link inertias
    (:meth:`~drake_topt.drive.DriveParameters.for_robot`).

    A bundled robot loaded with its own ``rotor_inertia`` (an override) keeps the bundled drive
    with that rotor inertia as the motors' (kg m^2, motor side), so that the simulated motors are
    the ones the plan was made for."""
    import dataclasses

    from drake_topt.drive import DriveParameters, bundled_drive_path
    from drake_topt.robot import BUNDLED_MODELS

    if robot.name in BUNDLED_MODELS and bundled_drive_path(robot.name).is_file():
        drive = DriveParameters.bundled(robot.name)
        rotor = np.asarray(robot.rotor_inertia, float)
        if len(drive.motor_inertia) and not np.allclose(drive.motor_inertia, rotor, rtol=1e-9,
                                                        atol=0.0):
            drive = dataclasses.replace(drive, motor_inertia=[float(x) for x in rotor])
        return drive
    return DriveParameters.for_robot(robot)


@contextlib.contextmanager
def _quiet_drake_info():
    """Drop Drake's INFO lines (e.g. "Meshcat listening for connections at ...") meanwhile."""
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(max(logging.WARNING, level))
    try:
        yield
    finally:
        logger.setLevel(level)


def _tool_path(robot, trajectory, t0, t1, num=400):
    """Tool-frame origin along q_d(t), shape (3, num), m, world frame."""
    q = trajectory.vector_values(np.linspace(t0, t1, num)).T
    zeros = np.zeros_like(q)
    return tool_kinematics(robot, q, zeros, zeros)[0].T


#: Meshcat path of the planned tool path line in a recording.
PLANNED_PATH_NAME = "/drake_topt/planned_tool_path"


def simulate(robot, result, *, drive=None, settle_time: float = 0.3, simulator_config=None,
             plant_time_step: float | None = DEFAULT_PLANT_TIME_STEP,
             deflection_compensation=DeflectionCompensation.GRAVITY,
             saturate_motor_torque: bool = True, coulomb_smoothing: float = 1e-2,
             log_period: float = 1e-3, divergence_threshold: float = 1.0,
             max_wall_time: float | None = None, progress=None, progress_interval: float = 5.0,
             meshcat_html=None) -> SimulationResult:
    """Simulate the planned motion ``result`` on the flexible-joint robot under the servo (12).

    Runs from the plan's start to ``traversal_time + settle_time`` (the plan is held at its end
    pose after ``traversal_time``), starting from the plan-consistent state of
    :meth:`FlexibleRobotSystems.set_initial_state`. The diagram, the plant integration and the
    friction model are described in :mod:`drake_topt.simulation.diagram`.

    Args:
        robot: the :class:`~drake_topt.robot.Robot` the plan was made for.
        result: the planner's result (``trajectory``, ``torque``, ``traversal_time``).
        drive: :class:`~drake_topt.drive.DriveParameters` (springs, motors, gains, servo rate);
            default: the bundled robot's ``drive.yaml``.
        settle_time: simulated time after the end of the plan, s.
        simulator_config: Drake's ``SimulatorConfig``; default :func:`default_simulator_config`.
            Its integrator fields apply to the continuous plant only (``plant_time_step=0``).
        plant_time_step: step of the discrete arm, s (None: a quarter of the servo period);
            0 = continuous plant with smoothed Coulomb friction (see :func:`add_flexible_robot`).
        coulomb_smoothing, deflection_compensation, saturate_motor_torque,
            log_period: see :func:`add_flexible_robot`. The motor command is clipped at the motor
            torque limits by default.
        divergence_threshold: largest |q_d - q| and |q_d - theta / r| (rad, link side) still
            considered a tracking error rather than a diverged simulation.
        max_wall_time: wall-clock budget of the integration, s (None: unlimited). Checked every
            20 ms of simulated time.
        progress: callable taking one line of text, called every ``progress_interval`` wall
            seconds with the simulated time reached and the real-time factor so far.
        meshcat_html: if given, a path where a self-contained Meshcat HTML recording of the run is
            written (no network resources; open it in any browser). The planned tool path is drawn
            in it as a line (:data:`PLANNED_PATH_NAME`).

    Returns:
        :class:`SimulationResult`. Its ``metrics`` (per-joint values are lists in joint order):
        ``peak_tracking_error`` (max_t |theta_d - theta|, rad, motor side) and
        ``peak_tracking_error_max``; ``rms_tracking_error`` (rad, motor side);
        ``peak_link_error`` (max_t |q_d - q|, rad) and ``peak_link_error_max``;
        ``peak_tcp_error`` (max_t ||p_WT(q_d) - p_WT(q)||, m) and ``final_tcp_error`` (at the
        end of the settle phase, m); ``peak_torque_deviation``
        (max_t |u - u_ff|, N m, motor side) and ``peak_torque_deviation_max``;
        ``peak_applied_torque_ratio`` (max_t |u| / u_max, per joint) and its ``_max``;
        ``peak_command_ratio`` (max_t |u_cmd| / u_max of the unsaturated command) and its
        ``_max``; ``saturated_fraction`` (per joint, share of the samples whose command exceeds
        the limit, i.e. the time the drive saturates) and ``saturated_fraction_any`` (share with
        any joint saturated); ``peak_accelerometer_deviation`` (max_t ||a_meas - a_planned||,
        m/s^2, where a_planned is what the accelerometer would read on the rigid planned motion:
        the deviation isolates the vibration the flexible drive adds); ``wall_time`` (s spent
        advancing the simulator), ``real_time_factor`` (simulated s per wall-clock s),
        ``cpu_time`` and ``cpu_real_time_factor`` (the same with this process's CPU time: on a
        machine shared with other jobs it shows what an idle machine would give),
        ``num_steps`` (simulator steps).

    Raises:
        ValueError: bad arguments or drive parameters.
        SimulationDivergedError: the state became non-finite, |q_d - q| exceeded
            ``divergence_threshold`` (reports time and joint), or the integrator failed.
        SimulationTimeoutError: ``max_wall_time`` ran out (reports the simulated time reached).
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder

    from drake_topt.systems import DivergenceMonitor

    nonnegative(settle_time, "settle_time")
    duration(log_period, "log_period")  # before max(settle_time, log_period) below
    positive(divergence_threshold, "divergence_threshold")
    if max_wall_time is not None:
        try:
            positive(max_wall_time, "max_wall_time")
        except ValueError:
            raise ValueError(f"max_wall_time must be > 0 s or None, got "
                             f"{max_wall_time!r}") from None
    if not isinstance(saturate_motor_torque, (bool, np.bool_)):
        raise ValueError(f"saturate_motor_torque must be True or False, got "
                         f"{saturate_motor_torque!r}")
    missing = [a for a in ("trajectory", "torque", "traversal_time") if not hasattr(result, a)]
    if missing:
        raise ValueError(f"result must be a plan (the PlanResult of plan(), or an object with "
                         f"trajectory, torque and traversal_time), got {type(result).__name__} "
                         f"without {missing}")
    if not hasattr(robot, "joint_names") or not hasattr(robot, "rotor_inertia"):
        raise ValueError(f"robot must be a drake_topt Robot, got {type(robot).__name__}")
    if meshcat_html is not None and not Path(meshcat_html).parent.is_dir():
        raise ValueError(f"meshcat_html: the folder {str(Path(meshcat_html).parent)!r} does not "
                         "exist")
    if simulator_config is None:
        simulator_config = default_simulator_config()
    elif not isinstance(simulator_config, SimulatorConfig):
        raise ValueError(f"simulator_config must be a pydrake SimulatorConfig, got "
                         f"{type(simulator_config).__name__}")
    if drive is None:
        drive = default_drive(robot)
    else:
        from drake_topt.drive import DriveParameters

        if not isinstance(drive, DriveParameters):
            raise ValueError(f"drive must be DriveParameters (e.g. DriveParameters.bundled() or "
                             f"load_drive_parameters(file)), got {type(drive).__name__}")
    builder = DiagramBuilder()
    systems = add_flexible_robot(builder=builder, robot=robot, drive=drive, plan=result,
                                 deflection_compensation=deflection_compensation,
                                 saturate_motor_torque=saturate_motor_torque,
                                 plant_time_step=plant_time_step,
                                 coulomb_smoothing=coulomb_smoothing,
                                 hold_time=max(settle_time, log_period), log_period=log_period)
    monitor = builder.AddNamedSystem("divergence_monitor", DivergenceMonitor(
        robot.joint_names, systems.gear_ratio, threshold=divergence_threshold,
        period=_MONITOR_PERIOD))
    builder.Connect(systems.desired_position, monitor.desired_position_input)
    builder.Connect(systems.link_state, monitor.link_state_input)
    builder.Connect(systems.motor_state, monitor.motor_state_input)
    diagram = builder.Build()
    diagram.set_name(f"{robot.name}_flexible_closed_loop")
    if progress is not None and not getattr(systems.arm, "step_compiled", True):
        progress("the simulator's step is being compiled in the background (once after "
                 "installing, a few seconds); until then it runs uncompiled, about 15 times "
                 "slower")

    simulator = Simulator(diagram)
    ApplySimulatorConfig(simulator_config, simulator)
    root = simulator.get_mutable_context()
    systems.set_initial_state(root)
    t0 = root.get_time()
    t_end = systems.traversal_time + t0 + settle_time

    wall_start, cpu_start = time.perf_counter(), time.process_time()
    next_report = wall_start + progress_interval
    try:
        simulator.Initialize()
        t = t0
        while t < t_end:
            t = min(t + _CHUNK, t_end)
            simulator.AdvanceTo(t)
            now = time.perf_counter()
            wall = now - wall_start
            if max_wall_time is not None and wall > max_wall_time and t < t_end:
                raise SimulationTimeoutError(
                    f"simulation stopped after {wall:.1f} s wall time (max_wall_time "
                    f"{max_wall_time:g} s) at t = {t - t0:.4f} s of {t_end - t0:.4f} s simulated "
                    f"(real-time factor {(t - t0) / wall:.3g})", time=t - t0, wall_time=wall)
            if progress is not None and now >= next_report:
                progress(f"simulated {t - t0:.3f} s of {t_end - t0:.3f} s, real-time factor "
                         f"{(t - t0) / wall:.3g}")
                next_report = now + progress_interval
    except RuntimeError as e:
        divergence = monitor.divergence
        if divergence:
            where = f" at joint {divergence['joint']!r}" if divergence["joint"] else ""
            raise SimulationDivergedError(
                f"simulation diverged at t = {divergence['time']:.4f} s{where}: "
                f"{divergence['message']}", time=divergence["time"]) from None
        t_fail = root.get_time()
        raise SimulationDivergedError(
            f"simulation failed at t = {t_fail:.4f} s (integrator: {e})", time=t_fail) from e
    wall_time = time.perf_counter() - wall_start
    cpu_time = time.process_time() - cpu_start
    num_steps = simulator.get_num_steps_taken()

    sim = collect_result(robot, systems, root, wall_time=wall_time, cpu_time=cpu_time,
                         num_steps=num_steps,
                         t_end=t_end, saturate_motor_torque=saturate_motor_torque)
    if meshcat_html is not None:
        t_plan = systems.trajectory.start_time()
        record_meshcat_html(robot, sim, meshcat_html, planned_path=_tool_path(
            robot, systems.trajectory, t_plan, t_plan + systems.traversal_time))
    return sim


def record_meshcat_html(robot, sim, path, *, planned_path=None, frame_period: float = 1 / 60):
    """Write a self-contained Meshcat HTML animation of a :class:`SimulationResult` to ``path``.

    The logged link motion is replayed on a kinematic copy of the robot (the simulation itself
    needs no geometry), at ``frame_period`` s per frame. ``planned_path``, shape (3, K), m, world
    frame, is drawn as a green line (:data:`PLANNED_PATH_NAME`) so the arm is seen to follow or
    leave it. Drake's "Meshcat listening" line is not printed.
    """
    from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Rgba
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, scene_graph = robot.make_plant(builder)
    with _quiet_drake_info():
        meshcat = Meshcat()
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                                MeshcatVisualizerParams(publish_period=frame_period))
    if planned_path is not None:
        meshcat.SetLine(PLANNED_PATH_NAME, np.asarray(planned_path, dtype=float), line_width=3.0,
                        rgba=Rgba(0.1, 0.7, 0.2, 1.0))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    frames = np.arange(sim.t[0], sim.t[-1] + 1e-12, frame_period)
    index = np.minimum(np.searchsorted(sim.t, frames), sim.t.size - 1)
    recording = visualizer.StartRecording(False)
    for time_s, k in zip(frames, index):
        context.SetTime(time_s)
        plant.SetPositions(plant_context, sim.q[k])
        diagram.ForcedPublish(context)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    del recording
    Path(path).write_text(meshcat.StaticHtml())
