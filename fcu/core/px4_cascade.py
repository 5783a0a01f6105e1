"""The PX4-style baseline (controller "px4-cascade"): PX4's multicopter cascade, in zup / FLU.

The laws follow PX4-Autopilot (cited per class):
    P position -> PID velocity -> acceleration setpoint (+ the reference's feed-forward)
    -> normalised thrust vector with the hover thrust (PositionControl)
    -> attitude setpoint (ControlMath::bodyzToAttitude, limitTilt)
    -> quaternion attitude P with yaw weight (AttitudeControl)
    -> rate PID, D on the filtered gyro derivative, integrator limits (RateControl)
    -> normalised torque -> N m -> the project's mixer (FlightCore).
The hover thrust comes from PX4's zero-order hover-thrust EKF (ZeroOrderHoverThrustEkf), fed
with the *measured* vertical acceleration (a filtered finite difference of the measured
vertical velocity: the state carries no acceleration; PX4 uses the EKF's ``az``) and the
vertical component of the collective the mixer allocated (PX4: ``thrust_allocated``).

PX4 works in NED/FRD; every formula here is the same law written in zup/FLU (z up, so the
thrust vector points up and gravity is -g z). Thrust is normalised (1 = 4 T_max), torque is
PX4's normalised torque (``Px4Gains`` says how it becomes N m). Pure: no I/O, time is dt_s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from contract.frames import quat_mul
from fcu.config import Px4Gains, VehicleModel
from fcu.core.attitude import RateStatus
from fcu.core.thrust import ThrustStatus

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


# --- small vector and quaternion helpers (q_wxyz, Hamilton, R(q) maps body into world) ---

def _norm(v: Vec3) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(v: Vec3) -> Vec3:
    n = _norm(v)
    return (v[0] / n, v[1] / n, v[2] / n)


def qinv(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def qcanonical(q: Quat) -> Quat:
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def qzaxis(q: Quat) -> Vec3:
    """The body z axis in the world frame (third column of R(q))."""
    w, x, y, z = q
    return (2.0 * (w * y + x * z), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z)


def qrotate(q: Quat, v: Vec3) -> Vec3:
    r = quat_mul(quat_mul(q, (0.0, *v)), qinv(q))
    return (r[1], r[2], r[3])


def quat_between(a: Vec3, b: Vec3) -> Quat:
    """The shortest rotation taking unit vector a onto unit vector b (matrix::Quaternion(a, b))."""
    c = _cross(a, b)
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    if d < -1.0 + 1e-6:  # opposite: any axis normal to a
        axis = _cross(a, (1.0, 0.0, 0.0)) if abs(a[0]) < 0.9 else _cross(a, (0.0, 1.0, 0.0))
        ax = _unit(axis)
        return (0.0, *ax)
    q = (d + math.sqrt(d * d + _norm(c) ** 2), *c)
    n = math.sqrt(sum(x * x for x in q))
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_from_rotation(R: tuple[Vec3, Vec3, Vec3]) -> Quat:
    """Rotation matrix (rows) -> q_wxyz (Shepperd)."""
    tr = R[0][0] + R[1][1] + R[2][2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (R[2][1] - R[1][2]) / s, (R[0][2] - R[2][0]) / s, (R[1][0] - R[0][1]) / s)
    elif R[0][0] > R[1][1] and R[0][0] > R[2][2]:
        s = 2.0 * math.sqrt(1.0 + R[0][0] - R[1][1] - R[2][2])
        q = ((R[2][1] - R[1][2]) / s, 0.25 * s, (R[0][1] + R[1][0]) / s, (R[0][2] + R[2][0]) / s)
    elif R[1][1] > R[2][2]:
        s = 2.0 * math.sqrt(1.0 + R[1][1] - R[0][0] - R[2][2])
        q = ((R[0][2] - R[2][0]) / s, (R[0][1] + R[1][0]) / s, 0.25 * s, (R[1][2] + R[2][1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + R[2][2] - R[0][0] - R[1][1])
        q = ((R[1][0] - R[0][1]) / s, (R[0][2] + R[2][0]) / s, (R[1][2] + R[2][1]) / s, 0.25 * s)
    return qcanonical(q)


def _lpf_alpha(cutoff_hz: float, dt_s: float) -> float:
    # First-order low-pass (PX4's IMU filters are 2nd-order Butterworth; first order here).
    return dt_s / (dt_s + 1.0 / (2.0 * math.pi * cutoff_hz))


# --- airframe conversion ---

@dataclass(frozen=True, slots=True)
class Px4Airframe:
    """How PX4's normalised units map to this airframe (from the vehicle config)."""

    thrust_total_max_n: float  # normalised thrust 1 (4 T_max)
    torque_per_unit_nm: Vec3  # normalised torque 1 per axis (N m)
    hover_thrust_nominal: float  # m0 g / (4 T_max)
    gravity_mps2: float

    @classmethod
    def of(cls, gains: Px4Gains, vehicle: VehicleModel) -> Px4Airframe:
        g = vehicle.gravity_mps2
        t_max = vehicle.motor_thrust_max_n
        if t_max is None:
            t_max = gains.unlimited_thrust_to_weight * vehicle.mass_nominal_kg * g / 4.0
        if gains.torque_scaling == "reference":
            # The angular acceleration one unit of PX4 torque gives on the reference airframe
            # (2 T_max x offset for roll/pitch, 2 T_max c for yaw: PX4's allocation
            # normalises so that a unit command moves opposite motors by +-T_max / 2), times
            # our inertia: the rate loop keeps the bandwidth PX4's defaults were tuned for.
            tr = 2.0 * gains.ref_rotor_thrust_max_n
            alpha = (tr * gains.ref_rotor_offset_m / gains.ref_inertia_kgm2[0],
                     tr * gains.ref_rotor_offset_m / gains.ref_inertia_kgm2[1],
                     tr * gains.ref_yaw_moment_per_thrust_m / gains.ref_inertia_kgm2[2])
            per_unit = tuple(a * i for a, i in zip(alpha, vehicle.inertia_nominal_kgm2, strict=True))
        else:
            d = vehicle.arm_length_m / math.sqrt(2.0)
            per_unit = (2.0 * t_max * d, 2.0 * t_max * d, 2.0 * t_max * vehicle.yaw_moment_per_thrust_m)
        return cls(4.0 * t_max, per_unit, vehicle.mass_nominal_kg * g / (4.0 * t_max), g)

    def mass_equivalent_kg(self, hover_thrust: float) -> float:
        """m = hover_thrust 4 T_max / g: the mass the hover thrust holds up."""
        return hover_thrust * self.thrust_total_max_n / self.gravity_mps2


