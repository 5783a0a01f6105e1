import math

import numpy as np
import pytest

from contract import frames as fr


def test_ned_zup_is_its_own_inverse(rng):
    for _ in range(200):
        v = tuple(rng.normal(size=3))
        assert fr.pos_zup_to_ned(fr.pos_ned_to_zup(v)) == v
        assert fr.euler_zup_to_ned(fr.euler_ned_to_zup(v)) == v


def test_quaternion_euler_round_trip(rng):
    for _ in range(500):
        e = (rng.uniform(-3.1, 3.1), rng.uniform(-1.5, 1.5), rng.uniform(-3.1, 3.1))
        back = fr.euler_from_quat(fr.quat_from_euler(e))
        assert np.allclose(back, e, atol=1e-9)


def test_rotation_matches_quaternion_and_third_row_is_fixed_j1(rng):
    for _ in range(100):
        e = tuple(rng.uniform(-1.2, 1.2, size=3))
        R = np.array(fr.rotation_from_euler(e))
        w, x, y, z = fr.quat_from_euler(e)
        Rq = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])
        assert np.allclose(R, Rq, atol=1e-12)
        ph, th, _ = e
        # DESIGN 3: the paper's J1 third row fixed to [-s th, s ph c th, c ph c th].
        assert np.allclose(R[2], [-math.sin(th), math.sin(ph) * math.cos(th), math.cos(ph) * math.cos(th)])


def test_yaw_plus_90_nose_east():
    # GIVEN the nose pointing East: yaw +90 deg in NED
    euler_ned = (0.0, 0.0, math.radians(90.0))
    # THEN it is psi = -90 deg in zup, and the body x axis points to -y (West is +y in zup)
    euler_zup = fr.euler_ned_to_zup(euler_ned)
    assert euler_zup[2] == pytest.approx(-math.pi / 2)
    R_zup = np.array(fr.rotation_from_euler(euler_zup))
    assert np.allclose(R_zup @ [1, 0, 0], [0, -1, 0], atol=1e-12)
    R_ned = np.array(fr.rotation_from_euler(euler_ned))
    assert np.allclose(R_ned @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_gravity_direction():
    # Down in NED is +z; in zup it is -z. Level body: FRD z (down) maps to world down.
    assert fr.pos_ned_to_zup((0.0, 0.0, 9.8)) == (0.0, 0.0, -9.8)
    R = np.array(fr.rotation_from_euler((0.0, 0.0, 0.0)))
    assert np.allclose(R @ [0, 0, 1], [0, 0, 1])


def test_odometry_round_trip(rng):
    for _ in range(200):
        s = fr.VehicleState(
            tuple(rng.normal(size=3)), tuple(rng.normal(size=3)),
            (rng.uniform(-1, 1), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3)), tuple(rng.normal(size=3)),
        )
        back = fr.state_from_odometry(fr.odometry_from_state(s, 0))
        for a, b in zip(
            (s.pos_zup_m, s.vel_zup_mps, s.euler_zup_rad, s.rate_flu_radps),
            (back.pos_zup_m, back.vel_zup_mps, back.euler_zup_rad, back.rate_flu_radps),
            strict=True,
        ):
            assert np.allclose(a, b, atol=1e-9)


def test_odometry_velocity_is_in_body_frd():
    # Flying North at 1 m/s with the nose East: body FRD velocity is to the left (-y).
    s = fr.VehicleState((0, 0, 0), (1.0, 0.0, 0.0), (0.0, 0.0, -math.pi / 2), (0, 0, 0))
    odo = fr.odometry_from_state(s, 0)
    assert np.allclose(odo.vel_frd_mps, (0.0, -1.0, 0.0), atol=1e-12)


def test_quantised_is_float32():
    odo = fr.Odometry(1, (0.1, 0.2, 0.3), (1.0, 0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.0, 0.0, 1e-9))
    q = odo.quantised()
    assert q.pos_ned_m == tuple(float(np.float32(v)) for v in odo.pos_ned_m)
    assert q.time_usec == 1


def test_wrap_pi():
    assert fr.wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert fr.wrap_pi(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
