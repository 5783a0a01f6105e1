"""ArduCopter's dialect of the ground link (fcu.links.ground.apm_modes, ardupilot), in process:
packed MAVLink in, decoded (with pymavlink's ardupilotmega dialect, as MAVProxy does) out."""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as A

from contract.codec import Codec  # first: it sets MAVLINK20 before pymavlink loads
from contract.codec import mavlink as M
from contract.frames import VehicleState
from fcu.config import preset
from fcu.flight import FlightCore
from fcu.links.ground import DEFAULT_HOME, VehicleLink
from fcu.links.ground.apm_modes import FLOWN, REFUSED, CopterMode, CopterModes, copter_base_mode
from fcu.vehicle import Commander
from fcu.vehicle.modes import Mode

C = CopterMode
LAT_E7, LON_E7 = round(DEFAULT_HOME[0] * 1e7), round(DEFAULT_HOME[1] * 1e7)


def _state(pos_zup_m=(0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(pos_zup_m, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


class Gcs:
    """A ground station talking to a link in ArduCopter's dialect."""

    def __init__(self) -> None:
        self.core = FlightCore(preset("practical"))
        self.c = Commander()
        self.c.update(_state(), 0.0)
        self.link = VehicleLink(self.core, Codec(1, 1), commander=self.c, autopilot="ardupilot")
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = A.MAVLink(None)
        self.t_us = 1000
        self.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def _decode(self, out) -> list:
        return [m for b, _ in out for m in (self.parser.parse_buffer(b) or [])]

    def send(self, msg) -> list:
        self.t_us += 1000
        return self._decode(self.link.datagram_received(msg.pack(self.mav), ("127.0.0.1", 14550), self.t_us))

    def command(self, cmd: int, *params: float) -> tuple[int, list[str]]:
        p = [*params, *[0.0] * (7 - len(params))]
        out = self.send(M.MAVLink_command_long_message(1, 1, cmd, 0, *p))
        acks = [m.result for m in out if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1, out
        return acks[0], [m.text for m in out if m.get_type() == "STATUSTEXT"]

    def set_mode(self, number: float) -> tuple[int, list[str]]:
        return self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)

    def poll(self, dt_us: int = 1_100_000) -> list:
        self.t_us += dt_us
        return self._decode(self.link.poll(self.t_us))

    def heartbeat(self):
        return [m for m in self.poll() if m.get_type() == "HEARTBEAT"][-1]

    def fly(self, pos_zup_m=(0.0, 0.0, 5.0)) -> None:
        """Armed in GUIDED, then in the air at ``pos_zup_m`` holding."""
        assert self.set_mode(C.GUIDED)[0] == M.MAV_RESULT_ACCEPTED
        assert self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == M.MAV_RESULT_ACCEPTED
        self.c.update(_state(pos_zup_m), 0.1)
        self.c.hold()
        assert not self.c.landed


@pytest.fixture
def gcs() -> Gcs:
    return Gcs()


# -- the table ---------------------------------------------------------------------------
def test_every_copter_mode_is_flown_or_refused_and_named_as_pymavlink_names_it():
    for mode in CopterMode:
        assert (mode in FLOWN) != (mode in REFUSED), mode
        assert mavutil.mode_mapping_acm[int(mode)] == mode.name
    assert FLOWN[C.GUIDED] == FLOWN[C.BRAKE] == Mode.HOLD and FLOWN[C.AUTO] == Mode.MISSION


def test_base_mode_is_arducopters():
    # GIVEN ArduCopter's base_mode: stabilize, manual input and custom mode always; guided in
    # the navigating modes; armed when armed; never auto
    f = M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert copter_base_mode(C.ALT_HOLD, False) == f
    assert copter_base_mode(C.GUIDED, True) == f | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED
    assert not copter_base_mode(C.AUTO, True) & M.MAV_MODE_FLAG_AUTO_ENABLED


def test_reported_mode_follows_the_vehicle_armed_and_stays_through_a_disarm():
    modes = CopterModes()
    modes.selected(C.BRAKE)
    assert modes.observe(Mode.HOLD, armed=True) == C.BRAKE  # BRAKE is flown as HOLD
    assert modes.observe(Mode.RTL, armed=True) == C.RTL  # the vehicle's own RTL (a failsafe)
    assert modes.observe(Mode.LAND, armed=True) == C.LAND
    assert modes.observe(Mode.HOLD, armed=False) == C.LAND  # disarmed: ArduCopter keeps its mode


# -- heartbeat, modes ------------------------------------------------------------------------
def test_heartbeat_says_arducopter_guided_and_armed(gcs):
    hb = gcs.heartbeat()
    assert (hb.autopilot, hb.type, hb.custom_mode) == (M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_QUADROTOR, 4)
    assert hb.system_status == M.MAV_STATE_STANDBY and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert mavutil.mode_string_v10(hb) == "GUIDED"
    gcs.fly()
    hb = gcs.heartbeat()
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == M.MAV_STATE_ACTIVE


@pytest.mark.parametrize(("number", "text"), [(99, "No such mode 99"), (math.nan, "No such mode NaN"),
                                              (12, "No such mode 12"), (0, "STABILIZE refused"),
                                              (7, "CIRCLE refused")])
def test_a_mode_not_flown_is_failed_with_a_statustext(gcs, number, text):
    result, texts = gcs.set_mode(number)
    assert result == M.MAV_RESULT_FAILED
    assert any(text in t for t in texts), texts
    assert gcs.heartbeat().custom_mode == C.GUIDED  # unchanged


def test_do_set_mode_without_the_custom_flag_is_unsupported(gcs):
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 0, C.LAND)[0] == M.MAV_RESULT_UNSUPPORTED


def test_set_mode_is_acknowledged_as_arducopter_does_and_selects_the_copter_mode(gcs):
    gcs.fly()
    out = gcs.send(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, C.BRAKE))
    ack = [m for m in out if m.get_type() == "COMMAND_ACK"][0]
    assert (ack.command, ack.result) == (M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_ACCEPTED)  # 11, ArduPilot's
    assert gcs.heartbeat().custom_mode == C.BRAKE and gcs.c.nav_state == Mode.HOLD
    assert gcs.set_mode(C.RTL)[0] == M.MAV_RESULT_ACCEPTED
    assert gcs.c.mode == Mode.RTL and gcs.heartbeat().custom_mode == C.RTL


def test_arming_in_a_mode_arducopter_cannot_arm_in_is_failed(gcs):
    # GIVEN a vehicle on the ground, disarmed in LAND (as after a landing)
    gcs.link.copter_modes.selected(C.LAND)
    assert gcs.heartbeat().custom_mode == C.LAND
    # WHEN it is armed THEN FAILED, and why; in GUIDED it arms
    result, texts = gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert result == M.MAV_RESULT_FAILED and any("Mode not armable" in t for t in texts)
    assert gcs.set_mode(C.GUIDED)[0] == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == M.MAV_RESULT_ACCEPTED


# -- take-off ------------------------------------------------------------------------------
def test_takeoff_is_above_home_armed_on_the_ground_in_guided(gcs):
    # disarmed: FAILED
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)[0] == M.MAV_RESULT_FAILED
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == M.MAV_RESULT_ACCEPTED
    # NaN, or below where it is: FAILED with a text, nothing flown
    result, texts = gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan)
    assert result == M.MAV_RESULT_FAILED and texts
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, -1)[0] == M.MAV_RESULT_FAILED
    assert gcs.c.mode == Mode.IDLE
    # 5 m: relative to home (ArduCopter's param7), not AMSL
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)[0] == M.MAV_RESULT_ACCEPTED
    assert gcs.c.mode == Mode.TAKEOFF
    nav = gcs.c.navigator
    goal = nav.pending[0] if nav.pending is not None else nav.segment.p1
    assert goal[2] == pytest.approx(5.0)
    assert gcs.heartbeat().custom_mode == C.GUIDED  # the take-off is GUIDED's


