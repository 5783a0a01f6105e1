"""`quadsitl fcu`: the asyncio flight-controller service.

pymavlink's codec under an ``asyncio.DatagramProtocol`` (no polling). In lockstep the clock
is the sim's ``time_usec``: FlightCore runs its inner and outer loops on it. A watchdog on
wall time reports a silent sim; a restarted sim is detected by the lockstep client. Stops
on SIGINT/SIGTERM, writing its log and a one-line summary.
"""

from __future__ import annotations

import asyncio
import gc
import signal
import socket
import sys
import time
from dataclasses import dataclass

from contract.codec import Codec
from contract.csvlog import RowLog
from contract.iolog import DatagramShell, ErrorLog
from contract.urls import gcs_port_line, sim_port_line
from fcu.autopilot import Autopilot
from fcu.flight import FCU_COLUMNS, FlightCore
from fcu.links.lockstep_client import LockstepClient


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class _SpinTransport:
    """--spin: the sim's socket read by busy-polling (non-blocking recvfrom, then yield to the
    loop with sleep(0) when it is empty) instead of an epoll wake-up per datagram; the other
    tasks (ground link, watchdog, Zenoh) still run between polls. For a core of its own."""

    def __init__(self, host: str, port: int) -> None:
        self.errors = ErrorLog(_log, "fcu: sim link (--spin)")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.closed = False

    def get_extra_info(self, name: str):
        return self.sock.getsockname() if name == "sockname" else None

    def sendto(self, data: bytes, addr) -> None:
        try:
            self.sock.sendto(data, addr)
        except OSError as exc:  # as a datagram transport would: counted, logged, healed by resend
            self.errors.note("send to the sim failed", exc)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.sock.close()

    async def spin(self, proto, stop: asyncio.Event) -> None:
        recv = self.sock.recvfrom
        while not stop.is_set() and not self.closed:
            try:
                data, addr = recv(65535)
            except (BlockingIOError, InterruptedError):
                await asyncio.sleep(0)
                continue
            except OSError as exc:
                self.errors.note("receive from the sim failed", exc)
                await asyncio.sleep(0.01)
                continue
            proto.datagram_received(data, addr)


class SimProtocol(DatagramShell, asyncio.DatagramProtocol):
    """Hands each datagram to the lockstep client and sends its reply to the sender."""

    def __init__(self, client: LockstepClient, sim_addr: tuple[str, int] | None = None) -> None:
        super().__init__(_log, "fcu: sim link")
        self.client = client
        self.sim_addr = sim_addr  # the sim's address when known (--sim-peer): no other is taken
        self.last_rx = time.monotonic()
        self.foreign = 0  # datagrams from another address while the sim is there
        self.peer = None  # the sim's address, learned from its first datagram

    def handle(self, data: bytes, addr) -> list:
        # One sim at a time: the first address that talks is the sim's, another one is taken
        # only after the link is lost (a restarted sim on a new port). Until then datagrams
        # from elsewhere are counted and dropped unread: they can neither step the core nor
        # keep the watchdog from seeing a silent sim.
        # An address becomes the sim's only with a usable ODOMETRY (garbage from elsewhere
        # cannot take the link), and only usable traffic feeds the watchdog.
        if (self.sim_addr is not None and addr[:2] != self.sim_addr) or (
                self.peer is not None and addr != self.peer and not self.client.link_lost):
            self.foreign += 1
            return []
        c = self.client
        before = (c.stats.steps, c.stats.duplicates, c.stats.stale, c.last_time_usec)
        replies = c.datagram_received(data, time.monotonic())
        if (c.stats.steps, c.stats.duplicates, c.stats.stale, c.last_time_usec) != before:
            if addr != self.peer:
                _log(f"fcu: flying the sim at udp:{addr[0]}:{addr[1]}"
                     + ("" if self.sim_addr is not None else " (the first address with a usable ODOMETRY; "
                        "--sim-peer fixes it)"))
            self.peer = addr
            self.last_rx = time.monotonic()
        return [(reply, addr) for reply in replies]


