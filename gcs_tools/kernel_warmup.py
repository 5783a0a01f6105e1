"""Compiling the flight core and the plant on a cold numba cache, on both cores.

Warm, numba loads the compiled code from its cache (``__pycache__``) in about 0.2 s. Cold
(the first run after a checkout, or after a kernel's source changed) the fcu compiles its
whole cascade (fcu.core.kernel.core_step, about 6 s on one core) and the sim its plant
(about 2 s). Two things shorten that first run; both only order compilations, so the code
and the results are the same:

- ``compile_flight_core``: a forked child compiles the outer loop's half of core_step while
  this process compiles the inner loop's; both land in the cache, and FlightCore's first
  call links them from there (about 3 s instead of 6); in process, a second child compiles
  the plant meanwhile. Not where there is no fork or other threads run (a Dask worker):
  FlightCore and Simulation then compile it all, as before.
- ``sim_warmup_argv``: a launcher (gcs_tools.launch.stack.Stack.start_fcu, when ``sim_is_cold``)
  starts `python -m sim.plant_warmup` next to the fcu, so the plant compiles while the fcu does,
  not after it (the sim starts once the fcu has its port).
"""

from __future__ import annotations

import sys
import threading

from contract.jitcache import cache_is_cold
from fcu.config import Controller
from gcs_tools import background


def _core_step_halves():
    from numba import types

    f8 = types.float64
    arr, iarr, t3 = types.Array(f8, 1, "C"), types.Array(types.int64, 1, "C"), types.UniTuple(f8, 3)
    # the signatures core_step calls them with (its own arguments: arrays, 3-tuples, an int64 time)
    inner = [("inner", (arr, iarr, arr, t3, t3, f8, f8, f8))]
    outer = [("outer", (arr, arr, t3, t3, t3, t3, f8)), ("tick_outer", (iarr, types.int64)),
             ("tick_inner", (iarr, types.int64)), ("paper_sample", (arr, f8, arr)), ("delay_push", (arr, iarr))]
    return inner, outer


def _compile(entries) -> None:
    from fcu.core import kernel as K

    for name, sig in entries:
        getattr(K, name).compile(sig)


def compile_flight_core(config=None, scenario=None) -> bool:
    """On a cold cache, core_step's two halves compiled at once (this process and a forked
    child), and with ``scenario`` (a sim.scenario.Scenario flown in this process) the plant
    in a second child; True if it did. Call before the first FlightCore of ``config`` (a
    FlightConfig; controller "px4-cascade" flies in Python around other kernels: nothing to do)."""
    from fcu.core import kernel as K

    if getattr(config, "controller", None) == Controller.PX4_CASCADE:
        return False
    if not cache_is_cold(K.core_step) or threading.active_count() != 1:
        return False
    from sim.plant_warmup import warm

    inner, outer = _core_step_halves()
    # no fork here, or no process to be had: what is missing compiles where it is needed
    try:
        children = [background.start(_compile, outer)]
    except OSError:
        return False
    if children[0] is None:
        return False
    if scenario is not None and sim_is_cold():
        try:
            children.append(background.start(warm, scenario))
        except OSError:
            pass
    _compile(inner)
    for child in children:
        child.join(300.0)
        if child.is_alive():  # never seen; what is missing compiles where it is needed
            child.kill()
            child.join(5.0)
    return True


def core_is_cold() -> bool:
    """The flight core's compiled code is not in the cache yet (an fcu starting now compiles it)."""
    from fcu.core import kernel as K

    return cache_is_cold(K.core_step)


def sim_is_cold() -> bool:
    """The plant's compiled code is not in the cache yet."""
    from sim import plant_kernel

    return cache_is_cold(plant_kernel.rk4_period_io)


def sim_warmup_argv(scenario: str) -> list[str]:
    return [sys.executable, "-m", "sim.plant_warmup", scenario]
