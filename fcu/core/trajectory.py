"""Reference trajectories: flat outputs (position and yaw) with analytic derivatives.

The outer loop needs the position reference up to snap (for the chain-rule derivatives of
the attitude setpoint) and yaw up to its second derivative.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fcu.core.blocks import kernel

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class FlatOutput:
    """A reference sample in zup: position and its derivatives, yaw and its derivatives."""

    pos_zup_m: Vec3
    vel_zup_mps: Vec3 = ZERO3
    acc_zup_mps2: Vec3 = ZERO3
    jerk_zup_mps3: Vec3 = ZERO3
    snap_zup_mps4: Vec3 = ZERO3
    yaw_zup_rad: float = 0.0
    yaw_rate_zup_radps: float = 0.0
    yaw_acc_zup_radps2: float = 0.0


class Reference(Protocol):
    def sample(self, t_s: float) -> FlatOutput: ...


@dataclass(frozen=True, slots=True)
class Hold:
    """A constant setpoint."""

    pos_zup_m: Vec3 = ZERO3
    yaw_zup_rad: float = 0.0

    def sample(self, t_s: float) -> FlatOutput:
        return FlatOutput(self.pos_zup_m, yaw_zup_rad=self.yaw_zup_rad)


@dataclass(frozen=True, slots=True)
class PaperTrajectory:
    """The paper scenario's reference (DESIGN 3), all in zup.

    phase rate w(t) = w_max (1 - exp(-t/tau))^3, x_d = a (1 - cos phase), y_d = a sin phase,
    z_d = z_amp (1 - cos(pi t / z_period_half)), psi_d = yaw_amp (1 - cos(yaw_w t)).
    It starts at rest with zero velocity, acceleration and jerk in x and y.
    """

    radius_m: float = 0.5
    phase_rate_radps: float = 1.0
    ramp_tau_s: float = 0.5
    z_amp_m: float = 0.75
    z_half_period_s: float = 6.0
    yaw_amp_rad: float = 0.25
    yaw_freq_radps: float = 0.5

    def kernel_params(self) -> list[float]:
        """The parameter block of fcu.core.kernel.paper_sample (kernel.TRAJ; its last field,
        2.0, is the exponent of two squares: kernel module docstring)."""
        K = kernel()
        return K.pack(K.TRAJ, radius_m=self.radius_m, phase_rate_radps=self.phase_rate_radps,
                      ramp_tau_s=self.ramp_tau_s, z_amp_m=self.z_amp_m, z_half_period_s=self.z_half_period_s,
                      yaw_amp_rad=self.yaw_amp_rad, yaw_freq_radps=self.yaw_freq_radps, two=2.0)

    def sample(self, t_s: float) -> FlatOutput:
        """phase(t) = integral of w(t), its derivatives to fourth order; x_d and y_d by the
        chain rule through it (fcu.core.kernel.paper_sample, which FlightCore runs inside
        its compiled step)."""
        K = kernel()
        out = np.empty(K.REF.size)
        K.paper_sample(np.array(self.kernel_params()), float(t_s), out)
        return flat_output_from_array(out)


# kernel.REF holds a FlatOutput as its fields in their order, 3 floats each but the yaw's 1
# (tests/unit/test_core_kernel.py holds the two to each other).

def reference_slots(ref: FlatOutput) -> tuple[float, ...]:
    """The 18 floats of kernel.REF for ``ref``."""
    return (*ref.pos_zup_m, *ref.vel_zup_mps, *ref.acc_zup_mps2, *ref.jerk_zup_mps3, *ref.snap_zup_mps4,
            ref.yaw_zup_rad, ref.yaw_rate_zup_radps, ref.yaw_acc_zup_radps2)


def flat_output_from_array(r) -> FlatOutput:
    """A FlatOutput from the 18 floats of kernel.REF."""
    v = r.tolist()
    return FlatOutput((v[0], v[1], v[2]), (v[3], v[4], v[5]), (v[6], v[7], v[8]), (v[9], v[10], v[11]),
                      (v[12], v[13], v[14]), v[15], v[16], v[17])


def reference_from_table(table: dict) -> Reference:
    """A scenario's ``[reference]`` table: ``kind = "paper"`` (DESIGN 3), ``kind = "hold"``
    with ``pos_zup_m`` and ``yaw_zup_rad``, or ``kind = "ground"`` (None: the vehicle is
    flown from the ground link)."""
    from fcu.config import ConfigError

    values = dict(table)
    kind = values.pop("kind", "paper")
    if kind == "ground":
        return None  # flown from the ground link: the shell builds a Commander
    try:
        if kind == "paper":
            return PaperTrajectory(**{k: float(v) for k, v in values.items()})
        if kind == "hold":
            pos = tuple(float(v) for v in values.pop("pos_zup_m", (0.0, 0.0, 0.0)))
            if len(pos) != 3:
                raise ValueError("pos_zup_m must have 3 elements")
            return Hold(pos, float(values.pop("yaw_zup_rad", 0.0)), **values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"reference: {exc}") from None
    raise ConfigError(f"reference.kind must be 'paper' or 'hold', got {kind!r}")
