"""Flying a plant written for PX4 SITL (DESIGN 4, "PX4-compatible plant mode"), sans I/O.

The fcu plays PX4's simulator_mavlink (src/modules/simulation/simulator_mavlink): over TCP
it connects to the simulator (the simulator listens, on 4560 by default, as Gazebo, jMAVSim
and RotorPy's ``tcpin:localhost:4560`` do); over UDP it either binds and answers the
source of the simulator's first datagram (PX4's way), or sends to a simulator that binds
and waits for a heartbeat (RotorPy's ``udpin:``, ``--sim udpout:HOST:PORT``). It sends the
HEARTBEAT PX4 sends (MAV_AUTOPILOT_PX4, base_mode armed) on connecting and then once a
second, and asks for HIL_STATE_QUATERNION at the control period.

Each HIL_SENSOR with id 0 is one lockstep step at its ``time_usec``, answered by
HIL_ACTUATOR_CONTROLS with the same ``time_usec``, ``mode`` = custom | armed, ``flags`` = 1
(lockstep) and ``controls[i]`` the normalised command 0..1 of motor i (``channels``). A
repeated ``time_usec`` is answered from the cache without stepping again.

The state, as PX4 takes it: the body rates are HIL_SENSOR's gyro (FRD, rad/s; only when
``fields_updated`` flags it, else the last one). The attitude, position and velocity come
from HIL_STATE_QUATERNION, which PX4 keeps as ground truth (we have no estimator yet, so
it is our "external positioning"), read by its documented frames: the quaternion is the
attitude FRD -> NED (w, x, y, z), lat/lon/alt are mapped to local NED around the first fix
(flat earth), vx/vy/vz are NED in cm/s. Its rollspeed/pitchspeed/yawspeed are not used:
RotorPy fills them in its FLU body frame, PX4 documents FRD; the gyro says which. A
simulator should send HIL_STATE_QUATERNION before the HIL_SENSOR of the same step, as
RotorPy and our test plant do; otherwise the fcu flies on the previous step's pose.

Restarts: a step whose ``time_usec`` goes back, or a new connection (``reconnected()``,
called by the shell for a new TCP connection or a new UDP peer) once it sends its first
MAVLink message, starts over: the vehicle
tick is reset, the origin is taken again from the next fix and the clock restarts from the
simulator's time, so a restarted simulator is flown from its first state.

Thrust model (the vehicle TOML): T = T_max ((1 - f) u + f u^2), PX4's THR_MDL_FAC = f.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from contract.codec import Codec, mavlink
from contract.csvlog import RowLog
from contract.frames import (
    FlatEarth,
    Odometry,
    euler_from_quat,
    mat_t_vec,
    rotation_from_euler,
    state_from_odometry,
)

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Px4Motors:
    thrust_max_n: float
    thrust_model_factor: float = 0.0  # PX4's THR_MDL_FAC: 0 linear, 1 quadratic
    channels: tuple[int, int, int, int] = (0, 1, 2, 3)  # controls[] index of motors 1..4

    def __post_init__(self) -> None:
        if not self.thrust_max_n > 0:
            raise ValueError("px4.thrust_max_n must be > 0")
        if not 0.0 <= self.thrust_model_factor <= 1.0:
            raise ValueError("px4.thrust_model_factor must be in [0, 1]")
        if sorted(self.channels) != sorted(set(self.channels)) or not all(0 <= c < 16 for c in self.channels):
            raise ValueError("px4.channels must be 4 distinct indices in 0..15")

    def normalised(self, thrust_n: float) -> float:
        """Invert T = T_max ((1 - f) u + f u^2) for u in [0, 1]."""
        r = min(max(thrust_n / self.thrust_max_n, 0.0), 1.0)
        f = self.thrust_model_factor
        if f < 1e-9:
            return r
        b = 1.0 - f
        return (-b + math.sqrt(b * b + 4.0 * f * r)) / (2.0 * f)

    def thrust(self, u: float) -> float:
        u = min(max(u, 0.0), 1.0)
        f = self.thrust_model_factor
        return self.thrust_max_n * ((1.0 - f) * u + f * u * u)


GYRO_FIELDS = 0b111000  # HIL_SENSOR fields_updated: xgyro | ygyro | zgyro
RESTART_BACK_US = 500_000  # a HIL_SENSOR this much older than the last one (or from before the
# flight's first) is a restarted simulator; less is a late datagram


def odometry_from_hil_state(msg, origin: FlatEarth, rate_frd_radps: Vec3) -> Odometry:
    """HIL_STATE_QUATERNION (pose and NED velocity) + the gyro -> Odometry.

    rate_frd_radps: body rates from HIL_SENSOR, FRD, rad/s, shape (3,)."""
    q = tuple(float(v) for v in msg.attitude_quaternion)
    pos = origin.ned_from_geodetic(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
    vel_ned = (msg.vx * 1e-2, msg.vy * 1e-2, msg.vz * 1e-2)
    R_ned_frd = rotation_from_euler(euler_from_quat(q))
    return Odometry(int(msg.time_usec), pos, q, mat_t_vec(R_ned_frd, vel_ned), rate_frd_radps)


class Px4PlantClient:
    """Feed it bytes from the simulator; it returns bytes to send back."""

    def __init__(self, autopilot, codec: Codec, motors: Px4Motors, *, log=None,
                 record: bool | RowLog = False) -> None:
        self.autopilot = autopilot  # fcu.autopilot.Autopilot: the vehicle tick
        self.codec = codec
        self.motors = motors
        self.log = log or (lambda msg: None)
        self.record = record is True or isinstance(record, RowLog)  # a RowLog streams the rows
        self.rows: list[tuple] | RowLog = record if isinstance(record, RowLog) else []
        self.steps = 0
        self.stale = 0  # HIL_SENSORs older than the last one by less than RESTART_BACK_US: dropped
        self.duplicates = 0
        self.rejected = 0
        self.restarts = 0
        self._flown = False  # stepped since the last start: a reset is needed to start over
        self._new_connection = False  # reconnected, nothing received on it yet
        self._start()

    def _start(self) -> None:
        self.origin: FlatEarth | None = None
        self.pose = None  # the latest HIL_STATE_QUATERNION
        self.gyro_frd_radps: Vec3 | None = None
        self.t0_usec: int | None = None
        self.last_time_usec: int | None = None
        self._last_reply = b""

    def reconnected(self) -> None:
        """A new connection (TCP) or a new peer (UDP): the first MAVLink message it sends
        starts a new flight. A connection that says nothing (a simulator's listening socket
        still open while it exits takes the shell's reconnect, then closes) resets nothing."""
        self.codec.mav.buf, self.codec.mav.buf_index = bytearray(), 0  # no frame spans two connections
        self._new_connection = True

    def _restart(self, why: str) -> None:
        if self._flown:
            self.restarts += 1
            self.autopilot.reset()
            self.log(f"fcu: simulator restarted ({why}); flying it from its first state")
            if isinstance(self.rows, RowLog):
                self.rows.new_segment()  # the flight before the restart stays on disk
        self._flown = False
        self._start()

    def heartbeat(self) -> bytes:
        """PX4's simulator heartbeat (SimulatorMavlink::send_heartbeat): autopilot PX4,
        base_mode armed (this fcu flies from the first step), the rest zero."""
        mav = self.codec.mav
        return mav.heartbeat_encode(mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_PX4,
                                    mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 0, 0).pack(mav)

    def hello(self) -> bytes:
        """What PX4 sends on connecting: a HEARTBEAT and a request for ground truth."""
        mav = self.codec.mav
        interval_us = float(self.autopilot.config.inner_period_us)
        req = mav.command_long_encode(0, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                      float(mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION),
                                      interval_us, 0, 0, 0, 0, 0)
        return self.heartbeat() + req.pack(mav)

    def received(self, data: bytes, *, stream: bool) -> bytes:
        out = bytearray()
        msgs = self.codec.decode_stream(data) if stream else self.codec.decode(data)
        if msgs and self._new_connection:
            self._new_connection = False
            if self._flown or self.pose is not None:
                self._restart("a new connection")
        for msg in msgs:
            kind = msg.get_type()
            try:
                if kind == "HIL_STATE_QUATERNION":
                    self._on_state(msg)
                elif kind == "HIL_SENSOR" and getattr(msg, "id", 0) == 0:
                    out += self._on_sensor(msg)
            except ValueError as exc:
                self.rejected += 1
                self.log(f"fcu: rejected {kind}: {exc}")
        return bytes(out)

    def _on_state(self, msg) -> None:
        vals = (*msg.attitude_quaternion, msg.vx, msg.vy, msg.vz)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError("non-finite fields")
        if sum(v * v for v in msg.attitude_quaternion) < 0.25:
            raise ValueError("attitude quaternion is not a rotation")
        self.pose = msg

    def _on_sensor(self, msg) -> bytes:
        t = int(msg.time_usec)
        if self.last_time_usec is not None and t < self.last_time_usec:
            # A restart is a time that goes back a long way (a new run starts at its own
            # beginning); a datagram a few steps late (UDP reordering) is stale: dropped
            # and counted, the flight goes on
            if self.last_time_usec - t < RESTART_BACK_US and (self.t0_usec is None or t > self.t0_usec):
                self.stale += 1
                return b""
            self._restart(f"time went back from {self.last_time_usec} to {t} us")
        if int(msg.fields_updated) & GYRO_FIELDS == GYRO_FIELDS:
            gyro = (float(msg.xgyro), float(msg.ygyro), float(msg.zgyro))
            if not all(math.isfinite(v) for v in gyro):
                raise ValueError("non-finite gyro")
            self.gyro_frd_radps = gyro
        if self.pose is None or self.gyro_frd_radps is None:
            return b""  # no state yet: PX4 too waits for the simulator
        if t == self.last_time_usec:
            self.duplicates += 1
            return self._last_reply
        if self.origin is None:
            p = self.pose
            self.origin = FlatEarth(p.lat * 1e-7, p.lon * 1e-7, p.alt * 1e-3)
            self.t0_usec = t
            self.log(f"fcu: PX4 plant connected; origin lat {self.origin.lat0_deg:.7f}, "
                     f"lon {self.origin.lon0_deg:.7f}, alt {self.origin.alt0_m:.3f} m")
        state = state_from_odometry(odometry_from_hil_state(self.pose, self.origin, self.gyro_frd_radps))
        cmd = self.autopilot.step(state, t - self.t0_usec)
        self._flown = True
        self.last_time_usec = t
        self.steps += 1
        if self.record:
            self.rows.append(self.autopilot.row())
        controls = [0.0] * 16
        for thrust, ch in zip(cmd.motor_thrust_n, self.motors.channels, strict=True):
            controls[ch] = self.motors.normalised(thrust)
        mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        self._last_reply = self.codec.mav.hil_actuator_controls_encode(t, controls, mode, 1).pack(self.codec.mav)
        return self._last_reply
