"""`quadsitl demo --in-process`: the demo mission in one process, on sim time, no sockets.

The same demo.toml and demo.plan as `quadsitl demo`, flown by a scripted ground station
(sim/scenarios/demo_script.toml: upload, arm, start) through the vehicle's ground-link
protocol and the one vehicle tick; the same summary, summary.json, flight.csv and figures.
Deterministic: run it twice, get the same numbers; run the script with `quadsitl fcu
--script` in lockstep, get the same trajectory.
"""

from __future__ import annotations

import json
import sys
import time
from importlib import resources
from pathlib import Path

import numpy as np


def _shipped(name: str) -> str:
    return str(resources.files("sim.scenarios").joinpath(name))


def _fork(target, *args):
    """target(*args) in a forked child (started), or None where there is no fork."""
    import multiprocessing

    try:
        ctx = multiprocessing.get_context("fork")
    except ValueError:
        return None
    proc = ctx.Process(target=target, args=args)
    proc.start()
    return proc


def run_demo_inprocess(out: Path, *, scenario_path: str | None = None, script_path: str | None = None,
                       plots: bool = True) -> int:
    from contract.csvlog import write_rows
    from fcu.script import ScriptError, load_script
    from gcs_tools.demo import (
        demo_ok,
        format_summary,
        plot_flight,
        resolve_scenario,
        summarise_flight,
    )
    from gcs_tools.inproc import COLUMNS, run_ground_inproc
    from gcs_tools.paper import _json_safe
    from sim.scenario import load_scenario

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        scenario = load_scenario(resolve_scenario(scenario_path))
    except (OSError, ValueError) as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 2
    try:
        steps = load_script(script_path or _shipped("demo_script.toml"))
    except ScriptError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 2
    print(f"demo: in process on sim time, scenario {scenario.name}, mission {Path(_shipped('demo.plan')).name} "
          f"with a payload pickup and drop", flush=True)
    texts: list[str] = []
    run, record = run_ground_inproc(scenario, steps, log=texts.append)
    refused = [(t, what, r) for t, what, r in record.results if not r.endswith("ACCEPTED")]
    for t, what, r in refused:
        print(f"demo: FAILED: script step {what} at t = {t:.2f} s: {r}", file=sys.stderr)
    if run.diverged_at_s is not None:
        print(f"demo: FAILED: the vehicle diverged at t = {run.diverged_at_s:.3f} s", file=sys.stderr)
    cols = run.cols
    summary = summarise_flight(cols, record)
    summary["mode"] = "in-process"
    summary["scenario"] = scenario.name
    summary["wall_s"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2))
    print(f"flew {cols['t_s'][-1]:.2f} s of sim time in {run.wall_s:.2f} s wall ({run.steps} steps)")
    print(format_summary(summary), flush=True)
    # The CSV (about a second of float reprs) is written by a forked child while this
    # process draws the figures: on two cores the two take the time of the longer.
    rows = np.column_stack([cols[c] for c in COLUMNS])
    writer = _fork(write_rows, str(out / "flight.csv"), COLUMNS, rows) if plots else None
    if writer is None:
        write_rows(str(out / "flight.csv"), COLUMNS, rows)
    if plots:
        plot_flight(cols, out)
    if writer is not None:
        writer.join()
        if writer.exitcode != 0:
            print(f"demo: writing flight.csv failed (exit {writer.exitcode})", file=sys.stderr)
            return 1
    print(f"demo: wrote {out}: summary.json, flight.csv{', *.png' if plots else ''}")
    ok = (not refused and run.diverged_at_s is None and demo_ok(summary, not scenario.sensors.truth)
          and summary["landed_disarmed_s"] is not None)
    return 0 if ok else 1
