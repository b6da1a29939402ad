"""Cartesian paths with varying tool orientation, mapped to joint space by inverse kinematics.

The paper's test path (Fig. 1) is a Cartesian curve along which the end effector's orientation
changes; "both the position and orientation (Euler angles) are interpolated using cubic splines to
satisfy the differentiability requirement on h(s)". :class:`CartesianPath` is that curve, and
:meth:`CartesianPath.to_joint_path` turns it into the C2 joint path h(s) the planner needs.

Conventions:
    * Poses are of the tool frame T (the robot's ``tool_frame``, ``tool0`` for the bundled arms)
      in the world frame W: ``X_WT(s) = (R_WT(s), p_WT(s))``. Positions are in m.
    * Orientation is given as roll-pitch-yaw angles ``(r, p, y)`` in rad, Drake's
      ``RollPitchYaw`` convention: ``R_WT = Rz(y) Ry(p) Rx(r)``, i.e. extrinsic X-Y-Z rotations
      about the fixed world axes (equivalently intrinsic Z-Y'-X''). The angles are splined as plain
      numbers, so give them unwrapped (no jumps of 2 pi between waypoints) and keep the pitch away
      from +-pi/2, where the angles are singular.
    * The path parameter is s in [0, 1]; each of the six coordinates (x, y, z, r, p, y) is a C2
      cubic spline in s through the waypoints (not-a-knot ends by default).

Inverse kinematics is solved point by point on a uniform grid of s by Newton's method on the
spatial Jacobian of the tool frame, warm-started from the previous solutions (the first from a user
seed, which selects the IK branch); Drake's ``InverseKinematics`` (joint limits on) is the fallback
where Newton does not converge. The joint samples are then fitted with a C2 cubic spline and the
fit is checked against the Cartesian spline between the samples.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from drake_topt.path import JointPath, chord_length_parameter

__all__ = ["CartesianPath", "IkOptions", "IkReport"]


# ---------------------------------------------------------------------------------------- records
@dataclasses.dataclass(frozen=True)
class IkOptions:
    """Settings of :meth:`CartesianPath.to_joint_path`.

    Attributes:
        position_tolerance: largest allowed Cartesian position error of the fitted h(s) against the
            spline, m, checked between the IK samples.
        orientation_tolerance: largest allowed orientation error of the fitted h(s), rad (the angle
            of ``R_WT_spline^T R_WT_fk``); default 0.01 deg.
        ik_position_tolerance: convergence threshold of each IK solve, m.
        ik_orientation_tolerance: convergence threshold of each IK solve, rad.
        max_newton_iterations: Newton iterations per sample before falling back to Drake's IK.
        max_newton_step: largest joint step of one Newton iteration, rad (steps are scaled down).
        singularity_threshold: smallest allowed singular value of the 6 x n Jacobian
            ``[J_w; J_v / length_scale]`` of the tool frame (dimensionless); below it the path is
            reported as passing through (or too near) a kinematic singularity.
        length_scale: length used to make the Jacobian's translational rows dimensionless, m.
        jump_factor: a step between consecutive IK samples counts as a branch switch when its
            largest joint change exceeds ``jump_factor`` times the change predicted from the
            Cartesian step by the Jacobian, plus ``jump_floor``.
        jump_floor: absolute allowance of the branch-switch test, rad.
        checks_per_interval: extra points per sample interval at which the fit is checked.
    """

    position_tolerance: float = 1e-4  # m
    orientation_tolerance: float = math.radians(0.01)  # rad
    ik_position_tolerance: float = 1e-10  # m
    ik_orientation_tolerance: float = 1e-10  # rad
    max_newton_iterations: int = 30
    max_newton_step: float = 0.5  # rad
    singularity_threshold: float = 0.02  # dimensionless
    length_scale: float = 1.0  # m
    jump_factor: float = 3.0  # dimensionless
    jump_floor: float = 0.02  # rad
    checks_per_interval: int = 3

    def __post_init__(self):
        for name in ("position_tolerance", "orientation_tolerance", "ik_position_tolerance",
                     "ik_orientation_tolerance", "max_newton_step", "length_scale", "jump_factor"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"IkOptions.{name} must be finite and > 0, got {value}")
        for name in ("singularity_threshold", "jump_floor"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"IkOptions.{name} must be finite and >= 0, got {value}")
        for name in ("max_newton_iterations", "checks_per_interval"):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and value >= 1):
                raise ValueError(f"IkOptions.{name} must be an integer >= 1, got {value!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class IkReport:
    """What :meth:`CartesianPath.to_joint_path` did and how accurate the joint path is.

    Attributes:
        num_samples: number of IK samples M (uniform in s, both ends included).
        s: shape (M,), the sampled path positions.
        q: shape (M, n), the IK solutions, rad.
        max_position_error: largest tool position error of the fitted h(s) against the Cartesian
            spline on the dense check grid, m.
        s_max_position_error: where it occurs.
        max_orientation_error: largest tool orientation error (rotation angle), rad.
        s_max_orientation_error: where it occurs.
        num_check_points: size of the dense check grid.
        min_singular_value: smallest singular value of ``[J_w; J_v / length_scale]`` over the
            samples (dimensionless; a distance from kinematic singularity).
        s_min_singular_value: where it occurs.
        min_limit_margin: smallest distance of the fitted h(s) from a joint limit on the check
            grid, rad.
        limit_joint: the joint where that margin occurs.
        newton_iterations: total Newton iterations.
        num_fallback_solves: samples solved by Drake's ``InverseKinematics``.
        wall_time: wall-clock time of the whole conversion, s.
    """

    num_samples: int
    s: np.ndarray
    q: np.ndarray
    max_position_error: float
    s_max_position_error: float
    max_orientation_error: float
    s_max_orientation_error: float
    num_check_points: int
    min_singular_value: float
    s_min_singular_value: float
    min_limit_margin: float
    limit_joint: str
    newton_iterations: int
    num_fallback_solves: int
    wall_time: float

    def __repr__(self) -> str:
        return (f"IkReport(M={self.num_samples}, pos err {self.max_position_error * 1e3:.3g} mm, "
                f"rot err {math.degrees(self.max_orientation_error):.3g} deg, "
                f"sigma_min {self.min_singular_value:.3g}, limit margin "
                f"{self.min_limit_margin:.3g} rad ({self.limit_joint}), "
                f"{self.num_fallback_solves} fallbacks, {self.wall_time:.3g} s)")


# ---------------------------------------------------------------------------------------- helpers
def _rpy_to_matrices(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrices R_WT = Rz(y) Ry(p) Rx(r) for rpy of shape (N, 3); shape (N, 3, 3)."""
    r, p, y = rpy[:, 0], rpy[:, 1], rpy[:, 2]
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    R = np.empty((rpy.shape[0], 3, 3))
    R[:, 0, 0] = cy * cp
    R[:, 0, 1] = cy * sp * sr - sy * cr
    R[:, 0, 2] = cy * sp * cr + sy * sr
    R[:, 1, 0] = sy * cp
    R[:, 1, 1] = sy * sp * sr + cy * cr
    R[:, 1, 2] = sy * sp * cr - cy * sr
    R[:, 2, 0] = -sp
    R[:, 2, 1] = cp * sr
    R[:, 2, 2] = cp * cr
    return R


