"""Resumable batches (drake_topt.batch.resume): task keys, whole-folder writes, plan_many's
``out_dir=`` and ``skip=``, ``drake-topt batch --resume`` (after editing a task or the robot file,
and after a batch killed half way), and the LocalCluster listening on 127.0.0.1 only."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")

from drake_topt import JointPath  # noqa: E402
from drake_topt.batch import PlanTask, plan_many  # noqa: E402
from drake_topt.batch.resume import (RECORD, OutcomeStore, folder_name, task_key,  # noqa: E402
                                     versions)
from drake_topt.batch.runner import PlanOutcome, local_cluster, outcome_of_error  # noqa: E402
from drake_topt.batch.transport import encode_path  # noqa: E402
from drake_topt.robot import RobotSpec, bundled_model_path  # noqa: E402

N = 60
BASE = np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2],
                 [-0.2, 0.35, 0.0, 0.6, -0.9, 0.6],
                 [0.3, 0.2, -0.3, 0.2, -0.6, 1.0],
                 [0.7, 0.45, 0.1, -0.2, -0.8, 1.2]])


def _path(k=0):
    return JointPath.from_waypoints(BASE + 0.04 * k)


@pytest.fixture(scope="module")
def client():
    """Two single-threaded worker processes, started as plan_many starts its own."""
    with local_cluster(2) as c:
        yield c


def _records(out):
    return {p.parent.name: json.loads(p.read_text()) for p in Path(out).glob(f"*/{RECORD}")}


# ---------------------------------------------------------------------------- the key
def test_a_task_key_changes_with_each_input_and_only_then(tmp_path):
    from drake_topt import PlanOptions

    urdf = tmp_path / "arm.urdf"
    urdf.write_bytes(bundled_model_path("m16ib").read_bytes())
    spec = RobotSpec(model=str(urdf))
    data = encode_path(_path())[1]
    options = {"num_points": N, "torque_upper": np.full(6, 900.0),
               "options": PlanOptions(num_points=N)}
    stream = {"period": 1e-3, "files": ("trajectory.csv",)}
    key, inputs = task_key(spec, data, options, stream)
    assert len(key) == 64 and inputs["versions"] == versions()
    assert inputs["versions"]["drake_topt"] not in ("", None)
    assert inputs["model_file"]["file"] == str(urdf)
    # The same problem, built anew: the same key.
    again = {"num_points": N, "torque_upper": np.array([900.0] * 6),
             "options": PlanOptions(num_points=N)}
    assert task_key(RobotSpec(model=str(urdf)), encode_path(_path())[1], again, dict(stream))[0] \
        == key
    changed = [
        task_key(spec, encode_path(_path(1))[1], options, stream),  # the path
        task_key(spec, data, {**options, "num_points": N + 1}, stream),  # an option
        task_key(spec, data, {**options, "torque_upper": np.full(6, 900.0 + 1e-12)}, stream),
        task_key(spec, data, {**options, "options": PlanOptions(num_points=N, friction=False)},
                 stream),
        task_key(spec, data, options, {"period": 2e-3, "files": ("trajectory.csv",)}),
        task_key(RobotSpec(model=str(urdf), coulomb=[1.0] * 6), data, options, stream),
    ]
    assert len({k for k, _ in changed} | {key}) == len(changed) + 1
    # The model file's content is in the key: an edited URDF is a new problem.
    urdf.write_text(urdf.read_text() + "<!-- edited -->\n")
    edited, edited_inputs = task_key(spec, data, options, stream)
    assert edited != key and edited_inputs["model_file"] != inputs["model_file"]
    assert edited_inputs["options"] == inputs["options"]
    # A bundled name hashes its bundled file; a loaded robot its source file.
    from drake_topt import Robot

    bundled = task_key(RobotSpec(model="m16ib"), data, options, stream)[1]
    assert bundled["model_file"]["file"] == str(bundled_model_path("m16ib"))
    loaded = Robot.from_file(urdf)
    from drake_topt.batch.description import as_description

    assert task_key(as_description(loaded), data, options, stream,
                    robot=loaded)[1]["model_file"] == edited_inputs["model_file"]
    assert task_key(as_description(loaded), data, options,
                    stream)[1]["model_file"] == edited_inputs["model_file"]  # from its pickle
    # An option without a stable digest: no key (always planned).
    assert task_key(spec, data, {**options, "constraints": [lambda: 0]}, stream)[0] is None


# ---------------------------------------------------------------------------- the store
def test_a_task_folder_is_written_whole_or_not_at_all(tmp_path, monkeypatch):
    store = OutcomeStore(tmp_path)
    first = outcome_of_error(0, "a", ValueError("first"))
    store.write(first)
    assert json.loads((tmp_path / "a" / "error.json").read_text())["message"] == "first"
    record = store.record("a")
    assert record["status"] == "error" and record["key"] is None  # never ran: never skipped
    assert record["files"] == ["error.json"] and record["run"] == store.run

    # A run killed while it swaps the new folder in: the old folder stays whole.
    real = os.replace

    def killed(src, dst):
        if str(src).endswith(".partial"):
            raise KeyboardInterrupt
        return real(src, dst)

    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        store.write(outcome_of_error(0, "a", ValueError("second")))
    monkeypatch.undo()
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names[-1] == "a" or "a" not in names
    # The next run puts the old folder back (the kill fell between the two renames) and removes
    # staging folders.
    OutcomeStore(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]
    assert json.loads((tmp_path / "a" / "error.json").read_text())["message"] == "first"
    (tmp_path / ".b.0123456789ab.partial").mkdir()
    (tmp_path / ".summary.csv.0123456789ab.tmp").write_text("half")
    (tmp_path / ".mine").write_text("not the store's")
    OutcomeStore(tmp_path)
    (tmp_path / ".mine").unlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]
    assert folder_name("20 kg") == "20_kg" and folder_name("a.b-c_1") == "a.b-c_1"
    assert folder_name(".hidden") == "task_.hidden"


# ---------------------------------------------------------------------------- plan_many
def test_plan_many_out_dir_stores_each_outcome_and_skips_it_next_time(client, tmp_path):
    tasks = [PlanTask(_path(k), name=f"p{k}") for k in range(3)] + [
        PlanTask(_path(0), {"num_points": 2}, name="bad_grid"),
        PlanTask("not a path", name="not a path")]
    first = plan_many("m16ib", tasks=tasks, client=client, num_points=N, out_dir=tmp_path)
    assert [o.status for o in first] == ["ok"] * 3 + ["error", "error"]
    assert not any(o.skipped for o in first)
    records = _records(tmp_path)
    assert sorted(records) == ["bad_grid", "not_a_path", "p0", "p1", "p2"]
    assert records["not_a_path"]["key"] is None  # never left the caller
    assert records["bad_grid"]["key"] is not None  # ran: the worker raised
    assert json.loads((tmp_path / "p1" / "result.json").read_text())["traversal_time_s"] == \
        first[1].result.traversal_time

    seen = []
    again = plan_many("m16ib", tasks=tasks, client=client, num_points=N, out_dir=tmp_path,
                      progress=lambda done, total, o: seen.append(o.name))
    assert [o.skipped for o in again] == [True] * 4 + [False]
    assert [o.status for o in again] == [o.status for o in first]
    assert all(o.result is None for o in again[:4])
    assert again[1].summary()["traversal_time [s]"] == first[1].result.traversal_time
    assert again[1].stored["folder"] == str(tmp_path / "p1") and len(seen) == 5
    assert _records(tmp_path)["p1"]["run"] == records["p1"]["run"]  # untouched

    # Another option for one task: that task only is planned again.
    tasks[2] = PlanTask(_path(2), {"jerk_weight": 0.0, "verify_tolerance": 2e-3}, name="p2")
    third = plan_many("m16ib", tasks=tasks, client=client, num_points=N, out_dir=tmp_path)
    assert [o.skipped for o in third] == [True, True, False, True, False]
    assert _records(tmp_path)["p2"]["run"] != records["p2"]["run"]

    # skip=: a callable of the task, True or a stored outcome.
    mine = PlanOutcome(index=-1, name="x", status="ok")
    fourth = plan_many("m16ib", tasks=tasks[:3], client=client, num_points=N,
                       skip=lambda t: mine if t.name == "p0" else t.name == "p1")
    assert [(o.index, o.name, o.status, o.skipped) for o in fourth[:2]] == [
        (0, "p0", "ok", True), (1, "p1", "skipped", True)]
    assert fourth[2].ok and not fourth[2].skipped

    with pytest.raises(ValueError, match="would share the folder"):
        plan_many("m16ib", tasks=[PlanTask(_path(), name="a b"), PlanTask(_path(), name="a_b")],
                  client=client, out_dir=tmp_path / "o")
    with pytest.raises(ValueError, match="skip must be a callable"):
        plan_many("m16ib", [_path()], client=client, skip=True)
    (o,) = plan_many("m16ib", tasks=[PlanTask(_path(), name="r", exports=("result.json",))],
                     client=client, out_dir=tmp_path / "o")
    assert o.status == "error" and "a name its folder in out_dir uses itself" in str(o.error)


# ---------------------------------------------------------------------------- the command
def _tasks_file(folder, robot="m16ib", count=4, num_points=N, extra=None):
    extra = extra or {}
    lines = [f"robot: {robot}", f"defaults: {{options: {{num_points: {num_points}}}}}", "tasks:"]
    for k in range(count):
        mine = extra.get(f"t{k}", [])
        lines.append(f"  - name: t{k}")
        if not any(line.startswith("path_file:") for line in mine):
            lines.append(f"    waypoints: {json.dumps((BASE + 0.04 * k).tolist())}")
        lines += [f"    {line}" for line in mine]
    (folder / "tasks.yaml").write_text("\n".join(lines) + "\n")
    return folder / "tasks.yaml"


def _batch(capsys, tasks, out, client, *flags):
    from drake_topt.cli import main

    capsys.readouterr()
    rc = main(["batch", str(tasks), "--out", str(out), "--scheduler", client.scheduler.address,
               *flags])
    return rc, capsys.readouterr().err


def _planned(err):
    (line,) = [line for line in err.splitlines() if "drake-topt: resume:" in line]
    return int(line.rsplit("planning ", 1)[1])


def test_cli_resume_replans_only_the_edited_tasks(client, tmp_path, capsys):
    urdf = tmp_path / "arm.urdf"
    urdf.write_bytes(bundled_model_path("m16ib").read_bytes())
    np.savetxt(tmp_path / "p.csv", BASE + 0.1, delimiter=",")
    extra = {"t2": ["robot: {model: arm.urdf}"], "t3": ["period: 0.002"]}
    tasks = _tasks_file(tmp_path, extra=extra)
    out = tmp_path / "out"
    rc, err = _batch(capsys, tasks, out, client)
    assert rc == 0 and "drake-topt: resume" not in err and "drake-topt: note" not in err
    first = _records(out)
    assert sorted(first) == ["t0", "t1", "t2", "t3"] and all(r["key"] for r in first.values())
    summary = json.loads((out / "summary.json").read_text())

    rc, err = _batch(capsys, tasks, out, client, "--resume")
    assert rc == 0 and _planned(err) == 0 and "4 of 4 tasks are in" in err
    assert "(0 planned, 4 from an earlier run)" in err
    assert _records(out) == first
    again = json.loads((out / "summary.json").read_text())
    assert [r["traversal_time [s]"] for r in again] == [r["traversal_time [s]"] for r in summary]
    assert [r["index"] for r in again] == [0, 1, 2, 3]

    # An option of one task: that task only.
    extra["t1"] = ["options: {verify_tolerance: 0.002}"]
    _tasks_file(tmp_path, extra=extra)
    rc, err = _batch(capsys, tasks, out, client, "--resume")
    now = _records(out)
    assert _planned(err) == 1 and [k for k in now if now[k]["run"] != first[k]["run"]] == ["t1"]
    assert now["t1"]["inputs"]["options"] != first["t1"]["inputs"]["options"]
    assert now["t1"]["inputs"]["path"] == first["t1"]["inputs"]["path"]

    # The robot file's content: the task that uses it only.
    urdf.write_text(urdf.read_text() + "<!-- edited -->\n")
    rc, err = _batch(capsys, tasks, out, client, "--resume")
    later = _records(out)
    assert _planned(err) == 1 and [k for k in later if later[k]["run"] != now[k]["run"]] == ["t2"]
    assert later["t2"]["inputs"]["model_file"] != now["t2"]["inputs"]["model_file"]

    # A path file's content and a stream period are the problem's too.
    extra["t0"] = ["path_file: p.csv"]
    _tasks_file(tmp_path, extra=extra)
    _batch(capsys, tasks, out, client, "--resume")
    np.savetxt(tmp_path / "p.csv", BASE + 0.11, delimiter=",")
    extra["t3"] = ["period: 0.004"]
    _tasks_file(tmp_path, extra=extra)
    rc, err = _batch(capsys, tasks, out, client, "--resume")
    last = _records(out)
    assert _planned(err) == 2
    assert {k for k in last if last[k]["run"] != later[k]["run"]} == {"t0", "t3"}

    # Without --resume: every task is planned again, and a note says the folder held them.
    rc, err = _batch(capsys, tasks, out, client)
    assert rc == 0 and "holds the results of 4 of these 4 tasks" in err and "--resume" in err
    assert len({r["run"] for r in _records(out).values()}) == 1


def test_cli_batch_interrupted_keeps_what_finished(client, tmp_path, capsys, monkeypatch):
    """Ctrl-C after two tasks are stored: exit 130, a line saying how to go on, the two tasks
    in their folders; --resume plans the other two."""
    tasks = _tasks_file(tmp_path)
    out = tmp_path / "out"
    real, stored = OutcomeStore.write, []

    def write(self, outcome, *args):
        stored.append(real(self, outcome, *args))
        if len(stored) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(OutcomeStore, "write", write)
    rc, err = _batch(capsys, tasks, out, client)
    monkeypatch.undo()
    assert rc == 130 and f"--out {out} --resume plans the rest" in err.splitlines()[-1]
    assert sorted(_records(out)) == sorted(p.name for p in stored)
    assert not (out / "summary.json").exists()
    rc, err = _batch(capsys, tasks, out, client, "--resume")
    assert rc == 0 and _planned(err) == 2 and "2 of 4 tasks are in" in err
    assert len(json.loads((out / "summary.json").read_text())) == 4


def test_cli_batch_refuses_an_export_named_like_its_own_files(tmp_path, capsys):
    from drake_topt.cli import main

    tasks = _tasks_file(tmp_path, count=1, extra={"t0": ["export: outcome.json"]})
    assert main(["batch", str(tasks), "--out", str(tmp_path / "o")]) == 2
    assert "is a file the task's folder holds already" in capsys.readouterr().err


def test_a_batch_killed_half_way_resumes_where_it_stopped(client, tmp_path, capsys):
    """``drake-topt batch`` in its own process group with its own one-worker cluster, killed
    (SIGKILL to the group) once about half of its eight tasks are stored; ``--resume`` plans the
    missing ones only, and the results equal one uninterrupted run's."""
    import drake_topt

    tasks = _tasks_file(tmp_path, count=8, num_points=800)  # ~0.2 s a task on one worker
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(Path(drake_topt.__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "drake_topt.cli", "batch", str(tasks),
                             "--out", str(out), "--workers", "1"], cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(list(out.glob(f"*/{RECORD}"))) < 4:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "the batch stored no 4 tasks in 120 s"
            time.sleep(0.005)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)
        proc.stderr.close()
    killed = _records(out)
    assert 4 <= len(killed) < 8, f"killed after {len(killed)} of 8 tasks"
    for name in killed:  # each stored folder whole: its record's files are all there
        assert all((out / name / f).is_file() for f in killed[name]["files"])
        assert {"result.json", "trajectory.csv"} <= set(killed[name]["files"])
    assert not (out / "summary.json").exists()

    rc, err = _batch(capsys, tasks, out, client, "--resume")
    assert rc == 0 and _planned(err) == 8 - len(killed)
    assert f"{len(killed)} of 8 tasks are in" in err
    resumed = _records(out)
    assert sorted(resumed) == [f"t{k}" for k in range(8)]
    assert {k: resumed[k] for k in killed} == killed  # not planned again, not rewritten
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no staging left

    whole = tmp_path / "whole"
    assert _batch(capsys, tasks, whole, client)[0] == 0
    a = json.loads((out / "summary.json").read_text())
    b = json.loads((whole / "summary.json").read_text())
    assert [(r["task"], r["status"]) for r in a] == [(r["task"], r["status"]) for r in b]
    np.testing.assert_allclose([r["traversal_time [s]"] for r in a],
                               [r["traversal_time [s]"] for r in b], rtol=0, atol=1e-12)
    for k in range(8):
        np.testing.assert_allclose(
            np.loadtxt(out / f"t{k}" / "trajectory.csv", delimiter=",", skiprows=1),
            np.loadtxt(whole / f"t{k}" / "trajectory.csv", delimiter=",", skiprows=1),
            rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------- the cluster
def _listening(processes):
    import psutil

    found = set()
    for p in processes:
        try:
            found |= {(p.pid, c.laddr.ip, c.laddr.port) for c in p.net_connections("inet")
                      if c.status == psutil.CONN_LISTEN}
        except psutil.Error:
            pass
    return found


@pytest.mark.parametrize("dashboard", [False, True])
def test_the_local_cluster_listens_on_this_machine_only(dashboard, capsys):
    psutil = pytest.importorskip("psutil")
    me = psutil.Process()
    before = _listening([me, *me.children(recursive=True)])
    capsys.readouterr()
    with local_cluster(1, dashboard=dashboard) as c:
        new = _listening([me, *me.children(recursive=True)]) - before
        assert c.scheduler.address.startswith("tcp://127.0.0.1:")
        assert all(a.startswith("tcp://127.0.0.1:") for a in c.scheduler_info()["workers"])
        assert c.dashboard_link.startswith("http://127.0.0.1:")
        assert c.cluster.scheduler_spec["options"]["dashboard"] is dashboard
        err = capsys.readouterr().err
        assert (f"Dask dashboard: {c.dashboard_link}" in err) is dashboard
    assert new and {ip for _, ip, _ in new} == {"127.0.0.1"}, new
    with pytest.raises(ValueError, match="dashboard must be False, True or a 'host:port'"):
        with local_cluster(1, dashboard="yes"):
            pass
