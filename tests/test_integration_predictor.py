"""The integrated time-optimal profile that predicts the row screen's rows: closed forms, the
solver's optimum, and which plans are screened from it."""

import types

import numpy as np
import pytest

from drake_topt import JointPath, PlanOptions, Robot, plan
from drake_topt.transcription.integration_predictor import integration_prediction

from conftest import one_joint_urdf


def _program(s, rows, *, b_upper=None, s_dot_start=0.0, s_dot_end=0.0):
    """A stand-in for a finalized program: its grid, one pointwise member with the grid rows
    ``rows = (ca, cb, cc, lo, hi)`` (each (N, m)) and the speed bounds ``b_upper``."""
    ca, cb, cc, lo, hi = (np.asarray(x, float) for x in rows)
    N = s.size
    member = types.SimpleNamespace(grid=(ca, cb, cc), lo=lo.ravel(), hi=hi.ravel())
    return types.SimpleNamespace(
        N=N, grid=types.SimpleNamespace(ds=np.diff(s)), pointwise=[member],
        b_lower=np.zeros(N), b_upper=np.full(N, np.inf) if b_upper is None else b_upper,
        s_dot_start=s_dot_start, s_dot_end=s_dot_end, free_start=False, free_end=False)


def _bounded_acceleration(N, limit):
    one = np.ones((N, 1))
    return (one, 0 * one, 0 * one, -limit * one, limit * one)


@pytest.mark.parametrize("speed", [None, 1.5])
def test_bounded_acceleration_gives_the_closed_form_bang_bang_profile(speed):
    # |s''| <= A from rest to rest: b = s'^2 = min(2 A s, 2 A (1 - s)), under a speed bound
    # b <= V^2 the trapezoid min(2 A s, V^2, 2 A (1 - s)); s'' = A, 0, -A on the three arcs.
    A, N = 4.0, 201
    s = np.linspace(0.0, 1.0, N)
    b_upper = np.full(N, np.inf) if speed is None else np.full(N, speed**2)
    b_upper[[0, -1]] = 0.0  # the rest ends, as the program's boundary bounds them
    tp = _program(s, _bounded_acceleration(N, A), b_upper=b_upper)
    a, b, c = integration_prediction(tp).reshape(3, N)
    expected = np.minimum(2 * A * s, 2 * A * (1 - s))
    if speed is not None:
        expected = np.minimum(expected, speed**2)
    np.testing.assert_allclose(b, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c, np.sqrt(expected), rtol=1e-12, atol=1e-12)
    rising, falling = 2 * A * s < expected - 1e-9, 2 * A * (1 - s) < expected - 1e-9
    assert np.all(a[s < 0.5 * expected.max() / (2 * A)] == A)
    assert np.all(a[s > 1 - 0.5 * expected.max() / (2 * A)] == -A)
    if speed is not None:
        plateau = ~rising & ~falling & (np.abs(expected - speed**2) < 1e-12)
        inner = plateau & np.roll(plateau, 1) & np.roll(plateau, -1)
        np.testing.assert_allclose(a[inner], 0.0, atol=1e-9)


def test_boundary_speeds_start_and_end_the_passes():
    A, N = 2.0, 101
    s = np.linspace(0.0, 1.0, N)
    b_upper = np.full(N, np.inf)
    b_upper[0], b_upper[-1] = 0.25, 1.0
    tp = _program(s, _bounded_acceleration(N, A), b_upper=b_upper, s_dot_start=0.5,
                  s_dot_end=1.0)
    b = integration_prediction(tp).reshape(3, N)[1]
    np.testing.assert_allclose(b, np.minimum(0.25 + 2 * A * s, 1.0 + 2 * A * (1 - s)),
                               rtol=1e-12)


def test_a_point_without_motion_gives_no_prediction():
    # 0 a >= 1 at one point: no s'' at any speed
    N = 21
    s = np.linspace(0.0, 1.0, N)
    ca, cb, cc, lo, hi = (np.array(x) for x in _bounded_acceleration(N, 1.0))
    ca[7], lo[7] = 0.0, 1.0
    assert integration_prediction(_program(s, (ca, cb, cc, lo, hi))) is None


def test_prediction_converges_to_the_solvers_optimum_on_a_joint_with_friction():
    # One joint with inertia, viscous and Coulomb friction: the rows bend with s' (a3 c), the
    # profile leaves and reaches rest on the torque limit, and the switch sits past the middle
    # (friction helps the braking). The solver's optimum of the complete program (an independent
    # computation of the same discretized problem) and the integrated profile agree to the
    # integration's O(ds).
    from drake_topt import stages

    robot = Robot.from_urdf(one_joint_urdf())
    path = JointPath.from_waypoints(np.array([[0.0], [2.0]]))
    seen = {}
    solve = stages.solve_transcription

    def spy(tp, attempts, **kw):
        out = solve(tp, attempts, **kw)
        seen["tp"], seen["x"] = tp, tp.solution(out[0])
        return out

    errors = []
    stages.solve_transcription = spy
    try:
        for N in (400, 1600):
            plan(robot, path, num_points=N, options=PlanOptions(row_screening=False))
            tp, x = seen["tp"], seen["x"]
            predicted = integration_prediction(tp).reshape(3, N)
            a, b = x[:N], x[N:2 * N]
            errors.append(np.max(np.abs(predicted[1] - b)) / b.max())
            switch = tp.grid.s[np.argmax(b)]
            assert 0.7 < switch < 0.85
            arcs = np.abs(tp.grid.s - switch) > 0.05  # s'' on the two arcs, away from the switch
            np.testing.assert_allclose(predicted[0][arcs], a[arcs], rtol=0.01,
                                       atol=0.01 * np.abs(a).max())
    finally:
        stages.solve_transcription = solve
    assert errors[0] < 0.015
    assert errors[1] < 0.6 * errors[0]


