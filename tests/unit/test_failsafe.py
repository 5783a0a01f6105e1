"""The pure failsafe function (fcu.vehicle.failsafe): GIVEN flags over time, WHEN updated,
THEN the action by precedence; the Commander applying it."""

import dataclasses

import pytest

from contract.frames import VehicleState
from fcu.vehicle import Commander, CommanderConfig, Mode
from fcu.vehicle.failsafe import Action, Failsafe, FailsafeFlags, FailsafeReason

FLYING = FailsafeFlags(in_air=True, mode=Mode.MISSION, fence_enabled=True)
LOST = dataclasses.replace(FLYING, gcs_link_lost=True)


def _failsafe(**kw) -> Failsafe:
    return Failsafe(CommanderConfig(**{"failsafe_act_s": 5.0, "dl_action": "rtl", "fence_action": "hold", **kw}))


def test_actions_are_ordered_by_precedence():
    assert Action.NONE < Action.WARN < Action.HOLD < Action.RTL < Action.LAND < Action.TERMINATE


def test_nothing_to_do_while_the_link_is_heard_and_inside_the_fence():
    fs = _failsafe()
    for k in range(10):
        assert fs.update(k * 0.1, FLYING) == Action.NONE
    assert fs.reason is None


def test_link_loss_holds_then_takes_nav_dll_act_after_com_fail_act_t():
    # GIVEN the ground link lost at t = 10 s with NAV_DLL_ACT rtl, COM_FAIL_ACT_T 5 s
    fs = _failsafe()
    # WHEN it stays lost
    assert fs.update(10.0, LOST) == Action.HOLD
    assert fs.reason == FailsafeReason.GCS_LINK_LOST and fs.reason == "ground link lost"
    assert fs.update(14.99, LOST) == Action.HOLD
    # THEN after COM_FAIL_ACT_T the action is NAV_DLL_ACT's, and it stays
    assert fs.update(15.0, LOST) == Action.RTL
    assert fs.update(30.0, LOST) == Action.RTL


@pytest.mark.parametrize(("dl_action", "action"), [("hold", Action.HOLD), ("land", Action.LAND)])
def test_nav_dll_act_selects_the_action(dl_action, action):
    fs = _failsafe(dl_action=dl_action, failsafe_act_s=0.0)
    assert fs.update(1.0, LOST) == action


def test_regained_link_clears_the_loss():
    fs = _failsafe()
    fs.update(10.0, LOST)
    # WHEN the link is heard again before the action
    assert fs.update(12.0, FLYING) == Action.NONE
    assert fs.reason is None and not fs.link_lost
    # THEN a new loss starts the hold over again
    assert fs.update(20.0, LOST) == Action.HOLD
    assert fs.update(24.0, LOST) == Action.HOLD
    assert fs.update(25.0, LOST) == Action.RTL


def test_link_loss_is_not_declared_on_the_ground_or_when_off():
    on_ground = dataclasses.replace(LOST, in_air=False, mode=Mode.IDLE)
    fs = _failsafe()
    assert fs.update(1.0, on_ground) == Action.NONE and not fs.link_lost
    off = _failsafe(dl_action="off")
    assert off.update(1.0, LOST) == Action.NONE and off.reason is None


def test_a_fence_breach_takes_gf_action_until_back_inside_by_the_margin():
    fs = _failsafe(fence_action="land")
    # GIVEN a breach ahead (braking now would stop outside)
    assert fs.update(1.0, dataclasses.replace(FLYING, fence_ahead=True, fence_clear=False)) == Action.LAND
    assert fs.reason == FailsafeReason.GEOFENCE and fs.reason == "geofence"
    # WHEN inside again but within the margin, it stays latched
    assert fs.update(2.0, dataclasses.replace(FLYING, fence_clear=False)) == Action.LAND
    # THEN clear by the margin, it clears
    assert fs.update(3.0, FLYING) == Action.NONE and fs.reason is None


@pytest.mark.parametrize(("fence_action", "action"), [("warn", Action.WARN), ("hold", Action.HOLD),
                                                      ("rtl", Action.RTL), ("terminate", Action.TERMINATE)])
def test_gf_action_selects_the_action(fence_action, action):
    fs = _failsafe(fence_action=fence_action)
    assert fs.update(1.0, dataclasses.replace(FLYING, fence_breached=True, fence_clear=False)) == action


def test_the_fence_is_not_checked_returning_landing_or_on_the_ground():
    for flags in (dataclasses.replace(FLYING, mode=Mode.RTL), dataclasses.replace(FLYING, mode=Mode.LAND),
                  dataclasses.replace(FLYING, in_air=False), dataclasses.replace(FLYING, fence_enabled=False)):
        fs = _failsafe()
        assert fs.update(1.0, dataclasses.replace(flags, fence_breached=True, fence_clear=False)) == Action.NONE
        assert not fs.fence_latched
    assert _failsafe(fence_action="none").update(1.0, dataclasses.replace(FLYING, fence_breached=True)) == Action.NONE


