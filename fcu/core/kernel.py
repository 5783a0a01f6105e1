"""The flight core's arithmetic (the paper reference, eq. 9/19, Theorem 1, the angle loop,
Theorem 2, the inertia identifier and the system-identification sweep, the ASMC baseline,
the mixer, the lag compensator and the cascade of FlightCore)
as functions of floats and float64 arrays, compiled by numba. sim/plant_kernel.py is the
pattern.

This is the one implementation: the law classes (position.py, thrust.py, attitude.py,
baselines.py, mixer.py, trajectory.py) own their state and parameters in small float64
arrays laid out below and call these functions; FlightCore binds the laws' arrays to views
of one state and one parameter buffer and runs a whole control period in one call
(``core_step``). Without numba (or with NUMBA_DISABLE_JIT=1) the same code runs as plain
Python, slower, with the same results.

numba compiles with ``cache=True`` (the machine code goes to __pycache__, numba's business).
No fastmath: every operation is IEEE in the order the Python laws wrote it, so the results
are those of CPython's float arithmetic, bit for bit. Three places need care for that:
``_max``/``_min`` keep CPython's min/max semantics (the first argument wins a tie, so a
signed zero comes out as CPython's); ``py_hypot`` is CPython's math.hypot (its own
correctly-rounded vector_norm, not libm's hypot); and a power with the constant exponent
2.0 or 0.5 is taken with the exponent read from an array (``P2``/``PHALF`` slots), because
LLVM rewrites pow(x, 2.0) as x * x and pow(x, 0.5) as sqrt(x), which differ from libm's
pow in the last bit now and then.
"""

from __future__ import annotations

import math

from numba import njit

from contract.frames_kernel import rotation_zyx

# --- layout of the state buffer x (float64) -------------------------------------------------
# thrust law (AdaptiveThrust, FixedMassThrust, SlidingModeThrust): m_hat, at_bound (ASMC:
# its switching gain k_hat), frozen
X_T, N_XT = 0, 3
# rate law (AdaptiveRateLaw, SlidingModeRateLaw): w1_hat, w2_hat, w3_hat (3 each), the w3
# bound flags (ASMC: its k_hat), frozen
X_R, N_XR = 3, 13
# angle loop: previous eta2_d (3) + set flag, previous eta2_d' (3) + flag, the filtered
# nu2_d' (3), previous nu2_d (3) + flag
X_A, N_XA = 16, 15
# position loop: the integral (3)
X_P, N_XP = 31, 3
# lag compensator: model (4) + set flag, saturation (yaw_scale, thrust_shift_n,
# roll_pitch_scale, saturated)
X_L, N_XL = 34, 9
# the cascade (FlightCore)
C_REF = 43      # 18: the reference sample: pos, vel, acc, jerk, snap (3 each), yaw, yaw', yaw''
N_REF = 18
C_TGT = 61      # 12: the attitude target of the last outer update: eta2_d, eta2_d', eta2_d'', U
C_ITGT = 73     # 12: the target as the inner loop saw it
C_THRUST = 85
C_TORQUE = 86   # 3
C_RATE_D = 89   # 3
C_MOTORS = 92   # 4: the mixer's (and lag compensator's) output, before the delay line
C_SAT = 96      # 4: the mixer's Saturation: yaw_scale, thrust_shift_n, roll_pitch_scale, saturated
C_SATURATED = 100
C_FB_H = 101    # 2: U_h - a_d,h of the last outer update (drag model)
C_OUT = 103     # 4: the command as sent (after the delay line)
C_TOP_VZ0 = 107
C_OVERLOADED = 108
C_SHELL_FROZEN = 109
# the rate law's inertia identifier (attitude.InertiaIdentifier), per axis p, q, r 8 slots
# (ID_*: the filters of the angular rate and of the modelled torque, the RLS gain P, the
# excitation measure), then the motor model (4), its set flag, the gate flags (3), the
# filter coefficients for the dt they were computed for (dt + 5) and the start of the sweep
# the fit last started on (s)
X_ID, N_XID = 110, 39
ID_W_HP, ID_W_L1, ID_W_L2, ID_T_HP, ID_T_L1, ID_T_L2, ID_P, ID_E = 0, 1, 2, 3, 4, 5, 6, 7
ID_MOTORS, ID_SET, ID_GATE, ID_DT, ID_SWEEP = 24, 28, 29, 32, 38
C_DELAY = 149   # 4 (delay_steps + 1): the delay line's ring
N_X0 = 149

# --- the integer state ti (int64) -------------------------------------------------------------
I_STARTED, I_NEXT_OUTER, I_NEXT_INNER = 0, 1, 2
I_HAS_LAST_OUTER, I_LAST_OUTER, I_HAS_LAST_INNER, I_LAST_INNER = 3, 4, 5, 6
I_NOW, I_HAS_TOP, I_TOP_SINCE, I_DELAY_LEN, I_DELAY_HEAD = 7, 8, 9, 10, 11
I_HAS_REF, I_HAS_ITGT = 12, 13
I_INNER_PERIOD, I_OUTER_PERIOD, I_DELAY_STEPS = 14, 15, 16
N_I = 17

# --- layout of the parameter buffer p (float64) ---------------------------------------------
# thrust law, 12: kind (THRUST_*), then
#   adaptive/fixed: g, k_a, k_b, gamma, P_m12, P_m22, adaptive, bounds on, low, high
#   ASMC: g, lambda_z, k_z, (unused), gamma_z, boundary layer, m0
P_T, N_PT = 0, 12
THRUST_ADAPTIVE, THRUST_ASMC = 0.0, 2.0
# rate law, 24: kind (RATE_*), then
#   adaptive: K (3), Gamma1 (3), Gamma2 (3), Gamma3 (3), adaptive, use_disturbance, bounds on,
#   w3 low (3), w3 high (3)
#   ASMC: K (3), gamma (3), boundary layer, inertia (3), w1 nominal (3)
P_R, N_PR = 12, 24
RATE_ADAPTIVE, RATE_ASMC = 0.0, 2.0
# angle loop, 6: K_eta (3), difference, filtered, derivative filter (Hz)
P_A, N_PA = 36, 6
# position loop, 14: K_P (3), K_D (3), integral on, K_I (3), integral max, tilt on, tilt max, g
P_P, N_PP = 42, 14
# lag compensator, 8: tau_c, limit on, T_max, boost on, boost max, mixer on, d, c
P_L, N_PL = 56, 8
# the cascade
P_D, P_C = 64, 65          # the mixer: arm / sqrt(2), yaw moment per thrust
P_G = 66
P_MAX_ON, P_MAX_N = 67, 68
P_MASS_FLOOR, P_WEIGHT_NOM = 69, 70
P_DRAG_ON, P_DRAG_KD, P_DRAG_KZ = 71, 72, 73
P_EXTRAPOLATE, P_ZETA, P_REF_KIND, P_LAG_ON = 74, 75, 76, 77
P_TRAJ, N_PTRAJ = 78, 8    # PaperTrajectory's 7 fields, then 2.0 (P2 below)
P_HALF = 86                # 0.5, for pow (module docstring)
# inertia identifier, 10: on, motor model tau (s), low-pass (Hz), high-pass (Hz), memory (s),
# excitation threshold (rad/s^2), excitation window (s), P max, P initial, sweep only
P_ID, N_PID = 87, 10
# system-identification sweep (attitude.sweep_sample), 10: on, axis (0 p, 1 q, 2 r),
# magnitude (rad/s), w_start, w_stop (rad/s), fade in (s), dwell at w_start (s), record (s),
# fade out (s), start (s)
P_SID, N_PSID = 97, 10
N_P = 107
REF_PYTHON, REF_PAPER = 0.0, 1.0
TRAJ_P2 = 7                # in a trajectory parameter vector: 2.0, for pow

