"""The flight log as ULog (as PX4's logger module, much reduced): the vehicle's topics with
PX4's names and fields, streamed to disk as it flies (``fcu --ulog FILE``; ``up --out`` and
``demo`` give each vehicle one).

What a PX4 vehicle logs of itself, in NED/FRD (contract.frames converts), each control
period unless said otherwise:

- ``vehicle_local_position`` (x, y, z, vx, vy, vz, heading and the four validity flags): the
  state the laws flew on (the estimate on sensors, invalid until it exists);
- ``vehicle_local_position_setpoint`` (x, y, z, yaw), ``vehicle_attitude`` (q),
  ``vehicle_attitude_setpoint`` (q_d, thrust_body), ``vehicle_angular_velocity`` (xyz),
  ``vehicle_rates_setpoint`` (roll, pitch, yaw, thrust_body);
- ``vehicle_thrust_setpoint`` / ``vehicle_torque_setpoint`` (xyz) and ``actuator_motors``
  (control[12], unused NaN), normalised as PX4's allocation normalises them (thrust 1: four
  motors at their maximum; torque 1: fcu.core.px4_cascade.Px4Airframe's unit; a motor 1: its
  maximum thrust);
- ``vehicle_status`` (nav_state, arming_state in PX4's numbers) and ``vehicle_land_detected``
  (landed, maybe_landed, ground_contact): on every change and every 0.5 s;
- in sensor mode: ``sensor_combined`` per IMU sample, ``vehicle_gps_position`` per GPS fix
  (latitude and longitude around the fcu's home), ``vehicle_mocap_odometry`` per mocap fix,
  ``estimator_status`` every 0.2 s;
- quadsitl's own: ``quadsitl_adaptation`` (m̂, ŵ1, ŵ2, ŵ3, the mass since the last payload
  event and its σ), ``quadsitl_wrench`` (thrust N, torques N m FRD), ``quadsitl_motors``
  (commanded thrust, N), ``quadsitl_lockstep`` (the link's counters, every 1 s).

The truth never reaches the fcu (DESIGN 4): its ``*_groundtruth`` topics are the sim's log
(sim --ulog), and ``quadsitl log merge`` (``up --out`` and ``demo`` run it) joins the two
into one file per vehicle. Every parameter's value is in the definitions, a change as a
parameter message; every STATUSTEXT is a logged string at its severity; the info keys are
those Flight Review reads.

A restarted sim (its time goes back) closes the file as ``NAME.segN.ulg`` and starts NAME
again (contract.csvlog.keep_segment), so every file's timestamps increase.
"""

from __future__ import annotations

import math
import uuid

from contract.csvlog import keep_segment
from contract.frames import FlatEarth, euler_zup_to_ned, flip_yz, quat_from_euler
from contract.sensors import PX4_HOME, PositionSource
from contract.ulog import LogLevel, ULogWriter, write_info
from fcu.flight import FCU_COLUMNS
from fcu.vehicle.modes import Mode

NAN = math.nan
STATUS_EVERY_US = 500_000
ESTIMATOR_EVERY_US = 200_000
LOCKSTEP_EVERY_US = 1_000_000
DEFAULT_RATE_HZ = 100.0  # the per-period topics' rate (PX4's logger logs most at 10-50 Hz; 0: every period)

# vehicle_status.msg (NAVIGATION_STATE_*, ARMING_STATE_*)
PX4_NAV_STATE: dict[Mode, int] = {
    Mode.MANUAL: 0, Mode.ALTCTL: 1, Mode.POSCTL: 2, Mode.MISSION: 3, Mode.HOLD: 4, Mode.RTL: 5,
    Mode.ACRO: 10, Mode.OFFBOARD: 14, Mode.STABILIZED: 15, Mode.TAKEOFF: 17, Mode.LAND: 18,
}
ARMING_STATE_DISARMED, ARMING_STATE_ARMED = 1, 2

