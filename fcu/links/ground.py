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
from dataclasses import dataclass, field

from fcu.core.frames import (
    FlatEarth,
    euler_zup_to_ned,
    flu_to_frd,
    pos_zup_to_ned,
    quat_from_euler,
    vel_zup_to_ned,
)
from fcu.links.codec import Codec, mavlink
from fcu.params import BY_ID, PARAMS, value_of, with_param

M = mavlink
# PX4 custom_mode (px4_custom_mode.h): main mode << 16 | sub mode << 24.
PX4_MAIN_AUTO, PX4_SUB_AUTO_MISSION = 4, 4
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_GPS
           | M.MAV_SYS_STATUS_PREARM_CHECK)
DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "ATTITUDE": 20.0, "ATTITUDE_QUATERNION": 10.0,
    "LOCAL_POSITION_NED": 10.0, "GLOBAL_POSITION_INT": 5.0, "GPS_RAW_INT": 1.0,
    "HOME_POSITION": 0.5, "EXTENDED_SYS_STATE": 1.0, "BATTERY_STATUS": 0.5,
    "NAMED_VALUE_FLOAT": 10.0,
}
DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home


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

    def __post_init__(self) -> None:
        self.log = self.log or (lambda msg: None)
        self.origin = FlatEarth(*self.home)
        self.peers: dict[tuple, _Peer] = {}
        self.period_us = {name: round(1e6 / hz) for name, hz in DEFAULT_RATES_HZ.items()}
        self.next_us = {name: 0 for name in DEFAULT_RATES_HZ}
        self._pending: list[bytes] = []  # one-shots and STATUSTEXT, sent on the next poll
        self._acks: dict[tuple, tuple[int, int]] = {}  # command key -> (result, time_us)
        self.now_us = 0

    # -- outbound --------------------------------------------------------------------
    def _destinations(self) -> list[tuple]:
        return list(dict.fromkeys([*self.outputs, *self.peers]))

    def statustext(self, severity: int, text: str) -> None:
        self.log(f"fcu: statustext: {text}")
        self._pending.append(self.codec.mav.statustext_encode(severity, text.encode()[:50]).pack(self.codec.mav))

    def poll(self, now_us: int) -> list[tuple[bytes, tuple]]:
        """Streams due at this sim time, and anything queued, to every destination."""
        self.now_us = now_us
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
            custom = PX4_MAIN_AUTO << 16 | PX4_SUB_AUTO_MISSION << 24
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_AUTO_ENABLED
            msgs = [mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_GENERIC, base, custom,
                                         M.MAV_STATE_ACTIVE)]
        elif name == "AUTOPILOT_VERSION":
            msgs = [mav.autopilot_version_encode(CAPABILITIES, 0x00010000, 0, 0, 0, [0] * 8, [0] * 8,
                                                 [0] * 8, 0, 0, self.system_id)]
        elif name == "SYS_STATUS":
            msgs = [mav.sys_status_encode(SENSORS, SENSORS, SENSORS, 0, 16800, -1, 100, 0, 0, 0, 0, 0, 0)]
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
    def datagram_received(self, data: bytes, addr, now_us: int) -> list[tuple[bytes, tuple]]:
        self.now_us = now_us
        replies: list[bytes] = []
        for msg in self.codec.decode(data):
            self.stats.received += 1
            if msg.get_srcSystem() == self.system_id and msg.get_srcComponent() == self.component_id:
                continue  # our own echo
            self.peers.setdefault(addr, _Peer(addr, now_us)).last_heard_us = now_us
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

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        ok = ts in (0, self.system_id) and tc in (0, self.component_id)
        if not ok:
            self.stats.rejected += 1
        return ok

    def handle_command_long(self, msg) -> list[bytes]:
        return self._command(msg, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                   msg.param6, msg.param7])

    def handle_command_int(self, msg) -> list[bytes]:
        return self._command(msg, [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x),
                                   float(msg.y), msg.z])

    def _command(self, msg, params: list[float]) -> list[bytes]:
        if not self._for_us(msg):
            return []
        self.stats.commands += 1
        key = (msg.get_srcSystem(), msg.get_srcComponent(), msg.command,
               tuple(p if math.isfinite(p) else repr(p) for p in params))
        cached = self._acks.get(key)
        if cached is not None and self.now_us - cached[1] < 2_000_000:
            self.stats.repeats += 1  # a retransmission: acknowledged again, not executed twice
            result = cached[0]
        else:
            name = M.enums["MAV_CMD"][msg.command].name.lower() if msg.command in M.enums["MAV_CMD"] else ""
            handler = getattr(self, f"handle_cmd_{name.removeprefix('mav_cmd_')}", None) if name else None
            result = handler(params) if handler is not None else M.MAV_RESULT_UNSUPPORTED
            self._acks[key] = (result, self.now_us)
            if len(self._acks) > 256:
                self._acks = {k: v for k, v in self._acks.items() if self.now_us - v[1] < 2_000_000}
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
    def _param_value(self, index: int) -> bytes:
        spec = PARAMS[index]
        v = value_of(self.core.config, spec)
        return self.codec.mav.param_value_encode(spec.id.encode(), v, M.MAV_PARAM_TYPE_REAL32,
                                                 len(PARAMS), index).pack(self.codec.mav)

    def handle_param_request_list(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        return [self._param_value(i) for i in range(len(PARAMS))]

    def handle_param_request_read(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        if 0 <= msg.param_index < len(PARAMS):
            return [self._param_value(msg.param_index)]
        spec = BY_ID.get(_param_id(msg.param_id))
        if spec is None:
            self.statustext(M.MAV_SEVERITY_WARNING, f"unknown parameter {_param_id(msg.param_id)!r}")
            return []
        return [self._param_value(PARAMS.index(spec))]

    def handle_param_set(self, msg) -> list[bytes]:
        if not self._for_us(msg):
            return []
        pid = _param_id(msg.param_id)
        spec = BY_ID.get(pid)
        if spec is None:
            self.stats.param_refused += 1
            self.statustext(M.MAV_SEVERITY_WARNING, f"PARAM_SET: unknown parameter {pid!r}")
            return []
        index = PARAMS.index(spec)
        try:
            if not spec.live:
                raise ValueError(f"{pid} takes effect only with a restart")
            new = with_param(self.core.config, spec, float(msg.param_value))
            self.core.apply_config(new)
        except ValueError as exc:  # ConfigError included: the old value stays
            self.stats.param_refused += 1
            self.statustext(M.MAV_SEVERITY_WARNING, f"{exc}; kept {value_of(self.core.config, spec):g}")
            return [self._param_value(index)]
        self.stats.param_sets += 1
        return [self._param_value(index)]


def _param_id(raw) -> str:
    """A param_id field: 16 chars, NUL-terminated unless all 16 are used."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0][:16]


def _clamp16(v: float) -> int:
    return max(-32767, min(32767, round(v)))
