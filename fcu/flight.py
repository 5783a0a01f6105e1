"""FlightCore: the sans-I/O cascade, ``step(state, now_us, reference) -> ActuatorCommand``.

The core is stepped once per control period (the inner-loop period: the lockstep step).
From the clock it is given it runs each loop that is due: the outer loop (position PD,
eq. 9/19, and the thrust law, Theorem 1) and the inner loop (angle loop, rate law of
Theorem 2, mixer). Outputs are held between updates (zero-order hold). The output delay of
``delay_steps`` control periods (computation and ESC latency, DESIGN 4) is applied here and
nowhere else, so an in-process run and a lockstep run of a scenario agree.

Saturation (DESIGN 3, issue 6): the mixer desaturates with priority (yaw, then collective,
then roll/pitch; ``QuadXMixer.mix``) and the lag compensator limits its boost the same way.
While the law's wrench does not fit, the adaptation it drives is frozen so the estimates do
not wind up on an error the motors cannot remove: the mass law while the collective or
roll/pitch gave, the rate law while any torque gave (``AdaptiveRateLaw`` has one freeze for
its three axes). The mixer runs after the laws, so the freeze takes effect from the laws'
next update: one period late at the onset. The shell's own reason (disarmed, landed) is
ORed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contract.frames import VehicleState, euler_from_quat, quat_from_euler
from fcu.config import FlightConfig, Sweep
from fcu.core.attitude import (
    AdaptiveRateLaw,
    AngleLoop,
    InertiaIdentifier,
    InertiaIdStatus,
    RateStatus,
    sweep_params,
)
from fcu.core.baselines import build_laws
from fcu.core.kernel import OVERLOAD_HOLD_S, RAISE_HOVER_FRACTION  # noqa: F401 - re-exported
from fcu.core.mixer import UNSATURATED, LagCompensator, QuadXMixer, Saturation
from fcu.core.position import AttitudeTarget, PositionLoop
from fcu.core.px4 import Px4AttitudeControl, Px4PositionControl, _lpf_alpha, thrust_to_attitude
from fcu.core.thrust import ThrustStatus
from fcu.core.trajectory import FlatOutput, PaperTrajectory, Reference, flat_output_from_array

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]

# Hovering on more than this fraction of the total maximum thrust is reported as "cannot
# carry": what is left (10 %) is all the z loop has to climb or reject a gust (0.1 g) and
# all there is to tilt at constant altitude (acos 0.9 = 26 deg, under the practical 35 deg
# limit). +100 % on the practical airframe (T/W 2.5) hovers at 80 %.
HOVER_FRACTION_MAX = 0.9
# With the collective held at the top OVERLOAD_HOLD_S (fcu.core.kernel, 0.25 s) while the
# vertical speed did not grow, the weight exceeds the motors' total thrust, whatever m_hat
# says (it is frozen meanwhile).
# To lift motors off zero for roll/pitch the mixer may raise the collective up to
# RAISE_HOVER_FRACTION (fcu.core.kernel, 0.5) of the hover thrust m_hat g, no further: the
# vehicle still brakes at g / 2 (level) when the z loop asks for less (PX4 without airmode
# never raises it; raising it to 4 T_max climbed away 2.6 m after an overload was dropped).


_NEVER_US = 1 << 62  # no sweep is due
SWEEP_GAP_S = 0.5  # between the sweeps of one request (each axis in turn)

# One row per control period of what the fcu knows and commands (zup, SI); `t_s` is the
# time_usec of the state it answered, so it joins with the sim's rows.
FCU_COLUMNS = (
    "t_s", "x_m_d", "y_m_d", "z_m_d", "phi_rad_d", "theta_rad_d", "psi_rad_d",
    "p_radps_d", "q_radps_d", "r_radps_d",
    "u_n", "tau_p_nm", "tau_q_nm", "tau_r_nm", "mass_est_kg",
    "w1_hat_p", "w1_hat_q", "w1_hat_r", "w2_hat_p", "w2_hat_q", "w2_hat_r",
    "w3_hat_p", "w3_hat_q", "w3_hat_r",
    "motor1_cmd_n", "motor2_cmd_n", "motor3_cmd_n", "motor4_cmd_n", "saturated",
    # the state the laws flew on (the estimate on sensors; the odometry on the truth), in the
    # frame of the setpoints, and that frame's origin in the home's (a GPS estimator sets it at
    # its first fix, as EKF2): est + origin compares with the sim's truth
    "x_m_est", "y_m_est", "z_m_est", "x_m_origin", "y_m_origin", "z_m_origin",
    # the mass since the last payload event and its std (fcu.core.payload_mass; the vehicle
    # tick's: FlightCore.row() gives every column before these)
    "mass_seg_kg", "mass_seg_std_kg",
)
# the columns the flight core's golden rows were frozen with (tests/unit/test_core_equivalence.py)
FCU_LAW_COLUMNS = FCU_COLUMNS[:FCU_COLUMNS.index("saturated") + 1]
_NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True, slots=True)
class ActuatorCommand:
    """What goes to the plant from ``time_usec`` on: four motor thrusts (N, PX4 quad-X
    order) and the gripper channel (+1 grab, -1 release, 0 nothing; set by the vehicle tick,
    fcu.autopilot)."""

    time_usec: int
    motor_thrust_n: Vec4
    gripper: float = 0.0


# A frozen dataclass's __init__ goes through object.__setattr__ per field; the slot
# descriptors set the same fields directly (the instances are indistinguishable), at half the
# cost, once per control period (contract.frames does the same for VehicleState).
_cmd_time, _cmd_motors, _cmd_gripper = (ActuatorCommand.time_usec.__set__, ActuatorCommand.motor_thrust_n.__set__,
                                        ActuatorCommand.gripper.__set__)


def actuator_command(time_usec: int, motor_thrust_n: Vec4, gripper: float = 0.0) -> ActuatorCommand:
    """``ActuatorCommand(time_usec, motor_thrust_n, gripper)``, built through its slots."""
    c = object.__new__(ActuatorCommand)
    _cmd_time(c, time_usec)
    _cmd_motors(c, motor_thrust_n)
    _cmd_gripper(c, gripper)
    return c


@dataclass(frozen=True, slots=True)
class FlightStatus:
    """Everything a log, a plot or a telemetry stream wants of the last step."""

    time_usec: int
    reference: FlatOutput | None
    attitude_target: AttitudeTarget | None
    rate_d_flu_radps: Vec3
    thrust_n: float
    torque_flu_nm: Vec3
    motor_thrust_n: Vec4  # as sent (after the delay line)
    saturated: bool  # the command was limited (mixer or lag compensator)
    thrust_law: ThrustStatus
    rate_law: RateStatus
    saturation: Saturation  # what of the law's wrench gave (mixer), in priority order
    thrust_margin: float | None  # 1 - m_hat g / (4 T_max); None: motors without a limit
    cannot_carry: bool  # hover above HOVER_FRACTION_MAX of 4 T_max, or sinking at full collective


class FlightCore:
    """The cascade. Its arithmetic is fcu.core.kernel's: each law object keeps its state and
    gains in small float64 arrays, which the core binds to views of one state buffer ``_x``,
    one integer buffer ``_i`` (the loops' clocks) and one parameter buffer ``_p``, so a whole
    control period is one compiled call (kernel.core_step) on the laws' own state. PX4's
    position and attitude control (fcu/core/px4.py) run in Python around the same clock,
    mixer, lag compensator and overload watch (kernel.tick_*, post_mix, delay_push)."""

    def __init__(self, config: FlightConfig) -> None:
        from fcu.core import kernel as K

        self._K = K
        self.config = config
        v = config.vehicle
        self.position = PositionLoop(config.position, v.gravity_mps2)
        self.angle = AngleLoop(config.angle)
        self.thrust_law, self.rate_law = build_laws(config)
        # the inertia identifier: for the rate law that hands it w3_hat (ours); it runs only
        # while config.rate.inertia_id.enabled
        self.inertia_id = (InertiaIdentifier(config.rate.inertia_id)
                           if isinstance(self.rate_law, AdaptiveRateLaw) and self.rate_law.identifies_inertia
                           else None)
        self.mixer = QuadXMixer(v.arm_length_m, v.yaw_moment_per_thrust_m)
        self.lag_comp = (
            LagCompensator(config.rate.lag_comp_tau_s, v.motor_thrust_max_n,
                           config.rate.lag_comp_boost_max, mixer=self.mixer)
            if config.rate.lag_comp_tau_s is not None and config.controller not in ("asmc", "px4")
            else None
        )
        # controller "px4": PX4's position and attitude control in place of eq. 9/19, the
        # thrust law and the angle loop (fcu/core/px4.py; the laws' slots hold its hover-
        # thrust estimator and rate PID). None for every other controller.
        self._px4_pos: Px4PositionControl | None = None
        self._px4_att: Px4AttitudeControl | None = None
        if config.controller == "px4":
            self._px4_pos = Px4PositionControl(config.px4, v.gravity_mps2, self.thrust_law.hover_thrust)
            self._px4_att = Px4AttitudeControl(config.px4)
        self._x = np.zeros(K.N_X0 + 4 * (config.delay_steps + 1))
        self._i = np.zeros(K.N_I, dtype=np.int64)
        self._p = np.zeros(K.N_P)
        self._bind()
        self._row_idx = np.array([*range(K.C_REF, K.C_REF + 3), *range(K.C_ITGT, K.C_ITGT + 3),
                                  *range(K.C_RATE_D, K.C_RATE_D + 3), K.C_THRUST,
                                  *range(K.C_TORQUE, K.C_TORQUE + 3), K.X_T, *range(K.X_R, K.X_R + 9),
                                  *range(K.C_OUT, K.C_OUT + 4), K.C_SATURATED])  # FCU_COLUMNS[1:]
        self._ref_src = None  # the reference object last flown
        self._ref_obj: FlatOutput | None = None  # its last sample, when sampled in Python
        self._cache_config()
        self.reset()
        if self._px4_pos is None:
            # The first call of a compiled function loads numba's cache (about 15 ms): done
            # now, on scratch copies, not in the first control period (sim/plant.py does so).
            z3 = (0.0, 0.0, 0.0)
            K.core_step(self._x.copy(), self._i.copy(), self._p.copy(), z3, z3, z3, z3, 0)

    def _bind(self) -> None:
        """The laws' state and gains become views of the core's buffers (values kept)."""
        K, x, p = self._K, self._x, self._p
        laws = [(self.position, K.X_P, K.N_XP, K.P_P, K.N_PP), (self.angle, K.X_A, K.N_XA, K.P_A, K.N_PA)]
        if self._px4_pos is None:
            laws += [(self.thrust_law, K.X_T, K.N_XT, K.P_T, K.N_PT), (self.rate_law, K.X_R, K.N_XR, K.P_R, K.N_PR)]
        if self.lag_comp is not None:
            laws.append((self.lag_comp, K.X_L, K.N_XL, K.P_L, K.N_PL))
        if self.inertia_id is not None:
            laws.append((self.inertia_id, K.X_ID, K.N_XID, K.P_ID, K.N_PID))
        for law, xo, xn, po, pn in laws:
            x[xo:xo + xn] = law._s
            p[po:po + pn] = law._p
            law._s, law._p = x[xo:xo + xn], p[po:po + pn]

    def _cache_config(self) -> None:
        # What step() asks of the config, in the parameter buffer (kernel.P_* layout).
        K, p, cfg = self._K, self._p, self.config
        v = cfg.vehicle
        self._i[K.I_INNER_PERIOD] = cfg.inner_period_us
        self._i[K.I_OUTER_PERIOD] = cfg.outer_period_us
        self._i[K.I_DELAY_STEPS] = cfg.delay_steps
        self._g = v.gravity_mps2
        self._max_n = v.motor_thrust_max_n
        p[K.P_D], p[K.P_C] = self.mixer.d, self.mixer.c
        p[K.P_G] = v.gravity_mps2
        p[K.P_MAX_ON], p[K.P_MAX_N] = (0.0, 0.0) if self._max_n is None else (1.0, self._max_n)
        p[K.P_MASS_FLOOR] = 0.1 * v.mass_nominal_kg
        p[K.P_WEIGHT_NOM] = v.mass_nominal_kg * v.gravity_mps2
        kd = getattr(cfg.thrust, "drag_kd_n_per_mps", None)
        p[K.P_DRAG_ON] = 0.0 if kd is None else 1.0
        p[K.P_DRAG_KD], p[K.P_DRAG_KZ] = (0.0, 0.0) if kd is None else (kd, cfg.thrust.drag_kz_n_per_mps)
        p[K.P_EXTRAPOLATE] = 1.0 if cfg.angle.target_hold == "extrapolate" else 0.0
        p[K.P_ZETA] = 1.0 if cfg.zeta == "eq37" else 0.0
        p[K.P_LAG_ON] = 0.0 if self.lag_comp is None else 1.0
        p[K.P_HALF] = 0.5

    def reset(self) -> None:
        self.thrust_law.reset()
        self.rate_law.reset()
        self.angle.reset()
        self.position.reset()
        if self.lag_comp is not None:
            self.lag_comp.reset()
        if self.inertia_id is not None:
            self.inertia_id.reset()
        self._sweep: tuple[Sweep, int] | None = None  # the sweep flown (or last flown) and its start, us
        self._p[self._K.P_SID:self._K.P_SID + self._K.N_PSID] = 0.0
        # sweeps to start, (start us, sweep) by time: the scenario's, or a ground station's
        self._queue = [(round(e.t_s * 1e6), e.sweep) for e in self.config.excitation]
        self._sweep_due_us = self._queue[0][0] if self._queue else _NEVER_US
        K, x, ti = self._K, self._x, self._i
        x[K.C_REF:] = 0.0
        x[K.C_SAT:K.C_SAT + 4] = (1.0, 0.0, 1.0, 0.0)  # UNSATURATED
        periods = ti[K.I_INNER_PERIOD:K.I_DELAY_STEPS + 1].copy()
        ti[:] = 0
        ti[K.I_INNER_PERIOD:K.I_DELAY_STEPS + 1] = periods
        self._ref_obj = None
        self._now_us = 0
        self._apply_freeze()
        self.last_state: VehicleState | None = None
        # the vehicle tick's mass since the last payload event (fcu.core.payload_mass.PayloadMass,
        # set by the Autopilot; the ground link and the Zenoh monitor read its estimate())
        self.payload_mass = getattr(self, "payload_mass", None)
        # what made last_state: None for the sim's exact state, else the estimator (set by the
        # vehicle tick). Readers take its origin_ned_m (where last_state's frame has its origin,
        # NED m in the configured home's frame: a GPS's first fix, EKF2's global origin) and
        # its status; the core itself never reads it
        self.state_source = None
        if self._px4_pos is not None:
            self._px4_pos.reset()
            self._px4_vel_prev: Vec3 | None = None
            self._px4_acc: Vec3 = (0.0, 0.0, 0.0)  # measured acceleration (zup), filtered
            self._px4_qd = (1.0, 0.0, 0.0, 0.0)
            self._px4_yawspeed = 0.0

    def apply_config(self, config: FlightConfig) -> None:
        """Take new gains between ticks (a PARAM_SET); every estimate and the loop timing are
        kept. Rates, delay and the airframe model need a restart (fcu.params marks them)."""
        old = self.config
        for name in ("inner_rate_hz", "outer_rate_hz", "delay_steps", "vehicle", "controller", "initial",
                     "excitation"):
            if getattr(config, name) != getattr(old, name):
                raise ValueError(f"{name} changes only with a restart")
        self.config = config
        self._cache_config()
        self.position.gains = config.position
        self.angle.gains = config.angle
        if hasattr(self.thrust_law, "set_gains"):
            self.thrust_law.set_gains(config.thrust)
        if hasattr(self.rate_law, "set_gains"):
            self.rate_law.set_gains(config.rate)
        if self.inertia_id is not None:
            self.inertia_id.gains = config.rate.inertia_id
        if self._px4_pos is not None:
            self._px4_pos.gains = self._px4_att.gains = config.px4
            self.thrust_law.gains = self.thrust_law.ekf.gains = self.rate_law.gains = config.px4
        if self.lag_comp is not None and config.rate.lag_comp_tau_s is not None:
            self.lag_comp.tau_s = config.rate.lag_comp_tau_s
            self.lag_comp.boost_max = config.rate.lag_comp_boost_max

    def set_adaptation_frozen(self, frozen: bool) -> None:
        """The shell freezes adaptation while disarmed or landed; the core adds saturation."""
        self._x[self._K.C_SHELL_FROZEN] = 1.0 if frozen else 0.0
        self._apply_freeze()

    def _apply_freeze(self) -> None:
        K = self._K
        K.apply_freeze(self._x)
        if self._px4_pos is not None:  # PX4's laws keep their own flags
            self.thrust_law.frozen = bool(self._x[K.X_T + 2])
            self.rate_law.frozen = bool(self._x[K.X_R + 12])

    def _set_reference(self, reference: Reference) -> None:
        K = self._K
        self._ref_src = reference
        if isinstance(reference, PaperTrajectory) and self._px4_pos is None:
            self._p[K.P_REF_KIND] = K.REF_PAPER
            self._p[K.P_TRAJ:K.P_TRAJ + K.N_PTRAJ] = reference.kernel_params()
        else:
            self._p[K.P_REF_KIND] = K.REF_PYTHON

    # --- system-identification sweeps (ArduPilot's SYSTEMID; kernel.sweep_sample) ---------------

    def start_sweep(self, sweep: Sweep, start_us: int) -> None:
        """Fly ``sweep`` on its axis' rate target from sim time ``start_us`` on, in place of any
        sweep running or queued. The shell decides when (fcu.vehicle.Commander: armed, in air)."""
        self.start_sweeps((sweep,), start_us)

    def start_sweeps(self, sweeps, start_us: int, gap_s: float = SWEEP_GAP_S) -> None:
        """Fly ``sweeps`` one after another from ``start_us`` on, ``gap_s`` apart, in place of
        any sweep running or queued."""
        self.stop_sweep()
        t_us = start_us
        for sweep in sweeps:
            self._queue.append((t_us, sweep))
            t_us += round((sweep.t_record_s + gap_s) * 1e6)
        self._sweep_due_us = self._queue[0][0] if self._queue else _NEVER_US

    def stop_sweep(self) -> None:
        """End the sweep now (the rate target goes back to the angle loop's at once) and drop
        the ones queued."""
        self._p[self._K.P_SID] = 0.0
        self._sweep = None
        self._queue = []
        self._sweep_due_us = _NEVER_US

    def sweep_running(self, now_us: int) -> Sweep | None:
        """The sweep on at sim time ``now_us`` (started, not past its record time), or None."""
        if self._sweep is None or self._p[self._K.P_SID] == 0.0:
            return None
        sweep, start_us = self._sweep
        return sweep if start_us <= now_us <= start_us + round(sweep.t_record_s * 1e6) else None

    def inertia_id_status(self) -> InertiaIdStatus | None:
        """The inertia identifier's status while it is on, else None (kept out of FlightStatus,
        whose repr the golden flights pin)."""
        return self.inertia_id.status() if self.inertia_id is not None and self.inertia_id.enabled else None

    @property
    def sweeps_supported(self) -> bool:
        """Sweeps ride on the rate target of every controller but "px4" (its rate loop is PX4's)."""
        return self._px4_pos is None

    def sweeps_pending(self, now_us: int) -> bool:
        """A sweep runs at ``now_us`` or one is queued."""
        return bool(self._queue) or self.sweep_running(now_us) is not None

    def _start_due_sweep(self, now_us: int) -> None:
        while self._queue and self._queue[0][0] <= now_us:
            start_us, sweep = self._queue.pop(0)
            self._sweep = (sweep, start_us)
            self._p[self._K.P_SID:self._K.P_SID + self._K.N_PSID] = sweep_params(sweep, start_us * 1e-6)
        self._sweep_due_us = self._queue[0][0] if self._queue else _NEVER_US

    def step(self, state: VehicleState, now_us: int, reference: Reference) -> ActuatorCommand:
        self.last_state = state
        self._now_us = now_us  # == _i[I_NOW] after the step, as the int it was given
        if now_us >= self._sweep_due_us:
            self._start_due_sweep(now_us)
        if reference is not self._ref_src:
            self._set_reference(reference)
        if self._px4_pos is not None:
            return self._step_px4(state, now_us, reference)
        K = self._K
        if self._p[K.P_REF_KIND] == K.REF_PYTHON:
            if K.outer_due(self._i, now_us):
                self._write_ref(reference.sample(now_us * 1e-6))
        else:
            self._ref_obj = None
        return actuator_command(now_us, K.core_step(self._x, self._i, self._p, state.pos_zup_m, state.vel_zup_mps,
                                            state.euler_zup_rad, state.rate_flu_radps, now_us))

    def _write_ref(self, ref: FlatOutput) -> None:
        self._ref_obj = ref
        K = self._K
        self._x[K.C_REF:K.C_REF + K.N_REF] = (*ref.pos_zup_m, *ref.vel_zup_mps, *ref.acc_zup_mps2,
                                             *ref.jerk_zup_mps3, *ref.snap_zup_mps4, ref.yaw_zup_rad,
                                             ref.yaw_rate_zup_radps, ref.yaw_acc_zup_radps2)

    def _step_px4(self, state: VehicleState, now_us: int, reference: Reference) -> ActuatorCommand:
        K, x, ti = self._K, self._x, self._i
        t_s = now_us * 1e-6
        due, dt = K.tick_outer(ti, now_us)
        if due:
            ref = reference.sample(t_s)
            self._write_ref(ref)
            ti[K.I_HAS_REF] = 1
            self._outer_px4(state, ref, dt)
        due, dt = K.tick_inner(ti, now_us)
        if due:
            self._inner_px4(state, dt)
            K.delay_push(x, ti)
        return ActuatorCommand(now_us, tuple(x[K.C_OUT:K.C_OUT + 4].tolist()))

    def _outer_px4(self, state: VehicleState, ref: FlatOutput, dt_s: float) -> None:
        """PX4's mc_hover_thrust_estimator then mc_pos_control (fcu/core/px4.py)."""
        K, x = self._K, self._x
        gk = self.config.px4
        vel = state.vel_zup_mps
        # The state carries no acceleration: the measured one is the finite difference of the
        # measured velocity through IMU_ACCEL_CUTOFF (PX4 flies the EKF's az).
        prev = self._px4_vel_prev
        if prev is not None:
            a = _lpf_alpha(gk.accel_cutoff_hz, dt_s)
            self._px4_acc = tuple(self._px4_acc[i] + a * ((vel[i] - prev[i]) / dt_s - self._px4_acc[i])
                                  for i in range(3))
        self._px4_vel_prev = vel
        hte = self.thrust_law
        motors = x[K.C_MOTORS:K.C_MOTORS + 4].tolist()
        if gk.use_hte and prev is not None and any(motors):
            # The collective the mixer allocated, its vertical part on the measured attitude.
            r33 = math.cos(state.euler_zup_rad[0]) * math.cos(state.euler_zup_rad[1])
            thrust_up = sum(motors) / hte.airframe.thrust_total_max_n * r33
            hte.update(self._px4_acc[2], thrust_up, vel, dt_s)
            if hte.hover_thrust != self._px4_pos.hover_thrust:
                self._px4_pos.update_hover_thrust(hte.hover_thrust)
        thr = self._px4_pos.update(state.pos_zup_m, vel, self._px4_acc, ref.pos_zup_m,
                                   ref.vel_zup_mps, ref.acc_zup_mps2, dt_s)
        qd = thrust_to_attitude(thr, ref.yaw_zup_rad)
        self._px4_qd, self._px4_yawspeed = qd, ref.yaw_rate_zup_radps
        x[K.C_THRUST] = math.sqrt(thr[0] ** 2 + thr[1] ** 2 + thr[2] ** 2) * hte.airframe.thrust_total_max_n
        x[K.C_TGT:K.C_TGT + 12] = (*euler_from_quat(qd), 0.0, 0.0, ref.yaw_rate_zup_radps, 0.0, 0.0, 0.0,
                                   *self._px4_pos.acc_sp)

    def _inner_px4(self, state: VehicleState, dt_s: float) -> None:
        """PX4's mc_att_control then mc_rate_control (fcu/core/px4.py), then the mixer."""
        K, x = self._K, self._x
        x[K.C_ITGT:K.C_ITGT + 12] = x[K.C_TGT:K.C_TGT + 12]
        self._i[K.I_HAS_ITGT] = 1
        q = quat_from_euler(state.euler_zup_rad)
        rate_d = self._px4_att.update(q, self._px4_qd, self._px4_yawspeed)
        x[K.C_RATE_D:K.C_RATE_D + 3] = rate_d
        x[K.C_TORQUE:K.C_TORQUE + 3] = self.rate_law.update(state.rate_flu_radps, rate_d, dt_s)
        raise_max = RAISE_HOVER_FRACTION * self.thrust_law.mass_est_kg * self._g
        K.post_mix(x, self._i, self._p, raise_max, float(state.vel_zup_mps[2]), dt_s)
        sat = self.saturation
        rp = sat.roll_pitch_limited
        self.rate_law.limited = (rp, rp, sat.yaw_limited)
        self.thrust_law.frozen = bool(x[K.X_T + 2])
        self.rate_law.frozen = bool(x[K.X_R + 12])
        # what a row reports of PX4's laws
        rl = self.rate_law
        x[K.X_T] = self.thrust_law.mass_est_kg
        x[K.X_R:K.X_R + 9] = (*rl.w1, *rl.w2, *rl.w3)

    @property
    def saturation(self) -> Saturation:
        """What of the law's wrench gave in the last inner update (mixer), in priority order."""
        K = self._K
        k, shift, scale, saturated = self._x[K.C_SAT:K.C_SAT + 4].tolist()
        return UNSATURATED if not saturated else Saturation(k, shift, scale, True)

    def drag_z_n(self, state: VehicleState, thrust_n: float) -> float:
        """The vertical rotor drag (zup, N) the airframe's identified model predicts for
        ``state`` at the collective ``thrust_n`` (kernel.drag_force_z, as the thrust law
        takes it: the horizontal air velocity from the position loop's feedback, or its
        integral with integral action); 0 without a drag model."""
        K, p, x = self._K, self._p, self._x
        if p[K.P_DRAG_ON] == 0.0:
            return 0.0
        if p[K.P_P + 6] != 0.0:
            fb0, fb1 = -x[K.X_P], -x[K.X_P + 1]
        else:
            fb0, fb1 = x[K.C_FB_H], x[K.C_FB_H + 1]
        ph, th, ps = state.euler_zup_rad
        return float(K.drag_force_z(p[K.P_DRAG_KD], p[K.P_DRAG_KZ], ph, th, ps, float(fb0), float(fb1),
                                    state.vel_zup_mps[2], float(x[K.X_T]), float(thrust_n),
                                    p[K.P_WEIGHT_NOM], p[K.P_HALF]))

    def thrust_margin(self) -> float | None:
        """1 - m_hat g / (4 T_max): the fraction of the total thrust left over at hover."""
        max_n = self.config.vehicle.motor_thrust_max_n
        if max_n is None:
            return None
        m_hat = self.thrust_law.status().mass_est_kg
        return 1.0 - m_hat * self.config.vehicle.gravity_mps2 / (4.0 * max_n)

    def row(self) -> tuple:
        """The last step in FCU_COLUMNS order, but for the vehicle tick's last two."""
        st = self.last_state
        est = st.pos_zup_m if st is not None else _NAN3
        return (self._now_us * 1e-6, *self._x.take(self._row_idx).tolist(), *est, *self.state_origin_zup_m())

    def state_origin_zup_m(self) -> Vec3:
        """Where last_state's frame has its origin in the configured home's frame (zup, m):
        (0, 0, 0) but for a GPS estimator's (state_source.origin_ned_m)."""
        o = getattr(self.state_source, "origin_ned_m", None)
        return (0.0, 0.0, 0.0) if o is None else (float(o[0]), -float(o[1]), -float(o[2]))

    def _reference(self) -> FlatOutput | None:
        K = self._K
        if not self._i[K.I_HAS_REF]:
            return None
        if self._ref_obj is None:
            self._ref_obj = flat_output_from_array(self._x[K.C_REF:K.C_REF + K.N_REF])
        return self._ref_obj

    def status(self) -> FlightStatus:
        K, x = self._K, self._x
        margin = self.thrust_margin()
        tgt = None
        if self._i[K.I_HAS_ITGT]:
            t = x[K.C_ITGT:K.C_ITGT + 12].tolist()
            tgt = AttitudeTarget((t[0], t[1], t[2]), (t[3], t[4], t[5]), (t[6], t[7], t[8]), (t[9], t[10], t[11]))
        return FlightStatus(
            time_usec=self._now_us,
            reference=self._reference(),
            attitude_target=tgt,
            rate_d_flu_radps=tuple(x[K.C_RATE_D:K.C_RATE_D + 3].tolist()),
            thrust_n=float(x[K.C_THRUST]),
            torque_flu_nm=tuple(x[K.C_TORQUE:K.C_TORQUE + 3].tolist()),
            motor_thrust_n=tuple(x[K.C_OUT:K.C_OUT + 4].tolist()),
            saturated=bool(x[K.C_SATURATED]),
            thrust_law=self.thrust_law.status(),
            rate_law=self.rate_law.status(),
            saturation=self.saturation,
            thrust_margin=margin,
            cannot_carry=bool(x[K.C_OVERLOADED]) or (margin is not None and margin < 1.0 - HOVER_FRACTION_MAX),
        )
