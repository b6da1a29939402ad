"""Closed-loop simulation on a flexible-joint robot: systems, drive parameters, simulate.

The plans come from the ``make_smooth_plan`` / ``make_bang_bang_plan`` helpers below (a quintic
rest-to-rest motion and a trapezoidal-velocity motion whose torques jump, standing in for the
time-optimal plan). To run the same tests on planner output, replace the helpers (or the
``smooth_plan`` / ``bang_bang_plan`` fixtures) by functions returning a ``PlanResult``: only
``trajectory``, ``torque`` and ``traversal_time`` are used.
"""

import types

import numpy as np
import pytest
from pydrake.trajectories import PiecewisePolynomial

from drake_topt.drive import DriveParameters, load_drive_parameters
from drake_topt.errors import SimulationDivergedError
from drake_topt.path_dynamics import inverse_dynamics
from drake_topt.robot import Robot
from drake_topt.simulation import add_flexible_robot, simulate
from drake_topt.systems import CoulombFriction, FlexibleJointDrive

# A two-link arm moving in a vertical plane (gravity acts), with gears, rotor inertia, viscous and
# Coulomb friction.
URDF = """<?xml version="1.0"?>
<robot name="arm2" xmlns:drake="http://drake.mit.edu">
  <link name="world"/>
  <link name="base"><visual><geometry><box size="0.2 0.2 0.1"/></geometry></visual></link>
  <joint name="fix" type="fixed"><parent link="world"/><child link="base"/></joint>
  <link name="l1">
    <inertial><origin xyz="0.25 0 0"/><mass value="6"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.13" iyz="0" izz="0.13"/></inertial>
    <visual><origin xyz="0.25 0 0"/><geometry><box size="0.5 0.06 0.06"/></geometry>
      <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material></visual>
  </link>
  <link name="l2">
    <inertial><origin xyz="0.2 0 0"/><mass value="3"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.04"/></inertial>
    <visual><origin xyz="0.2 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.03" length="0.4"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.9 1"/></material></visual>
  </link>
  <link name="tool0"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="3" effort="150"/><dynamics damping="2.0" friction="3.0"/>
  </joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.5 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="3" effort="60"/><dynamics damping="0.8" friction="1.5"/>
  </joint>
  <joint name="tool" type="fixed"><parent link="l2"/><child link="tool0"/><origin xyz="0.4 0 0"/></joint>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type>
    <joint name="j1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m1"><drake:rotor_inertia value="1e-4"/><drake:gear_ratio value="GEAR1"/></actuator>
  </transmission>
  <transmission name="t2"><type>transmission_interface/SimpleTransmission</type>
    <joint name="j2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m2"><drake:rotor_inertia value="ROTOR2"/><drake:gear_ratio value="80"/></actuator>
  </transmission>
</robot>
"""

Q_START = np.array([0.2, -0.5])
Q_END = np.array([1.2, 0.6])
DURATION = 0.8  # s
SETTLE = 0.15  # s


def make_robot(*, gear1=100.0, rotor2=5e-5) -> Robot:
    return Robot.from_urdf(URDF.replace("GEAR1", repr(gear1)).replace("ROTOR2", repr(rotor2)))


def _plan_from_samples(robot, t, q, v, a, *, torque_robot=None):
    """A result-like object: q_d(t) (cubic Hermite, exact for the piecewise-quadratic and
    accurate for the quintic motion) and tau_d(t) = model (1) sampled densely (first-order hold)."""
    tau = inverse_dynamics(torque_robot or robot, q, v, a)
    return types.SimpleNamespace(
        trajectory=PiecewisePolynomial.CubicHermite(t, q.T, v.T),
        torque=PiecewisePolynomial.FirstOrderHold(t, tau.T),
        traversal_time=float(t[-1] - t[0]), robot_name=robot.name)


def make_smooth_plan(robot, *, q0=Q_START, q1=Q_END, duration=DURATION, num=400,
                     torque_robot=None):
    """Quintic rest-to-rest motion: zero velocity and acceleration at both ends, smooth torque."""
    t = np.linspace(0.0, duration, num)
    s = t / duration
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    ddp = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    d = q1 - q0
    return _plan_from_samples(robot, t, q0 + np.outer(p, d), np.outer(dp, d), np.outer(ddp, d),
                              torque_robot=torque_robot)


def bang_bang_switch_times(duration=DURATION):
    return (duration / 3, 2 * duration / 3)


