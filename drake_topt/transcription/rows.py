"""Row builders that the constraint families share: sparse entries of rows at grid points and inside
segments, and the pooled reduction of the rows that other rows of the same point imply."""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["pointwise_entries", "segment_entries", "lerp", "PointwiseRows", "reduce_pointwise",
           "dominated_sides", "implied_a_bounds", "add_pointwise_family_rows"]


def pointwise_entries(tp, row0, coef_a, coef_b, coef_c):
    """Sparse entries of rows ``sum_x coef_x[k, i] x_k`` for every grid point k and column i.

    ``coef_*`` have shape (N, m) (or None); row ``row0 + k m + i``.
    """
    N, m = np.shape(next(c for c in (coef_a, coef_b, coef_c) if c is not None))
    rows = row0 + np.arange(N * m).reshape(N, m)
    k = np.arange(N)[:, None]
    entries = []
    for block, coef in ((tp.A, coef_a), (tp.B, coef_b), (tp.C, coef_c)):
        if coef is not None:
            entries.append((rows, np.broadcast_to(tp.col(block, k), (N, m)), coef))
    return entries


def segment_entries(tp, rows, seg, theta, coef_a, coef_b, coef_c):
    """Sparse entries of rows evaluated inside segments, at s_j + theta ds_j.

    Uses the collocation's own interpolants: a linear, b quadratic with b' = 2a, so
    a = (1 - theta) a_j + theta a_{j+1} and
    b = b_j + ds_j ((2 theta - theta^2) a_j + theta^2 a_{j+1}); c is interpolated linearly.
    All arguments broadcast to one shape (rows, segment indices j, theta, coefficients).
    """
    rows, seg, theta = np.broadcast_arrays(rows, seg, theta)
    ds = tp.grid.ds[seg]
    entries = []
    shape = rows.shape

    def put(block, idx, coef):
        coef = np.asarray(coef)
        entries.append((rows, tp.col(block, idx),
                        coef if coef.shape == shape else np.broadcast_to(coef, shape)))

    if coef_a is not None:
        put(tp.A, seg, (1.0 - theta) * coef_a)
        put(tp.A, seg + 1, theta * coef_a)
    if coef_b is not None:
        put(tp.B, seg, coef_b)
        put(tp.A, seg, ds * (2.0 * theta - theta**2) * coef_b)
        put(tp.A, seg + 1, ds * theta**2 * coef_b)
    if coef_c is not None:
        put(tp.C, seg, (1.0 - theta) * coef_c)
        put(tp.C, seg + 1, theta * coef_c)
    return entries


def lerp(x, seg, theta):
    """Linear interpolation of grid values x (N, ...) inside segments ``seg`` at ``theta``."""
    theta = np.asarray(theta)
    return (1.0 - theta) * x[seg] + theta * x[seg + 1]


def _test_vectors(b_lo, b_hi, c_lo, c_hi):
    """(w, B, C) test vectors of the box [b_lo, b_hi] x [c_lo, c_hi] (shape (K,) each, possibly
    infinite), shape (K, 4 + r, 3): its vertices (w = 1, repeated where fewer than 4) and r <= 4
    rays (w = 0, zero where a point has fewer), so that an affine f0 + fB B + fC C is <= 0 on the
    box iff (f0, fB, fC) . t <= 0 for every test vector t."""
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
    t = t[:4] + [v for v in t[4:] if np.any(v[1]) or np.any(v[2])]  # rays that are not all zero
    return np.stack([np.stack(v, axis=-1) for v in t], axis=1)