RAISE_HOVER_FRACTION = 0.5  # fcu.flight's (the mixer's raise limit as a fraction of m_hat g)
OVERLOAD_HOLD_S = 0.25  # the collective held at the top this long without climbing: overloaded
MIN_TILT_COS = 0.2


@njit(cache=True)
def _max(a, b):
    """CPython's max(a, b): b only if it is greater."""
    return b if b > a else a


@njit(cache=True)
def _min(a, b):
    """CPython's min(a, b): b only if it is less."""
    return b if b < a else a


@njit(cache=True)
def wrap_pi(angle_rad):
    """contract.frames.wrap_pi: to [-pi, pi) (numba's float % is CPython's)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def _two_prod(x, y):
    """x * y and its rounding error, exactly (Dekker)."""
    p = x * y
    t = 134217729.0 * x
    xh = t - (t - x)
    xl = x - xh
    t = 134217729.0 * y
    yh = t - (t - y)
    yl = y - yh
    return p, ((xh * yh - p) + xh * yl + xl * yh) + xl * yl


@njit(cache=True)
def py_hypot(x, y):
    """CPython's math.hypot(x, y) (Modules/mathmodule.c vector_norm), bit for bit."""
    a, b = abs(x), abs(y)
    mx = 0.0
    if a > mx:
        mx = a
    if b > mx:
        mx = b
    if math.isinf(mx):
        return mx
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if mx == 0.0:
        return mx
    _, e = math.frexp(mx)
    if e < -1023:
        dbl_min = 2.2250738585072014e-308
        return dbl_min * py_hypot(a / dbl_min, b / dbl_min)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (a, b):
        v = v * scale
        hi, lo = _two_prod(v, v)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_prod(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    r = csum - 1.0 + (frac1 + frac2)
    h += r / (2.0 * h)
    return h / scale


# --- the paper reference (trajectory.PaperTrajectory) ----------------------------------------

@njit(cache=True)
def _compose(f0, f1, f2, f3, f4, g1, g2, g3, g4):
    """Derivatives 0..4 of f(g(t)) (Faa di Bruno to fourth order)."""
    return (
        f0,
        f1 * g1,
        f2 * g1 * g1 + f1 * g2,
        f3 * g1**3.0 + 3.0 * f2 * g1 * g2 + f1 * g3,
        f4 * g1**4.0 + 6.0 * f3 * g1 * g1 * g2 + f2 * (3.0 * g2 * g2 + 4.0 * g1 * g3) + f1 * g4,
    )


@njit(cache=True)
def paper_sample(tp, t, out):
    """PaperTrajectory.sample into out (N_REF, the C_REF layout). tp: radius, phase rate,
    ramp tau, z amplitude, z half period, yaw amplitude, yaw frequency, 2.0."""
    two = tp[TRAJ_P2]
    a, w, tau = tp[0], tp[1], tp[2]
    e = math.exp(-t / tau)
    one = 1.0 - e
    p0 = w * (t - 3.0 * tau * one + 1.5 * tau * (1.0 - e * e) - tau / 3.0 * (1.0 - e**3.0))
    p1 = w * one**3.0
    p2 = w * 3.0 * one * one * e / tau
    p3 = w * 3.0 * e * one * (3.0 * e - 1.0) / tau**two
    p4 = w * 3.0 * e * (9.0 * e * e - 8.0 * e + 1.0) / tau**3.0
    c, s = math.cos(p0), math.sin(p0)
    x0, x1, x2, x3, x4 = _compose(a * (1.0 - c), a * s, a * c, -a * s, -a * c, p1, p2, p3, p4)
    y0, y1, y2, y3, y4 = _compose(a * s, a * c, -a * s, -a * c, a * s, p1, p2, p3, p4)
    wz = math.pi / tp[4]
    cz, sz = math.cos(wz * t), math.sin(wz * t)
    A = tp[3]
    wy = tp[6]
    cy, sy = math.cos(wy * t), math.sin(wy * t)
    B = tp[5]
    out[0], out[1], out[2] = x0, y0, A * (1.0 - cz)
    out[3], out[4], out[5] = x1, y1, A * wz * sz
    out[6], out[7], out[8] = x2, y2, A * wz**two * cz
    out[9], out[10], out[11] = x3, y3, -A * wz**3.0 * sz
    out[12], out[13], out[14] = x4, y4, -A * wz**4.0 * cz
    out[15] = B * (1.0 - cy)
    out[16] = B * wy * sy
    out[17] = B * wy * wy * cy


# --- thrust laws -------------------------------------------------------------------------------

@njit(cache=True)
def _switch(s, width):
    if width > 0.0:
        return _max(-1.0, _min(1.0, s / width))
    return math.copysign(1.0, s) if s != 0.0 else 0.0


@njit(cache=True)
def thrust_update(s, p, e_z, e_vz, acc_d_z, tilt_cos, dt, drag_z):
    """One period of the thrust law in s (N_XT) with parameters p (N_PT): Theorem 1
    (eq. 24, an Euler step of eq. 25; thrust.AdaptiveThrust), or the ASMC altitude law
    (baselines.SlidingModeThrust; drag_z unused). Returns u (N)."""
    g = p[1]
    if p[0] == THRUST_ASMC:
        lam, kz, gz, bl, m0 = p[2], p[3], p[5], p[6], p[7]
        sv = e_vz + lam * e_z
        a = g + acc_d_z - lam * e_vz - kz * sv
        a -= s[1] * _switch(sv, bl)
        if s[2] == 0.0:
            s[1] += gz * abs(sv) * dt
        return m0 * a / _max(tilt_cos, MIN_TILT_COS)
    c = _max(tilt_cos, MIN_TILT_COS)
    feed = g + acc_d_z
    u = -p[2] * e_z - p[3] * e_vz + s[0] * feed / c
    if drag_z != 0.0:
        u -= drag_z / c
    if p[7] != 0.0 and s[2] == 0.0:
        dm = -p[4] * feed * (p[5] * e_z + p[6] * e_vz)
        m = s[0] + dm * dt
        s[1] = 0.0
        if p[8] != 0.0:
            if m < p[9]:
                m = p[9]
                s[1] = 1.0
            elif m > p[10]:
                m = p[10]
                s[1] = 1.0
        s[0] = m
    return u


@njit(cache=True)
def drag_force_z(kd, kz, ph, th, ps, fb0, fb1, vz, mass_est_kg, thrust_n, weight_nominal_n, half):
    """The vertical (zup) rotor drag the airframe's identified model predicts, N (an option,
    ``ThrustGains.drag_kd_n_per_mps``); R = R_zup_flu from the ZYX Euler angles.

    Lumped rotor drag (RotorPy's, the Faessler et al. 2018 linear model): F = -s R diag(k_d,
    k_d, k_z) R^T v_a, s = sqrt(u / weight_nominal) (rotor speed ~ sqrt(thrust)). The fcu does
    not know the wind, so the air-relative velocity is estimated: its vertical part is the
    vehicle's (the mean vertical wind is zero), its horizontal part is what the in-plane drag
    must be to need the outer loop's feedback fb = U_h - a_d,h: m_hat fb = -F_h = s k_d v_a,h
    (with integral action, fb is its steady part: minus the integral's state).
    The vertical part of F is what m_hat absorbed otherwise: the axial inflow of a rotor tilted
    into the wind or climbing (k_z), and the tilted in-plane drag (k_d).
    """
    s = (_max(thrust_n, 0.0) / weight_nominal_n) ** half
    if s <= 0.0:
        return 0.0
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_zyx(ph, th, ps)
    k = mass_est_kg / (s * kd)
    va0, va1, va2 = k * fb0, k * fb1, vz
    vb0 = r00 * va0 + r10 * va1 + r20 * va2
    vb1 = r01 * va0 + r11 * va1 + r21 * va2
    vb2 = r02 * va0 + r12 * va1 + r22 * va2
    f0, f1, f2 = -s * kd * vb0, -s * kd * vb1, -s * kz * vb2
    return r20 * f0 + r21 * f1 + r22 * f2


# --- position loop (eq. 9, eq. 19) -----------------------------------------------------------

@njit(cache=True)
def attitude_from_accel(U1, U2, U3, dU1, dU2, dU3, ddU1, ddU2, ddU3, psi, dpsi, ddpsi, g):
    """eq. (19) and its first two derivatives (position.attitude_from_accel)."""
    cps, sps = math.cos(psi), math.sin(psi)
    a = U1 * cps + U2 * sps
    b = U1 * sps - U2 * cps
    c = U3 + g
    c_floor = 0.1 * g
    if c < c_floor:
        c, dc, ddc = c_floor, 0.0, 0.0
    else:
        dc, ddc = dU3, ddU3
    da = dU1 * cps + dU2 * sps - dpsi * b
    db = dU1 * sps - dU2 * cps + dpsi * a
    dda = (ddU1 * cps + ddU2 * sps + dpsi * (-dU1 * sps + dU2 * cps)) - ddpsi * b - dpsi * db
    ddb = (ddU1 * sps - ddU2 * cps + dpsi * (dU1 * cps + dU2 * sps)) + ddpsi * a + dpsi * da
    r2 = a * a + c * c
    num = da * c - a * dc
    theta = math.atan2(a, c)
    dtheta = num / r2
    dnum = dda * c - a * ddc
    ddtheta = (dnum * r2 - num * 2.0 * (a * da + c * dc)) / (r2 * r2)
    n = math.sqrt(a * a + b * b + c * c)
    dn = (a * da + b * db + c * dc) / n
    ddn = (da * da + a * dda + db * db + b * ddb + dc * dc + c * ddc - dn * dn) / n
    s = b / n
    ds = (db - s * dn) / n
    dds = (ddb - 2.0 * ds * dn - s * ddn) / n
    k = _max(1e-12, 1.0 - s * s)
    phi = math.asin(_max(-1.0, _min(1.0, s)))
    dphi = ds / math.sqrt(k)
    ddphi = (dds * k + s * ds * ds) / k**1.5
    return phi, theta, psi, dphi, dtheta, dpsi, ddphi, ddtheta, ddpsi


@njit(cache=True)
def limit_tilt(U0, U1, U2, dU0, dU1, dU2, ddU0, ddU1, ddU2, tilt_max_rad, g):
    """position.limit_tilt: U (and dU, ddU) with its horizontal part scaled to tilt at most
    tilt_max_rad."""
    c = _max(U2 + g, 0.1 * g)
    dc = dU2 if U2 + g > 0.1 * g else 0.0
    h = py_hypot(U0, U1)
    tan_t = math.tan(tilt_max_rad)
    L = c * tan_t
    if h <= L:
        return U0, U1, U2, dU0, dU1, dU2, ddU0, ddU1, ddU2
    k = L / h
    dh = (U0 * dU0 + U1 * dU1) / h
    dk = (dc * tan_t - k * dh) / h
    return k * U0, k * U1, U2, k * dU0 + dk * U0, k * dU1 + dk * U1, dU2, k * ddU0, k * ddU1, ddU2


@njit(cache=True)
def extrapolate(e0, e1, e2, d0, d1, d2, dd0, dd1, dd2, dt_s):
    """position.extrapolate: angles and rates dt_s later along the second-order expansion."""
    h = 0.5 * dt_s * dt_s
    return (e0 + d0 * dt_s + dd0 * h, e1 + d1 * dt_s + dd1 * h, e2 + d2 * dt_s + dd2 * h,
            d0 + dd0 * dt_s, d1 + dd1 * dt_s, d2 + dd2 * dt_s)


@njit(cache=True)
def zeta_eq37(t_s):
    """The known disturbance shape of eq. (37): (sin t, sin t, cos t)."""
    s = math.sin(t_s)
    return s, s, math.cos(t_s)


@njit(cache=True)
def _pd_axis(kp, kd, pos, vel, acc, jerk, p_d, v_d, a_d, j_d, s_d):
    """One axis of eq. (9) and its chain-rule derivatives (U, U', U'')."""
    ep = pos - p_d
    ev = vel - v_d
    ea = acc - a_d
    return a_d - kd * ev - kp * ep, j_d - kd * ea - kp * ev, s_d - kd * (jerk - j_d) - kp * ea


@njit(cache=True)
def position_update(s, p, pos, vel, acc, jerk, ref, dt, integrate, out):
    """PositionLoop.update_parts into out (12: eta2_d, eta2_d', eta2_d'', U); s (N_XP) the
    integral, p (N_PP), ref the reference sample (N_REF); pos, vel, acc, jerk 3-tuples."""
    px, py, pz = pos
    vx, vy, vz = vel
    ax, ay, az = acc
    jx, jy, jz = jerk
    if p[6] != 0.0 and integrate:
        lim = p[10]
        s[0] = _min(_max(s[0] + p[7] * (px - ref[0]) * dt, -lim), lim)
        s[1] = _min(_max(s[1] + p[8] * (py - ref[1]) * dt, -lim), lim)
        s[2] = _min(_max(s[2] + p[9] * (pz - ref[2]) * dt, -lim), lim)
    U0, dU0, ddU0 = _pd_axis(p[0], p[3], px, vx, ax, jx, ref[0], ref[3], ref[6], ref[9], ref[12])
    U1, dU1, ddU1 = _pd_axis(p[1], p[4], py, vy, ay, jy, ref[1], ref[4], ref[7], ref[10], ref[13])
    U2, dU2, ddU2 = _pd_axis(p[2], p[5], pz, vz, az, jz, ref[2], ref[5], ref[8], ref[11], ref[14])
    if p[6] != 0.0:
        U0 -= s[0]
        U1 -= s[1]
        U2 -= s[2]
    g = p[13]
    if p[11] != 0.0:
        U0, U1, U2, dU0, dU1, dU2, ddU0, ddU1, ddU2 = limit_tilt(U0, U1, U2, dU0, dU1, dU2, ddU0, ddU1,
                                                                   ddU2, p[12], g)
    (out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7], out[8]) = attitude_from_accel(
        U0, U1, U2, dU0, dU1, dU2, ddU0, ddU1, ddU2, ref[15], ref[16], ref[17], g)
    out[9], out[10], out[11] = U0, U1, U2


