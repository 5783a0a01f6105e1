"""Telemetry's pure encoders (DESIGN 5): ``encode_<msg>(mav, plain values)`` -> a pymavlink
message, wire units only here (``lat_e7``, ``alt_mm``, ``vx_cmps``), plus the PX4 constants
they need (autopilot ids, base_mode flags by main mode, PROTOCOL_VERSION by hand: pymavlink
2.4.50 has no definition of it). fcu.links.ground.telemetry decides what to send and when.
"""

from __future__ import annotations

import math
import struct

from pymavlink.dialects.v20 import ardupilotmega as apm

from contract.codec import mavlink
from contract.frames import (
    euler_zup_to_ned,
    flu_to_frd,
    pos_zup_to_ned,
    quat_from_euler,
    vel_zup_to_ned,
)
from fcu.vehicle.mission import MissionState
from fcu.vehicle.modes import px4_main_sub

M = mavlink
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_FTP)  # read-only: the component metadata (ftp.py)
SIM_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
               | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_GPS)  # what the sim provides
SENSORS = SIM_SENSORS | M.MAV_SYS_STATUS_PREARM_CHECK
# VFR_HUD and ALTITUDE at PX4's rates on its "normal" link (mavlink_main.cpp), which QGC's
# instruments (speed, climb, throttle) and MAVSDK's telemetry read
DEFAULT_RATES_HZ = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "ATTITUDE": 20.0, "ATTITUDE_QUATERNION": 10.0,
    "LOCAL_POSITION_NED": 10.0, "GLOBAL_POSITION_INT": 5.0, "GPS_RAW_INT": 1.0,
    "HOME_POSITION": 0.5, "EXTENDED_SYS_STATE": 1.0, "BATTERY_STATUS": 0.5,
    "NAMED_VALUE_FLOAT": 10.0, "VFR_HUD": 4.0, "ALTITUDE": 1.0,
}
VEHICLE_RATES_HZ = {"MISSION_CURRENT": 1.0}
# what ArduPilot's EXTRA3 stream group adds (ArduCopter/GCS_Mavlink.cpp), sent in its dialect only
ARDUPILOT_RATES_HZ = {"EKF_STATUS_REPORT": 1.0, "SYSTEM_TIME": 1.0}
ONE_SHOTS = ("AUTOPILOT_VERSION", "PROTOCOL_VERSION")  # REQUEST_MESSAGE only, no stream
STATUSTEXT_CHUNK = 50  # bytes of text in one STATUSTEXT
AUTOPILOTS = {"px4": M.MAV_AUTOPILOT_PX4, "generic": M.MAV_AUTOPILOT_GENERIC,
              "ardupilot": M.MAV_AUTOPILOT_ARDUPILOTMEGA}
# base_mode flags by PX4 main mode, as PX4's get_mavlink_navigation_mode sets them (beside
# CUSTOM_MODE_ENABLED and SAFETY_ARMED); a multicopter's MANUAL is stabilized
_MANUAL, _STAB, _GUIDED = (M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED, M.MAV_MODE_FLAG_STABILIZE_ENABLED,
                           M.MAV_MODE_FLAG_GUIDED_ENABLED)
_AUTO_FLAGS = M.MAV_MODE_FLAG_AUTO_ENABLED | _STAB | _GUIDED
PX4_BASE_MODE_FLAGS = {1: _MANUAL | _STAB, 2: _MANUAL | _STAB, 3: _MANUAL | _STAB | _GUIDED, 4: _AUTO_FLAGS,
                       5: _MANUAL, 6: _AUTO_FLAGS, 7: _MANUAL | _STAB}
NO_MISSION_TOTAL = 0xFFFF  # MISSION_CURRENT.total with no mission (MAVLink, PX4)
MAVLINK_VERSION, MAVLINK_MIN_VERSION, MAVLINK_MAX_VERSION = 200, 100, 200  # PROTOCOL_VERSION, as PX4 on MAVLink 2


def autopilot_id(name: str) -> int:
    """MAV_AUTOPILOT of the heartbeat: "px4" (the default), "generic" or "ardupilot"
    (MAV_AUTOPILOT_ARDUPILOTMEGA, ArduCopter's dialect: fcu.links.ground.ardupilot); ValueError else."""
    try:
        return AUTOPILOTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"autopilot must be one of {sorted(AUTOPILOTS)}, got {name!r}") from None


