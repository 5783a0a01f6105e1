"""The Commander: the vehicle's state machine and the reference FlightCore flies (sans I/O,
on sim time).

Phases (``mode``): DISARMED -> (arm) IDLE on the ground -> TAKEOFF -> HOLD, MISSION, OFFBOARD,
POSCTL, ALTCTL, RTL, LAND -> LANDED -> auto-disarm; what it reports (``nav_state``, as PX4's)
is the mode selected, through the phases of that mode (modes.py). A point is reached when its
segment is done and the vehicle is inside the acceptance radius. The Commander composes the
land detector, the failsafe handler, the mission runner and the manual modes, and extends the
Navigator (setpoints, speeds); each tick (``update``) detects landing, applies the failsafe
action, and runs the current phase's handler. It is the Reference FlightCore
flies (``sample(t_s)``), and tells the shell what to send the motors (``motor_override``),
whether adaptation is frozen (disarmed or on the ground) and the gripper channel.
Positions are zup (m) relative to the origin of the sim; yaw zup (rad).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from fcu.vehicle.config import CommanderConfig
from fcu.vehicle.failsafe import FailsafeReason, LinkTimer
from fcu.vehicle.failsafe_handler import FailsafeHandler
from fcu.vehicle.geofence import LIMITS_TEXT, outside_fence, reachable
from fcu.vehicle.land_detector import LandDetector
from fcu.vehicle.manual import StickInput, Sticks
from fcu.vehicle.manual_modes import ManualModes
from fcu.vehicle.mission import LAND_BELOW_M, MissionItem, MissionRunner
from fcu.vehicle.modes import GROUND_STATES, MANUAL_MODES, REFUSED, Mode
from fcu.vehicle.navigator import Navigator
from fcu.vehicle.offboard import OffboardInput
from fcu.vehicle.results import Result
from fcu.vehicle.setpoints import VelocityFollower
from fcu.vehicle.sysid import SysIdRequest, SysIdRequests

Vec3 = tuple[float, float, float]

TAKEOFF_ALT_RANGE_M = (0.5, 120.0)


class Commander(Navigator):
    """The vehicle flown from the ground: modes, commands, mission, failsafes and landing on
    top of the Navigator's setpoints (same parameters)."""

    def __init__(self, cfg: CommanderConfig | None = None, ground_z_m: float = 0.0,
                 log: Callable[[str], None] | None = None) -> None:
        super().__init__(cfg, ground_z_m, log)
        self.offboard = OffboardInput()  # the last offboard setpoint
        self.gcs_heard = LinkTimer()  # the last ground-station heartbeat
        self._armed_mode: Mode | None = None  # OFFBOARD selected disarmed, flown on arming
        self._mission = MissionRunner()
        self._land = LandDetector(self.cfg)
        self._failsafes = FailsafeHandler(self.cfg)
        self._manual = ManualModes()
        self._sysid = SysIdRequests()
        self.sweeps_supported = True  # the vehicle tick says whether its FlightCore takes sweeps

    # -- state others read or set ------------------------------------------------------
    @property
    def mission(self) -> list[MissionItem]:
        return self._mission.items

    @mission.setter
    def mission(self, items: list[MissionItem]) -> None:
        self._mission.items = items

    @property
    def mission_runner(self) -> MissionRunner:
        """The mission's runner (read-only use: the last item reached, finished)."""
        return self._mission

    @property
    def current(self) -> int:
        """The current mission item's index."""
        return self._mission.current

    @current.setter
    def current(self, seq: int) -> None:
        self._mission.current = seq

    @property
    def failsafe(self) -> FailsafeReason | None:
        """Why a failsafe is active (its value is the text: "ground link lost", "geofence")."""
        return self._failsafes.reason

    @property
    def fence_breaches(self) -> int:
        return self._failsafes.fence_breaches

    @property
    def sticks(self) -> StickInput:
        """The last MANUAL_CONTROL (sticks, source, when)."""
        return self._manual.sticks

    # -- outputs to the shell --------------------------------------------------------
    @property
    def landed(self) -> bool:
        return self._land.landed

    def landed_for_s(self) -> float:
        """How long the land detector has said landed (s; 0 in the air)."""
        return self._land.landed_for_s(self.t_s)

    @property
    def ready_to_arm(self) -> bool:
        """The pre-arm check: a vehicle state to fly on (the sim's, or the estimator's once it
        has initialised). Before the first one the land detector has not run either; PX4
        refuses arming likewise until its estimator has a position."""
        return self.state is not None

    @property
    def adaptation_frozen(self) -> bool:
        return not self.armed or self.landed

    def motor_override(self) -> tuple[float, float, float, float] | None:
        """Per-motor thrust (N) in place of the controller's: off disarmed, idle on the
        ground; None in flight."""
        if not self.armed:
            return (0.0, 0.0, 0.0, 0.0)
        if self.mode in (Mode.IDLE, Mode.LANDED):
            return (self.cfg.idle_thrust_n,) * 4
        return None

    # -- the tick ------------------------------------------------------------------------
    def update(self, state, t_s: float, wall_s: float | None = None) -> None:
        """Before each control step: landed detection, failsafes, arrivals, timeouts.

        Parameters
        ----------
        state : VehicleState
            The vehicle's state (zup).
        t_s : float
            Sim time (s).
        wall_s : float or None
            The runner's wall clock (s, any origin), for the ground-link timeouts; None in
            process, where sim time alone counts.
        """
        self.t_s, self.wall_s, self.state = t_s, wall_s, state
        seg = self.segment
        self._land.cfg = self.cfg
        climbing_modes = (Mode.TAKEOFF, Mode.MISSION, Mode.OFFBOARD, *MANUAL_MODES)
        climb_to = seg.p1[2] if seg is not None and self.mode in climbing_modes else None
        self._land.update(t_s, state.pos_zup_m[2], state.vel_zup_mps[2], self.ground_z_m, climb_to)
        self._failsafes.check(self, state, t_s)
        if self._pending is not None and self.segment.done(t_s):
            self.fly_to(*self._pending)
        handler = _MODE_HANDLERS.get(self.mode)
        if handler is not None:
            handler(self, state, t_s)
        self._sysid.on_tick(self)

    def _arrived(self, state, t_s: float) -> bool:
        seg = self.segment
        return seg is not None and seg.done(t_s) and math.dist(state.pos_zup_m, seg.p1) < self.cfg.acceptance_m

    def _on_takeoff(self, state, t_s: float) -> None:
        if self._arrived(state, t_s):
            self.hold_here()
            self.set_mode(Mode.HOLD)

    def _on_rtl(self, state, t_s: float) -> None:
        if self._arrived(state, t_s):
            self.descend(nav_state=Mode.RTL, why="RTL descent")  # PX4 stays in AUTO.RTL

    def _on_land(self, state, t_s: float) -> None:
        if self.landed and self._land.landed_for_s(t_s) > self.cfg.land_confirm_s:
            self.set_mode(Mode.LANDED)
            self._mission.on_landed(self)

    def _on_landed(self, state, t_s: float) -> None:
        if self._manual.on_ground(self):
            return
        if t_s - self._mode_since_s > self.cfg.disarm_after_land_s:
            self.text("landed: auto-disarm")
            self._disarm()

    def _on_idle(self, state, t_s: float) -> None:
        if self._manual.on_ground(self):
            return
        if t_s - self._mode_since_s > self.cfg.disarm_idle_s:
            self.text("no takeoff: auto-disarm")
            self._disarm()

    def _on_offboard(self, state, t_s: float) -> None:
        if self.offboard.lost(t_s, self.wall_s, self.cfg.offboard_timeout_s):
            self.text("offboard setpoints lost: hold")
            if self.landed:  # still on the ground: back to idle, as armed, in AUTO.LOITER
                self.hold_here()
                self.set_mode(Mode.IDLE, nav_state=Mode.HOLD)
            else:
                self.hold()

    def _on_manual(self, state, t_s: float) -> None:
        self._manual.on_tick(self, state, t_s)

    def _on_mission(self, state, t_s: float) -> None:
        self._mission.on_tick(self, t_s, self._arrived(state, t_s))

    # -- failsafes ------------------------------------------------------------------------
    def gcs_heartbeat(self, t_s: float, wall_s: float | None = None) -> None:
        """A ground station's heartbeat arrived (at sim time t_s, wall clock wall_s)."""
        self.gcs_heard.heard(t_s, wall_s)
        self._failsafes.heartbeat(self, t_s)

    def outside_fence(self, p: Vec3, margin_m: float = 0.0) -> bool:
        """True if p (zup, m) is outside the geofence shrunk by margin_m (m)."""
        return outside_fence(self.cfg, self.home_zup_m, p, margin_m)

    def reachable(self, p: Vec3) -> bool:
        """True if p (zup, m) is within MAX_RANGE_M and ALT_RANGE_M of home."""
        return reachable(self.home_zup_m, p)

    # -- commands --------------------------------------------------------------------------
    def arm(self, arm: bool, force: bool = False) -> Result:
        if arm:
            if self.armed:
                return Result.ACCEPTED
            if not self.ready_to_arm:  # even forced: there is nothing to fly on
                self.text("Arming denied: no vehicle state yet (sim not stepping, or estimator not initialised)")
                return Result.TEMPORARILY_REJECTED
            if not self.landed and not force:
                return Result.TEMPORARILY_REJECTED
            self.armed = True
            if self.state is not None:
                self.home_zup_m = self.state.pos_zup_m
            self.hold_here()
            self.set_mode(Mode.IDLE)
            pending, self._armed_mode = self._armed_mode, None
            if pending == Mode.OFFBOARD:
                self.start_offboard()
            return Result.ACCEPTED
        if not self.armed:
            return Result.ACCEPTED
        if not self.landed and not force:
            self.text("disarm refused: in the air")
            return Result.DENIED
        self._disarm()
        return Result.ACCEPTED

    def takeoff(self, alt_rel_m: float | None = None) -> Result:
        """Climb to alt_rel_m above the ground (m; None or NaN: MIS_TAKEOFF_ALT)."""
        if not self.armed:
            return Result.DENIED
        if self.mode not in (Mode.IDLE, Mode.LANDED, Mode.HOLD):
            return Result.TEMPORARILY_REJECTED
        alt = alt_rel_m if alt_rel_m is not None and math.isfinite(alt_rel_m) else self.cfg.takeoff_alt_m
        lo, hi = TAKEOFF_ALT_RANGE_M
        if not lo <= alt <= hi:
            self.text(f"takeoff altitude {alt:g} m out of [{lo:g}, {hi:g}]")
            return Result.DENIED
        p, _ = self.setpoint_now()
        if self.outside_fence((p[0], p[1], self.ground_z_m + alt)):
            self.text("takeoff refused: above the geofence")
            return Result.DENIED
        self.fly_to((p[0], p[1], self.ground_z_m + alt), speed=self.climb_mps)
        self.set_mode(Mode.TAKEOFF)
        return Result.ACCEPTED

    def start_sysid(self, axes: tuple[str, ...] | None = None) -> Result:
        """System-identification sweeps on ``axes`` in turn (None: the configured axis,
        QS_SID_AXIS), shaped by the QS_SID_* parameters; armed and in the air only."""
        return self._sysid.start(self, axes, self.sweeps_supported)

    def stop_sysid(self) -> Result:
        return self._sysid.stop(self)

    @property
    def sysid_active(self) -> bool:
        """Sweeps were started and have not finished or been stopped."""
        return self._sysid.active

    def take_sysid_request(self) -> SysIdRequest | None:
        """The sweep request for the vehicle tick to hand to FlightCore (once), or None."""
        return self._sysid.take()

    def sysid_finished(self) -> None:
        """The vehicle tick saw the last sweep end."""
        self._sysid.finished(self)

    def land(self) -> Result:
        if not self.armed or self.landed:
            return Result.DENIED
        self.descend()
        return Result.ACCEPTED

    def descend(self, nav_state: Mode | None = None, why: str | None = None) -> None:
        """Down where the setpoint is, at the landing speed: the LAND phase (of AUTO.LAND, or
        of ``nav_state``: an RTL's descent)."""
        p, _ = self.setpoint_now()
        self.fly_to((p[0], p[1], self.ground_z_m - LAND_BELOW_M), speed=self.land_mps)
        self.set_mode(Mode.LAND, nav_state=nav_state, why=why)

    def rtl(self) -> Result:
        if not self.armed or self.landed:
            return Result.DENIED
        h = self.home_zup_m
        p, _ = self.setpoint_now()
        self.fly_to((h[0], h[1], max(p[2], self.ground_z_m + self.cfg.rtl_alt_m)))
        self.set_mode(Mode.RTL)
        return Result.ACCEPTED

    def hold(self) -> Result:
        """HOLD (AUTO.LOITER); on the ground (disarmed or armed) accepted, as PX4: it stays
        there, in AUTO.LOITER."""
        self._armed_mode = None
        if not self.armed or self.landed:
            if self.mode in (Mode.OFFBOARD, *MANUAL_MODES):
                self.hold_here()
                self.set_mode(Mode.IDLE, nav_state=Mode.HOLD)
            elif self.mode in GROUND_STATES:
                self.set_mode(self.mode, nav_state=Mode.HOLD)
            return Result.ACCEPTED
        self.hold_here()
        self.set_mode(Mode.HOLD)
        return Result.ACCEPTED

    def goto(self, target: Vec3, yaw: float | None = None, speed: float | None = None) -> Result:
        """Fly to target (zup, m), facing yaw (zup, rad) at the end, at speed (m/s)."""
        if not self.armed or self.landed:
            return Result.DENIED
        if not self.reachable(target):
            self.text(f"goto refused: {LIMITS_TEXT}")
            return Result.DENIED
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            speed = None
        if self.outside_fence(target):
            self.text("goto refused: outside the geofence")
            return Result.DENIED
        self.fly_to(target, yaw, speed)
        self.set_mode(Mode.HOLD)
        return Result.ACCEPTED

    def start_mission(self, first: int | None = None) -> Result:
        """AUTO.MISSION from item ``first`` (None: the current one; past the end: 0)."""
        return self._mission.start(self, first)

    def set_current(self, seq: int) -> bool:
        """Make mission item seq current; False if out of range."""
        return self._mission.set_current(self, seq)

    def set_gripper(self, grab: bool) -> Result:
        self.gripper = 1.0 if grab else -1.0
        self.text(f"gripper: {'grab' if grab else 'release'}")
        return Result.ACCEPTED

    def offboard_setpoint(self, pos_zup_m: Vec3, yaw: float | None, wall_s: float | None = None) -> bool:
        """False (and ignored) for a target beyond MAX_RANGE_M / ALT_RANGE_M from home.
        ``wall_s``: the wall clock when it arrived (None: sim time alone)."""
        if not self.reachable(pos_zup_m):
            return False
        self.offboard.position(pos_zup_m, yaw, self.t_s, wall_s)
        if self.mode == Mode.OFFBOARD:
            self._follow_offboard()
        return True

    def offboard_velocity(self, vel_zup_mps: Vec3, yaw: float | None, wall_s: float | None = None) -> None:
        """A velocity setpoint (m/s, zup), capped at the speed and climb limits."""
        self.offboard.velocity(vel_zup_mps, yaw, self.t_s, wall_s, self.speed_mps, self.climb_mps)
        if self.mode == Mode.OFFBOARD:
            self._follow_offboard()

    def _follow_offboard(self) -> None:
        """A new segment only when the target moves (re-planning each setpoint of a stream
        would restart from rest every time and never arrive); a velocity target steers the
        VelocityFollower, started from the setpoint's own state."""
        kind, target, yaw = self.offboard.target
        if kind == "vel":
            if not isinstance(self.segment, VelocityFollower):
                self._pending = None
                self.segment = VelocityFollower(self.setpoint_state(), self.t_s)
            self.segment.command(target, yaw)
            return
        goal = self._pending[0] if self._pending is not None else self.segment.p1 if self.segment else None
        if goal is None or math.dist(goal, target) > 0.02:
            self.fly_to(target, yaw)

    def start_offboard(self) -> Result:
        """OFFBOARD once setpoints stream (COM_OF_LOSS_T), as PX4: in the air, armed on the
        ground (the setpoints then take it off), or disarmed (flown on arming)."""
        if self.offboard.lost(self.t_s, self.wall_s, self.cfg.offboard_timeout_s):
            self.text("offboard refused: no recent setpoints")
            return Result.TEMPORARILY_REJECTED
        if not self.armed:
            self._armed_mode = Mode.OFFBOARD
            self.text("offboard selected: flown on arming")
            self.set_mode(self.mode, nav_state=Mode.OFFBOARD)
            return Result.ACCEPTED
        self.set_mode(Mode.OFFBOARD)
        self.hold_here()
        self._follow_offboard()
        return Result.ACCEPTED

    # -- mode selection (every mode request: DO_SET_MODE, SET_MODE, scripts) -------------
    def select_mode(self, mode: Mode) -> Result:
        """The one way a mode is asked for; REFUSED modes are DENIED with a text saying why."""
        mode = Mode(mode)
        if mode in REFUSED:
            self.text(REFUSED[mode])
            return Result.DENIED
        if mode in MANUAL_MODES:
            return self.start_manual(mode)
        action = {Mode.HOLD: self.hold, Mode.MISSION: self.start_mission, Mode.RTL: self.rtl, Mode.LAND: self.land,
                  Mode.TAKEOFF: self.takeoff, Mode.OFFBOARD: self.start_offboard}.get(mode)
        if action is None:  # DISARMED, IDLE, LANDED are states, not requests
            return Result.DENIED
        return action()

    def start_manual(self, mode: Mode) -> Result:
        """POSCTL or ALTCTL, flown from MANUAL_CONTROL (manual_modes): with sticks heard
        within COM_RC_LOSS_T; disarmed, on the ground (the throttle takes off) or in the air."""
        result = self._manual.select(self, mode)
        if result == Result.ACCEPTED:
            self._armed_mode = None  # no longer OFFBOARD on arming
        return result

    def manual_control(self, sticks: Sticks, source: tuple[int, int], wall_s: float | None = None) -> bool:
        """A MANUAL_CONTROL from ``source`` (sysid, compid); False (with a text, once per
        source) if COM_RC_IN_MODE does not take it."""
        return self._manual.accept(self, sticks, source, wall_s)

    def land_start(self) -> Result:
        """MAV_CMD_DO_LAND_START (mission.MissionRunner.land_start)."""
        return self._mission.land_start(self)


_MODE_HANDLERS: dict[Mode, Callable[[Commander, object, float], None]] = {
    Mode.TAKEOFF: Commander._on_takeoff,
    Mode.RTL: Commander._on_rtl,
    Mode.LAND: Commander._on_land,
    Mode.LANDED: Commander._on_landed,
    Mode.IDLE: Commander._on_idle,
    Mode.OFFBOARD: Commander._on_offboard,
    Mode.MISSION: Commander._on_mission,
    Mode.POSCTL: Commander._on_manual,
    Mode.ALTCTL: Commander._on_manual,
}
