"""From the grid solution (a, b) to time: the exact segment durations and s(t).

Within segment j the collocation fixes a(s) linear and b(s) quadratic (b' = 2a):

    b(s_j + theta ds_j) = b_j + 2 ds_j (a_j theta + (a_{j+1} - a_j) theta^2 / 2)

The time to cross it is integral ds / sqrt(b(s)), computed here with Gauss-Legendre quadrature after
the substitutions theta = u^2/2 and theta = 1 - u^2/2, which remove the 1/sqrt singularity of a
zero end speed. The traversal time handed out is always this integral of the planned motion
(never the objective's estimate).

Inside a segment the collocation's motion is known in closed form: s'' = a(s) is linear in s, so
sigma = s - s_j obeys the linear equation sigma'' = a_j + kappa_j sigma, kappa_j = (a_{j+1} -
a_j) / ds_j, with sigma(0) = 0 and sigma'(0) = sqrt(b_j) (:func:`collocation_motion`). s(t) is
the quintic Hermite interpolant of (s, s', s'') of that motion at the grid times t_k and, in
every segment where one quintic would not follow it to about 1e-9 of s'' (z_j = kappa_j dt_j^2
above :data:`SUBDIVIDE_Z`, as next to a rest end, where b is small, unless s'' is constant), at
sub-break times inside the segment as well: C2, matching the plan at every grid point, and the
motion that the rows of the program describe (next to a rest end a single quintic had a third
derivative of its own at the rest point, and its torque left the collocation's by several per
cent). The one exception is an end segment that leaves or reaches rest with zero acceleration
(the acceleration ramp): see :data:`REST_END_KAPPA`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["segment_durations", "time_scaling", "quintic_hermite", "collocation_motion",
           "REST_END_KAPPA", "SUBDIVIDE_Z", "collocate_near_rest", "REST_B_FRACTION",
           "REST_A_FRACTION"]

#: Duration of an end segment that starts (or ends) at rest with zero acceleration, in units of
#: ds / s'(inner grid point). There the collocation's interpolant (a linear, a = 0 at the end)
#: gives b ~ theta^2 and an infinite segment time (s would leave rest only exponentially), so the
#: time law's exact integral diverges. The quintic time scaling from (0, 0, 0) to
#: (ds, s', s'') over KAPPA ds / s' is monotone with s'' >= 0 for KAPPA >= 2 and keeps
#: s'' / s^(1/3) below its end value for KAPPA >= 3.5 (the constant-jerk start has KAPPA = 3).
REST_END_KAPPA = 3.5


#: A segment whose z = kappa dt^2 exceeds this in size is split into sub-pieces of the
#: quintic, about sqrt(|z| / SUBDIVIDE_Z) of them (at most :data:`MAX_SUBPIECES`): the first
#: term a quintic misses is a_j kappa^2 t^6 / 720, so one sub-piece follows s'' to about
#: z^2 / 2000 (5e-10 of s'' here; tests/test_certified_samples.py). The value is set by the dense
#: verification, which samples the breaks and midpoints of these sub-pieces where s'' changes
#: fast (:func:`~drake_topt.verification.sample_times`): with 1e-2, N = 100 plans took 7-10 %
#: less time, but next to a rest end of a Finger-Edu plan a speed 1.0001 of its limit then lay
#: between two samples (0.99999, 0.99981) whose parabola promised a rise of 5e-6, and the check
#: reported 1.00001 (docs/benchmarks.md, section 20).
SUBDIVIDE_Z = 1e-3
MAX_SUBPIECES = 64
Z_MAX = 400.0


def _stumpff(z):
    """C(z) = (cosh sqrt(z) - 1) / z and S(z) = sinh(sqrt(z)) / sqrt(z) (cos and sin for z < 0),
    by their series near 0."""
    z = np.asarray(z, float)
    C, S = np.empty_like(z), np.empty_like(z)
    small = np.abs(z) < 1e-2
    x = z[small]
    C[small] = 0.5 + x / 24.0 + x**2 / 720.0 + x**3 / 40320.0
    S[small] = 1.0 + x / 6.0 + x**2 / 120.0 + x**3 / 5040.0
    pos, neg = ~small & (z > 0), ~small & (z < 0)
    r = np.sqrt(z[pos])
    C[pos], S[pos] = (np.cosh(r) - 1.0) / r**2, np.sinh(r) / r
    r = np.sqrt(-z[neg])
    C[neg], S[neg] = (1.0 - np.cos(r)) / r**2, np.sin(r) / r
    return C, S


def collocation_motion(a0, c0, kappa, tau):
    """The collocation's motion inside a segment, from its left grid point: sigma = s - s_j,
    sigma', sigma'' at times ``tau`` (s) after t_j, for s''(s_j) = ``a0`` (1/s^2), s'(s_j) =
    ``c0`` (1/s) and the slope ``kappa`` = (a_{j+1} - a_j) / ds_j (1/s^2) of s'' = a(s), i.e.
    sigma'' = a0 + kappa sigma (arrays broadcast)."""
    tau = np.asarray(tau, float)
    z = kappa * tau**2
    C, S = _stumpff(z)
    sigma = a0 * tau**2 * C + c0 * tau * S
    return sigma, a0 * tau * S + c0 * (1.0 + z * C), a0 + kappa * sigma


_GAUSS_U, _GAUSS_W = np.polynomial.legendre.leggauss(12)
_GAUSS_U = 0.5 * (_GAUSS_U + 1.0)
_GAUSS_W = 0.5 * _GAUSS_W


def _b_local(b0, a0, a1, ds, theta):
    return b0 + 2.0 * ds * (a0 * theta + 0.5 * (a1 - a0) * theta**2)


def segment_durations(s, a, b) -> np.ndarray:
    """Durations (s) of the N-1 segments of the planned motion, shape (N-1,).

    Raises:
        ValueError: if s' vanishes inside the path so that a segment takes infinitely long.
    """
    ds = np.diff(s)[:, None]
    b0 = b[:-1, None]
    a0, a1 = a[:-1, None], a[1:, None]
    u = _GAUSS_U[None, :]
    th_lo, th_hi = 0.5 * u**2, 1.0 - 0.5 * u**2
    b_lo = _b_local(b0, a0, a1, ds, th_lo)
    b_hi = _b_local(b0, a0, a1, ds, th_hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = u * (1.0 / np.sqrt(np.maximum(b_lo, 0.0)) + 1.0 / np.sqrt(np.maximum(b_hi, 0.0)))
    dt = ds[:, 0] * (f @ _GAUSS_W)
    bad = ~np.isfinite(dt)
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise ValueError(f"the planned path speed vanishes inside segment [{s[j]:.6g}, {s[j+1]:.6g}]; "
                         "the motion stops there and never finishes")
    return dt


def quintic_hermite(t, y, yd, ydd):
    """Scalar ``PiecewisePolynomial`` through values, first and second derivatives at ``t``: C2,
    except where ``t`` repeats (a zero-length segment), where the second derivative jumps from
    the first value to the second."""
    from pydrake.polynomial import Polynomial
    from pydrake.trajectories import PiecewisePolynomial

    t, (y0, y1, v0, v1, w0, w1) = _drop_zero_segments(np.asarray(t, float), y, yd, ydd)
    h = np.diff(t)
    # p(x) = y0 + v0 x + w0/2 x^2 + c3 x^3 + c4 x^4 + c5 x^5 on x in [0, h]
    d0 = y1 - y0 - v0 * h - 0.5 * w0 * h**2
    d1 = v1 - v0 - w0 * h
    d2 = w1 - w0
    c3 = (10.0 * d0 - 4.0 * d1 * h + 0.5 * d2 * h**2) / h**3
    c4 = (-15.0 * d0 + 7.0 * d1 * h - d2 * h**2) / h**4
    c5 = (6.0 * d0 - 3.0 * d1 * h + 0.5 * d2 * h**2) / h**5
    coeffs = np.stack([y0, v0, 0.5 * w0, c3, c4, c5], axis=1)
    # Drake builds piecewise polynomials from one Polynomial per segment; no batched constructor.
    polys = [Polynomial(row) for row in coeffs]
    return PiecewisePolynomial(polys, list(t))


def time_scaling(s, a, b, *, u0: float = 0.0, length: float = 1.0, rest_start: bool = False,
                 rest_end: bool = False):
    """Times of the grid points and the time scaling u(t) = u0 + length * s(t).

    ``rest_start`` / ``rest_end``: the first / last segment leaves / reaches rest with zero
    acceleration (the acceleration ramp); it is timed by :data:`REST_END_KAPPA` because its
    collocation time is infinite (s would leave rest only exponentially).

    Returns:
        (t, u_of_t): t shape (N,) s; u_of_t a scalar ``PiecewisePolynomial`` on [0, t_N].
    """
    b = np.maximum(b, 0.0)
    N = s.size
    lo, hi = int(rest_start), N - 1 - int(rest_end)  # segments lo..hi-1 keep the exact time law
    dt = np.empty(N - 1)
    dt[lo:hi] = segment_durations(s[lo:hi + 1], a[lo:hi + 1], b[lo:hi + 1])
    ds = np.diff(s)
    for j, inner, flag in ((0, 1, rest_start), (N - 2, N - 2, rest_end)):
        if flag:
            if not b[inner] > 0.0:
                raise ValueError(f"the planned path speed vanishes at s = {s[inner]:.6g}; the "
                                 "motion never leaves (or reaches) rest")
            dt[j] = REST_END_KAPPA * ds[j] / math.sqrt(b[inner])
    t = np.concatenate([[0.0], np.cumsum(dt)])
    tk, sk, vk, wk = _with_sub_breaks(t, s, a, b, lo, hi)
    u = quintic_hermite(tk, u0 + length * sk, length * vk, length * wk)
    return t, u


def _with_sub_breaks(t, s, a, b, lo, hi):
    """Times and (s, s', s'') of the time law's breaks: the grid points, and inside each
    segment j in lo..hi-1 with |z_j| = |kappa_j| dt_j^2 > :data:`SUBDIVIDE_Z` the sub-break
    times where :func:`collocation_motion` gives the values (see the module docstring)."""
    ds, dt = np.diff(s), np.diff(t)
    c = np.sqrt(b)
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.where(ds > 0, (a[1:] - a[:-1]) / ds, 0.0)
    z = np.abs(kappa) * dt**2
    pieces = np.ones(dt.size, dtype=int)
    inner = np.arange(dt.size)
    # above Z_MAX the closed form's cosh (e^sqrt(z) / 2) costs its digits in cancellation: such
    # a segment keeps its single quintic
    kept = (inner >= lo) & (inner < hi) & (ds > 0) & (z > SUBDIVIDE_Z) & (z < Z_MAX)
    pieces[kept] = np.minimum(np.ceil(np.sqrt(z[kept] / SUBDIVIDE_Z)), MAX_SUBPIECES)
    if not np.any(pieces > 1):
        return t, s, c, a
    seg = np.repeat(inner, pieces - 1)
    # the m-th sub-break of segment j, m = 1 .. pieces_j - 1
    first = np.cumsum(pieces - 1) - (pieces - 1)
    m = np.arange(seg.size) - np.repeat(first, pieces - 1) + 1
    tau = dt[seg] * m / pieces[seg]
    # The motion from the left grid point, and (backwards in time) from the right one: the two
    # differ by the residual of (8) in the solver's a, b, which the blend spreads over the
    # segment (ending all of it in the last sub-piece bent s'' by 0.2 % of the acceleration
    # ramp there on a random m16ib problem).
    sig_l, v_l, w_l = collocation_motion(a[seg], c[seg], kappa[seg], tau)
    sig_r, v_r, w_r = collocation_motion(-a[seg + 1], c[seg + 1], kappa[seg], dt[seg] - tau)
    # s = (1 - w) s_left + w s_right with the smoothstep w(x) = 10 x^3 - 15 x^4 + 6 x^5,
    # x = tau / dt (w', w'' vanish at both ends, so the grid points keep their own s' and s''),
    # and the exact derivatives of that blend: derivatives blended alone would not be those of
    # the blended s, and the quintic pieces between the sub-breaks would bend s'' to make up
    # the difference.
    x, T = m / pieces[seg], dt[seg]
    w = x**3 * (10.0 - 15.0 * x + 6.0 * x**2)
    dw = 30.0 * x**2 * (1.0 - x) ** 2 / T
    ddw = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / T**2
    s_l, s_r = s[seg] + sig_l, s[seg + 1] - sig_r
    sub_s = (1.0 - w) * s_l + w * s_r
    sub_v = (1.0 - w) * v_l + w * v_r + dw * (s_r - s_l)
    sub_a = (1.0 - w) * w_l - w * w_r + 2.0 * dw * (v_r - v_l) + ddw * (s_r - s_l)
    order = np.argsort(np.concatenate([t, t[seg] + tau]), kind="stable")

    def join(grid, sub):
        return np.concatenate([grid, sub])[order]

    return (join(t, t[seg] + tau), join(s, np.clip(sub_s, s[seg], s[seg + 1])),
            join(c, np.maximum(sub_v, 0.0)), join(a, sub_a))


def _drop_zero_segments(t, y, yd, ydd):
    """Per-segment end values (y0, y1, v0, v1, w0, w1) and breaks without the zero-length
    segments (two grid points at one break of a C1 path, where s'' jumps): the segment on the
    left ends with the left point's s'', the one on the right starts with the right point's."""
    keep = np.diff(t) > 0.0
    j = np.flatnonzero(keep)
    breaks = np.append(t[j], t[j[-1] + 1])
    return breaks, (y[j], y[j + 1], yd[j], yd[j + 1], ydd[j], ydd[j + 1])


#: Next to an end at rest, b below this fraction of its largest value is taken from the
#: collocation (8) integrated from the rest end (see :func:`collocate_near_rest`).
REST_B_FRACTION = 1e-2


#: Below this fraction of s'' at the next grid point, s'' at a rest point counts as zero.
REST_A_FRACTION = 1e-2


def collocate_near_rest(tp, a, b) -> None:
    """Make b consistent with a and (8), b_{k+1} - b_k = ds_k (a_k + a_{k+1}), next to an end at
    rest, in place: from the rest end up to where b reaches :data:`REST_B_FRACTION` of its largest
    value. ``tp``: the :class:`~drake_topt.transcription.TranscriptionProgram` solved (its
    ``grid.s``, ``rest_start`` and ``rest_end``); ``a``, ``b``: shape (N,), its s'' and s'^2.

    There b is O(ds |a|) or smaller (O(s^2) under the linear ramp), so the solver's absolute
    feasibility tolerance (about 1e-7 of the program's scale) is a large part of it: on the bundled
    m16ib's smooth plan at N = 4800 (8) is off by 1.5e-7, 0.14 % of b_3, and b can even come back
    negative (-1e-6), which would stop the motion in the end segment. The time law then follows a
    motion that the collocation does not describe: its trajectory exceeded the acceleration ramp by
    0.3 % there (the dense check sent the plan to a repair solve), and its traversal time moved by
    2e-4 (3e-3 on a random path) between solver tolerances 1e-7 and 1e-10 (the solver's b carries
    a near-constant offset, 7e-8 there, from the first segment on). a is O(1) there and accurate;
    with b from (8), joined to the solver's b where it is kept, the excess is gone, solves to 1e-7
    and 1e-10 give traversal times within about 1e-5 of each other, and on the 24 benchmark plans
    at N = 1200 the traversal time changed by at most 1.1e-6. An end where the integral would not stay positive keeps the
    solver's b (never below the one-segment integral at its first point)."""
    ds = np.diff(tp.grid.s)
    N = b.size
    if N < 3:
        return
    small = REST_B_FRACTION * b.max()
    for rest, k0, step in ((tp.rest_start, 0, 1), (tp.rest_end, N - 1, -1)):
        if not rest:
            continue
        ks = np.arange(k0 + step, k0 + step * (N - 1), step)  # inner points, from the rest end
        stop = np.flatnonzero(b[ks] >= small)
        if stop.size == 0:
            continue
        if stop[0] == 0:
            # b is large at the first inner point already (a slow motion, b small everywhere):
            # the end segment still takes (8) exactly, else the solver's residual (2e-8 of a
            # b_{N-2} of 1.7e-4 on a long taught PUMA 560 path) puts the root of b inside it.
            seg0 = min(ks[0], ks[0] - step)
            one = b[k0] + step * ds[seg0] * (a[seg0] + a[seg0 + 1])
            if one > 0.0:
                b[ks[0]] = one
            continue
        ks = ks[:stop[0] + 1]  # ... up to the first point at or above ``small`` (kept)
        seg = np.minimum(ks, ks - step)  # segment between ks - step and ks
        integral = b[k0] + step * np.cumsum(ds[seg] * (a[seg] + a[seg + 1]))
        if np.all(integral > 0.0):
            # The offset to the solver's b at the first point kept is spread over the points from
            # the second inner one on in proportion to the growth of b: b stays continuous there,
            # the end segment keeps (8) exactly (b reaches 0 at the rest end), and the other
            # segments keep it to a relative error below the offset's relative size at the kept
            # point (2e-5 on a random m16ib path at N = 4800; a share linear in k instead left
            # the tiny b next to the end with most of it, and the ramp was exceeded by 0.16 %).
            rise = integral - integral[0]
            w = (rise / rise[-1] if rise[-1] > 0.0
                 else np.arange(ks.size) / (ks.size - 1))
            b[ks[:-1]] = integral[:-1] + (b[ks[-1]] - integral[-1]) * w[:-1]
        else:
            b[ks[0]] = max(b[ks[0]], integral[0])
