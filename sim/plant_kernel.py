"""The plant's arithmetic (sim/plant.py's eq. 1-5, the motor lag, the mixer, the drag and the
attitude disturbance) as functions of floats and float64 arrays, compiled by numba.

This is the one implementation: QuadPlant.step runs ``rk4_period`` for a whole control
period, and the Python-side read-outs (Airframe.wrench_from_motors, Drag.force_flu_n,
QuadPlant.drag_force_zup_n, disturbance.zeta) call the same functions. Without numba (or
with NUMBA_DISABLE_JIT=1) the same code runs as plain Python, slower, with the same results.

numba compiles with ``cache=True``: the machine code is written next to this module (in
__pycache__, numba's business) on the first run and loaded on later starts. No fastmath:
every operation is IEEE in the order written, so the results are those of the same
expressions in CPython's float arithmetic (sin, cos, exp from the same libm).

Parameter vector ``prm`` (float64, ``N_PRM``), laid out by the P_* indices below; the state
vector ``s`` (float64, ``N_STATE``): the plant state x[0:12] (QuadPlant's docstring), the motor
thrusts at the start of the period [12:16] (N), the held motor command [16:20] (N) and, for
the compliant ground, each foot's friction anchor [20:28] (x, y, zup, m: where the foot's
tangential spring is relaxed).

The ground (prm[P_GROUND_ON]): 0 none; 1 rigid (after each substep a vehicle at or below the
ground is put on it at rest: z, velocity and body rates zeroed); 2 compliant (``contact_add``:
four feet, each a unilateral spring-damper normal force and a friction force, entering eq.
(1) and (5) as a force and a moment about the CG at every RK4 stage).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from contract.frames_kernel import rotation_zyx

P_MASS, P_G = 0, 1
P_W1 = 2            # 3: (Iy - Iz)/Ix, (Iz - Ix)/Iy, (Ix - Iy)/Iz
P_W3 = 5            # 3: 1/Ix, 1/Iy, 1/Iz
P_TAU_M = 8         # motor time constant, s (<= 0: the thrust is the command)
P_ARM_D, P_YAW_C = 9, 10   # the mixer: arm / sqrt(2), yaw moment per thrust
P_ZETA = 11         # zeta shape code (ZETA_CODES)
P_W2 = 12           # 3: the disturbance gain held over the period
P_DRAG_ON = 15      # 1.0: drag on
P_CD = 16           # 3: body drag c_Dx, c_Dy, c_Dz
P_KD, P_KZ, P_UREF, P_SCALES = 19, 20, 21, 22
P_WIND = 23         # 3: the air's velocity, zup
P_GROUND_ON, P_GROUND_Z = 26, 27   # 0 none, 1 rigid, 2 compliant; the ground's height, zup, m
P_GK, P_GC, P_MU = 28, 29, 30      # compliant: per-foot stiffness N/m, damping N s/m, friction coefficient
P_GSURF = 31                       # compliant: the surface's height (zup, m): P_GROUND_Z - the legs' height
P_LEGS = 32                        # 12: the four feet (x, y, z), FLU body, m, from the CG
P_GREACH = 44                      # compliant: the farthest foot's distance from the CG, m
N_PRM = 45
N_STATE = 28
S_ANCHOR = 20                      # 8: the feet's friction anchors (x, y), zup, m
GROUND_NONE, GROUND_RIGID, GROUND_COMPLIANT = 0.0, 1.0, 2.0

ZETA_CODES = {"none": 0, "eq37": 1}


@njit(cache=True)
def zeta(code, t_s):
    """eq. (37): (sin t, sin t, cos t) for code 1; zero otherwise."""
    if code == 1:
        s = math.sin(t_s)
        return s, s, math.cos(t_s)
    return 0.0, 0.0, 0.0


@njit(cache=True)
def mix(t1, t2, t3, t4, d, c):
    """Quad-X motor thrusts (PX4 order) -> (u, tau_x, tau_y, tau_z), FLU."""
    return (t1 + t2 + t3 + t4, d * (-t1 + t2 + t3 - t4), d * (-t1 + t2 - t3 + t4),
            c * (-t1 - t2 + t3 + t4))


@njit(cache=True)
def lagged(cmd, t0, a):
    """A motor's thrust after a fraction a = exp(-t / tau_m) of its lag: T_c + (T_0 - T_c) a."""
    return cmd + (t0 - cmd) * a


@njit(cache=True)
def drag_force_flu(vx, vy, vz, thrust_n, cdx, cdy, cdz, kd0, kz0, uref, scales):
    """The drag force, FLU, N, on the air-relative velocity (FLU, m/s) (plant.Drag)."""
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    s = math.sqrt(max(thrust_n, 0.0) / uref) if scales != 0.0 else 1.0
    kd, kz = s * kd0, s * kz0
    return -(speed * cdx + kd) * vx, -(speed * cdy + kd) * vy, -(speed * cdz + kz) * vz


