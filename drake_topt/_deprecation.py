"""Deprecation warnings in pydrake's style (:mod:`pydrake.common.deprecation`).

A deprecated name warns with a removal date, ``"... The deprecated code will be removed from
drake_topt on or after YYYY-MM-DD."``, as :func:`pydrake.common.deprecation._warn_deprecated`
does for Drake's own names (whose message names Drake, hence this module). The category derives
from pydrake's ``DrakeDeprecationWarning`` (itself a ``DeprecationWarning``), so pydrake's filter
applies: each message is shown once, and ``warnings.simplefilter("error",
DrakeDeprecationWarning)`` turns drake_topt's deprecations into errors along with Drake's.
"""

import re
import warnings

from pydrake.common.deprecation import DrakeDeprecationWarning

__all__ = ["DrakeToptDeprecationWarning", "warn_deprecated",
           "torque_midpoints_as_midpoint_rows"]

_DATE = re.compile(r"\d\d\d\d-\d\d-\d\d")


class DrakeToptDeprecationWarning(DrakeDeprecationWarning):
    """A drake_topt name or keyword that is deprecated (with its removal date)."""


def warn_deprecated(message: str, *, date: str, stacklevel: int = 2) -> None:
    """Warn that something is deprecated and will be removed on or after ``date``
    (``"YYYY-MM-DD"``); ``stacklevel`` as in :func:`warnings.warn` (2: the caller's caller)."""
    if not (isinstance(date, str) and _DATE.fullmatch(date)):
        raise ValueError(f"date must be 'YYYY-MM-DD', got {date!r}")
    warnings.warn(f"{message} The deprecated code will be removed from drake_topt on or after "
                  f"{date}.", category=DrakeToptDeprecationWarning, stacklevel=stacklevel + 1)


#: Removal date of the keyword ``torque_midpoints`` (of ``plan()`` and ``PlanOptions.replace``).
TORQUE_MIDPOINTS_REMOVAL = "2027-06-01"


def torque_midpoints_as_midpoint_rows(torque_midpoints, midpoint_rows, *, stacklevel: int = 2):
    """The value of ``midpoint_rows`` when the deprecated ``torque_midpoints`` (its old name) is
    given (not None): warns (``stacklevel`` as :func:`warnings.warn` 's, seen from the caller:
    2 points at the caller's caller); giving both names is a ``ValueError``."""
    if midpoint_rows is not None:
        raise ValueError("give midpoint_rows only (torque_midpoints is its deprecated name), "
                         "not both")
    warn_deprecated("torque_midpoints is deprecated; use midpoint_rows (the same option) "
                    "instead.", date=TORQUE_MIDPOINTS_REMOVAL, stacklevel=stacklevel + 1)
    return torque_midpoints
