"""`quadsitl up`: fcus and sims as child processes, wired, like PX4's `make px4_sitl`.

Without a scenario one vehicle stands on the ground (sim/scenarios/ground.toml), real time,
and waits for a ground station until Ctrl-C; a scenario flown from the ground ([reference]
kind = "ground") runs the same way, a scripted one (practical, paper) for its duration_s;
``--duration`` bounds either. Vehicle i follows PX4 SITL's multi-vehicle convention
(contract.urls.InstancePorts): sysid i+1, ground link on udp:127.0.0.1:18570+i, telemetry
to QGroundControl's 14550 and MAVSDK's 14540+i. Every ground port is checked before anything
starts. Each sim binds a port chosen here and its fcu takes states from that address only
(--sim-peer). Ctrl-C is forwarded to every child; all are stopped by PID at the end. With
``--out DIR`` the logs are kept, and for one vehicle on a scripted scenario joined on
time_usec into the same summary.json and CSV as `quadsitl paper`. The launching is
gcs_tools.launch.stack's; Child, cli_argv and zenoh_endpoint are re-exported from there.
"""

from __future__ import annotations

import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from contract.csvlog import read_rows, segment_paths
from contract.urls import QGC_PORT, InstancePorts
from gcs_tools.launch.stack import (
    Child,
    Stack,
    StackError,
    cli_argv,
    fcu_stats,
    free_port,
    port_free,
    zenoh_endpoint,
)

FREE_GROUND = "udp:127.0.0.1:0"  # run_up(ground_bind=...): a free port, never PX4's 18570 a user may hold

__all__ = ["FREE_GROUND", "Child", "PortTaken", "cli_argv", "run_up", "summarise_logs", "zenoh_endpoint"]

DEFAULT_SCENARIO = "ground"


class PortTaken(StackError):
    """A port `up` needs is bound by something else; nothing was started."""


@dataclass
class _Vehicle:
    ports: InstancePorts
    sim_bind_port: int
    name: str
    fcu: Child | None = None
    sim: Child | None = None
    sim_port: int | None = None
    gcs_port: int | None = None
    extra: dict = field(default_factory=dict)
    restarts: int = 0  # how many times up restarted its processes
    done: bool = False  # its sim ran its time
    error: str | None = None  # why up stopped it (restarts used up, a restart that failed)


def is_ground_scenario(scenario_path: str) -> bool:
    """Whether the scenario is flown from the ground link (it runs until stopped)."""
    from sim.scenario import load_scenario

    return load_scenario(scenario_path).reference_table.get("kind") == "ground"


def vehicle_ports(instance: int, vehicles: int) -> list[InstancePorts]:
    """PX4's ports for instances instance..instance+vehicles-1 (ValueError if out of range)."""
    if vehicles < 1:
        raise ValueError(f"--vehicles must be >= 1, got {vehicles}")
    if instance < 0 or instance + vehicles - 1 > 254:
        raise ValueError(f"--instance {instance} --vehicles {vehicles}: instances must lie in 0..254 "
                         "(sysid = instance + 1 <= 255)")
    return [InstancePorts.for_instance(i) for i in range(instance, instance + vehicles)]


def check_ground_ports(ports: list[InstancePorts], host: str = "127.0.0.1") -> None:
    """PortTaken naming every ground-link port that is already bound, and the option that
    moves them; nothing is started before this passes."""
    taken = [p for p in ports if not port_free(p.gcs_port, host=host)]
    if taken:
        names = ", ".join(f"udp:{host}:{p.gcs_port} (ground link of instance {p.instance}, sysid {p.sysid})"
                          for p in taken)
        first = max(p.instance for p in taken) + 1
        raise PortTaken(f"port taken: {names}; nothing started. Stop what holds it, or choose other "
                        f"instances with --instance N (ground port 18570+N), e.g. --instance {first}")


