"""The planner core against closed-form answers, Drake's Toppra, and its own verification."""

import warnings

import numpy as np
import pytest
from scipy.optimize import brentq

from conftest import one_joint_urdf
from drake_topt import (InfeasiblePathError, JointPath, PlanVerificationError, Robot,
                        SolverFailedError, plan)
from drake_topt.path_dynamics import compute_path_dynamics, inverse_dynamics
from drake_topt.toppra_check import solve_with_drake_toppra
from drake_topt.verification import PlanVerificationWarning, sample_motion, verify
from drake_topt.constraints import TorqueLimits


# ---------------------------------------------------------------------------- closed form
def closed_form_time(J, Dv, Fc, tau_max, L):
    """Rest-to-rest time over distance L for J q'' + Dv q' + Fc sgn(q') = tau, |tau| <= tau_max.

    Bang-bang: accelerate with +tau_max until the switch speed v1, then brake with -tau_max.
    In the phase plane, x_acc(v) = -v/k - A/k^2 ln(1 - k v/A) and x_dec(v) = v/k - B/k^2 ln(1 + k v/B)
    with A = (tau_max - Fc)/J, B = (tau_max + Fc)/J, k = Dv/J; v1 solves x_acc + x_dec = L.
    """
    A, B, k = (tau_max - Fc) / J, (tau_max + Fc) / J, Dv / J
    x_acc = lambda v: -v / k - A / k**2 * np.log(1 - k * v / A)  # noqa: E731
    x_dec = lambda v: v / k - B / k**2 * np.log(1 + k * v / B)  # noqa: E731
    v1 = brentq(lambda v: x_acc(v) + x_dec(v) - L, 1e-12, A / k * (1 - 1e-12))
    return -np.log(1 - k * v1 / A) / k + np.log(1 + k * v1 / B) / k


@pytest.fixture(scope="module")
def one_joint():
    robot = Robot.from_urdf(one_joint_urdf())
    J = robot.plant.CalcMassMatrix(robot.plant.CreateDefaultContext())[0, 0]
    L = 2.0
    exact = closed_form_time(J, robot.viscous[0], robot.coulomb[0], robot.torque_upper[0], L)
    return robot, JointPath.from_waypoints(np.array([[0.0], [L]])), exact


def test_one_joint_mass_includes_reflected_rotor_inertia(one_joint):
    robot, _, _ = one_joint
    J = robot.plant.CalcMassMatrix(robot.plant.CreateDefaultContext())[0, 0]
    assert J == pytest.approx(0.5 + 1e-4 * 50.0**2)


def test_closed_form_traversal_time_converges_with_n(one_joint):
    robot, path, exact = one_joint
    errors = []
    for N in (50, 200, 800):
        result = plan(robot, path, num_points=N)
        assert result.verification.passed or N < 800
        errors.append(abs(result.traversal_time - exact) / exact)
    assert errors[0] > errors[1] > errors[2]
    assert errors[-1] < 5e-4


@pytest.mark.parametrize("solver", ["clarabel", "scs"])
def test_closed_form_on_both_solvers(one_joint, solver):
    robot, path, exact = one_joint
    # SCS (first order) needs ~30k iterations here already: a small grid keeps it fast. Both
    # solvers see the same single solve (repair off and the midpoints only: N = 40 then leaves
    # the torque 0.3 % above its limit between grid points, which the repair would refine away
    # on different grids).
    with pytest.warns(PlanVerificationWarning):
        result = plan(robot, path, num_points=40, solver=solver, fallback=False, repair=False,
                      inner_rows=2)
    assert result.solver.solver == solver
    assert result.traversal_time == pytest.approx(exact, rel=5e-3)
    with pytest.warns(PlanVerificationWarning):
        reference = plan(robot, path, num_points=40, repair=False, inner_rows=2)
    assert result.traversal_time == pytest.approx(reference.traversal_time, rel=1e-5)
    assert result.verification.relaxation_gap < 1e-3


def test_friction_slows_the_one_joint_motion(one_joint):
    robot, path, exact = one_joint
    # The rigid-body plan breaks the complete model's limits by the friction it leaves out: it is
    # returned only as the paper's single solve (repair=False), with the warning.
    with pytest.warns(PlanVerificationWarning):
        rigid = plan(robot, path, num_points=200, friction=False, repair=False)
    J = robot.plant.CalcMassMatrix(robot.plant.CreateDefaultContext())[0, 0]
    # Without friction the answer is 2 sqrt(L J / tau_max).
    assert rigid.traversal_time == pytest.approx(2 * np.sqrt(2.0 * J / 20.0), rel=2e-3)
    assert exact > rigid.traversal_time * 1.02
    # With the repair on, the rigid-body plan cannot be verified, and the error says why.
    with pytest.raises(PlanVerificationError, match="friction=False"):
        plan(robot, path, num_points=200, friction=False)
    # ... and only for such a plan: the same failed verification of a plan made with friction
    # gets no such hint.
    from drake_topt import planner
    from drake_topt.options import PlanOptions
    from drake_topt.repair import verification_error

    with_friction = planner._validate(robot, path, 0.0, 0.0, PlanOptions(num_points=200),
                                      dict(planner.LIMIT_KEYWORDS), ())
    assert "friction=False" not in str(verification_error(with_friction, rigid))


