"""Actuator saturation (issue 6): the prioritised mixer, no windup, payload extremes.

Unit cases pin the mixer's priority (yaw, then collective, then roll/pitch) and the flight
core's protections; closed-loop cases fly the practical preset (quad_x motors, T/W 2.5 at
the nominal mass) through payload steps of +100 %, -40 %, +135 % (hover at 94 % of the
total thrust) and +170 % (more than the motors can lift).
"""

import dataclasses
import functools

import numpy as np
import pytest

from contract.frames import VehicleState, state_from_odometry
from fcu.config import InitialEstimates, paper_preset, practical_preset
from fcu.core.mixer import LagCompensator, QuadXMixer
from fcu.core.trajectory import Hold
from fcu.flight import FlightCore
from gcs_tools.analysis.metrics import settle_time_s
from gcs_tools.inproc_runner import scenario_config
from sim.scenario import loads_scenario, scenario_text
from sim.simulation import Simulation

M0, G = 2.33, 9.8
MAX_N = 2.5 * M0 * G / 4.0  # the practical preset's motor limit
MIX = QuadXMixer(0.25, 0.016)


def _delivered(motors):
    u, tau = MIX.wrench_from_motors(motors)
    return np.array([u, *tau])


def _inside(motors, tol=1e-12):
    return all(-tol <= m <= MAX_N + tol for m in motors)


# -- the mixer ------------------------------------------------------------------------


def test_mixer_gives_the_exact_wrench_when_it_fits(rng):
    for _ in range(200):
        u, tau = rng.uniform(4.0, 50.0), tuple(rng.normal(scale=(0.3, 0.3, 0.02)))
        exact = MIX.motors_from_wrench(u, tau)
        if not _inside(exact, 0.0):
            continue
        motors, sat = MIX.mix(u, tau, MAX_N)
        assert motors == exact and not sat.saturated  # bit for bit: no change inside the limits
    assert MIX.mix(500.0, (9.0, 0.0, 1.0), None)[0] == MIX.motors_from_wrench(500.0, (9.0, 0.0, 1.0))


def test_mixer_gives_up_yaw_first_and_keeps_as_much_as_fits():
    # GIVEN hover at 80 % with a little roll/pitch and more yaw than the motors have
    u, tau = 0.8 * 4 * MAX_N, (0.3, -0.2, 0.2)
    assert not _inside(MIX.motors_from_wrench(u, tau))
    motors, sat = MIX.mix(u, tau, MAX_N)
    # THEN thrust, roll and pitch are exact and only yaw gave, by the largest fraction that fits
    assert sat.saturated and sat.yaw_limited and not sat.thrust_limited and not sat.roll_pitch_limited
    assert 0.0 < sat.yaw_scale < 1.0 and _inside(motors)
    np.testing.assert_allclose(_delivered(motors), [u, 0.3, -0.2, 0.2 * sat.yaw_scale], atol=1e-12)
    assert max(motors) == pytest.approx(MAX_N, abs=1e-12)  # a motor at its limit: no more yaw fits
    more = MIX.motors_from_wrench(u, (0.3, -0.2, 0.2 * (sat.yaw_scale + 1e-6)))
    assert not _inside(more)


def test_mixer_shifts_the_collective_for_roll_pitch_before_scaling_them():
    # GIVEN more collective than the motors have, with a roll and pitch demand
    u, tau = 4.2 * MAX_N, (0.5, 0.3, 0.05)
    motors, sat = MIX.mix(u, tau, MAX_N)
    # THEN roll/pitch are exact and the collective drops just enough to hold them
    assert sat.thrust_limited and sat.thrust_shift_n < 0.0 and not sat.roll_pitch_limited
    d = _delivered(motors)
    np.testing.assert_allclose(d[1:3], [0.5, 0.3], atol=1e-12)
    reach = (0.5 + 0.3) / (4.0 * MIX.d)  # how far roll/pitch move a motor from the mean
    assert d[0] == pytest.approx(u + sat.thrust_shift_n, abs=1e-12)
    assert d[0] == pytest.approx(4.0 * (MAX_N - reach), abs=1e-12) and _inside(motors)
    assert d[3] == pytest.approx(0.05 * sat.yaw_scale, abs=1e-12)  # yaw: what room is left
    # and at the bottom: a collective near zero is raised to lift the low motors off zero
    motors, sat = MIX.mix(0.5, (0.5, 0.0, 0.0), MAX_N)
    assert sat.thrust_shift_n > 0.0 and not sat.roll_pitch_limited
    assert min(motors) == pytest.approx(0.0, abs=1e-12)
    assert _delivered(motors)[1] == pytest.approx(0.5, abs=1e-12)


