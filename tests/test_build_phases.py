"""The coefficient and build phases made cheaper without changing a plan: the path evaluated in
numpy exactly as Drake evaluates it, the exact position check of a piecewise cubic, the programs
started from a kept skeleton, and the rows built at once where they were built one point at a
time (issue 27)."""

import dataclasses
import re

import numpy as np
import pytest
import scipy.sparse as sp

from drake_topt import JointPath, plan
from drake_topt.transcription import program as program_module
from drake_topt.transcription.rows import lerp


def _drake_samples(path, s):
    """h, h', h'' (with respect to s) from Drake's own evaluation of the path's trajectory."""
    traj = path.trajectory
    u = path.to_parameter(s)
    L = np.diff(path.parameter_interval)[0]
    return [np.asarray(t.vector_values(u)).T * L**k
            for k, t in enumerate((traj, traj.MakeDerivative(1), traj.MakeDerivative(2)))]


def _paths():
    from pydrake.trajectories import PiecewisePolynomial

    rng = np.random.default_rng(3)
    Q = rng.uniform(-1.0, 1.0, (7, 6))
    # a cubic spline continued by a line along its end slope (C1, pieces of degree 3 and 1)
    mixed = PiecewisePolynomial.CubicWithContinuousSecondDerivatives([0.0, 0.4, 1.0],
                                                                     Q[:3, :2].T, False)
    end, slope = mixed.value(1.0), mixed.EvalDerivative(1.0, 1)
    mixed.ConcatenateInTime(PiecewisePolynomial.FirstOrderHold(
        [1.0, 1.7], np.hstack([end, end + 0.7 * slope])))
    return {
        "not-a-knot": JointPath.from_waypoints(Q),
        "clamped": JointPath.from_waypoints(Q, end_slopes="zero"),
        "pchip": JointPath.from_waypoints(Q, interpolation="pchip"),
        "two waypoints": JointPath.from_waypoints(Q[:2]),
        "parameter 0.3 .. 7.1": JointPath.from_waypoints(Q, s=np.linspace(0.3, 7.1, 7)),
        "degrees 3 and 1": JointPath(mixed),
    }


@pytest.mark.parametrize("name", list(_paths()))
def test_numpy_evaluation_is_drakes_bit_for_bit(name):
    path = _paths()[name]
    rng = np.random.default_rng(0)
    breaks = path.breaks()
    s = np.sort(np.concatenate([rng.uniform(0.0, 1.0, 3000), [0.0, 1.0], breaks]))
    got = path.evaluate(s)
    for mine, drake in zip((got.h, got.dh, got.ddh), _drake_samples(path, s)):
        np.testing.assert_array_equal(mine, drake)


@pytest.mark.parametrize("name", list(_paths()))
def test_compiled_and_numpy_evaluations_agree_bit_for_bit(name):
    """JointPath.evaluate takes the compiled pass; its numpy twin (the fallback) gives the same
    bits, above the pieces' degree (zeros) and outside the interval (clamped) too."""
    path = _paths()[name]
    values = path._numpy_values()
    assert values._compiled() is not None
    brk = values.breaks
    u = np.concatenate([np.random.default_rng(2).uniform(brk[0], brk[-1], 2000), brk,
                        [brk[0] - 1.0, brk[-1] + 1.0]])
    for orders in [(0, 1, 2), (2,), (0, 1, 2, 3, 4, 5)]:
        for compiled, numpy in zip(values(u, orders), values.numpy_values(u, orders)):
            np.testing.assert_array_equal(compiled, numpy)


def test_a_trajectory_that_is_not_piecewise_polynomial_is_evaluated_by_drake():
    from pydrake.math import BsplineBasis
    from pydrake.trajectories import BsplineTrajectory

    rng = np.random.default_rng(1)
    basis = BsplineBasis(4, 8)
    traj = BsplineTrajectory(basis, [rng.uniform(-1, 1, (3, 1)) for _ in range(8)])
    path = JointPath(traj)
    s = np.linspace(0.0, 1.0, 101)
    got = path.evaluate(s)
    for mine, drake in zip((got.h, got.dh, got.ddh), _drake_samples(path, s)):
        np.testing.assert_array_equal(mine, drake)
    assert path.position_extremes() is None  # checked on samples instead


@pytest.mark.parametrize("name", list(_paths()))
def test_position_extremes_are_the_paths_own(name):
    path = _paths()[name]
    s_min, h_min, s_max, h_max = path.position_extremes()
    s = np.linspace(0.0, 1.0, 200001)
    h = path.evaluate(s).h
    scale = 1.0 + np.abs(h).max()
    # never inside the sampled range, and at most what the samples miss between them
    assert np.all(h_max.max(axis=0) >= h.max(axis=0) - 1e-14 * scale)
    assert np.all(h_min.min(axis=0) <= h.min(axis=0) + 1e-14 * scale)
    assert np.all(h_max.max(axis=0) - h.max(axis=0) <= 1e-8 * scale)
    assert np.all(h.min(axis=0) - h_min.min(axis=0) <= 1e-8 * scale)
    # and where they are, the path has these values
    cols = np.arange(h.shape[1])
    for where, values in ((s_max, h_max), (s_min, h_min)):
        k = np.argmax(values, axis=0) if values is h_max else np.argmin(values, axis=0)
        at = path.evaluate(where[k, cols]).h[cols, cols]
        np.testing.assert_allclose(at, values[k, cols], rtol=0, atol=1e-14 * scale)


