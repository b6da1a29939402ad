"""Sweep the cycle time T of plans of a given duration on the bundled M-16iB and its default path.

For T from the time-optimal traversal time T_opt to ``--max-factor`` T_opt (``--count`` values),
the plan of duration T that minimizes each objective (``plan(..., duration=T,
objective="torque_reserve" | "jerk")``): its torque reserve (1 - the largest fraction of the torque
limits used, on the dense verification samples), its total jerk (sum over joints of the integral
of |dq''/dt|, dense samples) and, simulated on the flexible-joint robot under the digital servo
(``drake_topt.simulate``), its peak tracking error (``sim.metrics["peak_tracking_error"]``: motor
side, theta_d - theta, rad), peak link error (rad), peak TCP error and the fraction of the time
the drive saturates. The time-optimal plan is the reference (and its time per plan). Writes to
``--out``:

* ``duration_sweep.png``: reserve, total jerk and peak tracking error against T / T_opt;
* ``sweep_duration.json``: the table.

Usage: python analysis/sweep_duration.py [--num-points 600] [--count 9] [--max-factor 2]
       [--out DIR] [--no-simulation]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

OBJECTIVES = ("torque_reserve", "jerk")


def _row(result, objective, factor, plan_time, sim):
    v = result.verification
    row = {"objective": objective, "factor": factor, "duration_s": result.traversal_time,
           "torque_reserve": result.torque_reserve, "total_jerk": v.total_jerk,
           "objective_value": result.objective_value, "peak_jerk": v.peak_jerk,
           "max_torque_ratio": v.max_torque_ratio, "passed": v.passed,
           "repair_rounds": result.repair.rounds, "solves": len(result.attempts),
           "plan_time_s": plan_time}
    if sim is not None:
        m = sim.metrics
        row.update(peak_tracking_error_rad=m["peak_tracking_error_max"],
                   peak_link_error_rad=m["peak_link_error_max"],
                   peak_tcp_error_m=m["peak_tcp_error"],
                   saturated_fraction=m["saturated_fraction_any"])
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-points", type=int, default=600, help="grid size N (default 600)")
    parser.add_argument("--count", type=int, default=9, help="durations (default 9)")
    parser.add_argument("--max-factor", type=float, default=2.0,
                        help="longest duration in units of T_opt (default 2)")
    parser.add_argument("--out", type=Path, default=Path("analysis/out/sweep_duration"),
                        help="output directory")
    parser.add_argument("--no-simulation", action="store_true",
                        help="skip the closed-loop simulations (reserve and jerk only)")
    args = parser.parse_args(argv)
    N = args.num_points

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_topt import Robot, plan, simulate
    from drake_topt.cartesian_path import CartesianPath

    robot = Robot.bundled("m16ib")
    cp, q_seed = CartesianPath.default_for("m16ib")
    path, _ = cp.to_joint_path(robot, q_seed=q_seed)
    args.out.mkdir(parents=True, exist_ok=True)
    plan(robot, path, num_points=N)  # warm-up (the compiled dynamics kernels)

    def progress(text):
        print(text, file=sys.stderr, flush=True)

    def run(label, factor, **kw):
        t0 = time.perf_counter()
        result = plan(robot, path, num_points=N, **kw)
        plan_time = time.perf_counter() - t0
        sim = None if args.no_simulation else simulate(robot, result)
        row = _row(result, label, factor, plan_time, sim)
        progress(f"{label:>14} T = {factor:.3f} T_opt = {result.traversal_time:.4f} s: "
                 f"reserve {100 * row['torque_reserve']:6.2f} %, total jerk "
                 f"{row['total_jerk']:8.1f} rad/s^2, plan {plan_time:.2f} s ({row['solves']} "
                 f"solves, {row['repair_rounds']} repair rounds)"
                 + ("" if sim is None else f", peak tracking error "
                    f"{row['peak_tracking_error_rad']:.3f} rad (motor), TCP "
                    f"{1e3 * row['peak_tcp_error_m']:.2f} mm, saturated "
                    f"{100 * row['saturated_fraction']:.1f} %"))
        return result, row

    fastest, reference = run("time", 1.0)
    T_opt = fastest.traversal_time
    factors = np.linspace(1.0, args.max_factor, args.count)
    rows = [reference]
    for objective in OBJECTIVES:
        for f in factors:
            rows.append(run(objective, float(f), duration=float(f) * T_opt,
                            objective=objective)[1])

    sim = not args.no_simulation
    print(f"\nM-16iB default path, N = {N}, T_opt = {T_opt:.4f} s")
    head = (f"{'objective':>14} {'T/T_opt':>7} {'T [s]':>7} {'reserve':>8} {'total jerk':>10} "
            f"{'plan [s]':>8} {'solves':>6}")
    if sim:
        head += f" {'track [rad]':>11} {'link [mrad]':>11} {'TCP [mm]':>8} {'sat':>6}"
    print(head)
    for row in rows:
        line = (f"{row['objective']:>14} {row['factor']:>7.3f} {row['duration_s']:>7.4f} "
                f"{100 * row['torque_reserve']:>7.2f}% {row['total_jerk']:>10.1f} "
                f"{row['plan_time_s']:>8.2f} {row['solves']:>6d}")
        if sim:
            line += (f" {row['peak_tracking_error_rad']:>11.3f} "
                     f"{1e3 * row['peak_link_error_rad']:>11.3f} "
                     f"{1e3 * row['peak_tcp_error_m']:>8.2f} "
                     f"{100 * row['saturated_fraction']:>5.1f}%")
        print(line)
    (args.out / "sweep_duration.json").write_text(json.dumps(
        {"robot": "m16ib", "path": "default", "num_points": N, "time_optimal_s": T_opt,
         "rows": rows}, indent=2) + "\n")

    panels = [("torque_reserve", "torque reserve  1 - max |tau| / limit", 100.0, "%"),
              ("total_jerk", "total jerk  sum_i int |dq''_i/dt| dt", 1.0, "rad/s^2")]
    if sim:
        panels.append(("peak_tracking_error_rad",
                       "peak tracking error |theta_d - theta| (motor side, simulated)", 1.0,
                       "rad"))
    fig, axes = plt.subplots(len(panels), 1, figsize=(6.5, 2.6 * len(panels)), sharex=True)
    for ax, (key, title, scale, unit) in zip(np.atleast_1d(axes), panels):
        for objective, marker in zip(OBJECTIVES, ("o-", "s-")):
            sel = [r for r in rows if r["objective"] == objective]
            ax.plot([r["factor"] for r in sel], [scale * r[key] for r in sel], marker, ms=4,
                    label=f"objective {objective}")
        ax.plot([1.0], [scale * reference[key]], "k*", ms=10, label="time-optimal")
        ax.set_ylabel(unit)
        if key == "peak_tracking_error_rad":
            ax.set_yscale("log")  # the time-optimal plan saturates the drive: 100 times larger
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=8)
    np.atleast_1d(axes)[-1].set_xlabel("T / T_opt")
    fig.suptitle(f"M-16iB default path, N = {N}, T_opt = {T_opt:.4f} s", fontsize=11)
    fig.tight_layout()
    fig.savefig(args.out / "duration_sweep.png", dpi=130)
    plt.close(fig)
    print(f"wrote {args.out / 'duration_sweep.png'} and {args.out / 'sweep_duration.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
