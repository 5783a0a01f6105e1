"""The one vehicle tick, sans I/O: what every runner calls and nothing else wires.

``Autopilot.step(state, now_us, wall_s=None) -> ActuatorCommand(motors, gripper)`` runs, in
this order, what the lockstep client, the PX4-plant client, the wall-clock loop, the
in-process runner, the benches and the tests used to write out each on their own:

1. the Commander's update (flown from the ground: modes, setpoints, failsafes, landing), or
   nothing for a scripted reference;
2. a system-identification request of the Commander handed to the core (sweeps started or
   stopped; the Commander is told when the last one ends), then the adaptation freeze the
   shell decides (disarmed or landed; the core adds saturation);
3. FlightCore's step (the cascade of the paper's laws, on the Commander's navigator or the
   reference);
4. the motor override (disarmed: zero; after arming: the spool-up to idle; armed on the
   ground: idle thrust; during the take-off ramp: idle + p (the core's command - idle));
5. the gripper channel (+1 grab, -1 release, 0 nothing) for the sim's payload events.

In sensor mode (the sim sends IMU samples and position fixes instead of the exact state)
``step_measurements(meas, now_us, wall_s)`` first feeds the state estimator
(fcu/estimator) and, once it returns a state, runs the same ``step``; until then no law
runs (the adaptation stays where it started) and the motors get zero thrust.

It is the module wrapper around the flight core, as PX4's mc_pos_control wraps
PositionControl: time and the wall clock are arguments, it owns no socket, and ``status()``
says what a user would believe of the vehicle (with the motors overridden: the thrust and
torque actually commanded, not saturated, the setpoint on the ground).
"""

from __future__ import annotations

import dataclasses
import math

from contract.frames import VehicleState, pos_ned_to_zup
from fcu.core.payload_mass import BLOCK_S, MassEstimate, PayloadMass
from fcu.core.trajectory import FlatOutput, Reference
from fcu.flight import FCU_COLUMNS, ActuatorCommand, FlightCore, FlightStatus, actuator_command

Vec4 = tuple[float, float, float, float]

_MOTOR_COLS = slice(FCU_COLUMNS.index("motor1_cmd_n"), FCU_COLUMNS.index("motor4_cmd_n") + 1)
_U_COL = FCU_COLUMNS.index("u_n")
_TAU_COLS = slice(FCU_COLUMNS.index("tau_p_nm"), FCU_COLUMNS.index("tau_r_nm") + 1)
_Z_D_COL = FCU_COLUMNS.index("z_m_d")
_SAT_COL = FCU_COLUMNS.index("saturated")
_BLOCK_US = round(BLOCK_S * 1e6)
_AIRBORNE_THRUST = 0.9  # a scripted flight is airborne once the thrust holds this of m_hat g


