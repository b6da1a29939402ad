"""Published arm descriptions as users have them (example-robot-data 6.0.0, read from disk): the
joints chosen (grippers and mimic followers locked), gear data read from <mechanicalReduction>,
Drake's parser warnings collected once, kinematics-only files without torque limits, and the
messages a user meets on a KR16-shaped file."""

import logging
import pickle
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_topt import JointPath, Robot, plan
from drake_topt.robot import RobotSpec

TESTS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(TESTS))
from independent import erd_robots_dir  # noqa: E402

ERD = erd_robots_dir()
needs_erd = pytest.mark.skipif(ERD is None, reason="example-robot-data is not installed")
FIXTURES = TESTS / "fixtures"
KR16 = FIXTURES / "kr16_shaped" / "kr16_2.urdf"
ARM7 = [f"panda_joint{i}" for i in range(1, 8)]


def _erd(relative):
    return ERD / relative


def _mid_spline(robot, k=4, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = robot.position_lower, robot.position_upper
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    mid, half = 0.5 * (lo + hi), 0.25 * (hi - lo)
    return JointPath.from_waypoints(mid + half * rng.uniform(-1, 1, (k, robot.num_joints)))


# ---------------------------------------------------------------------------- choosing joints
@needs_erd
def test_the_panda_loads_as_shipped_with_its_seven_arm_joints():
    robot = Robot.from_file(_erd("panda_description/urdf/panda.urdf"))
    assert robot.joint_names == tuple(ARM7) and robot.plant.num_positions() == 7
    assert robot.locked_joints == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    notes = "\n".join(robot.notes)
    assert "joint 'panda_finger_joint1' locked at 0 m (an end effector's joint" in notes
    assert "'panda_finger_joint2' locked at 0 m (mimic of locked joint 'panda_finger_joint1')" \
        in notes
    assert "mimic coupling dropped" in notes and "pass joints=[...]" in notes
    # every plant of the robot locks the same joints: simulation, pickles
    assert robot.make_plant().num_positions() == 7
    again = pickle.loads(pickle.dumps(robot))
    assert again.joint_names == robot.joint_names and again.locked_joints == robot.locked_joints
    result = plan(robot, _mid_spline(robot), num_points=200)
    assert result.verification.passed and result.verification.max_torque_ratio <= 1.001


@needs_erd
def test_joints_plans_the_named_joints_and_locks_the_rest_where_asked():
    path = _erd("panda_description/urdf/panda.urdf")
    robot = Robot.from_file(path, joints=ARM7 + ["panda_finger_joint1"])
    assert robot.joint_names[-1] == "panda_finger_joint1" and robot.num_joints == 8
    assert robot.locked_joints == {"panda_finger_joint2": 0.0}  # not in joints=, so locked
    assert any("mimic coupling dropped: joint 'panda_finger_joint2' (locked)" in n
               for n in robot.notes)
    held = Robot.from_file(path, locked_joints={"panda_finger_joint1": 0.03,
                                                "panda_finger_joint2": 0.01})
    assert held.locked_joints == {"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.01}
    # the finger sits 3 cm out: its body moved by 3 cm along the joint's axis (+y of the hand)
    ctx, ctx0 = held.plant.CreateDefaultContext(), robot.plant.CreateDefaultContext()
    y = held.plant.GetBodyByName("panda_leftfinger").EvalPoseInWorld(ctx).translation()
    y0 = robot.plant.GetBodyByName("panda_leftfinger").EvalPoseInWorld(ctx0).translation()
    assert np.linalg.norm(y - y0) == pytest.approx(0.03, abs=1e-12)
    spec = RobotSpec(model=str(path), locked_joints={"panda_finger_joint1": 0.03,
                                                     "panda_finger_joint2": 0.01})
    assert spec.build().locked_joints == held.locked_joints
    assert pickle.loads(pickle.dumps(held)).locked_joints == held.locked_joints


@needs_erd
@pytest.mark.parametrize("kwargs, match", [
    (dict(joints=ARM7 + ["panda_finger_joint1", "panda_finger_joint2"]),
     r"coupled joints are not supported: joint 'panda_finger_joint2' mimics joint "
     r"'panda_finger_joint1'.*Plan one of them only"),
    (dict(joints=ARM7[::-1]), r"joints= must list the joints in the model's order"),
    (dict(joints=["panda_joint1", "nope"]), r"joints names \['nope'\], which are not moving"),
    (dict(joints="panda_joint1"), r"joints must be a list of joint names"),
    (dict(locked_joints={"panda_finger_joint1": 0.5}), r"locked_joints\['panda_finger_joint1'\] "
     r"= 0.5 is outside the joint's range \[0.0, 0.04\]"),
    (dict(locked_joints={"panda_finger_joint1": "a"}), r"must be a finite position"),
    (dict(locked_joints={"elbow": 0.0}), r"locked_joints names \['elbow'\]"),
    (dict(joints=ARM7, locked_joints={"panda_joint7": 0.0}), r"planned or locked, not both"),
])
def test_bad_joint_choices_are_one_line_errors(kwargs, match):
    with pytest.raises(ValueError, match=match) as error:
        Robot.from_file(_erd("panda_description/urdf/panda.urdf"), **kwargs)
    assert "\n" not in str(error.value)


@needs_erd
@pytest.mark.parametrize("relative, gripper, n", [("z1_description/urdf/z1.urdf", "jointGripper", 6),
                                                  ("so_arm_description/urdf/so100.urdf",
                                                   "gripper", 5),
                                                  ("so_arm_description/urdf/so101.urdf",
                                                   "gripper", 5)])
def test_a_gripper_joint_is_planned_only_when_asked(relative, gripper, n):
    robot = Robot.from_file(_erd(relative))
    assert robot.num_joints == n and gripper not in robot.joint_names
    assert gripper in robot.locked_joints
    wanted = list(robot.joint_names) + [gripper]
    both = Robot.from_file(_erd(relative), joints=wanted)
    assert both.joint_names == tuple(wanted) and both.locked_joints == {}


def test_a_chain_that_branches_asks_which_branch(tmp_path):
    text = (FIXTURES / "bare" / "bare_arm.urdf").read_text()
    branch = ('<link name="side"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" '
              'iyy="0.01" iyz="0" izz="0.01"/></inertial></link><joint name="side_joint" '
              'type="revolute"><parent link="link_1"/><child link="side"/><axis xyz="0 0 1"/>'
              '<limit lower="-1" upper="1" effort="10" velocity="1"/></joint></robot>')
    text = text.replace("</robot>", branch)
    # with a tool0 frame, the chain to it is planned and the side branch locked
    robot = Robot.from_urdf(text)
    assert robot.locked_joints == {"side_joint": 0.0} and robot.num_joints == 3
    assert "joint 'side_joint' locked at 0 rad (not on the chain to the tool frame 'tool0')" in \
        robot.notes
    no_tool = re.sub(r'<joint name="joint_3-tool0".*?</joint>', "", text, flags=re.S)
    no_tool = no_tool.replace('<link name="tool0"/>', "")
    with pytest.raises(ValueError, match=r"branch into 2 chains.*joints=\[\.\.\.\]"):
        Robot.from_urdf(no_tool)
    assert Robot.from_urdf(no_tool, tool_frame="link_3").joint_names == ("joint_1", "joint_2",
                                                                         "joint_3")


# ---------------------------------------------------------------------------- gear data
@needs_erd
@pytest.mark.parametrize("relative, ratio", [("xarm_description/urdf/xarm7.urdf", 100.0),
                                             ("kinova_description/robots/kinova.urdf", 160.0)])
def test_mechanical_reduction_is_the_gear_ratio(relative, ratio):
    robot = Robot.from_file(_erd(relative))
    np.testing.assert_array_equal(robot.gear_ratio, ratio)
    np.testing.assert_allclose(robot.motor_torque_upper, robot.torque_upper / ratio)
    assert any("gear ratios read from <mechanicalReduction>" in n for n in robot.notes)
    assert not any("mechanicalReduction element" in n for n in robot.notes)  # handled, not noise
    assert Robot.from_file(_erd(relative), gear_ratio=2.0).gear_ratio.tolist() == \
        [2.0] * robot.num_joints  # the override wins


def test_drake_gear_ratio_wins_over_mechanical_reduction(m16ib):
    # the bundled URDF has drake:gear_ratio 174.57 and <mechanicalReduction>1 in each actuator
    assert m16ib.gear_ratio[0] == pytest.approx(174.5739471)
    assert not any("mechanicalReduction" in n for n in m16ib.notes)


# ---------------------------------------------------------------------------- parser noise
@needs_erd
def test_drakes_parser_warnings_are_collected_once_not_printed(caplog, capfd):
    path = _erd("panda_description/urdf/panda.urdf")
    with caplog.at_level(logging.WARNING):
        robot = Robot.from_file(path)
        overridden = Robot.from_file(path, velocity_limits=1.0)  # parsed twice inside
    assert not [r for r in caplog.records if r.name == "drake"]
    assert "safety_controller" not in capfd.readouterr().err
    for r in (robot, overridden):
        lines = [n for n in r.notes if n.startswith("Drake's parser:")]
        assert lines == ["Drake's parser: 7 x The tag 'safety_controller' found as a child of "
                         "'joint' is currently unsupported and will be ignored. (lines 47, 73, "
                         "99, 125, 151, 177, ...)"]
    with caplog.at_level(logging.INFO, logger="drake_topt.robot"):
        Robot.from_file(path)
    assert any("safety_controller" in r.getMessage() for r in caplog.records
               if r.name == "drake_topt.robot")


# ---------------------------------------------------------------------------- kinematics only
def test_a_kinematics_only_file_plans_without_torque_limits():
    text = (FIXTURES / "bare" / "bare_arm.urdf").read_text()
    text = re.sub(r"<inertial>.*?</inertial>", "", text, flags=re.S)
    text = re.sub(r'effort="[^"]*"', 'effort="0"', text)
    with pytest.raises(ValueError, match="no mass"):
        Robot.from_urdf(text)
    robot = Robot.from_urdf(text, allow_massless=True)
    assert robot.massless and np.all(np.isinf(robot.torque_upper))
    assert any("no torque limits for the joints" in n for n in robot.notes)
    result = plan(robot, _mid_spline(robot), num_points=150)
    v = result.verification
    assert v.passed and v.max_torque_ratio is None and "torque" not in v.checks
    assert "no torque limit" in repr(v) and "nan" not in repr(v).lower()
    assert v.as_dict()["max_torque_ratio"] is None


# ---------------------------------------------------------------------------- messages
def test_a_partial_torque_dict_names_the_joints_still_missing():
    with pytest.raises(ValueError) as error:
        Robot.from_file(KR16, torque_limits={"joint_a2": 1100.0})
    message = str(error.value)
    assert "torque_limits= gives the joints ['joint_a2']" in message
    assert "['joint_a1', 'joint_a3', 'joint_a4', 'joint_a5', 'joint_a6'] still have no torque" \
        in message
    assert "torque_limits={'joint_a1': ..., 'joint_a2': 1100, 'joint_a3': ..." in message
    assert "\n" not in message


def test_the_readme_overrides_example_runs_on_a_kr16_shaped_file(monkeypatch):
    readme = (TESTS.parent / "README.md").read_text()
    section = readme.split("## Your own robot")[1].split("\n## ")[0]
    block = next(b for b in re.findall(r"```python\n(.*?)```", section, flags=re.S)
                 if "kr16_2.urdf" in b)
    monkeypatch.chdir(KR16.parent)
    namespace = {"Robot": Robot}
    exec(compile(block, "README.md", "exec"), namespace)
    robot = namespace["robot"]
    assert robot.torque_upper.tolist() == [1000.0, 1100.0, 640.0, 130.0, 130.0, 60.0]
    assert robot.gear_ratio.tolist() == [160, 160, 150, 80, 80, 50] and robot.tool_frame == "tool0"
    result = plan(robot, _mid_spline(robot), num_points=150)
    assert result.verification.passed


# ---------------------------------------------------------------------------- one command
def test_plan_a_model_file_in_one_command(tmp_path, capsys):
    import json

    from drake_topt.cli import main
    from drake_topt.problem_file import PlanProblem, default_postures

    bare = FIXTURES / "bare" / "bare_arm.urdf"
    assert main(["plan", "--robot", str(bare), "--out", str(tmp_path / "a"), "--no-toppra",
                 "--num-points", "150"]) == 0
    err = capsys.readouterr().err
    assert "planning through 4 postures in the middle of the joint ranges" in err
    robot = Robot.from_file(bare)
    Q = default_postures(robot)
    inside = (Q > robot.position_lower + 0.2 * (robot.position_upper - robot.position_lower)) & (
        Q < robot.position_upper - 0.2 * (robot.position_upper - robot.position_lower))
    assert Q.shape == (4, 3) and inside.all() and np.ptp(Q, axis=0).min() > 0
    data = json.loads((tmp_path / "a" / "result.json").read_text())
    assert data["verification"]["passed"]
    csv = tmp_path / "w.csv"
    csv.write_text("0.0,0.2,-0.3\n0.5,0.4,-0.1\n0.9,0.1,0.2\n")
    assert main(["plan", "--robot", str(bare), "--waypoints", str(csv), "--out",
                 str(tmp_path / "b"), "--no-toppra", "--num-points", "150"]) == 0
    assert "postures" not in capsys.readouterr().err
    problem = tmp_path / "p.yaml"
    problem.write_text(f"robot: {bare}\npath_file: w.csv\ninterpolation: pchip\n"
                       "options: {num_points: 150}\n")
    assert main(["plan", str(problem), "--out", str(tmp_path / "c"), "--no-toppra"]) == 0
    with pytest.raises(ValueError, match="interpolation must be 'cubic' or 'pchip'"):
        PlanProblem(interpolation="akima").validate()


# ---------------------------------------------------------------------------- independent model
@needs_erd
@pytest.mark.parametrize("locked", [None, {"panda_finger_joint1": 0.03,
                                           "panda_finger_joint2": 0.01}])
def test_a_locked_joint_is_a_weld_at_its_position_by_pinocchio(locked):
    """Drake's torque of the Panda with its fingers welded equals Pinocchio's reduced model
    (buildReducedModel at the same finger positions) on random states."""
    pytest.importorskip("pinocchio")
    from independent import IndependentModel, cross_check

    path = _erd("panda_description/urdf/panda.urdf")
    robot = Robot.from_file(path, locked_joints=locked)
    model = IndependentModel(path, robot.joint_names, locked=robot.locked_joints)
    errors = cross_check(robot, model, states=20)
    assert errors["torque"] < 1e-9, errors


@needs_erd
@pytest.mark.parametrize("relative", ["xarm_description/urdf/xarm7.urdf",
                                      "kinova_description/robots/kinova.urdf"])
def test_the_gear_ratio_read_agrees_with_an_independent_reading(relative):
    pytest.importorskip("pinocchio")
    from independent import IndependentModel, cross_check

    robot = Robot.from_file(_erd(relative))
    errors = cross_check(robot, IndependentModel(_erd(relative), robot.joint_names))
    assert errors["gear_ratio"] == 0.0 and errors["torque"] < 1e-9


@needs_erd
def test_a_mimic_follower_locked_with_its_leader_sits_where_the_coupling_puts_it():
    robot = Robot.from_file(_erd("panda_description/urdf/panda.urdf"),
                            locked_joints={"panda_finger_joint1": 0.03})
    # panda_finger_joint2 mimics joint1 (multiplier 1, offset 0)
    assert robot.locked_joints == {"panda_finger_joint1": 0.03, "panda_finger_joint2": 0.03}
    spec = RobotSpec(model=str(_erd("panda_description/urdf/panda.urdf")),
                     joints=np.array(ARM7), locked_joints={"panda_finger_joint1": np.float32(0.02)})
    assert spec.joints == ARM7 and isinstance(spec.locked_joints["panda_finger_joint1"], float)
    assert len(spec.key) == 64


@needs_erd
def test_from_plant_with_add_model_locks_joints_as_from_file(tmp_path):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    path = str(_erd("panda_description/urdf/panda.urdf"))

    def add_model(plant):
        instances = Parser(plant).AddModels(path)
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0"))
        return instances

    plant = MultibodyPlant(0.0)
    add_model(plant)
    plant.Finalize()  # the user's plant: 9 moving joints, fingers included
    # the fingers' coupler constraint cannot be traced to the file from add_model=: said so
    with pytest.raises(ValueError, match=r"cannot lock the joints .*Robot.from_file"):
        Robot.from_plant(plant, add_model=add_model)

    text_path = tmp_path / "panda_no_mimic.urdf"
    text_path.write_text(Path(path).read_text().replace('<mimic joint="panda_finger_joint1"/>', ""))

    def add_unmimicked(plant):
        parser = Parser(plant)
        parser.package_map().Add("example-robot-data", str(ERD.parent))
        instances = parser.AddModels(str(text_path))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0"))
        return instances

    user = MultibodyPlant(0.0)
    add_unmimicked(user)
    user.Finalize()
    robot = Robot.from_plant(user, add_model=add_unmimicked,  # fingers locked by default
                             torque_limits=87.0)  # (no transmissions: no actuator limits)
    assert robot.joint_names == tuple(ARM7)
    assert set(robot.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
