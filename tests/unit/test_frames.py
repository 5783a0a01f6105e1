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


# --- the flattened odometry conversions == the straightforward composition, bit for bit ------

import struct  # noqa: E402

from hypothesis import example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def _ref_rot(e):
    ph, th, ps = e
    cph, sph, cth, sth, cps, sps = (math.cos(ph), math.sin(ph), math.cos(th), math.sin(th),
                                    math.cos(ps), math.sin(ps))
    return ((cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps),
            (cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps),
            (-sth, sph * cth, cph * cth))


def _ref_quat(e):
    hr, hp, hy = 0.5 * e[0], 0.5 * e[1], 0.5 * e[2]
    cr, sr, cp, sp, cy, sy = (math.cos(hr), math.sin(hr), math.cos(hp), math.sin(hp),
                              math.cos(hy), math.sin(hy))
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def _ref_euler(q):
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        raise ValueError("no norm")
    w, x, y, z = w / n, x / n, y / n, z / n
    return (math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
            math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x)))),
            math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def _flip(v):
    return (v[0], -v[1], -v[2])


def _ref_f32(v):
    return tuple(struct.unpack("<f", struct.pack("<f", c))[0] for c in v)


def _ref_odometry(s):
    """zup/FLU -> (pos NED, q, vel FRD, rate FRD): NED Euler, R, R^T v, as written plainly."""
    e = _flip(s.euler_zup_rad)
    R = _ref_rot(e)
    v = _flip(s.vel_zup_mps)
    vel_frd = tuple(R[0][i] * v[0] + R[1][i] * v[1] + R[2][i] * v[2] for i in range(3))
    return (_flip(s.pos_zup_m), _ref_quat(e), vel_frd, _flip(s.rate_flu_radps))


def _ref_state(pos, q, vel_frd, rate):
    e = _ref_euler(q)
    R = _ref_rot(e)
    v = tuple(R[i][0] * vel_frd[0] + R[i][1] * vel_frd[1] + R[i][2] * vel_frd[2] for i in range(3))
    return (_flip(pos), _flip(v), _flip(e), _flip(rate))


def _bits(x):
    """Nested tuples of floats -> their exact bit patterns (so -0.0 != 0.0 and NaN == NaN)."""
    if isinstance(x, tuple):
        return tuple(_bits(c) for c in x)
    return struct.pack("<d", x)


def _state_tuple(s):
    return (s.pos_zup_m, s.vel_zup_mps, s.euler_zup_rad, s.rate_flu_radps)


def _odo_tuple(o):
    return (o.pos_ned_m, o.q_wxyz_ned_frd, o.vel_frd_mps, o.rate_frd_radps)


_HALF_PI = math.pi / 2
_EDGE = [0.0, -0.0, math.pi, -math.pi, math.nextafter(math.pi, 0.0), math.nextafter(-math.pi, 0.0),
         _HALF_PI, -_HALF_PI, math.nextafter(_HALF_PI, 0.0), math.nextafter(_HALF_PI, 2.0),
         math.nextafter(-_HALF_PI, 0.0), math.nextafter(-_HALF_PI, -2.0), 2 * math.pi, 1e-300, -5e-324]
_vals = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
_vec = st.tuples(_vals, _vals, _vals)
_angle = st.one_of(st.sampled_from(_EDGE), st.floats(-4.0, 4.0),
                   st.floats(_HALF_PI - 1e-6, _HALF_PI + 1e-6), st.floats(-_HALF_PI - 1e-6, -_HALF_PI + 1e-6),
                   st.floats(math.pi - 1e-6, math.pi + 1e-6), st.floats(-math.pi - 1e-6, -math.pi + 1e-6))
_states = st.builds(fr.VehicleState, _vec, _vec, st.tuples(_angle, _angle, _angle), _vec)