@dataclass
class ServiceOptions:
    host: str
    port: int
    sim_timeout_s: float = 1.0
    log_path: str | None = None  # the per-period CSV, streamed as it flies (contract.csvlog.RowLog)
    log_rotate_mb: float | None = None  # a new log segment past this size (None: never)
    sysid: int = 1
    clock: str = "lockstep"  # or "wall": loops on wall-clock deadlines, sim free-running
    spin: bool = False  # busy-poll the sim's socket instead of waiting in epoll (a core of its own)
    zenoh: object = None  # ZenohOptions, or None for no monitoring plane
    gcs_bind: tuple[str, int] | None = None  # the ground link's socket; None: no ground link
    gcs_outputs: tuple = ()  # where telemetry goes before anyone talks (14550, 14540)
    home: tuple[float, float, float] | None = None
    commander: object = None  # fcu.vehicle.Commander when flown from the ground
    params_path: str | None = None  # the parameter file MAV_CMD_PREFLIGHT_STORAGE reads and writes
    link_cfg: object = None  # fcu.links.ground.LinkConfig (None: defaults)
    signing: object = None  # fcu.links.signing.Signing for the ground link, or None
    stats_json: str | None = None  # where the stop statistics go as JSON (None: only the stop line)
    script_path: str | None = None  # a scripted ground station on sim time (fcu.script), or None
    sim_peer: tuple[str, int] | None = None  # the sim's own address, if known: ODOMETRY from no other
    autopilot: str = "px4"  # the ground link's dialect: "px4", "generic" or "ardupilot"
    estimator: object = None  # fcu.estimator.EstimatorConfig ([fcu.estimator]); None: its defaults
    ulog_path: str | None = None  # the flight log as ULog, streamed as it flies (fcu.logger); None: none
    ulog_rate_hz: float = 100.0  # its per-period topics' rate of sim time (0: every period)
    ulog_rotate_mb: float | None = None  # a new ULog segment past this size (None: never)


class GroundProtocol(DatagramShell, asyncio.DatagramProtocol):
    """The ground link's socket: datagrams to the sans-I/O GroundLink, its replies back (a GCS
    output nobody listens on yet refuses, ECONNREFUSED or ICMP unreachable: the telemetry is
    not owed, but it is counted and said, at a bounded rate)."""

    def __init__(self, link) -> None:
        super().__init__(_log, "fcu: ground link")
        self.link = link

    def handle(self, data: bytes, addr):
        return self.link.datagram_received(data, addr, self.link.now_us, time.monotonic())


class _Hooks:
    """Everything that runs after each control step on sim time (Zenoh, ground link)."""

    def __init__(self, hooks) -> None:
        self.hooks = [h for h in hooks if h is not None]

    def step(self, autopilot, time_usec: int) -> None:
        for h in self.hooks:
            h.step(autopilot, time_usec)

    def reset(self) -> None:
        for h in self.hooks:
            if hasattr(h, "reset"):
                h.reset()


class _ScriptRestart:
    """A hook that starts the script again when the sim restarts (time goes back)."""

    def __init__(self, script) -> None:
        self.script = script

    def step(self, autopilot, time_usec: int) -> None:
        pass

    def reset(self) -> None:
        self.script.reset()


class _GroundTelemetry:
    def __init__(self, link, proto: GroundProtocol) -> None:
        self.link, self.proto = link, proto

    def step(self, autopilot, time_usec: int) -> None:
        self.proto.send(self.link.poll(time_usec))


def _flight_logger(opts: ServiceOptions, core: FlightCore, ground, stats):
    """The ULog flight log (fcu.logger), told of the ground link's STATUSTEXTs and parameter
    changes; without a ground link its parameters are the flight configuration's."""
    from fcu.logger import FlightLogger
    from fcu.params import PARAMS, value_of

    params = (ground.params.values() if ground is not None
              else {s.id: value_of(core.config, s) for s in PARAMS if s.owner == "flight"})
    flight_log = FlightLogger(opts.ulog_path, core.config, params, sysid=opts.sysid, dialect=opts.autopilot,
                              home=opts.home, stats=stats, rate_hz=opts.ulog_rate_hz,
                              rotate_bytes=round(opts.ulog_rotate_mb * 1e6) if opts.ulog_rotate_mb else None)
    if ground is not None:
        ground.text_listeners.append(flight_log.statustext)
        ground.params.listeners.append(flight_log.param_changed)
    _log(f"fcu: flight log {opts.ulog_path} (ULog)")
    return flight_log


def _announce(host: str, port: int) -> None:
    print(sim_port_line(host, port), flush=True)


