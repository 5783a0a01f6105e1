"""The sim's sensors (issue 12, item 1): IMU, barometer and a position source (motion capture
or GPS), seeded and deterministic, driven by the plant's true state. Pure: no I/O, no clock.

What each model does, per sample period ``dt`` (rate ``f = 1/dt``):

* white noise of density ``N`` (unit/sqrt(Hz)): a zero-mean Gaussian of std ``N sqrt(f)``;
* bias random walk of density ``K`` (the density of the bias' white driver, unit*sqrt(Hz),
  i.e. unit/s/sqrt(Hz)): ``b[k+1] = b[k] + K sqrt(dt) n[k]``, so ``var(b(t)) = K^2 t``;
* a constant turn-on bias drawn once (std ``*_turn_on_bias_sigma_*``, 0 = none);
* the IMU reading is clipped to its range after noise and bias.

This is the discretisation of PX4's Gazebo-classic IMU plugin (sitl_gazebo-classic
``gazebo_imu_plugin.cpp``, the kalibr model), without its first-order bias correlation time
(the brief asks for a random walk; the plugin's tau of 1000 s / 300 s changes nothing within
a flight).

The accelerometer's specific force is the DIFFERENCE OF THE TRUE VELOCITY over the last
control period, ``(v_k - v_{k-1})/dt - g``, rotated into the body with the mean of the two
attitudes. Why this and not the plant's derivative at the current state: the difference holds
every force that acted over the period (thrust through the motor lag, the ground's reaction
when resting on it, the wind drag another model adds) without this module knowing any of them,
and it is what a real IMU delivers (PX4 integrates delta-velocity over the sample); the
derivative at the current state would need the plant's private force model, misses the ground
reaction (it would read free fall on the ground with motors off) and the next command is not
known when the sample is taken. The cost is half a period of lag, below the noise at 1 kHz.
The first sample (no previous velocity) uses the current thrust along body z (on the ground:
the ground's reaction, ``g`` up).

The position source samples the truth at its own rate (which must be a whole number of control
periods), each sample is dropped with ``dropout_prob`` or inside an outage interval, and what
survives ARRIVES ``latency_s`` later (the first control step at or after it), carrying the time
it was taken in ``time_usec``. The barometer has no latency: it arrives at the step it is taken.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from contract.frames import (
    FlatEarth,
    euler_zup_to_ned,
    flip_yz,
    flu_to_frd,
    quat_from_euler,
    quat_mul,
    rotation_from_euler,
)
from contract.sensors import (
    EARTH_FIELD_NED_GAUSS,
    HIL_GPS_SPEED_ACCURACY_MPS,
    PX4_HOME,
    BaroSample,
    ImuSample,
    MagSample,
    Measurements,
    PositionFix,
    PositionSource,
)

Vec3 = tuple[float, float, float]

# PX4's Gazebo-classic iris IMU (PX4-SITL_gazebo-classic, models/iris/iris.sdf, the
# rotors_gazebo_imu_plugin block): gyroscopeNoiseDensity 0.00018665 rad/s/sqrt(Hz),
# gyroscopeRandomWalk 3.8785e-05 rad/s^2/sqrt(Hz), gyroscopeTurnOnBiasSigma 0.0087 rad/s,
# accelerometerNoiseDensity 0.00186 m/s^2/sqrt(Hz), accelerometerRandomWalk 0.006
# m/s^3/sqrt(Hz), accelerometerTurnOnBiasSigma 0.196 m/s^2.
PX4_GYRO_NOISE_DENSITY = 0.00018665
PX4_GYRO_RANDOM_WALK = 3.8785e-05
PX4_GYRO_TURN_ON_BIAS_SIGMA = 0.0087
PX4_ACCEL_NOISE_DENSITY = 0.00186
PX4_ACCEL_RANDOM_WALK = 0.006
PX4_ACCEL_TURN_ON_BIAS_SIGMA = 0.196
# Ranges of the usual flight-controller IMUs (ICM-20602/42688 class: +-2000 deg/s, +-16 g).
GYRO_RANGE_RADPS = math.radians(2000.0)
ACCEL_RANGE_MPS2 = 16.0 * 9.80665
# PX4's simulated barometer (src/modules/simulation/sensor_baro_sim/SensorBaroSim.cpp):
# 1 Pa RMS white noise, drift 0 Pa/s by default, run every 50 ms (20 Hz).
PX4_BARO_NOISE_PA = 1.0
PX4_BARO_RATE_HZ = 20.0
# The GPS models (GpsConfig.model), each with PX4's own constants:
#
# "gazebo_classic": PX4-SITL_gazebo-classic's gazebo_gps_plugin (include/gazebo_gps_plugin.h,
#   models/gps/gps.sdf with gpsNoise on): 5 Hz, 120 ms late; per sample (dt = 0.2 s) white noise
#   of density 2e-4 m/sqrt(Hz) (xy) and 4e-4 (z) times sqrt(dt), a bias whose driver is a random
#   walk of 2.0 (xy) and 4.0 (z) (m/s)/sqrt(Hz): b += (rw sqrt(dt) n) dt - b / 60 (the plugin's
#   discretisation, the decay per sample, not per second), velocity noise of 0.2 (xy) and 0.4 (z)
#   (m/s)/sqrt(Hz) times sqrt(dt); it reports eph = epv = 1.0 m, 10 satellites, a 3D fix. What that
#   gives: a bias of about 0.98 m (xy) and 1.97 m (z) correlated over 60 samples (12 s), white
#   position noise of 0.1 mm, velocity noise of 0.09 (xy) and 0.18 (z) m/s. A single-point
#   receiver: metres of slow wander, centimetres of short-term noise.
# "px4_sim": PX4's sensor_gps_sim (src/modules/simulation/sensor_gps_sim/SensorGpsSim.cpp, the
#   SIH's GPS, "rate-corrected from GZBridge (30 Hz) to SIH (8 Hz)"; GZBridge::addGpsNoise feeds
#   the gz x500's navsat the same first-order Gauss-Markov model, "based on ublox F9P"): 8 Hz, no
#   latency; per sample n = 0.76 n + 0.02 * 0.8 w (position, down x1.5), v = 0.54 v + 0.4 * 0.05 w
#   (velocity, down x1.2); it reports eph 0.9 m, epv 1.78 m, s_variance 0.4 m/s, SIM_GPS_USED = 10
#   satellites. What that gives: 2.5 cm (xy) and 3.7 cm (down) of error correlated over 0.46 s,
#   2.4 cm/s of velocity noise: an RTK-class error behind a single-point receiver's eph.
# "white": independent Gaussian errors of pos_std_m / alt_std_m / vel_std_mps per sample (the
#   project's first GPS; not a receiver, kept for experiments), 5 Hz, 120 ms late.
GPS_MODELS = ("gazebo_classic", "px4_sim", "white")
PX4_GPS_RATE_HZ = 5.0       # gazebo_gps_plugin kDefaultUpdateRate
PX4_GPS_DELAY_S = 0.12      # gazebo_gps_plugin gps_delay_
CLASSIC_GPS_XY_NOISE_DENSITY = 2.0e-4   # m/sqrt(Hz)
CLASSIC_GPS_Z_NOISE_DENSITY = 4.0e-4
CLASSIC_GPS_XY_RANDOM_WALK = 2.0        # (m/s)/sqrt(Hz)
CLASSIC_GPS_Z_RANDOM_WALK = 4.0
CLASSIC_GPS_VXY_NOISE_DENSITY = 0.2     # (m/s)/sqrt(Hz)
CLASSIC_GPS_VZ_NOISE_DENSITY = 0.4
CLASSIC_GPS_CORRELATION_SAMPLES = 60.0  # gps_corellation_time_ (applied per sample)
CLASSIC_GPS_STD_XY_M = 1.0              # std_xy_, std_z_: reported as eph, epv
CLASSIC_GPS_STD_Z_M = 1.0
SIH_GPS_RATE_HZ = 8.0                   # ScheduleOnInterval(125_ms)
SIH_GPS_POS_MARKOV = 0.76
SIH_GPS_POS_DRIVE_M = 0.02 * 0.8        # _pos_random_walk * _pos_noise_amplitude
SIH_GPS_VEL_MARKOV = 0.54
SIH_GPS_VEL_DRIVE_MPS = 0.4 * 0.05      # _vel_noise_density * _vel_noise_amplitude
SIH_GPS_DOWN_POS, SIH_GPS_DOWN_VEL = 1.5, 1.2
SIH_GPS_EPH_M, SIH_GPS_EPV_M, SIH_GPS_SACC_MPS = 0.9, 1.78, 0.4
GPS_SATELLITES = 10                     # both: satellites_visible 10, SIM_GPS_USED 10
# PX4's Gazebo-classic magnetometer plugin (gazebo_magnetometer_plugin): noise density
# 0.4e-3 gauss/sqrt(Hz), bias random walk 6.4e-6 gauss/s/sqrt(Hz), 100 Hz. The field:
# contract.sensors.EARTH_FIELD_NED_GAUSS (the fcu's estimator assumes the same; a scenario
# that sets another must give [fcu.estimator] mag_field_ned_gauss too).
PX4_MAG_NOISE_DENSITY = 0.4e-3
PX4_MAG_RANDOM_WALK = 6.4e-6
PX4_MAG_RATE_HZ = 100.0

# ISA troposphere, as PX4's SensorBaroSim / MAVLink simulators use it.
ISA_P0_PA = 101325.0
ISA_T0_K = 288.15
ISA_LAPSE_KPM = 0.0065
ISA_EXP = 5.25588  # g / (R L)


def isa_pressure_pa(alt_amsl_m: float) -> float:
    return ISA_P0_PA * (1.0 - ISA_LAPSE_KPM * alt_amsl_m / ISA_T0_K) ** ISA_EXP


def isa_altitude_m(pressure_pa: float) -> float:
    return ISA_T0_K / ISA_LAPSE_KPM * (1.0 - (pressure_pa / ISA_P0_PA) ** (1.0 / ISA_EXP))


def _check(name: str, value: float, *, positive: bool = False, non_negative: bool = False) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value)):
        raise ValueError(f"field {name!r} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"field {name!r} must be > 0, got {value!r}")
    if non_negative and value < 0:
        raise ValueError(f"field {name!r} must be >= 0, got {value!r}")


def _check_rate(name: str, rate_hz: float) -> None:
    """A sample period of whole microseconds, at most 10 kHz."""
    _check(name, rate_hz, positive=True)
    period_us = 1e6 / rate_hz
    if rate_hz > 10_000.0 or abs(period_us - round(period_us)) > 1e-6 * period_us:
        raise ValueError(f"field {name!r} must give a whole number of microseconds per sample "
                         f"(at most 10 kHz), got {rate_hz!r} Hz")


def _check_outages(name: str, outages: tuple[tuple[float, float], ...]) -> None:
    for i, (t0, t1) in enumerate(outages):
        if not (math.isfinite(t0) and math.isfinite(t1) and 0.0 <= t0 < t1):
            raise ValueError(f"field '{name}[{i}]' must be [start_s, end_s] with 0 <= start < end, "
                             f"got {[t0, t1]}")


@dataclass(frozen=True, slots=True)
class ImuConfig:
    """Gyro and accelerometer, sampled once per control step (the lockstep period).

    Densities: ``*_noise_density`` in rad/s/sqrt(Hz) and m/s^2/sqrt(Hz); ``*_random_walk`` the
    density of the bias' white driver in rad/s^2/sqrt(Hz) and m/s^3/sqrt(Hz). Defaults: PX4's
    SITL iris IMU, except the turn-on biases (0 here, PX4's are 0.0087 rad/s and 0.196 m/s^2:
    set them to fly with them)."""

    gyro_noise_density_radps_rthz: float = PX4_GYRO_NOISE_DENSITY
    gyro_random_walk_radps2_rthz: float = PX4_GYRO_RANDOM_WALK
    gyro_turn_on_bias_sigma_radps: float = 0.0
    gyro_range_radps: float = GYRO_RANGE_RADPS
    accel_noise_density_mps2_rthz: float = PX4_ACCEL_NOISE_DENSITY
    accel_random_walk_mps3_rthz: float = PX4_ACCEL_RANDOM_WALK
    accel_turn_on_bias_sigma_mps2: float = 0.0
    accel_range_mps2: float = ACCEL_RANGE_MPS2

    def __post_init__(self) -> None:
        for f in ("gyro_noise_density_radps_rthz", "gyro_random_walk_radps2_rthz",
                  "gyro_turn_on_bias_sigma_radps", "accel_noise_density_mps2_rthz",
                  "accel_random_walk_mps3_rthz", "accel_turn_on_bias_sigma_mps2"):
            _check(f"sensors.imu.{f}", getattr(self, f), non_negative=True)
        _check("sensors.imu.gyro_range_radps", self.gyro_range_radps, positive=True)
        _check("sensors.imu.accel_range_mps2", self.accel_range_mps2, positive=True)


@dataclass(frozen=True, slots=True)
class BaroConfig:
    """Barometer: white pressure noise (Pa, 1-sigma), a linear drift (Pa/s) and a random-walk
    drift (Pa/sqrt(s)). Defaults: PX4's SensorBaroSim (20 Hz, 1 Pa, no drift); the gz x500's
    BMP390 is 50 Hz and 3 Pa, PX4's SIH drifts 0.1 Pa/s."""

    rate_hz: float = PX4_BARO_RATE_HZ
    noise_std_pa: float = PX4_BARO_NOISE_PA
    drift_pa_per_s: float = 0.0
    drift_random_walk_pa_rthz: float = 0.0

    def __post_init__(self) -> None:
        _check_rate("sensors.baro.rate_hz", self.rate_hz)
        _check("sensors.baro.noise_std_pa", self.noise_std_pa, non_negative=True)
        _check("sensors.baro.drift_pa_per_s", self.drift_pa_per_s)
        _check("sensors.baro.drift_random_walk_pa_rthz", self.drift_random_walk_pa_rthz, non_negative=True)


