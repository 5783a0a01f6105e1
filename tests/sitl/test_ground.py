"""The ground link with a real pymavlink client against a flying fcu (the sim free-running,
--speed 0: every wait here is on the vehicle's messages, bounded in wall time)."""

from __future__ import annotations

import math
import os
import re
import socket
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from contract.urls import GCS_PORT_LINE
from fcu.params import LINK_PARAMS, PARAMS  # noqa: E402

from .conftest import scenario_file, start_fcu  # noqa: E402

M = mavutil.mavlink


@pytest.fixture
def flying(tmp_path, procs):
    path = scenario_file(tmp_path, "practical", 600.0)  # free-running, longer than any test here
    fcu, port = start_fcu(procs, path, "--gcs-bind", "udp:127.0.0.1:0", "--gcs", "udp:127.0.0.1:9")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    assert m, fcu.lines
    procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "0", "--no-zenoh")
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{m.group(2)}", source_system=255, source_component=190)
    gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    try:
        yield gcs, fcu, int(m.group(2))
    finally:
        gcs.close()


def _wait(gcs, kind, timeout=5.0, cond=lambda m: True):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = gcs.recv_match(type=kind, blocking=True, timeout=0.2)
        if msg is not None and cond(msg):
            return msg
    return None


def _ack(gcs, command, timeout=5.0):
    return _wait(gcs, "COMMAND_ACK", timeout, lambda a: a.command == command)


def test_heartbeat_streams_and_the_mass_estimate(flying):
    gcs, fcu, _ = flying
    hb = _wait(gcs, "HEARTBEAT", cond=lambda h: h.get_srcSystem() == 1)
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
    assert mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "MISSION"  # PX4 AUTO.MISSION
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    mass = _wait(gcs, "NAMED_VALUE_FLOAT", cond=lambda n: n.name == "MASS_EST")
    assert mass.value == pytest.approx(2.33, rel=0.02)
    for kind in ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "SYS_STATUS",
                 "EXTENDED_SYS_STATE", "HOME_POSITION", "ATTITUDE_QUATERNION"):
        assert _wait(gcs, kind), kind
    gpos = _wait(gcs, "GLOBAL_POSITION_INT")
    assert abs(gpos.lat - 473977420) < 200 and abs(gpos.lon - 85455940) < 300
    sys_status = _wait(gcs, "SYS_STATUS")
    assert sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS


def test_message_interval_request_message_and_command_acks(flying):
    gcs, fcu, _ = flying
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 20_000,
                              0, 0, 0, 0, 0)
    assert _ack(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL).result == M.MAV_RESULT_ACCEPTED
    # 61 ATTITUDE messages, the last 40 periods read (the first may predate the switch),
    # however slowly the loaded machine runs the sim (bounded)
    t_ms = []
    end = time.monotonic() + 30.0
    while len(t_ms) < 61 and time.monotonic() < end:
        a = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=0.2)
        if a is not None:
            t_ms.append(a.time_boot_ms)
    periods = [b - a for a, b in zip(t_ms[20:], t_ms[21:], strict=False)]  # after the switch
    assert len(periods) == 40 and sorted(periods)[20] == 20, periods  # 50 Hz of sim time

    def until_ack(command: int, kinds=("COMMAND_ACK",)) -> list:
        """Every message of ``kinds`` up to and including the ACK of ``command`` (bounded)."""
        seen, end = [], time.monotonic() + 10.0
        while time.monotonic() < end:
            m = gcs.recv_match(type=list(kinds), blocking=True, timeout=0.2)
            if m is None:
                continue
            seen.append(m)
            if m.get_type() == "COMMAND_ACK" and m.command == command:
                return seen
        raise AssertionError(f"no ACK of {command} in 10 s: {seen[-5:]}")

    # REQUEST_MESSAGE, sent twice as a retransmission: two ACKs, one AUTOPILOT_VERSION (all
    # answered before the ACK of an unknown command sent after them, UNSUPPORTED)
    for confirmation in range(2):
        gcs.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, confirmation,
                                  M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    gcs.mav.command_long_send(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)
    seen = until_ack(31000, ("COMMAND_ACK", "AUTOPILOT_VERSION"))
    acks = [m for m in seen if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_REQUEST_MESSAGE]
    versions = [m for m in seen if m.get_type() == "AUTOPILOT_VERSION"]
    assert len(acks) == 2 and len(versions) == 1
    assert versions[0].capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert seen[-1].result == M.MAV_RESULT_UNSUPPORTED
    # one for another system is not answered: none by the time a later one for us is
    gcs.mav.command_long_send(7, 1, 31001, 0, 0, 0, 0, 0, 0, 0, 0)
    gcs.mav.command_long_send(1, 1, 31002, 0, 0, 0, 0, 0, 0, 0, 0)
    assert not [m for m in until_ack(31002) if m.command == 31001]
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, math.nan, 1e4, 0, 0, 0, 0, 0)
    assert _ack(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL).result == M.MAV_RESULT_DENIED


