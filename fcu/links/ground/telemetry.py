"""Telemetry (DESIGN 5): what the vehicle says, and when.

``Telemetry`` reads the flight core and, with a vehicle, the Commander, and builds each
message with the pure encoders of fcu.links.ground.encoders; ``Streams`` decides what is
due on sim time, with rates set by MAV_CMD_SET_MESSAGE_INTERVAL and one-shots by
MAV_CMD_REQUEST_MESSAGE.
"""

from __future__ import annotations

import math

from contract.frames import euler_zup_to_ned, pos_zup_to_ned, vel_zup_to_ned
from fcu.links.ground.apm_modes import CopterMode, copter_base_mode
from fcu.links.ground.encoders import (  # noqa: F401 - re-exported: link, __init__, tests
    _AUTO_FLAGS,
    ARDUPILOT_RATES_HZ,
    AUTOPILOTS,
    CAPABILITIES,
    DEFAULT_RATES_HZ,
    EKF_ATTITUDE_ONLY,
    EKF_UNINITIALIZED,
    EKF_VALID_FLAGS,
    GPS_STALE_US,
    MSG_ID_PROTOCOL_VERSION,
    NO_MISSION_TOTAL,
    ONE_SHOTS,
    PX4_BASE_MODE_FLAGS,
    SENSORS,
    SIM_SENSORS,
    STATUSTEXT_CHUNK,
    STREAM_IDS,
    VEHICLE_RATES_HZ,
    M,
    ProtocolVersionMessage,
    _clamp16,
    _msg_id,
    autopilot_id,
    encode_altitude,
    encode_autopilot_version,
    encode_battery_status,
    encode_ekf_status_report,
    encode_extended_sys_state,
    encode_gps_raw_int,
    encode_heartbeat,
    encode_home_position,
    encode_mission_current,
    encode_named_value_float,
    encode_protocol_version,
    encode_state,
    encode_statustext,
    encode_sys_status,
    encode_system_time,
    encode_vfr_hud,
    px4_base_mode,
)
from fcu.vehicle import MISSION
from fcu.vehicle.mission import mission_state
from fcu.vehicle.modes import px4_custom_mode