def test_mixer_raises_the_collective_no_higher_than_allowed():
    # GIVEN a collective near zero, roll wanted, and at most 4 N of collective to lift with
    motors, sat = MIX.mix(0.5, (2.0, 0.0, 0.0), MAX_N, raise_max_n=4.0)
    d = _delivered(motors)
    # THEN the collective stops at 4 N and roll is scaled to what fits around it
    assert d[0] == pytest.approx(4.0, abs=1e-12) and sat.roll_pitch_limited
    assert d[1] == pytest.approx(2.0 * sat.roll_pitch_scale, abs=1e-12) and min(motors) >= 0.0
    # lowering is never limited: the cap does not hold up a collective beyond the top
    assert MIX.mix(4.2 * MAX_N, (0.5, 0.3, 0.0), MAX_N, raise_max_n=4.0)[1].thrust_shift_n < 0.0


def test_mixer_scales_roll_and_pitch_together_when_no_collective_holds_them():
    u, tau = 30.0, (6.0, 3.0, 0.1)
    motors, sat = MIX.mix(u, tau, MAX_N)
    d = _delivered(motors)
    assert sat.roll_pitch_limited and 0.0 < sat.roll_pitch_scale < 1.0
    assert d[1] / d[2] == pytest.approx(2.0, rel=1e-12)  # the direction of the torque is kept
    assert min(motors) == pytest.approx(0.0, abs=1e-12) and max(motors) == pytest.approx(MAX_N, abs=1e-12)


def test_mixer_report_matches_what_is_delivered_and_each_step_was_needed(rng):
    for _ in range(2000):
        u = rng.uniform(-10.0, 70.0)
        tau = tuple(rng.normal(scale=(2.0, 2.0, 0.3)))
        motors, sat = MIX.mix(u, tau, MAX_N)
        assert _inside(motors)
        want = [u + sat.thrust_shift_n, tau[0] * sat.roll_pitch_scale,
                tau[1] * sat.roll_pitch_scale, tau[2] * sat.yaw_scale]
        np.testing.assert_allclose(_delivered(motors), want, atol=1e-9)
        reach = (abs(tau[0]) + abs(tau[1])) / (4.0 * MIX.d)  # roll/pitch swing of a motor
        a = 0.25 * u
        if sat.thrust_limited:  # roll/pitch did not fit at the asked collective...
            assert not reach <= a <= MAX_N - reach
            if not sat.roll_pitch_limited:  # ...and it moved no further than they needed
                a_new = a + 0.25 * sat.thrust_shift_n
                assert min(abs(a_new - reach), abs(a_new - (MAX_N - reach))) < 1e-9
        if sat.roll_pitch_limited:
            assert 2.0 * reach > MAX_N  # no collective in [0, 4 max] held them
        if sat.yaw_limited and sat.yaw_scale < 1.0 - 1e-6:
            bigger = (want[0], want[1], want[2], tau[2] * (sat.yaw_scale + 1e-6))
            assert not _inside(MIX.motors_from_wrench(bigger[0], bigger[1:]), 1e-12)


# -- the lag compensator --------------------------------------------------------------


def test_lag_compensator_is_unchanged_inside_the_limits(rng):
    ranked = LagCompensator(0.03, MAX_N, 5.0, mixer=MIX)
    clipped = LagCompensator(0.03, MAX_N, 5.0)
    desired = np.full(4, 7.0)
    for _ in range(500):
        desired = np.clip(desired + rng.normal(scale=0.05, size=4), 4.0, 10.0)
        a, b = ranked.update(tuple(desired), 1e-3), clipped.update(tuple(desired), 1e-3)
        assert a == b and not ranked.saturation.saturated


def test_lag_compensator_limits_its_boost_with_the_mixer_priority():
    # GIVEN the motors settled at 8 N, then a step to more thrust with a roll torque
    comp = LagCompensator(0.03, MAX_N, 5.0, mixer=MIX)
    free = LagCompensator(0.03, None, 5.0)
    for c in (comp, free):
        c.update((8.0,) * 4, 1e-3)
    step = MIX.motors_from_wrench(48.0, (0.4, 0.0, 0.02))
    out, boosted = comp.update(step, 1e-3), free.update(step, 1e-3)
    # THEN the boost is cut by the collective, not by the roll torque it carries
    assert not _inside(boosted) and _inside(out) and comp.saturation.thrust_limited
    np.testing.assert_allclose(_delivered(out)[1:3], _delivered(boosted)[1:3], atol=1e-9)


