"""The speed limits in effect: the parameters', unless DO_CHANGE_SPEED overrode them.

MAV_CMD_DO_CHANGE_SPEED: param1 the speed type (0 airspeed, 1 ground speed: both the
horizontal speed of a multicopter; 2 climb; 3 descent), param2 the speed (m/s), -1 for no
change, -2 for the default. An override stays until reset; without one the parameter
(MPC_XY_CRUISE, MPC_Z_VEL_MAX_UP, MPC_LAND_SPEED) applies, live.
"""

from __future__ import annotations

import math

from fcu.vehicle.commander_config import CommanderConfig
from fcu.vehicle.results import Result

SPEED_MIN_MPS = 0.1  # slower is refused ...
SPEED_MAX_MPS = 15.0  # ... a faster horizontal speed is capped here (MPC_XY_VEL_MAX) ...
CLIMB_MAX_MPS = 10.0  # ... a climb speed at MPC_Z_VEL_MAX_UP's range's top ...
DESCENT_MAX_MPS = 5.0  # ... and a descent speed at MPC_LAND_SPEED's (fcu.params)
SPEED_NO_CHANGE, SPEED_DEFAULT = -1.0, -2.0  # param2's special values
SPEED_TYPES = {0: "speed", 1: "speed", 2: "climb speed", 3: "descent speed"}  # param1, as the texts say it


class SpeedOverrides:
    """DO_CHANGE_SPEED's overrides (m/s; None: the parameter's)."""

    def __init__(self) -> None:
        self.horizontal_mps: float | None = None
        self.climb_mps: float | None = None
        self.descent_mps: float | None = None

    def speed_mps(self, cfg: CommanderConfig) -> float:
        return self.horizontal_mps if self.horizontal_mps is not None else cfg.speed_mps

    def climb_limit_mps(self, cfg: CommanderConfig) -> float:
        return self.climb_mps if self.climb_mps is not None else cfg.climb_mps

    def land_mps(self, cfg: CommanderConfig) -> float:
        return self.descent_mps if self.descent_mps is not None else cfg.land_mps

    def change(self, speed_type: int, speed_mps: float) -> tuple[Result, str | None]:
        """Apply DO_CHANGE_SPEED (param1, param2); the result and the text to report.

        Parameters
        ----------
        speed_type : int
            0 or 1 the horizontal speed, 2 the climb speed, 3 the descent (landing) speed.
        speed_mps : float
            m/s, at least SPEED_MIN_MPS (else DENIED) and capped at the parameter's top
            (SPEED_MAX_MPS, CLIMB_MAX_MPS, DESCENT_MAX_MPS); -1 no change, -2 back to the
            parameter.
        """
        if not (isinstance(speed_type, int | float) and speed_type in SPEED_TYPES and math.isfinite(speed_mps)):
            return Result.DENIED, None
        kind = int(speed_type)
        attr = {2: "climb_mps", 3: "descent_mps"}.get(kind, "horizontal_mps")
        cap = {2: CLIMB_MAX_MPS, 3: DESCENT_MAX_MPS}.get(kind, SPEED_MAX_MPS)
        what = SPEED_TYPES[kind]
        if speed_mps == SPEED_NO_CHANGE:
            return Result.ACCEPTED, None
        if speed_mps == SPEED_DEFAULT:
            setattr(self, attr, None)
            return Result.ACCEPTED, f"{what}: default"
        if speed_mps < SPEED_MIN_MPS:
            return Result.DENIED, f"{what} {speed_mps:g} m/s refused: below {SPEED_MIN_MPS:g}"
        setattr(self, attr, min(speed_mps, cap))
        capped = f" (capped: at most {cap:g})" if speed_mps > cap else ""
        return Result.ACCEPTED, f"{what} {getattr(self, attr):g} m/s{capped}"

    def reset(self) -> None:
        self.horizontal_mps = self.climb_mps = self.descent_mps = None
