"""The vehicle's state machine and setpoint generator (sans I/O, on sim time).

Modes: DISARMED -> (arm) IDLE on the ground -> TAKEOFF -> HOLD, MISSION, OFFBOARD, RTL, LAND
-> LANDED -> auto-disarm. Between points the setpoint follows minimum-jerk segments (start
and end at rest, no acceleration step into the laws) with a speed limit; a point is reached
when its segment is done and the vehicle is inside the acceptance radius. The Commander is
the Reference FlightCore flies (``sample(t_s)``), and tells the shell what to send the motors
(``motor_override``), whether adaptation is frozen (disarmed or on the ground) and the
gripper channel. Positions are in the zup frame relative to the origin of the sim.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from fcu.core.trajectory import FlatOutput

Vec3 = tuple[float, float, float]

DISARMED, IDLE, TAKEOFF, HOLD, MISSION, OFFBOARD, RTL, LAND, LANDED = (
    "DISARMED", "IDLE", "TAKEOFF", "HOLD", "MISSION", "OFFBOARD", "RTL", "LAND", "LANDED")
# PX4 (main, sub) custom modes for the heartbeat (px4_custom_mode.h)
PX4_MODE = {
    DISARMED: (4, 3), IDLE: (4, 3), LANDED: (4, 3), HOLD: (4, 3), TAKEOFF: (4, 2), MISSION: (4, 4),
    RTL: (4, 5), LAND: (4, 6), OFFBOARD: (6, 0),
}

# Mission item commands we fly (MAV_CMD values)
NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 19, 20, 21, 22
DO_CHANGE_SPEED, DO_GRIPPER = 178, 211
MISSION_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF,
                    DO_CHANGE_SPEED, DO_GRIPPER)


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item with its position already in local zup (m); ``raw`` keeps the wire
    fields for download."""

    seq: int
    command: int
    pos_zup_m: Vec3 | None
    params: tuple[float, float, float, float]
    raw: tuple = ()


@dataclass
class Segment:
    """A quintic from (p0, v0, a0) to (p1, at rest) over duration_s from t0_s: starting from the
    setpoint's own velocity and acceleration, a new segment never steps the reference (at
    rest it is the minimum-jerk profile). Yaw follows a minimum-jerk profile."""

    p0: Vec3
    p1: Vec3
    yaw0: float
    yaw1: float
    t0_s: float
    duration_s: float
    v0: Vec3 = (0.0, 0.0, 0.0)
    a0: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        T = self.duration_s
        self._c = []
        for p0, p1, v0, a0 in zip(self.p0, self.p1, self.v0, self.a0, strict=True):
            d = p1 - p0
            c3 = (20 * d - 12 * v0 * T - 3 * a0 * T * T) / (2 * T**3)
            c4 = (-30 * d + 16 * v0 * T + 3 * a0 * T * T) / (2 * T**4)
            c5 = (12 * d - 6 * v0 * T - a0 * T * T) / (2 * T**5)
            self._c.append((p0, v0, 0.5 * a0, c3, c4, c5))

    def sample(self, t_s: float) -> FlatOutput:
        T = self.duration_s
        t = min(max(t_s - self.t0_s, 0.0), T)
        inside = 0.0 < (t_s - self.t0_s) < T
        pos, vel, acc, jerk, snap = [], [], [], [], []
        for c0, c1, c2, c3, c4, c5 in self._c:
            pos.append(c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * c5)))))
            if inside:
                vel.append(c1 + t * (2 * c2 + t * (3 * c3 + t * (4 * c4 + t * 5 * c5))))
                acc.append(2 * c2 + t * (6 * c3 + t * (12 * c4 + t * 20 * c5)))
                jerk.append(6 * c3 + t * (24 * c4 + t * 60 * c5))
                snap.append(24 * c4 + t * 120 * c5)
            else:
                vel.append(0.0)
                acc.append(0.0)
                jerk.append(0.0)
                snap.append(0.0)
        tau = t / T
        s = tau**3 * (10 - 15 * tau + 6 * tau * tau)
        ds = 30 * tau * tau * (1 - tau) ** 2 / T if inside else 0.0
        dds = 60 * tau * (1 - 3 * tau + 2 * tau * tau) / T**2 if inside else 0.0
        dy = self.yaw1 - self.yaw0
        return FlatOutput(tuple(pos), tuple(vel), tuple(acc), tuple(jerk), tuple(snap),
                          yaw_zup_rad=self.yaw0 + dy * s, yaw_rate_zup_radps=dy * ds,
                          yaw_acc_zup_radps2=dy * dds)

    def done(self, t_s: float) -> bool:
        return t_s >= self.t0_s + self.duration_s


