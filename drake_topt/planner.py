"""``plan``: robot and path -> path dynamics -> transcription -> solve -> result -> verification.

:func:`plan` reads as its pipeline: :func:`_validate` the public boundary into a
:class:`~drake_topt.stages.Problem`, compute the path data
(:func:`drake_topt.path_data.path_data`: coefficients of (2) at the grid points and segment
midpoints), run one :func:`drake_topt.stages.attempt` on it (transcribe the SOCP, solve it through
the attempt chain, the time law, the trajectories and their dense verification against the
complete model (1)), and when the check fails, the repair loop
(:func:`drake_topt.repair.repair_attempt`) runs further attempts; :func:`plan` returns only a
verified plan or raises ``PlanVerificationError``.

The modules form a one-way house: this one imports :mod:`drake_topt.repair`, which imports
:mod:`drake_topt.stages` and :mod:`drake_topt.path_data`; the repair's one call back into the
whole pipeline (the boundary-speed search) is the callable :func:`_replan` handed to it.
"""

from __future__ import annotations

import numbers
import time

import numpy as np

from drake_topt import stages
from drake_topt._deprecation import torque_midpoints_as_midpoint_rows
from drake_topt.constraints import ConstraintFamily, families_from_keywords
from drake_topt.constraints.keywords import LIMIT_KEYWORDS, family_keywords
from drake_topt.options import PlanOptions
from drake_topt.path import JointPath
from drake_topt.path_data import free_ends, initial_grid, path_data
from drake_topt.repair import RepairRecord, repair_attempt, verification_error
from drake_topt.result import PlanResult
from drake_topt.robot import Robot
from drake_topt.stages import Problem
from drake_topt.transcription import Grid
from drake_topt import validation
from drake_topt.constraints.torque import TorqueLimits
from drake_topt.transcription.objective import DURATION_OBJECTIVES
from drake_topt.validation import nonnegative

__all__ = ["plan", "PAPER_SMOOTH"]


def _paper_smooth() -> dict:
    from drake_topt.robot._data import bundled_robot_data

    return bundled_robot_data("m16ib").smooth.plan_keywords()


def __getattr__(name):
    """``PAPER_SMOOTH``: Section V of the paper for the bundled FANUC M-16iB (from
    ``models/m16ib/planning.yaml``): acceleration limits (rad/s^2) with the linear ramp
    (s_lo, s_hi) = (0.02, 0.98) and the total-jerk weight lambda = 0.02:
    ``plan(robot, path, **PAPER_SMOOTH)`` (six joints).

    Read on first access and kept (PEP 562), so that importing the package reads no files.
    """
    if name == "PAPER_SMOOTH":
        value = globals()["PAPER_SMOOTH"] = _paper_smooth()
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), "PAPER_SMOOTH"})


#: Which limit keywords build which family (a family in ``constraints=`` of the same name replaces
#: the keyword's family when these keywords are left at their defaults).
#: (Derived from the registry, :data:`drake_topt.constraints.keywords.KEYWORD_FAMILIES`.)
_FAMILY_KEYWORDS = family_keywords()


