"""Joint velocity limits and Cartesian speed limits, as rows linear in b = s'^2.

Joint i moves at q'_i = h'_i(s) s', so |q'_i| <= v_i is

    h'_i(s)^2 b <= v_i^2                                                            (linear in b)

with v_i the upper limit where h'_i >= 0 and |lower limit| where h'_i < 0 (the motion runs forward
along the path, s' >= 0). The rows are written in b rather than c = s' on purpose: the objective only
sees c, so where a velocity limit binds, a row h' c <= v leaves b free to sit above c^2 (the relaxation
c^2 <= b is then not tight) and the *returned* trajectory, whose speed is sqrt(b), would exceed the
limit. The b-rows bound the trajectory itself, and c^2 <= b bounds c with it.

The speed of a frame (e.g. the tool flange) is ||J_v(h) h'|| s', so ||J_v h'||^2 b <= v_max^2 is a
row in b as well, with J_v = ``CalcJacobianTranslationalVelocity`` at the path samples (one Drake call
per grid point and midpoint).

Rows at one point all bound the same b, so each family adds one row per grid point and midpoint
(the largest weight over the joints). Both are enforced at the grid points and the segment midpoints (b from the collocation's quadratic
interpolant, h' and J_v exact at the midpoint) and checked densely on the returned trajectory.
"""

from __future__ import annotations

import numpy as np

from drake_topt.transcription.family import band_check, pointwise_entries, segment_entries

__all__ = ["VelocityLimits", "CartesianSpeedLimit", "frame_speed_factor", "frame_speed"]


def _add_b_rows(tp, w_grid, w_mid):
    """Rows w b <= 1 with w (N, m) at the grid and (N-1, m) at the midpoints (or None).

    All m rows at one point bound the same b (or the same interpolant of a, b at a midpoint), so
    only the largest weight matters: one row per point, whatever m.
    """
    w_grid = np.max(w_grid, axis=1, keepdims=True)
    N = w_grid.shape[0]
    entries = pointwise_entries(tp, 0, None, w_grid, None)
    rows = N
    if w_mid is not None:
        w_mid = np.max(w_mid, axis=1, keepdims=True)
        seg = np.arange(N - 1)[:, None]
        entries += segment_entries(tp, rows + seg, seg, 0.5, None, w_mid, None)
        rows += N - 1
    tp.add_linear(tp.sparse_rows(rows, entries), np.full(rows, -np.inf), np.ones(rows))
    with np.errstate(divide="ignore"):
        tp.limit_b(1.0 / w_grid[:, 0], None if w_mid is None else 1.0 / w_mid[:, 0])


class VelocityLimits:
    """lower_i <= q'_i <= upper_i (rad/s), lower < 0 < upper.

    Args:
        lower, upper: shape (n,), rad/s.
        mid: :class:`~drake_topt.path.PathSamples` at the segment midpoints, or None.
    """

    def __init__(self, lower, upper, *, mid=None, name: str = "velocity"):
        self.lower = np.asarray(lower, float)
        self.upper = np.asarray(upper, float)
        self.mid = mid
        self.name = name

    def _weights(self, dh):
        limit = np.where(dh >= 0.0, self.upper[None, :], -self.lower[None, :])
        return (dh / limit) ** 2

    def add_to(self, tp, dyn) -> None:
        _add_b_rows(tp, self._weights(dyn.dh), None if self.mid is None else self._weights(self.mid.dh))

    def measure(self, motion, labels):
        return band_check(self.name, motion.v, self.lower, self.upper, motion.s, motion.t, labels)

    def figures(self, motion) -> dict:
        return {"max_velocity_ratio": self.measure(motion, [""] * self.lower.size).max_ratio}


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


def frame_speed_factor(robot, frame_name, h, dh) -> np.ndarray:
    """||J_v(h) h'||, shape (K,), m per unit of s: the frame speed is this times s'."""
    J = _translational_jacobians(robot, frame_name, np.atleast_2d(h))
    return np.linalg.norm(np.einsum("kij,kj->ki", J, np.atleast_2d(dh)), axis=1)


def frame_speed(robot, frame_name, q, v) -> np.ndarray:
    """||J_v(q) v||, shape (K,), m/s: the speed of the frame's origin."""
    return frame_speed_factor(robot, frame_name, q, v)


class CartesianSpeedLimit:
    """||v_frame|| <= limit (m/s) for the origin of one frame of the robot.

    Args:
        robot: the :class:`~drake_topt.robot.Robot` (its plant gives J_v).
        frame: frame name (e.g. ``robot.tool_frame``).
        limit: m/s, > 0.
        mid: :class:`~drake_topt.path.PathSamples` at the segment midpoints, or None.
    """

    def __init__(self, robot, frame: str, limit: float, *, mid=None, name: str = "cartesian_speed"):
        self.robot = robot
        self.frame = frame
        self.limit = float(limit)
        self.mid = mid
        self.name = name

    def add_to(self, tp, dyn) -> None:
        w = (frame_speed_factor(self.robot, self.frame, dyn.h, dyn.dh) / self.limit) ** 2
        w_mid = None
        if self.mid is not None:
            w_mid = (frame_speed_factor(self.robot, self.frame, self.mid.h, self.mid.dh)
                     / self.limit) ** 2
        _add_b_rows(tp, w[:, None], None if w_mid is None else w_mid[:, None])

    def measure(self, motion, labels):
        speed = frame_speed(self.robot, self.frame, motion.q, motion.v)[:, None]
        self._last = (motion, speed)
        return band_check(self.name, speed, -self.limit, self.limit, motion.s, motion.t,
                          [self.frame])

    def figures(self, motion) -> dict:
        if getattr(self, "_last", (None,))[0] is motion:
            speed = self._last[1]
        else:
            speed = frame_speed(self.robot, self.frame, motion.q, motion.v)[:, None]
        return {"max_cartesian_speed": float(speed.max()),
                "max_cartesian_speed_ratio": float(speed.max() / self.limit)}
