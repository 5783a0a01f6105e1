"""`quadsitl demo`: the main job. The sim and the fcu in lockstep, a mission flown from the
ground link with a payload picked up and dropped, m_hat following it, a summary and plots.

Everything lands in runs/<timestamp>/: fcu_log.csv and sim_log.csv (each side's own log),
flight.csv (both joined on time_usec, the `quadsitl paper` columns), fcu.ulg and sim.ulg
(each side's ULog) joined as vehicle.ulg (PX4's log tools open it), ground.tlog (the
ground link, readable by mavlogdump.py), zenoh.jsonl, summary.json and the figures.
"""

from __future__ import annotations

import sys
from importlib import resources
from pathlib import Path

import numpy as np

from contract.csvlog import read_array
from gcs_tools.analysis.metrics import (
    SETTLED_AFTER_S,
    PayloadEvent,
    event_metrics,
    judged_until_s,
    payload_events,
    z_dip_mm,
    z_error_m,
)
from gcs_tools.analysis.ulog_convert import join_ulogs
from gcs_tools.files import shipped, write_json
from gcs_tools.launch.stack import Stack, StackError, free_port, zenoh_endpoint


def join_logs(out: Path) -> dict[str, np.ndarray]:
    """sim_log.csv and fcu_log.csv on their common times -> the COLUMNS of a run."""
    from gcs_tools.inproc_runner import join_columns

    _, srows = read_array(str(out / "sim_log.csv"))
    _, frows = read_array(str(out / "fcu_log.csv"))
    srows = srows[np.isin(srows[:, 0], frows[:, 0])]
    frows = frows[np.isin(frows[:, 0], srows[:, 0])]
    return join_columns(srows, frows)


def write_flight_csv(out: Path) -> None:
    """flight.csv (the COLUMNS of a run) from sim_log.csv and fcu_log.csv on their common
    times, by their text: every value there is already the repr of its float64
    (contract.csvlog), so the fields are picked and reordered, not parsed and formatted
    again. The same bytes as write_rows of join_logs(out), in about a third of the time.
    ValueError if a log is not what its side writes, or the two do not pair up."""
    import operator

    from fcu.flight import FCU_COLUMNS
    from gcs_tools.inproc_runner import COLUMNS
    from sim.simulation import SIM_COLUMNS

    sim_lines = (out / "sim_log.csv").read_text().splitlines()
    fcu_lines = (out / "fcu_log.csv").read_text().splitlines()
    if not sim_lines or sim_lines[0] != ",".join(SIM_COLUMNS):
        raise ValueError(f"{out / 'sim_log.csv'}: not a sim log (header)")
    if not fcu_lines or fcu_lines[0] != ",".join(FCU_COLUMNS):
        raise ValueError(f"{out / 'fcu_log.csv'}: not an fcu log (header)")
    sim_t = [line.split(",", 1)[0] for line in sim_lines[1:]]
    fcu_t = [line.split(",", 1)[0] for line in fcu_lines[1:]]
    common = set(sim_t) & set(fcu_t)  # a repr names one float64: equal text, equal time
    sims = [line for t, line in zip(sim_t, sim_lines[1:], strict=True) if t in common]
    fcus = [line.split(",", 1)[1] for t, line in zip(fcu_t, fcu_lines[1:], strict=True) if t in common]
    if len(sims) != len(fcus) or [t for t in sim_t if t in common] != [t for t in fcu_t if t in common]:
        raise ValueError("sim and fcu logs do not cover the same periods")
    pick = operator.itemgetter(*((*SIM_COLUMNS, *FCU_COLUMNS[1:]).index(c) for c in COLUMNS))
    width = len(SIM_COLUMNS) + len(FCU_COLUMNS) - 1
    with open(out / "flight.csv", "w", newline="") as fh:
        fh.write(",".join(COLUMNS) + "\n")
        for s, f in zip(sims, fcus, strict=True):
            fields = f"{s},{f}".split(",")
            if len(fields) != width:
                raise ValueError(f"a log row of {len(fields)} fields, not {width}: {s[:40]}...")
            fh.write(",".join(pick(fields)) + "\n")


GROUND_Z_M = 0.0  # the sim's ground plane (sim.plant.GroundContact)


