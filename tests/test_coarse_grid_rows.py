"""Rows that hold where the motion peaks on coarse grids (issue 27): the inner rows
(``PlanOptions.inner_rows``: the limits also at s_j + (k / m) ds_j of every segment, quarters on
coarse grids by default), the exact coefficients at the midpoints of such grids and
at every Coulomb reversal, and the repair rounds solved with the rows of their previous solve."""


import numpy as np
import pytest
import scipy.sparse as sp

from drake_topt import JointPath, plan
from drake_topt.options import INNER_ROWS_QUARTERS_SEGMENTS, PlanOptions

from independent import drake_torque


QUARTERS, EIGHTHS = (0.25, 0.75), (0.125, 0.25, 0.375, 0.625, 0.75, 0.875)


def test_the_option_is_validated_and_auto_follows_the_segment_count():
    for bad, message in (("yes", "inner_rows .or 'auto'. must be an integer >= 2"),
                         (True, "inner_rows .or 'auto'. must be an integer"),
                         (3, "inner_rows must be even"), (32, "inner_rows .or 'auto'. must be at most 16")):
        with pytest.raises(ValueError, match=message):
            PlanOptions(inner_rows=bad)
    auto = PlanOptions()
    assert auto.inner_rows == "auto"
    assert auto.inner_points(10) == QUARTERS
    assert auto.inner_points(INNER_ROWS_QUARTERS_SEGMENTS) == QUARTERS
    assert auto.inner_points(INNER_ROWS_QUARTERS_SEGMENTS + 1) == ()
    assert PlanOptions(inner_rows=4).inner_points(10**5) == QUARTERS
    assert PlanOptions(inner_rows=8).inner_points(10) == EIGHTHS
    assert PlanOptions(inner_rows=2).inner_points(10) == ()
    assert PlanOptions(midpoint_rows=False, inner_rows=8).inner_points(10) == ()
    assert PlanOptions().replace(inner_rows=np.int64(4)).inner_rows == 4
    # the velocity rows at the quarters on coarser grids only
    from drake_topt.options import INNER_VELOCITY_ROWS_SEGMENTS
    assert auto.inner_points(INNER_VELOCITY_ROWS_SEGMENTS, velocity=True) == QUARTERS
    assert auto.inner_points(INNER_VELOCITY_ROWS_SEGMENTS + 1, velocity=True) == ()
    assert PlanOptions(inner_rows=8).inner_points(10**4, velocity=True) == EIGHTHS
    # ... and at the first and last eighths on the coarsest grids
    from drake_topt.options import INNER_VELOCITY_END_EIGHTHS_SEGMENTS as ENDS
    assert auto.inner_points(ENDS, velocity=True) == (0.125, 0.25, 0.75, 0.875)
    assert auto.inner_points(ENDS + 1, velocity=True) == QUARTERS
    assert auto.inner_points(ENDS) == QUARTERS  # the other families' rows keep the quarters
    assert PlanOptions(inner_rows=4).inner_points(ENDS, velocity=True) == QUARTERS


def _first_data(robot, path, N, monkeypatch, **kw):
    """The path data of the first program of ``plan(robot, path, num_points=N, **kw)``."""
    from drake_topt import stages

    seen, real = [], stages.transcribe

    def transcribe(problem, data, **k):
        seen.append(data)
        return real(problem, data, **k)

    with monkeypatch.context() as m:
        m.setattr(stages, "transcribe", transcribe)
        plan(robot, path, num_points=N, **kw)
    return seen[0]


@pytest.mark.parametrize("m, inner", [(4, QUARTERS), (8, EIGHTHS), (2, ())])
def test_the_knots_are_the_breaks_then_the_inner_points(m16ib, m16ib_default_path, monkeypatch,
                                                        m, inner):
    data = _first_data(m16ib, m16ib_default_path, 80, monkeypatch, inner_rows=m)
    assert data.inner_points == inner
    seg, theta, _ = m16ib_default_path.breaks_inside(data.grid.s, 1e-9)
    assert seg.size > 0  # the Cartesian path's joint splines have breaks inside segments
    np.testing.assert_array_equal(data.knots.seg[:seg.size], seg)
    np.testing.assert_array_equal(data.knots.theta[:seg.size], theta)
    rest_seg, rest_theta = data.knots.seg[seg.size:], data.knots.theta[seg.size:]
    if not inner:
        assert rest_seg.size == 0
        return
    j = np.arange(data.grid.s.size - 1)
    np.testing.assert_array_equal(rest_seg, np.tile(j, len(inner)))
    np.testing.assert_array_equal(rest_theta, np.repeat(inner, j.size))
    # the coefficients there are the path's own: h(s) of the inner points
    s = data.grid.s[rest_seg] + rest_theta * data.grid.ds[rest_seg]
    np.testing.assert_allclose(data.knots.dyn.h[seg.size:], m16ib_default_path.evaluate(s).h,
                               rtol=0, atol=1e-12)