@njit(cache=True)
def drag_force_zup(x, thrust_n, prm):
    """The drag force on state x (the air's velocity prm[P_WIND]), zup, N."""
    ph, th, ps = x[6], x[7], x[8]
    # R_zup_flu = Rz(psi) Ry(theta) Rx(phi); its third column is the thrust axis of (1).
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_zyx(ph, th, ps)
    va0 = x[3] - prm[P_WIND]
    va1 = x[4] - prm[P_WIND + 1]
    va2 = x[5] - prm[P_WIND + 2]
    vb0 = r00 * va0 + r10 * va1 + r20 * va2
    vb1 = r01 * va0 + r11 * va1 + r21 * va2
    vb2 = r02 * va0 + r12 * va1 + r22 * va2
    f0, f1, f2 = drag_force_flu(vb0, vb1, vb2, thrust_n, prm[P_CD], prm[P_CD + 1], prm[P_CD + 2],
                                prm[P_KD], prm[P_KZ], prm[P_UREF], prm[P_SCALES])
    return (r00 * f0 + r01 * f1 + r02 * f2, r10 * f0 + r11 * f1 + r12 * f2,
            r20 * f0 + r21 * f1 + r22 * f2)


@njit(cache=True)
def deriv(x, a, tx, ty, tz, d0, d1, d2, prm, out):
    """eq. (1)-(5) (+ the drag when prm[P_DRAG_ON]) at state x into out: a = u / m, tau FLU,
    d = w2 zeta(t)."""
    ph, th, ps, p, q, r = x[6], x[7], x[8], x[9], x[10], x[11]
    cph, sph = math.cos(ph), math.sin(ph)
    cth, sth = math.cos(th), math.sin(th)
    cps, sps = math.cos(ps), math.sin(ps)
    tth = sth / cth
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = a * (cph * sth * cps + sph * sps)
    out[4] = a * (cph * sth * sps - sph * cps)
    out[5] = a * cph * cth - prm[P_G]
    out[6] = p + sph * tth * q + cph * tth * r
    out[7] = cph * q - sph * r
    out[8] = (sph * q + cph * r) / cth
    out[9] = prm[P_W1] * q * r + d0 + prm[P_W3] * tx
    out[10] = prm[P_W1 + 1] * p * r + d1 + prm[P_W3 + 1] * ty
    out[11] = prm[P_W1 + 2] * p * q + d2 + prm[P_W3 + 2] * tz
    if prm[P_DRAG_ON] != 0.0:
        m = prm[P_MASS]
        f0, f1, f2 = drag_force_zup(x, a * m, prm)
        inv_m = 1.0 / m
        out[3] += f0 * inv_m
        out[4] += f1 * inv_m
        out[5] += f2 * inv_m


