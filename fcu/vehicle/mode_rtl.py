"""AUTO.RTL (as PX4's ``navigator/rtl.h``, much reduced): back to home at RTL_RETURN_ALT above
the ground (or higher, if it is higher already), then land there, still reported as AUTO.RTL
through the descent and touchdown."""

from __future__ import annotations

from fcu.vehicle.flight_mode import ModeVehicle
from fcu.vehicle.mode_land import descend
from fcu.vehicle.modes import Mode
from fcu.vehicle.results import Result


class RtlMode:
    """RTL: the return leg; its descent is the LAND phase (mode_land)."""

    def on_enter(self, v: ModeVehicle) -> Result:
        """Fly home at max(the setpoint's height, RTL_RETURN_ALT above the ground); in the air only."""
        if not v.armed or v.landed:
            return Result.DENIED
        h, nav = v.home_zup_m, v.navigator
        p, _ = nav.setpoint_now()
        nav.fly_to((h[0], h[1], max(p[2], v.ground_z_m + v.cfg.rtl_alt_m)))
        v.set_mode(Mode.RTL)
        return Result.ACCEPTED

    def on_tick(self, v: ModeVehicle, state, t_s: float) -> None:
        """Home: descend there (the LAND phase, reported as RTL, as PX4 stays in AUTO.RTL)."""
        if v.navigator.arrived(state, t_s):
            descend(v, nav_state=Mode.RTL, why="RTL descent")
