"""Benchmark: real-time factor and accuracy of the closed-loop simulation (not a test).

Arms: the bundled m16ib and puma560 on their default Cartesian paths, and the 7-joint fixture
``tests/fixtures/iiwa14_class`` on a joint-space path through five postures. Plans (N = 1200 by
default): time-optimal, and smooth (acceleration ramps and jerk penalty: ``PAPER_SMOOTH`` on the
m16ib; on the other arms its ramp and jerk weight with acceleration limits of 10 1/s times the
velocity limits).

For each arm and plan: the real-time factor of :func:`drake_topt.simulate` with its defaults
(discrete arm stepped four times per 1 ms servo period, saturating drive; median of
``--runs``), in wall-clock time and in the process's CPU time (which a machine shared with other
jobs does not slow down), and the relative differences of the headline metrics (peak tracking
error, peak TCP error, peak torque deviation, peak accelerometer deviation) to a reference run of
the same model with a plant step of the servo period / ``--reference-substeps`` (40: ten times
shorter than the default step). With ``--continuous`` also the continuous model (Drake's
MultibodyPlant, tanh-smoothed friction, radau3 at accuracy 1e-6), which has a different friction
model; it is slow on the PUMA 560.

    PYTHONPATH=. python analysis/bench_simulation.py [--runs 3] [--num-points 1200] [--arms m16ib puma560
        iiwa14_class] [--reference-substeps 40] [--continuous] [--out bench.json]

``--first-run`` measures instead what a newcomer waits for: a fresh process in an empty Numba
cache (a new ``NUMBA_CACHE_DIR``, as after installing) imports the package, then for each arm
(``--arms``, default m16ib and puma560) loads it, plans at ``--num-points`` (default 300 here)
and simulates the plan; then a second process in the same, now filled, cache does the same.
Times per phase, in two modes: ``background`` (the default behaviour: the first simulation steps
uncompiled while a background process compiles) and ``in-process``
(``DRAKE_TOPT_BACKGROUND_COMPILE=0``: the step is compiled, timed as its own phase, before the
first simulation). The first plan includes compiling the verification's Newton-Euler kernel.

    PYTHONPATH=. python analysis/bench_simulation.py --first-run [--arms m16ib puma560]
        [--num-points 300] [--modes background in-process] [--out first_run.json]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "tests" / "fixtures" / "iiwa14_class"
METRICS = (("peak_tracking_error_max", "tracking"), ("peak_tcp_error", "TCP"),
           ("peak_torque_deviation_max", "|u - u_ff|"),
           ("peak_accelerometer_deviation", "accelerometer"))
IIWA_POSTURES = np.array([[-1.2, 0.5, 0.3, -1.2, 0.4, 0.8, -0.5],
                          [-0.5, 0.8, -0.2, -1.6, -0.3, 0.4, 0.3],
                          [0.2, 0.6, 0.4, -1.0, 0.5, -0.4, 1.0],
                          [0.8, 0.9, -0.3, -1.4, -0.6, 0.6, 0.2],
                          [1.3, 0.4, 0.2, -0.9, 0.2, 1.0, -0.6]])


def load_arm(name):
    """(robot, joint path, drive parameters) of an arm of the benchmark."""
    from drake_topt import CartesianPath, JointPath, Robot
    from drake_topt.drive import DriveParameters, load_drive_parameters

    if name == "iiwa14_class":
        robot = Robot.from_urdf(FIXTURE / "iiwa14_class.urdf")
        return robot, JointPath.from_waypoints(IIWA_POSTURES), load_drive_parameters(
            FIXTURE / "drive.yaml")
    robot = Robot.bundled(name)
    cartesian, q_seed = CartesianPath.default_for(name)
    path, _ = cartesian.to_joint_path(robot, q_seed=q_seed)
    return robot, path, DriveParameters.bundled(name)


def smooth_options(robot):
    from drake_topt.planner import PAPER_SMOOTH

    options = dict(PAPER_SMOOTH)
    if robot.name != "m16ib":
        options["acceleration_limits"] = tuple(10.0 * np.asarray(robot.velocity_upper))
    return options


def first_run_child(arms, num_points, compile_first):
    """One process of ``--first-run``: the phases' wall-clock times, printed as JSON."""
    start = time.perf_counter()
    import drake_topt  # noqa: F401
    from drake_topt import plan, simulate

    phases = {"import": time.perf_counter() - start}
    warnings.simplefilter("ignore")
    from drake_topt.systems import arm_step, step_loader

    phases["cached"] = arm_step.is_cached()
    first_simulation = None
    for arm in arms:
        row = {}
        t = time.perf_counter()
        robot, path, drive = load_arm(arm)
        row["load"] = time.perf_counter() - t
        t = time.perf_counter()
        result = plan(robot, path, num_points=num_points)
        row["plan"] = time.perf_counter() - t
        if compile_first and not arm_step.is_loaded():
            t = time.perf_counter()
            arm_step.compile_all()
            row["compile"] = time.perf_counter() - t
        t = time.perf_counter()
        first_simulation = first_simulation or t
        sim = simulate(robot, result, drive=drive)
        row["simulate"] = time.perf_counter() - t
        row["loop"] = sim.metrics["wall_time"]
        row["simulated"] = float(sim.end_time - sim.t[0])
        row["compiled_at_end"] = arm_step.is_loaded()
        phases[arm] = row
    phases["total"] = time.perf_counter() - start
    while step_loader.compiling():  # a background compilation still running: wait for it
        time.sleep(0.05)
    phases["background_done_after_first_simulate_start"] = time.perf_counter() - first_simulation
    print(json.dumps(phases))


