"""The MAVLink 2 wire codec of the lockstep link: pymavlink's generated codec, no connection
layer, pure encode/decode functions. Shared by the fcu and the sim.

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
    """One MAVLink 2 encoder/parser for one end of one link."""

    def __init__(self, system_id: int, component_id: int) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.rejected = 0  # datagrams or frames that did not decode

    def decode(self, data: bytes) -> list:
        """Every message in one datagram; anything undecodable is counted and dropped.
        A datagram holds whole frames, so a partial frame left at its end is discarded."""
        if not data:
            self.rejected += 1  # an empty datagram is nobody's message either
            return []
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

    def encode_odometry(self, odo: Odometry, reset_counter: int) -> bytes:
        x, y, z = odo.pos_ned_m
        vx, vy, vz = odo.vel_frd_mps
        p, q, r = odo.rate_frd_radps
        msg = self.mav.odometry_encode(
            odo.time_usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
            x, y, z, list(odo.q_wxyz_ned_frd), vx, vy, vz, p, q, r, _NAN21, _NAN21,
            reset_counter & 0xFF, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100,
        )
        return msg.pack(self.mav)

    def encode_actuators(self, time_usec: int, motor_thrust_n, gripper: float = 0.0,
                         flags: int = FLAG_LOCKSTEP) -> bytes:
        controls = [0.0] * 16
        controls[0:4] = motor_thrust_n
        controls[4] = gripper
        return self.mav.hil_actuator_controls_encode(time_usec, controls, 0, flags).pack(self.mav)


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
    vals = (msg.x, msg.y, msg.z, *msg.q, msg.vx, msg.vy, msg.vz, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    if not all(math.isfinite(v) for v in vals):
        raise ValueError("ODOMETRY has non-finite fields")
    if max(abs(msg.x), abs(msg.y), abs(msg.z)) > MAX_POS_M:
        raise ValueError(f"ODOMETRY position beyond {MAX_POS_M:g} m")
    if max(abs(msg.vx), abs(msg.vy), abs(msg.vz)) > MAX_VEL_MPS:
        raise ValueError(f"ODOMETRY velocity beyond {MAX_VEL_MPS:g} m/s")
    if max(abs(msg.rollspeed), abs(msg.pitchspeed), abs(msg.yawspeed)) > MAX_RATE_RADPS:
        raise ValueError(f"ODOMETRY body rate beyond {MAX_RATE_RADPS:g} rad/s")
    norm = math.sqrt(sum(c * c for c in msg.q))
    if abs(norm - 1.0) > QUAT_NORM_TOL:
        raise ValueError(f"ODOMETRY quaternion of norm {norm:g}, not a rotation")
    return Odometry(
        time_usec=int(msg.time_usec),
        pos_ned_m=(msg.x, msg.y, msg.z),
        q_wxyz_ned_frd=tuple(msg.q),
        vel_frd_mps=(msg.vx, msg.vy, msg.vz),
        rate_frd_radps=(msg.rollspeed, msg.pitchspeed, msg.yawspeed),
    )
