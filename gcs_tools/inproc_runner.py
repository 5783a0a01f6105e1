"""The in-process run: the sim and the flight core in one loop, no sockets.

Each period: the sim's odometry (NED/FRD, exactly what ODOMETRY carries; rounded to float32
with ``quantise=True`` as on the wire) -> FlightCore -> motor command -> sim. A lockstep run
over UDP goes through the same conversions and the same two classes.

In sensor mode (the scenario's ``[sensors] truth = false``) each period's Measurements
(sim.measurements(): the IMU sample, the fixes arriving) go to ``step_measurements`` and the
fcu's estimator instead; ``quantise=True`` sends them through the lockstep codec (encode the
sim's datagram, decode it as the fcu does, HIL_GPS around the fcu's home), so the run is
bit-identical to a lockstep run of the same scenario.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from contract.frames import f32
from fcu.autopilot import Autopilot
from fcu.config import (
    ConfigError,
    Controller,
    FlightConfig,
    estimator_config_from_table,
    flight_config_from_table,
)
from fcu.core.trajectory import Reference, reference_from_table
from fcu.flight import FCU_COLUMNS, FlightCore
from gcs_tools.kernel_warmup import compile_flight_core
from sim.scenario import Scenario
from sim.simulation import SIM_COLUMNS, Simulation

COLUMNS = (
    "t_s", "x_m", "y_m", "z_m", "phi_rad", "theta_rad", "psi_rad", "p_radps", "q_radps", "r_radps",
    "x_m_d", "y_m_d", "z_m_d", "phi_rad_d", "theta_rad_d", "psi_rad_d",
    "p_radps_d", "q_radps_d", "r_radps_d",
    "u_n", "tau_p_nm", "tau_q_nm", "tau_r_nm",
    "mass_est_kg", "mass_true_kg",
    "w1_hat_p", "w1_hat_q", "w1_hat_r", "w2_hat_p", "w2_hat_q", "w2_hat_r",
    "w3_hat_p", "w3_hat_q", "w3_hat_r",
    "w1_true_p", "w1_true_q", "w1_true_r", "w2_true_p", "w2_true_q", "w2_true_r",
    "inertia_true_p", "inertia_true_q", "inertia_true_r",
    "motor1_cmd_n", "motor2_cmd_n", "motor3_cmd_n", "motor4_cmd_n",
    "motor1_n", "motor2_n", "motor3_n", "motor4_n",
    "saturated",
    "x_m_est", "y_m_est", "z_m_est", "x_m_origin", "y_m_origin", "z_m_origin",
    "gps_err_x_m", "gps_err_y_m", "gps_err_z_m", "dist_force_z_n", "mass_seg_kg", "mass_seg_std_kg",
)


ROWS_CHUNK = 4096  # periods of rows handed to _fly's rows_out at a time


@dataclass
class RunResult:
    name: str
    scenario: str
    config: FlightConfig
    cols: dict[str, np.ndarray]
    steps: int
    wall_s: float
    diverged_at_s: float | None = None
    extra: dict = field(default_factory=dict)

    @property
    def dt_s(self) -> float:
        return self.config.inner_period_us * 1e-6


def scenario_config(scenario: Scenario, **changes) -> tuple[FlightConfig, Reference]:
    """The scenario's fcu config (preset + overrides) and reference, with ``changes`` on top."""
    try:
        config = flight_config_from_table(scenario.fcu_table)
        if changes:
            config = dataclasses.replace(config, **changes)
        reference = reference_from_table(scenario.reference_table)
        if reference is None:
            raise ConfigError("this scenario is flown from the ground link (reference kind = "
                              "\"ground\"): fly it with quadsitl up / quadsitl demo")
        return config, reference
    except ConfigError as exc:
        raise ConfigError(f"{scenario.source}: {exc}") from None


def run_name(config: FlightConfig) -> str:
    if config.controller == Controller.NESTED_ADAPTIVE:
        return f"{config.controller}-{config.thrust.mass_law}"
    return config.controller


def run_inproc(scenario: Scenario, config: FlightConfig, reference: Reference, *,
               quantise: bool = False, progress: Callable[[int], None] | None = None,
               record: bool = True) -> RunResult:
    """Fly ``scenario`` with ``config``; returns every period's row (``COLUMNS``).

    ``quantise=True`` rounds the odometry and the motor commands to float32 as the wire
    does, so the run is bit-identical to a lockstep run of the same scenario."""
    compile_flight_core(config, scenario)
    sim = Simulation(scenario, config.inner_period_us)
    autopilot = Autopilot(FlightCore(config), reference, estimator=_estimator(scenario))
    return _fly(sim, autopilot, config, scenario.name, quantise=quantise, record=record, progress=progress)


