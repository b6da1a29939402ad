"""What every constraint family shares: the pointwise row builder and its self-check record."""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["LimitCheck", "pointwise_entries", "segment_entries", "lerp", "band_check"]


@dataclasses.dataclass(frozen=True)
class LimitCheck:
    """How close a dense sample of the returned trajectory comes to one family's limits.

    Attributes:
        name: constraint family (``"torque"``, ``"velocity"``, ...).
        max_ratio: max over samples and joints of |value - centre| / half-width of the band
            (1 = on the limit; for symmetric limits this is max |value| / limit).
        s, t: path position and time of the worst sample.
        joint: joint (or coordinate) name of the worst sample.
        value, limit: the worst value and the limit it is measured against (units of the family).
    """

    name: str
    max_ratio: float
    s: float
    t: float
    joint: str
    value: float
    limit: float

    def __repr__(self):
        return (f"LimitCheck({self.name}: {self.max_ratio:.5f} of limit at s={self.s:.4f}, "
                f"t={self.t:.4f} s, {self.joint})")


def band_check(name, values, lower, upper, s, t, labels) -> LimitCheck:
    """:class:`LimitCheck` of ``values`` (K, m) against per-column bands [lower, upper] (m,) or (K, m)."""
    lower = np.broadcast_to(np.asarray(lower, float), values.shape)
    upper = np.broadcast_to(np.asarray(upper, float), values.shape)
    centre, half = 0.5 * (upper + lower), 0.5 * (upper - lower)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs(values - centre) / half
    # A zero-width band (e.g. the zero-acceleration end of a ramp) counts a deviation as infinite.
    ratio = np.where(half > 0, ratio, np.where(np.abs(values - centre) > 0, np.inf, 0.0))
    k, j = np.unravel_index(int(np.nanargmax(ratio)), ratio.shape)
    limit = upper[k, j] if values[k, j] >= centre[k, j] else lower[k, j]
    return LimitCheck(name, float(ratio[k, j]), float(s[k]), float(t[k]), str(labels[j]),
                      float(values[k, j]), float(limit))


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

    def put(block, idx, coef):
        entries.append((rows, tp.col(block, idx), np.broadcast_to(coef, rows.shape)))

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