def _rotation_angle(R: np.ndarray) -> np.ndarray:
    """Rotation angle of rotation matrices of shape (N, 3, 3), rad, accurate near 0."""
    vee = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0],
                          R[:, 1, 0] - R[:, 0, 1]], axis=1)
    cos = 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0)
    return np.arctan2(np.linalg.norm(vee, axis=1), cos)


def _log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, rad) of one rotation matrix of shape (3, 3)."""
    vee = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    sin = np.linalg.norm(vee)
    cos = 0.5 * (np.trace(R) - 1.0)
    angle = math.atan2(sin, cos)
    if angle < 1e-8:
        return vee
    if angle < 3.0:
        return vee * (angle / sin)
    from pydrake.math import RotationMatrix  # near pi: let Drake find the axis robustly
    aa = RotationMatrix(R).ToAngleAxis()
    return np.asarray(aa.axis()) * aa.angle()


class _Kinematics:
    """Forward kinematics and Jacobian of one frame of a robot's plant (world frame W)."""

    def __init__(self, robot, frame_name: str):
        from pydrake.multibody.tree import JacobianWrtVariable

        plant = robot.plant
        if not plant.HasFrameNamed(frame_name):
            raise ValueError(f"robot {robot.name!r} has no frame named {frame_name!r}")
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.frame = plant.GetFrameByName(frame_name)
        self.world = plant.world_frame()
        self.wrt = JacobianWrtVariable.kQDot
        self.origin = np.zeros(3)

    def pose(self, q):
        """(R_WT (3, 3), p_WT (3,)) at joint positions q."""
        self.plant.SetPositions(self.context, q)
        X = self.frame.CalcPoseInWorld(self.context)
        return X.rotation().matrix(), X.translation()

    def jacobian(self, q):
        """Spatial velocity Jacobian [J_w; J_v] of T's origin in W, shape (6, n)."""
        self.plant.SetPositions(self.context, q)
        return self.plant.CalcJacobianSpatialVelocity(self.context, self.wrt, self.frame,
                                                      self.origin, self.world, self.world)

    def poses(self, Q):
        """Poses at many configurations Q of shape (N, n): (R (N, 3, 3), p (N, 3))."""
        R = np.empty((Q.shape[0], 3, 3))
        p = np.empty((Q.shape[0], 3))
        for k, q in enumerate(Q):
            R[k], p[k] = self.pose(q)
        return R, p


