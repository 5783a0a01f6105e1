"""Flight-controller configuration: frozen dataclasses and the presets of DESIGN 3.

Every gain and limit lives here, in SI units named in the field. A change (a PARAM_SET, a
scenario override) builds a new config with ``dataclasses.replace``; the laws never see a
parameter name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, is_dataclass, replace
from enum import StrEnum
from typing import Any, Literal

Vec3 = tuple[float, float, float]


class Controller(StrEnum):
    """The control law FlightCore flies (``FlightConfig.controller``; fcu.core.baselines).
    Values are the names scenarios, campaign specs and ``--controller`` write, so a TOML
    string or a comparison with one (``controller == "px4-cascade"``) keeps working. The
    names before issue 23 (``CONTROLLER_ALIASES``: "ours", "px4") are taken for the new."""

    # the paper's nested adaptive cascade: eq. 9/19, the mass law (Thm 1), the rate law (Thm 2)
    NESTED_ADAPTIVE = "nested-adaptive"
    CLATC = "clatc"  # ref. [34]: the adaptive inertia law without the disturbance estimate, fixed mass
    ASMC = "asmc"  # ref. [35]: adaptive sliding mode on altitude and body rates
    PD = "pd"  # the fixed nominal model, no adaptation
    PX4_CASCADE = "px4-cascade"  # PX4's multicopter cascade with its hover-thrust estimator (fcu/core/px4_cascade.py)

    @classmethod
    def _missing_(cls, value):
        return cls.__members__.get(CONTROLLER_ALIASES.get(value, ""), None)


# the controllers' earlier names, still accepted wherever a controller is named (CLI, TOML,
# campaign specs); what is written (run names, CSVs, summaries) is the new name
CONTROLLER_ALIASES = {"ours": "NESTED_ADAPTIVE", "px4": "PX4_CASCADE"}
CONTROLLERS = tuple(c.value for c in Controller)  # the names, as the CLI offers them
CONTROLLER_CHOICES = CONTROLLERS + tuple(CONTROLLER_ALIASES)  # what a --controller accepts


def controller_named(name: str) -> Controller:
    """The controller ``name`` (or its earlier alias) names; ConfigError listing the names."""
    try:
        return Controller(name)
    except ValueError:
        raise ConfigError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)} "
                          f"(or the earlier {', '.join(CONTROLLER_ALIASES)})") from None


MASS_LAWS = ("lyapunov", "paper")
PRESETS = ("paper", "practical")


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the field."""


def _positive(name: str, *values: float) -> None:
    for v in values:
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
            raise ConfigError(f"{name} must be positive and finite, got {v!r}")


def _non_negative(name: str, *values: float) -> None:
    for v in values:
        if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
            raise ConfigError(f"{name} must be >= 0 and finite, got {v!r}")


@dataclass(frozen=True, slots=True)
class VehicleModel:
    """What the controller assumes of the airframe (nominal values, never the truth)."""

    mass_nominal_kg: float = 2.33
    inertia_nominal_kgm2: Vec3 = (0.16, 0.16, 0.32)
    gravity_mps2: float = 9.8
    arm_length_m: float = 0.25
    yaw_moment_per_thrust_m: float = 0.016
    motor_thrust_max_n: float | None = None  # None: unlimited (ideal wrench actuators)

    def __post_init__(self) -> None:
        _positive("vehicle.mass_nominal_kg", self.mass_nominal_kg)
        _positive("vehicle.inertia_nominal_kgm2", *self.inertia_nominal_kgm2)
        _positive("vehicle.gravity_mps2", self.gravity_mps2)
        _positive("vehicle.arm_length_m", self.arm_length_m)
        _positive("vehicle.yaw_moment_per_thrust_m", self.yaw_moment_per_thrust_m)
        if self.motor_thrust_max_n is not None:
            _positive("vehicle.motor_thrust_max_n", self.motor_thrust_max_n)


@dataclass(frozen=True, slots=True)
class PositionGains:
    """Virtual PD of eq. (9) and the attitude extraction of eq. (19)."""

    kp_per_s2: Vec3 = (500.0, 500.0, 500.0)
    kd_per_s: Vec3 = (500.0, 500.0, 500.0)
    tilt_max_rad: float | None = None  # None: no limit on phi_d, theta_d (the paper)
    # Integral action: U -= K_I int(p - p_d) dt, per axis (1/s^3), the integral's acceleration
    # clamped to +-integral_max_mps2 per axis (anti-windup). None: the paper's PD.
    ki_per_s3: Vec3 | None = None
    integral_max_mps2: float = 2.0

    def __post_init__(self) -> None:
        _positive("position.kp_per_s2", *self.kp_per_s2)
        _positive("position.kd_per_s", *self.kd_per_s)
        if self.ki_per_s3 is not None:
            if not isinstance(self.ki_per_s3, tuple) or len(self.ki_per_s3) != 3:
                raise ConfigError(f"position.ki_per_s3 must be 3 numbers or None, got {self.ki_per_s3!r}")
            _non_negative("position.ki_per_s3", *self.ki_per_s3)
        _positive("position.integral_max_mps2", self.integral_max_mps2)
        if self.tilt_max_rad is not None and not 0.0 < self.tilt_max_rad < math.pi / 2:
            raise ConfigError(f"position.tilt_max_rad must be in (0, pi/2), got {self.tilt_max_rad!r}")


