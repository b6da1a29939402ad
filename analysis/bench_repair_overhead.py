"""Benchmark: what the guarantee costs a problem that the first solve already verifies.

Median ``plan()`` wall time of this tree against another source tree of drake_topt (default: the
commit before the repair, unpacked with ``git archive``), on the bundled m16ib's default Cartesian
path and on random 6-joint spline paths (default limits), in interleaved runs: one process per
tree and round, alternating, so that both see the same machine load. Only problems that both
trees verify on the first solve count.

    git archive 4b82cf0 | tar -x -C /tmp/base
    python analysis/bench_repair_overhead.py --other /tmp/base [--rounds 5] [--paths 6] [--repeat 3]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def child(num_paths, num_points, repeat=1):
    import time
    import warnings

    import numpy as np

    from drake_topt import CartesianPath, JointPath, Robot, plan

    warnings.simplefilter("ignore")
    robot = Robot.bundled("m16ib")
    cartesian, q_seed = CartesianPath.default_for("m16ib")
    paths = [("default", cartesian.to_joint_path(robot, q_seed=q_seed)[0])]
    lo, hi = robot.position_lower, robot.position_upper
    for seed in range(num_paths):
        rng = np.random.default_rng(seed)
        centre = 0.5 * (lo + hi) + rng.uniform(-0.2, 0.2, 6) * (hi - lo)
        Q = centre + rng.uniform(-1, 1, (5, 6)) * 0.15 * (hi - lo)
        paths.append((f"random {seed}", JointPath.from_waypoints(Q)))
    out = {}
    plan(robot, paths[0][1], num_points=num_points)  # warm-up
    for name, path in paths:
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            r = plan(robot, path, num_points=num_points)
            times.append(time.perf_counter() - t0)
            if not r.verification.passed or (getattr(r, "repair", None) is not None
                                             and not r.repair.first_passed):
                break  # not a first-verified problem: one run says enough
        dt = float(np.median(times))
        first = r.verification.passed and (getattr(r, "repair", None) is None
                                           or r.repair.first_passed)
        out[name] = {"time_s": dt, "first_verified": bool(first)}
    print(json.dumps(out))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--other", required=True, help="source tree to compare with")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--paths", type=int, default=6)
    p.add_argument("--num-points", type=int, default=1200)
    p.add_argument("--repeat", type=int, default=1, help="plans per path and process (median)")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        return child(args.paths, args.num_points, args.repeat)
    trees = {"this": str(HERE), "other": str(Path(args.other).resolve())}
    runs = {k: [] for k in trees}
    for r in range(args.rounds):
        for label, tree in (trees.items() if r % 2 == 0 else reversed(list(trees.items()))):
            env = dict(os.environ, PYTHONPATH=tree)
            res = subprocess.run([sys.executable, __file__, "--child", "--other", tree,
                                  "--paths", str(args.paths), "--num-points",
                                  str(args.num_points), "--repeat", str(args.repeat)], env=env, cwd=tree, capture_output=True,
                                 text=True, check=True)
            runs[label].append(json.loads(res.stdout.strip().splitlines()[-1]))
            print(f"round {r + 1}/{args.rounds} {label} done", file=sys.stderr, flush=True)
    names = list(runs["this"][0])
    print("| path | this median s | other median s | change | first-verified (this/other) |")
    print("|---|---|---|---|---|")
    ratios = []
    for name in names:
        a = statistics.median(x[name]["time_s"] for x in runs["this"])
        b = statistics.median(x[name]["time_s"] for x in runs["other"])
        fa = all(x[name]["first_verified"] for x in runs["this"])
        fb = all(x[name]["first_verified"] for x in runs["other"])
        if fa and fb:
            ratios.append(a / b)
        print(f"| {name} | {a:.3f} | {b:.3f} | {100 * (a / b - 1):+.1f} % | {fa}/{fb} |")
    if ratios:
        print(f"\nmedian change over first-verified paths: "
              f"{100 * (statistics.median(ratios) - 1):+.1f} % ({len(ratios)} paths)")


if __name__ == "__main__":
    main()
