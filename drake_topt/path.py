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
        if isinstance(trajectory, PiecewisePolynomial):
            self._curvature_breaks = self._check_c1(trajectory)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_waypoints(cls, waypoints, s=None, *, end_slopes=None) -> "JointPath":
        """A C2 cubic spline through joint waypoints.

        Args:
            waypoints: shape (K, n), K >= 3 (K = 2 gives a straight line), rad.
            s: shape (K,), increasing path parameters of the waypoints; default: cumulative
                chord length, normalized to [0, 1].
            end_slopes: None for the not-a-knot spline; ``"zero"`` for a spline clamped to zero
                end slope (stationary ends, h'(0) = h'(1) = 0); or an array of shape (2, n) with
                dh/ds at both ends.
        """
        from pydrake.trajectories import PiecewisePolynomial

        from drake_topt.validation import real_array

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
        if isinstance(end_slopes, str) and end_slopes != "zero":
            raise ValueError(f"end_slopes must be None, 'zero' or an array, got {end_slopes!r}")
        if Q.shape[0] == 2 and end_slopes is None:
            return cls(PiecewisePolynomial.FirstOrderHold(s, Q.T))
        if end_slopes is None:
            pp = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(s, Q.T, False)
        else:
            if isinstance(end_slopes, str):
                if end_slopes != "zero":
                    raise ValueError(f"end_slopes must be None, 'zero' or an array, got {end_slopes!r}")
                slopes = np.zeros((2, Q.shape[1]))
            else:
                slopes = real_array(end_slopes, "end_slopes")
                if slopes.shape != (2, Q.shape[1]):
                    raise ValueError(f"end_slopes must have shape (2, {Q.shape[1]}), got "
                                     f"{slopes.shape}")
                if not np.all(np.isfinite(slopes)):
                    raise ValueError(f"end_slopes must be finite, got {slopes.tolist()}")
            pp = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
                s, Q.T, slopes[0].reshape(-1, 1), slopes[1].reshape(-1, 1))
        return cls(pp)

    # ------------------------------------------------------------------ access
    @property
    def trajectory(self):
        """The wrapped pydrake ``Trajectory`` (its own parameter u, not s)."""
        return self._traj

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

    def curvature_breaks(self) -> np.ndarray:
        """Path positions s of the interior breaks where h'' jumps (the path is C1 but not C2
        there), shape (K,), sorted; empty for a C2 path."""
        return self._curvature_breaks.copy()

    def left_limits(self, s) -> PathSamples:
        """h, h', h'' at ``s`` as limits from the left (differs from :meth:`evaluate` only in h''
        at a :meth:`curvature_breaks` point, where :meth:`evaluate` gives the right side)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        out = self.evaluate(s)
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
        h = self._values(self._traj, u)
        if self._d1 is not None:
            dh = self._values(self._d1, u) * L
            ddh = self._values(self._d2, u) * L**2
        else:
            dh = np.array([self._traj.EvalDerivative(x, 1)[:, 0] for x in u]) * L
            ddh = np.array([self._traj.EvalDerivative(x, 2)[:, 0] for x in u]) * L**2
        for name, arr in (("h", h), ("h'", dh), ("h''", ddh)):
            bad = ~np.all(np.isfinite(arr), axis=1)
            if np.any(bad):
                k = int(np.flatnonzero(bad)[0])
                j = int(np.flatnonzero(~np.isfinite(arr[k]))[0])
                raise ValueError(f"the path's {name} is not finite at s = {s[k]:.6g} (joint index {j})")
        return PathSamples(s, h, dh, ddh)

    @staticmethod
    def _values(traj, u) -> np.ndarray:
        return np.asarray(traj.vector_values(u)).T.reshape(len(u), traj.rows())

    def _check_c1(self, pp) -> np.ndarray:
        """Raise unless a PiecewisePolynomial path and its first derivative are continuous;
        returns the s of the breaks where the second derivative jumps."""
        breaks = np.asarray(pp.get_segment_times())
        if breaks.size <= 2:
            return np.zeros(0)
        inner = breaks[1:-1]
        eps = 1e-9 * (breaks[-1] - breaks[0])
        jumps = {}
        for order in (0, 1, 2):
            d = pp if order == 0 else pp.derivative(order)
            right = self._values(d, inner)
            left = self._values(d, inner - eps)
            scale = 1.0 + np.max(np.abs(self._values(d, breaks)))
            jump = np.max(np.abs(left - right), axis=1)
            jumps[order] = jump > 1e-6 * scale
            if order < 2 and np.any(jumps[order]):
                k = int(np.argmax(jump))
                s_bad = (inner[k] - self._u0) / (self._u1 - self._u0)
                what = ("is not continuous", "has a corner (its first derivative h' jumps)")[order]
                raise ValueError(f"the path {what} at s = {s_bad:.6g}; the method needs a "
                                 "continuously differentiable h(s) (blend the corner, or split "
                                 "the path there and plan to rest)")
        return (inner[jumps[2]] - self._u0) / (self._u1 - self._u0)

    def __repr__(self):
        return (f"JointPath(n={self.num_joints}, u in [{self._u0:g}, {self._u1:g}], "
                f"{type(self._traj).__name__})")
