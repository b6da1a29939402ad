"""Inverse dynamics of model (1) for many samples at once: a recursive Newton-Euler pass
vectorized over the samples.

Drake evaluates inverse dynamics one state at a time; the dense verification of a plan needs it
at 4 N samples (4800 at the default N = 1200), where the per-call overhead of about 30 us per
sample made it a quarter of the whole ``plan()`` call. :class:`BatchedInverseDynamics` reads the
kinematic tree and the inertias from a ``MultibodyPlant`` once and then runs the Newton-Euler
recursions with numpy over all samples together (one loop over the bodies, none over the
samples).

It is an implementation of the model of its own, not a wrapper around Drake's: the planner's
coefficients (2) (:meth:`BatchedInverseDynamics.path_terms`: M h', M h'' + C(h, h') h' and g at
all grid points at once, instead of Drake's ``CalcMassMatrix`` / ``CalcBiasTerm`` /
``CalcGravityGeneralizedForces`` per point) and the dense verification (the torque recomputed
from the sampled trajectory, not from the coefficients) both use it. Each instance checks itself
against Drake's ``CalcInverseDynamics`` at random states when it is built
(:meth:`BatchedInverseDynamics.for_plant` returns None when the check fails or the tree has a
joint it does not model, and the callers fall back to Drake per sample);
``tests/test_path_dynamics_vectorized.py`` checks the path terms against Drake's ``M``, ``C`` and
``g``.

Supported: trees of revolute, prismatic and weld joints from the world (fixed base), with the
plant's gravity, joint damping and reflected rotor inertia. Everything is expressed in the world
frame W; units SI (rad, m, N m, N, kg m^2); all torques link side.
"""

from __future__ import annotations

import dataclasses
import weakref

import numpy as np

__all__ = ["BatchedInverseDynamics", "batched_model", "drake_inverse_dynamics",
           "drake_frame_kinematics"]

#: Relative tolerance of the self-check against Drake (torque error / torque scale).
SELF_CHECK_TOLERANCE = 1e-9


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


# Samples are the last axis: a vector field is (3, K), a rotation field (3, 3, K), so every numpy
# operation below runs over K contiguous values (on stacks of 3-vectors it would not).

def _cross(a, b):
    """a x b for vector fields (3, K) (either may be a constant (3, 1))."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


def _apply(R, x):
    """R x for a rotation field R (3, 3, K) and x (3, K) or a constant (3,)."""
    return R[:, 0] * x[0] + R[:, 1] * x[1] + R[:, 2] * x[2]


def _apply_transpose(R, x):
    """R' x for a rotation field R (3, 3, K) and x (3, K)."""
    return R[0] * x[0] + R[1] * x[1] + R[2] * x[2]


@dataclasses.dataclass(frozen=True)
class _Link:
    """One body B, its inboard joint and its parent P, as constants in the frames of P and B.

    With the joint's frames F (on P) and M (on B): R_PB(q) = R_PF R_FM(q) R_MB. For a revolute
    joint R_FM = I + sin(q) A + (1 - cos(q)) A^2 (Rodrigues, A the axis's cross-product matrix),
    so R_PB = C[0] + sin(q) C[1] + (1 - cos(q)) C[2] and p_PoBo = p_PF + u[0] + sin(q) u[1] +
    (1 - cos(q)) u[2]; for a prismatic joint R_PB = C[0] and p_PoBo = p_PF + axis_P q + u[0]; for
    a weld both are constant (C[0], p_PF + u[0]).
    """

    parent: int            # index into the links list, -1 for the world
    kind: str              # "revolute", "prismatic" or "weld"
    dof: int               # velocity index of the joint (-1 for a weld)
    C: np.ndarray          # (3, 3, 3, 1): the three matrices above, broadcastable over samples
    u: np.ndarray          # (3, 3, 1): the three vectors above
    p_PF: np.ndarray       # (3, 1): p_PoFo_P (= p_PoMo_P for a revolute joint)
    axis_P: np.ndarray     # (3, 1): unit joint axis in P (prismatic: the sliding direction)
    axis_B: np.ndarray     # (3, 1): unit joint axis in B
    p_MoBo_B: np.ndarray   # (3, 1): from the joint's point Mo to Bo, in B
    mass: float
    com_B: np.ndarray      # (3, 1): p_BoBcm_B
    inertia_B: np.ndarray  # (3, 3): I_BBo_B, about Bo


