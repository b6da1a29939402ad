"""Batch task files (``drake-topt batch TASKS.yaml``): one problem per task, in the problem-file
vocabulary.

Every task is a :class:`~drake_topt.problem_file.PlanProblem` (the fields of a ``drake-topt plan``
problem file: robot, path, boundary speeds, limits, ``options:``) plus a ``name``; ``defaults``
holds the fields common to all tasks, and a task's fields override them, nested ``options``
field by field. Example ``tasks.yaml``::

    robot: m16ib                 # the batch's robot: a bundled name, a model file (relative to
                                 # this file) or a mapping {model: ..., package_map: ..., overrides}
    defaults:                    # problem fields for every task (omitted: the problem defaults)
      options: {num_points: 800}
    tasks:
      - name: pick_a             # folder name of its results (default task_000, task_001, ...)
        waypoints:               # joint waypoints, rad (K x n) ...
          - [0.0, 0.2, -0.1, 0.0, -0.6, 0.0]
          - [0.8, 0.4, 0.1, 0.3, -0.8, 0.5]
          - [1.2, 0.1, -0.2, 0.6, -0.5, 1.0]
        end_slopes: zero         # "" not-a-knot spline, "zero" stationary ends
      - name: place_b
        path_file: paths/b.csv   # ... or a CSV of waypoints, one row each (relative to this file)
        jerk_weight: 0.02
        acceleration_limits: [60, 60, 60, 30, 30, 30]
        acceleration_ramp: !LinearRamp {s_lo: 0.02, s_hi: 0.98}
      - name: place_b_loaded
        path_file: paths/b.csv
        robot: {model: m16ib_payload20.urdf}   # a task's own robot (e.g. a payload sweep)
        options: {num_points: 1200}            # overrides defaults.options.num_points only
        period: 0.004                          # its setpoint stream every 4 ms (default 0.001)
        export: [traj.yaml, traj.npz]          # also written in its folder (or one name)

Besides the problem fields, a task (or ``defaults``) may set ``period``, the period of the task's
setpoint stream in s (:mod:`drake_topt.stream`; default 0.001: the ``trajectory.csv`` of its
folder holds the plan at exactly t_k = k * period, checked against its limits), and ``export``,
one file name or a list of them (plain relative names, the format by suffix: ``.csv``, ``.npz``,
``.json``, ``.yaml``) to which the stream is written as well, in the task's folder (not
``result.json``, ``error.json`` or ``outcome.json``, which the batch writes there itself).

Units: rad, s, N m (link side) unless a field says otherwise.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

__all__ = ["BatchTask", "load_tasks_file"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclasses.dataclass
class BatchTask:
    """One task of a tasks file: its name, its complete problem (defaults merged in), the period
    of its setpoint stream (s) and the files it is exported to (names in the task's folder)."""

    name: str
    problem: object  # a drake_topt.problem_file.PlanProblem
    period: float = 1e-3
    export: tuple = ()


#: The fields of a task (or of ``defaults``) that are not problem fields.
STREAM_FIELDS = ("period", "export")


def _stream_fields(path, what, data, base=(1e-3, ())):
    """``(period, export)`` of a task or of ``defaults`` (popped from the mapping ``data``), over
    ``base``, checked: a period in s, and one file name or a list of plain relative names."""
    from drake_topt.batch.resume import RESERVED
    from drake_topt.stream import export_format, period_ns

    period, export = base
    try:
        if "period" in data:
            period = data.pop("period")
            period_ns(period, "period")
            period = float(period)
        if "export" in data:
            export = data.pop("export")
            export = [export] if isinstance(export, str) else export
            if not isinstance(export, list) or not all(isinstance(e, str) for e in export):
                raise ValueError(f"export must be a file name or a list of file names, got "
                                 f"{export!r}")
            for name in export:
                export_format(name)
                parts = Path(name).parts
                if Path(name).is_absolute() or ".." in parts or not parts:
                    raise ValueError(f"export {name!r} must be a plain relative file name (it is "
                                     "written in the task's folder)")
                if Path(name).as_posix() in RESERVED:
                    raise ValueError(f"export {name!r} is a file the task's folder holds "
                                     f"already (the batch writes {', '.join(RESERVED)} itself)")
            export = tuple(export)
    except ValueError as e:
        raise ValueError(f"tasks file {path}: {what}: {e}") from None
    return period, export


def _typed(schema, data, path, what, defaults=None):
    from pydrake.common.yaml import yaml_dump, yaml_load_typed

    try:
        return yaml_load_typed(schema=schema, data=yaml_dump(data), defaults=defaults)
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"tasks file {path}: {what}: {str(e).splitlines()[0]}") from None


def load_tasks_file(path) -> list:
    """Load and check a tasks file: one :class:`BatchTask` per task, in file order (names filled
    in, unique and usable as folder names; relative paths taken relative to the file).

    Raises:
        ValueError: the file is missing or malformed (with its line), gives a key twice in one
            mapping (naming it and its two lines), has no tasks, a field is unknown or of the
            wrong type (naming the task and the field), a task name is repeated or not a plain
            folder name, or a robot model file does not exist.
    """
    import yaml
    from pydrake.common.yaml import yaml_load_data

    from drake_topt.problem_file import PlanProblem, resolve_relative_paths
    from drake_topt.serialization import DuplicateKeyError, check_unique_keys, yaml_error_text

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"tasks file not found: {path}")
    try:
        text = path.read_text()
        check_unique_keys(text)
        raw = yaml_load_data(text)
    except DuplicateKeyError as e:
        raise ValueError(f"tasks file {path}: {e}") from None
    except yaml.YAMLError as e:
        raise ValueError(f"tasks file {path}: {yaml_error_text(e)}") from None
    if not isinstance(raw, dict):
        raise ValueError(f"tasks file {path}: expected a mapping with 'tasks', got {raw!r}")
    unknown = sorted(set(raw) - {"robot", "defaults", "tasks"})
    if unknown:
        raise ValueError(f"tasks file {path}: the fields {unknown} are unknown (a tasks file has "
                         "robot, defaults and tasks)")
    entries = raw.get("tasks") or []
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"tasks file {path} lists no tasks")
    defaults = raw.get("defaults") or {}
    if not isinstance(defaults, dict):
        raise ValueError(f"tasks file {path}: defaults must be a mapping, got {defaults!r}")
    defaults = dict(defaults)
    if "robot" in raw:
        defaults["robot"] = raw["robot"]
    base_stream = _stream_fields(path, "defaults", defaults)
    base = _typed(PlanProblem, defaults, path, "defaults")
    tasks, seen = [], set()
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise ValueError(f"tasks file {path}: task {i} must be a mapping, got {entry!r}")
        entry = dict(entry)
        name = str(entry.pop("name", "") or f"task_{i:03d}")
        if not _NAME.match(name):
            raise ValueError(f"tasks file {path}: task {i} name {name!r} must be a plain "
                             "folder name (letters, digits, '.', '_', '-')")
        if name in seen:
            raise ValueError(f"tasks file {path}: task name {name!r} is used twice")
        seen.add(name)
        stream = _stream_fields(path, f"task {name!r}", entry, base_stream)
        problem = _typed(PlanProblem, entry, path, f"task {name!r}", defaults=base)
        try:
            problem.validate()
            resolve_relative_paths(problem, path.parent, check_robot=True)
        except ValueError as e:
            raise ValueError(f"tasks file {path}: task {name!r}: {e}") from None
        tasks.append(BatchTask(name, problem, *stream))
    return tasks