def make_bang_bang_plan(robot, *, q0=Q_START, q1=Q_END, duration=DURATION, num=400,
                        torque_robot=None):
    """Trapezoidal velocity (piecewise-constant acceleration, like a time-optimal plan): the
    acceleration, and so the torque, jumps at the two switch times (over 0.2 ms) and at the end."""
    ta, tb = bang_bang_switch_times(duration)
    amax = 1.0 / (ta * (duration - ta))  # so that the normalized position reaches 1
    eps = 1e-4
    t = np.union1d(np.linspace(0.0, duration, num), [ta - eps, ta + eps, tb - eps, tb + eps])
    acc = np.where(t <= ta, amax, np.where(t < tb, 0.0, -amax))
    vel = np.where(t < ta, amax * t, np.where(t < tb, amax * ta, amax * (duration - t)))
    pos = np.where(t < ta, 0.5 * amax * t**2,
                   np.where(t < tb, 0.5 * amax * ta**2 + amax * ta * (t - ta),
                            1.0 - 0.5 * amax * (duration - t)**2))
    d = q1 - q0
    return _plan_from_samples(robot, t, q0 + np.outer(pos, d), np.outer(vel, d),
                              np.outer(acc, d), torque_robot=torque_robot)


def flexible_drive(robot, *, stiffness_scale=1.0, kp=(0.3, 0.15), kd=(0.012, 0.006),
                   ki=(1.0, 0.5), servo_rate=1000.0) -> DriveParameters:
    """Springs of about 30 Hz (link side), damped at 30 % of critical, and a PID of (12)."""
    K = np.array([2e4, 1e4]) * stiffness_scale
    D = 2 * 0.3 * np.sqrt(K * 0.5)
    return DriveParameters(stiffness=list(K), damping=list(D), kp=list(kp), kd=list(kd),
                           ki=list(ki), servo_rate=servo_rate)


@pytest.fixture(scope="module")
def robot():
    return make_robot()


@pytest.fixture(scope="module")
def smooth_plan(robot):
    return make_smooth_plan(robot)


@pytest.fixture(scope="module")
def bang_bang_plan(robot):
    return make_bang_bang_plan(robot)


# ------------------------------------------------------------------------------- systems
def test_drive_has_no_feedthrough_from_motor_torque():
    drive = FlexibleJointDrive(gear_ratio=[100, 80], motor_inertia=[1e-4, 5e-5],
                               stiffness=[2e4, 1e4], damping=[10, 5])
    u, link = drive.motor_torque_input.get_index(), drive.link_state_input.get_index()
    act, motor = drive.actuation_output.get_index(), drive.motor_state_output.get_index()
    assert not drive.HasDirectFeedthrough(u, act)
    assert not drive.HasDirectFeedthrough(u, motor)
    assert not drive.HasDirectFeedthrough(link, motor)
    assert drive.HasDirectFeedthrough(link, act)


def test_drive_dynamics_known_answer():
    drive = FlexibleJointDrive(gear_ratio=[100, 80], motor_inertia=[1e-4, 5e-5],
                               stiffness=[2e4, 1e4], damping=[10, 5], motor_viscous=[1e-3, 0])
    context = drive.CreateDefaultContext()
    drive.set_motor_state(context, [1.0, -2.0], [10.0, 0.0])
    drive.link_state_input.FixValue(context, [0.009, -0.02, 0.05, 0.0])
    drive.motor_torque_input.FixValue(context, [0.5, 0.1])
    tau_s = np.array([2e4 * (0.01 - 0.009) + 10 * (0.1 - 0.05), 1e4 * (-2.0 / 80 + 0.02)])
    np.testing.assert_allclose(drive.actuation_output.Eval(context), tau_s)
    np.testing.assert_allclose(drive.motor_state_output.Eval(context), [1, -2, 10, 0])
    xdot = drive.EvalTimeDerivatives(context).CopyToVector()
    theta_ddot = (np.array([0.5, 0.1]) - tau_s / [100, 80] - [1e-2, 0]) / [1e-4, 5e-5]
    np.testing.assert_allclose(xdot, np.concatenate([[10, 0], theta_ddot]))


def test_coulomb_friction_is_smoothed_sign():
    friction = CoulombFriction([3.0, 1.5], velocity_smoothing=1e-3)
    context = friction.CreateDefaultContext()
    friction.state_input.FixValue(context, [0, 0, 1.0, 0.0])
    np.testing.assert_allclose(friction.generalized_force_output.Eval(context), [-3.0, 0.0])
    with pytest.raises(ValueError, match="velocity_smoothing"):
        CoulombFriction([1.0], velocity_smoothing=0.0)


def test_add_flexible_robot_builds_a_diagram(robot, smooth_plan):
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    added = add_flexible_robot(builder=builder, robot=robot, drive=flexible_drive(robot),
                               plan=smooth_plan, saturate_motor_torque=True)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    added.set_initial_state(context)
    # Drake found no algebraic loop, the diagram is discrete, and the saturated motor torque is
    # within the limits.
    assert context.num_continuous_states() == 0
    u = added.motor_torque.Eval(added.servo.GetMyContextFromRoot(context))
    assert np.all(np.abs(u) <= robot.motor_torque_upper + 1e-12)
    assert set(added.log_columns) == {"plant_state", "motor_state", "motor_torque",
                                      "motor_command", "feedforward", "desired_motor_state"}


