"""The command protocol (DESIGN 5): COMMAND_LONG and COMMAND_INT, every one acknowledged.

``CommandProtocol`` turns both messages into one ``Command`` and dispatches it to the first
registered object with a ``handle_cmd_<mav_cmd_lower>(cmd) -> MAV_RESULT``; it sends the
COMMAND_ACK. A repeat (COMMAND_LONG with confirmation > 0 within 2 s, the same COMMAND_INT
within 0.5 s) is acknowledged again from the cache, not executed twice. ``VehicleCommands``
holds the Commander's commands (arming, modes, takeoff, land, RTL, reposition, mission,
gripper, system identification).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from contract.codec import mavlink
from contract.frames import euler_ned_to_zup
from fcu.vehicle.modes import PX4_CUSTOM_MAIN_MODE_AUTO, Mode, mode_from_px4
from fcu.vehicle.results import Result
from fcu.vehicle.sysid import axes_from_bits

M = mavlink
RESULT = {Result.ACCEPTED: M.MAV_RESULT_ACCEPTED, Result.DENIED: M.MAV_RESULT_DENIED,
          Result.TEMPORARILY_REJECTED: M.MAV_RESULT_TEMPORARILY_REJECTED, Result.FAILED: M.MAV_RESULT_FAILED}
ACK_CACHE_MAX = 256
# COMPONENT_ARM_DISARM param2 that forces arming or disarming past the checks (MAVLink
# common.xml, MAV_CMD_COMPONENT_ARM_DISARM; PX4's commander tests for it, ArduPilot for 2989)
ARM_FORCE_MAGIC = 21196
REPEAT_LONG_US = 2_000_000
REPEAT_INT_US = 500_000


def mav_result(result: Result | str) -> int:
    """MAV_RESULT of a Commander result (a Result, or its name: "ACCEPTED", ...)."""
    return RESULT[Result(result)]


@dataclass(frozen=True, slots=True)
class Command:
    """One command as the handlers see it.

    command : MAV_CMD
    params : param1..param7; for COMMAND_INT, params[4:6] are x, y as sent (degE7 for a
        global frame) and params[6] is z
    frame : MAV_FRAME of a COMMAND_INT; None for a COMMAND_LONG (whose frame is implied)
    source : (sysid, compid) of the sender
    """

    command: int
    params: tuple[float, ...]
    frame: int | None
    source: tuple[int, int]


def _name(command: int) -> str:
    entry = M.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else str(command)


class CommandProtocol:
    """COMMAND_LONG / COMMAND_INT -> ``handle_cmd_<name>`` -> COMMAND_ACK."""

    def __init__(self, link) -> None:
        self.link = link
        self.handlers: list = []  # objects with handle_cmd_* methods, searched in order
        self._acks: dict[tuple, tuple[int, int]] = {}  # command key -> (result, time_us)

    def register(self, obj) -> None:
        self.handlers.append(obj)

    def handler(self, command: int):
        name = _name(command).lower()
        if not name.startswith("mav_cmd_"):
            return None
        attr = f"handle_cmd_{name.removeprefix('mav_cmd_')}"
        return next((getattr(h, attr) for h in self.handlers if hasattr(h, attr)), None)

    def handle_command_long(self, msg, addr) -> list[bytes]:
        # a retransmission carries confirmation > 0 (MAVLink command protocol)
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return self._command(msg, params, None, retransmission=msg.confirmation > 0)

    def handle_command_int(self, msg, addr) -> list[bytes]:
        # COMMAND_INT has no confirmation field: the same command again within 0.5 s is a repeat
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        return self._command(msg, params, msg.frame, retransmission=None)

    def _command(self, msg, params: tuple, frame: int | None, retransmission: bool | None) -> list[bytes]:
        link = self.link
        if not link.for_us(msg):
            return []
        link.stats.commands += 1
        now_us = link.now_us
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        key = (*src, msg.command, frame, tuple(p if math.isfinite(p) else repr(p) for p in params))
        cached = self._acks.get(key)
        window_us = REPEAT_LONG_US if retransmission else REPEAT_INT_US
        repeat = cached is not None and now_us - cached[1] < window_us and retransmission is not False
        if repeat:
            link.stats.repeats += 1  # a retransmission: acknowledged again, not executed twice
            result = cached[0]
        else:
            handler = self.handler(msg.command)
            result = handler(Command(msg.command, params, frame, src)) if handler else M.MAV_RESULT_UNSUPPORTED
            self._acks[key] = (result, now_us)
            if len(self._acks) > ACK_CACHE_MAX:  # a flood of distinct commands: keep the newest half
                recent = {k: v for k, v in self._acks.items() if now_us - v[1] < REPEAT_LONG_US}
                self._acks = dict(sorted(recent.items(), key=lambda kv: kv[1][1])[-ACK_CACHE_MAX // 2:])
        entry = M.enums["MAV_RESULT"].get(result)
        link.log(f"fcu: command {_name(msg.command)}({', '.join(f'{v:g}' for v in params)}) from "
                 f"{src[0]}/{src[1]}: {entry.name if entry else result}{' (repeat)' if repeat else ''}")
        mav = link.codec.mav
        return [mav.command_ack_encode(msg.command, result, 0, 0, *src).pack(mav)]


def _lround(x: float) -> int | None:
    """C's lroundf: the nearest integer, halves away from zero; None for NaN or inf."""
    if not math.isfinite(x):
        return None
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def yaw_zup(yaw_ned_rad: float) -> float:
    return euler_ned_to_zup((0.0, 0.0, yaw_ned_rad))[2]