def plan(robot: Robot, path, *, s_dot_start: float = 0.0, s_dot_end: float = 0.0,
         duration: float | None = None, options: PlanOptions | None = None, constraints=(),
         torque_lower=None, torque_upper=None, velocity_limits="model", acceleration_limits=None,
         acceleration_ramp=None, jerk_weight: float = 0.0, cartesian_speed_limit=None,
         cartesian_frame=None, motor_torque_limits=None, torque_rate_limits=None, jerk_limits=None,
         num_points: int | None = None, solver: str | None = None, objective: str | None = None,
         alpha: float | None = None, friction: bool | None = None,
         midpoint_rows: bool | None = None, inner_rows: int | str | None = None,
         row_margin: float | str | None = None,
         s_ddot_regularization: float | None = None,
         fallback: bool | None = None, verify_samples: int | None = None,
         verify_tolerance: float | None = None, control_period: float | None = None,
         max_rounds: int | None = None,
         repair: bool | None = None, row_screening: bool | str | None = None,
         torque_midpoints: bool | None = None) -> PlanResult:
    """Plan the time-optimal motion of ``robot`` along ``path`` under the complete model (1).

    Args:
        robot: the :class:`~drake_topt.robot.Robot`.
        path: a :class:`~drake_topt.path.JointPath` (or any pydrake ``Trajectory`` of h(s)).
        s_dot_start, s_dot_end: boundary path speeds s'(0), s'(1) >= 0, 1/s (rest: 0).
        duration: None (default): the time-optimal plan. T (s): the motion takes exactly T
            (``result.traversal_time == T``), holds every limit (verified and repaired as every
            plan), and minimizes ``objective``, which must then be ``"jerk"`` (the total jerk
            (14)-(15), each joint's acceleration change normalized by its acceleration limit
            when the plan has them, else in rad/s^2) or ``"torque_reserve"`` (the largest
            fraction alpha of the torque limits used anywhere, every torque row written as
            alpha tau_lower <= tau <= alpha tau_upper: ``result.torque_reserve`` = 1 - alpha,
            the torque left for feedback). A T below the time-optimal traversal time raises
            ``InfeasiblePathError`` naming that time (``.minimum_duration``).
        options: :class:`~drake_topt.options.PlanOptions`; the option keywords below override
            its fields (``None``: not given).
        constraints: further constraint families
            (:class:`~drake_topt.constraints.base.ConstraintFamily`, user-written ones included).
            A family named like a keyword's family (``"torque"``, ``"velocity"``, ...) replaces
            it when those keywords are left at their defaults.

    Limit keywords (each builds its family; see :mod:`drake_topt.constraints`):
        torque_lower, torque_upper: link-side torque limits, (n,), N m; default the robot's.
        velocity_limits: joint speed limits: ``"model"`` (the URDF's, default), None (off), an
            (n,) array of rad/s (symmetric) or a pair (lower, upper).
        acceleration_limits: qdd_max, (n,), rad/s^2, eq. (13); None: none.
        acceleration_ramp: the ramp shape of the acceleration limits: a
            :class:`~drake_topt.constraints.ramps.LinearRamp` (the paper's; also given as the pair
            ``(s_lo, s_hi)``), a :class:`~drake_topt.constraints.ramps.PowerRamp` (its traversal
            time converges as N grows), or None (flat).
        jerk_weight: lambda >= 0 of the total-jerk penalty (14)-(15) (needs acceleration_limits).
        cartesian_speed_limit: m/s limit on the speed of ``cartesian_frame`` (default
            ``robot.tool_frame``); None: off.
        motor_torque_limits: motor-side torque limits |tau_i| / r_i <= u_max_i, (n,), N m motor
            side; None: off.
        torque_rate_limits: |d tau_i / dt| <= r_i, (n,) or one number, N m/s, link side; None: off.
        jerk_limits: |q'''_i| <= j_i the whole motion long, (n,) or one number, rad/s^3; None: off
            (solved in convex rounds; a rest end is joined with q'' = 0).

    Option keywords (fields of :class:`~drake_topt.options.PlanOptions`): ``num_points``,
    ``solver``, ``objective`` (``"segment"``, the default, or its synonym ``"time"``: the
    time-optimal plan; ``"paper"``: the same with the paper's (9); with ``duration``: ``"jerk"``
    or ``"torque_reserve"``), ``alpha``, ``friction``, ``midpoint_rows``, ``inner_rows`` (the
    limits also at s_j + (k / m) ds_j inside each segment: m = 2, 4, 8, ... or "auto", finer on
    coarse grids), ``row_margin`` (the fraction by which the torque rows narrow their bands,
    so that the torque between the rows stays inside the limits: a number or "auto", 2e-3 at
    N = 100 falling like 1 / N^2; the verification checks the limits themselves),
    ``s_ddot_regularization``, ``fallback``, ``verify_samples``, ``verify_tolerance``,
    ``control_period`` (s: the dense verification samples at least this densely, the rate at
    which a controller receives the motion; default 1e-3), ``max_rounds``, ``repair``,
    ``row_screening``. ``torque_midpoints`` is the deprecated name
    of ``midpoint_rows`` (it warns; giving both is a ``ValueError``).

    The guarantee (``repair=True``, the default): the result is returned only when its dense
    verification against the complete model (1) passes for every family at ``verify_tolerance``.
    A first solve that fails it is repaired (:mod:`drake_topt.repair`: convex-concave rounds where
    the relaxation c^2 <= b is not tight, local grid refinement where limits are exceeded between
    grid points, local tightening where refinement stops helping); ``result.repair`` records what
    was done. ``repair=False`` is the single solve of the paper's scheme, returned with a
    ``PlanVerificationWarning`` when it fails the check (for studies of the scheme itself).

    Returns:
        a :class:`~drake_topt.result.PlanResult`.

    Raises:
        ValueError: bad input (named in the message).
        InfeasiblePathError: no motion satisfies the limits (with s, joint and family when found;
            where a boundary speed is the cause, ``.boundary`` and the largest feasible speed
            found, ``.feasible_speed``).
        PlanVerificationError: the repaired plan still breaks a limit (family, joint, s and
            excess in the message; the best plan in ``.result``).
        SolverFailedError: the solver(s) failed, with their status.
    """
    t_start = time.perf_counter()
    # The limit keywords, as the registry lists them (tests/constraints/test_registry.py checks that this
    # signature has every one, with the registry's default).
    arguments = locals()
    limits = {name: arguments[name] for name in LIMIT_KEYWORDS}
    if options is not None and not isinstance(options, PlanOptions):
        raise ValueError(f"options must be a PlanOptions (e.g. PlanOptions(**{{...}})), got "
                         f"{type(options).__name__}")
    if torque_midpoints is not None:
        midpoint_rows = torque_midpoints_as_midpoint_rows(torque_midpoints, midpoint_rows)
    opts = (options or PlanOptions()).replace(
        num_points=num_points, solver=solver, objective=objective, alpha=alpha, friction=friction,
        midpoint_rows=midpoint_rows, inner_rows=inner_rows, row_margin=row_margin,
        s_ddot_regularization=s_ddot_regularization, fallback=fallback, verify_samples=verify_samples, verify_tolerance=verify_tolerance,
        control_period=control_period, max_rounds=max_rounds, repair=repair,
        row_screening=row_screening)
    problem = _validate(robot, path, s_dot_start, s_dot_end, opts, limits, constraints,
                        duration)
    result = _plan(problem, t_start)
    if opts.repair and not result.verification.passed:
        raise verification_error(problem, result)
    return result