@dataclass(frozen=True, slots=True)
class ThrustGains:
    """Adaptive thrust law, Theorem 1 (eq. 24-25)."""

    ka_n_per_m: float = 500.0
    kb_ns_per_m: float = 500.0
    gamma: float = 100.0
    mass_law: Literal["lyapunov", "paper"] = "lyapunov"
    q_diag: tuple[float, float] = (1.0, 1.0)  # Q of P_m A_m + A_m^T P_m = -Q (lyapunov law)
    mass_bounds_kg: tuple[float, float] | None = None  # projection of m_hat; None: none
    # Rotor-drag feedforward (fcu/core/kernel.py, drag_force_z): the airframe's identified
    # lumped rotor drag, in-plane k_d and axial k_z at the nominal weight, N/(m/s). The thrust
    # law adds back the vertical drag it predicts, so m_hat does not absorb it. None: off.
    drag_kd_n_per_mps: float | None = None
    drag_kz_n_per_mps: float | None = None

    def __post_init__(self) -> None:
        if (self.drag_kd_n_per_mps is None) != (self.drag_kz_n_per_mps is None):
            raise ConfigError("thrust.drag_kd_n_per_mps and thrust.drag_kz_n_per_mps are set together, "
                              f"got {self.drag_kd_n_per_mps!r}, {self.drag_kz_n_per_mps!r}")
        if self.drag_kd_n_per_mps is not None:
            _positive("thrust.drag_kd_n_per_mps", self.drag_kd_n_per_mps)
            _non_negative("thrust.drag_kz_n_per_mps", self.drag_kz_n_per_mps)
        _positive("thrust.ka_n_per_m", self.ka_n_per_m)
        _positive("thrust.kb_ns_per_m", self.kb_ns_per_m)
        _positive("thrust.gamma", self.gamma)
        _positive("thrust.q_diag", *self.q_diag)
        if self.mass_law not in MASS_LAWS:
            raise ConfigError(f"thrust.mass_law must be one of {MASS_LAWS}, got {self.mass_law!r}")
        if self.mass_bounds_kg is not None:
            lo, hi = self.mass_bounds_kg
            _positive("thrust.mass_bounds_kg", lo, hi)
            if lo >= hi:
                raise ConfigError(f"thrust.mass_bounds_kg must be (low, high), got {self.mass_bounds_kg!r}")


@dataclass(frozen=True, slots=True)
class AngleGains:
    """Kinematic angle loop nu2_d = J2^-1 (eta2_d' - K_eta (eta2 - eta2_d)) (DESIGN 3).

    derivative: how nu2_d' is formed. "chain": exact chain rule through J2^-1 with the outer
    loop's analytic eta2_d', eta2_d''. "filtered": a finite difference of nu2_d through a
    first-order low-pass of bandwidth derivative_filter_hz.
    target_hold: how the inner loop sees the attitude target between outer updates: "zoh"
    holds it; "extrapolate" follows its own derivatives from the outer update on.
    """

    k_eta_per_s: Vec3 = (100.0, 100.0, 100.0)
    derivative: Literal["chain", "filtered"] = "chain"
    derivative_filter_hz: float = 50.0
    target_hold: Literal["zoh", "extrapolate"] = "zoh"
    # eta2_d', eta2_d'': "analytic" from the outer loop (a, j predicted from u / m_hat), or
    # "difference": backward differences of eta2_d (needs outer rate = inner rate; issue 12)
    target_derivative: Literal["analytic", "difference"] = "analytic"

    def __post_init__(self) -> None:
        _positive("angle.k_eta_per_s", *self.k_eta_per_s)
        _positive("angle.derivative_filter_hz", self.derivative_filter_hz)
        if self.derivative not in ("chain", "filtered"):
            raise ConfigError(f"angle.derivative must be 'chain' or 'filtered', got {self.derivative!r}")
        if self.target_derivative not in ("analytic", "difference"):
            raise ConfigError(
                f"angle.target_derivative must be 'analytic' or 'difference', got {self.target_derivative!r}")
        if self.target_hold not in ("zoh", "extrapolate"):
            raise ConfigError(f"angle.target_hold must be 'zoh' or 'extrapolate', got {self.target_hold!r}")


@dataclass(frozen=True, slots=True)
class InertiaIdGains:
    """The inertia identifier, an option of the rate law (fcu.core.attitude.InertiaIdentifier).

    With it the controller "nested-adaptive" takes w3_hat (the inertia, kg m^2) from a prediction error
    instead of eq. (33)'s tracking error: per axis a recursive least-squares fit of
    I (filtered angular acceleration) = (filtered torque), the torque modelled from the motor
    commands as sent through a first-order motor model of ``motor_tau_s``. Both sides go
    through the same band-pass (``highpass_hz`` first order, ``lowpass_hz`` second order),
    the fit forgets with ``memory_s`` while it runs and runs only while the filtered
    acceleration's rms over ``excitation_window_s`` exceeds ``excitation_min_radps2`` (a
    persistence-of-excitation check) and, with ``sweep_only``, while a system-identification
    sweep (``Sweep``) excites that axis: without excitation the estimate holds. It stops
    while the shell freezes adaptation (disarmed, landed), not on saturation: the torque it
    fits is the one the motors were sent, limits included. ``p_max``
    caps the fit's gain P (1/(rad/s^2)^2: P = 1 / sum of phi^2 over the memory) and is where
    it starts (with ``sweep_only``, at each sweep: each sweep is a fresh experiment from the
    current estimate; the filters run all along, so none starts on a transient): one sample
    at the threshold
    moves the estimate by at most
    p_max phi^2 / (1 + p_max phi^2) of the way to that sample's own fit (0.2 % at 0.3 rad/s^2).
    """

    enabled: bool = False
    motor_tau_s: float = 0.03
    lowpass_hz: float = 4.0
    highpass_hz: float = 0.2
    memory_s: float = 2.0
    excitation_min_radps2: float = 0.3
    excitation_window_s: float = 0.5
    p_max: float = 0.02
    sweep_only: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"rate.inertia_id.enabled must be true or false, got {self.enabled!r}")
        if not isinstance(self.sweep_only, bool):
            raise ConfigError(f"rate.inertia_id.sweep_only must be true or false, got {self.sweep_only!r}")
        _positive("rate.inertia_id.motor_tau_s", self.motor_tau_s)
        _positive("rate.inertia_id.lowpass_hz", self.lowpass_hz)
        _positive("rate.inertia_id.highpass_hz", self.highpass_hz)
        if not self.highpass_hz < self.lowpass_hz:
            raise ConfigError(f"rate.inertia_id.highpass_hz ({self.highpass_hz!r}) must be below "
                              f"rate.inertia_id.lowpass_hz ({self.lowpass_hz!r})")
        _positive("rate.inertia_id.memory_s", self.memory_s)
        _positive("rate.inertia_id.excitation_min_radps2", self.excitation_min_radps2)
        _positive("rate.inertia_id.excitation_window_s", self.excitation_window_s)
        _positive("rate.inertia_id.p_max", self.p_max)