async def run_service(core: FlightCore, reference, opts: ServiceOptions, announce=_announce) -> int:
    """Serve until SIGINT/SIGTERM. ``announce(host, port)`` is told the bound address (the
    default prints the line `quadsitl up` waits for). The Zenoh session, if any, is always
    closed on the way out."""
    steps = None
    if opts.script_path is not None:
        from fcu.script import ScriptError, load_script

        try:
            steps = load_script(opts.script_path)
        except ScriptError as exc:
            _log(f"fcu: ERROR: --script {exc}")
            return 2
    session = monitor = None
    if opts.zenoh is not None and opts.zenoh.enabled:
        from contract.monitoring import open_session
        from fcu.links.zenoh_link import FcuMonitor

        ep = "; ".join(part for part in (
            "listening on " + ", ".join(opts.zenoh.listen) if opts.zenoh.listen else "",
            "connecting to " + ", ".join(opts.zenoh.connect) if opts.zenoh.connect else "") if part) or "no endpoint"
        try:
            session = open_session(opts.zenoh)
            # lockstep: JSON and put() on a publisher thread, off the step's critical path;
            # --clock wall: right after the step (a thread would wake across the next deadline)
            monitor = FcuMonitor(session, opts.zenoh, core.config, threaded=opts.clock != "wall")
            _log(f"fcu: zenoh {opts.zenoh.mode} session ({ep}), publishing quadsitl/{opts.zenoh.sysid}/fcu/* "
                 f"at {opts.zenoh.rate_hz:g} Hz of sim time")
        except Exception as exc:  # noqa: BLE001 - monitoring is optional; flying is not
            if session is not None:
                session.close()
            session = monitor = None
            _log(f"fcu: ERROR: no zenoh session ({ep}): {exc}; flying without the monitoring plane "
                 "(choose another --zenoh-listen, or --no-zenoh)")
    try:
        return await _serve(core, reference, opts, announce, monitor, steps)
    finally:
        if monitor is not None:
            monitor.close()
        if session is not None:
            session.close()


async def _serve(core: FlightCore, reference, opts: ServiceOptions, announce, monitor, steps=None) -> int:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(s, stop.set)
    ground, gproto, gtransport = await _open_ground(loop, core, opts)
    transport = rows = flight_log = None
    try:  # every socket bound (and the log opened) so far is closed if the start-up fails past here
        hooks = _Hooks([monitor, _GroundTelemetry(ground, gproto) if ground is not None else None])
        pre_step = _script_hook(steps, ground, opts, hooks)
        from fcu.estimator import Estimator

        # sensor mode is learned from the wire (a HIL_SENSOR arrives); the estimator waits until then
        autopilot = Autopilot(core, None if opts.commander is not None else reference, opts.commander,
                              estimator=Estimator(opts.estimator))
        rows = (RowLog(opts.log_path, FCU_COLUMNS,
                       rotate_bytes=round(opts.log_rotate_mb * 1e6) if opts.log_rotate_mb else None)
                if opts.log_path else None)
        client = LockstepClient(autopilot, Codec(opts.sysid, 1), log=_log, record=rows if rows is not None else False,
                                step_on_receive=opts.clock == "lockstep", monitor=hooks, pre_step=pre_step,
                                home=opts.home)
        if opts.ulog_path:
            flight_log = _flight_logger(opts, core, ground, lambda: client.stats)
            hooks.hooks.append(flight_log)
        if opts.spin:
            proto = SimProtocol(client, opts.sim_peer)
            transport = _SpinTransport(opts.host, opts.port)
            proto.connection_made(transport)
        else:
            transport, proto = await loop.create_datagram_endpoint(
                lambda: SimProtocol(client, opts.sim_peer), local_addr=(opts.host, opts.port))
        host, port = transport.get_extra_info("sockname")[:2]
        gc.freeze()  # the start-up heap is permanent: keep it out of the collector's scans
        announce(host, port)
        t0 = time.monotonic()
        if ground is not None:
            ground.sim_rejected = lambda: client.stats.rejected + client.codec.rejected + proto.foreign
        if monitor is not None:
            monitor.health = lambda: _health(client, proto, ground, opts.commander)
            monitor.estimator = lambda: client.autopilot.estimator_status()
    except BaseException:
        for closing in (transport, gtransport, rows, flight_log):
            if closing is not None:
                closing.close()
        raise
    jitter = PeriodErrors()
    try:
        # Supervision: a task that dies takes the group down with its traceback, and the
        # process exits non-zero (asyncio.run re-raises), never silently.
        async with asyncio.TaskGroup() as tg:
            tg.create_task(_watch_sim(client, proto, opts.sim_timeout_s, stop, ground, gproto))
            if opts.clock == "wall":
                tg.create_task(_wall_clock_loop(autopilot, client, proto, jitter, stop, hooks))
            tg.create_task(_until(stop))
            if opts.spin:
                tg.create_task(transport.spin(proto, stop))
    except* _Stopped:
        pass
    finally:
        transport.close()
        if gtransport is not None:
            gtransport.close()
        if jitter.count:
            print(jitter.report(core.config.inner_period_us), flush=True)
        if rows is not None:
            rows.close()
        if flight_log is not None:
            flight_log.close()
        wall = time.monotonic() - t0
        last = (client.last_time_usec or 0) * 1e-6
        if monitor is not None:
            monitor.stop()  # drain the Zenoh publisher thread (bounded) before counting
        if opts.stats_json:
            _write_stats(opts.stats_json, client, proto, ground, gproto, monitor, wall, last)
        _log_stopped(client, proto, ground, gproto, monitor, wall, last)
    return 0


