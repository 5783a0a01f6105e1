"""Failsafes on sim time, set by PX4-named parameters, against real fcu and sim processes:
ground heartbeat lost (hold, then land), geofence (hold inside the fence; goto and takeoff
beyond it refused), sim link lost (state critical, sensors unhealthy, back when it
returns), an estimate pinned at its projection bound (a warning). Offboard setpoint loss
(hold) is in test_vehicle.py."""

from __future__ import annotations

import math
import re
import time

import pytest
from pymavlink import mavutil

from contract.urls import GCS_PORT_LINE
from gcs_tools.ground.mission_client import M, command, connect

from .conftest import scenario_file, start_fcu

HOME_ALT = 488.0


def _ground_vehicle(procs, speed="2"):
    fcu, port = start_fcu(procs, "demo", "--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0",
                          "--gcs", "udp:127.0.0.1:9")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    assert m, fcu.lines
    sim = procs("sim", "sim", "--scenario", "demo", "--fcu", f"udp:127.0.0.1:{port}", "--speed", speed,
                "--no-zenoh")
    return fcu, sim, connect(f"udpout:127.0.0.1:{m.group(2)}")


def _recv(conn, kinds, pred, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        msg = conn.recv_match(type=kinds, blocking=True, timeout=0.2)
        if msg is not None and msg.get_srcSystem() == 1 and pred(msg):
            return msg
    return None


def _set(conn, pid: str, value: float) -> None:
    conn.mav.param_set_send(1, 1, pid.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    got = _recv(conn, "PARAM_VALUE", lambda p: p.param_id == pid, 5.0)
    assert got is not None and got.param_value == pytest.approx(value), (pid, got)


def _mode(h) -> str:
    """The mode's name as pymavlink reads a PX4 heartbeat (an oracle independent of ours)."""
    return mavutil.interpret_px4_mode(h.base_mode, h.custom_mode)


def _take_off(conn, alt_m=2.0):
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert command(conn, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                   HOME_ALT + alt_m) == M.MAV_RESULT_ACCEPTED
    assert _recv(conn, "LOCAL_POSITION_NED", lambda p: p.z < -(alt_m - 0.1), 30)


def test_ground_heartbeat_lost_holds_then_lands(procs):
    # GIVEN the sim at 4x real time and a 2 s timeout: heartbeats (1 Hz, wall clock) are 4 s of
    # sim time apart, so a loss counted on sim time alone would trip while they flow
    fcu, sim, conn = _ground_vehicle(procs, speed="4")
    try:
        _set(conn, "COM_DL_LOSS_T", 2.0)
        _set(conn, "COM_FAIL_ACT_T", 2.0)
        _set(conn, "NAV_DLL_ACT", 3)  # land
        _take_off(conn)
        time.sleep(3.0)  # heartbeats still flowing: nothing happens
        assert not any("ground link lost" in line for line in fcu.lines)
        conn.stop_heartbeat()
        lost = _recv(conn, "STATUSTEXT", lambda s: "ground link lost" in s.text, 15)
        assert lost is not None
        assert _recv(conn, "HEARTBEAT", lambda h: _mode(h) == "LOITER", 5)  # AUTO.LOITER first
        assert _recv(conn, "HEARTBEAT", lambda h: _mode(h) == "LAND", 10)  # then AUTO.LAND
        assert _recv(conn, "HEARTBEAT", lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 30)
    finally:
        conn.close()
    assert fcu.proc.poll() is None


def test_geofence_holds_inside_and_refuses_targets_beyond_it(procs):
    fcu, sim, conn = _ground_vehicle(procs)
    try:
        _set(conn, "GF_MAX_HOR_DIST", 3.0)
        _set(conn, "GF_MAX_VER_DIST", 4.0)
        _set(conn, "GF_ACTION", 2)  # hold
        assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert command(conn, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                       HOME_ALT + 5.0) == M.MAV_RESULT_DENIED  # above the ceiling
        _take_off(conn)
        # a goto beyond the fence is refused
        k = math.pi / 180 * 6378137.0
        lat = round((47.397742 + 6.0 / k) * 1e7)
        conn.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, math.nan,
                                  lat, round(8.545594 * 1e7), HOME_ALT + 2.0)
        ack = _recv(conn, "COMMAND_ACK", lambda a: a.command == M.MAV_CMD_DO_REPOSITION, 5)
        assert ack is not None and ack.result == M.MAV_RESULT_DENIED
        # offboard velocity north at 1.5 m/s runs into the fence: it holds just inside
        vmask = 0b0000_1101_1100_0111
        for _ in range(5):
            conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, vmask, 0, 0, 0,
                                                        1.5, 0, 0, 0, 0, 0, 0, 0)
            time.sleep(0.05)
        assert command(conn, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0) == M.MAV_RESULT_ACCEPTED
        far, breached = 0.0, None
        end = time.monotonic() + 20
        while time.monotonic() < end:
            conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, vmask, 0, 0, 0,
                                                        1.5, 0, 0, 0, 0, 0, 0, 0)
            msg = conn.recv_match(type=["LOCAL_POSITION_NED", "STATUSTEXT"], blocking=True, timeout=0.05)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT" and "geofence" in msg.text:
                breached = time.monotonic()
            elif msg.get_type() == "LOCAL_POSITION_NED":
                far = max(far, math.hypot(msg.x, msg.y))
                if breached and time.monotonic() - breached > 6.0:
                    break
        assert breached is not None
        assert _recv(conn, "HEARTBEAT", lambda h: _mode(h) == "LOITER", 3)  # AUTO.LOITER
        pos = _recv(conn, "LOCAL_POSITION_NED", lambda p: True, 3)
        assert math.hypot(pos.x, pos.y) < 3.0  # back inside, holding
        assert far < 3.2  # predictive: it braked before the fence (tracking error aside)
        status = _recv(conn, "SYS_STATUS", lambda s: True, 3)
        assert status.onboard_control_sensors_present & M.MAV_SYS_STATUS_GEOFENCE
    finally:
        conn.close()
    assert fcu.proc.poll() is None


