"""Guaranteed plans (issue 9): every returned plan holds its limits under the complete model, or
``plan()`` says why not.

The randomized suite draws seeded problems as a new user would write them
(``tests/random_problems.py``) on both bundled arms; every case must end verified or with an
``InfeasiblePathError`` that names where and why. The torque of every returned plan is recomputed
here independently of the package: a plant parsed separately from the URDF file, Drake's mass
matrix, bias and gravity terms, and friction read from the URDF's ``<dynamics>`` in this file.
"""

import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from drake_topt import (InfeasiblePathError, JointPath, PlanOptions, PlanVerificationError,
                        Robot, plan)
from random_problems import random_problem
from drake_topt.repair import RelaxationTangent, gap_points, refine_grid
from drake_topt.robot import bundled_model_path
from drake_topt.verification import PlanVerificationWarning


# ------------------------------------------------------------------------ independent torque
class IndependentModel:
    """Model (1) from the URDF file, computed without drake_topt: tau = M(q) q'' + C(q, q') q'
    - g(q) + D q' + Fc sgn(q'), link side (M with the reflected rotor inertia Drake parses)."""

    def __init__(self, urdf_path):
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant

        self.plant = MultibodyPlant(0.0)
        Parser(self.plant).AddModels(str(urdf_path))
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        nv = self.plant.num_velocities()
        self.damping, self.coulomb = np.zeros(nv), np.zeros(nv)
        self.index = {}
        for joint in ET.parse(urdf_path).getroot().findall("joint"):
            if joint.get("type") not in ("revolute", "continuous", "prismatic"):
                continue
            k = self.plant.GetJointByName(joint.get("name")).velocity_start()
            self.index[joint.get("name")] = k
            dyn = joint.find("dynamics")
            if dyn is not None:
                self.damping[k] = float(dyn.get("damping", 0.0))
                self.coulomb[k] = float(dyn.get("friction", 0.0))

    def torque(self, q, v, vdot, sign):
        """(K, n) torques in the plant's velocity order for (K, n) states."""
        out = np.empty_like(q)
        for i in range(q.shape[0]):
            self.plant.SetPositions(self.context, q[i])
            self.plant.SetVelocities(self.context, v[i])
            M = self.plant.CalcMassMatrix(self.context)
            Cv = self.plant.CalcBiasTerm(self.context)
            g = self.plant.CalcGravityGeneralizedForces(self.context)
            out[i] = M @ vdot[i] + Cv - g + self.damping * v[i] + self.coulomb * sign[i]
        return out


_MODELS = {}


def independent_model(name):
    if name not in _MODELS:
        _MODELS[name] = IndependentModel(bundled_model_path(name))
    return _MODELS[name]


def independent_torque_ratio(robot, path, result, lower, upper, fractions):
    """Max over the samples at ``fractions`` of every grid segment (in time) and over the joints of
    |tau - centre| / half-width of the band, with tau from :class:`IndependentModel`."""
    model = independent_model(robot.name)
    t = (result.t[:-1, None] + np.diff(result.t)[:, None] * np.asarray(fractions)[None]).ravel()
    t = np.append(t, result.t[-1])
    values = lambda traj: np.asarray(traj.vector_values(t)).T  # noqa: E731
    q, v = values(result.trajectory), values(result.trajectory.MakeDerivative(1))
    vdot = values(result.trajectory.MakeDerivative(2))
    # Direction of motion: sgn(q') = sgn(h'(u)) along the path (also at the resting ends).
    u = values(result.time_scaling)[:, 0]
    dh = np.array([path.trajectory.EvalDerivative(x, 1)[:, 0] for x in u])
    # robot.joint_names order -> the independent plant's velocity order
    order = np.array([model.index[name] for name in robot.joint_names])
    to_plant = lambda x: x[:, np.argsort(order)]  # noqa: E731
    tau = model.torque(to_plant(q), to_plant(v), to_plant(vdot), to_plant(np.sign(dh)))
    tau = tau[:, order]  # back to the robot's order (the limits' order)
    centre, half = 0.5 * (upper + lower), 0.5 * (upper - lower)
    return float(np.max(np.abs(tau - centre) / half))


# ------------------------------------------------------------------------ the randomized suite
CASES = [("m16ib", seed) for seed in range(15)] + [("puma560", seed) for seed in range(100, 115)]


@pytest.fixture(scope="module")
def robots():
    return {name: Robot.bundled(name) for name in ("m16ib", "puma560")}


