"""The numerical core of one step of :class:`~drake_topt.systems.FlexibleJointArm`, compiled.

Two functions, compiled by Numba (and cached, so a later process loads them in a fraction of a
second):

- :func:`arm_update`: the substeps of one update period, trapezoidal on the springs, dampers
  and motors, with the stick-slip friction of each substep;
- :func:`coulomb_friction_step`: the friction torque of one step, the solution of a box QP.

Why compiled: the arm has at most a few tens of unknowns, so in numpy every operation costs its
call overhead (about 1-5 us on the 2-core development machine), not its arithmetic. The step
written with numpy cost 0.3-0.5 ms per 1 ms servo period, which kept the simulation of the
bundled arms at 1.2-2.0 x real time; compiled, it costs a few microseconds and the step is set
by the three ``MultibodyPlant`` calls for M, C v and tau_g. Numba is used rather than C++ or
Cython because it needs no compiler on the user's machine and ships wheels for every platform
Drake does. ``NUMBA_DISABLE_JIT=1`` runs the same functions as plain Python (slowly), which is
how a debugger can step through them.

**Loading.** Importing this module compiles nothing. :func:`compile_all` loads the functions
from Numba's cache, or compiles them (about 3.5 s on the 2-core development machine, once after
installing); the first use of a public name (``arm_step.arm_update``, ``from ... import
coulomb_friction_step``) calls it. :func:`is_cached` says beforehand which of the two it will
be, and :func:`python_arm_update` is the step as plain Python, which needs no compilation:
:mod:`~drake_topt.systems.step_loader` steps with it while a background process compiles. The
cache is Numba's: next to this file (``__pycache__``), or, where that folder is read-only (a
system-wide install), in the user's cache folder (``~/.cache/numba``); ``NUMBA_CACHE_DIR``
overrides both.

**Written for a short compilation.** Every function has one explicit signature
(:data:`SIGNATURES`), compiled once whatever the robot's size (n is read from the arrays) and
whatever the layout of the mass matrix Drake returns (a writable array is accepted where a
read-only one is declared, a C- or Fortran-ordered one where any layout is); no other signature
is ever compiled. The code is explicit loops over preallocated arrays: no array expressions, no
``a[:] = b`` (whose shape-mismatch error message alone, compiled, took 2 s of the 7 s the
earlier version of this module took to compile), no ``np.zeros`` / ``np.full`` variants, no
``.copy()``; ``error_model="numpy"`` leaves out the division-by-zero checks (no division here
can be by zero: the divisors are Cholesky pivots checked positive, W_ii > 0, Fc_i > 0, gear
ratios and the period). Each loop does the same floating-point operations in the same order as
the array expressions it replaced, so the results are bitwise the same, compiled or not.

Everything is link side, in N m, rad and rad/s; shapes are (n,) or (n, n), n the number of
joints.
"""

from __future__ import annotations

import math
from types import FunctionType

import numpy as np
from numba import njit, types

__all__ = ["arm_update", "coulomb_friction_step", "projected_gauss_seidel", "PARAM_ROWS",
           "SIGNATURES", "compile_all", "is_loaded", "is_cached", "python_arm_update"]

_JIT = dict(cache=True, error_model="numpy")

# The argument types of the signatures. Inputs are declared read-only (a writable array converts
# to that without a copy, and the simulator's state arrays are read-only), work arrays and
# results are C-ordered float64.
_IN = types.Array(types.float64, 1, "C", readonly=True)
_IN2 = types.Array(types.float64, 2, "C", readonly=True)
_IN2_ANY = types.Array(types.float64, 2, "A", readonly=True)  # M(q): Drake returns it F-ordered
_OUT = types.Array(types.float64, 1, "C")
_OUT2 = types.Array(types.float64, 2, "C")
_F8, _I8 = types.float64, types.int64


