"""The planner benchmark's own bookkeeping (analysis/bench_planner.py; the benchmark itself is not
run here: it times, and timing belongs in benchmarks, not tests)."""

import importlib.util
from pathlib import Path

import pytest

from drake_topt import LinearRamp, PowerRamp


@pytest.fixture(scope="module")
def bench():
    path = Path(__file__).resolve().parents[2] / "analysis" / "bench_planner.py"
    spec = importlib.util.spec_from_file_location("bench_planner", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_smooth_ramp_choices(bench, m16ib):
    paper = bench.smooth_keywords(m16ib, "paper")
    assert isinstance(paper["acceleration_ramp"], LinearRamp) and paper["jerk_weight"] > 0
    power = bench.smooth_keywords(m16ib, "power")
    assert isinstance(power["acceleration_ramp"], PowerRamp)
    none = bench.smooth_keywords(m16ib, "none")
    assert none["acceleration_ramp"] is None
    # only the ramp changes
    for kw in (power, none):
        assert {k: v for k, v in kw.items() if k != "acceleration_ramp"} == {
            k: v for k, v in paper.items() if k != "acceleration_ramp"}


def test_growth_split(bench):
    """Solver time = iterations x time per iteration; the rest is the call minus the solver."""
    def rec(case, N, its, solver, total):
        return {"case": case, "N": N, "smooth_iterations": its, "smooth_solver_time": solver,
                "smooth_total": total}

    rows = [rec("a", 1200, 30, 0.3, 0.5), rec("a", 4800, 45, 1.8, 2.4),
            rec("b", 1200, 20, 0.2, 0.4), rec("b", 4800, 22, 0.88, 1.28), rec("c", 1200, 9, 1, 2)]
    pairs = bench.size_pairs(rows, 1200, 4800)
    assert [(a["case"], b["case"]) for a, b in pairs] == [("a", "a"), ("b", "b")]  # c: one size
    text = bench._growth_parts(pairs, "smooth", 4800)
    # a: solver 6.0 = 1.5 x 4.0, rest 0.6 / 0.2 = 3.0; b: solver 4.4 = 1.1 x 4.0, rest 2.0
    assert "solver time grows 5.20" in text
    assert "iterations 1.30 x time per iteration 4.00" in text
    assert "everything else 2.50" in text
    assert "72%" in text  # medians of 1.8 / 2.4 and 0.88 / 1.28
