"""The ``drake-topt`` command line: ``plan``, ``simulate`` and ``paper``."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

__all__ = ["main"]

log = logging.getLogger("drake_topt")

#: Default wall-clock budget of each simulation run from the command line, s.
DEFAULT_MAX_WALL_TIME = 600.0


class Progress:
    """One line per step on stderr, with elapsed time (the progress indication of long runs)."""

    def __init__(self, total: int | None = None):
        self.t0 = time.perf_counter()
        self.total = total
        self.count = 0

    def __call__(self, message: str) -> None:
        self.count += 1
        head = f"[{self.count}/{self.total}]" if self.total else f"[{self.count}]"
        print(f"{head} {time.perf_counter() - self.t0:7.1f} s  {message}", file=sys.stderr,
              flush=True)


def _scenario(args):
    from drake_topt.config import load_scenario

    scenario = load_scenario(args.problem)
    for name in ("robot", "num_points", "solver"):
        if getattr(args, name, None) is not None:
            setattr(scenario, name, getattr(args, name))
    if getattr(args, "smooth", False):
        from drake_topt.planner import PAPER_SMOOTH

        scenario.acceleration_limits = list(PAPER_SMOOTH["acceleration_limits"])
        scenario.acceleration_ramp = list(PAPER_SMOOTH["acceleration_ramp"])
        scenario.jerk_weight = float(PAPER_SMOOTH["jerk_weight"])
    return scenario


def cmd_plan(args) -> int:
    from drake_topt import PlanningError, plan
    from drake_topt.config import load_robot_and_path
    from drake_topt.plotting import plot_plan

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = Progress(5 if not args.no_toppra else 4)
    scenario = _scenario(args)
    progress(f"loading robot {scenario.robot!r} and the path")
    robot, path, ik = load_robot_and_path(scenario)
    progress(f"planning with N = {scenario.num_points} ({scenario.solver})")
    result = plan(robot, path, **scenario.plan_kwargs())
    print(result, file=sys.stderr)
    extra = {"scenario": scenario.__dict__}
    if ik is not None:
        extra["ik"] = {"max_position_error_m": ik.max_position_error,
                       "max_orientation_error_rad": ik.max_orientation_error}
    progress(f"writing {out}/result.json, trajectory.csv and plots")
    result.write_json(out / "result.json", **extra)
    if not args.no_toppra and scenario.toppra_check:
        progress("cross-checking with Drake's Toppra (friction off, same grid and limits)")
        try:
            extra["toppra"] = toppra_comparison(robot, path, scenario)
        except PlanningError as e:  # the plan itself stands; the cross-check could not be made
            extra["toppra"] = {"error": str(e)}
        result.write_json(out / "result.json", **extra)
    result.write_csv(out / "trajectory.csv")
    plot_plan(result, robot, out)
    progress(f"done: t_f = {result.traversal_time:.4f} s, verification "
             f"{'passed' if result.verification.passed else 'FAILED'}")
    return 0 if result.verification.passed else 3


def toppra_comparison(robot, path, scenario) -> dict:
    """Our rigid-body plan against Drake's Toppra on the same grid, and Toppra replayed in (1)."""
    import warnings

    import numpy as np

    from drake_topt import plan
    from drake_topt.toppra_check import solve_with_drake_toppra
    from drake_topt.verification import PlanVerificationWarning

    kw = scenario.plan_kwargs()
    kw["friction"] = False
    # Toppra has no acceleration ramp and no jerk penalty: compare on the problem it can state,
    # with the same (possibly asymmetric) velocity band.
    kw.pop("acceleration_ramp", None)
    kw.pop("jerk_weight", None)
    kw["velocity_limits"] = np.minimum(-robot.velocity_lower, robot.velocity_upper)
    with warnings.catch_warnings():  # the rigid plan exceeds the limits of (1): that is the point
        warnings.simplefilter("ignore", PlanVerificationWarning)
        ours = plan(robot, path, **kw)
    theirs = solve_with_drake_toppra(robot, path, num_points=scenario.num_points,
                                     s_dot_start=scenario.s_dot_start, s_dot_end=scenario.s_dot_end,
                                     velocity_limits=kw["velocity_limits"],
                                     acceleration_limits=kw.get("acceleration_limits"))
    return {
        "drake_toppra": theirs.as_dict(),
        "ours_rigid_traversal_time": ours.traversal_time,
        "ours_rigid_plan_time": ours.timings["plan"],
        "ours_rigid_max_torque_ratio_full_model": ours.verification.max_torque_ratio,
        "relative_time_difference": (ours.traversal_time - theirs.traversal_time)
        / theirs.traversal_time,
    }


