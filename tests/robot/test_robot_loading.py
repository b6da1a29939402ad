"""Loading robots as users have them: model files shaped like published descriptions
(tests/fixtures), a plant built here, keyword overrides, RobotSpec, and the derived drive.

Each fixture either plans and verifies, or fails with the promised message. No network, no ROS.
"""

import builtins
import logging
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import MultibodyForces
from pydrake.systems.framework import DiagramBuilder

from drake_topt import JointPath, plan
from drake_topt.drive import DriveParameters
from drake_topt.robot import Robot, load_robot
from drake_topt.robot_spec import RobotSpec

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
PACKAGE = FIXTURES / "acme_arm_description"
ACME = PACKAGE / "urdf" / "acme_arm.urdf"
ACME_XACRO = PACKAGE / "urdf" / "acme_arm.urdf.xacro"
BARE = FIXTURES / "bare" / "bare_arm.urdf"
ZERO_EFFORT = FIXTURES / "bare" / "zero_effort_arm.urdf"
KINEMATIC = FIXTURES / "bare" / "kinematic_arm.urdf"
MIMIC = FIXTURES / "bare" / "mimic_arm.urdf"
SDF = FIXTURES / "sdf_arm" / "sdf_arm.sdf"
MJCF = FIXTURES / "mjcf_arm" / "mjcf_arm.xml"
SCENE = FIXTURES / "scene.dmd.yaml"
PACKAGES = {"acme_arm_description": str(PACKAGE)}

Q3 = np.array([[-1.0, -0.5, 0.8], [0.0, 0.3, -0.2], [0.9, 0.6, 0.5]])  # rad, 3-joint arms
Q2 = np.array([[-0.8, 0.5], [0.3, -0.6], [1.0, 0.4]])  # rad, 2-joint arms
# The fixtures' speed limits (2-3 rad/s) bind near the path ends, where the planner's N = 200
# grid overshoots them by up to 0.8 % between grid points (a planner matter, not loading):
# the planning tests lift them so the torque limits decide.
FAST = 10.0  # rad/s


def _plan(robot, Q):
    result = plan(robot, JointPath.from_waypoints(Q), num_points=200)
    assert result.verification.passed, result.verification
    return result


def _independent_torque(plant, result, coulomb):
    """tau = M q'' + C q' - tau_g + damping + Fc sgn(q') at the interior grid points of a plan,
    by Drake's recursive inverse dynamics on ``plant`` (parsed separately from the robot)."""
    context = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)
    out = []
    for k in range(1, result.t.size - 1):
        q = np.asarray(result.trajectory.value(result.t[k])).ravel()
        plant.SetPositions(context, q)
        plant.SetVelocities(context, result.qd[k])
        plant.CalcForceElementsContribution(context, forces)
        out.append(plant.CalcInverseDynamics(context, result.qdd[k], forces)
                   + coulomb * np.sign(result.qd[k]))
    return np.array(out)


# ------------------------------------------------------------------------------ URDF + packages
def test_package_urdf_loads_with_efforts_without_transmissions_and_coulomb():
    robot = Robot.from_file(ACME)  # package.xml above the file resolves package://
    assert robot.joint_names == ("joint_1", "joint_2", "joint_3")
    np.testing.assert_array_equal(robot.torque_upper, [60.0, 90.0, 35.0])  # <limit effort>
    np.testing.assert_array_equal(robot.torque_lower, [-60.0, -90.0, -35.0])
    np.testing.assert_array_equal(robot.coulomb, [2.0, 3.0, 1.0])  # <dynamics friction>
    np.testing.assert_array_equal(robot.viscous, [1.5, 2.0, 0.5])
    np.testing.assert_array_equal(robot.velocity_upper, [2.5, 2.5, 3.0])
    np.testing.assert_array_equal(robot.gear_ratio, [1.0, 1.0, 1.0])  # no gears: 1
    assert robot.tool_frame == "tool0"
    assert any("welded" in note for note in robot.notes)  # no world link in the file
    assert robot.plant.num_positions() == 3  # not 3 + 7 of a floating base


