"""ArduCopter's dialect of the vehicle's modes (DESIGN 7b): THE one table of Copter mode
numbers, and which Copter mode the heartbeat reports.

The vehicle keeps its own modes (fcu.vehicle.modes, PX4's); this table says what each Copter
mode number (ArduCopter/mode.h, ``Mode::Number``) is on this vehicle:

=========  ==  ==================  =================================================
Copter     #   flown as             why
=========  ==  ==================  =================================================
STABILIZE  0   refused              attitude with manual throttle: no attitude-only modes
ACRO       1   refused              body rates: no rate-only modes
ALT_HOLD   2   ALTCTL               sticks tilt, automatic throttle holds the height
AUTO       3   MISSION              the uploaded mission (item 0 is home, ArduPilot's)
GUIDED     4   HOLD (+ OFFBOARD,    holds, takes MAV_CMD_NAV_TAKEOFF, DO_REPOSITION and
               TAKEOFF)             SET_POSITION_TARGET_* (a velocity target: OFFBOARD)
LOITER     5   POSCTL               sticks -> velocity, centred: brake and hold
RTL        6   RTL                  home at the RTL altitude, land there
LAND       9   LAND                 land where it is
POSHOLD    16  POSCTL               Copter's POSHOLD brakes on centred sticks as POSCTL does
BRAKE      17  HOLD                 stop and hold, no pilot input
SMART_RTL  21  RTL                  no path memory here: straight home (RTL)
others         refused              known to ArduCopter, not flown by this vehicle
=========  ==  ==================  =================================================

The heartbeat reports the Copter mode last selected while the vehicle flies what it maps
to (GUIDED through its take-off and velocity targets, BRAKE while holding); when the vehicle
changes mode by itself (a failsafe's RTL, a landing) the Copter mode of the new one
(``REPORTED``); disarmed, the mode stays (ArduCopter never changes mode on disarming).
Pure: no I/O.
"""

from __future__ import annotations

from enum import IntEnum

from fcu.vehicle.modes import Mode


