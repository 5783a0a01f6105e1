"""The flight core's arithmetic (the paper reference, eq. 9/19, Theorem 1, the angle loop,
Theorem 2, the inertia identifier and the system-identification sweep, the ASMC baseline,
the mixer, the lag compensator and the cascade of FlightCore)
as functions of floats and float64 arrays, compiled by numba. sim/plant_kernel.py is the
pattern.

This is the one implementation: the law classes (position.py, thrust.py, attitude.py,
baselines.py, mixer.py, trajectory.py) own their state and parameters in small float64
arrays, laid out by name in the layouts below, and call these functions; FlightCore has
each law adopt views of one state and one parameter buffer as its arrays (``bind``), the
buffers composed of the laws' blocks by name (X, I, P), and runs a whole control period in
one call (``core_step``). Without numba (or with NUMBA_DISABLE_JIT=1) the same code runs as
plain Python, slower, with the same results.

numba compiles with ``cache=True`` (the machine code goes to __pycache__, numba's business).
No fastmath: every operation is IEEE in the order the Python laws wrote it, so the results
are those of CPython's float arithmetic, bit for bit. Three places need care for that:
``_max``/``_min`` keep CPython's min/max semantics (the first argument wins a tie, so a
signed zero comes out as CPython's); ``py_hypot`` is CPython's math.hypot (its own
correctly-rounded vector_norm, not libm's hypot); and a power with the constant exponent
2.0 or 0.5 is taken with the exponent read from an array (``TRAJ.two``, ``P.half``), because
LLVM rewrites pow(x, 2.0) as x * x and pow(x, 0.5) as sqrt(x), which differ from libm's
pow in the last bit now and then.
"""

from __future__ import annotations

import math
from collections import namedtuple

from numba import njit

from contract.frames_kernel import rotation_zyx

# --- the layouts: every buffer slot by name -------------------------------------------------
# Each law's state and parameters are declared once below, as a layout: the offsets of its
# named fields laid end to end, and its size. The kernel indexes with them (``s[TS.m_hat_kg]``),
# the law classes build and read their blocks through them (``pack``, ``span``), and the
# cascade's buffers x, ti and p are composed of the law blocks by name (X, I, P).
#
# The layouts must stay in this file: numba compiles a global namedtuple of ints as constants
# (the machine code of ``s[TS.m_hat_kg]`` is that of ``s[0]``), and ``cache=True`` keys a cached
# function on its own source file's timestamp only. A layout imported from another module
# would be baked into the cached machine code without invalidating it when that module
# changed: the cache would then index the old offsets.


def layout(name: str, *fields):
    """An immutable record of the offsets of ``fields``, laid end to end from 0, and their
    total ``size``. A field is a name (one slot) or (name, length), the length an int or a
    layout (its size). ``span`` and ``pack`` use the lengths (Python only; numba sees the
    offsets and the size)."""
    names, lengths = [], []
    for f in fields:
        fname, n = (f, 1) if isinstance(f, str) else f
        names.append(fname)
        lengths.append(n if isinstance(n, int) else n.size)
    offsets, at = [], 0
    for n in lengths:
        offsets.append(at)
        at += n
    cls = namedtuple(name, [*names, "size"])
    cls.lengths = dict(zip(names, lengths, strict=True))
    return cls(*offsets, at)


def span(lay, name: str) -> slice:
    """The slots of field ``name`` of layout ``lay``."""
    start = getattr(lay, name)
    return slice(start, start + type(lay).lengths[name])


def pack(lay, **values) -> list[float]:
    """The block of layout ``lay`` with every field's value given by name (a field of n slots
    takes n values; a bool is 1.0 or 0.0)."""
    lengths = type(lay).lengths
    if values.keys() != lengths.keys():
        raise ValueError(f"{type(lay).__name__}: missing {sorted(lengths.keys() - values.keys())}, "
                         f"unknown {sorted(values.keys() - lengths.keys())}")
    out: list[float] = []
    for name, n in lengths.items():
        v = values[name]
        vs = [float(v)] if n == 1 else [float(u) for u in v]
        if len(vs) != n:
            raise ValueError(f"{type(lay).__name__}.{name}: {n} values, got {len(vs)}")
        out.extend(vs)
    return out


def _aligned(a, b, *names) -> None:
    """Two meanings of one block agree where the cascade reads it without knowing which."""
    for n in names:
        if getattr(a, n) != getattr(b, n):
            raise RuntimeError(f"{type(a).__name__}.{n} != {type(b).__name__}.{n}")


# the thrust law: AdaptiveThrust, FixedMassThrust (thrust.py); SlidingModeThrust (baselines.py),
# whose m_hat is its nominal mass (fixed) and the next slot its switching gain
TS = layout("ThrustState", "m_hat_kg", "at_bound", "frozen")
TS_ASMC = layout("ThrustAsmcState", "m_hat_kg", "k_hat", "frozen")
THRUST_ADAPTIVE, THRUST_ASMC = 0.0, 2.0  # the parameters' kind
TP = layout("ThrustParams", "kind", "g_mps2", "k_a", "k_b", "gamma", "p_m12", "p_m22", "adaptive",
            "bounds_on", "m_low_kg", "m_high_kg")
TP_ASMC = layout("ThrustAsmcParams", "kind", "g_mps2", "lambda_z", "k_z", "gamma_z", "boundary_layer", "m0_kg")
_aligned(TS, TS_ASMC, "m_hat_kg", "frozen", "size")
_aligned(TP, TP_ASMC, "kind")

# the rate law: AdaptiveRateLaw (attitude.py); SlidingModeRateLaw (baselines.py), whose w1_hat,
# w2_hat, w3_hat are what a log row reports (the nominal w1, zero, the nominal inertia)
RS = layout("RateState", ("w1_hat", 3), ("w2_hat", 3), ("w3_hat", 3), ("w3_at_bound", 3), "frozen")
RS_ASMC = layout("RateAsmcState", ("w1_hat", 3), ("w2_hat", 3), ("w3_hat", 3), ("k_hat", 3), "frozen")
RATE_ADAPTIVE, RATE_ASMC = 0.0, 2.0  # the parameters' kind
RP = layout("RateParams", "kind", ("k", 3), ("gamma1", 3), ("gamma2", 3), ("gamma3", 3), "adaptive",
            "use_disturbance", "bounds_on", ("w3_low", 3), ("w3_high", 3))
