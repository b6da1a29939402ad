"""The protocol every constraint family follows, the data it is handed, and its self-check record.

A *constraint family* is one kind of limit on the motion along the path (joint torques, joint
speeds, the acceleration ramp, ...), built from user-level data: limits in SI units, the robot,
frame names. It is validated in its own constructor and then, inside :func:`drake_topt.plan`:

1. checks the boundary path speeds against its limits (:meth:`ConstraintFamily.check_boundary_speeds`),
2. adds its rows (and costs) to the SOCP (:meth:`ConstraintFamily.add_to`),
3. says where the problem is infeasible, when the solver reports infeasibility and the family can
   tell (:meth:`ConstraintFamily.locate_infeasibility`),
4. measures itself on dense samples of the returned trajectory (:meth:`ConstraintFamily.measure`,
   and :meth:`ConstraintFamily.figures` for further numbers), which is the plan's verification,
5. says how Drake's Toppra states it, if it can (:meth:`ConstraintFamily.toppra_form`,
   :meth:`ConstraintFamily.add_to_toppra`), so the Toppra cross-check compares like with like,
6. takes part in the repair of a plan that fails the dense check (:mod:`drake_topt.repair`):
   per-sample ratios (:meth:`ConstraintFamily.ratios`) say which segments to refine; a family
   with a viscous term a3 c (:attr:`ConstraintFamily.uses_relaxed_speed`) adds the tangent rows
   of ``PathData.tangent``; one that :attr:`ConstraintFamily.accepts_margins` narrows its band by
   ``PathData.margins``. A family that does none of these is still verified, and refined around
   its worst sample.

The grid may be non-uniform (the repair refines it locally) and may repeat a point (the two
sides of a break of a C1 path, a segment of length zero): use ``data.grid.ds`` per segment.

A user-written family subclasses :class:`ConstraintFamily`, implements at least ``add_to`` and
``measure``, and is passed with ``plan(robot, path, constraints=[MyFamily(...)])``. Rows are added
through the :class:`~drake_topt.transcription.program.TranscriptionProgram` (sparse rows over the
stacked decision vector x = (a, b, c, ...) with a = s'', b = s'^2, c = s' at the grid points; see
:mod:`drake_topt.transcription.rows` for the row builders).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_topt.validation import nonnegative, positive

__all__ = ["ConstraintFamily", "PathData", "KnotDynamics", "ReversalDynamics", "LimitCheck",
           "band_check", "another_round", "band_ratios", "band_ratio_rows", "holds", "severity",
           "failing", "margin_factors", "joint_vector", "positive_number", "joint_band"]


@dataclasses.dataclass(frozen=True, eq=False)
class KnotDynamics:
    """The path's breaks inside grid segments (the knots of a joint spline, where h''' jumps).

    There the torque and the joint acceleration of the motion have a kink, and their peak between
    two grid points can sit on the knot itself, where neither the grid nor the midpoint rows look
    (bundled m16ib default path, N = 600: 1.0013 of a torque limit at a knot while every row held).
    Families enforce their limits at these points too; with ``PlanOptions.inner_rows`` the inner
    points of every segment (quarters, eighths) are among them (after the breaks), where the
    torque of a switch of s'' inside a segment peaks between the grid and midpoint rows.

    Attributes:
        seg: shape (K,), the grid segment j of each knot.
        theta: shape (K,), its position s_j + theta ds_j, 0 < theta < 1.
        dyn: :class:`~drake_topt.path_dynamics.PathDynamics` at the knots, exact (h, h', h'' and
            a1..a4 of (2), N m, link side; the Coulomb sign is sgn h'(s) at the knot).
    """

    seg: np.ndarray
    theta: np.ndarray
    dyn: object


@dataclasses.dataclass(frozen=True, eq=False)
class ReversalDynamics:
    """Where a joint's path speed h'_i changes sign (a Coulomb reversal, where its torque jumps by
    2 Fc_i), with the exact coefficients of (2) there: the rows of the torque families on either
    side of the jump (:func:`~drake_topt.constraints.torque.coulomb_reversal_rows`).

    Inside a segment the crossing is the root of h'_i itself (Newton's method inside the segment
    from the linear interpolation of the grid's h'_i); at an interior grid point where h'_i is
    exactly 0, that point (theta = 0). The coefficients are exact there, not interpolated between
    the grid points: on coarse grids the interpolation of a2 alone put the torque beside a
    reversal 0.7 % over its limit (PUMA 560, N = 100).

    Attributes:
        seg, joint: shape (R,), the grid segment j and the joint i of each row.
        theta: shape (R,), the position s_j + theta ds_j, 0 <= theta < 1.
        sign: shape (R,), the Coulomb sign of that side (+1, -1).
        dyn: :class:`~drake_topt.path_dynamics.PathDynamics` at those points (all joints; the
            families take the column of ``joint`` and the gravity term, with ``sign`` for the
            Coulomb term).
    """

    seg: np.ndarray
    joint: np.ndarray
    theta: np.ndarray
    sign: np.ndarray
    dyn: object


@dataclasses.dataclass(frozen=True, eq=False)
class PathData:
    """What a family sees of the problem when it adds, checks or locates its rows.

    Attributes:
        robot: the :class:`~drake_topt.robot.Robot`.
        grid: the :class:`~drake_topt.transcription.program.Grid` of path positions s in [0, 1].
        dyn: :class:`~drake_topt.path_dynamics.PathDynamics` at the grid points (h, h', h'' in rad
            per unit of s and its powers; a1..a4 of (2) in N m, link side).
        mid: the same at the segment midpoints (exact where the path has a break inside a
            segment, else interpolated; see ``planner``).
        friction: whether the plan models viscous and Coulomb friction (the paper) or the rigid
            body only.
        s_dot_start, s_dot_end: boundary path speeds s'(0), s'(1), 1/s.
        midpoint_rows: whether families also enforce their limits at segment midpoints
            (``PlanOptions.midpoint_rows``).
        path: the :class:`~drake_topt.path.JointPath` (for families that evaluate it elsewhere,
            e.g. at its breaks), or ``None``.
        tangent: ``None``, or in the relaxation repair of ``plan()`` the
            :class:`~drake_topt.repair.RelaxationTangent` (the previous solution's a, b at the grid
            and the points where families with a c term bound s' = sqrt(b) by its tangent).
        knots: ``None``, or the :class:`KnotDynamics` of the path's breaks that fall inside grid
            segments and of the ``inner_points`` of every segment (with ``midpoint_rows``,
            families also enforce their limits there).
        reversals: ``None``, or the :class:`ReversalDynamics` of the path's Coulomb reversals
            on this grid (with friction).
        inner_points: the fractions theta of every segment, besides its midpoint, where the
            limits also hold (``PlanOptions.inner_points``: the torque and acceleration families
            through ``knots``); empty: none.
        velocity_inner_points: the same for the velocity family's rows (``PlanOptions.inner_points``
            with ``velocity=True``).
        margins: ``None``, or the repair's local narrowing of the bands' half-widths per family
            name, (N,) fractions at the grid points (:func:`margin_factors`).
        row_margin: the fraction by which the torque families' rows narrow their bands'
            half-widths everywhere on this grid (``PlanOptions.row_margin_for``).
    """

    robot: object
    grid: object
    dyn: object
    mid: object
    friction: bool
    s_dot_start: float
    s_dot_end: float
    midpoint_rows: bool = True
    tangent: object = None
    path: object = None
    margins: dict | None = None
    row_margin: float = 0.0
    knots: object = None
    inner_points: tuple = ()
    velocity_inner_points: tuple = ()
    reversals: object = None

    def boundaries(self):
        """``(index, speed, name)`` of the two path ends with a nonzero boundary speed."""
        return [(k, v, name) for k, v, name in ((0, self.s_dot_start, "s_dot_start"),
                                                (-1, self.s_dot_end, "s_dot_end")) if v > 0.0]


@dataclasses.dataclass(frozen=True)
class LimitCheck:
    """How close a dense sample of the returned trajectory comes to one family's limits.

    Attributes:
        name: constraint family (``"torque"``, ``"velocity"``, ...).
        max_ratio: max over samples and joints of |value - centre| / half-width of the band
            (1 = on the limit; for symmetric limits this is max |value| / limit).
        s, t: path position and time (s) of the worst sample.
        joint: joint (or coordinate) name of the worst sample.
        value, limit: the worst value and the limit it is measured against, in ``unit``.
        unit: the family's unit (``"N m"``, ``"rad/s"``, ...).
    """

    name: str
    max_ratio: float
    s: float
    t: float
    joint: str
    value: float
    limit: float
    unit: str = ""

    def as_dict(self) -> dict:
        """JSON-ready, units in the keys."""
        return {"max_ratio": self.max_ratio, "s": self.s, "t_s": self.t, "joint": self.joint,
                "value": self.value, "limit": self.limit, "unit": self.unit}

    def __repr__(self):
        return (f"LimitCheck({self.name}: {self.max_ratio:.5f} of limit at s={self.s:.4f}, "
                f"t={self.t:.4f} s, {self.joint})")


def band_ratios(values, lower, upper) -> np.ndarray:
    """|value - centre| / half-width of the band, shape (K, m), for ``values`` (K, m) against
    per-column bands [lower, upper] (m,) or (K, m) (1 = on the limit; NaN for a NaN value).

    A band with an infinite end (a joint without that limit) has no centre: there a value inside
    the band has ratio 0 and one outside it an infinite ratio."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    with np.errstate(invalid="ignore"):  # inf - inf in a band without a limit
        centre, half = 0.5 * (upper + lower), 0.5 * (upper - lower)  # broadcast
        deviation = np.abs(values - centre)
    finite = np.isfinite(lower) & np.isfinite(upper)
    if np.all(half > 0) and np.all(finite):
        return deviation / half
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = deviation / half
    # A zero-width band (e.g. the zero-acceleration end of a ramp) counts a deviation as infinite.
    ratio = np.where(half > 0, ratio, np.where(deviation > 0, np.inf, deviation))
    if np.all(finite):
        return ratio
    values = np.asarray(values, float)
    with np.errstate(invalid="ignore"):
        inside = np.where((values >= lower) & (values <= upper), 0.0, np.inf)
    return np.where(finite, ratio, np.where(np.isnan(values), np.nan, inside))


