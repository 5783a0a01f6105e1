"""The mission protocol (DESIGN 5, MISSION_ITEM_INT), as PX4's mavlink_mission.

An upload is a ``Transfer`` bound to its partner's (sysid, compid, addr): it asks for each
item in turn (MISSION_REQUEST_INT), repeats a request after 1 s of silence up to 5 times,
and installs the items only when all are in and valid (one MISSION_ACK ACCEPTED). While it
runs, another sender's MISSION_COUNT, MISSION_ITEM_INT or MISSION_CLEAR_ALL is refused with
MAV_MISSION_DENIED and the upload goes on. Downloads are stateless (the stored mission).
Positions are converted by frame (``GlobalFrames``) and checked against the vehicle's range
from home (MAX_RANGE_M, ALT_RANGE_M) before anything is stored.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from contract.codec import mavlink
from contract.frames import pos_ned_to_zup, pos_zup_to_ned
from fcu.vehicle import (
    MISSION_COMMANDS,
    NAV_LAND,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    MissionItem,
)
from fcu.vehicle.geofence import reachable
from fcu.vehicle.mission import DO_ITEMS

M = mavlink
# frame -> altitude above home (True) or AMSL (False)
GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL: False, M.MAV_FRAME_GLOBAL_INT: False,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT: True, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: True}
MAX_MISSION_ITEMS = 500
RETRY_US = 1_000_000
MAX_RETRIES = 5


class GlobalFrames:
    """Global positions -> the vehicle's local z-up frame, flat earth around ``origin``.
    Relative altitudes are above the Commander's home (the arming point, as RTL and the
    fence use it)."""

    def __init__(self, origin, commander) -> None:
        self.origin, self.commander = origin, commander

    @staticmethod
    def relative(frame: int) -> bool | None:
        """True for an altitude above home, False for AMSL, None for a non-global frame."""
        return GLOBAL_FRAMES.get(frame)

    def home_amsl_m(self) -> float:
        return self.origin.alt0_m + self.commander.home_zup_m[2]

    def local_from_geodetic(self, lat_deg: float, lon_deg: float, alt_m: float, relative: bool):
        """pos_zup_m (m, shape 3) of a point; ``alt_m`` above home if ``relative`` else AMSL."""
        alt_amsl = self.home_amsl_m() + alt_m if relative else alt_m
        return pos_ned_to_zup(self.origin.ned_from_geodetic(lat_deg, lon_deg, alt_amsl))

    def local_from_item(self, frame: int, x: int, y: int, z: float):
        """A mission item's position: x, y degE7 (plain degrees in the float frames when they
        fit), z in the frame's altitude reference."""
        lat, lon = x * 1e-7, y * 1e-7
        if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT) and abs(x) <= 90 and abs(y) <= 180:
            lat, lon = float(x), float(y)  # the float frames carry degrees
        return self.local_from_geodetic(lat, lon, z, GLOBAL_FRAMES[frame])

    def in_range(self, pos_zup_m) -> bool:
        """Within the vehicle's reach: MAX_RANGE_M horizontally and ALT_RANGE_M vertically
        from home."""
        return reachable(self.commander.home_zup_m, pos_zup_m)


class TransferState(enum.Enum):
    IDLE = "IDLE"
    GETLIST = "GETLIST"  # receiving a mission from the partner


@dataclass
class Transfer:
    """One upload, bound to its partner."""

    sysid: int
    compid: int
    addr: tuple
    count: int
    last_us: int
    items: list = field(default_factory=list)  # raw item tuples, in order
    retries: int = 0

    @property
    def next_seq(self) -> int:
        return len(self.items)

    def is_partner(self, msg, addr) -> bool:
        return (msg.get_srcSystem(), msg.get_srcComponent(), addr) == (self.sysid, self.compid, self.addr)


