"""Benchmark: the whole ``plan()`` call against Drake's Toppra, phase by phase (not a timed test).

Cases: the bundled default Cartesian path of each bundled arm and ``--random`` random
5-waypoint joint paths on each (not-a-knot splines through waypoints drawn uniformly in the middle
half of the joint ranges, kept inside the position limits), and ``--published-random`` such paths
on each published arm of ``--published`` (the descriptions of ``example-robot-data`` as
``analysis/bench_arms.py`` loads them, with the file's torque, velocity and friction data; by
default all seven when the ``bench`` extra is installed, ``--published none`` for none). For
every case and grid size N, interleaved in rounds (other processes share the cores; medians over
``--runs`` rounds):

* the pure plan (torque and velocity limits, friction on) and the smooth plan (the robot's
  Section V settings from ``models/<name>/planning.yaml``; a published arm has none, so its
  cases have the pure plan only), each phase of ``result.timings``, solver iterations, rows
  solved / rows of the complete program, screening rounds;
* Drake's Toppra on the same path, grid, torque and velocity limits (friction off: it cannot
  model it), construction + constraints + solve.

Once per case, both plans are also made with Clarabel at tight tolerances (duality gap 1e-10,
feasibility 1e-9, iterative refinement on): how far the default plans' traversal times are from
the optimum of the same program ("nothing given up" is measured, not assumed). Such a reference
often stops at Clarabel's "AlmostSolved" (its numerical floor); the benchmark counts those.

Once per case, both plans are also made with the other row-screen choice (the default,
``row_screening="auto"``, screens the pure plan from its integrated profile and the smooth plan
from a coarse solve at N >= 400): the complete program. Reported: the screened and the complete
whole call and solve, the screened rounds, and the traversal times and dense verifications of
the two (they must agree to 1e-5 relative, and in outcome).

Reported: whole plan() / Toppra per case and its median (over all cases, and over the bundled
and the published arms' cases apart), the growth N = 4800 / N = 1200 of the
whole call (split into the solver's iterations, its time per iteration and everything else),
smooth / pure, the plans that needed Clarabel's careful retry, and the load average while it ran.
Ratios are more robust than absolute times on a shared machine. ``--smooth-ramp power`` or
``none`` replaces the smooth plan's linear acceleration ramp (whose traversal time, and with it
the difficulty of the problem, grows with N) by a power ramp or by none.

    python analysis/bench_planner.py [--runs 3] [--sizes 1200 4800] [--random 5] [--out b.json]
                                     [--smooth-ramp paper|power|none]
                                     [--published ur5 panda ... | all | none]
                                     [--published-random 1]
"""

import argparse
import json
import os
import statistics
import sys
import time
import warnings

import numpy as np

PHASES = ("coefficients", "build", "solve", "result", "verification", "total")

#: Clarabel settings of the reference solves: far tighter than the planner's (drake_topt.solve).
TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-9,
         "iterative_refinement_enable": True, "max_iter": 400}


class tight_clarabel:
    """Within the block, plan() solves with :data:`TIGHT` (its "AlmostSolved" is accepted as
    usual, i.e. when the dense verification passes)."""

    def __enter__(self):
        from drake_topt import solve

        self._saved = solve.SOLVERS["clarabel"]
        solve.SOLVERS["clarabel"] = lambda: solve._clarabel({**solve.CLARABEL_FAST, **TIGHT})

    def __exit__(self, *exc):
        from drake_topt import solve

        solve.SOLVERS["clarabel"] = self._saved


def random_paths(robot, count, seed, *, waypoints=5, fraction=0.5):
    """``count`` random joint paths through ``waypoints`` postures inside the position limits."""
    from drake_topt import JointPath

    rng = np.random.default_rng(seed)
    lo = np.maximum(robot.position_lower, -np.pi)
    hi = np.minimum(robot.position_upper, np.pi)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * fraction
    out = []
    while len(out) < count:
        path = JointPath.from_waypoints(mid + half * rng.uniform(-1, 1, (waypoints, robot.num_joints)))
        h = path.evaluate(np.linspace(0.0, 1.0, 2001)).h
        if np.all(h > robot.position_lower) and np.all(h < robot.position_upper):
            out.append(path)
    return out


