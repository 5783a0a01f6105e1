"""The odometry conversions of contract/frames.py, flattened and compiled by numba: the hot
path of every run (each control period: sim state -> ODOMETRY -> fcu state), and of every
ODOMETRY the codec packs or unpacks.

This is the one flattened implementation; frames.odometry_fields, state_from_fields and
state_through_odometry call it. It does exactly the arithmetic of quat_from_euler /
euler_from_quat / rotation_from_euler / R v / mat_t_vec / flip_yz, in the same order,
on plain floats (tests/unit/test_frames.py holds it to the composed functions bit for bit).
``cache=True``, no fastmath (IEEE in the order written; sin, cos, atan2, asin and sqrt from
the same libm as CPython).
"""

from __future__ import annotations

import math

from numba import njit

OK, NO_NORM, NOT_F32 = 0, 1, 2


@njit(cache=True)
def rotation_zyx(ph, th, ps):
    """R = Rz(ps) Ry(th) Rx(ph) (body -> world), row-major, as contract.frames.rotation_from_euler
    computes it: the kernels' one copy."""
    cph, sph = math.cos(ph), math.sin(ph)
    cth, sth = math.cos(th), math.sin(th)
    cps, sps = math.cos(ps), math.sin(ps)
    return (cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps,
            cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps,
            -sth, sph * cth, cph * cth)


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
    # rotation_from_euler((phi, theta, psi)), then R v with the FRD velocity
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
    vel, euler, rate); through_odometry_f32 rounds to float32 on the way."""
    v = odometry_fields(px, py, pz, vx, vy, vz, ph, th, ps, p, q, r)
    return state_fields(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[11], v[12])


TWO_128 = 3.402823669209385e38  # 2^128: a float32 rounded this far is inf


@njit(cache=True)
def f32(x):
    """x rounded to float32 and back, as C's (double)(float)x (the wire's rounding, struct's
    "f"), for a finite x; inf where the float32 would overflow (struct raises there).

    Done in double arithmetic: x + C rounds x to a multiple of float32's spacing in x's
    binade (C = 1.5 2^(e+29) puts the sum in the binade whose double spacing is that, with
    the ties to even kept: C is an even multiple of it), and the sum - C is exact. A float
    conversion pair instead lets LLVM narrow later double arithmetic on the rounded value
    to float arithmetic, which is not always the same (through_odometry)."""
    if x == 0.0:
        return x
    _, ex = math.frexp(x)
    e = ex - 1  # 2^e <= |x| < 2^(e+1)
    if e < -126:
        e = -126  # float32's subnormals: the spacing of its lowest normal binade
    if e > 127:
        return math.inf
    c = math.ldexp(1.5, e + 29)
    r = (x + c) - c
    if r == 0.0:
        return math.copysign(0.0, x)
    if abs(r) >= TWO_128:
        return math.inf
    return r


@njit(cache=True)
def through_odometry_f32(px, py, pz, vx, vy, vz, ph, th, ps, p, q, r):
    """``through_odometry`` with the 13 ODOMETRY floats rounded to float32 on the way, as on
    the wire; status NOT_F32 when one is not finite or beyond float32 (the caller then
    takes struct's path, with its NaN payloads and its OverflowError)."""
    v = odometry_fields(px, py, pz, vx, vy, vz, ph, th, ps, p, q, r)
    z3 = (0.0, 0.0, 0.0)
    for x in v:
        if not math.isfinite(x) or math.isinf(f32(x)):
            return NOT_F32, z3, z3, z3, z3
    return state_fields(f32(v[0]), f32(v[1]), f32(v[2]), f32(v[3]), f32(v[4]), f32(v[5]), f32(v[6]),
                        f32(v[7]), f32(v[8]), f32(v[9]), f32(v[10]), f32(v[11]), f32(v[12]))
