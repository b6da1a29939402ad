"""The independent yardstick (tests/independent.py): every returned plan holds every limit to 1e-3,
measured at 1 kHz and at 20,000 uniform samples with Pinocchio's inverse dynamics on its own parse
of the model file -- on both bundled arms, a fixture arm and published arm files
(example-robot-data). ``analysis/independent_suite.py`` runs the same check on many more cases.

The check is checked too: Pinocchio against the robot's Drake plant on random states for every
arm of the catalog, a model that forgets the rotor inertia or the damping is caught, and a plan
whose limit is scaled so that it is exceeded by 0.2 % fails the check.
"""

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

pytest.importorskip("pinocchio", reason="the test extra installs pin (Pinocchio)")

from independent import (TOLERANCE, arm_catalog, check_plan, check_samples,  # noqa: E402
                         cross_check, erd_robots_dir, limits_of, motor_problem, sample_times,
                         spline_problem)

from drake_topt import InfeasiblePathError, PlanVerificationError, plan  # noqa: E402
from random_problems import random_problem  # noqa: E402

CATALOG = {arm.name: arm for arm in arm_catalog()}
LOADABLE = [name for name, arm in CATALOG.items() if arm.skip is None]


@pytest.fixture(scope="module")
def loaded():
    cache = {}

    def get(name):
        arm = CATALOG.get(name)
        if arm is None:
            pytest.skip(f"{name}: not in the catalog (example-robot-data not installed?)")
        if arm.skip:
            pytest.skip(arm.skip)
        if name not in cache:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                robot = arm.robot()
            cache[name] = (robot, arm.model(robot))
        return cache[name]

    return get


# ------------------------------------------------------------------------ the model itself
def test_example_robot_data_is_found_offline():
    root = erd_robots_dir()
    assert root is not None, "pip install 'drake_topt[test]' (example-robot-data)"
    assert (root / "ur_description" / "urdf" / "ur5_robot.urdf").is_file()
    assert "ur5" in LOADABLE and "panda_fixed_fingers" in LOADABLE


@pytest.mark.parametrize("name", LOADABLE)
def test_pinocchio_torque_agrees_with_drake(loaded, name):
    """Rotor inertia (J_m r^2), damping, gravity and base: Pinocchio's rnea on its own parse of the
    file against the robot's Drake plant, and the friction read here against the robot's."""
    robot, model = loaded(name)
    xc = cross_check(robot, model, states=12, seed=7)
    assert xc["torque"] < 1e-9, xc
    assert xc["viscous"] == 0.0 and xc["coulomb"] == 0.0, xc
    assert xc["armature"] <= 1e-12 * max(1.0, np.max(model.armature)), xc
    assert xc["gear_ratio"] == 0.0, xc


def test_the_cross_check_catches_a_missing_rotor_inertia_or_damping(loaded):
    """The m16ib's reflected rotor inertia is 30 kg m^2 on joints 1-3: forgetting it, or the joint
    damping, is a gross mismatch (so the agreement above is not vacuous)."""
    robot, model = loaded("m16ib")
    saved = model.model.armature.copy()
    try:
        model.model.armature[:] = 0.0
        assert cross_check(robot, model)["torque"] > 1e-2
    finally:
        model.model.armature[:] = saved
    viscous = model.viscous.copy()
    try:
        model.viscous = np.zeros_like(viscous)
        assert cross_check(robot, model)["torque"] > 1e-3
    finally:
        model.viscous = viscous
    assert cross_check(robot, model)["torque"] < 1e-9


# ------------------------------------------------------------------------ the seeded subset
SUBSET = ([("m16ib", "random", s) for s in (1, 3, 4, 8)]
          + [("puma560", "random", s) for s in (1, 2, 5, 9)]
          + [("m16ib", "motor", 0), ("puma560", "motor", 1)]
          + [("iiwa14_class", "random", s) for s in (0, 1)]
          + [("ur5", "spline", s) for s in (0, 1)]
          + [("panda_fixed_fingers", "spline", s) for s in (0, 1)]
          + [("xarm7", "random", 0), ("xarm7", "spline", 1)])


def _problem(robot, generator, seed):
    if generator == "random":
        p = random_problem(robot, seed, max_points=800)
        return p.path, dict(p.keywords), p.describe()
    if generator == "motor":
        return motor_problem(robot, seed)
    return spline_problem(robot, seed)


def _plan(robot, path, keywords):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return plan(robot, path, **keywords)


@pytest.mark.parametrize("name,generator,seed", SUBSET)
def test_every_returned_plan_holds_every_limit(loaded, name, generator, seed):
    robot, model = loaded(name)
    path, keywords, what = _problem(robot, generator, seed)
    try:
        result = _plan(robot, path, keywords)
    except (InfeasiblePathError, PlanVerificationError):
        return  # not returned: nothing was promised (analysis/independent_suite.py counts them)
    check = check_plan(result, model)
    for key in ("1kHz", "uniform"):
        w = check[key]["worst"]
        assert w["ratio"] <= 1.0 + TOLERANCE, (
            f"{name} {what}: {w['ratio']:.6f} of the {w['family']} limit, joint {w['joint']}, "
            f"t = {w['t']} of {result.traversal_time:.4f} s ({key}); the library reported "
            f"{result.verification.worst.max_ratio:.6f} ({result.verification.worst.name})")
    assert check["1kHz"]["unchecked"] == [] and check["uniform"]["unchecked"] == []