# ------------------------------------------------------------------------------- consistency
# With a very stiff drive, zero feedback gains and the exact model, the feedforward alone must
# reproduce the plan. Open loop, the servo's sampling delays the torque by one period T and so
# the motion by about T (q error ~ |q'| T: 4e-3 rad at 1 kHz on these plans); at 5 kHz the
# residual is a few 1e-4 rad. A double-counted rotor inertia, a 10 % wrong gear ratio or torques
# from the wrong model gave 0.04 rad to 0.4 rad.
EXACT_LINK_ERROR = 3e-3  # rad, link side
STIFF = dict(stiffness_scale=1000.0, kp=(0, 0), kd=(0, 0), ki=(0, 0), servo_rate=5000.0)


@pytest.mark.parametrize("make_plan", [make_smooth_plan, make_bang_bang_plan])
def test_feedforward_alone_tracks_plan_on_stiff_exact_model(robot, make_plan):
    sim = simulate(robot, make_plan(robot), drive=flexible_drive(robot, **STIFF),
                   settle_time=SETTLE, deflection_compensation="full")
    assert sim.metrics["peak_link_error_max"] < EXACT_LINK_ERROR, sim.metrics
    np.testing.assert_allclose(sim.u_applied, sim.u_feedforward, atol=1e-12)


def _double_counted_inertia(monkeypatch):
    original = Robot.make_plant

    def make_plant(self, builder=None, **kwargs):
        kwargs["reflected_inertia"] = True  # the plant reflects J_m r^2 and the drive has J_m
        return original(self, builder, **kwargs)

    monkeypatch.setattr(Robot, "make_plant", make_plant)


@pytest.mark.parametrize("mistake", ["double_counted_rotor_inertia", "wrong_gear_ratio",
                                     "plan_torque_from_wrong_model"])
def test_feedforward_check_detects_a_wrong_model(robot, monkeypatch, mistake):
    sim_robot, plan = robot, make_smooth_plan(robot)
    if mistake == "double_counted_rotor_inertia":
        _double_counted_inertia(monkeypatch)
    elif mistake == "wrong_gear_ratio":
        sim_robot = make_robot(gear1=110.0)
    else:
        plan = make_smooth_plan(robot, torque_robot=make_robot(rotor2=1e-4))
    sim = simulate(sim_robot, plan, drive=flexible_drive(sim_robot, **STIFF),
                   settle_time=SETTLE, deflection_compensation="full")
    assert sim.metrics["peak_link_error_max"] > 10 * EXACT_LINK_ERROR, sim.metrics


# ------------------------------------------------------------------------------- flexible drive
@pytest.fixture(scope="module")
def flexible_runs(robot, smooth_plan, bang_bang_plan):
    drive = flexible_drive(robot)
    return {"smooth": simulate(robot, smooth_plan, drive=drive, settle_time=SETTLE),
            "bang_bang": simulate(robot, bang_bang_plan, drive=drive, settle_time=SETTLE)}


def test_result_shapes_and_repr(flexible_runs, robot):
    sim = flexible_runs["smooth"]
    K, n = sim.t.size, robot.num_joints
    assert sim.t[-1] == pytest.approx(DURATION + SETTLE, abs=1.1e-3)
    for name in ("q", "q_desired", "link_error", "theta", "theta_desired", "tracking_error",
                 "u_applied", "u_feedforward"):
        assert getattr(sim, name).shape == (K, n), name
    for name in ("tcp_error", "accelerometer", "accelerometer_planned"):
        assert getattr(sim, name).shape == (K, 3), name
    assert sim.tcp_error_norm.shape == (K,)
    assert "SimulationResult('arm2'" in repr(sim) and "\n" not in repr(sim)
    with pytest.raises(ValueError):
        sim.q[0, 0] = 1.0  # read-only
    m = sim.metrics
    assert len(m["peak_tracking_error"]) == n and m["real_time_factor"] > 0
    # At rest after the move the accelerometer reads gravity as specific force (9.81 m/s^2 up).
    assert np.linalg.norm(sim.accelerometer[-1]) == pytest.approx(9.81, rel=1e-3)


def test_bang_bang_plan_shows_torque_peaks_at_the_jumps(flexible_runs):
    sim = flexible_runs["bang_bang"]
    deviation = np.max(np.abs(sim.u_applied - sim.u_feedforward), axis=1)
    # The start from rest is a torque jump too (static g -> full acceleration torque).
    jumps = np.array((0.0,) + tuple(bang_bang_switch_times()) + (DURATION,))
    distance = np.min(np.abs(sim.t[:, None] - jumps[None, :]), axis=1)
    near, far = distance < 0.05, distance > 0.1
    assert sim.t[np.argmax(deviation)] == pytest.approx(jumps[np.argmin(
        np.abs(jumps - sim.t[np.argmax(deviation)]))], abs=0.05)
    assert deviation[near].max() > 3 * deviation[far].max()


