"""The paper's study end to end: ``drake-topt paper --out DIR``.

On a bundled robot and its default Cartesian path (Fig. 1): the pure time-optimal plan (Section IV)
and the smooth plan (Section V: acceleration ramps and total-jerk penalty), both verified against
(1), cross-checked with Drake's Toppra, simulated on the flexible-joint robot, with PNG figures
that correspond to the paper's Figs. 1-8, ``summary.json`` and ``report.md``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

__all__ = ["run_study"]


def _plot_path(cartesian, path, out):
    from drake_topt.plotting import _save

    s = np.linspace(0.0, 1.0, 400)
    p, rpy = cartesian.pose(s)
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(12, 4.5))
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
    return _save(fig, out)


def _plot_acceleration_profile(result, robot, limits, ramp, out):
    from drake_topt.plotting import _save, new_figure

    fig, axes = new_figure(2, 1, figsize=(8, 6))
    from drake_topt.constraints.ramps import ramp_from

    s = result.s
    shape = ramp_from(ramp).fraction(s)
    for i in range(robot.num_joints):
        axes[0, 0].plot(s, limits[i] * shape, lw=1.0, label=robot.joint_names[i])
    axes[0, 0].set_ylabel("qdd_max(s) [rad/s^2]"), axes[0, 0].set_xlabel("s")
    axes[0, 0].set_title("Fig. 5: acceleration limit profile")
    axes[0, 0].legend(fontsize=7, ncol=3)
    axes[1, 0].plot(result.t, result.qdd, lw=1.0)
    axes[1, 0].set_xlabel("t [s]"), axes[1, 0].set_ylabel("q'' [rad/s^2]")
    axes[1, 0].set_title("smooth plan: joint accelerations (zero at both ends)")
    return _save(fig, out)


def _plot_simulation_figure(sim, title, out, *, joints=3):
    """The paper's Figs. 4 / 7 in one picture: (a) motor-side and Cartesian tracking errors,
    (b) applied and feedforward motor torques of the first joints, (c) accelerometer readings."""
    from drake_topt.plotting import _save, new_figure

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
    ax.set_ylabel("motor torque [N m] (dashed: u_ff)")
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
    return _save(fig, out)


def _plot_comparison(sims, out):
    from drake_topt.plotting import _save, new_figure

    fig, axes = new_figure(3, 1, figsize=(9, 8))
    for label, sim in sims.items():
        axes[0, 0].plot(sim.t, np.degrees(np.abs(sim.tracking_error).max(axis=1)), label=label)
        axes[1, 0].plot(sim.t, 1e3 * sim.tcp_error_norm, label=label)
        axes[2, 0].plot(sim.t, np.linalg.norm(sim.accelerometer - sim.accelerometer_planned, axis=1),
                        label=label)
    axes[0, 0].set_ylabel("max |theta_d - theta| [deg]")
    axes[1, 0].set_ylabel("|tcp error| [mm]")
    axes[2, 0].set_ylabel("|accel. - planned| [m/s^2]")
    axes[2, 0].set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.legend()
    fig.suptitle("Fig. 8: simulated tracking of the two plans")
    return _save(fig, out)


def _metrics_table(summary):
    rows = [("traversal time [s]", "traversal_time_s"),
            ("max torque ratio (dense, model (1))", "max_torque_ratio"),
            ("relaxation gap", "relaxation_gap"),
            ("max acceleration ratio", "max_acceleration_ratio"),
            ("total jerk [rad/s^2]", "total_jerk_rad_per_s2"),
            ("peak jerk [rad/s^3]", "peak_jerk_rad_per_s3"),
            ("plan time [s]", "plan_time_s")]
    lines = ["| quantity | time-optimal | smooth |", "|---|---|---|"]
    for label, key in rows:
        vals = [summary[k].get(key) for k in ("time_optimal", "smooth")]
        lines.append(f"| {label} | " + " | ".join("-" if v is None else f"{v:.5g}" for v in vals)
                     + " |")
    sim_keys = ["peak_tracking_error", "rms_tracking_error", "peak_tcp_error",
                "peak_torque_deviation", "peak_applied_torque_ratio", "peak_accelerometer_deviation"]
    for key in sim_keys:
        vals = [summary[k].get("simulation", {}).get(key) for k in ("time_optimal", "smooth")]
        fmt = lambda v: "-" if v is None else (f"{v:.4g}" if np.isscalar(v) else  # noqa: E731
                                               f"{np.max(v):.4g} (max)")
        lines.append(f"| sim: {key} | {fmt(vals[0])} | {fmt(vals[1])} |")
    return "\n".join(lines)


def run_study(*, robot: str = "m16ib", out_dir, num_points: int = 1200, progress=None,
              meshcat: bool = True, simulate_plans: bool = True) -> dict:
    """Run the study and write its figures, ``summary.json`` and ``report.md`` into ``out_dir``."""
    from drake_topt import CartesianPath, Robot, plan
    from drake_topt.plotting import plot_joint_motion, plot_speed, plot_torques
    from drake_topt.robot_data import bundled_robot_data
    from drake_topt.toppra_check import compare_with_toppra

    say = progress or (lambda msg: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    say(f"robot {robot!r}: Cartesian path and inverse kinematics")
    bot = Robot.bundled(robot)
    cartesian, q_seed = CartesianPath.default_for(robot)
    path, ik = cartesian.to_joint_path(bot, q_seed=q_seed)
    _plot_path(cartesian, path, out / "fig1_path.png")
    data = bundled_robot_data(robot)
    smooth_kw = data.smooth.plan_keywords()
    plans = {}
    for name, kw in (("time_optimal", {}), ("smooth", smooth_kw)):
        say(f"planning {name} (N = {num_points})")
        plans[name] = plan(bot, path, num_points=num_points, **kw)
    say("cross-checking with Drake's Toppra (rigid model, same grid and limits)")
    comparison = compare_with_toppra(bot, path, plans["time_optimal"])
    toppra = comparison.toppra
    say("figures of the plans")
    plot_torques(plans["time_optimal"], bot, out / "fig2a_torques_time_optimal.png")
    plot_speed(plans["time_optimal"], out / "fig2b_speed_time_optimal.png")
    plot_joint_motion(plans["time_optimal"], out / "fig3_trajectory_time_optimal.png")
    _plot_acceleration_profile(plans["smooth"], bot, smooth_kw["acceleration_limits"],
                               smooth_kw["acceleration_ramp"], out / "fig5_acceleration_profile.png")
    plot_torques(plans["smooth"], bot, out / "fig6a_torques_smooth.png",
                 title="smooth plan: motor-side torques")
    plot_speed(plans["smooth"], out / "fig6b_speed_smooth.png")
    plot_joint_motion(plans["smooth"], out / "fig6c_trajectory_smooth.png",
                      title="smooth plan (acceleration ramps, jerk penalty)")
    summary = {"robot": robot, "num_points": num_points,
               "ik": {"max_position_error_m": ik.max_position_error,
                      "max_orientation_error_rad": ik.max_orientation_error},
               "model_data": data.description,
               "toppra": comparison.as_dict()}
    for name, res in plans.items():
        v = res.verification
        summary[name] = {"traversal_time_s": res.traversal_time, "plan_time_s": res.timings["plan"],
                         "max_torque_ratio": v.max_torque_ratio, "relaxation_gap": v.relaxation_gap,
                         "verification_passed": v.passed, "verification": v.as_dict(),
                         "max_acceleration_ratio": v.max_acceleration_ratio,
                         "total_jerk_rad_per_s2": v.total_jerk,
                         "peak_jerk_rad_per_s3": v.peak_jerk}
    summary["time_difference_s"] = (plans["smooth"].traversal_time
                                    - plans["time_optimal"].traversal_time)
    if simulate_plans:
        from drake_topt.plotting_sim import plot_simulation
        from drake_topt.simulation import simulate

        sims = {}
        for name, res in plans.items():
            say(f"simulating the {name} plan on the flexible-joint robot")
            html = out / f"{name}.html" if meshcat else None
            sim = simulate(bot, res, meshcat_html=html)
            sims[name] = sim
            summary[name]["simulation"] = {k: (np.asarray(v).tolist() if not np.isscalar(v) else v)
                                           for k, v in sim.metrics.items()}
            plot_simulation(sim, out / f"sim_{name}")
        _plot_simulation_figure(sims["time_optimal"], "Fig. 4: simulation of the time-optimal plan",
                                out / "fig4_simulation_time_optimal.png")
        _plot_simulation_figure(sims["smooth"], "Fig. 7: simulation of the smooth plan "
                                "(applied torques and accelerometer)",
                                out / "fig7_simulation_smooth.png")
        _plot_comparison(sims, out / "fig8_simulation_comparison.png")
    summary["wall_time_s"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    report = [f"# drake_topt study: {robot}, N = {num_points}", "",
              f"Paper (FANUC M-16iB, its own path): 3.447 s time-optimal, 4.238 s smooth "
              f"(+0.791 s). Here: {plans['time_optimal'].traversal_time:.3f} s and "
              f"{plans['smooth'].traversal_time:.3f} s (+{summary['time_difference_s']:.3f} s) on "
              f"the bundled model and its path.", "",
              f"Model data: {data.description}", "",
              _metrics_table(summary), "",
              f"{comparison.line()} ({toppra.max_torque_ratio_rigid:.4f} through the rigid "
              "model).", "",
              f"Total run time {summary['wall_time_s']:.1f} s."]
    (out / "report.md").write_text("\n".join(report) + "\n")
    say(f"wrote {out}/summary.json and report.md")
    return summary
