"""The recursive Newton-Euler pass of :mod:`drake_topt.batched_dynamics`, compiled by Numba: one
loop over the samples, 3-vectors in registers (cached next to this file after the first use).

The numpy pass it replaces runs every operation over all samples at once, which costs an array
allocation per operation and link (about 5 us per sample on a 6-joint arm); this one computes
the same quantity, in the same frames and order, sample by sample. Arrays as packed by
``BatchedInverseDynamics`` (one row per link, parents before children):

    kind (L,) 0 revolute, 1 prismatic, 2 weld;   parent (L,) link index, -1 for the world;
    dof (L,) velocity index (-1 for a weld);     C (L, 3, 3, 3), u (L, 3, 3) (see ``_Link``);
    p_PF, axis_P, axis_B, p_MoBo_B, com_B (L, 3);  mass (L,);  inertia_B (L, 3, 3);
    gravity (3,) in W.

Returns the joint torques (K, n), N m, without the reflected rotor inertia and the damping.
"""

import numpy as np
from numba import njit

__all__ = ["rnea"]


# Not inline="always": inlined into the Numba IR it made the first compilation of rnea 0.7 s
# longer (2.4 s against 1.7 s on the 2-core development machine) for the same speed, LLVM
# inlining the call anyway, and the same results.
@njit(cache=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def rnea(q, v, vdot, n, kind, parent, dof, C, u, p_PF, axis_P, axis_B, p_MoBo_B, com_B, mass,
         inertia_B, gravity):
    K = q.shape[0]
    L = kind.shape[0]
    tau = np.zeros((K, n))
    R = np.empty((L, 3, 3))
    off = np.empty((L, 3))
    om = np.empty((L, 3))
    al = np.empty((L, 3))
    ac = np.empty((L, 3))
    force = np.empty((L, 3))
    moment = np.empty((L, 3))
    t1 = np.empty(3)
    t2 = np.empty(3)
    t3 = np.empty(3)
    aM = np.empty(3)
    pM = np.empty(3)
    wP = np.empty(3)
    dwP = np.empty(3)
    f = np.empty(3)
    m = np.empty(3)
    Iw = np.empty(3)
    for k in range(K):
        for i in range(L):
            p = parent[i]
            if p < 0:
                for a in range(3):
                    wP[a] = 0.0
                    dwP[a] = 0.0
                    aM[a] = -gravity[a]
            else:
                for a in range(3):
                    wP[a] = om[p, a]
                    dwP[a] = al[p, a]
                    aM[a] = ac[p, a]
            qi = vi = ai = 0.0
            if kind[i] != 2:
                qi, vi, ai = q[k, dof[i]], v[k, dof[i]], vdot[k, dof[i]]
            if kind[i] == 0:
                s, c = np.sin(qi), 1.0 - np.cos(qi)
                for a in range(3):
                    for b in range(3):
                        R[i, a, b] = C[i, 0, a, b] + s * C[i, 1, a, b] + c * C[i, 2, a, b]
                    pM[a] = p_PF[i, a]
                    off[i, a] = p_PF[i, a] + u[i, 0, a] + s * u[i, 1, a] + c * u[i, 2, a]
            else:
                for a in range(3):
                    for b in range(3):
                        R[i, a, b] = C[i, 0, a, b]
                    pM[a] = p_PF[i, a] + (axis_P[i, a] * qi if kind[i] == 1 else 0.0)
                    off[i, a] = pM[a] + u[i, 0, a]
            # a_M = a_P + dw_P x p_M + w_P x (w_P x p_M) (+ prismatic terms)
            _cross(dwP, pM, t1)
            _cross(wP, pM, t2)
            _cross(wP, t2, t3)
            for a in range(3):
                aM[a] += t1[a] + t3[a]
            if kind[i] == 1:
                _cross(wP, axis_P[i], t1)
                for a in range(3):
                    aM[a] += 2.0 * t1[a] * vi + axis_P[i, a] * ai
            # into B: R' x
            for a in range(3):
                t1[a] = R[i, 0, a] * wP[0] + R[i, 1, a] * wP[1] + R[i, 2, a] * wP[2]
                t2[a] = R[i, 0, a] * dwP[0] + R[i, 1, a] * dwP[1] + R[i, 2, a] * dwP[2]
                t3[a] = R[i, 0, a] * aM[0] + R[i, 1, a] * aM[1] + R[i, 2, a] * aM[2]
            if kind[i] == 0:
                _cross(t1, axis_B[i], f)
                for a in range(3):
                    om[i, a] = t1[a] + axis_B[i, a] * vi
                    al[i, a] = t2[a] + axis_B[i, a] * ai + f[a] * vi
            else:
                for a in range(3):
                    om[i, a] = t1[a]
                    al[i, a] = t2[a]
            # accel = a_M + dw x r + w x (w x r)
            _cross(al[i], p_MoBo_B[i], t1)
            _cross(om[i], p_MoBo_B[i], t2)
            _cross(om[i], t2, f)
            for a in range(3):
                ac[i, a] = t3[a] + t1[a] + f[a]
            for a in range(3):
                force[i, a] = 0.0
                moment[i, a] = 0.0
        for i in range(L - 1, -1, -1):
            # f = m (a + dw x c + w x (w x c)); moment = I dw + w x (I w) + m c x a
            _cross(al[i], com_B[i], t1)
            _cross(om[i], com_B[i], t2)
            _cross(om[i], t2, t3)
            for a in range(3):
                f[a] = mass[i] * (ac[i, a] + t1[a] + t3[a]) + force[i, a]
                Iw[a] = (inertia_B[i, a, 0] * om[i, 0] + inertia_B[i, a, 1] * om[i, 1]
                         + inertia_B[i, a, 2] * om[i, 2])
            _cross(om[i], Iw, t1)
            _cross(com_B[i], ac[i], t2)
            for a in range(3):
                m[a] = (inertia_B[i, a, 0] * al[i, 0] + inertia_B[i, a, 1] * al[i, 1]
                        + inertia_B[i, a, 2] * al[i, 2] + t1[a] + mass[i] * t2[a]
                        + moment[i, a])
            if kind[i] == 0:
                _cross(p_MoBo_B[i], f, t1)
                tau[k, dof[i]] += (axis_B[i, 0] * (m[0] + t1[0]) + axis_B[i, 1] * (m[1] + t1[1])
                                   + axis_B[i, 2] * (m[2] + t1[2]))
            elif kind[i] == 1:
                tau[k, dof[i]] += axis_B[i, 0] * f[0] + axis_B[i, 1] * f[1] + axis_B[i, 2] * f[2]
            p = parent[i]
            if p >= 0:
                for a in range(3):
                    t1[a] = R[i, a, 0] * f[0] + R[i, a, 1] * f[1] + R[i, a, 2] * f[2]
                    t2[a] = R[i, a, 0] * m[0] + R[i, a, 1] * m[1] + R[i, a, 2] * m[2]
                _cross(off[i], t1, t3)
                for a in range(3):
                    force[p, a] += t1[a]
                    moment[p, a] += t2[a] + t3[a]
    return tau
