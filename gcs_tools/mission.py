"""Mission files (QGroundControl .plan and QGC WPL 110) and the mission protocol client.

A broken file raises MissionFileError naming the file and the item; nothing is uploaded.
Items are kept in wire form: frame, command, params 1-4, x/y (degE7), z (m), autocontinue.
In a QGC WPL file the first line (seq 0) is the home position, as QGroundControl and
MAVProxy write it; it is not uploaded.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as M  # noqa: E402


class MissionFileError(ValueError):
    pass


class MissionError(RuntimeError):
    pass


@dataclass(frozen=True, slots=True)
class Item:
    frame: int
    command: int
    params: tuple[float, float, float, float]
    lat_e7: int
    lon_e7: int
    alt_m: float
    autocontinue: int = 1


def _num(v, where: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise MissionFileError(f"{where}: {v!r} is not a number")
    return float(v)


def load_plan(path: str | Path) -> list[Item]:
    """QGroundControl .plan (JSON): mission.items of SimpleItem."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(f"{path}: cannot be read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise MissionFileError(f"{path}: not a QGroundControl plan (fileType is not \"Plan\")")
    items_raw = data.get("mission", {}).get("items")
    if not isinstance(items_raw, list):
        raise MissionFileError(f"{path}: mission.items is missing")
    items = []
    for i, it in enumerate(items_raw):
        where = f"{path}: mission item {i}"
        if not isinstance(it, dict) or it.get("type") != "SimpleItem":
            raise MissionFileError(f"{where}: only SimpleItem is supported, got {it.get('type') if isinstance(it, dict) else it!r}")
        params = it.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise MissionFileError(f"{where}: params must be a list of 7")
        p = [_num(v, f"{where} params[{k}]") for k, v in enumerate(params)]
        cmd, frame = it.get("command"), it.get("frame")
        if not isinstance(cmd, int) or not isinstance(frame, int):
            raise MissionFileError(f"{where}: command and frame must be integers")
        items.append(_item(frame, cmd, p, int(bool(it.get("autoContinue", True))), where))
    return items


def _item(frame: int, cmd: int, p: list[float], autocontinue: int, where: str) -> Item:
    lat, lon = p[4], p[5]
    if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
            if not (cmd in (20, 21, 178, 211) and (not math.isfinite(lat) or lat == 0)):
                raise MissionFileError(f"{where}: latitude/longitude {lat!r}, {lon!r} out of range")
        frame = {M.MAV_FRAME_GLOBAL: M.MAV_FRAME_GLOBAL_INT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}.get(frame, frame)
    lat_e7 = round(lat * 1e7) if math.isfinite(lat) else 0
    lon_e7 = round(lon * 1e7) if math.isfinite(lon) else 0
    alt = p[6] if math.isfinite(p[6]) else 0.0
    return Item(frame, cmd, (p[0], p[1], p[2], p[3]), lat_e7, lon_e7, alt, autocontinue)


def load_wpl(path: str | Path) -> list[Item]:
    """QGC WPL 110: a header line, then tab-separated
    seq current frame command p1 p2 p3 p4 lat lon alt autocontinue. Line seq 0 is home."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(f"{path}: cannot be read: {exc}") from None
    if not lines or not lines[0].strip().startswith("QGC WPL 110"):
        raise MissionFileError(f"{path}: not a QGC WPL 110 file (first line {lines[0][:30] if lines else ''!r})")
    items = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split()
        where = f"{path}: line {n}"
        if len(f) != 12:
            raise MissionFileError(f"{where}: expected 12 fields, got {len(f)}")
        try:
            seq, _cur, frame, cmd = (int(x) for x in f[:4])
            p = [float(x) for x in f[4:11]]
            auto = int(f[11])
        except ValueError:
            raise MissionFileError(f"{where}: not numbers") from None
        if seq == 0:
            continue  # home
        items.append(_item(frame, cmd, p, auto, where))
    return items


def load_mission(path: str | Path) -> list[Item]:
    text_start = Path(path).read_bytes()[:20] if Path(path).exists() else b""
    if Path(path).suffix == ".plan" or text_start.lstrip().startswith(b"{"):
        return load_plan(path)
    return load_wpl(path)


def save_plan(path: str | Path, items: list[Item], home: tuple[float, float, float]) -> None:
    def p7(it: Item):
        vals = [*it.params, it.lat_e7 * 1e-7, it.lon_e7 * 1e-7, it.alt_m]
        return [None if isinstance(v, float) and not math.isfinite(v) else v for v in vals]

    plan = {"fileType": "Plan", "groundStation": "quadsitl", "version": 1,
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 2,
                        "hoverSpeed": 2, "plannedHomePosition": list(home),
                        "items": [{"type": "SimpleItem", "command": it.command, "frame": it.frame,
                                   "params": p7(it), "autoContinue": bool(it.autocontinue),
                                   "doJumpId": i + 1} for i, it in enumerate(items)]},
            "geoFence": {"version": 2, "circles": [], "polygons": []},
            "rallyPoints": {"version": 2, "points": []}}
    Path(path).write_text(json.dumps(plan, indent=2))


def save_wpl(path: str | Path, items: list[Item], home: tuple[float, float, float]) -> None:
    rows = ["QGC WPL 110", "\t".join(map(str, [0, 1, 0, 16, 0, 0, 0, 0, *home, 1]))]
    for i, it in enumerate(items, start=1):
        rows.append("\t".join(map(str, [i, 0, it.frame, it.command, *it.params, it.lat_e7 * 1e-7,
                                         it.lon_e7 * 1e-7, it.alt_m, it.autocontinue])))
    Path(path).write_text("\n".join(rows) + "\n")


# --- the protocol client (pymavlink mavutil connection) ------------------------------------
def _recv(conn, kinds, timeout_s: float, cond=lambda m: True):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = conn.recv_match(type=kinds, blocking=True, timeout=min(0.2, max(end - time.monotonic(), 0.01)))
        if m is not None and m.get_srcSystem() == conn.target_system and cond(m):
            return m
    return None


def upload(conn, items: list[Item], timeout_s: float = 10.0) -> None:
    """MISSION_COUNT, then one MISSION_ITEM_INT per MISSION_REQUEST(_INT), until MISSION_ACK."""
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
    return items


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