def test_smooth_plan_tracks_better_than_bang_bang(flexible_runs):
    smooth, bang = flexible_runs["smooth"].metrics, flexible_runs["bang_bang"].metrics
    assert smooth["peak_tracking_error_max"] < bang["peak_tracking_error_max"]
    assert smooth["peak_torque_deviation_max"] < bang["peak_torque_deviation_max"]
    assert smooth["peak_accelerometer_deviation"] < bang["peak_accelerometer_deviation"]


@pytest.mark.parametrize("gains", [dict(kd=(-0.05, -0.03)), dict(kp=(-3.0, -1.5))])
def test_unstable_gains_raise(robot, smooth_plan, gains):
    drive = flexible_drive(robot, **gains)
    with pytest.raises(SimulationDivergedError, match=r"t = \d"):
        simulate(robot, smooth_plan, drive=drive, settle_time=SETTLE)


def test_simulate_rejects_bad_options(robot, smooth_plan):
    drive = flexible_drive(robot)
    with pytest.raises(ValueError, match="simulator_config"):
        simulate(robot, smooth_plan, drive=drive, simulator_config={"accuracy": 1e-3})
    with pytest.raises(ValueError, match="plant_time_step .* must divide the servo period"):
        simulate(robot, smooth_plan, drive=drive, plant_time_step=3e-4)
    with pytest.raises(ValueError, match="max_wall_time"):
        simulate(robot, smooth_plan, drive=drive, max_wall_time=0.0)
    with pytest.raises(ValueError, match="deflection_compensation"):
        simulate(robot, smooth_plan, drive=drive, deflection_compensation="some")
    # Without drive= a robot with no bundled drive.yaml gets DriveParameters.for_robot (tested in
    # test_robot_loading.py).