# --- hover-thrust estimator ---

class HoverThrustEkf:
    """PX4's ZeroOrderHoverThrustEkf (src/modules/mc_hover_thrust_estimator/
    zero_order_hover_thrust_ekf.cpp): one state, the hover thrust h, constant.

    Measurement a_z = g T / h - g (zup, up positive; T the vertical normalised thrust);
    H = -g T / h^2. The NIS gate (HTE_ACC_GATE) rejects outliers; a persistent one-sided
    rejection (low-passed signed test ratio > 0.2, 1 s) bumps the state variance so a
    payload step is picked up; the measurement variance is learnt (2 s, clamped to
    [1, 400] (m/s^2)^2). Process noise HTE_HT_NOISE^2 is added as P += Q dt^2, as PX4 does.
    """

    LPF_TAU_S = 1.0  # _lpf_time_constant
    NOISE_TAU_S = 2.0  # _noise_learning_time_constant
    ACC_VAR0 = 5.0  # resetAccelNoise()

    def __init__(self, gains: Px4Gains, hover_thrust0: float, gravity_mps2: float) -> None:
        self.gains = gains
        self.g = gravity_mps2
        self.hover_thrust0 = hover_thrust0
        self.reset()

    def reset(self) -> None:
        self.hover_thr = min(max(self.hover_thrust0, 0.1), 0.9)
        self.state_var = self.gains.hte_ht_err_init ** 2
        self.acc_var = self.ACC_VAR0
        self.acc_var_scale = 1.0
        self.residual_lpf = 0.0
        self.signed_ratio_lpf = 0.0
        self.innov = 0.0
        self.innov_var = 0.0
        self.test_ratio = 0.0
        self.dt_s = 0.02

    def predict(self, dt_s: float) -> None:
        self.state_var += self.gains.hte_ht_noise ** 2 * dt_s * dt_s
        self.dt_s = dt_s

    def set_measurement_noise_scale(self, scale: float) -> None:
        self.acc_var_scale = scale * scale

    def fuse_acc_z(self, acc_z_up_mps2: float, thrust_up: float) -> None:
        g, h = self.g, self.hover_thr
        H = -g * thrust_up / (h * h)
        R = self.acc_var * self.acc_var_scale
        innov_var = max(H * self.state_var * H + R, R)
        innov = acc_z_up_mps2 - (g * thrust_up / h - g)
        K = self.state_var * H / innov_var
        gate = self.gains.hte_acc_gate
        ratio = innov * innov / (gate * gate * innov_var)
        residual = innov
        if ratio < 1.0:
            self.hover_thr = min(max(h + K * innov, 0.1), 0.9)
            self.state_var = min(max((1.0 - K * H) * self.state_var, 1e-10), 1.0)
            residual = acc_z_up_mps2 - (g * thrust_up / self.hover_thr - g)
        elif abs(self.signed_ratio_lpf) > 0.2:
            # Rejected for a while: the hover thrust jumped (a payload) or the filter drifts.
            self.state_var += 1e3 * self.gains.hte_ht_noise ** 2 * self.dt_s
        dt = self.dt_s
        a = dt / (self.LPF_TAU_S + dt)
        self.residual_lpf = (1.0 - a) * self.residual_lpf + a * residual
        signed = math.copysign(ratio, innov)
        self.signed_ratio_lpf = (1.0 - a) * self.signed_ratio_lpf + a * min(max(signed, -1.0), 1.0)
        a = dt / (self.NOISE_TAU_S + dt)
        res = residual - self.residual_lpf
        self.acc_var = min(max((1.0 - a) * self.acc_var + a * (res * res + H * self.state_var * H), 1.0), 400.0)
        self.innov, self.innov_var, self.test_ratio = innov, innov_var, ratio


