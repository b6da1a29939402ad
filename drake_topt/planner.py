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
from drake_topt.transcription import (AccelerationLimits, CartesianSpeedLimit, Grid, JerkPenalty,
                                      MotorTorqueLimits, PaperObjective, SegmentObjective,
                                      TorqueLimits, TranscriptionProgram, VelocityLimits,
                                      jerk_figures)
from drake_topt.verification import sample_motion, verify

__all__ = ["plan", "OBJECTIVES", "PAPER_SMOOTH"]

#: Objective discretizations by name.
OBJECTIVES = {"segment": SegmentObjective, "paper": PaperObjective}

#: Relative size of ||h'|| below which a grid point counts as stationary (h' = 0).
STATIONARY_TOLERANCE = 1e-8


#: Section V of the paper for the bundled FANUC M-16iB: acceleration limits (rad/s^2) with the ramp
#: (s_lo, s_hi) = (0.02, 0.98) and the total-jerk weight lambda = 0.02. ``plan(robot, path,
#: **PAPER_SMOOTH)``; the acceleration limits are the m16ib's (six joints).
PAPER_SMOOTH = {
    "acceleration_limits": (60.0, 60.0, 60.0, 30.0, 30.0, 30.0),
    "acceleration_ramp": (0.02, 0.98),
    "jerk_weight": 0.02,
}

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


def _positive_vector(robot, value, what):
    if isinstance(value, str):
        raise ValueError(f"{what} must be an array of one positive number per joint, got {value!r}")
    return robot.check_joint_vector(value, what, positive=True)


def _check_smooth(robot, acceleration_limits, acceleration_ramp, jerk_weight, velocity_limits,
                  cartesian_speed_limit, cartesian_frame, motor_torque_limits):
    """Validate the Section V and speed options; returns them normalized."""
    qdd = None if acceleration_limits is None else _positive_vector(robot, acceleration_limits,
                                                                    "acceleration_limits")
    ramp = None
    if acceleration_ramp is not None:
        try:
            s_lo, s_hi = (float(x) for x in acceleration_ramp)
        except (TypeError, ValueError):
            raise ValueError("acceleration_ramp must be a pair (s_lo, s_hi) with 0 < s_lo < s_hi < 1"
                             f", or None; got {acceleration_ramp!r}") from None
        if not (0.0 < s_lo < s_hi < 1.0):
            raise ValueError(f"acceleration_ramp (s_lo, s_hi) must satisfy 0 < s_lo < s_hi < 1, got "
                             f"({s_lo}, {s_hi})")
        if qdd is None:
            raise ValueError("acceleration_ramp shapes the acceleration limits: give "
                             "acceleration_limits too (e.g. drake_topt.planner.PAPER_SMOOTH)")
        ramp = (s_lo, s_hi)
    if isinstance(jerk_weight, bool) or not isinstance(jerk_weight, numbers.Real) \
            or not math.isfinite(jerk_weight) or jerk_weight < 0:
        raise ValueError(f"jerk_weight (lambda) must be a finite number >= 0, got {jerk_weight!r}")
    jerk_weight = float(jerk_weight)
    if jerk_weight > 0 and qdd is None:
        raise ValueError("jerk_weight > 0 needs acceleration_limits: the jerk penalty (14)-(15) "
                         "normalizes each joint's acceleration change by its limit qdd_max")
    if isinstance(velocity_limits, str):
        if velocity_limits != "model":
            raise ValueError(f"velocity_limits must be 'model', None or an array of one positive "
                             f"number per joint (rad/s), got {velocity_limits!r}")
        v_lo, v_hi = np.asarray(robot.velocity_lower, float), np.asarray(robot.velocity_upper, float)
        bad = np.flatnonzero(~((v_lo < 0) & (v_hi > 0)))
        if bad.size:
            i = bad[0]
            raise ValueError(f"the model's velocity limits of joint {robot.joint_names[i]!r} are "
                             f"[{v_lo[i]}, {v_hi[i]}] rad/s, which do not contain 0; pass "
                             "velocity_limits explicitly")
        vel = None if np.all(np.isinf(v_lo) & np.isinf(v_hi)) else (v_lo, v_hi)
    elif velocity_limits is None:
        vel = None
    else:
        v = _positive_vector(robot, velocity_limits, "velocity_limits")
        vel = (-v, v)
    cart = None
    if cartesian_speed_limit is not None:
        if isinstance(cartesian_speed_limit, bool) or not isinstance(cartesian_speed_limit,
                                                                      numbers.Real) \
                or not math.isfinite(cartesian_speed_limit) or cartesian_speed_limit <= 0:
            raise ValueError("cartesian_speed_limit must be a finite number > 0 (m/s) or None, got "
                             f"{cartesian_speed_limit!r}")
        frame = robot.tool_frame if cartesian_frame is None else cartesian_frame
        if not isinstance(frame, str) or not robot.plant.HasFrameNamed(frame):
            raise ValueError(f"cartesian_frame {frame!r} is not a frame of robot {robot.name!r}")
        cart = (frame, float(cartesian_speed_limit))
    elif cartesian_frame is not None:
        raise ValueError("cartesian_frame is given but cartesian_speed_limit is None")
    motor = None
    if isinstance(motor_torque_limits, str):
        raise ValueError("motor_torque_limits must be None or an array of one positive number per "
                         "joint (N m, motor side); the URDF's effort limits are link side, and "
                         "their motor-side image (robot.motor_torque_upper) is the torque band "
                         f"itself, got {motor_torque_limits!r}")
    if motor_torque_limits is not None:
        motor = _positive_vector(robot, motor_torque_limits, "motor_torque_limits")
    if motor is not None and np.any(robot.gear_ratio == 0):
        raise ValueError("motor_torque_limits need nonzero gear ratios")
    return qdd, ramp, jerk_weight, vel, cart, motor


