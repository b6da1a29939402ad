"""The independent randomized verification suite: does every returned plan hold every limit?

Seeded problems on the bundled arms, the fixture arms (tests/fixtures) and published arm files
(example-robot-data), planned with ``drake_topt.plan`` and then checked by ``tests/independent.py``
without drake_topt's dynamics: q, q', q'' from the returned trajectory at 1 kHz and at 20,000
uniform times, the torque of model (1) by Pinocchio's ``rnea`` on its own parse of the model
file (rotor inertia and friction read from the file, or the loading overrides), every limit of
the plan measured as |value - centre| / half-width; held means at most 1 + 1e-3.

Problems per arm (``--cases`` each):

* ``random``: ``tests/random_problems.py`` (3-8 waypoints, N = 150-2000,
  torque bands x0.6-1.3, sometimes boundary speeds, velocity, acceleration (ramps, jerk) or
  Cartesian limits);
* ``spline`` (published arms only): 4-waypoint joint splines in the middle half of each joint's
  range, N = 150-1000, the file's limits;
* ``motor`` (arms whose gear ratios are not all 1: the bundled arms, iiwa14_class, mjcf_arm,
  ur5+friction; ``--cases`` / 4 each): those splines with motor-side torque limits
  u_max = (0.5-0.9) tau_max / r;
* ``taught`` (bundled PUMA 560 only, ``--taught`` paths at N = 1000 and 2000): joint splines
  through 40-60 waypoints of a random walk.

Before planning on an arm, Pinocchio's torque is cross-checked against the robot's own Drake plant
on random states (rotor inertia, damping, gravity, base): an arm that disagrees by more than 1e-9
(relative) is reported and its plans are not counted.

For each case: status (returned | InfeasiblePathError | PlanVerificationError | SolverFailedError
| other, with the message), the worst independent ratio at 1 kHz and at 20,000 samples (family,
joint, t), the library's own ``result.verification.worst``, ``result.repair.first_passed`` and
``result.repair.as_dict()``, ``result.timings["total"]``. Writes ``independent_suite.json`` and
``independent_ratios.png`` into ``--out`` and prints a summary.

    python analysis/independent_suite.py --cases 20 --seed 0 --out out/independent
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from drake_topt import (InfeasiblePathError, PlanVerificationError,  # noqa: E402
                        SolverFailedError, plan)
from random_problems import random_problem  # noqa: E402
from drake_topt.serialization import json_default  # noqa: E402
from independent import (TOLERANCE, arm_catalog, check_plan, cross_check,  # noqa: E402
                         motor_problem, spline_problem, taught_problem)

CROSS_CHECK_TOLERANCE = 1e-9


def _short_check(check):
    """The JSON part of check_plan's answer: worst per family per sampling."""
    out = {}
    for key in ("1kHz", "uniform"):
        c = check[key]
        out[key] = {"worst": c["worst"], "families": c["families"], "samples": c["samples"],
                    "rest_samples": c["rest_samples"], "excluded": c["excluded"],
                    "unchecked": c["unchecked"]}
    out["worst_ratio"] = check["worst_ratio"]
    out["passed"] = check["passed"]
    return out


def run_case(arm, robot, model, generator, seed, path, keywords, description):
    rec = {"arm": arm.name, "group": arm.group, "generator": generator, "seed": seed,
           "case": description, "num_points": keywords.get("num_points")}
    t0 = time.perf_counter()
    result = None
    caught = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = plan(robot, path, **keywords)
        rec["status"] = "returned"
    except PlanVerificationError as e:
        rec.update(status="PlanVerificationError", message=str(e))
        best = e.result
        rec["best_library_ratio"] = best.verification.worst.max_ratio
        rec["repair"] = best.repair.as_dict() if best.repair is not None else None
        try:
            rec["best_independent"] = _short_check(check_plan(best, model))
        except Exception as err:  # noqa: BLE001 - reported, never fatal
            rec["best_independent_error"] = f"{type(err).__name__}: {err}"
    except InfeasiblePathError as e:
        rec.update(status="InfeasiblePathError", message=str(e))
    except SolverFailedError as e:
        rec.update(status="SolverFailedError", message=str(e))
    except Exception as e:  # noqa: BLE001 - any other error is a finding
        rec.update(status="other", message=f"{type(e).__name__}: {e}",
                   traceback=traceback.format_exc(limit=6))
    rec["plan_time_s"] = time.perf_counter() - t0
    rec["warnings"] = sorted({f"{w.category.__name__}: {str(w.message)[:200]}" for w in caught
                              if "PlanVerification" in w.category.__name__
                              or "drake_topt" in str(w.filename)})
    if result is None:
        return rec
    worst = result.verification.worst
    rec.update(traversal_time_s=result.traversal_time,
               library={"ratio": worst.max_ratio, "family": worst.name, "joint": worst.joint,
                        "t": worst.t, "passed": bool(result.verification.passed)},
               first_passed=bool(result.repair.first_passed),
               repair=result.repair.as_dict(), total_time_s=result.timings["total"],
               final_points=int(result.num_points))
    t1 = time.perf_counter()
    try:
        rec["independent"] = _short_check(check_plan(result, model))
    except Exception as e:  # noqa: BLE001
        rec["independent_error"] = f"{type(e).__name__}: {e}"
        rec["independent_traceback"] = traceback.format_exc(limit=6)
    rec["check_time_s"] = time.perf_counter() - t1
    return rec


