"""The vehicle's setpoint generator and state machine, flown in process (no sockets)."""

import math

import numpy as np
import pytest

from contract.frames import state_from_odometry
from fcu.autopilot import Autopilot
from fcu.config import flight_config_from_table
from fcu.flight import FlightCore
from fcu.vehicle import (
    HOLD,
    LANDED,
    OFFBOARD,
    PEAK_ACC,
    PEAK_JERK,
    PEAK_VEL,
    RAMP_ACC,
    Commander,
    Navigator,
    Path,
    Segment,
    VelocityFollower,
)
from sim.scenario import load_scenario
from sim.simulation import Simulation


def _derivs(f):
    return np.array([*f.pos_zup_m, *f.vel_zup_mps, *f.acc_zup_mps2, *f.jerk_zup_mps3, *f.snap_zup_mps4,
                     f.yaw_zup_rad, f.yaw_rate_zup_radps, f.yaw_acc_zup_radps2])


def test_segment_from_rest_is_the_degree_9_smoothstep():
    s = Segment((0.0, 0.0, 0.0), (2.0, -1.0, 0.5), 0.0, 1.0, 10.0, 3.0)
    t = np.linspace(10.0, 13.0, 30001)
    f = [s.sample(x) for x in t]
    vel = np.array([x.vel_zup_mps[0] for x in f])
    acc = np.array([x.acc_zup_mps2[0] for x in f])
    jerk = np.array([x.jerk_zup_mps3[0] for x in f])
    assert vel.max() == pytest.approx(PEAK_VEL * 2.0 / 3.0, rel=1e-6)
    assert np.abs(acc).max() == pytest.approx(PEAK_ACC * 2.0 / 9.0, rel=1e-4)
    assert np.abs(jerk).max() == pytest.approx(PEAK_JERK * 2.0 / 27.0, rel=1e-4)
    # both ends at rest up to snap: nothing steps when the segment starts or ends
    for end in (s.sample(10.0 + 1e-9), s.sample(13.0 - 1e-9)):
        assert np.abs(_derivs(end)[3:15]).max() < 1e-6
    assert s.sample(13.0).pos_zup_m == (2.0, -1.0, 0.5) and s.sample(13.0).yaw_zup_rad == 1.0
    # the derivatives are those of the position (central differences)
    h = 1e-4
    for k in (0.7, 1.5, 2.2):
        a, b, c = (_derivs(s.sample(10.0 + k + d)) for d in (-h, 0.0, h))
        np.testing.assert_allclose((c[:12] - a[:12]) / (2 * h), b[3:15], rtol=1e-5, atol=1e-5)


def test_replanning_mid_segment_continues_every_derivative():
    c = Commander()
    c.armed, c.mode, c.navigator.t_s = True, HOLD, 0.0
    c.navigator.fly_to((3.0, 0.0, 2.0), yaw=0.5)
    for t, target in ((0.8, (0.0, 3.0, 2.5)), (1.3, (-1.0, -1.0, 1.0))):
        before = _derivs(c.navigator.segment.sample(t))
        c.navigator.t_s = t
        c.navigator.fly_to(target, yaw=-0.3)
        np.testing.assert_allclose(_derivs(c.navigator.segment.sample(t)), before, atol=1e-9)
    c.navigator.t_s = 2.0
    before = _derivs(c.navigator.segment.sample(2.0))
    c.hold()
    np.testing.assert_allclose(_derivs(c.navigator.segment.sample(2.0)), before, atol=1e-9)
    end = c.navigator.segment.t0_s + c.navigator.segment.duration_s
    assert np.abs(_derivs(c.navigator.segment.sample(end - 1e-9))[3:15]).max() < 1e-4


def _fly(script, until_s):
    """The demo scenario's sim and the fcu's core and Commander in one loop; ``script(c, t)``
    is called each period before the step. Returns per-period rows."""
    sc = load_scenario("demo")
    cfg = flight_config_from_table(sc.fcu_table)
    sim, core = Simulation(sc, cfg.inner_period_us), FlightCore(cfg)
    c = Commander(ground_z_m=0.0)
    ap = Autopilot(core, commander=c)  # the one vehicle tick: with the take-off ramp's motors
    rows = []
    while sim.time_usec * 1e-6 < until_s:
        t = sim.time_usec * 1e-6
        state = state_from_odometry(sim.odometry())
        script(c, t)
        motors = ap.step(state, sim.time_usec).motor_thrust_n
        r = core.row()
        rows.append((t, *state.euler_zup_rad, *state.pos_zup_m, r[7], r[8], r[9]))
        sim.advance(motors)
    return np.array(rows), c


