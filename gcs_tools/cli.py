"""The `quadsitl` command."""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import sys
from pathlib import Path

from fcu.config import CONTROLLERS, PRESETS, ConfigError
from contract.monitoring import DEFAULT_ENDPOINT, add_zenoh_arguments


def _scenario_for(args):
    from sim.scenario import load_scenario

    return load_scenario(args.scenario if args.scenario else args.preset or "paper")


def cmd_paper(args) -> int:
    from gcs_tools.paper import format_tables, run_paper

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers:
        raise ConfigError(f"--controllers: unknown {bad}; choose from {','.join(CONTROLLERS)}")
    scenario = _scenario_for(args)
    if args.duration is not None:
        import dataclasses

        if not args.duration > 0:
            raise ConfigError("--duration must be > 0")
        w0, w1 = scenario.fitness_window_s
        scenario = dataclasses.replace(scenario, duration_s=args.duration,
                                       fitness_window_s=(min(w0, args.duration / 2), min(w1, args.duration)))
    out = Path(args.out) if args.out else None
    summary = run_paper(scenario, args.preset, controllers, out, plots=not args.no_plots,
                        progress=not args.no_progress)
    print(format_tables(summary))
    if out is not None:
        print(f"\nwrote {out}/summary.json, one CSV per run" + ("" if args.no_plots else " and figures"))
    return 0 if all(r["diverged_at_s"] is None for r in summary["runs"] if r["controller"] == "ours") else 1


def cmd_demo(args) -> int:
    """The main job: a mission with a payload pickup and drop, flown in lockstep from the
    ground link (gcs_tools/demo.py); --compare adds the in-process comparison with the
    baselines on the practical scenario."""
    from gcs_tools.demo import run_demo

    out = Path(args.out) if args.out else Path("runs") / _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    rc = run_demo(out, speed=args.speed, progress=not args.no_progress)
    if args.compare:
        from gcs_tools.paper import format_tables, run_paper
        from sim.scenario import load_scenario

        print("\ndemo: the practical scenario in process, against the baselines (CLATC, ASMC, PD)")
        summary = run_paper(load_scenario("practical"), None, ["ours", "clatc", "asmc", "pd"],
                            out / "comparison", progress=not args.no_progress)
        print(format_tables(summary))
    return rc


def cmd_sim(args) -> int:
    from contract.urls import parse_udp_url
    from sim.lockstep import run_sim_process
    from sim.scenario import load_scenario

    try:
        parse_udp_url(args.fcu)
    except ValueError as exc:
        raise ConfigError(f"--fcu: {exc}") from None
    if args.speed < 0 or (args.no_lockstep and args.speed == 0):
        raise ConfigError("--speed must be >= 0 (and > 0 with --no-lockstep)")
    if not args.step_us:
        from fcu.config import flight_config_from_table

        args.step_us = flight_config_from_table(load_scenario(args.scenario).fcu_table).inner_period_us
    args.zenoh = _zenoh_options(args)
    return run_sim_process(args)


def _zenoh_options(args):
    from contract.monitoring import options_from_args

    try:
        return options_from_args(args, sysid=args.sysid)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def _fcu_config(args):
    """The fcu's config and reference from --scenario (its [fcu] and [reference] tables
    only: the fcu never reads the truth) or from --preset."""
    import dataclasses
    import tomllib

    from fcu.config import flight_config_from_table, preset
    from fcu.core.trajectory import PaperTrajectory, reference_from_table
    from sim.scenario import ScenarioError, scenario_text

    if args.scenario:
        try:
            data = tomllib.loads(scenario_text(args.scenario))
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{args.scenario}: not valid TOML: {exc}") from None
        table = dict(data.get("fcu", {}))
        if args.preset:
            table["preset"] = args.preset
        config = flight_config_from_table(table)
        reference = reference_from_table(data.get("reference", {}))
    else:
        config, reference = preset(args.preset or "practical"), PaperTrajectory()
    if args.controller:
        config = dataclasses.replace(config, controller=args.controller)
    return config, reference


