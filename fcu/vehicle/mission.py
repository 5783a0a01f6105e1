"""The mission as a plan: its items (MISSION_ITEM_INT in local zup), the commands flown, and
MISSION_CURRENT's state derived from how far the mission got. The mission mode that flies
the items is ``mode_mission`` (MissionMode).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import TYPE_CHECKING

from fcu.vehicle.modes import Mode

if TYPE_CHECKING:
    from fcu.vehicle.mode_mission import MissionMode

Vec3 = tuple[float, float, float]

# Mission item commands we fly (MAV_CMD values)
NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 19, 20, 21, 22
DO_CHANGE_SPEED, DO_LAND_START, DO_GRIPPER = 178, 189, 211
MISSION_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF,
                    DO_CHANGE_SPEED, DO_LAND_START, DO_GRIPPER)
DO_ITEMS = (DO_CHANGE_SPEED, DO_LAND_START, DO_GRIPPER)  # act (or mark) at once, no leg of their own


class MissionState(enum.IntEnum):
    """MAVLink's MISSION_STATE (MISSION_CURRENT.mission_state), as PX4 derives it."""

    UNKNOWN = 0  # a mission started, not finished, flown in neither MISSION nor HOLD (RTL, LAND ...)
    NO_MISSION = 1
    NOT_STARTED = 2  # no item reached yet
    ACTIVE = 3  # flying it (MISSION)
    PAUSED = 4  # started, now in HOLD (PX4: AUTO.LOITER)
    COMPLETE = 5  # past its last item


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item with its position already in local zup (m); ``raw`` keeps the wire
    fields for download.

    Attributes
    ----------
    seq : int
        Its index in the mission.
    command : int
        MAV_CMD (one of MISSION_COMMANDS).
    pos_zup_m : Vec3 or None
        The item's position (zup, m); None for items without one.
    params : tuple of 4 float
        param1..param4 as on the wire (NaN: unset).
    raw : tuple
        The MISSION_ITEM_INT fields, for a download.
    """

    seq: int
    command: int
    pos_zup_m: Vec3 | None
    params: tuple[float, float, float, float]
    raw: tuple = ()


def mission_state(runner: MissionMode, nav_state: Mode) -> MissionState:
    """The mission's state as PX4's mavlink_mission reports it (get_mission_state): from
    the items reached and the reported mode (the Commander's ``nav_state``: AUTO.MISSION
    through its land item). With no mission PX4 says UNKNOWN; we say NO_MISSION, the value
    MAVLink defines for it (MISSION_CURRENT.total is UINT16_MAX either way)."""
    if not runner.items:
        return MissionState.NO_MISSION
    if runner.finished:
        return MissionState.COMPLETE
    if runner.last_reached < 0:
        return MissionState.NOT_STARTED
    if nav_state == Mode.MISSION:
        return MissionState.ACTIVE
    if nav_state == Mode.HOLD:
        return MissionState.PAUSED
    return MissionState.UNKNOWN