def px4_base_mode(custom_mode: int, armed: bool) -> int:
    """HEARTBEAT.base_mode as PX4 sends it for a custom_mode: CUSTOM_MODE_ENABLED, the
    armed flag, and the manual/stabilize/guided/auto flags of the main mode."""
    main, _ = px4_main_sub(custom_mode)
    return (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | PX4_BASE_MODE_FLAGS.get(main, 0)
            | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0))


MSG_ID_PROTOCOL_VERSION = 300  # not in pymavlink's v2 dialects (2.4.x), which QGC and MAVSDK still ask for


def _msg_id(name: str) -> int:
    if name == "PROTOCOL_VERSION":
        return MSG_ID_PROTOCOL_VERSION
    return getattr(M, f"MAVLINK_MSG_ID_{name}", None) or getattr(apm, f"MAVLINK_MSG_ID_{name}")


class ProtocolVersionMessage(M.MAVLink_message):
    """PROTOCOL_VERSION (id 300), as MAVLink's minimal.xml defines it (CRC extra 217, 22 bytes):
    version, min_version, max_version (uint16), spec_version_hash, library_version_hash
    (uint8[8]). pymavlink 2.4 no longer generates it; packed here like a generated message."""

    id = MSG_ID_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8B8B")
    instance_field = None
    instance_offset = -1

    def __init__(self, version: int, min_version: int, max_version: int, spec_version_hash, library_version_hash):
        super().__init__(self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field, self._instance_offset = None, -1
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash, self.library_version_hash = list(spec_version_hash), list(library_version_hash)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(self.version, self.min_version, self.max_version, *self.spec_version_hash,
                                     *self.library_version_hash)
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


STREAM_IDS = {_msg_id(n): n for n in (*DEFAULT_RATES_HZ, *VEHICLE_RATES_HZ, *ARDUPILOT_RATES_HZ, *ONE_SHOTS)}


# -- pure encoders ------------------------------------------------------------------------
def encode_statustext(mav, severity: int, text: str, chunk_id: int) -> list:
    """STATUSTEXT for any length of text, as the MAVLink definition chunks it.

    Parameters
    ----------
    severity : MAV_SEVERITY
    text : the message; UTF-8 on the wire
    chunk_id : nonzero id shared by the chunks of a long text (1..65535); unused (0 on
        the wire) when the text fits one message, which a receiver then shows at once

    Returns
    -------
    One message if the text fits 50 bytes, else chunks with ``chunk_seq`` 0, 1, ..; the
    last one is shorter than 50 bytes (pymavlink pads it with NULs, the end marker), an
    empty one if the text is a multiple of 50 bytes.
    """
    raw = text.encode()
    if len(raw) <= STATUSTEXT_CHUNK:
        return [mav.statustext_encode(severity, raw)]
    chunks = [raw[i:i + STATUSTEXT_CHUNK] for i in range(0, len(raw), STATUSTEXT_CHUNK)]
    if len(chunks[-1]) == STATUSTEXT_CHUNK:
        chunks.append(b"")  # the receiver needs a NUL to know the text ended
    return [mav.statustext_encode(severity, c, chunk_id, seq) for seq, c in enumerate(chunks)]


def encode_heartbeat(mav, custom_mode: int, base_mode: int, state: int, autopilot: int = M.MAV_AUTOPILOT_PX4):
    """HEARTBEAT with PX4's custom_mode (fcu.vehicle.modes.px4_custom_mode)."""
    return mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, autopilot, base_mode, custom_mode, state)


def encode_protocol_version(mav=None):
    """PROTOCOL_VERSION as PX4 fills it: 200, min 100, max 200; the spec hash zero (PX4
    leaves it so), the library hash zero too (we have no MAVLink C library build)."""
    return ProtocolVersionMessage(MAVLINK_VERSION, MAVLINK_MIN_VERSION, MAVLINK_MAX_VERSION, [0] * 8, [0] * 8)