def test_the_position_limit_message_names_the_extreme(m16ib):
    # joint_2 of the m16ib (limit 2.7925 rad) swings past its limit between waypoints 2 and 3
    Q = np.array([[-0.6 + 0.3 * k, q2, -0.2 - 0.1 * k, 0.3 + 0.1 * k, -0.7 + 0.1 * k,
                   0.2 + 0.1 * k] for k, q2 in enumerate([0.6, 2.3, 2.78, 2.78, 1.2])])
    path = JointPath.from_waypoints(Q)
    s = np.linspace(0.0, 1.0, 400001)
    h = path.evaluate(s).h[:, 1]
    with pytest.raises(ValueError) as info:
        plan(m16ib, path, num_points=50)
    found = re.search(r"at s = ([0-9.e+-]+): q = ([0-9.e+-]+) rad", str(info.value))
    assert abs(float(found.group(1)) - s[np.argmax(h)]) <= 1e-5
    assert float(found.group(2)) == pytest.approx(h.max(), rel=2e-6)


def _program_dump(prog):
    """Every binding of ``prog`` in order (bounding boxes as the bounds they give each variable),
    for an exact comparison of two programs."""
    n = prog.num_vars()
    lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    for b in prog.bounding_box_constraints():
        i = np.asarray(prog.FindDecisionVariableIndices(b.variables()))
        lo[i] = np.maximum(lo[i], b.evaluator().lower_bound())
        hi[i] = np.minimum(hi[i], b.evaluator().upper_bound())
    out = [lo, hi]
    for kind in ("linear_constraints", "linear_equality_constraints",
                 "rotated_lorentz_cone_constraints", "linear_costs", "quadratic_costs"):
        for b in getattr(prog, kind)():
            e = b.evaluator()
            out.append(np.asarray(prog.FindDecisionVariableIndices(b.variables())))
            if "cone" in kind:
                out += [np.asarray(e.A().todense() if sp.issparse(e.A()) else e.A()), e.b()]
            elif "cost" in kind:
                out += [e.a(), e.b()] if kind == "linear_costs" else [e.Q(), e.b(), e.c()]
            else:
                A = sp.csr_matrix(e.get_sparse_A())
                A.sort_indices()
                out += [A.shape, A.indptr, A.indices, A.data, e.lower_bound(), e.upper_bound()]
    return out


def _assert_same_program(p, q):
    a, b = _program_dump(p), _program_dump(q)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def _problem_and_data(robot, path, N, monkeypatch, **kw):
    """The problem and path data of the first program of ``plan(robot, path, num_points=N,
    **kw)``."""
    from drake_topt import stages

    seen = []
    real = stages.transcribe

    def transcribe(problem, data, **k):
        seen.append((problem, data))
        return real(problem, data, **k)

    with monkeypatch.context() as m:
        m.setattr(stages, "transcribe", transcribe)
        plan(robot, path, num_points=N, **kw)
    return seen[0]


@pytest.mark.parametrize("kw", [{}, {"acceleration_limits": np.full(6, 40.0),
                                     "acceleration_ramp": (0.02, 0.98), "jerk_weight": 0.02},
                                {"objective": "paper"}])
def test_a_program_started_from_a_kept_skeleton_is_a_fresh_one(m16ib, m16ib_default_path,
                                                                monkeypatch, kw):
    from drake_topt import stages

    problem, data = _problem_and_data(m16ib, m16ib_default_path, 150, monkeypatch,
                                      **dict(kw))
    program_module._skeletons.clear()
    first = stages.transcribe(problem, data)  # builds and keeps the skeleton
    kept = stages.transcribe(problem, data)  # starts from it (after the first's finalize)
    assert len(program_module._skeletons) == 1
    monkeypatch.setattr(program_module, "SKELETONS_KEPT", 0)
    program_module._skeletons.clear()
    fresh = stages.transcribe(problem, data)
    assert not program_module._skeletons
    _assert_same_program(first.prog, fresh.prog)
    _assert_same_program(kept.prog, fresh.prog)
    # each program has its own bounds on b (finalize narrows them), not the skeleton's
    assert kept._b_bounds.evaluator() is not first._b_bounds.evaluator()


def test_plans_are_the_same_with_and_without_kept_skeletons(m16ib, m16ib_path, monkeypatch):
    program_module._skeletons.clear()
    kept = [plan(m16ib, m16ib_path, num_points=200) for _ in range(2)]
    monkeypatch.setattr(program_module, "SKELETONS_KEPT", 0)
    program_module._skeletons.clear()
    fresh = plan(m16ib, m16ib_path, num_points=200)
    for r in kept:
        assert r.traversal_time == fresh.traversal_time
        np.testing.assert_array_equal(r.b, fresh.b)


