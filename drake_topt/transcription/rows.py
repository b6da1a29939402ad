"""Row builders that the constraint families share: sparse entries of rows at grid points and inside
segments, and the pooled reduction of the rows that other rows of the same point imply."""

from __future__ import annotations

import dataclasses
import math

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


def _reduce_points(ca, cb, cc, lo, hi, b_lo, b_hi, c_lo, c_hi, drop_lo, drop_hi, top_lo, top_hi,
                   a_lo, a_hi, mixed, implied):
    """The pointwise reduction, point by point (compiled by :func:`_kernel`).

    Rows ``lo <= ca A + cb B + cc C <= hi`` (K, m) on the boxes ``[b_lo, b_hi] x [c_lo, c_hi]``
    (K,). Each side with ca != 0 (relative to |cb| + |cc|) and a finite bound is ``+-A <= f(B, C)``,
    f affine, known by f . t at the test vectors t = (w, B, C) of the box (an affine g is <= 0
    on the box iff g . t <= 0 at every t): its 4 vertices (w = 1; B, C at the finite ends,
    0 where both are infinite) and the rays (w = 0) along the infinite ends, a ray present at
    every point (zero where that end is finite) when any point has it. A side is dropped
    (``drop_lo`` / ``drop_hi``) where another usable side of the same kind (``+A`` or ``-A``) is
    <= at every test vector and is not itself dominated back by it, or is and comes first. With
    ``implied``, ``top_hi`` / ``top_lo`` (K, m) get each usable side's maximum of f over the box
    for +A / -A (inf along a growing ray, for an unusable side and for NaN), ``a_hi`` /
    ``-a_lo`` (K,) their row minimum, and ``mixed[0]`` / ``mixed[1]`` is set where a row minimum
    is a zero that the row holds with both signs (whose sign numpy's reduction decides).
    """
    K, m = ca.shape
    inf = np.inf
    # the rays that some point has: B up, B down, C up, C down
    ray = np.zeros(4, np.bool_)
    for k in range(K):
        ray[0] |= not np.isfinite(b_hi[k])
        ray[1] |= not np.isfinite(b_lo[k])
        ray[2] |= not np.isfinite(c_hi[k])
        ray[3] |= not np.isfinite(c_lo[k])
    nt = 4
    for r in range(4):
        nt += ray[r]
    w = np.zeros(nt)
    tb = np.zeros(nt)
    tc = np.zeros(nt)
    w[:4] = 1.0
    Tp = np.empty((m, nt))  # f . t of the side bounding +A (plus) and -A (minus)
    Tm = np.empty((m, nt))
    okp = np.empty(m, np.bool_)
    okm = np.empty(m, np.bool_)
    up = np.empty(m, np.bool_)  # the plus side is the hi side
    drop = np.empty((2, m), np.bool_)
    for k in range(K):
        bl, bh, cl, ch = b_lo[k], b_hi[k], c_lo[k], c_hi[k]
        b1 = bl if np.isfinite(bl) else (bh if np.isfinite(bh) else 0.0)
        b2 = bh if np.isfinite(bh) else b1
        c1 = cl if np.isfinite(cl) else (ch if np.isfinite(ch) else 0.0)
        c2 = ch if np.isfinite(ch) else c1
        tb[0], tc[0], tb[1], tc[1], tb[2], tc[2], tb[3], tc[3] = b1, c1, b1, c2, b2, c1, b2, c2
        t = 4
        if ray[0]:
            tb[t] = 0.0 if np.isfinite(bh) else 1.0
            t += 1
        if ray[1]:
            tb[t] = 0.0 if np.isfinite(bl) else -1.0
            t += 1
        if ray[2]:
            tc[t] = 0.0 if np.isfinite(ch) else 1.0
            t += 1
        if ray[3]:
            tc[t] = 0.0 if np.isfinite(cl) else -1.0
        for i in range(m):
            a, b, c, low, high = ca[k, i], cb[k, i], cc[k, i], lo[k, i], hi[k, i]
            g = abs(a)
            s = abs(b) + abs(c)
            nonzero = g > 1e-12 * (1.0 if 1.0 > s else s)
            ok_hi = nonzero and np.isfinite(high)
            ok_lo = nonzero and np.isfinite(low)
            up[i] = a > 0
            okp[i], okm[i] = (ok_hi, ok_lo) if up[i] else (ok_lo, ok_hi)
            if nonzero:
                # hi side: ca A <= hi - cb B - cc C;  lo side: -ca A <= -lo + cb B + cc C
                sb, sc, fh, fl = b / g, c / g, high / g, -low / g
                for t in range(nt):
                    base = tb[t] * sb + tc[t] * sc
                    T_hi = fh * w[t] - base
                    T_lo = fl * w[t] + base
                    if up[i]:
                        Tp[i, t], Tm[i, t] = T_hi, T_lo
                    else:
                        Tp[i, t], Tm[i, t] = T_lo, T_hi
        for side in range(2):
            T, ok = (Tp, okp) if side == 0 else (Tm, okm)
            for i in range(m):
                dropped = False
                if ok[i]:
                    for j in range(m):
                        if j == i or not ok[j]:
                            continue
                        below = True  # j <= i everywhere
                        for t in range(nt):
                            if not T[j, t] <= T[i, t]:
                                below = False
                                break
                        if not below:
                            continue
                        if j < i:
                            dropped = True
                            break
                        above = True  # i <= j everywhere too: i, the first, is kept
                        for t in range(nt):
                            if not T[i, t] <= T[j, t]:
                                above = False
                                break
                        if not above:
                            dropped = True
                            break
                drop[side, i] = dropped
            if implied:
                top = top_hi if side == 0 else top_lo
                best = inf
                zero_pos = zero_neg = False
                for i in range(m):
                    v = inf
                    if ok[i]:
                        # np.maximum: NaN if either is, else the larger, the second if equal
                        x, y = T[i, 0], T[i, 1]
                        v01 = x if (x > y or x != x) else y
                        x, y = T[i, 2], T[i, 3]
                        v23 = x if (x > y or x != x) else y
                        v = v01 if (v01 > v23 or v01 != v01) else v23
                        for t in range(4, nt):
                            if T[i, t] > 0:  # a ray along which f grows: unbounded
                                v = inf
                        if v != v:
                            v = inf
                    top[k, i] = v
                    if v < best:
                        best = v
                    if v == 0.0:
                        if math.copysign(1.0, v) < 0.0:
                            zero_neg = True
                        else:
                            zero_pos = True
                if best == 0.0 and zero_pos and zero_neg:
                    mixed[side] = True
                if side == 0:
                    a_hi[k] = best
                else:
                    a_lo[k] = -best
        for i in range(m):
            drop_hi[k, i] = drop[0, i] if up[i] else drop[1, i]
            drop_lo[k, i] = drop[1, i] if up[i] else drop[0, i]


