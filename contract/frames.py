"""Every frame conversion of quadsitl, in one place.

MAVLink speaks NED (world) / FRD (body). The paper's laws and the plant are written in the
``zup`` world frame (x North, y West, z Up) with an ``flu`` body (x forward, y left, z up).
NED -> zup is the 180 degree rotation about x: ``(x, y, z) -> (x, -y, -z)``; ZYX Euler angles
map as ``(phi, theta, psi) -> (phi, -theta, -psi)`` and body rates as ``(p, q, r) -> (p, -q, -r)``.
The map is its own inverse. ``sim`` imports this module rather than writing its own.

Quaternions are scalar-first (``q_wxyz``) and rotate body vectors into the world frame
(``q_wxyz_ned_frd`` maps FRD into NED).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from contract.jitcache import lazy_module

Vec3 = tuple[float, float, float]


def flip_yz(v: Vec3) -> Vec3:
    """The 180 degree rotation about x: NED <-> zup for world vectors, FRD <-> FLU for body
    vectors, and (p, q, r) FRD <-> FLU for body rates. Its own inverse."""
    return (v[0], -v[1], -v[2])


# World and body vectors: one rotation, named per use so call sites carry the frames.
pos_ned_to_zup = flip_yz
pos_zup_to_ned = flip_yz
vel_ned_to_zup = flip_yz
vel_zup_to_ned = flip_yz
frd_to_flu = flip_yz
flu_to_frd = flip_yz


def euler_ned_to_zup(euler_ned_rad: Vec3) -> Vec3:
    """ZYX Euler (roll, pitch, yaw) of FRD-in-NED -> of FLU-in-zup: (phi, -theta, -psi)."""
    return (euler_ned_rad[0], -euler_ned_rad[1], -euler_ned_rad[2])


euler_zup_to_ned = euler_ned_to_zup


def heading_frame_to_ned(v_m: Vec3, heading_ned_rad: float) -> Vec3:
    """A vector in a frame turned by the vehicle's heading (MAVLink's MAV_FRAME_BODY_NED:
    x forward, y right, z down, level) into NED."""
    ch, sh = math.cos(heading_ned_rad), math.sin(heading_ned_rad)
    x, y, z = v_m
    return (ch * x - sh * y, sh * x + ch * y, z)


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def quat_from_euler(euler_rad: Vec3) -> tuple[float, float, float, float]:
    """ZYX Euler (phi, theta, psi) -> unit quaternion q_wxyz with R = Rz(psi) Ry(theta) Rx(phi).

    Valid in any right-handed pair of frames (NED/FRD or zup/FLU)."""
    hr, hp, hy = 0.5 * euler_rad[0], 0.5 * euler_rad[1], 0.5 * euler_rad[2]
    cr, sr = math.cos(hr), math.sin(hr)
    cp, sp = math.cos(hp), math.sin(hp)
    cy, sy = math.cos(hy), math.sin(hy)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_mul(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """Hamilton product a (x) b of quaternions q_wxyz (a then b's rotation, in a's frame)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def euler_from_quat(q_wxyz: tuple[float, float, float, float]) -> Vec3:
    """Unit quaternion q_wxyz -> ZYX Euler (phi, theta, psi), psi and phi in [-pi, pi].

    The quaternion is normalised first, so a float32-rounded one from the wire is fine."""
    w, x, y, z = q_wxyz
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        raise ValueError(f"quaternion {q_wxyz!r} has no norm")
    w, x, y, z = w / n, x / n, y / n, z / n
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    theta = math.asin(s)
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (phi, theta, psi)


def rotation_from_euler(euler_rad: Vec3) -> tuple[Vec3, Vec3, Vec3]:
    """R = Rz(psi) Ry(theta) Rx(phi) (body -> world), rows as tuples.

    In zup this is the paper's J1 of eq. (3) with its third row corrected to
    [-sin th, sin ph cos th, cos ph cos th] (DESIGN 3)."""
    ph, th, ps = euler_rad
    cph, sph = math.cos(ph), math.sin(ph)
    cth, sth = math.cos(th), math.sin(th)
    cps, sps = math.cos(ps), math.sin(ps)
    return (
        (cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps),
        (cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps),
        (-sth, sph * cth, cph * cth),
    )


def mat_t_vec(m: tuple[Vec3, Vec3, Vec3], v: Vec3) -> Vec3:
    """m^T v."""
    return (
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    )


