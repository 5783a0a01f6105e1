"""The comparison controllers of Section 4, behind the same thrust/rate law interface.

- CLATC (ref. [34]): the adaptive inertia law (w1_hat, w3_hat) without the disturbance
  estimate, and the thrust law with the mass fixed at its nominal value.
- ASMC (ref. [35]): adaptive sliding mode on altitude and body rates around the nominal
  model; switching gains grow with |s|. boundary_layer = 0 is the sign function.
- PD: the fixed nominal model, no adaptation at all.
- PX4: PX4's multicopter cascade with its hover-thrust estimator (fcu/core/px4.py).
``build_laws`` returns the (thrust law, rate law) pair of a FlightConfig.
"""

from __future__ import annotations

import numpy as np

from fcu.config import AsmcGains, FlightConfig
from fcu.core.attitude import AdaptiveRateLaw, RateStatus
from fcu.core.px4 import Px4Airframe, Px4HoverThrust, Px4RateControl
from fcu.core.thrust import AdaptiveThrust, FixedMassThrust, ThrustStatus

Vec3 = tuple[float, float, float]


def nominal_w1(inertia_kgm2: Vec3) -> Vec3:
    ix, iy, iz = inertia_kgm2
    return ((iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz)


def _kernel():
    from fcu.core import kernel

    return kernel


class SlidingModeThrust:
    """ASMC altitude: s = e2 + lambda e1,
    u = m0 / (cos phi cos theta) (g + z_d'' - lambda e2 - k s - k_hat sw(s)), k_hat' = gamma |s|
    (sw: the sign function, or sat(s / boundary_layer); fcu.core.kernel.thrust_update)."""

    adaptive = True

    def __init__(self, gains: AsmcGains, mass_nominal_kg: float, gravity_mps2: float) -> None:
        K = _kernel()
        self._K = K
        self._s = np.zeros(K.N_XT)  # the law's mass (the nominal one, fixed), k_hat, frozen
        self._p = np.zeros(K.N_PT)
        self.gains = gains
        self.m0 = mass_nominal_kg
        self._s[0] = mass_nominal_kg
        self.g = gravity_mps2
        self._p[:8] = (K.THRUST_ASMC, gravity_mps2, gains.lambda_z_per_s, gains.k_z_per_s,
                       gains.k_switch_z0_mps2, gains.gamma_z, gains.boundary_layer, mass_nominal_kg)
        self.frozen = False
        self.reset()

    mass_est_kg = property(lambda self: float(self._s[0]))
    k_hat = property(lambda self: float(self._s[1]), lambda self, v: self._s.__setitem__(1, v))
    frozen = property(lambda self: bool(self._s[2]),
                      lambda self, v: self._s.__setitem__(2, 1.0 if v else 0.0))

    def reset(self) -> None:
        self.k_hat = self.gains.k_switch_z0_mps2

    def update(self, e_z_m: float, e_vz_mps: float, acc_d_z_mps2: float, tilt_cos: float,
               dt_s: float) -> float:
        return self._K.thrust_update(self._s, self._p, float(e_z_m), float(e_vz_mps), float(acc_d_z_mps2),
                                     float(tilt_cos), float(dt_s), 0.0)

    def status(self) -> ThrustStatus:
        return ThrustStatus(self.m0, False, self.frozen)


class SlidingModeRateLaw:
    """ASMC attitude on s = nu2 - nu2_d:
    tau = I0 (-w1_0 f + nu2_d' - K s - k_hat sw(s)), k_hat' = gamma |s| per axis
    (fcu.core.kernel.rate_update)."""

    adaptive = True

    def __init__(self, gains: AsmcGains, inertia_nominal_kgm2: Vec3) -> None:
        K = _kernel()
        self._K = K
        # what a log row reports as w1_hat, w2_hat, w3_hat (status()): the nominal w1, none,
        # the nominal inertia; then k_hat and the freeze (kernel.X_R layout)
        self._s = np.zeros(K.N_XR)
        self._p = np.zeros(K.N_PR)
        self.gains = gains
        self.inertia = inertia_nominal_kgm2
        w1 = nominal_w1(inertia_nominal_kgm2)
        self._s[0:9] = (*w1, 0.0, 0.0, 0.0, *inertia_nominal_kgm2)
        self._p[:14] = (K.RATE_ASMC, *gains.k_rate_per_s, *gains.gamma_rate, gains.boundary_layer,
                        *inertia_nominal_kgm2, *w1)
        self.frozen = False
        self.reset()

    w1 = property(lambda self: self._s[0:3])
    w2 = property(lambda self: self._s[3:6])
    w3 = property(lambda self: self._s[6:9])
    k_hat = property(lambda self: self._s[9:12])
    frozen = property(lambda self: bool(self._s[12]),
                      lambda self, v: self._s.__setitem__(12, 1.0 if v else 0.0))

    def reset(self) -> None:
        self._s[9:12] = self.gains.k_switch0_radps2

    def update(self, rate_flu_radps: Vec3, rate_d_flu_radps: Vec3, rate_dot_d_flu_radps2: Vec3,
               zeta: Vec3, dt_s: float) -> Vec3:
        return self._K.rate_update(self._s, self._p, *map(float, (*rate_flu_radps, *rate_d_flu_radps,
                                   *rate_dot_d_flu_radps2, *zeta, dt_s)))

    def status(self) -> RateStatus:
        return RateStatus(nominal_w1(self.inertia), (0.0, 0.0, 0.0), tuple(self.inertia), (False,) * 3,
                          self.frozen)


def build_laws(config: FlightConfig):
    """(thrust law, rate law) for ``config.controller``."""
    v, init = config.vehicle, config.initial
    if config.controller == "ours":
        thrust = AdaptiveThrust(config.thrust, v.mass_nominal_kg, v.gravity_mps2, init.mass_kg)
        rate = AdaptiveRateLaw(config.rate, v.inertia_nominal_kgm2, init.w1, init.w2_radps2,
                               init.w3_kgm2, identifies_inertia=True)
    elif config.controller == "clatc":
        thrust = FixedMassThrust(config.thrust, v.mass_nominal_kg, v.gravity_mps2)
        rate = AdaptiveRateLaw(config.rate, v.inertia_nominal_kgm2, init.w1, init.w2_radps2,
                               init.w3_kgm2, use_disturbance=False)
    elif config.controller == "asmc":
        thrust = SlidingModeThrust(config.asmc, v.mass_nominal_kg, v.gravity_mps2)
        rate = SlidingModeRateLaw(config.asmc, v.inertia_nominal_kgm2)
    elif config.controller == "pd":
        thrust = FixedMassThrust(config.thrust, v.mass_nominal_kg, v.gravity_mps2)
        rate = AdaptiveRateLaw(config.rate, v.inertia_nominal_kgm2, nominal_w1(v.inertia_nominal_kgm2),
                               (0.0, 0.0, 0.0), v.inertia_nominal_kgm2, adaptive=False)
    elif config.controller == "px4":
        # PX4's cascade (fcu/core/px4.py): the hover-thrust estimator in the thrust slot, the
        # rate PID in the rate slot; FlightCore runs PX4's position and attitude control.
        airframe = Px4Airframe.of(config.px4, v)
        thrust = Px4HoverThrust(config.px4, airframe)
        rate = Px4RateControl(config.px4, airframe, v.inertia_nominal_kgm2, nominal_w1(v.inertia_nominal_kgm2))
    else:  # FlightConfig.__post_init__ rejects anything else
        raise ValueError(config.controller)
    return thrust, rate
