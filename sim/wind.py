"""Wind at the vehicle: steady wind, Dryden turbulence (MIL-F-8785C) and discrete 1-cosine gusts.

Everything is in the zup world frame (x North, y West, z Up), m/s. The wind is the velocity of
the air; the plant's drag acts on the air-relative velocity ``v - v_wind`` (sim/plant.py).

    v_wind(t) = steady_zup_mps + R_zup_turb (u_g, v_g, w_g)(t) + sum_gusts g_i(t)

Dryden turbulence, MIL-F-8785C (3.7.2, low altitude, h < 1000 ft) as tabulated in
MIL-HDBK-1797 and MathWorks' "Dryden Wind Turbulence Model" blocks:

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u/V) s)
    H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v/V) s) / (1 + (L_v/V) s)^2
    H_w(s) = sigma_w sqrt(L_w / (pi V)) (1 + sqrt(3) (L_w/V) s) / (1 + (L_w/V) s)^2

(the spec's 1/pi goes with a one-sided spectrum in rad/s; against unit-intensity white noise,
E[n(t) n(t')] = delta(t - t'), the same spectra are sigma sqrt(2T)/(1+Ts) and
sigma sqrt(T)(1 + sqrt(3) T s)/(1+Ts)^2 with T = L/V, each of variance sigma^2).
Low altitude, h in ft, clamped to [10, 1000] ft as the MathWorks blocks do:

    L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    sigma_w = 0.1 W_20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

with W_20, the wind speed at 20 ft, 15 / 30 / 45 knots for light / moderate / severe.
u_g lies along the steady wind's horizontal direction (North if there is none), w_g is
vertical (zup +z), v_g completes a right-handed triad.

V, the speed at which the frozen turbulence field passes the vehicle (Taylor's hypothesis),
is the air-relative speed ``|v_vehicle - steady|`` floored at ``airspeed_min_mps``: a hovering
multirotor in calm air would otherwise see an infinitely slow field.

Discretisation: each shaping filter is sampled exactly (zero-order hold of nothing: the exact
transition and the exact integrated noise covariance of the continuous filter over one period
dt). The states are scaled to unit stationary variance, so L, sigma and V may change from one
period to the next (altitude, airspeed) without a jump in the variance:

    first order:   s' = E s + sqrt(1 - E^2) n,              E = exp(-dt/T)
    second order:  the cascade x1 = n/(1+Ts), x2 = x1/(1+Ts) with
                   (1 + sqrt(3) T s)/(1+Ts)^2 = sqrt(3)/(1+Ts) + (1 - sqrt(3))/(1+Ts)^2,
                   scaled states s1 = sqrt(2T) x1, s2 = 2 sqrt(T) x2 (stationary covariance
                   [[1, 1/sqrt2], [1/sqrt2, 1]] for every T), r = dt/T:
                   Phi = [[E, 0], [sqrt2 r E, E]]
                   Q   = [[1 - E^2,                  (1 - E^2 (1 + 2r)) / sqrt2],
                          [(1 - E^2 (1 + 2r))/sqrt2,  1 - E^2 (1 + 2r + 2r^2)]]
                   y = sigma (sqrt(3/2) s1 + (1 - sqrt(3))/2 s2)

The filters start from their stationary distribution, so the statistics hold from t = 0.

Discrete gust, MIL-F-8785C 3.7.3 (the "1-cosine" shape of MathWorks' "Discrete Wind Gust
Model"): over the build-up time d = d_m / V the gust rises as (V_m/2)(1 - cos(pi tau/d)),
holds V_m for hold_s, then falls back symmetrically; hold_s = 0 is the classic full 1-cosine
pulse of length 2 d.

Pure: no I/O, no clock; all randomness from the seeded ``numpy.random.Generator``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

Vec3 = tuple[float, float, float]

FT_M = 0.3048
KNOT_MPS = 1852.0 / 3600.0
# MIL-F-8785C / MIL-HDBK-1797: wind speed at 20 ft for each low-altitude severity, knots.
W20_KNOTS = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
TURBULENCE = ("none", "light", "moderate", "severe", "custom")
_H_MIN_FT, _H_MAX_FT = 10.0, 1000.0


@dataclass(frozen=True, slots=True)
class Gust:
    """A discrete 1-cosine gust (MIL-F-8785C 3.7.3).

    Parameters
    ----------
    t_s : start time, s.
    amplitude_mps : peak speed V_m, m/s, >= 0.
    direction_zup : the direction the air moves, zup, unit vector (normalised on creation).
    duration_s : build-up time d = d_m / V, s, > 0.
    hold_s : time held at V_m before the symmetric decay, s, >= 0.
    """

    t_s: float
    amplitude_mps: float
    direction_zup: Vec3
    duration_s: float
    hold_s: float = 0.0

    def __post_init__(self) -> None:
        if not self.duration_s > 0.0:
            raise ValueError(f"gust duration_s must be > 0, got {self.duration_s!r}")
        if self.amplitude_mps < 0.0 or self.hold_s < 0.0 or self.t_s < 0.0:
            raise ValueError("gust t_s, amplitude_mps and hold_s must be >= 0")
        n = math.sqrt(sum(c * c for c in self.direction_zup))
        if not n > 0.0:
            raise ValueError("gust direction_zup must be a non-zero vector")
        object.__setattr__(self, "direction_zup", tuple(c / n for c in self.direction_zup))

    def speed_mps(self, t_s: float) -> float:
        """The gust's speed along its direction at time t_s, m/s."""
        tau = t_s - self.t_s
        d, vm = self.duration_s, self.amplitude_mps
        if tau <= 0.0:
            return 0.0
        if tau < d:
            return 0.5 * vm * (1.0 - math.cos(math.pi * tau / d))
        tau -= d + self.hold_s
        if tau <= 0.0:
            return vm
        if tau < d:
            return 0.5 * vm * (1.0 + math.cos(math.pi * tau / d))
        return 0.0


