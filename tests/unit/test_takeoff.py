"""The motors' spool-up after arming (COM_SPOOLUP_TIME) and the take-off ramp (MPC_TKO_RAMP_T),
as PX4's TakeoffHandling (fcu/vehicle/takeoff.py): the Commander on its own, and flown in
process on the demo's airframe through the one vehicle tick (fcu.autopilot.Autopilot)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contract.codec import Codec
from contract.codec import mavlink as M
from contract.frames import VehicleState
from fcu.autopilot import Autopilot
from fcu.config import flight_config_from_table, preset
from fcu.flight import FlightCore
from fcu.links.ground import VehicleLink
from fcu.vehicle import NAV_TAKEOFF, NAV_WAYPOINT, Commander, CommanderConfig, MissionItem, Mode
from fcu.vehicle.manual import Sticks
from fcu.vehicle.takeoff import TakeoffState
from sim.scenario import load_scenario
from sim.simulation import Simulation

IDLE_N = CommanderConfig().idle_thrust_n
SPOOLUP_S, RAMP_S = CommanderConfig().spoolup_s, CommanderConfig().takeoff_ramp_s
GROUND = (0.0, 0.0, -0.003)  # resting on the compliant ground's feet


def _state(pos=GROUND) -> VehicleState:
    return VehicleState(tuple(pos), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _armed(cfg: CommanderConfig | None = None, t0: float = 1.0) -> Commander:
    c = Commander(cfg)
    c.update(_state(), t0)
    assert c.arm(True) == "ACCEPTED"
    return c


def test_the_defaults_are_px4s():
    assert (SPOOLUP_S, RAMP_S) == (1.0, 3.0)  # COM_SPOOLUP_TIME, MPC_TKO_RAMP_T


def test_arming_spools_the_motors_up_from_zero_to_idle():
    # GIVEN a vehicle on the ground, armed at t = 1 s
    c = _armed()
    # WHEN the override is sampled every 0.1 s
    seen = {}
    for k in range(16):
        t = 1.0 + 0.1 * k
        c.update(_state(), t)
        seen[k] = c.motor_override()
    # THEN the motors rise linearly from 0 to idle over COM_SPOOLUP_TIME, then stay there
    for k in range(11):
        assert seen[k] == pytest.approx((IDLE_N * k / 10,) * 4, abs=1e-12), k
    assert all(seen[k] == (IDLE_N,) * 4 for k in range(10, 16))
    assert c.takeoff_state == TakeoffState.READY_FOR_TAKEOFF and c.adaptation_frozen
    # AND disarming cuts them
    assert c.arm(False) == "ACCEPTED" and c.motor_override() == (0.0,) * 4


def _hold_then_ramp(c: Commander, t_ask: float) -> dict:
    """Ticks of 10 ms from t_ask to t_ask + 6 s: per tick the reference's height, the
    override, the ramp's share, landed, frozen and the take-off state."""
    log = {}
    for k in range(601):
        t = round(t_ask + 0.01 * k, 6)
        c.update(_state(), t)
        log[round(t - 1.0, 2)] = (c.navigator.sample(t).pos_zup_m[2], c.motor_override(), c.takeoff_ramp(), c.landed,
                                  c.adaptation_frozen, c.takeoff_state)
    return log


def _check_waits_for_spoolup_and_ramp(log: dict, ask_s: float) -> None:
    """``log`` keyed by time since arming (s): the take-off asked for at ask_s waits on the
    ground for the spool-up (1 s), then ramps (3 s), then climbs."""
    ready = max(ask_s, SPOOLUP_S)
    for t, (z_ref, override, ramp, landed, frozen, st) in log.items():
        if t < ready + RAMP_S - 1e-9:
            # held on the ground: the reference there, landed, the adaptation frozen
            assert z_ref == pytest.approx(GROUND[2], abs=1e-12) and landed and frozen, t
        if t < SPOOLUP_S - 1e-9:
            assert st == TakeoffState.SPOOLUP and override == pytest.approx((IDLE_N * t / SPOOLUP_S,) * 4), t
        elif t < ready + RAMP_S - 1e-9:
            # the ramp: the core's command blended in from idle, p from 0 to 1
            assert st == TakeoffState.RAMPUP and override is None, t
            assert ramp == pytest.approx((t - ready) / RAMP_S, abs=1e-9), t
    # then the climb, from the ground where it waited, at rest
    t_go = ready + RAMP_S
    after = [(t, v) for t, v in log.items() if t >= t_go - 1e-9]
    assert all(v[5] == TakeoffState.FLIGHT and v[1] is None and v[2] is None for _, v in after)
    assert after[0][1][0] == pytest.approx(GROUND[2], abs=1e-9)
    assert after[-1][1][0] > GROUND[2] + 0.3


