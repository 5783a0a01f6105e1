"""The mission: its items and the runner that flies them (as PX4's navigator/mission.h).

The runner walks the items from ``current``: DO items (speed, gripper) act at once, a NAV
item becomes a leg the vehicle flies; the Commander calls ``on_tick`` in MISSION mode and
the runner moves on once the leg is done and the vehicle is inside the acceptance radius
(after the item's hold time). It drives the vehicle through the small ``MissionVehicle``
interface, which the Commander implements.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Protocol

from fcu.vehicle.modes import Mode
from fcu.vehicle.navigator import Navigator
from fcu.vehicle.results import Result

Vec3 = tuple[float, float, float]

# Mission item commands we fly (MAV_CMD values)
NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 19, 20, 21, 22
DO_CHANGE_SPEED, DO_LAND_START, DO_GRIPPER = 178, 189, 211
MISSION_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF,
                    DO_CHANGE_SPEED, DO_LAND_START, DO_GRIPPER)
DO_ITEMS = (DO_CHANGE_SPEED, DO_LAND_START, DO_GRIPPER)  # act (or mark) at once, no leg of their own
LAND_BELOW_M = 0.3  # a landing aims this far below the ground: it ends on the ground, not above it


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


class MissionVehicle(Protocol):
    """What the mission runner needs of the vehicle (the Commander)."""

    events: list
    mode: Mode
    armed: bool
    navigator: Navigator

    @property
    def ground_z_m(self) -> float: ...

    @property
    def landed(self) -> bool: ...

    def rtl(self) -> Result: ...

    def land(self) -> Result: ...

    def outside_fence(self, p: Vec3, margin_m: float = 0.0) -> bool: ...

    def set_mode(self, mode: Mode, nav_state: Mode | None = None, why: str | None = None) -> None: ...

    def set_gripper(self, grab: bool) -> Result: ...

    def change_speed(self, speed_type: int, speed_mps: float) -> Result: ...

    def text(self, text: str) -> None: ...


def _speed_type(p1: float) -> int:
    """DO_CHANGE_SPEED's param1 in a mission item; a missing or unknown one (NaN, as some
    planners write) means ground speed, as before speed types were read."""
    return int(p1) if math.isfinite(p1) and p1 in (0.0, 1.0, 2.0, 3.0) else 1


class MissionRunner:
    """The mission's items, the current one and its hold time, and how far it got (as PX4's
    mission_result: the last item reached, finished) for MISSION_CURRENT's mission_state."""

    def __init__(self) -> None:
        self._items: list[MissionItem] = []
        self.current = 0
        self.hold_until_s: float | None = None  # end of the current item's hold (NAV_LOITER_TIME, param1)
        self.last_reached = -1  # the last item reached (-1: none since the mission was set)
        self.finished = False  # past its last item

    @property
    def items(self) -> list[MissionItem]:
        return self._items

    @items.setter
    def items(self, items: list[MissionItem]) -> None:
        """A new (or cleared) mission: nothing of it reached yet."""
        self._items = items
        self.last_reached, self.finished = -1, False

    def start(self, nav: MissionVehicle, first: int | None = None) -> Result:
        """Fly the mission (AUTO.MISSION) from item ``first`` (None: the current one; past the
        end: from 0); DENIED disarmed, without a mission or with an item outside the fence."""
        if not nav.armed or not self.items:
            return Result.DENIED
        outside = [it.seq for it in self.items if it.pos_zup_m is not None and nav.outside_fence(it.pos_zup_m)]
        if outside:
            nav.text(f"mission refused: item {outside[0]} outside the geofence")
            return Result.DENIED
        if first is not None:
            if not 0 <= first < len(self.items):
                return Result.DENIED
            self.current = first
        if self.current >= len(self.items):
            self.current = 0
        nav.set_mode(Mode.MISSION)
        self.start_item(nav)
        return Result.ACCEPTED

    def land_start(self, nav: MissionVehicle) -> Result:
        """MAV_CMD_DO_LAND_START: with a DO_LAND_START item in the mission, continue the
        mission from it (PX4's navigator: MISSION_START at the land-start index). Without one
        PX4 answers CANCELLED and does nothing; here it lands where it is, so MAVProxy's
        ``land`` lands a multicopter."""
        if not nav.armed or nav.landed:
            return Result.DENIED
        start = next((it.seq for it in self.items if it.command == DO_LAND_START), None)
        if start is None:
            nav.text("no mission landing: landing here")
            return nav.land()
        nav.text(f"landing: mission item {start}")
        # the marker itself does nothing: the mission goes on from the item after it
        return self.start(nav, first=start + 1) if start + 1 < len(self.items) else nav.land()

    def start_item(self, nav: MissionVehicle) -> None:
        """Fly the current item: DO items act and are passed; the first NAV item starts its
        leg. Past the last item: "mission complete", hold."""
        if self.current < len(self.items):
            self.finished = False  # started again
        while self.current < len(self.items):
            it = self.items[self.current]
            nav.events.append(("current", self.current))
            self.hold_until_s = None
            if it.command == DO_CHANGE_SPEED:
                nav.change_speed(_speed_type(it.params[0]), it.params[1])
                self.advance(nav)
                continue
            if it.command == DO_GRIPPER:
                nav.set_gripper(grab=it.params[1] >= 0.5)
                self.advance(nav)
                continue
            if it.command == DO_LAND_START:  # a marker: where MAV_CMD_DO_LAND_START jumps to
                self.advance(nav)
                continue
            n = nav.navigator
            if it.command == NAV_TAKEOFF:
                if nav.landed or nav.mode == Mode.IDLE:
                    p, _ = n.setpoint_now()
                    n.fly_to((p[0], p[1], it.pos_zup_m[2]), speed=n.climb_mps)
                else:
                    n.fly_to(it.pos_zup_m)
            elif it.command in (NAV_WAYPOINT, NAV_LOITER_TIME):
                n.fly_to(it.pos_zup_m, it.params[3])
            elif it.command == NAV_RETURN_TO_LAUNCH:
                nav.rtl()
            elif it.command == NAV_LAND:
                p = it.pos_zup_m if it.pos_zup_m is not None else n.setpoint_now()[0]
                n.fly_to((p[0], p[1], nav.ground_z_m - LAND_BELOW_M), speed=None)
                nav.set_mode(Mode.LAND, nav_state=Mode.MISSION, why="mission land item")  # PX4: AUTO.MISSION
            return
        nav.text("mission complete")
        nav.set_mode(Mode.HOLD, nav_state=Mode.MISSION)  # PX4 loiters there in AUTO.MISSION

    def advance(self, nav: MissionVehicle) -> None:
        """Past the current item, reported as reached: every item, DO items included, as PX4
        does (MAVSDK's mission progress and is_mission_finished count on it). Past the last
        one the mission is finished."""
        nav.events.append(("reached", self.current))
        self.last_reached = self.current
        self.current += 1
        if self.current >= len(self.items):
            self.finished = True

    def on_tick(self, nav: MissionVehicle, t_s: float, arrived: bool) -> None:
        """In MISSION mode, each tick: on to the next item once the leg is done and the
        vehicle inside the acceptance radius (``arrived``) and the item's hold (param1, s,
        of a loiter or a waypoint) is over."""
        if self.current >= len(self.items) or not arrived:
            return
        it = self.items[self.current]
        if it.command == NAV_LOITER_TIME or (it.command == NAV_WAYPOINT and it.params[0] > 0):
            if self.hold_until_s is None:
                self.hold_until_s = t_s + max(0.0, it.params[0])
            if t_s < self.hold_until_s:
                return
        self.advance(nav)
        self.start_item(nav)

    def on_landed(self, nav: MissionVehicle) -> None:
        """Touched down in LAND: a NAV_LAND item is reached, and so is a NAV_RETURN_TO_LAUNCH
        (its RTL ends in a landing)."""
        if self.current < len(self.items) and self.items[self.current].command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
            self.advance(nav)

    def set_current(self, nav: MissionVehicle, seq: int) -> bool:
        """Make item seq current (and fly it, in MISSION mode); False if out of range."""
        if not 0 <= seq < max(len(self.items), 1):
            return False
        self.current = seq
        if seq < len(self.items):
            self.finished = False
        nav.events.append(("current", seq))
        if nav.mode == Mode.MISSION:
            self.start_item(nav)
        return True


def mission_state(runner: MissionRunner, nav_state: Mode) -> MissionState:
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
