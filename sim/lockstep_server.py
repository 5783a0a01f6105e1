"""The sim's lockstep server (DESIGN 4): sans-I/O core and its UDP shell.

The sim owns the clock. For each step k it sends ODOMETRY(t_k) (in sensor mode, HIL_SENSOR(t_k)
and the position fixes arriving at t_k, contract.codec.encode_measurements) and waits for
HIL_ACTUATOR_CONTROLS with the same time_usec; only then does it advance. A missing reply
is healed by resending the same datagram after ``resend_s`` of wall time; replies for any
other time_usec (duplicates, stale, reordered) are dropped. So a lossy link changes the
wall time, never the trajectory. Pacing (``speed``) is the sim's job only: 0 = as fast as
the link allows, 1 = real time, any factor. With ``lockstep=False`` the sim free-runs at
``speed`` (> 0) and applies whatever command arrived last (for wall-clock fcu studies).

Hostile input never moves the sim: the shell takes datagrams from the fcu's address only
(others are counted in ``stats.foreign``), and the core refuses and counts everything but a
MAVLink 2 HIL_ACTUATOR_CONTROLS from the fcu's system and component with finite motors.
A handler error is counted (``stats.errors``), never raised out of the shell.
"""

from __future__ import annotations

import dataclasses
import gc
import json
import math
import os
import signal
import socket
import sys
import time
from dataclasses import dataclass

from contract.codec import (
    FCU_COMPONENT_ID,
    FLAG_LOCKSTEP,
    SIM_COMPONENT_ID,
    Codec,
    encode_measurements,
    from_peer,
)
from contract.csvlog import RowLog
from contract.iolog import ErrorLog
from contract.urls import parse_udp_url
from sim.simulation import SIM_COLUMNS, Simulation


@dataclass
class ServerStats:
    steps: int = 0
    resends: int = 0
    replies_dropped: int = 0  # duplicates, stale or for another time_usec
    rejected: int = 0  # not a usable reply: other types, MAVLink 1, other sources, non-finite
    foreign: int = 0  # datagrams from another address than the fcu's (dropped unread)
    errors: int = 0  # handler errors caught by the shell
    longest_silence_s: float = 0.0


