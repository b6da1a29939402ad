"""Cross-check against Drake's own time-optimal planner, ``multibody.optimization.Toppra``.

Drake's Toppra uses the rigid-body model (M with reflected rotor inertia, C, g) and no friction
(findings, item 4). On the same path, grid and limits, with friction off, both planners solve the
same problem and their traversal times should agree closely; with friction on, Toppra's plan
replayed through the complete model (1) shows how far friction pushes it past the torque limits.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from drake_topt.path_dynamics import inverse_dynamics

__all__ = ["ToppraPlan", "solve_with_drake_toppra", "replay_torque_ratio"]


@dataclasses.dataclass(frozen=True, eq=False)
class ToppraPlan:
    """Drake Toppra's plan on a path.

    Attributes:
        traversal_time: s.
        wall_time: s, Toppra construction + constraints + solve.
        trajectory: q(t), a ``PathParameterizedTrajectory``.
        time_scaling: Toppra's s(t) in the path's own parameter.
        max_torque_ratio_full: max |tau| / limit of the plan replayed through (1) with friction.
        max_torque_ratio_rigid: the same through the rigid-body model (what Toppra enforced).
    """

    traversal_time: float
    wall_time: float
    trajectory: object
    time_scaling: object
    max_torque_ratio_full: float
    max_torque_ratio_rigid: float

    def as_dict(self) -> dict:
        return {"traversal_time": self.traversal_time, "wall_time": self.wall_time,
                "max_torque_ratio_full_model": self.max_torque_ratio_full,
                "max_torque_ratio_rigid_model": self.max_torque_ratio_rigid}


def replay_torque_ratio(robot, trajectory, path, *, friction: bool, num: int = 4000,
                        lower=None, upper=None) -> float:
    """max |tau| / limit of a trajectory q(t) that follows ``path``, through model (1).

    The Coulomb sign is that of h'(s) along the path (see ``inverse_dynamics``).
    """
    lower = robot.torque_lower if lower is None else lower
    upper = robot.torque_upper if upper is None else upper
    t = np.linspace(trajectory.start_time(), trajectory.end_time(), num)
    q = np.asarray(trajectory.vector_values(t)).T
    v = np.asarray(trajectory.MakeDerivative(1).vector_values(t)).T
    vdot = np.asarray(trajectory.MakeDerivative(2).vector_values(t)).T
    sign = np.sign(v)
    tau = inverse_dynamics(robot, q, v, vdot, friction=friction, coulomb_sign=sign)
    centre, half = 0.5 * (upper + lower), 0.5 * (upper - lower)
    return float(np.max(np.abs(tau - centre) / half))


def solve_with_drake_toppra(robot, path, *, num_points: int, s_dot_start: float = 0.0,
                            s_dot_end: float = 0.0, torque_lower=None, torque_upper=None,
                            velocity_limits=None, acceleration_limits=None,
                            discretization: str = "interpolation", replay: bool = True) -> ToppraPlan:
    """Plan with Drake's Toppra on a uniform grid of ``num_points`` in s.

    Args:
        robot, path: as for :func:`drake_topt.plan`.
        torque_lower, torque_upper: link-side torque limits (n,), N m; default the robot's.
        velocity_limits: (n,) rad/s or None.   acceleration_limits: (n,) rad/s^2 or None.
        discretization: ``"interpolation"`` or ``"collocation"`` (Toppra's own options).
        replay: also replay the plan through (1) to measure the torque ratios.

    Raises:
        PlanningError: Toppra found no solution.
    """
    from pydrake.multibody.optimization import Toppra, ToppraDiscretization
    from pydrake.trajectories import PathParameterizedTrajectory

    from drake_topt.errors import PlanningError

    disc = {"interpolation": ToppraDiscretization.kInterpolation,
            "collocation": ToppraDiscretization.kCollocation}
    if discretization not in disc:
        raise ValueError(f"unknown Toppra discretization {discretization!r}; choose {sorted(disc)}")
    lower = robot.torque_lower if torque_lower is None else np.asarray(torque_lower, float)
    upper = robot.torque_upper if torque_upper is None else np.asarray(torque_upper, float)
    u0, u1 = path.parameter_interval
    grid = u0 + (u1 - u0) * np.linspace(0.0, 1.0, num_points)
    L = u1 - u0
    t0 = time.perf_counter()
    toppra = Toppra(path.trajectory, robot.plant, grid)
    toppra.AddJointTorqueLimit(lower, upper, disc[discretization])
    if velocity_limits is not None:
        v = np.asarray(velocity_limits, float)
        toppra.AddJointVelocityLimit(-v, v)
    if acceleration_limits is not None:
        acc = np.asarray(acceleration_limits, float)
        toppra.AddJointAccelerationLimit(-acc, acc, disc[discretization])
    s_traj = toppra.SolvePathParameterization(s_dot_start * L, s_dot_end * L)
    wall = time.perf_counter() - t0
    if s_traj is None:
        raise PlanningError("Drake's Toppra found no solution on this path")
    trajectory = PathParameterizedTrajectory(path.trajectory, s_traj)
    full = rigid = float("nan")
    if replay:
        full = replay_torque_ratio(robot, trajectory, path, friction=True, lower=lower, upper=upper)
        rigid = replay_torque_ratio(robot, trajectory, path, friction=False, lower=lower, upper=upper)
    return ToppraPlan(float(s_traj.end_time() - s_traj.start_time()), wall, trajectory, s_traj,
                      full, rigid)