@njit(**_JIT)
def _matvec_into(A, x, y):
    """y = A x for a small dense A (a loop: numpy's ``@`` would pull BLAS into the
    compilation)."""
    n, m = A.shape
    for i in range(n):
        s = 0.0
        for j in range(m):
            s += A[i, j] * x[j]
        y[i] = s


@njit(**_JIT)
def _cholesky(A):
    """The lower Cholesky factor L (A = L L') of a small dense symmetric positive-definite A
    (all NaN if A is not positive definite)."""
    n = A.shape[0]
    L = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            L[i, j] = 0.0
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            for a in range(n):
                for b in range(n):
                    L[a, b] = np.nan
            return L
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return L


@njit(**_JIT)
def _factored_solve(L, b):
    """x with L L' x = b, L from :func:`_cholesky`."""
    n = L.shape[0]
    x = np.empty(n)
    for i in range(n):
        x[i] = b[i]
    for i in range(n):
        for k in range(i):
            x[i] -= L[i, k] * x[k]
        x[i] /= L[i, i]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            x[i] -= L[k, i] * x[k]
        x[i] /= L[i, i]
    return x


@njit(**_JIT)
def _projected_gauss_seidel(W, y_free, coulomb, f0, iterations, tolerance):
    """Projected Gauss-Seidel on the box QP of :func:`coulomb_friction_step` from ``f0``: sweeps
    until no torque changes by more than ``tolerance`` times its bound (converges for any
    symmetric positive-definite W, linearly)."""
    n = coulomb.size
    f = np.empty(n)
    y = np.empty(n)
    for i in range(n):
        f[i] = f0[i]
    _matvec_into(W, f, y)
    for i in range(n):
        y[i] = y_free[i] + y[i]
    for _ in range(iterations):
        change = 0.0
        for i in range(n):
            c = coulomb[i]
            if c == 0.0:
                continue
            new = min(max(f[i] - y[i] / W[i, i], -c), c)
            delta = new - f[i]
            if delta != 0.0:
                f[i] = new
                for j in range(n):
                    y[j] += W[j, i] * delta
                change = max(change, abs(delta) / c)
        if change < tolerance:
            break
    return f