def test_plot_simulation_writes_pngs(flexible_runs, tmp_path):
    from drake_topt.plotting import plot_simulation

    paths = plot_simulation(flexible_runs["bang_bang"], tmp_path)
    assert [p.name for p in paths] == ["tracking_error.png", "motor_torque.png",
                                       "accelerometer.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)


# ------------------------------------------------------------------------------- DriveParameters
def test_drive_parameters_validation(robot):
    good = flexible_drive(robot)
    resolved = good.resolved(robot)
    np.testing.assert_array_equal(resolved.motor_inertia, robot.rotor_inertia)  # empty = robot's
    np.testing.assert_array_equal(resolved.motor_viscous, [0, 0])
    cases = [
        (dict(stiffness=[1.0]), r"'stiffness' must have 2 entries"),
        (dict(stiffness=[2e4, -1.0]), r"'stiffness', joint 'j2': must be > 0"),
        (dict(damping=[-1.0, 0.0]), r"'damping', joint 'j1': must be >= 0"),
        (dict(kp=[float("nan"), 0.0]), r"'kp', joint 'j1': must be finite"),
        (dict(motor_inertia=[1e-4, 0.0]), r"'motor_inertia', joint 'j2': must be > 0"),
        (dict(motor_inertia=[2e-4, 5e-5]), r"'motor_inertia', joint 'j1'.*differs"),
    ]
    for change, message in cases:
        with pytest.raises(ValueError, match=message):
            DriveParameters(**{**good.__dict__, **change}).resolved(robot)
    mismatch = DriveParameters(**{**good.__dict__, "motor_inertia": [2e-4, 5e-5],
                                  "allow_inertia_mismatch": True})
    assert mismatch.resolved(robot).motor_inertia[0] == 2e-4


def test_drive_parameters_yaml(tmp_path, robot):
    path = tmp_path / "drive.yaml"
    path.write_text("stiffness: [2.0e4, 1.0e4]\ndamping: [85, 60]\nmotor_inertia: [1.0e-4, 5.0e-5]\n"
                    "motor_viscous: [0, 0]\nkp: [0.3, 0.15]\nkd: [0.012, 0.006]\nki: [1, 0.5]\n")
    drive = load_drive_parameters(path)
    assert drive.stiffness == [2e4, 1e4] and drive.resolved(robot).kd[1] == 0.006
    (tmp_path / "bad.yaml").write_text("stifness: [1, 2]\n")
    with pytest.raises(ValueError, match="stifness"):
        load_drive_parameters(tmp_path / "bad.yaml")
    with pytest.raises(ValueError, match="not found"):
        load_drive_parameters(tmp_path / "missing.yaml")


def test_bundled_drive_parameters_match_the_bundled_robot():
    from drake_topt.drive import bundled_drive_path

    if not bundled_drive_path("m16ib").is_file():
        pytest.skip("models/m16ib/drive.yaml is not there yet")
    resolved = DriveParameters.bundled("m16ib").resolved(Robot.bundled("m16ib"))
    assert resolved.stiffness.shape == (6,)


# ------------------------------------------------------------------------------- servo and drive
def _steps_of(u):
    """Indices where a logged, held signal changes."""
    return np.flatnonzero(np.any(np.abs(np.diff(u, axis=0)) > 0, axis=1)) + 1


@pytest.mark.parametrize("servo_rate", [250.0, 1000.0])
def test_servo_command_is_held_for_one_servo_period(robot, smooth_plan, servo_rate):
    sim = simulate(robot, smooth_plan, drive=flexible_drive(robot, servo_rate=servo_rate),
                   settle_time=SETTLE)
    period, log_period = 1.0 / servo_rate, 1e-3
    # The held command changes only at multiples of the servo period; the logger (every ms)
    # samples the hold just before it updates, so it sees each change one log sample later.
    changes = sim.t[_steps_of(sim.u_applied)] - sim.t[0] - log_period
    np.testing.assert_allclose(changes / period, np.round(changes / period), atol=1e-6)
    assert np.median(np.diff(changes)) == pytest.approx(period, rel=1e-6)
    assert sim.metrics["peak_link_error_max"] < 0.05  # both rates track


def test_servo_rate_is_validated(robot, smooth_plan):
    with pytest.raises(ValueError, match="servo_rate"):
        simulate(robot, smooth_plan, drive=flexible_drive(robot, servo_rate=0.0))


@pytest.fixture(scope="module")
def demanding_plan(robot):
    """A bang-bang motion fast enough that the feedforward exceeds the motor torque limits."""
    return make_bang_bang_plan(robot, duration=0.3)


def test_saturation_clips_the_command_and_reports_its_fraction(robot, demanding_plan):
    drive = flexible_drive(robot)
    ideal = simulate(robot, demanding_plan, drive=drive, settle_time=SETTLE,
                     saturate_motor_torque=False)
    assert ideal.metrics["peak_applied_torque_ratio_max"] > 1.05  # the plan asks too much
    np.testing.assert_array_equal(ideal.u_applied, ideal.u_command)
    real = simulate(robot, demanding_plan, drive=drive, settle_time=SETTLE)
    limit = robot.motor_torque_upper
    assert np.all(np.abs(real.u_applied) <= limit * (1 + 1e-12))
    np.testing.assert_allclose(real.u_applied, np.clip(real.u_command, -limit, limit))
    fraction = real.metrics["saturated_fraction"]
    np.testing.assert_allclose(fraction, np.mean(np.abs(real.u_command) > limit, axis=0))
    assert 0 < real.metrics["saturated_fraction_any"] < 1
    assert real.metrics["saturated_fraction_any"] >= max(fraction)
    assert real.metrics["peak_command_ratio_max"] > 1.0
    assert "saturated" in real.headline()


def test_max_wall_time_stops_with_the_time_reached(robot, smooth_plan):
    from drake_topt.errors import SimulationError, SimulationTimeoutError

    lines = []
    with pytest.raises(SimulationTimeoutError, match=r"at t = \d\.\d+ s of 0\.95") as info:
        simulate(robot, smooth_plan, drive=flexible_drive(robot), settle_time=SETTLE,
                 max_wall_time=1e-3, progress=lines.append, progress_interval=0.0)
    assert isinstance(info.value, SimulationError) and isinstance(info.value, ValueError)
    assert 0 < info.value.time < DURATION + SETTLE and info.value.wall_time >= 1e-3
    # A generous budget lets it finish, with a progress line (simulated time, real-time factor)
    # at every check when the interval is 0.
    sim = simulate(robot, smooth_plan, drive=flexible_drive(robot), settle_time=SETTLE,
                   max_wall_time=600.0, progress=lines.append, progress_interval=0.0)
    assert sim.end_time == pytest.approx(DURATION + SETTLE)
    assert lines and all("real-time factor" in line and "simulated" in line for line in lines)


def test_simulator_config_reaches_the_continuous_model(robot, smooth_plan):
    from pydrake.systems.analysis import SimulatorConfig

    drive = flexible_drive(robot)
    runs = {scheme: simulate(robot, smooth_plan, drive=drive, settle_time=SETTLE,
                             plant_time_step=0.0, simulator_config=SimulatorConfig(
                                 integration_scheme=scheme, accuracy=1e-4, max_step_size=1e-3,
                                 use_error_control=True))
            for scheme in ("radau3", "runge_kutta3")}
    steps = {scheme: sim.metrics["num_steps"] for scheme, sim in runs.items()}
    assert steps["radau3"] != steps["runge_kutta3"], steps  # the config was applied
    a, b = runs["radau3"].metrics, runs["runge_kutta3"].metrics
    assert a["peak_link_error_max"] == pytest.approx(b["peak_link_error_max"], rel=0.02)


def test_discrete_and_continuous_models_agree_without_friction():
    """Frictionless, the discrete arm and Drake's continuous plant + drive are the same model."""
    robot = Robot.from_urdf(URDF.replace('friction="3.0"', 'friction="0"')
                            .replace('friction="1.5"', 'friction="0"')
                            .replace("GEAR1", "100").replace("ROTOR2", "5e-5"))
    plan = make_smooth_plan(robot)
    drive = flexible_drive(robot)
    discrete = simulate(robot, plan, drive=drive, settle_time=SETTLE)
    continuous = simulate(robot, plan, drive=drive, settle_time=SETTLE, plant_time_step=0.0)
    for key in ("peak_tracking_error_max", "peak_link_error_max", "peak_tcp_error",
                "peak_torque_deviation_max"):
        # measured: within 0.3 % (trapezoidal 1 ms step against radau3)
        assert discrete.metrics[key] == pytest.approx(continuous.metrics[key], rel=0.01), key
    np.testing.assert_allclose(discrete.q, continuous.q, atol=2e-5)


# ------------------------------------------------------------------------------- systems
def _one_joint_arm(coulomb, *, stiffness=2e3, gear=50.0, rotor=1e-4, inertia=0.5):
    from conftest import one_joint_urdf

    from drake_topt.systems import FlexibleJointArm

    robot = Robot.from_urdf(one_joint_urdf(inertia=inertia, viscous=0.0, coulomb=coulomb,
                                           rotor=rotor, gear=gear))
    arm = FlexibleJointArm(robot.make_plant(reflected_inertia=False, joint_damping=False),
                           gear_ratio=[gear], motor_inertia=[rotor], stiffness=[stiffness],
                           damping=[2.0], viscous=[0.0], coulomb=[coulomb], time_step=1e-3)
    return robot, arm


def _run_arm(arm, motor_torque, duration):
    from pydrake.systems.analysis import Simulator

    context = arm.CreateDefaultContext()
    arm.set_state(context, q=[0.0], q_dot=[0.0], theta=[0.0], theta_dot=[0.0])
    arm.motor_torque_input.FixValue(context, [motor_torque])
    simulator = Simulator(arm, context)
    states = []
    for t in np.arange(1, int(round(duration / 1e-3)) + 1) * 1e-3:
        simulator.AdvanceTo(t)
        states.append(arm.link_state_output.Eval(context).copy())
    return np.array(states)


def test_stick_slip_friction_holds_below_the_breakaway_torque():
    # Fc = 3 N m link side; the motor pushes with r u = 1.2 N m through the spring (which
    # overshoots to at most 2 r u = 2.4 N m): the link must not move at all (smoothed friction
    # would let it creep).
    _, arm = _one_joint_arm(3.0)
    states = _run_arm(arm, 1.2 / 50.0, 0.5)
    assert np.abs(states).max() < 1e-12  # stuck, up to round-off


def test_stick_slip_friction_slides_with_the_closed_form_acceleration():
    # Above breakaway the joint slides; after the spring transient the mean acceleration is
    # (r u - Fc) / (J_l + J_m r^2) (no viscous friction, vertical axis: no gravity torque).
    gear, rotor, inertia, coulomb, push = 50.0, 1e-4, 0.5, 3.0, 8.0
    _, arm = _one_joint_arm(coulomb, gear=gear, rotor=rotor, inertia=inertia)
    states = _run_arm(arm, push / gear, 1.0)
    v = states[:, 1]
    expected = (push - coulomb) / (inertia + rotor * gear ** 2)
    mean_acceleration = (v[-1] - v[499]) / 0.5
    assert mean_acceleration == pytest.approx(expected, rel=0.01)
    assert np.all(v >= -1e-12)  # friction never pushes it backwards


def test_divergence_monitor_fails_the_simulation_naming_the_joint():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from drake_topt.systems import DivergenceMonitor

    builder = DiagramBuilder()
    monitor = builder.AddSystem(DivergenceMonitor(["a", "b"], [10.0, 20.0], threshold=0.5,
                                                  period=1e-2))
    for port, value in ((monitor.desired_position_input, [0.0, 0.0]),
                        (monitor.link_state_input, [0.1, 0.2, 0.0, 0.0]),
                        (monitor.motor_state_input, [1.0, 16.0, 0.0, 0.0])):  # b: 0.8 rad
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), port)
    simulator = Simulator(builder.Build())
    with pytest.raises(RuntimeError, match="motor"):
        simulator.AdvanceTo(0.05)
    assert monitor.divergence["joint"] == "b" and monitor.divergence["time"] == 0.0
    with pytest.raises(ValueError, match="threshold"):
        DivergenceMonitor(["a"], [1.0], threshold=0.0, period=1e-2)


