"""The estimator's configuration: one frozen, validated dataclass.

The IMU noise defaults are the sim's (sim/sensors.py): PX4 SITL's iris IMU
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
    gps_delay_s: float = 0.13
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
    fuse_baro: bool = False
    baro_alt_std_m: float = 0.5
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
    accel_range_mps2: float = 16.0 * 9.80665  # the IMU's (sim/sensors.py's default, PX4's 16 g)
    accel_clip_handling: bool = True          # False: a clipped sample is trusted as read
    accel_clip_noise_mps2: float = 16.0 * 9.80665

    # gating and resets
    innovation_gate_sigma: float = 5.0
    reset_after_s: float = 1.0  # a rejected fix this long after the last accepted one resets
    # a reset's velocity, when the fix has none: differenced from the fixes of the last
    # reset_vel_window_s (the pair whose variance is least), else zero at init_vel_std_mps
    reset_vel_window_s: float = 0.1

    # initialisation
    level_time_s: float = 0.05   # accel averaged this long before levelling (no fix attitude)
    init_vel_std_mps: float = 0.5
    init_tilt_std_rad: float = 5.0 * _DEG
    init_yaw_std_rad: float = 30.0 * _DEG

    # health
    fix_timeout_s: float = 0.2
    healthy_pos_std_m: float = 0.1

    def __post_init__(self) -> None:
        for name in (
            "gyro_noise_density_radps_rthz", "gyro_bias_random_walk_radps2_rthz",
            "gyro_bias_init_std_radps", "accel_noise_density_mps2_rthz",
            "accel_bias_random_walk_mps3_rthz", "accel_bias_init_std_mps2", "gravity_mps2",
            "predict_period_s", "max_imu_dt_s", "pos_std_floor_m", "vel_std_floor_mps", "vel_std_default_mps",
            "att_std_floor_rad", "att_std_default_rad", "baro_alt_std_m",
            "innovation_gate_sigma", "reset_after_s", "accel_range_mps2", "mag_std_gauss",
            "accel_clip_noise_mps2", "reset_vel_window_s", "level_time_s", "init_vel_std_mps",
            "init_tilt_std_rad", "init_yaw_std_rad", "fix_timeout_s", "healthy_pos_std_m",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0.0:
                raise EstimatorConfigError(f"estimator.{name} must be positive and finite, got {v!r}")
        for name in ("gyro_cutoff_hz", "fusion_delay_s", "mocap_delay_s", "gps_delay_s"):
            v = getattr(self, name)
            if v is None and name == "fusion_delay_s":
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0.0:
                raise EstimatorConfigError(f"estimator.{name} must be >= 0 and finite, got {v!r}")
            if name != "gyro_cutoff_hz" and v > 0.5:
                raise EstimatorConfigError(f"estimator.{name} must be <= 0.5 s (the IMU buffer), got {v!r}")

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
        for name in ("compensate_latency", "fuse_baro", "accel_clip_handling"):
            if not isinstance(getattr(self, name), bool):
                raise EstimatorConfigError(f"estimator.{name} must be a bool, got {getattr(self, name)!r}")
