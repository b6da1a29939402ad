"""``PlanResult.torque`` is the torque of the complete model (1) of ``PlanResult.trajectory``
(issue 23, part 2), on both sides of every Coulomb reversal and of every break where q'' jumps.

The reference torque is computed here without drake_topt's dynamics: a ``MultibodyPlant`` parsed
in this file from the robot's URDF, Drake's M(q), C(q, v) v and g(q) per sample, plus the
friction Dv q' + Fc sgn(q') with the robot's ``viscous`` and ``coulomb`` (the URDF's ``<dynamics
damping friction>``: Drake keeps the damping as a joint force element, which ``CalcBiasTerm``
leaves out, so it is added once here), evaluated on the trajectory's own q, q', q''.
"""

import dataclasses
import warnings

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.trajectories import PiecewisePolynomial

from drake_topt import CartesianPath, JointPath, PowerRamp, Robot, plan
from random_problems import random_problem
from drake_topt.robot import bundled_model_path
from drake_topt.simulation.reference import (DeflectionCompensation, deflection_torque,
                                             extend_with_hold)
from drake_topt.torque_trajectory import torque_trajectory
from drake_topt.verification import PlanVerificationWarning

#: Uniform samples of each plan, and the accuracy asked of tau(t) (fraction of the limit).
SAMPLES = 20_000
TOLERANCE = 1e-6
#: Samples this close to a reversal (s) are left out: which side they fall on is rounding.
NEAR_REVERSAL = 1e-9