# --- angle loop and rate laws -------------------------------------------------------------------

@njit(cache=True)
def angle_update(s, p, ph, th, ps, rp, rq, rr, ed0, ed1, ed2, ted0, ted1, ted2, tdd0, tdd1, tdd2, dt):
    """AngleLoop.update_parts: returns (nu2_d, nu2_d') as 6 floats; s (N_XA), p (N_PA)."""
    k0, k1, k2 = p[0], p[1], p[2]
    cph, sph, cth, sth = math.cos(ph), math.sin(ph), math.cos(th), math.sin(th)
    e0, e1, e2 = ph - ed0, th - ed1, wrap_pi(ps - ed2)
    if p[3] != 0.0:  # "difference": eta2_d', eta2_d'' by backward differences of eta2_d
        if s[3] == 0.0:
            d0, d1, d2, dd0, dd1, dd2 = ted0, ted1, ted2, tdd0, tdd1, tdd2
        else:
            d0, d1, d2 = (ed0 - s[0]) / dt, (ed1 - s[1]) / dt, wrap_pi(ed2 - s[2]) / dt
            if s[7] == 0.0:
                dd0, dd1, dd2 = tdd0, tdd1, tdd2
            else:
                dd0, dd1, dd2 = (d0 - s[4]) / dt, (d1 - s[5]) / dt, (d2 - s[6]) / dt
            s[4], s[5], s[6], s[7] = d0, d1, d2, 1.0
        s[0], s[1], s[2], s[3] = ed0, ed1, ed2, 1.0
    else:
        d0, d1, d2, dd0, dd1, dd2 = ted0, ted1, ted2, tdd0, tdd1, tdd2
    h0, h1, h2 = d0 - k0 * e0, d1 - k1 * e1, d2 - k2 * e2
    n0 = h0 - sth * h2
    n1 = cph * h1 + sph * cth * h2
    n2 = -sph * h1 + cph * cth * h2
    if p[4] != 0.0:  # "filtered": nu2_d' a low-passed difference of nu2_d
        if s[14] == 0.0:
            s[11], s[12], s[13], s[14] = n0, n1, n2, 1.0
            return n0, n1, n2, s[8], s[9], s[10]
        alpha = dt / (dt + 1.0 / (2.0 * math.pi * p[5]))
        f0 = s[8] + alpha * ((n0 - s[11]) / dt - s[8])
        f1 = s[9] + alpha * ((n1 - s[12]) / dt - s[9])
        f2 = s[10] + alpha * ((n2 - s[13]) / dt - s[10])
        s[8], s[9], s[10] = f0, f1, f2
        s[11], s[12], s[13] = n0, n1, n2
        return n0, n1, n2, f0, f1, f2
    tth = sth / cth
    dph = rp + sph * tth * rq + cph * tth * rr
    dth = cph * rq - sph * rr
    dps = (sph * rq + cph * rr) / cth
    hd0 = dd0 - k0 * (dph - d0)
    hd1 = dd1 - k1 * (dth - d1)
    hd2 = dd2 - k2 * (dps - d2)
    return (n0, n1, n2,
            -cth * dth * h2 + hd0 - sth * hd2,
            -sph * dph * h1 + (cph * dph * cth - sph * sth * dth) * h2 + cph * hd1 + sph * cth * hd2,
            -cph * dph * h1 + (-sph * dph * cth - cph * sth * dth) * h2 - sph * hd1 + cph * cth * hd2)