def _samples(*arrays):
    """The arrays as C-contiguous float (K, n) arrays (what the compiled pass takes)."""
    return tuple(np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=float))) for x in arrays)


def _lumped(links):
    """The links with every weld merged into the link it is rigidly attached to: the joint
    torques of the Newton-Euler pass are the same (a weld carries no joint torque), for fewer
    links (a base, flange, tool or fingers welded on: 8 -> 6 links on the bundled arms).

    A welded body's spatial inertia is shifted into its host's frame B (about Bo); a body welded
    to the world, and what is welded to it, is dropped (its forces go to the world); a moving
    link whose parent was a weld gets the weld's constant pose folded into its joint's constants
    (C, u, p_PF, axis_P: expressed in the host's frame instead of the weld's)."""
    host = [-1] * len(links)                  # original index -> index in the lumped list
    pose = [None] * len(links)                # (R_HB, p_HB): the body's pose in its host H
    out = []
    for i, L in enumerate(links):
        if L.parent < 0:
            H, R_HP, p_HP = -1, np.eye(3), np.zeros(3)
        else:
            H = host[L.parent]
            R_HP, p_HP = pose[L.parent]
        if L.kind == "weld":
            R_PB, p_PB = L.C[0, ..., 0], L.p_PF[:, 0] + L.u[0, :, 0]
            host[i], pose[i] = H, (R_HP @ R_PB, p_HP + R_HP @ p_PB)
            if H >= 0 and L.mass > 0.0:
                out[H] = _with_inertia_of(out[H], L, *pose[i])
            continue
        host[i], pose[i] = len(out), (np.eye(3), np.zeros(3))
        out.append(dataclasses.replace(  # (R_HP, p_HP) is the identity under a moving parent
            L, parent=H, C=np.einsum("ab,kbc...->kac...", R_HP, L.C),
            u=np.einsum("ab,kb...->ka...", R_HP, L.u), p_PF=p_HP[:, None] + R_HP @ L.p_PF,
            axis_P=R_HP @ L.axis_P))
    return out


def _with_inertia_of(link, body, R_HB, p_HB):
    """``link`` (frame H) with the mass of ``body`` (frame B, rigidly at pose R_HB, p_HB in H)
    added: mass, center of mass in H and rotational inertia about Ho in H."""
    m, c_B = body.mass, body.com_B[:, 0]
    eye = np.eye(3)
    I_Bcm_B = body.inertia_B - m * (c_B @ c_B * eye - np.outer(c_B, c_B))
    c_H = p_HB + R_HB @ c_B
    I_Ho_H = R_HB @ I_Bcm_B @ R_HB.T + m * (c_H @ c_H * eye - np.outer(c_H, c_H))
    mass = link.mass + m
    com = (link.mass * link.com_B[:, 0] + m * c_H) / mass
    return dataclasses.replace(link, mass=mass, com_B=com[:, None],
                               inertia_B=link.inertia_B + I_Ho_H)


def _pack(links):
    """The links' constants, welds lumped (:func:`_lumped`), as the arrays of
    :func:`drake_topt._rnea_kernel.rnea` (kind, parent, dof, C, u, p_PF, axis_P, axis_B,
    p_MoBo_B, com_B, mass, inertia_B)."""
    links = _lumped(links)
    kinds = {"revolute": 0, "prismatic": 1, "weld": 2}
    vec = lambda name: np.array([getattr(L, name)[:, 0] for L in links], float)  # noqa: E731
    return (np.array([kinds[L.kind] for L in links], np.int64),
            np.array([L.parent for L in links], np.int64),
            np.array([L.dof for L in links], np.int64),
            np.ascontiguousarray(np.array([L.C[..., 0] for L in links], float)),
            np.ascontiguousarray(np.array([L.u[..., 0] for L in links], float)),
            vec("p_PF"), vec("axis_P"), vec("axis_B"), vec("p_MoBo_B"), vec("com_B"),
            np.array([L.mass for L in links], float),
            np.ascontiguousarray(np.array([L.inertia_B for L in links], float)))


