"""Resumable batches: each task's outcome is stored in its own folder as soon as it completes, and
a later run skips the tasks whose stored outcome was made from the same problem.

The layout of an output folder ``DIR`` (``drake-topt batch --out DIR``,
``plan_many(out_dir=DIR)``)::

    DIR/<task>/outcome.json     the record of the task's outcome (below); written last
    DIR/<task>/result.json      the plan (with its stream check), as before
    DIR/<task>/trajectory.csv   and the task's other export files; error.json for a task that raised
    DIR/summary.csv, summary.json    the batch's table (the command line's)

A task's folder is written whole into a staging folder ``DIR/.<task>.<run>.partial`` and then
swapped in with ``os.replace``; a folder it replaces is first renamed to ``DIR/.<task>.<run>.old``
and removed after the swap. So a run killed at any moment (Ctrl-C, ``kill -9``, a lost machine)
leaves each task's folder either whole (old or new) or absent, never mixed (``summary.csv`` and
``summary.json`` are replaced the same way, through ``DIR/.<name>.<run>.tmp``). The next run
removes staging folders and temporary files and puts back an ``.old`` folder whose task folder
is missing (the kill fell between the two renames).

``outcome.json`` holds ``format``, ``task``, ``status``, ``key`` (the task's digest, below, or
null: such an outcome is never skipped), ``inputs`` (the digests the key is made of, to see what
changed), ``summary`` (the task's row of ``summary.csv``), ``worker``, ``files`` (what the folder
holds), ``run`` (the id of the run that wrote it) and ``written`` (UTC time).

The key of a task (:func:`task_key`) is a SHA-256 over what the worker is sent and what makes the
plan: the path's polynomial data (breaks and coefficients, bit for bit: an edited path file is a
new problem), the ``plan()`` keywords (the batch's options merged with the task's, limits and
``PlanOptions`` field by field), the setpoint stream (period, export file names), the robot
recipe's ``key`` (model, package map, overrides), the *content* of the robot's model file (a
bundled name hashes its bundled file; an edited URDF is a new problem; URDF text is in the recipe's
key already) and the versions of drake_topt and Drake. Only outcomes that came back from a worker
get a key: one that never ran (a path that cannot travel, a lost worker) is planned again.

Not covered by the key: files the model file includes (xacro includes, the models of a
``.dmd.yaml``) and package folders. A task whose keywords hold an object that is neither a
dataclass, an array, a number, a string nor a container of them is keyed by its pickle: one that
does not pickle gets no key, and one whose pickle differs from run to run never matches; either
is always planned.
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import hashlib
import json
import os
import pickle
import re
import shutil
import uuid
from pathlib import Path

import numpy as np

__all__ = ["OutcomeStore", "task_key", "model_file", "versions", "folder_name",
           "atomic_write_bytes", "write_outcome_files", "RECORD", "RESERVED", "FORMAT"]

#: The record file of a task's folder.
RECORD = "outcome.json"
#: File names a task's folder uses itself (an export may not take them).
RESERVED = (RECORD, "result.json", "error.json")
#: Version of the record and of the key's recipe (a change replans every stored task).
FORMAT = 1

_FOLDER = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_STAGING = re.compile(r"^\.(?P<folder>[A-Za-z0-9][A-Za-z0-9._-]*)\.(?P<run>[0-9a-f]{12})"
                      r"\.(?P<kind>partial|old|tmp)$")


# ------------------------------------------------------------------------------------- the key
class Unkeyable(ValueError):
    """A value without a stable digest (the task gets no key and is always planned)."""


@functools.cache
def versions() -> dict:
    """``{"drake_topt": ..., "drake": ...}``: the package versions a plan depends on."""
    import importlib.metadata

    import drake_topt

    found = {}
    for name in ("drake_topt", "drake"):
        version = getattr(drake_topt, "__version__", None) if name == "drake_topt" else None
        if version is None:
            try:
                version = importlib.metadata.version(name)
            except importlib.metadata.PackageNotFoundError:
                version = "unknown"
        found[name] = str(version)
    return found


def _sha(*chunks: bytes) -> str:
    h = hashlib.sha256()
    for chunk in chunks:
        h.update(len(chunk).to_bytes(8, "little"))
        h.update(chunk)
    return h.hexdigest()


def _array(a: np.ndarray) -> dict:
    if a.dtype == object:
        return {"array": [_canonical(v) for v in a.ravel().tolist()], "shape": list(a.shape)}
    a = np.ascontiguousarray(a)
    return {"ndarray": a.dtype.str, "shape": list(a.shape), "sha256": _sha(a.tobytes())}


def _canonical(value):
    """A JSON-ready form of ``value`` that is equal for equal values and differs for different
    ones (numbers exactly, arrays bit for bit, dataclasses field by field, mappings sorted).

    Raises:
        Unkeyable: a value that has none (e.g. an object that does not pickle).
    """
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return {"float": value.hex()}  # exact; nan and inf too
    if isinstance(value, np.generic):
        return _canonical(value.item())
    if isinstance(value, np.ndarray):
        return _array(value)
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, (set, frozenset)):
        items = [_canonical(v) for v in value]
        return {"set": sorted(items, key=lambda v: json.dumps(v, sort_keys=True))}
    if isinstance(value, dict):
        items = [[_canonical(k), _canonical(v)] for k, v in value.items()]
        return {"dict": sorted(items, key=lambda kv: json.dumps(kv[0], sort_keys=True))}
    if isinstance(value, Path):
        return {"path": str(value)}
    cls = type(value)
    name = f"{cls.__module__}.{cls.__qualname__}"
    if dataclasses.is_dataclass(value):
        return {"type": name, "fields": {f.name: _canonical(getattr(value, f.name))
                                         for f in dataclasses.fields(value)}}
    try:
        return {"type": name, "pickle": _sha(pickle.dumps(value, protocol=4))}
    except Exception as e:  # noqa: BLE001 - whatever pickling raises, the value has no digest
        raise Unkeyable(f"a value of type {name} has no stable digest ({e})") from None


def model_file(recipe) -> Path | None:
    """The model file that a robot recipe is built from: a ``RobotSpec`` or description's
    ``model`` (a bundled name: its bundled file) resolved as the worker does, a ``PickledRobot``'s
    or a loaded ``Robot``'s source file; ``None`` for URDF text (the recipe carries it) or a
    robot without a file."""
    from drake_topt.robot import Robot, resolve_model

    if isinstance(recipe, Robot):
        source = getattr(recipe, "_model", None)
        path = getattr(source, "path", "")
        return Path(path) if path else None
    model = getattr(recipe, "model", None)
    if isinstance(model, (str, Path)):
        if str(model).lstrip().startswith("<"):
            return None
        try:
            return resolve_model(model, getattr(recipe, "base_dir", None) or None)
        except ValueError:
            return None  # the worker will say so; the recipe's key stands alone
    data = getattr(recipe, "data", None)
    if isinstance(data, bytes):  # a PickledRobot: read its ModelSource without building it
        return _pickled_model_file(data)
    return None


class _Peek(pickle.Unpickler):
    """Unpickles a robot's pickle to the arguments of its rebuild call (nothing is parsed)."""

    def find_class(self, module, name):
        if name == "_rebuild" and module.startswith("drake_topt."):
            return lambda *args: args
        return super().find_class(module, name)