def _estimator(scenario: Scenario):
    """The fcu's estimator from the scenario's [fcu.estimator] table (the fcu's own; its
    defaults without one). Used only if the sim sends measurements."""
    from fcu.estimator import Estimator

    try:
        return Estimator(estimator_config_from_table(scenario.fcu_table))
    except ConfigError as exc:
        raise ConfigError(f"{scenario.source}: {exc}") from None


class WireMeasurements:
    """Measurements through the lockstep codec as in a lockstep run: encoded by the sim
    (contract.codec.encode_measurements, its scenario's origin), decoded by the fcu
    (measurements_from_msgs, HIL_GPS around the fcu's ``home``)."""

    def __init__(self, sim_origin, home: tuple[float, float, float] | None = None) -> None:
        from contract.codec import FCU_COMPONENT_ID, SIM_COMPONENT_ID, Codec
        from contract.frames import FlatEarth
        from contract.sensors import PX4_HOME

        self.sim_codec = Codec(1, SIM_COMPONENT_ID)
        self.fcu_codec = Codec(1, FCU_COMPONENT_ID)
        self.sim_origin = sim_origin
        self.fcu_origin = FlatEarth(*(home or PX4_HOME))

    def __call__(self, meas):
        from contract.codec import encode_measurements, measurements_from_msgs

        data = encode_measurements(self.sim_codec, meas, 0, self.sim_origin)
        return measurements_from_msgs(self.fcu_codec.decode(data), self.fcu_origin)