def test_sim_lost_is_critical_and_recovers_when_it_returns(tmp_path, procs):
    path = scenario_file(tmp_path, "practical", 600.0)
    fcu, port = start_fcu(procs, path, "--gcs-bind", "udp:127.0.0.1:0", "--gcs", "udp:127.0.0.1:9",
                          "--sim-timeout", "0.5")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "1", "--no-zenoh")
    conn = connect(f"udpout:127.0.0.1:{m.group(2)}")
    try:
        assert _recv(conn, "HEARTBEAT", lambda h: h.system_status == M.MAV_STATE_ACTIVE, 5)
        sim.stop()
        assert _recv(conn, "STATUSTEXT", lambda s: "sim lost" in s.text, 5)
        assert _recv(conn, "HEARTBEAT", lambda h: h.system_status == M.MAV_STATE_CRITICAL, 5)
        st = _recv(conn, "SYS_STATUS", lambda s: True, 5)
        assert not st.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_3D_GYRO
        procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "1", "--no-zenoh")
        assert _recv(conn, "STATUSTEXT", lambda s: "sim link back" in s.text, 10)
        assert _recv(conn, "HEARTBEAT", lambda h: h.system_status == M.MAV_STATE_ACTIVE, 5)
        st = _recv(conn, "SYS_STATUS", lambda s: True, 5)
        assert st.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    finally:
        conn.close()
    assert fcu.proc.poll() is None
    assert fcu.wait_line(re.compile("sim restarted"), 5.0)


def test_an_estimate_pinned_at_its_bound_is_reported(tmp_path, procs):
    """The practical scenario's payload takes the mass to 3.495 kg; with QS_MASS_MAX at
    3.0 kg m_hat sits on its bound, and after QS_EST_PIN_T the ground is told."""
    path = scenario_file(tmp_path, "practical", 600.0)
    fcu, port = start_fcu(procs, path, "--gcs-bind", "udp:127.0.0.1:0", "--gcs", "udp:127.0.0.1:9")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "1", "--no-zenoh")
    conn = connect(f"udpout:127.0.0.1:{m.group(2)}")  # before the payload step at 4 s of sim time
    try:
        _set(conn, "QS_EST_PIN_T", 0.5)
        _set(conn, "QS_MASS_MAX", 3.0)
        text = _recv(conn, "STATUSTEXT", lambda s: "pinned" in s.text, 15)
        assert text is not None and text.text.startswith("mass estimate pinned at its bound")
        assert text.severity == M.MAV_SEVERITY_WARNING
    finally:
        conn.close()
    assert fcu.proc.poll() is None


def test_a_payload_too_heavy_to_carry_is_reported(tmp_path, procs):
    """The practical airframe (T/W 2.5) picks up 2.7 times its mass: hover would need 108 %
    of the maximum thrust; the ground is told, and it is on Zenoh's fcu/health too."""
    from sim.scenario import scenario_variant

    text = scenario_variant("practical", duration_s=600.0,
                            payload=[{"t_s": 1.0, "mass_kg": 6.291, "inertia_kgm2": [0.432, 0.432, 0.864]}])
    path = tmp_path / "overload.toml"
    path.write_text(text)
    fcu, port = start_fcu(procs, str(path), "--gcs-bind", "udp:127.0.0.1:0", "--gcs", "udp:127.0.0.1:9")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    procs("sim", "sim", "--scenario", str(path), "--fcu", f"udp:127.0.0.1:{port}", "--speed", "1", "--no-zenoh")
    conn = connect(f"udpout:127.0.0.1:{m.group(2)}")
    try:
        text = _recv(conn, "STATUSTEXT", lambda s: "cannot carry" in s.text, 10)
        assert text is not None and text.severity == M.MAV_SEVERITY_CRITICAL
    finally:
        conn.close()
    assert fcu.proc.poll() is None
