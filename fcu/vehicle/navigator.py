"""The Commander's setpoint side (as PX4's navigator to its commander): the vehicle's
state others read, the speed limits in effect, the reference it flies, and planning legs
to a target or to rest. The Commander adds the modes, the commands and the failsafes.
Positions are zup (m) relative to the origin of the sim; yaw zup (rad).
"""

from __future__ import annotations

from collections.abc import Callable

from fcu.core.trajectory import FlatOutput
from fcu.vehicle.config import CommanderConfig
from fcu.vehicle.modes import GROUND_STATES, NOT_KEPT_AFTER_DISARM, Mode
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
        Limits, timeouts and failsafe actions; a plain attribute, replaced whole (never
        mutated) when a parameter changes.
    ground_z_m : float
        Height of the ground (zup, m).
    log : callable, optional
        Called with each text the vehicle reports ("fcu: ...").
    """

    def __init__(self, cfg: CommanderConfig | None = None, ground_z_m: float = 0.0,
                 log: Callable[[str], None] | None = None) -> None:
        self.cfg = cfg if cfg is not None else CommanderConfig()
        self.ground_z_m = ground_z_m
        self.log = log or (lambda msg: None)
        self.mode = Mode.DISARMED  # the internal phase flown now (LAND also in an RTL, IDLE on the ground)
        self.nav_state = Mode.HOLD  # what PX4 would report (its vehicle_status.nav_state): see set_mode
        self._nav_after_disarm = Mode.HOLD  # what nav_state returns to on disarming (PX4's UserModeIntention)
        self.armed = False
        self.home_zup_m: Vec3 = (0.0, 0.0, ground_z_m)
        self.gripper = 0.0  # +1 grab, -1 release, 0 nothing
        self.events: list[tuple[str, object]] = []  # ("reached", seq), ("text", str), ("current", seq)
        self.t_s = 0.0
        self.wall_s: float | None = None  # the wall clock at the last update (None: in process)
        self.state = None
        self.segment: Setpoint | None = None
        self._pending: tuple | None = None  # (target, yaw, speed) to go to once braked to rest
        self._mode_since_s = 0.0
        self._speeds = SpeedOverrides()  # DO_CHANGE_SPEED's
        # A mode that leaves the ground, selected before the motors may take off (the
        # spool-up, the take-off ramp: fcu.vehicle.takeoff): the setpoint waits here, on the
        # ground, and the mode's own setpoint starts when it is released (release_ground_hold)
        self._ground_hold: FlatOutput | None = None
        self._ground_hold_ticks = 0  # updates the hold has lasted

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

    # -- the Reference FlightCore flies ----------------------------------------------
    def sample(self, t_s: float) -> FlatOutput:
        if self._ground_hold is not None:
            return self._held_on_ground()
        if self.segment is None:
            p = self.state.pos_zup_m if self.state is not None else self.home_zup_m
            return FlatOutput((p[0], p[1], p[2]), yaw_zup_rad=self._yaw())
        return self.segment.sample(t_s)

    def _yaw(self) -> float:
        return self.state.euler_zup_rad[2] if self.state is not None else 0.0

    # -- helpers (what the mission runner drives: mission.MissionVehicle) ---------------------------
    def text(self, text: str) -> None:
        """Report a text (to the log and, as an event, to the ground)."""
        self.log(f"fcu: {text}")
        self.events.append(("text", text))

    def set_mode(self, mode: Mode, nav_state: Mode | None = None, why: str | None = None) -> None:
        """Enter the internal phase ``mode``; the reported ``nav_state`` follows it unless
        told otherwise (a phase of another mode: an RTL's descent, a mission's land item,
        its end) or unless ``mode`` is a ground state (DISARMED, IDLE, LANDED), which PX4
        never reports: it keeps the mode it was in (and on disarming, see ``_disarm``).
        The log says the phase, and why."""
        if nav_state is None and mode not in GROUND_STATES:
            nav_state = mode
        if mode in GROUND_STATES:
            self._ground_hold = None  # a take-off held on the ground was called off
        elif self.mode in GROUND_STATES and self.armed and self._ground_hold is None and self._holds_takeoff():
            f = self.setpoint_state()  # the new mode's setpoint where it starts: on the ground
            self._ground_hold = FlatOutput(f.pos_zup_m, yaw_zup_rad=f.yaw_zup_rad)
            self._ground_hold_ticks = 0
        if mode == self.mode and nav_state is not None and nav_state != self.nav_state:
            self.text(f"{nav_state} selected ({mode})")
        if nav_state is not None:
            self.nav_state = nav_state
            if nav_state not in NOT_KEPT_AFTER_DISARM:
                self._nav_after_disarm = nav_state
        if mode != self.mode:
            self.text(f"mode {self.mode} -> {mode}{f' ({why})' if why else ''}")
            self.mode = mode
            self._mode_since_s = self.t_s

    def _disarm(self) -> None:
        """Motors off; the reported mode goes back to the last one not preventing arming
        (PX4's UserModeIntention::onDisarm): after an RTL or a landing, the mode before it."""
        self.armed = False
        self.set_mode(Mode.DISARMED, nav_state=self._nav_after_disarm)

    def setpoint_now(self) -> tuple[Vec3, float]:
        """The setpoint's position (zup, m) and yaw (zup, rad) now."""
        f = self.setpoint_state()
        return f.pos_zup_m, f.yaw_zup_rad

    def _holds_takeoff(self) -> bool:
        """Must a mode leaving the ground wait for the motors (the Commander's take-off)?"""
        return False

    @property
    def takeoff_held(self) -> bool:
        """A mode that leaves the ground waits on the ground for the motors."""
        return self._ground_hold is not None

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
                self.segment = Converging(self.segment, reset_offset(d, t_s, self.speed_mps, self._limits()))

    def setpoint_state(self) -> FlatOutput:
        if self._ground_hold is not None:
            return self._held_on_ground()
        if self.segment is not None:
            return self.segment.sample(self.t_s)
        p = self.state.pos_zup_m if self.state is not None else self.home_zup_m
        return FlatOutput((p[0], p[1], p[2]), yaw_zup_rad=self._yaw())

    def _limits(self) -> SetpointLimits:
        return SetpointLimits(self.climb_mps, self.cfg.accel_mps2, self.cfg.jerk_mps3)

    def fly_to(self, target: Vec3, yaw: float | None = None, speed: float | None = None) -> None:
        """A leg from the current setpoint to target (zup, m), at speed (m/s; None: the
        speed in effect); braking to rest first if the setpoint moves away from it."""
        target = tuple(target)
        leg = plan_leg(self.setpoint_state(), target, yaw, self.t_s, speed or self.speed_mps, self._limits())
        if leg is None:
            self.hold_here()
            self._pending = (target, yaw, speed)
            return
        self._pending = None
        self.segment = leg

    def on_position_reset(self, delta_zup_m: Vec3) -> None:
        """The position estimate stepped by delta_zup_m (m, an EKF reset): the setpoint steps
        with it, so the vehicle is not flown across the step; a planned leg then converges
        back to its plan and target within the limits (PX4's auto flight tasks restarting
        their trajectory at the reset), a followed one (offboard velocity, the manual modes)
        keeps the step, as PX4's manual tasks add it to their setpoint. A leg waiting for the
        brake (_pending) keeps its target; home and the mission are places, not setpoints."""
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
            self.segment = Converging(seg, reset_offset(d, self.t_s, self.speed_mps, self._limits()))

    def hold_here(self) -> None:
        """Come to rest where the setpoint is (smoothly, if it is moving)."""
        self._pending = None
        self.segment = stop_segment(self.setpoint_state(), self.t_s, self._limits())

    def rest_on_ground(self) -> None:
        """At rest where the vehicle is (on the ground, facing its heading): a manual
        landing's sticks may have taken the setpoint below it."""
        p = self.state.pos_zup_m if self.state is not None else self.home_zup_m
        self._pending = None
        self.segment = stop_segment(FlatOutput((p[0], p[1], p[2]), yaw_zup_rad=self._yaw()), self.t_s,
                                    self._limits())

    def change_speed(self, speed_type: int, speed_mps: float) -> Result:
        """MAV_CMD_DO_CHANGE_SPEED (see fcu.vehicle.speeds): param1 0/1 horizontal, 2 climb,
        3 descent; param2 m/s, -1 no change, -2 the parameter's."""
        result, text = self._speeds.change(speed_type, speed_mps)
        if text is not None:
            self.text(text)
        return result

    def reset_overrides(self) -> None:
        """Forget DO_CHANGE_SPEED's overrides: the parameters' speeds apply again."""
        self._speeds.reset()
