"""Shapes of the acceleration-limit ramp of Section V: fractions of qdd_max along the path.

Dataclasses (no ``from __future__ import annotations``: ``pydrake.common.yaml`` reads the field
types), so a problem file selects one with a YAML tag, e.g. ``acceleration_ramp: !PowerRamp
{s_lo: 0.02, s_hi: 0.98, exponent: 0.333}``.

- :class:`LinearRamp` (the paper's): the limit rises linearly from 0 at s = 0 to qdd_max at s_lo
  and falls linearly to 0 at s = 1 from s_hi. Under it the path speed can leave rest only
  exponentially (q'' ~ h' s'' <= K s with b(0) = 0 gives b <= K s^2), so the traversal time of a
  rest-to-rest plan grows like log(N s_lo) with the grid size N.
- :class:`PowerRamp`: the fraction (s / s_lo)^p near the start and ((1 - s) / (1 - s_hi))^p near the
  end, 0 < p < 1. Then s'' ~ s^p, s' ~ s^((1 + p) / 2), and the time integral of 1 / s' converges:
  the traversal time converges as N grows, and the acceleration is still exactly zero at both
  ends. The default p = 1/2 converged fastest of those measured (``analysis/ramp_convergence.py``:
  on the bundled m16ib t_f changed by 0.3 % from N = 300 to 4800, p = 1/3 by 3.7 %, the linear
  ramp grew by 19 %).
"""

import dataclasses

import numpy as np

__all__ = ["LinearRamp", "PowerRamp", "ramp_from"]


def _check_window(s_lo, s_hi, what):
    try:
        s_lo, s_hi = float(s_lo), float(s_hi)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: s_lo and s_hi must be numbers, got {s_lo!r}, {s_hi!r}") from None
    if not (0.0 < s_lo < s_hi < 1.0):
        raise ValueError(f"{what} (s_lo, s_hi) must satisfy 0 < s_lo < s_hi < 1, got "
                         f"({s_lo}, {s_hi})")
    return s_lo, s_hi


@dataclasses.dataclass
class LinearRamp:
    """The paper's linear ramp (Section V). Validated on construction and by :meth:`validate`
    (which the planner calls, so a ramp filled in by the YAML loader is checked too)."""

    s_lo: float = 0.02  # path position where the limit reaches qdd_max (0 < s_lo < s_hi)
    s_hi: float = 0.98  # path position where the limit starts falling back to 0 (s_hi < 1)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        _check_window(self.s_lo, self.s_hi, "LinearRamp")

    def fraction(self, s) -> np.ndarray:
        """Fraction of qdd_max allowed at path positions ``s`` (K,), in [0, 1]."""
        s = np.asarray(s, float)
        return np.clip(np.minimum(s / self.s_lo, (1.0 - s) / (1.0 - self.s_hi)), 0.0, 1.0)


@dataclasses.dataclass
class PowerRamp:
    """A ramp (s / s_lo)^p whose rest-to-rest traversal time converges with the grid (p < 1)."""

    s_lo: float = 0.02  # path position where the limit reaches qdd_max
    s_hi: float = 0.98  # path position where the limit starts falling back to 0
    exponent: float = 0.5  # p, 0 < p < 1 (p = 1 is the linear ramp)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        _check_window(self.s_lo, self.s_hi, "PowerRamp")
        p = self.exponent
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not (0.0 < p < 1.0):
            raise ValueError(f"PowerRamp exponent must be in (0, 1) (1 is LinearRamp), got {p!r}")

    def fraction(self, s) -> np.ndarray:
        s = np.asarray(s, float)
        x = np.clip(np.minimum(s / self.s_lo, (1.0 - s) / (1.0 - self.s_hi)), 0.0, 1.0)
        return x ** self.exponent


def ramp_from(value):
    """A ramp object from ``None``, a ramp dataclass or the pair ``(s_lo, s_hi)`` (the linear ramp)."""
    if value is None:
        return None
    if hasattr(value, "fraction"):  # LinearRamp, PowerRamp or a user-written shape
        if hasattr(value, "validate"):
            value.validate()
        return value
    try:
        s_lo, s_hi = value
    except (TypeError, ValueError):
        raise ValueError("acceleration_ramp must be None, a LinearRamp or PowerRamp, or a pair "
                         f"(s_lo, s_hi) with 0 < s_lo < s_hi < 1; got {value!r}") from None
    return LinearRamp(*_check_window(s_lo, s_hi, "acceleration_ramp"))
