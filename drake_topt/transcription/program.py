"""Grid, decision variables and the collocation constraint (8) of Section III.

Decision variables at the grid points s_1 = 0 < ... < s_N = 1 (paper, Section III):

    a_k = s''(s_k)  [1/s^2],   b_k = s'(s_k)^2  [1/s^2],   c_k = s'(s_k)  [1/s]

a(s) is piecewise linear (6), b(s) piecewise cubic (7) with b' = 2a at the grid points and at the
segment midpoints, which gives

    b_{j+1} - b_j = ds_j (a_{j+1} + a_j),     j = 1..N-1                         (8)

and makes b piecewise quadratic. Columns of the stacked variable vector ``x``: a at ``[0, N)``,
b at ``[N, 2N)``, c at ``[2N, 3N)``, then whatever the objective adds.
"""

from __future__ import annotations

import collections
import dataclasses
import threading

import numpy as np
import scipy.sparse as sp

__all__ = ["Grid", "TranscriptionProgram"]

#: Segments per binding of the s'' regularization (see add_s_ddot_regularization).
REGULARIZATION_CHUNK = 64
#: Program starts kept, the most recently used (:meth:`TranscriptionProgram.start`; 0: none).
SKELETONS_KEPT = 8
_skeletons: collections.OrderedDict = collections.OrderedDict()
_skeletons_lock = threading.Lock()  # plans may run in threads (a Dask worker's)


def _flat(x, shape) -> np.ndarray:
    """``x`` broadcast to ``shape``, flattened (without the broadcast where it has the shape)."""
    x = np.asarray(x)
    return x.ravel() if x.shape == shape else np.broadcast_to(x, shape).ravel()


@dataclasses.dataclass(frozen=True, eq=False)
class Grid:
    """The grid of path positions: ``s`` shape (N,), ``ds`` shape (N-1,)."""

    s: np.ndarray

    @property
    def ds(self) -> np.ndarray:
        return np.diff(self.s)

    @property
    def num_points(self) -> int:
        return self.s.size

    @property
    def midpoints(self) -> np.ndarray:
        return 0.5 * (self.s[:-1] + self.s[1:])


