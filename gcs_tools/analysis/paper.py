"""`quadsitl paper`: the paper's Section 4 comparison, in one process.

Runs the scenario once per controller (the nested adaptive one with both mass laws, CLATC, ASMC, PD, PX4's cascade), prints
Table 2 (fitness) and Table 3 (efforts) beside the paper's published columns, the
mass-estimate settling time, and writes summary.json, one CSV per run and the figures.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from contract.csvlog import write_rows
from fcu.config import Controller, FlightConfig, controller_named
from fcu.core.thrust import lyapunov_p
from gcs_tools import background
from gcs_tools.analysis.metrics import (
    EFFORT_KEYS,
    FITNESS_STATES,
    SETTLED_AFTER_S,
    effort_table,
    fitness_table,
    payload_event_metrics,
    sweep_metrics,
    z_error_m,
)
from gcs_tools.files import write_json
from gcs_tools.inproc_runner import COLUMNS, RunResult, run_inproc, run_name, scenario_config
from sim.scenario import Scenario

# Table 2 and Table 3 of the paper, as published (fitness in %).
PAPER_TABLE2 = {
    "clatc": {"p": 99.2716, "q": 90.4057, "r": 92.9030, "phi": 98.8907, "theta": 99.8651,
              "x": 99.9659, "y": 99.9450, "z": 93.2952, "avg": 96.8178},
    "asmc": {"p": 97.2657, "q": 90.3576, "r": 89.5838, "phi": 97.5545, "theta": 99.6649,
             "x": 99.9725, "y": 99.6831, "z": 99.3774, "avg": 96.6824},
    "nested-adaptive": {"p": 99.9223, "q": 99.2270, "r": 99.3781, "phi": 98.5617, "theta": 99.9276,
                        "x": 99.9973, "y": 99.9962, "z": 99.4648, "avg": 99.5594},
}
# The extracted Table 3 has no row labels; the fourth row is the thrust (the text: "the
# total thrust effort for CLATC was less than our method"), the first three the torques.
PAPER_TABLE3 = {
    "clatc": {"tau_p": 55.7138, "tau_q": 17.2888, "tau_r": 8.1215e3, "u": 1.1879e4},
    "asmc": {"tau_p": 2.4230e3, "tau_q": 2.4419e5, "tau_r": 4.9736e5, "u": 1.6565e5},
    "nested-adaptive": {"tau_p": 106.9775, "tau_q": 9.8360, "tau_r": 7.7383e3, "u": 1.4615e4},
}


def run_configs(base: FlightConfig, controllers: list[str]) -> list[FlightConfig]:
    """One config per run: "nested-adaptive" gives two (the lyapunov and the paper mass law)."""
    out = []
    for c in map(controller_named, controllers):
        if c == Controller.NESTED_ADAPTIVE:
            out.append(dataclasses.replace(base, controller=c,
                                           thrust=dataclasses.replace(base.thrust, mass_law="lyapunov")))
            out.append(paper_law(base))
        else:
            out.append(dataclasses.replace(base, controller=c))
    return out


def paper_law(base: FlightConfig) -> FlightConfig:
    """The nested adaptive controller with P_m = I. In the paper preset that is the paper's law with its own gamma; in
    other presets gamma is scaled by the Lyapunov P_m[1, 1] so both laws have the same gain
    on e2 and differ only by the e1 term (a P_m = I with the Lyapunov law's gamma diverges)."""
    th = base.thrust
    gamma = th.gamma
    if base.preset != "paper":
        P = lyapunov_p(th.ka_n_per_m, th.kb_ns_per_m, base.vehicle.mass_nominal_kg, th.q_diag)
        gamma = th.gamma * float(P[1, 1])
    return dataclasses.replace(base, controller=Controller.NESTED_ADAPTIVE,
                               thrust=dataclasses.replace(th, mass_law="paper", gamma=gamma))


def summarise(result: RunResult, scenario: Scenario) -> dict:
    """One run's summary: Table 2's fitness over the scenario's window, Table 3's effort,
    the figures of each payload event (gcs_tools.analysis.metrics), ``mass_settle_s`` the first
    event's settling time, ``z_offset_after_step_m`` the mean of z - z_d over the first
    event's statistics window (from SETTLED_AFTER_S after it to the next); None where the
    run diverged."""
    c = result.cols
    ok = result.diverged_at_s is None
    fit = fitness_table(c, scenario.fitness_window_s) if ok else {k: None for k in (*FITNESS_STATES, "avg")}
    eff = effort_table(c, result.dt_s) if ok else {k: None for k in EFFORT_KEYS}
    events = payload_event_metrics(c) if ok else []
    z_offset = None
    if events:
        t, first = c["t_s"], events[0]
        nxt = events[1].t_s if len(events) > 1 else np.inf
        after = (t >= first.t_s + SETTLED_AFTER_S - 1e-9) & (t < nxt - 1e-9)
        z_offset = float(np.mean(z_error_m(c)[after])) if after.any() else None
    return {
        "controller": result.config.controller,
        "run": result.name,
        "mass_law": (result.config.thrust.mass_law if result.config.controller == Controller.NESTED_ADAPTIVE
                     else "hover-thrust-ekf" if result.config.controller == Controller.PX4_CASCADE else "fixed"),
        "fitness_pct": fit,
        "effort": eff,
        "mass_settle_s": events[0].settle_s if events else None,
        "payload_events": [e.as_dict() for e in events],
        "mass_est_final_kg": float(c["mass_est_kg"][-1]),
        "mass_true_final_kg": float(c["mass_true_kg"][-1]),
        "z_offset_after_step_m": z_offset,
        "w3_hat_final_kgm2": [float(c[f"w3_hat_{a}"][-1]) for a in "pqr"],
        "w3_at_bound_pct": _w3_at_bound_pct(c, result.config) if ok else None,
        "sweeps": sweep_metrics(c, result.config.excitation) if ok else [],
        "saturated_fraction": float(np.mean(c["saturated"])),
        "diverged_at_s": result.diverged_at_s,
        "wall_s": result.wall_s,
        "steps": result.steps,
        "inner_rate_hz": result.config.inner_rate_hz,
        "outer_rate_hz": result.config.outer_rate_hz,
        "delay_steps": result.config.delay_steps,
        "gamma_m": result.config.thrust.gamma,
    }


def _w3_at_bound_pct(c, config) -> list[float] | None:
    """Per axis (p, q, r), the share of the run's samples (%) with w3_hat at its projection
    bound (config.rate.inertia_bounds_scale x the nominal inertia); None without one."""
    if config.rate.inertia_bounds_scale is None:
        return None
    lo, hi = config.rate.inertia_bounds_scale
    out = []
    for a, nominal in zip("pqr", config.vehicle.inertia_nominal_kgm2, strict=True):
        w = c[f"w3_hat_{a}"]
        tol = 1e-9 * nominal
        out.append(float(100.0 * np.mean((np.abs(w - lo * nominal) <= tol) | (np.abs(w - hi * nominal) <= tol))))
    return out


def write_csv(path: Path, cols: dict[str, np.ndarray]) -> None:
    write_rows(str(path), COLUMNS, np.column_stack([cols[c] for c in COLUMNS]))


def _fmt(v: float | None, width: int = 10) -> str:
    if v is None or not np.isfinite(v):
        return "-".rjust(width)
    if abs(v) >= 1e4 or (abs(v) < 1e-2 and v != 0.0):
        return f"{v:.3e}".rjust(width)
    return f"{v:.4f}".rjust(width)


def format_tables(summary: dict) -> str:
    runs = summary["runs"]
    names = [r["run"] for r in runs]
    pub = [k for k in (Controller.NESTED_ADAPTIVE, Controller.CLATC, Controller.ASMC)
           if any(r["controller"] == k for r in runs)]
    labels = [*names, *(f"paper:{k}" for k in pub)]
    w = max(14, *(len(n) + 2 for n in labels))  # a column as wide as its longest name
    nw = max(14, *(len(n) for n in names))
    head = "".join(n.rjust(w) for n in labels)
    lines = [f"Table 2 - fitness (%) over t in {summary['fitness_window_s']} s "
             f"({summary['scenario']}, preset {summary['preset']})",
             "state".ljust(8) + head]
    for s in (*FITNESS_STATES, "avg"):
        row = s.ljust(8) + "".join(_fmt(r["fitness_pct"][s], w) for r in runs)
        row += "".join(_fmt(PAPER_TABLE2[k][s], w) for k in pub)
        lines.append(row)
    lines += ["", "Table 3 - control effort (integral of the square over the run)",
              "input".ljust(8) + head]
    for s in ("u", "tau_p", "tau_q", "tau_r"):
        row = s.ljust(8) + "".join(_fmt(r["effort"][s], w) for r in runs)
        row += "".join(_fmt(PAPER_TABLE3[k][s], w) for k in pub)
        lines.append(row)
    lines += ["", "Mass estimate after the payload step (within 2 % for good)"]
    for r in runs:
        st = r["mass_settle_s"]
        extra = f", z offset {r['z_offset_after_step_m'] * 1000:+.2f} mm" if r["z_offset_after_step_m"] is not None else ""
        state = f"diverged at {r['diverged_at_s']:.3f} s" if r["diverged_at_s"] is not None else (
            f"settles in {st:.3f} s" if st is not None else "does not settle")
        lines.append(f"  {r['run']:<{nw}} m_hat {r['mass_est_final_kg']:.4f} kg (true "
                     f"{r['mass_true_final_kg']:.4f}), {state}{extra}")
        events = r.get("payload_events") or []
        for e in events if len(events) > 1 else ():  # one event: the line above says it all
            st = f"within 2 % in {e['settle_s']:.3f} s" if e["settle_s"] is not None else "not within 2 % before the next"
            stats = (f", then mean {e['mhat_err_pct']:+.2f} % std {e['mhat_std_pct']:.2f} %"
                     if e["mhat_err_pct"] is not None else "")
            lines.append(f"      {e['kind']} at {e['t_s']:.2f} s (true {e['mass_after_kg']:.3f} kg): {st}{stats}, "
                         f"z dip {e['z_dip_mm']:+.1f} mm")
    bounded = [r for r in runs if r.get("w3_at_bound_pct") is not None and r["controller"] in (Controller.NESTED_ADAPTIVE, Controller.CLATC)]
    if bounded:
        lines += ["", "w3_hat (the inertia estimate) at its projection bound, % of the run (p, q, r)"]
        for r in bounded:
            lines.append(f"  {r['run']:<{nw}} " + ", ".join(f"{v:.1f} %" for v in r["w3_at_bound_pct"]))
    if any(r.get("sweeps") for r in runs):
        lines += ["", "Inertia estimate after each system-identification sweep (within 15 % for good)"]
        for r in runs:
            for e in r.get("sweeps") or ():
                st = (f"within 15 % {e['settle_s']:.2f} s after its start" if e["settle_s"] is not None
                      else "not within 15 % by the next payload event")
                lines.append(f"  {r['run']:<{nw}} {e['axis']:<5} at {e['t_s']:6.2f} s: w3_hat {e['w3_hat_kgm2']:.4f} kg m^2 "
                             f"(true {e['inertia_true_kgm2']:.4f}, {e['err_end_pct']:+.1f} %), {st}")
    return "\n".join(lines)


def run_paper(scenario: Scenario, preset_name: str | None, controllers: list[str],
              out_dir: Path | None, *, plots: bool = True, progress: bool = True) -> dict:
    base, reference = scenario_config(scenario)
    if preset_name is not None and preset_name != base.preset:
        from fcu.config import override, preset

        base = override(preset(preset_name), {k: v for k, v in scenario.fcu_table.items() if k != "preset"})
    configs = run_configs(base, controllers)
    results = []
    bar = None
    if progress:
        from tqdm import tqdm

        n = round(scenario.duration_s * 1e6 / base.inner_period_us)
        bar = tqdm(total=n * len(configs), unit="step", unit_scale=True, file=sys.stderr,
                   desc="quadsitl paper", dynamic_ncols=True)
    # Each run's CSV is written by a forked child while the next run flies (gcs_tools.background).
    writers = []  # per run: its writer process, None where there is no fork
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    try:
        for cfg in configs:
            if bar is not None:
                bar.set_postfix_str(run_name(cfg))
            res = run_inproc(scenario, cfg, reference, progress=bar.update if bar else None)
            results.append(res)
            if out_dir is not None:
                writers.append(background.start(write_csv, out_dir / f"{res.name}.csv", res.cols))
    finally:
        if bar is not None:
            bar.close()
    summary = {
        "scenario": scenario.name,
        "preset": base.preset,
        "source": scenario.source,
        "duration_s": scenario.duration_s,
        "fitness_window_s": list(scenario.fitness_window_s),
        "runs": [summarise(r, scenario) for r in results],
        "paper_table2": PAPER_TABLE2,
        "paper_table3": PAPER_TABLE3,
    }
    if out_dir is not None:
        write_json(out_dir / "summary.json", summary)
        for r, w in zip(results, writers, strict=True):
            if w is None:
                write_csv(out_dir / f"{r.name}.csv", r.cols)
        if plots:
            from gcs_tools.analysis.plots import paper_figures

            paper_figures(results, scenario, out_dir)
        procs = [p for p in writers if p is not None]
        if any(code != 0 for code in background.wait_all(procs)):
            raise RuntimeError(f"writing a run's CSV in {out_dir} failed")
    return summary