def run_up(scenario_path: str | None = None, *, speed: float | None = None, out: Path | None = None,
           echo: bool = True, extra_fcu: list[str] = (), extra_sim: list[str] = (), pin_cpu: int | None = None,
           max_wall_s: float | None = 3600.0, zenoh: bool = True, zenoh_ep: str | None = None,
           vehicles: int = 1, instance: int = 0, duration_s: float | None = None, gcs: list[str] | None = None,
           autopilot: str | None = None, check_ports: bool = False, ground_bind: str | None = None,
           zenoh_router: str | None = None, ground_host: str | None = None, restarts: int = 3) -> dict:
    """Start, wire, wait, stop.

    Parameters
    ----------
    scenario_path : scenario file or shipped name (None: "ground", a vehicle on the ground).
    speed : x real time, 0 as fast as possible (None: 1 for a ground scenario, else 0).
    duration_s : sim time to run (s); None: the scenario's for a scripted one, no end (until a
        signal or ``max_wall_s``) for one flown from the ground.
    vehicles, instance : bring up instances instance..instance+vehicles-1 (PX4's ports).
    gcs : the fcus' --gcs outputs (None: 14550 and the instance's 14540+N).
    ground_bind : the fcu's ground-link socket instead of PX4's 18570+N, e.g.
        "udp:127.0.0.1:0" for a free port (benches and tests: never a user's port).
    ground_host : bind each fcu's ground link on this address, PX4's port 18570+N (e.g.
        "0.0.0.0", so ground stations on other hosts reach it; default 127.0.0.1).
    zenoh_router : every fcu and sim is a Zenoh client of the router at this endpoint
        (`quadsitl zenoh-router`, on this host or another) instead of the first fcu's session.
    check_ports : raise PortTaken before starting anything if a ground port is bound
        (without it an fcu whose port is taken flies without its ground link, as before).
    max_wall_s : stop after this much wall time (s; None: no limit).
    restarts : how many times a vehicle whose sim or fcu dies is restarted before it is
        stopped with the reason (the other vehicles fly on).

    Returns {"sim_rc", "fcu_rc", "port", "gcs_port", "wall_s", "interrupted", "sim_lines",
    "fcu_lines", "sim_stats", "fcu_stats", "summary"?} of the first vehicle and "vehicles", one
    dict per vehicle with the same keys and "instance", "sysid". The stats are each process's
    stop statistics (--stats-json; the fcu's from its stop line if it wrote none), None if it
    never got that far. With ``zenoh`` the first fcu listens on a Zenoh endpoint (printed,
    as a router when there are several vehicles) that every other process connects to.
    Raises StackError if an fcu does not start, PortTaken (with ``check_ports``).
    """
    scenario_path = scenario_path or DEFAULT_SCENARIO
    ground = is_ground_scenario(scenario_path)
    if speed is None:
        speed = 1.0 if ground else 0.0
    sim_duration = duration_s if duration_s is not None else (0.0 if ground else None)
    own_gcs = not any(a in ("--gcs-bind", "--no-gcs") for a in extra_fcu)
    ports = _checked_ports(instance, vehicles, check_ports and own_gcs, ground_host, ground_bind)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    many = vehicles > 1
    fleet = [_Vehicle(p, free_port(), f"{{}}{p.sysid}" if many else "{}") for p in ports]
    ep = _zenoh_announced(zenoh, zenoh_router, zenoh_ep, fleet, echo)
    for k, v in enumerate(fleet):
        fcu_args, sim_args = _vehicle_argv(v, _zenoh_args(k, many, ep, zenoh_router), autopilot=autopilot,
                                           ground_bind=ground_bind, ground_host=ground_host, gcs=gcs,
                                           sim_duration=sim_duration, out=out)
        v.extra = {"fcu": [*fcu_args, *extra_fcu], "sim": [*sim_args, *extra_sim]}
    launch = _Launch(scenario_path, speed, own_gcs, echo, tuple(gcs or ()), ground_host)
    t0 = time.monotonic()
    # Ctrl-C goes to every child; the sims then stop, and all are stopped by PID
    with Stack(echo=echo, cpu=pin_cpu, interrupt=False) as st:
        try:
            for v in fleet:
                launch.start(st, v)
            if echo:
                _print_up(vehicles, speed, sim_duration)
            _supervise(st, fleet, max_wall_s, restarts, lambda v, both: launch.start(st, v, both), echo)
        finally:
            for v in fleet:  # each sim before its fcu, as the sims end the runs
                v.extra["sim_rc"] = st.stop(v.sim) if v.sim is not None else None
                v.extra["fcu_rc"] = st.stop(v.fcu) if v.fcu is not None else None
            wall = time.monotonic() - t0
            interrupted = st.interrupted is not None
    per = [_vehicle_result(v) for v in fleet]
    result = {**per[0], "wall_s": wall, "interrupted": interrupted, "vehicles": per, "ground": ground,
              "speed": speed, "duration_s": sim_duration}
    if out is not None:
        from gcs_tools.analysis.ulog_convert import join_ulogs

        result["ulogs"] = join_ulogs(out, [v.name.format("") for v in fleet], "up")
    if out is not None and not many and not ground and result["sim_rc"] == 0:
        result["summary"] = summarise_logs(scenario_path, out, extra_fcu)
    return result


