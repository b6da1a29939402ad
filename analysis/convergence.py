"""Convergence of traversal time and feasibility with N: the paper's discretization against ours.

Two problems:
* the one-joint arm with viscous and Coulomb friction, whose exact time-optimal answer is known in
  closed form (tests/test_planner.py derives it), rest to rest;
* the bundled m16ib along its default Cartesian path (reference: the default at the largest N).

For each N: the true traversal time of the returned trajectory (both objectives), the objective's
own estimate ((9) recovered by (11) for the paper's), the dense torque ratio, the solver status and
iterations. Writes ``convergence.png`` and ``convergence.json`` into ``--out``.

    python analysis/convergence.py --out out/convergence [--sizes 50 100 200 400 800 1600 3200]
"""

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np


def one_joint_problem():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from conftest import one_joint_urdf
    from test_planner import closed_form_time

    from drake_topt import JointPath, Robot

    robot = Robot.from_urdf(one_joint_urdf())
    J = robot.plant.CalcMassMatrix(robot.plant.CreateDefaultContext())[0, 0]
    exact = closed_form_time(J, robot.viscous[0], robot.coulomb[0], robot.torque_upper[0], 2.0)
    return robot, JointPath.from_waypoints(np.array([[0.0], [2.0]])), exact


def run(robot, path, sizes, label):
    from drake_topt import PlanningError, plan

    rows = []
    for N in sizes:
        for objective in ("segment", "paper"):
            print(f"{label}: N = {N}, objective {objective}", file=sys.stderr, flush=True)
            rec = {"N": N, "objective": objective}
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    # the scheme itself on uniform grids of N: no repair
                    r = plan(robot, path, num_points=N, objective=objective, repair=False)
                rec.update(traversal_time=r.traversal_time, objective_time=r.objective_time,
                           paper_time=None if r.paper_time is None else float(r.paper_time[-1]),
                           max_torque_ratio=r.verification.max_torque_ratio,
                           status=r.solver.status, iterations=r.solver.iterations)
            except PlanningError as e:
                rec.update(error=str(e)[:200])
            rows.append(rec)
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/convergence")
    parser.add_argument("--sizes", type=int, nargs="+", default=[50, 100, 200, 400, 800, 1600, 3200])
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    from drake_topt import CartesianPath, Robot
    from drake_topt.plotting import new_figure, save_figure

    robot1, path1, exact = one_joint_problem()
    one = run(robot1, path1, args.sizes, "one joint")
    m16ib = Robot.bundled("m16ib")
    cartesian, q_seed = CartesianPath.default_for("m16ib")
    path6, _ = cartesian.to_joint_path(m16ib, q_seed=q_seed)
    six = run(m16ib, path6, args.sizes, "m16ib")
    ref = [r for r in six if r["objective"] == "segment" and "traversal_time" in r][-1]["traversal_time"]

    fig, axes = new_figure(2, 2, figsize=(11, 7))
    for col, (rows, reference, title) in enumerate(((one, exact, "one joint (closed form)"),
                                                    (six, ref, "m16ib (reference: largest N)"))):
        for objective, style in (("segment", "o-"), ("paper", "s--")):
            sel = [r for r in rows if r["objective"] == objective and "traversal_time" in r]
            N = [r["N"] for r in sel]
            err = [abs(r["traversal_time"] - reference) / reference for r in sel]
            axes[0, col].loglog(N, np.maximum(err, 1e-12), style, label=f"{objective}: true duration")
            if objective == "paper":
                est = [abs(r["paper_time"] - reference) / reference for r in sel]
                axes[0, col].loglog(N, est, "x:", label="paper: time by (11)")
            else:
                est = [abs(r["objective_time"] - reference) / reference for r in sel]
                axes[0, col].loglog(N, np.maximum(est, 1e-12), "+:", label="segment: objective")
            axes[1, col].semilogx(N, [r["max_torque_ratio"] for r in sel], style, label=objective)
        axes[0, col].set_title(title)
        axes[0, col].set_ylabel("relative time error")
        axes[1, col].set_ylabel("dense max |tau| / limit")
        axes[1, col].set_xlabel("N")
        axes[0, col].legend(fontsize=7)
        axes[1, col].legend(fontsize=7)
    save_figure(fig, out / "convergence.png")
    (out / "convergence.json").write_text(json.dumps({"one_joint_exact": exact, "one_joint": one,
                                                      "m16ib_reference": ref, "m16ib": six},
                                                     indent=2) + "\n")
    print("| problem | N | objective | t_f | rel. error | estimate | torque ratio | status |")
    print("|---|---|---|---|---|---|---|---|")
    for label, rows, reference in (("one joint", one, exact), ("m16ib", six, ref)):
        for r in rows:
            if "traversal_time" not in r:
                print(f"| {label} | {r['N']} | {r['objective']} | failed: {r['error'][:60]} |")
                continue
            estimate = r["paper_time"] if r["objective"] == "paper" else r["objective_time"]
            print(f"| {label} | {r['N']} | {r['objective']} | {r['traversal_time']:.5f} | "
                  f"{(r['traversal_time'] - reference) / reference:.2e} | {estimate:.4f} | "
                  f"{r['max_torque_ratio']:.5f} | {r['status']} ({r['iterations']} it) |")


if __name__ == "__main__":
    main()