def _rows(tp, binding):
    """The rows of a linear binding over the stacked x of ``tp`` (sparse, and their bounds)."""
    e = binding.evaluator()
    A = sp.csr_matrix(e.get_sparse_A())
    return sp.csr_matrix((A.data, A.indices, A.indptr), shape=(A.shape[0], tp.num_vars)), \
        np.asarray(e.lower_bound()), np.asarray(e.upper_bound())


def test_rest_rows_of_the_torque_hold_where_they_say(m16ib, m16ib_path, monkeypatch):
    # The rows of a segment that starts or ends at rest, all distances at once: at
    # s_j + theta ds_j with the collocation's a and b and s' = c_other sqrt(distance).
    from test_coarse_grid_rows import _torque_rows

    from drake_topt.constraints.torque import REST_ROW_DISTANCES

    problem, data = _problem_and_data(m16ib, m16ib_path, 60, monkeypatch, row_margin=0.0)
    N, n = data.dyn.dh.shape
    family, mem, A, (x, a, b, cc) = _torque_rows(m16ib, data, 2)
    ds = data.grid.ds
    ca, cb, c3, off = family._coefficients(data.dyn)
    row = N * n + (N - 1) * n
    for j in (0, N - 2):
        for dist in REST_ROW_DISTANCES:
            theta = dist if j == 0 else 1.0 - dist
            A_ = (1 - theta) * a[j] + theta * a[j + 1]
            B_ = b[j] + ds[j] * ((2 * theta - theta**2) * a[j] + theta**2 * a[j + 1])
            C_ = np.sqrt(dist) * (cc[1] if j == 0 else cc[N - 2])  # the moving end's s'
            want = (lerp(ca, j, theta) * A_ + lerp(cb, j, theta) * B_ + lerp(c3, j, theta) * C_)
            np.testing.assert_allclose(A[row:row + n] @ x, want, rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(mem.hi[row:row + n], 1.0 - lerp(off, j, theta), rtol=1e-15)
            row += n


@pytest.mark.parametrize("inner", [(), (0.25, 0.75), (0.125, 0.25, 0.375, 0.625, 0.75, 0.875)])
def test_velocity_rows_inside_segments_hold_where_they_say(m16ib, m16ib_path, monkeypatch,
                                                           inner):
    # One row w b <= 1 per point: the grid, the midpoints, the quarter points near the ends (the
    # inner points of every segment with PlanOptions.inner_rows) and the eighths in the end
    # segments, with the collocation's b and the exact h' there.
    from drake_topt.constraints.velocity import (END_POINTS, END_ROWS_NEAR_ENDS, QUARTER_POINTS,
                                                 QUARTER_ROWS_NEAR_ENDS, VelocityLimits)
    from drake_topt.transcription import Grid, TranscriptionProgram

    problem, data = _problem_and_data(m16ib, m16ib_path, 60, monkeypatch)
    data = dataclasses.replace(data, velocity_inner_points=inner)
    N = data.grid.num_points
    tp = TranscriptionProgram(Grid(data.grid.s), s_dot_start=0.0, s_dot_end=0.0,
                              stationary=np.zeros(N, bool))
    family = VelocityLimits(m16ib)
    family.add_to(tp, data)
    A, lo, hi = _rows(tp, tp.linear_bindings[0])
    x = np.random.default_rng(4).uniform(0.1, 1.0, tp.num_vars)
    a, b = x[:N], x[N:2 * N]
    s, ds = data.grid.s, data.grid.ds
    seg = np.flatnonzero((s[:-1] < QUARTER_ROWS_NEAR_ENDS) | (s[1:] > 1 - QUARTER_ROWS_NEAR_ENDS))
    ends = np.union1d(np.clip([0, 1, 2, N - 4, N - 3, N - 2], 0, N - 2),
                      np.flatnonzero((s[:-1] < END_ROWS_NEAR_ENDS)
                                     | (s[1:] > 1 - END_ROWS_NEAR_ENDS)))
    inside = [(t, np.arange(N - 1)) for t in inner] or [(t, seg) for t in QUARTER_POINTS]
    sites = ([(0.5, np.arange(N - 1))] + inside
             + [(t, ends) for t in END_POINTS if t not in inner])
    want = [np.max(family._weights(data.dyn.dh), axis=1) * b]
    for theta, j in sites:
        w = np.max(family._weights(data.path.evaluate(s[j] + theta * ds[j]).dh), axis=1)
        want.append(w * (b[j] + ds[j] * ((2 * theta - theta**2) * a[j] + theta**2 * a[j + 1])))
    want = np.concatenate(want)
    assert A.shape[0] == want.size
    np.testing.assert_allclose(A @ x, want, rtol=1e-13, atol=0)
    assert np.all(hi == 1.0) and np.all(np.isneginf(lo))
