"""``quadsitl fcu --autopilot ardupilot`` (issue 22, item 2) against real clients, as an
ArduCopter SITL user drives them, on one vehicle for the module (sim at --speed 0):

1. MAVProxy (its own process, commands on stdin): the vehicle is found as ArduCopter (Copter
   mode names), ``wp load`` of an ArduPilot waypoint file (item 0 home, relative altitudes,
   the gripper grabbing and releasing), ``mode GUIDED``, ``arm throttle``, ``takeoff 5``,
   ``mode AUTO`` flies the mission, ``rtl``, ``mode LAND``, ``disarm``; bad mode numbers are
   refused with a STATUSTEXT.
2. pymavlink: ``mode_mapping()`` is ArduCopter's, ``set_mode_apm('GUIDED')`` and
   ``flightmode``; then a plain ArduPilot-style script: GUIDED, arm, NAV_TAKEOFF to 5 m above
   home, a goto by SET_POSITION_TARGET_GLOBAL_INT (relative altitude), LAND, disarmed.
"""

from __future__ import annotations

import re
import time

import pytest
from pymavlink import mavutil

from contract.urls import GCS_PORT_LINE
from gcs_tools.ground.mission_client import download, load_wpl, upload
from gcs_tools.launch.stack import Stack

from .conftest import scenario_file
from .test_mavproxy import MavproxyConsole

HOME_LAT, HOME_LON = 47.397742, 8.545594
# ArduPilot's waypoint file: item 0 is home (never flown), then relative altitudes (frame 3):
# take off to 5 m, 6 m north, grab the payload, 6 m east, release it, back over home
WAYPOINTS = f"""QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t{HOME_LAT}\t{HOME_LON}\t488\t1
1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t5\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.397796\t{HOME_LON}\t5\t1
3\t0\t3\t211\t1\t1\t0\t0\t0\t0\t0\t1
4\t0\t3\t16\t0\t0\t0\t0\t47.397796\t8.545674\t5\t1
5\t0\t3\t211\t1\t0\t0\t0\t0\t0\t0\t1
6\t0\t3\t16\t0\t0\t0\t0\t{HOME_LAT}\t8.545674\t5\t1
"""


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    """One fcu speaking ArduCopter's dialect and its sim, for the module: (fcu, ground port)."""
    tmp = tmp_path_factory.mktemp("ardupilot")
    scenario = scenario_file(tmp, "demo", duration_s=3600.0)  # the vehicle outlives the sessions
    with Stack(echo=False, interrupt=True) as stack:
        fcu, sim_port, _ = stack.start_fcu(scenario, ("--reference", "ground", "--autopilot", "ardupilot",
                                                      "--gcs-bind", "udp:127.0.0.1:0", "--gcs", "udp:127.0.0.1:9",
                                                      "--no-zenoh"))
        m = fcu.wait_line(GCS_PORT_LINE, 10.0)
        assert m, fcu.lines
        stack.start_cli("sim", "sim", "--scenario", scenario, "--fcu", f"udp:127.0.0.1:{sim_port}", "--speed", "0",
                        "--no-zenoh")
        try:
            yield fcu, int(m.group(2)), tmp
        finally:
            (tmp / "fcu.out").write_text("\n".join(fcu.lines))  # kept for a failure's reader


