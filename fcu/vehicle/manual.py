"""Stick input (MANUAL_CONTROL) and the two modes flown from it, as PX4's position and
altitude modes fly sticks (flight_mode_manager ``Sticks``, ``FlightTaskManualPosition``,
``FlightTaskManualAltitude``), sans I/O, on sim time.

- Sticks as PX4's manual_control_setpoint: pitch and roll -1..1 (forward, right), throttle
  0..1 (0.5 centred, as QGroundControl's virtual joystick and MAVSDK's manual_control send it
  for PX4: z 0..1000), yaw -1..1 (right, clockwise seen from above).
- Each axis through ``expo_deadzone`` (MPC_HOLD_DZ, MPC_XY_MAN_EXPO, MPC_Z_MAN_EXPO,
  MPC_YAW_EXPO), as PX4's Sticks.
- POSCTL: pitch/roll -> horizontal velocity (MPC_VEL_MANUAL, the stick vector clipped to 1)
  in the heading frame, throttle -> climb rate (MPC_Z_VEL_MAX_UP), yaw -> yaw rate
  (MPC_MAN_Y_MAX). The velocity goes through the offboard VelocityFollower, its command
  slewed at MPC_ACC_HOR: centred sticks brake to rest and the follower then holds that point.
- ALTCTL: pitch/roll -> tilt (MPC_MAN_TILT_MAX) as PX4 does it, an acceleration g tan(tilt)
  fed forward, with the horizontal position and velocity reference following the vehicle's
  own so the position PD's horizontal terms vanish (no horizontal hold: it drifts as PX4's
  altitude mode does); throttle and yaw as POSCTL, so a centred throttle holds the altitude.
Positions zup (m), yaw zup (rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fcu.core.trajectory import FlatOutput
from fcu.vehicle.commander_config import CommanderConfig, StickInputMode
from fcu.vehicle.failsafe import LinkTimer
from fcu.vehicle.setpoints import VelocityFollower

Vec3 = tuple[float, float, float]
G_MPS2 = 9.80665
YAW_LEAD_S = 1.5  # 3 / omega of the follower: a yaw command this far ahead turns at the commanded rate


def deadzone(x: float, dz: float) -> float:
    """PX4's math::deadzone: 0 within +-dz, then linear to +-1."""
    if abs(x) <= dz:
        return 0.0
    return (x - math.copysign(dz, x)) / (1.0 - dz)


def expo(x: float, e: float) -> float:
    """PX4's math::expo: (1 - e) x + e x^3, x clipped to [-1, 1]."""
    x = min(max(x, -1.0), 1.0)
    return (1.0 - e) * x + e * x * x * x


def expo_deadzone(x: float, e: float, dz: float) -> float:
    """PX4's math::expo_deadzone."""
    return expo(deadzone(x, dz), e)


@dataclass(frozen=True, slots=True)
class Sticks:
    """One MANUAL_CONTROL, normalised as PX4's manual_control_setpoint.

    pitch, roll : -1..1, forward and right positive
    throttle : 0..1, 0.5 centred
    yaw : -1..1, right (clockwise seen from above) positive
    """

    pitch: float = 0.0
    roll: float = 0.0
    throttle: float = 0.5
    yaw: float = 0.0

    @classmethod
    def from_mavlink(cls, x: int, y: int, z: int, r: int) -> Sticks:
        """From MANUAL_CONTROL's x, y (-1000..1000), z (0..1000, 500 centred) and r; an
        axis marked invalid (INT16_MAX) or out of range is centred / clipped."""
        def axis(v: int, centre: float, lo: float) -> float:
            return centre if v == 0x7FFF else min(max(v / 1000.0, lo), 1.0)
        return cls(axis(x, 0.0, -1.0), axis(y, 0.0, -1.0), axis(z, 0.5, 0.0), axis(r, 0.0, -1.0))

    @property
    def centred(self) -> bool:
        return self == Sticks()


def _heading_to_zup(forward: float, right: float, yaw_zup_rad: float) -> tuple[float, float]:
    """A (forward, right) vector in the heading frame to zup (x North, y West)."""
    c, s = math.cos(yaw_zup_rad), math.sin(yaw_zup_rad)
    return forward * c + right * s, forward * s - right * c


