"""Geometric joint paths h(s), s in [0, 1].

A :class:`JointPath` wraps any pydrake ``Trajectory`` whose parameter runs over an interval
[u0, u1]; the planner's path parameter is ``s = (u - u0) / (u1 - u0)`` in [0, 1], and all
derivatives returned here are with respect to ``s``. Joint values are rad (revolute) or m.
"""

from __future__ import annotations

import numpy as np

__all__ = ["JointPath", "PathSamples", "chord_length_parameter"]

#: Bounds on a spline's path parameters s given to :meth:`JointPath.from_waypoints`: |s| at most
#: S_MAGNITUDE, consecutive values at least S_SPACING of the span (and of 1) apart.
S_MAGNITUDE = 1e12
S_SPACING = 1e-12

#: The choices of :meth:`JointPath.from_waypoints`'s ``interpolation``.
INTERPOLATIONS = ("cubic", "pchip")


def chord_length_parameter(points, *, what: str = "waypoints", hint: str = "give s explicitly"):
    """Cumulative chord length of ``points`` (K, m), normalized to [0, 1], shape (K,).

    Raises:
        ValueError: two consecutive points coincide (naming them and the ``hint``).
    """
    chord = np.linalg.norm(np.diff(points, axis=0), axis=1)
    if np.any(chord <= 0):
        raise ValueError(f"{what} {int(np.flatnonzero(chord <= 0)[0])} and the next coincide; "
                         f"{hint}")
    return np.concatenate([[0.0], np.cumsum(chord)]) / chord.sum()


