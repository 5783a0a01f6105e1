"""The mission protocol client (pymavlink mavutil); the file formats are contract/missionfile.py.

A broken file raises MissionFileError naming the file and the item; nothing is uploaded.
Items are kept in wire form: frame, command, params 1-4, x/y (degE7), z (m), autocontinue.
In a QGC WPL file the first line (seq 0) is the home position, as QGroundControl and
MAVProxy write it; it is not uploaded.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as M  # noqa: E402

from contract.missionfile import (  # noqa: E402,F401 - the ground tools' names for them
    Item,
    MissionFileError,
    load_mission,
    load_plan,
    load_wpl,
    save_plan,
    save_wpl,
)


class MissionError(RuntimeError):
    pass


# --- the protocol client (pymavlink mavutil connection) ------------------------------------
def _recv(conn, kinds, timeout_s: float, cond=lambda m: True):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = conn.recv_match(type=kinds, blocking=True, timeout=min(0.2, max(end - time.monotonic(), 0.01)))
        if m is not None and m.get_srcSystem() == conn.target_system and cond(m):
            return m
    return None


# ArduPilot's mission item 0 is home (AP_Mission): QGroundControl and MAVProxy send a home
# item first to an ArduPilot vehicle, and its download starts with one
_HOME_ITEM = Item(M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), 0, 0, 0.0)


def home_item_first(conn) -> bool:
    """The vehicle's heartbeat says ArduPilot: its mission numbering starts with home."""
    state = getattr(conn, "sysid_state", {}).get(conn.target_system)
    return getattr(state, "mav_autopilot", None) == M.MAV_AUTOPILOT_ARDUPILOTMEGA


def upload(conn, items: list[Item], timeout_s: float = 10.0) -> None:
    """MISSION_COUNT, then one MISSION_ITEM_INT per MISSION_REQUEST(_INT), until MISSION_ACK;
    to an ArduPilot vehicle a home item first, as QGroundControl sends it."""
    if home_item_first(conn):
        items = [_HOME_ITEM, *items]
    ts, tc = conn.target_system, conn.target_component
    conn.mav.mission_count_send(ts, tc, len(items), M.MAV_MISSION_TYPE_MISSION)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = _recv(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 1.0)
        if m is None:
            conn.mav.mission_count_send(ts, tc, len(items), M.MAV_MISSION_TYPE_MISSION)
            continue
        if m.get_type() == "MISSION_ACK":
            if m.type != M.MAV_MISSION_ACCEPTED:
                raise MissionError(f"mission upload refused: {M.enums['MAV_MISSION_RESULT'][m.type].name}")
            return
        it = items[m.seq]
        conn.mav.mission_item_int_send(ts, tc, m.seq, it.frame, it.command, 0, it.autocontinue, *it.params,
                                       it.lat_e7, it.lon_e7, it.alt_m, M.MAV_MISSION_TYPE_MISSION)
    raise MissionError("mission upload timed out")


def download(conn, timeout_s: float = 10.0) -> list[Item]:
    ts, tc = conn.target_system, conn.target_component
    conn.mav.mission_request_list_send(ts, tc, M.MAV_MISSION_TYPE_MISSION)
    m = _recv(conn, "MISSION_COUNT", timeout_s)
    if m is None:
        raise MissionError("no MISSION_COUNT")
    items = []
    for seq in range(m.count):
        got = None
        for _ in range(5):
            conn.mav.mission_request_int_send(ts, tc, seq, M.MAV_MISSION_TYPE_MISSION)
            got = _recv(conn, "MISSION_ITEM_INT", 1.0, lambda x, s=seq: x.seq == s)
            if got is not None:
                break
        if got is None:
            raise MissionError(f"mission item {seq} not received")
        items.append(Item(got.frame, got.command, (got.param1, got.param2, got.param3, got.param4),
                          got.x, got.y, got.z, got.autocontinue))
    conn.mav.mission_ack_send(ts, tc, M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_MISSION)
    return items[1:] if home_item_first(conn) else items  # an ArduPilot vehicle's item 0 is home


def clear(conn, timeout_s: float = 5.0) -> None:
    conn.mav.mission_clear_all_send(conn.target_system, conn.target_component, M.MAV_MISSION_TYPE_MISSION)
    m = _recv(conn, "MISSION_ACK", timeout_s)
    if m is None or m.type != M.MAV_MISSION_ACCEPTED:
        raise MissionError("mission clear not acknowledged")


def connect(url: str, timeout_s: float = 10.0):
    """A pymavlink connection (udpout:HOST:PORT to the fcu's ground port, or udpin:...),
    with the vehicle's heartbeat seen. From then on it sends a GCS heartbeat every second,
    as QGroundControl and MAVSDK do (the vehicle's datalink-loss failsafe watches for it),
    until ``conn.close()``."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(url, source_system=255, source_component=190, dialect="common")
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.type != M.MAV_TYPE_GCS:
            conn.target_system, conn.target_component = hb.get_srcSystem(), hb.get_srcComponent()
            _keep_heartbeat(conn)
            return conn
    conn.close()
    raise MissionError(f"no vehicle heartbeat on {url} in {timeout_s:.0f} s")


def _keep_heartbeat(conn, period_s: float = 1.0) -> None:
    import threading

    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(period_s):
            try:
                conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            except (OSError, ValueError):  # the socket went away: nothing more to send
                return

    thread = threading.Thread(target=beat, name="gcs-heartbeat", daemon=True)
    thread.start()
    close = conn.close

    def close_and_stop() -> None:
        stop.set()
        thread.join(2.0)
        close()

    conn.close = close_and_stop
    conn.stop_heartbeat = stop.set  # for tests of the vehicle's datalink-loss failsafe


def command(conn, cmd: int, *params: float, timeout_s: float = 5.0) -> int:
    """COMMAND_LONG with retransmission; returns the MAV_RESULT."""
    p = list(params) + [0.0] * (7 - len(params))
    for confirmation in range(3):
        conn.mav.command_long_send(conn.target_system, conn.target_component, cmd, confirmation, *p)
        ack = _recv(conn, "COMMAND_ACK", timeout_s / 3, lambda a: a.command == cmd)
        if ack is not None:
            return ack.result
    raise MissionError(f"no COMMAND_ACK for {M.enums['MAV_CMD'][cmd].name if cmd in M.enums['MAV_CMD'] else cmd}")


class Tlog:
    """Record a connection's traffic, both ways, as a .tlog (big-endian uint64 microseconds
    then the raw MAVLink frame, per message): what mavlogdump.py and MAVExplorer read."""

    def __init__(self, conn, path: str | Path) -> None:
        import struct
        import threading

        self._fh = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._pack = struct.Struct(">Q").pack
        self._lock = threading.Lock()  # the heartbeat thread sends too
        conn.mav.set_callback(self._write)
        conn.mav.set_send_callback(self._write)

    def _write(self, msg, *args, **kwargs) -> None:
        with self._lock:
            if msg.get_type() != "BAD_DATA" and not self._fh.closed:
                self._fh.write(self._pack(int(time.time() * 1e6) & ~3) + bytes(msg.get_msgbuf()))

    def close(self) -> None:
        with self._lock:
            self._fh.close()