RP_ASMC = layout("RateAsmcParams", "kind", ("k", 3), ("gamma", 3), "boundary_layer", ("inertia_kgm2", 3),
                 ("w1_nominal", 3))
_aligned(RS, RS_ASMC, "w1_hat", "w2_hat", "w3_hat", "frozen", "size")
_aligned(RP, RP_ASMC, "kind")

# the angle loop (AngleLoop): the previous eta2_d and eta2_d' ("difference"), the filtered
# nu2_d' and the previous nu2_d ("filtered"), each with its set flag
AS = layout("AngleState", ("eta_d_prev", 3), "eta_d_prev_set", ("eta_d_rate_prev", 3), "eta_d_rate_prev_set",
            ("nu_d_rate_filt", 3), ("nu_d_prev", 3), "nu_d_prev_set")
AP = layout("AngleParams", ("k_eta", 3), "difference", "filtered", "filter_hz")

# the position loop (PositionLoop): the integral action's state
PS = layout("PositionState", ("integral_mps2", 3))
PP = layout("PositionParams", ("k_p", 3), ("k_d", 3), "integral_on", ("k_i", 3), "integral_max_mps2",
            "tilt_on", "tilt_max_rad", "g_mps2")

# what the mixer took from a wrench (mixer.Saturation's fields, in its order)
SAT = layout("SaturationSlots", "yaw_scale", "thrust_shift_n", "roll_pitch_scale", "saturated")
# the lag compensator (LagCompensator): its motor model and the report of its last limit
LS = layout("LagState", ("model_n", 4), "model_set", ("sat", SAT))
LP = layout("LagParams", "tau_s", "limit_on", "max_n", "boost_on", "boost_max", "mixer_on", "arm_d_m", "yaw_c_m")

# the inertia identifier (InertiaIdentifier), per axis p, q, r: the filters of the angular rate
# and of the modelled torque, the RLS gain P, the excitation measure; then the motor model,
# its set flag, the gate flags, the filter coefficients for the dt they were computed for,
# and the start of the sweep the fit last started on
IDA = layout("InertiaIdAxis", "w_hp", "w_l1", "w_l2", "t_hp", "t_l1", "t_l2", "gain", "excitation")
IDS = layout("InertiaIdState", ("axes", 3 * IDA.size), ("motors_n", 4), "set", ("gate", 3), "dt_s", "a_motor",
             "a_lp", "a_hp", "rho", "a_exc", "sweep_start_s")
IDP = layout("InertiaIdParams", "on", "motor_tau_s", "lowpass_hz", "highpass_hz", "memory_s",
             "excitation_min_radps2", "excitation_window_s", "p_max", "p_init", "sweep_only")
# the system-identification sweep (attitude.sweep_params): axis 0 p, 1 q, 2 r
SID = layout("SweepParams", "on", "axis", "magnitude_radps", "w_start_radps", "w_stop_radps", "fade_in_s",
             "dwell_s", "record_s", "fade_out_s", "start_s")

# the paper reference's parameters (trajectory.PaperTrajectory.kernel_params), then 2.0, the
# exponent of two squares (module docstring)
TRAJ = layout("PaperTrajectoryParams", "radius_m", "phase_rate_radps", "ramp_tau_s", "z_amp_m",
              "z_half_period_s", "yaw_amp_rad", "yaw_freq_radps", "two")
# a reference sample and an attitude target (trajectory.FlatOutput's and position.AttitudeTarget's
# fields, in their order)
REF = layout("ReferenceSample", ("pos_zup_m", 3), ("vel_zup_mps", 3), ("acc_zup_mps2", 3), ("jerk_zup_mps3", 3),
             ("snap_zup_mps4", 3), "yaw_zup_rad", "yaw_rate_zup_radps", "yaw_acc_zup_radps2")
TGT = layout("AttitudeTargetSlots", ("euler_zup_rad", 3), ("euler_rate_zup_radps", 3), ("euler_acc_zup_radps2", 3),
             ("accel_cmd_zup_mps2", 3))

# --- the cascade's buffers (FlightCore): the law blocks by name, then its own fields ----------
# the state x (float64); its last field, the delay line's ring, is 4 (delay_steps + 1) long
X = layout(
    "CoreState",
    ("thrust", TS), ("rate", RS), ("angle", AS), ("position", PS), ("lag", LS), ("inertia_id", IDS),
    ("ref", REF),           # the reference sample
    ("tgt", TGT),           # the attitude target of the last outer update
    ("itgt", TGT),          # the target as the inner loop saw it
    "thrust_n", ("torque_nm", 3), ("rate_d_radps", 3),
    ("motors_n", 4),        # the mixer's (and lag compensator's) output, before the delay line
    ("sat", SAT),           # the mixer's
    "saturated",            # the mixer's or the lag compensator's
    ("fb_h_mps2", 2),       # U_h - a_d,h of the last outer update (drag model)
    ("out_n", 4),           # the command as sent (after the delay line)
    "top_vz0_mps", "overloaded", "shell_frozen",
    ("delay", 0),
)
# the integer state ti (int64): the loops' clocks (us), the delay line's fill, what is set
I = layout("CoreClock", "started", "next_outer", "next_inner", "has_last_outer", "last_outer", "has_last_inner",
           "last_inner", "now", "has_top", "top_since", "delay_len", "delay_head", "has_ref", "has_itgt",
           "inner_period", "outer_period", "delay_steps")
# the parameters p (float64)
P = layout(
    "CoreParams",
    ("thrust", max(TP.size, TP_ASMC.size)), ("rate", max(RP.size, RP_ASMC.size)), ("angle", AP),
    ("position", PP), ("lag", LP), ("inertia_id", IDP), ("sweep", SID),
    "arm_d_m", "yaw_c_m",   # the mixer: arm / sqrt(2), yaw moment per thrust
    "g_mps2", "max_on", "max_n", "mass_floor_kg", "weight_nom_n",
    "drag_on", "drag_kd_n_per_mps", "drag_kz_n_per_mps",
    "extrapolate", "zeta", "ref_kind", "lag_on",
    ("traj", TRAJ),
    "half",                 # 0.5, for pow (module docstring)
)
REF_PYTHON, REF_PAPER = 0.0, 1.0  # P.ref_kind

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