def _local_truth(cols) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sim's true position in the frame of the setpoints (the fcu's local frame: its
    origin moves to a GPS estimator's first fix, x_m_origin..; zero otherwise)."""
    return (cols["x_m"] - cols["x_m_origin"], cols["y_m"] - cols["y_m_origin"], cols["z_m"] - cols["z_m_origin"])


def _rms(e: np.ndarray) -> float | None:
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e * e))) if len(e) else None


HOVER_SPEED_MPS = 0.05  # a setpoint moving slower than this is a hover (the tracking summary)


def _setpoint_speed(cols) -> np.ndarray:
    t = cols["t_s"]
    if len(t) < 3:
        return np.zeros_like(t)
    with np.errstate(invalid="ignore"):
        return np.sqrt(sum(np.gradient(cols[c], t) ** 2 for c in ("x_m_d", "y_m_d", "z_m_d")))


AIRBORNE_M = 0.1  # the tracking summary counts the flight from this true height above the ground


def _hold_after(cols, ev: PayloadEvent, speed: np.ndarray) -> dict:
    """m_hat while the vehicle holds the point after ``ev``: from SETTLED_AFTER_S after it
    to the setpoint starting to move again (or the segment's end), what a user reads off
    there; its largest |error| (%), the hold's length, and the mass since the event
    (fcu.core.payload_mass) with its std at the hold's end (None without a measurement)."""
    t, i, j = cols["t_s"], ev.start, ev.stop
    moving = np.nonzero((t[i:j] > ev.t_s + SETTLED_AFTER_S) & (speed[i:j] >= HOVER_SPEED_MPS))[0]
    hold_end = t[i + moving[0]] if len(moving) else t[j - 1]
    hv = (t[i:j] >= ev.t_s + SETTLED_AFTER_S) & (t[i:j] <= hold_end)
    err = np.abs(cols["mass_est_kg"][i:j][hv] - ev.mass_after_kg) / ev.mass_after_kg
    out = {"mhat_max_err_hold_pct": float(100 * np.max(err)) if len(err) else None,
           "hold_s": float(hold_end - ev.t_s)}
    if "mass_seg_kg" in cols:
        k = min(j - 1, max(i, int(np.searchsorted(t, hold_end)) - 1))
        m, s = float(cols["mass_seg_kg"][k]), float(cols["mass_seg_std_kg"][k])
        out.update(mseg_hold_kg=m if np.isfinite(m) else None, mseg_hold_std_kg=s if np.isfinite(s) else None)
    return out


def event_summary(cols, ev: PayloadEvent, speed: np.ndarray) -> dict:
    """One payload event of the demo summary: gcs_tools.analysis.metrics.event_metrics (the figures
    every tool gives), the same dip of the flown state (the estimate: on a GPS the truth's
    carries the receiver's own drift, which no controller sees), m_hat at the segment's end
    and its signed error, and the hold after the event (_hold_after)."""
    m_end = float(cols["mass_est_kg"][ev.stop - 1])
    return {**event_metrics(cols, ev).as_dict(),
            "z_dip_est_mm": z_dip_mm(cols["t_s"], z_error_m(cols, "z_m_est"), ev),
            "mass_est_end_kg": m_end, "mass_est_error_end_pct": 100 * (m_end - ev.mass_after_kg) / ev.mass_after_kg,
            **_hold_after(cols, ev, speed)}