def test_a_takeoff_during_the_spoolup_waits_for_it_and_for_the_ramp():
    # GIVEN a vehicle armed at t = 1 s
    c = _armed()
    # WHEN a takeoff is asked for 0.3 s later, while the motors spool up
    c.update(_state(), 1.3)
    assert c.takeoff(2.0) == "ACCEPTED" and c.mode == Mode.TAKEOFF and c.nav_state == Mode.TAKEOFF
    # THEN it is accepted at once and flown when the spool-up and the ramp are done
    log = _hold_then_ramp(c, 1.3)
    _check_waits_for_spoolup_and_ramp(log, 0.3)


def test_a_mission_started_during_the_spoolup_waits_too():
    c = _armed()
    c.mission = [MissionItem(0, NAV_TAKEOFF, (0.0, 0.0, 2.0), (0.0, 0.0, 0.0, math.nan)),
                 MissionItem(1, NAV_WAYPOINT, (3.0, 0.0, 2.0), (0.0, 0.0, 0.0, math.nan))]
    c.update(_state(), 1.2)
    assert c.start_mission() == "ACCEPTED" and c.mode == Mode.MISSION
    log = _hold_then_ramp(c, 1.2)
    _check_waits_for_spoolup_and_ramp(log, 0.2)
    assert c.current == 0  # still flying to the first item: nothing was skipped while it waited


def test_offboard_selected_disarmed_waits_for_the_spoolup_after_arming():
    """MAVSDK's offboard flow from the ground: setpoints, offboard.start() disarmed, arm."""
    c = Commander()
    c.update(_state(), 1.0)
    c.offboard_setpoint((0.0, 0.0, 2.0), 0.0)
    assert c.select_mode(Mode.OFFBOARD) == "ACCEPTED" and not c.armed
    assert c.arm(True) == "ACCEPTED" and c.mode == Mode.OFFBOARD
    log = {}
    for k in range(601):
        t = round(1.0 + 0.01 * k, 6)
        c.offboard_setpoint((0.0, 0.0, 2.0), 0.0)  # the stream goes on
        c.update(_state(), t)
        log[round(t - 1.0, 2)] = (c.navigator.sample(t).pos_zup_m[2], c.motor_override(), c.takeoff_ramp(), c.landed,
                                  c.adaptation_frozen, c.takeoff_state)
    _check_waits_for_spoolup_and_ramp(log, 0.0)


def test_a_stick_takeoff_waits_and_losing_the_sticks_meanwhile_calls_it_off():
    c = _armed()
    src = (255, 190)
    c.manual_control(Sticks(), src)
    assert c.select_mode(Mode.POSCTL) == "ACCEPTED"
    c.manual_control(Sticks(throttle=0.9), src)
    c.update(_state(), 1.1)  # throttle up during the spool-up: a takeoff, held
    assert c.mode == Mode.POSCTL and c.takeoff_held and c.landed
    assert c.motor_override() == pytest.approx((IDLE_N * 0.1,) * 4)
    # WHEN the sticks fall silent for COM_RC_LOSS_T while it waits
    c.update(_state(), 1.1 + c.cfg.rc_loss_s + 0.01)
    # THEN the takeoff is called off: idle on the ground, still in POSCTL for the ground station
    c.update(_state(), 2.5)
    assert c.mode == Mode.IDLE and c.nav_state == Mode.POSCTL and not c.takeoff_held
    assert c.motor_override() == (IDLE_N,) * 4 and c.takeoff_state == TakeoffState.READY_FOR_TAKEOFF


