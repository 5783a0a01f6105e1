"""The Commander: the vehicle's state machine (as PX4's commander: arming, the mode, the
failsafes), composing the navigator whose setpoint FlightCore flies, the land detector, the
failsafe handler, the take-off handling and one object per flight mode (sans I/O, on sim
time).

Phases (``mode``): DISARMED -> (arm) IDLE on the ground -> TAKEOFF -> HOLD, MISSION, OFFBOARD,
POSCTL, ALTCTL, RTL, LAND -> LANDED -> auto-disarm; what it reports (``nav_state``, as PX4's)
is the mode selected, through the phases of that mode (modes.py). Each mode is its own
module (flight_mode.py: ``on_enter`` when a command selects it, ``on_tick`` each tick in it):
mode_takeoff, mode_hold, mode_mission, mode_rtl, mode_land, mode_offboard, mode_manual, and
mode_ground for IDLE and LANDED. Each tick (``update``) the Commander advances the take-off
handling, detects landing, applies the failsafe action (failsafe_handler), and runs the
current mode's ``on_tick``. FlightCore flies ``navigator.sample(t_s)``; the Commander tells
the shell what to send the motors (``motor_override``, ``takeoff_ramp``), whether adaptation
is frozen (disarmed, on or near the ground, not taken off yet) and the gripper channel. As
PX4's TakeoffHandling (fcu.vehicle.takeoff), the motors spool up over COM_SPOOLUP_TIME after
arming and ramp from idle over MPC_TKO_RAMP_T before a take-off's climb: a mode that leaves
the ground (TAKEOFF, MISSION, OFFBOARD, a stick take-off) selected meanwhile is accepted at
once and its setpoint waits on the ground (``takeoff_held``) until then.
Positions are zup (m) relative to the origin of the sim; yaw zup (rad).
"""

from __future__ import annotations

from collections.abc import Callable

from fcu.vehicle.commander_config import CommanderConfig
from fcu.vehicle.failsafe import FailsafeReason, LinkTimer
from fcu.vehicle.failsafe_handler import FailsafeHandler
from fcu.vehicle.flight_mode import FlightMode
from fcu.vehicle.geofence import outside_fence, reachable
from fcu.vehicle.land_detector import LandDetector
from fcu.vehicle.manual import StickInput, Sticks
from fcu.vehicle.mission import MissionItem
from fcu.vehicle.mode_ground import GroundState
from fcu.vehicle.mode_hold import HoldMode
from fcu.vehicle.mode_land import LandMode, descend
from fcu.vehicle.mode_manual import ManualMode
from fcu.vehicle.mode_mission import MissionMode
from fcu.vehicle.mode_offboard import OffboardMode
from fcu.vehicle.mode_rtl import RtlMode
from fcu.vehicle.mode_takeoff import TakeoffMode
from fcu.vehicle.modes import GROUND_STATES, MANUAL_MODES, NOT_KEPT_AFTER_DISARM, REFUSED, Mode
from fcu.vehicle.navigator import Navigator
from fcu.vehicle.results import Result
from fcu.vehicle.sysid import SysIdRequest, SysIdRequests
from fcu.vehicle.takeoff import TakeoffHandling, TakeoffState

Vec3 = tuple[float, float, float]


