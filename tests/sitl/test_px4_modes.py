"""PX4's stick modes against real sim + fcu processes with pymavlink: SET_MODE to POSCTL,
MANUAL_CONTROL at 10 Hz moves the vehicle the commanded way in NED, centred sticks hold,
stopping the sticks triggers NAV_RCL_ACT (an RTL that reads RTL through its descent), MANUAL
is refused with a STATUSTEXT; and QGroundControl's virtual-joystick flow: Position selected on
the ground, arm, throttle up takes off, throttle down lands and disarms."""

from __future__ import annotations

import math
import re
import time

from pymavlink import mavutil

from contract.urls import GCS_PORT_LINE
from fcu.vehicle.modes import Mode, px4_custom_mode
from gcs_tools.ground.mission_client import M, command, connect

from .conftest import start_fcu

DEMO = "demo"
HOME_ALT = 488.0


def _drain_until(conn, pred, timeout_s, sticks=None, kinds=("LOCAL_POSITION_NED", "HEARTBEAT", "STATUSTEXT",
                                                           "COMMAND_ACK")):
    """Read until pred(msg); with ``sticks`` (x, y, z, r), send MANUAL_CONTROL at 10 Hz meanwhile."""
    end = time.monotonic() + timeout_s
    next_stick = 0.0
    while time.monotonic() < end:
        now = time.monotonic()
        if sticks is not None and now >= next_stick:
            conn.mav.manual_control_send(conn.target_system, *sticks, 0)
            next_stick = now + 0.1
        msg = conn.recv_match(type=list(kinds), blocking=True, timeout=0.05)
        if msg is not None and pred(msg):
            return msg
    return None


def _set_mode(conn, mode: Mode, sticks=None):
    conn.mav.set_mode_send(conn.target_system, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, px4_custom_mode(mode))
    ack = _drain_until(conn, lambda m: m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_DO_SET_MODE, 5,
                       sticks)
    return None if ack is None else ack.result


def test_posctl_from_manual_control_then_rc_loss(procs):
    fcu, port = start_fcu(procs, DEMO, "--reference", "ground")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    procs("sim", "sim", "--scenario", DEMO, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "0", "--no-zenoh")
    conn = connect(f"udpout:127.0.0.1:{m.group(2)}")
    try:
        assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        # 3 m: above MIS_TAKEOFF_ALT (2.5 m); PX4 raises a lower take-off altitude to it
        assert command(conn, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                       HOME_ALT + 3) == M.MAV_RESULT_ACCEPTED
        assert _drain_until(conn, lambda p: p.get_type() == "LOCAL_POSITION_NED" and p.z < -2.9, 30)
        centred = (0, 0, 500, 0)
        # MANUAL refused, with the reason
        assert _set_mode(conn, Mode.MANUAL, centred) == M.MAV_RESULT_DENIED
        assert _drain_until(conn, lambda s: s.get_type() == "STATUSTEXT" and "MANUAL refused" in s.text, 5,
                            centred)
        assert _set_mode(conn, Mode.POSCTL, centred) == M.MAV_RESULT_ACCEPTED
        start = _drain_until(conn, lambda p: p.get_type() == "LOCAL_POSITION_NED", 2, centred)
        # full right roll stick: East (+y NED)
        moved = _drain_until(conn, lambda p: p.get_type() == "LOCAL_POSITION_NED" and p.y > start.y + 1.5, 15,
                             (0, 700, 500, 0))
        assert moved is not None and abs(moved.x - start.x) < 0.5 and abs(moved.z + 3) < 0.6
        # centred: brakes (waited for on the vehicle's own velocity, whatever the sim's pace) ...
        a = _drain_until(conn, lambda p: p.get_type() == "LOCAL_POSITION_NED"
                         and math.hypot(p.vx, p.vy, p.vz) < 0.05, 60, centred)
        assert a is not None
        # ... then holds: 15 samples later (the stream is 10 Hz of sim time: 1.5 s) still there
        later = []
        b = _drain_until(conn, lambda p: p.get_type() == "LOCAL_POSITION_NED"
                         and (later.append(p) or len(later) >= 15), 30, centred)
        assert b is not None and math.dist((a.x, a.y, a.z), (b.x, b.y, b.z)) < 0.1
        hb = _drain_until(conn, lambda h: h.get_type() == "HEARTBEAT" and h.get_srcSystem() == conn.target_system,
                          3, centred)
        assert hb.custom_mode == px4_custom_mode(Mode.POSCTL)
        # sticks stop: after COM_RC_LOSS_T, NAV_RCL_ACT (RTL by default)
        assert _drain_until(conn, lambda s: s.get_type() == "STATUSTEXT" and "manual control lost" in s.text, 5)
        assert _drain_until(conn, lambda h: h.get_type() == "HEARTBEAT"
                            and h.custom_mode == px4_custom_mode(Mode.RTL), 5)
        # the RTL's descent (the fcu's LAND phase) still reads RTL, as PX4's AUTO.RTL
        assert fcu.wait_line(re.compile(r"mode RTL -> LAND \(RTL descent\)"), 30.0), fcu.lines[-10:]
        hb = _drain_until(conn, lambda h: h.get_type() == "HEARTBEAT" and h.get_srcSystem() == conn.target_system, 3)
        assert mavutil.mode_string_v10(hb) == "RTL"
        assert fcu.proc.poll() is None
    finally:
        conn.close()


