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
from fcu.config import Controller, FlightConfig, Sweep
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
from fcu.core.mixer import LagCompensator, QuadXMixer, Saturation, saturation_from_slots
from fcu.core.position import AttitudeTarget, PositionLoop, target_parts
from fcu.core.px4_cascade import (
    Px4AttitudeControl,
    Px4PositionControl,
    _lpf_alpha,
    thrust_to_attitude,
)
from fcu.core.thrust import ThrustStatus
from fcu.core.trajectory import (
    FlatOutput,
    PaperTrajectory,
    Reference,
    flat_output_from_array,
    reference_slots,
)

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
    gains in small float64 arrays laid out by name, and adopts as those arrays views of its
    blocks of one state buffer ``_x``, one integer buffer ``_i`` (the loops' clocks) and one
    parameter buffer ``_p`` (the law's ``bind``; the buffers laid out by kernel.X, I and P),
    so a whole control period is one compiled call (kernel.core_step) on the laws' own state. PX4's
    position and attitude control (fcu/core/px4_cascade.py) run in Python around the same clock,
    mixer, lag compensator and overload watch (kernel.tick_*, post_mix, delay_push)."""

    def __init__(self, config: FlightConfig) -> None:
        from fcu.core import kernel as K

        self._K = K
        self.config = config
        v = config.vehicle
        self.position = PositionLoop(config.position, v.gravity_mps2)
        self.angle = AngleLoop(config.angle)
        self.thrust_law, self.rate_law = build_laws(config)
        # the inertia identifier: for the rate law that hands it w3_hat (nested-adaptive); it runs only
        # while config.rate.inertia_id.enabled
        self.inertia_id = (InertiaIdentifier(config.rate.inertia_id)
                           if isinstance(self.rate_law, AdaptiveRateLaw) and self.rate_law.identifies_inertia
                           else None)
        self.mixer = QuadXMixer(v.arm_length_m, v.yaw_moment_per_thrust_m)
        self.lag_comp = (
            LagCompensator(config.rate.lag_comp_tau_s, v.motor_thrust_max_n,
                           config.rate.lag_comp_boost_max, mixer=self.mixer)
            if config.rate.lag_comp_tau_s is not None and config.controller not in (Controller.ASMC, Controller.PX4_CASCADE)
            else None
        )
        # controller "px4-cascade": PX4's position and attitude control in place of eq. 9/19, the
        # thrust law and the angle loop (fcu/core/px4_cascade.py; the laws' slots hold its hover-
        # thrust estimator and rate PID). None for every other controller.
        self._px4_pos: Px4PositionControl | None = None
        self._px4_att: Px4AttitudeControl | None = None
        if config.controller == Controller.PX4_CASCADE:
            self._px4_pos = Px4PositionControl(config.px4, v.gravity_mps2, self.thrust_law.hover_thrust)
            self._px4_att = Px4AttitudeControl(config.px4)
        self._x = np.zeros(K.X.size + 4 * (config.delay_steps + 1))  # the last: the delay line's ring
        self._i = np.zeros(K.I.size, dtype=np.int64)
        self._p = np.zeros(K.P.size)
        self._bind()
        self._row_idx = self._row_slots()
        self._ref_slots = self._x[K.span(K.X, "ref")]  # the reference sample (kernel.REF)
        self._sat_slots = self._x[K.span(K.X, "sat")]  # the mixer's report (kernel.SAT)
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
        """Each law adopts views of the core's buffers, its block of each by name (its values
        copied in)."""
        laws = [(self.position, "position"), (self.angle, "angle")]
        if self._px4_pos is None:
            laws += [(self.thrust_law, "thrust"), (self.rate_law, "rate")]
        if self.lag_comp is not None:
            laws.append((self.lag_comp, "lag"))
        if self.inertia_id is not None:
            laws.append((self.inertia_id, "inertia_id"))
        X, P = self._K.X, self._K.P
        for law, block in laws:
            xo, po = getattr(X, block), getattr(P, block)
            law.bind(self._x[xo:xo + law.state_layout.size], self._p[po:po + law.param_layout.size])

    def _row_slots(self) -> np.ndarray:
        """The slots of x that ``row`` reports, in FCU_COLUMNS order (after t_s)."""
        K = self._K
        X, REF, TGT, RS = K.X, K.REF, K.TGT, K.RS

        def three(at):
            return [at, at + 1, at + 2]

        # w1_hat, w2_hat, w3_hat where every rate law's layout has them (kernel: RS_ASMC's too)
        return np.array([*three(X.ref + REF.pos_zup_m), *three(X.itgt + TGT.euler_zup_rad), *three(X.rate_d_radps),
                         X.thrust_n, *three(X.torque_nm), X.thrust + K.TS.m_hat_kg, *three(X.rate + RS.w1_hat),
                         *three(X.rate + RS.w2_hat), *three(X.rate + RS.w3_hat), *range(X.out_n, X.out_n + 4),
                         X.saturated])

    def _cache_config(self) -> None:
        # What step() asks of the config, in the parameter buffer (kernel.P) and the clock's.
        K, p, cfg = self._K, self._p, self.config
        P, I = K.P, K.I
        v = cfg.vehicle
        self._i[I.inner_period] = cfg.inner_period_us
        self._i[I.outer_period] = cfg.outer_period_us
        self._i[I.delay_steps] = cfg.delay_steps
        self._g = v.gravity_mps2
        self._max_n = v.motor_thrust_max_n
        p[P.arm_d_m], p[P.yaw_c_m] = self.mixer.d, self.mixer.c
        p[P.g_mps2] = v.gravity_mps2
        p[P.max_on], p[P.max_n] = (0.0, 0.0) if self._max_n is None else (1.0, self._max_n)
        p[P.mass_floor_kg] = 0.1 * v.mass_nominal_kg
        p[P.weight_nom_n] = v.mass_nominal_kg * v.gravity_mps2
        kd = getattr(cfg.thrust, "drag_kd_n_per_mps", None)
        p[P.drag_on] = 0.0 if kd is None else 1.0
        p[P.drag_kd_n_per_mps], p[P.drag_kz_n_per_mps] = (0.0, 0.0) if kd is None else (kd, cfg.thrust.drag_kz_n_per_mps)
        p[P.extrapolate] = 1.0 if cfg.angle.target_hold == "extrapolate" else 0.0
        p[P.zeta] = 1.0 if cfg.zeta == "eq37" else 0.0
        p[P.lag_on] = 0.0 if self.lag_comp is None else 1.0
        p[P.half] = 0.5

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
        self._p[self._K.span(self._K.P, "sweep")] = 0.0
        # sweeps to start, (start us, sweep) by time: the scenario's, or a ground station's
        self._queue = [(round(e.t_s * 1e6), e.sweep) for e in self.config.excitation]
        self._sweep_due_us = self._queue[0][0] if self._queue else _NEVER_US
        K, x, ti = self._K, self._x, self._i
        X, I = K.X, K.I
        x[X.ref:] = 0.0  # the cascade's own fields (the laws' blocks come first) and the delay line
        self._sat_slots[:] = (1.0, 0.0, 1.0, 0.0)  # UNSATURATED
        kept = (ti[I.inner_period], ti[I.outer_period], ti[I.delay_steps])
        ti[:] = 0
        ti[I.inner_period], ti[I.outer_period], ti[I.delay_steps] = kept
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
        self._x[self._K.X.shell_frozen] = 1.0 if frozen else 0.0
        self._apply_freeze()

    def _apply_freeze(self) -> None:
        K = self._K
        K.apply_freeze(self._x)
        if self._px4_pos is not None:  # PX4's laws keep their own flags
            self._px4_freeze()

    def _px4_freeze(self) -> None:
        """PX4's laws take the freeze from the slots the kernel's laws read it in."""
        X = self._K.X
        self.thrust_law.frozen = bool(self._x[X.thrust + self._K.TS.frozen])
        self.rate_law.frozen = bool(self._x[X.rate + self._K.RS.frozen])

    def _set_reference(self, reference: Reference) -> None:
        K = self._K
        self._ref_src = reference
        if isinstance(reference, PaperTrajectory) and self._px4_pos is None:
            self._p[K.P.ref_kind] = K.REF_PAPER
            self._p[K.span(K.P, "traj")] = reference.kernel_params()
        else:
            self._p[K.P.ref_kind] = K.REF_PYTHON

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
        self._p[self._K.P.sweep + self._K.SID.on] = 0.0
        self._sweep = None
        self._queue = []
        self._sweep_due_us = _NEVER_US

    def sweep_running(self, now_us: int) -> Sweep | None:
        """The sweep on at sim time ``now_us`` (started, not past its record time), or None."""
        if self._sweep is None or self._p[self._K.P.sweep + self._K.SID.on] == 0.0:
            return None
        sweep, start_us = self._sweep
        return sweep if start_us <= now_us <= start_us + round(sweep.t_record_s * 1e6) else None

    def inertia_id_status(self) -> InertiaIdStatus | None:
        """The inertia identifier's status while it is on, else None (kept out of FlightStatus,
        whose repr the golden flights pin)."""
        return self.inertia_id.status() if self.inertia_id is not None and self.inertia_id.enabled else None

    @property
    def sweeps_supported(self) -> bool:
        """Sweeps ride on the rate target of every controller but "px4-cascade" (its rate loop is PX4's)."""
        return self._px4_pos is None

    def sweeps_pending(self, now_us: int) -> bool:
        """A sweep runs at ``now_us`` or one is queued."""
        return bool(self._queue) or self.sweep_running(now_us) is not None

    def _start_due_sweep(self, now_us: int) -> None:
        while self._queue and self._queue[0][0] <= now_us:
            start_us, sweep = self._queue.pop(0)
            self._sweep = (sweep, start_us)
            self._p[self._K.span(self._K.P, "sweep")] = sweep_params(sweep, start_us * 1e-6)
        self._sweep_due_us = self._queue[0][0] if self._queue else _NEVER_US

    def step(self, state: VehicleState, now_us: int, reference: Reference) -> ActuatorCommand:
        self.last_state = state
        self._now_us = now_us  # == _i[I.now] after the step, as the int it was given
        if now_us >= self._sweep_due_us:
            self._start_due_sweep(now_us)
        if reference is not self._ref_src:
            self._set_reference(reference)
        if self._px4_pos is not None:
            return self._step_px4(state, now_us, reference)
        K = self._K
        if self._p[K.P.ref_kind] == K.REF_PYTHON:
            if K.outer_due(self._i, now_us):
                self._write_ref(reference.sample(now_us * 1e-6))
        else:
            self._ref_obj = None
        return actuator_command(now_us, K.core_step(self._x, self._i, self._p, state.pos_zup_m, state.vel_zup_mps,
                                            state.euler_zup_rad, state.rate_flu_radps, now_us))

    def _write_ref(self, ref: FlatOutput) -> None:
        self._ref_obj = ref
        self._ref_slots[:] = reference_slots(ref)

    def _step_px4(self, state: VehicleState, now_us: int, reference: Reference) -> ActuatorCommand:
        K, x, ti = self._K, self._x, self._i
        t_s = now_us * 1e-6
        due, dt = K.tick_outer(ti, now_us)
        if due:
            ref = reference.sample(t_s)
            self._write_ref(ref)
            ti[K.I.has_ref] = 1
            self._outer_px4(state, ref, dt)
        due, dt = K.tick_inner(ti, now_us)
        if due:
            self._inner_px4(state, dt)
            K.delay_push(x, ti)
        o = K.X.out_n
        return ActuatorCommand(now_us, tuple(x[o:o + 4].tolist()))

    def _outer_px4(self, state: VehicleState, ref: FlatOutput, dt_s: float) -> None:
        """PX4's mc_hover_thrust_estimator then mc_pos_control (fcu/core/px4_cascade.py)."""
        X, x = self._K.X, self._x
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
        motors = x[X.motors_n:X.motors_n + 4].tolist()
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
        x[X.thrust_n] = math.sqrt(thr[0] ** 2 + thr[1] ** 2 + thr[2] ** 2) * hte.airframe.thrust_total_max_n
        # the target in kernel.TGT's order: the attitude, its rates (the yaw's), none of its
        # accelerations, PX4's acceleration setpoint
        x[X.tgt:X.tgt + self._K.TGT.size] = (*euler_from_quat(qd), 0.0, 0.0, ref.yaw_rate_zup_radps, 0.0, 0.0, 0.0,
                                             *self._px4_pos.acc_sp)

    def _inner_px4(self, state: VehicleState, dt_s: float) -> None:
        """PX4's mc_att_control then mc_rate_control (fcu/core/px4_cascade.py), then the mixer."""
        K, x = self._K, self._x
        X = K.X
        x[X.itgt:X.itgt + K.TGT.size] = x[X.tgt:X.tgt + K.TGT.size]
        self._i[K.I.has_itgt] = 1
        q = quat_from_euler(state.euler_zup_rad)
        rate_d = self._px4_att.update(q, self._px4_qd, self._px4_yawspeed)
        x[X.rate_d_radps:X.rate_d_radps + 3] = rate_d
        x[X.torque_nm:X.torque_nm + 3] = self.rate_law.update(state.rate_flu_radps, rate_d, dt_s)
        raise_max = RAISE_HOVER_FRACTION * self.thrust_law.mass_est_kg * self._g
        K.post_mix(x, self._i, self._p, raise_max, float(state.vel_zup_mps[2]), dt_s)
        sat = self.saturation
        rp = sat.roll_pitch_limited
        self.rate_law.limited = (rp, rp, sat.yaw_limited)
        self._px4_freeze()
        # what a row reports of PX4's laws, in the slots of the kernel's laws
        rl, RS = self.rate_law, K.RS
        x[X.thrust + K.TS.m_hat_kg] = self.thrust_law.mass_est_kg
        for field, w in ((RS.w1_hat, rl.w1), (RS.w2_hat, rl.w2), (RS.w3_hat, rl.w3)):
            x[X.rate + field:X.rate + field + 3] = w

    @property
    def saturation(self) -> Saturation:
        """What of the law's wrench gave in the last inner update (mixer), in priority order."""
        return saturation_from_slots(self._sat_slots)

    def drag_z_n(self, state: VehicleState, thrust_n: float) -> float:
        """The vertical rotor drag (zup, N) the airframe's identified model predicts for
        ``state`` at the collective ``thrust_n`` (kernel.drag_force_z, as the thrust law
        takes it: the horizontal air velocity from the position loop's feedback, or its
        integral with integral action); 0 without a drag model."""
        K, p, x = self._K, self._p, self._x
        X, P = K.X, K.P
        if p[P.drag_on] == 0.0:
            return 0.0
        if p[P.position + K.PP.integral_on] != 0.0:
            i = X.position + K.PS.integral_mps2
            fb0, fb1 = -x[i], -x[i + 1]
        else:
            fb0, fb1 = x[X.fb_h_mps2], x[X.fb_h_mps2 + 1]
        ph, th, ps = state.euler_zup_rad
        return float(K.drag_force_z(p[P.drag_kd_n_per_mps], p[P.drag_kz_n_per_mps], ph, th, ps, float(fb0),
                                    float(fb1), state.vel_zup_mps[2], float(x[X.thrust + K.TS.m_hat_kg]),
                                    float(thrust_n), p[P.weight_nom_n], p[P.half]))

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
        if not self._i[self._K.I.has_ref]:
            return None
        if self._ref_obj is None:
            self._ref_obj = flat_output_from_array(self._ref_slots)
        return self._ref_obj

    def status(self) -> FlightStatus:
        K, x = self._K, self._x
        X = K.X
        margin = self.thrust_margin()
        tgt = None
        if self._i[K.I.has_itgt]:
            tgt = AttitudeTarget(*target_parts(x[X.itgt:X.itgt + K.TGT.size]))
        return FlightStatus(
            time_usec=self._now_us,
            reference=self._reference(),
            attitude_target=tgt,
            rate_d_flu_radps=tuple(x[X.rate_d_radps:X.rate_d_radps + 3].tolist()),
            thrust_n=float(x[X.thrust_n]),
            torque_flu_nm=tuple(x[X.torque_nm:X.torque_nm + 3].tolist()),
            motor_thrust_n=tuple(x[X.out_n:X.out_n + 4].tolist()),
            saturated=bool(x[X.saturated]),
            thrust_law=self.thrust_law.status(),
            rate_law=self.rate_law.status(),
            saturation=self.saturation,
            thrust_margin=margin,
            cannot_carry=bool(x[X.overloaded]) or (margin is not None and margin < 1.0 - HOVER_FRACTION_MAX),
        )