class Px4HoverThrust:
    """The "thrust law" slot of FlightCore for px4: the hover-thrust estimator as PX4's
    mc_hover_thrust_estimator module runs it (only while not frozen, i.e. armed and in air;
    the measurement noise is inflated beyond HTE_VZ_THR / HTE_VXY_THR). ``status`` reports
    the estimate as an equivalent mass."""

    adaptive = True

    def __init__(self, gains: Px4Gains, airframe: Px4Airframe) -> None:
        self.airframe = airframe
        h0 = airframe.hover_thrust_nominal if gains.thr_hover is None else gains.thr_hover
        self.ekf = HoverThrustEkf(gains, h0, airframe.gravity_mps2)
        self.gains = gains
        self.frozen = False

    def reset(self) -> None:
        self.ekf.reset()

    @property
    def hover_thrust(self) -> float:
        return self.ekf.hover_thr

    def update(self, acc_z_up_mps2: float, thrust_up: float, vel_zup_mps: Vec3, dt_s: float) -> None:
        if self.frozen or not 0.001 < dt_s < 1.0:
            return
        gk = self.gains
        self.ekf.predict(dt_s)
        kz = max(abs(vel_zup_mps[2]) - gk.hte_vz_thr_mps + 1.0, 1.0)
        kxy = max(math.hypot(vel_zup_mps[0], vel_zup_mps[1]) - gk.hte_vxy_thr_mps + 1.0, 1.0)
        self.ekf.set_measurement_noise_scale(max(kxy, kz))
        self.ekf.fuse_acc_z(acc_z_up_mps2, thrust_up)

    @property
    def mass_est_kg(self) -> float:
        """The hover thrust as an equivalent mass (kg)."""
        return self.airframe.mass_equivalent_kg(self.ekf.hover_thr)

    def status(self) -> ThrustStatus:
        h = self.ekf.hover_thr
        return ThrustStatus(self.airframe.mass_equivalent_kg(h), h in (0.1, 0.9), self.frozen)


# --- position and velocity control ---

