"""The fcu's end of the lockstep link, sans I/O (DESIGN 4).

Each ODOMETRY advances the flight core to its ``time_usec`` and is answered by
HIL_ACTUATOR_CONTROLS with the same ``time_usec``. A repeated ``time_usec`` (the sim's resend)
is answered from the cache without stepping twice; an older one is dropped. A new
``reset_counter``, or time going back after the link was lost, is a restarted sim: the core
is reset and flown again. The fcu never receives truth from the sim.

Sensor mode (the sim's ``[sensors] truth = false``; the fcu learns it from the wire): each
datagram is HIL_SENSOR, the trigger with this step's sim time, then any position fix
arriving at this step (mocap ODOMETRY with a pose covariance, HIL_GPS; each stamped when
taken). The trigger's ``time_usec`` is deduplicated exactly as ODOMETRY's is; the datagram's
messages become Measurements (contract.codec.measurements_from_msgs, HIL_GPS mapped to local
NED around the fcu's own home) for ``autopilot.step_measurements``. A restart is seen from a
mocap fix's ``reset_counter`` or from time going back after the link was lost.

Anything else is refused and counted in ``stats.rejected`` before it touches the core: other
message types, MAVLink 1 frames, frames from another system or component than the sim's,
ODOMETRY in frames we do not speak or with non-finite or implausible fields.
"""

from __future__ import annotations

from dataclasses import dataclass

from contract.codec import (
    SIM_COMPONENT_ID,
    Codec,
    from_peer,
    measurements_from_msgs,
    odometry_from_msg,
)
from contract.csvlog import RowLog
from contract.frames import FlatEarth, state_from_odometry
from contract.sensors import PX4_HOME


@dataclass
class ClientStats:
    steps: int = 0
    duplicates: int = 0
    stale: int = 0
    rejected: int = 0  # not a usable ODOMETRY from the sim (undecodable frames: codec.rejected)
    restarts: int = 0


