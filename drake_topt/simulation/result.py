"""The record of a closed-loop run (:class:`SimulationResult`) and its metrics, computed from the
loggers of :func:`~drake_topt.simulation.add_flexible_robot`."""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_topt.errors import SimulationDivergedError

__all__ = ["SimulationResult", "collect_result", "tool_kinematics", "HEADLINE_METRICS"]

#: The metrics a one-line summary shows: (key, label, scale, unit).
HEADLINE_METRICS = (
    ("peak_tracking_error_max", "peak tracking error", 1.0, "rad (motor)"),
    ("peak_tcp_error", "peak TCP error", 1e3, "mm"),
    ("peak_torque_deviation_max", "peak |u - u_ff|", 1.0, "N m (motor)"),
    ("saturated_fraction_any", "saturated", 100.0, "% of time"),
    ("real_time_factor", "real-time factor", 1.0, ""),
)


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
        u_command: shape (K, n), N m, motor side: the servo's unsaturated command (equal to
            ``u_applied`` when the drive does not saturate).
        saturated: shape (K, n), bool: |u_command| > motor_torque_limit at the sample.
        motor_torque_limit: shape (n,), N m, motor side (R^-1 tau_max).
        accelerometer: shape (K, 3), m/s^2, tool-frame coordinates: specific force a_WT - g
            (gravity included: at rest it reads 9.81 m/s^2 upwards), with the link acceleration
            averaged over the log period that ends at the sample (a sensor sampled at the log
            rate with boxcar anti-aliasing).
        accelerometer_planned: shape (K, 3), m/s^2: what an ideal accelerometer would read on the
            rigid planned motion (q_d, q_d', q_d''), in the planned tool frame.
        traversal_time, end_time: end of the plan and of the simulation, s.
        saturate_motor_torque: whether the drive clipped the command at the limits.
        metrics: summary numbers (see :func:`~drake_topt.simulation.simulate`).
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
    u_command: np.ndarray
    saturated: np.ndarray
    motor_torque_limit: np.ndarray
    accelerometer: np.ndarray
    accelerometer_planned: np.ndarray
    traversal_time: float
    end_time: float
    saturate_motor_torque: bool
    metrics: dict

    def __repr__(self) -> str:
        return (f"SimulationResult({self.robot_name!r}, {self.t.size} samples to "
                f"{self.end_time:.3f} s, {self.headline()})")

    def headline(self) -> str:
        """The headline metrics on one line (peak tracking, TCP and torque-deviation errors,
        saturated fraction, real-time factor)."""
        m = self.metrics
        parts = []
        for key, label, scale, unit in HEADLINE_METRICS:
            parts.append(f"{label} {m[key] * scale:.3g}{' ' + unit if unit else ''}")
        return ", ".join(parts)


def tool_kinematics(robot, q, v, vdot):
    """Tool-frame origin p_WT (m, world frame) and the specific force an accelerometer there reads,
    a_WT - g in tool-frame coordinates (m/s^2; 9.81 m/s^2 upwards at rest), for joint positions,
    velocities and accelerations of shape (K, n) (rad, rad/s, rad/s^2, link side); (K, 3) each.
    The same computation as Drake's ``Accelerometer`` at the tool frame: vectorized over the
    samples (:meth:`~drake_topt.batched_dynamics.BatchedInverseDynamics.frame_kinematics`,
    self-checked against Drake) where the robot's tree allows, else Drake's kinematics per
    sample."""
    from drake_topt.batched_dynamics import batched_model, drake_frame_kinematics

    q, v, vdot = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, v, vdot))
    tool = robot.plant.GetFrameByName(robot.tool_frame)
    batched = batched_model(robot)
    if batched is not None:
        return batched.frame_kinematics(tool.body().index(), tool.GetFixedPoseInBodyFrame(), q, v,
                                        vdot)
    return drake_frame_kinematics(robot.plant, tool, q, v, vdot)


