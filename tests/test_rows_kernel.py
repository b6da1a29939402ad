"""The compiled pooled row reduction (drake_topt.transcription.rows) against the numpy one it
replaced (copied below as the reference): the same dropped sides and the same implied bounds, to
the bit, on random rows with infinite and NaN bounds, rays, ca == 0 rows and ties."""

import numpy as np
import pytest

from drake_topt.transcription import rows


# ------------------------------------------------------------- reference (the numpy version)
def _test_vectors(b_lo, b_hi, c_lo, c_hi):
    def one(lo, hi):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        v1 = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), hi, 0.0))
        v2 = np.where(np.isfinite(hi), hi, v1)
        return v1, v2, np.where(np.isfinite(hi), 0.0, 1.0), np.where(np.isfinite(lo), 0.0, -1.0)

    b1, b2, rb1, rb2 = one(b_lo, b_hi)
    c1, c2, rc1, rc2 = one(c_lo, c_hi)
    one_, zero = np.ones_like(b1), np.zeros_like(b1)
    t = [(one_, b1, c1), (one_, b1, c2), (one_, b2, c1), (one_, b2, c2),
         (zero, rb1, zero), (zero, rb2, zero), (zero, zero, rc1), (zero, zero, rc2)]
    t = t[:4] + [v for v in t[4:] if np.any(v[1]) or np.any(v[2])]
    return np.stack([np.stack(v, axis=-1) for v in t], axis=1)


def _sides(ca, cb, cc, lo, hi, tests):
    ca, cb, cc, lo, hi = np.broadcast_arrays(*(np.asarray(x, float) for x in (ca, cb, cc, lo, hi)))
    up_is_plus = ca > 0
    g = np.abs(ca)
    nonzero = g > 1e-12 * np.maximum(1.0, np.abs(cb) + np.abs(cc))
    scale = np.where(nonzero, g, 1.0)
    w, tb, tc = (np.ascontiguousarray(tests[:, :, x].T)[:, :, None] for x in range(3))
    with np.errstate(invalid="ignore", over="ignore"):
        sb, sc = cb / scale, cc / scale
        base = tb * sb + tc * sc
        T_hi = (hi / scale) * w - base
        T_lo = (-lo / scale) * w + base
    ok_hi = nonzero & np.isfinite(hi)
    ok_lo = nonzero & np.isfinite(lo)
    return (np.where(up_is_plus, T_hi, T_lo), np.where(up_is_plus, T_lo, T_hi),
            np.where(up_is_plus, ok_hi, ok_lo), np.where(up_is_plus, ok_lo, ok_hi), up_is_plus)


def _dominated(T, ok):
    m = T.shape[2]
    dom = ok[:, :, None] & ok[:, None, :] & ~np.eye(m, dtype=bool)[None]
    with np.errstate(invalid="ignore"):
        for x in T:
            dom &= x[:, :, None] <= x[:, None, :]
    equal = dom & dom.transpose(0, 2, 1)
    j_first = np.arange(m)[:, None] < np.arange(m)[None, :]
    return np.any(dom & (~equal | j_first[None]), axis=1)


def _dominated_of(sides):
    T_p, T_m, ok_p, ok_m, up_is_plus = sides
    drop_p, drop_m = _dominated(T_p, ok_p), _dominated(T_m, ok_m)
    return np.where(up_is_plus, drop_m, drop_p), np.where(up_is_plus, drop_p, drop_m)


def _implied_of(sides):
    T_p, T_m, ok_p, ok_m, _ = sides

    def top(T, ok):
        with np.errstate(invalid="ignore"):
            m = np.maximum(np.maximum(T[0], T[1]), np.maximum(T[2], T[3]))
            if T.shape[0] > 4:
                m = np.where(np.any(T[4:] > 0, axis=0), np.inf, m)
        return np.min(np.where(ok & ~np.isnan(m), m, np.inf), axis=1)

    return -top(T_m, ok_m), top(T_p, ok_p)


def reference(ca, cb, cc, lo, hi, b_lo, b_hi, c_lo, c_hi):
    """(drop_lo, drop_hi, a_lo, a_hi) of the numpy version."""
    sides = _sides(ca, cb, cc, lo, hi, _test_vectors(b_lo, b_hi, c_lo, c_hi))
    return _dominated_of(sides) + _implied_of(sides)


# ------------------------------------------------------------------------- random rows
def _values(rng, shape, specials, p):
    """Small dyadic values (many exact ties), a share p of them replaced by ``specials``."""
    x = rng.integers(-8, 9, size=shape) / 4.0
    x = np.where(rng.random(shape) < 0.2, x * rng.normal(size=shape), x)
    pick = rng.random(shape) < p
    return np.where(pick, rng.choice(np.array(specials), size=shape), x)


