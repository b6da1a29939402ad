"""PNG figures of the paper's study (``drake-topt paper``) that are not per-plan or per-run."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_topt.plotting.figures import new_figure, save_figure

__all__ = ["plot_path", "plot_acceleration_profile", "plot_simulation_comparison",
           "plot_plan_comparison"]


def plot_path(cartesian, path, out) -> Path:
    """Fig. 1: the tool path (world frame, m), its orientation (deg) and the joint path h(s) with
    its derivatives, from a :class:`~drake_topt.CartesianPath` and its
    :class:`~drake_topt.JointPath`."""
    s = np.linspace(0.0, 1.0, 400)
    p, rpy = cartesian.pose(s)
    fig, _ = new_figure(1, 1, figsize=(12, 4.5))
    fig.delaxes(fig.axes[0])
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    ax.plot(p[:, 0], p[:, 1], p[:, 2])
    ax.scatter(*p[0], marker="*", s=80)
    ax.scatter(*p[-1], marker="o", s=40)
    ax.set_xlabel("x [m]"), ax.set_ylabel("y [m]"), ax.set_zlabel("z [m]")
    ax.set_title("(a) tool path, world frame")
    ax2 = fig.add_subplot(1, 3, 2)
    ax2.plot(s, np.degrees(rpy))
    ax2.set_xlabel("s"), ax2.set_ylabel("roll, pitch, yaw [deg]")
    ax2.set_title("orientation along the path")
    samples = path.evaluate(s)
    ax3 = fig.add_subplot(1, 3, 3)
    ax3.plot(s, samples.h, lw=1.0)
    ax3.plot(s, samples.dh, ":", lw=0.8)
    ax3.plot(s, samples.ddh / 10.0, "--", lw=0.6)
    ax3.set_xlabel("s"), ax3.set_title("(b) h (solid), h' (dotted), h''/10 (dashed)")
    return save_figure(fig, out)


def plot_acceleration_profile(result, robot, limits, ramp, out, *, label: str = "smooth plan"):
    """Fig. 5: the acceleration-limit profile qdd_max(s) (rad/s^2) of ``ramp`` (a ramp shape or
    the pair (s_lo, s_hi) of the linear ramp) and the plan's joint accelerations against time."""
    from drake_topt.constraints.ramps import ramp_from

    fig, axes = new_figure(2, 1, figsize=(8, 6))
    s = result.s
    shape = ramp_from(ramp).fraction(s)
    for i in range(robot.num_joints):
        axes[0, 0].plot(s, limits[i] * shape, lw=1.0, label=robot.joint_names[i])
    axes[0, 0].set_ylabel("qdd_max(s) [rad/s^2]"), axes[0, 0].set_xlabel("s")
    axes[0, 0].set_title("Fig. 5: acceleration limit profile")
    axes[0, 0].legend(fontsize=7, ncol=3)
    axes[1, 0].plot(result.t, result.qdd, lw=1.0)
    axes[1, 0].set_xlabel("t [s]"), axes[1, 0].set_ylabel("q'' [rad/s^2]")
    axes[1, 0].set_title(f"{label}: joint accelerations (zero at both ends)")
    return save_figure(fig, out)


def plot_simulation_comparison(sims: dict, out) -> Path:
    """Fig. 8: peak motor-side tracking error (deg), TCP error (mm) and accelerometer deviation
    from the rigid plan (m/s^2) against time, one line per labelled simulation."""
    fig, axes = new_figure(3, 1, figsize=(9, 8))
    for label, sim in sims.items():
        sat = 100.0 * sim.metrics["saturated_fraction_any"]
        label = f"{label} (saturated {sat:.0f} %)"
        axes[0, 0].plot(sim.t, np.degrees(np.abs(sim.tracking_error).max(axis=1)), label=label)
        axes[1, 0].plot(sim.t, 1e3 * sim.tcp_error_norm, label=label)
        axes[2, 0].plot(sim.t, np.linalg.norm(sim.accelerometer - sim.accelerometer_planned,
                                              axis=1), label=label)
    axes[0, 0].set_ylabel("max |theta_d - theta| [deg]")
    axes[1, 0].set_ylabel("|tcp error| [mm]")
    axes[2, 0].set_ylabel("|accel. - planned| [m/s^2]")
    axes[2, 0].set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.legend()
    fig.suptitle("Fig. 8: simulated tracking of the two plans")
    return save_figure(fig, out)


def plot_plan_comparison(plans: dict, robot, out, *, jerk_limits=None, joint=None,
                         samples: int = 4000) -> Path:
    """Torque (fraction of the limit, link side), joint acceleration (rad/s^2) and jerk (rad/s^3)
    of several plans against time, for one joint (default: the one whose jerk comes closest to
    ``jerk_limits`` in the last plan, else the largest jerk of the first): how a jerk limit, the
    paper's ramp and penalty, or a given duration shape the motion. ``plans``: label ->
    :class:`~drake_topt.result.PlanResult`; ``jerk_limits`` (n,) rad/s^3 are drawn as bands."""
    curves = {}
    for label, res in plans.items():
        t = np.linspace(0.0, res.traversal_time, samples)
        traj = res.trajectory
        qdd = np.asarray(traj.MakeDerivative(2).vector_values(t)).T
        jerk = np.asarray(traj.MakeDerivative(3).vector_values(t)).T
        tau = np.asarray(res.torque.vector_values(t)).T
        curves[label] = (t, tau / robot.torque_upper, qdd, jerk)
    if joint is None:
        last = list(curves.values())[-1 if jerk_limits is not None else 0]
        score = (np.max(np.abs(last[3]), axis=0)
                 / (np.asarray(jerk_limits, float) if jerk_limits is not None else 1.0))
        joint = int(np.argmax(score))
    name = robot.joint_names[joint]
    fig, axes = new_figure(3, 1, figsize=(9, 8), sharex=True)
    for label, (t, ratio, qdd, jerk) in curves.items():
        axes[0, 0].plot(t, ratio[:, joint], lw=1.0, label=f"{label} (t_f {t[-1]:.3f} s)")
        axes[1, 0].plot(t, qdd[:, joint], lw=1.0)
        axes[2, 0].plot(t, jerk[:, joint], lw=0.8)
    for y in (-1.0, 1.0):
        axes[0, 0].axhline(y, color="k", lw=0.6, ls=":")
    if jerk_limits is not None:
        j = float(np.asarray(jerk_limits, float)[joint])
        for y in (-j, j):
            axes[2, 0].axhline(y, color="k", lw=0.6, ls=":")
        axes[2, 0].set_ylim(-3 * j, 3 * j)
    axes[0, 0].set_ylabel("tau / tau_max")
    axes[1, 0].set_ylabel("joint acceleration [rad/s^2]")
    axes[2, 0].set_ylabel("joint jerk [rad/s^3]")
    axes[2, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(f"torque, acceleration and jerk of {name} (dotted: limits)")
    axes[0, 0].legend(fontsize=7)
    return save_figure(fig, out)