class Commander:
    """The vehicle flown from the ground: arming, mode selection, failsafes and landing,
    composing the Navigator (``navigator``: the setpoint, the speed limits) and the flight
    modes that tell it where to go.

    Parameters
    ----------
    cfg : CommanderConfig, optional
        Limits, timeouts and failsafe actions; ``cfg`` is replaced whole (never mutated)
        when a parameter changes.
    ground_z_m : float
        Height of the ground (zup, m).
    log : callable, optional
        Called with each text the vehicle reports ("fcu: ...").
    """

    def __init__(self, cfg: CommanderConfig | None = None, ground_z_m: float = 0.0,
                 log: Callable[[str], None] | None = None) -> None:
        self.navigator = Navigator(cfg, ground_z_m)
        self.log = log or (lambda msg: None)
        self.mode = Mode.DISARMED  # the internal phase flown now (LAND also in an RTL, IDLE on the ground)
        self.nav_state = Mode.HOLD  # what PX4 would report (its vehicle_status.nav_state): see set_mode
        self._nav_after_disarm = Mode.HOLD  # what nav_state returns to on disarming (PX4's UserModeIntention)
        self.armed = False
        self.gripper = 0.0  # +1 grab, -1 release, 0 nothing
        self.events: list[tuple[str, object]] = []  # ("reached", seq), ("text", str), ("current", seq)
        self.wall_s: float | None = None  # the wall clock at the last update (None: in process)
        self.mode_since_s = 0.0  # sim time the current mode was entered
        self.gcs_heard = LinkTimer()  # the last ground-station heartbeat
        # the estimator's horizontal position is valid (the vehicle tick sets it each period;
        # the exact state always is): without it the vehicle descends blind (failsafe.py)
        self.position_valid = True
        self.sweeps_supported = True  # the vehicle tick says whether its FlightCore takes sweeps
        self._armed_mode: Mode | None = None  # OFFBOARD selected disarmed, flown on arming
        self._intended: tuple[Mode, Mode] | None = None  # (mode, nav_state) a blind descent interrupted
        self._land_detector = LandDetector(self.cfg)
        self._failsafes = FailsafeHandler(self.cfg)
        self._takeoff_handling = TakeoffHandling()  # the spool-up and take-off ramp (PX4's TakeoffHandling)
        self._sysid = SysIdRequests()
        # the flight modes, one object each (those with an input or a progress keep it)
        self._takeoff_mode, self._hold_mode, self._rtl_mode = TakeoffMode(), HoldMode(), RtlMode()
        self._mission_mode, self._offboard_mode, self._manual_mode = MissionMode(), OffboardMode(), ManualMode()
        self._land_mode = LandMode(self._mission_mode)
        self._modes: dict[Mode, FlightMode] = {
            Mode.TAKEOFF: self._takeoff_mode, Mode.HOLD: self._hold_mode, Mode.MISSION: self._mission_mode,
            Mode.RTL: self._rtl_mode, Mode.LAND: self._land_mode, Mode.OFFBOARD: self._offboard_mode,
            Mode.POSCTL: self._manual_mode, Mode.ALTCTL: self._manual_mode,
            Mode.IDLE: GroundState(Mode.IDLE, self._manual_mode),
            Mode.LANDED: GroundState(Mode.LANDED, self._manual_mode)}

    # -- the vehicle's state, kept by the navigator -----------------------------------------
    @property
    def cfg(self) -> CommanderConfig:
        return self.navigator.cfg

    @cfg.setter
    def cfg(self, cfg: CommanderConfig) -> None:
        """A PARAM_SET's new config, between ticks: the navigator plans with it at once."""
        self.navigator.cfg = cfg

    @property
    def t_s(self) -> float:
        """Sim time of the last update (s)."""
        return self.navigator.t_s

    @property
    def state(self):
        """The vehicle's state at the last update (VehicleState, zup; None before the first)."""
        return self.navigator.state

    @property
    def ground_z_m(self) -> float:
        return self.navigator.ground_z_m

    @property
    def home_zup_m(self) -> Vec3:
        """Where the vehicle armed (zup, m)."""
        return self.navigator.home_zup_m

    @home_zup_m.setter
    def home_zup_m(self, p: Vec3) -> None:
        self.navigator.home_zup_m = p

    @property
    def takeoff_held(self) -> bool:
        """A mode that leaves the ground waits on the ground for the motors."""
        return self.navigator.takeoff_held

    # -- state others read or set ------------------------------------------------------
    @property
    def mission(self) -> list[MissionItem]:
        return self._mission_mode.items

    @mission.setter
    def mission(self, items: list[MissionItem]) -> None:
        self._mission_mode.items = items

    @property
    def mission_runner(self) -> MissionMode:
        """The mission mode (read-only use: the last item reached, finished)."""
        return self._mission_mode

    @property
    def current(self) -> int:
        """The current mission item's index."""
        return self._mission_mode.current

    @current.setter
    def current(self, seq: int) -> None:
        self._mission_mode.current = seq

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
        return self._manual_mode.sticks

    # -- outputs to the shell --------------------------------------------------------
    @property
    def landed(self) -> bool:
        return self._land_detector.landed

    def landed_for_s(self) -> float:
        """How long the land detector has said landed (s; 0 in the air)."""
        return self._land_detector.landed_for_s(self.t_s)

    @property
    def ready_to_arm(self) -> bool:
        """The pre-arm check: a vehicle state to fly on (the sim's, or the estimator's once it
        has initialised). Before the first one the land detector has not run either; PX4
        refuses arming likewise until its estimator has a position."""
        return self.state is not None

    @property
    def takeoff_state(self) -> TakeoffState:
        """Where the spool-up and take-off are (fcu.vehicle.takeoff)."""
        return self._takeoff_handling.state

    def near_ground(self) -> bool:
        """Within the land detector's height band above the ground (cfg.land_alt_max_m)."""
        return self.state is not None and self.state.pos_zup_m[2] < self.ground_z_m + self.cfg.land_alt_max_m

    @property
    def adaptation_frozen(self) -> bool:
        """Disarmed, landed, not taken off yet (spool-up, take-off ramp), or near the ground:
        there the ground may carry part of the weight (the feet touch before the land
        detector has seen the touchdown, and still do as a take-off starts), which the mass
        law would take for a lighter vehicle. PX4's hover-thrust estimator likewise runs only
        once the vehicle has been 1 m up, since "the landed flag of the land detector does
        not guarantee that the vehicle does not touch the ground anymore"."""
        return (not self.armed or self.landed or self._takeoff_handling.state < TakeoffState.FLIGHT
                or self.near_ground())

    def motor_override(self) -> tuple[float, float, float, float] | None:
        """Per-motor thrust (N) in place of the controller's: off disarmed, rising from 0 to
        idle over COM_SPOOLUP_TIME after arming, idle on the ground; None in flight and
        during the take-off ramp (``takeoff_ramp``)."""
        if not self.armed:
            return (0.0, 0.0, 0.0, 0.0)
        st, idle = self._takeoff_handling.state, self.cfg.idle_thrust_n
        if st == TakeoffState.SPOOLUP:
            return (idle * self._takeoff_handling.spoolup_fraction(self.t_s, self.cfg.spoolup_s),) * 4
        if st == TakeoffState.RAMPUP:
            return None
        if st < TakeoffState.FLIGHT or self.mode in (Mode.IDLE, Mode.LANDED):
            return (idle,) * 4
        return None

    def takeoff_ramp(self) -> float | None:
        """During the take-off ramp (MPC_TKO_RAMP_T) the share p in [0, 1) of the flight
        core's motor command above idle the motors get (each idle + p (law - idle)); None
        otherwise."""
        if not self.armed:
            return None
        return self._takeoff_handling.ramp_fraction(self.t_s, self.cfg.takeoff_ramp_s)

    # -- the tick ------------------------------------------------------------------------
    def update(self, state, t_s: float, wall_s: float | None = None) -> None:
        """Before each control step: the take-off handling, landed detection, failsafes, then
        the current mode's tick (arrivals, timeouts).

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
        nav = self.navigator
        nav.update(state, t_s)
        self.wall_s = wall_s
        cfg = self.cfg
        st = self._takeoff_handling.update(t_s, self.armed, self.takeoff_held, self.mode in GROUND_STATES,
                                           cfg.spoolup_s, cfg.takeoff_ramp_s)
        if self.takeoff_held and st == TakeoffState.FLIGHT:
            nav.release_ground_hold(t_s)
        seg = nav.segment
        self._land_detector.cfg = cfg
        climbing_modes = (Mode.TAKEOFF, Mode.MISSION, Mode.OFFBOARD, *MANUAL_MODES)
        climb_to = (seg.p1[2] if seg is not None and self.mode in climbing_modes and not self.takeoff_held
                    else None)
        self._land_detector.update(t_s, state.pos_zup_m[2], state.vel_zup_mps[2], self.ground_z_m, climb_to)
        self._failsafes.check(self, state, t_s)
        if self.takeoff_held:  # waiting on the ground for the motors: only losing the input calls it off
            self._tick_held(state, t_s)
            return
        nav.follow_pending(t_s)
        mode = self._modes.get(self.mode)
        if mode is not None:
            mode.on_tick(self, state, t_s)
        self._sysid.on_tick(self)

    def _tick_held(self, state, t_s: float) -> None:
        """A take-off waiting for the spool-up or the ramp: the offboard stream or the sticks
        lost meanwhile call it off (back to idle on the ground, as when they are lost there)."""
        if self.mode == Mode.OFFBOARD:
            self._offboard_mode.on_tick(self, state, t_s)
        elif self.mode in MANUAL_MODES:
            self._manual_mode.on_held(self, t_s)

    # -- the mode, and what the vehicle reports ---------------------------------------------
    def text(self, text: str) -> None:
        """Report a text (to the log and, as an event, to the ground)."""
        self.log(f"fcu: {text}")
        self.events.append(("text", text))

    def set_mode(self, mode: Mode, nav_state: Mode | None = None, why: str | None = None) -> None:
        """Enter the internal phase ``mode``; the reported ``nav_state`` follows it unless
        told otherwise (a phase of another mode: an RTL's descent, a mission's land item,
        its end) or unless ``mode`` is a ground state (DISARMED, IDLE, LANDED), which PX4
        never reports: it keeps the mode it was in (and on disarming, see ``disarm``).
        Leaving the ground before the motors may take off holds the new mode's setpoint on
        the ground (the navigator's ``hold_on_ground``). The log says the phase, and why."""
        if nav_state is None and mode not in GROUND_STATES:
            nav_state = mode
        nav = self.navigator
        if mode in GROUND_STATES:
            nav.cancel_ground_hold()  # a take-off held on the ground was called off
        elif (self.mode in GROUND_STATES and self.armed and not nav.takeoff_held
              and self._takeoff_handling.state < TakeoffState.FLIGHT):
            nav.hold_on_ground()
        if mode == self.mode and nav_state is not None and nav_state != self.nav_state:
            self.text(f"{nav_state} selected ({mode})")
        if nav_state is not None:
            self.nav_state = nav_state
            if nav_state not in NOT_KEPT_AFTER_DISARM:
                self._nav_after_disarm = nav_state
        if mode != self.mode:
            self.text(f"mode {self.mode} -> {mode}{f' ({why})' if why else ''}")
            self.mode = mode
            self.mode_since_s = self.t_s

    def disarm(self) -> None:
        """Motors off, now (an auto-disarm, a termination); the reported mode goes back to the
        last one not preventing arming (PX4's UserModeIntention::onDisarm): after an RTL or a
        landing, the mode before it."""
        self.armed = False
        self.set_mode(Mode.DISARMED, nav_state=self._nav_after_disarm)

    def select_on_arming(self, mode: Mode) -> None:
        """``mode`` (OFFBOARD) selected disarmed: reported now, flown once armed."""
        self._armed_mode = mode
        self.set_mode(self.mode, nav_state=mode)

    def change_speed(self, speed_type: int, speed_mps: float) -> Result:
        """MAV_CMD_DO_CHANGE_SPEED (the navigator's speed limits, fcu.vehicle.speeds): param1
        0/1 horizontal, 2 climb, 3 descent; param2 m/s, -1 no change, -2 the parameter's."""
        result, text = self.navigator.change_speed(speed_type, speed_mps)
        if text is not None:
            self.text(text)
        return result

    def reset_overrides(self) -> None:
        """Forget DO_CHANGE_SPEED's overrides: the parameters' speeds apply again."""
        self.navigator.reset_overrides()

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

    def descend_blind(self) -> None:
        """The position is lost: down where it is at the landing speed, reported as AUTO.LAND
        (PX4's Descend), remembering what it was doing. It holds the horizontal estimate it
        still has (dead-reckoned: it drifts) while the barometer gives the height."""
        if self._intended is None:
            self._intended = (self.mode, self.nav_state)
        self.text("position lost: descend")
        descend(self, nav_state=Mode.LAND, why="position lost")

    def resume_intended(self) -> None:
        """The position is valid again: back to the mode the blind descent interrupted, as
        PX4's mode fallback ends once the user's intended mode can run (a mission goes on
        from its current item); landed meanwhile, it stays down."""
        intended, self._intended = self._intended, None
        if intended is None or not self.armed or self.landed or self.mode != Mode.LAND:
            return
        mode, nav_state = intended
        self.text(f"position regained: back to {nav_state}")
        if mode == Mode.MISSION:
            self.start_mission()
        elif mode == Mode.RTL or nav_state == Mode.RTL:
            self.rtl()
        elif mode == Mode.LAND:
            self.land()
        elif mode == Mode.OFFBOARD and self.start_offboard() == Result.ACCEPTED:
            pass
        else:
            self.hold()

    # -- commands --------------------------------------------------------------------------
    def arm(self, arm: bool, force: bool = False) -> Result:
        """Arm (on the ground, with a vehicle state: IDLE, home here, an OFFBOARD selected
        disarmed then flown) or disarm (on the ground); ``force`` (a forced arming) skips the
        on-the-ground checks."""
        if arm:
            if self.armed:
                return Result.ACCEPTED
            if not self.ready_to_arm:  # even forced: there is nothing to fly on
                self.text("Arming denied: no vehicle state yet (sim not stepping, or estimator not initialised)")
                return Result.TEMPORARILY_REJECTED
            if not self.landed and not force:
                return Result.TEMPORARILY_REJECTED
            self.armed = True
            self._takeoff_handling.arm(self.t_s)
            if self.state is not None:
                self.home_zup_m = self.state.pos_zup_m
            self.navigator.hold_here()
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
        self.disarm()
        return Result.ACCEPTED

    def takeoff(self, alt_rel_m: float | None = None) -> Result:
        """AUTO.TAKEOFF to alt_rel_m above the ground (m; None or NaN: MIS_TAKEOFF_ALT): mode_takeoff."""
        return self._takeoff_mode.on_enter(self, alt_rel_m)

    def hold(self) -> Result:
        """HOLD (AUTO.LOITER): mode_hold; on the ground (disarmed or armed) accepted, as PX4:
        it stays there, in AUTO.LOITER. No longer OFFBOARD on arming."""
        self._armed_mode = None
        return self._hold_mode.on_enter(self)

    def goto(self, target: Vec3, yaw: float | None = None, speed: float | None = None) -> Result:
        """Fly to target (zup, m), facing yaw (zup, rad) at the end, at speed (m/s), and hold
        there (DO_REPOSITION: mode_hold)."""
        return self._hold_mode.reposition(self, target, yaw, speed)

    def rtl(self) -> Result:
        """AUTO.RTL: home, then land there (mode_rtl)."""
        return self._rtl_mode.on_enter(self)

    def land(self) -> Result:
        """AUTO.LAND where it is (mode_land)."""
        return self._land_mode.on_enter(self)

    def start_mission(self, first: int | None = None) -> Result:
        """AUTO.MISSION from item ``first`` (None: the current one; past the end: 0): mode_mission."""
        return self._mission_mode.on_enter(self, first)

    def set_current(self, seq: int) -> bool:
        """Make mission item seq current; False if out of range."""
        return self._mission_mode.set_current(self, seq)

    def land_start(self) -> Result:
        """MAV_CMD_DO_LAND_START (mode_mission.MissionMode.land_start)."""
        return self._mission_mode.land_start(self)

    def start_offboard(self) -> Result:
        """OFFBOARD once setpoints stream (mode_offboard)."""
        return self._offboard_mode.on_enter(self)

    def offboard_setpoint(self, pos_zup_m: Vec3, yaw: float | None, wall_s: float | None = None) -> bool:
        """An offboard position target (zup, m); False (and ignored) beyond MAX_RANGE_M /
        ALT_RANGE_M from home. ``wall_s``: the wall clock when it arrived (None: sim time alone)."""
        return self._offboard_mode.position(self, pos_zup_m, yaw, wall_s)

    def offboard_velocity(self, vel_zup_mps: Vec3, yaw: float | None, wall_s: float | None = None) -> None:
        """An offboard velocity target (m/s, zup), capped at the speed and climb limits."""
        self._offboard_mode.velocity(self, vel_zup_mps, yaw, wall_s)

    def start_manual(self, mode: Mode) -> Result:
        """POSCTL or ALTCTL, flown from MANUAL_CONTROL (mode_manual): with sticks heard
        within COM_RC_LOSS_T; disarmed, on the ground (the throttle takes off) or in the air."""
        result = self._manual_mode.on_enter(self, mode)
        if result == Result.ACCEPTED:
            self._armed_mode = None  # no longer OFFBOARD on arming
        return result

    def manual_control(self, sticks: Sticks, source: tuple[int, int], wall_s: float | None = None) -> bool:
        """A MANUAL_CONTROL from ``source`` (sysid, compid); False (with a text, once per
        source) if COM_RC_IN_MODE does not take it."""
        return self._manual_mode.accept(self, sticks, source, wall_s)

    def set_gripper(self, grab: bool) -> Result:
        self.gripper = 1.0 if grab else -1.0
        self.text(f"gripper: {'grab' if grab else 'release'}")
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

    # -- system identification (sysid.py) ---------------------------------------------------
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