def holds(check, tolerance: float) -> bool:
    """Whether a :class:`LimitCheck` is within ``1 + tolerance`` of its limit (a NaN one is
    not)."""
    return bool(check.max_ratio <= 1.0 + tolerance)


def severity(check) -> float:
    """A :class:`LimitCheck`'s ratio for ranking checks, a NaN one (a NaN sample) above every
    other."""
    return np.inf if np.isnan(check.max_ratio) else check.max_ratio


def failing(checks, tolerance: float) -> list:
    """The checks (:class:`LimitCheck`) of ``checks`` that do not hold (:func:`holds`) within
    ``tolerance``, worst (:func:`severity`) first."""
    return sorted((c for c in checks if not holds(c, tolerance)), key=lambda c: -severity(c))


def _band_rows(values, lower, upper, worst, column, nan):
    """Per row k of ``values`` (K, m) against per-column bands (m,), in the operations of
    :func:`band_ratios` (so the ratios are bitwise its ones, an infinite end of a band as
    there): whether the row has a NaN ratio (``nan[k]``), the first column with one if so, else
    of the largest ratio (``column[k]``), and that largest ratio (``worst[k]``, NaN where the row
    has a NaN)."""
    K, m = values.shape
    for k in range(K):
        best, col, seen = -np.inf, 0, False
        for j in range(m):
            lo, hi, x = lower[j], upper[j], values[k, j]
            if abs(lo) < np.inf and abs(hi) < np.inf:
                half = 0.5 * (hi - lo)
                deviation = abs(x - 0.5 * (hi + lo))
                if half > 0:
                    r = deviation / half
                else:
                    r = np.inf if deviation > 0 else deviation
            else:  # no centre: inside the band 0, outside it inf
                r = x if x != x else (0.0 if lo <= x <= hi else np.inf)
            if r != r:
                best, col, seen = r, j, True
                break
            if j == 0 or r > best:
                best, col = r, j
        worst[k], column[k], nan[k] = best, col, seen