def _check_boundary_speeds(robot, dyn, s_dot_start, s_dot_end, vel, cart, ramp):
    """Boundary speeds that the speed limits or the ramp's q'' = 0 at the ends cannot admit."""
    from drake_topt.transcription.velocity import frame_speed_factor

    for k, speed, what in ((0, s_dot_start, "s_dot_start"), (-1, s_dot_end, "s_dot_end")):
        if speed == 0.0:
            continue
        dh, ddh = dyn.dh[k], dyn.ddh[k]
        if vel is not None:
            qd = dh * speed
            over = np.flatnonzero((qd > vel[1]) | (qd < vel[0]))
            if over.size:
                i = over[0]
                raise InfeasiblePathError(
                    f"{what} = {speed:.6g} 1/s moves joint {robot.joint_names[i]!r} at "
                    f"{qd[i]:.4g} rad/s at s = {dyn.s[k]:.6g}, outside its velocity limits "
                    f"[{vel[0][i]:.4g}, {vel[1][i]:.4g}] rad/s", s=float(dyn.s[k]),
                    joint=robot.joint_names[i], constraint="velocity")
        if cart is not None:
            v = float(frame_speed_factor(robot, cart[0], dyn.h[k], dh)[0]) * speed
            if v > cart[1]:
                raise InfeasiblePathError(
                    f"{what} = {speed:.6g} 1/s moves frame {cart[0]!r} at {v:.4g} m/s at "
                    f"s = {dyn.s[k]:.6g}, above cartesian_speed_limit = {cart[1]:.4g} m/s",
                    s=float(dyn.s[k]), joint=cart[0], constraint="cartesian_speed")
        if ramp is not None:
            # q'' = h'' b + h' a = 0 for every joint with b = speed^2 > 0 fixes a only when h'' is
            # parallel to h' there.
            target = -ddh * speed**2
            a_ls = float(dh @ target / max(dh @ dh, 1e-300))
            residual = np.abs(dh * a_ls - target)
            if residual.max() > 1e-9 * max(np.abs(target).max(), 1e-300) + 1e-12:
                raise InfeasiblePathError(
                    f"acceleration_ramp makes the joint acceleration zero at s = {dyn.s[k]:.6g}, "
                    f"which with {what} = {speed:.6g} 1/s needs h''(s) parallel to h'(s) there "
                    "(not so on this path); plan that end from rest, or pass "
                    "acceleration_ramp=None", s=float(dyn.s[k]), constraint="acceleration")