def _torque_rows(robot, data, seed):
    """The torque family's rows on ``data`` before the pooled reduction (sparse over the stacked
    x), the family, its pointwise member and a random x > 0 split into (x, a, b, c)."""
    from drake_topt.constraints.torque import TorqueLimits
    from drake_topt.transcription import Grid, TranscriptionProgram

    N = data.grid.num_points
    tp = TranscriptionProgram(Grid(data.grid.s), s_dot_start=0.0, s_dot_end=0.0,
                              stationary=np.zeros(N, bool))
    family = TorqueLimits(robot)
    family.add_to(tp, data)
    mem = tp._pointwise[0]
    r, c, v, num_rows, _ = mem.triplets
    A = sp.csr_matrix((v, (r, c)), shape=(num_rows, tp.num_vars))
    x = np.random.default_rng(seed).uniform(0.2, 1.0, tp.num_vars)
    return family, mem, A, (x, x[:N], x[N:2 * N], x[2 * N:3 * N])


def _model_torque(robot, path, data, x, seg, theta):
    """Link-side torque (K, n) of model (1) without Coulomb friction at s_j + theta ds_j for the
    collocation's interpolants of x = (a, b, c): Drake's inverse dynamics at q = h(s),
    q' = h' sqrt(B), q'' = h'' B + h' A, the viscous term at the interpolated C."""
    _, a, b, c = x
    ds = data.grid.ds[seg]
    A_ = (1 - theta) * a[seg] + theta * a[seg + 1]
    B_ = b[seg] + ds * ((2 * theta - theta**2) * a[seg] + theta**2 * a[seg + 1])
    C_ = (1 - theta) * c[seg] + theta * c[seg + 1]
    at = path.evaluate(data.grid.s[seg] + theta * ds)
    speed = np.sqrt(B_)[:, None]
    return (drake_torque(robot, at.h, at.dh * speed, at.ddh * B_[:, None] + at.dh * A_[:, None])
            + robot.viscous * at.dh * (C_[:, None] - speed)), at


def test_torque_rows_at_quarter_points_are_the_torque_of_model_1(m16ib, m16ib_path, monkeypatch):
    # Each quarter row, at a random (a, b, c), is the link-side torque of model (1) from Drake's
    # own inverse dynamics at q = h(s), q' = h' sqrt(B), q'' = h'' B + h' A, with the viscous term
    # at the interpolated C and Coulomb friction by the sign of h': A, B, C the collocation's
    # interpolants at s_j + theta ds_j (A linear, B quadratic with B' = 2 A, C linear).
    data = _first_data(m16ib, m16ib_path, 40, monkeypatch, inner_rows=4, row_margin=0.0)
    assert data.inner_points == QUARTERS
    N, n = data.dyn.dh.shape
    family, mem, A, xs = _torque_rows(m16ib, data, 7)
    x = xs[0]
    kn = data.knots
    quarter = (kn.theta == 0.25) | (kn.theta == 0.75)
    inside = (kn.seg > 0) & (kn.seg < N - 2)  # the rest ends' segments weight C differently
    pick = np.flatnonzero(quarter & inside)
    tau, at = _model_torque(m16ib, m16ib_path, data, xs, kn.seg[pick], kn.theta[pick])
    tau = tau + m16ib.coulomb * np.sign(at.dh)
    rows = mem.knots.row0 + pick[:, None] * n + np.arange(n)[None, :]
    centre = 0.5 * (family.upper + family.lower)
    half = 0.5 * (family.upper - family.lower)
    offset = 1.0 - mem.hi[rows]  # hi = 1 - (a4 - centre) / half (no margins)
    planned = half * ((A @ x)[rows] + offset) + centre
    np.testing.assert_allclose(planned, tau, rtol=1e-9, atol=1e-9 * np.abs(tau).max())


