"""Plans for a given cycle time: ``plan(..., duration=T, objective="jerk" | "torque_reserve")``.

The motion takes exactly T (``traversal_time == T`` to 1e-9 relative) for T from the time-optimal
time to twice it, on the bundled m16ib's default path and on a random PUMA 560 spline; every plan
passes its dense verification and its 1 kHz stream check; the torque reserve grows with T and is
that of the time-optimal plan at its time; the jerk objective's total jerk falls with T; the
torque is checked once more by Drake's ``CalcInverseDynamics`` at 1 kHz; bad input is refused.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_topt import CartesianPath, InfeasiblePathError, PlanOptions, Robot, plan
from drake_topt.problem_file import PlanProblem

sys.path.insert(0, str(Path(__file__).resolve().parent))
from independent import drake_torque, spline_problem  # noqa: E402

N = 300
#: Durations in units of the time-optimal traversal time.
FACTORS = (1.0 + 1e-6, 1.25, 1.5, 2.0)
OBJECTIVES = ("torque_reserve", "jerk")


@pytest.fixture(scope="module")
def cases():
    """name -> (robot, path, time-optimal plan, {(objective, factor): plan})."""
    m16ib = Robot.bundled("m16ib")
    cartesian, q_seed = CartesianPath.default_for("m16ib")
    m16ib_path, _ = cartesian.to_joint_path(m16ib, q_seed=q_seed)
    puma = Robot.bundled("puma560")
    puma_path, _, _ = spline_problem(puma, 0, min_points=N, max_points=N)
    out = {}
    for name, robot, path in (("m16ib", m16ib, m16ib_path), ("puma560", puma, puma_path)):
        fastest = plan(robot, path, num_points=N)
        plans = {(obj, f): plan(robot, path, num_points=N, duration=f * fastest.traversal_time,
                                objective=obj)
                 for obj in OBJECTIVES for f in FACTORS}
        out[name] = (robot, path, fastest, plans)
    return out


def _each(cases):
    for name, (robot, path, fastest, plans) in cases.items():
        for (obj, f), result in plans.items():
            yield name, robot, fastest, obj, f, result


def test_the_motion_takes_exactly_the_duration_and_holds_every_limit(cases):
    for name, robot, fastest, obj, f, r in _each(cases):
        T = f * fastest.traversal_time
        label = (name, obj, f)
        assert abs(r.traversal_time / T - 1.0) <= 1e-9, label
        assert abs(r.trajectory.end_time() - r.trajectory.start_time() - T) <= 1e-9 * T, label
        assert abs(r.t[-1] - T) <= 1e-9 * T, label
        assert r.verification.passed, (label, r.verification)
        check = r.verify_stream(0.001)
        assert check.passed, (label, check)
        assert r.options["duration"] == T and r.options["objective"] == obj, label
        assert r.options["minimum_duration"] == pytest.approx(fastest.traversal_time, rel=1e-6)
        assert r.summary()["torque_reserve"] == r.torque_reserve


def test_the_torque_reserve_grows_with_the_duration(cases):
    for name, (robot, path, fastest, plans) in cases.items():
        reserve = [plans["torque_reserve", f].torque_reserve for f in FACTORS]
        assert np.all(np.diff(reserve) > 0), (name, reserve)
        # At the time-optimal time it is the time-optimal plan's: 0, up to what that plan
        # exceeds its limits by between the grid points (within the verification's tolerance).
        assert abs(reserve[0] - fastest.torque_reserve) <= 1e-4, (name, reserve[0])
        assert -fastest.options["verify_tolerance"] <= reserve[0] <= 1e-4, (name, reserve[0])
        assert reserve[-1] > 0.3, (name, reserve)
        for f in FACTORS:
            best = plans["torque_reserve", f]
            assert best.objective_value == pytest.approx(1.0 - best.torque_reserve, abs=1e-12)
            # the objective's own optimum: no other plan of that duration keeps more reserve
            assert best.torque_reserve >= plans["jerk", f].torque_reserve - 1e-3, (name, f)


def test_the_total_jerk_falls_with_the_duration(cases):
    for name, (robot, path, fastest, plans) in cases.items():
        program = [plans["jerk", f].objective_value for f in FACTORS]
        dense = [plans["jerk", f].verification.total_jerk for f in FACTORS]
        assert np.all(np.diff(program) <= 0), (name, program)
        assert np.all(np.diff(dense) <= 1e-6 * dense[0]), (name, dense)
        assert program[-1] < 0.5 * program[0], (name, program)
        for f in FACTORS[1:]:
            # the jerk objective's optimum is smoother than the reserve's plan of that duration
            assert plans["jerk", f].verification.total_jerk \
                <= plans["torque_reserve", f].verification.total_jerk * (1 + 1e-3), (name, f)


def _independent_load_fraction(robot, result, rate=1000.0):
    """max over the samples and joints of the fraction of the torque band the motion uses
    (tau / upper or tau / lower), the torque from Drake's CalcInverseDynamics with gravity and
    damping plus Coulomb friction Fc sgn(h'(s(t))), at ``rate`` (Hz) and on both sides of every
    Coulomb reversal between those samples (where the torque jumps by 2 Fc: 1 ms after it the
    ratio has moved by up to 6e-3 on the m16ib), located by bisection on the sign of h'."""
    T = result.traversal_time
    traj, scaling, dh_of = (result.trajectory, result.time_scaling,
                            result.path.trajectory.MakeDerivative(1))
    d1, d2 = traj.MakeDerivative(1), traj.MakeDerivative(2)
    lower, upper = np.asarray(robot.torque_lower), np.asarray(robot.torque_upper)
    coulomb = np.asarray(robot.coulomb)

    def dh(t):
        return np.asarray(dh_of.vector_values(np.asarray(scaling.vector_values(t)).ravel())).T

    def fraction(t, sign):
        q, v, a = (np.asarray(x.vector_values(t)).T for x in (traj, d1, d2))
        tau = drake_torque(robot, q, v, a) + coulomb * sign
        return float(np.max(np.maximum(tau / upper, tau / lower)))

    t = np.append(np.arange(0.0, T, 1.0 / rate), T)
    sign = np.sign(dh(t))
    worst = fraction(t, sign)
    for k, i in zip(*np.nonzero(sign[:-1] * sign[1:] < 0)):
        lo, hi = t[k], t[k + 1]
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if np.sign(dh([mid])[0, i]) == sign[k, i] else (lo, mid)
        for side, at in ((k, lo), (k + 1, hi)):
            s_at = np.sign(dh([at]))
            s_at[0, i] = sign[side, i]
            worst = max(worst, fraction(np.array([at]), s_at))
    return worst


def test_an_independent_torque_check_at_1_khz_agrees_with_the_reserve(cases):
    for name, robot, fastest, obj, f, r in _each(cases):
        fraction = _independent_load_fraction(robot, r)
        assert abs(fraction - (1.0 - r.torque_reserve)) <= 1e-3, (name, obj, f, fraction,
                                                                   r.torque_reserve)


def test_a_repair_keeps_the_duration(cases):
    robot = cases["puma560"][0]
    path, _, _ = spline_problem(robot, 1, min_points=N, max_points=N)
    T = 1.25 * plan(robot, path, num_points=N).traversal_time
    # a tolerance the first solve misses between grid points: the repair re-solves the program of
    # that duration (its bound and objective) and the result still takes exactly T
    r = plan(robot, path, num_points=N, duration=T, objective="jerk", verify_tolerance=1e-5,
             inner_rows=2)
    assert r.repair.rounds >= 1 and not r.repair.first_passed
    assert r.verification.passed and abs(r.traversal_time / T - 1.0) <= 1e-9


def test_nonzero_boundary_speeds_keep_their_values(cases):
    robot, path, _, _ = cases["m16ib"]
    fastest = plan(robot, path, num_points=N, s_dot_start=0.5, s_dot_end=1.0)
    for f in (1.0 + 1e-6, 1.5):
        T = f * fastest.traversal_time
        r = plan(robot, path, num_points=N, s_dot_start=0.5, s_dot_end=1.0, duration=T,
                 objective="torque_reserve")
        assert abs(r.traversal_time / T - 1.0) <= 1e-9 and r.verification.passed
        assert r.c[0] == 0.5 and r.c[-1] == 1.0


def test_a_problem_file_and_a_batch_task_pass_the_duration_through(cases):
    robot, path, fastest, plans = cases["m16ib"]
    T = 1.5 * fastest.traversal_time
    problem = PlanProblem(duration=T, options=PlanOptions(num_points=N, objective="jerk"))
    problem.validate()
    kw = problem.plan_keywords()
    assert kw["duration"] == T and kw["options"].objective == "jerk"
    r = plan(robot, path, **kw)
    assert r.traversal_time == pytest.approx(T, rel=1e-9)
    assert r.objective_value == pytest.approx(plans["jerk", 1.5].objective_value, rel=1e-6)
    distributed = pytest.importorskip("distributed")
    from drake_topt.batch import PlanTask, plan_many

    with distributed.Client(processes=False, n_workers=1, threads_per_worker=1,
                            dashboard_address=None) as client:
        (outcome,) = plan_many(robot, tasks=[PlanTask(path, {"duration": T,
                                                             "objective": "torque_reserve"})],
                               client=client, num_points=N)
    assert outcome.status == "ok", outcome
    assert outcome.result.traversal_time == pytest.approx(T, rel=1e-9)
    assert outcome.result.torque_reserve == pytest.approx(
        plans["torque_reserve", 1.5].torque_reserve, abs=1e-9)


def test_bad_durations_and_objectives_are_one_line_errors(cases):
    robot, path, fastest, _ = cases["m16ib"]
    for bad in (-1.0, 0.0, math.nan, math.inf, "1.0", True, [1.0]):
        with pytest.raises(ValueError, match=r"^duration must be finite and > 0 s") as e:
            plan(robot, path, num_points=20, duration=bad, objective="jerk")
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="unknown objective 'smooth'"):
        plan(robot, path, num_points=20, duration=1.0, objective="smooth")
    for objective in (None, "time", "segment", "paper"):
        with pytest.raises(ValueError, match=r"duration= needs objective='jerk' or "
                                             r"'torque_reserve'"):
            plan(robot, path, num_points=20, duration=1.0, objective=objective)
    for objective in OBJECTIVES:
        with pytest.raises(ValueError, match=rf"objective='{objective}' needs duration="):
            plan(robot, path, num_points=20, objective=objective)
    with pytest.raises(ValueError, match="jerk_weight"):
        plan(robot, path, num_points=20, duration=1.0, objective="jerk", jerk_weight=0.02,
             acceleration_limits=np.full(6, 50.0))
    with pytest.raises(ValueError, match="must hold 0"):
        plan(robot, path, num_points=20, duration=1.0, objective="torque_reserve",
             torque_lower=np.full(6, 1.0), torque_upper=np.full(6, 2000.0))
    T_min = fastest.traversal_time
    with pytest.raises(InfeasiblePathError, match=r"^duration=0\.5 s is below the time-optimal "
                                                  r"traversal time 0\.58\d+ s of this path and "
                                                  "limits$") as e:
        plan(robot, path, num_points=N, duration=0.5, objective="torque_reserve")
    assert e.value.minimum_duration == pytest.approx(T_min, rel=1e-9)
    assert e.value.constraint == "duration"
    with pytest.raises(InfeasiblePathError, match="below the time-optimal"):
        plan(robot, path, num_points=N, duration=T_min * (1 - 1e-6), objective="jerk")
    with pytest.raises(ValueError, match="duration must be finite and > 0 s"):
        PlanProblem(duration=-2.0).validate()
    # the time objective is the default, and "time" names it
    r = plan(robot, path, num_points=N, objective="time")
    assert r.traversal_time == fastest.traversal_time and r.options["duration"] is None
    assert r.objective_value == r.traversal_time


