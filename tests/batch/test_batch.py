"""Batch planning on Dask: transport of paths, results and errors; plan_many on a two-worker
LocalCluster against serial plan(); the `drake-topt batch` command."""

import importlib.util
import json
import pickle
import sys

import numpy as np
import pytest

from drake_topt import InfeasiblePathError, JointPath, Robot, SolverFailedError, plan
from drake_topt.batch import PlanTask, RobotDescription, RobotSpec, plan_many
from drake_topt.batch.description import as_description, build_count, cached_robot
from drake_topt.batch.transport import (PolynomialData, decode_error, decode_path, decode_result,
                                        encode_error, encode_path, encode_result)
from drake_topt.robot import bundled_model_path

needs_dask = pytest.mark.skipif(importlib.util.find_spec("distributed") is None,
                                reason="dask[distributed] is not installed (the batch extra)")

N = 150
BASE = np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2],
                 [-0.2, 0.35, 0.0, 0.6, -0.9, 0.6],
                 [0.3, 0.2, -0.3, 0.2, -0.6, 1.0],
                 [0.7, 0.45, 0.1, -0.2, -0.8, 1.2]])


def _paths():
    return [JointPath.from_waypoints(BASE + 0.05 * k)
            for k in range(3)]


@pytest.fixture(scope="module")
def client():
    """Two worker processes, one thread each (as plan_many's own cluster)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster, \
            distributed.Client(cluster) as c:
        yield c


# ---------------------------------------------------------------------------- transport
def test_pydrake_does_not_pickle_trajectories():
    """Why paths and results travel as polynomial data (drop the encoding when this fails)."""
    path = _paths()[0]
    with pytest.raises(TypeError):
        pickle.dumps(path.trajectory)


def test_polynomial_data_rebuilds_the_path_exactly():
    path = _paths()[1]
    data = pickle.loads(pickle.dumps(encode_path(path)[1]))
    assert isinstance(data, PolynomialData) and data.coefficients.shape == (3, 6, 1, 4)
    again = decode_path(data)
    u = np.linspace(0.0, 1.0, 997)
    for k in range(3):
        a = path.trajectory.MakeDerivative(k) if k else path.trajectory
        b = again.trajectory.MakeDerivative(k) if k else again.trajectory
        np.testing.assert_array_equal(a.vector_values(u), b.vector_values(u))
    np.testing.assert_array_equal(path.breaks(), again.breaks())


def test_both_polynomial_routes_agree(m16ib):
    """The Serialize attributes and the public per-segment accessors give the same data."""
    from drake_topt.batch.transport import coefficients_of, from_coefficients

    result = plan(m16ib, _paths()[0], num_points=N)
    for pp in (result.time_scaling, result.torque, _paths()[2].trajectory):
        fast = PolynomialData.encode(pp)
        breaks, coefficients = coefficients_of(pp)
        np.testing.assert_array_equal(fast.breaks, breaks)
        np.testing.assert_array_equal(fast.coefficients, coefficients)
        t = np.linspace(pp.start_time(), pp.end_time(), 301)
        for again in (fast.decode(), from_coefficients(breaks, coefficients)):
            np.testing.assert_array_equal(again.vector_values(t), pp.vector_values(t))
            np.testing.assert_array_equal(again.MakeDerivative(1).vector_values(t),
                                          pp.MakeDerivative(1).vector_values(t))


def test_encode_path_rejects_what_cannot_travel():
    with pytest.raises(ValueError, match="JointPath or a pydrake Trajectory"):
        encode_path(BASE)


def test_result_round_trip_equals_the_plan(m16ib):
    path = _paths()[0]
    result = plan(m16ib, path, num_points=N)
    back = decode_result(pickle.loads(pickle.dumps(encode_result(result))), path)
    assert back.traversal_time == result.traversal_time
    for name in ("s", "a", "b", "c", "t", "tau", "qd", "qdd"):
        np.testing.assert_array_equal(getattr(back, name), getattr(result, name))
    t = np.linspace(0.0, result.traversal_time, 301)
    for traj in ("trajectory", "torque", "motor_torque", "time_scaling"):
        np.testing.assert_array_equal(getattr(back, traj).vector_values(t),
                                      getattr(result, traj).vector_values(t))
    np.testing.assert_array_equal(back.trajectory.MakeDerivative(2).vector_values(t),
                                  result.trajectory.MakeDerivative(2).vector_values(t))
    assert back.summary() == result.summary()


def test_errors_travel_with_their_class_and_attributes():
    try:
        raise InfeasiblePathError("no motion", s=0.25, joint="joint_2", constraint="torque")
    except InfeasiblePathError as e:
        data = pickle.loads(pickle.dumps(encode_error(e)))
    back = decode_error(data)
    assert type(back) is InfeasiblePathError and str(back) == "no motion"
    assert (back.s, back.joint, back.constraint) == (0.25, "joint_2", "torque")
    assert "raise InfeasiblePathError" in back.remote_traceback
    back = decode_error(encode_error(SolverFailedError("stopped", solver="scs", status="MaxIter")))
    assert (type(back), back.solver, back.status) == (SolverFailedError, "scs", "MaxIter")


# ---------------------------------------------------------------------------- robots
def test_robot_spec_travels_and_builds_with_overrides_once_per_process(m16ib):
    tau = 0.8 * m16ib.torque_upper
    spec = RobotSpec(model="m16ib", torque_limits=tau.tolist())
    assert spec == RobotSpec(model="m16ib", torque_limits=tau) and hash(spec) == hash(
        RobotSpec(model="m16ib", torque_limits=tuple(tau)))
    assert spec != RobotSpec(model="m16ib") and spec.key != RobotSpec(model="m16ib").key
    robot = cached_robot(spec)
    np.testing.assert_array_equal(robot.torque_upper, tau)
    np.testing.assert_array_equal(robot.torque_lower, -tau)
    assert cached_robot(spec) is robot and build_count(spec) == 1
    assert len(pickle.dumps(RobotSpec(model="m16ib"))) < 600
    with pytest.raises(ValueError, match="torque_limits.*one entry per joint"):
        RobotSpec(model="m16ib", torque_limits=[1.0, 2.0]).build()
    assert RobotSpec(model="m16ib", tool_frame="link_6").build().tool_frame == "link_6"
    with pytest.raises(ValueError, match="no frame named 'nowhere'"):
        RobotSpec(model="m16ib", tool_frame="nowhere").build()
    with pytest.raises(ValueError, match="RobotSpec.model"):
        RobotSpec(model="  ")


def test_robot_description_is_a_deprecated_name_of_the_spec(m16ib):
    from drake_topt._deprecation import DrakeToptDeprecationWarning

    tau = 0.8 * m16ib.torque_upper
    with pytest.warns(DrakeToptDeprecationWarning, match="use drake_topt.robot.RobotSpec"):
        desc = RobotDescription("m16ib", {"torque_upper": tau, "coulomb": np.full(6, 0.5),
                                          "tool_frame": "link_6"})
    assert desc == RobotSpec(model="m16ib", torque_limits=tau, coulomb=[0.5] * 6,
                             tool_frame="link_6")
    with pytest.warns(DrakeToptDeprecationWarning):
        assert RobotDescription("m16ib", {"velocity_lower": -np.ones(6)}).velocity_limits == \
            [1.0] * 6
        with pytest.raises(ValueError, match="unknown robot override.*'viscous'"):
            RobotDescription("m16ib", {"viscous": [0.0] * 6})
        with pytest.raises(ValueError, match="not symmetric.*plan\\(\\) torque_lower"):
            RobotDescription("m16ib", {"torque_upper": np.ones(6), "torque_lower": -2 * np.ones(6)})


def _bare_file():
    from pathlib import Path

    return Path(__file__).resolve().parents[1] / "fixtures" / "bare" / "bare_arm.urdf"


def _same_robot(a, b):
    assert (a.name, a.joint_names, a.tool_frame) == (b.name, b.joint_names, b.tool_frame)
    for field in ("viscous", "coulomb", "torque_lower", "torque_upper", "velocity_lower",
                  "velocity_upper", "position_lower", "position_upper", "gear_ratio",
                  "rotor_inertia"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    # the plant too (viscous, gear ratio and rotor inertia live in its dynamics)
    ctx_a, ctx_b = a.plant.CreateDefaultContext(), b.plant.CreateDefaultContext()
    q = np.linspace(0.1, 0.4, a.num_joints)
    a.plant.SetPositions(ctx_a, q)
    b.plant.SetPositions(ctx_b, q)
    np.testing.assert_array_equal(a.plant.CalcMassMatrix(ctx_a), b.plant.CalcMassMatrix(ctx_b))


def test_a_robot_pickles_to_itself_overrides_included():
    """Every route, with overrides: a pickle round trip gives the same robot (the description's
    overrides used to come back as the file's values: torque_upper 1 N m -> 1782.4 N m)."""
    import dataclasses

    overrides = dict(torque_limits=[11.0, 12.0, 13.0], velocity_limits=[1.1, 1.2, 1.3],
                     viscous=[0.1, 0.2, 0.3], coulomb=[0.4, 0.5, 0.6], gear_ratio=[50.0, 60.0, 70.0],
                     rotor_inertia=[1e-4, 2e-4, 3e-4], tool_frame="link_3")
    text = _bare_file().read_text()
    robots = [
        Robot.bundled("m16ib", torque_limits=np.full(6, 100.0), coulomb=0.5, gear_ratio=80.0,
                      rotor_inertia=1e-4, tool_frame="link_6"),
        Robot.from_file(_bare_file(), **overrides),
        Robot.from_urdf(str(_bare_file()), **overrides),
        Robot.from_urdf(text, **overrides),
        RobotSpec(model="m16ib", torque_limits=np.ones(6), coulomb=np.full(6, 0.25),
                  velocity_limits=np.full(6, 0.5), tool_frame="link_6").build(),
        RobotSpec(model=text, torque_limits=[1.0, 2.0, 3.0]).build(),
        dataclasses.replace(Robot.bundled("m16ib"), torque_lower=-2 * np.ones(6)),
        dataclasses.replace(Robot.from_file(_bare_file(), gear_ratio=9.0),
                            coulomb=np.array([1.0, 2.0, 3.0])),
    ]
    for robot in robots:
        again = pickle.loads(pickle.dumps(robot))
        _same_robot(again, robot)
        assert not again.torque_upper.flags.writeable
    assert pickle.loads(pickle.dumps(robots[4])).torque_upper[0] == 1.0
    assert pickle.loads(pickle.dumps(robots[1])).gear_ratio.tolist() == [50.0, 60.0, 70.0]


def test_a_loaded_robot_travels_as_its_pickle(m16ib):
    from drake_topt.batch.description import PickledRobot

    desc = as_description(m16ib)
    assert isinstance(desc, PickledRobot) and desc == as_description(m16ib)
    assert desc.key == as_description(m16ib).key and cached_robot(desc).joint_names == \
        m16ib.joint_names
    weak = RobotSpec(model="m16ib", torque_limits=np.ones(6)).build()
    assert as_description(weak).key != desc.key
    np.testing.assert_array_equal(as_description(weak).build().torque_upper, np.ones(6))
    with pytest.raises(ValueError, match="robot must be"):
        as_description(42)


def test_a_plant_robot_without_add_model_cannot_travel(m16ib):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(time_step=0.0)
    Parser(plant).AddModels(str(bundled_model_path("m16ib")))
    plant.Finalize()
    robot = Robot.from_plant(plant)
    with pytest.raises(ValueError, match="cannot travel to the workers"):
        as_description(robot)


@pytest.mark.slow
@needs_dask
def test_plan_many_takes_a_robot_with_overrides_as_is():
    """``Robot.from_file(path, torque_limits=...)`` goes to plan_many as it is (a one-worker
    cluster of plan_many's own) and plans as serial plan() does."""
    robot = Robot.from_file(_bare_file(), torque_limits=[30.0, 45.0, 20.0], velocity_limits=1.5,
                            coulomb=0.5)
    q = np.array([[-0.4, 0.2, 0.3], [0.0, 0.5, -0.2], [0.5, 0.3, 0.4]])
    paths = [JointPath.from_waypoints(q + 0.05 * k) for k in range(2)]
    outcomes = plan_many(robot, paths, workers=1, num_points=60)
    for path, o in zip(paths, outcomes):
        serial = plan(robot, path, num_points=60)
        assert o.ok, o.error
        assert o.result.traversal_time == pytest.approx(serial.traversal_time, rel=1e-9, abs=0)
        np.testing.assert_array_equal(o.result.b, serial.b)
    default = plan(Robot.from_file(_bare_file()), paths[0], num_points=60)
    assert outcomes[0].result.traversal_time != pytest.approx(default.traversal_time, rel=1e-6)


# ---------------------------------------------------------------------------- plan_many
def test_plan_many_without_dask_names_the_extra(monkeypatch, m16ib):
    monkeypatch.setitem(sys.modules, "distributed", None)  # makes `import distributed` fail
    with pytest.raises(ImportError, match=r"pip install drake_topt\[batch\]"):
        plan_many("m16ib", _paths())


def test_cli_batch_without_dask_is_one_error_line(monkeypatch, tmp_path, capsys):
    from drake_topt.cli import main

    monkeypatch.setitem(sys.modules, "distributed", None)
    (tmp_path / "tasks.yaml").write_text("tasks: [{path_file: x.csv}]")
    assert main(["batch", str(tmp_path / "tasks.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("drake-topt: error: batch planning runs on Dask: "
                                               "pip install drake_topt[batch]")


def test_plan_many_checks_its_arguments(client):
    with pytest.raises(ValueError, match="either paths or tasks"):
        plan_many("m16ib", client=client)
    with pytest.raises(ValueError, match="either paths or tasks"):
        plan_many("m16ib", _paths(), tasks=[], client=client)
    with pytest.raises(ValueError, match=r"tasks\[1\] must be a PlanTask"):
        plan_many("m16ib", tasks=[PlanTask(_paths()[0]), _paths()[0]], client=client)
    with pytest.raises(ValueError, match="workers must be an int >= 1"):
        plan_many("m16ib", _paths(), workers=0)
    with pytest.raises(ValueError, match="with a client the cluster is already sized"):
        plan_many("m16ib", _paths(), client=client, workers=2)
    with pytest.raises(ValueError, match="csv_dt must be a time step > 0"):
        plan_many("m16ib", _paths(), client=client, csv_dt=0.0)
    with pytest.raises(ValueError, match="period must be a finite number of seconds > 0"):
        plan_many("m16ib", _paths(), client=client, period=0.0)
    with pytest.raises(ValueError, match="exports must be a sequence of file names"):
        plan_many("m16ib", _paths(), client=client, exports="traj.yaml")
    with pytest.raises(ValueError, match=r"suffix '\.txt': use one of \.csv"):
        plan_many("m16ib", _paths(), client=client, exports=["traj.txt"])
    with pytest.raises(ValueError, match="csv_dt is the old name of period"):
        plan_many("m16ib", _paths(), client=client, csv_dt=1e-3, period=1e-3)


@pytest.mark.slow
def test_plan_many_equals_serial_plan_with_failures(client, m16ib):
    """Three paths, one infeasible task (torque below gravity), one bad input, one that cannot
    travel, a payload robot: in input order, identical to serial plan()."""
    paths = _paths()
    heavy = str(bundled_model_path("m16ib").with_name("m16ib_payload20.urdf"))
    weak = np.full(6, 1.0)  # N m: far below the static torque of the arm
    tasks = [PlanTask(p) for p in paths] + [
        PlanTask(paths[0], {"torque_upper": weak}, name="weak"),
        PlanTask(paths[0], {"num_points": 2}, name="bad_grid"),
        PlanTask("not a path", name="not_a_path"),
        PlanTask(paths[2], {"num_points": 120, "jerk_weight": 0.0}, robot=heavy, name="heavy"),
    ]
    seen = []
    outcomes = plan_many(m16ib, tasks=tasks, client=client, num_points=N,
                         progress=lambda done, total, o: seen.append((done, total, o.index)))
    assert [o.index for o in outcomes] == list(range(len(tasks)))
    assert [o.status for o in outcomes] == ["ok"] * 3 + ["infeasible", "error", "error", "ok"]
    assert sorted(i for _, _, i in seen) == list(range(len(tasks)))
    assert [d for d, _, _ in seen] == list(range(1, len(tasks) + 1))

    for path, o in zip(paths, outcomes):
        serial = plan(m16ib, path, num_points=N)
        assert o.result.traversal_time == pytest.approx(serial.traversal_time, rel=1e-9, abs=0)
        np.testing.assert_array_equal(o.result.b, serial.b)
        t = np.linspace(0.0, serial.traversal_time, 200)
        np.testing.assert_allclose(o.result.trajectory.vector_values(t),
                                   serial.trajectory.vector_values(t), rtol=0, atol=1e-12)
        assert o.error is None and o.unwrap() is o.result and o.timings["round_trip"] > 0
    heavy_serial = plan(Robot.from_urdf(heavy), paths[2], num_points=120)
    assert outcomes[6].result.robot_name == "m16ib_payload20"
    assert outcomes[6].result.traversal_time == pytest.approx(heavy_serial.traversal_time,
                                                              rel=1e-9, abs=0)
    assert outcomes[6].result.traversal_time > outcomes[2].result.traversal_time

    weak_o, bad_o, travel_o = outcomes[3:6]
    assert isinstance(weak_o.error, InfeasiblePathError) and weak_o.error.constraint == "torque"
    assert weak_o.error.joint in m16ib.joint_names and weak_o.result is None
    with pytest.raises(InfeasiblePathError):
        weak_o.unwrap()
    assert type(bad_o.error) is ValueError and "num_points" in str(bad_o.error)
    assert "planner.py" in bad_o.error.remote_traceback
    assert "JointPath" in str(travel_o.error) and travel_o.worker == ""  # never left the caller

    # Built once per worker process and cached: one cold lookup per (worker, robot).
    ran = [o for o in outcomes if o.worker]
    cold = {(o.worker, o.result.robot_name if o.result else "m16ib") for o in ran
            if o.timings["robot_build"] > 0}
    assert len(cold) == sum(o.timings["robot_build"] > 0 for o in ran) <= 2 * 2
    row = outcomes[0].summary()
    assert row["status"] == "ok" and row["torque_ratio [-]"] <= 1.0 + 1e-3
    assert row["traversal_time [s]"] == outcomes[0].result.traversal_time


@pytest.mark.slow
@needs_dask
def test_plan_many_starts_and_closes_its_own_cluster(m16ib):
    outcomes = plan_many("m16ib", _paths()[:1], workers=1, num_points=N)
    assert outcomes[0].ok
    assert outcomes[0].result.traversal_time == pytest.approx(
        plan(m16ib, _paths()[0], num_points=N).traversal_time, rel=1e-9, abs=0)


def test_plan_iter_streams_and_stops_early(client):
    from drake_topt.batch import plan_iter

    stream = plan_iter("m16ib", _paths() + ["not a path"], client=client, num_points=N)
    assert stream.total == 4
    first = next(stream)  # tasks that could not be sent come first
    assert (first.index, first.status) == (3, "error")
    second = next(stream)
    stream.close()  # cancels the rest
    assert second.ok and second.index in (0, 1, 2)
    assert not [k for k in client.futures if str(k).startswith("drake_topt-plan-")]


def test_plan_many_reissues_worker_warnings(client, m16ib):
    from drake_topt.verification import PlanVerificationWarning

    # A loose grid and a strict tolerance: the plan exceeds its limits between grid points.
    # repair=False is the paper's single solve, which returns the plan with a warning.
    with pytest.warns(PlanVerificationWarning, match="strict"):
        (o,) = plan_many(m16ib, tasks=[PlanTask(_paths()[0], name="strict")], client=client,
                         num_points=8, verify_tolerance=1e-9, repair=False)
    assert o.status == "failed" and o.result is not None and o.error is None and o.warnings


def test_plan_many_returns_an_unverified_plan_with_its_error(client, m16ib):
    from drake_topt import PlanOptions, PlanVerificationError

    # With the repair on but no repair rounds allowed, a plan that fails its check raises
    # PlanVerificationError: the batch keeps going, and the plan comes back for inspection.
    (o,) = plan_many(m16ib, tasks=[PlanTask(_paths()[0], name="strict")], client=client,
                     options=PlanOptions(num_points=8, verify_tolerance=1e-9,
                                         max_repair_rounds=0))
    assert o.status == "failed" and isinstance(o.error, PlanVerificationError)
    assert o.result is not None and not o.result.verification.passed


# ---------------------------------------------------------------------------- CLI
def test_cli_batch(client, tmp_path, m16ib):
    from drake_topt.cli import main

    np.savetxt(tmp_path / "b.csv", BASE + 0.05, delimiter=",")
    waypoints = json.dumps(BASE.tolist())
    (tmp_path / "tasks.yaml").write_text(f"""
robot: {{model: m16ib}}
defaults: {{options: {{num_points: {N}, verify_tolerance: 0.002}}}}
tasks:
  - name: a
    waypoints: {waypoints}
  - name: b
    path_file: b.csv
    options: {{num_points: 120}}
  - name: weak
    path_file: b.csv
    torque_upper: [1, 1, 1, 1, 1, 1]
  - name: missing
    path_file: nowhere.csv
""")
    out = tmp_path / "out"
    rc = main(["batch", str(tmp_path / "tasks.yaml"), "--out", str(out),
               "--scheduler", client.scheduler.address])
    assert rc == 3  # two tasks are not ok
    rows = json.loads((out / "summary.json").read_text())
    assert [(r["task"], r["status"]) for r in rows] == [("a", "ok"), ("b", "ok"),
                                                         ("weak", "infeasible"), ("missing", "error")]
    # Task b: its own num_points, the defaults' verify_tolerance (options merge field by field).
    serial = plan(m16ib, JointPath.from_waypoints(BASE + 0.05), num_points=120,
                  verify_tolerance=0.002)
    assert rows[1]["traversal_time [s]"] == pytest.approx(serial.traversal_time, rel=1e-9, abs=0)
    serial_csv = serial.write_csv(tmp_path / "serial.csv")
    assert (out / "b" / "trajectory.csv").read_text() == serial_csv.read_text()  # made on a worker
    result = json.loads((out / "b" / "result.json").read_text())
    assert result["num_points"] == 120 and result["status"] == "ok"
    assert (out / "a" / "trajectory.csv").read_text().startswith("t [s],q_joint_1 [rad]")
    error = json.loads((out / "weak" / "error.json").read_text())
    assert error["error"] == "InfeasiblePathError" and error["attributes"]["constraint"] == "torque"
    assert "nowhere.csv" in rows[3]["error"]
    header = (out / "summary.csv").read_text().splitlines()[0]
    assert "traversal_time [s]" in header and "torque_ratio [-]" in header


def test_plan_many_streams_are_made_on_the_workers(client, m16ib):
    """A task's period and exports: the stream check and the files come back from the worker,
    the same numbers as the caller's own stream of the same plan."""
    import io

    import yaml

    path = _paths()[0]
    tasks = [PlanTask(path, name="plain"),
             PlanTask(path, name="streamed", period=0.004, exports=("s.yaml", "s.npz")),
             PlanTask(path, name="batch_period", exports=("s.json",))]
    plain, streamed, batch_period = plan_many(m16ib, tasks=tasks, client=client, num_points=N,
                                              period=0.002)
    serial = plan(m16ib, path, num_points=N)
    assert plain.ok and plain.files == {} and plain.stream_check.period == 0.002
    assert streamed.ok and streamed.stream_check.period == 0.004
    assert streamed.stream_check.passed and streamed.stream_check.rest_end
    assert set(streamed.files) == {"s.yaml", "s.npz"} and batch_period.stream_check.period == 0.002
    mine = serial.sample(0.004)
    with np.load(io.BytesIO(streamed.files["s.npz"])) as data:
        np.testing.assert_array_equal(data["t_ns"], mine["t_ns"])
        np.testing.assert_allclose(data["tau"], mine["tau"], rtol=1e-9, atol=1e-9)
    points = yaml.safe_load(streamed.files["s.yaml"].decode())["points"]
    np.testing.assert_allclose([p["positions"] for p in points], mine["q"], rtol=0, atol=1e-12)
    row = streamed.summary()
    assert row["stream_passed"] and row["stream_period [s]"] == 0.004
    worst = serial.verify_stream(0.004).worst
    assert row["stream_worst"] == worst.name
    assert row["stream_worst_ratio [-]"] == pytest.approx(worst.max_ratio, rel=1e-9)


def test_plan_many_fails_a_task_whose_stream_is_refused(client, m16ib):
    """The plan stays the result; the refusal is the error; no files."""
    from drake_topt import PlanOptions

    # The CLI tests' coarse single solve: 6 % over the velocity limit between grid points.
    path = JointPath.from_waypoints(np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2],
                                              [0.2, 0.4, 0.0, 0.5, -0.9, 0.8],
                                              [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]]))
    with pytest.warns(Warning):
        (o,) = plan_many(m16ib, tasks=[PlanTask(path, name="coarse", exports=("s.csv",))],
                         client=client, options=PlanOptions(num_points=12, midpoint_rows=False,
                                                            repair=False))
    assert o.status == "failed" and o.result is not None and o.files == {}
    assert type(o.error) is ValueError and "is refused" in str(o.error)
    assert not o.stream_check.passed


