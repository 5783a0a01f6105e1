"""`quadsitl demo`: the main job. The sim and the fcu in lockstep, a mission flown from the
ground link with a payload picked up and dropped, m_hat following it, a summary and plots.

Everything lands in runs/<timestamp>/: fcu_log.csv and sim_log.csv (each side's own log),
flight.csv (both joined on time_usec, the `quadsitl paper` columns), ground.tlog (the
ground link, readable by mavlogdump.py), zenoh.jsonl, summary.json and the figures.
"""

from __future__ import annotations

import json
import sys
from importlib import resources
from pathlib import Path

import numpy as np

from contract.csvlog import read_array
from gcs_tools.stack import Stack, StackError, free_port, zenoh_endpoint


def _shipped(name: str) -> str:
    return str(resources.files("sim.scenarios").joinpath(name))


def join_logs(out: Path) -> dict[str, np.ndarray]:
    """sim_log.csv and fcu_log.csv on their common times -> the COLUMNS of a run."""
    from gcs_tools.inproc import join_columns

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
    from gcs_tools.inproc import COLUMNS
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


def payload_events(cols) -> list[int]:
    m = cols["mass_true_kg"]
    return [int(i) + 1 for i in np.nonzero(np.diff(m) != 0.0)[0]]


GROUND_Z_M = 0.0  # the sim's ground plane (sim.plant.GroundContact)


def _local_truth(cols) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sim's true position in the frame of the setpoints (the fcu's local frame: its
    origin moves to a GPS estimator's first fix, x_m_origin..; zero otherwise)."""
    return (cols["x_m"] - cols["x_m_origin"], cols["y_m"] - cols["y_m_origin"], cols["z_m"] - cols["z_m_origin"])


def _rms(e: np.ndarray) -> float | None:
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e * e))) if len(e) else None


HOVER_SPEED_MPS = 0.05  # a setpoint moving slower than this is a hover (the tracking summary)
SETTLE_WINDOW_S = 1.0  # m_hat is judged from this long after an event (issue 20: within 1.0 s)


def _segment_mass(cols, t, i: int, j: int, t_at: float) -> dict:
    """The mass since the event (fcu.core.payload_mass) and its std at t_at (the end of the
    hover after it), and at the segment's end; None without a measurement."""
    if "mass_seg_kg" not in cols:
        return {}
    out = {}
    for key, tt in (("hover", t_at), ("end", t[j - 1])):
        k = min(j - 1, max(i, int(np.searchsorted(t, tt)) - 1))
        m, s = float(cols["mass_seg_kg"][k]), float(cols["mass_seg_std_kg"][k])
        out[f"mass_seg_{key}_kg"] = m if np.isfinite(m) else None
        out[f"mass_seg_{key}_std_kg"] = s if np.isfinite(s) else None
    return out


def _dip(z_d: np.ndarray, z: np.ndarray, pre: np.ndarray, sel: np.ndarray) -> float | None:
    """The largest z_d - z over ``sel`` against its mean over ``pre`` (m); None without data."""
    ok_pre, ok_sel = pre & np.isfinite(z) & np.isfinite(z_d), sel & np.isfinite(z) & np.isfinite(z_d)
    if not ok_sel.any():
        return None
    offset = float(np.mean(z_d[ok_pre] - z[ok_pre])) if ok_pre.any() else 0.0
    return float(np.max(z_d[ok_sel] - z[ok_sel]) - offset)


def _setpoint_speed(cols) -> np.ndarray:
    t = cols["t_s"]
    if len(t) < 3:
        return np.zeros_like(t)
    with np.errstate(invalid="ignore"):
        return np.sqrt(sum(np.gradient(cols[c], t) ** 2 for c in ("x_m_d", "y_m_d", "z_m_d")))
AIRBORNE_M = 0.1  # the tracking summary counts the flight from this true height above the ground


