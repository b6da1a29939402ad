"""The simulator's compiled step: one signature per function, the plain-Python step bitwise the
same as the compiled one, the hand-over from the uncompiled to the compiled step in the middle of
a run, and the first simulation in an empty Numba cache (a subprocess).

How long the first run takes is measured, not asserted: ``analysis/bench_simulation.py
--first-run``.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_simulation import flexible_drive, make_bang_bang_plan, make_robot, make_smooth_plan

from drake_topt.simulation import simulate
from drake_topt.systems import arm_step, step_loader

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SERIES = ("q", "theta", "u_applied", "u_command", "accelerometer")


def _random_step_inputs(rng, n, *, friction=True, fortran=True):
    """Arguments of arm_update for a random, plausible state of an n-joint arm."""
    B = rng.normal(size=(n, n))
    M = B @ B.T + n * np.eye(n)
    if fortran:
        M = np.asfortranarray(M)  # as Drake's CalcMassMatrix returns it
    h, substeps = 2.5e-4, 4
    stiffness, damping, viscous = 10.0 ** rng.uniform(3, 5, n), rng.uniform(1, 20, n), \
        rng.uniform(0, 5, n)
    jr, r = 10.0 ** rng.uniform(-3, -1, n), rng.uniform(50, 150, n)
    ke = 0.5 * h * stiffness + damping
    den = jr / 0.5 + h * ke
    beta = h * ke / den
    coulomb = rng.uniform(0.5, 20, n) * (1.0 if friction else 0.0)
    coulomb[rng.random(n) < 0.2] = 0.0
    params = np.array([h * (ke * (1 - beta) + viscous), h * stiffness, h * ke, (jr / 0.5) / den,
                       1 / den, beta, coulomb, h * r / den, r])
    link = np.concatenate([rng.normal(size=n), 0.1 * rng.normal(size=n)])
    motor = np.concatenate([r * (link[:n] + 1e-3 * rng.normal(size=n)), r * link[n:]])
    aux = np.concatenate([rng.normal(size=n), coulomb * rng.choice([-1.0, 0.0, 1.0], n),
                          link])
    for a in (link, motor, aux):
        a.flags.writeable = False  # as the simulator's state arrays are
    return (link, motor, aux, M, rng.normal(size=n) * 10, rng.normal(size=n),
            rng.normal(size=n) * 0.5, params, h, substeps, h * substeps)


def test_each_compiled_function_has_one_signature_and_compiles_no_other():
    from drake_topt.systems.arm_step import arm_update, coulomb_friction_step

    rng = np.random.default_rng(0)
    for n in (1, 2, 6, 7):
        for fortran in (True, False):
            arm_update(*_random_step_inputs(rng, n, fortran=fortran))
    W = np.eye(3)  # writable, C-ordered: converted to the declared read-only type
    coulomb_friction_step(W, np.array([1.0, -1.0, 0.0]), np.ones(3), np.zeros(3))
    for name, _ in arm_step.SIGNATURES:
        function = getattr(arm_step, name)
        assert len(function.signatures) == 1, (name, function.signatures)
    with pytest.raises(TypeError):  # compilation is closed: no silent second signature
        coulomb_friction_step(W.astype(np.float32), np.zeros(3), np.ones(3), np.zeros(3))


def test_nothing_is_started_in_the_background_when_the_step_is_cached(monkeypatch):
    arm_step.compile_all()
    started = []
    # A compilation an earlier test started in this process (the CLI's and the study's start
    # one) is not this test's: forget it.
    monkeypatch.setattr(step_loader, "_process", None)
    monkeypatch.setattr(step_loader.subprocess, "Popen", lambda *a, **k: started.append(a))
    assert step_loader.compile_in_background() is False
    assert step_loader.arm_update_function() == (arm_step.compile_all(), True)
    assert started == [] and not step_loader.compiling()


@pytest.mark.parametrize("friction", [True, False])
def test_the_plain_python_step_is_bitwise_the_compiled_one(friction):
    compiled = arm_step.compile_all()
    python = arm_step.python_arm_update()
    assert python is not compiled and not hasattr(python, "signatures")
    rng = np.random.default_rng(1)
    for n in (1, 2, 3, 6, 7):
        for _ in range(20):
            args = _random_step_inputs(rng, n, friction=friction)
            for got, want in zip(python(*args), compiled(*args)):
                assert np.array_equal(got, want)


def test_an_uncompiled_arm_hands_over_to_the_compiled_step_mid_run(monkeypatch):
    robot = make_robot()
    plan, drive = make_bang_bang_plan(robot), flexible_drive(robot)
    compiled_run = simulate(robot, plan, drive=drive)
    polls = []

    def compiled_if_ready():
        polls.append(1)
        return None if len(polls) < 4 else arm_step.compile_all()

    monkeypatch.setattr(step_loader, "arm_update_function",
                        lambda: (arm_step.python_arm_update(), False))
    monkeypatch.setattr(step_loader, "compiled_if_ready", compiled_if_ready)
    lines = []
    handed_over = simulate(robot, plan, drive=drive, progress=lines.append)
    # Ready at the fourth poll, every POLL_PERIODS servo periods: after 0.2 s of the 1.1 s.
    assert len(polls) == 4
    assert any("compiled in the background" in line for line in lines)
    for name in SERIES:
        assert np.array_equal(getattr(handed_over, name), getattr(compiled_run, name)), name


_FIRST_RUN = """
import json, sys, time
sys.path.insert(0, {here!r})
import numpy as np
from test_simulation import flexible_drive, make_robot, make_smooth_plan
from drake_topt.simulation import simulate
from drake_topt.systems import arm_step, step_loader

out = {{"cached_before": arm_step.is_cached()}}
robot = make_robot()
plan, drive = make_smooth_plan(robot), flexible_drive(robot)
lines = []
first = simulate(robot, plan, drive=drive, progress=lines.append)
out["announced"] = any("compiled in the background" in line for line in lines)
deadline = time.monotonic() + 600.0
while step_loader.compiling() and time.monotonic() < deadline:
    time.sleep(0.1)
out["cached_after"] = arm_step.is_cached()
lines = []
second = simulate(robot, plan, drive=drive, progress=lines.append)
out["second_announced"] = any("compiled in the background" in line for line in lines)
out["loaded"] = arm_step.is_loaded()
out["identical"] = all(np.array_equal(getattr(first, k), getattr(second, k))
                       for k in {series!r})
print(json.dumps(out))
"""


@pytest.mark.slow
def test_the_first_simulation_in_an_empty_cache_finishes_and_fills_it(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba_cache"),
           "DRAKE_TOPT_BACKGROUND_COMPILE": "1",
           "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH"))
                                         if p)}
    env.pop("NUMBA_DISABLE_JIT", None)
    done = subprocess.run([sys.executable, "-c", _FIRST_RUN.format(here=str(HERE),
                                                                   series=SERIES)],
                          env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    # Empty cache: the first run stepped uncompiled while a background process compiled; the
    # second, after it, ran compiled, with the same results to the last bit.
    assert out == {"cached_before": False, "announced": True, "cached_after": True,
                   "second_announced": False, "loaded": True, "identical": True}, out
    # A later process finds the compiled step in the cache.
    probe = subprocess.run([sys.executable, "-c", "from drake_topt.systems import step_loader; "
                            "print(step_loader.arm_update_function()[1])"],
                           env=env, capture_output=True, text=True, timeout=300)
    assert probe.returncode == 0 and probe.stdout.strip() == "True", probe.stderr[-3000:]