@njit(cache=True)
def _put3(a, at, v0, v1, v2):
    """a[at], a[at + 1], a[at + 2] = v0, v1, v2: a 3-vector field written."""
    a[at], a[at + 1], a[at + 2] = v0, v1, v2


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
    """PaperTrajectory.sample into out (the REF layout); tp: the TRAJ block."""
    two = tp[TRAJ.two]
    a, w, tau = tp[TRAJ.radius_m], tp[TRAJ.phase_rate_radps], tp[TRAJ.ramp_tau_s]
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
    wz = math.pi / tp[TRAJ.z_half_period_s]
    cz, sz = math.cos(wz * t), math.sin(wz * t)
    A = tp[TRAJ.z_amp_m]
    wy = tp[TRAJ.yaw_freq_radps]
    cy, sy = math.cos(wy * t), math.sin(wy * t)
    B = tp[TRAJ.yaw_amp_rad]
    _put3(out, REF.pos_zup_m, x0, y0, A * (1.0 - cz))
    _put3(out, REF.vel_zup_mps, x1, y1, A * wz * sz)
    _put3(out, REF.acc_zup_mps2, x2, y2, A * wz**two * cz)
    _put3(out, REF.jerk_zup_mps3, x3, y3, -A * wz**3.0 * sz)
    _put3(out, REF.snap_zup_mps4, x4, y4, -A * wz**4.0 * cz)
    out[REF.yaw_zup_rad] = B * (1.0 - cy)
    out[REF.yaw_rate_zup_radps] = B * wy * sy
    out[REF.yaw_acc_zup_radps2] = B * wy * wy * cy


# --- thrust laws -------------------------------------------------------------------------------

@njit(cache=True)
def _switch(s, width):
    if width > 0.0:
        return _max(-1.0, _min(1.0, s / width))
    return math.copysign(1.0, s) if s != 0.0 else 0.0


@njit(cache=True)
def thrust_update(s, p, e_z, e_vz, acc_d_z, tilt_cos, dt, drag_z):
    """One period of the thrust law in s with parameters p: Theorem 1 (eq. 24, an Euler step
    of eq. 25; thrust.AdaptiveThrust; s, p laid out as TS, TP), or the ASMC altitude law
    (baselines.SlidingModeThrust; TS_ASMC, TP_ASMC; drag_z unused). Returns u (N)."""
    if p[TP.kind] == THRUST_ASMC:
        return _thrust_asmc(s, p, e_z, e_vz, acc_d_z, tilt_cos, dt)
    c = _max(tilt_cos, MIN_TILT_COS)
    feed = p[TP.g_mps2] + acc_d_z
    u = -p[TP.k_a] * e_z - p[TP.k_b] * e_vz + s[TS.m_hat_kg] * feed / c
    if drag_z != 0.0:
        u -= drag_z / c
    if p[TP.adaptive] != 0.0 and s[TS.frozen] == 0.0:
        dm = -p[TP.gamma] * feed * (p[TP.p_m12] * e_z + p[TP.p_m22] * e_vz)
        m = s[TS.m_hat_kg] + dm * dt
        s[TS.at_bound] = 0.0
        if p[TP.bounds_on] != 0.0:
            if m < p[TP.m_low_kg]:
                m = p[TP.m_low_kg]
                s[TS.at_bound] = 1.0
            elif m > p[TP.m_high_kg]:
                m = p[TP.m_high_kg]
                s[TS.at_bound] = 1.0
        s[TS.m_hat_kg] = m
    return u


@njit(cache=True)
def _thrust_asmc(s, p, e_z, e_vz, acc_d_z, tilt_cos, dt):
    """The ASMC altitude law (baselines.SlidingModeThrust) in s (TS_ASMC), p (TP_ASMC)."""
    lam = p[TP_ASMC.lambda_z]
    sv = e_vz + lam * e_z
    a = p[TP_ASMC.g_mps2] + acc_d_z - lam * e_vz - p[TP_ASMC.k_z] * sv
    a -= s[TS_ASMC.k_hat] * _switch(sv, p[TP_ASMC.boundary_layer])
    if s[TS_ASMC.frozen] == 0.0:
        s[TS_ASMC.k_hat] += p[TP_ASMC.gamma_z] * abs(sv) * dt
    return p[TP_ASMC.m0_kg] * a / _max(tilt_cos, MIN_TILT_COS)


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
def _pd_axis(p, ref, k, pos, vel, acc, jerk):
    """Axis k of eq. (9) and its chain-rule derivatives (U, U', U''); p (PP), ref (REF)."""
    ep = pos - ref[REF.pos_zup_m + k]
    ev = vel - ref[REF.vel_zup_mps + k]
    ea = acc - ref[REF.acc_zup_mps2 + k]
    kp, kd = p[PP.k_p + k], p[PP.k_d + k]
    return (ref[REF.acc_zup_mps2 + k] - kd * ev - kp * ep, ref[REF.jerk_zup_mps3 + k] - kd * ea - kp * ev,
            ref[REF.snap_zup_mps4 + k] - kd * (jerk - ref[REF.jerk_zup_mps3 + k]) - kp * ea)


@njit(cache=True)
def position_update(s, p, pos, vel, acc, jerk, ref, dt, integrate, out):
    """PositionLoop.update_parts into out (the TGT layout: eta2_d, eta2_d', eta2_d'', U); s
    (PS) the integral, p (PP), ref the reference sample (REF); pos, vel, acc, jerk 3-tuples."""
    px, py, pz = pos
    vx, vy, vz = vel
    ax, ay, az = acc
    jx, jy, jz = jerk
    i, ki = PS.integral_mps2, PP.k_i
    if p[PP.integral_on] != 0.0 and integrate:
        lim = p[PP.integral_max_mps2]
        s[i] = _min(_max(s[i] + p[ki] * (px - ref[REF.pos_zup_m]) * dt, -lim), lim)
        s[i + 1] = _min(_max(s[i + 1] + p[ki + 1] * (py - ref[REF.pos_zup_m + 1]) * dt, -lim), lim)
        s[i + 2] = _min(_max(s[i + 2] + p[ki + 2] * (pz - ref[REF.pos_zup_m + 2]) * dt, -lim), lim)
    U0, dU0, ddU0 = _pd_axis(p, ref, 0, px, vx, ax, jx)
    U1, dU1, ddU1 = _pd_axis(p, ref, 1, py, vy, ay, jy)
    U2, dU2, ddU2 = _pd_axis(p, ref, 2, pz, vz, az, jz)
    if p[PP.integral_on] != 0.0:
        U0 -= s[i]
        U1 -= s[i + 1]
        U2 -= s[i + 2]
    g = p[PP.g_mps2]
    if p[PP.tilt_on] != 0.0:
        U0, U1, U2, dU0, dU1, dU2, ddU0, ddU1, ddU2 = limit_tilt(U0, U1, U2, dU0, dU1, dU2, ddU0, ddU1,
                                                                   ddU2, p[PP.tilt_max_rad], g)
    e0, e1, e2, d0, d1, d2, dd0, dd1, dd2 = attitude_from_accel(
        U0, U1, U2, dU0, dU1, dU2, ddU0, ddU1, ddU2, ref[REF.yaw_zup_rad], ref[REF.yaw_rate_zup_radps],
        ref[REF.yaw_acc_zup_radps2], g)
    _put3(out, TGT.euler_zup_rad, e0, e1, e2)
    _put3(out, TGT.euler_rate_zup_radps, d0, d1, d2)
    _put3(out, TGT.euler_acc_zup_radps2, dd0, dd1, dd2)
    _put3(out, TGT.accel_cmd_zup_mps2, U0, U1, U2)