def summarise_flight(cols, flight) -> dict:
    t = cols["t_s"]
    events = payload_events(cols)
    x, y, z = _local_truth(cols)
    speed = _setpoint_speed(cols)
    out_events = []
    for k, i in enumerate(events):
        j = events[k + 1] if k + 1 < len(events) else len(t)
        true_after = cols["mass_true_kg"][i]
        err = np.abs(cols["mass_est_kg"][i:j] - true_after) / true_after
        outside = np.nonzero(err > 0.02)[0]
        settle = 0.0 if len(outside) == 0 else (float(t[i + outside[-1] + 1] - t[i]) if outside[-1] + 1 < j - i else None)
        first = np.nonzero(err <= 0.02)[0]
        # on sensors m_hat wanders with the gusts and never stays in a 2 % band: its mean and
        # spread from 0.5 s after the event to the next event (or the touchdown) say more
        t_end = t[j - 1]
        if k + 1 == len(events) and flight.landed_disarmed_s is not None:
            t_end = min(t_end, flight.landed_disarmed_s - 2.0)
        win = (t[i:j] >= t[i] + 0.5) & (t[i:j] <= t_end)
        rel = (cols["mass_est_kg"][i:j][win] - true_after) / true_after if win.any() else np.array([np.nan])
        dip_sel = (t >= t[i]) & (t <= t[i] + 3.0)
        # the dip the event caused: the altitude error against its mean over the 0.5 s before
        # (on a GPS the truth sits a constant offset from the setpoints' frame: the origin's
        # height error; on the truth and mocap that mean is a few tenths of a millimetre)
        pre = (t >= t[i] - 0.5) & (t < t[i])
        offset = float(np.mean(cols["z_m_d"][pre] - z[pre])) if pre.any() else 0.0
        # m_hat from 1 s after the event to the end of the hover there (the setpoint starting
        # to move again): what a user reads off while the vehicle holds the point
        moving = np.nonzero((t[i:j] > t[i] + SETTLE_WINDOW_S) & (speed[i:j] >= HOVER_SPEED_MPS))[0]
        hover_end = t[i + moving[0]] if len(moving) else t_end
        hv = (t[i:j] >= t[i] + SETTLE_WINDOW_S) & (t[i:j] <= hover_end)
        hover_err = err[hv] if hv.any() else np.array([np.nan])
        out_events.append({
            "t_s": float(t[i]), "mass_before_kg": float(cols["mass_true_kg"][i - 1]),
            "mass_after_kg": float(true_after), "mass_est_end_kg": float(cols["mass_est_kg"][j - 1]),
            # signed: the estimate's error at the end (err is its size)
            "mass_est_error_end_pct": float(100 * (cols["mass_est_kg"][j - 1] - true_after) / true_after),
            "settle_2pct_s": settle,
            "first_within_2pct_s": float(t[i + first[0]] - t[i]) if len(first) else None,
            "mass_est_mean_error_pct": float(100 * np.mean(rel)), "mass_est_std_pct": float(100 * np.std(rel)),
            "mass_est_max_error_pct": float(100 * np.max(np.abs(rel))),
            "max_altitude_dip_m": float(np.max(cols["z_m_d"][dip_sel] - z[dip_sel]) - offset),
            # the same dip of the flown state (the estimate): on a GPS the truth's carries the
            # receiver's own drift over those 3 s, which no controller sees
            "max_altitude_dip_est_m": _dip(cols["z_m_d"], cols["z_m_est"], pre, dip_sel),
            "mass_est_max_error_hover_pct": float(100 * np.max(hover_err)),
            "hover_s": float(hover_end - t[i]),
            **_segment_mass(cols, t, i, j, hover_end),
        })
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
        st = "not within 2 %" if e["settle_2pct_s"] is None else f"within 2 % after {e['settle_2pct_s']:.2f} s"
        dip_est = e.get("max_altitude_dip_est_m")
        flown = f" (the estimate's {round(1000 * dip_est)} mm)" if on_gps and dip_est is not None else ""
        lines.append(f"  t = {e['t_s']:6.2f} s  {e['mass_before_kg']:.3f} -> {e['mass_after_kg']:.3f} kg: "
                     f"m_hat {e['mass_est_end_kg']:.3f} kg ({e['mass_est_error_end_pct']:+.2f} %) {st}; "
                     f"largest altitude dip {round(1000 * e['max_altitude_dip_m'])} mm{flown}")
        if "mass_est_mean_error_pct" in e:
            fw = "never" if e.get("first_within_2pct_s") is None else f"{e['first_within_2pct_s']:.2f} s"
            lines.append(f"      from 0.5 s on: m_hat mean error {e['mass_est_mean_error_pct']:+.2f} %, std "
                         f"{e['mass_est_std_pct']:.2f} %, max |error| {e['mass_est_max_error_pct']:.2f} %; "
                         f"first within 2 % after {fw}")
            if "mass_est_max_error_hover_pct" in e:
                lines.append(f"      from 1 s on while it holds the point ({e['hover_s']:.1f} s): max |error| "
                             f"{e['mass_est_max_error_hover_pct']:.2f} %")
            parts = [f"{e[f'mass_seg_{k}_kg']:.3f} ± {e[f'mass_seg_{k}_std_kg']:.3f} kg {where}"
                     for k, where in (("hover", "at the end of that hold"), ("end", "at the next event"))
                     if e.get(f"mass_seg_{k}_kg") is not None and e.get(f"mass_seg_{k}_std_kg") is not None]
            if parts:
                lines.append(f"      the mass since the event (1 sigma): {', '.join(parts)}")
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
        return all(abs(e["mass_est_mean_error_pct"]) <= MASS_MEAN_TOL_PCT for e in events)
    return all(e["settle_2pct_s"] is not None for e in events)


