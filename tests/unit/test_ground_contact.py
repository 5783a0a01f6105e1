"""The ground under the vehicle (sim/plant.py GroundContact, sim/plant_kernel.py contact_add):
the compliant ground (four feet on spring-dampers with friction) against the rigid one, through
the plant, the sim's sensor path and the estimator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contract.frames import rotation_from_euler
from fcu.script import Step
from gcs_tools.analysis.demo import resolve_scenario
from gcs_tools.inproc_runner import run_ground_inproc
from sim.actuators import ActuatorSpec, make_actuators
from sim.disturbance import Disturbance
from sim.plant import GroundContact, QuadPlant
from sim.scenario import ScenarioError, loads_scenario, scenario_variant
from sim.simulation import Simulation

MASS, G, INERTIA = 2.33, 9.8, (0.16, 0.16, 0.32)
HOVER_N = MASS * G / 4
IDLE_N = 0.5  # CommanderConfig.idle_thrust_n, per motor


def _scenario(ground, **changes):
    """demo_realistic's airframe and sensors (PX4's 16 g accelerometer), still air, no drag,
    on the ground ``ground`` (the [sim] ground_contact value)."""
    text = scenario_variant(resolve_scenario("demo_realistic"), wind=None, drag=None,
                            **{"sim.ground_contact": ground, **changes})
    return loads_scenario(text, "ground-test")


def _touchdown(ground):
    """From 0.3 m, down at 0.6 m/s on open-loop thrust (0.9 x hover until 0.58 m/s, then
    hover), half the hover thrust once on the ground; every IMU sample's specific force (FRD,
    m/s^2), the vertical speed (zup, m/s) just before the first contact and the sim."""
    sim = Simulation(_scenario(ground, **{"sim.initial_pos_zup_m": [0.0, 0.0, 0.3]}), 1000)
    accel, vz_touch, phase, vz = [], None, 0, 0.0
    while sim.time_usec < 1_500_000:
        if phase == 0 and sim.plant.x[5] <= -0.58:
            phase = 1
        if phase == 1 and sim.plant.on_ground:
            phase, vz_touch = 2, vz  # the speed of the period before the contact
        vz = sim.plant.x[5]
        thrust = (0.9, 1.0, 0.5)[phase] * HOVER_N
        sim.advance((thrust,) * 4)
        accel.append(sim.measurements().imu[0].accel_frd_mps2)
    return np.array(accel), vz_touch, sim


def test_rigid_ground_clips_the_accelerometer_at_a_touchdown():
    # GIVEN the rigid ground (the positive control) and PX4's 16 g accelerometer
    # WHEN the vehicle touches down at 0.6 m/s
    accel, vz_touch, sim = _touchdown("rigid")
    # THEN it stops within one period: the specific force reaches the range and clips
    rng = sim.scenario.sensors.imu.accel_range_mps2
    assert vz_touch == pytest.approx(-0.6, abs=0.03)
    assert np.abs(accel).max() == rng


def test_compliant_ground_touchdown_stays_well_inside_the_accelerometer_range():
    # GIVEN the compliant ground (the default meaning of ground_contact = true)
    # WHEN the vehicle touches down at 0.6 m/s, level
    accel, vz_touch, sim = _touchdown(True)
    # THEN the feet spread the stop over tens of ms: the peak is under 5 g (measured 4.5 g),
    # nothing clips, and it does not bounce: on the ground from the first contact on
    rng = sim.scenario.sensors.imu.accel_range_mps2
    assert vz_touch == pytest.approx(-0.6, abs=0.03)
    peak = np.linalg.norm(accel, axis=1).max()
    assert 2.0 * G < peak < 5.0 * G
    assert np.abs(accel).max() < rng
    assert sim.plant.on_ground
    # resting on its feet with half the hover thrust: deflected by the other half of the weight
    rest = sim.scenario.ground.rest_z_m(MASS, G) + 2 * HOVER_N / (4 * sim.scenario.ground.stiffness_n_per_m)
    assert sim.plant.x[2] == pytest.approx(rest, abs=1e-5)


def _resting(sc, seconds):
    """The vehicle of ``sc`` on the ground with idle thrust for ``seconds``: the truth every period."""
    sim = Simulation(sc, 1000)
    rows = []
    while sim.time_usec < seconds * 1e6:
        sim.advance((IDLE_N,) * 4)
        rows.append(list(sim.plant.x) + [float(sim.plant.on_ground)])
    return np.array(rows), sim


def test_at_rest_on_the_ground_the_vehicle_stays_put():
    # GIVEN the compliant ground, still air, the motors at idle
    rows, sim = _resting(_scenario(True), 10.0)
    # THEN over 10 s it does not move: no drift, no creep, level, on the ground throughout
    assert rows[:, 12].all()
    assert np.abs(rows[:, 0:2]).max() < 1e-9
    assert np.abs(rows[:, 6:9]).max() < 1e-9
    assert np.abs(rows[-1, 3:6]).max() < 1e-9


def test_in_wind_the_feet_stick_instead_of_creeping():
    # GIVEN the compliant ground and demo_realistic's 2 m/s wind in light turbulence, with drag
    text = scenario_variant(resolve_scenario("demo_realistic"), **{"sensors.truth": True})
    rows, _ = _resting(loads_scenario(text, "wind"), 20.0)
    # THEN the feet's friction springs hold the rotors' and the body's drag (about 0.6 N): they
    # flex by a fraction of a millimetre with the gusts (measured 0.23 mm at most), and the
    # vehicle does not creep downwind over 20 s (a regularised Coulomb law would slide it
    # along at F v_eps / (mu N): 10 mm in 20 s at v_eps = 1e-2 m/s)
    horiz = np.hypot(rows[:, 0], rows[:, 1])
    assert rows[:, 12].all()
    assert horiz.max() < 3e-4
    assert horiz[-5000:].max() < 3e-4
    assert np.degrees(np.abs(rows[:, 6:9])).max() < 0.1


def test_a_tipped_touchdown_settles_level():
    # GIVEN the vehicle rolled 10 deg and pitched -6 deg, its lowest foot 2 cm above the
    # compliant ground, falling on idle thrust (a landing gone wrong)
    act = make_actuators(ActuatorSpec("quad_x", 0.25, 0.016, 14.2695, 0.02))
    ground = GroundContact.sized_for(MASS, G, 0.25)
    euler = (math.radians(10.0), math.radians(-6.0), 0.0)
    rot = np.array(rotation_from_euler(euler))
    lowest = min((rot @ np.array(foot))[2] for foot in ground.feet_flu_m())
    x0 = [0.0] * 12
    x0[2] = ground.height_m - ground.leg_height_m - lowest + 0.02
    x0[6:9] = euler
    plant = QuadPlant(MASS, INERTIA, G, act, Disturbance(), ground, x0)
    assert not plant.on_ground
    act.initialise((IDLE_N,) * 4)
    track = []
    for k in range(2000):
        plant.step((IDLE_N,) * 4, k * 1e-3, 1e-3, 2)
        track.append(list(plant.x) + [plant.on_ground])
    track = np.array(track, dtype=float)
    # THEN two feet touch first and it rocks onto all four: level within a second, at rest on
    # its feet from then on, where it came down (no sliding after it settled)
    x = plant.x
    assert plant.on_ground and track[1000:, 12].all()
    assert np.degrees(np.abs(track[1000:, 6:8])).max() < 0.01
    assert max(abs(v) for v in x[3:6] + x[9:12]) < 1e-6
    rest = ground.rest_z_m(MASS, G) + 4 * IDLE_N / (4 * ground.stiffness_n_per_m)
    assert x[2] == pytest.approx(rest, abs=1e-6)
    assert np.abs(track[1000:, 0:2] - track[-1, 0:2]).max() < 2e-5
    # the CG swings over the feet as it rocks level, 0.1 m above them (measured 24 mm)
    assert math.hypot(x[0], x[1]) < 0.03


def test_rigid_is_still_selectable_and_the_default_is_compliant():
    # GIVEN the shipped ground scenarios and the two spellings of the models
    assert _scenario(True).ground.model == "compliant"
    assert _scenario("compliant").ground == _scenario(True).ground
    assert _scenario("rigid").ground == GroundContact(0.0, "rigid")
    assert _scenario(False).ground is None
    # THEN the compliant defaults are sized on the vehicle: 3 mm under its weight, damping
    # ratio 0.5 on its four feet, the feet under the arm tips
    g = _scenario(True).ground
    assert 4 * g.stiffness_n_per_m * 0.003 == pytest.approx(MASS * G)
    assert g.damping_ns_per_m / math.sqrt(g.stiffness_n_per_m * MASS) == pytest.approx(0.5)
    assert g.leg_radius_m == 0.25 and g.friction == 0.5
    # AND a start on it is a start at rest on its feet
    sim = Simulation(_scenario(True), 1000)
    assert sim.plant.on_ground and sim.plant.x[2] == pytest.approx(-0.003)


@pytest.mark.parametrize("changes,field", [
    ({"sim.ground_stiffness_n_per_m": -1.0}, "sim.ground_stiffness_n_per_m"),
    ({"sim.ground_stiffness_n_per_m": 0.0}, "sim.ground_stiffness_n_per_m"),
    ({"sim.ground_damping_ns_per_m": -0.1}, "sim.ground_damping_ns_per_m"),
    ({"sim.ground_friction": -0.5}, "sim.ground_friction"),
    ({"sim.ground_friction": "high"}, "sim.ground_friction"),
    ({"sim.ground_leg_radius_m": 0.0}, "sim.ground_leg_radius_m"),
    ({"sim.ground_leg_height_m": -0.1}, "sim.ground_leg_height_m"),
    ({"sim.ground_contact": "soft"}, "sim.ground_contact"),
    ({"sim.ground_contact": "rigid", "sim.ground_friction": 0.3}, "sim.ground_friction"),
    ({"sim.ground_contact": False, "sim.ground_stiffness_n_per_m": 1e4}, "sim.ground_stiffness_n_per_m"),
    # a ground too stiff for RK4 at the scenario's step: the error says what step it needs
    ({"sim.ground_stiffness_n_per_m": 1e7}, "sim.ground_stiffness_n_per_m.*physics_dt_s <="),
])
def test_bad_ground_fields_are_refused_naming_the_field(changes, field):
    with pytest.raises(ScenarioError, match=field):
        _scenario(changes.pop("sim.ground_contact", True), **changes)


@pytest.mark.parametrize("ground,clipped", [("rigid", True), (True, False)])
def test_estimator_sees_no_clipped_sample_through_a_compliant_landing(ground, clipped):
    # GIVEN demo_realistic on sensors (PX4's 16 g accelerometer, wind, turbulence, drag)
    text = scenario_variant(resolve_scenario("demo_realistic"), **{"sim.ground_contact": ground})
    sc = loads_scenario(text, "landing")
    # WHEN it takes off to 1 m (after the spool-up and the take-off ramp: the climb starts at
    # 4.5 s) and lands at the landing speed, flown from the ground link
    steps = [Step(0.5, "arm"), Step(0.5, "takeoff", alt_m=1.0), Step(8.0, "land")]
    run, record = run_ground_inproc(sc, steps)
    # THEN it lands and disarms; the rigid ground clips the accelerometer at the touchdown (the
    # positive control), the compliant one never does
    assert record.landed_disarmed_s is not None
    status = run.extra["estimator_status"]
    assert (status.accel_clipped_samples > 0) is clipped