def _random_path(robot, seed):
    """5 waypoints drawn in the middle half of the joint ranges (as analysis/bench_planner.py)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(robot.position_lower, -np.pi), np.minimum(robot.position_upper, np.pi)
    mid, half = 0.5 * (lo + hi), 0.25 * (hi - lo)
    return JointPath.from_waypoints(mid + half * rng.uniform(-1, 1, (5, robot.num_joints)))


def test_a_coarse_first_solve_that_needed_a_repair_verifies_with_inner_rows(m16ib):
    # bench_planner's "m16ib random 0" at N = 100: with the midpoints only the first solve is
    # 0.44 % over a torque limit near a quarter point, and one tightening solve repairs it.
    path = _random_path(m16ib, 0)
    without = plan(m16ib, path, num_points=100, inner_rows=2)
    with_rows = plan(m16ib, path, num_points=100)  # "auto": quarters at 99 segments
    assert not without.repair.first_passed
    assert without.repair.history[0]["worst_ratio"] > 1.003
    assert with_rows.repair.first_passed and with_rows.verification.passed
    assert with_rows.repair.rounds == 0
    # the same limits, held by rows instead of a tightening: the traversal times agree closely
    assert abs(with_rows.traversal_time / without.traversal_time - 1.0) < 2e-3
    assert with_rows.solver.complete_rows > without.solver.complete_rows


@pytest.mark.parametrize("arm", ["panda", "xarm7"])
def test_velocity_rows_at_the_end_eighths_keep_a_coarse_first_solve_under_its_speed_limit(
        arm, analysis_script):
    # analysis/bench_planner.py's "published <arm> random 0" at N = 100: with the velocity rows
    # at the quarters only, the motion reaches its speed limit at a grid point with b (quadratic
    # in s) bending above the limit between the rows at the three-quarter point and the grid
    # point, 0.10-0.16 % over at about the seventh eighth of the segment (the first solve fails
    # its dense check); the rows at the first and last eighths ("auto" on such grids) hold it.
    from independent import arm_catalog

    found = {a.name: a for a in arm_catalog()}.get(arm)
    if found is None:
        pytest.skip("example-robot-data is not installed")
    robot = found.robot()
    path = analysis_script("bench_planner").random_paths(robot, 1, 7)[0]
    quarters = plan(robot, path, num_points=100, inner_rows=4, repair=False)
    ends = plan(robot, path, num_points=100, repair=False)
    over = quarters.verification.checks["velocity"]
    assert not quarters.verification.passed and over.max_ratio > 1.001
    theta = over.s * 99 % 1.0  # where in its segment (99 uniform segments)
    assert min(theta, 1.0 - theta) < 0.2
    assert ends.verification.passed
    assert ends.verification.checks["velocity"].max_ratio < 1.0005
    # the same optimum, held by more rows: the traversal times agree closely
    assert abs(ends.traversal_time / quarters.traversal_time - 1.0) < 1e-4


def test_inner_rows_on_a_fine_grid_only_when_asked(m16ib, m16ib_path):
    N = INNER_ROWS_QUARTERS_SEGMENTS + 2
    auto = plan(m16ib, m16ib_path, num_points=N)
    forced = plan(m16ib, m16ib_path, num_points=N, inner_rows=4)
    assert forced.solver.complete_rows > auto.solver.complete_rows
    assert forced.verification.passed and auto.verification.passed
    assert abs(forced.traversal_time / auto.traversal_time - 1.0) < 1e-3


def test_a_repair_round_keeps_the_rows_of_the_previous_solve_and_finds_the_same_plan(
        m16ib, monkeypatch):
    # bench_planner's "m16ib random 0" at N = 400 without the inner rows: the first solve
    # exceeds a torque limit between grid points and the tightening round is solved with the
    # rows that bind at the first solve (the exact screen: violated rows are put back), giving
    # the plan of the complete program.
    from drake_topt import solve

    path = _random_path(m16ib, 0)
    screened = plan(m16ib, path, num_points=400, inner_rows=2)
    assert not screened.repair.first_passed and screened.repair.tightening_rounds == 1
    assert screened.verification.passed
    st = screened.solver
    assert st.screening_rounds >= 1 and st.num_constraint_rows < 0.7 * st.complete_rows
    assert st.predictor == "previous"  # the last solve: the repair's, from the first solve
    # no screen from a prediction at all (the repair's previous solution, the integrated
    # profile): the complete program in every solve
    monkeypatch.setattr(solve, "PREDICTION_MIN_POINTS", 10**9)
    complete = plan(m16ib, path, num_points=400, inner_rows=2)
    assert complete.solver.screening_rounds == 0
    assert complete.solver.num_constraint_rows == st.complete_rows
    assert abs(screened.traversal_time / complete.traversal_time - 1.0) < 1e-5  # the gap tolerance
    assert complete.repair.history[-1]["passed"] and screened.repair.history[-1]["passed"]


def test_a_prediction_of_the_wrong_size_is_refused(m16ib, m16ib_path, monkeypatch):
    from drake_topt import stages
    from drake_topt.solve import attempts_for, solve_transcription

    seen = []
    real = stages.transcribe
    monkeypatch.setattr(stages, "transcribe",
                        lambda problem, data, **k: seen.append(real(problem, data, **k)) or seen[-1])
    plan(m16ib, m16ib_path, num_points=300)
    with pytest.raises(ValueError, match=r"prediction has shape \(10,\), the program needs \(900,\)"):
        solve_transcription(seen[0], attempts_for("clarabel", fallback=False),
                            prediction=np.zeros(10))


def test_reversal_rows_sit_on_the_roots_of_h_prime_with_the_torque_of_model_1(
        m16ib, m16ib_path, monkeypatch):
    # Both rows at each reversal inside a segment, at a random (a, b, c), are the torque of
    # model (1) on either side of the jump: at the root of h'_i, from Drake's inverse dynamics
    # and Coulomb friction with that side's sign.
    data = _first_data(m16ib, m16ib_path, 60, monkeypatch, row_margin=0.0)
    rev = data.reversals
    inside = np.flatnonzero(rev.theta > 0)
    assert inside.size >= 2  # this path reverses joints inside segments
    s_c = data.grid.s[rev.seg] + rev.theta * data.grid.ds[rev.seg]
    dh = m16ib_path.evaluate(s_c[inside]).dh[np.arange(inside.size), rev.joint[inside]]
    assert np.max(np.abs(dh)) < 1e-12 * np.max(np.abs(data.dyn.dh))
    # the linear interpolation of the grid's h' puts them elsewhere
    from drake_topt.constraints.torque import coulomb_crossings
    _, _, lerp_theta = coulomb_crossings(data.dyn.dh)
    assert np.max(np.abs(np.sort(lerp_theta) - np.sort(rev.theta[inside][::2]))) > 1e-4

    family, mem, A, xs = _torque_rows(m16ib, data, 3)
    x, num_rows = xs[0], A.shape[0]
    keep = m16ib.coulomb[rev.joint] > 0
    rows = num_rows - int(keep.sum()) + np.arange(int(keep.sum()))  # the reversal rows come last
    i, side = rev.joint[keep], rev.sign[keep]
    tau, _ = _model_torque(m16ib, m16ib_path, data, xs, rev.seg[keep], rev.theta[keep])
    tau = tau[np.arange(i.size), i] + m16ib.coulomb[i] * side
    centre = 0.5 * (family.upper + family.lower)[i]
    half = 0.5 * (family.upper - family.lower)[i]
    offset = 1.0 - mem.hi[rows]  # hi = 1 - (gravity + side Fc - centre) / half
    planned = half * ((A @ x)[rows] + offset) + centre
    np.testing.assert_allclose(planned, tau, rtol=1e-9, atol=1e-9 * np.abs(tau).max())


@pytest.mark.parametrize("num_points, exact", [(100, True), (400, True),
                                               (INNER_ROWS_QUARTERS_SEGMENTS + 2, False)])
def test_midpoint_coefficients_are_exact_on_coarse_grids(m16ib, m16ib_path, monkeypatch,
                                                         num_points, exact):
    from drake_topt.path_dynamics import compute_path_dynamics

    data = _first_data(m16ib, m16ib_path, num_points, monkeypatch)
    true = compute_path_dynamics(m16ib, m16ib_path.evaluate(data.grid.midpoints))
    error = np.max(np.abs(data.mid.a2 - true.a2)) / np.max(np.abs(true.a2))
    if exact:
        assert error < 1e-12
    else:  # interpolated, to O(ds^2)
        assert 1e-12 < error < 1e-4


def test_the_row_margin_is_validated_and_auto_falls_with_the_square_of_the_segments():
    from drake_topt.options import ROW_MARGIN_AT_100_SEGMENTS, ROW_MARGIN_MAX

    for bad, message in (("yes", "row_margin must be a number"), (True, "row_margin must be a"),
                         (-1e-3, r"row_margin must be in \[0, 0.1\)"),
                         (0.1, r"row_margin must be in \[0, 0.1\)")):
        with pytest.raises(ValueError, match=message):
            PlanOptions(row_margin=bad)
    auto = PlanOptions()
    assert auto.row_margin == "auto"
    assert auto.row_margin_for(100) == pytest.approx(ROW_MARGIN_AT_100_SEGMENTS, rel=1e-15)
    assert auto.row_margin_for(200) == pytest.approx(ROW_MARGIN_AT_100_SEGMENTS / 4, rel=1e-15)
    assert auto.row_margin_for(INNER_ROWS_QUARTERS_SEGMENTS) == pytest.approx(
        ROW_MARGIN_AT_100_SEGMENTS * (100 / INNER_ROWS_QUARTERS_SEGMENTS) ** 2, rel=1e-15)
    assert auto.row_margin_for(INNER_ROWS_QUARTERS_SEGMENTS + 1) == 0.0  # no inner rows there
    assert auto.row_margin_for(5) == ROW_MARGIN_MAX
    assert PlanOptions(inner_rows=2).row_margin_for(100) == 0.0
    assert PlanOptions(row_margin=0.004).row_margin_for(10**5) == 0.004
    assert PlanOptions(row_margin=0).row_margin_for(100) == 0.0
    assert type(PlanOptions(row_margin=np.float32(0.5e-3)).row_margin) is float


def test_the_row_margin_narrows_every_torque_row_by_that_fraction(m16ib, m16ib_path, monkeypatch):
    # The same rows (grid, midpoints, quarters, rest ends, reversals) with the band's half-width
    # times 1 - m: in units of the half-width, hi - m and lo + m; the coefficients unchanged.
    m = 0.004
    plain = _first_data(m16ib, m16ib_path, 60, monkeypatch, row_margin=0.0)
    narrow = _first_data(m16ib, m16ib_path, 60, monkeypatch, row_margin=m)
    assert plain.row_margin == 0.0 and narrow.row_margin == m
    _, mem0, A0, _ = _torque_rows(m16ib, plain, 1)
    _, mem1, A1, _ = _torque_rows(m16ib, narrow, 1)
    assert (A0 != A1).nnz == 0 and mem0.hi.size == mem1.hi.size > 0
    finite_hi, finite_lo = np.isfinite(mem0.hi), np.isfinite(mem0.lo)
    assert finite_hi.sum() > 0 and finite_lo.sum() > 0
    np.testing.assert_allclose(mem1.hi[finite_hi], mem0.hi[finite_hi] - m, rtol=0, atol=1e-14)
    np.testing.assert_allclose(mem1.lo[finite_lo], mem0.lo[finite_lo] + m, rtol=0, atol=1e-14)


def test_a_plan_with_a_row_margin_keeps_that_reserve_and_the_velocity_limits_are_not_narrowed(
        m16ib):
    path = _random_path(m16ib, 3)
    narrow = plan(m16ib, path, num_points=100, row_margin=0.02)
    assert narrow.verification.passed
    # within the narrowed bands but for the bend between the rows (0.2 % at N = 100)
    assert narrow.verification.checks["torque"].max_ratio < 0.985
    assert narrow.verification.checks["velocity"].max_ratio > 0.999


def test_the_auto_row_margin_spares_a_coarse_first_solve_its_repair(m16ib):
    # m16ib random path 3 at N = 100: without the margin the first solve is 0.2 % over a torque
    # limit between the quarter rows, and a tightening solve repairs it; with the auto margin
    # (2e-3 at 99 segments) it verifies, for a traversal time 2e-4 longer.
    path = _random_path(m16ib, 3)
    without = plan(m16ib, path, num_points=100, row_margin=0.0)
    auto = plan(m16ib, path, num_points=100)
    assert not without.repair.first_passed
    assert without.repair.history[0]["worst"] == "torque"
    assert without.repair.history[0]["worst_ratio"] > 1.0015
    assert auto.repair.first_passed and auto.verification.passed and auto.repair.rounds == 0
    assert auto.options["row_margin_applied"] == PlanOptions().row_margin_for(99) > 0
    assert without.options["row_margin_applied"] == 0.0
    assert 0.0 < auto.traversal_time / without.traversal_time - 1.0 < 1e-3
