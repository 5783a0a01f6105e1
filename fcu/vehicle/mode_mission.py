"""AUTO.MISSION (as PX4's ``navigator/mission.h``): the mission's items flown in turn from the
current one. DO items (speed, gripper, the land-start marker) act at once; a NAV item
becomes a leg the vehicle flies, and the mode moves on once the leg is done and the vehicle
is inside the acceptance radius (after the item's hold time). A land item is flown as the
LAND phase (reported as AUTO.MISSION), an RTL item as RTL; past the last item the vehicle
holds, still in AUTO.MISSION. Every item reached is reported (("reached", seq) events), as
PX4 does.
"""

from __future__ import annotations

import math

from fcu.vehicle.flight_mode import ModeVehicle
from fcu.vehicle.mission import (
    DO_CHANGE_SPEED,
    DO_GRIPPER,
    DO_LAND_START,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionItem,
)
from fcu.vehicle.mode_land import LAND_BELOW_M
from fcu.vehicle.modes import Mode
from fcu.vehicle.results import Result


def _speed_type(p1: float) -> int:
    """DO_CHANGE_SPEED's param1 in a mission item; a missing or unknown one (NaN, as some
    planners write) means ground speed, as before speed types were read."""
    return int(p1) if math.isfinite(p1) and p1 in (0.0, 1.0, 2.0, 3.0) else 1


class MissionMode:
    """MISSION: the mission's items, the current one and its hold time, and how far it got
    (as PX4's mission_result: the last item reached, finished) for MISSION_CURRENT's
    mission_state (mission.mission_state)."""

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

    def on_enter(self, v: ModeVehicle, first: int | None = None) -> Result:
        """Fly the mission (AUTO.MISSION) from item ``first`` (None: the current one; past the
        end: from 0); DENIED disarmed, without a mission or with an item outside the fence."""
        if not v.armed or not self.items:
            return Result.DENIED
        outside = [it.seq for it in self.items if it.pos_zup_m is not None and v.outside_fence(it.pos_zup_m)]
        if outside:
            v.text(f"mission refused: item {outside[0]} outside the geofence")
            return Result.DENIED
        if first is not None:
            if not 0 <= first < len(self.items):
                return Result.DENIED
            self.current = first
        if self.current >= len(self.items):
            self.current = 0
        v.set_mode(Mode.MISSION)
        self.start_item(v)
        return Result.ACCEPTED

    def land_start(self, v: ModeVehicle) -> Result:
        """MAV_CMD_DO_LAND_START: with a DO_LAND_START item in the mission, continue the
        mission from it (PX4's navigator: MISSION_START at the land-start index). Without one
        PX4 answers CANCELLED and does nothing; here it lands where it is, so MAVProxy's
        ``land`` lands a multicopter."""
        if not v.armed or v.landed:
            return Result.DENIED
        start = next((it.seq for it in self.items if it.command == DO_LAND_START), None)
        if start is None:
            v.text("no mission landing: landing here")
            return v.land()
        v.text(f"landing: mission item {start}")
        # the marker itself does nothing: the mission goes on from the item after it
        return self.on_enter(v, first=start + 1) if start + 1 < len(self.items) else v.land()

    def start_item(self, v: ModeVehicle) -> None:
        """Fly the current item: DO items act and are passed; the first NAV item starts its
        leg. Past the last item: "mission complete", hold."""
        if self.current < len(self.items):
            self.finished = False  # started again
        while self.current < len(self.items):
            it = self.items[self.current]
            v.events.append(("current", self.current))
            self.hold_until_s = None
            if it.command == DO_CHANGE_SPEED:
                v.change_speed(_speed_type(it.params[0]), it.params[1])
                self.advance(v)
                continue
            if it.command == DO_GRIPPER:
                v.set_gripper(grab=it.params[1] >= 0.5)
                self.advance(v)
                continue
            if it.command == DO_LAND_START:  # a marker: where MAV_CMD_DO_LAND_START jumps to
                self.advance(v)
                continue
            nav = v.navigator
            if it.command == NAV_TAKEOFF:
                if v.landed or v.mode == Mode.IDLE:
                    p, _ = nav.setpoint_now()
                    nav.fly_to((p[0], p[1], it.pos_zup_m[2]), speed=nav.climb_mps)
                else:
                    nav.fly_to(it.pos_zup_m)
            elif it.command in (NAV_WAYPOINT, NAV_LOITER_TIME):
                nav.fly_to(it.pos_zup_m, it.params[3])
            elif it.command == NAV_RETURN_TO_LAUNCH:
                v.rtl()
            elif it.command == NAV_LAND:
                p = it.pos_zup_m if it.pos_zup_m is not None else nav.setpoint_now()[0]
                nav.fly_to((p[0], p[1], v.ground_z_m - LAND_BELOW_M), speed=None)
                v.set_mode(Mode.LAND, nav_state=Mode.MISSION, why="mission land item")  # PX4: AUTO.MISSION
            return
        v.text("mission complete")
        v.set_mode(Mode.HOLD, nav_state=Mode.MISSION)  # PX4 loiters there in AUTO.MISSION

    def advance(self, v: ModeVehicle) -> None:
        """Past the current item, reported as reached: every item, DO items included, as PX4
        does (MAVSDK's mission progress and is_mission_finished count on it). Past the last
        one the mission is finished."""
        v.events.append(("reached", self.current))
        self.last_reached = self.current
        self.current += 1
        if self.current >= len(self.items):
            self.finished = True

    def on_tick(self, v: ModeVehicle, state, t_s: float) -> None:
        """In MISSION mode, each tick: on to the next item once the leg is done and the
        vehicle inside the acceptance radius (the navigator's ``arrived``) and the item's hold
        (param1, s, of a loiter or a waypoint) is over."""
        if self.current >= len(self.items) or not v.navigator.arrived(state, t_s):
            return
        it = self.items[self.current]
        if it.command == NAV_LOITER_TIME or (it.command == NAV_WAYPOINT and it.params[0] > 0):
            if self.hold_until_s is None:
                self.hold_until_s = t_s + max(0.0, it.params[0])
            if t_s < self.hold_until_s:
                return
        self.advance(v)
        self.start_item(v)

    def on_landed(self, v: ModeVehicle) -> None:
        """Touched down in LAND: a NAV_LAND item is reached, and so is a NAV_RETURN_TO_LAUNCH
        (its RTL ends in a landing)."""
        if self.current < len(self.items) and self.items[self.current].command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
            self.advance(v)

    def set_current(self, v: ModeVehicle, seq: int) -> bool:
        """Make item seq current (and fly it, in MISSION mode); False if out of range."""
        if not 0 <= seq < max(len(self.items), 1):
            return False
        self.current = seq
        if seq < len(self.items):
            self.finished = False
        v.events.append(("current", seq))
        if v.mode == Mode.MISSION:
            self.start_item(v)
        return True