@pytest.mark.parametrize("name,seed", CASES)
def test_random_problem_ends_verified_or_justified(robots, name, seed):
    robot = robots[name]
    problem = random_problem(robot, seed, max_points=400, min_points=100, max_waypoints=6)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlanVerificationWarning)  # a returned plan never warns
        try:
            result = plan(robot, problem.path, **problem.keywords)
        except InfeasiblePathError as e:
            # Justified: it names where and which family, or the solver certified the relaxed
            # SOCP infeasible (its feasible set contains every motion on the grid, so then no
            # motion exists); a boundary speed named as the cause comes with a lower speed at
            # which the same problem plans.
            assert (e.constraint is not None and e.s is not None) or "PrimalInfeasible" in str(e)
            if e.boundary is not None:
                kw = dict(problem.keywords, **{e.boundary: e.feasible_speed})
                assert plan(robot, problem.path, **kw).verification.passed
            return
    v = result.verification
    assert v.passed and all(ch.max_ratio <= 1.0 + v.tolerance for ch in v.checks.values()), v
    lower, upper = problem.keywords["torque_lower"], problem.keywords["torque_upper"]
    # At the verification's own sample times the contract's tolerance holds exactly ...
    at_samples = independent_torque_ratio(robot, problem.path, result, lower, upper,
                                          np.arange(4) / 4)
    assert at_samples <= 1.0 + v.tolerance, (problem.describe(), at_samples)
    # ... and between them no spike hides (a looser bound: the contract is about the samples).
    between = independent_torque_ratio(robot, problem.path, result, lower, upper,
                                       (np.arange(4) + 0.5) / 4)
    assert between <= 1.0 + 3 * v.tolerance, (problem.describe(), between)
    assert result.repair.passed and result.repair.first_passed == (result.repair.rounds == 0)


# ------------------------------------------------------------------------ the contract
def test_repair_false_is_the_single_solve_with_the_warning(m16ib, m16ib_path):
    with pytest.warns(PlanVerificationWarning):
        single = plan(m16ib, m16ib_path, num_points=12, repair=False, inner_rows=2)
    assert not single.verification.passed
    assert single.repair.rounds == 0 and not single.repair.enabled
    assert single.num_points == 12


def test_a_plan_the_repair_cannot_fix_raises_with_the_best_result(m16ib, m16ib_path):
    # No repair rounds allowed: the coarse grid's excess between grid points stays.
    with pytest.raises(PlanVerificationError) as info:
        plan(m16ib, m16ib_path, num_points=12,
             options=PlanOptions(max_repair_rounds=0, inner_rows=2))
    err = info.value
    assert isinstance(err, ValueError)
    best = err.result
    worst = best.verification.worst
    assert not best.verification.passed
    assert err.constraint == worst.name and err.joint == worst.joint
    assert err.s == pytest.approx(worst.s) and err.excess == pytest.approx(worst.max_ratio - 1)
    assert worst.name in str(err) and worst.joint in str(err) and "%" in str(err)


def test_repair_record_in_result_json(m16ib, m16ib_path, tmp_path):
    result = plan(m16ib, m16ib_path, num_points=12,
                  options=PlanOptions(local_repair="refine", inner_rows=2))
    import json

    data = json.loads(result.write_json(tmp_path / "r.json").read_text())["repair"]
    assert data["passed"] and not data["first_passed"]
    assert data["refinement_rounds"] == result.repair.refinement_rounds >= 1
    assert data["points_added"] == result.num_points - 12
    assert len(data["history"]) == 1 + result.repair.rounds
    assert data["history"][0]["kind"] == "first" and not data["history"][0]["passed"]
    assert data["history"][-1]["passed"]
    assert "refinement_time_s" in data and "final_gap" in data


def test_repair_options_are_validated():
    for field, bad in (("relaxation_gap_tolerance", 0.0), ("repair_improvement", -1.0),
                       ("max_repair_rounds", -1), ("repair", "yes")):
        with pytest.raises(ValueError, match=field):
            PlanOptions(**{field: bad})


# ------------------------------------------------------------------------ kind 2: between points
def test_coarse_grid_is_refined_locally_until_verified(m16ib, m16ib_path):
    """N = 12 on the bundled arm (the paper's rows and the midpoints, no inner rows): the single solve exceeds the
    torque limit between grid points by several percent; the repair splits the failing segments
    (a non-uniform grid) until it holds."""
    with pytest.warns(PlanVerificationWarning):
        single = plan(m16ib, m16ib_path, num_points=12, repair=False, inner_rows=2)
    assert single.verification.worst.max_ratio > 1.01
    result = plan(m16ib, m16ib_path, options=PlanOptions(num_points=12, local_repair="refine",
                                                         inner_rows=2))
    assert result.verification.passed
    assert result.repair.refinement_rounds >= 1 and result.repair.points_added > 0
    ds = np.diff(result.s)
    assert ds.max() > 1.5 * ds.min()  # refined locally, not everywhere
    assert result.s[0] == 0.0 and result.s[-1] == 1.0 and np.all(ds > 0)
    # Each refinement splits segments of the previous grid: the first grid is kept.
    assert np.all(np.isin(np.linspace(0, 1, 12), result.s))
    ratio = independent_torque_ratio(m16ib, m16ib_path, result, m16ib.torque_lower,
                                     m16ib.torque_upper, np.arange(4) / 4)
    assert ratio <= 1.0 + result.verification.tolerance