def test_motor_servo_is_a_discrete_pid_with_hold():
    from drake_topt.systems import MotorServo

    servo = MotorServo(kp=[2.0], kd=[0.5], ki=[10.0], period=1e-3, torque_limit=[1.0])
    context = servo.CreateDefaultContext()
    servo.desired_state_input.FixValue(context, [0.1, 0.2])
    servo.estimated_state_input.FixValue(context, [0.0, 0.0])
    servo.feedforward_input.FixValue(context, [0.05])
    u0 = servo.initialize_hold(context)
    np.testing.assert_allclose(u0, [0.05 + 2.0 * 0.1 + 0.5 * 0.2])  # integral starts at 0
    np.testing.assert_allclose(servo.control_output.Eval(context), u0)
    assert not servo.HasDirectFeedthrough(servo.estimated_state_input.get_index(),
                                          servo.control_output.get_index())
    servo.feedforward_input.FixValue(context, [5.0])  # saturates
    servo.initialize_hold(context)
    np.testing.assert_allclose(servo.control_output.Eval(context), [1.0])
    np.testing.assert_allclose(servo.command_output.Eval(context), [5.0 + 0.2 + 0.1])


def test_cli_simulate_prints_its_headline(tmp_path, capsys):
    from drake_topt.cli import main

    problem = tmp_path / "problem.yaml"
    problem.write_text("robot: m16ib\nwaypoints:\n  - [-0.6, 0.1, -0.2, 0.3, -0.7, 0.2]\n"
                       "  - [0.2, 0.4, 0.0, 0.5, -0.9, 0.8]\noptions: {num_points: 100}\n")
    code = main(["simulate", str(problem), "--out", str(tmp_path / "out"), "--no-meshcat"])
    err = capsys.readouterr().err
    assert code in (0, 3)
    headline = [line for line in err.splitlines() if line.startswith("peak tracking error")]
    assert len(headline) == 1, err
    for words in ("peak TCP error", "peak |u - u_ff|", "saturated", "real-time factor"):
        assert words in headline[0]
    assert "Meshcat listening" not in err
    assert (tmp_path / "out" / "motor_torque.png").stat().st_size > 10_000


