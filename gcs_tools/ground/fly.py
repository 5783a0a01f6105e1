"""`quadsitl fly FILE`: upload a mission, arm, start it, wait until landed and disarmed,
then a table per waypoint and the m_hat timeline. pymavlink's mavutil, as any ground script."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from gcs_tools.ground.mission_client import M, MissionError, command, upload


@dataclass
class FlightLog:
    reached: list[tuple[int, float]] = field(default_factory=list)  # (seq, t_s of sim time)
    mass: list[tuple[float, float]] = field(default_factory=list)  # (t_s, m_hat kg)
    texts: list[tuple[float, str]] = field(default_factory=list)
    landed_disarmed_s: float | None = None
    armed_seen: bool = False


READY_TIMEOUT_S = 60.0  # wall s: a cold first start compiles the plant and the core first


def wait_ready_to_arm(conn, timeout_s: float = READY_TIMEOUT_S) -> None:
    """Until the vehicle's SYS_STATUS reports its pre-arm checks healthy
    (MAV_SYS_STATUS_PREARM_CHECK in onboard_control_sensors_health: MAVSDK's
    ``health.is_armable``), as a ground station waits before it arms; MissionError after
    ``timeout_s`` of wall time. Other messages received meanwhile are dropped."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=0.5)
        if (m is not None and m.get_srcSystem() == conn.target_system
                and m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK):
            return
    raise MissionError(f"the vehicle was not ready to arm within {timeout_s:.0f} s "
                       "(its pre-arm check: a state from the sim, or its estimator initialised)")


def fly(conn, items, *, timeout_s: float = 300.0, progress=None) -> FlightLog:
    """Upload, wait until the vehicle is ready to arm, arm, MISSION_START; follow until
    disarmed on the ground (bounded by timeout_s of wall time). ``progress(t_s, seq, n)`` is
    called as it goes."""
    upload(conn, items)
    log = FlightLog()
    wait_ready_to_arm(conn, min(timeout_s, READY_TIMEOUT_S))
    if command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != M.MAV_RESULT_ACCEPTED:
        raise MissionError("arming refused")
    if command(conn, M.MAV_CMD_MISSION_START, 0, 0) != M.MAV_RESULT_ACCEPTED:
        raise MissionError("mission start refused")
    t_s = 0.0
    end = time.monotonic() + timeout_s
    kinds = ["HEARTBEAT", "MISSION_ITEM_REACHED", "NAMED_VALUE_FLOAT", "STATUSTEXT", "ATTITUDE"]
    while time.monotonic() < end:
        m = conn.recv_match(type=kinds, blocking=True, timeout=0.5)
        if m is None or m.get_srcSystem() != conn.target_system:
            continue
        kind = m.get_type()
        if hasattr(m, "time_boot_ms"):
            t_s = m.time_boot_ms * 1e-3
        if kind == "NAMED_VALUE_FLOAT" and m.name == "MASS_EST":
            log.mass.append((t_s, m.value))
        elif kind == "MISSION_ITEM_REACHED":
            log.reached.append((m.seq, t_s))
            if progress is not None:
                progress(t_s, m.seq, len(items))
        elif kind == "STATUSTEXT":
            log.texts.append((t_s, m.text))
        elif kind == "HEARTBEAT":
            armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            log.armed_seen |= armed
            if log.armed_seen and not armed:
                log.landed_disarmed_s = t_s
                return log
    raise MissionError(f"the flight did not end (landed and disarmed) within {timeout_s:.0f} s")


def format_flight(log: FlightLog, items) -> str:
    names = {16: "WAYPOINT", 19: "LOITER_TIME", 20: "RTL", 21: "LAND", 22: "TAKEOFF", 178: "CHANGE_SPEED",
             211: "GRIPPER"}
    lines = ["seq  item           reached at (sim s)"]
    reached = dict(log.reached)
    for i, it in enumerate(items):
        t = reached.get(i)
        lines.append(f"{i:3d}  {names.get(it.command, it.command):<14} {'-' if t is None else f'{t:8.2f}'}")
    if log.mass:
        lines.append("m_hat timeline (kg): " + ", ".join(
            f"{t:.0f}s {m:.3f}" for t, m in log.mass[:: max(1, len(log.mass) // 12)]))
    if log.landed_disarmed_s is not None:
        lines.append(f"landed and disarmed at {log.landed_disarmed_s:.2f} s")
    return "\n".join(lines)
