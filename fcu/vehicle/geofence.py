"""Where the vehicle may go: the hard target limits and the geofence (as PX4's navigator
geofence: a cylinder around home, GF_MAX_HOR_DIST and GF_MAX_VER_DIST).

Positions are zup (m) relative to the origin of the sim; ``home_zup_m`` is where the
vehicle armed.
"""

from __future__ import annotations

import math

from fcu.vehicle.commander_config import CommanderConfig

Vec3 = tuple[float, float, float]

# Targets beyond these from home are refused whatever the geofence says (as for mission
# items): a hostile or mistyped 1e30 must not send the vehicle away.
MAX_RANGE_M = 5000.0  # horizontal distance from home
ALT_RANGE_M = (-100.0, 1000.0)  # height above home: (lowest, highest)
LIMITS_TEXT = f"beyond {MAX_RANGE_M / 1000:g} km or outside {ALT_RANGE_M[0]:g}..{ALT_RANGE_M[1]:g} m from home"


def reachable(home_zup_m: Vec3, p_zup_m: Vec3) -> bool:
    """True if p is finite, within MAX_RANGE_M of home horizontally and within ALT_RANGE_M
    of its height."""
    h, p = home_zup_m, p_zup_m
    return (all(math.isfinite(x) for x in p) and math.hypot(p[0] - h[0], p[1] - h[1]) <= MAX_RANGE_M
            and ALT_RANGE_M[0] <= p[2] - h[2] <= ALT_RANGE_M[1])


def fence_enabled(cfg: CommanderConfig) -> bool:
    """Whether a fence is set at all (a radius or a ceiling)."""
    return cfg.fence_radius_m > 0 or cfg.fence_alt_m > 0


def outside_fence(cfg: CommanderConfig, home_zup_m: Vec3, p_zup_m: Vec3, margin_m: float = 0.0) -> bool:
    """True if p is outside the fence shrunk by margin_m (m; 0: the fence itself)."""
    h, p = home_zup_m, p_zup_m
    out_r = cfg.fence_radius_m > 0 and math.hypot(p[0] - h[0], p[1] - h[1]) > cfg.fence_radius_m - margin_m
    out_z = cfg.fence_alt_m > 0 and p[2] - h[2] > cfg.fence_alt_m - margin_m
    return out_r or out_z


def pull_inside(cfg: CommanderConfig, home_zup_m: Vec3, p_zup_m: Vec3, margin_m: float) -> Vec3:
    """p moved back inside the fence by margin_m (radially, and below the ceiling but at
    least 0.5 m above home)."""
    h = home_zup_m
    x, y, z = p_zup_m
    if cfg.fence_radius_m > 0:
        r = math.hypot(x - h[0], y - h[1])
        lim = max(cfg.fence_radius_m - margin_m, 0.0)
        if r > lim:
            x, y = h[0] + (x - h[0]) * lim / r, h[1] + (y - h[1]) * lim / r
    if cfg.fence_alt_m > 0:
        z = min(z, h[2] + max(cfg.fence_alt_m - margin_m, 0.5))
    return (x, y, z)