def _pickled_model_file(data: bytes) -> Path | None:
    import io

    try:
        args = _Peek(io.BytesIO(data)).load()
        path = getattr(args[0], "path", "") if isinstance(args, tuple) and args else ""
    except Exception:  # noqa: BLE001 - another pickle layout: the recipe's key stands alone
        return None
    return Path(path) if path else None


def _file_digest(path: Path | None, cache: dict) -> dict | None:
    if path is None:
        return None
    path = Path(path)
    if path not in cache:
        try:
            cache[path] = {"file": str(path), "sha256": _sha(path.read_bytes())}
        except OSError:
            cache[path] = {"file": str(path), "sha256": None}  # unreadable here
    return cache[path]


def task_key(recipe, path_data, options: dict, stream, *, robot=None,
             cache: dict | None = None) -> tuple[str | None, dict]:
    """The digest of one task (see the module docstring) and the digests it is made of.

    Args:
        recipe: the robot as it travels (``RobotSpec``, ``PickledRobot``: ``.key``).
        path_data: the path as it travels (``PolynomialData`` or pickle bytes).
        options: the task's ``plan()`` keywords (batch options merged with the task's).
        stream: the worker's stream order (``{"period", "files"}``) or None.
        robot: what the recipe was made from (a loaded ``Robot``'s model file is read from
            it; anything else: from the recipe).
        cache: model file digests by path, shared between the tasks of one batch.

    Returns:
        ``(key, inputs)``; ``key`` is None when an option has no stable digest (``inputs`` then
        says which).
    """
    from drake_topt.robot import Robot

    cache = {} if cache is None else cache
    source = robot if isinstance(robot, Robot) else recipe
    if isinstance(path_data, (bytes, bytearray)):
        path = _sha(bytes(path_data))
    else:
        path = _sha(json.dumps([_array(np.asarray(path_data.breaks, float)),
                                _array(np.asarray(path_data.coefficients, float))]).encode())
    inputs = {"format": FORMAT, "path": path, "robot": recipe.key,
              "model_file": _file_digest(model_file(source), cache),
              "stream": None if stream is None else {"period": float(stream["period"]).hex(),
                                                     "files": list(stream["files"])},
              "versions": versions()}
    try:
        inputs["options"] = _sha(json.dumps(_canonical(options), sort_keys=True).encode())
    except Unkeyable as e:
        inputs["options"] = None
        inputs["unkeyable"] = str(e)
        return None, inputs
    # The model file by its content only (where it lies is the recipe's, in its key).
    keyed = {**inputs, "model_file": None if inputs["model_file"] is None
             else inputs["model_file"]["sha256"]}
    return _sha(json.dumps(keyed, sort_keys=True).encode()), inputs


