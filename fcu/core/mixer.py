"""Quad-X mixer: wrench (u, tau) <-> four motor thrusts, and the actuator-lag compensator.

Motor order and spin follow PX4's quad-X (README, "Motors"):
    1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW,
arms at 45 degrees, length L, so each motor sits at (+-d, +-d) with d = L / sqrt(2) (FLU).
A CCW rotor (seen from above) reacts on the body with a torque about -z (zup):
    tau_p = d (-T1 + T2 + T3 - T4)
    tau_q = d (-T1 + T2 - T3 + T4)
    tau_r = c (-T1 - T2 + T3 + T4),    u = T1 + T2 + T3 + T4
with c the yaw moment per newton of thrust (m).
"""

from __future__ import annotations

import math

Vec4 = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]

# (roll sign, pitch sign, yaw sign) per motor, in PX4 quad-X order.
_SIGNS = ((-1.0, -1.0, -1.0), (1.0, 1.0, -1.0), (1.0, -1.0, 1.0), (-1.0, 1.0, 1.0))


class QuadXMixer:
    def __init__(self, arm_length_m: float, yaw_moment_per_thrust_m: float) -> None:
        self.d = arm_length_m / math.sqrt(2.0)
        self.c = yaw_moment_per_thrust_m

    def wrench_from_motors(self, thrust_n: Vec4) -> tuple[float, Vec3]:
        """Four motor thrusts (N) -> (u in N, tau FLU in N m)."""
        t1, t2, t3, t4 = thrust_n
        return (
            t1 + t2 + t3 + t4,
            (self.d * (-t1 + t2 + t3 - t4), self.d * (-t1 + t2 - t3 + t4), self.c * (-t1 - t2 + t3 + t4)),
        )

    def motors_from_wrench(self, thrust_n: float, torque_flu_nm: Vec3) -> Vec4:
        """The exact inverse of ``wrench_from_motors`` (no limits)."""
        a = 0.25 * thrust_n
        bp = 0.25 * torque_flu_nm[0] / self.d
        bq = 0.25 * torque_flu_nm[1] / self.d
        br = 0.25 * torque_flu_nm[2] / self.c
        return tuple(a + s[0] * bp + s[1] * bq + s[2] * br for s in _SIGNS)


def clamp_motors(thrust_n: Vec4, max_n: float | None) -> tuple[Vec4, bool]:
    """Clip each motor to [0, max_n]; returns the thrusts and whether any was clipped."""
    if max_n is None:
        return thrust_n, False
    out = tuple(min(max(t, 0.0), max_n) for t in thrust_n)
    return out, out != tuple(thrust_n)


class LagCompensator:
    """Compensates a first-order motor lag of time constant tau_c (DESIGN 3).

    With ``boost_max = None`` the command inverts the model exactly over one period:
    T_cmd = T_model + (T_des - T_model) / (1 - exp(-dt / tau_c)), the model advancing with
    the clipped command. Its high-frequency gain is 1 / (1 - exp(-dt / tau_c)) (30 at 1 kHz
    and 0.03 s), which rings when the true lag is much shorter than the model's. With
    ``boost_max = N`` it is the lead filter (tau_c s + 1) / (tau_c / N s + 1), whose gain
    above 1 / tau_c levels off at N: T_cmd = T_des + (N - 1) (T_des - lowpass(T_des)).
    Either way the command is clipped to the motor limits.
    """

    def __init__(self, tau_s: float, max_n: float | None, boost_max: float | None = None) -> None:
        self.tau_s = tau_s
        self.max_n = max_n
        self.boost_max = boost_max
        self.model_n: list[float] | None = None

    def reset(self) -> None:
        self.model_n = None

    def _clip(self, t: float) -> float:
        return t if self.max_n is None else min(max(t, 0.0), self.max_n)

    def update(self, desired_n: Vec4, dt_s: float) -> Vec4:
        if self.model_n is None:
            # Assume the motors are already at the first demand (no jump at start).
            self.model_n = list(desired_n)
            return tuple(self._clip(t) for t in desired_n)
        out = []
        if self.boost_max is None:
            a = 1.0 - math.exp(-dt_s / self.tau_s)
            for i in range(4):
                m = self.model_n[i]
                cmd = self._clip(m + (desired_n[i] - m) / a)
                self.model_n[i] = m + (cmd - m) * a
                out.append(cmd)
        else:
            n = self.boost_max
            a = 1.0 - math.exp(-dt_s * n / self.tau_s)  # low-pass of time constant tau_c / N
            for i in range(4):
                lp = self.model_n[i] + (desired_n[i] - self.model_n[i]) * a
                self.model_n[i] = lp
                out.append(self._clip(desired_n[i] + (n - 1.0) * (desired_n[i] - lp)))
        return tuple(out)