@njit(cache=True)
def _foot(x, prm, i, r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """Foot i of state x: its lever arm from the CG (zup, m), its position (zup, m) and its
    velocity (zup, m/s: the CG's plus the body rate's omega x lever arm)."""
    j = P_LEGS + 3 * i
    bx, by, bz = prm[j], prm[j + 1], prm[j + 2]
    ax = r00 * bx + r01 * by + r02 * bz
    ay = r10 * bx + r11 * by + r12 * bz
    az = r20 * bx + r21 * by + r22 * bz
    p, q, r = x[9], x[10], x[11]
    wx = r00 * p + r01 * q + r02 * r   # the body rate in zup
    wy = r10 * p + r11 * q + r12 * r
    wz = r20 * p + r21 * q + r22 * r
    return (ax, ay, az, x[0] + ax, x[1] + ay, x[2] + az,
            x[3] + wy * az - wz * ay, x[4] + wz * ax - wx * az, x[5] + wx * ay - wy * ax)


@njit(cache=True)
def _normal_force(pen, vz, k, c):
    """A foot's normal force (N, up): spring-damper on the penetration pen (m) and the foot's
    vertical velocity vz (zup, m/s), pushing only."""
    if pen <= 0.0:
        return 0.0
    return max(0.0, k * pen - c * vz)


@njit(cache=True)
def contact_add(x, s, prm, out):
    """The compliant ground's force and moment at state x, added to the derivative ``out``:
    per foot, a normal force N = max(0, k pen - c v_z) and a friction force from a spring
    and damper to the foot's anchor (s[S_ANCHOR:]), capped at mu N (Coulomb); the sum enters
    eq. (1) as F / m and eq. (5) as w3 (R^T sum(lever x F)), about the CG."""
    if x[2] - prm[P_GSURF] > prm[P_GREACH]:
        return  # no foot can reach the ground: in the air
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_zyx(x[6], x[7], x[8])
    k, c, mu, zs = prm[P_GK], prm[P_GC], prm[P_MU], prm[P_GSURF]
    fx = fy = fz = 0.0
    mx = my = mz = 0.0
    for i in range(4):
        ax, ay, az, px, py, pz, vx, vy, vz = _foot(x, prm, i, r00, r01, r02, r10, r11, r12, r20, r21, r22)
        n = _normal_force(zs - pz, vz, k, c)
        if n == 0.0:
            continue
        tx = -k * (px - s[S_ANCHOR + 2 * i]) - c * vx
        ty = -k * (py - s[S_ANCHOR + 2 * i + 1]) - c * vy
        tt = math.sqrt(tx * tx + ty * ty)
        lim = mu * n
        if tt > lim:
            sc = lim / tt
            tx *= sc
            ty *= sc
        fx += tx
        fy += ty
        fz += n
        mx += ay * n - az * ty
        my += az * tx - ax * n
        mz += ax * ty - ay * tx
    m = prm[P_MASS]
    out[3] += fx / m
    out[4] += fy / m
    out[5] += fz / m
    # the moment into the body (R^T), through w3 = I^-1 (5)
    out[9] += prm[P_W3] * (r00 * mx + r10 * my + r20 * mz)
    out[10] += prm[P_W3 + 1] * (r01 * mx + r11 * my + r21 * mz)
    out[11] += prm[P_W3 + 2] * (r02 * mx + r12 * my + r22 * mz)


@njit(cache=True)
def contact_settle(s, prm):
    """After a substep: each foot off the ground (or carrying no load) gets its anchor under
    it (its friction spring relaxed); a loaded foot whose spring pulls harder than mu N
    slides: its anchor is dragged to mu N / k behind it. Returns 1 if a foot touches the
    ground (penetrates it), else 0."""
    x = s[0:12]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_zyx(x[6], x[7], x[8])
    k, c, mu, zs = prm[P_GK], prm[P_GC], prm[P_MU], prm[P_GSURF]
    on = 0
    for i in range(4):
        ax, ay, az, px, py, pz, vx, vy, vz = _foot(x, prm, i, r00, r01, r02, r10, r11, r12, r20, r21, r22)
        if zs - pz > 0.0:
            on = 1
        n = _normal_force(zs - pz, vz, k, c)
        j = S_ANCHOR + 2 * i
        dx, dy = px - s[j], py - s[j + 1]
        d = math.sqrt(dx * dx + dy * dy)
        lim = mu * n / k
        if n == 0.0 or lim == 0.0:
            s[j], s[j + 1] = px, py
        elif d > lim:
            s[j], s[j + 1] = px - dx * (lim / d), py - dy * (lim / d)
    return on


@njit(cache=True)
def foot_clearance(x, prm):
    """The lowest foot's height above the compliant ground's surface (m; < 0: in it)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_zyx(x[6], x[7], x[8])
    low = math.inf
    for i in range(4):
        _, _, _, _, _, pz, _, _, _ = _foot(x, prm, i, r00, r01, r02, r10, r11, r12, r20, r21, r22)
        low = min(low, pz - prm[P_GSURF])
    return low


@njit(cache=True)
def contact_reset(s, prm):
    """Every foot's anchor under it (relaxed friction springs): a new state."""
    x = s[0:12]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_zyx(x[6], x[7], x[8])
    for i in range(4):
        _, _, _, px, py, _, _, _, _ = _foot(x, prm, i, r00, r01, r02, r10, r11, r12, r20, r21, r22)
        s[S_ANCHOR + 2 * i], s[S_ANCHOR + 2 * i + 1] = px, py


@njit(cache=True)
def rk4_period(s, prm, t_s, dt_s, substeps):
    """Advance s (N_STATE, in place) from t_s by dt_s in ``substeps`` RK4 steps, the motor
    command s[16:20] held. Returns the ground flag after the last substep (1 on the ground:
    rigid, resting on it; compliant, a foot in it; 0 in the air) or -1 without ground contact."""
    x = s[0:12]
    k1 = np.empty(12)
    k2 = np.empty(12)
    k3 = np.empty(12)
    k4 = np.empty(12)
    xt = np.empty(12)
    h = dt_s / substeps
    h2, h6 = 0.5 * h, h / 6.0
    tau_m = prm[P_TAU_M]
    lag = tau_m > 0.0
    a_mid = math.exp(-h2 / tau_m) if lag else 0.0
    a_end = math.exp(-h / tau_m) if lag else 0.0
    a_0 = math.exp(-0.0 / tau_m) if lag else 0.0
    dd, cc = prm[P_ARM_D], prm[P_YAW_C]
    m = prm[P_MASS]
    code = int(prm[P_ZETA])
    w20, w21, w22 = prm[P_W2], prm[P_W2 + 1], prm[P_W2 + 2]
    c1, c2, c3, c4 = s[16], s[17], s[18], s[19]
    ground = prm[P_GROUND_ON]
    soft = ground == GROUND_COMPLIANT
    on = -1
    for k in range(substeps):
        t0 = t_s + k * h
        (u0, tx0, ty0, tz0, um, txm, tym, tzm,
         ue, txe, tye, tze) = _substep_wrenches(s, c1, c2, c3, c4, lag, a_0, a_mid, a_end, dd, cc)
        z0, z1, z2 = zeta(code, t0)
        deriv(x, u0 / m, tx0, ty0, tz0, w20 * z0, w21 * z1, w22 * z2, prm, k1)
        if soft:
            contact_add(x, s, prm, k1)
        z0, z1, z2 = zeta(code, t0 + h2)  # k2 and k3 share the midpoint inputs
        dm0, dm1, dm2 = w20 * z0, w21 * z1, w22 * z2
        for i in range(12):
            xt[i] = x[i] + h2 * k1[i]
        deriv(xt, um / m, txm, tym, tzm, dm0, dm1, dm2, prm, k2)
        if soft:
            contact_add(xt, s, prm, k2)
        for i in range(12):
            xt[i] = x[i] + h2 * k2[i]
        deriv(xt, um / m, txm, tym, tzm, dm0, dm1, dm2, prm, k3)
        if soft:
            contact_add(xt, s, prm, k3)
        for i in range(12):
            xt[i] = x[i] + h * k3[i]
        z0, z1, z2 = zeta(code, t0 + h)
        deriv(xt, ue / m, txe, tye, tze, w20 * z0, w21 * z1, w22 * z2, prm, k4)
        if soft:
            contact_add(xt, s, prm, k4)
        for i in range(12):
            x[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        if soft:
            on = contact_settle(s, prm)
        elif ground != GROUND_NONE:
            on = _rest_on_rigid_ground(x, prm[P_GROUND_Z])
    return on


@njit(cache=True)
def _substep_wrenches(s, c1, c2, c3, c4, lag, a_0, a_mid, a_end, dd, cc):
    """The wrench (u, tau) at an RK4 substep's start, midpoint and end from the motor command
    c1..c4 through the motor lag (its states s[12:16] advanced to the end), or held without one."""
    if lag:
        m1, m2, m3, m4 = s[12], s[13], s[14], s[15]
        u0, tx0, ty0, tz0 = mix(lagged(c1, m1, a_0), lagged(c2, m2, a_0), lagged(c3, m3, a_0),
                                lagged(c4, m4, a_0), dd, cc)
        e1, e2, e3, e4 = (lagged(c1, m1, a_mid), lagged(c2, m2, a_mid),
                          lagged(c3, m3, a_mid), lagged(c4, m4, a_mid))
        um, txm, tym, tzm = mix(e1, e2, e3, e4, dd, cc)
        e1, e2, e3, e4 = (lagged(c1, m1, a_end), lagged(c2, m2, a_end),
                          lagged(c3, m3, a_end), lagged(c4, m4, a_end))
        ue, txe, tye, tze = mix(e1, e2, e3, e4, dd, cc)
        s[12], s[13], s[14], s[15] = e1, e2, e3, e4
        return u0, tx0, ty0, tz0, um, txm, tym, tzm, ue, txe, tye, tze
    u0, tx0, ty0, tz0 = mix(c1, c2, c3, c4, dd, cc)
    s[12], s[13], s[14], s[15] = c1, c2, c3, c4
    return u0, tx0, ty0, tz0, u0, tx0, ty0, tz0, u0, tx0, ty0, tz0


@njit(cache=True)
def _rest_on_rigid_ground(x, zg):
    """At or below the rigid ground at height zg the vehicle rests on it, no motion, no
    rotation rate: 1; above it 0."""
    if x[2] > zg:
        return 0
    x[2] = zg
    x[3] = 0.0
    x[4] = 0.0
    x[5] = 0.0
    x[9] = 0.0
    x[10] = 0.0
    x[11] = 0.0
    return 1


@njit(cache=True)
def rk4_period_io(s, prm, x, motor_thrust_n, held_cmd_n, t_s, dt_s, substeps):
    """``rk4_period`` from the plant state x (12), the motor thrusts and the held command
    (4 each, tuples) written into s; returns (ground flag, x, motor thrusts) after the period."""
    # unrolled: a tuple of mixed ints and floats has no dynamic indexing
    s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11] = x
    s[12], s[13], s[14], s[15] = motor_thrust_n
    s[16], s[17], s[18], s[19] = held_cmd_n
    on = rk4_period(s, prm, t_s, dt_s, substeps)
    return (on, (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11]),
            (s[12], s[13], s[14], s[15]))
