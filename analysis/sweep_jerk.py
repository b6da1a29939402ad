"""Sweep the total-jerk weight lambda of Section V on the bundled M-16iB and its default path.

For each lambda (0 = time-optimal under the acceleration ramp) the plan uses the paper's acceleration
limits and ramp (``drake_topt.planner.PAPER_SMOOTH``). Writes to ``--out``:

* ``jerk_tradeoff.png``: traversal time against the total jerk (sum over joints of the integral of
  |dq''/dt|, on the dense verification samples of the returned trajectory);
* ``acceleration_profiles.png``: q''_i(t) per joint for a few lambdas, with the ramp limits;
* ``sweep_jerk.json``: the table.

Usage: python analysis/sweep_jerk.py [--num-points 600] [--out DIR] [--lambdas 0,0.005,...]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

DEFAULT_LAMBDAS = (0.0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.04, 0.08, 0.16)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("num_points_pos", nargs="?", type=int, default=None,
                        help="grid size N (same as --num-points)")
    parser.add_argument("--num-points", type=int, default=600, help="grid size N (default 600)")
    parser.add_argument("--out", type=Path, default=Path("analysis/out/sweep_jerk"),
                        help="output directory")
    parser.add_argument("--lambdas", type=str, default=None,
                        help="comma-separated jerk weights (default: %s)"
                        % ",".join(map(str, DEFAULT_LAMBDAS)))
    parser.add_argument("--profiles", type=str, default="0,0.02,0.16",
                        help="lambdas whose acceleration profiles are plotted")
    args = parser.parse_args(argv)
    N = args.num_points_pos or args.num_points
    lambdas = (DEFAULT_LAMBDAS if args.lambdas is None
               else tuple(float(x) for x in args.lambdas.split(",")))
    shown = [float(x) for x in args.profiles.split(",")]

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_topt import Robot, plan
    from drake_topt.cartesian_path import CartesianPath
    from drake_topt.planner import PAPER_SMOOTH
    from drake_topt.constraints import acceleration_profile

    robot = Robot.bundled("m16ib")
    cp, q_seed = CartesianPath.default_for("m16ib")
    path, _ = cp.to_joint_path(robot, q_seed=q_seed)
    args.out.mkdir(parents=True, exist_ok=True)

    rows, results = [], {}
    for lam in sorted(set(lambdas) | set(shown)):
        t0 = time.perf_counter()
        r = plan(robot, path, num_points=N, **{**PAPER_SMOOTH, "jerk_weight": lam})
        v = r.verification
        row = {"lambda": lam, "traversal_time": r.traversal_time, "total_jerk": v.total_jerk,
               "peak_jerk": v.peak_jerk, "jerk_penalty": v.jerk_penalty,
               "max_acceleration_ratio": v.max_acceleration_ratio,
               "max_torque_ratio": v.max_torque_ratio, "passed": v.passed,
               "iterations": r.solver.iterations, "solve_time": r.timings["solve"]}
        results[lam] = r
        if lam in lambdas:
            rows.append(row)
        print(f"lambda = {lam:<6g} t_f = {r.traversal_time:.4f} s, total jerk {v.total_jerk:9.2f} "
              f"rad/s^2, peak {v.peak_jerk:9.1f} rad/s^3, {r.solver.iterations} it, "
              f"{time.perf_counter() - t0:.2f} s", flush=True)

    print()
    print(f"{'lambda':>8} {'t_f [s]':>9} {'total jerk':>11} {'peak jerk':>10} {'sum e':>9} "
          f"{'acc ratio':>9} {'tau ratio':>9} {'it':>4}")
    for row in rows:
        print(f"{row['lambda']:>8g} {row['traversal_time']:>9.4f} {row['total_jerk']:>11.2f} "
              f"{row['peak_jerk']:>10.1f} {row['jerk_penalty']:>9.2f} "
              f"{row['max_acceleration_ratio']:>9.5f} {row['max_torque_ratio']:>9.5f} "
              f"{row['iterations']:>4d}")
    (args.out / "sweep_jerk.json").write_text(json.dumps(
        {"robot": "m16ib", "num_points": N, "options": {k: list(v) if isinstance(v, tuple) else v
                                                       for k, v in PAPER_SMOOTH.items()},
         "rows": rows}, indent=2) + "\n")

    # ---------------------------------------------------------------- trade-off curve
    fig, ax = plt.subplots(figsize=(6, 4.5))
    tj = [row["total_jerk"] for row in rows]
    tf = [row["traversal_time"] for row in rows]
    ax.plot(tj, tf, "o-")
    for row in rows:
        ax.annotate(f"{row['lambda']:g}", (row["total_jerk"], row["traversal_time"]),
                    textcoords="offset points", xytext=(5, 3), fontsize=8)
    ax.set_xlabel("total jerk  sum_i int |dq''_i/dt| dt  [rad/s^2]")
    ax.set_ylabel("traversal time t_f [s]")
    ax.set_title(f"M-16iB default path, N = {N} (labels: lambda)")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out / "jerk_tradeoff.png", dpi=130)
    plt.close(fig)

    # ---------------------------------------------------------------- acceleration profiles
    n = robot.num_joints
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.0 * n), sharex=False)
    qdd_max = np.asarray(PAPER_SMOOTH["acceleration_limits"], float)
    for lam in shown:
        r = results[lam]
        data = r.sample(num=3000)
        s_t = (np.asarray(r.time_scaling.vector_values(data["t"]))[0]
               - path.parameter_interval[0]) / (path.parameter_interval[1]
                                                - path.parameter_interval[0])
        limit = acceleration_profile(np.clip(s_t, 0, 1), qdd_max, PAPER_SMOOTH["acceleration_ramp"])
        for i, ax in enumerate(axes):
            (line,) = ax.plot(data["t"], data["qdd"][:, i], lw=1, label=f"lambda = {lam:g}")
            ax.plot(data["t"], limit[:, i], ls=":", lw=0.8, color=line.get_color())
            ax.plot(data["t"], -limit[:, i], ls=":", lw=0.8, color=line.get_color())
    for i, ax in enumerate(axes):
        ax.set_ylabel(f"q''_{i + 1} [rad/s^2]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title("joint accelerations (solid) and the ramp limits (dotted)")
    fig.tight_layout()
    fig.savefig(args.out / "acceleration_profiles.png", dpi=110)
    plt.close(fig)
    print(f"\nwrote {args.out}/jerk_tradeoff.png, acceleration_profiles.png, sweep_jerk.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
