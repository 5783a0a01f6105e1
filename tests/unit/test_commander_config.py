"""CommanderConfig is checked when built, and DO_CHANGE_SPEED's overrides in the Commander."""

import dataclasses
import math

import pytest

from fcu.config import ConfigError
from fcu.params import BY_ID, value_of, with_param
from fcu.vehicle import (
    TAKEOFF_ALT_RANGE_M,
    Commander,
    CommanderConfig,
    FenceAction,
    LinkLossAction,
    Result,
    StickInputMode,
)


def test_defaults_are_valid_and_frozen():
    cfg = CommanderConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.speed_mps = 3.0  # type: ignore[misc]


@pytest.mark.parametrize(("field", "value"), [
    ("speed_mps", 0.0), ("speed_mps", -1.0), ("speed_mps", math.nan), ("accel_mps2", 0.0),
    ("jerk_mps3", math.inf), ("climb_mps", -0.5), ("land_mps", 0.0), ("acceptance_m", 0.0),
    ("dl_loss_s", 0.0), ("failsafe_act_s", -1.0), ("fence_radius_m", -1.0), ("land_alt_max_m", 0.0),
    ("dl_action", "explode"), ("fence_action", "hover"), ("speed_mps", "fast"),
])
def test_an_invalid_field_is_refused_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        CommanderConfig(**{field: value})


def test_zero_means_off_or_at_once_where_it_should():
    CommanderConfig(fence_radius_m=0.0, fence_alt_m=0.0, failsafe_act_s=0.0, disarm_after_land_s=0.0)


def test_a_parameter_set_builds_a_new_config_or_refuses_and_keeps_the_old():
    cfg = CommanderConfig()
    new = with_param(cfg, BY_ID["MPC_XY_CRUISE"], 5.0)
    assert new.speed_mps == 5.0 and cfg.speed_mps == 2.0
    assert with_param(cfg, BY_ID["NAV_DLL_ACT"], 3.0).dl_action == "land"
    with pytest.raises(ConfigError, match="MPC_XY_CRUISE"):
        with_param(cfg, BY_ID["MPC_XY_CRUISE"], 50.0)


def test_actions_and_the_stick_input_mode_are_enums_given_by_their_names():
    # GIVEN the names a scenario's [commander] table writes
    cfg = CommanderConfig(dl_action="land", fence_action="warn", rc_loss_action="hold", rc_in_mode="joystick")
    # THEN the config holds the enums, which still compare equal to those names
    assert cfg.dl_action is LinkLossAction.LAND and cfg.fence_action is FenceAction.WARN
    assert cfg.rc_loss_action is LinkLossAction.HOLD and cfg.rc_in_mode is StickInputMode.JOYSTICK
    assert cfg.dl_action == "land" and f"{cfg.fence_action}" == "warn"
    assert dataclasses.replace(cfg, dl_action="off").dl_action is LinkLossAction.OFF


@pytest.mark.parametrize(("pid", "field", "px4_values"), [
    ("NAV_DLL_ACT", "dl_action", {0: LinkLossAction.OFF, 1: LinkLossAction.HOLD, 2: LinkLossAction.RTL,
                                  3: LinkLossAction.LAND}),
    ("NAV_RCL_ACT", "rc_loss_action", {1: LinkLossAction.HOLD, 2: LinkLossAction.RTL, 3: LinkLossAction.LAND}),
    ("GF_ACTION", "fence_action", {0: FenceAction.NONE, 1: FenceAction.WARN, 2: FenceAction.HOLD,
                                   3: FenceAction.RTL, 4: FenceAction.TERMINATE, 5: FenceAction.LAND}),
    ("COM_RC_IN_MODE", "rc_in_mode", {0: StickInputMode.RC, 1: StickInputMode.JOYSTICK,
                                      2: StickInputMode.FALLBACK, 3: StickInputMode.KEEP_FIRST,
                                      4: StickInputMode.DISABLED}),
])
def test_an_enum_parameter_is_px4s_number_for_the_enum(pid, field, px4_values):
    # GIVEN PX4's values of the parameter WHEN each is set THEN the config holds that enum and
    # the parameter reads back the same number; one past the range is refused
    spec, cfg = BY_ID[pid], CommanderConfig()
    for wire, member in px4_values.items():
        new = with_param(cfg, spec, float(wire))
        assert getattr(new, field) is member and value_of(new, spec) == wire
    with pytest.raises(ConfigError, match=pid):
        with_param(cfg, spec, float(max(px4_values) + 1))


def test_mis_takeoff_alt_is_checked_against_the_one_takeoff_range():
    # the parameter's range is the one the take-off command checks
    spec, (lo, hi) = BY_ID["MIS_TAKEOFF_ALT"], TAKEOFF_ALT_RANGE_M
    assert (spec.lo, spec.hi) == (lo, hi)
    assert with_param(CommanderConfig(), spec, hi).takeoff_alt_m == hi
    with pytest.raises(ConfigError, match="MIS_TAKEOFF_ALT"):
        with_param(CommanderConfig(), spec, lo - 0.1)


def test_change_speed_overrides_the_cruise_speed_until_reset():
    # GIVEN MPC_XY_CRUISE 2 m/s
    c = Commander()
    assert c.navigator.speed_mps == 2.0
    # WHEN DO_CHANGE_SPEED ground speed 4 m/s THEN it applies
    assert c.change_speed(1, 4.0) == Result.ACCEPTED and c.navigator.speed_mps == 4.0
    # -1 is no change, and accepted
    assert c.change_speed(1, -1.0) == Result.ACCEPTED and c.navigator.speed_mps == 4.0
    # the parameter changing does not undo an override ...
    c.cfg = dataclasses.replace(c.cfg, speed_mps=3.0)
    assert c.navigator.speed_mps == 4.0
    # ... -2 returns to the parameter, which is live
    assert c.change_speed(0, -2.0) == Result.ACCEPTED and c.navigator.speed_mps == 3.0
    c.cfg = dataclasses.replace(c.cfg, speed_mps=2.5)
    assert c.navigator.speed_mps == 2.5


def test_change_speed_refuses_below_the_floor_and_caps_at_the_ceiling():
    c = Commander()
    for bad in (0.05, 0.0, -3.0, math.nan, math.inf):
        assert c.change_speed(1, bad) == Result.DENIED
    assert c.navigator.speed_mps == 2.0
    assert c.change_speed(1, 0.1) == Result.ACCEPTED and c.navigator.speed_mps == 0.1
    assert c.change_speed(1, 40.0) == Result.ACCEPTED and c.navigator.speed_mps == 15.0
    with pytest.raises(AttributeError):
        c.navigator.speed_mps = 3.0  # read-only: change_speed is the way


def test_change_speed_types_climb_and_descent_set_their_own_limit():
    c = Commander()
    assert c.change_speed(2, 2.5) == Result.ACCEPTED
    assert c.change_speed(3, 0.4) == Result.ACCEPTED
    assert (c.navigator.speed_mps, c.navigator.climb_mps, c.navigator.land_mps) == (2.0, 2.5, 0.4)
    assert c.change_speed(2, -2.0) == Result.ACCEPTED and c.navigator.climb_mps == c.cfg.climb_mps
    assert c.change_speed(4, 1.0) == Result.DENIED and c.change_speed(math.nan, 1.0) == Result.DENIED
    c.change_speed(1, 5.0)
    c.reset_overrides()
    assert (c.navigator.speed_mps, c.navigator.climb_mps, c.navigator.land_mps) == (c.cfg.speed_mps, c.cfg.climb_mps, c.cfg.land_mps)
