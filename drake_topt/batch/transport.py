"""What travels between the caller and the Dask workers: paths, results and errors as plain data.

pydrake 1.51 pickles neither ``PiecewisePolynomial`` nor ``PathParameterizedTrajectory`` (nor
``Polynomial``), and a ``MultibodyPlant`` should never travel at all. So:

- a path travels as its ``PiecewisePolynomial``'s breaks and coefficient array
  (:class:`PolynomialData`), rebuilt bit for bit on the worker;
- a :class:`~drake_topt.result.PlanResult` travels as its picklable fields (grid arrays, timings,
  verification, solver statistics, options) with its ``PiecewisePolynomial`` fields as
  :class:`PolynomialData`; ``trajectory``, the path composed with the time law, is rebuilt on the
  caller's side from the caller's own path and ``time_scaling`` (:func:`decode_result`);
- an exception travels as its class, message, attributes and the worker's traceback
  (:class:`ErrorData`): several of drake_topt's errors take keyword-only arguments, which plain
  exception pickling cannot restore.
"""

from __future__ import annotations

import dataclasses
import importlib
import pickle
import traceback

import numpy as np

__all__ = ["PolynomialData", "coefficients_of", "from_coefficients", "encode_path", "decode_path", "ResultData", "encode_result",
           "decode_result", "ErrorData", "encode_error", "decode_error"]


@dataclasses.dataclass(frozen=True, eq=False)
class PolynomialData:
    """A pydrake ``PiecewisePolynomial`` as data.

    Attributes:
        breaks: shape (K + 1,), the segment times (the trajectory's own parameter).
        coefficients: shape (K, rows, cols, d + 1): coefficient ``m`` of segment ``k``, entry
            ``(i, j)``, in powers of ``(t - breaks[k])`` as Drake stores them (d: highest degree).
    """

    breaks: np.ndarray
    coefficients: np.ndarray

    @classmethod
    def encode(cls, pp) -> "PolynomialData":
        if hasattr(pp, "_polynomials"):
            # pydrake binds PiecewisePolynomial::Serialize (what yaml_dump_typed writes) as the
            # attributes _breaks and _polynomials: one vectorized copy.
            return cls(np.array(pp._breaks, float), np.array(pp._polynomials, float))
        return cls(*coefficients_of(pp))

    def decode(self):
        """The ``PiecewisePolynomial`` (evaluates identically to the encoded one)."""
        from pydrake.trajectories import PiecewisePolynomial

        pp = PiecewisePolynomial()
        if not hasattr(pp, "_polynomials"):
            return from_coefficients(self.breaks, self.coefficients)
        pp._breaks = self.breaks
        pp._polynomials = self.coefficients
        return pp


def coefficients_of(pp):
    """``(breaks, coefficients)`` of a ``PiecewisePolynomial`` through its public accessors (one
    call per segment and entry; the slow route where pydrake lacks the Serialize attributes)."""
    num, rows, cols = pp.get_number_of_segments(), pp.rows(), pp.cols()
    polys = [[[pp.getPolynomial(k, i, j).GetCoefficients() for j in range(cols)]
              for i in range(rows)] for k in range(num)]
    degree = max(len(c) for seg in polys for row in seg for c in row) - 1
    coefficients = np.zeros((num, rows, cols, degree + 1))
    for k, seg in enumerate(polys):
        for i, row in enumerate(seg):
            for j, c in enumerate(row):
                coefficients[k, i, j, :len(c)] = c
    return np.asarray(pp.get_segment_times(), float), coefficients


def from_coefficients(breaks, coefficients):
    """The ``PiecewisePolynomial`` of :func:`coefficients_of`'s data, from ``Polynomial`` objects."""
    from pydrake.polynomial import Polynomial
    from pydrake.trajectories import PiecewisePolynomial

    num, rows, cols, _ = coefficients.shape
    matrices = []
    for k in range(num):
        m = np.empty((rows, cols), dtype=object)
        for i in range(rows):
            for j in range(cols):
                m[i, j] = Polynomial(coefficients[k, i, j])
        matrices.append(m)
    return PiecewisePolynomial(matrices, list(breaks))


def encode_path(path):
    """A :class:`~drake_topt.path.JointPath` (or a pydrake ``Trajectory`` of h) as data.

    Returns:
        ``(joint_path, data)``: the caller's ``JointPath`` (wrapped if a ``Trajectory`` was given;
        its trajectory is what the returned plan is composed with) and the picklable payload.

    Raises:
        ValueError: neither a ``JointPath`` nor a ``Trajectory``, or a trajectory that is neither a
            ``PiecewisePolynomial`` nor picklable by pydrake.
    """
    from pydrake.trajectories import PiecewisePolynomial, Trajectory

    from drake_topt.path import JointPath

    if isinstance(path, Trajectory):
        path = JointPath(path)
    if not isinstance(path, JointPath):
        raise ValueError(f"a path must be a drake_topt JointPath or a pydrake Trajectory, got "
                         f"{type(path).__name__}")
    traj = path.trajectory
    if isinstance(traj, PiecewisePolynomial):
        return path, PolynomialData.encode(traj)
    try:
        return path, pickle.dumps(traj)
    except (TypeError, pickle.PicklingError, RuntimeError):
        raise ValueError(f"the path's {type(traj).__name__} cannot travel to a worker: pydrake "
                         "does not pickle it; give a PiecewisePolynomial path (e.g. "
                         "JointPath.from_waypoints)") from None


