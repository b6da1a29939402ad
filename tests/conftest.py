"""Shared fixtures: inline robots and paths that every test file can use."""

import functools
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from drake_topt import JointPath, Robot


def one_joint_urdf(*, inertia=0.5, viscous=2.0, coulomb=3.0, effort=20.0, rotor=1e-4, gear=50.0,
                   velocity=100.0, axis="0 0 1"):
    """A single revolute joint about the vertical axis (no gravity torque): the closed-form case."""
    return f"""<?xml version="1.0"?>
<robot name="one_joint" xmlns:drake="http://drake.mit.edu">
  <link name="base"/>
  <joint name="weld" type="fixed"><parent link="world"/><child link="base"/></joint>
  <link name="arm"><inertial><mass value="1.0"/><origin xyz="0 0 0"/>
    <inertia ixx="{inertia}" iyy="{inertia}" izz="{inertia}" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="{axis}"/>
    <limit lower="-10" upper="10" effort="{effort}" velocity="{velocity}"/>
    <dynamics damping="{viscous}" friction="{coulomb}"/></joint>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type>
    <joint name="j1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m1"><drake:rotor_inertia value="{rotor}"/><drake:gear_ratio value="{gear}"/>
    </actuator></transmission>
</robot>"""


@functools.cache
def _analysis_script(name: str):
    path = Path(__file__).resolve().parents[1] / "analysis" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def analysis_script():
    """The loader of the scripts under analysis/ (not a package): ``analysis_script("bench_planner")``
    is analysis/bench_planner.py as a module, loaded once."""
    return _analysis_script


@pytest.fixture(scope="session")
def m16ib():
    return Robot.bundled("m16ib")


@pytest.fixture(scope="session")
def m16ib_path(m16ib):
    """A smooth joint path through five postures of the bundled arm (not-a-knot spline)."""
    Q = np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2],
                  [-0.2, 0.35, 0.0, 0.6, -0.9, 0.6],
                  [0.3, 0.2, -0.3, 0.2, -0.6, 1.0],
                  [0.7, 0.45, 0.1, -0.2, -0.8, 1.2],
                  [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]])
    return JointPath.from_waypoints(Q)


@pytest.fixture(scope="session")
def m16ib_default_path(m16ib):
    """The bundled m16ib's default Cartesian path (the paper's Fig. 1 kind) in joint space."""
    from drake_topt import CartesianPath

    cartesian, q_seed = CartesianPath.default_for("m16ib")
    return cartesian.to_joint_path(m16ib, q_seed=q_seed)[0]
