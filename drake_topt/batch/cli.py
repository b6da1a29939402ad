"""``drake-topt batch TASKS.yaml --out DIR [--scheduler ADDRESS] [--workers N]``.

Writes, for each task, ``DIR/<task>/result.json`` (with the ``stream_check`` of its setpoint
stream), ``trajectory.csv`` (the stream at the task's ``period``, default 0.001 s, as ``drake-topt
plan`` does) and the task's ``export`` files (``error.json`` for a task that raised), and
``DIR/summary.csv`` and ``DIR/summary.json``: task, status, traversal time, dense ratios per
constraint family, the stream check, timings (units in the column names). The streams are
sampled and written on the workers. Progress: one line per finished task on stderr. Exit status 0
when every task is ``ok``, 3 when some are not (their rows say why), 2 for a bad tasks file or
command line.
"""

from __future__ import annotations

import csv
import dataclasses
import sys
from pathlib import Path

__all__ = ["add_batch_parser", "cmd_batch", "write_outcome", "write_summary"]

#: Default period of the stream in ``trajectory.csv``, s (as ``drake-topt plan`` writes it).
CSV_DT = 1e-3
#: The stream file every task folder gets.
TRAJECTORY_CSV = "trajectory.csv"


def add_batch_parser(subparsers) -> None:
    """Register the ``batch`` command on ``drake-topt``'s subparsers."""
    p = subparsers.add_parser("batch", help="plan many tasks on Dask (pip install "
                              "drake_topt[batch])", description=__doc__.split("\n\n")[0])
    p.add_argument("tasks", help="tasks YAML file (see drake_topt.batch.tasks_file)")
    p.add_argument("--out", default="out", help="output directory (default: out)")
    p.add_argument("--scheduler", default=None,
                   help="address of a running Dask scheduler (tcp://host:8786); default: a "
                        "LocalCluster on this machine")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the LocalCluster (default: one per CPU)")
    p.set_defaults(func=cmd_batch)


def cmd_batch(args) -> int:
    from drake_topt.batch.runner import PlanTask, outcome_of_error, plan_iter, progress_line, \
        require_distributed
    from drake_topt.batch.tasks_file import load_tasks_file
    from drake_topt.config import load_path
    from drake_topt.robot import robot_spec

    if args.scheduler is not None and args.workers is not None:
        raise ValueError("--workers sizes the local cluster; with --scheduler the cluster is "
                         "already sized")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    try:
        distributed = require_distributed()
    except ImportError as e:
        raise ValueError(str(e)) from None
    batch = load_tasks_file(args.tasks)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is an existing file, not a directory")
    out.mkdir(parents=True, exist_ok=True)

    # A task whose path or robot cannot be loaded is reported as such; the others run. Each
    # outcome is written as it arrives and dropped (only its summary row is kept).
    report = progress_line()
    rows = [None] * len(batch)
    done = 0

    def finish(index, outcome):
        nonlocal done
        outcome = dataclasses.replace(outcome, index=index)
        write_outcome(outcome, out / batch[index].name, task_file=str(args.tasks))
        rows[index] = outcome.summary()
        done += 1
        report(done, len(rows), outcome)

    tasks, index = [], []
    for i, entry in enumerate(batch):
        try:
            spec = robot_spec(entry.problem.robot)
            path, _ = load_path(entry.problem)
            tasks.append(PlanTask(path, entry.problem.plan_keywords(), robot=spec,
                                  name=entry.name, period=entry.period,
                                  exports=(TRAJECTORY_CSV, *entry.export)))
            index.append(i)
        except ValueError as e:
            finish(i, outcome_of_error(i, entry.name, e))
    robot = tasks[0].robot if tasks else None
    if tasks:
        client = None
        if args.scheduler is not None:
            try:
                client = distributed.Client(args.scheduler, timeout="10s")
            except (OSError, TimeoutError) as e:
                raise ValueError(f"cannot reach the Dask scheduler at {args.scheduler}: "
                                 f"{e}") from None
        try:
            for outcome in plan_iter(robot, tasks=tasks, client=client, workers=args.workers):
                finish(index[outcome.index], outcome)
        finally:
            if client is not None:
                client.close()
    write_summary(rows, out)
    bad = [r for r in rows if r["status"] != "ok"]
    print(f"{len(rows) - len(bad)}/{len(rows)} tasks ok; summary in {out}/summary.csv",
          file=sys.stderr)
    return 0 if not bad else 3


def write_outcome(outcome, folder: Path, **extra) -> None:
    """``result.json`` (with the stream check), ``trajectory.csv`` and the other exported files
    of a plan (``outcome.files``, made on the worker; without any, the caller samples
    ``trajectory.csv`` at :data:`CSV_DT` unless the task failed or its stream was checked, i.e.
    refused); ``error.json`` for a task that raised."""
    from drake_topt.serialization import json_text

    folder.mkdir(parents=True, exist_ok=True)
    info = {"task": outcome.name, "status": outcome.status, "batch_timings": outcome.timings,
            "worker": outcome.worker, **extra}
    if outcome.stream_check is not None:
        info["stream_check"] = outcome.stream_check.as_dict()
    if outcome.result is not None:
        outcome.result.write_json(folder / "result.json", **info)
        for name, data in outcome.files.items():
            target = folder / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        if not outcome.files and outcome.stream_check is None and outcome.error is None:
            try:
                outcome.result.write_csv(folder / TRAJECTORY_CSV, CSV_DT)
            except ValueError:  # a stream refused: result.json says why the plan is not ok
                pass
    if outcome.error is not None:
        e = outcome.error
        attributes = {k: v for k, v in vars(e).items() if k not in ("remote_traceback", "result")}
        data = {**info, "error": type(e).__name__, "message": str(e), "attributes": attributes,
                "traceback": getattr(e, "remote_traceback", "")}
        (folder / "error.json").write_text(json_text(data))


def write_summary(rows, out: Path) -> tuple[Path, Path]:
    """``summary.csv`` and ``summary.json`` of a batch from its rows (:meth:`PlanOutcome.summary`,
    one per task; the CSV's columns are the union of the rows' keys)."""
    from drake_topt.serialization import json_text

    columns = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    out = Path(out)
    with open(out / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows(rows)
    (out / "summary.json").write_text(json_text(rows))
    return out / "summary.csv", out / "summary.json"