@njit(**_JIT)
def _coulomb_friction_step(W, y_free, coulomb, f_warm):
    """The stick-slip friction torque of one step.

    Finds tau_f (N m, link side) with ``v+ = y_free + W tau_f`` and, per joint,
    ``|tau_f,i| <= Fc_i`` and ``tau_f,i = -Fc_i sgn(v+_i)`` where ``v+_i != 0``: the Coulomb law
    at the end of the step (a joint with ``|tau_f,i| < Fc_i`` is stuck, ``v+_i = 0``). That is
    the optimality condition of the strictly convex box QP min 1/2 f'Wf + y_free'f,
    |f| <= Fc, so the solution is unique.

    Args:
        W: velocity response to a friction torque, rad/s per N m, symmetric positive definite.
        y_free: the end-of-step velocities without friction, rad/s.
        coulomb: Fc, N m (>= 0; a joint with Fc = 0 gets tau_f = 0).
        f_warm: the last step's friction torque: its stuck / sliding partition is the first
            guess.

    Method: (1) if no friction torque can reverse any joint, all slide; (2) block principal
    pivoting (Judice and Pires) on the stuck / sliding partition: each round solves the stuck
    joints' torques from one Cholesky solve and moves every joint that violates its law to the
    other side, with single least-index pivots once the number of violations has stopped
    falling for three rounds; (3) if that has not converged in 4 n + 10 rounds, projected
    Gauss-Seidel from the best round.
    """
    n = coulomb.size
    f = np.empty(n)
    slide_all = True
    for i in range(n):
        if coulomb[i] == 0.0:
            continue
        reach = 0.0
        for j in range(n):
            reach += abs(W[i, j]) * coulomb[j]
        if not abs(y_free[i]) > reach:
            slide_all = False
            break
    if slide_all:
        for i in range(n):
            f[i] = 0.0
            if coulomb[i] > 0.0:
                f[i] = -coulomb[i] if y_free[i] > 0.0 else coulomb[i]
        return f

    scale = 0.0
    w_max = 0.0
    c_max = 0.0
    for i in range(n):
        scale = max(scale, abs(y_free[i]))
        c_max = max(c_max, coulomb[i])
        for j in range(n):
            w_max = max(w_max, abs(W[i, j]))
    tol = 1e-12 * (scale + w_max * c_max) + 1e-300
    # side: -1 / +1 sliding with tau_f = -Fc / +Fc; 0 stuck (v+ = 0); joints with Fc = 0 are
    # "sliding" with a zero torque and never violate anything.
    side = np.empty(n)
    best = np.empty(n)
    v_plus = np.empty(n)
    bad = np.empty(n, np.int64)  # 1: the joint violates its law
    stuck = np.empty(n, np.int64)
    for i in range(n):
        side[i] = 0.0
        best[i] = 0.0
        if coulomb[i] == 0.0:
            side[i] = 1.0
        elif abs(f_warm[i]) >= coulomb[i] * (1.0 - 1e-9):
            side[i] = 1.0 if f_warm[i] > 0.0 else -1.0
    best_count = n + 1
    stalls = 0
    for _ in range(4 * n + 10):
        for i in range(n):
            f[i] = side[i] * coulomb[i]
        m = 0
        for i in range(n):
            if side[i] == 0.0:
                stuck[m] = i
                m += 1
        if m:
            _matvec_into(W, f, v_plus)  # W f, then the rest of the stuck joints' velocity
            Wss = np.empty((m, m))
            rs = np.empty(m)
            for a in range(m):
                rs[a] = -(y_free[stuck[a]] + v_plus[stuck[a]])
                for b in range(m):
                    Wss[a, b] = W[stuck[a], stuck[b]]
            fs = _factored_solve(_cholesky(Wss), rs)
            for a in range(m):
                f[stuck[a]] = fs[a]
        _matvec_into(W, f, v_plus)
        for i in range(n):
            v_plus[i] = y_free[i] + v_plus[i]
        count = 0
        first = -1
        for i in range(n):
            c = coulomb[i]
            if side[i] == 0.0:
                violated = abs(f[i]) > c * (1.0 + 1e-12) or not math.isfinite(f[i])
            elif c == 0.0:
                violated = False
            else:  # tau_f must oppose v+ (v+ = 0: the joint just stopped, fine)
                violated = side[i] * v_plus[i] > tol
            bad[i] = 1 if violated else 0
            if violated:
                count += 1
                if first < 0:
                    first = i
        if count == 0:
            return f
        if count < best_count:
            for i in range(n):
                best[i] = f[i]
            best_count = count
            stalls = 0
        else:
            stalls += 1
        for i in range(n):
            if bad[i] == 0 or (stalls >= 3 and i != first):
                continue
            if side[i] == 0.0:
                side[i] = 1.0 if f[i] > 0.0 else -1.0
            else:
                side[i] = 0.0
    for i in range(n):
        best[i] = min(max(best[i], -coulomb[i]), coulomb[i]) if math.isfinite(best[i]) else 0.0
    return _projected_gauss_seidel(W, y_free, coulomb, best, 100000, 1e-12)


#: Rows of the per-joint constants ``params`` of :func:`arm_update` (all link side).
PARAM_ROWS = ("link_diag", "hK", "hKe", "c_psi", "inv_den", "beta", "coulomb", "drive_gain",
              "gear_ratio")


