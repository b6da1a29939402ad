"""The coefficients of (2) from the batched Newton-Euler pass (BatchedInverseDynamics.path_terms)
against Drake's CalcMassMatrix, CalcBiasTerm and CalcGravityGeneralizedForces at random states:
both bundled arms, fixture arms (rotor inertia and gear ratios from drake: tags, MJCF armature)
and published arms of example-robot-data (locked fingers as welds, a branched tree, rotor inertia
overrides); and compute_path_dynamics on a path, batched and through Drake's fallback."""

import sys
from pathlib import Path

import numpy as np
import pytest

from drake_topt import Robot
from drake_topt.batched_dynamics import batched_model
from drake_topt.path_dynamics import compute_path_dynamics

sys.path.insert(0, str(Path(__file__).resolve().parent))
from independent import arm_catalog  # noqa: E402

#: Largest error relative to the scale of the term at the sample (its largest joint entry).
TOLERANCE = 1e-10

#: Arms of tests/independent.py's catalog checked here besides the bundled ones.
FIXTURE_ARMS = ("iiwa14_class", "mjcf_arm", "acme_arm")
PUBLISHED_ARMS = ("ur5+friction", "panda", "baxter_left")


def _drake_terms(plant, h, dh, ddh):
    """M h', M h'' + C(h, h') h' and g = -tau_g from Drake, one state at a time."""
    context = plant.CreateDefaultContext()
    out = [np.empty_like(h) for _ in range(3)]
    for k in range(h.shape[0]):
        plant.SetPositions(context, h[k])
        plant.SetVelocities(context, dh[k])
        M = plant.CalcMassMatrix(context)
        out[0][k] = M @ dh[k]
        out[1][k] = M @ ddh[k] + plant.CalcBiasTerm(context)
        out[2][k] = -plant.CalcGravityGeneralizedForces(context)
    return out


def _relative_error(value, reference):
    scale = np.max(np.abs(reference), axis=1, keepdims=True)
    assert np.all(scale > 0)
    return float(np.max(np.abs(value - reference) / scale))


def _check_against_drake(robot, seed, count=40):
    model = batched_model(robot)
    assert model is not None, f"{robot.name}: the batched model declined the plant"
    n = robot.num_joints
    rng = np.random.default_rng(seed)
    lo = np.maximum(robot.position_lower, -np.pi)
    hi = np.minimum(robot.position_upper, np.pi)
    h = rng.uniform(lo, hi, (count, n))
    dh, ddh = rng.uniform(-2.0, 2.0, (count, n)), rng.uniform(-6.0, 6.0, (count, n))
    terms = model.path_terms(h, dh, ddh)
    reference = _drake_terms(robot.plant, h, dh, ddh)
    for name, value, ref in zip(("M h'", "M h'' + C h'", "g"), terms, reference):
        assert value.shape == (count, n)
        error = _relative_error(value, ref)
        assert error <= TOLERANCE, f"{robot.name}, {name}: relative error {error:.2e}"
    # the reflected rotor inertia is in M, as Drake's CalcMassMatrix has it
    if np.any(robot.rotor_inertia > 0):
        rigid = model.path_terms(h, dh, ddh)[0] - model._reflected * dh
        assert _relative_error(rigid, reference[0]) > 10 * TOLERANCE


@pytest.mark.parametrize("name", ["m16ib", "puma560"])
def test_bundled_arms_match_drake(name):
    _check_against_drake(Robot.bundled(name), seed=3)


def _catalog(names):
    arms = {arm.name: arm for arm in arm_catalog()}
    return [arms.get(name) for name in names]


@pytest.mark.parametrize("name", FIXTURE_ARMS)
def test_fixture_arms_match_drake(name):
    (arm,) = _catalog([name])
    _check_against_drake(arm.robot(), seed=5)


@pytest.mark.parametrize("name", PUBLISHED_ARMS)
def test_published_arms_match_drake(name):
    (arm,) = _catalog([name])
    if arm is None:
        pytest.skip("example-robot-data is not installed")
    _check_against_drake(arm.robot(), seed=7)


def test_path_coefficients_batched_and_from_drake_agree(monkeypatch, m16ib, m16ib_path):
    """compute_path_dynamics on a path (friction on and off): the batched route (Drake's per-point
    fallback not called) equals the fallback (the batched model refused) to rounding."""
    from drake_topt import batched_dynamics, path_dynamics

    samples = m16ib_path.evaluate(np.linspace(0.0, 1.0, 301))
    fields = ("a1", "a2", "a3", "a4", "gravity")

    def refuse(*args):
        raise AssertionError("Drake's per-point route used for a plant the batched model covers")

    with monkeypatch.context() as m:
        m.setattr(path_dynamics, "_drake_rigid_terms", refuse)
        batched = {f: compute_path_dynamics(m16ib, samples, friction=f) for f in (True, False)}
    with monkeypatch.context() as m:
        m.setattr(batched_dynamics, "batched_model", lambda robot: None)
        drake = {f: compute_path_dynamics(m16ib, samples, friction=f) for f in (True, False)}
    for friction in (True, False):
        for field in fields:
            value, ref = getattr(batched[friction], field), getattr(drake[friction], field)
            scale = np.maximum(np.max(np.abs(ref), axis=1, keepdims=True), 1e-300)
            error = float(np.max(np.abs(value - ref) / scale))
            assert error <= TOLERANCE, f"{field}, friction={friction}: {error:.2e}"
    with_friction, rigid = batched[True], batched[False]
    np.testing.assert_array_equal(with_friction.a3, samples.dh * m16ib.viscous)
    np.testing.assert_array_equal(with_friction.a4, with_friction.gravity
                                  + m16ib.coulomb * np.sign(samples.dh))
    np.testing.assert_array_equal(rigid.a3, 0.0)
    np.testing.assert_array_equal(rigid.a4, rigid.gravity)


def test_empty_and_single_point_calls(m16ib, m16ib_path):
    model = batched_model(m16ib)
    n = m16ib.num_joints
    for a in model.path_terms(np.zeros((0, n)), np.zeros((0, n)), np.zeros((0, n))):
        assert a.shape == (0, n)
    one = m16ib_path.evaluate(np.array([0.37]))
    terms = model.path_terms(one.h, one.dh, one.ddh)
    reference = _drake_terms(m16ib.plant, one.h, one.dh, one.ddh)
    for value, ref in zip(terms, reference):
        assert _relative_error(value, ref) <= TOLERANCE
