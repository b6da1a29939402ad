"""Robustness of the guaranteed plans (issue 9): random problems on both bundled arms.

The generator of ``tests/analysis/test_robustness.py`` (``tests/random_problems.py``) for many
seeds; every plan is classified as

* ``first``: verified on the first solve (no repair),
* ``repaired``: verified after relaxation / refinement / tightening rounds,
* ``infeasible``: ``InfeasiblePathError`` (with its reason),
* ``unverified``: ``PlanVerificationError`` (the repair could not fix it),
* ``failed``: any other error (``SolverFailedError``, ...).

It writes ``robustness.json`` (one record per case) and prints the outcome table, repair rounds
and time, and the worst dense excess of the returned plans.

    python analysis/robustness.py --cases 500 --out out/robustness
"""

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # random_problems

from drake_topt import (InfeasiblePathError, PlanOptions, PlanVerificationError,  # noqa: E402
                        PlanningError, Robot, plan)
from random_problems import random_problem  # noqa: E402


def run_case(robot, seed, max_points, local_repair=None, row_screening="auto"):
    problem = random_problem(robot, seed, max_points=max_points)
    t0 = time.perf_counter()
    rec = {"robot": robot.name, "seed": seed, "case": problem.describe(),
           "num_points": problem.keywords["num_points"]}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            options = PlanOptions(row_screening=row_screening)
            if local_repair is not None:
                options = options.replace(local_repair=local_repair)
            result = plan(robot, problem.path, options=options, **problem.keywords)
        rep = result.repair
        rec.update(outcome="first" if rep.first_passed else "repaired",
                   worst=result.verification.worst.name,
                   worst_ratio=result.verification.worst.max_ratio,
                   first_worst_ratio=rep.history[0]["worst_ratio"],
                   relaxation_rounds=rep.relaxation_rounds,
                   refinement_rounds=rep.refinement_rounds,
                   tightening_rounds=rep.tightening_rounds, points_added=rep.points_added,
                   repair_time_s=rep.relaxation_time + rep.refinement_time,
                   gap=result.verification.relaxation_gap,
                   traversal_time_s=result.traversal_time,
                   screening_rounds=result.solver.screening_rounds)
    except PlanVerificationError as e:
        rep = e.result.repair
        rec.update(outcome="unverified", error=str(e), worst_ratio=1.0 + e.excess,
                   relaxation_rounds=rep.relaxation_rounds,
                   refinement_rounds=rep.refinement_rounds,
                   tightening_rounds=rep.tightening_rounds,
                   repair_time_s=rep.relaxation_time + rep.refinement_time)
    except InfeasiblePathError as e:
        rec.update(outcome="infeasible", error=str(e), constraint=e.constraint,
                   boundary=e.boundary, feasible_speed=e.feasible_speed)
    except PlanningError as e:
        rec.update(outcome="failed", error=f"{type(e).__name__}: {e}")
    rec["time_s"] = time.perf_counter() - t0
    return rec


def table(records) -> str:
    outcomes = ("first", "repaired", "infeasible", "unverified", "failed")
    lines = ["| robot | cases | " + " | ".join(outcomes) + " | repair rounds (median / max) "
             "| repair time s (median / max) | worst dense ratio of returned plans |",
             "|" + "---|" * 10]
    for name in sorted({r["robot"] for r in records}) + ["all"]:
        rs = [r for r in records if name in ("all", r["robot"])]
        counts = [sum(r["outcome"] == o for r in rs) for o in outcomes]
        rep = [r for r in rs if r["outcome"] == "repaired"]
        rounds = [r["relaxation_rounds"] + r["refinement_rounds"] + r["tightening_rounds"]
                  for r in rep]
        times = [r["repair_time_s"] for r in rep]
        ok = [r["worst_ratio"] for r in rs if r["outcome"] in ("first", "repaired")]
        med = lambda x: f"{np.median(x):.3g} / {np.max(x):.3g}" if x else "-"  # noqa: E731
        lines.append(f"| {name} | {len(rs)} | " + " | ".join(map(str, counts))
                     + f" | {med(rounds)} | {med(times)} | "
                     + (f"{max(ok):.5f}" if ok else "-") + " |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=500, help="total cases, split over both arms")
    p.add_argument("--max-points", type=int, default=2000, help="largest grid size drawn")
    p.add_argument("--out", default="out/robustness")
    p.add_argument("--time-limit", type=float, default=None, help="stop after this many s")
    p.add_argument("--local-repair", default=None, choices=("refine", "tighten"),
                   help="PlanOptions.local_repair (default: its default; compare the two on "
                        "the same cases)")
    p.add_argument("--row-screening", default="auto", choices=("auto", "true", "false"),
                   help="PlanOptions.row_screening (compare the choices on the same cases)")
    p.add_argument("--first-seed", type=int, default=1000)
    args = p.parse_args(argv)
    screening = {"auto": "auto", "true": True, "false": False}[args.row_screening]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    robots = [Robot.bundled("m16ib"), Robot.bundled("puma560")]
    records, t0 = [], time.perf_counter()
    for i in range(args.cases):
        robot = robots[i % 2]
        rec = run_case(robot, args.first_seed + i // 2, args.max_points, args.local_repair,
                       screening)
        records.append(rec)
        print(f"[{i + 1}/{args.cases}] {time.perf_counter() - t0:7.1f} s  {rec['outcome']:10s} "
              f"{rec['time_s']:6.2f} s  {rec['case']}", file=sys.stderr, flush=True)
        (out / "robustness.json").write_text(json.dumps(records, indent=1, default=str) + "\n")
        if args.time_limit and time.perf_counter() - t0 > args.time_limit:
            print(f"time limit reached after {i + 1} cases", file=sys.stderr)
            break
    text = table(records)
    screened = [r for r in records if r.get("screening_rounds", 0) > 0]
    text += (f"\n\nSolved with the row screen: {len(screened)} plans "
             f"({sum(r['outcome'] == 'first' for r in screened)} verified on the first solve); "
             f"screened solves per plan: median "
             f"{np.median([r['screening_rounds'] for r in screened]) if screened else 0:g}, "
             f"max {max((r['screening_rounds'] for r in screened), default=0)}")
    (out / "robustness.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
