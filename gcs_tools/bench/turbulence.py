"""`quadsitl bench turbulence`: m_hat and the mass since the last payload event in light
turbulence, over many wind seeds, in process (issue 20's statistical target).

Vertical gusts act through the rotors' axial drag as a real vertical force that no estimator
tells from mass on a few seconds (DESIGN 7b), so one flight says little: the figures are over
``--seeds`` flights of the scenario (default realistic.toml, light turbulence) that differ only
in their wind and sensor seeds (wind seed = sensors seed = base + k, k = 1..N). Per flight and
payload event at t_e (the next at t_n):

* m_hat's mean error (gcs_tools.analysis.metrics, README "Metrics"), % of the true mass; the target:
  its mean over the seeds within +-1 %;
* the mass since the event (fcu.core.payload_mass; the ``mass_seg_kg`` and ``mass_seg_std_kg``
  columns) at t_e + 1, 2 and 3 s: does [m - 2 sigma, m + 2 sigma] hold the true mass? The
  target: in 90-98 % of the checks at each of the three times;
* its sigma at t_e + 3 s against the bound sigma_F / (m g) sqrt(2 tau / T), from that flight's
  own vertical disturbance force (the sim's ``dist_force_z_n``: the drag in the wind less the
  drag in the steady wind) over its airborne part: sigma_F its std, tau its correlation time
  (where its autocorrelation first falls below 1/e), T the estimate's window (3 s less
  GUARD_S), m the true mass; the target: the ratio within 1/1.5..1.5.
"""

from __future__ import annotations

import math
import time

import numpy as np

from gcs_tools.bench.pool import map_jobs_in_order, report_cli

DEFAULT_SCENARIO = "realistic"
DEFAULT_SEEDS = 40
CHECKS_S = (1.0, 2.0, 3.0)
COVERAGE_TARGET = (0.90, 0.98)
MEAN_ERROR_TARGET_PCT = 1.0
RATIO_TARGET = 1.5
AIRBORNE_M = 0.1  # the disturbance's statistics over the flight above this height


def correlation_time_s(x: np.ndarray, dt_s: float, max_s: float = 10.0) -> float:
    """Where the autocorrelation of x (mean removed) first falls below 1/e (s)."""
    x = x - x.mean()
    n = len(x)
    if n < 4 or not np.any(x):
        return math.nan
    f = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    ac /= ac[0]
    below = np.nonzero(ac[: int(max_s / dt_s)] < math.exp(-1.0))[0]
    return float(below[0] * dt_s) if len(below) else math.nan


def fly_seed(job: dict) -> dict:
    """One flight (``job``: index, text, source); never raises."""
    from fcu.core.payload_mass import GUARD_S
    from gcs_tools.analysis.metrics import payload_event_metrics
    from gcs_tools.inproc_runner import run_inproc, scenario_config
    from sim.scenario import loads_scenario

    out = {"index": job["index"], "seed": job["seed"], "events": [], "error": None}
    t0 = time.perf_counter()
    try:
        sc = loads_scenario(job["text"], job["source"])
        cfg, ref = scenario_config(sc)
        run = run_inproc(sc, cfg, ref, quantise=True)
        c = run.cols
        t = c["t_s"]
        dt = run.dt_s
        air = c["z_m"] > AIRBORNE_M
        force = c["dist_force_z_n"][air]
        sigma_f = float(np.std(force)) if air.any() else math.nan
        tau_f = correlation_time_s(force, dt) if air.any() else math.nan
        out.update(sigma_force_n=sigma_f, tau_force_s=tau_f, diverged_at_s=run.diverged_at_s)
        for ev in (e.as_dict() for e in payload_event_metrics(c)):
            te, m = ev["t_s"], ev["mass_after_kg"]
            checks = {}
            for dt_check in CHECKS_S:
                k = int(np.searchsorted(t, te + dt_check - 1e-9))
                if k >= len(t):
                    continue
                est, std = float(c["mass_seg_kg"][k]), float(c["mass_seg_std_kg"][k])
                ok = math.isfinite(est) and math.isfinite(std) and abs(est - m) <= 2.0 * std
                checks[str(dt_check)] = {"mass_kg": est, "std_kg": std, "hit": bool(ok)}
            bound = math.nan
            if math.isfinite(sigma_f) and math.isfinite(tau_f) and tau_f > 0:
                window = CHECKS_S[-1] - GUARD_S
                bound = sigma_f / (m * sc.gravity_mps2) * math.sqrt(2.0 * tau_f / window) * m
            std3 = checks.get(str(CHECKS_S[-1]), {}).get("std_kg", math.nan)
            out["events"].append({**ev, "checks": checks, "bound_std_kg": bound,
                                  "std_to_bound": std3 / bound if bound and math.isfinite(bound) else math.nan})
    except Exception as exc:  # a flight that raises is recorded, not fatal
        out["error"] = f"{type(exc).__name__}: {exc}"
    out["wall_s"] = time.perf_counter() - t0
    return out


