"""Outer position loop: the virtual PD of eq. (9) and the attitude setpoint of eq. (19).

U = a_d - K_D (v - v_d) - K_P (p - p_d) is the commanded acceleration (zup). phi_d and
theta_d follow from U and the commanded yaw (eq. 19). The inner loop also needs the first
and second time derivatives of (phi_d, theta_d); they are computed by the chain rule from
    U'  = j_d - K_D (a - a_d) - K_P (v - v_d)
    U'' = s_d - K_D (j - j_d) - K_P (a - a_d)
never by a finite difference across the slower outer loop. a and j are the vehicle's
acceleration and jerk predicted from the thrust model (FlightCore: a = -g z_e + R z_e u/m_hat,
j = R (nu2 x z_e) u/m_hat). Assuming a = U instead looks simpler but is unstable whenever
K_eta < K_D: the attitude error then feeds the derivative with the wrong sign.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fcu.config import PositionGains
from fcu.core.blocks import KernelLaw, kernel
from fcu.core.trajectory import FlatOutput, reference_slots

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """Desired ZYX Euler angles in zup and their first two time derivatives."""

    euler_zup_rad: Vec3
    euler_rate_zup_radps: Vec3
    euler_acc_zup_radps2: Vec3
    accel_cmd_zup_mps2: Vec3  # U of eq. (9)

    def extrapolated(self, dt_s: float) -> AttitudeTarget:
        """The target dt_s after it was computed, along its own second-order expansion: the
        inner loop's view of it between outer updates (dt_s = 0 is the zero-order hold)."""
        if dt_s == 0.0:
            return self
        e, d = extrapolate(self.euler_zup_rad, self.euler_rate_zup_radps, self.euler_acc_zup_radps2, dt_s)
        return AttitudeTarget(e, d, self.euler_acc_zup_radps2, self.accel_cmd_zup_mps2)


def target_parts(t) -> tuple[Vec3, Vec3, Vec3, Vec3]:
    """An AttitudeTarget's fields from the 12 floats of kernel.TGT (its fields in their
    order, 3 each)."""
    r = t.tolist()
    return (r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8]), (r[9], r[10], r[11])


def extrapolate(e: Vec3, d: Vec3, dd: Vec3, dt_s: float) -> tuple[Vec3, Vec3]:
    """Angles e and rates d dt_s later along the second-order expansion with dd
    (``AttitudeTarget.extrapolated``; fcu.core.kernel.extrapolate)."""
    r = kernel().extrapolate(*map(float, (*e, *d, *dd, dt_s)))
    return (r[0], r[1], r[2]), (r[3], r[4], r[5])


def attitude_from_accel(
    U: Vec3, dU: Vec3, ddU: Vec3, yaw: tuple[float, float, float], g: float
) -> tuple[Vec3, Vec3, Vec3]:
    """eq. (19) and its first two derivatives (fcu.core.kernel.attitude_from_accel).

    With a = U1 cos psi + U2 sin psi, b = U1 sin psi - U2 cos psi, c = U3 + g (held at 0.1 g
    below it, a commanded fall faster than 0.9 g): theta = atan2(a, c), phi = asin(b / n),
    n = |(U1, U2, c)|, and their derivatives by the chain rule.

    Parameters
    ----------
    U, dU, ddU : commanded acceleration (zup, m/s^2) and its derivatives.
    yaw : (psi_d, psi_d', psi_d''), rad, rad/s, rad/s^2.
    g : gravity, m/s^2.

    Returns
    -------
    (phi_d, theta_d, psi_d) and their first and second derivatives.
    """
    r = kernel().attitude_from_accel(*map(float, (*U, *dU, *ddU, *yaw, g)))
    return (r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8])


def limit_tilt(U, dU, ddU, tilt_max_rad: float, g: float):
    """Scale the horizontal part of U so that the thrust direction (U1, U2, U3 + g) tilts at
    most tilt_max_rad, keeping its direction and the vertical part (altitude first): the
    attitude target stays on the path the PD asks for, and its rate is the derivative of
    the scaled vector (the second derivative is scaled, not differentiated through the
    limit). Clipping phi_d and theta_d one by one instead turns the thrust off the path and
    zeroes their rates, which destabilised fast segments. (fcu.core.kernel.limit_tilt)"""
    r = kernel().limit_tilt(*map(float, (*U, *dU, *ddU, tilt_max_rad, g)))
    return [r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]


class PositionLoop(KernelLaw):
    """Virtual PD (eq. 9) -> attitude target (eq. 19). No state but the gains, unless
    ``gains.ki_per_s3`` adds integral action (an option, off in the paper's law):

        U = a_d - K_D (v - v_d) - K_P (p - p_d) - I,  I' = K_I (p - p_d), |I_i| <= I_max

    I estimates the steady force per unit mass the PD would leave an offset against (drag in
    a steady wind). It enters U but not U', U'' (a slow state; its derivative K_I e_p is
    small next to the PD's), and it is held while ``integrate`` is False (landed, disarmed).
    """

    def __init__(self, gains: PositionGains, gravity_mps2: float) -> None:
        K = kernel()
        self._K = K
        self._own_blocks(K.PS, K.PP)  # the integral; the gains
        self._out = np.zeros(K.TGT.size)
        self.g = gravity_mps2
        self.gains = gains

    @property
    def gains(self) -> PositionGains:
        return self._gains

    @gains.setter
    def gains(self, gains: PositionGains) -> None:
        self._gains = gains
        ki = gains.ki_per_s3
        tilt = gains.tilt_max_rad
        K = self._K
        self._p[:] = K.pack(K.PP, k_p=gains.kp_per_s2, k_d=gains.kd_per_s, integral_on=ki is not None,
                            k_i=ki or (0.0,) * 3, integral_max_mps2=gains.integral_max_mps2, tilt_on=tilt is not None,
                            tilt_max_rad=tilt or 0.0, g_mps2=self.g)

    @property
    def integral_mps2(self) -> list[float]:
        return self.state_slots("integral_mps2").tolist()

    def reset(self) -> None:
        self._s[:] = 0.0

    def update(
        self, pos_zup_m: Vec3, vel_zup_mps: Vec3, acc_zup_mps2: Vec3, jerk_zup_mps3: Vec3,
        ref: FlatOutput, dt_s: float = 0.0, integrate: bool = True,
    ) -> AttitudeTarget:
        """acc_zup_mps2, jerk_zup_mps3: the vehicle's predicted acceleration and jerk.
        dt_s: this loop's period (only the integral action uses it)."""
        return AttitudeTarget(*self.update_parts(pos_zup_m, vel_zup_mps, acc_zup_mps2, jerk_zup_mps3,
                                                 ref, dt_s, integrate))

    def update_parts(
        self, pos_zup_m: Vec3, vel_zup_mps: Vec3, acc_zup_mps2: Vec3, jerk_zup_mps3: Vec3,
        ref: FlatOutput, dt_s: float = 0.0, integrate: bool = True,
    ) -> tuple[Vec3, Vec3, Vec3, Vec3]:
        """``update`` without the AttitudeTarget: (eta2_d, eta2_d', eta2_d'', U)
        (fcu.core.kernel.position_update; FlightCore runs it inside its compiled step)."""
        def f3(v):
            return (float(v[0]), float(v[1]), float(v[2]))

        refv = np.array(reference_slots(ref), dtype=float)
        o = self._out
        self._K.position_update(self._s, self._p, f3(pos_zup_m), f3(vel_zup_mps), f3(acc_zup_mps2),
                                f3(jerk_zup_mps3), refv, float(dt_s), bool(integrate), o)
        return target_parts(o)
