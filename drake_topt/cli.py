"""The ``drake-topt`` command line: ``plan``, ``simulate``, ``paper`` and ``batch``."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import warnings
from pathlib import Path

__all__ = ["main"]

#: Default wall-clock budget of each simulation run from the command line, s.
DEFAULT_MAX_WALL_TIME = 600.0
#: Default period of the setpoint stream the plan command writes, s (drake_topt.stream).
DEFAULT_PERIOD = 1e-3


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


def _out_dir(args) -> Path:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is an existing file, not a directory")
    out.mkdir(parents=True, exist_ok=True)
    return out


def _problem(args):
    """The problem file (or the bundled default) with the command-line overrides applied."""
    from drake_topt.problem_file import (DEFAULT_POSTURES, load_problem, robot_label,
                                         uses_default_postures)

    problem = load_problem(args.problem)
    if getattr(args, "robot", None) is not None:
        problem.robot = args.robot
    if getattr(args, "waypoints", None) is not None:
        problem.path_file, problem.waypoints = str(Path(args.waypoints).resolve()), []
    if uses_default_postures(problem) and _resolves(problem.robot):
        print(f"path: none given for {robot_label(problem.robot)}; planning through "
              f"{len(DEFAULT_POSTURES)} postures in the middle of the joint ranges (give yours: "
              "--waypoints FILE.csv, one row of joint positions in rad per waypoint)",
              file=sys.stderr)
    changes = {"num_points": getattr(args, "num_points", None),
               "solver": getattr(args, "solver", None),
               "objective": getattr(args, "objective", None)}
    problem.options = problem.options.replace(**changes)
    if getattr(args, "duration", None) is not None:
        problem.duration = args.duration
    if getattr(args, "jerk_limits", None) is not None:
        problem.jerk_limits = (args.jerk_limits[0] if len(args.jerk_limits) == 1
                               else list(args.jerk_limits))
    if getattr(args, "smooth", False):
        from drake_topt.robot._data import bundled_robot_data

        try:
            smooth = bundled_robot_data(robot_label(problem.robot)).smooth
        except ValueError:
            raise ValueError(f"--smooth uses the bundled robots' Section V data; robot "
                             f"{robot_label(problem.robot)!r} has none (set acceleration_limits, "
                             "acceleration_ramp and jerk_weight in the problem file)") from None
        problem.acceleration_limits = list(smooth.acceleration_limits)
        problem.acceleration_ramp = smooth.acceleration_ramp
        problem.jerk_weight = smooth.jerk_weight
    return problem


def _resolves(robot) -> bool:
    """Whether a problem's robot names a model that exists (else its error comes first)."""
    from drake_topt.problem_file import robot_label
    from drake_topt.robot import RobotSpec, resolve_model

    try:
        if isinstance(robot, RobotSpec) and robot.model.lstrip().startswith("<"):
            return True
        resolve_model(robot_label(robot), getattr(robot, "base_dir", "") or None)
        return True
    except ValueError:
        return False


def _label(problem) -> str:
    """Which plan a figure shows."""
    smooth = problem.acceleration_ramp is not None or problem.jerk_weight > 0
    from drake_topt.problem_file import robot_label

    kind = f"{'smooth' if smooth else 'time-optimal'} plan"
    if problem.duration is not None:
        kind = f"{problem.options.objective} plan of {problem.duration:g} s"
    return f"{robot_label(problem.robot)}, {kind}, N = {problem.options.num_points}"


def _plan_or_report(robot, path, problem, out, extra):
    """``plan()``; a plan that fails its verification after the repair is written to
    ``out/result.json`` for inspection and reported as one error line (``None`` returned)."""
    from drake_topt import PlanVerificationError, plan

    try:
        result = plan(robot, path, **problem.plan_keywords())
    except PlanVerificationError as e:
        e.result.write_json(out / "result.json", error=str(e), **extra)
        print(e.result.repair.line(), file=sys.stderr)
        print(f"drake-topt: error: {' '.join(str(e).split())} (written to {out}/result.json)",
              file=sys.stderr)
        return None
    print(result.repair.line(), file=sys.stderr)
    return result