def test_cli_batch_period_and_export(client, tmp_path):
    import yaml

    from drake_topt.cli import main

    waypoints = json.dumps(BASE.tolist())
    (tmp_path / "tasks.yaml").write_text(f"""
robot: m16ib
defaults: {{options: {{num_points: {N}}}, period: 0.004}}
tasks:
  - name: a
    waypoints: {waypoints}
    export: [traj.yaml, sub/traj.npz]
  - name: b
    waypoints: {waypoints}
    period: 0.002
    export: traj.json
""")
    out = tmp_path / "out"
    assert main(["batch", str(tmp_path / "tasks.yaml"), "--out", str(out),
                 "--scheduler", client.scheduler.address]) == 0
    points = yaml.safe_load((out / "a" / "traj.yaml").read_text())["points"]
    ns = [p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"] for p in points]
    assert ns == [4_000_000 * k for k in range(len(ns))]
    with np.load(out / "a" / "sub" / "traj.npz") as npz:
        assert npz["t_ns"].tolist() == ns and float(npz["period"]) == 0.004
    for task, period in (("a", 0.004), ("b", 0.002)):
        t = np.loadtxt(out / task / "trajectory.csv", delimiter=",", skiprows=1)[:, 0]
        np.testing.assert_allclose(np.diff(t), period, rtol=1e-6)
        check = json.loads((out / task / "result.json").read_text())["stream_check"]
        assert check["period_s"] == period and check["passed"]
    b = json.loads((out / "b" / "traj.json").read_text())["points"]
    assert [p["time_from_start"]["nanosec"] % 2_000_000 for p in b] == [0] * len(b)
    assert len(b) - 1 in (2 * (len(points) - 1) - 1, 2 * (len(points) - 1))  # same t_f
    rows = json.loads((out / "summary.json").read_text())
    assert [(r["task"], r["stream_period [s]"], r["stream_passed"]) for r in rows] == [
        ("a", 0.004, True), ("b", 0.002, True)]


@needs_dask
@pytest.mark.parametrize("text, message", [
    ("tasks: []", "lists no tasks"),
    ("tasks: [{name: a, waypoints: [[0, 1], [1, 2]]}, {name: a, path_file: x.csv}]", "used twice"),
    ("tasks: [{name: ../up, path_file: x.csv}]", "plain folder name"),
    ("tasks: [{nmae: a}]", "unknown to the schema"),
    ("tasks: [{name: a, options: {num_pointz: 3}}]", "task 'a'"),
    ("defaults: {jerk_weight: [1]}\ntasks: [{name: a}]", "jerk_weight"),
    ("tasks: [{name: a, waypoints: [[0, 1]}]", "malformed YAML"),
    ("robot: {model: nowhere.urdf}\ntasks: [{path_file: x.csv}]", "neither a bundled model"),
    ("tasks: [{name: a, path_file: x.csv, export: a.txt}]", "cannot tell the format"),
    ("tasks: [{name: a, path_file: x.csv, export: ../a.csv}]", "plain relative file name"),
    ("defaults: {period: 0}\ntasks: [{name: a}]", "defaults: period must be a finite number"),
    ("tasks: [{name: a, period: fast}]", "task 'a': period must be a finite number"),
    ("robot: m16ib\ntasks: [{name: a}]\nrobot: puma560\n",
     "key 'robot' is given twice (lines 1 and 3)"),
    ("tasks:\n  - name: a\n    jerk_weight: 0.0\n    jerk_weight: 0.02\n",
     "key 'jerk_weight' is given twice (lines 3 and 4)"),
])
def test_cli_batch_bad_tasks_file(tmp_path, capsys, text, message):
    from drake_topt.cli import main

    (tmp_path / "tasks.yaml").write_text(text)
    assert main(["batch", str(tmp_path / "tasks.yaml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("drake-topt: error: ") and message in err[-1]


@pytest.mark.parametrize("text, key, lines", [
    ("defaults:\n  period: 0.002\n  period: 0.004\ntasks: [{name: a}]\n", "period", (2, 3)),
    ("defaults:\n  options: {num_points: 80, num_points: 90}\ntasks: [{name: a}]\n",
     "num_points", (2, 2)),
    ("tasks:\n  - name: a\n  - name: b\n    options:\n      repair: false\n"
     "      repair: true\n", "repair", (5, 6)),
    ("tasks:\n  - name: a\n    acceleration_ramp: !PowerRamp\n      exponent: 0.5\n"
     "      exponent: 0.3\n", "exponent", (4, 5)),
    ("tasks:\n  - name: a\n    name: b\n", "name", (2, 3)),
])
def test_a_tasks_file_with_a_key_given_twice_is_refused(tmp_path, text, key, lines):
    """At any level (top, defaults, a task, its options, a tagged ramp), naming the key and its
    two lines; the last value used to win silently."""
    from drake_topt.batch.tasks_file import load_tasks_file

    f = tmp_path / "tasks.yaml"
    f.write_text(text)
    where = f"lines {lines[0]} and {lines[1]}" if lines[0] != lines[1] else f"line {lines[0]}"
    with pytest.raises(ValueError) as info:
        load_tasks_file(f)
    assert str(info.value).startswith(f"tasks file {f}: key '{key}' is given twice (")
    assert where in str(info.value)


def test_a_tasks_file_may_merge_and_override(tmp_path):
    from drake_topt.batch.tasks_file import load_tasks_file

    f = tmp_path / "tasks.yaml"
    f.write_text("defaults:\n  options: &coarse {num_points: 50, friction: false}\n"
                 "tasks:\n  - name: a\n    waypoints: [[0, 0, 0, 0, 0, 0], [0.1, 0, 0, 0, 0, 0]]\n"
                 "    options: {<<: *coarse, num_points: 70}\n")
    (task,) = load_tasks_file(f)
    assert (task.problem.options.num_points, task.problem.options.friction) == (70, False)


@needs_dask
def test_cli_batch_bad_flags(tmp_path, capsys):
    from drake_topt.cli import main

    assert main(["batch", str(tmp_path / "nowhere.yaml")]) == 2
    assert "tasks file not found" in capsys.readouterr().err

    (tmp_path / "tasks.yaml").write_text("tasks: [{path_file: x.csv}]")
    assert main(["batch", str(tmp_path / "tasks.yaml"), "--scheduler", "tcp://x:1",
                 "--workers", "2"]) == 2
    assert "--workers sizes the local cluster" in capsys.readouterr().err
