"""drake_topt.validation: one policy for numbers, arrays and times (ValueError naming the
argument; booleans, NaN, infinities, strings and None refused; numpy scalars accepted)."""

import re

import numpy as np
import pytest

from drake_topt import validation
from drake_topt.constraints.base import positive_number
from drake_topt.validation import duration, integer, nonnegative, positive, real_array

NOT_NUMBERS = [True, False, np.bool_(True), "1", b"1", None, 1j, [1.0], {}]


# ------------------------------------------------------------------------------ integer
@pytest.mark.parametrize("value", [4, 10, 10**6, np.int64(7), np.int8(4), np.uint16(5)])
def test_integer_accepts_integers_in_range(value):
    out = integer(value, "num_points", minimum=4, maximum=10**6)
    assert out == value and type(out) is int


@pytest.mark.parametrize("value", [3, -1, 4.0, 5.5, float("nan"), float("inf"), np.float64(5.0),
                                   *NOT_NUMBERS])
def test_integer_refuses_non_integers_and_values_below_minimum(value):
    with pytest.raises(ValueError, match=re.escape(
            f"num_points must be an integer >= 4, got {value!r}")):
        integer(value, "num_points", minimum=4)


def test_integer_maximum_is_optional_and_inclusive():
    assert integer(10**9, "verify_samples", minimum=1) == 10**9
    assert integer(0, "max_repair_rounds", minimum=0) == 0
    assert integer(1_000_000, "num_points", minimum=4, maximum=1_000_000) == 1_000_000
    with pytest.raises(ValueError, match="^num_points must be at most 1,000,000, got 1,000,001$"):
        integer(1_000_001, "num_points", minimum=4, maximum=1_000_000)
    with pytest.raises(ValueError, match="got 2,000,000$"):
        integer(np.int64(2_000_000), "num_points", minimum=4, maximum=1_000_000)


# ------------------------------------------------------------------------------ real numbers
@pytest.mark.parametrize("value", [0, 0.0, 1, 2.5, 1e300, np.float64(0.25), np.float32(3.0),
                                   np.int64(2)])
def test_nonnegative_accepts_finite_numbers_from_zero(value):
    out = nonnegative(value, "jerk_weight (lambda)")
    assert out == float(value) and type(out) is float


@pytest.mark.parametrize("value", [0.5, 1, 1e-300, np.float64(2.0), np.int32(1)])
def test_positive_accepts_finite_numbers_above_zero(value):
    out = positive(value, "cartesian_speed_limit (m/s)")
    assert out == float(value) and type(out) is float


@pytest.mark.parametrize("value", [-1e-12, -1, float("nan"), float("inf"), -float("inf"),
                                   np.float64("nan"), np.float64(-1.0), *NOT_NUMBERS])
def test_nonnegative_refuses_with_the_argument_named(value):
    with pytest.raises(ValueError, match=re.escape(
            f"settle_time must be a finite number >= 0, got {value!r}")):
        nonnegative(value, "settle_time")


@pytest.mark.parametrize("value", [0, 0.0, -0.0, np.float64(0.0), -2.0, float("nan"),
                                   float("inf"), *NOT_NUMBERS])
def test_positive_refuses_zero_and_the_rest_with_the_argument_named(value):
    with pytest.raises(ValueError, match=re.escape(
            f"control_period (s) must be a finite number > 0, got {value!r}")):
        positive(value, "control_period (s)")


def test_positive_number_is_kept_as_the_old_name():
    assert positive_number(2, "limit") == 2.0
    assert positive_number(0, "weight", allow_zero=True) == 0.0
    with pytest.raises(ValueError, match=re.escape("limit must be a finite number > 0, got 0")):
        positive_number(0, "limit")
    with pytest.raises(ValueError, match=re.escape("w must be a finite number >= 0, got -1")):
        positive_number(-1, "w", allow_zero=True)


# ------------------------------------------------------------------------------ times
@pytest.mark.parametrize("value", [1e-3, 1, 2.5, np.float64(0.5), np.int64(3)])
def test_duration_accepts_finite_positive_seconds(value):
    out = duration(value, "log_period")
    assert out == float(value) and type(out) is float


def test_duration_allow_zero():
    assert duration(0.0, "plant_time_step", allow_zero=True) == 0.0
    assert duration(0, "plant_time_step", allow_zero=True) == 0.0
    with pytest.raises(ValueError, match=re.escape("hold_time must be finite and > 0 s, got 0")):
        duration(0, "hold_time")
    with pytest.raises(ValueError, match=re.escape(
            "plant_time_step must be finite and >= 0 s, got -0.001")):
        duration(-1e-3, "plant_time_step", allow_zero=True)


@pytest.mark.parametrize("value, shown", [(-1.0, "-1.0"), (float("nan"), "nan"),
                                          (float("inf"), "inf"), (np.float64(-2.0), "-2.0")])
def test_duration_refuses_numbers_out_of_range_showing_the_value(value, shown):
    with pytest.raises(ValueError, match=re.escape(
            f"log_period must be finite and > 0 s, got {shown}")):
        duration(value, "log_period")


@pytest.mark.parametrize("value", NOT_NUMBERS)
def test_duration_refuses_non_numbers_showing_their_repr(value):
    with pytest.raises(ValueError, match=re.escape(
            f"log_period must be finite and > 0 s, got {value!r}")):
        duration(value, "log_period")


# ------------------------------------------------------------------------------ arrays
@pytest.mark.parametrize("value, shape", [(1, ()), (2.5, ()), (np.float32(1.5), ()),
                                          ([1, 2, 3], (3,)), ((1.0, np.int64(2)), (2,)),
                                          ([[1, 2], [3, 4]], (2, 2)),
                                          (np.arange(6).reshape(2, 3), (2, 3)),
                                          ([float("nan"), float("inf")], (2,))])
def test_real_array_accepts_numbers_and_rectangular_arrays(value, shape):
    arr = real_array(value, "waypoints")
    assert arr.dtype == float and arr.shape == shape


@pytest.mark.parametrize("value, message", [
    (None, "waypoints must be a number or an array of numbers, got None"),
    ("abc", "waypoints must be a number or an array of numbers, got 'abc'"),
    ({"a": 1}, "waypoints must be a number or an array of numbers"),
    ([1.0, True], "waypoints must hold real numbers only"),
    ([1.0, "2"], "waypoints must hold real numbers only"),
    ([1.0, None], "waypoints must hold real numbers only"),
    ([1.0, 2j], "waypoints must hold real numbers only"),
    ([[1.0, 2.0], [3.0]], "waypoints must be a number or a rectangular array of numbers"),
    (True, "waypoints must be real numbers, got booleans"),
    (np.array([True, False]), "waypoints must be real numbers, got booleans"),
    (np.array([1 + 2j]), "waypoints must be real numbers, got complex numbers"),
    (np.array(["1"]), "waypoints must be real numbers, got strings"),
])
def test_real_array_refuses_non_numbers_naming_the_argument(value, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        real_array(value, "waypoints")


def test_the_module_documents_its_functions():
    assert set(validation.__all__) == {"integer", "nonnegative", "positive", "duration",
                                       "real_array"}
    for name in validation.__all__:
        assert "ValueError" in getattr(validation, name).__doc__
