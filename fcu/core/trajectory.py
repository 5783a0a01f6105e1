"""Reference trajectories: flat outputs (position and yaw) with analytic derivatives.

The outer loop needs the position reference up to snap (for the chain-rule derivatives of
the attitude setpoint) and yaw up to its second derivative.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class FlatOutput:
    """A reference sample in zup: position and its derivatives, yaw and its derivatives."""

    pos_zup_m: Vec3
    vel_zup_mps: Vec3 = ZERO3
    acc_zup_mps2: Vec3 = ZERO3
    jerk_zup_mps3: Vec3 = ZERO3
    snap_zup_mps4: Vec3 = ZERO3
    yaw_zup_rad: float = 0.0
    yaw_rate_zup_radps: float = 0.0
    yaw_acc_zup_radps2: float = 0.0


class Reference(Protocol):
    def sample(self, t_s: float) -> FlatOutput: ...


@dataclass(frozen=True, slots=True)
class Hold:
    """A constant setpoint."""

    pos_zup_m: Vec3 = ZERO3
    yaw_zup_rad: float = 0.0

    def sample(self, t_s: float) -> FlatOutput:
        return FlatOutput(self.pos_zup_m, yaw_zup_rad=self.yaw_zup_rad)


def _compose(f: tuple[float, ...], g: tuple[float, ...]) -> tuple[float, ...]:
    """Derivatives 0..4 of f(g(t)) from f's derivatives at g and g's derivatives at t
    (Faa di Bruno to fourth order)."""
    f0, f1, f2, f3, f4 = f
    _, g1, g2, g3, g4 = g
    return (
        f0,
        f1 * g1,
        f2 * g1 * g1 + f1 * g2,
        f3 * g1**3 + 3.0 * f2 * g1 * g2 + f1 * g3,
        f4 * g1**4 + 6.0 * f3 * g1 * g1 * g2 + f2 * (3.0 * g2 * g2 + 4.0 * g1 * g3) + f1 * g4,
    )


@dataclass(frozen=True, slots=True)
class PaperTrajectory:
    """The paper scenario's reference (DESIGN 3), all in zup.

    phase rate w(t) = w_max (1 - exp(-t/tau))^3, x_d = a (1 - cos phase), y_d = a sin phase,
    z_d = z_amp (1 - cos(pi t / z_period_half)), psi_d = yaw_amp (1 - cos(yaw_w t)).
    It starts at rest with zero velocity, acceleration and jerk in x and y.
    """

    radius_m: float = 0.5
    phase_rate_radps: float = 1.0
    ramp_tau_s: float = 0.5
    z_amp_m: float = 0.75
    z_half_period_s: float = 6.0
    yaw_amp_rad: float = 0.25
    yaw_freq_radps: float = 0.5

    def _phase(self, t: float) -> tuple[float, ...]:
        tau, w = self.ramp_tau_s, self.phase_rate_radps
        e = math.exp(-t / tau)
        one = 1.0 - e
        p0 = w * (t - 3 * tau * one + 1.5 * tau * (1 - e * e) - tau / 3 * (1 - e**3))
        p1 = w * one**3
        p2 = w * 3.0 * one * one * e / tau
        p3 = w * 3.0 * e * one * (3.0 * e - 1.0) / tau**2
        p4 = w * 3.0 * e * (9.0 * e * e - 8.0 * e + 1.0) / tau**3
        return (p0, p1, p2, p3, p4)

    def sample(self, t_s: float) -> FlatOutput:
        ph = self._phase(t_s)
        c, s = math.cos(ph[0]), math.sin(ph[0])
        a = self.radius_m
        x = _compose((a * (1 - c), a * s, a * c, -a * s, -a * c), ph)
        y = _compose((a * s, a * c, -a * s, -a * c, a * s), ph)
        wz = math.pi / self.z_half_period_s
        cz, sz = math.cos(wz * t_s), math.sin(wz * t_s)
        A = self.z_amp_m
        z = (A * (1 - cz), A * wz * sz, A * wz**2 * cz, -A * wz**3 * sz, -A * wz**4 * cz)
        wy = self.yaw_freq_radps
        cy, sy = math.cos(wy * t_s), math.sin(wy * t_s)
        B = self.yaw_amp_rad
        return FlatOutput(
            pos_zup_m=(x[0], y[0], z[0]),
            vel_zup_mps=(x[1], y[1], z[1]),
            acc_zup_mps2=(x[2], y[2], z[2]),
            jerk_zup_mps3=(x[3], y[3], z[3]),
            snap_zup_mps4=(x[4], y[4], z[4]),
            yaw_zup_rad=B * (1 - cy),
            yaw_rate_zup_radps=B * wy * sy,
            yaw_acc_zup_radps2=B * wy * wy * cy,
        )


def reference_from_table(table: dict) -> Reference:
    """A scenario's ``[reference]`` table: ``kind = "paper"`` (DESIGN 3), ``kind = "hold"``
    with ``pos_zup_m`` and ``yaw_zup_rad``, or ``kind = "ground"`` (None: the vehicle is
    flown from the ground link)."""
    from fcu.config import ConfigError

    values = dict(table)
    kind = values.pop("kind", "paper")
    if kind == "ground":
        return None  # flown from the ground link: the shell builds a Commander
    try:
        if kind == "paper":
            return PaperTrajectory(**{k: float(v) for k, v in values.items()})
        if kind == "hold":
            pos = tuple(float(v) for v in values.pop("pos_zup_m", (0.0, 0.0, 0.0)))
            if len(pos) != 3:
                raise ValueError("pos_zup_m must have 3 elements")
            return Hold(pos, float(values.pop("yaw_zup_rad", 0.0)), **values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"reference: {exc}") from None
    raise ConfigError(f"reference.kind must be 'paper' or 'hold', got {kind!r}")