def _fly(sim: Simulation, autopilot: Autopilot, config: FlightConfig, name: str, *, quantise: bool,
         record: bool = True, progress: Callable[[int], None] | None = None,
         before: Callable[[int], None] | None = None, after: Callable[[int], None] | None = None,
         stop: Callable[[], bool] | None = None, home: tuple[float, float, float] | None = None,
         rows_out: Callable[[list[tuple], list[tuple]], None] | None = None) -> RunResult:
    """The one in-process loop: each period the sim's odometry (float32 as on the wire with
    ``quantise``), ``before(now_us)``, the vehicle tick, ``after(now_us)``, the rows, then
    the gripper channel and the command to the sim; until the sim's end, ``stop()`` or a
    divergence. ``rows_out(sim_rows, fcu_rows)`` (with ``record``) is handed the rows as
    they accumulate, ROWS_CHUNK periods at a time and the rest at the end (a log written
    while the flight goes on)."""
    sim_rows: list[tuple] = []
    fcu_rows: list[tuple] = []
    diverged_at = None
    every = max(1, sim.n_steps // 200)
    sensors = getattr(sim, "sensors", None) is not None
    wire = WireMeasurements(sim.scenario.sensors.origin, home) if sensors and quantise else None
    handed = 0  # rows given to rows_out so far
    t0 = time.perf_counter()
    while True:
        now_us = sim.time_usec
        if sensors:
            meas = sim.measurements()
            if wire is not None:
                meas = wire(meas)
        else:
            state = sim.fcu_state(quantise)  # == state_from_odometry(sim.odometry()[.quantised()])
        if before is not None:
            before(now_us)
        if sensors:
            cmd = autopilot.step_measurements(meas, now_us)
        else:
            cmd = autopilot.step(state, now_us)
        if after is not None:
            after(now_us)
        if record:
            sim_rows.append(sim.row())
            fcu_rows.append(autopilot.row())
            if rows_out is not None and len(sim_rows) - handed >= ROWS_CHUNK:
                rows_out(sim_rows[handed:], fcu_rows[handed:])
                handed = len(sim_rows)
        if sim.done or (stop is not None and stop()):
            break
        if cmd.gripper:
            sim.apply_gripper_channel(cmd.gripper)
        motors = cmd.motor_thrust_n
        sim.advance(f32(motors) if quantise else motors)
        if sim.diverged():
            diverged_at = sim.time_usec * 1e-6
            break
        if progress is not None and sim.step_index % every == 0:
            progress(every)
    wall = time.perf_counter() - t0
    if rows_out is not None and record:
        rows_out(sim_rows[handed:], fcu_rows[handed:])
    cols = join_columns(sim_rows, fcu_rows) if record else {}
    return RunResult(run_name(config), name, config, cols, sim.step_index, wall, diverged_at)


def join_columns(sim_rows: list[tuple], fcu_rows: list[tuple]) -> dict[str, np.ndarray]:
    """Sim rows (SIM_COLUMNS) and fcu rows (FCU_COLUMNS) of the same periods -> columns."""
    s = np.array(sim_rows, dtype=float).reshape(-1, len(SIM_COLUMNS))
    f = np.array(fcu_rows, dtype=float).reshape(-1, len(FCU_COLUMNS))
    if len(s) != len(f) or not np.array_equal(s[:, 0], f[:, 0]):
        raise ValueError("sim and fcu rows do not cover the same periods")
    cols = {name: s[:, i] for i, name in enumerate(SIM_COLUMNS)}
    cols.update({name: f[:, i] for i, name in enumerate(FCU_COLUMNS) if name != "t_s"})
    return {name: cols[name] for name in COLUMNS}


class _SimStep:
    """The sim's truth log as a logger of the in-process loop: ``step(sim, now_us)``."""

    def __init__(self, truth_log) -> None:
        self.truth_log = truth_log

    def step(self, sim, now_us: int) -> None:
        self.truth_log.step(sim)

    def close(self) -> None:
        self.truth_log.close()


def _ulogs(out: Path, config: FlightConfig, link, home, sim) -> tuple:
    """The fcu's flight log (told of the link's texts and parameter changes) and the sim's
    truth log, as the two processes of a lockstep run write them."""
    from fcu.logger import FlightLogger
    from sim.truth_log import TruthLog

    flight_log = FlightLogger(out / "fcu.ulg", config, link.params.values(), home=home or link.home)
    link.text_listeners.append(flight_log.statustext)
    link.params.listeners.append(flight_log.param_changed)
    return flight_log, _SimStep(TruthLog(out / "sim.ulg"))


def run_ground_inproc(scenario: Scenario, steps, *, config: FlightConfig | None = None,
                      quantise: bool = True, stop_when_landed: bool = True,
                      home: tuple[float, float, float] | None = None, log=None,
                      rows_out: Callable[[list[tuple], list[tuple]], None] | None = None,
                      ulog_dir: Path | None = None) -> tuple[RunResult, object]:
    """Fly a ground scenario (``[reference] kind = "ground"``) in one process: the vehicle's
    ground link and Commander driven by a scripted ground station (fcu.script) on sim time,
    no sockets. The same script given to `quadsitl fcu --script` in lockstep flies the same
    trajectory (quantise=True rounds to float32 as the wire does). Stops at the scenario's
    duration, or once landed and disarmed after the script is done. Returns the run (its
    ``extra["estimator_status"]``: the estimator's status at the end, on sensors) and the
    station's FlightRecord (reached items, results, texts, m_hat, landed time). ``ulog_dir``:
    the flight's ULogs there as the processes write them (fcu.ulg, sim.ulg; joined as
    vehicle.ulg by the caller)."""
    from contract.codec import Codec
    from fcu.links.ground import DEFAULT_HOME, VehicleLink
    from fcu.script import ADDR, ScriptedGround
    from fcu.vehicle import Commander

    if config is None:
        try:
            config = flight_config_from_table(scenario.fcu_table)
        except ConfigError as exc:
            raise ConfigError(f"{scenario.source}: {exc}") from None
    compile_flight_core(config, scenario)
    sim = Simulation(scenario, config.inner_period_us)
    core = FlightCore(config)
    commander = Commander(log=log)
    link = VehicleLink(core, Codec(1, 1), commander=commander, outputs=(ADDR,), home=home or DEFAULT_HOME,
                       log=log)
    ground = ScriptedGround(steps, log=log)
    autopilot = Autopilot(core, commander=commander, estimator=_estimator(scenario))
    logs = _ulogs(Path(ulog_dir), config, link, home, sim) if ulog_dir is not None else ()

    def after(now_us: int) -> None:
        ground.observe(link.poll(now_us), now_us)
        for lg in logs:
            lg.step(autopilot if lg is logs[0] else sim, now_us)

    try:
        run = _fly(sim, autopilot, config, scenario.name,
                   quantise=quantise, home=home,
                   before=lambda now_us: ground.before_step(link, now_us), after=after,
                   stop=lambda: stop_when_landed and ground.done and ground.record.landed_disarmed_s is not None,
                   rows_out=rows_out)
    finally:
        for lg in logs:
            lg.close()
    run.extra["estimator_status"] = autopilot.estimator_status()  # on sensors; None on the truth
    return run, ground.record
