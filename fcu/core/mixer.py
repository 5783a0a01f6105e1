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
The arithmetic is fcu.core.kernel's (mix, limit_motors, lag_update).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fcu.core.blocks import KernelLaw, kernel

Vec4 = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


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


def saturation_from_slots(sat) -> Saturation:
    """The Saturation a kernel report holds (4 floats, kernel.SAT: Saturation's fields in
    their order)."""
    k, shift, scale, saturated = sat.tolist()
    return UNSATURATED if not saturated else Saturation(k, shift, scale, True)


class QuadXMixer:
    def __init__(self, arm_length_m: float, yaw_moment_per_thrust_m: float) -> None:
        self.d = arm_length_m / math.sqrt(2.0)
        self.c = yaw_moment_per_thrust_m

    def wrench_from_motors(self, thrust_n: Vec4) -> tuple[float, Vec3]:
        """Four motor thrusts (N) -> (u in N, tau FLU in N m) (fcu.core.kernel.wrench)."""
        u, tp, tq, tr = kernel().wrench(self.d, self.c, *map(float, thrust_n))
        return u, (tp, tq, tr)

    def motors_from_wrench(self, thrust_n: float, torque_flu_nm: Vec3) -> Vec4:
        """The exact inverse of ``wrench_from_motors`` (no limits): ``mix`` without a limit."""
        return self.mix(thrust_n, torque_flu_nm, None)[0]

    def mix(self, thrust_n: float, torque_flu_nm: Vec3, max_n: float | None,
            raise_max_n: float | None = None) -> tuple[Vec4, Saturation]:
        """Motor thrusts for (u, tau) within [0, max_n]: yaw gives first, then the
        collective, then roll/pitch (thrust and roll/pitch keep the vehicle up and level).
        The arithmetic is fcu.core.kernel.mix.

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
        out, sat = np.empty(4), np.empty(4)
        kernel().mix(self.d, self.c, float(thrust_n), *map(float, torque_flu_nm), max_n is not None,
                      float(max_n or 0.0), raise_max_n is not None, float(raise_max_n or 0.0), out, sat)
        return tuple(out.tolist()), saturation_from_slots(sat)

    def limit_motors(self, thrust_n: Vec4, max_n: float | None,
                     raise_max_n: float | None = None) -> tuple[Vec4, Saturation]:
        """Motor thrusts (N) brought within [0, max_n] with the priority of ``mix``: as they
        are when they fit, else the wrench they make, mixed again."""
        out, sat = np.empty(4), np.empty(4)
        kernel().limit_motors(self.d, self.c, *map(float, thrust_n), max_n is not None, float(max_n or 0.0),
                               raise_max_n is not None, float(raise_max_n or 0.0), out, sat)
        return tuple(out.tolist()), saturation_from_slots(sat)


class LagCompensator(KernelLaw):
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
        K = kernel()
        self._K = K
        self._own_blocks(K.LS, K.LP)  # the motor model and the last report; the parameters
        self._out = np.zeros(4)
        self.mixer = mixer
        self._tau_s, self._max_n, self._boost_max = tau_s, max_n, boost_max
        self._params()
        self.reset()

    # The model's time constant (s), the motor limit (N) and the boost cap: settable between
    # updates (a parameter change), each written through to the kernel's parameters.
    tau_s = property(lambda self: self._tau_s, lambda self, v: self._set("_tau_s", v))
    max_n = property(lambda self: self._max_n, lambda self, v: self._set("_max_n", v))
    boost_max = property(lambda self: self._boost_max, lambda self, v: self._set("_boost_max", v))

    def _set(self, name: str, value) -> None:
        setattr(self, name, value)
        self._params()

    def _params(self) -> None:
        m, K = self.mixer, self._K
        self._p[:] = K.pack(K.LP, tau_s=self._tau_s, limit_on=self._max_n is not None, max_n=self._max_n or 0.0,
                            boost_on=self._boost_max is not None, boost_max=self._boost_max or 0.0,
                            mixer_on=m is not None, arm_d_m=0.0 if m is None else m.d,
                            yaw_c_m=0.0 if m is None else m.c)

    @property
    def model_n(self) -> list[float] | None:
        return self.state_slots("model_n").tolist() if self._s[self.state_layout.model_set] else None

    @property
    def saturation(self) -> Saturation:
        return saturation_from_slots(self.state_slots("sat"))

    def reset(self) -> None:
        self._s[:] = 0.0
        self.state_slots("sat")[:] = (1.0, 0.0, 1.0, 0.0)  # UNSATURATED

    def update(self, desired_n: Vec4, dt_s: float, raise_max_n: float | None = None) -> Vec4:
        """desired_n: the motor thrusts wanted (N, PX4 order); dt_s: the period (s);
        raise_max_n: as for ``QuadXMixer.mix``. Returns the motor commands (N)
        (fcu.core.kernel.lag_update)."""
        out = self._out
        self._K.lag_update(self._s, self._p, *map(float, desired_n), float(dt_s), raise_max_n is not None,
                           float(raise_max_n or 0.0), out)
        return tuple(out.tolist())
