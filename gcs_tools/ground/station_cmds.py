"""`quadsitl mission`, `quadsitl fly` and `quadsitl telemetry`: a ground station on the
fcu's ground link (pymavlink), each from its options."""

from __future__ import annotations

import contextlib
import sys

from fcu.config import ConfigError
from fcu.vehicle.modes import mode_from_px4, px4_main_sub


@contextlib.contextmanager
def _ground(args):
    """A pymavlink connection to the vehicle (and its --tlog), closed on the way out."""
    from gcs_tools.ground.mission_client import MissionError, Tlog, connect

    try:
        conn = connect(args.url, timeout_s=args.timeout)
    except MissionError as exc:
        raise ConfigError(str(exc)) from None
    tlog = Tlog(conn, args.tlog) if args.tlog else None
    try:
        yield conn
    finally:
        if tlog:
            tlog.close()
        conn.close()


def cmd_mission(args) -> int:
    from gcs_tools.ground import mission_client as ms
    try:
        items = ms.load_mission(args.file) if args.action == "upload" else None
    except ms.MissionFileError as exc:
        raise ConfigError(str(exc)) from None  # a broken file: nothing uploaded
    with _ground(args) as conn:
        return _mission_action(args, ms, conn, items)


def _mission_action(args, ms, conn, items) -> int:
    try:
        if args.action == "upload":
            ms.upload(conn, items)
            print(f"mission: uploaded {len(items)} items from {args.file}")
        elif args.action == "download":
            got = ms.download(conn)
            home = _home_of(conn)
            (ms.save_plan if str(args.file).endswith(".plan") else ms.save_wpl)(args.file, got, home)
            print(f"mission: downloaded {len(got)} items to {args.file}")
        else:
            ms.clear(conn)
            print("mission: cleared")
        return 0
    except ms.MissionError as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 1


def _home_of(conn) -> tuple[float, float, float]:
    from gcs_tools.ground.mission_client import M

    conn.mav.command_long_send(conn.target_system, conn.target_component, M.MAV_CMD_REQUEST_MESSAGE, 0,
                               M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
    h = conn.recv_match(type="HOME_POSITION", blocking=True, timeout=3.0)
    return (h.latitude * 1e-7, h.longitude * 1e-7, h.altitude * 1e-3) if h else (0.0, 0.0, 0.0)


def cmd_fly(args) -> int:
    from gcs_tools.ground import mission_client as ms
    from gcs_tools.ground.fly import fly, format_flight

    try:
        items = ms.load_mission(args.file)
    except ms.MissionFileError as exc:
        raise ConfigError(str(exc)) from None
    with _ground(args) as conn:
        try:
            log = fly(conn, items, timeout_s=args.flight_timeout)
        except ms.MissionError as exc:
            print(f"quadsitl: error: {exc}", file=sys.stderr)
            return 1
        print(format_flight(log, items))
        return 0


def cmd_telemetry(args) -> int:
    """A live view of the ground link: mode, position, attitude, m_hat (a line per second)."""
    import math
    import time

    from gcs_tools.ground.mission_client import M

    last = {}
    end = time.monotonic() + (args.duration or 1e12)
    next_print = time.monotonic()
    with _ground(args) as conn:
        try:
            while time.monotonic() < end:
                m = conn.recv_match(blocking=True, timeout=0.2)
                if m is not None and m.get_srcSystem() == conn.target_system:
                    last[m.get_type() if m.get_type() != "NAMED_VALUE_FLOAT" else m.name] = m
                if time.monotonic() >= next_print:
                    next_print += 1.0
                    hb, p, a, mass = (last.get(k) for k in ("HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE", "MASS_EST"))
                    mode = str(mode_from_px4(*px4_main_sub(hb.custom_mode)) or "?") if hb else "-"
                    armed = "armed" if hb and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED else "disarmed"
                    pos = f"NED {p.x:+7.2f} {p.y:+7.2f} {p.z:+7.2f} m" if p else "NED -"
                    att = (f"rpy {math.degrees(a.roll):+6.1f} {math.degrees(a.pitch):+6.1f} {math.degrees(a.yaw):+6.1f} deg"
                           if a else "rpy -")
                    ms = f"m_hat {mass.value:.3f} kg" if mass else "m_hat -"
                    print(f"telemetry: {mode:<8} {armed:<8} {pos}  {att}  {ms}", flush=True)
        except KeyboardInterrupt:
            pass
    return 0
