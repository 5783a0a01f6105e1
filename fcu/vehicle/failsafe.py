"""The failsafes, decided by a pure function of time and flags (as PX4's
``commander/failsafe/framework.h``); the Commander applies the action.

Two conditions latch here: the ground link lost (the Commander's LinkTimer decides silence
on both clocks) and the geofence breached or ahead. A third does not latch: the horizontal
position lost (the estimator past EKF2_NOAID_TOUT of dead reckoning), which PX4 handles as a
mode fallback (failsafe.cpp checkModeFallback, framework.cpp's fallthrough Hold -> RTL ->
Land -> Descend: none of them can fly without a position): DESCEND while it lasts, in every
mode but ALTCTL (which needs none), cleared the moment the position is valid again, when the
vehicle goes back to what it was doing (the user's intended mode). Each selects an action; the one with
the highest precedence wins (``Action`` is ordered). The datalink loss holds first, then
after COM_FAIL_ACT_T takes NAV_DLL_ACT; it clears when the link is heard again. The fence
takes GF_ACTION while latched and clears once the vehicle is back inside by
FENCE_CLEAR_M. Neither acts on the ground, and the fence is not checked while returning
or landing (the way home may cross it).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, StrEnum

from fcu.vehicle.commander_config import CommanderConfig, FenceAction, LinkLossAction
from fcu.vehicle.modes import Mode

FENCE_CLEAR_M = 0.25  # a latched fence breach clears this far inside (hysteresis)


class Action(IntEnum):
    """A failsafe action, ordered by precedence: the larger wins."""

    NONE = 0
    WARN = 1
    HOLD = 2
    RTL = 3
    LAND = 4
    DESCEND = 5  # down at the landing speed without a horizontal position (PX4's Descend)
    TERMINATE = 6


class FailsafeReason(StrEnum):
    """Why a failsafe is active; the values are the texts the ground link reports."""

    GCS_LINK_LOST = "ground link lost"
    GEOFENCE = "geofence"
    POSITION_LOST = "position lost"


# the configured actions (NAV_DLL_ACT, GF_ACTION) as the failsafe's
_DL_ACTION = {LinkLossAction.OFF: Action.NONE, LinkLossAction.HOLD: Action.HOLD, LinkLossAction.RTL: Action.RTL,
              LinkLossAction.LAND: Action.LAND}
_FENCE_ACTION = {FenceAction.NONE: Action.NONE, FenceAction.WARN: Action.WARN, FenceAction.HOLD: Action.HOLD,
                 FenceAction.RTL: Action.RTL, FenceAction.TERMINATE: Action.TERMINATE, FenceAction.LAND: Action.LAND}


@dataclass
class LinkTimer:
    """When a ground link was last heard, on both clocks (DESIGN 5): ground stations send on
    wall time while the vehicle may run at any speed, so a link is silent only once the
    timeout has passed in sim time *and* in wall time; speed-up or slow-down never fakes a
    loss. Runners without a wall clock (in process) pass ``wall_s = None``: sim time alone."""

    sim_s: float | None = None
    wall_s: float | None = None

    def heard(self, sim_s: float, wall_s: float | None) -> None:
        """The link was heard at sim time sim_s (s) and wall clock wall_s (s, any origin)."""
        self.sim_s, self.wall_s = sim_s, wall_s

    def silent(self, sim_s: float, wall_s: float | None, timeout_s: float) -> bool:
        """True if never heard, or heard more than timeout_s ago on both clocks."""
        if self.sim_s is None:
            return True
        if sim_s - self.sim_s <= timeout_s:
            return False
        return wall_s is None or self.wall_s is None or wall_s - self.wall_s > timeout_s


@dataclass(frozen=True, slots=True)
class FailsafeFlags:
    """What the failsafes look at, decided by the Commander each tick.

    Attributes
    ----------
    in_air : bool
        Armed, not landed, and in a flying mode.
    mode : Mode
        The Commander's mode.
    gcs_link_lost : bool
        A ground station was heard once and has been silent longer than COM_DL_LOSS_T (on
        both clocks).
    fence_enabled : bool
        A fence radius or ceiling is set.
    fence_breached : bool
        The vehicle is outside the fence.
    fence_ahead : bool
        Braking now would only stop outside the fence (GF_PREDICT).
    fence_clear : bool
        The vehicle is at least FENCE_CLEAR_M inside the fence.
    position_lost : bool
        The estimator's horizontal position is not valid (dead reckoning past its timeout).
    """

    in_air: bool = False
    mode: Mode = Mode.DISARMED
    gcs_link_lost: bool = False
    fence_enabled: bool = False
    fence_breached: bool = False
    fence_ahead: bool = False
    fence_clear: bool = True
    position_lost: bool = False


def fence_checked(flags: FailsafeFlags, cfg: CommanderConfig) -> bool:
    """Whether the fence is checked now: set, with an action, in the air, and neither
    returning nor landing. The Commander computes the fence flags only then."""
    return (flags.fence_enabled and cfg.fence_action != FenceAction.NONE and flags.in_air
            and flags.mode not in (Mode.RTL, Mode.LAND))


class Failsafe:
    """The failsafe state machine (sans I/O, on sim time).

    Parameters
    ----------
    cfg : CommanderConfig
        Reads dl_action (NAV_DLL_ACT), failsafe_act_s (COM_FAIL_ACT_T) and fence_action
        (GF_ACTION); the Commander assigns its current config before each update.
    """

    def __init__(self, cfg: CommanderConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else CommanderConfig()
        self.link_lost_s: float | None = None  # when the ground link loss was declared
        self._link_act_s: float | None = None  # when its hold gives way to NAV_DLL_ACT
        self.fence_s: float | None = None  # when the fence breach latched
        self.action = Action.NONE  # the last update's
        self.reason: FailsafeReason | None = None  # the last update's

    @property
    def link_lost(self) -> bool:
        return self.link_lost_s is not None

    @property
    def fence_latched(self) -> bool:
        return self.fence_s is not None

    def update(self, t_s: float, flags: FailsafeFlags) -> Action:
        """Latch and clear the conditions; the action with the highest precedence.

        Parameters
        ----------
        t_s : float
            Sim time (s).
        flags : FailsafeFlags

        Returns
        -------
        Action
            What the vehicle should be doing now (NONE: no failsafe acts). The caller
            applies it when it changes. ``reason`` says why.
        """
        cfg = self.cfg
        if not flags.gcs_link_lost:
            self.link_lost_s = self._link_act_s = None
        elif self.link_lost_s is None and flags.in_air and cfg.dl_action != LinkLossAction.OFF:
            self.link_lost_s, self._link_act_s = t_s, t_s + cfg.failsafe_act_s
        if fence_checked(flags, cfg):
            if flags.fence_breached or flags.fence_ahead:
                if self.fence_s is None:
                    self.fence_s = t_s
            elif flags.fence_clear:
                self.fence_s = None
        link, fence = self._link_action(t_s, flags), self._fence_action(flags)
        position = (Action.DESCEND if flags.position_lost and flags.in_air and flags.mode != Mode.ALTCTL
                    else Action.NONE)
        # why: of the latched conditions, the one whose action wins (on a tie the later latched)
        latched = []
        if self.link_lost_s is not None:
            latched.append((link, self.link_lost_s, FailsafeReason.GCS_LINK_LOST))
        if self.fence_s is not None:
            latched.append((fence, self.fence_s, FailsafeReason.GEOFENCE))
        if position != Action.NONE:
            latched.append((position, t_s, FailsafeReason.POSITION_LOST))
        self.reason = max(latched)[2] if latched else None
        self.action = max(link, fence, position)
        return self.action

    def _link_action(self, t_s: float, flags: FailsafeFlags) -> Action:
        if self.link_lost_s is None or not flags.in_air:
            return Action.NONE
        return Action.HOLD if t_s < self._link_act_s else _DL_ACTION[self.cfg.dl_action]

    def _fence_action(self, flags: FailsafeFlags) -> Action:
        if self.fence_s is None or not fence_checked(flags, self.cfg):
            return Action.NONE
        return _FENCE_ACTION[self.cfg.fence_action]

    def reset(self) -> None:
        """Forget every latched condition."""
        self.link_lost_s = self._link_act_s = self.fence_s = None
        self.action, self.reason = Action.NONE, None