def _check_position_limits(robot, samples) -> None:
    """The path must stay within the joint position limits (rad)."""
    low = samples.h < robot.position_lower
    high = samples.h > robot.position_upper
    if np.any(low | high):
        k, i = (int(x[0]) for x in np.nonzero(low | high))
        bound = robot.position_lower[i] if low[k, i] else robot.position_upper[i]
        raise ValueError(f"the path leaves the position limits of joint {robot.joint_names[i]!r} "
                         f"at s = {samples.s[k]:.6g}: q = {samples.h[k, i]:.6g} rad, limit "
                         f"{bound:.6g} rad")


def _midpoint_dynamics(robot, path, grid, dyn, mid, friction):
    """The coefficients of (2) at the segment midpoints.

    Where the path is smooth inside a segment, the linear interpolation of the grid values is
    accurate to O(ds^2); in a segment that contains a break of a piecewise-polynomial path (where
    the third derivative jumps, e.g. a knot of a joint spline) it is off by O(ds), and the torque
    between grid points would exceed the limits by as much. There the dynamics are evaluated
    exactly (for a path of unknown structure, everywhere).
    """
    import dataclasses

    from drake_topt.path import PathSamples

    breaks = path.breaks()
    if breaks is None:
        return compute_path_dynamics(robot, mid, friction=friction)
    seg = np.unique(np.clip(np.searchsorted(grid.s, breaks, side="right") - 1, 0, grid.s.size - 2))
    values = {name: 0.5 * (getattr(dyn, name)[:-1] + getattr(dyn, name)[1:])
              for name in ("a1", "a2", "a3", "a4", "gravity")}
    if seg.size:
        exact = compute_path_dynamics(robot, PathSamples(mid.s[seg], mid.h[seg], mid.dh[seg],
                                                         mid.ddh[seg]), friction=friction)
        for name in values:
            values[name][seg] = getattr(exact, name)
    if friction:  # the Coulomb sign at the midpoint itself, not the mean of its neighbours'
        values["a4"] = values["gravity"] + robot.coulomb * np.sign(mid.dh)
    return dataclasses.replace(dyn, s=mid.s, h=mid.h, dh=mid.dh, ddh=mid.ddh, **values)