SWEEP_AXES = ("roll", "pitch", "yaw")


@dataclass(frozen=True, slots=True)
class Sweep:
    """A system-identification sweep (ArduPilot's SYSTEMID mode and its SID_* parameters):
    a sine added to one axis' body-rate target (and its derivative to the rate law's
    feed-forward), dwelling two cycles at ``f_start_hz``, then sweeping exponentially to
    ``f_stop_hz`` by ``t_record_s`` after its start, faded in over ``t_fade_in_s`` and out
    over the last ``t_fade_out_s`` (fcu.core.kernel.sweep_sample)."""

    axis: Literal["roll", "pitch", "yaw"] = "roll"
    magnitude_radps: float = 0.5
    f_start_hz: float = 0.7
    f_stop_hz: float = 2.0
    t_fade_in_s: float = 1.0
    t_record_s: float = 8.0
    t_fade_out_s: float = 1.0

    def __post_init__(self) -> None:
        if self.axis not in SWEEP_AXES:
            raise ConfigError(f"sysid.axis must be one of {SWEEP_AXES}, got {self.axis!r}")
        _positive("sysid.magnitude_radps", self.magnitude_radps)
        _positive("sysid.f_start_hz", self.f_start_hz)
        _positive("sysid.f_stop_hz", self.f_stop_hz)
        _non_negative("sysid.t_fade_in_s", self.t_fade_in_s)
        _non_negative("sysid.t_fade_out_s", self.t_fade_out_s)
        _positive("sysid.t_record_s", self.t_record_s)
        if not self.t_record_s > self.dwell_s:
            raise ConfigError(f"sysid.t_record_s ({self.t_record_s!r}) must exceed the dwell of two cycles at "
                              f"f_start_hz ({self.dwell_s:g} s)")
        if self.t_fade_in_s + self.t_fade_out_s > self.t_record_s:
            raise ConfigError("sysid.t_fade_in_s + t_fade_out_s must not exceed t_record_s")

    @property
    def dwell_s(self) -> float:
        """Two cycles at the start frequency (ArduPilot's time_const_freq)."""
        return 2.0 / self.f_start_hz

    @property
    def axis_index(self) -> int:
        return SWEEP_AXES.index(self.axis)


@dataclass(frozen=True, slots=True)
class ScheduledSweep:
    """A sweep started at sim time ``t_s`` (a scenario's ``[[fcu.excitation]]`` entry)."""

    t_s: float
    sweep: Sweep

    def __post_init__(self) -> None:
        _non_negative("excitation.t_s", self.t_s)


@dataclass(frozen=True, slots=True)
class RateGains:
    """Adaptive rate law, Theorem 2 (eq. 32-33), and its practical options.

    inertia_bounds_scale: projection of w3_hat to [lo, hi] x nominal inertia (None: none).
    lag_comp_tau_s: invert a first-order motor model of this time constant (None: off).
    lag_comp_boost_max: cap on the compensator's high-frequency gain (mixer.LagCompensator).
    inertia_id: the inertia identifier (off unless ``inertia_id.enabled``).
    """

    k_per_s: Vec3 = (1000.0, 1000.0, 1000.0)
    gamma1: Vec3 = (1e4, 1e4, 1e4)
    gamma2: Vec3 = (5e4, 5e4, 5e4)
    gamma3: Vec3 = (1e4, 1e4, 1e4)
    inertia_bounds_scale: tuple[float, float] | None = None
    lag_comp_tau_s: float | None = None
    lag_comp_boost_max: float | None = None  # None: exact one-period inversion
    inertia_id: InertiaIdGains = field(default_factory=InertiaIdGains)

    def __post_init__(self) -> None:
        _positive("rate.k_per_s", *self.k_per_s)
        if not isinstance(self.inertia_id, InertiaIdGains):
            raise ConfigError(f"rate.inertia_id must be a table, got {self.inertia_id!r}")
        if self.lag_comp_boost_max is not None and not self.lag_comp_boost_max >= 1.0:
            raise ConfigError(f"rate.lag_comp_boost_max must be >= 1, got {self.lag_comp_boost_max!r}")
        _non_negative("rate.gamma1", *self.gamma1)
        _non_negative("rate.gamma2", *self.gamma2)
        _non_negative("rate.gamma3", *self.gamma3)
        if self.inertia_bounds_scale is not None:
            lo, hi = self.inertia_bounds_scale
            _positive("rate.inertia_bounds_scale", lo, hi)
            if lo >= hi:
                raise ConfigError(
                    f"rate.inertia_bounds_scale must be (low, high), got {self.inertia_bounds_scale!r}"
                )
        if self.lag_comp_tau_s is not None:
            _positive("rate.lag_comp_tau_s", self.lag_comp_tau_s)


