"""The recursive Newton-Euler pass of :mod:`drake_topt.batched_dynamics`, compiled by Numba
(cached next to this file after the first use).

The numpy pass it replaces runs every operation over all samples at once, which costs an array
allocation per operation and link (about 5 us per sample on a 6-joint arm). This one takes the
samples in blocks of :data:`BLOCK`: per block it walks the links (forward, then backward) and
each step is a loop over the block's samples, which the compiler turns into vector instructions
(0.24-0.27 us per sample on the bundled arms, against 0.51 us for the same pass one sample at a
time; the sines and cosines stay scalar calls to C's ``sin`` and ``cos``). Every sample sees
the same floating-point operations in the same order as in that sample-by-sample pass, so the
torques are bitwise its ones, wherever a sample sits in a block (``tests/test_batched_dynamics.py``;
where Numba uses Intel's SVML, installed separately, it may vectorize the sines and cosines too,
which are then SVML's, accurate to an ulp but not C's bits). Arrays as packed by
``BatchedInverseDynamics`` (one row per link, parents before children):

    kind (L,) 0 revolute, 1 prismatic, 2 weld;   parent (L,) link index, -1 for the world;
    dof (L,) velocity index (-1 for a weld);     C (L, 3, 3, 3), u (L, 3, 3) (see ``_Link``);
    p_PF, axis_P, axis_B, p_MoBo_B, com_B (L, 3);  mass (L,);  inertia_B (L, 3, 3);
    gravity (3,) in W.

Returns the joint torques (K, n), N m, without the reflected rotor inertia and the damping.
"""

import numpy as np
from numba import njit

__all__ = ["rnea", "BLOCK"]

#: Samples per block: 32 measured fastest of 8-64 on the development machine (AVX-512), and the
#: block's link arrays stay in the first-level cache.
BLOCK = 32


@njit(cache=True)
def _cross(a0, a1, a2, b0, b1, b2):
    """a x b."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def _rotate(R, i, b, x0, x1, x2):
    """R_PB x of link i, sample b of the block (R row-major in R[i, :, b])."""
    return (R[i, 0, b] * x0 + R[i, 1, b] * x1 + R[i, 2, b] * x2,
            R[i, 3, b] * x0 + R[i, 4, b] * x1 + R[i, 5, b] * x2,
            R[i, 6, b] * x0 + R[i, 7, b] * x1 + R[i, 8, b] * x2)


@njit(cache=True)
def _rotate_back(R, i, b, x0, x1, x2):
    """R_PB' x (from P into B)."""
    return (R[i, 0, b] * x0 + R[i, 3, b] * x1 + R[i, 6, b] * x2,
            R[i, 1, b] * x0 + R[i, 4, b] * x1 + R[i, 7, b] * x2,
            R[i, 2, b] * x0 + R[i, 5, b] * x1 + R[i, 8, b] * x2)


