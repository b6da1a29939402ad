"""How :class:`~drake_topt.systems.FlexibleJointArm` gets its step: compiled, or, on the first
run after installing, uncompiled while a background process compiles it.

:func:`arm_update_function` returns the compiled :func:`~drake_topt.systems.arm_step.arm_update`
when it is loaded or in Numba's cache (loading it takes a fraction of a second). When it is not
(the first simulation after installing, or after Numba or this package changed), it starts one
background process per process that compiles it into the cache (about 5 s on the 2-core
development machine, on the other core), and returns the step as plain Python
(:func:`~drake_topt.systems.arm_step.python_arm_update`: bitwise the same results, about 1-2 x
real time instead of 13-20 x); :func:`compiled_if_ready` hands over the compiled step once the
background process has finished, which the arm asks every :data:`POLL_PERIODS` update periods,
so a long first simulation finishes compiled. A single first ``simulate()`` of a bundled arm
takes about a second instead of waiting for the compilation.

A program that will simulate after other work (planning, say) can call
:func:`compile_in_background` first: the step is then compiled by the time it is needed.

Set ``DRAKE_TOPT_BACKGROUND_COMPILE=0`` to compile in the process instead (the first
simulation then waits for it); where no process can be started, that is what happens.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

__all__ = ["arm_update_function", "compiled_if_ready", "compiling", "compile_in_background",
           "POLL_PERIODS"]

#: Update periods between two checks of an uncompiled arm for the compiled step (50 ms of
#: simulated time at the default 1 kHz servo rate).
POLL_PERIODS = 50

_ENV_SWITCH = "DRAKE_TOPT_BACKGROUND_COMPILE"
# The background process: this copy of the package (its folder first on sys.path unless it is
# there already, e.g. site-packages), compiling into this process's Numba cache.
_CHILD_CODE = """import sys
root = {root!r}
sys.path.insert(0, root)
from drake_topt.systems import arm_step
arm_step.compile_all()
"""
_process = None  # the background compilation (subprocess.Popen) this process started
_owner = None    # the id of the process that started it (a forked child does not own it)


def arm_update_function():
    """``(step, compiled)``: the compiled ``arm_update`` and True if it is loaded or cached (it
    is loaded here), else its plain-Python version and False, with the compilation started in a
    background process (once per process; see the module's description)."""
    from drake_topt.systems import arm_step

    if arm_step.is_loaded() or arm_step.is_cached() or not _start_background():
        return arm_step.compile_all(), True
    return arm_step.python_arm_update(), False


def compiled_if_ready():
    """The compiled ``arm_update`` once the background compilation has finished (loaded from
    the cache it wrote, or compiled here if it could not write one), else None."""
    from drake_topt.systems import arm_step

    if not arm_step.is_loaded() and compiling():
        return None
    return arm_step.compile_all()


def compile_in_background() -> bool:
    """Start compiling the step in a background process now, if it is neither loaded nor
    cached (and background compilation is not switched off); returns whether a background
    compilation is running. Cheap when the step is cached: it only reads the cache's index."""
    from drake_topt.systems import arm_step

    return not (arm_step.is_loaded() or arm_step.is_cached()) and _start_background()


def compiling() -> bool:
    """Whether this process's background compilation is still running."""
    return _process is not None and _owner == os.getpid() and _process.poll() is None


def _start_background() -> bool:
    """Whether a background compilation is running: this process's, or one started here;
    False if it has finished (then the cache has the step, or cannot hold it), is switched off
    or cannot start."""
    global _process, _owner
    if _process is not None and _owner == os.getpid():
        return _process.poll() is None
    if os.environ.get(_ENV_SWITCH, "1").strip().lower() in ("0", "false", "no", "off"):
        return False
    if not sys.executable:
        return False
    import numba

    env = dict(os.environ)
    if numba.config.CACHE_DIR:  # the cache this process reads, also if set in code
        env["NUMBA_CACHE_DIR"] = numba.config.CACHE_DIR
    code = _CHILD_CODE.format(root=str(Path(__file__).resolve().parents[2]))
    try:
        process = subprocess.Popen([sys.executable, "-c", code], env=env,
                                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
    except OSError:
        return False
    _process, _owner = process, os.getpid()
    import threading

    threading.Thread(target=process.wait, daemon=True).start()  # reaped when it ends
    return True