def test_paper_objective_time_estimate_is_off_but_trajectory_is_true(one_joint):
    robot, path, exact = one_joint
    result = plan(robot, path, num_points=200, objective="paper", alpha=0.01)
    assert result.paper_time is not None
    # (9)/(11) misjudge the time near zero speed (d ~ 1/(alpha c_2) is huge, and (11) integrates
    # it across a 1/sqrt(s) singularity); the returned trajectory is
    # the planned motion and its duration is the true time.
    assert abs(result.paper_time[-1] - exact) / exact > 0.1
    assert result.traversal_time == pytest.approx(exact, rel=3e-3)
    assert result.trajectory.end_time() == pytest.approx(result.traversal_time)


# ---------------------------------------------------------------------------- result contract
def test_result_trajectory_matches_the_plan(m16ib, m16ib_path):
    result = plan(m16ib, m16ib_path, num_points=300)
    traj = result.trajectory
    assert traj.end_time() - traj.start_time() == pytest.approx(result.traversal_time)
    qd = np.asarray(traj.MakeDerivative(1).vector_values(result.t)).T
    qdd = np.asarray(traj.MakeDerivative(2).vector_values(result.t)).T
    scale_v = np.abs(result.qd).max()
    scale_a = np.abs(result.qdd).max()
    assert np.abs(qd - result.qd).max() < 1e-6 * scale_v
    assert np.abs(qdd - result.qdd).max() < 1e-6 * scale_a
    assert np.asarray(result.torque.vector_values(result.t)).T == pytest.approx(result.tau)
    # The repair may refine the grid (N >= 300, the points added are recorded).
    N = result.num_points
    assert N == 300 + result.repair.points_added
    assert result.tau.shape == (N, 6) and result.s.shape == (N,)
    motor = np.asarray(result.motor_torque.vector_values(result.t)).T
    assert motor == pytest.approx(result.tau / m16ib.gear_ratio)
    # Section IV: tau_d - tau_feas = 0 at the grid points.
    assert result.verification.feasibility_residual < 1e-6 * m16ib.torque_upper.max()
    assert result.verification.relaxation_gap < 1e-5
    assert set(result.timings) >= {"coefficients", "build", "solve", "plan", "total"}
    assert result.solver.iterations > 0


def test_plan_respects_torque_limits_between_grid_points(m16ib, m16ib_path):
    result = plan(m16ib, m16ib_path, num_points=1200)
    assert result.verification.passed
    assert 0.99 < result.verification.max_torque_ratio <= 1.001  # bang-bang: a limit is active


def test_coefficients_agree_with_independent_inverse_dynamics(m16ib, m16ib_path):
    samples = m16ib_path.evaluate(np.linspace(0, 1, 40))
    dyn = compute_path_dynamics(m16ib, samples)
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=40), rng.uniform(0.1, 2.0, 40)
    c = np.sqrt(b)
    tau = dyn.torque(a, b, c)
    ref = inverse_dynamics(m16ib, samples.h, samples.dh * c[:, None], dyn.joint_acceleration(a, b))
    assert np.abs(tau - ref).max() < 1e-9 * np.abs(ref).max()


def test_nonzero_boundary_speeds(m16ib, m16ib_path):
    result = plan(m16ib, m16ib_path, num_points=300, s_dot_start=0.5, s_dot_end=0.3)
    assert result.c[0] == pytest.approx(0.5) and result.c[-1] == pytest.approx(0.3)
    v0 = result.trajectory.EvalDerivative(0.0, 1)[:, 0]
    assert v0 == pytest.approx(m16ib_path.evaluate([0.0]).dh[0] * 0.5, rel=1e-6)


def test_stationary_ends_give_a_smooth_feasible_answer(m16ib):
    Q = np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2], [0.2, 0.4, 0.0, 0.5, -0.9, 0.8],
                  [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]])
    path = JointPath.from_waypoints(Q, end_slopes="zero")
    result = plan(m16ib, path, num_points=600)
    assert result.options["stationary_points"] == 2
    assert result.verification.passed, result.verification
    # The joints rest at both ends although s' is free there (q' = h' s' with h' = 0).
    for t in (0.0, result.traversal_time):
        assert np.abs(result.trajectory.EvalDerivative(t, 1)).max() < 1e-9
    # No alternating s'' near the ends (h' = 0 leaves s'' unconstrained there; the solver would
    # put huge alternating values into it).
    for part in (result.a[:30], result.a[-30:]):
        flips = np.sum(np.diff(np.sign(np.diff(part))) != 0)
        assert flips <= 3
    moving = plan(m16ib, JointPath.from_waypoints(Q), num_points=600)
    assert np.abs(result.a).max() < 1e3 * np.abs(moving.a).max()


