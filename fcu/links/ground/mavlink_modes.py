"""Mode changes by the SET_MODE message and stick input by MANUAL_CONTROL (DESIGN 5).

SET_MODE (deprecated, still sent by older tools) is answered as PX4's mavlink_receiver does:
it becomes a MAV_CMD_DO_SET_MODE (base_mode, custom main, custom sub) and the result goes
back as a COMMAND_ACK for MAV_CMD_DO_SET_MODE. MANUAL_CONTROL (x, y, r -1000..1000, z
0..1000 with 500 centred, as QGroundControl's virtual joystick and MAVSDK's manual_control
send it to PX4) goes to the Commander, which flies it in POSCTL and ALTCTL.
"""

from __future__ import annotations

from contract.codec import mavlink
from fcu.links.ground.commands import mav_result, mode_from_request
from fcu.vehicle.manual import Sticks
from fcu.vehicle.modes import px4_main_sub

M = mavlink


def set_mode_reply(link, msg, result: int, what: str, ack_command: int) -> list[bytes]:
    """A SET_MODE's answer in either dialect: the log line (``what``: the mode it named, or
    "") and the COMMAND_ACK for ``ack_command`` (PX4: DO_SET_MODE; ArduPilot: SET_MODE's id)."""
    src = (msg.get_srcSystem(), msg.get_srcComponent())
    entry = M.enums["MAV_RESULT"].get(result)
    link.log(f"fcu: SET_MODE(base {msg.base_mode}, custom {msg.custom_mode}) from {src[0]}/{src[1]}: "
             f"{what}{entry.name if entry else result}")
    mav = link.codec.mav
    return [mav.command_ack_encode(ack_command, result, 0, 0, *src).pack(mav)]


class ModeProtocol:
    def __init__(self, link, commander) -> None:
        self.link, self.commander = link, commander

    def handle_set_mode(self, msg, addr) -> list[bytes]:
        link = self.link
        if msg.target_system not in (0, link.system_id):
            link.stats.rejected += 1
            return []
        main, sub = px4_main_sub(msg.custom_mode)
        mode = mode_from_request(msg.base_mode, main, sub)
        result = (M.MAV_RESULT_UNSUPPORTED if mode is None
                  else mav_result(self.commander.select_mode(mode)))
        return set_mode_reply(link, msg, result, f"{mode or 'unknown'} ", M.MAV_CMD_DO_SET_MODE)

    def handle_manual_control(self, msg, addr) -> list[bytes]:
        link = self.link
        if msg.target not in (0, link.system_id):
            link.stats.rejected += 1
            return []
        sticks = Sticks.from_mavlink(msg.x, msg.y, msg.z, msg.r)
        self.commander.manual_control(sticks, (msg.get_srcSystem(), msg.get_srcComponent()), link.wall_s)
        return []