def test_qgc_virtual_joystick_posctl_from_the_ground(procs):
    """GIVEN a vehicle on the ground and a joystick streaming MANUAL_CONTROL WHEN Position is
    selected disarmed, it is armed, the throttle pushed up, centred, then pulled down THEN it
    stays at idle on the ground with the throttle centred, takes off on the throttle, holds,
    descends, is landed (EXTENDED_SYS_STATE) and auto-disarms, the heartbeat POSCTL throughout."""
    fcu, port = start_fcu(procs, DEMO, "--reference", "ground")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    # real time: the 3 s (wall) idle on the ground below must stay well inside the 10 s (sim)
    # auto-disarm of a vehicle that does not take off (free-running, it disarms first)
    procs("sim", "sim", "--scenario", DEMO, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "1", "--no-zenoh")
    conn = connect(f"udpout:127.0.0.1:{m.group(2)}")
    centred, up, down = (0, 0, 500, 0), (0, 0, 1000, 0), (0, 0, 0, 0)

    def heartbeat(sticks):
        return _drain_until(conn, lambda h: h.get_type() == "HEARTBEAT" and h.get_srcSystem() == conn.target_system,
                            3, sticks)

    try:
        _drain_until(conn, lambda p: False, 1.0, centred)  # the joystick is heard
        assert _set_mode(conn, Mode.POSCTL, centred) == M.MAV_RESULT_ACCEPTED  # on the ground, disarmed
        hb = heartbeat(centred)
        assert mavutil.mode_string_v10(hb) == "POSCTL" and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        # armed, throttle centred: idle on the ground
        assert _drain_until(conn, lambda p: p.get_type() == "LOCAL_POSITION_NED" and p.z < -0.1, 3, centred) is None
        hb = heartbeat(centred)
        assert mavutil.mode_string_v10(hb) == "POSCTL" and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        # throttle up: it takes off and climbs
        assert _drain_until(conn, lambda p: p.get_type() == "LOCAL_POSITION_NED" and p.z < -1.5, 15, up)
        assert _drain_until(conn, lambda e: e.get_type() == "EXTENDED_SYS_STATE"
                            and e.landed_state == M.MAV_LANDED_STATE_IN_AIR, 3, centred,
                            kinds=("EXTENDED_SYS_STATE",))
        _drain_until(conn, lambda p: False, 3, centred)  # centred: brakes and holds
        # throttle down: lands, then COM_DISARM_LAND disarms it, still POSCTL
        assert _drain_until(conn, lambda e: e.get_type() == "EXTENDED_SYS_STATE"
                            and e.landed_state == M.MAV_LANDED_STATE_ON_GROUND, 20, down,
                            kinds=("EXTENDED_SYS_STATE",))
        hb = _drain_until(conn, lambda h: h.get_type() == "HEARTBEAT" and h.get_srcSystem() == conn.target_system
                          and not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 10, down)
        assert hb is not None and mavutil.mode_string_v10(hb) == "POSCTL"
        assert fcu.wait_line(re.compile(r"mode IDLE -> POSCTL \(throttle up: takeoff\)"), 1.0)
        assert fcu.wait_line(re.compile(r"landed: auto-disarm"), 1.0)
        assert fcu.proc.poll() is None
    finally:
        conn.close()