def _vertical_and_yaw(st: Sticks, cfg: CommanderConfig, climb_mps: float) -> tuple[float, float]:
    """(climb rate zup m/s, yaw rate zup rad/s) of the throttle and yaw sticks."""
    down = expo_deadzone(-(st.throttle - 0.5) * 2.0, cfg.stick_expo_z, cfg.stick_deadzone)
    yaw_right = expo_deadzone(st.yaw, cfg.stick_expo_yaw, cfg.stick_deadzone)
    return -down * climb_mps, -yaw_right * cfg.manual_yaw_rate_max_radps


def position_command(st: Sticks, yaw_zup_rad: float, cfg: CommanderConfig,
                     climb_mps: float) -> tuple[Vec3, float]:
    """POSCTL: the velocity (zup, m/s) and yaw rate (zup, rad/s) the sticks ask for."""
    f = expo_deadzone(st.pitch, cfg.stick_expo_xy, cfg.stick_deadzone)
    r = expo_deadzone(st.roll, cfg.stick_expo_xy, cfg.stick_deadzone)
    n = math.hypot(f, r)
    if n > 1.0:
        f, r = f / n, r / n
    vx, vy = _heading_to_zup(f * cfg.manual_speed_mps, r * cfg.manual_speed_mps, yaw_zup_rad)
    vz, yaw_rate = _vertical_and_yaw(st, cfg, climb_mps)
    return (vx, vy, vz), yaw_rate


def altitude_command(st: Sticks, yaw_zup_rad: float, cfg: CommanderConfig,
                     climb_mps: float) -> tuple[tuple[float, float], float, float]:
    """ALTCTL: the horizontal acceleration (zup, m/s^2) of the commanded tilt, the climb
    rate (zup, m/s) and the yaw rate (zup, rad/s)."""
    f, r = deadzone(st.pitch, cfg.stick_deadzone), deadzone(st.roll, cfg.stick_deadzone)
    n = math.hypot(f, r)
    if n > 1.0:
        f, r = f / n, r / n
        n = 1.0
    k = G_MPS2 * math.tan(n * cfg.manual_tilt_max_rad) / n if n > 0 else 0.0
    ax, ay = _heading_to_zup(f * k, r * k, yaw_zup_rad)
    vz, yaw_rate = _vertical_and_yaw(st, cfg, climb_mps)
    return (ax, ay), vz, yaw_rate


class StickInput:
    """The last sticks, where from and when (both clocks, for COM_RC_LOSS_T), and which
    sources COM_RC_IN_MODE lets in. There is no RC: every source is a MAVLink joystick."""

    def __init__(self) -> None:
        self.heard = LinkTimer()
        self.sticks: Sticks | None = None
        self.source: tuple[int, int] | None = None  # the first joystick (keep_first)

    def accept(self, sticks: Sticks, source: tuple[int, int], rc_in_mode: StickInputMode, t_s: float,
               wall_s: float | None) -> str | None:
        """Take the sticks; why not (a text), or None when taken."""
        if rc_in_mode == StickInputMode.RC:
            return "stick input refused: COM_RC_IN_MODE is RC only (there is no RC: set 1, 2 or 3)"
        if rc_in_mode == StickInputMode.DISABLED:
            return "stick input refused: COM_RC_IN_MODE 4 disables it"
        if rc_in_mode == StickInputMode.KEEP_FIRST and self.source is not None and source != self.source:
            return f"stick input from {source[0]}/{source[1]} ignored: {self.source[0]}/{self.source[1]} came first"
        self.source = self.source or source
        self.sticks = sticks
        self.heard.heard(t_s, wall_s)
        return None

    def lost(self, t_s: float, wall_s: float | None, timeout_s: float) -> bool:
        return self.heard.silent(t_s, wall_s, timeout_s)


