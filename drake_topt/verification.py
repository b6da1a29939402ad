"""Verification of a plan against the complete model (1), densely in time.

The torque of the *returned trajectory* is recomputed by recursive inverse dynamics plus friction
(:func:`~drake_topt.path_dynamics.inverse_dynamics`), independently of the coefficients a1..a4, at
the samples of :func:`sample_motion` (per segment, at the controller's rate, graded toward the
path ends, at breaks and reversals, and searched around the largest ratios; :func:`verify` states
the claim exactly), and every constraint family measures its own limit on those samples. Also reported: the relaxation gap max |c - sqrt(b)| / sqrt(b) and
the paper's dynamic-feasibility residual tau_d - tau_feas (Section IV).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
import weakref

import numpy as np

from drake_topt.constraints.base import failing, holds, severity
from drake_topt.path_dynamics import inverse_dynamics

__all__ = ["DenseMotion", "Verification", "MotionEvaluator", "sample_motion", "sample_times",
           "motion_at", "verify", "PlanVerificationWarning", "FIGURE_FIELDS"]


class PlanVerificationWarning(UserWarning):
    """The returned trajectory exceeds a limit by more than the verification tolerance."""


@dataclasses.dataclass(frozen=True, eq=False)
class DenseMotion:
    """Dense samples of a planned motion.

    Attributes:
        t: shape (K,), s.   s: shape (K,), path position.
        q, v, vdot: shape (K, n): rad, rad/s, rad/s^2 from the returned trajectory.
        tau: shape (K, n), full-model torque (1) of that motion, N m, link side.
        coulomb_sign: shape (K, n), the sign of the Coulomb term in ``tau`` (sgn h'(s)).
        grid_index: indices into the samples of the N grid points.
        jerk: shape (K, n), d^3 q / dt^3, rad/s^3, or None (then the trajectory's own third
            derivative is evaluated where it is needed).
    """

    t: np.ndarray
    s: np.ndarray
    q: np.ndarray
    v: np.ndarray
    vdot: np.ndarray
    tau: np.ndarray
    coulomb_sign: np.ndarray
    grid_index: np.ndarray
    jerk: np.ndarray | None = None


def _values(traj, t):
    return np.asarray(traj.vector_values(t)).T


# ------------------------------------------------------------------------- evaluating the motion
# The returned trajectory is a PathParameterizedTrajectory of the path h(u) (a joint spline: a
# PiecewisePolynomial) and the time scaling u(t) (a scalar PiecewisePolynomial of quintics).
# Drake evaluates each derivative order of each through its own trajectory, one call per order
# (and MakeDerivative costs about 1 ms per trajectory at N = 1200); the compiled loops below
# read the coefficients once and evaluate all orders and the chain rule in one pass over the
# samples, in Drake's own floating-point operations, so the values are bitwise those of the
# numpy chain rule on Drake's values that they replace (tests/test_verification_kernels.py).

class _Polynomials:
    """A column ``PiecewisePolynomial`` (rows x 1) and its derivatives, evaluated from its
    coefficients (read once) by compiled loops (:func:`_polynomial_values`,
    :func:`_composed_values`) that compute what Drake's ``vector_values`` of the trajectory and
    of its ``MakeDerivative(k)`` compute, in the same floating-point operations (checked
    bitwise in ``tests/test_verification_kernels.py``)."""

    def __init__(self, breaks, coefficients, kernels):
        self.breaks = np.ascontiguousarray(breaks, dtype=float)
        c = np.asarray(coefficients, float)[:, :, 0, :]  # (P, rows, d + 1), powers of t - t_p
        d = c.shape[2] - 1
        # derivatives[m, p, r, k]: the coefficient of power k of segment p, row r, multiplied
        # by k, k - 1, ... (m factors, one at a time, as Polynomial::Derivative makes the m-th
        # derivative's coefficient of power k - m); 0 where k < m; orders 0 .. max(d, 3) (the
        # chain rule takes the first three)
        self.orders = max(d + 1, 4)
        derivatives = np.zeros((self.orders,) + c.shape)
        for m in range(d + 1):
            factor = c[:, :, m:]
            for j in range(m):
                factor = factor * (np.arange(m, d + 1) - j).astype(float)
            derivatives[m, :, :, m:] = factor
        self.derivatives = derivatives
        self.rows = c.shape[1]
        self.kernels = kernels

    @staticmethod
    def of(traj):
        """The evaluator of ``traj``, or ``None`` unless it is a column ``PiecewisePolynomial``
        whose coefficients pydrake exposes (and the compiled loops load)."""
        from pydrake.trajectories import PiecewisePolynomial

        if (not isinstance(traj, PiecewisePolynomial) or traj.cols() != 1
                or traj.get_number_of_segments() < 1):
            return None
        kernels = _kernels()
        coefficients = getattr(traj, "_polynomials", None)  # made on each access: once
        if coefficients is None or kernels is None:
            return None
        return _Polynomials(traj.get_segment_times(), coefficients, kernels)

    def __call__(self, x, orders: int) -> np.ndarray:
        """Value and derivatives 1 .. orders - 1 at ``x`` (K,): shape (orders, K, rows)."""
        x = np.ascontiguousarray(x, dtype=float)
        out = np.empty((orders, x.size, self.rows))
        self.kernels[0](self.breaks, self.derivatives, x, min(orders, self.orders), out)
        out[self.orders:] = 0.0  # above the degree
        return out

    def composed(self, u, du, lo, hi, capacity: int = 0) -> np.ndarray:
        """q, v, vdot, jerk and sgn h' of q(t) = h(u(t)), for this path h, from u(t) (K,) and
        its first three derivatives ``du`` (3, K), h evaluated at u clipped to [lo, hi]:
        out[0 .. 4, :K] of an array (6, max(K, capacity), n) whose out[5] is left for the
        torque and whose rows after K for samples inserted later (:class:`_Values`)."""
        u = np.ascontiguousarray(u, dtype=float)
        du = np.ascontiguousarray(du, dtype=float)
        cube = du[0] ** 3  # numpy's power, with its rounding (the chain rule's u'^3)
        out = np.empty((6, max(u.size, capacity), self.rows))
        self.kernels[1](self.breaks, self.derivatives, u, du, cube, lo, hi, out)
        return out


def _segment(breaks, t):
    """The segment of ``breaks`` that holds ``t`` (within them), found as Drake's
    ``PiecewiseTrajectory::get_segment_index`` finds it: by bisection, a time on a break in
    the segment that starts there, the end in the last segment."""
    start, end = 0, breaks.size - 1
    while end - start > 1:
        mid = (start + end) // 2
        if t < breaks[mid]:
            end = mid
        elif t > breaks[mid]:
            start = mid
        else:
            return mid
    return start


def _locate(breaks, t, power):
    """(segment, dx) of ``t`` clamped to the breaks, dx the time since the segment's start; and
    power[k] = pow(dx, k), k = 2 .. power.size - 1 (the C library's pow, as Drake's)."""
    t = min(max(t, breaks[0]), breaks[breaks.size - 1])
    seg = _nb_segment(breaks, t)
    dx = t - breaks[seg]
    for k in range(2, power.size):
        power[k] = math.pow(dx, float(k))
    return seg, dx


def _term_sum(derivatives, m, seg, r, dx, power):
    """The m-th derivative of row r of segment ``seg`` at dx, summed as
    ``Polynomial::EvaluateUnivariate`` sums it: from 0, lowest power first, c, c dx or
    c pow(dx, k)."""
    value = 0.0
    for k in range(m, derivatives.shape[3]):
        c = derivatives[m, seg, r, k]
        degree = k - m
        if degree == 0:
            value += c
        elif degree == 1:
            value += c * dx
        else:
            value += c * power[degree]
    return value


def _polynomial_values(breaks, derivatives, x, orders, out):
    """out[m, i, r]: the m-th derivative (m < ``orders``) of row r of the piecewise polynomial
    (``breaks`` (P + 1,), ``derivatives`` (M, P, rows, d + 1), see :class:`_Polynomials`) at
    x[i]."""
    power = np.empty(derivatives.shape[3])
    for i in range(x.size):
        seg, dx = _nb_locate(breaks, x[i], power)
        for m in range(orders):
            for r in range(derivatives.shape[2]):
                out[m, i, r] = _nb_term_sum(derivatives, m, seg, r, dx, power)


def _composed_values(breaks, derivatives, u, du, cube, lo, hi, out):
    """The chain rule of q(t) = h(u(t)) at K samples: h and its first three derivatives (h:
    ``breaks``, ``derivatives``) at u clipped to [lo, hi], with u' = du[0], u'' = du[1],
    u''' = du[2] and ``cube`` = u'^3, into out[0 .. 4] = q, v = h' u', vdot = h'' u'^2 + h' u'',
    jerk = h''' u'^3 + 3 h'' u' u'' + h' u''' and sgn h' (each (K, rows)), in the order of
    operations of the numpy expressions they replace."""
    power = np.empty(derivatives.shape[3])
    for i in range(u.size):
        seg, dx = _nb_locate(breaks, min(max(u[i], lo), hi), power)
        d1, d2, d3, c3 = du[0, i], du[1, i], du[2, i], cube[i]
        for r in range(derivatives.shape[2]):
            h0 = _nb_term_sum(derivatives, 0, seg, r, dx, power)
            h1 = _nb_term_sum(derivatives, 1, seg, r, dx, power)
            h2 = _nb_term_sum(derivatives, 2, seg, r, dx, power)
            h3 = _nb_term_sum(derivatives, 3, seg, r, dx, power)
            out[0, i, r] = h0
            out[1, i, r] = h1 * d1
            out[2, i, r] = h2 * (d1 * d1) + h1 * d2
            out[3, i, r] = h3 * c3 + 3.0 * h2 * d1 * d2 + h1 * d3
            out[4, i, r] = 1.0 if h1 > 0.0 else (-1.0 if h1 < 0.0 else (0.0 if h1 == 0.0 else h1))


def _reversal_brackets(u_breaks, u_derivatives, h_breaks, h_derivatives, lo, hi, joint, side,
                       u0, u1, steps):
    """Shrink the brackets [lo[j], hi[j]] (in place) around a reversal of joint ``joint[j]`` by
    ``steps`` halvings: where sgn h'_joint(u(mid)) (u clipped to [u0, u1]) is still ``side[j]``
    the reversal lies after mid (:func:`_bisect`, one compiled loop instead of two evaluations
    per halving)."""
    pu = np.empty(u_derivatives.shape[3])
    ph = np.empty(h_derivatives.shape[3])
    for j in range(lo.size):
        a, b = lo[j], hi[j]
        for _ in range(steps):
            mid = 0.5 * (a + b)
            seg, dx = _nb_locate(u_breaks, mid, pu)
            u = _nb_term_sum(u_derivatives, 0, seg, 0, dx, pu)
            seg, dx = _nb_locate(h_breaks, min(max(u, u0), u1), ph)
            slope = _nb_term_sum(h_derivatives, 1, seg, joint[j], dx, ph)
            sign = 1.0 if slope > 0.0 else (-1.0 if slope < 0.0 else 0.0)
            if sign == side[j]:
                a = mid
            else:
                b = mid
        lo[j], hi[j] = a, b


def _interleave(a, b, at, out):
    """out[f]: a[f] (K, n) with the rows of b[f] (E, n) inserted before the rows ``at``
    (non-decreasing), for every f (``np.insert(a, at, b, axis=1)``)."""
    K, E = a.shape[1], b.shape[1]
    i = 0
    for j in range(E + 1):
        stop = at[j] if j < E else K
        for f in range(a.shape[0]):
            for k in range(i, stop):
                for c in range(a.shape[2]):
                    out[f, k + j, c] = a[f, k, c]
            if j < E:
                for c in range(a.shape[2]):
                    out[f, stop + j, c] = b[f, j, c]
        i = stop


def _interleave_in_place(a, K, b, at):
    """a[f, :K + E]: a[f, :K] (K, n) with the rows of b[f] (E, n) inserted before the rows
    ``at`` (non-decreasing), in place (a has room for them), for every f: each run of a's rows
    moves up by the rows inserted before it, the last run first, each from its end."""
    E = b.shape[1]
    for f in range(a.shape[0]):
        stop = K
        for j in range(E - 1, -1, -1):
            start = at[j]
            for k in range(stop - 1, start - 1, -1):
                for c in range(a.shape[2]):
                    a[f, k + j + 1, c] = a[f, k, c]
            for c in range(a.shape[2]):
                a[f, start + j, c] = b[f, j, c]
            stop = start


# The helpers the compiled loops call: plain Python until :func:`_kernels` compiles them.
_nb_segment, _nb_locate, _nb_term_sum = _segment, _locate, _term_sum
_KERNELS = []


def _kernels():
    """(:func:`_polynomial_values`, :func:`_composed_values`, :func:`_reversal_brackets`,
    :func:`_interleave`, :func:`_interleave_in_place`) compiled by Numba, each with one
    signature, cached like :mod:`drake_topt._rnea_kernel` (next to this file or in Numba's user
    cache): compiled once after installing (2-3 s), then loaded once per process (about 20 ms
    once Numba runs, as it does for the coefficients); ``None`` where Numba is not available."""
    global _nb_segment, _nb_locate, _nb_term_sum
    if not _KERNELS:
        try:
            from numba import njit, types
        except ImportError:  # pragma: no cover - numba is a dependency
            _KERNELS.append(None)
            return None
        f8, i8 = types.float64, types.int64
        # inputs read-only (a writable array is taken as it is, a read-only one is accepted)
        vector, integers = types.Array(f8, 1, "C", readonly=True), types.Array(i8, 1, "C",
                                                                               readonly=True)
        coefficients = types.Array(f8, 4, "C", readonly=True)
        rows = types.Array(f8, 2, "C", readonly=True)
        samples = f8[:, :, ::1]
        views = types.Array(f8, 3, "A", readonly=True)  # the first rows of a stack with room
        jit = dict(cache=True, error_model="numpy")
        # compiled into the loops that call them (not loaded of their own)
        _nb_segment, _nb_locate, _nb_term_sum = (njit(error_model="numpy")(f)
                                                 for f in (_segment, _locate, _term_sum))
        _KERNELS.append((
            njit(types.void(vector, coefficients, vector, i8, samples),
                 **jit)(_polynomial_values),
            njit(types.void(vector, coefficients, vector, rows, vector, f8, f8, samples),
                 **jit)(_composed_values),
            njit(types.void(vector, coefficients, vector, coefficients, f8[::1], f8[::1],
                            integers, vector, f8, f8, i8), **jit)(_reversal_brackets),
            njit(types.void(views, views, integers, samples), **jit)(_interleave),
            njit(types.void(samples, i8, views, integers), **jit)(_interleave_in_place)))
    return _KERNELS[0]


class _DrakeValues:
    """A ``Trajectory`` and its derivatives evaluated by Drake (``vector_values``), each
    derivative made once, on first use (``derivatives``: the first ones, if already made)."""

    def __init__(self, traj, derivatives=()):
        self.traj, self.derivatives = traj, list(derivatives)

    def __call__(self, x, orders: int) -> list:
        """Value and derivatives 1 .. orders - 1 at ``x`` (K,), each (K, rows)."""
        while len(self.derivatives) < orders - 1:
            self.derivatives.append(self.traj.MakeDerivative(len(self.derivatives) + 1))
        x = np.asarray(x, float)
        return [_values(self.traj, x)] + [_values(d, x) for d in self.derivatives[:orders - 1]]


_PATHS = weakref.WeakKeyDictionary()


def _path_values(path):
    """The evaluator of h(u) and its derivatives, made once per path (kept while the path
    lives): :class:`_Polynomials` of a ``PiecewisePolynomial``, else :class:`_DrakeValues`
    starting from the derivatives the path already holds."""
    traj = path.trajectory
    cached = _PATHS.get(path)
    if cached is not None and cached[0] is traj:
        return cached[1]
    values = _Polynomials.of(traj)
    if values is None:
        made = [getattr(path, "_d1", None), getattr(path, "_d2", None)]  # JointPath's h', h''
        values = _DrakeValues(traj, made if all(d is not None for d in made) else ())
    try:
        _PATHS[path] = (traj, values)
    except TypeError:  # not weakly referenceable: made again next time
        pass
    return values


class _Values(tuple):
    """(q, v, vdot, jerk, s, sgn h') of the motion at K = s.size times, the (K, n) fields views
    of the first K rows of ``stack`` (6, >= K, n): q, v, vdot, jerk, sign and a slot for the
    torque (filled by :meth:`MotionEvaluator.motion`), so that sets of samples merge in one
    copy, or in none where the stack has room for them (:func:`_insert_rows`)."""

    def __new__(cls, stack, s):
        K = np.size(s)
        self = super().__new__(cls, (stack[0, :K], stack[1, :K], stack[2, :K], stack[3, :K], s,
                                     stack[4, :K]))
        self.stack = stack
        return self


#: Rows a stack of the dense samples keeps free for the samples inserted later (the path's
#: events, the maxima found between samples), besides one per path break: inserted in place
#: where they fit, copied into a new stack where not.
SPARE_ROWS = 128


def _insert_rows(a, K, b, at):
    """``np.insert(a[:, :K], at, b, axis=1)`` for a stack a (F, >= K, n) and b (F, E, n) of
    samples (``at`` non-decreasing), as a stack (F, >= K + E, n): a itself, the rows moved in
    place, where it has room (then a[:, :K] no longer holds the old samples), else a new one
    with :data:`SPARE_ROWS` free rows; by the compiled :func:`_interleave_in_place` and
    :func:`_interleave` where they load."""
    kernels = _kernels()
    at = np.ascontiguousarray(at, dtype=np.int64)
    if kernels is None:
        return np.insert(a[:, :K], at, b, axis=1)
    E = b.shape[1]
    if a.shape[1] >= K + E:
        kernels[4](a, K, b, at)
        return a
    out = np.empty((a.shape[0], K + E + SPARE_ROWS, a.shape[2]))
    kernels[3](a[:, :K], b, at, out)
    return out


def _inserted(values, added, at):
    """``values`` (the evaluator's tuple of (K, ...) arrays or None) with ``added`` (E, ...)
    inserted before the indices ``at`` (non-decreasing), as ``np.insert``; one copy of the
    fields held in a stack (:class:`_Values`)."""
    stack, more = getattr(values, "stack", None), getattr(added, "stack", None)
    if stack is not None and more is not None:
        s = values[4]
        return _Values(_insert_rows(stack, s.size, more[:, :added[4].size], at),
                       np.insert(s, at, added[4]))
    return tuple(None if a is None else np.insert(a, at, b, axis=0) for a, b in zip(values, added))


class MotionEvaluator:
    """The returned motion q(t) = h(u(t)) at any times: (q, v, vdot, jerk, s, sgn h'(s)), each
    (K, n) but s (K,); jerk is ``None`` where the path or the time scaling has no derivatives.

    Where both have derivatives the values are composed from them by the chain rule (checked
    against ``trajectory`` at five times): u(t) and its first three derivatives, then h and its
    derivatives at u. A ``PiecewisePolynomial`` (the time scaling, a joint spline) is evaluated
    from its coefficients by compiled loops in Drake's own operations (:class:`_Polynomials`:
    bitwise what Drake's evaluation of its derivatives and the chain rule in numpy give), the
    path's made once per path; another trajectory through Drake, each derivative made once
    (:class:`_DrakeValues`). Otherwise the trajectory's own derivatives are evaluated. The sign
    is the direction of motion along the path: sgn(q') while moving, and its one-sided limit at
    a start or end at rest, where Coulomb friction acts as the motion begins.
    """

    def __init__(self, trajectory, time_scaling, path):
        self.trajectory, self.time_scaling, self.path = trajectory, time_scaling, path
        self.u0, self.u1 = path.parameter_interval
        self._u = _Polynomials.of(time_scaling) or _DrakeValues(time_scaling)
        self.composed = bool(path.trajectory.has_derivative() and time_scaling.has_derivative())
        self._h = _path_values(path) if self.composed else None
        if self.composed:  # the composition must be the trajectory given
            probe = np.linspace(trajectory.start_time(), trajectory.end_time(), 5)
            q = self._h(np.clip(self.u(probe), self.u0, self.u1), 1)[0]
            if not np.allclose(q, _values(trajectory, probe), rtol=1e-9, atol=1e-9):
                self.composed = False
        self._rates = None

    def u(self, t):
        """u(t), (K,)."""
        return self._u(t, 1)[0][:, 0]

    def u_and_rate(self, t):
        """u(t) and u'(t), each (K,)."""
        u, du = self._u(t, 2)
        return u[:, 0], du[:, 0]

    def reversal_brackets(self, lo, hi, joint, side):
        """The brackets [lo, hi] (times, (R,)) around a reversal of joint ``joint`` (R,), where
        h'_joint changes from the sign ``side`` (R,), shrunk by :data:`_BISECTION_STEPS`
        halvings: (lo, hi)."""
        if isinstance(self._u, _Polynomials) and isinstance(self._h, _Polynomials):
            lo, hi = np.array(lo, float), np.array(hi, float)
            self._u.kernels[2](self._u.breaks, self._u.derivatives, self._h.breaks,
                               self._h.derivatives, lo, hi,
                               np.ascontiguousarray(joint, dtype=np.int64),
                               np.ascontiguousarray(side, dtype=float), self.u0, self.u1,
                               _BISECTION_STEPS)
            return lo, hi
        rows = np.arange(len(joint))

        def before(mid):  # h'_i at mid still has the sign it has at the bracket's start
            um = np.clip(self.u(mid), self.u0, self.u1)
            if self.composed:
                slope = self._h(um, 2)[1]
            else:
                slope = self.path.evaluate((um - self.u0) / (self.u1 - self.u0)).dh
            return np.sign(slope[rows, joint]) == side

        return _bisect(before, lo, hi)

    def __call__(self, t, capacity: int = 0):
        """The values at ``t``; ``capacity``: the rows of the stack that holds them, if they
        are held in one (:class:`_Values`), for samples inserted later."""
        t = np.asarray(t, float)
        if self.composed:
            ut = np.asarray(self._u(t, 4))  # (4, K, 1)
            if isinstance(self._h, _Polynomials):
                u = ut[0, :, 0]
                stack = self._h.composed(u, ut[1:, :, 0], self.u0, self.u1, capacity)
                return _Values(stack, (u - self.u0) / (self.u1 - self.u0))
            u, du1, du2, du3 = ut
            u = u[:, 0]
            h0, h1, h2, h3 = self._h(np.clip(u, self.u0, self.u1), 4)
            v = h1 * du1
            vdot = h2 * du1**2 + h1 * du2
            jerk = h3 * du1**3 + 3.0 * h2 * du1 * du2 + h1 * du3
            return h0, v, vdot, jerk, (u - self.u0) / (self.u1 - self.u0), np.sign(h1)
        if self._rates is None:
            self._rates = [self.trajectory.MakeDerivative(k) for k in (1, 2)]
        s = (self.u(t) - self.u0) / (self.u1 - self.u0)
        return (_values(self.trajectory, t), _values(self._rates[0], t),
                _values(self._rates[1], t), None, s,
                np.sign(self.path.evaluate(np.clip(s, 0.0, 1.0)).dh))

    def motion(self, robot, t, values=None, t_grid=None) -> DenseMotion:
        """The :class:`DenseMotion` at ``t`` (``values``: this evaluator's values there, if
        known), with the torque (1); ``grid_index`` locates ``t_grid`` (empty without it)."""
        values = self(t) if values is None else values
        q, v, vdot, jerk, s, sign = values
        tau = inverse_dynamics(robot, q, v, vdot, friction=True, coulomb_sign=sign)
        stack = getattr(values, "stack", None)
        if stack is not None:  # beside the other fields, for merging samples in one copy
            values.stack = None  # one motion per stack: a second gets its torque of its own
            stack[5, :tau.shape[0]] = tau
            tau = stack[5, :tau.shape[0]]
        grid_index = (np.zeros(0, dtype=int) if t_grid is None
                      else np.searchsorted(t, t_grid))
        return DenseMotion(np.asarray(t, float), s, q, v, vdot, tau, sign, grid_index, jerk)


#: Samples per segment, uniform in time, in the two segments at each end of the path ...
END_SEGMENT_SAMPLES = 16
#: ... and in the end segment itself also T_seg 2^-k from the end, k = 1 .. GRADED_LEVELS.
GRADED_LEVELS = 12
#: Sampled local maxima of a family's ratio above this are searched between their neighbours.
SEARCH_ABOVE = 0.99
#: That search evaluates SEARCH_POINTS times across the bracket (two sample intervals), then
#: across the two spacings around the best one, SEARCH_STAGES times in all: the last spacing is
#: 2^(SEARCH_STAGES - 1) (SEARCH_POINTS + 1)^-SEARCH_STAGES (4e-3) of the bracket.
SEARCH_POINTS = 9
SEARCH_STAGES = 3
#: A local maximum is searched when the parabola through it and its neighbours rises above it
#: by more than this (in ratio), or when it is one of the :data:`SEARCH_ALWAYS` largest.
SEARCH_GAIN = 1e-5
SEARCH_ALWAYS = 4


def sample_times(t_grid, *, per_segment: int = 4, control_period: float | None = None,
                 law_breaks=None):
    """The regular sample times of the dense verification (increasing; grid times included,
    repeated where a grid segment has zero length): ``per_segment`` uniform in time per grid
    segment; every ``control_period`` s from the start (the controller's rate; None: none) in
    the segments where those are sparser than that, so that no two samples are further apart;
    :data:`END_SEGMENT_SAMPLES` per segment in the two segments at each end; and in the two end
    segments T_seg 2^-k from the end (k = 1 .. :data:`GRADED_LEVELS`), where a motion that leaves
    or reaches rest (or a slow boundary speed) changes fastest: s' grows like the square root of
    the distance from a rest end, and the end segments are the longest of the motion in time;
    and, given the time law's ``law_breaks`` (``time_scaling.get_segment_times()``), the breaks
    and midpoints of its sub-pieces, which it adds where s'' changes fast inside a segment
    (:mod:`drake_topt.time_law`: there the torque can rise and fall between the per-segment
    samples, seen 1.0017 of a PUMA 560 limit between two samples at 0.998 and 0.992)."""
    t_grid = np.asarray(t_grid, float)
    frac = np.arange(per_segment) / per_segment
    dt = np.diff(t_grid)
    t = np.append((t_grid[:-1, None] + dt[:, None] * frac[None, :]).ravel(), t_grid[-1])
    extra = []
    t0, tf = t_grid[0], t_grid[-1]
    if control_period is not None and tf > t0:
        # the controller's instants, in the segments whose own samples are sparser than them
        tc = t0 + control_period * np.arange(int(np.floor((tf - t0) / control_period)) + 1)
        seg = np.clip(np.searchsorted(t_grid, tc, side="right") - 1, 0, dt.size - 1)
        extra.append(tc[dt[seg] > per_segment * control_period])
    ends = np.unique(np.clip([0, 1, dt.size - 2, dt.size - 1], 0, dt.size - 1))
    fine = np.arange(1, END_SEGMENT_SAMPLES) / END_SEGMENT_SAMPLES
    extra.append((t_grid[ends, None] + dt[ends, None] * fine[None, :]).ravel())
    graded = 2.0 ** -np.arange(1, GRADED_LEVELS + 1)
    extra += [t0 + dt[0] * graded, tf - dt[-1] * graded]
    if law_breaks is not None:
        # the time law's sub-pieces (where s'' changes fast inside a segment): their breaks and
        # midpoints
        tb = np.asarray(law_breaks, float)
        extra += [tb, 0.5 * (tb[:-1] + tb[1:])]
    extra = _new_times(t, np.concatenate(extra))
    return np.sort(np.concatenate([t, extra]), kind="stable")


def _new_times(t, extra, *, index: bool = False):
    """``extra`` (any order) sorted, without the times outside ``t``'s span or within 1e-12 of
    the motion's duration of a time in ``t`` (increasing) or of each other (rate checks divide
    by the sample interval); with ``index``, the indices into ``extra`` of those times instead."""
    extra = np.asarray(extra, float)
    order = np.argsort(extra, kind="stable")
    if extra.size:
        x = extra[order]
        tol = 1e-12 * max(t[-1] - t[0], 1e-300)
        keep = (x >= t[0]) & (x <= t[-1]) & np.concatenate([[True], np.diff(x) > tol])
        k = np.clip(np.searchsorted(t, x), 1, t.size - 1)
        keep &= np.minimum(np.abs(t[k] - x), np.abs(t[k - 1] - x)) > tol
        order = order[keep]
    return order if index else extra[order]


def _stack_of(motion: DenseMotion):
    """The (6, K, n) array whose views are ``motion``'s q, v, vdot, jerk, sign and tau (see
    :class:`_Values`), or None."""
    stack = motion.q.base
    K = motion.t.size
    if (stack is None or stack.ndim != 3 or stack.shape[0] != 6 or stack.shape[1] < K
            or any(getattr(x, "base", None) is not stack
                   or x.__array_interface__["data"][0] != stack[f].__array_interface__["data"][0]
                   for f, x in enumerate((motion.q, motion.v, motion.vdot, motion.jerk,
                                          motion.coulomb_sign, motion.tau)))):
        return None
    return stack


def _merge(motion: DenseMotion, added: DenseMotion, t_grid) -> DenseMotion:
    """The samples of both motions in time order (``added``'s times sorted and none of them one
    of ``motion``'s, as :func:`_search_maxima` gives them); ``motion``'s fields are left to
    the merged one (its stack may be reused in place)."""
    stack, more = _stack_of(motion), _stack_of(added)
    if stack is not None and more is not None:  # one copy of the stacked fields, or none
        at = np.searchsorted(motion.t, added.t)
        t = np.insert(motion.t, at, added.t)
        s = np.insert(motion.s, at, added.s)
        x = _insert_rows(stack, motion.t.size, more[:, :added.t.size], at)[:, :t.size]
        return DenseMotion(t, s, x[0], x[1], x[2], x[5], x[4], np.searchsorted(t, t_grid),
                           x[3])
    order = np.argsort(np.concatenate([motion.t, added.t]), kind="stable")
    fields = {}
    for f in ("t", "s", "q", "v", "vdot", "tau", "coulomb_sign", "jerk"):
        a, b = getattr(motion, f), getattr(added, f)
        fields[f] = None if a is None or b is None else np.concatenate([a, b])[order]
    return DenseMotion(grid_index=np.searchsorted(fields["t"], t_grid), **fields)


def sample_motion(robot, trajectory, time_scaling, path, t_grid, *, per_segment: int = 4,
                  control_period: float | None = None, families=()) -> DenseMotion:
    """Dense samples of the returned trajectory, for its verification.

    The samples: the regular times of :func:`sample_times` (``per_segment`` per grid segment,
    every ``control_period`` s, and graded toward both path ends); every break of the path (a
    knot of a joint spline, where the torque and q'' have a kink and can peak between the
    regular samples); both sides of every Coulomb reversal (where a joint's h' changes sign and
    its torque jumps by 2 Fc; the two samples are :data:`REVERSAL_OFFSET` of the sample interval
    from the crossing); and, for each of ``families`` whose ratios are pointwise
    (``ConstraintFamily.pointwise_ratios``), around every sampled local maximum of its ratio
    above :data:`SEARCH_ABOVE` that may hide a higher value between its neighbours, the maximum
    found by a search in time between them (:func:`_search_maxima`).

    ``trajectory`` is h(u(t)) for the ``path`` h and the ``time_scaling`` u(t). The sample times
    are increasing; ``grid_index`` locates the grid points among them.
    """
    ev = MotionEvaluator(trajectory, time_scaling, path)
    t = sample_times(t_grid, per_segment=per_segment, control_period=control_period,
                     law_breaks=(time_scaling.get_segment_times()
                                 if hasattr(time_scaling, "get_segment_times") else None))
    # One evaluation of the motion at all the regular samples (per segment, the controller's
    # rate, graded), one at the path's events they locate, inserted in time order.
    breaks = path.breaks()
    values = ev(t, capacity=t.size + (0 if breaks is None else breaks.size) + SPARE_ROWS)
    extra, forced = _path_event_times(ev, t, values[4], values[5])
    if extra.size:
        added = ev(extra)
        added[5][...] = np.where(forced != 0, forced, added[5])
        at = np.searchsorted(t, extra)  # extra: sorted, none on a regular sample
        t = np.insert(t, at, extra)
        values = _inserted(values, added, at)
    motion = ev.motion(robot, t, values, t_grid)
    found = _search_maxima(ev, robot, motion, families)
    return motion if found is None else _merge(motion, found, t_grid)


def _search_maxima(ev, robot, motion: DenseMotion, families) -> DenseMotion | None:
    """The samples at the maxima found between the samples of ``motion``: for every family with
    pointwise ratios, at each sampled local maximum k of its ratio above :data:`SEARCH_ABOVE`
    that the parabola through samples k - 1, k, k + 1 says may rise by more than
    :data:`SEARCH_GAIN` (and at its :data:`SEARCH_ALWAYS` largest local maxima), a search for the
    largest ratio between t_{k-1} and t_{k+1} (a zoom: :data:`SEARCH_POINTS` times per stage, one
    evaluation of the motion per stage for all brackets at once). ``None`` when nothing is
    searched or found."""
    fams = [f for f in families if getattr(f, "pointwise_ratios", False)]
    t, K = motion.t, motion.t.size
    lo, hi, owner = [], [], []
    for i, fam in enumerate(fams):
        r = fam.ratios(motion)
        if r is None:
            continue
        r = np.where(np.isfinite(r), np.asarray(r, float), -np.inf)
        left = np.concatenate([[-np.inf], r[:-1]])
        right = np.concatenate([r[1:], [-np.inf]])
        k = np.flatnonzero((r >= left) & (r >= right) & (r > SEARCH_ABOVE))
        if k.size == 0:
            continue
        km, kp = np.maximum(k - 1, 0), np.minimum(k + 1, K - 1)
        # vertex of the parabola through the three samples (x relative to t_k)
        x0, x2 = t[km] - t[k], t[kp] - t[k]
        y0, y1, y2 = r[km], r[k], r[kp]
        with np.errstate(divide="ignore", invalid="ignore"):
            d0, d2 = (y0 - y1) / x0, (y2 - y1) / x2
            curv = (d2 - d0) / (x2 - x0)  # second divided difference
            slope = d0 - curv * x0
            rise = np.where(curv < 0, -slope**2 / (4.0 * curv), np.inf)
        rise = np.where(np.isfinite(rise) | (km == k) | (kp == k), rise, np.inf)
        keep = ~(rise <= SEARCH_GAIN)
        keep[np.argsort(-r[k])[:SEARCH_ALWAYS]] = True
        keep &= t[kp] > t[km]
        k = k[keep]
        lo.append(t[np.maximum(k - 1, 0)])
        hi.append(t[np.minimum(k + 1, K - 1)])
        owner.append(np.full(k.size, i))
    if not lo or sum(x.size for x in lo) == 0:
        return None
    a, b, owner = np.concatenate(lo), np.concatenate(hi), np.concatenate(owner)
    rows = np.arange(a.size)[:, None]

    def ratio_at(x):  # x (M, P): the owner family's ratio at each time
        m = ev.motion(robot, x.ravel())
        ratios = np.stack([np.asarray(f.ratios(m), float) for f in fams])
        return ratios[owner[:, None], (rows * x.shape[1] + np.arange(x.shape[1])).reshape(x.shape)]

    # Zoom: SEARCH_POINTS times across the bracket, then across the two spacings around the best
    # of them, SEARCH_STAGES times (one evaluation of the motion per stage for all brackets).
    frac = np.arange(1, SEARCH_POINTS + 1) / (SEARCH_POINTS + 1)
    lo_t, hi_t = a, b
    best, best_r = 0.5 * (a + b), np.full(a.size, -np.inf)
    for _ in range(SEARCH_STAGES):
        x = lo_t[:, None] + (hi_t - lo_t)[:, None] * frac[None, :]
        r = ratio_at(x)
        k = np.argmax(r, axis=1)
        better = r[rows[:, 0], k] > best_r
        best = np.where(better, x[rows[:, 0], k], best)
        best_r = np.where(better, r[rows[:, 0], k], best_r)
        step = (hi_t - lo_t) / (SEARCH_POINTS + 1)
        lo_t, hi_t = np.maximum(best - step, a), np.minimum(best + step, b)
    best = _new_times(t, best)
    return ev.motion(robot, best) if best.size else None


def motion_at(robot, trajectory, time_scaling, path, t) -> DenseMotion:
    """The returned motion at exactly the times ``t`` (s; any order): q, q', q'' and the jerk
    (composed from the path and the time scaling where both have derivatives), the torque (1)
    of that motion with the Coulomb sign sgn h'(s) (its one-sided limit at a rest end), and s.
    No samples are added; ``grid_index`` is empty. This is what a controller that receives the
    motion at those times is sent."""
    return MotionEvaluator(trajectory, time_scaling, path).motion(robot, t)


#: The samples beside a Coulomb reversal sit this fraction of their sample interval from it.
REVERSAL_OFFSET = 1e-6
#: Bisection steps that locate a break or a reversal in time: the bracket, one interval of the
#: regular samples, shrinks to 2^-32 (2e-10) of it.
_BISECTION_STEPS = 32


def _bisect(before, lo, hi):
    """Shrink the brackets [lo, hi] (arrays) by :data:`_BISECTION_STEPS` halvings, keeping the
    half that holds the change: where ``before(mid)`` (bool array) is true the change lies after
    ``mid``. Returns the shrunk (lo, hi)."""
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        b = before(mid)
        lo, hi = np.where(b, mid, lo), np.where(b, hi, mid)
    return lo, hi


def _solve_time(ev, target, lo, hi, u_lo, u_hi):
    """Times in [lo, hi] where the non-decreasing u(t) reaches ``target`` (u(lo) = u_lo <= target
    <= u_hi = u(hi); ``ev`` the :class:`MotionEvaluator` whose u(t) it is): Newton's method from
    the linear interpolation, kept inside the bracket; where it has not converged to 1e-12 of
    the bracket after 4 steps (e.g. where u' vanishes, at a rest end), bisection."""
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(u_hi > u_lo, lo + (hi - lo) * (target - u_lo) / (u_hi - u_lo), 0.5 * (lo + hi))
    for _ in range(4):
        u, d = ev.u_and_rate(x)
        f = u - target
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.clip(np.where(d > 0, x - f / d, x), lo, hi)
    f = ev.u(x) - target
    bad = np.abs(f) > 1e-12 * np.maximum(np.abs(u_hi - u_lo), 1e-300)
    if np.any(bad):
        tb = target[bad]
        a, b = _bisect(lambda m: ev.u(m) < tb, lo[bad], hi[bad])
        x[bad] = 0.5 * (a + b)
    return x


def _path_event_times(ev, t, s, sign):
    """Times of the path's breaks and of both sides of every Coulomb reversal (see
    :func:`sample_motion`) between the regular samples ``t`` (increasing; ``s`` and ``sign`` the
    path position and sgn h' there), leaving out any within 1e-12 of the motion's duration of a
    regular sample or of each other: (times (E,) sorted, signs (E, n)), the signs the Coulomb
    term takes at those samples where h' rounds to 0 there (0: none). ``ev``: the motion's
    :class:`MotionEvaluator`."""
    path = ev.path
    u0, u1 = path.parameter_interval
    u = u0 + s * (u1 - u0)
    extra = []
    breaks = path.breaks()
    if breaks is not None and breaks.size:
        # u(t) is non-decreasing: bracket each break between the samples around it.
        ub = u0 + breaks * (u1 - u0)
        k = np.clip(np.searchsorted(u, ub), 1, t.size - 1)
        inside = (ub > u[0]) & (ub < u[-1])
        lo, hi, ub = t[k[inside] - 1], t[k[inside]], ub[inside]
        extra.append(_solve_time(ev, ub, lo, hi, u[k[inside] - 1], u[k[inside]]))
    k, joint = np.nonzero(sign[:-1] * sign[1:] < 0)
    if k.size:  # a reversal between two samples: locate it
        lo, hi = ev.reversal_brackets(t[k], t[k + 1], joint, sign[k, joint])
        width = REVERSAL_OFFSET * (t[k + 1] - t[k])
        extra += [np.maximum(lo - width, t[k]), np.minimum(hi + width, t[k + 1])]
    # A reversal on a sample (h'_i exactly 0 there, e.g. a spline's slope at a peak waypoint):
    # that sample has no Coulomb term; add one just before it and one just after it, on the
    # sides where the joint moves.
    # Where h'' vanishes there too (a flat peak), h'_i a millionth of an interval away rounds
    # to 0 or to the wrong sign: those samples take the side's sign from the neighbouring one.
    zero = sign == 0
    zero[[0, -1]] = False
    if not zero.any():
        left = right = np.zeros(0, dtype=np.intp)
    else:
        left = np.flatnonzero(np.any(zero[1:-1] & (sign[:-2] != 0), axis=1)) + 1
        right = np.flatnonzero(np.any(zero[1:-1] & (sign[2:] != 0), axis=1)) + 1
    n = sign.shape[1]
    forced = [np.zeros((e.size, n)) for e in extra]
    forced += [np.where(zero[left], sign[left - 1], 0.0),
               np.where(zero[right], sign[right + 1], 0.0)]
    extra += [t[left] - REVERSAL_OFFSET * (t[left] - t[left - 1]),
              t[right] + REVERSAL_OFFSET * (t[right + 1] - t[right])]
    extra, forced = np.concatenate(extra), np.concatenate(forced)
    # Leave out an added time that (nearly) repeats another sample: dt would vanish in rate checks.
    keep = _new_times(t, extra, index=True)
    return extra[keep], forced[keep]


#: Figures the families report that are explicit fields of :class:`Verification`.
FIGURE_FIELDS = ("max_velocity_ratio", "max_acceleration_ratio", "max_cartesian_speed",
                 "max_cartesian_speed_ratio", "max_torque_rate_ratio", "max_jerk_ratio",
                 "peak_jerk", "total_jerk", "jerk_penalty")
#: Families whose check's ratio is an explicit field of :class:`Verification`.
_RATIO_FIELDS = {"velocity": "max_velocity_ratio", "acceleration": "max_acceleration_ratio",
                 "cartesian_speed": "max_cartesian_speed_ratio",
                 "torque_rate": "max_torque_rate_ratio", "jerk_limit": "max_jerk_ratio"}
#: JSON keys of the fields that carry a unit.
_JSON_KEYS = {"max_cartesian_speed": "max_cartesian_speed_m_per_s",
              "peak_jerk": "peak_jerk_rad_per_s3", "total_jerk": "total_jerk_rad_per_s2"}


@dataclasses.dataclass(frozen=True, eq=False)
class Verification:
    """The verification record of one plan.

    Attributes:
        max_torque_ratio: max over dense samples and joints of |tau_feas| / limit (1 = on it);
            ``None`` when no torque limit is planned (a kinematics-only robot).
        relaxation_gap: max |c - sqrt(b)| / sqrt(b) over grid points with b > 0.
        feasibility_residual: max |tau_d - tau_feas| at the grid points, N m (Section IV: 0).
        feasibility_residual_dense: the same between grid points against the linear interpolation
            of tau_d through the grid (how far the torque of the motion bends between grid
            points; ``PlanResult.torque`` is the torque itself), N m.
        checks: per constraint family name, a :class:`~drake_topt.constraints.base.LimitCheck`.
        num_samples: dense samples used.
        tolerance: allowed relative excess over a limit for ``passed``.
        passed: every family within ``1 + tolerance``.
        max_velocity_ratio, max_acceleration_ratio, max_cartesian_speed_ratio,
        max_torque_rate_ratio, max_jerk_ratio: the dense ratio of that family (``None`` when it
            is not planned).
        max_cartesian_speed: m/s (``None`` without a Cartesian speed limit).
        peak_jerk: max |d^3 q / dt^3| over samples and joints, rad/s^3.
        total_jerk: sum over joints of the total variation of q'', rad/s^2.
        jerk_penalty: sum |Delta q''| / qdd_max over the grid (``None`` without the penalty).
        figures: every other figure (per-joint jerks, end accelerations and jerks, and what
            user-written families report), name -> value.
    """

    max_torque_ratio: float | None
    relaxation_gap: float
    feasibility_residual: float
    feasibility_residual_dense: float
    checks: dict
    num_samples: int
    tolerance: float
    passed: bool
    max_velocity_ratio: float | None = None
    max_acceleration_ratio: float | None = None
    max_cartesian_speed: float | None = None
    max_cartesian_speed_ratio: float | None = None
    max_torque_rate_ratio: float | None = None
    max_jerk_ratio: float | None = None
    peak_jerk: float | None = None
    total_jerk: float | None = None
    jerk_penalty: float | None = None
    figures: dict = dataclasses.field(default_factory=dict)

    @property
    def start_acceleration(self) -> list:
        """q''(0) per joint, rad/s^2."""
        return self.figures["start_acceleration"]

    @property
    def end_acceleration(self) -> list:
        """q''(t_f) per joint, rad/s^2."""
        return self.figures["end_acceleration"]

    @property
    def worst(self):
        """The :class:`~drake_topt.constraints.base.LimitCheck` with the largest ratio."""
        return max(self.checks.values(), key=severity)

    def failures(self) -> list:
        """The checks over ``1 + tolerance``, worst first."""
        return failing(self.checks.values(), self.tolerance)

    def as_dict(self) -> dict:
        out = {
            "passed": self.passed,
            "tolerance": self.tolerance,
            "max_torque_ratio": self.max_torque_ratio,
            "relaxation_gap": self.relaxation_gap,
            "feasibility_residual_Nm": self.feasibility_residual,
            "feasibility_residual_dense_Nm": self.feasibility_residual_dense,
            "num_samples": self.num_samples,
            "checks": {k: v.as_dict() for k, v in self.checks.items()},
        }
        for name in FIGURE_FIELDS:
            value = getattr(self, name)
            if value is not None:
                out[_JSON_KEYS.get(name, name)] = value
        out.update(self.figures)
        return out

    def __repr__(self):
        worst = self.worst
        torque = ("no torque limit" if self.max_torque_ratio is None
                  else f"max torque ratio {self.max_torque_ratio:.5f}")
        return (f"Verification({'passed' if self.passed else 'FAILED'}: {torque}, worst "
                f"{worst.name} {worst.max_ratio:.5f}, relaxation gap {self.relaxation_gap:.2e})")


def relaxation_gap(b, c) -> float:
    """max |c - sqrt(b)| / sqrt(b) over the points where b is not ~0."""
    b = np.maximum(np.asarray(b, float), 0.0)
    mask = b > 1e-9 * max(b.max(), 1e-300)
    if not np.any(mask):
        return 0.0
    root = np.sqrt(b[mask])
    return float(np.max(np.abs(c[mask] - root) / root))


def verify(robot, motion: DenseMotion, *, families, b, c, tau_plan, t_grid,
           tolerance: float = 1e-3, extra_figures=None, warn: bool = True) -> Verification:
    """Verify a dense motion against every family, and the relaxation and feasibility residuals.

    What is claimed, exactly: every family's limit holds to ``1 + tolerance`` at every sample of
    ``motion``. With the samples of :func:`sample_motion` (as :func:`drake_topt.plan` takes them)
    those are: ``per_segment`` per grid segment; every ``control_period`` s from the start (what a
    controller receives at that rate) where those are sparser than that; 16 per segment in the
    two segments at each end and T_seg 2^-k (k = 1..12) from each end; every break of the path;
    both sides of every Coulomb reversal; and for each family whose ratio is pointwise and cheap (torque, motor torque,
    velocity, acceleration), the largest ratio found by a search in time (a zoom to 4e-3 of the
    bracket) between the neighbours of every sampled local maximum above 0.99 whose parabola
    through its neighbours rises more than 1e-5 above it (and of its 4 largest local maxima).
    Between the samples nothing is proven: where the ratio is smooth (the torque is C0 and
    piecewise smooth in time, with kinks only at grid points, breaks and reversals, all
    sampled) the searched maxima are the supremum to about 1e-5; a peak narrower than the
    sample spacing that rises from below 0.99 is not searched. The torque rate is measured by
    finite differences of consecutive samples (a rate averaged over each sample interval)."""
    checks = {}
    for fam in families:
        check = fam.measure(motion)
        if check is not None:
            checks[check.name] = check
    tau_grid = motion.tau[motion.grid_index]
    residual = float(np.max(np.abs(tau_plan - tau_grid)))
    tau_interp = np.column_stack([np.interp(motion.t, t_grid, tau_plan[:, i])
                                  for i in range(tau_plan.shape[1])])
    residual_dense = float(np.max(np.abs(tau_interp - motion.tau)))
    figures = dict(extra_figures or {})
    for fam in families:
        figures.update(fam.figures(motion))
    named = {name: figures.pop(name) for name in FIGURE_FIELDS if name in figures}
    for family, field in _RATIO_FIELDS.items():  # the ratios the checks already measured
        if family in checks:
            named[field] = checks[family].max_ratio
    result = Verification(
        max_torque_ratio=checks["torque"].max_ratio if "torque" in checks else None,
        relaxation_gap=relaxation_gap(b, c),
        feasibility_residual=residual,
        feasibility_residual_dense=residual_dense,
        checks=checks,
        num_samples=motion.t.size,
        tolerance=tolerance,
        passed=all(holds(ch, tolerance) for ch in checks.values()),
        figures=figures,
        **named,
    )
    if warn and not result.passed:
        warnings.warn("the planned trajectory exceeds its limits by more than "
                      f"{tolerance:.1e}: " + "; ".join(repr(ch) for ch in result.failures()),
                      PlanVerificationWarning, stacklevel=3)
    return result
