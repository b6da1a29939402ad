"""A prediction of the time-optimal profile by forward and backward integration, for the row screen.

The row screen (:mod:`drake_topt.transcription.screening`) solves with the rows that can bind at a
prediction of the optimum and puts back every dropped row that the solution violates, so the
answer is the complete program's whatever the prediction; a good prediction only makes the first
screened solve the last. For a time-optimal program (no jerk penalty, not a duration's) the
optimum is the classical bang-bang profile of the numerical integration method (Bobrow, Dubowsky
and Gibson 1985; Pfeiffer and Johanni 1987; the reachability passes of TOPP-RA): the largest
s'^2 that can be reached from the start with the largest s'' and left toward the end with the
smallest, under the maximum velocity curve. This module computes that profile on the program's
own grid from the pointwise rows of its families at the grid points
(``lo <= ca s'' + cb s'^2 + cc s' <= hi`` with s' = sqrt(s'^2), the rows after the pooled
reduction, with their margins) and the bounds on b = s'^2 that the program records (speed
limits), in one compiled pass: a median 0.13, 0.24 and 0.9 ms at N = 50, 200 and 1200 on the
benchmark paths, against a solve of the coarse program
(:func:`~drake_topt.transcription.screening.coarse_prediction`) that costs more than the rows it
saves below a few hundred points.

Each step is the collocation (8), b_{k+1} - b_k = ds_k (a_k + a_{k+1}), with the far end's s''
found by fixed-point sweeps from Euler's step; the maximum velocity curve is the end of the first
interval of b, from a point's lowest b up, at which its s'' interval is not empty (a scan, then
bisection: with viscous friction the feasible speeds at a point need not be one interval). The prediction is the collocated optimum to O(ds) (the
switching points and the rows between the grid points are the solver's), which the screen's
margin and its shifted copies of the prediction cover; where it is poorer the screen only needs
another solve.
"""

from __future__ import annotations

import numpy as np

__all__ = ["integration_prediction"]

#: Bisection steps of the maximum velocity curve (relative resolution 2^-48 of the bracket) ...
MVC_BISECTIONS = 48
#: ... after a scan of this many steps up to a finite bound on b.
MVC_SCAN = 16
#: Fixed-point sweeps of each integration step's trapezoid (0: Euler steps).
TRAPEZOID_ITERATIONS = 2
#: Largest b = s'^2 searched where nothing bounds it (1/s^2).
B_CAP = 1e12


def _interval(ca, cb, cc, lo, hi, k, b):
    """The s'' interval (a_lo, a_hi) that the rows of point ``k`` allow at s'^2 = ``b``
    (a_lo > a_hi: none)."""
    c = np.sqrt(max(b, 0.0))
    a_lo, a_hi = -np.inf, np.inf
    for i in range(ca.shape[1]):
        x = ca[k, i]
        r = cb[k, i] * b + cc[k, i] * c
        lo_i, hi_i = lo[k, i] - r, hi[k, i] - r  # lo_i <= x a <= hi_i
        if abs(x) > 1e-12 * (abs(cb[k, i]) + abs(cc[k, i])) and x != 0.0:
            if x > 0.0:
                a_lo = max(a_lo, lo_i / x)
                a_hi = min(a_hi, hi_i / x)
            else:
                a_lo = max(a_lo, hi_i / x)
                a_hi = min(a_hi, lo_i / x)
        elif lo_i > 0.0 or hi_i < 0.0:
            return np.inf, -np.inf
    return a_lo, a_hi


def _feasible(ca, cb, cc, lo, hi, k, b):
    a_lo, a_hi = _nb_interval(ca, cb, cc, lo, hi, k, b)
    return a_lo <= a_hi


