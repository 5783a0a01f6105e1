"""Quad-X mixer: wrench (u, tau) <-> four motor thrusts, and the actuator-lag compensator.

Motor order and spin follow PX4's quad-X (README, "Motors"):
    1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW,
arms at 45 degrees, length L, so each motor sits at (+-d, +-d) with d = L / sqrt(2) (FLU).
A CCW rotor (seen from above) reacts on the body with a torque about -z (zup):
    tau_p = d (-T1 + T2 + T3 - T4)
    tau_q = d (-T1 + T2 - T3 + T4)
    tau_r = c (-T1 - T2 + T3 + T4),    u = T1 + T2 + T3 + T4
with c the yaw moment per newton of thrust (m).

Within the motor limits [0, T_max] a wrench that does not fit is desaturated in priority
order (``QuadXMixer.mix``): yaw first, then the collective, then roll/pitch together.
Pure Python floats: it runs in the 1 kHz inner loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec4 = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]

# (roll sign, pitch sign, yaw sign) per motor, in PX4 quad-X order.
_SIGNS = ((-1.0, -1.0, -1.0), (1.0, 1.0, -1.0), (1.0, -1.0, 1.0), (-1.0, 1.0, 1.0))


@dataclass(frozen=True, slots=True)
class Saturation:
    """What the motor limits took from a wrench (``QuadXMixer.mix``), in the order it gives.

    yaw_scale: the fraction of tau_r delivered, in [0, 1] (yaw gives first).
    thrust_shift_n: collective delivered minus asked (N): < 0 when the collective is held
    below the top to leave room for roll/pitch (or was asked beyond 4 T_max), > 0 when it is
    raised off the bottom.
    roll_pitch_scale: the fraction of (tau_p, tau_q) delivered, their ratio kept, in [0, 1].
    saturated: the exact motors did not fit in [0, T_max].
    """

    yaw_scale: float = 1.0
    thrust_shift_n: float = 0.0
    roll_pitch_scale: float = 1.0
    saturated: bool = False

    @property
    def yaw_limited(self) -> bool:
        return self.yaw_scale < 1.0

    @property
    def thrust_limited(self) -> bool:
        return self.thrust_shift_n != 0.0

    @property
    def roll_pitch_limited(self) -> bool:
        return self.roll_pitch_scale < 1.0


UNSATURATED = Saturation()


def _fits(thrust_n: Vec4, max_n: float) -> bool:
    t1, t2, t3, t4 = thrust_n
    return 0.0 <= t1 <= max_n and 0.0 <= t2 <= max_n and 0.0 <= t3 <= max_n and 0.0 <= t4 <= max_n


def _yaw_fraction(base: Vec4, br: float, max_n: float) -> float:
    """The largest k in [0, 1] that keeps base + k yaw in [0, max_n], given base inside.

    Yaw moves motors 1, 2 (CCW) by -br and 3, 4 (CW) by +br: one pair rises while the other
    falls, so k is bounded by the highest rising and the lowest falling motor."""
    if br == 0.0:
        return 1.0
    if br > 0.0:
        up, down, m = max(base[2], base[3]), min(base[0], base[1]), br
    else:
        up, down, m = max(base[0], base[1]), min(base[2], base[3]), -br
    return max(0.0, min(1.0, (max_n - up) / m, down / m))


def _with_yaw(a: float, s: float, t: float, yaw: float, max_n: float) -> Vec4:
    # Every part fits by construction; the clip only removes rounding.
    return (
        min(max(a - s - yaw, 0.0), max_n),
        min(max(a + s - yaw, 0.0), max_n),
        min(max(a + t + yaw, 0.0), max_n),
        min(max(a - t + yaw, 0.0), max_n),
    )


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

    def mix(self, thrust_n: float, torque_flu_nm: Vec3, max_n: float | None,
            raise_max_n: float | None = None) -> tuple[Vec4, Saturation]:
        """Motor thrusts for (u, tau) within [0, max_n]: yaw gives first, then the
        collective, then roll/pitch (thrust and roll/pitch keep the vehicle up and level).

        Parameters
        ----------
        thrust_n : collective thrust u (N).
        torque_flu_nm : body torque (tau_p, tau_q, tau_r), FLU (N m).
        max_n : per-motor thrust limit (N); None: unlimited, the exact inverse.
        raise_max_n : the highest collective (N) the desaturation may raise u to, to lift
            motors off zero for roll/pitch (the hover thrust keeps it from making the
            vehicle climb); None: up to 4 max_n. Lowering u is not limited.

        Returns
        -------
        The four thrusts (N, PX4 quad-X order) and what gave. The exact motors when they
        fit. Else, in turn: the largest fraction of tau_r that fits (exact: the motors are
        linear in it); with no yaw and roll/pitch still outside, the collective moves to the
        nearest value that holds them; when none does, roll and pitch are scaled down
        together, as little as the collective's range allows, and the collective sits
        where they fit. Whatever room is left goes to yaw.
        """
        a = 0.25 * thrust_n
        bp = 0.25 * torque_flu_nm[0] / self.d
        bq = 0.25 * torque_flu_nm[1] / self.d
        br = 0.25 * torque_flu_nm[2] / self.c
        # The same operations as motors_from_wrench: bit for bit the same motors when they fit.
        exact = (a - bp - bq - br, a + bp + bq - br, a + bp - bq + br, a - bp + bq + br)
        if max_n is None or _fits(exact, max_n):
            return exact, UNSATURATED
        # Roll/pitch moves motors 1, 2 by -+s and 3, 4 by +-t: at most +-reach about a.
        s, t = bp + bq, bp - bq
        reach = abs(bp) + abs(bq)
        if reach <= a <= max_n - reach:
            k = _yaw_fraction((a - s, a + s, a + t, a - t), br, max_n)
            return _with_yaw(a, s, t, br * k, max_n), Saturation(yaw_scale=k, saturated=True)
        # The collective (per motor) may go anywhere in [0, top].
        top = max_n if raise_max_n is None else min(max_n, max(a, 0.25 * raise_max_n, 0.0))
        scale = 1.0
        if reach <= min(max_n - reach, top):
            a_new = min(max(a, reach), max_n - reach, top)
        else:
            a_new = min(0.5 * max_n, top)  # the widest room: roll/pitch reach a_new each way
            scale = a_new / reach
            s, t = s * scale, t * scale
        k = _yaw_fraction((a_new - s, a_new + s, a_new + t, a_new - t), br, max_n)
        return _with_yaw(a_new, s, t, br * k, max_n), Saturation(k, 4.0 * (a_new - a), scale, True)

    def limit_motors(self, thrust_n: Vec4, max_n: float | None,
                     raise_max_n: float | None = None) -> tuple[Vec4, Saturation]:
        """Motor thrusts (N) brought within [0, max_n] with the priority of ``mix``: as they
        are when they fit, else the wrench they make, mixed again."""
        if max_n is None or _fits(thrust_n, max_n):
            return tuple(thrust_n), UNSATURATED
        u, tau = self.wrench_from_motors(thrust_n)
        return self.mix(u, tau, max_n, raise_max_n)


class LagCompensator:
    """Compensates a first-order motor lag of time constant tau_c (DESIGN 3).

    With ``boost_max = None`` the command inverts the model exactly over one period:
    T_cmd = T_model + (T_des - T_model) / (1 - exp(-dt / tau_c)), the model advancing with
    the limited command. Its high-frequency gain is 1 / (1 - exp(-dt / tau_c)) (30 at 1 kHz
    and 0.03 s), which rings when the true lag is much shorter than the model's. With
    ``boost_max = N`` it is the lead filter (tau_c s + 1) / (tau_c / N s + 1), whose gain
    above 1 / tau_c levels off at N: T_cmd = T_des + (N - 1) (T_des - lowpass(T_des)).
    Either way the command is brought within [0, max_n]: with ``mixer`` given, with the
    mixer's priority (``QuadXMixer.limit_motors``: the boost gives up yaw before roll/pitch,
    as the mixer did), else each motor clipped on its own. A command that fits is passed as
    it is, so nothing changes while the motors are inside their limits. ``saturation`` is
    the report of the last update.
    """

    def __init__(self, tau_s: float, max_n: float | None, boost_max: float | None = None, *,
                 mixer: QuadXMixer | None = None) -> None:
        self.tau_s = tau_s
        self.max_n = max_n
        self.boost_max = boost_max
        self.mixer = mixer
        self.model_n: list[float] | None = None
        self.saturation = UNSATURATED

    def reset(self) -> None:
        self.model_n = None
        self.saturation = UNSATURATED

    def _limit(self, cmd: Vec4, raise_max_n: float | None) -> Vec4:
        if self.mixer is not None:
            out, self.saturation = self.mixer.limit_motors(cmd, self.max_n, raise_max_n)
            return out
        if self.max_n is None:
            return cmd
        out = tuple(min(max(t, 0.0), self.max_n) for t in cmd)
        self.saturation = UNSATURATED if out == cmd else Saturation(saturated=True)
        return out

    def update(self, desired_n: Vec4, dt_s: float, raise_max_n: float | None = None) -> Vec4:
        """desired_n: the motor thrusts wanted (N, PX4 order); dt_s: the period (s);
        raise_max_n: as for ``QuadXMixer.mix``. Returns the motor commands (N)."""
        if self.model_n is None:
            # Assume the motors are already at the first demand (no jump at start).
            self.model_n = list(desired_n)
            return self._limit(tuple(desired_n), raise_max_n)
        model = self.model_n
        if self.boost_max is None:
            a = 1.0 - math.exp(-dt_s / self.tau_s)
            out = self._limit(tuple(model[i] + (desired_n[i] - model[i]) / a for i in range(4)),
                              raise_max_n)
            for i in range(4):
                model[i] += (out[i] - model[i]) * a
            return out
        n = self.boost_max
        a = 1.0 - math.exp(-dt_s * n / self.tau_s)  # low-pass of time constant tau_c / N
        for i in range(4):
            model[i] += (desired_n[i] - model[i]) * a
        return self._limit(tuple(desired_n[i] + (n - 1.0) * (desired_n[i] - model[i]) for i in range(4)),
                           raise_max_n)
