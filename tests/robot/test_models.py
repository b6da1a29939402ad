"""Checks of the bundled robot models (models/m16ib, models/puma560).

Uses pydrake and numpy only (not the drake_topt package). The PUMA 560 dynamics are
compared against an independent Jacobian/Lagrangian implementation written here directly
from the standard-DH table, and against published Robotics Toolbox gravity loads.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import RevoluteJoint

MODELS = Path(__file__).resolve().parents[2] / "models"
M16IB_URDF = MODELS / "m16ib" / "m16ib.urdf"
M16IB_PAYLOAD_URDF = MODELS / "m16ib" / "m16ib_payload20.urdf"
M16IB_DRIVE = MODELS / "m16ib" / "drive.yaml"
PUMA_URDF = MODELS / "puma560" / "puma560.urdf"

JOINTS = [f"joint_{i}" for i in range(1, 7)]


def _load(path, *, rotor_inertia=True):
    plant = MultibodyPlant(0.0)
    (model,) = Parser(plant).AddModels(str(path))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    if not rotor_inertia:
        for index in plant.GetJointActuatorIndices():
            plant.get_joint_actuator(index).SetRotorInertia(context, 0.0)
    return plant, context, model


def _actuators(plant):
    """Actuators ordered like joint_1 .. joint_6."""
    by_joint = {}
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        by_joint[actuator.joint().name()] = actuator
    return [by_joint[name] for name in JOINTS]


def _model_mass(plant, model):
    return sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(model))


def _assert_valid_inertias(plant, model):
    for b in plant.GetBodyIndices(model):
        body = plant.get_body(b)
        spatial_inertia = body.default_spatial_inertia()
        assert spatial_inertia.IsPhysicallyValid(), body.name()
        if body.default_mass() > 0:
            moments = np.linalg.eigvalsh(
                spatial_inertia.CalcRotationalInertia().CopyToFullMatrix3())
            assert moments.min() > 0, body.name()
            # triangle inequality of the principal moments (about the body origin)
            assert 2 * moments.max() <= moments.sum() * (1 + 1e-12), body.name()


# ---------------------------------------------------------------------------------------
# FANUC M-16iB/20
# ---------------------------------------------------------------------------------------

# Published kinematic table of the FANUC M-16iB/20 (manufacturer data sheet): parent, child, origin, axis, lower,
# upper, max speed.
M16IB_TABLE = {
    "joint_1": ("base_link", "link_1", (0, 0, 0.245), (0, 0, 1), -2.9671, 2.9671, 2.8798),
    "joint_2": ("link_1", "link_2", (0.15, 0.18759, 0.28), (0, 1, 0), -1.5708, 2.7925, 2.8798),
    "joint_3": ("link_2", "link_3", (0, -0.18759, 0.77), (0, -1, 0), -2.9671, 5.0615, 3.0543),
    "joint_4": ("link_3", "link_4", (0.18425, 0, 0.1), (-1, 0, 0), -3.4907, 3.4907, 6.1087),
    "joint_5": ("link_4", "link_5", (0.55575, 0, 0), (0, -1, 0), -2.4435, 2.4435, 5.9341),
    "joint_6": ("link_5", "link_6", (0.1, 0, 0), (-1, 0, 0), -7.8540, 7.8540, 9.0757),
}
M16IB_TAU_MAX = np.array([1782.4, 1789.7, 1647.2, 97.2, 108.5, 79.1])  # N m, link side
M16IB_U_MAX = np.array([10.21, 10.21, 8.60, 4.30, 1.58, 1.58])  # N m, motor side
M16IB_ROTOR_INERTIA = np.array([1.0e-3, 1.0e-3, 8.0e-4, 2.0e-4, 6.0e-5, 6.0e-5])  # kg m^2


@pytest.fixture(scope="module")
def m16ib():
    return _load(M16IB_URDF)


@pytest.fixture(scope="module")
def m16ib_payload():
    return _load(M16IB_PAYLOAD_URDF)


def test_m16ib_actuators(m16ib):
    plant, _, _ = m16ib
    assert plant.num_positions() == 6
    assert plant.num_actuators() == 6
    actuators = _actuators(plant)
    np.testing.assert_allclose([a.effort_limit() for a in actuators], M16IB_TAU_MAX)
    np.testing.assert_allclose(
        [a.default_gear_ratio() for a in actuators], M16IB_TAU_MAX / M16IB_U_MAX, rtol=1e-9)
    np.testing.assert_allclose(
        [a.default_gear_ratio() for a in actuators],
        [174.6, 175.3, 191.5, 22.6, 68.7, 50.1], atol=0.05)
    np.testing.assert_allclose(
        [a.default_rotor_inertia() for a in actuators], M16IB_ROTOR_INERTIA)


def test_m16ib_joint_table(m16ib):
    plant, _, _ = m16ib
    for name, (parent, child, xyz, axis, lower, upper, speed) in M16IB_TABLE.items():
        joint = plant.GetJointByName(name)
        assert isinstance(joint, RevoluteJoint)
        assert joint.parent_body().name() == parent
        assert joint.child_body().name() == child
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        X_CM = joint.frame_on_child().GetFixedPoseInBodyFrame()
        np.testing.assert_allclose(X_PF.translation(), xyz, atol=1e-12)
        np.testing.assert_allclose(X_PF.rotation().matrix(), np.eye(3), atol=1e-12)
        np.testing.assert_allclose(X_CM.GetAsMatrix4(), np.eye(4), atol=1e-12)
        np.testing.assert_allclose(joint.revolute_axis(), axis, atol=1e-12)
        np.testing.assert_allclose(joint.position_lower_limits(), [lower])
        np.testing.assert_allclose(joint.position_upper_limits(), [upper])
        np.testing.assert_allclose(joint.velocity_upper_limits(), [speed])
        np.testing.assert_allclose(joint.velocity_lower_limits(), [-speed])
        assert joint.default_damping() > 0
    tool = plant.GetFrameByName("tool0")
    link_6 = plant.GetFrameByName("link_6")
    context = plant.CreateDefaultContext()
    np.testing.assert_allclose(
        tool.CalcPose(context, link_6).GetAsMatrix4(), np.eye(4), atol=1e-12)


def test_m16ib_mass_and_inertias(m16ib, m16ib_payload):
    plant, _, model = m16ib
    assert _model_mass(plant, model) == pytest.approx(220.0, abs=5.0)
    _assert_valid_inertias(plant, model)
    plant, _, model = m16ib_payload
    assert _model_mass(plant, model) == pytest.approx(240.0, abs=5.0)
    _assert_valid_inertias(plant, model)


def test_m16ib_payload_variant_only_adds_payload(m16ib, m16ib_payload):
    plant, context, _ = m16ib
    plant_p, context_p, _ = m16ib_payload
    q = np.array([0.3, 0.5, -0.4, 1.0, 0.7, -0.2])
    plant.SetPositions(context, q)
    plant_p.SetPositions(context_p, q)
    X = plant.GetFrameByName("tool0").CalcPoseInWorld(context)
    X_p = plant_p.GetFrameByName("tool0").CalcPoseInWorld(context_p)
    np.testing.assert_allclose(X.GetAsMatrix4(), X_p.GetAsMatrix4(), atol=1e-12)
    assert plant_p.GetBodyByName("payload").default_mass() == 20.0
    assert plant_p.num_bodies() == plant.num_bodies() + 1


def _gravity_grid_worst(plant, context):
    lower = plant.GetPositionLowerLimits()
    upper = plant.GetPositionUpperLimits()
    worst = np.zeros(6)
    for q2 in np.linspace(lower[1], upper[1], 23):
        for q3 in np.linspace(lower[2], upper[2], 31):
            for q5 in np.linspace(lower[4], upper[4], 7):
                plant.SetPositions(context, [0.0, q2, q3, 0.0, q5, 0.0])
                worst = np.maximum(worst, np.abs(plant.CalcGravityGeneralizedForces(context)))
    return worst


def test_m16ib_gravity_torque_margins(m16ib, m16ib_payload):
    worst = _gravity_grid_worst(*m16ib[:2])
    assert worst[1] < 0.6 * M16IB_TAU_MAX[1]
    assert worst[2] < 0.6 * M16IB_TAU_MAX[2]
    assert np.all(worst < 0.6 * M16IB_TAU_MAX)
    # Even with the rated 20 kg payload the arm can hold itself everywhere.
    worst = _gravity_grid_worst(*m16ib_payload[:2])
    assert np.all(worst < 0.7 * M16IB_TAU_MAX)


def test_m16ib_torque_limits_bind_acceleration(m16ib):
    plant, context, _ = m16ib
    stretched = np.array([0.0, np.pi / 2, np.pi / 2, 0.0, 0.0, 0.0])
    plant.SetPositions(context, stretched)
    M = plant.CalcMassMatrix(context)  # includes reflected rotor inertia
    j1_accel = M16IB_TAU_MAX[0] / M[0, 0]
    assert 10.0 < j1_accel < 40.0


@dataclasses.dataclass
class _Drive:
    stiffness: list[float] = dataclasses.field(default_factory=list)
    damping: list[float] = dataclasses.field(default_factory=list)
    motor_inertia: list[float] = dataclasses.field(default_factory=list)
    motor_viscous: list[float] = dataclasses.field(default_factory=list)
    kp: list[float] = dataclasses.field(default_factory=list)
    kd: list[float] = dataclasses.field(default_factory=list)
    ki: list[float] = dataclasses.field(default_factory=list)


def _two_inertia_poles(j_m, j_l, r, k, d, b_m, kp, kd, ki):
    """Closed-loop poles of motor-side PID on a two-inertia joint (motor side units)."""
    j_lm, k_m, d_m = j_l / r**2, k / r**2, d / r**2
    # state: theta, theta_dot, phi (= r q), phi_dot, integral of (0 - theta)
    A = np.zeros((5, 5))
    A[0, 1] = A[2, 3] = 1.0
    A[4, 0] = -1.0
    A[1] = [-(kp + k_m) / j_m, -(kd + d_m + b_m) / j_m, k_m / j_m, d_m / j_m, ki / j_m]
    A[3] = [k_m / j_lm, d_m / j_lm, -k_m / j_lm, -d_m / j_lm, 0.0]
    return np.linalg.eigvals(A)


def test_m16ib_drive_data(m16ib, m16ib_payload):
    drive = yaml_load_typed(schema=_Drive, filename=str(M16IB_DRIVE))
    for field in dataclasses.fields(_Drive):
        values = np.asarray(getattr(drive, field.name))
        assert values.shape == (6,), field.name
        assert np.all(values >= 0), field.name
    plant, _, _ = m16ib
    actuators = _actuators(plant)
    np.testing.assert_allclose(
        drive.motor_inertia, [a.default_rotor_inertia() for a in actuators], rtol=0)
    ratio = np.array([a.default_gear_ratio() for a in actuators])
    postures = [
        np.zeros(6),
        np.array([0.0, np.pi / 2, np.pi / 2, 0.0, 0.0, 0.0]),
        np.array([0.0, 0.0, -1.0, 0.0, 1.0, 0.0]),
        np.array([0.5, 1.0, 0.3, 0.5, -1.0, 0.3]),
    ]
    link_inertias = []
    for path in (M16IB_URDF, M16IB_PAYLOAD_URDF):
        plant, context, _ = _load(path, rotor_inertia=False)
        for q in postures:
            plant.SetPositions(context, q)
            link_inertias.append(np.diag(plant.CalcMassMatrix(context)))
    link_inertias = np.array(link_inertias)
    # First (locked-motor) resonances of the main axes in the 5-20 Hz band (nominal arm).
    nominal = link_inertias[: len(postures)]
    f_lock = np.sqrt(np.asarray(drive.stiffness) / nominal) / (2 * np.pi)
    assert np.all(f_lock[:, :3] > 5.0) and np.all(f_lock[:, :3] < 25.0)
    # Motor-side PID stable on the flexible joint for every posture, with and without payload.
    for j in range(6):
        for j_l in link_inertias[:, j]:
            poles = _two_inertia_poles(
                drive.motor_inertia[j], j_l, ratio[j], drive.stiffness[j], drive.damping[j],
                drive.motor_viscous[j], drive.kp[j], drive.kd[j], drive.ki[j])
            assert poles.real.max() < 0.0, (j, j_l, poles)
            assert np.min(-poles.real / np.abs(poles)) > 0.03, (j, j_l, poles)


# ---------------------------------------------------------------------------------------
# PUMA 560: independent implementation from the standard-DH table
# ---------------------------------------------------------------------------------------

DEG = np.pi / 180
PUMA_D = [0.6718, 0.0, 0.15005, 0.4318, 0.0, 0.0]
PUMA_A = [0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0]
PUMA_ALPHA = [90 * DEG, 0.0, -90 * DEG, 90 * DEG, -90 * DEG, 0.0]
PUMA_MASS = [0.0, 17.4, 4.8, 0.82, 0.34, 0.09]  # published (link 1: 0)
PUMA_COM = [(0, 0, 0), (-0.3638, 0.006, 0.2275), (-0.0203, -0.0141, 0.070),
            (0, 0.019, 0), (0, 0, 0), (0, 0, 0.032)]
# Published diagonal inertias in DH frame i, except link 3's Izz: 0.0125 -> 0.0205
# (triangle inequality, see README). Link 1 is kept as published (m = 0, Iyy only):
# the URDF's small mass and disk-shaped inertia must not change any joint torque.
PUMA_INERTIA = [(0, 0.35, 0), (0.13, 0.524, 0.539), (0.066, 0.086, 0.0205),
                (1.8e-3, 1.3e-3, 1.8e-3), (0.3e-3, 0.4e-3, 0.3e-3),
                (0.15e-3, 0.15e-3, 0.04e-3)]
PUMA_JM = [200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6]  # motor side
PUMA_G = [-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686]
PUMA_B = [1.48e-3, 0.817e-3, 1.38e-3, 71.2e-6, 82.6e-6, 36.7e-6]  # motor side
PUMA_TAU_MAX = [97.6, 186.4, 89.4, 24.2, 20.1, 21.3]
PUMA_QLIM_DEG = [(-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266)]
GRAVITY = 9.81


def _dh(theta, d, a, alpha):
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha), as a 4x4 matrix."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def _dh_frames(q):
    """World poses of DH frames 0..6 (frame 0 = base)."""
    frames = [np.eye(4)]
    for i in range(6):
        frames.append(frames[-1] @ _dh(q[i], PUMA_D[i], PUMA_A[i], PUMA_ALPHA[i]))
    return frames


def _puma_dynamics_reference(q):
    """Mass matrix (no rotor inertia) and gravity generalized force, from the DH table.

    Lagrangian form: M = sum_i m_i Jv_i^T Jv_i + Jw_i^T R_i I_i R_i^T Jw_i and
    tau_g = sum_i m_i Jv_i^T g, with the geometric Jacobians of each link's centre of mass
    built from the DH frames directly (joint i turns about z of DH frame i-1).
    """
    frames = _dh_frames(q)
    g = np.array([0.0, 0.0, -GRAVITY])
    M = np.zeros((6, 6))
    tau_g = np.zeros(6)
    for i in range(6):
        X = frames[i + 1]
        R = X[:3, :3]
        com = X[:3, 3] + R @ np.asarray(PUMA_COM[i], dtype=float)
        Jv = np.zeros((3, 6))
        Jw = np.zeros((3, 6))
        for j in range(i + 1):
            z = frames[j][:3, 2]
            o = frames[j][:3, 3]
            Jv[:, j] = np.cross(z, com - o)
            Jw[:, j] = z
        I_W = R @ np.diag(PUMA_INERTIA[i]) @ R.T
        M += PUMA_MASS[i] * Jv.T @ Jv + Jw.T @ I_W @ Jw
        tau_g += PUMA_MASS[i] * Jv.T @ g
    return M, tau_g


@pytest.fixture(scope="module")
def puma():
    return _load(PUMA_URDF)


@pytest.fixture(scope="module")
def puma_rigid():
    return _load(PUMA_URDF, rotor_inertia=False)


def test_puma_parses_with_documented_actuators(puma):
    plant, _, model = puma
    assert plant.num_positions() == 6
    assert plant.num_actuators() == 6
    actuators = _actuators(plant)
    np.testing.assert_allclose([a.effort_limit() for a in actuators], PUMA_TAU_MAX)
    np.testing.assert_allclose([a.default_gear_ratio() for a in actuators], np.abs(PUMA_G))
    np.testing.assert_allclose([a.default_rotor_inertia() for a in actuators], PUMA_JM)
    for name, (lo, hi), b, gr in zip(JOINTS, PUMA_QLIM_DEG, PUMA_B, PUMA_G):
        joint = plant.GetJointByName(name)
        np.testing.assert_allclose(joint.position_lower_limits(), [lo * DEG], rtol=1e-9)
        np.testing.assert_allclose(joint.position_upper_limits(), [hi * DEG], rtol=1e-9)
        assert joint.velocity_upper_limits()[0] > 0
        # link-side viscous damping = B G^2
        assert joint.default_damping() == pytest.approx(b * gr**2, rel=1e-5)
    _assert_valid_inertias(plant, model)


def test_puma_forward_kinematics_matches_dh(puma):
    plant, context, _ = puma
    rng = np.random.default_rng(1234)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, size=6)
        plant.SetPositions(context, q)
        frames = _dh_frames(q)
        X_tool = plant.GetFrameByName("tool0").CalcPoseInWorld(context).GetAsMatrix4()
        np.testing.assert_allclose(X_tool, frames[6], atol=1e-9)
        for i in range(1, 7):
            # URDF link_i frame = DH frame i-1 turned by theta_i about its z axis.
            expected = frames[i - 1] @ _dh(q[i - 1], 0.0, 0.0, 0.0)
            X = plant.GetFrameByName(f"link_{i}").CalcPoseInWorld(context).GetAsMatrix4()
            np.testing.assert_allclose(X, expected, atol=1e-9)


def _relative_close(actual, expected, rtol):
    scale = max(np.max(np.abs(expected)), 1e-12)
    np.testing.assert_allclose(actual, expected, atol=rtol * scale, rtol=0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_puma_mass_matrix_and_gravity_match_independent_model(puma, puma_rigid, seed):
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, size=6)
    M_ref, tau_g_ref = _puma_dynamics_reference(q)

    plant, context, _ = puma_rigid
    plant.SetPositions(context, q)
    _relative_close(plant.CalcMassMatrix(context), M_ref, 1e-9)
    _relative_close(plant.CalcGravityGeneralizedForces(context), tau_g_ref, 1e-9)

    # With the rotor inertia, Drake adds Jm G^2 on the diagonal.
    plant, context, _ = puma
    plant.SetPositions(context, q)
    reflected = np.diag(np.asarray(PUMA_JM) * np.asarray(PUMA_G) ** 2)
    _relative_close(plant.CalcMassMatrix(context), M_ref + reflected, 1e-9)


def test_puma_mass_matrix_diagonal_at_known_posture(puma_rigid):
    plant, context, _ = puma_rigid
    qn = np.array([0.0, np.pi / 4, np.pi, 0.0, np.pi / 4, 0.0])
    plant.SetPositions(context, qn)
    M_ref, _ = _puma_dynamics_reference(qn)
    np.testing.assert_allclose(
        np.diag(plant.CalcMassMatrix(context)), np.diag(M_ref), rtol=1e-9)


def test_puma_gravity_load_matches_robotics_toolbox(puma):
    """Published gravity loads of Corke's toolbox (`gravload`, holding torque = -tau_g)."""
    plant, context, _ = puma
    np.testing.assert_allclose(
        plant.gravity_field().gravity_vector(), [0.0, 0.0, -GRAVITY])
    published = {
        "qz": (np.zeros(6), [0.0, 37.4837, 0.2489, 0.0, 0.0, 0.0]),
        "qs": (np.array([0, 0, -np.pi / 2, 0, 0, 0]), [0.0, 46.0069, 8.7722, 0.0, 0.0283, 0.0]),
    }
    for name, (q, holding) in published.items():
        plant.SetPositions(context, q)
        np.testing.assert_allclose(
            -plant.CalcGravityGeneralizedForces(context), holding, atol=1e-3, err_msg=name)