@njit(cache=True)
def rate_update(s, p, rp, rq, rr, nd0, nd1, nd2, ndd0, ndd1, ndd2, z0, z1, z2, dt):
    """One period of the rate law in s (N_XR), p (N_PR): Theorem 2 (eq. 32, an Euler step of
    eq. 33; attitude.AdaptiveRateLaw) or the ASMC attitude law (baselines.SlidingModeRateLaw).
    Returns tau (FLU, N m)."""
    f0, f1, f2 = rq * rr, rp * rr, rp * rq
    e0, e1, e2 = rp - nd0, rq - nd1, rr - nd2
    if p[0] == RATE_ASMC:
        bl = p[7]
        s0 = e0
        a0 = -p[11] * f0 + ndd0 - p[1] * s0
        a0 -= s[9] * _switch(s0, bl)
        if s[12] == 0.0:
            s[9] += p[4] * abs(s0) * dt
        s1 = e1
        a1 = -p[12] * f1 + ndd1 - p[2] * s1
        a1 -= s[10] * _switch(s1, bl)
        if s[12] == 0.0:
            s[10] += p[5] * abs(s1) * dt
        s2 = e2
        a2 = -p[13] * f2 + ndd2 - p[3] * s2
        a2 -= s[11] * _switch(s2, bl)
        if s[12] == 0.0:
            s[11] += p[6] * abs(s2) * dt
        return p[8] * a0, p[9] * a1, p[10] * a2
    v0 = p[1] * e0 + s[0] * f0 + s[3] * z0 - ndd0
    v1 = p[2] * e1 + s[1] * f1 + s[4] * z1 - ndd1
    v2 = p[3] * e2 + s[2] * f2 + s[5] * z2 - ndd2
    tau0, tau1, tau2 = -s[6] * v0, -s[7] * v1, -s[8] * v2
    if p[13] != 0.0 and s[12] == 0.0:
        f = (f0, f1, f2)
        e = (e0, e1, e2)
        v = (v0, v1, v2)
        z = (z0, z1, z2)
        for i in range(3):
            s[i] += p[4 + i] * f[i] * e[i] * dt
            if p[14] != 0.0:
                s[3 + i] += p[7 + i] * z[i] * e[i] * dt
            w = s[6 + i] + p[10 + i] * e[i] * v[i] * dt
            bound = 0.0
            if p[15] != 0.0:
                if w < p[16 + i]:
                    w, bound = p[16 + i], 1.0
                elif w > p[19 + i]:
                    w, bound = p[19 + i], 1.0
            s[6 + i] = w
            s[9 + i] = bound
    return tau0, tau1, tau2