# ---------------------------------------------------------------------------- Drake Toppra
def test_agrees_with_drake_toppra_without_friction(m16ib, m16ib_path):
    with pytest.warns(PlanVerificationWarning):
        ours = plan(m16ib, m16ib_path, num_points=800, friction=False, repair=False)
    theirs = solve_with_drake_toppra(m16ib, m16ib_path, num_points=800,
                                     velocity_limits=m16ib.velocity_upper)
    assert ours.traversal_time == pytest.approx(theirs.traversal_time, rel=5e-3)
    # With friction, Toppra's plan replayed through (1) exceeds the limits, ours does not.
    assert theirs.max_torque_ratio_full > 1.01
    assert plan(m16ib, m16ib_path, num_points=800).verification.max_torque_ratio < 1.002


# ---------------------------------------------------------------------------- verification
def test_verification_catches_an_injected_violation(m16ib, m16ib_path):
    result = plan(m16ib, m16ib_path, num_points=300)
    faster = result.time_scaling.Clone()
    faster.ScaleTime(0.9)  # 10 % faster than planned: the torque must exceed the limits
    from pydrake.trajectories import PathParameterizedTrajectory

    traj = PathParameterizedTrajectory(m16ib_path.trajectory, faster)
    motion = sample_motion(m16ib, traj, faster, m16ib_path, result.t * 0.9)
    fam = TorqueLimits(m16ib)
    with pytest.warns(PlanVerificationWarning):
        check = verify(m16ib, motion, families=[fam], b=result.b, c=result.c,
                       tau_plan=result.tau, t_grid=result.t * 0.9)
    assert not check.passed
    assert check.max_torque_ratio > 1.1


# ---------------------------------------------------------------------------- bad input
def test_bad_inputs_raise_clear_errors(m16ib, m16ib_path):
    two = JointPath.from_waypoints(np.zeros((3, 2)) + np.arange(3)[:, None])
    with pytest.raises(ValueError, match="dimension 2"):
        plan(m16ib, two)
    with pytest.raises(ValueError, match="num_points"):
        plan(m16ib, m16ib_path, num_points=3)
    with pytest.raises(ValueError, match="num_points"):
        plan(m16ib, m16ib_path, num_points=100.5)
    with pytest.raises(ValueError, match="s_dot_start"):
        plan(m16ib, m16ib_path, s_dot_start=-1.0)
    with pytest.raises(ValueError, match="s_dot_end"):
        plan(m16ib, m16ib_path, s_dot_end=float("nan"))
    with pytest.raises(ValueError, match="joint_2"):
        upper = m16ib.torque_upper.copy()
        upper[1] = -2000.0
        plan(m16ib, m16ib_path, torque_upper=upper)
    with pytest.raises(ValueError, match="unknown solver 'mosek'"):
        plan(m16ib, m16ib_path, solver="mosek")
    with pytest.raises(ValueError, match="unknown objective"):
        plan(m16ib, m16ib_path, objective="fast")
    with pytest.raises(ValueError, match="one entry per joint"):
        plan(m16ib, m16ib_path, torque_upper=[1.0, 2.0])


def test_nan_path_values_are_rejected(m16ib):
    Q = np.zeros((4, 6))
    Q[2, 3] = np.nan
    with pytest.raises(ValueError, match="waypoint 2"):
        JointPath.from_waypoints(Q)
    from pydrake.trajectories import PiecewisePolynomial

    bad = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.array([[0.0, np.nan]] * 6))
    with pytest.raises(ValueError, match="not finite"):
        plan(m16ib, JointPath(bad), num_points=10)


def test_path_with_a_corner_is_rejected_naming_its_s():
    from pydrake.trajectories import PiecewisePolynomial

    kinked = PiecewisePolynomial.FirstOrderHold([0.0, 1.0, 2.0], np.array([[0.0, 1.0, 0.0]]))
    with pytest.raises(ValueError, match=r"corner .* at s = 0\.5"):
        JointPath(kinked)