def _sides(ca, cb, cc, lo, hi, tests):
    """Both sides of ``lo <= ca A + cb B + cc C <= hi`` as ``+-A <= f(B, C)``, by sign.

    Returns (T_plus, T_minus, ok_plus, ok_minus, up_is_plus): T_* shape (T, K, m) is f . t at the
    test vectors (test vector first, so that the reductions over them run over contiguous (K, m)
    slices) for the side bounding A from above (plus) and from below (minus); ok_* where that
    side is usable (ca != 0, finite bound); up_is_plus where the plus side is the ``hi`` side.
    """
    ca, cb, cc, lo, hi = np.broadcast_arrays(*(np.asarray(x, float) for x in (ca, cb, cc, lo, hi)))
    up_is_plus = ca > 0
    g = np.abs(ca)
    nonzero = g > 1e-12 * np.maximum(1.0, np.abs(cb) + np.abs(cc))
    scale = np.where(nonzero, g, 1.0)
    # hi side: ca A <= hi - cb B - cc C;  lo side: -ca A <= -lo + cb B + cc C.
    w, tb, tc = (np.ascontiguousarray(tests[:, :, x].T)[:, :, None] for x in range(3))  # (T, K, 1)
    with np.errstate(invalid="ignore"):
        sb, sc = cb / scale, cc / scale
        base = tb * sb + tc * sc
        T_hi = (hi / scale) * w - base
        T_lo = (-lo / scale) * w + base
    ok_hi = nonzero & np.isfinite(hi)
    ok_lo = nonzero & np.isfinite(lo)
    return (np.where(up_is_plus, T_hi, T_lo), np.where(up_is_plus, T_lo, T_hi),
            np.where(up_is_plus, ok_hi, ok_lo), np.where(up_is_plus, ok_lo, ok_hi), up_is_plus)


def _dominated(T, ok):
    """Sides (K, m) that another usable side of the same group lies below everywhere (T of
    shape (T, K, m), :func:`_sides`)."""
    m = T.shape[2]
    dom = ok[:, :, None] & ok[:, None, :] & ~np.eye(m, dtype=bool)[None]  # dom[k, j, i]: j below i
    with np.errstate(invalid="ignore"):
        for x in T:
            dom &= x[:, :, None] <= x[:, None, :]
    equal = dom & dom.transpose(0, 2, 1)
    j_first = np.arange(m)[:, None] < np.arange(m)[None, :]
    return np.any(dom & (~equal | j_first[None]), axis=1)


def dominated_sides(ca, cb, cc, lo, hi, b_lo, b_hi, c_lo, c_hi):
    """Sides of the rows ``lo <= ca A + cb B + cc C <= hi`` that the other rows at the same point imply.

    At each point k there are m rows (shape (K, m) arrays) in the same three quantities
    (A, B, C) = (s'', s'^2, s') -- at a grid point the variables themselves, inside a segment the
    collocation's interpolants, which are the same combination of variables for every row of the
    point. Every side with ca != 0 is a bound on A, ``A <= f(B, C)`` or ``-A <= f(B, C)``, with f
    affine. A side is redundant where another side of the same kind has f' <= f everywhere on the
    box ``b_lo <= B <= b_hi``, ``c_lo <= C <= c_hi`` (shape (K,) each, possibly infinite), which
    the program's other constraints imply: then dropping it leaves the feasible set unchanged.
    Among sides that dominate each other only the first is kept, so a kept side dominates every
    dropped one (domination is transitive).

    Returns:
        (drop_lo, drop_hi): shape (K, m) bool.
    """
    return _dominated_of(_sides(ca, cb, cc, lo, hi, _test_vectors(b_lo, b_hi, c_lo, c_hi)))


def _dominated_of(sides):
    T_p, T_m, ok_p, ok_m, up_is_plus = sides
    drop_p, drop_m = _dominated(T_p, ok_p), _dominated(T_m, ok_m)
    return np.where(up_is_plus, drop_m, drop_p), np.where(up_is_plus, drop_p, drop_m)


def implied_a_bounds(ca, cb, cc, lo, hi, b_lo, b_hi, c_lo, c_hi):
    """Bounds (a_lo, a_hi), shape (K,), on A that rows ``lo <= ca A + cb B + cc C <= hi`` imply on
    the (B, C) box (infinite where none)."""
    return _implied_of(_sides(ca, cb, cc, lo, hi, _test_vectors(b_lo, b_hi, c_lo, c_hi)))


def _implied_of(sides):
    T_p, T_m, ok_p, ok_m, _ = sides

    def top(T, ok):
        with np.errstate(invalid="ignore"):
            m = np.maximum(np.maximum(T[0], T[1]), np.maximum(T[2], T[3]))  # the vertices
            if T.shape[0] > 4:  # a ray along which f grows: unbounded
                m = np.where(np.any(T[4:] > 0, axis=0), np.inf, m)
        return np.min(np.where(ok & ~np.isnan(m), m, np.inf), axis=1)

    return -top(T_m, ok_m), top(T_p, ok_p)