def test_seven_joint_fixture_and_its_drive_load():
    from pathlib import Path

    fixture = Path(__file__).resolve().parents[1] / "fixtures" / "iiwa14_class"
    arm = Robot.from_urdf(fixture / "iiwa14_class.urdf")
    drive = load_drive_parameters(fixture / "drive.yaml").resolved(arm)  # checks J_m = rotor
    assert arm.num_joints == 7 and drive.kp.shape == (7,) and drive.servo_rate == 1000.0
    assert np.all(arm.coulomb > 0) and np.all(arm.viscous > 0) and np.all(arm.gear_ratio > 1)


@pytest.mark.parametrize("seed", range(4))
def test_stick_slip_friction_step_solves_random_box_problems_exactly(seed):
    # The friction torque of one step is the unique solution of the box QP
    # min 1/2 f'Wf + y'f, |f| <= Fc. Against scipy's bounded least squares on the same problem
    # (W = L L': 1/2 |L'f + L^-1 y|^2), on random ill-conditioned W (condition up to about 1e4,
    # like an arm's mass matrix), joints without friction, and warm starts right, wrong or empty.
    from scipy.linalg import cholesky, solve_triangular
    from scipy.optimize import lsq_linear

    from drake_topt.systems.arm_step import coulomb_friction_step

    rng = np.random.default_rng(seed)
    for _ in range(150):
        n = int(rng.integers(1, 8))
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        W = (Q * np.logspace(0, rng.uniform(0, 4), n)) @ Q.T * 10.0 ** rng.uniform(-4, 0)
        W = 0.5 * (W + W.T)
        coulomb = np.abs(rng.normal(size=n)) + 0.01
        coulomb[rng.random(n) < 0.2] = 0.0
        y = rng.normal(size=n) * np.abs(W).max() * coulomb.max() * rng.uniform(0.1, 3.0)
        warm = rng.choice([-1.0, 0.0, 1.0], size=n) * coulomb * rng.choice([1.0, 0.5], size=n)
        f = coulomb_friction_step(W, y, coulomb, warm)
        rubbing = coulomb > 0  # the joints without friction have f = 0: not unknowns
        reference = np.zeros(n)
        if rubbing.any():
            L = cholesky(W[np.ix_(rubbing, rubbing)], lower=True)
            reference[rubbing] = lsq_linear(
                L.T, -solve_triangular(L, y[rubbing], lower=True),
                bounds=(-coulomb[rubbing], coulomb[rubbing]), tol=1e-13, method="bvls").x
        v_plus = y + W @ f
        scale = np.abs(y).max() + np.abs(W).max() * coulomb.max()
        assert np.all(np.abs(f) <= coulomb * (1 + 1e-12))
        stuck = np.abs(f) < coulomb * (1 - 1e-9)
        assert np.all(np.abs(v_plus[stuck]) <= 1e-9 * scale)          # stuck joints stop
        assert np.all((f * v_plus)[~stuck] <= 1e-9 * scale * coulomb.max())  # slide against v+
        np.testing.assert_allclose(f, reference, atol=1e-7 * max(coulomb.max(), 1e-12))


def test_default_plant_step_is_a_quarter_servo_period(robot, smooth_plan):
    from pydrake.systems.framework import DiagramBuilder

    from drake_topt.simulation.diagram import DEFAULT_SUBSTEPS

    systems = add_flexible_robot(builder=DiagramBuilder(), robot=robot,
                                 drive=flexible_drive(robot), plan=smooth_plan)
    assert systems.arm.substeps == DEFAULT_SUBSTEPS == 4
    assert systems.plant_time_step == pytest.approx(systems.servo_period / 4)


