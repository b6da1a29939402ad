"""Row screening: solve with the rows that can bind, check the others, add the violated ones.

Most inequality rows of the transcription (torque, acceleration, speed limits at the grid points,
the segment midpoints and the Coulomb reversals) are slack at the optimum: a time-optimal motion
rides one limit at a time. Each interior-point iteration factors every row, so leaving out the
slack ones makes every iteration cheaper. The screen is exact by construction:

1. a *predictor*: for a time-optimal plan, the bang-bang profile integrated forward and backward
   from the program's own pointwise rows (:mod:`drake_topt.transcription.integration_predictor`,
   about 0.25 ms at N = 200); otherwise (a total-jerk penalty) the same problem on a coarse subset
   of the grid points (the pointwise rows of the families there and the speed bounds on b = s'^2
   that the program records; no Drake calls), whose solution is interpolated onto the fine grid;
2. the fine program keeps, of every linear inequality binding over a, b, c only, the rows whose
   slack at the prediction (or at the prediction shifted by one coarse segment either way, which
   covers misplaced switching points) is below a margin;
3. after each solve every dropped row is evaluated at the solution; violated rows (and the
   dropped rows close to binding there) are put back and the program is solved again. When no
   dropped row is violated, the solution is feasible for the complete program and optimal for a
   relaxation of it, hence optimal for the complete program.

The bindings are restored to their complete rows at the end, so the program is unchanged for its
caller. A repair round (:mod:`drake_topt.repair`) skips step 1: its prediction is the previous
solve's solution on the same grid.

When it is used: ``PlanOptions.row_screening`` is ``"auto"`` by default, which screens the
time-optimal programs (no total-jerk penalty and not a duration's, every family ``integrable``:
torque, motor torque, velocity, acceleration and Cartesian speed limits; a duration plan's
shortest-time solve is one) from their integrated profile on grids of at least
``solve.PREDICTION_MIN_POINTS`` points, and the plans with a total-jerk penalty from the coarse
predictor (True screens every plan, False none). A screen from the integrated profile keeps every
row next to a slow end (:func:`slow_end_points`).

* time-optimal plans, from the integrated profile (``analysis/bench_planner.py``'s 19 paths: the
  default and five random paths on each bundled arm, one random path on each of seven published
  arms; 2026-12-20): at N = 50, 100, 200, 400, 1200 and 4800 every one of the 114 plans needed
  one screened solve, its first solve passed or failed the dense verification exactly as the
  complete program's did, and the traversal times agree with the complete program's to 8.2e-6.
  The screened solve keeps a median 63, 58, 52, 46 and 55 % of the rows at N = 50, 100, 200,
  400 and 1200, and takes a median 0.66-0.81 of the complete solve's time; the profile costs
  0.13-0.9 ms. Without the rows next to the slow ends, 4 of the 12 bundled-arm first solves at
  N = 4800 failed their dense verification there (torque 0.3-0.6 % over; see the pure plans
  below).

Measured with the coarse predictor (``analysis/bench_planner.py``, the default and five random
paths on each bundled arm, 2 cores):

* smooth plans (the robots' Section V settings): the whole ``plan()`` call takes 0.86-0.92
  (median; eight runs) of the complete program's at N = 1200 and 0.82-0.89 at N = 4800 (five
  runs); every one of the 24 needed a single screened solve. The jerk slacks and their rows are
  not screened (they carry the objective), so the screen removes 14-28 % of the KKT system's
  dimensions (5-12k rows of 25-30k at N = 1200);
  the smoother optimum is predicted well by the coarse grid. Traversal times agree with the
  complete program's to 6e-7 at N = 1200 and 1.6e-5 at N = 4800 (4.3e-7 and 9.0e-6 at step
  fraction 0.95); the screened ones are within 1.3e-6 and 1.7e-5 of tight-tolerance solves (at
  N = 4800 under the paper's linear ramp the solver resolves a smooth t_f to about 1e-5,
  screened or not: its tight references stop at "AlmostSolved" and differ by up to 5.7e-6; with a
  power ramp the plans are within 5.1e-7 of them). On the 42 screened plans of the randomized suite
  (``analysis/robustness.py --cases 500``, N = 400-2000, with and without the screen): 39 in one
  screened solve and 3 in two, the same outcome in every case, t_f within 8.3e-7, 0.76 of the
  time;
* pure plans: 0.93-1.02 of the complete program's at N = 1200 (three paths in twelve needed two or
  three screened solves: the bang-bang switching points move between the coarse and the fine
  grid) and 1.11-1.30 at N = 4800, so they are screened from the integrated profile instead. At
  N = 4800 the screened first solve of two random m16ib paths failed its dense verification next
  to the resting start (torque 0.3-0.6 % over between grid points, where the complete program's
  passes): there the screened solution's b is 0.5 % off the collocation of its own a, which the
  solver's absolute feasibility tolerance allows where b is small, and the junction of
  ``time_law.collocate_near_rest`` carries that offset. The repair then tightened the bands, which
  moved t_f by 1.2e-4 and 6.0e-4 (the plans are verified, as always).

Rows of the program are scaled so that a bound is O(1) (torque rows by the band's
half-width, acceleration rows by the limit, speed rows as w b <= 1), so one margin fits all.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp

__all__ = ["ScreenedRows", "coarse_prediction", "screenable_bindings"]

#: Rows with slack below this (in the rows' O(1) scaled units) at the prediction are kept; after
#: a solve that violates dropped rows, also the dropped rows this close to binding at that
#: solution are put back (they would likely bind once the violated rows move it). Measured on the
#: bundled m16ib path at N = 800: 0.2 needed one solve, 0.05 three and 0 four.
PREDICTION_MARGIN = 0.2
#: A dropped row counts as violated above this (scaled units; Clarabel's feasibility tolerance is
#: 1e-7 relative).
VIOLATION_TOLERANCE = 1e-6


@dataclasses.dataclass(eq=False)
class ScreenedRows:
    """One linear inequality binding whose rows are screened.

    Attributes:
        binding: the ``LinearConstraint`` binding.
        A: its complete rows, sparse (rows, 3N) over (a, b, c).
        lo, hi: their bounds.
        keep: bool (rows,), the rows currently in the binding.
        A_binding: the complete rows over the binding's own variables.
    """

    binding: object
    A: sp.csr_matrix
    lo: np.ndarray
    hi: np.ndarray
    keep: np.ndarray
    A_binding: sp.csr_matrix

    def slack(self, abc: np.ndarray) -> np.ndarray:
        """Signed slack min(A x - lo, hi - A x) of every row at the stacked (a, b, c)."""
        y = self.A @ abc
        with np.errstate(invalid="ignore"):
            return np.minimum(y - self.lo, self.hi - y)

    def apply(self) -> None:
        k = self.keep
        self.binding.evaluator().UpdateCoefficients(self.A_binding[k], self.lo[k], self.hi[k])

    def restore(self) -> None:
        self.binding.evaluator().UpdateCoefficients(self.A_binding, self.lo, self.hi)


def screenable_bindings(tp) -> list:
    """The bindings of ``tp.add_linear`` whose rows involve a, b, c only (others, such as rows
    with the jerk or torque-rate slacks, are never screened). Such a binding's variables are the
    first columns of the stacked x, in order (a prefix of it), so its columns are the program's.
    The rows are those the program recorded (``tp.rows_of``), not Drake's copy of them."""
    N = tp.N
    out = []
    for binding in tp.linear_bindings:
        A, lo, hi = tp.rows_of(binding)
        if A.shape[0] == 0:
            continue
        A = sp.csr_matrix(A)
        if A.indices.size and A.indices.max() >= 3 * N:
            continue
        lo, hi = np.array(lo, float), np.array(hi, float)
        abc = sp.csr_matrix((A.data, A.indices, A.indptr), shape=(A.shape[0], 3 * N))
        out.append(ScreenedRows(binding, abc, lo, hi, np.ones(lo.size, dtype=bool), A))
    return out