def random_case(rng, K, m):
    ca = _values(rng, (K, m), [0.0, -0.0, 1e-13, -1e-13, 1e-11, np.nan, np.inf], 0.15)
    cb = _values(rng, (K, m), [0.0, -0.0, 1e3, -1e13, np.nan, np.inf], 0.1)
    cc = _values(rng, (K, m), [0.0, -0.0, 1e-300, np.inf], 0.1)
    lo = _values(rng, (K, m), [-np.inf, np.inf, 0.0, -0.0, np.nan, -1e300], 0.3)
    hi = _values(rng, (K, m), [np.inf, -np.inf, 0.0, -0.0, np.nan, 1e300], 0.3)
    if m > 1:  # ties: copies of other rows of the point, some scaled by powers of two
        for _ in range(m):
            i, j = rng.integers(m, size=2)
            scale = 2.0 ** rng.integers(-2, 3) if rng.random() < 0.5 else 1.0
            for x in (ca, cb, cc, lo, hi):
                x[:, i] = x[:, j] * (scale if x is not lo and x is not hi else 1.0)
            if scale != 1.0:
                lo[:, i], hi[:, i] = lo[:, j] * scale, hi[:, j] * scale
    box = []
    for special in ([-np.inf, np.nan, 0.0, -0.0, -1e300], [np.inf, np.nan, 0.0, 1e300]):
        for _ in range(2):
            box.append(_values(rng, (K,), special, rng.choice([0.0, 0.1, 0.5, 1.0])))
    b_lo, c_lo, b_hi, c_hi = box
    if rng.random() < 0.5:  # a plausible box: b >= 0, c >= 0, some ends infinite
        b_lo, c_lo = np.where(rng.random(K) < 0.9, 0.0, b_lo), np.zeros(K)
        b_hi = np.abs(b_hi)
    return ca, cb, cc, lo, hi, b_lo, b_hi, c_lo, c_hi


def assert_same(args):
    d_lo, d_hi, a_lo, a_hi = reference(*args)
    n_lo, n_hi = rows.dominated_sides(*args)
    i_lo, i_hi = rows.implied_a_bounds(*args)
    assert n_lo.dtype == bool and n_hi.dtype == bool
    np.testing.assert_array_equal(n_lo, d_lo)
    np.testing.assert_array_equal(n_hi, d_hi)
    # to the bit, signed zeros and infinities included (the bounds are never NaN)
    assert i_lo.shape == a_lo.shape and i_hi.shape == a_hi.shape
    assert np.array_equal(i_lo.view(np.int64), a_lo.view(np.int64))
    assert np.array_equal(i_hi.view(np.int64), a_hi.view(np.int64))
    # reduce_pointwise's single call gives the same as the two public ones
    r_lo, r_hi, r_alo, r_ahi = rows._reduce(*args, True)
    np.testing.assert_array_equal(r_lo, d_lo)
    np.testing.assert_array_equal(r_hi, d_hi)
    assert np.array_equal(r_alo.view(np.int64), a_lo.view(np.int64))
    assert np.array_equal(r_ahi.view(np.int64), a_hi.view(np.int64))
    return d_lo | d_hi


@pytest.mark.parametrize("K, m", [(1, 1), (1, 6), (5, 1), (2, 2), (40, 6), (300, 12), (64, 30),
                                  (5000, 6)])
def test_the_kernel_matches_the_numpy_reduction(K, m):
    rng = np.random.default_rng(1000 * K + m)
    dropped = 0
    for _ in range(40 if K * m < 1000 else 4):
        dropped += assert_same(random_case(rng, K, m)).sum()
    assert m == 1 or dropped > 0  # the cases exercise the domination


def test_dominated_sides_with_finite_rows_and_boxes():
    """The ordinary case of the planner: finite boxes, rows that dominate one another."""
    rng = np.random.default_rng(7)
    for K, m in ((1, 1), (1, 6), (200, 6), (200, 12), (50, 30)):
        ca = rng.normal(size=(K, m))
        cb, cc = rng.normal(size=(K, m)), rng.normal(size=(K, m))
        hi = np.abs(rng.normal(size=(K, m))) + 0.1
        lo = -hi * rng.choice([1.0, 0.5, 2.0], size=(K, m))
        b_hi = np.abs(rng.normal(size=K)) + 0.1
        args = (ca, cb, cc, lo, hi, np.zeros(K), b_hi, np.zeros(K), np.sqrt(b_hi))
        assert_same(args)
        assert_same(args[:5] + (np.zeros(K), np.full(K, np.inf), np.zeros(K), np.full(K, np.inf)))


