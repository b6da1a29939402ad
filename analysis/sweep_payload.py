"""Payload sweep with ``plan_many``: traversal time of the M-16iB against payload and torque derating.

The bundled M-16iB and its default Cartesian path (Fig. 1-like sweep, IK once on the caller's side:
the payload changes the dynamics, not the kinematics). Payloads 0-20 kg are
``models/m16ib/m16ib_payload20.urdf`` with the payload link's mass set to m (COM 0.1 m in front of
the flange, inertia of a 0.16 m sphere, 2/5 m r^2); each payload travels as URDF text in a
:class:`~drake_topt.robot.RobotSpec`, built once per worker. Each payload is planned with
the full torque band and with the band derated (``--derating``, torque_lower/upper scaled), all in
one ``plan_many`` call on a LocalCluster. Writes to ``--out``:

* ``payload_sweep.png``: traversal time [s] against payload [kg], one curve per derating, and how
  far the dense torque check of each plan exceeds the limit (in 1e-3, against the tolerance);
* ``sweep_payload.json``: the table (and the batch's timings).

Usage: python analysis/sweep_payload.py [--num-points 800] [--workers 2] [--out DIR]
       [--payloads 0,2.5,...,20] [--derating 1.0,0.8]
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path



def payload_urdf(mass: float) -> str:
    """The M-16iB URDF with a payload of ``mass`` kg at the flange (the 20 kg model rescaled)."""
    from drake_topt.robot import bundled_model_path

    text = bundled_model_path("m16ib").with_name("m16ib_payload20.urdf").read_text()
    start = text.index('<link name="payload">')
    end = text.index("</link>", start)
    block = text[start:end]
    inertia = 0.4 * mass * 0.08**2
    block, n_mass = re.subn(r'<mass value="[^"]*"/>', f'<mass value="{mass:.12g}"/>', block)
    block, n_inertia = re.subn(r'(i[xyz]{2})="0\.0512"', rf'\1="{inertia:.12g}"', block)
    if n_mass != 1 or n_inertia != 3:
        raise RuntimeError("the payload link of m16ib_payload20.urdf has changed; update this sweep")
    name = f"m16ib_payload{mass:g}kg".replace(".", "p")
    text = text[:start] + block + text[end:]
    return text.replace('<robot name="m16ib_payload20"', f'<robot name="{name}"', 1)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-points", type=int, default=800, help="grid size N (default 800)")
    parser.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    parser.add_argument("--payloads", default="0,2.5,5,7.5,10,12.5,15,17.5,20", help="kg")
    parser.add_argument("--derating", default="1.0,0.8",
                        help="torque-band scale factors (1 = the URDF's limits)")
    parser.add_argument("--out", type=Path, default=Path("analysis/out/sweep_payload"))
    args = parser.parse_args(argv)
    payloads = [float(x) for x in args.payloads.split(",")]
    deratings = [float(x) for x in args.derating.split(",")]

    from drake_topt import Robot
    from drake_topt.batch import PlanTask, RobotSpec, plan_many, progress_line
    from drake_topt.cartesian_path import CartesianPath

    robot = Robot.bundled("m16ib")
    cartesian, q_seed = CartesianPath.default_for("m16ib")
    path, ik = cartesian.to_joint_path(robot, q_seed=q_seed)
    tasks = []
    for mass in payloads:
        desc = RobotSpec(model=payload_urdf(mass))
        for k in deratings:
            tasks.append(PlanTask(path, {"torque_lower": k * robot.torque_lower,
                                         "torque_upper": k * robot.torque_upper},
                                  robot=desc, name=f"payload {mass:g} kg, torque x{k:g}"))
    print(f"{len(tasks)} tasks on {args.workers} workers, N = {args.num_points}", flush=True)
    t0 = time.perf_counter()
    outcomes = plan_many(robot, tasks=tasks, workers=args.workers, num_points=args.num_points,
                         progress=progress_line())
    wall = time.perf_counter() - t0

    rows = []
    for i, o in enumerate(outcomes):
        mass, k = payloads[i // len(deratings)], deratings[i % len(deratings)]
        r = o.result
        rows.append({"payload_kg": mass, "torque_scale": k, "status": o.status,
                     "traversal_time_s": None if r is None else r.traversal_time,
                     "max_torque_ratio": None if r is None else r.verification.max_torque_ratio,
                     "plan_time_s": None if r is None else r.timings["plan"],
                     "error": "" if o.error is None else str(o.error)})
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sweep_payload.json").write_text(json.dumps(
        {"num_points": args.num_points, "workers": args.workers, "wall_s": wall,
         "ik_max_position_error_m": ik.max_position_error, "rows": rows}, indent=2) + "\n")

    from drake_topt.plotting import new_figure, save_figure

    fig, axes = new_figure(1, 2, figsize=(11, 4.2))
    for k in deratings:
        sel = [r for r in rows if r["torque_scale"] == k and r["traversal_time_s"] is not None]
        m = [r["payload_kg"] for r in sel]
        axes[0, 0].plot(m, [r["traversal_time_s"] for r in sel], "o-",
                        label=f"torque limits x{k:g}")
        axes[0, 1].plot(m, [1e3 * (r["max_torque_ratio"] - 1.0) for r in sel], "o-",
                        label=f"x{k:g}")
        for r in rows:
            if r["torque_scale"] == k and r["traversal_time_s"] is None:
                axes[0, 0].axvline(r["payload_kg"], color="r", ls=":", lw=0.8)
    axes[0, 0].set_xlabel("payload [kg]"), axes[0, 0].set_ylabel("traversal time t_f [s]")
    axes[0, 0].set_title(f"M-16iB, default path, N = {args.num_points}")
    axes[0, 0].legend()
    axes[0, 1].axhline(1.0, color="r", lw=0.8, ls="--", label="verify_tolerance 1e-3")
    axes[0, 1].axhline(0.0, color="k", lw=0.6)
    axes[0, 1].set_xlabel("payload [kg]")
    axes[0, 1].set_ylabel("(max |tau| / limit - 1) x 1e3, dense [-]")
    axes[0, 1].set_title("dense verification against (1)")
    axes[0, 1].legend()
    png = save_figure(fig, args.out / "payload_sweep.png")
    for r in rows:
        t = "-" if r["traversal_time_s"] is None else f"{r['traversal_time_s']:.4f} s"
        print(f"  {r['payload_kg']:5.1f} kg  x{r['torque_scale']:<4g} {r['status']:10s} {t}")
    print(f"{len(tasks)} plans in {wall:.1f} s (cluster start-up included); wrote {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
