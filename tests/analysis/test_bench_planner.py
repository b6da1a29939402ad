"""The planner benchmark's own bookkeeping (analysis/bench_planner.py; the benchmark itself is not
run here: it times, and timing belongs in benchmarks, not tests)."""


import pytest

from drake_topt import LinearRamp, PowerRamp


@pytest.fixture(scope="module")
def bench(analysis_script):
    return analysis_script("bench_planner")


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


def _record(case, N, ratio, *, smooth=True, first_passed=True):
    """A record of run_case's keys (the pure plan's; the smooth plan's when ``smooth``)."""
    rec = {"case": case, "N": N, "toppra_time": 0.01, "ratio_vs_toppra": ratio,
           "ratio_plan_vs_toppra": 0.8 * ratio,
           "ratio_smooth_vs_pure": 1.5 if smooth else float("nan")}
    for label in ("pure", "smooth") if smooth else ("pure",):
        rec.update({f"{label}_{k}": 0.01 for k in ("coefficients", "build", "solve", "result",
                                                     "verification", "total", "solver_time",
                                                     "screened_total", "complete_total",
                                                     "screened_solve", "complete_solve")})
        rec.update({f"{label}_iterations": 20, f"{label}_rows": 100,
                    f"{label}_first_passed": first_passed, f"{label}_tight_dtf": 1e-6,
                    f"{label}_tight_same_verification": True, f"{label}_tight_status": "Solved",
                    f"{label}_default_screens": False, f"{label}_screened_iterations": 20,
                    f"{label}_screened_rows": 90, f"{label}_screening_rounds": 1,
                    f"{label}_screened_dtf": 0.0, f"{label}_screened_same_verification": True})
    return rec


def test_medians_over_all_cases_and_each_group(bench, capsys):
    """The published arms' cases (pure plans only) count in the median of all cases and in
    their own group's."""
    rows = [_record("m16ib default", 100, 2.0), _record("m16ib random 0", 100, 2.4),
            _record(f"{bench.PUBLISHED} ur5 random 0", 100, 3.0, smooth=False,
                    first_passed=False),
            _record(f"{bench.PUBLISHED} z1 random 0", 100, 4.0, smooth=False)]
    assert [(name, len(g)) for name, g in bench.groups(rows)] == [
        ("all cases", 4), ("bundled arms", 2), ("published arms", 2)]
    assert [name for name, _ in bench.groups(rows[:2])] == ["all cases"]
    bench.print_tables(rows, [100])
    out = capsys.readouterr().out
    assert "N = 100, all cases (4): median whole plan() / Toppra 2.70" in out  # (2.4 + 3.0) / 2
    assert "N = 100, bundled arms (2): median whole plan() / Toppra 2.20" in out
    assert "N = 100, published arms (2): median whole plan() / Toppra 3.50" in out
    assert "published arms (2): median whole plan() / Toppra 3.50 (coefficients + build + " \
           "solve / Toppra 2.80); first solves repaired 1" in out
    # the published rows print "-" for the smooth plan they do not have
    assert f"| {bench.PUBLISHED} ur5 random 0 | 100 |" in out
    line = next(x for x in out.splitlines() if x.startswith(f"| {bench.PUBLISHED} z1"))
    assert " - | - | - | - |" in line


def test_published_arm_choices(bench):
    assert bench.published_arms(["none"]) == []
    with pytest.raises(SystemExit, match="unknown arm"):
        bench.published_arms(["nosuch"])
    names = [a for a, _ in bench.bench_arms_module().ARMS]
    chosen = bench.published_arms(["all"])
    assert chosen in ([], names)  # all of them, or none when the bench extra is missing


def test_only_bundled_arms_have_smooth_settings(bench, m16ib, tmp_path):
    from conftest import one_joint_urdf

    from drake_topt import Robot

    assert bench.has_smooth_settings(m16ib)
    urdf = tmp_path / "one.urdf"
    urdf.write_text(one_joint_urdf())
    assert not bench.has_smooth_settings(Robot.from_file(urdf))


def test_the_growth_is_the_issues_from_1200_to_4800(bench, capsys):
    """With N = 1200 and 4800 in the run the growth is between them, not from the smallest N."""
    rows = [{**_record("a", N, 1.0), "pure_total": total, "smooth_total": 2 * total}
            for N, total in ((100, 0.01), (1200, 0.1), (4800, 0.5))]
    bench.print_tables(rows, [100, 1200, 4800])
    out = capsys.readouterr().out
    assert "growth of the whole pure call N = 4800 / N = 1200: median 5.00" in out
    assert "growth of the whole smooth call N = 4800 / N = 1200: median 5.00" in out
