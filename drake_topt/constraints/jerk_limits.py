"""Hard joint jerk limits |q'''_i| <= j_i (rad/s^3), the whole motion long.

Along q = h(s), with a = s'', b = s'^2 and s' = sqrt(b):

    q''' = s' (h' da/ds + 3 h'' a + h''' b)                                          (J)

Inside grid segment j the collocation's a is linear in s, so da/ds = (a_{j+1} - a_j) / ds_j and
the bracket L(theta) = h' da/ds + 3 h'' a(theta) + h''' b(theta) is linear in (a_j, a_{j+1},
b_j) at every point s_j + theta ds_j (b(theta) = b_j + ds_j ((2 theta - theta^2) a_j + theta^2
a_{j+1})). The limit reads |L| <= j g(b), g(b) = 1 / sqrt(b): g is convex, and the set it bounds
from below is not. It is met in rounds, as the torque rate is
(:class:`~drake_topt.constraints.torque_rate.TorqueRateLimits`):

* round 0 (optimistic): g(b) is replaced by the objective's time slack e_j of the segment
  (e_j >= 2 / (c_j + c_{j+1})), a relaxation: its motion may break the limit;
* round k > 0 (conservative): g(b) is replaced by its tangent at the previous round's b(theta),
  which lies below g: every row that holds implies the limit there. The rounds stop when the
  optimistic round holds the limit (to ``PlanOptions.verify_tolerance``), when a conservative
  round comes within :data:`OPTIMISTIC_GAP` of the optimistic round's time, or when it improves
  on the previous one by less than :data:`ROUND_IMPROVEMENT` (``PlanOptions.max_rounds`` solves
  at most). A conservative round keeps the rows near binding at its linearization
  (:data:`SCREEN`); every row point is checked after its solve.

Rows sit at both ends and the middle of every segment, and on both sides of every break of the
path inside a segment (a spline knot, where h''' jumps), divided by j_i (units of 1/s').

Next to a rest end b -> 0 hides any jump of q'' from (J) (s' = 0 there), so a rest end has rows
of its own:

* q'' = h' a = 0 at the rest point: a_0 = 0 (a_{N-1} = 0 at a rest end): the motion joins rest
  without a jump in acceleration, and the time law then times the end segment by the quintic of
  :data:`~drake_topt.time_law.REST_END_KAPPA` (from (0, 0, 0) to (ds, s', s'') of grid point 1);
* the quintic's jerk: with a_0 = 0 the collocation gives b_1 = ds_0 a_1, so its s''', s' s'' and
  s'^3 are fixed multiples of b_1^(3/2) (/ ds_0^2, / ds_0 and 1), and

      |q'''_i| <= b_1^(3/2) (|h'_i| F / ds_0^2 + 3 |h''_i| G / ds_0 + |h'''_i| H)

  (maxima over the segment and the quintic; F, G, H from :func:`rest_quintic_factors`): a bound
  b_1 <= B, linear, that holds the limit in the whole end segment whatever the round.

A jerk limit makes the motion implementable (q'' continuous, q''' bounded) without the paper's
acceleration ramp; the two combine (a ramp also pins q'' = 0 at the ends).

Dense check: q''' of the returned trajectory (the third derivative of q(t) = h(u(t))) against the
limit at every verification sample; the setpoint stream is also checked by the differences of its
accelerations (:func:`drake_topt.stream.verify_stream`).
"""

from __future__ import annotations

import functools

import numpy as np

from drake_topt.constraints.base import (ConstraintFamily, another_round, band_check,
                                         band_ratio_rows, joint_vector, margin_factors)

__all__ = ["JerkLimits", "rest_quintic_factors"]

#: Offset (in units of ds) of the one-sided samples at segment ends, where h''' may jump.
_SIDE = 1e-9

#: The conservative rounds keep the rows whose jerk at the linearization is at least this
#: fraction of the limit (on the side of its sign); the others are checked after the solve.
SCREEN = 0.5