def collect_result(robot, systems, root, *, wall_time: float, num_steps: int, t_end: float,
                   saturate_motor_torque: bool, cpu_time: float | None = None) -> SimulationResult:
    """Read the loggers of ``systems`` (a :class:`~drake_topt.simulation.FlexibleRobotSystems`)
    from the root context after a run and compute the :class:`SimulationResult` and its metrics."""
    n = robot.num_joints
    log = systems.logger.FindLog(root)
    t = log.sample_times()
    everything = log.data().T
    data = {}
    for name, columns in systems.log_columns.items():
        d = everything[:, columns]
        if not np.all(np.isfinite(d)):
            raise SimulationDivergedError(f"non-finite values logged in {name!r}")
        data[name] = d

    trajectory = systems.trajectory
    q_desired = trajectory.vector_values(t).T
    v_desired = trajectory.MakeDerivative(1).vector_values(t).T
    a_desired = trajectory.MakeDerivative(2).vector_values(t).T
    q, v = data["plant_state"][:, :n], data["plant_state"][:, n:]
    theta = data["motor_state"][:, :n]
    theta_desired = data["desired_motor_state"][:, :n]
    # The accelerometer reads the mean specific force over each log period (a sensor sampled at
    # the log rate with a boxcar anti-aliasing filter): the same definition for both models and
    # any step size, so it converges as the step shrinks.
    vdot = np.empty_like(v)
    vdot[1:] = np.diff(v, axis=0) / np.diff(t)[:, None]
    vdot[0] = vdot[1] if t.size > 1 else 0.0
    p_actual, acc = tool_kinematics(robot, q, v, vdot)
    p_desired, a_planned = tool_kinematics(robot, q_desired, v_desired, a_desired)
    tcp_error = p_desired - p_actual
    tcp_norm = np.linalg.norm(tcp_error, axis=1)

    tracking = theta_desired - theta
    link_error = q_desired - q
    u, u_cmd, u_ff = data["motor_torque"], data["motor_command"], data["feedforward"]
    u_max = np.asarray(systems.motor_torque_limit, dtype=float)
    saturated = np.abs(u_cmd) > u_max * (1 + 1e-12)
    sim_time = float(t_end - t[0])

    def per_joint(x):
        return [float(v) for v in x]

    peak_track = np.max(np.abs(tracking), axis=0)
    peak_link = np.max(np.abs(link_error), axis=0)
    peak_dev = np.max(np.abs(u - u_ff), axis=0)
    peak_ratio = np.max(np.abs(u), axis=0) / u_max
    peak_cmd_ratio = np.max(np.abs(u_cmd), axis=0) / u_max
    sat_fraction = saturated.mean(axis=0)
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
        "peak_command_ratio": per_joint(peak_cmd_ratio),
        "peak_command_ratio_max": float(peak_cmd_ratio.max()),
        "saturated_fraction": per_joint(sat_fraction),
        "saturated_fraction_any": float(saturated.any(axis=1).mean()),
        "peak_accelerometer_deviation": float(np.max(np.linalg.norm(acc - a_planned, axis=1))),
        "wall_time": float(wall_time),
        "real_time_factor": float(sim_time / wall_time) if wall_time > 0 else float("inf"),
        "cpu_time": float(wall_time if cpu_time is None else cpu_time),
        "cpu_real_time_factor": (float(sim_time / cpu_time) if cpu_time else
                                 float(sim_time / wall_time) if wall_time > 0 else float("inf")),
        "num_steps": int(num_steps),
    }
    for arr in (t, q, q_desired, link_error, theta, theta_desired, tracking, tcp_error, tcp_norm,
                u, u_ff, u_cmd, saturated, u_max, acc, a_planned):
        arr.setflags(write=False)
    return SimulationResult(
        robot_name=robot.name, joint_names=tuple(robot.joint_names), t=t, q=q,
        q_desired=q_desired, link_error=link_error, theta=theta, theta_desired=theta_desired,
        tracking_error=tracking, tcp_error=tcp_error, tcp_error_norm=tcp_norm, u_applied=u,
        u_feedforward=u_ff, u_command=u_cmd, saturated=saturated, motor_torque_limit=u_max,
        accelerometer=acc, accelerometer_planned=a_planned,
        traversal_time=float(systems.traversal_time), end_time=float(t_end),
        saturate_motor_torque=bool(saturate_motor_torque), metrics=metrics)
