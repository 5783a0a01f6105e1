"""The estimator's configuration: one frozen, validated dataclass.

The IMU noise defaults are the sim's (sim/sensor_models.py): PX4 SITL's iris IMU
(PX4-SITL_gazebo-classic ``models/iris/iris.sdf``, the ``rotors_gazebo_imu_plugin`` block):

- gyro noise density 1.8665e-4 rad/s/sqrt(Hz), bias random walk 3.8785e-5 rad/s^2/sqrt(Hz),
  turn-on bias sigma 0.0087 rad/s (the initial bias uncertainty here),
- accel noise density 1.86e-3 m/s^2/sqrt(Hz), bias random walk 6e-3 m/s^3/sqrt(Hz),
  turn-on bias sigma 0.196 m/s^2.

The gyro low-pass cutoff defaults to PX4's ``IMU_GYRO_CUTOFF`` (40 Hz); the covariance
prediction period to EKF2's ``EKF2_PREDICT_US`` (10 ms; a fusion predicts the covariance
up to its own time first), the innovation gate to EKF2's 5 sigma.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from contract.sensors import EARTH_FIELD_NED_GAUSS

_DEG = math.pi / 180.0


class EstimatorConfigError(ValueError):
    """An estimator configuration value is invalid; the message names the field."""


@dataclass(frozen=True, slots=True)
class EstimatorConfig:
    """Noise model, timing and health thresholds of the error-state EKF (fcu/estimator/ekf.py).

    Noise densities are continuous-time (per sqrt(Hz)); the filter integrates them over its
    own prediction interval, so they do not depend on the IMU rate.
    """

    # IMU noise (PX4 SITL defaults, module docstring)
    gyro_noise_density_radps_rthz: float = 1.8665e-4
    gyro_bias_random_walk_radps2_rthz: float = 3.8785e-5
    gyro_bias_init_std_radps: float = 0.0087
    accel_noise_density_mps2_rthz: float = 1.86e-3
    accel_bias_random_walk_mps3_rthz: float = 6.0e-3
    accel_bias_init_std_mps2: float = 0.196
    gravity_mps2: float = 9.8  # the project's g (fcu VehicleModel, the scenarios)

    # output: the gyro's first-order low-pass (PX4 IMU_GYRO_CUTOFF); 0 = unfiltered
    gyro_cutoff_hz: float = 40.0

    # timing
    # the delayed horizon: the filter lives this far behind the newest IMU sample, so fixes up
    # to this latency are fused when they were taken (a later one is fused at the horizon and
    # counted late). None: from the first fix's source, as EKF2's EKF2_EV_DELAY and
    # EKF2_GPS_DELAY: mocap_delay_s for ODOMETRY (the sim's mocap: 10 ms late), gps_delay_s
    # for HIL_GPS (the sim's GPS: 120 ms late)
    fusion_delay_s: float | None = None
    mocap_delay_s: float = 0.02
    gps_delay_s: float = 0.11  # EKF2_GPS_DELAY (PX4 SITL's classic GPS is 120 ms late: 10 ms late here)
    predict_period_s: float = 0.01    # covariance prediction interval (nominal: every sample)
    compensate_latency: bool = True   # False: a fix is fused as if taken when it arrived
    max_imu_dt_s: float = 0.02        # a longer IMU gap is integrated as this long

    # measurement noise floors (a fix's own std is used when larger)
    pos_std_floor_m: float = 0.0005
    vel_std_floor_mps: float = 0.005
    # a fix's velocity without its own std (HIL_GPS carries none): the sim's GPS (EKF2's
    # EKF2_GPS_V_NOISE default, 0.3, is sized for real receivers; the floor below trusted it
    # at 5 mm/s, and the position loop flew the noise)
    vel_std_default_mps: float = 0.1
    att_std_floor_rad: float = 0.001
    att_std_default_rad: float = 0.05 * _DEG  # when a fix has attitude without att_std_rad
    # GPS fusion (EKF2's parameters): a fix's position std is max(eph, gps_pos_noise_m)
    # horizontally and max(epv, 1.5 gps_pos_noise_m) vertically (EKF2_GPS_P_NOISE, "1.5 as a
    # typical ratio of vacc/hacc"), its velocity's max(sacc, gps_vel_noise_mps), x1.5 down
    # (EKF2_GPS_V_NOISE)
    gps_pos_noise_m: float = 0.5
    gps_vel_noise_mps: float = 0.3
    # GPS quality checks (EKF2_GPS_CHECK's bits 0 satellites, 2 eph, 3 epv, 4 speed accuracy;
    # a 3D fix always): a fix is fused only if it passes them, and the first one only after
    # they have passed for gps_check_time_s (EKF2_REQ_GPS_H: 10 s in EKF2, 0.5 s in PX4
    # SITL's rcS, taken here). HIL_GPS carries no PDOP, and the drift checks need a land
    # detector the estimator does not have: bits 1 and 5-9 are not checked.
    gps_check_mask: int = 0b11101
    gps_req_nsats: int = 6          # EKF2_REQ_NSATS
    gps_req_eph_m: float = 3.0      # EKF2_REQ_EPH
    gps_req_epv_m: float = 5.0      # EKF2_REQ_EPV
    gps_req_sacc_mps: float = 0.5   # EKF2_REQ_SACC
    gps_check_time_s: float = 0.5   # EKF2_REQ_GPS_H (PX4 SITL)
    # barometer: fused with its own bias estimate against the filter's height (EKF2's
    # HeightBiasEstimator, the GPS height the reference: EKF2_HGT_REF = 1), the bias learnt
    # only while a position source gives the height and held without one. None: with a GPS
    # (EKF2_BARO_CTRL), not with mocap (bit-identical to the runs before the baro was fused)
    fuse_baro: bool | None = None
    # the height's reference with a GPS (EKF2_HGT_REF): "gps" (EKF2's default: the GPS height
    # fused, the barometer's bias learnt against it) or "baro" (the barometer fused with the
    # offset it had at initialisation, the GPS height not fused: what PX4 flew with its
    # Gazebo-classic SITL, EKF2_HGT_MODE 0, and what a metre-class receiver's vertical wander
    # calls for); the GPS's vertical velocity is fused either way
    height_ref: str = "gps"
    baro_alt_std_m: float = 3.5     # EKF2_BARO_NOISE
    baro_bias_nsd_mps_rthz: float = 0.13  # EKF2's baro_bias_nsd (ekf2 common.h)
    # dead reckoning: without horizontal aiding for noaid_timeout_s the horizontal position is
    # no longer valid (EKF2_NOAID_TOUT); without height aiding for height_timeout_s the height
    # (EKF2's hgt_fusion_timeout_max)
    noaid_timeout_s: float = 5.0
    height_timeout_s: float = 5.0
    # the output predictor's corrections (EKF2_TAU_POS, EKF2_TAU_VEL): a correction of the
    # delayed state reaches the output through a critically damped second-order filter of
    # this time constant, so position and velocity stay continuous (and consistent: v = dp/dt)
    # when a 5 Hz GPS fix moves them; 0: at once (exact). None: 0.25 s with a GPS, 0 with mocap
    output_tau_s: float | None = None
    # magnetometer (EKF2's 3-D fusion, EKF2_MAG_TYPE): fused while the position fixes bring no
    # attitude of their own (a mocap's attitude is better); it gives the initial yaw too. The
    # earth's field the fcu assumes (EKF2 looks it up in the WMM): PX4's home, declination 0,
    # as the sim's default (contract.sensors)
    fuse_mag: bool = True
    mag_std_gauss: float = 0.01  # per axis; EKF2_MAG_NOISE is 0.05, sized for real interference
    mag_field_ned_gauss: tuple[float, float, float] = EARTH_FIELD_NED_GAUSS

    # accelerometer clipping (EKF2's delta_vel_clipping / bad_acc_clipping): a sample with an
    # axis at the range's limit hides an unknown part of the specific force, so the velocity
    # (and position) variance of that axis grows by (accel_clip_noise_mps2 * dt)^2 for it, as
    # EKF2 sets the delta-velocity variance to sq(dt * BADACC_BIAS_PNOISE). EKF2's 0.5 g is
    # sized for vibration clipping; an impact (the rigid ground's touchdown: ~600 m/s^2 for
    # 1 ms against 16 g) hides an excess of the range's order, hence the default of one range.
    accel_range_mps2: float = 16.0 * 9.80665  # the IMU's (sim/sensor_models.py's default, PX4's 16 g)
    accel_clip_handling: bool = True          # False: a clipped sample is trusted as read
    accel_clip_noise_mps2: float = 16.0 * 9.80665

    # gating and resets
    innovation_gate_sigma: float = 5.0  # EKF2_GPS_P_GATE, EKF2_GPS_V_GATE, EKF2_BARO_GATE
    reset_after_s: float = 1.0  # a rejected fix this long after the last accepted one resets
    gps_reset_after_s: float = 7.0  # ... for a GPS (EKF2's reset_timeout_max)
    # a reset's velocity, when the fix has none: differenced from the fixes of the last
    # reset_vel_window_s (the pair whose variance is least), else zero at init_vel_std_mps
    reset_vel_window_s: float = 0.1

    # initialisation
    level_time_s: float = 0.05   # accel averaged this long before levelling (no fix attitude)
    init_vel_std_mps: float = 0.5
    init_tilt_std_rad: float = 5.0 * _DEG
    init_yaw_std_rad: float = 30.0 * _DEG

    # health: a fix within fix_timeout_s and a position std under healthy_pos_std_m (None:
    # 0.2 s and 0.1 m with mocap; 1 s, EKF2's no_aid_timeout_max, and 5 m, COM_POS_FS_EPH,
    # with a GPS)
    fix_timeout_s: float | None = None
    healthy_pos_std_m: float | None = None

    def __post_init__(self) -> None:
        for name in (
            "gyro_noise_density_radps_rthz", "gyro_bias_random_walk_radps2_rthz",
            "gyro_bias_init_std_radps", "accel_noise_density_mps2_rthz",
            "accel_bias_random_walk_mps3_rthz", "accel_bias_init_std_mps2", "gravity_mps2",
            "predict_period_s", "max_imu_dt_s", "pos_std_floor_m", "vel_std_floor_mps", "vel_std_default_mps",
            "att_std_floor_rad", "att_std_default_rad", "baro_alt_std_m",
            "innovation_gate_sigma", "reset_after_s", "accel_range_mps2", "mag_std_gauss",
            "accel_clip_noise_mps2", "reset_vel_window_s", "level_time_s", "init_vel_std_mps",
            "init_tilt_std_rad", "init_yaw_std_rad", "gps_pos_noise_m", "gps_vel_noise_mps",
            "gps_req_eph_m", "gps_req_epv_m", "gps_req_sacc_mps", "gps_reset_after_s",
            "baro_bias_nsd_mps_rthz", "noaid_timeout_s", "height_timeout_s",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0.0:
                raise EstimatorConfigError(f"estimator.{name} must be positive and finite, got {v!r}")
        for name in ("fix_timeout_s", "healthy_pos_std_m"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
                                  or v <= 0.0):
                raise EstimatorConfigError(f"estimator.{name} must be positive and finite (or unset), got {v!r}")
        for name in ("gps_check_mask", "gps_req_nsats"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 1023:
                raise EstimatorConfigError(f"estimator.{name} must be an integer in [0, 1023], got {v!r}")
        for name in ("gyro_cutoff_hz", "fusion_delay_s", "mocap_delay_s", "gps_delay_s", "gps_check_time_s",
                     "output_tau_s"):
            v = getattr(self, name)
            if v is None and name in ("fusion_delay_s", "output_tau_s"):
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0.0:
                raise EstimatorConfigError(f"estimator.{name} must be >= 0 and finite, got {v!r}")
            if name in ("fusion_delay_s", "mocap_delay_s", "gps_delay_s") and v > 0.5:
                raise EstimatorConfigError(f"estimator.{name} must be <= 0.5 s (the IMU buffer), got {v!r}")

        for name in ("compensate_latency", "accel_clip_handling", "fuse_mag"):
            if not isinstance(getattr(self, name), bool):
                raise EstimatorConfigError(f"estimator.{name} must be a bool, got {getattr(self, name)!r}")
        if self.height_ref not in ("gps", "baro"):
            raise EstimatorConfigError(f"estimator.height_ref must be 'gps' or 'baro', got {self.height_ref!r}")
        if self.fuse_baro is not None and not isinstance(self.fuse_baro, bool):
            raise EstimatorConfigError(f"estimator.fuse_baro must be a bool (or unset), got {self.fuse_baro!r}")
        f = self.mag_field_ned_gauss
        if (not isinstance(f, tuple | list) or len(f) != 3 or not all(isinstance(v, int | float) and
                                                                     math.isfinite(v) for v in f)
                or math.hypot(f[0], f[1]) < 0.05):
            raise EstimatorConfigError("estimator.mag_field_ned_gauss must be 3 finite numbers with a horizontal "
                                       f"part of at least 0.05 gauss, got {f!r}")

    def delay_for(self, source) -> float:
        """The delayed horizon (s) for a filter initialised from a fix of ``source``."""
        if self.fusion_delay_s is not None:
            return float(self.fusion_delay_s)
        return float(self.gps_delay_s if getattr(source, "value", source) == "gps" else self.mocap_delay_s)

    @property
    def max_delay_s(self) -> float:
        """The longest horizon any source may get (the IMU kept before initialisation)."""
        if self.fusion_delay_s is not None:
            return float(self.fusion_delay_s)
        return float(max(self.mocap_delay_s, self.gps_delay_s))

    def for_source(self, source) -> SourceSettings:
        """What depends on the first fix's source (mocap or a GPS): the settings above whose
        None means "the source's default"."""
        gps = getattr(source, "value", source) == "gps"
        tau = self.output_tau_s if self.output_tau_s is not None else (0.25 if gps else 0.0)
        return SourceSettings(
            gps=gps, delay_s=self.delay_for(source),
            fuse_baro=(self.fuse_baro if self.fuse_baro is not None else gps) or (gps and self.height_ref == "baro"),
            baro_height_ref=gps and self.height_ref == "baro",
            output_tau_s=float(tau),
            fix_timeout_s=float(self.fix_timeout_s if self.fix_timeout_s is not None else (1.0 if gps else 0.2)),
            healthy_pos_std_m=float(self.healthy_pos_std_m if self.healthy_pos_std_m is not None
                                    else (5.0 if gps else 0.1)),
            reset_after_s=float(self.gps_reset_after_s if gps else self.reset_after_s))


@dataclass(frozen=True, slots=True)
class SourceSettings:
    """EstimatorConfig.for_source: the settings of a filter initialised from one source."""

    gps: bool
    delay_s: float
    fuse_baro: bool
    baro_height_ref: bool  # a GPS filter whose height comes from the barometer, not the GPS
    output_tau_s: float
    fix_timeout_s: float
    healthy_pos_std_m: float
    reset_after_s: float
