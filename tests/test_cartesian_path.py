"""Tests of CartesianPath: spline conventions, IK accuracy, and the failure checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drake_topt.cartesian_path import CartesianPath, IkOptions, IkReport
from drake_topt.robot import Robot, bundled_model_path

HAS_M16IB = bundled_model_path("m16ib").is_file()
HAS_PUMA = bundled_model_path("puma560").is_file()


def _m16ib_urdf(j1_limits=(-2.9671, 2.9671)) -> str:
    """The M-16iB published kinematic table as a minimal URDF; masses arbitrary."""
    table = [  # name, parent, child, xyz, axis, lower, upper
        ("joint_1", "base_link", "link_1", "0 0 0.245", "0 0 1", *j1_limits),
        ("joint_2", "link_1", "link_2", "0.15 0.18759 0.28", "0 1 0", -1.5708, 2.7925),
        ("joint_3", "link_2", "link_3", "0 -0.18759 0.77", "0 -1 0", -2.9671, 5.0615),
        ("joint_4", "link_3", "link_4", "0.18425 0 0.1", "-1 0 0", -3.4907, 3.4907),
        ("joint_5", "link_4", "link_5", "0.55575 0 0", "0 -1 0", -2.4435, 2.4435),
        ("joint_6", "link_5", "link_6", "0.1 0 0", "-1 0 0", -7.8540, 7.8540),
    ]
    inertial = ('<inertial><mass value="5"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" '
                'iyz="0" izz="0.1"/></inertial>')
    parts = ['<robot name="m16ib_inline">', '<link name="world"/>', '<link name="base_link"/>',
             '<joint name="world_to_base" type="fixed"><parent link="world"/>'
             '<child link="base_link"/></joint>']
    for name, parent, child, xyz, axis, lo, hi in table:
        parts += [
            f'<link name="{child}">{inertial}</link>',
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>'
            f'<limit lower="{lo}" upper="{hi}" effort="100" velocity="3"/></joint>',
            f'<transmission name="t_{name}"><type>transmission_interface/SimpleTransmission</type>'
            f'<joint name="{name}"><hardwareInterface>EffortJointInterface</hardwareInterface>'
            f'</joint><actuator name="m_{name}"><mechanicalReduction>1</mechanicalReduction>'
            f'</actuator></transmission>',
        ]
    parts += ['<link name="tool0"/>', '<joint name="joint_6-tool0" type="fixed"><parent '
              'link="link_6"/><child link="tool0"/></joint>', '</robot>']
    return "\n".join(parts)


@pytest.fixture(scope="module")
def m16ib():
    return Robot.bundled("m16ib") if HAS_M16IB else Robot.from_urdf(_m16ib_urdf())


@pytest.fixture(scope="module")
def m16ib_default(m16ib):
    path, q_seed = CartesianPath.default_for("m16ib")
    joint_path, report = path.to_joint_path(m16ib, q_seed=q_seed, num_samples=300)
    return path, q_seed, joint_path, report


def _tool_poses(robot, Q):
    plant = robot.plant
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(robot.tool_frame)
    out = []
    for q in Q:
        plant.SetPositions(context, q)
        out.append(frame.CalcPoseInWorld(context))
    return out


def _independent_errors(robot, path, joint_path, s):
    """Position (m) and angle (rad) errors of FK(h(s)) against the spline, via Drake's types."""
    fk = _tool_poses(robot, joint_path.evaluate(s).h)
    ref = path.rigid_transforms(s)
    pos = [np.linalg.norm(a.translation() - b.translation()) for a, b in zip(fk, ref)]
    rot = [b.rotation().InvertAndCompose(a.rotation()).ToAngleAxis().angle()
           for a, b in zip(fk, ref)]
    return max(pos), max(rot)


def _assert_c2_within_limits(robot, joint_path):
    breaks = np.asarray(joint_path.trajectory.get_segment_times())[1:-1]
    u0, u1 = joint_path.parameter_interval
    s_knots = (breaks - u0) / (u1 - u0)
    eps = 1e-9
    left, right = joint_path.evaluate(s_knots - eps), joint_path.evaluate(s_knots + eps)
    for name in ("h", "dh", "ddh"):
        jump = np.max(np.abs(getattr(left, name) - getattr(right, name)))
        scale = 1.0 + np.max(np.abs(getattr(left, name)))
        assert jump < 1e-5 * scale, f"{name} jumps by {jump} at a knot"
    h = joint_path.evaluate(np.linspace(0.0, 1.0, 2001)).h
    assert np.all(h >= robot.position_lower) and np.all(h <= robot.position_upper)