# ---------------------------------------------------------------------------------------- path
class CartesianPath:
    """A tool-frame path X_WT(s), s in [0, 1]: positions and roll-pitch-yaw angles, C2 splines.

    Args:
        positions: shape (K, 3), waypoint positions p_WT of the tool frame's origin in the world
            frame W, m; K >= 2 (K = 2 gives a straight line with linearly varying angles).
        rpy: shape (K, 3), waypoint orientations R_WT as roll-pitch-yaw angles, rad (Drake's
            ``RollPitchYaw``: ``R_WT = Rz(yaw) Ry(pitch) Rx(roll)``, extrinsic X-Y-Z), unwrapped:
            consecutive waypoints may differ by less than pi in each angle.
        s: shape (K,), strictly increasing path positions of the waypoints from 0 to 1; default:
            cumulative chord length of the positions, normalized to [0, 1].
        end_slopes: None for not-a-knot splines; ``"zero"`` for splines with zero slope at both
            ends (the tool pauses its motion in s at the ends).

    Raises:
        ValueError: wrong shapes, values that are not finite, s not increasing from 0 to 1,
            coincident positions without an explicit s, or angles that jump by pi or more.
    """

    def __init__(self, positions, rpy, s=None, *, end_slopes=None):
        from pydrake.trajectories import PiecewisePolynomial

        P = np.asarray(positions, dtype=float)
        A = np.asarray(rpy, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
            raise ValueError(f"positions must have shape (K, 3) with K >= 2, got {P.shape}")
        if A.shape != P.shape:
            raise ValueError(f"rpy must have the same shape as positions {P.shape}, got {A.shape}")
        for name, arr in (("positions", P), ("rpy", A)):
            bad = ~np.all(np.isfinite(arr), axis=1)
            if np.any(bad):
                k = int(np.flatnonzero(bad)[0])
                raise ValueError(f"{name}[{k}] is not finite: {arr[k]}")
        jump = np.abs(np.diff(A, axis=0))
        if np.any(jump >= math.pi):
            k, j = (int(i[0]) for i in np.nonzero(jump >= math.pi))
            raise ValueError(f"rpy[:, {j}] jumps by {jump[k, j]:.4g} rad between waypoints {k} and "
                             f"{k + 1}; give the angles unwrapped (e.g. numpy.unwrap)")
        if s is None:
            s = chord_length_parameter(P, what="positions",
                                       hint="give s explicitly for a pure reorientation")
        s = np.asarray(s, dtype=float)
        if (s.shape != (P.shape[0],) or not np.all(np.isfinite(s)) or np.any(np.diff(s) <= 0)
                or s[0] != 0.0 or s[-1] != 1.0):
            raise ValueError(f"s must be {P.shape[0]} strictly increasing values from 0 to 1, got {s}")
        values = np.hstack([P, A]).T  # (6, K)
        if P.shape[0] == 2:
            spline = PiecewisePolynomial.FirstOrderHold(s, values)
        elif end_slopes is None:
            spline = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(s, values, False)
        elif isinstance(end_slopes, str) and end_slopes == "zero":
            zero = np.zeros((6, 1))
            spline = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(s, values, zero, zero)
        else:
            raise ValueError(f"end_slopes must be None or 'zero', got {end_slopes!r}")
        self._positions, self._rpy, self._s = P, A, s
        for arr in (P, A, s):
            arr.setflags(write=False)
        self._spline = spline
        self._end_slopes = end_slopes

    # ------------------------------------------------------------------ access
    @property
    def waypoint_positions(self) -> np.ndarray:
        """shape (K, 3), waypoint positions p_WT, m."""
        return self._positions

    @property
    def waypoint_rpy(self) -> np.ndarray:
        """shape (K, 3), waypoint roll-pitch-yaw angles of R_WT, rad."""
        return self._rpy

    @property
    def waypoint_s(self) -> np.ndarray:
        """shape (K,), path positions of the waypoints."""
        return self._s

    @property
    def spline(self):
        """The 6-row ``PiecewisePolynomial`` (x, y, z [m], roll, pitch, yaw [rad]) on s in [0, 1]."""
        return self._spline

    def _coordinates(self, s, derivative: int = 0) -> tuple[np.ndarray, np.ndarray]:
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if s.ndim != 1 or np.any(~np.isfinite(s)) or s.min() < 0.0 or s.max() > 1.0:
            raise ValueError("s must be a 1-D array of values in [0, 1]")
        traj = self._spline if derivative == 0 else self._spline.derivative(derivative)
        X = np.asarray(traj.vector_values(s)).T.reshape(s.size, 6)
        return X[:, :3], X[:, 3:]

    def pose(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Positions p_WT (N, 3), m, and roll-pitch-yaw angles of R_WT (N, 3), rad, at s (N,)."""
        return self._coordinates(s)

    def pose_derivatives(self, s, order: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """d^k p_WT/ds^k (N, 3), m, and d^k rpy/ds^k (N, 3), rad, at s (N,); k = ``order``."""
        if order not in (1, 2):
            raise ValueError(f"order must be 1 or 2, got {order!r}")
        return self._coordinates(s, order)

    def rotation_matrices(self, s) -> np.ndarray:
        """R_WT at s (N,), shape (N, 3, 3)."""
        return _rpy_to_matrices(self._coordinates(s)[1])

    def rigid_transforms(self, s) -> list:
        """X_WT at s (N,) as a list of pydrake ``RigidTransform``."""
        from pydrake.math import RigidTransform, RotationMatrix

        p, _ = self._coordinates(s)
        R = self.rotation_matrices(s)
        return [RigidTransform(RotationMatrix(Rk), pk) for Rk, pk in zip(R, p)]

    def length(self, num_points: int = 1001) -> float:
        """Approximate arc length of the position curve, m."""
        p, _ = self.pose(np.linspace(0.0, 1.0, num_points))
        return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))

    def orientation_range(self, num_points: int = 201) -> float:
        """Largest rotation angle between any two orientations on the path, rad."""
        R = self.rotation_matrices(np.linspace(0.0, 1.0, num_points))
        rel = np.einsum("iba,jbc->ijac", R, R).reshape(-1, 3, 3)  # R_i^T R_j
        return float(np.max(_rotation_angle(rel)))

    def __repr__(self) -> str:
        return (f"CartesianPath(K={self._s.size}, length {self.length():.3g} m, orientation range "
                f"{math.degrees(self.orientation_range(41)):.3g} deg)")

    # ------------------------------------------------------------------ joint space
    def to_joint_path(self, robot, *, q_seed, num_samples: int = 300, frame: str | None = None,
                      options: IkOptions | None = None) -> tuple[JointPath, IkReport]:
        """Map the path to joint space: IK at ``num_samples`` points, then a C2 spline h(s).

        IK is solved on a uniform grid of s (both ends included) by Newton's method on the tool
        frame's spatial Jacobian in W, each sample warm-started by linear extrapolation of the two
        previous solutions; the first sample starts from ``q_seed``, which selects the IK branch
        (elbow up/down, wrist flip, shoulder left/right): pass a configuration on the wanted branch
        near the path's start. Where Newton does not converge, Drake's ``InverseKinematics`` with
        joint limits is tried from the same start. The joint samples are fitted by a not-a-knot C2
        cubic spline in s (a :class:`JointPath`), whose tool pose is then compared with the
        Cartesian spline at ``checks_per_interval`` extra points per sample interval.

        Args:
            robot: a :class:`~drake_topt.robot.Robot` with at least 6 joints.
            q_seed: shape (n,), rad: a joint configuration near the IK solution at s = 0, on the
                wanted branch.
            num_samples: M >= 4, number of IK samples.
            frame: name of the frame whose pose the path prescribes; default ``robot.tool_frame``.
            options: tolerances and thresholds, :class:`IkOptions`.

        Returns:
            ``(joint_path, report)``: the :class:`JointPath` h(s) and an :class:`IkReport`.

        Raises:
            ValueError: bad arguments; no IK solution at some s; a solution outside the joint
                limits; a branch switch or a kinematic singularity at some s; or a fitted h(s)
                whose Cartesian error exceeds the tolerances (increase ``num_samples``). The
                message names s.
        """
        t_start = time.perf_counter()
        options = IkOptions() if options is None else options
        if not isinstance(options, IkOptions):
            raise ValueError(f"options must be an IkOptions, got {type(options).__name__}")
        if not (isinstance(num_samples, (int, np.integer)) and num_samples >= 4):
            raise ValueError(f"num_samples must be an integer >= 4, got {num_samples!r}")
        n = robot.num_joints
        if n < 6 or robot.plant.num_positions() != n:
            raise ValueError(f"robot {robot.name!r} has {n} joints; a full tool pose needs >= 6")
        q_seed = robot.check_joint_vector(q_seed, "q_seed")
        kin = _Kinematics(robot, robot.tool_frame if frame is None else frame)
        lower = np.asarray(robot.position_lower, dtype=float)
        upper = np.asarray(robot.position_upper, dtype=float)
        names = robot.joint_names

        s = np.linspace(0.0, 1.0, num_samples)
        p_target, rpy_target = self.pose(s)
        R_target = _rpy_to_matrices(rpy_target)

        Q = np.empty((num_samples, n))
        sigma = np.empty(num_samples)
        det_sign = np.empty(num_samples)
        scale = np.concatenate([np.ones(3), np.full(3, 1.0 / options.length_scale)])
        total_iterations = 0
        fallbacks = 0
        J_prev = None
        for k in range(num_samples):
            if k == 0:
                start = q_seed
            elif k == 1:
                start = Q[0]
            else:
                start = 2.0 * Q[k - 1] - Q[k - 2]
            q, iterations, ok = _newton(kin, start, R_target[k], p_target[k], options)
            total_iterations += iterations
            if not ok:
                fallbacks += 1
                q, ok = _drake_ik(robot, kin.frame, start, R_target[k], p_target[k], options)
                if ok:  # polish the solver's answer (its feasibility tolerance is ~1e-6)
                    q_polished, iterations, polished = _newton(kin, q, R_target[k], p_target[k],
                                                               options)
                    total_iterations += iterations
                    if polished and np.max(np.abs(q_polished - q)) < 1e-3:
                        q = q_polished
            if not ok:
                raise ValueError(f"inverse kinematics has no solution at s = {s[k]:.6g} "
                                 f"(tool position {np.round(p_target[k], 4).tolist()} m, rpy "
                                 f"{np.round(rpy_target[k], 4).tolist()} rad): the pose is out of "
                                 "reach or beyond the joint limits")
            out = np.flatnonzero((q < lower) | (q > upper))
            if out.size:
                j = int(out[0])
                raise ValueError(f"the IK solution at s = {s[k]:.6g} leaves the limits of joint "
                                 f"{names[j]!r}: {q[j]:.4f} rad not in [{lower[j]:.4f}, "
                                 f"{upper[j]:.4f}]")
            J = kin.jacobian(q)
            Js = J * scale[:, None]
            sv = np.linalg.svd(Js, compute_uv=False)
            sigma[k] = sv[-1]
            det_sign[k] = np.sign(np.linalg.det(J)) if n == 6 else 1.0
            if k > 0:
                # Joint step predicted by the Jacobian at the previous sample from the Cartesian
                # step (spatial displacement in W), versus the step IK actually took.
                dx = np.concatenate([_log_so3(R_target[k] @ R_target[k - 1].T),
                                     p_target[k] - p_target[k - 1]])
                dq_pred = np.linalg.lstsq(J_prev, dx, rcond=None)[0]
                dq = q - Q[k - 1]
                limit = options.jump_factor * np.max(np.abs(dq_pred)) + options.jump_floor
                if np.max(np.abs(dq)) > limit or det_sign[k] != det_sign[k - 1]:
                    j = int(np.argmax(np.abs(dq)))
                    raise ValueError(
                        f"the IK solution switches branch between s = {s[k - 1]:.6g} and "
                        f"s = {s[k]:.6g} (joint {names[j]!r} jumps by {dq[j]:.4g} rad, predicted "
                        f"{dq_pred[j]:.4g} rad; det(J) sign {det_sign[k - 1]:+.0f} -> "
                        f"{det_sign[k]:+.0f}): the path crosses a kinematic singularity")
            if sigma[k] < options.singularity_threshold:
                raise ValueError(f"the path passes through or too near a kinematic singularity at "
                                 f"s = {s[k]:.6g}: smallest singular value of the Jacobian "
                                 f"{sigma[k]:.3g} < {options.singularity_threshold:.3g}")
            Q[k] = q
            J_prev = J

        joint_path = JointPath.from_waypoints(Q, s)

        # Dense check of the fitted h(s) against the Cartesian spline, between the samples.
        m = options.checks_per_interval
        frac = np.arange(m + 1) / (m + 1)
        s_check = np.concatenate([(s[:-1, None] + frac * (s[1] - s[0])).ravel(), [1.0]])
        s_check = np.clip(s_check, 0.0, 1.0)
        h = joint_path.evaluate(s_check).h
        R_fk, p_fk = kin.poses(h)
        p_ref, rpy_ref = self.pose(s_check)
        R_ref = _rpy_to_matrices(rpy_ref)
        pos_err = np.linalg.norm(p_fk - p_ref, axis=1)
        rot_err = _rotation_angle(np.einsum("nba,nbc->nac", R_ref, R_fk))
        margin = np.minimum(h - lower, upper - h)
        kp, kr = int(np.argmax(pos_err)), int(np.argmax(rot_err))
        km, jm = np.unravel_index(int(np.argmin(margin)), margin.shape)
        if margin[km, jm] < 0:
            raise ValueError(f"the fitted joint path leaves the limits of joint {names[jm]!r} at "
                             f"s = {s_check[km]:.6g} ({h[km, jm]:.4f} rad)")
        if pos_err[kp] > options.position_tolerance:
            raise ValueError(f"the fitted joint path misses the Cartesian path by "
                             f"{pos_err[kp] * 1e3:.4g} mm at s = {s_check[kp]:.6g} (tolerance "
                             f"{options.position_tolerance * 1e3:.4g} mm); increase num_samples")
        if rot_err[kr] > options.orientation_tolerance:
            raise ValueError(f"the fitted joint path misses the Cartesian orientation by "
                             f"{math.degrees(rot_err[kr]):.4g} deg at s = {s_check[kr]:.6g} "
                             f"(tolerance {math.degrees(options.orientation_tolerance):.4g} deg); "
                             "increase num_samples")
        ks = int(np.argmin(sigma))
        Q.setflags(write=False)
        s.setflags(write=False)
        report = IkReport(
            num_samples=num_samples, s=s, q=Q,
            max_position_error=float(pos_err[kp]), s_max_position_error=float(s_check[kp]),
            max_orientation_error=float(rot_err[kr]), s_max_orientation_error=float(s_check[kr]),
            num_check_points=int(s_check.size),
            min_singular_value=float(sigma[ks]), s_min_singular_value=float(s[ks]),
            min_limit_margin=float(margin[km, jm]), limit_joint=names[jm],
            newton_iterations=total_iterations, num_fallback_solves=fallbacks,
            wall_time=time.perf_counter() - t_start)
        return joint_path, report

    # ------------------------------------------------------------------ bundled paths
    @classmethod
    def default_for(cls, robot_name: str) -> tuple["CartesianPath", np.ndarray]:
        """A bundled test path for a bundled robot, and the IK seed that selects its branch.

        The waypoints live in ``models/<name>/planning.yaml``: the FK of hand-picked joint
        configurations on one IK branch (then rounded), so they are reachable, away from
        singularities and joint limits.

        ``"m16ib"``: a Fig. 1-like sweep of the FANUC M-16iB/20's flange, about 1.5 m long, with
        0.28 m of height change, J1 spanning about 70 deg and the tool orientation turning by up
        to about 77 deg; elbow up, wrist not flipped, clear of singularities and joint limits.
        ``"puma560"``: a similar sweep in the PUMA 560's workspace, about 1.1 m long, J1 spanning
        80 deg, the orientation turning by up to about 80 deg.

        Returns:
            ``(path, q_seed)``: the :class:`CartesianPath` (world frame W, tool frame ``tool0``)
            and a joint configuration (n,), rad, for ``to_joint_path(robot, q_seed=q_seed)``.

        Raises:
            ValueError: an unknown robot name.
        """
        from drake_topt.robot._data import bundled_robot_data

        try:
            data = bundled_robot_data(robot_name).cartesian_path
        except ValueError:
            from drake_topt.robot import BUNDLED_MODELS

            raise ValueError(f"no default path for robot {robot_name!r}; choose one of "
                             f"{sorted(BUNDLED_MODELS)}") from None
        return cls(data.positions, data.rpy), data.q_seed


def _newton(kin, q0, R_target, p_target, options):
    """Newton's method on the tool pose; returns (q, iterations, converged)."""
    q = np.array(q0, dtype=float)
    for it in range(options.max_newton_iterations + 1):
        R, p = kin.pose(q)
        e_w = _log_so3(R_target @ R.T)
        e_v = p_target - p
        if (np.linalg.norm(e_v) <= options.ik_position_tolerance
                and np.linalg.norm(e_w) <= options.ik_orientation_tolerance):
            return q, it, bool(np.all(np.isfinite(q)))
        if it == options.max_newton_iterations:
            break
        J = kin.jacobian(q)
        err = np.concatenate([e_w, e_v])
        if J.shape[0] == J.shape[1]:
            try:
                dq = np.linalg.solve(J, err)
            except np.linalg.LinAlgError:
                dq = np.linalg.lstsq(J, err, rcond=None)[0]
        else:
            dq = np.linalg.lstsq(J, err, rcond=None)[0]
        step = np.max(np.abs(dq))
        if not np.isfinite(step):
            break
        if step > options.max_newton_step:
            dq *= options.max_newton_step / step
        q = q + dq
    return q, options.max_newton_iterations, False


def _drake_ik(robot, frame, q0, R_target, p_target, options):
    """Drake's InverseKinematics (joint limits on) from q0; returns (q, success)."""
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    plant = robot.plant
    ik = InverseKinematics(plant, with_joint_limits=True)
    tol = max(options.ik_position_tolerance, 1e-9)
    ik.AddPositionConstraint(frame, np.zeros(3), plant.world_frame(), p_target - tol,
                             p_target + tol)
    ik.AddOrientationConstraint(frame, RotationMatrix(), plant.world_frame(),
                                RotationMatrix(R_target), max(options.ik_orientation_tolerance, 1e-9))
    prog = ik.get_mutable_prog()
    q_var = ik.q()
    prog.AddQuadraticErrorCost(np.eye(q_var.size), q0, q_var)
    prog.SetInitialGuess(q_var, q0)
    result = Solve(prog)
    if not result.is_success():
        return np.asarray(q0, dtype=float), False
    return np.asarray(result.GetSolution(q_var), dtype=float), True

