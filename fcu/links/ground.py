"""The ground link (DESIGN 5), sans I/O: MAVLink 2 with ground stations, on sim time.

This part serves what a ground station needs to see and tune the vehicle: HEARTBEAT (PX4's
custom_mode encoding, MAV_AUTOPILOT_GENERIC), AUTOPILOT_VERSION, SYS_STATUS, ATTITUDE,
ATTITUDE_QUATERNION, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, GPS_RAW_INT, HOME_POSITION
(flat earth around a configured home), EXTENDED_SYS_STATE, BATTERY_STATUS, the mass estimate
as NAMED_VALUE_FLOAT "MASS_EST" (kg), STATUSTEXT; stream rates by SET_MESSAGE_INTERVAL,
one-shots by REQUEST_MESSAGE; the command protocol (a COMMAND_ACK for every command, a
repeat acked again and not executed twice, unknown commands UNSUPPORTED); the parameter
protocol over fcu.params (ranges enforced: out of range keeps the old value and says so).
Arming, modes, missions and offboard setpoints come with the vehicle state machine.

``datagram_received(data, addr, now_us)`` and ``poll(now_us)`` return (bytes, addr) pairs
to send. Handlers validate and store; nothing raises out of ``datagram_received``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

from contract.frames import (
    FlatEarth,
    euler_ned_to_zup,
    euler_zup_to_ned,
    flu_to_frd,
    pos_ned_to_zup,
    pos_zup_to_ned,
    quat_from_euler,
    vel_ned_to_zup,
    vel_zup_to_ned,
)
from contract.codec import Codec, mavlink
from fcu.params import BY_ID, LINK_PARAMS, PARAMS, VEHICLE_PARAMS, value_of, with_param
from fcu.vehicle import (
    DO_CHANGE_SPEED,
    DO_GRIPPER,
    MISSION,
    MISSION_COMMANDS,
    NAV_LAND,
    NAV_RETURN_TO_LAUNCH,
    PX4_MODE,
    MissionItem,
)

M = mavlink
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
SIM_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
               | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_GPS)  # what the sim provides
SENSORS = SIM_SENSORS | M.MAV_SYS_STATUS_PREARM_CHECK
DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "ATTITUDE": 20.0, "ATTITUDE_QUATERNION": 10.0,
    "LOCAL_POSITION_NED": 10.0, "GLOBAL_POSITION_INT": 5.0, "GPS_RAW_INT": 1.0,
    "HOME_POSITION": 0.5, "EXTENDED_SYS_STATE": 1.0, "BATTERY_STATUS": 0.5,
    "NAMED_VALUE_FLOAT": 10.0,
}
DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home


# MAVLink FTP opcodes and errors (the FTP protocol page)
_FTP_TERMINATE, _FTP_RESET, _FTP_OPEN_RO, _FTP_OPEN_RW = 1, 2, 4, 11
_FTP_ACK, _FTP_NAK = 128, 129
_FTP_ERR_UNKNOWN, _FTP_ERR_NOT_FOUND = 7, 10


# With signing on, what an unsigned peer may still send: it changes nothing on the vehicle.
READ_ONLY = frozenset({"HEARTBEAT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "MISSION_REQUEST_LIST",
                       "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "PING", "FILE_TRANSFER_PROTOCOL"})


MAX_PEERS = 16


def _msg_id(name: str) -> int:
    return getattr(M, f"MAVLINK_MSG_ID_{name}")


STREAM_IDS = {_msg_id(n): n for n in (*DEFAULT_RATES_HZ, "AUTOPILOT_VERSION")}


@dataclass
class GroundStats:
    received: int = 0
    rejected: int = 0  # undecodable, wrong target, hostile fields
    commands: int = 0
    repeats: int = 0
    param_sets: int = 0
    param_refused: int = 0
    by_type: dict = field(default_factory=dict)  # received message counts, by type


@dataclass
class LinkConfig:
    """The ground link's own monitor (parameters QS_EST_PIN_T, QS_REJ_TEXT_T)."""

    est_pin_s: float = 2.0  # an estimate at its projection bound this long: a warning
    rejected_text_s: float = 5.0  # at most one "rejected packets" STATUSTEXT per this (sim s)


@dataclass
class _Peer:
    addr: tuple
    last_heard_us: int