async def _open_ground(loop, core: FlightCore, opts: ServiceOptions):
    """The ground link (VehicleLink with a Commander, else GroundLink) on opts.gcs_bind:
    (link, protocol, transport), or three Nones without one or when its port cannot be bound
    (logged: the vehicle flies without it)."""
    if opts.gcs_bind is None:
        return None, None, None
    from fcu.links.ground import DEFAULT_HOME, GroundLink, VehicleLink

    kw = {"system_id": opts.sysid, "outputs": opts.gcs_outputs, "home": opts.home or DEFAULT_HOME,
          "log": _log, "params_path": opts.params_path, "signing": opts.signing, "autopilot": opts.autopilot}
    if opts.link_cfg is not None:
        kw["link_cfg"] = opts.link_cfg
    ground = (VehicleLink(core, Codec(opts.sysid, 1), commander=opts.commander, **kw)
              if opts.commander is not None else GroundLink(core, Codec(opts.sysid, 1), **kw))
    try:
        gtransport, gproto = await loop.create_datagram_endpoint(lambda: GroundProtocol(ground),
                                                                 local_addr=opts.gcs_bind)
    except OSError as exc:
        _log(f"fcu: ERROR: no ground link on udp:{opts.gcs_bind[0]}:{opts.gcs_bind[1]} ({exc}); "
             "flying without it (choose another --gcs-bind, or --no-gcs)")
        return None, None, None
    gh, gp = gtransport.get_extra_info("sockname")[:2]
    outs = ", ".join(f"udp:{h}:{p}" for h, p in opts.gcs_outputs) or "none"
    _log(f"{gcs_port_line(gh, gp)}, telemetry to {outs} and to every peer")
    return ground, gproto, gtransport


def _script_hook(steps, ground, opts: ServiceOptions, hooks: _Hooks):
    """--script: the scripted ground station's hook before each step (None without a script);
    a restarted sim starts the script over."""
    if steps is None:
        return None
    from fcu.script import ScriptedGround

    if ground is None or opts.commander is None:
        raise ValueError("--script needs a vehicle flown from the ground (a ground link and --reference ground)")
    script = ScriptedGround(steps, system_id=opts.sysid, log=_log)
    _log(f"fcu: script {opts.script_path}: {len(script.steps)} steps on sim time")

    def pre_step(t_us: int) -> None:  # on sim time only: wall_s None keeps it deterministic
        script.before_step(ground, t_us, None)

    hooks.hooks.append(_ScriptRestart(script))
    return pre_step