def test_hold_during_the_ramp_calls_the_takeoff_off():
    c = _armed()
    c.update(_state(), 2.5)  # spooled up
    assert c.takeoff(2.0) == "ACCEPTED"
    c.update(_state(), 2.6)  # the ramp starts at the first tick after the request
    c.update(_state(), 3.1)
    assert c.takeoff_state == TakeoffState.RAMPUP and c.takeoff_ramp() == pytest.approx(0.5 / RAMP_S)
    assert c.select_mode(Mode.HOLD) == "ACCEPTED"
    c.update(_state(), 3.11)
    assert c.mode == Mode.IDLE and c.takeoff_state == TakeoffState.READY_FOR_TAKEOFF
    assert c.motor_override() == (IDLE_N,) * 4 and c.navigator.sample(3.11).pos_zup_m == pytest.approx(GROUND)


def test_zero_spoolup_and_ramp_times_are_the_old_behaviour():
    # GIVEN COM_SPOOLUP_TIME = 0 and MPC_TKO_RAMP_T = 0
    cfg = CommanderConfig(spoolup_s=0.0, takeoff_ramp_s=0.0)
    c = _armed(cfg)
    # THEN idle at once on arming, and a takeoff flies at the next tick, its setpoint from the
    # time it was asked for (not retimed)
    assert c.motor_override() == (IDLE_N,) * 4
    c.update(_state(), 1.001)
    assert c.motor_override() == (IDLE_N,) * 4 and c.takeoff_state == TakeoffState.READY_FOR_TAKEOFF
    assert c.takeoff(2.0) == "ACCEPTED"
    t0 = c.navigator.segment.t0_s
    c.update(_state(), 1.002)
    assert c.takeoff_state == TakeoffState.FLIGHT and c.motor_override() is None and c.takeoff_ramp() is None
    assert not c.landed and c.navigator.segment.t0_s == t0 == 1.001


# -- flown on the demo's airframe ---------------------------------------------------------
def _fly(cfg: CommanderConfig, until_s: float, arm_s: float = 0.5, takeoff_s: float = 0.5, alt_m: float = 2.0,
         land_s: float | None = None):
    """demo.toml (compliant ground, quad-X motors with lag) through Autopilot.step; arm, take
    off (and land) at the given times. Per period: t, collective sent (N), z (m), m_hat (kg)."""
    sc = load_scenario("demo")
    fcfg = flight_config_from_table(sc.fcu_table)
    sim = Simulation(sc, fcfg.inner_period_us)
    c = Commander(cfg)
    ap = Autopilot(FlightCore(fcfg), commander=c)
    rows = []
    while sim.time_usec * 1e-6 < until_s:
        t = sim.time_usec * 1e-6
        if abs(t - arm_s) < 5e-4:
            assert c.arm(True) == "ACCEPTED"
        if abs(t - takeoff_s) < 5e-4:
            assert c.takeoff(alt_m) == "ACCEPTED"
        if land_s is not None and abs(t - land_s) < 5e-4:
            assert c.land() == "ACCEPTED"
        cmd = ap.step(sim.fcu_state(), sim.time_usec)
        rows.append((t, sum(cmd.motor_thrust_n), sim.plant.x[2], ap.core.thrust_law.status().mass_est_kg))
        sim.advance(cmd.motor_thrust_n)
    return np.array(rows), c


