"""Throughput of batch planning: serial plan() against plan_many on a LocalCluster.

On the bundled M-16iB and ``--tasks`` smooth random joint paths (five waypoints each, seeded),
grid ``--num-points``:

* serial: ``plan()`` in a loop in this process (plans/s);
* ``plan_many`` on a ``LocalCluster`` of ``--workers`` processes (1 thread each), started once
  (start-up time reported separately), warmed up by one batch, then timed (plans/s);
* the two interleaved ``--repeats`` times (the machine's load drifts), medians reported;
* per-task overhead: ``(wall x workers - sum of plan times) / tasks`` (what the cluster spends
  beyond planning, per task), the outcomes' own ``overhead`` timing (serialization, transfer,
  scheduling, robot lookup), the round trip of an empty task, and the payload sizes each way.

Other engineers' jobs may share the machine's cores, and with the kernel's autogroup scheduling
all processes of one session (this script and its workers) share one fair share of the CPU: wall
clock speed-ups then say little. So CPU time is accounted too: per plan serially
(``time.process_time``), per task in the worker (``PlanOutcome.timings["worker_cpu"]``), per task
on the caller (rebuilding the result, ``timings["caller_cpu"]``) plus the scheduler's CPU per task
(a burst of empty tasks, ``getrusage`` of this process, which runs the scheduler and the nannies,
less the idle cluster's own rate); from them the plans/s that W idle cores would give
(``W / worker CPU per task``, capped by ``1 / caller and scheduler CPU per task``).
Writes ``--out/bench_batch.json``.

Usage: python analysis/bench_batch.py [--tasks 16] [--num-points 400] [--workers 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import time
from pathlib import Path

import numpy as np


def random_paths(robot, count, *, seed=0, waypoints=5):
    """Smooth joint paths inside the middle half of the joint ranges (not-a-knot splines)."""
    from drake_topt import JointPath

    rng = np.random.default_rng(seed)
    lo, hi = robot.position_lower, robot.position_upper
    mid, half = 0.5 * (lo + hi), 0.25 * np.minimum(hi - lo, 2.0)
    paths = []
    for _ in range(count):
        start = mid + half * rng.uniform(-1, 1, robot.num_joints)
        steps = rng.normal(0.0, 0.25, (waypoints - 1, robot.num_joints))
        Q = np.clip(start + np.vstack([np.zeros(robot.num_joints), np.cumsum(steps, axis=0)]),
                    mid - 2 * half, mid + 2 * half)
        paths.append(JointPath.from_waypoints(Q))
    return paths


def _noop(x):
    return x


def _cpu_seconds():
    """User + system CPU time of this process (all threads), s."""
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=16)
    parser.add_argument("--num-points", type=int, default=400)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3, help="interleaved serial/parallel runs")
    parser.add_argument("--out", type=Path, default=Path("analysis/out/bench_batch"))
    args = parser.parse_args(argv)

    import warnings

    from drake_topt.verification import PlanVerificationWarning

    warnings.simplefilter("ignore", PlanVerificationWarning)
    from drake_topt import Robot, plan
    from drake_topt.batch import RobotSpec, plan_many
    from drake_topt.batch.runner import local_cluster
    from drake_topt.batch.transport import encode_path, encode_result

    load = [os.getloadavg()[0]]
    robot = Robot.bundled("m16ib")
    paths = random_paths(robot, args.tasks)
    N = args.num_points
    print(f"{args.tasks} paths, N = {N}, {args.workers} workers, {os.cpu_count()} cores, "
          f"load average {load[0]:.2f}", flush=True)

    plan(robot, paths[0], num_points=N)  # warm-up (imports, first solve)
    desc = RobotSpec(model="m16ib")
    payload = {"description": desc, "path": encode_path(paths[0])[1], "options": {"num_points": N}}
    serial = [plan(robot, p, num_points=N) for p in paths[:1]]
    sizes = {"task_payload_bytes": len(pickle.dumps(payload)),
             "result_bytes": len(pickle.dumps(encode_result(serial[0])))}

    t0 = time.perf_counter()
    runs = []
    with local_cluster(args.workers) as client:
        t_start = time.perf_counter() - t0
        client.wait_for_workers(args.workers)
        print(f"LocalCluster start-up: {t_start:.2f} s", flush=True)
        plan_many(desc, paths[:2 * args.workers], client=client, num_points=N)  # warm-up
        # The idle cluster's own CPU rate in this process (scheduler, nannies), CPU s per s, and
        # the scheduler's CPU per task from a burst of empty tasks.
        c0, t0 = _cpu_seconds(), time.perf_counter()
        time.sleep(3.0)
        idle_rate = (_cpu_seconds() - c0) / (time.perf_counter() - t0)
        c0, t0 = _cpu_seconds(), time.perf_counter()
        client.gather(client.map(_noop, range(1000), pure=False))
        t_burst = time.perf_counter() - t0
        scheduler_cpu = (_cpu_seconds() - c0 - idle_rate * t_burst) / 1000
        print(f"idle cluster: {idle_rate * 100:.1f} % of a core in this process; 1000 empty tasks "
              f"in {t_burst:.2f} s, {scheduler_cpu * 1e3:.2f} ms CPU each here", flush=True)
        # Round trip of an empty task (scheduling + transfer, nothing to compute).
        lat = []
        for i in range(50):
            s = time.perf_counter()
            client.submit(_noop, i, pure=False).result()
            lat.append(time.perf_counter() - s)
        for rep in range(args.repeats):
            t0, c0 = time.perf_counter(), _cpu_seconds()
            serial = [plan(robot, p, num_points=N) for p in paths]
            t_serial, cpu_serial = time.perf_counter() - t0, _cpu_seconds() - c0
            t0 = time.perf_counter()
            outcomes = plan_many(desc, paths, client=client, num_points=N)
            t_par = time.perf_counter() - t0
            # Coarse grids may miss the dense check by a few 1e-3 (status "failed", result
            # kept): the timing is what counts here.
            assert all(o.result is not None for o in outcomes)
            runs.append({
                "serial_wall_s": t_serial, "parallel_wall_s": t_par,
                "serial_plan_s_mean": sum(r.timings["total"] for r in serial) / args.tasks,
                "parallel_plan_s_mean": sum(o.timings["plan"] for o in outcomes) / args.tasks,
                "overhead_per_task_s": (t_par * args.workers
                                        - sum(o.timings["plan"] for o in outcomes)) / args.tasks,
                "outcome_overhead_s_median": float(np.median([o.timings["overhead"]
                                                              for o in outcomes])),
                "max_relative_traversal_time_difference": max(
                    abs(o.result.traversal_time - r.traversal_time) / r.traversal_time
                    for o, r in zip(outcomes, serial)),
                "load_average": os.getloadavg()[0],
                "serial_cpu_per_plan_s": cpu_serial / args.tasks,
                "worker_cpu_per_task_s": float(np.mean([o.timings["worker_cpu"]
                                                        for o in outcomes])),
                "caller_cpu_per_task_s": float(np.mean([o.timings["caller_cpu"]
                                                        for o in outcomes])) + scheduler_cpu,
            })
            r = runs[-1]
            print(f"run {rep + 1}: serial {args.tasks / t_serial:.2f} plans/s (plan() "
                  f"{r['serial_plan_s_mean'] * 1e3:.0f} ms), plan_many {args.tasks / t_par:.2f} "
                  f"plans/s (plan() in workers {r['parallel_plan_s_mean'] * 1e3:.0f} ms), "
                  f"speed-up {t_serial / t_par:.2f}, overhead {r['overhead_per_task_s'] * 1e3:.0f}"
                  f" ms/task, load {r['load_average']:.2f}; CPU per plan: serial "
                  f"{r['serial_cpu_per_plan_s'] * 1e3:.0f} ms, workers "
                  f"{r['worker_cpu_per_task_s'] * 1e3:.0f} ms + caller/scheduler "
                  f"{r['caller_cpu_per_task_s'] * 1e3:.0f} ms", flush=True)
    load.append(os.getloadavg()[0])

    def med(key):
        return float(np.median([r[key] for r in runs]))

    row = {
        "tasks": args.tasks, "num_points": N, "workers": args.workers, "cores": os.cpu_count(),
        "repeats": args.repeats, "load_average_before_after": load, "runs": runs,
        "idle_cluster_cpu_rate_caller": idle_rate, "scheduler_cpu_per_task_s": scheduler_cpu,
        "serial_plans_per_s": args.tasks / med("serial_wall_s"),
        "parallel_plans_per_s": args.tasks / med("parallel_wall_s"),
        "speedup_median": float(np.median([r["serial_wall_s"] / r["parallel_wall_s"]
                                           for r in runs])),
        "serial_plan_s_mean": med("serial_plan_s_mean"),
        "parallel_plan_s_mean": med("parallel_plan_s_mean"),
        "cluster_startup_s": t_start,
        "overhead_per_task_s": med("overhead_per_task_s"),
        "outcome_overhead_s_median": med("outcome_overhead_s_median"),
        "empty_task_round_trip_s_median": float(np.median(lat)),
        "max_relative_traversal_time_difference": max(
            r["max_relative_traversal_time_difference"] for r in runs),
        "serial_cpu_per_plan_s": med("serial_cpu_per_plan_s"),
        "worker_cpu_per_task_s": med("worker_cpu_per_task_s"),
        "caller_cpu_per_task_s": med("caller_cpu_per_task_s"),
        **sizes,
    }
    row["cpu_overhead_per_task_s"] = (row["worker_cpu_per_task_s"] + row["caller_cpu_per_task_s"]
                                      - row["serial_cpu_per_plan_s"])
    row["idle_cores_plans_per_s"] = {
        w: min(w / row["worker_cpu_per_task_s"], 1.0 / row["caller_cpu_per_task_s"])
        for w in (1, 2, 8, 64)}
    print(f"median of {args.repeats}: serial {row['serial_plans_per_s']:.2f} plans/s, plan_many "
          f"{row['parallel_plans_per_s']:.2f} plans/s, speed-up {row['speedup_median']:.2f} x; "
          f"overhead per task {row['overhead_per_task_s'] * 1e3:.1f} ms (outcome timings "
          f"{row['outcome_overhead_s_median'] * 1e3:.1f} ms); empty-task round trip "
          f"{row['empty_task_round_trip_s_median'] * 1e3:.1f} ms; payload "
          f"{sizes['task_payload_bytes']} B out, {sizes['result_bytes']} B back; max |dt_f|/t_f "
          f"vs serial {row['max_relative_traversal_time_difference']:.1e}; load average "
          f"{load[0]:.2f} -> {load[1]:.2f}", flush=True)
    print(f"CPU per plan: serial {row['serial_cpu_per_plan_s'] * 1e3:.0f} ms; on the cluster "
          f"{row['worker_cpu_per_task_s'] * 1e3:.0f} ms in workers + "
          f"{row['caller_cpu_per_task_s'] * 1e3:.0f} ms caller/scheduler (overhead "
          f"{row['cpu_overhead_per_task_s'] * 1e3:.0f} ms); on idle cores: "
          + ", ".join(f"{w} workers {v:.1f} plans/s" for w, v in
                      row["idle_cores_plans_per_s"].items()), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_batch.json").write_text(json.dumps(row, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
