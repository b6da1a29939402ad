"""PNG figures of a plan (matplotlib is imported inside the functions, with the Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_topt.plotting.figures import new_figure, save_figure

__all__ = ["plot_plan", "plot_torques", "plot_speed", "plot_joint_motion"]


def _titled(title: str, label: str) -> str:
    return f"{label}: {title}" if label else title


def plot_torques(result, robot, path, *, motor_side: bool | None = None, title: str = "",
                 label: str = ""):
    """Planned torques against the limits, per joint, against time (the paper's Fig. 2(a)).

    Motor side (R^-1 tau, N m) when the robot has gear ratios, else link side.
    """
    motor = robot.has_gears if motor_side is None else motor_side
    scale = 1.0 / robot.gear_ratio if motor else np.ones(robot.num_joints)
    n = robot.num_joints
    fig, axes = new_figure((n + 1) // 2, 2, figsize=(10, 1.8 * ((n + 1) // 2) + 0.6), sharex=True)
    for i, ax in enumerate(axes.ravel()[:n]):
        ax.plot(result.t, result.tau[:, i] * scale[i], lw=1.0)
        for lim in (robot.torque_upper[i], robot.torque_lower[i]):
            ax.axhline(lim * scale[i], color="r", ls="--", lw=0.8)
        ax.set_ylabel(f"{robot.joint_names[i]}\n[N m]")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(_titled(title or f"{'motor' if motor else 'link'}-side torques (t_f = "
                         f"{result.traversal_time:.3f} s)", label))
    return save_figure(fig, path)


def plot_speed(result, path, *, title: str = "", label: str = ""):
    """c(s) with sqrt(b(s)), and a(s) (the paper's Fig. 2(b)); ``label`` prefixes the title."""
    fig, axes = new_figure(2, 1, figsize=(8, 5), sharex=True)
    axes[0, 0].plot(result.s, result.c, lw=2.0, label="c = s'")
    axes[0, 0].plot(result.s, np.sqrt(result.b), "--", lw=1.0, label="sqrt(b)")
    axes[0, 0].set_ylabel("pseudo-speed [1/s]")
    axes[0, 0].legend()
    axes[1, 0].plot(result.s, result.a, lw=1.0)
    axes[1, 0].set_ylabel("a = s'' [1/s^2]")
    axes[1, 0].set_xlabel("s")
    fig.suptitle(_titled(title or f"pseudo-speed and pseudo-acceleration (relaxation gap "
                         f"{result.verification.relaxation_gap:.1e})", label))
    return save_figure(fig, path)


def plot_joint_motion(result, path, *, title: str = "", label: str = ""):
    """q, q', q'' of the returned trajectory against time (the paper's Fig. 3); ``label``
    prefixes the title."""
    data = result.sample()
    fig, axes = new_figure(3, 1, figsize=(8, 7), sharex=True)
    for ax, key, label in zip(axes[:, 0], ("q", "qd", "qdd"),
                              ("q [rad]", "q' [rad/s]", "q'' [rad/s^2]")):
        ax.plot(data["t"], data[key], lw=1.0)
        ax.set_ylabel(label)
    axes[0, 0].legend(result.joint_names, fontsize=7, ncol=3)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(_titled(title or "joint trajectory", label))
    return save_figure(fig, path)


def plot_plan(result, robot, out_dir, *, prefix: str = "", label: str = "") -> list:
    """All plan figures into ``out_dir`` (``label``, e.g. "smooth plan", in every title);
    returns the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        plot_torques(result, robot, out / f"{prefix}torques.png", label=label),
        plot_speed(result, out / f"{prefix}speed.png", label=label),
        plot_joint_motion(result, out / f"{prefix}joint_motion.png", label=label),
    ]