def _vehicle_argv(v: _Vehicle, zenoh_args: tuple[list[str], list[str]], *, autopilot: str | None,
                  ground_bind: str | None, ground_host: str | None, gcs: list[str] | None,
                  sim_duration: float | None, out: Path | None) -> tuple[list[str], list[str]]:
    """Vehicle v's fcu and sim options (run_up's parameters of the same names)."""
    zf, zs = zenoh_args
    fcu_args = [*zf, "--instance", str(v.ports.instance), "--sim-peer", f"udp:127.0.0.1:{v.sim_bind_port}"]
    if autopilot is not None:
        fcu_args += ["--autopilot", autopilot]
    if ground_bind is not None:
        fcu_args += ["--gcs-bind", ground_bind]
    elif ground_host is not None:
        fcu_args += ["--gcs-bind", f"udp:{ground_host}:{v.ports.gcs_port}"]
    for url in gcs or ():
        fcu_args += ["--gcs", url]
    sim_args = [*zs, "--sysid", str(v.ports.sysid), "--bind", f"udp:127.0.0.1:{v.sim_bind_port}"]
    if sim_duration is not None:
        sim_args += ["--duration", repr(float(sim_duration))]
    if out is not None:
        name = v.name.format('')
        _clear_segments(out / f"vehicle{name}.ulg")
        fcu_args += ["--log", str(_clear_segments(out / f"fcu{name}_log.csv")),
                     "--ulog", str(_clear_segments(out / f"fcu{name}.ulg"))]
        sim_args += ["--log", str(_clear_segments(out / f"sim{name}_log.csv")),
                     "--ulog", str(_clear_segments(out / f"sim{name}.ulg"))]
    return fcu_args, sim_args


def _checked_ports(instance: int, vehicles: int, check: bool, ground_host: str | None,
                   ground_bind: str | None) -> list[InstancePorts]:
    """The vehicles' ports; StackError for bad options, PortTaken (``check``) for a bound one."""
    try:
        ports = vehicle_ports(instance, vehicles)
    except ValueError as exc:
        raise StackError(str(exc)) from None
    if ground_host is not None and ground_bind is not None:
        raise StackError("ground_host and ground_bind: give one")
    if check:
        check_ground_ports(ports, ground_host or "127.0.0.1")
    return ports


def _print_up(vehicles: int, speed: float, sim_duration: float | None) -> None:
    until = ("Ctrl-C" if sim_duration == 0 else f"{sim_duration:g} s of sim time or Ctrl-C" if sim_duration else
             "the scenario's end or Ctrl-C")
    pace = "as fast as possible" if speed == 0 else f"x{speed:g} real time"
    print(f"up: {vehicles} vehicle{'s' if vehicles > 1 else ''} up, {pace}, until {until}", file=sys.stderr, flush=True)


def _clear_segments(log: Path) -> Path:
    """A new run in the same directory: the last run's segments of ``log`` go with it."""
    for seg in segment_paths(str(log)):
        Path(seg).unlink()
    return log


