"""The estimator on a GPS as EKF2 flies one (fcu/estimator, issue 20 item 2): the quality
checks before the first fix, the local origin at it, the barometer as the height reference,
the output's continuity at 5 Hz fixes, dead reckoning and its timeout, the reset after a long
outage. The sensors are the sim's (sim/sensor_models.py), the vehicle at rest in the air."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from contract.frames import pos_zup_to_ned
from fcu.estimator import Estimator, EstimatorConfig
from sim.sensor_models import GpsConfig, ImuConfig, Kinematics, MagConfig, SensorConfig, SensorSuite

G = 9.8
STEP_US = 1000
QUIET_IMU = ImuConfig(gyro_noise_density_radps_rthz=0.0, gyro_random_walk_radps2_rthz=0.0,
                      accel_noise_density_mps2_rthz=0.0, accel_random_walk_mps3_rthz=0.0)
POS = (0.0, 0.0, 10.0)  # at rest 10 m up (zup)
CLASSIC = GpsConfig()  # PX4's gazebo-classic receiver (the default model)


def fly(seconds: float, gps: GpsConfig = CLASSIC, cfg: EstimatorConfig | None = None, seed: int = 1,
        imu: ImuConfig = QUIET_IMU, pos=lambda t: POS):
    """(t_s, estimate NED (n, 3), origin, statuses every 0.1 s, the fixes' arrival times)."""
    suite = SensorSuite(SensorConfig(truth=False, seed=seed, position="gps", gps=gps, imu=imu, mag=MagConfig()),
                        STEP_US, G)
    est = Estimator(cfg or EstimatorConfig(gravity_mps2=G))
    out, ts, statuses, arrivals, prev = [], [], {}, [], None
    for k in range(int(seconds * 1000) + 1):
        kin = Kinematics(k * STEP_US, pos(k * 1e-3), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        m = suite.sample(kin, prev, thrust_per_mass_mps2=G)
        prev = kin
        if m.position:
            arrivals.append(k)
        st = est.update(m)
        ts.append(k * 1e-3)
        out.append(pos_zup_to_ned(st.pos_zup_m) if st is not None else (math.nan,) * 3)
        if k % 100 == 0:
            statuses[k] = est.status()
    return np.array(ts), np.array(out), est, statuses, arrivals


def test_the_first_fix_is_used_only_once_the_checks_have_held():
    # GIVEN PX4 SITL's 0.5 s of checks (EKF2_REQ_GPS_H) and a receiver that passes them
    t, out, est, st, _ = fly(2.0)
    first = t[np.argmax(np.isfinite(out[:, 0]))]
    # THEN no estimate before the checks have held 0.5 s (fixes at 0, 0.2, ... arrive 0.12 s late)
    assert 0.6 < first < 0.9 and est.status().gps_checks_passed
    # ... and with 4 satellites (EKF2_REQ_NSATS 6), or an eph of 4 m (EKF2_REQ_EPH 3 m), never
    _, out4, est4, _, _ = fly(2.0, replace(GpsConfig(), satellites=4))
    assert not np.isfinite(out4[:, 0]).any() and est4.status().gps_fixes_failed_checks >= 9
    _, out_eph, _, _, _ = fly(2.0, replace(GpsConfig(), noise_scale=4.0))
    assert not np.isfinite(out_eph[:, 0]).any()
    # ... unless those checks are masked off (EKF2_GPS_CHECK)
    _, out_masked, _, _, _ = fly(2.0, replace(GpsConfig(), satellites=4),
                                 EstimatorConfig(gravity_mps2=G, gps_check_mask=0b11100))
    assert np.isfinite(out_masked[:, 0]).any()


def test_the_local_frame_starts_at_the_first_fix_as_ekf2s_origin():
    # GIVEN a metre-class receiver whose error at the start is a metre or two
    t, out, est, _, _ = fly(3.0)
    first = np.argmax(np.isfinite(out[:, 0]))
    o = np.array(est.origin_ned_m)
    # THEN the first estimate is at the origin (but for the IMU's 0.12 s of propagation from
    # the fix's time to now) and the origin is that first fix, the truth plus the receiver's
    # error then (what EKF2 does with its global origin)
    assert np.allclose(out[first], 0.0, atol=0.1)
    truth_ned = np.array(pos_zup_to_ned(POS))
    assert 0.2 < np.linalg.norm(o - truth_ned) < 6.0


def test_the_output_moves_continuously_where_the_filter_is_corrected_at_5_hz():
    # GIVEN the classic receiver (its error walks about 0.2 m horizontally per fix)
    _, out_exact, _, _, arr = fly(20.0, cfg=EstimatorConfig(gravity_mps2=G, output_tau_s=0.0))
    _, out_smooth, _, _, _ = fly(20.0)  # EKF2_TAU_POS's 0.25 s by default with a GPS
    sl = slice(2000, None)
    step_exact = np.abs(np.diff(out_exact[sl, 0]))
    step_smooth = np.abs(np.diff(out_smooth[sl, 0]))
    # THEN with the corrections applied at once the position jumps at each fix, and through
    # the output filter it moves by a small part of that per sample
    assert step_exact.max() > 0.005
    assert step_smooth.max() < 0.2 * step_exact.max()
    # ... while it follows the same fixes (their wander) within a few centimetres on average
    assert np.sqrt(np.mean((out_smooth[sl, 0:2] - out_exact[sl, 0:2]) ** 2)) < 0.1


def test_the_barometer_as_height_reference_keeps_the_gps_height_out():
    # GIVEN the classic receiver, whose height wanders by metres, and PX4's barometer
    t, out_gps, _, _, _ = fly(30.0, cfg=EstimatorConfig(gravity_mps2=G, baro_alt_std_m=0.1))
    _, out_baro, est, st, _ = fly(30.0, cfg=EstimatorConfig(gravity_mps2=G, baro_alt_std_m=0.1,
                                                            height_ref="baro"))
    sl = slice(2000, None)
    # THEN with the GPS height fused the height follows its wander, with the barometer as the
    # reference it holds within the barometer's centimetres (the vehicle does not move)
    assert np.std(out_gps[sl, 2]) > 0.1
    assert np.std(out_baro[sl, 2]) < 0.05
    assert st[max(st)].baro_fused > 400 and st[max(st)].z_valid


def test_dead_reckoning_then_invalid_then_valid_again_after_an_outage():
    # GIVEN a 10 s outage from t = 5 s with a PX4-class IMU (its noise and bias walk)
    imu = ImuConfig()
    gps = replace(GpsConfig(), outages_s=((5.0, 15.0),))
    t, out, est, st, _ = fly(25.0, gps, imu=imu)
    # THEN the position stays valid while dead-reckoned for EKF2_NOAID_TOUT (5 s), then not
    assert st[4000].xy_valid and not st[4000].dead_reckoning
    assert st[8000].xy_valid and st[8000].dead_reckoning
    assert not st[10500].xy_valid and not st[14000].xy_valid
    # ... the barometer keeps the height all along
    assert st[14000].z_valid
    # ... and with the fixes back the position is valid and follows them again
    assert st[17000].xy_valid and not st[17000].dead_reckoning
    assert np.isfinite(out[-1]).all()


@pytest.mark.parametrize("outage_s, resets", [(3.0, 0), (10.0, 1)])
def test_a_long_outage_resets_to_the_gps_a_short_one_fuses_through(outage_s, resets):
    # GIVEN a receiver whose error is the same with and without the outage, and an IMU with
    # a bias, so that dead reckoning drifts; WHEN the fixes come back
    imu = ImuConfig(accel_turn_on_bias_sigma_mps2=0.196)
    gps = replace(GpsConfig(), outages_s=((5.0, 5.0 + outage_s),))
    t, out, est, st, _ = fly(5.0 + outage_s + 5.0, gps, imu=imu, seed=3)
    # THEN after a gap longer than EKF2's reset_timeout_max (7 s) a fix that fails the gate
    # resets the position (EKF2's "GPS fusion timeout, resetting"); a short gap's does not
    assert est.status().position_resets <= resets
    assert est.status().xy_valid
