"""ArduCopter's dialect on the ground link (DESIGN 7b, ``--autopilot ardupilot``), sans I/O.

The same vehicle, spoken to as ArduCopter is: the mode table is ``apm_modes``; this module
holds what ArduPilot's GCS_MAVLink does differently from PX4's mavlink module, as two
protocol objects the link registers after the PX4 ones (a later ``handle_<msg>`` and an
earlier ``handle_cmd_<cmd>`` win):

- ``CopterCommands``: MAV_CMD_DO_SET_MODE (param1 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2
  the Copter mode number: GCS_MAVLINK::_set_mode_common), NAV_TAKEOFF (param7 above home,
  armed on the ground in GUIDED: Mode::do_user_takeoff), NAV_LAND / NAV_RETURN_TO_LAUNCH /
  NAV_LOITER_UNLIM as mode changes, MISSION_START (armed: AUTO), DO_SET_MISSION_CURRENT in
  ArduPilot's numbering (item 0 is home), arming only in a mode that allows it; a refusal is
  MAV_RESULT_FAILED, as ArduPilot answers.
- ``CopterMessages``: SET_MODE (acknowledged as ArduPilot does, COMMAND_ACK command 11),
  SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT flown in GUIDED only
  (ArduCopter's GCS_Mavlink.cpp), REQUEST_DATA_STREAM by ArduPilot's stream groups.

Bad input (an unknown mode, NaN, a frame or mask not flown) is answered with FAILED or a
STATUSTEXT and a log line; nothing raises.
"""

from __future__ import annotations

import math

from contract.codec import mavlink
from contract.frames import euler_zup_to_ned, heading_frame_to_ned, pos_ned_to_zup, vel_ned_to_zup
from fcu.links.ground.apm_modes import (
    ARMABLE,
    FLOWN,
    REFUSED,
    USER_TAKEOFF,
    CopterMode,
    CopterModes,
    copter_mode,
)
from fcu.links.ground.commands import yaw_zup
from fcu.links.ground.mavlink_modes import set_mode_reply
from fcu.vehicle.mode_offboard import REPLAN_M
from fcu.vehicle.results import Result

M = mavlink
C = CopterMode
_POS, _VEL, _ACC = 0b111, 0b111 << 3, 0b111 << 6
_YAW, _YAW_RATE = 1 << 10, 1 << 11
SEQ_HOME = 1  # ArduPilot's mission item 0 is home (AP_Mission: AP_MISSION_FIRST_REAL_COMMAND 1)

# ArduPilot's stream groups (ArduCopter/GCS_Mavlink.cpp STREAM_*_msgs), with the messages of
# each this vehicle sends; REQUEST_DATA_STREAM sets every message of a group to its rate
STREAM_GROUPS: dict[int, tuple[str, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (),  # RAW_IMU, SCALED_PRESSURE...: no raw sensors here
    M.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "MISSION_CURRENT", "GPS_RAW_INT"),
    M.MAV_DATA_STREAM_RC_CHANNELS: (),  # SERVO_OUTPUT_RAW, RC_CHANNELS: no radio here
    M.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    M.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    M.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    M.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "BATTERY_STATUS", "EKF_STATUS_REPORT"),
}
MAX_STREAM_HZ = 50.0
# Copter's capabilities (GCS_MAVLINK_Copter::capabilities) that this vehicle has: not
# MISSION_FLOAT, SET_ATTITUDE_TARGET, FLIGHT_TERMINATION, COMPASS_CALIBRATION, TERRAIN; FTP
# read-only (the component metadata and @PARAM/param.pck, fcu.links.ground.ftp)
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_FTP)
_LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                 M.MAV_FRAME_BODY_OFFSET_NED)
# global frames of SET_POSITION_TARGET_GLOBAL_INT -> altitude above home (True) or AMSL;
# terrain-relative is above home: the ground is flat at home's height here
_GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL: False, M.MAV_FRAME_GLOBAL_INT: False,
                  M.MAV_FRAME_GLOBAL_RELATIVE_ALT: True, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: True,
                  M.MAV_FRAME_GLOBAL_TERRAIN_ALT: True, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: True}