class BatchedInverseDynamics:
    """tau = M(q) q'' + C(q, q') q' - tau_g(q) + D q' (+ J_m r^2 q'', in M) for (K, n) samples.

    The same quantity as Drake's ``CalcInverseDynamics`` with the plant's force elements
    (gravity and joint damping), without Coulomb friction (the caller adds ``Fc sgn(q')``).
    Build with :meth:`for_plant`.
    """

    def __init__(self, links, num_velocities, gravity_W, reflected, damping, link_of_body):
        self._links = links
        self._packed = (None, None)  # (the links packed, their arrays)
        self._link_of_body = link_of_body
        self.num_velocities = num_velocities
        self._gravity = np.asarray(gravity_W, dtype=float)
        self._reflected = reflected
        self._damping = damping

    # ------------------------------------------------------------------ construction
    @classmethod
    def for_plant(cls, plant, context=None, *, check_states: int = 4, seed: int = 0):
        """The batched model of a finalized plant, or None if the plant has a joint other than
        revolute, prismatic or weld, a free body, or fails the self-check against
        ``CalcInverseDynamics`` at ``check_states`` random states (relative error
        :data:`SELF_CHECK_TOLERANCE`). ``context``: the plant context whose parameters
        (inertias, frame poses, damping) are used (default: a default context)."""
        from pydrake.multibody.tree import PrismaticJoint, RevoluteJoint, WeldJoint

        if context is None:
            context = plant.CreateDefaultContext()
        if plant.num_positions() != plant.num_velocities():
            return None
        world = plant.world_body().index()
        joints = [plant.get_joint(j) for j in plant.GetJointIndices()]
        inboard = {joint.child_body().index(): joint for joint in joints}
        children = {}
        for child, joint in sorted(inboard.items(), key=lambda kv: int(kv[0])):
            children.setdefault(joint.parent_body().index(), []).append(child)
        order, position = [], {}
        stack = [world]
        while stack:  # parents before children, depth-first from the world
            for child in reversed(children.get(stack.pop(), [])):
                position[child] = len(order)
                order.append(child)
                stack.append(child)
        if len(order) != plant.num_bodies() - 1:  # a free body (floating joint) or an odd tree
            return None
        links = []
        for body_index in order:
            joint = inboard[body_index]
            body = plant.get_body(body_index)
            if isinstance(joint, RevoluteJoint):
                kind, axis = "revolute", np.asarray(joint.revolute_axis(), dtype=float)
            elif isinstance(joint, PrismaticJoint):
                kind, axis = "prismatic", np.asarray(joint.translation_axis(), dtype=float)
            elif isinstance(joint, WeldJoint):
                kind, axis = "weld", np.zeros(3)
            else:
                return None
            X_PF = joint.frame_on_parent().CalcPoseInBodyFrame(context)
            X_BM = joint.frame_on_child().CalcPoseInBodyFrame(context)
            R_PF, p_PF = X_PF.rotation().matrix(), X_PF.translation()
            R_MB, p_MB = X_BM.inverse().rotation().matrix(), X_BM.inverse().translation()
            if kind == "weld":
                X_FM = joint.X_FM()
                R_PF = R_PF @ X_FM.rotation().matrix()   # fold X_FM into the parent side
                p_PF = p_PF + X_PF.rotation().matrix() @ X_FM.translation()
                powers = [np.eye(3), np.zeros((3, 3)), np.zeros((3, 3))]
            elif kind == "revolute":
                axis = axis / np.linalg.norm(axis)
                A = _skew(axis)
                powers = [np.eye(3), A, A @ A]
            else:
                axis = axis / np.linalg.norm(axis)
                powers = [np.eye(3), np.zeros((3, 3)), np.zeros((3, 3))]
            M_B = body.CalcSpatialInertiaInBodyFrame(context)
            parent = joint.parent_body().index()
            links.append(_Link(
                parent=-1 if parent == world else position[parent], kind=kind,
                dof=-1 if kind == "weld" else joint.velocity_start(),
                C=np.array([R_PF @ Ak @ R_MB for Ak in powers])[..., None],
                u=np.array([R_PF @ Ak @ p_MB for Ak in powers])[..., None],
                p_PF=p_PF[:, None], axis_P=(R_PF @ axis)[:, None],
                axis_B=(R_MB.T @ axis)[:, None], p_MoBo_B=(R_MB.T @ p_MB)[:, None],
                mass=float(M_B.get_mass()), com_B=np.asarray(M_B.get_com(), dtype=float)[:, None],
                inertia_B=M_B.CalcRotationalInertia().CopyToFullMatrix3()))
        n = plant.num_velocities()
        reflected = np.zeros(n)
        damping = np.zeros(n)
        for a in plant.GetJointActuatorIndices():
            actuator = plant.get_joint_actuator(a)
            reflected[actuator.joint().velocity_start()] += actuator.calc_reflected_inertia(
                context)
        for joint in joints:
            if joint.num_velocities() == 1:
                damping[joint.velocity_start()] = joint.GetDampingVector(context)[0]
        model = cls(links, n, plant.gravity_field().gravity_vector(), reflected, damping,
                    position)
        return model if model._agrees_with(plant, context, check_states, seed) else None

    def _agrees_with(self, plant, context, count, seed) -> bool:
        n = self.num_velocities
        rng = np.random.default_rng(seed)
        lo = np.maximum(plant.GetPositionLowerLimits(), -np.pi)
        hi = np.minimum(plant.GetPositionUpperLimits(), np.pi)
        q = rng.uniform(lo, hi, (count, n))
        v, vdot = rng.uniform(-2, 2, (count, n)), rng.uniform(-5, 5, (count, n))
        drake = drake_inverse_dynamics(plant, q, v, vdot, context=context)
        scale = np.maximum(1.0, np.abs(drake).max(axis=1, keepdims=True))
        if not np.all(np.abs(self(q, v, vdot) - drake) <= SELF_CHECK_TOLERANCE * scale):
            return False
        # and the kinematics of frame_kinematics, at the origin of every body
        from pydrake.math import RigidTransform

        for body_index in self._link_of_body:
            frame = plant.get_body(body_index).body_frame()
            p, f = self.frame_kinematics(body_index, RigidTransform(), q, v, vdot)
            p_ref, f_ref = drake_frame_kinematics(plant, frame, q, v, vdot, context=context)
            if not (np.allclose(p, p_ref, rtol=0, atol=SELF_CHECK_TOLERANCE)
                    and np.allclose(f, f_ref, rtol=0, atol=SELF_CHECK_TOLERANCE
                                    * max(1.0, np.abs(f_ref).max()))):
                return False
        return True

    # ------------------------------------------------------------------ evaluation
    def _forward(self, q, v, vdot):
        """The forward pass: per link, R_PB (3, 3, K), p_PoBo_P (3, K), and in B the angular
        velocity, the angular acceleration and the acceleration of Bo minus gravity (3, K)."""
        K = q.shape[0]
        qT, vT, aT = q.T, v.T, vdot.T
        count = len(self._links)
        # Per body, in its own frame B: R_PB (3, 3, K), p_PoBo_P (3, K), angular velocity and
        # acceleration, and the acceleration of Bo minus gravity (gravity as a base
        # acceleration), each (3, K).
        rotation, offset = [None] * count, [None] * count
        omega, alpha, accel = [None] * count, [None] * count, [None] * count
        zero = np.zeros((3, 1))
        for i, L in enumerate(self._links):
            if L.parent < 0:  # the world: at rest, accelerating upwards against gravity
                w_P, dw_P, a_P = zero, zero, -self._gravity[:, None]
            else:
                w_P, dw_P, a_P = omega[L.parent], alpha[L.parent], accel[L.parent]
            # the joint's point Mo, expressed in P, and its acceleration
            if L.kind == "revolute":
                qi, vi, ai = qT[L.dof], vT[L.dof], aT[L.dof]
                s, c = np.sin(qi), 1.0 - np.cos(qi)
                R = L.C[0] + s * L.C[1] + c * L.C[2]
                p_M = L.p_PF
                a_M = a_P + _cross(dw_P, p_M) + _cross(w_P, _cross(w_P, p_M))
                offset[i] = L.p_PF + L.u[0] + s * L.u[1] + c * L.u[2]
            elif L.kind == "prismatic":
                qi, vi, ai = qT[L.dof], vT[L.dof], aT[L.dof]
                R = np.broadcast_to(L.C[0], (3, 3, K))
                p_M = L.p_PF + L.axis_P * qi
                a_M = (a_P + _cross(dw_P, p_M) + _cross(w_P, _cross(w_P, p_M))
                       + 2.0 * _cross(w_P, L.axis_P) * vi + L.axis_P * ai)
                offset[i] = p_M + L.u[0]
            else:  # weld
                R = np.broadcast_to(L.C[0], (3, 3, K))
                p_M = L.p_PF
                a_M = a_P + _cross(dw_P, p_M) + _cross(w_P, _cross(w_P, p_M))
                offset[i] = np.broadcast_to(L.p_PF + L.u[0], (3, K))
            rotation[i] = R
            w_in_B = _apply_transpose(R, np.broadcast_to(w_P, (3, K)))
            dw_in_B = _apply_transpose(R, np.broadcast_to(dw_P, (3, K)))
            a_M = _apply_transpose(R, np.broadcast_to(a_M, (3, K)))
            if L.kind == "revolute":
                w = w_in_B + L.axis_B * vi
                dw = dw_in_B + L.axis_B * ai + _cross(w_in_B, L.axis_B) * vi
            else:
                w, dw = w_in_B, dw_in_B
            r = L.p_MoBo_B
            omega[i], alpha[i] = w, dw
            accel[i] = a_M + _cross(dw, r) + _cross(w, _cross(w, r))
        return rotation, offset, omega, alpha, accel

    def __call__(self, q, v, vdot) -> np.ndarray:
        """Joint torques, shape (K, n), N m, for q, v, vdot of shape (K, n) (rad, rad/s,
        rad/s^2; velocity order = the plant's): the Newton-Euler pass compiled by Numba
        (:mod:`drake_topt._rnea_kernel`), sample by sample."""
        q, v, vdot = _samples(q, v, vdot)
        tau = self._rnea(q, v, vdot, self._gravity)
        return tau + self._reflected * vdot + self._damping * v

    def path_terms(self, h, dh, ddh):
        """The rigid-body terms of the path dynamics (2) at K points of a path q = h(s):
        ``(M(h) h', M(h) h'' + C(h, h') h', g(h))``, each shape (K, n), N m (per 1/s^2 for the
        first two), link side, for h, h', h'' of shape (K, n) (rad, per unit s).

        ``M`` includes the reflected rotor inertia J_m r^2 (as Drake's ``CalcMassMatrix``), ``C``
        is Drake's ``CalcBiasTerm`` (no damping) and g = -``CalcGravityGeneralizedForces``.
        Newton-Euler passes without gravity give M h' = RNEA(h, 0, h') and M h'' + C h' =
        RNEA(h, h', h'') (plus J_m r^2 h' and J_m r^2 h'', which the pass leaves out), and one with
        gravity at rest gives g = RNEA(h, 0, 0): no difference of large terms, so they agree with
        Drake's to rounding (checked in ``tests/test_path_dynamics_vectorized.py``)."""
        h, dh, ddh = _samples(h, dh, ddh)
        K = h.shape[0]
        rigid = self._rnea(np.concatenate([h, h]), np.concatenate([np.zeros_like(dh), dh]),
                           np.concatenate([dh, ddh]), np.zeros(3))
        gravity = self._rnea(h, np.zeros_like(h), np.zeros_like(h), self._gravity)
        a1 = rigid[:K] + self._reflected * dh
        a2 = rigid[K:] + self._reflected * ddh
        return a1, a2, gravity

    def _rnea(self, q, v, vdot, gravity_W):
        """The compiled Newton-Euler pass (:mod:`drake_topt._rnea_kernel`) for C-contiguous
        float (K, n) arrays and the gravity vector ``gravity_W`` (3,): joint torques without the
        reflected rotor inertia and the damping."""
        from drake_topt._rnea_kernel import rnea

        packed = self._packed[0]  # the links are replaced, not changed, when edited
        if packed is None or len(packed) != len(self._links) or any(
                a is not b for a, b in zip(packed, self._links)):
            self._packed = (tuple(self._links), _pack(self._links))
        return rnea(q, v, vdot, self.num_velocities, *self._packed[1], gravity_W)

    def frame_kinematics(self, body_index, X_BT, q, v, vdot):
        """Position and accelerometer reading of a frame T fixed on a body B, for (K, n) samples.

        Args:
            body_index: the plant's ``BodyIndex`` of B.
            X_BT: ``RigidTransform``, the pose of T in B.
            q, v, vdot: shape (K, n), rad, rad/s, rad/s^2.

        Returns:
            (p_WT, f_T): T's origin in the world frame (m) and the specific force a_WT - g
            expressed in T (m/s^2, what Drake's ``Accelerometer`` at T reads), shape (K, 3) each.
        """
        q, v, vdot = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, v, vdot))
        K = q.shape[0]
        if body_index not in self._link_of_body:  # the world body
            p = np.broadcast_to(X_BT.translation(), (K, 3)).copy()
            f = np.broadcast_to(X_BT.rotation().matrix().T @ -self._gravity, (K, 3)).copy()
            return p, f
        i = self._link_of_body[body_index]
        rotation, offset, omega, alpha, accel = self._forward(q, v, vdot)
        chain = []
        while i >= 0:
            chain.append(i)
            i = self._links[i].parent
        R_W = np.broadcast_to(np.eye(3)[:, :, None], (3, 3, K))
        p_W = np.zeros((3, K))
        for k in reversed(chain):  # from the base out
            p_W = p_W + _apply(R_W, offset[k])
            R_W = np.einsum("ijk,jlk->ilk", R_W, rotation[k])
        link = chain[0]
        p_BT = X_BT.translation()[:, None]
        w, dw = omega[link], alpha[link]
        f_B = accel[link] + _cross(dw, p_BT) + _cross(w, _cross(w, p_BT))
        p_WT = p_W + _apply(R_W, p_BT[:, 0])
        f_T = X_BT.rotation().matrix().T @ f_B
        return p_WT.T, f_T.T