@dataclass
class GroundLink:
    """One vehicle's ground link. ``core`` is the FlightCore (config, status, last_state)."""

    core: object
    codec: Codec
    system_id: int = 1
    component_id: int = 1
    outputs: tuple = ()  # addresses we send to even before they talk (GCS 14550, API 14540)
    home: tuple[float, float, float] = DEFAULT_HOME
    log: object = None
    stats: GroundStats = field(default_factory=GroundStats)
    params_path: str | None = None  # MAV_CMD_PREFLIGHT_STORAGE's file
    link_cfg: LinkConfig = field(default_factory=LinkConfig)
    sim_rejected: object = None  # () -> int: packets the sim socket refused (the service's)
    signing: object = None  # fcu.links.signing.Signing: refuse unsigned changes, sign telemetry

    def __post_init__(self) -> None:
        self.log = self.log or (lambda msg: None)
        if self.signing is not None:
            self.signing.apply_outgoing(self.codec.mav)
        self._signed_now = False  # the message being handled was signed with our key
        self.param_specs: tuple = (*PARAMS, *LINK_PARAMS)
        self._defaults = None  # MAV_CMD_PREFLIGHT_STORAGE param1 = 2: the start-up values
        self.sim_lost = False
        self._pinned_since: dict[str, float] = {}  # estimate -> sim time it reached its bound
        self._pinned_told: set[str] = set()
        self._rejected_told = 0
        self._rejected_text_us = -(1 << 62)
        self._monitor_next_us = 0
        self._overload_told = False
        self.origin = FlatEarth(*self.home)
        self.peers: dict[tuple, _Peer] = {}
        self.period_us = {name: round(1e6 / hz) for name, hz in DEFAULT_RATES_HZ.items()}
        self.next_us = {name: 0 for name in DEFAULT_RATES_HZ}
        self._pending: list[bytes] = []  # one-shots and STATUSTEXT, sent on the next poll
        self._acks: dict[tuple, tuple[int, int]] = {}  # command key -> (result, time_us)
        self.now_us = 0
        self.wall_s: float | None = None

    # -- outbound --------------------------------------------------------------------
    def _destinations(self) -> list[tuple]:
        return list(dict.fromkeys([*self.outputs, *self.peers]))

    def statustext(self, severity: int, text: str) -> None:
        self.log(f"fcu: statustext: {text}")
        self._pending.append(self.codec.mav.statustext_encode(severity, text.encode()[:50]).pack(self.codec.mav))

    def rejected_total(self) -> int:
        """Packets refused so far: undecodable or hostile on this link, and on the sim link."""
        sim = self.sim_rejected() if self.sim_rejected is not None else 0
        return self.stats.rejected + self.codec.rejected + sim

    def _monitor(self, now_us: int) -> None:
        """At 10 Hz of sim time: estimates pinned at a projection bound for est_pin_s, and a
        rate-limited count of rejected packets (STATUSTEXT and the log)."""
        if now_us < self._monitor_next_us:
            return
        self._monitor_next_us = now_us - now_us % 100_000 + 100_000
        st = self.core.status()
        pinned = {"mass": st.thrust_law.at_bound}
        for axis, b in zip("pqr", st.rate_law.w3_at_bound, strict=True):
            pinned[f"inertia_{axis}"] = b
        t = now_us * 1e-6
        for name, at in pinned.items():
            if not at:
                self._pinned_since.pop(name, None)
                self._pinned_told.discard(name)
                continue
            since = self._pinned_since.setdefault(name, t)
            if t - since >= self.link_cfg.est_pin_s and name not in self._pinned_told:
                self._pinned_told.add(name)
                self.statustext(M.MAV_SEVERITY_WARNING, f"{name} estimate pinned at its bound {t - since:.1f} s")
        if st.cannot_carry and not self._overload_told:
            self._overload_told = True
            margin = "" if st.thrust_margin is None else f": hover needs {100 * (1 - st.thrust_margin):.0f} % of max thrust"
            self.statustext(M.MAV_SEVERITY_CRITICAL, f"cannot carry the payload{margin}")
        elif not st.cannot_carry and self._overload_told and (st.thrust_margin is None or st.thrust_margin > 0.15):
            self._overload_told = False  # told again if it comes back (5 % hysteresis)
        n = self.rejected_total()
        if n > self._rejected_told and now_us - self._rejected_text_us >= self.link_cfg.rejected_text_s * 1e6:
            self.statustext(M.MAV_SEVERITY_NOTICE, f"{n - self._rejected_told} packets rejected ({n} in all)")
            self._rejected_told, self._rejected_text_us = n, now_us

    def _sys_status(self, present: int, enabled: int, health: int):
        """SYS_STATUS: the sim's sensors unhealthy while it is lost; errors_comm counts the
        rejected packets (mod 65536)."""
        if self.sim_lost:
            health &= ~SIM_SENSORS
        return self.codec.mav.sys_status_encode(present, enabled, health, 0, 16800, -1, 100, 0,
                                                self.rejected_total() % 65536, 0, 0, 0, 0)

    def set_sim_lost(self, lost: bool) -> None:
        """The service's watchdog: the sim is silent (no sensor data) or back."""
        if lost != self.sim_lost:
            self.sim_lost = lost
            self.statustext(M.MAV_SEVERITY_CRITICAL if lost else M.MAV_SEVERITY_INFO,
                            "sim lost: no sensor data" if lost else "sim link back")

    def poll_lost(self, now_us: int) -> list[tuple[bytes, tuple]]:
        """While the sim is lost there is no sim time: the heartbeat (MAV_STATE_CRITICAL) and
        SYS_STATUS (sensors unhealthy), and anything queued, on the wall clock."""
        out = self._pending
        self._pending = []
        out += self.encode("HEARTBEAT") + self.encode("SYS_STATUS")
        return [(b, d) for b in out for d in self._destinations()]

    def poll(self, now_us: int) -> list[tuple[bytes, tuple]]:
        """Streams due at this sim time, and anything queued, to every destination."""
        self.now_us = now_us
        self._monitor(now_us)
        out = self._pending
        self._pending = []
        for name, period in self.period_us.items():
            if period > 0 and now_us >= self.next_us[name]:
                self.next_us[name] = now_us - now_us % period + period
                out.extend(self.encode(name))
        dests = self._destinations()
        return [(b, d) for b in out for d in dests]

    def encode(self, name: str) -> list[bytes]:
        """The current value of one message (a stream sample or a one-shot)."""
        mav, core = self.codec.mav, self.core
        t_ms = self.now_us // 1000
        st = core.status()
        s = core.last_state
        if name == "HEARTBEAT":
            main, sub = PX4_MODE[MISSION]  # flying the scenario's reference: AUTO.MISSION
            custom = main << 16 | sub << 24  # PX4 custom_mode (px4_custom_mode.h)
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_AUTO_ENABLED
            msgs = [mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_GENERIC, base, custom,
                                         M.MAV_STATE_CRITICAL if self.sim_lost else M.MAV_STATE_ACTIVE)]
        elif name == "AUTOPILOT_VERSION":
            msgs = [mav.autopilot_version_encode(CAPABILITIES, 0x00010000, 0, 0, 0, [0] * 8, [0] * 8,
                                                 [0] * 8, 0, 0, self.system_id)]
        elif name == "SYS_STATUS":
            msgs = [self._sys_status(SENSORS, SENSORS, SENSORS)]
        elif name == "EXTENDED_SYS_STATE":
            msgs = [mav.extended_sys_state_encode(M.MAV_VTOL_STATE_MC, M.MAV_LANDED_STATE_IN_AIR)]
        elif name == "BATTERY_STATUS":
            msgs = [mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO,
                                              2500, [4200] * 4 + [65535] * 6, -1, -1, -1, 100)]
        elif name == "HOME_POSITION":
            lat, lon, alt = self.home
            msgs = [mav.home_position_encode(round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                                             0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.now_us)]
        elif name == "NAMED_VALUE_FLOAT":
            msgs = [mav.named_value_float_encode(t_ms, b"MASS_EST", float(st.thrust_law.mass_est_kg))]
        elif s is None:
            return []  # no state yet: nothing to say about attitude or position
        else:
            msgs = self._encode_state(name, s, t_ms)
        return [m.pack(mav) for m in msgs]

    def _encode_state(self, name: str, s, t_ms: int) -> list:
        mav = self.codec.mav
        euler_ned = euler_zup_to_ned(s.euler_zup_rad)
        rates = flu_to_frd(s.rate_flu_radps)
        pos = pos_zup_to_ned(s.pos_zup_m)
        vel = vel_zup_to_ned(s.vel_zup_mps)
        if name == "ATTITUDE":
            return [mav.attitude_encode(t_ms, *euler_ned, *rates)]
        if name == "ATTITUDE_QUATERNION":
            return [mav.attitude_quaternion_encode(t_ms, *quat_from_euler(euler_ned), *rates)]
        if name == "LOCAL_POSITION_NED":
            return [mav.local_position_ned_encode(t_ms, *pos, *vel)]
        lat, lon, alt = self.origin.geodetic_from_ned(pos)
        lat_e7, lon_e7, alt_mm = round(lat * 1e7), round(lon * 1e7), round(alt * 1000)
        if name == "GLOBAL_POSITION_INT":
            hdg_cdeg = round(math.degrees(euler_ned[2]) % 360.0 * 100) % 36000
            return [mav.global_position_int_encode(t_ms, lat_e7, lon_e7, alt_mm, round(-pos[2] * 1000),
                                                   *(_clamp16(v * 100) for v in vel), hdg_cdeg)]
        if name == "GPS_RAW_INT":
            ground_cmps = round(math.hypot(vel[0], vel[1]) * 100)
            cog_cdeg = round(math.degrees(math.atan2(vel[1], vel[0])) % 360.0 * 100) % 36000
            return [mav.gps_raw_int_encode(self.now_us, M.GPS_FIX_TYPE_3D_FIX, lat_e7, lon_e7, alt_mm,
                                           50, 80, min(ground_cmps, 65534), cog_cdeg, 16)]
        return []

    # -- inbound ---------------------------------------------------------------------
    def datagram_received(self, data: bytes, addr, now_us: int,
                          wall_s: float | None = None) -> list[tuple[bytes, tuple]]:
        """``now_us``: sim time; ``wall_s``: the wall clock on arrival (for the ground-link
        timeouts, which count on both clocks), None where there is none."""
        self.now_us = now_us
        self.wall_s = wall_s
        replies: list[bytes] = []
        for msg in self.codec.decode(data):
            self.stats.received += 1
            kind = msg.get_type()
            self.stats.by_type[kind] = self.stats.by_type.get(kind, 0) + 1
            if msg.get_srcSystem() == self.system_id and msg.get_srcComponent() == self.component_id:
                continue  # our own echo
            if self.signing is not None and not self._signature_ok(msg, addr):
                continue
            if getattr(msg, "target_system", 0) in (0, self.system_id):
                self._heard(addr, now_us)
            handler = getattr(self, f"handle_{msg.get_type().lower()}", None)
            if handler is None:
                continue
            try:
                replies.extend(handler(msg))
            except Exception as exc:  # noqa: BLE001 - a hostile message never escapes
                self.stats.rejected += 1
                self.log(f"fcu: ground link: {msg.get_type()} from {addr} rejected: {exc!r}")
        out = [(b, addr) for b in replies]
        out += [(b, d) for b in self._pending for d in self._destinations()]
        self._pending = []
        return out

    def _heard(self, addr, now_us: int) -> None:
        """Every peer that talks to us gets telemetry, at most MAX_PEERS of them: a new one
        beyond that displaces the one silent longest (a flood from many ports cannot grow
        the list or the telemetry it costs)."""
        peer = self.peers.get(addr)
        if peer is not None:
            peer.last_heard_us = now_us
            return
        if len(self.peers) >= MAX_PEERS:
            del self.peers[min(self.peers, key=lambda a: self.peers[a].last_heard_us)]
        self.peers[addr] = _Peer(addr, now_us)

    def _signature_ok(self, msg, addr) -> bool:
        """With a key: a message signed with it (and new) goes on; an unsigned one only if it
        changes nothing (READ_ONLY), a wrongly signed or replayed one never. Refusals are
        counted (rejected) and logged, the first ten and then every hundredth."""
        kind = msg.get_type()
        why = self.signing.check(msg)
        self._signed_now = why is None
        if why is None or (why == "unsigned" and kind in READ_ONLY):
            return True
        if kind == "SETUP_SIGNING" and self.signing.trusted:
            return True  # a trusted link may set a key without knowing the old one
        self.stats.rejected += 1
        self.signing.count(why)
        n = self.signing.refused
        if n <= 10 or n % 100 == 0:
            self.log(f"fcu: ground link: {why} {kind} from {msg.get_srcSystem()}/{msg.get_srcComponent()} "
                     f"at {addr[0]}:{addr[1]} refused ({n} refused so far)")
        return False

    def handle_setup_signing(self, msg) -> list[bytes]:
        """A new key (and timestamp) from the ground: only on a link started as trusted
        (--signing-trusted; PX4 and ArduPilot take it over USB only). The key is not logged."""
        from fcu.links.signing import Signing

        if not self._for_us(msg):
            return []
        if self.signing is None or not self.signing.trusted:
            self.stats.rejected += 1
            self.statustext(M.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused: not a trusted link")
            self.log(f"fcu: SETUP_SIGNING from {msg.get_srcSystem()}/{msg.get_srcComponent()} refused: "
                     "not a trusted link")
            return []
        key = bytes(msg.secret_key)
        if len(key) != 32 or not any(key):
            self.statustext(M.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused: an all-zero key")
            return []
        self.signing = Signing(key, self.signing.link_id, trusted=True)
        self.signing.apply_outgoing(self.codec.mav)
        self.codec.mav.signing.timestamp = max(self.codec.mav.signing.timestamp, int(msg.initial_timestamp))
        self.log(f"fcu: signing key set by SETUP_SIGNING from {msg.get_srcSystem()}/{msg.get_srcComponent()} "
                 f"({self.signing!r})")
        self.statustext(M.MAV_SEVERITY_NOTICE, "signing key changed")
        return []

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        ok = ts in (0, self.system_id) and tc in (0, self.component_id)
        if not ok:
            self.stats.rejected += 1
        return ok

    def handle_command_long(self, msg) -> list[bytes]:
        # a retransmission carries confirmation > 0 (MAVLink command protocol)
        return self._command(msg, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                   msg.param6, msg.param7], retransmission=msg.confirmation > 0)

    def handle_command_int(self, msg) -> list[bytes]:
        # COMMAND_INT has no confirmation field: the same command again within 0.5 s is a repeat
        return self._command(msg, [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x),
                                   float(msg.y), msg.z], retransmission=None)

    def _command(self, msg, params: list[float], retransmission: bool | None) -> list[bytes]:
        if not self._for_us(msg):
            return []
        self.stats.commands += 1
        key = (msg.get_srcSystem(), msg.get_srcComponent(), msg.command,
               tuple(p if math.isfinite(p) else repr(p) for p in params))
        cached = self._acks.get(key)
        window_us = 2_000_000 if retransmission else 500_000
        repeat = cached is not None and self.now_us - cached[1] < window_us and retransmission is not False
        if repeat:
            self.stats.repeats += 1  # a retransmission: acknowledged again, not executed twice
            result = cached[0]
        else:
            name = M.enums["MAV_CMD"][msg.command].name.lower() if msg.command in M.enums["MAV_CMD"] else ""
            handler = getattr(self, f"handle_cmd_{name.removeprefix('mav_cmd_')}", None) if name else None
            result = handler(params) if handler is not None else M.MAV_RESULT_UNSUPPORTED
            self._acks[key] = (result, self.now_us)
            if len(self._acks) > 256:  # a flood of distinct commands: keep the newest 128
                recent = {k: v for k, v in self._acks.items() if self.now_us - v[1] < 2_000_000}
                self._acks = dict(sorted(recent.items(), key=lambda kv: kv[1][1])[-128:])
        cname = M.enums["MAV_CMD"][msg.command].name if msg.command in M.enums["MAV_CMD"] else str(msg.command)
        rname = M.enums["MAV_RESULT"][result].name if result in M.enums["MAV_RESULT"] else str(result)
        self.log(f"fcu: command {cname}({', '.join(f'{v:g}' for v in params)}) from "
                 f"{msg.get_srcSystem()}/{msg.get_srcComponent()}: {rname}{' (repeat)' if repeat else ''}")
        ack = self.codec.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        return [ack.pack(self.codec.mav)]

    def handle_cmd_set_message_interval(self, p: list[float]) -> int:
        msg_id, interval_us = p[0], p[1]
        if not (math.isfinite(msg_id) and math.isfinite(interval_us)):
            return M.MAV_RESULT_DENIED
        name = STREAM_IDS.get(int(msg_id))
        if name is None or name not in self.period_us:
            return M.MAV_RESULT_UNSUPPORTED
        if interval_us == -1:
            self.period_us[name] = 0
        elif interval_us == 0:
            self.period_us[name] = round(1e6 / DEFAULT_RATES_HZ[name])
        elif 1000 <= interval_us <= 60e6:
            self.period_us[name] = int(interval_us)
        else:
            return M.MAV_RESULT_DENIED
        self.next_us[name] = self.now_us
        return M.MAV_RESULT_ACCEPTED

    def handle_cmd_request_message(self, p: list[float]) -> int:
        if not math.isfinite(p[0]):
            return M.MAV_RESULT_DENIED
        name = STREAM_IDS.get(int(p[0]))
        if name is None:
            return M.MAV_RESULT_UNSUPPORTED
        msgs = self.encode(name)
        if not msgs:
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        self._pending.extend(msgs)
        return M.MAV_RESULT_ACCEPTED

    def handle_cmd_request_autopilot_capabilities(self, p: list[float]) -> int:
        self._pending.extend(self.encode("AUTOPILOT_VERSION"))
        return M.MAV_RESULT_ACCEPTED

    # -- parameters ------------------------------------------------------------------
    # -- parameters: the flight core's, the link's, the vehicle's (VehicleLink) -------
    def _owners(self) -> dict:
        return {"flight": self.core.config, "link": self.link_cfg}

    def _set_owner(self, owner: str, obj) -> None:
        if owner == "flight":
            self.core.apply_config(obj)
        elif owner == "link":
            self.link_cfg = obj

    def _value(self, spec) -> float:
        return value_of(self._owners()[spec.owner], spec)

    def _param_value(self, index: int) -> bytes:
        spec = self.param_specs[index]
        return self.codec.mav.param_value_encode(spec.id.encode(), self._value(spec), M.MAV_PARAM_TYPE_REAL32,
                                                 len(self.param_specs), index).pack(self.codec.mav)

    def _spec(self, pid: str):
        spec = BY_ID.get(pid)
        return spec if spec in self.param_specs else None

    def handle_cmd_preflight_storage(self, p: list[float]) -> int:
        """param1: 0 read the parameter file, 1 write it, 2 reset to the start-up values (as
        PX4: the mission storage in param2 is not kept across restarts here)."""
        from fcu.params import apply_params_text, params_text

        action = p[0]
        if self._defaults is None:
            self._defaults = params_text(self._owners(), self.param_specs)
        if action == 2:
            owners, _, _ = apply_params_text(self._owners(), self._defaults, "defaults", live_only=True)
            for name, obj in owners.items():
                self._set_owner(name, obj)
            self.statustext(M.MAV_SEVERITY_INFO, "parameters reset to the start-up values")
            return M.MAV_RESULT_ACCEPTED
        if action not in (0, 1):
            return M.MAV_RESULT_DENIED
        if self.params_path is None:
            self.statustext(M.MAV_SEVERITY_WARNING, "no parameter file: start the fcu with --params FILE")
            return M.MAV_RESULT_DENIED
        try:
            if action == 1:
                tmp = f"{self.params_path}.tmp"
                with open(tmp, "w") as f:
                    f.write(params_text(self._owners(), self.param_specs, self.system_id, self.component_id))
                os.replace(tmp, self.params_path)  # never a half-written file
                self.statustext(M.MAV_SEVERITY_INFO, f"parameters saved ({len(self.param_specs)})")
                self.log(f"fcu: parameters written to {self.params_path}")
                return M.MAV_RESULT_ACCEPTED
            with open(self.params_path) as f:
                text = f.read()
        except OSError as exc:
            self.statustext(M.MAV_SEVERITY_ERROR, f"parameter file: {exc.strerror or exc}")
            self.log(f"fcu: parameter file {self.params_path}: {exc}")
            return M.MAV_RESULT_FAILED
        owners, applied, errors = apply_params_text(self._owners(), text, self.params_path, live_only=True)
        for e in errors:
            self.log(f"fcu: WARNING: {e}")
        for name, obj in owners.items():
            self._set_owner(name, obj)
        self.statustext(M.MAV_SEVERITY_INFO if not errors else M.MAV_SEVERITY_WARNING,
                        f"parameters loaded: {len(applied)} set, {len(errors)} refused")
        return M.MAV_RESULT_ACCEPTED

    def handle_file_transfer_protocol(self, msg) -> list[bytes]:
        """MAVLink FTP is not offered (no MAV_PROTOCOL_CAPABILITY_FTP), but MAVProxy and QGC
        try it for the parameter file anyway: a NAK at once (FileNotFound for an open,
        UnknownCommand for anything else; resets and terminates are ACKed) lets them fall
        back to PARAM_REQUEST_LIST instead of timing out."""
        if msg.target_system not in (0, self.system_id) or msg.target_component not in (0, self.component_id):
            self.stats.rejected += 1
            return []
        raw = bytes(msg.payload)
        seq, session, opcode = int.from_bytes(raw[0:2], "little"), raw[2], raw[3]
        if opcode in (_FTP_TERMINATE, _FTP_RESET):
            reply, size, data = _FTP_ACK, 0, b""
        else:
            reply, size = _FTP_NAK, 1
            data = bytes([_FTP_ERR_NOT_FOUND if opcode in (_FTP_OPEN_RO, _FTP_OPEN_RW) else _FTP_ERR_UNKNOWN])
        header = ((seq + 1) & 0xFFFF).to_bytes(2, "little") + bytes([session, reply, size, opcode, 0, 0]) + raw[8:12]
        payload = list((header + data).ljust(251, b"\0"))
        return [self.codec.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                             payload).pack(self.codec.mav)]

    def handle_param_request_list(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        return [self._param_value(i) for i in range(len(self.param_specs))]

    def handle_param_request_read(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        if 0 <= msg.param_index < len(self.param_specs):
            return [self._param_value(msg.param_index)]
        spec = self._spec(_param_id(msg.param_id))
        if spec is None:
            self.statustext(M.MAV_SEVERITY_WARNING, f"unknown parameter {_param_id(msg.param_id)!r}")
            return []
        return [self._param_value(self.param_specs.index(spec))]

    def handle_param_set(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        pid = _param_id(msg.param_id)
        spec = self._spec(pid)
        if spec is None:
            self.stats.param_refused += 1
            self.statustext(M.MAV_SEVERITY_WARNING, f"PARAM_SET: unknown parameter {pid!r}")
            return []
        index = self.param_specs.index(spec)
        old = self._value(spec)
        try:
            if not spec.live:
                raise ValueError(f"{pid} takes effect only with a restart")
            self._set_owner(spec.owner, with_param(self._owners()[spec.owner], spec, float(msg.param_value)))
        except ValueError as exc:  # ConfigError included: the old value stays
            self.stats.param_refused += 1
            self.statustext(M.MAV_SEVERITY_WARNING, f"{exc}; kept {old:g}")
            return [self._param_value(index)]
        self.stats.param_sets += 1
        self.log(f"fcu: param {pid} = {self._value(spec):g} (was {old:g}) "
                 f"from {msg.get_srcSystem()}/{msg.get_srcComponent()}")
        return [self._param_value(index)]


def _yaw_zup(yaw_ned_rad: float) -> float:
    return euler_ned_to_zup((0.0, 0.0, yaw_ned_rad))[2]


def _param_id(raw) -> str:
    """A param_id field: 16 chars, NUL-terminated unless all 16 are used."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0][:16]


def _clamp16(v: float) -> int:
    return max(-32767, min(32767, round(v)))


# --- the vehicle: commands, modes and the mission protocol ------------------------------
GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL: False, M.MAV_FRAME_GLOBAL_INT: False,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT: True, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: True}
MAX_MISSION_ITEMS = 500
_RESULT = {"ACCEPTED": M.MAV_RESULT_ACCEPTED, "DENIED": M.MAV_RESULT_DENIED,
           "TEMPORARILY_REJECTED": M.MAV_RESULT_TEMPORARILY_REJECTED, "FAILED": M.MAV_RESULT_FAILED}


class VehicleLink(GroundLink):
    """The ground link of a vehicle flown from the ground: a Commander (fcu.vehicle) behind
    the command and mission protocols."""

    def __init__(self, *args, commander, **kw) -> None:
        super().__init__(*args, **kw)
        self.commander = commander
        self.param_specs = (*self.param_specs, *VEHICLE_PARAMS)
        self.period_us["MISSION_CURRENT"] = 1_000_000
        self.next_us["MISSION_CURRENT"] = 0
        self._upload: dict | None = None

    def _owners(self) -> dict:
        return {**super()._owners(), "commander": self.commander.cfg}

    def _set_owner(self, owner: str, obj) -> None:
        if owner == "commander":
            self.commander.cfg = obj
        else:
            super()._set_owner(owner, obj)

    def handle_heartbeat(self, msg) -> list[bytes]:
        """A ground station's heartbeat feeds the datalink-loss failsafe (COM_DL_LOSS_T)."""
        if msg.type == M.MAV_TYPE_GCS and (self.signing is None or self._signed_now):
            self.commander.gcs_heartbeat(self.now_us * 1e-6, self.wall_s)
        return []

    # local zup <-> global
    def _local_from_global(self, frame: int, x: int, y: int, z: float):
        rel = GLOBAL_FRAMES[frame]
        lat, lon = x * 1e-7, y * 1e-7
        if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT) and (abs(x) <= 90 and abs(y) <= 180):
            lat, lon = float(x), float(y)  # the float frames carry degrees
        alt = self.home[2] + z if rel else z
        return pos_ned_to_zup(self.origin.ned_from_geodetic(lat, lon, alt))

    def poll(self, now_us: int):
        out = super().poll(now_us)
        out += [(b, d) for b in self._vehicle_events() for d in self._destinations()]
        up = self._upload
        if up is not None and now_us - up["last_us"] > 1_000_000:
            if up["retries"] >= 5:
                self._upload = None
                self.statustext(M.MAV_SEVERITY_WARNING, "mission upload timed out; mission unchanged")
                out += [(self._mission_ack(M.MAV_MISSION_OPERATION_CANCELLED, up["sys"], up["comp"]), up["addr"])]
            else:
                up["retries"] += 1
                up["last_us"] = now_us
                out += [(self._request(up["next"], up), up["addr"])]
        return out

    def _vehicle_events(self) -> list[bytes]:
        mav, out = self.codec.mav, []
        for kind, value in self.commander.events:
            if kind == "reached":
                out.append(mav.mission_item_reached_encode(value).pack(mav))
            elif kind == "current":
                out.append(self._mission_current())
            elif kind == "text":
                out.append(mav.statustext_encode(M.MAV_SEVERITY_INFO, value.encode()[:50]).pack(mav))
        self.commander.events.clear()
        return out

    def _mission_current(self) -> bytes:
        c = self.commander
        return self.codec.mav.mission_current_encode(min(c.current, max(len(c.mission) - 1, 0)),
                                                     len(c.mission)).pack(self.codec.mav)

    def encode(self, name: str) -> list[bytes]:
        c, mav = self.commander, self.codec.mav
        if name == "HEARTBEAT":
            main, sub = PX4_MODE[c.mode]
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if c.armed else 0)
            state = (M.MAV_STATE_CRITICAL if self.sim_lost or c.failsafe else
                     M.MAV_STATE_ACTIVE if c.armed else M.MAV_STATE_STANDBY)
            return [mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_GENERIC, base,
                                         main << 16 | sub << 24, state).pack(mav)]
        if name == "EXTENDED_SYS_STATE":
            landed = self._landed_state()
            return [mav.extended_sys_state_encode(M.MAV_VTOL_STATE_MC, landed).pack(mav)]
        if name == "MISSION_CURRENT":
            return [self._mission_current()]
        if name == "SYS_STATUS":
            fence = M.MAV_SYS_STATUS_GEOFENCE if c.cfg.fence_radius_m > 0 or c.cfg.fence_alt_m > 0 else 0
            ok = 0 if c.failsafe == "geofence" else fence
            return [self._sys_status(SENSORS | fence, SENSORS | fence, SENSORS | ok).pack(mav)]
        return super().encode(name)

    def _landed_state(self) -> int:
        c = self.commander
        if c.mode == "TAKEOFF" and c.landed:
            return M.MAV_LANDED_STATE_TAKEOFF
        if c.landed or not c.armed:
            return M.MAV_LANDED_STATE_ON_GROUND
        if c.mode == "LAND":
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR

    # commands
    def handle_cmd_component_arm_disarm(self, p) -> int:
        return _RESULT[self.commander.arm(p[0] >= 0.5, force=p[1] == 21196)]

    def handle_cmd_nav_takeoff(self, p) -> int:
        """param7 is AMSL for PX4 and relative for ArduPilot (and MAVSDK with a generic
        autopilot): a value that makes sense as AMSL above home is taken so, else as
        relative; NaN is the default takeoff altitude."""
        alt = None
        if math.isfinite(p[6]):
            alt = p[6] - self.home[2] if 0.5 <= p[6] - self.home[2] <= 120.0 else p[6]
        return _RESULT[self.commander.takeoff(alt)]

    def handle_cmd_nav_land(self, p) -> int:
        return _RESULT[self.commander.land()]

    def handle_cmd_nav_return_to_launch(self, p) -> int:
        return _RESULT[self.commander.rtl()]

    def handle_cmd_mission_start(self, p) -> int:
        first = int(p[0]) if math.isfinite(p[0]) and p[0] > 0 else None
        return _RESULT[self.commander.start_mission(first)]

    def handle_cmd_do_set_mission_current(self, p) -> int:
        if not math.isfinite(p[0]):
            return M.MAV_RESULT_DENIED
        return M.MAV_RESULT_ACCEPTED if self.commander.set_current(int(p[0])) else M.MAV_RESULT_DENIED

    def handle_cmd_do_gripper(self, p) -> int:
        if not math.isfinite(p[1]) or p[1] not in (0.0, 1.0):
            return M.MAV_RESULT_DENIED
        return _RESULT[self.commander.set_gripper(grab=p[1] == 1.0)]

    def handle_cmd_do_change_speed(self, p) -> int:
        if not (math.isfinite(p[1]) and 0 < p[1] <= 15):
            return M.MAV_RESULT_DENIED
        self.commander.speed_mps = p[1]
        return M.MAV_RESULT_ACCEPTED

    def handle_cmd_do_reposition(self, p) -> int:
        c = self.commander
        if not (math.isfinite(p[4]) and math.isfinite(p[5])):
            return M.MAV_RESULT_DENIED
        lat, lon = p[4], p[5]
        if abs(lat) > 90 or abs(lon) > 180:  # COMMAND_INT carries degE7
            lat, lon = lat * 1e-7, lon * 1e-7
        cur = c.state.pos_zup_m if c.state is not None else c.home_zup_m
        alt = p[6] if math.isfinite(p[6]) else self.home[2] + cur[2]
        n, e, d = self.origin.ned_from_geodetic(lat, lon, alt)
        if math.hypot(n, e) > 5000:
            return M.MAV_RESULT_DENIED
        speed = p[0] if math.isfinite(p[0]) and p[0] > 0 else None
        yaw = _yaw_zup(math.radians(p[3])) if math.isfinite(p[3]) else None
        return _RESULT[c.goto(pos_ned_to_zup((n, e, d)), yaw, speed)]

    def handle_cmd_do_set_mode(self, p) -> int:
        c = self.commander
        if not (math.isfinite(p[0]) and int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return M.MAV_RESULT_UNSUPPORTED
        main, sub = int(p[1]) if math.isfinite(p[1]) else -1, int(p[2]) if math.isfinite(p[2]) else 0
        actions = {(4, 3): c.hold, (4, 4): c.start_mission, (4, 5): c.rtl, (4, 6): c.land,
                   (4, 2): c.takeoff, (6, 0): c.start_offboard}
        action = actions.get((main, sub if main == 4 else 0))
        if action is None:
            return M.MAV_RESULT_UNSUPPORTED
        return _RESULT[action()]

    def handle_set_position_target_local_ned(self, msg) -> list[bytes]:
        """type_mask (POSITION_TARGET_TYPEMASK): a position (velocity, if given, is not used
        as a feed-forward), or a velocity alone; yaw if not ignored. Acceleration, force and
        yaw-rate setpoints are refused with a STATUSTEXT, as are other frames and NaN."""
        if not self._for_us(msg):
            return []
        mask = msg.type_mask
        use_pos, use_vel = not mask & 0b111, not mask & 0b111000
        use_yaw, use_yaw_rate = not mask & (1 << 10), not mask & (1 << 11)
        why = None
        if msg.coordinate_frame != M.MAV_FRAME_LOCAL_NED:
            why = "only MAV_FRAME_LOCAL_NED"
        elif not mask & 0b111000000 == 0b111000000 or mask & (1 << 9):
            why = "acceleration and force setpoints are not supported"
        elif not (use_pos or use_vel):
            why = "neither a position nor a velocity"
        elif use_yaw_rate and not use_yaw:
            why = "yaw-rate setpoints are not supported (give a yaw)"
        if why is not None:
            self.stats.rejected += 1
            self.statustext(M.MAV_SEVERITY_WARNING, f"offboard: {why}")
            return []
        vals = ((msg.x, msg.y, msg.z) if use_pos else (msg.vx, msg.vy, msg.vz)) + ((msg.yaw,) if use_yaw else ())
        if not all(math.isfinite(v) for v in vals):
            self.stats.rejected += 1
            self.statustext(M.MAV_SEVERITY_WARNING, "offboard: non-finite setpoint refused")
            return []
        yaw = _yaw_zup(msg.yaw) if use_yaw else None
        kind = "position" if use_pos else "velocity"
        target = pos_ned_to_zup((msg.x, msg.y, msg.z)) if use_pos else vel_ned_to_zup((msg.vx, msg.vy, msg.vz))
        if (kind, target) != getattr(self, "_last_offboard", None):
            self._last_offboard = (kind, target)
            shown = (msg.x, msg.y, msg.z) if use_pos else (msg.vx, msg.vy, msg.vz)
            self.log(f"fcu: offboard {kind} NED ({', '.join(f'{v:g}' for v in shown)}) {'m' if use_pos else 'm/s'}, "
                     f"yaw {'-' if yaw is None else f'{msg.yaw:g} rad'}, type_mask 0x{mask:04x}")
        if use_pos:
            if not self.commander.offboard_setpoint(target, yaw, self.wall_s):
                self.stats.rejected += 1
                if target != getattr(self, "_last_refused_offboard", None):  # once per target
                    self._last_refused_offboard = target
                    self.statustext(M.MAV_SEVERITY_WARNING, "offboard: target beyond 5 km or -100..1000 m")
        else:
            self.commander.offboard_velocity(target, yaw, self.wall_s)
        return []

    # the mission protocol
    def _mission_ack(self, result: int, sys: int, comp: int, mission_type: int = 0) -> bytes:
        return self.codec.mav.mission_ack_encode(sys, comp, result, mission_type).pack(self.codec.mav)

    def _request(self, seq: int, up: dict) -> bytes:
        return self.codec.mav.mission_request_int_encode(up["sys"], up["comp"], seq, 0).pack(self.codec.mav)

    def handle_mission_count(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        sys, comp = msg.get_srcSystem(), msg.get_srcComponent()
        mtype = getattr(msg, "mission_type", 0)
        if mtype != M.MAV_MISSION_TYPE_MISSION:
            return [self._mission_ack(M.MAV_MISSION_UNSUPPORTED, sys, comp, mtype)]
        if msg.count == 0:
            self.commander.mission = []
            self.commander.current = 0
            return [self._mission_ack(M.MAV_MISSION_ACCEPTED, sys, comp)]
        if msg.count > MAX_MISSION_ITEMS:
            self.statustext(M.MAV_SEVERITY_WARNING, f"mission of {msg.count} items: at most {MAX_MISSION_ITEMS}")
            return [self._mission_ack(M.MAV_MISSION_NO_SPACE, sys, comp)]
        self._upload = {"count": msg.count, "items": [], "next": 0, "sys": sys, "comp": comp,
                        "addr": None, "last_us": self.now_us, "retries": 0}
        return [self._request(0, self._upload)]

    def datagram_received(self, data: bytes, addr, now_us: int, wall_s: float | None = None):
        if self._upload is not None and self._upload["addr"] is None:
            self._upload["addr"] = addr
        out = super().datagram_received(data, addr, now_us, wall_s)
        if self._upload is not None and self._upload["addr"] is None:
            self._upload["addr"] = addr
        return out

    def handle_mission_item_int(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        up = self._upload
        sys, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if up is None:
            return [self._mission_ack(M.MAV_MISSION_DENIED, sys, comp)]
        if getattr(msg, "mission_type", 0) != M.MAV_MISSION_TYPE_MISSION:
            self._upload = None
            return [self._mission_ack(M.MAV_MISSION_UNSUPPORTED, sys, comp, msg.mission_type)]
        if msg.seq >= up["count"]:
            self._upload = None
            return [self._mission_ack(M.MAV_MISSION_INVALID_SEQUENCE, sys, comp)]
        if msg.seq != up["next"]:
            return [self._request(up["next"], up)]  # out of sequence: ask again for the one we need
        error = self._check_item(msg)
        if error is not None:
            self._upload = None
            self.statustext(M.MAV_SEVERITY_WARNING, f"mission item {msg.seq} refused; mission unchanged")
            return [self._mission_ack(error, sys, comp)]
        up["items"].append((msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1,
                            msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z))
        up["next"] += 1
        up["last_us"], up["retries"] = self.now_us, 0
        if up["next"] < up["count"]:
            return [self._request(up["next"], up)]
        self._install(up["items"])
        self._upload = None
        return [self._mission_ack(M.MAV_MISSION_ACCEPTED, sys, comp)]

    def _check_item(self, msg) -> int | None:
        if msg.command not in MISSION_COMMANDS:
            return M.MAV_MISSION_UNSUPPORTED
        if msg.command in (DO_CHANGE_SPEED, DO_GRIPPER, NAV_RETURN_TO_LAUNCH):
            return None
        if msg.command == NAV_LAND and msg.x == 0 and msg.y == 0:
            return None  # land where it is
        if msg.frame not in GLOBAL_FRAMES:
            return M.MAV_MISSION_UNSUPPORTED_FRAME
        if not all(math.isfinite(v) for v in (msg.z, msg.param1)):
            return M.MAV_MISSION_INVALID_PARAM7
        if not (-90e7 <= msg.x <= 90e7 and -180e7 <= msg.y <= 180e7):
            return M.MAV_MISSION_INVALID_PARAM5_X
        n, e, _ = self._local_from_global(msg.frame, msg.x, msg.y, msg.z)
        if math.hypot(n, e) > 5000 or not -100 <= msg.z <= 1000:
            return M.MAV_MISSION_INVALID_PARAM7
        return None

    def _install(self, raw_items: list[tuple]) -> None:
        items = []
        for raw in raw_items:
            seq, frame, command, _, _, p1, p2, p3, p4, x, y, z = raw
            pos = self._local_from_global(frame, x, y, z) if frame in GLOBAL_FRAMES and (x or y) else None
            items.append(MissionItem(seq, command, pos, (p1, p2, p3, p4), raw))
        c = self.commander
        c.mission, c.current = items, 0
        self.statustext(M.MAV_SEVERITY_INFO, f"mission of {len(items)} items accepted")

    def handle_mission_request_list(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        mtype = getattr(msg, "mission_type", 0)
        count = len(self.commander.mission) if mtype == M.MAV_MISSION_TYPE_MISSION else 0
        return [self.codec.mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), count,
                                                    mtype).pack(self.codec.mav)]

    def handle_mission_request_int(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        items = self.commander.mission
        if not 0 <= msg.seq < len(items) or getattr(msg, "mission_type", 0) != M.MAV_MISSION_TYPE_MISSION:
            return [self._mission_ack(M.MAV_MISSION_INVALID_SEQUENCE, msg.get_srcSystem(), msg.get_srcComponent())]
        seq, frame, command, _, autocontinue, p1, p2, p3, p4, x, y, z = items[msg.seq].raw
        current = 1 if seq == self.commander.current else 0
        return [self.codec.mav.mission_item_int_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), seq, frame, command, current, autocontinue,
            p1, p2, p3, p4, x, y, z, 0).pack(self.codec.mav)]

    handle_mission_request = handle_mission_request_int  # the legacy request is answered the same way

    def handle_mission_clear_all(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        mtype = getattr(msg, "mission_type", 0)
        if mtype in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_ALL):
            self.commander.mission, self.commander.current = [], 0
        return [self._mission_ack(M.MAV_MISSION_ACCEPTED, msg.get_srcSystem(), msg.get_srcComponent(), mtype)]

    def handle_mission_set_current(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        if not self.commander.set_current(msg.seq):
            self.statustext(M.MAV_SEVERITY_WARNING, f"no mission item {msg.seq}")
        return []
