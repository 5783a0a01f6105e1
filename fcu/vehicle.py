"""The vehicle's state machine and setpoint generator (sans I/O, on sim time).

Modes: DISARMED -> (arm) IDLE on the ground -> TAKEOFF -> HOLD, MISSION, OFFBOARD, RTL, LAND
-> LANDED -> auto-disarm. Between points the setpoint follows smooth segments (degree 9:
continuous up to snap, ending at rest, so nothing the laws take from the reference ever
steps) within a speed, acceleration and jerk limit; a point is reached
when its segment is done and the vehicle is inside the acceptance radius. The Commander is
the Reference FlightCore flies (``sample(t_s)``), and tells the shell what to send the motors
(``motor_override``), whether adaptation is frozen (disarmed or on the ground) and the
gripper channel. Positions are in the zup frame relative to the origin of the sim.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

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


# A segment is a degree-9 polynomial in tau = t/T per axis: it starts from the setpoint's own
# velocity, acceleration, jerk and snap and ends at rest with all four zero, so neither a new
# segment nor the end of one steps anything the laws differentiate (the desired rates take
# the jerk, their derivatives the snap). From rest to rest it is the smoothstep
# 126 tau^5 - 420 tau^6 + 540 tau^7 - 315 tau^8 + 70 tau^9, whose peak speed, acceleration
# and jerk are these multiples of D/T, D/T^2 and D/T^3:
PEAK_VEL, PEAK_ACC, PEAK_JERK = 2.4609375, 9.3720, 78.75
_FACT = np.array([1.0, 1.0, 2.0, 6.0, 24.0])
# row d: the d-th tau-derivative at tau = 1 of tau^k, for k = 0..9
_AT_END = np.array([[math.perm(k, d) for k in range(10)] for d in range(5)], dtype=float)
_END_INV = np.linalg.inv(_AT_END[:, 5:])
_POWERS = np.arange(10.0)


def _coefficients(start: tuple[float, ...], end: float, T: float, end_vel: float = 0.0) -> np.ndarray:
    """b_0..b_9 of x(tau) = sum b_k tau^k: x and its first four time derivatives at tau = 0
    are ``start``, and at tau = 1 it is ``end`` moving at ``end_vel`` with no acceleration,
    jerk or snap."""
    b = np.zeros(10)
    b[:5] = np.asarray(start) * T ** np.arange(5) / _FACT
    b[5:] = _END_INV @ (np.array([end, end_vel * T, 0.0, 0.0, 0.0]) - _AT_END[:, :5] @ b[:5])
    return b


@dataclass
class Segment:
    """From (p0, v0, a0, j0, s0) to p1 at rest over duration_s from t0_s; yaw from (yaw0, its
    rate and acceleration) to yaw1 at rest. Samples are exact derivatives of one polynomial."""

    p0: Vec3
    p1: Vec3
    yaw0: float
    yaw1: float
    t0_s: float
    duration_s: float
    v0: Vec3 = (0.0, 0.0, 0.0)
    a0: Vec3 = (0.0, 0.0, 0.0)
    j0: Vec3 = (0.0, 0.0, 0.0)
    s0: Vec3 = (0.0, 0.0, 0.0)
    yaw_rate0: float = 0.0
    yaw_acc0: float = 0.0
    v1: Vec3 = (0.0, 0.0, 0.0)  # the velocity at the end (a ramp or a cruise piece of a Path)

    def __post_init__(self) -> None:
        T = self.duration_s
        b = np.array([_coefficients((self.p0[i], self.v0[i], self.a0[i], self.j0[i], self.s0[i]), self.p1[i], T,
                                    self.v1[i])
                      for i in range(3)]
                     + [_coefficients((self.yaw0, self.yaw_rate0, self.yaw_acc0, 0.0, 0.0), self.yaw1, T)])
        # row 4 d + axis: the d-th time derivative of that axis as a power series in tau
        self._rows = np.zeros((20, 10))
        for d in range(5):
            self._rows[4 * d:4 * d + 4, : 10 - d] = b[:, d:] * np.array([math.perm(k, d) for k in range(d, 10)]) / T**d

    def sample(self, t_s: float) -> FlatOutput:
        tau = min(max((t_s - self.t0_s) / self.duration_s, 0.0), 1.0)
        if tau >= 1.0 and not any(self.v1):  # at rest, exactly
            return FlatOutput(tuple(self.p1), yaw_zup_rad=self.yaw1)
        v = (self._rows @ tau ** _POWERS).tolist()  # (x, y, z, yaw) of each derivative in turn
        return FlatOutput((v[0], v[1], v[2]), (v[4], v[5], v[6]), (v[8], v[9], v[10]), (v[12], v[13], v[14]),
                          (v[16], v[17], v[18]), yaw_zup_rad=v[3], yaw_rate_zup_radps=v[7], yaw_acc_zup_radps2=v[11])

    def done(self, t_s: float) -> bool:
        return t_s >= self.t0_s + self.duration_s

    def peaks(self, n: int = 64) -> tuple[float, float, float]:
        """The largest speed, acceleration and jerk (vector norms, m/s, m/s^2, m/s^3) over n
        samples of the segment."""
        v = self._rows @ (np.linspace(0.0, 1.0, n)[None, :] ** _POWERS[:, None])
        norms = [np.sqrt((v[4 * d:4 * d + 3] ** 2).sum(axis=0)).max() for d in (1, 2, 3)]
        return float(norms[0]), float(norms[1]), float(norms[2])


class VelocityFollower:
    """Offboard velocity setpoints: the reference velocity follows the commanded one through
    a triple pole at -omega (position, velocity, acceleration and jerk continuous; the snap
    steps with the command), yaw through the same filter. A 1 m/s step peaks at 0.54 omega
    m/s^2. Advanced on sim time by sample(), in steps of at most 1 ms."""

    def __init__(self, now: FlatOutput, t0_s: float, omega: float = 2.0) -> None:
        self.t_s = t0_s
        self.w = omega
        self.p = list(now.pos_zup_m)
        self.v = list(now.vel_zup_mps)
        self.a = list(now.acc_zup_mps2)
        self.j = list(now.jerk_zup_mps3)
        self.y = [now.yaw_zup_rad, now.yaw_rate_zup_radps, now.yaw_acc_zup_radps2]
        self.v_cmd = list(now.vel_zup_mps)
        self.yaw_cmd = now.yaw_zup_rad

    def command(self, vel_zup_mps: Vec3, yaw: float | None) -> None:
        self.v_cmd = list(vel_zup_mps)
        if yaw is not None and math.isfinite(yaw):
            self.yaw_cmd = self.y[0] + math.remainder(yaw - self.y[0], 2 * math.pi)

    def _snap(self, i: int) -> float:
        w = self.w
        return -3 * w * self.j[i] - 3 * w * w * self.a[i] - w**3 * (self.v[i] - self.v_cmd[i])

    def _advance(self, t_s: float) -> None:
        w = self.w
        for _ in range(100_000):
            if self.t_s >= t_s - 1e-12:
                return
            h = min(1e-3, t_s - self.t_s)
            for i in range(3):
                self.j[i] += self._snap(i) * h
                self.a[i] += self.j[i] * h
                self.v[i] += self.a[i] * h
                self.p[i] += self.v[i] * h
            y, yr, ya = self.y
            yj = -3 * w * ya - 3 * w * w * yr - w**3 * (y - self.yaw_cmd)
            ya += yj * h
            yr += ya * h
            self.y = [y + yr * h, yr, ya]
            self.t_s += h

    def sample(self, t_s: float) -> FlatOutput:
        self._advance(t_s)
        return FlatOutput(tuple(self.p), tuple(self.v), tuple(self.a), tuple(self.j),
                          tuple(self._snap(i) for i in range(3)), yaw_zup_rad=self.y[0],
                          yaw_rate_zup_radps=self.y[1], yaw_acc_zup_radps2=self.y[2])

    def done(self, t_s: float) -> bool:
        return False

    @property
    def p1(self) -> Vec3:
        return tuple(self.p)


RAMP_ACC, RAMP_JERK = 2.1875, 7.5132  # peaks of a rest -> v ramp over T: multiples of v/T, v/T^2


@dataclass
class Path:
    """A ramp from rest to a cruise speed, the cruise, and a ramp down to rest at p1 (each a
    Segment, continuous up to snap where they meet); yaw follows its own Segment over the
    whole duration. For long legs: a single polynomial averages only 1/2.46 of its peak
    speed, this one nearly all of it, as PX4's and ArduPilot's cruise does."""

    pieces: list[Segment]
    yaw: Segment

    @property
    def p1(self) -> Vec3:
        return self.pieces[-1].p1

    @property
    def t0_s(self) -> float:
        return self.pieces[0].t0_s

    @property
    def duration_s(self) -> float:
        last = self.pieces[-1]
        return last.t0_s + last.duration_s - self.t0_s

    def done(self, t_s: float) -> bool:
        return self.pieces[-1].done(t_s)

    def sample(self, t_s: float) -> FlatOutput:
        piece = next((p for p in self.pieces if not p.done(t_s)), self.pieces[-1])
        f, y = piece.sample(t_s), self.yaw.sample(t_s)
        return FlatOutput(f.pos_zup_m, f.vel_zup_mps, f.acc_zup_mps2, f.jerk_zup_mps3, f.snap_zup_mps4,
                          yaw_zup_rad=y.yaw_zup_rad, yaw_rate_zup_radps=y.yaw_rate_zup_radps,
                          yaw_acc_zup_radps2=y.yaw_acc_zup_radps2)

    def peaks(self, n: int = 64) -> tuple[float, float, float]:
        v, a, j = zip(*(p.peaks(n) for p in self.pieces), strict=True)
        return max(v), max(a), max(j)

    @classmethod
    def cruise(cls, p0: Vec3, p1: Vec3, yaw0: float, yaw1: float, t0_s: float, speed_mps: float,
               accel_mps2: float, jerk_mps3: float, yaw_rate_max_radps: float = 1.0) -> Path | None:
        """From rest at p0 to rest at p1 at speed_mps; None if the leg is too short to reach it."""
        D = math.dist(p0, p1)
        v = speed_mps
        Tr = max(RAMP_ACC * v / accel_mps2, math.sqrt(RAMP_JERK * v / jerk_mps3))
        Tc = D / v - Tr  # each ramp covers v Tr / 2
        if D < 1e-9 or Tc <= 0.0:
            return None
        u = tuple((b - a) / D for a, b in zip(p0, p1, strict=True))
        vel = tuple(v * x for x in u)
        pa = tuple(a + 0.5 * v * Tr * x for a, x in zip(p0, u, strict=True))
        pb = tuple(a + v * Tc * x for a, x in zip(pa, u, strict=True))
        T = 2 * Tr + Tc
        # yaw over the whole leg, unless that turns faster than yaw_rate_max_radps
        Ty = max(T, PEAK_VEL * abs(yaw1 - yaw0) / yaw_rate_max_radps)
        return cls([Segment(p0, pa, 0.0, 0.0, t0_s, Tr, v1=vel),
                    Segment(pa, pb, 0.0, 0.0, t0_s + Tr, Tc, v0=vel, v1=vel),
                    Segment(pb, tuple(p1), 0.0, 0.0, t0_s + Tr + Tc, Tr, v0=vel)],
                   Segment(p0, p0, yaw0, yaw1, t0_s, Ty))


@dataclass
class LinkTimer:
    """When a ground link was last heard, on both clocks (DESIGN 5): ground stations send on
    wall time while the vehicle may run at any speed, so a link is silent only once the
    timeout has passed in sim time *and* in wall time; speed-up or slow-down never fakes a
    loss. Runners without a wall clock (in process) pass ``wall_s = None``: sim time alone."""

    sim_s: float | None = None
    wall_s: float | None = None

    def heard(self, sim_s: float, wall_s: float | None) -> None:
        self.sim_s, self.wall_s = sim_s, wall_s

    def silent(self, sim_s: float, wall_s: float | None, timeout_s: float) -> bool:
        """True if never heard, or heard more than timeout_s ago on both clocks."""
        if self.sim_s is None:
            return True
        if sim_s - self.sim_s <= timeout_s:
            return False
        return wall_s is None or self.wall_s is None or wall_s - self.wall_s > timeout_s


# Targets beyond these from home are refused whatever the geofence says (as for mission
# items): a hostile or mistyped 1e30 must not send the vehicle away.
MAX_RANGE_M = 5000.0
ALT_RANGE_M = (-100.0, 1000.0)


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
    offboard_timeout_s: float = 0.5  # COM_OF_LOSS_T: offboard setpoints lost -> hold
    # failsafes (PX4's parameters, on sim time)
    dl_loss_s: float = 10.0  # COM_DL_LOSS_T: no ground heartbeat for this long -> hold ...
    dl_action: str = "rtl"  # NAV_DLL_ACT: ... then, after failsafe_act_s: off | hold | rtl | land
    failsafe_act_s: float = 5.0  # COM_FAIL_ACT_T
    fence_action: str = "hold"  # GF_ACTION: none | warn | hold (at the fence) | rtl | terminate | land
    fence_radius_m: float = 0.0  # GF_MAX_HOR_DIST from home; 0: no limit
    fence_alt_m: float = 0.0  # GF_MAX_VER_DIST above home; 0: no limit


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
        self.segment: Segment | Path | VelocityFollower | None = None
        self._pending: tuple | None = None  # (target, yaw, speed) to go to once braked to rest
        self._hold_until_s: float | None = None
        self._landed_since_s: float | None = None
        self._mode_since_s = 0.0
        self.wall_s: float | None = None  # the wall clock at the last update (None: in process)
        self.offboard_heard = LinkTimer()  # the last offboard setpoint
        self.gcs_heard = LinkTimer()  # the last ground-station heartbeat
        self.failsafe: str | None = None  # "ground link lost", "geofence" while one is active
        self._failsafe_action_s: float | None = None
        self.fence_breaches = 0
        self._offboard_target: tuple[str, Vec3, float | None] | None = None  # ("pos" | "vel", ..., yaw)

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
        """A segment from the current setpoint to target, as short as its peak speed,
        acceleration and jerk allow (from rest; a segment that starts moving is close)."""
        now = self._setpoint_state()
        p0, y0 = now.pos_zup_m, now.yaw_zup_rad
        v = speed or self.speed_mps
        dist = math.dist(p0, target)
        dz = abs(target[2] - p0[2])
        T = max(1.0, PEAK_VEL * dist / v, PEAK_VEL * dz / self.cfg.climb_mps,
                math.sqrt(PEAK_ACC * dist / self.cfg.accel_mps2), (PEAK_JERK * dist / self.cfg.jerk_mps3) ** (1 / 3))
        y1 = y0 if yaw is None or not math.isfinite(yaw) else y0 + math.remainder(yaw - y0, 2 * math.pi)
        speed_now = math.sqrt(sum(x * x for x in now.vel_zup_mps))
        if speed_now < 1e-3 and not any(now.acc_zup_mps2) and dist > 1e-6:
            # from rest: cruise at the speed limit (its vertical part within climb_mps)
            v_c = min(v, self.cfg.climb_mps * dist / dz) if dz > 1e-9 else v
            path = Path.cruise(p0, tuple(target), y0, y1, self.t_s, v_c, self.cfg.accel_mps2, self.cfg.jerk_mps3)
            if path is not None and path.duration_s < T:
                self._pending = None
                self.segment = path
                return
        seg, excess = self._segment_from(now, tuple(target), y1, T, v)
        toward = sum(x * (b - a) for x, a, b in zip(now.vel_zup_mps, p0, target, strict=True)) / max(dist, 1e-9)
        if excess > 1.5 or (speed_now > 0.2 and toward < 0.5 * speed_now):
            # moving away from this target (more than 60 degrees off): one polynomial that
            # keeps to the limits would swing far past it; brake to rest first, then go
            self._hold_here()
            self._pending = (tuple(target), yaw, speed)
            return
        self._pending = None
        self.segment = seg

    def _segment_from(self, now: FlatOutput, p1, yaw1: float, T: float,
                      speed_mps: float) -> tuple[Segment, float]:
        """Continuing the setpoint's velocity, acceleration, jerk and snap (and yaw rate and
        acceleration): re-planning mid-segment (a new command, an offboard target) never
        steps the reference or anything the laws take from it. A segment that starts moving
        (or reverses) needs longer than one from rest, but not too long either (the initial
        jerk and snap it must undo weigh more the longer it is): of durations T..12 T, the
        first that keeps to the speed, acceleration and jerk limits (or to what the setpoint
        already has), else the one that exceeds them least; with its largest ratio to a limit.
        ``p1`` may be a function of the duration (a stop ahead of a moving setpoint)."""
        v_max = max(speed_mps, math.sqrt(sum(v * v for v in now.vel_zup_mps)), self.cfg.climb_mps)
        a_max = max(self.cfg.accel_mps2, math.sqrt(sum(a * a for a in now.acc_zup_mps2)))
        j_max = max(self.cfg.jerk_mps3, math.sqrt(sum(j * j for j in now.jerk_zup_mps3)))
        best, best_excess = None, math.inf
        for _ in range(18):  # 1.15^18: 12 times longer
            seg = Segment(now.pos_zup_m, tuple(p1(T) if callable(p1) else p1), now.yaw_zup_rad, yaw1, self.t_s, T,
                          now.vel_zup_mps, now.acc_zup_mps2, now.jerk_zup_mps3, now.snap_zup_mps4,
                          now.yaw_rate_zup_radps, now.yaw_acc_zup_radps2)
            v, a, j = seg.peaks()
            excess = max(v / v_max, a / a_max, j / j_max)
            if excess <= 1.05:
                return seg, excess
            if excess < best_excess:
                best, best_excess = seg, excess
            T *= 1.15
        return best, best_excess

    def _hold_here(self) -> None:
        """Come to rest where the setpoint is (smoothly, if it is moving)."""
        self._pending = None
        self.segment = self._hold_segment()

    def _hold_segment(self) -> Segment:
        now = self._setpoint_state()
        p, y = now.pos_zup_m, now.yaw_zup_rad
        speed = math.sqrt(sum(v * v for v in now.vel_zup_mps))
        if speed < 1e-6 and not any(now.acc_zup_mps2) and not now.yaw_rate_zup_radps:
            return Segment(p, p, y, y, self.t_s, 1e-3)
        # a stop over v T / 2 decelerates monotonically, peaking at 1.09 v / T
        T = max(1.0, 1.1 * speed / self.cfg.accel_mps2)
        vel = now.vel_zup_mps
        seg, _ = self._segment_from(
            now, lambda T: [pi + vi * T * 0.5 for pi, vi in zip(p, vel, strict=True)], y, T, speed)
        return seg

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
        if self.outside_fence((p[0], p[1], self.ground_z_m + alt)):
            self._text("takeoff refused: above the geofence")
            return "DENIED"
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

    def reachable(self, p: Vec3) -> bool:
        h = self.home_zup_m
        return (all(math.isfinite(x) for x in p) and math.hypot(p[0] - h[0], p[1] - h[1]) <= MAX_RANGE_M
                and ALT_RANGE_M[0] <= p[2] - h[2] <= ALT_RANGE_M[1])

    def goto(self, target: Vec3, yaw: float | None = None, speed: float | None = None) -> str:
        if not self.armed or self.landed:
            return "DENIED"
        if not self.reachable(target):
            self._text("goto refused: beyond 5 km or outside -100..1000 m from home")
            return "DENIED"
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            speed = None
        if self.outside_fence(target):
            self._text("goto refused: outside the geofence")
            return "DENIED"
        self._go(target, yaw, speed)
        self._set_mode(HOLD)
        return "ACCEPTED"

    def start_mission(self, first: int | None = None) -> str:
        if not self.armed or not self.mission:
            return "DENIED"
        outside = [it.seq for it in self.mission if it.pos_zup_m is not None and self.outside_fence(it.pos_zup_m)]
        if outside:
            self._text(f"mission refused: item {outside[0]} outside the geofence")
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

    def offboard_setpoint(self, pos_zup_m: Vec3, yaw: float | None, wall_s: float | None = None) -> bool:
        """False (and ignored) for a target beyond MAX_RANGE_M / ALT_RANGE_M from home.
        ``wall_s``: the wall clock when it arrived (None: sim time alone)."""
        if not self.reachable(pos_zup_m):
            return False
        self.offboard_heard.heard(self.t_s, wall_s)
        self._offboard_target = ("pos", tuple(pos_zup_m), yaw)
        if self.mode == OFFBOARD:
            self._follow_offboard()
        return True

    def offboard_velocity(self, vel_zup_mps: Vec3, yaw: float | None, wall_s: float | None = None) -> None:
        """A velocity setpoint (m/s, zup), capped at the speed and climb limits."""
        vh = math.hypot(vel_zup_mps[0], vel_zup_mps[1])
        k = min(1.0, self.speed_mps / vh) if vh > 0 else 1.0
        vz = max(-self.cfg.climb_mps, min(self.cfg.climb_mps, vel_zup_mps[2]))
        self.offboard_heard.heard(self.t_s, wall_s)
        self._offboard_target = ("vel", (vel_zup_mps[0] * k, vel_zup_mps[1] * k, vz), yaw)
        if self.mode == OFFBOARD:
            self._follow_offboard()

    def _follow_offboard(self) -> None:
        """A new segment only when the target moves (re-planning each setpoint of a stream
        would restart from rest every time and never arrive); a velocity target steers the
        VelocityFollower, started from the setpoint's own state."""
        kind, target, yaw = self._offboard_target
        if kind == "vel":
            if not isinstance(self.segment, VelocityFollower):
                self._pending = None
                self.segment = VelocityFollower(self._setpoint_state(), self.t_s)
            self.segment.command(target, yaw)
            return
        goal = self._pending[0] if self._pending is not None else self.segment.p1 if self.segment else None
        if goal is None or math.dist(goal, target) > 0.02:
            self._go(target, yaw)

    def start_offboard(self) -> str:
        if not self.armed or self.landed:
            return "DENIED"
        if self.offboard_heard.silent(self.t_s, self.wall_s, self.cfg.offboard_timeout_s):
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

    # -- failsafes ------------------------------------------------------------------------
    def gcs_heartbeat(self, t_s: float, wall_s: float | None = None) -> None:
        """A ground station's heartbeat arrived (at sim time t_s, wall clock wall_s)."""
        self.gcs_heard.heard(t_s, wall_s)
        if self.failsafe == "ground link lost":
            self.failsafe = None
            self._failsafe_action_s = None
            self._text("ground link regained")

    def _in_air(self) -> bool:
        return self.armed and not self.landed and self.mode not in (IDLE, LANDED, DISARMED)

    def _failsafe_action(self, action: str) -> None:
        if action == "rtl":
            self.rtl()
        elif action == "land":
            self.land()
        elif action == "terminate":
            self._text("flight termination: motors off")
            self.armed = False
            self._set_mode(DISARMED)
        elif action == "hold" and self.mode != HOLD:
            self.hold()

    def _check_datalink(self, t_s: float) -> None:
        cfg = self.cfg
        if cfg.dl_action == "off" or self.gcs_heard.sim_s is None or not self._in_air():
            return
        if self.failsafe != "ground link lost":
            if self.gcs_heard.silent(t_s, self.wall_s, cfg.dl_loss_s):
                self.failsafe = "ground link lost"
                self._text(f"ground link lost ({cfg.dl_loss_s:g} s): hold, then {cfg.dl_action}")
                if self.mode not in (RTL, LAND):
                    self.hold()
                self._failsafe_action_s = t_s + cfg.failsafe_act_s
        elif self._failsafe_action_s is not None and t_s >= self._failsafe_action_s:
            self._failsafe_action_s = None
            if self.mode not in (RTL, LAND):
                self._failsafe_action(cfg.dl_action)

    def outside_fence(self, p: Vec3, margin_m: float = 0.0) -> bool:
        cfg, h = self.cfg, self.home_zup_m
        out_r = cfg.fence_radius_m > 0 and math.hypot(p[0] - h[0], p[1] - h[1]) > cfg.fence_radius_m - margin_m
        out_z = cfg.fence_alt_m > 0 and p[2] - h[2] > cfg.fence_alt_m - margin_m
        return out_r or out_z

    def _inside(self, p: Vec3, margin_m: float) -> Vec3:
        """p moved back inside the fence by margin_m (radially and below the ceiling)."""
        cfg, h = self.cfg, self.home_zup_m
        x, y, z = p
        if cfg.fence_radius_m > 0:
            r = math.hypot(x - h[0], y - h[1])
            lim = max(cfg.fence_radius_m - margin_m, 0.0)
            if r > lim:
                x, y = h[0] + (x - h[0]) * lim / r, h[1] + (y - h[1]) * lim / r
        if cfg.fence_alt_m > 0:
            z = min(z, h[2] + max(cfg.fence_alt_m - margin_m, 0.5))
        return (x, y, z)

    def _far_stop_point(self) -> Vec3:
        """An upper bound on where the setpoint would come to rest if it braked now (the
        hold's stop with twice its shortest duration); cheap, for every tick."""
        now = self._setpoint_state()
        v = now.vel_zup_mps
        speed = math.sqrt(sum(x * x for x in v))
        T = 2.0 * max(1.0, 1.1 * speed / self.cfg.accel_mps2)
        return tuple(p + x * T * 0.5 for p, x in zip(now.pos_zup_m, v, strict=True))

    def _check_fence(self, state) -> None:
        """Predictive, as PX4's GF_PREDICT: it acts when the vehicle is outside or when braking
        now would only stop outside, so a hold stops at the fence, then settles 0.5 m inside."""
        cfg = self.cfg
        if cfg.fence_radius_m <= 0 and cfg.fence_alt_m <= 0:
            return
        if cfg.fence_action == "none" or not self._in_air() or self.mode in (RTL, LAND):
            return
        hold = None
        if self.outside_fence(self._far_stop_point()):  # near the fence: plan the stop exactly
            hold = self._hold_segment()
        stop = hold.p1 if hold is not None else state.pos_zup_m
        if not (self.outside_fence(state.pos_zup_m) or self.outside_fence(stop)):
            if self.failsafe == "geofence" and not self.outside_fence(state.pos_zup_m, margin_m=0.25):
                self.failsafe = None
            return
        if self.failsafe == "geofence":
            return  # already acting on it
        self.failsafe = "geofence"
        self.fence_breaches += 1
        self._text(f"geofence: {'breached' if self.outside_fence(state.pos_zup_m) else 'ahead'}, "
                   f"{cfg.fence_action}")
        if cfg.fence_action == "hold":
            self.segment = hold if hold is not None else self._hold_segment()  # stops at the fence ...
            self._pending = (self._inside(stop, 0.5), None, None)  # ... then settles inside
            self._set_mode(HOLD)
        elif cfg.fence_action != "warn":
            self._failsafe_action(cfg.fence_action)

    # -- the tick ------------------------------------------------------------------------
    def update(self, state, t_s: float, wall_s: float | None = None) -> None:
        """Before each control step: landed detection, arrivals, timeouts, failsafes.
        ``wall_s``: the runner's wall clock (s, any origin), for the ground-link timeouts;
        None in process, where sim time alone counts."""
        self.t_s = t_s
        self.wall_s = wall_s
        self.state = state
        on_ground = state.pos_zup_m[2] < self.ground_z_m + 0.08 and abs(state.vel_zup_mps[2]) < 0.2
        rising = self.segment is not None and self.segment.p1[2] > state.pos_zup_m[2] + 0.1
        if on_ground and not (rising and self.mode in (TAKEOFF, MISSION)):
            self._landed_since_s = self._landed_since_s if self._landed_since_s is not None else t_s
        else:
            self._landed_since_s = None
        self._check_datalink(t_s)
        self._check_fence(state)
        if self._pending is not None and self.segment.done(t_s):
            self._go(*self._pending)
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
        elif self.mode == OFFBOARD and self.offboard_heard.silent(t_s, wall_s, self.cfg.offboard_timeout_s):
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
