"""The sim side of a run, sans I/O: scenario -> plant, events, odometry out, commands in.

One control period at a time: ``odometry()`` is the state at the current ``time_usec``;
``advance(motor_cmd_n)`` holds the command over the period (RK4 substeps) and moves the
clock. The lockstep server (UDP) and the in-process runner both drive this class, so they
produce the same trajectory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from contract.frames import Odometry, VehicleState, odometry_from_flat, state_through_odometry_flat
from contract.sensors import Measurements
from sim.actuators import make_actuators
from sim.payload import PayloadEvent, PayloadSchedule
from sim.plant import QuadPlant
from sim.scenario import Scenario
from sim.sensor_models import Kinematics, SensorSuite
from sim.wind import Wind

Vec3 = tuple[float, float, float]

# One row per control period, logged by the in-process runner and by `quadsitl sim --log`.
# A flight has diverged (the run stops, the row says so) when the pitch leaves the ZYX Euler
# angles' chart (theta = +-pi/2 is their singularity; eq. 3's W(eta2) is not invertible there) or
# the vehicle is farther than any scenario flies (10 km): both mean the loop is lost, not flying.
DIVERGED_PITCH_RAD = 1.5
DIVERGED_DISTANCE_M = 1e4

SIM_COLUMNS = (
    "t_s", "x_m", "y_m", "z_m", "phi_rad", "theta_rad", "psi_rad", "p_radps", "q_radps", "r_radps",
    "mass_true_kg", "w1_true_p", "w1_true_q", "w1_true_r", "w2_true_p", "w2_true_q", "w2_true_r",
    "inertia_true_p", "inertia_true_q", "inertia_true_r",
    "motor1_n", "motor2_n", "motor3_n", "motor4_n",
    # the last GPS fix's error (fix - truth when it was taken, zup, m); NaN without a GPS
    "gps_err_x_m", "gps_err_y_m", "gps_err_z_m",
    # the vertical force the turbulence makes (the drag in the wind now less the drag in the
    # steady wind alone, zup, N): what no model knows; 0 without turbulence or drag
    "dist_force_z_n",
)
# the columns the flight core's golden rows were frozen with (tests/unit/test_core_equivalence.py)
SIM_LAW_COLUMNS = SIM_COLUMNS[:SIM_COLUMNS.index("motor4_n") + 1]
_NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True, slots=True)
class Truth:
    """What only the sim knows: the true parameters at the current time."""

    time_usec: int
    mass_kg: float
    inertia_kgm2: Vec3
    w1: Vec3
    w2_radps2: Vec3
    motor_thrust_n: tuple[float, float, float, float]
    on_ground: bool
    wind_zup_mps: Vec3 = (0.0, 0.0, 0.0)  # the air's velocity over the last period, zup, m/s


class Simulation:
    def __init__(self, scenario: Scenario, step_us: int) -> None:
        if step_us <= 0:
            raise ValueError("step_us must be > 0")
        self.scenario = scenario
        self.step_us = step_us
        self.substeps = max(1, round(step_us * 1e-6 / scenario.physics_dt_s))
        self.n_steps = round(scenario.duration_s * 1e6 / step_us)
        state0 = [0.0] * 12
        state0[0:3] = scenario.initial_pos_zup_m
        state0[8] = scenario.initial_yaw_zup_rad
        ground = scenario.ground
        if ground is not None and ground.compliant and state0[2] <= ground.height_m:
            # a start on the compliant ground: at rest on its feet, the springs carrying the weight
            state0[2] = ground.rest_z_m(scenario.mass_kg, scenario.gravity_mps2)
        self.actuators = make_actuators(scenario.actuators)
        self.plant = QuadPlant(
            scenario.mass_kg, scenario.inertia_kgm2, scenario.gravity_mps2, self.actuators,
            scenario.disturbance, ground, state0, drag=scenario.drag,
        )
        # The wind ([wind]) is sampled at the vehicle once per period and held over it.
        self.wind = Wind(scenario.wind) if scenario.wind is not None else None
        # In the air the motors start at hover; on the ground, at rest.
        hover = 0.0 if self.plant.on_ground else self.plant.hover_motor_thrust_n()
        self.actuators.initialise((hover,) * 4)
        self.payload = PayloadSchedule(scenario.payload)
        self._gripper_state: str | None = None  # the last gripper action applied (an edge applies an event)
        self.time_usec = 0
        self.step_index = 0
        self._apply_due_events()
        # Sensor mode ([sensors] truth = false): one sample per step, taken when the step's
        # state is reached (here, and at the end of advance), so measurements() is the same
        # whoever asks and however often.
        self.sensors = (None if scenario.sensors.truth
                        else SensorSuite(scenario.sensors, step_us, scenario.gravity_mps2))
        self._measurements: Measurements | None = None
        if self.sensors is not None:
            self._sample_sensors(None)
        else:
            self.fcu_state()  # loads its compiled code's cache now, not in the first period

    @property
    def done(self) -> bool:
        return self.step_index >= self.n_steps

    def _apply(self, event: PayloadEvent) -> None:
        self.plant.set_mass_properties(event.mass_kg, event.inertia_kgm2)

    def _apply_due_events(self) -> None:
        for event in self.payload.due(self.time_usec * 1e-6):
            self._apply(event)

    def apply_gripper_channel(self, channel: float) -> tuple[str, bool] | None:
        """The fcu's gripper channel (controls[4]): > 0.5 grab, < -0.5 release. Each change
        applies the scenario's next payload event of that kind (the fcu is never told the new
        mass). Returns (action, applied) on a change, else None."""
        action = "grab" if channel > 0.5 else "release" if channel < -0.5 else None
        if action is None or action == self._gripper_state:
            return None
        self._gripper_state = action
        return action, self.gripper(action)

    def gripper(self, action: str) -> bool:
        """A gripper command ("grab" / "release"): applies the scenario's next such event."""
        event = self.payload.on_gripper(action)
        if event is not None:
            self._apply(event)
        return event is not None

    def state(self) -> VehicleState:
        p = self.plant
        return VehicleState(p.pos_zup_m, p.vel_zup_mps, p.euler_zup_rad, p.rate_flu_radps)

    def kinematics(self) -> Kinematics:
        p = self.plant
        return Kinematics(self.time_usec, p.pos_zup_m, p.vel_zup_mps, p.euler_zup_rad, p.rate_flu_radps)

    def _sample_sensors(self, prev: Kinematics | None) -> None:
        self._measurements = self.sensors.sample(
            self.kinematics(), prev, thrust_per_mass_mps2=sum(self.actuators.motor_thrust_n) / self.plant.mass_kg,
            on_ground=bool(self.plant.on_ground))

    def measurements(self) -> Measurements:
        """This step's Measurements (sensor mode only): the IMU sample of this step and the
        baro samples and position fixes that ARRIVE at it (after their latency)."""
        if self._measurements is None:
            raise RuntimeError("measurements() needs [sensors] truth = false")
        return self._measurements

    def odometry(self) -> Odometry:
        return odometry_from_flat(self.plant.x, self.time_usec)

    def fcu_state(self, quantise: bool = False) -> VehicleState:
        """What the fcu makes of this period's odometry (float32 as on the wire with
        ``quantise``): ``state_from_odometry(self.odometry()[.quantised()])`` bit for bit,
        without the intermediate Odometry."""
        return state_through_odometry_flat(self.plant.x, quantise)

    def truth(self) -> Truth:
        p = self.plant
        return Truth(self.time_usec, p.mass_kg, p.inertia_kgm2, p.w1,
                     p.w2_at(self.time_usec * 1e-6),
                     tuple(self.actuators.motor_thrust_n), bool(p.on_ground), p.wind_zup_mps)

    def row(self) -> tuple:
        """The current state and truth, in SIM_COLUMNS order (zup, SI)."""
        p = self.plant
        x = p.x  # pos, euler, rate: x[0:3], x[6:9], x[9:12]
        t_s = self.time_usec * 1e-6
        return (
            t_s, x[0], x[1], x[2], x[6], x[7], x[8], x[9], x[10], x[11],
            p.mass_kg, *p.w1, *p.w2_at(t_s), *p.inertia_kgm2, *self.actuators.motor_thrust_n,
            *(self.sensors.gps_error_zup_m if self.sensors is not None else _NAN3),
            self.turbulence_force_z_n(),
        )

    def turbulence_force_z_n(self) -> float:
        """The vertical drag force of the turbulence and gusts (N, zup): the drag in the wind
        of this period less the drag in the steady wind alone."""
        if self.wind is None or self.plant.drag is None or not self.wind.turbulent:
            return 0.0
        now = self.plant.drag_force_zup_n()
        steady = self.plant.drag_force_zup_n(self.wind.steady)
        return now[2] - steady[2]

    def advance(self, motor_cmd_n) -> None:
        """Apply the command over one period and move the clock by ``step_us``."""
        c1, c2, c3, c4 = motor_cmd_n
        if not (math.isfinite(c1) and math.isfinite(c2) and math.isfinite(c3) and math.isfinite(c4)):
            raise ValueError(f"motor command {tuple(motor_cmd_n)!r} is not finite")
        prev = self.kinematics() if self.sensors is not None else None
        t_s = self.time_usec * 1e-6
        wind = (None if self.wind is None
                else self.wind.update(t_s, self.plant.pos_zup_m, self.plant.vel_zup_mps))
        self.plant.step(motor_cmd_n, t_s, self.step_us * 1e-6, self.substeps, wind)
        self.step_index += 1
        self.time_usec = self.step_index * self.step_us
        self._apply_due_events()
        if self.sensors is not None:
            self._sample_sensors(prev)

    def diverged(self) -> bool:
        x = self.plant.x
        # a finite sum is all finite (checked one by one only when it is not: an overflow)
        if not (math.isfinite(sum(x)) or all(math.isfinite(v) for v in x)):
            return True
        return abs(x[7]) > DIVERGED_PITCH_RAD or max(abs(x[0]), abs(x[1]), abs(x[2])) > DIVERGED_DISTANCE_M