def _pchip_slopes(s, Q) -> np.ndarray:
    """The Fritsch-Carlson slopes dQ/ds (K, n) of the shape-preserving piecewise-cubic Hermite
    interpolant through ``Q`` (K, n) at increasing ``s`` (K,), as
    ``scipy.interpolate.PchipInterpolator`` computes them: zero where the chord slopes on the
    two sides differ in sign or one is zero, else their weighted harmonic mean; at the ends a
    one-sided three-point estimate, limited to keep the shape (zero if its sign differs from
    the end chord's, at most 3 times the end chord's slope where the data turn next to the end).
    K = 2: the chord's slope at both ends (a straight line)."""
    h = np.diff(s)[:, None]
    m = np.diff(Q, axis=0) / h
    d = np.empty_like(Q)
    if Q.shape[0] == 2:
        d[:] = m
        return d
    w1, w2 = 2.0 * h[1:] + h[:-1], h[1:] + 2.0 * h[:-1]
    turn = (np.sign(m[1:]) != np.sign(m[:-1])) | (m[1:] == 0) | (m[:-1] == 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        inner = (w1 + w2) / (w1 / m[:-1] + w2 / m[1:])
    d[1:-1] = np.where(turn, 0.0, inner)

    def end(h0, h1, m0, m1):
        e = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
        e = np.where(np.sign(e) != np.sign(m0), 0.0, e)
        return np.where((np.sign(m0) != np.sign(m1)) & (np.abs(e) > 3.0 * np.abs(m0)), 3.0 * m0, e)

    d[0] = end(h[0], h[1], m[0], m[1])
    d[-1] = end(h[-1], h[-2], m[-1], m[-2])
    return d


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class _PiecewiseValues:
    """h(u) and its derivatives of a column ``PiecewisePolynomial``, evaluated in numpy from its
    coefficients exactly as Drake evaluates them (bit for bit: a plan is the same either way):
    the argument clamped to [start, end], the segment that starts at or before it (the last one
    at the end), and that segment's polynomial at x = u - (segment start) as the sum of
    c_k pow(x, k) in increasing k (C's ``pow``, as ``np.float_power`` calls it); the m-th
    derivative's coefficients are c_k k (k - 1) ..., multiplied in that order (Drake's
    ``Polynomial::Derivative``). h, h', h'' at 1200 points take about 0.5 ms, against about
    1.1 ms for the three ``vector_values`` calls (m16ib default path, 299 segments).

    Attributes:
        breaks: shape (S + 1,), the segment times.
        coefficients: per derivative order m = 0 .. d (the pieces' largest degree), shape
            (S, rows, d + 1 - m): the coefficient of x^k of each segment and row.
    """

    def __init__(self, pp):
        self.breaks = np.asarray(pp.get_segment_times(), float)
        c = self._coefficients(pp)
        self.coefficients = [c]
        while c.shape[-1] > 1:
            c = (c * np.arange(c.shape[-1], dtype=float))[..., 1:]
            self.coefficients.append(c)
        # the same per power: (d + 1 - m) arrays (S, rows), contiguous, for cheap gathers
        self._by_power = [[np.ascontiguousarray(c[:, :, k]) for k in range(c.shape[2])]
                          for c in self.coefficients]
        self._last = self.breaks.size - 2
        self._evaluator = None  # the compiled evaluator (_compiled), made on first use

    @staticmethod
    def _coefficients(pp) -> np.ndarray:
        """(S, rows, d + 1): pydrake's coefficient array when it has one (about 0.4 ms for 300
        segments of 6 rows), else one ``GetCoefficients`` per polynomial (about 3 ms)."""
        S, rows = pp.get_number_of_segments(), pp.rows()
        try:
            c = np.asarray(pp._polynomials, float)  # (S, rows, cols, d + 1)
            if c.ndim == 4 and c.shape[:3] == (S, rows, 1):
                return np.ascontiguousarray(c[:, :, 0, :])
        except (AttributeError, TypeError, ValueError):
            pass
        polys = [[np.asarray(pp.getPolynomial(i, r, 0).GetCoefficients(), float)
                  for r in range(rows)] for i in range(S)]
        width = max(1, max(p.size for row in polys for p in row))
        out = np.zeros((S, rows, width))
        for i, row in enumerate(polys):
            for r, p in enumerate(row):
                out[i, r, :p.size] = p
        return out

    def __call__(self, u, orders) -> list:
        """The derivatives of the given ``orders`` with respect to u at ``u`` (K,), each of
        shape (K, rows): in one compiled pass over the samples where the compiled evaluator of
        :mod:`drake_topt.verification` loads (the same operations, bitwise), else in numpy."""
        compiled = self._compiled()
        if compiled is None or not len(orders) or np.ndim(u) != 1:
            return self.numpy_values(u, orders)
        values = compiled(u, max(orders) + 1)
        return [values[k] for k in orders]

    def _compiled(self):
        """The verification's compiled evaluator of these coefficients (made once), or None."""
        if self._evaluator is None:
            from drake_topt.verification import _kernels, _Polynomials

            kernels = _kernels()
            self._evaluator = (False if kernels is None else
                               _Polynomials(self.breaks, self.coefficients[0][:, :, None, :],
                                            kernels))
        return self._evaluator or None

    def numpy_values(self, u, orders) -> list:
        """:meth:`__call__` in numpy (the reference of the compiled pass)."""
        brk = self.breaks
        u = np.clip(np.asarray(u, float), brk[0], brk[-1])
        seg = np.searchsorted(brk, u, side="right") - 1
        np.clip(seg, 0, self._last, out=seg)
        x = u - brk[seg]
        powers = {1: x}
        out = []
        for order in orders:
            if order >= len(self._by_power):
                out.append(np.zeros((u.size, self.coefficients[0].shape[1])))
                continue
            c = self._by_power[order]
            value = 0.0 + c[0][seg]  # Drake's sum starts from 0
            for k in range(1, len(c)):
                if k not in powers:
                    powers[k] = _power(x, k)
                value += c[k][seg] * powers[k][:, None]
            out.append(value)
        return out


def _power(x: np.ndarray, k: int) -> np.ndarray:
    """x^k as C's ``pow`` rounds it (Drake's polynomials use it for k >= 2): ``float_power``
    calls it (numpy's ``power``, and even x * x against ``pow(x, 2)``, can differ in the last
    bit)."""
    return x if k == 1 else np.float_power(x, float(k))


class PathSamples:
    """h, h', h'' of a path on a grid of s.

    Attributes:
        s: shape (N,), path parameter in [0, 1].
        h, dh, ddh: shape (N, n): h(s), dh/ds, d^2h/ds^2 (rad, rad, rad).
    """

    __slots__ = ("s", "h", "dh", "ddh")

    def __init__(self, s, h, dh, ddh):
        self.s, self.h, self.dh, self.ddh = s, h, dh, ddh

    def __repr__(self):
        return f"PathSamples(N={self.s.size}, n={self.h.shape[1]})"


class JointPath:
    """A C1 joint-space path h(s), s in [0, 1], backed by a pydrake ``Trajectory``.

    Args:
        trajectory: any pydrake ``Trajectory`` with one column and a finite parameter interval
            ``[start_time(), end_time()]``; it is mapped linearly onto s in [0, 1]. It must be
            continuously differentiable (checked at the breaks of a ``PiecewisePolynomial``); its
            second derivative may jump at breaks (a ``CubicHermite`` spline, lines blended with
            arcs): :meth:`curvature_breaks` lists them, and the planner puts grid points on both
            sides of each (s' continuous, s'' may jump there).

    A path made by :meth:`from_waypoints` remembers how: :attr:`waypoints`, :attr:`waypoint_s`,
    :attr:`interpolation` and :attr:`end_slopes` (all ``None`` for a path made from a trajectory).

    Raises:
        ValueError: not a Trajectory, not a column, an empty or infinite interval, values that are
            not finite, or a ``PiecewisePolynomial`` that is not continuous or has a corner (h'
            jumps) at a break, naming its s.
    """

    def __init__(self, trajectory):
        from pydrake.trajectories import PiecewisePolynomial, Trajectory

        if not isinstance(trajectory, Trajectory):
            raise ValueError(f"trajectory must be a pydrake Trajectory, got {type(trajectory).__name__}")
        if trajectory.cols() != 1:
            raise ValueError(f"the path must be a column vector trajectory, got {trajectory.rows()}"
                             f" x {trajectory.cols()}")
        u0, u1 = trajectory.start_time(), trajectory.end_time()
        if not (np.isfinite(u0) and np.isfinite(u1) and u1 > u0):
            raise ValueError(f"the path's parameter interval [{u0}, {u1}] must be finite and non-empty")
        self._traj = trajectory
        self._u0, self._u1 = float(u0), float(u1)
        self._d1 = trajectory.MakeDerivative(1) if trajectory.has_derivative() else None
        self._d2 = trajectory.MakeDerivative(2) if trajectory.has_derivative() else None
        self._curvature_breaks = np.zeros(0)
        # set by from_waypoints (None for a path made from a trajectory)
        self._waypoints = self._waypoint_s = self._interpolation = self._end_slopes = None
        self._pp_derivatives = None  # h, h', h'', ... of a PiecewisePolynomial (by _check_c1)
        self._pp_values = None  # its numpy evaluator (_PiecewiseValues), made on first use
        self._extremes = None  # position_extremes(), made on first use
        if isinstance(trajectory, PiecewisePolynomial):
            self._curvature_breaks = self._check_c1(trajectory)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_waypoints(cls, waypoints, s=None, *, end_slopes=None,
                       interpolation: str = "cubic") -> "JointPath":
        """A piecewise-cubic path through joint waypoints, rad (m for prismatic joints).

        Args:
            waypoints: shape (K, n), K >= 2, rad: the path passes through each row.
            s: shape (K,), increasing path parameters of the waypoints (any scale; the path maps
                them linearly onto s in [0, 1], see :attr:`waypoint_s`); default: cumulative
                chord length, normalized to [0, 1].
            end_slopes: None (the default end condition of ``interpolation``); ``"zero"`` for
                stationary ends, h'(0) = h'(1) = 0; or an array of shape (2, n) with dh/ds (rad
                per unit of ``s``) at both ends.
            interpolation: how the path runs between the waypoints:

                * ``"cubic"`` (default): the C2 cubic spline (h'' continuous: a C2 path, which
                  torque-rate limits need); not-a-knot without ``end_slopes``, clamped to them
                  with. K = 2 without ``end_slopes`` gives a straight line. The spline may
                  *overshoot*: between two waypoints a joint can swing beyond both their values
                  (and past a position limit although every waypoint is inside).
                * ``"pchip"``: the shape-preserving piecewise-cubic Hermite interpolant of each
                  joint (Fritsch-Carlson slopes, as ``scipy.interpolate.PchipInterpolator``): no
                  overshoot, each joint stays between its values at the two waypoints around it
                  (monotone there, flat at local extrema of the waypoints). It is C1, not C2: h''
                  jumps at the interior waypoints (:meth:`curvature_breaks`); ``plan()`` puts grid
                  points on both sides of each, and refuses torque-rate limits on it. With
                  ``end_slopes`` the end derivatives are the ones given (instead of pchip's own
                  one-sided estimate): ``"zero"`` keeps the no-overshoot property; an array keeps
                  it where each end slope has the sign of its end chord (or is zero) and at most
                  3 times its slope, otherwise the first or last piece may overshoot.

        Raises:
            ValueError: bad waypoints, ``s`` or ``end_slopes`` (naming them), or an unknown
                ``interpolation`` (naming the choices).
        """
        from pydrake.trajectories import PiecewisePolynomial

        from drake_topt.validation import real_array

        if not isinstance(interpolation, str) or interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation must be one of {list(INTERPOLATIONS)} (\"cubic\": "
                             "C2 spline, may overshoot; \"pchip\": C1, no overshoot between "
                             f"waypoints), got {interpolation!r}")
        Q = real_array(waypoints, "waypoints")
        if Q.ndim != 2 or Q.shape[0] < 2 or Q.shape[1] < 1:
            raise ValueError(f"waypoints must have shape (K, n) with K >= 2, got {Q.shape}")
        if not np.all(np.isfinite(Q)):
            row = int(np.flatnonzero(~np.all(np.isfinite(Q), axis=1))[0])
            raise ValueError(f"waypoint {row} is not finite: {Q[row]}")
        if s is None:
            with np.errstate(over="ignore", invalid="ignore"):
                s = chord_length_parameter(Q, hint="remove repeated waypoints or give s explicitly")
            if not np.all(np.isfinite(s)):
                raise ValueError(f"waypoints too large to parameterize by chord length (|q| up to "
                                 f"{np.max(np.abs(Q)):.3g}); give s explicitly")
        s = real_array(s, "s")
        if s.shape != (Q.shape[0],) or not np.all(np.isfinite(s)) or np.any(np.diff(s) <= 0):
            raise ValueError(f"s must be {Q.shape[0]} strictly increasing finite values")
        # Drake's spline needs breaks at least 2.2e-16 apart and aborts the process on huge ones.
        span, gap = s[-1] - s[0], np.min(np.diff(s))
        if np.max(np.abs(s)) > S_MAGNITUDE or gap < S_SPACING * max(span, 1.0):
            raise ValueError(f"s must lie within +-{S_MAGNITUDE:g} with consecutive values at "
                             f"least {S_SPACING:g} of its span apart (and of 1), got s from "
                             f"{s[0]:.6g} to {s[-1]:.6g} with a smallest step {gap:.3g}; rescale "
                             "it (e.g. to [0, 1])")
        slopes = None
        if isinstance(end_slopes, str):
            if end_slopes != "zero":
                raise ValueError(f"end_slopes must be None, 'zero' or an array, got {end_slopes!r}")
            slopes = np.zeros((2, Q.shape[1]))
        elif end_slopes is not None:
            slopes = real_array(end_slopes, "end_slopes")
            if slopes.shape != (2, Q.shape[1]):
                raise ValueError(f"end_slopes must have shape (2, {Q.shape[1]}), got "
                                 f"{slopes.shape}")
            if not np.all(np.isfinite(slopes)):
                raise ValueError(f"end_slopes must be finite, got {slopes.tolist()}")
        if interpolation == "pchip":
            dQ = _pchip_slopes(s, Q)
            if slopes is not None:
                dQ[0], dQ[-1] = slopes
            pp = PiecewisePolynomial.CubicHermite(s, Q.T, dQ.T)
        elif slopes is None and Q.shape[0] == 2:
            pp = PiecewisePolynomial.FirstOrderHold(s, Q.T)
        elif slopes is None:
            pp = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(s, Q.T, False)
        else:
            pp = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
                s, Q.T, slopes[0].reshape(-1, 1), slopes[1].reshape(-1, 1))
        path = cls(pp)
        path._waypoints = _frozen(Q)
        path._waypoint_s = _frozen((s - s[0]) / span)
        path._interpolation = interpolation
        path._end_slopes = None if slopes is None else _frozen(slopes * span)
        return path

    # ------------------------------------------------------------------ access
    @property
    def trajectory(self):
        """The wrapped pydrake ``Trajectory`` (its own parameter u, not s)."""
        return self._traj

    @property
    def waypoints(self):
        """The waypoints (K, n), rad, of a path made by :meth:`from_waypoints` (read-only);
        ``None`` for a path made from a trajectory."""
        return self._waypoints

    @property
    def waypoint_s(self):
        """Path positions s in [0, 1] of :attr:`waypoints`, shape (K,) (the ``s`` given to
        :meth:`from_waypoints` mapped linearly onto [0, 1]; read-only); ``None`` for a path made
        from a trajectory."""
        return self._waypoint_s

    @property
    def interpolation(self):
        """``"cubic"`` or ``"pchip"`` for a path made by :meth:`from_waypoints` (its
        ``interpolation``); ``None`` for a path made from a trajectory."""
        return self._interpolation

    @property
    def end_slopes(self):
        """The ``end_slopes`` given to :meth:`from_waypoints` as dh/ds (rad) at s = 0 and s = 1,
        with respect to the path position s in [0, 1], shape (2, n) (zeros for ``"zero"``;
        read-only); ``None`` when none were given, or for a path made from a trajectory."""
        return self._end_slopes

    @property
    def num_joints(self) -> int:
        return self._traj.rows()

    def breaks(self):
        """Interior breaks of a ``PiecewisePolynomial`` path as path positions s (where the
        third derivative may jump), shape (K,); ``None`` for other trajectories (unknown)."""
        from pydrake.trajectories import PiecewisePolynomial

        if not isinstance(self._traj, PiecewisePolynomial):
            return None
        u = np.asarray(self._traj.get_segment_times())[1:-1]
        return (u - self._u0) / (self._u1 - self._u0)

    def breaks_inside(self, s, margin: float = 1e-9):
        """The interior breaks (:meth:`breaks`) that fall inside segments of positive length of
        the grid ``s`` (N,), more than ``margin`` (a fraction of the segment) from both of its
        ends: ``(seg, theta, s)``, the segment index j, the position theta (s = s_j + theta ds_j)
        and the break s itself, each (K,); empty arrays for a path whose breaks are unknown or
        that has none there."""
        empty = (np.zeros(0, dtype=int), np.zeros(0), np.zeros(0))
        breaks = self.breaks()
        s = np.asarray(s, float)
        if breaks is None or breaks.size == 0 or s.size < 2:
            return empty
        seg = np.clip(np.searchsorted(s, breaks, side="right") - 1, 0, s.size - 2)
        ds = s[seg + 1] - s[seg]
        with np.errstate(divide="ignore", invalid="ignore"):
            theta = (breaks - s[seg]) / ds
        inside = (ds > 0) & (theta > margin) & (theta < 1.0 - margin)
        return seg[inside], theta[inside], breaks[inside]

    def curvature_breaks(self) -> np.ndarray:
        """Path positions s of the interior breaks where h'' jumps (the path is C1 but not C2
        there), shape (K,), sorted; empty for a C2 path."""
        return self._curvature_breaks.copy()

    def left_limits(self, s) -> PathSamples:
        """h, h', h'' at ``s`` as limits from the left (differs from :meth:`evaluate` only in h''
        at a :meth:`curvature_breaks` point, where :meth:`evaluate` gives the right side)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        out = self.evaluate(s)
        if self._pp_derivatives is not None:  # exact: the Taylor expansion of the left piece
            inside = s > 0.0
            if np.any(inside):
                left = self._left_polynomial_limits(self.to_parameter(s[inside]))[2]
                out.ddh[inside] = left * (self._u1 - self._u0) ** 2
            return out
        eps = 1e-9
        left = self.evaluate(np.clip(s - eps, 0.0, 1.0))
        out.ddh = np.where((s > eps)[:, None], left.ddh, out.ddh)
        return out

    @property
    def parameter_interval(self) -> tuple[float, float]:
        """[u0, u1] of the wrapped trajectory; s = (u - u0) / (u1 - u0)."""
        return self._u0, self._u1

    def to_parameter(self, s):
        """The wrapped trajectory's parameter u for path positions s."""
        return self._u0 + (self._u1 - self._u0) * np.asarray(s, dtype=float)

    def evaluate(self, s) -> PathSamples:
        """h, h', h'' (derivatives with respect to s) at path positions ``s``, shape (N,).

        Raises:
            ValueError: ``s`` outside [0, 1], or path values that are not finite.
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if s.ndim != 1 or np.any(~np.isfinite(s)) or s.min() < 0.0 or s.max() > 1.0:
            raise ValueError("s must be a 1-D array of values in [0, 1]")
        u = self.to_parameter(s)
        L = self._u1 - self._u0
        values = self._numpy_values()
        if values is not None:  # a PiecewisePolynomial: numpy, as Drake evaluates it
            h, dh, ddh = values(u, (0, 1, 2))
            dh, ddh = dh * L, ddh * L**2
        elif self._d1 is not None:
            h = self._values(self._traj, u)
            dh = self._values(self._d1, u) * L
            ddh = self._values(self._d2, u) * L**2
        else:
            h = self._values(self._traj, u)
            dh = np.array([self._traj.EvalDerivative(x, 1)[:, 0] for x in u]) * L
            ddh = np.array([self._traj.EvalDerivative(x, 2)[:, 0] for x in u]) * L**2
        for name, arr in (("h", h), ("h'", dh), ("h''", ddh)):
            bad = ~np.all(np.isfinite(arr), axis=1)
            if np.any(bad):
                k = int(np.flatnonzero(bad)[0])
                j = int(np.flatnonzero(~np.isfinite(arr[k]))[0])
                raise ValueError(f"the path's {name} is not finite at s = {s[k]:.6g} (joint index {j})")
        return PathSamples(s, h, dh, ddh)

    def _numpy_values(self):
        """The numpy evaluator of a ``PiecewisePolynomial`` path (made once), else ``None``."""
        if self._pp_derivatives is None:
            return None
        if self._pp_values is None:
            self._pp_values = _PiecewiseValues(self._traj)
        return self._pp_values

    def position_extremes(self):
        """The exact extremes of every joint on every piece of a ``PiecewisePolynomial`` path of
        degree 3 or less: ``(s_min, h_min, s_max, h_max)``, each of shape (S, n), the path
        positions and values of each piece's smallest and largest h (at an end of the piece or
        where h' = 0 inside it; made once, read-only); ``None`` for other trajectories."""
        if self._extremes is not None:
            return self._extremes
        values = self._numpy_values()
        if values is None or values.coefficients[0].shape[2] > 4:
            return None
        brk = values.breaks
        c = values.coefficients[0]
        if c.shape[2] < 4:
            c = np.concatenate([c, np.zeros(c.shape[:2] + (4 - c.shape[2],))], axis=2)
        S, n = c.shape[:2]
        width = np.diff(brk)[:, None]
        # candidates: both ends of the piece and the roots of h' = c1 + 2 c2 x + 3 c3 x^2 in it
        p, q, r = 3.0 * c[:, :, 3], 2.0 * c[:, :, 2], c[:, :, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            disc = np.sqrt(np.maximum(q * q - 4.0 * p * r, 0.0))
            sq = -0.5 * (q + np.where(q >= 0.0, disc, -disc))  # the stable quadratic formula
            x1 = np.where(p != 0.0, sq / p, np.where(q != 0.0, -r / q, np.nan))
            x2 = np.where(p != 0.0, r / sq, np.nan)
        x = np.stack([np.zeros((S, n)), np.broadcast_to(width, (S, n)), x1, x2], axis=-1)
        x = np.where((x >= 0.0) & (x <= width[:, :, None]), x, 0.0)  # outside the piece: an end
        h = c[:, :, :1] + x * (c[:, :, 1:2] + x * (c[:, :, 2:3] + x * c[:, :, 3:4]))
        u = brk[:-1, None, None] + x
        s = (u - self._u0) / (self._u1 - self._u0)
        lo, hi = np.argmin(h, axis=-1)[..., None], np.argmax(h, axis=-1)[..., None]
        take = lambda a, i: np.take_along_axis(a, i, axis=-1)[..., 0]  # noqa: E731
        self._extremes = tuple(_frozen(take(a, i)) for a, i in ((s, lo), (h, lo), (s, hi), (h, hi)))
        return self._extremes

    @staticmethod
    def _values(traj, u) -> np.ndarray:
        return np.asarray(traj.vector_values(u)).T.reshape(len(u), traj.rows())

    def _check_c1(self, pp) -> np.ndarray:
        """Raise unless a PiecewisePolynomial path and its first derivative are continuous;
        returns the s of the breaks where the second derivative jumps."""
        degree = max(pp.getSegmentPolynomialDegree(i, r, 0)
                     for i in range(pp.get_number_of_segments()) for r in range(pp.rows()))
        # h and its derivatives up to the pieces' degree (orders 0 .. max(degree, 2))
        self._pp_derivatives = [pp] + [pp.derivative(k) for k in range(1, max(degree, 2) + 1)]
        breaks = np.asarray(pp.get_segment_times())
        if breaks.size <= 2:
            return np.zeros(0)
        inner = breaks[1:-1]
        left = self._left_polynomial_limits(inner)
        jumps = {}
        for order in (0, 1, 2):
            d = self._pp_derivatives[order]
            right = self._values(d, inner)
            scale = 1.0 + np.max(np.abs(self._values(d, breaks)))
            jump = np.max(np.abs(left[order] - right), axis=1)
            jumps[order] = jump > 1e-6 * scale
            if order < 2 and np.any(jumps[order]):
                k = int(np.argmax(jump))
                s_bad = (inner[k] - self._u0) / (self._u1 - self._u0)
                what = ("is not continuous", "has a corner (its first derivative h' jumps)")[order]
                raise ValueError(f"the path {what} at s = {s_bad:.6g}; the method needs a "
                                 "continuously differentiable h(s) (blend the corner, or split "
                                 "the path there and plan to rest)")
        return (inner[jumps[2]] - self._u0) / (self._u1 - self._u0)

    def _left_polynomial_limits(self, u) -> list:
        """Limits from the left of h, dh/du, d^2h/du^2 of a PiecewisePolynomial path at
        parameters ``u`` (M,) > u0, each of shape (M, n): the Taylor expansion of the piece on the
        left, from a point a little before ``u`` (1e-9 of the interval, or half the piece where
        that is shorter), to the piece's degree, which is exact up to rounding. (A plain left
        difference is off by the next derivative times the step: much on a short, steep piece,
        e.g. of a pchip path through unevenly spaced waypoints.)"""
        from math import factorial

        d = self._pp_derivatives
        breaks = np.asarray(self._traj.get_segment_times())
        # a u a few ulps past a break (rounding in to_parameter) counts as on it
        tol = 8.0 * np.spacing(max(abs(self._u0), abs(self._u1)))
        prev = breaks[np.clip(np.searchsorted(breaks, u - tol, side="left") - 1, 0, None)]
        eps = np.minimum(1e-9 * (self._u1 - self._u0), 0.5 * (u - prev))[:, None]
        at = [self._values(t, u - eps[:, 0]) for t in d]
        return [sum(at[order + j] * eps**j / factorial(j) for j in range(len(d) - order))
                for order in (0, 1, 2)]

    def __repr__(self):
        return (f"JointPath(n={self.num_joints}, u in [{self._u0:g}, {self._u1:g}], "
                f"{type(self._traj).__name__})")