# --- angle loop and rate laws -------------------------------------------------------------------

@njit(cache=True)
def angle_update(s, p, ph, th, ps, rp, rq, rr, ed0, ed1, ed2, ted0, ted1, ted2, tdd0, tdd1, tdd2, dt):
    """AngleLoop.update_parts: returns (nu2_d, nu2_d') as 6 floats; s (AS), p (AP)."""
    k0, k1, k2 = p[AP.k_eta], p[AP.k_eta + 1], p[AP.k_eta + 2]
    cph, sph, cth, sth = math.cos(ph), math.sin(ph), math.cos(th), math.sin(th)
    e0, e1, e2 = ph - ed0, th - ed1, wrap_pi(ps - ed2)
    if p[AP.difference] != 0.0:  # "difference": eta2_d', eta2_d'' by backward differences of eta2_d
        d0, d1, d2, dd0, dd1, dd2 = _target_differences(s, ed0, ed1, ed2, ted0, ted1, ted2, tdd0, tdd1, tdd2, dt)
    else:
        d0, d1, d2, dd0, dd1, dd2 = ted0, ted1, ted2, tdd0, tdd1, tdd2
    h0, h1, h2 = d0 - k0 * e0, d1 - k1 * e1, d2 - k2 * e2
    n0 = h0 - sth * h2
    n1 = cph * h1 + sph * cth * h2
    n2 = -sph * h1 + cph * cth * h2
    if p[AP.filtered] != 0.0:  # "filtered": nu2_d' a low-passed difference of nu2_d
        f, prev = AS.nu_d_rate_filt, AS.nu_d_prev
        if s[AS.nu_d_prev_set] == 0.0:
            _put3(s, prev, n0, n1, n2)
            s[AS.nu_d_prev_set] = 1.0
            return n0, n1, n2, s[f], s[f + 1], s[f + 2]
        alpha = dt / (dt + 1.0 / (2.0 * math.pi * p[AP.filter_hz]))
        f0 = s[f] + alpha * ((n0 - s[prev]) / dt - s[f])
        f1 = s[f + 1] + alpha * ((n1 - s[prev + 1]) / dt - s[f + 1])
        f2 = s[f + 2] + alpha * ((n2 - s[prev + 2]) / dt - s[f + 2])
        _put3(s, f, f0, f1, f2)
        _put3(s, prev, n0, n1, n2)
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
def _target_differences(s, ed0, ed1, ed2, ted0, ted1, ted2, tdd0, tdd1, tdd2, dt):
    """The angle loop's "difference": eta2_d' and eta2_d'' by backward differences of eta2_d
    across successive targets (the target's own until there are two, three), in s (AS)."""
    e, d = AS.eta_d_prev, AS.eta_d_rate_prev
    if s[AS.eta_d_prev_set] == 0.0:
        d0, d1, d2, dd0, dd1, dd2 = ted0, ted1, ted2, tdd0, tdd1, tdd2
    else:
        d0, d1, d2 = (ed0 - s[e]) / dt, (ed1 - s[e + 1]) / dt, wrap_pi(ed2 - s[e + 2]) / dt
        if s[AS.eta_d_rate_prev_set] == 0.0:
            dd0, dd1, dd2 = tdd0, tdd1, tdd2
        else:
            dd0, dd1, dd2 = (d0 - s[d]) / dt, (d1 - s[d + 1]) / dt, (d2 - s[d + 2]) / dt
        _put3(s, d, d0, d1, d2)
        s[AS.eta_d_rate_prev_set] = 1.0
    _put3(s, e, ed0, ed1, ed2)
    s[AS.eta_d_prev_set] = 1.0
    return d0, d1, d2, dd0, dd1, dd2


@njit(cache=True)
def rate_update(s, p, rp, rq, rr, nd0, nd1, nd2, ndd0, ndd1, ndd2, z0, z1, z2, dt):
    """One period of the rate law in s, p: Theorem 2 (eq. 32, an Euler step of eq. 33;
    attitude.AdaptiveRateLaw; RS, RP) or the ASMC attitude law (baselines.SlidingModeRateLaw;
    RS_ASMC, RP_ASMC). Returns tau (FLU, N m)."""
    f0, f1, f2 = rq * rr, rp * rr, rp * rq
    e0, e1, e2 = rp - nd0, rq - nd1, rr - nd2
    if p[RP.kind] == RATE_ASMC:
        return (_rate_asmc_axis(s, p, 0, f0, e0, ndd0, dt), _rate_asmc_axis(s, p, 1, f1, e1, ndd1, dt),
                _rate_asmc_axis(s, p, 2, f2, e2, ndd2, dt))
    w1, w2, w3 = RS.w1_hat, RS.w2_hat, RS.w3_hat
    k = RP.k
    v0 = p[k] * e0 + s[w1] * f0 + s[w2] * z0 - ndd0
    v1 = p[k + 1] * e1 + s[w1 + 1] * f1 + s[w2 + 1] * z1 - ndd1
    v2 = p[k + 2] * e2 + s[w1 + 2] * f2 + s[w2 + 2] * z2 - ndd2
    tau0, tau1, tau2 = -s[w3] * v0, -s[w3 + 1] * v1, -s[w3 + 2] * v2
    if p[RP.adaptive] != 0.0 and s[RS.frozen] == 0.0:
        f = (f0, f1, f2)
        e = (e0, e1, e2)
        v = (v0, v1, v2)
        z = (z0, z1, z2)
        for i in range(3):
            s[w1 + i] += p[RP.gamma1 + i] * f[i] * e[i] * dt
            if p[RP.use_disturbance] != 0.0:
                s[w2 + i] += p[RP.gamma2 + i] * z[i] * e[i] * dt
            w = s[w3 + i] + p[RP.gamma3 + i] * e[i] * v[i] * dt
            bound = 0.0
            if p[RP.bounds_on] != 0.0:
                if w < p[RP.w3_low + i]:
                    w, bound = p[RP.w3_low + i], 1.0
                elif w > p[RP.w3_high + i]:
                    w, bound = p[RP.w3_high + i], 1.0
            s[w3 + i] = w
            s[RS.w3_at_bound + i] = bound
    return tau0, tau1, tau2