_BAND_KERNEL = []


def _band_kernel():
    """:func:`_band_rows` compiled by Numba with one signature, cached like
    :mod:`drake_topt._rnea_kernel`; ``None`` where Numba does not load."""
    if not _BAND_KERNEL:
        try:
            from numba import njit, types
        except ImportError:  # pragma: no cover - numba is a dependency
            _BAND_KERNEL.append(None)
            return None
        f8 = types.float64
        rows, band = types.Array(f8, 2, "A", readonly=True), types.Array(f8, 1, "A", readonly=True)
        _BAND_KERNEL.append(njit(types.void(rows, band, band, f8[::1], types.int64[::1],
                                            types.boolean[::1]),
                                 cache=True, error_model="numpy")(_band_rows))
    return _BAND_KERNEL[0]


def _worst_per_row(values, lower, upper):
    """``(worst, column, nan)`` of :func:`_band_rows` for (K, m) float ``values`` against
    per-column bands (m,): in one compiled pass where the kernel loads, else from
    :func:`band_ratios` (bands (K, m) too)."""
    values = np.asarray(values)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    kernel = _band_kernel()
    if (kernel is None or values.ndim != 2 or values.dtype != np.float64
            or lower.shape != (values.shape[1],) or upper.shape != lower.shape):
        ratio = band_ratios(values, lower, upper)
        nan = np.isnan(ratio)
        column = np.where(nan.any(axis=1), np.argmax(nan, axis=1), np.argmax(ratio, axis=1))
        return ratio[np.arange(ratio.shape[0]), column], column, nan.any(axis=1)
    K = values.shape[0]
    worst, column, nan = np.empty(K), np.empty(K, dtype=np.int64), np.empty(K, dtype=bool)
    kernel(values, lower, upper, worst, column, nan)
    return worst, column, nan