def test_takeoff_outside_guided_is_failed(gcs):
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == M.MAV_RESULT_ACCEPTED
    gcs.link.copter_modes.selected(C.LOITER)  # as if LOITER had been selected
    result, texts = gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)
    assert result == M.MAV_RESULT_FAILED and any("GUIDED" in t for t in texts)


# -- GUIDED targets --------------------------------------------------------------------------
def _global_target(lat_e7: int, alt_m: float, mask: int = 0x0FF8):
    return M.MAVLink_set_position_target_global_int_message(0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask,
                                                            lat_e7, LON_E7, alt_m, 0, 0, 0, 0, 0, 0, 0, 0)


def test_global_target_is_flown_in_guided_only(gcs):
    gcs.fly()
    north_e7 = LAT_E7 + round(10.0 / 111_195.0 * 1e7)  # about 10 m north
    gcs.send(_global_target(north_e7, 7.0))
    goal = gcs.c.navigator.pending[0] if gcs.c.navigator.pending else gcs.c.navigator.segment.p1
    assert goal[0] == pytest.approx(10.0, abs=0.1) and goal[2] == pytest.approx(7.0, abs=1e-3)  # zup, above home
    assert gcs.heartbeat().custom_mode == C.GUIDED
    # in BRAKE the target is ignored, and the vehicle says so
    assert gcs.set_mode(C.BRAKE)[0] == M.MAV_RESULT_ACCEPTED
    before = gcs.c.navigator.segment
    texts = [m.text for m in gcs.send(_global_target(LAT_E7, 3.0)) if m.get_type() == "STATUSTEXT"]
    assert any("not GUIDED" in t for t in texts) and gcs.c.navigator.segment is before