def cmd_fcu(args) -> int:
    import asyncio

    from fcu.flight import FlightCore
    from fcu.links.ground import LinkConfig
    from fcu.service import ServiceOptions, run_service
    from contract.urls import parse_udp_url

    if args.plant == "px4":
        return _cmd_fcu_px4(args)
    try:
        host, port = parse_udp_url(args.sim)
    except ValueError as exc:
        raise ConfigError(f"--sim: {exc}") from None
    config, reference = _fcu_config(args)
    commander = None
    if args.reference == "ground" or reference is None:
        from fcu.vehicle import Commander

        commander = Commander(log=lambda m: print(m, file=sys.stderr, flush=True))
    if args.params:
        owners = {"flight": config, "link": LinkConfig()}
        if commander is not None:
            owners["commander"] = commander.cfg
        owners = _load_params_file(owners, args.params)
        config = owners["flight"]
        link_cfg = owners["link"]
        if commander is not None:
            commander.cfg = owners["commander"]
    else:
        link_cfg = LinkConfig()
    gcs_bind = None
    outputs = ()
    if not args.no_gcs:
        try:
            gcs_bind = parse_udp_url(args.gcs_bind)
            outputs = tuple(parse_udp_url(u) for u in (args.gcs if args.gcs is not None else
                                                        ["udp:127.0.0.1:14550", "udp:127.0.0.1:14540"]))
        except ValueError as exc:
            raise ConfigError(f"--gcs/--gcs-bind: {exc}") from None
    home = None
    if args.home:
        try:
            home = tuple(float(v) for v in args.home.split(","))
            if len(home) != 3 or not (-90 <= home[0] <= 90 and -180 <= home[1] <= 180):
                raise ValueError
        except ValueError:
            raise ConfigError(f"--home: expected LAT,LON,ALT in degrees and metres, got {args.home!r}") from None
    signing = None
    if args.signing_key:
        from fcu.links.signing import Signing, SigningError, load_key

        try:
            signing = Signing(load_key(args.signing_key), trusted=args.signing_trusted)
        except SigningError as exc:
            raise ConfigError(str(exc)) from None
        print(f"fcu: ground link signed ({signing!r}){', SETUP_SIGNING accepted' if signing.trusted else ''}",
              file=sys.stderr)
    elif args.signing_trusted:
        raise ConfigError("--signing-trusted needs --signing-key")
    opts = ServiceOptions(host, port, sim_timeout_s=args.sim_timeout, log_path=args.log, sysid=args.sysid,
                          clock=args.clock, zenoh=_zenoh_options(args), gcs_bind=gcs_bind,
                          gcs_outputs=outputs, home=home, commander=commander, params_path=args.params,
                          link_cfg=link_cfg, signing=signing)
    return asyncio.run(run_service(FlightCore(config), reference, opts))


def _load_params_file(owners: dict, path: str) -> dict:
    """--params FILE at start-up: every valid line applies (restart-only ones too), a bad
    line is reported and skipped, a missing file is created by the first save."""
    from fcu.params import apply_params_text

    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        print(f"fcu: parameter file {path} does not exist yet: defaults; "
              "MAV_CMD_PREFLIGHT_STORAGE (param1 = 1) writes it", file=sys.stderr)
        return owners
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"--params {path}: {exc}") from None
    owners, applied, errors = apply_params_text(owners, text, path)
    for e in errors:
        print(f"fcu: WARNING: {e}", file=sys.stderr)
    print(f"fcu: parameters from {path}: {len(applied)} set ({', '.join(applied) or 'none'}), "
          f"{len(errors)} refused", file=sys.stderr)
    return owners