# ------------------------------------------------------------------------ the check is sensitive
@pytest.fixture(scope="module")
def planned(loaded):
    cache = {}

    def get(name, generator, seed):
        if (name, generator, seed) not in cache:
            robot, model = loaded(name)
            path, keywords, _ = _problem(robot, generator, seed)
            cache[name, generator, seed] = (robot, model, _plan(robot, path, keywords))
        return cache[name, generator, seed]

    return get


@pytest.fixture(scope="module")
def binding_plan(planned):
    """A returned m16ib plan on which the torque limit binds (a torque-limited plan)."""
    return planned("m16ib", "random", 3)


# (plan, family): plans on which each family binds (ratio near 1).
SENSITIVITY = [(("m16ib", "random", 3), "torque"), (("m16ib", "random", 3), "velocity"),
               (("m16ib", "random", 3), "acceleration"), (("puma560", "motor", 0), "motor_torque"),
               (("m16ib", "random", 12), "cartesian_speed")]


@pytest.mark.parametrize("case,kind", SENSITIVITY)
def test_a_limit_exceeded_by_0p2_percent_is_caught(planned, case, kind):
    """Scale one family's limit so that the plan's own worst sample of that family is 0.2 % over
    it: the check must fail at both samplings; scaled to 0.05 % over, it must pass."""
    robot, model, result = planned(*case)
    bands, _ = limits_of(result)
    band = next(b for b in bands if b.kind == kind)
    assert band.ramp is None  # (a ramp's floor is absolute: the scaling below is exact)
    for key, t in sample_times(result).items():
        worst = check_samples(result, model, t, [band])["families"][band.name]["ratio"]
        assert worst > 0.99, (kind, key, worst)  # the family binds on this plan
        tight = band.scaled(worst / 1.002)
        got = check_samples(result, model, t, [tight])["families"][band.name]["ratio"]
        assert got == pytest.approx(1.002, rel=1e-9), (kind, key)
        assert got > 1.0 + TOLERANCE
        loose = band.scaled(worst / 1.0005)
        assert check_samples(result, model, t, [loose])["families"][band.name]["ratio"] \
            <= 1.0 + TOLERANCE
    # The whole check (every family, both samplings) fails with that one band 0.2 % too tight.
    worst = max(check_samples(result, model, t, [band])["families"][band.name]["ratio"]
                for t in sample_times(result).values())
    tight = [b.scaled(worst / 1.002) if b is band else b for b in bands]
    assert not check_plan(result, model, bands=tight)["passed"]


def test_the_torque_check_uses_the_full_model(binding_plan):
    """Leaving out the Coulomb friction or the rotor inertia moves the worst torque ratio of a
    plan whose torque binds by far more than the tolerance: both are really in the measure."""
    robot, model, result = binding_plan
    t = sample_times(result)["uniform"]
    bands, _ = limits_of(result)
    torque = [b for b in bands if b.kind == "torque"]
    full = check_samples(result, model, t, torque)["worst"]["ratio"]
    assert full > 0.99
    coulomb = model.coulomb.copy()
    try:
        model.coulomb = np.zeros_like(coulomb)
        assert abs(check_samples(result, model, t, torque)["worst"]["ratio"] - full) > 5e-3
    finally:
        model.coulomb = coulomb
    saved = model.model.armature.copy()
    try:
        model.model.armature[:] = 0.0
        assert abs(check_samples(result, model, t, torque)["worst"]["ratio"] - full) > 5e-3
    finally:
        model.model.armature[:] = saved


def test_static_friction_at_rest_and_samples_at_a_reversal(planned):
    """At the resting start (q' = 0 exactly) any static friction in [-Fc, Fc] is accepted: the
    ratio is max(|tau0 - centre| - Fc, 0) / half-width with tau0 the torque without Coulomb; a
    sample on a reversal of a joint's speed is left out of that joint's torque measure."""
    robot, model, result = planned("m16ib", "random", 1)
    bands, _ = limits_of(result)
    torque = next(b for b in bands if b.kind == "torque")
    at0 = check_samples(result, model, np.array([0.0, 1e-3]), [torque])
    assert at0["rest_samples"] == 1
    q = np.asarray(result.trajectory.value(0.0)).ravel()
    a = np.asarray(result.trajectory.MakeDerivative(2).value(0.0)).ravel()
    tau0 = model.rigid_torque(q, 0 * q, a)[0]
    c, h = 0.5 * (torque.upper + torque.lower), 0.5 * (torque.upper - torque.lower)
    expected = np.maximum(np.abs(tau0 - c) - model.coulomb, 0.0) / h
    moving = np.maximum(np.abs(tau0 + model.coulomb - c), np.abs(tau0 - model.coulomb - c)) / h
    only0 = check_samples(result, model, np.array([0.0]), [torque])["families"]["torque"]
    assert only0["ratio"] == pytest.approx(expected.max(), rel=1e-12)
    assert only0["ratio"] < moving.max()
    # A reversal of some joint's speed, located here on a fine grid, then sampled on both sides,
    # 0.5 ns from it and on it: only the two samples within 1e-9 s of it are left out.
    t = np.linspace(0.0, result.traversal_time, 4001)
    v = np.asarray(result.trajectory.MakeDerivative(1).vector_values(t)).T
    k, j = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)
    assert k.size, "this plan has a reversal of a joint's speed"
    from scipy.optimize import brentq

    d1 = result.trajectory.MakeDerivative(1)
    root = brentq(lambda x: float(d1.value(x)[j[0], 0]), t[k[0]], t[k[0] + 1], xtol=1e-14)
    around = check_samples(result, model, np.array([root - 1e-4, root - 5e-10, root, root + 1e-4]),
                           [torque])
    assert around["excluded"] == 2
    assert check_samples(result, model, t, [torque])["excluded"] == 0