def summarise_flight(cols, flight) -> dict:
    """The demo's summary of a flight table and its ground station's record (``reached``,
    ``landed_disarmed_s``): each payload event (event_summary) judged up to the touchdown
    (gcs_tools.analysis.metrics.judged_until_s), the tracking error per leg and over the flight."""
    t = cols["t_s"]
    x, y, z = _local_truth(cols)
    speed = _setpoint_speed(cols)
    out_events = [event_summary(cols, ev, speed)
                  for ev in payload_events(cols, judged_until_s(flight.landed_disarmed_s))]
    legs = []
    marks = [(seq, ts) for seq, ts in flight.reached]
    start = 0.0
    # a landing aims below the ground (fcu.vehicle.mission.LAND_BELOW_M) so that it ends on
    # it: the part of the reference under the ground is not a tracking error
    z_d = np.maximum(cols["z_m_d"], GROUND_Z_M)
    est = (cols["x_m_est"], cols["y_m_est"], cols["z_m_est"])
    d = (cols["x_m_d"], cols["y_m_d"], z_d)

    def dist(a, b, sel):
        return np.sqrt(sum((a[n][sel] - b[n][sel]) ** 2 for n in range(3)))

    for seq, ts in marks:
        # (in sensor mode the first periods, before the estimator's first fix, have no setpoint)
        sel = (t >= start) & (t < ts) & np.isfinite(cols["x_m_d"]) & np.isfinite(cols["z_m_d"])
        if sel.sum() > 1:
            e = dist((x, y, z), d, sel)
            legs.append({"to_seq": seq, "from_s": start, "to_s": ts, "rms_error_m": float(np.sqrt(np.mean(e * e))),
                         "max_error_m": float(e.max()), "rms_est_error_m": _rms(dist(est, d, sel)),
                         "rms_nav_error_m": _rms(dist(est, (x, y, z), sel))})
        start = ts
    return {"payload_events": out_events, "legs": legs, "reached": flight.reached,
            "landed_disarmed_s": flight.landed_disarmed_s, "duration_s": float(t[-1]),
            "tracking": tracking_summary(cols, flight)}


def tracking_summary(cols, flight) -> dict:
    """Over the flight (in the air, up to the touchdown): the flown state against
    the setpoint (|estimate - setpoint|, RMS) in hover and on the move (the setpoint slower or
    faster than HOVER_SPEED_MPS), the estimate against the truth, and the GPS's own error."""
    t = cols["t_s"]
    x, y, z = _local_truth(cols)
    end = flight.landed_disarmed_s if flight.landed_disarmed_s is not None else t[-1]
    # in the air (the truth above the ground by AIRBORNE_M): on the ground the setpoint is held
    # where the vehicle armed while a GPS's estimate wanders with the receiver
    sel = (np.isfinite(cols["x_m_d"]) & np.isfinite(cols["x_m_est"]) & (t <= end)
           & (cols["z_m"] > GROUND_Z_M + AIRBORNE_M))
    speed = _setpoint_speed(cols)
    z_d = np.maximum(cols["z_m_d"], GROUND_Z_M)
    e_est = np.sqrt((cols["x_m_est"] - cols["x_m_d"]) ** 2 + (cols["y_m_est"] - cols["y_m_d"]) ** 2
                    + (cols["z_m_est"] - z_d) ** 2)
    e_nav = np.sqrt((cols["x_m_est"] - x) ** 2 + (cols["y_m_est"] - y) ** 2 + (cols["z_m_est"] - z) ** 2)
    gps = np.sqrt(cols["gps_err_x_m"] ** 2 + cols["gps_err_y_m"] ** 2 + cols["gps_err_z_m"] ** 2)
    hover = sel & (speed < HOVER_SPEED_MPS)
    move = sel & (speed >= HOVER_SPEED_MPS)
    return {"hover_est_rms_m": _rms(e_est[hover]), "moving_est_rms_m": _rms(e_est[move]),
            "nav_rms_m": _rms(e_nav[sel]), "gps_rms_m": _rms(gps[sel]),
            "nav_rms_xy_m": _rms(np.hypot(cols["x_m_est"] - x, cols["y_m_est"] - y)[sel]),
            "nav_rms_z_m": _rms((cols["z_m_est"] - z)[sel]),
            "gps_rms_xy_m": _rms(np.hypot(cols["gps_err_x_m"], cols["gps_err_y_m"])[sel]),
            "gps_rms_z_m": _rms(cols["gps_err_z_m"][sel])}