class MissionProtocol:
    """Upload, download, clear, set current; the vehicle's MISSION_CURRENT and
    MISSION_ITEM_REACHED events. ``link`` gives the codec, clock, statustext and for_us.

    ``seq_offset`` 1 is ArduPilot's numbering (AP_Mission: item 0 holds home): item 0 of an
    upload is taken and not flown, a download's item 0 is home (MAV_FRAME_GLOBAL, AMSL), and
    every sequence number on the wire is the vehicle's item + 1. In that dialect a NAV_TAKEOFF
    at lat/lon 0 climbs where the vehicle is, as ArduCopter's take-off item does."""

    def __init__(self, link, commander, frames: GlobalFrames, seq_offset: int = 0) -> None:
        self.link, self.commander, self.frames = link, commander, frames
        self.seq_offset = seq_offset
        self.transfer: Transfer | None = None

    @property
    def state(self) -> TransferState:
        return TransferState.IDLE if self.transfer is None else TransferState.GETLIST

    # -- encoding ----------------------------------------------------------------------------
    def _ack(self, result: int, sysid: int, compid: int, mission_type: int = 0) -> bytes:
        mav = self.link.codec.mav
        return mav.mission_ack_encode(sysid, compid, result, mission_type).pack(mav)

    def _request(self, t: Transfer) -> bytes:
        mav = self.link.codec.mav
        return mav.mission_request_int_encode(t.sysid, t.compid, t.next_seq, 0).pack(mav)

    def _busy(self, msg, addr) -> bool:
        """An upload from someone else is running: PX4 refuses (MAV_MISSION_DENIED)."""
        return self.transfer is not None and not self.transfer.is_partner(msg, addr)

    # -- upload ------------------------------------------------------------------------------
    def handle_mission_count(self, msg, addr) -> list[bytes]:
        if not self.link.for_us(msg):
            return []
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        mtype = getattr(msg, "mission_type", 0)
        if self._busy(msg, addr):
            self.link.log(f"fcu: MISSION_COUNT from {sysid}/{compid} refused: an upload from "
                          f"{self.transfer.sysid}/{self.transfer.compid} is running")
            return [self._ack(M.MAV_MISSION_DENIED, sysid, compid, mtype)]
        if mtype != M.MAV_MISSION_TYPE_MISSION:
            return [self._ack(M.MAV_MISSION_UNSUPPORTED, sysid, compid, mtype)]
        self.transfer = None  # the partner starting again
        if msg.count <= self.seq_offset:  # nothing (or ArduPilot's home item alone)
            self.commander.mission, self.commander.current = [], 0
            return [self._ack(M.MAV_MISSION_ACCEPTED, sysid, compid)]
        if msg.count > MAX_MISSION_ITEMS:
            self.link.statustext(M.MAV_SEVERITY_WARNING, f"mission of {msg.count} items: at most {MAX_MISSION_ITEMS}")
            return [self._ack(M.MAV_MISSION_NO_SPACE, sysid, compid)]
        self.transfer = Transfer(sysid, compid, addr, msg.count, self.link.now_us)
        return [self._request(self.transfer)]

    def handle_mission_item_int(self, msg, addr) -> list[bytes]:
        if not self.link.for_us(msg):
            return []
        t = self.transfer
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if t is None or self._busy(msg, addr):
            return [self._ack(M.MAV_MISSION_DENIED, sysid, compid)]
        if getattr(msg, "mission_type", 0) != M.MAV_MISSION_TYPE_MISSION:
            self.transfer = None
            return [self._ack(M.MAV_MISSION_UNSUPPORTED, sysid, compid, msg.mission_type)]
        if msg.seq >= t.count:
            self.transfer = None
            return [self._ack(M.MAV_MISSION_INVALID_SEQUENCE, sysid, compid)]
        if msg.seq != t.next_seq:
            return [self._request(t)]  # out of sequence: ask again for the one we need
        error = self.check_item(msg)
        if error is not None:
            self.transfer = None
            self.link.statustext(M.MAV_SEVERITY_WARNING, f"mission item {msg.seq} refused; mission unchanged")
            return [self._ack(error, sysid, compid)]
        t.items.append((msg.seq - self.seq_offset, msg.frame, msg.command, msg.current, msg.autocontinue,
                        msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z))
        t.last_us, t.retries = self.link.now_us, 0
        if t.next_seq < t.count:
            return [self._request(t)]
        self._install(t.items)
        self.transfer = None
        return [self._ack(M.MAV_MISSION_ACCEPTED, sysid, compid)]

    def _here_takeoff(self, msg) -> bool:
        """ArduPilot's take-off item without a position: straight up where the vehicle is."""
        return self.seq_offset > 0 and msg.command == NAV_TAKEOFF and msg.x == 0 and msg.y == 0

    def check_item(self, msg) -> int | None:
        """None if the vehicle can fly the item, else the MAV_MISSION_RESULT refusing it."""
        if msg.seq < self.seq_offset:
            return None  # ArduPilot's home item: taken, never flown (home is where it arms)
        if self._here_takeoff(msg):
            return None if msg.frame in GLOBAL_FRAMES and math.isfinite(msg.z) else M.MAV_MISSION_INVALID_PARAM7
        if msg.command not in MISSION_COMMANDS:
            return M.MAV_MISSION_UNSUPPORTED
        if msg.command in (*DO_ITEMS, NAV_RETURN_TO_LAUNCH):
            return None
        if msg.command == NAV_LAND and msg.x == 0 and msg.y == 0:
            return None  # land where it is
        if msg.frame not in GLOBAL_FRAMES:
            return M.MAV_MISSION_UNSUPPORTED_FRAME
        if not all(math.isfinite(v) for v in (msg.z, msg.param1)):
            return M.MAV_MISSION_INVALID_PARAM7
        if not (-90e7 <= msg.x <= 90e7 and -180e7 <= msg.y <= 180e7):
            return M.MAV_MISSION_INVALID_PARAM5_X
        if not self.frames.in_range(self.frames.local_from_item(msg.frame, msg.x, msg.y, msg.z)):
            return M.MAV_MISSION_INVALID_PARAM7
        return None

    def _install(self, raw_items: list[tuple]) -> None:
        items = []
        for raw in raw_items[self.seq_offset:]:
            seq, frame, command, _, _, p1, p2, p3, p4, x, y, z = raw
            pos = self.frames.local_from_item(frame, x, y, z) if frame in GLOBAL_FRAMES and (x or y) else None
            if pos is None and self.seq_offset and command == NAV_TAKEOFF:
                pos = self._takeoff_here(frame, z)
            items.append(MissionItem(seq, command, pos, (p1, p2, p3, p4), raw))
        self.commander.mission, self.commander.current = items, 0
        self.link.statustext(M.MAV_SEVERITY_INFO, f"mission of {len(items)} items accepted")

    def _takeoff_here(self, frame: int, z: float):
        """A position-less take-off item's point: above home at its altitude (the mission
        mode climbs from where the vehicle is; only the height is flown)."""
        lat, lon, _ = self.frames.origin.geodetic_from_ned(pos_zup_to_ned(self.commander.home_zup_m))
        return self.frames.local_from_geodetic(lat, lon, z, GLOBAL_FRAMES[frame])

    def quiet(self) -> bool:
        """Nothing for ``poll`` or ``events`` to do: no upload going on, no vehicle event."""
        return self.transfer is None and not self.commander.events

    def poll(self, now_us: int) -> list[tuple[bytes, tuple]]:
        """The upload's timeout: the request again after 1 s of silence, 5 times, then the
        upload is cancelled (the stored mission unchanged). (bytes, addr) pairs."""
        t = self.transfer
        if t is None or now_us - t.last_us <= RETRY_US:
            return []
        if t.retries >= MAX_RETRIES:
            self.transfer = None
            self.link.statustext(M.MAV_SEVERITY_WARNING, "mission upload timed out; mission unchanged")
            return [(self._ack(M.MAV_MISSION_OPERATION_CANCELLED, t.sysid, t.compid), t.addr)]
        t.retries += 1
        t.last_us = now_us
        return [(self._request(t), t.addr)]

    # -- download, clear, current ------------------------------------------------------------
    def handle_mission_request_list(self, msg, addr) -> list[bytes]:
        if not self.link.for_us(msg):
            return []
        mtype = getattr(msg, "mission_type", 0)
        count = len(self.commander.mission) + self.seq_offset if mtype == M.MAV_MISSION_TYPE_MISSION else 0
        mav = self.link.codec.mav
        return [mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), count, mtype).pack(mav)]

    def handle_mission_request_int(self, msg, addr) -> list[bytes]:
        if not self.link.for_us(msg):
            return []
        items, src = self.commander.mission, (msg.get_srcSystem(), msg.get_srcComponent())
        off = self.seq_offset
        if not 0 <= msg.seq < len(items) + off or getattr(msg, "mission_type", 0) != M.MAV_MISSION_TYPE_MISSION:
            return [self._ack(M.MAV_MISSION_INVALID_SEQUENCE, *src)]
        mav = self.link.codec.mav
        if msg.seq < off:  # ArduPilot's item 0: home, AMSL
            (lat, lon, alt), _ = self.link.telemetry.home()
            return [mav.mission_item_int_encode(*src, 0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                                round(lat * 1e7), round(lon * 1e7), alt, 0).pack(mav)]
        seq, frame, command, _, autocontinue, p1, p2, p3, p4, x, y, z = items[msg.seq - off].raw
        current = 1 if seq == self.commander.current else 0
        return [mav.mission_item_int_encode(*src, seq + off, frame, command, current, autocontinue,
                                            p1, p2, p3, p4, x, y, z, 0).pack(mav)]

    handle_mission_request = handle_mission_request_int  # the legacy request is answered the same way

    def handle_mission_clear_all(self, msg, addr) -> list[bytes]:
        if not self.link.for_us(msg):
            return []
        mtype, src = getattr(msg, "mission_type", 0), (msg.get_srcSystem(), msg.get_srcComponent())
        if self._busy(msg, addr):
            return [self._ack(M.MAV_MISSION_DENIED, *src, mtype)]
        if mtype in (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_ALL):
            self.transfer = None
            self.commander.mission, self.commander.current = [], 0
        return [self._ack(M.MAV_MISSION_ACCEPTED, *src, mtype)]

    def handle_mission_set_current(self, msg, addr) -> list[bytes]:
        if not self.link.for_us(msg):
            return []
        if msg.seq < self.seq_offset or not self.commander.set_current(msg.seq - self.seq_offset):
            self.link.statustext(M.MAV_SEVERITY_WARNING, f"no mission item {msg.seq}")
        return []

    def events(self) -> list[bytes]:
        """The Commander's events since the last call, as PX4's mavlink_mission sends them:
        MISSION_ITEM_REACHED for every item reached (DO items too), MISSION_CURRENT (with
        total and mission_state) once on each change of the current item; its texts go out
        as STATUSTEXT (queued on the link)."""
        c, mav, out = self.commander, self.link.codec.mav, []
        sent_current = None
        for kind, value in c.events:
            if kind == "reached":
                out.append(mav.mission_item_reached_encode(value + self.seq_offset).pack(mav))
            elif kind == "current":
                if value != sent_current:  # set_current then start_item name the same item
                    sent_current = value
                    out.append(self.link.telemetry.mission_current(value).pack(mav))
            elif kind == "text":
                self.link.statustext(M.MAV_SEVERITY_INFO, value, log=False)
        c.events.clear()
        return out