def test_package_urdf_plans_and_matches_independent_inverse_dynamics():
    robot = Robot.from_file(ACME, velocity_limits=FAST)
    result = _plan(robot, Q3)
    assert 0.99 <= result.verification.max_torque_ratio <= 1.002  # torque limited
    # A separately parsed plant: Drake's own parser, the same file, welded by hand.
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.package_map().Add("acme_arm_description", str(PACKAGE))
    parser.AddModels(str(ACME))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
    plant.Finalize()
    tau = _independent_torque(plant, result, np.array([2.0, 3.0, 1.0]))
    np.testing.assert_allclose(tau, result.tau[1:-1], atol=1e-6 * 90.0)


def test_rotor_inertia_and_gear_overrides_enter_the_mass_matrix():
    plain = Robot.from_file(ACME)
    geared = Robot.from_file(ACME, gear_ratio=[100.0, 120.0, 80.0],
                             rotor_inertia={"joint_1": 2e-4, "joint_2": 3e-4, "joint_3": 5e-5})
    q = np.array([0.3, -0.4, 0.9])
    masses = []
    for robot in (plain, geared):
        context = robot.plant.CreateDefaultContext()
        robot.plant.SetPositions(context, q)
        masses.append(robot.plant.CalcMassMatrix(context))
    reflected = np.array([2e-4 * 100.0 ** 2, 3e-4 * 120.0 ** 2, 5e-5 * 80.0 ** 2])
    np.testing.assert_allclose(masses[1] - masses[0], np.diag(reflected), atol=1e-12)
    np.testing.assert_allclose(geared.motor_torque_upper, [0.6, 0.75, 35.0 / 80.0])
    # ... and in the plants built later, unless asked to leave them out.
    rebuilt = geared.make_plant()
    context = rebuilt.CreateDefaultContext()
    rebuilt.SetPositions(context, q)
    np.testing.assert_allclose(rebuilt.CalcMassMatrix(context), masses[1], atol=1e-12)
    bare = geared.make_plant(reflected_inertia=False, joint_damping=False)
    context = bare.CreateDefaultContext()
    bare.SetPositions(context, q)
    np.testing.assert_allclose(bare.CalcMassMatrix(context), masses[0], atol=1e-12)
    assert bare.GetJointByName("joint_2").default_damping() == 0.0


def test_package_map_sources(monkeypatch, tmp_path):
    # A copy with no package.xml above it: package:// needs a map.
    copy = tmp_path / "copy" / "acme_arm.urdf"
    copy.parent.mkdir()
    shutil.copy(ACME, copy)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    lost = Robot.from_file(copy)  # the planning plant has no geometry: loads
    with pytest.raises(ValueError, match="acme_arm_description"):
        lost.make_plant(DiagramBuilder())
    for package_map in (PACKAGES, _drake_package_map()):
        robot = Robot.from_file(copy, package_map=package_map)
        robot.make_plant(DiagramBuilder())
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(FIXTURES))
    Robot.from_file(copy).make_plant(DiagramBuilder())
    with pytest.raises(ValueError, match=r"package_map\['nope'\]: folder not found"):
        Robot.from_file(copy, package_map={"nope": str(tmp_path / "missing")})


def _drake_package_map():
    package_map = PackageMap.MakeEmpty()
    package_map.Add("acme_arm_description", str(PACKAGE))
    return package_map


def test_collision_meshes_drake_cannot_use_are_dropped_with_a_note(caplog):
    robot = Robot.from_file(ACME)
    builder = DiagramBuilder()
    with caplog.at_level(logging.WARNING, logger="drake_topt.robot"):
        plant, scene_graph = robot.make_plant(builder)
    assert "dropped 3 collision geometries" in caplog.text and "link.stl" in caplog.text
    inspector = scene_graph.model_inspector()
    # 4 .obj visuals + the box collision of link_2 remain.
    assert inspector.num_geometries() == 5
    # Drake's own parse of the same file fails on the .stl collision mesh.
    builder = DiagramBuilder()
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph

    drake_plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    parser = Parser(drake_plant)
    parser.package_map().Add("acme_arm_description", str(PACKAGE))
    with pytest.raises(RuntimeError, match="MakeConvexHull"):
        parser.AddModels(str(ACME))


# ------------------------------------------------------------------------------ the bare arm
def test_no_transmissions_no_world_link_plans_and_verifies():
    robot = Robot.from_file(BARE, velocity_limits=FAST)
    assert robot.plant.num_actuators() == 3
    assert any("actuators added" in note for note in robot.notes)
    result = _plan(robot, Q3)
    # Same arm as the package fixture: same plan.
    reference = _plan(Robot.from_file(ACME, velocity_limits=FAST), Q3)
    assert result.traversal_time == pytest.approx(reference.traversal_time, rel=1e-9)