def _event_lines(e: dict, on_gps: bool) -> list[str]:
    st = "not within 2 %" if e["settle_s"] is None else f"within 2 % after {e['settle_s']:.2f} s"
    dip = "-" if e["z_dip_mm"] is None else f"{e['z_dip_mm']:+.0f} mm"
    flown = f" (the estimate's {e['z_dip_est_mm']:+.0f} mm)" if on_gps and e["z_dip_est_mm"] is not None else ""
    fw = "never" if e["first_within_s"] is None else f"{e['first_within_s']:.2f} s"
    lines = [f"  t = {e['t_s']:6.2f} s  {e['mass_before_kg']:.3f} -> {e['mass_after_kg']:.3f} kg: "
             f"m_hat {e['mass_est_end_kg']:.3f} kg ({e['mass_est_error_end_pct']:+.2f} %) {st}; "
             f"z dip {dip}{flown}; first within 2 % after {fw}"]
    if e["mhat_err_pct"] is not None:
        lines.append(f"      from {SETTLED_AFTER_S:g} s on: m_hat mean error {e['mhat_err_pct']:+.2f} %, std "
                     f"{e['mhat_std_pct']:.2f} %, max |error| {e['mhat_max_err_pct']:.2f} %; while it holds the "
                     f"point ({e['hold_s']:.1f} s): max |error| {e['mhat_max_err_hold_pct']:.2f} %")
    parts = [f"{e[f'mseg_{k}kg']:.3f} ± {e[f'mseg_{k}std_kg']:.3f} kg {where}"
             for k, where in (("hold_", "at the end of that hold"), ("", "at the next event (or the landing)"))
             if e.get(f"mseg_{k}kg") is not None and e.get(f"mseg_{k}std_kg") is not None]
    if parts:
        lines.append(f"      the mass since the event (1 sigma): {', '.join(parts)}")
    return lines


def format_summary(s: dict) -> str:
    # on sensors also the flown state's (the estimate's) error: the truth's carries the
    # estimate's own error, on a GPS metres of it
    est = (any(leg.get("rms_est_error_m") is not None for leg in s["legs"])
           and ((s.get("tracking") or {}).get("nav_rms_m") or 0.0) > 1e-3)
    lines = ["Tracking error per leg (|p - p_d|, m" + ("; est: the estimate's |p_est - p_d|)" if est else ")"),
             "  to item   from (s)    to (s)     rms      max" + ("  est rms" if est else "")]
    for leg in s["legs"]:
        row = f"  {leg['to_seq']:7d} {leg['from_s']:9.2f} {leg['to_s']:9.2f} {leg['rms_error_m']:8.4f} {leg['max_error_m']:8.4f}"
        if est and leg.get("rms_est_error_m") is not None:
            row += f" {leg['rms_est_error_m']:8.4f}"
        lines.append(row)
    lines.append("Payload events: m_hat against the true mass")
    on_gps = (s.get("tracking") or {}).get("gps_rms_m") is not None
    for e in s["payload_events"]:
        lines += _event_lines(e, on_gps)
    tr = s.get("tracking") or {}
    if tr.get("nav_rms_m") is not None:

        def mm(v):
            return "-" if v is None else f"{1000 * v:.0f} mm"

        lines.append(f"The flown state (the estimate) against the setpoint, RMS: {mm(tr['hover_est_rms_m'])} in "
                     f"hover, {mm(tr['moving_est_rms_m'])} on the move")
        if tr.get("gps_rms_m") is not None:
            lines.append(f"The estimate against the truth, RMS: {mm(tr['nav_rms_xy_m'])} horizontally, "
                         f"{mm(tr['nav_rms_z_m'])} vertically; the GPS's own error {mm(tr['gps_rms_xy_m'])} and "
                         f"{mm(tr['gps_rms_z_m'])}")
    if s["landed_disarmed_s"] is not None:
        lines.append(f"Landed and disarmed at t = {s['landed_disarmed_s']:.2f} s")
    return "\n".join(lines)


MASS_MEAN_TOL_PCT = 5.0  # on sensors: m_hat's mean error after each event (see summarise_flight)


def demo_ok(summary: dict, on_sensors: bool) -> bool:
    """Both payload events seen and m_hat following them: on the exact state within 2 % and
    staying there; on sensors (m_hat wanders with the gusts) its mean within MASS_MEAN_TOL_PCT."""
    events = summary["payload_events"]
    if len(events) != 2:
        return False
    if on_sensors:
        return all(e["mhat_err_pct"] is not None and abs(e["mhat_err_pct"]) <= MASS_MEAN_TOL_PCT for e in events)
    return all(e["settle_s"] is not None for e in events)


