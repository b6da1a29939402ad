"""Benchmark: drake_topt's planner against Drake's Toppra on the same grid (not a timed test).

For N in (300, 1200, 4800) on the bundled m16ib and its default Cartesian path: time of the
coefficients, the build and the solve, iterations, and the ratio of the total plan time to Drake's
Toppra (torque and velocity limits, friction off, the same uniform grid), median of several runs.
Both the friction-aware plan (the paper) and the rigid one (the same problem as Toppra) are timed,
and the smooth plan (the paper's Section V options) at N = 1200.

    python analysis/bench_planner.py [--runs 5] [--sizes 300 1200 4800] [--out bench.json]
"""

import argparse
import json
import statistics
import sys
import warnings



def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--sizes", type=int, nargs="+", default=[300, 1200, 4800])
    parser.add_argument("--out", default=None, help="write the table as JSON here")
    args = parser.parse_args(argv)

    from drake_topt import CartesianPath, Robot, plan
    from drake_topt.planner import PAPER_SMOOTH
    from drake_topt.toppra_check import solve_with_drake_toppra

    robot = Robot.bundled("m16ib")
    cartesian, q_seed = CartesianPath.default_for("m16ib")
    path, _ = cartesian.to_joint_path(robot, q_seed=q_seed)
    rows = []
    warnings.simplefilter("ignore")
    for N in args.sizes:
        print(f"N = {N}: {args.runs} runs ...", file=sys.stderr, flush=True)
        rec = {"N": N}
        # Interleaved (other processes share the cores): one of each per round, medians over rounds.
        plan(robot, path, num_points=N)  # warm-up
        by_label = {"friction": [], "rigid": []}
        toppra = []
        for i in range(args.runs):
            by_label["friction"].append(plan(robot, path, num_points=N))
            by_label["rigid"].append(plan(robot, path, num_points=N, friction=False,
                                               repair=False))
            toppra.append(solve_with_drake_toppra(robot, path, num_points=N,
                                                  velocity_limits=robot.velocity_upper,
                                                  replay=(i == 0)))
        for label, runs in by_label.items():
            for key in ("coefficients", "build", "solve", "plan", "result", "verification", "total"):
                rec[f"{label}_{key}"] = statistics.median(r.timings[key] for r in runs)
            rec[f"{label}_iterations"] = statistics.median(r.solver.iterations for r in runs)
            rec[f"{label}_traversal_time"] = runs[0].traversal_time
            rec[f"{label}_max_torque_ratio"] = runs[0].verification.max_torque_ratio
        rec["toppra_time"] = statistics.median(t.wall_time for t in toppra)
        rec["toppra_traversal_time"] = toppra[0].traversal_time
        rec["toppra_ratio_full_model"] = toppra[0].max_torque_ratio_full
        rec["toppra_ratio_rigid_model"] = toppra[0].max_torque_ratio_rigid
        rec["ratio_friction_vs_toppra"] = rec["friction_plan"] / rec["toppra_time"]
        rec["ratio_rigid_vs_toppra"] = rec["rigid_plan"] / rec["toppra_time"]
        if N == 1200:
            # Smooth against pure, interleaved in pairs; "plan" is coefficients + build + solve,
            # "total" the whole plan() call (result construction and verification included).
            pure, smooth = [], []
            for _ in range(args.runs):
                pure.append(plan(robot, path, num_points=N))
                smooth.append(plan(robot, path, num_points=N, **PAPER_SMOOTH))
            for key in ("plan", "total"):
                p = statistics.median(r.timings[key] for r in pure)
                q = statistics.median(r.timings[key] for r in smooth)
                rec[f"smooth_{key}"], rec[f"pure_{key}"] = q, p
                rec[f"ratio_smooth_vs_pure_{key}"] = q / p
            rec["smooth_iterations"] = statistics.median(r.solver.iterations for r in smooth)
            rec["smooth_traversal_time"] = smooth[0].traversal_time
        rows.append(rec)

    head = ("N", "coef", "build", "solve", "plan", "it", "toppra", "ratio", "rigid ratio",
            "t_f ours", "t_f rigid", "t_f toppra")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        print(f"| {r['N']} | {r['friction_coefficients']:.3f} | {r['friction_build']:.3f} | "
              f"{r['friction_solve']:.3f} | {r['friction_plan']:.3f} | {r['friction_iterations']:.0f} | "
              f"{r['toppra_time']:.3f} | {r['ratio_friction_vs_toppra']:.2f} | "
              f"{r['ratio_rigid_vs_toppra']:.2f} | {r['friction_traversal_time']:.4f} | "
              f"{r['rigid_traversal_time']:.4f} | {r['toppra_traversal_time']:.4f} |")
    for r in rows:
        if "smooth_plan" in r:
            print(f"smooth plan at N = {r['N']}: plan {r['smooth_plan']:.3f} s against "
                  f"{r['pure_plan']:.3f} s pure ({r['ratio_smooth_vs_pure_plan']:.2f} x); whole "
                  f"plan() call {r['smooth_total']:.3f} s against {r['pure_total']:.3f} s "
                  f"({r['ratio_smooth_vs_pure_total']:.2f} x); {r['smooth_iterations']:.0f} "
                  f"iterations; t_f = {r['smooth_traversal_time']:.4f} s")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=2, default=float)
    return rows


if __name__ == "__main__":
    main()