def test_tool_accelerometer_matches_drakes_accelerometer_system():
    # SimulationResult's accelerometer (tool_kinematics, from the logged motion) against Drake's
    # own Accelerometer system at the tool frame, fed by a continuous plant whose generalized
    # forces make it accelerate exactly as given.
    from pydrake.multibody.tree import MultibodyForces
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.sensors import Accelerometer

    from drake_topt.simulation.result import tool_kinematics

    robot = Robot.bundled("m16ib")
    builder = DiagramBuilder()
    plant, _ = robot.make_plant(builder)
    tool = plant.GetFrameByName(robot.tool_frame)
    sensor = builder.AddSystem(Accelerometer(
        body=tool.body(), X_BS=tool.GetFixedPoseInBodyFrame(),
        gravity_vector=plant.gravity_field().gravity_vector()))
    builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    sensor.get_body_velocities_input_port())
    builder.Connect(plant.get_body_spatial_accelerations_output_port(),
                    sensor.get_body_accelerations_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.get_actuation_input_port().FixValue(plant_context, np.zeros(plant.num_actuators()))
    rng = np.random.default_rng(3)
    K, n = 5, robot.num_joints
    q = rng.uniform(-1, 1, (K, n))
    v, vdot = rng.uniform(-2, 2, (K, n)), rng.uniform(-5, 5, (K, n))
    ours = tool_kinematics(robot, q, v, vdot)[1]
    forces = MultibodyForces(plant)
    for k in range(K):
        plant.SetPositions(plant_context, q[k])
        plant.SetVelocities(plant_context, v[k])
        plant.CalcForceElementsContribution(plant_context, forces)
        tau = plant.CalcInverseDynamics(plant_context, vdot[k], forces)
        plant.get_applied_generalized_force_input_port().FixValue(plant_context, tau)
        np.testing.assert_allclose(plant.get_generalized_acceleration_output_port().Eval(
            plant_context), vdot[k], atol=1e-8)
        drake = sensor.get_measurement_output_port().Eval(
            sensor.GetMyContextFromRoot(context))
        np.testing.assert_allclose(ours[k], drake, rtol=1e-9, atol=1e-9)


def test_bundled_robot_with_its_own_rotor_inertia_keeps_the_bundled_drive():
    # simulate() takes the bundled drive.yaml for a bundled robot; with a rotor_inertia override
    # the motors carry the robot's rotor inertia (before: a ValueError naming the mismatch).
    from drake_topt.drive import DriveParameters
    from drake_topt.simulation.runner import default_drive

    robot = Robot.bundled("m16ib", rotor_inertia=2e-4)
    drive = default_drive(robot)
    bundled = DriveParameters.bundled("m16ib")
    assert drive.motor_inertia == [2e-4] * 6
    assert drive.stiffness == bundled.stiffness
    np.testing.assert_allclose(drive.resolved(robot).motor_inertia, 2e-4)
    assert default_drive(Robot.bundled("m16ib")).motor_inertia == bundled.motor_inertia


@pytest.mark.parametrize("kw, match", [
    (dict(log_period="5"), "log_period must be finite and > 0 s, got '5'"),  # was a TypeError
    (dict(log_period=None), "log_period must be finite and > 0 s, got None"),
    (dict(hold_time=True), "hold_time must be finite and > 0 s, got True"),
    (dict(hold_time=-1.0), "hold_time must be finite and > 0 s, got -1.0"),
    (dict(coulomb_smoothing=float("nan")), "coulomb_smoothing must be finite and > 0 s"),
    (dict(plant_time_step="0"), "plant_time_step must be finite and >= 0 s, got '0'"),
])
def test_add_flexible_robot_refuses_bad_times_with_value_error(kw, match):
    from pydrake.systems.framework import DiagramBuilder

    robot = make_robot()
    with pytest.raises(ValueError, match=match):
        add_flexible_robot(builder=DiagramBuilder(), robot=robot, drive=flexible_drive(robot),
                           plan=make_smooth_plan(robot), **kw)


def test_simulate_refuses_bad_arguments_before_running():
    robot = make_robot()
    result = make_smooth_plan(robot)
    for kw, match in ((dict(settle_time="1"), "settle_time must be a finite number"),
                      (dict(max_wall_time="5"), "max_wall_time must be > 0 s or None"),
                      (dict(saturate_motor_torque="no"), "saturate_motor_torque must be True"),
                      (dict(drive={}), "drive must be DriveParameters"),
                      (dict(meshcat_html="/nonexistent_dir/x.html"), "does not exist")):
        with pytest.raises(ValueError, match=match):
            simulate(robot, result, **kw)
    with pytest.raises(ValueError, match="log_period must be finite and > 0 s, got '5'"):
        simulate(robot, result, log_period="5")  # was a TypeError from max(settle_time, "5")
    with pytest.raises(ValueError, match="result must be a plan"):
        simulate(robot, {})
    with pytest.raises(ValueError, match="robot must be a drake_topt Robot"):
        simulate(None, result)