class AltitudeSetpoint:
    """ALTCTL's reference: horizontally the vehicle's own position and velocity (``track``)
    with the commanded acceleration, filtered through a critically damped pair at -omega
    (acceleration and jerk continuous, the snap steps with the command); vertically and in
    yaw a VelocityFollower. Advanced on sim time by sample(), in steps of at most 1 ms."""

    def __init__(self, now: FlatOutput, t0_s: float, omega: float = 2.0) -> None:
        self.w = omega
        self.t_s = t0_s
        self._vz = VelocityFollower(now, t0_s, omega)
        self._vz.command((0.0, 0.0, 0.0), None)
        self.p = now.pos_zup_m[:2]
        self.v = now.vel_zup_mps[:2]
        self.a = list(now.acc_zup_mps2[:2])
        self.j = list(now.jerk_zup_mps3[:2])
        self.a_cmd = [0.0, 0.0]

    def track(self, pos_zup_m: Vec3, vel_zup_mps: Vec3) -> None:
        """The vehicle's position (zup, m) and velocity (zup, m/s) now."""
        self.p, self.v = pos_zup_m[:2], vel_zup_mps[:2]

    def command(self, acc_xy_zup_mps2: tuple[float, float], vz_zup_mps: float, yaw: float) -> None:
        self.a_cmd = list(acc_xy_zup_mps2)
        self._vz.command((0.0, 0.0, vz_zup_mps), yaw)

    def _snap(self, i: int) -> float:
        w = self.w
        return w * w * (self.a_cmd[i] - self.a[i]) - 2.0 * w * self.j[i]

    def sample(self, t_s: float) -> FlatOutput:
        for _ in range(100_000):
            if self.t_s >= t_s - 1e-12:
                break
            h = min(1e-3, t_s - self.t_s)
            for i in range(2):
                self.j[i] += self._snap(i) * h
                self.a[i] += self.j[i] * h
            self.t_s += h
        z = self._vz.sample(t_s)
        s = (self._snap(0), self._snap(1))
        return FlatOutput((self.p[0], self.p[1], z.pos_zup_m[2]), (self.v[0], self.v[1], z.vel_zup_mps[2]),
                          (self.a[0], self.a[1], z.acc_zup_mps2[2]), (self.j[0], self.j[1], z.jerk_zup_mps3[2]),
                          (s[0], s[1], z.snap_zup_mps4[2]), yaw_zup_rad=z.yaw_zup_rad,
                          yaw_rate_zup_radps=z.yaw_rate_zup_radps, yaw_acc_zup_radps2=z.yaw_acc_zup_radps2)

    def done(self, t_s: float) -> bool:
        return False

    def shift(self, delta_zup_m: Vec3) -> None:
        """The estimate was reset: horizontally it tracks the vehicle (``track``) already;
        the height's follower moves with the step."""
        self._vz.shift(delta_zup_m)

    def retimed(self, t_s: float) -> AltitudeSetpoint:
        """Advanced from t_s on (not sampled while a take-off was held on the ground)."""
        self.t_s = t_s
        self._vz.retimed(t_s)
        return self

    @property
    def yaw_zup_rad(self) -> float:
        return self._vz.y[0]

    @property
    def p1(self) -> Vec3:
        return (self.p[0], self.p[1], self._vz.p[2])


class PositionSetpoint(VelocityFollower):
    """POSCTL's reference: the VelocityFollower, its velocity command slewed at accel_mps2
    (a full stick asks for MPC_VEL_MANUAL at once; the follower alone would peak at 0.54
    omega times the step)."""

    def steer(self, vel_zup_mps: Vec3, yaw_rate_zup_radps: float, t_s: float, accel_mps2: float,
              last_t_s: float) -> None:
        dv = [c - o for c, o in zip(vel_zup_mps, self.v_cmd, strict=True)]
        n = math.sqrt(sum(x * x for x in dv))
        step = accel_mps2 * max(t_s - last_t_s, 0.0)
        k = 1.0 if n <= step else step / n
        self.v_cmd = [o + x * k for o, x in zip(self.v_cmd, dv, strict=True)]
        self._advance(t_s)
        self.yaw_cmd = self.y[0] + yaw_rate_zup_radps * YAW_LEAD_S
