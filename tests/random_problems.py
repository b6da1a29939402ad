"""Random planning problems as a new user would write them, for robustness studies and tests.

:func:`random_problem` draws one seeded problem: a joint spline through 3-8 random waypoints inside
the robot's position limits (a margin of 10 % of each joint's range), a grid of 150-2000 points,
the torque band scaled by 0.6-1.3, and sometimes nonzero boundary speeds, the model's velocity
limits scaled down, acceleration limits (with a ramp and a jerk weight) or a Cartesian speed limit
of the tool frame. ``tests/analysis/test_robustness.py`` runs a few dozen of them, ``analysis/robustness.py``
hundreds.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_topt.path import JointPath

__all__ = ["RandomProblem", "random_problem"]


@dataclasses.dataclass(frozen=True, eq=False)
class RandomProblem:
    """One drawn problem: ``plan(robot, path, **keywords)`` with ``keywords`` below.

    Attributes:
        seed: the seed it was drawn from.
        robot: the :class:`~drake_topt.robot.Robot`.
        waypoints: shape (K, n), rad.
        path: the :class:`~drake_topt.path.JointPath` through them (not-a-knot spline).
        keywords: the keyword arguments of :func:`drake_topt.plan` (limits SI units, link side).
        tags: short labels of what was drawn (``"boundary speed"``, ``"jerk"``, ...).
    """

    seed: int
    robot: object
    waypoints: np.ndarray
    path: JointPath
    keywords: dict
    tags: tuple

    def describe(self) -> str:
        return (f"seed {self.seed}: {self.robot.name}, {self.waypoints.shape[0]} waypoints, "
                f"N = {self.keywords['num_points']}, " + ", ".join(self.tags))


def random_problem(robot, seed: int, *, max_points: int = 2000, min_points: int = 150,
                   max_waypoints: int = 8) -> RandomProblem:
    """Draw the problem of ``seed`` for ``robot`` (see the module docstring).

    Args:
        robot: the :class:`~drake_topt.robot.Robot`.
        seed: any integer; the same seed and robot give the same problem.
        min_points, max_points: range of the grid size N (drawn log-uniformly).
        max_waypoints: most waypoints (at least 3).
    """
    rng = np.random.default_rng(seed)
    n = robot.num_joints
    lo, hi = np.asarray(robot.position_lower, float), np.asarray(robot.position_upper, float)
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    margin = 0.1 * (hi - lo)
    # Waypoints inside a random box of the joint ranges: spread over 20-70 % of each range.
    centre = rng.uniform(lo + 0.35 * (hi - lo), hi - 0.35 * (hi - lo))
    spread = rng.uniform(0.2, 0.7) * (hi - lo) / 2
    K = int(rng.integers(3, max(3, max_waypoints) + 1))
    Q = np.clip(centre + rng.uniform(-1.0, 1.0, (K, n)) * spread, lo + margin, hi - margin)
    path = JointPath.from_waypoints(Q)
    # The spline may overshoot between waypoints: shrink towards the centre until it stays inside.
    for _ in range(20):
        h = path.evaluate(np.linspace(0.0, 1.0, 400)).h
        if np.all(h >= lo + 0.02 * (hi - lo)) and np.all(h <= hi - 0.02 * (hi - lo)):
            break
        Q = centre + 0.8 * (Q - centre)
        path = JointPath.from_waypoints(Q)
    N = int(np.exp(rng.uniform(np.log(min_points), np.log(max_points))))
    scale = rng.uniform(0.6, 1.3)
    kw = {"num_points": N, "torque_lower": scale * np.asarray(robot.torque_lower, float),
          "torque_upper": scale * np.asarray(robot.torque_upper, float)}
    tags = [f"torque x{scale:.2f}"]
    draw_speeds = rng.random() < 0.3
    speed_fractions = (float(rng.uniform(0.05, 0.8)),
                       float(rng.uniform(0.05, 0.8)) if rng.random() < 0.7 else 0.0)
    if rng.random() < 0.3:
        v = np.asarray(robot.velocity_upper, float)
        f = float(rng.uniform(0.3, 0.9))
        kw["velocity_limits"] = f * np.where(np.isfinite(v), v, 3.0)
        tags.append(f"velocity x{f:.2f}")
    r = rng.random()
    if r < 0.25:
        qdd = rng.uniform(5.0, 40.0, n)
        kw["acceleration_limits"] = qdd
        tags.append("acceleration")
        if rng.random() < 0.5 and not draw_speeds:  # a ramp pins q'' = 0 at a moving end
            from drake_topt.constraints.ramps import LinearRamp, PowerRamp

            kw["acceleration_ramp"] = (LinearRamp(0.02, 0.98) if rng.random() < 0.5
                                       else PowerRamp(0.02, 0.98, 0.5))
            tags.append(type(kw["acceleration_ramp"]).__name__)
        if rng.random() < 0.5:
            kw["jerk_weight"] = float(rng.choice([0.002, 0.01, 0.02]))
            tags.append(f"jerk {kw['jerk_weight']}")
    elif r < 0.35:
        kw["cartesian_speed_limit"] = float(rng.uniform(0.5, 2.0))
        tags.append(f"cartesian {kw['cartesian_speed_limit']:.2f} m/s")
    if draw_speeds:
        # Boundary speeds as fractions of the largest one the joint speed limits allow there (a
        # speed above it is refused up front, which tests nothing).
        dh = np.abs(path.evaluate(np.array([0.0, 1.0])).dh)
        v = kw.get("velocity_limits", np.asarray(robot.velocity_upper, float))
        v = np.where(np.isfinite(v), v, 3.0)
        for key, k, f in (("s_dot_start", 0, speed_fractions[0]),
                          ("s_dot_end", 1, speed_fractions[1])):
            kw[key] = f * float(np.min(v / np.maximum(dh[k], 1e-12)))
        tags.append(f"boundary speeds ({kw['s_dot_start']:.3f}, {kw['s_dot_end']:.3f})")
    return RandomProblem(seed, robot, Q, path, kw, tuple(tags))