def test_local_tightening_repairs_on_the_same_grid(m16ib, m16ib_path):
    """local_repair="tighten" (the default): the failing bands are narrowed by the measured
    excess where the dense check fails, the grid stays as it is (the paper's rows: with the
    inner rows of a coarse grid the first solve passes)."""
    result = plan(m16ib, m16ib_path, num_points=40, inner_rows=2)
    assert result.verification.passed
    assert result.repair.tightening_rounds >= 1 and result.repair.refinement_rounds == 0
    assert result.num_points == 40 and result.repair.points_added == 0
    with pytest.raises(ValueError, match="local_repair"):
        PlanOptions(local_repair="both")


def test_non_uniform_grid_agrees_with_the_uniform_one(m16ib, m16ib_path):
    """The planner assumes nothing uniform: a grid refined everywhere by splitting gives the same
    traversal time as the uniform grid of the same size (within the discretization error)."""
    uniform = plan(m16ib, m16ib_path, num_points=401)
    coarse = plan(m16ib, m16ib_path, num_points=201)
    # halving every segment of the 201-grid is the 401-grid
    assert np.allclose(refine_grid(np.linspace(0, 1, 201), np.ones(200, bool)),
                       np.linspace(0, 1, 401))
    assert coarse.traversal_time == pytest.approx(uniform.traversal_time, rel=5e-3)


# ------------------------------------------------------------------------ kind 1: relaxation
def test_gap_points_and_the_tangent_bound():
    b = np.array([0.0, 0.04, 0.04, 0.09, 0.09, 0.0])
    c = np.array([0.0, 0.2, 0.1, 0.3, 0.3, 0.0])
    pts = gap_points(b, c, 1e-6, fixed=np.array([1, 0, 0, 0, 0, 1], bool), spread=1)
    assert pts.tolist() == [False, True, True, True, False, False]
    tangent = RelaxationTangent(np.linspace(0, 1, 6), np.zeros(6), b, pts)
    # the tangent of sqrt at b0 lies above sqrt everywhere
    b0 = 0.04
    x = np.linspace(0.0, 1.0, 101)
    assert np.all(np.sqrt(b0) + (x - b0) / (2 * np.sqrt(b0)) >= np.sqrt(x) - 1e-15)
    moved = tangent.on_grid(refine_grid(tangent.s, np.ones(5, bool)))
    assert moved.points.sum() > pts.sum() and moved.b0[1] == pytest.approx(0.02)


def test_relaxation_gap_is_closed_by_tangent_rounds():
    """PUMA 560 (large published viscous friction), boundary speeds (0.12, 0.14), acceleration
    limits and a jerk weight: the single solve leaves c up to 4 % below sqrt(b) where the torque
    limit is active, and the returned motion needs more torque than allowed; the convex-concave
    rounds shrink the gap until the plan verifies (one round, 6.6e-2 to 3.3e-4, since the torque
    rows at the path's knots; before them it took six rounds and a refinement). Without the row
    margin, which lets the plan verify at a larger gap (1.6e-3) and so tests less of the rounds."""
    robot = Robot.bundled("puma560")
    problem = random_problem(robot, 1051)
    problem.keywords["row_margin"] = 0.0
    with pytest.warns(PlanVerificationWarning):
        single = plan(robot, problem.path, **problem.keywords, repair=False)
    assert single.verification.relaxation_gap > 1e-2
    assert single.verification.checks["torque"].max_ratio > 1.0 + single.verification.tolerance
    result = plan(robot, problem.path, **problem.keywords)
    assert result.verification.passed
    assert result.repair.relaxation_rounds >= 1
    assert result.verification.relaxation_gap < 1e-2 * single.verification.relaxation_gap
    lower, upper = problem.keywords["torque_lower"], problem.keywords["torque_upper"]
    ratio = independent_torque_ratio(robot, problem.path, result, lower, upper, np.arange(4) / 4)
    assert ratio <= 1.0 + result.verification.tolerance