def test_only_time_optimal_plans_of_integrable_families_are_screened_from_the_profile(
        m16ib, m16ib_path, monkeypatch):
    from drake_topt import stages

    screens = []
    solve = stages.solve_transcription

    def spy(tp, attempts, *, screening=False, prediction=None, **kw):
        if prediction is None:  # a first solve (a repair's is screened by its previous one)
            screens.append(screening)
        return solve(tp, attempts, screening=screening, prediction=prediction, **kw)

    monkeypatch.setattr(stages, "solve_transcription", spy)
    pure = plan(m16ib, m16ib_path, num_points=200)
    assert screens == ["integration"]
    assert pure.solver.screening_rounds == 1 and pure.solver.predictor_iterations == 0
    assert pure.solver.predictor == "integration"
    assert pure.solver.as_dict()["predictor"] == "integration"
    # a torque-rate limit's rows are linearized around the previous solve (not integrable):
    # "auto" leaves the plan unscreened, True screens it from a coarse solve
    screens.clear()
    plan(m16ib, m16ib_path, num_points=200, torque_rate_limits=np.full(6, 2e4))
    assert set(screens) == {False}
    screens.clear()
    plan(m16ib, m16ib_path, num_points=200, torque_rate_limits=np.full(6, 2e4),
         row_screening=True)
    assert set(screens) == {"coarse"}
    # a duration plan: its shortest-time solve is time-optimal, its solves of the duration not
    screens.clear()
    plan(m16ib, m16ib_path, num_points=200, duration=1.2 * pure.traversal_time,
         options=PlanOptions(objective="torque_reserve"))
    assert screens[0] == "integration" and set(screens[1:]) == {False} and len(screens) > 1
    screens.clear()
    plan(m16ib, m16ib_path, num_points=200, row_screening=False)
    assert screens == [False]


def test_solve_transcription_rejects_an_unknown_screen():
    from drake_topt.solve import solve_transcription

    with pytest.raises(ValueError, match="screening must be"):
        solve_transcription(None, [], screening="integrated")


def test_the_screen_keeps_the_rows_next_to_slow_ends():
    from drake_topt.time_law import REST_B_FRACTION
    from drake_topt.transcription.screening import slow_end_points

    assert REST_B_FRACTION == 1e-2
    b = np.array([0.0, 1e-4, 5e-3, 0.5, 1.0, 1.0, 0.5, 0.02, 0.005, 0.0])
    np.testing.assert_array_equal(slow_end_points(b), [1, 1, 1, 1, 0, 0, 0, 1, 1, 1])
    # ends at full speed: only the end points themselves
    np.testing.assert_array_equal(slow_end_points(np.array([1.0, 0.5, 0.7, 1.0])),
                                  [1, 0, 0, 1])


def test_the_recorded_rows_are_drakes_and_the_screen_restores_them_when_asked(m16ib, m16ib_path):
    # The screen reads each binding's rows from the program's record (tp.rows_of) instead of
    # Drake's copy: they must be the same rows; restore=True puts the complete rows back.
    from drake_topt import stages
    from drake_topt.solve import attempts_for, solve_transcription

    seen = {}
    solve = stages.solve_transcription

    def spy(tp, attempts, **kw):
        seen["tp"] = tp
        return solve(tp, attempts, **{**kw, "restore": True})

    stages.solve_transcription = spy
    try:
        plan(m16ib, m16ib_path, num_points=150)
    finally:
        stages.solve_transcription = solve
    tp = seen["tp"]
    complete = []
    for binding in tp.linear_bindings:
        ev = binding.evaluator()
        A, lo, hi = tp.rows_of(binding)
        assert (abs(A - ev.get_sparse_A()) > 0).nnz == 0
        np.testing.assert_array_equal(lo, ev.lower_bound())
        np.testing.assert_array_equal(hi, ev.upper_bound())
        complete.append(ev.num_constraints())
    # restore=False leaves the screened (fewer) rows, restore=True the complete ones
    attempts = attempts_for("clarabel", fallback=False)
    solve_transcription(tp, attempts, screening="integration", restore=False)
    assert sum(b.evaluator().num_constraints() for b in tp.linear_bindings) < sum(complete)
    for binding in tp.linear_bindings:
        binding.evaluator().UpdateCoefficients(*tp.rows_of(binding))
    solve_transcription(tp, attempts, screening="integration", restore=True)
    assert [b.evaluator().num_constraints() for b in tp.linear_bindings] == complete
