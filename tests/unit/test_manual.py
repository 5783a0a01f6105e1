"""Stick input and the modes flown from it (POSCTL, ALTCTL), in process: PX4's stick
mapping, COM_RC_IN_MODE, and closed-loop flights with the demo airframe (RC loss included)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contract.frames import state_from_odometry
from fcu.autopilot import Autopilot
from fcu.config import flight_config_from_table
from fcu.flight import FlightCore
from fcu.vehicle import Commander, CommanderConfig, Mode
from fcu.vehicle.manual import G_MPS2, Sticks, altitude_command, expo_deadzone, position_command
from sim.scenario import load_scenario
from sim.simulation import Simulation

CFG = CommanderConfig()
SRC = (255, 190)


def test_sticks_as_px4_reads_them():
    assert Sticks.from_mavlink(0, 0, 500, 0).centred
    assert Sticks.from_mavlink(0x7FFF, 0x7FFF, 0x7FFF, 0x7FFF).centred  # invalid axes: centred
    assert Sticks.from_mavlink(2000, -2000, -5, 1000) == Sticks(1.0, -1.0, 0.0, 1.0)
    assert expo_deadzone(0.09, 0.6, 0.1) == 0.0 and expo_deadzone(1.0, 0.6, 0.1) == pytest.approx(1.0)
    assert expo_deadzone(-0.55, 0.0, 0.1) == pytest.approx(-0.5)


def test_position_sticks_map_to_velocity_in_the_heading_frame():
    (vx, vy, vz), r = position_command(Sticks(pitch=1.0), 0.0, CFG, 1.0)
    assert (vx, vy, vz, r) == pytest.approx((CFG.manual_speed_mps, 0.0, 0.0, 0.0))
    (vx, vy, _), _ = position_command(Sticks(roll=1.0), 0.0, CFG, 1.0)
    assert (vx, vy) == pytest.approx((0.0, -CFG.manual_speed_mps))  # right = East = -y (zup)
    # heading East (NED yaw +90 deg, zup -90 deg): forward is East
    (vx, vy, _), _ = position_command(Sticks(pitch=1.0), -math.pi / 2, CFG, 1.0)
    assert (vx, vy) == pytest.approx((0.0, -CFG.manual_speed_mps), abs=1e-9)
    # diagonal full stick is clipped to the speed; throttle up climbs, yaw right turns clockwise
    (vx, vy, vz), r = position_command(Sticks(1.0, 1.0, 1.0, 1.0), 0.0, CFG, 1.5)
    assert math.hypot(vx, vy) == pytest.approx(CFG.manual_speed_mps) and vz == pytest.approx(1.5)
    assert r == pytest.approx(-CFG.manual_yaw_rate_max_radps)
    assert position_command(Sticks(throttle=0.0), 0.0, CFG, 1.0)[0][2] == pytest.approx(-1.0)


def test_altitude_sticks_map_to_the_tilt_acceleration():
    (ax, ay), vz, r = altitude_command(Sticks(pitch=1.0), 0.0, CFG, 1.0)
    assert (ax, ay, vz, r) == pytest.approx((G_MPS2 * math.tan(CFG.manual_tilt_max_rad), 0.0, 0.0, 0.0))
    assert altitude_command(Sticks(), 0.3, CFG, 1.0) == ((0.0, 0.0), 0.0, 0.0)


@pytest.mark.parametrize(("mode", "first_only", "taken"), [
    ("rc", False, False), ("disabled", False, False), ("joystick", False, True), ("fallback", False, True),
    ("keep_first", True, True)])
def test_com_rc_in_mode_decides_which_joysticks_are_taken(mode, first_only, taken):
    c = Commander(CommanderConfig(rc_in_mode=mode))
    assert c.manual_control(Sticks(pitch=0.5), SRC) == taken
    assert c.manual_control(Sticks(pitch=0.2), (250, 1)) == (taken and not first_only)


def _fly(script, until_s, cfg=None):
    sc = load_scenario("demo")
    fcfg = flight_config_from_table(sc.fcu_table)
    sim, core = Simulation(sc, fcfg.inner_period_us), FlightCore(fcfg)
    c = Commander(cfg, ground_z_m=0.0)
    ap = Autopilot(core, commander=c)  # the one vehicle tick: with the take-off ramp's motors
    rows = []
    while sim.time_usec * 1e-6 < until_s:
        t = sim.time_usec * 1e-6
        state = state_from_odometry(sim.odometry())
        script(c, t)
        sim.advance(ap.step(state, sim.time_usec).motor_thrust_n)
        rows.append((t, *state.pos_zup_m, *state.euler_zup_rad, core.row()[8]))
    return np.array(rows), c


def _at(t, t0):
    return abs(t - t0) < 5e-4


# The climb of a takeoff starts COM_SPOOLUP_TIME + MPC_TKO_RAMP_T after it is asked for at arming
W = CFG.spoolup_s + CFG.takeoff_ramp_s


def test_posctl_flies_the_stick_direction_brakes_and_holds_then_rc_loss_returns():
    modes = {}

    def script(c, t):
        if _at(t, 0.2):
            assert c.arm(True) == "ACCEPTED" and c.takeoff(2.0) == "ACCEPTED"
        if W + 5.0 <= t < W + 12.0 and round(t * 1000) % 100 == 0:  # MANUAL_CONTROL at 10 Hz
            c.manual_control(Sticks(pitch=0.6) if t < W + 7.0 else Sticks(), SRC)
        if _at(t, W + 5.05):
            assert c.select_mode(Mode.POSCTL) == "ACCEPTED"
        modes[round(t - W, 3)] = c.mode

    rows, c = _fly(script, W + 12.6)
    t = rows[:, 0] - W
    x = rows[:, 1]
    assert x[np.searchsorted(t, 7.0)] > 0.5  # north (forward at yaw 0)
    assert np.abs(rows[:, 2]).max() < 0.1 and np.abs(rows[(t > 5) & (t < 12), 3] - 2.0).max() < 0.15
    hold = (t > 11.5) & (t < 12.0)
    assert np.ptp(x[hold]) < 0.05  # centred sticks: braked and holding
    assert modes[11.9] == Mode.POSCTL
    # sticks stopped at 11.9 s: COM_RC_LOSS_T 0.5 s later NAV_RCL_ACT (rtl)
    assert modes[12.3] == Mode.POSCTL and c.mode == Mode.RTL
    assert any("manual control lost" in v for k, v in c.events if k == "text")
    assert np.abs(np.diff(rows[:, 7])).max() < 0.05  # desired roll rate: no step


def test_altctl_tilts_with_the_stick_and_holds_the_altitude():
    def script(c, t):
        if _at(t, 0.2):
            assert c.arm(True) == "ACCEPTED" and c.takeoff(2.0) == "ACCEPTED"
        if W + 5.0 <= t and round(t * 1000) % 100 == 0:
            c.manual_control(Sticks(roll=0.3) if t < W + 7.0 else Sticks(), SRC)
        if _at(t, W + 5.05):
            assert c.select_mode(Mode.ALTCTL) == "ACCEPTED"

    rows, c = _fly(script, W + 9.0)
    t = rows[:, 0] - W
    assert c.mode == Mode.ALTCTL
    i7 = np.searchsorted(t, 7.0)
    assert rows[i7, 4] > 0.05  # rolled right (zup phi > 0 is right-side down in FLU... see frames)
    assert rows[-1, 2] < -0.5  # drifted East (-y zup)
    assert np.abs(rows[t > 5.0, 3] - 2.0).max() < 0.15  # altitude held


def test_qgc_virtual_joystick_flow_posctl_from_the_ground_takes_off_flies_lands_and_disarms():
    """GIVEN QGroundControl's virtual joystick (MANUAL_CONTROL at 10 Hz) and Position selected
    on the ground, disarmed WHEN it arms, holds the throttle centred, pushes it up, flies
    forward, then pulls it down THEN the motors idle until the throttle passes 65 % (PX4's
    manual takeoff), it climbs and leaves "landed", flies the stick, descends to the ground,
    is landed, and COM_DISARM_LAND disarms it; the heartbeat's mode is POSCTL throughout."""
    log = {}

    # the throttle goes up at 3 s, spooled up since 1.5 s: the climb starts MPC_TKO_RAMP_T later
    r = CFG.takeoff_ramp_s

    def throttle(t):
        if t < 3.0:
            return 0.5  # centred: on the ground at idle
        if t < r + 6.0:
            return 1.0  # full up: takeoff (the ramp), climb
        if t < r + 12.0:
            return 0.5  # hold the altitude (pitch forward from 7 s to 9 s)
        return 0.0  # full down: descend and land

    def script(c, t):
        if round(t * 1000) % 100 == 0:
            c.manual_control(Sticks(pitch=0.5 if r + 7.0 <= t < r + 9.0 else 0.0, throttle=throttle(t)), SRC)
        if _at(t, 0.2):
            assert c.select_mode(Mode.POSCTL) == "ACCEPTED" and not c.armed  # selected disarmed
        if _at(t, 0.5):
            assert c.arm(True) == "ACCEPTED"
        log[round(t, 2)] = (c.mode, c.nav_state, c.landed, c.armed, c.motor_override(), c.takeoff_ramp())

    rows, c = _fly(script, r + 22.0)
    t, z = rows[:, 0], rows[:, 3]
    assert log[0.1][1] == Mode.HOLD  # AUTO.LOITER at boot, as PX4 without RC
    assert {v[1] for k, v in log.items() if k >= 0.2} == {Mode.POSCTL}  # then POSCTL, disarmed and armed
    # armed, throttle centred: idle on the ground (spooled up, COM_SPOOLUP_TIME after arming)
    assert log[2.9][0] == Mode.IDLE and log[2.9][2] and log[2.9][4] == (CFG.idle_thrust_n,) * 4
    assert log[1.0][4] == pytest.approx((CFG.idle_thrust_n * 0.5 / CFG.spoolup_s,) * 4, abs=0.005)  # half-way
    assert np.abs(z[t < 3.0]).max() < 0.02
    # throttle up: the take-off ramp on the ground, then it takes off, no longer landed, the controller flies
    assert log[4.5][0] == Mode.POSCTL and log[4.5][2] and log[4.5][4] is None and 0.0 < log[4.5][5] < 1.0
    assert log[r + 4.5][0] == Mode.POSCTL and not log[r + 4.5][2] and log[r + 4.5][4] is None
    assert log[r + 4.5][5] is None
    t = t - r  # from here on, the old timeline
    assert z[np.searchsorted(t, 6.0)] > 1.0
    assert np.ptp(z[(t > 9.5) & (t < 12.0)]) < 0.05  # centred: braked, then the altitude held
    assert rows[np.searchsorted(t, 11.0), 1] > 1.0  # flew forward (north)
    # throttle down: lands, landed, then COM_DISARM_LAND later disarmed
    landed_at = min(k for k, v in log.items() if k > r + 12.0 and v[0] == Mode.LANDED)
    assert log[landed_at][2] and log[landed_at][4] == (CFG.idle_thrust_n,) * 4
    assert not c.armed and c.mode == Mode.DISARMED and c.nav_state == Mode.POSCTL
    disarmed_at = min(k for k, v in log.items() if k > r + 12.0 and not v[3])
    assert disarmed_at - landed_at == pytest.approx(CFG.disarm_after_land_s, abs=0.05)
    assert abs(z[-1]) < 0.05
    texts = [v for k, v in c.events if k == "text"]
    assert "mode IDLE -> POSCTL (throttle up: takeoff)" in texts and "landed: auto-disarm" in texts
