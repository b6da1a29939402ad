"""The fast paths of the planner give the answers of the plain ones: the row screen against the
complete program, the chunked s'' regularization against its closed form, the chain-rule dense
samples against the trajectory's own derivatives."""

import numpy as np
import pytest

from drake_topt import CartesianPath, InfeasiblePathError, JointPath, Robot, plan
from drake_topt.options import PlanOptions
from drake_topt.transcription import Grid, TranscriptionProgram
from drake_topt.verification import sample_motion

from conftest import one_joint_urdf


@pytest.fixture(scope="module")
def default_path(m16ib):
    cartesian, q_seed = CartesianPath.default_for("m16ib")
    return cartesian.to_joint_path(m16ib, q_seed=q_seed)[0]


# ---------------------------------------------------------------------------- row screening
@pytest.mark.parametrize("smooth", [False, True])
def test_screened_plan_is_the_complete_programs_optimum(m16ib, m16ib_path, smooth):
    from drake_topt.planner import PAPER_SMOOTH

    kw = PAPER_SMOOTH if smooth else {}
    full = plan(m16ib, m16ib_path, num_points=600, options=PlanOptions(row_screening=False), **kw)
    screened = plan(m16ib, m16ib_path, num_points=600, options=PlanOptions(row_screening=True),
                    **kw)
    st = screened.solver
    assert st.screening_rounds >= 1
    assert st.num_constraint_rows < 0.8 * st.complete_rows
    assert st.complete_rows == full.solver.num_constraint_rows
    assert full.solver.screening_rounds == 0
    assert screened.traversal_time == pytest.approx(full.traversal_time, rel=1e-5)
    assert screened.verification.passed == full.verification.passed
    assert screened.verification.max_torque_ratio == pytest.approx(
        full.verification.max_torque_ratio, abs=1e-4)


def test_a_poor_prediction_is_repaired_by_putting_violated_rows_back(m16ib, default_path,
                                                                       monkeypatch):
    # With a negative margin every binding row is left out of the first solve; the check on
    # the solution must find the violated ones (however little they are violated: the margin
    # does not apply to them) and the rounds must reach the same optimum.
    import drake_topt.transcription.screening as screening

    full = plan(m16ib, default_path, num_points=800, options=PlanOptions(row_screening=False))
    monkeypatch.setattr(screening, "PREDICTION_MARGIN", -1.0)  # keep nothing predicted
    screened = plan(m16ib, default_path, num_points=800, options=PlanOptions(row_screening=True))
    assert screened.solver.screening_rounds >= 2
    assert screened.traversal_time == pytest.approx(full.traversal_time, rel=1e-5)
    assert screened.verification.passed


def test_infeasibility_is_still_located_with_the_screen():
    robot = Robot.from_urdf(one_joint_urdf())
    path = JointPath.from_waypoints(np.array([[0.0], [2.0]]))
    with pytest.raises(InfeasiblePathError):
        plan(robot, path, num_points=500, s_dot_end=50.0, options=PlanOptions(row_screening=True))


def test_row_screening_option_is_validated():
    for bad in ("yes", "on", 1, None):
        with pytest.raises(ValueError, match="row_screening"):
            PlanOptions(row_screening=bad)
    assert PlanOptions().replace(row_screening=np.bool_(True)).row_screening is True
    assert PlanOptions().row_screening == "auto"