def coarse_indices(tp, num_coarse: int) -> np.ndarray:
    """Grid indices of the predictor: about ``num_coarse`` evenly spaced points, the ends and every
    stationary point (h' = 0) included."""
    N = tp.N
    idx = np.round(np.linspace(0, N - 1, num_coarse)).astype(int)
    return np.unique(np.concatenate([idx, np.flatnonzero(tp.stationary), [0, N - 1]]))


def coarse_prediction(tp, idx, solve):
    """Solve the predictor on grid indices ``idx`` and interpolate its (a, b, c) onto the grid.

    The predictor keeps the families' pointwise rows at those points (torque, acceleration, ...,
    after the pooled reduction), the speed bounds on b and the s'' regularization; it leaves out the
    midpoint and reversal rows and the families without pointwise rows.

    Args:
        tp: the complete, finalized :class:`~drake_topt.transcription.program.TranscriptionProgram`.
        idx: increasing grid indices, ends included.
        solve: ``solve(prog) -> (result, stats)`` (the attempt chain's first, fast attempt).

    Returns:
        (abc, stats): stacked (a, b, c) of shape (3N,) on the fine grid (``None`` when the predictor
        did not solve) and the predictor's solver stats.
    """
    from drake_topt.transcription.objective import SegmentObjective
    from drake_topt.transcription.program import Grid, TranscriptionProgram
    from drake_topt.transcription.rows import pointwise_entries

    N = tp.N
    s = tp.grid.s
    # (its start is kept per coarse grid, as the fine program's: TranscriptionProgram.start)
    ctp = TranscriptionProgram.start(Grid(s[idx]), s_dot_start=tp.s_dot_start,
                                     s_dot_end=tp.s_dot_end, stationary=tp.stationary[idx],
                                     free_start=tp.free_start, free_end=tp.free_end,
                                     time_slacks=True, regularization=tp.s_ddot_weight)
    SegmentObjective().add_to(ctp)
    b_hi = tp.b_upper[idx]
    finite = np.isfinite(b_hi)
    if np.any(finite):
        ctp.prog.AddBoundingBoxConstraint(np.zeros(int(finite.sum())), b_hi[finite],
                                          ctp.b[finite])
    for mem in tp.pointwise:
        ca, cb, cc = mem.grid
        m = ca.shape[1]
        lo = np.asarray(mem.lo[:N * m]).reshape(N, m)[idx]
        hi = np.asarray(mem.hi[:N * m]).reshape(N, m)[idx]
        A = ctp.sparse_rows(idx.size * m, pointwise_entries(ctp, 0, ca[idx], cb[idx],
                                                            None if cc is None else cc[idx]))
        rows = (np.isfinite(lo) | np.isfinite(hi)).ravel()
        if np.any(rows):
            ctp.add_linear(sp.csr_matrix(A)[rows], lo.ravel()[rows], hi.ravel()[rows])
    result, stats = solve(ctp.prog)
    if not stats.outcome.usable:
        return None, stats
    sc = s[idx]
    x = ctp.solution(result)
    abc = np.concatenate([np.interp(s, sc, ctp.block_values(x, blk))
                          for blk in (ctp.A, ctp.B, ctp.C)])
    return abc, stats