@njit(cache=True)
def _rate_asmc_axis(s, p, i, f, e, ndd, dt):
    """Axis i of the ASMC attitude law on s = e (RS_ASMC, RP_ASMC): its torque, then the
    Euler step of its switching gain."""
    a = -p[RP_ASMC.w1_nominal + i] * f + ndd - p[RP_ASMC.k + i] * e
    a -= s[RS_ASMC.k_hat + i] * _switch(e, p[RP_ASMC.boundary_layer])
    if s[RS_ASMC.frozen] == 0.0:
        s[RS_ASMC.k_hat + i] += p[RP_ASMC.gamma + i] * abs(e) * dt
    return p[RP_ASMC.inertia_kgm2 + i] * a


@njit(cache=True)
def sweep_sample(q, t_s):
    """The system-identification sweep at sim time t_s and its derivative (rad/s, rad/s^2):
    ArduPilot's SYSTEMID waveform (ArduCopter mode_systemid.cpp, AP_Math chirp): a sine
    that dwells two cycles at w_start, then sweeps exponentially to w_stop by the end of
    the record, in a raised-cosine window that fades in and out. q: the SID block."""
    t = t_s - q[SID.start_s]
    rec = q[SID.record_s]
    if t <= 0.0 or t > rec:
        return 0.0, 0.0
    mag, w0, w1 = q[SID.magnitude_radps], q[SID.w_start_radps], q[SID.w_stop_radps]
    t_in, t_c, t_out = q[SID.fade_in_s], q[SID.dwell_s], q[SID.fade_out_s]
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
    """One period of the inertia identifier (attitude.InertiaIdentifier) in s (IDS), q (IDP):
    a recursive least-squares fit per axis of I (filtered angular acceleration) = (filtered
    modelled torque), written into w3 (the rate law's w3_hat, projected to its bounds as the
    rate law does with pr, its RP block); sid is the SID block.

    The torque is modelled from the motor commands as sent (``motors``, applied since the
    last period) through a first-order motor model; the body rates and the torque go
    through the same band-pass (a first-order high-pass, then two first-order low-passes),
    so neither is differentiated unfiltered and constant torques (trim, a CG offset) drop
    out. The fit runs only while the excitation (a low-pass of the filtered acceleration's
    square) exceeds its threshold, with ``sweep only`` while a sweep runs on the axis (the
    excitation then comes from outside the loop), and the shell has not frozen adaptation;
    it forgets old data with the memory time constant while it runs."""
    torques = _id_motor_torque(s, q, motors, d, c, dt)
    rates = (rp, rq, rr)
    if s[IDS.set] == 0.0:  # the first period: each filter from the present
        for i in range(3):
            b = IDS.axes + IDA.size * i
            s[b + IDA.w_hp], s[b + IDA.t_hp] = rates[i], torques[i]
            s[b + IDA.gain] = q[IDP.p_init]
        s[IDS.set] = 1.0
    swept = -1.0  # the axis a sweep runs on now
    if sid[SID.on] != 0.0 and 0.0 < t_s - sid[SID.start_s] <= sid[SID.record_s]:
        swept = sid[SID.axis]
        # a new sweep, a new experiment: the fit's gain restarts
        if q[IDP.sweep_only] != 0.0 and s[IDS.sweep_start_s] != sid[SID.start_s]:
            s[IDS.sweep_start_s] = sid[SID.start_s]
            for i in range(3):
                s[IDS.axes + IDA.size * i + IDA.gain] = q[IDP.p_init]
    e_min = q[IDP.excitation_min_radps2] * q[IDP.excitation_min_radps2]
    for i in range(3):
        phi, y, excitation = _id_filter_axis(s, i, rates[i], torques[i], dt)
        gate = excitation > e_min and frozen == 0.0 and (q[IDP.sweep_only] == 0.0 or swept == i)
        s[IDS.gate + i] = 1.0 if gate else 0.0
        if gate:
            w3[i] = _id_fit_axis(s, q, pr, i, w3[i], phi, y)


@njit(cache=True)
def _id_motor_torque(s, q, motors, d, c, dt):
    """The identifier's motor model advanced by a period of ``motors`` (starting from them),
    after the filter coefficients for dt (computed again only when dt changes); returns the
    torque (FLU, N m) of the modelled thrusts."""
    m = IDS.motors_n
    if s[IDS.set] == 0.0:
        for j in range(4):
            s[m + j] = motors[j]
    if s[IDS.dt_s] != dt:  # the coefficients for this period (the same dt period after period)
        s[IDS.dt_s] = dt
        s[IDS.a_motor] = 1.0 - math.exp(-dt / q[IDP.motor_tau_s])
        s[IDS.a_lp] = 1.0 - math.exp(-2.0 * math.pi * q[IDP.lowpass_hz] * dt)
        s[IDS.a_hp] = 1.0 - math.exp(-2.0 * math.pi * q[IDP.highpass_hz] * dt)
        s[IDS.rho] = math.exp(-dt / q[IDP.memory_s])
        s[IDS.a_exc] = 1.0 - math.exp(-dt / q[IDP.excitation_window_s])
    am = s[IDS.a_motor]
    for j in range(4):
        s[m + j] += (motors[j] - s[m + j]) * am
    _, t0, t1, t2 = wrench(d, c, s[m], s[m + 1], s[m + 2], s[m + 3])
    return t0, t1, t2