def test_the_higher_precedence_wins_when_both_are_active():
    # GIVEN the link lost (hold for 5 s, then rtl) and a fence breach with GF_ACTION land
    fs = _failsafe(fence_action="land")
    breached = dataclasses.replace(LOST, fence_breached=True, fence_clear=False)
    assert fs.update(0.0, LOST) == Action.HOLD
    # WHEN the fence breaks during the hold THEN land wins over the hold ...
    assert fs.update(1.0, breached) == Action.LAND and fs.reason == FailsafeReason.GEOFENCE
    # ... and over the link's rtl once that is due
    assert fs.update(6.0, breached) == Action.LAND
    # GIVEN GF_ACTION hold instead: the link's rtl wins once due
    fs = _failsafe(fence_action="hold")
    fs.update(0.0, LOST)
    assert fs.update(1.0, breached) == Action.HOLD and fs.reason == FailsafeReason.GEOFENCE
    assert fs.update(6.0, breached) == Action.RTL and fs.reason == FailsafeReason.GCS_LINK_LOST


def _hovering_commander(**cfg) -> tuple[Commander, VehicleState]:
    c = Commander(CommanderConfig(**cfg))
    ground = VehicleState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    hover = VehicleState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    c.update(ground, 0.0)
    assert c.arm(True) == "ACCEPTED" and c.takeoff(2.0) == "ACCEPTED"
    c.mode = Mode.HOLD
    return c, hover


def test_the_commander_holds_then_lands_when_the_link_is_lost_and_says_when_it_is_back():
    # GIVEN a hovering vehicle whose ground station fell silent at 0 s
    c, hover = _hovering_commander(dl_loss_s=2.0, failsafe_act_s=3.0, dl_action="land")
    c.gcs_heartbeat(0.0)
    modes = {}
    for k in range(1, 80):
        c.update(hover, k * 0.1)
        modes[k] = c.mode
    # THEN it holds once the loss is declared, and lands COM_FAIL_ACT_T later
    assert modes[25] == Mode.HOLD and c.failsafe == "ground link lost"
    assert modes[55] == Mode.LAND
    texts = [v for kind, v in c.events if kind == "text"]
    assert "ground link lost (2 s): hold, then land" in texts
    # WHEN a heartbeat arrives THEN the failsafe clears at once (the landing goes on)
    c.gcs_heartbeat(8.0)
    assert c.failsafe is None and c.events[-1] == ("text", "ground link regained")
    assert c.mode == Mode.LAND


def test_position_lost_descends_in_every_mode_but_altctl_and_clears_at_once():
    # GIVEN the estimator's horizontal position lost in the air (dead reckoning past its timeout)
    fs = _failsafe()
    gone = dataclasses.replace(FLYING, position_lost=True)
    # WHEN updated
    # THEN DESCEND (PX4's mode fallback: no mode that needs a position can run), at once
    assert fs.update(1.0, gone) == Action.DESCEND
    assert fs.reason == FailsafeReason.POSITION_LOST
    assert Action.LAND < Action.DESCEND < Action.TERMINATE
    # ... not in ALTCTL (it needs no position), not on the ground
    assert fs.update(1.1, dataclasses.replace(gone, mode=Mode.ALTCTL)) == Action.NONE
    assert fs.update(1.2, dataclasses.replace(gone, in_air=False)) == Action.NONE
    # ... and it clears the moment the position is back (it does not latch)
    assert fs.update(1.3, gone) == Action.DESCEND
    assert fs.update(1.4, FLYING) == Action.NONE and fs.reason is None


def _flying_commander(mode: str):
    c = Commander(CommanderConfig(takeoff_alt_m=3.0))
    s = VehicleState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    c.update(s, 0.0)
    c.armed, c.mode = True, Mode.HOLD
    air = VehicleState((1.0, 2.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    c.update(air, 0.1)
    c.hold()
    if mode == "RTL":
        c.rtl()
    return c, air


@pytest.mark.parametrize("mode", ["HOLD", "RTL"])
def test_the_commander_descends_blind_and_goes_back_to_its_mode(mode):
    # GIVEN a vehicle flying in HOLD or RTL
    c, air = _flying_commander(mode)
    assert c.mode == Mode(mode)
    # WHEN its position is lost
    c.position_valid = False
    c.update(air, 0.2)
    # THEN it descends where it is, reported as AUTO.LAND (PX4's Descend), and says why
    assert c.mode == Mode.LAND and c.nav_state == Mode.LAND and c.failsafe == "position lost"
    target = c.navigator.pending[0] if c.navigator.pending is not None else c.navigator.segment.p1  # (an RTL brakes first)
    assert target[2] < 0.0
    texts = [e for k, e in c.events if k == "text"]
    assert any("position lost" in t for t in texts)
    # ... and once the position is valid again it goes back to what it was doing
    c.position_valid = True
    c.update(air, 1.0)
    assert c.mode == Mode(mode) and c.failsafe is None
    assert any(f"back to {mode}" in t for k, t in c.events if k == "text")