def test_mavproxy_guided_takeoff_auto_mission_with_gripper_rtl_land(vehicle):
    fcu, port, tmp = vehicle
    (tmp / "m.waypoints").write_text(WAYPOINTS)
    mp = MavproxyConsole(port, tmp, fcu)
    do, wait = mp.do, mp.wait
    try:
        assert mp.wait_line(re.compile(r"Detected vehicle 1:1"), 30.0), mp.lines

        # GIVEN the vehicle on the ground: MAVProxy lists ArduCopter's modes, by their names
        listed = do("mode", r"Available modes:\s+(.*)").group(1).replace(" ", "").split(",")
        assert {"GUIDED", "AUTO", "LOITER", "RTL", "LAND", "BRAKE"} <= set(listed), listed
        # a mode this vehicle does not fly, and a number ArduCopter has no mode for: FAILED, and why
        since = len(mp.lines)
        do("mode STABILIZE", r"Got COMMAND_ACK: DO_SET_MODE: FAILED")
        wait(r"STABILIZE refused", since, 10.0)
        do("mode 12", r"Got COMMAND_ACK: DO_SET_MODE: FAILED")
        wait(r"No such mode 12", since, 10.0)
        do("wp load m.waypoints", r"Sent all 7 waypoints", 30.0)
        got = do("wp list", r"Saved (\d+) waypoints", 30.0)
        assert int(got.group(1)) == 7

        # WHEN flown as ArduCopter is: GUIDED, arm, take off 5 m above home
        do("mode GUIDED", r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        do("arm throttle", r"ARMED")
        do("takeoff 5", r"Got COMMAND_ACK: NAV_TAKEOFF: ACCEPTED")
        assert fcu.wait_line(re.compile(r"mode TAKEOFF -> HOLD"), 60.0), fcu.lines[-10:]
        # THEN AUTO flies the mission after home, the gripper grabbing and releasing
        since = len(mp.lines)
        do("mode AUTO", r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        wait(r"Mode AUTO|AUTO>", since, 10.0)
        assert fcu.wait_line(re.compile(r"gripper: grab"), 60.0), fcu.lines[-10:]
        assert fcu.wait_line(re.compile(r"gripper: release"), 60.0), fcu.lines[-10:]
        wait(r"^waypoint 6", since, 60.0)  # MISSION_CURRENT in ArduPilot's numbering: the last item
        wait(r"AP: mission complete", since, 60.0)
        # rtl in the air, then LAND on the way, then disarm on the ground
        since = len(mp.lines)
        do("rtl", r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        wait(r"Mode RTL|RTL>", since, 10.0)
        do("mode LAND", r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        wait(r"Mode LAND|LAND>", since, 10.0)
        assert fcu.wait_line(re.compile(r"mode LAND -> LANDED"), 60.0), fcu.lines[-10:]
        do("disarm", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        wait(r"^DISARMED", since, 20.0)  # MAVProxy saw the heartbeat disarmed
        mp.end_input()  # end of input: MAVProxy quits
    finally:
        mp.stop()
        (tmp / "mavproxy.out").write_text("\n".join(mp.lines))  # kept for a failure's reader
    assert fcu.proc.poll() is None
    assert not any("Mode(" in line for line in mp.lines)  # every mode had its Copter name
    modes = [line.removeprefix("fcu: mode ") for line in fcu.lines if line.startswith("fcu: mode ")]
    assert modes[:4] == ["DISARMED -> IDLE", "IDLE -> TAKEOFF", "TAKEOFF -> HOLD", "HOLD -> MISSION"], modes
    assert "HOLD -> RTL" in modes or "MISSION -> RTL" in modes, modes
    assert modes[-2:] == ["LAND -> LANDED", "LANDED -> DISARMED"], modes


def _wait(conn, kinds, cond, timeout_s: float):
    """The first message of ``kinds`` meeting ``cond``; a GCS heartbeat every second meanwhile
    (as any ground station sends it: the vehicle's datalink-loss failsafe listens)."""
    end, beat = time.monotonic() + timeout_s, 0.0
    while time.monotonic() < end:
        if time.monotonic() >= beat:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            beat = time.monotonic() + 1.0
        msg = conn.recv_match(type=kinds, blocking=True, timeout=0.2)
        if msg is not None and msg.get_srcSystem() == conn.target_system and cond(msg):
            return msg
    return None


def _ack(conn, command: int, timeout_s: float = 5.0) -> int | None:
    msg = _wait(conn, ["COMMAND_ACK"], lambda m: m.command == command, timeout_s)
    return None if msg is None else msg.result


def test_pymavlink_modes_and_a_plain_ardupilot_script_flies_guided(vehicle):
    fcu, port, tmp = vehicle
    (tmp / "p.waypoints").write_text(WAYPOINTS)
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    try:
        conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = conn.wait_heartbeat(timeout=10)
        assert hb is not None and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        # GIVEN pymavlink's own view of an ArduCopter: its mode table, set_mode_apm, flightmode
        assert conn.mode_mapping() == mavutil.mode_mapping_byname(mavutil.mavlink.MAV_TYPE_QUADROTOR)
        conn.set_mode_apm("GUIDED")
        assert _ack(conn, mavutil.mavlink.MAV_CMD_DO_SET_MODE) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        assert _wait(conn, ["HEARTBEAT"], lambda m: conn.flightmode == "GUIDED", 5.0)
        # the ground tools' mission client puts ArduPilot's home item first, and takes it off again
        items = load_wpl(tmp / "p.waypoints")
        upload(conn, items)
        assert download(conn) == items
        # WHEN a plain ArduPilot script arms, takes off to 5 m above home and goes 8 m north
        conn.arducopter_arm()
        assert _ack(conn, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        conn.mav.command_long_send(conn.target_system, conn.target_component, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF,
                                   0, 0, 0, 0, 0, 0, 0, 5)
        assert _ack(conn, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        up = _wait(conn, ["GLOBAL_POSITION_INT"], lambda m: m.relative_alt > 4500, 60.0)
        assert up is not None, fcu.lines[-10:]
        north_lat = round((HOME_LAT + 8.0 / 111_195.0) * 1e7)
        mask = 0b0000_1111_1111_1000  # position only
        target = None
        for _ in range(20):  # streamed at 2 Hz, as scripts do, until it is there
            conn.mav.set_position_target_global_int_send(
                0, conn.target_system, conn.target_component, mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                mask, north_lat, round(HOME_LON * 1e7), 5.0, 0, 0, 0, 0, 0, 0, 0, 0)
            target = _wait(conn, ["GLOBAL_POSITION_INT"],
                           lambda m: abs(m.lat - north_lat) < 50 and abs(m.relative_alt - 5000) < 700, 3.0)
            if target is not None:
                break
        assert target is not None, fcu.lines[-15:]
        assert conn.flightmode == "GUIDED"
        # THEN LAND lands it, and it disarms on the ground
        conn.set_mode_apm("LAND")
        assert _ack(conn, mavutil.mavlink.MAV_CMD_DO_SET_MODE) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        assert _wait(conn, ["HEARTBEAT"], lambda m: conn.flightmode == "LAND", 5.0)
        down = _wait(conn, ["HEARTBEAT"], lambda m: not m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                     90.0)
        assert down is not None, fcu.lines[-10:]
        assert conn.flightmode == "LAND"  # ArduCopter keeps its mode through the disarm
    finally:
        conn.close()