class IndependentModel:
    """M(q) q'' + C(q, q') q' - g(q) + Dv q' + Fc sign, N m, link side, in the robot's joint
    order, from a plant of the robot's URDF file parsed here."""

    def __init__(self, name, robot):
        self.plant = MultibodyPlant(0.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            Parser(self.plant).AddModels(str(bundled_model_path(name)))
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        self.index = np.array([self.plant.GetJointByName(j).velocity_start()
                               for j in robot.joint_names])
        self.damping = np.array([self.plant.GetJointByName(j).default_damping()
                                 for j in robot.joint_names])
        self.viscous, self.coulomb = robot.viscous, robot.coulomb

    def _set(self, q, v):
        n = self.plant.num_velocities()
        qp, vp = np.zeros(n), np.zeros(n)
        qp[self.index], vp[self.index] = q, v
        self.plant.SetPositions(self.context, qp)
        self.plant.SetVelocities(self.context, vp)

    def bias(self, q, v):
        self._set(q, v)
        return self.plant.CalcBiasTerm(self.context)[self.index]

    def torque(self, q, v, vdot, sign=None):
        """(K, n) torques for (K, n) states; ``sign`` the Coulomb sign (default sgn(v))."""
        sign = np.sign(v) if sign is None else sign
        out = np.empty_like(q)
        for k in range(q.shape[0]):
            self._set(q[k], v[k])
            M = self.plant.CalcMassMatrix(self.context)[np.ix_(self.index, self.index)]
            Cv = self.plant.CalcBiasTerm(self.context)[self.index]
            g = self.plant.CalcGravityGeneralizedForces(self.context)[self.index]
            out[k] = M @ vdot[k] + Cv - g
        return out + self.viscous * v + self.coulomb * sign


def _scale(robot):
    return np.maximum(np.abs(robot.torque_lower), np.abs(robot.torque_upper))


def _values(traj, t):
    return np.asarray(traj.vector_values(t)).T


def _state(result, t):
    traj = result.trajectory
    return (_values(traj, t), _values(traj.MakeDerivative(1), t),
            _values(traj.MakeDerivative(2), t))


def _reversals(result, t, v):
    """(times, joints, sign before) of the sign changes of q' between the samples ``t``, located
    on the trajectory's own q' by bisection to the rounding of t (not those into a sample at
    rest, where q' is zero up to rounding)."""
    d = result.trajectory.MakeDerivative(1)
    moving = ~_at_rest(v)
    k, joint = np.nonzero((np.sign(v[:-1]) * np.sign(v[1:]) < 0)
                          & (moving[:-1] & moving[1:])[:, None])
    before = np.sign(v[k, joint])
    lo, hi = t[k], t[k + 1]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        same = np.sign(np.asarray(d.vector_values(mid))[joint, np.arange(k.size)]) == before
        lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
    return 0.5 * (lo + hi), joint, before


def _at_rest(v):
    return np.all(np.abs(v) <= 1e-12 * np.abs(v).max(), axis=1)


def _dense_error(model, robot, result, torque=None):
    """Max over :data:`SAMPLES` uniform samples and the joints of |tau(t) - tau_ref(t)| / limit,
    leaving out the samples within :data:`NEAR_REVERSAL` of a reversal and those at rest; and
    the number of reversals."""
    t = np.linspace(0.0, result.traversal_time, SAMPLES)
    q, v, vdot = _state(result, t)
    reference = model.torque(q, v, vdot)
    times, _, _ = _reversals(result, t, v)
    keep = ~_at_rest(v)
    if times.size:
        keep &= np.min(np.abs(t[:, None] - times[None, :]), axis=1) > NEAR_REVERSAL
    tau = _values(result.torque if torque is None else torque, t)
    return float(np.max(np.abs(tau - reference)[keep] / _scale(robot))), times.size


# ------------------------------------------------------------------------------- the plans
@pytest.fixture(scope="module")
def robots(m16ib):
    return {"m16ib": m16ib, "puma560": Robot.bundled("puma560")}


@pytest.fixture(scope="module")
def models(robots):
    return {name: IndependentModel(name, robot) for name, robot in robots.items()}


@pytest.fixture(scope="module")
def plans(robots):
    """The plan of a case, made once: ``(robot name, "default")`` (its default Cartesian path,
    N = 1200) or ``(robot name, seed)`` (a random problem); ``(path, result)``."""
    made = {}

    def get(case):
        if case not in made:
            name, which = case
            robot = robots[name]
            if which == "default":
                cartesian, q_seed = CartesianPath.default_for(name)
                path, kw = cartesian.to_joint_path(robot, q_seed=q_seed)[0], {"num_points": 1200}
            else:
                problem = random_problem(robot, which, max_points=4000, min_points=100)
                path, kw = problem.path, problem.keywords
            with warnings.catch_warnings():
                warnings.simplefilter("error", PlanVerificationWarning)
                made[case] = (path, plan(robot, path, **kw))
        return made[case]

    return get


DEFAULTS = [("m16ib", "default"), ("puma560", "default")]
# Random problems with reversals: acceleration limits and jerk, a Cartesian speed limit and
# boundary speeds, a moving end, a coarse grid (N = 101) whose slow end segments need a split.
RANDOM = [("m16ib", 9), ("m16ib", 0), ("puma560", 4), ("puma560", 6)]


# ------------------------------------------------------------------------------- the tests
def test_the_reference_adds_the_damping_once(robots, models):
    # Drake carries <dynamics damping> as joint damping, outside the bias term C(q, v) v (which
    # is quadratic in v); the robot's viscous friction is that damping.
    for name, robot in robots.items():
        model = models[name]
        np.testing.assert_allclose(robot.viscous, model.damping, rtol=1e-12)
        rng = np.random.default_rng(3)
        q, v = rng.uniform(-1, 1, robot.num_joints), rng.uniform(-1, 1, robot.num_joints)
        np.testing.assert_allclose(model.bias(q, 2 * v), 4 * model.bias(q, v), rtol=1e-9,
                                   atol=1e-9)


@pytest.mark.parametrize("case", DEFAULTS + RANDOM, ids=lambda c: f"{c[0]}-{c[1]}")
def test_torque_is_the_full_model_torque_of_the_trajectory(robots, models, plans, case):
    name = case[0]
    robot, model = robots[name], models[name]
    path, result = plans(case)
    error, reversals = _dense_error(model, robot, result)
    assert reversals > 0
    assert error < TOLERANCE, (case, error)
    # at the path ends (at rest: the one-sided Coulomb term Fc sgn h'(s))
    ends = np.array([0.0, result.traversal_time])
    q, v, vdot = _state(result, ends)
    sign = np.sign(path.evaluate(np.array([0.0, 1.0])).dh)
    reference = model.torque(q, v, vdot, sign)
    assert np.max(np.abs(_values(result.torque, ends) - reference) / _scale(robot)) < TOLERANCE
    # the motor side is the link side through the gears
    t = np.linspace(0.0, result.traversal_time, 997)
    np.testing.assert_allclose(_values(result.motor_torque, t),
                               _values(result.torque, t) / robot.gear_ratio, rtol=1e-12,
                               atol=1e-12)


@pytest.mark.parametrize("case", DEFAULTS, ids=lambda c: c[0])
def test_the_first_order_hold_through_the_grid_torques_fails_the_same_check(robots, models,
                                                                            plans, case):
    # What result.torque was before: the check above would have caught it.
    robot, model = robots[case[0]], models[case[0]]
    _, result = plans(case)
    old = PiecewisePolynomial.FirstOrderHold(result.t, result.tau.T)
    error, _ = _dense_error(model, robot, result, torque=old)
    assert error > 1e-2


@pytest.mark.parametrize("case", DEFAULTS + RANDOM[:1], ids=lambda c: f"{c[0]}-{c[1]}")
def test_the_torque_jumps_by_twice_the_coulomb_friction_at_a_reversal(robots, models, plans,
                                                                       case):
    robot, model = robots[case[0]], models[case[0]]
    _, result = plans(case)
    t = np.linspace(0.0, result.traversal_time, SAMPLES)
    times, joint, before = _reversals(result, t, _state(result, t)[1])
    assert times.size > 0
    side = 2 * NEAR_REVERSAL
    left, right = times - side, times + side
    tau_left, tau_right = _values(result.torque, left), _values(result.torque, right)
    ref_left, ref_right = (model.torque(*_state(result, x)) for x in (left, right))
    scale = _scale(robot)
    # each side is its own side's torque ...
    assert np.max(np.abs(tau_left - ref_left) / scale) < TOLERANCE
    assert np.max(np.abs(tau_right - ref_right) / scale) < TOLERANCE
    # ... so the reversing joint's torque jumps by -2 Fc sgn(q' before), up to the change of the
    # continuous part over the 4e-9 s (the reference's own), and the other joints do not jump
    rows = np.arange(times.size)
    jump = (tau_right - tau_left)[rows, joint]
    continuous = (ref_right - ref_left)[rows, joint] + 2 * robot.coulomb[joint] * before
    np.testing.assert_allclose(jump, -2 * robot.coulomb[joint] * before + continuous,
                               rtol=0, atol=2 * TOLERANCE * scale.max())
    assert np.all(np.abs(continuous) < 1e-3 * robot.coulomb[joint])
    others = np.ones_like(tau_left, bool)
    others[rows, joint] = False
    assert np.max(np.abs(tau_right - tau_left)[others]) < 1e-2 * robot.coulomb.min()


def test_a_break_where_the_acceleration_jumps_keeps_both_sides(robots, models):
    # A C1 path (cubic Hermite: h'' jumps at the middle waypoint): two grid points share its
    # time, s'' and q'' jump there, and so does the torque.
    robot, model = robots["m16ib"], models["m16ib"]
    Q = np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2],
                  [0.1, 0.35, 0.0, 0.1, -0.9, 0.7],
                  [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]]).T
    slopes = np.array([[1.5, 0.5, 0.4, -0.6, -0.4, 1.0],
                       [1.2, 0.1, 0.0, -0.9, 0.2, 0.3],
                       [0.3, -0.4, -0.3, -0.5, 0.8, -0.2]]).T
    path = JointPath(PiecewisePolynomial.CubicHermite([0.0, 0.5, 1.0], Q, slopes))
    assert path.curvature_breaks().size == 1
    result = plan(robot, path, num_points=300)
    t_break = result.t[np.flatnonzero(np.diff(result.t) == 0)]
    assert t_break.size == 1
    error, _ = _dense_error(model, robot, result)
    assert error < TOLERANCE
    x = np.concatenate([t_break - 1e-9, t_break + 1e-9])
    tau, reference = _values(result.torque, x), model.torque(*_state(result, x))
    assert np.max(np.abs(tau - reference) / _scale(robot)) < TOLERANCE
    assert np.max(np.abs(tau[1] - tau[0]) / _scale(robot)) > 1e-3  # it does jump


