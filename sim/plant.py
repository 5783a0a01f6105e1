"""The paper's 6-DOF quadrotor (eq. 1-5) in the zup/FLU frames, integrated by fixed-step RK4.

    eta1'' = -g z_e + J1(eta2) z_e u / m                         (1), J1 with the fixed 3rd row
    eta2'  = J2(eta2) nu2                                        (4)
    nu2'   = w1 f(nu2) + w2 zeta(t) + w3 tau,  w3 = I_M^-1       (5), (6)

The state is [x, y, z, x', y', z', phi, theta, psi, p, q, r] (zup world velocity, ZYX Euler
of FLU in zup, FLU body rates). The actuator model gives the wrench at any time within a
step; the motor command is held over the control period (zero-order hold) and the period
is split into ``substeps`` RK4 steps. Pure: no I/O, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.disturbance import Disturbance

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class GroundContact:
    """A flat ground at z = height_m (zup). A vehicle on it stays there (no motion, no
    rotation) until its thrust lifts it."""

    height_m: float = 0.0


class QuadPlant:
    def __init__(self, mass_kg: float, inertia_kgm2: Vec3, gravity_mps2: float, actuators,
                 disturbance: Disturbance, ground: GroundContact | None = None,
                 state0: list[float] | None = None) -> None:
        self.g = gravity_mps2
        self.actuators = actuators
        self.disturbance = disturbance
        self.ground = ground
        self.x = list(state0) if state0 is not None else [0.0] * 12
        self.set_mass_properties(mass_kg, inertia_kgm2)
        self.on_ground = ground is not None and self.x[2] <= ground.height_m + 1e-9

    def set_mass_properties(self, mass_kg: float, inertia_kgm2: Vec3) -> None:
        """A payload event: the new total mass and diagonal inertia."""
        ix, iy, iz = inertia_kgm2
        self.mass_kg = mass_kg
        self.inertia_kgm2 = (ix, iy, iz)
        self.w1 = ((iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz)
        self.w3 = (1.0 / ix, 1.0 / iy, 1.0 / iz)

    def _inputs(self, t_s: float, t_into_s: float, w2: Vec3) -> tuple:
        """Everything time-dependent in eq. (1)-(5) at one instant: (u/m, tau, w2 zeta)."""
        u, tau = self.actuators.wrench_at(t_into_s)
        return (u / self.mass_kg, tau, self.disturbance.accel_at(t_s, w2))

    def _deriv(self, x: list[float], inputs: tuple) -> list[float]:
        a, tau, d = inputs
        ph, th, ps, p, q, r = x[6], x[7], x[8], x[9], x[10], x[11]
        cph, sph = math.cos(ph), math.sin(ph)
        cth, sth = math.cos(th), math.sin(th)
        cps, sps = math.cos(ps), math.sin(ps)
        w1, w3 = self.w1, self.w3
        tth = sth / cth
        return [
            x[3], x[4], x[5],
            a * (cph * sth * cps + sph * sps),
            a * (cph * sth * sps - sph * cps),
            a * cph * cth - self.g,
            p + sph * tth * q + cph * tth * r,
            cph * q - sph * r,
            (sph * q + cph * r) / cth,
            w1[0] * q * r + d[0] + w3[0] * tau[0],
            w1[1] * p * r + d[1] + w3[1] * tau[1],
            w1[2] * p * q + d[2] + w3[2] * tau[2],
        ]

    def step(self, motor_cmd_n, t_s: float, dt_s: float, substeps: int) -> None:
        """Advance from t_s by dt_s with the motor command held (zero-order hold)."""
        self.actuators.command(motor_cmd_n)
        w2 = self.disturbance.w2_at(t_s)
        h = dt_s / substeps
        h2, h6 = 0.5 * h, h / 6.0
        x = self.x
        deriv = self._deriv
        for k in range(substeps):
            t0 = t_s + k * h
            i0 = self._inputs(t0, 0.0, w2)
            im = self._inputs(t0 + h2, h2, w2)  # k2 and k3 share the midpoint inputs
            k1 = deriv(x, i0)
            k2 = deriv([xi + h2 * di for xi, di in zip(x, k1, strict=True)], im)
            k3 = deriv([xi + h2 * di for xi, di in zip(x, k2, strict=True)], im)
            k4 = deriv([xi + h * di for xi, di in zip(x, k3, strict=True)],
                       self._inputs(t0 + h, h, w2))
            x = [xi + h6 * (a + 2.0 * (b + c) + d)
                 for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True)]
            self.actuators.advance(h)
            if self.ground is not None:
                x = self._contact(x)
        self.x = x

    def _contact(self, x: list[float]) -> list[float]:
        """Ground contact: at or below the ground the vehicle rests on it, with no motion and
        no rotation rate; thrust above its weight lifts it on the next substep."""
        zg = self.ground.height_m
        if x[2] > zg:
            self.on_ground = False
            return x
        self.on_ground = True
        x = list(x)
        x[2] = zg
        x[3] = x[4] = x[5] = 0.0
        x[9] = x[10] = x[11] = 0.0
        return x

    # --- read-outs -------------------------------------------------------------------
    @property
    def pos_zup_m(self) -> Vec3:
        return (self.x[0], self.x[1], self.x[2])

    @property
    def vel_zup_mps(self) -> Vec3:
        return (self.x[3], self.x[4], self.x[5])

    @property
    def euler_zup_rad(self) -> Vec3:
        return (self.x[6], self.x[7], self.x[8])

    @property
    def rate_flu_radps(self) -> Vec3:
        return (self.x[9], self.x[10], self.x[11])

    def hover_motor_thrust_n(self) -> float:
        return self.mass_kg * self.g / 4.0
