"""The plan record handed to users: grid arrays, pydrake trajectories, verification, statistics."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from drake_topt.serialization import json_text

__all__ = ["PlanResult"]


@dataclasses.dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned time-optimal motion along a path.

    Grid arrays (N grid points, n joints):
        s (N,): path positions.   a (N,): s'' [1/s^2].   b (N,): s'^2 [1/s^2].   c (N,): s' [1/s].
        t (N,): time of each grid point, s (exact durations of the planned motion).
        tau (N, n): planned torque tau_d of (2), N m, link side.
        qd, qdd (N, n): planned joint velocity h' sqrt(b) (rad/s; the returned motion moves at
            s' = sqrt(b), which equals c up to the relaxation gap) and acceleration h'' b + h' a
            (rad/s^2).

    Trajectories (pydrake ``Trajectory``, time in s from 0 to ``traversal_time``):
        trajectory: q_d(t) = h(s(t)), rad; its first and second derivatives are the planned q', q''.
        torque: tau(t), N m, link side, an n x 1 ``PiecewisePolynomial`` (built on first use, about
            20-25 ms at N = 1200, from ``robot``, ``path`` and ``time_scaling``): the torque of the
            complete model (1) of ``trajectory`` itself, not an interpolation of ``tau`` (it
            equals ``tau`` at the grid points, up to rounding), built to 1e-6 of the robot's
            max(|torque_lower|, |torque_upper|) of each joint, checked where each piece's
            interpolation error peaks (:func:`~drake_topt.torque_trajectory.torque_trajectory`,
            whose record keeps the largest error it found).
            It breaks at every grid time, path break and Coulomb reversal (where a joint's h'
            changes sign and tau jumps by 2 Fc); each piece is exact up to its ends, so at a jump
            the value is the right-hand one and the left-hand one is the limit from the left. At
            a rest end its Coulomb term is the one-sided Fc sgn h'.
        motor_torque: R^-1 tau(t), N m, motor side (the same pieces divided by the gear ratios),
            or ``None`` when the robot has no gear data.
        time_scaling: u(t), the path trajectory's own parameter as a function of time.

    Other attributes:
        traversal_time: s; equals ``trajectory.end_time() - trajectory.start_time()``.
        objective_time: the objective's own estimate of t_f (s); differs from ``traversal_time`` by
            the discretization error of the objective (large for the paper's (9) near zero speed).
        paper_time: the time grid recovered by the paper's (11) (``objective="paper"`` only).
        verification: :class:`~drake_topt.verification.Verification` against the full model.
        solver: :class:`~drake_topt.solve.SolverStats`.
        timings: wall times in s: ``coefficients``, ``build``, ``solve`` (summed over rounds),
            ``result``, ``verification``, ``plan`` (the first three) and ``total``.
        options: the options, boundary speeds and constraint families used (JSON-ready);
            ``options["row_margin_applied"]`` is the fraction by which the torque rows of the
            returned plan's grid narrowed their bands (``PlanOptions.row_margin``).
        constraints: the constraint family objects of the plan, in order.
        attempts: :class:`~drake_topt.solve.SolverStats` of every solve attempt, all rounds.
        rounds: transcription-and-solve rounds of the returned solve (1 unless a family asked
            for more).
        repair: :class:`~drake_topt.repair.RepairRecord`, what ``plan()`` did after the first
            solve (relaxation and refinement rounds, grid points added, gap, times).
        robot: the :class:`~drake_topt.robot.Robot` the plan was made for.
        path: the :class:`~drake_topt.path.JointPath` h(s) it follows.
        torque_reserve: 1 - the largest fraction alpha of the torque limits the returned motion
            uses (the smallest alpha with alpha tau_lower <= tau <= alpha tau_upper on every dense
            verification sample, for the torque and motor torque families; for a symmetric band
            1 - the family's verification ratio): the torque left for feedback. About 0 for a
            time-optimal plan (negative by at most ``verify_tolerance``); ``None`` without torque
            limits or with a band that does not hold 0.
        objective_value: the plan's objective measured on the returned motion: its traversal
            time (s) when time-optimal; with ``duration``, the total jerk (15)
            sum_ij |q''_i(s_{j+1}) - q''_i(s_j)| / w_i over the grid (``objective="jerk"``; w_i
            the acceleration limits, else 1 rad/s^2) or the load fraction 1 - ``torque_reserve``
            (``objective="torque_reserve"``). The duration asked for and the time-optimal time
            of the first grid are ``options["duration"]`` and ``options["minimum_duration"]``.

    What a controller receives (:mod:`drake_topt.stream`): :meth:`sample` ``(period)``, the
    setpoints at exactly t_k = k * period; :meth:`verify_stream` ``(period)``, their check;
    :meth:`write_trajectory` ``(path, period)``, the file (CSV, npz, or the fields of ROS 2's
    ``trajectory_msgs/JointTrajectory`` as JSON or YAML).
    """

    robot_name: str
    joint_names: tuple
    s: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    t: np.ndarray
    tau: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    traversal_time: float
    trajectory: object
    time_scaling: object
    objective_time: float
    verification: object
    solver: object
    timings: dict
    options: dict
    paper_time: np.ndarray | None = None
    constraints: tuple = ()
    attempts: tuple = ()
    rounds: int = 1
    repair: object = None
    robot: object = None
    path: object = None
    torque_reserve: float | None = None
    objective_value: float | None = None

    @property
    def torque(self):
        """tau(t) of the complete model (1) along ``trajectory``, N m, link side (see the class
        docstring); built on first use and kept."""
        return self._torques().torque

    @property
    def motor_torque(self):
        """tau(t) / gear ratio, N m, motor side, or ``None`` when the robot has no gear data."""
        return self._torques().motor_torque

    def _torques(self):
        record = self.__dict__.get("_torque_record")
        if record is None:
            if self.robot is None or self.path is None:
                raise ValueError("this PlanResult has no robot and path to compute its torque "
                                 "trajectory from")
            from drake_topt.torque_trajectory import torque_trajectory

            record = torque_trajectory(self.robot, self.path, self.time_scaling, self.t,
                                       trajectory=self.trajectory)
            object.__setattr__(self, "_torque_record", record)
        return record

    @property
    def num_points(self) -> int:
        return self.s.size

    def __repr__(self):
        return (f"PlanResult({self.robot_name}: t_f = {self.traversal_time:.4f} s, N = "
                f"{self.num_points}, {self.solver.solver} {self.solver.status} in "
                f"{self.solver.iterations} it, {self.verification!r})")

    # ------------------------------------------------------------------ export
    def summary(self) -> dict:
        """JSON-ready summary: traversal time, verification, solver statistics, timings."""
        return {
            "robot": self.robot_name,
            "traversal_time_s": self.traversal_time,
            "torque_reserve": self.torque_reserve,
            "objective_value": self.objective_value,
            "objective_time_s": self.objective_time,
            "paper_time_11_s": None if self.paper_time is None else float(self.paper_time[-1]),
            "num_points": self.num_points,
            "rounds": self.rounds,
            "repair": None if self.repair is None else self.repair.as_dict(),
            "options": self.options,
            "verification": self.verification.as_dict(),
            "solver": self.solver.as_dict(),
            "attempts": [a.as_dict() for a in self.attempts],
            "timings_s": self.timings,
        }

    def write_json(self, path, **extra) -> Path:
        path = Path(path)
        data = self.summary()
        data.update(extra)
        path.write_text(json_text(data))
        return path

    def sample(self, period: float | None = None, *, num: int | None = None,
               dt: float | None = None) -> dict:
        """The setpoint stream at ``period`` s: samples at exactly t_k = k * period.

        Returns a dict of arrays: ``t`` (K,) s, ``t_ns`` (K,) integer nanoseconds, ``q``, ``qd``,
        ``qdd`` (K, n) rad, rad/s, rad/s^2, ``tau`` (K, n) the torque of the complete model (1)
        of the motion, N m link side, and ``motor_tau`` (K, n) tau / gear ratio, N m motor side
        (only when ``robot.has_gears``). A plan that ends at rest is padded: its last sample, at
        the first multiple of the period >= t_f, holds q(t_f) at rest with the static holding
        torque; one that ends moving has its last sample at t_f. Refuses (``ValueError``) a
        stream whose finite differences exceed the plan's velocity or acceleration limits by
        more than ``verify_tolerance``. Details: :mod:`drake_topt.stream`.

        ``dt`` is an alias of ``period``; ``num=K`` (the old form, for plots) gives K uniform
        samples over [0, t_f] (same keys but ``t_ns``; not padded, not checked), and no argument
        ``num = 4 N``.
        """
        from drake_topt import stream

        return stream.sample(self, period, num=num, dt=dt)

    def verify_stream(self, period: float):
        """The :class:`~drake_topt.stream.StreamCheck` of the stream at ``period`` s: every
        constraint family measured on its samples, the finite-difference velocity and
        acceleration against the plan's limits, the finite-difference jerk, ``passed`` at
        ``verify_tolerance``. Reports a failing stream rather than refusing it."""
        from drake_topt import stream

        return stream.verify_stream(self, period)

    def write_trajectory(self, path, period: float = 1e-3) -> Path:
        """The stream at ``period`` s written to ``path``; the format by suffix: ``.csv``,
        ``.npz``, ``.json`` or ``.yaml``/``.yml`` (the last two: the fields of ROS 2's
        ``trajectory_msgs/JointTrajectory``). Refuses what :meth:`sample` refuses."""
        from drake_topt import stream

        return stream.write_trajectory(self, path, period)

    def write_csv(self, path, period: float = 1e-3, *, dt: float | None = None) -> Path:
        """The stream at ``period`` s (``dt``: its old name) as CSV whatever the suffix: t, q_i,
        qd_i, qdd_i, tau_i (and tau_motor_i when geared) columns, units in the names."""
        from drake_topt import stream

        return stream.write_csv(self, path, period if dt is None else dt)
