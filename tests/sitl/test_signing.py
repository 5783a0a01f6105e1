"""MAVLink 2 signing on the ground link (pymavlink's signing on the client side): with
--signing-key, unsigned, wrongly signed and replayed messages that change anything are
refused and counted, read-only requests still answer, telemetry is signed, and
SETUP_SIGNING is taken only on a link started as trusted. The key never appears in a log."""

from __future__ import annotations

import os
import random
import re
import socket
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from contract.urls import GCS_PORT_LINE

from .conftest import start_fcu  # noqa: E402

M = mavutil.mavlink
# a sysid of its own: another test's vehicle (sysid 1) that still sends to a port the OS
# has since given one of these clients must not be taken for this one (seen under xdist)
SYSID = 77


def _client(port: int, key: bytes | None, sysid: int = 255):
    c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=190)
    if key is not None:
        c.setup_signing(key, sign_outgoing=True)
    c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return c


def _recv(c, kind, pred, timeout_s):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = c.recv_match(type=kind, blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == SYSID and pred(m):
            return m
    return None


def _tilt(c) -> float:
    c.mav.param_request_read_send(SYSID, 1, b"QS_TILT_MAX", -1)
    got = _recv(c, "PARAM_VALUE", lambda p: p.param_id == "QS_TILT_MAX", 5)
    assert got is not None
    return got.param_value


@pytest.fixture
def signed_vehicle(tmp_path, procs):
    key = random.Random(1).randbytes(32)
    (tmp_path / "key").write_bytes(key)

    def start(*extra):
        fcu, port = start_fcu(procs, "demo", "--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0",
                              "--gcs", "udp:127.0.0.1:9", "--signing-key", str(tmp_path / "key"),
                              "--sysid", str(SYSID), *extra)
        m = fcu.wait_line(GCS_PORT_LINE, 10.0)
        assert m, fcu.lines
        procs("sim", "sim", "--scenario", "demo", "--fcu", f"udp:127.0.0.1:{port}", "--speed", "1", "--no-zenoh",
              "--sysid", str(SYSID))
        return fcu, int(m.group(2))
    return key, start


def test_unsigned_wrong_key_and_replayed_changes_are_refused(signed_vehicle):
    key, start = signed_vehicle
    fcu, port = start()
    good = _client(port, key)
    plain = _client(port, None, sysid=254)
    wrong = _client(port, random.Random(2).randbytes(32), sysid=253)
    try:
        # telemetry is signed with our key (the signed client refuses anything else)
        hb = _recv(good, "HEARTBEAT", lambda h: True, 5)
        assert hb is not None and hb._signed
        # read-only requests answer unsigned peers; changes from them do nothing
        assert _tilt(plain) == pytest.approx(35.0)
        for c in (plain, wrong):
            c.mav.param_set_send(SYSID, 1, b"QS_TILT_MAX", 20.0, M.MAV_PARAM_TYPE_REAL32)
            c.mav.command_long_send(SYSID, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            assert _recv(c, "COMMAND_ACK", lambda a: True, 1.5) is None
        assert _tilt(good) == pytest.approx(35.0)
        assert _recv(good, "HEARTBEAT", lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 3)
        # the signed client is obeyed
        good.mav.param_set_send(SYSID, 1, b"QS_TILT_MAX", 31.0, M.MAV_PARAM_TYPE_REAL32)
        assert _recv(good, "PARAM_VALUE", lambda p: p.param_id == "QS_TILT_MAX" and p.param_value == 31.0, 5)
        # a replay of a signed frame (an old timestamp) is refused
        old = good.mav.param_set_encode(SYSID, 1, b"QS_TILT_MAX", 33.0, M.MAV_PARAM_TYPE_REAL32).pack(good.mav)
        good.mav.param_set_send(SYSID, 1, b"QS_TILT_MAX", 32.0, M.MAV_PARAM_TYPE_REAL32)
        assert _recv(good, "PARAM_VALUE", lambda p: p.param_id == "QS_TILT_MAX" and p.param_value == 32.0, 5)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.sendto(old, ("127.0.0.1", port))
        time.sleep(0.5)
        assert _tilt(good) == pytest.approx(32.0)
        # SETUP_SIGNING on a link not started as trusted: refused, said so
        good.mav.setup_signing_send(SYSID, 1, list(random.Random(3).randbytes(32)), 0)
        assert _recv(good, "STATUSTEXT", lambda t: "SETUP_SIGNING refused" in t.text, 5)
        good.mav.command_long_send(SYSID, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = _recv(good, "COMMAND_ACK", lambda a: a.command == M.MAV_CMD_COMPONENT_ARM_DISARM, 5)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED  # the old key still rules
    finally:
        for c in (good, plain, wrong):
            c.close()
    fcu.stop()
    log = "\n".join(fcu.lines)
    assert re.search(r"unsigned COMMAND_LONG from 254/190 .* refused", log)
    assert re.search(r"bad signature PARAM_SET from 253/190 .* refused", log)
    assert re.search(r"replay PARAM_SET from 255/190 .* refused", log)
    assert key.hex() not in log and repr(key) not in log
    stop = next(line for line in fcu.lines if line.startswith("fcu: stopped:"))
    assert int(re.search(r"ground link: .* (\d+) rejected", stop).group(1)) >= 6


def test_setup_signing_on_a_trusted_link_changes_the_key(signed_vehicle):
    key, start = signed_vehicle
    fcu, port = start("--signing-trusted")
    new = random.Random(4).randbytes(32)
    old_client = _client(port, key)
    try:
        assert _recv(old_client, "HEARTBEAT", lambda h: True, 5)
        old_client.mav.setup_signing_send(SYSID, 1, list(new), 0)
        time.sleep(0.5)  # (the old client cannot read the answer: it is signed with the new key)
        new_client = _client(port, new, sysid=250)
        try:
            new_client.mav.param_set_send(SYSID, 1, b"QS_TILT_MAX", 25.0, M.MAV_PARAM_TYPE_REAL32)
            got = _recv(new_client, "PARAM_VALUE", lambda p: p.param_id == "QS_TILT_MAX" and p.param_value == 25.0, 5)
            assert got is not None and got._signed
            old_client.mav.param_set_send(SYSID, 1, b"QS_TILT_MAX", 15.0, M.MAV_PARAM_TYPE_REAL32)  # the old key
            time.sleep(0.5)
            assert _tilt(new_client) == pytest.approx(25.0)
        finally:
            new_client.close()
    finally:
        old_client.close()
    assert any("signing key set by SETUP_SIGNING" in line for line in fcu.lines)
    assert new.hex() not in "\n".join(fcu.lines)
