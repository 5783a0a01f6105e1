"""pymavlink's mavutil against a real sim + fcu (issue 11): the vehicle says PX4, so
mode_mapping() is PX4's table, flightmode names PX4's modes, motors_armed() works, and
set_mode('MISSION') (a DO_SET_MODE with PX4's main/sub mode) flies the demo mission with its
gripper grab and release, MASS_EST following the payload and MISSION_ITEM_REACHED for every
item."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from contract.urls import GCS_PORT_LINE
from gcs_tools.ground.mission_client import M, command, connect, load_plan, upload

from .conftest import start_fcu

DEMO = "demo"
PLAN = Path(__file__).resolve().parents[2] / "sim" / "scenarios" / "demo.plan"


@pytest.fixture
def vehicle(procs):
    fcu, port = start_fcu(procs, DEMO, "--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0",
                          "--gcs", "udp:127.0.0.1:9")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    procs("sim", "sim", "--scenario", DEMO, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "0", "--no-zenoh")
    conn = connect(f"udpout:127.0.0.1:{m.group(2)}")
    try:
        yield conn
    finally:
        conn.close()


def _heartbeat(conn, timeout_s: float = 5.0):
    msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout_s)
    assert msg is not None
    return msg


def test_pymavlink_sees_px4_and_flies_the_demo_mission_by_mode_name(vehicle):
    conn = vehicle
    hb = _heartbeat(conn)
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert conn.mode_mapping() is mavutil.px4_map
    assert conn.flightmode == "LOITER" and not conn.motors_armed()
    items = load_plan(PLAN)
    upload(conn, items)
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    conn.motors_armed_wait()  # returns once a heartbeat says armed
    assert conn.motors_armed()
    # pymavlink's set_mode for PX4: DO_SET_MODE(base, main AUTO, sub MISSION); its ACK is ours
    conn.set_mode("MISSION")
    reached, modes, mass, acked = [], set(), [], None
    end = time.monotonic() + 180.0
    while time.monotonic() < end:
        msg = conn.recv_match(type=["HEARTBEAT", "MISSION_ITEM_REACHED", "NAMED_VALUE_FLOAT", "COMMAND_ACK"],
                              blocking=True, timeout=0.5)
        if msg is None or msg.get_srcSystem() != conn.target_system:
            continue
        kind = msg.get_type()
        if kind == "COMMAND_ACK" and msg.command == M.MAV_CMD_DO_SET_MODE:
            acked = msg.result
        elif kind == "MISSION_ITEM_REACHED" and (not reached or reached[-1] != msg.seq):
            reached.append(msg.seq)
        elif kind == "NAMED_VALUE_FLOAT" and msg.name == "MASS_EST":
            mass.append(msg.value)
        elif kind == "HEARTBEAT":
            modes.add(conn.flightmode)
            if reached and reached[-1] == len(items) - 1 and not conn.motors_armed():
                break
    assert acked == M.MAV_RESULT_ACCEPTED
    assert "MISSION" in modes
    assert reached == list(range(len(items))), reached  # DO items (speed, gripper) included
    assert not conn.motors_armed()
    # the payload (0.8 kg on 2.33 kg) was grabbed and released: m_hat rose above 3 kg and came back
    assert max(mass) > 3.0
    assert mass[-1] == pytest.approx(2.33, abs=0.1)