def test_goto_then_offboard_mid_flight_flies_smoothly():
    """The MAVSDK flow that rolled the vehicle: take off, a goto, then offboard to a new
    target before the goto ends. The desired rates take the jerk: they must never step."""
    def script(c, t):
        if abs(t - 0.5) < 5e-4:
            assert c.arm(True, force=True) == "ACCEPTED"
            assert c.takeoff(2.0) == "ACCEPTED"
        if abs(t - 7.0) < 5e-4:
            assert c.goto((2.0, 2.0, 2.0)) == "ACCEPTED"
        if t > 7.8:
            c.offboard_setpoint((0.0, 0.0, 2.5), 0.0)
        if abs(t - 8.0) < 5e-4:
            assert c.start_offboard() == "ACCEPTED"

    rows, c = _fly(script, 14.0)
    assert c.mode == OFFBOARD
    tilt = np.hypot(rows[:, 1], rows[:, 2])
    assert tilt.max() < 0.35
    rates_d = rows[:, 7:10]
    assert np.abs(np.diff(rates_d, axis=0)).max() < 0.02  # rad/s per 1 ms period: no step
    assert math.dist(rows[-1, 4:7], (0.0, 0.0, 2.5)) < 0.05


def test_takeoff_land_and_auto_disarm():
    # the climb starts COM_SPOOLUP_TIME + MPC_TKO_RAMP_T (1 + 3 s) after the takeoff at arming
    def script(c, t):
        if abs(t - 0.2) < 5e-4:
            c.arm(True)
            c.takeoff(1.5)
        if abs(t - 10.0) < 5e-4:
            assert c.land() == "ACCEPTED"

    rows, c = _fly(script, 10.0)
    assert rows[-1, 6] == pytest.approx(1.5, abs=0.05)
    rows, c = _fly(script, 20.0)
    assert not c.armed and c.mode != LANDED  # landed, then disarmed itself
    assert rows[-1, 6] < 0.1


def test_land_on_the_ground_in_a_flying_mode_is_accepted_and_disarms():
    # a hold that ended on the ground (as after a blind descent the regained position
    # resumed): PX4 accepts NAV_LAND there and its land detector disarms the vehicle
    seen = {}

    def script(c, t):
        if abs(t - 0.2) < 5e-4:
            c.arm(True)
            c.takeoff(1.5)
        if abs(t - 10.0) < 5e-4:
            c.navigator.fly_to((0.0, 0.0, -0.05), speed=0.7)  # down onto the ground, still in HOLD
        if abs(t - 16.0) < 5e-4:
            seen["before"] = (c.mode, c.landed, c.armed)
            seen["land"] = c.land()

    rows, c = _fly(script, 16.5)
    assert seen["before"] == (HOLD, True, True) and seen["land"] == "ACCEPTED"
    rows, c = _fly(script, 22.0)
    assert not c.armed and rows[-1, 6] < 0.1


def test_a_position_reset_steps_the_setpoint_with_it_then_joins_the_plan():
    # GIVEN a leg to (3, 0, 2) under way; WHEN the estimate is reset by (1, -2, 0) mid-leg
    nav = Navigator()
    nav.fly_to((3.0, 0.0, 2.0))
    plan = nav.segment
    nav.t_s = 1.0
    before = nav.setpoint_state()
    nav.on_position_reset((1.0, -2.0, 0.0))
    after = nav.setpoint_state()
    # THEN the setpoint took the same step, its derivatives did not (nothing steps against
    # the estimate in what the laws see) ...
    np.testing.assert_allclose(np.subtract(after.pos_zup_m, before.pos_zup_m), (1.0, -2.0, 0.0), atol=1e-9)
    np.testing.assert_allclose(after.vel_zup_mps, before.vel_zup_mps, atol=1e-9)
    np.testing.assert_allclose(after.acc_zup_mps2, before.acc_zup_mps2, atol=1e-9)
    # ... it converges back onto the plan smoothly, within the limits, and ends at its target
    t = np.arange(1.0, 12.0, 0.001)
    p = np.array([nav.segment.sample(x).pos_zup_m for x in t])
    dev = np.linalg.norm(p - np.array([plan.sample(x).pos_zup_m for x in t]), axis=1)
    assert np.all(np.diff(dev[:-1]) <= 1e-9)  # the offset only shrinks
    assert np.abs(np.diff(p, axis=0)).max() < 0.005  # m per ms: no step after the reset's
    assert nav.segment.p1 == (3.0, 0.0, 2.0) and nav.segment.done(12.0)
    assert nav.segment.sample(12.0).pos_zup_m == pytest.approx((3.0, 0.0, 2.0))
    # ... and a followed setpoint (offboard velocity) keeps the step
    nav.segment = VelocityFollower(nav.setpoint_state(), nav.t_s)
    p0 = nav.setpoint_state().pos_zup_m
    nav.on_position_reset((0.0, 0.5, 0.0))
    assert nav.setpoint_state().pos_zup_m[1] == pytest.approx(p0[1] + 0.5)


