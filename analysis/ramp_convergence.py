"""Traversal time of the smooth plan against the grid size, for the two acceleration-ramp shapes.

Under the paper's linear ramp the path speed leaves rest only exponentially, so the rest-to-rest
traversal time grows like log(N s_lo); under the power ramp (s / s_lo)^p, p < 1, it converges.
Bundled m16ib on its default Cartesian path, the paper's acceleration limits and ramp window
(0.02, 0.98), with and without the jerk weight of Section V. Prints a Markdown table and writes
``ramp_convergence.json`` and ``ramp_convergence.png`` into ``--out``.

    python analysis/ramp_convergence.py --out out/ramps
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/ramps")
    parser.add_argument("--grids", default="300,600,1200,2400,4800")
    parser.add_argument("--jerk-weight", type=float, default=0.0)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    from drake_topt import CartesianPath, Robot, plan
    from drake_topt.constraints import LinearRamp, PowerRamp
    from drake_topt.robot._data import bundled_robot_data

    robot = Robot.bundled("m16ib")
    cartesian, q_seed = CartesianPath.default_for("m16ib")
    path, _ = cartesian.to_joint_path(robot, q_seed=q_seed)
    smooth = bundled_robot_data("m16ib").smooth
    shapes = {"linear (paper)": LinearRamp(0.02, 0.98),
              "power p = 1/3": PowerRamp(0.02, 0.98, 1.0 / 3.0),
              "power p = 1/2": PowerRamp(0.02, 0.98, 0.5)}
    grids = [int(x) for x in args.grids.split(",")]
    rows = []
    for name, ramp in shapes.items():
        for n in grids:
            t0 = time.perf_counter()
            # the scheme itself on uniform grids of N (a repair would change the grid): no repair
            r = plan(robot, path, num_points=n, acceleration_limits=smooth.acceleration_limits,
                     acceleration_ramp=ramp, jerk_weight=args.jerk_weight, repair=False)
            rows.append({"shape": name, "num_points": n, "traversal_time_s": r.traversal_time,
                         "max_acceleration_ratio": r.verification.max_acceleration_ratio,
                         "passed": r.verification.passed,
                         "plan_time_s": time.perf_counter() - t0})
            print(f"{name:16s} N = {n:5d}: t_f = {r.traversal_time:.4f} s", file=sys.stderr,
                  flush=True)
    (out / "ramp_convergence.json").write_text(json.dumps(rows, indent=2) + "\n")
    print("| N | " + " | ".join(f"t_f {name} [s]" for name in shapes) + " |")
    print("|---|" + "---|" * len(shapes))
    for n in grids:
        vals = [next(r for r in rows if r["shape"] == name and r["num_points"] == n)
                for name in shapes]
        print(f"| {n} | " + " | ".join(f"{v['traversal_time_s']:.4f}" for v in vals) + " |")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name in shapes:
        pts = [r for r in rows if r["shape"] == name]
        ax.semilogx([r["num_points"] for r in pts], [r["traversal_time_s"] for r in pts], "o-",
                    label=name)
    ax.set_xlabel("grid size N")
    ax.set_ylabel("traversal time [s]")
    ax.set_title(f"smooth plan, m16ib: ramp shape against N (lambda = {args.jerk_weight})")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "ramp_convergence.png", dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main())
