"""CommanderConfig is checked when built, and DO_CHANGE_SPEED's overrides in the Commander."""

import dataclasses
import math

import pytest

from fcu.config import ConfigError
from fcu.params import BY_ID, with_param
from fcu.vehicle import Commander, CommanderConfig, Result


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


def test_change_speed_overrides_the_cruise_speed_until_reset():
    # GIVEN MPC_XY_CRUISE 2 m/s
    c = Commander()
    assert c.speed_mps == 2.0
    # WHEN DO_CHANGE_SPEED ground speed 4 m/s THEN it applies
    assert c.change_speed(1, 4.0) == Result.ACCEPTED and c.speed_mps == 4.0
    # -1 is no change, and accepted
    assert c.change_speed(1, -1.0) == Result.ACCEPTED and c.speed_mps == 4.0
    # the parameter changing does not undo an override ...
    c.cfg = dataclasses.replace(c.cfg, speed_mps=3.0)
    assert c.speed_mps == 4.0
    # ... -2 returns to the parameter, which is live
    assert c.change_speed(0, -2.0) == Result.ACCEPTED and c.speed_mps == 3.0
    c.cfg = dataclasses.replace(c.cfg, speed_mps=2.5)
    assert c.speed_mps == 2.5


def test_change_speed_refuses_below_the_floor_and_caps_at_the_ceiling():
    c = Commander()
    for bad in (0.05, 0.0, -3.0, math.nan, math.inf):
        assert c.change_speed(1, bad) == Result.DENIED
    assert c.speed_mps == 2.0
    assert c.change_speed(1, 0.1) == Result.ACCEPTED and c.speed_mps == 0.1
    assert c.change_speed(1, 40.0) == Result.ACCEPTED and c.speed_mps == 15.0
    with pytest.raises(AttributeError):
        c.speed_mps = 3.0  # read-only: change_speed is the way


def test_change_speed_types_climb_and_descent_set_their_own_limit():
    c = Commander()
    assert c.change_speed(2, 2.5) == Result.ACCEPTED
    assert c.change_speed(3, 0.4) == Result.ACCEPTED
    assert (c.speed_mps, c.climb_mps, c.land_mps) == (2.0, 2.5, 0.4)
    assert c.change_speed(2, -2.0) == Result.ACCEPTED and c.climb_mps == c.cfg.climb_mps
    assert c.change_speed(4, 1.0) == Result.DENIED and c.change_speed(math.nan, 1.0) == Result.DENIED
    c.change_speed(1, 5.0)
    c.reset_overrides()
    assert (c.speed_mps, c.climb_mps, c.land_mps) == (c.cfg.speed_mps, c.cfg.climb_mps, c.cfg.land_mps)
