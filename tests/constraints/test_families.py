"""Constraint families as objects: the torque-rate family, a user-written family, the ramp shapes,
and how ``plan(constraints=...)`` combines families with the keyword vocabulary."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from drake_topt import JointPath, plan
from drake_topt.constraints import (ConstraintFamily, LinearRamp, PowerRamp, TorqueLimits,
                                    TorqueRateLimits, band_check)
from drake_topt.constraints.velocity import add_b_rows
from drake_topt.path_dynamics import inverse_dynamics

N = 300


@pytest.fixture(scope="module")
def robot(m16ib):
    return m16ib


@pytest.fixture(scope="module")
def path(m16ib_default_path):
    return m16ib_default_path


@pytest.fixture(scope="module")
def pure(robot, path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return plan(robot, path, num_points=N)


def _dense_torque_rate(robot, result, num=20000):
    """|d tau / dt| without the Coulomb term, from Drake's inverse dynamics on uniform samples of
    the returned trajectory (independent of the planner's coefficients and of its samples)."""
    data = result.sample(num=num)
    path_v = data["qd"]
    tau = inverse_dynamics(robot, data["q"], data["qd"], data["qdd"], friction=True,
                           coulomb_sign=np.sign(path_v))
    tau -= robot.coulomb * np.sign(path_v)
    return np.abs(np.diff(tau, axis=0)) / np.diff(data["t"])[:, None]


# ---------------------------------------------------------------------------- torque rate
def test_torque_rate_limit_holds_densely_and_binds(robot, path, pure):
    free_rate = _dense_torque_rate(robot, pure).max(axis=0)
    rate = 0.3 * free_rate  # well below what the unconstrained plan does on every joint
    r = plan(robot, path, num_points=N, torque_rate_limits=rate)
    check = r.verification.checks["torque_rate"]
    assert r.verification.passed, r.verification
    assert 0.99 < check.max_ratio <= 1.001, check
    assert r.rounds >= 2  # the optimistic round broke the limit; a conservative one holds it
    assert r.traversal_time > 1.002 * pure.traversal_time
    measured = _dense_torque_rate(robot, r).max(axis=0) / rate
    assert measured.max() <= 1.003, measured
    assert r.verification.max_torque_rate_ratio == check.max_ratio
    # The torque limits still hold, and the family is described in the options record.
    assert r.verification.max_torque_ratio <= 1.001
    assert r.options["constraints"]["torque_rate"]["rate_Nm_per_s"] == pytest.approx(rate.tolist())


def test_a_loose_torque_rate_limit_changes_nothing(robot, path, pure):
    rate = 10.0 * _dense_torque_rate(robot, pure).max()
    r = plan(robot, path, num_points=N, torque_rate_limits=rate)
    assert r.rounds == 1
    assert r.traversal_time == pytest.approx(pure.traversal_time, rel=2e-3)


def test_torque_rate_bad_input(robot, path):
    with pytest.raises(ValueError, match="torque_rate_limits"):
        plan(robot, path, num_points=20, torque_rate_limits=-1.0)
    with pytest.raises(ValueError, match="one entry per joint"):
        plan(robot, path, num_points=20, torque_rate_limits=[1.0, 2.0])
    with pytest.raises(ValueError, match="segment objective"):
        plan(robot, path, num_points=20, torque_rate_limits=1e4, objective="paper")


# ---------------------------------------------------------------------------- user family
class ZoneSpeedLimit(ConstraintFamily):
    """A user-written family: |q'_i| <= v inside a window of the path (a slow zone), rad/s."""

    name = "zone_speed"

    def __init__(self, robot, v, s_from, s_to):
        self.joint_names = robot.joint_names
        self.v, self.window = float(v), (float(s_from), float(s_to))

    def _weights(self, s, dh, ds):
        # Rows on every point of a segment that reaches into the window, so the samples between
        # the last grid point inside and the first outside are covered too.
        inside = (s >= self.window[0] - ds) & (s <= self.window[1] + ds)
        return np.where(inside[:, None], (dh / self.v) ** 2, 0.0)

    def add_to(self, tp, data):
        ds = float(data.grid.ds.max())
        add_b_rows(tp, self._weights(data.dyn.s, data.dyn.dh, ds),
                   self._weights(data.mid.s, data.mid.dh, ds))

    def measure(self, motion):
        inside = (motion.s >= self.window[0]) & (motion.s <= self.window[1])
        return band_check(self.name, motion.v[inside], -self.v, self.v, motion.s[inside],
                          motion.t[inside], self.joint_names)


def test_a_user_written_family_is_planned_and_verified(robot, path, pure):
    v = 0.4 * np.abs(pure.qd).max()
    zone = ZoneSpeedLimit(robot, v, 0.3, 0.6)
    r = plan(robot, path, num_points=N, constraints=[zone])
    check = r.verification.checks["zone_speed"]
    assert r.verification.passed
    assert 0.99 < check.max_ratio <= 1.001, check
    assert 0.3 <= check.s <= 0.6
    assert r.traversal_time > pure.traversal_time
    # Leaving rest, well before it must brake for the zone, the plan is the unconstrained one.
    outside = r.s < 0.05
    assert np.max(np.abs(r.c[outside] - pure.c[outside])) < 1e-2 * pure.c.max()


def test_families_replace_keyword_families_and_names_are_unique(robot, path, pure):
    scaled = TorqueLimits(robot, 0.8 * robot.torque_lower, 0.8 * robot.torque_upper)
    r = plan(robot, path, num_points=N, constraints=[scaled])
    assert r.traversal_time > pure.traversal_time
    np.testing.assert_allclose(r.verification.checks["torque"].limit,
                               0.8 * robot.torque_upper[robot.joint_names.index(
                                   r.verification.checks["torque"].joint)] *
                               np.sign(r.verification.checks["torque"].limit))
    with pytest.raises(ValueError, match="two 'torque' families"):
        plan(robot, path, num_points=N, torque_upper=robot.torque_upper, constraints=[scaled])
    with pytest.raises(ValueError, match="unique"):
        plan(robot, path, num_points=N, constraints=[ZoneSpeedLimit(robot, 1, 0, 1),
                                                     ZoneSpeedLimit(robot, 2, 0, 1)])
    with pytest.raises(ValueError, match="ConstraintFamily"):
        plan(robot, path, num_points=N, constraints=["torque"])


# ---------------------------------------------------------------------------- ramp shapes
def test_power_ramp_converges_where_the_linear_ramp_grows(robot, path):
    qdd = (60.0, 60.0, 60.0, 30.0, 30.0, 30.0)
    times = {}
    for name, ramp in (("linear", LinearRamp(0.02, 0.98)), ("power", PowerRamp(0.02, 0.98))):
        times[name] = [plan(robot, path, num_points=n, acceleration_limits=qdd,
                            acceleration_ramp=ramp).traversal_time for n in (300, 1200)]
    growth = {k: (v[1] - v[0]) / v[0] for k, v in times.items()}
    assert growth["linear"] > 0.08  # log(N s_lo) growth: about +10 % for 4x N
    assert abs(growth["power"]) < 0.005, times
    assert times["power"][1] < times["linear"][1]


def test_ramp_shapes_validate():
    with pytest.raises(ValueError, match="exponent"):
        PowerRamp(0.1, 0.9, 1.5)
    with pytest.raises(ValueError, match="0 < s_lo < s_hi < 1"):
        LinearRamp(0.5, 0.4)
    frac = PowerRamp(0.1, 0.9, 0.5).fraction(np.array([0.0, 0.025, 0.1, 0.5, 0.95, 1.0]))
    np.testing.assert_allclose(frac, [0.0, 0.5, 1.0, 1.0, np.sqrt(0.5), 0.0])


def test_a_stateful_family_is_reset_between_plans(robot):
    Q = np.array([[-0.6, 0.1, -0.2, 0.3, -0.7, 0.2], [0.3, 0.2, -0.3, 0.2, -0.6, 1.0]])
    path = JointPath.from_waypoints(Q)
    fam = TorqueRateLimits(robot, 2000.0)
    first = plan(robot, path, num_points=100, constraints=[fam])
    second = plan(robot, path, num_points=100, constraints=[fam])
    assert second.traversal_time == pytest.approx(first.traversal_time, rel=1e-9)
    assert second.rounds == first.rounds
