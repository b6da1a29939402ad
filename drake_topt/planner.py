"""``plan``: robot and path -> path dynamics -> transcription -> solve -> result -> verification."""

from __future__ import annotations

import math
import numbers
import time

import numpy as np

from drake_topt.errors import InfeasiblePathError, SolverFailedError
from drake_topt.path import JointPath
from drake_topt.path_dynamics import compute_path_dynamics
from drake_topt.result import PlanResult
from drake_topt.robot import Robot
from drake_topt.solve import CAREFUL, SOLVERS, solve_program
from drake_topt.time_law import time_scaling
from drake_topt.transcription import (Grid, PaperObjective, SegmentObjective, TorqueLimits,
                                      TranscriptionProgram)
from drake_topt.verification import sample_motion, verify

__all__ = ["plan", "OBJECTIVES"]

#: Objective discretizations by name.
OBJECTIVES = {"segment": SegmentObjective, "paper": PaperObjective}

#: Relative size of ||h'|| below which a grid point counts as stationary (h' = 0).
STATIONARY_TOLERANCE = 1e-8


def _check_speed(value, what):
    if not isinstance(value, numbers.Real) or not math.isfinite(value) or value < 0:
        raise ValueError(f"{what} must be a finite number >= 0 (a path speed ds/dt in 1/s), "
                         f"got {value!r}")
    return float(value)


def _check_limits(robot, lower, upper):
    lower = robot.torque_lower if lower is None else robot.check_joint_vector(lower, "torque_lower")
    upper = robot.torque_upper if upper is None else robot.check_joint_vector(upper, "torque_upper")
    bad = np.flatnonzero(~(lower < upper))
    if bad.size:
        i = bad[0]
        raise ValueError(f"torque_lower must be below torque_upper; joint {robot.joint_names[i]!r} "
                         f"has [{lower[i]}, {upper[i]}] N m")
    return lower, upper