def _log_stopped(client, proto, ground, gproto, monitor, wall: float, last: float) -> None:
    """The stop line on stdout (tests and `up` read it: gcs_tools.launch.stack.fcu_stats)."""
    st = client.stats
    print(f"fcu: stopped: {st.steps} steps to t = {last:.4f} s in {wall:.2f} s wall, "
          f"{st.duplicates} duplicates answered from cache, {st.stale} stale dropped, "
          f"{st.rejected + client.codec.rejected} rejected, {proto.foreign} from other addresses, "
          f"{st.restarts} sim restarts, {proto.errors} handler errors"
          + (f", {monitor.published} zenoh samples ({monitor.dropped} dropped, {monitor.put_errors} put errors)"
             if monitor is not None else "")
          + (f", ground link: {ground.stats.received} received ("
             + ", ".join(f"{k} {n}" for k, n in sorted(ground.stats.by_type.items(), key=lambda kv: -kv[1]))
             + f"), {ground.stats.commands} commands, "
             f"{ground.stats.rejected + ground.codec.rejected} rejected, {gproto.errors} handler errors"
             if ground is not None else ""),
          flush=True)


class _Stopped(Exception):
    """SIGINT or SIGTERM: the orderly end of the task group."""


async def _until(stop: asyncio.Event) -> None:
    await stop.wait()
    raise _Stopped


def _write_stats(path: str, client, proto, ground, gproto, monitor, wall_s: float, t_end_s: float) -> None:
    """The stop statistics as JSON (--stats-json), for launchers and benches: no regexes."""
    import json

    st = client.stats
    out = {"steps": st.steps, "duplicates": st.duplicates, "stale": st.stale,
           "rejected": st.rejected + client.codec.rejected, "foreign": proto.foreign, "restarts": st.restarts,
           "handler_errors": proto.errors, "socket_errors": dict(proto.socket_errors.counts),
           "t_end_s": t_end_s, "wall_s": wall_s,
           "zenoh_samples": monitor.published if monitor is not None else None,
           "zenoh_dropped": monitor.dropped if monitor is not None else None,
           "zenoh_put_errors": monitor.put_errors if monitor is not None else None, "ground": None}
    if ground is not None:
        g = ground.stats
        out["ground"] = {"received": g.received, "commands": g.commands,
                         "rejected": g.rejected + ground.codec.rejected, "handler_errors": gproto.errors,
                         "socket_errors": dict(gproto.socket_errors.counts),
                         "by_type": dict(g.by_type)}
    try:
        with open(path, "w") as fh:
            json.dump(out, fh, indent=1)
    except OSError as exc:
        _log(f"fcu: ERROR: cannot write --stats-json {path}: {exc}")


def _health(client, proto, ground, commander) -> dict:
    """The fcu's counters and states for Zenoh (fcu/health)."""
    st = client.autopilot.status()
    out = {"thrust_margin": st.thrust_margin, "cannot_carry": st.cannot_carry, "saturated": st.saturated,
           "sim_rejected_packets": client.stats.rejected + client.codec.rejected,
           "sim_foreign_packets": proto.foreign,
           "sim_duplicates": client.stats.duplicates, "sim_stale": client.stats.stale,
           "sim_restarts": client.stats.restarts, "sim_lost": bool(client.link_lost)}
    est = client.autopilot.estimator_status()
    if est is not None:  # sensor mode
        out.update({"estimator_initialised": est.initialised, "estimator_healthy": est.healthy,
                    "estimator_fixes_fused": est.fixes_fused, "estimator_fixes_rejected": est.fixes_rejected,
                    "estimator_time_since_fix_s": est.time_since_fix_s if est.time_since_fix_s < 1e300 else None})
    if ground is not None:
        out.update({"ground_received_packets": ground.stats.received,
                    "ground_rejected_packets": ground.stats.rejected + ground.codec.rejected,
                    "ground_commands": ground.stats.commands})
        if ground.signing is not None:
            s = ground.signing
            out.update({"signing_refused_unsigned": s.refused_unsigned, "signing_refused_bad": s.refused_bad,
                        "signing_refused_replay": s.refused_replay})
    if commander is not None:
        out.update({"mode": commander.mode, "armed": commander.armed, "failsafe": commander.failsafe or ""})
    return out