class LockstepServer:
    """Sans-I/O: ``poll(now)`` gives datagrams to send, ``datagram_received(data, now)``
    takes replies, ``wakeup(now)`` says when to poll next. ``now`` is wall time in s."""

    def __init__(self, sim: Simulation, codec: Codec, *, reset_counter: int, speed: float = 0.0,
                 resend_s: float = 0.02, lost_report_s: float = 1.0, peer_timeout_s: float = 10.0,
                 lockstep: bool = True, log=None, monitor=None, record: bool | RowLog = True) -> None:
        if not lockstep and not speed > 0:
            raise ValueError("a free-running sim (no lockstep) needs --speed > 0")
        self.sim = sim
        self.codec = codec
        self.reset_counter = reset_counter & 0xFF
        self.speed = speed
        self.resend_s = resend_s
        self.lost_report_s = lost_report_s
        self.peer_timeout_s = peer_timeout_s
        self.lockstep = lockstep
        self.log = log or (lambda msg: None)
        self.monitor = monitor  # e.g. the Zenoh truth publisher: monitor.step(sim)
        self.stats = ServerStats()
        self.socket_errors = ErrorLog(self.log, "sim")  # counted, said at a bounded rate
        # a row per step: True keeps them in memory (tests, in process), a RowLog streams them
        # to --log's file (memory stays flat), False keeps none
        self.record = record is True or isinstance(record, RowLog)
        self.rows: list[tuple] | RowLog = record if isinstance(record, RowLog) else []
        self.done = False
        self.failure: str | None = None
        self._t0_wall: float | None = None
        self._pending: bytes | None = None  # ODOMETRY of the current step, awaiting its reply
        self._sent_at = 0.0
        self._last_heard = None
        self._reported_lost = False
        self._latest_cmd = tuple(sim.actuators.motor_thrust_n)  # free-run: hold the start

    @property
    def waiting_for_reply(self) -> bool:
        return self._pending is not None and self.lockstep

    # -- timing ----------------------------------------------------------------------
    def _due(self) -> float:
        """Wall time at which the current step may be sent (pacing)."""
        if self.speed <= 0.0:
            return -math.inf
        return self._t0_wall + self.sim.time_usec * 1e-6 / self.speed

    def wakeup(self, now: float) -> float:
        if self.done:
            return now
        if self._pending is None:
            return max(now, self._due()) if self._t0_wall is not None else now
        return min(self._sent_at + self.resend_s, max(now, self._due()) if not self.lockstep else math.inf)

    # -- sending ---------------------------------------------------------------------
    def poll(self, now: float) -> list[bytes]:
        if self.done:
            return []
        if self._t0_wall is None:
            self._t0_wall = now
            self._last_heard = now
        if self._pending is None:
            if now < self._due():
                return []
            return [self._send_step(now)]
        if not self.lockstep and now >= self._due():
            return self._free_run_step(now)
        if now - self._sent_at >= self.resend_s:
            silence = now - self._last_heard
            self.stats.longest_silence_s = max(self.stats.longest_silence_s, silence)
            if silence >= self.peer_timeout_s:
                self._fail(f"no reply from the fcu for {silence:.1f} s at t = {self.sim.time_usec * 1e-6:.4f} s; giving up")
                return []
            if silence >= self.lost_report_s and not self._reported_lost:
                self._reported_lost = True
                self.log(f"sim: no reply from the fcu for {silence:.1f} s at t = "
                         f"{self.sim.time_usec * 1e-6:.4f} s; resending, waiting up to {self.peer_timeout_s:.0f} s")
            self.stats.resends += 1
            self._sent_at = now
            return [self._pending]
        return []

    def _send_step(self, now: float) -> bytes:
        if self.record:
            self.rows.append(self.sim.row())
        if self.monitor is not None:
            self.monitor.step(self.sim)
        if getattr(self.sim, "sensors", None) is not None:  # the bench's stand-in sim has none
            # sensor mode: HIL_SENSOR (the trigger, this step's time) + arriving fixes
            self._pending = encode_measurements(self.codec, self.sim.measurements(), self.reset_counter,
                                                self.sim.scenario.sensors.origin)
        else:
            self._pending = self.codec.encode_odometry(self.sim.odometry(), self.reset_counter)
        self._sent_at = now
        return self._pending

    def _free_run_step(self, now: float) -> list[bytes]:
        self._advance(self._latest_cmd)
        if self.done:
            return []
        return [self._send_step(now)]

    # -- receiving -------------------------------------------------------------------
    def datagram_received(self, data: bytes, now: float) -> None:
        system_id = self.codec.mav.srcSystem
        for msg in self.codec.decode(data):
            if msg.get_type() != "HIL_ACTUATOR_CONTROLS" or not from_peer(msg, system_id, FCU_COMPONENT_ID):
                self.stats.rejected += 1
                continue
            motors = tuple(msg.controls[0:4])
            if not all(map(math.isfinite, motors)):
                self.stats.rejected += 1
                continue
            self._last_heard = now
            if self._reported_lost:
                self._reported_lost = False
                self.log(f"sim: the fcu answers again at t = {self.sim.time_usec * 1e-6:.4f} s")
            if not self.lockstep:
                self._latest_cmd = motors
                continue
            if self._pending is None or msg.time_usec != self.sim.time_usec or not msg.flags & FLAG_LOCKSTEP:
                self.stats.replies_dropped += 1
                continue
            self._pending = None
            self._gripper(msg.controls[4])
            if self.sim.done:
                self.done = True
                return
            self._advance(motors)

    def _gripper(self, channel: float) -> None:
        """controls[4], the gripper channel: Simulation applies a payload event on each change
        (the fcu is never told the new mass)."""
        change = self.sim.apply_gripper_channel(channel)
        if change is not None:
            action, applied = change
            self.log(f"sim: gripper {action} at t = {self.sim.time_usec * 1e-6:.3f} s"
                     + ("" if applied else " (no payload event for it)"))

    def _advance(self, motors) -> None:
        self.sim.advance(motors)
        self.stats.steps += 1
        self._pending = None
        if self.sim.diverged():
            self._fail(f"the vehicle diverged at t = {self.sim.time_usec * 1e-6:.4f} s")
        elif not self.lockstep and self.sim.done:
            self.done = True

    def _fail(self, why: str) -> None:
        self.failure = why
        self.done = True


_SPIN_S = 2e-3


def _receive_one(sock: socket.socket, server: LockstepServer, peer: tuple[str | None, int]) -> bool:
    """One datagram from the socket to the server, within the socket's timeout; False if
    none came. Only the fcu's address is heard (its port on any host if ``peer`` has no
    host): anything else is counted and dropped."""
    try:
        data, addr = sock.recvfrom(4096)
    except (TimeoutError, BlockingIOError, InterruptedError):
        return False
    except OSError as exc:
        server.socket_errors.note("receive failed", exc)
        return False
    if addr[1] != peer[1] or (peer[0] is not None and addr[0] != peer[0]):
        server.stats.foreign += 1
        if server.stats.foreign in (1, 1000) or server.stats.foreign % 100_000 == 0:
            server.log(f"sim: datagram from udp:{addr[0]}:{addr[1]}, not the fcu: dropped "
                       f"({server.stats.foreign} so far)")
        return True
    try:
        server.datagram_received(data, time.monotonic())
    except Exception as exc:  # noqa: BLE001 - one datagram never stops the sim
        server.stats.errors += 1
        if server.stats.errors <= 10:
            server.log(f"sim: error handling a datagram from the fcu: {exc!r}")
    return True