def test_base_pose_and_floating_base():
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, np.pi / 2), [0.5, 0.0, 1.0])
    robot = Robot.from_file(BARE, base=X_WB)
    home = Robot.from_file(BARE)
    poses = []
    for r in (home, robot):
        context = r.plant.CreateDefaultContext()
        poses.append(r.plant.GetFrameByName("tool0").CalcPoseInWorld(context))
    np.testing.assert_allclose((X_WB @ poses[0]).GetAsMatrix4(), poses[1].GetAsMatrix4(),
                               atol=1e-12)
    rebuilt = robot.make_plant()
    np.testing.assert_allclose(rebuilt.GetFrameByName("tool0").CalcPoseInWorld(
        rebuilt.CreateDefaultContext()).GetAsMatrix4(), poses[1].GetAsMatrix4(), atol=1e-12)
    with pytest.raises(ValueError, match="base='floating' is not supported.*fixed-base"):
        Robot.from_file(BARE, base="floating")
    with pytest.raises(ValueError, match="RigidTransform"):
        Robot.from_file(BARE, base=[0, 0, 1])


def test_two_free_bodies_and_multi_dof_joints_are_refused():
    text = BARE.read_text().replace("</robot>", """
  <link name="loose_box"><inertial><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>""")
    with pytest.raises(ValueError, match=r"2 bodies have no joint.*base_link.*loose_box"):
        Robot.from_urdf(text)
    text = BARE.read_text().replace("<robot name=\"bare_arm\">", """<robot name="bare_arm">
  <link name="world"/>
  <joint name="slide" type="planar"><parent link="world"/><child link="base_link"/>
    <axis xyz="0 0 1"/></joint>""")
    with pytest.raises(ValueError, match="joint 'slide'.*single-dof"):
        Robot.from_urdf(text)


def test_effort_zero_names_the_joints_and_the_override():
    with pytest.raises(ValueError, match=r"\['joint_2', 'joint_3'\].*torque_limits="):
        Robot.from_file(ZERO_EFFORT)
    robot = Robot.from_file(ZERO_EFFORT, torque_limits={"joint_2": 90.0, "joint_3": 35.0},
                            velocity_limits=FAST)
    np.testing.assert_array_equal(robot.torque_upper, [60.0, 90.0, 35.0])
    limits = {robot.plant.get_joint_actuator(i).joint().name():
              robot.plant.get_joint_actuator(i).effort_limit()
              for i in robot.plant.GetJointActuatorIndices()}
    assert limits == {"joint_1": 60.0, "joint_2": 90.0, "joint_3": 35.0}  # on the plant too
    reference = _plan(Robot.from_file(BARE, velocity_limits=FAST), Q3)
    assert _plan(robot, Q3).traversal_time == pytest.approx(reference.traversal_time, rel=1e-9)


def test_massless_links_are_refused_unless_allowed():
    with pytest.raises(ValueError, match=r"\['link_1', 'link_2', 'link_3', 'tool0'\] have no "
                                         r"mass.*allow_massless=True"):
        Robot.from_file(KINEMATIC)
    robot = Robot.from_file(KINEMATIC, allow_massless=True)
    assert robot.massless and robot.massless_links == ("link_1", "link_2", "link_3", "tool0")
    assert not Robot.from_file(BARE).massless and Robot.from_file(BARE).massless_links == ()
    # One massless link in a massive arm: refused too, but the robot is not "massless".
    text = BARE.read_text()
    start = text.index("<inertial>", text.index('<link name="link_3">'))
    text = text[:start] + text[text.index("</inertial>", start) + len("</inertial>"):]
    with pytest.raises(ValueError, match=r"\['link_3', 'tool0'\] have no mass"):
        Robot.from_urdf(text)
    partial = Robot.from_urdf(text, allow_massless=True)
    assert not partial.massless and partial.massless_links == ("link_3", "tool0")


def test_mimic_joints_are_refused():
    with pytest.raises(ValueError, match="coupled joints.*'joint_3' mimics joint 'joint_2'"):
        Robot.from_file(MIMIC)


