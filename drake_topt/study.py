"""The paper's study end to end: ``drake-topt paper --out DIR``.

On a bundled robot and its default Cartesian path (Fig. 1): the pure time-optimal plan (Section IV)
and the smooth plan (Section V: acceleration ramps and total-jerk penalty), both verified against
(1), cross-checked with Drake's Toppra, simulated on the flexible-joint robot, with PNG figures
that correspond to the paper's Figs. 1-8, ``summary.json`` and ``report.md``. Beyond the paper,
two more plans of the same path, verified and simulated like the others: a jerk-limited plan
(hard joint jerk limits, ``models/<robot>/planning.yaml``) and a plan for a given cycle time
(:data:`FIXED_DURATION` x the time-optimal time, the torque reserve maximized), so the reader
sees tracking error and saturation against cycle time (Fig. 9 compares the motions).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

__all__ = ["run_study", "PLAN_NAMES", "FIXED_DURATION"]

#: The study's plans, in order (keys of ``summary.json``).
PLAN_NAMES = ("time_optimal", "smooth", "jerk_limited", "fixed_duration")
#: The fixed-duration plan's time, in units of the time-optimal traversal time.
FIXED_DURATION = 1.25
_HEADERS = {"time_optimal": "time-optimal", "smooth": "smooth", "jerk_limited": "jerk-limited",
            "fixed_duration": f"{FIXED_DURATION:g} x t_opt, torque reserve"}


def _metrics_table(summary):
    rows = [("traversal time [s]", "traversal_time_s"),
            ("max torque ratio (dense, model (1))", "max_torque_ratio"),
            ("relaxation gap", "relaxation_gap"),
            ("max acceleration ratio", "max_acceleration_ratio"),
            ("total jerk [rad/s^2]", "total_jerk_rad_per_s2"),
            ("peak jerk [rad/s^3]", "peak_jerk_rad_per_s3"),
            ("plan time [s]", "plan_time_s")]
    names = [k for k in PLAN_NAMES if k in summary]
    rows.insert(1, ("torque reserve (1 - max |tau|/limit)", "torque_reserve"))
    lines = ["| quantity | " + " | ".join(_HEADERS[k] for k in names) + " |",
             "|---|" + "---|" * len(names)]
    for label, key in rows:
        vals = [summary[k].get(key) for k in names]
        lines.append(f"| {label} | " + " | ".join("-" if v is None else f"{v:.5g}" for v in vals)
                     + " |")
    sim_rows = [("peak tracking error [rad, motor side]", "peak_tracking_error", 1.0),
                ("RMS tracking error [rad, motor side]", "rms_tracking_error", 1.0),
                ("peak TCP error [mm]", "peak_tcp_error", 1e3),
                ("peak torque deviation abs(u - u_ff) [N m, motor side]",
                 "peak_torque_deviation", 1.0),
                ("peak applied torque / motor limit", "peak_applied_torque_ratio", 1.0),
                ("peak commanded torque / motor limit", "peak_command_ratio", 1.0),
                ("time with a saturated motor [%]", "saturated_fraction_any", 100.0),
                ("peak accelerometer deviation [m/s^2]", "peak_accelerometer_deviation", 1.0),
                ("simulation real-time factor", "real_time_factor", 1.0)]
    for label, key, scale in sim_rows:
        vals = [summary[k].get("simulation", {}).get(key) for k in names]
        fmt = lambda v: "-" if v is None else (f"{v * scale:.4g}" if np.isscalar(v) else  # noqa: E731
                                               f"{np.max(v) * scale:.4g} (max)")
        lines.append(f"| sim: {label} | " + " | ".join(fmt(v) for v in vals) + " |")
    return "\n".join(lines)


#: Wall-clock budget of each of the study's simulations, s (they take seconds; this only stops a
#: run that would otherwise hang the study).
STUDY_MAX_WALL_TIME = 600.0


def _simulation_note(summary) -> str:
    sat = {k: 100.0 * summary[k]["simulation"]["saturated_fraction_any"]
           for k in PLAN_NAMES if k in summary}
    return ("Simulation: flexible-joint arm stepped at the servo period, digital PID + "
            "feedforward at the drive's servo rate (1 kHz for the bundled drives) with "
            "zero-order hold, motor command clipped at the motor torque limits. "
            f"The drive saturates {sat['time_optimal']:.1f} % of the time on the time-optimal "
            f"plan, which leaves the motors no torque reserve, {sat['smooth']:.1f} % on the "
            f"smooth plan, {sat['jerk_limited']:.1f} % on the jerk-limited plan and "
            f"{sat['fixed_duration']:.1f} % on the plan that takes {FIXED_DURATION:g} x the "
            "time-optimal time with the most torque left for feedback.\n")


def run_study(*, robot: str = "m16ib", out_dir, num_points: int = 1200, progress=None,
              meshcat: bool = True, simulate_plans: bool = True,
              max_wall_time: float | None = STUDY_MAX_WALL_TIME) -> dict:
    """Run the study and write its figures, ``summary.json`` and ``report.md`` into ``out_dir``.

    Each simulation stops with :class:`~drake_topt.errors.SimulationError` after
    ``max_wall_time`` s (None: no limit); ``progress`` (a callable taking a line of text) also
    receives the simulations' progress lines.
    """
    from drake_topt import CartesianPath, Robot, plan
    from drake_topt.options import PlanOptions
    from drake_topt.plotting import (plot_acceleration_profile, plot_joint_motion, plot_path,
                                     plot_plan_comparison, plot_speed, plot_torques)
    from drake_topt.robot._data import bundled_robot_data
    from drake_topt.toppra_check import compare_with_toppra

    PlanOptions(num_points=num_points)  # a bad grid is refused before the inverse kinematics
    say = progress or (lambda msg: None)
    if simulate_plans:
        from drake_topt.systems.step_loader import compile_in_background

        compile_in_background()  # the simulator's step compiles while the plans are made
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    say(f"robot {robot!r}: Cartesian path and inverse kinematics")
    bot = Robot.bundled(robot)
    cartesian, q_seed = CartesianPath.default_for(robot)
    path, ik = cartesian.to_joint_path(bot, q_seed=q_seed)
    plot_path(cartesian, path, out / "fig1_path.png")
    data = bundled_robot_data(robot)
    smooth_kw = data.smooth.plan_keywords()
    jerk_kw = data.jerk_limited.plan_keywords()
    plans = {}
    for name, kw in (("time_optimal", {}), ("smooth", smooth_kw), ("jerk_limited", jerk_kw)):
        say(f"planning {name} (N = {num_points})")
        plans[name] = plan(bot, path, num_points=num_points, **kw)
    duration = FIXED_DURATION * plans["time_optimal"].traversal_time
    say(f"planning fixed_duration ({duration:.4f} s, the most torque reserve; N = {num_points})")
    plans["fixed_duration"] = plan(bot, path, num_points=num_points, duration=duration,
                                   objective="torque_reserve")
    say("cross-checking with Drake's Toppra (rigid model, same grid and limits)")
    comparison = compare_with_toppra(bot, path, plans["time_optimal"])
    toppra = comparison.toppra
    say("figures of the plans")
    plot_torques(plans["time_optimal"], bot, out / "fig2a_torques_time_optimal.png",
                 label="time-optimal plan")
    plot_speed(plans["time_optimal"], out / "fig2b_speed_time_optimal.png",
               label="time-optimal plan")
    plot_joint_motion(plans["time_optimal"], out / "fig3_trajectory_time_optimal.png",
                      label="time-optimal plan")
    plot_acceleration_profile(plans["smooth"], bot, smooth_kw["acceleration_limits"],
                              smooth_kw["acceleration_ramp"], out / "fig5_acceleration_profile.png")
    plot_torques(plans["smooth"], bot, out / "fig6a_torques_smooth.png",
                 title="smooth plan: motor-side torques")
    plot_speed(plans["smooth"], out / "fig6b_speed_smooth.png", label="smooth plan")
    plot_joint_motion(plans["smooth"], out / "fig6c_trajectory_smooth.png",
                      title="smooth plan (acceleration ramps, jerk penalty)")
    plot_plan_comparison({"time-optimal": plans["time_optimal"], "smooth (ramp + penalty)":
                          plans["smooth"], "jerk-limited": plans["jerk_limited"]}, bot,
                         out / "fig9_plan_comparison.png", jerk_limits=jerk_kw["jerk_limits"])
    plot_plan_comparison({"time-optimal": plans["time_optimal"],
                          f"{FIXED_DURATION:g} x t_opt, torque reserve": plans["fixed_duration"]},
                         bot, out / "fig10_fixed_duration.png")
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
                         "peak_jerk_rad_per_s3": v.peak_jerk,
                         "max_jerk_ratio": v.max_jerk_ratio,
                         "torque_reserve": (None if v.max_torque_ratio is None
                                            else 1.0 - v.max_torque_ratio)}
    summary["time_difference_s"] = (plans["smooth"].traversal_time
                                    - plans["time_optimal"].traversal_time)
    if simulate_plans:
        from drake_topt.plotting import (plot_simulation, plot_simulation_comparison,
                                         plot_simulation_summary)
        from drake_topt.simulation import simulate

        sims = {}
        for name, res in plans.items():
            label = name.replace("_", "-") + " plan"
            say(f"simulating the {label} on the flexible-joint robot"
                + (" (with Meshcat recording)" if meshcat else ""))
            html = out / f"{name}.html" if meshcat else None
            sim = simulate(bot, res, meshcat_html=html, max_wall_time=max_wall_time,
                           progress=progress)
            say(f"  {sim.headline()}")
            sims[label] = sim
            summary[name]["simulation"] = {k: (np.asarray(v).tolist() if not np.isscalar(v) else v)
                                           for k, v in sim.metrics.items()}
            plot_simulation(sim, out / f"sim_{name}", label=label)
        plot_simulation_summary(sims["time-optimal plan"],
                                out / "fig4_simulation_time_optimal.png",
                                title="Fig. 4: simulation of the time-optimal plan")
        plot_simulation_summary(sims["smooth plan"], out / "fig7_simulation_smooth.png",
                                title="Fig. 7: simulation of the smooth plan "
                                      "(applied torques and accelerometer)")
        plot_simulation_comparison(sims, out / "fig8_simulation_comparison.png")
    summary["wall_time_s"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    report = [f"# drake_topt study: {robot}, N = {num_points}", "",
              f"Paper (FANUC M-16iB, its own path): 3.447 s time-optimal, 4.238 s smooth "
              f"(+0.791 s). Here: {plans['time_optimal'].traversal_time:.3f} s and "
              f"{plans['smooth'].traversal_time:.3f} s (+{summary['time_difference_s']:.3f} s) on "
              "the bundled model and its path.", "",
              f"Model data: {data.description}", "",
              _metrics_table(summary), "",
              f"{comparison.line()} ({toppra.max_torque_ratio_rigid:.4f} through the rigid "
              "model).", "",
              f"Beyond the paper: the jerk-limited plan (joint jerk <= "
              f"{list(jerk_kw['jerk_limits'])} rad/s^3) takes "
              f"{plans['jerk_limited'].traversal_time:.3f} s in "
              f"{plans['jerk_limited'].rounds} rounds (largest jerk "
              f"{plans['jerk_limited'].verification.max_jerk_ratio:.4f} of its limit); the plan "
              f"for {duration:.3f} s ({FIXED_DURATION:g} x the time-optimal time) keeps "
              f"{100 * summary['fixed_duration']['torque_reserve']:.1f} % of the torque limits "
              "in reserve.", "",
              _simulation_note(summary) if simulate_plans else "",
              f"Total run time {summary['wall_time_s']:.1f} s."]
    (out / "report.md").write_text("\n".join(report) + "\n")
    say(f"wrote {out}/summary.json and report.md")
    return summary
