"""`quadsitl bench outdoor`: demo_outdoor's mission over several sensor seeds, on three
position sources and for each controller, in process (issue 20's outdoor targets).

Each flight is `quadsitl demo --in-process --scenario demo_outdoor` with one change: the
sensors' seed (1 .. ``--seeds``), the controller, and the position source:

* ``gps``: the scenario as shipped (PX4 SITL's Gazebo-classic receiver, the barometer the
  height reference);
* ``rtk``: the same receiver at RTK class (its every noise figure and reported accuracy x0.02:
  2 cm horizontally, 4 cm vertically), the EKF told so (EKF2_GPS_P_NOISE 0.02 m) and the GPS
  the height reference (EKF2_HGT_REF 1, as PX4 advises with RTK);
* ``mocap``: motion capture instead of the GPS (100 Hz, 1 mm, 10 ms), the twin RTK is judged
  against.

Per flight, from gcs_tools.analysis.demo.summarise_flight: landed and disarmed, the estimate against
the setpoint (RMS in hover and on the move), the size of the z dip after each payload event (of the
truth, and of the estimate: on a GPS the truth's carries the receiver's drift), m_hat's first
time within 2 %, its largest error while the vehicle holds the point, its spread, the mass
since the event at the end of that hold with its std, the estimate against the truth beside
the GPS's own error. The targets (for the nested adaptive controller; exit 1 when one is missed): every flight lands;
on the GPS the estimate within 0.10 m RMS of the setpoint in hover and 0.30 m on the move, a
dip under 0.15 m, m_hat within 2 % within 1.0 s of each event; RTK within 2x of mocap in
hover, on the move, in the estimate's dip and in m_hat's spread (the means over the seeds).
"""

from __future__ import annotations

import math
import time

import numpy as np

from fcu.config import ConfigError, controller_named
from gcs_tools.bench.pool import map_jobs_in_order, report_cli

SCENARIO = "demo_outdoor"
SOURCES = ("gps", "rtk", "mocap")
DEFAULT_SEEDS = 4
DEFAULT_CONTROLLERS = "nested-adaptive,px4-cascade"
RTK_SCALE = 0.02
# the targets (module docstring)
HOVER_MAX_M, MOVING_MAX_M, DIP_MAX_M, FIRST_WITHIN_MAX_S, RTK_RATIO_MAX = 0.10, 0.30, 0.15, 1.0, 2.0

SOURCE_CHANGES = {
    "gps": {},
    "rtk": {"sensors.gps.noise_scale": RTK_SCALE, "fcu.estimator.gps_pos_noise_m": RTK_SCALE,
            "fcu.estimator.height_ref": "gps"},
    "mocap": {"sensors.position": "mocap"},
}


def fly_job(job: dict) -> dict:
    """One flight (``job``: index, source, controller, seed, text, scenario); never raises."""
    from fcu.script import load_script
    from gcs_tools.analysis.demo import summarise_flight
    from gcs_tools.files import shipped
    from gcs_tools.inproc_runner import run_ground_inproc
    from sim.scenario import loads_scenario

    out = {k: job[k] for k in ("index", "source", "controller", "seed")}
    out["error"] = None
    t0 = time.perf_counter()
    try:
        sc = loads_scenario(job["text"], job["scenario"])
        steps = load_script(shipped("demo_script.toml"))
        run, record = run_ground_inproc(sc, steps)
        s = summarise_flight(run.cols, record)
        tr = s["tracking"]
        out.update(landed_s=record.landed_disarmed_s, diverged_at_s=run.diverged_at_s,
                   hover_m=tr["hover_est_rms_m"], moving_m=tr["moving_est_rms_m"],
                   nav_xy_m=tr.get("nav_rms_xy_m"), nav_z_m=tr.get("nav_rms_z_m"),
                   gps_xy_m=tr.get("gps_rms_xy_m"), gps_z_m=tr.get("gps_rms_z_m"),
                   events=[{k: e.get(k) for k in (
                       "t_s", "mass_after_kg", "z_dip_mm", "z_dip_est_mm", "first_within_s", "mhat_max_err_hold_pct",
                       "mhat_std_pct", "mhat_err_pct", "mseg_hold_kg", "mseg_hold_std_kg")} for e in s["payload_events"]])
    except Exception as exc:  # a flight that raises is a result, not a failed bench
        out["error"] = f"{type(exc).__name__}: {exc}"
    out["wall_s"] = time.perf_counter() - t0
    return out