# -- the flight core ------------------------------------------------------------------


def _state(z=0.0, rate=(0.0, 0.0, 0.0), vz=0.0):
    return VehicleState((0.0, 0.0, z), (0.0, 0.0, vz), (0.0, 0.0, 0.0), rate)


def test_adaptation_freezes_while_saturated_and_keeps_the_shells_reason():
    core = FlightCore(practical_preset())
    # GIVEN 1 m below the target: the collective asked exceeds 4 T_max. The mixer learns it
    # after the law's first update; from the next update on the law is frozen.
    core.step(_state(z=-1.0, vz=-0.5), 0, Hold())
    m_hat = core.status().thrust_law.mass_est_kg
    for k in range(1, 100):
        core.set_adaptation_frozen(False)  # the shell: armed and flying
        core.step(_state(z=-1.0, vz=-0.5), k * 1000, Hold())
    st = core.status()
    # THEN the mass law is frozen and m_hat held, though the shell did not ask for it
    assert st.saturation.thrust_limited and st.thrust_law.frozen
    assert st.thrust_law.mass_est_kg == m_hat
    # a yaw demand beyond the motors freezes the rate law, not the mass law
    core = FlightCore(practical_preset())
    for k in range(5):
        core.step(_state(rate=(0.0, 0.0, 8.0)), k * 1000, Hold())
    st = core.status()
    assert st.saturation.yaw_limited and st.rate_law.frozen and not st.thrust_law.frozen
    # unsaturated, the shell's reason alone decides
    core = FlightCore(practical_preset())
    core.step(_state(), 0, Hold())
    assert not core.status().saturated and not core.status().thrust_law.frozen
    core.set_adaptation_frozen(True)
    assert core.status().thrust_law.frozen and core.status().rate_law.frozen


def test_thrust_margin_and_cannot_carry_from_the_mass_estimate():
    st = FlightCore(practical_preset()).status()
    assert st.thrust_margin == pytest.approx(0.6) and not st.cannot_carry  # T/W 2.5
    heavy = dataclasses.replace(practical_preset(), initial=InitialEstimates(mass_kg=2.35 * M0))
    st = FlightCore(heavy).status()
    assert st.thrust_margin == pytest.approx(0.06) and st.cannot_carry  # hover at 94 %
    st = FlightCore(paper_preset()).status()
    assert st.thrust_margin is None and not st.cannot_carry  # ideal actuators: no limit


def test_attitude_target_does_not_follow_a_collective_beyond_the_motors():
    # GIVEN two cores that differ only in the altitude gain, both asking far beyond 4 T_max
    base = practical_preset()
    stiff = dataclasses.replace(base, thrust=dataclasses.replace(base.thrust, ka_n_per_m=5000.0))
    targets = []
    for cfg in (base, stiff):
        core = FlightCore(cfg)
        core.step(_state(z=-0.5, rate=(0.5, -0.3, 0.0)), 0, Hold())
        assert core.status().thrust_n > 8 * MAX_N
        targets.append(core.status().attitude_target)
    # THEN the chain-rule derivatives see the same (deliverable) collective
    assert targets[0] == targets[1]


def test_desaturation_raises_the_collective_at_most_to_half_the_hover_thrust():
    # GIVEN 1 m above the target (the z loop asks for no thrust) and a roll rate to stop
    core = FlightCore(practical_preset())
    motors = core.step(_state(z=1.0, rate=(2.0, 0.0, 0.0)), 0, Hold()).motor_thrust_n
    d = _delivered(motors)
    # THEN some roll torque, on no more collective than half of m_hat g
    assert 0.0 < d[0] <= 0.5 * M0 * G + 1e-9 and d[1] < -0.5
    assert core.status().saturation.roll_pitch_limited


# -- closed loop, practical preset ----------------------------------------------------

_PAYLOAD = "[[payload]]\nt_s = 4.0\nmass_kg = 3.495\ninertia_kgm2 = [0.24, 0.24, 0.48]\n"


def _scenario_text(scale: float, t_step_s: float, duration_s: float) -> str:
    """practical.toml with its payload step replaced by mass and inertia x ``scale``."""
    text = scenario_text("practical")
    assert _PAYLOAD in text and "duration_s = 6.0" in text
    m, inertia = M0 * scale, [0.16 * scale, 0.16 * scale, 0.32 * scale]
    text = text.replace(_PAYLOAD, f"[[payload]]\nt_s = {t_step_s}\nmass_kg = {m}\ninertia_kgm2 = {inertia}\n")
    text = text.replace("duration_s = 6.0", f"duration_s = {duration_s}")
    return text.replace("fitness_window_s = [2.0, 6.0]", f"fitness_window_s = [0.0, {duration_s}]")


