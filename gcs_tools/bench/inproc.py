"""`quadsitl bench inproc`: speed and memory of the in-process run.

Physics (Simulation.advance: RK4 substeps), control (the vehicle tick, Autopilot.step) and
the two ULogs (fcu --ulog's FlightLogger and sim --ulog's TruthLog at their default rate,
to a temporary directory) are timed apart with perf_counter around each call. Peak memory is the process's max RSS;
tracemalloc slows allocation-heavy Python several times over, so it is not on during the
timed run.
"""

from __future__ import annotations

import cProfile
import io
import pstats
import resource
import tempfile
import time
from pathlib import Path

from fcu.autopilot import Autopilot
from fcu.flight import FlightCore
from fcu.logger import FlightLogger
from gcs_tools.inproc_runner import scenario_config
from sim.scenario import loads_scenario, scenario_variant
from sim.simulation import Simulation
from sim.truth_log import TruthLog


def bench_inproc(scenario_name: str = "paper", duration_s: float | None = None,
                 profile: bool = False) -> dict:
    """Fly ``scenario_name`` (a shipped name or a file) in process for ``duration_s`` of sim
    time (s; default the scenario's, the fitness window then the whole run)."""
    changes = {} if duration_s is None else {"duration_s": duration_s,
                                             "metrics.fitness_window_s": [0.0, duration_s]}
    scenario = loads_scenario(scenario_variant(scenario_name, **changes), str(scenario_name))
    config, reference = scenario_config(scenario)
    sim = Simulation(scenario, config.inner_period_us)
    ap = Autopilot(FlightCore(config), reference=reference)
    t_ctrl = t_phys = t_log = 0.0
    pc = time.perf_counter
    prof = cProfile.Profile() if profile else None
    with tempfile.TemporaryDirectory(prefix="quadsitl-bench-") as tmp:
        fcu_log, sim_log = FlightLogger(Path(tmp) / "fcu.ulg", config), TruthLog(Path(tmp) / "sim.ulg")
        if prof:
            prof.enable()
        t0 = pc()
        while True:
            a = pc()
            cmd = ap.step(sim.fcu_state(), sim.time_usec)
            b = pc()
            fcu_log.step(ap, sim.time_usec)
            sim_log.step(sim)
            c = pc()
            t_ctrl += b - a
            t_log += c - b
            if sim.done:
                break
            sim.advance(cmd.motor_thrust_n)
            t_phys += pc() - c
        wall = pc() - t0
        if prof:
            prof.disable()
        fcu_log.close()
        sim_log.close()
        log_bytes = fcu_log.log.bytes_written + sim_log.log.bytes_written
    steps = sim.step_index
    out = {
        "scenario": scenario.name,
        "sim_s": steps * sim.step_us * 1e-6,
        "control_periods": steps,
        "physics_substeps_per_period": sim.substeps,
        "wall_s": wall,
        # the run without its logs (as `quadsitl paper` and campaigns fly): the ULogs apart below
        "steps_per_s": steps / (wall - t_log),
        "realtime_factor": steps * sim.step_us * 1e-6 / (wall - t_log),
        "control_us_per_step": 1e6 * t_ctrl / (steps + 1),
        "physics_us_per_period": 1e6 * t_phys / steps,
        "physics_us_per_substep": 1e6 * t_phys / (steps * sim.substeps),
        "control_updates_per_s": (steps + 1) / t_ctrl,
        "physics_substeps_per_s": steps * sim.substeps / t_phys,
        "ulog_us_per_period": 1e6 * t_log / (steps + 1),
        "ulog_rate_hz": 1e6 / fcu_log.interval_us if fcu_log.interval_us else 0.0,
        "ulog_kb_per_sim_s": log_bytes / 1e3 / (steps * sim.step_us * 1e-6),
        "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    if prof:
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(12)
        out["profile"] = s.getvalue()
    return out


def format_inproc(r: dict) -> str:
    lines = [
        f"in-process {r['scenario']}: {r['sim_s']:.2f} s of sim time, {r['control_periods']} control periods "
        f"x {r['physics_substeps_per_period']} RK4 substeps, {r['wall_s']:.2f} s wall with the ULogs",
        f"  overall   {r['steps_per_s']:10.0f} control periods/s  (x{r['realtime_factor']:.2f} real time)",
        f"  control   {r['control_updates_per_s']:10.0f} Autopilot.step/s  ({r['control_us_per_step']:.1f} us each)",
        f"  physics   {r['physics_substeps_per_s']:10.0f} RK4 substeps/s    ({r['physics_us_per_substep']:.1f} us each, "
        f"{r['physics_us_per_period']:.1f} us per period)",
        f"  ulog      {r['ulog_us_per_period']:10.1f} us per period  (fcu --ulog and sim --ulog at "
        f"{r['ulog_rate_hz']:g} Hz: {r['ulog_kb_per_sim_s']:.0f} kB per s of sim time)",
        f"  memory    max RSS {r['max_rss_mb']:.1f} MB",
    ]
    if "profile" in r:
        lines += ["", r["profile"]]
    return "\n".join(lines)