@dataclass(frozen=True, slots=True)
class AsmcGains:
    """Adaptive sliding mode baseline (the paper's ref. [35]).

    Altitude: s_z = e_z' + lambda_z e_z; attitude: s = nu2 - nu2_d (the angle loop makes it
    e_eta' + K_eta e_eta). Switching gains adapt as k' = gamma |s|. boundary_layer = 0 is the
    sign function; > 0 replaces it by sat(s / boundary_layer).
    """

    lambda_z_per_s: float = 20.0
    k_z_per_s: float = 20.0
    k_switch_z0_mps2: float = 1.0
    gamma_z: float = 50.0
    k_rate_per_s: Vec3 = (50.0, 50.0, 50.0)
    k_switch0_radps2: Vec3 = (5.0, 5.0, 5.0)
    gamma_rate: Vec3 = (500.0, 500.0, 500.0)
    boundary_layer: float = 0.0

    def __post_init__(self) -> None:
        _positive("asmc.lambda_z_per_s", self.lambda_z_per_s)
        _non_negative("asmc.k_z_per_s", self.k_z_per_s)
        _non_negative("asmc.k_switch_z0_mps2", self.k_switch_z0_mps2)
        _non_negative("asmc.gamma_z", self.gamma_z)
        _non_negative("asmc.k_rate_per_s", *self.k_rate_per_s)
        _non_negative("asmc.k_switch0_radps2", *self.k_switch0_radps2)
        _non_negative("asmc.gamma_rate", *self.gamma_rate)
        _non_negative("asmc.boundary_layer", self.boundary_layer)


