"""PNG figures of a closed-loop run (:class:`~drake_topt.simulation.SimulationResult`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_topt.plotting.figures import new_figure, save_figure

__all__ = ["plot_simulation", "plot_simulation_summary", "shade_saturation"]


def _titled(title: str, label: str) -> str:
    return f"{label}: {title}" if label else title


def _saturation_note(sim) -> str:
    fraction = 100.0 * sim.metrics["saturated_fraction_any"]
    if sim.saturate_motor_torque:
        return f"saturated {fraction:.1f} % of the time"
    return f"ideal drive (command above the limit {fraction:.1f} % of the time)"


def shade_saturation(ax, sim, joint: int) -> None:
    """Shade the intervals where joint ``joint``'s command exceeds its motor torque limit."""
    sat = np.asarray(sim.saturated[:, joint], dtype=bool)
    if not sat.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], sat.astype(int), [0]])))
    t = sim.t
    for start, stop in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[start], t[min(stop, t.size - 1)], color="r", alpha=0.12, lw=0)


def plot_simulation(sim, out_dir, *, num_torque_joints: int = 3, label: str = "") -> list[Path]:
    """Write the paper's Fig. 4 panels for a simulation to ``out_dir``.

    Files: ``tracking_error.png`` (motor-side errors theta_d - theta per joint, rad, and the TCP
    error norm, mm), ``motor_torque.png`` (applied u and feedforward u_ff, N m motor side, with the
    limits and the saturated intervals shaded, for the first ``num_torque_joints`` joints),
    ``accelerometer.png`` (tool-frame specific force, m/s^2, measured and rigid-plan). ``label``
    (e.g. "smooth plan") prefixes every title.

    Returns:
        the paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = sim.t
    names = sim.joint_names
    written = []

    def mark_end(ax):
        ax.axvline(sim.traversal_time, color="0.6", lw=0.8, ls="--")

    fig, axes = new_figure(2, 1, figsize=(8, 6), sharex=True)
    ax1, ax2 = axes[0, 0], axes[1, 0]
    for j, name in enumerate(names):
        ax1.plot(t, sim.tracking_error[:, j], lw=0.9, label=name)
    ax1.set_ylabel("theta_d - theta [rad, motor]")
    ax1.legend(fontsize=7, ncol=min(len(names), 6))
    ax1.set_title(_titled("Tracking errors (motor side) and TCP error", label))
    ax2.plot(t, 1e3 * sim.tcp_error_norm, color="k", lw=0.9)
    ax2.set_ylabel("|x_d - x| [mm]")
    ax2.set_xlabel("t [s]")
    for ax in (ax1, ax2):
        mark_end(ax)
        ax.grid(alpha=0.3)
    written.append(save_figure(fig, out / "tracking_error.png"))

    k = min(num_torque_joints, len(names))
    fig, axes = new_figure(k, 1, figsize=(8, 2.2 * k + 0.6), sharex=True)
    for j in range(k):
        ax = axes[j, 0]
        ax.plot(t, sim.u_applied[:, j], lw=0.9, label="u applied")
        ax.plot(t, sim.u_feedforward[:, j], lw=0.9, ls="--", label="u_ff = R^-1 tau_d")
        lim = sim.motor_torque_limit[j]
        ax.axhline(lim, color="r", lw=0.7)
        ax.axhline(-lim, color="r", lw=0.7)
        shade_saturation(ax, sim, j)
        ax.set_ylabel(f"{names[j]} [N m]")
        mark_end(ax)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    axes[0, 0].set_title(_titled("Motor torques (motor side), limits in red", label)
                         + f"\n{_saturation_note(sim)} (shaded)")
    axes[-1, 0].set_xlabel("t [s]")
    written.append(save_figure(fig, out / "motor_torque.png"))

    fig, axes = new_figure(1, 1, figsize=(8, 3.5))
    ax = axes[0, 0]
    for i, axis in enumerate("xyz"):
        line, = ax.plot(t, sim.accelerometer[:, i], lw=0.9, label=f"measured {axis}")
        ax.plot(t, sim.accelerometer_planned[:, i], lw=0.8, ls="--", color=line.get_color(),
                label=f"rigid plan {axis}")
    ax.set_ylabel("specific force [m/s^2, tool frame]")
    ax.set_xlabel("t [s]")
    ax.set_title(_titled("Tool accelerometer (gravity included)", label))
    ax.legend(fontsize=7, ncol=3)
    mark_end(ax)
    ax.grid(alpha=0.3)
    written.append(save_figure(fig, out / "accelerometer.png"))
    return written


def plot_simulation_summary(sim, path, *, title: str, joints: int = 3) -> Path:
    """The paper's Figs. 4 / 7 in one picture: (a) motor-side and (b) Cartesian tracking errors,
    (c) applied and feedforward motor torques of the first ``joints`` joints (saturated intervals
    shaded), (d) accelerometer readings, measured and rigid-plan."""
    fig, axes = new_figure(2, 2, figsize=(12, 7))
    t = sim.t
    ax = axes[0, 0]
    ax.plot(t, np.degrees(sim.tracking_error), lw=0.9)
    ax.set_ylabel("theta_d - theta [deg, motor side]")
    ax.legend(sim.joint_names, fontsize=6, ncol=3)
    ax = axes[0, 1]
    ax.plot(t, 1e3 * sim.tcp_error_norm, "k", lw=1.0)
    ax.set_ylabel("|x_d - x| [mm]")
    ax = axes[1, 0]
    for i in range(min(joints, len(sim.joint_names))):
        line, = ax.plot(t, sim.u_applied[:, i], lw=1.0, label=f"u_ap {sim.joint_names[i]}")
        ax.plot(t, sim.u_feedforward[:, i], "--", lw=0.8, color=line.get_color())
        ax.axhline(sim.motor_torque_limit[i], color=line.get_color(), ls=":", lw=0.6)
        ax.axhline(-sim.motor_torque_limit[i], color=line.get_color(), ls=":", lw=0.6)
        shade_saturation(ax, sim, i)
    ax.set_ylabel("motor torque [N m] (dashed: u_ff)")
    ax.set_title(_saturation_note(sim), fontsize=9)
    ax.legend(fontsize=6)
    ax = axes[1, 1]
    ax.plot(t, sim.accelerometer, lw=0.9)
    ax.plot(t, sim.accelerometer_planned, ":", lw=0.8)
    ax.set_ylabel("accelerometer [m/s^2, tool frame]")
    ax.legend(["x", "y", "z"], fontsize=6)
    for a in axes.ravel():
        a.axvline(sim.traversal_time, color="0.6", lw=0.6, ls="--")
        a.set_xlabel("t [s]")
    fig.suptitle(title)
    return save_figure(fig, path)