# -- what the vehicle says ----------------------------------------------------------------
class Telemetry:
    """The current value of each message, from the flight core (and the Commander, if any).

    ``link`` gives the codec, the clock, sim_lost and the rejected count. ``copter``: in
    ArduCopter's dialect its CopterModes (apm_modes), which say the heartbeat's mode; then
    the mission's numbering starts after ArduPilot's home item (``seq_offset`` 1).
    """

    def __init__(self, link, core, origin, commander=None, autopilot: int = M.MAV_AUTOPILOT_PX4,
                 copter=None, capabilities: int = CAPABILITIES) -> None:
        self.link, self.core, self.origin, self.commander = link, core, origin, commander
        self.autopilot, self.copter, self.capabilities = autopilot, copter, capabilities
        self.seq_offset = 0 if copter is None else 1

    def home(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(lat deg, lon deg, alt AMSL m) and local NED (m) of home: the Commander's (set at
        arming, what RTL and the fence use) or, without one, the configured origin."""
        if self.commander is None:
            return (self.origin.lat0_deg, self.origin.lon0_deg, self.origin.alt0_m), (0.0, 0.0, 0.0)
        ned = pos_zup_to_ned(self.commander.home_zup_m)
        return self.origin.geodetic_from_ned(ned), ned

    def encode(self, name: str) -> list[bytes]:
        mav, link, c = self.link.codec.mav, self.link, self.commander
        now_us = link.now_us
        if name == "HEARTBEAT":
            msgs = [self._heartbeat()]
        elif name == "AUTOPILOT_VERSION":
            msgs = [encode_autopilot_version(mav, link.system_id, self.capabilities)]
        elif name == "SYS_STATUS":
            msgs = [self._sys_status()]
        elif name == "EXTENDED_SYS_STATE":
            msgs = [encode_extended_sys_state(mav, self._landed_state())]
        elif name == "BATTERY_STATUS":
            msgs = [encode_battery_status(mav)]
        elif name == "HOME_POSITION":
            (lat, lon, alt), ned = self.home()
            msgs = [encode_home_position(mav, lat, lon, alt, ned, now_us)]
        elif name == "NAMED_VALUE_FLOAT":
            mass = self.core.status().thrust_law.mass_est_kg
            msgs = [encode_named_value_float(mav, now_us // 1000, b"MASS_EST", mass)]
            # the mass since the last payload event and its std (fcu.core.payload_mass), kg,
            # once it has a measurement
            pm = getattr(self.core, "payload_mass", None)
            seg = pm.estimate() if pm is not None else None
            if seg is not None and math.isfinite(seg.mass_kg) and math.isfinite(seg.std_kg):
                msgs += [encode_named_value_float(mav, now_us // 1000, b"MASS_SEG", seg.mass_kg),
                         encode_named_value_float(mav, now_us // 1000, b"MASS_STD", seg.std_kg)]
        elif name == "PROTOCOL_VERSION":
            msgs = [encode_protocol_version(mav)]
        elif name == "SYSTEM_TIME":
            msgs = [encode_system_time(mav, 0, now_us // 1000)]
        elif name == "EKF_STATUS_REPORT":
            msgs = [self._ekf_status_report()]
        elif name == "MISSION_CURRENT":
            if c is None:
                return []
            msgs = [self.mission_current()]
        elif self.core.last_state is None:
            return []  # no state yet: nothing to say about attitude or position
        elif name in ("VFR_HUD", "ALTITUDE"):
            msgs = [self._vfr_hud() if name == "VFR_HUD" else self._altitude()]
        elif name == "GPS_RAW_INT" and getattr(self.core.state_source, "last_gps", None) is not None:
            src = self.core.state_source  # on a GPS: the receiver's own last fix, as PX4 reports it
            msgs = [encode_gps_raw_int(mav, src.last_gps, self.origin.home, now_us, src.last_gps_arrival_usec)]
        else:
            msgs = encode_state(mav, name, self.core.last_state, self.origin, now_us)
        return [m.pack(mav) for m in msgs]

    def mission_current(self, seq: int | None = None):
        """MISSION_CURRENT of the Commander's mission (item ``seq``, the current one if None),
        with its MISSION_STATE now."""
        c = self.commander
        runner = c.mission_runner  # last item reached, finished
        seq = c.current if seq is None else seq
        state = mission_state(runner, c.nav_state)
        if self.seq_offset:  # ArduPilot's: item 0 is home, not counted in total (MAVLink's MISSION_CURRENT)
            n = len(c.mission)
            seq = min(seq, n - 1) + self.seq_offset if n else 0
            return self.link.codec.mav.mission_current_encode(seq, n, int(state))
        return encode_mission_current(self.link.codec.mav, seq, len(c.mission), state)

    def throttle_pct(self) -> float:
        """The collective as PX4's VFR_HUD gives it: % of the motors' full thrust (of twice
        the nominal weight for ideal actuators without a limit); 0 with the motors off."""
        if self.commander is not None and not self.commander.armed:
            return 0.0
        st = self.core.status()
        v = self.core.config.vehicle
        if v.motor_thrust_max_n is not None:
            return 100.0 * sum(st.motor_thrust_n) / (4.0 * v.motor_thrust_max_n)
        return 100.0 * st.thrust_n / (2.0 * v.mass_nominal_kg * v.gravity_mps2)

    def _vfr_hud(self):
        s = self.core.last_state
        euler_ned = euler_zup_to_ned(s.euler_zup_rad)
        pos_ned = pos_zup_to_ned(s.pos_zup_m)
        return encode_vfr_hud(self.link.codec.mav, vel_zup_to_ned(s.vel_zup_mps), euler_ned[2], self.throttle_pct(),
                              self.origin.alt0_m - pos_ned[2])

    def _altitude(self):
        s = self.core.last_state
        up_m = float(s.pos_zup_m[2])
        (_, _, home_amsl), _ = self.home()
        amsl = self.origin.alt0_m + up_m
        return encode_altitude(self.link.codec.mav, self.link.now_us, amsl, up_m, amsl - home_amsl)

    def _ekf_status_report(self):
        """EKF_STATUS_REPORT from the estimator's validity (sensor mode), or a valid estimate
        (the exact state): no state yet UNINITIALIZED; attitude and height without a valid
        horizontal position CONST_POS_MODE, as EKF3 reports it; the position test ratio is
        the estimator's last fix's."""
        src = self.core.state_source
        status = src.status() if hasattr(src, "status") and callable(src.status) else None
        if status is None:
            flags = EKF_VALID_FLAGS if self.core.last_state is not None else EKF_UNINITIALIZED
            return encode_ekf_status_report(self.link.codec.mav, flags, 0.0, 0.0, 0.0)
        if not status.initialised:
            flags = EKF_UNINITIALIZED
        else:
            flags = EKF_VALID_FLAGS if status.xy_valid else EKF_ATTITUDE_ONLY
        ratio = status.test_ratio_pos if math.isfinite(status.test_ratio_pos) else 1.0
        return encode_ekf_status_report(self.link.codec.mav, flags, 0.0, min(ratio, 1.0), 0.0)

    def _heartbeat(self):
        mav, c, lost = self.link.codec.mav, self.commander, self.link.sim_lost
        if self.copter is not None:
            return self._copter_heartbeat()
        if c is None:  # flying the scenario's reference: AUTO.MISSION, armed
            custom = px4_custom_mode(MISSION)
            return encode_heartbeat(mav, custom, px4_base_mode(custom, armed=True),
                                    M.MAV_STATE_CRITICAL if lost else M.MAV_STATE_ACTIVE, self.autopilot)
        custom = px4_custom_mode(c.nav_state)  # PX4's nav_state, not the internal phase (LAND of an RTL)
        state = (M.MAV_STATE_CRITICAL if lost or c.failsafe else
                 M.MAV_STATE_ACTIVE if c.armed else M.MAV_STATE_STANDBY)
        return encode_heartbeat(mav, custom, px4_base_mode(custom, c.armed), state, self.autopilot)

    def _copter_heartbeat(self):
        """ArduCopter's heartbeat: custom_mode the Copter mode number, base_mode as
        GCS_MAVLINK_Copter::base_mode; CRITICAL on a failsafe, STANDBY landed, else ACTIVE
        (vehicle_system_status). Without a Commander (a scripted reference) AUTO, armed."""
        mav, c, lost = self.link.codec.mav, self.commander, self.link.sim_lost
        if c is None:
            mode, armed, landed = CopterMode.AUTO, True, False
        else:
            mode, armed, landed = self.copter.observe(c.nav_state, c.armed), c.armed, c.landed or not c.armed
        state = (M.MAV_STATE_CRITICAL if lost or (c is not None and c.failsafe) else
                 M.MAV_STATE_STANDBY if landed else M.MAV_STATE_ACTIVE)
        return encode_heartbeat(mav, int(mode), copter_base_mode(mode, armed), state, self.autopilot)

    def armable(self) -> bool:
        """The pre-arm check SYS_STATUS reports: the sim not lost, the vehicle has a state to
        fly on (Commander.ready_to_arm) and, disarmed, the land detector says it is on the
        ground (else arming is refused: on a GPS the first second's velocity noise can hold
        the detector off)."""
        c = self.commander
        return not self.link.sim_lost and (c is None or (c.ready_to_arm and (c.armed or c.landed)))

    def _sys_status(self):
        """The sim's sensors unhealthy while it is lost; the pre-arm check healthy once the
        vehicle has a state to fly on (Commander.ready_to_arm) and the sim is not lost. The
        geofence is present and enabled with a fence; its health bit is set unless it is
        breached, with a fence or without:
        MAVProxy's fence module starts "healthy" and says "fence breach" on the first
        SYS_STATUS whose health bit is clear, whatever the present bit (ArduPilot sets it so)."""
        present = enabled = SENSORS
        health = SIM_SENSORS
        c = self.commander
        if self.armable():
            health |= M.MAV_SYS_STATUS_PREARM_CHECK
        if c is not None and (c.cfg.fence_radius_m > 0 or c.cfg.fence_alt_m > 0):
            present |= M.MAV_SYS_STATUS_GEOFENCE
            enabled |= M.MAV_SYS_STATUS_GEOFENCE
        if c is None or c.failsafe != "geofence":
            health |= M.MAV_SYS_STATUS_GEOFENCE
        gps = getattr(self.core.state_source, "last_gps", None)
        if gps is not None:  # on a GPS: healthy while its checks pass and it speaks
            src = self.core.state_source
            fresh = self.link.now_us - src.last_gps_arrival_usec <= GPS_STALE_US
            if not (fresh and src.status_gps_ok()):
                health &= ~M.MAV_SYS_STATUS_SENSOR_GPS
        if self.link.sim_lost:
            health &= ~SIM_SENSORS
        return encode_sys_status(self.link.codec.mav, present, enabled, health, self.link.rejected_total())

    def _landed_state(self) -> int:
        c = self.commander
        if c is None:
            return M.MAV_LANDED_STATE_IN_AIR
        if c.mode == "TAKEOFF" and c.landed:
            return M.MAV_LANDED_STATE_TAKEOFF
        if c.landed or not c.armed:
            return M.MAV_LANDED_STATE_ON_GROUND
        if c.mode == "LAND":
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR


class Streams:
    """Which streams are due at a sim time; rates by SET_MESSAGE_INTERVAL, one-shots by
    REQUEST_MESSAGE (queued on the link, sent on the next poll or reply)."""

    def __init__(self, link, telemetry: Telemetry, rates_hz: dict[str, float]) -> None:
        self.link, self.telemetry = link, telemetry
        self.default_period_us = {name: round(1e6 / hz) for name, hz in rates_hz.items()}
        self.period_us = dict(self.default_period_us)
        self.next_us = {name: 0 for name in rates_hz}
        self.due_at_us = 0  # no stream is due before this (the poll runs every period)
        self.one_shots: dict[int, object] = {}  # message id -> () -> packets, for REQUEST_MESSAGE (provide)

    def provide(self, msg_id: int, encode) -> None:
        """REQUEST_MESSAGE of ``msg_id`` is answered with ``encode()`` (packed messages)."""
        self.one_shots[msg_id] = encode

    def due(self, now_us: int) -> list[bytes]:
        """Every stream whose time has come, each at most once; the next one on the grid of
        its period (not now + period: the rate does not drift with the poll times)."""
        if now_us < self.due_at_us:
            return []
        out = []
        for name, period in self.period_us.items():
            if period > 0 and now_us >= self.next_us[name]:
                self.next_us[name] = now_us - now_us % period + period
                out.extend(self.telemetry.encode(name))
        self.due_at_us = min((self.next_us[n] for n, p in self.period_us.items() if p > 0), default=1 << 62)
        return out

    def set_rate_hz(self, name: str, hz: float) -> bool:
        """A stream's rate (Hz; 0 or less: off) from now, as REQUEST_DATA_STREAM sets a
        group's; False for a message not streamed here."""
        if name not in self.period_us:
            return False
        self.period_us[name] = round(1e6 / hz) if hz > 0 else 0
        self.next_us[name] = self.link.now_us
        self.due_at_us = 0
        return True

    def restart(self, now_us: int) -> None:
        """Sim time went back to ``now_us``: every stream is due from there."""
        for name in self.next_us:
            self.next_us[name] = now_us
        self.due_at_us = 0

    def handle_cmd_set_message_interval(self, cmd) -> int:
        """param1 message id, param2 interval (us): -1 off, 0 the default, 1 ms..60 s.
        HEARTBEAT's is refused (FAILED, as PX4's mavlink_receiver): ground stations find a
        vehicle by its heartbeat, so no peer may slow or stop it for every other one."""
        msg_id, interval_us = cmd.params[0], cmd.params[1]
        if not (math.isfinite(msg_id) and math.isfinite(interval_us)):
            return M.MAV_RESULT_DENIED
        if int(msg_id) == M.MAVLINK_MSG_ID_HEARTBEAT:
            return M.MAV_RESULT_FAILED
        name = STREAM_IDS.get(int(msg_id))
        if name is None or name not in self.period_us:
            return M.MAV_RESULT_UNSUPPORTED
        if interval_us == -1:
            self.period_us[name] = 0
        elif interval_us == 0:
            self.period_us[name] = self.default_period_us[name]
        elif 1000 <= interval_us <= 60e6:
            self.period_us[name] = int(interval_us)
        else:
            return M.MAV_RESULT_DENIED
        self.next_us[name] = self.link.now_us
        self.due_at_us = 0  # due() looks at every stream again
        return M.MAV_RESULT_ACCEPTED

    def handle_cmd_request_message(self, cmd) -> int:
        if not math.isfinite(cmd.params[0]):
            return M.MAV_RESULT_DENIED
        provider = self.one_shots.get(int(cmd.params[0]))
        if provider is not None:
            self.link.send_later(provider())
            return M.MAV_RESULT_ACCEPTED
        name = STREAM_IDS.get(int(cmd.params[0]))
        if name in ARDUPILOT_RATES_HZ and name not in self.period_us:
            name = None  # ArduPilot's messages, in its dialect only
        if name is None or (name in VEHICLE_RATES_HZ and self.telemetry.commander is None):
            return M.MAV_RESULT_UNSUPPORTED  # no such message here (MISSION_CURRENT without a vehicle)
        msgs = self.telemetry.encode(name)
        if not msgs:
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        self.link.send_later(msgs)
        return M.MAV_RESULT_ACCEPTED

    def handle_cmd_request_autopilot_capabilities(self, cmd) -> int:
        self.link.send_later(self.telemetry.encode("AUTOPILOT_VERSION"))
        return M.MAV_RESULT_ACCEPTED

    def handle_cmd_request_protocol_version(self, cmd) -> int:
        """MAV_CMD_REQUEST_PROTOCOL_VERSION (older QGC, before REQUEST_MESSAGE): ACCEPTED and
        PROTOCOL_VERSION, so the ground station stays on MAVLink 2."""
        self.link.send_later(self.telemetry.encode("PROTOCOL_VERSION"))
        return M.MAV_RESULT_ACCEPTED

    def handle_cmd_get_home_position(self, cmd) -> int:
        """MAV_CMD_GET_HOME_POSITION (deprecated for REQUEST_MESSAGE, still sent by older
        ground stations; PX4 answers it): HOME_POSITION."""
        self.link.send_later(self.telemetry.encode("HOME_POSITION"))
        return M.MAV_RESULT_ACCEPTED