class Px4PositionControl:
    """PX4's PositionControl (src/modules/mc_pos_control/PositionControl/PositionControl.cpp):

    v_sp = v_ff + K_p (p_sp - p), limited (horizontal prioritises the position part, ControlMath::
    constrainXY; vertical to MPC_Z_VEL_MAX_UP/DN);
    a_sp = a_ff + K_v,p (v_sp - v) + int - K_v,d a (D on the measured acceleration);
    thrust direction from (a_x, a_y, g), tilt limited (limitTilt), collective
    (a_z + g) h / g projected on it, >= MPC_THR_MIN; vertical thrust first, then what is
    left horizontally keeping MPC_THR_XY_MARG; anti-windup: vertical freeze at the limits,
    horizontal tracking anti-windup (gain 2 / K_v,p). A new hover thrust keeps the thrust
    continuous by moving the z integrator (updateHoverThrust).
    """

    def __init__(self, gains: Px4Gains, gravity_mps2: float, hover_thrust: float) -> None:
        self.gains = gains
        self.g = gravity_mps2
        self.hover_thrust0 = hover_thrust
        self.reset()

    def reset(self) -> None:
        self.vel_int: list[float] = [0.0, 0.0, 0.0]
        self.hover_thrust = self.hover_thrust0
        self.acc_sp: Vec3 = (0.0, 0.0, 0.0)
        self.thr_sp: Vec3 = (0.0, 0.0, self.hover_thrust0)

    def update_hover_thrust(self, hover_thrust: float) -> None:
        # PositionControl::updateHoverThrust: the same thrust before and after.
        g, az = self.g, self.acc_sp[2]
        self.vel_int[2] += (az + g) * self.hover_thrust / hover_thrust - g - az
        self.hover_thrust = hover_thrust

    def update(self, pos_zup_m: Vec3, vel_zup_mps: Vec3, acc_zup_mps2: Vec3, pos_sp: Vec3,
               vel_ff: Vec3, acc_ff: Vec3, dt_s: float) -> Vec3:
        """Returns the normalised thrust vector (zup)."""
        gk, g, h = self.gains, self.g, self.hover_thrust
        kp = (gk.xy_p_per_s, gk.xy_p_per_s, gk.z_p_per_s)
        vp = tuple(kp[i] * (pos_sp[i] - pos_zup_m[i]) for i in range(3))
        # constrainXY: the position part first, then as much feed-forward as fits.
        vx, vy = _constrain_xy((vp[0], vp[1]), (vel_ff[0], vel_ff[1]), gk.vel_xy_max_mps)
        vz = min(max(vp[2] + vel_ff[2], -gk.vel_down_max_mps), gk.vel_up_max_mps)
        vel_sp = (vx, vy, vz)
        kvp = (gk.xy_vel_p_per_s, gk.xy_vel_p_per_s, gk.z_vel_p_per_s)
        kvi = (gk.xy_vel_i_per_s2, gk.xy_vel_i_per_s2, gk.z_vel_i_per_s2)
        kvd = (gk.xy_vel_d, gk.xy_vel_d, gk.z_vel_d)
        err = [vel_sp[i] - vel_zup_mps[i] for i in range(3)]
        acc = tuple(acc_ff[i] + kvp[i] * err[i] + self.vel_int[i] - kvd[i] * acc_zup_mps2[i] for i in range(3))
        self.acc_sp = acc
        # _accelerationControl: standard gravity for the direction.
        bz = _unit((acc[0], acc[1], g))
        bz = _limit_tilt(bz, gk.tilt_max_rad)
        collective = (acc[2] + g) * (h / g) / bz[2]
        collective = max(collective, gk.thr_min)
        thr = [bz[0] * collective, bz[1] * collective, bz[2] * collective]
        # vertical anti-windup (zup: thrust up positive)
        if (thr[2] <= gk.thr_min and err[2] <= 0.0) or (thr[2] >= gk.thr_max and err[2] >= 0.0):
            err[2] = 0.0
        # vertical first, keeping a horizontal margin
        xy = math.hypot(thr[0], thr[1])
        z_max = math.sqrt(gk.thr_max ** 2 - min(xy, gk.thr_xy_margin) ** 2)
        thr[2] = min(thr[2], z_max)
        xy_max_sq = gk.thr_max ** 2 - thr[2] ** 2
        xy_max = math.sqrt(xy_max_sq) if xy_max_sq > 0.0 else 0.0
        if xy > xy_max:
            thr[0], thr[1] = thr[0] / xy * xy_max, thr[1] / xy * xy_max
        # horizontal tracking anti-windup
        prod = (thr[0] * g / h, thr[1] * g / h)
        if acc[0] ** 2 + acc[1] ** 2 > prod[0] ** 2 + prod[1] ** 2:
            lim = prod
        else:
            lim = (acc[0], acc[1])
        arw = 2.0 / gk.xy_vel_p_per_s
        err[0] -= arw * (acc[0] - lim[0])
        err[1] -= arw * (acc[1] - lim[1])
        for i in range(3):
            self.vel_int[i] += err[i] * kvi[i] * dt_s
        self.thr_sp = (thr[0], thr[1], thr[2])
        return self.thr_sp