#: Most grid points next to a rest end whose b the rows write through the a's.
MAX_ZONE = 64

#: A conservative round within this of the optimistic round's traversal time (relative), or one
#: that improves on the previous conservative round by less than :data:`ROUND_IMPROVEMENT`, ends
#: the rounds.
OPTIMISTIC_GAP = 5e-3
ROUND_IMPROVEMENT = 1e-3


@functools.lru_cache(maxsize=4)
def rest_quintic_factors(kappa: float) -> tuple:
    """(F, G, H): max |s'''|, |s' s''| and s'^3 of the rest-end quintic in units of
    b_1^(3/2) / ds^2, b_1^(3/2) / ds and b_1^(3/2).

    The quintic runs from (s, s', s'') = (0, 0, 0) to (ds, sqrt(b_1), a_1) in T = kappa ds /
    sqrt(b_1) with b_1 = ds a_1; in sigma = s / ds and tau = t / T it runs from (0, 0, 0) to
    (1, kappa, kappa^2), and s''' = sigma''' b_1^(3/2) / (kappa^3 ds^2) etc. Maxima on 20,001
    points of tau, plus 1e-9 (the profiles are polynomials of degree <= 9: far finer than needed).
    """
    k = float(kappa)
    d0, d1, d2 = 1.0, k, k * k
    c3 = 10.0 * d0 - 4.0 * d1 + 0.5 * d2
    c4 = -15.0 * d0 + 7.0 * d1 - d2
    c5 = 6.0 * d0 - 3.0 * d1 + 0.5 * d2
    tau = np.linspace(0.0, 1.0, 20_001)
    v = 3 * c3 * tau**2 + 4 * c4 * tau**3 + 5 * c5 * tau**4
    w = 6 * c3 * tau + 12 * c4 * tau**2 + 20 * c5 * tau**3
    j = 6 * c3 + 24 * c4 * tau + 60 * c5 * tau**2
    k3 = k**3
    return (float(np.abs(j).max() / k3 + 1e-9), float(np.abs(v * w).max() / k3 + 1e-9),
            float(np.abs(v**3).max() / k3 + 1e-9))