@dataclass(frozen=True, slots=True)
class Px4Gains:
    """PX4's multicopter cascade (controller "px4-cascade", fcu/core/px4_cascade.py) with PX4's default
    parameters, named after them (PX4-Autopilot, src/modules/mc_pos_control/
    multicopter_*_params.c, mc_att_control_params.c, mc_rate_control_params.c,
    mc_hover_thrust_estimator/hover_thrust_estimator_params.c, sensors/.../imu_gyro_params.c).

    Position and velocity gains are in acceleration units (the *_ACC parameters) and need no
    conversion. Thrust is normalised: 1 = four motors at motor_thrust_max_n (an airframe
    without a thrust limit uses unlimited_thrust_to_weight x the nominal weight). The rate
    controller's output is PX4's normalised torque; it becomes N m through the angular
    acceleration one unit gives on the airframe PX4's defaults are tuned for (ref_*, PX4's
    SITL x500: the gz model's mass 2 kg, inertia, rotors at +-0.174 m, 8.55 N per rotor),
    times this airframe's nominal inertia (torque_scaling = "reference"), so the rate loop
    keeps the bandwidth PX4 tuned; "max_torque" scales by this airframe's own maximum
    torque instead (2 T_max d roll/pitch, 2 T_max c yaw), as PX4 would fly it untuned.
    """

    xy_p_per_s: float = 0.95  # MPC_XY_P
    z_p_per_s: float = 1.0  # MPC_Z_P
    xy_vel_p_per_s: float = 1.8  # MPC_XY_VEL_P_ACC
    xy_vel_i_per_s2: float = 0.4  # MPC_XY_VEL_I_ACC
    xy_vel_d: float = 0.2  # MPC_XY_VEL_D_ACC
    z_vel_p_per_s: float = 4.0  # MPC_Z_VEL_P_ACC
    z_vel_i_per_s2: float = 2.0  # MPC_Z_VEL_I_ACC
    z_vel_d: float = 0.0  # MPC_Z_VEL_D_ACC
    vel_xy_max_mps: float = 12.0  # MPC_XY_VEL_MAX
    vel_up_max_mps: float = 3.0  # MPC_Z_VEL_MAX_UP
    vel_down_max_mps: float = 1.5  # MPC_Z_VEL_MAX_DN
    thr_hover: float | None = None  # MPC_THR_HOVER (0.5); None: the airframe's m0 g / (4 T_max)
    thr_min: float = 0.12  # MPC_THR_MIN
    thr_max: float = 1.0  # MPC_THR_MAX
    thr_xy_margin: float = 0.3  # MPC_THR_XY_MARG
    tilt_max_rad: float = math.radians(45.0)  # MPC_TILTMAX_AIR
    use_hte: bool = True  # MPC_USE_HTE
    att_p_per_s: Vec3 = (6.5, 6.5, 2.8)  # MC_ROLL_P, MC_PITCH_P, MC_YAW_P
    yaw_weight: float = 0.4  # MC_YAW_WEIGHT
    rate_max_radps: Vec3 = (math.radians(220.0), math.radians(220.0), math.radians(200.0))  # MC_*RATE_MAX
    rate_p: Vec3 = (0.15, 0.15, 0.2)  # MC_ROLLRATE_P, MC_PITCHRATE_P, MC_YAWRATE_P
    rate_i: Vec3 = (0.2, 0.2, 0.1)  # MC_ROLLRATE_I, MC_PITCHRATE_I, MC_YAWRATE_I
    rate_d: Vec3 = (0.003, 0.003, 0.0)  # MC_ROLLRATE_D, MC_PITCHRATE_D, MC_YAWRATE_D
    rate_k: Vec3 = (1.0, 1.0, 1.0)  # MC_ROLLRATE_K, MC_PITCHRATE_K, MC_YAWRATE_K
    rate_int_lim: Vec3 = (0.3, 0.3, 0.3)  # MC_RR_INT_LIM, MC_PR_INT_LIM, MC_YR_INT_LIM
    gyro_cutoff_hz: float = 40.0  # IMU_GYRO_CUTOFF
    dgyro_cutoff_hz: float = 30.0  # IMU_DGYRO_CUTOFF
    accel_cutoff_hz: float = 30.0  # IMU_ACCEL_CUTOFF (the acceleration the HTE and D use)
    hte_ht_noise: float = 0.0036  # HTE_HT_NOISE
    hte_acc_gate: float = 3.0  # HTE_ACC_GATE
    hte_ht_err_init: float = 0.1  # HTE_HT_ERR_INIT
    hte_vxy_thr_mps: float = 10.0  # HTE_VXY_THR
    hte_vz_thr_mps: float = 2.0  # HTE_VZ_THR
    torque_scaling: Literal["reference", "max_torque"] = "reference"
    ref_inertia_kgm2: Vec3 = (0.0216667, 0.0216667, 0.04)
    ref_rotor_thrust_max_n: float = 8.54858  # motorConstant 8.54858e-06 x maxRotVelocity 1000^2
    ref_rotor_offset_m: float = 0.174  # |x| = |y| of each rotor (arm 0.246 m at 45 deg)
    ref_yaw_moment_per_thrust_m: float = 0.016  # momentConstant
    unlimited_thrust_to_weight: float = 2.5

    def __post_init__(self) -> None:
        _positive("px4.xy_p_per_s", self.xy_p_per_s)
        _positive("px4.z_p_per_s", self.z_p_per_s)
        _positive("px4.xy_vel_p_per_s", self.xy_vel_p_per_s)
        _positive("px4.z_vel_p_per_s", self.z_vel_p_per_s)
        _non_negative("px4.xy_vel_i_per_s2", self.xy_vel_i_per_s2)
        _non_negative("px4.z_vel_i_per_s2", self.z_vel_i_per_s2)
        _non_negative("px4.xy_vel_d", self.xy_vel_d)
        _non_negative("px4.z_vel_d", self.z_vel_d)
        _positive("px4.vel_xy_max_mps", self.vel_xy_max_mps)
        _positive("px4.vel_up_max_mps", self.vel_up_max_mps)
        _positive("px4.vel_down_max_mps", self.vel_down_max_mps)
        if self.thr_hover is not None and not (isinstance(self.thr_hover, int | float) and 0.1 <= self.thr_hover <= 0.9):
            raise ConfigError(f"px4.thr_hover must be in [0.1, 0.9] or None, got {self.thr_hover!r}")
        _non_negative("px4.thr_min", self.thr_min)
        _positive("px4.thr_max", self.thr_max)
        if not self.thr_min < self.thr_max <= 1.0:
            raise ConfigError(f"px4.thr_min < px4.thr_max <= 1 required, got {self.thr_min!r}, {self.thr_max!r}")
        _non_negative("px4.thr_xy_margin", self.thr_xy_margin)
        if not 0.0 < self.tilt_max_rad < math.pi / 2:
            raise ConfigError(f"px4.tilt_max_rad must be in (0, pi/2), got {self.tilt_max_rad!r}")
        if not isinstance(self.use_hte, bool):
            raise ConfigError(f"px4.use_hte must be a boolean, got {self.use_hte!r}")
        _positive("px4.att_p_per_s", *self.att_p_per_s)
        if not (isinstance(self.yaw_weight, int | float) and 0.0 < self.yaw_weight <= 1.0):
            raise ConfigError(f"px4.yaw_weight must be in (0, 1], got {self.yaw_weight!r}")
        _positive("px4.rate_max_radps", *self.rate_max_radps)
        _positive("px4.rate_p", *self.rate_p)
        _non_negative("px4.rate_i", *self.rate_i)
        _non_negative("px4.rate_d", *self.rate_d)
        _positive("px4.rate_k", *self.rate_k)
        _non_negative("px4.rate_int_lim", *self.rate_int_lim)
        _positive("px4.gyro_cutoff_hz", self.gyro_cutoff_hz)
        _positive("px4.dgyro_cutoff_hz", self.dgyro_cutoff_hz)
        _positive("px4.accel_cutoff_hz", self.accel_cutoff_hz)
        _positive("px4.hte_ht_noise", self.hte_ht_noise)
        _positive("px4.hte_acc_gate", self.hte_acc_gate)
        _positive("px4.hte_ht_err_init", self.hte_ht_err_init)
        _positive("px4.hte_vxy_thr_mps", self.hte_vxy_thr_mps)
        _positive("px4.hte_vz_thr_mps", self.hte_vz_thr_mps)
        if self.torque_scaling not in ("reference", "max_torque"):
            raise ConfigError(f"px4.torque_scaling must be 'reference' or 'max_torque', got {self.torque_scaling!r}")
        _positive("px4.ref_inertia_kgm2", *self.ref_inertia_kgm2)
        _positive("px4.ref_rotor_thrust_max_n", self.ref_rotor_thrust_max_n)
        _positive("px4.ref_rotor_offset_m", self.ref_rotor_offset_m)
        _positive("px4.ref_yaw_moment_per_thrust_m", self.ref_yaw_moment_per_thrust_m)
        _positive("px4.unlimited_thrust_to_weight", self.unlimited_thrust_to_weight)


