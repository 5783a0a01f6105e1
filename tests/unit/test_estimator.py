"""The error-state EKF (fcu/estimator) on synthetic sensors from a known trajectory.

The trajectory is analytic (position and ZYX Euler angles as sums of sines, NED/FRD), so the
specific force and the body rates the IMU would read are exact; the test adds PX4 SITL's IMU
noise densities, a turn-on bias and its random walk, and mocap-class fixes (100 Hz, 1 mm,
10 ms latency).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pytest

from contract.frames import euler_zup_to_ned, pos_zup_to_ned, quat_from_euler, vel_zup_to_ned
from contract.sensors import (
    EARTH_FIELD_NED_GAUSS,
    ImuSample,
    MagSample,
    Measurements,
    PositionFix,
    PositionSource,
)
from fcu.estimator import Estimator, EstimatorConfig, EstimatorConfigError

G_MPS2 = 9.8
IMU_HZ = 1000
MOCAP_EVERY = 10  # 100 Hz
GYRO_BIAS_FRD_RADPS = np.array([0.006, -0.004, 0.003])
ACCEL_BIAS_FRD_MPS2 = np.array([0.08, -0.06, 0.05])

# position NED: amplitude, rad/s, phase per axis (a sum of one sine per axis, plus offset)
_POS = ((0.8, 0.7, 0.0), (0.6, 0.5, 1.0), (0.3, 0.6, 0.4))
_POS0 = np.array([0.0, 0.0, -1.5])
# ZYX Euler (roll, pitch, yaw) FRD in NED
_ATT = ((0.30, 1.3, 0.0), (0.25, 0.9, 0.5), (0.8, 0.4, 0.2))


def _sines(spec, t):
    a = np.array([s[0] for s in spec])[:, None]
    w = np.array([s[1] for s in spec])[:, None]
    ph = np.array([s[2] for s in spec])[:, None]
    arg = w * t[None, :] + ph
    return a * np.sin(arg), a * w * np.cos(arg), -a * w * w * np.sin(arg)


def _rot_zyx(ph, th, ps):
    """R = Rz Ry Rx per sample: shape (n, 3, 3)."""
    c, s = np.cos, np.sin
    R = np.empty((ph.size, 3, 3))
    R[:, 0, 0] = c(th) * c(ps)
    R[:, 0, 1] = s(ph) * s(th) * c(ps) - c(ph) * s(ps)
    R[:, 0, 2] = c(ph) * s(th) * c(ps) + s(ph) * s(ps)
    R[:, 1, 0] = c(th) * s(ps)
    R[:, 1, 1] = s(ph) * s(th) * s(ps) + c(ph) * c(ps)
    R[:, 1, 2] = c(ph) * s(th) * s(ps) - s(ph) * c(ps)
    R[:, 2, 0] = -s(th)
    R[:, 2, 1] = s(ph) * c(th)
    R[:, 2, 2] = c(ph) * c(th)
    return R


@dataclass(frozen=True)
class Truth:
    t_s: np.ndarray
    pos_ned_m: np.ndarray      # (n, 3)
    vel_ned_mps: np.ndarray
    euler_ned_rad: np.ndarray
    accel_frd_mps2: np.ndarray  # exact specific force
    gyro_frd_radps: np.ndarray  # exact body rates


def truth(duration_s: float) -> Truth:
    t = np.arange(1, int(duration_s * IMU_HZ) + 1) / IMU_HZ
    p, v, a = _sines(_POS, t)
    e, ed, _ = _sines(_ATT, t)
    ph, th, _ = e
    phd, thd, psd = ed
    R = _rot_zyx(*e)
    acc_ned = a.T
    f_ned = acc_ned - np.array([0.0, 0.0, G_MPS2])
    f_frd = np.einsum("nji,nj->ni", R, f_ned)  # R^T (a - g)
    w = np.stack([phd - psd * np.sin(th),
                  thd * np.cos(ph) + psd * np.sin(ph) * np.cos(th),
                  -thd * np.sin(ph) + psd * np.cos(ph) * np.cos(th)], axis=1)
    return Truth(t, p.T + _POS0, v.T, e.T, f_frd, w)


def run(seed: int, duration_s: float = 12.0, latency_s: float = 0.010, compensate: bool = True,
        dropout_s: tuple[float, float] | None = None, with_attitude: bool = True,
        config: EstimatorConfig | None = None, source: PositionSource = PositionSource.MOCAP,
        mag_std_gauss: float | None = None):
    """Fly the estimator through the trajectory; returns truth, estimates (NED) and statuses."""
    cfg = config if config is not None else EstimatorConfig(gravity_mps2=G_MPS2)
    cfg = replace(cfg, compensate_latency=compensate)
    rng = np.random.default_rng(seed)
    tr = truth(duration_s)
    n = tr.t_s.size
    dt = 1.0 / IMU_HZ
    # IMU: white noise at the densities, turn-on bias plus its random walk
    gyro_bias = GYRO_BIAS_FRD_RADPS + np.cumsum(
        rng.normal(0.0, cfg.gyro_bias_random_walk_radps2_rthz * math.sqrt(dt), (n, 3)), axis=0)
    accel_bias = ACCEL_BIAS_FRD_MPS2 + np.cumsum(
        rng.normal(0.0, cfg.accel_bias_random_walk_mps3_rthz * math.sqrt(dt), (n, 3)), axis=0)
    gyro = tr.gyro_frd_radps + gyro_bias + rng.normal(
        0.0, cfg.gyro_noise_density_radps_rthz * math.sqrt(IMU_HZ), (n, 3))
    accel = tr.accel_frd_mps2 + accel_bias + rng.normal(
        0.0, cfg.accel_noise_density_mps2_rthz * math.sqrt(IMU_HZ), (n, 3))
    pos_std_m, att_std_rad = 0.001, 0.002
    pos_noise = rng.normal(0.0, pos_std_m, (n, 3))
    att_noise = rng.normal(0.0, att_std_rad, (n, 3))
    lat_steps = int(round(latency_s * IMU_HZ))
    t_us = np.round(tr.t_s * 1e6).astype(int)

    def fix_at(k: int) -> PositionFix:
        q = None
        if with_attitude:
            qt = quat_from_euler(tuple(tr.euler_ned_rad[k]))
            dq = att_noise[k]
            q = _qmul(qt, (1.0, 0.5 * dq[0], 0.5 * dq[1], 0.5 * dq[2]))
        return PositionFix(int(t_us[k]), tuple(tr.pos_ned_m[k] + pos_noise[k]), (pos_std_m,) * 3,
                           q_wxyz_ned_frd=q, att_std_rad=att_std_rad if with_attitude else None,
                           source=source, satellites=10 if source is PositionSource.GPS else 0)

    mags = None
    if mag_std_gauss is not None:  # a magnetometer at the mocap's rate: the field in FRD + noise
        R = _rot_zyx(*tr.euler_ned_rad.T)
        mags = np.einsum("nji,j->ni", R, np.array(EARTH_FIELD_NED_GAUSS)) + rng.normal(0.0, mag_std_gauss, (n, 3))
    est = Estimator(cfg)
    out = np.full((n, 9), np.nan)
    gb = np.full((n, 3), np.nan)
    statuses = {}
    for k in range(n):
        fixes = ()
        j = k - lat_steps  # the fix taken at j arrives now
        if j >= 0 and j % MOCAP_EVERY == 0 and not (
                dropout_s is not None and dropout_s[0] <= tr.t_s[j] < dropout_s[1]):
            fixes = (fix_at(j),)
        imu = ImuSample(int(t_us[k]), tuple(accel[k]), tuple(gyro[k]))
        mag = (MagSample(int(t_us[k]), tuple(mags[k])),) if mags is not None and k % MOCAP_EVERY == 0 else ()
        st = est.update(Measurements(int(t_us[k]), (imu,), (), fixes, mag))
        if st is not None:
            o = est.origin_ned_m or (0.0, 0.0, 0.0)  # a GPS's local origin (its first fix)
            out[k, 0:3] = np.add(pos_zup_to_ned(st.pos_zup_m), o)
            out[k, 3:6] = vel_zup_to_ned(st.vel_zup_mps)
            out[k, 6:9] = euler_zup_to_ned(st.euler_zup_rad)
            gb[k] = est.status().gyro_bias_frd_radps if k % 100 == 0 else gb[k - 1]
        if k % 100 == 0:
            statuses[k] = est.status()
    return tr, out, gb, gyro_bias, statuses


def _qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def att_error_rad(tr: Truth, out: np.ndarray) -> np.ndarray:
    """Angle of the rotation between the true and the estimated attitude, per sample."""
    Rt = _rot_zyx(*tr.euler_ned_rad.T)
    Re = _rot_zyx(*out[:, 6:9].T)
    c = (np.einsum("nij,nij->n", Rt, Re) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(x * x, axis=1))))


def errors(tr, out, sl):
    return (rms(out[sl, 0:3] - tr.pos_ned_m[sl]), rms(out[sl, 3:6] - tr.vel_ned_mps[sl]),
            float(np.sqrt(np.mean(att_error_rad(tr, out)[sl] ** 2))))


@pytest.fixture(scope="module")
def nominal():
    return run(seed=1)


def test_converges_on_a_rotating_trajectory(nominal):
    # GIVEN mocap (100 Hz, 1 mm, 10 ms late) and a PX4-SITL-class IMU with bias
    tr, out, gb, gyro_bias, statuses = nominal
    # WHEN the estimator has run 12 s; THEN after 4 s its errors are those of the sensors
    sl = slice(4 * IMU_HZ, None)
    pos_rms, vel_rms, att_rms = errors(tr, out, sl)
    assert pos_rms < 2e-3
    assert vel_rms < 0.02
    assert math.degrees(att_rms) < 0.5
    assert statuses[max(statuses)].healthy


def test_gyro_bias_converges_to_the_injected_bias(nominal):
    tr, out, gb, gyro_bias, _ = nominal
    err_start = np.abs(gyro_bias[0])  # the estimate starts at zero
    err_end = np.abs(gb[-1] - gyro_bias[-1])
    assert np.all(err_end < 0.25 * err_start)
    assert np.max(err_end) < 1.5e-3


def test_latency_compensation_beats_fusing_late_fixes_as_current():
    sl = slice(4 * IMU_HZ, None)
    comp = errors(*run(seed=2, compensate=True)[:2], sl)
    late = errors(*run(seed=2, compensate=False)[:2], sl)
    assert comp[0] < 0.5 * late[0]   # position
    assert comp[2] < late[2]         # attitude


def test_the_horizon_follows_the_source_so_gps_latency_is_compensated_by_default():
    # GIVEN fixes 110 ms late from a GPS of millimetres (EKF2's 0.5 m floor of the GPS
    # position noise lowered to them, as for an RTK receiver), the default delays
    sl = slice(4 * IMU_HZ, None)
    mm = EstimatorConfig(gravity_mps2=G_MPS2, gps_pos_noise_m=0.001)
    tr, out, _, _, st = run(seed=6, latency_s=0.11, source=PositionSource.GPS, config=mm)
    # THEN the filter lives gps_delay_s (EKF2_GPS_DELAY, 0.11 s) behind: no fix is late,
    # errors stay the sensors'
    last = st[max(st)]
    assert last.fixes_late == 0 and last.fixes_fused > 1000
    assert (last.time_usec - last.delayed_time_usec) == 110_000
    pos_rms = errors(tr, out, sl)[0]
    assert pos_rms < 3e-3
    # ... while mocap's 20 ms horizon would fuse every GPS fix late, at the horizon, and worse
    tr, out2, _, _, st2 = run(seed=6, latency_s=0.11, source=PositionSource.GPS,
                              config=replace(mm, fusion_delay_s=0.02))
    assert st2[max(st2)].fixes_late > 1000
    assert errors(tr, out2, sl)[0] > 3 * pos_rms
    # ... and mocap keeps its own 20 ms
    *_, st3 = run(seed=6)
    assert st3[max(st3)].time_usec - st3[max(st3)].delayed_time_usec == 20_000


def yaw_error_rad(tr, out, sl) -> np.ndarray:
    return np.abs((out[sl, 8] - tr.euler_ned_rad[sl, 2] + np.pi) % (2 * np.pi) - np.pi)


def test_the_magnetometer_gives_the_heading_a_position_only_mocap_cannot():
    # GIVEN a mocap without attitude (markers giving position only): yaw starts at 0, the
    # truth's at 9 deg, and only the accelerations tell it apart
    sl = slice(4 * IMU_HZ, None)
    tr, out, gb, gyro_bias, st = run(seed=7, with_attitude=False)
    no_mag = yaw_error_rad(tr, out, sl)
    # WHEN a magnetometer (100 Hz, 4 mgauss, PX4 SITL's class) is fused for the heading
    tr, out2, gb2, gyro_bias2, st2 = run(seed=7, with_attitude=False, mag_std_gauss=0.004)
    with_mag = yaw_error_rad(tr, out2, sl)
    # THEN the heading is held to a fraction of a degree, and the gyro's z bias converges
    assert st2[max(st2)].mag_fused > 1000
    assert math.degrees(with_mag.max()) < 1.0 and math.degrees(np.sqrt(np.mean(with_mag ** 2))) < 0.3
    assert np.sqrt(np.mean(with_mag ** 2)) < 0.5 * np.sqrt(np.mean(no_mag ** 2))
    assert abs(gb2[-1][2] - gyro_bias2[-1][2]) < 1e-3
    # ... its first estimate already has the heading (initialised from the field, not 0)
    first = np.argmax(np.isfinite(out2[:, 8]))
    assert math.degrees(yaw_error_rad(tr, out2, slice(first, first + 1))[0]) < 2.0
    # ... and a mocap with attitude does not fuse it (its attitude is better)
    *_, st3 = run(seed=7, mag_std_gauss=0.004)
    assert st3[max(st3)].mag_fused == 0


def test_dropout_stays_bounded_and_recovers():
    # GIVEN no fix for 0.5 s from t = 6 s
    tr, out, _, _, statuses = run(seed=3, dropout_s=(6.0, 6.5))
    pos_err = np.linalg.norm(out[:, 0:3] - tr.pos_ned_m, axis=1)
    during = slice(6 * IMU_HZ, int(6.6 * IMU_HZ))
    after = slice(int(7.5 * IMU_HZ), None)
    # THEN IMU-only prediction drifts by centimetres at most, the covariance grows, the
    # filter reports the gap, and the error returns to the sensor level
    assert np.max(pos_err[during]) < 0.05
    k_gap = int(6.5 * IMU_HZ) // 100 * 100
    k_before = int(5.9 * IMU_HZ) // 100 * 100
    assert max(statuses[k_gap].pos_var_ned_m2) > 10 * max(statuses[k_before].pos_var_ned_m2)
    assert not statuses[k_gap].healthy
    assert statuses[k_gap].time_since_fix_s > 0.4
    assert rms(out[after, 0:3] - tr.pos_ned_m[after]) < 2e-3
    assert statuses[max(statuses)].healthy


def _gap_then_jump(est):
    """Hover at 1 kHz with 100 Hz fixes at 1 m up, none from 1 s to 3 s, then fixes 3 m
    north: yields (k, the estimator's output) each period."""
    q = (1.0, 0.0, 0.0, 0.0)
    hover = (0.0, 0.0, -G_MPS2)
    for k in range(1, 4001):
        t_us = k * 1000
        fixes = ()
        if k % 10 == 0 and (k < 1000 or k >= 3000):
            pos = (0.0, 0.0, -1.0) if k < 1000 else (3.0, 0.0, -1.0)
            fixes = (PositionFix(t_us, pos, (0.001,) * 3, q_wxyz_ned_frd=q, att_std_rad=0.002),)
        yield k, est.update(Measurements(t_us, (ImuSample(t_us, hover, (0.0, 0.0, 0.0)),), (), fixes))


def test_position_resets_on_a_huge_innovation_after_a_long_gap():
    # GIVEN an initialised filter, then a 2 s gap after which the fixes jump by 3 m
    est = Estimator(EstimatorConfig(gravity_mps2=G_MPS2))
    *_, (_, st) = _gap_then_jump(est)  # the last period's output
    # THEN the position follows the fixes after one reset
    assert est.status().position_resets == 1
    assert abs(pos_zup_to_ned(st.pos_zup_m)[0] - 3.0) < 0.01


@pytest.mark.parametrize("output_tau_s", [0.0, 0.5])
def test_a_reset_steps_the_output_at_once_and_says_by_how_much(output_tau_s):
    # GIVEN the 3 m jump after a 2 s gap above, with and without the output's smoothing
    est = Estimator(EstimatorConfig(gravity_mps2=G_MPS2, output_tau_s=output_tau_s))
    seen, before = [], None
    for k, st in _gap_then_jump(est):
        n, delta = est.reset_delta
        if n and not seen:
            seen.append((k, delta, pos_zup_to_ned(st.pos_zup_m), before))
        before = pos_zup_to_ned(st.pos_zup_m) if st is not None else None
    # THEN the reset is not smoothed: the output is at the fix in the period it happens (a
    # smoothed reset would fly the vehicle across it) and the step it reports is the one the
    # output took, for the setpoints to follow (EKF2's reset counter and delta)
    assert est.reset_delta[0] == 1 and len(seen) == 1
    k, delta, after, prior = seen[0]
    assert 3000 <= k < 3200
    assert abs(after[0] - 3.0) < 0.01
    np.testing.assert_allclose(np.subtract(after, prior), delta, atol=2e-3)
    assert abs(delta[0] - 3.0) < 0.05


def test_initialises_by_levelling_without_fix_attitude():
    # GIVEN position-only fixes (no attitude) on the same trajectory
    tr, out, _, _, statuses = run(seed=4, duration_s=20.0, with_attitude=False)
    # THEN it initialises and flies on: tilt is observable from the fixes through the
    # accelerations at once, yaw (no magnetometer) only slowly, while the vehicle accelerates
    assert statuses[max(statuses)].initialised
    sl = slice(12 * IMU_HZ, None)
    pos_rms, _, _ = errors(tr, out, sl)
    assert pos_rms < 2e-3
    d = (out[sl, 6:9] - tr.euler_ned_rad[sl] + math.pi) % (2.0 * math.pi) - math.pi
    roll_rms, pitch_rms, yaw_rms = np.degrees(np.sqrt(np.mean(d * d, axis=0)))
    assert max(roll_rms, pitch_rms) < 0.3
    assert yaw_rms < 3.0


def test_same_seed_same_estimates_different_seed_different():
    a = run(seed=5, duration_s=2.0)[1]
    b = run(seed=5, duration_s=2.0)[1]
    c = run(seed=6, duration_s=2.0)[1]
    assert np.array_equal(a, b, equal_nan=True)
    assert not np.array_equal(a, c, equal_nan=True)


def test_none_until_initialised_and_after_reset():
    est = Estimator(EstimatorConfig(gravity_mps2=G_MPS2))
    imu = ImuSample(1000, (0.0, 0.0, -G_MPS2), (0.0, 0.0, 0.0))
    assert est.update(Measurements(1000, (imu,))) is None
    fix = PositionFix(1000, (1.0, 2.0, -3.0), (0.001,) * 3, q_wxyz_ned_frd=(1.0, 0.0, 0.0, 0.0))
    imu2 = ImuSample(2000, (0.0, 0.0, -G_MPS2), (0.0, 0.0, 0.0))
    st = est.update(Measurements(2000, (imu2,), (), (fix,)))
    assert st is not None
    assert np.allclose(st.pos_zup_m, (1.0, -2.0, 3.0), atol=1e-6)
    est.reset()
    assert not est.status().initialised
    assert est.update(Measurements(3000, (ImuSample(3000, imu.accel_frd_mps2, imu.gyro_frd_radps),))) is None


@pytest.mark.parametrize("field, value", [("gyro_cutoff_hz", -1.0), ("fusion_delay_s", 2.0),
                                          ("accel_noise_density_mps2_rthz", 0.0),
                                          ("innovation_gate_sigma", float("nan"))])
def test_bad_config_is_refused_with_the_field_named(field, value):
    with pytest.raises(EstimatorConfigError, match=field):
        EstimatorConfig(**{field: value})


ACCEL_RANGE_16G_MPS2 = 16.0 * 9.80665  # the sim's and PX4's IMU range (sim/sensor_models.py)


def touchdown(config: EstimatorConfig, seed: int = 7, z0_ned_m: float = -1.2, v_down_mps: float = 0.6,
              t_touch_s: float = 2.0, duration_s: float = 3.5):
    """A level vehicle descending at v_down onto a rigid ground (NED z = 0) that stops it
    within one 1 ms IMU period, as the sim's ground contact does: the accelerometer reads the
    velocity difference, (0 - 0.6)/1 ms - g = -609.8 m/s^2 on z, clipped at 16 g as the sim's
    IMU does. Mocap at 100 Hz, 1 mm, 10 ms late, with attitude. Returns t, truth z and vz, the
    estimates' z and vz (NED), and the status at the end and at touchdown + 0.9 s."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * IMU_HZ)
    k_touch = int(round(t_touch_s * IMU_HZ))
    t = np.arange(1, n + 1) / IMU_HZ
    vz = np.where(np.arange(1, n + 1) < k_touch, v_down_mps, 0.0)
    z = np.minimum(z0_ned_m + v_down_mps * t, 0.0)
    z[k_touch - 1:] = 0.0
    vz_prev = np.concatenate(([v_down_mps], vz[:-1]))
    fz = (vz - vz_prev) * IMU_HZ - G_MPS2  # specific force, NED = FRD (level)
    accel = np.zeros((n, 3))
    accel[:, 2] = fz
    accel += rng.normal(0.0, config.accel_noise_density_mps2_rthz * math.sqrt(IMU_HZ), (n, 3))
    accel = np.clip(accel, -ACCEL_RANGE_16G_MPS2, ACCEL_RANGE_16G_MPS2)
    gyro = rng.normal(0.0, config.gyro_noise_density_radps_rthz * math.sqrt(IMU_HZ), (n, 3))
    pos_noise = rng.normal(0.0, 0.001, (n, 3))
    t_us = np.round(t * 1e6).astype(int)
    est = Estimator(config)
    out = np.full((n, 2), np.nan)
    st_mid = None
    for k in range(n):
        fixes = ()
        j = k - 10
        if j >= 0 and j % MOCAP_EVERY == 0:
            fixes = (PositionFix(int(t_us[j]), (pos_noise[j, 0], pos_noise[j, 1], z[j] + pos_noise[j, 2]),
                                 (0.001,) * 3, q_wxyz_ned_frd=(1.0, 0.0, 0.0, 0.0), att_std_rad=0.002),)
        imu = ImuSample(int(t_us[k]), tuple(accel[k]), tuple(gyro[k]))
        st = est.update(Measurements(int(t_us[k]), (imu,), (), fixes))
        if st is not None:
            out[k, 0] = pos_zup_to_ned(st.pos_zup_m)[2]
            out[k, 1] = vel_zup_to_ned(st.vel_zup_mps)[2]
        if k == k_touch + 900:
            st_mid = est.status()
    return t, z, vz, out, est.status(), st_mid, k_touch


def test_hard_touchdown_with_a_clipped_accelerometer_is_absorbed():
    # GIVEN a 0.6 m/s descent stopped by the rigid ground within 1 ms, the accelerometer's
    # ~610 m/s^2 clipped at 16 g (the missing 0.44 m/s is not in the IMU's reading)
    cfg = EstimatorConfig(gravity_mps2=G_MPS2)
    t, z, vz, out, st, _, kt = touchdown(cfg)
    # THEN the clipped sample inflates the velocity variance, the next fixes pass the gate and
    # correct the velocity: the height stays within a few cm of the ground, the velocity is ~0
    # within 0.1 s, no fix is rejected and no reset is needed
    assert st.accel_clipped_samples == 1
    after = slice(kt - 1, None)
    assert np.max(np.abs(out[after, 0] - z[after])) < 0.03
    assert np.max(np.abs(out[kt + 100:, 1])) < 0.05
    assert np.max(np.abs(out[kt + 300:, 0])) < 0.005
    assert st.fixes_rejected == 0 and st.position_resets == 0
    assert st.healthy
    # and before touchdown it tracked the descent
    assert np.max(np.abs(out[kt - 500:kt - 1, 1] - 0.6)) < 0.05


def test_hard_touchdown_without_clip_handling_reproduces_the_sinking_estimate():
    # GIVEN the same touchdown, the clipped sample trusted as read (the defect's behaviour)
    cfg = EstimatorConfig(gravity_mps2=G_MPS2, accel_clip_handling=False)
    t, z, vz, out, st, st_mid, kt = touchdown(cfg)
    # THEN the estimate keeps ~0.44 m/s of the descent, the fixes are gated out for
    # reset_after_s while the height sinks tens of cm below the ground, until a reset, which
    # also resets the velocity (from the last fixes) so it recovers then
    assert abs(out[kt + 100, 1] - 0.44) < 0.05
    assert np.max(out[kt:kt + 1000, 0]) > 0.3   # NED z: 0.3 m below the ground
    assert st_mid.fixes_rejected > 50 and st_mid.position_resets == 0
    assert st.position_resets == 1
    assert np.max(np.abs(out[kt + 1200:, 0])) < 0.01
    assert np.max(np.abs(out[kt + 1200:, 1])) < 0.05


def test_reset_without_fix_velocity_takes_the_velocity_of_the_last_fixes():
    # GIVEN fixes moving at 1 m/s north that the filter (told it is at rest) rejects: the IMU
    # says no acceleration while the fixes jump 0.5 m and move on
    est = Estimator(EstimatorConfig(gravity_mps2=G_MPS2))
    q, hover = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, -G_MPS2)
    st = None
    for k in range(1, 2501):
        t_us = k * 1000
        fixes = ()
        if k % 10 == 0:
            north = 0.0 if k < 500 else 0.5 + (k - 500) * 1e-3
            fixes = (PositionFix(t_us, (north, 0.0, -1.0), (0.001,) * 3, q_wxyz_ned_frd=q, att_std_rad=0.002),)
        st = est.update(Measurements(t_us, (ImuSample(t_us, hover, (0.0, 0.0, 0.0)),), (), fixes))
        if est.status().position_resets == 1:
            break
    # THEN the reset after reset_after_s sets the velocity to the fixes' 1 m/s, not the old 0
    assert est.status().position_resets == 1
    assert abs(vel_zup_to_ned(st.vel_zup_mps)[0] - 1.0) < 0.1
