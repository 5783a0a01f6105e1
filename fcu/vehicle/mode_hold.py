"""HOLD, PX4's AUTO.LOITER (as ``navigator/loiter.h``): come to rest where the setpoint is and
stay; a reposition (DO_REPOSITION, a goto) flies to a point and holds there, as PX4's
Loiter::reposition. On the ground (disarmed, or armed and landed) it is accepted and stays
there, reported as AUTO.LOITER."""

from __future__ import annotations

import math

from fcu.vehicle.flight_mode import ModeVehicle
from fcu.vehicle.geofence import LIMITS_TEXT
from fcu.vehicle.modes import GROUND_STATES, MANUAL_MODES, Mode
from fcu.vehicle.results import Result

Vec3 = tuple[float, float, float]


class HoldMode:
    """HOLD: at rest where the setpoint stopped, or where a reposition took it."""

    def on_enter(self, v: ModeVehicle) -> Result:
        """Hold here. On the ground a mode that would leave it (OFFBOARD, the sticks, a
        take-off waiting for the motors) goes back to idle; a ground state stays, reporting
        AUTO.LOITER."""
        nav = v.navigator
        if not v.armed or v.landed:
            if v.mode in (Mode.OFFBOARD, *MANUAL_MODES) or nav.takeoff_held:
                nav.hold_here()
                v.set_mode(Mode.IDLE, nav_state=Mode.HOLD)
            elif v.mode in GROUND_STATES:
                v.set_mode(v.mode, nav_state=Mode.HOLD)
            return Result.ACCEPTED
        nav.hold_here()
        v.set_mode(Mode.HOLD)
        return Result.ACCEPTED

    def reposition(self, v: ModeVehicle, target: Vec3, yaw: float | None = None,
                   speed: float | None = None) -> Result:
        """Fly to target (zup, m), facing yaw (zup, rad) at the end, at speed (m/s; not
        finite or not positive: the speed in effect), and hold there; in the air only, and
        within the target limits and the geofence."""
        if not v.armed or v.landed:
            return Result.DENIED
        if not v.reachable(target):
            v.text(f"goto refused: {LIMITS_TEXT}")
            return Result.DENIED
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            speed = None
        if v.outside_fence(target):
            v.text("goto refused: outside the geofence")
            return Result.DENIED
        v.navigator.fly_to(target, yaw, speed)
        v.set_mode(Mode.HOLD)
        return Result.ACCEPTED

    def on_tick(self, v: ModeVehicle, state, t_s: float) -> None:
        """Nothing each tick: the setpoint is at rest (a leg waiting for the brake is the
        navigator's, in every mode)."""