@dataclass(frozen=True, slots=True)
class InitialEstimates:
    """Initial values of the adaptive states (m_hat, w1_hat, w2_hat, w3_hat = inertia)."""

    mass_kg: float = 2.33
    w1: Vec3 = (0.0, 0.0, 0.0)
    w2_radps2: Vec3 = (0.0, 0.0, 0.0)
    w3_kgm2: Vec3 = (0.16, 0.16, 0.32)

    def __post_init__(self) -> None:
        _non_negative("initial.mass_kg", self.mass_kg)
        _non_negative("initial.w3_kgm2", *self.w3_kgm2)


@dataclass(frozen=True, slots=True)
class FlightConfig:
    """The whole cascade: which controller, at which rates, with which gains."""

    preset: str = "paper"
    controller: Controller = Controller.NESTED_ADAPTIVE  # a name ("nested-adaptive", "ours", ...) is taken and kept as the enum
    inner_rate_hz: float = 10_000.0
    outer_rate_hz: float = 10_000.0
    delay_steps: int = 0
    zeta: Literal["eq37", "none"] = "eq37"
    vehicle: VehicleModel = field(default_factory=VehicleModel)
    position: PositionGains = field(default_factory=PositionGains)
    thrust: ThrustGains = field(default_factory=ThrustGains)
    angle: AngleGains = field(default_factory=AngleGains)
    rate: RateGains = field(default_factory=RateGains)
    asmc: AsmcGains = field(default_factory=AsmcGains)
    px4: Px4Gains = field(default_factory=Px4Gains)
    initial: InitialEstimates = field(default_factory=InitialEstimates)
    # the sweep a ground station starts (MAV_CMD_DO_AUTOTUNE_ENABLE; the QS_SID_* parameters)
    sysid: Sweep = field(default_factory=Sweep)
    # sweeps started on sim time by the scenario ([[fcu.excitation]]), sorted by t_s
    excitation: tuple[ScheduledSweep, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.sysid, Sweep):
            raise ConfigError(f"sysid must be a table, got {self.sysid!r}")
        if not all(isinstance(e, ScheduledSweep) for e in self.excitation):
            raise ConfigError("excitation must be a list of sweeps (scenario [[fcu.excitation]] entries)")
        if self.excitation and self.controller == Controller.PX4_CASCADE:
            raise ConfigError("excitation: the px4-cascade controller's rate loop (PX4's) takes no sweep")
        try:
            object.__setattr__(self, "controller", Controller(self.controller))
        except ValueError:
            raise ConfigError(f"controller must be one of {', '.join(CONTROLLERS)} (or the earlier "
                              f"{', '.join(CONTROLLER_ALIASES)}), got {self.controller!r}") from None
        if self.zeta not in ("eq37", "none"):
            raise ConfigError(f"zeta must be 'eq37' or 'none', got {self.zeta!r}")
        _positive("inner_rate_hz", self.inner_rate_hz)
        _positive("outer_rate_hz", self.outer_rate_hz)
        if not isinstance(self.delay_steps, int) or self.delay_steps < 0:
            raise ConfigError(f"delay_steps must be an integer >= 0, got {self.delay_steps!r}")
        for name in ("inner_rate_hz", "outer_rate_hz"):
            period_us = 1e6 / getattr(self, name)
            if abs(period_us - round(period_us)) > 1e-9 * period_us:
                raise ConfigError(f"{name} must give a whole number of microseconds per period")
        ratio = self.inner_rate_hz / self.outer_rate_hz
        if ratio < 1.0 - 1e-12 or abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(
                f"inner_rate_hz ({self.inner_rate_hz}) must be a whole multiple of outer_rate_hz "
                f"({self.outer_rate_hz})"
            )
        if self.angle.target_derivative == "difference" and self.inner_rate_hz != self.outer_rate_hz:
            raise ConfigError("angle.target_derivative = 'difference' needs outer_rate_hz = inner_rate_hz")

    @property
    def inner_period_us(self) -> int:
        return round(1e6 / self.inner_rate_hz)

    @property
    def outer_period_us(self) -> int:
        return round(1e6 / self.outer_rate_hz)


def paper_preset() -> FlightConfig:
    """The paper's gains and laws (Section 4), both loops at 10 kHz, no delay, ideal wrench.

    K_eta = 100 is ours (the paper gives no angle loop). The paper starts its estimates
    "unknown" without printing values; we start w1_hat = w2_hat = w3_hat = 0 (no torque
    until w3_hat adapts) and m_hat at half the nominal mass (from 0 the vehicle falls
    before the estimate catches up).
    Q = diag(430, 430) = diag(2 k_a / m0, 2 k_b / m0) gives P_m = [[., 1], [1, ~1]]: the
    lyapunov law then adapts on e2 as fast as the paper's P_m = I, plus the e1 term the
    proof needs.
    """
    return FlightConfig(
        preset="paper",
        thrust=ThrustGains(q_diag=(430.0, 430.0)),
        angle=AngleGains(target_derivative="difference"),
        initial=InitialEstimates(mass_kg=0.5 * 2.33, w3_kgm2=(0.0, 0.0, 0.0)),
    )


