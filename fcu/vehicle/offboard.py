"""Offboard setpoints as they arrive (PX4's offboard mode input): the last target and when
it came, for COM_OF_LOSS_T on both clocks."""

from __future__ import annotations

import math

from fcu.vehicle.failsafe import LinkTimer

Vec3 = tuple[float, float, float]


class OffboardInput:
    """The last offboard target: ``("pos", pos_zup_m, yaw)`` or ``("vel", vel_zup_mps,
    yaw)`` (m, m/s, rad; yaw None: keep), or None before the first."""

    def __init__(self) -> None:
        self.heard = LinkTimer()
        self.target: tuple[str, Vec3, float | None] | None = None

    def position(self, pos_zup_m: Vec3, yaw: float | None, t_s: float, wall_s: float | None) -> None:
        """A position target (zup, m) arrived at sim time t_s (wall clock wall_s)."""
        self.heard.heard(t_s, wall_s)
        self.target = ("pos", tuple(pos_zup_m), yaw)

    def velocity(self, vel_zup_mps: Vec3, yaw: float | None, t_s: float, wall_s: float | None,
                 speed_mps: float, climb_mps: float) -> None:
        """A velocity target (zup, m/s) arrived; kept capped at the horizontal speed_mps and
        the vertical climb_mps (m/s)."""
        vh = math.hypot(vel_zup_mps[0], vel_zup_mps[1])
        k = min(1.0, speed_mps / vh) if vh > 0 else 1.0
        vz = max(-climb_mps, min(climb_mps, vel_zup_mps[2]))
        self.heard.heard(t_s, wall_s)
        self.target = ("vel", (vel_zup_mps[0] * k, vel_zup_mps[1] * k, vz), yaw)

    def lost(self, t_s: float, wall_s: float | None, timeout_s: float) -> bool:
        """True if none came within timeout_s (s) on both clocks (or none ever)."""
        return self.heard.silent(t_s, wall_s, timeout_s)