def shifted(abc: np.ndarray, N: int, shift: int) -> np.ndarray:
    """(a, b, c) moved by ``shift`` grid points along the path (edge values repeated)."""
    idx = np.clip(np.arange(N) - shift, 0, N - 1)
    return abc.reshape(3, N)[:, idx].ravel()


def slow_end_points(b: np.ndarray) -> np.ndarray:
    """The grid points from each end of the path up to where b = s'^2 first reaches
    :data:`~drake_topt.time_law.REST_B_FRACTION` of its largest value (that point included),
    shape (N,) bool: next to an end at rest or at a slow boundary speed, where b is so small that
    the solver's absolute feasibility tolerance is a large part of it (and the time law rebuilds
    b from a next to a rest end: :func:`~drake_topt.time_law.collocate_near_rest`). A screen
    from the integrated profile keeps every row there: on random paths at N = 4800 the
    time-optimal plans screened without them failed their dense verification next to the rest
    ends in 4 of 12 first solves (torque 0.3-0.6 % over), and one of 300 random problems of
    ``analysis/robustness.py`` next to a start at s' = 0.008 (0.14 %, N = 1984); with them in
    none."""
    from drake_topt.time_law import REST_B_FRACTION

    N = b.size
    out = np.zeros(N, bool)
    big = np.flatnonzero(b >= REST_B_FRACTION * b.max())
    if big.size:
        out[:big[0] + 1] = True
        out[big[-1]:] = True
    return out


def select_rows(screened, abc: np.ndarray, N: int, shift: int, keep_points=None) -> None:
    """Keep the rows whose slack at the prediction, or at the prediction moved ``shift`` points
    either way, is below :data:`PREDICTION_MARGIN` (two-sided equalities are always kept), and
    every row over a grid point where ``keep_points`` (shape (N,) bool, or None) is set."""
    preds = [abc] if shift == 0 else [abc, shifted(abc, N, shift), shifted(abc, N, -shift)]
    for rows in screened:
        slack = np.min([rows.slack(x) for x in preds], axis=0)
        rows.keep = (slack < PREDICTION_MARGIN) | (rows.lo == rows.hi)
        if keep_points is not None and np.any(keep_points):
            A = rows.A
            row_of = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
            rows.keep[row_of[keep_points[A.indices % N]]] = True
        rows.apply()


def add_violated(screened, abc: np.ndarray) -> int:
    """Count the dropped rows that the solution ``abc`` violates; when there are any, put them
    back together with every dropped row within :data:`PREDICTION_MARGIN` of binding at ``abc``.
    Returns the number violated."""
    slacks = [rows.slack(abc) for rows in screened]
    # NaN (a solution with NaN in it) counts as violated
    bad = [(sl < -VIOLATION_TOLERANCE) | np.isnan(sl) for sl in slacks]
    violated = sum(int(np.sum(~rows.keep & b)) for rows, b in zip(screened, bad))
    if violated:
        for rows, sl, b in zip(screened, slacks, bad):
            rows.keep = rows.keep | b | (sl < PREDICTION_MARGIN)
            rows.apply()
    return violated
