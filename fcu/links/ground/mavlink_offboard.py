"""Offboard setpoints (DESIGN 5): SET_POSITION_TARGET_LOCAL_NED to the Commander.

A position (velocity, if given, is not used as a feed-forward), or a velocity alone; yaw if
not ignored. Acceleration, force and yaw-rate setpoints are refused with a STATUSTEXT, as
are other frames and NaN. The setpoint-loss timeout is the Commander's (COM_OF_LOSS_T).
"""

from __future__ import annotations

import math

from contract.codec import mavlink
from contract.frames import pos_ned_to_zup, vel_ned_to_zup
from fcu.links.ground.commands import yaw_zup
from fcu.vehicle import ALT_RANGE_M, MAX_RANGE_M

M = mavlink
_POS, _VEL, _ACC = 0b111, 0b111 << 3, 0b111 << 6
_FORCE, _YAW, _YAW_RATE = 1 << 9, 1 << 10, 1 << 11


def offboard_refusal(frame: int, type_mask: int) -> str | None:
    """Why a setpoint of this frame and POSITION_TARGET_TYPEMASK is refused, or None."""
    use_pos, use_vel = not type_mask & _POS, not type_mask & _VEL
    if frame != M.MAV_FRAME_LOCAL_NED:
        return "only MAV_FRAME_LOCAL_NED"
    if type_mask & _ACC != _ACC or type_mask & _FORCE:
        return "acceleration and force setpoints are not supported"
    if not (use_pos or use_vel):
        return "neither a position nor a velocity"
    if not type_mask & _YAW_RATE and type_mask & _YAW:
        return "yaw-rate setpoints are not supported (give a yaw)"
    return None


class OffboardProtocol:
    def __init__(self, link, commander) -> None:
        self.link, self.commander = link, commander
        self._last = None  # (kind, target) last logged: the log shows changes only
        self._last_refused = None  # a refused target, told once

    def _refuse(self, why: str) -> list[bytes]:
        self.link.stats.rejected += 1
        self.link.statustext(M.MAV_SEVERITY_WARNING, f"offboard: {why}")
        return []

    def handle_set_position_target_local_ned(self, msg, addr) -> list[bytes]:
        link = self.link
        if not link.for_us(msg):
            return []
        mask = msg.type_mask
        why = offboard_refusal(msg.coordinate_frame, mask)
        if why is not None:
            return self._refuse(why)
        use_pos, use_yaw = not mask & _POS, not mask & _YAW
        vals = ((msg.x, msg.y, msg.z) if use_pos else (msg.vx, msg.vy, msg.vz)) + ((msg.yaw,) if use_yaw else ())
        if not all(math.isfinite(v) for v in vals):
            return self._refuse("non-finite setpoint refused")
        yaw = yaw_zup(msg.yaw) if use_yaw else None
        kind = "position" if use_pos else "velocity"
        target = pos_ned_to_zup((msg.x, msg.y, msg.z)) if use_pos else vel_ned_to_zup((msg.vx, msg.vy, msg.vz))
        if (kind, target) != self._last:
            self._last = (kind, target)
            shown = (msg.x, msg.y, msg.z) if use_pos else (msg.vx, msg.vy, msg.vz)
            link.log(f"fcu: offboard {kind} NED ({', '.join(f'{v:g}' for v in shown)}) {'m' if use_pos else 'm/s'}, "
                     f"yaw {'-' if yaw is None else f'{msg.yaw:g} rad'}, type_mask 0x{mask:04x}")
        if not use_pos:
            self.commander.offboard_velocity(target, yaw, link.wall_s)
        elif not self.commander.offboard_setpoint(target, yaw, link.wall_s):
            link.stats.rejected += 1
            if target != self._last_refused:  # once per target
                self._last_refused = target
                lo, hi = ALT_RANGE_M
                link.statustext(M.MAV_SEVERITY_WARNING, f"offboard: target beyond {MAX_RANGE_M / 1000:g} km "
                                f"or {lo:g}..{hi:g} m")
        return []
