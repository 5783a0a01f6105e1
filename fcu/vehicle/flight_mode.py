"""What a flight mode is, and what it may use of the vehicle (as PX4's navigator modes,
``navigator/navigator_mode.h``: ``on_activation``, ``on_active``).

Each mode is one class in its own module (``mode_takeoff``, ``mode_hold``, ``mode_mission``,
``mode_rtl``, ``mode_land``, ``mode_offboard``, ``mode_manual``; the ground states IDLE and
LANDED in ``mode_ground``) with:

- ``on_enter(v, ...) -> Result``: the command or request that selects it (its arguments are
  the command's): it checks what it needs, plans its first leg on the navigator and sets the
  Commander's mode, or refuses (DENIED, TEMPORARILY_REJECTED) and changes nothing;
- ``on_tick(v, state, t_s)``: each tick while the Commander is in it (after the land
  detector and the failsafes), e.g. a take-off that arrived holds, a landing that touched
  down is LANDED.

A mode holds no reference to the Commander: it is handed the vehicle (``ModeVehicle``, which
the Commander is) each call, and steers it through its navigator (the setpoint), ``set_mode``
and ``text``; where PX4's modes hand over to another (a mission's RTL item, a stick loss's
NAV_RCL_ACT) it asks the vehicle for that mode (``rtl``, ``land``, ``hold``), so every entry
goes through the Commander's own checks. Sans I/O, on sim time.
"""

from __future__ import annotations

from typing import Protocol

from fcu.vehicle.commander_config import CommanderConfig
from fcu.vehicle.modes import Mode
from fcu.vehicle.navigator import Navigator
from fcu.vehicle.results import Result

Vec3 = tuple[float, float, float]


class ModeVehicle(Protocol):
    """What a flight mode needs of the vehicle (the Commander)."""

    cfg: CommanderConfig
    mode: Mode
    nav_state: Mode
    armed: bool
    wall_s: float | None
    mode_since_s: float
    events: list
    navigator: Navigator

    @property
    def t_s(self) -> float: ...

    @property
    def state(self): ...

    @property
    def ground_z_m(self) -> float: ...

    @property
    def home_zup_m(self) -> Vec3: ...

    @property
    def landed(self) -> bool: ...

    def landed_for_s(self) -> float: ...

    def text(self, text: str) -> None: ...

    def set_mode(self, mode: Mode, nav_state: Mode | None = None, why: str | None = None) -> None: ...

    def disarm(self) -> None: ...

    def select_on_arming(self, mode: Mode) -> None: ...

    def outside_fence(self, p: Vec3, margin_m: float = 0.0) -> bool: ...

    def reachable(self, p: Vec3) -> bool: ...

    def hold(self) -> Result: ...

    def rtl(self) -> Result: ...

    def land(self) -> Result: ...

    def set_gripper(self, grab: bool) -> Result: ...

    def change_speed(self, speed_type: int, speed_mps: float) -> Result: ...


class FlightMode(Protocol):
    """A mode the Commander runs each tick (``on_enter`` differs by mode: its command's arguments)."""

    def on_tick(self, v: ModeVehicle, state, t_s: float) -> None: ...
