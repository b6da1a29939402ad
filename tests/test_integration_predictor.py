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


def test_a_free_start_and_a_zero_length_segment():
    # A free start (h' = 0 there: its s' bounded only by b <= V^2) that must brake at once:
    # b = min(V^2, 2 A (1 - s)) from the start on; s'' = -A at the start (the backward pass).
    A, V2, N = 1.0, 0.5, 101
    s = np.linspace(0.0, 1.0, N)
    b_upper = np.full(N, V2)
    b_upper[-1] = 0.0
    tp = _program(s, _bounded_acceleration(N, A), b_upper=b_upper)
    tp.free_start = True
    a, b, _ = integration_prediction(tp).reshape(3, N)
    np.testing.assert_allclose(b, np.minimum(V2, 2 * A * (1 - s)), rtol=1e-12, atol=1e-15)
    assert a[0] == 0.0 and a[-1] == -A  # on the bound at the start (s'' from the slopes)
    tp = _program(s, _bounded_acceleration(N, A), b_upper=np.full(N, 10.0))
    tp.free_start, tp.b_upper[-1] = True, 0.0
    a, b, _ = integration_prediction(tp).reshape(3, N)
    assert b[0] == pytest.approx(2 * A) and a[0] == -A  # braking from the start: the smallest
    # two grid points at one s (a break of a C1 path): the same b on both, no step between them
    s2 = np.sort(np.append(s, s[40]))
    tp = _program(s2, _bounded_acceleration(N + 1, A))
    tp.b_upper = np.full(N + 1, np.inf)
    tp.b_upper[[0, -1]] = 0.0
    b = integration_prediction(tp).reshape(3, N + 1)[1]
    np.testing.assert_allclose(b, np.minimum(2 * A * s2, 2 * A * (1 - s2)), rtol=1e-12,
                               atol=1e-15)


def test_the_maximum_velocity_curve_is_the_end_of_the_first_feasible_interval():
    # a <= 2 - 3 s' and a >= 1 - s'^2 leave an s'' only where -c^2 + 3 c - 1 <= 0, c = s':
    # c <= (3 - sqrt 5) / 2 or c >= (3 + sqrt 5) / 2, two intervals of b. The curve is the end
    # of the first one, with or without a bound on b above the second.
    from drake_topt.transcription import integration_predictor as ip

    one = np.ones((1, 2))
    ca, cb, cc = one.copy(), np.array([[0.0, 1.0]]), np.array([[3.0, 0.0]])
    lo, hi = np.array([[-np.inf, 1.0]]), np.array([[2.0, np.inf]])
    first = ((3 - np.sqrt(5)) / 2) ** 2
    for top in (np.inf, 100.0, 7.0):
        mvc = np.empty(1)
        assert ip._curve(ca, cb, cc, lo, hi, np.zeros(1), np.array([top]), mvc)
        assert mvc[0] == pytest.approx(first, rel=1e-9)
    mvc = np.empty(1)
    assert ip._curve(ca, cb, cc, lo, hi, np.zeros(1), np.array([0.1]), mvc)
    assert mvc[0] == 0.1  # below the first interval's end: the bound itself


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


def test_the_recorded_rows_are_drakes_and_the_screen_restores_them(m16ib, m16ib_path):
    # The screen reads each binding's rows from the program's record (tp.rows_of) instead of
    # Drake's copy: they must be the rows Drake holds before the solve. A program that a solve
    # left screened (restore=False, as plan() does) gets its complete rows back before the next
    # solve, whatever that solve's screening.
    from drake_topt import stages
    from drake_topt.solve import attempts_for, solve_transcription

    seen = {}
    solve = stages.solve_transcription

    def spy(tp, attempts, **kw):
        seen["tp"] = tp
        seen["drake"] = [(b.evaluator().get_sparse_A().copy(), b.evaluator().lower_bound().copy(),
                          b.evaluator().upper_bound().copy()) for b in tp.linear_bindings]
        return solve(tp, attempts, **kw)

    stages.solve_transcription = spy
    try:
        result = plan(m16ib, m16ib_path, num_points=150)
    finally:
        stages.solve_transcription = solve
    assert result.solver.predictor == "integration"
    tp = seen["tp"]
    for binding, (A0, lo0, hi0) in zip(tp.linear_bindings, seen["drake"]):
        A, lo, hi = tp.rows_of(binding)
        assert A.shape == A0.shape and (abs(A - A0) > 0).nnz == 0
        np.testing.assert_array_equal(lo, lo0)
        np.testing.assert_array_equal(hi, hi0)
    complete = [A0.shape[0] for A0, _, _ in seen["drake"]]
    # plan() left the screened rows in the program
    assert sum(b.evaluator().num_constraints() for b in tp.linear_bindings) < sum(complete)
    assert tp.screened_rows
    attempts = attempts_for("clarabel", fallback=False)
    out, stats, _ = solve_transcription(tp, attempts, screening=False)
    assert [b.evaluator().num_constraints() for b in tp.linear_bindings] == complete
    assert stats.complete_rows == stats.num_constraint_rows and stats.predictor is None
    x = tp.solution(out)[:3 * tp.N]
    for binding in tp.linear_bindings:
        A, lo, hi = tp.rows_of(binding)
        if A.shape[1] <= 3 * tp.N:
            y = A @ x[:A.shape[1]]
            assert np.all(y >= lo - 1e-6 * (1 + np.abs(lo))) and np.all(y <= hi + 1e-6 * (1 + np.abs(hi)))
    # restore=True leaves the complete rows, restore=False the screened ones
    solve_transcription(tp, attempts, screening="integration", restore=True)
    assert [b.evaluator().num_constraints() for b in tp.linear_bindings] == complete
    assert not tp.screened_rows


def test_select_rows_keeps_every_row_over_the_points_it_is_told(m16ib, m16ib_path):
    from drake_topt import stages
    from drake_topt.transcription import screening as scr

    seen = {}
    solve = stages.solve_transcription

    def spy(tp, attempts, **kw):
        seen["tp"] = tp
        return solve(tp, attempts, **{**kw, "restore": True})

    stages.solve_transcription = spy
    try:
        plan(m16ib, m16ib_path, num_points=120)
    finally:
        stages.solve_transcription = solve
    tp = seen["tp"]
    N = tp.N
    rows = scr.screenable_bindings(tp)
    rest = np.zeros(3 * N)  # a prediction at rest: the speed rows are far from binding
    keep = np.zeros(N, bool)
    keep[:5] = keep[-3:] = True
    scr.select_rows(rows, rest, N, 0, keep)
    added = 0
    for r in rows:
        touches = np.array([np.any(keep[r.A.indices[r.A.indptr[i]:r.A.indptr[i + 1]] % N])
                            for i in range(r.A.shape[0])])
        by_slack = (r.slack(rest) < scr.PREDICTION_MARGIN) | (r.lo == r.hi)
        np.testing.assert_array_equal(r.keep, by_slack | touches)
        added += int(np.sum(touches & ~by_slack))
        r.restore()
    assert added > 0  # the points' rows that the slack alone would drop
