"""The attitude disturbance w2 zeta(t) of eq. (5) and (37): an angular acceleration (rad/s^2).

w2 is a diagonal gain held piecewise constant by a schedule; zeta is a known shape.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]

ZETA_SHAPES = ("eq37", "none")


def zeta(shape: str, t_s: float) -> Vec3:
    """eq. (37): (sin t, sin t, cos t); "none": zero. (plant_kernel.zeta, which the plant runs)"""
    from sim import plant_kernel as K  # not at import: loading a scenario needs no numba

    return tuple(K.zeta(K.ZETA_CODES.get(shape, 0), float(t_s)))


@dataclass(frozen=True, slots=True)
class Disturbance:
    """w2 schedule as (t_s, w2) pairs sorted by time; before the first entry w2 = 0."""

    shape: str = "none"
    schedule: tuple[tuple[float, Vec3], ...] = ()

    def w2_at(self, t_s: float) -> Vec3:
        return self.w2_span(t_s)[0]

    def w2_span(self, t_s: float) -> tuple[Vec3, float, float]:
        """w2 at t_s and the interval [from, until) (s) over which it holds."""
        times = [t for t, _ in self.schedule]
        i = bisect.bisect_right(times, t_s) - 1
        until = times[i + 1] if i + 1 < len(times) else math.inf
        if i < 0:
            return (0.0, 0.0, 0.0), -math.inf, until
        return self.schedule[i][1], times[i], until

    def accel_at(self, t_s: float, w2: Vec3) -> Vec3:
        z = zeta(self.shape, t_s)
        return (w2[0] * z[0], w2[1] * z[1], w2[2] * z[2])
