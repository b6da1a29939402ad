"""Cross-check against Drake's own time-optimal planner, ``multibody.optimization.Toppra``.

Drake's Toppra uses the rigid-body model (M with reflected rotor inertia, C, g) and no friction
(its torque constraint is M, C and gravity with the reflected rotor inertia; joint damping
and Coulomb friction are left out). On the same path, grid and limits, with friction off, both planners solve the
same problem and their traversal times should agree closely; with friction on, Toppra's plan
replayed through the complete model (1) shows how far friction pushes it past the torque limits.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from drake_topt.path_dynamics import inverse_dynamics

__all__ = ["ToppraPlan", "ToppraComparison", "solve_with_drake_toppra", "compare_with_toppra",
           "replay_torque_ratio"]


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
        return {"traversal_time_s": self.traversal_time, "wall_time_s": self.wall_time,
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
                            s_dot_end: float = 0.0, constraints=None, torque_lower=None,
                            torque_upper=None, velocity_limits=None, acceleration_limits=None,
                            discretization: str = "interpolation", replay: bool = True) -> ToppraPlan:
    """Plan with Drake's Toppra on a uniform grid of ``num_points`` in s.

    Args:
        robot, path: as for :func:`drake_topt.plan`.
        constraints: constraint families that have a Toppra form
            (:meth:`~drake_topt.constraints.base.ConstraintFamily.add_to_toppra`); when given, the
            limit keywords below are not used.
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
    if constraints is not None:
        for fam in constraints:
            fam.add_to_toppra(toppra, disc[discretization])
            if fam.toppra_torque:
                lower, upper = fam.lower, fam.upper
    else:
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


@dataclasses.dataclass(frozen=True, eq=False)
class ToppraComparison:
    """Our plan's problem, stated as Drake's Toppra can state it, solved by both planners.

    Attributes:
        toppra: Drake Toppra's :class:`ToppraPlan`.
        ours_rigid: our :class:`~drake_topt.result.PlanResult` of the same problem without friction
            (Toppra's model), on the same grid.
        compared: names of the constraint families both planners were given.
        left_out: names of the families Toppra cannot state (left out on both sides), e.g. the
            jerk penalty; an acceleration ramp is flattened on both sides.
    """

    toppra: ToppraPlan
    ours_rigid: object
    compared: tuple
    left_out: tuple

    @property
    def relative_time_difference(self) -> float:
        """(t_f ours, rigid - t_f Toppra) / t_f Toppra."""
        return (self.ours_rigid.traversal_time - self.toppra.traversal_time) \
            / self.toppra.traversal_time

    def as_dict(self) -> dict:
        return {
            "drake_toppra": self.toppra.as_dict(),
            "ours_rigid_traversal_time_s": self.ours_rigid.traversal_time,
            "ours_rigid_plan_time_s": self.ours_rigid.timings["plan"],
            "ours_rigid_max_torque_ratio_full_model": self.ours_rigid.verification.max_torque_ratio,
            "relative_time_difference": self.relative_time_difference,
            "compared_families": list(self.compared),
            "left_out_families": list(self.left_out),
        }

    def line(self) -> str:
        """One line for the command line."""
        t = self.toppra
        left = f"; left out: {', '.join(self.left_out)}" if self.left_out else ""
        return (f"Drake Toppra (rigid model, same grid, {', '.join(self.compared)}{left}): "
                f"t_f = {t.traversal_time:.4f} s against ours (rigid) "
                f"{self.ours_rigid.traversal_time:.4f} s ({self.relative_time_difference:+.2%}); "
                f"Toppra replayed through model (1) reaches {t.max_torque_ratio_full:.4f} of the "
                "torque limits")


def compare_with_toppra(robot, path, result) -> ToppraComparison:
    """Cross-check a plan with Drake's Toppra, like with like.

    Both planners get the plan's grid, boundary speeds and the constraint families that Toppra can
    state (:meth:`~drake_topt.constraints.base.ConstraintFamily.toppra_form`), and the rigid-body
    model (Toppra has no friction); ours is re-planned under those terms. Toppra's plan is then
    replayed through model (1) with friction.

    Raises:
        PlanningError: Toppra found no solution (or ours failed on the reduced problem).
    """
    import warnings

    from drake_topt.options import PlanOptions
    from drake_topt.planner import plan
    from drake_topt.verification import PlanVerificationWarning

    forms = [(fam, fam.toppra_form()) for fam in result.constraints]
    comparable = [form for _, form in forms if form is not None]
    left_out = tuple(fam.name for fam, form in forms if form is None)
    opts = result.options
    options = PlanOptions(**{k: opts[k] for k in PlanOptions.field_names()}).replace(
        friction=False, repair=False)
    with warnings.catch_warnings():  # the rigid plan exceeds the limits of (1): that is the point
        warnings.simplefilter("ignore", PlanVerificationWarning)
        ours = plan(robot, path, s_dot_start=opts["s_dot_start"], s_dot_end=opts["s_dot_end"],
                    options=options, velocity_limits=None, constraints=comparable)
    theirs = solve_with_drake_toppra(robot, path, num_points=options.num_points,
                                     s_dot_start=opts["s_dot_start"], s_dot_end=opts["s_dot_end"],
                                     constraints=comparable)
    return ToppraComparison(theirs, ours, tuple(f.name for f in comparable), left_out)