def cases(robots, num_random, seed, published=(), num_published=1):
    """(label, robot, path) of every case: each bundled arm's default path and ``num_random``
    random paths, then ``num_published`` random paths on each published arm named in
    ``published`` (labels "published <arm> random <i>")."""
    from drake_topt import CartesianPath, Robot

    out = []
    for name in robots:
        robot = Robot.bundled(name)
        cartesian, q_seed = CartesianPath.default_for(name)
        out.append((f"{name} default", robot, cartesian.to_joint_path(robot, q_seed=q_seed)[0]))
        for i, path in enumerate(random_paths(robot, num_random, seed)):
            out.append((f"{name} random {i}", robot, path))
    for name in published:
        try:
            robot = published_robot(name)
        except Exception as e:  # noqa: BLE001 - one arm that does not load skips, not the run
            print(f"published arm {name} skipped: {type(e).__name__}: {e}", file=sys.stderr,
                  flush=True)
            continue
        for i, path in enumerate(random_paths(robot, num_published, seed)):
            out.append((f"{PUBLISHED} {name} random {i}", robot, path))
    return out


#: The label that starts a published arm's cases.
PUBLISHED = "published"


def published_arms(names) -> list:
    """The published arms of ``--published``: ``["all"]`` (the default) is every arm of
    ``analysis/bench_arms.py`` when the ``bench`` extra is installed (none, with a line saying
    so, when it is not), ``["none"]`` none; named arms must be installable (else SystemExit)."""
    bench_arms = bench_arms_module()
    known = [a for a, _ in bench_arms.ARMS]
    if list(names) == ["none"]:
        return []
    missing = bench_arms.missing_requirement()
    if list(names) == ["all"]:
        if missing:
            print(f"no published arms in this run: {missing}", file=sys.stderr, flush=True)
            return []
        return known
    unknown = [n for n in names if n not in known]
    if unknown:
        raise SystemExit(f"--published: unknown arm(s) {unknown}; the published arms are "
                         f"{known}, or 'all' or 'none'")
    if missing:
        raise SystemExit(missing)
    return list(names)


def published_robot(name):
    """The published arm ``name`` as ``analysis/bench_arms.py`` loads it (a ``Robot``)."""
    return bench_arms_module().load_arm(name, verbose=False).robot


def bench_arms_module():
    """``analysis/bench_arms.py`` (its arms, their loader and the check for the bench extra)."""
    here = os.path.dirname(os.path.abspath(__file__))
    if here not in sys.path:
        sys.path.insert(0, here)
    import bench_arms

    return bench_arms


def _median(values):
    values = [v for v in values if v == v]  # cases where Toppra failed carry NaN ratios
    return statistics.median(values) if values else float("nan")


#: ``--smooth-ramp``: the smooth plan's acceleration ramp (the robots' Section V settings use the
#: paper's linear ramp, under which the traversal time grows like log N; the power ramp's converges).
SMOOTH_RAMPS = ("paper", "power", "none")


def smooth_keywords(robot, ramp="paper") -> dict:
    """The robot's Section V settings, with the acceleration ramp replaced unless ``"paper"``."""
    from drake_topt import PowerRamp
    from drake_topt.robot._data import bundled_robot_data

    kw = bundled_robot_data(robot.name).smooth.plan_keywords()
    if ramp == "power":
        kw["acceleration_ramp"] = PowerRamp(0.02, 0.98, 0.5)
    elif ramp == "none":
        kw["acceleration_ramp"] = None
    return kw