def _cmd_fcu_px4(args) -> int:
    """--plant px4 --sim tcp:HOST:PORT|udp:HOST:PORT --vehicle FILE."""
    import asyncio
    import re
    import tomllib

    from contract.codec import Codec
    from contract.urls import parse_endpoint
    from fcu.links.px4_plant import Px4Motors, Px4PlantClient
    from fcu.service import run_px4_service

    try:
        parse_endpoint(args.sim, ("tcp", "udp"))
    except ValueError as exc:
        raise ConfigError(f"--sim: {exc}") from None
    if not args.vehicle:
        raise ConfigError("--plant px4 needs --vehicle FILE (the vehicle TOML: [fcu], [px4])")
    try:
        data = tomllib.loads(Path(args.vehicle).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"--vehicle {args.vehicle}: {exc}") from None
    ns = argparse.Namespace(scenario=None, preset=args.preset, controller=args.controller)
    from fcu.config import flight_config_from_table
    from fcu.core.trajectory import reference_from_table

    table = dict(data.get("fcu", {}))
    if ns.preset:
        table["preset"] = ns.preset
    config = flight_config_from_table(table)
    if ns.controller:
        import dataclasses

        config = dataclasses.replace(config, controller=ns.controller)
    reference = reference_from_table(data.get("reference", {}))
    px4 = dict(data.get("px4", {}))
    try:
        motors = Px4Motors(
            thrust_max_n=float(px4.pop("thrust_max_n", config.vehicle.motor_thrust_max_n or 0.0)),
            thrust_model_factor=float(px4.pop("thrust_model_factor", 0.0)),
            channels=tuple(int(c) for c in px4.pop("channels", (0, 1, 2, 3))),
        )
        if px4:
            raise ValueError(f"unknown field px4.{sorted(px4)[0]}")
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"--vehicle {args.vehicle}: {exc}") from None
    from fcu.flight import FlightCore

    client = Px4PlantClient(FlightCore(config), reference, Codec(args.sysid, 1), motors,
                            log=lambda m: print(m, file=sys.stderr, flush=True),
                            record=args.log is not None)
    return asyncio.run(run_px4_service(client, args.sim, args.log))


def cmd_up(args) -> int:
    from gcs_tools.paper import format_tables
    from gcs_tools.up import run_up

    if args.speed < 0:
        raise ConfigError("--speed must be >= 0")
    extra = ["--controller", args.controller] if args.controller else []
    out = Path(args.out) if args.out else None
    r = run_up(args.scenario, speed=args.speed, out=out, extra_fcu=extra, zenoh=not args.no_zenoh)
    print(f"up: sim exit {r['sim_rc']}, fcu exit {r['fcu_rc']}, {r['wall_s']:.2f} s wall")
    if "summary" in r:
        print(format_tables(r["summary"]))
        print(f"\nwrote {out}/summary.json and {r['summary']['runs'][0]['run']}.csv")
    if r["interrupted"]:
        return 130
    return 0 if r["sim_rc"] == 0 and r["fcu_rc"] == 0 else 1


def cmd_watch(args) -> int:
    from gcs_tools.monitor import watch

    return watch(_zenoh_options(args), sysid=str(args.sysid) if args.sysid else "*",
                 duration_s=args.duration, plain=args.plain or not sys.stdout.isatty())


def cmd_record(args) -> int:
    from gcs_tools.monitor import record

    r = record(_zenoh_options(args), Path(args.out), sysid=str(args.sysid) if args.sysid else "*",
               duration_s=args.duration, until_gone=args.until_gone)
    total = sum(r["samples"].values())
    print(f"record: {total} samples to {args.out} ({', '.join(f'{k}: {n}' for k, n in sorted(r['samples'].items())) or 'none'}), "
          f"{r['dropped']} dropped")
    return 0


def cmd_plot(args) -> int:
    from gcs_tools.monitor import plot

    try:
        paths = plot(Path(args.file), Path(args.out or Path(args.file).with_suffix("")))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"plot: {exc}") from None
    print("plot: wrote " + ", ".join(str(p) for p in paths))
    return 0


@contextlib.contextmanager
def _ground(args):
    """A pymavlink connection to the vehicle (and its --tlog), closed on the way out."""
    from gcs_tools.mission import MissionError, Tlog, connect

    try:
        conn = connect(args.url, timeout_s=args.timeout)
    except MissionError as exc:
        raise ConfigError(str(exc)) from None
    tlog = Tlog(conn, args.tlog) if args.tlog else None
    try:
        yield conn
    finally:
        if tlog:
            tlog.close()
        conn.close()


def cmd_mission(args) -> int:
    from gcs_tools import mission as ms

    try:
        items = ms.load_mission(args.file) if args.action == "upload" else None
    except ms.MissionFileError as exc:
        raise ConfigError(str(exc)) from None  # a broken file: nothing uploaded
    with _ground(args) as conn:
        return _mission_action(args, ms, conn, items)


def _mission_action(args, ms, conn, items) -> int:
    try:
        if args.action == "upload":
            ms.upload(conn, items)
            print(f"mission: uploaded {len(items)} items from {args.file}")
        elif args.action == "download":
            got = ms.download(conn)
            home = _home_of(conn)
            (ms.save_plan if str(args.file).endswith(".plan") else ms.save_wpl)(args.file, got, home)
            print(f"mission: downloaded {len(got)} items to {args.file}")
        else:
            ms.clear(conn)
            print("mission: cleared")
        return 0
    except ms.MissionError as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 1