@dataclasses.dataclass(eq=False)
class PointwiseRows:
    """One family's rows ``lo <= ca A + cb B + cc C <= hi`` for the pooled reduction
    (:func:`reduce_pointwise`).

    Rows ``[0, N m)`` are the grid rows (point k, column i at ``k m + i``), rows
    ``[N m, (2N - 1) m)`` the segment-midpoint rows when ``mid`` is given (with the collocation's
    interpolants: A = (a_j + a_{j+1}) / 2, B = b(midpoint), C = (c_j + c_{j+1}) / 2); any later
    rows are kept as they are.

    Attributes:
        binding: the ``LinearConstraint`` binding that holds the rows kept after the reduction
            (its variables are the columns of the rows).
        A, lo, hi: the rows (sparse, or None when given as ``triplets``) and their bounds.
        grid: ``(ca, cb, cc)`` shape (N, m) each (``cc`` may be None) of the grid rows.
        mid: the same, shape (N - 1, m), of the midpoint rows, or None.
        knots: the rows at the path's breaks inside segments (:class:`KnotRows`), or None.
        done: called with the number of rows kept, after the binding is updated.
        triplets: ``(rows, cols, values, num_rows, num_cols)`` of the rows when ``A`` is None
            (:func:`add_pointwise_family_rows`).
    """

    binding: object
    A: object
    lo: np.ndarray
    hi: np.ndarray
    grid: tuple
    mid: tuple | None = None
    done: object = None
    knots: "KnotRows | None" = None
    triplets: tuple | None = None


@dataclasses.dataclass(eq=False)
class KnotRows:
    """A family's rows at the K path breaks inside segments, for the pooled reduction: rows
    ``[row0, row0 + K m)`` (knot k, column i at ``row0 + k m + i``), in the collocation's
    interpolants at s_j + theta ds_j: A and B as in :func:`segment_entries`, and
    C = wc0 c_j + wc1 c_{j+1} (linear, or sqrt(distance) times the moving end's c in a segment that
    starts or ends at rest).

    Attributes:
        row0: the first knot row.
        seg, theta, wc0, wc1: shape (K,) each.
        coef: ``(ca, cb, cc)`` shape (K, m) each (``cc`` may be None).
    """

    row0: int
    seg: np.ndarray
    theta: np.ndarray
    wc0: np.ndarray
    wc1: np.ndarray
    coef: tuple


def _block_of(mem, which):
    return mem.knots.coef if which == "knots" else getattr(mem, which)


def _pool(members, which):
    """Stack the members' coefficient blocks along the joint axis (cc None -> 0)."""
    blocks = [_block_of(m, which) for m in members]
    ca = np.concatenate([b[0] for b in blocks], axis=1)
    cb = np.concatenate([b[1] for b in blocks], axis=1)
    cc = np.concatenate([np.zeros_like(b[0]) if b[2] is None else b[2] for b in blocks], axis=1)
    return ca, cb, cc


def _split_apply(members, which, offset, drop_lo, drop_hi, lo_all, hi_all):
    """Set the dropped sides of the pooled block ``which`` to -inf / inf in each member's lo/hi."""
    col = 0
    for mem, lo, hi in zip(members, lo_all, hi_all):
        K, m = _block_of(mem, which)[0].shape
        r = slice(*offset(mem, K, m))
        mem.lo[r] = np.where(drop_lo[:, col:col + m], -np.inf, lo).ravel()
        mem.hi[r] = np.where(drop_hi[:, col:col + m], np.inf, hi).ravel()
        col += m