def resolve_scenario(name_or_path: str | None) -> str:
    """--scenario: a file, or a shipped scenario by name (default: demo)."""
    if not name_or_path:
        return shipped("demo.toml")
    p = Path(name_or_path)
    if not p.exists() and not p.suffix and resources.files("sim.scenarios").joinpath(f"{name_or_path}.toml").is_file():
        return shipped(f"{name_or_path}.toml")
    return str(p)


def cmd_demo(args) -> int:
    """`quadsitl demo [--scenario S] [--in-process] [--compare]`: the mission with a payload
    pickup and drop, flown in lockstep from the ground link (run_demo) or in one process
    (gcs_tools.analysis.demo_inproc), on the scenario given (a ground-flown one: ``[reference] kind =
    "ground"`` and gripper payload events, like demo and demo_realistic); --compare adds the
    in-process comparison with the baselines on the practical scenario."""
    import datetime as _dt

    from sim.scenario import ScenarioError, load_scenario

    path = resolve_scenario(getattr(args, "scenario", None))
    try:
        sc = load_scenario(path)
    except (OSError, ScenarioError) as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 2
    if sc.reference_table.get("kind") != "ground":
        print(f"demo: {path}: the demo flies a mission from the ground link; this scenario has a scripted "
              f"reference ([reference] kind = {sc.reference_table.get('kind')!r}): fly it with quadsitl paper "
              f"--scenario or quadsitl up --scenario", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    controller = getattr(args, "controller", None)
    if controller is not None:  # the scenario with that law, a file in the run's directory
        from sim.scenario import scenario_variant

        out.mkdir(parents=True, exist_ok=True)
        variant = out / f"{sc.name}-{controller}.toml"
        variant.write_text(scenario_variant(path, **{"fcu.controller": controller}))
        path = str(variant)
        args.scenario = path
    if args.in_process:
        from gcs_tools.analysis.demo_inproc import run_demo_inprocess

        # the default scenario (demo) is run_demo_inprocess's and run_demo's own
        extra = {"scenario_path": path} if getattr(args, "scenario", None) else {}
        rc = run_demo_inprocess(out, **extra)
    else:
        extra = {"scenario": path} if getattr(args, "scenario", None) else {}
        rc = run_demo(out, speed=args.speed, progress=not args.no_progress, **extra)
    if args.compare:
        from gcs_tools.analysis.paper import format_tables, run_paper

        print("\ndemo: the practical scenario in process, against the baselines (CLATC, ASMC, PD)")
        summary = run_paper(load_scenario("practical"), None, ["nested-adaptive", "clatc", "asmc", "pd"],
                            out / "comparison", progress=not args.no_progress)
        print(format_tables(summary))
    return rc


def _envelope(t: np.ndarray, y: np.ndarray, buckets: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) thinned for a line plot: the lowest and the highest sample of each of about
    ``buckets`` equal runs, in time order, so every peak a pixel could show is still there
    (a 51 s flight at 1 kHz is 51,000 samples: drawing them all took most of the demo's
    plotting time)."""
    n = len(t)
    k = n // buckets
    if k < 2:
        return t, y
    m = (n // k) * k
    tb, yb = t[:m].reshape(-1, k), y[:m].reshape(-1, k)
    imin, imax = yb.argmin(axis=1), yb.argmax(axis=1)
    lo, hi = np.minimum(imin, imax), np.maximum(imin, imax)
    r = np.arange(len(yb))
    tt = np.column_stack((tb[r, lo], tb[r, hi])).ravel()
    yy = np.column_stack((yb[r, lo], yb[r, hi])).ravel()
    return np.concatenate((tt, t[m:])), np.concatenate((yy, y[m:]))


FLIGHT_FIGURES = ("path3d", "altitude_mass", "attitude", "inputs")


def plot_flight(cols, out: Path, which: tuple[str, ...] = FLIGHT_FIGURES) -> list[Path]:
    """The demo's figures (FLIGHT_FIGURES, or those named in ``which``) as PNGs in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = cols["t_s"]
    # fixed margins: constrained_layout measured every text box and took half the time
    MARGINS = dict(left=0.09, right=0.98, bottom=0.09, top=0.97, hspace=0.12)
    PNG = {"compress_level": 1}  # zlib's fastest: a larger file, a fifth of the encoding time

    def line(ax, name, *args, **kwargs):
        ax.plot(*_envelope(t, cols[name]), *args, **kwargs)

    def path3d():
        fig = plt.figure(figsize=(7, 6))
        ax = fig.add_subplot(projection="3d")
        step = max(1, len(t) // 3000)  # the path is smooth: every step-th sample
        ax.plot(cols["x_m_d"][::step], cols["y_m_d"][::step], cols["z_m_d"][::step], "k", lw=1, alpha=0.6,
                label="setpoint")
        ax.plot(cols["x_m"][::step], cols["y_m"][::step], cols["z_m"][::step], lw=1.2, label="flown")
        ax.set_xlabel("x North (m)")
        ax.set_ylabel("y West (m)")
        ax.set_zlabel("z Up (m)")
        ax.legend()
        return fig

    def altitude_mass():
        fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
        fig.subplots_adjust(**MARGINS)
        line(axes[0], "z_m_d", "k", lw=1, alpha=0.6, label="z setpoint")
        line(axes[0], "z_m", label="z")
        axes[0].set_ylabel("altitude (m)")
        line(axes[1], "mass_true_kg", "k", lw=1.5, label="true mass")
        line(axes[1], "mass_est_kg", label="m_hat")
        axes[1].set_ylabel("mass (kg)")
        axes[1].set_xlabel("t (s)")
        for a in axes:
            a.grid(alpha=0.3)
            a.legend(fontsize=8)
        return fig

    def attitude():
        fig, axes = plt.subplots(3, 1, figsize=(9, 6), sharex=True)
        fig.subplots_adjust(**MARGINS)
        for a, (c, lab) in zip(axes, (("phi_rad", "phi"), ("theta_rad", "theta"), ("psi_rad", "psi")), strict=True):
            line(a, c + "_d", "k", lw=1, alpha=0.6)
            line(a, c)
            a.set_ylabel(f"{lab} (rad)")
            a.grid(alpha=0.3)
        axes[-1].set_xlabel("t (s)")
        return fig

    def inputs():
        fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
        fig.subplots_adjust(**MARGINS)
        line(axes[0], "u_n")
        axes[0].set_ylabel("u (N)")
        for i in range(1, 5):
            line(axes[1], f"motor{i}_n", lw=0.8, label=f"motor {i}")
        axes[1].set_ylabel("motor thrust (N)")
        axes[1].legend(fontsize=7, ncol=4)
        axes[-1].set_xlabel("t (s)")
        for a in axes:
            a.grid(alpha=0.3)
        return fig

    makers = {"path3d": path3d, "altitude_mass": altitude_mass, "attitude": attitude, "inputs": inputs}
    paths = []
    for name in which:
        fig = makers[name]()
        paths.append(out / f"{name}.png")
        fig.savefig(paths[-1], dpi=110, pil_kwargs=PNG)
        plt.close(fig)
    return paths


def _plot_zenoh(out: Path) -> None:
    """The monitoring plane's figures from zenoh.jsonl (in a forked child)."""
    from gcs_tools.ground.zenoh_tools import plot as plot_zenoh

    try:
        plot_zenoh(out / "zenoh.jsonl", out / "zenoh")
    except (OSError, ValueError) as exc:
        print(f"demo: no Zenoh plots: {exc}", file=sys.stderr, flush=True)


def run_demo(out: Path, *, speed: float = 0.0, progress: bool = True, timeout_s: float = 300.0,
             scenario: str | None = None) -> int:
    """`quadsitl demo`: the mission flown in lockstep from the ground link (_fly_lockstep),
    then the run's files, summary and figures (_write_run); exit code 0 if it landed and
    m_hat followed both payload events (demo_ok)."""
    import time

    from sim.scenario import load_scenario

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    scenario, plan = resolve_scenario(scenario), shipped("demo.plan")
    sc = load_scenario(scenario)
    ep = zenoh_endpoint()
    print(f"demo: sim and fcu in lockstep (--speed {speed:g}), scenario {sc.name}, mission {Path(plan).name} with a payload "
          f"pickup and drop; watch it live: quadsitl watch --zenoh-connect {ep}", flush=True)
    flown = _fly_lockstep(out, scenario, plan, ep, speed=speed, progress=progress, timeout_s=timeout_s)
    if flown is None:
        return 1
    return _write_run(out, sc, *flown, t0)


def _fly_lockstep(out: Path, scenario: str, plan: str, ep: str, *, speed: float, progress: bool,
                  timeout_s: float):
    """The recorder, the fcu and the sim started, the plan flown over the ground link, all
    stopped; (flight log, mission items), or None if it failed (said on stderr)."""
    from gcs_tools.ground.fly import fly
    from gcs_tools.ground.mission_client import MissionError, Tlog, connect, load_plan

    with Stack(echo=False) as st:
        rec = fcu = sim = None
        failed = False
        try:
            rec = st.start_cli("record", "record", "--out", str(out / "zenoh.jsonl"), "--until-gone",
                               "--duration", str(timeout_s), "--zenoh-connect", ep)
            sim_url = f"udp:127.0.0.1:{free_port()}"  # the sim's own port: the fcu takes states from it alone
            fcu, sim_port, gcs_port = st.start_fcu(
                scenario, ["--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0", "--zenoh-listen", ep,
                           "--sim-peer", sim_url, "--log", str(out / "fcu_log.csv"),
                           "--ulog", str(out / "fcu.ulg")])
            if gcs_port is None:
                raise StackError("the fcu has no ground link: " + " | ".join(fcu.lines[-4:]))
            sim = st.start_sim(scenario, sim_port, speed, ["--zenoh-connect", ep, "--bind", sim_url,
                                                           "--log", str(out / "sim_log.csv"),
                                                           "--ulog", str(out / "sim.ulg")])
            conn = connect(f"udpout:127.0.0.1:{gcs_port}")
            tlog = Tlog(conn, out / "ground.tlog")
            items = load_plan(plan)
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=len(items), unit="item", desc="demo mission", file=sys.stderr)
            try:
                flight = fly(conn, items, timeout_s=timeout_s,
                             progress=(lambda t, seq, n: bar.update(seq + 1 - bar.n)) if bar else None)
            finally:
                if bar is not None:
                    bar.close()
                tlog.close()
                conn.close()
        except (MissionError, StackError) as exc:
            print(f"demo: FAILED: {exc}", file=sys.stderr)
            failed = True
        finally:
            # the sim and the fcu by PID, together (each writes its log on the way out); the
            # recorder ends by itself when the fcu's liveliness token goes (what it still
            # has queued is written), else by PID
            st.stop_together([c for c in (sim, fcu) if c is not None])
            if rec is not None and not failed:
                st.wait(rec, 10.0)
    return None if failed else (flight, items)


def _write_run(out: Path, sc, flight, items, t0: float) -> int:
    """flight.csv, summary.json and the figures of a lockstep demo from its two logs."""
    import time

    from gcs_tools import background
    from gcs_tools.ground.fly import format_flight

    print(format_flight(flight, items))
    # flight.csv from the two logs' text by a forked child, while this process reads them
    # as numbers and makes the summary and the plots; the Zenoh figures (a second or two of
    # the plotting library) by another child meanwhile (no fork: here, in turn)
    writer = background.start(write_flight_csv, out) or write_flight_csv(out)
    cols = join_logs(out)
    join_ulogs(out, [""], "demo")  # vehicle.ulg: the fcu's flight log and the sim's truth in one
    zplots = background.start(_plot_zenoh, out) or _plot_zenoh(out)
    summary = summarise_flight(cols, flight)
    summary["mode"] = "lockstep"
    summary["scenario"] = sc.name
    summary["flight_wall_s"] = time.perf_counter() - t0
    write_json(out / "summary.json", summary)
    print(format_summary(summary))
    plot_flight(cols, out)
    for child, what in ((writer, out / "flight.csv"), (zplots, out / "zenoh" / "*.png")):
        if child is None:  # done in this process
            continue
        child.join(120.0)
        if child.exitcode != 0:
            if child.is_alive():
                child.kill()
                child.join(5.0)
            print(f"demo: FAILED to write {what} (exit {child.exitcode})", file=sys.stderr)
            return 1
    print(f"demo: wrote {out}: summary.json, flight.csv, vehicle.ulg, ground.tlog, zenoh.jsonl, *.png")
    ok = demo_ok(summary, not sc.sensors.truth) and summary["landed_disarmed_s"] is not None
    return 0 if ok else 1
