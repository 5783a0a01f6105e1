"""The ground link speaks PX4 where the tools look (issue 11): the heartbeat as pymavlink reads
it, MISSION_ITEM_REACHED for every item and MISSION_CURRENT's state, PROTOCOL_VERSION,
VFR_HUD and ALTITUDE, the parameters QGC and MAVSDK read, the geofence health bit, and
QGroundControl's connect sequence answered request by request. In process, no sockets
(the tlog pymavlink reads is a file in tmp_path).
"""

from __future__ import annotations

import struct

import pytest

from contract.codec import Codec  # first: it sets MAVLINK20 before pymavlink loads
from contract.codec import mavlink as M
from contract.frames import VehicleState
from fcu.config import preset
from fcu.flight import FlightCore
from fcu.links.ground import DEFAULT_HOME, GroundLink, VehicleLink
from fcu.links.ground.telemetry import MSG_ID_PROTOCOL_VERSION
from fcu.vehicle import Commander

GCS = ("127.0.0.1", 14550)
HOME_LAT_E7, HOME_LON_E7 = round(DEFAULT_HOME[0] * 1e7), round(DEFAULT_HOME[1] * 1e7)
MAGIC_V2 = 0xFD


def _state(pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(tuple(pos), tuple(vel), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


class Gcs:
    """A ground station on a link: packs from (255, 190), decodes what comes back; the raw
    frames too, for messages pymavlink's dialect does not know (PROTOCOL_VERSION)."""

    def __init__(self, link) -> None:
        self.link = link
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = Codec(255, 190)
        self.t_us = 1000
        self.raw: list[bytes] = []
        self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))  # heard: a peer

    def _decode(self, out) -> list:
        self.raw += [b for b, _ in out]
        return [m for b, _ in out for m in self.parser.decode(b)]

    def send(self, msg) -> list:
        self.t_us += 1000
        return self._decode(self.link.datagram_received(msg.pack(self.mav), GCS, self.t_us))

    def poll(self, t_us: int) -> list:
        return self._decode(self.link.poll(t_us))

    def command(self, cmd: int, *params: float) -> tuple[int, list]:
        p = [*params, *[0.0] * (7 - len(params))]
        msgs = self.send(M.MAVLink_command_long_message(1, 1, cmd, 0, *p))
        acks = [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        assert len(acks) == 1, msgs
        return acks[0].result, msgs


def _vehicle(autopilot: str = "px4"):
    core = FlightCore(preset("practical"))
    commander = Commander()
    commander.update(_state(), 0.0)
    core.last_state = _state()
    return VehicleLink(core, Codec(1, 1), commander=commander, autopilot=autopilot), commander


def _heartbeat(link):
    (raw,) = link.encode("HEARTBEAT")
    (hb,) = Codec(255, 190).decode(raw)
    return raw, hb


# -- 1. the heartbeat ---------------------------------------------------------------------
def test_the_heartbeat_says_px4_and_pymavlink_reads_its_modes(tmp_path):
    """GIVEN a vehicle on the ground, armed, taking off and flying a mission WHEN pymavlink
    reads its heartbeats from a tlog THEN the mode mapping is PX4's, the names and the
    armed flag are right, and base_mode carries PX4's flags for each mode."""
    from pymavlink import mavutil

    link, c = _vehicle()
    frames = []
    raw, hb = _heartbeat(link)
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert mavutil.mode_string_v10(hb) == "LOITER"
    assert hb.base_mode == M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavutil.px4_map["LOITER"][0]
    frames.append(raw)
    assert c.arm(True) == "ACCEPTED"
    raw, hb = _heartbeat(link)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    frames.append(raw)
    assert c.takeoff(None) == "ACCEPTED"
    raw, hb = _heartbeat(link)
    assert mavutil.mode_string_v10(hb) == "TAKEOFF"
    assert hb.base_mode & ~M.MAV_MODE_FLAG_SAFETY_ARMED == mavutil.px4_map["TAKEOFF"][0]
    frames.append(raw)
    tlog = tmp_path / "hb.tlog"
    tlog.write_bytes(b"".join(struct.pack(">Q", 1_000_000 * (i + 1)) + f for i, f in enumerate(frames)))
    conn = mavutil.mavlink_connection(str(tlog))
    try:
        seen = []
        while conn.recv_match(type="HEARTBEAT") is not None:
            seen.append((conn.flightmode, bool(conn.motors_armed())))
        assert seen == [("LOITER", False), ("LOITER", True), ("TAKEOFF", True)]
        assert conn.mode_mapping() is mavutil.px4_map
    finally:
        conn.close()


def test_the_heartbeat_of_a_generic_autopilot_and_a_bad_name():
    link, _ = _vehicle("generic")
    assert _heartbeat(link)[1].autopilot == M.MAV_AUTOPILOT_GENERIC
    with pytest.raises(ValueError, match="autopilot"):
        _vehicle("betaflight")  # "ardupilot" is a dialect since issue 22 (test_ardupilot_dialect.py)


# -- 2. mission events -------------------------------------------------------------------
def _mission_item(seq: int, command: int, p1=0.0, p2=0.0, north_e7: int = 0, z: float = 2.0):
    return M.MAVLink_mission_item_int_message(1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command, 0, 1,
                                              p1, p2, 0, float("nan"), HOME_LAT_E7 + north_e7, HOME_LON_E7, z, 0)


def _upload(gcs, items) -> None:
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    for it in items[:-1]:
        gcs.send(it)
    acks = [m.type for m in gcs.send(items[-1]) if m.get_type() == "MISSION_ACK"]
    assert acks == [M.MAV_MISSION_ACCEPTED]


def _track(link, commander, gcs, t0_s: float, t1_s: float, dt_s: float = 0.02) -> list:
    """Fly the setpoint exactly (on the ground at z >= 0) from t0_s to t1_s; what comes out.
    The ground station's heartbeat once a second keeps the datalink failsafe away (a mission
    from the ground outlasts COM_DL_LOSS_T with the take-off's spool-up and ramp)."""
    out, t = [], t0_s
    while t < t1_s:
        if round(t / dt_s) % round(1.0 / dt_s) == 0:
            commander.gcs_heartbeat(t)
        f = commander.navigator.sample(t)
        pos = (f.pos_zup_m[0], f.pos_zup_m[1], max(0.0, f.pos_zup_m[2]))
        vel = f.vel_zup_mps if f.pos_zup_m[2] > 0 else (0.0, 0.0, 0.0)
        commander.update(_state(pos, vel), t)
        link.core.last_state = _state(pos, vel)
        out += gcs.poll(round(t * 1e6))
        t += dt_s
    return out


def test_every_item_is_reached_do_items_too_and_mission_current_says_the_state():
    """GIVEN takeoff, change speed, waypoint, gripper grab, waypoint, gripper release, land
    WHEN the mission is flown THEN each of the 7 items is reported reached, in order, and
    MISSION_CURRENT goes NOT_STARTED -> ACTIVE (once per later item) -> COMPLETE, total 7."""
    link, c = _vehicle()
    gcs = Gcs(link)
    current = [m for m in gcs.poll(0) if m.get_type() == "MISSION_CURRENT"]
    assert (current[0].total, current[0].mission_state) == (0xFFFF, M.MISSION_STATE_NO_MISSION)
    items = [_mission_item(0, M.MAV_CMD_NAV_TAKEOFF), _mission_item(1, M.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0),
             _mission_item(2, M.MAV_CMD_NAV_WAYPOINT, north_e7=200), _mission_item(3, M.MAV_CMD_DO_GRIPPER, 1, 1),
             _mission_item(4, M.MAV_CMD_NAV_WAYPOINT, north_e7=400), _mission_item(5, M.MAV_CMD_DO_GRIPPER, 1, 0),
             _mission_item(6, M.MAV_CMD_NAV_LAND, north_e7=400, z=0.0)]
    _upload(gcs, items)
    current = [m for m in gcs.poll(2_000_000) if m.get_type() == "MISSION_CURRENT"]
    assert (current[0].total, current[0].mission_state) == (7, M.MISSION_STATE_NOT_STARTED)
    assert c.arm(True) == "ACCEPTED"
    result, msgs = gcs.command(M.MAV_CMD_MISSION_START, 0, 0)
    assert result == M.MAV_RESULT_ACCEPTED
    msgs += _track(link, c, gcs, 2.1, 60.0)
    reached = [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == list(range(7))
    changes = []
    for m in msgs:
        if m.get_type() == "MISSION_CURRENT" and (not changes or changes[-1][:2] != (m.seq, m.mission_state)):
            changes.append((m.seq, m.mission_state, m.total))
    # NOT_STARTED until the first item is reached (PX4: seq_reached < 0), then ACTIVE per item
    assert changes[0][:2] == (0, M.MISSION_STATE_NOT_STARTED)
    assert [seq for seq, state, _ in changes if state == M.MISSION_STATE_ACTIVE] == list(range(1, 7))
    assert changes[-1][1:] == (M.MISSION_STATE_COMPLETE, 7)
    assert c.mode in ("LANDED", "DISARMED")


def test_a_mission_in_hold_is_paused():
    link, c = _vehicle()
    gcs = Gcs(link)
    _upload(gcs, [_mission_item(0, M.MAV_CMD_NAV_TAKEOFF), _mission_item(1, M.MAV_CMD_NAV_WAYPOINT, north_e7=900)])
    assert c.arm(True) == "ACCEPTED"
    assert c.start_mission() == "ACCEPTED"
    _track(link, c, gcs, 0.1, 8.0)
    assert c.current == 1
    assert c.hold() == "ACCEPTED"
    assert link.telemetry.mission_current().mission_state == M.MISSION_STATE_PAUSED


def _fly_reading_heartbeats(link, commander, t0_s: float, t1_s: float, dt_s: float = 0.02) -> list:
    """Fly the setpoint exactly (as _track) and read each tick's heartbeat as pymavlink names
    its mode, with MISSION_CURRENT's state: the (phase, flightmode, mission_state) changes.
    The ground station's heartbeat once a second keeps the datalink failsafe away."""
    from pymavlink import mavutil

    seen, t = [], t0_s
    while t < t1_s:
        if round(t / dt_s) % round(1.0 / dt_s) == 0:
            commander.gcs_heartbeat(t)
        f = commander.navigator.sample(t)
        pos = (f.pos_zup_m[0], f.pos_zup_m[1], max(0.0, f.pos_zup_m[2]))
        vel = f.vel_zup_mps if f.pos_zup_m[2] > 0 else (0.0, 0.0, 0.0)
        commander.update(_state(pos, vel), t)
        link.core.last_state = _state(pos, vel)
        now = (str(commander.mode), mavutil.mode_string_v10(_heartbeat(link)[1]),
               link.telemetry.mission_current().mission_state)
        if not seen or seen[-1] != now:
            seen.append(now)
        t += dt_s
    return seen


def test_rtl_reads_rtl_through_its_descent_and_touchdown_then_the_mode_before():
    """GIVEN a vehicle in the air away from home, in HOLD, WHEN it returns THEN the heartbeat
    says RTL through the return, the descent (the LAND phase) and the touchdown, as PX4's
    nav_state stays AUTO_RTL, and disarmed the mode before it (PX4's UserModeIntention::
    onDisarm: AUTO_RTL prevents arming, so it is not kept); the fcu's log names the phase."""
    link, c = _vehicle()
    assert c.arm(True) == "ACCEPTED" and c.takeoff(2.0) == "ACCEPTED"
    _fly_reading_heartbeats(link, c, 0.1, 6.0)
    assert c.goto((3.0, 0.0, 2.0)) == "ACCEPTED"
    _fly_reading_heartbeats(link, c, 6.0, 12.0)
    assert c.rtl() == "ACCEPTED"
    seen = _fly_reading_heartbeats(link, c, 12.0, 40.0)
    assert [(phase, mode) for phase, mode, _ in seen] == [
        ("RTL", "RTL"), ("LAND", "RTL"), ("LANDED", "RTL"), ("DISARMED", "LOITER")]
    assert "mode RTL -> LAND (RTL descent)" in [v for k, v in c.events if k == "text"]


def test_a_mission_reads_mission_at_its_land_item_and_after_its_end():
    """GIVEN missions flown WHEN one lands by its NAV_LAND item, another ends in the air THEN
    the heartbeat says MISSION at the land item, after the touchdown and disarmed (ACTIVE, then
    COMPLETE: AUTO_MISSION does not prevent arming, so PX4 keeps it after disarming), and
    MISSION loitering at the end (COMPLETE), as PX4's navigator (mission.cpp: "Mission
    finished, loitering", nav_state AUTO_MISSION; the commander switches only a finished
    AUTO_TAKEOFF to AUTO_LOITER)."""
    link, c = _vehicle()
    gcs = Gcs(link)
    _upload(gcs, [_mission_item(0, M.MAV_CMD_NAV_TAKEOFF), _mission_item(1, M.MAV_CMD_NAV_WAYPOINT, north_e7=200),
                  _mission_item(2, M.MAV_CMD_NAV_LAND, north_e7=200, z=0.0)])
    assert c.arm(True) == "ACCEPTED" and c.start_mission() == "ACCEPTED"
    seen = _fly_reading_heartbeats(link, c, 0.1, 40.0)
    land = [s for s in seen if s[0] != "MISSION"]
    assert land == [("LAND", "MISSION", M.MISSION_STATE_ACTIVE), ("LANDED", "MISSION", M.MISSION_STATE_COMPLETE),
                    ("DISARMED", "MISSION", M.MISSION_STATE_COMPLETE)], seen
    link, c = _vehicle()
    gcs = Gcs(link)
    _upload(gcs, [_mission_item(0, M.MAV_CMD_NAV_TAKEOFF), _mission_item(1, M.MAV_CMD_NAV_WAYPOINT, north_e7=200)])
    assert c.arm(True) == "ACCEPTED" and c.start_mission() == "ACCEPTED"
    seen = _fly_reading_heartbeats(link, c, 0.1, 20.0)
    assert seen[-1] == ("HOLD", "MISSION", M.MISSION_STATE_COMPLETE), seen
    assert c.hold() == "ACCEPTED"  # then Hold asked for: AUTO.LOITER
    from pymavlink import mavutil

    assert mavutil.mode_string_v10(_heartbeat(link)[1]) == "LOITER"


# -- 3. PROTOCOL_VERSION -----------------------------------------------------------------
def _msg_ids(raw_frames) -> list[int]:
    return [int.from_bytes(b[7:10], "little") for b in raw_frames if b[0] == MAGIC_V2]


def _protocol_version(raw_frames) -> tuple | None:
    for b in raw_frames:
        if b[0] == MAGIC_V2 and int.from_bytes(b[7:10], "little") == MSG_ID_PROTOCOL_VERSION:
            payload = b[10:10 + b[1]].ljust(22, b"\0")
            return struct.unpack("<HHH8s8s", payload)
    return None


@pytest.mark.parametrize("how", ["command", "request_message"])
def test_protocol_version_is_answered_as_px4_answers_it(how):
    link, _ = _vehicle()
    gcs = Gcs(link)
    if how == "command":
        result, _ = gcs.command(M.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1)
    else:
        result, _ = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, MSG_ID_PROTOCOL_VERSION)
    assert result == M.MAV_RESULT_ACCEPTED
    assert _protocol_version(gcs.raw) == (200, 100, 200, bytes(8), bytes(8))


def test_the_protocol_version_frame_checks_out_with_crc_extra_217():
    """A MAVLink 2 decoder that knows the message (QGC, MAVSDK) accepts it: the X.25 CRC
    over the frame and CRC extra 217 matches."""
    from pymavlink.generator.mavcrc import x25crc

    link, _ = _vehicle()
    (raw,) = link.encode("PROTOCOL_VERSION")
    n = raw[1]
    crc = x25crc(raw[1:10 + n])
    crc.accumulate(bytes([217]))
    assert int.from_bytes(raw[10 + n:12 + n], "little") == crc.crc


# -- 4. VFR_HUD, ALTITUDE ----------------------------------------------------------------
def test_vfr_hud_and_altitude_read_the_state():
    """GIVEN the vehicle 3 m up flying 2 m/s north and climbing 0.5 m/s THEN VFR_HUD has
    ground = airspeed 2, climb 0.5, alt AMSL home + 3, throttle within 0..100 (0 disarmed);
    ALTITUDE relative 3."""
    link, c = _vehicle()
    link.core.last_state = _state((0.0, 0.0, 3.0), (2.0, 0.0, 0.5))
    gcs = Gcs(link)
    msgs = gcs.poll(0)
    (hud,) = [m for m in msgs if m.get_type() == "VFR_HUD"]
    assert hud.groundspeed == pytest.approx(2.0) and hud.airspeed == pytest.approx(2.0)
    assert hud.climb == pytest.approx(0.5)
    assert hud.alt == pytest.approx(DEFAULT_HOME[2] + 3.0)
    assert hud.heading == 0 and hud.throttle == 0  # disarmed
    (alt,) = [m for m in msgs if m.get_type() == "ALTITUDE"]
    assert alt.altitude_relative == pytest.approx(3.0) and alt.altitude_amsl == pytest.approx(DEFAULT_HOME[2] + 3)
    result, _ = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, 100_000)
    assert result == M.MAV_RESULT_ACCEPTED
    result, msgs = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_ALTITUDE)
    assert result == M.MAV_RESULT_ACCEPTED and any(m.get_type() == "ALTITUDE" for m in msgs)


