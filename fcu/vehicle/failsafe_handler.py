"""The failsafes wired to the vehicle (as PX4's commander/failsafe/FailsafeHandler around its
pure framework): each tick it gathers the flags (in air, mode, ground link, geofence ahead or
breached), runs the pure ``Failsafe`` and applies its action when it changes. Sans I/O, on
sim time; it drives the Commander through ``FailsafeVehicle``.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

from fcu.vehicle.commander_config import CommanderConfig
from fcu.vehicle.failsafe import (
    FENCE_CLEAR_M,
    Action,
    Failsafe,
    FailsafeFlags,
    FailsafeReason,
    LinkTimer,
    fence_checked,
)
from fcu.vehicle.geofence import fence_enabled, pull_inside
from fcu.vehicle.modes import GROUND_STATES, Mode
from fcu.vehicle.navigator import Navigator
from fcu.vehicle.results import Result
from fcu.vehicle.setpoints import Setpoint, far_stop_point, stop_segment

Vec3 = tuple[float, float, float]


class FailsafeVehicle(Protocol):
    """What the failsafe handler needs of the vehicle (the Commander)."""

    cfg: CommanderConfig
    mode: Mode
    armed: bool
    wall_s: float | None
    navigator: Navigator
    gcs_heard: LinkTimer
    position_valid: bool

    @property
    def t_s(self) -> float: ...

    @property
    def home_zup_m(self) -> Vec3: ...

    @property
    def landed(self) -> bool: ...

    def outside_fence(self, p: Vec3, margin_m: float = 0.0) -> bool: ...

    def set_mode(self, mode: Mode, nav_state: Mode | None = None, why: str | None = None) -> None: ...

    def text(self, text: str) -> None: ...

    def disarm(self) -> None: ...

    def hold(self) -> Result: ...

    def rtl(self) -> Result: ...

    def land(self) -> Result: ...

    def descend_blind(self) -> None: ...

    def resume_intended(self) -> None: ...


class FailsafeHandler:
    """The pure Failsafe, its last flags and action, and the fence's planned stop."""

    def __init__(self, cfg: CommanderConfig) -> None:
        self.fence_breaches = 0
        self._failsafe = Failsafe(cfg)
        self._flags = FailsafeFlags()
        self._applied = Action.NONE
        self._fence_stop: tuple[Setpoint | None, Vec3] | None = None  # this tick's (stop segment, stop point)

    @property
    def reason(self) -> FailsafeReason | None:
        return self._failsafe.reason

    def heartbeat(self, v: FailsafeVehicle, t_s: float) -> None:
        """A ground heartbeat arrived: a lost link regained is said now, not at the next tick."""
        if self._failsafe.link_lost:
            self._run(v, t_s, dataclasses.replace(self._flags, gcs_link_lost=False))

    def check(self, v: FailsafeVehicle, state, t_s: float) -> None:
        """One tick: the flags now, the failsafe's action applied if it changed."""
        cfg = v.cfg
        in_air = v.armed and not v.landed and v.mode not in GROUND_STATES
        flags = FailsafeFlags(
            in_air=in_air, mode=v.mode, fence_enabled=fence_enabled(cfg),
            gcs_link_lost=v.gcs_heard.sim_s is not None and v.gcs_heard.silent(t_s, v.wall_s, cfg.dl_loss_s),
            position_lost=not v.position_valid)
        if fence_checked(flags, cfg):
            flags = dataclasses.replace(flags, **self._fence_flags(v, state))
        self._run(v, t_s, flags)

    def _fence_flags(self, v: FailsafeVehicle, state) -> dict[str, bool]:
        """Predictive, as PX4's GF_PREDICT: a breach is ahead when braking now would only
        stop outside; near the fence the stop is planned exactly (and kept, for the hold)."""
        nav = v.navigator
        now = nav.setpoint_state()
        hold = None
        if v.outside_fence(far_stop_point(now, v.cfg.accel_mps2)):
            hold = stop_segment(now, v.t_s, nav.limits())
        stop = hold.p1 if hold is not None else state.pos_zup_m
        self._fence_stop = (hold, stop)
        breached = v.outside_fence(state.pos_zup_m)
        return {"fence_breached": breached, "fence_ahead": not breached and v.outside_fence(stop),
                "fence_clear": not v.outside_fence(state.pos_zup_m, margin_m=FENCE_CLEAR_M)}

    def _run(self, v: FailsafeVehicle, t_s: float, flags: FailsafeFlags) -> None:
        """The failsafe's action, applied when it changes (or when the fence newly latches)."""
        cfg, fs = v.cfg, self._failsafe
        fs.cfg = cfg
        was_link, was_fence = fs.link_lost, fs.fence_latched
        action = fs.update(t_s, flags)
        self._flags = flags
        if fs.link_lost and not was_link:
            v.text(f"ground link lost ({cfg.dl_loss_s:g} s): hold, then {cfg.dl_action}")
        elif was_link and not fs.link_lost:
            v.text("ground link regained")
        new_fence = fs.fence_latched and not was_fence
        if new_fence:
            self.fence_breaches += 1
            v.text(f"geofence: {'breached' if flags.fence_breached else 'ahead'}, {cfg.fence_action}")
        if action != self._applied or (new_fence and fs.reason == FailsafeReason.GEOFENCE):
            if self._applied == Action.DESCEND and action == Action.NONE:
                v.resume_intended()  # the position is back: what the vehicle was doing
            else:
                self._apply(v, action, fs.reason)
        self._applied = action

    def _apply(self, v: FailsafeVehicle, action: Action, reason: FailsafeReason | None) -> None:
        if action == Action.TERMINATE:
            v.text("flight termination: motors off")
            v.disarm()
        elif reason == FailsafeReason.GEOFENCE and action == Action.HOLD:
            nav = v.navigator
            hold, stop = self._fence_stop or (None, nav.setpoint_now()[0])
            nav.segment = hold if hold is not None else stop_segment(nav.setpoint_state(), v.t_s,
                                                                    nav.limits())  # stops at the fence ...
            nav.pending = (pull_inside(v.cfg, v.home_zup_m, stop, 0.5), None, None)  # ... settles inside
            v.set_mode(Mode.HOLD)
        elif reason == FailsafeReason.GCS_LINK_LOST and v.mode in (Mode.RTL, Mode.LAND):
            pass  # already on the way down
        elif action == Action.HOLD:
            v.hold()
        elif action == Action.RTL:
            v.rtl()
        elif action == Action.LAND:
            v.land()
        elif action == Action.DESCEND:
            v.descend_blind()