@njit(cache=True)
def _id_filter_axis(s, i, rate, torque, dt):
    """Axis i's band-passes of the body rate and of the modelled torque, one period on;
    returns the filtered angular acceleration over the period (rad/s^2), the filtered torque
    at mid-period (N m) and the excitation measure (rad^2/s^4)."""
    b = IDS.axes + IDA.size * i
    a_lp, a_hp = s[IDS.a_lp], s[IDS.a_hp]
    s[b + IDA.w_hp] += (rate - s[b + IDA.w_hp]) * a_hp
    s[b + IDA.w_l1] += (rate - s[b + IDA.w_hp] - s[b + IDA.w_l1]) * a_lp
    dw = (s[b + IDA.w_l1] - s[b + IDA.w_l2]) * a_lp
    s[b + IDA.w_l2] += dw
    phi = dw / dt
    s[b + IDA.t_hp] += (torque - s[b + IDA.t_hp]) * a_hp
    s[b + IDA.t_l1] += (torque - s[b + IDA.t_hp] - s[b + IDA.t_l1]) * a_lp
    dtq = (s[b + IDA.t_l1] - s[b + IDA.t_l2]) * a_lp
    y = s[b + IDA.t_l2] + 0.5 * dtq
    s[b + IDA.t_l2] += dtq
    s[b + IDA.excitation] += (phi * phi - s[b + IDA.excitation]) * s[IDS.a_exc]
    return phi, y, s[b + IDA.excitation]


@njit(cache=True)
def _id_fit_axis(s, q, pr, i, w, phi, y):
    """One recursive least-squares step of axis i's w3_hat (w) on y = I phi, with forgetting;
    returns it projected to the rate law's bounds (pr, its RP block)."""
    b = IDS.axes + IDA.size * i
    rho = s[IDS.rho]
    pp = s[b + IDA.gain]
    k = pp * phi / (rho + phi * phi * pp)
    w = w + k * (y - w * phi)
    s[b + IDA.gain] = _min((pp - k * phi * pp) / rho, q[IDP.p_max])
    if pr[RP.bounds_on] != 0.0:
        if w < pr[RP.w3_low + i]:
            w = pr[RP.w3_low + i]
        elif w > pr[RP.w3_high + i]:
            w = pr[RP.w3_high + i]
    return w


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
    """QuadXMixer.mix into out (4 motor thrusts) and sat (the SAT layout)."""
    a = 0.25 * thrust_n
    bp = 0.25 * tp / d
    bq = 0.25 * tq / d
    br = 0.25 * tr / c
    m0, m1, m2, m3 = a - bp - bq - br, a + bp + bq - br, a + bp - bq + br, a - bp + bq + br
    if not max_on or (0.0 <= m0 <= max_n and 0.0 <= m1 <= max_n and 0.0 <= m2 <= max_n
                      and 0.0 <= m3 <= max_n):
        out[0], out[1], out[2], out[3] = m0, m1, m2, m3
        _put_sat(sat, 1.0, 0.0, 1.0, 0.0)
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
    _put_sat(sat, k, shift, scale, 1.0)


@njit(cache=True)
def _put_sat(sat, yaw_scale, thrust_shift_n, roll_pitch_scale, saturated):
    """A Saturation report into sat (SAT)."""
    sat[SAT.yaw_scale], sat[SAT.thrust_shift_n] = yaw_scale, thrust_shift_n
    sat[SAT.roll_pitch_scale], sat[SAT.saturated] = roll_pitch_scale, saturated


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
        _put_sat(sat, 1.0, 0.0, 1.0, 0.0)
        return
    u, tp, tq, tr = wrench(d, c, t1, t2, t3, t4)
    mix(d, c, u, tp, tq, tr, max_on, max_n, raise_on, raise_max_n, out, sat)


@njit(cache=True)
def _lag_limit(s, p, c0, c1, c2, c3, raise_on, raise_max_n, out):
    """The lag compensator's command within the motor limits: with the mixer's priority
    (``mixer on``) or clipped motor by motor; its report into s's sat (LS, LP)."""
    sat = s[LS.sat:LS.sat + SAT.size]
    if p[LP.mixer_on] != 0.0:
        limit_motors(p[LP.arm_d_m], p[LP.yaw_c_m], c0, c1, c2, c3, p[LP.limit_on] != 0.0, p[LP.max_n], raise_on,
                     raise_max_n, out, sat)
        return
    out[0], out[1], out[2], out[3] = c0, c1, c2, c3
    if p[LP.limit_on] == 0.0:
        return
    hi = p[LP.max_n]
    o0, o1, o2, o3 = _min(_max(c0, 0.0), hi), _min(_max(c1, 0.0), hi), _min(_max(c2, 0.0), hi), _min(_max(c3, 0.0), hi)
    out[0], out[1], out[2], out[3] = o0, o1, o2, o3
    clipped = not (o0 == c0 and o1 == c1 and o2 == c2 and o3 == c3)
    _put_sat(sat, 1.0, 0.0, 1.0, 1.0 if clipped else 0.0)


@njit(cache=True)
def lag_update(s, p, d0, d1, d2, d3, dt, raise_on, raise_max_n, out):
    """LagCompensator.update into out (4 motor commands); s (LS), p (LP)."""
    m = LS.model_n
    if s[LS.model_set] == 0.0:
        s[m], s[m + 1], s[m + 2], s[m + 3], s[LS.model_set] = d0, d1, d2, d3, 1.0
        _lag_limit(s, p, d0, d1, d2, d3, raise_on, raise_max_n, out)
        return
    tau = p[LP.tau_s]
    if p[LP.boost_on] == 0.0:
        a = 1.0 - math.exp(-dt / tau)
        _lag_limit(s, p, s[m] + (d0 - s[m]) / a, s[m + 1] + (d1 - s[m + 1]) / a, s[m + 2] + (d2 - s[m + 2]) / a,
                   s[m + 3] + (d3 - s[m + 3]) / a, raise_on, raise_max_n, out)
        for i in range(4):
            s[m + i] += (out[i] - s[m + i]) * a
        return
    n = p[LP.boost_max]
    a = 1.0 - math.exp(-dt * n / tau)
    s[m] += (d0 - s[m]) * a
    s[m + 1] += (d1 - s[m + 1]) * a
    s[m + 2] += (d2 - s[m + 2]) * a
    s[m + 3] += (d3 - s[m + 3]) * a
    _lag_limit(s, p, d0 + (n - 1.0) * (d0 - s[m]), d1 + (n - 1.0) * (d1 - s[m + 1]),
               d2 + (n - 1.0) * (d2 - s[m + 2]), d3 + (n - 1.0) * (d3 - s[m + 3]), raise_on, raise_max_n, out)


