"""PX4's modes: the one table, select_mode, refusals, DO_LAND_START, OFFBOARD and HOLD on
the ground, and mode changes by DO_SET_MODE and SET_MODE through the ground link."""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

from contract.codec import Codec
from contract.codec import mavlink as M
from contract.frames import VehicleState
from fcu.config import preset
from fcu.flight import FlightCore
from fcu.links.ground import VehicleLink
from fcu.links.ground.commands import mode_from_request
from fcu.vehicle import IDLE, LAND, MISSION, NAV_WAYPOINT, OFFBOARD, Commander, MissionItem, Mode
from fcu.vehicle.manual import Sticks
from fcu.vehicle.modes import px4_custom_mode, px4_main_sub

DO_LAND_START = 189


def _state(pos=(0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(pos, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _texts(c: Commander) -> list[str]:
    return [v for k, v in c.events if k == "text"]


def _in_air(c: Commander, pos=(0.0, 0.0, 2.0)) -> None:
    c.update(_state((pos[0], pos[1], 0.0)), 0.0)
    assert c.arm(True) == "ACCEPTED"
    c.update(_state(pos), 0.1)
    assert c.takeoff(pos[2]) == "ACCEPTED"
    c.update(_state(pos), 0.2)
    assert not c.landed


@pytest.mark.parametrize("mode", [Mode.MANUAL, Mode.STABILIZED, Mode.ACRO])
def test_attitude_only_modes_are_refused_with_a_reason(mode):
    c = Commander()
    _in_air(c)
    before = c.mode
    assert c.select_mode(mode) == "DENIED"
    assert c.mode == before
    assert any("refused" in t and "positions" in t for t in _texts(c))


def test_every_pymavlink_px4_mode_name_selects_the_mode_of_its_name():
    """What pymavlink's set_mode('NAME') / MAVProxy's ``mode NAME`` send under MAV_AUTOPILOT_PX4."""
    expect = {"MANUAL": Mode.MANUAL, "STABILIZED": Mode.STABILIZED, "ACRO": Mode.ACRO, "ALTCTL": Mode.ALTCTL,
              "POSCTL": Mode.POSCTL, "LOITER": Mode.HOLD, "MISSION": Mode.MISSION, "RTL": Mode.RTL,
              "LAND": Mode.LAND, "OFFBOARD": Mode.OFFBOARD, "TAKEOFF": Mode.TAKEOFF}
    for name, mode in expect.items():
        assert mode_from_request(*mavutil.px4_map[name]) == mode, name
    # without the custom flag, base_mode alone as PX4's commander (pymavlink set_mode_manual)
    assert mode_from_request(M.MAV_MODE_MANUAL_ARMED, 0, 0) == Mode.MANUAL
    assert mode_from_request(M.MAV_MODE_AUTO_ARMED, 0, 0) == Mode.MISSION
    assert mode_from_request(M.MAV_MODE_GUIDED_ARMED, 0, 0) == Mode.POSCTL
    assert mode_from_request(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 0) == Mode.MISSION
    assert mode_from_request(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9, 0) is None


def test_do_land_start_continues_the_mission_from_its_landing_sequence():
    c = Commander()
    _in_air(c)
    c.mission = [MissionItem(0, NAV_WAYPOINT, (5.0, 0.0, 2.0), (0.0, 0.0, 0.0, math.nan)),
                 MissionItem(1, DO_LAND_START, None, (0.0, 0.0, 0.0, 0.0)),
                 MissionItem(2, NAV_WAYPOINT, (1.0, 1.0, 2.0), (0.0, 0.0, 0.0, math.nan))]
    assert c.land_start() == "ACCEPTED"
    assert c.mode == MISSION and c.current == 2
    goal = c.navigator.pending[0] if c.navigator.pending is not None else c.navigator.segment.p1  # straight there, or stop first
    assert goal == pytest.approx((1.0, 1.0, 2.0))


def test_do_land_start_without_a_landing_sequence_lands_here():
    c = Commander()
    _in_air(c, (3.0, 0.0, 2.0))
    assert c.land_start() == "ACCEPTED"
    assert c.mode == LAND
    assert c.navigator.segment.p1[:2] == pytest.approx((3.0, 0.0), abs=1e-6)
    c2 = Commander()
    c2.update(_state(), 0.0)
    assert c2.land_start() == "DENIED"  # on the ground


def test_offboard_on_the_ground_once_setpoints_stream_then_flies_them():
    """MAVSDK's offboard_position_ned: arm, a setpoint, offboard.start(), setpoints that climb."""
    c = Commander()
    c.update(_state(), 0.0)
    assert c.arm(True) == "ACCEPTED" and c.mode == IDLE
    assert c.start_offboard() == "TEMPORARILY_REJECTED"  # no setpoints yet
    c.offboard_setpoint((0.0, 0.0, 0.0), 0.0)
    assert c.start_offboard() == "ACCEPTED" and c.mode == OFFBOARD
    # as PX4, the take-off waits for the spool-up (COM_SPOOLUP_TIME) and the ramp (MPC_TKO_RAMP_T)
    assert c.takeoff_held and c.motor_override() == (0.0,) * 4
    c.offboard_setpoint((0.0, 0.0, 5.0), 0.0)
    assert c.navigator.segment.p1 == pytest.approx((0.0, 0.0, 5.0))
    for k in range(1, 42):  # the stream goes on, every 0.1 s
        c.offboard_setpoint((0.0, 0.0, 5.0), 0.0)
        c.update(_state(), 0.1 * k)
    assert c.mode == OFFBOARD and not c.takeoff_held and c.motor_override() is None  # the controller flies
    # disarmed: accepted, flown on arming
    d = Commander()
    d.update(_state(), 0.0)
    d.offboard_setpoint((0.0, 0.0, 1.0), 0.0)
    assert d.select_mode(Mode.OFFBOARD) == "ACCEPTED" and not d.armed
    assert d.arm(True) == "ACCEPTED" and d.mode == OFFBOARD


def test_hold_on_the_ground_is_accepted_and_stays_landed():
    c = Commander()
    c.update(_state(), 0.0)
    assert c.select_mode(Mode.HOLD) == "ACCEPTED" and not c.armed
    assert c.arm(True) == "ACCEPTED"
    assert c.select_mode(Mode.HOLD) == "ACCEPTED"
    c.update(_state(), 0.5 + c.cfg.spoolup_s)  # spooled up
    assert c.mode == IDLE and c.landed and c.motor_override() == (c.cfg.idle_thrust_n,) * 4
    assert px4_main_sub(px4_custom_mode(c.nav_state)) == (4, 3)  # AUTO.LOITER, as PX4 on the ground


@pytest.mark.parametrize("mode", [Mode.POSCTL, Mode.ALTCTL])
def test_stick_modes_on_the_ground_idle_until_the_throttle_asks_for_a_takeoff(mode):
    """As PX4: selectable disarmed and armed on the ground (with manual control); the motors
    idle until the throttle passes 65 % (FlightTaskManualAltitude::_checkTakeoff), not at the
    deadzone's edge; the heartbeat says the stick mode all along."""
    c = Commander()
    c.update(_state(), 0.0)
    assert c.select_mode(mode) == "TEMPORARILY_REJECTED"  # no MANUAL_CONTROL yet
    assert any("no manual control" in t for t in _texts(c))
    c.manual_control(Sticks(), (255, 190))
    assert c.select_mode(mode) == "ACCEPTED" and c.nav_state == mode and not c.armed
    assert c.arm(True) == "ACCEPTED" and c.mode == IDLE and c.nav_state == mode
    c.manual_control(Sticks(throttle=0.6), (255, 190), None)  # above centre + MPC_HOLD_DZ, below 65 %
    spooled = c.cfg.spoolup_s + 0.5
    c.update(_state(), spooled)
    assert c.mode == IDLE and c.motor_override() == (c.cfg.idle_thrust_n,) * 4
    c.manual_control(Sticks(throttle=0.7), (255, 190))
    c.update(_state(), spooled + 0.1)
    assert c.mode == mode and c.takeoff_held  # the take-off ramp (MPC_TKO_RAMP_T), on the ground
    c.manual_control(Sticks(throttle=0.7), (255, 190))
    c.update(_state(), spooled + 0.2)  # the ramp starts at the first tick after the request
    c.manual_control(Sticks(throttle=0.7), (255, 190))
    c.update(_state(), spooled + 0.3)
    assert c.takeoff_ramp() == pytest.approx(0.1 / c.cfg.takeoff_ramp_s)
    for k in range(2, 32):
        c.manual_control(Sticks(throttle=0.7), (255, 190))
        c.update(_state(), spooled + 0.2 + 0.1 * k)
    assert c.mode == mode and c.motor_override() is None and c.takeoff_ramp() is None  # the controller flies the climb
    # armed on the ground in HOLD, then POSCTL: the same
    d = Commander()
    d.update(_state(), 0.0)
    d.manual_control(Sticks(), (255, 190))
    assert d.arm(True) == "ACCEPTED" and d.select_mode(mode) == "ACCEPTED"
    assert d.mode == IDLE and d.nav_state == mode


def test_rtl_in_the_air_is_rtl():
    c = Commander()
    _in_air(c, (2.0, 2.0, 2.0))
    assert c.select_mode(Mode.RTL) == "ACCEPTED" and c.mode == Mode.RTL


class _Gcs:
    def __init__(self, link) -> None:
        self.link = link
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = Codec(255, 190)
        self.t_us = 1000

    def send(self, msg) -> list:
        self.t_us += 1000
        out = self.link.datagram_received(msg.pack(self.mav), ("127.0.0.1", 14550), self.t_us)
        return [m for b, _ in out for m in self.parser.decode(b)]


def _link():
    core = FlightCore(preset("practical"))
    c = Commander()
    _in_air(c)
    return _Gcs(VehicleLink(core, Codec(1, 1), commander=c)), c


def test_set_mode_message_is_answered_with_a_do_set_mode_ack():
    gcs, c = _link()
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    out = gcs.send(M.MAVLink_set_mode_message(1, base, px4_custom_mode(Mode.MANUAL)))
    acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
    assert [(a.command, a.result) for a in acks] == [(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_DENIED)]
    # the why goes with the ACK, not at the next poll
    assert any("MANUAL refused" in m.text for m in out if m.get_type() == "STATUSTEXT")
    # POSCTL needs sticks first: MANUAL_CONTROL, then SET_MODE
    out = gcs.send(M.MAVLink_set_mode_message(1, base, px4_custom_mode(Mode.POSCTL)))
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [M.MAV_RESULT_TEMPORARILY_REJECTED]
    gcs.send(M.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0))
    assert c.sticks.sticks == Sticks()
    out = gcs.send(M.MAVLink_set_mode_message(1, base, px4_custom_mode(Mode.POSCTL)))
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [M.MAV_RESULT_ACCEPTED]
    assert c.mode == Mode.POSCTL


def test_do_set_mode_and_do_land_start_commands():
    gcs, c = _link()
    out = gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, *mavutil.px4_map["RTL"],
                                                  0, 0, 0, 0))
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [M.MAV_RESULT_ACCEPTED]
    assert c.mode == Mode.RTL
    out = gcs.send(M.MAVLink_command_long_message(1, 0, M.MAV_CMD_DO_LAND_START, 0, 0, 0, 0, 0, 0, 0, 0))
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [M.MAV_RESULT_ACCEPTED]
    assert c.mode == Mode.LAND
