"""One campaign sample flown in process: the task a Dask worker runs.

``fly_sample(spec, k)`` builds sample k's scenario from the SPEC (gcs_tools.campaign.spec),
flies it with the one vehicle tick (gcs_tools.inproc_runner: ``run_inproc`` for a scripted reference,
``run_ground_inproc`` with the SPEC's script for a mission flown from the ground), rounded to
float32 as the wire does (``quantise=True``), so `quadsitl up --scenario` of the replayed
sample flies the same trajectory in lockstep. It returns one flat row (ROW_FIELDS) and never
raises: a run that raises or diverges is a row with its status, reason and error.

The metrics are gcs_tools.analysis.metrics.run_metrics (as `quadsitl bench robustness`; each figure
defined in the README's "Metrics"), a mission's payload events judged up to its touchdown
(judged_until_s), in row_metrics:

* ``fitness_avg_pct``: eq. (38) over the scenario's fitness window, averaged over 8 states;
* per payload event, the first grab (``grab_*``) and the first release (``release_*``):
  ``t_s``, ``z_dip_mm``, ``settle_s``, ``mhat_err_pct``, ``mhat_std_pct``, ``mseg_kg``,
  ``mseg_std_kg``, ``mseg_err_pct``;
* ``peak_tilt_deg``, ``saturated_s`` (time with a motor at its limit), ``effort_u``,
  ``effort_tau`` (Table 3's integrals of u^2 and of the torques' squares);
* ``status``: ``ok``; ``diverged`` (the plant left its envelope, or the run is lost: a
  non-finite state, a flip, a position error beyond 5 m; ``crashed`` is true); ``error`` (it
  raised: ``error`` holds the exception);
* ``landed``: a mission flown from the ground landed and disarmed (None for a scripted
  reference);
* ``final_pos_err_m``: the largest position error over the run's last second;
* ``mhat_settled``: m_hat (the mass equivalent of PX4's hover-thrust estimate for px4, the
  fixed nominal mass for pd, clatc, asmc) settled within ±2 % after every payload event,
  before the next;
* ``success``: status ok, tracking recovered (``final_pos_err_m`` under SUCCESS_POS_ERR_M)
  and, for a mission, landed. It does not ask for m_hat: the baselines have none to settle.
"""

from __future__ import annotations

import os
import socket
import time

import numpy as np

from gcs_tools.analysis.metrics import EventKind, finite_or_none, judged_until_s, run_metrics

# (name, type) of every row; the SPEC's parameters follow as p_<name> (gcs_tools.campaign.store)
ROW_FIELDS = (
    ("sample", "int"), ("controller", "str"), ("grid_index", "int"), ("draw", "int"),
    ("status", "str"), ("success", "bool"), ("crashed", "bool"), ("landed", "bool"),
    ("reason", "str"), ("error", "str"), ("diverged_at_s", "float"),
    ("fitness_avg_pct", "float"),
    ("grab_t_s", "float"), ("grab_z_dip_mm", "float"), ("grab_settle_s", "float"),
    ("grab_mhat_err_pct", "float"), ("grab_mhat_std_pct", "float"),
    ("grab_mseg_kg", "float"), ("grab_mseg_std_kg", "float"), ("grab_mseg_err_pct", "float"),
    ("release_t_s", "float"), ("release_z_dip_mm", "float"), ("release_settle_s", "float"),
    ("release_mhat_err_pct", "float"), ("release_mhat_std_pct", "float"),
    ("release_mseg_kg", "float"), ("release_mseg_std_kg", "float"), ("release_mseg_err_pct", "float"),
    ("final_pos_err_m", "float"), ("mhat_settled", "bool"), ("peak_tilt_deg", "float"), ("saturated_s", "float"), ("effort_u", "float"), ("effort_tau", "float"),
    ("sim_t_end_s", "float"), ("steps", "int"), ("wall_s", "float"), ("worker", "str"),
)
SUCCESS_POS_ERR_M = 0.25  # m: a vehicle holding its reference, not one sinking or lost
FINAL_WINDOW_S = 1.0
EVENT_KEYS = ("t_s", "z_dip_mm", "settle_s", "mhat_err_pct", "mhat_std_pct", "mseg_kg", "mseg_std_kg",
              "mseg_err_pct")


