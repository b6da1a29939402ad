"""The compiled band checks (``band_ratio_rows``, ``band_check``) against numpy's reading of the
same definition: ratio = |value - centre| / half-width, computed independently here."""

import numpy as np

from drake_topt.constraints.base import band_check, band_ratio_rows


def reference_ratios(values, lower, upper):
    """The ratios by their definition, elementwise (infinite for a deviation from a zero-width
    band, 0 on it, NaN for a NaN value; in a band with an infinite end, where there is no centre,
    0 inside and infinite outside)."""
    lower = np.broadcast_to(np.asarray(lower, float), values.shape)
    upper = np.broadcast_to(np.asarray(upper, float), values.shape)
    centre, half = 0.5 * (upper + lower), 0.5 * (upper - lower)
    deviation = np.abs(values - centre)
    out = np.empty(values.shape)
    for idx in np.ndindex(values.shape):
        if not (np.isfinite(lower[idx]) and np.isfinite(upper[idx])):
            x = values[idx]
            out[idx] = np.nan if np.isnan(x) else 0.0 if lower[idx] <= x <= upper[idx] else np.inf
        elif half[idx] > 0:
            out[idx] = deviation[idx] / half[idx]
        else:
            out[idx] = (np.nan if np.isnan(deviation[idx]) else np.inf if deviation[idx] > 0
                        else 0.0)
    return out, lower, upper


def random_case(rng):
    K, m = int(rng.integers(1, 40)), int(rng.integers(1, 8))
    values = rng.normal(size=(K, m)) * rng.choice([1e-3, 1.0, 1e3])
    lower, upper = -rng.uniform(0.0, 2.0, m), rng.uniform(0.0, 2.0, m)
    if rng.random() < 0.3:  # a zero-width band (a ramp's end)
        j = int(rng.integers(m))
        lower[j] = upper[j] = 0.0
        if rng.random() < 0.5:
            values[:, j] = 0.0
    if rng.random() < 0.3:  # ties
        values = np.round(values)
    if rng.random() < 0.2:  # a joint without the limit, on one side or both
        j = int(rng.integers(m))
        lower[j], upper[j] = rng.choice([(-np.inf, np.inf), (-np.inf, 1.0), (-1.0, np.inf)])
    if rng.random() < 0.2:
        values[int(rng.integers(K)), int(rng.integers(m))] = np.nan
    if rng.random() < 0.1:
        values[:, int(rng.integers(m))] = np.inf
    return values, lower, upper


def test_row_maxima_and_worst_sample_match_the_definition():
    rng = np.random.default_rng(11)
    labels = [f"j{i}" for i in range(8)]
    nan_cases = 0
    for _ in range(1000):
        values, lower, upper = random_case(rng)
        with np.errstate(invalid="ignore"):
            ratio, lo, hi = reference_ratios(values, lower, upper)
        # a row with a NaN ratio has a NaN maximum (as numpy's max)
        np.testing.assert_array_equal(band_ratio_rows(values, lower, upper), ratio.max(axis=1))
        K = values.shape[0]
        s, t = np.linspace(0.0, 1.0, K), np.linspace(0.0, 2.0, K)
        check = band_check("x", values, lower, upper, s, t, labels, "N m")
        flat = ratio.ravel()
        if np.isnan(flat).any():  # a NaN value is the worst sample: the check fails
            nan_cases += 1
            first = int(np.flatnonzero(np.isnan(flat))[0])
            assert np.isnan(check.max_ratio) and not check.max_ratio <= 1.0
        else:
            first = int(np.flatnonzero(flat == flat.max())[0])  # the first of equal ones
            assert check.max_ratio == flat[first]
        k, j = divmod(first, values.shape[1])
        assert (check.s, check.t, check.joint) == (s[k], t[k], labels[j])
        assert check.value == values[k, j] or (np.isnan(check.value) and np.isnan(values[k, j]))
        x = values[k, j]
        if not np.isnan(x) and np.isfinite(lo[k, j]) and np.isfinite(hi[k, j]):
            assert check.limit == (hi[k, j] if x >= 0.5 * (hi[k, j] + lo[k, j]) else lo[k, j])
        elif not np.isnan(x):  # without a centre: the end it is beyond, else the finite one
            assert check.limit == (lo[k, j] if x < lo[k, j] else hi[k, j] if x > hi[k, j]
                                   else hi[k, j] if np.isfinite(hi[k, j]) or not
                                   np.isfinite(lo[k, j]) else lo[k, j])
        assert check.unit == "N m"
    assert nan_cases > 100  # the NaN cases were exercised