def test_the_takeoff_thrust_rises_without_a_step_and_m_hat_does_not_wind_up():
    # GIVEN the defaults: armed and asked to take off at 0.5 s
    rows, c = _fly(CommanderConfig(), 8.0)
    t, u, z, m_hat = rows.T
    rise = np.diff(u)
    # THEN the collective sent rises from 0 without a step: over the spool-up and the ramp by
    # (idle collective) / 1 s and (the law's ~20 N) / 3 s (a few mN per 1 ms period), and in the
    # climb after it by no more than the 250 Hz outer loop's steps through the lag compensator
    spool, ramp = (t >= 0.5) & (t < 1.5), (t >= 1.5) & (t < 4.5)
    assert rise[spool[1:]].max() < 4 * IDLE_N / SPOOLUP_S * 1e-3 + 1e-9
    assert rise[ramp[1:]].max() < 0.02
    assert rise.max() < 1.5
    assert u[np.searchsorted(t, 4.499)] > 15.0  # near the weight (22.8 N) when the climb starts
    # AND it stayed on the ground until then and climbed after
    assert z[t < 4.5].max() < 0.001 and z[-1] > 1.0
    # AND m_hat did not move while the ramp limited the thrust (frozen until FLIGHT and 8 cm up)
    assert np.all(m_hat[z < 0.08] == 2.33)
    assert abs(m_hat[-1] - 2.33) / 2.33 < 0.01
    assert c.mode == Mode.HOLD  # arrived


def test_m_hat_does_not_take_the_ground_for_a_lighter_vehicle_at_touchdown():
    # GIVEN a take-off to 1 m and a landing at MPC_LAND_SPEED on the compliant ground
    rows, c = _fly(CommanderConfig(), 10.8, alt_m=1.0, land_s=8.0)
    t, u, z, m_hat = rows.T
    touchdown = t[np.argmax((t > 8.0) & (z < 0.0))]  # measured 10.04 s
    assert c.mode == Mode.LANDED and 9.5 < touchdown < 10.4
    # THEN m_hat stays where the flight left it through the touchdown: the feet carry weight
    # some 20 ms before the land detector sees the vehicle stop, and without the freeze near
    # the ground the mass law took that for a lighter vehicle (2.330 -> 2.275 kg, -2.4 %)
    before = m_hat[np.searchsorted(t, touchdown - 0.1)]
    assert abs(before - 2.33) / 2.33 < 0.005
    assert np.abs(m_hat[t > touchdown - 0.1] - before).max() < 1e-9


def test_without_the_ramp_the_takeoff_thrust_steps():
    # GIVEN MPC_TKO_RAMP_T = 0 (the old behaviour: a positive control for the test above)
    rows, _ = _fly(CommanderConfig(takeoff_ramp_s=0.0), 3.0, takeoff_s=1.6)
    t, u, z, _ = rows.T
    # THEN the collective steps from idle to the law's hover thrust in one period
    assert np.diff(u).max() > 15.0
    assert t[np.argmax(np.diff(u)) + 1] == pytest.approx(1.6, abs=1.5e-3)


# -- the parameters ----------------------------------------------------------------------
@pytest.mark.parametrize("pid,field,good,bad", [
    ("COM_SPOOLUP_TIME", "spoolup_s", 2.5, 31.0),
    ("MPC_TKO_RAMP_T", "takeoff_ramp_s", 0.0, 5.5),
])
def test_the_parameters_are_set_by_param_set_within_px4s_range(pid, field, good, bad):
    core = FlightCore(preset("practical"))
    c = Commander()
    c.update(_state(), 0.0)
    link = VehicleLink(core, Codec(1, 1), commander=c)
    gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)
    parser = Codec(255, 190)

    def param_set(value):
        out = link.datagram_received(M.MAVLink_param_set_message(1, 1, pid.encode(), value, 9).pack(gcs),
                                     ("127.0.0.1", 14550), 1000)
        return [m for b, _ in out for m in parser.decode(b)]

    default = getattr(c.cfg, field)
    msgs = param_set(bad)
    assert getattr(c.cfg, field) == default  # out of range: refused, the old value stays
    assert [m.param_value for m in msgs if m.get_type() == "PARAM_VALUE"] == [pytest.approx(default)]
    msgs = param_set(good)
    assert getattr(c.cfg, field) == good
    assert [m.param_value for m in msgs if m.get_type() == "PARAM_VALUE"] == [pytest.approx(good)]
