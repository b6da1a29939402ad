"""A public benchmark on published arms: drake_topt against Drake's Toppra and toppra (PyPI).

Arms: the published descriptions of ``example-robot-data`` (6.0.0; files found as
``tests/independent.py``'s ``arm_catalog`` finds them): UR5, UR10, Panda (its 7 arm joints),
xArm7, Z1, Kinova j2s6s200, SO-100, each loaded with ``drake_topt.Robot.from_file`` with only the
overrides ``arm_catalog`` gives it (none of these seven needs one: every joint has an effort
limit). The Panda is loaded with ``Robot.from_file(panda.urdf, joints=[7 arm joints])`` when
that keyword exists, else from ``tests/independent.py``'s copy of ``panda.urdf`` with the two
finger joints fixed (the route taken is printed and recorded); joints the loader locks by
default (the Z1's and the SO-100's gripper) are recorded and locked in Pinocchio's parse too.

Problems (``--cases`` per arm, seeds ``--seed`` ...): joint splines through 4-6 random waypoints
in the middle half of each joint's range (``tests/independent.py``'s ``spline_problem``), rest to
rest, grid N uniform in [``--min-points``, ``--max-points``] or ``--num-points``; the limits are
the file's joint torque and velocity limits.

Each problem is planned three times, on the same path, the same grid (N points uniform in the
path parameter) and the same limits:

* ``ours``: ``drake_topt.plan(robot, path, num_points=N)`` (model (1) with the file's viscous and
  Coulomb friction; the returned plan is verified by the library);
* ``drake``: Drake's ``multibody.optimization.Toppra`` through
  ``drake_topt.toppra_check.solve_with_drake_toppra`` (rigid-body model with the rotor inertia,
  no friction: what Drake's Toppra can state; interpolation discretization);
* ``toppra``: toppra from PyPI, ``toppra.algorithm.TOPPRA`` with ``gridpoints`` = the same grid
  in the path's own parameter, the seidel solver, ``JointVelocityConstraint`` and
  ``JointTorqueConstraint`` (interpolation) whose inverse dynamics is the robot's Drake plant
  (M with the rotor inertia, C, g, and the joint damping D q') and ``fs_coef`` = the file's
  Coulomb friction. toppra writes tau = a(s) s'' + b(s) s'^2 + c(s) with b from
  ``inv_dyn(q, q', q'')``, so the viscous term D h'(s) s' enters as D h'(s) s'^2 (exact only
  where s' = 1 in the path's parameter). Output parametrizer ``--toppra-parametrizer``
  (``ParametrizeConstAccel`` by default: the reachability solution itself, on the path).

Measured per plan: success (and the message where not), traversal time, wall time of the call
(ours includes the library's dense verification, the peers do no verification), and the worst
torque and velocity ratio by an independent check: the returned trajectory sampled at 1 kHz
(and at 20,000 uniform times), q, q', q'' from the trajectory object, the torque of model (1)
by Pinocchio's ``rnea`` on its own parse of the model file plus the file's viscous and Coulomb
friction (``tests/independent.py``'s ``check_samples``; at exact rest any static friction in
[-Fc, Fc] is accepted); ratio = |value - centre| / half-width of the band, held means
<= 1 + 1e-3.

Writes ``bench_arms.json`` and ``bench_arms.md`` into ``--out``, prints a line per case and the
summary tables.

    python analysis/bench_arms.py --cases 40 --seed 0 --out out/bench_arms   # ~5 min, 2 cores
    python analysis/bench_arms.py --quick            # 2 cases per arm, ~20 s

Needs the ``bench`` extra (``pip install -e ".[bench]"``: toppra, pin, example-robot-data).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import sys
import time
import traceback
import types
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "tests"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

#: The arms of the benchmark: (name in the table, name in tests/independent.py's arm_catalog).
ARMS = (("ur5", "ur5"), ("ur10", "ur10"), ("panda", "panda_fixed_fingers"), ("xarm7", "xarm7"),
        ("z1", "z1"), ("kinova_j2s6s200", "kinova_j2s6s200"), ("so100", "so100"))
PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
PLANNERS = ("ours", "drake", "toppra")
LABELS = {"ours": "ours", "drake": "Drake Toppra", "toppra": "toppra (PyPI)"}
#: The contract: every limit held to this fraction (tests/independent.py's TOLERANCE).
TOLERANCE = 1e-3
#: Pinocchio's torque against the robot's Drake plant on random states, relative: an arm that
#: disagrees by more is not benchmarked (its independent ratios would mean nothing).
CROSS_CHECK_TOLERANCE = 1e-9


# ---------------------------------------------------------------------------------------------
# What the benchmark needs
# ---------------------------------------------------------------------------------------------
def missing_requirement() -> str | None:
    """One line naming the first missing part of the ``bench`` extra, or None."""
    hint = "pip install -e '.[bench]'"
    for module, dist in (("toppra", "toppra"), ("pinocchio", "pin")):
        if importlib.util.find_spec(module) is None:
            return f"analysis/bench_arms.py needs {dist} (import {module}): {hint}"
    from independent import erd_robots_dir

    if erd_robots_dir() is None:
        return f"analysis/bench_arms.py needs example-robot-data (the published arms): {hint}"
    return None


# ---------------------------------------------------------------------------------------------
# The arms
# ---------------------------------------------------------------------------------------------
class BenchArm(types.SimpleNamespace):
    """name, file, robot, model (the independent model), route (how it was loaded), note,
    overrides, locked (joints the robot locks), independent_file (what Pinocchio parsed),
    cross_check (Pinocchio against the robot's plant)."""


def load_arm(name: str, *, verbose: bool = True) -> BenchArm:
    """The arm ``name`` (one of :data:`ARMS`) as a :class:`BenchArm`."""
    from independent import arm_catalog, cross_check, erd_robots_dir

    catalog = {a.name: a for a in arm_catalog()}
    arm = catalog[dict(ARMS)[name]]
    route, file = "catalog", arm.file
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if name == "panda":
            robot, route, file = _load_panda(arm, erd_robots_dir())
        else:
            robot = arm.robot()
    model = _model(name, robot, arm, catalog)
    xc = cross_check(robot, model)
    plant = robot.plant
    if plant.num_positions() != robot.num_joints or plant.num_velocities() != robot.num_joints:
        raise ValueError(f"{name}: the plant has {plant.num_positions()} positions for "
                         f"{robot.num_joints} joints")
    out = BenchArm(name=name, file=str(file), robot=robot, model=model, route=route,
                   note=arm.note, overrides=arm.overrides, cross_check=xc,
                   locked=dict(getattr(robot, "locked_joints", None) or {}),
                   independent_file=str(model.path))
    if verbose:
        print(f"arm {name}: {robot.num_joints} joints, loaded by {route}; Pinocchio "
              f"({Path(model.path).name}) vs Drake torque {xc['torque']:.1e} relative",
              file=sys.stderr, flush=True)
    return out


def _model(name, robot, arm, catalog):
    """The independent model as the catalog builds it (joints the robot locks are locked in
    Pinocchio's parse too). The Panda loaded with ``joints=``: Pinocchio on the shipped
    ``panda.urdf`` with the robot's locked fingers when the catalog can lock joints, else on the
    fixed-fingers copy (fingers closed, q = 0); the cross-check compares either with the plant."""
    from independent import IndependentModel

    locked = getattr(robot, "locked_joints", None)
    shipped = catalog.get("panda")
    if name == "panda" and locked and shipped is not None and shipped.file is not None:
        return shipped.model(robot)
    if name == "panda":
        return IndependentModel(arm.file, robot.joint_names, overrides=arm.overrides)
    return arm.model(robot)


def _load_panda(arm, erd):
    """The Panda's 7 arm joints: ``Robot.from_file(panda.urdf, joints=...)`` when the keyword
    exists, else the catalog's copy with the fingers fixed. Returns (robot, route, file)."""
    from drake_topt import Robot

    src = erd / "panda_description" / "urdf" / "panda.urdf"
    try:
        robot = Robot.from_file(src, joints=list(PANDA_JOINTS), **arm.overrides, **arm.load)
    except TypeError as err:  # the keyword does not exist (yet)
        route = f"the fixed-fingers copy {Path(arm.file).name} (joints= refused: {err})"
        return arm.robot(), route, arm.file
    if tuple(robot.joint_names) != PANDA_JOINTS:
        raise ValueError(f"panda: joints= gave {robot.joint_names}")
    locked = getattr(robot, "locked_joints", None)
    return robot, ("Robot.from_file(panda.urdf, joints=[panda_joint1..7])"
                   + (f", locked {locked}" if locked else "")), src


# ---------------------------------------------------------------------------------------------
# The problems
# ---------------------------------------------------------------------------------------------
def problem(robot, seed: int, *, min_points: int = 200, max_points: int = 1000,
            num_points: int | None = None):
    """(path, N, waypoints): a spline through 4-6 waypoints (``spline_problem``) and a grid size
    drawn from the seed (or ``num_points``)."""
    from independent import spline_problem

    rng = np.random.default_rng(50_000 + seed)
    waypoints = int(rng.integers(4, 7))
    lo, hi = (num_points, num_points) if num_points else (min_points, max_points)
    path, keywords, _ = spline_problem(robot, seed, waypoints=waypoints, min_points=lo,
                                       max_points=hi)
    return path, int(keywords["num_points"]), waypoints


def grid_parameters(path, num_points: int) -> np.ndarray:
    """The grid in the path's own parameter u: N points uniform in s, as ours and Drake's Toppra
    use (``solve_with_drake_toppra``), with the interval's ends exact (toppra compares them)."""
    u0, u1 = path.parameter_interval
    u = u0 + (u1 - u0) * np.linspace(0.0, 1.0, num_points)
    u[0], u[-1] = u0, u1
    return u


# ---------------------------------------------------------------------------------------------
# toppra (PyPI)
# ---------------------------------------------------------------------------------------------
def _toppra_path_class():
    import toppra

    class DrakeGeometricPath(toppra.interpolator.AbstractGeometricPath):
        """A pydrake trajectory q(u) as toppra's geometric path (the same path as ours)."""

        def __init__(self, trajectory):
            self._traj = [trajectory, trajectory.MakeDerivative(1), trajectory.MakeDerivative(2)]
            self._interval = np.array([trajectory.start_time(), trajectory.end_time()])
            self._dof = trajectory.rows()

        def __call__(self, path_positions, order=0):
            traj = self._traj[order]
            if np.ndim(path_positions) == 0:
                return np.asarray(traj.value(float(path_positions)))[:, 0]
            return np.asarray(traj.vector_values(np.asarray(path_positions, float))).T

        @property
        def dof(self):
            return self._dof

        @property
        def path_interval(self):
            return self._interval

    return DrakeGeometricPath


def drake_inverse_dynamics_callable(robot):
    """inv_dyn(q, q', q'') = M q'' + C q' + g + D q' (with the rotor inertia in M): the robot's
    Drake plant, ``CalcInverseDynamics`` with the force elements (gravity, joint damping);
    Coulomb friction goes to toppra's ``fs_coef``."""
    from pydrake.multibody.tree import MultibodyForces

    plant = robot.plant
    context = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)
    set_state = plant.SetPositionsAndVelocities
    calc_forces, calc_id = plant.CalcForceElementsContribution, plant.CalcInverseDynamics

    def inv_dyn(q, qd, qdd):
        set_state(context, np.concatenate([q, qd]))
        calc_forces(context, forces)
        return calc_id(context, np.asarray(qdd, float), forces)

    return inv_dyn