def _home_of(conn) -> tuple[float, float, float]:
    from gcs_tools.mission import M

    conn.mav.command_long_send(conn.target_system, conn.target_component, M.MAV_CMD_REQUEST_MESSAGE, 0,
                               M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
    h = conn.recv_match(type="HOME_POSITION", blocking=True, timeout=3.0)
    return (h.latitude * 1e-7, h.longitude * 1e-7, h.altitude * 1e-3) if h else (0.0, 0.0, 0.0)


def cmd_fly(args) -> int:
    from gcs_tools import mission as ms
    from gcs_tools.fly import fly, format_flight

    try:
        items = ms.load_mission(args.file)
    except ms.MissionFileError as exc:
        raise ConfigError(str(exc)) from None
    with _ground(args) as conn:
        try:
            log = fly(conn, items, timeout_s=args.flight_timeout)
        except ms.MissionError as exc:
            print(f"quadsitl: error: {exc}", file=sys.stderr)
            return 1
        print(format_flight(log, items))
        return 0


def cmd_telemetry(args) -> int:
    """A live view of the ground link: mode, position, attitude, m_hat (a line per second)."""
    import math
    import time

    from gcs_tools.mission import M

    modes = {(4, 3): "HOLD", (4, 2): "TAKEOFF", (4, 4): "MISSION", (4, 5): "RTL", (4, 6): "LAND", (6, 0): "OFFBOARD"}
    last = {}
    end = time.monotonic() + (args.duration or 1e12)
    next_print = time.monotonic()
    with _ground(args) as conn:
        try:
            while time.monotonic() < end:
                m = conn.recv_match(blocking=True, timeout=0.2)
                if m is not None and m.get_srcSystem() == conn.target_system:
                    last[m.get_type() if m.get_type() != "NAMED_VALUE_FLOAT" else m.name] = m
                if time.monotonic() >= next_print:
                    next_print += 1.0
                    hb, p, a, mass = (last.get(k) for k in ("HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE", "MASS_EST"))
                    mode = modes.get(((hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF), "?") if hb else "-"
                    armed = "armed" if hb and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED else "disarmed"
                    pos = f"NED {p.x:+7.2f} {p.y:+7.2f} {p.z:+7.2f} m" if p else "NED -"
                    att = (f"rpy {math.degrees(a.roll):+6.1f} {math.degrees(a.pitch):+6.1f} {math.degrees(a.yaw):+6.1f} deg"
                           if a else "rpy -")
                    ms = f"m_hat {mass.value:.3f} kg" if mass else "m_hat -"
                    print(f"telemetry: {mode:<8} {armed:<8} {pos}  {att}  {ms}", flush=True)
        except KeyboardInterrupt:
            pass
    return 0


def cmd_bench(args) -> int:
    from gcs_tools.bench import bench_inproc, bench_lockstep, format_inproc, format_lockstep

    if args.what == "lockstep":
        r = bench_lockstep(args.duration or 6.0)
        print(format_lockstep(r))
        if args.json:
            Path(args.json).write_text(json.dumps(r, indent=2))
        return 0
    if args.what == "inproc":
        r = bench_inproc(args.scenario or "paper", args.duration, profile=args.profile)
        print(format_inproc(r))
        if args.json:
            Path(args.json).write_text(json.dumps({k: v for k, v in r.items() if k != "profile"}, indent=2))
        return 0
    if args.what == "soak":
        from gcs_tools.bench import format_soak, run_soak

        r = run_soak(args.sim_seconds, inner_rate_hz=args.rate_hz)
        print(format_soak(r))
        if args.json:
            Path(args.json).write_text(json.dumps(r, indent=2))
        return 0 if r["ok"] else 1
    raise ConfigError(f"unknown benchmark {args.what!r}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="quadsitl", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    pp = sub.add_parser("paper", help="reproduce the paper's Section 4 comparison in one process")
    pp.add_argument("--preset", choices=PRESETS, default=None,
                    help="paper (10 kHz, ideal wrench) or practical (1 kHz/250 Hz, motors); picks the shipped scenario of that name")
    pp.add_argument("--scenario", help="a scenario TOML file (default: the preset's shipped scenario)")
    pp.add_argument("--controllers", default="ours,clatc,asmc,pd",
                    help="comma-separated from ours,clatc,asmc,pd (ours runs both mass laws)")
    pp.add_argument("--out", help="write summary.json, CSVs and figures here")
    pp.add_argument("--duration", type=float, help="shorten the run (s)")
    pp.add_argument("--no-plots", action="store_true")
    pp.add_argument("--no-progress", action="store_true")
    pp.set_defaults(func=cmd_paper)

    pd = sub.add_parser("demo", help="the main job: fly the practical scenario and report")
    pd.add_argument("--out", help="output directory (default runs/<timestamp>)")
    pd.add_argument("--speed", type=float, default=0.0, help="0 = as fast as possible (default), 1 = real time")
    pd.add_argument("--compare", action="store_true", help="also the in-process comparison with the baselines")
    pd.add_argument("--no-progress", action="store_true")
    pd.set_defaults(func=cmd_demo)

    ps = sub.add_parser("sim", help="the plant as a process: the lockstep server")
    ps.add_argument("--scenario", required=True, help="scenario TOML file or shipped name")
    ps.add_argument("--fcu", required=True, help="where the fcu listens, udp:HOST:PORT")
    ps.add_argument("--speed", type=float, default=0.0, help="0 = as fast as possible, 1 = real time")
    ps.add_argument("--no-lockstep", action="store_true", help="free-run at --speed, latest command held")
    ps.add_argument("--step-us", type=int, default=0, help="control period (default: the scenario's inner loop)")
    ps.add_argument("--resend-ms", type=float, default=20.0, help="resend the state after this long without a reply")
    ps.add_argument("--fcu-timeout", type=float, default=10.0, help="give up after this long without a reply (s)")
    ps.add_argument("--reset-counter", type=int, help="ODOMETRY reset_counter (default: from the pid)")
    ps.add_argument("--sysid", type=int, default=1)
    ps.add_argument("--log", help="write the state and truth per period to this CSV")
    add_zenoh_arguments(ps, connect_default=(DEFAULT_ENDPOINT,))
    ps.set_defaults(func=cmd_sim)

    pf = sub.add_parser("fcu", help="the flight controller service")
    pf.add_argument("--sim", default="udp:127.0.0.1:0", help="listen for the sim on udp:HOST:PORT (0: any free port)")
    pf.add_argument("--scenario", help="take the [fcu] and [reference] tables of this scenario")
    pf.add_argument("--preset", choices=PRESETS, help="the gains preset (default: the scenario's, else practical)")
    pf.add_argument("--controller", choices=CONTROLLERS)
    pf.add_argument("--clock", choices=["lockstep", "wall"], default="lockstep")
    pf.add_argument("--plant", choices=["quadsitl", "px4"], default="quadsitl",
                    help="px4: fly a simulator written for PX4 SITL (HIL_SENSOR/HIL_STATE_QUATERNION in)")
    pf.add_argument("--vehicle", help="vehicle TOML for --plant px4: [fcu] gains/model, [px4] thrust model")
    pf.add_argument("--reference", choices=["scenario", "ground"], default="scenario",
                    help="scenario: fly the scenario's reference from the start; ground: start disarmed "
                         "and fly what the ground link commands (a scenario with [reference] kind = "
                         "\"ground\" implies it)")
    pf.add_argument("--sim-timeout", type=float, default=1.0, help="report the sim lost after this long (s)")
    pf.add_argument("--sysid", type=int, default=1)
    pf.add_argument("--log", help="write the fcu's per-period log to this CSV at exit")
    pf.add_argument("--gcs-bind", default="udp:127.0.0.1:18570",
                    help="the ground link's own socket (PX4 SITL's 18570 by default; port 0 = any)")
    pf.add_argument("--gcs", action="append", default=None,
                    help="send telemetry here too before it talks (default udp:127.0.0.1:14550 and :14540)")
    pf.add_argument("--no-gcs", action="store_true", help="no ground link")
    pf.add_argument("--home", help="home LAT,LON,ALT (deg, deg, m AMSL) for the global position")
    pf.add_argument("--signing-key", metavar="FILE",
                    help="MAVLink 2 signing on the ground link with this 32-byte key (raw or 64 hex digits): "
                         "unsigned changes are refused, telemetry is signed; the key is never logged")
    pf.add_argument("--signing-trusted", action="store_true",
                    help="accept SETUP_SIGNING (a new key) on the ground link")
    pf.add_argument("--params", metavar="FILE",
                    help="parameter file (QGroundControl .params, or NAME VALUE lines): loaded at start, "
                         "written by MAV_CMD_PREFLIGHT_STORAGE param1=1, re-read by param1=0")
    add_zenoh_arguments(pf, listen_default=(DEFAULT_ENDPOINT,))
    pf.set_defaults(func=cmd_fcu)

    pu = sub.add_parser("up", help="start sim and fcu in lockstep, wired on free ports")
    pu.add_argument("--scenario", default="practical")
    pu.add_argument("--speed", type=float, default=0.0)
    pu.add_argument("--controller", choices=CONTROLLERS)
    pu.add_argument("--out", help="write summary.json and the joined CSV here")
    pu.add_argument("--no-zenoh", action="store_true", help="no monitoring plane")
    pu.set_defaults(func=cmd_up)

    pw = sub.add_parser("watch", help="live view of the adaptation states over Zenoh")
    pw.add_argument("--sysid", type=int, help="only this vehicle (default: any)")
    pw.add_argument("--duration", type=float, help="stop after this many seconds")
    pw.add_argument("--plain", action="store_true", help="a line per second instead of a live table")
    add_zenoh_arguments(pw, connect_default=(DEFAULT_ENDPOINT,))
    pw.set_defaults(func=cmd_watch)

    pr = sub.add_parser("record", help="record the Zenoh samples to JSONL (or CSV per key)")
    pr.add_argument("--out", required=True, help="FILE.jsonl, or FILE.csv for <stem>-<key>.csv files")
    pr.add_argument("--sysid", type=int)
    pr.add_argument("--duration", type=float, help="stop after this many seconds")
    pr.add_argument("--until-gone", action="store_true", help="stop when the fcu's liveliness token goes")
    add_zenoh_arguments(pr, connect_default=(DEFAULT_ENDPOINT,))
    pr.set_defaults(func=cmd_record)

    pp2 = sub.add_parser("plot", help="PNGs from a `quadsitl record` JSONL file")
    pp2.add_argument("file")
    pp2.add_argument("--out", help="output directory (default: next to the file)")
    pp2.set_defaults(func=cmd_plot)

    def ground_args(p):
        p.add_argument("--url", default="udpout:127.0.0.1:18570",
                       help="pymavlink URL of the fcu's ground link (default udpout:127.0.0.1:18570)")
        p.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the vehicle")
        p.add_argument("--tlog", help="record the ground link to this .tlog (mavlogdump.py reads it)")

    pm = sub.add_parser("mission", help="upload, download or clear a mission (.plan or .waypoints)")
    pm.add_argument("action", choices=["upload", "download", "clear"])
    pm.add_argument("file", nargs="?", default="mission.plan")
    ground_args(pm)
    pm.set_defaults(func=cmd_mission)

    pfl = sub.add_parser("fly", help="upload a mission, arm, fly it, wait until landed; a table per waypoint")
    pfl.add_argument("file")
    pfl.add_argument("--flight-timeout", type=float, default=600.0)
    ground_args(pfl)
    pfl.set_defaults(func=cmd_fly)

    pt = sub.add_parser("telemetry", help="a live view of mode, position, attitude and m_hat")
    pt.add_argument("--duration", type=float)
    ground_args(pt)
    pt.set_defaults(func=cmd_telemetry)

    pb = sub.add_parser("bench", help="benchmarks (speed and memory; not tests)")
    pb.add_argument("what", choices=["inproc", "lockstep", "soak"])
    pb.add_argument("--sim-seconds", type=float, default=3600.0,
                    help="soak: sim time to fly in lockstep at full speed with a ground script (s)")
    pb.add_argument("--rate-hz", type=float, help="soak: inner loop rate (default: the demo's, 1 kHz)")
    pb.add_argument("--scenario", help="scenario name or file (default paper)")
    pb.add_argument("--duration", type=float, help="sim seconds to run (default: the scenario's)")
    pb.add_argument("--profile", action="store_true", help="also print a cProfile of the loop")
    pb.add_argument("--json", help="write the figures to this JSON file")
    pb.set_defaults(func=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    from sim.scenario import ScenarioError

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, ConfigError) as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("quadsitl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