async def _watch_sim(client: LockstepClient, proto: SimProtocol, timeout_s: float,
                     stop: asyncio.Event, ground=None, gproto=None) -> None:
    """Report a silent sim once per loss (wall clock: there is no sim time without a sim).
    While it is lost the ground link says so (STATUSTEXT, heartbeat MAV_STATE_CRITICAL,
    sensors unhealthy) once a second, and again when it is back."""
    last_beat = 0.0
    while not stop.is_set():
        await asyncio.sleep(min(timeout_s / 4, 0.25))
        now = time.monotonic()
        silent = now - proto.last_rx
        if client.reset_counter is not None and not client.link_lost and silent > timeout_s:
            client.link_lost = True
            t = (client.last_time_usec or 0) * 1e-6
            _log(f"fcu: sim link lost: no ODOMETRY for {silent:.1f} s after t = {t:.4f} s; "
                 "no command is sent until it steps again (lockstep: the fcu answers each ODOMETRY)")
        if ground is None:
            continue
        if client.link_lost and not ground.sim_lost:
            ground.set_sim_lost(True)
        elif ground.sim_lost and not client.link_lost:
            ground.set_sim_lost(False)
            _log("fcu: sim link back")
        if ground.sim_lost and now - last_beat >= 1.0:
            last_beat = now
            gproto.send(ground.poll_lost(ground.now_us))


_FINE_S = 1.5e-3


async def _wall_clock_loop(autopilot: Autopilot, client: LockstepClient, proto: SimProtocol,
                           errors_s: PeriodErrors, stop: asyncio.Event, monitor=None) -> None:
    """--clock wall: the control period on wall-clock deadlines (next += period, never a
    plain sleep), the latest state from the free-running sim, the vehicle tick, the command
    sent at once (and logged, with --log). Records each period's start error against its
    deadline."""
    period_s = autopilot.config.inner_period_us * 1e-6
    t0 = None
    k = 0
    while not stop.is_set():
        if client.latest_state is None or proto.peer is None:
            await asyncio.sleep(period_s)
            continue
        if t0 is None:
            t0 = time.monotonic()
        deadline = t0 + k * period_s
        # epoll times out in whole milliseconds and a sleeping process takes hundreds of
        # microseconds to wake here, so: sleep the loop to 1.5 ms before the deadline, then
        # spin, yielding to the loop each turn so datagrams keep coming in.
        delay = deadline - time.monotonic()
        if delay > _FINE_S:
            await asyncio.sleep(delay - _FINE_S)
        while time.monotonic() < deadline:
            await asyncio.sleep(0)
        now = time.monotonic()
        if k > 0:
            errors_s.add(now - deadline)
        now_us = round((now - t0) * 1e6)
        if client.link_lost:  # no fresh state: no control step (no windup), motors at zero
            proto.transport.sendto(client.codec.encode_actuators(now_us, (0.0,) * 4, flags=0), proto.peer)
            k += 1
            continue
        cmd = autopilot.step(client.latest_state, now_us, now)
        proto.transport.sendto(client.codec.encode_actuators(now_us, cmd.motor_thrust_n, cmd.gripper, flags=0),
                               proto.peer)
        client.stats.steps += 1
        if client.record:
            client.rows.append(autopilot.row())
        if monitor is not None:
            monitor.step(autopilot, now_us)
        k += 1
        if now - deadline > 10 * period_s:  # fell far behind (suspended): skip, do not burst
            k = int((now - t0) / period_s) + 1


class PeriodErrors:
    """The wall-clock loop's period-start errors as a histogram of 1 us bins up to 100 ms
    (one more for beyond), with their count, mean and max: flat memory however long it runs
    (the list it replaces grew by 8 bytes a period, 29 MB an hour at 1 kHz, up to 10^7)."""

    BINS = 100_000

    def __init__(self) -> None:
        import numpy as np

        self.hist = np.zeros(self.BINS + 1, dtype=np.int64)
        self.count, self.total_us, self.max_us = 0, 0.0, 0.0

    def add(self, err_s: float) -> None:
        us = abs(err_s) * 1e6
        self.hist[min(int(us), self.BINS)] += 1
        self.count += 1
        self.total_us += us
        self.max_us = max(self.max_us, us)

    def quantile_us(self, q: float) -> float:
        """The q quantile to the bin (1 us): the lower edge of the bin that holds it."""
        import numpy as np

        return float(np.searchsorted(np.cumsum(self.hist), min(self.count, int(q * self.count) + 1)))

    def report(self, period_us: int) -> str:
        return (f"fcu: wall clock: {self.count} periods of {period_us} us, start error p50 "
                f"{self.quantile_us(0.5):.0f} us, p99 {self.quantile_us(0.99):.0f} us, max {self.max_us:.0f} us, "
                f"mean {self.total_us / self.count:.0f} us")