def test_ties_keep_the_first_row():
    K = 3
    ca = np.array([[1.0, 2.0, 1.0, -1.0]] * K)
    cb = np.array([[0.5, 1.0, 0.5, -0.5]] * K)
    cc = np.zeros((K, 4))
    lo, hi = np.full((K, 4), -1.0), np.full((K, 4), 1.0)
    lo[:, 1], hi[:, 1] = -2.0, 2.0  # row 1 = 2 x row 0; row 3 = -row 0; row 2 = row 0
    args = (ca, cb, cc, lo, hi, np.zeros(K), np.ones(K), np.zeros(K), np.ones(K))
    assert_same(args)
    d_lo, d_hi = rows.dominated_sides(*args)
    assert not d_lo[:, 0].any() and not d_hi[:, 0].any()
    assert d_lo[:, 1:].all() and d_hi[:, 1:].all()


def test_edge_shapes_and_inputs():
    rng = np.random.default_rng(3)
    # no points; broadcast and read-only inputs; integer coefficients
    assert_same(tuple(np.empty((0, 4)) for _ in range(5)) + tuple(np.empty(0) for _ in range(4)))
    ca, cb, cc, lo, hi, *box = random_case(rng, 20, 6)
    assert_same((ca, cb, 0.0, -np.inf, hi, *box))
    assert_same((ca, cb, cc, lo, 1.0, *box))
    for x in (ca, cb, cc, lo, hi, *box):
        x.setflags(write=False)
    assert_same((ca, cb, cc, lo, hi, *box))
    assert_same((np.ones((4, 3), int), np.arange(12).reshape(4, 3), np.zeros((4, 3), int),
                 -np.ones((4, 3)), np.ones((4, 3)), np.zeros(4), np.ones(4), np.zeros(4),
                 np.ones(4)))
    # no rows: nothing dropped, no bound (the numpy version raised in np.min)
    empty = tuple(np.empty((3, 0)) for _ in range(5)) + tuple(np.zeros(3) for _ in range(4))
    d_lo, d_hi = rows.dominated_sides(*empty)
    a_lo, a_hi = rows.implied_a_bounds(*empty)
    assert d_lo.shape == d_hi.shape == (3, 0)
    assert np.all(a_lo == -np.inf) and np.all(a_hi == np.inf)
    # all rows unusable (ca == 0 or infinite bounds)
    K, m = 10, 5
    z = np.zeros((K, m))
    assert_same((z, z + 1, z, z - 1, z + 1, np.zeros(K), np.ones(K), np.zeros(K), np.ones(K)))
    assert_same((z + 1, z + 1, z, z - np.inf, z + np.inf, np.zeros(K), np.ones(K), np.zeros(K),
                 np.ones(K)))


def test_reduce_pointwise_of_a_plan_matches_the_numpy_reduction(monkeypatch):
    """The members' bounds after the pooled reduction of a plan (grid, midpoint and knot rows)
    are the same with the reference in place of the kernel."""
    from drake_topt import CartesianPath, Robot, plan

    def ref_reduce(ca, cb, cc, lo, hi, b_lo, b_hi, c_lo, c_hi, implied):
        out = reference(ca, cb, cc, lo, hi, b_lo, b_hi, c_lo, c_hi)
        return out if implied else out[:2] + (None, None)

    original = rows.reduce_pointwise
    calls = []

    def both(tp, members):
        members = list(members)
        start = [(np.array(m.lo, float), np.array(m.hi, float)) for m in members]
        with monkeypatch.context() as mp:
            mp.setattr(rows, "_reduce", ref_reduce)
            original(tp, members)
        expected = [(m.lo.copy(), m.hi.copy()) for m in members]
        for m, (lo, hi) in zip(members, start):
            m.lo, m.hi = lo, hi
        original(tp, members)
        for m, (lo, hi), (lo0, hi0) in zip(members, expected, start):
            assert np.array_equal(m.lo, lo) and np.array_equal(m.hi, hi)
            assert np.isfinite(lo).sum() < np.isfinite(lo0).sum()  # some sides dropped
            assert np.isfinite(hi).sum() < np.isfinite(hi0).sum()
        calls.append(len(members))

    monkeypatch.setattr(rows, "reduce_pointwise", both)
    robot = Robot.bundled("m16ib")
    cart, q0 = CartesianPath.default_for("m16ib")
    path = cart.to_joint_path(robot, q_seed=q0)[0]
    plan(robot, path, num_points=60)
    assert calls
