"""The land detector (as PX4's land_detector module, much reduced): on the ground when low
and not moving vertically, unless climbing away on purpose."""

from __future__ import annotations

from fcu.vehicle.commander_config import CommanderConfig


class LandDetector:
    """Landed when the vehicle is within ``cfg.land_alt_max_m`` above the ground and its
    vertical speed is below ``cfg.land_vz_max_mps``, except while a takeoff (or a mission)
    is raising the setpoint more than ``cfg.land_rise_m`` above it.

    Parameters
    ----------
    cfg : CommanderConfig
        The thresholds; the Commander assigns its current config before each update.
    """

    def __init__(self, cfg: CommanderConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else CommanderConfig()
        self.landed_since_s: float | None = None

    @property
    def landed(self) -> bool:
        return self.landed_since_s is not None

    def landed_for_s(self, t_s: float) -> float:
        """How long it has been on the ground at sim time t_s (s); 0 in the air."""
        return t_s - self.landed_since_s if self.landed_since_s is not None else 0.0

    def update(self, t_s: float, pos_z_m: float, vel_z_mps: float, ground_z_m: float,
               climb_to_z_m: float | None = None) -> bool:
        """One tick; True if landed.

        Parameters
        ----------
        t_s : float
            Sim time (s).
        pos_z_m, vel_z_mps : float
            Height (zup, m) and vertical speed (zup, m/s) of the vehicle.
        ground_z_m : float
            Height of the ground (zup, m).
        climb_to_z_m : float or None
            Where a takeoff is taking the setpoint (zup, m); None when not taking off.
        """
        cfg = self.cfg
        on_ground = pos_z_m < ground_z_m + cfg.land_alt_max_m and abs(vel_z_mps) < cfg.land_vz_max_mps
        rising = climb_to_z_m is not None and climb_to_z_m > pos_z_m + cfg.land_rise_m
        if on_ground and not rising:
            if self.landed_since_s is None:
                self.landed_since_s = t_s
        else:
            self.landed_since_s = None
        return self.landed_since_s is not None