class Autopilot:
    """One vehicle: a FlightCore flown on a scripted ``reference`` or by a ``commander``
    (fcu.vehicle.Commander: then its navigator is the reference and the Commander has the
    last word on the motors and the adaptation)."""

    def __init__(self, core: FlightCore, reference: Reference | None = None, commander=None,
                 estimator=None) -> None:
        if reference is not None and commander is not None:
            raise ValueError("an Autopilot flies either a scripted reference or a commander, not both")
        self.core = core
        self.commander = commander
        if commander is not None:
            commander.sweeps_supported = core.sweeps_supported
        # the Commander's navigator gives the setpoint FlightCore flies
        self.reference = commander.navigator if commander is not None else reference
        # fcu.estimator.Estimator for sensor mode; None: one with the default configuration
        # is made when the first measurements arrive (the wire says which mode it is).
        self.estimator = estimator
        self._sensor_mode = False
        self._awaiting = False  # sensor mode, no estimate yet: motors at zero, no law stepped
        self._resets_seen = 0  # the estimator's position resets the Commander has followed
        self._override: Vec4 | None = None
        self._ramp: float | None = None  # the take-off ramp's share of the core's command (None: none)
        self._now_us = 0
        # the mass since the last payload event (fcu.core.payload_mass), fed in blocks
        self.mass = PayloadMass()
        core.payload_mass = self.mass
        self._mass_estimate: MassEstimate | None = self.mass.estimate()
        self._block: list | None = None  # [t0_us, periods, thrust sum (N), accel sum FRD (3), samples, vz0]
        self._accel_frd: tuple | None = None  # this period's accelerometer (sensor mode)
        self.last_measurements = None  # sensor mode: this period's Measurements (the logger's)
        self._gripper = 0.0
        self._airborne = False
        # a core without laws (the lockstep bench's floor) has no mass to estimate
        self._mass_on = hasattr(core, "thrust_law")
        self._motor_model_n: float | None = None
        tau_m = core.config.rate.lag_comp_tau_s if self._mass_on else None
        dt = core.config.inner_period_us * 1e-6 if self._mass_on else 0.0
        self._motor_alpha = 1.0 if not tau_m else 1.0 - math.exp(-dt / tau_m)

    @property
    def config(self):
        return self.core.config

    @property
    def last_state(self) -> VehicleState | None:
        return self.core.last_state

    @property
    def sensor_mode(self) -> bool:
        """Flying on the estimator (the sim sends measurements, not the state)."""
        return self._sensor_mode

    @property
    def awaiting_estimate(self) -> bool:
        """Sensor mode before the estimator's first state: no law has run this period."""
        return self._awaiting

    def estimator_status(self):
        """The estimator's status (fcu.estimator.EstimatorStatus) in sensor mode, else None."""
        return self.estimator.status() if self._sensor_mode and self.estimator is not None else None

    def reset(self) -> None:
        """A restarted sim: the core and the estimator start over (the Commander keeps its
        mode and mission)."""
        self.core.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self._awaiting = False
        self._resets_seen = 0
        self._override = None
        self._ramp = None
        self.mass.reset()
        self._mass_estimate = self.mass.estimate()
        self._block = None
        self._motor_model_n = None
        self._gripper = 0.0
        self._airborne = False

    def _current_mass(self) -> MassEstimate:
        if self._mass_estimate is None:
            self._mass_estimate = self.mass.estimate()
        return self._mass_estimate

    def estimate(self, meas) -> VehicleState | None:
        """Feed the estimator (made with its defaults if none was given); its state or None."""
        if self.estimator is None:
            from fcu.estimator import Estimator

            self.estimator = Estimator()
        self._sensor_mode = True
        return self.estimator.update(meas)

    def step_measurements(self, meas, now_us: int, wall_s: float | None = None) -> ActuatorCommand:
        """One control period in sensor mode: ``meas`` (contract.sensors.Measurements, this
        period's IMU sample and the fixes that arrived) to the estimator, then ``step`` on its
        state. Before the estimator has a state: zero thrust, no gripper, no law stepped (so
        the adaptation is frozen at its initial values)."""
        self.last_measurements = meas
        state = self.estimate(meas)
        self.core.state_source = self.estimator
        self._accel_frd = meas.imu[-1].accel_frd_mps2 if meas.imu else None
        if state is None:
            self._now_us = now_us
            self._awaiting = True
            self._override, self._ramp = (0.0, 0.0, 0.0, 0.0), None
            return ActuatorCommand(now_us, self._override, 0.0)
        if self._awaiting:
            self._awaiting = False
            self._override = None
        return self.step(state, now_us, wall_s)

    def step(self, state: VehicleState, now_us: int, wall_s: float | None = None) -> ActuatorCommand:
        """One control period at sim time ``now_us`` (us) on ``state``; ``wall_s`` is the
        runner's wall clock (s, any origin) for the ground-link timeouts, None in process."""
        self._now_us = now_us
        c = self.commander
        if c is None:
            cmd = self.core.step(state, now_us, self.reference)
            self._mass_period(state, now_us, cmd.motor_thrust_n, None)
            return cmd
        if self._sensor_mode and self.estimator is not None:
            c.position_valid = self.estimator.xy_valid()
            n, d = self.estimator.reset_delta
            if n != self._resets_seen:
                if n > self._resets_seen:  # (fewer: the estimator was reset, no step)
                    c.navigator.on_position_reset(pos_ned_to_zup(d))
                self._resets_seen = n
        c.update(state, now_us * 1e-6, wall_s)
        request = c.take_sysid_request()
        if request is not None:
            self._sysid(request, now_us)
        frozen = c.adaptation_frozen
        self.core.set_adaptation_frozen(frozen)
        cmd = self.core.step(state, now_us, c.navigator)
        if c.sysid_active and not self.core.sweeps_pending(now_us):
            c.sysid_finished()
        self._override = c.motor_override()
        self._ramp = c.takeoff_ramp() if self._override is None else None
        if self._ramp is not None:  # the take-off ramp: from idle to the core's own command
            idle, p = c.cfg.idle_thrust_n, self._ramp
            m1, m2, m3, m4 = cmd.motor_thrust_n
            self._override = (idle + p * (m1 - idle), idle + p * (m2 - idle), idle + p * (m3 - idle),
                              idle + p * (m4 - idle))
        motors = self._override or cmd.motor_thrust_n
        self._mass_period(state, now_us, motors, c, frozen)
        return actuator_command(now_us, motors, c.gripper)

    def _mass_period(self, state: VehicleState, now_us: int, motors: Vec4, c, frozen: bool = True) -> None:
        """This period's share of the mass estimator's block (BLOCK_S): the thrust sent, the
        accelerometer (sensor mode) or the velocity at the block's start (exact state); a
        finished block goes to PayloadMass as (T cos phi cos theta + D_z, z'' + g). Only in
        the air: when the Commander lets the mass law adapt, or, flying a scripted reference, once
        the thrust holds _AIRBORNE_THRUST of the weight m_hat says."""
        if not self._mass_on:
            return
        if c is not None:
            if c.gripper != self._gripper:
                if c.gripper != 0.0:
                    self.mass.event(now_us * 1e-6)
                self._gripper = c.gripper
            airborne = not frozen  # in flight, clear of the ground (as the mass law)
        else:
            if not self._airborne:
                ph, th, _ = state.euler_zup_rad
                t = motors[0] + motors[1] + motors[2] + motors[3]
                m_hat = self.core.thrust_law.status().mass_est_kg
                self._airborne = t * math.cos(ph) * math.cos(th) >= _AIRBORNE_THRUST * m_hat * self.config.vehicle.gravity_mps2
            airborne = self._airborne
        if not airborne:
            self._block = None
            self._motor_model_n = None
            return
        b = self._block
        a = self._accel_frd
        if b is not None:
            if a is not None:  # the sample taken now measured the period just past
                b[3] += a[0]
                b[4] += a[1]
                b[5] += a[2]
                b[6] += 1
            if now_us - b[0] >= _BLOCK_US:
                self._mass_block(state, now_us, b)
                b = None
        if b is None:
            self._block = [now_us, 0, 0.0, 0.0, 0.0, 0.0, 0, state.vel_zup_mps[2]]
            b = self._block
        b[1] += 1
        # the thrust the motors give: the commands through the fcu's motor model (the lag
        # compensator's; the commands themselves without one): the motors filter what the
        # compensator boosts, and the accelerometer sees their thrust
        t = motors[0] + motors[1] + motors[2] + motors[3]
        tm = self._motor_model_n
        self._motor_model_n = t if tm is None else tm + self._motor_alpha * (t - tm)
        b[2] += self._motor_model_n

    def _mass_block(self, state: VehicleState, now_us: int, b: list) -> None:
        g = self.config.vehicle.gravity_mps2
        ph, th, _ = state.euler_zup_rad
        cph, sph, cth, sth = math.cos(ph), math.sin(ph), math.cos(th), math.sin(th)
        thrust = b[2] / b[1]
        if b[6]:  # the accelerometer's mean, bias-corrected, FRD -> FLU -> zup's vertical
            bx, by, bz = self.estimator.accel_bias_frd_mps2 if self.estimator is not None else (0.0, 0.0, 0.0)
            n = b[6]
            fx, fy, fz = b[3] / n - bx, -(b[4] / n - by), -(b[5] / n - bz)
            f_z = -sth * fx + sph * cth * fy + cph * cth * fz
        else:  # the exact state: the velocity's change over the block
            f_z = (state.vel_zup_mps[2] - b[7]) / ((now_us - b[0]) * 1e-6) + g
        force = thrust * cph * cth + self.core.drag_z_n(state, thrust)
        self.mass.add(now_us * 1e-6, force, f_z)
        self._mass_estimate = None  # computed when asked for (_current_mass)

    def inertia_id_status(self):
        """The core's inertia identifier status (None while it is off)."""
        return self.core.inertia_id_status()

    def sweep_running(self, now_us: int):
        """The system-identification sweep the core flies at ``now_us``, or None."""
        return self.core.sweep_running(now_us)

    def _sysid(self, request, now_us: int) -> None:
        """The Commander's sweep request to the core: the QS_SID_* sweep on each axis asked
        (the configured one by default), one after another from now on; or stop."""
        core = self.core
        if not request.start:
            core.stop_sweep()
            return
        sweep = core.config.sysid
        axes = request.axes or (sweep.axis,)
        core.start_sweeps([dataclasses.replace(sweep, axis=a) for a in axes], now_us)

    def row(self) -> tuple:
        """The last step in FCU_COLUMNS order, with what was sent to the motors (awaiting
        an estimate: no setpoint, NaN; the estimates at their initial values)."""
        if self._awaiting:
            return self._awaiting_row()
        m = self._current_mass()
        row = self.core.row()
        if self._override is None:
            return (*row, m.mass_kg, m.std_kg)
        return (*self._overridden_row(list(row)), m.mass_kg, m.std_kg)

    def _awaiting_row(self) -> tuple:
        th, rl = self.core.thrust_law.status(), self.core.rate_law.status()
        nan = float("nan")
        return (self._now_us * 1e-6, *(nan,) * 9, 0.0, 0.0, 0.0, 0.0, th.mass_est_kg,
                *rl.w1_hat, *rl.w2_hat_radps2, *rl.w3_hat_kgm2, 0.0, 0.0, 0.0, 0.0, 0.0,
                nan, nan, nan, 0.0, 0.0, 0.0, nan, nan)

    def _overridden_row(self, row: list) -> tuple:
        o = self._override
        row[_MOTOR_COLS] = o
        row[_U_COL] = float(sum(o))
        p = self._ramp or 0.0  # the ramp passes that share of the core's torque, an override none
        row[_TAU_COLS] = (p * row[_TAU_COLS.start], p * row[_TAU_COLS.start + 1], p * row[_TAU_COLS.start + 2])
        row[_SAT_COL] = 0.0
        row[_Z_D_COL] = max(row[_Z_D_COL], self.commander.ground_z_m)
        return tuple(row)

    def status(self) -> FlightStatus:
        """The core's status; with the motors overridden (disarmed, idle on the ground, the
        take-off ramp), what was commanded instead: their thrust, no torque (the ramp: its
        share of the core's), not saturated, and a setpoint not
        below the ground (the landing target is pushed 0.3 m into it to touch down)."""
        st = self.core.status()
        o = self._override
        if self._awaiting:
            return dataclasses.replace(st, time_usec=self._now_us, thrust_n=0.0, torque_flu_nm=(0.0, 0.0, 0.0),
                                       motor_thrust_n=o, saturated=False)
        if o is None or self.commander is None:
            return st
        ref = st.reference
        if ref is not None and ref.pos_zup_m[2] < self.commander.ground_z_m:
            x, y, _ = ref.pos_zup_m
            ref = FlatOutput((x, y, self.commander.ground_z_m), yaw_zup_rad=ref.yaw_zup_rad)
        p = self._ramp or 0.0
        tx, ty, tz = st.torque_flu_nm
        return dataclasses.replace(st, reference=ref, thrust_n=float(sum(o)), torque_flu_nm=(p * tx, p * ty, p * tz),
                                   motor_thrust_n=o, saturated=False)