def encode_vfr_hud(mav, vel_ned_mps, yaw_ned_rad: float, throttle_pct: float, alt_amsl_m: float):
    """VFR_HUD: airspeed = groundspeed (no wind), heading (deg, 0..359), throttle (%), altitude
    AMSL (m), climb (m/s, up)."""
    ground_mps = math.hypot(vel_ned_mps[0], vel_ned_mps[1])
    heading_deg = round(math.degrees(yaw_ned_rad)) % 360
    throttle = max(0, min(100, round(throttle_pct)))
    return mav.vfr_hud_encode(ground_mps, ground_mps, heading_deg, throttle, alt_amsl_m, -vel_ned_mps[2])


def encode_altitude(mav, time_usec: int, alt_amsl_m: float, alt_local_m: float, alt_rel_m: float):
    """ALTITUDE (m): monotonic and AMSL the same (no baro drift here), local above the
    origin, relative above home; terrain and bottom clearance unknown (NaN)."""
    nan = float("nan")
    return mav.altitude_encode(time_usec, alt_amsl_m, alt_amsl_m, alt_local_m, alt_rel_m, nan, nan)


def encode_autopilot_version(mav, system_id: int, capabilities: int = CAPABILITIES):
    return mav.autopilot_version_encode(capabilities, 0x00010000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                                        system_id)


# EKF_STATUS_REPORT flags of a valid estimate (ArduPilot's EKF3 send_status_report sets them
# from its filter status): attitude, velocity, relative and absolute position, predicted too
# (ardupilotmega.xml: the message and its flags are not in common.xml, which our codec
# decodes; the message is packed with our codec's framing like any other)
EKF_VALID_FLAGS = (apm.EKF_ATTITUDE | apm.EKF_VELOCITY_HORIZ | apm.EKF_VELOCITY_VERT | apm.EKF_POS_HORIZ_REL
                   | apm.EKF_POS_HORIZ_ABS | apm.EKF_POS_VERT_ABS | apm.EKF_PRED_POS_HORIZ_REL
                   | apm.EKF_PRED_POS_HORIZ_ABS)
EKF_ATTITUDE_ONLY = apm.EKF_ATTITUDE | apm.EKF_VELOCITY_VERT | apm.EKF_POS_VERT_ABS | apm.EKF_CONST_POS_MODE
EKF_UNINITIALIZED = apm.EKF_UNINITIALIZED


def encode_ekf_status_report(mav, flags: int, velocity_ratio: float, pos_horiz_ratio: float,
                             pos_vert_ratio: float):
    """EKF_STATUS_REPORT: ``flags`` EKF_STATUS_FLAGS; the "variances" are ArduPilot's
    innovation test ratios (1: at the gate; ground stations warn from 0.5, fail at 0.8);
    compass and terrain 0 (no magnetometer fusion reported, no terrain)."""
    return apm.MAVLink_ekf_status_report_message(flags, float(velocity_ratio), float(pos_horiz_ratio),
                                                 float(pos_vert_ratio), 0.0, 0.0)


def encode_system_time(mav, time_unix_usec: int, time_boot_ms: int):
    """SYSTEM_TIME: UNIX time (0: unknown, as ArduPilot sends it without a GPS time) and the
    time since boot (here: sim time)."""
    return mav.system_time_encode(time_unix_usec, time_boot_ms % (1 << 32))


def encode_sys_status(mav, present: int, enabled: int, health: int, errors_comm: int):
    """SYS_STATUS; ``errors_comm`` is taken mod 65536 (a uint16 on the wire)."""
    return mav.sys_status_encode(present, enabled, health, 0, 16800, -1, 100, 0, errors_comm % 65536, 0, 0, 0, 0)


def encode_extended_sys_state(mav, landed_state: int):
    return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_MC, landed_state)


def encode_battery_status(mav):
    return mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500,
                                     [4200] * 4 + [65535] * 6, -1, -1, -1, 100)


def encode_home_position(mav, lat_deg: float, lon_deg: float, alt_amsl_m: float, pos_ned_m, time_usec: int):
    """HOME_POSITION: geodetic and local NED (m) of the same point."""
    return mav.home_position_encode(round(lat_deg * 1e7), round(lon_deg * 1e7), round(alt_amsl_m * 1000),
                                    *(float(v) for v in pos_ned_m), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, time_usec)


