"""Path dynamics: the coefficients a1..a4 of eq. (2), and the full model (1) for checking.

Along q = h(s), with a = s'', b = s'^2, c = s':

    tau(s) = a1(s) a + a2(s) b + a3(s) c + a4(s)                                   (2)
    a1 = M(h) h'      a2 = M(h) h'' + C(h, h') h'      a3 = Dv h'      a4 = Fc sgn(h') + g(h)

``M`` includes the reflected rotor inertia ``J_m r^2`` (Drake adds it in ``CalcMassMatrix``), so the
torques are link side, N m, and cover the motor inertia as well.

The rigid-body terms M h', M h'' + C(h, h') h' and g(h) at all the points of a call come from one
compiled Newton-Euler pass over all of them
(:meth:`~drake_topt.batched_dynamics.BatchedInverseDynamics.path_terms`, checked against Drake's
``CalcInverseDynamics`` when the robot's model is built, and against ``CalcMassMatrix``,
``CalcBiasTerm`` and ``CalcGravityGeneralizedForces`` in
``tests/test_path_dynamics_vectorized.py``); for a plant it does not model, from Drake one point
at a time.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["PathDynamics", "compute_path_dynamics", "inverse_dynamics"]


@dataclasses.dataclass(frozen=True, eq=False)
class PathDynamics:
    """The coefficients of (2) on a grid.

    Attributes:
        s: shape (N,), path positions.
        h, dh, ddh: shape (N, n), h(s), h'(s), h''(s) (rad).
        a1, a2, a3, a4: shape (N, n), coefficients of (2): N m per (1/s^2), per (1/s^2),
            per (1/s), and N m. Link side.
        gravity: shape (N, n), g(h(s)), N m (part of a4).
    """

    s: np.ndarray
    h: np.ndarray
    dh: np.ndarray
    ddh: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    a3: np.ndarray
    a4: np.ndarray
    gravity: np.ndarray

    def torque(self, a, b, c) -> np.ndarray:
        """tau of (2) for grid arrays a, b, c of shape (N,); shape (N, n), N m, link side."""
        return (self.a1 * a[:, None] + self.a2 * b[:, None] + self.a3 * c[:, None] + self.a4)

    def joint_acceleration(self, a, b) -> np.ndarray:
        """q'' = h'' b + h' a, shape (N, n), rad/s^2."""
        return self.ddh * b[:, None] + self.dh * a[:, None]


def compute_path_dynamics(robot, samples, *, friction: bool = True) -> PathDynamics:
    """The coefficients a1..a4 of (2) at the samples of a path.

    Args:
        robot: a :class:`~drake_topt.robot.Robot`.
        samples: :class:`~drake_topt.path.PathSamples` (h, h', h'' on a grid of s).
        friction: include viscous (a3) and Coulomb (in a4) friction; False gives the rigid-body
            model M, C, g only (what Drake's Toppra uses).
    """
    a1, a2, gravity = _rigid_terms(robot, samples.h, samples.dh, samples.ddh)
    if friction:
        a3 = samples.dh * robot.viscous
        a4 = gravity + robot.coulomb * np.sign(samples.dh)
    else:
        a3 = np.zeros_like(samples.dh)
        a4 = gravity.copy()
    return PathDynamics(samples.s, samples.h, samples.dh, samples.ddh, a1, a2, a3, a4, gravity)


def inverse_dynamics(robot, q, v, vdot, *, friction: bool = True, coulomb_sign=None) -> np.ndarray:
    """Torque of the complete model (1) for samples of a motion, computed from the motion itself,
    not from the coefficients of (2).

    The rigid-body part with gravity and joint damping is Drake's ``CalcInverseDynamics`` (with
    ``CalcForceElementsContribution``) or, for many samples of a tree of revolute, prismatic and
    weld joints, the same quantity from :class:`~drake_topt.batched_dynamics.BatchedInverseDynamics`
    (a Newton-Euler pass vectorized over the samples, checked against Drake when it is built; the
    coefficients of (2) come from the same pass, :func:`compute_path_dynamics`);
    plus Coulomb friction ``Fc sgn(q')``.

    Args:
        q, v, vdot: shape (K, n): rad, rad/s, rad/s^2.
        friction: include viscous and Coulomb friction.
        coulomb_sign: shape (K, n), the sign used in ``Fc sgn(q')``; default ``sgn(v)``. Along a
            path, pass ``sgn(h'(s))``: it equals ``sgn(q')`` while moving and is the one-sided limit
            where the motion starts or ends at rest (model (2) uses it there too).

    Returns:
        shape (K, n), N m, link side.
    """
    from drake_topt.batched_dynamics import batched_model, drake_inverse_dynamics

    q, v, vdot = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, v, vdot))
    batched = batched_model(robot) if q.shape[0] >= _BATCH_FROM else None
    out = (batched(q, v, vdot) if batched is not None
           else drake_inverse_dynamics(robot.plant, q, v, vdot))
    if friction:
        out += robot.coulomb * (np.sign(v) if coulomb_sign is None else coulomb_sign)
    else:
        out -= robot.viscous * v  # remove the joint damping that the force elements applied
    return out


def static_torque(robot, q) -> np.ndarray:
    """-tau_g(q): the torque that holds the links still at q, shape (K, n), N m, link side (the
    inverse dynamics at zero velocity and acceleration; batched as :func:`inverse_dynamics`)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    zeros = np.zeros_like(q)
    return inverse_dynamics(robot, q, zeros, zeros, friction=False)


def _rigid_terms(robot, h, dh, ddh):
    """``(M(h) h', M(h) h'' + C(h, h') h', g(h))`` at K points, shape (K, n) each (N m per 1/s^2,
    per 1/s^2, and N m; link side): the batched Newton-Euler pass over all points, or Drake per
    point for a plant it does not model."""
    from drake_topt.batched_dynamics import batched_model

    model = batched_model(robot)
    if model is not None:
        return model.path_terms(h, dh, ddh)
    return _drake_rigid_terms(robot.plant, h, dh, ddh)


def _drake_rigid_terms(plant, h, dh, ddh):
    """:func:`_rigid_terms` from Drake's ``CalcMassMatrix``, ``CalcBiasTerm`` and
    ``CalcGravityGeneralizedForces``, one point at a time (Drake has no batched mass matrix):
    the fallback for plants the batched model does not cover, and the reference of the tests."""
    context = plant.CreateDefaultContext()
    N, n = h.shape
    mass = np.empty((N, n, n))
    bias = np.empty((N, n))
    gravity = np.empty((N, n))
    state = np.hstack([h, dh])
    set_state, calc_mass = plant.SetPositionsAndVelocities, plant.CalcMassMatrix
    calc_bias, calc_gravity = plant.CalcBiasTerm, plant.CalcGravityGeneralizedForces
    for k in range(N):
        set_state(context, state[k])
        mass[k] = calc_mass(context)
        bias[k] = calc_bias(context)
        gravity[k] = calc_gravity(context)
    a1 = np.einsum("kij,kj->ki", mass, dh)
    a2 = np.einsum("kij,kj->ki", mass, ddh) + bias
    return a1, a2, -gravity


#: Fewest samples for which :func:`inverse_dynamics` uses the batched model: every call (its
#: compiled pass takes 10-13 us for 1-7 samples of a 6- or 7-joint arm, Drake's per-sample
#: calls with a new context 86-155 us).
_BATCH_FROM = 1