@njit(**_JIT)
def _arm_update(link, motor, aux, M, tau_g, bias, u, params, h, substeps, period):
    """One update period of :class:`~drake_topt.systems.FlexibleJointArm`: ``substeps`` steps of
    length h (s) with the rigid-body terms held.

    The trapezoidal rule on the springs, dampers and motors (the motor equations eliminated per
    joint), the friction torque of each step from :func:`coulomb_friction_step`.

    Args:
        link: [q, q_dot] (rad, rad/s), shape (2n,).
        motor: [theta, theta_dot] (rad, rad/s, motor side), shape (2n,).
        aux: [q_ddot of the last period (rad/s^2), the last friction torque (N m), the state at
            which M, tau_g and bias were evaluated (2n)], shape (4n,).
        M, tau_g, bias: M(q) (kg m^2, n x n, any memory layout), tau_g(q) and C(q, v) v (N m)
            at that state.
        u: the held motor torque, N m, motor side.
        params: the per-joint constants, rows :data:`PARAM_ROWS`, shape (9, n), C-ordered.
        h, substeps, period: step (s), steps per update, update period = h substeps (s).

    Returns:
        (link, motor, aux) at the end of the period, new arrays of the input layouts; aux holds
        the predicted middle of the next period, [q + period q_dot / 2, q_dot + period q_ddot /
        2], where the next update evaluates the rigid-body terms.
    """
    n = u.size
    link_diag, hK, hKe = params[0], params[1], params[2]
    c_psi, inv_den, beta = params[3], params[4], params[5]
    coulomb, drive_gain, r = params[6], params[7], params[8]
    q = np.empty(n)
    v = np.empty(n)
    v_start = np.empty(n)
    phi = np.empty(n)
    psi = np.empty(n)
    f = np.empty(n)
    friction = False
    for i in range(n):
        q[i] = link[i]
        v[i] = link[n + i]
        v_start[i] = link[n + i]
        phi[i] = motor[i] / r[i]
        psi[i] = motor[n + i] / r[i]
        f[i] = aux[n + i]
        if coulomb[i] > 0.0:
            friction = True
    # A = M / theta + h (D_eff + Dv) (theta = 1/2); G = A^-1 / theta; W = h G
    A = np.empty((n, n))
    M2 = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            A[i, j] = 2.0 * M[i, j]
            M2[i, j] = 2.0 * M[i, j]
    for i in range(n):
        A[i, i] += link_diag[i]
    L = _cholesky(A)
    G = np.empty((n, n))
    W = np.empty((n, n))
    e = np.empty(n)
    for j in range(n):
        for i in range(n):
            e[i] = 0.0
        e[j] = 1.0
        x = _factored_solve(L, e)
        for i in range(n):
            G[i, j] = 2.0 * x[i]
    for i in range(n):
        for j in range(n):
            W[i, j] = h * G[i, j]
    h_rest = np.empty(n)
    drive = np.empty(n)
    for i in range(n):
        h_rest[i] = h * (tau_g[i] - bias[i])
        drive[i] = u[i] * drive_gain[i]
    alpha = np.empty(n)
    rhs = np.empty(n)
    y = np.empty(n)
    wf = np.empty(n)
    for _ in range(substeps):
        _matvec_into(M2, v, rhs)
        for i in range(n):
            hS0 = hK[i] * (phi[i] - q[i])
            alpha[i] = c_psi[i] * psi[i] + drive[i] - inv_den[i] * hS0
            rhs[i] = rhs[i] + hS0 + hKe[i] * alpha[i] + h_rest[i]
        _matvec_into(G, rhs, y)
        for i in range(n):
            y[i] = y[i] - v[i]  # v+ if f = 0
        if friction:
            f = _coulomb_friction_step(W, y, coulomb, f)
            _matvec_into(W, f, wf)
            for i in range(n):
                y[i] = y[i] + wf[i]
        for i in range(n):
            v_bar = 0.5 * (v[i] + y[i])
            psi_bar = alpha[i] + beta[i] * v_bar
            psi[i] = 2.0 * psi_bar - psi[i]
            q[i] = q[i] + h * v_bar
            phi[i] = phi[i] + h * psi_bar
            v[i] = y[i]
    link_out = np.empty(2 * n)
    motor_out = np.empty(2 * n)
    aux_out = np.empty(4 * n)
    for i in range(n):
        a = (v[i] - v_start[i]) / period
        link_out[i] = q[i]
        link_out[n + i] = v[i]
        motor_out[i] = phi[i] * r[i]
        motor_out[n + i] = psi[i] * r[i]
        aux_out[i] = a
        aux_out[n + i] = f[i]
        aux_out[2 * n + i] = q[i] + 0.5 * period * v[i]
        aux_out[3 * n + i] = v[i] + 0.5 * period * a
    return link_out, motor_out, aux_out


