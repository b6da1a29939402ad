"""The batched Newton-Euler inverse dynamics against Drake's CalcInverseDynamics, on plants it
has not seen: random trees with offset joint frames, every supported joint type, rotor inertia
and damping; and its refusal of what it does not model."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (BallRpyJoint, FixedOffsetFrame, MultibodyForces,
                                    PrismaticJoint, RevoluteJoint, SpatialInertia, UnitInertia,
                                    WeldJoint)

from drake_topt.batched_dynamics import BatchedInverseDynamics


def _random_pose(rng, scale=0.3):
    return RigidTransform(RollPitchYaw(rng.uniform(-np.pi, np.pi, 3)), rng.normal(size=3) * scale)


def _random_tree(rng, num_bodies, *, kinds=("revolute", "prismatic", "weld"), extra=None):
    plant = MultibodyPlant(0.0)
    plant.mutable_gravity_field().set_gravity_vector(rng.normal(size=3) * 5.0)
    bodies = [plant.world_body()]
    for i in range(num_bodies):
        mass = rng.uniform(0.5, 5.0)
        com = rng.normal(size=3) * 0.1
        G = UnitInertia.SolidBox(*rng.uniform(0.05, 0.5, 3)).ShiftFromCenterOfMass(-com)
        body = plant.AddRigidBody(f"b{i}", SpatialInertia(mass, com, G))
        parent = bodies[int(rng.integers(0, len(bodies)))]  # a tree, often branched
        F = plant.AddFrame(FixedOffsetFrame(f"F{i}", parent.body_frame(), _random_pose(rng)))
        M = plant.AddFrame(FixedOffsetFrame(f"M{i}", body.body_frame(), _random_pose(rng)))
        kind = kinds[int(rng.integers(0, len(kinds)))] if i else "revolute"
        axis = rng.normal(size=3)
        if kind == "revolute":
            joint = plant.AddJoint(RevoluteJoint(f"j{i}", F, M, axis / np.linalg.norm(axis),
                                                 damping=rng.uniform(0, 3)))
        elif kind == "prismatic":
            joint = plant.AddJoint(PrismaticJoint(f"j{i}", F, M, axis / np.linalg.norm(axis),
                                                  damping=rng.uniform(0, 3)))
        else:
            joint = plant.AddJoint(WeldJoint(f"j{i}", F, M, _random_pose(rng)))
        if kind != "weld":
            actuator = plant.AddJointActuator(f"a{i}", joint)
            actuator.set_default_rotor_inertia(rng.uniform(0, 1e-3))
            actuator.set_default_gear_ratio(rng.uniform(1, 100))
        bodies.append(body)
    if extra is not None:
        extra(plant, bodies)
    plant.Finalize()
    return plant


def _drake(plant, q, v, vdot):
    context = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)
    out = []
    for k in range(q.shape[0]):
        plant.SetPositions(context, q[k])
        plant.SetVelocities(context, v[k])
        plant.CalcForceElementsContribution(context, forces)
        out.append(plant.CalcInverseDynamics(context, vdot[k], forces))
    return np.array(out)


@pytest.mark.parametrize("seed", range(6))
def test_matches_drake_on_random_trees(seed):
    rng = np.random.default_rng(seed)
    plant = _random_tree(rng, int(rng.integers(2, 9)))
    model = BatchedInverseDynamics.for_plant(plant)
    assert model is not None
    n = plant.num_velocities()
    q = rng.uniform(-3, 3, (50, n))
    v, vdot = rng.uniform(-4, 4, (50, n)), rng.uniform(-10, 10, (50, n))
    expected = _drake(plant, q, v, vdot)
    np.testing.assert_allclose(model(q, v, vdot), expected,
                               atol=1e-9 * max(1.0, np.abs(expected).max()))


@pytest.mark.parametrize("seed", range(4))
def test_welds_are_lumped_into_their_hosts_with_the_same_torques(seed):
    from drake_topt.batched_dynamics import _lumped

    rng = np.random.default_rng(100 + seed)
    # mostly welds: chains of them, on the world and between moving links
    plant = _random_tree(rng, 12, kinds=("revolute", "weld", "weld", "prismatic", "weld"))
    model = BatchedInverseDynamics.for_plant(plant)
    assert model is not None
    lumped = _lumped(model._links)
    n = plant.num_velocities()
    assert len(lumped) == n < len(model._links) and all(L.kind != "weld" for L in lumped)
    q = rng.uniform(-3, 3, (40, n))
    v, vdot = rng.uniform(-4, 4, (40, n)), rng.uniform(-10, 10, (40, n))
    expected = _drake(plant, q, v, vdot)
    np.testing.assert_allclose(model(q, v, vdot), expected,
                               atol=1e-9 * max(1.0, np.abs(expected).max()))


def _svml() -> bool:
    from numba import config

    return bool(getattr(config, "USING_SVML", False))


@pytest.mark.skipif(_svml(), reason="with Intel's SVML Numba may vectorize sin and cos in blocks")
@pytest.mark.parametrize("seed", range(3))
def test_samples_in_blocks_are_the_samples_one_at_a_time_bitwise(seed, monkeypatch):
    """The compiled pass takes the samples in blocks (vector instructions across a block); each
    sample's torque is the one it gets alone, to the bit, wherever it sits in a block (the
    last, partial block too), on trees of every joint kind (welds kept, not lumped)."""
    from drake_topt import batched_dynamics
    from drake_topt._rnea_kernel import BLOCK, rnea

    rng = np.random.default_rng(200 + seed)
    plant = _random_tree(rng, 9, kinds=("revolute", "prismatic", "weld"))
    model = BatchedInverseDynamics.for_plant(plant)
    n = plant.num_velocities()
    K = 2 * BLOCK + 5
    q, v, vdot = (np.ascontiguousarray(rng.uniform(-3, 3, (K, n))) for _ in range(3))
    lumped = batched_dynamics._pack(model._links)
    monkeypatch.setattr(batched_dynamics, "_lumped", lambda links: links)  # the welds kept
    kept = batched_dynamics._pack(model._links)
    assert 1 in kept[0] and 2 in kept[0] and 2 not in lumped[0]
    for packed in (lumped, kept):
        together = rnea(q, v, vdot, n, *packed, model._gravity)
        alone = np.vstack([rnea(q[k:k + 1], v[k:k + 1], vdot[k:k + 1], n, *packed,
                                model._gravity) for k in range(K)])
        np.testing.assert_array_equal(together, alone)


def test_declines_what_it_does_not_model():
    rng = np.random.default_rng(0)

    def free_body(plant, bodies):  # a floating body: quaternion positions
        plant.AddRigidBody("free", SpatialInertia.SolidSphereWithMass(1.0, 0.1))

    def ball_joint(plant, bodies):
        body = plant.AddRigidBody("ball", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
        plant.AddJoint(BallRpyJoint("ball_joint", bodies[-1].body_frame(), body.body_frame()))

    assert BatchedInverseDynamics.for_plant(_random_tree(rng, 3, extra=free_body)) is None
    assert BatchedInverseDynamics.for_plant(_random_tree(rng, 3, extra=ball_joint)) is None


def test_bundled_arms_use_it_and_the_verification_agrees_with_drake():
    from drake_topt import Robot
    from drake_topt.batched_dynamics import batched_model, drake_inverse_dynamics
    from drake_topt.path_dynamics import inverse_dynamics

    rng = np.random.default_rng(1)
    for name in ("m16ib", "puma560"):
        robot = Robot.bundled(name)
        assert batched_model(robot) is not None
        q, v, vdot = (rng.uniform(-1, 1, (200, robot.num_joints)) for _ in range(3))
        expected = (drake_inverse_dynamics(robot.plant, q, v, vdot)
                    + robot.coulomb * np.sign(v))
        np.testing.assert_allclose(inverse_dynamics(robot, q, v, vdot), expected, atol=1e-9)


def test_self_check_rejects_a_model_that_disagrees_with_drake():
    import dataclasses

    rng = np.random.default_rng(4)
    plant = _random_tree(rng, 4)
    model = BatchedInverseDynamics.for_plant(plant)
    assert model._agrees_with(plant, plant.CreateDefaultContext(), 4, 0)
    model._links[-1] = dataclasses.replace(model._links[-1], mass=model._links[-1].mass * 1.001)
    assert not model._agrees_with(plant, plant.CreateDefaultContext(), 4, 0)


@pytest.mark.parametrize("seed", range(3))
def test_frame_kinematics_match_drake_on_random_trees(seed):
    # Position and specific force of a frame at a random offset on every body.
    rng = np.random.default_rng(10 + seed)
    plant = _random_tree(rng, int(rng.integers(2, 7)))
    model = BatchedInverseDynamics.for_plant(plant)
    n = plant.num_velocities()
    q = rng.uniform(-3, 3, (20, n))
    v, vdot = rng.uniform(-4, 4, (20, n)), rng.uniform(-10, 10, (20, n))
    for body_index in [plant.GetBodyByName(f"b{i}").index() for i in range(plant.num_bodies() - 1)]:
        X_BT = _random_pose(rng)
        p, f = model.frame_kinematics(body_index, X_BT, q, v, vdot)
        ref = _offset_reference(plant, body_index, X_BT, q, v, vdot)
        np.testing.assert_allclose(p, ref[0], atol=1e-9)
        np.testing.assert_allclose(f, ref[1], atol=1e-8 * max(1.0, np.abs(ref[1]).max()))


def _offset_reference(plant, body_index, X_BT, q, v, vdot):
    """Drake's position and specific force of frame T (X_BT on the body), from those of the
    body frame: p_WT = p_WB + R_WB p_BT, and a_WT from a rigid-body shift of the body origin's."""
    from pydrake.multibody.tree import JacobianWrtVariable

    context = plant.CreateDefaultContext()
    frame_B = plant.get_body(body_index).body_frame()
    world = plant.world_frame()
    g = plant.gravity_field().gravity_vector()
    p_BT = X_BT.translation()
    positions, forces = [], []
    for k in range(q.shape[0]):
        plant.SetPositions(context, q[k])
        plant.SetVelocities(context, v[k])
        X_WB = plant.CalcRelativeTransform(context, world, frame_B)
        J = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, frame_B,
                                                    p_BT, world, world)
        bias = plant.CalcBiasTranslationalAcceleration(context, JacobianWrtVariable.kV, frame_B,
                                                       p_BT, world, world).reshape(3)
        R_WT = X_WB.rotation().matrix() @ X_BT.rotation().matrix()
        positions.append(X_WB.multiply(p_BT))
        forces.append(R_WT.T @ (J @ vdot[k] + bias - g))
    return np.array(positions), np.array(forces)