@njit(cache=True)
def sweep_sample(q, t_s):
    """The system-identification sweep at sim time t_s and its derivative (rad/s, rad/s^2):
    ArduPilot's SYSTEMID waveform (ArduCopter mode_systemid.cpp, AP_Math chirp): a sine
    that dwells two cycles at w_start, then sweeps exponentially to w_stop by the end of
    the record, in a raised-cosine window that fades in and out. q: the P_SID block."""
    t = t_s - q[9]
    rec = q[7]
    if t <= 0.0 or t > rec:
        return 0.0, 0.0
    mag, w0, w1, t_in, t_c, t_out = q[2], q[3], q[4], q[5], q[6], q[8]
    if t <= t_in:
        win = 0.5 - 0.5 * math.cos(math.pi * t / t_in)
        dwin = 0.5 * math.pi / t_in * math.sin(math.pi * t / t_in)
    elif t <= rec - t_out:
        win, dwin = 1.0, 0.0
    else:
        a = math.pi * (t - (rec - t_out)) / t_out + math.pi
        win = 0.5 - 0.5 * math.cos(a)
        dwin = 0.5 * math.pi / t_out * math.sin(a)
    if t <= t_c:
        ph, w = w0 * t - w0 * t_c, w0
    elif w1 == w0:
        ph, w = w0 * t, w0
    else:
        b = math.log(w1 / w0)
        g = math.exp(b * (t - t_c) / (rec - t_c))
        ph, w = w0 * (rec - t_c) / b * (g - 1.0), w0 * g
    sn, cs = math.sin(ph), math.cos(ph)
    return mag * win * sn, mag * (dwin * sn + win * w * cs)


@njit(cache=True)
def inertia_id_update(s, q, w3, pr, sid, rp, rq, rr, motors, d, c, frozen, t_s, dt):
    """One period of the inertia identifier (attitude.InertiaIdentifier) in s (N_XID), q (the
    P_ID block): a recursive least-squares fit per axis of I (filtered angular acceleration)
    = (filtered modelled torque), written into w3 (the rate law's w3_hat, projected to its
    bounds as the rate law does with pr, the P_R block); sid is the P_SID block.

    The torque is modelled from the motor commands as sent (``motors``, applied since the
    last period) through a first-order motor model; the body rates and the torque go
    through the same band-pass (a first-order high-pass, then two first-order low-passes),
    so neither is differentiated unfiltered and constant torques (trim, a CG offset) drop
    out. The fit runs only while the excitation (a low-pass of the filtered acceleration's
    square) exceeds its threshold, with ``sweep only`` while a sweep runs on the axis (the
    excitation then comes from outside the loop), and the shell has not frozen adaptation;
    it forgets old data with the memory time constant while it runs."""
    if s[ID_SET] == 0.0:
        for j in range(4):
            s[ID_MOTORS + j] = motors[j]
    if s[ID_DT] != dt:  # the coefficients for this period (the same dt period after period)
        s[ID_DT] = dt
        s[ID_DT + 1] = 1.0 - math.exp(-dt / q[1])
        s[ID_DT + 2] = 1.0 - math.exp(-2.0 * math.pi * q[2] * dt)
        s[ID_DT + 3] = 1.0 - math.exp(-2.0 * math.pi * q[3] * dt)
        s[ID_DT + 4] = math.exp(-dt / q[4])
        s[ID_DT + 5] = 1.0 - math.exp(-dt / q[6])
    am, a_lp, a_hp, rho, a_e = s[ID_DT + 1], s[ID_DT + 2], s[ID_DT + 3], s[ID_DT + 4], s[ID_DT + 5]
    for j in range(4):
        s[ID_MOTORS + j] += (motors[j] - s[ID_MOTORS + j]) * am
    m = s[ID_MOTORS:ID_MOTORS + 4]
    _, t0, t1, t2 = wrench(d, c, m[0], m[1], m[2], m[3])
    rates = (rp, rq, rr)
    torques = (t0, t1, t2)
    if s[ID_SET] == 0.0:  # the first period: each filter from the present
        for i in range(3):
            b = 8 * i
            s[b + ID_W_HP], s[b + ID_T_HP] = rates[i], torques[i]
            s[b + ID_P] = q[8]
        s[ID_SET] = 1.0
    e_min = q[5] * q[5]
    p_max = q[7]
    swept = -1.0  # the axis a sweep runs on now
    if sid[0] != 0.0 and 0.0 < t_s - sid[9] <= sid[7]:
        swept = sid[1]
        if q[9] != 0.0 and s[ID_SWEEP] != sid[9]:  # a new sweep, a new experiment: the fit's gain restarts
            s[ID_SWEEP] = sid[9]
            for i in range(3):
                s[8 * i + ID_P] = q[8]
    for i in range(3):
        b = 8 * i
        s[b + ID_W_HP] += (rates[i] - s[b + ID_W_HP]) * a_hp
        s[b + ID_W_L1] += (rates[i] - s[b + ID_W_HP] - s[b + ID_W_L1]) * a_lp
        dw = (s[b + ID_W_L1] - s[b + ID_W_L2]) * a_lp
        s[b + ID_W_L2] += dw
        phi = dw / dt  # the filtered angular acceleration over the period (rad/s^2)
        s[b + ID_T_HP] += (torques[i] - s[b + ID_T_HP]) * a_hp
        s[b + ID_T_L1] += (torques[i] - s[b + ID_T_HP] - s[b + ID_T_L1]) * a_lp
        dtq = (s[b + ID_T_L1] - s[b + ID_T_L2]) * a_lp
        y = s[b + ID_T_L2] + 0.5 * dtq  # the filtered torque at mid-period (N m)
        s[b + ID_T_L2] += dtq
        s[b + ID_E] += (phi * phi - s[b + ID_E]) * a_e
        gate = s[b + ID_E] > e_min and frozen == 0.0 and (q[9] == 0.0 or swept == i)
        s[ID_GATE + i] = 1.0 if gate else 0.0
        if not gate:
            continue
        pp = s[b + ID_P]
        k = pp * phi / (rho + phi * phi * pp)
        w = w3[i] + k * (y - w3[i] * phi)
        s[b + ID_P] = _min((pp - k * phi * pp) / rho, p_max)
        if pr[15] != 0.0:
            if w < pr[16 + i]:
                w = pr[16 + i]
            elif w > pr[19 + i]:
                w = pr[19 + i]
        w3[i] = w