def _drain(sock: socket.socket, server: LockstepServer, peer: tuple[str | None, int], limit: int = 1000) -> None:
    """Hand everything already in the socket buffer to the server, without waiting."""
    sock.settimeout(0.0)
    for _ in range(limit):
        if not _receive_one(sock, server, peer):
            return


def serve(server: LockstepServer, fcu_addr: tuple[str, int], bind_host: str = "127.0.0.1",
          max_wall_s: float | None = None, bind_port: int = 0, spin: bool = False) -> int:
    """The UDP shell: one socket on (bind_host, bind_port) (port 0: any free one; a known
    port lets the fcu take states from this address only, --sim-peer), blocking waits
    bounded by the server's next wake-up (``spin``: busy-polled instead, for a core of its
    own). OSError if the port cannot be bound."""
    stop = {"signal": None}

    def on_signal(signum, frame):
        stop["signal"] = signum

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gc.freeze()  # everything allocated so far is permanent: keep it out of the collector's scans
    try:
        sock.bind((bind_host, bind_port))
        peer_ip = socket.gethostbyname(fcu_addr[0])  # as recvfrom reports it
        # sent to 0.0.0.0 (this host), the fcu answers from whichever local address: its port
        peer = (None if peer_ip == "0.0.0.0" else peer_ip, fcu_addr[1])
        host, port = sock.getsockname()[:2]
        server.log(f"sim: lockstep socket on udp:{host}:{port}, fcu on udp:{peer_ip}:{peer[1]}")
        t_start = time.monotonic()
        while not server.done and stop["signal"] is None:
            now = time.monotonic()
            if max_wall_s is not None and now - t_start > max_wall_s:
                server._fail(f"wall-time limit of {max_wall_s} s reached")
                break
            for dgram in server.poll(now):
                try:
                    sock.sendto(dgram, fcu_addr)
                except OSError as exc:  # e.g. ECONNREFUSED from a closed port: heal by resend
                    server.socket_errors.note("send failed", exc)
            if server.done:
                break
            wait = server.wakeup(time.monotonic()) - time.monotonic()
            if not server.waiting_for_reply:
                # Pacing. Socket timeouts round up to whole milliseconds, so: in lockstep the
                # last 2 ms before a step's due time are spun (the fcu is idle then: it has
                # answered), which keeps both processes hot; free-running, the sim sleeps
                # (time.sleep is precise to microseconds) so the fcu keeps its core.
                # What arrives meanwhile waits in the socket buffer.
                if wait > 0.0:
                    if server.lockstep and wait < _SPIN_S:
                        end = time.monotonic() + wait
                        while time.monotonic() < end:
                            pass
                    else:
                        time.sleep(min(wait, 0.5))
                _drain(sock, server, peer)
                continue
            if spin:  # no wake-up to pay: poll until the reply is there or the wait is over
                sock.setblocking(False)
                end = time.monotonic() + min(max(wait, 0.0), 0.5)
                while not _receive_one(sock, server, peer) and time.monotonic() < end:
                    pass
                continue
            sock.settimeout(min(max(wait, 0.0), 0.5) or 1e-6)
            _receive_one(sock, server, peer)
    finally:
        sock.close()
        for s, h in old.items():
            signal.signal(s, h)
    return stop["signal"] or 0


def stop_stats(server: LockstepServer, sim_s: float, wall_s: float, sig: int = 0) -> dict:
    """What the stop line says, as numbers: the --stats-json content.

    ``exit`` is "done", "signal" (``signal`` names it) or "failed" (``failure`` says why);
    times in s; ``rejected`` includes what the codec refused."""
    st = server.stats
    return {
        "exit": "signal" if sig else "failed" if server.failure else "done",
        "signal": signal.Signals(sig).name if sig else None,
        "failure": server.failure,
        "steps": st.steps, "t_end_s": sim_s, "wall_s": wall_s,
        "steps_per_s": st.steps / max(wall_s, 1e-9), "realtime_factor": sim_s / max(wall_s, 1e-9),
        "resends": st.resends, "replies_dropped": st.replies_dropped,
        "socket_errors": dict(server.socket_errors.counts),
        "rejected": st.rejected + server.codec.rejected, "foreign": st.foreign,
        "handler_errors": st.errors, "longest_silence_s": st.longest_silence_s,
        "reset_counter": server.reset_counter,
        "zenoh_samples": getattr(server.monitor, "published", None),
        "zenoh_dropped": getattr(server.monitor, "dropped", None),
        "zenoh_put_errors": getattr(server.monitor, "put_errors", None),
    }


