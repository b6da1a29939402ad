"""Hard jerk limits on problems we did not tune: every plan checked without the library's samples.

Cases: the bundled default paths (m16ib, PUMA 560), random problems on both bundled arms
(``tests/random_problems.py``) and 4-waypoint splines on published arms (example-robot-data, as
``tests/independent.py`` loads them). Each case is planned without jerk limits, then with jerk limits
of a random fraction (0.2-0.6) of that plan's peak jerk per joint, on the same grid. Reported per
plan: status, rounds, wall time against the plan without jerk limits, the largest |q'''| / limit of
the returned trajectory's own third derivative at 20,000 uniform times and of the third
differences of the 1 kHz position stream, q'' at the rest ends, and the traversal time against a
reference solve of the same problem on a 4x finer grid.

    python analysis/bench_jerk.py --cases 4 --out out/bench_jerk
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from drake_topt import CartesianPath, InfeasiblePathError, Robot, plan  # noqa: E402


def independent(result, jerk, num=20_000, period=1e-3):
    t = np.linspace(0.0, result.traversal_time, num)
    third = np.asarray(result.trajectory.MakeDerivative(3).vector_values(t)).T
    times = np.arange(0.0, result.traversal_time, period)
    q = np.asarray(result.trajectory.vector_values(times)).T
    fd = np.abs(np.diff(q, n=3, axis=0)) / period**3
    return float(np.max(np.abs(third) / jerk)), float(np.max(fd / jerk))


def cases(args):
    from random_problems import random_problem

    out = []
    for name in ("m16ib", "puma560"):
        robot = Robot.bundled(name)
        cart, seed = CartesianPath.default_for(name)
        path, _ = cart.to_joint_path(robot, q_seed=seed)
        out.append((f"{name} default", robot, path, {"num_points": args.num_points}))
        for k in range(args.cases):
            p = random_problem(robot, 500 + k, max_points=args.num_points)
            kw = {key: v for key, v in p.keywords.items() if key != "torque_rate_limits"}
            out.append((f"{name} random {500 + k}", robot, p.path, kw))
    try:
        from independent import arm_catalog, spline_problem
    except ImportError:
        return out
    for arm in arm_catalog():
        if arm.group != "published" or arm.skip or arm.file is None:
            continue
        if arm.name not in args.arms:
            continue
        robot = arm.robot()
        for k in range(max(1, args.cases // 2)):
            path, kw, _ = spline_problem(robot, 700 + k, max_points=args.num_points)
            out.append((f"{arm.name} spline {700 + k}", robot, path, kw))
    return out


def run(args):
    rng = np.random.default_rng(args.seed)
    records = []
    for label, robot, path, kw in cases(args):
        rec = {"case": label, "num_points": kw.get("num_points")}
        try:
            t0 = time.perf_counter()
            pure = plan(robot, path, **kw)
            rec["pure_wall_s"] = time.perf_counter() - t0
            peak = np.asarray(pure.verification.figures["peak_jerk_per_joint"])
            jerk = np.maximum(rng.uniform(0.2, 0.6, robot.num_joints) * peak, 1.0)
            t0 = time.perf_counter()
            res = plan(robot, path, jerk_limits=jerk, **kw)
            rec["wall_s"] = time.perf_counter() - t0
        except InfeasiblePathError as e:
            rec["status"] = f"InfeasiblePathError: {str(e)[:120]}"
            records.append(rec)
            print(f"{label}: infeasible", flush=True)
            continue
        dense, fd = independent(res, jerk)
        fine_kw = {**kw, "num_points": 4 * kw["num_points"]}
        try:
            fine = plan(robot, path, jerk_limits=jerk, **fine_kw).traversal_time
        except Exception as e:  # the reference is a measurement only
            fine = float("nan")
            rec["fine_error"] = repr(e)[:200]
        v = res.verification
        rec.update(status="returned", rounds=res.rounds, t_f=res.traversal_time,
                   t_f_pure=pure.traversal_time, t_f_fine=fine,
                   fine_rel=(res.traversal_time - fine) / fine,
                   library_ratio=v.max_jerk_ratio, dense_ratio=dense, stream_fd3_ratio=fd,
                   cost_ratio=rec["wall_s"] / rec["pure_wall_s"],
                   rest_qdd=float(max(np.max(np.abs(v.start_acceleration)),
                                      np.max(np.abs(v.end_acceleration)))),
                   passed=v.passed, repair=res.repair.line())
        records.append(rec)
        print(f"{label}: N={rec['num_points']} rounds {res.rounds} jerk {dense:.5f}/{fd:.5f} "
              f"t_f {res.traversal_time:.5f} (fine {rec['fine_rel']:+.2e}) cost x"
              f"{rec['cost_ratio']:.2f}", flush=True)
    return records


def table(records) -> str:
    done = [r for r in records if r.get("status") == "returned"]
    lines = ["| case | N | rounds | q''' / limit: dense, stream | t_f vs 4N | cost / plain plan |",
             "|---|---|---|---|---|---|"]
    for r in records:
        if r.get("status") != "returned":
            lines.append(f"| {r['case']} | {r.get('num_points')} | - | {r['status'][:40]} | - | - |")
            continue
        lines.append(f"| {r['case']} | {r['num_points']} | {r['rounds']} | {r['dense_ratio']:.5f}, "
                     f"{r['stream_fd3_ratio']:.5f} | {r['fine_rel']:+.2e} | {r['cost_ratio']:.2f} |")
    if done:
        worst = max(max(r["dense_ratio"], r["stream_fd3_ratio"]) for r in done)
        lines.append(f"| **all {len(done)} returned of {len(records)}** | | max "
                     f"{max(r['rounds'] for r in done)} | max {worst:.5f} | max "
                     f"{max(abs(r['fine_rel']) for r in done if np.isfinite(r['fine_rel'])):.2e}"
                     f" | median {np.median([r['cost_ratio'] for r in done]):.2f} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", type=int, default=4, help="random problems per bundled arm")
    parser.add_argument("--num-points", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--arms", nargs="*", default=["ur5", "panda", "xarm7", "z1"])
    parser.add_argument("--out", default="out/bench_jerk")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    records = run(args)
    (out / "bench_jerk.json").write_text(json.dumps(records, indent=2, default=float))
    text = table(records)
    (out / "bench_jerk.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
