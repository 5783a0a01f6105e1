"""An error-state EKF between the sensors and the laws (issue 12, item 3).

After Sola, *Quaternion kinematics for the error-state Kalman filter* (2017), sections 5-7,
laid out like PX4's EKF2: a filter on a *delayed horizon* and an *output predictor*.

Nominal state (MAVLink frames): position ``p`` (NED, m), velocity ``v`` (NED, m/s), attitude
``q`` (q_wxyz, FRD -> NED), accelerometer bias ``b_a`` (FRD, m/s^2), gyro bias ``b_g`` (FRD,
rad/s). Error state (15): dp, dv, dtheta (local, body: q_true = q (x) exp(dtheta)), db_a, db_g.

Prediction (per IMU sample, strapdown; trapezoid over the two samples of the interval, the
specific force rotated to the middle of the step)::

    w = (w_k-1 + w_k)/2 - b_g,  f = (f_k-1 + f_k)/2 - b_a,  dth = w dt
    q+ = q (x) exp(dth),  v+ = v + (R(q) (f + dth x f / 2) + g_ned) dt,  p+ = p + (v + v+) dt / 2

Covariance (every ``predict_period_s``, on the accumulated increments, Sola eq. 269)::

    F = I + [[0, I dt, 0, 0, 0], [0, 0, -[dV_ned]x R, -R dt, 0], [0, 0, -[dth]x, 0, -I dt], 0, 0]
    P+ = F P F^T + diag(0, s_a^2 dt, s_g^2 dt, s_ba^2 dt, s_bg^2 dt)

Updates: position (H = [I 0 0 0 0]), velocity, attitude (innovation 2 vec(q^-1 (x) q_m),
H = [0 0 I 0 0]), barometric altitude (h = -p_d). Each is gated per axis at
``innovation_gate_sigma``; a fix that fails the gate ``reset_after_s`` after the last accepted
one resets position and velocity, as EKF2 does after a long loss of aiding: the velocity to
the fix's own if it has one, else differenced from the last fixes (``reset_vel_window_s``),
else zero with ``init_vel_std_mps``; the old velocity is what made the position diverge.

Accelerometer clipping (EKF2's ``delta_vel_clipping``): a sample with an axis at
``accel_range_mps2`` (less 1 %) read only part of the specific force. For each step that
integrates it, the covariance is predicted at once and that body axis' velocity variance
grows by ``(accel_clip_noise_mps2 dt)^2`` (rotated to NED; with its position share: dt^2/4,
cross dt/2), as EKF2 sets the delta-velocity variance to ``sq(dt * BADACC_BIAS_PNOISE)``.
The next fix then passes the gate and corrects the velocity through the position-velocity
covariance. Without it a rigid touchdown (0.6 m/s stopped in 1 ms, ~600 m/s^2 against 16 g)
leaves -0.44 m/s in the estimate, the fixes are gated out until the reset and the height
sinks through the ground.

Latency, and why this layout (cost): the 1 kHz loop runs in Python. Rewinding to each fix's
time and re-propagating the covariance through the buffered samples would cost ~10 covariance
steps per 100 Hz fix. Instead the filter lives ``fusion_delay_s`` (by default the first fix's
source's: ``mocap_delay_s`` or ``gps_delay_s``, as EKF2's EV and GPS delays) behind the newest IMU
sample (EKF2's delayed horizon): buffered IMU samples reach it in order, a fix waits in a
queue until the horizon passes its ``time_usec`` and is fused against the nominal state of
the sample nearest to it, so it is fused at its own time and the covariance is only ever
predicted forward, at ``predict_period_s``. The output predictor integrates every sample at
the current time with the same equations and biases, so without corrections it *is* the
delayed state carried to now; a correction of the delayed state is carried over to it in
closed form (``_transfer_correction``: exact in attitude, first order in position and
velocity) and every ``_REPLAY_EVERY``-th one by replaying the buffered samples exactly
(``fusion_delay_s`` worth), which removes the second-order residue. EKF2 instead pulls its
output toward the delayed state with a complementary filter; the replay keeps ours exact. A fix older than the horizon (latency > fusion_delay_s)
is fused at the horizon and counted as late.

Which output signals are filtered: position, velocity and attitude come from the filter
(IMU-propagated, corrected by the fixes; no further smoothing). The body rates, which the
laws differentiate (the chain rule of fcu/core/attitude.py and the jerk prediction of
fcu/flight.py use them), are the raw gyro through a first-order low-pass at
``gyro_cutoff_hz`` (PX4's IMU_GYRO_CUTOFF, 40 Hz) minus the estimated gyro bias: about
4 ms of phase lag at the cutoff; the estimated bias itself changes slowly. The velocity is
not a differentiated position and carries no extra filtering.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from contract.frames import (
    VehicleState,
    euler_from_quat,
    euler_ned_to_zup,
    frd_to_flu,
    pos_ned_to_zup,
    quat_mul,
    vel_ned_to_zup,
)
from contract.sensors import (
    BaroSample,
    ImuSample,
    MagSample,
    Measurements,
    PositionFix,
    PositionSource,
)
from fcu.estimator.ekf_config import EstimatorConfig

Vec3 = tuple[float, float, float]
_MAX_PENDING = 64       # queued fixes or baro samples beyond this are dropped, oldest first
_BUFFER_SPAN_S = 0.6    # IMU samples kept (>= fusion_delay_s, checked by the config)
_REPLAY_EVERY = 25      # every n-th correction replays the IMU buffer exactly (module doc)
_UNFUSED_STD_M = 1e6    # the std that leaves an axis of a position fix out of the update


def _rot(q: list[float]) -> tuple[float, ...]:
    """R(q) (body -> world) of a unit q_wxyz, row-major 9-tuple."""
    w, x, y, z = q
    return (
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )


def _mv(r: tuple[float, ...], v) -> list[float]:
    return [r[0] * v[0] + r[1] * v[1] + r[2] * v[2], r[3] * v[0] + r[4] * v[1] + r[5] * v[2],
            r[6] * v[0] + r[7] * v[1] + r[8] * v[2]]


def _mtv(r: tuple[float, ...], v) -> list[float]:
    return [r[0] * v[0] + r[3] * v[1] + r[6] * v[2], r[1] * v[0] + r[4] * v[1] + r[7] * v[2],
            r[2] * v[0] + r[5] * v[1] + r[8] * v[2]]


def _qconj(q) -> tuple[float, float, float, float]:
    return (q[0], -q[1], -q[2], -q[3])


def _qmul_rotvec(q: list[float], tx: float, ty: float, tz: float) -> None:
    """q <- q (x) exp(theta), theta a rotation vector (body), in place, normalised."""
    a2 = tx * tx + ty * ty + tz * tz
    if a2 < 1e-12:
        c, s = 1.0 - a2 / 8.0, 0.5  # second-order: cos(a/2), sin(a/2)/a
    else:
        a = math.sqrt(a2)
        c, s = math.cos(0.5 * a), math.sin(0.5 * a) / a
    bw, bx, by, bz = c, s * tx, s * ty, s * tz
    w, x, y, z = q
    nw = w * bw - x * bx - y * by - z * bz
    nx = w * bx + x * bw + y * bz - z * by
    ny = w * by - x * bz + y * bw + z * bx
    nz = w * bz + x * by - y * bx + z * bw
    n = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    q[0], q[1], q[2], q[3] = nw * n, nx * n, ny * n, nz * n


class _Nav:
    """A strapdown nominal state at ``t_usec``: p, v (NED), q (FRD -> NED), and the last IMU
    sample integrated (for the trapezoid)."""

    __slots__ = ("t_usec", "p", "v", "q", "prev")

    def __init__(self) -> None:
        self.t_usec = 0
        self.p = [0.0, 0.0, 0.0]
        self.v = [0.0, 0.0, 0.0]
        self.q = [1.0, 0.0, 0.0, 0.0]
        self.prev: ImuSample | None = None

    def copy_from(self, o: _Nav) -> None:
        self.t_usec, self.prev = o.t_usec, o.prev
        self.p[:], self.v[:], self.q[:] = o.p, o.v, o.q

    def step(self, s: ImuSample, ba: list[float], bg: list[float], g: float, max_dt: float):
        """Integrate one sample; returns (dt, dV_ned (specific force part), dtheta_frd)."""
        dt = (s.time_usec - self.t_usec) * 1e-6
        if dt > max_dt:
            dt = max_dt
        pr = self.prev if self.prev is not None else s
        ga, gb = pr.gyro_frd_radps, s.gyro_frd_radps
        aa, ab = pr.accel_frd_mps2, s.accel_frd_mps2
        tx = (0.5 * (ga[0] + gb[0]) - bg[0]) * dt
        ty = (0.5 * (ga[1] + gb[1]) - bg[1]) * dt
        tz = (0.5 * (ga[2] + gb[2]) - bg[2]) * dt
        fx = 0.5 * (aa[0] + ab[0]) - ba[0]
        fy = 0.5 * (aa[1] + ab[1]) - ba[1]
        fz = 0.5 * (aa[2] + ab[2]) - ba[2]
        # the specific force at the middle of the step: f + (dtheta x f) / 2
        mx = fx + 0.5 * (ty * fz - tz * fy)
        my = fy + 0.5 * (tz * fx - tx * fz)
        mz = fz + 0.5 * (tx * fy - ty * fx)
        # R(q) m by q m q*: m + 2 w (u x m) + 2 u x (u x m)
        w, ux, uy, uz = self.q
        cx = 2.0 * (uy * mz - uz * my)
        cy = 2.0 * (uz * mx - ux * mz)
        cz = 2.0 * (ux * my - uy * mx)
        dvx = (mx + w * cx + uy * cz - uz * cy) * dt
        dvy = (my + w * cy + uz * cx - ux * cz) * dt
        dvz = (mz + w * cz + ux * cy - uy * cx) * dt
        p, v = self.p, self.v
        v0x, v0y, v0z = v
        v[0] = v0x + dvx
        v[1] = v0y + dvy
        v[2] = v0z + dvz + g * dt
        p[0] += 0.5 * (v0x + v[0]) * dt
        p[1] += 0.5 * (v0y + v[1]) * dt
        p[2] += 0.5 * (v0z + v[2]) * dt
        _qmul_rotvec(self.q, tx, ty, tz)
        self.t_usec = s.time_usec
        self.prev = s
        return dt, dvx, dvy, dvz, tx, ty, tz


@dataclass(frozen=True, slots=True)
class EstimatorStatus:
    """What the estimator reports for monitoring.

    ``*_var_*``: the error covariance diagonal (NED / FRD, SI units squared).
    ``innov_*``: the last innovations (measurement minus prediction) and ``test_ratio_*`` the
    largest per-axis innovation / (gate * its std) of the last fix (> 1: rejected).
    ``time_since_fix_s``: since the last accepted position fix (at the fix times), inf if none.
    """

    initialised: bool
    healthy: bool
    time_usec: int
    delayed_time_usec: int
    pos_var_ned_m2: Vec3
    vel_var_ned_m2ps2: Vec3
    att_var_frd_rad2: Vec3
    accel_bias_var_m2ps4: Vec3
    gyro_bias_var_rad2ps2: Vec3
    accel_bias_frd_mps2: Vec3
    gyro_bias_frd_radps: Vec3
    innov_pos_ned_m: Vec3
    innov_vel_ned_mps: Vec3
    innov_att_frd_rad: Vec3
    innov_baro_m: float
    test_ratio_pos: float
    time_since_fix_s: float
    fixes_fused: int
    fixes_rejected: int
    fixes_late: int
    position_resets: int
    accel_clipped_samples: int = 0  # IMU samples with an axis at the accelerometer's range
    innov_mag_heading_rad: float = 0.0  # the last magnetometer heading innovation
    mag_fused: int = 0  # magnetometer heading samples fused (not rejected, not skipped)
    # the horizontal position is aided, or dead-reckoned for at most noaid_timeout_s; the
    # height aided within height_timeout_s (what PX4's local position xy_valid / z_valid say)
    xy_valid: bool = False
    z_valid: bool = False
    dead_reckoning: bool = False  # no horizontal aiding for 1 s (EKF2's inertial dead reckoning)
    gps_checks_passed: bool = False  # the GPS quality checks have held for gps_check_time_s
    gps_fixes_failed_checks: int = 0  # GPS fixes not fused: a quality check failed
    baro_bias_m: float = 0.0  # the barometer's estimated offset from the filter's height
    baro_fused: int = 0
    output_offset_m: float = 0.0  # how far the output still is from the corrected state (smoothing)
    origin_ned_m: Vec3 | None = None  # the local frame's origin in the fixes' frame (a GPS's first fix)


_Z3 = (0.0, 0.0, 0.0)


class Estimator:
    """Error-state EKF: ``update(meas) -> VehicleState | None`` (module docstring).

    Returns None until initialised: from the first position fix with attitude, or, without
    one, from the first fix once ``level_time_s`` of accelerometer samples have levelled the
    vehicle (yaw 0; the vehicle is assumed at rest while levelling).
    """

    def __init__(self, config: EstimatorConfig | None = None) -> None:
        self.config = config if config is not None else EstimatorConfig()
        self._P = np.zeros((15, 15))
        self._F = np.eye(15)
        c = self.config
        self._q_rate = np.array(  # the process noise per second, on the diagonal
            [0.0] * 3 + [c.accel_noise_density_mps2_rthz ** 2] * 3
            + [c.gyro_noise_density_radps_rthz ** 2] * 3
            + [c.accel_bias_random_walk_mps3_rthz ** 2] * 3
            + [c.gyro_bias_random_walk_radps2_rthz ** 2] * 3)
        self.reset()

    # ------------------------------------------------------------------ public
    def reset(self) -> None:
        """Forget everything: uninitialised, empty buffers, zero biases."""
        self._initialised = False
        self._delay_us = int(round(self.config.delay_for("mocap") * 1e6))  # set again at initialisation
        self._delayed = _Nav()
        self._out = _Nav()
        self._ba = [0.0, 0.0, 0.0]
        self._bg = [0.0, 0.0, 0.0]
        self._P[:] = 0.0
        self._imu: deque[ImuSample] = deque()  # samples newer than the delayed state
        self._fixes: deque[PositionFix] = deque()
        self._baro: deque[BaroSample] = deque()
        self._mag: deque[MagSample] = deque()
        f = self.config.mag_field_ned_gauss
        self._mag_declination = math.atan2(f[1], f[0])
        self._last_mag: MagSample | None = None
        self._fix_has_att = False
        self._innov_mag = 0.0
        self._n_mag = 0
        self._last_imu: ImuSample | None = None
        self._gyro_lp: list[float] | None = None
        self._lvl_sum = [0.0, 0.0, 0.0]
        self._lvl_n = 0
        self._lvl_t0_usec: int | None = None
        self._acc_dt = 0.0
        self._acc_dv = [0.0, 0.0, 0.0]
        self._acc_dth = [0.0, 0.0, 0.0]
        self._acc_R: tuple[float, ...] | None = None
        self._last_fix_usec: int | None = None
        self._innov_pos: Vec3 = _Z3
        self._innov_vel: Vec3 = _Z3
        self._innov_att: Vec3 = _Z3
        self._innov_baro = 0.0
        self._test_ratio_pos = 0.0
        self._n_fused = self._n_rejected = self._n_late = self._n_resets = 0
        self._n_updates = 0  # corrections carried to the output
        self._n_clipped = 0
        self._recent_fixes: deque[tuple[int, Vec3, list[float]]] = deque()  # for a reset's velocity
        self._state: VehicleState | None = None
        self._src = self.config.for_source("mocap")  # set again at initialisation
        self._gps_pass_since_usec: int | None = None  # the GPS checks have passed since
        self._gps_checks_passed = False
        self._n_gps_failed = 0
        self._last_xy_aid_usec: int | None = None  # the last horizontal / height fusion (fix times)
        self._last_z_aid_usec: int | None = None
        self._last_pos_z_usec: int | None = None  # the last height from a position source
        self._baro_bias = 0.0
        self._baro_bias_var: float | None = None  # None: not started
        self._baro_last_usec: int | None = None
        self._n_baro = 0
        self._off = [0.0] * 6  # the output's smoothing offset: position (3), its rate (3), NED
        self._reset_now = False  # a reset in this correction (not smoothed: reported instead)
        # the position resets the output has shown, and the last one's step (NED, m): EKF2's
        # xy/z_reset_counter and delta_xy/delta_z, for the setpoints to follow (reset_delta)
        self._n_output_resets = 0
        self._reset_delta_ned_m: Vec3 = _Z3
        # the local frame's origin in the fixes' frame (NED, m): a GPS's first fused fix, as
        # EKF2 sets its global origin there (the local position starts at zero); None: the
        # fixes' own frame (mocap's frame is the local frame)
        self.origin_ned_m: Vec3 | None = None
        # the receiver's last fix as it came (the fixes' frame, checks passed or not) and when
        # it arrived (us): what GPS_RAW_INT reports
        self.last_gps: PositionFix | None = None
        self._last_gps_ok = False
        self.last_gps_arrival_usec: int | None = None

    def update(self, meas: Measurements) -> VehicleState | None:
        """Take one control step's measurements; the state at the newest IMU sample.

        Parameters
        ----------
        meas : the IMU samples since the last step (oldest first) and the fixes and baro
            samples that arrived during it, each stamped when taken (NED/FRD, SI).

        Returns
        -------
        The VehicleState in zup/FLU at the newest IMU sample, or None before initialisation.
        """
        cfg = self.config
        if cfg.fuse_mag and meas.mag:
            self._last_mag = meas.mag[-1]  # before the fixes: an initialisation takes its heading
            if self._initialised:
                self._mag.extend(meas.mag)
                while len(self._mag) > _MAX_PENDING:
                    self._mag.popleft()
        for fix in meas.position:
            if fix.quality == 0:
                continue
            gps_origin = None
            if fix.source is PositionSource.GPS:
                self.last_gps, self.last_gps_arrival_usec = fix, meas.time_usec
                if not self._gps_checks(fix):
                    continue
                gps_origin = self.origin_ned_m if self._initialised else fix.pos_ned_m
                if gps_origin is not None:
                    o, p = gps_origin, fix.pos_ned_m
                    fix = replace(fix, pos_ned_m=(p[0] - o[0], p[1] - o[1], p[2] - o[2]))
            if not cfg.compensate_latency:
                fix = _restamped(fix, meas.time_usec)
            if not self._initialised:
                self._try_initialise(fix)
                if self._initialised:
                    self.origin_ned_m = gps_origin
                continue
            self._fixes.append(fix)
        if self._initialised and self._src.fuse_baro:
            self._baro.extend(meas.baro)
        while len(self._fixes) > _MAX_PENDING:
            self._fixes.popleft()
        while len(self._baro) > _MAX_PENDING:
            self._baro.popleft()
        n_before = self._n_updates
        for s in meas.imu:
            self._on_imu(s)
        if self._initialised and (meas.imu or n_before != self._n_updates):
            self._state = self._output_state()
        return self._state

    def status_gps_ok(self) -> bool:
        """The last GPS fix passed the quality checks, and they have held (gps_checks_passed)."""
        return self._gps_checks_passed and self.last_gps is not None and self._last_gps_ok

    def xy_valid(self) -> bool:
        """The horizontal position is aided, or dead-reckoned for at most noaid_timeout_s,
        and its std under healthy_pos_std_m (PX4's COM_POS_FS_EPH with a GPS): what
        status().xy_valid says, cheaply (the vehicle's failsafe reads it each period)."""
        t = self._last_xy_aid_usec
        if not self._initialised or t is None or (self._delayed.t_usec - t) * 1e-6 > self.config.noaid_timeout_s:
            return False
        P = self._P
        return max(P[0, 0], P[1, 1]) < self._src.healthy_pos_std_m ** 2

    @property
    def reset_delta(self) -> tuple[int, Vec3]:
        """(how many position resets the output has shown, the last one's step of the output
        position, NED m): a caller that sees the count change moves its setpoints by the step
        (PX4: vehicle_local_position's xy/z_reset_counter, delta_xy, delta_z)."""
        return self._n_output_resets, self._reset_delta_ned_m

    @property
    def accel_bias_frd_mps2(self) -> Vec3:
        """The estimated accelerometer bias (FRD, m/s^2)."""
        return (self._ba[0], self._ba[1], self._ba[2])

    def status(self) -> EstimatorStatus:
        cfg = self.config
        d = np.diag(self._P)
        t_out = self._out.t_usec
        since = math.inf if self._last_fix_usec is None else max(0.0, (t_out - self._last_fix_usec) * 1e-6)
        src = self._src
        finite = bool(np.all(np.isfinite(d)))
        healthy = (self._initialised and since < src.fix_timeout_s and finite
                   and math.sqrt(float(max(d[0], d[1], d[2]))) < src.healthy_pos_std_m)
        t_d = self._delayed.t_usec
        xy_since = math.inf if self._last_xy_aid_usec is None else (t_d - self._last_xy_aid_usec) * 1e-6
        z_since = math.inf if self._last_z_aid_usec is None else (t_d - self._last_z_aid_usec) * 1e-6
        xy_valid = finite and self.xy_valid()
        z_valid = self._initialised and finite and z_since <= cfg.height_timeout_s
        t3 = lambda a: (float(a[0]), float(a[1]), float(a[2]))  # noqa: E731
        return EstimatorStatus(
            initialised=self._initialised, healthy=healthy, time_usec=t_out,
            delayed_time_usec=self._delayed.t_usec,
            pos_var_ned_m2=t3(d[0:3]), vel_var_ned_m2ps2=t3(d[3:6]), att_var_frd_rad2=t3(d[6:9]),
            accel_bias_var_m2ps4=t3(d[9:12]), gyro_bias_var_rad2ps2=t3(d[12:15]),
            accel_bias_frd_mps2=t3(self._ba), gyro_bias_frd_radps=t3(self._bg),
            innov_pos_ned_m=self._innov_pos, innov_vel_ned_mps=self._innov_vel,
            innov_att_frd_rad=self._innov_att, innov_baro_m=self._innov_baro,
            test_ratio_pos=self._test_ratio_pos, time_since_fix_s=since,
            fixes_fused=self._n_fused, fixes_rejected=self._n_rejected,
            fixes_late=self._n_late, position_resets=self._n_resets,
            accel_clipped_samples=self._n_clipped,
            innov_mag_heading_rad=self._innov_mag, mag_fused=self._n_mag,
            xy_valid=xy_valid, z_valid=z_valid, dead_reckoning=self._initialised and xy_since > 1.0,
            gps_checks_passed=self._gps_checks_passed, gps_fixes_failed_checks=self._n_gps_failed,
            baro_bias_m=self._baro_bias, baro_fused=self._n_baro,
            output_offset_m=math.sqrt(self._off[0] ** 2 + self._off[1] ** 2 + self._off[2] ** 2),
            origin_ned_m=self.origin_ned_m,
        )

    # ------------------------------------------------------------------ IMU path
    def _on_imu(self, s: ImuSample) -> None:
        cfg = self.config
        last = self._last_imu
        if last is not None and s.time_usec <= last.time_usec:
            return  # duplicate or out of order
        self._last_imu = s
        lim = 0.99 * cfg.accel_range_mps2
        a = s.accel_frd_mps2
        if abs(a[0]) >= lim or abs(a[1]) >= lim or abs(a[2]) >= lim:
            self._n_clipped += 1
        g = s.gyro_frd_radps
        lp = self._gyro_lp
        if lp is None or last is None:
            self._gyro_lp = [g[0], g[1], g[2]]
        elif cfg.gyro_cutoff_hz > 0.0:
            dt = (s.time_usec - last.time_usec) * 1e-6
            a = dt / (dt + 1.0 / (2.0 * math.pi * cfg.gyro_cutoff_hz))
            lp[0] += a * (g[0] - lp[0])
            lp[1] += a * (g[1] - lp[1])
            lp[2] += a * (g[2] - lp[2])
        else:
            lp[0], lp[1], lp[2] = g
        if not self._initialised:
            self._level(s)
            self._imu.append(s)
            horizon = s.time_usec - int(cfg.max_delay_s * 1e6)
            while len(self._imu) > 1 and self._imu[0].time_usec < horizon:
                self._imu.popleft()
            return
        self._imu.append(s)
        t_prev = self._out.t_usec
        self._out.step(s, self._ba, self._bg, cfg.gravity_mps2, cfg.max_imu_dt_s)
        if self._src.output_tau_s > 0.0 and s.time_usec > t_prev:
            self._decay_offset(min((s.time_usec - t_prev) * 1e-6, cfg.max_imu_dt_s))
        horizon = s.time_usec - self._delay_us
        imu = self._imu
        while imu and imu[0].time_usec <= horizon:
            self._delayed_step(imu.popleft())
            if self._fixes or self._baro:
                self._fuse_due()
        # keep the buffer bounded whatever the clock does
        while imu and imu[0].time_usec < s.time_usec - int(_BUFFER_SPAN_S * 1e6):
            self._delayed_step(imu.popleft())

    def _delayed_step(self, s: ImuSample) -> None:
        cfg = self.config
        nav = self._delayed
        if s.time_usec <= nav.t_usec:
            nav.prev = s
            return
        if self._acc_R is None:
            self._acc_R = _rot(nav.q)
        clip = None
        if cfg.accel_clip_handling:
            lim = 0.99 * cfg.accel_range_mps2
            pa = (nav.prev if nav.prev is not None else s).accel_frd_mps2
            sa = s.accel_frd_mps2
            c = [abs(pa[i]) >= lim or abs(sa[i]) >= lim for i in range(3)]
            if c[0] or c[1] or c[2]:
                clip = c
        dt, dvx, dvy, dvz, tx, ty, tz = nav.step(s, self._ba, self._bg, cfg.gravity_mps2, cfg.max_imu_dt_s)
        self._acc_dt += dt
        a = self._acc_dv
        a[0] += dvx
        a[1] += dvy
        a[2] += dvz
        b = self._acc_dth
        b[0] += tx
        b[1] += ty
        b[2] += tz
        if clip is not None:
            r = self._acc_R
            self._predict_covariance()
            self._inflate_clipped(clip, dt, r)
        elif self._acc_dt >= cfg.predict_period_s:
            self._predict_covariance()

    def _inflate_clipped(self, clip: list[bool], dt: float, r: tuple[float, ...]) -> None:
        """A clipped step's unknown delta velocity (module docstring): per clipped body axis a
        variance (accel_clip_noise_mps2 dt)^2, rotated to NED, on velocity, with the position's
        share over the step (dt^2/4) and the cross term (dt/2)."""
        q = (self.config.accel_clip_noise_mps2 * dt) ** 2
        R = np.array(r).reshape(3, 3)
        D = np.diag([q if c else 0.0 for c in clip])
        Qv = R @ D @ R.T
        P = self._P
        P[3:6, 3:6] += Qv
        P[0:3, 0:3] += (0.25 * dt * dt) * Qv
        P[0:3, 3:6] += (0.5 * dt) * Qv
        P[3:6, 0:3] += (0.5 * dt) * Qv

    def _predict_covariance(self) -> None:
        """P <- F P F^T + Q over the accumulated interval (module docstring)."""
        dt = self._acc_dt
        if dt <= 0.0 or self._acc_R is None:
            return
        r = self._acc_R
        dx, dy, dz = self._acc_dv
        tx, ty, tz = self._acc_dth
        F = self._F
        F[0, 3] = F[1, 4] = F[2, 5] = dt
        # -[dV]x R and -R dt, written out
        F[3:6, 6:9] = (
            (dz * r[3] - dy * r[6], dz * r[4] - dy * r[7], dz * r[5] - dy * r[8]),
            (dx * r[6] - dz * r[0], dx * r[7] - dz * r[1], dx * r[8] - dz * r[2]),
            (dy * r[0] - dx * r[3], dy * r[1] - dx * r[4], dy * r[2] - dx * r[5]))
        F[3:6, 9:12] = ((-dt * r[0], -dt * r[1], -dt * r[2]), (-dt * r[3], -dt * r[4], -dt * r[5]),
                        (-dt * r[6], -dt * r[7], -dt * r[8]))
        F[6:9, 6:9] = ((1.0, tz, -ty), (-tz, 1.0, tx), (ty, -tx, 1.0))
        F[6, 12] = F[7, 13] = F[8, 14] = -dt
        P = F @ self._P @ F.T
        P.flat[::16] += self._q_rate * dt
        self._P = P
        self._acc_dt = 0.0
        self._acc_dv[:] = _Z3
        self._acc_dth[:] = _Z3
        self._acc_R = None

    # ------------------------------------------------------------------ fusion
    def _fuse_due(self) -> None:
        """Fuse the queued fixes and baro samples the delayed state has reached, then carry
        the correction to the output predictor."""
        nav = self._delayed
        half = 0
        if self._imu:
            half = (self._imu[0].time_usec - nav.t_usec) // 2
        due = nav.t_usec + half
        fixes, baro, mag = self._fixes, self._baro, self._mag
        if not ((fixes and fixes[0].time_usec <= due) or (baro and baro[0].time_usec <= due)
                or (mag and mag[0].time_usec <= due)):
            return
        before = (nav.p[:], nav.v[:], nav.q[:], self._ba[:], self._bg[:])
        out = self._out
        out_before = (out.p[0], out.p[1], out.p[2], out.v[0], out.v[1], out.v[2])
        corrected = False
        while fixes and fixes[0].time_usec <= due:
            fix = fixes.popleft()
            if fix.time_usec < nav.t_usec - half:  # older than the horizon: latency > delay
                self._n_late += 1
            self._predict_covariance()
            corrected |= self._fuse_fix(fix)
        while baro and baro[0].time_usec <= due:
            self._predict_covariance()
            corrected |= self._fuse_baro(baro.popleft())
        while mag and mag[0].time_usec <= due:
            m = mag.popleft()
            if not self._fix_has_att:  # a fix's own attitude makes the heading redundant
                self._predict_covariance()
                corrected |= self._fuse_mag(m)
        if not corrected:
            return
        self._n_updates += 1
        if self._n_updates % _REPLAY_EVERY == 0:
            self._resync_output()
        else:
            self._transfer_correction(*before)
        o = self._off
        if self._reset_now:
            # a reset is not smoothed: the output steps to it at once (with what was still
            # being smoothed) and says by how much, as EKF2 publishes its reset deltas and
            # PX4's flight tasks restart their trajectories there; smoothing it instead
            # would fly the vehicle across the reset's step (metres after an outage)
            self._reset_now = False
            self._reset_delta_ned_m = (out.p[0] - (out_before[0] - o[0]), out.p[1] - (out_before[1] - o[1]),
                                       out.p[2] - (out_before[2] - o[2]))
            self._n_output_resets += 1
            o[:] = [0.0] * 6
        elif self._src.output_tau_s > 0.0:  # the output's jump goes into the smoothing offset
            now = (out.p[0], out.p[1], out.p[2], out.v[0], out.v[1], out.v[2])
            for i in range(6):
                o[i] += now[i] - out_before[i]

    def _transfer_correction(self, p0, v0, q0, ba0, bg0) -> None:
        """Carry a correction of the delayed state to the output predictor without replaying
        the buffered samples: the attitude exactly (q_out' = q_d' (x) q_d^-1 (x) q_out), the
        velocity and position increments over the window rotated with it, the bias changes
        to first order over the window T. Exact to first order in the correction; a full
        replay every _REPLAY_EVERY corrections removes what second order leaves."""
        d, out, g = self._delayed, self._out, self.config.gravity_mps2
        T = (out.t_usec - d.t_usec) * 1e-6
        r0, r1 = _rot(q0), _rot(d.q)
        dba = [self._ba[i] - ba0[i] for i in range(3)]
        # window increments without gravity and without the initial velocity, in NED
        dV = [out.v[i] - v0[i] for i in range(3)]
        dP = [out.p[i] - p0[i] - v0[i] * T for i in range(3)]
        dV[2] -= g * T
        dP[2] -= 0.5 * g * T * T
        dV = _mv(r1, _mtv(r0, dV))
        dP = _mv(r1, _mtv(r0, dP))
        rb = _mv(r1, dba)
        gT = (0.0, 0.0, g * T)
        for i in range(3):
            out.v[i] = d.v[i] + gT[i] + dV[i] - rb[i] * T
            out.p[i] = d.p[i] + d.v[i] * T + 0.5 * gT[i] * T + dP[i] - 0.5 * rb[i] * T * T
        rel = quat_mul(_qconj(q0), out.q)
        out.q[:] = quat_mul(d.q, rel)
        _qmul_rotvec(out.q, *((bg0[i] - self._bg[i]) * T for i in range(3)))

    def _fuse_fix(self, fix: PositionFix) -> bool:
        cfg = self.config
        nav = self._delayed
        sp = self._pos_std(fix)
        y = [fix.pos_ned_m[i] - nav.p[i] for i in range(3)]
        baro_ref = self._src.baro_height_ref and fix.source is PositionSource.GPS
        if baro_ref:  # the barometer is the height: this fix's height is not fused
            y[2], sp[2] = 0.0, _UNFUSED_STD_M
        self._innov_pos = (y[0], y[1], y[2])
        rf = self._recent_fixes
        while rf and rf[0][0] < fix.time_usec - int(cfg.reset_vel_window_s * 1e6):
            rf.popleft()
        ok, ratio = self._fuse_block(0, y, sp)
        self._test_ratio_pos = ratio
        if not ok:
            gap_s = math.inf if self._last_fix_usec is None else (fix.time_usec - self._last_fix_usec) * 1e-6
            if gap_s < self._src.reset_after_s:
                self._n_rejected += 1
                rf.append((fix.time_usec, fix.pos_ned_m, sp))
                return False
            self._reset_position(fix, sp, keep_height=baro_ref)
            self._last_fix_usec = fix.time_usec
            self._aided(fix.time_usec, height=not baro_ref)
            rf.clear()
            rf.append((fix.time_usec, fix.pos_ned_m, sp))
            return True
        rf.append((fix.time_usec, fix.pos_ned_m, sp))
        if fix.vel_ned_mps is not None:
            sv = self._vel_std(fix)
            yv = [fix.vel_ned_mps[i] - nav.v[i] for i in range(3)]
            self._innov_vel = (yv[0], yv[1], yv[2])
            self._fuse_block(3, yv, sv)
        self._fix_has_att = fix.q_wxyz_ned_frd is not None
        if fix.q_wxyz_ned_frd is not None:
            ya = _att_innovation(nav.q, fix.q_wxyz_ned_frd)
            self._innov_att = ya
            sa = cfg.att_std_default_rad if fix.att_std_rad is None else fix.att_std_rad
            sa = max(float(sa), cfg.att_std_floor_rad)
            self._fuse_block(6, list(ya), [sa, sa, sa])
        self._last_fix_usec = fix.time_usec
        self._aided(fix.time_usec, height=not baro_ref)
        self._n_fused += 1
        P = self._P
        self._P = 0.5 * (P + P.T)
        return True

    def _fuse_baro(self, b: BaroSample) -> bool:
        """The barometric height with its bias (EKF2's HeightBiasEstimator, the GPS height the
        reference): the innovation (alt - bias) - h is fused into the filter, gated; the bias,
        a random walk of baro_bias_nsd_mps_rthz, is learnt from alt - h while a position
        source gives the height (within 1 s) and held otherwise, so without the GPS the
        barometer holds the height where the GPS left it."""
        cfg = self.config
        nav = self._delayed
        P = self._P
        r = cfg.baro_alt_std_m ** 2
        h = -nav.p[2]
        if self._baro_bias_var is None:  # the first sample: its offset from the filter's height
            self._baro_bias, self._baro_bias_var = b.alt_m - h, r
            self._baro_last_usec = b.time_usec
        dt = max(0.0, (b.time_usec - self._baro_last_usec) * 1e-6)
        self._baro_last_usec = b.time_usec
        self._baro_bias_var = min(self._baro_bias_var + cfg.baro_bias_nsd_mps_rthz ** 2 * dt, r)
        y = (b.alt_m - self._baro_bias) - h
        self._innov_baro = y
        s = P[2, 2] + r + self._baro_bias_var
        referenced = (not self._src.baro_height_ref and self._last_pos_z_usec is not None
                      and b.time_usec - self._last_pos_z_usec <= 1_000_000)
        if referenced:  # the bias from this sample, before the filter moves the height
            sb = self._baro_bias_var + r + P[2, 2]
            kb = self._baro_bias_var / sb
            self._baro_bias += kb * (b.alt_m - h - self._baro_bias)
            self._baro_bias_var *= 1.0 - kb
        if y * y > (cfg.innovation_gate_sigma ** 2) * s:
            return False
        ph = -P[:, 2]  # P H^T, H = -e_z
        K = ph / s
        self._inject((K * y).tolist())
        self._P = P - np.outer(K, ph)
        self._n_baro += 1
        if self._last_z_aid_usec is None or b.time_usec > self._last_z_aid_usec:
            self._last_z_aid_usec = b.time_usec
        return True

    def _fuse_mag(self, m: MagSample) -> bool:
        """EKF2's 3-D magnetometer fusion with a known earth field F (NED): the measurement
        is R(q)^T F in body FRD. With q_true = q (x) exp(dtheta), R_true^T F = m0 + [m0]x
        dtheta (m0 = R^T F), so H = [m0]x on the attitude error: the field's vertical part
        gives the tilt an absolute reference the accelerometer's bias cannot shift, its
        horizontal part the heading. Gated per axis; the heading innovation is reported."""
        cfg = self.config
        q = self._delayed.q
        r = _rot(q)
        m0 = _mtv(r, cfg.mag_field_ned_gauss)
        y = [m.field_frd_gauss[i] - m0[i] for i in range(3)]
        psi = _field_heading(q, m.field_frd_gauss)
        self._innov_mag = _wrap(self._mag_declination - psi) if psi is not None else 0.0
        H = np.array(((0.0, -m0[2], m0[1]), (m0[2], 0.0, -m0[0]), (-m0[1], m0[0], 0.0)))
        P = self._P
        PHt = P[:, 6:9] @ H.T
        S = H @ PHt[6:9] + np.eye(3) * cfg.mag_std_gauss ** 2
        gate = cfg.innovation_gate_sigma
        if any(y[i] * y[i] > gate * gate * S[i, i] for i in range(3)):
            return False
        K = PHt @ np.linalg.inv(S)
        self._inject((K @ np.array(y)).tolist())
        self._P = P - K @ PHt.T
        self._n_mag += 1
        return True

    def _fuse_block(self, i: int, y: list[float], std: list[float]) -> tuple[bool, float]:
        """A 3-axis direct observation of error states i..i+2; gated per axis."""
        P = self._P
        (a, b, c), (_, e, f), (_, _, k) = P[i:i + 3, i:i + 3].tolist()
        a += std[0] * std[0]
        e += std[1] * std[1]
        k += std[2] * std[2]
        gate = self.config.innovation_gate_sigma
        ratio = max(abs(y[0]) / math.sqrt(a), abs(y[1]) / math.sqrt(e), abs(y[2]) / math.sqrt(k)) / gate
        if not ratio <= 1.0:
            return False, ratio
        # S^-1 of the symmetric 3x3 S = [[a b c] [b e f] [c f k]] by its adjugate
        A, B, C = e * k - f * f, c * f - b * k, b * f - c * e
        det = a * A + b * B + c * C
        if not det > 0.0:
            return False, ratio
        E, F, K_ = a * k - c * c, b * c - a * f, a * e - b * b
        Si = np.array(((A, B, C), (B, E, F), (C, F, K_))) / det
        PHt = P[:, i:i + 3]
        K = PHt @ Si
        self._inject((K @ np.array(y)).tolist())
        P -= K @ PHt.T
        return True, ratio

    def _inject(self, dx: list[float]) -> None:
        nav = self._delayed
        p, v = nav.p, nav.v
        p[0] += dx[0]
        p[1] += dx[1]
        p[2] += dx[2]
        v[0] += dx[3]
        v[1] += dx[4]
        v[2] += dx[5]
        _qmul_rotvec(nav.q, dx[6], dx[7], dx[8])
        ba, bg = self._ba, self._bg
        ba[0] += dx[9]
        ba[1] += dx[10]
        ba[2] += dx[11]
        bg[0] += dx[12]
        bg[1] += dx[13]
        bg[2] += dx[14]

    def _pos_std(self, fix: PositionFix) -> list[float]:
        """A fix's position std per axis: a GPS's eph / epv with EKF2's floors
        (gps_pos_noise_m, 1.5 x it vertically), mocap's own with pos_std_floor_m."""
        cfg = self.config
        if fix.source is PositionSource.GPS:
            n = cfg.gps_pos_noise_m
            return [max(float(fix.pos_std_m[0]), n), max(float(fix.pos_std_m[1]), n),
                    max(float(fix.pos_std_m[2]), 1.5 * n)]
        return [max(float(x), cfg.pos_std_floor_m) for x in fix.pos_std_m]

    def _vel_std(self, fix: PositionFix) -> list[float]:
        """A fix's velocity std per axis: a GPS's speed accuracy with EKF2's floor
        (gps_vel_noise_mps, x1.5 down), else its own (vel_std_default_mps without) with
        vel_std_floor_mps."""
        cfg = self.config
        if fix.source is PositionSource.GPS:
            sacc = cfg.vel_std_default_mps if fix.vel_std_mps is None else max(float(x) for x in fix.vel_std_mps)
            v = max(sacc, cfg.gps_vel_noise_mps)
            return [v, v, 1.5 * v]
        sv = (cfg.vel_std_default_mps,) * 3 if fix.vel_std_mps is None else fix.vel_std_mps
        return [max(float(x), cfg.vel_std_floor_mps) for x in sv]

    def _aided(self, t_usec: int, height: bool = True) -> None:
        """A position fix was fused (or reset to) at t_usec: horizontal aiding, and height
        aiding unless its height was not fused."""
        self._last_xy_aid_usec = t_usec
        if not height:
            return
        if self._last_z_aid_usec is None or t_usec > self._last_z_aid_usec:
            self._last_z_aid_usec = t_usec
        self._last_pos_z_usec = t_usec

    def _gps_checks(self, fix: PositionFix) -> bool:
        """EKF2's GPS quality checks (EstimatorConfig.gps_check_mask): True if this fix may be
        fused. Before the first fusion the checks must also have held for gps_check_time_s."""
        cfg = self.config
        m = cfg.gps_check_mask
        ok = (fix.fix_type >= 3
              and not (m & 1 and fix.satellites < cfg.gps_req_nsats)
              and not (m & 4 and fix.pos_std_m[0] > cfg.gps_req_eph_m)
              and not (m & 8 and fix.pos_std_m[2] > cfg.gps_req_epv_m)
              and not (m & 16 and fix.vel_std_mps is not None and max(fix.vel_std_mps) > cfg.gps_req_sacc_mps))
        self._last_gps_ok = ok
        if not ok:
            self._n_gps_failed += 1
            if not self._gps_checks_passed:
                self._gps_pass_since_usec = None
            return False
        if not self._gps_checks_passed:
            if self._gps_pass_since_usec is None:
                self._gps_pass_since_usec = fix.time_usec
            if (fix.time_usec - self._gps_pass_since_usec) * 1e-6 < cfg.gps_check_time_s:
                return False
            self._gps_checks_passed = True
        return True

    def _decay_offset(self, dt: float) -> None:
        """One step of the smoothing offset's critically damped decay (x' = A x, A = [[0, 1],
        [-w^2, -2w]] per axis, w = 1 / output_tau_s), exactly: e^{-w dt} [[1 + w dt, dt],
        [-w^2 dt, 1 - w dt]]."""
        o = self._off
        if o[0] == o[1] == o[2] == o[3] == o[4] == o[5] == 0.0:
            return
        w = 1.0 / self._src.output_tau_s
        e = math.exp(-w * dt)
        a, b, c, d = e * (1.0 + w * dt), e * dt, -e * w * w * dt, e * (1.0 - w * dt)
        for i in range(3):
            p, v = o[i], o[3 + i]
            o[i], o[3 + i] = a * p + b * v, c * p + d * v

    def _reset_position(self, fix: PositionFix, sp: list[float], keep_height: bool = False) -> None:
        """EKF2's reset after a long rejection: position and velocity replace the estimate.

        The velocity: the fix's own if it has one; else differenced from the earlier fixes of
        the last reset_vel_window_s (the pair with the least variance 2 (sp/T)^2 + (g T/2)^2:
        the fixes' noise, and up to 1 g of acceleration over the pair's span T); else zero
        with init_vel_std_mps. The old velocity is kept never: it is what diverged."""
        cfg = self.config
        nav, P = self._delayed, self._P
        if keep_height:  # the horizontal position only (the barometer keeps the height)
            nav.p[0], nav.p[1] = fix.pos_ned_m[0], fix.pos_ned_m[1]
            P[0:2, :] = 0.0
            P[:, 0:2] = 0.0
            P[0, 0], P[1, 1] = sp[0] ** 2, sp[1] ** 2
        else:
            nav.p[:] = fix.pos_ned_m
            P[0:3, :] = 0.0
            P[:, 0:3] = 0.0
            P[0, 0], P[1, 1], P[2, 2] = sp[0] ** 2, sp[1] ** 2, sp[2] ** 2
        if fix.vel_ned_mps is not None:
            v = list(fix.vel_ned_mps)
            if fix.source is PositionSource.GPS:
                var = [x * x for x in self._vel_std(fix)]
            else:
                sv = cfg.init_vel_std_mps if fix.vel_std_mps is None else max(
                    max(float(x) for x in fix.vel_std_mps), cfg.vel_std_floor_mps)
                var = [sv * sv] * 3
        else:
            v, var = [0.0, 0.0, 0.0], [cfg.init_vel_std_mps ** 2] * 3
            best = math.inf
            for t0, p0, sp0 in self._recent_fixes:
                T = (fix.time_usec - t0) * 1e-6
                if not 0.0 < T <= cfg.reset_vel_window_s + 1e-9:
                    continue
                vr = [(sp[i] ** 2 + sp0[i] ** 2) / (T * T) + (0.5 * cfg.gravity_mps2 * T) ** 2
                      for i in range(3)]
                if max(vr) < best and max(vr) < cfg.init_vel_std_mps ** 2:
                    best = max(vr)
                    v = [(fix.pos_ned_m[i] - p0[i]) / T for i in range(3)]
                    var = vr
        nav.v[:] = v
        P[3:6, :] = 0.0
        P[:, 3:6] = 0.0
        P[3, 3], P[4, 4], P[5, 5] = var
        self._n_resets += 1
        self._reset_now = True

    # ------------------------------------------------------------------ init, output
    def _level(self, s: ImuSample) -> None:
        if self._lvl_t0_usec is None:
            self._lvl_t0_usec = s.time_usec
        a = s.accel_frd_mps2
        self._lvl_sum[0] += a[0]
        self._lvl_sum[1] += a[1]
        self._lvl_sum[2] += a[2]
        self._lvl_n += 1

    def _try_initialise(self, fix: PositionFix) -> None:
        cfg = self.config
        P = self._P
        P[:] = 0.0
        if fix.q_wxyz_ned_frd is not None:
            w, x, y, z = fix.q_wxyz_ned_frd
            n = math.sqrt(w * w + x * x + y * y + z * z)
            q = [w / n, x / n, y / n, z / n]
            sa = cfg.att_std_default_rad if fix.att_std_rad is None else fix.att_std_rad
            sa = max(float(sa), cfg.att_std_floor_rad)
            att_var = (sa * sa,) * 3
        else:
            last = self._last_imu
            if (self._lvl_n == 0 or last is None or self._lvl_t0_usec is None
                    or (last.time_usec - self._lvl_t0_usec) * 1e-6 < cfg.level_time_s):
                return
            fx, fy, fz = (c / self._lvl_n for c in self._lvl_sum)
            roll = math.atan2(-fy, -fz)
            pitch = math.atan2(fx, math.sqrt(fy * fy + fz * fz))
            cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
            cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
            q = [cr * cp, sr * cp, cr * sp, -sr * sp]  # yaw 0
            att_var = (cfg.init_tilt_std_rad ** 2, cfg.init_tilt_std_rad ** 2, cfg.init_yaw_std_rad ** 2)
            psi0 = _field_heading(q, self._last_mag.field_frd_gauss) if self._last_mag is not None else None
            if psi0 is not None:  # the heading from the magnetometer: R = Rz(psi) R(roll, pitch)
                psi = _wrap(self._mag_declination - psi0)
                cz, sz = math.cos(0.5 * psi), math.sin(0.5 * psi)
                w, x, y, z = q
                q = [cz * w - sz * z, cz * x - sz * y, cz * y + sz * x, cz * z + sz * w]
                sh = cfg.mag_std_gauss / math.hypot(cfg.mag_field_ned_gauss[0], cfg.mag_field_ned_gauss[1])
                att_var = (att_var[0], att_var[1], max(sh, 2.0 * cfg.init_tilt_std_rad) ** 2)
        self._src = cfg.for_source(fix.source)
        self._delay_us = int(round(self._src.delay_s * 1e6))
        nav = self._delayed
        nav.t_usec = fix.time_usec
        nav.p[:] = fix.pos_ned_m
        # a GPS starts from rest (as EKF2's alignment; a receiver's velocity noise, 0.2 m/s
        # and more, would start the vehicle on the ground rising or sinking), its velocity
        # fused from the next fix on; mocap brings none
        nav.v[:] = fix.vel_ned_mps if fix.vel_ned_mps is not None and fix.source is not PositionSource.GPS else _Z3
        nav.q[:] = q
        nav.prev = None
        while self._imu and self._imu[0].time_usec <= fix.time_usec:
            nav.prev = self._imu.popleft()
        if nav.prev is None and self._imu:
            nav.prev = self._imu[0]
        self._ba[:] = _Z3
        self._bg[:] = _Z3
        sp = self._pos_std(fix)
        if fix.vel_ned_mps is None:
            sv = (cfg.init_vel_std_mps,) * 3
        elif fix.source is PositionSource.GPS:
            sv = self._vel_std(fix)
        else:
            sv = (cfg.init_vel_std_mps if fix.vel_std_mps is None else max(fix.vel_std_mps),) * 3
        d = [sp[0] ** 2, sp[1] ** 2, sp[2] ** 2, sv[0] ** 2, sv[1] ** 2, sv[2] ** 2, *att_var,
             *(cfg.accel_bias_init_std_mps2 ** 2,) * 3, *(cfg.gyro_bias_init_std_radps ** 2,) * 3]
        P[np.diag_indices(15)] = d
        self._acc_dt = 0.0
        self._acc_dv[:] = _Z3
        self._acc_dth[:] = _Z3
        self._acc_R = None
        self._initialised = True
        self._last_fix_usec = fix.time_usec
        self._aided(fix.time_usec)
        self._off[:] = [0.0] * 6
        self._resync_output()
        self._state = self._output_state()
        self._n_updates += 1

    def _resync_output(self) -> None:
        cfg = self.config
        out = self._out
        out.copy_from(self._delayed)
        for s in self._imu:
            out.step(s, self._ba, self._bg, cfg.gravity_mps2, cfg.max_imu_dt_s)

    def _output_state(self) -> VehicleState:
        out = self._out
        lp = self._gyro_lp if self._gyro_lp is not None else _Z3
        bg = self._bg
        rate_frd = (lp[0] - bg[0], lp[1] - bg[1], lp[2] - bg[2])
        o = self._off
        return VehicleState(
            pos_zup_m=pos_ned_to_zup((out.p[0] - o[0], out.p[1] - o[1], out.p[2] - o[2])),
            vel_zup_mps=vel_ned_to_zup((out.v[0] - o[3], out.v[1] - o[4], out.v[2] - o[5])),
            euler_zup_rad=euler_ned_to_zup(euler_from_quat(tuple(out.q))),
            rate_flu_radps=frd_to_flu(rate_frd),
        )


def _att_innovation(q: list[float], qm: tuple[float, float, float, float]) -> Vec3:
    """2 vec(q^-1 (x) q_m): the local (body) rotation from the estimate to the measurement."""
    w, x, y, z = q
    mw, mx, my, mz = qm
    n = math.sqrt(mw * mw + mx * mx + my * my + mz * mz)
    mw, mx, my, mz = mw / n, mx / n, my / n, mz / n
    ew = w * mw + x * mx + y * my + z * mz
    ex = w * mx - x * mw - y * mz + z * my
    ey = w * my + x * mz - y * mw - z * mx
    ez = w * mz - x * my + y * mx - z * mw
    if ew < 0.0:
        ew, ex, ey, ez = -ew, -ex, -ey, -ez
    return (2.0 * ex, 2.0 * ey, 2.0 * ez)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _field_heading(q: list[float], field_frd) -> float | None:
    """The angle from north of the field's horizontal part, rotated into NED by q (rad);
    None if that part is too small to say (under 0.02 gauss)."""
    n = _mv(_rot(q), field_frd)
    if math.hypot(n[0], n[1]) < 0.02:
        return None
    return math.atan2(n[1], n[0])


def _restamped(fix: PositionFix, time_usec: int) -> PositionFix:
    return replace(fix, time_usec=time_usec)