class JerkLimits(ConstraintFamily):
    """|q'''_i| <= j_i for each joint, the whole motion long (rad/s^3; m/s^3 for prismatic).

    Args:
        robot: the :class:`~drake_topt.robot.Robot`.
        jerk: shape (n,) (or one number for all joints), rad/s^3, > 0.
    """

    name = "jerk_limit"
    builtin_per_joint = True
    rest_grading = 10
    needs_c2_path = True
    accepts_margins = True
    pointwise_ratios = True

    def __init__(self, robot, jerk, *, name: str = "jerk_limit"):
        self.joint_names = robot.joint_names
        self.jerk = joint_vector(robot, jerk, "jerk_limits", positive=True)
        self.name = name
        self.linearization = None  # (a, b) of the previous round, or None: the optimistic round
        self.rounds = 0
        self.num_rows = 0
        self._history = []
        self._cache = None
        self._rest = []
        self._zones = {}

    def __getstate__(self):
        """Pickles without the path's derivative trajectories (pydrake pickles none)."""
        state = dict(self.__dict__)
        state["_cache"] = None
        return state

    # ------------------------------------------------------------------ path derivatives
    def _derivatives(self, path, s):
        """h', h'', h''' (d/ds) at path positions ``s`` (K,), each (K, n)."""
        # h', h'' from the path itself (JointPath.evaluate), h''' from its derivative trajectory,
        # made once per path
        if self._cache is None or self._cache[0] is not path:
            self._cache = (path, path.trajectory.MakeDerivative(3))
        s = np.clip(s, 0.0, 1.0)
        samples = path.evaluate(s)
        u0, u1 = path.parameter_interval
        u = path.to_parameter(s)
        third = np.asarray(self._cache[1].vector_values(u)).T.reshape(len(u), -1) * (u1 - u0)**3
        return [samples.dh, samples.ddh, third]

    def _points(self, data):
        """(seg, theta, h', h'', h''') of every row point: both ends and the middle of every
        segment of nonzero length (one-sided at the ends), and both sides of each path break
        inside a segment."""
        s = data.grid.s
        ds = np.diff(s)
        segs = np.flatnonzero(ds > 0.0)
        seg = [segs, segs, segs]
        theta = [np.full(segs.size, _SIDE), np.full(segs.size, 0.5), np.full(segs.size, 1 - _SIDE)]
        path = data.path
        j, th, _ = path.breaks_inside(s, 2 * _SIDE)
        for side in (-_SIDE, _SIDE):
            seg.append(j)
            theta.append(th + side)
        seg, theta = np.concatenate(seg), np.concatenate(theta)
        dh, ddh, dddh = self._derivatives(path, s[seg] + theta * ds[seg])
        return seg, theta, dh, ddh, dddh

    # ------------------------------------------------------------------ rows
    def add_to(self, tp, data) -> None:
        if data.path is None:
            raise ValueError("jerk_limits need the path (its third derivative h''')")
        s = data.grid.s
        ds = np.diff(s)
        n = self.jerk.size
        g, gm = margin_factors(data, self.name)
        seg, theta, dh, ddh, dddh = self._points(data)
        self._zones = self._rest_zones(tp, data)
        # the rest ends' segments are bounded by their own rows (below)
        keep = np.ones(seg.size, bool)
        if tp.rest_start:
            keep &= seg != 0
        if tp.rest_end:
            keep &= seg != ds.size - 1
        if self.linearization is None:
            # the optimistic round is a relaxation: its rows at the segment ends suffice (the
            # conservative rounds add the middles and the knots)
            keep &= (theta < 0.25) | (theta > 0.75)
        seg, theta, dh, ddh, dddh = seg[keep], theta[keep], dh[keep], ddh[keep], dddh[keep]
        d = ds[seg][:, None]
        th = theta[:, None]
        # the repair's local tightening: j g at the point (the closer grid point's margin)
        near = np.where(theta < 0.5, seg, seg + 1)
        factor = np.where((theta > 0.25) & (theta < 0.75), gm[seg, 0], g[near, 0])[:, None]
        factor = np.maximum(factor, 1e-3)  # a fully closed band would make the rows infinite
        scale = 1.0 / (self.jerk[None, :] * factor)
        coef_a0 = (-dh / d + 3.0 * ddh * (1.0 - th) + dddh * d * (2 * th - th**2)) * scale
        coef_a1 = (dh / d + 3.0 * ddh * th + dddh * d * th**2) * scale
        coef_b0 = dddh * scale
        rows_per_sign = seg.size * n
        cells = np.arange(rows_per_sign).reshape(seg.size, n)
        j = seg[:, None]
        entries, ub = [], []
        active = self._screen(seg, theta, dh, ddh, dddh, ds, factor)
        for k, sign in enumerate((1.0, -1.0)):
            rows = k * rows_per_sign + cells
            full = lambda v: np.broadcast_to(v, rows.shape)  # noqa: E731
            entries += [(rows, full(tp.col(tp.A, j)), sign * coef_a0),
                        (rows, full(tp.col(tp.A, j + 1)), sign * coef_a1)]
            b_terms = [(rows, full(j), sign * coef_b0)]
            bound, b_bound, const = self._speed_bound(tp, rows, seg, theta, ds)
            entries += bound
            b_terms += b_bound
            entries += self._b_entries(tp, data, b_terms)
            ub.append(const.ravel())
        A = tp.sparse_rows(2 * rows_per_sign, entries)
        ub = np.concatenate(ub)
        if active is not None:
            A, ub = A[active], ub[active]
        tp.add_linear(A, np.full(ub.size, -np.inf), ub)
        self.num_rows = int(ub.size) + self._add_rest_rows(tp, data)

    def _screen(self, seg, theta, dh, ddh, dddh, ds, factor):
        """In a conservative round, the rows to keep (a mask over both signs' rows), or None
        (all): the side of the jerk's sign at each point and joint whose jerk at the linearization is
        at least :data:`SCREEN` of its limit. A row left out that the new solution breaks shows in
        :meth:`wants_another_round` (which checks every point) and is back in the next round."""
        if self.linearization is None:
            return None
        a0, b0 = self.linearization
        th = theta[:, None]
        d = ds[seg][:, None]
        a_t = (1 - th) * a0[seg, None] + th * a0[seg + 1, None]
        b_t = np.maximum(b0[seg, None] + d * ((2 * th - th**2) * a0[seg, None]
                                               + th**2 * a0[seg + 1, None]), 0.0)
        bracket = dh * (a0[seg + 1] - a0[seg])[:, None] / d + 3 * ddh * a_t + dddh * b_t
        ratio = bracket * np.sqrt(b_t) / (self.jerk[None, :] * factor)
        return np.concatenate([(ratio >= SCREEN).ravel(), (ratio <= -SCREEN).ravel()])

    def _speed_bound(self, tp, rows, seg, theta, ds):
        """Entries of -g(b(theta)) (moved to the left side) and the right side's constant: the
        segment slack e_j (optimistic round) or the tangent of 1 / sqrt(b) at the previous
        round's b(theta)."""
        j = seg[:, None]
        if self.linearization is None:
            block = getattr(tp, "segment_time_block", None)
            if block is None:
                raise ValueError("jerk_limits need the segment objective (objective='segment')")
            return ([(rows, np.broadcast_to(tp.col(block, j), rows.shape),
                      -np.ones(rows.shape))], [], np.zeros(rows.shape))
        a0, b0 = self.linearization
        th = theta
        d = ds[seg]
        b_lin = b0[seg] + d * ((2 * th - th**2) * a0[seg] + th**2 * a0[seg + 1])
        floor = 1e-12 * max(float(np.max(b0)), 1e-300)
        b_lin = np.maximum(b_lin, floor)
        g0, slope = b_lin**-0.5, -0.5 * b_lin**-1.5
        # -(g0 + slope (b(theta) - b_lin)) with b(theta) = b_j + d((2th - th^2) a_j + th^2 a_j+1)
        shape = rows.shape
        col = lambda block, idx: np.broadcast_to(tp.col(block, idx), shape)  # noqa: E731
        sl = slope[:, None]
        entries = [(rows, col(tp.A, j), np.broadcast_to(-sl * (d * (2 * th - th**2))[:, None],
                                                        shape)),
                   (rows, col(tp.A, j + 1), np.broadcast_to(-sl * (d * th**2)[:, None], shape))]
        b_terms = [(rows, np.broadcast_to(j, shape), np.broadcast_to(-sl, shape))]
        return entries, b_terms, np.broadcast_to((g0 - slope * b_lin)[:, None], shape)

    def _rest_zones(self, tp, data):
        """``{grid index j: ((m...), (w...))}`` for the grid points next to a rest end whose b_j
        the rows write as the collocation's sum of the a's from the rest point (b_j = sum over
        the segments i between: ds_i (a_i + a_{i+1})), exact in the solution (the time law
        recomputes b there from a): next to rest b is tiny and the solver's b carries its
        absolute tolerance, while a is of the order of the motion's accelerations."""
        s = data.grid.s
        ds = np.diff(s)
        N = s.size
        zones = {}
        if N < 3:
            return zones
        step = max(float(ds.max()), 1e-300)
        # In a conservative round also the points where the linearization's b is below the
        # share of its largest value that the time law rebuilds from a (REST_B_FRACTION), as
        # many as MAX_ZONE: there the solver's b is off the motion's by its tolerance.
        small = None
        if self.linearization is not None:
            from drake_topt.time_law import REST_B_FRACTION

            b0 = self.linearization[1]
            small = b0 < REST_B_FRACTION * float(np.max(b0))
        if tp.rest_start:
            last = int(np.searchsorted(s, (1.0 - 1e-9) * min(step, s[-1] / 2), side="right"))
            if small is not None:
                grow = int(np.argmin(small[1:])) if not small[1:].all() else N - 2
                last = max(last, min(grow + 1, MAX_ZONE))
            for jj in range(1, min(last + 1, N - 1)):
                w = np.zeros(jj + 1)
                w[:-1] += ds[:jj]
                w[1:] += ds[:jj]
                zones[jj] = (np.arange(jj + 1), w)
        if tp.rest_end:
            first = int(np.searchsorted(s, 1.0 - (1.0 - 1e-9) * min(step, 0.5), side="left"))
            if small is not None:
                back = small[:-1][::-1]
                grow = int(np.argmin(back)) if not back.all() else N - 2
                first = min(first, max(N - 1 - min(grow + 1, MAX_ZONE), 1))
            for jj in range(max(first - 1, 1), N - 1):
                if jj in zones:
                    continue
                w = np.zeros(N - jj)
                w[:-1] -= ds[jj:]
                w[1:] -= ds[jj:]
                zones[jj] = (np.arange(jj, N), w)
        return zones

    def _b_entries(self, tp, data, b_terms):
        """Entries of ``vals * b_j`` for ``(rows, j, vals)`` (arrays of one shape): on b_j, or,
        next to a rest end, on the a's that give b_j (:meth:`_rest_zones`)."""
        zones = self._zones
        out = []
        for rows, j, vals in b_terms:
            rows, j, vals = (np.asarray(x) for x in np.broadcast_arrays(rows, j, vals))
            inside = np.isin(j, list(zones)) if zones else np.zeros(j.shape, bool)
            out.append((rows[~inside], tp.col(tp.B, j[~inside]), vals[~inside]))
            for jj in np.unique(j[inside]):
                here = j == jj
                m, w = zones[int(jj)]
                r, v = rows[here], vals[here]
                out.append((np.repeat(r, m.size), np.tile(tp.col(tp.A, m), r.size),
                            np.repeat(v, m.size) * np.tile(w, r.size)))
        return out

    def _rest_segments(self, tp, data):
        """(end segment, inner grid point, rest point) of each rest end."""
        N = data.grid.num_points
        out = []
        if tp.rest_start:
            out.append((0, 1, 0))
        if tp.rest_end:
            out.append((N - 2, N - 2, N - 1))
        return out

    def rest_bound(self, data, seg: int) -> float:
        """The largest b at the inner grid point of a rest end's segment ``seg`` for which the
        rest quintic holds the limit in the whole segment (see the module docstring)."""
        from drake_topt.time_law import REST_END_KAPPA

        s = data.grid.s
        ds = float(s[seg + 1] - s[seg])
        F, G, H = rest_quintic_factors(REST_END_KAPPA)
        samples = s[seg] + ds * np.linspace(_SIDE, 1.0 - _SIDE, 17)
        dh, ddh, dddh = (np.abs(x).max(axis=0) for x in self._derivatives(data.path, samples))
        g, _ = margin_factors(data, self.name)
        limit = self.jerk * max(min(g[seg, 0], g[seg + 1, 0]), 1e-3)
        coef = dh * F / ds**2 + 3.0 * ddh * G / ds + dddh * H
        with np.errstate(divide="ignore"):
            bound = np.where(coef > 0, (limit / coef) ** (2.0 / 3.0), np.inf)
        return float(bound.min())

    def _add_rest_rows(self, tp, data) -> int:
        """a = 0 at each rest point (q'' = 0 there), and b at the inner point of the end segment
        at most :meth:`rest_bound`."""
        ends = self._rest_segments(tp, data)
        self._rest = [seg for seg, _, _ in ends]
        if not ends:
            return 0
        rows, cols, vals, lb, ub = [], [], [], [], []
        ds = np.diff(data.grid.s)
        for r, (seg, inner, rest) in enumerate(ends):
            # b at the inner point is ds |a_inner| (a = 0 at the rest point): bound |a_inner|
            sign = 1.0 if rest == 0 else -1.0  # leaving rest s'' >= 0, reaching it s'' <= 0
            rows += [2 * r, 2 * r + 1]
            cols += [int(tp.col(tp.A, rest)), int(tp.col(tp.A, inner))]
            vals += [1.0, sign]
            lb += [0.0, -np.inf]
            ub += [0.0, self.rest_bound(data, seg) / ds[seg]]
        # Inside the graded zones next to rest the motion leaves (reaches) rest monotonically:
        # s'' >= 0 (<= 0), so that b, which the time law rebuilds from a there, stays positive.
        r0 = len(rows)
        for jj, (m, w) in sorted(self._zones.items()):
            start = m[0] == 0
            rows.append(r0)
            cols.append(int(tp.col(tp.A, jj)))
            vals.append(1.0 if start else -1.0)
            lb.append(0.0)
            ub.append(np.inf)
            r0 += 1
        A = tp.sparse_rows(len(rows), [(np.array(rows), np.array(cols), np.array(vals))])
        tp.add_linear(A, np.array(lb), np.array(ub))
        return len(rows)

    # ------------------------------------------------------------------ rounds
    def grid_jerk(self, data, a, b) -> np.ndarray:
        """|q'''| / j at the row points of a grid solution moving at s' = sqrt(b(theta)), the
        largest per segment, shape (N-1,) (0 in rest-end segments, bounded by their own rows)."""
        s = data.grid.s
        ds = np.diff(s)
        seg, theta, dh, ddh, dddh = self._points(data)
        th = theta[:, None]
        d = ds[seg][:, None]
        a_t = (1 - th) * a[seg, None] + th * a[seg + 1, None]
        b_t = np.maximum(b[seg, None] + d * ((2 * th - th**2) * a[seg, None]
                                             + th**2 * a[seg + 1, None]), 0.0)
        bracket = dh * (a[seg + 1] - a[seg])[:, None] / d + 3 * ddh * a_t + dddh * b_t
        ratio = np.max(np.abs(bracket) * np.sqrt(b_t) / self.jerk, axis=1)
        out = np.zeros(ds.size)
        np.maximum.at(out, seg, ratio)
        return out

    def reset(self) -> None:
        self.linearization, self.rounds, self._history = None, 0, []

    def wants_another_round(self, data, solution, tolerance: float) -> bool:
        """Linearize at this round's (a, b) for the next round. True while the limit is broken at
        the row points (by more than ``tolerance``), or while the conservative rounds still
        shorten the traversal time by more than 1e-4 relative."""
        a, b = np.asarray(solution.a, float), np.maximum(np.asarray(solution.b, float), 0.0)
        ratios = self.grid_jerk(data, a, b)
        if self._rest:
            ratios[self._rest] = 0.0  # bounded by the rest rows in every round
        ratio = float(np.nanmax(ratios)) if ratios.size else 0.0
        self.linearization = (a.copy(), b.copy())
        self._history.append((solution.traversal_time, ratio))
        self.rounds += 1
        return another_round(self._history, tolerance, improvement=ROUND_IMPROVEMENT,
                             optimistic_gap=OPTIMISTIC_GAP)

    # ------------------------------------------------------------------ checks
    def _jerk(self, motion):
        if motion.jerk is None:
            raise ValueError("jerk_limits are checked on q''' of the returned trajectory; these "
                             "samples carry none")
        return motion.jerk

    def measure(self, motion):
        """max |q'''| / j over the dense samples (the returned trajectory's third derivative)."""
        return band_check(self.name, self._jerk(motion), -self.jerk, self.jerk, motion.s,
                          motion.t, self.joint_names, "rad/s^3")

    def ratios(self, motion):
        return band_ratio_rows(self._jerk(motion), -self.jerk, self.jerk)

    def figures(self, motion) -> dict:
        return {"jerk_limit_rounds": self.rounds}

    def describe(self) -> dict:
        return {"jerk_rad_per_s3": self.jerk.tolist()}
