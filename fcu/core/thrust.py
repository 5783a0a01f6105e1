"""Adaptive thrust law of Theorem 1 (eq. 24-25) and the mass estimate m_hat.

u = -k_a e1 - k_b e2 + m_hat (cos phi cos theta)^-1 (g + z_d'')           (24)
m_hat' = gamma eps^T P_m (g_e + g_1),  g_e + g_1 = [0, -(z_d'' + g)]^T    (25)

with e1 = z - z_d, e2 = z' - z_d'. P_m is 2x2. ``mass_law = "paper"`` uses P_m = I as the
paper ran it; ``"lyapunov"`` solves P_m A_m + A_m^T P_m = -Q for the nominal mass, which the
proof of Theorem 1 needs (DESIGN 3): with P_m = I the update sees only e2 and m_hat settles
biased, leaving a steady z offset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from fcu.config import ThrustGains
from fcu.core.blocks import KernelLaw, Slot, kernel


def lyapunov_p(ka: float, kb: float, mass_kg: float, q_diag: tuple[float, float]) -> np.ndarray:
    """P_m solving P A_m + A_m^T P = -Q, A_m = [[0, 1], [-ka/m, -kb/m]] (Theorem 1)."""
    A = np.array([[0.0, 1.0], [-ka / mass_kg, -kb / mass_kg]])
    P = solve_continuous_lyapunov(A.T, -np.diag(q_diag))
    return 0.5 * (P + P.T)


@dataclass(frozen=True, slots=True)
class ThrustStatus:
    mass_est_kg: float
    at_bound: bool
    frozen: bool


class AdaptiveThrust(KernelLaw):
    """Theorem 1. ``update`` returns the collective thrust u in newtons.

    The arithmetic is fcu.core.kernel.thrust_update; the state (m_hat, at_bound, frozen) and
    the gains live in the law's blocks (kernel.TS and TP layouts), which FlightCore has it
    bind to views of its own buffers."""

    adaptive = True

    def __init__(self, gains: ThrustGains, mass_nominal_kg: float, gravity_mps2: float,
                 mass0_kg: float) -> None:
        K = kernel()
        self._K = K
        self._own_blocks(K.TS, K.TP)
        self.g = gravity_mps2
        self.mass_nominal_kg = mass_nominal_kg
        self.set_gains(gains)
        self.mass0_kg = mass0_kg
        self.mass_est_kg = mass0_kg
        self.frozen = False
        self.at_bound = False

    mass_est_kg = Slot("m_hat_kg", doc="m_hat, kg")
    at_bound = Slot("at_bound", flag=True, doc="m_hat was held at a bound in the last update")
    frozen = Slot("frozen", flag=True, doc="the adaptation is frozen (FlightCore's freeze)")

    def set_gains(self, gains: ThrustGains) -> None:
        """New gains (a parameter change); the estimate is kept."""
        self.gains = gains
        if gains.mass_law == "paper":
            P = np.eye(2)
        else:
            P = lyapunov_p(gains.ka_n_per_m, gains.kb_ns_per_m, self.mass_nominal_kg, gains.q_diag)
        # Only the second column of P_m enters (25), since g_e + g_1 = [0, -(z_d'' + g)].
        self.p12 = float(P[0, 1])
        self.p22 = float(P[1, 1])
        bounds = gains.mass_bounds_kg
        lo, hi = bounds or (0.0, 0.0)
        K = self._K
        self._p[:] = K.pack(K.TP, kind=K.THRUST_ADAPTIVE, g_mps2=self.g, k_a=gains.ka_n_per_m, k_b=gains.kb_ns_per_m,
                            gamma=gains.gamma, p_m12=self.p12, p_m22=self.p22, adaptive=self.adaptive,
                            bounds_on=bounds is not None, m_low_kg=lo, m_high_kg=hi)

    def reset(self) -> None:
        self.mass_est_kg = self.mass0_kg
        self.at_bound = False

    def update(self, e_z_m: float, e_vz_mps: float, acc_d_z_mps2: float, tilt_cos: float,
               dt_s: float, drag_z_n: float = 0.0) -> float:
        """One period of eq. (24) and an Euler step of eq. (25).

        e_z_m, e_vz_mps: z - z_d, z' - z_d' (zup). acc_d_z_mps2: z_d''. tilt_cos:
        cos(phi) cos(theta) of the measured attitude. dt_s: this loop's period. drag_z_n:
        a predicted vertical force (zup, N; fcu.core.kernel.drag_force_z), added back so that m_hat
        does not absorb it (0: the paper's law).
        """
        return self._K.thrust_update(self._s, self._p, float(e_z_m), float(e_vz_mps), float(acc_d_z_mps2),
                                     float(tilt_cos), float(dt_s), float(drag_z_n))

    def status(self) -> ThrustStatus:
        return ThrustStatus(self.mass_est_kg, self.at_bound, self.frozen)


class FixedMassThrust(AdaptiveThrust):
    """eq. (24) with m_hat held at the nominal mass: the CLATC and PD baselines."""

    def __init__(self, gains: ThrustGains, mass_nominal_kg: float, gravity_mps2: float) -> None:
        super().__init__(gains, mass_nominal_kg, gravity_mps2, mass_nominal_kg)

    adaptive = False