class TranscriptionProgram:
    """A ``MathematicalProgram`` with the variables a, b, c and the collocation (8).

    Constraint families and objectives add rows through :meth:`add_linear` with sparse matrices
    over the whole stacked vector ``x``, so the program is built with a handful of calls.

    Args:
        grid: the path grid.
        s_dot_start, s_dot_end: boundary pseudo-speeds s'(0), s'(1) >= 0 [1/s].
        stationary: shape (N,) bool, grid points where h'(s_k) = 0 (a_k does not enter the
            torque there); the collocation's alternating null mode is removed at those points by
            requiring a to be linear across them (see :meth:`_tie_stationary_points`).
    """

    def __init__(self, grid: Grid, *, s_dot_start: float, s_dot_end: float,
                 stationary: np.ndarray, free_start: bool = False, free_end: bool = False):
        from pydrake.solvers import MathematicalProgram

        self.grid = grid
        self.s_dot_start, self.s_dot_end = float(s_dot_start), float(s_dot_end)
        self.free_start, self.free_end = free_start, free_end
        self.stationary = np.asarray(stationary, dtype=bool)
        self.s_ddot_weight = 0.0  # s^5, see add_s_ddot_regularization
        self.rest_start = s_dot_start == 0.0 and not free_start
        self.rest_end = s_dot_end == 0.0 and not free_end
        N = grid.num_points
        self.N = N
        self.prog = MathematicalProgram()
        self.a = self.prog.NewContinuousVariables(N, "a")
        self.b = self.prog.NewContinuousVariables(N, "b")
        self.c = self.prog.NewContinuousVariables(N, "c")
        self._blocks = [self.a, self.b, self.c]
        self.num_cones = 0
        self.cone_points = np.zeros(N, dtype=bool)  # where c_k^2 <= b_k is a constraint
        # Bounds on b = s'^2 that the program's constraints imply, at the grid points and for the
        # collocation's interpolant at the segment midpoints (speed limits tighten them); the
        # torque rows use them to drop sides that the other rows already imply.
        self.b_upper = np.full(N, np.inf)
        self.b_upper_mid = np.full(N - 1, np.inf)
        self._pointwise = []  # PointwiseRows of the families, reduced together in finalize()
        self.pointwise = []  # ... and after finalize() (the row screen's predictor reads them)
        self.linear_bindings = []  # bindings of add_linear, over a prefix of x (in order)
        self._rows = {}  # id(binding) -> its complete rows (A, lo, hi) (record_rows)
        self.screened_rows = None  # the rows a screen left in the bindings (solve_transcription)
        self.time_slacks = None  # the block of add_time_slacks, once added
        # Column of the load fraction alpha of a torque-reserve plan (DurationObjective): the
        # torque families then bound alpha tau_lower <= tau <= alpha tau_upper; None: no alpha.
        self.load_fraction = None
        self._add_collocation()
        self._add_boundary(s_dot_start, s_dot_end)
        self._tie_stationary_points(self.stationary)

    @classmethod
    def start(cls, grid: Grid, *, s_dot_start: float, s_dot_end: float, stationary: np.ndarray,
              free_start: bool = False, free_end: bool = False, time_slacks: bool = False,
              regularization: float = 0.0) -> "TranscriptionProgram":
        """A program with the collocation (8), the boundary, the time slacks of
        :meth:`add_time_slacks` (with ``time_slacks``) and the s'' regularization: what every
        program of one grid and boundary has before the families add their rows.

        That part is built once per grid and kept (the :data:`SKELETONS_KEPT` most recently
        used): a later program of the same grid and boundary (a repair's tightening, a duration's
        calibration, the next plan of the same size) starts from a copy of it
        (``MathematicalProgram.Clone``: about 0.1 ms per 100 grid points, against about 1 ms to
        build it, Drake taking one call per cone). The copy shares its constraint and cost
        objects with the kept one, and none of them is changed once built; its bounding boxes
        are its own (the bounds on b, which :meth:`finalize` narrows), added again in the same
        order (the order in which Drake hands bounds to the solver follows it)."""
        stationary = np.asarray(stationary, dtype=bool)
        key = (np.asarray(grid.s, float).tobytes(), float(s_dot_start), float(s_dot_end),
               stationary.tobytes(), bool(free_start), bool(free_end), bool(time_slacks),
               float(regularization))
        with _skeletons_lock:
            kept = _skeletons.get(key)
            if kept is not None:
                _skeletons.move_to_end(key)
        if kept is not None:
            return kept.program()
        tp = cls(grid, s_dot_start=s_dot_start, s_dot_end=s_dot_end, stationary=stationary,
                 free_start=free_start, free_end=free_end)
        if time_slacks:
            tp.add_time_slacks()
        tp.add_s_ddot_regularization(regularization)
        if SKELETONS_KEPT > 0:
            skeleton = _Skeleton(tp)
            with _skeletons_lock:
                _skeletons[key] = skeleton
                while len(_skeletons) > SKELETONS_KEPT:
                    _skeletons.popitem(last=False)
        return tp

    # ------------------------------------------------------------------ layout
    A, B, C = 0, 1, 2  # block numbers of a, b, c

    def col(self, block: int, k) -> np.ndarray:
        """Columns in ``x`` of the block (``A``, ``B``, ``C`` or a later one) at indices ``k``."""
        return block * self.N + np.asarray(k) if block < 3 else self._offsets[block] + np.asarray(k)

    @property
    def x(self) -> np.ndarray:
        """All decision variables, stacked."""
        return np.concatenate(self._blocks)

    @property
    def num_vars(self) -> int:
        return sum(len(v) for v in self._blocks)

    def new_block(self, size: int, name: str) -> int:
        """Add ``size`` variables after the existing ones; returns the block number."""
        if not hasattr(self, "_offsets"):
            self._offsets = {}
        block = len(self._blocks)
        self._offsets[block] = self.num_vars
        self._blocks.append(self.prog.NewContinuousVariables(size, name))
        return block

    def variables(self, block: int) -> np.ndarray:
        return self._blocks[block]

    def solution(self, result) -> np.ndarray:
        """The stacked x of a ``MathematicalProgramResult`` of this program, shape (num_vars,).

        The program's variables are exactly the blocks, created in order, so this is the result's
        own vector (``GetSolution(x)`` converts every variable from Python: 8 ms for the 12,000
        of a smooth 6-joint plan at N = 1200, against 0.06 ms)."""
        x = np.asarray(result.get_x_val(), float)
        if x.size != self.num_vars:
            raise ValueError(f"the result has {x.size} variables, the program {self.num_vars}")
        return x

    def block_values(self, x: np.ndarray, block: int) -> np.ndarray:
        """The part of a stacked ``x`` (:meth:`solution`) that belongs to ``block``."""
        start = int(self.col(block, 0))
        return x[start:start + len(self._blocks[block])]

    # ------------------------------------------------------------------ adders
    def sparse_rows(self, num_rows: int, entries) -> sp.csc_matrix:
        """A sparse (num_rows, num_vars) matrix from ``[(rows, cols, values), ...]`` arrays."""
        r, c, v = self.triplets(entries)
        return sp.csc_matrix((v, (r, c)), shape=(num_rows, self.num_vars))

    @staticmethod
    def triplets(entries):
        """``(rows, cols, values)``, flat, of ``[(rows, cols, values), ...]`` arrays (rows and
        columns broadcast to the shape of their values)."""
        shapes = [np.shape(e[2]) for e in entries]
        r = np.concatenate([_flat(e[0], sh) for e, sh in zip(entries, shapes)])
        c = np.concatenate([_flat(e[1], sh) for e, sh in zip(entries, shapes)])
        v = np.concatenate([np.ravel(e[2]) for e in entries]).astype(float, copy=False)
        return r, c, v

    def prefix(self, A: sp.spmatrix) -> sp.csc_matrix:
        """``A`` over the shortest prefix of ``x`` that holds its nonzero columns.

        Bindings take their variables as a prefix of ``x`` (a, b, c first), not all of it: Drake
        converts every variable of a binding from Python, about 0.6 us each (7 ms of each call
        with the 12,000 variables of a smooth 6-joint plan at N = 1200, 2 ms with 3,600)."""
        A = sp.csc_matrix(A)
        used = np.flatnonzero(np.diff(A.indptr))
        width = int(used[-1]) + 1 if used.size else 1
        return A if width == A.shape[1] else A[:, :width]

    def add_linear(self, A: sp.spmatrix, lb, ub):
        """Add ``lb <= A x <= ub`` (``A`` sparse over the first columns of x, any number of them;
        the binding's variables are the prefix of x that its nonzero columns need)."""
        A = self.prefix(A)
        lb, ub = np.asarray(lb, float), np.asarray(ub, float)
        binding = self.prog.AddLinearConstraint(A, lb, ub, self.x[:A.shape[1]])
        self.linear_bindings.append(binding)
        self.record_rows(binding, A, lb, ub)
        return binding

    def record_rows(self, binding, A: sp.spmatrix, lb, ub) -> None:
        """Remember the rows ``lb <= A x <= ub`` (``A`` over the binding's variables, a prefix of
        x) that a binding of :attr:`linear_bindings` was given by the program's builders (its
        complete rows: the row screen's selections are not recorded), so that :meth:`rows_of`
        reads them without asking Drake for a copy."""
        self._rows[id(binding)] = (A, np.broadcast_to(np.asarray(lb, float), A.shape[:1]),
                                   np.broadcast_to(np.asarray(ub, float), A.shape[:1]))

    def rows_of(self, binding):
        """``(A, lo, hi)`` of a binding of :attr:`linear_bindings` as last recorded
        (:meth:`record_rows`: every binding of the list has a record)."""
        return self._rows[id(binding)]

    def add_linear_equality(self, A: sp.spmatrix, beq):
        A = self.prefix(A)
        return self.prog.AddLinearEqualityConstraint(A, np.asarray(beq, float),
                                                     self.x[:A.shape[1]])

    def add_rotated_cones(self, A_small: np.ndarray, b_small: np.ndarray, var_lists) -> None:
        """Add one rotated Lorentz cone ``A_small z + b_small`` per row of ``var_lists`` (a 2-D
        object array of variables, or a list of lists of them).

        All cones share one ``RotatedLorentzConeConstraint`` object (``z0 z1 >= |z2..|^2``);
        only the variables differ, which keeps the build cheap. Drake has no binding of many
        cones: one call per cone (about 2 us), the rows of an object array converting to Drake's
        variables a little faster than lists do.
        """
        from pydrake.solvers import RotatedLorentzConeConstraint

        con = RotatedLorentzConeConstraint(np.asarray(A_small, float), np.asarray(b_small, float))
        add = self.prog.AddConstraint
        for z in var_lists:
            add(con, z)
        self.num_cones += len(var_lists)

    # ------------------------------------------------------------------ structure
    def _add_collocation(self) -> None:
        N, ds = self.N, self.grid.ds
        j = np.arange(N - 1)
        # A segment much shorter than the grid's (a rest end's graded points) has its row in
        # units of s'' (divided by ds / ds_max): else the solver's absolute tolerance on b, which
        # is tiny there, leaves b free of a (seen: 1e-5 against a true 1e-7 next to rest).
        longest = float(ds.max()) if ds.size else 0.0
        scale = np.where((ds > 0.0) & (ds < longest / 16), longest / np.where(ds > 0, ds, 1.0),
                         1.0)
        A = self.sparse_rows(N - 1, [
            (j, self.col(self.B, j + 1), scale),
            (j, self.col(self.B, j), -scale),
            (j, self.col(self.A, j + 1), -ds * scale),
            (j, self.col(self.A, j), -ds * scale),
        ])
        self.collocation = self.add_linear_equality(A, np.zeros(N - 1))

    def _add_boundary(self, s_dot_start: float, s_dot_end: float) -> None:
        N = self.N
        inf = np.inf
        lo_b = np.zeros(N)
        hi_b = np.full(N, inf)
        lo_b[[0, -1]] = hi_b[[0, -1]] = [s_dot_start**2, s_dot_end**2]
        lo_c = np.zeros(N)
        hi_c = np.full(N, inf)
        lo_c[[0, -1]] = hi_c[[0, -1]] = [s_dot_start, s_dot_end]
        # A stationary end (h' = 0) is at rest in joint space for every s' (q' = h' s' = 0):
        # its s' is left free, bounded only by the torque there (see ``plan``).
        for k, free in ((0, self.free_start), (N - 1, self.free_end)):
            if free:
                lo_b[k], hi_b[k], lo_c[k], hi_c[k] = 0.0, inf, 0.0, inf
        self._b_bounds = self.prog.AddBoundingBoxConstraint(lo_b, hi_b, self.b)
        self.prog.AddBoundingBoxConstraint(lo_c, hi_c, self.c)
        # Leaving rest takes s''(0) >= 0 and reaching it s''(1) <= 0: with the other sign the
        # collocation's b(s) = s'^2 of the end segment would vanish inside it (b is a quadratic
        # through 0 at the rest end with slope 2 s''), a motion that never gets there. At a rest
        # end the torque rows do not bound s'' from that side alone, and the objective does not
        # see it (seen: long taught PUMA 560 paths, N = 2000 and 4000).
        if self.rest_start:
            self.prog.AddBoundingBoxConstraint(0.0, inf, self.a[0])
        if self.rest_end:
            self.prog.AddBoundingBoxConstraint(-inf, 0.0, self.a[N - 1])
        self.b_lower, self.c_lower, self.c_upper = lo_b, lo_c, hi_c
        self.b_upper = np.minimum(self.b_upper, hi_b)

    def add_pointwise_rows(self, rows) -> None:
        """Register a family's :class:`~drake_topt.transcription.rows.PointwiseRows` for the
        pooled reduction of :meth:`finalize`."""
        self._pointwise.append(rows)

    def finalize(self) -> None:
        """The pooled reduction of the pointwise rows (torque, acceleration, ...;
        :func:`~drake_topt.transcription.rows.reduce_pointwise`), which needs the speed limits and
        the cones. Their bindings take their rows here: the program is complete only after it."""
        from drake_topt.transcription.rows import reduce_pointwise

        members, self._pointwise = self._pointwise, []
        reduce_pointwise(self, members)
        self.pointwise += members
        self._drop_implied_b_bounds()

    def _drop_implied_b_bounds(self) -> None:
        """Leave out b_k >= 0 where c_k^2 <= b_k is a cone: the rotated cone (b_k, 1, c_k) already
        requires b_k >= 0, and every bound is a row of the solver's KKT system (N - 2 rows of
        about 28,000 for a 6-joint arm at N = 1200). ``b_lower`` keeps the bound for the
        reductions."""
        box = self._b_bounds.evaluator()
        hi = box.upper_bound()
        lo = np.where(self.cone_points & (self.b_lower == 0.0) & np.isinf(hi), -np.inf,
                      self.b_lower)
        box.set_bounds(lo, hi)

    def limit_b(self, grid=None, mid=None) -> None:
        """Record that the constraints imply b_k <= grid[k] and b(midpoint_j) <= mid[j]."""
        if grid is not None:
            self.b_upper = np.minimum(self.b_upper, grid)
        if mid is not None:
            self.b_upper_mid = np.minimum(self.b_upper_mid, mid)

    def _tie_stationary_points(self, stationary: np.ndarray) -> None:
        """Remove the alternating null mode of (8) where h'(s_k) = 0.

        (8) only constrains a_j + a_{j+1}; the mode a_k = (-1)^k X leaves b unchanged and is held
        only by the torque rows through a1(s_k) a_k = M h'(s_k) a_k. Where h' = 0 nothing holds it
        and interior-point solvers return huge alternating s'' (about 1e6-1e7 on a 6-joint arm, with torque between grid points
        violated by orders of magnitude). At such points
        a is required to be linear across its neighbours, a_{k-1} - 2 a_k + a_{k+1} = 0 (one-sided
        at the path ends), which removes the mode and changes the optimum by O(ds).
        """
        idx = np.flatnonzero(stationary)
        if idx.size == 0 or self.N < 3:
            return
        centre = np.clip(idx, 1, self.N - 2)
        rows = np.arange(idx.size)
        A = self.sparse_rows(idx.size, [
            (rows, self.col(self.A, centre - 1), np.ones(idx.size)),
            (rows, self.col(self.A, centre), -2.0 * np.ones(idx.size)),
            (rows, self.col(self.A, centre + 1), np.ones(idx.size)),
        ])
        self.stationary_ties = self.add_linear_equality(A, np.zeros(idx.size))

    def add_s_ddot_regularization(self, weight: float) -> None:
        """Add ``weight * sum_j ds_j (a_{j+1} - a_j)^2`` (weight in s^5) to the objective.

        (8) fixes only a_j + a_{j+1}, so the alternating mode a_k = (-1)^k X is held only by the
        torque rows through a1 = M h'; where no row is active (speed-limited arcs, Coulomb
        reversals) the interior-point solution carries spikes of s'' that show as torque spikes in
        the plan and in the simulated robot. This small convex term removes them; at the default
        weight it lengthens t_f by about 3e-4 relative (bundled m16ib, N = 1200).
        """
        if weight <= 0.0:
            return
        self.s_ddot_weight += float(weight)
        # Bindings over chunks of consecutive a's, each with its (tridiagonal) Hessian as a dense
        # block: Drake's conic interfaces take only the nonzero entries, so the solver sees the
        # same sparse P as with one binding per segment, built with ~N / 64 bindings instead of N.
        w = weight * self.grid.ds
        chunk = REGULARIZATION_CHUNK
        for j0 in range(0, self.N - 1, chunk):
            wj = w[j0:j0 + chunk]
            L = wj.size
            Q = np.zeros((L + 1, L + 1))
            i = np.arange(L)
            np.add.at(Q, (i, i), 2.0 * wj)
            np.add.at(Q, (i + 1, i + 1), 2.0 * wj)
            Q[i, i + 1] = Q[i + 1, i] = -2.0 * wj
            self.prog.AddQuadraticCost(Q, np.zeros(L + 1), self.a[j0:j0 + L + 1], is_convex=True)

    def add_time_slacks(self) -> int:
        """The per-segment time slacks e_j with e_j (c_j + c_{j+1}) >= 2 and the cones
        c_k^2 <= b_k at every grid point (no cost; see
        :class:`~drake_topt.transcription.objective.SegmentObjective`); returns their block
        (:attr:`time_slacks`, made once)."""
        if self.time_slacks is not None:
            return self.time_slacks
        N = self.N
        block = self.new_block(N - 1, "e")
        e = self.variables(block)
        self.add_relaxation_cones(np.arange(N))
        # z = (e_j, c_j + c_{j+1}, sqrt(2)):  e_j (c_j + c_{j+1}) >= 2.
        A = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.0]])  # over (e_j, c_j, c_j+1)
        bvec = np.array([0.0, 0.0, np.sqrt(2.0)])
        self.add_rotated_cones(A, bvec, np.stack([e, self.c[:-1], self.c[1:]], axis=1))
        self.time_slacks = block
        return block

    def add_relaxation_cones(self, points: np.ndarray) -> None:
        """c_k^2 <= b_k (the convex relaxation of c = sqrt(b)) at grid indices ``points``."""
        # z = (b_k, 1, c_k):  b_k * 1 >= c_k^2.
        A = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])  # over (c_k, b_k)
        bvec = np.array([0.0, 1.0, 0.0])
        points = np.asarray(points, dtype=int)
        self.add_rotated_cones(A, bvec, np.stack([self.c[points], self.b[points]], axis=1))
        self.cone_points[points] = True


