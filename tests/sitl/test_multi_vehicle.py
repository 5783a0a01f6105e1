"""Three vehicles flown at once by three scripts (issue 11, item 6): `quadsitl up --vehicles 3`
on PX4's fixed ports, then three pymavlink scripts at the same time, each on its own vehicle's
ground port 18570+N (sysid N+1): arm, take off, fly to a target of its own (DO_REPOSITION),
land and wait for the auto-disarm. One listener on QGroundControl's 14550 hears all three.
Real processes on 127.0.0.1, every wait bounded, everything stopped by PID."""

from __future__ import annotations

import math
import re
import signal
import threading
import time
from dataclasses import dataclass, field

import pytest

pytest.importorskip("pymavlink")
from pymavlink import mavutil  # noqa: E402

from contract.urls import API_PORT_BASE, GCS_PORT_BASE, QGC_PORT  # noqa: E402
from gcs_tools.launch.stack import cli_argv, port_free  # noqa: E402

M = mavutil.mavlink
VEHICLES = 3
SPEED = 2.0  # x real time
VEHICLE_LINE = re.compile(r"up: vehicle sysid (\d+) \(instance (\d+)\): ground link udp:127\.0\.0\.1:(\d+)")
UP_LINE = re.compile(r"up: \d+ vehicles? up")
# each vehicle's own target, metres NED from home, 3 m above it
TARGETS_NE_M = {1: (4.0, 0.0), 2: (0.0, 4.0), 3: (-3.0, -3.0)}
TARGET_ALT_M = 3.0
REACHED_M = 0.15  # 3-D distance from the target that counts as reached, at rest
AT_REST_MPS = 0.05
SETTLE_S = 1.0  # sim s at rest on the target before LAND (its setpoint has ended by then)
FLIGHT_WALL_S = 75.0  # per script, from its first heartbeat to disarmed


@dataclass
class Flight:
    """What one script saw of its vehicle, on its vehicle's ground port."""

    sysid: int
    port: int
    sources: set = field(default_factory=set)  # srcSystem of everything heard on the port
    steps: list = field(default_factory=list)  # (wall s since start, what happened)
    acks: dict = field(default_factory=dict)  # command name -> MAV_RESULT
    mass: list = field(default_factory=list)  # MASS_EST values (kg)
    pos: tuple | None = None  # last LOCAL_POSITION_NED (x, y, z) of its own sysid
    speed_mps: float = math.inf  # and its speed
    rest_since: float | None = None  # vehicle time (s, time_boot_ms) since it is at rest on its target
    vehicle_s: float = 0.0  # the vehicle's time (s) of its last LOCAL_POSITION_NED
    land_from: tuple | None = None  # where it was when LAND was sent (NED, m)
    land_swing_m: float = 0.0  # farthest it went horizontally from there while landing
    closest_m: float = math.inf  # closest approach to the target
    armed: bool | None = None
    was_armed: bool = False
    landed_state: int | None = None
    flightmode: str | None = None
    home: tuple | None = None  # (lat degE7, lon degE7) of GLOBAL_POSITION_INT on the ground
    error: str | None = None
    t0: float = field(default_factory=time.monotonic)
    airborne: tuple | None = None  # (monotonic s at 2.5 m, monotonic s landed)

    def step(self, what: str) -> None:
        self.steps.append((round(time.monotonic() - self.t0, 2), what))


