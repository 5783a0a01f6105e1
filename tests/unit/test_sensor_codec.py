"""Sensor-mode wire codec (contract/codec.py): HIL_SENSOR, mocap ODOMETRY and HIL_GPS round
trips from and to the contract.sensors types, float32 / scaled-integer rounding as the wire."""

import math

import pytest

from contract.codec import (
    FCU_COMPONENT_ID,
    SIM_COMPONENT_ID,
    Codec,
    encode_measurements,
    is_position_odometry,
    measurements_from_msgs,
)
from contract.frames import FlatEarth, Odometry, f32
from contract.sensors import (
    PX4_HOME,
    BaroSample,
    ImuSample,
    MagSample,
    Measurements,
    PositionFix,
    PositionSource,
)

ORIGIN = FlatEarth(*PX4_HOME)


def roundtrip(meas: Measurements) -> tuple[list, Measurements]:
    data = encode_measurements(Codec(1, SIM_COMPONENT_ID), meas, 7, ORIGIN)
    msgs = Codec(1, FCU_COMPONENT_ID).decode(data)
    return msgs, measurements_from_msgs(msgs, ORIGIN, vel_std_mps=0.1)


def test_hil_sensor_imu_and_baro_roundtrip_to_float32():
    imu = ImuSample(123_000, (0.012345, -0.2, -9.81234567), (0.001, -0.0023456789, 0.5))
    baro = BaroSample(123_000, 1.23456789, 954.321987)
    msgs, out = roundtrip(Measurements(123_000, (imu,), (baro,)))
    assert [m.get_type() for m in msgs] == ["HIL_SENSOR"]
    assert msgs[0].fields_updated == 0x3F | 512 | 2048 | 4096 and msgs[0].id == 0
    assert out.time_usec == 123_000
    assert out.imu == (ImuSample(123_000, f32(imu.accel_frd_mps2), f32(imu.gyro_frd_radps)),)
    assert out.baro == (BaroSample(123_000, f32((baro.alt_m,))[0], f32((baro.pressure_hpa,))[0]),)


def test_hil_sensor_without_baro_has_only_the_imu_bits():
    imu = ImuSample(5_000, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0))
    msgs, out = roundtrip(Measurements(5_000, (imu,)))
    assert msgs[0].fields_updated == 0x3F
    assert out.baro == () and out.position == ()


def test_hil_sensor_carries_the_magnetometer_with_its_bits():
    imu = ImuSample(9_000, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0))
    mag = MagSample(9_000, (0.2140123, -0.0123456, 0.4301234))
    msgs, out = roundtrip(Measurements(9_000, (imu,), (), (), (mag,)))
    assert msgs[0].fields_updated == 0x3F | 64 | 128 | 256
    assert out.mag == (MagSample(9_000, f32(mag.field_frd_gauss)),)
    # a step without a mag sample sends none, and a field no magnetometer reads is refused
    _, out = roundtrip(Measurements(9_000, (imu,)))
    assert out.mag == ()
    with pytest.raises(ValueError, match="mag values out of range"):
        roundtrip(Measurements(9_000, (imu,), (), (), (MagSample(9_000, (20.0, 0.0, 0.0)),)))


def test_mocap_odometry_roundtrip_with_covariance_and_taken_time():
    q = (0.9238795, 0.0, 0.0, 0.3826834)
    fix = PositionFix(90_000, (1.25, -0.5, -2.0), (0.001, 0.001, 0.002), q_wxyz_ned_frd=q,
                      att_std_rad=0.01, quality=90)
    imu = ImuSample(100_000, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0))
    msgs, out = roundtrip(Measurements(100_000, (imu,), (), (fix,)))
    odo = msgs[1]
    assert odo.get_type() == "ODOMETRY" and is_position_odometry(odo)
    assert odo.time_usec == 90_000 and odo.estimator_type == 6 and odo.quality == 90  # MAV_ESTIMATOR_TYPE_MOCAP
    assert odo.pose_covariance[0] == pytest.approx(1e-6) and odo.pose_covariance[1] == 0.0
    assert math.isnan(odo.vx) and math.isnan(odo.velocity_covariance[0])
    (got,) = out.position
    assert got.time_usec == 90_000 and got.source is PositionSource.MOCAP
    assert got.pos_ned_m == f32(fix.pos_ned_m)
    assert got.pos_std_m == pytest.approx(fix.pos_std_m, rel=1e-6)
    assert got.q_wxyz_ned_frd == f32(q) and got.att_std_rad == pytest.approx(0.01, rel=1e-6)
    assert got.vel_ned_mps is None and got.quality == 90


def test_mocap_without_attitude_sends_nan_q():
    fix = PositionFix(0, (0.1, 0.2, -0.3), (0.001,) * 3)
    msgs, out = roundtrip(Measurements(0, (ImuSample(0, (0.0, 0.0, -9.8), (0.0,) * 3),), (), (fix,)))
    assert math.isnan(msgs[1].q[0]) and math.isnan(msgs[1].pose_covariance[15])
    assert out.position[0].q_wxyz_ned_frd is None and out.position[0].att_std_rad is None


def test_hil_gps_roundtrip_within_its_scaled_integers():
    fix = PositionFix(880_000, (123.456, -78.9, -15.25), (0.5, 0.5, 0.8), (2.344, -1.01, 0.33),
                      (0.1,) * 3, source=PositionSource.GPS)
    imu = ImuSample(1_000_000, (0.0, 0.0, -9.8), (0.0, 0.0, 0.0))
    msgs, out = roundtrip(Measurements(1_000_000, (imu,), (), (fix,)))
    gps = msgs[1]
    assert gps.get_type() == "HIL_GPS" and gps.time_usec == 880_000 and gps.fix_type == 3
    assert (gps.eph, gps.epv) == (50, 80) and (gps.vn, gps.ve, gps.vd) == (234, -101, 33)
    assert gps.alt == round((PX4_HOME[2] + 15.25) * 1000)
    (got,) = out.position
    assert got.source is PositionSource.GPS and got.time_usec == 880_000
    assert got.pos_ned_m == pytest.approx(fix.pos_ned_m, abs=0.012)  # 1e-7 deg is 1.1 cm
    assert got.pos_std_m == pytest.approx((0.5, 0.5, 0.8))
    assert got.vel_ned_mps == pytest.approx((2.34, -1.01, 0.33), abs=1e-9)
    assert got.vel_std_mps == (0.1, 0.1, 0.1)


def test_truth_odometry_is_not_a_position_fix():
    c = Codec(1, SIM_COMPONENT_ID)
    odo = Odometry(0, (0.0, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    (msg,) = Codec(1, FCU_COMPONENT_ID).decode(c.encode_odometry(odo, 1))
    assert not is_position_odometry(msg)


def test_datagram_without_hil_sensor_refused():
    with pytest.raises(ValueError, match="HIL_SENSOR"):
        measurements_from_msgs([], ORIGIN)


def test_lockstep_sends_hil_sensor_at_step_time_in_sensor_mode():
    from sim.lockstep_server import LockstepServer
    from sim.scenario import loads_scenario, scenario_text
    from sim.simulation import Simulation

    sc = loads_scenario(scenario_text("practical") + "\n[sensors]\ntruth = false\nseed = 1\n")
    server = LockstepServer(Simulation(sc, 1000), Codec(1, SIM_COMPONENT_ID), reset_counter=3)
    (dgram,) = server.poll(0.0)
    msgs = Codec(1, FCU_COMPONENT_ID).decode(dgram)
    assert msgs[0].get_type() == "HIL_SENSOR" and msgs[0].time_usec == 0
