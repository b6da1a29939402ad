"""Cartesian speed limit of one frame of the robot, as rows linear in b = s'^2.

The speed of a frame's origin is ||J_v(h) h'|| s', so ||J_v h'||^2 b <= v_max^2 is a row in b, with
J_v = ``CalcJacobianTranslationalVelocity`` at the path samples (one Drake call per grid point and
midpoint), enforced at the grid points and segment midpoints and checked densely.
"""

from __future__ import annotations

import numpy as np

from drake_topt.constraints.base import ConstraintFamily, band_check
from drake_topt.constraints.velocity import add_b_rows
from drake_topt.errors import InfeasiblePathError
from drake_topt.validation import positive

__all__ = ["CartesianSpeedLimit", "frame_speed"]


def _translational_jacobians(robot, frame_name, q):
    """J_v of the frame's origin in world, shape (K, 3, n), at positions q (K, n)."""
    from pydrake.multibody.tree import JacobianWrtVariable

    plant = robot.plant
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(frame_name)
    world = plant.world_frame()
    origin = np.zeros(3)
    out = np.empty((q.shape[0], 3, plant.num_velocities()))
    # One Drake evaluation per sample; there is no batched Jacobian.
    for k in range(q.shape[0]):
        plant.SetPositions(context, q[k])
        out[k] = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, frame,
                                                         origin, world, world)
    return out


def frame_speed(robot, frame_name, q, v) -> np.ndarray:
    """||J_v(q) v||, shape (K,), m/s: the speed of the frame's origin in the world frame. With
    v = h'(s) it is the speed per unit of s'."""
    J = _translational_jacobians(robot, frame_name, np.atleast_2d(q))
    return np.linalg.norm(np.einsum("kij,kj->ki", J, np.atleast_2d(v)), axis=1)


class CartesianSpeedLimit(ConstraintFamily):
    """||v_frame|| <= limit (m/s, world frame) for the origin of one frame of the robot.

    Args:
        robot: the :class:`~drake_topt.robot.Robot` (its plant gives J_v).
        limit: m/s, > 0.
        frame: frame name; default ``robot.tool_frame``.
    """

    name = "cartesian_speed"
    builtin_per_joint = True
    # Its ratio is pointwise, but costs a Drake Jacobian per sample: not searched between samples.
    pointwise_ratios = False
    integrable = True

    def __init__(self, robot, limit, *, frame: str | None = None, name: str = "cartesian_speed"):
        self.robot = robot
        self.limit = positive(limit, "cartesian_speed_limit (m/s)")
        frame = robot.tool_frame if frame is None else frame
        if not isinstance(frame, str) or not robot.plant.HasFrameNamed(frame):
            raise ValueError(f"cartesian_frame {frame!r} is not a frame of robot {robot.name!r}")
        self.frame = frame
        self.name = name
        self._last = (None, None)

    def add_to(self, tp, data) -> None:
        w = (frame_speed(self.robot, self.frame, data.dyn.h, data.dyn.dh) / self.limit) ** 2
        w_mid = None
        if data.midpoint_rows:
            w_mid = (frame_speed(self.robot, self.frame, data.mid.h, data.mid.dh) / self.limit) ** 2
        add_b_rows(tp, w[:, None], None if w_mid is None else w_mid[:, None])

    def check_boundary_speeds(self, data) -> None:
        for k, speed, what in data.boundaries():
            v = float(frame_speed(self.robot, self.frame, data.dyn.h[k], data.dyn.dh[k])[0]) * speed
            if v > self.limit:
                raise InfeasiblePathError(
                    f"{what} = {speed:.6g} 1/s moves frame {self.frame!r} at {v:.4g} m/s at "
                    f"s = {data.dyn.s[k]:.6g}, above cartesian_speed_limit = {self.limit:.4g} m/s",
                    s=float(data.dyn.s[k]), joint=self.frame, constraint=self.name)

    def _speed(self, motion):
        if self._last[0] is not motion:
            self._last = (motion, frame_speed(self.robot, self.frame, motion.q, motion.v)[:, None])
        return self._last[1]

    def measure(self, motion):
        return band_check(self.name, self._speed(motion), -self.limit, self.limit, motion.s,
                          motion.t, [self.frame], "m/s")

    def ratios(self, motion):
        return self._speed(motion)[:, 0] / self.limit

    def figures(self, motion) -> dict:
        return {"max_cartesian_speed": float(self._speed(motion).max())}

    def describe(self) -> dict:
        return {"frame": self.frame, "limit_m_per_s": self.limit}

    def toppra_form(self):
        return self

    def add_to_toppra(self, toppra, discretization) -> None:
        toppra.AddFrameTranslationalSpeedLimit(self.robot.plant.GetFrameByName(self.frame),
                                               self.limit)
