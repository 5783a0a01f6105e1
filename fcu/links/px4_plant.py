"""Flying a plant written for PX4 SITL (DESIGN 4, "PX4-compatible plant mode"), sans I/O.

The fcu plays PX4's simulator_mavlink: it connects to the simulator (TCP; or, over UDP, it
waits for the simulator's first datagram and answers its source), sends one HEARTBEAT and
asks for HIL_STATE_QUATERNION at the control period (MAV_CMD_SET_MESSAGE_INTERVAL). The
clock advances on each HIL_SENSOR with id 0 (its ``time_usec``); every such step is
answered by HIL_ACTUATOR_CONTROLS with the same ``time_usec``, ``mode`` = custom | armed,
``flags`` = 1 (lockstep) and ``controls[i]`` the normalised command 0..1 of motor i in
PX4's quad-X order. The state is the latest HIL_STATE_QUATERNION (the full-state "external
positioning" measurement): attitude quaternion (FRD -> NED), body rates, lat/lon/alt mapped
to local NED around the first fix (flat earth), NED velocity in cm/s. A simulator should
send HIL_STATE_QUATERNION before the HIL_SENSOR of the same step, as our test plant does;
otherwise the fcu flies on the previous step's state.

Thrust model (the vehicle TOML): T = T_max ((1 - f) u + f u^2), PX4's THR_MDL_FAC = f.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from contract.codec import Codec, mavlink
from contract.frames import FlatEarth, Odometry, state_from_odometry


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


def odometry_from_hil_state(msg, origin: FlatEarth) -> Odometry:
    """HIL_STATE_QUATERNION -> Odometry (body velocity FRD from the NED one)."""
    from contract.frames import euler_from_quat, mat_t_vec, rotation_from_euler

    q = tuple(msg.attitude_quaternion)
    pos = origin.ned_from_geodetic(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
    vel_ned = (msg.vx * 1e-2, msg.vy * 1e-2, msg.vz * 1e-2)
    R = rotation_from_euler(euler_from_quat(q))
    return Odometry(int(msg.time_usec), pos, q, mat_t_vec(R, vel_ned),
                    (msg.rollspeed, msg.pitchspeed, msg.yawspeed))


class Px4PlantClient:
    """Feed it bytes from the simulator; it returns bytes to send back."""

    def __init__(self, autopilot, codec: Codec, motors: Px4Motors, *, log=None,
                 record: bool = False) -> None:
        self.autopilot = autopilot  # fcu.autopilot.Autopilot: the vehicle tick
        self.codec = codec
        self.motors = motors
        self.log = log or (lambda msg: None)
        self.record = record
        self.rows: list[tuple] = []
        self.origin: FlatEarth | None = None
        self.state = None
        self.t0_usec: int | None = None
        self.last_time_usec: int | None = None
        self.steps = 0
        self.duplicates = 0
        self.rejected = 0

    def hello(self) -> bytes:
        """What PX4 sends on connecting: a HEARTBEAT and a request for ground truth."""
        mav = self.codec.mav
        hb = mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC,
                                  mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 0, mavlink.MAV_STATE_ACTIVE)
        interval_us = float(self.autopilot.config.inner_period_us)
        req = mav.command_long_encode(0, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                      float(mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION),
                                      interval_us, 0, 0, 0, 0, 0)
        return hb.pack(mav) + req.pack(mav)

    def received(self, data: bytes, *, stream: bool) -> bytes:
        out = bytearray()
        msgs = self.codec.decode_stream(data) if stream else self.codec.decode(data)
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
        vals = (*msg.attitude_quaternion, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError("non-finite fields")
        if self.origin is None:
            self.origin = FlatEarth(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
            self.log(f"fcu: PX4 plant connected; origin lat {self.origin.lat0_deg:.7f}, "
                     f"lon {self.origin.lon0_deg:.7f}, alt {self.origin.alt0_m:.3f} m")
        self.state = state_from_odometry(odometry_from_hil_state(msg, self.origin))

    def _on_sensor(self, msg) -> bytes:
        t = int(msg.time_usec)
        if self.state is None:
            return b""  # no state yet: PX4 too waits for the simulator
        if self.t0_usec is None:
            self.t0_usec = t
        if self.last_time_usec is not None and t <= self.last_time_usec:
            self.duplicates += 1
            return b""
        cmd = self.autopilot.step(self.state, t - self.t0_usec)
        self.last_time_usec = t
        self.steps += 1
        if self.record:
            self.rows.append(self.autopilot.row())
        controls = [0.0] * 16
        for thrust, ch in zip(cmd.motor_thrust_n, self.motors.channels, strict=True):
            controls[ch] = self.motors.normalised(thrust)
        mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return self.codec.mav.hil_actuator_controls_encode(t, controls, mode, 1).pack(self.codec.mav)
