"""Benchmark: real-time factor of the closed-loop simulation of the bundled scenario (not a test).

The bundled m16ib on its default Cartesian path, planned with N = 1200 (the time-optimal plan and
the smooth plan of the paper's Section V), simulated on the flexible-joint drive of
``models/m16ib/drive.yaml`` with :func:`drake_topt.simulate`'s defaults. For each plan: the
real-time factor (simulated s per wall-clock s of the integration, ``metrics["real_time_factor"]``)
and the whole call's wall time, median of several runs, without and with the Meshcat recording
(``meshcat_html``); then a table of the simulated metrics (which do not depend on the recording).

    python analysis/bench_simulation.py [--runs 3] [--num-points 1200] [--no-meshcat] [--out bench.json]
"""

import argparse
import json
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--num-points", type=int, default=1200)
    parser.add_argument("--no-meshcat", action="store_true", help="skip the runs with recording")
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    args = parser.parse_args(argv)

    from drake_topt import CartesianPath, Robot, plan, simulate
    from drake_topt.planner import PAPER_SMOOTH

    warnings.simplefilter("ignore")
    robot = Robot.bundled("m16ib")
    cartesian, q_seed = CartesianPath.default_for("m16ib")
    path, _ = cartesian.to_joint_path(robot, q_seed=q_seed)
    plans = {"time-optimal": plan(robot, path, num_points=args.num_points),
             "smooth": plan(robot, path, num_points=args.num_points, **PAPER_SMOOTH)}

    modes = [("no recording", False)] + ([] if args.no_meshcat else [("meshcat recording", True)])
    rows, metrics = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, result in plans.items():
            for mode, record in modes:
                print(f"{name}, {mode}: {args.runs} runs ...", file=sys.stderr, flush=True)
                rtf, wall = [], []
                for i in range(args.runs):
                    html = Path(tmp) / f"run{i}.html" if record else None
                    start = time.perf_counter()
                    sim = simulate(robot, result, meshcat_html=html)
                    wall.append(time.perf_counter() - start)
                    rtf.append(sim.metrics["real_time_factor"])
                metrics.setdefault(name, sim.metrics)
                rows.append({"plan": name, "mode": mode,
                             "simulated_time": float(sim.end_time - sim.t[0]),
                             "real_time_factor": statistics.median(rtf),
                             "integration_wall_time": statistics.median(
                                 (sim.end_time - sim.t[0]) / r for r in rtf),
                             "call_wall_time": statistics.median(wall),
                             "call_real_time_factor": statistics.median(
                                 (sim.end_time - sim.t[0]) / w for w in wall),
                             "num_steps": sim.metrics["num_steps"]})

    print(f"\nbundled m16ib, default Cartesian path, N = {args.num_points}, median of {args.runs} "
          "runs\n")
    print("| plan | mode | simulated [s] | integration [s] | real-time factor | whole call [s] "
          "| real-time factor of the call | steps |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['plan']} | {r['mode']} | {r['simulated_time']:.3f} | "
              f"{r['integration_wall_time']:.3f} | {r['real_time_factor']:.2f} | "
              f"{r['call_wall_time']:.3f} | {r['call_real_time_factor']:.2f} | {r['num_steps']} |")

    keys = [("peak_tracking_error_max", "peak tracking error (motor) [rad]", 1.0),
            ("rms_tracking_error", "max RMS tracking error (motor) [rad]", 1.0),
            ("peak_link_error_max", "peak link error [rad]", 1.0),
            ("peak_tcp_error", "peak TCP error [mm]", 1e3),
            ("final_tcp_error", "final TCP error [mm]", 1e3),
            ("peak_torque_deviation_max", "peak |u - u_ff| [N m]", 1.0),
            ("peak_applied_torque_ratio_max", "peak |u| / u_max", 1.0),
            ("peak_accelerometer_deviation", "peak accelerometer deviation [m/s^2]", 1.0)]
    names = list(plans)
    print("\n| metric | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for key, label, scale in keys:
        vals = []
        for name in names:
            v = metrics[name][key]
            vals.append(f"{(max(v) if isinstance(v, list) else v) * scale:.4g}")
        print(f"| {label} | " + " | ".join(vals) + " |")

    if args.out:
        Path(args.out).write_text(json.dumps({"runs": rows, "metrics": metrics}, indent=1))
    return rows


if __name__ == "__main__":
    main()