def _zenoh_announced(zenoh: bool, router: str | None, ep: str | None, fleet: list[_Vehicle],
                     echo: bool) -> str | None:
    """The Zenoh endpoint every process meets on (None without Zenoh), printed with how to watch it."""
    if not zenoh:
        return None
    many = len(fleet) > 1
    if router is not None:
        if echo:
            print(f"up: zenoh clients of the router at {router} (watch it: quadsitl watch --zenoh-mode client "
                  f"--zenoh-connect {router}{'; a table per vehicle' if many else ''})", file=sys.stderr, flush=True)
        return router
    ep = ep or zenoh_endpoint()
    if echo:
        per = f"a table per vehicle; --sysid {fleet[0].ports.sysid} for one" if many else ""
        print(f"up: zenoh on {ep} (watch it: quadsitl watch --zenoh-connect {ep}{'; ' + per if per else ''})",
              file=sys.stderr, flush=True)
    return ep


def _zenoh_args(k: int, many: bool, ep: str | None, router: str | None) -> tuple[list[str], list[str]]:
    """Vehicle k's fcu and sim Zenoh options: off, clients of a router, or the first fcu
    listening (a router when there are several vehicles) and the others connecting to it."""
    if ep is None:
        return ["--no-zenoh"], ["--no-zenoh"]
    if router is not None:
        return (zf := ["--zenoh-mode", "client", "--zenoh-connect", ep]), list(zf)
    if k == 0:
        return (["--zenoh-mode", "router"] if many else []) + ["--zenoh-listen", ep], ["--zenoh-connect", ep]
    own = f"tcp/127.0.0.1:{free_port(kind=socket.SOCK_STREAM)}"
    return ["--zenoh-listen", own, "--zenoh-connect", ep], ["--zenoh-connect", ep]


@dataclass(frozen=True)
class _Launch:
    """How `up` starts a vehicle's processes (the first time and on every restart)."""

    scenario_path: str
    speed: float
    own_gcs: bool
    echo: bool
    gcs: tuple[str, ...]
    ground_host: str | None

    def start(self, st: Stack, v: _Vehicle, fcu_too: bool = True) -> None:
        """Start v's fcu (unless only its sim is restarted) and its sim, with a reset counter
        of its own per start (the fcu sees a new sim instance)."""
        if fcu_too:
            v.fcu, v.sim_port, v.gcs_port = st.start_fcu(self.scenario_path, v.extra["fcu"], stats=True,
                                                         name=v.name.format("fcu"))
            if self.own_gcs and v.gcs_port is None:
                raise StackError(f"{v.fcu.name} has no ground link: " + " | ".join(v.fcu.lines[-4:]))
        reset = ["--reset-counter", str((v.ports.sysid * 16 + v.restarts) & 0xFF)]
        v.sim = st.start_sim(self.scenario_path, v.sim_port, self.speed, [*v.extra["sim"], *reset], stats=True,
                             name=v.name.format("sim"))
        if self.echo:
            outs = (", ".join(self.gcs) if self.gcs else
                    f"udp:127.0.0.1:{QGC_PORT} and udp:127.0.0.1:{v.ports.api_port}")
            host = self.ground_host or "127.0.0.1"
            link = (f"ground link udp:{host}:{v.gcs_port} (mavproxy.py --master "
                    f"udpout:{'127.0.0.1' if host == '0.0.0.0' else host}:{v.gcs_port}), telemetry to {outs}"
                    if v.gcs_port is not None else "no ground link")
            print(f"up: vehicle sysid {v.ports.sysid} (instance {v.ports.instance}): {link}; "
                  f"fcu pid {v.fcu.proc.pid}, sim pid {v.sim.proc.pid} on "
                  f"udp:127.0.0.1:{v.sim_bind_port}", file=sys.stderr, flush=True)


def _vehicle_result(v: _Vehicle) -> dict:
    return {"instance": v.ports.instance, "sysid": v.ports.sysid, "port": v.sim_port, "gcs_port": v.gcs_port,
            "sim_rc": v.extra.get("sim_rc"), "fcu_rc": v.extra.get("fcu_rc"), "restarts": v.restarts,
            "error": v.error,
            "sim_lines": list(v.sim.lines) if v.sim is not None else [],
            "fcu_lines": list(v.fcu.lines) if v.fcu is not None else [],
            "sim_stats": v.sim.stats if v.sim is not None else None,
            "fcu_stats": fcu_stats(v.fcu) if v.fcu is not None else None}


