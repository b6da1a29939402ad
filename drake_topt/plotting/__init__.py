"""PNG figures: plans (:mod:`~drake_topt.plotting.plan`), closed-loop runs
(:mod:`~drake_topt.plotting.simulation`) and the paper's study (:mod:`~drake_topt.plotting.study`),
on the shared helpers of :mod:`~drake_topt.plotting.figures`. matplotlib is imported only inside
the functions, with the Agg backend unless another one was chosen."""

from drake_topt.plotting.figures import new_figure, save_figure
from drake_topt.plotting.plan import plot_joint_motion, plot_plan, plot_speed, plot_torques
from drake_topt.plotting.simulation import plot_simulation, plot_simulation_summary
from drake_topt.plotting.study import (plot_acceleration_profile, plot_path,
                                       plot_plan_comparison, plot_simulation_comparison)

__all__ = ["new_figure", "save_figure", "plot_plan", "plot_torques", "plot_speed",
           "plot_joint_motion", "plot_simulation", "plot_simulation_summary", "plot_path",
           "plot_acceleration_profile", "plot_simulation_comparison", "plot_plan_comparison"]
