"""The vehicle flown from the ground link with pymavlink: arming, takeoff, goto, land, the
mission protocol with bad input, offboard, and the demo mission end to end."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

from contract.urls import GCS_PORT_LINE
from gcs_tools.ground.mission_client import Item, M, clear, command, connect, download, upload

from .conftest import start_fcu
from .ulog_checks import check_demo_ulog

DEMO = "demo"
HOME = (47.397742, 8.545594, 488.0)


def _ll(n: float, e: float) -> tuple[int, int]:
    k = math.pi / 180 * 6378137.0
    return (round((HOME[0] + n / k) * 1e7), round((HOME[1] + e / (k * math.cos(math.radians(HOME[0])))) * 1e7))


@pytest.fixture
def vehicle(procs):
    fcu, port = start_fcu(procs, DEMO, "--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0",
                          "--gcs", "udp:127.0.0.1:9")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    procs("sim", "sim", "--scenario", DEMO, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "0", "--no-zenoh")
    conn = connect(f"udpout:127.0.0.1:{m.group(2)}")
    try:
        yield conn, fcu
    finally:
        conn.close()


def _until(conn, pred, timeout_s, kinds=("HEARTBEAT", "LOCAL_POSITION_NED", "EXTENDED_SYS_STATE")):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        msg = conn.recv_match(type=list(kinds), blocking=True, timeout=0.2)
        if msg is not None and msg.get_srcSystem() == conn.target_system and pred(msg):
            return msg
    return None


def _armed(h):
    return h.get_type() == "HEARTBEAT" and bool(h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def test_arm_takeoff_goto_land_and_auto_disarm(vehicle):
    conn, fcu = vehicle
    hb = _until(conn, lambda h: h.get_type() == "HEARTBEAT", 5)
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert command(conn, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, HOME[2] + 2) == M.MAV_RESULT_DENIED
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert _until(conn, _armed, 5)
    assert command(conn, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, HOME[2] + 2) == M.MAV_RESULT_ACCEPTED
    assert _until(conn, lambda p: p.get_type() == "LOCAL_POSITION_NED" and p.z < -1.9, 20)
    ess = _until(conn, lambda s: s.get_type() == "EXTENDED_SYS_STATE" and s.landed_state == M.MAV_LANDED_STATE_IN_AIR, 5)
    assert ess is not None
    # disarming in the air is refused; a repeated arm is acknowledged
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_DENIED
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    lat, lon = _ll(3.0, 2.0)
    assert command(conn, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat * 1e-7, lon * 1e-7, HOME[2] + 2) == M.MAV_RESULT_ACCEPTED
    assert _until(conn, lambda p: p.get_type() == "LOCAL_POSITION_NED" and abs(p.x - 3) < 0.1 and abs(p.y - 2) < 0.1, 20)
    assert command(conn, M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    assert _until(conn, lambda h: h.get_type() == "HEARTBEAT" and not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 30)
    assert fcu.proc.poll() is None


def _items_square(n: int = 3) -> list[Item]:
    items = [Item(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 22, (0, 0, 0, math.nan), *_ll(0, 0), 2.0)]
    for i in range(1, n):
        items.append(Item(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, (0, 0, 0, math.nan), *_ll(2.0 * i, 0), 2.0))
    return items


def test_mission_upload_download_and_bad_input(vehicle):
    conn, fcu = vehicle
    ts, tc = conn.target_system, conn.target_component
    items = _items_square()
    upload(conn, items)
    back = download(conn)
    assert [(b.command, b.lat_e7, b.lon_e7, b.alt_m) for b in back] == [(i.command, i.lat_e7, i.lon_e7, i.alt_m) for i in items]

    def ack_for(send):
        send()
        return _until(conn, lambda a: True, 3, kinds=("MISSION_ACK",))

    # a count of 65535: no space; a fence upload: unsupported; a count of 0 clears
    assert ack_for(lambda: conn.mav.mission_count_send(ts, tc, 65535, 0)).type == M.MAV_MISSION_NO_SPACE
    assert ack_for(lambda: conn.mav.mission_count_send(ts, tc, 2, M.MAV_MISSION_TYPE_FENCE)).type == M.MAV_MISSION_UNSUPPORTED
    # out of sequence: the vehicle asks again for the item it needs; an item beyond count is refused
    conn.mav.mission_count_send(ts, tc, 2, 0)
    req = _until(conn, lambda r: True, 3, kinds=("MISSION_REQUEST_INT",))
    assert req.seq == 0
    conn.mav.mission_item_int_send(ts, tc, 1, 6, 16, 0, 1, 0, 0, 0, 0, *_ll(1, 1), 2.0, 0)
    assert _until(conn, lambda r: True, 3, kinds=("MISSION_REQUEST_INT",)).seq == 0
    assert ack_for(lambda: conn.mav.mission_item_int_send(ts, tc, 5, 6, 16, 0, 1, 0, 0, 0, 0, *_ll(1, 1), 2.0, 0)).type \
        == M.MAV_MISSION_INVALID_SEQUENCE
    # an unsupported item (DO_JUMP) is refused and the old mission stays
    conn.mav.mission_count_send(ts, tc, 1, 0)
    _until(conn, lambda r: True, 3, kinds=("MISSION_REQUEST_INT",))
    assert ack_for(lambda: conn.mav.mission_item_int_send(ts, tc, 0, 2, 177, 0, 1, 1, 3, 0, 0, 0, 0, 0, 0)).type \
        == M.MAV_MISSION_UNSUPPORTED
    assert len(download(conn)) == 3
    clear(conn)
    assert download(conn) == []
    assert command(conn, M.MAV_CMD_MISSION_START) == M.MAV_RESULT_DENIED  # disarmed, no mission


def test_offboard_setpoints_nan_refused_and_loss_holds(vehicle):
    conn, fcu = vehicle
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert command(conn, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, HOME[2] + 2) == M.MAV_RESULT_ACCEPTED
    assert _until(conn, lambda p: p.get_type() == "LOCAL_POSITION_NED" and p.z < -1.9, 20)
    mask = 0b0000_1101_1111_1000  # position only (velocity, acceleration, yaw rate ignored); yaw used
    # NaN fields are refused and said so
    conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, math.nan, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0)
    assert _until(conn, lambda s: "non-finite" in s.text, 3, kinds=("STATUSTEXT",))
    # starting offboard without a setpoint stream is refused; with one it is accepted and flown
    for _ in range(5):
        conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, 1.5, -1.0, -2.5, 0, 0, 0, 0, 0, 0, 0, 0)
        time.sleep(0.05)
    assert command(conn, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0) == M.MAV_RESULT_ACCEPTED
    end = time.monotonic() + 15
    reached = False
    while time.monotonic() < end and not reached:
        conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, 1.5, -1.0, -2.5, 0, 0, 0, 0, 0, 0, 0, 0)
        p = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.05)
        reached = p is not None and abs(p.x - 1.5) < 0.1 and abs(p.y + 1.0) < 0.1 and abs(p.z + 2.5) < 0.1
    assert reached
    # velocity setpoints (MAVSDK's set_velocity_ned mask): the vehicle flies 1 m/s north
    vmask = 0b0000_1101_1100_0111  # position, acceleration, yaw and yaw rate ignored
    end = time.monotonic() + 20
    speeds = []
    while time.monotonic() < end and len(speeds) < 20:
        conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, vmask, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0)
        p = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.05)
        if p is not None and p.x > 7.0:  # well after the start (a 1 m/s step settles to 2 % in 4.2 s)
            speeds.append((p.vx, p.vy, p.vz))
    assert len(speeds) == 20
    assert all(abs(vx - 1.0) < 0.05 and abs(vy) < 0.05 and abs(vz) < 0.05 for vx, vy, vz in speeds), speeds
    # acceleration setpoints are refused and said so
    conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b0000_1100_0011_1111,
                                                0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0)
    assert _until(conn, lambda s: "acceleration" in s.text, 3, kinds=("STATUSTEXT",))
    # the stream stops: the vehicle holds (PX4 AUTO.LOITER)
    hb = _until(conn, lambda h: h.get_type() == "HEARTBEAT"
                and mavutil.interpret_px4_mode(h.base_mode, h.custom_mode) == "LOITER", 5)
    assert hb is not None


def test_the_demo_mission_flies_to_the_end(tmp_path):
    from gcs_tools.analysis.demo import run_demo

    rc = run_demo(tmp_path / "demo", speed=0.0, progress=False, timeout_s=240.0)
    import json

    s = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert rc == 0
    assert [e["mass_after_kg"] for e in s["payload_events"]] == [3.13, 2.33]
    for e in s["payload_events"]:
        assert e["settle_s"] is not None and e["settle_s"] < 1.0
        assert abs(e["mass_est_error_end_pct"]) < 2.0
    assert s["landed_disarmed_s"] is not None
    assert max(leg["max_error_m"] for leg in s["legs"]) < 0.1
    assert (tmp_path / "demo" / "ground.tlog").stat().st_size > 10_000
    for png in ("path3d.png", "altitude_mass.png", "attitude.png", "inputs.png"):
        assert (tmp_path / "demo" / png).stat().st_size > 10_000
    check_demo_ulog(tmp_path / "demo", sensors=False)  # vehicle.ulg: what PX4's log tools need


def test_the_realistic_demo_lands_and_disarms(tmp_path):
    """`quadsitl demo --scenario demo_realistic`: the demo mission in lockstep with the fcu on
    its estimator (IMU + mocap, wind, drag): every item reached, landed and disarmed."""
    import json

    from gcs_tools.analysis.demo import MASS_MEAN_TOL_PCT, run_demo

    rc = run_demo(tmp_path / "demo", speed=0.0, progress=False, timeout_s=240.0, scenario="demo_realistic")
    s = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert rc == 0
    assert s["scenario"] == "demo_realistic"
    assert [seq for seq, _ in s["reached"]] == list(range(12))
    assert s["landed_disarmed_s"] is not None and s["landed_disarmed_s"] < 60.0
    assert [e["mass_after_kg"] for e in s["payload_events"]] == [3.13, 2.33]
    for e in s["payload_events"]:
        assert abs(e["mhat_err_pct"]) <= MASS_MEAN_TOL_PCT, e
    check_demo_ulog(tmp_path / "demo", sensors=True)  # IMU, mocap and the estimator in the ULog too