def _int(x: float) -> int | None:
    return int(x) if math.isfinite(x) else None


class CopterCommands:
    """The commands ArduCopter answers differently; ``fallback`` is the PX4-dialect
    VehicleCommands for the parts that are the same (arming itself, DO_REPOSITION)."""

    def __init__(self, link, commander, frames, modes: CopterModes, fallback) -> None:
        self.link, self.commander, self.frames, self.modes, self.fallback = link, commander, frames, modes, fallback

    def _failed(self, text: str) -> int:
        self.link.statustext(M.MAV_SEVERITY_WARNING, text)
        return M.MAV_RESULT_FAILED

    def set_mode(self, number: int | None) -> int:
        """Copter::set_mode for a custom_mode number: the same mode again is accepted at once;
        an unknown number ("No such mode") or a mode not flown here is FAILED with a text;
        otherwise the vehicle's answer (FAILED when it refuses, with its reason)."""
        c = self.commander
        mode = copter_mode(number) if number is not None else None
        if mode is None:
            return self._failed(f"No such mode {number if number is not None else 'NaN'}")
        if mode in REFUSED:
            return self._failed(REFUSED[mode])
        if self.modes.is_current(mode, c.nav_state):
            return M.MAV_RESULT_ACCEPTED
        if c.select_mode(FLOWN[mode]) != Result.ACCEPTED:
            return self._failed(f"Flight mode change failed: {mode.name}")
        self.modes.selected(mode)
        return M.MAV_RESULT_ACCEPTED

    def handle_cmd_do_set_mode(self, cmd) -> int:
        """param1 base_mode with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 the Copter mode
        (pymavlink's set_mode_apm, MAVProxy's ``mode``); without the flag UNSUPPORTED, as
        ArduPilot (there is no mapping from MAVLink's base modes to its modes)."""
        base = _int(cmd.params[0])
        if base is None or not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return M.MAV_RESULT_UNSUPPORTED
        return self.set_mode(_int(cmd.params[1]))

    def handle_cmd_component_arm_disarm(self, cmd) -> int:
        """Arming only in a mode that allows it (AP_Arming_Copter: "Mode not armable");
        then the vehicle's checks. A refusal is FAILED, as ArduPilot answers."""
        arm = _int(cmd.params[0]) == 1
        if arm and not self.commander.armed and self.modes.reported not in ARMABLE:
            return self._failed(f"Arm: Mode not armable ({self.modes.reported.name})")
        result = self.fallback.handle_cmd_component_arm_disarm(cmd)
        return M.MAV_RESULT_FAILED if result not in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_UNSUPPORTED) else result

    def handle_cmd_nav_takeoff(self, cmd) -> int:
        """param7 the altitude above home (ArduPilot's, also in a COMMAND_LONG; a COMMAND_INT
        in MAV_FRAME_GLOBAL(_INT) is AMSL). As Mode::do_user_takeoff: armed, on the ground,
        in GUIDED, and above where it is; FAILED otherwise, with a text saying why."""
        c, z = self.commander, cmd.params[6]
        if not c.armed:
            return self._failed("Takeoff refused: not armed")
        if self.modes.reported not in USER_TAKEOFF:
            return self._failed(f"Takeoff refused: in {self.modes.reported.name} (take off in GUIDED)")
        if not c.landed:
            return self._failed("Takeoff refused: already flying")
        if not math.isfinite(z):
            return self._failed("Takeoff refused: altitude not finite")
        relative = True if cmd.frame is None else self.frames.relative(cmd.frame)
        if relative is None:
            return self._failed("Takeoff refused: not a global frame")
        alt_m = z if relative else z - self.frames.home_amsl_m()
        here_m = (c.state.pos_zup_m[2] if c.state is not None else c.home_zup_m[2]) - c.home_zup_m[2]
        if alt_m <= here_m:
            return self._failed(f"Takeoff refused: {alt_m:g} m is not above the vehicle")
        return M.MAV_RESULT_ACCEPTED if c.takeoff(alt_m) == Result.ACCEPTED else M.MAV_RESULT_FAILED

    def handle_cmd_nav_land(self, cmd) -> int:
        return self.set_mode(C.LAND)

    def handle_cmd_nav_return_to_launch(self, cmd) -> int:
        return self.set_mode(C.RTL)

    def handle_cmd_nav_loiter_unlim(self, cmd) -> int:
        return self.set_mode(C.LOITER)

    def handle_cmd_mission_start(self, cmd) -> int:
        """Armed: AUTO, the mission started or resumed (ArduCopter ignores the item range)."""
        if not self.commander.armed:
            return self._failed("Mission start refused: not armed")
        return self.set_mode(C.AUTO)

    def handle_cmd_do_set_mission_current(self, cmd) -> int:
        """param1 the item in ArduPilot's numbering (1 the first after home)."""
        seq = _int(cmd.params[0])
        if seq is None or seq < SEQ_HOME or not self.commander.set_current(seq - SEQ_HOME):
            return self._failed(f"no mission item {cmd.params[0]:g}")
        return M.MAV_RESULT_ACCEPTED

    def handle_cmd_do_reposition(self, cmd) -> int:
        """ArduCopter flies a reposition in GUIDED: outside it only with
        MAV_DO_REPOSITION_FLAGS_CHANGE_MODE in param2 (DENIED otherwise)."""
        flags = _int(cmd.params[1]) or 0
        if self.modes.reported != C.GUIDED and not flags & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
            return M.MAV_RESULT_DENIED
        result = self.fallback.handle_cmd_do_reposition(cmd)
        if result == M.MAV_RESULT_ACCEPTED:
            self.modes.selected(C.GUIDED)
        return result