def reduce_pointwise(tp, members) -> None:
    """Leave out the sides of the members' grid and midpoint rows that the other rows of the same
    point imply, pooled over all members (torque, motor torque, acceleration, ...: all of them
    bound the same (A, B, C) at a point), and update each member's binding.

    The box of (B, C) is the one the program's bounds, speed limits and cones c^2 <= b imply
    (see :func:`dominated_sides`); at the midpoints B is bounded through (8) with the bounds on
    A that the grid rows imply. The feasible set is unchanged.
    """
    members = list(members)
    if not members:
        return
    N = tp.N
    b_lo, b_hi = tp.b_lower, tp.b_upper
    c_lo = tp.c_lower
    c_hi = np.where(tp.cone_points, np.sqrt(b_hi), tp.c_upper)
    for mem in members:
        mem.lo, mem.hi = np.array(mem.lo, float), np.array(mem.hi, float)

    def block(mem, K, first):
        m = mem.grid[0].shape[1]
        r0 = 0 if first else N * m
        return (mem.lo[r0:r0 + K * m].reshape(K, m), mem.hi[r0:r0 + K * m].reshape(K, m))

    # grid points
    ca, cb, cc = _pool(members, "grid")
    lo_g = [block(m, N, True)[0] for m in members]
    hi_g = [block(m, N, True)[1] for m in members]
    LO, HI = np.concatenate(lo_g, axis=1), np.concatenate(hi_g, axis=1)
    sides = _sides(ca, cb, cc, LO, HI, _test_vectors(b_lo, b_hi, c_lo, c_hi))  # computed once
    a_lo, a_hi = _implied_of(sides)
    d_lo, d_hi = _dominated_of(sides)
    _split_apply(members, "grid", lambda mem, K, m: (0, K * m), d_lo, d_hi, lo_g, hi_g)

    # midpoints
    with_mid = [m for m in members if m.mid is not None]
    if with_mid:
        ds = tp.grid.ds
        with np.errstate(invalid="ignore"):
            bm_lo = 0.5 * (b_lo[:-1] + b_lo[1:]) + 0.25 * ds * (a_lo[:-1] - a_hi[1:])
            bm_hi = np.minimum(tp.b_upper_mid, 0.5 * (b_hi[:-1] + b_hi[1:])
                               + 0.25 * ds * (a_hi[:-1] - a_lo[1:]))
        bm_lo = np.where(np.isnan(bm_lo), -np.inf, bm_lo)
        bm_hi = np.where(np.isnan(bm_hi), np.inf, bm_hi)
        cm_lo, cm_hi = 0.5 * (c_lo[:-1] + c_lo[1:]), 0.5 * (c_hi[:-1] + c_hi[1:])
        ca, cb, cc = _pool(with_mid, "mid")
        lo_m = [block(m, N - 1, False)[0] for m in with_mid]
        hi_m = [block(m, N - 1, False)[1] for m in with_mid]
        LO, HI = np.concatenate(lo_m, axis=1), np.concatenate(hi_m, axis=1)
        d_lo, d_hi = dominated_sides(ca, cb, cc, LO, HI, bm_lo, bm_hi, cm_lo, cm_hi)
        _split_apply(with_mid, "mid", lambda mem, K, m: (N * m, N * m + K * m), d_lo, d_hi,
                     lo_m, hi_m)

    # the path's breaks inside segments (every member with knot rows has the same knots)
    with_knots = [m for m in members if m.knots is not None and m.knots.seg.size]
    if with_knots:
        # The knots are the same for every member; C only matters for rows with a C term, and
        # those all define it alike (the torque rows, sqrt(distance) weights next to a rest end).
        with_c = [m.knots for m in with_knots if m.knots.coef[2] is not None]
        for other in with_c[1:]:
            if not (np.array_equal(other.wc0, with_c[0].wc0)
                    and np.array_equal(other.wc1, with_c[0].wc1)):
                raise ValueError("knot rows with a C term must use the same C interpolation")
        kn = with_c[0] if with_c else with_knots[0].knots
        j, th = kn.seg, kn.theta
        dsj = tp.grid.ds[j]
        with np.errstate(invalid="ignore"):
            # B = b_j + ds ((2 th - th^2) a_j + th^2 a_{j+1}) = b_{j+1} - ds ((1 - th)^2 a_j
            # + (1 - th^2) a_{j+1}), with the bounds on a that the grid rows imply
            p0, p1, q0, q1 = 2 * th - th**2, th**2, (1 - th)**2, 1 - th**2
            bk_lo = np.fmax(b_lo[j] + dsj * (p0 * a_lo[j] + p1 * a_lo[j + 1]),
                            b_lo[j + 1] - dsj * (q0 * a_hi[j] + q1 * a_hi[j + 1]))
            bk_hi = np.fmin(b_hi[j] + dsj * (p0 * a_hi[j] + p1 * a_hi[j + 1]),
                            b_hi[j + 1] - dsj * (q0 * a_lo[j] + q1 * a_lo[j + 1]))
            ck_lo = kn.wc0 * c_lo[j] + kn.wc1 * c_lo[j + 1]
            ck_hi = kn.wc0 * c_hi[j] + kn.wc1 * c_hi[j + 1]
        bk_lo = np.where(np.isnan(bk_lo), -np.inf, bk_lo)
        bk_hi = np.where(np.isnan(bk_hi), np.inf, bk_hi)
        ck_lo = np.where(np.isnan(ck_lo), -np.inf, ck_lo)
        ck_hi = np.where(np.isnan(ck_hi), np.inf, ck_hi)
        ca, cb, cc = _pool(with_knots, "knots")

        def knot_rows(mem):
            K, m = mem.knots.coef[0].shape
            return mem.knots.row0, mem.knots.row0 + K * m

        lo_k = [m.lo[slice(*knot_rows(m))].reshape(m.knots.coef[0].shape) for m in with_knots]
        hi_k = [m.hi[slice(*knot_rows(m))].reshape(m.knots.coef[0].shape) for m in with_knots]
        LO, HI = np.concatenate(lo_k, axis=1), np.concatenate(hi_k, axis=1)
        d_lo, d_hi = dominated_sides(ca, cb, cc, LO, HI, bk_lo, bk_hi, ck_lo, ck_hi)
        _split_apply(with_knots, "knots", lambda mem, K, m: knot_rows(mem), d_lo, d_hi, lo_k,
                     hi_k)

    import scipy.sparse as sp

    for mem in members:
        keep = np.isfinite(mem.lo) | np.isfinite(mem.hi)
        if mem.A is None:  # rows given as triplets: the kept ones, renumbered
            r, c, v, num_rows, width = mem.triplets
            take = keep[r]
            row = np.cumsum(keep) - 1
            A = sp.csc_matrix((v[take], (row[r[take]], c[take])),
                              shape=(int(np.count_nonzero(keep)), width))
        else:
            A = sp.csc_matrix(sp.csr_matrix(mem.A)[keep])
        mem.binding.evaluator().UpdateCoefficients(A, mem.lo[keep], mem.hi[keep])
        if mem.done is not None:
            mem.done(int(keep.sum()))