def test_a_long_leg_cruises_at_the_speed_limit_and_stays_smooth():
    nav = Navigator()
    nav.t_s = 5.0
    nav.fly_to((10.0, 0.0, 3.0), yaw=1.0, speed=3.0)
    path = nav.segment
    assert isinstance(path, Path)
    t = np.arange(5.0, 5.0 + path.duration_s + 0.5, 1e-3)
    f = np.array([_derivs(path.sample(x)) for x in t])
    speed = np.linalg.norm(f[:, 3:6], axis=1)
    assert speed.max() == pytest.approx(min(3.0, 1.0 * math.dist((0, 0, 0), (10, 0, 3)) / 3.0), rel=1e-6)
    assert np.linalg.norm(f[:, 6:9], axis=1).max() <= nav.cfg.accel_mps2 * 1.001
    assert np.linalg.norm(f[:, 9:12], axis=1).max() <= nav.cfg.jerk_mps3 * 1.001
    # no step anywhere (the joints between ramps and cruise included): per 1 ms, each
    # derivative moves by at most its next derivative's bound times 1 ms
    assert np.abs(np.diff(f[:, 3:15], axis=0)).max() < 0.1
    np.testing.assert_allclose(f[-1, :3], (10.0, 0.0, 3.0), atol=1e-9)
    assert f[-1, 15] == pytest.approx(1.0) and np.abs(f[-1, 3:15]).max() == 0.0
    # the leg takes D / v plus one ramp (v / a 2.19 here), against 2.46 D / v for one polynomial
    D = math.dist((0, 0, 0), (10, 0, 3))
    assert path.duration_s == pytest.approx(D / 3.0 + RAMP_ACC * 3.0 / nav.cfg.accel_mps2)
    assert path.duration_s < 0.8 * PEAK_VEL * D / 3.0


def test_offboard_velocity_follows_smoothly_and_a_hold_brakes():
    c = Commander()
    c.armed, c.mode, c.navigator.t_s = True, HOLD, 0.0
    c.navigator.state = None
    c.offboard_setpoint((0.0, 0.0, 2.0), 0.0)
    assert c.start_offboard() == "ACCEPTED"
    rows = []
    for k in range(1, 12001):
        t = k * 1e-3
        c.navigator.t_s = t
        if t < 8.0:
            c.offboard_velocity((5.0, 0.0, -3.0), 0.5)  # capped at 2 m/s and the 1 m/s climb
        elif abs(t - 8.0) < 5e-4:
            assert c.hold() == "ACCEPTED"
        rows.append(_derivs(c.navigator.sample(t)))
    f = np.array(rows)
    assert f[7000, 3] == pytest.approx(2.0, abs=0.01) and f[7000, 5] == pytest.approx(-1.0, abs=0.01)
    assert f[7000, 15] == pytest.approx(0.5, abs=0.01)
    assert np.abs(np.diff(f[:, 3:12], axis=0)).max() < 0.05  # velocity, accel, jerk: no step (snap 16 m/s^4 at most)
    assert np.abs(f[-1, 3:6]).max() < 1e-6  # braked to rest


def test_targets_beyond_range_are_refused_whatever_the_fence():
    c = Commander()
    c.armed, c.mode, c.navigator.t_s = True, HOLD, 0.0
    c.navigator.segment = Segment((0.0, 0.0, 2.0), (0.0, 0.0, 2.0), 0.0, 0.0, 0.0, 1e-3)
    for far in ((0.0, 0.0, 1e30), (6000.0, 0.0, 2.0), (0.0, 0.0, -200.0), (math.inf, 0.0, 2.0)):
        assert c.goto(far) == "DENIED"
        assert c.offboard_setpoint(far, None) is False
    assert c.goto((10.0, 0.0, 2.0)) == "ACCEPTED"
    assert c.offboard_setpoint((10.0, 0.0, 3.0), None) is True


def test_link_timer_needs_silence_on_both_clocks():
    from fcu.vehicle import LinkTimer

    # GIVEN a link heard at sim 10 s, wall 100 s, and a 2 s timeout
    t = LinkTimer()
    assert t.silent(0.0, 0.0, 2.0)  # never heard
    t.heard(10.0, 100.0)
    # WHEN the sim runs 4x faster than the wall clock: 8 s of sim time in 2 s of wall time
    assert not t.silent(18.0, 102.0, 2.0)
    # WHEN the sim runs 4x slower: 0.5 s of sim time in 2.5 s of wall time
    assert not t.silent(10.5, 102.5, 2.0)
    # THEN only silence on both clocks is a loss
    assert t.silent(12.5, 102.5, 2.0)
    # and without a wall clock (in process) sim time alone counts
    assert t.silent(12.5, None, 2.0)