_MODELS = weakref.WeakKeyDictionary()


def batched_model(robot):
    """The :class:`BatchedInverseDynamics` of ``robot.plant`` (a
    :class:`~drake_topt.robot.Robot`), built once per robot; None if the plant is not one it
    covers or it did not match Drake at the self-check."""
    try:
        return _MODELS[robot]
    except KeyError:
        model = _MODELS[robot] = BatchedInverseDynamics.for_plant(robot.plant)
        return model


def drake_inverse_dynamics(plant, q, v, vdot, *, context=None) -> np.ndarray:
    """Drake's ``CalcInverseDynamics`` with the force elements (gravity, joint damping) from
    ``CalcForceElementsContribution``, one sample at a time; (K, n) arrays, N m. ``context``:
    whose parameters to use (cloned; default: a default context)."""
    from pydrake.multibody.tree import MultibodyForces

    context = plant.CreateDefaultContext() if context is None else context.Clone()
    forces = MultibodyForces(plant)
    out = np.empty_like(q)
    # One call per sample (Drake has no batched inverse dynamics), with the per-call overhead
    # kept small: one state write, bound methods.
    state = np.hstack([q, v])
    set_state = plant.SetPositionsAndVelocities
    calc_forces, calc_id = plant.CalcForceElementsContribution, plant.CalcInverseDynamics
    for k in range(q.shape[0]):
        set_state(context, state[k])
        calc_forces(context, forces)
        out[k] = calc_id(context, vdot[k], forces)
    return out