class _Skeleton:
    """A program's start (:meth:`TranscriptionProgram.start`), kept: its ``MathematicalProgram``
    without its bounding boxes (kept as data, each copy adds its own), and its Python state."""

    def __init__(self, tp: TranscriptionProgram):
        self.prog = tp.prog.Clone()
        # The bounds (_add_boundary's, the only ones so far) are every copy's own, added again
        # in the same order: finalize() narrows those on b, and the solver sees the same rows.
        self.boxes = []
        for box in self.prog.bounding_box_constraints():
            ev = box.evaluator()
            self.boxes.append((np.asarray(ev.lower_bound()).copy(),
                               np.asarray(ev.upper_bound()).copy(), box.variables()))
            self.prog.RemoveConstraint(box)
        self.state = _copied({k: v for k, v in vars(tp).items()
                              if k not in ("prog", "collocation", "stationary_ties", "_b_bounds")})
        self.ties = hasattr(tp, "stationary_ties")

    def program(self) -> TranscriptionProgram:
        tp = TranscriptionProgram.__new__(TranscriptionProgram)
        tp.__dict__.update(_copied(self.state))
        tp.prog = self.prog.Clone()
        equalities = tp.prog.linear_equality_constraints()
        tp.collocation = equalities[0]
        if self.ties:
            tp.stationary_ties = equalities[1]
        boxes = [tp.prog.AddBoundingBoxConstraint(lo, hi, v) for lo, hi, v in self.boxes]
        tp._b_bounds = boxes[0]
        return tp


def _copied(state: dict) -> dict:
    """``state`` with its arrays, lists and dicts copied (the variables in them are shared)."""
    out = {}
    for k, v in state.items():
        if isinstance(v, np.ndarray) and v.dtype != object:
            v = v.copy()
        elif isinstance(v, (list, dict)):
            v = v.copy()
        out[k] = v
    return out