def test_datalink_loss_at_speed_does_not_trip_while_heartbeats_flow():
    from contract.frames import VehicleState
    from fcu.vehicle import HOLD, Commander, CommanderConfig

    c = Commander(CommanderConfig(dl_loss_s=2.0, failsafe_act_s=2.0, dl_action="land"))
    hover = VehicleState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    c.update(VehicleState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), 0.0, 0.0)
    assert c.arm(True) == "ACCEPTED" and c.takeoff(2.0) == "ACCEPTED"
    c.mode = HOLD
    # GIVEN sim time at 4x the wall clock, a heartbeat every wall second (4 sim s)
    for k in range(40):
        t_s, wall_s = k * 0.1 * 4, k * 0.1
        if k % 10 == 0:
            c.gcs_heartbeat(t_s, wall_s)
        c.update(hover, t_s, wall_s)
        assert c.failsafe is None, (k, c.failsafe)
    # WHEN they stop: after 2 s on both clocks the loss is declared
    for k in range(40, 80):
        c.update(hover, k * 0.4, k * 0.1)
    assert c.failsafe == "ground link lost"


def test_modes_compare_as_their_names_and_map_to_px4_custom_modes():
    from fcu.vehicle import PX4_MODE, Mode, mode_from_px4, px4_custom_mode, px4_main_sub

    assert Mode.HOLD == "HOLD" and f"{Mode.OFFBOARD}" == "OFFBOARD" and PX4_MODE["MISSION"] == (4, 4)
    for mode in Mode:
        main, sub = PX4_MODE[mode]
        assert px4_main_sub(px4_custom_mode(mode)) == (main, sub)
    # every mode a ground station can select comes back as itself; AUTO.LOITER is HOLD
    for mode in (Mode.HOLD, Mode.TAKEOFF, Mode.MISSION, Mode.RTL, Mode.LAND, Mode.OFFBOARD, Mode.POSCTL,
                 Mode.ALTCTL, Mode.MANUAL, Mode.STABILIZED, Mode.ACRO):
        assert mode_from_px4(*PX4_MODE[mode]) == mode
    assert mode_from_px4(6, 7) == Mode.OFFBOARD and mode_from_px4(4, 9) is None and mode_from_px4(9, 0) is None
    assert PX4_MODE[Mode.POSCTL] == (3, 0) and PX4_MODE[Mode.ALTCTL] == (2, 0) and PX4_MODE[Mode.MANUAL] == (1, 0)


def test_a_mission_change_speed_item_overrides_the_speed_as_the_command_does():
    from fcu.vehicle import DO_CHANGE_SPEED, NAV_WAYPOINT, MissionItem

    c = Commander()
    c.armed, c.mode, c.navigator.t_s = True, HOLD, 0.0
    c.mission = [MissionItem(0, DO_CHANGE_SPEED, None, (1.0, 3.0, -1.0, 0.0)),
                 MissionItem(1, DO_CHANGE_SPEED, None, (2.0, 0.5, -1.0, 0.0)),
                 MissionItem(2, NAV_WAYPOINT, (20.0, 0.0, 0.0), (0.0, 0.0, 0.0, math.nan))]
    assert c.start_mission() == "ACCEPTED"
    assert (c.navigator.speed_mps, c.navigator.climb_mps, c.current) == (3.0, 0.5, 2)
    assert isinstance(c.navigator.segment, Path)
    assert c.navigator.segment.peaks()[0] == pytest.approx(3.0, rel=1e-6)  # the leg cruises at the new speed


def test_the_land_detector_waits_for_a_climbing_takeoff():
    from fcu.vehicle import CommanderConfig, LandDetector

    d = LandDetector(CommanderConfig(land_alt_max_m=0.08, land_vz_max_mps=0.2))
    assert d.update(0.0, 0.02, 0.0, 0.0)  # low and still: landed
    assert d.update(0.5, 0.05, 0.1, 0.0) and d.landed_for_s(0.5) == 0.5
    assert not d.update(0.6, 0.05, 0.1, 0.0, climb_to_z_m=2.0)  # taking off
    assert not d.update(0.7, 0.5, 0.0, 0.0)  # in the air
    assert not d.update(0.8, 0.02, -0.5, 0.0)  # low but still descending