def plan(robot: Robot, path, *, num_points: int = 1200, s_dot_start: float = 0.0,
         s_dot_end: float = 0.0, solver: str = "clarabel", objective: str = "segment",
         alpha: float = 0.01, friction: bool = True, torque_lower=None, torque_upper=None,
         torque_midpoints: bool = True, fallback: bool = True, verify_samples: int = 4,
         verify_tolerance: float = 1e-3) -> PlanResult:
    """Plan the time-optimal motion of ``robot`` along ``path`` under the complete model (1).

    Args:
        robot: the :class:`~drake_topt.robot.Robot`.
        path: a :class:`~drake_topt.path.JointPath` (or any pydrake ``Trajectory`` of h(s)).
        num_points: grid size N (uniform in s), >= 4.
        s_dot_start, s_dot_end: boundary path speeds s'(0), s'(1) >= 0, 1/s (rest: 0).
        solver: ``"clarabel"`` (default) or ``"scs"``.
        objective: ``"segment"`` (default; accurate at zero boundary speed) or ``"paper"`` (the
            paper's (9) with ``alpha`` and time recovery (11)).
        alpha: the paper's interior end-point offset (``objective="paper"`` only).
        friction: plan with viscous and Coulomb friction (the paper); False plans with the
            rigid-body model only (what Drake's Toppra does). Verification always uses (1).
        torque_lower, torque_upper: link-side torque limits, (n,), N m; default the robot's.
        torque_midpoints: also enforce the torque limits at segment midpoints.
        fallback: when Clarabel fails (not infeasible), retry with SCS before raising.
        verify_samples: dense verification samples per segment.
        verify_tolerance: relative excess over a limit that still counts as passed.

    Returns:
        a :class:`~drake_topt.result.PlanResult`.

    Raises:
        ValueError: bad input (named in the message).
        InfeasiblePathError: no motion satisfies the limits (with s, joint and family when found).
        SolverFailedError: the solver(s) failed, with their status.
    """
    t_start = time.perf_counter()
    # ------------------------------------------------------------ validate the public boundary
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a drake_topt.Robot, got {type(robot).__name__}")
    if not isinstance(path, JointPath):
        path = JointPath(path)
    if path.num_joints != robot.num_joints:
        raise ValueError(f"the path has dimension {path.num_joints} but robot {robot.name!r} has "
                         f"{robot.num_joints} joints")
    if isinstance(num_points, bool) or not isinstance(num_points, numbers.Integral) or num_points < 4:
        raise ValueError(f"num_points must be an integer >= 4, got {num_points!r}")
    s_dot_start = _check_speed(s_dot_start, "s_dot_start")
    s_dot_end = _check_speed(s_dot_end, "s_dot_end")
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; choose one of {sorted(SOLVERS)}")
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose one of {sorted(OBJECTIVES)}")
    if isinstance(verify_samples, bool) or not isinstance(verify_samples, numbers.Integral) \
            or verify_samples < 1:
        raise ValueError(f"verify_samples must be an integer >= 1, got {verify_samples!r}")
    lower, upper = _check_limits(robot, torque_lower, torque_upper)
    obj = PaperObjective(alpha) if objective == "paper" else SegmentObjective()

    # ------------------------------------------------------------ path dynamics
    grid = Grid(np.linspace(0.0, 1.0, int(num_points)))
    samples = path.evaluate(grid.s)
    dyn = compute_path_dynamics(robot, samples, friction=friction)
    t_coef = time.perf_counter()

    # ------------------------------------------------------------ transcription
    speed = np.max(np.abs(samples.dh), axis=1)
    stationary = speed <= STATIONARY_TOLERANCE * max(speed.max(), 1e-300)
    tp = TranscriptionProgram(grid, s_dot_start=s_dot_start, s_dot_end=s_dot_end,
                              stationary=stationary)
    torque = TorqueLimits(lower, upper, coulomb=robot.coulomb if friction else None,
                          midpoints=torque_midpoints)
    families = [torque]
    for fam in families:
        fam.add_to(tp, dyn)
    obj.add_to(tp)
    t_build = time.perf_counter()

    # ------------------------------------------------------------ solve
    result, stats, infeasible = solve_program(tp.prog, solver, num_cones=tp.num_cones)
    tried = [stats]
    if not result.is_success() and not infeasible and solver in CAREFUL:
        result, stats, infeasible = solve_program(tp.prog, solver, num_cones=tp.num_cones,
                                                  careful=True)
        tried.append(stats)
    if not result.is_success() and not infeasible and fallback and solver != "scs":
        result, stats, infeasible = solve_program(tp.prog, "scs", num_cones=tp.num_cones)
        stats = type(stats)(**{**stats.__dict__, "fallback_from": solver})
        tried.append(stats)
    t_solve = time.perf_counter()
    if infeasible:
        raise _locate_infeasibility(robot, dyn, lower, upper, s_dot_start, s_dot_end, stats)
    if not result.is_success():
        text = ", ".join(f"{st.solver}: {st.status} after {st.iterations} iterations" for st in tried)
        raise SolverFailedError(f"the solver failed ({text})", solver=stats.solver,
                                status=stats.status)

    # ------------------------------------------------------------ result
    a = result.GetSolution(tp.a)
    b = np.maximum(result.GetSolution(tp.b), 0.0)
    c = np.maximum(result.GetSolution(tp.c), 0.0)
    b[[0, -1]] = [s_dot_start**2, s_dot_end**2]
    c[[0, -1]] = [s_dot_start, s_dot_end]
    u0, u1 = path.parameter_interval
    t_grid, u_of_t = time_scaling(grid.s, a, b, u0=u0, length=u1 - u0)
    from pydrake.trajectories import PathParameterizedTrajectory, PiecewisePolynomial

    trajectory = PathParameterizedTrajectory(path.trajectory, u_of_t)
    tau = dyn.torque(a, b, c)
    torque_traj = PiecewisePolynomial.FirstOrderHold(t_grid, tau.T)
    motor = (PiecewisePolynomial.FirstOrderHold(t_grid, (tau / robot.gear_ratio).T)
             if robot.has_gears else None)
    objective_time = obj.time_estimate(tp, result.GetSolution)
    paper_time = (PaperObjective.time_recovery(grid.s, result.GetSolution(tp.variables(obj.block)))
                  if objective == "paper" else None)
    t_result = time.perf_counter()

    # ------------------------------------------------------------ verification
    motion = sample_motion(robot, trajectory, u_of_t, path, t_grid, per_segment=int(verify_samples))
    verification = verify(robot, motion, families=families, b=b, c=c, tau_plan=tau, t_grid=t_grid,
                          tolerance=verify_tolerance)
    t_end = time.perf_counter()

    timings = {
        "coefficients": t_coef - t_start,
        "build": t_build - t_coef,
        "solve": t_solve - t_build,
        "plan": t_solve - t_start,
        "result": t_result - t_solve,
        "verification": t_end - t_result,
        "total": t_end - t_start,
    }
    options = {
        "num_points": int(num_points), "s_dot_start": s_dot_start, "s_dot_end": s_dot_end,
        "solver": solver, "objective": objective, "alpha": alpha if objective == "paper" else None,
        "friction": friction, "torque_midpoints": torque_midpoints,
        "torque_lower": lower.tolist(), "torque_upper": upper.tolist(),
        "stationary_points": int(stationary.sum()),
    }
    return PlanResult(
        robot_name=robot.name, joint_names=robot.joint_names, s=grid.s, a=a, b=b, c=c, t=t_grid,
        tau=tau, qd=samples.dh * c[:, None], qdd=dyn.joint_acceleration(a, b),
        traversal_time=float(t_grid[-1]), trajectory=trajectory, torque=torque_traj,
        motor_torque=motor, time_scaling=u_of_t, objective_time=objective_time,
        verification=verification, solver=stats, timings=timings, options=options,
        paper_time=paper_time)