@dataclass(frozen=True, slots=True)
class MocapConfig:
    """Motion capture: position (and optionally attitude) with white noise, latency, dropouts.

    Defaults: a mocap-class system as the issue specifies (100 Hz, 1 mm, 10 ms)."""

    rate_hz: float = 100.0
    pos_std_m: float = 0.001
    latency_s: float = 0.010
    dropout_prob: float = 0.0
    outages_s: tuple[tuple[float, float], ...] = ()
    attitude: bool = False
    att_std_rad: float = 0.0

    def __post_init__(self) -> None:
        _check_rate("sensors.mocap.rate_hz", self.rate_hz)
        _check("sensors.mocap.pos_std_m", self.pos_std_m, non_negative=True)
        _check("sensors.mocap.latency_s", self.latency_s, non_negative=True)
        _check("sensors.mocap.att_std_rad", self.att_std_rad, non_negative=True)
        if not 0.0 <= self.dropout_prob < 1.0:
            raise ValueError(f"field 'sensors.mocap.dropout_prob' must be in [0, 1), got {self.dropout_prob!r}")
        _check_outages("sensors.mocap.outages_s", self.outages_s)


@dataclass(frozen=True, slots=True)
class GpsConfig:
    """A GPS receiver: position (LOCAL_NED around the origin) and NED velocity, with the
    accuracies it reports (eph, epv, speed accuracy), satellites and fix type; HIL_GPS on the
    wire. ``model`` (GPS_MODELS, above): "gazebo_classic" (the default: PX4 SITL's classic
    plugin), "px4_sim" (PX4's sensor_gps_sim / the gz x500) or "white".

    rate_hz, latency_s: None takes the model's (5 Hz / 0.12 s; 8 Hz / 0; 5 Hz / 0.12 s).
    noise_scale: multiplies every noise figure of the model and the accuracies it reports
        (0: exact fixes that still say the receiver's eph; 0.02 on "gazebo_classic": an
        RTK-class 2 cm wander, reported as 2 cm).
    satellites: satellites used; fix_type: 3 = a 3D fix (PX4's models report both always).
    pos_std_m, alt_std_m, vel_std_mps: the "white" model's standard deviations only.
    """

    model: str = "gazebo_classic"
    rate_hz: float | None = None
    latency_s: float | None = None
    noise_scale: float = 1.0
    satellites: int = GPS_SATELLITES
    fix_type: int = 3
    pos_std_m: float = 0.5
    alt_std_m: float = 0.8
    vel_std_mps: float = 0.1
    dropout_prob: float = 0.0
    outages_s: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.model not in GPS_MODELS:
            raise ValueError(f"field 'sensors.gps.model' must be one of {GPS_MODELS}, got {self.model!r}")
        if self.rate_hz is not None:
            _check_rate("sensors.gps.rate_hz", self.rate_hz)
        for f in ("pos_std_m", "alt_std_m", "vel_std_mps", "noise_scale"):
            _check(f"sensors.gps.{f}", getattr(self, f), non_negative=True)
        if self.latency_s is not None:
            _check("sensors.gps.latency_s", self.latency_s, non_negative=True)
        for f, hi in (("satellites", 255), ("fix_type", 8)):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= hi:
                raise ValueError(f"field 'sensors.gps.{f}' must be an integer in [0, {hi}], got {v!r}")
        if not 0.0 <= self.dropout_prob < 1.0:
            raise ValueError(f"field 'sensors.gps.dropout_prob' must be in [0, 1), got {self.dropout_prob!r}")
        _check_outages("sensors.gps.outages_s", self.outages_s)

    @property
    def sample_rate_hz(self) -> float:
        if self.rate_hz is not None:
            return float(self.rate_hz)
        return SIH_GPS_RATE_HZ if self.model == "px4_sim" else PX4_GPS_RATE_HZ

    @property
    def delay_s(self) -> float:
        if self.latency_s is not None:
            return float(self.latency_s)
        return 0.0 if self.model == "px4_sim" else PX4_GPS_DELAY_S

    def reported_std(self) -> tuple[Vec3, float]:
        """(eph, eph, epv) in m and the speed accuracy in m/s the receiver reports."""
        k = self.noise_scale
        if self.model == "gazebo_classic":
            return (CLASSIC_GPS_STD_XY_M * k,) * 2 + (CLASSIC_GPS_STD_Z_M * k,), HIL_GPS_SPEED_ACCURACY_MPS
        if self.model == "px4_sim":
            return (SIH_GPS_EPH_M * k,) * 2 + (SIH_GPS_EPV_M * k,), SIH_GPS_SACC_MPS
        return (self.pos_std_m * k,) * 2 + (self.alt_std_m * k,), self.vel_std_mps * k