def plan(robot: Robot, path, *, num_points: int = 1200, s_dot_start: float = 0.0,
         s_dot_end: float = 0.0, solver: str = "clarabel", objective: str = "segment",
         alpha: float = 0.01, friction: bool = True, torque_lower=None, torque_upper=None,
         torque_midpoints: bool = True, s_ddot_regularization: float = 1e-4,
         fallback: bool = True, verify_samples: int = 4,
         verify_tolerance: float = 1e-3, acceleration_limits=None, acceleration_ramp=None,
         jerk_weight: float = 0.0, velocity_limits="model", cartesian_speed_limit=None,
         cartesian_frame=None, motor_torque_limits=None) -> PlanResult:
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
        s_ddot_regularization: weight (s^5) of ``sum ds (a_{j+1} - a_j)^2`` added to the objective
            to remove the collocation's alternating s'' mode (see
            ``TranscriptionProgram.add_s_ddot_regularization``); 0 gives the paper's pure objective.
        acceleration_limits: joint acceleration limits qdd_max, (n,), rad/s^2, eq. (13); None: none.
            Enforced at grid points and segment midpoints on q'' = h'' b + h' a.
        acceleration_ramp: ``(s_lo, s_hi)``, 0 < s_lo < s_hi < 1: the limit rises linearly from 0
            at s = 0 to qdd_max at s_lo and falls back to 0 at s = 1 from s_hi (Section V), so the
            acceleration is exactly zero at both ends; None: the constant qdd_max.
        jerk_weight: lambda >= 0 of the total-jerk penalty (14)-(15) (needs acceleration_limits);
            0 is the pure time-optimal problem.
        velocity_limits: joint speed limits: ``"model"`` (the URDF's, default), None (off) or an
            (n,) array of rad/s (symmetric). Rows h'^2 b <= v^2 at grid points and midpoints.
        cartesian_speed_limit: m/s limit on the speed of ``cartesian_frame`` (default
            ``robot.tool_frame``), rows ||J_v h'||^2 b <= v^2; None: off.
        motor_torque_limits: motor-side torque limits |tau_i| / r_i <= u_max_i: an (n,) array of
            N m (motor side), or None (off).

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
    if not isinstance(verify_tolerance, numbers.Real) or not math.isfinite(verify_tolerance) \
            or verify_tolerance < 0:
        raise ValueError(f"verify_tolerance must be a finite number >= 0, got {verify_tolerance!r}")
    for flag, value in (("friction", friction), ("torque_midpoints", torque_midpoints),
                        ("fallback", fallback)):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{flag} must be True or False, got {value!r}")
    if not isinstance(s_ddot_regularization, numbers.Real) or isinstance(s_ddot_regularization, bool) \
            or not math.isfinite(s_ddot_regularization) or s_ddot_regularization < 0:
        raise ValueError("s_ddot_regularization must be a finite number >= 0, got "
                         f"{s_ddot_regularization!r}")
    lower, upper = _check_limits(robot, torque_lower, torque_upper)
    qdd_max, ramp, jerk_weight, vel, cart, motor_limits = _check_smooth(
        robot, acceleration_limits, acceleration_ramp, jerk_weight, velocity_limits,
        cartesian_speed_limit, cartesian_frame, motor_torque_limits)
    obj = PaperObjective(alpha) if objective == "paper" else SegmentObjective()

    # ------------------------------------------------------------ path dynamics
    grid = Grid(np.linspace(0.0, 1.0, int(num_points)))
    samples = path.evaluate(grid.s)
    _check_position_limits(robot, samples)
    dyn = compute_path_dynamics(robot, samples, friction=friction)
    # The path and its dynamics at the segment midpoints, for the rows enforced there.
    mid = path.evaluate(grid.midpoints)
    mid_dyn = _midpoint_dynamics(robot, path, grid, dyn, mid, friction) if torque_midpoints else None
    t_coef = time.perf_counter()

    # ------------------------------------------------------------ transcription
    speed = np.max(np.abs(samples.dh), axis=1)
    stationary = speed <= STATIONARY_TOLERANCE * max(speed.max(), 1e-300)
    # At a stationary end (h' = 0) and a requested rest, the joints rest whatever s' is (q' = h' s'):
    # b(0) = 0 would force the singular optimum "s' jumps at s = 0+" onto the grid (findings,
    # item 2: huge alternating s''). Freeing s' there gives the same joint motion, well posed.
    free_start = bool(stationary[0]) and s_dot_start == 0.0
    free_end = bool(stationary[-1]) and s_dot_end == 0.0
    tp = TranscriptionProgram(grid, s_dot_start=s_dot_start, s_dot_end=s_dot_end,
                              stationary=stationary, free_start=free_start,
                              free_end=free_end)
    torque = TorqueLimits(lower, upper, coulomb=robot.coulomb if friction else None,
                          midpoints=torque_midpoints, mid_dynamics=mid_dyn)
    families = [torque]
    if motor_limits is not None:
        families.append(MotorTorqueLimits(motor_limits, robot.gear_ratio,
                                          coulomb=robot.coulomb if friction else None,
                                          midpoints=torque_midpoints, mid_dynamics=mid_dyn))
    if vel is not None:
        families.append(VelocityLimits(*vel, mid=mid))
    if cart is not None:
        families.append(CartesianSpeedLimit(robot, cart[0], cart[1], mid=mid))
    if qdd_max is not None:
        families.append(AccelerationLimits(qdd_max, ramp, mid=mid))
    jerk = JerkPenalty(jerk_weight, qdd_max) if qdd_max is not None else None
    if jerk is not None:
        families.append(jerk)
    _check_boundary_speeds(robot, dyn, s_dot_start, s_dot_end, vel, cart, ramp)
    for fam in families:
        fam.add_to(tp, dyn)
    obj.add_to(tp)
    tp.add_s_ddot_regularization(s_ddot_regularization)
    # Now that the speed limits and the cones c^2 <= b are known, the torque and acceleration rows
    # leave out the sides that the other rows of their point imply, pooled over both families (the
    # feasible set is unchanged).
    tp.finalize()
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
    for k, free, value in ((0, free_start, s_dot_start), (-1, free_end, s_dot_end)):
        if not free:
            b[k], c[k] = value**2, value
    u0, u1 = path.parameter_interval
    # A ramp pins q'' = 0 at the ends; at a rest end that is a = 0 (a zero-acceleration start).
    rest_start = ramp is not None and s_dot_start == 0.0 and not free_start
    rest_end = ramp is not None and s_dot_end == 0.0 and not free_end
    if rest_start:
        a[0] = 0.0
    if rest_end:
        a[-1] = 0.0
    try:
        t_grid, u_of_t = time_scaling(grid.s, a, b, u0=u0, length=u1 - u0,
                                      rest_start=rest_start, rest_end=rest_end)
    except ValueError as e:
        raise SolverFailedError(f"{stats.solver} returned an unusable solution ({stats.status}): {e}",
                                solver=stats.solver, status=stats.status) from None
    from pydrake.trajectories import PathParameterizedTrajectory, PiecewisePolynomial

    trajectory = PathParameterizedTrajectory(path.trajectory, u_of_t)
    # The returned motion moves at s' = sqrt(b) (the time law); its torque and speeds are
    # reported for that motion. c differs from sqrt(b) only by the relaxation gap (verified).
    speed = np.sqrt(b)
    tau = dyn.torque(a, b, speed)
    torque_traj = PiecewisePolynomial.FirstOrderHold(t_grid, tau.T)
    motor = (PiecewisePolynomial.FirstOrderHold(t_grid, (tau / robot.gear_ratio).T)
             if robot.has_gears else None)
    objective_time = obj.time_estimate(tp, result.GetSolution)
    paper_time = (PaperObjective.time_recovery(grid.s, result.GetSolution(tp.variables(obj.block)))
                  if objective == "paper" else None)
    t_result = time.perf_counter()

    # ------------------------------------------------------------ verification
    motion = sample_motion(robot, trajectory, u_of_t, path, t_grid, per_segment=int(verify_samples))
    figures = jerk_figures(trajectory, motion)
    if jerk is not None:
        figures["jerk_penalty"] = jerk.penalty(dyn.joint_acceleration(a, b))
    verification = verify(robot, motion, families=families, b=b, c=c, tau_plan=tau, t_grid=t_grid,
                          tolerance=verify_tolerance, extra_figures=figures,
                          warn=stats.status in ("Solved", "SOLVED"))
    if not verification.passed and stats.status not in ("Solved", "SOLVED"):
        # An inaccurate solve whose trajectory fails the check is a failure, not a result.
        raise SolverFailedError(f"{stats.solver} stopped with {stats.status} after "
                                f"{stats.iterations} iterations and its trajectory fails the "
                                f"verification ({verification!r})", solver=stats.solver,
                                status=stats.status)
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
        "s_ddot_regularization": s_ddot_regularization,
        "torque_lower": lower.tolist(), "torque_upper": upper.tolist(),
        "stationary_points": int(stationary.sum()),
        "acceleration_limits": None if qdd_max is None else qdd_max.tolist(),
        "acceleration_ramp": None if ramp is None else list(ramp),
        "jerk_weight": jerk_weight,
        "velocity_limits": None if vel is None else [vel[0].tolist(), vel[1].tolist()],
        "cartesian_speed_limit": None if cart is None else {"frame": cart[0], "limit": cart[1]},
        "motor_torque_limits": None if motor_limits is None else motor_limits.tolist(),
    }
    return PlanResult(
        robot_name=robot.name, joint_names=robot.joint_names, s=grid.s, a=a, b=b, c=c, t=t_grid,
        tau=tau, qd=samples.dh * speed[:, None], qdd=dyn.joint_acceleration(a, b),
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
    # At a rest end the path cannot move backwards: starting needs some s'' >= 0, stopping some
    # s'' <= 0 (e.g. gravity pulling on beyond what the brake torque can hold).
    for k, speed, bad in ((0, s_dot_start, U[0] < 0), (N - 1, s_dot_end, L[-1] > 0)):
        if speed == 0.0 and bad and not bad_point[:k].any():
            i = int(np.argmin(hi_a[k])) if k == 0 else int(np.argmax(lo_a[k]))
            verb = "start" if k == 0 else "stop"
            return InfeasiblePathError(
                f"infeasible at s = {dyn.s[k]:.6g}, joint {robot.joint_names[i]!r}: the robot "
                f"cannot {verb} at rest there; its torque limits [{lower[i]:.4g}, {upper[i]:.4g}] "
                f"N m do not hold the static torque {rest[k, i]:.4g} N m (gravity and friction) "
                f"while {'accelerating' if k == 0 else 'braking'} along the path; solver status "
                f"{stats.status}", s=float(dyn.s[k]), joint=robot.joint_names[i],
                constraint="torque")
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