def test_bad_urdfs_raise():
    with pytest.raises(ValueError, match="malformed URDF"):
        Robot.from_urdf("<robot name='x'><link name='a'>")
    # No <transmission>: the effort limit comes from <limit effort> directly.
    no_actuator = one_joint_urdf().split("<transmission")[0] + "</robot>"
    np.testing.assert_allclose(Robot.from_urdf(no_actuator).torque_upper, [20.0])
    no_effort = one_joint_urdf().replace('effort="20.0"', "")
    with pytest.raises(ValueError, match="no torque limit.*torque_limits="):
        Robot.from_urdf(no_effort)
    with pytest.raises(ValueError, match="not found"):
        Robot.from_urdf("/nonexistent/robot.urdf")


def test_gravity_beyond_the_limit_is_infeasible_with_location():
    # A horizontal axis: gravity torque m g r = 1 * 9.81 * 0.5 > effort 3 N m.
    urdf = one_joint_urdf(effort=3.0, axis="0 1 0", coulomb=0.0, viscous=0.0).replace(
        '<origin xyz="0 0 0"/>', '<origin xyz="0.5 0 0"/>')
    robot = Robot.from_urdf(urdf)
    path = JointPath.from_waypoints(np.array([[-0.5], [0.5]]))
    with pytest.raises(InfeasiblePathError) as err:
        plan(robot, path, num_points=50)
    assert err.value.joint == "j1" and err.value.constraint == "torque"
    assert 0.0 <= err.value.s <= 1.0
    assert "j1" in str(err.value) and "s =" in str(err.value)


def test_unreachable_end_speed_is_infeasible(one_joint):
    robot, path, _ = one_joint
    with pytest.raises(InfeasiblePathError):
        plan(robot, path, num_points=100, s_dot_end=50.0)


def test_solver_failure_reports_status(one_joint, monkeypatch):
    import drake_topt.solve as solve
    from pydrake.solvers import ScsSolver, SolverOptions

    def starved():
        options = SolverOptions()
        options.SetOption(ScsSolver.id(), "max_iters", 3)
        return ScsSolver(), options

    monkeypatch.setitem(solve.SOLVERS, "scs", starved)
    robot, path, _ = one_joint
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SolverFailedError) as err:
            plan(robot, path, num_points=200, solver="scs", fallback=False)
    assert err.value.solver == "scs" and err.value.status


def test_failed_fast_solve_is_retried_carefully(m16ib, m16ib_default_path, monkeypatch):
    """A fast Clarabel attempt that fails (here: starved of iterations) is repeated with the careful
    settings, which reach "Solved" and the same traversal time as an unstarved solve."""
    import drake_topt.solve as solve
    from drake_topt.planner import PAPER_SMOOTH

    path = m16ib_default_path
    kw = dict(num_points=300, **PAPER_SMOOTH)
    reference = plan(m16ib, path, **kw)
    assert reference.solver.settings == "fast"
    monkeypatch.setitem(solve.SOLVERS, "clarabel",
                        lambda: solve._clarabel({**solve.CLARABEL_FAST, "max_iter": 3}))
    retried = plan(m16ib, path, **kw)
    assert retried.solver.settings == "careful" and retried.solver.status == "Solved"
    # within the fast attempt's duality gap tolerance (the careful one's is tighter)
    assert retried.traversal_time == pytest.approx(reference.traversal_time,
                                                   rel=solve.CLARABEL_FAST["tol_gap_rel"])


def test_s_ddot_regularization_removes_spikes_at_negligible_cost(m16ib, m16ib_default_path):
    path = m16ib_default_path
    raw = plan(m16ib, path, num_points=1200, s_ddot_regularization=0.0)
    smooth = plan(m16ib, path, num_points=1200)
    spikes = lambda r: np.sort(np.abs(np.diff(r.a, 2)))[-5:].mean()  # noqa: E731
    assert spikes(smooth) < 0.6 * spikes(raw)
    assert smooth.traversal_time == pytest.approx(raw.traversal_time, rel=1e-3)
    assert smooth.verification.passed
    with pytest.raises(ValueError, match="s_ddot_regularization"):
        plan(m16ib, path, num_points=100, s_ddot_regularization=-1.0)


@pytest.mark.parametrize("N", [800, 1600])
def test_between_grid_torque_at_spline_knots(m16ib, N):
    # The default path is a joint spline through IK samples: its third derivative jumps at every
    # knot, which linear interpolation of the coefficients to the midpoints would miss (~0.3 %).
    from drake_topt import CartesianPath

    cartesian, q_seed = CartesianPath.default_for("m16ib")
    path, _ = cartesian.to_joint_path(m16ib, q_seed=q_seed)
    result = plan(m16ib, path, num_points=N)
    assert result.verification.max_torque_ratio < 1.001


def test_path_outside_position_limits_is_rejected(m16ib):
    Q = np.array([[0.0, 0.1, -0.2, 0.3, -0.7, 0.2], [3.5, 0.1, -0.2, 0.3, -0.7, 0.2]])
    with pytest.raises(ValueError, match="position limits of joint 'joint_1'"):
        plan(m16ib, JointPath.from_waypoints(Q), num_points=50)