def encode_named_value_float(mav, time_boot_ms: int, name: bytes, value: float):
    return mav.named_value_float_encode(time_boot_ms, name, float(value))


def encode_mission_current(mav, seq: int, total: int, state: int = MissionState.UNKNOWN):
    """MISSION_CURRENT: seq within the mission, ``total`` items (UINT16_MAX with none, as
    PX4 sends it), ``state`` a MISSION_STATE."""
    if total <= 0:
        return mav.mission_current_encode(0, NO_MISSION_TOTAL, int(state))
    return mav.mission_current_encode(min(seq, total - 1), total, int(state))


def _clamp16(v: float) -> int:
    return max(-32767, min(32767, round(v)))


GPS_STALE_US = 1_000_000  # a receiver silent this long is reported without a fix


def encode_gps_raw_int(mav, fix, earth, time_usec: int, arrival_usec: int):
    """GPS_RAW_INT of the receiver's last fix (contract.sensors.PositionFix, NED around the
    FlatEarth ``earth``): its fix type (NO_FIX once it is GPS_STALE_US old), lat/lon/alt,
    eph/epv (cm), ground speed and course, satellites."""
    lat, lon, alt = earth.geodetic_from_ned(fix.pos_ned_m)
    vn, ve, _ = fix.vel_ned_mps if fix.vel_ned_mps is not None else (0.0, 0.0, 0.0)
    stale = time_usec - arrival_usec > GPS_STALE_US
    ground_cmps = round(math.hypot(vn, ve) * 100)
    cog_cdeg = round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100) % 36000 if ground_cmps > 10 else 65535

    def cm(m):
        return min(65534, max(0, round(m * 100)))

    return mav.gps_raw_int_encode(time_usec, M.GPS_FIX_TYPE_NO_FIX if stale else int(fix.fix_type),
                                  round(lat * 1e7), round(lon * 1e7), round(alt * 1000), cm(fix.pos_std_m[0]),
                                  cm(fix.pos_std_m[2]), min(ground_cmps, 65534), cog_cdeg,
                                  0 if stale else int(fix.satellites))


def encode_state(mav, name: str, state, origin, time_usec: int) -> list:
    """ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, GLOBAL_POSITION_INT or
    GPS_RAW_INT from a VehicleState (z-up frames), flat earth around ``origin``."""
    t_ms = time_usec // 1000
    euler_ned = euler_zup_to_ned(state.euler_zup_rad)
    rates_frd = flu_to_frd(state.rate_flu_radps)
    pos_ned = pos_zup_to_ned(state.pos_zup_m)
    vel_ned = vel_zup_to_ned(state.vel_zup_mps)
    if name == "ATTITUDE":
        return [mav.attitude_encode(t_ms, *euler_ned, *rates_frd)]
    if name == "ATTITUDE_QUATERNION":
        return [mav.attitude_quaternion_encode(t_ms, *quat_from_euler(euler_ned), *rates_frd)]
    if name == "LOCAL_POSITION_NED":
        return [mav.local_position_ned_encode(t_ms, *pos_ned, *vel_ned)]
    lat, lon, alt = origin.geodetic_from_ned(pos_ned)
    lat_e7, lon_e7, alt_mm = round(lat * 1e7), round(lon * 1e7), round(alt * 1000)
    if name == "GLOBAL_POSITION_INT":
        hdg_cdeg = round(math.degrees(euler_ned[2]) % 360.0 * 100) % 36000
        return [mav.global_position_int_encode(t_ms, lat_e7, lon_e7, alt_mm, round(-pos_ned[2] * 1000),
                                               *(_clamp16(v * 100) for v in vel_ned), hdg_cdeg)]
    if name == "GPS_RAW_INT":
        ground_cmps = round(math.hypot(vel_ned[0], vel_ned[1]) * 100)
        cog_cdeg = round(math.degrees(math.atan2(vel_ned[1], vel_ned[0])) % 360.0 * 100) % 36000
        return [mav.gps_raw_int_encode(time_usec, M.GPS_FIX_TYPE_3D_FIX, lat_e7, lon_e7, alt_mm,
                                       50, 80, min(ground_cmps, 65534), cog_cdeg, 16)]
    return []