@njit(cache=True, error_model="numpy")
def rnea(q, v, vdot, n, kind, parent, dof, C, u, p_PF, axis_P, axis_B, p_MoBo_B, com_B, mass,
         inertia_B, gravity):
    K = q.shape[0]
    L = kind.shape[0]
    B = BLOCK
    tau = np.zeros((K, n))
    # per link and sample of the block: R_PB (row-major), the offset p_PoBo_P, and in B the
    # angular velocity, angular acceleration and acceleration of Bo minus gravity; the force and
    # moment the children pass up
    R = np.empty((L, 9, B))
    off = np.empty((L, 3, B))
    om = np.zeros((L, 3, B))
    al = np.zeros((L, 3, B))
    ac = np.zeros((L, 3, B))
    force = np.empty((L, 3, B))
    moment = np.empty((L, 3, B))
    sn, cs = np.empty(B), np.empty(B)  # sin q, 1 - cos q of a revolute joint
    qv, vv, av = np.empty(B), np.empty(B), np.empty(B)  # the joint's q, v, vdot
    parent_motion = np.zeros((9, B))  # the parent's w, dw, a (the world: 0, 0, -g)
    p_M = np.zeros((3, B))  # the joint's point Mo in P
    for k0 in range(0, K, B):
        nb = min(B, K - k0)
        # ---------------------------------------------------------------- forward
        for i in range(L):
            p = parent[i]
            kd = kind[i]
            rev, pri = kd == 0, kd == 1
            if kd != 2:
                d = dof[i]
                for b in range(nb):
                    qv[b] = q[k0 + b, d]
                    vv[b] = v[k0 + b, d]
                    av[b] = vdot[k0 + b, d]
            else:
                for b in range(nb):
                    qv[b] = 0.0
                    vv[b] = 0.0
                    av[b] = 0.0
            if rev:
                for b in range(nb):
                    sn[b] = np.sin(qv[b])
                    cs[b] = 1.0 - np.cos(qv[b])
            if p < 0:
                g0, g1, g2 = -gravity[0], -gravity[1], -gravity[2]
                for b in range(nb):
                    for a in range(6):
                        parent_motion[a, b] = 0.0
                    parent_motion[6, b] = g0
                    parent_motion[7, b] = g1
                    parent_motion[8, b] = g2
            else:
                for a in range(3):
                    for b in range(nb):
                        parent_motion[a, b] = om[p, a, b]
                        parent_motion[3 + a, b] = al[p, a, b]
                        parent_motion[6 + a, b] = ac[p, a, b]
            # R_PB, p_M and the offset
            for a in range(3):
                if rev:
                    for c in range(3):
                        c0, c1, c2 = C[i, 0, a, c], C[i, 1, a, c], C[i, 2, a, c]
                        for b in range(nb):
                            R[i, 3 * a + c, b] = c0 + sn[b] * c1 + cs[b] * c2
                    pf, u0, u1, u2 = p_PF[i, a], u[i, 0, a], u[i, 1, a], u[i, 2, a]
                    for b in range(nb):
                        p_M[a, b] = pf
                        off[i, a, b] = pf + u0 + sn[b] * u1 + cs[b] * u2
                else:
                    for c in range(3):
                        c0 = C[i, 0, a, c]
                        for b in range(nb):
                            R[i, 3 * a + c, b] = c0
                    pf, ax, u0 = p_PF[i, a], axis_P[i, a], u[i, 0, a]
                    for b in range(nb):
                        p_M[a, b] = pf + (ax * qv[b] if pri else 0.0)
                        off[i, a, b] = p_M[a, b] + u0
            e0, e1, e2 = axis_B[i, 0], axis_B[i, 1], axis_B[i, 2]
            ap0, ap1, ap2 = axis_P[i, 0], axis_P[i, 1], axis_P[i, 2]
            r0, r1, r2 = p_MoBo_B[i, 0], p_MoBo_B[i, 1], p_MoBo_B[i, 2]
            for b in range(nb):
                w0, w1, w2 = parent_motion[0, b], parent_motion[1, b], parent_motion[2, b]
                dw0, dw1, dw2 = parent_motion[3, b], parent_motion[4, b], parent_motion[5, b]
                m0, m1, m2 = parent_motion[6, b], parent_motion[7, b], parent_motion[8, b]
                p0, p1, p2 = p_M[0, b], p_M[1, b], p_M[2, b]
                vi, ai = vv[b], av[b]
                # a_M = a_P + dw_P x p_M + w_P x (w_P x p_M) (+ the prismatic terms)
                x0, x1, x2 = _cross(dw0, dw1, dw2, p0, p1, p2)
                y0, y1, y2 = _cross(w0, w1, w2, p0, p1, p2)
                z0, z1, z2 = _cross(w0, w1, w2, y0, y1, y2)
                m0 += x0 + z0
                m1 += x1 + z1
                m2 += x2 + z2
                if pri:
                    x0, x1, x2 = _cross(w0, w1, w2, ap0, ap1, ap2)
                    m0 += 2.0 * x0 * vi + ap0 * ai
                    m1 += 2.0 * x1 * vi + ap1 * ai
                    m2 += 2.0 * x2 * vi + ap2 * ai
                a0, a1, a2 = _rotate_back(R, i, b, w0, w1, w2)  # into B
                b0, b1, b2 = _rotate_back(R, i, b, dw0, dw1, dw2)
                c0, c1, c2 = _rotate_back(R, i, b, m0, m1, m2)
                if rev:  # w = R'w_P + axis v, dw = R'dw_P + axis vdot + (R'w_P x axis) v
                    x0, x1, x2 = _cross(a0, a1, a2, e0, e1, e2)
                    o0, o1, o2 = a0 + e0 * vi, a1 + e1 * vi, a2 + e2 * vi
                    l0 = b0 + e0 * ai + x0 * vi
                    l1 = b1 + e1 * ai + x1 * vi
                    l2 = b2 + e2 * ai + x2 * vi
                else:
                    o0, o1, o2 = a0, a1, a2
                    l0, l1, l2 = b0, b1, b2
                om[i, 0, b], om[i, 1, b], om[i, 2, b] = o0, o1, o2
                al[i, 0, b], al[i, 1, b], al[i, 2, b] = l0, l1, l2
                # accel = a_M + dw x r + w x (w x r)
                x0, x1, x2 = _cross(l0, l1, l2, r0, r1, r2)
                y0, y1, y2 = _cross(o0, o1, o2, r0, r1, r2)
                z0, z1, z2 = _cross(o0, o1, o2, y0, y1, y2)
                ac[i, 0, b] = c0 + x0 + z0
                ac[i, 1, b] = c1 + x1 + z1
                ac[i, 2, b] = c2 + x2 + z2
                for a in range(3):
                    force[i, a, b] = 0.0
                    moment[i, a, b] = 0.0
        # ---------------------------------------------------------------- backward
        for i in range(L - 1, -1, -1):
            cm0, cm1, cm2 = com_B[i, 0], com_B[i, 1], com_B[i, 2]
            ms = mass[i]
            I00, I01, I02 = inertia_B[i, 0, 0], inertia_B[i, 0, 1], inertia_B[i, 0, 2]
            I10, I11, I12 = inertia_B[i, 1, 0], inertia_B[i, 1, 1], inertia_B[i, 1, 2]
            I20, I21, I22 = inertia_B[i, 2, 0], inertia_B[i, 2, 1], inertia_B[i, 2, 2]
            rev, pri = kind[i] == 0, kind[i] == 1
            d = dof[i]
            p = parent[i]
            e0, e1, e2 = axis_B[i, 0], axis_B[i, 1], axis_B[i, 2]
            r0, r1, r2 = p_MoBo_B[i, 0], p_MoBo_B[i, 1], p_MoBo_B[i, 2]
            for b in range(nb):
                o0, o1, o2 = om[i, 0, b], om[i, 1, b], om[i, 2, b]
                l0, l1, l2 = al[i, 0, b], al[i, 1, b], al[i, 2, b]
                c0, c1, c2 = ac[i, 0, b], ac[i, 1, b], ac[i, 2, b]
                # f = m (a + dw x c + w x (w x c)) + the children's
                x0, x1, x2 = _cross(l0, l1, l2, cm0, cm1, cm2)
                y0, y1, y2 = _cross(o0, o1, o2, cm0, cm1, cm2)
                z0, z1, z2 = _cross(o0, o1, o2, y0, y1, y2)
                f0 = ms * (c0 + x0 + z0) + force[i, 0, b]
                f1 = ms * (c1 + x1 + z1) + force[i, 1, b]
                f2 = ms * (c2 + x2 + z2) + force[i, 2, b]
                # moment = I dw + w x (I w) + m c x a + the children's
                iw0 = I00 * o0 + I01 * o1 + I02 * o2
                iw1 = I10 * o0 + I11 * o1 + I12 * o2
                iw2 = I20 * o0 + I21 * o1 + I22 * o2
                x0, x1, x2 = _cross(o0, o1, o2, iw0, iw1, iw2)
                y0, y1, y2 = _cross(cm0, cm1, cm2, c0, c1, c2)
                n0 = I00 * l0 + I01 * l1 + I02 * l2 + x0 + ms * y0 + moment[i, 0, b]
                n1 = I10 * l0 + I11 * l1 + I12 * l2 + x1 + ms * y1 + moment[i, 1, b]
                n2 = I20 * l0 + I21 * l1 + I22 * l2 + x2 + ms * y2 + moment[i, 2, b]
                if rev:  # the moment about the joint's point, along the axis
                    x0, x1, x2 = _cross(r0, r1, r2, f0, f1, f2)
                    tau[k0 + b, d] += e0 * (n0 + x0) + e1 * (n1 + x1) + e2 * (n2 + x2)
                elif pri:
                    tau[k0 + b, d] += e0 * f0 + e1 * f1 + e2 * f2
                if p >= 0:  # into P: R f, R n + offset x R f
                    g0, g1, g2 = _rotate(R, i, b, f0, f1, f2)
                    h0, h1, h2 = _rotate(R, i, b, n0, n1, n2)
                    x0, x1, x2 = _cross(off[i, 0, b], off[i, 1, b], off[i, 2, b], g0, g1, g2)
                    force[p, 0, b] += g0
                    force[p, 1, b] += g1
                    force[p, 2, b] += g2
                    moment[p, 0, b] += h0 + x0
                    moment[p, 1, b] += h1 + x1
                    moment[p, 2, b] += h2 + x2
    return tau