def test_two_waypoints_honour_end_slopes_and_flags_are_checked(m16ib, m16ib_path):
    Q = np.array([[0.0] * 6, [0.5] * 6])
    path = JointPath.from_waypoints(Q, end_slopes="zero")
    assert np.abs(path.evaluate([0.0, 1.0]).dh).max() < 1e-12
    with pytest.raises(ValueError, match="end_slopes"):
        JointPath.from_waypoints(Q, end_slopes="bogus")
    with pytest.raises(ValueError, match="verify_tolerance"):
        plan(m16ib, m16ib_path, num_points=50, verify_tolerance=float("nan"))
    with pytest.raises(ValueError, match="friction"):
        plan(m16ib, m16ib_path, num_points=50, friction="no")


def test_fine_grid_rest_end_keeps_a_positive_speed_next_to_the_end(m16ib):
    """Regression (kind 3 of the guaranteed-plans issue): at N = 4800 on this random path Clarabel
    returned b = -1e-6 at the grid point next to the resting end (b is O(ds |a|) there, the
    solver's absolute tolerance), and the time law stopped the motion in the last segment
    ("the planned path speed vanishes"). b there now comes from the collocation (8)."""
    Q = np.array([[0.311712, 0.91191, 0.626186, -1.097082, -0.145844, -0.818184],
                  [-0.289297, -0.269001, 1.516155, -0.895341, 0.419708, -0.626999],
                  [1.109924, 0.964746, -1.037927, 1.084083, 1.087231, 1.268942],
                  [0.206864, -0.162632, -0.852077, 1.344305, 0.12786, -1.003574],
                  [1.139535, 0.91971, 0.300117, -0.388653, -0.217581, -0.818419]])
    result = plan(m16ib, JointPath.from_waypoints(Q), num_points=4800)
    assert result.verification.passed
    assert result.b[-2] > 0 and result.b[1] > 0
    # The collocation (8) holds in the end segments of the returned grid solution.
    ds = np.diff(result.s)
    np.testing.assert_allclose(result.b[-1] - result.b[-2], ds[-1] * (result.a[-2] + result.a[-1]),
                               rtol=1e-3, atol=1e-9)


def _default_path(robot):
    from drake_topt import CartesianPath

    cartesian, q_seed = CartesianPath.default_for(robot.name)
    return cartesian.to_joint_path(robot, q_seed=q_seed)[0]


def _times_at(result, path, s_values):
    """Times at which the returned motion passes the path positions ``s_values`` (brentq on the
    time scaling, independently of the verification's own search)."""
    u0, u1 = path.parameter_interval
    u = lambda t: result.time_scaling.value(t)[0, 0]  # noqa: E731
    return np.array([brentq(lambda t: u(t) - (u0 + x * (u1 - u0)), 0.0, result.traversal_time,
                            xtol=1e-14) for x in np.asarray(s_values)])


@pytest.mark.parametrize("name, N", [("m16ib", 600), ("puma560", 1000)])
def test_torque_at_path_knots_is_sampled_and_within_limits(name, N):
    # The default paths are joint splines through IK samples: h''' jumps at every knot, the
    # torque has a kink there and can peak on the knot itself, between the verification's regular
    # samples (m16ib, N = 600: 1.0013 of a limit at s = 0.6288 while the library reported 1.0001).
    robot = Robot.bundled(name)
    path = _default_path(robot)
    result = plan(robot, path, num_points=N)
    knots = path.breaks()
    assert knots.size > 100
    t = _times_at(result, path, knots)
    traj = result.trajectory
    q = np.asarray(traj.vector_values(t)).T
    v = np.asarray(traj.MakeDerivative(1).vector_values(t)).T
    vdot = np.asarray(traj.MakeDerivative(2).vector_values(t)).T
    dh = path.evaluate(knots).dh
    tau = inverse_dynamics(robot, q, v, vdot, friction=True, coulomb_sign=np.sign(dh))
    ratio = np.max(np.maximum(tau / robot.torque_upper, tau / robot.torque_lower))
    assert ratio <= 1.0 + result.verification.tolerance
    # ... and the verification looked there (its samples include the knots).
    assert result.verification.max_torque_ratio >= ratio - 1e-9


def test_dense_samples_include_path_breaks_and_both_sides_of_coulomb_reversals(m16ib):
    path = _default_path(m16ib)
    result = plan(m16ib, path, num_points=300)
    motion = sample_motion(m16ib, result.trajectory, result.time_scaling, path, result.t)
    assert np.all(np.diff(motion.t) > 0)
    np.testing.assert_array_equal(motion.t[motion.grid_index], result.t)
    knots = path.breaks()
    inside = (knots > 0) & (knots < 1)
    assert np.max(np.min(np.abs(motion.s[:, None] - knots[None, inside]), axis=0)) < 1e-9
    # Reversals: where a joint's sgn h' changes between consecutive samples, the two samples lie
    # within a millionth of a regular sample interval of each other, one on each side.
    flips = np.nonzero(motion.coulomb_sign[:-1] * motion.coulomb_sign[1:] < 0)
    assert flips[0].size > 0
    dt = np.diff(motion.t)[flips[0]]
    regular = np.median(np.diff(result.t)) / 4
    assert np.all(dt <= 3e-6 * regular)


