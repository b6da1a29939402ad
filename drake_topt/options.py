"""``PlanOptions``: how a plan is computed (grid, solver, objective, regularization, verification).

One dataclass used by :func:`drake_topt.plan` (``options=`` or the same names as keywords), by the
problem files (``options:`` in :class:`~drake_topt.problem_file.PlanProblem`) and by the command line.
What the robot must respect (limits, boundary speeds) is not here: those are the constraint
families and ``plan()``'s limit keywords.

No ``from __future__ import annotations``: ``pydrake.common.yaml`` reads the field types.
"""

import dataclasses
import numbers
import typing

from drake_topt._deprecation import torque_midpoints_as_midpoint_rows
from drake_topt.validation import integer, nonnegative, positive

__all__ = ["PlanOptions", "SOLVER_NAMES", "OBJECTIVE_NAMES", "INNER_ROWS_QUARTERS_SEGMENTS",
           "INNER_VELOCITY_ROWS_SEGMENTS", "INNER_VELOCITY_END_EIGHTHS_SEGMENTS",
           "ROW_MARGIN_AT_100_SEGMENTS", "ROW_MARGIN_MAX"]

#: Conic solvers ``PlanOptions.solver`` accepts.
SOLVER_NAMES = ("clarabel", "scs")
#: Objectives ``PlanOptions.objective`` accepts: the two discretizations of the traversal time of a
#: time-optimal plan ("time" is "segment"), and the objectives of a plan with a given duration
#: (``plan(..., duration=T)``; they need one, and a duration needs one of them).
OBJECTIVE_NAMES = ("segment", "paper", "time", "jerk", "torque_reserve")


#: The largest grid ``plan()`` accepts (its coefficients alone take N x n x 7 floats, and Clarabel
#: needs about 50 ms per iteration at N = 4800 on a 2-core machine).
MAX_NUM_POINTS = 1_000_000

#: ``PlanOptions.inner_rows="auto"``: quarters on grids of at most this many segments, else none
#: (the midpoints only).
#:
#: On coarse grids the limits bend between the rows at the grid points and midpoints by more
#: than the verification's tolerance (the torque of a switch of s'' peaks between them), so that
#: most first solves need a repair solve (on 48 random paths of the bundled arms: 35 at N = 400,
#: 28 at 600, 15 at 800; with the quarter rows 9, 5 and 1). On fine grids few do, and the quarter
#: rows (about 60 % more rows) cost more than those repairs: median whole call with / without
#: them 0.80 at N = 400, 0.79 at 600, 1.40 at 800. Eighths do not pay at N = 100 either (24 paths:
#: 20 first solves verified against 13 with quarters, but 70 % more rows: median 33.3 against
#: 28.9 ms, mean 38.3 against 35.6 ms; docs/benchmarks.md, section 14).
INNER_ROWS_QUARTERS_SEGMENTS = 600
#: ... and the velocity rows at the quarters on grids of at most this many (they bend less: on 24
#: random paths of the bundled arms, with the torque rows at the quarters, first solves verified
#: with / without the velocity quarter rows 13 / 5 at N = 100, 14 / 9 at 200, 16 / 13 at 300,
#: 21 / 20 at 400, and the median whole call 0.61, 0.65, 1.00 and 1.09 of the one without).
INNER_VELOCITY_ROWS_SEGMENTS = 300
#: ... and also at the first and last eighth of every segment on grids of at most this many.
#: A motion that reaches a speed limit at a grid point, with the rows at the quarter and the
#: grid point binding, bends its b (quadratic in s) above the limit between them, peaking at the
#: seventh eighth: 0.10-0.16 % at 100 segments (the verification's tolerance is 0.1 %), 5 of the 6
#: first solves that failed on the 19 benchmark paths at N = 100. The excess shrinks with ds^2,
#: below the tolerance from about 125 segments (docs/benchmarks.md, section 19).
INNER_VELOCITY_END_EIGHTHS_SEGMENTS = 125

#: ``PlanOptions.row_margin="auto"``: the torque rows (and the motor-torque rows) narrow the
#: bands' half-widths by this fraction on a grid of 100 segments, by (100 / segments)^2 of it on
#: others (the torque bends between the rows by O(ds^2)), at most :data:`ROW_MARGIN_MAX`, and not
#: at all on grids without the inner rows (more than :data:`INNER_ROWS_QUARTERS_SEGMENTS`
#: segments). The verification checks the limits themselves.
#:
#: Between the quarter rows the torque still peaks a few tenths of a percent above its limit next
#: to a switch of s'' or a rest end, so without it about half the first solves on coarse grids
#: need a repair solve; the margin costs a traversal time a few 1e-4 longer at N = 100. The
#: velocity rows take none: a velocity margin lengthens every motion that rides a speed limit by
#: the whole margin. Measurements: docs/benchmarks.md, section 15.
ROW_MARGIN_AT_100_SEGMENTS = 2e-3
ROW_MARGIN_MAX = 1e-2