TOPICS: dict[str, list[tuple[str, str]]] = {
    "vehicle_local_position": [("float", "x"), ("float", "y"), ("float", "z"), ("float", "vx"), ("float", "vy"),
                               ("float", "vz"), ("float", "heading"), ("bool", "xy_valid"), ("bool", "z_valid"),
                               ("bool", "v_xy_valid"), ("bool", "v_z_valid")],
    "vehicle_local_position_setpoint": [("float", "x"), ("float", "y"), ("float", "z"), ("float", "yaw")],
    "vehicle_attitude": [("float[4]", "q")],
    "vehicle_attitude_setpoint": [("float[4]", "q_d"), ("float[3]", "thrust_body")],
    "vehicle_angular_velocity": [("float[3]", "xyz")],
    "vehicle_rates_setpoint": [("float", "roll"), ("float", "pitch"), ("float", "yaw"), ("float[3]", "thrust_body")],
    "vehicle_thrust_setpoint": [("float[3]", "xyz")],
    "vehicle_torque_setpoint": [("float[3]", "xyz")],
    "actuator_motors": [("float[12]", "control")],
    "vehicle_status": [("uint8_t", "nav_state"), ("uint8_t", "arming_state"), ("bool", "failsafe"),
                       ("uint8_t", "system_id")],
    "vehicle_land_detected": [("bool", "landed"), ("bool", "maybe_landed"), ("bool", "ground_contact")],
    "quadsitl_adaptation": [("float", "mass_est_kg"), ("float[3]", "w1_hat"), ("float[3]", "w2_hat_radps2"),
                            ("float[3]", "w3_hat_kgm2"), ("float", "mass_seg_kg"), ("float", "mass_seg_std_kg")],
    "quadsitl_wrench": [("float", "thrust_n"), ("float[3]", "torque_frd_nm")],
    "quadsitl_motors": [("float[4]", "cmd_n")],
    "quadsitl_lockstep": [("uint64_t", "steps"), ("uint64_t", "duplicates"), ("uint64_t", "stale"),
                          ("uint64_t", "rejected"), ("uint32_t", "restarts")],
}
SENSOR_TOPICS: dict[str, list[tuple[str, str]]] = {
    "sensor_combined": [("float[3]", "gyro_rad"), ("float[3]", "accelerometer_m_s2")],
    "vehicle_gps_position": [("double", "latitude_deg"), ("double", "longitude_deg"), ("double", "altitude_msl_m"),
                             ("float", "eph"), ("float", "epv"), ("float", "vel_n_m_s"), ("float", "vel_e_m_s"),
                             ("float", "vel_d_m_s"), ("uint8_t", "fix_type"), ("uint8_t", "satellites_used")],
    "vehicle_mocap_odometry": [("float[3]", "position"), ("float[4]", "q")],
    "estimator_status": [("float", "pos_horiz_accuracy"), ("float", "pos_vert_accuracy"),
                         ("float", "pos_test_ratio"), ("float", "time_since_fix_s"), ("bool", "healthy")],
}

_C = {name: k for k, name in enumerate(FCU_COLUMNS)}
_SP = [_C[c] for c in ("x_m_d", "y_m_d", "z_m_d")]
_ATT_D = [_C[c] for c in ("phi_rad_d", "theta_rad_d", "psi_rad_d")]
_RATE_D = [_C[c] for c in ("p_radps_d", "q_radps_d", "r_radps_d")]
_U, _TAU = _C["u_n"], [_C[c] for c in ("tau_p_nm", "tau_q_nm", "tau_r_nm")]
_MOTORS = [_C[f"motor{i}_cmd_n"] for i in range(1, 5)]
_MASS = [_C[c] for c in ("mass_est_kg", "w1_hat_p", "w1_hat_q", "w1_hat_r", "w2_hat_p", "w2_hat_q", "w2_hat_r",
                         "w3_hat_p", "w3_hat_q", "w3_hat_r", "mass_seg_kg", "mass_seg_std_kg")]


