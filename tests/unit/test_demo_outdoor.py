"""Outdoors on a GPS, in one process with the ground link's MAVLink in between (fcu.script):
demo_outdoor's mission with the payload grab and release flown on IMU + GPS + baro + mag
through the fcu's EKF, and a GPS outage on the outdoor vehicle (PX4's mode fallback: descend
blind once the position is lost, back to the mode it was in once it is regained)."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

from fcu.script import Step, load_script
from gcs_tools.analysis.demo import summarise_flight
from gcs_tools.ground.mission_client import load_plan
from gcs_tools.inproc_runner import run_ground_inproc
from sim.scenario import loads_scenario, scenario_text, scenario_text_variant


def _scenario(name: str, **changes):
    path = str(resources.files("sim.scenarios").joinpath(f"{name}.toml"))
    return loads_scenario(scenario_text_variant(scenario_text(path), path, **changes), path)


@pytest.fixture(scope="module")
def demo():
    steps = load_script(str(resources.files("sim.scenarios").joinpath("demo_script.toml")))
    run, record = run_ground_inproc(_scenario("demo_outdoor"), steps)
    return run, record, summarise_flight(run.cols, record)


def test_flies_the_mission_to_the_end_and_lands(demo):
    run, record, s = demo
    assert run.diverged_at_s is None
    items = load_plan(str(resources.files("sim.scenarios").joinpath("demo.plan")))
    assert [seq for seq, _ in s["reached"]] == list(range(len(items)))
    # measured (sensor seed 1, wind seed 2): landed and disarmed at 56.0 s
    assert record.landed_disarmed_s is not None and record.landed_disarmed_s < 65.0
    assert all(r.endswith("ACCEPTED") for _, _, r in record.results), record.results
    # the ground sees the receiver's own fix: 3D, 10 satellites (gazebo_classic's)
    assert record.gps_raw == (3, 10)


def test_flies_the_estimate_to_the_setpoints_and_navigates_within_the_gps_error(demo):
    _, _, s = demo
    tr = s["tracking"]
    # measured: 47 mm in hover, 55 mm on the move (the flown state: the estimate)
    assert tr["hover_est_rms_m"] < 0.08 and tr["moving_est_rms_m"] < 0.10
    # the EKF's error against the truth is the GPS's own (a 12 s correlated bias: no filter
    # removes it), not more; vertically the barometer's height keeps it below the GPS's
    # (measured 1.93 m vs 1.93 m horizontally, 0.98 m vs 2.67 m vertically)
    assert tr["nav_rms_xy_m"] < 1.2 * tr["gps_rms_xy_m"]
    assert tr["nav_rms_z_m"] < 0.6 * tr["gps_rms_z_m"]


def test_m_hat_and_the_mass_since_the_event_follow_each_payload_event(demo):
    _, record, s = demo
    events = s["payload_events"]
    assert [(e["mass_before_kg"], e["mass_after_kg"]) for e in events] == [(2.33, 3.13), (3.13, 2.33)]
    for e in events:
        # measured: within 2 % 0.36 / 0.35 s after the event, 0.94 / 0.73 % at worst while it
        # holds the point, dips of 19 / 4 mm against the pre-event height error
        assert e["first_within_s"] is not None and e["first_within_s"] < 1.0, e
        assert e["mhat_max_err_hold_pct"] < 2.0, e
        assert abs(e["z_dip_mm"]) < 50.0, e
        # the mass since the event: within 1 % of the truth at the end of the hold, its
        # stated std below 1 % and the truth within 3 of them (measured 3.123 +- 0.007 kg for
        # 3.130, 2.333 +- 0.007 kg for 2.330)
        seg, std, true = e["mseg_hold_kg"], e["mseg_hold_std_kg"], e["mass_after_kg"]
        assert abs(seg / true - 1) < 0.01 and 0 < std < 0.01 * true, e
        assert abs(seg - true) < 3 * std + 0.002, e
    # ... and the ground station got it (NAMED_VALUE_FLOAT MASS_SEG and MASS_STD) after each
    seg = [(t, v) for t, name, v in record.mass_segment if name == "MASS_SEG"]
    std = [v for _, name, v in record.mass_segment if name == "MASS_STD"]
    assert seg and std and all(np.isfinite(std))
    for e in events:
        during = [v for t, v in seg if e["t_s"] + 3.0 <= t <= e["t_s"] + 5.0]
        assert during and all(abs(v / e["mass_after_kg"] - 1) < 0.03 for v in during), (e, during)


OUTAGE_S = (14.0, 24.0)  # the 10 s


@pytest.fixture(scope="module")
def outage():
    # the outdoor vehicle: take off to 5 m, hold, lose the GPS for 10 s, land
    steps = [Step(0.5, "arm", wait="armable"), Step(1.0, "takeoff", alt_m=5.0), Step(30.0, "land")]
    sc = _scenario("outdoor", duration_s=47.0, **{"metrics.fitness_window_s": [0.0, 47.0],
                                                 "sensors.gps.outages_s": [list(OUTAGE_S)]})
    texts: list[str] = []
    run, record = run_ground_inproc(sc, steps, log=texts.append)
    return run, record


def test_a_gps_outage_descends_blind_then_resumes_the_mode_it_was_in(outage):
    run, record = outage
    assert run.diverged_at_s is None
    said = [(t, text) for t, text in record.texts]
    lost = [t for t, text in said if "position lost" in text]
    back = [t for t, text in said if "position regained" in text]
    # EKF2's no-aiding timeout (5 s) after the last fix, then the regained fix passing its checks
    assert lost and OUTAGE_S[0] + 4.0 < lost[0] < OUTAGE_S[0] + 6.5, said
    assert back and OUTAGE_S[1] < back[0] < OUTAGE_S[1] + 3.0, said
    assert any("HOLD" in text or "LOITER" in text.upper() for t, text in said if t == back[0]), said
    c, t = run.cols, run.cols["t_s"]
    # dead reckoning, then descending blind: below where it held, never on the ground before
    # the landing, and the truth does not run away (measured ~2.5 m in the demo's 10 s)
    blind = (t >= lost[0]) & (t <= back[0])
    held = (t >= OUTAGE_S[0] - 2.0) & (t < OUTAGE_S[0])
    assert np.min(c["z_m"][blind]) < np.mean(c["z_m"][held]) - 0.2
    assert np.min(c["z_m"][(t > 8.0) & (t < 30.0)]) > 0.3
    drift = np.hypot(c["x_m"][blind] - np.mean(c["x_m"][held]), c["y_m"][blind] - np.mean(c["y_m"][held]))
    assert np.max(drift) < 5.0
    # ... then it lands and disarms on the script's land
    assert record.landed_disarmed_s is not None and 30.0 < record.landed_disarmed_s < 47.0


def test_an_outage_longer_than_the_descent_lands_blind_and_disarms():
    # GIVEN 2 m up and the GPS gone from 12 s for good (the descent at MPC_LAND_SPEED takes ~3 s)
    steps = [Step(0.5, "arm", wait="armable"), Step(1.0, "takeoff", alt_m=2.0)]
    sc = _scenario("outdoor", duration_s=30.0, **{"metrics.fitness_window_s": [0.0, 30.0],
                                                 "sensors.gps.outages_s": [[12.0, 30.0]]})
    run, record = run_ground_inproc(sc, steps)
    assert run.diverged_at_s is None
    said = [text for _, text in record.texts]
    # THEN it descends blind, lands, disarms itself (PX4's Descend ends on the ground) and
    # nothing resumes
    assert any("position lost" in text for text in said), said
    assert not any("position regained" in text for text in said), said
    assert record.landed_disarmed_s is not None and 17.0 < record.landed_disarmed_s < 25.0
    assert abs(run.cols["z_m"][-1]) < 0.05  # on the ground (the run ends once disarmed)


def test_the_take_off_leaves_the_ground_level_while_the_gps_wanders():
    # GIVEN sensor seed 4, whose receiver moves the estimate 0.4 m while the motors spool up
    # and ramp (4 s); the setpoint used to stay where the vehicle armed, and the position loop
    # tilted the ramping thrust towards it: 22 deg on the ground, then 103 deg in the air
    sc = _scenario("demo_outdoor", duration_s=12.0, **{"metrics.fitness_window_s": [0.0, 12.0], "sensors.seed": 4})
    steps = load_script(str(resources.files("sim.scenarios").joinpath("demo_script.toml")))
    run, record = run_ground_inproc(sc, steps)
    c, t = run.cols, run.cols["t_s"]
    tilt = np.degrees(np.arccos(np.cos(c["phi_rad"]) * np.cos(c["theta_rad"])))
    # THEN no horizontal correction on the ground (PX4's take-off leaves it level; measured
    # 4.3 deg on the feet in the wind), a clean climb (16 deg at the lift-off into the 2 m/s
    # wind), and at 3 m the estimate on its setpoint (measured 86 mm at worst)
    assert np.max(tilt[(c["z_m"] < 0.02) & (t > 1.0)]) < 8.0
    assert np.max(tilt) < 25.0
    e = np.hypot(c["x_m_est"] - c["x_m_d"], c["y_m_est"] - c["y_m_d"])
    assert np.nanmax(e[t > 8.0]) < 0.2
    assert not any("cannot carry" in text for _, text in record.texts), record.texts
