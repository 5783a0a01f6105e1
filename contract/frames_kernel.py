"""The odometry conversions of contract/frames.py, flattened and compiled by numba: the hot
path of every run (each control period: sim state -> ODOMETRY -> fcu state), and of every
ODOMETRY the codec packs or unpacks.

This is the one flattened implementation; frames.odometry_fields, state_from_fields and
state_through_odometry call it. It does exactly the arithmetic of quat_from_euler /
euler_from_quat / rotation_from_euler / mat_vec / mat_t_vec / flip_yz, in the same order,
on plain floats (tests/unit/test_frames.py holds it to the composed functions bit for bit).
``cache=True``, no fastmath (IEEE in the order written; sin, cos, atan2, asin and sqrt from
the same libm as CPython).
"""

from __future__ import annotations

import math

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a declared dependency
    def njit(*args, **kwargs):
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

OK, NO_NORM = 0, 1


@njit(cache=True)
def odometry_fields(px, py, pz, vx, vy, vz, ph, th_zup, ps_zup, p, q, r):
    """zup/FLU state -> the 13 ODOMETRY floats: pos NED (3), q_wxyz NED<-FRD (4), velocity
    FRD (3), rates FRD (3)."""
    th = -th_zup
    ps = -ps_zup
    # quat_from_euler((ph, th, ps))
    hr, hp, hy = 0.5 * ph, 0.5 * th, 0.5 * ps
    cr, sr = math.cos(hr), math.sin(hr)
    cp, sp = math.cos(hp), math.sin(hp)
    cy, sy = math.cos(hy), math.sin(hy)
    # rotation_from_euler((ph, th, ps)), then mat_t_vec with vel_zup_to_ned(vel)
    cph, sph = math.cos(ph), math.sin(ph)
    cth, sth = math.cos(th), math.sin(th)
    cps, sps = math.cos(ps), math.sin(ps)
    v0 = vx
    v1 = -vy
    v2 = -vz
    sph_sth = sph * sth
    cph_sth = cph * sth
    return (
        px, -py, -pz,
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        (cth * cps) * v0 + (cth * sps) * v1 + (-sth) * v2,
        (sph_sth * cps - cph * sps) * v0 + (sph_sth * sps + cph * cps) * v1 + (sph * cth) * v2,
        (cph_sth * cps + sph * sps) * v0 + (cph_sth * sps - sph * cps) * v1 + (cph * cth) * v2,
        p, -q, -r,
    )


@njit(cache=True)
def state_fields(px, py, pz, qw, qx, qy, qz, vx, vy, vz, p, q, r):
    """The 13 ODOMETRY floats -> (status, pos, vel, euler, rate) of the controller's zup/FLU
    state; status NO_NORM for a quaternion of no norm (the tuples are then zero)."""
    z3 = (0.0, 0.0, 0.0)
    # euler_from_quat((qw, qx, qy, qz))
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if not n > 0.0:
        return NO_NORM, z3, z3, z3, z3
    w, x, y, z = qw / n, qx / n, qy / n, qz / n
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    s = s if s < 1.0 else 1.0  # == min(1.0, s), NaN included
    s = s if s > -1.0 else -1.0  # == max(-1.0, s)
    theta = math.asin(s)
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    # rotation_from_euler((phi, theta, psi)), then mat_vec with the FRD velocity
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    sph_sth = sph * sth
    cph_sth = cph * sth
    return (
        OK,
        (px, -py, -pz),
        ((cth * cps) * vx + (sph_sth * cps - cph * sps) * vy + (cph_sth * cps + sph * sps) * vz,
         -((cth * sps) * vx + (sph_sth * sps + cph * cps) * vy + (cph_sth * sps - sph * cps) * vz),
         -((-sth) * vx + (sph * cth) * vy + (cph * cth) * vz)),
        (phi, -theta, -psi),
        (p, -q, -r),
    )


@njit(cache=True)
def through_odometry(px, py, pz, vx, vy, vz, ph, th, ps, p, q, r):
    """zup/FLU state (the plant's 12 floats) -> ODOMETRY -> the fcu's state, as (status, pos,
    vel, euler, rate).

    Without the float32 rounding of the wire: compiled together with it, LLVM narrows some
    double operations on the rounded values to float ones (exact in most cases, not in all),
    so the rounding stays outside (frames.state_through_odometry)."""
    v = odometry_fields(px, py, pz, vx, vy, vz, ph, th, ps, p, q, r)
    return state_fields(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[11], v[12])
