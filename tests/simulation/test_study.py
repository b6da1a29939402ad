"""The paper's study on a reduced grid: every figure and a consistent summary."""

import json

import pytest

from drake_topt.study import run_study


@pytest.mark.slow
def test_study_on_a_reduced_grid(tmp_path):
    summary = run_study(robot="m16ib", out_dir=tmp_path, num_points=150, meshcat=False)
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["time_optimal"]["traversal_time_s"] == pytest.approx(
        summary["time_optimal"]["traversal_time_s"])
    assert data["smooth"]["traversal_time_s"] > data["time_optimal"]["traversal_time_s"]
    for name in ("fig1_path", "fig2a_torques_time_optimal", "fig2b_speed_time_optimal",
                 "fig3_trajectory_time_optimal", "fig5_acceleration_profile",
                 "fig6a_torques_smooth", "fig4_simulation_time_optimal",
                 "fig7_simulation_smooth", "fig8_simulation_comparison"):
        assert (tmp_path / f"{name}.png").stat().st_size > 5000
    report = (tmp_path / "report.md").read_text()
    assert report.count("|") > 20
    # The report says where the model's numbers come from (the m16ib's are estimates).
    assert "estimates" in report and "Drake Toppra (rigid model" in report
    # The paper's point: the smooth plan tracks better on the flexible robot.
    sim_to = data["time_optimal"]["simulation"]
    sim_sm = data["smooth"]["simulation"]
    assert sim_sm["peak_tracking_error_max"] < sim_to["peak_tracking_error_max"]
    assert sim_sm["peak_torque_deviation_max"] < sim_to["peak_torque_deviation_max"]
