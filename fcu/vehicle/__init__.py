"""The vehicle flown from the ground (sans I/O, on sim time), as PX4 splits it.

- ``modes``: Mode and THE PX4 custom-mode table (PX4_MODE, px4_custom_mode, mode_from_px4)
- ``results``: Result, what every command returns
- ``config``: CommanderConfig (frozen, checked), its enums (LinkLossAction, FenceAction,
  StickInputMode) and TAKEOFF_ALT_RANGE_M
- ``setpoints``: Segment, Path, VelocityFollower and the leg planning
- ``navigator``: Navigator, the setpoint flown, the legs to the next one, the speed limits
- ``flight_mode``: what a flight mode is (on_enter, on_tick) and what it may use of the vehicle
- ``mode_takeoff``, ``mode_hold``, ``mode_mission``, ``mode_rtl``, ``mode_land``,
  ``mode_offboard``, ``mode_manual``: one flight mode each (TAKEOFF, HOLD, MISSION, RTL,
  LAND, OFFBOARD, POSCTL/ALTCTL); ``mode_ground``: the ground states IDLE and LANDED
- ``mission``: MissionItem, the mission commands, MISSION_CURRENT's state
- ``failsafe``: LinkTimer and the pure Failsafe (Action by precedence)
- ``failsafe_handler``: FailsafeHandler, the failsafe's flags gathered and its action applied
- ``land_detector``: LandDetector
- ``takeoff``: TakeoffHandling, the motors' spool-up after arming and the take-off ramp
- ``geofence``: the target limits (MAX_RANGE_M, ALT_RANGE_M) and the fence
- ``manual``: the sticks, their laws and the POSCTL / ALTCTL setpoints
- ``commander``: Commander, composing the navigator, the failsafe handler, the land
  detector, the take-off handling and the modes; its ``mode`` is the internal phase, its
  ``nav_state`` the mode reported (PX4's vehicle_status.nav_state)
"""

from fcu.core.trajectory import FlatOutput
from fcu.vehicle.commander import Commander
from fcu.vehicle.commander_config import (
    TAKEOFF_ALT_RANGE_M,
    CommanderConfig,
    FenceAction,
    LinkLossAction,
    StickInputMode,
)
from fcu.vehicle.failsafe import Action, Failsafe, FailsafeFlags, FailsafeReason, LinkTimer
from fcu.vehicle.geofence import ALT_RANGE_M, MAX_RANGE_M, reachable
from fcu.vehicle.land_detector import LandDetector
from fcu.vehicle.mission import (
    DO_CHANGE_SPEED,
    DO_GRIPPER,
    MISSION_COMMANDS,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionItem,
)
from fcu.vehicle.mode_mission import MissionMode
from fcu.vehicle.modes import PX4_MODE, Mode, mode_from_px4, px4_custom_mode, px4_main_sub
from fcu.vehicle.navigator import Navigator
from fcu.vehicle.results import Result
from fcu.vehicle.setpoints import (
    PEAK_ACC,
    PEAK_JERK,
    PEAK_VEL,
    RAMP_ACC,
    RAMP_JERK,
    Path,
    Segment,
    VelocityFollower,
)
from fcu.vehicle.speeds import SPEED_MAX_MPS, SPEED_MIN_MPS

Vec3 = tuple[float, float, float]

# the modes by name, as before they were an enum
DISARMED, IDLE, TAKEOFF, HOLD, MISSION, OFFBOARD, RTL, LAND, LANDED = (
    Mode.DISARMED, Mode.IDLE, Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.OFFBOARD, Mode.RTL, Mode.LAND,
    Mode.LANDED)

__all__ = [
    "ALT_RANGE_M", "DISARMED", "DO_CHANGE_SPEED", "DO_GRIPPER", "HOLD", "IDLE",
    "LAND", "LANDED", "MAX_RANGE_M", "MISSION", "MISSION_COMMANDS", "NAV_LAND", "NAV_LOITER_TIME",
    "NAV_RETURN_TO_LAUNCH", "NAV_TAKEOFF", "NAV_WAYPOINT", "OFFBOARD", "PEAK_ACC", "PEAK_JERK", "PEAK_VEL",
    "PX4_MODE", "RAMP_ACC", "RAMP_JERK", "RTL", "SPEED_MAX_MPS", "SPEED_MIN_MPS", "TAKEOFF", "TAKEOFF_ALT_RANGE_M", "Action",
    "Commander", "CommanderConfig", "Failsafe", "FailsafeFlags", "FailsafeReason", "FenceAction", "FlatOutput",
    "LandDetector", "LinkLossAction", "StickInputMode",
    "LinkTimer", "MissionItem", "MissionMode", "Mode", "Navigator", "Path", "Result", "Segment", "Vec3", "VelocityFollower",
    "mode_from_px4", "px4_custom_mode", "px4_main_sub", "reachable",
]
