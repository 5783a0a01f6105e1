"""OFFBOARD (as PX4's offboard mode): the vehicle flies the setpoints a companion or ground
station streams (SET_POSITION_TARGET_*: a position, or a velocity), once they stream within
COM_OF_LOSS_T; losing them holds (on the ground: back to idle, in AUTO.LOITER). Selected
disarmed it is flown on arming; armed on the ground the setpoints take the vehicle off.
The input (the last target and when it came, on both clocks) is ``OffboardInput``."""

from __future__ import annotations

import math

from fcu.vehicle.failsafe import LinkTimer
from fcu.vehicle.flight_mode import ModeVehicle
from fcu.vehicle.modes import Mode
from fcu.vehicle.results import Result
from fcu.vehicle.setpoints import VelocityFollower

Vec3 = tuple[float, float, float]
REPLAN_M = 0.02  # a position target that moved less than this is the one being flown: no new leg


class OffboardInput:
    """The last offboard target: ``("pos", pos_zup_m, yaw)`` or ``("vel", vel_zup_mps,
    yaw)`` (m, m/s, rad; yaw None: keep), or None before the first."""

    def __init__(self) -> None:
        self.heard = LinkTimer()
        self.target: tuple[str, Vec3, float | None] | None = None

    def position(self, pos_zup_m: Vec3, yaw: float | None, t_s: float, wall_s: float | None) -> None:
        """A position target (zup, m) arrived at sim time t_s (wall clock wall_s)."""
        self.heard.heard(t_s, wall_s)
        self.target = ("pos", tuple(pos_zup_m), yaw)

    def velocity(self, vel_zup_mps: Vec3, yaw: float | None, t_s: float, wall_s: float | None,
                 speed_mps: float, climb_mps: float) -> None:
        """A velocity target (zup, m/s) arrived; kept capped at the horizontal speed_mps and
        the vertical climb_mps (m/s)."""
        vh = math.hypot(vel_zup_mps[0], vel_zup_mps[1])
        k = min(1.0, speed_mps / vh) if vh > 0 else 1.0
        vz = max(-climb_mps, min(climb_mps, vel_zup_mps[2]))
        self.heard.heard(t_s, wall_s)
        self.target = ("vel", (vel_zup_mps[0] * k, vel_zup_mps[1] * k, vz), yaw)

    def lost(self, t_s: float, wall_s: float | None, timeout_s: float) -> bool:
        """True if none came within timeout_s (s) on both clocks (or none ever)."""
        return self.heard.silent(t_s, wall_s, timeout_s)


class OffboardMode:
    """OFFBOARD: the streamed setpoints, followed (``input``: the last one)."""

    def __init__(self) -> None:
        self.input = OffboardInput()

    def _lost(self, v: ModeVehicle) -> bool:
        return self.input.lost(v.t_s, v.wall_s, v.cfg.offboard_timeout_s)

    def on_enter(self, v: ModeVehicle) -> Result:
        """OFFBOARD once setpoints stream (COM_OF_LOSS_T), as PX4: in the air, armed on the
        ground (the setpoints then take it off), or disarmed (flown on arming)."""
        if self._lost(v):
            v.text("offboard refused: no recent setpoints")
            return Result.TEMPORARILY_REJECTED
        if not v.armed:
            v.text("offboard selected: flown on arming")
            v.select_on_arming(Mode.OFFBOARD)
            return Result.ACCEPTED
        v.set_mode(Mode.OFFBOARD)
        v.navigator.hold_here()
        self._follow(v)
        return Result.ACCEPTED

    def on_tick(self, v: ModeVehicle, state, t_s: float) -> None:
        """The setpoints lost (COM_OF_LOSS_T, both clocks): hold (on the ground: idle)."""
        if self._lost(v):
            v.text("offboard setpoints lost: hold")
            if v.landed:  # still on the ground: back to idle, as armed, in AUTO.LOITER
                v.navigator.hold_here()
                v.set_mode(Mode.IDLE, nav_state=Mode.HOLD)
            else:
                v.hold()

    def position(self, v: ModeVehicle, pos_zup_m: Vec3, yaw: float | None, wall_s: float | None) -> bool:
        """A position target (zup, m); False (and ignored) beyond MAX_RANGE_M / ALT_RANGE_M
        from home. ``wall_s``: the wall clock when it arrived (None: sim time alone)."""
        if not v.reachable(pos_zup_m):
            return False
        self.input.position(pos_zup_m, yaw, v.t_s, wall_s)
        if v.mode == Mode.OFFBOARD:
            self._follow(v)
        return True

    def velocity(self, v: ModeVehicle, vel_zup_mps: Vec3, yaw: float | None, wall_s: float | None) -> None:
        """A velocity target (zup, m/s), capped at the speed and climb limits in effect."""
        nav = v.navigator
        self.input.velocity(vel_zup_mps, yaw, v.t_s, wall_s, nav.speed_mps, nav.climb_mps)
        if v.mode == Mode.OFFBOARD:
            self._follow(v)

    def _follow(self, v: ModeVehicle) -> None:
        """A new segment only when the target moves (re-planning each setpoint of a stream
        would restart from rest every time and never arrive); a velocity target steers the
        VelocityFollower, started from the setpoint's own state."""
        kind, target, yaw = self.input.target
        nav = v.navigator
        if kind == "vel":
            if not isinstance(nav.segment, VelocityFollower):
                nav.follow(VelocityFollower(nav.setpoint_state(), v.t_s))
            nav.segment.command(target, yaw)
            return
        goal = nav.pending[0] if nav.pending is not None else nav.segment.p1 if nav.segment else None
        if goal is None or math.dist(goal, target) > REPLAN_M:
            nav.fly_to(target, yaw)