# --- mixer and lag compensator ----------------------------------------------------------------

@njit(cache=True)
def _yaw_fraction(b0, b1, b2, b3, br, max_n):
    if br == 0.0:
        return 1.0
    if br > 0.0:
        up, down, m = _max(b2, b3), _min(b0, b1), br
    else:
        up, down, m = _max(b0, b1), _min(b2, b3), -br
    return _max(0.0, _min(_min(1.0, (max_n - up) / m), down / m))


@njit(cache=True)
def mix(d, c, thrust_n, tp, tq, tr, max_on, max_n, raise_on, raise_max_n, out, sat):
    """QuadXMixer.mix into out (4 motor thrusts) and sat (4: Saturation's yaw_scale,
    thrust_shift_n, roll_pitch_scale, saturated)."""
    a = 0.25 * thrust_n
    bp = 0.25 * tp / d
    bq = 0.25 * tq / d
    br = 0.25 * tr / c
    m0, m1, m2, m3 = a - bp - bq - br, a + bp + bq - br, a + bp - bq + br, a - bp + bq + br
    if not max_on or (0.0 <= m0 <= max_n and 0.0 <= m1 <= max_n and 0.0 <= m2 <= max_n
                      and 0.0 <= m3 <= max_n):
        out[0], out[1], out[2], out[3] = m0, m1, m2, m3
        sat[0], sat[1], sat[2], sat[3] = 1.0, 0.0, 1.0, 0.0
        return
    s, t = bp + bq, bp - bq
    reach = abs(bp) + abs(bq)
    if reach <= a <= max_n - reach:
        k = _yaw_fraction(a - s, a + s, a + t, a - t, br, max_n)
        a_new, scale, shift = a, 1.0, 0.0
    else:
        if raise_on:
            top = _min(max_n, _max(_max(a, 0.25 * raise_max_n), 0.0))
        else:
            top = max_n
        scale = 1.0
        if reach <= _min(max_n - reach, top):
            a_new = _min(_min(_max(a, reach), max_n - reach), top)
        else:
            a_new = _min(0.5 * max_n, top)
            scale = a_new / reach
            s, t = s * scale, t * scale
        k = _yaw_fraction(a_new - s, a_new + s, a_new + t, a_new - t, br, max_n)
        shift = 4.0 * (a_new - a)
    yaw = br * k
    out[0] = _min(_max(a_new - s - yaw, 0.0), max_n)
    out[1] = _min(_max(a_new + s - yaw, 0.0), max_n)
    out[2] = _min(_max(a_new + t + yaw, 0.0), max_n)
    out[3] = _min(_max(a_new - t + yaw, 0.0), max_n)
    sat[0], sat[1], sat[2], sat[3] = k, shift, scale, 1.0


@njit(cache=True)
def wrench(d, c, t1, t2, t3, t4):
    """Four motor thrusts (N, PX4 order) -> (u, tau_p, tau_q, tau_r) (QuadXMixer.wrench_from_motors)."""
    return t1 + t2 + t3 + t4, d * (-t1 + t2 + t3 - t4), d * (-t1 + t2 - t3 + t4), c * (-t1 - t2 + t3 + t4)


@njit(cache=True)
def limit_motors(d, c, t1, t2, t3, t4, max_on, max_n, raise_on, raise_max_n, out, sat):
    """QuadXMixer.limit_motors into out, sat (as ``mix``)."""
    if not max_on or (0.0 <= t1 <= max_n and 0.0 <= t2 <= max_n and 0.0 <= t3 <= max_n
                      and 0.0 <= t4 <= max_n):
        out[0], out[1], out[2], out[3] = t1, t2, t3, t4
        sat[0], sat[1], sat[2], sat[3] = 1.0, 0.0, 1.0, 0.0
        return
    u, tp, tq, tr = wrench(d, c, t1, t2, t3, t4)
    mix(d, c, u, tp, tq, tr, max_on, max_n, raise_on, raise_max_n, out, sat)


@njit(cache=True)
def _lag_limit(s, p, c0, c1, c2, c3, raise_on, raise_max_n, out):
    sat = s[5:9]
    if p[5] != 0.0:
        limit_motors(p[6], p[7], c0, c1, c2, c3, p[1] != 0.0, p[2], raise_on, raise_max_n, out, sat)
        return
    out[0], out[1], out[2], out[3] = c0, c1, c2, c3
    if p[1] == 0.0:
        return
    hi = p[2]
    o0, o1, o2, o3 = _min(_max(c0, 0.0), hi), _min(_max(c1, 0.0), hi), _min(_max(c2, 0.0), hi), _min(_max(c3, 0.0), hi)
    out[0], out[1], out[2], out[3] = o0, o1, o2, o3
    clipped = not (o0 == c0 and o1 == c1 and o2 == c2 and o3 == c3)
    sat[0], sat[1], sat[2], sat[3] = 1.0, 0.0, 1.0, 1.0 if clipped else 0.0


