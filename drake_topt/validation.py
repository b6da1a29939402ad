"""Validation of numeric arguments at the public boundary: one place, one policy.

Every function here raises ``ValueError`` (never ``TypeError``) and names the argument (``what``,
which may carry its unit, e.g. ``"control_period (s)"``) in the message. Booleans are refused
where a number is expected (``True`` is not ``1``), as are NaN and infinities, strings, ``None``
and complex numbers. Numpy scalars are accepted like the Python numbers they hold.

* :func:`integer`: an integer in ``[minimum, maximum]`` (a count, no unit).
* :func:`nonnegative`, :func:`positive`: a finite real number ``>= 0`` / ``> 0`` (the unit is the
  argument's own; pass it in ``what``).
* :func:`duration`: a time in seconds, finite and ``> 0`` (``>= 0`` with ``allow_zero``).
* :func:`real_array`: a number or a rectangular array of real numbers, as a float ndarray.

``np.asarray(value, float)`` takes ``True`` for 1.0, truncates complex numbers with a warning and
fails on strings, dicts or ragged lists with numpy's own message; :func:`real_array` refuses all of
them with a message that names the argument.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["integer", "nonnegative", "positive", "duration", "real_array"]


def _is_real(value) -> bool:
    """A real number (Python or numpy), not a boolean."""
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, numbers.Real)


def integer(value, what: str, *, minimum: int, maximum: int | None = None) -> int:
    """``value`` as an ``int``, if it is an integer (Python or numpy, not a boolean) with
    ``minimum <= value <= maximum`` (no upper bound for ``maximum=None``). Counts have no unit.

    Raises:
        ValueError: ``"{what} must be an integer >= {minimum}, got {value!r}"`` for non-integers
            (``2.0``, ``"2"``, ``True``) and values below ``minimum``;
            ``"{what} must be at most {maximum:,}, got {value:,}"`` above ``maximum``.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) \
            or value < minimum:
        raise ValueError(f"{what} must be an integer >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{what} must be at most {maximum:,}, got {value:,}")
    return int(value)


def _finite_real(value, what: str, *, allow_zero: bool) -> float:
    if not _is_real(value) or not math.isfinite(value) or value < 0 \
            or (value == 0 and not allow_zero):
        raise ValueError(f"{what} must be a finite number {'>=' if allow_zero else '>'} 0, "
                         f"got {value!r}")
    return float(value)


def nonnegative(value, what: str) -> float:
    """``value`` as a ``float``, if it is a finite real number ``>= 0`` (in the argument's own
    unit: name it in ``what``, e.g. ``"jerk_weight (lambda)"``).

    Raises:
        ValueError: ``"{what} must be a finite number >= 0, got {value!r}"`` for negative numbers,
            NaN, infinities, booleans and non-numbers.
    """
    return _finite_real(value, what, allow_zero=True)


def positive(value, what: str) -> float:
    """``value`` as a ``float``, if it is a finite real number ``> 0`` (in the argument's own
    unit: name it in ``what``, e.g. ``"cartesian_speed_limit (m/s)"``).

    Raises:
        ValueError: ``"{what} must be a finite number > 0, got {value!r}"`` for zero, negative
            numbers, NaN, infinities, booleans and non-numbers.
    """
    return _finite_real(value, what, allow_zero=False)


def duration(value, what: str, *, allow_zero: bool = False) -> float:
    """``value`` as a ``float`` time in seconds, if it is a finite real number ``> 0`` (``>= 0``
    with ``allow_zero``, e.g. a plant time step where 0 means continuous).

    Raises:
        ValueError: ``"{what} must be finite and > 0 s, got {value}"`` (``>= 0 s`` with
            ``allow_zero``) for out-of-range numbers, NaN and infinities; the same with
            ``{value!r}`` for booleans and non-numbers (``"5"``, ``None``).
    """
    ok = _is_real(value)
    if not (ok and math.isfinite(value) and (value > 0 or (allow_zero and value == 0))):
        shown = value if ok else repr(value)
        raise ValueError(f"{what} must be finite and {'>=' if allow_zero else '>'} 0 s, "
                         f"got {shown}")
    return float(value)


_KINDS = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "strings",
          "M": "dates", "m": "time spans", "V": "records", "O": "non-numbers"}
_NOT_REAL = (bool, np.bool_, str, bytes, complex, np.complexfloating)


def real_array(value, what: str) -> np.ndarray:
    """``value`` (a number or a rectangular array of numbers, in the argument's own unit) as a
    float ndarray of the same shape. Ranges (finite, positive) are the caller's to check.

    Raises:
        ValueError: naming ``what``, for None, strings, dicts, booleans, complex numbers, ragged
            sequences and other non-numbers.
    """
    if value is None or isinstance(value, (str, bytes, dict, set)):
        raise ValueError(f"{what} must be a number or an array of numbers, got {value!r}")
    try:
        if isinstance(value, (list, tuple)) and any(
                v is None or isinstance(v, _NOT_REAL)
                or (isinstance(v, np.ndarray) and v.dtype.kind not in "iuf")
                for v in np.asarray(value, dtype=object).ravel()):
            raise ValueError(f"{what} must hold real numbers only, got {value!r}")
        arr = np.asarray(value)
        if arr.dtype == object and not any(isinstance(v, _NOT_REAL) for v in arr.ravel()):
            arr = arr.astype(float)  # e.g. numbers of mixed Python and numpy types
    except (TypeError, ValueError) as e:
        if str(e).startswith(f"{what} must hold"):
            raise
        raise ValueError(f"{what} must be a number or a rectangular array of numbers, got "
                         f"{value!r}") from None
    if arr.dtype.kind not in "iuf":
        kind = _KINDS.get(arr.dtype.kind, str(arr.dtype))
        raise ValueError(f"{what} must be real numbers, got {kind}: {value!r}")
    return arr.astype(float)
