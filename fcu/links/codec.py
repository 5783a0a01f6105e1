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

from fcu.core.frames import Odometry  # noqa: E402

FLAG_LOCKSTEP = 1
_NAN21 = [float("nan")] * 21


class Codec:
    """One MAVLink 2 encoder/parser for one end of one link."""

    def __init__(self, system_id: int, component_id: int) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.rejected = 0  # datagrams or frames that did not decode

    def decode(self, data: bytes) -> list:
        """Every message in one datagram; anything undecodable is counted and dropped.
        A datagram holds whole frames, so a partial frame left at its end is discarded."""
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
        """Drops (and counts) what pymavlink's robust parser marked as bad data."""
        good = [m for m in msgs if m.get_type() != "BAD_DATA"]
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


def odometry_from_msg(msg) -> Odometry:
    """ODOMETRY message -> Odometry; raises ValueError for frames we do not speak or
    non-finite fields."""
    import math

    if msg.frame_id != mavlink.MAV_FRAME_LOCAL_NED or msg.child_frame_id != mavlink.MAV_FRAME_BODY_FRD:
        raise ValueError(f"ODOMETRY frames {msg.frame_id}/{msg.child_frame_id}, expected LOCAL_NED/BODY_FRD")
    vals = (msg.x, msg.y, msg.z, *msg.q, msg.vx, msg.vy, msg.vz, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    if not all(math.isfinite(v) for v in vals):
        raise ValueError("ODOMETRY has non-finite fields")
    return Odometry(
        time_usec=int(msg.time_usec),
        pos_ned_m=(msg.x, msg.y, msg.z),
        q_wxyz_ned_frd=tuple(msg.q),
        vel_frd_mps=(msg.vx, msg.vy, msg.vz),
        rate_frd_radps=(msg.rollspeed, msg.pitchspeed, msg.yawspeed),
    )
