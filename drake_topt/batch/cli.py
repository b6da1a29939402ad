"""``drake-topt batch TASKS.yaml --out DIR [--resume] [--scheduler ADDRESS] [--workers N]
[--dashboard]``.

Writes, for each task, ``DIR/<task>/result.json`` (with the ``stream_check`` of its setpoint
stream), ``trajectory.csv`` (the stream at the task's ``period``, default 0.001 s, as ``drake-topt
plan`` does) and the task's ``export`` files (``error.json`` for a task that raised), and
``outcome.json`` (the record: the task's key, status and summary row), and ``DIR/summary.csv``
and ``DIR/summary.json``: task, status, traversal time, dense ratios per constraint family, the
stream check, timings (units in the column names). The streams are sampled and written on the
workers. Each task's folder is written whole as soon as the task completes (staged next to it,
then renamed into place), so an interrupted batch (Ctrl-C, a killed process) loses no finished
task: ``--resume`` then skips every task whose folder holds an outcome made from the same problem
(path, options, stream, robot and the content of its model file, drake_topt and Drake versions:
:mod:`drake_topt.batch.resume`) and plans the rest. Without ``--resume`` every task is planned
and its folder replaced (a note says how many were there). Progress: one line per planned task
on stderr. Exit status 0 when every task is ``ok``, 3 when some are not (their rows say why), 2
for a bad tasks file or command line, 130 when interrupted.
"""

from __future__ import annotations

import csv
import dataclasses
import io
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
    p.add_argument("--resume", action="store_true",
                   help="skip the tasks whose results in --out were made from the same problem "
                        "(same path, options, robot model file and package versions); plan the "
                        "rest")
    p.add_argument("--scheduler", default=None,
                   help="address of a running Dask scheduler (tcp://host:8786); default: a "
                        "LocalCluster on this machine")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the LocalCluster (default: one per CPU)")
    p.add_argument("--dashboard", action="store_true",
                   help="serve the LocalCluster's Dask dashboard on 127.0.0.1 (a free port, "
                        "printed); default: none")
    p.set_defaults(func=cmd_batch)


def cmd_batch(args) -> int:
    from drake_topt.batch.resume import OutcomeStore
    from drake_topt.batch.runner import PlanTask, outcome_of_error, plan_iter, progress_line, \
        require_distributed
    from drake_topt.batch.tasks_file import load_tasks_file
    from drake_topt.problem_file import load_path
    from drake_topt.robot import robot_spec

    if args.scheduler is not None and args.workers is not None:
        raise ValueError("--workers sizes the local cluster; with --scheduler the cluster is "
                         "already sized")
    if args.scheduler is not None and getattr(args, "dashboard", False):
        raise ValueError("--dashboard is the local cluster's; a scheduler given with "
                         "--scheduler serves its own")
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
    resume = bool(getattr(args, "resume", False))
    store = OutcomeStore(out, resume=resume, extra={"task_file": str(args.tasks)})
    if not resume:
        held = store.held([entry.name for entry in batch])
        if held:
            print(f"drake-topt: note: {out} holds the results of {len(held)} of these "
                  f"{len(batch)} tasks; planning every task again and replacing them (--resume "
                  "skips those made from the same problem)", file=sys.stderr)

    # A task whose path or robot cannot be loaded is reported as such; the others run. Each
    # outcome is stored as it arrives (plan_iter writes it) and dropped (only its row is kept).
    rows = [None] * len(batch)
    tasks, index, failed = [], [], []
    for i, entry in enumerate(batch):
        try:
            spec = robot_spec(entry.problem.robot)
            path, _ = load_path(entry.problem)
            tasks.append(PlanTask(path, entry.problem.plan_keywords(), robot=spec,
                                  name=entry.name, period=entry.period,
                                  exports=(TRAJECTORY_CSV, *entry.export)))
            index.append(i)
        except ValueError as e:
            outcome = outcome_of_error(i, entry.name, e)
            store.write(outcome)
            failed.append(outcome)
    client = None
    if tasks and args.scheduler is not None:
        try:
            client = distributed.Client(args.scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise ValueError(f"cannot reach the Dask scheduler at {args.scheduler}: "
                             f"{e}") from None
    stream = None
    try:
        if tasks:
            stream = plan_iter(tasks[0].robot, tasks=tasks, client=client, workers=args.workers,
                               out_dir=store, dashboard=bool(getattr(args, "dashboard", False)))
        skipped = 0 if stream is None else stream.skipped
        planned = len(failed) + (0 if stream is None else stream.planned)
        if resume:
            print(f"drake-topt: resume: {skipped} of {len(batch)} tasks are in {out}, made from "
                  f"the same problem: skipped; planning {planned}", file=sys.stderr, flush=True)
        report = progress_line()
        done = 0
        for outcome in failed:
            rows[outcome.index] = outcome.summary()
            done += 1
            report(done, planned, outcome)
        for outcome in stream if stream is not None else ():
            outcome = dataclasses.replace(outcome, index=index[outcome.index])
            rows[outcome.index] = outcome.summary()
            if not outcome.skipped:
                done += 1
                report(done, planned, outcome)
    except KeyboardInterrupt:
        if stream is not None:
            stream.close()
        print(f"drake-topt: interrupted; every finished task is stored in {out}: "
              f"drake-topt batch {args.tasks} --out {out} --resume plans the rest",
              file=sys.stderr)
        return 130
    finally:
        if stream is not None:
            stream.close()
        if client is not None:
            client.close()
    write_summary(rows, out)
    bad = [r for r in rows if r["status"] != "ok"]
    counts = f" ({planned} planned, {skipped} from an earlier run)" if resume else ""
    print(f"{len(rows) - len(bad)}/{len(rows)} tasks ok{counts}; summary in {out}/summary.csv",
          file=sys.stderr)
    return 0 if not bad else 3


def write_outcome(outcome, folder: Path, **extra) -> None:
    """``result.json`` (with the stream check), ``trajectory.csv`` and the other exported files
    of a plan (``outcome.files``, made on the worker; without any, the caller samples
    ``trajectory.csv`` at :data:`CSV_DT` unless the task failed or its stream was checked, i.e.
    refused); ``error.json`` for a task that raised. (In place, file by file: the batch command
    stores each task whole with :class:`drake_topt.batch.resume.OutcomeStore`.)"""
    from drake_topt.batch.resume import write_outcome_files

    write_outcome_files(outcome, folder, sample_csv=CSV_DT, **extra)


def write_summary(rows, out: Path) -> tuple[Path, Path]:
    """``summary.csv`` and ``summary.json`` of a batch from its rows (:meth:`PlanOutcome.summary`,
    one per task; the CSV's columns are the union of the rows' keys), each replaced atomically."""
    from drake_topt.batch.resume import atomic_write_bytes
    from drake_topt.serialization import json_text

    columns = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    out = Path(out)
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=columns, restval="")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_bytes(out / "summary.csv", text.getvalue().encode())
    atomic_write_bytes(out / "summary.json", json_text(rows).encode())
    return out / "summary.csv", out / "summary.json"