def resolve_scenario(name_or_path: str | None) -> str:
    """--scenario: a file, or a shipped scenario by name (default: demo)."""
    if not name_or_path:
        return _shipped("demo.toml")
    p = Path(name_or_path)
    if not p.exists() and not p.suffix and resources.files("sim.scenarios").joinpath(f"{name_or_path}.toml").is_file():
        return _shipped(f"{name_or_path}.toml")
    return str(p)


def cmd_demo(args) -> int:
    """`quadsitl demo [--scenario S] [--in-process] [--compare]`: the mission with a payload
    pickup and drop, flown in lockstep from the ground link (run_demo) or in one process
    (gcs_tools.demo_inproc), on the scenario given (a ground-flown one: ``[reference] kind =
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
        from gcs_tools.demo_inproc import run_demo_inprocess

        # the default scenario (demo) is run_demo_inprocess's and run_demo's own
        extra = {"scenario_path": path} if getattr(args, "scenario", None) else {}
        rc = run_demo_inprocess(out, **extra)
    else:
        extra = {"scenario": path} if getattr(args, "scenario", None) else {}
        rc = run_demo(out, speed=args.speed, progress=not args.no_progress, **extra)
    if args.compare:
        from gcs_tools.paper import format_tables, run_paper

        print("\ndemo: the practical scenario in process, against the baselines (CLATC, ASMC, PD)")
        summary = run_paper(load_scenario("practical"), None, ["ours", "clatc", "asmc", "pd"],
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
    from gcs_tools.monitor import plot as plot_zenoh

    try:
        plot_zenoh(out / "zenoh.jsonl", out / "zenoh")
    except (OSError, ValueError) as exc:
        print(f"demo: no Zenoh plots: {exc}", file=sys.stderr, flush=True)


def run_demo(out: Path, *, speed: float = 0.0, progress: bool = True, timeout_s: float = 300.0,
             scenario: str | None = None) -> int:
    from gcs_tools.fly import fly, format_flight
    from gcs_tools.mission import MissionError, Tlog, connect, load_plan
    from gcs_tools.paper import _json_safe

    out.mkdir(parents=True, exist_ok=True)
    import time

    from sim.scenario import load_scenario

    t0 = time.perf_counter()
    scenario, plan = resolve_scenario(scenario), _shipped("demo.plan")
    sc = load_scenario(scenario)
    ep = zenoh_endpoint()
    print(f"demo: sim and fcu in lockstep (--speed {speed:g}), scenario {sc.name}, mission {Path(plan).name} with a payload "
          f"pickup and drop; watch it live: quadsitl watch --zenoh-connect {ep}", flush=True)
    with Stack(echo=False) as st:
        rec = fcu = sim = None
        failed = False
        try:
            rec = st.start_cli("record", "record", "--out", str(out / "zenoh.jsonl"), "--until-gone",
                               "--duration", str(timeout_s), "--zenoh-connect", ep)
            sim_url = f"udp:127.0.0.1:{free_port()}"  # the sim's own port: the fcu takes states from it alone
            fcu, sim_port, gcs_port = st.start_fcu(
                scenario, ["--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0", "--zenoh-listen", ep,
                           "--sim-peer", sim_url, "--log", str(out / "fcu_log.csv")])
            if gcs_port is None:
                raise StackError("the fcu has no ground link: " + " | ".join(fcu.lines[-4:]))
            sim = st.start_sim(scenario, sim_port, speed, ["--zenoh-connect", ep, "--bind", sim_url,
                                                           "--log", str(out / "sim_log.csv")])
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
    if failed:
        return 1
    print(format_flight(flight, items))
    # flight.csv from the two logs' text by a forked child, while this process reads them
    # as numbers and makes the summary and the plots; the Zenoh figures (a second or two of
    # the plotting library) by another child meanwhile (no fork: here, in turn)
    from gcs_tools import background

    writer = background.start(write_flight_csv, out) or write_flight_csv(out)
    cols = join_logs(out)
    zplots = background.start(_plot_zenoh, out) or _plot_zenoh(out)
    summary = summarise_flight(cols, flight)
    summary["mode"] = "lockstep"
    summary["scenario"] = sc.name
    summary["flight_wall_s"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2))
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
    print(f"demo: wrote {out}: summary.json, flight.csv, ground.tlog, zenoh.jsonl, *.png")
    ok = demo_ok(summary, not sc.sensors.truth) and summary["landed_disarmed_s"] is not None
    return 0 if ok else 1