def _constrain_xy(v0: tuple[float, float], v1: tuple[float, float], vmax: float) -> tuple[float, float]:
    """ControlMath::constrainXY: v0 + v1 limited to vmax, v0 kept first."""
    s = (v0[0] + v1[0], v0[1] + v1[1])
    if math.hypot(*s) <= vmax:
        return s
    n0 = math.hypot(*v0)
    if n0 >= vmax:
        return (v0[0] / n0 * vmax, v0[1] / n0 * vmax)
    n1 = math.hypot(*v1)
    if n1 < 1e-12:
        return v0
    # the largest k with |v0 + k u1| = vmax, u1 = v1 / |v1|
    u = (v1[0] / n1, v1[1] / n1)
    b = v0[0] * u[0] + v0[1] * u[1]
    k = -b + math.sqrt(b * b + vmax * vmax - n0 * n0)
    return (v0[0] + k * u[0], v0[1] + k * u[1])


def _limit_tilt(body_z: Vec3, tilt_max_rad: float) -> Vec3:
    """ControlMath::limitTilt against world up."""
    d = min(max(body_z[2], -1.0), 1.0)
    angle = math.acos(d)
    if angle <= tilt_max_rad:
        return body_z
    rej = (body_z[0], body_z[1], 0.0)
    n = _norm(rej)
    if n < 1e-12:
        return body_z
    s = math.sin(tilt_max_rad) / n
    return (rej[0] * s, rej[1] * s, math.cos(tilt_max_rad))


def thrust_to_attitude(thr_zup: Vec3, yaw_rad: float) -> Quat:
    """ControlMath::bodyzToAttitude in zup/FLU: body z along the thrust, body x from the
    heading's left axis y_C = (-sin psi, cos psi, 0): x = y_C x z, y = z x x."""
    n = _norm(thr_zup)
    z = (0.0, 0.0, 1.0) if n < 1e-9 else (thr_zup[0] / n, thr_zup[1] / n, thr_zup[2] / n)
    y_c = (-math.sin(yaw_rad), math.cos(yaw_rad), 0.0)
    x = _cross(y_c, z)
    if z[2] < 0.0:
        x = (-x[0], -x[1], -x[2])
    if abs(z[2]) < 1e-6:  # thrust horizontal: PX4 picks body x along world up
        x = (0.0, 0.0, 1.0)
    x = _unit(x)
    y = _cross(z, x)
    R = ((x[0], y[0], z[0]), (x[1], y[1], z[1]), (x[2], y[2], z[2]))
    return quat_from_rotation(R)


# --- attitude control ---

class Px4AttitudeControl:
    """PX4's AttitudeControl (src/modules/mc_att_control/AttitudeControl/AttitudeControl.cpp),
    Brescianini, Hehn and D'Andrea (2013): the tilt (reduced attitude) first, the yaw error
    scaled by MC_YAW_WEIGHT (its gain divided by it), e = 2 sign(q_e,w) q_e,xyz, rate_sp =
    K e + the yaw rate feed-forward on the world z axis, limited to MC_*RATE_MAX."""

    def __init__(self, gains: Px4Gains) -> None:
        self.gains = gains

    def update(self, q: Quat, qd: Quat, yawspeed_sp_radps: float) -> Vec3:
        gk = self.gains
        yw = gk.yaw_weight
        kp = (gk.att_p_per_s[0], gk.att_p_per_s[1], gk.att_p_per_s[2] / yw)
        e_z, e_z_d = qzaxis(q), qzaxis(qd)
        qd_red = quat_between(e_z, e_z_d)
        if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
            qd_red = qd
        else:
            qd_red = quat_mul(qd_red, q)
        dyaw = qcanonical(quat_mul(qinv(qd_red), qd))
        w = min(max(dyaw[0], -1.0), 1.0)
        z = min(max(dyaw[3], -1.0), 1.0)
        qd_mix = quat_mul(qd_red, (math.cos(yw * math.acos(w)), 0.0, 0.0, math.sin(yw * math.asin(z))))
        qe = qcanonical(quat_mul(qinv(q), qd_mix))
        rate = [2.0 * qe[i + 1] * kp[i] for i in range(3)]
        ff = qrotate(qinv(q), (0.0, 0.0, yawspeed_sp_radps))
        return tuple(min(max(rate[i] + ff[i], -gk.rate_max_radps[i]), gk.rate_max_radps[i]) for i in range(3))