def test_automatic_screen_screens_the_smooth_and_the_time_optimal_plans(m16ib, m16ib_path):
    # "auto" (the default): the smooth plan is screened from a coarse solve, the time-optimal
    # (pure) plan from its integrated profile; both reach the complete program's optimum.
    from drake_topt.planner import PAPER_SMOOTH

    smooth = plan(m16ib, m16ib_path, num_points=600, **PAPER_SMOOTH)
    complete = plan(m16ib, m16ib_path, num_points=600, options=PlanOptions(row_screening=False),
                    **PAPER_SMOOTH)
    assert smooth.solver.screening_rounds >= 1
    assert smooth.solver.predictor_iterations > 0  # the coarse program's solve
    assert smooth.solver.predictor == "coarse" and complete.solver.predictor is None
    assert smooth.solver.num_constraint_rows < complete.solver.num_constraint_rows
    assert complete.solver.screening_rounds == 0
    assert smooth.traversal_time == pytest.approx(complete.traversal_time, rel=1e-5)
    assert smooth.verification.passed and complete.verification.passed
    pure = plan(m16ib, m16ib_path, num_points=600)
    pure_complete = plan(m16ib, m16ib_path, num_points=600,
                         options=PlanOptions(row_screening=False))
    assert pure.solver.screening_rounds == 1
    assert pure.solver.predictor_iterations == 0 and pure.solver.predictor_wall_time > 0.0
    assert pure.solver.predictor == "integration" and pure_complete.solver.predictor is None
    assert pure.solver.num_constraint_rows < 0.6 * pure.solver.complete_rows
    assert pure.solver.complete_rows == pure_complete.solver.num_constraint_rows
    assert pure_complete.solver.screening_rounds == 0
    assert pure.traversal_time == pytest.approx(pure_complete.traversal_time, rel=1e-5)
    assert pure.verification.passed and pure_complete.verification.passed
    # A zero weight is no penalty: with the smooth settings' acceleration ramp the plan is still
    # time-optimal, and screened from its integrated profile.
    no_jerk = {**PAPER_SMOOTH, "jerk_weight": 0.0}
    ramp = plan(m16ib, m16ib_path, num_points=600, **no_jerk)
    ramp_complete = plan(m16ib, m16ib_path, num_points=600,
                         options=PlanOptions(row_screening=False), **no_jerk)
    assert ramp.solver.screening_rounds == 1 and ramp.solver.predictor_iterations == 0
    assert ramp.traversal_time == pytest.approx(ramp_complete.traversal_time, rel=1e-5)


def test_row_screening_reads_from_a_problem_file(tmp_path):
    from drake_topt.problem_file import EXAMPLE, load_problem

    assert load_problem().options.row_screening == "auto"
    for text, value in (("auto", "auto"), ("true", True), ("false", False)):
        f = tmp_path / f"{text}.yaml"
        f.write_text(f"options:\n  row_screening: {text}\n")
        assert load_problem(f).options.row_screening == value
    assert "row_screening: auto" in EXAMPLE
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

    from drake_topt.problem_file import PlanProblem

    for value in ("auto", True, False):  # a problem written out (batch tasks) reads back the same
        text = yaml_dump_typed(PlanProblem(options=PlanOptions(row_screening=value)))
        assert yaml_load_typed(schema=PlanProblem, data=text).options.row_screening == value
    f = tmp_path / "bad.yaml"
    f.write_text("options:\n  row_screening: maybe\n")
    with pytest.raises(ValueError, match="row_screening"):
        load_problem(f)


# ---------------------------------------------------------------------------- regularization
def test_chunked_regularization_is_the_closed_form_sum():
    s = np.sort(np.concatenate([[0.0, 1.0], np.random.default_rng(0).uniform(0, 1, 198)]))
    tp = TranscriptionProgram(Grid(s), s_dot_start=0.0, s_dot_end=0.0,
                              stationary=np.zeros(s.size, bool))
    weight = 0.37
    tp.add_s_ddot_regularization(weight)
    a = np.random.default_rng(1).normal(size=s.size)
    x = np.zeros(tp.prog.num_vars())
    x[:s.size] = a
    total = sum(float(np.asarray(b.evaluator().Eval(
        x[tp.prog.FindDecisionVariableIndices(b.variables())]))[0])
        for b in tp.prog.quadratic_costs())
    assert total == pytest.approx(weight * np.sum(np.diff(s) * np.diff(a) ** 2), rel=1e-12)
    assert len(tp.prog.quadratic_costs()) < s.size / 32


# ---------------------------------------------------------------------------- dense samples
def test_composed_samples_equal_the_trajectorys_own_derivatives(m16ib, m16ib_path):
    result = plan(m16ib, m16ib_path, num_points=200)
    traj = result.trajectory
    motion = sample_motion(m16ib, traj, result.time_scaling, m16ib_path, result.t)
    t = motion.t
    for k, values in enumerate((motion.q, motion.v, motion.vdot, motion.jerk)):
        own = np.asarray((traj if k == 0 else traj.MakeDerivative(k)).vector_values(t)).T
        np.testing.assert_allclose(values, own, rtol=1e-9, atol=1e-9 * np.abs(own).max())


