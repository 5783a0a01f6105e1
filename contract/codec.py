"""The MAVLink 2 wire codec of the lockstep link: pure encode/decode functions, no connection
layer. Shared by the fcu and the sim. The lockstep messages go through contract.fastcodec
(precompiled layouts, checked byte for byte against pymavlink), everything else through
pymavlink's generated codec.

ODOMETRY (sim -> fcu): frame MAV_FRAME_LOCAL_NED, child MAV_FRAME_BODY_FRD (position NED,
attitude quaternion FRD->NED, velocity in body FRD, body rates), ``time_usec`` = sim time,
``reset_counter`` = the sim instance.
HIL_ACTUATOR_CONTROLS (fcu -> sim): the same ``time_usec``; ``controls[0:4]`` the four motor
thrusts in newtons (PX4 quad-X order), ``controls[4]`` the gripper channel (reserved, 0);
``flags`` bit 0 = lockstep.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported anywhere (DESIGN 8)

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from contract import fastcodec  # noqa: E402
from contract.frames import Odometry  # noqa: E402

FLAG_LOCKSTEP = 1
SIM_COMPONENT_ID = 200  # the sim's MAVLink component; the fcu is component 1 of the same system
FCU_COMPONENT_ID = 1
_NAN21 = [float("nan")] * 21
# Plausibility limits of a state on the lockstep link, far beyond anything flown (the sim
# stops at 1e4 m): a finite 1e30 would otherwise run the laws into overflow.
MAX_POS_M = 1e5
MAX_VEL_MPS = 1e3
MAX_RATE_RADPS = 1e3
QUAT_NORM_TOL = 1e-3  # float32 on the wire rounds |q| to 1e-7


class Codec:
    """One MAVLink 2 encoder/parser for one end of one link.

    The lockstep messages (ODOMETRY, HIL_ACTUATOR_CONTROLS, HIL_SENSOR) are packed and
    parsed by contract.fastcodec (precompiled layouts, the same bytes and messages as
    pymavlink's); everything else, and every frame fastcodec does not take whole, goes
    through pymavlink. ``fast=False`` (or a signing codec) uses pymavlink throughout. Each
    frame sent advances the sequence number (mod 256)."""

    def __init__(self, system_id: int, component_id: int, *, fast: bool = True) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.rejected = 0  # datagrams or frames that did not decode
        self.fast = fast

    def decode(self, data: bytes) -> list:
        """Every message in one datagram; anything undecodable is counted and dropped.
        A datagram holds whole frames, so a partial frame left at its end is discarded."""
        if not data:
            self.rejected += 1  # an empty datagram is nobody's message either
            return []
        if not self.fast or self.mav.signing.secret_key is not None:
            return self._decode_pymavlink(data)
        out = []
        pos, n, parse = 0, len(data), fastcodec.parse_fast
        while pos < n:
            got = parse(data, pos)
            if got is None:  # not a whole lockstep frame: pymavlink decides, and counts
                out += self._decode_pymavlink(data[pos:] if pos else data)
                break
            out.append(got[0])
            pos = got[1]
        return out

    def _decode_pymavlink(self, data: bytes) -> list:
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - a hostile datagram must never escape the parser
            msgs = []
            self.rejected += 1
        finally:
            if self.mav.buf_len() > 0:  # a truncated frame at the end of the datagram
                self.rejected += 1
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
            self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        return self._good(msgs)

    def decode_stream(self, data: bytes) -> list:
        """Messages from a byte stream (TCP): a partial frame waits for the next read."""
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001
            msgs = []
            self.rejected += 1
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
        return self._good(msgs)

    def _good(self, msgs: list) -> list:
        """Drops (and counts) what pymavlink's robust parser marked as bad data, and frames
        of message ids the dialect does not define (their CRC can not even be checked)."""
        good = [m for m in msgs if m.get_type() != "BAD_DATA" and not isinstance(m, mavlink.MAVLink_unknown)]
        self.rejected += len(msgs) - len(good)
        return good

    def fast_out(self) -> bool:
        """Frames of the lockstep messages packed by fastcodec (never when signing)."""
        return self.fast and not self.mav.signing.sign_outgoing

    def pack(self, msg) -> bytes:
        """A pymavlink message -> one frame at the current sequence number, then advanced."""
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def encode_odometry(self, odo: Odometry, reset_counter: int) -> bytes:
        x, y, z = odo.pos_ned_m
        vx, vy, vz = odo.vel_frd_mps
        p, q, r = odo.rate_frd_radps
        args = (odo.time_usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
                x, y, z, odo.q_wxyz_ned_frd, vx, vy, vz, p, q, r, _NAN21, _NAN21,
                reset_counter & 0xFF, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100)
        if self.fast_out():
            return fastcodec.pack_odometry(self.mav, *args)
        return self.pack(self.mav.odometry_encode(*args))

    def encode_actuators(self, time_usec: int, motor_thrust_n, gripper: float = 0.0,
                         flags: int = FLAG_LOCKSTEP) -> bytes:
        controls = [0.0] * 16
        controls[0:4] = motor_thrust_n
        controls[4] = gripper
        if self.fast_out():
            return fastcodec.pack_hil_actuator_controls(self.mav, time_usec, controls, 0, flags)
        return self.pack(self.mav.hil_actuator_controls_encode(time_usec, controls, 0, flags))


def is_mavlink2(msg) -> bool:
    """The lockstep link speaks MAVLink 2 only; pymavlink's parser also takes MAVLink 1."""
    return msg.get_msgbuf()[:1] == b"\xfd"


def from_peer(msg, system_id: int, component_id: int) -> bool:
    """A MAVLink 2 frame from this system and component (the other end of the link)."""
    return is_mavlink2(msg) and msg.get_srcSystem() == system_id and msg.get_srcComponent() == component_id


def odometry_from_msg(msg) -> Odometry:
    """ODOMETRY message -> Odometry; raises ValueError for frames we do not speak,
    non-finite or implausible fields (beyond MAX_*, a quaternion not of unit norm)."""
    import math

    if msg.frame_id != mavlink.MAV_FRAME_LOCAL_NED or msg.child_frame_id != mavlink.MAV_FRAME_BODY_FRD:
        raise ValueError(f"ODOMETRY frames {msg.frame_id}/{msg.child_frame_id}, expected LOCAL_NED/BODY_FRD")
    q = msg.q
    vals = (msg.x, msg.y, msg.z, *q, msg.vx, msg.vy, msg.vz, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    if not all(map(math.isfinite, vals)):  # map: the per-step check without a generator frame
        raise ValueError("ODOMETRY has non-finite fields")
    if max(abs(msg.x), abs(msg.y), abs(msg.z)) > MAX_POS_M:
        raise ValueError(f"ODOMETRY position beyond {MAX_POS_M:g} m")
    if max(abs(msg.vx), abs(msg.vy), abs(msg.vz)) > MAX_VEL_MPS:
        raise ValueError(f"ODOMETRY velocity beyond {MAX_VEL_MPS:g} m/s")
    if max(abs(msg.rollspeed), abs(msg.pitchspeed), abs(msg.yawspeed)) > MAX_RATE_RADPS:
        raise ValueError(f"ODOMETRY body rate beyond {MAX_RATE_RADPS:g} rad/s")
    norm = math.hypot(*q)
    if abs(norm - 1.0) > QUAT_NORM_TOL:
        raise ValueError(f"ODOMETRY quaternion of norm {norm:g}, not a rotation")
    return Odometry(
        time_usec=int(msg.time_usec),
        pos_ned_m=(msg.x, msg.y, msg.z),
        q_wxyz_ned_frd=tuple(q),
        vel_frd_mps=(msg.vx, msg.vy, msg.vz),
        rate_frd_radps=(msg.rollspeed, msg.pitchspeed, msg.yawspeed),
    )


# -- sensor mode (issue 12): PX4's simulator messages ------------------------------------
# One datagram per lockstep step: HIL_SENSOR (the trigger, time_usec = this step's sim time)
# then any position fix arriving at this step: ODOMETRY with a pose covariance for motion
# capture (time_usec = when it was taken), HIL_GPS for a GPS.

HIL_SENSOR_IMU_BITS = 0x3F  # XACC..ZGYRO
HIL_SENSOR_MAG_BITS = (mavlink.HIL_SENSOR_UPDATED_XMAG | mavlink.HIL_SENSOR_UPDATED_YMAG
                       | mavlink.HIL_SENSOR_UPDATED_ZMAG)
HIL_SENSOR_BARO_BITS = (mavlink.HIL_SENSOR_UPDATED_ABS_PRESSURE | mavlink.HIL_SENSOR_UPDATED_PRESSURE_ALT
                        | mavlink.HIL_SENSOR_UPDATED_TEMPERATURE)
# pose_covariance: the upper triangle of the 6x6 (x, y, z, roll, pitch, yaw) row by row;
# these are its diagonal entries.
POSE_COV_DIAG = (0, 6, 11, 15, 18, 20)
GPS_UNKNOWN_U16 = 0xFFFF
_ISA_T0_C = 15.0
_ISA_LAPSE_KPM = 0.0065


def _finite_or_raise(what: str, vals) -> None:
    import math

    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{what} has non-finite fields")


def hil_sensor_args(imu, baro=None, mag=None) -> tuple:
    """ImuSample (+ BaroSample and MagSample, if they arrive at this step) -> HIL_SENSOR.

    Accel (specific force) and gyro in body FRD, m/s^2 and rad/s; the magnetic field in body
    FRD, gauss; abs_pressure in hPa, pressure_alt in m above the flat-earth origin (positive
    up), temperature the ISA's at it (degC); no differential pressure. fields_updated: bits
    0-5 (IMU) always, bits 6-8 (mag) only with a mag sample, bits 9, 11, 12 (abs pressure,
    pressure alt, temperature) only with a baro sample; id 0."""
    ax, ay, az = imu.accel_frd_mps2
    gx, gy, gz = imu.gyro_frd_radps
    bits = HIL_SENSOR_IMU_BITS
    p_hpa = alt = temp = 0.0
    mx = my = mz = 0.0
    if baro is not None:
        bits |= HIL_SENSOR_BARO_BITS
        p_hpa, alt = baro.pressure_hpa, baro.alt_m
        temp = _ISA_T0_C - _ISA_LAPSE_KPM * alt
    if mag is not None:
        bits |= HIL_SENSOR_MAG_BITS
        mx, my, mz = mag.field_frd_gauss
    return (imu.time_usec, ax, ay, az, gx, gy, gz, mx, my, mz, p_hpa, 0.0, alt, temp, bits, 0)


def mag_from_hil_sensor(msg):
    """HIL_SENSOR -> MagSample if its mag bits are set, else None; ValueError if the field
    is not finite or beyond 16 gauss (no magnetometer reads more)."""
    from contract.sensors import MagSample

    if msg.fields_updated & HIL_SENSOR_MAG_BITS != HIL_SENSOR_MAG_BITS:
        return None
    field = (msg.xmag, msg.ymag, msg.zmag)
    _finite_or_raise("HIL_SENSOR mag", field)
    if max(abs(v) for v in field) > 16.0:
        raise ValueError("HIL_SENSOR mag values out of range")
    return MagSample(int(msg.time_usec), field)


def imu_baro_from_hil_sensor(msg):
    """HIL_SENSOR -> (ImuSample, BaroSample or None); ValueError without all IMU bits or with
    non-finite or out-of-range values (beyond MAX_RATE_RADPS, 1e3 m/s^2)."""
    from contract.sensors import BaroSample, ImuSample

    if msg.fields_updated & HIL_SENSOR_IMU_BITS != HIL_SENSOR_IMU_BITS:
        raise ValueError(f"HIL_SENSOR fields_updated {msg.fields_updated:#x} lacks the IMU bits")
    accel = (msg.xacc, msg.yacc, msg.zacc)
    gyro = (msg.xgyro, msg.ygyro, msg.zgyro)
    _finite_or_raise("HIL_SENSOR", accel + gyro)
    if max(abs(v) for v in gyro) > MAX_RATE_RADPS or max(abs(v) for v in accel) > 1e3:
        raise ValueError("HIL_SENSOR IMU values out of range")
    imu = ImuSample(int(msg.time_usec), accel, gyro)
    baro = None
    need = mavlink.HIL_SENSOR_UPDATED_ABS_PRESSURE | mavlink.HIL_SENSOR_UPDATED_PRESSURE_ALT
    if msg.fields_updated & need == need:
        _finite_or_raise("HIL_SENSOR baro", (msg.abs_pressure, msg.pressure_alt))
        baro = BaroSample(int(msg.time_usec), msg.pressure_alt, msg.abs_pressure)
    return imu, baro


def mocap_odometry_args(fix, reset_counter: int) -> tuple:
    """A motion-capture PositionFix -> ODOMETRY: frame LOCAL_NED, child BODY_FRD, position,
    q (FRD -> NED; q[0] NaN without attitude), velocities and rates NaN (unknown),
    pose_covariance diagonal = (std_x^2, std_y^2, std_z^2, att^2, att^2, att^2) (attitude
    entries NaN without attitude), off-diagonal 0, velocity_covariance[0] NaN (unknown),
    reset_counter the sim instance, estimator_type MAV_ESTIMATOR_TYPE_MOCAP, quality the fix's.
    time_usec = when the sample was TAKEN."""
    nan = float("nan")
    cov = [0.0] * 21
    for i, s in zip(POSE_COV_DIAG[:3], fix.pos_std_m, strict=True):
        cov[i] = s * s
    if fix.q_wxyz_ned_frd is not None:
        q = list(fix.q_wxyz_ned_frd)
        var = (fix.att_std_rad or 0.0) ** 2
    else:
        q = [nan, 0.0, 0.0, 0.0]
        var = nan
    for i in POSE_COV_DIAG[3:]:
        cov[i] = var
    x, y, z = fix.pos_ned_m
    return (fix.time_usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, x, y, z, q,
            nan, nan, nan, nan, nan, nan, cov, _NAN21, reset_counter & 0xFF,
            mavlink.MAV_ESTIMATOR_TYPE_MOCAP, int(fix.quality))


def is_position_odometry(msg) -> bool:
    """A motion-capture fix (finite pose_covariance[0]), not the truth ODOMETRY of truth mode
    (whose covariances are NaN)."""
    import math

    return math.isfinite(msg.pose_covariance[0])


def position_fix_from_odometry(msg):
    """ODOMETRY with a pose covariance -> PositionFix (MOCAP); ValueError for other frames,
    a missing or negative covariance, non-finite or implausible positions."""
    import math

    from contract.sensors import PositionFix, PositionSource

    if msg.frame_id != mavlink.MAV_FRAME_LOCAL_NED:
        raise ValueError(f"ODOMETRY frame {msg.frame_id}, expected LOCAL_NED")
    pos = (msg.x, msg.y, msg.z)
    _finite_or_raise("ODOMETRY position", pos)
    if max(abs(v) for v in pos) > MAX_POS_M:
        raise ValueError(f"ODOMETRY position beyond {MAX_POS_M:g} m")
    var = [msg.pose_covariance[i] for i in POSE_COV_DIAG[:3]]
    if not all(math.isfinite(v) and v >= 0.0 for v in var):
        raise ValueError("ODOMETRY pose_covariance diagonal missing or negative")
    q = att_std = None
    if math.isfinite(msg.q[0]):
        _finite_or_raise("ODOMETRY q", msg.q)
        norm = math.sqrt(sum(c * c for c in msg.q))
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            raise ValueError(f"ODOMETRY quaternion of norm {norm:g}, not a rotation")
        q = tuple(msg.q)
        v = msg.pose_covariance[POSE_COV_DIAG[3]]
        att_std = math.sqrt(v) if math.isfinite(v) and v >= 0.0 else None
    return PositionFix(int(msg.time_usec), pos, tuple(math.sqrt(v) for v in var), None, None,
                       q, att_std, int(msg.quality), PositionSource.MOCAP)


def encode_hil_gps_msg(mav, fix, origin):
    """A GPS PositionFix -> HIL_GPS: lat/lon (degE7) and alt (mm, AMSL) from the flat earth
    around ``origin`` (contract.frames.FlatEarth), the fix's fix_type, eph/epv = its horizontal /
    vertical accuracy in cm (MAVLink calls them HDOP/VDOP*100; PX4's simulator reads them as
    cm), vel = ground speed, vn/ve/vd in cm/s, cog in cdeg (UINT16_MAX unknown below 0.1 m/s),
    satellites_visible the fix's satellites, id 0, yaw 0 (not available). HIL_GPS has no speed
    accuracy (PX4 assumes 0.25 m/s). time_usec = when it was TAKEN."""
    import math

    lat, lon, alt = origin.geodetic_from_ned(fix.pos_ned_m)
    vn, ve, vd = fix.vel_ned_mps if fix.vel_ned_mps is not None else (0.0, 0.0, 0.0)
    speed = math.hypot(vn, ve)
    cog = round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100) % 36000 if speed > 0.1 else GPS_UNKNOWN_U16

    def cm_u16(m: float) -> int:
        return min(GPS_UNKNOWN_U16 - 1, max(0, round(m * 100)))

    def cmps_i16(v: float) -> int:
        return min(32767, max(-32767, round(v * 100)))

    return mav.hil_gps_encode(
        fix.time_usec, int(fix.fix_type), round(lat * 1e7), round(lon * 1e7),
        round(alt * 1e3), cm_u16(fix.pos_std_m[0]), cm_u16(fix.pos_std_m[2]),
        cm_u16(speed), cmps_i16(vn), cmps_i16(ve), cmps_i16(vd), cog, min(255, max(0, int(fix.satellites))), 0, 0)


def position_fix_from_hil_gps(msg, origin, vel_std_mps: float | None = None):
    """HIL_GPS -> PositionFix (GPS) in LOCAL_NED around ``origin``; pos_std_m = (eph, eph,
    epv) / 100, fix_type and satellites as sent. HIL_GPS carries no speed accuracy:
    ``vel_std_mps`` is the receiver's (None: PX4's assumption for HIL_GPS, 0.25 m/s). None for
    a message without a position fix (fix_type 0-1: the receiver says nothing to fuse);
    ValueError with unknown eph/epv or a position beyond MAX_POS_M."""
    from contract.sensors import HIL_GPS_SPEED_ACCURACY_MPS, PositionFix, PositionSource

    if msg.fix_type < mavlink.GPS_FIX_TYPE_2D_FIX:
        return None
    if msg.eph == GPS_UNKNOWN_U16 or msg.epv == GPS_UNKNOWN_U16:
        raise ValueError("HIL_GPS eph/epv unknown")
    pos = origin.ned_from_geodetic(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
    if max(abs(v) for v in pos) > MAX_POS_M:
        raise ValueError(f"HIL_GPS position beyond {MAX_POS_M:g} m of the origin")
    vel = (msg.vn * 0.01, msg.ve * 0.01, msg.vd * 0.01)
    std = (msg.eph * 0.01, msg.eph * 0.01, msg.epv * 0.01)
    sacc = HIL_GPS_SPEED_ACCURACY_MPS if vel_std_mps is None else vel_std_mps
    return PositionFix(int(msg.time_usec), pos, std, vel, (sacc,) * 3, source=PositionSource.GPS,
                       fix_type=int(msg.fix_type), satellites=int(msg.satellites_visible))


def encode_measurements(codec: Codec, meas, reset_counter: int, origin) -> bytes:
    """One step's Measurements -> one datagram: HIL_SENSOR (its time_usec = meas.time_usec,
    the lockstep trigger; the step's last IMU sample and its baro and mag samples if any), then one
    ODOMETRY (mocap) or HIL_GPS (GPS) per arriving fix, oldest first."""
    from contract.sensors import ImuSample, PositionSource

    mav = codec.mav
    imu = meas.imu[-1] if meas.imu else None
    if imu is None or imu.time_usec != meas.time_usec:
        raise ValueError("a sensor-mode step needs its own IMU sample (the lockstep trigger)")
    imu = ImuSample(meas.time_usec, imu.accel_frd_mps2, imu.gyro_frd_radps)
    fast = codec.fast_out()
    args = hil_sensor_args(imu, meas.baro[-1] if meas.baro else None, meas.mag[-1] if meas.mag else None)
    out = [fastcodec.pack_hil_sensor(mav, *args) if fast else codec.pack(mav.hil_sensor_encode(*args))]
    for fix in meas.position:
        if fix.source is PositionSource.GPS:  # rare (a few Hz): pymavlink
            out.append(codec.pack(encode_hil_gps_msg(mav, fix, origin)))
        else:
            args = mocap_odometry_args(fix, reset_counter)
            out.append(fastcodec.pack_odometry(mav, *args) if fast else codec.pack(mav.odometry_encode(*args)))
    return b"".join(out)


def measurements_from_msgs(msgs, origin, vel_std_mps: float | None = None):
    """The messages of one sensor-mode datagram -> Measurements (time_usec from its
    HIL_SENSOR); ValueError without exactly one HIL_SENSOR. Truth ODOMETRY (NaN covariance)
    and other types are ignored; a malformed fix raises."""
    from contract.sensors import Measurements

    imu = baro = mag = None
    fixes = []
    for msg in msgs:
        kind = msg.get_type()
        if kind == "HIL_SENSOR":
            if imu is not None:
                raise ValueError("two HIL_SENSOR in one datagram")
            imu, baro = imu_baro_from_hil_sensor(msg)
            mag = mag_from_hil_sensor(msg)
        elif kind == "ODOMETRY" and is_position_odometry(msg):
            fixes.append(position_fix_from_odometry(msg))
        elif kind == "HIL_GPS":
            fix = position_fix_from_hil_gps(msg, origin, vel_std_mps)
            if fix is not None:
                fixes.append(fix)
    if imu is None:
        raise ValueError("no HIL_SENSOR in the datagram")
    return Measurements(imu.time_usec, (imu,), () if baro is None else (baro,), tuple(fixes),
                        () if mag is None else (mag,))
