"""Exports of the setpoint stream: CSV, npz, and ROS 2 JointTrajectory fields as JSON and YAML."""

import json
import re

import numpy as np
import pytest
import yaml

from drake_topt import plan
from drake_topt.stream import csv_columns

N = 150
PERIOD = 4e-3

#: The ROS 2 message definitions the JSON and YAML exports follow (trajectory_msgs,
#: builtin_interfaces and std_msgs of ROS 2 Humble/Jazzy, as their .msg files state them).
MESSAGES = {
    "trajectory_msgs/JointTrajectory": """
# The header is used to specify the coordinate frame and the reference time for
# the trajectory durations
std_msgs/Header header

# The names of the active joints in each trajectory point. These names are
# ordered and must correspond to the values in each trajectory point.
string[] joint_names

# Array of trajectory points, which describe the positions, velocities,
# accelerations and/or efforts of the joints at each time point.
JointTrajectoryPoint[] points
""",
    "trajectory_msgs/JointTrajectoryPoint": """
# Each trajectory point specifies either positions[, velocities[, accelerations]]
# or positions[, effort] for the trajectory to be executed.
# All specified values are in the same order as the joint names in JointTrajectory.msg.

# Single DOF joint positions for each joint relative to their "0" position.
float64[] positions

# Rate of change in position of each joint.
float64[] velocities

# Rate of change in velocity of each joint.
float64[] accelerations

# Torque or force applied at each joint.
float64[] effort

# Desired time from the trajectory start to arrive at this trajectory point.
builtin_interfaces/Duration time_from_start
""",
    "builtin_interfaces/Duration": """
# Duration defines a period between two time points.
# Seconds component, range is valid over any possible int32 value.
int32 sec

# Nanoseconds component in the range of [0, 10e9).
uint32 nanosec
""",
    "std_msgs/Header": """
builtin_interfaces/Time stamp
string frame_id
""",
    "builtin_interfaces/Time": """
int32 sec
uint32 nanosec
""",
}

#: Fields an export may leave out (the controller then starts the trajectory on arrival).
OPTIONAL = {("trajectory_msgs/JointTrajectory", "header")}


def _definition(name) -> dict:
    """field name -> type of a message, from its written-out .msg definition."""
    fields = {}
    for line in MESSAGES[name].splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            kind, field = line.split()
            fields[field] = kind
    return fields


def _resolve(kind, package) -> str:
    base = kind[:-2] if kind.endswith("[]") else kind
    if base[0].isupper() and "/" not in base:  # a message of the same package
        base = f"{package}/{base}"
    return base + ("[]" if kind.endswith("[]") else "")


def _check(value, kind, package, where):
    """``value`` (loaded from JSON or YAML) has the ROS 2 type ``kind``."""
    kind = _resolve(kind, package)
    if kind.endswith("[]"):
        assert isinstance(value, list), where
        for i, item in enumerate(value):
            _check(item, kind[:-2], package, f"{where}[{i}]")
        return
    if kind == "float64":
        assert type(value) is float, (where, value)
    elif kind == "int32":
        assert type(value) is int and -2**31 <= value < 2**31, (where, value)
    elif kind == "uint32":
        assert type(value) is int and 0 <= value < 2**32, (where, value)
    elif kind == "string":
        assert type(value) is str, (where, value)
    else:
        _check_message(value, kind, where)


def _check_message(value, name, where):
    assert isinstance(value, dict), where
    fields = _definition(name)
    assert set(value) <= set(fields), (where, set(value) - set(fields))
    missing = {f for f in fields if f not in value and (name, f) not in OPTIONAL}
    assert not missing, (where, missing)
    for field, kind in fields.items():
        if field in value:
            _check(value[field], kind, name.split("/")[0], f"{where}.{field}")


@pytest.fixture(scope="module")
def result(m16ib, m16ib_path):
    return plan(m16ib, m16ib_path, num_points=N)


@pytest.fixture(scope="module")
def stream(result):
    return result.sample(PERIOD)


def _load(path):
    text = path.read_text()
    return json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)