class FlightLogger:
    """A service hook (``step(autopilot, time_usec)`` after each control step, ``reset()``
    on a sim restart) writing the vehicle's ULog to ``path``.

    config : the FlightConfig (the airframe's limits normalise the setpoints).
    params : {name: value} at start (the ground link's, or none); ``param_changed`` later.
    stats : a callable returning the lockstep client's ClientStats, or None.
    """

    def __init__(self, path, config, params: dict | None = None, *, sysid: int = 1, dialect: str = "px4",
                 home: tuple[float, float, float] | None = None, stats=None, rate_hz: float = DEFAULT_RATE_HZ,
                 rotate_bytes: int | None = None) -> None:
        from fcu.core.px4_cascade import Px4Airframe

        if not (rate_hz >= 0.0 and math.isfinite(rate_hz)):
            raise ValueError(f"the log rate must be >= 0 Hz (0: every control period), got {rate_hz!r}")
        if rotate_bytes is not None and rotate_bytes <= 0:
            raise ValueError(f"rotate_bytes must be positive, got {rotate_bytes}")
        self.rotate_bytes = rotate_bytes  # a new segment past this size (None: never)
        self.path, self.sysid, self.dialect, self.stats = str(path), sysid, dialect, stats
        # the per-period topics every interval_us of sim time (0: every period)
        self.interval_us = round(1e6 / rate_hz) if rate_hz > 0 else 0
        self.params = dict(params or {})
        self.origin = FlatEarth(*(home or PX4_HOME))
        frame = Px4Airframe.of(config.px4, config.vehicle)
        self._thrust_max_n = frame.thrust_total_max_n
        self._torque_unit_nm = frame.torque_per_unit_nm
        self._motor_max_n = frame.thrust_total_max_n / 4.0
        self._controller = str(config.controller.value)
        self.segments = 0
        self._open()

    # -- the file ------------------------------------------------------------------------------
    def _open(self) -> None:
        self.log = log = ULogWriter(self.path)
        for name, fields in {**TOPICS, **SENSOR_TOPICS}.items():
            log.add_format(name, fields)
        write_info(log, sys_uuid=f"quadsitl-{self.sysid}-{uuid.uuid4().hex[:12]}",
                   extra={"quadsitl_controller": self._controller, "quadsitl_dialect": self.dialect,
                          "quadsitl_segment": self.segments})
        for name, value in self.params.items():
            log.parameter(name, value)
        self._ids = {name: log.subscribe(name) for name in (*TOPICS, *SENSOR_TOPICS)}
        self._p = {name: log.packer(i) for name, i in self._ids.items()}
        self._last_status: tuple | None = None
        self._last_land: tuple | None = None
        self._status_at = self._land_at = self._est_at = self._stats_at = -(1 << 62)
        self._t_us = 0
        self._due_us = 0

    def close(self) -> None:
        self.log.close()

    def reset(self) -> None:
        """A sim restart (or a rotation): this file becomes the next segment beside it, NAME
        starts again with its definitions and the parameters as they are now."""
        self.log.close()
        self.segments += 1
        keep_segment(self.path)
        self._open()

    # -- what the ground link tells ------------------------------------------------------------
    def statustext(self, severity: int, text: str) -> None:
        """A STATUSTEXT as a logged string at its MAV_SEVERITY (0 EMERGENCY .. 7 DEBUG: the
        same scale as ULog's levels), dated by the last step."""
        level = LogLevel(ord("0") + min(max(int(severity), 0), 7))
        self.log.log(level, self._t_us, text)

    def param_changed(self, name: str, value: float) -> None:
        self.params[name] = value
        self.log.parameter(name, value)

    # -- each control period -------------------------------------------------------------------
    def step(self, autopilot, time_usec: int) -> None:
        t = self._t_us = int(time_usec)
        if t < self._due_us:
            if autopilot.sensor_mode:
                self._fixes(autopilot)
            return
        self._due_us = t - t % self.interval_us + self.interval_us if self.interval_us else t
        p = self._p
        row = autopilot.row()
        state = autopilot.last_state
        if state is not None and not autopilot.awaiting_estimate:
            x, y, z = flip_yz(state.pos_zup_m)
            vx, vy, vz = flip_yz(state.vel_zup_mps)
            euler = euler_zup_to_ned(state.euler_zup_rad)
            p["vehicle_local_position"](t, x, y, z, vx, vy, vz, euler[2], True, True, True, True)
            p["vehicle_attitude"](t, *quat_from_euler(euler))
            p["vehicle_angular_velocity"](t, *flip_yz(state.rate_flu_radps))
        else:
            p["vehicle_local_position"](t, NAN, NAN, NAN, NAN, NAN, NAN, NAN, False, False, False, False)
        sp = flip_yz(tuple(row[k] for k in _SP))
        att_d = euler_zup_to_ned(tuple(row[k] for k in _ATT_D))
        thrust_body = (0.0, 0.0, -row[_U] / self._thrust_max_n)
        p["vehicle_local_position_setpoint"](t, *sp, att_d[2])
        p["vehicle_attitude_setpoint"](t, *quat_from_euler(att_d), *thrust_body)
        p["vehicle_rates_setpoint"](t, *flip_yz(tuple(row[k] for k in _RATE_D)), *thrust_body)
        p["vehicle_thrust_setpoint"](t, *thrust_body)
        tau_frd = flip_yz(tuple(row[k] for k in _TAU))
        unit = self._torque_unit_nm
        p["vehicle_torque_setpoint"](t, tau_frd[0] / unit[0], tau_frd[1] / unit[1], tau_frd[2] / unit[2])
        motors = [row[k] for k in _MOTORS]
        m_max = self._motor_max_n
        p["actuator_motors"](t, *(f / m_max for f in motors), *(NAN,) * 8)
        p["quadsitl_adaptation"](t, *(row[k] for k in _MASS))
        p["quadsitl_wrench"](t, row[_U], *tau_frd)
        p["quadsitl_motors"](t, *motors)
        self._vehicle_status(autopilot, t)
        if autopilot.sensor_mode:
            self._sensors(autopilot, t)
        if self.stats is not None and t - self._stats_at >= LOCKSTEP_EVERY_US:
            self._stats_at = t
            s = self.stats()
            p["quadsitl_lockstep"](t, s.steps, s.duplicates, s.stale, s.rejected, s.restarts)
        if self.rotate_bytes is not None and self.log.bytes_written >= self.rotate_bytes:
            self.reset()

    def _vehicle_status(self, autopilot, t: int) -> None:
        c = autopilot.commander
        if c is None:  # a scripted reference: flown as an offboard setpoint stream, armed
            status = (PX4_NAV_STATE[Mode.OFFBOARD], ARMING_STATE_ARMED, False, self.sysid)
            land = (False, False, False)
        else:
            status = (PX4_NAV_STATE.get(Mode(c.nav_state), PX4_NAV_STATE[Mode.HOLD]),
                      ARMING_STATE_ARMED if c.armed else ARMING_STATE_DISARMED, c.failsafe is not None, self.sysid)
            landed = bool(c.landed) or not c.armed
            land = (landed, landed, landed)
        if status != self._last_status or t - self._status_at >= STATUS_EVERY_US:
            self._p["vehicle_status"](t, *status)
            self._last_status, self._status_at = status, t
        if land != self._last_land or t - self._land_at >= STATUS_EVERY_US:
            self._p["vehicle_land_detected"](t, *land)
            self._last_land, self._land_at = land, t

    def _sensors(self, autopilot, t: int) -> None:
        """A due period: its IMU samples, its fixes, the estimator's status when due."""
        p = self._p
        meas = autopilot.last_measurements
        if meas is not None:
            for s in meas.imu:
                p["sensor_combined"](s.time_usec, *s.gyro_frd_radps, *s.accel_frd_mps2)
        self._fixes(autopilot)
        if t - self._est_at >= ESTIMATOR_EVERY_US:
            st = autopilot.estimator_status()
            if st is not None:
                self._est_at = t
                pv = st.pos_var_ned_m2
                p["estimator_status"](t, math.sqrt(max(pv[0] + pv[1], 0.0)), math.sqrt(max(pv[2], 0.0)),
                                      st.test_ratio_pos, min(st.time_since_fix_s, 3.4e38), st.healthy)

    def _fixes(self, autopilot) -> None:
        """Every position fix (GPS, mocap) as it arrived, whatever the rate."""
        p = self._p
        meas = autopilot.last_measurements
        if meas is not None:
            for f in meas.position:
                if f.source is PositionSource.GPS:
                    lat, lon, alt = self.origin.geodetic_from_ned(f.pos_ned_m)
                    vel = f.vel_ned_mps or (NAN, NAN, NAN)
                    p["vehicle_gps_position"](f.time_usec, lat, lon, alt, f.pos_std_m[0], f.pos_std_m[2], *vel,
                                              max(0, min(255, f.fix_type)), max(0, min(255, f.satellites)))
                else:
                    p["vehicle_mocap_odometry"](f.time_usec, *f.pos_ned_m, *(f.q_wxyz_ned_frd or (NAN,) * 4))