class Script:
    """One ground station: its own mavutil connection, a GCS heartbeat a second."""

    def __init__(self, flight: Flight):
        self.f = flight
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{flight.port}", source_system=255,
                                               source_component=190, dialect="common")
        self.next_beat = 0.0
        self.target_ned = None

    def pump(self, until, timeout_s: float, what: str) -> None:
        """Read and record until ``until()`` holds; AssertionError after timeout_s (s) of wall."""
        deadline = time.monotonic() + timeout_s
        while not until():
            now = time.monotonic()
            if now > deadline:
                raise AssertionError(f"sysid {self.f.sysid}: {what} not within {timeout_s:g} s "
                                     f"(pos {self.f.pos}, armed {self.f.armed}, mode {self.f.flightmode}, "
                                     f"landed {self.f.landed_state})")
            if now >= self.next_beat:
                self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self.next_beat = now + 1.0
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            if msg is not None:
                self._record(msg)

    def _record(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        f = self.f
        f.sources.add(msg.get_srcSystem())
        if msg.get_srcSystem() != f.sysid:
            return
        if kind == "HEARTBEAT" and msg.type != M.MAV_TYPE_GCS:
            f.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            f.was_armed = f.was_armed or f.armed
            f.flightmode = self.conn.flightmode
        elif kind == "LOCAL_POSITION_NED":
            f.pos = (msg.x, msg.y, msg.z)
            f.vehicle_s = msg.time_boot_ms * 1e-3  # sim time: the sim may run at any speed
            f.speed_mps = math.hypot(msg.vx, msg.vy, msg.vz)
            if f.land_from is not None:
                f.land_swing_m = max(f.land_swing_m, math.dist(f.pos[:2], f.land_from[:2]))
            if self.target_ned is not None:
                off = math.dist(f.pos, self.target_ned)
                f.closest_m = min(f.closest_m, off)
                if off < REACHED_M and f.speed_mps < AT_REST_MPS:
                    f.rest_since = f.rest_since if f.rest_since is not None else f.vehicle_s
                else:
                    f.rest_since = None
        elif kind == "EXTENDED_SYS_STATE":
            f.landed_state = msg.landed_state
        elif kind == "NAMED_VALUE_FLOAT" and msg.name == "MASS_EST":
            f.mass.append(msg.value)
        elif kind == "GLOBAL_POSITION_INT" and f.home is None and not f.was_armed:
            f.home = (msg.lat, msg.lon)
        elif kind == "COMMAND_ACK":
            self._ack = msg

    def command(self, name: str, cmd: int, *params: float, frame: int | None = None) -> int:
        """COMMAND_LONG (or COMMAND_INT with ``frame``), retransmitted up to 3 times."""
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(3):
            self._ack = None
            if frame is None:
                self.conn.mav.command_long_send(self.f.sysid, 1, cmd, confirmation, *p)
            else:
                self.conn.mav.command_int_send(self.f.sysid, 1, frame, cmd, 0, 0, *p[:4], int(p[4]), int(p[5]),
                                               p[6])
            try:
                self.pump(lambda: self._ack is not None and self._ack.command == cmd, 3.0, f"{name} ACK")
            except AssertionError:
                continue
            self.f.acks[name] = self._ack.result
            self.f.step(f"{name}: {self._ack.result}")
            return self._ack.result
        raise AssertionError(f"sysid {self.f.sysid}: no COMMAND_ACK for {name}")

    def fly(self) -> None:
        f = self.f
        self.pump(lambda: f.armed is not None and f.home is not None and f.pos is not None, 20.0,
                  f"heartbeat, GLOBAL_POSITION_INT and LOCAL_POSITION_NED from sysid {f.sysid}")
        f.step("heartbeat")
        assert self.command("arm", M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        self.pump(lambda: f.armed, 10.0, "armed heartbeat")
        assert self.command("takeoff", M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                            math.nan) == M.MAV_RESULT_ACCEPTED
        self.pump(lambda: f.pos[2] < -2.3 and f.flightmode == "LOITER", 30.0, "takeoff to 2.5 m and LOITER")
        f.step(f"up at {f.pos[2]:.2f} m NED")
        t_up = time.monotonic()
        north, east = TARGETS_NE_M[f.sysid]
        self.target_ned = (north, east, -TARGET_ALT_M)
        lat = f.home[0] + north / 111_320.0 * 1e7
        lon = f.home[1] + east / (111_320.0 * math.cos(math.radians(f.home[0] * 1e-7))) * 1e7
        assert self.command("reposition", M.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, lat, lon, TARGET_ALT_M,
                            frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == M.MAV_RESULT_ACCEPTED
        # reached: on the target and at rest for SETTLE_S (a LAND while the setpoint still
        # brakes swings metres past the point: see the report of issue 11 item 6)
        self.pump(lambda: f.rest_since is not None and f.vehicle_s - f.rest_since > SETTLE_S, 30.0,
                  f"target {self.target_ned} at rest")
        f.step(f"reached {tuple(round(v, 2) for v in f.pos)} ({f.closest_m:.2f} m off, at rest)")
        f.land_from = f.pos
        assert self.command("land", M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
        self.pump(lambda: f.armed is False and f.landed_state == M.MAV_LANDED_STATE_ON_GROUND, 40.0,
                  "landed and disarmed")
        f.step(f"landed, disarmed at {tuple(round(v, 2) for v in f.pos)}, {f.land_swing_m:.2f} m off at most")
        f.airborne = (t_up, time.monotonic())

    def run(self) -> None:
        try:
            self.fly()
        except Exception as exc:  # reported by the test, not lost in the thread
            self.f.error = f"{type(exc).__name__}: {exc}"
        finally:
            self.conn.close()


def _listen_heartbeats(conn, heard: set, want: set, stop: threading.Event, deadline_s: float) -> None:
    end = time.monotonic() + deadline_s
    while not stop.is_set() and time.monotonic() < end and not want <= heard:
        msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if msg is not None:
            heard.add(msg.get_srcSystem())


def test_three_vehicles_flown_at_once_by_three_scripts(px4_default_ports, procs):
    t_start = time.monotonic()
    # GIVEN PX4's fixed ports for instances 0..2 (the point of --vehicles): free, or skipped
    taken = [p for n in range(VEHICLES) for p in (GCS_PORT_BASE + n, API_PORT_BASE + n) if not port_free(p)]
    if taken:
        pytest.skip(f"PX4's multi-vehicle ports {taken} are taken on this machine (need 18570-18572, 14540-14542)")
    # and one listener on QGroundControl's 14550, bound before `up` starts (if it is free)
    qgc = mavutil.mavlink_connection(f"udpin:127.0.0.1:{QGC_PORT}") if port_free(QGC_PORT) else None
    heard: set = set()
    stop = threading.Event()
    listener = None
    try:
        # WHEN `quadsitl up --vehicles 3` (a ground scenario, x2 real time, until Ctrl-C)
        up = procs.stack.start("up", cli_argv("up", "--vehicles", str(VEHICLES), "--speed", repr(SPEED)),
                               echo=False)
        if qgc is not None:
            listener = threading.Thread(target=_listen_heartbeats,
                                        args=(qgc, heard, {1, 2, 3}, stop, 60.0), daemon=True)
            listener.start()
        if not up.wait_line(UP_LINE, 60.0):
            if up.proc.poll() == 2 and any("port taken" in line for line in up.lines):
                pytest.skip("a ground port was taken between the check and `up`: " + up.lines[-1])
            raise AssertionError("up did not come up:\n" + "\n".join(up.lines[-20:]))
        t_up = time.monotonic() - t_start
        found = {int(m.group(1)): int(m.group(3)) for line in up.lines if (m := VEHICLE_LINE.search(line))}
        assert found == {n + 1: GCS_PORT_BASE + n for n in range(VEHICLES)}, "\n".join(up.lines[-20:])
        # AND three scripts at once, each on its own vehicle's ground port
        flights = [Flight(sysid, port) for sysid, port in sorted(found.items())]
        scripts = [Script(f) for f in flights]
        threads = [threading.Thread(target=s.run, name=f"gcs-{s.f.sysid}", daemon=True) for s in scripts]
        t_fly0 = time.monotonic()
        for th in threads:
            th.start()
        for th in threads:
            th.join(FLIGHT_WALL_S + 10.0)
        t_fly = time.monotonic() - t_fly0
        alive = [th.name for th in threads if th.is_alive()]
        report = "\n".join(f"sysid {f.sysid}: {f.error or 'ok'}; {f.steps}" for f in flights)
        assert not alive, f"scripts still running: {alive}\n{report}\n" + "\n".join(up.lines[-20:])
        # THEN every script flew its vehicle through all of it
        for f in flights:
            assert f.error is None, f"{report}\n" + "\n".join(up.lines[-30:])
            # its vehicle reached its own target (LOCAL_POSITION_NED from its own sysid)
            assert f.closest_m < REACHED_M, report
            # nothing on its port carried another vehicle's sysid
            assert f.sources == {f.sysid}, f"sysid {f.sysid} on {f.port} heard {f.sources}"
            # MASS_EST from each, near the empty airframe's 2.33 kg
            assert f.mass, f"no MASS_EST from sysid {f.sysid}"
            assert f.mass[-1] == pytest.approx(2.33, abs=0.25), (f.sysid, f.mass[-5:])
            # landed and disarmed, after having been armed, near its target's ground point
            assert f.was_armed and f.armed is False and f.landed_state == M.MAV_LANDED_STATE_ON_GROUND
            north, east = TARGETS_NE_M[f.sysid]
            assert math.dist(f.pos[:2], (north, east)) < 0.3, (f.sysid, f.pos, report)
            assert f.land_swing_m < 0.3, (f.sysid, f.land_swing_m, report)  # straight down
            assert abs(f.pos[2]) < 0.2, (f.sysid, f.pos)
        # at once: all three were in the air together
        assert max(f.airborne[0] for f in flights) < min(f.airborne[1] for f in flights), report
        # the three flew apart: different end points
        ends = [f.pos[:2] for f in flights]
        assert min(math.dist(a, b) for i, a in enumerate(ends) for b in ends[i + 1:]) > 3.0, ends
        # AND QGroundControl's port heard all three sysids
        if qgc is not None:
            listener.join(5.0)
            assert heard >= {1, 2, 3}, f"14550 heard {heard}"
        # WHEN Ctrl-C THEN up stops them all and exits 0 within a bounded time
        t_int = time.monotonic()
        up.proc.send_signal(signal.SIGINT)
        rc = up.wait(30.0)
        t_stop = time.monotonic() - t_int
        up.stop()
        assert rc == 0, "\n".join(up.lines[-20:])
        for sysid in found:
            assert any(f"up: sysid {sysid}: sim exit 0, fcu exit 0" in line for line in up.lines), up.lines[-10:]
        print(f"\nmulti-vehicle: up in {t_up:.1f} s, three flights in {t_fly:.1f} s wall, "
              f"Ctrl-C to exit {t_stop:.1f} s, total {time.monotonic() - t_start:.1f} s\n{report}")
        if qgc is None:
            print(f"udp:127.0.0.1:{QGC_PORT} was taken on this machine: its listener assertion skipped")
    finally:
        stop.set()
        if listener is not None:
            listener.join(2.0)
        if qgc is not None:
            qgc.close()