def _locate_infeasibility(robot, dyn, lower, upper, s_dot_start, s_dot_end, stats):
    """Find where the torque limits cannot be met: at the ends with the boundary speeds, and
    anywhere at rest (gravity and Coulomb friction alone). Returns the error to raise."""
    N = dyn.s.size
    b = np.zeros(N)
    c = np.zeros(N)
    b[[0, -1]] = [s_dot_start**2, s_dot_end**2]
    c[[0, -1]] = [s_dot_start, s_dot_end]
    rest = dyn.a2 * b[:, None] + dyn.a3 * c[:, None] + dyn.a4  # torque without the s'' term
    a1 = dyn.a1
    scale = np.maximum(np.abs(upper), np.abs(lower))
    tiny = np.abs(a1) <= 1e-12 * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        lo_a = np.where(a1 > 0, (lower - rest) / a1, (upper - rest) / a1)
        hi_a = np.where(a1 > 0, (upper - rest) / a1, (lower - rest) / a1)
    out_of_band = tiny & ((rest < lower) | (rest > upper))
    lo_a = np.where(tiny, -np.inf, lo_a)
    hi_a = np.where(tiny, np.inf, hi_a)
    L, U = lo_a.max(axis=1), hi_a.min(axis=1)
    bad_point = out_of_band.any(axis=1) | (L > U)
    if np.any(bad_point):
        k = int(np.flatnonzero(bad_point)[0])
        where = "start" if k == 0 else "end" if k == N - 1 else "rest"
        if out_of_band[k].any():
            i = int(np.flatnonzero(out_of_band[k])[0])
            need = rest[k, i]
            msg = (f"infeasible at s = {dyn.s[k]:.6g}, joint {robot.joint_names[i]!r}: the torque "
                   f"needed without path acceleration is {need:.4g} N m, outside "
                   f"[{lower[i]:.4g}, {upper[i]:.4g}] N m")
        else:
            i = int(np.argmax(lo_a[k]))
            i2 = int(np.argmin(hi_a[k]))
            msg = (f"infeasible at s = {dyn.s[k]:.6g}: no path acceleration satisfies the torque "
                   f"limits of joints {robot.joint_names[i]!r} (needs s'' >= {L[k]:.4g}) and "
                   f"{robot.joint_names[i2]!r} (needs s'' <= {U[k]:.4g})")
            need = rest[k, i]
        detail = {"start": " with the start speed s_dot_start", "end": " with the end speed s_dot_end",
                  "rest": " (gravity and Coulomb friction alone exceed the limit there)"}[where]
        return InfeasiblePathError(msg + detail + f"; solver status {stats.status}",
                                   s=float(dyn.s[k]), joint=robot.joint_names[i], constraint="torque")
    return InfeasiblePathError(
        f"the problem is infeasible ({stats.solver}: {stats.status}), although every grid point "
        "admits some motion at rest; the boundary speeds cannot be reached or left within the "
        "torque limits", constraint="torque")
