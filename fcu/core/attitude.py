"""Inner loop: the kinematic angle loop and the adaptive rate law of Theorem 2.

Angle loop (DESIGN 3; the paper leaves it open):
    nu2_d = W(eta2) (eta2_d' - K_eta (eta2 - eta2_d)),    W = J2^-1 of eq. (4)
    nu2_d' = W' (eta2_d' - K_eta e_eta) + W (eta2_d'' - K_eta (eta2' - eta2_d'))
with eta2' = J2(eta2) nu2 from the measured rates (the chain rule), or a filtered finite
difference of nu2_d (``derivative = "filtered"``).

eta2_d' and eta2_d'' come with the target (the outer loop's chain rule through a and j
predicted from u / m_hat), or, with ``target_derivative = "difference"``, from backward
differences of eta2_d across successive targets. The prediction is off by
u (1/m_hat - 1/m) whenever m_hat is not the mass (the start, each payload step); the
differences follow the vehicle's real acceleration. Valid only when every inner update
sees a new target (outer rate = inner rate, the paper preset): a held target has no
difference to take.

Rate law, Theorem 2 (eq. 32-33), all matrices diagonal so every product is per axis:
    e = nu2 - nu2_d,  v = K e + w1_hat f(nu2) + w2_hat zeta - nu2_d'
    tau = -w3_hat v                                                    (32)
    w1_hat' = Gamma1 F E,  w2_hat' = Gamma2 Z E,  w3_hat' = Gamma3 E v  (33)
w3_hat estimates the inertia I_M itself (w3_tilde = w3_hat - w3^-1), f = (qr, pr, pq).

Inertia identifier (an option, the practical preset's; issue 20 item 5): w3_hat from the
prediction error of I (angular acceleration) = (torque) instead of eq. (33)'s tracking
error, both sides band-passed, the torque modelled from the motor commands as sent; it fits
only while a system-identification sweep (ArduPilot SYSTEMID's chirp, ``sweep_sample``)
excites the axis, and holds otherwise (``InertiaIdentifier``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fcu.config import AngleGains, InertiaIdGains, RateGains, Sweep
from fcu.core.blocks import KernelLaw, Slot, Slots, kernel
from fcu.core.position import AttitudeTarget

Vec3 = tuple[float, float, float]


def zeta_eq37(t_s: float) -> Vec3:
    """The known disturbance shape of eq. (37): (sin t, sin t, cos t)
    (fcu.core.kernel.zeta_eq37)."""
    return kernel().zeta_eq37(float(t_s))


class AngleLoop(KernelLaw):
    """eta2 -> desired body rates nu2_d and their derivative nu2_d' (fcu.core.kernel.
    angle_update; its state, the previous targets and the filter, laid out as kernel.AS)."""

    def __init__(self, gains: AngleGains, *, target_derivative: str | None = None) -> None:
        """target_derivative: "analytic" or "difference"; None follows
        ``gains.target_derivative`` where the config has it, else "analytic"."""
        if target_derivative not in (None, "analytic", "difference"):
            raise ValueError(f"target_derivative must be 'analytic' or 'difference', got {target_derivative!r}")
        K = kernel()
        self._K = K
        self._own_blocks(K.AS, K.AP)
        self._target_derivative = target_derivative
        self.gains = gains
        self.reset()

    @property
    def gains(self) -> AngleGains:
        return self._gains

    @gains.setter
    def gains(self, gains: AngleGains) -> None:
        # what each update asks of the gains, looked up once per change
        self._gains = gains
        self._difference = self.target_derivative == "difference"
        self._filtered = gains.derivative == "filtered"
        K = self._K
        self._p[:] = K.pack(K.AP, k_eta=gains.k_eta_per_s, difference=self._difference, filtered=self._filtered,
                            filter_hz=gains.derivative_filter_hz)

    @property
    def target_derivative(self) -> str:
        if self._target_derivative is not None:
            return self._target_derivative
        return getattr(self.gains, "target_derivative", "analytic")

    def reset(self) -> None:
        self._s[:] = 0.0

    def update(self, euler_zup_rad: Vec3, rate_flu_radps: Vec3, target: AttitudeTarget,
               dt_s: float) -> tuple[Vec3, Vec3]:
        """Returns (nu2_d, nu2_d'), FLU, rad/s and rad/s^2."""
        return self.update_parts(euler_zup_rad, rate_flu_radps, target.euler_zup_rad,
                                 target.euler_rate_zup_radps, target.euler_acc_zup_radps2, dt_s)

    def update_parts(self, euler_zup_rad: Vec3, rate_flu_radps: Vec3, target_euler_zup_rad: Vec3,
                     target_rate_zup_radps: Vec3, target_acc_zup_radps2: Vec3,
                     dt_s: float) -> tuple[Vec3, Vec3]:
        """``update`` on the target's parts (eta2_d, eta2_d', eta2_d'')."""
        r = self._K.angle_update(self._s, self._p, *map(float, (*euler_zup_rad, *rate_flu_radps,
                                 *target_euler_zup_rad, *target_rate_zup_radps, *target_acc_zup_radps2, dt_s)))
        return (r[0], r[1], r[2]), (r[3], r[4], r[5])


@dataclass(frozen=True, slots=True)
class RateStatus:
    """The adaptation state of the rate law, per axis (p, q, r)."""

    w1_hat: Vec3
    w2_hat_radps2: Vec3
    w3_hat_kgm2: Vec3
    w3_at_bound: tuple[bool, bool, bool]
    frozen: bool


class AdaptiveRateLaw(KernelLaw):
    """Theorem 2 with the practical options (projection of w3_hat, freeze).

    ``use_disturbance = False`` drops w2_hat (the CLATC baseline of ref. [34]);
    ``adaptive = False`` holds every estimate (the fixed-gain PD baseline);
    ``identifies_inertia = True`` (the controller "nested-adaptive") hands w3_hat to the inertia
    identifier while ``gains.inertia_id.enabled``: eq. (33)'s w3_hat line is then off
    (Gamma3 written as 0 into the kernel's gains) and InertiaIdentifier moves w3_hat. The arithmetic
    is fcu.core.kernel.rate_update; the estimates, bound flags and freeze are the state
    (kernel.RS layout: w1, w2, w3 are views of it), the gains the parameters (kernel.RP).
    """

    def __init__(self, gains: RateGains, inertia_nominal_kgm2: Vec3, w1_0: Vec3, w2_0: Vec3,
                 w3_0: Vec3, *, use_disturbance: bool = True, adaptive: bool = True,
                 identifies_inertia: bool = False) -> None:
        K = kernel()
        self._K = K
        self._own_blocks(K.RS, K.RP)
        self.use_disturbance = use_disturbance
        self.adaptive = adaptive
        self.identifies_inertia = identifies_inertia and adaptive
        self._inertia_nominal = tuple(inertia_nominal_kgm2)
        self._init = (tuple(w1_0), tuple(w2_0) if use_disturbance else (0.0, 0.0, 0.0), tuple(w3_0))
        self.set_gains(gains)
        self.frozen = False
        self.reset()

    w1 = Slots("w1_hat", doc="w1_hat (a view of the state)")
    w2 = Slots("w2_hat", doc="w2_hat, rad/s^2 (a view of the state)")
    w3 = Slots("w3_hat", doc="w3_hat, kg m^2 (a view of the state)")
    w3_at_bound = property(lambda self: [bool(b) for b in self.state_slots("w3_at_bound")])
    frozen = Slot("frozen", flag=True, doc="the adaptation is frozen (FlightCore's freeze)")

    def set_gains(self, gains: RateGains) -> None:
        """New gains (a parameter change); the estimates are kept."""
        self.gains = gains
        if gains.inertia_bounds_scale is not None:
            lo, hi = gains.inertia_bounds_scale
            self._w3_lo = tuple(lo * i for i in self._inertia_nominal)
            self._w3_hi = tuple(hi * i for i in self._inertia_nominal)
        else:
            self._w3_lo = self._w3_hi = None
        gamma3 = (0.0, 0.0, 0.0) if self.inertia_identified else gains.gamma3
        K = self._K
        self._p[:] = K.pack(K.RP, kind=K.RATE_ADAPTIVE, k=gains.k_per_s, gamma1=gains.gamma1, gamma2=gains.gamma2,
                            gamma3=gamma3, adaptive=self.adaptive, use_disturbance=self.use_disturbance,
                            bounds_on=self._w3_lo is not None, w3_low=self._w3_lo or (0.0,) * 3,
                            w3_high=self._w3_hi or (0.0,) * 3)

    @property
    def inertia_identified(self) -> bool:
        """w3_hat is the inertia identifier's (not eq. 33's) under the current gains."""
        return self.identifies_inertia and self.gains.inertia_id.enabled

    def reset(self) -> None:
        w1, w2, w3 = (list(v) for v in self._init)
        if self._w3_lo is not None:
            w3 = [min(max(w3[i], self._w3_lo[i]), self._w3_hi[i]) for i in range(3)]
        self.w1[:], self.w2[:], self.w3[:] = w1, w2, w3
        self.state_slots("w3_at_bound")[:] = 0.0

    def update(self, rate_flu_radps: Vec3, rate_d_flu_radps: Vec3, rate_dot_d_flu_radps2: Vec3,
               zeta: Vec3, dt_s: float) -> Vec3:
        """eq. (32) with the current estimates, then an Euler step of eq. (33).

        Returns the body torque tau (FLU, N m)."""
        return self._K.rate_update(self._s, self._p, *map(float, (*rate_flu_radps, *rate_d_flu_radps,
                                   *rate_dot_d_flu_radps2, *zeta, dt_s)))

    def status(self) -> RateStatus:
        S, s = self.state_layout, self._s.tolist()
        w1, w2, w3, b = S.w1_hat, S.w2_hat, S.w3_hat, S.w3_at_bound
        return RateStatus((s[w1], s[w1 + 1], s[w1 + 2]), (s[w2], s[w2 + 1], s[w2 + 2]), (s[w3], s[w3 + 1], s[w3 + 2]),
                          (bool(s[b]), bool(s[b + 1]), bool(s[b + 2])), bool(s[S.frozen]))

    def lyapunov_v(self, e: Vec3, w1_true: Vec3, w2_true: Vec3, inertia_true: Vec3) -> float:
        """V of eq. (35) for given truth: 1/2 e^T e + sum 1/2 Gamma^-1 (w~)^2 (w3 weighted by
        w3 = I^-1). Needs every gamma > 0. For tests and analysis only."""
        g1, g2, g3 = self.gains.gamma1, self.gains.gamma2, self.gains.gamma3
        v = 0.5 * sum(x * x for x in e)
        for i in range(3):
            v += 0.5 * (self.w1[i] - w1_true[i]) ** 2 / g1[i]
            if self.use_disturbance:
                v += 0.5 * (self.w2[i] - w2_true[i]) ** 2 / g2[i]
            v += 0.5 * (self.w3[i] - inertia_true[i]) ** 2 / (g3[i] * inertia_true[i])
        return v


@dataclass(frozen=True, slots=True)
class InertiaIdStatus:
    """The inertia identifier's state per axis (p, q, r): whether the fit ran in the last
    period (the excitation above its threshold), the excitation measure (rms filtered
    angular acceleration, rad/s^2) and the fit's gain P."""

    identifying: tuple[bool, bool, bool]
    excitation_radps2: Vec3
    gain: Vec3


class InertiaIdentifier(KernelLaw):
    """The rate law's inertia identifier (fcu.core.kernel.inertia_id_update): w3_hat, the
    inertia estimate of eq. (32), from a prediction error that includes the motor model.

    Why (issue 20, item 5): eq. (33)'s w3_hat' = Gamma3 e v is driven by whatever makes the
    rate error e, and on a real airframe that is seldom the inertia: the attitude target's
    derivatives predicted from the thrust alone while the rotors' drag also pushes (the
    feed-forward nu2_d' off by about 1 rad/s^2, which K e then cancels), and sensor noise,
    whose K e^2 only ever pushes w3_hat up; at Gamma3 = 1000 these move w3_hat across its
    whole projection range in tens of milliseconds. The identifier instead fits
    I * (angular acceleration) = (torque), both measured, so what the feed-forward gets
    wrong does not enter, and it fits only while there is something to fit (an excitation
    check): without excitation it holds. Its state and parameters are laid out as kernel.IDS
    and IDP; FlightCore has it bind them to its buffers and runs it each inner period
    before the rate law, on the motor commands as sent.
    """

    def __init__(self, gains: InertiaIdGains) -> None:
        K = kernel()
        self._K = K
        self._own_blocks(K.IDS, K.IDP)
        self.gains = gains
        self.reset()

    @property
    def gains(self) -> InertiaIdGains:
        return self._gains

    @gains.setter
    def gains(self, gains: InertiaIdGains) -> None:
        was = getattr(self, "_gains", None)
        self._gains = gains
        K = self._K
        self._p[:] = K.pack(K.IDP, on=gains.enabled, motor_tau_s=gains.motor_tau_s, lowpass_hz=gains.lowpass_hz,
                            highpass_hz=gains.highpass_hz, memory_s=gains.memory_s,
                            excitation_min_radps2=gains.excitation_min_radps2,
                            excitation_window_s=gains.excitation_window_s, p_max=gains.p_max, p_init=gains.p_max,
                            sweep_only=gains.sweep_only)
        if was is not None and was.enabled != gains.enabled:
            self.reset()  # switched on: its filters start from the present, not from when it was last on
        self._s[K.IDS.dt_s] = 0.0  # the filter coefficients follow the new gains

    @property
    def enabled(self) -> bool:
        return self._gains.enabled

    def reset(self) -> None:
        self._s[:] = 0.0

    def status(self) -> InertiaIdStatus:
        K, s = self._K, self._s.tolist()
        axis = [K.IDS.axes + K.IDA.size * i for i in range(3)]
        e = tuple(math.sqrt(max(s[b + K.IDA.excitation], 0.0)) for b in axis)
        return InertiaIdStatus(tuple(bool(s[K.IDS.gate + i]) for i in range(3)), e,
                               tuple(s[b + K.IDA.gain] for b in axis))


def sweep_params(sweep: Sweep, start_s: float) -> list[float]:
    """The kernel's SID block for ``sweep`` started at sim time ``start_s``."""
    tau = 2.0 * math.pi
    K = kernel()
    return K.pack(K.SID, on=True, axis=sweep.axis_index, magnitude_radps=sweep.magnitude_radps,
                  w_start_radps=tau * sweep.f_start_hz, w_stop_radps=tau * sweep.f_stop_hz, fade_in_s=sweep.t_fade_in_s,
                  dwell_s=sweep.dwell_s, record_s=sweep.t_record_s, fade_out_s=sweep.t_fade_out_s, start_s=start_s)


def sweep_sample(sweep: Sweep, start_s: float, t_s: float) -> tuple[float, float]:
    """The sweep's rate offset (rad/s) and its derivative (rad/s^2) at ``t_s``
    (fcu.core.kernel.sweep_sample)."""
    return kernel().sweep_sample(np.array(sweep_params(sweep, start_s)), float(t_s))