def _supervise(st: Stack, fleet: list[_Vehicle], max_wall_s: float | None, restarts: int, start, echo: bool,
               grace_s: float = 15.0) -> None:
    """Until every vehicle has ended (its sim done) or failed, the wall limit passed, or
    (after a forwarded signal) the children had grace_s (s) to go by themselves.

    A vehicle whose sim dies gets a new sim (its fcu sees the time go back: a restart, a new
    flight from the ground, its log a new segment); one whose fcu dies gets both anew (the
    lockstep pair starts together). Each earlier log is kept as a segment beside the log
    (contract.csvlog.keep_segment). After ``restarts`` restarts the vehicle stops with the
    reason, its processes stopped by PID, and the other vehicles fly on."""
    from contract.csvlog import keep_segment

    t0 = time.monotonic()
    signalled_at = None
    while True:
        now = time.monotonic()
        if st.interrupted is None:
            for v in fleet:
                if st.interrupted is not None:
                    break  # a Ctrl-C while restarting one: nothing more is restarted
                if v.done or v.error is not None:
                    continue
                src, frc = v.sim.proc.poll(), v.fcu.proc.poll()
                if src == 0:
                    v.done = True  # the sim ran its time; the fcu is stopped with the rest
                    continue
                if src is None and frc is None:
                    continue
                what, rc = ("fcu", frc) if frc is not None else ("sim", src)
                how = f"was killed by signal {-rc}" if rc < 0 else f"exited with {rc}"
                name = f"up: sysid {v.ports.sysid}"
                if v.restarts >= restarts:
                    v.error = (f"the {what} {how} after {v.restarts} restart{'s' if v.restarts != 1 else ''} "
                               f"(up --restarts {restarts}): this vehicle is stopped")
                    print(f"{name}: ERROR: {v.error}", file=sys.stderr, flush=True)
                    st.stop(v.sim)
                    st.stop(v.fcu)
                    continue
                v.restarts += 1
                both = what == "fcu"
                print(f"{name}: the {what} {how}; restarting {'the fcu and the sim' if both else 'the sim'} "
                      f"(restart {v.restarts} of {restarts})", file=sys.stderr, flush=True)
                st.stop(v.sim)
                if both:
                    st.stop(v.fcu)
                for side in (("fcu", "sim") if both else ("sim",)):
                    args = v.extra[side]
                    for opt in ("--log", "--ulog"):
                        if opt in args:
                            keep_segment(args[args.index(opt) + 1])
                started = len(st.children)
                try:
                    start(v, both)
                except StackError as exc:
                    v.error = f"the {what} {how}, and its restart failed: {exc}"
                    print(f"{name}: ERROR: {v.error}", file=sys.stderr, flush=True)
                    for child in st.children[started:]:  # what the failed attempt started
                        st.stop(child)
            if all(v.done or v.error is not None for v in fleet):
                return
        sims = [v.sim.proc.poll() for v in fleet]
        fcus = [v.fcu.proc.poll() for v in fleet]
        if st.interrupted is not None:
            # a forwarded Ctrl-C: every child is stopping by itself; let each finish (a sim
            # closing its Zenoh session after the fcu that routed it has gone takes a while)
            # rather than SIGTERM the slower ones as soon as the first has gone
            signalled_at = signalled_at or now
            if all(rc is not None for rc in (*sims, *fcus)) or now - signalled_at > grace_s:
                return
            time.sleep(0.05)
            continue
        if max_wall_s is not None and now - t0 > max_wall_s:
            return
        time.sleep(0.05)


def summarise_logs(scenario_path: str, out: Path, extra_fcu=()) -> dict:
    """Join sim_log.csv and fcu_log.csv on time_usec; write summary.json and <run>.csv."""
    from gcs_tools.analysis.paper import summarise, write_csv
    from gcs_tools.files import write_json
    from gcs_tools.inproc_runner import RunResult, join_columns, run_name, scenario_config
    from sim.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    changes = {}
    if "--controller" in extra_fcu:
        changes["controller"] = extra_fcu[list(extra_fcu).index("--controller") + 1]
    config, _ = scenario_config(scenario, **changes)
    _, sim_rows = read_rows(str(out / "sim_log.csv"))
    _, fcu_rows = read_rows(str(out / "fcu_log.csv"))
    cols = join_columns(sim_rows, fcu_rows)
    res = RunResult(run_name(config), scenario.name, config, cols, len(sim_rows) - 1, 0.0)
    summary = {
        "scenario": scenario.name, "preset": config.preset, "source": scenario.source,
        "mode": "lockstep", "duration_s": scenario.duration_s,
        "fitness_window_s": list(scenario.fitness_window_s),
        "runs": [summarise(res, scenario)],
    }
    write_json(out / "summary.json", summary)
    write_csv(out / f"{res.name}.csv", cols)
    return summary


