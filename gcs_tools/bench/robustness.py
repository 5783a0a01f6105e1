"""`quadsitl bench robustness`: controllers x sensor noise x wind on one scenario, in process.

Every cell of the grid flies the scenario (default ``realistic``) once with ``run_inproc`` on
the same seeds, changed only by:

* the controller (``nested-adaptive`` with the scenario's mass law, ``px4-cascade``, ``pd``, ``clatc``, ``asmc``);
* the sensor-noise scale ``k``: every noise figure of the scenario's ``[sensors]`` is
  multiplied by ``k`` -- the IMU's noise densities, bias random walks and turn-on bias sigmas,
  the barometer's noise std, the mocap's position and attitude std, the GPS's noise scale
  (its model's every noise figure and the accuracies it reports). Rates, latencies and dropouts are kept: ``k = 0`` is the noise
  off on the same sensor path (the same IMU and position rates, the same 10 ms mocap latency,
  the same estimator), not the truth;
* the wind: ``none`` is still air (the ``[wind]`` table removed: no steady wind, no
  turbulence, no gusts; drag stays), ``light``/``moderate``/``severe`` set the Dryden
  turbulence level and keep the scenario's steady wind and gusts.

``--seed N`` sets the sensors' seed to N and the wind's to N + 1 in every cell (default: the
scenario's seeds). A run is deterministic: the same grid and seed give the same numbers.

Per run, gcs_tools.analysis.metrics.run_metrics (each figure defined in the README's "Metrics"):
``fitness_avg_pct`` and ``fitness_pct`` (eq. 38 over the scenario's fitness window, as
`quadsitl paper`), per payload event (``events``) its z dip, m_hat's settling time, mean
error and spread, the mass since the event; ``peak_tilt_deg``; ``effort`` (Table 3, ``tau``
the torques' total). m_hat is the thrust law's ``mass_est_kg``: the adaptive estimate for
ours, the mass equivalent of the hover-thrust estimate for px4 (m = hover_thrust 4 T_max / g),
the fixed nominal mass for pd, clatc and asmc. And:

* ``diverged``: the plant left its envelope and the sim stopped the run (no metrics), the
  run raised (``error``; no metrics), or it flew to the end but lost: a non-finite state, a
  tilt beyond 90 deg or a position error beyond 5 m (the metrics kept);
  ``diverged_at_s`` and ``diverged_reason`` say when and which. Recorded, never fatal.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

from fcu.config import ConfigError, Controller, controller_named
from gcs_tools.analysis.metrics import DIP_WINDOW_S, SETTLED_AFTER_S, run_metrics, tilt_deg
from gcs_tools.bench.pool import map_jobs
from gcs_tools.files import write_json

DEFAULT_SCENARIO = "realistic"
DEFAULT_CONTROLLERS = (Controller.NESTED_ADAPTIVE, Controller.PX4_CASCADE, Controller.PD)
DEFAULT_NOISE = (0.0, 1.0, 2.0, 4.0)
DEFAULT_WIND = ("none", "light", "moderate")
WIND_LEVELS = ("none", "light", "moderate", "severe")
DEFAULT_WORKERS = 2
LOST_POS_ERR_M = 5.0  # a run the sim did not stop but this far from its reference is lost

# [sensors] fields scaled by the noise factor: (table, field) -> the parsed config's attribute.
_IMU_NOISE = ("gyro_noise_density_radps_rthz", "gyro_random_walk_radps2_rthz", "gyro_turn_on_bias_sigma_radps",
              "accel_noise_density_mps2_rthz", "accel_random_walk_mps3_rthz", "accel_turn_on_bias_sigma_mps2")
_MOCAP_NOISE = ("pos_std_m", "att_std_rad")


# ---------------------------------------------------------------------------------------------
# options

def parse_list(text: str | list | tuple, option: str) -> list[str]:
    items = [s.strip() for s in text.split(",")] if isinstance(text, str) else [str(s).strip() for s in text]
    items = [s for s in items if s]
    if not items:
        raise ConfigError(f"{option}: give at least one value")
    return items


def check_grid(controllers, noise, wind, workers: int = 1) -> tuple[list[str], list[float], list[str]]:
    """The grid's axes, checked: a ConfigError naming the option and the bad value."""
    try:
        ctrl = [controller_named(c) for c in parse_list(controllers, "--controllers")]
    except ConfigError as exc:
        raise ConfigError(f"--controllers: {exc}") from None
    if len(set(ctrl)) != len(ctrl):
        raise ConfigError(f"--controllers: a controller is given twice: {','.join(ctrl)}")
    scales = []
    for s in parse_list(noise, "--noise"):
        try:
            v = float(s)
        except ValueError:
            raise ConfigError(f"--noise: {s!r} is not a number (noise scales, e.g. 0,1,2,4)") from None
        if not math.isfinite(v) or v < 0.0:
            raise ConfigError(f"--noise: the noise scale must be a finite number >= 0, got {s}")
        scales.append(v)
    winds = parse_list(wind, "--wind")
    for w in winds:
        if w not in WIND_LEVELS:
            raise ConfigError(f"--wind: unknown wind {w!r}; expected some of {', '.join(WIND_LEVELS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"--workers: must be an integer >= 1, got {workers!r}")
    return ctrl, scales, winds


# ---------------------------------------------------------------------------------------------
# the scenario of one cell

def noise_changes(scenario, scale: float) -> dict:
    """scenario_variant changes multiplying every noise figure of ``scenario.sensors``."""
    s = scenario.sensors
    out = {f"sensors.imu.{f}": getattr(s.imu, f) * scale for f in _IMU_NOISE}
    if s.baro is not None:
        out["sensors.baro.noise_std_pa"] = s.baro.noise_std_pa * scale
    if s.mag is not None:
        out.update({f"sensors.mag.{f}": getattr(s.mag, f) * scale
                    for f in ("noise_density_gauss_rthz", "random_walk_gauss_ps_rthz", "turn_on_bias_sigma_gauss")})
    if s.position == "mocap":
        out.update({f"sensors.mocap.{f}": getattr(s.mocap, f) * scale for f in _MOCAP_NOISE})
    elif s.position == "gps":  # the receiver's model scaled as a whole (and what it reports)
        out["sensors.gps.noise_scale"] = s.gps.noise_scale * scale
    return out


def cell_changes(scenario, scale: float, wind: str, seed: int | None) -> dict:
    changes = noise_changes(scenario, scale)
    if seed is not None:
        changes["sensors.seed"] = int(seed)
    if wind == "none":
        changes["wind"] = None  # the whole table: no steady wind, no turbulence, no gusts
    else:
        changes["wind.turbulence"] = wind
        if seed is not None:
            changes["wind.seed"] = int(seed) + 1
    return changes


# ---------------------------------------------------------------------------------------------
# one run

def lost(cols: dict) -> tuple[float, str] | None:
    """(time, why) of the first sample where a run the sim did not stop is lost anyway:
    a non-finite state, a tilt beyond 90 deg (flipped) or a position error beyond
    LOST_POS_ERR_M; None if none."""
    t = cols["t_s"]
    pos = np.stack([cols[c] for c in ("x_m", "y_m", "z_m")])
    err = np.linalg.norm(pos - np.stack([cols[c + "_d"] for c in ("x_m", "y_m", "z_m")]), axis=0)
    tilt = tilt_deg(cols)
    checks = ((~np.isfinite(pos).all(axis=0) | ~np.isfinite(tilt), "a non-finite state"),
              (tilt > 90.0, "flipped (tilt > 90 deg)"),
              (err > LOST_POS_ERR_M, f"position error > {LOST_POS_ERR_M:g} m"))
    first = [(float(t[np.argmax(bad)]), why) for bad, why in checks if bad.any()]
    return min(first) if first else None


def run_cell(job: dict) -> dict:
    """Fly one cell (``job``: index, controller, noise, wind, text, source); never raises."""
    from gcs_tools.inproc_runner import run_inproc, scenario_config
    from sim.scenario import loads_scenario

    out = {k: job[k] for k in ("index", "controller", "noise", "wind")}
    out.update(run=None, diverged=False, diverged_at_s=None, diverged_reason=None, error=None, wall_s=None)
    t0 = time.perf_counter()
    try:
        scenario = loads_scenario(job["text"], job["source"])
        base, reference = scenario_config(scenario)
        cfg = dataclasses.replace(base, controller=job["controller"])
        out["mass_law"] = (cfg.thrust.mass_law if cfg.controller == Controller.NESTED_ADAPTIVE
                           else "hover-thrust-ekf" if cfg.controller == Controller.PX4_CASCADE else "fixed")
        result = run_inproc(scenario, cfg, reference)
        out["run"] = result.name
        out["steps"] = result.steps
        if result.diverged_at_s is not None:
            out.update(diverged=True, diverged_at_s=float(result.diverged_at_s),
                       diverged_reason="the plant left its envelope (sim.diverged)")
        else:
            out.update(run_metrics(result.cols, scenario.fitness_window_s, result.dt_s))
            why = lost(result.cols)
            if why is not None:
                out.update(diverged=True, diverged_at_s=why[0], diverged_reason=why[1])
    except Exception as exc:  # a run that raises is recorded, not fatal
        out.update(diverged=True, diverged_reason="raised", error=f"{type(exc).__name__}: {exc}")
    out["wall_s"] = time.perf_counter() - t0
    return out


# ---------------------------------------------------------------------------------------------
# the grid

def run_robustness(scenario: str = DEFAULT_SCENARIO, controllers=DEFAULT_CONTROLLERS, noise=DEFAULT_NOISE,
                   wind=DEFAULT_WIND, *, seed: int | None = None, workers: int = DEFAULT_WORKERS,
                   changes: dict | None = None, progress: bool = True) -> dict:
    """Fly the grid; returns the summary (``runs`` in grid order: controller, noise, wind).

    ``changes``: scenario_variant changes applied to the scenario first (a shorter
    ``duration_s``, other gains, ...)."""
    from sim.scenario import loads_scenario, scenario_variant

    ctrl, scales, winds = check_grid(controllers, noise, wind, workers)
    base_changes = dict(changes or {})
    source = str(scenario)
    base = loads_scenario(scenario_variant(scenario, **base_changes), source)
    if base.sensors.truth:
        raise ConfigError(f"{source}: flies on the truth ([sensors] truth = true): the noise scales need a "
                          "scenario with sensors (truth = false), such as realistic")
    texts = {}
    for k in scales:
        for w in winds:
            texts[k, w] = scenario_variant(scenario, **{**base_changes, **cell_changes(base, k, w, seed)})
    jobs = [{"index": i, "controller": c, "noise": k, "wind": w, "text": texts[k, w], "source": source}
            for i, (c, k, w) in enumerate((c, k, w) for c in ctrl for k in scales for w in winds)]
    t0 = time.perf_counter()
    results = _run_jobs(jobs, workers, progress)
    wall = time.perf_counter() - t0
    results.sort(key=lambda r: r["index"])
    return {
        "scenario": base.name, "source": source, "changes": base_changes,
        "duration_s": base.duration_s, "fitness_window_s": list(base.fitness_window_s),
        "payload_events_s": [te for te in sorted(base.payload_step_times_s()) if te < base.duration_s],
        "seed": seed, "sensors_seed": seed if seed is not None else base.sensors.seed,
        "wind_seed": (seed + 1 if seed is not None else (base.wind.seed if base.wind else None)),
        "controllers": ctrl, "noise": scales, "wind": winds,
        "noise_note": "noise xk multiplies every [sensors] noise density, bias random walk, turn-on bias "
                      "sigma and std; x0 = the noise off on the same sensor path (rates, latency, estimator)",
        "wind_note": "none = still air (no steady wind, no turbulence); light/moderate/severe = the Dryden "
                     "level with the scenario's steady wind",
        "workers": workers, "runs": results, "n_runs": len(results),
        "n_diverged": sum(r["diverged"] for r in results),
        "wall_s": wall, "runs_per_s": len(results) / wall if wall > 0 else None,
    }


def _run_jobs(jobs: list[dict], workers: int, progress: bool) -> list[dict]:
    bar = None
    if progress:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        bar = Progress(TextColumn("robustness"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                       TextColumn("{task.description}"), console=Console(stderr=True), transient=False)
    results = []
    task = None
    try:
        if bar is not None:
            bar.start()
            task = bar.add_task("", total=len(jobs))

        def done(r):
            results.append(r)
            if bar is not None:
                state = "diverged" if r["diverged"] else f"{r['wall_s']:.1f} s"
                bar.update(task, advance=1, description=f"{r['controller']} x{r['noise']:g} {r['wind']}: {state}")

        for r in map_jobs(run_cell, jobs, workers):
            done(r)
    finally:
        if bar is not None:
            bar.stop()
    return results


# ---------------------------------------------------------------------------------------------
# output

HEADERS = ("controller", "noise", "wind", "fitness %", "z dip mm", "m̂ ±2 % s", "m̂ err %", "m̂ std %",
           "tilt °", "effort u", "effort τ", "diverged")


def _f(v, fmt: str) -> str:
    return "–" if v is None else format(v, fmt)


def _per_event(r: dict, key: str, fmt: str) -> str:
    return " / ".join(_f(e[key], fmt) for e in r["events"]) or "–"


def table_rows(summary: dict) -> list[list[str]]:
    rows = []
    for r in summary["runs"]:
        name = r["run"] or r["controller"]
        head = [name, f"×{r['noise']:g}", r["wind"]]
        div = "no"
        if r["diverged"]:
            div = (f"yes, {r['diverged_reason']} at {r['diverged_at_s']:.2f} s" if r["diverged_at_s"] is not None
                   else f"yes, {(r['error'] or '')[:60]}")
        if "events" not in r:  # stopped by the sim, or raised: no metrics
            rows.append(head + ["–"] * 8 + [div])
            continue
        rows.append(head + [
            _f(r["fitness_avg_pct"], ".2f"), _per_event(r, "z_dip_mm", "+.1f"), _per_event(r, "settle_s", ".2f"),
            _per_event(r, "mhat_err_pct", "+.2f"), _per_event(r, "mhat_std_pct", ".2f"),
            _f(r["peak_tilt_deg"], ".1f"), _f(r["effort"]["u"], ".4g"), _f(r["effort"]["tau"], ".3g"), div])
    return rows


def caption(summary: dict) -> str:
    ev = ", ".join(f"{t:g} s" for t in summary["payload_events_s"]) or "none"
    seeds = f"sensors seed {summary['sensors_seed']}, wind seed {summary['wind_seed']}"
    return (f"robustness on {summary['scenario']} ({summary['duration_s']:g} s, fitness over "
            f"{summary['fitness_window_s']} s, payload events at {ev}; {seeds}). Per event "
            f"'a / b': z dip = extreme of z - z_d within {DIP_WINDOW_S:g} s (mm), m̂ ±2 % = settling time (s; – "
            f"never), m̂ err/std over [t_e + {SETTLED_AFTER_S:g} s, next event) in % of the true mass (px4: the hover-thrust mass; "
            f"pd: fixed). {summary['noise_note']}. {summary['wind_note']}. Effort: Table 3, ∫u² and "
            f"∫(τp² + τq² + τr²).")


def footer(summary: dict) -> str:
    return (f"{summary['n_runs']} runs, {summary['n_diverged']} diverged, {summary['wall_s']:.1f} s wall with "
            f"{summary['workers']} workers, {summary['runs_per_s']:.3f} runs/s")


def format_markdown(summary: dict) -> str:
    lines = [caption(summary), "", "| " + " | ".join(HEADERS) + " |", "|" + "---|" * len(HEADERS)]
    lines += ["| " + " | ".join(row) + " |" for row in table_rows(summary)]
    lines += ["", footer(summary), ""]
    return "\n".join(lines)


def print_table(summary: dict, file=None) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = Console(file=file or sys.stdout)
    if not console.is_terminal:
        console = Console(file=file or sys.stdout, width=200)
    table = Table(title=f"quadsitl bench robustness: {summary['scenario']}", caption=escape(caption(summary)),
                  caption_justify="left")
    for i, h in enumerate(HEADERS):
        table.add_column(h, justify="left" if i in (0, 2) else "right", no_wrap=i != len(HEADERS) - 1)
    last = None
    for r, row in zip(summary["runs"], table_rows(summary), strict=True):
        if last is not None and r["controller"] != last:
            table.add_section()
        last = r["controller"]
        table.add_row(*(escape(c) for c in row), style="red" if r["diverged"] else None)
    console.print(table)
    console.print(escape(footer(summary)))


def cmd_robustness(args) -> int:
    """`quadsitl bench robustness`: fly the grid, print the table, write --json / --markdown."""
    changes = {}
    if args.duration is not None:
        from sim.scenario import loads_scenario, scenario_variant

        sc = loads_scenario(scenario_variant(args.scenario or DEFAULT_SCENARIO), str(args.scenario))
        w0, w1 = sc.fitness_window_s
        changes = {"duration_s": args.duration,
                   "metrics.fitness_window_s": [w0 if w0 < args.duration else 0.0, args.duration]}
    summary = run_robustness(args.scenario or DEFAULT_SCENARIO, args.controllers or ",".join(DEFAULT_CONTROLLERS),
                             args.noise, args.wind,
                             seed=args.seed, workers=args.workers, changes=changes,
                             progress=not args.no_progress)
    print_table(summary)
    if args.json:
        write_json(args.json, summary)
    if args.markdown:
        Path(args.markdown).write_text(format_markdown(summary))
    return 0