class CopterMode(IntEnum):
    """ArduCopter/mode.h ``Mode::Number`` (pymavlink's mode_mapping_acm names them the same)."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    CIRCLE = 7
    LAND = 9
    DRIFT = 11
    SPORT = 13
    FLIP = 14
    AUTOTUNE = 15
    POSHOLD = 16
    BRAKE = 17
    THROW = 18
    AVOID_ADSB = 19
    GUIDED_NOGPS = 20
    SMART_RTL = 21
    FLOWHOLD = 22
    FOLLOW = 23
    ZIGZAG = 24
    SYSTEMID = 25
    AUTOROTATE = 26
    AUTO_RTL = 27
    TURTLE = 28


C = CopterMode
FLOWN: dict[CopterMode, Mode] = {
    C.ALT_HOLD: Mode.ALTCTL, C.AUTO: Mode.MISSION, C.GUIDED: Mode.HOLD, C.LOITER: Mode.POSCTL,
    C.RTL: Mode.RTL, C.LAND: Mode.LAND, C.POSHOLD: Mode.POSCTL, C.BRAKE: Mode.HOLD, C.SMART_RTL: Mode.RTL,
}
"""The vehicle mode each Copter mode selects (``Commander.select_mode``)."""

_ATTITUDE_ONLY = (C.STABILIZE, C.ACRO, C.DRIFT, C.SPORT, C.FLIP)
REFUSED: dict[CopterMode, str] = {
    **{m: f"{m.name} refused: no attitude-only modes" for m in _ATTITUDE_ONLY},
    **{m: f"{m.name} refused: not flown here" for m in C if m not in FLOWN and m not in _ATTITUDE_ONLY},
}
"""Copter modes a ground station may ask for that the vehicle never flies, and why."""

KEPT_IN: dict[CopterMode, frozenset[Mode]] = {
    C.GUIDED: frozenset({Mode.HOLD, Mode.TAKEOFF, Mode.OFFBOARD}),
    C.BRAKE: frozenset({Mode.HOLD}),
    C.ALT_HOLD: frozenset({Mode.ALTCTL}),
    C.AUTO: frozenset({Mode.MISSION}),
    C.LOITER: frozenset({Mode.POSCTL}),
    C.POSHOLD: frozenset({Mode.POSCTL}),
    C.RTL: frozenset({Mode.RTL}),
    C.SMART_RTL: frozenset({Mode.RTL}),
    C.LAND: frozenset({Mode.LAND}),
}
"""The vehicle modes (its ``nav_state``) through which a selected Copter mode is still reported."""

REPORTED: dict[Mode, CopterMode] = {
    Mode.HOLD: C.GUIDED, Mode.TAKEOFF: C.GUIDED, Mode.OFFBOARD: C.GUIDED, Mode.MISSION: C.AUTO,
    Mode.RTL: C.RTL, Mode.LAND: C.LAND, Mode.POSCTL: C.LOITER, Mode.ALTCTL: C.ALT_HOLD,
}
"""The Copter mode of a vehicle mode the vehicle entered by itself (HOLD takes gotos and
take-offs as GUIDED does, so it reports GUIDED)."""

ARMABLE = frozenset({C.ALT_HOLD, C.GUIDED, C.LOITER, C.POSHOLD})
"""Copter modes that allow arming (each mode's ``allows_arming``: not AUTO without
AUTO_OPTIONS, not RTL, SMART_RTL, LAND or BRAKE), of those flown here."""

USER_TAKEOFF = frozenset({C.GUIDED})
"""Where MAV_CMD_NAV_TAKEOFF is taken: ArduCopter takes it in GUIDED (and as a pilot
take-off in LOITER, POSHOLD, ALT_HOLD, which fly sticks here); only GUIDED here."""

GUIDED_FLAGS = frozenset({C.AUTO, C.RTL, C.LOITER, C.GUIDED, C.CIRCLE, C.POSHOLD, C.BRAKE, C.SMART_RTL,
                          C.AVOID_ADSB, C.FOLLOW})
"""Modes whose heartbeat base_mode has MAV_MODE_FLAG_GUIDED_ENABLED (ArduCopter's
GCS_MAVLINK_Copter::base_mode)."""

# MAVLink's MAV_MODE_FLAG bits (common.xml), kept here so the table needs no codec
_SAFETY_ARMED, _MANUAL_INPUT, _STABILIZE, _GUIDED, _CUSTOM = 128, 64, 16, 8, 1


def copter_base_mode(mode: CopterMode, armed: bool) -> int:
    """HEARTBEAT.base_mode as ArduCopter sets it: STABILIZE_ENABLED and MANUAL_INPUT_ENABLED
    always, GUIDED_ENABLED in the navigating modes (GUIDED_FLAGS), SAFETY_ARMED armed,
    CUSTOM_MODE_ENABLED always; never AUTO_ENABLED (ArduPilot: "does not match what APM does
    in any mode")."""
    return (_STABILIZE | _MANUAL_INPUT | _CUSTOM | (_GUIDED if mode in GUIDED_FLAGS else 0)
            | (_SAFETY_ARMED if armed else 0))


def copter_mode(number: int) -> CopterMode | None:
    """The Copter mode of a custom_mode number, or None if ArduCopter has no such mode."""
    try:
        return CopterMode(number)
    except ValueError:
        return None


class CopterModes:
    """Which Copter mode the heartbeat reports (``reported``), from the ground's selections
    and the vehicle's own mode changes. Starts in GUIDED: the vehicle on the ground holds
    and takes a take-off, as ArduCopter's GUIDED does."""

    def __init__(self) -> None:
        self.reported = C.GUIDED

    def observe(self, nav_state: Mode, armed: bool) -> CopterMode:
        """The vehicle's reported mode now: the selected Copter mode stays while the vehicle
        flies a mode it maps to; armed, another vehicle mode reports its own Copter mode;
        disarmed, nothing changes (ArduCopter keeps its mode through a disarm)."""
        if armed and nav_state not in KEPT_IN[self.reported] and nav_state in REPORTED:
            self.reported = REPORTED[nav_state]
        return self.reported

    def is_current(self, mode: CopterMode, nav_state: Mode) -> bool:
        """``mode`` is reported and flown now: selecting it again changes nothing
        (ArduCopter's set_mode returns at once for the current mode)."""
        return mode == self.reported and nav_state in KEPT_IN[mode]

    def selected(self, mode: CopterMode) -> None:
        """The vehicle accepted ``mode``."""
        self.reported = mode