class LockstepClient:
    """The fcu's end of the lockstep link around one vehicle tick (fcu.autopilot.Autopilot)."""

    def __init__(self, autopilot, codec: Codec, *, log=None, record: bool | RowLog = False,
                 step_on_receive: bool = True, monitor=None, pre_step=None,
                 home: tuple[float, float, float] | None = None, gps_vel_std_mps: float | None = None) -> None:
        self.autopilot = autopilot
        self.codec = codec
        self.log = log or (lambda msg: None)
        # record: True keeps the rows in memory (tests, in process); a RowLog streams them
        self.record = record is True or isinstance(record, RowLog)
        self.rows: list[tuple] | RowLog = record if isinstance(record, RowLog) else []
        self.stats = ClientStats()
        self.reset_counter: int | None = None
        self.last_time_usec: int | None = None
        self._reply: bytes | None = None
        self.link_lost = False
        # --clock wall: ODOMETRY only updates the latest state; loops run on wall deadlines.
        self.step_on_receive = step_on_receive
        self.latest_state = None
        self.wall_s: float | None = None
        self.monitor = monitor  # e.g. the Zenoh publisher: monitor.step(autopilot, time_usec)
        self.pre_step = pre_step  # pre_step(time_usec) before each tick (a scripted ground station)
        # sensor mode: the flat-earth origin of HIL_GPS (the fcu's --home) and the GPS's
        # velocity accuracy (HIL_GPS carries none; None: the estimator's floor)
        self.origin = FlatEarth(*(home or PX4_HOME))
        self.gps_vel_std_mps = gps_vel_std_mps
        self.sensor_mode = False
        self._sensor_counter_seen = False

    def datagram_received(self, data: bytes, wall_s: float | None = None) -> list[bytes]:
        """``wall_s``: the wall clock on arrival, for the ground-link timeouts (None: none)."""
        self.wall_s = wall_s
        out = []
        system_id = self.codec.mav.srcSystem
        msgs = self.codec.decode(data)
        if msgs and (msgs[0].get_type() == "HIL_SENSOR" or any(m.get_type() == "HIL_SENSOR" for m in msgs[1:])):
            return self._sensor_datagram(msgs, system_id)
        for msg in msgs:
            if msg.get_type() != "ODOMETRY" or not from_peer(msg, system_id, SIM_COMPONENT_ID):
                self.stats.rejected += 1
                continue
            try:
                odo = odometry_from_msg(msg)
                state = state_from_odometry(odo)  # before anything changes: it may refuse too
            except ValueError as exc:
                self.stats.rejected += 1
                if self.stats.rejected <= 10 or self.stats.rejected % 1000 == 0:
                    self.log(f"fcu: rejected ODOMETRY ({self.stats.rejected} so far): {exc}")
                continue
            reply = self._on_odometry(odo, state, int(msg.reset_counter))
            if reply is not None:
                out.append(reply)
        return out

    def _sensor_datagram(self, msgs, system_id: int) -> list[bytes]:
        """One sensor-mode datagram: HIL_SENSOR and the fixes that came with it."""
        mine = []
        for msg in msgs:
            if from_peer(msg, system_id, SIM_COMPONENT_ID) and msg.get_type() in ("HIL_SENSOR", "ODOMETRY", "HIL_GPS"):
                mine.append(msg)
            else:
                self.stats.rejected += 1
        try:
            meas = measurements_from_msgs(mine, self.origin, self.gps_vel_std_mps)
        except ValueError as exc:
            self.stats.rejected += 1
            if self.stats.rejected <= 10 or self.stats.rejected % 1000 == 0:
                self.log(f"fcu: rejected a sensor datagram ({self.stats.rejected} so far): {exc}")
            return []
        if not self.sensor_mode:
            self.sensor_mode = True
            self.log("fcu: sensor mode (HIL_SENSOR from the sim): flying on the state estimator")
        # HIL_SENSOR has no reset_counter: a mocap fix's is the sim's instance; the first one
        # seen is adopted (the steps before it had none), a later change is a restart.
        counters = [int(m.reset_counter) for m in mine if m.get_type() == "ODOMETRY"]
        known = self.reset_counter if self.reset_counter is not None else 0
        reset_counter = known
        if counters:
            reset_counter = counters[0]
            if not self._sensor_counter_seen:
                self._sensor_counter_seen = True
                if self.reset_counter is not None:
                    self.reset_counter = reset_counter
        reply = self._on_odometry(meas, None, reset_counter)
        return [] if reply is None else [reply]

    def _on_odometry(self, odo, state, reset_counter: int) -> bytes | None:
        """``odo``: an Odometry with its ``state`` (truth mode), or Measurements with state
        None (sensor mode); both carry the step's ``time_usec``."""
        t = odo.time_usec
        if self.reset_counter is None:
            self.reset_counter = reset_counter
            self.log(f"fcu: sim connected (reset_counter {reset_counter}) at t = {t * 1e-6:.4f} s")
        elif reset_counter != self.reset_counter or (self.link_lost and self.last_time_usec is not None
                                                      and t < self.last_time_usec):
            self.stats.restarts += 1
            self.log(f"fcu: sim restarted (reset_counter {self.reset_counter} -> {reset_counter}, "
                     f"t = {t * 1e-6:.4f} s); flight core reset")
            self.reset_counter = reset_counter
            self.autopilot.reset()
            if self.monitor is not None:
                self.monitor.reset()
            self.last_time_usec = None
            self._reply = None
            if isinstance(self.rows, RowLog):
                self.rows.new_segment()  # the flight before the restart stays on disk
            else:
                self.rows = []
        self.link_lost = False
        if not self.step_on_receive:
            if self.last_time_usec is None or t > self.last_time_usec:
                # the sim's time is taken whether or not there is a state yet (an estimator
                # before its first fix): the link is alive, and a time that goes back later
                # is a restart, not a comparison with nothing
                self.last_time_usec = t
                if state is None:  # sensor mode on the wall clock: the estimator runs on arrival
                    state = self.autopilot.estimate(odo)
                if state is not None:
                    self.latest_state = state
            return None
        if self.last_time_usec is not None:
            if t == self.last_time_usec:
                self.stats.duplicates += 1
                return self._reply
            if t < self.last_time_usec:
                self.stats.stale += 1
                return None
        if self.pre_step is not None:
            self.pre_step(t)
        if state is None:
            cmd = self.autopilot.step_measurements(odo, t, self.wall_s)
        else:
            cmd = self.autopilot.step(state, t, self.wall_s)
        self.last_time_usec = t
        self._reply = self.codec.encode_actuators(t, cmd.motor_thrust_n, cmd.gripper)
        self.stats.steps += 1
        if self.record:
            self.rows.append(self.autopilot.row())
        if self.monitor is not None:
            self.monitor.step(self.autopilot, t)
        return self._reply