def run_turbulence(scenario: str = DEFAULT_SCENARIO, seeds: int = DEFAULT_SEEDS, base_seed: int = 0,
                   workers: int = 2, changes: dict | None = None, progress: bool = True) -> dict:
    """Fly ``seeds`` flights; the per-flight results and the aggregate (module docstring)."""
    from sim.scenario import loads_scenario, scenario_variant

    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"--seeds: an integer >= 1, got {seeds!r}")
    source = str(scenario)
    base = loads_scenario(scenario_variant(scenario, **(changes or {})), source)
    if base.wind is None or base.wind.turbulence == "none":
        raise ValueError(f"{source}: no turbulence in [wind]: nothing to average over")
    jobs = []
    for k in range(1, seeds + 1):
        s = base_seed + k
        text = scenario_variant(scenario, **{**(changes or {}), "wind.seed": s, "sensors.seed": s})
        jobs.append({"index": k - 1, "seed": s, "text": text, "source": source})
    t0 = time.perf_counter()
    flights = map_jobs_in_order(fly_seed, jobs, workers, "turbulence", progress)
    wall = time.perf_counter() - t0
    return {"scenario": base.name, "source": source, "seeds": seeds, "base_seed": base_seed,
            "turbulence": base.wind.turbulence, "workers": workers, "wall_s": wall,
            "flights": flights, "aggregate": aggregate(flights)}


def aggregate(flights: list[dict]) -> dict:
    """Per event (by its order in the flight: grab, release): m_hat's mean error over the
    seeds, the coverage at each check time, the sigma-to-bound ratio's median and range."""
    ok = [f for f in flights if f["error"] is None and f["events"]]
    n_events = min((len(f["events"]) for f in ok), default=0)
    per = []
    for i in range(n_events):
        evs = [f["events"][i] for f in ok]
        errs = [e["mhat_err_pct"] for e in evs if e["mhat_err_pct"] is not None]
        cover = {}
        for dt in CHECKS_S:
            hits = [e["checks"][str(dt)]["hit"] for e in evs if str(dt) in e["checks"]]
            cover[str(dt)] = sum(hits) / len(hits) if hits else None
        ratios = [e["std_to_bound"] for e in evs if math.isfinite(e["std_to_bound"])]
        per.append({
            "kind": evs[0]["kind"], "t_s": evs[0]["t_s"], "flights": len(evs),
            "mhat_mean_error_pct": float(np.mean(errs)) if errs else None,
            "mhat_mean_error_sem_pct": float(np.std(errs) / math.sqrt(len(errs))) if len(errs) > 1 else None,
            "mhat_error_spread_pct": float(np.std(errs)) if errs else None,
            "coverage": cover,
            "std_to_bound_median": float(np.median(ratios)) if ratios else None,
            "std_to_bound_range": [float(min(ratios)), float(max(ratios))] if ratios else None,
        })
    all_cover = {str(dt): [p["coverage"][str(dt)] for p in per] for dt in CHECKS_S}
    met = bool(per) and all(
        p["mhat_mean_error_pct"] is not None and abs(p["mhat_mean_error_pct"]) <= MEAN_ERROR_TARGET_PCT
        and all(v is not None and COVERAGE_TARGET[0] <= v <= COVERAGE_TARGET[1] for v in p["coverage"].values())
        and p["std_to_bound_median"] is not None and 1 / RATIO_TARGET <= p["std_to_bound_median"] <= RATIO_TARGET
        for p in per)
    forces = [f["sigma_force_n"] for f in ok]
    taus = [f["tau_force_s"] for f in ok if math.isfinite(f["tau_force_s"])]
    return {"events": per, "coverage_by_check": all_cover, "targets_met": met, "flights_ok": len(ok),
            "flights_failed": len(flights) - len(ok),
            "sigma_force_n_median": float(np.median(forces)) if forces else None,
            "tau_force_s_median": float(np.median(taus)) if taus else None}


def format_report(summary: dict) -> str:
    a = summary["aggregate"]
    lines = [f"quadsitl bench turbulence: {summary['scenario']}, {summary['turbulence']} turbulence, "
             f"{summary['seeds']} wind seeds ({a['flights_ok']} flights flew, {a['flights_failed']} failed), "
             f"{summary['wall_s']:.0f} s with {summary['workers']} workers",
             f"the vertical disturbance force: sigma_F {a['sigma_force_n_median']:.2f} N, tau "
             f"{a['tau_force_s_median']:.2f} s (medians over the flights)",
             "| event | m̂ mean error over seeds % | its spread % | 2σ holds the truth at 1 / 2 / 3 s | "
             "σ(3 s) / bound: median (range) |", "|---|---|---|---|---|"]
    for p in a["events"]:
        cov = " / ".join("–" if v is None else f"{100 * v:.0f} %" for v in p["coverage"].values())
        rng = p["std_to_bound_range"]
        lines.append(f"| {p['kind']} at {p['t_s']:g} s | {p['mhat_mean_error_pct']:+.2f} ± "
                     f"{p['mhat_mean_error_sem_pct'] or 0:.2f} | {p['mhat_error_spread_pct']:.2f} | {cov} | "
                     f"{p['std_to_bound_median']:.2f} ({rng[0]:.2f}-{rng[1]:.2f}) |")
    lines.append(f"targets (mean within ±{MEAN_ERROR_TARGET_PCT:g} %, coverage "
                 f"{100 * COVERAGE_TARGET[0]:.0f}-{100 * COVERAGE_TARGET[1]:.0f} %, ratio within "
                 f"1/{RATIO_TARGET:g}-{RATIO_TARGET:g}): {'met' if a['targets_met'] else 'NOT met'}")
    return "\n".join(lines)


def cmd_turbulence(args) -> int:
    """`quadsitl bench turbulence`: fly the seeds, print the report, write --json / --markdown."""
    return report_cli(args, lambda: run_turbulence(args.scenario or DEFAULT_SCENARIO, args.seeds or DEFAULT_SEEDS,
                                                   args.seed or 0, args.workers, progress=not args.no_progress),
                      format_report)