# ------------------------------------------------------------------------------------- writing
def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and ``os.replace``:
    a reader (or a kill) sees the old file or the new one, never a part."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_outcome_files(outcome, folder: Path, *, sample_csv: float | None = None,
                        **extra) -> list:
    """``result.json`` (with the stream check), the exported files (``outcome.files``) and
    ``error.json`` for a task that raised, in ``folder``; with ``sample_csv`` (a period, s), a
    plan without files, stream check or error also gets ``trajectory.csv`` sampled here.

    Returns:
        the names written, relative to ``folder``.
    """
    from drake_topt.serialization import json_text

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    info = {"task": outcome.name, "status": outcome.status, "batch_timings": outcome.timings,
            "worker": outcome.worker, **extra}
    if outcome.stream_check is not None:
        info["stream_check"] = outcome.stream_check.as_dict()
    if outcome.result is not None:
        outcome.result.write_json(folder / "result.json", **info)
        written.append("result.json")
        for name, data in outcome.files.items():
            target = folder / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
            written.append(name)
        if sample_csv is not None and not outcome.files and outcome.stream_check is None \
                and outcome.error is None:
            try:
                outcome.result.write_csv(folder / "trajectory.csv", sample_csv)
                written.append("trajectory.csv")
            except ValueError:  # a stream refused: result.json says why the plan is not ok
                pass
    if outcome.error is not None:
        e = outcome.error
        attributes = {k: v for k, v in vars(e).items() if k not in ("remote_traceback", "result")}
        data = {**info, "error": type(e).__name__, "message": str(e), "attributes": attributes,
                "traceback": getattr(e, "remote_traceback", "")}
        (folder / "error.json").write_text(json_text(data))
        written.append("error.json")
    return written


def folder_name(name: str) -> str:
    """The folder of a task named ``name``: the name itself when it is a plain folder name
    (letters, digits, ``.``, ``_``, ``-``), else the name with every other character as ``_``."""
    if _FOLDER.match(name):
        return name
    plain = re.sub(r"[^A-Za-z0-9._-]", "_", name)
    return plain if _FOLDER.match(plain) else f"task_{plain}"