def band_ratio_rows(values, lower, upper) -> np.ndarray:
    """The largest :func:`band_ratios` ratio of each row, shape (K,), NaN where the row has a
    NaN: ``band_ratios(values, lower, upper).max(axis=1)``, in one compiled pass."""
    return _worst_per_row(values, lower, upper)[0]


def band_check(name, values, lower, upper, s, t, labels, unit: str = "") -> LimitCheck:
    """:class:`LimitCheck` of ``values`` (K, m) against per-column bands [lower, upper] (m,) or
    (K, m), in ``unit``: the largest ratio (the first of equal ones, in row-major order), or
    the first NaN one (a NaN value fails every check)."""
    worst, column, nan = _worst_per_row(values, lower, upper)
    k = int(np.argmax(nan)) if nan.any() else int(np.argmax(worst))
    j = int(column[k])
    lo = float(np.broadcast_to(np.asarray(lower, float), values.shape)[k, j])
    hi = float(np.broadcast_to(np.asarray(upper, float), values.shape)[k, j])
    x = values[k, j]
    if np.isfinite(lo) and np.isfinite(hi):
        limit = hi if x >= 0.5 * (hi + lo) else lo
    else:  # the end it is beyond, else the finite one (+inf without either)
        limit = lo if x < lo or (np.isfinite(lo) and not np.isfinite(hi) and not x > hi) else hi
    return LimitCheck(name, float(worst[k]), float(s[k]), float(t[k]), str(labels[j]),
                      float(values[k, j]), float(limit), unit)


def margin_factors(data: PathData, name: str, *, row_margin: bool = False):
    """Factors (g (N, 1), g_mid (N - 1, 1)) <= 1 by which a family named ``name`` narrows its band
    (half-width) at the grid points and segment midpoints: 1 - the repair's local margins
    (``data.margins``), 1 where there are none; with ``row_margin``, times 1 - the grid's
    ``data.row_margin`` (``PlanOptions.row_margin``)."""
    N = data.grid.num_points
    margin = (data.margins or {}).get(name)
    margin = np.zeros(N) if margin is None else np.asarray(margin, float)
    whole = 1.0 - data.row_margin if row_margin else 1.0
    return (whole * (1.0 - margin))[:, None], \
        (whole * (1.0 - np.maximum(margin[:-1], margin[1:])))[:, None]


# ---------------------------------------------------------------------------------------------
# Validation helpers for family constructors
# ---------------------------------------------------------------------------------------------
def joint_vector(robot, value, what: str, *, positive: bool = False) -> np.ndarray:
    """A per-joint vector argument as a read-only float array (n,); a string is refused."""
    if isinstance(value, str):
        raise ValueError(f"{what} must be an array of one number per joint, got {value!r}")
    arr = np.array(robot.check_joint_vector(value, what, positive=positive), float)
    arr.setflags(write=False)
    return arr