@njit(cache=True)
def lag_update(s, p, d0, d1, d2, d3, dt, raise_on, raise_max_n, out):
    """LagCompensator.update into out (4 motor commands); s (N_XL), p (N_PL)."""
    if s[4] == 0.0:
        s[0], s[1], s[2], s[3], s[4] = d0, d1, d2, d3, 1.0
        _lag_limit(s, p, d0, d1, d2, d3, raise_on, raise_max_n, out)
        return
    tau = p[0]
    if p[3] == 0.0:
        a = 1.0 - math.exp(-dt / tau)
        _lag_limit(s, p, s[0] + (d0 - s[0]) / a, s[1] + (d1 - s[1]) / a, s[2] + (d2 - s[2]) / a,
                   s[3] + (d3 - s[3]) / a, raise_on, raise_max_n, out)
        for i in range(4):
            s[i] += (out[i] - s[i]) * a
        return
    n = p[4]
    a = 1.0 - math.exp(-dt * n / tau)
    s[0] += (d0 - s[0]) * a
    s[1] += (d1 - s[1]) * a
    s[2] += (d2 - s[2]) * a
    s[3] += (d3 - s[3]) * a
    _lag_limit(s, p, d0 + (n - 1.0) * (d0 - s[0]), d1 + (n - 1.0) * (d1 - s[1]),
               d2 + (n - 1.0) * (d2 - s[2]), d3 + (n - 1.0) * (d3 - s[3]), raise_on, raise_max_n, out)


# --- the cascade (fcu.flight.FlightCore) --------------------------------------------------------