def _curve(ca, cb, cc, lo, hi, b_lower, b_upper, mvc):
    """The maximum velocity curve: ``mvc`` (N,) gets, at each point, the end of the first
    interval of b (from the point's lowest b up, at most its upper bound or :data:`B_CAP`) at
    which its s'' interval is not empty; returns False where the lowest b admits none."""
    N = ca.shape[0]
    for k in range(N):
        lo_b = max(b_lower[k], 0.0)
        if not _nb_feasible(ca, cb, cc, lo, hi, k, lo_b):
            return False
        top = b_upper[k] if np.isfinite(b_upper[k]) else B_CAP
        # Bracket the curve from below (the feasible b need not be one interval: with viscous
        # friction two rows can leave [0, r1] and [r2, inf)): MVC_SCAN steps up to a finite
        # bound, else by factors of 4 up to B_CAP; the first infeasible step ends the bracket.
        good, bad = lo_b, -1.0
        if np.isfinite(b_upper[k]):
            for j in range(1, MVC_SCAN + 1):
                x = lo_b + (top - lo_b) * j / MVC_SCAN
                if not _nb_feasible(ca, cb, cc, lo, hi, k, x):
                    bad = x
                    break
                good = x
        else:
            x = max(1.0, 2.0 * lo_b)
            while x < B_CAP:
                if not _nb_feasible(ca, cb, cc, lo, hi, k, x):
                    bad = x
                    break
                good, x = x, 4.0 * x
            if bad < 0.0:
                if _nb_feasible(ca, cb, cc, lo, hi, k, B_CAP):
                    good = B_CAP
                else:
                    bad = B_CAP
        if bad < 0.0:  # feasible up to the bound
            mvc[k] = good
            continue
        for _ in range(MVC_BISECTIONS):
            mid = 0.5 * (good + bad)
            if _nb_feasible(ca, cb, cc, lo, hi, k, mid):
                good = mid
            else:
                bad = mid
        mvc[k] = good
    return True


def _profile(ca, cb, cc, lo, hi, b_lower, b_upper, ds, b_start, b_end, free_start, free_end,
             out):
    """The integrated profile: ``out`` (3, N) gets (a, b, c); returns False where a grid point
    admits no motion at its lowest b (the solver then locates the infeasibility)."""
    N = ca.shape[0]
    mvc = np.empty(N)
    if not _nb_curve(ca, cb, cc, lo, hi, b_lower, b_upper, mvc):
        return False
    # Forward from the start with the largest s'' and backward from the end with the smallest,
    # each step the collocation (8), b_{k+1} - b_k = ds_k (a_k + a_{k+1}), with the far end's
    # s'' taken at the step's own end (TRAPEZOID_ITERATIONS fixed-point sweeps from Euler's).
    fwd = np.empty(N)
    bwd = np.empty(N)
    fwd[0] = mvc[0] if free_start else min(b_start, mvc[0])
    for k in range(N - 1):
        a_lo, a_hi = _nb_interval(ca, cb, cc, lo, hi, k, fwd[k])
        a = a_hi if a_lo <= a_hi and np.isfinite(a_hi) else 0.0
        nxt = min(max(fwd[k] + 2.0 * ds[k] * a, 0.0), mvc[k + 1])
        for _ in range(TRAPEZOID_ITERATIONS):
            lo1, hi1 = _nb_interval(ca, cb, cc, lo, hi, k + 1, nxt)
            if not (lo1 <= hi1 and np.isfinite(hi1)):
                break
            nxt = min(max(fwd[k] + ds[k] * (a + hi1), 0.0), mvc[k + 1])
        fwd[k + 1] = nxt
    bwd[N - 1] = mvc[N - 1] if free_end else min(b_end, mvc[N - 1])
    for k in range(N - 1, 0, -1):
        a_lo, a_hi = _nb_interval(ca, cb, cc, lo, hi, k, bwd[k])
        a = a_lo if a_lo <= a_hi and np.isfinite(a_lo) else 0.0
        prv = min(max(bwd[k] - 2.0 * ds[k - 1] * a, 0.0), mvc[k - 1])
        for _ in range(TRAPEZOID_ITERATIONS):
            lo0, hi0 = _nb_interval(ca, cb, cc, lo, hi, k - 1, prv)
            if not (lo0 <= hi0 and np.isfinite(lo0)):
                break
            prv = min(max(bwd[k] - ds[k - 1] * (a + lo0), 0.0), mvc[k - 1])
        bwd[k - 1] = prv
    for k in range(N):
        out[1, k] = min(fwd[k], bwd[k])
        out[2, k] = np.sqrt(out[1, k])
    # s'': the largest where the forward pass is below the backward one, the smallest where the
    # backward one is below, else (both on the maximum velocity curve) from the profile's slopes,
    # b' = 2 s''
    for k in range(N):
        b = out[1, k]
        a_lo, a_hi = _nb_interval(ca, cb, cc, lo, hi, k, b)
        if a_lo <= a_hi:
            # at a tie, an end point takes the pass that governs its neighbour (leaving or
            # reaching a boundary speed below the curve)
            up = fwd[k] < bwd[k] or (k == 0 and N > 1 and fwd[k] == bwd[k] and fwd[1] < bwd[1])
            down = bwd[k] < fwd[k] or (k == N - 1 and N > 1 and fwd[k] == bwd[k]
                                       and bwd[N - 2] < fwd[N - 2])
            if up and np.isfinite(a_hi):
                out[0, k] = a_hi
                continue
            if down and np.isfinite(a_lo):
                out[0, k] = a_lo
                continue
        left = (out[1, k] - out[1, k - 1]) / ds[k - 1] if k > 0 and ds[k - 1] > 0 else np.nan
        right = (out[1, k + 1] - out[1, k]) / ds[k] if k < N - 1 and ds[k] > 0 else np.nan
        if np.isnan(left):
            out[0, k] = 0.5 * right if not np.isnan(right) else 0.0
        elif np.isnan(right):
            out[0, k] = 0.5 * left
        else:
            out[0, k] = 0.25 * (left + right)
    return True