@settings(max_examples=1500, deadline=None)
@given(_states, st.integers(0, 2**63 - 1))
@example(fr.VehicleState((0.0, 0.0, 0.0), (1.0, -2.0, 3.0), (0.3, _HALF_PI, math.pi), (0.1, 0.2, 0.3)), 0)
@example(fr.VehicleState((0.0, -0.0, 0.0), (0.0, 0.0, -0.0), (-math.pi, -_HALF_PI, -math.pi), (0.0, 0.0, 0.0)), 1)
def test_flattened_odometry_conversions_are_bit_identical(s, t):
    odo = fr.odometry_from_state(s, t)
    ref = _ref_odometry(s)
    assert odo.time_usec == t and type(odo) is fr.Odometry
    assert _bits(_odo_tuple(odo)) == _bits(ref)
    flat = fr.odometry_from_flat((*s.pos_zup_m, *s.vel_zup_mps, *s.euler_zup_rad, *s.rate_flu_radps), t)
    assert type(flat) is fr.Odometry and flat.time_usec == t and _bits(_odo_tuple(flat)) == _bits(ref)

    q = odo.quantised()
    ref_q = tuple(_ref_f32(v) for v in ref)
    assert q.time_usec == t and _bits(_odo_tuple(q)) == _bits(ref_q)
    assert q == fr.Odometry(t, *ref_q)  # a proper instance: equality and hash as the dataclass's
    assert hash(q) == hash(fr.Odometry(t, *ref_q))

    for o, r in ((odo, ref), (q, ref_q)):
        back = fr.state_from_odometry(o)
        assert type(back) is fr.VehicleState
        assert _bits(_state_tuple(back)) == _bits(_ref_state(*r))
        assert back == fr.VehicleState(*_ref_state(*r)) or any(math.isnan(c) for v in _ref_state(*r) for c in v)

    for quantise, r in ((False, ref), (True, ref_q)):
        fused = fr.state_through_odometry(*_state_tuple(s), quantise)
        assert _bits(_state_tuple(fused)) == _bits(_ref_state(*r))


_qc = st.one_of(st.floats(-1.0, 1.0), st.sampled_from([0.0, -0.0, 1.0, -1.0, math.sqrt(0.5), -math.sqrt(0.5)]))


@settings(max_examples=1500, deadline=None)
@given(_vec, st.tuples(_qc, _qc, _qc, _qc), _vec, _vec)
@example((0.0, 0.0, 0.0), (math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0), (1.0, 2.0, 3.0), (0.0, 0.0, 0.0))  # pitch +90
@example((0.0, 0.0, 0.0), (0.5, 0.5, -0.5, 0.5), (1.0, 2.0, 3.0), (0.0, 0.0, 0.0))  # pitch -90 (lock)
@example((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # yaw pi
@example((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, -1.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # yaw -pi
def test_state_from_any_wire_odometry_is_bit_identical(pos, q, vel, rate):
    """Any quaternion off the wire (not of unit norm, float32, the gimbal-lock region)."""
    odo = fr.Odometry(7, pos, q, vel, rate)
    for o in (odo, odo.quantised()):
        fields = _odo_tuple(o)
        try:
            ref = _ref_state(*fields)
        except ValueError:
            with pytest.raises(ValueError, match="has no norm"):
                fr.state_from_odometry(o)
            continue
        assert _bits(_state_tuple(fr.state_from_odometry(o))) == _bits(ref)
    assert _bits(_odo_tuple(odo.quantised())) == _bits(tuple(_ref_f32(v) for v in (pos, q, vel, rate)))


def test_a_heading_frame_vector_turns_into_ned():
    import math

    from contract.frames import heading_frame_to_ned

    # heading east (90 deg): forward is east, right is south, down stays down
    fwd = heading_frame_to_ned((1.0, 0.0, 2.0), math.pi / 2)
    right = heading_frame_to_ned((0.0, 1.0, 0.0), math.pi / 2)
    assert fwd == pytest.approx((0.0, 1.0, 2.0), abs=1e-12)
    assert right == pytest.approx((-1.0, 0.0, 0.0), abs=1e-12)