class CopterMessages:
    """SET_MODE, GUIDED's position targets and REQUEST_DATA_STREAM, as ArduCopter takes them."""

    def __init__(self, link, commander, frames, modes: CopterModes, commands: CopterCommands) -> None:
        self.link, self.commander, self.frames, self.modes, self.commands = link, commander, frames, modes, commands
        self._told: str | None = None  # the last refusal told (a stream of one refusal is told once)

    def _refuse(self, why: str) -> list[bytes]:
        link = self.link
        link.stats.rejected += 1
        if why != self._told:
            self._told = why
            link.statustext(M.MAV_SEVERITY_WARNING, f"guided: {why}")
        return []

    # -- SET_MODE ----------------------------------------------------------------------------
    def handle_set_mode(self, msg, addr) -> list[bytes]:
        """GCS_MAVLINK::handle_set_mode: the custom mode with the custom-mode flag, answered
        by a COMMAND_ACK whose command is SET_MODE's message id (11), as ArduPilot sends it."""
        link = self.link
        if msg.target_system not in (0, link.system_id):
            link.stats.rejected += 1
            return []
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result = self.commands.set_mode(msg.custom_mode)
        else:
            result = M.MAV_RESULT_UNSUPPORTED
        return set_mode_reply(link, msg, result, "", M.MAVLINK_MSG_ID_SET_MODE)

    # -- GUIDED's targets --------------------------------------------------------------------
    def _mask(self, mask: int) -> tuple[bool, bool, bool] | str:
        """(use position, use velocity, use yaw) of a POSITION_TARGET_TYPEMASK, or why not."""
        use_pos, use_vel = not mask & _POS, not mask & _VEL
        if mask & _ACC != _ACC:
            return "acceleration targets are not flown"
        if not (use_pos or use_vel):
            return "neither a position nor a velocity"
        return use_pos, use_vel, not mask & _YAW

    def _fly(self, kind: str, target, yaw: float | None) -> list[bytes]:
        """A position target: a goto (the vehicle's reposition, once per new target: a stream
        of the same one is the leg being flown); a velocity target: OFFBOARD's velocity
        follower, still GUIDED. On the ground neither flies (ArduCopter: take off first)."""
        c, link = self.commander, self.link
        if not c.armed or c.landed:
            return self._refuse("target ignored on the ground: take off first (MAV_CMD_NAV_TAKEOFF)")
        if kind == "vel":
            c.offboard_velocity(target, yaw, link.wall_s)
            if c.mode != "OFFBOARD" and c.start_offboard() != Result.ACCEPTED:
                return self._refuse("velocity target refused")
            self._told = None
            return []
        nav = c.navigator
        goal = nav.pending[0] if nav.pending is not None else nav.segment.p1 if nav.segment is not None else None
        if c.mode == "HOLD" and goal is not None and math.dist(goal, target) <= REPLAN_M:
            return []
        if c.goto(tuple(target), yaw) != Result.ACCEPTED:
            return self._refuse("target refused")
        self._told = None
        link.log(f"fcu: guided target zup ({', '.join(f'{v:.2f}' for v in target)}) m")
        return []

    def _guided(self, msg) -> str | None:
        if not self.link.for_us(msg):
            return "not for us"
        if self.modes.reported != C.GUIDED:
            return f"target ignored: in {self.modes.reported.name}, not GUIDED"
        if msg.type_mask & _YAW_RATE == 0 and msg.yaw_rate != 0.0:
            return "yaw-rate targets are not flown (give a yaw)"
        return None

    def _target_gate(self, msg):
        """What a position target must pass first (for us, in GUIDED, a type_mask flown here):
        (the reply that ends it, None), or (None, the mask's (use_pos, use_vel, use_yaw))."""
        why = self._guided(msg)
        if why is not None:
            return ([] if why == "not for us" else self._refuse(why)), None
        mask = self._mask(msg.type_mask)
        if isinstance(mask, str):
            return self._refuse(mask), None
        return None, mask

    def handle_set_position_target_local_ned(self, msg, addr) -> list[bytes]:
        """As ArduCopter: in GUIDED only; MAV_FRAME_LOCAL_NED is north/east of the local
        origin and down from home (ArduCopter adds home's altitude), the OFFSET and BODY frames
        are from where the vehicle is (BODY ones turned by its heading)."""
        done, mask = self._target_gate(msg)
        if done is not None:
            return done
        use_pos, _, use_yaw = mask
        frame = msg.coordinate_frame
        if frame not in _LOCAL_FRAMES:
            return self._refuse(f"frame {frame} is not a local frame")
        vals = ((msg.x, msg.y, msg.z) if use_pos else (msg.vx, msg.vy, msg.vz)) + ((msg.yaw,) if use_yaw else ())
        if not all(math.isfinite(v) for v in vals):
            return self._refuse("non-finite target refused")
        c = self.commander
        state = c.state
        body = frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
        heading = euler_zup_to_ned(state.euler_zup_rad)[2] if state is not None else 0.0  # yaw NED (rad)
        yaw = None
        if use_yaw:
            yaw = yaw_zup(msg.yaw + (heading if body else 0.0))
        x, y, z = (msg.x, msg.y, msg.z) if use_pos else (msg.vx, msg.vy, msg.vz)
        if body:
            x, y, z = heading_frame_to_ned((x, y, z), heading)
        if not use_pos:
            return self._fly("vel", vel_ned_to_zup((x, y, z)), yaw)
        if frame == M.MAV_FRAME_LOCAL_NED:
            target = pos_ned_to_zup((x, y, z))
            target = (target[0], target[1], target[2] + c.home_zup_m[2])
        else:
            here = state.pos_zup_m if state is not None else c.home_zup_m
            d = pos_ned_to_zup((x, y, z))
            target = (here[0] + d[0], here[1] + d[1], here[2] + d[2])
        return self._fly("pos", target, yaw)

    def handle_set_position_target_global_int(self, msg, addr) -> list[bytes]:
        """As ArduCopter: in GUIDED only; lat/lon degE7, alt in the frame's reference (AMSL,
        above home, or above terrain: the ground here is flat at home)."""
        done, mask = self._target_gate(msg)
        if done is not None:
            return done
        use_pos, _, use_yaw = mask
        relative = _GLOBAL_FRAMES.get(msg.coordinate_frame)
        if relative is None:
            return self._refuse(f"frame {msg.coordinate_frame} is not a global frame")
        if use_yaw and not math.isfinite(msg.yaw):
            return self._refuse("non-finite target refused")
        yaw = yaw_zup(msg.yaw) if use_yaw else None
        if not use_pos:
            vel = (msg.vx, msg.vy, msg.vz)
            if not all(math.isfinite(v) for v in vel):
                return self._refuse("non-finite target refused")
            return self._fly("vel", vel_ned_to_zup(vel), yaw)
        if not (math.isfinite(msg.alt) and abs(msg.lat_int) <= 90e7 and abs(msg.lon_int) <= 180e7):
            return self._refuse("target position out of range or not finite")
        target = self.frames.local_from_geodetic(msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt, relative)
        return self._fly("pos", target, yaw)

    def handle_mission_item_int(self, msg, addr) -> list[bytes]:
        """``current`` 2 is ArduPilot's guided waypoint, not a mission item (GCS_MAVLINK::
        handle_mission_item: Mission Planner's "fly to here"): flown in GUIDED only,
        answered by MISSION_ACK (ACCEPTED or ERROR); anything else is the mission protocol's."""
        if msg.current != 2:
            return self.link.mission.handle_mission_item_int(msg, addr)
        link = self.link
        if not link.for_us(msg):
            return []
        relative = _GLOBAL_FRAMES.get(msg.frame)
        ok = (self.modes.reported == C.GUIDED and msg.command == M.MAV_CMD_NAV_WAYPOINT and relative is not None
              and math.isfinite(msg.z) and abs(msg.x) <= 90e7 and abs(msg.y) <= 180e7)
        if ok:
            target = self.frames.local_from_geodetic(msg.x * 1e-7, msg.y * 1e-7, msg.z, relative)
            ok = self.commander.goto(target) == Result.ACCEPTED
        if not ok:
            self._refuse("guided waypoint refused (GUIDED, NAV_WAYPOINT, a global frame, in the air)")
        mav = link.codec.mav
        result = M.MAV_MISSION_ACCEPTED if ok else M.MAV_MISSION_ERROR
        return [mav.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(), result, 0).pack(mav)]

    # -- streams -----------------------------------------------------------------------------
    def handle_request_data_stream(self, msg, addr) -> list[bytes]:
        """GCS_MAVLINK::handle_request_data_stream: start_stop 1 sets every message of the
        group (MAV_DATA_STREAM_ALL: all of them) to req_message_rate Hz, 0 (or a rate of 0)
        stops them, anything else is ignored. No answer, as ArduPilot."""
        link = self.link
        if not link.for_us(msg):
            return []
        if msg.start_stop not in (0, 1):
            return []
        hz = min(float(msg.req_message_rate), MAX_STREAM_HZ) if msg.start_stop == 1 else 0.0
        if msg.req_stream_id == M.MAV_DATA_STREAM_ALL:
            names = [n for group in STREAM_GROUPS.values() for n in group]
        elif msg.req_stream_id in STREAM_GROUPS:
            names = list(STREAM_GROUPS[msg.req_stream_id])
        else:
            link.log(f"fcu: REQUEST_DATA_STREAM: no stream {msg.req_stream_id}")
            return []
        for name in names:
            link.streams.set_rate_hz(name, hz)
        return []
