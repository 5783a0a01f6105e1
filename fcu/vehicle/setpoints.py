"""Setpoints between points: smooth segments, cruise paths, the offboard velocity follower.

Between points the setpoint follows a degree-9 polynomial (continuous up to snap, ending at
rest, so nothing the laws take from the reference ever steps) within a speed, acceleration
and jerk limit; long legs cruise (Path). The planning helpers at the end (``plan_leg``,
``plan_from``, ``stop_segment``, ``far_stop_point``) choose a segment's duration from the
limits. Positions are in the zup frame relative to the origin of the sim (m), yaw in rad.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fcu.core.trajectory import FlatOutput

Vec3 = tuple[float, float, float]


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

    def retimed(self, t_s: float) -> Segment:
        """The same segment starting at t_s (a take-off held on the ground until then)."""
        return dataclasses.replace(self, t0_s=t_s)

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

    def shift(self, delta_zup_m: Vec3) -> None:
        """The estimate was reset by delta_zup_m: the reference moves with it (the velocity
        command stands), as PX4's manual and velocity setpoints add the reset's step."""
        for i in range(3):
            self.p[i] += delta_zup_m[i]

    def retimed(self, t_s: float) -> VelocityFollower:
        """Advanced from t_s on (not sampled while a take-off was held on the ground)."""
        self.t_s = t_s
        return self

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

    def retimed(self, t_s: float) -> Path:
        """The same path starting at t_s."""
        dt = t_s - self.t0_s
        return Path([p.retimed(p.t0_s + dt) for p in self.pieces], self.yaw.retimed(self.yaw.t0_s + dt))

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


@dataclass(frozen=True, slots=True)
class SetpointLimits:
    """The limits a planned segment keeps to (besides its horizontal speed, given per leg)."""

    climb_mps: float  # vertical speed, up and down
    accel_mps2: float  # peak acceleration (vector norm)
    jerk_mps3: float  # peak jerk (vector norm)


@dataclass
class Converging:
    """A planned setpoint after the estimate was reset: ``inner`` plus ``offset``, which
    starts at the reset's step and comes to rest at zero (a rest-to-rest Segment). The
    reference starts where the estimate now puts the setpoint (nothing steps in what the laws
    see) and joins the plan it was flying, whose target is kept (PX4's auto flight tasks
    restart their trajectory at the reset position and fly on to the same waypoint)."""

    inner: Segment | Path | Converging
    offset: Segment

    def sample(self, t_s: float) -> FlatOutput:
        f = self.inner.sample(t_s)
        if self.offset.done(t_s):
            return f
        o = self.offset.sample(t_s)

        def add(a: Vec3, b: Vec3) -> Vec3:
            return (a[0] + b[0], a[1] + b[1], a[2] + b[2])

        return FlatOutput(add(f.pos_zup_m, o.pos_zup_m), add(f.vel_zup_mps, o.vel_zup_mps),
                          add(f.acc_zup_mps2, o.acc_zup_mps2), add(f.jerk_zup_mps3, o.jerk_zup_mps3),
                          add(f.snap_zup_mps4, o.snap_zup_mps4), yaw_zup_rad=f.yaw_zup_rad,
                          yaw_rate_zup_radps=f.yaw_rate_zup_radps, yaw_acc_zup_radps2=f.yaw_acc_zup_radps2)

    def done(self, t_s: float) -> bool:
        return self.inner.done(t_s) and self.offset.done(t_s)

    def retimed(self, t_s: float) -> Converging:
        dt = t_s - self.offset.t0_s
        return Converging(self.inner.retimed(t_s), self.offset.retimed(self.offset.t0_s + dt))

    @property
    def p1(self) -> Vec3:
        return self.inner.p1


def reset_offset(delta_zup_m: Vec3, t0_s: float, speed_mps: float, limits: SetpointLimits) -> Segment:
    """The offset a reset adds to a planned setpoint (Converging): from delta_zup_m (m) to
    zero at rest, as short as the speed, climb, acceleration and jerk limits allow."""
    dist = _norm(delta_zup_m)
    T = max(1.0, PEAK_VEL * dist / speed_mps, PEAK_VEL * abs(delta_zup_m[2]) / limits.climb_mps,
            math.sqrt(PEAK_ACC * dist / limits.accel_mps2), (PEAK_JERK * dist / limits.jerk_mps3) ** (1 / 3))
    return Segment(tuple(delta_zup_m), (0.0, 0.0, 0.0), 0.0, 0.0, t0_s, T)


Setpoint = Segment | Path | VelocityFollower | Converging


def _norm(v: Vec3) -> float:
    return math.sqrt(sum(x * x for x in v))


def plan_leg(now: FlatOutput, target: Vec3, yaw: float | None, t0_s: float, speed_mps: float,
             limits: SetpointLimits) -> Segment | Path | None:
    """A leg from the setpoint ``now`` (sampled at t0_s) to ``target`` at rest, as short as
    its peak speed, acceleration and jerk allow (from rest; a segment that starts moving is
    close).

    Parameters
    ----------
    now : FlatOutput
        The setpoint at t0_s (zup, m and its derivatives).
    target : Vec3
        Where to come to rest (zup, m).
    yaw : float or None
        The yaw at the end (zup, rad); None or NaN keeps the current one.
    t0_s : float
        Start of the leg (sim time, s).
    speed_mps : float
        The speed limit of this leg (m/s).
    limits : SetpointLimits

    Returns
    -------
    Segment, Path or None
        None when the setpoint moves away from the target (more than 60 degrees off): a
        polynomial that keeps to the limits would swing far past it, so the caller brakes
        to rest first (``stop_segment``) and plans again from there.
    """
    p0, y0 = now.pos_zup_m, now.yaw_zup_rad
    v = speed_mps
    dist = math.dist(p0, target)
    dz = abs(target[2] - p0[2])
    T = max(1.0, PEAK_VEL * dist / v, PEAK_VEL * dz / limits.climb_mps,
            math.sqrt(PEAK_ACC * dist / limits.accel_mps2), (PEAK_JERK * dist / limits.jerk_mps3) ** (1 / 3))
    y1 = y0 if yaw is None or not math.isfinite(yaw) else y0 + math.remainder(yaw - y0, 2 * math.pi)
    speed_now = _norm(now.vel_zup_mps)
    if speed_now < 1e-3 and not any(now.acc_zup_mps2) and dist > 1e-6:
        # from rest: cruise at the speed limit (its vertical part within climb_mps)
        v_c = min(v, limits.climb_mps * dist / dz) if dz > 1e-9 else v
        path = Path.cruise(p0, tuple(target), y0, y1, t0_s, v_c, limits.accel_mps2, limits.jerk_mps3)
        if path is not None and path.duration_s < T:
            return path
    seg, excess = plan_from(now, tuple(target), y1, t0_s, T, v, limits)
    toward = sum(x * (b - a) for x, a, b in zip(now.vel_zup_mps, p0, target, strict=True)) / max(dist, 1e-9)
    if excess > 1.5 or (speed_now > 0.2 and toward < 0.5 * speed_now):
        return None
    if _strays(seg, p0, tuple(target), max(STRAY_MIN_M, STRAY_FRACTION * dist)):
        return None  # a long leg (a landing) would carry the braking motion metres aside
    return seg


STRAY_MIN_M, STRAY_FRACTION = 0.25, 0.1  # how far off the straight line a leg that starts moving may go


def _strays(seg: Segment, p0: Vec3, p1: Vec3, limit_m: float, samples: int = 32) -> bool:
    """True if the segment leaves the straight line p0 -> p1 (zup, m) by more than limit_m
    (m) anywhere, overshooting its ends included."""
    d = tuple(b - a for a, b in zip(p0, p1, strict=True))
    dd = sum(x * x for x in d)
    for k in range(1, samples):
        p = seg.sample(seg.t0_s + seg.duration_s * k / samples).pos_zup_m
        u = min(max(sum((x - a) * y for x, a, y in zip(p, p0, d, strict=True)) / dd, 0.0), 1.0) if dd > 0 else 0.0
        if math.dist(p, tuple(a + u * y for a, y in zip(p0, d, strict=True))) > limit_m:
            return True
    return False


def plan_from(now: FlatOutput, p1: Vec3 | Callable[[float], Vec3], yaw1: float, t0_s: float, T: float,
              speed_mps: float, limits: SetpointLimits) -> tuple[Segment, float]:
    """A segment continuing the setpoint's velocity, acceleration, jerk and snap (and yaw
    rate and acceleration): re-planning mid-segment (a new command, an offboard target)
    never steps the reference or anything the laws take from it.

    A segment that starts moving (or reverses) needs longer than one from rest, but not too
    long either (the initial jerk and snap it must undo weigh more the longer it is): of
    durations T..12 T, the first that keeps to the speed, acceleration and jerk limits (or
    to what the setpoint already has), else the one that exceeds them least.

    Parameters
    ----------
    now : FlatOutput
        The setpoint at t0_s.
    p1 : Vec3 or callable
        The end (zup, m), or a function of the duration (s) giving it (a stop ahead of a
        moving setpoint).
    yaw1 : float
        The yaw at the end (zup, rad).
    t0_s, T : float
        Start (sim time, s) and shortest duration (s).
    speed_mps : float
        The speed limit (m/s).
    limits : SetpointLimits

    Returns
    -------
    (Segment, float)
        The segment and its largest ratio to a limit (<= 1.05 when it keeps to them).
    """
    v_max = max(speed_mps, _norm(now.vel_zup_mps), limits.climb_mps)
    a_max = max(limits.accel_mps2, _norm(now.acc_zup_mps2))
    j_max = max(limits.jerk_mps3, _norm(now.jerk_zup_mps3))
    best, best_excess = None, math.inf
    for _ in range(18):  # 1.15^18: 12 times longer
        seg = Segment(now.pos_zup_m, tuple(p1(T) if callable(p1) else p1), now.yaw_zup_rad, yaw1, t0_s, T,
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


def stop_segment(now: FlatOutput, t0_s: float, limits: SetpointLimits) -> Segment:
    """Come to rest from the setpoint ``now`` (sampled at t0_s), smoothly if it is moving:
    a stop over v T / 2 decelerates monotonically, peaking at 1.09 v / T."""
    p, y = now.pos_zup_m, now.yaw_zup_rad
    speed = _norm(now.vel_zup_mps)
    if speed < 1e-6 and not any(now.acc_zup_mps2) and not now.yaw_rate_zup_radps:
        return Segment(p, p, y, y, t0_s, 1e-3)
    T = max(1.0, 1.1 * speed / limits.accel_mps2)
    vel = now.vel_zup_mps
    seg, _ = plan_from(now, lambda T: [pi + vi * T * 0.5 for pi, vi in zip(p, vel, strict=True)],
                       y, t0_s, T, speed, limits)
    return seg


def far_stop_point(now: FlatOutput, accel_mps2: float) -> Vec3:
    """An upper bound on where the setpoint would come to rest if it braked now (the stop
    with twice its shortest duration); cheap, for every tick (zup, m)."""
    v = now.vel_zup_mps
    T = 2.0 * max(1.0, 1.1 * _norm(v) / accel_mps2)
    return tuple(p + x * T * 0.5 for p, x in zip(now.pos_zup_m, v, strict=True))
