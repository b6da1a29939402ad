"""drake_topt against Drake's Toppra, with and without friction: time, feasibility, run time.

On a bundled robot's default Cartesian path, for several N: our plan with friction (the paper),
our rigid-body plan (the problem Toppra solves), and Drake's Toppra with the same torque and
velocity limits on the same grid. Each plan is replayed through the complete model (1) and through
the rigid model; run times are medians of ``--runs``. Writes ``compare_toppra.json`` and a PNG.

    python analysis/compare_toppra.py --out out/toppra [--robot m16ib] [--sizes 300 1200 4800]
"""

import argparse
import json
import statistics
import sys
import warnings
from pathlib import Path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/toppra")
    parser.add_argument("--robot", default="m16ib")
    parser.add_argument("--sizes", type=int, nargs="+", default=[300, 1200, 4800])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    from drake_topt import CartesianPath, Robot, plan
    from drake_topt.plotting import new_figure, save_figure
    from drake_topt.toppra_check import replay_torque_ratio, solve_with_drake_toppra

    robot = Robot.bundled(args.robot)
    cartesian, q_seed = CartesianPath.default_for(args.robot)
    path, _ = cartesian.to_joint_path(robot, q_seed=q_seed)
    warnings.simplefilter("ignore")
    rows = []
    for N in args.sizes:
        print(f"N = {N}", file=sys.stderr, flush=True)
        rec = {"N": N}
        # The rigid plan breaks the complete model by the friction it leaves out: the single
        # solve (repair=False) is what is compared.
        for label, kw in (("ours_friction", {}),
                          ("ours_rigid", {"friction": False, "repair": False})):
            runs = [plan(robot, path, num_points=N, **kw) for _ in range(args.runs)]
            r = runs[0]
            rec[label] = {
                "traversal_time": r.traversal_time,
                "plan_time": statistics.median(x.timings["plan"] for x in runs),
                "ratio_full_model": r.verification.max_torque_ratio,
                "ratio_rigid_model": replay_torque_ratio(robot, r.trajectory, path, friction=False),
            }
        tops = [solve_with_drake_toppra(robot, path, num_points=N, velocity_limits=robot.velocity_upper,
                                        replay=(i == 0)) for i in range(args.runs)]
        rec["drake_toppra"] = {"traversal_time": tops[0].traversal_time,
                               "plan_time": statistics.median(t.wall_time for t in tops),
                               "ratio_full_model": tops[0].max_torque_ratio_full,
                               "ratio_rigid_model": tops[0].max_torque_ratio_rigid}
        rows.append(rec)
    (out / "compare_toppra.json").write_text(json.dumps(rows, indent=2) + "\n")

    fig, axes = new_figure(1, 3, figsize=(13, 3.8))
    N = [r["N"] for r in rows]
    for label in ("ours_friction", "ours_rigid", "drake_toppra"):
        axes[0, 0].semilogx(N, [r[label]["traversal_time"] for r in rows], "o-", label=label)
        axes[0, 1].semilogx(N, [r[label]["ratio_full_model"] for r in rows], "o-", label=label)
        axes[0, 2].loglog(N, [r[label]["plan_time"] for r in rows], "o-", label=label)
    axes[0, 1].axhline(1.0, color="k", lw=0.6)
    for ax, title in zip(axes[0], ("traversal time [s]", "max |tau|/limit through (1)",
                                   "plan time [s]")):
        ax.set_title(title)
        ax.set_xlabel("N")
        ax.legend(fontsize=7)
    save_figure(fig, out / "compare_toppra.png")
    print("| N | plan | t_f [s] | plan time [s] | ratio in (1) | ratio rigid |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        for label in ("ours_friction", "ours_rigid", "drake_toppra"):
            x = r[label]
            print(f"| {r['N']} | {label} | {x['traversal_time']:.4f} | {x['plan_time']:.3f} | "
                  f"{x['ratio_full_model']:.4f} | {x['ratio_rigid_model']:.4f} |")


if __name__ == "__main__":
    main()