def run_case(robot, path, N, runs, smooth_ramp="paper"):
    """Medians of the pure and smooth plans and of Toppra, interleaved; and the screen's check."""
    from drake_topt import plan
    from drake_topt.options import PlanOptions
    from drake_topt.toppra_check import solve_with_drake_toppra

    from drake_topt.errors import PlanningError

    smooth_kw = smooth_keywords(robot, smooth_ramp) if has_smooth_settings(robot) else None
    pure, smooth, toppra = [], [], []
    for _ in range(runs):
        pure.append(plan(robot, path, num_points=N))
        if smooth_kw is not None:
            smooth.append(plan(robot, path, num_points=N, **smooth_kw))
        try:
            toppra.append(solve_with_drake_toppra(robot, path, num_points=N,
                                                  velocity_limits=robot.velocity_upper,
                                                  replay=False))
        except PlanningError:  # Toppra's own failure: the case has no ratio
            pass

    def both(pure_options=None, smooth_options=None):
        """The pure and the smooth plan, or the PlanningError each raised (recorded: the
        references must not fail where the default plans work)."""
        out = []
        for kw, options in (({}, pure_options), (smooth_kw, smooth_options)):
            if kw is None:  # no smooth settings: no smooth plan
                out.append(None)
                continue
            try:
                out.append(plan(robot, path, num_points=N, options=options, **kw))
            except PlanningError as e:
                out.append(e)
        return out

    with tight_clarabel():
        tight = both()
    # The other row-screen choice of each plan: the complete program (both are screened by
    # default: the pure plan from its integrated profile, the smooth one from a coarse solve).
    refs = both(PlanOptions(row_screening=False), PlanOptions(row_screening=False))
    rec = {}
    for label, rs, ref, tref in (("pure", pure, refs[0], tight[0]),
                                 ("smooth", smooth, refs[1], tight[1])):
        if not rs:
            continue
        if isinstance(tref, Exception):
            rec[f"{label}_tight_error"] = f"{type(tref).__name__}: {tref}"
            rec[f"{label}_tight_dtf"] = float("nan")
        else:
            rec[f"{label}_tight_dtf"] = abs(rs[0].traversal_time / tref.traversal_time - 1.0)
            rec[f"{label}_tight_same_verification"] = (rs[0].verification.passed
                                                       == tref.verification.passed)
            rec[f"{label}_tight_status"] = tref.solver.status  # "AlmostSolved": not tight
        for key in PHASES:
            rec[f"{label}_{key}"] = _median(r.timings[key] for r in rs)
        st = rs[0].solver
        rec[f"{label}_iterations"] = st.iterations
        rec[f"{label}_rows"] = st.num_constraint_rows
        rec[f"{label}_status"] = st.status
        rec[f"{label}_settings"] = st.settings  # "careful": the fast attempt failed
        rec[f"{label}_solver_time"] = _median(r.solver.solve_time for r in rs)  # Clarabel's own
        rec[f"{label}_rounds"] = rs[0].rounds
        rec[f"{label}_traversal_time"] = rs[0].traversal_time
        rec[f"{label}_passed"] = rs[0].verification.passed
        rec[f"{label}_first_passed"] = rs[0].repair.first_passed
        if isinstance(ref, Exception):
            rec[f"{label}_screen_error"] = f"{type(ref).__name__}: {ref}"
            ref = rs[0]  # no numbers of the other choice for this case
        default_screens = rs[0].solver.screening_rounds > 0
        screened, complete = (rs, [ref]) if default_screens else ([ref], rs)
        for kind, runs_ in (("screened", screened), ("complete", complete)):
            rec[f"{label}_{kind}_total"] = _median(r.timings["total"] for r in runs_)
            rec[f"{label}_{kind}_solve"] = _median(r.timings["solve"] for r in runs_)
        rec[f"{label}_default_screens"] = default_screens
        rec[f"{label}_screened_iterations"] = screened[0].solver.iterations
        rec[f"{label}_screened_rows"] = screened[0].solver.num_constraint_rows
        rec[f"{label}_screening_rounds"] = screened[0].solver.screening_rounds
        rec[f"{label}_screened_dtf"] = abs(ref.traversal_time / rs[0].traversal_time - 1.0)
        rec[f"{label}_screened_same_verification"] = (rs[0].verification.passed
                                                      == ref.verification.passed)
    nan = float("nan")
    rec["toppra_time"] = _median(t.wall_time for t in toppra) if toppra else nan
    rec["toppra_traversal_time"] = toppra[0].traversal_time if toppra else nan
    rec["ratio_vs_toppra"] = rec["pure_total"] / rec["toppra_time"]
    rec["ratio_plan_vs_toppra"] = (rec["pure_coefficients"] + rec["pure_build"]
                                   + rec["pure_solve"]) / rec["toppra_time"]
    rec["ratio_smooth_vs_pure"] = (rec["smooth_total"] / rec["pure_total"] if smooth else nan)
    return rec


def has_smooth_settings(robot) -> bool:
    """Whether ``robot`` is a bundled arm with Section V settings (``planning.yaml``)."""
    from drake_topt.robot._data import bundled_robot_data

    try:
        return bundled_robot_data(robot.name).smooth is not None
    except (KeyError, ValueError, FileNotFoundError):
        return False


def _f(r, key, fmt):
    """``r[key]`` formatted, "-" where the case has no such figure (no smooth plan)."""
    x = r.get(key)
    return "-" if x is None or x != x else format(x, fmt)


def groups(rows) -> list:
    """(name, records) of all cases, and of the bundled and the published arms' apart when the
    run has both."""
    published = [r for r in rows if r["case"].startswith(PUBLISHED)]
    bundled = [r for r in rows if not r["case"].startswith(PUBLISHED)]
    if not published or not bundled:
        return [("all cases", rows)]
    return [("all cases", rows), ("bundled arms", bundled), ("published arms", published)]