def test_the_command_line_plans_a_given_duration(tmp_path, capsys):
    import json

    from drake_topt.cli import build_parser, main

    problem = tmp_path / "problem.yaml"
    problem.write_text("robot: m16ib\nwaypoints:\n  - [-0.6, 0.1, -0.2, 0.3, -0.7, 0.2]\n"
                       "  - [0.2, 0.4, 0.0, 0.5, -0.9, 0.8]\n  - [0.9, 0.25, -0.1, -0.5, -0.5, 0.7]\n"
                       "duration: 1.1\noptions:\n  num_points: 150\n  objective: jerk\n")
    out = tmp_path / "out"
    assert main(["plan", str(problem), "--out", str(out), "--no-toppra"]) == 0
    data = json.loads((out / "result.json").read_text())
    assert data["traversal_time_s"] == pytest.approx(1.1, rel=1e-9)
    assert data["options"]["objective"] == "jerk" and data["problem"]["duration"] == 1.1
    # the flags override the file
    assert main(["plan", str(problem), "--out", str(out), "--no-toppra", "--duration", "1.3",
                 "--objective", "torque_reserve"]) == 0
    data = json.loads((out / "result.json").read_text())
    assert data["traversal_time_s"] == pytest.approx(1.3, rel=1e-9)
    assert 0.0 < data["torque_reserve"] == pytest.approx(1.0 - data["objective_value"])
    assert "torque reserve" in capsys.readouterr().err
    assert main(["plan", str(problem), "--out", str(out), "--no-toppra", "--duration", "0.1"]) == 2
    assert "duration=0.1 s is below the time-optimal traversal time" in capsys.readouterr().err
    args = build_parser().parse_args(["simulate", "--duration", "2", "--objective", "jerk"])
    assert (args.duration, args.objective) == (2.0, "jerk")
    with pytest.raises(SystemExit):
        build_parser().parse_args(["plan", "--objective", "smooth"])
