"""AUTO.LAND (as PX4's ``navigator/land.h``): down where the setpoint is at the landing speed
(MPC_LAND_SPEED) until the land detector has said landed for LAND_CONFIRM, then LANDED (the
auto-disarm follows, mode_ground). The descent (``descend``) is also the LAND phase of an RTL,
of a mission's land item and of the blind descent without a position (PX4's Descend)."""

from __future__ import annotations

from fcu.vehicle.flight_mode import ModeVehicle
from fcu.vehicle.modes import GROUND_STATES, Mode
from fcu.vehicle.results import Result

LAND_BELOW_M = 0.3  # a landing aims this far below the ground: it ends on the ground, not above it


def descend(v: ModeVehicle, nav_state: Mode | None = None, why: str | None = None) -> None:
    """Down where the setpoint is, at the landing speed: the LAND phase (of AUTO.LAND, or of
    ``nav_state``: an RTL's descent), ``why`` for the log."""
    nav = v.navigator
    p, _ = nav.setpoint_now()
    nav.fly_to((p[0], p[1], v.ground_z_m - LAND_BELOW_M), speed=nav.land_mps)
    v.set_mode(Mode.LAND, nav_state=nav_state, why=why)


class LandMode:
    """LAND: the descent and the touchdown.

    Parameters
    ----------
    mission : MissionMode
        Told of the touchdown (``on_landed``): a mission's land or RTL item is then reached.
    """

    def __init__(self, mission) -> None:
        self._mission = mission

    def on_enter(self, v: ModeVehicle) -> Result:
        """Land where it is. On the ground and armed, accepted as PX4 does: idle or landed
        already, nothing changes (its auto-disarm follows); in a flying mode that ended on
        the ground (a hold the blind descent brought down) it lands there, and the land
        detector's LANDED and auto-disarm follow."""
        if not v.armed:
            return Result.DENIED
        if v.landed and v.mode in GROUND_STATES:
            return Result.ACCEPTED
        descend(v)
        return Result.ACCEPTED

    def on_tick(self, v: ModeVehicle, state, t_s: float) -> None:
        """On the ground for LAND_CONFIRM (cfg.land_confirm_s): LANDED."""
        if v.landed and v.landed_for_s() > v.cfg.land_confirm_s:
            v.set_mode(Mode.LANDED)
            self._mission.on_landed(v)