@dataclass(frozen=True, slots=True)
class WindConfig:
    """The scenario's ``[wind]`` table.

    Parameters
    ----------
    seed : seed of the turbulence's ``numpy.random.Generator``.
    steady_zup_mps : steady wind, zup, m/s, shape (3,).
    turbulence : "none", "light", "moderate", "severe" (MIL-F-8785C low altitude, W_20 =
        15/30/45 kt) or "custom" (``sigma_uvw_mps`` required).
    sigma_uvw_mps : explicit intensities (u, v, w) in the turbulence axes, m/s; only with
        turbulence = "custom". None: from the severity and the altitude.
    scale_length_uvw_m : explicit scale lengths (u, v, w), m. None: from the altitude.
    airspeed_min_mps : floor on V, the speed of the frozen field past the vehicle, m/s.
    gusts : discrete gusts.
    """

    seed: int = 0
    steady_zup_mps: Vec3 = (0.0, 0.0, 0.0)
    turbulence: str = "none"
    sigma_uvw_mps: Vec3 | None = None
    scale_length_uvw_m: Vec3 | None = None
    airspeed_min_mps: float = 1.0
    gusts: tuple[Gust, ...] = ()

    def __post_init__(self) -> None:
        if self.turbulence not in TURBULENCE:
            raise ValueError(f"turbulence must be one of {TURBULENCE}, got {self.turbulence!r}")
        if (self.turbulence == "custom") != (self.sigma_uvw_mps is not None):
            raise ValueError("sigma_uvw_mps is required with, and only with, turbulence = 'custom'")
        if self.sigma_uvw_mps is not None and min(self.sigma_uvw_mps) < 0.0:
            raise ValueError("sigma_uvw_mps must be >= 0")
        if self.scale_length_uvw_m is not None and min(self.scale_length_uvw_m) <= 0.0:
            raise ValueError("scale_length_uvw_m must be > 0")
        if not self.airspeed_min_mps > 0.0:
            raise ValueError("airspeed_min_mps must be > 0")


def dryden_low_altitude(altitude_m: float, severity: str) -> tuple[Vec3, Vec3]:
    """MIL-F-8785C low-altitude intensities and scale lengths at an altitude.

    Parameters
    ----------
    altitude_m : height above ground, m (clamped to [10, 1000] ft).
    severity : "light", "moderate" or "severe".

    Returns
    -------
    ((sigma_u, sigma_v, sigma_w) m/s, (L_u, L_v, L_w) m)
    """
    h = min(max(altitude_m / FT_M, _H_MIN_FT), _H_MAX_FT)
    k = 0.177 + 0.000823 * h
    sw = 0.1 * W20_KNOTS[severity] * KNOT_MPS
    su = sw / k ** 0.4
    lu = h / k ** 1.2 * FT_M
    return (su, su, sw), (lu, lu, h * FT_M)


