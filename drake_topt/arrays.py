"""Numeric arguments at the public boundary: real numbers only, with the argument named.

``np.asarray(value, float)`` takes ``True`` for 1.0, truncates complex numbers with a warning and
fails on strings, dicts or ragged lists with numpy's own message; :func:`real_array` refuses all of
them with a message that names the argument.
"""

from __future__ import annotations

import numpy as np

__all__ = ["real_array"]

_KINDS = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "strings",
          "M": "dates", "m": "time spans", "V": "records", "O": "non-numbers"}
_NOT_REAL = (bool, np.bool_, str, bytes, complex, np.complexfloating)


def real_array(value, what: str) -> np.ndarray:
    """``value`` (a number or a rectangular array of numbers) as a float ndarray.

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