def test_override_validation_names_argument_and_joint():
    with pytest.raises(ValueError, match=r"torque_limits must have one entry per joint"):
        Robot.from_file(BARE, torque_limits=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"viscous\['joint_2'\] must be finite and >= 0"):
        Robot.from_file(BARE, viscous=[0.0, -1.0, 0.0])
    with pytest.raises(ValueError, match=r"coulomb: unknown joints \['elbow'\]"):
        Robot.from_file(BARE, coulomb={"elbow": 1.0})
    with pytest.raises(TypeError, match="unexpected keyword"):
        Robot.from_file(BARE, stiffness=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="unknown format"):
        Robot.from_file(PACKAGE / "meshes" / "link.obj")
    with pytest.raises(ValueError, match="model file not found"):
        Robot.from_file(FIXTURES / "nope.urdf")


# ------------------------------------------------------------------------------ xacro
def test_xacro_expands_with_find_and_args():
    robot = Robot.from_file(ACME_XACRO)  # $(find acme_arm_description) from package.xml
    assert robot.joint_names == ("joint_1", "joint_2", "joint_3")
    np.testing.assert_array_equal(robot.torque_upper, [60.0, 90.0, 35.0])
    np.testing.assert_array_equal(robot.coulomb, [2.0, 3.0, 1.0])
    left = Robot.from_file(ACME_XACRO, xacro_args={"prefix": "left_"}, velocity_limits=FAST)
    assert left.joint_names == ("left_joint_1", "left_joint_2", "left_joint_3")
    assert left.tool_frame == "left_tool0"
    _plan(left, Q3)
    left.make_plant(DiagramBuilder())  # .stl collisions dropped, .obj visuals found
    # The expanded text travels with the robot: rebuilding needs no xacro.
    assert "left_joint_1" in left.urdf_text and "xacro:" not in left.urdf_text


def test_xacro_missing_names_the_extra(monkeypatch):
    real_import = builtins.__import__

    def no_xacro(name, *args, **kwargs):
        if name == "xacro" or name.startswith("xacro."):
            raise ImportError("No module named 'xacro'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_xacro)
    with pytest.raises(ImportError, match=r"pip install drake_topt\[xacro\]"):
        Robot.from_file(ACME_XACRO)


# ------------------------------------------------------------------------------ SDFormat, MJCF
def test_sdformat_reads_friction_drake_ignores_and_plans():
    robot = Robot.from_file(SDF, velocity_limits=FAST)
    assert robot.joint_names == ("shoulder", "elbow")
    np.testing.assert_array_equal(robot.coulomb, [2.5, 0.8])  # <friction>: not in Drake
    np.testing.assert_array_equal(robot.viscous, [1.2, 0.4])
    np.testing.assert_array_equal(robot.torque_upper, [80.0, 30.0])
    assert robot.tool_frame == "tool0"
    result = _plan(robot, Q2)
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(SDF))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    tau = _independent_torque(plant, result, np.array([2.5, 0.8]))
    np.testing.assert_allclose(tau, result.tau[1:-1], atol=1e-6 * 80.0)
    robot.make_plant(DiagramBuilder())  # relative .stl collision URI dropped, .obj visual kept


def test_mjcf_frictionloss_armature_and_motor_gear(tmp_path):
    robot = Robot.from_file(MJCF)
    np.testing.assert_array_equal(robot.coulomb, [0.5, 0.3])  # frictionloss, class 'wrist'
    np.testing.assert_array_equal(robot.viscous, [0.8, 0.2])
    # Drake's reading of the motors: gear ratio = gear, J_m r^2 = armature.
    np.testing.assert_array_equal(robot.gear_ratio, [40.0, 20.0])
    np.testing.assert_allclose(robot.rotor_inertia * robot.gear_ratio ** 2, [0.02, 0.005])
    # Link side gear * ctrlrange = 80; elbow: min(20 * 1.5, forcerange 25). Motor side: ctrl.
    np.testing.assert_array_equal(robot.torque_upper, [80.0, 25.0])
    np.testing.assert_allclose(robot.motor_torque_upper, [2.0, 1.25])
    np.testing.assert_allclose(robot.position_upper, np.radians([115.0, 140.0]))
    _plan(robot, Q2)
    # Without motors Drake drops the armature; the robot keeps it (gear 1) and takes the torque
    # limits from actuatorfrcrange.
    text = MJCF.read_text()
    text = text[:text.index("<actuator>")] + "</mujoco>"
    text = text.replace('range="-115 115"', 'range="-115 115" actuatorfrcrange="-80 80"')
    text = text.replace('range="-140 140"', 'range="-140 140" actuatorfrcrange="-25 25"')
    (tmp_path / "no_motors.xml").write_text(text)
    bare = Robot.from_file(tmp_path / "no_motors.xml")
    np.testing.assert_array_equal(bare.rotor_inertia, [0.02, 0.005])
    np.testing.assert_array_equal(bare.gear_ratio, [1.0, 1.0])
    np.testing.assert_array_equal(bare.torque_upper, [80.0, 25.0])
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(tmp_path / "no_motors.xml"))
    plant.Finalize()
    q = np.array([0.4, -0.7])
    masses = []
    for p in (plant, bare.plant, robot.plant):
        context = p.CreateDefaultContext()
        p.SetPositions(context, q)
        masses.append(p.CalcMassMatrix(context))
    np.testing.assert_allclose(masses[1] - masses[0], np.diag([0.02, 0.005]), atol=1e-12)
    np.testing.assert_allclose(masses[2], masses[1], atol=1e-12)