class OutcomeStore:
    """The task folders of an output folder: what is stored there, and writing one whole.

    Args:
        folder: the output folder (made if missing).
        resume: look up stored outcomes (:meth:`lookup`); False: every task is planned again
            (and its folder replaced).
        extra: fields added to each ``result.json`` and ``error.json`` (e.g. the tasks file).

    Raises:
        ValueError: ``folder`` is an existing file.
    """

    def __init__(self, folder, *, resume: bool = True, extra: dict | None = None):
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise ValueError(f"output folder {self.folder} is an existing file, not a directory")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.resume = bool(resume)
        self.extra = dict(extra or {})
        self.run = uuid.uuid4().hex[:12]
        self.recover()

    def __repr__(self):
        return f"OutcomeStore({str(self.folder)!r}, resume={self.resume})"

    def recover(self) -> None:
        """Remove what a killed run left half-written: staging folders, temporary files, and
        ``.old`` folders whose task folder is there; an ``.old`` folder whose task folder is
        missing goes back."""
        for entry in sorted(self.folder.iterdir()):
            m = _STAGING.match(entry.name)
            if not m:
                continue
            target = self.folder / m["folder"]
            if m["kind"] == "tmp":
                if entry.is_file():
                    entry.unlink()
            elif not entry.is_dir():
                continue
            elif m["kind"] == "old" and not target.exists():
                os.replace(entry, target)
            else:
                shutil.rmtree(entry, ignore_errors=True)

    def record(self, name: str) -> dict | None:
        """The stored record of task ``name`` (whatever its key), or None."""
        path = self.folder / folder_name(name) / RECORD
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        return record if isinstance(record, dict) and record.get("format") == FORMAT else None

    def lookup(self, name: str, key: str | None) -> dict | None:
        """The stored record of task ``name`` if it was made from the problem of digest ``key``
        (and ``resume`` is on), else None."""
        if not self.resume or key is None:
            return None
        record = self.record(name)
        return record if record is not None and record.get("key") == key else None

    def held(self, names) -> list:
        """Which of the tasks ``names`` have a folder here with results (a record, a
        ``result.json`` or an ``error.json``)."""
        return [n for n in names if any((self.folder / folder_name(n) / f).is_file()
                                        for f in RESERVED)]

    def write(self, outcome, key: str | None = None, inputs: dict | None = None) -> Path:
        """Store ``outcome`` as its task's folder, whole (see the module docstring).

        ``key`` is recorded only for an outcome that ran on a worker (one that did not is
        planned again next time)."""
        from drake_topt.serialization import json_text

        final = self.folder / folder_name(outcome.name)
        stage = self.folder / f".{final.name}.{self.run}.partial"
        old = self.folder / f".{final.name}.{self.run}.old"
        if stage.exists():
            shutil.rmtree(stage)
        try:
            files = write_outcome_files(outcome, stage, **self.extra)
            record = {"format": FORMAT, "task": outcome.name, "status": outcome.status,
                      "key": key if outcome.worker else None, "inputs": inputs,
                      "summary": outcome.summary(), "worker": outcome.worker,
                      "files": sorted(files), "run": self.run,
                      "written": datetime.datetime.now(datetime.timezone.utc).isoformat()}
            (stage / RECORD).write_text(json_text(record))
            if final.is_dir():
                os.replace(final, old)
            elif final.exists():
                final.unlink()
            os.replace(stage, final)
        finally:
            if stage.exists():
                shutil.rmtree(stage, ignore_errors=True)
        if old.exists():
            shutil.rmtree(old, ignore_errors=True)
        return final

    def stored(self, name: str, record: dict) -> dict:
        """A stored task's record with its ``folder`` (the ``stored`` of its
        :class:`~drake_topt.batch.runner.PlanOutcome`, which the runner makes: this module stays
        below the runner)."""
        return {**record, "folder": str(self.folder / folder_name(name))}