def test_local_target_is_down_from_home_and_nan_is_refused(gcs):
    gcs.fly()
    msg = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FF8, 2.0, 3.0, -4.0,
                                                          0, 0, 0, 0, 0, 0, 0, 0)
    gcs.send(msg)
    goal = gcs.c.navigator.pending[0] if gcs.c.navigator.pending else gcs.c.navigator.segment.p1
    assert goal == pytest.approx((2.0, -3.0, 4.0))  # zup: north, west, up
    bad = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FF8, math.nan, 0, -4,
                                                          0, 0, 0, 0, 0, 0, 0, 0)
    texts = [m.text for m in gcs.send(bad) if m.get_type() == "STATUSTEXT"]
    assert any("non-finite" in t for t in texts)


def test_a_velocity_target_in_guided_flies_offboard_and_still_reports_guided(gcs):
    gcs.fly()
    msg = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FC7, 0, 0, 0,
                                                          1.0, 0, 0, 0, 0, 0, 0, 0)
    gcs.send(msg)
    assert gcs.c.mode == Mode.OFFBOARD and gcs.heartbeat().custom_mode == C.GUIDED


# -- mission ---------------------------------------------------------------------------------
def _upload(gcs, items) -> int:
    out = gcs.send(M.MAVLink_mission_count_message(1, 1, len(items), 0))
    for seq, (frame, cmd, p, x, y, z) in enumerate(items):
        assert any(m.get_type() == "MISSION_REQUEST_INT" and m.seq == seq for m in out), out
        out = gcs.send(M.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, *p, x, y, z, 0))
    return [m.type for m in out if m.get_type() == "MISSION_ACK"][-1]


REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MISSION = [(M.MAV_FRAME_GLOBAL, 16, (0, 0, 0, 0), 0, 0, 0),  # home: never flown (lat/lon 0 too)
           (REL, 22, (0, 0, 0, 0), 0, 0, 5.0),  # take off where it is
           (REL, 16, (0, 0, 0, 0), LAT_E7 + 500, LON_E7, 5.0),
           (REL, 211, (1, 1, 0, 0), 0, 0, 0.0)]