# --- the cascade (fcu.flight.FlightCore) --------------------------------------------------------

@njit(cache=True)
def _tick(ti, now_us, i_next, i_has_last, i_last, period):
    """Is the loop due at now_us? Then its dt (the time since its last update, within half
    and twice its period; its period the first time) and the next time."""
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
    ti[I.now] = now_us
    if ti[I.started] == 0:
        ti[I.started] = 1
        ti[I.next_outer] = now_us
        ti[I.next_inner] = now_us
    return _tick(ti, now_us, I.next_outer, I.has_last_outer, I.last_outer, ti[I.outer_period])


@njit(cache=True)
def tick_inner(ti, now_us):
    return _tick(ti, now_us, I.next_inner, I.has_last_inner, I.last_inner, ti[I.inner_period])


@njit(cache=True)
def outer_due(ti, now_us):
    """Will the next ``core_step`` at now_us run the outer loop (sample the reference)?"""
    return ti[I.started] == 0 or now_us >= ti[I.next_outer]


@njit(cache=True)
def apply_freeze(x):
    """The adaptation freeze (FlightCore, module docstring): the mass law while the
    collective or roll/pitch gave, the rate law while any torque gave, or the shell's."""
    shell = x[X.shell_frozen] != 0.0
    rp = x[X.sat + SAT.roll_pitch_scale] < 1.0
    x[X.thrust + TS.frozen] = 1.0 if shell or x[X.sat + SAT.thrust_shift_n] != 0.0 or rp else 0.0
    x[X.rate + RS.frozen] = 1.0 if shell or x[X.sat + SAT.yaw_scale] < 1.0 or rp else 0.0


@njit(cache=True)
def outer(x, p, pos, vel, eul, rate, dt):
    """The outer loop of every controller but PX4: the thrust law, then eq. 9/19 on the
    predicted acceleration and jerk."""
    ref = x[X.ref:X.ref + REF.size]
    ph, th, ps = eul
    m_hat = x[X.thrust + TS.m_hat_kg]
    drag_z = 0.0
    integral = p[P.position + PP.integral_on] != 0.0
    ig = X.position + PS.integral_mps2
    if p[P.drag_on] != 0.0:
        fb0, fb1 = x[X.fb_h_mps2], x[X.fb_h_mps2 + 1]
        if integral:  # the steady part of the feedback, without its transients
            fb0, fb1 = -x[ig], -x[ig + 1]
        drag_z = drag_force_z(p[P.drag_kd_n_per_mps], p[P.drag_kz_n_per_mps], ph, th, ps, fb0, fb1, vel[2],
                              m_hat, x[X.thrust_n], p[P.weight_nom_n], p[P.half])
    tilt_cos = math.cos(ph) * math.cos(th)
    u = thrust_update(x[X.thrust:X.thrust + TS.size], p[P.thrust:P.thrust + TP.size],
                      pos[2] - ref[REF.pos_zup_m + 2], vel[2] - ref[REF.vel_zup_mps + 2], ref[REF.acc_zup_mps2 + 2],
                      tilt_cos, dt, drag_z)
    x[X.thrust_n] = u
    max_n = p[P.max_n]
    u_fly = u if p[P.max_on] == 0.0 else _min(_max(u, 0.0), 4.0 * max_n)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_zyx(ph, th, ps)
    k = u_fly / _max(m_hat, p[P.mass_floor_kg])
    rp, rq = rate[0], rate[1]
    acc = (r02 * k, r12 * k, r22 * k - p[P.g_mps2])
    if integral:
        # With integral action, what it holds against (a steady push per unit mass, the
        # wind's drag) acts too: the horizontal acceleration predicted from the thrust alone
        # is off by it, and eq. 19's attitude-target derivatives with it (in a 2 m/s wind
        # the pitch trailed its target by 6.7 deg on average, 0.07 deg with this).
        acc = (acc[0] + x[ig], acc[1] + x[ig + 1], acc[2])
    v0, v1, v2 = rq * k, -rp * k, 0.0
    jerk = (r00 * v0 + r01 * v1 + r02 * v2, r10 * v0 + r11 * v1 + r12 * v2, r20 * v0 + r21 * v1 + r22 * v2)
    position_update(x[X.position:X.position + PS.size], p[P.position:P.position + PP.size], pos, vel, acc, jerk,
                    ref, dt, x[X.thrust + TS.frozen] == 0.0, x[X.tgt:X.tgt + TGT.size])
    x[X.fb_h_mps2] = x[X.tgt + TGT.accel_cmd_zup_mps2] - ref[REF.acc_zup_mps2]
    x[X.fb_h_mps2 + 1] = x[X.tgt + TGT.accel_cmd_zup_mps2 + 1] - ref[REF.acc_zup_mps2 + 1]


@njit(cache=True)
def post_mix(x, ti, p, raise_max_n, vz, dt):
    """After the laws (every controller): the mixer, the lag compensator, the overload watch
    and the freeze for the laws' next updates."""
    sat = x[X.sat:X.sat + SAT.size]
    m = x[X.motors_n:X.motors_n + 4]
    mix(p[P.arm_d_m], p[P.yaw_c_m], x[X.thrust_n], x[X.torque_nm], x[X.torque_nm + 1], x[X.torque_nm + 2],
        p[P.max_on] != 0.0, p[P.max_n], True, raise_max_n, m, sat)
    saturated = sat[SAT.saturated] != 0.0
    if p[P.lag_on] != 0.0:
        lag_update(x[X.lag:X.lag + LS.size], p[P.lag:P.lag + LP.size], m[0], m[1], m[2], m[3], dt, True,
                   raise_max_n, m)
        saturated = saturated or x[X.lag + LS.sat + SAT.saturated] != 0.0
    x[X.saturated] = 1.0 if saturated else 0.0
    # the overload watch: the collective at the top OVERLOAD_HOLD_S without climbing
    now_us = ti[I.now]
    if sat[SAT.thrust_shift_n] >= 0.0:
        if ti[I.has_top] != 0 or x[X.overloaded] != 0.0:
            ti[I.has_top] = 0
            x[X.overloaded] = 0.0
    elif ti[I.has_top] == 0:
        ti[I.has_top] = 1
        ti[I.top_since] = now_us
        x[X.top_vz0_mps] = vz
    elif now_us - ti[I.top_since] >= OVERLOAD_HOLD_S * 1e6:
        x[X.overloaded] = 1.0 if vz <= x[X.top_vz0_mps] else 0.0
    apply_freeze(x)