# --- rate control ---

class Px4RateControl:
    """The "rate law" slot of FlightCore for px4: PX4's RateControl (src/lib/rate_control/
    rate_control.cpp) in the parallel form PX4 builds from MC_*RATE_K (P, I, D each times
    K): torque = P e + int - D w_dot, e = rate_sp - rate, with the rate low-passed at
    IMU_GYRO_CUTOFF and w_dot the derivative of the filtered rate low-passed at
    IMU_DGYRO_CUTOFF (D on the measurement, no setpoint kick). The integrator uses PX4's
    i_factor = max(0, 1 - (e / 400 deg/s)^2), is clamped to MC_*_INT_LIM, does not grow
    in the direction the mixer could not deliver, and holds while frozen (PX4: landed).
    Output: PX4's normalised torque times ``Px4Airframe.torque_per_unit_nm``."""

    adaptive = False

    def __init__(self, gains: Px4Gains, airframe: Px4Airframe, inertia_nominal_kgm2: Vec3,
                 w1_nominal: Vec3) -> None:
        self.gains = gains
        self.airframe = airframe
        self.inertia = inertia_nominal_kgm2
        self.w1 = w1_nominal
        # what a log row reports as w2_hat, w3_hat (status()): none, the nominal inertia
        self.w2, self.w3 = (0.0, 0.0, 0.0), tuple(inertia_nominal_kgm2)
        self.frozen = False
        self.reset()

    def reset(self) -> None:
        self.rate_int = [0.0, 0.0, 0.0]
        self._rate_f: Vec3 | None = None
        self._rate_dot: list[float] = [0.0, 0.0, 0.0]
        self.torque_norm: Vec3 = (0.0, 0.0, 0.0)
        self.limited = (False, False, False)  # set by FlightCore from the mixer

    def update(self, rate_flu_radps: Vec3, rate_sp_flu_radps: Vec3, dt_s: float) -> Vec3:
        gk = self.gains
        a_g = _lpf_alpha(gk.gyro_cutoff_hz, dt_s)
        a_d = _lpf_alpha(gk.dgyro_cutoff_hz, dt_s)
        if self._rate_f is None:
            self._rate_f = tuple(rate_flu_radps)
        prev = self._rate_f
        rf = tuple(prev[i] + a_g * (rate_flu_radps[i] - prev[i]) for i in range(3))
        self._rate_f = rf
        out = []
        for i in range(3):
            k = gk.rate_k[i]
            self._rate_dot[i] += a_d * ((rf[i] - prev[i]) / dt_s - self._rate_dot[i])
            e = rate_sp_flu_radps[i] - rf[i]
            u = k * gk.rate_p[i] * e + self.rate_int[i] - k * gk.rate_d[i] * self._rate_dot[i]
            out.append(u)
            if not self.frozen:
                if self.limited[i]:
                    # PX4's per-sign saturation flags: no growth in the direction that gave
                    e = min(e, 0.0) if u > 0.0 else max(e, 0.0)
                f = e / math.radians(400.0)
                f = max(0.0, 1.0 - f * f)
                ri = self.rate_int[i] + f * k * gk.rate_i[i] * e * dt_s
                if math.isfinite(ri):
                    lim = gk.rate_int_lim[i]
                    self.rate_int[i] = min(max(ri, -lim), lim)
        self.torque_norm = tuple(out)
        s = self.airframe.torque_per_unit_nm
        return (out[0] * s[0], out[1] * s[1], out[2] * s[2])

    def status(self) -> RateStatus:
        return RateStatus(self.w1, (0.0, 0.0, 0.0), tuple(self.inertia), (False,) * 3, self.frozen)
