"""From the grid solution (a, b) to time: the exact segment durations and s(t).

Within segment j the collocation fixes a(s) linear and b(s) quadratic (b' = 2a):

    b(s_j + theta ds_j) = b_j + 2 ds_j (a_j theta + (a_{j+1} - a_j) theta^2 / 2)

The time to cross it is integral ds / sqrt(b(s)), computed here with Gauss-Legendre quadrature after
the substitutions theta = u^2/2 and theta = 1 - u^2/2, which remove the 1/sqrt singularity of a
zero end speed. The traversal time handed out is always this integral of the planned motion
(never the objective's estimate). s(t) is then the quintic Hermite interpolant of
(s_k, s'_k = sqrt(b_k), s''_k = a_k) at the times t_k: C2, matching the plan at every grid point.
The one exception is an end segment that leaves or reaches rest with zero acceleration (the
acceleration ramp): see :data:`REST_END_KAPPA`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["segment_durations", "time_scaling", "quintic_hermite", "REST_END_KAPPA"]

#: Duration of an end segment that starts (or ends) at rest with zero acceleration, in units of
#: ds / s'(inner grid point). There the collocation's interpolant (a linear, a = 0 at the end)
#: gives b ~ theta^2 and an infinite segment time (s would leave rest only exponentially), so the
#: time law's exact integral diverges. The quintic time scaling from (0, 0, 0) to
#: (ds, s', s'') over KAPPA ds / s' is monotone with s'' >= 0 for KAPPA >= 2 and keeps
#: s'' / s^(1/3) below its end value for KAPPA >= 3.5 (the constant-jerk start has KAPPA = 3).
REST_END_KAPPA = 3.5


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
    u = quintic_hermite(t, u0 + length * s, length * np.sqrt(b), length * a)
    return t, u


def _drop_zero_segments(t, y, yd, ydd):
    """Per-segment end values (y0, y1, v0, v1, w0, w1) and breaks without the zero-length
    segments (two grid points at one break of a C1 path, where s'' jumps): the segment on the
    left ends with the left point's s'', the one on the right starts with the right point's."""
    keep = np.diff(t) > 0.0
    j = np.flatnonzero(keep)
    breaks = np.append(t[j], t[j[-1] + 1])
    return breaks, (y[j], y[j + 1], yd[j], yd[j + 1], ydd[j], ydd[j + 1])