# ---------------------------------------------------------------------------------- conventions
def test_rpy_convention_is_drakes_roll_pitch_yaw():
    from pydrake.math import RollPitchYaw

    rng = np.random.default_rng(0)
    P = rng.uniform(-1, 1, (4, 3))
    A = np.cumsum(rng.uniform(-0.8, 0.8, (4, 3)), axis=0)
    path = CartesianPath(P, A)
    R = path.rotation_matrices(path.waypoint_s)
    for Rk, ak in zip(R, A):
        np.testing.assert_allclose(Rk, RollPitchYaw(ak).ToRotationMatrix().matrix(), atol=1e-12)


def test_spline_interpolates_waypoints_and_is_c2():
    P = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.5]]
    A = [[0.0, 0.1, 0.2], [0.3, 0.2, 0.1], [0.0, -0.2, 0.4], [-0.3, 0.0, 0.2]]
    path = CartesianPath(P, A)
    np.testing.assert_allclose(path.waypoint_s, [0.0, 1 / 3.5, 2 / 3.5, 1.0])  # chord length
    p, rpy = path.pose(path.waypoint_s)
    np.testing.assert_allclose(p, P, atol=1e-12)
    np.testing.assert_allclose(rpy, A, atol=1e-12)
    knots = path.waypoint_s[1:-1]
    for order in (1, 2):
        left = np.hstack(path.pose_derivatives(knots - 1e-9, order))
        right = np.hstack(path.pose_derivatives(knots + 1e-9, order))
        np.testing.assert_allclose(left, right, atol=1e-5)
    zero = CartesianPath(P, A, end_slopes="zero")
    np.testing.assert_allclose(np.hstack(zero.pose_derivatives([0.0, 1.0])), 0.0, atol=1e-12)


def test_bad_inputs_raise_value_error():
    P = np.zeros((3, 3)) + np.arange(3)[:, None]
    A = np.zeros((3, 3))
    with pytest.raises(ValueError, match="shape"):
        CartesianPath(P[:, :2], A[:, :2])
    with pytest.raises(ValueError, match="rpy must have the same shape"):
        CartesianPath(P, A[:2])
    with pytest.raises(ValueError, match="unwrapped"):
        CartesianPath(P, [[0, 0, 3.0], [0, 0, -3.0], [0, 0, -3.0]])
    with pytest.raises(ValueError, match="coincide"):
        CartesianPath([[0, 0, 0], [0, 0, 0], [1, 0, 0]], A)
    with pytest.raises(ValueError, match="increasing"):
        CartesianPath(P, A, s=[0.0, 0.7, 0.5])
    with pytest.raises(ValueError, match="not finite"):
        CartesianPath([[0, 0, 0], [np.nan, 0, 0], [1, 0, 0]], A)
    with pytest.raises(ValueError, match="no default path"):
        CartesianPath.default_for("ur5")
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        CartesianPath(P, A).pose([1.5])
    with pytest.raises(ValueError, match="IkOptions.position_tolerance"):
        IkOptions(position_tolerance=0.0)


# ---------------------------------------------------------------------------------- default paths
def test_default_m16ib_path_is_accurate_c2_and_within_limits(m16ib, m16ib_default):
    path, _, joint_path, report = m16ib_default
    assert isinstance(report, IkReport) and report.num_samples == 300
    assert report.max_position_error < 1e-4  # 0.1 mm
    assert report.max_orientation_error < math.radians(0.01)
    assert report.num_fallback_solves == 0
    assert report.min_singular_value > 0.1
    assert report.min_limit_margin > 0.3
    assert report.wall_time > 0.0  # reported (its speed is benchmarked, not asserted)
    # Independent check at points that are neither IK samples nor check points.
    s = np.random.default_rng(1).uniform(0.0, 1.0, 200)
    pos, rot = _independent_errors(m16ib, path, joint_path, s)
    assert pos < 1e-4 and rot < math.radians(0.01)
    # The samples are IK solutions to ~1e-10.
    pos, rot = _independent_errors(m16ib, path, joint_path, report.s)
    assert pos < 1e-9 and rot < 1e-9
    _assert_c2_within_limits(m16ib, joint_path)
    assert "mm" in repr(report) and "CartesianPath" in repr(path)


def test_default_m16ib_path_resembles_fig1(m16ib_default):
    path, _, joint_path, report = m16ib_default
    assert math.degrees(path.orientation_range()) > 40.0  # tool orientation turns by tens of deg
    assert 1.0 < path.length() < 2.0
    p, rpy = path.pose(np.linspace(0, 1, 101))
    assert np.ptp(p[:, 2]) > 0.2  # height change
    assert np.all(np.ptp(rpy, axis=0) > math.radians(15))  # every angle varies
    span_j1 = math.degrees(np.ptp(report.q[:, 0]))
    assert 60.0 < span_j1 < 90.0
    assert np.all(np.abs(report.q[:, 4]) > math.radians(25))  # wrist clear of J5 = 0


