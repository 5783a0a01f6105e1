"""Sensor models (sim/sensor_models.py): statistics recovered from long samples, latency, dropouts,
determinism, and bad [sensors] tables refused with the field named."""

import math
from dataclasses import replace

import numpy as np
import pytest

from sim.scenario import ScenarioError, loads_scenario, scenario_text
from sim.sensor_models import (
    GpsConfig,
    ImuConfig,
    Kinematics,
    MagConfig,
    MocapConfig,
    SensorConfig,
    SensorSuite,
)
from sim.simulation import Simulation

STEP_US = 1000
G = 9.8
QUIET_IMU = ImuConfig(gyro_noise_density_radps_rthz=0.0, gyro_random_walk_radps2_rthz=0.0,
                      accel_noise_density_mps2_rthz=0.0, accel_random_walk_mps3_rthz=0.0)


def at_rest(k: int, pos=(0.0, 0.0, 1.0)) -> Kinematics:
    return Kinematics(k * STEP_US, pos, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def run(config: SensorConfig, n: int, kin=at_rest):
    suite = SensorSuite(config, STEP_US, G)
    prev = None
    out = []
    for k in range(n):
        cur = kin(k)
        out.append(suite.sample(cur, prev, thrust_per_mass_mps2=G))
        prev = cur
    return out, suite


def welch_density(x: np.ndarray, fs: float, nseg: int = 1024) -> float:
    """sqrt of the mean two-sided PSD (unit/sqrt(Hz)) of a white sequence: the kalibr/Gazebo
    convention of a noise density N, sigma = N sqrt(fs) (the one-sided PSD is 2 N^2)."""
    segs = x[: len(x) // nseg * nseg].reshape(-1, nseg)
    segs = segs - segs.mean(axis=1, keepdims=True)
    psd = np.abs(np.fft.rfft(segs * np.hanning(nseg), axis=1)) ** 2 / (fs * (np.hanning(nseg) ** 2).sum())
    return math.sqrt(psd[:, 1:-1].mean())


def test_imu_white_noise_density_recovered_by_welch():
    # GIVEN PX4's densities and no bias walk; WHEN 65 s at 1 kHz at rest
    imu = ImuConfig(gyro_random_walk_radps2_rthz=0.0, accel_random_walk_mps3_rthz=0.0)
    meas, _ = run(SensorConfig(truth=False, seed=1, imu=imu, baro=None, position="none"), 65536)
    gyro = np.array([m.imu[0].gyro_frd_radps for m in meas])
    accel = np.array([m.imu[0].accel_frd_mps2 for m in meas])
    # THEN the Welch PSD gives the densities back within 10 %, and the accel reads -g on z (FRD)
    for axis in range(3):
        assert welch_density(gyro[:, axis], 1000.0) == pytest.approx(imu.gyro_noise_density_radps_rthz, rel=0.1)
        assert welch_density(accel[:, axis], 1000.0) == pytest.approx(imu.accel_noise_density_mps2_rthz, rel=0.1)
    assert accel[:, 2].mean() == pytest.approx(-G, abs=1e-3)


def test_gyro_bias_random_walk_variance_grows_linearly():
    # GIVEN only the bias walk (PX4's density); WHEN 100 s at 1 kHz
    imu = ImuConfig(gyro_noise_density_radps_rthz=0.0, accel_noise_density_mps2_rthz=0.0)
    meas, _ = run(SensorConfig(truth=False, seed=2, imu=imu, baro=None, position="none"), 100_000)
    b = np.array([m.imu[0].gyro_frd_radps for m in meas])
    # THEN var(b(t + L) - b(t)) = K^2 L dt, over all three axes, within 10 %
    for lag in (100, 1000):
        d = (b[lag:] - b[:-lag])[::lag]
        assert d.var() == pytest.approx(imu.gyro_random_walk_radps2_rthz ** 2 * lag * 1e-3, rel=0.1)


def test_mocap_latency_recovered_by_cross_correlation():
    # GIVEN a mocap of 1 mm at 100 Hz with 10 ms latency on a wandering trajectory
    def wander(k):
        t = k * 1e-3
        x = sum(math.sin(2 * math.pi * f * t + f) for f in (0.31, 0.77, 1.9, 4.3))
        return Kinematics(k * STEP_US, (x, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    meas, _ = run(SensorConfig(truth=False, seed=3, baro=None), 20_000, wander)
    truth = np.array([wander(k).pos_zup_m[0] for k in range(20_000)])
    # WHEN each fix is placed at the step it ARRIVES (not its stamp) and correlated with truth
    arrivals = [(k, m.position[0].pos_ned_m[0]) for k, m in enumerate(meas) if m.position]
    idx = np.array([k for k, _ in arrivals])
    val = np.array([v for _, v in arrivals])
    lags = list(range(0, 41))
    corr = [np.corrcoef(val[idx >= 40], truth[idx[idx >= 40] - lag])[0, 1] for lag in lags]
    # THEN the best lag is the latency, and each fix's stamp is its taking time
    assert lags[int(np.argmax(corr))] == 10
    assert all(m.position[0].time_usec == m.time_usec - 10_000 for m in meas if m.position)


def test_dropouts_and_outages():
    # GIVEN 20 % dropouts and an outage from 10 s to 12 s; WHEN 30 s of mocap at 100 Hz
    mocap = MocapConfig(dropout_prob=0.2, outages_s=((10.0, 12.0),))
    meas, suite = run(SensorConfig(truth=False, seed=4, baro=None, mocap=mocap), 30_000)
    stamps = [f.time_usec for m in meas for f in m.position]
    taken = 3000 - 1  # samples taken (the last one has not arrived yet)
    outside = taken - 200
    # THEN nothing taken in the outage arrives, and the rest arrives at 80 % (3 sigma)
    assert not [t for t in stamps if 10_000_000 <= t < 12_000_000]
    rate = len(stamps) / outside
    assert rate == pytest.approx(0.8, abs=3 * math.sqrt(0.16 / outside))
    assert suite.dropped == 3000 - len(stamps) - 1


def test_gps_rate_latency_and_velocity():
    # GIVEN PX4's classic GPS (5 Hz, 0.12 s) on a vehicle moving north at 2 m/s, its noise off
    gps = GpsConfig(noise_scale=0.0)

    def north(k):
        return Kinematics(k * STEP_US, (2.0 * k * 1e-3, 0.0, 1.0), (2.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    meas, _ = run(SensorConfig(truth=False, seed=5, baro=None, position="gps", gps=gps), 2000, north)
    fixes = [(m.time_usec, f) for m in meas for f in m.position]
    # THEN fixes every 200 ms, arriving 120 ms late, with the NED truth
    assert [f.time_usec for _, f in fixes] == [k * 200_000 for k in range(len(fixes))]
    assert all(arr - f.time_usec == 120_000 for arr, f in fixes)
    assert fixes[3][1].pos_ned_m == pytest.approx((1.2, 0.0, -1.0))
    assert fixes[3][1].vel_ned_mps == pytest.approx((2.0, 0.0, 0.0))


def _gps_errors(gps: GpsConfig, seconds: float, seed: int = 11):
    """The fixes of ``seconds`` at rest; the suite stepped at the GPS's own period (the IMU
    with it: only the GPS is looked at)."""
    step_us = round(1e6 / gps.sample_rate_hz)
    suite = SensorSuite(SensorConfig(truth=False, seed=seed, baro=None, position="gps", gps=gps), step_us, G)
    fixes = []

    def kin(k):
        return Kinematics(k * step_us, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    for k in range(int(seconds * 1e6 / step_us) + 1):
        fixes += suite.sample(kin(k), kin(k - 1) if k else None, thrust_per_mass_mps2=G).position
    pos = np.array([f.pos_ned_m for f in fixes]) - np.array([0.0, 0.0, -1.0])
    vel = np.array([f.vel_ned_mps for f in fixes])
    return fixes, pos, vel


def _lag_corr(x: np.ndarray, lag: int) -> float:
    return float(np.corrcoef(x[:-lag], x[lag:])[0, 1])


def test_classic_gps_is_a_slow_metre_wander_with_centimetre_noise():
    # GIVEN PX4 SITL's Gazebo-classic GPS plugin (its constants); WHEN 40 min at rest
    fixes, pos, vel = _gps_errors(GpsConfig(), 2400.0)
    # THEN its bias has the plugin's stationary spread (0.98 m xy, 1.97 m z: the random walk
    # of 2 and 4 (m/s)/sqrt(Hz) against a decay of 1/60 per sample) ...
    assert pos[:, 0:2].std() == pytest.approx(0.98, rel=0.15)
    assert pos[:, 2].std() == pytest.approx(1.97, rel=0.15)
    # ... correlated over 60 samples (12 s): e^-1 at that lag, and near 1 from one fix to the next
    assert _lag_corr(pos[:, 0], 60) == pytest.approx(math.exp(-1.0), abs=0.12)
    assert _lag_corr(pos[:, 0], 1) > 0.97
    # ... so what moves from one fix to the next is centimetres (0.18 m of walk per fix x 1/sqrt)
    assert np.diff(pos[:, 0]).std() < 0.25
    # ... its velocity noise the plugin's densities x sqrt(0.2 s), white
    assert vel[:, 0:2].std() == pytest.approx(0.2 * math.sqrt(0.2), rel=0.1)
    assert vel[:, 2].std() == pytest.approx(0.4 * math.sqrt(0.2), rel=0.1)
    assert abs(_lag_corr(vel[:, 0], 1)) < 0.1
    # ... and it reports what the plugin reports: eph = epv = 1 m, 10 satellites, a 3D fix,
    # PX4's HIL_GPS speed accuracy
    f = fixes[0]
    assert (f.pos_std_m, f.satellites, f.fix_type, f.vel_std_mps) == ((1.0, 1.0, 1.0), 10, 3, (0.25,) * 3)


def test_px4_sim_gps_is_the_sihs_gauss_markov_error():
    # GIVEN PX4's sensor_gps_sim (8 Hz, n = 0.76 n + 0.016 w, down x1.5); WHEN 20 min at rest
    fixes, pos, vel = _gps_errors(GpsConfig(model="px4_sim"), 1200.0)
    assert len(fixes) == pytest.approx(1200 * 8, abs=2)
    # THEN the stationary spread of that first-order process, 0.016 / sqrt(1 - 0.76^2) ...
    s = 0.016 / math.sqrt(1.0 - 0.76 ** 2)
    assert pos[:, 0:2].std() == pytest.approx(s, rel=0.1)
    assert pos[:, 2].std() == pytest.approx(1.5 * s, rel=0.1)
    # ... its one-sample correlation 0.76, the velocity's 0.54, and what it reports
    assert _lag_corr(pos[:, 1], 1) == pytest.approx(0.76, abs=0.05)
    assert _lag_corr(vel[:, 0], 1) == pytest.approx(0.54, abs=0.05)
    assert fixes[0].pos_std_m == (0.9, 0.9, 1.78) and fixes[0].vel_std_mps == (0.4,) * 3


def test_gps_noise_scale_scales_the_error_and_what_the_receiver_reports():
    # GIVEN the classic GPS at x0.02 (an RTK-class receiver) and x2
    f1, p1, _ = _gps_errors(GpsConfig(), 600.0, seed=3)
    f2, p2, _ = _gps_errors(GpsConfig(noise_scale=0.02), 600.0, seed=3)
    f3, p3, _ = _gps_errors(GpsConfig(noise_scale=2.0), 600.0, seed=3)
    # THEN the same draws scaled, and eph/epv with them
    np.testing.assert_allclose(p2, 0.02 * p1, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(p3, 2.0 * p1, rtol=1e-9, atol=1e-12)
    assert f2[0].pos_std_m == pytest.approx((0.02, 0.02, 0.02)) and f3[0].pos_std_m == (2.0, 2.0, 2.0)


def test_a_gps_outage_loses_fixes_but_not_the_receivers_error_process():
    # GIVEN the same receiver with and without an outage from 10 s to 20 s
    gps = GpsConfig()
    f_all, p_all, _ = _gps_errors(gps, 40.0, seed=8)
    f_out, p_out, _ = _gps_errors(replace(gps, outages_s=((10.0, 20.0),)), 40.0, seed=8)
    # THEN nothing taken in the outage arrives, and after it the error is what it would have been
    assert not [f for f in f_out if 10_000_000 <= f.time_usec < 20_000_000]
    after = {f.time_usec: i for i, f in enumerate(f_all)}
    for i, f in enumerate(f_out):
        if f.time_usec >= 20_000_000:
            assert p_out[i] == pytest.approx(p_all[after[f.time_usec]])


def test_accelerometer_reads_thrust_from_velocity_difference_in_simulation():
    # GIVEN a quiet IMU on the practical vehicle; WHEN the motors push 20 % over hover
    text = scenario_text("practical") + "\n[sensors]\ntruth = false\nposition = 'none'\n"
    sc = loads_scenario(text)
    sim = Simulation(sc, STEP_US)
    sim.sensors = SensorSuite(SensorConfig(truth=False, imu=QUIET_IMU, baro=None, position="none"),
                              STEP_US, sc.gravity_mps2)
    hover = sim.plant.hover_motor_thrust_n()
    for _ in range(200):
        sim.advance((1.2 * hover,) * 4)
    # THEN the accelerometer reads the specific force 1.2 g up (FRD: -z), once the motor lag settled
    assert sim.measurements().imu[0].accel_frd_mps2[2] == pytest.approx(-1.2 * sc.gravity_mps2, rel=1e-3)


def test_same_seed_same_samples_other_seed_other():
    cfg = SensorConfig(truth=False, seed=7, mocap=MocapConfig(dropout_prob=0.1))
    a, _ = run(cfg, 500)
    b, _ = run(cfg, 500)
    c, _ = run(SensorConfig(truth=False, seed=8, mocap=MocapConfig(dropout_prob=0.1)), 500)
    assert a == b
    assert a != c


def test_magnetometer_reads_the_field_in_the_body_with_its_noise_and_rate():
    # GIVEN a magnetometer at 100 Hz (PX4 SITL's density, no bias walk), the vehicle yawed 0.3
    # rad to the east (NED; zup yaw -0.3) and level; WHEN 300 s at 1 kHz steps
    mag = MagConfig(random_walk_gauss_ps_rthz=0.0)

    def yawed(k):
        return Kinematics(k * STEP_US, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, -0.3), (0.0, 0.0, 0.0))

    meas, _ = run(SensorConfig(truth=False, seed=4, baro=None, position="none", mag=mag), 300_000, yawed)
    samples = [m.mag[0] for m in meas if m.mag]
    # THEN one sample every 10 steps, the field rotated into FRD: (h cos psi, -h sin psi, down)
    assert len(samples) == 30_000 and samples[1].time_usec - samples[0].time_usec == 10_000
    f = np.array([s.field_frd_gauss for s in samples])
    h, down = mag.field_ned_gauss[0], mag.field_ned_gauss[2]
    assert f.mean(axis=0) == pytest.approx([h * math.cos(0.3), -h * math.sin(0.3), down], abs=1e-4)
    # ... with the white noise of its density: sigma = N sqrt(100 Hz), by Welch at 100 Hz
    for axis in range(3):
        assert welch_density(f[:, axis], 100.0) == pytest.approx(mag.noise_density_gauss_rthz, rel=0.1)
    # ... and no magnetometer unless the scenario asks for one
    assert SensorConfig().mag is None
    sc = loads_scenario(scenario_text("realistic") + "\n[sensors.mag]\nrate_hz = 50.0\n")
    assert sc.sensors.mag == MagConfig(rate_hz=50.0)


def test_truth_is_the_default():
    sc = loads_scenario(scenario_text("practical"))
    assert sc.sensors.truth
    assert Simulation(sc, STEP_US).sensors is None


@pytest.mark.parametrize(("table", "field"), [
    ("[sensors]\ntruth = false\nbogus = 1\n", "sensors.bogus"),
    ("[sensors.imu]\ngyro_noise_density_radps_rthz = -1.0\n", "sensors.imu.gyro_noise_density_radps_rthz"),
    ("[sensors.imu]\nwhatever = 1.0\n", "sensors.imu.whatever"),
    ("[sensors.mocap]\nrate_hz = 0.0\n", "sensors.mocap.rate_hz"),
    ("[sensors.mocap]\nrate_hz = 7.0\n", "sensors.mocap.rate_hz"),
    ("[sensors.mocap]\ndropout_prob = 1.5\n", "sensors.mocap.dropout_prob"),
    ("[sensors.mocap]\noutages_s = [[3.0, 1.0]]\n", "sensors.mocap.outages_s[0]"),
    ("[sensors.gps]\nvel_std_mps = -0.1\n", "sensors.gps.vel_std_mps"),
    ("[sensors.baro]\nnoise_std_pa = -1.0\n", "sensors.baro.noise_std_pa"),
    ("[sensors]\nposition = 'lidar'\n", "sensors.position"),
    ("[sensors]\nseed = -1\n", "sensors.seed"),
    ("[sensors.mag]\nnoise_density_gauss_rthz = -1.0\n", "sensors.mag.noise_density_gauss_rthz"),
    ("[sensors.mag]\nfield_ned_gauss = [0.0, 0.0, 0.5]\n", "sensors.mag.field_ned_gauss"),
    ("[sensors.mag]\ngain = 2.0\n", "sensors.mag.gain"),
])
def test_bad_sensor_tables_refused_with_the_field_named(table, field):
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
        loads_scenario(scenario_text("practical") + "\n" + table)


def test_sample_period_not_a_whole_number_of_control_periods_refused():
    # 250 Hz is 4000 us: a whole number of 1 ms steps, not of 3 ms ones
    cfg = SensorConfig(truth=False, baro=None, mocap=MocapConfig(rate_hz=250.0))
    SensorSuite(cfg, 1000, G)
    with pytest.raises(ValueError, match="sensors.mocap.rate_hz"):
        SensorSuite(cfg, 3000, G)