def joint_band(robot, lower, upper, what: str):
    """Validated (lower, upper), each (n,), with lower < upper for every joint."""
    lower = joint_vector(robot, lower, f"{what}_lower")
    upper = joint_vector(robot, upper, f"{what}_upper")
    bad = np.flatnonzero(~(lower < upper))
    if bad.size:
        i = bad[0]
        raise ValueError(f"{what}_lower must be below {what}_upper; joint {robot.joint_names[i]!r} "
                         f"has [{lower[i]}, {upper[i]}]")
    return lower, upper


def positive_number(value, what: str, *, allow_zero: bool = False) -> float:
    """Kept for user-written families (public in ``__all__``): use
    :func:`drake_topt.validation.positive`, or :func:`~drake_topt.validation.nonnegative` for
    ``allow_zero=True``, which it calls."""
    return (nonnegative if allow_zero else positive)(value, what)


def another_round(history, tolerance: float, *, improvement: float,
                  optimistic_gap: float | None = None) -> bool:
    """The stopping rule of a family met in convex rounds (an optimistic relaxation first, then
    conservative linearizations): ``history`` holds ``(traversal time, worst ratio at the rows)``
    of every round so far, the last one just solved. Another round while the limit is broken (by
    more than ``tolerance``); none after an optimistic round that holds it (its optimum); after a
    conservative round, none when it is within ``optimistic_gap`` (relative, if given) of the
    optimistic round's time, another when the previous round was linearized at an infeasible
    point, else another while the time still improves by more than ``improvement``."""
    time, ratio = history[-1]
    if ratio > 1.0 + tolerance:
        return True
    if len(history) == 1:
        return False
    optimistic = history[0][0]
    if optimistic_gap is not None and time - optimistic <= optimistic_gap * optimistic:
        return False
    previous_time, previous_ratio = history[-2]
    if previous_ratio > 1.0 + tolerance:
        return True
    return previous_time - time > improvement * previous_time