def test_zero_end_slopes_give_no_spurious_breaks_at_the_rest_ends(robots, models):
    # h'(0) = h'(1) = 0: near the ends h' and u(t) are flat and their rounding (1e-16) must not
    # make reversals (they once split the last piece to zero length).
    robot, model = robots["m16ib"], models["m16ib"]
    Q = np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2],
                  [0.3, 0.2, -0.3, 0.2, -0.6, 1.0],
                  [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]])
    path = JointPath.from_waypoints(Q, end_slopes="zero")
    result = plan(robot, path, num_points=200)
    fit = torque_trajectory(robot, path, result.time_scaling, result.t)
    assert fit.rounds == 1 and fit.max_error < TOLERANCE / 4
    assert np.min(np.diff(fit.breaks)) > 1e-6 * result.traversal_time
    error, _ = _dense_error(model, robot, result)
    assert error < TOLERANCE
    # at the rest ends the Coulomb term is the one-sided limit (sgn h' just inside)
    ends = np.array([0.0, result.traversal_time])
    inside = np.sign(path.evaluate(np.array([1e-6, 1.0 - 1e-6])).dh)
    reference = model.torque(*_state(result, ends), inside)
    assert np.max(np.abs(_values(result.torque, ends) - reference) / _scale(robot)) < TOLERANCE