def cases_for(arm, robot, args):
    """(generator, seed, path, keywords, description) of the arm's problems."""
    for i in range(args.cases):
        seed = args.seed + i
        p = random_problem(robot, seed)
        yield "random", seed, p.path, dict(p.keywords), p.describe()
    if arm.group == "published":
        for i in range(args.cases):
            seed = args.seed + i
            yield ("spline", seed, *spline_problem(robot, seed))
    if np.any(np.asarray(robot.gear_ratio) != 1.0):
        for i in range(max(1, args.cases // 4)):
            seed = args.seed + i
            yield ("motor", seed, *motor_problem(robot, seed))
    if arm.name == "puma560":
        for i in range(args.taught):
            seed = args.seed + i
            for N in (1000, 2000):
                yield ("taught", seed, *taught_problem(robot, seed, N))


def package_state() -> dict:
    """What was measured: the commit (read-only ``git rev-parse``) and a hash of the package's
    source files as they are on disk (the working tree may hold uncommitted edits)."""
    import hashlib
    import subprocess

    digest = hashlib.sha256()
    files = sorted((ROOT / "drake_topt").rglob("*.py"))
    for f in files:
        digest.update(str(f.relative_to(ROOT)).encode())
        digest.update(f.read_bytes())
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return {"commit": commit, "package_sha256": digest.hexdigest()[:16], "files": len(files)}


def _q(x, p):
    return float(np.quantile(x, p)) if len(x) else float("nan")


def summary(records, arms_info, wall) -> str:
    lines = []
    ret = [r for r in records if r["status"] == "returned"]
    checked = [r for r in ret if "independent" in r]
    ratios = np.array([r["independent"]["worst_ratio"] for r in checked])
    r1k = np.array([r["independent"]["1kHz"]["worst"]["ratio"] for r in checked])
    runi = np.array([r["independent"]["uniform"]["worst"]["ratio"] for r in checked])
    over = [r for r in checked if r["independent"]["worst_ratio"] > 1.0 + TOLERANCE]
    kinds = {}
    for r in records:
        kinds[r["status"]] = kinds.get(r["status"], 0) + 1
    planned = [r for r in records if r["status"] in ("returned", "PlanVerificationError")]
    sent = [r for r in planned if r.get("repair") and not r["repair"].get("first_passed", True)]
    lines.append(f"cases: {len(records)} on {len(arms_info)} arms; outcomes: "
                 + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())))
    lines.append(f"plans returned: {len(ret)} ({len(checked)} checked independently"
                 + (f", {len(ret) - len(checked)} check errors" if len(ret) > len(checked) else "")
                 + ")")
    lines.append(f"returned plans over 1 + {TOLERANCE:g} by the independent check: {len(over)} "
                 f"(at 1 kHz: {int(np.sum(r1k > 1 + TOLERANCE))}, at 20,000 samples: "
                 f"{int(np.sum(runi > 1 + TOLERANCE))})")
    if len(ratios):
        lines.append(f"worst independent ratio: median {_q(ratios, 0.5):.6f}, 90 % "
                     f"{_q(ratios, 0.9):.6f}, max {ratios.max():.6f}  (1 kHz: median "
                     f"{_q(r1k, 0.5):.6f}, max {r1k.max():.6f}; 20,000 samples: median "
                     f"{_q(runi, 0.5):.6f}, max {runi.max():.6f})")
        lib = np.array([r["library"]["ratio"] for r in checked])
        lines.append(f"library's own worst ratio: median {_q(lib, 0.5):.6f}, max {lib.max():.6f};"
                     f" independent - library: max {np.max(ratios - lib):+.2e}")
    lines.append(f"first solves sent to repair: {len(sent)} of {len(planned)} solved "
                 f"(returned or PlanVerificationError)")
    tot = np.array([r["total_time_s"] for r in ret])
    ptime = np.array([r["plan_time_s"] for r in records])
    ctime = np.array([r.get("check_time_s", 0.0) for r in records])
    med = lambda x: float(np.median(x)) if len(x) else 0.0  # noqa: E731
    lines.append(f"cost: plan() {ptime.sum():.1f} s in all ({med(ptime):.3f} s median per case; "
                 f"result.timings['total'] of returned plans: median {med(tot):.3f} s, max "
                 f"{tot.max() if len(tot) else 0:.3f} s); "
                 f"independent check {ctime.sum():.1f} s; wall {wall:.0f} s")
    lines.append("")
    lines.append("| arm | group | cases | returned | over 1e-3 | infeasible | unverified | "
                 "solver failed | other | sent to repair | worst independent | worst library |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, info in arms_info.items():
        rs = [r for r in records if r["arm"] == name]
        if not rs:
            continue
        rt = [r for r in rs if r["status"] == "returned" and "independent" in r]
        cnt = lambda s: sum(r["status"] == s for r in rs)  # noqa: E731
        ind = max((r["independent"]["worst_ratio"] for r in rt), default=float("nan"))
        lib = max((r["library"]["ratio"] for r in rt), default=float("nan"))
        sent_a = sum(1 for r in rs if r.get("repair") and not r["repair"].get("first_passed", True))
        lines.append(f"| {name} | {info['group']} | {len(rs)} | {cnt('returned')} | "
                     f"{sum(r['independent']['worst_ratio'] > 1 + TOLERANCE for r in rt)} | "
                     f"{cnt('InfeasiblePathError')} | {cnt('PlanVerificationError')} | "
                     f"{cnt('SolverFailedError')} | {cnt('other')} | {sent_a} | {ind:.6f} | "
                     f"{lib:.6f} |")
    if over:
        lines.append("")
        lines.append("Returned plans over the limit by the independent check:")
        for r in sorted(over, key=lambda r: -r["independent"]["worst_ratio"]):
            key = max(("1kHz", "uniform"), key=lambda k: r["independent"][k]["worst"]["ratio"])
            w = r["independent"][key]["worst"]
            lines.append(f"  {r['arm']} {r['generator']} seed {r['seed']} ({r['case']}): "
                         f"{w['ratio']:.6f} of the {w['family']} limit, joint {w['joint']}, "
                         f"t = {w['t']:.5f} of {r['traversal_time_s']:.4f} s "
                         f"(s = {w.get('s', 0):.5f}), "
                         f"{key}; library reported {r['library']['ratio']:.6f} "
                         f"({r['library']['family']}); first solve passed: {r['first_passed']}")
    failures = [r for r in records if r["status"] not in ("returned",)]
    if failures:
        lines.append("")
        lines.append("Not returned:")
        for r in failures:
            msg = r.get("message", "").replace("\n", " ")
            extra = ""
            if r["status"] == "PlanVerificationError" and "best_independent" in r:
                extra = f" [best plan: independent {r['best_independent']['worst_ratio']:.6f}]"
            lines.append(f"  {r['arm']} {r['generator']} seed {r['seed']} ({r['case']}): "
                         f"{r['status']}: {msg[:300]}{extra}")
    return "\n".join(lines)


def figure(records, out: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    checked = [r for r in records if r["status"] == "returned" and "independent" in r]
    if not checked:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    ax = axes[0]
    groups = sorted({(r["group"], r["generator"]) for r in checked})
    for g in groups:
        x = np.sort([r["independent"]["worst_ratio"] for r in checked
                     if (r["group"], r["generator"]) == g])
        ax.step(x, np.arange(1, x.size + 1) / x.size, where="post",
                label=f"{g[0]} / {g[1]} ({x.size})")
    ax.axvline(1.0 + TOLERANCE, color="k", ls="--", lw=1, label="1 + 1e-3")
    ax.set_xlabel("worst independent ratio of a returned plan (1 kHz and 20,000 samples)")
    ax.set_ylabel("fraction of returned plans")
    all_ratios = [r["independent"]["worst_ratio"] for r in checked]
    ax.set_xlim(max(0.9, min(min(all_ratios) - 1e-4, 0.9998)),
                max(1.0 + 1.5 * TOLERANCE, max(all_ratios) + 2e-4))
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    ax = axes[1]
    lib = np.array([r["library"]["ratio"] for r in checked])
    ind = np.array([r["independent"]["worst_ratio"] for r in checked])
    ax.scatter(lib - 1.0, ind - lib, s=8)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("library's reported worst ratio - 1")
    ax.set_ylabel("independent worst - library worst")
    ax.set_xscale("symlog", linthresh=1e-5)
    ax.set_yscale("symlog", linthresh=1e-6)
    ax.grid(alpha=0.3)
    fig.suptitle(f"Independent check of {len(checked)} returned plans")
    fig.tight_layout()
    path = out / "independent_ratios.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=20,
                   help="random problems per arm (and as many splines on each published arm)")
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.add_argument("--taught", type=int, default=4,
                   help="long taught paths on the PUMA 560 (each at N = 1000 and 2000)")
    p.add_argument("--arms", default=None,
                   help="comma-separated arm names (default: every arm of the catalog)")
    p.add_argument("--out", default="out/independent")
    args = p.parse_args(argv)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    logging.getLogger("drake").setLevel(logging.ERROR)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wanted = None if args.arms is None else set(args.arms.split(","))
    records, arms_info, t_start = [], {}, time.perf_counter()
    state = package_state()
    print(f"drake_topt at {state['commit'][:12]}, sources {state['package_sha256']}",
          file=sys.stderr, flush=True)
    for arm in arm_catalog():
        if wanted is not None and arm.name not in wanted:
            continue
        if arm.skip:
            arms_info[arm.name] = {"group": arm.group, "skipped": arm.skip}
            print(f"skip {arm.name}: {arm.skip}", file=sys.stderr, flush=True)
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            robot = arm.robot()
        model = arm.model(robot)
        xc = cross_check(robot, model)
        arms_info[arm.name] = {"group": arm.group, "file": str(arm.file), "note": arm.note,
                               "overrides": arm.overrides, "joints": list(robot.joint_names),
                               "cross_check": xc}
        trusted = (xc["torque"] <= CROSS_CHECK_TOLERANCE and xc["coulomb"] == 0.0
                   and xc["viscous"] == 0.0)
        print(f"arm {arm.name} ({arm.group}, {robot.num_joints} joints): Pinocchio vs Drake "
              f"torque {xc['torque']:.1e} relative" + ("" if trusted else "  MISMATCH: skipped"),
              file=sys.stderr, flush=True)
        if not trusted:
            arms_info[arm.name]["skipped"] = "cross-check mismatch"
            continue
        for generator, seed, path, keywords, description in cases_for(arm, robot, args):
            rec = run_case(arm, robot, model, generator, seed, path, keywords, description)
            records.append(rec)
            ind = rec.get("independent", {}).get("worst_ratio")
            flag = "  OVER" if ind is not None and ind > 1 + TOLERANCE else ""
            print(f"[{len(records)}] {time.perf_counter() - t_start:7.1f} s  {arm.name:20s} "
                  f"{generator:6s} {seed:4d}  {rec['status']:22s} "
                  + (f"ind {ind:.6f} lib {rec['library']['ratio']:.6f} "
                     + ("first " if rec["first_passed"] else "repaired ")
                     if ind is not None else "")
                  + f"{rec['plan_time_s']:.2f} s{flag}", file=sys.stderr, flush=True)
        (out / "independent_suite.json").write_text(json.dumps(
            {"arms": arms_info, "cases": records}, indent=1, default=json_default) + "\n")
    wall = time.perf_counter() - t_start
    end_state = package_state()
    state["changed_during_run"] = end_state["package_sha256"] != state["package_sha256"]
    text = (f"drake_topt at commit {state['commit'][:12]}, package sources sha256 "
            f"{state['package_sha256']}"
            + (" (CHANGED during the run: the numbers mix versions)"
               if state["changed_during_run"] else "") + "\n")
    text += summary(records, {k: v for k, v in arms_info.items() if "skipped" not in v}, wall)
    skipped = {k: v["skipped"] for k, v in arms_info.items() if "skipped" in v}
    if skipped:
        text += "\n\nSkipped arms:\n" + "\n".join(f"  {k}: {v}" for k, v in skipped.items())
    fig = figure(records, out)
    (out / "independent_suite.json").write_text(json.dumps(
        {"arms": arms_info, "cases": records, "args": vars(args), "wall_s": wall,
         "package": state}, indent=1,
        default=json_default) + "\n")
    (out / "independent_suite.md").write_text(text + "\n")
    print(text)
    if fig:
        print(f"\nfigure: {fig}")


if __name__ == "__main__":
    main()