def test_samples_fall_back_to_the_trajectory_when_it_is_not_the_composition(m16ib, m16ib_path):
    from pydrake.trajectories import PathParameterizedTrajectory

    result = plan(m16ib, m16ib_path, num_points=200)
    other = JointPath.from_waypoints(np.array([[0.1] * 6, [0.3] * 6, [0.2] * 6]))
    traj = PathParameterizedTrajectory(other.trajectory, result.time_scaling)
    motion = sample_motion(m16ib, traj, result.time_scaling, m16ib_path, result.t)
    np.testing.assert_allclose(motion.q, np.asarray(traj.vector_values(motion.t)).T)
    assert motion.jerk is None


def test_screen_leaves_the_complete_program_and_counts_its_rows(m16ib, default_path):
    from drake_topt import planner
    from drake_topt.path_data import initial_grid, path_data
    from drake_topt.solve import attempts_for, solve_transcription
    from drake_topt.stages import transcribe
    from drake_topt.transcription import Grid

    problem = planner._validate(m16ib, default_path, 0.0, 0.0, PlanOptions(num_points=600),
                                dict(planner.LIMIT_KEYWORDS), ())
    data = path_data(problem, Grid(initial_grid(600, default_path)))
    tp = transcribe(problem, data)
    rows = [b.evaluator().num_constraints() for b in tp.prog.linear_constraints()]
    result, stats, tried = solve_transcription(tp, attempts_for("clarabel", fallback=False),
                                               screening=True)
    assert [b.evaluator().num_constraints() for b in tp.prog.linear_constraints()] == rows
    assert stats.complete_rows == sum(rows) + sum(
        b.evaluator().num_constraints() for b in tp.prog.linear_equality_constraints())
    assert stats.num_constraint_rows < stats.complete_rows
    assert stats.iterations == sum(t.iterations for t in tried)
    assert stats.predictor_iterations > 0


def test_stacked_solution_is_the_solution_of_every_block(m16ib, default_path):
    # TranscriptionProgram.solution reads the result's own vector instead of converting every
    # variable: it must give what GetSolution gives, block by block, with the jerk slacks too.
    from drake_topt import planner
    from drake_topt.path_data import initial_grid, path_data
    from drake_topt.solve import attempts_for, solve_transcription
    from drake_topt.stages import transcribe
    from drake_topt.transcription import Grid

    problem = planner._validate(m16ib, default_path, 0.0, 0.0, PlanOptions(num_points=300),
                                {**planner.LIMIT_KEYWORDS, **planner.PAPER_SMOOTH}, ())
    data = path_data(problem, Grid(initial_grid(300, default_path)))
    tp = transcribe(problem, data)
    result, _, _ = solve_transcription(tp, attempts_for("clarabel", fallback=False))
    x = tp.solution(result)
    np.testing.assert_array_equal(x, result.GetSolution(tp.x))
    blocks = range(len(tp._blocks))
    assert len(blocks) >= 5  # a, b, c, the time slacks and the jerk slacks
    for block in blocks:
        np.testing.assert_array_equal(tp.block_values(x, block),
                                      result.GetSolution(tp.variables(block)))


def test_plan_takes_row_screening_as_a_keyword(m16ib, m16ib_path):
    kw = dict(acceleration_limits=np.full(6, 30.0), jerk_weight=0.02)
    by_keyword = plan(m16ib, m16ib_path, num_points=600, row_screening=False, **kw)
    by_options = plan(m16ib, m16ib_path, num_points=600, options=PlanOptions(row_screening=False),
                      **kw)
    assert by_keyword.solver.screening_rounds == by_options.solver.screening_rounds == 0
    assert by_keyword.traversal_time == by_options.traversal_time
    assert plan(m16ib, m16ib_path, num_points=600, row_screening=True,
                **kw).solver.screening_rounds >= 1
    with pytest.raises(ValueError, match="row_screening"):
        plan(m16ib, m16ib_path, num_points=600, row_screening="yes")