class VehicleCommands:
    """The Commander's commands. ``frames`` converts global positions (mission.GlobalFrames)."""

    def __init__(self, commander, frames, autopilot: int = M.MAV_AUTOPILOT_PX4) -> None:
        self.commander, self.frames, self.autopilot = commander, frames, autopilot

    def handle_cmd_component_arm_disarm(self, cmd) -> int:
        """param1 rounded to 1 arms, to 0 disarms; anything else (NaN, inf, 2, -1) is
        refused as PX4's commander refuses it (UNSUPPORTED, "Unsupported ARM_DISARM param").
        param2 ARM_FORCE_MAGIC forces."""
        p = cmd.params
        action = _lround(p[0])
        if action not in (0, 1):
            self.commander.text(f"Unsupported ARM_DISARM param: {p[0]:.3f}")
            return M.MAV_RESULT_UNSUPPORTED
        force = _lround(p[1]) == ARM_FORCE_MAGIC
        return mav_result(self.commander.arm(action == 1, force=force))

    def handle_cmd_nav_takeoff(self, cmd) -> int:
        """param7 the altitude: in a COMMAND_INT its frame's; in a COMMAND_LONG the dialect
        the heartbeat announces: PX4's AMSL (raised to MIS_TAKEOFF_ALT above home if lower,
        with PX4's "Using minimum takeoff altitude"), else above home (ArduPilot's, and
        MAVSDK's with a generic autopilot). NaN: MIS_TAKEOFF_ALT."""
        c, z = self.commander, cmd.params[6]
        if not math.isfinite(z):
            return mav_result(c.takeoff(None))
        relative = self.frames.relative(cmd.frame) if cmd.frame is not None else self.autopilot != M.MAV_AUTOPILOT_PX4
        if relative is None:
            return M.MAV_RESULT_DENIED  # a local or unknown frame
        if relative:
            return mav_result(c.takeoff(z))
        alt = z - self.frames.home_amsl_m()
        if alt < c.cfg.takeoff_alt_m:
            c.text(f"Using minimum takeoff altitude: {c.cfg.takeoff_alt_m:.2f} m")
            alt = c.cfg.takeoff_alt_m
        return mav_result(c.takeoff(alt))

    def handle_cmd_nav_land(self, cmd) -> int:
        return mav_result(self.commander.land())

    def handle_cmd_nav_return_to_launch(self, cmd) -> int:
        return mav_result(self.commander.rtl())

    def handle_cmd_mission_start(self, cmd) -> int:
        p0 = cmd.params[0]
        return mav_result(self.commander.start_mission(int(p0) if math.isfinite(p0) and p0 > 0 else None))

    def handle_cmd_do_set_mission_current(self, cmd) -> int:
        if not math.isfinite(cmd.params[0]):
            return M.MAV_RESULT_DENIED
        return M.MAV_RESULT_ACCEPTED if self.commander.set_current(int(cmd.params[0])) else M.MAV_RESULT_DENIED

    def handle_cmd_do_gripper(self, cmd) -> int:
        action = cmd.params[1]
        if not math.isfinite(action) or action not in (0.0, 1.0):
            return M.MAV_RESULT_DENIED
        return mav_result(self.commander.set_gripper(grab=action == 1.0))

    def handle_cmd_do_change_speed(self, cmd) -> int:
        """MAV_CMD_DO_CHANGE_SPEED by its definition (param1 speed type, param2 m/s, -1 no
        change, -2 default): the Commander's overrides, MPC_XY_CRUISE stays the live default."""
        p = cmd.params
        kind = int(p[0]) if math.isfinite(p[0]) else 1
        return mav_result(self.commander.change_speed(kind, p[1]))

    def handle_cmd_do_reposition(self, cmd) -> int:
        """param5/6 lat/lon (degrees; degE7 in a COMMAND_INT), param7 altitude in the
        command's frame: AMSL for a COMMAND_LONG and MAV_FRAME_GLOBAL(_INT), above home for
        MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT); NaN keeps the current altitude."""
        c, p = self.commander, cmd.params
        if not (math.isfinite(p[4]) and math.isfinite(p[5])):
            return M.MAV_RESULT_DENIED
        if cmd.frame is None:
            lat, lon = p[4], p[5]
            if abs(lat) > 90 or abs(lon) > 180:  # degE7 in a COMMAND_LONG: tolerated as before
                lat, lon = lat * 1e-7, lon * 1e-7
            relative = False
        else:
            relative = self.frames.relative(cmd.frame)
            if relative is None:
                return M.MAV_RESULT_DENIED  # a local or unknown frame
            lat, lon = p[4] * 1e-7, p[5] * 1e-7
        if math.isfinite(p[6]):
            target = self.frames.local_from_geodetic(lat, lon, p[6], relative)
        else:
            cur = c.state.pos_zup_m if c.state is not None else c.home_zup_m
            target = self.frames.local_from_geodetic(lat, lon, cur[2] - c.home_zup_m[2], True)
        speed = p[0] if math.isfinite(p[0]) and p[0] > 0 else None
        yaw = yaw_zup(math.radians(p[3])) if math.isfinite(p[3]) else None
        return mav_result(c.goto(target, yaw, speed))

    def handle_cmd_do_set_mode(self, cmd) -> int:
        """param1 base_mode, param2/3 PX4's custom main/sub mode (fcu.vehicle.modes): every
        mode request goes through ``Commander.select_mode``."""
        p = cmd.params
        mode = mode_from_request(*(int(v) if math.isfinite(v) else -1 for v in p[:3]))
        if mode is None:
            return M.MAV_RESULT_UNSUPPORTED
        return mav_result(self.commander.select_mode(mode))

    def handle_cmd_do_autotune_enable(self, cmd) -> int:
        """System identification (ArduPilot's SYSTEMID as a command; PX4's autotune command
        is the standard one that excites the airframe to identify it): param1 1 starts a sweep
        shaped by the QS_SID_* parameters, on each axis of the MAV_AUTOTUNE_AXIS bitmask in
        param2 in turn (roll 1, pitch 2, yaw 4; 0: QS_SID_AXIS), 0 stops it. Accepted armed and
        in the air only (DENIED and a STATUSTEXT otherwise)."""
        enable, bits = cmd.params[0], cmd.params[1]
        if enable == 0.0:
            return mav_result(self.commander.stop_sysid())
        if enable != 1.0 or not math.isfinite(bits) or bits != int(bits):
            return M.MAV_RESULT_DENIED
        try:
            axes = axes_from_bits(int(bits))
        except ValueError:
            return M.MAV_RESULT_DENIED
        return mav_result(self.commander.start_sysid(axes))

    def handle_cmd_do_land_start(self, cmd) -> int:
        """Continue the mission from its DO_LAND_START item; without one, land here."""
        return mav_result(self.commander.land_start())


def mode_from_request(base_mode: int, main: int, sub: int) -> Mode | None:
    """The mode a DO_SET_MODE / SET_MODE asks for. With MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    PX4's (main, sub); without, base_mode alone as PX4's commander reads it: AUTO -> MISSION,
    MANUAL_INPUT with GUIDED -> POSCTL, with STABILIZE -> STABILIZED, else MANUAL. None: unknown."""
    if base_mode < 0:
        return None
    if base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        if main == PX4_CUSTOM_MAIN_MODE_AUTO and sub <= 0:
            return Mode.MISSION  # AUTO without a sub mode, as PX4's commander
        return mode_from_px4(main, max(sub, 0))
    if base_mode & M.MAV_MODE_FLAG_AUTO_ENABLED:
        return Mode.MISSION
    if base_mode & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
        if base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED:
            return Mode.POSCTL
        return Mode.STABILIZED if base_mode & M.MAV_MODE_FLAG_STABILIZE_ENABLED else Mode.MANUAL
    return None