def test_failing_segments_assigns_samples_by_time(m16ib):
    from drake_topt.repair import failing_segments

    path = _default_path(m16ib)
    result = plan(m16ib, path, num_points=300)
    motion = sample_motion(m16ib, result.trajectory, result.time_scaling, path, result.t)
    # A band 1 % narrower than the plan's: the worst sample fails by about 1 %.
    fam = TorqueLimits(m16ib, 0.99 * m16ib.torque_lower, 0.99 * m16ib.torque_upper)
    excess = failing_segments(motion, [fam], result.t, 1e-3)
    ratios = fam.ratios(motion)
    worst = int(np.argmax(ratios))
    seg = int(np.searchsorted(result.t, motion.t[worst], side="right") - 1)
    seg = min(seg, result.t.size - 2)
    assert excess[seg] == pytest.approx(ratios[worst] - 1.0)
    # Every failing sample marks its own segment and, on a grid point k >= 1, segment k - 1 too.
    expected = np.zeros(result.t.size - 1)
    on_point = {int(i): k for k, i in enumerate(motion.grid_index)}
    for i in np.flatnonzero(ratios > 1.0 + 0.5e-3):
        for j in {int(np.clip(np.searchsorted(result.t, motion.t[i], side="right") - 1, 0,
                              result.t.size - 2)), on_point.get(int(i), 0) - 1}:
            if j >= 0:
                expected[j] = max(expected[j], ratios[i] - 1.0)
    np.testing.assert_allclose(excess, expected)


def test_non_numbers_and_badly_scaled_inputs_are_refused_naming_the_argument(m16ib, m16ib_path):
    # Booleans, complex numbers, strings, dicts and ragged lists used to be taken as numbers or to
    # fail inside numpy (velocity_limits=True planned at 1 rad/s); huge path parameters aborted
    # the interpreter inside Drake's spline.
    Q = np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2], [0.0, 0.4, -0.5, 0.6, -0.2, -0.3],
                  [0.5, 0.2, -0.1, 0.1, 0.4, 0.1]])
    for kw, match in ((dict(velocity_limits=True), "velocity_limits must be real numbers"),
                      (dict(torque_upper=np.full(6, 10 + 1j)), "torque_upper must be real"),
                      (dict(torque_upper=["a"] * 6), "torque_upper must hold real numbers"),
                      (dict(torque_upper={"joint_1": 5.0}), "torque_upper must be a number"),
                      (dict(acceleration_limits=[1.0, [2.0, 3.0]]), "acceleration_limits must"),
                      (dict(options={"num_points": 100}), "options must be a PlanOptions"),
                      (dict(num_points=10**8), "num_points must be at most 1,000,000")):
        with pytest.raises(ValueError, match=match):
            plan(m16ib, m16ib_path, **kw)
    with pytest.raises(ValueError, match="torque_limits must be real numbers"):
        Robot.bundled("m16ib", torque_limits=True)
    for kw, match in ((dict(s=[0.0, 1e200, 2e200]), "rescale it"),
                      (dict(s=[0.0, 1e-300, 2e-300]), "rescale it"),
                      (dict(s=["a", "b", "c"]), "s must hold real numbers"),
                      (dict(end_slopes=np.full((2, 6), np.nan)), "end_slopes must be finite")):
        with pytest.raises(ValueError, match=match):
            JointPath.from_waypoints(Q, **kw)
    with pytest.raises(ValueError, match="waypoints must be a number or a rectangular"):
        JointPath.from_waypoints([[0, 1, 2, 3, 4, 5], [0, 1, 2]])
    with pytest.raises(ValueError, match="too large to parameterize by chord length"):
        JointPath.from_waypoints(Q * 1e200)


def test_a_path_that_does_not_move_and_families_of_another_robot_are_refused(m16ib, m16ib_path):
    from pydrake.trajectories import PiecewisePolynomial

    q0 = np.array([-0.6, 0.1, -0.2, 0.3, -0.7, 0.2])
    still = JointPath(PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.vstack([q0, q0]).T))
    with pytest.raises(ValueError, match="the path does not move"):
        plan(m16ib, still, num_points=150)
    two = Robot.from_urdf(one_joint_urdf())  # one joint, not the m16ib's six
    with pytest.raises(ValueError, match="was built for the joints"):
        plan(m16ib, m16ib_path, num_points=150, constraints=[TorqueLimits(two)])