def practical_preset() -> FlightConfig:
    """Gains a real flight stack can hold (DESIGN 3): inner 1 kHz, outer 250 Hz, one-step
    delay, motors with first-order lag and thrust limits.

    Tuned on the practical scenario for the top of the lag range (tau_m 0 to 0.05 s, inner
    500 Hz to 1 kHz): the lag is compensated by a 0.03 s motor model whose boost is capped
    at 5 (an exact inversion rings when the true lag is short); the z loop places its three
    poles (PD + mass adaptation) near -15 rad/s at the nominal mass, so m_hat settles within
    2 % in about 0.3 s after a +50 % step; the inner loop extrapolates the attitude target
    between outer updates.

    w3_hat (controller "nested-adaptive") comes from the inertia identifier (``InertiaIdGains``), which
    moves it only while a system-identification sweep excites its axis; it starts at the
    nominal inertia. Eq. (33)'s tracking-error law (Gamma3 = 1000, which the CLATC baseline
    keeps) sat at its projection bounds a third to a half of the time on realistic.toml,
    driven by rate errors that are not the inertia's (issue 20, item 5). K was tuned
    against that law (K = 60, whose w3_hat drifted up to twice the inertia under lag and so
    raised the loop gain with it): with w3_hat the inertia the loop gain is K itself, and
    K = 100 on roll and pitch (yaw 60, Gamma2 = 1000) brings the worst case over lags 0 to
    0.05 s at both rate pairs back to 98.75 % (K = 60: 98.19 %); K = 120 gives 98.93 % but
    K = 140 rings at 500 Hz without lag, and 100 keeps a margin of 1.4 to it.
    """
    m0, g = 2.33, 9.8
    return FlightConfig(
        preset="practical",
        inner_rate_hz=1000.0,
        outer_rate_hz=250.0,
        delay_steps=1,
        vehicle=VehicleModel(mass_nominal_kg=m0, gravity_mps2=g, motor_thrust_max_n=2.5 * m0 * g / 4.0),
        position=PositionGains(
            kp_per_s2=(16.0, 16.0, 16.0), kd_per_s=(8.0, 8.0, 8.0), tilt_max_rad=math.radians(35.0)
        ),
        thrust=ThrustGains(
            ka_n_per_m=1200.0,
            kb_ns_per_m=105.0,
            gamma=186.0,
            mass_law="lyapunov",
            q_diag=(454.0, 1.0),
            mass_bounds_kg=(0.25 * m0, 3.0 * m0),
        ),
        angle=AngleGains(k_eta_per_s=(6.0, 6.0, 6.0), target_hold="extrapolate"),
        rate=RateGains(
            k_per_s=(100.0, 100.0, 60.0),
            gamma1=(100.0, 100.0, 100.0),
            gamma2=(1000.0, 1000.0, 1000.0),
            gamma3=(1000.0, 1000.0, 1000.0),
            inertia_bounds_scale=(0.5, 2.0),
            lag_comp_tau_s=0.03,
            lag_comp_boost_max=5.0,
            inertia_id=InertiaIdGains(enabled=True),
        ),
        asmc=AsmcGains(
            lambda_z_per_s=4.0,
            k_z_per_s=4.0,
            k_switch_z0_mps2=0.5,
            gamma_z=5.0,
            k_rate_per_s=(20.0, 20.0, 20.0),
            k_switch0_radps2=(1.0, 1.0, 1.0),
            gamma_rate=(20.0, 20.0, 20.0),
            boundary_layer=0.05,
        ),
        initial=InitialEstimates(mass_kg=m0, w3_kgm2=(0.16, 0.16, 0.32)),
    )


def preset(name: str) -> FlightConfig:
    if name == "paper":
        return paper_preset()
    if name == "practical":
        return practical_preset()
    raise ConfigError(f"unknown preset {name!r}; expected one of {PRESETS}")


def override(config: Any, values: dict[str, Any], where: str = "", *, _root: str | None = None) -> Any:
    """A copy of a (nested) frozen config with fields from a mapping such as a TOML table.

    Unknown keys and bad values raise ConfigError naming the full field path once; lists
    become tuples so a TOML array fills a Vec3.
    """
    # __post_init__ messages already name their field from the top config down
    # ("thrust.ka_n_per_m"): only the top level's own prefix ("fcu.") goes in front of them.
    root = where if _root is None else _root
    known = {f.name: f for f in fields(config)}
    changes: dict[str, Any] = {}
    for key, value in values.items():
        path = f"{where}{key}"
        if key not in known:
            raise ConfigError(f"unknown field {path!r} (known: {', '.join(sorted(known))})")
        current = getattr(config, key)
        if is_dataclass(current):
            if not isinstance(value, dict):
                raise ConfigError(f"{path} must be a table, got {value!r}")
            changes[key] = override(current, value, f"{path}.", _root=root)
            continue
        if isinstance(value, list):
            value = tuple(float(v) if isinstance(v, int | float) and not isinstance(v, bool) else v for v in value)
            if isinstance(current, tuple) and len(value) != len(current):
                raise ConfigError(f"{path} must have {len(current)} elements, got {len(value)}")
        elif isinstance(value, int) and not isinstance(value, bool) and isinstance(current, float):
            value = float(value)
        changes[key] = value
    try:
        return replace(config, **changes)
    except ConfigError as exc:
        raise ConfigError(f"{root}{exc}" if root and not str(exc).startswith(root) else str(exc)) from None
    except TypeError as exc:
        raise ConfigError(f"{where.rstrip('.') or 'config'}: {exc}") from None


