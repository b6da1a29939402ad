"""Plots of a closed-loop run (:class:`~drake_topt.simulation.SimulationResult`), as PNG files.

matplotlib is imported inside :func:`plot_simulation` with the non-interactive Agg backend, so
importing this module has no side effects.
"""

from __future__ import annotations

from pathlib import Path


__all__ = ["plot_simulation"]


def plot_simulation(sim, out_dir, *, num_torque_joints: int = 3) -> list[Path]:
    """Write the paper's Fig. 4 panels for a simulation to ``out_dir``.

    Files: ``tracking_error.png`` (motor-side errors theta_d - theta per joint, rad, and the TCP
    error norm, mm), ``motor_torque.png`` (applied u and feedforward u_ff, N m motor side, with the
    limits, for the first ``num_torque_joints`` joints), ``accelerometer.png`` (tool-frame specific
    force, m/s^2, measured and rigid-plan).

    Returns:
        the paths written.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from drake_topt.plotting import _save

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = sim.t
    names = sim.joint_names
    written = []

    def mark_end(ax):
        ax.axvline(sim.traversal_time, color="0.6", lw=0.8, ls="--")

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for j, name in enumerate(names):
        ax1.plot(t, sim.tracking_error[:, j], lw=0.9, label=name)
    ax1.set_ylabel("theta_d - theta [rad, motor]")
    ax1.legend(fontsize=7, ncol=min(len(names), 6))
    ax1.set_title("Tracking errors (motor side) and TCP error")
    ax2.plot(t, 1e3 * sim.tcp_error_norm, color="k", lw=0.9)
    ax2.set_ylabel("|x_d - x| [mm]")
    ax2.set_xlabel("t [s]")
    for ax in (ax1, ax2):
        mark_end(ax)
        ax.grid(alpha=0.3)
    written.append(_save(fig, out / "tracking_error.png"))

    k = min(num_torque_joints, len(names))
    fig, axes = plt.subplots(k, 1, figsize=(8, 2.2 * k + 0.6), sharex=True, squeeze=False)
    for j in range(k):
        ax = axes[j, 0]
        ax.plot(t, sim.u_applied[:, j], lw=0.9, label="u applied")
        ax.plot(t, sim.u_feedforward[:, j], lw=0.9, ls="--", label="u_ff = R^-1 tau_d")
        lim = sim.motor_torque_limit[j]
        ax.axhline(lim, color="r", lw=0.7)
        ax.axhline(-lim, color="r", lw=0.7)
        ax.set_ylabel(f"{names[j]} [N m]")
        mark_end(ax)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    axes[0, 0].set_title("Motor torques (motor side), limits in red")
    axes[-1, 0].set_xlabel("t [s]")
    written.append(_save(fig, out / "motor_torque.png"))

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i, axis in enumerate("xyz"):
        line, = ax.plot(t, sim.accelerometer[:, i], lw=0.9, label=f"measured {axis}")
        ax.plot(t, sim.accelerometer_planned[:, i], lw=0.8, ls="--", color=line.get_color(),
                label=f"rigid plan {axis}")
    ax.set_ylabel("specific force [m/s^2, tool frame]")
    ax.set_xlabel("t [s]")
    ax.set_title("Tool accelerometer (gravity included)")
    ax.legend(fontsize=7, ncol=3)
    mark_end(ax)
    ax.grid(alpha=0.3)
    written.append(_save(fig, out / "accelerometer.png"))
    return written