def test_position_limits_are_checked_between_grid_points(m16ib):
    # joint_2's spline through 2.0, 2.787, 1.0 (limit 2.7925) overshoots between its waypoints:
    # at N = 20 every grid point is inside, the path between them is not.
    Q = np.array([[-0.6, 2.0, -0.2, 0.3, -0.7, 0.2], [0.0, 2.787, -0.5, 0.6, -0.2, -0.3],
                  [0.5, 1.0, -0.1, 0.1, 0.4, 0.1]])
    path = JointPath.from_waypoints(Q, s=[0.0, 0.36, 1.0])
    s = np.linspace(0, 1, 20)
    assert np.all(path.evaluate(s).h[:, 1] <= m16ib.position_upper[1])
    assert path.evaluate(np.linspace(0, 1, 20001)).h[:, 1].max() > m16ib.position_upper[1]
    with pytest.raises(ValueError, match="position limits of joint 'joint_2'"):
        plan(m16ib, path, num_points=20)


def test_knot_rows_that_other_rows_imply_are_left_out_without_changing_the_plan(m16ib,
                                                                                monkeypatch):
    # The pooled reduction drops the knot rows' sides that the other rows of their knot imply
    # (B and C there bounded through (8)); the optimum is the same as with every knot row.
    from drake_topt.constraints import acceleration, torque

    path = _default_path(m16ib)
    kw = dict(num_points=600, acceleration_limits=np.full(6, 40.0))
    reduced = plan(m16ib, path, **kw)

    real = torque.add_pointwise_family_rows
    monkeypatch.setattr(torque, "add_pointwise_family_rows",
                        lambda *a: real(*a[:8], None))
    monkeypatch.setattr(acceleration, "add_pointwise_family_rows",
                        lambda *a: real(*a[:8], None))
    complete = plan(m16ib, path, **kw)
    knots = path.breaks().size
    assert complete.solver.complete_rows - reduced.solver.complete_rows > knots
    assert reduced.traversal_time == pytest.approx(complete.traversal_time, rel=1e-6)
    assert reduced.verification.passed and complete.verification.passed


def test_a_reversal_on_a_grid_point_holds_the_torque_on_both_sides():
    # A shape-preserving spline has slope exactly 0 at its peak waypoint, which is a grid point:
    # there the grid row had no Coulomb term and no sample saw either side of the jump (the
    # returned plan was 15 % over its torque limit just after the peak, reported 1.0005).
    from pydrake.trajectories import PiecewisePolynomial

    robot = Robot.from_urdf(one_joint_urdf())
    pp = PiecewisePolynomial.CubicShapePreserving([0.0, 0.7, 1.0], np.array([[0.0, 1.0, -1.0]]),
                                                  zero_end_point_derivatives=False)
    path = JointPath(pp)
    result = plan(robot, path, num_points=200)
    t_peak = _times_at(result, path, [0.7])[0]
    t = np.array([t_peak - 1e-9, t_peak + 1e-9])
    traj = result.trajectory
    q = np.asarray(traj.vector_values(t)).T
    v = np.asarray(traj.MakeDerivative(1).vector_values(t)).T
    vdot = np.asarray(traj.MakeDerivative(2).vector_values(t)).T
    # rising to the peak, then falling: Coulomb friction +Fc just before it, -Fc just after
    tau = inverse_dynamics(robot, q, v, vdot, friction=True,
                           coulomb_sign=np.array([[1.0], [-1.0]]))
    assert np.abs(tau).max() / robot.torque_upper[0] <= 1.0 + result.verification.tolerance
    motion = sample_motion(robot, traj, result.time_scaling, path, result.t)
    near = np.abs(motion.t - t_peak) < 1e-5 * result.traversal_time
    assert {1.0, -1.0} <= set(motion.coulomb_sign[near, 0].tolist())


def test_the_knot_reduction_does_not_depend_on_the_order_of_the_families(m16ib):
    # With acceleration limits given as a keyword and the torque family passed in, acceleration
    # comes first; its knot rows have no C term, and the pooled box for C must be the torque rows'.
    path = _default_path(m16ib)
    kw = dict(num_points=10, repair=False, acceleration_limits=np.full(6, 40.0))
    with warnings.catch_warnings():  # the single solve at N = 10 fails its dense check
        warnings.simplefilter("ignore", PlanVerificationWarning)
        torque_first = plan(m16ib, path, **kw)
        acceleration_first = plan(m16ib, path, constraints=[TorqueLimits(m16ib)], **kw)
    assert acceleration_first.solver.num_constraint_rows == torque_first.solver.num_constraint_rows
    # the same rows in another order: the same optimum, to the solver's duality gap tolerance
    from drake_topt.solve import CLARABEL_FAST
    assert acceleration_first.traversal_time == pytest.approx(
        torque_first.traversal_time, rel=CLARABEL_FAST["tol_gap_rel"])


