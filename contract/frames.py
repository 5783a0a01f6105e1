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


def mat_vec(m: tuple[Vec3, Vec3, Vec3], v: Vec3) -> Vec3:
    return (
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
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
        return Odometry(
            self.time_usec,
            f32(self.pos_ned_m),
            f32(self.q_wxyz_ned_frd),
            f32(self.vel_frd_mps),
            f32(self.rate_frd_radps),
        )


def f32(v: tuple[float, ...]) -> tuple[float, ...]:
    """Round each value to float32 (what a MAVLink float field carries)."""
    return struct.unpack(f"<{len(v)}f", struct.pack(f"<{len(v)}f", *v))


def odometry_from_state(state: VehicleState, time_usec: int) -> Odometry:
    """The plant's zup/FLU state -> ODOMETRY in NED/FRD."""
    euler_ned = euler_zup_to_ned(state.euler_zup_rad)
    R_ned_frd = rotation_from_euler(euler_ned)
    vel_ned = vel_zup_to_ned(state.vel_zup_mps)
    return Odometry(
        time_usec=time_usec,
        pos_ned_m=pos_zup_to_ned(state.pos_zup_m),
        q_wxyz_ned_frd=quat_from_euler(euler_ned),
        vel_frd_mps=mat_t_vec(R_ned_frd, vel_ned),
        rate_frd_radps=flu_to_frd(state.rate_flu_radps),
    )


def state_from_odometry(odo: Odometry) -> VehicleState:
    """ODOMETRY in NED/FRD -> the controller's zup/FLU state."""
    euler_ned = euler_from_quat(odo.q_wxyz_ned_frd)
    R_ned_frd = rotation_from_euler(euler_ned)
    vel_ned = mat_vec(R_ned_frd, odo.vel_frd_mps)
    return VehicleState(
        pos_zup_m=pos_ned_to_zup(odo.pos_ned_m),
        vel_zup_mps=vel_ned_to_zup(vel_ned),
        euler_zup_rad=euler_ned_to_zup(euler_ned),
        rate_flu_radps=frd_to_flu(odo.rate_frd_radps),
    )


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