# ------------------------------------------------------------------------------ directives
def test_model_directives_with_package_map_and_weld():
    robot = Robot.from_file(SCENE, package_map=PACKAGES, velocity_limits=FAST)
    assert robot.name == "acme" and robot.joint_names == ("joint_1", "joint_2", "joint_3")
    np.testing.assert_array_equal(robot.coulomb, [2.0, 3.0, 1.0])
    np.testing.assert_array_equal(robot.torque_upper, [60.0, 90.0, 35.0])
    context = robot.plant.CreateDefaultContext()
    X_WB = robot.plant.GetFrameByName("base_link").CalcPoseInWorld(context)
    np.testing.assert_allclose(X_WB.translation(), [0.0, 0.0, 0.75])
    reference = _plan(Robot.from_file(ACME, velocity_limits=FAST), Q3)
    # Gravity does not care about a yaw of the base.
    assert _plan(robot, Q3).traversal_time == pytest.approx(reference.traversal_time, rel=1e-6)
    robot.make_plant(DiagramBuilder())
    with pytest.raises(ValueError, match="acme_arm_description"):
        Robot.from_file(SCENE, search_upstream=False, ros_package_path=False)


# ------------------------------------------------------------------------------ from_plant
def _add_bare_arm(plant):
    """The user's own model-adding code (their geometry is theirs to get right: here the
    collision and visual elements are left out)."""
    import re

    text = re.sub(r"<(collision|visual)>.*?</\1>", "", BARE.read_text(), flags=re.S)
    instances = Parser(plant).AddModelsFromString(text, "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
    for name, effort in (("joint_1", 60.0), ("joint_2", 90.0), ("joint_3", 35.0)):
        plant.AddJointActuator(f"{name}_motor", plant.GetJointByName(name), effort)
    return instances


def _user_plant():
    plant = MultibodyPlant(0.0)
    _add_bare_arm(plant)
    plant.Finalize()
    return plant


def test_from_plant_reads_the_plant_and_takes_overrides():
    plant = _user_plant()
    robot = Robot.from_plant(plant, coulomb=[2.0, 3.0, 1.0], velocity_limits=FAST)
    assert robot.plant is plant and robot.name == "bare_arm"
    np.testing.assert_array_equal(robot.torque_upper, [60.0, 90.0, 35.0])  # actuator limits
    np.testing.assert_array_equal(robot.viscous, [1.5, 2.0, 0.5])  # joint damping
    reference = _plan(Robot.from_file(BARE, velocity_limits=FAST), Q3)
    assert _plan(robot, Q3).traversal_time == pytest.approx(reference.traversal_time, rel=1e-9)
    with pytest.raises(ValueError, match="viscous for joints.*cannot change after Finalize"):
        Robot.from_plant(plant, viscous=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="add_model="):
        robot.make_plant()
    with pytest.raises(TypeError, match="RobotSpec"):
        pickle.dumps(robot)
    unfinalized = MultibodyPlant(0.0)
    with pytest.raises(ValueError, match="finalized"):
        Robot.from_plant(unfinalized)
    floating = MultibodyPlant(0.0)
    Parser(floating).AddModels(str(BARE))
    floating.Finalize()
    with pytest.raises(ValueError, match="floating base bodies.*base_link"):
        Robot.from_plant(floating)


def test_from_plant_refuses_bad_arguments_with_value_error():
    """Each of these was a TypeError (from pydrake's bindings or from calling add_model)."""
    plant = _user_plant()
    for kw, match in ((dict(model_instance="abc"), "model_instance must be a ModelInstanceIndex"),
                      (dict(model_instance=99), r"model_instance .* 0 to 2\), got 99"),
                      (dict(model_instance=True), "model_instance must be"),
                      (dict(add_model=5), "add_model must be a callable"),
                      (dict(name=5), "name must be a string or None, got 5"),
                      (dict(tool_frame=5), "tool_frame must be a frame name")):
        with pytest.raises(ValueError, match=match):
            Robot.from_plant(plant, **kw)
    assert Robot.from_plant(plant, 2).num_joints == 3  # the int of a ModelInstanceIndex


def test_from_plant_with_add_model_rebuilds_with_overrides():
    plant = _user_plant()
    robot = Robot.from_plant(plant, add_model=_add_bare_arm, coulomb=[2.0, 3.0, 1.0],
                             rotor_inertia=1e-4, gear_ratio=50.0)
    sim_plant, scene_graph = robot.make_plant(DiagramBuilder())
    assert scene_graph is not None
    context = sim_plant.CreateDefaultContext()
    user_context = plant.CreateDefaultContext()
    np.testing.assert_allclose(sim_plant.CalcMassMatrix(context)
                               - plant.CalcMassMatrix(user_context),
                               np.eye(3) * 1e-4 * 50.0 ** 2, atol=1e-12)
    clone = pickle.loads(pickle.dumps(robot))  # add_model is a module-level function
    assert clone.joint_names == robot.joint_names


def test_from_plant_refuses_other_degrees_of_freedom():
    plant = MultibodyPlant(0.0)
    (arm,) = _add_bare_arm(plant)
    Parser(plant, "other").AddModels(str(SDF))  # a second, floating model
    plant.Finalize()
    with pytest.raises(ValueError, match="floating base bodies"):
        Robot.from_plant(plant)
    with pytest.raises(ValueError, match="degrees of freedom outside the robot"):
        Robot.from_plant(plant, arm)


# ------------------------------------------------------------------------------ spec, pickling
def test_robot_spec_yaml_pickle_and_load_robot(tmp_path):
    from pydrake.common.yaml import yaml_load_typed

    (tmp_path / "problem.yaml").write_text(f"""
robot:
  model: {ZERO_EFFORT}
  torque_limits: [60, 90, 35]   # N m
  coulomb: [0.5, 0.5, 0.5]
  base_xyz: [0.0, 0.0, 1.0]
  base_rpy_deg: [0.0, 0.0, 90.0]
""")
    spec = RobotSpec.from_yaml(tmp_path / "problem.yaml", child_name="robot")
    robot = spec.build()
    np.testing.assert_array_equal(robot.torque_upper, [60.0, 90.0, 35.0])
    np.testing.assert_array_equal(robot.coulomb, [0.5, 0.5, 0.5])
    context = robot.plant.CreateDefaultContext()
    np.testing.assert_allclose(robot.plant.GetFrameByName("base_link").CalcPoseInWorld(
        context).translation(), [0.0, 0.0, 1.0])
    clone = pickle.loads(pickle.dumps(spec)).build()
    np.testing.assert_array_equal(clone.torque_upper, robot.torque_upper)
    # A spec with a relative path and package map, relative to its base_dir.
    relative = yaml_load_typed(schema=RobotSpec, data="model: scene.dmd.yaml\n"
                               "package_map: {acme_arm_description: acme_arm_description}\n")
    relative.base_dir = str(FIXTURES)
    assert relative.build().joint_names == ("joint_1", "joint_2", "joint_3")
    assert load_robot("puma560").name == "puma560"
    assert load_robot(str(SDF), coulomb=0.0).coulomb.tolist() == [0.0, 0.0]
    assert load_robot(spec).torque_upper.tolist() == [60.0, 90.0, 35.0]
    with pytest.raises(ValueError, match="neither a bundled model"):
        load_robot("ur5")
    with pytest.raises(ValueError, match="base_xyz must be three"):
        RobotSpec(model="m16ib", base_xyz=[1.0]).build()


def test_pickled_robot_is_the_same_model():
    robot = Robot.from_file(ACME_XACRO, gear_ratio=[100.0, 100.0, 80.0], rotor_inertia=1e-4,
                            torque_limits={"joint_3": 20.0}, base=RigidTransform([0, 0, 0.5]))
    clone = pickle.loads(pickle.dumps(robot))
    for field in ("joint_names", "torque_upper", "coulomb", "viscous", "gear_ratio",
                  "rotor_inertia", "velocity_upper", "tool_frame"):
        np.testing.assert_array_equal(getattr(clone, field), getattr(robot, field))
    q = np.array([0.2, 0.5, -0.3])
    a, b = (r.plant.CreateDefaultContext() for r in (robot, clone))
    robot.plant.SetPositions(a, q)
    clone.plant.SetPositions(b, q)
    np.testing.assert_allclose(clone.plant.CalcMassMatrix(b), robot.plant.CalcMassMatrix(a))
    np.testing.assert_allclose(
        clone.plant.GetFrameByName("tool0").CalcPoseInWorld(b).GetAsMatrix4(),
        robot.plant.GetFrameByName("tool0").CalcPoseInWorld(a).GetAsMatrix4())


# ------------------------------------------------------------------------------ derived drive
def _two_inertia_poles(J_m, J_l, K, D, r, kp, kd, ki):
    """Closed-loop poles of one joint: motor (motor side) on a spring to the link, PID on theta.

    States (theta, theta', phi = r q, phi', z = integral of -theta); link quantities reflected to
    the motor side (J_l / r^2, K / r^2, D / r^2)."""
    k, d, j = K / r ** 2, D / r ** 2, J_l / r ** 2
    A = np.array([
        [0, 1, 0, 0, 0],
        [(-kp - k) / J_m, (-kd - d) / J_m, k / J_m, d / J_m, ki / J_m],
        [0, 0, 0, 1, 0],
        [k / j, d / j, -k / j, -d / j, 0],
        [-1, 0, 0, 0, 0]])
    return np.linalg.eigvals(A)


@pytest.mark.parametrize("which", ["m16ib", "bare"])
def test_drive_for_robot_is_stable_over_postures(which):
    robot = (Robot.bundled("m16ib") if which == "m16ib"
             else Robot.from_file(BARE, gear_ratio=[100.0, 100.0, 80.0], rotor_inertia=2e-4))
    drive = DriveParameters.for_robot(robot, bandwidth_hz=10.0)
    params = drive.resolved(robot)  # validates; motor inertia = the robot's rotor inertia
    np.testing.assert_array_equal(params.motor_inertia, robot.rotor_inertia)
    # Link inertias from a plant without reflected inertia, built separately.
    plant = robot.make_plant(reflected_inertia=False)
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(7)
    lo, hi = np.maximum(robot.position_lower, -np.pi), np.minimum(robot.position_upper, np.pi)
    worst = -np.inf
    for q in np.vstack([np.zeros(robot.num_joints), lo + (hi - lo) * rng.random((15, lo.size))]):
        plant.SetPositions(context, q)
        J_l = np.diag(plant.CalcMassMatrix(context))
        for i in range(robot.num_joints):
            poles = _two_inertia_poles(params.motor_inertia[i], J_l[i], params.stiffness[i],
                                       params.damping[i], params.gear_ratio[i], params.kp[i],
                                       params.kd[i], params.ki[i])
            worst = max(worst, poles.real.max())
    assert worst < 0
    # The stated rule: rigid-drive gains at w = 2 pi 10 Hz; resonance >= 2 x bandwidth; <= 1 deg.
    w = 2 * np.pi * 10.0
    J_d = params.kp / w ** 2
    np.testing.assert_allclose(params.kd, 2 * J_d * w)
    np.testing.assert_allclose(params.ki, 0.2 * params.kp * w)
    assert np.all(params.stiffness * np.radians(1.0) >= robot.torque_upper * (1 - 1e-12))


def test_drive_for_robot_without_rotor_inertia_and_massless():
    robot = Robot.from_file(BARE)
    drive = DriveParameters.for_robot(robot)
    assert drive.allow_inertia_mismatch and min(drive.motor_inertia) > 0
    drive.resolved(robot)
    with pytest.raises(ValueError, match="bandwidth_hz"):
        DriveParameters.for_robot(robot, bandwidth_hz=0.0)
    with pytest.raises(ValueError, match="no link masses"):
        DriveParameters.for_robot(Robot.from_file(KINEMATIC, allow_massless=True))


@pytest.mark.slow
def test_simulate_a_loaded_robot_without_a_drive_file():
    from drake_topt import simulate

    robot = Robot.from_file(BARE, velocity_limits=FAST, gear_ratio=[100.0, 100.0, 80.0],
                            rotor_inertia=[2e-4, 2e-4, 5e-5])
    result = _plan(robot, Q3)
    sim = simulate(robot, result)  # drive derived from the robot; .stl collisions dropped
    assert sim.metrics["peak_tcp_error"] < 0.02  # m
    assert np.abs(sim.link_error[-1]).max() < 1e-3  # rad, settled


# ---------------------------------------------------------------------------- planning routes
def test_a_massless_robot_plans_velocity_and_acceleration_limited_and_says_so():
    robot = Robot.from_file(KINEMATIC, allow_massless=True)
    Q = np.array([[0.0, 0.2, -0.3], [0.5, 0.4, -0.1], [0.9, 0.1, 0.2]])[:, :robot.num_joints]
    with pytest.raises(ValueError, match="massless"):
        plan(robot, JointPath.from_waypoints(Q), num_points=100, torque_upper=np.ones(3))
    result = plan(robot, JointPath.from_waypoints(Q), num_points=100,
                  acceleration_limits=np.full(robot.num_joints, 5.0))
    assert "torque" not in result.verification.checks
    assert set(result.verification.checks) == {"velocity", "acceleration"}
    assert result.options["massless_robot"] is True
    assert result.verification.passed
    # Bang-bang in acceleration or at the speed limit: some limit is active.
    assert max(c.max_ratio for c in result.verification.checks.values()) > 0.99


def test_problem_files_and_the_cli_take_model_files_with_overrides(tmp_path):
    import json

    from drake_topt.cli import main
    from drake_topt.problem_file import load_problem, load_robot_and_path

    problem = tmp_path / "problem.yaml"
    problem.write_text(f"""
robot:
  model: {ACME}
  package_map: {{acme_arm_description: {PACKAGE}}}
  torque_limits: [40.0, 30.0, 15.0]
waypoints: [[0.0, 0.2, -0.3], [0.5, 0.4, -0.1], [0.9, 0.1, 0.2]]
velocity_limits: [10.0, 10.0, 10.0]
options: {{num_points: 120}}
""")
    loaded = load_problem(problem)
    robot, _, _ = load_robot_and_path(loaded)
    np.testing.assert_allclose(robot.torque_upper, [40.0, 30.0, 15.0])
    assert main(["plan", str(problem), "--out", str(tmp_path / "a"), "--no-toppra"]) in (0, 3)
    data = json.loads((tmp_path / "a" / "result.json").read_text())
    assert data["options"]["constraints"]["torque"]["upper_Nm"] == [40.0, 30.0, 15.0]
    # The same file named on the command line, with the file's own limits.
    bare = tmp_path / "bare.yaml"
    bare.write_text("waypoints: [[0.0, 0.2, -0.3], [0.5, 0.4, -0.1], [0.9, 0.1, 0.2]]\n"
                    "velocity_limits: [10.0, 10.0, 10.0]\noptions: {num_points: 120}\n")
    assert main(["plan", str(bare), "--robot", str(BARE), "--out", str(tmp_path / "b"),
                 "--no-toppra"]) in (0, 3)
    assert json.loads((tmp_path / "b" / "result.json").read_text())["robot"]


def test_one_resolver_for_bundled_name_or_model_file(tmp_path):
    import ast

    from drake_topt import robot_spec
    from drake_topt.robot import RobotSpec, bundled_model_path, resolve_model

    assert robot_spec.RobotSpec is RobotSpec  # the old import path is kept
    assert resolve_model("m16ib") == bundled_model_path("m16ib")
    assert resolve_model("bare_arm.urdf", FIXTURES / "bare") == BARE
    (tmp_path / "m16ib").write_text("<robot/>")  # a file wins over a bundled name
    assert resolve_model("m16ib", tmp_path) == tmp_path / "m16ib"
    with pytest.raises(ValueError, match=r"neither a bundled model \['m16ib', 'puma560'\]"):
        resolve_model("ur5")
    # No import circle: nothing in drake_topt/robot imports drake_topt.robot_spec.
    folder = Path(robot_spec.__file__).parent / "robot"
    for file in folder.glob("*.py"):
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.ImportFrom):
                assert node.module != "drake_topt.robot_spec", file