def test_mission_item_0_is_home_on_upload_and_download(gcs):
    assert _upload(gcs, MISSION) == M.MAV_MISSION_ACCEPTED
    assert [it.command for it in gcs.c.mission] == [22, 16, 211]
    assert gcs.c.mission[0].pos_zup_m[2] == pytest.approx(5.0)  # the take-off's height above home
    count = [m for m in gcs.send(M.MAVLink_mission_request_list_message(1, 1, 0)) if m.get_type() == "MISSION_COUNT"]
    assert count[0].count == 4
    home = [m for m in gcs.send(M.MAVLink_mission_request_int_message(1, 1, 0, 0)) if m.get_type() == "MISSION_ITEM_INT"]
    assert (home[0].seq, home[0].frame, home[0].x) == (0, M.MAV_FRAME_GLOBAL, LAT_E7)
    item = [m for m in gcs.send(M.MAVLink_mission_request_int_message(1, 1, 2, 0)) if m.get_type() == "MISSION_ITEM_INT"]
    assert (item[0].seq, item[0].command) == (2, 16)
    # DO_SET_MISSION_CURRENT in ArduPilot's numbering: 0 (home) FAILED, 2 the vehicle's item 1
    assert gcs.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 0)[0] == M.MAV_RESULT_FAILED
    assert gcs.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 2)[0] == M.MAV_RESULT_ACCEPTED
    assert gcs.c.current == 1
    current = [m for m in gcs.poll() if m.get_type() == "MISSION_CURRENT"][-1]
    assert (current.seq, current.total) == (2, 3)  # total without home (MAVLink's MISSION_CURRENT)


def test_auto_flies_the_mission_and_reports_items_in_arduPilots_numbering(gcs):
    assert _upload(gcs, MISSION) == M.MAV_MISSION_ACCEPTED
    gcs.fly((0.0, 0.0, 5.0))
    assert gcs.set_mode(C.AUTO)[0] == M.MAV_RESULT_ACCEPTED
    assert gcs.c.mode == Mode.MISSION and gcs.heartbeat().custom_mode == C.AUTO
    gcs.c.mission_runner.advance(gcs.c)  # item 0 of the vehicle's (ArduPilot's 1) reached
    reached = [m.seq for m in gcs.poll() if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [1]


# -- streams and ArduPilot's messages -------------------------------------------------------
def test_request_data_stream_sets_arduPilots_groups(gcs):
    streams = gcs.link.streams
    gcs.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_EXTRA1, 2, 1))
    assert streams.period_us["ATTITUDE"] == 500_000
    gcs.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_ALL, 4, 1))
    assert {streams.period_us[n] for n in ("ATTITUDE", "VFR_HUD", "SYS_STATUS", "EKF_STATUS_REPORT",
                                           "GLOBAL_POSITION_INT")} == {250_000}
    gcs.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_POSITION, 4, 0))
    assert streams.period_us["LOCAL_POSITION_NED"] == 0
    gcs.send(M.MAVLink_request_data_stream_message(1, 1, 99, 4, 1))  # no such group: ignored, no raise
    assert streams.period_us["HEARTBEAT"] == 1_000_000  # never in a group


def test_ekf_status_autopilot_version_and_system_time(gcs):
    gcs.core.last_state = _state()
    out = {}
    for msg_id in (A.MAVLINK_MSG_ID_EKF_STATUS_REPORT, M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION):
        got = gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0))
        out.update({m.get_type(): m for m in got})
        assert out["COMMAND_ACK"].result == M.MAV_RESULT_ACCEPTED
    assert out["EKF_STATUS_REPORT"].flags & A.EKF_POS_HORIZ_ABS and not out["EKF_STATUS_REPORT"].flags & (
        A.EKF_UNINITIALIZED | A.EKF_CONST_POS_MODE)
    caps = out["AUTOPILOT_VERSION"].capabilities
    assert caps & M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT and caps & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert out["SYSTEM_TIME"].time_boot_ms == gcs.t_us // 1000 - 1  # sim time of the request


def test_px4_dialect_has_no_arducopter_messages():
    core = FlightCore(preset("practical"))
    link = VehicleLink(core, Codec(1, 1), commander=Commander())
    assert "EKF_STATUS_REPORT" not in link.streams.period_us and link.copter_modes is None
    assert "REQUEST_DATA_STREAM" not in link.handlers


# -- parameters ------------------------------------------------------------------------------
def _param(out, pid: str) -> float:
    values = [m.param_value for m in out if m.get_type() == "PARAM_VALUE" and m.param_id == pid]
    assert values, out
    return values[-1]