def jobs_for(seeds: int, controllers: list[str], scenario: str = SCENARIO) -> list[dict]:
    from sim.scenario import scenario_variant

    jobs = []
    for source in SOURCES:
        for ctrl in controllers:
            for k in range(1, seeds + 1):
                changes = {**SOURCE_CHANGES[source], "sensors.seed": k, "fcu.controller": ctrl}
                jobs.append({"index": len(jobs), "source": source, "controller": ctrl, "seed": k,
                             "scenario": scenario, "text": scenario_variant(scenario, **changes)})
    return jobs


def _vals(flights, key) -> list[float]:
    return [f[key] for f in flights if f.get(key) is not None and math.isfinite(f[key])]


def _evals(flights, key) -> list[float]:
    return [e[key] for f in flights for e in f.get("events", []) if e.get(key) is not None and math.isfinite(e[key])]


def aggregate(flights: list[dict]) -> dict:
    """Per (source, controller): the means and the worst over the seeds; the targets."""
    rows = {}
    for source in SOURCES:
        for ctrl in dict.fromkeys(f["controller"] for f in flights):
            fl = [f for f in flights if f["source"] == source and f["controller"] == ctrl]
            if not fl:
                continue
            ok = [f for f in fl if f["error"] is None]
            seg_err = [abs(e["mseg_hold_kg"] / e["mass_after_kg"] - 1) * 100 for f in ok for e in f["events"]
                       if e.get("mseg_hold_kg") is not None]
            seg_std = [e["mseg_hold_std_kg"] / e["mass_after_kg"] * 100 for f in ok for e in f["events"]
                       if e.get("mseg_hold_std_kg") is not None]
            # the size of each dip, a grab's sag and a release's rise alike
            dips = [abs(v) * 1e-3 for v in _evals(ok, "z_dip_mm")]
            dips_est = [abs(v) * 1e-3 for v in _evals(ok, "z_dip_est_mm")]

            def mean(x):
                return float(np.mean(x)) if x else None

            def worst(x):
                return float(np.max(x)) if x else None

            rows[f"{source}/{ctrl}"] = {
                "source": source, "controller": ctrl, "flights": len(fl), "errors": len(fl) - len(ok),
                "landed": sum(f["landed_s"] is not None for f in ok),
                "diverged": sum(f["diverged_at_s"] is not None for f in ok),
                "hover_m": mean(_vals(ok, "hover_m")), "hover_max_m": worst(_vals(ok, "hover_m")),
                "moving_m": mean(_vals(ok, "moving_m")), "moving_max_m": worst(_vals(ok, "moving_m")),
                "dip_max_m": worst(dips), "dip_est_m": mean(dips_est), "dip_est_max_m": worst(dips_est),
                "first_within_max_s": (None if any(e.get("first_within_s") is None for f in ok for e in f["events"])
                                       else worst(_evals(ok, "first_within_s"))),
                "hold_err_max_pct": worst(_evals(ok, "mhat_max_err_hold_pct")),
                "mhat_std_pct": mean(_evals(ok, "mhat_std_pct")),
                "mhat_mean_err_pct": mean(_evals(ok, "mhat_err_pct")),
                "seg_err_max_pct": worst(seg_err), "seg_std_pct": float(np.median(seg_std)) if seg_std else None,
                "nav_xy_m": mean(_vals(ok, "nav_xy_m")), "nav_z_m": mean(_vals(ok, "nav_z_m")),
                "gps_xy_m": mean(_vals(ok, "gps_xy_m")), "gps_z_m": mean(_vals(ok, "gps_z_m")),
                "events": min((len(f["events"]) for f in ok), default=0),
            }
    checks = []
    gps, rtk, mocap = rows.get("gps/nested-adaptive"), rows.get("rtk/nested-adaptive"), rows.get("mocap/nested-adaptive")
    for r in rows.values():
        checks.append((f"{r['source']}/{r['controller']}: every flight lands",
                       r["errors"] == 0 and r["landed"] == r["flights"]))
    if gps is not None:
        checks += [
            (f"gps/nested-adaptive: estimate - setpoint in hover <= {HOVER_MAX_M} m (every seed)",
             gps["hover_max_m"] is not None and gps["hover_max_m"] <= HOVER_MAX_M),
            (f"gps/nested-adaptive: ... on the move <= {MOVING_MAX_M} m",
             gps["moving_max_m"] is not None and gps["moving_max_m"] <= MOVING_MAX_M),
            (f"gps/nested-adaptive: altitude dip <= {DIP_MAX_M} m", gps["dip_max_m"] is not None and gps["dip_max_m"] <= DIP_MAX_M),
            (f"gps/nested-adaptive: m_hat within 2 % within {FIRST_WITHIN_MAX_S} s of each event",
             gps["first_within_max_s"] is not None and gps["first_within_max_s"] <= FIRST_WITHIN_MAX_S),
        ]
    ratios = {}
    if rtk is not None and mocap is not None:
        for key in ("hover_m", "moving_m", "dip_est_m", "mhat_std_pct"):
            a, b = rtk[key], mocap[key]
            ratios[key] = a / b if a is not None and b else None
            checks.append((f"rtk/nested-adaptive against mocap/nested-adaptive, {key}: within {RTK_RATIO_MAX}x",
                           ratios[key] is not None and ratios[key] <= RTK_RATIO_MAX))
    return {"rows": rows, "rtk_to_mocap": ratios, "checks": checks, "targets_met": all(ok for _, ok in checks)}