def fly_sample(spec, k: int) -> dict:
    """Fly sample ``k`` of ``spec``; the row (ROW_FIELDS + the parameters). Never raises."""
    from gcs_tools.campaign.spec import sample

    t0 = time.perf_counter()
    row = {name: None for name, _ in ROW_FIELDS}
    row.update(sample=k, worker=f"{socket.gethostname()}:{os.getpid()}", crashed=False, success=False)
    try:
        s = sample(spec, k)
        row.update(controller=s.controller, grid_index=s.grid_index, draw=s.draw)
        row.update({f"p_{name}": v for name, v in s.values.items()})
        _fly(spec, s, row)
    except Exception as exc:  # a run that raises is a row, not a lost campaign
        row.update(status="error", reason="raised", error=f"{type(exc).__name__}: {exc}", success=False)
    row["wall_s"] = time.perf_counter() - t0
    return row


def _fly(spec, s, row: dict) -> None:
    from gcs_tools.campaign.spec import variant_text
    from gcs_tools.inproc_runner import run_ground_inproc, run_inproc, scenario_config
    from sim.scenario import loads_scenario

    text = variant_text(spec, s)
    scenario = loads_scenario(text, f"{spec.name} sample {s.index}")
    record = None
    if spec.steps:
        run, record = run_ground_inproc(scenario, list(spec.steps), quantise=True)
        row["landed"] = record.landed_disarmed_s is not None
    else:
        config, reference = scenario_config(scenario)
        run = run_inproc(scenario, config, reference, quantise=True)
    row["steps"] = run.steps
    row["sim_t_end_s"] = float(run.cols["t_s"][-1]) if len(run.cols.get("t_s", ())) else 0.0
    if run.diverged_at_s is not None:
        row.update(status="diverged", crashed=True, diverged_at_s=float(run.diverged_at_s),
                   reason="the plant left its envelope (sim.diverged)")
        return
    row.update(row_metrics(run.cols, scenario.fitness_window_s, run.dt_s, record))


def row_metrics(cols: dict, fitness_window_s: tuple[float, float], dt_s: float, record=None) -> dict:
    """The row's figures (the module docstring) of a flight that flew to its end: the
    metrics, ``status`` (ok, or diverged when lost: gcs_tools.bench.robustness.lost),
    ``mhat_settled``, ``final_pos_err_m``, ``success`` and its ``reason``. ``record``: a
    mission's ground-station record (fcu.script.FlightRecord), None for a scripted reference."""
    from gcs_tools.bench.robustness import lost

    landed = None if record is None else record.landed_disarmed_s is not None
    m = run_metrics(cols, fitness_window_s, dt_s, judged_until_s(record.landed_disarmed_s if record else None))
    row = {"fitness_avg_pct": m["fitness_avg_pct"]}
    for kind in EventKind:
        ev = next((e for e in m["events"] if e["kind"] == kind), None)
        if ev is not None:
            row.update({f"{kind}_{key}": finite_or_none(ev[key]) for key in EVENT_KEYS})
    row["peak_tilt_deg"] = finite_or_none(m["peak_tilt_deg"])
    row["effort_u"] = finite_or_none(m["effort"]["u"])
    row["effort_tau"] = finite_or_none(m["effort"]["tau"])
    row["saturated_s"] = float(np.count_nonzero(cols["saturated"][:-1]) * dt_s)
    why = lost(cols)
    if why is not None:
        row.update(status="diverged", crashed=True, diverged_at_s=why[0], reason=why[1])
        return row
    row["status"] = "ok"
    row["mhat_settled"] = all(e["settle_s"] is not None for e in m["events"])
    t = cols["t_s"]
    last = t >= t[-1] - FINAL_WINDOW_S
    err = np.linalg.norm(np.stack([cols[c][last] - cols[c + "_d"][last] for c in ("x_m", "y_m", "z_m")]), axis=0)
    row["final_pos_err_m"] = float(err.max())
    row["success"] = bool(row["final_pos_err_m"] < SUCCESS_POS_ERR_M and landed is not False)
    if row["final_pos_err_m"] >= SUCCESS_POS_ERR_M:
        row["reason"] = f"position error {row['final_pos_err_m']:.3f} m over the last second"
    elif landed is False:
        row["reason"] = "did not land and disarm"
    return row


def trivial(k: int) -> int:
    """The per-task overhead's probe: a task that does nothing (bench)."""
    return k