def test_parameters_list_set_and_refuse(flying):
    gcs, fcu, _ = flying
    gcs.mav.param_request_list_send(1, 1)
    seen = {}
    specs = (*PARAMS, *LINK_PARAMS)  # a scenario flight: the vehicle's own (COM_*, GF_*) are not there
    end = time.monotonic() + 5.0
    while len(seen) < len(specs) and time.monotonic() < end:
        p = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if p is not None:
            seen[p.param_id] = p
            assert p.param_count == len(specs)
    assert set(seen) == {p.id for p in specs}
    assert seen["QS_RATE_K_R"].param_value == 100.0  # the practical preset's (its inertia identified, not drifted)
    assert seen["QS_INERTIA_NOM_X"].param_value == pytest.approx(0.16)  # a 16-char id, no NUL

    def set_and_read(pid, value):
        gcs.mav.param_set_send(1, 1, pid.encode(), value, M.MAV_PARAM_TYPE_REAL32)
        return _wait(gcs, "PARAM_VALUE", cond=lambda p: p.param_id == pid)

    assert set_and_read("QS_RATE_K_R", 55.0).param_value == 55.0
    assert set_and_read("QS_RATE_K_R", 1e9).param_value == 55.0  # out of range: old value kept
    assert "out of range" in _wait(gcs, "STATUSTEXT", cond=lambda s: "QS_RATE_K_R" in s.text).text
    assert set_and_read("QS_RATE_K_R", math.nan).param_value == 55.0
    assert set_and_read("QS_RATE_HZ", 500.0).param_value == 1000.0  # needs a restart
    gcs.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    assert _wait(gcs, "STATUSTEXT", cond=lambda s: "unknown parameter" in s.text)
    gcs.mav.param_request_read_send(1, 1, b"QS_MASS_LAW", -1)
    assert _wait(gcs, "PARAM_VALUE", cond=lambda p: p.param_id == "QS_MASS_LAW").param_value == 0.0


def test_garbage_on_the_ground_port_disturbs_nothing(flying):
    gcs, fcu, port = flying
    rnd = __import__("random").Random(3)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _ in range(500):
            s.sendto(bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 300))), ("127.0.0.1", port))
        s.sendto(b"\xfd\x09\x00\x00\x00\xff\xbe\x4c\x00\x00", ("127.0.0.1", port))  # truncated frame
    assert _wait(gcs, "HEARTBEAT", cond=lambda h: h.get_srcSystem() == 1)
    assert fcu.proc.poll() is None


def _param(gcs, pid, timeout=5.0):
    gcs.mav.param_request_read_send(1, 1, pid.encode(), -1)
    return _wait(gcs, "PARAM_VALUE", timeout, lambda p: p.param_id == pid)


