"""The ground states IDLE (armed, no take-off yet) and LANDED (touched down): not modes a
ground station selects, and never reported (the heartbeat keeps the mode selected: modes.py
GROUND_STATES), but phases with a tick: the motors at idle until a stick take-off (POSCTL,
ALTCTL: mode_manual) or the auto-disarm, COM_DISARM_LAND after a landing and
``disarm_idle_s`` after arming without a take-off (PX4's COM_DISARM_PRFLT)."""

from __future__ import annotations

from fcu.vehicle.flight_mode import ModeVehicle
from fcu.vehicle.modes import Mode


class GroundState:
    """IDLE or LANDED: armed on the ground.

    Parameters
    ----------
    mode : Mode
        Mode.IDLE or Mode.LANDED.
    manual : ManualMode
        Whose throttle may take off from the ground (``on_ground``).
    """

    def __init__(self, mode: Mode, manual) -> None:
        if mode not in (Mode.IDLE, Mode.LANDED):
            raise ValueError(f"{mode} is not a ground state with a tick")
        self.mode = mode
        self._manual = manual

    def on_tick(self, v: ModeVehicle, state, t_s: float) -> None:
        """A stick take-off, else the auto-disarm once the state has lasted its timeout."""
        if self._manual.on_ground(v):
            return
        if self.mode == Mode.LANDED:
            timeout_s, why = v.cfg.disarm_after_land_s, "landed: auto-disarm"
        else:
            timeout_s, why = v.cfg.disarm_idle_s, "no takeoff: auto-disarm"
        if t_s - v.mode_since_s > timeout_s:
            v.text(why)
            v.disarm()