@pytest.mark.skipif(not HAS_M16IB, reason="models/m16ib/m16ib.urdf not written yet")
def test_bundled_m16ib_matches_the_kinematic_table(m16ib):
    inline = Robot.from_urdf(_m16ib_urdf())
    Q = np.random.default_rng(2).uniform(inline.position_lower, inline.position_upper, (20, 6))
    for a, b in zip(_tool_poses(m16ib, Q), _tool_poses(inline, Q)):
        assert a.IsNearlyEqualTo(b, 1e-9)


@pytest.mark.skipif(not HAS_PUMA, reason="models/puma560/puma560.urdf not written yet")
def test_default_puma560_path():
    robot = Robot.bundled("puma560")
    path, q_seed = CartesianPath.default_for("puma560")
    joint_path, report = path.to_joint_path(robot, q_seed=q_seed, num_samples=300)
    assert report.max_position_error < 1e-4
    assert report.max_orientation_error < math.radians(0.01)
    assert report.min_singular_value > 0.1
    assert math.degrees(path.orientation_range()) > 40.0
    assert math.degrees(np.ptp(report.q[:, 0])) > 60.0
    s = np.random.default_rng(3).uniform(0.0, 1.0, 100)
    pos, rot = _independent_errors(robot, path, joint_path, s)
    assert pos < 1e-4 and rot < math.radians(0.01)
    _assert_c2_within_limits(robot, joint_path)


# ---------------------------------------------------------------------------------- failures
def test_unreachable_pose_raises_naming_s(m16ib):
    path = CartesianPath([[1.0, -0.3, 1.2], [1.5, 0.0, 1.3], [2.5, 0.3, 1.2]],
                         [[0.0, 0.8, 0.0]] * 3)
    with pytest.raises(ValueError, match=r"no solution at s = 0\.\d+"):
        path.to_joint_path(m16ib, q_seed=np.radians([-16, 0, 0, 0, -40, 0]), num_samples=100)


def _wrist_flip_path():
    """FK of (-10, 5, 0, 20, -30, 0), (0, 10, 0, 20, 0, 0), (10, 5, 0, 20, 30, 0) deg: J5 crosses 0."""
    return CartesianPath([[1.026, -0.198, 1.273], [1.128, 0.0, 1.236], [1.034, 0.2, 1.366]],
                         [[-0.418, 0.575, -0.38], [-0.349, 0.175, 0.0], [-0.38, -0.403, 0.362]])


def test_wrist_singularity_is_detected(m16ib):
    q_seed = np.radians([-10, 5, 0, 20, -30, 0])
    with pytest.raises(ValueError, match=r"singularity at s = 0\.\d+"):
        _wrist_flip_path().to_joint_path(m16ib, q_seed=q_seed)
    # With the singular-value test off, the branch switch itself is caught.
    with pytest.raises(ValueError, match=r"switches branch between s = 0\.\d+ and s = 0\.\d+"):
        _wrist_flip_path().to_joint_path(m16ib, q_seed=q_seed,
                                         options=IkOptions(singularity_threshold=0.0))


def test_leaving_joint_limits_is_detected(m16ib_default):
    path, q_seed, _, report = m16ib_default
    narrow = Robot.from_urdf(_m16ib_urdf(j1_limits=(-1.0, 0.4)))
    with pytest.raises(ValueError, match=r"s = 0\.\d+ leaves the limits of joint 'joint_1'"):
        path.to_joint_path(narrow, q_seed=q_seed, num_samples=100)
    # The IK branch selected by the seed is the one reported.
    np.testing.assert_allclose(report.q[0], q_seed, atol=math.radians(1.0))


def test_drake_ik_fallback(m16ib, m16ib_default):
    path, q_seed, reference, _ = m16ib_default
    # One Newton iteration never reaches 1e-10: every sample goes to Drake's InverseKinematics.
    joint_path, report = path.to_joint_path(m16ib, q_seed=q_seed, num_samples=40,
                                            options=IkOptions(max_newton_iterations=1,
                                                              position_tolerance=1e-2,
                                                              orientation_tolerance=1e-2))
    assert report.num_fallback_solves == 40
    # Same branch as Newton's path, and polished back to Newton's accuracy.
    np.testing.assert_allclose(report.q, reference.evaluate(report.s).h, atol=1e-8)


def test_bad_ik_arguments(m16ib):
    path, q_seed = CartesianPath.default_for("m16ib")
    with pytest.raises(ValueError, match="num_samples"):
        path.to_joint_path(m16ib, q_seed=q_seed, num_samples=2)
    with pytest.raises(ValueError, match="q_seed"):
        path.to_joint_path(m16ib, q_seed=q_seed[:5])
    with pytest.raises(ValueError, match="no frame named"):
        path.to_joint_path(m16ib, q_seed=q_seed, frame="flange_xyz")
    with pytest.raises(ValueError, match="IkOptions"):
        path.to_joint_path(m16ib, q_seed=q_seed, options={"position_tolerance": 1e-3})