@njit(cache=True)
def _tick(ti, now_us, i_next, i_has_last, i_last, period):
    """Is the loop due at now_us? Then its dt (bounded, FlightCore._dt) and the next time."""
    if now_us < ti[i_next]:
        return False, 0.0
    if ti[i_has_last] == 0:
        dt = period * 1e-6
    else:
        dt = _min(_max(now_us - ti[i_last], period // 2), 2 * period) * 1e-6
    ti[i_has_last] = 1
    ti[i_last] = now_us
    ti[i_next] += period * _max(1, -(-(now_us + 1 - ti[i_next]) // period))
    return True, dt


@njit(cache=True)
def tick_outer(ti, now_us):
    """The period's clock (the first one starts both loops), then the outer loop's tick."""
    ti[I_NOW] = now_us
    if ti[I_STARTED] == 0:
        ti[I_STARTED] = 1
        ti[I_NEXT_OUTER] = now_us
        ti[I_NEXT_INNER] = now_us
    return _tick(ti, now_us, I_NEXT_OUTER, I_HAS_LAST_OUTER, I_LAST_OUTER, ti[I_OUTER_PERIOD])


@njit(cache=True)
def tick_inner(ti, now_us):
    return _tick(ti, now_us, I_NEXT_INNER, I_HAS_LAST_INNER, I_LAST_INNER, ti[I_INNER_PERIOD])


@njit(cache=True)
def outer_due(ti, now_us):
    """Will the next ``core_step`` at now_us run the outer loop (sample the reference)?"""
    return ti[I_STARTED] == 0 or now_us >= ti[I_NEXT_OUTER]


@njit(cache=True)
def apply_freeze(x):
    """The adaptation freeze (FlightCore, module docstring): the mass law while the
    collective or roll/pitch gave, the rate law while any torque gave, or the shell's."""
    shell = x[C_SHELL_FROZEN] != 0.0
    rp = x[C_SAT + 2] < 1.0
    x[X_T + 2] = 1.0 if shell or x[C_SAT + 1] != 0.0 or rp else 0.0
    x[X_R + 12] = 1.0 if shell or x[C_SAT] < 1.0 or rp else 0.0


@njit(cache=True)
def outer(x, p, pos, vel, eul, rate, dt):
    """FlightCore._outer (not PX4): the thrust law, then eq. 9/19 on the predicted
    acceleration and jerk."""
    ref = x[C_REF:C_REF + N_REF]
    ph, th, ps = eul
    m_hat = x[X_T]
    drag_z = 0.0
    integral = p[P_P + 6] != 0.0
    if p[P_DRAG_ON] != 0.0:
        fb0, fb1 = x[C_FB_H], x[C_FB_H + 1]
        if integral:  # the steady part of the feedback, without its transients
            fb0, fb1 = -x[X_P], -x[X_P + 1]
        drag_z = drag_force_z(p[P_DRAG_KD], p[P_DRAG_KZ], ph, th, ps, fb0, fb1, vel[2],
                              m_hat, x[C_THRUST], p[P_WEIGHT_NOM], p[P_HALF])
    tilt_cos = math.cos(ph) * math.cos(th)
    u = thrust_update(x[X_T:X_T + N_XT], p[P_T:P_T + N_PT], pos[2] - ref[2], vel[2] - ref[5], ref[8],
                      tilt_cos, dt, drag_z)
    x[C_THRUST] = u
    max_n = p[P_MAX_N]
    u_fly = u if p[P_MAX_ON] == 0.0 else _min(_max(u, 0.0), 4.0 * max_n)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_zyx(ph, th, ps)
    k = u_fly / _max(m_hat, p[P_MASS_FLOOR])
    rp, rq = rate[0], rate[1]
    acc = (r02 * k, r12 * k, r22 * k - p[P_G])
    if integral:
        # With integral action, what it holds against (a steady push per unit mass, the
        # wind's drag) acts too: the horizontal acceleration predicted from the thrust alone
        # is off by it, and eq. 19's attitude-target derivatives with it (in a 2 m/s wind
        # the pitch trailed its target by 6.7 deg on average, 0.07 deg with this).
        acc = (acc[0] + x[X_P], acc[1] + x[X_P + 1], acc[2])
    v0, v1, v2 = rq * k, -rp * k, 0.0
    jerk = (r00 * v0 + r01 * v1 + r02 * v2, r10 * v0 + r11 * v1 + r12 * v2, r20 * v0 + r21 * v1 + r22 * v2)
    position_update(x[X_P:X_P + N_XP], p[P_P:P_P + N_PP], pos, vel, acc, jerk, ref, dt,
                    x[X_T + 2] == 0.0, x[C_TGT:C_TGT + 12])
    x[C_FB_H] = x[C_TGT + 9] - ref[6]
    x[C_FB_H + 1] = x[C_TGT + 10] - ref[7]


@njit(cache=True)
def post_mix(x, ti, p, raise_max_n, vz, dt):
    """After the laws (every controller): the mixer, the lag compensator, the overload watch
    and the freeze for the laws' next updates (FlightCore._inner)."""
    mix(p[P_D], p[P_C], x[C_THRUST], x[C_TORQUE], x[C_TORQUE + 1], x[C_TORQUE + 2], p[P_MAX_ON] != 0.0,
        p[P_MAX_N], True, raise_max_n, x[C_MOTORS:C_MOTORS + 4], x[C_SAT:C_SAT + 4])
    saturated = x[C_SAT + 3] != 0.0
    if p[P_LAG_ON] != 0.0:
        m = x[C_MOTORS:C_MOTORS + 4]
        lag_update(x[X_L:X_L + N_XL], p[P_L:P_L + N_PL], m[0], m[1], m[2], m[3], dt, True, raise_max_n, m)
        saturated = saturated or x[X_L + 8] != 0.0
    x[C_SATURATED] = 1.0 if saturated else 0.0
    # the overload watch: the collective at the top OVERLOAD_HOLD_S without climbing
    now_us = ti[I_NOW]
    if x[C_SAT + 1] >= 0.0:
        if ti[I_HAS_TOP] != 0 or x[C_OVERLOADED] != 0.0:
            ti[I_HAS_TOP] = 0
            x[C_OVERLOADED] = 0.0
    elif ti[I_HAS_TOP] == 0:
        ti[I_HAS_TOP] = 1
        ti[I_TOP_SINCE] = now_us
        x[C_TOP_VZ0] = vz
    elif now_us - ti[I_TOP_SINCE] >= OVERLOAD_HOLD_S * 1e6:
        x[C_OVERLOADED] = 1.0 if vz <= x[C_TOP_VZ0] else 0.0
    apply_freeze(x)


@njit(cache=True)
def inner(x, ti, p, eul, rate, vz, t_s, dt):
    """FlightCore._inner (not PX4): the target as the inner loop sees it, the angle loop, the
    rate law, then ``post_mix``."""
    tgt = x[C_TGT:C_TGT + 12]
    itgt = x[C_ITGT:C_ITGT + 12]
    for i in range(12):  # itgt[:] = tgt, without numba's slice-assignment machinery (1.5 s to compile)
        itgt[i] = tgt[i]
    if p[P_EXTRAPOLATE] != 0.0:
        dt_hold = (ti[I_NOW] - ti[I_LAST_OUTER]) * 1e-6
        if dt_hold != 0.0:
            (itgt[0], itgt[1], itgt[2], itgt[3], itgt[4], itgt[5]) = extrapolate(
                tgt[0], tgt[1], tgt[2], tgt[3], tgt[4], tgt[5], tgt[6], tgt[7], tgt[8], dt_hold)
    ti[I_HAS_ITGT] = 1
    ph, th, ps = eul
    rp, rq, rr = rate
    n0, n1, n2, nd0, nd1, nd2 = angle_update(x[X_A:X_A + N_XA], p[P_A:P_A + N_PA], ph, th, ps, rp, rq, rr,
                                             itgt[0], itgt[1], itgt[2], itgt[3], itgt[4], itgt[5],
                                             itgt[6], itgt[7], itgt[8], dt)
    x[C_RATE_D], x[C_RATE_D + 1], x[C_RATE_D + 2] = n0, n1, n2
    if p[P_SID] != 0.0:  # the system-identification sweep rides on one axis' rate target
        c, dc = sweep_sample(p[P_SID:P_SID + N_PSID], t_s)
        axis = p[P_SID + 1]
        if axis == 0.0:
            n0, nd0 = n0 + c, nd0 + dc
        elif axis == 1.0:
            n1, nd1 = n1 + c, nd1 + dc
        else:
            n2, nd2 = n2 + c, nd2 + dc
        x[C_RATE_D], x[C_RATE_D + 1], x[C_RATE_D + 2] = n0, n1, n2
    z0, z1, z2 = 0.0, 0.0, 0.0
    if p[P_ZETA] == 1.0:
        z0, z1, z2 = zeta_eq37(t_s)
    if p[P_ID] != 0.0:  # before the rate law: w3_hat as identified up to now, this period's torque
        inertia_id_update(x[X_ID:X_ID + N_XID], p[P_ID:P_ID + N_PID], x[X_R + 6:X_R + 9], p[P_R:P_R + N_PR],
                          p[P_SID:P_SID + N_PSID], rp, rq, rr, x[C_OUT:C_OUT + 4], p[P_D], p[P_C],
                          x[C_SHELL_FROZEN], t_s, dt)
    t0, t1, t2 = rate_update(x[X_R:X_R + N_XR], p[P_R:P_R + N_PR], rp, rq, rr, n0, n1, n2, nd0, nd1, nd2,
                             z0, z1, z2, dt)
    x[C_TORQUE], x[C_TORQUE + 1], x[C_TORQUE + 2] = t0, t1, t2
    post_mix(x, ti, p, RAISE_HOVER_FRACTION * x[X_T] * p[P_G], vz, dt)


@njit(cache=True)
def delay_push(x, ti):
    """The output delay of delay_steps periods: the mixer's command in, the command sent
    out (before the line fills, the first command, held)."""
    n = ti[I_DELAY_STEPS]
    cap = n + 1
    length, head = ti[I_DELAY_LEN], ti[I_DELAY_HEAD]
    j = C_DELAY + 4 * ((head + length) % cap)
    for i in range(4):
        x[j + i] = x[C_MOTORS + i]
    length += 1
    if length > n:
        j = C_DELAY + 4 * head
        for i in range(4):
            x[C_OUT + i] = x[j + i]
        head = (head + 1) % cap
        length -= 1
    elif length == 1:
        for i in range(4):
            x[C_OUT + i] = x[C_MOTORS + i]
    ti[I_DELAY_LEN], ti[I_DELAY_HEAD] = length, head


@njit(cache=True)
def core_step(x, ti, p, pos, vel, eul, rate, now_us):
    """FlightCore.step for every controller but PX4: each loop that is due, the delay line.
    The reference sample is x[C_REF:] (written by the caller, or sampled here for the paper
    trajectory). Returns the command sent (4 motor thrusts, N)."""
    due, dt = tick_outer(ti, now_us)
    t_s = now_us * 1e-6
    if due:
        if p[P_REF_KIND] == REF_PAPER:
            paper_sample(p[P_TRAJ:P_TRAJ + N_PTRAJ], t_s, x[C_REF:C_REF + N_REF])
        ti[I_HAS_REF] = 1
        outer(x, p, pos, vel, eul, rate, dt)
    due, dt = tick_inner(ti, now_us)
    if due:
        inner(x, ti, p, eul, rate, vel[2], t_s, dt)
        delay_push(x, ti)
    return x[C_OUT], x[C_OUT + 1], x[C_OUT + 2], x[C_OUT + 3]