def cmd_plan(args) -> int:
    from drake_topt import PlanningError
    from drake_topt.problem_file import EXAMPLE, load_robot_and_path, robot_label
    from drake_topt.plotting import plot_plan
    from drake_topt.toppra_check import compare_with_toppra

    if args.print_example:
        print(EXAMPLE, end="")
        return 0
    problem = _problem(args)
    targets = _stream_targets(args)  # a bad --period or --export is refused before planning
    out = _out_dir(args)
    targets = [out / "trajectory.csv"] + [t if t.is_absolute() else out / t for t in targets]
    check = not args.no_toppra and problem.toppra_check
    progress = Progress(5 if check else 4)
    progress(f"loading robot {robot_label(problem.robot)!r} and the path")
    robot, path, ik = load_robot_and_path(problem)
    progress(f"planning with N = {problem.options.num_points} ({problem.options.solver})")
    extra = {"problem": problem.as_dict()}
    if ik is not None:
        extra["ik"] = {"max_position_error_m": ik.max_position_error,
                       "max_orientation_error_rad": ik.max_orientation_error}
    result = _plan_or_report(robot, path, problem, out, extra)
    if result is None:
        return 3
    print(result, file=sys.stderr)
    if problem.duration is not None:
        print(_duration_line(result), file=sys.stderr)
    progress(f"writing {out}/result.json, the stream every {args.period:g} s (trajectory.csv"
             f"{''.join(', ' + str(t) for t in targets[1:])}) and plots")
    result.write_json(out / "result.json", **extra)
    stream_check = result.verify_stream(args.period)  # a period longer than the plan: exit 2
    extra["stream_check"] = stream_check.as_dict()
    print(stream_check, file=sys.stderr)
    result.write_json(out / "result.json", **extra)
    if check:
        progress("cross-checking with Drake's Toppra (friction off, same grid and limits)")
        try:
            comparison = compare_with_toppra(robot, path, result)
            extra["toppra"] = comparison.as_dict()
            print(comparison.line(), file=sys.stderr)
        except PlanningError as e:  # the plan itself stands; the cross-check could not be made
            extra["toppra"] = {"error": str(e)}
            print(f"Drake Toppra cross-check failed: {e}", file=sys.stderr)
        result.write_json(out / "result.json", **extra)
    plot_plan(result, robot, out, label=_label(problem))
    try:
        for target in targets:
            target.parent.mkdir(parents=True, exist_ok=True)
            result.write_trajectory(target, args.period)
    except ValueError as e:  # the stream is refused (its finite differences break a limit)
        print(f"drake-topt: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 3
    if not stream_check.passed:
        print(f"drake-topt: warning: the stream every {args.period:g} s fails its check: "
              + "; ".join(repr(c) for c in stream_check.failures()), file=sys.stderr)
    progress(f"done: t_f = {result.traversal_time:.4f} s, verification "
             f"{'passed' if result.verification.passed else 'FAILED'}, stream "
             f"{'passed' if stream_check.passed else 'FAILED'}")
    return 0 if result.verification.passed and stream_check.passed else 3


def _duration_line(result) -> str:
    """One line on a plan of a given duration: its objective and torque reserve."""
    reserve = result.torque_reserve
    return (f"duration {result.traversal_time:.6g} s (time-optimal "
            f"{result.options['minimum_duration']:.6g} s), objective "
            f"{result.options['objective']} = {result.objective_value:.6g}, torque reserve "
            + ("n/a" if reserve is None else f"{100 * reserve:.2f} %"))


def _stream_targets(args) -> list:
    """The ``--export`` files as paths (relative ones are taken in ``--out`` by the caller), after
    checking ``--period`` and the formats."""
    from drake_topt.stream import export_format, period_ns

    period_ns(args.period, "--period")
    targets = []
    for name in args.export:
        export_format(name)
        targets.append(Path(name))
    return targets


def cmd_simulate(args) -> int:
    import dataclasses

    from drake_topt.problem_file import load_robot_and_path, robot_label
    from drake_topt.plotting import plot_simulation
    from drake_topt.simulation import simulate
    from drake_topt.simulation.runner import default_drive

    from drake_topt.systems.step_loader import compile_in_background

    problem = _problem(args)
    out = _out_dir(args)
    compile_in_background()  # the simulator's step compiles (if it must) while the plan is made
    progress = Progress(4)
    progress(f"loading robot {robot_label(problem.robot)!r} and the path")
    robot, path, _ = load_robot_and_path(problem)
    drive = default_drive(robot)
    if args.servo_rate is not None:
        drive = dataclasses.replace(drive, servo_rate=args.servo_rate)
    drive.resolved(robot)  # a bad drive is refused before the plan is computed
    progress(f"planning with N = {problem.options.num_points}")
    result = _plan_or_report(robot, path, problem, out, {"problem": problem.as_dict()})
    if result is None:
        return 3
    label = _label(problem)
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

    from drake_topt.robot import BUNDLED_MODELS

    robot = args.robot or "m16ib"
    if robot not in BUNDLED_MODELS:
        raise ValueError(f"unknown robot {robot!r}: the study runs on a bundled model "
                         f"({', '.join(sorted(BUNDLED_MODELS))})")
    run_study(robot=robot, out_dir=_out_dir(args), num_points=args.num_points,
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
        p.add_argument("--robot", default=None,
                       help="bundled robot (m16ib, puma560) or a model file")
        p.add_argument("--num-points", type=int, default=None, help="grid size N")
        if problem:
            p.add_argument("--jerk-limits", type=float, nargs="+", default=None, metavar="J",
                           help="hard joint jerk limits, rad/s^3 (one number, or one per joint)")
            p.add_argument("--waypoints", default=None, metavar="CSV",
                           help="joint waypoints, rad, one row per waypoint (replaces the "
                                "problem's path; default for a model file: 4 postures in the "
                                "middle of the joint ranges)")

    def duration_options(p):
        from drake_topt.options import OBJECTIVE_NAMES

        p.add_argument("--duration", type=float, default=None, metavar="S",
                       help="plan a motion that takes exactly S seconds (at least the "
                            "time-optimal time), minimizing --objective")
        p.add_argument("--objective", default=None, choices=OBJECTIVE_NAMES,
                       help="with --duration: jerk (total jerk) or torque_reserve (the largest "
                            "fraction of the torque limits used); without: segment (time, the "
                            "default) or paper")

    p = sub.add_parser("plan", help="plan a time-optimal trajectory and verify it")
    common(p)
    p.add_argument("--solver", default=None, help="clarabel (default) or scs")
    duration_options(p)
    p.add_argument("--smooth", action="store_true",
                   help="the paper's Section V: acceleration ramps and total-jerk penalty")
    p.add_argument("--no-toppra", action="store_true", help="skip the Drake Toppra cross-check")
    p.add_argument("--period", type=float, default=DEFAULT_PERIOD,
                   help="period of the setpoint stream, s: trajectory.csv and every --export file "
                        "hold the plan at exactly t_k = k * period, checked against the plan's "
                        f"limits (result.json: stream_check; default {DEFAULT_PERIOD:g})")
    p.add_argument("--export", action="append", default=[], metavar="FILE",
                   help="also write the stream to FILE, the format by suffix: .csv, .npz, .json "
                        "or .yaml (the last two: ROS 2 trajectory_msgs/JointTrajectory fields); "
                        "a relative FILE goes in the --out directory; repeatable")
    p.add_argument("--print-example", action="store_true",
                   help="print a problem file that sets every field, and exit")
    p.set_defaults(func=cmd_plan)

    def simulation_options(p):
        p.add_argument("--max-wall-time", type=float, default=DEFAULT_MAX_WALL_TIME,
                       help="stop a simulation after this many wall-clock seconds (default "
                            f"{DEFAULT_MAX_WALL_TIME:g})")
        p.add_argument("--no-meshcat", action="store_true", help="skip the HTML recording(s)")

    p = sub.add_parser("simulate", help="plan, then simulate on the flexible-joint robot")
    common(p)
    p.add_argument("--solver", default=None)
    duration_options(p)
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

    from drake_topt.batch.cli import add_batch_parser

    add_batch_parser(sub)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line each, without the source line that Python would echo."""
    print(f"drake-topt: warning: {message}", file=sys.stderr if file is None else file)


def main(argv=None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    if getattr(args, "num_points", None) is None and args.command == "paper":
        args.num_points = 1200
    shown = warnings.showwarning
    warnings.showwarning = _one_line_warning
    try:
        return args.func(args)
    except (ValueError, OSError) as e:  # every user error of the library is a ValueError
        text = " ".join(str(e).split())
        print(f"drake-topt: error: {text}", file=sys.stderr)
        return 2
    finally:
        warnings.showwarning = shown


if __name__ == "__main__":
    sys.exit(main())