def _plan(problem: Problem, t_start: float) -> PlanResult:
    """The first solve and, with ``options.repair``, the repair rounds; never raises for a failed
    verification (the caller decides). The repair's boundary-speed search runs this again on its
    probes (handed to :func:`~drake_topt.repair.repair_attempt` as ``replan``)."""
    opts = problem.options
    # (A ramp already makes the motion leave rest slowly, s'' ~ s: no grading then.)
    grading = (0 if any(f.ramp is not None for f in problem.families)
               else max([f.rest_grading for f in problem.families], default=0))
    data = path_data(problem, Grid(initial_grid(
        opts.num_points, problem.path, rest_grading=grading,
        rest_start=problem.s_dot_start == 0.0, rest_end=problem.s_dot_end == 0.0)))
    timings = {"coefficients": time.perf_counter() - t_start, "build": 0.0, "solve": 0.0,
               "result": 0.0, "verification": 0.0}
    attempt = stages.attempt(problem, data, timings)
    record = RepairRecord(enabled=opts.repair, first_passed=attempt.verification.passed,
                          initial_gap=attempt.verification.relaxation_gap)
    record.log("first", data.grid.num_points, attempt.solution.traversal_time,
               attempt.verification)
    if opts.repair and not attempt.verification.passed:
        t_repair = time.perf_counter()
        attempt = repair_attempt(problem, attempt, record, timings, replan=_replan)
        timings["repair"] = time.perf_counter() - t_repair
    record.passed = attempt.verification.passed
    record.final_gap = attempt.verification.relaxation_gap
    record.points_added = attempt.data.grid.num_points - opts.num_points
    timings["plan"] = timings["coefficients"] + timings["build"] + timings["solve"]
    timings["total"] = time.perf_counter() - t_start
    solution, parts = attempt.solution, attempt.parts
    reserve = stages.torque_reserve(problem.families, attempt.motion)
    return PlanResult(
        robot_name=problem.robot.name, joint_names=problem.robot.joint_names, s=solution.s,
        a=solution.a, b=solution.b, c=solution.c, t=solution.t, tau=parts["tau"],
        qd=parts["qd"], qdd=parts["qdd"], traversal_time=solution.traversal_time,
        trajectory=parts["trajectory"],
        time_scaling=solution.time_scaling, objective_time=solution.objective_time,
        verification=attempt.verification, solver=attempt.stats, timings=timings,
        options=_options_record(problem, attempt.data), paper_time=solution.paper_time,
        constraints=problem.families, attempts=tuple(attempt.tried), rounds=attempt.rounds,
        repair=record, robot=problem.robot, path=problem.path, torque_reserve=reserve,
        objective_value=stages.objective_value(problem, parts, solution, reserve))


def _replan(problem: Problem) -> PlanResult:
    """The whole pipeline on ``problem`` (a probe of the repair's boundary-speed search)."""
    return _plan(problem, time.perf_counter())


def _options_record(problem: Problem, data) -> dict:
    """The options record of the result (``PlanResult.options``)."""
    stationary, _, _ = free_ends(problem, data)
    return {**problem.options.as_dict(), "s_dot_start": problem.s_dot_start,
            "s_dot_end": problem.s_dot_end, "duration": problem.duration,
            "minimum_duration": problem.calibration.get("minimum"),
            "stationary_points": int(stationary.sum()),
            # the torque rows' narrowing on the returned plan's grid (PlanOptions.row_margin)
            "row_margin_applied": float(data.row_margin),
            "massless_robot": bool(getattr(problem.robot, "massless", False)),
            "constraints": {f.name: {"family": type(f).__name__, **f.describe()}
                            for f in problem.families}}