def drake_frame_kinematics(plant, frame, q, v, vdot, *, context=None):
    """Drake's reference for :meth:`BatchedInverseDynamics.frame_kinematics`, one sample at a
    time: the origin of ``frame`` in the world frame (m) and the specific force a_WT - g in
    ``frame`` (m/s^2), shape (K, 3) each, from ``CalcRelativeTransform``,
    ``CalcJacobianTranslationalVelocity`` and ``CalcBiasTranslationalAcceleration``."""
    from pydrake.multibody.tree import JacobianWrtVariable

    context = plant.CreateDefaultContext() if context is None else context.Clone()
    world = plant.world_frame()
    gravity = plant.gravity_field().gravity_vector()
    origin = np.zeros(3)
    K = q.shape[0]
    position, specific_force = np.empty((K, 3)), np.empty((K, 3))
    for k in range(K):  # multibody kinematics has no batched API
        plant.SetPositions(context, q[k])
        plant.SetVelocities(context, v[k])
        X_WT = plant.CalcRelativeTransform(context, world, frame)
        J = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, frame, origin,
                                                    world, world)
        bias = plant.CalcBiasTranslationalAcceleration(context, JacobianWrtVariable.kV, frame,
                                                       origin, world, world).reshape(3)
        position[k] = X_WT.translation()
        specific_force[k] = X_WT.rotation().inverse().multiply(J @ vdot[k] + bias - gravity)
    return position, specific_force