# The helpers the compiled pass calls: plain Python until :func:`_kernel` compiles them.
_nb_interval, _nb_feasible, _nb_curve = _interval, _feasible, _curve
_KERNEL = []


def _kernel():
    """:func:`_profile` compiled by Numba with one signature, cached like
    :mod:`drake_topt._rnea_kernel` (compiled once after installing, then loaded)."""
    global _nb_interval, _nb_feasible, _nb_curve
    if not _KERNEL:
        from numba import njit, types

        f8, b1 = types.float64, types.boolean
        rows = types.Array(f8, 2, "C", readonly=True)
        vec = types.Array(f8, 1, "C", readonly=True)
        # compiled into the pass (not loaded of their own)
        _nb_interval, _nb_feasible, _nb_curve = (njit(error_model="numpy")(f)
                                                 for f in (_interval, _feasible, _curve))
        _KERNEL.append(njit(b1(rows, rows, rows, rows, rows, vec, vec, vec, f8, f8, b1, b1,
                               f8[:, ::1]), cache=True, error_model="numpy")(_profile))
    return _KERNEL[0]


def integration_prediction(tp) -> np.ndarray | None:
    """The integrated time-optimal profile on the grid of the finalized program ``tp``: stacked
    (a, b, c) = (s'', s'^2, s') at the grid points, shape (3N,) (1/s^2, 1/s^2, 1/s), or ``None``
    when some grid point admits no motion under its rows (the complete program then says where),
    a row's coefficients are not finite, or nothing bounds the speed.

    Uses the pointwise rows of ``tp.pointwise`` at the grid points and ``tp.b_lower``,
    ``tp.b_upper``; the boundary speeds and free ends of ``tp``."""
    from drake_topt.transcription.rows import _pool

    members = tp.pointwise
    if not members:
        return None
    N = tp.N
    lo = [np.asarray(mem.lo[:N * mem.grid[0].shape[1]], float).reshape(N, -1) for mem in members]
    hi = [np.asarray(mem.hi[:N * mem.grid[0].shape[1]], float).reshape(N, -1) for mem in members]
    arrays = [np.ascontiguousarray(x, dtype=float)
              for x in (*_pool(members, "grid"), np.concatenate(lo, axis=1),
                        np.concatenate(hi, axis=1))]
    if not all(np.all(np.isfinite(x)) for x in arrays[:3]) or any(np.any(np.isnan(x))
                                                                   for x in arrays[3:]):
        return None
    out = np.empty((3, N))
    ok = _kernel()(*arrays, np.ascontiguousarray(tp.b_lower, float),
                   np.ascontiguousarray(tp.b_upper, float),
                   np.ascontiguousarray(tp.grid.ds, float), tp.s_dot_start**2, tp.s_dot_end**2,
                   bool(tp.free_start), bool(tp.free_end), out)
    if not ok or not np.all(np.isfinite(out)) or out[1].max() >= B_CAP:
        return None  # no motion at some point, or nothing bounds the speed: no prediction
    return out.ravel()