def test_a_time_scaling_that_ends_beyond_the_path_by_rounding_ends_there(robots, models):
    # This plan's u(t) ends 2e-16 beyond the path (u is flat at a rest end, so the time of s = 1
    # moved 9e-13 s inside, where the sign of h' is rounding, and the last piece was split to zero
    # length): the path's ends are the motion's ends.
    robot = robots["puma560"]
    path = JointPath.from_waypoints([[0.0, 0.3, -2.8, 0.1, -0.8, 0.0],
                                     [0.4, 0.5, -2.9, 0.3, -0.9, 0.4],
                                     [0.8, 0.4, -2.7, 0.5, -0.7, 0.6]], end_slopes="zero")
    result = plan(robot, path, num_points=80, alpha=0.02, s_ddot_regularization=2e-4,
                  verify_samples=3, verify_tolerance=2e-3,
                  torque_lower=[-90.0, -150.0, -80.0, -20.0, -18.0, -20.0],
                  torque_upper=[95.0, 160.0, 85.0, 21.0, 19.0, 21.0],
                  velocity_limits=[3.0, 3.0, 3.0, 5.0, 5.0, 5.0],
                  acceleration_limits=[30.0, 30.0, 30.0, 15.0, 15.0, 15.0],
                  acceleration_ramp=PowerRamp(0.05, 0.95, 0.5), jerk_weight=0.01,
                  cartesian_speed_limit=1.5, motor_torque_limits=[1.2, 1.2, 1.2, 0.6, 0.6, 0.6])
    fit = torque_trajectory(robot, path, result.time_scaling, result.t)
    assert fit.rounds == 1 and fit.max_error < TOLERANCE / 4
    assert np.min(np.diff(fit.breaks)) > 1e-6 * result.traversal_time
    error, _ = _dense_error(models["puma560"], robot, result)
    assert error < TOLERANCE


def test_the_function_on_its_own(robots, models, plans):
    # Any degree, a given scale, and the record: every grid time and reversal is a break.
    robot = robots["m16ib"]
    path, result = plans(("m16ib", "default"))
    scale = 0.5 * _scale(robot)
    fit = torque_trajectory(robot, path, result.time_scaling, result.t, scale=scale, degree=5)
    assert fit.max_error < TOLERANCE / 4 and fit.rounds == 1
    assert np.all(np.isin(result.t, fit.breaks))
    nearest = np.min(np.abs(fit.reversals[:, None] - fit.breaks[None, :]), axis=1)
    assert fit.reversals.size and np.all(nearest <= 1e-12 * result.traversal_time)
    error, _ = _dense_error(models["m16ib"], robot, result, torque=fit.torque)
    assert error < TOLERANCE
    direct = dataclasses.replace(robot, gear_ratio=np.ones(robot.num_joints))  # no gear data
    assert torque_trajectory(direct, path, result.time_scaling, result.t).motor_torque is None


def test_the_full_deflection_compensation_keeps_the_jumps(robots, plans):
    # deflection_torque(FULL) samples the planned torque's breaks inside the hold-extended
    # trajectory too, and just before them, so a reversal's jump stays a jump.
    robot = robots["m16ib"]
    _, result = plans(("m16ib", "default"))
    trajectory, torque = extend_with_hold(robot, result.trajectory, result.torque, 0.1)
    compensated = deflection_torque(robot, trajectory, torque, DeflectionCompensation.FULL,
                                    np.asarray(robot.rotor_inertia), dt=1e-3)
    t = np.linspace(0.0, result.traversal_time, SAMPLES)
    times, joint, before = _reversals(result, t, _state(result, t)[1])
    rows = np.arange(times.size)
    side = 2e-9 * result.traversal_time
    jump = (_values(compensated, times + side) - _values(compensated, times - side))[rows, joint]
    np.testing.assert_allclose(jump, -2 * robot.coulomb[joint] * before, rtol=1e-3)
