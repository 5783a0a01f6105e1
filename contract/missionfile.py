"""Mission files (QGroundControl .plan and QGC WPL 110), shared by the ground tools and the
vehicle's own scripted ground station (fcu.script): both read the same files.

A broken file raises MissionFileError naming the file and the item. Items are kept in wire
form: frame, command, params 1-4, x/y (degE7), z (m), autocontinue. In a QGC WPL file the
first line (seq 0) is the home position, as QGroundControl and MAVProxy write it; it is not
uploaded.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from contract.codec import mavlink as M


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
