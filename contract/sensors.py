"""What the sim's sensors measure and the fcu's estimator reads (issue "Flying on sensors").

Plain frozen values in MAVLink's frames (NED world, FRD body), SI units in the names. The
sim produces them (sim/sensor_models.py), the lockstep codec carries them as PX4's own simulator
messages (HIL_SENSOR for the IMU and the barometer, ODOMETRY with covariance and quality
for an external position source such as motion capture, HIL_GPS for a GPS), and the fcu's
estimator (fcu/estimator/) turns them into a VehicleState for the laws. In truth mode
(``[sensors] truth = true``, the default) none of this exists on the wire: the sim sends
the exact state as ODOMETRY, as before.

``time_usec`` of a measurement is when it was TAKEN (sim time); a measurement with latency
arrives later than that, and the estimator compensates for the difference.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU sample: the specific force and the body rates, in body FRD.

    accel_frd_mps2: specific force (what an accelerometer reads: a - g, so about
        (0, 0, -9.81) at rest level), m/s^2.  gyro_frd_radps: body rates, rad/s.
    """

    time_usec: int
    accel_frd_mps2: Vec3
    gyro_frd_radps: Vec3


@dataclass(frozen=True, slots=True)
class BaroSample:
    """Barometric altitude above the origin's altitude (m; positive up) and pressure (hPa)."""

    time_usec: int
    alt_m: float
    pressure_hpa: float


# The earth's magnetic field at PX4 SITL's home (WMM, Zurich: about 0.48 gauss at 63.5 deg
# inclination; declination 0 here), NED, gauss: the sim's default field and the one the
# fcu's estimator assumes by default.
EARTH_FIELD_NED_GAUSS = (0.214, 0.0, 0.430)

# PX4 SITL's default home (gazebo_gps_plugin: Zurich Irchel park; lat deg, lon deg, alt m
# AMSL): the flat-earth origin of HIL_GPS and the ground link's HOME_POSITION unless a
# scenario or --home says otherwise
PX4_HOME = (47.397742, 8.545594, 488.0)

# The speed accuracy PX4 assumes for every HIL_GPS (simulator_mavlink / mavlink_receiver
# handle_message_hil_gps: s_variance_m_s = 0.25f; HIL_GPS has no field for it): what the
# fcu reads off the wire, and what the sim's GPS models report
HIL_GPS_SPEED_ACCURACY_MPS = 0.25


@dataclass(frozen=True, slots=True)
class MagSample:
    """The magnetic field the magnetometer reads, in body FRD, gauss (HIL_SENSOR xmag..zmag)."""

    time_usec: int
    field_frd_gauss: Vec3


class PositionSource(Enum):
    """Where a PositionFix comes from: it travels as ODOMETRY (MOCAP) or HIL_GPS (GPS)."""

    MOCAP = "mocap"
    GPS = "gps"


@dataclass(frozen=True, slots=True)
class PositionFix:
    """An external position source (motion capture, or a GPS mapped to local NED).

    pos_ned_m: position in LOCAL_NED, m.  pos_std_m: its standard deviation per axis, m.
    vel_ned_mps / vel_std_mps: velocity if the source measures it (a GPS does, mocap not:
        None).  q_wxyz_ned_frd: attitude if the source measures it (mocap does; None).
    att_std_rad: the attitude's standard deviation (rad), if given.
    quality: 0..100 (ODOMETRY.quality; 0 = invalid, -1 unknown as MAVLink defines it).
    source: MOCAP or GPS (for a GPS, pos_std_m is (eph, eph, epv) and vel_std_mps the speed
        accuracy, sacc, on every axis).
    fix_type: a GPS's fix (MAVLink GPS_FIX_TYPE: 0-1 none, 2 2D, 3 3D, ...); 3 for mocap.
    satellites: a GPS's satellites used (0: not a GPS, or unknown).
    """

    time_usec: int
    pos_ned_m: Vec3
    pos_std_m: Vec3
    vel_ned_mps: Vec3 | None = None
    vel_std_mps: Vec3 | None = None
    q_wxyz_ned_frd: tuple[float, float, float, float] | None = None
    att_std_rad: float | None = None
    quality: int = 100
    source: PositionSource = PositionSource.MOCAP
    fix_type: int = 3
    satellites: int = 0


@dataclass(frozen=True, slots=True)
class Measurements:
    """Everything that arrived for one control step: the IMU samples taken since the last
    step (oldest first; one per step at the control rate), and the baro samples, position
    fixes and magnetometer samples that arrived during it (each with its own, earlier,
    ``time_usec`` when delayed)."""

    time_usec: int
    imu: tuple[ImuSample, ...] = ()
    baro: tuple[BaroSample, ...] = ()
    position: tuple[PositionFix, ...] = ()
    mag: tuple[MagSample, ...] = ()