@dataclass(frozen=True, slots=True)
class VehicleState:
    """What the flight controller knows of the vehicle, in the paper's frames.

    pos_zup_m: position (x N, y W, z Up), m.  vel_zup_mps: world velocity, m/s.
    euler_zup_rad: ZYX (phi, theta, psi) of FLU in zup, rad.  rate_flu_radps: (p, q, r), rad/s.
    """

    pos_zup_m: Vec3
    vel_zup_mps: Vec3
    euler_zup_rad: Vec3
    rate_flu_radps: Vec3


@dataclass(frozen=True, slots=True)
class Odometry:
    """The ODOMETRY payload of the lockstep link, in MAVLink's frames (DESIGN 4).

    pos_ned_m: LOCAL_NED position, m.  q_wxyz_ned_frd: attitude, FRD into NED.
    vel_frd_mps: velocity in the body FRD frame (the child frame), m/s.
    rate_frd_radps: body rates (rollspeed, pitchspeed, yawspeed), rad/s.
    """

    time_usec: int
    pos_ned_m: Vec3
    q_wxyz_ned_frd: tuple[float, float, float, float]
    vel_frd_mps: Vec3
    rate_frd_radps: Vec3

    def quantised(self) -> Odometry:
        """The same odometry rounded to float32, as it is on the wire."""
        v = _F32_13.unpack(_F32_13.pack(*self.pos_ned_m, *self.q_wxyz_ned_frd, *self.vel_frd_mps,
                                        *self.rate_frd_radps))
        return _new_odometry(self.time_usec, v[0:3], v[3:7], v[7:10], v[10:13])


def f32(v: tuple[float, ...]) -> tuple[float, ...]:
    """Round each value to float32 (what a MAVLink float field carries)."""
    if len(v) == 4:  # the motor command, every period
        return _F32_4.unpack(_F32_4.pack(*v))
    return struct.unpack(f"<{len(v)}f", struct.pack(f"<{len(v)}f", *v))


# --- the odometry conversions, flattened --------------------------------------------------
# The hot path of every run (each control period: sim state -> ODOMETRY -> fcu state). They do
# exactly the arithmetic of quat_from_euler / euler_from_quat / rotation_from_euler / R v /
# mat_t_vec / flip_yz, in the same order, on plain floats: no matrix tuples, no intermediate
# dataclasses. tests/unit/test_frames.py holds them to the composed functions bit for bit.

_F32_4 = struct.Struct("<4f")
_F32_13 = struct.Struct("<13f")  # one pack/unpack rounds all 13 ODOMETRY floats to float32
_object_new = object.__new__
# A frozen dataclass's __init__ goes through object.__setattr__ per field; the slot
# descriptors set the same fields directly (the instances are indistinguishable).
_vs_pos, _vs_vel, _vs_euler, _vs_rate = (VehicleState.pos_zup_m.__set__, VehicleState.vel_zup_mps.__set__,
                                         VehicleState.euler_zup_rad.__set__, VehicleState.rate_flu_radps.__set__)
_od_t, _od_pos, _od_q, _od_vel, _od_rate = (Odometry.time_usec.__set__, Odometry.pos_ned_m.__set__,
                                            Odometry.q_wxyz_ned_frd.__set__, Odometry.vel_frd_mps.__set__,
                                            Odometry.rate_frd_radps.__set__)


def _new_state(pos: Vec3, vel: Vec3, euler: Vec3, rate: Vec3) -> VehicleState:
    s = _object_new(VehicleState)
    _vs_pos(s, pos)
    _vs_vel(s, vel)
    _vs_euler(s, euler)
    _vs_rate(s, rate)
    return s


def _new_odometry(time_usec: int, pos: Vec3, q: tuple[float, float, float, float], vel: Vec3,
                  rate: Vec3) -> Odometry:
    o = _object_new(Odometry)
    _od_t(o, time_usec)
    _od_pos(o, pos)
    _od_q(o, q)
    _od_vel(o, vel)
    _od_rate(o, rate)
    return o


# contract.frames_kernel, imported at the first conversion: importing the frames does not
# pull in numba
_kernel = lazy_module("contract.frames_kernel")


def odometry_fields(pos_zup_m: Vec3, vel_zup_mps: Vec3, euler_zup_rad: Vec3, rate_flu_radps: Vec3) -> tuple:
    """zup/FLU state -> the 13 ODOMETRY floats, flat: pos NED (3), q_wxyz NED<-FRD (4),
    velocity FRD (3), rates FRD (3). As odometry_from_state, bit for bit
    (contract.frames_kernel.odometry_fields)."""
    return _kernel().odometry_fields(*pos_zup_m, *vel_zup_mps, *euler_zup_rad, *rate_flu_radps)