def _validate(robot, path, s_dot_start, s_dot_end, options, limits, constraints,
              duration=None) -> Problem:
    """Check the public arguments and build the families; returns the
    :class:`~drake_topt.stages.Problem`."""
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a drake_topt.Robot, got {type(robot).__name__}")
    if not isinstance(path, JointPath):
        path = JointPath(path)
    if path.num_joints != robot.num_joints:
        raise ValueError(f"the path has dimension {path.num_joints} but robot {robot.name!r} has "
                         f"{robot.num_joints} joints")
    s_dot_start = nonnegative(s_dot_start, "s_dot_start (path speed ds/dt, 1/s)")
    s_dot_end = nonnegative(s_dot_end, "s_dot_end (path speed ds/dt, 1/s)")
    families = families_from_keywords(robot, **limits)
    extra = list(constraints or ())
    for fam in extra:
        if not isinstance(fam, ConstraintFamily):
            raise ValueError("constraints must be ConstraintFamily objects (see "
                             f"drake_topt.constraints), got {type(fam).__name__}")
    for fam in extra:
        same = [f for f in families if f.name == fam.name]
        if not same:
            continue
        keywords = _FAMILY_KEYWORDS.get(fam.name, ())
        given = [k for k in keywords if not _is_default(limits[k], LIMIT_KEYWORDS[k])]
        if given:
            raise ValueError(f"two {fam.name!r} families: the keyword(s) {given} and a "
                             f"{type(fam).__name__} in constraints; give one of them")
        families = [f for f in families if f.name != fam.name]
    families += extra
    names = [f.name for f in families]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"constraint family names must be unique within a plan; repeated: {dup}")
    breaks = path.curvature_breaks()
    rate = [f.name for f in families if f.needs_c2_path]
    if breaks.size and rate:
        raise ValueError(f"torque_rate_limits need a C2 path: the torque jumps where h'' jumps, "
                         f"at s = {breaks[0]:.6g} (of {breaks.size} such breaks), whatever the "
                         "time law")
    for fam in families:
        names = getattr(fam, "joint_names", None)
        # The library's families carry one value per joint; a user's family may name a subset.
        ours = fam.builtin_per_joint
        if names is not None and (tuple(names) != tuple(robot.joint_names) if ours
                                  else not set(names) <= set(robot.joint_names)):
            raise ValueError(f"constraint family {fam.name!r} was built for the joints "
                             f"{list(names)}, not this robot's {list(robot.joint_names)}")
        fam.reset()
    duration = _check_duration(duration, options, families, limits)
    return Problem(robot, path, tuple(families), options, s_dot_start, s_dot_end,
                   duration=duration)


def _check_duration(duration, options, families, limits):
    """``duration`` (s) as a float, or None, checked against the objective (a duration needs
    ``"jerk"`` or ``"torque_reserve"``, and those need a duration) and the limits."""
    kind = options.objective
    if duration is None:
        if kind in DURATION_OBJECTIVES:
            raise ValueError(f"objective={kind!r} needs duration= (the motion's time, s): it is "
                             "minimized over the motions of that duration; without one the plan "
                             "is time-optimal (objective='time')")
        return None
    duration = validation.duration(duration, "duration")
    if kind not in DURATION_OBJECTIVES:
        raise ValueError(f"duration= needs objective='jerk' or 'torque_reserve' (what the motion "
                         f"of that duration minimizes), got objective={kind!r} (the time-optimal "
                         "plan, whose duration is its result)")
    if not _is_default(limits["jerk_weight"], LIMIT_KEYWORDS["jerk_weight"]) \
            or any(f.adds_jerk_cost for f in families):
        raise ValueError("jerk_weight penalizes jerk in the time-optimal objective; with "
                         "duration= the objective is objective='jerk' or 'torque_reserve' alone "
                         "(leave jerk_weight at 0)")
    if kind == "torque_reserve":
        torque = [f for f in families if isinstance(f, TorqueLimits)]
        if not torque:
            raise ValueError("objective='torque_reserve' needs torque limits (the plan has no "
                             "torque family: a massless robot, or none in constraints=)")
        for fam in torque:
            if np.any(fam.lower >= 0.0) or np.any(fam.upper <= 0.0):
                raise ValueError(f"objective='torque_reserve' scales the {fam.name!r} band "
                                 "toward zero torque, so every joint's band must hold 0 "
                                 f"(lower < 0 < upper), got lower {fam.lower.tolist()}, upper "
                                 f"{fam.upper.tolist()}")
    return duration


def _is_default(value, default) -> bool:
    if default is None:
        return value is None
    if isinstance(default, str):
        return isinstance(value, str) and value == default
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and value == default