@dataclass(frozen=True, slots=True)
class MagConfig:
    """Magnetometer: the earth's field (NED, gauss) rotated into body FRD, white noise of
    ``noise_density`` (gauss/sqrt(Hz)) and a bias random walk (gauss/s/sqrt(Hz)) from a
    turn-on bias of ``turn_on_bias_sigma_gauss``; PX4 SITL's plugin defaults."""

    rate_hz: float = PX4_MAG_RATE_HZ
    noise_density_gauss_rthz: float = PX4_MAG_NOISE_DENSITY
    random_walk_gauss_ps_rthz: float = PX4_MAG_RANDOM_WALK
    turn_on_bias_sigma_gauss: float = 0.0
    field_ned_gauss: Vec3 = EARTH_FIELD_NED_GAUSS

    def __post_init__(self) -> None:
        _check_rate("sensors.mag.rate_hz", self.rate_hz)
        for f in ("noise_density_gauss_rthz", "random_walk_gauss_ps_rthz", "turn_on_bias_sigma_gauss"):
            _check(f"sensors.mag.{f}", getattr(self, f), non_negative=True)
        if len(self.field_ned_gauss) != 3 or not all(math.isfinite(v) for v in self.field_ned_gauss):
            raise ValueError(f"field 'sensors.mag.field_ned_gauss' must be 3 finite numbers, got {self.field_ned_gauss!r}")
        if not 0.05 <= math.hypot(self.field_ned_gauss[0], self.field_ned_gauss[1]) <= 2.0:
            raise ValueError("field 'sensors.mag.field_ned_gauss' needs a horizontal part of 0.05-2 gauss "
                             f"(the earth's is 0.1-0.4), got {self.field_ned_gauss!r}")


