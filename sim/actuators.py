"""Actuator models: motor commands (N, PX4 quad-X order) -> the wrench on the airframe.

``ideal``: the paper's wrench plant. The four commands are mixed back into (u, tau) exactly,
with no limits and no lag.
``quad_x``: per-motor thrust limits [0, T_max] and a first-order lag T' = (T_cmd - T) / tau_m,
solved exactly within a step (T(t) = T_c + (T_0 - T_c) exp(-t / tau_m)), so the RK4 stages
see the true motor thrust at their own times.

The arithmetic (mixer, lag) is sim/plant_kernel.py's, which the plant runs compiled for a
whole control period; these classes hold the command (``held_cmd_n``), the motor thrusts
(``motor_thrust_n``, written back by the plant after each period) and the parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]


class Airframe:
    """The true quad-X geometry: motor thrusts -> (u, tau FLU). Motor order and spin as PX4's
    quad-X (README, "Motors"). The sim owns its truth; it does not borrow the fcu's mixer."""

    def __init__(self, arm_length_m: float, yaw_moment_per_thrust_m: float) -> None:
        self.d = arm_length_m / math.sqrt(2.0)
        self.c = yaw_moment_per_thrust_m

    def wrench_from_motors(self, thrust_n: Vec4) -> tuple[float, Vec3]:
        from sim.plant_kernel import mix  # not at import: loading a scenario needs no numba

        t1, t2, t3, t4 = thrust_n
        u, tx, ty, tz = mix(float(t1), float(t2), float(t3), float(t4), self.d, self.c)
        return u, (tx, ty, tz)


@dataclass(frozen=True, slots=True)
class ActuatorSpec:
    kind: str = "ideal"  # "ideal" | "quad_x"
    arm_length_m: float = 0.25
    yaw_moment_per_thrust_m: float = 0.016
    motor_thrust_max_n: float | None = None
    motor_tau_s: float = 0.0


class IdealActuators:
    tau_s = 0.0  # no lag: the thrust is the command

    def __init__(self, spec: ActuatorSpec) -> None:
        self.mixer = Airframe(spec.arm_length_m, spec.yaw_moment_per_thrust_m)
        self.held_cmd_n: Vec4 = (0.0, 0.0, 0.0, 0.0)
        self.motor_thrust_n: Vec4 = (0.0, 0.0, 0.0, 0.0)

    def initialise(self, thrust_n: Vec4) -> None:
        self.motor_thrust_n = tuple(thrust_n)

    def command(self, motor_cmd_n: Vec4) -> None:
        self.motor_thrust_n = self.held_cmd_n = tuple(motor_cmd_n)

    def wrench_at(self, t_into_s: float) -> tuple[float, Vec3]:
        return self.mixer.wrench_from_motors(self.held_cmd_n)

    def advance(self, h_s: float) -> None:
        pass


class QuadXActuators:
    def __init__(self, spec: ActuatorSpec) -> None:
        self.mixer = Airframe(spec.arm_length_m, spec.yaw_moment_per_thrust_m)
        self.max_n = spec.motor_thrust_max_n
        self.tau_s = spec.motor_tau_s
        self.motor_thrust_n: Vec4 = (0.0, 0.0, 0.0, 0.0)
        self.held_cmd_n: Vec4 = (0.0, 0.0, 0.0, 0.0)

    def initialise(self, thrust_n: Vec4) -> None:
        self.motor_thrust_n = tuple(thrust_n)
        self.held_cmd_n = tuple(thrust_n)

    def command(self, motor_cmd_n: Vec4) -> None:
        hi = self.max_n if self.max_n is not None else math.inf
        c1, c2, c3, c4 = motor_cmd_n
        # min(max(c, 0.0), hi) each, spelled out (CPython's min/max: the first argument wins
        # a tie), at a quarter of the builtins' cost: this runs every control period
        c1 = 0.0 if 0.0 > c1 else c1
        c2 = 0.0 if 0.0 > c2 else c2
        c3 = 0.0 if 0.0 > c3 else c3
        c4 = 0.0 if 0.0 > c4 else c4
        self.held_cmd_n = (hi if hi < c1 else c1, hi if hi < c2 else c2, hi if hi < c3 else c3,
                           hi if hi < c4 else c4)
        if self.tau_s <= 0.0:
            self.motor_thrust_n = self.held_cmd_n

    def _thrusts_at(self, t_into_s: float) -> Vec4:
        if self.tau_s <= 0.0:
            return self.held_cmd_n
        from sim.plant_kernel import lagged

        a = math.exp(-t_into_s / self.tau_s)
        return tuple(lagged(float(c), float(t0), a)
                     for c, t0 in zip(self.held_cmd_n, self.motor_thrust_n, strict=True))

    def wrench_at(self, t_into_s: float) -> tuple[float, Vec3]:
        return self.mixer.wrench_from_motors(self._thrusts_at(t_into_s))

    def advance(self, h_s: float) -> None:
        self.motor_thrust_n = self._thrusts_at(h_s)


def make_actuators(spec: ActuatorSpec):
    if spec.kind == "ideal":
        return IdealActuators(spec)
    if spec.kind == "quad_x":
        return QuadXActuators(spec)
    raise ValueError(f"actuators.kind must be 'ideal' or 'quad_x', got {spec.kind!r}")
