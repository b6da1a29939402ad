"""The setpoint stream a robot controller receives: the plan at exactly t_k = k * period.

A controller takes the motion as setpoints at its own period (1 ms Franka, 4 ms KUKA RSI and ABB
EGM, 2-8 ms UR, or a densified ``trajectory_msgs/JointTrajectory`` for ROS 2's
``joint_trajectory_controller``). This module samples a :class:`~drake_topt.result.PlanResult`
there, checks those samples, and writes them in the forms controllers take.

**The samples** (:func:`sample`): t_k = k * period, k = 0, 1, ..., with q, q', q'' and the torque
of the complete model (1) of the returned motion at exactly those times
(:func:`~drake_topt.verification.motion_at`; link side, N m, and tau / r on the motor side when the
robot has gears). The period is a whole number of nanoseconds (the resolution of
``builtin_interfaces/Duration``) and the times are computed from integer nanoseconds, so
``time_from_start`` is exact and t_k is the double nearest to k * period.

**The end.** A plan that ends at rest (every joint velocity at t_f below :data:`REST_SPEED`) is
padded to a whole number of periods: its last sample, at the first K * period >= t_f (to 1e-6 of
a period), holds q(t_f) at rest, with zero velocity and acceleration and the *static* holding
torque :func:`~drake_topt.path_dynamics.static_torque` (gravity; at rest the Coulomb term of (1)
is Fc sgn(0) = 0: static friction can only help to hold, so gravity is what the drives supply). A
controller that is handed the stream thus ends on a setpoint at rest, on its own period (ROS 2's
``joint_trajectory_controller`` refuses a trajectory whose last point moves unless told
otherwise). A plan that ends moving (``s_dot_end > 0``) has its last sample at t_f exactly, which
is then not a multiple of the period: the stream stops where the plan does.

**The check** (:func:`verify_stream`, a :class:`StreamCheck`):

- every constraint family of the plan measures itself on the stream's samples (a
  :class:`~drake_topt.verification.DenseMotion` of exactly those samples, the hold sample
  included: a rate family, e.g. ``TorqueRateLimits``, sees the step from the motion's torque at
  t_f, where a time-optimal plan still decelerates, to the holding torque within one period);
- the finite differences a controller forms from the setpoints: velocity (q_{k+1} - q_k) / dt_k
  against the :class:`~drake_topt.constraints.velocity.VelocityLimits` of the plan, acceleration
  (v_{k+1} - v_k) / dt_k against its :class:`~drake_topt.constraints.acceleration.
  AccelerationLimits` (dt_k = period, except the last interval of a plan that ends moving). An
  acceleration ramp makes the limit vary along the path: an interval is held to the larger of the
  family's dense band (``AccelerationLimits.dense_limit``) at its two samples. The plan keeps q''
  within the band at every instant, and the band rises or falls monotonically between a path end
  and its plateau, so the interval's mean q'' (which the difference is) lies within the larger
  end value; the band of one end sample would refuse every stream of a plan that rides the ramp
  (1.4 % over at 1 ms for the m16ib along the README's three waypoints under ``PAPER_SMOOTH``,
  N = 300, where the ramp grows 1.4 % per millisecond). A family without ``dense_limit`` is held
  to its flat ``qdd_max``;
- the finite-difference jerk (a_{k+1} - a_k) / dt_k, a figure (rad/s^3): there is no jerk limit
  in the plan, and at a rest end the acceleration steps to zero within one period, so this peak
  grows as 1 / period (what a controller that refuses jumps in the differences, e.g. Franka's,
  sees first).

``passed``: every check within 1 + ``verify_tolerance`` of the plan. :func:`sample` with a period
(and so every export) *refuses* the stream, with a ``ValueError`` naming the period, the worst
ratio, the joint and the time, when a finite difference exceeds 1 + tolerance. (A finite
difference of exact samples is a mean of the derivative over its interval, so under limits that do
not vary along the path it cannot exceed what the motion itself reaches: it is refused when the
motion breaks its limits between the plan's verification samples, or when the plan failed its
verification, e.g. one made with ``repair=False``.)

**The exports** (:func:`write_trajectory`, by suffix): ``.csv`` (units in the column names),
``.npz`` (the arrays by name, ``joint_names``, ``period``), ``.json`` and ``.yaml`` (the fields of
ROS 2's ``trajectory_msgs/JointTrajectory``: ``joint_names`` and ``points``, each a
``JointTrajectoryPoint`` with ``positions``, ``velocities``, ``accelerations``, ``effort`` (the link
torque, N m; ``joint_trajectory_controller`` refuses efforts unless it commands them) and
``time_from_start`` {``sec``, ``nanosec``}; no ``header``: a zero stamp, start on arrival),
readable with nothing but a JSON or YAML parser and loaded into a message with
``rosidl_runtime_py.set_message_fields``. Floats are
written in their shortest round-trip form, so the JSON, YAML and npz files load back into the very
numbers; the CSV keeps 9 significant digits (as ``write_csv`` always has).
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from pathlib import Path

import numpy as np

from drake_topt.constraints.base import failing, holds, severity

__all__ = ["DEFAULT_PERIOD", "FORMATS", "MAX_SAMPLES", "REST_SPEED", "StreamCheck",
           "period_ns", "check_period", "export_format", "sample", "verify_stream",
           "write_trajectory", "write_csv", "joint_trajectory", "csv_columns"]

#: The default stream period, s (1 kHz).
DEFAULT_PERIOD = 1e-3
#: The most samples a stream may have (1000 s at 1 kHz; each sample costs a few hundred bytes).
MAX_SAMPLES = 1_000_000
#: A plan ends at rest when every joint velocity at t_f is at most this, rad/s (the time law gives
#: about 1e-17 rad/s at a rest end).
REST_SPEED = 1e-9
#: The export formats, by file suffix.
FORMATS = (".csv", ".npz", ".json", ".yaml", ".yml")

_NS = 1_000_000_000
#: A t_f this close (in periods) after a multiple of the period counts as on it.
_SLACK = 1e-6


# --------------------------------------------------------------------------------- the period
def period_ns(period, what: str = "period") -> int:
    """``period`` (s) as a whole number of nanoseconds, after checking the value alone: a real
    number, finite, > 0 and a whole number of nanoseconds (``builtin_interfaces/Duration``'s
    resolution, to 1e-9 relative).

    Raises:
        ValueError: naming ``what`` and the value.
    """
    if isinstance(period, bool) or not isinstance(period, numbers.Real) \
            or not math.isfinite(period) or period <= 0:
        raise ValueError(f"{what} must be a finite number of seconds > 0, got {period!r}")
    period = float(period)
    ns = round(period * _NS)
    if ns < 1 or abs(period * _NS - ns) > 1e-9 * ns:
        raise ValueError(f"{what} = {period!r} s is not a whole number of nanoseconds (the "
                         "resolution of a controller's time stamps, builtin_interfaces/Duration)")
    return ns


def check_period(period, traversal_time: float, what: str = "period") -> int:
    """:func:`period_ns`, and the period against the plan: at most its traversal time (a longer
    one gives a stream of a single interval) and giving at most :data:`MAX_SAMPLES` samples.

    Raises:
        ValueError: naming ``what`` and the value.
    """
    ns = period_ns(period, what)
    if ns > round(traversal_time * _NS):
        raise ValueError(f"{what} = {period:g} s is longer than the plan's traversal time "
                         f"{traversal_time:.6g} s: such a stream has a single interval")
    count = int(traversal_time * _NS // ns) + 2
    if count > MAX_SAMPLES:
        raise ValueError(f"{what} = {period:g} s gives {count} samples over the "
                         f"{traversal_time:.6g} s plan, more than {MAX_SAMPLES}; use a longer "
                         f"{what}")
    return ns


def export_format(path) -> str:
    """The export format of ``path``: its suffix, lower case, one of :data:`FORMATS`.

    Raises:
        ValueError: another suffix (listing the formats).
    """
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"cannot tell the format of {str(path)!r} from its suffix "
                         f"{Path(path).suffix!r}: use one of {', '.join(FORMATS)}")
    return suffix


# --------------------------------------------------------------------------------- the record
@dataclasses.dataclass(frozen=True, eq=False)
class StreamCheck:
    """The check of a plan's setpoint stream at one period (see the module docstring).

    Attributes:
        period: s.
        num_samples: samples of the stream.
        t_end: time of the last sample, s (K * period >= t_f after a rest end, else t_f).
        rest_end: whether the last sample is the hold at rest that pads a rest end.
        checks: family name -> :class:`~drake_topt.constraints.base.LimitCheck` of that family
            measured on the stream's samples.
        finite_differences: ``"<family>_fd"`` (``velocity_fd``, ``acceleration_fd``) ->
            :class:`~drake_topt.constraints.base.LimitCheck` of the finite differences against
            that family's limits (``t``, ``s`` those of the interval's first sample); empty
            without velocity and acceleration families.
        peak_jerk_fd: max over intervals and joints of |a_{k+1} - a_k| / dt_k, rad/s^3, with
            the time of the interval's first sample ``peak_jerk_fd_t`` (s) and its joint
            ``peak_jerk_fd_joint``.
        tolerance: the plan's ``verify_tolerance``.
        passed: every check and finite difference within ``1 + tolerance``.
    """

    period: float
    num_samples: int
    t_end: float
    rest_end: bool
    checks: dict
    finite_differences: dict
    peak_jerk_fd: float
    peak_jerk_fd_t: float
    peak_jerk_fd_joint: str
    tolerance: float
    passed: bool

    def all_checks(self) -> list:
        """The family checks and the finite-difference checks."""
        return list(self.checks.values()) + list(self.finite_differences.values())

    @property
    def worst(self):
        """The :class:`~drake_topt.constraints.base.LimitCheck` with the largest ratio (None
        without any)."""
        checks = self.all_checks()
        return max(checks, key=severity) if checks else None

    def failures(self) -> list:
        """The checks over ``1 + tolerance`` (a NaN one too), worst first."""
        return failing(self.all_checks(), self.tolerance)

    def as_dict(self) -> dict:
        """JSON-ready, units in the keys."""
        return {"passed": self.passed, "tolerance": self.tolerance, "period_s": self.period,
                "num_samples": self.num_samples, "t_end_s": self.t_end,
                "rest_end": self.rest_end,
                "checks": {k: v.as_dict() for k, v in self.checks.items()},
                "finite_differences": {k: v.as_dict() for k, v in self.finite_differences.items()},
                "peak_jerk_fd_rad_per_s3": self.peak_jerk_fd,
                "peak_jerk_fd_t_s": self.peak_jerk_fd_t, "peak_jerk_fd_joint": self.peak_jerk_fd_joint}

    def __repr__(self):
        worst = self.worst
        what = "" if worst is None else f", worst {worst.name} {worst.max_ratio:.5f}"
        return (f"StreamCheck({'passed' if self.passed else 'FAILED'} at {self.period:g} s, "
                f"{self.num_samples} samples{what}, peak jerk (differences) "
                f"{self.peak_jerk_fd:.4g} rad/s^3)")


# --------------------------------------------------------------------------------- sampling
@dataclasses.dataclass(frozen=True, eq=False)
class _Stream:
    """The samples of one stream: integer times, the motion there, whether a rest end is padded."""

    period_ns: int
    t_ns: np.ndarray
    motion: object  # DenseMotion
    rest_end: bool

    @property
    def dt(self) -> np.ndarray:
        return np.diff(self.t_ns) / _NS


def _needs(result, what):
    if result.robot is None or result.path is None:
        raise ValueError(f"{what} needs the plan's robot and path (PlanResult.robot and .path), "
                         "which this PlanResult does not carry")


def _stream(result, period) -> _Stream:
    """The stream's samples at ``period`` (checked), the hold sample of a rest end included;
    made once per result and period (the check and every export share it)."""
    _needs(result, "a stream")
    ns = check_period(period, float(result.traversal_time))
    cache = result.__dict__.setdefault("_streams", {})
    if ns not in cache:
        cache[ns] = _make_stream(result, ns)
    return cache[ns]


def _make_stream(result, ns) -> _Stream:
    from drake_topt.path_dynamics import static_torque
    from drake_topt.verification import DenseMotion, motion_at

    t_f = float(result.traversal_time)
    t_f_ns = t_f * _NS
    # Samples inside the motion: k * period < t_f, with 1e-6 of a period of slack, so that a t_f
    # on a multiple of the period (up to rounding) is not sampled twice.
    inner = int(math.ceil(t_f_ns / ns - _SLACK))
    t_ns = np.arange(inner, dtype=np.int64) * ns
    times = np.append(t_ns / _NS, t_f)
    m = motion_at(result.robot, result.trajectory, result.time_scaling, result.path, times)
    rest = bool(np.max(np.abs(m.v[-1])) <= REST_SPEED)
    q, v, vdot, tau, sign = m.q, m.v.copy(), m.vdot.copy(), m.tau.copy(), m.coulomb_sign.copy()
    jerk = None if m.jerk is None else m.jerk.copy()
    s = m.s.copy()
    if rest:  # the hold at rest, on the first multiple of the period at or after t_f
        t_ns = np.append(t_ns, inner * ns)
        v[-1], vdot[-1], sign[-1] = 0.0, 0.0, 0.0
        if jerk is not None:
            jerk[-1] = 0.0
        tau[-1] = static_torque(result.robot, q[-1])[0]
        times = t_ns / _NS
    else:  # ends moving: the last sample at t_f exactly
        t_ns = np.append(t_ns, max(round(t_f_ns), int(t_ns[-1]) + 1 if t_ns.size else 1))
        times = np.append(t_ns[:-1] / _NS, t_f)
    motion = DenseMotion(times, s, q, v, vdot, tau, sign, np.zeros(0, dtype=int), jerk)
    return _Stream(ns, t_ns, motion, rest)


def _as_dict(result, st: _Stream) -> dict:
    m = st.motion  # copies: the stream is shared by later calls
    data = {"t": m.t.copy(), "t_ns": st.t_ns.copy(), "q": m.q.copy(), "qd": m.v.copy(),
            "qdd": m.vdot.copy(), "tau": m.tau.copy()}
    if result.robot.has_gears:
        data["motor_tau"] = m.tau / np.asarray(result.robot.gear_ratio, float)
    return data


def _uniform(result, num) -> dict:
    """``num`` uniform samples over [0, t_f] (both ends), not a stream: no padding, no check."""
    if isinstance(num, bool) or not isinstance(num, numbers.Integral) or num < 2:
        raise ValueError(f"num must be an integer >= 2, got {num!r}")
    _needs(result, "samples")
    t = np.linspace(0.0, result.traversal_time, int(num))
    from drake_topt.verification import motion_at

    m = motion_at(result.robot, result.trajectory, result.time_scaling, result.path, t)
    data = {"t": t, "q": m.q, "qd": m.v, "qdd": m.vdot, "tau": m.tau}
    if result.robot.has_gears:
        data["motor_tau"] = m.tau / np.asarray(result.robot.gear_ratio, float)
    return data


def sample(result, period=None, *, num=None, dt=None) -> dict:
    """The plan's setpoint stream at ``period`` s (see the module docstring).

    Returns:
        dict of arrays: ``t`` (K,) s, exactly k * period (the last one t_f for a plan that ends
        moving); ``t_ns`` (K,) the same in integer nanoseconds; ``q``, ``qd``, ``qdd`` (K, n) rad,
        rad/s, rad/s^2; ``tau`` (K, n) N m link side, the torque of (1) of the motion (the static
        holding torque on the hold sample); ``motor_tau`` (K, n) N m motor side, tau / gear
        ratio, only when ``result.robot.has_gears``.

    ``dt`` is an alias of ``period``. ``num=K`` (the old form, e.g. for plots) gives K uniform
    samples over [0, t_f] instead, with the same keys but ``t_ns``, not padded and not checked;
    without any argument, ``num = 4 N``.

    Raises:
        ValueError: a bad period (naming ``period``), or a finite difference of the stream above
            1 + ``verify_tolerance`` of its limit (naming the period, the ratio, the joint and
            the time).
    """
    if dt is not None:
        if period is not None:
            raise ValueError("give period or its alias dt, not both")
        period = dt
    if period is None:
        if num is None:
            num = 4 * result.num_points
        return _uniform(result, num)
    if num is not None:
        raise ValueError("give period (the stream) or num (uniform samples), not both")
    st = _stream(result, period)
    _refuse(result, st, _finite_differences(result, st)[0])
    return _as_dict(result, st)


def _tolerance(result) -> float:
    return float((result.options or {}).get("verify_tolerance", 1e-3))


def _refuse(result, st, fd) -> None:
    tol = _tolerance(result)
    bad = failing(fd.values(), tol)
    if not bad:
        return
    c = bad[0]
    what = c.name[:-3] if c.name.endswith("_fd") else c.name
    cause = ("the plan itself failed its verification" if not result.verification.passed else
             "the motion goes beyond that limit between the plan's verification samples")
    raise ValueError(
        f"period = {st.period_ns / _NS:g} s is refused: the stream's finite-difference {what} "
        f"reaches {c.max_ratio:.6g} of its limit, above 1 + verify_tolerance = {1.0 + tol:g}, on "
        f"joint {c.joint!r} at t = {c.t:.6g} s ({c.value:.6g} against {c.limit:.6g} {c.unit}); "
        f"{cause} (result.verify_stream(period) reports every check)")


def _finite_differences(result, st: _Stream):
    """(finite-difference checks by name, (peak jerk, t, joint)) of a stream."""
    from drake_topt.constraints.acceleration import AccelerationLimits
    from drake_topt.constraints.base import band_check
    from drake_topt.constraints.velocity import VelocityLimits

    m = st.motion
    names = list(result.joint_names)
    dt = st.dt[:, None]
    s0, t0 = m.s[:-1], m.t[:-1]
    checks = {}
    velocity = acceleration = None
    for fam in result.constraints:
        if isinstance(fam, VelocityLimits) and not fam.unlimited:
            if velocity is None:
                velocity = np.diff(m.q, axis=0) / dt
            checks[f"{fam.name}_fd"] = band_check(f"{fam.name}_fd", velocity, fam.lower,
                                                  fam.upper, s0, t0, names, "rad/s")
        elif isinstance(fam, AccelerationLimits):
            if acceleration is None:
                acceleration = np.diff(m.v, axis=0) / dt
            band = getattr(fam, "dense_limit", None)
            if band is not None:
                limit = band(m.s)
                limit = np.maximum(limit[:-1], limit[1:])
            else:
                limit = np.asarray(fam.qdd_max, float)
            checks[f"{fam.name}_fd"] = band_check(f"{fam.name}_fd", acceleration, -limit, limit,
                                                  s0, t0, names, "rad/s^2")
    jerk_fd = np.diff(m.vdot, axis=0) / dt
    jerk_limit = next((f for f in result.constraints if getattr(f, "name", "") == "jerk_limit"
                       and hasattr(f, "jerk")), None)
    if jerk_limit is not None:
        # The controller's view: the differences of the accelerations streamed, and the third
        # differences of the positions streamed (Franka's check), where three steps are equal.
        checks["jerk_limit_fd"] = band_check("jerk_limit_fd", jerk_fd, -jerk_limit.jerk,
                                             jerk_limit.jerk, s0, t0, names, "rad/s^3")
        even = np.flatnonzero(np.abs(st.dt[2:] - st.dt[:-2]) + np.abs(st.dt[1:-1] - st.dt[:-2])
                              <= 1e-9 * st.dt[:-2])
        if even.size:
            third = np.diff(m.q, n=3, axis=0)[even] / st.dt[even, None] ** 3
            checks["jerk_limit_fd3"] = band_check("jerk_limit_fd3", third, -jerk_limit.jerk,
                                                  jerk_limit.jerk, m.s[even + 1], m.t[even + 1],
                                                  names, "rad/s^3")
    jerk = np.abs(jerk_fd)
    k, j = np.unravel_index(int(np.argmax(jerk)), jerk.shape)
    return checks, (float(jerk[k, j]), float(t0[k]), names[j])


def verify_stream(result, period) -> StreamCheck:
    """The :class:`StreamCheck` of the plan's stream at ``period`` s (does not refuse: a failing
    stream is reported with ``passed`` False).

    Raises:
        ValueError: a bad period (naming ``period``).
    """
    st = _stream(result, period)
    checks = {}
    for fam in result.constraints:
        check = fam.measure(st.motion)
        if check is not None:
            checks[check.name] = check
    fd, (jerk, jerk_t, jerk_joint) = _finite_differences(result, st)
    tol = _tolerance(result)
    passed = all(holds(c, tol) for c in [*checks.values(), *fd.values()])
    return StreamCheck(period=st.period_ns / _NS, num_samples=int(st.t_ns.size),
                       t_end=float(st.motion.t[-1]), rest_end=st.rest_end, checks=checks,
                       finite_differences=fd, peak_jerk_fd=jerk, peak_jerk_fd_t=jerk_t,
                       peak_jerk_fd_joint=jerk_joint, tolerance=tol, passed=passed)


# --------------------------------------------------------------------------------- exports
def csv_columns(joint_names, geared: bool) -> list:
    """The CSV header: ``t [s]``, then per joint q, qd, qdd, tau (and tau_motor when geared)."""
    names = list(joint_names)
    columns = (["t [s]"] + [f"q_{j} [rad]" for j in names] + [f"qd_{j} [rad/s]" for j in names]
               + [f"qdd_{j} [rad/s^2]" for j in names] + [f"tau_{j} [N m]" for j in names])
    if geared:
        columns += [f"tau_motor_{j} [N m motor side]" for j in names]
    return columns


def _write_csv(path, data, joint_names) -> None:
    geared = "motor_tau" in data
    table = [data["t"], data["q"], data["qd"], data["qdd"], data["tau"]]
    if geared:
        table.append(data["motor_tau"])
    np.savetxt(path, np.column_stack(table), delimiter=",",
               header=",".join(csv_columns(joint_names, geared)), comments="", fmt="%.9g")


def write_csv(result, path, period=DEFAULT_PERIOD) -> Path:
    """The stream at ``period`` as CSV (whatever the suffix of ``path``)."""
    path = Path(path)
    _write_csv(path, sample(result, period), result.joint_names)
    return path


def _write_npz(path, data, joint_names, ns) -> None:
    with open(path, "wb") as f:  # np.savez would append ".npz" to another name
        np.savez(f, **data, joint_names=np.array(list(joint_names), dtype=str),
                 period=np.float64(ns / _NS))


def _yaml_float(x: float) -> str:
    """A float as YAML 1.1 (PyYAML) and 1.2 read it back exactly: Python's shortest round-trip
    form with a '.' in the mantissa (PyYAML reads ``1e-05`` as a string)."""
    text = repr(x)
    if "e" in text and "." not in text:
        text = text.replace("e", ".0e")
    return text


def _finite(data) -> None:
    for key in ("q", "qd", "qdd", "tau"):
        if not np.all(np.isfinite(data[key])):
            raise ValueError(f"the stream's {key} is not finite; it cannot be exported")


def joint_trajectory(data, joint_names) -> dict:
    """A ``trajectory_msgs/JointTrajectory`` as plain data (``joint_names``, ``points``) from
    :func:`sample`'s dict (the ``effort`` of each point is the link torque, N m)."""
    t_ns = np.asarray(data["t_ns"], np.int64)
    points = []
    for k in range(t_ns.size):
        points.append({"positions": data["q"][k].tolist(), "velocities": data["qd"][k].tolist(),
                       "accelerations": data["qdd"][k].tolist(),
                       "effort": data["tau"][k].tolist(),
                       "time_from_start": {"sec": int(t_ns[k] // _NS),
                                           "nanosec": int(t_ns[k] % _NS)}})
    return {"joint_names": [str(j) for j in joint_names], "points": points}


_POINT_FIELDS = (("positions", "q"), ("velocities", "qd"), ("accelerations", "qdd"),
                 ("effort", "tau"))


def _write_json(path, data, joint_names) -> None:
    """One point per line; floats in Python's shortest round-trip form (what ``json`` writes;
    the values are finite)."""
    t_ns = np.asarray(data["t_ns"], np.int64)
    rows = {key: [", ".join(map(repr, row)) for row in np.asarray(data[key]).tolist()]
            for _, key in _POINT_FIELDS}
    lines = []
    for k in range(t_ns.size):
        fields = ", ".join(f'"{name}": [{rows[key][k]}]' for name, key in _POINT_FIELDS)
        lines.append(f'    {{{fields}, "time_from_start": {{"sec": {int(t_ns[k] // _NS)}, '
                     f'"nanosec": {int(t_ns[k] % _NS)}}}}}')
    with open(path, "w") as f:
        f.write('{\n  "joint_names": ' + json.dumps([str(j) for j in joint_names]) + ',\n')
        f.write('  "points": [\n' + ",\n".join(lines) + "\n  ]\n}\n")


def _write_yaml(path, data, joint_names, ns) -> None:
    """Written directly, one flow-style point per line (PyYAML's emitter takes seconds for a
    10,000-point stream); any YAML parser reads it back exactly."""
    t_ns = np.asarray(data["t_ns"], np.int64)
    yf = _yaml_float
    rows = {key: [", ".join(map(yf, row)) for row in np.asarray(data[key]).tolist()]
            for _, key in _POINT_FIELDS}
    lines = [f"# trajectory_msgs/JointTrajectory, {t_ns.size} points every {ns / _NS:g} s "
             "(drake_topt); rad, rad/s, rad/s^2, effort N m link side",
             "joint_names: [" + ", ".join(json.dumps(str(j)) for j in joint_names) + "]",
             "points:"]
    for k in range(t_ns.size):
        fields = ", ".join(f"{name}: [{rows[key][k]}]" for name, key in _POINT_FIELDS)
        lines.append(f"- {{{fields}, time_from_start: {{sec: {int(t_ns[k] // _NS)}, "
                     f"nanosec: {int(t_ns[k] % _NS)}}}}}")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def write_trajectory(result, path, period=DEFAULT_PERIOD) -> Path:
    """The plan's stream at ``period`` s written to ``path``, the format chosen by its suffix
    (:data:`FORMATS`; see the module docstring).

    Raises:
        ValueError: an unknown suffix (listing the formats), a bad period, or a stream refused by
            :func:`sample`.
    """
    path = Path(path)
    suffix = export_format(path)
    data = sample(result, period)
    _finite(data)
    ns = period_ns(period)
    if suffix == ".csv":
        _write_csv(path, data, result.joint_names)
    elif suffix == ".npz":
        _write_npz(path, data, result.joint_names, ns)
    elif suffix == ".json":
        _write_json(path, data, result.joint_names)
    else:
        _write_yaml(path, data, result.joint_names, ns)
    return path