class _ToppraTrajectory:
    """toppra's output trajectory with the pydrake ``Trajectory`` methods the check calls."""

    def __init__(self, traj, order=0):
        self._traj, self._order = traj, order

    def start_time(self):
        return float(self._traj.path_interval[0])

    def end_time(self):
        return float(self._traj.path_interval[1])

    def vector_values(self, t):
        return np.asarray(self._traj(np.atleast_1d(np.asarray(t, float)), self._order)).T

    def MakeDerivative(self, k=1):  # noqa: N802 - pydrake's name
        return _ToppraTrajectory(self._traj, self._order + k)


class _ToppraTimeScaling:
    """u(t), the path parameter of toppra's trajectory (for the check's reports of s)."""

    def __init__(self, traj, gridpoints, sd):
        self._traj = traj
        if hasattr(traj, "_eval_params"):  # ParametrizeConstAccel: exact
            self._grid = None
        else:  # ParametrizeSpline: its grid times (the spline leaves the path between them)
            ds, mean = np.diff(gridpoints), 0.5 * (sd[1:] + sd[:-1])
            from toppra.constants import TINY

            dt = np.where(mean > TINY, ds / np.where(mean > TINY, mean, 1.0), 5.0)
            self._grid = (np.concatenate([[0.0], np.cumsum(dt)]), np.asarray(gridpoints))

    def vector_values(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        if self._grid is None:
            return self._traj._eval_params(t)[0][None, :]
        return np.interp(t, *self._grid)[None, :]


def solve_with_pypi_toppra(robot, path, gridpoints, *, parametrizer="ParametrizeConstAccel"):
    """toppra's plan on ``gridpoints`` (path parameter u). Returns (trajectory, time scaling,
    traversal time) or raises RuntimeError with toppra's return code."""
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    DrakeGeometricPath = _toppra_path_class()
    tpath = DrakeGeometricPath(path.trajectory)
    vlim = np.column_stack([robot.velocity_lower, robot.velocity_upper])
    tlim = np.column_stack([robot.torque_lower, robot.torque_upper])
    cons = [constraint.JointVelocityConstraint(vlim),
            constraint.JointTorqueConstraint(
                drake_inverse_dynamics_callable(robot), tlim, np.asarray(robot.coulomb, float),
                discretization_scheme=constraint.DiscretizationType.Interpolation)]
    instance = algo.TOPPRA(cons, tpath, gridpoints=gridpoints, solver_wrapper="seidel",
                           parametrizer=parametrizer)
    traj = instance.compute_trajectory(0.0, 0.0)
    if traj is None:
        code = instance.problem_data.return_code
        raise RuntimeError(f"toppra: no parameterization ({getattr(code, 'name', code)})")
    data = instance.problem_data
    return (_ToppraTrajectory(traj), _ToppraTimeScaling(traj, data.gridpoints, data.sd_vec),
            float(traj.path_interval[1] - traj.path_interval[0]))


# ---------------------------------------------------------------------------------------------
# The independent check (tests/independent.py) of any of the three plans
# ---------------------------------------------------------------------------------------------
def bands_of(robot):
    """The file's torque and velocity limits as the check's bands (the same for all three)."""
    from independent import Band

    return [Band("torque", "torque", lower=np.asarray(robot.torque_lower, float),
                 upper=np.asarray(robot.torque_upper, float)),
            Band("velocity", "velocity", lower=np.asarray(robot.velocity_lower, float),
                 upper=np.asarray(robot.velocity_upper, float))]


def independent_check(trajectory, time_scaling, path, model, bands) -> dict:
    """Worst torque and velocity ratio of q(t) = ``trajectory`` at 1 kHz and at 20,000 uniform
    times by ``check_samples`` (Pinocchio's torque of model (1), friction included)."""
    from independent import check_samples, sample_times

    plan_like = types.SimpleNamespace(trajectory=trajectory, time_scaling=time_scaling, path=path)
    out = {}
    for key, t in sample_times(plan_like).items():
        c = check_samples(plan_like, model, t, bands)
        out[key] = {"samples": c["samples"], "rest_samples": c["rest_samples"],
                    "excluded": c["excluded"], "families": c["families"],
                    "torque": c["families"]["torque"]["ratio"],
                    "velocity": c["families"]["velocity"]["ratio"]}
    out["worst_1kHz"] = max(out["1kHz"]["torque"], out["1kHz"]["velocity"])
    out["worst"] = max(out["worst_1kHz"], out["uniform"]["torque"], out["uniform"]["velocity"])
    return out


# ---------------------------------------------------------------------------------------------
# One case
# ---------------------------------------------------------------------------------------------
def _failure(err) -> dict:
    return {"status": type(err).__name__, "message": str(err).replace("\n", " ")[:500]}


def run_case(arm: BenchArm, seed: int, *, num_points: int | None = None, min_points: int = 200,
             max_points: int = 1000, toppra_parametrizer: str = "ParametrizeConstAccel") -> dict:
    """The three plans of one problem on ``arm``, timed and checked independently."""
    from drake_topt import plan
    from drake_topt.toppra_check import solve_with_drake_toppra

    robot, model = arm.robot, arm.model
    path, N, waypoints = problem(robot, seed, min_points=min_points, max_points=max_points,
                                 num_points=num_points)
    bands = bands_of(robot)
    rec = {"arm": arm.name, "seed": seed, "waypoints": waypoints, "num_points": N,
           "joints": robot.num_joints}

    # ours
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = plan(robot, path, num_points=N)
        ours = {"status": "returned"}
    except Exception as err:  # noqa: BLE001 - every failure is a finding
        result, ours = None, _failure(err)
    ours["wall_s"] = time.perf_counter() - t0
    if result is not None:
        worst = result.verification.worst
        ours.update(traversal_time_s=float(result.traversal_time),
                    library_ratio=float(worst.max_ratio), library_family=worst.name,
                    first_passed=bool(result.repair.first_passed),
                    final_points=int(result.num_points),
                    independent=independent_check(result.trajectory, result.time_scaling, path,
                                                  model, bands))
    rec["ours"] = ours

    # Drake's Toppra
    t0 = time.perf_counter()
    try:
        tp = solve_with_drake_toppra(robot, path, num_points=N,
                                     velocity_limits=np.asarray(robot.velocity_upper, float),
                                     replay=False)
        drake = {"status": "returned"}
    except Exception as err:  # noqa: BLE001
        tp, drake = None, _failure(err)
    drake["wall_s"] = time.perf_counter() - t0
    if tp is not None:
        drake.update(traversal_time_s=tp.traversal_time,
                     independent=independent_check(tp.trajectory, tp.time_scaling, path, model,
                                                   bands))
    rec["drake"] = drake

    # toppra (PyPI)
    t0 = time.perf_counter()
    try:
        traj, scaling, tf = solve_with_pypi_toppra(robot, path, grid_parameters(path, N),
                                                   parametrizer=toppra_parametrizer)
        pypi = {"status": "returned"}
    except Exception as err:  # noqa: BLE001
        traj, pypi = None, _failure(err)
        if not isinstance(err, RuntimeError):
            pypi["traceback"] = traceback.format_exc(limit=4)
    pypi["wall_s"] = time.perf_counter() - t0
    if traj is not None:
        pypi.update(traversal_time_s=tf,
                    independent=independent_check(traj, scaling, path, model, bands))
    rec["toppra"] = pypi
    return rec


# ---------------------------------------------------------------------------------------------
# Summary
# ---------------------------------------------------------------------------------------------
def _returned(rec, who):
    return rec[who]["status"] == "returned"


def _median(x):
    return float(np.median(x)) if len(x) else float("nan")


def aggregate(records) -> dict:
    """Per planner over ``records``: successes, time ratios, median wall times, worst ratios."""
    out = {"cases": len(records)}
    for who in PLANNERS:
        ok = [r for r in records if _returned(r, who)]
        ind = [r[who]["independent"] for r in ok]
        out[who] = {
            "returned": len(ok),
            "wall_median_s": _median([r[who]["wall_s"] for r in records]),
            "torque_1kHz_max": max((i["1kHz"]["torque"] for i in ind), default=float("nan")),
            "velocity_1kHz_max": max((i["1kHz"]["velocity"] for i in ind), default=float("nan")),
            "torque_1kHz_median": _median([i["1kHz"]["torque"] for i in ind]),
            "worst_uniform_max": max((max(i["uniform"]["torque"], i["uniform"]["velocity"])
                                      for i in ind), default=float("nan")),
            "over_tolerance": sum(i["worst"] > 1.0 + TOLERANCE for i in ind),
            "over_torque": sum(max(i["1kHz"]["torque"], i["uniform"]["torque"]) > 1.0 + TOLERANCE
                               for i in ind),
            "over_velocity": sum(max(i["1kHz"]["velocity"], i["uniform"]["velocity"])
                                 > 1.0 + TOLERANCE for i in ind),
            "failures": sorted({r[who]["status"] for r in records if not _returned(r, who)}),
        }
    for peer in ("drake", "toppra"):
        both = [r for r in records if _returned(r, "ours") and _returned(r, peer)]
        ratio = np.array([r["ours"]["traversal_time_s"] / r[peer]["traversal_time_s"]
                          for r in both])
        out[f"time_ratio_ours_{peer}"] = {
            "n": int(ratio.size), "median": _median(ratio),
            "min": float(ratio.min()) if ratio.size else float("nan"),
            "max": float(ratio.max()) if ratio.size else float("nan")}
    return out


def tables(records, arm_names) -> str:
    groups = [(name, [r for r in records if r["arm"] == name]) for name in arm_names]
    groups = [(n, rs) for n, rs in groups if rs] + [("all", records)]
    summaries = [(n, rs[0]["joints"] if n != "all" else "", aggregate(rs)) for n, rs in groups]

    def trio(a, key, fmt):
        return " / ".join(format(a[w][key], fmt) for w in PLANNERS)

    lines = ["| arm | joints | cases | returned: ours / Drake / toppra | t_f ours / Drake: "
             "median (range) | t_f ours / toppra: median (range) | wall per plan, median [s]: "
             "ours / Drake / toppra |",
             "|---|---|---|---|---|---|---|"]
    for name, n, a in summaries:
        rd, rt = a["time_ratio_ours_drake"], a["time_ratio_ours_toppra"]
        lines.append(
            f"| {name} | {n} | {a['cases']} | {trio(a, 'returned', 'd')} | "
            f"{rd['median']:.4f} ({rd['min']:.4f}-{rd['max']:.4f}) | "
            f"{rt['median']:.4f} ({rt['min']:.4f}-{rt['max']:.4f}) | "
            f"{trio(a, 'wall_median_s', '.3f')} |")
    lines += ["", "| arm | worst torque ratio at 1 kHz: ours / Drake / toppra | worst velocity "
              "ratio at 1 kHz: ours / Drake / toppra | worst ratio (torque or velocity) at "
              "20,000 uniform samples: ours / Drake / toppra | plans over 1 + 1e-3 in torque: "
              "ours / Drake / toppra | in velocity | in either |",
              "|---|---|---|---|---|---|---|"]
    for name, _, a in summaries:
        lines.append(f"| {name} | {trio(a, 'torque_1kHz_max', '.4f')} | "
                     f"{trio(a, 'velocity_1kHz_max', '.4f')} | "
                     f"{trio(a, 'worst_uniform_max', '.4f')} | "
                     f"{trio(a, 'over_torque', 'd')} | {trio(a, 'over_velocity', 'd')} | "
                     f"{trio(a, 'over_tolerance', 'd')} |")
    lines += ["", *notes(records)]
    fails = [(r, w) for r in records for w in PLANNERS if not _returned(r, w)]
    if fails:
        lines += ["", "Not returned:"]
        for r, w in fails:
            lines.append(f"- {r['arm']} seed {r['seed']} (N = {r['num_points']}), {LABELS[w]}: "
                         f"{r[w]['status']}: {r[w].get('message', '')[:240]}")
    return "\n".join(lines)


def notes(records) -> list:
    """Computed remarks under the tables: ours' repair and exact worst ratio; where the peers'
    torque excesses lie along the path."""
    out = []
    returned = [r for r in records if _returned(r, "ours")]
    ours = [r["ours"] for r in returned]
    if ours:
        worst = max(o["independent"]["worst"] for o in ours)
        lib = max(o["library_ratio"] for o in ours)
        out.append(f"- ours: worst independent ratio of a returned plan {worst:.6f} (the library's "
                   f"own: {lib:.6f}); {sum(not o['first_passed'] for o in ours)} of {len(ours)} "
                   "first solves sent to repair, "
                   f"{sum(r['ours']['final_points'] > r['num_points'] for r in returned)} "
                   "grids refined")
    for who in ("drake", "toppra"):
        over = [r[who]["independent"] for r in records if _returned(r, who)]
        over = [i for i in over if max(i["1kHz"]["torque"], i["uniform"]["torque"]) > 1 + TOLERANCE]
        if not over:
            continue
        ends = sum(min(i["1kHz"]["families"]["torque"]["s"],
                       1.0 - i["1kHz"]["families"]["torque"]["s"]) <= 0.01 for i in over)
        out.append(f"- {LABELS[who]}: {len(over)} plans over the torque limit, {ends} of them "
                   "with the worst 1 kHz sample within 1 % of a path end (s <= 0.01 or >= 0.99)")
    return out


def progress_line(k, total, elapsed, rec) -> str:
    parts = []
    for who in PLANNERS:
        p = rec[who]
        if p["status"] == "returned":
            i = p["independent"]
            parts.append(f"{who} t_f {p['traversal_time_s']:.4f} tau {i['1kHz']['torque']:.4f} "
                         f"v {i['1kHz']['velocity']:.4f} {p['wall_s']:.2f} s")
        else:
            parts.append(f"{who} {p['status']} {p['wall_s']:.2f} s")
    return (f"[{k}/{total}] {elapsed:6.1f} s {rec['arm']:15s} seed {rec['seed']:3d} "
            f"N {rec['num_points']:4d} | " + " | ".join(parts))


def package_state() -> dict:
    """What was measured: the commit (``git rev-parse HEAD``), the package's source files as
    they are on disk (a hash: the working tree may hold uncommitted edits) and the files of
    ``drake_topt`` that differ from the commit."""
    import hashlib
    import subprocess

    digest = hashlib.sha256()
    files = sorted((ROOT / "drake_topt").rglob("*.py"))
    for f in files:
        digest.update(str(f.relative_to(ROOT)).encode())
        digest.update(f.read_bytes())

    def git(*cmd):
        try:
            return subprocess.run(["git", *cmd], cwd=ROOT, capture_output=True, text=True,
                                  timeout=10).stdout
        except (OSError, subprocess.SubprocessError):
            return ""

    return {"commit": git("rev-parse", "HEAD").strip(), "package_sha256": digest.hexdigest()[:16],
            "files": len(files),
            "uncommitted": git("status", "--short", "--", "drake_topt").splitlines()}


# ---------------------------------------------------------------------------------------------
def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=6, help="problems per arm")
    p.add_argument("--quick", action="store_true", help="2 cases per arm")
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.add_argument("--num-points", type=int, default=None,
                   help="grid size N for every case (default: drawn per case)")
    p.add_argument("--min-points", type=int, default=200)
    p.add_argument("--max-points", type=int, default=1000)
    p.add_argument("--arms", default=None,
                   help="comma-separated arm names (default: " + ",".join(n for n, _ in ARMS)
                        + ")")
    p.add_argument("--toppra-parametrizer", default="ParametrizeConstAccel",
                   choices=["ParametrizeConstAccel", "ParametrizeSpline"])
    p.add_argument("--no-warm-up", action="store_true",
                   help="time the first plan of each planner too (lazy imports, compiled code)")
    p.add_argument("--out", default="out/bench_arms")
    args = p.parse_args(argv)
    if args.quick:
        args.cases = 2
    message = missing_requirement()
    if message:
        print(message, file=sys.stderr)
        return 2
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    logging.getLogger("drake").setLevel(logging.ERROR)
    logging.getLogger("toppra").setLevel(logging.ERROR)
    from drake_topt.serialization import json_default

    names = [n for n, _ in ARMS] if args.arms is None else args.arms.split(",")
    unknown = set(names) - {n for n, _ in ARMS}
    if unknown:
        p.error(f"unknown arms {sorted(unknown)}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    state = package_state()
    t_start = time.perf_counter()
    arms, arms_info = [], {}
    for name in names:
        arm = load_arm(name)
        arms_info[name] = {"file": arm.file, "route": arm.route, "note": arm.note,
                           "locked": arm.locked, "independent_file": arm.independent_file,
                           "overrides": arm.overrides, "joints": list(arm.robot.joint_names),
                           "cross_check": arm.cross_check}
        if arm.cross_check["torque"] > CROSS_CHECK_TOLERANCE:
            arms_info[name]["skipped"] = "Pinocchio and Drake disagree"
            print(f"skip {name}: Pinocchio and Drake disagree", file=sys.stderr, flush=True)
            continue
        arms.append(arm)
    if arms and not args.no_warm_up:
        # Untimed: the first call of each planner in a process loads what it compiles or
        # imports lazily (our compiled Newton-Euler pass, toppra's modules).
        run_case(arms[0], args.seed, num_points=100, toppra_parametrizer=args.toppra_parametrizer)
    records, total = [], len(arms) * args.cases
    for arm in arms:
        for i in range(args.cases):
            rec = run_case(arm, args.seed + i, num_points=args.num_points,
                           min_points=args.min_points, max_points=args.max_points,
                           toppra_parametrizer=args.toppra_parametrizer)
            records.append(rec)
            print(progress_line(len(records), total, time.perf_counter() - t_start, rec),
                  file=sys.stderr, flush=True)
    wall = time.perf_counter() - t_start
    state["changed_during_run"] = package_state()["package_sha256"] != state["package_sha256"]
    from importlib.metadata import version

    versions = {d: version(d) for d in ("drake", "toppra", "pin", "example-robot-data")}
    head = (f"drake_topt at {state['commit'][:12]} (sources {state['package_sha256']}"
            + (", CHANGED during the run" if state["changed_during_run"] else "")
            + (f", {len(state['uncommitted'])} uncommitted files" if state["uncommitted"] else "")
            + "); "
            + ", ".join(f"{k} {v}" for k, v in versions.items())
            + f"; {len(records)} cases, wall {wall:.0f} s")
    text = head + "\n\n" + tables(records, names)
    routes = [f"{k}: {v['route']}" for k, v in arms_info.items() if v["route"] != "catalog"]
    routes += [f"{k}: {', '.join(f'{j} = {x:g}' for j, x in v['locked'].items())} locked "
               "(the loader's default)" for k, v in arms_info.items()
               if v["locked"] and v["route"] == "catalog"]
    if routes:
        text += "\n\nLoading: " + "; ".join(routes)
    skipped = [f"{k}: {v['skipped']}" for k, v in arms_info.items() if "skipped" in v]
    if skipped:
        text += "\n\nSkipped: " + "; ".join(skipped)
    (out / "bench_arms.json").write_text(json.dumps(
        {"args": vars(args), "package": state, "versions": versions, "wall_s": wall,
         "arms": arms_info, "summary": {n: aggregate([r for r in records if r["arm"] == n])
                                        for n in names} | {"all": aggregate(records)},
         "cases": records}, indent=1, default=json_default) + "\n")
    (out / "bench_arms.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
