"""The setpoint side of the vehicle (as PX4's navigator feeds its position controller a
setpoint): the leg the vehicle flies and how it gets to the next one, a leg waiting for the
brake, the speed limits in effect, and a take-off's setpoint waiting on the ground for the
motors. It knows no modes: the Commander and its flight modes (``mode_*.py``) say where to
go; FlightCore flies what ``sample`` gives. Sans I/O, on sim time.
Positions are zup (m) relative to the origin of the sim; yaw zup (rad).
"""

from __future__ import annotations

import math

from fcu.core.trajectory import FlatOutput
from fcu.vehicle.commander_config import CommanderConfig
from fcu.vehicle.results import Result
from fcu.vehicle.setpoints import (
    Converging,
    Setpoint,
    SetpointLimits,
    plan_leg,
    reset_offset,
    stop_segment,
)
from fcu.vehicle.speeds import SpeedOverrides

Vec3 = tuple[float, float, float]


class Navigator:
    """The setpoint the vehicle flies and how it gets to the next one.

    Parameters
    ----------
    cfg : CommanderConfig, optional
        The limits (speeds, acceleration, jerk, acceptance radius); a plain attribute,
        replaced whole (never mutated) when a parameter changes (the Commander's ``cfg``).
    ground_z_m : float
        Height of the ground (zup, m).

    Attributes
    ----------
    t_s : float
        Sim time of the last tick (s): legs planned between ticks start then.
    state : VehicleState or None
        The vehicle's state at the last tick (None before the first).
    home_zup_m : Vec3
        Home (the Commander sets it on arming); the setpoint rests there before any state.
    segment : Setpoint or None
        The leg flown now.
    pending : tuple or None
        (target, yaw, speed) to fly to once braked to rest.
    """

    def __init__(self, cfg: CommanderConfig | None = None, ground_z_m: float = 0.0) -> None:
        self.cfg = cfg if cfg is not None else CommanderConfig()
        self.ground_z_m = ground_z_m
        self.home_zup_m: Vec3 = (0.0, 0.0, ground_z_m)
        self.t_s = 0.0
        self.state = None
        self.segment: Setpoint | None = None
        self.pending: tuple | None = None
        self._speeds = SpeedOverrides()  # DO_CHANGE_SPEED's
        # A mode that leaves the ground, selected before the motors may take off (the
        # spool-up, the take-off ramp: fcu.vehicle.takeoff): the setpoint waits here, on the
        # ground, and the mode's own setpoint starts when it is released (release_ground_hold)
        self._ground_hold: FlatOutput | None = None
        self._ground_hold_ticks = 0  # updates the hold has lasted

    # -- the tick --------------------------------------------------------------------------
    def update(self, state, t_s: float) -> None:
        """A new tick at sim time t_s (s) on the vehicle's ``state`` (zup)."""
        self.t_s, self.state = t_s, state
        if self._ground_hold is not None:
            self._ground_hold_ticks += 1

    def follow_pending(self, t_s: float) -> None:
        """Braked to rest: fly the leg that waited for it (``pending``)."""
        if self.pending is not None and self.segment.done(t_s):
            self.fly_to(*self.pending)

    def arrived(self, state, t_s: float) -> bool:
        """The leg is done and the vehicle inside the acceptance radius (NAV_ACC_RAD) of its end."""
        seg = self.segment
        return seg is not None and seg.done(t_s) and math.dist(state.pos_zup_m, seg.p1) < self.cfg.acceptance_m

    # -- the speed limits ------------------------------------------------------------------
    @property
    def speed_mps(self) -> float:
        """The horizontal speed limit in effect (m/s): DO_CHANGE_SPEED's, else MPC_XY_CRUISE."""
        return self._speeds.speed_mps(self.cfg)

    @property
    def climb_mps(self) -> float:
        """The vertical speed limit in effect (m/s)."""
        return self._speeds.climb_limit_mps(self.cfg)

    @property
    def land_mps(self) -> float:
        """The landing speed in effect (m/s)."""
        return self._speeds.land_mps(self.cfg)

    def change_speed(self, speed_type: int, speed_mps: float) -> tuple[Result, str | None]:
        """MAV_CMD_DO_CHANGE_SPEED (see fcu.vehicle.speeds): param1 0/1 horizontal, 2 climb,
        3 descent; param2 m/s, -1 no change, -2 the parameter's. The result and the text to
        report (or None)."""
        return self._speeds.change(speed_type, speed_mps)

    def reset_overrides(self) -> None:
        """Forget DO_CHANGE_SPEED's overrides: the parameters' speeds apply again."""
        self._speeds.reset()

    def limits(self) -> SetpointLimits:
        """The limits a leg is planned within: the climb speed in effect, MPC_ACC_HOR, MPC_JERK_AUTO."""
        return SetpointLimits(self.climb_mps, self.cfg.accel_mps2, self.cfg.jerk_mps3)

    # -- the Reference FlightCore flies ----------------------------------------------------
    def sample(self, t_s: float) -> FlatOutput:
        if self._ground_hold is not None:
            return self._held_on_ground()
        if self.segment is None:
            p = self.state.pos_zup_m if self.state is not None else self.home_zup_m
            return FlatOutput((p[0], p[1], p[2]), yaw_zup_rad=self._yaw())
        return self.segment.sample(t_s)

    def _yaw(self) -> float:
        return self.state.euler_zup_rad[2] if self.state is not None else 0.0

    def setpoint_state(self) -> FlatOutput:
        """The setpoint now (at the last tick's time)."""
        if self._ground_hold is not None:
            return self._held_on_ground()
        if self.segment is not None:
            return self.segment.sample(self.t_s)
        p = self.state.pos_zup_m if self.state is not None else self.home_zup_m
        return FlatOutput((p[0], p[1], p[2]), yaw_zup_rad=self._yaw())

    def setpoint_now(self) -> tuple[Vec3, float]:
        """The setpoint's position (zup, m) and yaw (zup, rad) now."""
        f = self.setpoint_state()
        return f.pos_zup_m, f.yaw_zup_rad

    # -- legs ------------------------------------------------------------------------------
    def fly_to(self, target: Vec3, yaw: float | None = None, speed: float | None = None) -> None:
        """A leg from the current setpoint to target (zup, m), at speed (m/s; None: the
        speed in effect); braking to rest first if the setpoint moves away from it."""
        target = tuple(target)
        leg = plan_leg(self.setpoint_state(), target, yaw, self.t_s, speed or self.speed_mps, self.limits())
        if leg is None:
            self.hold_here()
            self.pending = (target, yaw, speed)
            return
        self.pending = None
        self.segment = leg

    def hold_here(self) -> None:
        """Come to rest where the setpoint is (smoothly, if it is moving)."""
        self.pending = None
        self.segment = stop_segment(self.setpoint_state(), self.t_s, self.limits())

    def rest_on_ground(self) -> None:
        """At rest where the vehicle is (on the ground, facing its heading): a manual
        landing's sticks may have taken the setpoint below it."""
        p = self.state.pos_zup_m if self.state is not None else self.home_zup_m
        self.pending = None
        self.segment = stop_segment(FlatOutput((p[0], p[1], p[2]), yaw_zup_rad=self._yaw()), self.t_s,
                                    self.limits())

    def follow(self, segment: Setpoint) -> None:
        """Fly ``segment`` from now on (a setpoint steered from outside: offboard velocity, the
        sticks), forgetting any leg that waited for the brake."""
        self.pending = None
        self.segment = segment

    def on_position_reset(self, delta_zup_m: Vec3) -> None:
        """The position estimate stepped by delta_zup_m (m, an EKF reset): the setpoint steps
        with it, so the vehicle is not flown across the step; a planned leg then converges
        back to its plan and target within the limits (PX4's auto flight tasks restarting
        their trajectory at the reset), a followed one (offboard velocity, the manual modes)
        keeps the step, as PX4's manual tasks add it to their setpoint. A leg waiting for the
        brake (pending) keeps its target; home and the mission are places, not setpoints."""
        d = tuple(float(x) for x in delta_zup_m)
        if not any(d):
            return
        if self._ground_hold is not None:
            g = self._ground_hold
            self._ground_hold = FlatOutput((g.pos_zup_m[0] + d[0], g.pos_zup_m[1] + d[1], g.pos_zup_m[2] + d[2]),
                                           yaw_zup_rad=g.yaw_zup_rad)
        seg = self.segment
        if seg is None:
            return
        if hasattr(seg, "shift"):
            seg.shift(d)
        else:
            self.segment = Converging(seg, reset_offset(d, self.t_s, self.speed_mps, self.limits()))

    # -- a take-off waiting on the ground for the motors -------------------------------------
    @property
    def takeoff_held(self) -> bool:
        """A mode that leaves the ground waits on the ground for the motors."""
        return self._ground_hold is not None

    def hold_on_ground(self) -> None:
        """A mode that leaves the ground was selected before the motors may take off: its
        setpoint waits where it starts, on the ground."""
        f = self.setpoint_state()
        self._ground_hold = FlatOutput(f.pos_zup_m, yaw_zup_rad=f.yaw_zup_rad)
        self._ground_hold_ticks = 0

    def cancel_ground_hold(self) -> None:
        """The take-off held on the ground was called off (back to a ground state)."""
        self._ground_hold = None

    def _held_on_ground(self) -> FlatOutput:
        """The setpoint while a take-off waits on the ground: the hold's height and heading,
        horizontally wherever the estimate puts the vehicle. No horizontal correction on the
        ground (PX4's FlightTaskTakeoff leaves the ground level): on a GPS the estimate
        wanders decimetres while the motors spool up and ramp, and a position loop chasing
        that would tilt the ramping thrust and tip the vehicle over its feet."""
        g = self._ground_hold
        if self.state is None:
            return g
        p = self.state.pos_zup_m
        return FlatOutput((p[0], p[1], g.pos_zup_m[2]), yaw_zup_rad=g.yaw_zup_rad)

    def release_ground_hold(self, t_s: float) -> None:
        """The motors are ready: the held mode's setpoint starts at t_s, from the ground
        (unless it was held no longer than the update it was asked for in: then it has not
        waited and runs on from when it was planned), where the vehicle is: the plan, made
        from where it was held, converges back onto its course within the limits (PX4's
        take-off eases into its horizontal target)."""
        if self._ground_hold_ticks > 1 and self.segment is not None:
            self.segment = self.segment.retimed(t_s)
        now = self._held_on_ground()
        g, self._ground_hold = self._ground_hold, None
        d = (now.pos_zup_m[0] - g.pos_zup_m[0], now.pos_zup_m[1] - g.pos_zup_m[1], 0.0)
        if self.segment is not None and any(d):
            if hasattr(self.segment, "shift"):  # a followed setpoint goes on from there
                self.segment.shift(d)
            else:
                self.segment = Converging(self.segment, reset_offset(d, t_s, self.speed_mps, self.limits()))