#: The one signature of each compiled function, callees before callers (the order
#: :func:`compile_all` compiles them in, so that a caller is typed against its callees' only
#: signatures).
SIGNATURES = (
    ("_matvec_into", types.void(_IN2, _IN, _OUT)),
    ("_cholesky", _OUT2(_IN2)),
    ("_factored_solve", _OUT(_IN2, _IN)),
    ("_projected_gauss_seidel", _OUT(_IN2, _IN, _IN, _IN, _I8, _F8)),
    ("_coulomb_friction_step", _OUT(_IN2, _IN, _IN, _IN)),
    ("_arm_update", types.Tuple((_OUT, _OUT, _OUT))(_IN, _IN, _IN, _IN2_ANY, _IN, _IN, _IN, _IN2,
                                                     _F8, _I8, _F8)),
)

_PUBLIC = {"arm_update": "_arm_update", "coulomb_friction_step": "_coulomb_friction_step",
           "projected_gauss_seidel": "_projected_gauss_seidel"}
_loaded = False
_python = None


def compile_all():
    """Load every function of :data:`SIGNATURES` from Numba's cache, or compile it (and cache
    it), then close it to any other signature; returns the compiled :func:`arm_update`. Once
    per process; under ``NUMBA_DISABLE_JIT=1`` the functions are plain Python."""
    global _loaded
    if not _loaded:
        for name, signature in SIGNATURES:
            function = globals()[name]
            if hasattr(function, "compile"):  # not under NUMBA_DISABLE_JIT
                function.compile(signature)
                function.disable_compile()
        _loaded = True
    return _arm_update


def is_loaded() -> bool:
    """Whether :func:`compile_all` has run in this process."""
    return _loaded


def is_cached() -> bool:
    """Whether Numba's cache holds every function of :data:`SIGNATURES` for this source file,
    this Numba and this CPU, i.e. whether :func:`compile_all` will load rather than compile.

    Reads the cache's index files the way Numba's loader does (through its internals, which
    have been stable for years); if they cannot be read that way, True (so the caller calls
    :func:`compile_all`, as it would without this check)."""
    if _loaded:
        return True
    try:
        for name, signature in SIGNATURES:
            function = globals()[name]
            if not hasattr(function, "compile"):
                return True  # NUMBA_DISABLE_JIT: nothing to compile
            cache = function._cache
            key = cache._index_key(signature, function.targetctx.codegen())
            if key not in cache._cache_file._load_index():
                return False
        return True
    except Exception:  # noqa: BLE001 - another Numba's internals: assume cached
        return True


def python_arm_update():
    """:func:`arm_update` as plain Python, calling plain-Python copies of its callees: the same
    operations in the same order as the compiled function, so the same results to the last bit,
    with nothing to compile (on the 2-core development machine the bundled arms' loop runs at
    about 1.1-1.3 x real time with it; compiled, 13-20 x)."""
    global _python
    if _python is None:
        namespace = dict(globals())
        for name, _ in SIGNATURES:
            function = getattr(namespace[name], "py_func", namespace[name])
            namespace[name] = FunctionType(function.__code__, namespace, function.__name__,
                                           function.__defaults__, function.__closure__)
        _python = namespace["_arm_update"]
    return _python


def __getattr__(name):
    # The public names are the compiled functions: their first use loads or compiles them.
    if name in _PUBLIC:
        compile_all()
        return globals()[_PUBLIC[name]]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
