"""`quadsitl up` as a user runs it: a vehicle on the ground until Ctrl-C, --duration,
PX4's multi-vehicle ports (--instance, --vehicles) and a taken port refused before
anything starts. Real processes on 127.0.0.1, every wait bounded, stopped by PID."""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
import time

import pytest

pytest.importorskip("pymavlink")
from pymavlink import mavutil  # noqa: E402

from contract.urls import GCS_PORT_BASE  # noqa: E402
from gcs_tools.launch.stack import cli_argv, port_free  # noqa: E402

from .conftest import scenario_file  # noqa: E402

VEHICLE_LINE = re.compile(r"up: vehicle sysid (\d+) \(instance (\d+)\): ground link udp:127\.0\.0\.1:(\d+)")
UP_LINE = re.compile(r"up: \d+ vehicles? up")


def _free_instance(count: int = 1, start: int = 0) -> int:
    """The first instance N >= start whose ground ports 18570+N .. +count-1 are all free."""
    for n in range(start, 200):
        if all(port_free(GCS_PORT_BASE + n + k) for k in range(count)):
            return n
    pytest.skip("no free ground ports in 18570..18770")


def _start_up(procs, *args: str):
    return procs.stack.start("up", cli_argv("up", *args), echo=False)


def _vehicles(up, count: int, timeout_s: float = 60.0) -> dict[int, int]:
    """{sysid: ground port} from the up's announcement lines, once all are up."""
    assert up.wait_line(UP_LINE, timeout_s), "\n".join(up.lines[-20:])
    found = {}
    for line in up.lines:
        if m := VEHICLE_LINE.search(line):
            found[int(m.group(1))] = int(m.group(3))
    assert len(found) == count, "\n".join(up.lines[-20:])
    return found


def _heartbeat_from(port: int, sysid: int, timeout_s: float = 20.0):
    """Talk to the ground port as a ground station does (a heartbeat a second) and return
    the vehicle's first HEARTBEAT from ``sysid``, or None within timeout_s (s)."""
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    try:
        deadline = time.monotonic() + timeout_s
        next_beat = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_beat:
                conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_beat = time.monotonic() + 1.0
            msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if msg is not None and msg.get_srcSystem() == sysid:
                return msg
        return None
    finally:
        conn.close()


def _interrupt(up, timeout_s: float = 30.0) -> int:
    up.proc.send_signal(signal.SIGINT)
    return up.wait(timeout_s)


def test_up_without_a_scenario_stays_up_answers_and_stops_on_ctrl_c(px4_default_ports, procs):
    # GIVEN `quadsitl up` with no scenario (instance 0 unless 18570 is taken here)
    n = 0 if port_free(GCS_PORT_BASE) else _free_instance(1, 1)
    up = _start_up(procs, *(["--instance", str(n)] if n else []))
    (sysid, port), = _vehicles(up, 1).items()
    assert (sysid, port) == (n + 1, GCS_PORT_BASE + n)
    # WHEN a ground station talks to the announced port THEN the vehicle answers
    hb = _heartbeat_from(port, sysid)
    assert hb is not None, "\n".join(up.lines[-20:])
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4  # --autopilot px4 by default
    # and it is still up after the time a scripted scenario would have had (no end of its own)
    time.sleep(2.0)
    assert up.proc.poll() is None
    assert _heartbeat_from(port, sysid, 10.0) is not None
    # WHEN Ctrl-C THEN both children stop and up exits 0 within a bounded time
    assert _interrupt(up) == 0, "\n".join(up.lines[-20:])  # within _interrupt's bounded wait
    up.stop()
    assert any(re.search(rf"up: sysid {sysid}: sim exit 0, fcu exit 0", line) for line in up.lines), up.lines[-10:]


def test_duration_bounds_a_ground_run_and_the_scenarios_does_not(procs, tmp_path):
    # GIVEN a scenario flown from the ground whose duration_s is 0.5 s, run with --duration 1.5
    path = scenario_file(tmp_path, "ground", 0.5)
    n = _free_instance(1, 30)
    up = _start_up(procs, "--scenario", path, "--instance", str(n), "--no-zenoh", "--duration", "1.5")
    # THEN it ends by itself at t = 1.5 s of sim time (not the scenario's 0.5 s), exit 0
    assert up.wait(60.0) == 0, "\n".join(up.lines[-20:])
    up.stop()
    assert any("sim done" in line and "to t = 1.500 s" in line for line in up.lines), up.lines[-10:]


