"""The flight modes (fcu/vehicle/mode_*.py), each through the Commander on a vehicle that
tracks its setpoint exactly (no physics: the state is the navigator's setpoint, stopped by
the ground), where no other test covers the mode: the take-off's checks and its end in HOLD
(mode_takeoff), the reposition (mode_hold), the return height (mode_rtl), the touchdown
(mode_land) and the auto-disarm of the ground states (mode_ground)."""

from __future__ import annotations

import pytest

from contract.frames import VehicleState
from fcu.vehicle import TAKEOFF_ALT_RANGE_M, Commander, CommanderConfig, Mode

DT_S = 0.01
# no spool-up or take-off ramp: a take-off climbs at once (fcu/vehicle/takeoff.py has its own tests)
AT_ONCE = CommanderConfig(spoolup_s=0.0, takeoff_ramp_s=0.0)


def _state(pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(tuple(pos), tuple(vel), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _texts(c: Commander) -> list[str]:
    return [v for k, v in c.events if k == "text"]


def _on_setpoint(c: Commander, t_s: float) -> VehicleState:
    """Where a perfect tracker of the setpoint is at t_s: on it, or on the ground below it."""
    f = c.navigator.sample(t_s)
    if f.pos_zup_m[2] <= c.ground_z_m:
        return _state((f.pos_zup_m[0], f.pos_zup_m[1], c.ground_z_m))
    return _state(f.pos_zup_m, f.vel_zup_mps)


def _fly(c: Commander, t0_s: float, t1_s: float) -> float:
    """Tick the Commander from t0_s to t1_s (s) on its own setpoint; the time reached."""
    t = t0_s
    while t < t1_s - 1e-9:
        t = round(t + DT_S, 9)
        c.update(_on_setpoint(c, t), t)
    return t


def _armed(cfg: CommanderConfig = AT_ONCE) -> Commander:
    c = Commander(cfg)
    c.update(_state(), 0.0)
    assert c.arm(True) == "ACCEPTED" and c.mode == Mode.IDLE
    return c


def _hovering(alt_m: float = 2.0, cfg: CommanderConfig = AT_ONCE) -> tuple[Commander, float]:
    c = _armed(cfg)
    assert c.takeoff(alt_m) == "ACCEPTED"
    t = _fly(c, 0.0, 10.0)
    assert c.mode == Mode.HOLD and not c.landed
    return c, t


# -- mode_takeoff -------------------------------------------------------------------------
@pytest.mark.parametrize("alt_m", [TAKEOFF_ALT_RANGE_M[0] - 0.01, TAKEOFF_ALT_RANGE_M[1] + 1.0])
def test_a_takeoff_outside_the_takeoff_range_is_refused_and_changes_nothing(alt_m):
    # GIVEN a vehicle armed on the ground WHEN asked to take off outside MIS_TAKEOFF_ALT's range
    c = _armed()
    # THEN it is refused with the range in a text, and it stays idle on the ground
    assert c.takeoff(alt_m) == "DENIED"
    assert c.mode == Mode.IDLE and not c.takeoff_held
    assert f"takeoff altitude {alt_m:g} m out of [0.5, 120]" in _texts(c)
    # AND either end of the range is accepted
    assert _armed().takeoff(TAKEOFF_ALT_RANGE_M[0]) == "ACCEPTED"
    assert _armed().takeoff(TAKEOFF_ALT_RANGE_M[1]) == "ACCEPTED"


def test_a_takeoff_above_the_fence_ceiling_is_refused():
    c = _armed(CommanderConfig(spoolup_s=0.0, takeoff_ramp_s=0.0, fence_alt_m=3.0))
    assert c.takeoff(5.0) == "DENIED" and c.mode == Mode.IDLE
    assert "takeoff refused: above the geofence" in _texts(c)
    assert c.takeoff(2.5) == "ACCEPTED" and c.mode == Mode.TAKEOFF


def test_a_takeoff_climbs_straight_up_at_the_climb_speed_then_holds_there():
    # GIVEN a vehicle armed on the ground at (0, 0, 0) WHEN it takes off to 2 m
    c = _armed()
    assert c.takeoff(2.0) == "ACCEPTED" and c.nav_state == Mode.TAKEOFF
    climb = []
    t = 0.0
    while c.mode == Mode.TAKEOFF and t < 10.0:
        t = _fly(c, t, t + DT_S)
        climb.append(c.state.vel_zup_mps[2])
    # THEN it arrives and holds there, reported as HOLD, the setpoint at rest at 2 m
    assert c.mode == Mode.HOLD and c.nav_state == Mode.HOLD
    assert "mode TAKEOFF -> HOLD" in _texts(c)
    _fly(c, t, t + 2.0)
    assert c.navigator.setpoint_now()[0] == pytest.approx((0.0, 0.0, 2.0), abs=1e-6)
    # AND it climbed no faster than MPC_Z_VEL_MAX_UP
    assert 0.5 * c.cfg.climb_mps < max(climb) <= c.cfg.climb_mps * 1.001


# -- mode_hold ----------------------------------------------------------------------------
def test_a_reposition_flies_there_at_its_speed_and_holds_and_is_refused_on_the_ground():
    # GIVEN a vehicle on the ground: a reposition is refused
    assert _armed().goto((3.0, 0.0, 2.0)) == "DENIED"
    # GIVEN it hovering at 2 m WHEN repositioned 3 m away at 0.5 m/s
    c, t = _hovering()
    assert c.goto((3.0, 0.0, 2.0), yaw=0.5, speed=0.5) == "ACCEPTED" and c.mode == Mode.HOLD
    speeds = []
    for _ in range(2000):
        t = _fly(c, t, t + DT_S)
        speeds.append(abs(c.state.vel_zup_mps[0]))
    # THEN it went there no faster than asked and holds there, facing the yaw asked
    assert 0.4 < max(speeds) <= 0.5 * 1.001
    p, yaw = c.navigator.setpoint_now()
    assert p == pytest.approx((3.0, 0.0, 2.0), abs=1e-6) and yaw == pytest.approx(0.5)
    assert c.mode == Mode.HOLD and speeds[-1] == 0.0


# -- mode_rtl ------------------------------------------------------------------------------
@pytest.mark.parametrize(("alt_m", "return_alt_m"), [(1.0, 3.0), (5.0, 5.0)])
def test_rtl_returns_at_rtl_return_alt_or_higher_then_descends_reporting_rtl(alt_m, return_alt_m):
    # GIVEN a vehicle hovering 4 m from home at alt_m (RTL_RETURN_ALT 3 m)
    c, t = _hovering(alt_m)
    assert c.goto((4.0, 0.0, alt_m)) == "ACCEPTED"
    t = _fly(c, t, t + 20.0)
    # WHEN it returns
    assert c.rtl() == "ACCEPTED" and c.mode == Mode.RTL
    # THEN it flies home at the return height: RTL_RETURN_ALT, or its own if higher
    assert c.navigator.segment.p1 == pytest.approx((0.0, 0.0, return_alt_m))
    while c.mode == Mode.RTL and t < 60.0:
        t = _fly(c, t, t + DT_S)
        assert c.state.pos_zup_m[2] >= min(alt_m, return_alt_m) - 1e-6
    # AND home, it descends there, still reported as RTL
    assert c.mode == Mode.LAND and c.nav_state == Mode.RTL
    assert c.navigator.segment.p1[:2] == pytest.approx((0.0, 0.0))
    assert "mode RTL -> LAND (RTL descent)" in _texts(c)


# -- mode_land and mode_ground --------------------------------------------------------------
def test_a_landing_is_landed_after_land_confirm_then_disarmed_after_com_disarm_land():
    # GIVEN a vehicle hovering at 2 m WHEN it lands
    c, t = _hovering()
    assert c.land() == "ACCEPTED" and c.mode == Mode.LAND and c.nav_state == Mode.LAND
    touchdown = None
    while c.mode == Mode.LAND and t < 20.0:
        t = _fly(c, t, t + DT_S)
        if touchdown is None and c.landed:
            touchdown = t
    # THEN LANDED comes LAND_CONFIRM after the land detector's touchdown, motors still armed
    assert c.mode == Mode.LANDED and c.armed
    assert t - touchdown == pytest.approx(c.cfg.land_confirm_s, abs=2 * DT_S)
    # AND COM_DISARM_LAND later it disarms, reporting the mode before the landing (HOLD)
    landed_at = t
    while c.armed and t < landed_at + 5.0:
        t = _fly(c, t, t + DT_S)
    assert not c.armed and c.mode == Mode.DISARMED and c.nav_state == Mode.HOLD
    assert t - landed_at == pytest.approx(c.cfg.disarm_after_land_s, abs=2 * DT_S)
    assert "landed: auto-disarm" in _texts(c)


def test_armed_on_the_ground_without_a_takeoff_it_disarms_after_the_idle_timeout():
    # GIVEN a vehicle armed on the ground at t = 0 that never takes off
    c = _armed()
    disarm_idle_s = c.cfg.disarm_idle_s
    # WHEN the idle timeout has not passed THEN it is still armed, idle
    _fly(c, 0.0, disarm_idle_s - 0.1)
    assert c.armed and c.mode == Mode.IDLE
    # WHEN it has THEN it disarms, saying why
    _fly(c, disarm_idle_s - 0.1, disarm_idle_s + 0.1)
    assert not c.armed and "no takeoff: auto-disarm" in _texts(c)