@dataclass(frozen=True, slots=True)
class SensorConfig:
    """The scenario's ``[sensors]`` table. ``truth = True`` (the default): no sensors, the
    exact state goes out as ODOMETRY as before. Otherwise an IMU always, a barometer if
    ``baro``, and one position source, ``position = "mocap" | "gps" | "none"``."""

    truth: bool = True
    seed: int = 0
    position: str = "mocap"
    imu: ImuConfig = field(default_factory=ImuConfig)
    baro: BaroConfig | None = field(default_factory=BaroConfig)
    mocap: MocapConfig = field(default_factory=MocapConfig)
    gps: GpsConfig = field(default_factory=GpsConfig)
    origin_lat_lon_alt: tuple[float, float, float] = PX4_HOME
    mag: MagConfig | None = None  # None: no magnetometer (a [sensors.mag] table turns it on)

    def __post_init__(self) -> None:
        if self.position not in ("mocap", "gps", "none"):
            raise ValueError(f"field 'sensors.position' must be one of ('mocap', 'gps', 'none'), "
                             f"got {self.position!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"field 'sensors.seed' must be an integer >= 0, got {self.seed!r}")

    @property
    def origin(self) -> FlatEarth:
        return FlatEarth(*self.origin_lat_lon_alt)


@dataclass(frozen=True, slots=True)
class Kinematics:
    """The plant's true state at one instant, as the sensors need it (zup / FLU, SI)."""

    time_usec: int
    pos_zup_m: Vec3
    vel_zup_mps: Vec3
    euler_zup_rad: Vec3
    rate_flu_radps: Vec3


def _period_steps(name: str, rate_hz: float, step_us: int) -> int:
    period_us = round(1e6 / rate_hz)
    if period_us % step_us:
        raise ValueError(f"field {name!r}: a sample period of {period_us} us is not a whole number "
                         f"of control periods ({step_us} us)")
    return period_us // step_us


class _Normals:
    """Standard normals drawn from one generator in blocks (the same sequence either way)."""

    def __init__(self, rng: np.random.Generator, width: int, block: int = 4096) -> None:
        self.rng, self.width, self.block = rng, width, block
        self._buf = np.empty((0, width))
        self._i = 0

    def next(self) -> np.ndarray:
        if self._i >= len(self._buf):
            self._buf = self.rng.standard_normal((self.block, self.width))
            self._i = 0
        row = self._buf[self._i]
        self._i += 1
        return row


def _small_rotation(v: Vec3) -> tuple[float, float, float, float]:
    """The unit quaternion of the rotation vector v (rad)."""
    a = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    if a < 1e-12:
        return (1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2])
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), v[0] * s, v[1] * s, v[2] * s)