@dataclass
class CommanderConfig:
    takeoff_alt_m: float = 2.5
    speed_mps: float = 2.0
    accel_mps2: float = 2.0  # peak acceleration of a segment (about 12 degrees of tilt)
    jerk_mps3: float = 8.0  # peak jerk of a segment
    climb_mps: float = 1.0
    land_mps: float = 0.6
    acceptance_m: float = 0.3
    rtl_alt_m: float = 3.0
    idle_thrust_n: float = 0.5  # per motor, armed on the ground
    disarm_after_land_s: float = 1.0
    disarm_idle_s: float = 10.0
    offboard_timeout_s: float = 0.5


@dataclass
class Commander:
    cfg: CommanderConfig = field(default_factory=CommanderConfig)
    ground_z_m: float = 0.0
    log: object = None

    def __post_init__(self) -> None:
        self.log = self.log or (lambda msg: None)
        self.mode = DISARMED
        self.armed = False
        self.home_zup_m: Vec3 = (0.0, 0.0, self.ground_z_m)
        self.mission: list[MissionItem] = []
        self.current = 0
        self.speed_mps = self.cfg.speed_mps
        self.gripper = 0.0  # +1 grab, -1 release, 0 nothing
        self.events: list[tuple[str, object]] = []  # ("reached", seq), ("text", str), ("current", seq)
        self.t_s = 0.0
        self.state = None
        self.segment: Segment | None = None
        self._hold_until_s: float | None = None
        self._landed_since_s: float | None = None
        self._mode_since_s = 0.0
        self._offboard_last_s = -math.inf
        self._offboard_target: tuple[Vec3, float | None] | None = None

    # -- the Reference FlightCore flies ----------------------------------------------
    def sample(self, t_s: float) -> FlatOutput:
        if self.segment is None:
            p = self.state.pos_zup_m if self.state is not None else self.home_zup_m
            return FlatOutput((p[0], p[1], p[2]), yaw_zup_rad=self._yaw())
        return self.segment.sample(t_s)

    def _yaw(self) -> float:
        return self.state.euler_zup_rad[2] if self.state is not None else 0.0

    # -- outputs to the shell --------------------------------------------------------
    @property
    def landed(self) -> bool:
        return self._landed_since_s is not None

    @property
    def adaptation_frozen(self) -> bool:
        return not self.armed or self.landed

    def motor_override(self) -> tuple[float, float, float, float] | None:
        if not self.armed:
            return (0.0, 0.0, 0.0, 0.0)
        if self.mode in (IDLE, LANDED):
            return (self.cfg.idle_thrust_n,) * 4
        return None

    # -- helpers -----------------------------------------------------------------------
    def _text(self, text: str) -> None:
        self.log(f"fcu: {text}")
        self.events.append(("text", text))

    def _set_mode(self, mode: str) -> None:
        if mode != self.mode:
            self._text(f"mode {self.mode} -> {mode}")
            self.mode = mode
            self._mode_since_s = self.t_s

    def _setpoint_now(self) -> tuple[Vec3, float]:
        f = self._setpoint_state()
        return f.pos_zup_m, f.yaw_zup_rad

    def _setpoint_state(self) -> FlatOutput:
        if self.segment is not None:
            return self.segment.sample(self.t_s)
        p = self.state.pos_zup_m if self.state is not None else self.home_zup_m
        return FlatOutput((p[0], p[1], p[2]), yaw_zup_rad=self._yaw())

    def _go(self, target: Vec3, yaw: float | None = None, speed: float | None = None) -> None:
        """A minimum-jerk segment from the current setpoint to target, as short as its peak
        speed (1.875 D / T), acceleration (5.77 D / T^2) and jerk (60 D / T^3) allow."""
        now = self._setpoint_state()
        p0, y0 = now.pos_zup_m, now.yaw_zup_rad
        v = speed or self.speed_mps
        dist = math.dist(p0, target)
        dz = abs(target[2] - p0[2])
        T = max(1.0, 1.875 * dist / v, 1.875 * dz / self.cfg.climb_mps,
                math.sqrt(5.7735 * dist / self.cfg.accel_mps2), (60.0 * dist / self.cfg.jerk_mps3) ** (1 / 3))
        y1 = y0 if yaw is None or not math.isfinite(yaw) else y0 + math.remainder(yaw - y0, 2 * math.pi)
        # from the setpoint's own velocity and acceleration: re-planning mid-segment (a new
        # command, an offboard target) never steps the reference
        self.segment = Segment(p0, tuple(target), y0, y1, self.t_s, T, now.vel_zup_mps, now.acc_zup_mps2)

    def _hold_here(self) -> None:
        """Come to rest where the setpoint is (smoothly, if it is moving)."""
        now = self._setpoint_state()
        p, y = now.pos_zup_m, now.yaw_zup_rad
        speed = math.sqrt(sum(v * v for v in now.vel_zup_mps))
        if speed < 1e-6:
            self.segment = Segment(p, p, y, y, self.t_s, 1e-3)
            return
        # stop over the distance a minimum-jerk stop needs at this speed
        T = max(1.0, 2.0 * speed / self.cfg.accel_mps2)
        stop = tuple(pi + vi * T * 0.5 for pi, vi in zip(p, now.vel_zup_mps, strict=True))
        self.segment = Segment(p, stop, y, y, self.t_s, T, now.vel_zup_mps, now.acc_zup_mps2)

    # -- commands (return a MAV_RESULT name: "ACCEPTED", "DENIED", "TEMPORARILY_REJECTED") -
    def arm(self, arm: bool, force: bool = False) -> str:
        if arm:
            if self.armed:
                return "ACCEPTED"
            if not self.landed and not force:
                return "TEMPORARILY_REJECTED"
            self.armed = True
            if self.state is not None:
                self.home_zup_m = self.state.pos_zup_m
            self._hold_here()
            self._set_mode(IDLE)
            return "ACCEPTED"
        if not self.armed:
            return "ACCEPTED"
        if not self.landed and not force:
            self._text("disarm refused: in the air")
            return "DENIED"
        self.armed = False
        self._set_mode(DISARMED)
        return "ACCEPTED"

    def takeoff(self, alt_rel_m: float | None = None) -> str:
        if not self.armed:
            return "DENIED"
        if self.mode not in (IDLE, LANDED, HOLD):
            return "TEMPORARILY_REJECTED"
        alt = alt_rel_m if alt_rel_m is not None and math.isfinite(alt_rel_m) else self.cfg.takeoff_alt_m
        if not 0.5 <= alt <= 120.0:
            self._text(f"takeoff altitude {alt:g} m out of [0.5, 120]")
            return "DENIED"
        p, _ = self._setpoint_now()
        self._go((p[0], p[1], self.ground_z_m + alt), speed=self.cfg.climb_mps)
        self._set_mode(TAKEOFF)
        return "ACCEPTED"

    def land(self) -> str:
        if not self.armed or self.landed:
            return "DENIED"
        p, _ = self._setpoint_now()
        self._go((p[0], p[1], self.ground_z_m - 0.3), speed=self.cfg.land_mps)
        self._set_mode(LAND)
        return "ACCEPTED"

    def rtl(self) -> str:
        if not self.armed or self.landed:
            return "DENIED"
        h = self.home_zup_m
        p, _ = self._setpoint_now()
        self._go((h[0], h[1], max(p[2], self.ground_z_m + self.cfg.rtl_alt_m)))
        self._set_mode(RTL)
        return "ACCEPTED"

    def _refuse(self, what: str) -> str:
        why = "disarmed" if not self.armed else "on the ground" if self.landed else self.mode
        self._text(f"{what} refused: {why}")
        return "DENIED"

    def hold(self) -> str:
        if not self.armed or self.landed:
            return self._refuse("hold")
        self._hold_here()
        self._set_mode(HOLD)
        return "ACCEPTED"

    def goto(self, target: Vec3, yaw: float | None = None, speed: float | None = None) -> str:
        if not self.armed or self.landed:
            return "DENIED"
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            speed = None
        self._go(target, yaw, speed)
        self._set_mode(HOLD)
        return "ACCEPTED"

    def start_mission(self, first: int | None = None) -> str:
        if not self.armed or not self.mission:
            return "DENIED"
        if first is not None:
            if not 0 <= first < len(self.mission):
                return "DENIED"
            self.current = first
        if self.current >= len(self.mission):
            self.current = 0
        self._set_mode(MISSION)
        self._start_item()
        return "ACCEPTED"

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < max(len(self.mission), 1):
            return False
        self.current = seq
        self.events.append(("current", seq))
        if self.mode == MISSION:
            self._start_item()
        return True

    def set_gripper(self, grab: bool) -> str:
        self.gripper = 1.0 if grab else -1.0
        self._text(f"gripper: {'grab' if grab else 'release'}")
        return "ACCEPTED"

    def offboard_setpoint(self, pos_zup_m: Vec3, yaw: float | None) -> None:
        self._offboard_last_s = self.t_s
        self._offboard_target = (tuple(pos_zup_m), yaw)
        if self.mode == OFFBOARD:
            self._follow_offboard()

    def _follow_offboard(self) -> None:
        """A new segment only when the target moves (re-planning each setpoint of a stream
        would restart from rest every time and never arrive)."""
        target, yaw = self._offboard_target
        if self.segment is None or math.dist(self.segment.p1, target) > 0.02:
            self._go(target, yaw)

    def start_offboard(self) -> str:
        if not self.armed or self.landed:
            return "DENIED"
        if self.t_s - self._offboard_last_s > self.cfg.offboard_timeout_s:
            self._text("offboard refused: no recent setpoints")
            return "TEMPORARILY_REJECTED"
        self._set_mode(OFFBOARD)
        self._hold_here()
        self._follow_offboard()
        return "ACCEPTED"

    # -- the mission -------------------------------------------------------------------
    def _start_item(self) -> None:
        while self.current < len(self.mission):
            it = self.mission[self.current]
            self.events.append(("current", self.current))
            self._hold_until_s = None
            if it.command == DO_CHANGE_SPEED:
                if math.isfinite(it.params[1]) and it.params[1] > 0:
                    self.speed_mps = min(it.params[1], 15.0)
                    self._text(f"speed {self.speed_mps:g} m/s")
                self._advance(reached=False)
                continue
            if it.command == DO_GRIPPER:
                self.set_gripper(grab=it.params[1] >= 0.5)
                self._advance(reached=False)
                continue
            if it.command == NAV_TAKEOFF:
                if self.landed or self.mode == IDLE:
                    p, _ = self._setpoint_now()
                    self._go((p[0], p[1], it.pos_zup_m[2]), speed=self.cfg.climb_mps)
                else:
                    self._go(it.pos_zup_m)
            elif it.command in (NAV_WAYPOINT, NAV_LOITER_TIME):
                self._go(it.pos_zup_m, it.params[3])
            elif it.command == NAV_RETURN_TO_LAUNCH:
                self.rtl()
                return
            elif it.command == NAV_LAND:
                if it.pos_zup_m is not None:
                    target = (it.pos_zup_m[0], it.pos_zup_m[1], self.ground_z_m - 0.3)
                else:
                    p, _ = self._setpoint_now()
                    target = (p[0], p[1], self.ground_z_m - 0.3)
                self._go(target, speed=None)
                self._set_mode(LAND)
            return
        self._text("mission complete")
        self._set_mode(HOLD)

    def _advance(self, reached: bool = True) -> None:
        if reached:
            self.events.append(("reached", self.current))
        self.current += 1

    # -- the tick ------------------------------------------------------------------------
    def update(self, state, t_s: float) -> None:
        """Before each control step: landed detection, arrivals, timeouts."""
        self.t_s = t_s
        self.state = state
        on_ground = state.pos_zup_m[2] < self.ground_z_m + 0.08 and abs(state.vel_zup_mps[2]) < 0.2
        rising = self.segment is not None and self.segment.p1[2] > state.pos_zup_m[2] + 0.1
        if on_ground and not (rising and self.mode in (TAKEOFF, MISSION)):
            self._landed_since_s = self._landed_since_s if self._landed_since_s is not None else t_s
        else:
            self._landed_since_s = None
        seg_done = self.segment is None or self.segment.done(t_s)
        near = self.segment is not None and math.dist(state.pos_zup_m, self.segment.p1) < self.cfg.acceptance_m
        if self.mode == TAKEOFF and seg_done and near:
            self._hold_here()
            self._set_mode(HOLD)
        elif self.mode == RTL and seg_done and near:
            self.land()
        elif self.mode == LAND and self.landed and t_s - self._landed_since_s > 0.3:
            self._set_mode(LANDED)
            if self.mission and self.current < len(self.mission) and self.mission[self.current].command == NAV_LAND:
                self._advance()
        elif self.mode == LANDED and t_s - self._mode_since_s > self.cfg.disarm_after_land_s:
            self._text("landed: auto-disarm")
            self.armed = False
            self._set_mode(DISARMED)
        elif self.mode == IDLE and t_s - self._mode_since_s > self.cfg.disarm_idle_s:
            self._text("no takeoff: auto-disarm")
            self.armed = False
            self._set_mode(DISARMED)
        elif self.mode == OFFBOARD and t_s - self._offboard_last_s > self.cfg.offboard_timeout_s:
            self._text("offboard setpoints lost: hold")
            self.hold()
        elif self.mode == MISSION and self.current < len(self.mission):
            it = self.mission[self.current]
            if seg_done and near:
                if it.command == NAV_LOITER_TIME or (it.command == NAV_WAYPOINT and it.params[0] > 0):
                    if self._hold_until_s is None:
                        self._hold_until_s = t_s + max(0.0, it.params[0])
                    if t_s < self._hold_until_s:
                        return
                self._advance()
                self._start_item()