def print_tables(rows, sizes):
    head = ("case", "N", "coef", "build", "solve", "result", "verif", "total", "it", "rows",
            "toppra", "total/toppra", "smooth", "it", "smooth/pure", "smooth complete",
            "pure screened: solve", "it", "rows", "rounds", "|dt_f|")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        print(f"| {r['case']} | {r['N']} | {r['pure_coefficients']:.3f} | {r['pure_build']:.3f} | "
              f"{r['pure_solve']:.3f} | {r['pure_result']:.3f} | {r['pure_verification']:.3f} | "
              f"{r['pure_total']:.3f} | {r['pure_iterations']} | {r['pure_rows']} | "
              f"{r['toppra_time']:.3f} | {r['ratio_vs_toppra']:.2f} | "
              f"{_f(r, 'smooth_total', '.3f')} | {_f(r, 'smooth_iterations', 'd')} | "
              f"{_f(r, 'ratio_smooth_vs_pure', '.2f')} | {_f(r, 'smooth_complete_total', '.3f')} | "
              f"{r['pure_screened_solve']:.3f} | {r['pure_screened_iterations']} | "
              f"{r['pure_screened_rows']} | {r['pure_screening_rounds']} | "
              f"{r['pure_screened_dtf']:.1e} |")
    print()
    for N in sizes:
        everything = [r for r in rows if r["N"] == N]
        if not everything:
            continue
        for name, group in groups(everything):
            repaired = sum(not r["pure_first_passed"] for r in group)
            print(f"N = {N}, {name} ({len(group)}): median whole plan() / Toppra "
                  f"{_median(r['ratio_vs_toppra'] for r in group):.2f} (coefficients + build + "
                  f"solve / Toppra {_median(r['ratio_plan_vs_toppra'] for r in group):.2f}); "
                  f"first solves repaired {repaired}; smooth / pure "
                  f"{_median(r['ratio_smooth_vs_pure'] for r in group):.2f}")
        for label in ("pure", "smooth"):
            sel = [r for r in everything if f"{label}_total" in r]
            if not sel:
                continue
            d = [r[f"{label}_tight_dtf"] for r in sel]
            print(f"  {label}: traversal time against a tight-tolerance solve: max |dt_f| "
                  f"{max((x for x in d if x == x), default=float('nan')):.1e} over "
                  f"{sum(x == x for x in d)} cases; verification outcomes equal: "
                  f"{all(r.get(f'{label}_tight_same_verification', False) for r in sel)}; "
                  f"references that reached only \"AlmostSolved\": "
                  f"{sum(r.get(f'{label}_tight_status') == 'AlmostSolved' for r in sel)}")
            on = "on" if all(r[f"{label}_default_screens"] for r in sel) else "off"
            whole, solve = (_median(r[f"{label}_screened_{k}"] / r[f"{label}_complete_{k}"]
                                    for r in sel) for k in ("total", "solve"))
            print(f"  row screen, {label} (default {on}): screened / complete whole call "
                  f"{whole:.2f}, solve {solve:.2f} (medians); screened solves per case "
                  f"{sorted(r[f'{label}_screening_rounds'] for r in sel)}; max |dt_f| "
                  f"{max(r[f'{label}_screened_dtf'] for r in sel):.1e}; verification outcomes "
                  f"equal: {all(r[f'{label}_screened_same_verification'] for r in sel)}")
    if len(sizes) >= 2:
        # the issue's growth, N = 1200 -> 4800, where the run has both sizes
        lo, hi = (1200, 4800) if {1200, 4800} <= set(sizes) else (min(sizes), max(sizes))
        pairs = size_pairs(rows, lo, hi)
        for label in ("pure", "smooth"):
            both = [(a, b) for a, b in pairs if f"{label}_total" in a and f"{label}_total" in b]
            growth = [b[f"{label}_total"] / a[f"{label}_total"] for a, b in both]
            if growth:
                repaired = sum(not r[f"{label}_first_passed"] for r in rows
                               if r["N"] == hi and f"{label}_total" in r)
                print(f"growth of the whole {label} call N = {hi} / N = {lo}: median "
                      f"{_median(growth):.2f} (range {min(growth):.2f}-{max(growth):.2f}); "
                      f"first solve repaired at N = {hi} in {repaired} cases")
                print("  " + _growth_parts(both, label, hi))
    careful = [f"{r['case']} (N = {r['N']}, {label})" for r in rows
               for label in ("pure", "smooth") if r.get(f"{label}_settings") == "careful"]
    print(f"careful Clarabel retries (the fast attempt failed): "
          f"{', '.join(careful) if careful else 'none'}")