def _checked(r, quat) -> VehicleState:
    status, pos, vel, euler, rate = r
    if status:
        raise ValueError(f"quaternion {quat()!r} has no norm")
    return _new_state(pos, vel, euler, rate)


def state_from_fields(px: float, py: float, pz: float, qw: float, qx: float, qy: float, qz: float,
                      vx: float, vy: float, vz: float, p: float, q: float, r: float) -> VehicleState:
    """The 13 ODOMETRY floats (odometry_fields' order) -> the controller's zup/FLU state.
    As state_from_odometry, bit for bit (and the same ValueError for a quaternion of no norm)
    (contract.frames_kernel.state_fields)."""
    return _checked(_kernel().state_fields(px, py, pz, qw, qx, qy, qz, vx, vy, vz, p, q, r),
                    lambda: (qw, qx, qy, qz))


def odometry_from_state(state: VehicleState, time_usec: int) -> Odometry:
    """The plant's zup/FLU state -> ODOMETRY in NED/FRD."""
    v = odometry_fields(state.pos_zup_m, state.vel_zup_mps, state.euler_zup_rad, state.rate_flu_radps)
    return _new_odometry(time_usec, v[0:3], v[3:7], v[7:10], v[10:13])


def odometry_from_flat(x, time_usec: int) -> Odometry:
    """``odometry_from_state`` of the 12 floats x (pos, vel, euler, rate, zup/FLU: the
    plant's state vector), bit for bit, without the intermediate VehicleState."""
    v = _kernel().odometry_fields(*x)
    return _new_odometry(time_usec, v[0:3], v[3:7], v[7:10], v[10:13])


def state_from_odometry(odo: Odometry) -> VehicleState:
    """ODOMETRY in NED/FRD -> the controller's zup/FLU state."""
    return state_from_fields(*odo.pos_ned_m, *odo.q_wxyz_ned_frd, *odo.vel_frd_mps, *odo.rate_frd_radps)


def state_through_odometry(pos_zup_m: Vec3, vel_zup_mps: Vec3, euler_zup_rad: Vec3, rate_flu_radps: Vec3,
                           quantise: bool = False) -> VehicleState:
    """zup/FLU state -> ODOMETRY -> (float32 on the wire with ``quantise``) -> the fcu's state,
    without building the Odometry: ``state_from_odometry(odometry_from_state(s, t)[.quantised()])``
    bit for bit."""
    return state_through_odometry_flat((*pos_zup_m, *vel_zup_mps, *euler_zup_rad, *rate_flu_radps), quantise)


def state_through_odometry_flat(x, quantise: bool = False) -> VehicleState:
    """``state_through_odometry`` of the 12 floats x (pos, vel, euler, rate, zup/FLU: the
    plant's state vector) (contract.frames_kernel.through_odometry)."""
    k = _kernel()
    if quantise:
        r = k.through_odometry_f32(*x)
        if r[0] != k.NOT_F32:
            return _checked(r, lambda: f32(k.odometry_fields(*x)[3:7]))
        # not finite or beyond float32: struct's rounding (its NaNs, its OverflowError)
        return state_from_fields(*_F32_13.unpack(_F32_13.pack(*k.odometry_fields(*x))))
    return _checked(k.through_odometry(*x), lambda: k.odometry_fields(*x)[3:7])


EARTH_RADIUS_M = 6_378_137.0  # WGS84 equatorial radius; flat-earth map around an origin


@dataclass(frozen=True, slots=True)
class FlatEarth:
    """Geodetic <-> local NED around an origin, in the flat-earth (equirectangular)
    approximation: good to millimetres within a few kilometres of the origin."""

    lat0_deg: float
    lon0_deg: float
    alt0_m: float

    def ned_from_geodetic(self, lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
        k = math.pi / 180.0 * EARTH_RADIUS_M
        return (
            (lat_deg - self.lat0_deg) * k,
            (lon_deg - self.lon0_deg) * k * math.cos(math.radians(self.lat0_deg)),
            -(alt_m - self.alt0_m),
        )

    def geodetic_from_ned(self, pos_ned_m: Vec3) -> tuple[float, float, float]:
        k = math.pi / 180.0 * EARTH_RADIUS_M
        return (
            self.lat0_deg + pos_ned_m[0] / k,
            self.lon0_deg + pos_ned_m[1] / (k * math.cos(math.radians(self.lat0_deg))),
            self.alt0_m - pos_ned_m[2],
        )
