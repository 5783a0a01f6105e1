"""`quadsitl fcu`: the flight controller's configuration assembled from its options, then
the service (fcu.service) run on it: the quadsitl lockstep plant, or a simulator written
for PX4 SITL (--plant px4)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tomllib
from pathlib import Path

from fcu.config import ConfigError
from gcs_tools.cli_options import zenoh_options
from gcs_tools.kernel_warmup import compile_flight_core


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def fcu_config(args: argparse.Namespace):
    """(FlightConfig, reference, EstimatorConfig or None from [fcu.estimator])."""
    from fcu.config import estimator_config_from_table, flight_config_from_table, preset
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
        estimator = estimator_config_from_table(table)
        reference = reference_from_table(data.get("reference", {}))
    else:
        config, reference, estimator = preset(args.preset or "practical"), PaperTrajectory(), None
    if args.controller:
        config = dataclasses.replace(config, controller=args.controller)
    return config, reference, estimator


def load_params_file(owners: dict, path: str) -> dict:
    """--params FILE at start-up: every valid line applies (restart-only ones too), a bad
    line is reported and skipped, a missing file is created by the first save."""
    from fcu.params import apply_params_text

    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        _log(f"fcu: parameter file {path} does not exist yet: defaults; "
             "MAV_CMD_PREFLIGHT_STORAGE (param1 = 1) writes it")
        return owners
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"--params {path}: {exc}") from None
    owners, applied, errors = apply_params_text(owners, text, path)
    for e in errors:
        _log(f"fcu: WARNING: {e}")
    _log(f"fcu: parameters from {path}: {len(applied)} set ({', '.join(applied) or 'none'}), "
         f"{len(errors)} refused")
    return owners


def apply_instance(args: argparse.Namespace) -> None:
    """PX4 SITL's multi-vehicle convention from --instance N, for every option not given:
    --sysid N+1, --gcs-bind udp:127.0.0.1:18570+N, --gcs to 14550 and 14540+N, and with
    --plant px4 --sim tcp:127.0.0.1:4560+N (contract.urls.InstancePorts)."""
    from contract.urls import QGC_PORT, InstancePorts

    try:
        ports = InstancePorts.for_instance(args.instance)
    except ValueError as exc:
        raise ConfigError(f"--instance: {exc}") from None
    if args.sysid is None:
        args.sysid = ports.sysid
    if not 1 <= args.sysid <= 255:
        raise ConfigError(f"--sysid must be 1..255, got {args.sysid}")
    if args.gcs_bind is None:
        args.gcs_bind = f"udp:127.0.0.1:{ports.gcs_port}"
    if args.gcs is None:
        args.gcs = [f"udp:127.0.0.1:{QGC_PORT}", f"udp:127.0.0.1:{ports.api_port}"]
    if args.sim is None:
        args.sim = f"tcp:127.0.0.1:{ports.px4_sim_port}" if args.plant == "px4" else "udp:127.0.0.1:0"


def _ground_link(args):
    """(gcs_bind, outputs) from --gcs-bind/--gcs, or (None, ()) with --no-gcs."""
    from contract.urls import parse_udp_url

    if args.no_gcs:
        return None, ()
    try:
        bind = parse_udp_url(args.gcs_bind)
        outputs = tuple(parse_udp_url(u) for u in args.gcs)
    except ValueError as exc:
        raise ConfigError(f"--gcs/--gcs-bind: {exc}") from None
    return bind, outputs


def is_loopback(host: str) -> bool:
    """True for an address only this machine reaches (127.0.0.0/8, ::1, localhost)."""
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a name: it may resolve anywhere


def check_exposure(gcs_bind, signed: bool, insecure: bool) -> None:
    """A ground link bound outside loopback takes commands from the network: refused
    without a signing key unless the user says --insecure (PX4 SITL binds every interface
    unsigned; a vehicle left running on a shared network should not)."""
    if gcs_bind is None or signed or insecure or is_loopback(gcs_bind[0]):
        return
    raise ConfigError(f"the ground link on {gcs_bind[0]} takes commands from the network: give "
                      f"--signing-key FILE (MAVLink 2 signing), or --insecure to accept unsigned "
                      f"commands from anyone who reaches it")


def _home(text: str | None):
    if not text:
        return None
    try:
        home = tuple(float(v) for v in text.split(","))
        if len(home) != 3 or not (-90 <= home[0] <= 90 and -180 <= home[1] <= 180):
            raise ValueError
    except ValueError:
        raise ConfigError(f"--home: expected LAT,LON,ALT in degrees and metres, got {text!r}") from None
    return home


def _signing(args):
    if not args.signing_key:
        if args.signing_trusted:
            raise ConfigError("--signing-trusted needs --signing-key")
        return None
    from fcu.links.signing import Signing, SigningError, load_key

    try:
        signing = Signing(load_key(args.signing_key), trusted=args.signing_trusted)
    except SigningError as exc:
        raise ConfigError(str(exc)) from None
    _log(f"fcu: ground link signed ({signing!r}){', SETUP_SIGNING accepted' if signing.trusted else ''}")
    return signing


def cmd_fcu(args: argparse.Namespace) -> int:
    """`quadsitl fcu`: serve the sim (or a PX4 simulator) until SIGINT/SIGTERM."""
    import asyncio

    from contract.urls import parse_udp_url
    from fcu.flight import FlightCore
    from fcu.links.ground import LinkConfig
    from fcu.service import ServiceOptions, run_service

    apply_instance(args)
    if args.plant == "px4":
        return cmd_fcu_px4(args)
    try:
        host, port = parse_udp_url(args.sim)
    except ValueError as exc:
        raise ConfigError(f"--sim: {exc}") from None
    sim_peer = None
    if args.sim_peer:
        try:
            sim_peer = parse_udp_url(args.sim_peer)
        except ValueError as exc:
            raise ConfigError(f"--sim-peer: {exc}") from None
    config, reference, estimator = fcu_config(args)
    commander = None
    if args.reference == "ground" or reference is None:
        from fcu.vehicle import Commander

        commander = Commander(log=_log)
    link_cfg = LinkConfig()
    if args.params:
        owners = {"flight": config, "link": link_cfg}
        if commander is not None:
            owners["commander"] = commander.cfg
        owners = load_params_file(owners, args.params)
        config, link_cfg = owners["flight"], owners["link"]
        if commander is not None:
            commander.cfg = owners["commander"]
    gcs_bind, outputs = _ground_link(args)
    signing = _signing(args)
    check_exposure(gcs_bind, signing is not None, args.insecure)
    if args.insecure and gcs_bind is not None and not is_loopback(gcs_bind[0]) and signing is None:
        _log(f"fcu: WARNING: --insecure: unsigned commands accepted from the network on {gcs_bind[0]}")
    if args.script and (commander is None or gcs_bind is None):
        raise ConfigError("--script needs a vehicle flown from the ground: --reference ground and a ground link")
    opts = ServiceOptions(host, port, sim_timeout_s=args.sim_timeout, log_path=args.log,
                          log_rotate_mb=args.log_rotate_mb, sysid=args.sysid,
                          clock=args.clock, spin=args.spin, zenoh=zenoh_options(args), gcs_bind=gcs_bind,
                          gcs_outputs=outputs, home=_home(args.home), commander=commander,
                          params_path=args.params, link_cfg=link_cfg, signing=signing,
                          stats_json=args.stats_json, script_path=args.script, sim_peer=sim_peer, ulog_path=args.ulog,
                          ulog_rate_hz=args.ulog_rate_hz, ulog_rotate_mb=args.ulog_rotate_mb,
                          autopilot=args.autopilot, estimator=estimator)
    compile_flight_core(config)
    return asyncio.run(run_service(FlightCore(config), reference, opts))


def _row_log(args):
    """--log FILE as a streamed RowLog (--log-rotate-mb), or None."""
    if not args.log:
        return None
    from contract.csvlog import RowLog
    from fcu.flight import FCU_COLUMNS

    mb = args.log_rotate_mb
    return RowLog(args.log, FCU_COLUMNS, rotate_bytes=round(mb * 1e6) if mb else None)


def cmd_fcu_px4(args: argparse.Namespace) -> int:
    """--plant px4 --sim tcp:HOST:PORT|udp:HOST:PORT|udpout:HOST:PORT --vehicle FILE."""
    import asyncio

    from contract.codec import Codec
    from contract.urls import parse_endpoint
    from fcu.autopilot import Autopilot
    from fcu.config import flight_config_from_table
    from fcu.core.trajectory import reference_from_table
    from fcu.flight import FlightCore
    from fcu.links.px4_sim_link import Px4Motors, Px4PlantClient
    from fcu.px4_sim_service import run_px4_service

    try:
        parse_endpoint(args.sim, ("tcp", "udp", "udpin", "udpout"))
    except ValueError as exc:
        raise ConfigError(f"--sim: {exc}") from None
    if not args.vehicle:
        raise ConfigError("--plant px4 needs --vehicle FILE (the vehicle TOML: [fcu], [px4])")
    try:
        data = tomllib.loads(Path(args.vehicle).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"--vehicle {args.vehicle}: {exc}") from None
    table = dict(data.get("fcu", {}))
    if args.preset:
        table["preset"] = args.preset
    config = flight_config_from_table(table)
    if args.controller:
        config = dataclasses.replace(config, controller=args.controller)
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
    compile_flight_core(config)
    rows = _row_log(args)
    client = Px4PlantClient(Autopilot(FlightCore(config), reference=reference), Codec(args.sysid, 1), motors,
                            log=_log, record=rows if rows is not None else False)
    return asyncio.run(run_px4_service(client, args.sim, args.log))
