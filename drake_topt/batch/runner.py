"""``plan_many``: many plans on a Dask cluster (a laptop's ``LocalCluster`` or a real one).

Each task is one :func:`drake_topt.plan` call on a worker. What travels: the robot as a
:class:`~drake_topt.robot.RobotSpec` or a loaded ``Robot``'s pickle (built once
per worker process and cached),
the path as its polynomial data, the options as a dict; back comes a compact plan (grid arrays,
timings, verification, solver statistics, options, the time law), rebuilt into a full
:class:`~drake_topt.result.PlanResult` on the caller's side, or the error the task raised. A failed
task never sinks the batch.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import logging
import os
import socket
import sys
import time
import uuid
import warnings

from drake_topt.batch.description import (as_description, build_count, cached_robot,
                                          description_size)
from drake_topt.batch.transport import (decode_error, decode_path, decode_result, encode_error,
                                        encode_path, encode_result)
from drake_topt.stream import period_ns

__all__ = ["PlanTask", "PlanOutcome", "plan_many", "plan_iter", "STATUSES", "require_distributed",
           "local_cluster", "outcome_of_error"]

#: Outcome statuses: ``ok`` (a plan that passed its dense verification, and its stream check
#: when it has a stream), ``infeasible`` (:class:`~drake_topt.errors.InfeasiblePathError`),
#: ``failed`` (another :class:`~drake_topt.errors.PlanningError`, e.g. the solver failed, or a plan
#: whose verification or stream check failed), ``error`` (anything else: bad input, a path that
#: cannot travel, a bug).
STATUSES = ("ok", "infeasible", "failed", "error")

#: Descriptions whose model text is longer than this (bytes) are scattered to the cluster once.
SCATTER_BYTES = 1024


def require_distributed():
    """Import ``distributed``, or say how to install it.

    Raises:
        ImportError: Dask's distributed scheduler is not installed (naming the extra to install).
    """
    try:
        import distributed
    except ImportError as e:
        raise ImportError("batch planning runs on Dask: pip install drake_topt[batch] (installs "
                          f"dask[distributed]); the import failed with: {e}") from e
    return distributed


@dataclasses.dataclass(frozen=True, eq=False)
class PlanTask:
    """One planning problem of a batch.

    Attributes:
        path: a :class:`~drake_topt.path.JointPath` (or a pydrake ``PiecewisePolynomial`` h(u)).
        options: keyword arguments of :func:`drake_topt.plan` for this task; they override the
            batch's common ``plan_options``.
        robot: this task's robot (a description, model string or ``Robot``), e.g. for payload
            sweeps; ``None``: the batch's robot.
        name: a label for reports (default ``task_<index>``).
        period: s, the period of this task's setpoint stream (:mod:`drake_topt.stream`);
            ``None``: the batch's ``period``.
        exports: file names (the format by suffix: ``.csv``, ``.npz``, ``.json``, ``.yaml``)
            that the worker writes this task's stream to, returned as
            :attr:`PlanOutcome.files`; added to the batch's ``exports``.
    """

    path: object
    options: dict = dataclasses.field(default_factory=dict)
    robot: object = None
    name: str | None = None
    period: float | None = None
    exports: tuple = ()


@dataclasses.dataclass(frozen=True, eq=False)
class PlanOutcome:
    """What became of one task, in the batch's input order.

    Attributes:
        index: position of the task in the input.
        name: the task's label.
        status: one of :data:`STATUSES`.
        result: the :class:`~drake_topt.result.PlanResult` (also for a plan whose verification
            failed, and for an error that carries one as ``.result``), else ``None``.
        error: the exception the task raised (its class as on the worker, the worker's traceback
            as ``error.remote_traceback``), else ``None``.
        timings: wall times in s: ``queued`` (submitted until the worker started it),
            ``worker`` (inside the worker: robot lookup, path decoding, ``plan``, encoding),
            ``robot_build`` (0 when the worker had the robot cached), ``plan`` (the plan's own
            ``total``), ``returned`` (worker finished until the caller had rebuilt the result),
            ``round_trip`` (submitted until rebuilt), ``overhead`` (``round_trip - queued -
            plan``: serialization, transfer, scheduling, robot lookup); CPU times ``worker_cpu``
            (the worker process's during the task, its event loop included) and ``caller_cpu``
            (rebuilding the result on the caller).
            Cross-process times use wall clocks: exact on one machine, as good as the clock sync
            on a cluster.
        worker: ``host:pid`` of the process that ran it.
        warnings: warnings the task raised on the worker (also re-issued to the caller).
        stream_check: for a task with a stream (a ``period`` or ``exports``), the
            :class:`~drake_topt.stream.StreamCheck` of its plan's stream, made on the worker; else
            None. A plan whose stream fails its check, or is refused, is ``failed`` (a refusal's
            ``ValueError`` is the ``error``, the plan still the ``result``).
        files: export file name -> its bytes, ``result.write_trajectory(name, period)`` made on
            the worker (sampling is the costliest part of writing a result); empty without
            exports, or when the stream was refused.
        skipped: True for a task that was not planned in this call (``skip=`` said so, or
            ``out_dir=`` holds its outcome made from the same problem); ``result`` is then None.
        stored: for a task skipped because ``out_dir`` holds it, the stored record
            (:mod:`drake_topt.batch.resume`: ``status``, ``key``, ``summary`` (its summary row),
            ``files``, ``folder``, ...); else None.
    """

    index: int
    name: str
    status: str
    result: object = None
    error: BaseException | None = None
    timings: dict = dataclasses.field(default_factory=dict)
    worker: str = ""
    warnings: tuple = ()
    stream_check: object = None
    files: dict = dataclasses.field(default_factory=dict)
    skipped: bool = False
    stored: dict | None = None

    @property
    def trajectory_csv(self) -> str | None:
        """The text of the ``trajectory.csv`` export (``csv_dt``), else None."""
        data = self.files.get("trajectory.csv")
        return None if data is None else data.decode()

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def unwrap(self):
        """The result, or raise the task's error (a plan that failed verification is returned)."""
        if self.error is not None:
            raise self.error
        return self.result

    def summary(self) -> dict:
        """One row of a batch summary: status, traversal time, dense ratios per family, timings.
        Keys carry their units. A stored outcome (``stored``) gives its stored row."""
        if self.stored is not None and isinstance(self.stored.get("summary"), dict):
            return {**self.stored["summary"], "task": self.name, "index": self.index}
        row = {"task": self.name, "index": self.index, "status": self.status}
        r = self.result
        row["traversal_time [s]"] = r.traversal_time if r is not None else None
        row["verification_passed"] = r.verification.passed if r is not None else None
        if r is not None:
            for name, check in r.verification.checks.items():
                row[f"{name}_ratio [-]"] = check.max_ratio
            row["relaxation_gap [-]"] = r.verification.relaxation_gap
            row["solver_iterations"] = r.solver.iterations
            row["plan_time [s]"] = r.timings["plan"]
        if self.stream_check is not None:
            c = self.stream_check
            row["stream_period [s]"] = c.period
            row["stream_passed"] = c.passed
            worst = c.worst
            row["stream_worst_ratio [-]"] = None if worst is None else worst.max_ratio
            row["stream_worst"] = "" if worst is None else worst.name
        for key in ("worker", "worker_cpu", "robot_build", "queued", "returned", "round_trip",
                    "overhead"):
            if key in self.timings:
                row[f"{key}_time [s]"] = self.timings[key]
        row["worker"] = self.worker
        row["error"] = "" if self.error is None else f"{type(self.error).__name__}: {self.error}"
        return row

    def __repr__(self):
        what = repr(self.result) if self.result is not None and self.error is None else \
            f"{type(self.error).__name__}: {self.error}" if self.error is not None else \
            "skipped" if self.skipped else ""
        return f"PlanOutcome({self.index} {self.name!r}: {self.status}; {what})"


def _status_of(error) -> str:
    from drake_topt.errors import InfeasiblePathError, PlanningError

    if isinstance(error, InfeasiblePathError):
        return "infeasible"
    if isinstance(error, PlanningError):
        return "failed"
    return "error"


def run_task(payload: dict) -> dict:
    """The worker's side of one task (module level, so Dask ships it by reference).

    Never raises (an exception comes back as data). ``payload``: ``description``
    (a :class:`~drake_topt.robot.RobotSpec` or a robot's pickle), ``path`` (:func:`encode_path` data), ``options`` (dict).
    """
    from drake_topt.planner import plan

    start, cpu = time.time(), time.process_time()
    envelope = {"start": start, "worker": f"{socket.gethostname()}:{os.getpid()}",
                "robot_build": 0.0, "warnings": []}
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            before = build_count(payload["description"])
            t0 = time.perf_counter()
            robot = cached_robot(payload["description"])
            if build_count(payload["description"]) != before:
                envelope["robot_build"] = time.perf_counter() - t0
            path = decode_path(payload["path"])
            result = plan(robot, path, **payload["options"])
        envelope["warnings"] = [(w.category.__module__, w.category.__qualname__, str(w.message))
                                for w in caught]
        envelope["status"] = "ok" if result.verification.passed else "failed"
        envelope["result"] = encode_result(result)
        stream = payload.get("stream")
        if stream is not None:
            check = result.verify_stream(stream["period"])
            envelope["stream_check"] = check
            if not check.passed:
                envelope["status"] = "failed"
            envelope["files"] = _export_bytes(result, stream["period"], stream["files"])
    except Exception as e:  # noqa: BLE001 - every task failure becomes an outcome
        # A stream refused after the plan keeps the plan (the result) and fails the task.
        envelope["status"] = "failed" if "result" in envelope else _status_of(e)
        envelope["error"] = encode_error(e)
    envelope["cpu"] = time.process_time() - cpu
    envelope["end"] = time.time()
    return envelope


def _export_bytes(result, period, names) -> dict:
    """name -> the bytes of ``result.write_trajectory(name, period)`` (written where the plan was
    made; the format by each name's suffix)."""
    import tempfile
    from pathlib import Path

    files = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i, name in enumerate(names):
            target = Path(tmp) / f"{i}{Path(name).suffix}"
            files[name] = result.write_trajectory(target, period).read_bytes()
    return files


def _reissue(records, label):
    import importlib

    for module, qualname, message in records:
        try:
            category = getattr(importlib.import_module(module), qualname)
        except (ImportError, AttributeError):
            category = UserWarning
        warnings.warn(f"{label}: {message}", category, stacklevel=3)


def _outcome(index, name, envelope, path, submitted) -> PlanOutcome:
    cpu = time.thread_time()
    result = decode_result(envelope["result"], path) if "result" in envelope else None
    error = decode_error(envelope["error"], path) if "error" in envelope else None
    cpu = time.thread_time() - cpu
    if error is not None and result is None:
        result = getattr(error, "result", None)
    done = time.time()
    plan_time = result.timings["total"] if result is not None else 0.0
    queued = max(envelope["start"] - submitted, 0.0)
    timings = {"queued": queued, "worker": envelope["end"] - envelope["start"],
               "robot_build": envelope["robot_build"], "plan": plan_time,
               "returned": done - envelope["end"], "round_trip": done - submitted,
               "worker_cpu": envelope["cpu"], "caller_cpu": cpu}
    timings["overhead"] = timings["round_trip"] - queued - plan_time
    _reissue(envelope["warnings"], name)
    return PlanOutcome(index=index, name=name, status=envelope["status"], result=result,
                       error=error, timings=timings, worker=envelope["worker"],
                       warnings=tuple(m for _, _, m in envelope["warnings"]),
                       stream_check=envelope.get("stream_check"),
                       files=envelope.get("files") or {})


def outcome_of_error(index, name, error) -> PlanOutcome:
    """The outcome of a task that raised ``error`` before or instead of running."""
    return PlanOutcome(index=index, name=name, status=_status_of(error), error=error)


def plan_many(robot, paths=None, *, tasks=None, client=None, workers: int | None = None,
              progress=None, period: float | None = None, exports=(),
              csv_dt: float | None = None, skip=None, out_dir=None, dashboard=False,
              **plan_options) -> list:
    """Plan many paths (or a sweep of option sets) on a Dask cluster; one outcome per task.

    Two forms::

        outcomes = plan_many(robot, paths, num_points=800, jerk_weight=0.0)
        outcomes = plan_many(robot, tasks=[PlanTask(path, {"torque_upper": 0.8 * tau}), ...],
                             num_points=800)

    Args:
        robot: the robot: a :class:`~drake_topt.robot.RobotSpec`, a model
            string (bundled name, URDF path or text), or a loaded ``Robot`` as it is (from a
            file, URDF text, a bundled model or a description, overrides included: it travels
            as its pickle). Workers build it once and cache it; the plant never travels.
        paths: a sequence of :class:`~drake_topt.path.JointPath` (or ``PiecewisePolynomial``).
        tasks: instead of ``paths``, a sequence of :class:`PlanTask`, each with its own options
            (over ``plan_options``) and optionally its own robot.
        client: a ``distributed.Client`` to run on; ``None`` starts a ``LocalCluster`` of
            ``workers`` processes with one thread each (Drake and Clarabel are CPU-bound; default
            ``os.cpu_count()``), listening on 127.0.0.1 only, and closes it afterwards. Give your
            own cluster's workers one thread each too (``--nthreads 1``): a worker records its
            task's warnings with ``warnings.catch_warnings``, which threads of one process would
            share.
        workers: worker processes of the ``LocalCluster`` (only with ``client=None``).
        progress: optional callable ``progress(done, total, outcome)``, called on the caller's
            side as each task completes (in completion order; skipped tasks first).
        period: s; when given (or with ``exports``), each worker also checks its plan's setpoint
            stream at this period (default 0.001 s with ``exports``; a task's own ``period``
            overrides it): :attr:`PlanOutcome.stream_check`.
        exports: file names (format by suffix, :mod:`drake_topt.stream`) every worker writes its
            stream to, returned as bytes in :attr:`PlanOutcome.files` (with each task's own
            ``exports``).
        csv_dt: the old form of ``period=csv_dt, exports=["trajectory.csv"]`` (the text is
            ``PlanOutcome.trajectory_csv``).
        skip: optional callable ``skip(task) -> bool | PlanOutcome``, asked for each
            :class:`PlanTask` (``paths`` become ``PlanTask(path)``) before it is sent: a false
            value plans the task; a :class:`PlanOutcome` (e.g. one you stored) is returned in
            its place (index and name set to the task's, ``skipped=True``); another true value
            returns ``PlanOutcome(status="skipped", skipped=True)`` (no result).
        out_dir: a folder (or a :class:`drake_topt.batch.resume.OutcomeStore`): each outcome is
            written there as it completes, whole and atomically, to ``out_dir/<task name>/``
            (``result.json``, the export files, ``error.json`` for a task that raised, and
            ``outcome.json``, the record with the task's key), so an interrupted batch loses no
            finished task; a task whose folder holds an outcome made from the same problem
            (same key: path data, ``plan()`` keywords, stream, robot recipe, the robot model
            file's content, drake_topt and Drake versions; :func:`drake_topt.batch.resume.
            task_key`) is not planned: its outcome is the stored one (``skipped=True``,
            ``result`` None, ``stored`` the record). Task names become folder names (other
            characters as ``_``) and must stay distinct; ``result.json``, ``error.json`` and
            ``outcome.json`` cannot be export names.
        dashboard: for the ``LocalCluster`` that ``client=None`` starts: ``False`` (default)
            serves no dashboard (Dask's health and metrics routes still listen on 127.0.0.1, on
            a free port); ``True`` serves it on 127.0.0.1 on a free port; a ``"host:port"``
            string there (``":8787"`` listens on every interface: your choice). The dashboard's
            address is printed on stderr when it starts (the pages need ``bokeh``).
        **plan_options: keyword arguments of :func:`drake_topt.plan` common to all tasks.

    Returns:
        list of :class:`PlanOutcome` in input order: the ``PlanResult`` (identical to a serial
        ``plan`` call) or the error each task raised. For batches whose results do not fit in
        the caller's memory together, :func:`plan_iter` hands them out one at a time.

    Raises:
        ValueError: both or neither of ``paths`` and ``tasks``, a task that is not a
            ``PlanTask``, a bad ``workers``/``client``/``robot``/``skip``/``out_dir``/
            ``dashboard``, or (with ``out_dir``) two tasks named for one folder.
        ImportError: Dask is not installed (``pip install drake_topt[batch]``).
        OSError: ``out_dir`` cannot be written.
    """
    stream = plan_iter(robot, paths, tasks=tasks, client=client, workers=workers, period=period,
                       exports=exports, csv_dt=csv_dt, skip=skip, out_dir=out_dir,
                       dashboard=dashboard, **plan_options)
    outcomes = [None] * stream.total
    for done, outcome in enumerate(stream, 1):
        outcomes[outcome.index] = outcome
        if progress is not None:
            progress(done, stream.total, outcome)
    return outcomes


class _OutcomeStream:
    """The iterator of :func:`plan_iter`: ``total`` is the number of tasks, ``skipped`` the
    number that are not planned (their outcomes come first, after those that could not be
    sent), ``planned = total - skipped``."""

    def __init__(self, total, generator, skipped=0):
        self.total = total
        self.skipped = skipped
        self.planned = total - skipped
        self._generator = generator

    def __iter__(self):
        return self

    def __next__(self):
        return next(self._generator)

    def close(self):
        """Stop early: cancels what has not run and closes a cluster of plan_iter's own."""
        self._generator.close()


def plan_iter(robot, paths=None, *, tasks=None, client=None, workers: int | None = None,
              period: float | None = None, exports=(), csv_dt: float | None = None,
              skip=None, out_dir=None, dashboard=False, **plan_options):
    """:func:`plan_many` as an iterator of :class:`PlanOutcome` in completion order.

    Args:
        robot, paths, tasks, client, workers, period, exports, csv_dt, plan_options: as
            :func:`plan_many` (checked at the call, before any task runs).
        skip: as :func:`plan_many`: ``skip(task) -> bool | PlanOutcome``, asked at the call.
        out_dir: as :func:`plan_many`: each outcome is written to its task's folder before it
            is handed out (a batch stopped early keeps every outcome handed out so far); the
            stored outcomes are looked up at the call.
        dashboard: as :func:`plan_many`.

    The outcomes of tasks that could not be sent (e.g. a path that cannot travel) come first,
    then the skipped ones. The iterator's ``total`` is the number of tasks, ``skipped`` the
    number not planned; a ``LocalCluster`` of its own lives until the iterator is exhausted
    or closed.
    """
    from drake_topt.batch.resume import RESERVED, OutcomeStore, folder_name, task_key

    distributed = require_distributed()
    if (paths is None) == (tasks is None):
        raise ValueError("give either paths or tasks (a list of PlanTask), not both or neither")
    if paths is not None:
        if isinstance(paths, (str, bytes)) or not hasattr(paths, "__iter__"):
            raise ValueError(f"paths must be a sequence of JointPath, got {type(paths).__name__}")
        tasks = [PlanTask(p) for p in paths]
    else:
        tasks = list(tasks)
        for i, t in enumerate(tasks):
            if not isinstance(t, PlanTask):
                raise ValueError(f"tasks[{i}] must be a PlanTask, got {type(t).__name__}")
    if workers is not None:
        if client is not None:
            raise ValueError("workers sizes the LocalCluster that plan_many starts; with a client "
                             "the cluster is already sized")
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    if client is not None and not isinstance(client, distributed.Client):
        raise ValueError(f"client must be a distributed.Client, got {type(client).__name__}")
    _dashboard_address(dashboard)
    if dashboard not in (False, None) and client is not None:
        raise ValueError("dashboard is for the LocalCluster that plan_many starts; a client's "
                         "cluster serves its own")
    if skip is not None and not callable(skip):
        raise ValueError(f"skip must be a callable skip(task) or None, got {skip!r}")
    if csv_dt is not None:
        if isinstance(csv_dt, bool) or not isinstance(csv_dt, (int, float)) \
                or not 0 < csv_dt < float("inf"):
            raise ValueError(f"csv_dt must be a time step > 0 in s, or None; got {csv_dt!r}")
        if period is not None:
            raise ValueError("csv_dt is the old name of period: give one of them")
        period, exports = csv_dt, ("trajectory.csv", *_names(exports, "exports"))
    if period is not None:
        period_ns(period, "period")
    exports = _names(exports, "exports")
    default_robot = as_description(robot)
    store = None
    if out_dir is not None:
        if isinstance(out_dir, OutcomeStore):
            store = out_dir
        elif isinstance(out_dir, (str, os.PathLike)):
            store = OutcomeStore(out_dir)
        else:
            raise ValueError(f"out_dir must be a folder or an OutcomeStore, got "
                             f"{type(out_dir).__name__}")
        folders = {}
        for i, task in enumerate(tasks):
            name = task.name or f"task_{i:03d}"
            folder = folder_name(name)
            if folder in folders:
                raise ValueError(f"out_dir: the tasks {folders[folder]!r} and {name!r} "
                                 f"(tasks[{i}]) would share the folder {folder!r}: give them "
                                 "distinct names")
            folders[folder] = name
    descriptions, model_digests = {}, {}
    local, skipped, payloads, keys = [], [], {}, {}
    for i, task in enumerate(tasks):
        name = task.name or f"task_{i:03d}"
        if skip is not None:
            said = skip(task)
            if said:
                skipped.append(dataclasses.replace(said, index=i, name=name, skipped=True)
                               if isinstance(said, PlanOutcome) else
                               PlanOutcome(index=i, name=name, status="skipped", skipped=True))
                continue
        try:
            if not isinstance(task.options, dict):
                raise ValueError(f"the options of task {name!r} must be a dict, got "
                                 f"{type(task.options).__name__}")
            stream = _task_stream(task, name, period, exports)
            if store is not None and stream is not None:
                taken = sorted(set(stream["files"]) & set(RESERVED))
                if taken:
                    raise ValueError(f"task {name!r} exports to {taken}, a name its folder in "
                                     "out_dir uses itself")
            desc = default_robot if task.robot is None else as_description(task.robot)
            desc = descriptions.setdefault(desc.key, desc)
            path, data = encode_path(task.path)
        except ValueError as e:
            local.append(outcome_of_error(i, name, e))
            continue
        options = {**plan_options, **task.options}
        if store is not None:
            key, inputs = task_key(desc, data, options, stream, cache=model_digests,
                                   robot=robot if task.robot is None else task.robot)
            record = store.lookup(name, key)
            if record is not None:
                skipped.append(PlanOutcome(index=i, name=name, status=record["status"],
                                           worker=record.get("worker", ""), skipped=True,
                                           stored=store.stored(name, record)))
                continue
            keys[i] = (key, inputs)
        payloads[i] = (name, path, {"description": desc, "path": data, "stream": stream,
                                    "options": options})
    generator = _stream(local, skipped, payloads, client, workers, distributed, store, keys,
                        dashboard)
    return _OutcomeStream(len(tasks), generator, skipped=len(skipped))


def _names(exports, what) -> tuple:
    """Export file names, checked (strings with a known suffix)."""
    from drake_topt.stream import export_format

    if isinstance(exports, str) or not hasattr(exports, "__iter__"):
        raise ValueError(f"{what} must be a sequence of file names, got {exports!r}")
    exports = tuple(exports)
    for name in exports:
        if not isinstance(name, str):
            raise ValueError(f"{what} must be file names (str), got {name!r}")
        export_format(name)
    return exports


def _task_stream(task, name, period, exports):
    """The stream a worker makes for ``task`` ({period, files}) or None (none asked for)."""
    from drake_topt.stream import DEFAULT_PERIOD

    files = exports + _names(task.exports, f"the exports of task {name!r}")
    if task.period is not None:
        period_ns(task.period, f"the period of task {name!r}")
        period = task.period
    if period is None and not files:
        return None
    return {"period": DEFAULT_PERIOD if period is None else float(period),
            "files": tuple(dict.fromkeys(files))}


def _stream(local, skipped, payloads, client, workers, distributed, store, keys, dashboard):
    for outcome in local:
        if store is not None:
            store.write(outcome)
        yield outcome
    yield from skipped
    if not payloads:
        return
    with contextlib.ExitStack() as stack:
        if client is None:
            stack.enter_context(_quiet_dask())
            client = stack.enter_context(local_cluster(workers, dashboard=dashboard))
        # Closed before the cluster: cancels what has not run when the iterator is closed.
        outcomes = stack.enter_context(contextlib.closing(_run(client, distributed, payloads)))
        for outcome in outcomes:
            if store is not None:
                store.write(outcome, *keys.get(outcome.index, (None, None)))
            yield outcome


@contextlib.contextmanager
def _quiet_dask():
    """Keep the scheduler's and nannies' INFO lines (start, stop) off the caller's log while
    plan_many runs its own cluster (pydrake's logging setup gives the root logger a handler)."""
    logger = logging.getLogger("distributed")
    level = logger.level
    logger.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        logger.setLevel(level)


#: Where the LocalCluster that plan_many starts listens: this machine only.
LOCAL_HOST = "127.0.0.1"


def _dashboard_address(dashboard) -> str | None:
    """The dashboard address of ``dashboard`` (False, True or "host:port"); None: no dashboard.

    Raises:
        ValueError: anything else.
    """
    if dashboard is False or dashboard is None:
        return None
    if dashboard is True:
        return f"{LOCAL_HOST}:0"
    if isinstance(dashboard, str) and ":" in dashboard:
        return dashboard
    raise ValueError(f"dashboard must be False, True or a 'host:port' address, got "
                     f"{dashboard!r}")


@contextlib.contextmanager
def local_cluster(workers: int | None = None, *, dashboard=False):
    """A ``distributed.Client`` on a fresh ``LocalCluster`` of ``workers`` processes (default
    ``os.cpu_count()``) with one thread each, closed on exit. Scheduler, nannies and workers
    listen on 127.0.0.1 only.

    Args:
        workers: worker processes.
        dashboard: ``False`` (default): no dashboard (Dask's health and metrics routes listen on
            127.0.0.1 on a free port); ``True``: the dashboard on 127.0.0.1 on a free port; a
            ``"host:port"`` string: there. Its link is printed on stderr (and logged on
            ``drake_topt.batch``) when it starts.
    """
    distributed = require_distributed()
    address = _dashboard_address(dashboard)
    with distributed.LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                  processes=True, host=LOCAL_HOST,
                                  dashboard_address=address or f"{LOCAL_HOST}:0",
                                  scheduler_kwargs={"dashboard": address is not None}) as cluster, \
            distributed.Client(cluster) as client:
        if address is not None:
            message = f"Dask dashboard: {client.dashboard_link}"
            if importlib.util.find_spec("bokeh") is None:
                message += " (its pages need bokeh: pip install bokeh)"
            logging.getLogger("drake_topt.batch").info(message)
            print(f"drake_topt.batch: {message}", file=sys.stderr, flush=True)
        yield client


