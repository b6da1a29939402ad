"""The plan record handed to users: grid arrays, pydrake trajectories, verification, statistics."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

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
        torque: tau_d(t), N m link side (first-order hold through the grid torques).
        motor_torque: R^-1 tau_d(t), N m motor side, or ``None`` when the robot has no gear data.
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
        options: the options, boundary speeds and constraint families used (JSON-ready).
        constraints: the constraint family objects of the plan, in order.
        attempts: :class:`~drake_topt.solve.SolverStats` of every solve attempt, all rounds.
        rounds: transcription-and-solve rounds of the returned solve (1 unless a family asked
            for more).
        repair: :class:`~drake_topt.repair.RepairRecord`, what ``plan()`` did after the first
            solve (relaxation and refinement rounds, grid points added, gap, times).
        robot: the :class:`~drake_topt.robot.Robot` the plan was made for.
        path: the :class:`~drake_topt.path.JointPath` h(s) it follows.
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
    torque: object
    motor_torque: object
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
        path.write_text(json.dumps(data, indent=2, default=_json_default) + "\n")
        return path

    def sample(self, num: int | None = None, dt: float | None = None) -> dict:
        """Uniform time samples of q, q', q'' and tau_d: dict of arrays (t (K,), others (K, n))."""
        if dt is not None:
            t = np.arange(0.0, self.traversal_time, dt)
            t = np.append(t, self.traversal_time)
        else:
            t = np.linspace(0.0, self.traversal_time, num or 4 * self.num_points)
        values = lambda traj: np.asarray(traj.vector_values(t)).T  # noqa: E731
        return {
            "t": t,
            "q": values(self.trajectory),
            "qd": values(self.trajectory.MakeDerivative(1)),
            "qdd": values(self.trajectory.MakeDerivative(2)),
            "tau": values(self.torque),
        }

    def write_csv(self, path, dt: float = 1e-3) -> Path:
        """The trajectory sampled every ``dt`` seconds: t, q_i, qd_i, qdd_i, tau_i columns."""
        path = Path(path)
        data = self.sample(dt=dt)
        names = self.joint_names
        header = (["t [s]"] + [f"q_{j} [rad]" for j in names] + [f"qd_{j} [rad/s]" for j in names]
                  + [f"qdd_{j} [rad/s^2]" for j in names] + [f"tau_{j} [N m]" for j in names])
        table = np.column_stack([data["t"], data["q"], data["qd"], data["qdd"], data["tau"]])
        np.savetxt(path, table, delimiter=",", header=",".join(header), comments="", fmt="%.9g")
        return path


def _json_default(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    return str(x)