def run_outdoor(seeds: int = DEFAULT_SEEDS, controllers: str = DEFAULT_CONTROLLERS, workers: int = 2,
                progress: bool = True) -> dict:
    from gcs_tools.bench.robustness import parse_list

    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"--seeds: an integer >= 1, got {seeds!r}")
    try:
        ctrl = [controller_named(c) for c in parse_list(controllers, "--controllers")]
    except ConfigError as exc:
        raise ValueError(f"--controllers: {exc}") from None
    jobs = jobs_for(seeds, ctrl)
    t0 = time.perf_counter()
    flights = map_jobs_in_order(fly_job, jobs, workers, "outdoor", progress)
    return {"scenario": SCENARIO, "seeds": seeds, "controllers": ctrl, "workers": workers,
            "wall_s": time.perf_counter() - t0, "flights": flights, "aggregate": aggregate(flights)}


def _f(v, fmt: str, scale: float = 1.0) -> str:
    return "–" if v is None else format(v * scale, fmt)


def format_report(summary: dict) -> str:
    a = summary["aggregate"]
    lines = [f"quadsitl bench outdoor: {summary['scenario']}'s mission, {summary['seeds']} sensor seeds per "
             f"row, {len(summary['flights'])} flights in {summary['wall_s']:.0f} s with {summary['workers']} workers "
             "(means over the seeds, worst in brackets; dips and m_hat per payload event)",
             "| source | controller | landed | est - setpoint hover mm | on the move mm | z dip mm (worst): truth / "
             "estimate | m̂ within 2 % after s (worst) | m̂ while holding, max err % | m̂ std % | mass since event: "
             "worst err % / its std % | est - truth xy / z m | GPS's own xy / z m |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in a["rows"].values():
        lines.append(
            f"| {r['source']} | {r['controller']} | {r['landed']}/{r['flights']} | {_f(r['hover_m'], '.0f', 1e3)} "
            f"({_f(r['hover_max_m'], '.0f', 1e3)}) | {_f(r['moving_m'], '.0f', 1e3)} ({_f(r['moving_max_m'], '.0f', 1e3)}) "
            f"| {_f(r['dip_max_m'], '.0f', 1e3)} / {_f(r['dip_est_max_m'], '.0f', 1e3)} | "
            f"{_f(r['first_within_max_s'], '.2f')} | {_f(r['hold_err_max_pct'], '.2f')} | {_f(r['mhat_std_pct'], '.2f')} "
            f"| {_f(r['seg_err_max_pct'], '.2f')} / {_f(r['seg_std_pct'], '.2f')} | {_f(r['nav_xy_m'], '.2f')} / "
            f"{_f(r['nav_z_m'], '.2f')} | {_f(r['gps_xy_m'], '.2f')} / {_f(r['gps_z_m'], '.2f')} |")
    if a["rtk_to_mocap"]:
        lines.append("rtk against mocap (nested-adaptive, means): " + ", ".join(
            f"{k} {_f(v, '.2f')}x" for k, v in a["rtk_to_mocap"].items()))
    for what, ok in a["checks"]:
        lines.append(f"  [{'ok' if ok else 'MISSED'}] {what}")
    lines.append(f"targets: {'met' if a['targets_met'] else 'NOT met'}")
    return "\n".join(lines)


def cmd_outdoor(args) -> int:
    return report_cli(args, lambda: run_outdoor(args.seeds or DEFAULT_SEEDS, args.controllers or DEFAULT_CONTROLLERS,
                                                args.workers, progress=not args.no_progress), format_report)
