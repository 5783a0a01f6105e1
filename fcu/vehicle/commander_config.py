"""The Commander's settings: one frozen config, checked when built.

A PARAM_SET builds a new one with ``dataclasses.replace`` (fcu/params.py ``with_param``),
which runs ``__post_init__`` again, so an invalid value is refused and the old config stays.
Most fields are PX4 parameters (named in the comments); times are on sim time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from enum import StrEnum

from fcu.config import ConfigError


class LinkLossAction(StrEnum):
    """What a lost link leads to: NAV_DLL_ACT (the ground link) and NAV_RCL_ACT (the sticks).
    In PX4's order (its values 0..3), which is the parameter's wire value (fcu.params)."""

    OFF = "off"  # nothing (NAV_RCL_ACT does not offer it, as PX4: its range starts at HOLD)
    HOLD = "hold"
    RTL = "rtl"
    LAND = "land"


class FenceAction(StrEnum):
    """GF_ACTION, in PX4's order (its values 0..5, the parameter's wire value)."""

    NONE = "none"
    WARN = "warn"
    HOLD = "hold"  # stop at the fence, settle inside
    RTL = "rtl"
    TERMINATE = "terminate"
    LAND = "land"


class StickInputMode(StrEnum):
    """COM_RC_IN_MODE, in PX4's order (0..4): RC only, joystick (MANUAL_CONTROL) only, RC and
    joystick with fallback, RC or joystick keep the first, stick input disabled. There is no
    RC here."""

    RC = "rc"
    JOYSTICK = "joystick"
    FALLBACK = "fallback"
    KEEP_FIRST = "keep_first"
    DISABLED = "disabled"


# the fields a name is given for (a TOML string, a parameter's choice), kept as the enum
_CHOICES: dict[str, type[StrEnum]] = {"rc_loss_action": LinkLossAction, "rc_in_mode": StickInputMode,
                                      "dl_action": LinkLossAction, "fence_action": FenceAction}

# MIS_TAKEOFF_ALT's range (m above the ground), checked by the parameter (fcu.params) and by a
# take-off command (TAKEOFF). PX4 declares only a minimum of 0 (navigator/mission_params.c; older
# releases a maximum of 80 too); these bounds are this project's: a take-off to 0.5 m or more ends
# well clear of the land detector's band (land_alt_max_m + land_rise_m, 0.18 m by default), and
# 120 m is the 400 ft ceiling most rules set for small drones.
TAKEOFF_ALT_RANGE_M = (0.5, 120.0)

# fields that must be finite and > 0, and those that must be finite and >= 0
_POSITIVE = ("takeoff_alt_m", "speed_mps", "accel_mps2", "jerk_mps3", "climb_mps", "land_mps", "acceptance_m",
             "rtl_alt_m", "offboard_timeout_s", "dl_loss_s", "land_alt_max_m", "land_vz_max_mps",
             "manual_speed_mps", "manual_tilt_max_rad", "manual_yaw_rate_max_radps", "rc_loss_s")
_NON_NEGATIVE = ("idle_thrust_n", "spoolup_s", "takeoff_ramp_s", "disarm_after_land_s", "disarm_idle_s", "failsafe_act_s", "fence_radius_m",
                 "fence_alt_m", "land_rise_m", "land_confirm_s", "stick_deadzone", "stick_expo_xy", "stick_expo_z",
                 "stick_expo_yaw")


@dataclass(frozen=True, slots=True)
class CommanderConfig:
    """The Commander's limits, timeouts and failsafe actions.

    Raises
    ------
    fcu.config.ConfigError
        (a ValueError) naming the field, for a speed, acceleration, distance or time that
        is not finite and positive (or non-negative where 0 means "at once" or "off"), or
        an action or mode that is not one of its enum's names (LinkLossAction, FenceAction,
        StickInputMode).
    """

    takeoff_alt_m: float = 2.5  # MIS_TAKEOFF_ALT, above the ground
    speed_mps: float = 2.0  # MPC_XY_CRUISE: the default horizontal speed (DO_CHANGE_SPEED overrides)
    accel_mps2: float = 2.0  # MPC_ACC_HOR: peak acceleration of a segment (about 12 degrees of tilt)
    jerk_mps3: float = 8.0  # MPC_JERK_AUTO: peak jerk of a segment
    climb_mps: float = 1.0  # MPC_Z_VEL_MAX_UP: vertical speed limit, up and down
    land_mps: float = 0.6  # MPC_LAND_SPEED
    acceptance_m: float = 0.3  # NAV_ACC_RAD
    rtl_alt_m: float = 3.0  # RTL_RETURN_ALT, above the ground
    idle_thrust_n: float = 0.5  # per motor, armed on the ground
    # the take-off (fcu.vehicle.takeoff, PX4's TakeoffHandling)
    spoolup_s: float = 1.0  # COM_SPOOLUP_TIME: after arming the motors rise 0 -> idle; a take-off waits for it
    takeoff_ramp_s: float = 3.0  # MPC_TKO_RAMP_T: the motors rise idle -> the law's before the climb; 0: at once
    disarm_after_land_s: float = 1.0  # COM_DISARM_LAND
    disarm_idle_s: float = 10.0  # armed on the ground without a takeoff
    offboard_timeout_s: float = 0.5  # COM_OF_LOSS_T: offboard setpoints lost -> hold
    # failsafes (PX4's parameters, on sim time)
    dl_loss_s: float = 10.0  # COM_DL_LOSS_T: no ground heartbeat for this long -> hold ...
    dl_action: LinkLossAction = LinkLossAction.RTL  # NAV_DLL_ACT: ... then, after failsafe_act_s
    failsafe_act_s: float = 5.0  # COM_FAIL_ACT_T
    fence_action: FenceAction = FenceAction.HOLD  # GF_ACTION
    fence_radius_m: float = 0.0  # GF_MAX_HOR_DIST from home; 0: no limit
    fence_alt_m: float = 0.0  # GF_MAX_VER_DIST above home; 0: no limit
    # the land detector: on the ground below this height above it and vertical speed ...
    land_alt_max_m: float = 0.08
    land_vz_max_mps: float = 0.2
    land_rise_m: float = 0.1  # ... unless taking off to at least this much above it
    land_confirm_s: float = 0.3  # LAND -> LANDED once on the ground this long
    # POSCTL and ALTCTL, flown from MANUAL_CONTROL (PX4's defaults)
    manual_speed_mps: float = 10.0  # MPC_VEL_MANUAL: POSCTL full-stick horizontal speed
    manual_tilt_max_rad: float = math.radians(35.0)  # MPC_MAN_TILT_MAX: ALTCTL full-stick tilt
    manual_yaw_rate_max_radps: float = math.radians(150.0)  # MPC_MAN_Y_MAX
    stick_deadzone: float = 0.1  # MPC_HOLD_DZ
    stick_expo_xy: float = 0.6  # MPC_XY_MAN_EXPO
    stick_expo_z: float = 0.6  # MPC_Z_MAN_EXPO
    stick_expo_yaw: float = 0.6  # MPC_YAW_EXPO
    rc_loss_s: float = 0.5  # COM_RC_LOSS_T: no MANUAL_CONTROL this long (both clocks) in POSCTL/ALTCTL ...
    rc_loss_action: LinkLossAction = LinkLossAction.RTL  # NAV_RCL_ACT: ... then hold, rtl or land
    rc_in_mode: StickInputMode = StickInputMode.KEEP_FIRST  # COM_RC_IN_MODE (PX4's default 3): the first joystick

    def __post_init__(self) -> None:
        for f in fields(self):
            name, v = f.name, getattr(self, f.name)
            if name in _CHOICES:
                continue
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ConfigError(f"{name} must be a number, got {v!r}")
        for name in _POSITIVE:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be finite and > 0, got {v!r}")
        for name in _NON_NEGATIVE:
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be finite and >= 0, got {v!r}")
        for name in ("stick_deadzone", "stick_expo_xy", "stick_expo_z", "stick_expo_yaw"):
            v = getattr(self, name)
            if not (v < 1.0 or (v == 1.0 and name != "stick_deadzone")):
                raise ConfigError(f"{name} must be <= 1 (the deadzone < 1), got {v!r}")
        for name, choice in _CHOICES.items():
            v = getattr(self, name)
            try:
                object.__setattr__(self, name, choice(v))
            except ValueError:
                names = tuple(c.value for c in choice)
                raise ConfigError(f"{name} must be one of {names}, got {v!r}") from None