def test_per_sample_bands_and_scalar_bands_take_the_same_definition():
    rng = np.random.default_rng(5)
    values = rng.normal(size=(30, 4))
    lower = -rng.uniform(0.5, 1.5, (30, 4))
    upper = rng.uniform(0.5, 1.5, (30, 4))
    ratio, _, _ = reference_ratios(values, lower, upper)
    np.testing.assert_array_equal(band_ratio_rows(values, lower, upper), ratio.max(axis=1))
    check = band_check("x", values, lower, upper, np.arange(30.0), np.arange(30.0), "abcd")
    k, j = np.unravel_index(np.argmax(ratio), ratio.shape)
    assert (check.max_ratio, check.joint, check.limit) == (
        ratio[k, j], "abcd"[j], upper[k, j] if values[k, j] >= 0.5 * (upper[k, j] + lower[k, j])
        else lower[k, j])
    # a scalar band: the same numbers as the band given per column
    lim = 0.7
    a = band_check("x", values, -lim, lim, np.arange(30.0), np.arange(30.0), "abcd")
    b = band_check("x", values, np.full(4, -lim), np.full(4, lim), np.arange(30.0),
                   np.arange(30.0), "abcd")
    assert a == b
    np.testing.assert_array_equal(band_ratio_rows(values, -lim, lim),
                                  band_ratio_rows(values, np.full(4, -lim), np.full(4, lim)))


def test_views_and_read_only_bands_are_accepted():
    rng = np.random.default_rng(2)
    base = rng.normal(size=(20, 12))
    values = base[:, ::2]  # a strided view
    lower = np.full(6, -1.0)
    lower.setflags(write=False)
    upper = np.full(6, 1.2)
    ratio, _, _ = reference_ratios(values, lower, upper)
    np.testing.assert_array_equal(band_ratio_rows(values, lower, upper), ratio.max(axis=1))


def test_a_nan_sample_is_the_worst_and_a_failure(m16ib, m16ib_default_path):
    """A NaN value (a broken motion) is reported, never passed over as the largest ratio would
    pass it over."""
    import dataclasses

    from drake_topt import plan

    r = plan(m16ib, m16ib_default_path, num_points=100)
    v = r.verification
    assert v.passed and v.failures() == []
    tau = r.tau.copy()
    tau[3, 2] = np.nan
    nan_check = band_check("torque", tau, m16ib.torque_lower, m16ib.torque_upper, r.s, r.t,
                           m16ib.joint_names, "N m")
    assert np.isnan(nan_check.max_ratio) and nan_check.s == r.s[3]
    assert nan_check.joint == m16ib.joint_names[2]
    broken = dataclasses.replace(v, checks={**v.checks, "torque": nan_check})
    assert broken.worst is nan_check
    assert broken.failures()[0] is nan_check


def test_a_band_without_a_limit_passes_what_lies_inside_it():
    """A joint without a velocity limit (the file gives none: +-inf) has no centre: its finite
    values count 0, values beyond a finite end infinite, and it never makes a check NaN."""
    values = np.array([[0.5, 3.0, -7.0], [-0.9, 1e9, 2.0], [0.2, -1e9, -2.0]])
    lower = np.array([-1.0, -np.inf, -1.0])
    upper = np.array([1.0, np.inf, np.inf])
    np.testing.assert_array_equal(band_ratio_rows(values, lower, upper), [np.inf, 0.9, np.inf])
    check = band_check("velocity", values, lower, upper, np.arange(3.0), np.arange(3.0), "abc")
    assert check.max_ratio == np.inf and (check.s, check.joint) == (0.0, "c")
    assert check.limit == -1.0  # the end it is beyond
    inside = values.copy()
    inside[:, 2] = np.abs(inside[:, 2])
    check = band_check("velocity", inside, lower, upper, np.arange(3.0), np.arange(3.0), "abc")
    assert check.max_ratio == 0.9 and check.joint == "a"


def test_a_joint_without_a_velocity_limit_is_planned_and_verified(m16ib, m16ib_default_path):
    import dataclasses

    from drake_topt import plan

    lower, upper = np.array(m16ib.velocity_lower, float), np.array(m16ib.velocity_upper, float)
    lower[5], upper[5] = -np.inf, np.inf
    robot = dataclasses.replace(m16ib, velocity_lower=lower, velocity_upper=upper)
    r = plan(robot, m16ib_default_path, num_points=100)
    check = r.verification.checks["velocity"]
    assert r.verification.passed and np.isfinite(check.max_ratio)
    assert check.joint != robot.joint_names[5]
    assert r.repair.first_passed