@dataclasses.dataclass
class PlanOptions:
    """Options of one plan. Every field is validated on construction (and by :meth:`validate`,
    for options the YAML loader filled in), naming the field."""

    # --- grid
    num_points: int = 1200  # N, grid points uniform in s in [0, 1] (refined by the repair), >= 4
    midpoint_rows: bool = True  # also enforce the limits at segment midpoints (and near rest)
    # with midpoint_rows, the limits also at s_j + (k / m) ds_j, k = 1 .. m - 1, of every segment:
    # m = inner_rows, an even number (2: the midpoints only, 4: quarters, 8: eighths) or "auto":
    # 4 on grids of at most INNER_ROWS_QUARTERS_SEGMENTS segments (the velocity rows up to
    # INNER_VELOCITY_ROWS_SEGMENTS, with the first and last eighths too up to
    # INNER_VELOCITY_END_EIGHTHS_SEGMENTS), else 2 (where they spare the repair solve that a first
    # solve on a coarse grid needs more often than not)
    inner_rows: typing.Union[int, str] = "auto"
    # the torque (and motor-torque) rows narrow their bands' half-widths by this fraction, so
    # that the torque between the rows stays inside the limits: a number in [0, 0.1) or "auto"
    # (ROW_MARGIN_AT_100_SEGMENTS (100 / segments)^2 on the grids with inner rows, else 0);
    # the verification checks the limits themselves
    row_margin: typing.Union[float, str] = "auto"
    # --- model
    friction: bool = True  # plan with viscous and Coulomb friction (False: rigid body, as Toppra)
    # --- objective
    # time-optimal: "segment" (exact at zero speed; "time" is the same) or "paper" (eq. (9) with
    # alpha); with plan(duration=T): "jerk" (total jerk (14)-(15)) or "torque_reserve"
    objective: str = "segment"
    alpha: float = 0.01  # the paper's interior end-point offset in (0, 1) (objective "paper" only)
    s_ddot_regularization: float = 1e-4  # s^5, weight of sum ds (a_{j+1} - a_j)^2; 0: paper's pure
    # --- solver
    solver: str = "clarabel"  # "clarabel" or "scs"
    fallback: bool = False  # after Clarabel failed twice (fast, then careful), also try SCS;
    # off by default: SCS needs ~10^5 iterations (minutes) at the tolerances the plans need, so an
    # automatic SCS retry turned a failure into a long wait (solver="scs" chooses it outright)
    max_rounds: int = 8  # most solves of the rounds that families ask for (e.g. torque rate)
    # solve with the rows that can bind, re-add the violated ones (exact): True, False or "auto",
    # which screens the time-optimal plans from their integrated bang-bang profile and the plans
    # with a total-jerk penalty from a coarse solve (True: every plan, the others from a coarse
    # solve too); see drake_topt.transcription.screening
    row_screening: typing.Union[bool, str] = "auto"
    # --- verification
    verify_samples: int = 4  # dense verification samples per grid segment, >= 1
    control_period: float = 1e-3  # s; the dense verification also samples every control_period
    #   from the start (the rate at which a controller receives the motion; 1 kHz: Franka)
    verify_tolerance: float = 1e-3  # relative excess over a limit that still passes
    # --- repair (drake_topt.repair): what plan() does when the dense verification fails
    repair: bool = True  # repair, then return a verified plan or raise PlanVerificationError;
    #                      False: the paper's single solve, returned with a warning
    relaxation_gap_tolerance: float = 1e-6  # relative gap (sqrt(b) - c) / sqrt(b) to repair
    repair_improvement: float = 1e-4  # relaxation rounds stop below this relative gain in t_f
    max_repair_rounds: int = 12  # most solves after the first (relaxation and refinement)
    local_repair: str = "tighten"  # limits exceeded between grid points: "tighten" the bands
    #   there by the measured excess (fewer solves: analysis/robustness.py) or "refine" the grid
    #   there; either falls back to the other when it stops shrinking the excess

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        integer(self.num_points, "num_points", minimum=4, maximum=MAX_NUM_POINTS)
        integer(self.verify_samples, "verify_samples", minimum=1)
        integer(self.max_rounds, "max_rounds", minimum=1)
        integer(self.max_repair_rounds, "max_repair_rounds", minimum=0)
        positive(self.relaxation_gap_tolerance, "relaxation_gap_tolerance")
        positive(self.repair_improvement, "repair_improvement")
        for name in ("midpoint_rows", "friction", "fallback", "repair"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if not (isinstance(self.row_screening, bool) or self.row_screening == "auto"):
            raise ValueError(f"row_screening must be True, False or 'auto', got "
                             f"{self.row_screening!r}")
        if self.inner_rows != "auto":
            m = integer(self.inner_rows, "inner_rows (or 'auto')", minimum=2, maximum=16)
            if m % 2:
                raise ValueError(f"inner_rows must be even (the midpoint is one of its points), "
                                 f"got {m}")
            self.inner_rows = m
        if self.row_margin != "auto":
            if isinstance(self.row_margin, bool) or not isinstance(self.row_margin, numbers.Real):
                raise ValueError(f"row_margin must be a number in [0, 0.1) or 'auto', got "
                                 f"{self.row_margin!r}")
            if not (0.0 <= float(self.row_margin) < 0.1):
                raise ValueError(f"row_margin must be in [0, 0.1) (a fraction of each torque "
                                 f"band's half-width), got {self.row_margin!r}")
            self.row_margin = float(self.row_margin)
        if self.local_repair not in ("refine", "tighten"):
            raise ValueError(f"local_repair must be 'refine' or 'tighten', got "
                             f"{self.local_repair!r}")
        if self.solver not in SOLVER_NAMES:
            raise ValueError(f"unknown solver {self.solver!r}; choose one of {list(SOLVER_NAMES)}")
        if self.objective not in OBJECTIVE_NAMES:
            raise ValueError(f"unknown objective {self.objective!r}; choose one of "
                             f"{list(OBJECTIVE_NAMES)}")
        nonnegative(self.alpha, "alpha")
        if not (0.0 < self.alpha < 1.0):
            raise ValueError(f"alpha must be in (0, 1), got {self.alpha!r}")
        nonnegative(self.s_ddot_regularization, "s_ddot_regularization")
        nonnegative(self.verify_tolerance, "verify_tolerance")
        positive(self.control_period, "control_period (s)")

    @classmethod
    def field_names(cls) -> tuple:
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **changes) -> "PlanOptions":
        """A copy with ``changes`` (``None`` values are ignored: "not given").

        ``torque_midpoints`` is the deprecated name of ``midpoint_rows`` (it warns; giving both
        is a ``ValueError``)."""
        changes = {k: v for k, v in changes.items() if v is not None}
        if "torque_midpoints" in changes:
            changes["midpoint_rows"] = torque_midpoints_as_midpoint_rows(
                changes.pop("torque_midpoints"), changes.get("midpoint_rows"))
        unknown = sorted(set(changes) - set(self.field_names()))
        if unknown:
            raise ValueError(f"unknown plan options {unknown}; PlanOptions has "
                             f"{list(self.field_names())}")
        for name in ("midpoint_rows", "friction", "fallback", "repair", "row_screening"):
            if name in changes and type(changes[name]).__module__ == "numpy" \
                    and type(changes[name]).__name__ in ("bool_", "bool"):  # numpy 1 and 2
                changes[name] = bool(changes[name])
        return dataclasses.replace(self, **changes)

    def screens(self, *, jerk_penalty: bool, time_optimal: bool = False) -> bool | str:
        """How a plan is row-screened (:func:`~drake_topt.solve.solve_transcription`):
        ``"integration"`` (from the integrated time-optimal profile) for a ``time_optimal`` plan
        (no duration, no jerk penalty, every family ``integrable``), else ``"coarse"`` (from a
        solve on a coarse grid); ``False``: not screened. ``row_screening="auto"`` screens the
        time-optimal plans and those with a total-jerk penalty (``jerk_penalty``), True every
        plan, False none."""
        if self.row_screening is False or (self.row_screening == "auto" and not jerk_penalty
                                           and not time_optimal):
            return False
        return "integration" if time_optimal and not jerk_penalty else "coarse"

    def inner_points(self, num_segments: int, *, velocity: bool = False) -> tuple:
        """The fractions theta of each segment, besides its midpoint, where a grid of
        ``num_segments`` segments has rows (:data:`INNER_ROWS_QUARTERS_SEGMENTS` for
        ``inner_rows="auto"``; with ``velocity``, where the velocity rows are:
        :data:`INNER_VELOCITY_ROWS_SEGMENTS`, and the first and last eighths up to
        :data:`INNER_VELOCITY_END_EIGHTHS_SEGMENTS`); none without ``midpoint_rows``."""
        if not self.midpoint_rows:
            return ()
        m = self.inner_rows
        if m == "auto":
            if velocity and num_segments <= INNER_VELOCITY_END_EIGHTHS_SEGMENTS:
                return (0.125, 0.25, 0.75, 0.875)
            most = INNER_VELOCITY_ROWS_SEGMENTS if velocity else INNER_ROWS_QUARTERS_SEGMENTS
            m = 4 if num_segments <= most else 2
        return tuple(k / m for k in range(1, m) if 2 * k != m)

    def row_margin_for(self, num_segments: int) -> float:
        """The fraction by which the torque rows of a grid of ``num_segments`` segments narrow
        their bands' half-widths (``row_margin``; "auto": :data:`ROW_MARGIN_AT_100_SEGMENTS`
        (100 / segments)^2, at most :data:`ROW_MARGIN_MAX`, on grids with inner rows, else 0)."""
        if self.row_margin != "auto":
            return float(self.row_margin)
        if not self.inner_points(num_segments):
            return 0.0
        return min(ROW_MARGIN_AT_100_SEGMENTS * (100.0 / max(num_segments, 1)) ** 2,
                   ROW_MARGIN_MAX)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)