def test_instance_1_is_sysid_2_on_port_18571(px4_default_ports, procs):
    # GIVEN PX4's second instance (its fixed ports are the point: skipped if 18571 is busy here)
    if not port_free(GCS_PORT_BASE + 1):
        pytest.skip("udp:127.0.0.1:18571 is taken on this machine")
    up = _start_up(procs, "--instance", "1", "--no-zenoh", "--autopilot", "generic")
    assert _vehicles(up, 1) == {2: 18571}
    # THEN the vehicle on 18571 is sysid 2 (and says what --autopilot told it)
    hb = _heartbeat_from(18571, 2)
    assert hb is not None and hb.get_srcSystem() == 2, "\n".join(up.lines[-20:])
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_GENERIC
    assert _interrupt(up) == 0


def test_two_vehicles_are_heard_on_one_port(px4_default_ports, procs):
    # GIVEN a listener standing in for QGroundControl's 14550, and two vehicles sending to it
    n = 0 if all(port_free(GCS_PORT_BASE + k) for k in (0, 1)) else _free_instance(2, 2)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        listen = s.getsockname()[1]
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{listen}")
    try:
        up = _start_up(procs, "--vehicles", "2", "--instance", str(n), "--no-zenoh",
                       "--gcs", f"udp:127.0.0.1:{listen}")
        assert _vehicles(up, 2) == {n + 1: GCS_PORT_BASE + n, n + 2: GCS_PORT_BASE + n + 1}
        # THEN both sysids are heard there
        heard = set()
        deadline = time.monotonic() + 30.0
        while heard != {n + 1, n + 2} and time.monotonic() < deadline:
            msg = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if msg is not None:
                heard.add(msg.get_srcSystem())
        assert heard == {n + 1, n + 2}, "\n".join(up.lines[-20:])
        # and each answers on its own ground port
        assert _heartbeat_from(GCS_PORT_BASE + n + 1, n + 2) is not None
        assert _interrupt(up) == 0, "\n".join(up.lines[-20:])
    finally:
        gcs.close()


def test_a_taken_port_is_refused_before_anything_starts():
    # GIVEN the ground port of instance N held by another socket
    n = _free_instance(1, 60)
    port = GCS_PORT_BASE + n
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))
        # WHEN `quadsitl up --instance N` starts
        proc = subprocess.run([*cli_argv("up", "--instance", str(n), "--no-zenoh")],
                              capture_output=True, text=True, timeout=60)
    # THEN it exits non-zero naming the port and the option that moves it, and started nothing
    assert proc.returncode == 2, proc.stderr
    assert f"udp:127.0.0.1:{port}" in proc.stderr and "--instance" in proc.stderr
    assert "nothing started" in proc.stderr
    assert "[fcu]" not in proc.stderr and "[sim]" not in proc.stderr and "pid" not in proc.stderr


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))


def test_a_new_run_in_the_same_out_directory_does_not_inherit_the_last_runs_segments(tmp_path):
    # GIVEN an --out directory where an earlier run left a restarted vehicle's segments
    from contract.csvlog import read_rows, segment_paths
    from gcs_tools.launch.up import FREE_GROUND, run_up

    out = tmp_path / "out"
    out.mkdir()
    for name in ("fcu_log.seg1.csv", "fcu_log.seg2.csv", "sim_log.seg1.csv"):
        (out / name).write_text("t_s\n99.0\n")
    # WHEN a new run writes its logs there
    r = run_up(scenario_file(tmp_path, "practical", 0.2), speed=0.0, out=out, echo=False, ground_bind=FREE_GROUND,
               zenoh=False)
    # THEN its logs are its own: no earlier segment is read as part of them
    assert r["sim_rc"] == 0 and r["fcu_rc"] == 0
    assert segment_paths(str(out / "fcu_log.csv")) == [] and segment_paths(str(out / "sim_log.csv")) == []
    assert read_rows(str(out / "sim_log.csv"))[1][0][0] == 0.0