def size_pairs(rows, lo, hi) -> list:
    """(record at N = lo, record at N = hi) of every case that has both."""
    by = {(r["case"], r["N"]): r for r in rows}
    return [(r, by[(r["case"], hi)]) for r in rows if r["N"] == lo and (r["case"], hi) in by]


def _growth_parts(pairs, label, hi) -> str:
    """Where the growth of a plan's cost from N = lo to hi comes from (medians over the case
    ``pairs`` of :func:`size_pairs`): the solver's own time, split into iterations and time per
    iteration, and everything else."""
    key = f"{label}_solver_time"
    its = [b[f"{label}_iterations"] / a[f"{label}_iterations"] for a, b in pairs]
    solver = [b[key] / a[key] for a, b in pairs]
    per_it = [(b[key] / b[f"{label}_iterations"]) / (a[key] / a[f"{label}_iterations"])
              for a, b in pairs]
    rest = [(b[f"{label}_total"] - b[key]) / (a[f"{label}_total"] - a[key]) for a, b in pairs]
    share = [b[key] / b[f"{label}_total"] for a, b in pairs]
    return (f"solver time grows {_median(solver):.2f} (iterations {_median(its):.2f} x time per "
            f"iteration {_median(per_it):.2f}; {_median(share):.0%} of the call at N = {hi}), "
            f"everything else {_median(rest):.2f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1200, 4800])
    parser.add_argument("--random", type=int, default=5, help="random paths per arm")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--robots", nargs="+", default=["m16ib", "puma560"])
    parser.add_argument("--published", nargs="+", default=["all"],
                        help="published arms (analysis/bench_arms.py's), 'all' (the default, "
                             "when the bench extra is installed) or 'none'")
    parser.add_argument("--published-random", type=int, default=1,
                        help="random paths per published arm")
    parser.add_argument("--smooth-ramp", choices=SMOOTH_RAMPS, default="paper",
                        help="the smooth plan's acceleration ramp: the paper's linear one (the "
                             "robots' Section V settings), PowerRamp(0.02, 0.98, 0.5), or none")
    parser.add_argument("--out", default=None, help="write the records as JSON here")
    args = parser.parse_args(argv)

    from drake_topt import plan
    from drake_topt.errors import PlanningError

    warnings.simplefilter("ignore")
    failures = []
    all_cases = cases(args.robots, args.random, args.seed, published_arms(args.published),
                      args.published_random)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    label0, robot0, path0 = all_cases[0]
    plan(robot0, path0, num_points=min(args.sizes))  # warm-up (imports, first Drake calls)
    rows = []
    for N in args.sizes:
        for label, robot, path in all_cases:
            print(f"N = {N}, {label}: {args.runs} rounds ... ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)
            try:
                rows.append({"case": label, "N": N,
                             **run_case(robot, path, N, args.runs, args.smooth_ramp)})
            except PlanningError as e:  # the default plan itself failed: recorded, not timed
                failures.append({"case": label, "N": N, "error": f"{type(e).__name__}: {e}"})
                print(f"  plan() failed: {failures[-1]['error']}", file=sys.stderr, flush=True)
            if args.out:  # after every case: a long run that stops early keeps what it measured
                with open(args.out, "w") as f:
                    json.dump(rows + failures, f, indent=2, default=float)
    load1 = os.getloadavg()
    print_tables(rows, args.sizes)
    for r in rows:
        for label in ("pure", "smooth"):
            if f"{label}_tight_error" in r:
                print(f"tight-tolerance reference FAILED on {r['case']} (N = {r['N']}, {label}): "
                      f"{r[f'{label}_tight_error']}")
            if f"{label}_screen_error" in r:
                print(f"row screen FAILED on {r['case']} (N = {r['N']}, {label}): "
                      f"{r[f'{label}_screen_error']}")
    for r in failures:
        print(f"plan() FAILED on {r['case']} (N = {r['N']}): {r['error']}")
    failed = [f"{r['case']} (N = {r['N']})" for r in rows if r["toppra_time"] != r["toppra_time"]]
    if failed:
        print(f"Drake's Toppra found no solution on: {', '.join(failed)} (left out of the ratios)")
    print(f"smooth plans: the robots' Section V settings, acceleration ramp {args.smooth_ramp!r}")
    print(f"load average (1 min) at start {load0[0]:.2f}, at end {load1[0]:.2f}; "
          f"{os.cpu_count()} cores; {time.perf_counter() - t0:.0f} s")
    return rows


if __name__ == "__main__":
    main()