class DrydenFilter:
    """The three Dryden shaping filters, sampled exactly (module docstring), unit-variance states."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.s_u = float(rng.standard_normal())
        # Stationary draw of (s1, s2) with covariance [[1, c], [c, 1]], c = 1/sqrt2.
        c = 1.0 / math.sqrt(2.0)
        self.s_v = self._pair(c)
        self.s_w = self._pair(c)

    def _pair(self, c: float) -> list[float]:
        a, b = self.rng.standard_normal(2)
        return [float(a), float(c * a + math.sqrt(1.0 - c * c) * b)]

    @staticmethod
    def _output2(s: list[float]) -> float:
        return math.sqrt(1.5) * s[0] + 0.5 * (1.0 - math.sqrt(3.0)) * s[1]

    def output(self, sigma: Vec3) -> Vec3:
        """(u_g, v_g, w_g), m/s, in the turbulence axes."""
        return (sigma[0] * self.s_u, sigma[1] * self._output2(self.s_v),
                sigma[2] * self._output2(self.s_w))

    def propagate(self, dt_s: float, t_uvw_s: Vec3) -> None:
        """Advance the states by dt_s with the time constants T = L/V (s) of this period."""
        n = self.rng.standard_normal(5)
        e = math.exp(-dt_s / t_uvw_s[0])
        self.s_u = e * self.s_u + math.sqrt(max(0.0, 1.0 - e * e)) * float(n[0])
        self._step2(self.s_v, dt_s / t_uvw_s[1], float(n[1]), float(n[2]))
        self._step2(self.s_w, dt_s / t_uvw_s[2], float(n[3]), float(n[4]))

    @staticmethod
    def _step2(s: list[float], r: float, n1: float, n2: float) -> None:
        e = math.exp(-r)
        e2 = e * e
        q11 = 1.0 - e2
        q12 = (1.0 - e2 * (1.0 + 2.0 * r)) / math.sqrt(2.0)
        q22 = 1.0 - e2 * (1.0 + 2.0 * r + 2.0 * r * r)
        l11 = math.sqrt(max(q11, 0.0))
        l21 = q12 / l11 if l11 > 0.0 else 0.0
        l22 = math.sqrt(max(q22 - l21 * l21, 0.0))
        s1, s2 = s
        s[0] = e * s1 + l11 * n1
        s[1] = math.sqrt(2.0) * r * e * s1 + e * s2 + l21 * n1 + l22 * n2


class Wind:
    """The wind at the vehicle, sampled once per period and held over it.

    ``update(t_s, pos_zup_m, vel_zup_mps)`` is called with non-decreasing times; it moves the
    turbulence from the previous call's time to t_s (with the altitude and airspeed of the
    previous call, held over that period) and returns the wind at t_s.
    """

    def __init__(self, config: WindConfig, rng: np.random.Generator | None = None) -> None:
        self.config = config
        self.rng = rng if rng is not None else np.random.default_rng(config.seed)
        self.steady = tuple(float(c) for c in config.steady_zup_mps)
        hx, hy = self.steady[0], self.steady[1]
        hn = math.hypot(hx, hy)
        ux, uy = (hx / hn, hy / hn) if hn > 0.0 else (1.0, 0.0)
        # Turbulence axes in zup: u along the horizontal steady wind, w up, v = w x u.
        self._axes = ((ux, uy, 0.0), (-uy, ux, 0.0), (0.0, 0.0, 1.0))
        self.filter = DrydenFilter(self.rng) if config.turbulence != "none" else None
        # anything beyond the steady wind (turbulence or gusts)
        self.turbulent = self.filter is not None or bool(config.gusts)
        self._t_last_s: float | None = None
        self._params: tuple[Vec3, Vec3] | None = None  # (sigma, T) of the last sample

    def _parameters(self, pos_zup_m: Vec3, vel_zup_mps: Vec3) -> tuple[Vec3, Vec3]:
        cfg = self.config
        if cfg.turbulence == "custom":
            sigma, length = cfg.sigma_uvw_mps, dryden_low_altitude(pos_zup_m[2], "light")[1]
        else:
            sigma, length = dryden_low_altitude(pos_zup_m[2], cfg.turbulence)
        if cfg.scale_length_uvw_m is not None:
            length = cfg.scale_length_uvw_m
        rel = [v - w for v, w in zip(vel_zup_mps, self.steady, strict=True)]
        speed = max(math.sqrt(sum(c * c for c in rel)), cfg.airspeed_min_mps)
        return sigma, (length[0] / speed, length[1] / speed, length[2] / speed)

    def turbulence_uvw_mps(self) -> Vec3:
        """The last sampled turbulence (u_g, v_g, w_g) in the turbulence axes, m/s."""
        if self.filter is None or self._params is None:
            return (0.0, 0.0, 0.0)
        return self.filter.output(self._params[0])

    def update(self, t_s: float, pos_zup_m: Vec3, vel_zup_mps: Vec3) -> Vec3:
        """The wind velocity at the vehicle at t_s.

        Parameters
        ----------
        t_s : time, s (non-decreasing between calls).
        pos_zup_m : vehicle position, zup, m (z = height above the ground).
        vel_zup_mps : vehicle velocity, zup, m/s.

        Returns
        -------
        The air's velocity, zup, m/s, shape (3,).
        """
        w = list(self.steady)
        if self.filter is not None:
            if self._t_last_s is not None:
                dt = t_s - self._t_last_s
                if dt < 0.0:
                    raise ValueError(f"wind sampled backwards in time: {t_s} after {self._t_last_s}")
                if dt > 0.0:
                    self.filter.propagate(dt, self._params[1])
            self._t_last_s = t_s
            self._params = self._parameters(pos_zup_m, vel_zup_mps)
            turb = self.filter.output(self._params[0])
            for axis, c in zip(self._axes, turb, strict=True):
                for i in range(3):
                    w[i] += axis[i] * c
        for g in self.config.gusts:
            s = g.speed_mps(t_s)
            if s != 0.0:
                for i in range(3):
                    w[i] += g.direction_zup[i] * s
        return (w[0], w[1], w[2])