@pytest.mark.parametrize("suffix", [".json", ".yaml", ".yml"])
def test_ros_exports_load_back_into_the_same_numbers(result, stream, tmp_path, suffix):
    path = result.write_trajectory(tmp_path / f"traj{suffix}", period=PERIOD)
    data = _load(path)
    assert data["joint_names"] == list(result.joint_names)
    points = data["points"]
    assert len(points) == stream["t"].size
    for field, key in (("positions", "q"), ("velocities", "qd"), ("accelerations", "qdd"),
                       ("effort", "tau")):
        np.testing.assert_array_equal(np.array([p[field] for p in points]), stream[key])
    ns = np.array([p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"]
                   for p in points])
    np.testing.assert_array_equal(ns, np.arange(len(points)) * 4_000_000)  # exact, no drift
    assert all(p["time_from_start"]["nanosec"] < 10**9 for p in points)
    assert points[-1]["velocities"] == [0.0] * 6  # ends on a setpoint at rest


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_ros_exports_follow_the_message_definitions(result, tmp_path, suffix):
    data = _load(result.write_trajectory(tmp_path / f"traj{suffix}", period=PERIOD))
    _check_message(data, "trajectory_msgs/JointTrajectory", "trajectory")
    n = len(data["joint_names"])
    for point in data["points"]:
        assert {len(point[f]) for f in ("positions", "velocities", "accelerations",
                                        "effort")} == {n}


def test_message_definitions_parse():
    """The checker reads the written-out definitions as intended."""
    assert _definition("trajectory_msgs/JointTrajectoryPoint") == {
        "positions": "float64[]", "velocities": "float64[]", "accelerations": "float64[]",
        "effort": "float64[]", "time_from_start": "builtin_interfaces/Duration"}
    assert _resolve("JointTrajectoryPoint[]", "trajectory_msgs") == \
        "trajectory_msgs/JointTrajectoryPoint[]"
    with pytest.raises(AssertionError):
        _check_message({"joint_names": ["a"], "points": [], "extra": 1},
                       "trajectory_msgs/JointTrajectory", "t")
    with pytest.raises(AssertionError):
        _check({"sec": 1.5, "nanosec": 0}, "builtin_interfaces/Duration", "", "d")


def test_yaml_floats_are_floats_for_pyyaml(result, tmp_path):
    """PyYAML (YAML 1.1) reads 1e-05 as a string: exponents are written as 1.0e-05."""
    text = result.write_trajectory(tmp_path / "traj.yaml", period=PERIOD).read_text()
    assert not re.search(r"[\s\[,-]\d+e[-+]", text)
    from drake_topt.stream import _yaml_float

    for x in (1e-05, -3e+20, 0.1, -0.0, 123456789.0, 5e-324):
        back = yaml.safe_load(_yaml_float(x))
        assert type(back) is float and back == x


def test_npz_round_trip(result, stream, tmp_path):
    path = result.write_trajectory(tmp_path / "traj.npz", period=PERIOD)
    with np.load(path, allow_pickle=False) as data:
        for key in ("t", "t_ns", "q", "qd", "qdd", "tau", "motor_tau"):
            np.testing.assert_array_equal(data[key], stream[key])
        assert data["joint_names"].tolist() == list(result.joint_names)
        assert float(data["period"]) == PERIOD


def test_csv_round_trip_and_write_csv(result, stream, tmp_path):
    path = result.write_trajectory(tmp_path / "traj.csv", period=PERIOD)
    header = path.read_text().splitlines()[0].split(",")
    assert header == csv_columns(result.joint_names, geared=True)
    assert header[:2] == ["t [s]", "q_joint_1 [rad]"]
    assert header[-1] == "tau_motor_joint_6 [N m motor side]"
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    expected = np.column_stack([stream[k] for k in ("t", "q", "qd", "qdd", "tau", "motor_tau")])
    np.testing.assert_allclose(table, expected, rtol=6e-9, atol=1e-300)  # 9 significant digits
    # write_csv: the same file (its old keyword dt too), whatever the suffix.
    assert result.write_csv(tmp_path / "a.txt", PERIOD).read_text() == path.read_text()
    assert result.write_csv(tmp_path / "b.csv", dt=PERIOD).read_text() == path.read_text()
    default = np.loadtxt(result.write_csv(tmp_path / "c.csv"), delimiter=",", skiprows=1)
    np.testing.assert_allclose(np.diff(default[:, 0]), 1e-3, rtol=1e-6)


def test_unknown_suffix_lists_the_formats(result, tmp_path):
    with pytest.raises(ValueError, match=r"suffix '\.txt': use one of \.csv, \.npz, \.json, "
                                         r"\.yaml, \.yml"):
        result.write_trajectory(tmp_path / "traj.txt")
    with pytest.raises(ValueError, match="suffix ''"):
        result.write_trajectory(tmp_path / "traj")
    with pytest.raises(ValueError, match="period must be a finite number"):
        result.write_trajectory(tmp_path / "traj.yaml", period=-1.0)