_KERNEL = []


def _kernel():
    """:func:`_reduce_points` compiled by Numba with one signature, cached next to this file
    (or in Numba's user cache) like :mod:`drake_topt._rnea_kernel`."""
    if not _KERNEL:
        from numba import njit, types

        f8 = types.float64
        rows, box = (types.Array(f8, d, "C", readonly=True) for d in (2, 1))
        flags = types.Array(types.boolean, 2, "C")
        jit = dict(cache=True, error_model="numpy")
        _KERNEL.append(njit(types.void(rows, rows, rows, rows, rows, box, box, box, box, flags,
                                       flags, f8[:, ::1], f8[:, ::1], f8[::1], f8[::1],
                                       types.boolean[::1], types.boolean),
                            **jit)(_reduce_points))
    return _KERNEL[0]


def _reduce(ca, cb, cc, lo, hi, b_lo, b_hi, c_lo, c_hi, implied):
    """(drop_lo, drop_hi, a_lo, a_hi) of :func:`dominated_sides` and :func:`implied_a_bounds`
    (a_lo, a_hi None without ``implied``)."""
    ca, cb, cc, lo, hi = (np.ascontiguousarray(x) for x in np.broadcast_arrays(
        *(np.asarray(x, float) for x in (ca, cb, cc, lo, hi))))
    K, m = ca.shape
    box = [np.ascontiguousarray(np.broadcast_to(np.asarray(x, float), (K,)))
           for x in (b_lo, b_hi, c_lo, c_hi)]
    drop_lo, drop_hi = np.empty((K, m), bool), np.empty((K, m), bool)
    n = K if implied else 0
    top_lo, top_hi, a_lo, a_hi = np.empty((n, m)), np.empty((n, m)), np.empty(n), np.empty(n)
    mixed = np.zeros(2, bool)
    _kernel()(ca, cb, cc, lo, hi, *box, drop_lo, drop_hi, top_lo, top_hi, a_lo, a_hi, mixed,
              implied)
    if not implied:
        return drop_lo, drop_hi, None, None
    # a zero minimum held with both signs: the sign numpy's reduction gives
    if mixed[0]:
        a_hi = np.min(top_hi, axis=1)
    if mixed[1]:
        a_lo = -np.min(top_lo, axis=1)
    return drop_lo, drop_hi, a_lo, a_hi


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
    return _reduce(ca, cb, cc, lo, hi, b_lo, b_hi, c_lo, c_hi, False)[:2]


def implied_a_bounds(ca, cb, cc, lo, hi, b_lo, b_hi, c_lo, c_hi):
    """Bounds (a_lo, a_hi), shape (K,), on A that rows ``lo <= ca A + cb B + cc C <= hi`` imply on
    the (B, C) box (infinite where none)."""
    return _reduce(ca, cb, cc, lo, hi, b_lo, b_hi, c_lo, c_hi, True)[2:]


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
    d_lo, d_hi, a_lo, a_hi = _reduce(ca, cb, cc, LO, HI, b_lo, b_hi, c_lo, c_hi, True)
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
            take = np.flatnonzero(keep[r])
            row = np.cumsum(keep) - 1
            A = sp.csc_matrix((v.take(take), (row.take(r.take(take)), c.take(take))),
                              shape=(int(np.count_nonzero(keep)), width))
        else:
            A = sp.csc_matrix(sp.csr_matrix(mem.A)[keep])
        mem.binding.evaluator().UpdateCoefficients(A, mem.lo[keep], mem.hi[keep])
        tp.record_rows(mem.binding, A, mem.lo[keep], mem.hi[keep])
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
    placeholder = sp.csc_matrix((1, width))
    binding = tp.prog.AddLinearConstraint(placeholder, np.full(1, -np.inf), np.full(1, np.inf),
                                          tp.x[:width])
    tp.linear_bindings.append(binding)
    tp.record_rows(binding, placeholder, -np.inf, np.inf)
    tp.add_pointwise_rows(PointwiseRows(binding, None, lo, hi, grid, mid, done=done, knots=knots,
                                        triplets=(r, c, v, num_rows, width)))