def scaled_to_vehicle(config: FlightConfig, vehicle: VehicleModel) -> FlightConfig:
    """A preset tuned for ``config.vehicle`` moved to another airframe ``vehicle``.

    What depends on the airframe scales with it so that the closed loop keeps its poles and
    its adaptation keeps its relative speed: with k_m = m / m0 the thrust law's ka, kb (N/m,
    N s/m), its gamma, the mass bounds and the initial m_hat scale by k_m (A_m = [[0, 1],
    [-ka/m, -kb/m]], hence P_m, is unchanged); with k_I = I / I0 per axis the initial w3_hat
    and Gamma3 scale by k_I (w3_hat estimates the inertia, kg m^2). What is per unit mass or
    inertia (KP, KD, K_eta, K, Gamma1, Gamma2, the tilt limit) stays; the arm length, yaw
    moment and thrust limit are the mixer's and are used as declared. For the preset's own
    vehicle every factor is exactly 1.0 and the config comes back unchanged, bit for bit.
    """
    ref = config.vehicle
    km = vehicle.mass_nominal_kg / ref.mass_nominal_kg
    ki = tuple(a / b for a, b in zip(vehicle.inertia_nominal_kgm2, ref.inertia_nominal_kgm2, strict=True))
    th = config.thrust
    bounds = None if th.mass_bounds_kg is None else (th.mass_bounds_kg[0] * km, th.mass_bounds_kg[1] * km)
    thrust = replace(th, ka_n_per_m=th.ka_n_per_m * km, kb_ns_per_m=th.kb_ns_per_m * km,
                     gamma=th.gamma * km, mass_bounds_kg=bounds)
    rate = replace(config.rate, gamma3=tuple(g * k for g, k in zip(config.rate.gamma3, ki, strict=True)))
    init = config.initial
    initial = replace(init, mass_kg=init.mass_kg * km,
                      w3_kgm2=tuple(w * k for w, k in zip(init.w3_kgm2, ki, strict=True)))
    return replace(config, vehicle=vehicle, thrust=thrust, rate=rate, initial=initial)


def flight_config_from_table(table: dict[str, Any]) -> FlightConfig:
    """A scenario's ``[fcu]`` table: ``preset = "paper" | "practical"`` plus overrides of any
    field, nested as in FlightConfig (``[fcu.rate] k_per_s = [...]``).

    A ``[fcu.vehicle]`` table declares the airframe: the preset is first scaled to it
    (``scaled_to_vehicle``; a thrust limit it does not declare scales with the mass), then
    the other overrides apply, so a vehicle TOML alone is enough to fly another airframe.
    """
    values = dict(table)
    values.pop("estimator", None)  # [fcu.estimator]: estimator_config_from_table
    excitation = excitation_from_table(values.pop("excitation", []))
    name = values.pop("preset", "paper")
    if not isinstance(name, str):
        raise ConfigError(f"fcu.preset must be a string, got {name!r}")
    base = preset(name)
    declared = values.get("vehicle")
    if isinstance(declared, dict):
        vehicle = override(base.vehicle, declared, "fcu.vehicle.", _root="fcu.")
        limit = base.vehicle.motor_thrust_max_n
        if "motor_thrust_max_n" not in declared and limit is not None:
            vehicle = replace(vehicle, motor_thrust_max_n=limit * vehicle.mass_nominal_kg
                              / base.vehicle.mass_nominal_kg)
            values["vehicle"] = {**declared, "motor_thrust_max_n": vehicle.motor_thrust_max_n}
        base = scaled_to_vehicle(base, vehicle)
    config = override(base, values, "fcu.")
    return replace(config, excitation=excitation) if excitation else config


def excitation_from_table(entries: Any) -> tuple[ScheduledSweep, ...]:
    """A scenario's ``[[fcu.excitation]]`` entries (each ``t_s`` and the fields of Sweep:
    ``axis``, ``magnitude_radps``, ``f_start_hz``, ``f_stop_hz``, ``t_fade_in_s``,
    ``t_record_s``, ``t_fade_out_s``; the ones left out at Sweep's defaults) -> the schedule,
    sorted by t_s. Errors name ``fcu.excitation[i].<field>``."""
    if not isinstance(entries, list):
        raise ConfigError("fcu.excitation must be an array of tables ([[fcu.excitation]])")
    out = []
    for i, entry in enumerate(entries):
        where = f"fcu.excitation[{i}]."
        if not isinstance(entry, dict):
            raise ConfigError(f"fcu.excitation[{i}] must be a table")
        entry = dict(entry)
        if "t_s" not in entry:
            raise ConfigError(f"missing field {where}t_s")
        t_s = entry.pop("t_s")
        if isinstance(t_s, bool) or not isinstance(t_s, int | float) or not math.isfinite(t_s) or t_s < 0:
            raise ConfigError(f"{where}t_s must be a finite number >= 0, got {t_s!r}")
        try:
            sweep = override(Sweep(), entry, where, _root="")
        except ConfigError as exc:  # Sweep names its fields as FlightConfig.sysid's
            msg = str(exc)
            raise ConfigError(where + msg.removeprefix("sysid.") if msg.startswith("sysid.") else msg) from None
        out.append(ScheduledSweep(float(t_s), sweep))
    return tuple(sorted(out, key=lambda e: e.t_s))


def estimator_config_from_table(table: dict[str, Any]):
    """The ``[fcu.estimator]`` sub-table of a scenario's ``[fcu]`` table -> EstimatorConfig
    (fcu.estimator), or None without one (sensor mode is then learned from the wire and
    flown with the estimator's defaults). Unknown fields and bad values raise ConfigError
    naming ``fcu.estimator.<field>``."""
    from fcu.estimator import EstimatorConfig, EstimatorConfigError

    values = table.get("estimator")
    if values is None:
        return None
    if not isinstance(values, dict):
        raise ConfigError(f"fcu.estimator must be a table, got {values!r}")
    try:
        return override(EstimatorConfig(), values, "fcu.estimator.")
    except EstimatorConfigError as exc:
        raise ConfigError(f"fcu.{exc}" if str(exc).startswith("estimator.") else str(exc)) from None