def first_run(args):
    """``--first-run``: a process in an empty Numba cache, then one in the cache it filled."""
    rows = {}
    for mode in args.modes:
        with tempfile.TemporaryDirectory(prefix="numba_cache_") as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache,
                   "DRAKE_TOPT_BACKGROUND_COMPILE": "1" if mode == "background" else "0",
                   "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get(
                       "PYTHONPATH")) if p)}
            env.pop("NUMBA_DISABLE_JIT", None)
            for process in ("first", "later"):
                print(f"{mode}: {process} process ...", file=sys.stderr, flush=True)
                command = [sys.executable, str(Path(__file__).resolve()), "--first-run-child",
                           "--num-points", str(args.num_points), "--arms", *args.arms]
                if mode == "in-process":
                    command.append("--compile-first")
                start = time.perf_counter()
                done = subprocess.run(command, env=env, capture_output=True, text=True,
                                      check=True)
                row = json.loads(done.stdout.strip().splitlines()[-1])
                row["process_wall"] = time.perf_counter() - start
                rows[f"{mode}/{process}"] = row
    print(f"\nFirst run in an empty Numba cache, then a later process; plan N = "
          f"{args.num_points}; wall-clock s (simulate: the whole call; loop: its simulation "
          "loop)\n")
    keys = list(rows)
    print("| phase | " + " | ".join(keys) + " |")
    print("|---|" + "---|" * len(keys))

    def cell(value):
        if isinstance(value, bool):
            return "yes" if value else "no"
        return "" if value is None else f"{value:.2f}"

    print("| import | " + " | ".join(cell(rows[k]["import"]) for k in keys) + " |")
    for arm in args.arms:
        for phase in ("load", "plan", "compile", "simulate", "loop", "compiled_at_end"):
            print(f"| {arm} {phase} | " + " | ".join(cell(rows[k][arm].get(phase))
                                                    for k in keys) + " |")
    print("| total (in the process) | " + " | ".join(cell(rows[k]["total"]) for k in keys)
          + " |")
    print("| background compile done, s after the first simulate() began | " + " | ".join(
        cell(rows[k]["background_done_after_first_simulate_start"]) if k == "background/first"
        else "" for k in keys) + " |")
    print("| process, with Python's start-up | " + " | ".join(cell(rows[k]["process_wall"])
                                                           for k in keys) + " |")
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--num-points", type=int, default=None,
                        help="plan grid (default 1200; 300 with --first-run)")
    parser.add_argument("--arms", nargs="+", default=None,
                        help="default m16ib puma560 iiwa14_class (--first-run: m16ib puma560)")
    parser.add_argument("--reference-substeps", type=int, default=40)
    parser.add_argument("--continuous", action="store_true",
                        help="also compare with the continuous model (slow)")
    parser.add_argument("--first-run", action="store_true",
                        help="time the first plan and simulation after installing instead")
    parser.add_argument("--modes", nargs="+", default=["background", "in-process"],
                        choices=["background", "in-process"], help="with --first-run")
    parser.add_argument("--first-run-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--compile-first", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    args = parser.parse_args(argv)
    if args.num_points is None:
        args.num_points = 300 if args.first_run or args.first_run_child else 1200
    if args.arms is None:
        args.arms = (["m16ib", "puma560"] if args.first_run or args.first_run_child
                     else ["m16ib", "puma560", "iiwa14_class"])
    if args.first_run_child:
        return first_run_child(args.arms, args.num_points, args.compile_first)
    if args.first_run:
        return first_run(args)

    from pydrake.systems.analysis import SimulatorConfig

    from drake_topt import plan, simulate

    warnings.simplefilter("ignore")
    rows = []
    first_call = None
    for arm in args.arms:
        robot, path, drive = load_arm(arm)
        plans = {"time-optimal": plan(robot, path, num_points=args.num_points),
                 "smooth": plan(robot, path, num_points=args.num_points,
                                **smooth_options(robot))}
        servo_period = 1.0 / drive.servo_rate
        for name, result in plans.items():
            print(f"{arm}, {name} plan (t_f = {result.traversal_time:.3f} s): {args.runs} runs "
                  "and a reference ...", file=sys.stderr, flush=True)
            if first_call is None:
                # The first simulation of a process loads the compiled arm step (Numba's cache;
                # after a fresh install it compiles it): timed apart from the runs. Loaded here,
                # not left to the background compilation of a first run (drake_topt.systems.
                # step_loader), so that every timed run steps compiled.
                from drake_topt.systems import arm_step

                start = time.perf_counter()
                arm_step.compile_all()
                simulate(robot, result, drive=drive)
                first_call = time.perf_counter() - start
            rtf, cpu_rtf, wall = [], [], []
            for _ in range(args.runs):
                start = time.perf_counter()
                sim = simulate(robot, result, drive=drive)
                wall.append(time.perf_counter() - start)
                rtf.append(sim.metrics["real_time_factor"])
                cpu_rtf.append(sim.metrics["cpu_real_time_factor"])
            reference = simulate(robot, result, drive=drive,
                                 plant_time_step=servo_period / args.reference_substeps)
            row = {"arm": arm, "plan": name, "traversal_time": result.traversal_time,
                   "simulated_time": float(sim.end_time - sim.t[0]),
                   "real_time_factor": statistics.median(rtf),
                   "real_time_factor_range": [min(rtf), max(rtf)],
                   "cpu_real_time_factor": statistics.median(cpu_rtf),
                   "call_wall_time": statistics.median(wall),
                   "reference_real_time_factor": reference.metrics["real_time_factor"],
                   "saturated_fraction": sim.metrics["saturated_fraction_any"],
                   "metrics": {k: sim.metrics[k] for k, _ in METRICS},
                   "reference_metrics": {k: reference.metrics[k] for k, _ in METRICS},
                   "difference": {k: sim.metrics[k] / reference.metrics[k] - 1.0
                                  for k, _ in METRICS}}
            if args.continuous:
                continuous = simulate(robot, result, drive=drive, plant_time_step=0.0,
                                      simulator_config=SimulatorConfig(
                                          integration_scheme="radau3", accuracy=1e-6,
                                          max_step_size=1e-3), max_wall_time=1800.0)
                row["continuous_real_time_factor"] = continuous.metrics["real_time_factor"]
                row["continuous_difference"] = {k: sim.metrics[k] / continuous.metrics[k] - 1.0
                                                for k, _ in METRICS}
            rows.append(row)

    print(f"\nN = {args.num_points}, median of {args.runs} runs; reference: plant step "
          f"servo period / {args.reference_substeps}; the process's first simulation (loading or "
          f"compiling the arm step) took {first_call:.2f} s and is not counted\n")
    head = " | ".join(f"{label} diff" for _, label in METRICS)
    print(f"| arm | plan | t_f [s] | simulated [s] | real-time factor (min-max) | CPU-time "
          f"real-time factor | whole call [s] | saturated [%] | {head} |")
    print("|---|---|---|---|---|---|---|---|" + "---|" * len(METRICS))
    for r in rows:
        diffs = " | ".join(f"{100 * r['difference'][k]:+.2f} %" for k, _ in METRICS)
        lo, hi = r["real_time_factor_range"]
        print(f"| {r['arm']} | {r['plan']} | {r['traversal_time']:.3f} | "
              f"{r['simulated_time']:.3f} | {r['real_time_factor']:.2f} ({lo:.2f}-{hi:.2f}) | "
              f"{r['cpu_real_time_factor']:.2f} | {r['call_wall_time']:.2f} | {100 * r['saturated_fraction']:.1f} | {diffs} |")
    if args.continuous:
        print("\nAgainst the continuous model (tanh friction, radau3 at 1e-6):\n")
        for r in rows:
            diffs = ", ".join(f"{label} {100 * r['continuous_difference'][k]:+.2f} %"
                              for k, label in METRICS)
            print(f"- {r['arm']} {r['plan']}: {diffs} (its real-time factor "
                  f"{r['continuous_real_time_factor']:.3g})")
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