# ---------------------------------------------------------------------------------------------
# The protocol
# ---------------------------------------------------------------------------------------------
class ConstraintFamily:
    """Base class of the constraint families (see the module docstring for the protocol).

    Subclasses set :attr:`name` (the key of the family in ``result.verification.checks``; unique
    within one plan) and implement :meth:`add_to` and :meth:`measure`; the other methods have
    neutral defaults.
    """

    #: Family name in reports and in ``verification.checks``.
    name: str = "family"

    def add_to(self, tp, data: PathData) -> None:
        """Add this family's rows (and costs) to the transcription ``tp``."""
        raise NotImplementedError(f"{type(self).__name__}.add_to")

    def reset(self) -> None:
        """Forget the state of a previous plan (called once at the start of every ``plan()``)."""

    def wants_another_round(self, data: PathData, solution, tolerance: float) -> bool:
        """After a solve: whether the family needs the problem transcribed and solved again (a
        family whose rows linearize a non-convex limit at the previous solution, e.g.
        :class:`~drake_topt.constraints.torque_rate.TorqueRateLimits`). ``solution`` has grid
        arrays ``s, a, b, c`` and ``traversal_time`` (s)."""
        return False

    def check_boundary_speeds(self, data: PathData) -> None:
        """Raise :class:`~drake_topt.errors.InfeasiblePathError` when a nonzero boundary speed
        breaks this family's limits at the path end (before any solve)."""

    def locate_infeasibility(self, data: PathData):
        """After the solver reported infeasibility: an
        :class:`~drake_topt.errors.InfeasiblePathError` naming s, joint and this family where the
        family can show that its own limits admit no motion, else ``None``."""
        return None

    def measure(self, motion):
        """A :class:`LimitCheck` of the dense samples ``motion``
        (:class:`~drake_topt.verification.DenseMotion`), or ``None`` for a family that only adds
        a cost."""
        raise NotImplementedError(f"{type(self).__name__}.measure")

    def ratios(self, motion):
        """Per dense sample, the largest ratio of this family's limit (as in :meth:`measure`),
        shape (K,), or ``None`` when the family does not say (the repair then refines around the
        worst sample only)."""
        return None

    #: Whether :meth:`ratios` of a sample depends on that sample alone (not on its neighbours,
    #: as a rate does): then the dense verification searches between the samples around its
    #: largest ratios (:func:`~drake_topt.verification.sample_motion`), on samples in any order.
    pointwise_ratios: bool = False

    #: Whether the family narrows its band by ``data.margins`` (:func:`margin_factors`), so that
    #: the repair can tighten it locally where the dense check fails between grid points.
    accepts_margins: bool = False

    #: Whether the family's rows contain the relaxed s' = c (a viscous term a3 c), so that the
    #: relaxation c^2 <= b can let its returned motion (which moves at sqrt(b)) break it.
    uses_relaxed_speed: bool = False

    #: Whether the family needs a C2 path (a torque rate: the torque jumps where h'' jumps), so
    #: that ``plan()`` refuses a path with curvature breaks.
    needs_c2_path: bool = False

    #: The ramp shape (:mod:`drake_topt.constraints.ramps`) that pins q'' = 0 at the path ends, or
    #: ``None``: the time law then lets a rest end start at a = 0, and the repair tightens
    #: (instead of refining) inside the ramp's end windows.
    ramp = None

    #: Points the initial grid adds between a rest end and its neighbour, at ds 2^-k (k = 1 ..
    #: rest_grading) from the end, for a family whose motion leaves rest in a way a uniform grid
    #: resolves slowly (a jerk limit: s'' grows like s^(1/3) there), or 0.
    rest_grading: int = 0

    #: Whether the family adds a jerk cost to the objective (the row screening's ``auto`` then
    #: screens: ``PlanOptions.screens(jerk_penalty=...)``).
    adds_jerk_cost: bool = False

    #: Whether every row of the family in a first solve is a pointwise bound on (s'', s'^2, s')
    #: registered for the pooled reduction (``tp.add_pointwise_rows``) or a speed bound on s'^2
    #: recorded with ``tp.limit_b``, so that the time-optimal profile integrated from the
    #: program's rows (:mod:`drake_topt.transcription.integration_predictor`) heeds the family: a
    #: time-optimal plan whose families all are is row-screened from that profile. (Rows a
    #: repair round adds, such as the torque's tangent rows, are screened from the previous
    #: solution.) A wrong True costs screened solves, never the optimum: the screen is exact.
    integrable: bool = False

    #: The per-joint acceleration (rad/s^2, shape (n,)) that normalizes the total acceleration
    #: change of (15) in the ``jerk_penalty`` figure, or ``None`` (the first family that gives one
    #: sets the figure).
    jerk_normalization = None

    #: Whether the family carries one value per joint of the robot, so that its ``joint_names``
    #: must be the robot's (the library's families); otherwise ``joint_names`` (if any) may name a
    #: subset of the robot's joints.
    builtin_per_joint: bool = False

    #: Whether the family is the link-side torque band (``lower``, ``upper``, N m) that the Toppra
    #: cross-check (:mod:`drake_topt.toppra_check`) reports its comparison against.
    toppra_torque: bool = False

    def relaxation_error(self, data: PathData, b, c):
        """For a family that :attr:`uses_relaxed_speed`: by how much (in ratio of its limit) the
        returned motion, which moves at s' = sqrt(b), can differ at each grid point from the rows
        the solver held with s' = c, shape (N,); ``None`` when the family does not say (the repair
        then assumes the gap explains any excess near it)."""
        return None

    def figures(self, motion) -> dict:
        """Further numbers of the dense samples for the verification record (name -> value)."""
        return {}

    def describe(self) -> dict:
        """JSON-ready description of the family's data (units in the keys), for ``result.options``."""
        return {}

    def toppra_form(self):
        """The family as Drake's Toppra can state it (itself, or a simplified copy), or ``None``
        when Toppra cannot state it; the cross-check gives both planners the same families."""
        return None

    def add_to_toppra(self, toppra, discretization) -> None:
        """Add the family to a ``pydrake.multibody.optimization.Toppra`` instance."""
        raise NotImplementedError(f"{type(self).__name__} has no Drake Toppra form")

    def __repr__(self):
        return f"{type(self).__name__}({self.name!r})"