def decode_path(data):
    """The worker's ``JointPath`` from :func:`encode_path`'s payload."""
    from drake_topt.path import JointPath

    traj = data.decode() if isinstance(data, PolynomialData) else pickle.loads(data)
    return JointPath(traj)


@dataclasses.dataclass(frozen=True, eq=False)
class ResultData:
    """A :class:`~drake_topt.result.PlanResult` without its plant-free but unpicklable parts.

    Attributes:
        fields: the result's fields by name, ``PiecewisePolynomial`` values as
            :class:`PolynomialData`, ``trajectory`` and ``path`` left out (rebuilt by :func:`decode_result`).
    """

    fields: dict


def encode_result(result) -> ResultData:
    """The compact form of a plan for the trip back to the caller.

    Raises:
        TypeError: the result's ``trajectory`` is not the path composed with ``time_scaling`` (a
            ``PathParameterizedTrajectory``), so it could not be rebuilt on the caller's side.
    """
    from pydrake.trajectories import PathParameterizedTrajectory, PiecewisePolynomial

    if not isinstance(result.trajectory, PathParameterizedTrajectory):
        raise TypeError(f"PlanResult.trajectory is a {type(result.trajectory).__name__}, not the "
                        "PathParameterizedTrajectory that decode_result rebuilds")
    fields = {}
    for f in dataclasses.fields(result):
        if f.name in ("trajectory", "path"):
            continue
        value = getattr(result, f.name)
        fields[f.name] = PolynomialData.encode(value) if isinstance(value, PiecewisePolynomial) \
            else value
    return ResultData(fields)


def decode_result(data: ResultData, path):
    """The caller's :class:`~drake_topt.result.PlanResult`: ``trajectory`` = the caller's
    ``path`` (a ``JointPath``) composed with the decoded time law u(t)."""
    from pydrake.trajectories import PathParameterizedTrajectory

    from drake_topt.result import PlanResult

    fields = {k: v.decode() if isinstance(v, PolynomialData) else v
              for k, v in data.fields.items()}
    fields["trajectory"] = PathParameterizedTrajectory(path.trajectory, fields["time_scaling"])
    fields["path"] = path
    return PlanResult(**fields)


@dataclasses.dataclass(frozen=True)
class ErrorData:
    """An exception as data.

    Attributes:
        module, qualname: where its class lives.
        message: ``str(error)``.
        attributes: its instance attributes (e.g. ``s``, ``joint``, ``constraint``), those that
            pickle; a ``PlanResult`` attribute travels as :class:`ResultData`.
        traceback: the worker-side traceback text.
    """

    module: str
    qualname: str
    message: str
    attributes: dict
    traceback: str


def encode_error(error: BaseException) -> ErrorData:
    from drake_topt.result import PlanResult

    attributes = {}
    for key, value in vars(error).items():
        if isinstance(value, PlanResult):
            try:
                attributes[key] = encode_result(value)
            except TypeError:
                pass
            continue
        try:
            pickle.dumps(value)
        except Exception:  # noqa: BLE001 - an attribute that cannot travel is left behind
            continue
        attributes[key] = value
    cls = type(error)
    return ErrorData(cls.__module__, cls.__qualname__, str(error), attributes,
                     "".join(traceback.format_exception(cls, error, error.__traceback__)))


def decode_error(data: ErrorData, path=None) -> BaseException:
    """The exception of its original class (``RuntimeError`` when that class cannot be imported
    here), with its attributes and ``remote_traceback``; ``path`` rebuilds a ``result`` attribute.
    """
    try:
        cls = importlib.import_module(data.module)
        for part in data.qualname.split("."):
            cls = getattr(cls, part)
        if not (isinstance(cls, type) and issubclass(cls, BaseException)):
            raise TypeError(data.qualname)
        error = cls.__new__(cls)
        BaseException.__init__(error, data.message)
    except Exception:  # noqa: BLE001 - a class the caller does not have
        error = RuntimeError(f"{data.module}.{data.qualname}: {data.message}")
    for key, value in data.attributes.items():
        if isinstance(value, ResultData):
            value = decode_result(value, path) if path is not None else None
        try:
            setattr(error, key, value)
        except AttributeError:
            pass
    error.remote_traceback = data.traceback
    return error