# ---------------------------------------------------------------------------- public names
def test_torque_midpoints_is_the_deprecated_name_of_midpoint_rows(one_joint):
    from drake_topt._deprecation import DrakeToptDeprecationWarning
    from drake_topt.options import PlanOptions

    robot, path, _ = one_joint
    kw = dict(num_points=40)
    match = (r"torque_midpoints is deprecated; use midpoint_rows .* removed from drake_topt on "
             r"or after 2027-06-01\.")
    with pytest.warns(DeprecationWarning, match=match) as record:
        old = plan(robot, path, torque_midpoints=False, **kw)
    ours = [w for w in record if issubclass(w.category, DrakeToptDeprecationWarning)]
    assert len(ours) == 1 and ours[0].filename == __file__  # it points at the caller's line
    with warnings.catch_warnings():
        warnings.simplefilter("error", DrakeToptDeprecationWarning)  # the new name is quiet
        new = plan(robot, path, midpoint_rows=False, **kw)
        assert PlanOptions().replace(midpoint_rows=False) == PlanOptions(midpoint_rows=False)
    assert old.options["midpoint_rows"] is False and old.options == new.options
    assert old.traversal_time == new.traversal_time
    with pytest.raises(ValueError, match="not both"):
        plan(robot, path, torque_midpoints=True, midpoint_rows=True, **kw)

    with pytest.warns(DeprecationWarning, match=match) as record:
        options = PlanOptions().replace(torque_midpoints=False, num_points=50)
    assert options == PlanOptions(midpoint_rows=False, num_points=50)
    assert [w.filename for w in record if w.category is DrakeToptDeprecationWarning] == [__file__]
    with pytest.raises(ValueError, match="not both"):
        PlanOptions().replace(torque_midpoints=False, midpoint_rows=False)


def test_dead_names_are_gone():
    from drake_topt import planner
    from drake_topt.systems.coulomb_friction import CoulombFriction

    assert not hasattr(planner, "OBJECTIVES") and "OBJECTIVES" not in planner.__all__
    assert not hasattr(Robot, "can_make_plant")
    assert not hasattr(CoulombFriction, "friction_torque")


_IMPORT_PROBE = r"""
import builtins, io, json, pathlib

opened = []
_open = builtins.open


def spy(file, *args, **kwargs):
    opened.append(str(file))
    return _open(file, *args, **kwargs)


builtins.open = io.open = spy
for name in ("open", "read_text", "read_bytes"):
    def wrap(original):
        def method(self, *args, **kwargs):
            opened.append(str(self))
            return original(self, *args, **kwargs)
        return method
    setattr(pathlib.Path, name, wrap(getattr(pathlib.Path, name)))

import drake_topt
import drake_topt.planner
package = str(pathlib.Path(drake_topt.__file__).parent)
at_import = list(opened)
cached_before = "PAPER_SMOOTH" in vars(drake_topt.planner)
from drake_topt.planner import PAPER_SMOOTH
first = opened[len(at_import):]
again = drake_topt.planner.PAPER_SMOOTH
print(json.dumps({"package": package, "at_import": at_import, "first": first,
                  "later": opened[len(at_import) + len(first):], "cached_before": cached_before,
                  "same": again is PAPER_SMOOTH, "cached": "PAPER_SMOOTH" in vars(drake_topt.planner),
                  "jerk_weight": PAPER_SMOOTH["jerk_weight"]}))
"""


def test_importing_the_package_reads_no_files_and_paper_smooth_is_read_once():
    """``import drake_topt`` opens no model or data file (no .yaml, .urdf, nothing of the
    package or its bundled models); ``PAPER_SMOOTH`` reads ``planning.yaml`` on first access
    (PEP 562) and is kept."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from drake_topt.robot import bundled_model_path

    out = subprocess.run([sys.executable, "-c", _IMPORT_PROBE], capture_output=True, text=True,
                         check=True, timeout=300)
    probe = json.loads(out.stdout.strip().splitlines()[-1])
    models = str(Path(bundled_model_path("m16ib")).resolve().parent.parent)
    data_files = (".yaml", ".yml", ".urdf", ".sdf", ".xacro", ".xml", ".csv", ".npz")
    read = [f for f in probe["at_import"] if f.endswith(data_files)
            or str(Path(f).resolve()).startswith((probe["package"], models))]
    assert read == []
    assert not probe["cached_before"] and probe["cached"] and probe["same"]
    assert [Path(f).name for f in probe["first"]] == ["planning.yaml"] and probe["later"] == []
    assert probe["jerk_weight"] == 0.02