# -- 5. parameters -----------------------------------------------------------------------
@pytest.mark.parametrize("pid", ["MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "RTL_RETURN_ALT", "MPC_XY_VEL_MAX"])
def test_the_parameters_qgc_and_mavsdk_read_are_there(pid):
    link, _ = _vehicle()
    msgs = Gcs(link).send(M.MAVLink_param_request_read_message(1, 1, pid.encode(), -1))
    assert [m.param_id for m in msgs if m.get_type() == "PARAM_VALUE"] == [pid]


def test_the_speed_limit_is_read_only():
    link, _ = _vehicle()
    msgs = Gcs(link).send(M.MAVLink_param_set_message(1, 1, b"MPC_XY_VEL_MAX", 5.0, M.MAV_PARAM_TYPE_REAL32))
    (value,) = [m.param_value for m in msgs if m.get_type() == "PARAM_VALUE"]
    assert value == pytest.approx(15.0)
    assert any("read-only" in m.text for m in msgs if m.get_type() == "STATUSTEXT")


def test_a_ground_link_without_a_vehicle_has_no_vehicle_limits():
    link = GroundLink(FlightCore(preset("practical")), Codec(1, 1))
    msgs = Gcs(link).send(M.MAVLink_param_request_read_message(1, 1, b"MPC_XY_VEL_MAX", -1))
    assert not [m for m in msgs if m.get_type() == "PARAM_VALUE"]


# -- 6. the geofence health bit ----------------------------------------------------------
def _sys_status(link):
    (raw,) = link.encode("SYS_STATUS")
    (m,) = Codec(255, 190).decode(raw)
    return m


def test_no_fence_is_healthy_not_present():
    """MAVProxy says "fence breach" when the health bit is clear, present or not."""
    link, c = _vehicle()
    m = _sys_status(link)
    bit = M.MAV_SYS_STATUS_GEOFENCE
    assert (m.onboard_control_sensors_present & bit, m.onboard_control_sensors_enabled & bit) == (0, 0)
    assert m.onboard_control_sensors_health & bit
    link.params.handle_param_set(M.MAVLink_param_set_message(1, 1, b"GF_MAX_HOR_DIST", 50.0, 9), GCS)
    m = _sys_status(link)
    assert m.onboard_control_sensors_present & bit and m.onboard_control_sensors_health & bit


# -- 7. QGroundControl's connect sequence ------------------------------------------------
# InitialConnectStateMachine: AUTOPILOT_VERSION, PROTOCOL_VERSION, ComponentInformationManager
# (COMPONENT_METADATA, then COMPONENT_INFORMATION), StandardModes (AVAILABLE_MODES), then
# parameters, mission, fence and rally (COMPONENT_METADATA 397, COMPONENT_INFORMATION 395 answered, AVAILABLE_MODES 435 by number:
# pymavlink 2.4 does not define them); older QGC: REQUEST_AUTOPILOT_CAPABILITIES,
# REQUEST_PROTOCOL_VERSION, GET_HOME_POSITION; a camera probe; MAVLink FTP for the params file.
QGC_REQUESTS = [
    ("request_message", M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION"),
    ("request_message", MSG_ID_PROTOCOL_VERSION, None),
    ("request_message", 397, 397),  # answered by id: pymavlink 2.4 decodes neither
    ("request_message", 395, 395),
    ("request_message", 435, None),
    ("request_message", M.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION"),
    ("command", M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, "AUTOPILOT_VERSION"),
    ("command", M.MAV_CMD_REQUEST_PROTOCOL_VERSION, None),
    ("command", M.MAV_CMD_GET_HOME_POSITION, "HOME_POSITION"),
    ("command", M.MAV_CMD_REQUEST_CAMERA_INFORMATION, None),
    ("command", M.MAV_CMD_REQUEST_FLIGHT_INFORMATION, None),
]


def test_qgc_connect_sequence_is_answered_within_the_same_poll():
    link, _ = _vehicle()
    gcs = Gcs(link)
    for kind, value, reply in QGC_REQUESTS:
        cmd, params = ((M.MAV_CMD_REQUEST_MESSAGE, (value,)) if kind == "request_message" else (value, ()))
        gcs.raw.clear()
        result, msgs = gcs.command(cmd, *params)
        assert result in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_DENIED), (kind, value)
        if value == MSG_ID_PROTOCOL_VERSION or value == M.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            assert result == M.MAV_RESULT_ACCEPTED and _protocol_version(gcs.raw) is not None
        elif isinstance(reply, int):  # the component metadata's pointer (fcu.links.ground.component_metadata)
            assert result == M.MAV_RESULT_ACCEPTED and reply in _msg_ids(gcs.raw), (kind, value)
        elif reply is not None:
            assert result == M.MAV_RESULT_ACCEPTED and any(m.get_type() == reply for m in msgs), (kind, value)
        else:
            assert result == M.MAV_RESULT_UNSUPPORTED, (kind, value)  # a definite refusal, at once
    msgs = gcs.send(M.MAVLink_param_request_list_message(1, 1))
    assert any(m.get_type() == "PARAM_VALUE" for m in msgs)
    for mtype in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
        msgs = gcs.send(M.MAVLink_mission_request_list_message(1, 1, mtype))
        assert [m.mission_type for m in msgs if m.get_type() == "MISSION_COUNT"] == [mtype]
    # a file that is not there (PX4's log directory): NAK FileNotFound at once (QGC gives up
    # on "File Not Found" without a retry; tests/unit/test_ground_ftp.py has the rest)
    path = b"/fs/microsd/log"
    ftp_open = (bytes([0, 0, 0, 4, len(path)]) + bytes(7) + path).ljust(251, b"\0")  # OpenFileRO
    msgs = gcs.send(M.MAVLink_file_transfer_protocol_message(0, 1, 1, list(ftp_open)))
    (ftp,) = [m for m in msgs if m.get_type() == "FILE_TRANSFER_PROTOCOL"]
    assert (ftp.payload[3], ftp.payload[4], ftp.payload[12]) == (129, 1, 10)  # NAK, FileNotFound
    assert ftp.payload[0] | ftp.payload[1] << 8 == 1  # the request's seq + 1
