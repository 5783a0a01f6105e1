"""The comparison controllers of Section 4, behind the same thrust/rate law interface.

- CLATC (ref. [34]): the adaptive inertia law (w1_hat, w3_hat) without the disturbance
  estimate, and the thrust law with the mass fixed at its nominal value.
- ASMC (ref. [35]): adaptive sliding mode on altitude and body rates around the nominal
  model; switching gains grow with |s|. boundary_layer = 0 is the sign function.
- PD: the fixed nominal model, no adaptation at all.
- PX4: PX4's multicopter cascade with its hover-thrust estimator (fcu/core/px4_cascade.py).
``build_laws`` returns the (thrust law, rate law) pair of a FlightConfig.
"""

from __future__ import annotations

from fcu.config import AsmcGains, Controller, FlightConfig
from fcu.core.attitude import AdaptiveRateLaw, RateStatus
from fcu.core.blocks import KernelLaw, Slot, Slots, kernel
from fcu.core.px4_cascade import Px4Airframe, Px4HoverThrust, Px4RateControl
from fcu.core.thrust import AdaptiveThrust, FixedMassThrust, ThrustStatus

Vec3 = tuple[float, float, float]


def nominal_w1(inertia_kgm2: Vec3) -> Vec3:
    ix, iy, iz = inertia_kgm2
    return ((iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz)


class SlidingModeThrust(KernelLaw):
    """ASMC altitude: s = e2 + lambda e1,
    u = m0 / (cos phi cos theta) (g + z_d'' - lambda e2 - k s - k_hat sw(s)), k_hat' = gamma |s|
    (sw: the sign function, or sat(s / boundary_layer); fcu.core.kernel.thrust_update; the
    kernel.TS_ASMC and TP_ASMC layouts)."""

    adaptive = True

    def __init__(self, gains: AsmcGains, mass_nominal_kg: float, gravity_mps2: float) -> None:
        K = kernel()
        self._K = K
        self._own_blocks(K.TS_ASMC, K.TP_ASMC)
        self.gains = gains
        self.m0 = mass_nominal_kg
        self._s[K.TS_ASMC.m_hat_kg] = mass_nominal_kg  # the law's mass: the nominal one, fixed
        self.g = gravity_mps2
        self._p[:] = K.pack(K.TP_ASMC, kind=K.THRUST_ASMC, g_mps2=gravity_mps2, lambda_z=gains.lambda_z_per_s,
                            k_z=gains.k_z_per_s, gamma_z=gains.gamma_z, boundary_layer=gains.boundary_layer,
                            m0_kg=mass_nominal_kg)
        self.frozen = False
        self.reset()

    mass_est_kg = Slot("m_hat_kg", writable=False)
    k_hat = Slot("k_hat", doc="the switching gain, m/s^2")
    frozen = Slot("frozen", flag=True)

    def reset(self) -> None:
        self.k_hat = self.gains.k_switch_z0_mps2

    def update(self, e_z_m: float, e_vz_mps: float, acc_d_z_mps2: float, tilt_cos: float,
               dt_s: float) -> float:
        return self._K.thrust_update(self._s, self._p, float(e_z_m), float(e_vz_mps), float(acc_d_z_mps2),
                                     float(tilt_cos), float(dt_s), 0.0)

    def status(self) -> ThrustStatus:
        return ThrustStatus(self.m0, False, self.frozen)


class SlidingModeRateLaw(KernelLaw):
    """ASMC attitude on s = nu2 - nu2_d:
    tau = I0 (-w1_0 f + nu2_d' - K s - k_hat sw(s)), k_hat' = gamma |s| per axis
    (fcu.core.kernel.rate_update; the kernel.RS_ASMC and RP_ASMC layouts)."""

    adaptive = True

    def __init__(self, gains: AsmcGains, inertia_nominal_kgm2: Vec3) -> None:
        K = kernel()
        self._K = K
        self._own_blocks(K.RS_ASMC, K.RP_ASMC)
        self.gains = gains
        self.inertia = inertia_nominal_kgm2
        w1 = nominal_w1(inertia_nominal_kgm2)
        # what a log row reports as w1_hat, w2_hat, w3_hat (status()): the nominal w1, none,
        # the nominal inertia
        self.w1[:], self.w2[:], self.w3[:] = w1, (0.0, 0.0, 0.0), inertia_nominal_kgm2
        self._p[:] = K.pack(K.RP_ASMC, kind=K.RATE_ASMC, k=gains.k_rate_per_s, gamma=gains.gamma_rate,
                            boundary_layer=gains.boundary_layer, inertia_kgm2=inertia_nominal_kgm2, w1_nominal=w1)
        self.frozen = False
        self.reset()

    w1 = Slots("w1_hat")
    w2 = Slots("w2_hat")
    w3 = Slots("w3_hat")
    k_hat = Slots("k_hat", doc="the switching gains per axis, rad/s^2")
    frozen = Slot("frozen", flag=True)

    def reset(self) -> None:
        self.k_hat[:] = self.gains.k_switch0_radps2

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
    if config.controller == Controller.NESTED_ADAPTIVE:
        thrust = AdaptiveThrust(config.thrust, v.mass_nominal_kg, v.gravity_mps2, init.mass_kg)
        rate = AdaptiveRateLaw(config.rate, v.inertia_nominal_kgm2, init.w1, init.w2_radps2,
                               init.w3_kgm2, identifies_inertia=True)
    elif config.controller == Controller.CLATC:
        thrust = FixedMassThrust(config.thrust, v.mass_nominal_kg, v.gravity_mps2)
        rate = AdaptiveRateLaw(config.rate, v.inertia_nominal_kgm2, init.w1, init.w2_radps2,
                               init.w3_kgm2, use_disturbance=False)
    elif config.controller == Controller.ASMC:
        thrust = SlidingModeThrust(config.asmc, v.mass_nominal_kg, v.gravity_mps2)
        rate = SlidingModeRateLaw(config.asmc, v.inertia_nominal_kgm2)
    elif config.controller == Controller.PD:
        thrust = FixedMassThrust(config.thrust, v.mass_nominal_kg, v.gravity_mps2)
        rate = AdaptiveRateLaw(config.rate, v.inertia_nominal_kgm2, nominal_w1(v.inertia_nominal_kgm2),
                               (0.0, 0.0, 0.0), v.inertia_nominal_kgm2, adaptive=False)
    elif config.controller == Controller.PX4_CASCADE:
        # PX4's cascade (fcu/core/px4_cascade.py): the hover-thrust estimator in the thrust slot, the
        # rate PID in the rate slot; FlightCore runs PX4's position and attitude control.
        airframe = Px4Airframe.of(config.px4, v)
        thrust = Px4HoverThrust(config.px4, airframe)
        rate = Px4RateControl(config.px4, airframe, v.inertia_nominal_kgm2, nominal_w1(v.inertia_nominal_kgm2))
    else:  # FlightConfig.__post_init__ rejects anything else
        raise ValueError(config.controller)
    return thrust, rate