def cmd_up(args) -> int:
    """`quadsitl up`: run_up on the options, then the exit codes and (with --out) the
    summary tables. 0 when the run ended as it should (Ctrl-C included, for a run with no end
    of its own), 130 if a bounded run was interrupted, 1 if a process failed, 2 for a bad
    option or a taken port (nothing started)."""
    from fcu.config import ConfigError
    from gcs_tools.analysis.paper import format_tables
    from gcs_tools.launch.fcu_main import check_exposure

    if args.speed is not None and args.speed < 0:
        raise ConfigError("--speed must be >= 0")
    if args.restarts < 0:
        raise ConfigError("--restarts must be >= 0")
    if args.duration is not None and not args.duration > 0:
        raise ConfigError("--duration must be > 0 (s of sim time)")
    extra = ["--controller", args.controller] if args.controller else []
    extra_sim = ["--spin"] if args.spin else []
    if args.spin:
        extra.append("--spin")
    if args.script:
        if not Path(args.script).is_file():
            raise ConfigError(f"--script {args.script}: no such file")
        extra += ["--script", str(Path(args.script).resolve())]
    if args.signing_key:
        if not Path(args.signing_key).is_file():
            raise ConfigError(f"--signing-key {args.signing_key}: no such file")
        extra += ["--signing-key", str(Path(args.signing_key).resolve())]
    if args.insecure:
        extra.append("--insecure")
    if args.ground_host is not None:
        check_exposure((args.ground_host, 0), bool(args.signing_key), args.insecure)  # before anything starts
    out = Path(args.out) if args.out else None
    try:
        r = run_up(args.scenario, speed=args.speed, out=out, extra_fcu=extra, extra_sim=extra_sim,
                   zenoh=not args.no_zenoh,
                   vehicles=args.vehicles, instance=args.instance, duration_s=args.duration, gcs=args.gcs,
                   autopilot=args.autopilot, check_ports=True, max_wall_s=None,
                   zenoh_router=args.zenoh_router, ground_host=args.ground_host, restarts=args.restarts)
    except PortTaken as exc:
        print(f"up: error: {exc}", file=sys.stderr)
        return 2
    except StackError as exc:
        print(f"up: FAILED: {exc}", file=sys.stderr)
        return 1
    ok = True
    for v in r["vehicles"]:
        line = f"up: sysid {v['sysid']}: sim exit {v['sim_rc']}, fcu exit {v['fcu_rc']}"
        ss, fs = v["sim_stats"], v["fcu_stats"]
        if ss is not None:
            line += (f"; sim {ss['exit']}: {ss['steps']} steps to t = {ss['t_end_s']:.3f} s "
                     f"({ss['steps_per_s']:.0f} steps/s), {ss['resends']} resends")
        if fs is not None:
            line += f"; fcu {fs['steps']} steps, {fs['duplicates']} duplicates, {fs['stale']} stale"
        if v["restarts"]:
            line += f"; {v['restarts']} restart{'s' if v['restarts'] != 1 else ''}"
        if v["error"]:
            line += f"; stopped: {v['error']}"
        print(line)
        ok = ok and v["sim_rc"] == 0 and v["fcu_rc"] == 0 and v["error"] is None
    print(f"up: {r['wall_s']:.2f} s wall")
    for path in r.get("ulogs", ()):
        print(f"up: wrote {path} (ULog: the flight log with the truth; Flight Review, PlotJuggler, pyulog)")
    if "summary" in r:
        print(format_tables(r["summary"]))
        print(f"\nwrote {out}/summary.json and {r['summary']['runs'][0]['run']}.csv")
    if not ok:
        return 1
    if r["interrupted"] and r["duration_s"] != 0:
        return 130
    return 0