def cmd_simulate(args) -> int:
    import dataclasses

    from drake_topt import plan
    from drake_topt.config import load_robot_and_path
    from drake_topt.plotting import plot_simulation
    from drake_topt.simulation import simulate
    from drake_topt.simulation.runner import default_drive

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = Progress(4)
    scenario = _scenario(args)
    progress(f"loading robot {scenario.robot!r} and the path")
    robot, path, _ = load_robot_and_path(scenario)
    progress(f"planning with N = {scenario.num_points}")
    result = plan(robot, path, **scenario.plan_kwargs())
    drive = default_drive(robot)
    if args.servo_rate is not None:
        drive = dataclasses.replace(drive, servo_rate=args.servo_rate)
    label = "smooth plan" if args.smooth else "plan"
    progress(f"simulating the {label} on the flexible-joint robot ({drive.servo_rate:g} Hz servo, "
             f"{'ideal drive' if args.ideal_drive else 'saturating drive'}"
             f"{', Meshcat recording' if not args.no_meshcat else ''})")
    sim = simulate(robot, result, drive=drive, saturate_motor_torque=not args.ideal_drive,
                   max_wall_time=args.max_wall_time, progress=lambda line: print(
                       f"      {line}", file=sys.stderr, flush=True),
                   meshcat_html=None if args.no_meshcat else out / "simulation.html")
    print(sim.headline(), file=sys.stderr)
    progress(f"writing {out}/metrics.json and plots")
    (out / "metrics.json").write_text(json.dumps({"plan": result.summary(), "simulation":
                                                  sim.metrics}, indent=2, default=str) + "\n")
    plot_simulation(sim, out, label=label)
    return 0 if result.verification.passed else 3


def cmd_paper(args) -> int:
    from drake_topt.study import run_study

    run_study(robot=args.robot or "m16ib", out_dir=Path(args.out), num_points=args.num_points,
              progress=Progress(), meshcat=not args.no_meshcat,
              max_wall_time=args.max_wall_time)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drake-topt", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    def common(p, *, problem=True):
        if problem:
            p.add_argument("problem", nargs="?", default=None,
                           help="problem YAML file (default: the bundled m16ib scenario)")
        p.add_argument("--out", default="out", help="output directory (default: out)")
        p.add_argument("--robot", default=None, help="bundled robot: m16ib or puma560")
        p.add_argument("--num-points", type=int, default=None, help="grid size N")

    p = sub.add_parser("plan", help="plan a time-optimal trajectory and verify it")
    common(p)
    p.add_argument("--solver", default=None, help="clarabel (default) or scs")
    p.add_argument("--smooth", action="store_true",
                   help="the paper's Section V: acceleration ramps and total-jerk penalty")
    p.add_argument("--no-toppra", action="store_true", help="skip the Drake Toppra cross-check")
    p.set_defaults(func=cmd_plan)

    def simulation_options(p):
        p.add_argument("--max-wall-time", type=float, default=DEFAULT_MAX_WALL_TIME,
                       help="stop a simulation after this many wall-clock seconds (default "
                            f"{DEFAULT_MAX_WALL_TIME:g})")
        p.add_argument("--no-meshcat", action="store_true", help="skip the HTML recording(s)")

    p = sub.add_parser("simulate", help="plan, then simulate on the flexible-joint robot")
    common(p)
    p.add_argument("--solver", default=None)
    p.add_argument("--smooth", action="store_true")
    p.add_argument("--servo-rate", type=float, default=None,
                   help="servo loop rate in Hz (default: the drive's, 1000)")
    p.add_argument("--ideal-drive", action="store_true",
                   help="do not clip the motor command at the motor torque limits")
    simulation_options(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("paper", help="reproduce the paper's study end to end")
    common(p, problem=False)
    simulation_options(p)
    p.set_defaults(func=cmd_paper)
    return parser


def main(argv=None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    if getattr(args, "num_points", None) is None and args.command == "paper":
        args.num_points = 1200
    try:
        return args.func(args)
    except ValueError as e:
        print(f"drake-topt: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