def write_stats_json(path: str, stats: dict) -> None:
    """Write the file whole or not at all (a reader never sees half of it)."""
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump(stats, f, indent=2)
    os.replace(tmp, path)


class _Both:
    """Two monitors stepped in turn (the Zenoh truth publisher, the truth ULog)."""

    def __init__(self, first, second) -> None:
        self.first, self.second = first, second

    def step(self, sim) -> None:
        self.first.step(sim)
        self.second.step(sim)


def _monitors(zenoh, truth_log):
    if zenoh is None or truth_log is None:
        return zenoh if truth_log is None else truth_log
    return _Both(zenoh, truth_log)


def run_sim_process(args) -> int:
    """`quadsitl sim`: parse options, serve, log, print the one-line summary."""
    from sim.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    duration_s = getattr(args, "duration", None)
    if duration_s:
        scenario = dataclasses.replace(scenario, duration_s=duration_s)
    step_us = args.step_us
    sim = Simulation(scenario, step_us)
    if duration_s == 0:
        # no end of its own: a vehicle flown from the ground runs until SIGINT/SIGTERM
        sim.n_steps = math.inf
    bind_host, bind_port = parse_udp_url(getattr(args, "bind", None) or "udp:127.0.0.1:0")
    reset_counter = args.reset_counter if args.reset_counter is not None else os.getpid() & 0xFF
    log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    session = monitor = None
    if args.zenoh is not None and args.zenoh.enabled:
        from contract.monitoring import open_session
        from sim.truth import TruthPublisher

        try:
            session = open_session(args.zenoh)
            monitor = TruthPublisher(session, args.zenoh)
        except Exception as exc:  # noqa: BLE001 - monitoring is optional
            if session is not None:
                session.close()
            session = monitor = None
            log(f"sim: ERROR: no zenoh session ({exc}); running without the truth publisher")
    truth_log = None
    if getattr(args, "ulog", None):
        from sim.truth_log import TruthLog

        mb = getattr(args, "ulog_rotate_mb", None)
        truth_log = TruthLog(args.ulog, args.sysid, getattr(args, "ulog_rate_hz", 100.0),
                             rotate_bytes=round(mb * 1e6) if mb else None)
    rotate_mb = getattr(args, "log_rotate_mb", None)
    rows = (RowLog(args.log, SIM_COLUMNS, rotate_bytes=round(rotate_mb * 1e6) if rotate_mb else None)
            if args.log else None)
    try:
        server = LockstepServer(sim, Codec(args.sysid, SIM_COMPONENT_ID), reset_counter=reset_counter,
                                speed=args.speed, resend_s=args.resend_ms * 1e-3,
                                peer_timeout_s=args.fcu_timeout, lockstep=not args.no_lockstep,
                                log=log, monitor=_monitors(monitor, truth_log), record=rows if rows is not None else False)
        fcu_addr = parse_udp_url(args.fcu)
        t0 = time.monotonic()
        try:
            sig = serve(server, fcu_addr, bind_host, bind_port=bind_port, spin=args.spin)
        except OSError as exc:
            log(f"sim: ERROR: cannot bind udp:{bind_host}:{bind_port} ({exc}); choose another --bind")
            return 2
        wall = time.monotonic() - t0
    finally:
        if rows is not None:  # before Zenoh's teardown: nothing that waits on a peer can lose the log
            rows.close()
        if truth_log is not None:
            truth_log.close()
        if monitor is not None:
            monitor.close()
        if session is not None:
            session.close()
    st = server.stats
    sim_s = sim.time_usec * 1e-6
    if sig:
        end = f"stopped by signal {signal.Signals(sig).name}"
    elif server.failure:
        end = f"FAILED: {server.failure}"
    else:
        end = "done"
    if getattr(args, "stats_json", None):
        write_stats_json(args.stats_json, stop_stats(server, sim_s, wall, sig))
    print(f"sim: {end}: {st.steps} steps, {sim_s:.3f} s sim time in {wall:.2f} s wall "
          f"({st.steps / max(wall, 1e-9):.0f} steps/s, x{sim_s / max(wall, 1e-9):.2f} real time), "
          f"{st.resends} resends, {st.replies_dropped} replies dropped, "
          f"{st.rejected + server.codec.rejected} rejected, {st.foreign} from other addresses, "
          f"{st.errors} handler errors, reset_counter {server.reset_counter}"
          + (f", {monitor.published} zenoh samples ({monitor.dropped} dropped, {monitor.put_errors} put errors)"
             if monitor is not None else ""),
          flush=True)
    if server.failure:
        return 3
    return 0