@njit(cache=True)
def inner(x, ti, p, eul, rate, vz, t_s, dt):
    """The inner loop of every controller but PX4: the target as the inner loop sees it, the
    angle loop, the sweep, the inertia identifier, the rate law, then ``post_mix``."""
    itgt = _inner_target(x, ti, p)
    ph, th, ps = eul
    rp, rq, rr = rate
    e, de, dde = TGT.euler_zup_rad, TGT.euler_rate_zup_radps, TGT.euler_acc_zup_radps2
    n0, n1, n2, nd0, nd1, nd2 = angle_update(x[X.angle:X.angle + AS.size], p[P.angle:P.angle + AP.size], ph, th,
                                             ps, rp, rq, rr, itgt[e], itgt[e + 1], itgt[e + 2], itgt[de],
                                             itgt[de + 1], itgt[de + 2], itgt[dde], itgt[dde + 1], itgt[dde + 2], dt)
    _put3(x, X.rate_d_radps, n0, n1, n2)
    sid = p[P.sweep:P.sweep + SID.size]
    if sid[SID.on] != 0.0:  # the system-identification sweep rides on one axis' rate target
        c, dc = sweep_sample(sid, t_s)
        axis = sid[SID.axis]
        if axis == 0.0:
            n0, nd0 = n0 + c, nd0 + dc
        elif axis == 1.0:
            n1, nd1 = n1 + c, nd1 + dc
        else:
            n2, nd2 = n2 + c, nd2 + dc
        _put3(x, X.rate_d_radps, n0, n1, n2)
    z0, z1, z2 = 0.0, 0.0, 0.0
    if p[P.zeta] == 1.0:
        z0, z1, z2 = zeta_eq37(t_s)
    rs, rpar = x[X.rate:X.rate + RS.size], p[P.rate:P.rate + RP.size]
    if p[P.inertia_id + IDP.on] != 0.0:  # before the rate law: w3_hat as identified up to now, this period's torque
        inertia_id_update(x[X.inertia_id:X.inertia_id + IDS.size], p[P.inertia_id:P.inertia_id + IDP.size],
                          rs[RS.w3_hat:RS.w3_hat + 3], rpar, sid, rp, rq, rr, x[X.out_n:X.out_n + 4],
                          p[P.arm_d_m], p[P.yaw_c_m], x[X.shell_frozen], t_s, dt)
    t0, t1, t2 = rate_update(rs, rpar, rp, rq, rr, n0, n1, n2, nd0, nd1, nd2, z0, z1, z2, dt)
    _put3(x, X.torque_nm, t0, t1, t2)
    post_mix(x, ti, p, RAISE_HOVER_FRACTION * x[X.thrust + TS.m_hat_kg] * p[P.g_mps2], vz, dt)


@njit(cache=True)
def _inner_target(x, ti, p):
    """The attitude target as the inner loop sees it (x's itgt): the outer loop's last,
    extrapolated to now with ``extrapolate`` on."""
    tgt = x[X.tgt:X.tgt + TGT.size]
    itgt = x[X.itgt:X.itgt + TGT.size]
    for i in range(TGT.size):  # itgt[:] = tgt, without numba's slice-assignment machinery (1.5 s to compile)
        itgt[i] = tgt[i]
    if p[P.extrapolate] != 0.0:
        dt_hold = (ti[I.now] - ti[I.last_outer]) * 1e-6
        if dt_hold != 0.0:
            e, de, dde = TGT.euler_zup_rad, TGT.euler_rate_zup_radps, TGT.euler_acc_zup_radps2
            e0, e1, e2, d0, d1, d2 = extrapolate(tgt[e], tgt[e + 1], tgt[e + 2], tgt[de], tgt[de + 1], tgt[de + 2],
                                                 tgt[dde], tgt[dde + 1], tgt[dde + 2], dt_hold)
            _put3(itgt, e, e0, e1, e2)
            _put3(itgt, de, d0, d1, d2)
    ti[I.has_itgt] = 1
    return itgt


@njit(cache=True)
def delay_push(x, ti):
    """The output delay of delay_steps periods: the mixer's command in, the command sent
    out (before the line fills, the first command, held)."""
    n = ti[I.delay_steps]
    cap = n + 1
    length, head = ti[I.delay_len], ti[I.delay_head]
    j = X.delay + 4 * ((head + length) % cap)
    for i in range(4):
        x[j + i] = x[X.motors_n + i]
    length += 1
    if length > n:
        j = X.delay + 4 * head
        for i in range(4):
            x[X.out_n + i] = x[j + i]
        head = (head + 1) % cap
        length -= 1
    elif length == 1:
        for i in range(4):
            x[X.out_n + i] = x[X.motors_n + i]
    ti[I.delay_len], ti[I.delay_head] = length, head


@njit(cache=True)
def core_step(x, ti, p, pos, vel, eul, rate, now_us):
    """FlightCore.step for every controller but PX4: each loop that is due, the delay line.
    The reference sample is x's ref (written by the caller, or sampled here for the paper
    trajectory). Returns the command sent (4 motor thrusts, N)."""
    due, dt = tick_outer(ti, now_us)
    t_s = now_us * 1e-6
    if due:
        if p[P.ref_kind] == REF_PAPER:
            paper_sample(p[P.traj:P.traj + TRAJ.size], t_s, x[X.ref:X.ref + REF.size])
        ti[I.has_ref] = 1
        outer(x, p, pos, vel, eul, rate, dt)
    due, dt = tick_inner(ti, now_us)
    if due:
        inner(x, ti, p, eul, rate, vel[2], t_s, dt)
        delay_push(x, ti)
    o = X.out_n
    return x[o], x[o + 1], x[o + 2], x[o + 3]