def test_viscous_relaxation_gap_is_repaired_or_the_end_speed_is_named():
    """A fast one-joint move ending at a fixed speed under strong viscous friction: at the end the
    torque limit is active on the side where a larger c makes the row harder (a3 c with a3 > 0),
    so the relaxed solve may lower c below sqrt(b). The guaranteed plan either verifies (with a
    tight relaxation) or the end speed is named with a feasible one."""
    from tests.conftest import one_joint_urdf

    robot = Robot.from_urdf(one_joint_urdf(viscous=40.0, coulomb=1.0, effort=60.0))
    path = JointPath.from_waypoints(np.array([[0.0], [1.0]]))
    for s_dot_end in (0.3, 0.6, 1.2):
        try:
            result = plan(robot, path, num_points=150, s_dot_end=s_dot_end)
        except InfeasiblePathError as e:
            assert e.boundary == "s_dot_end" and e.feasible_speed < s_dot_end
            ok = plan(robot, path, num_points=150, s_dot_end=e.feasible_speed)
            assert ok.verification.passed
            continue
        assert result.verification.passed
        assert result.verification.relaxation_gap < 1e-3 or result.repair.relaxation_rounds > 0


# ------------------------------------------------------------------------ kind 4: C1 paths
@pytest.fixture(scope="module")
def hermite_path():
    """A CubicHermite spline through five postures of the m16ib: C1, h'' jumps at s = 1/4, 1/2,
    3/4 (the slopes are finite differences, not the C2 spline's)."""
    from pydrake.trajectories import PiecewisePolynomial

    Q = np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2], [-0.2, 0.35, 0.0, 0.6, -0.9, 0.6],
                  [0.3, 0.2, -0.3, 0.2, -0.6, 1.0], [0.7, 0.45, 0.1, -0.2, -0.8, 1.2],
                  [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]])
    s = np.linspace(0.0, 1.0, 5)
    return JointPath(PiecewisePolynomial.CubicHermite(s, Q.T, np.gradient(Q, s, axis=0).T))


def test_c1_path_is_planned_with_both_sides_at_each_break(m16ib, hermite_path):
    path = hermite_path
    assert path.curvature_breaks() == pytest.approx([0.25, 0.5, 0.75])
    left, right = path.left_limits([0.5]).ddh, path.evaluate([0.5]).ddh
    assert np.abs(left - right).max() > 0.1  # h'' really jumps
    result = plan(m16ib, path, num_points=300)
    assert result.verification.passed
    k = np.flatnonzero(np.diff(result.s) == 0.0)
    assert result.s[k] == pytest.approx([0.25, 0.5, 0.75])
    assert result.b[k] == pytest.approx(result.b[k + 1])  # s' continuous
    assert np.all(np.abs(result.a[k] - result.a[k + 1]) > 1e-3)  # s'' jumps
    assert result.t[k] == pytest.approx(result.t[k + 1])  # the zero-length segment takes no time
    # The returned trajectory: q' continuous at the breaks, q'' jumps as h'' and s'' do.
    t = result.t[k[1]]
    qd = result.trajectory.MakeDerivative(1)
    qdd = result.trajectory.MakeDerivative(2)
    dt = 1e-7
    assert np.abs(qd.value(t + dt) - qd.value(t - dt)).max() < 1e-4
    assert np.abs(qdd.value(t + dt) - qdd.value(t - dt)).max() > 1e-2
    # Both sides' torques hold, computed independently of the package.
    ratio = independent_torque_ratio(m16ib, path, result, m16ib.torque_lower, m16ib.torque_upper,
                                     np.arange(4) / 4)
    assert ratio <= 1.0 + result.verification.tolerance


def test_c1_path_with_torque_rate_limits_is_refused(m16ib, hermite_path):
    with pytest.raises(ValueError, match=r"C2 path.*s = 0\.25"):
        plan(m16ib, hermite_path, num_points=100, torque_rate_limits=1e4)


# ------------------------------------------------------------------------ kind 3: b ~ 0 near a ramp
def test_no_refinement_inside_a_ramp_window_at_a_rest_end(m16ib):
    """Under the linear ramp s' decays exponentially towards a rest end; segments split there
    carried b at the solver's tolerance, and the plan failed with "the planned path speed
    vanishes inside segment [0.9987, 0.9991]" (a SolverFailedError on a feasible problem). The
    repair leaves the ramp windows' grid alone and tightens there instead. Since b next to a rest
    end follows the collocation (time_law.collocate_near_rest) the first solve of this problem
    passes the dense check (it exceeded the ramp next to the end before)."""
    problem = random_problem(m16ib, 1124)  # 3 waypoints, N = 796, LinearRamp, jerk 0.01
    assert problem.keywords["num_points"] == 796
    ramp = problem.keywords["acceleration_ramp"]
    result = plan(m16ib, problem.path, **problem.keywords)
    assert result.verification.passed and result.repair.first_passed
    uniform = np.linspace(0.0, 1.0, 796)
    added = result.s[~np.isin(result.s, uniform)]
    assert np.all((added > ramp.s_lo) & (added < ramp.s_hi))
