"""The numerical core of one step of :class:`~drake_topt.systems.FlexibleJointArm`, compiled.

Two functions, compiled by Numba on first use (and cached next to this file, so a later process
loads them in a fraction of a second):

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

Everything is link side, in N m, rad and rad/s; shapes are (n,) or (n, n), n the number of
joints.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["arm_update", "coulomb_friction_step", "projected_gauss_seidel", "PARAM_ROWS"]


@njit(cache=True)
def _matvec(A, x):
    """A x for a small dense A (a loop: numpy's ``@`` would pull BLAS into the compilation)."""
    n, m = A.shape
    y = np.zeros(n)
    for i in range(n):
        s = 0.0
        for j in range(m):
            s += A[i, j] * x[j]
        y[i] = s
    return y


@njit(cache=True)
def _cholesky(A):
    """The lower Cholesky factor L (A = L L') of a small dense symmetric positive-definite A
    (all NaN if A is not positive definite)."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return np.full((n, n), np.nan)
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return L


@njit(cache=True)
def _factored_solve(L, b):
    """x with L L' x = b, L from :func:`_cholesky`."""
    n = L.shape[0]
    x = b.copy()
    for i in range(n):
        for k in range(i):
            x[i] -= L[i, k] * x[k]
        x[i] /= L[i, i]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            x[i] -= L[k, i] * x[k]
        x[i] /= L[i, i]
    return x


@njit(cache=True)
def projected_gauss_seidel(W, y_free, coulomb, f0, iterations, tolerance):
    """Projected Gauss-Seidel on the box QP of :func:`coulomb_friction_step` from ``f0``: sweeps
    until no torque changes by more than ``tolerance`` times its bound (converges for any
    symmetric positive-definite W, linearly)."""
    n = coulomb.size
    f = f0.copy()
    y = y_free + _matvec(W, f)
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


@njit(cache=True)
def coulomb_friction_step(W, y_free, coulomb, f_warm):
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
        f = np.zeros(n)
        for i in range(n):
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
    side = np.zeros(n)
    for i in range(n):
        if coulomb[i] == 0.0:
            side[i] = 1.0
        elif abs(f_warm[i]) >= coulomb[i] * (1.0 - 1e-9):
            side[i] = 1.0 if f_warm[i] > 0.0 else -1.0
    best = np.zeros(n)
    best_count = n + 1
    stalls = 0
    bad = np.zeros(n, dtype=np.bool_)
    stuck = np.zeros(n, dtype=np.int64)
    for _ in range(4 * n + 10):
        f = side * coulomb
        m = 0
        for i in range(n):
            if side[i] == 0.0:
                stuck[m] = i
                m += 1
        if m:
            rest = y_free + _matvec(W, f)
            Wss = np.empty((m, m))
            rs = np.empty(m)
            for a in range(m):
                rs[a] = -rest[stuck[a]]
                for b in range(m):
                    Wss[a, b] = W[stuck[a], stuck[b]]
            fs = _factored_solve(_cholesky(Wss), rs)
            for a in range(m):
                f[stuck[a]] = fs[a]
        v_plus = y_free + _matvec(W, f)
        count = 0
        first = -1
        for i in range(n):
            c = coulomb[i]
            if side[i] == 0.0:
                violated = abs(f[i]) > c * (1.0 + 1e-12) or not np.isfinite(f[i])
            elif c == 0.0:
                violated = False
            else:  # tau_f must oppose v+ (v+ = 0: the joint just stopped, fine)
                violated = side[i] * v_plus[i] > tol
            bad[i] = violated
            if violated:
                count += 1
                if first < 0:
                    first = i
        if count == 0:
            return f
        if count < best_count:
            best[:] = f
            best_count = count
            stalls = 0
        else:
            stalls += 1
        for i in range(n):
            if not bad[i] or (stalls >= 3 and i != first):
                continue
            if side[i] == 0.0:
                side[i] = 1.0 if f[i] > 0.0 else -1.0
            else:
                side[i] = 0.0
    for i in range(n):
        best[i] = min(max(best[i], -coulomb[i]), coulomb[i]) if np.isfinite(best[i]) else 0.0
    return projected_gauss_seidel(W, y_free, coulomb, best, 100000, 1e-12)


#: Rows of the per-joint constants ``params`` of :func:`arm_update` (all link side).
PARAM_ROWS = ("link_diag", "hK", "hKe", "c_psi", "inv_den", "beta", "coulomb", "drive_gain",
              "gear_ratio")


@njit(cache=True)
def arm_update(link, motor, aux, M, tau_g, bias, u, params, h, substeps, period):
    """One update period of :class:`~drake_topt.systems.FlexibleJointArm`: ``substeps`` steps of
    length h (s) with the rigid-body terms held.

    The trapezoidal rule on the springs, dampers and motors (the motor equations eliminated per
    joint), the friction torque of each step from :func:`coulomb_friction_step`.

    Args:
        link: [q, q_dot] (rad, rad/s), shape (2n,).
        motor: [theta, theta_dot] (rad, rad/s, motor side), shape (2n,).
        aux: [q_ddot of the last period (rad/s^2), the last friction torque (N m), the state at
            which M, tau_g and bias were evaluated (2n)], shape (4n,).
        M, tau_g, bias: M(q) (kg m^2, n x n), tau_g(q) and C(q, v) v (N m) at that state.
        u: the held motor torque, N m, motor side.
        params: the per-joint constants, rows :data:`PARAM_ROWS`, shape (9, n).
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
    q = link[:n].copy()
    v_start = v = link[n:].copy()  # v is rebound below, never written in place
    phi = motor[:n] / r
    psi = motor[n:] / r
    f = aux[n:2 * n].copy()
    friction = False
    for i in range(n):
        if coulomb[i] > 0.0:
            friction = True
    # A = M / theta + h (D_eff + Dv) (theta = 1/2); G = A^-1 / theta; W = h G
    A = 2.0 * M
    for i in range(n):
        A[i, i] += link_diag[i]
    L = _cholesky(A)
    G = np.empty((n, n))
    e = np.zeros(n)
    for j in range(n):
        e[:] = 0.0
        e[j] = 1.0
        G[:, j] = 2.0 * _factored_solve(L, e)
    W = h * G
    M2 = 2.0 * M
    h_rest = h * (tau_g - bias)
    drive = u * drive_gain
    for _ in range(substeps):
        hS0 = hK * (phi - q)
        alpha = c_psi * psi + drive - inv_den * hS0
        y = _matvec(G, _matvec(M2, v) + hS0 + hKe * alpha + h_rest) - v  # v+ if f = 0
        if friction:
            f = coulomb_friction_step(W, y, coulomb, f)
            y = y + _matvec(W, f)
        v_bar = 0.5 * (v + y)
        psi_bar = alpha + beta * v_bar
        psi = 2.0 * psi_bar - psi
        q = q + h * v_bar
        phi = phi + h * psi_bar
        v = y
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
