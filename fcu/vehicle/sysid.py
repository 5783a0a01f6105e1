"""System identification on request (ArduPilot's SYSTEMID mode, as a command): the
Commander's side of MAV_CMD_DO_AUTOTUNE_ENABLE.

A ground station starts a sweep (fcu.config.Sweep, shaped by the QS_SID_* parameters) on
one axis or on several in turn; the Commander accepts it only armed and in the air (as
ArduPilot's SYSTEMID, which refuses on the ground), holds the request until the vehicle tick
(fcu.autopilot) hands it to FlightCore, and stops the sweep when the vehicle lands or
disarms. Sans I/O, on sim time: the texts go out as the Commander's events.
"""

from __future__ import annotations

from dataclasses import dataclass

from fcu.vehicle.modes import GROUND_STATES
from fcu.vehicle.results import Result

# MAV_AUTOTUNE_AXIS (MAVLink common): param2 of MAV_CMD_DO_AUTOTUNE_ENABLE, a bitmask; 0 is
# the vehicle's default (here the QS_SID_AXIS parameter's axis)
AXIS_BITS = ((1, "roll"), (2, "pitch"), (4, "yaw"))


def axes_from_bits(bits: int) -> tuple[str, ...] | None:
    """The axes of a MAV_AUTOTUNE_AXIS bitmask, roll, pitch, yaw in that order; None for 0
    (the configured axis); ValueError for bits beyond yaw's."""
    if bits < 0 or bits & ~0b111:
        raise ValueError(f"axis bits {bits} beyond roll (1), pitch (2), yaw (4)")
    if bits == 0:
        return None
    return tuple(name for bit, name in AXIS_BITS if bits & bit)


@dataclass(frozen=True, slots=True)
class SysIdRequest:
    """What the vehicle tick is to do: start sweeps on ``axes`` (None: the configured axis)
    or, with ``start`` False, stop them."""

    start: bool
    axes: tuple[str, ...] | None = None


class SysIdRequests:
    """The request waiting for the vehicle tick and whether sweeps are on (the Commander's)."""

    def __init__(self) -> None:
        self.request: SysIdRequest | None = None
        self.active = False  # sweeps started and not yet finished, stopped or refused

    def start(self, commander, axes: tuple[str, ...] | None, supported: bool) -> Result:
        if not supported:
            commander.text("SystemID refused: no sweeps with this controller")
            return Result.DENIED
        if not commander.armed:
            commander.text("SystemID refused: disarmed")
            return Result.DENIED
        if commander.landed or commander.mode in GROUND_STATES:
            commander.text("SystemID refused: on the ground")
            return Result.DENIED
        self.request = SysIdRequest(True, axes)
        self.active = True
        return Result.ACCEPTED

    def stop(self, commander, why: str = "SystemID stopped") -> Result:
        if self.active:
            commander.text(why)
        self.request = SysIdRequest(False)
        self.active = False
        return Result.ACCEPTED

    def take(self) -> SysIdRequest | None:
        request, self.request = self.request, None
        return request

    def on_tick(self, commander) -> None:
        """Each tick: a vehicle that landed or disarmed stops its sweeps."""
        if self.active and (not commander.armed or commander.landed):
            self.stop(commander, "SystemID stopped: landed" if commander.armed else "SystemID stopped: disarmed")

    def finished(self, commander) -> None:
        """The vehicle tick saw the last sweep end."""
        if self.active:
            self.active = False
            commander.text("SystemID finished")