def test_arducopter_parameter_names_in_its_units_beside_the_px4_ones(gcs):
    # GIVEN the cruise speed as MPC_XY_CRUISE (m/s): WPNAV_SPEED is the same field in cm/s
    read = gcs.send(M.MAVLink_param_request_read_message(1, 1, b"WPNAV_SPEED", -1))
    assert _param(read, "WPNAV_SPEED") == pytest.approx(gcs.c.cfg.speed_mps * 100.0)
    # WHEN set by its ArduPilot name THEN the vehicle flies it, and the PX4 name says so too
    assert _param(gcs.send(M.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 350.0, 9)), "WPNAV_SPEED") == 350.0
    assert gcs.c.cfg.speed_mps == pytest.approx(3.5)
    assert _param(gcs.send(M.MAVLink_param_request_read_message(1, 1, b"MPC_XY_CRUISE", -1)),
                  "MPC_XY_CRUISE") == pytest.approx(3.5)
    # out of range: refused with a STATUSTEXT, the value kept
    out = gcs.send(M.MAVLink_param_set_message(1, 1, b"RTL_ALT", 1e7, 9))
    assert any("RTL_ALT" in m.text for m in out if m.get_type() == "STATUSTEXT")
    assert _param(out, "RTL_ALT") == pytest.approx(gcs.c.cfg.rtl_alt_m * 100.0)


def test_px4_dialect_has_no_arducopter_parameter_names():
    core = FlightCore(preset("practical"))
    link = VehicleLink(core, Codec(1, 1), commander=Commander())
    assert not any(s.id == "WPNAV_SPEED" for s in link.params.specs)


def test_a_guided_waypoint_is_flown_in_guided_and_not_stored(gcs):
    gcs.fly()
    north_e7 = LAT_E7 + round(10.0 / 111_195.0 * 1e7)
    out = gcs.send(M.MAVLink_mission_item_int_message(1, 1, 0, REL, 16, 2, 0, 0, 0, 0, 0, north_e7, LON_E7, 6.0, 0))
    assert [m.type for m in out if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_ACCEPTED]
    goal = gcs.c.navigator.pending[0] if gcs.c.navigator.pending else gcs.c.navigator.segment.p1
    assert goal[0] == pytest.approx(10.0, abs=0.1) and goal[2] == pytest.approx(6.0, abs=1e-3)
    assert gcs.c.mission == []
    bad = M.MAVLink_mission_item_int_message(1, 1, 0, REL, 16, 2, 0, 0, 0, 0, 0, north_e7, LON_E7, math.nan, 0)
    assert [m.type for m in gcs.send(bad) if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_ERROR]


def test_reposition_outside_guided_needs_the_change_mode_flag(gcs):
    # GIVEN a vehicle holding in BRAKE, 5 m up
    gcs.fly()
    assert gcs.set_mode(C.BRAKE)[0] == M.MAV_RESULT_ACCEPTED

    def reposition(flags: int) -> int:
        msg = M.MAVLink_command_int_message(1, 1, REL, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, flags, 0, math.nan,
                                            LAT_E7 + 500, LON_E7, 6.0)
        return [m.result for m in gcs.send(msg) if m.get_type() == "COMMAND_ACK"][0]

    # WHEN asked without MAV_DO_REPOSITION_FLAGS_CHANGE_MODE THEN DENIED; with it (MAVProxy's
    # `guided LAT LON ALT`) ACCEPTED, and the vehicle is in GUIDED
    assert reposition(0) == M.MAV_RESULT_DENIED
    assert reposition(M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) == M.MAV_RESULT_ACCEPTED
    assert gcs.heartbeat().custom_mode == C.GUIDED


def test_the_parameter_metadata_describes_arducopters_names_too():
    """The component metadata (fcu.links.ground.component_metadata) of an ArduCopter link:
    every parameter it serves, ArduCopter's names with their units and the doc of ours."""
    import json

    from fcu.links.ground.component_metadata import PARAMETER_PATH

    g = Gcs()
    entries = {e["name"]: e for e in json.loads(g.link.metadata.files[PARAMETER_PATH])["parameters"]}
    assert set(entries) == {s.id for s in g.link.params.specs}
    wp = entries["WPNAV_SPEED"]
    assert wp["units"] == "cm/s" and "ArduCopter's name for" in wp["longDesc"]