@functools.cache
def _fly(scale: float, t_step_s: float = 1.0, duration_s: float = 2.5) -> dict[str, np.ndarray]:
    """The in-process loop of gcs_tools.inproc_runner, reading FlightCore.status() each period."""
    sc = loads_scenario(_scenario_text(scale, t_step_s, duration_s), f"payload x{scale}")
    cfg, ref = scenario_config(sc)
    sim, core = Simulation(sc, cfg.inner_period_us), FlightCore(cfg)
    rows = []
    while True:
        cmd = core.step(state_from_odometry(sim.odometry()), sim.time_usec, ref)
        st, p = core.status(), sim.plant
        rows.append((sim.time_usec * 1e-6, *p.pos_zup_m, *st.reference.pos_zup_m,
                     st.thrust_law.mass_est_kg, p.mass_kg, st.thrust_law.frozen,
                     st.saturation.thrust_limited, st.saturation.yaw_limited,
                     st.cannot_carry, st.thrust_margin))
        if sim.done:
            break
        sim.advance(cmd.motor_thrust_n)
        assert not sim.diverged(), f"diverged at {sim.time_usec * 1e-6} s"
    a = np.array(rows, dtype=float)
    names = ("t_s", "x", "y", "z", "x_d", "y_d", "z_d", "m_hat", "m_true", "frozen",
             "thrust_limited", "yaw_limited", "cannot_carry", "margin")
    cols = {n: a[:, i] for i, n in enumerate(names)}
    cols["err_m"] = np.linalg.norm(a[:, 1:4] - a[:, 4:7], axis=1)
    return cols


@pytest.mark.parametrize(("scale", "margin"), [(2.0, 0.2), (0.6, 0.76)])
def test_practical_preset_survives_a_payload_of_plus_100_and_minus_40_percent(scale, margin):
    c = _fly(scale)
    t, after = c["t_s"], c["t_s"] >= 1.0
    settle = settle_time_s(t, c["m_hat"], c["m_true"], 1.0)
    assert settle is not None and settle <= 0.5  # 0.28 s (+100 %), 0.38 s (-40 %)
    assert c["m_hat"][-1] == pytest.approx(M0 * scale, rel=0.02)
    assert c["err_m"][after].max() < 0.02  # 13 mm, 5 mm at the step
    assert c["err_m"][t > t[-1] - 0.5].max() < 0.005  # as before the step (2 mm)
    assert not c["cannot_carry"].any()
    assert c["margin"][-1] == pytest.approx(margin, abs=0.005)


def test_a_payload_near_the_limit_is_carried_without_windup_and_reported():
    # +135 %: hover at 94 % of 4 T_max. The climb after the step holds the collective at
    # the top for 1.7 s; yaw gives all the way.
    c = _fly(2.35, 1.0, 4.0)
    t, m_true = c["t_s"], 2.35 * M0
    assert c["thrust_limited"].any() and c["yaw_limited"].any()
    # no windup: m_hat comes up to the mass from below (unfrozen it runs to the 3 m0 bound)
    assert c["m_hat"].max() <= 1.02 * m_true
    assert np.all(c["frozen"][c["thrust_limited"] > 0])
    assert c["m_hat"][-1] == pytest.approx(m_true, rel=0.02)
    assert c["err_m"][t > t[-1] - 0.5].max() < 0.005
    # carried, but with 6 % left: reported
    assert c["margin"][-1] == pytest.approx(0.06, abs=0.005) and c["cannot_carry"][-1]


def test_a_payload_beyond_the_motors_is_reported_and_m_hat_does_not_wind_up():
    # +170 %: hover would need 108 % of 4 T_max; the vehicle sinks at full collective.
    c = _fly(2.7, 1.0, 2.0)
    t = c["t_s"]
    held = np.nonzero(c["thrust_limited"] > 0)[0]
    assert len(held) and t[held[0]] < 1.1
    # m_hat holds from the moment the collective is limited: it stays what the motors can lift
    assert np.all(c["m_hat"][held[0]:] == c["m_hat"][held[0]])
    assert c["m_hat"].max() < 4 * MAX_N / G
    # reported within half a second, to the end, though m_hat alone would not tell
    late = t >= 1.5
    assert np.all(c["cannot_carry"][late] > 0) and np.all(c["margin"][late] > 0.1)
    assert c["z_d"][-1] - c["z"][-1] > 0.3  # it sinks at full collective