class SensorSuite:
    """All sensors of one vehicle. ``sample(kin, prev, ...)`` once per control step, in order,
    returns that step's Measurements (the IMU sample, and whatever baro/position samples
    arrive at it).

    Parameters
    ----------
    config : the scenario's SensorConfig (``truth`` False).
    step_us : the control (lockstep) period, us; the IMU rate is 1e6/step_us.
    gravity_mps2 : the plant's g, m/s^2.
    """

    def __init__(self, config: SensorConfig, step_us: int, gravity_mps2: float) -> None:
        self.config = config
        self.step_us = step_us
        self.dt_s = step_us * 1e-6
        self.g = gravity_mps2
        # One independent stream per sensor: turning the GPS on does not change the IMU's noise.
        seqs = np.random.SeedSequence(config.seed).spawn(5)
        imu_rng, baro_rng, mocap_rng, gps_rng, mag_rng = (np.random.default_rng(s) for s in seqs)
        imu = config.imu
        self._imu_n = _Normals(imu_rng, 12)
        turn_on = imu_rng.standard_normal(6)
        self.gyro_bias_radps = turn_on[0:3] * imu.gyro_turn_on_bias_sigma_radps
        self.accel_bias_mps2 = turn_on[3:6] * imu.accel_turn_on_bias_sigma_mps2
        rt_f = 1.0 / math.sqrt(self.dt_s)
        rt_dt = math.sqrt(self.dt_s)
        self._scale = np.array([imu.gyro_noise_density_radps_rthz * rt_f] * 3
                               + [imu.gyro_random_walk_radps2_rthz * rt_dt] * 3
                               + [imu.accel_noise_density_mps2_rthz * rt_f] * 3
                               + [imu.accel_random_walk_mps3_rthz * rt_dt] * 3)
        self._baro_rng = baro_rng
        self._baro_every = (_period_steps("sensors.baro.rate_hz", config.baro.rate_hz, step_us)
                            if config.baro is not None else 0)
        self._baro_drift_pa = 0.0
        self._pos_rng = mocap_rng if config.position == "mocap" else gps_rng
        if config.position == "mocap":
            self._pos_every = _period_steps("sensors.mocap.rate_hz", config.mocap.rate_hz, step_us)
            self._latency_us = round(config.mocap.latency_s * 1e6)
        elif config.position == "gps":
            gps = config.gps
            self._pos_every = _period_steps("sensors.gps.rate_hz", gps.sample_rate_hz, step_us)
            self._latency_us = round(gps.delay_s * 1e6)
            self._gps_std, self._gps_sacc = gps.reported_std()
            self._gps_bias = self._gps_stationary(gps_rng)
            self._gps_vel_err = np.zeros(3)
            if gps.model == "px4_sim":  # the velocity's Markov state from its stationary law too
                k = gps.noise_scale * SIH_GPS_VEL_DRIVE_MPS / math.sqrt(1.0 - SIH_GPS_VEL_MARKOV ** 2)
                self._gps_vel_err = gps_rng.standard_normal(3) * k * np.array([1.0, 1.0, SIH_GPS_DOWN_VEL])
        else:
            self._pos_every = 0
            self._latency_us = 0
        mag = config.mag
        self._mag_every = _period_steps("sensors.mag.rate_hz", mag.rate_hz, step_us) if mag is not None else 0
        if mag is not None:
            self._mag_rng = mag_rng
            self.mag_bias_gauss = mag_rng.standard_normal(3) * mag.turn_on_bias_sigma_gauss
            dt_mag = self._mag_every * self.dt_s
            self._mag_scale = np.array([mag.noise_density_gauss_rthz / math.sqrt(dt_mag)] * 3
                                       + [mag.random_walk_gauss_ps_rthz * math.sqrt(dt_mag)] * 3)
            self._field_zup = np.array(flip_yz(mag.field_ned_gauss))
        self._in_flight: deque[tuple[int, PositionFix]] = deque()  # (arrival time_usec, fix)
        # the last GPS fix's error when taken (fix - truth, zup, m): what the sim logs
        self.gps_error_zup_m: Vec3 = (math.nan, math.nan, math.nan)
        self._step = 0
        self.dropped = 0  # position samples lost to dropouts and outages

    # -- IMU ---------------------------------------------------------------------------
    def _specific_force_flu(self, kin: Kinematics, prev: Kinematics | None,
                            thrust_per_mass_mps2: float, on_ground: bool) -> np.ndarray:
        R = np.array(rotation_from_euler(kin.euler_zup_rad))
        if prev is None:
            if on_ground:
                return R.T @ np.array([0.0, 0.0, self.g])
            return np.array([0.0, 0.0, thrust_per_mass_mps2])
        dt = (kin.time_usec - prev.time_usec) * 1e-6
        f_zup = (np.array(kin.vel_zup_mps) - np.array(prev.vel_zup_mps)) / dt + np.array([0.0, 0.0, self.g])
        R_prev = np.array(rotation_from_euler(prev.euler_zup_rad))
        return 0.5 * (R.T + R_prev.T) @ f_zup

    def _imu(self, kin: Kinematics, prev: Kinematics | None, thrust_per_mass_mps2: float,
             on_ground: bool) -> ImuSample:
        imu = self.config.imu
        n = self._imu_n.next() * self._scale
        # bias first, then the reading: the walk's increment of this period is in this sample
        self.gyro_bias_radps = self.gyro_bias_radps + n[3:6]
        self.accel_bias_mps2 = self.accel_bias_mps2 + n[9:12]
        f_flu = self._specific_force_flu(kin, prev, thrust_per_mass_mps2, on_ground)
        gyro = np.array(flu_to_frd(kin.rate_flu_radps)) + self.gyro_bias_radps + n[0:3]
        accel = np.array(flu_to_frd(tuple(f_flu))) + self.accel_bias_mps2 + n[6:9]
        gyro = np.clip(gyro, -imu.gyro_range_radps, imu.gyro_range_radps)
        accel = np.clip(accel, -imu.accel_range_mps2, imu.accel_range_mps2)
        return ImuSample(kin.time_usec, tuple(accel.tolist()), tuple(gyro.tolist()))

    # -- magnetometer ------------------------------------------------------------------
    def _mag(self, kin: Kinematics) -> MagSample:
        n = self._mag_rng.standard_normal(6) * self._mag_scale
        self.mag_bias_gauss = self.mag_bias_gauss + n[3:6]
        R = np.array(rotation_from_euler(kin.euler_zup_rad))
        m = np.array(flu_to_frd(tuple((R.T @ self._field_zup).tolist()))) + self.mag_bias_gauss + n[0:3]
        return MagSample(kin.time_usec, tuple(m.tolist()))

    # -- barometer ---------------------------------------------------------------------
    def _baro(self, kin: Kinematics) -> BaroSample:
        baro = self.config.baro
        alt0 = self.config.origin_lat_lon_alt[2]
        dt = self._baro_every * self.dt_s
        self._baro_drift_pa += baro.drift_pa_per_s * dt
        noise = float(self._baro_rng.standard_normal())
        if baro.drift_random_walk_pa_rthz:  # a second draw only then: the noise stays the same without it
            self._baro_drift_pa += baro.drift_random_walk_pa_rthz * math.sqrt(dt) * float(self._baro_rng.standard_normal())
        p_pa = isa_pressure_pa(alt0 + kin.pos_zup_m[2]) + self._baro_drift_pa + baro.noise_std_pa * noise
        return BaroSample(kin.time_usec, isa_altitude_m(p_pa) - alt0, p_pa * 0.01)

    # -- position source ---------------------------------------------------------------
    def _lost(self, t_s: float, prob: float, outages) -> bool:
        u = float(self._pos_rng.random())  # drawn every sample: the noise after an outage is the same
        return u < prob or any(t0 <= t_s < t1 for t0, t1 in outages)

    def _mocap(self, kin: Kinematics) -> PositionFix | None:
        m = self.config.mocap
        n = self._pos_rng.standard_normal(6)
        if self._lost(kin.time_usec * 1e-6, m.dropout_prob, m.outages_s):
            return None
        x, y, z = kin.pos_zup_m
        pos_ned = (float(x + m.pos_std_m * n[0]), float(-y + m.pos_std_m * n[1]), float(-z + m.pos_std_m * n[2]))
        q = att_std = None
        if m.attitude:
            q_true = quat_from_euler(euler_zup_to_ned(kin.euler_zup_rad))
            q = quat_mul(q_true, _small_rotation(tuple((m.att_std_rad * n[3:6]).tolist())))
            att_std = m.att_std_rad
        return PositionFix(kin.time_usec, pos_ned, (m.pos_std_m,) * 3, None, None, q, att_std,
                           100, PositionSource.MOCAP)

    def _gps_stationary(self, rng: np.random.Generator) -> np.ndarray:
        """The GPS's slow error (NED, m) drawn from its stationary distribution: the receiver
        has been on long before the flight (the classic plugin starts its bias at zero and
        reaches that spread after about a minute)."""
        g = self.config.gps
        k = g.noise_scale
        if g.model == "gazebo_classic":
            dt = 1.0 / g.sample_rate_hz
            a = 1.0 - 1.0 / CLASSIC_GPS_CORRELATION_SAMPLES
            drive = np.array([CLASSIC_GPS_XY_RANDOM_WALK, CLASSIC_GPS_XY_RANDOM_WALK, CLASSIC_GPS_Z_RANDOM_WALK])
            return rng.standard_normal(3) * k * drive * math.sqrt(dt) * dt / math.sqrt(1.0 - a * a)
        if g.model == "px4_sim":
            s = k * SIH_GPS_POS_DRIVE_M / math.sqrt(1.0 - SIH_GPS_POS_MARKOV ** 2)
            return rng.standard_normal(3) * s * np.array([1.0, 1.0, SIH_GPS_DOWN_POS])
        return np.zeros(3)

    def _gps(self, kin: Kinematics) -> PositionFix | None:
        """One receiver sample (the model's noise advances even when the sample is lost:
        an outage does not freeze the receiver's error)."""
        g = self.config.gps
        n = self._pos_rng.standard_normal(9)
        k = g.noise_scale
        x, y, z = kin.pos_zup_m
        vx, vy, vz = kin.vel_zup_mps
        pos = np.array([x, -y, -z])
        vel = np.array([vx, -vy, -vz])
        if g.model == "gazebo_classic":
            dt = 1.0 / g.sample_rate_hz
            rdt = math.sqrt(dt)
            white = k * rdt * np.array([CLASSIC_GPS_XY_NOISE_DENSITY, CLASSIC_GPS_XY_NOISE_DENSITY,
                                        CLASSIC_GPS_Z_NOISE_DENSITY]) * n[0:3]
            walk = k * rdt * np.array([CLASSIC_GPS_XY_RANDOM_WALK, CLASSIC_GPS_XY_RANDOM_WALK,
                                       CLASSIC_GPS_Z_RANDOM_WALK]) * n[3:6]
            self._gps_bias = self._gps_bias + walk * dt - self._gps_bias / CLASSIC_GPS_CORRELATION_SAMPLES
            pos = pos + white + self._gps_bias
            vel = vel + k * rdt * np.array([CLASSIC_GPS_VXY_NOISE_DENSITY, CLASSIC_GPS_VXY_NOISE_DENSITY,
                                            CLASSIC_GPS_VZ_NOISE_DENSITY]) * n[6:9]
        elif g.model == "px4_sim":
            down = np.array([1.0, 1.0, SIH_GPS_DOWN_POS])
            self._gps_bias = SIH_GPS_POS_MARKOV * self._gps_bias + k * SIH_GPS_POS_DRIVE_M * down * n[0:3]
            self._gps_vel_err = (SIH_GPS_VEL_MARKOV * self._gps_vel_err
                                 + k * SIH_GPS_VEL_DRIVE_MPS * np.array([1.0, 1.0, SIH_GPS_DOWN_VEL]) * n[3:6])
            pos = pos + self._gps_bias
            vel = vel + self._gps_vel_err
        else:
            std = np.array([g.pos_std_m, g.pos_std_m, g.alt_std_m]) * k
            pos = pos + std * n[0:3]
            vel = vel + k * g.vel_std_mps * n[3:6]
        if self._lost(kin.time_usec * 1e-6, g.dropout_prob, g.outages_s):
            return None
        self.gps_error_zup_m = (float(pos[0] - x), float(-pos[1] - y), float(-pos[2] - z))
        return PositionFix(kin.time_usec, tuple(pos.tolist()), self._gps_std, tuple(vel.tolist()),
                           (self._gps_sacc,) * 3, source=PositionSource.GPS, fix_type=g.fix_type,
                           satellites=g.satellites)

    # -- one step ----------------------------------------------------------------------
    def sample(self, kin: Kinematics, prev: Kinematics | None, *, thrust_per_mass_mps2: float = 0.0,
               on_ground: bool = False) -> Measurements:
        """This step's measurements. ``kin`` is the truth now, ``prev`` the truth one control
        period before (None at the first step, where ``thrust_per_mass_mps2``, the total motor
        thrust over the mass, and ``on_ground`` give the specific force)."""
        k = self._step
        self._step += 1
        imu = self._imu(kin, prev, thrust_per_mass_mps2, on_ground)
        baro = (self._baro(kin),) if self._baro_every and k % self._baro_every == 0 else ()
        if self._pos_every and k % self._pos_every == 0:
            fix = self._mocap(kin) if self.config.position == "mocap" else self._gps(kin)
            if fix is None:
                self.dropped += 1
            else:
                self._in_flight.append((kin.time_usec + self._latency_us, fix))
        mag = (self._mag(kin),) if self._mag_every and k % self._mag_every == 0 else ()
        arrived = []
        while self._in_flight and self._in_flight[0][0] <= kin.time_usec:
            arrived.append(self._in_flight.popleft()[1])
        return Measurements(kin.time_usec, (imu,), baro, tuple(arrived), mag)