def add_pointwise_family_rows(tp, family, num_rows, entries, lo, hi, grid, mid,
                              knots=None) -> None:
    """Add a family's rows ``lo <= A x <= hi`` (from ``entries``, blocks of ``lo`` / ``hi``) and
    register them for the pooled reduction; ``family.num_rows`` counts the rows kept.

    The binding is added now, in its place among the program's constraints, and takes its rows
    in :meth:`~drake_topt.transcription.program.TranscriptionProgram.finalize` (the reduced ones:
    about a quarter; before, it holds none).

    ``grid`` / ``mid``: the (ca, cb, cc) coefficients of the grid and midpoint rows, ``knots`` the
    :class:`KnotRows` (see :class:`PointwiseRows`)."""
    lo, hi = np.concatenate(lo), np.concatenate(hi)
    family.num_rows = int(lo.size)
    done = lambda k: setattr(family, "num_rows", k)  # noqa: E731
    # The binding takes its rows in finalize(), after the reduction: Drake then converts only the
    # rows kept (about a quarter), and the complete matrix is never assembled.
    import scipy.sparse as sp

    r, c, v = tp.triplets(entries)
    width = int(c.max()) + 1 if c.size else 1  # the prefix of x the rows use
    # (a placeholder row that holds nothing: without rows Drake would make it an equality)
    binding = tp.prog.AddLinearConstraint(sp.csc_matrix((1, width)), np.full(1, -np.inf),
                                          np.full(1, np.inf), tp.x[:width])
    tp.linear_bindings.append(binding)
    tp.add_pointwise_rows(PointwiseRows(binding, None, lo, hi, grid, mid, done=done, knots=knots,
                                        triplets=(r, c, v, num_rows, width)))