def test_parameters_persist_through_preflight_storage_and_a_restart(tmp_path, procs):
    """MAV_CMD_PREFLIGHT_STORAGE: 1 writes --params FILE, a restart loads it, 0 re-reads it
    (a bad line is refused and named, the rest applies), 2 resets; no file: DENIED."""
    path = scenario_file(tmp_path, "practical", 120.0)
    pfile = tmp_path / "vehicle.params"

    def start():
        fcu, port = start_fcu(procs, path, "--gcs-bind", "udp:127.0.0.1:0", "--params", str(pfile))
        m = fcu.wait_line(GCS_PORT_LINE, 10.0)
        assert m, fcu.lines
        sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "0",
                    "--no-zenoh")
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{m.group(2)}", source_system=255, source_component=190)
        gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert _wait(gcs, "HEARTBEAT", 10.0)
        return fcu, sim, gcs

    def storage(gcs, action):
        gcs.mav.command_long_send(1, 1, M.MAV_CMD_PREFLIGHT_STORAGE, 0, action, 0, 0, 0, 0, 0, 0)
        return _ack(gcs, M.MAV_CMD_PREFLIGHT_STORAGE).result

    fcu, sim, gcs = start()
    assert fcu.wait_line(re.compile("does not exist yet"), 5.0)
    gcs.mav.param_set_send(1, 1, b"QS_TILT_MAX", 30.0, M.MAV_PARAM_TYPE_REAL32)
    assert _wait(gcs, "PARAM_VALUE", 5.0, lambda p: p.param_id == "QS_TILT_MAX" and p.param_value == 30.0)
    assert storage(gcs, 1) == M.MAV_RESULT_ACCEPTED
    assert re.search(r"(?m)^1\t1\tQS_TILT_MAX\t30\t9$", pfile.read_text())
    gcs.close()
    fcu.stop()
    sim.stop()

    fcu, sim, gcs = start()
    assert fcu.wait_line(re.compile(r"parameters from .*: 1 set \(QS_TILT_MAX\), 0 refused"), 5.0), fcu.lines
    assert _param(gcs, "QS_TILT_MAX").param_value == pytest.approx(30.0)
    pfile.write_text(pfile.read_text().replace("QS_TILT_MAX\t30", "QS_TILT_MAX\t25") + "QS_BOGUS 1\n")
    assert storage(gcs, 0) == M.MAV_RESULT_ACCEPTED
    text = _wait(gcs, "STATUSTEXT", 5.0, lambda t: "parameters loaded" in t.text)
    assert text is not None and "1 set, 1 refused" in text.text
    assert _param(gcs, "QS_TILT_MAX").param_value == pytest.approx(25.0)
    assert fcu.wait_line(re.compile(r"unknown parameter 'QS_BOGUS'"), 5.0)
    assert storage(gcs, 2) == M.MAV_RESULT_ACCEPTED
    assert _param(gcs, "QS_TILT_MAX").param_value == pytest.approx(30.0)  # the start-up value
    assert storage(gcs, 7) == M.MAV_RESULT_DENIED
    assert fcu.proc.poll() is None
    gcs.close()


def test_preflight_storage_without_a_params_file_is_denied(flying):
    gcs, fcu, _ = flying
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_PREFLIGHT_STORAGE, 0, 1, 0, 0, 0, 0, 0, 0)
    assert _ack(gcs, M.MAV_CMD_PREFLIGHT_STORAGE).result == M.MAV_RESULT_DENIED
    assert _wait(gcs, "STATUSTEXT", 5.0, lambda t: "--params" in t.text)


def test_arming_waits_for_a_vehicle_state(tmp_path, procs):
    """Before the sim has sent a state there is nothing to fly on: arming is refused
    (TEMPORARILY_REJECTED, PX4's answer to a failing pre-arm check) with a STATUSTEXT saying
    why, and SYS_STATUS reports the pre-arm check unhealthy; once the sim steps, the pre-arm
    check is healthy (what gcs_tools.ground.fly waits for) and the vehicle arms. The race a ground
    script ran into on a cold first start, when the sim came up seconds after the fcu."""
    from gcs_tools.ground.fly import wait_ready_to_arm
    from gcs_tools.ground.mission_client import connect

    path = scenario_file(tmp_path, "demo")
    fcu, port = start_fcu(procs, path, "--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    assert m, fcu.lines
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{m.group(2)}", source_system=255, source_component=190)
    try:
        gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        gcs.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = _ack(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM)
        assert ack is not None and ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
        text = _wait(gcs, "STATUSTEXT", cond=lambda t: "Arming denied" in t.text)
        assert text is not None and "no vehicle state" in text.text
    finally:
        gcs.close()
    procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "0", "--no-zenoh")
    conn = connect(f"udpout:127.0.0.1:{m.group(2)}")
    try:
        wait_ready_to_arm(conn, 30.0)
        conn.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = _ack(conn, M.MAV_CMD_COMPONENT_ARM_DISARM)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        hb = _wait(conn, "HEARTBEAT", cond=lambda h: h.get_srcSystem() == 1
                   and h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb is not None
    finally:
        conn.close()