def _run(client, distributed, payloads):
    """Submit every payload, yield the outcomes as they complete, release each result."""
    batch = uuid.uuid4().hex[:8]
    # A description carrying URDF text goes to the cluster once, not with every task.
    shared = {}
    for _, _, payload in payloads.values():
        desc = payload["description"]
        if description_size(desc) > SCATTER_BYTES and desc.key not in shared:
            shared[desc.key] = client.scatter(desc, hash=False)
    futures, meta = [], {}
    for i, (name, path, payload) in payloads.items():
        if payload["description"].key in shared:
            payload = {**payload, "description": shared[payload["description"].key]}
        fut = client.submit(run_task, payload, key=f"drake_topt-plan-{batch}-{i}", pure=False)
        futures.append(fut)
        meta[fut.key] = (i, name, path, time.time())
    try:
        for fut in distributed.as_completed(futures):
            i, name, path, submitted = meta.pop(fut.key)
            try:
                outcome = _outcome(i, name, fut.result(), path, submitted)
            except Exception as e:  # noqa: BLE001 - a worker lost, a result that cannot be rebuilt
                outcome = outcome_of_error(i, name, e)
            fut.release()
            yield outcome
    finally:
        if meta:  # stopped early: drop what has not run
            client.cancel([f for f in futures if f.key in meta])


def progress_line(stream=None):
    """A ``progress`` callback for :func:`plan_many`: one line per finished task on stderr."""
    stream = stream or sys.stderr
    t0 = time.perf_counter()

    def report(done, total, outcome):
        r = outcome.result
        what = f"t_f = {r.traversal_time:.4f} s" if r is not None and outcome.error is None \
            else (f"{type(outcome.error).__name__}: {str(outcome.error).splitlines()[0][:100]}"
                  if outcome.error is not None else "")
        print(f"[{done}/{total}] {time.perf_counter() - t0:7.1f} s  {outcome.name}: "
              f"{outcome.status}  {what}", file=stream, flush=True)

    return report
