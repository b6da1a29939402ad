"""What the simulated controller is asked to follow: the planned motion, its hold segment, and the
spring deflection the motor reference anticipates (:class:`DeflectionCompensation`)."""

from __future__ import annotations

import enum

import numpy as np

from drake_topt.path_dynamics import static_torque

__all__ = ["DeflectionCompensation", "plan_parts", "extend_with_hold", "deflection_torque"]


class DeflectionCompensation(enum.Enum):
    """Which spring deflection the motor reference theta_d anticipates (``theta_d = R (q_d + d)``).

    The feedforward u_ff = R^-1 tau_d makes the joint spring carry (almost) tau_d, so the motor must
    run ahead of the link by r tau_s / K. A reference that ignores this makes the PID fight the
    feedforward, and the link sags off the path by tau_s / K.

    - ``NONE``: theta_d = R q_d, the paper's (12) read literally. The link sags by tau_s / K.
    - ``GRAVITY`` (default): d = g(q_d) / K. Removes the static sag, the largest steady part of the
      deflection, and stays smooth because g(q_d(t)) is smooth even when tau_d jumps.
    - ``FULL``: d = tau_s,d / K with tau_s,d = tau_d - J_m r^2 q_d'' (the planned spring torque,
      i.e. tau_d without the rotor's share), and theta_d' from its time derivative. Exact for a
      quasi-static spring, but where tau_d jumps (bang-bang plans) the reference jumps by
      r Delta tau / K and its velocity spikes, which the PID turns into torque spikes many times the
      motor limit; use it with smooth plans.
    """

    NONE = "none"
    GRAVITY = "gravity"
    FULL = "full"

    @classmethod
    def parse(cls, value) -> "DeflectionCompensation":
        """The member for ``value`` (a member or its string value); ValueError naming the choices."""
        try:
            return cls(value)
        except ValueError:
            raise ValueError(f"unknown deflection_compensation {value!r}; choose one of "
                             f"{[m.value for m in cls]}") from None


def plan_parts(plan):
    """(q_d(t), tau_d(t), traversal time in s) of a plan-like object; ValueError if it has none."""
    try:
        trajectory, torque = plan.trajectory, plan.torque
    except AttributeError:
        raise ValueError("plan must have .trajectory (q_d(t)) and .torque (tau_d(t)) "
                         "Trajectory attributes") from None
    traversal_time = float(getattr(plan, "traversal_time", trajectory.end_time()
                                   - trajectory.start_time()))
    return trajectory, torque, traversal_time


def extend_with_hold(robot, trajectory, torque, hold_time: float):
    """Append a hold segment to q_d(t) and tau_d(t): q_d(T) at rest and its static torque g(q_d(T)).

    A time-optimal plan ends with a nonzero deceleration, so tau_d(T) is not the torque that holds
    the arm; playing it (clamped) after T would push the arm away during the settle phase.

    Returns:
        (q_d, tau_d) as ``CompositeTrajectory`` s on [t0, T + hold_time] (rad; N m, link side).
    """
    from pydrake.trajectories import CompositeTrajectory, PiecewisePolynomial

    t_end = trajectory.end_time()
    torque_end = torque.end_time()
    if not np.isclose(torque_end, t_end, rtol=0, atol=1e-9):
        raise ValueError(f"plan.torque ends at {torque_end} s but plan.trajectory at {t_end} s")
    q_end = np.asarray(trajectory.value(t_end)).reshape(-1)
    tau_hold = static_torque(robot, q_end)[0]
    breaks = [t_end, t_end + hold_time]
    q_hold = PiecewisePolynomial.FirstOrderHold(breaks, np.column_stack([q_end, q_end]))
    tau_hold = PiecewisePolynomial.FirstOrderHold(breaks, np.column_stack([tau_hold, tau_hold]))
    return (CompositeTrajectory([trajectory, q_hold]), CompositeTrajectory([torque, tau_hold]))


def deflection_torque(robot, trajectory, torque, mode: DeflectionCompensation, rotor_inertia,
                      dt: float):
    """The torque whose deflection theta_d anticipates (N m, link side), on a grid of ``dt`` s.

    ``GRAVITY``: g(q_d(t)) as a C2 cubic spline; ``FULL``: tau_d - J_m r^2 q_d'' as a first-order
    hold (its breaks include the torque's and the instants 1e-9 of the duration before them, so
    the torque's jumps, at Coulomb reversals and at a C1 path's breaks, stay jumps). ``NONE`` has
    none (ValueError).
    """
    from pydrake.trajectories import PiecewisePolynomial

    t0, t1 = trajectory.start_time(), trajectory.end_time()
    num = max(int(np.ceil((t1 - t0) / dt)), 2) + 1
    times = np.linspace(t0, t1, num)
    if mode is DeflectionCompensation.FULL:
        breaks = _breaks_of(torque)
        inner = breaks[(breaks > t0) & (breaks < t1)]
        # the torque just before each break too: its left-hand value where it jumps
        times = np.union1d(times, np.concatenate([inner, inner - 1e-9 * (t1 - t0)]))
    q = trajectory.vector_values(times).T
    if mode is DeflectionCompensation.GRAVITY:
        values = static_torque(robot, q)
        return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(times, values.T)
    if mode is DeflectionCompensation.FULL:
        qdd = trajectory.MakeDerivative(2).vector_values(times).T
        values = torque.vector_values(times).T - rotor_inertia * robot.gear_ratio ** 2 * qdd
        return PiecewisePolynomial.FirstOrderHold(times, values.T)
    raise ValueError(f"no deflection torque for {mode}")


def _breaks_of(trajectory) -> np.ndarray:
    """The break times of a piecewise trajectory, s: its segment times and, for a
    ``CompositeTrajectory`` (the plan with its hold segment), those of its segments too; empty
    for a trajectory without segments."""
    if not hasattr(trajectory, "get_segment_times"):
        return np.zeros(0)
    times = [np.asarray(trajectory.get_segment_times(), float)]
    if hasattr(trajectory, "segment"):
        times += [_breaks_of(trajectory.segment(i))
                  for i in range(trajectory.get_number_of_segments())]
    return np.unique(np.concatenate(times))
