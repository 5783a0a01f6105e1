"""AUTO.TAKEOFF (as PX4's ``navigator/takeoff.h``): straight up from where the setpoint is to
MIS_TAKEOFF_ALT above the ground (or the command's altitude) at the climb speed, then HOLD
there. Accepted armed on the ground (IDLE, LANDED) or holding; before the motors may take
off (the spool-up, the ramp: fcu.vehicle.takeoff) its setpoint waits on the ground."""

from __future__ import annotations

import math

from fcu.vehicle.commander_config import TAKEOFF_ALT_RANGE_M
from fcu.vehicle.flight_mode import ModeVehicle
from fcu.vehicle.modes import Mode
from fcu.vehicle.results import Result


class TakeoffMode:
    """TAKEOFF: climb to the take-off altitude, then hold."""

    def on_enter(self, v: ModeVehicle, alt_rel_m: float | None = None) -> Result:
        """Climb to alt_rel_m above the ground (m; None or NaN: MIS_TAKEOFF_ALT), within
        TAKEOFF_ALT_RANGE_M and below the geofence's ceiling."""
        if not v.armed:
            return Result.DENIED
        if v.mode not in (Mode.IDLE, Mode.LANDED, Mode.HOLD):
            return Result.TEMPORARILY_REJECTED
        alt = alt_rel_m if alt_rel_m is not None and math.isfinite(alt_rel_m) else v.cfg.takeoff_alt_m
        lo, hi = TAKEOFF_ALT_RANGE_M
        if not lo <= alt <= hi:
            v.text(f"takeoff altitude {alt:g} m out of [{lo:g}, {hi:g}]")
            return Result.DENIED
        nav = v.navigator
        p, _ = nav.setpoint_now()
        if v.outside_fence((p[0], p[1], v.ground_z_m + alt)):
            v.text("takeoff refused: above the geofence")
            return Result.DENIED
        nav.fly_to((p[0], p[1], v.ground_z_m + alt), speed=nav.climb_mps)
        v.set_mode(Mode.TAKEOFF)
        return Result.ACCEPTED

    def on_tick(self, v: ModeVehicle, state, t_s: float) -> None:
        """Arrived at the take-off altitude: hold there."""
        if v.navigator.arrived(state, t_s):
            v.navigator.hold_here()
            v.set_mode(Mode.HOLD)
