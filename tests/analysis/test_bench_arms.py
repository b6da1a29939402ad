"""The published-arms benchmark's core (analysis/bench_arms.py) on one case: the UR5 of
example-robot-data, a small grid, all three planners (ours, Drake's Toppra, toppra from PyPI),
each plan checked independently (Pinocchio); ours holds the file's limits to 1e-3."""

import math

import pytest

pytest.importorskip("toppra", reason="the bench extra installs toppra")
pytest.importorskip("pinocchio", reason="the bench extra installs pin (Pinocchio)")


@pytest.fixture(scope="module")
def bench(analysis_script):
    module = analysis_script("bench_arms")
    if module.missing_requirement():
        pytest.skip(module.missing_requirement())
    return module


def test_one_ur5_case(bench):
    arm = bench.load_arm("ur5", verbose=False)
    assert arm.cross_check["torque"] <= bench.CROSS_CHECK_TOLERANCE
    rec = bench.run_case(arm, seed=0, num_points=150)
    assert rec["arm"] == "ur5" and rec["num_points"] == 150 and rec["joints"] == 6
    assert 4 <= rec["waypoints"] <= 6
    for who in bench.PLANNERS:
        p = rec[who]
        assert p["wall_s"] > 0.0
        if p["status"] != "returned":
            assert who != "ours", p
            assert p["message"]
            continue
        assert p["traversal_time_s"] > 0.0
        for key in ("1kHz", "uniform"):
            assert set(p["independent"][key]["families"]) == {"torque", "velocity"}
            assert math.isfinite(p["independent"][key]["torque"])
        assert p["independent"]["worst"] >= p["independent"]["worst_1kHz"]
    ours = rec["ours"]
    assert ours["independent"]["worst"] <= 1.0 + 1e-3
    assert ours["library_ratio"] <= 1.0 + 1e-3
    # the same problem: the peers' traversal times are close to ours
    for peer in ("drake", "toppra"):
        if rec[peer]["status"] == "returned":
            assert abs(rec[peer]["traversal_time_s"] / ours["traversal_time_s"] - 1.0) < 0.05
    summary = bench.aggregate([rec])
    assert summary["cases"] == 1 and summary["ours"]["returned"] == 1
    assert summary["ours"]["over_tolerance"] == 0
    table = bench.tables([rec], ["ur5"])
    assert "| ur5 | 6 | 1 |" in table and "| all |" in table
