"""The ground link (DESIGN 5), sans I/O: MAVLink 2 with ground stations, on sim time.

``GroundLink`` decodes, applies the signing gate, keeps the peers, dispatches each message
``handle_<msg_lower>(msg, addr)`` to the protocol object that registered it, and queues what
goes to every destination. The protocols are composed, one per module (PX4's mavlink_*):
telemetry streams, commands, parameters, metadata over FTP, the health monitor; a ``VehicleLink``
adds the Commander's commands, the mission protocol and offboard setpoints.

``datagram_received(data, addr, now_us)`` and ``poll(now_us)`` return (bytes, addr) pairs to
send. Handlers validate and store; nothing raises out of ``datagram_received``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from contract.codec import mavlink
from contract.frames import FlatEarth
from contract.sensors import PX4_HOME
from fcu.links.ground import ardupilot
from fcu.links.ground.apm_modes import CopterModes
from fcu.links.ground.commands import CommandProtocol, VehicleCommands
from fcu.links.ground.component_metadata import (
    MSG_ID_COMPONENT_INFORMATION,
    MSG_ID_COMPONENT_METADATA,
    ComponentMetadata,
)
from fcu.links.ground.ftp import FtpProtocol
from fcu.links.ground.health_monitor import HealthMonitor, LinkConfig
from fcu.links.ground.mavlink_mission import GlobalFrames, MissionProtocol
from fcu.links.ground.mavlink_modes import ModeProtocol
from fcu.links.ground.mavlink_offboard import OffboardProtocol
from fcu.links.ground.mavlink_params import FIXED, FixedLimits, ParamProtocol
from fcu.links.ground.telemetry import (
    ARDUPILOT_RATES_HZ,
    CAPABILITIES,
    DEFAULT_RATES_HZ,
    VEHICLE_RATES_HZ,
    Streams,
    Telemetry,
    autopilot_id,
    encode_statustext,
)
from fcu.params import ARDUPILOT_PARAMS, LINK_PARAMS, PARAMS, VEHICLE_PARAMS

M = mavlink
DEFAULT_HOME = PX4_HOME  # PX4 SITL's default home (contract.sensors)
# With signing on, what an unsigned peer may still send: it changes nothing on the vehicle.
READ_ONLY = frozenset({"HEARTBEAT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "MISSION_REQUEST_LIST",
                       "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "PING", "FILE_TRANSFER_PROTOCOL"})
MAX_PEERS = 16


@dataclass
class GroundStats:
    received: int = 0
    rejected: int = 0  # undecodable, wrong target, hostile fields
    commands: int = 0
    repeats: int = 0
    param_sets: int = 0
    param_refused: int = 0
    by_type: dict = field(default_factory=dict)  # received message counts, by type


@dataclass
class Peer:
    addr: tuple
    last_heard_us: int
    signed: bool = False  # has sent a message signed with our key (signing on)


class LocalOrigin:
    """The flat earth of the vehicle's local frame: around the configured home, or around the
    point the state's origin moved to (FlightCore.state_source.origin_ned_m: a GPS
    estimator's first fix, EKF2's global origin), so every global position the link reads or sends is the
    GPS's. The FlatEarth interface (lat0_deg, lon0_deg, alt0_m, ned_from_geodetic,
    geodetic_from_ned), resolved at each use."""

    def __init__(self, home: FlatEarth, core) -> None:
        self.home, self.core = home, core
        self._offset: tuple | None = None
        self._earth = home

    def earth(self) -> FlatEarth:
        off = getattr(getattr(self.core, "state_source", None), "origin_ned_m", None)
        if off != self._offset:
            self._offset = off
            self._earth = self.home if off is None else FlatEarth(*self.home.geodetic_from_ned(off))
        return self._earth

    @property
    def lat0_deg(self) -> float:
        return self.earth().lat0_deg

    @property
    def lon0_deg(self) -> float:
        return self.earth().lon0_deg

    @property
    def alt0_m(self) -> float:
        return self.earth().alt0_m

    def ned_from_geodetic(self, lat_deg: float, lon_deg: float, alt_m: float):
        return self.earth().ned_from_geodetic(lat_deg, lon_deg, alt_m)

    def geodetic_from_ned(self, pos_ned_m):
        return self.earth().geodetic_from_ned(pos_ned_m)


class GroundLink:
    """One vehicle's ground link. ``core`` is the FlightCore (config, status, last_state).

    Parameters
    ----------
    core : FlightCore
    codec : contract.codec.Codec of this end (system_id, component 1)
    outputs : addresses telemetry goes to even before they talk (GCS 14550, API 14540)
    home : (lat deg, lon deg, alt AMSL m) of the local frame's origin (flat earth)
    log : callable(str) or None
    param_store : read() -> str / write(text) for MAV_CMD_PREFLIGHT_STORAGE, or None
    params_path : a file for it (a fcu.links.param_store.FileParamStore is made from it)
    link_cfg : LinkConfig of the health monitor
    signing : fcu.links.signing.Signing: refuse unsigned changes, sign telemetry; or None
    commander : the Commander (fcu.vehicle) of a vehicle flown from the ground, or None
    autopilot : what the heartbeat announces: "px4" (MAV_AUTOPILOT_PX4, the default: the modes
        are PX4's and every tool reads them so), "generic" (MAV_AUTOPILOT_GENERIC, PX4's modes)
        or "ardupilot" (MAV_AUTOPILOT_ARDUPILOTMEGA: ArduCopter's dialect, fcu.links.ground.
        ardupilot and apm_modes, over the same vehicle); ValueError for anything else
    """

    def __init__(self, core, codec, *, system_id: int = 1, component_id: int = 1, outputs: tuple = (),
                 home: tuple[float, float, float] = DEFAULT_HOME, log=None, param_store=None,
                 params_path: str | None = None, link_cfg: LinkConfig | None = None, signing=None,
                 sim_rejected=None, commander=None, autopilot: str = "px4") -> None:
        self.autopilot = autopilot_id(autopilot)  # first: a bad name builds nothing
        self.core, self.codec = core, codec
        self.system_id, self.component_id = system_id, component_id
        self.outputs = tuple(outputs)
        self.home = tuple(home)
        self.origin = LocalOrigin(FlatEarth(*self.home), core)
        self.log = log or (lambda msg: None)
        self.stats = GroundStats()
        self.link_cfg = link_cfg if link_cfg is not None else LinkConfig()
        self.sim_rejected = sim_rejected  # () -> int: packets the sim socket refused (the service's)
        self.signing = signing
        if signing is not None:
            signing.apply_outgoing(codec.mav)
        self.commander = commander
        self.sim_lost = False
        self.now_us = 0
        self.wall_s: float | None = None
        self.peers: dict[tuple, Peer] = {}
        self._signed_now = False  # the message being handled was signed with our key
        self._pending: list[bytes] = []  # one-shots and STATUSTEXT, sent with the next poll or reply
        self._text_id = 0  # STATUSTEXT chunk ids, 1..65535
        self.handlers: dict[str, object] = {}  # message type -> bound handle_<msg>(msg, addr)
        if param_store is None and params_path is not None:
            from fcu.links.param_store import FileParamStore  # the one module here that does I/O

            param_store = FileParamStore(params_path)
        self._compose(param_store)

    @property
    def ardupilot(self) -> bool:
        """The link speaks ArduCopter's dialect."""
        return self.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA

    def _compose(self, param_store) -> None:
        c = self.commander
        self.text_listeners: list = []  # (severity, text) of every STATUSTEXT sent
        apm = self.ardupilot
        self.copter_modes = CopterModes() if apm else None
        self.telemetry = Telemetry(self, self.core, self.origin, c, self.autopilot, self.copter_modes,
                                   ardupilot.CAPABILITIES if apm else CAPABILITIES)
        self.streams = Streams(self, self.telemetry, {**DEFAULT_RATES_HZ, **(VEHICLE_RATES_HZ if c else {}),
                                                      **(ARDUPILOT_RATES_HZ if apm else {})})
        self.commands = CommandProtocol(self)
        owners = {"flight": (lambda: self.core.config, self.core.apply_config),
                  "link": (lambda: self.link_cfg, lambda cfg: setattr(self, "link_cfg", cfg))}
        specs = (*PARAMS, *LINK_PARAMS)
        if c is not None:
            fixed = FixedLimits()
            owners["commander"] = (lambda: c.cfg, lambda cfg: setattr(c, "cfg", cfg))
            owners[FIXED] = (lambda: fixed, lambda cfg: None)  # never set: ParamProtocol refuses
            specs = (*specs, *VEHICLE_PARAMS, *(ARDUPILOT_PARAMS if apm else ()))
        self.params = ParamProtocol(self, self.core, specs, owners, param_store)
        self.monitor = HealthMonitor(self, self.core)
        self.metadata = ComponentMetadata(self, self.params)  # the parameters' metadata, served over FTP
        self.streams.provide(MSG_ID_COMPONENT_METADATA, self.metadata.encode_component_metadata)
        self.streams.provide(MSG_ID_COMPONENT_INFORMATION, self.metadata.encode_component_information)
        protocols = [self, self.commands, self.params, FtpProtocol(self, self.metadata.files)]
        self.commands.register(self.streams)
        self.commands.register(self.params)
        self.mission = self.offboard = None
        if c is not None:
            self.frames = GlobalFrames(self.origin, c)
            self.mission = MissionProtocol(self, c, self.frames, seq_offset=ardupilot.SEQ_HOME if apm else 0)
            self.offboard = OffboardProtocol(self, c)
            px4 = VehicleCommands(c, self.frames, self.autopilot)
            protocols += [self.mission, self.offboard, ModeProtocol(self, c)]
            if apm:  # ArduCopter's commands first, its messages registered last: they win
                copter = ardupilot.CopterCommands(self, c, self.frames, self.copter_modes, px4)
                self.commands.register(copter)
                protocols.append(ardupilot.CopterMessages(self, c, self.frames, self.copter_modes, copter))
            self.commands.register(px4)
        for proto in protocols:
            self.register(proto)

    def register(self, proto) -> None:
        """Route every ``handle_<msg>`` of ``proto`` (not the ``handle_cmd_`` ones) to it."""
        for attr in dir(proto):
            if attr.startswith("handle_") and not attr.startswith("handle_cmd_"):
                self.handlers[attr.removeprefix("handle_").upper()] = getattr(proto, attr)

    def __getattr__(self, name: str):
        # the handlers seen as methods, as the one-class link had them (link.handle_param_set)
        if name.startswith("handle_") and "handlers" in self.__dict__:
            handler = self.handlers.get(name.removeprefix("handle_").upper())
            if handler is not None:
                return handler
        raise AttributeError(name)

    @property
    def params_path(self) -> str | None:
        store = self.params.store
        return None if store is None else str(store)

    # -- outbound --------------------------------------------------------------------------
    def destinations(self) -> list[tuple]:
        return list(dict.fromkeys([*self.outputs, *self.peers]))

    def send_later(self, packets: list[bytes]) -> None:
        """Queue packets for every destination, sent with the next reply or poll."""
        self._pending.extend(packets)

    def statustext(self, severity: int, text: str, log: bool = True) -> None:
        """Queue a STATUSTEXT of any length (MAVLink 2 chunks beyond 50 bytes); the
        ``text_listeners`` (the flight log) are told ``(severity, text)``."""
        if log:
            self.log(f"fcu: statustext: {text}")
        for listener in self.text_listeners:
            listener(severity, text)
        self._text_id = self._text_id % 0xFFFF + 1
        mav = self.codec.mav
        self._pending.extend(m.pack(mav) for m in encode_statustext(mav, severity, text, self._text_id))

    def rejected_total(self) -> int:
        """Packets refused so far: undecodable or hostile on this link, and on the sim link."""
        sim = self.sim_rejected() if self.sim_rejected is not None else 0
        return self.stats.rejected + self.codec.rejected + sim

    def _flush(self) -> list[tuple[bytes, tuple]]:
        if not self._pending:  # most polls: nothing queued
            return []
        out, self._pending = self._pending, []
        dests = self.destinations()
        return [(b, d) for b in out for d in dests]

    def set_sim_lost(self, lost: bool) -> None:
        """The service's watchdog: the sim is silent (no sensor data) or back."""
        if lost != self.sim_lost:
            self.sim_lost = lost
            self.statustext(M.MAV_SEVERITY_CRITICAL if lost else M.MAV_SEVERITY_INFO,
                            "sim lost: no sensor data" if lost else "sim link back")

    def poll_lost(self, now_us: int) -> list[tuple[bytes, tuple]]:
        """While the sim is lost there is no sim time: the heartbeat (MAV_STATE_CRITICAL) and
        SYS_STATUS (sensors unhealthy), and anything queued, on the wall clock."""
        self.send_later(self.telemetry.encode("HEARTBEAT") + self.telemetry.encode("SYS_STATUS"))
        return self._flush()

    def poll(self, now_us: int) -> list[tuple[bytes, tuple]]:
        """Streams due at this sim time, the vehicle's events and anything queued, to every
        destination; a mission upload's requests again, to its partner."""
        if now_us < self.now_us:  # sim time went back (a restarted sim): every schedule from now
            self.streams.restart(now_us)
            self.monitor.due_at_us = 0
        self.now_us = now_us
        if self.copter_modes is not None and self.commander is not None:  # the vehicle's own mode changes
            self.copter_modes.observe(self.commander.nav_state, self.commander.armed)
        mission = self.mission
        if (now_us < self.streams.due_at_us and now_us < self.monitor.due_at_us and not self._pending
                and (mission is None or mission.quiet())):
            return []  # most periods: nothing due, nothing queued
        self.monitor.update(now_us)
        events = mission.events() if mission is not None else []
        self.send_later(self.streams.due(now_us) + events)
        out = self._flush()
        if mission is not None:
            out += mission.poll(now_us)
            out += self._flush()  # a timeout's STATUSTEXT
        return out

    def encode(self, name: str) -> list[bytes]:
        """The current value of one message (a stream sample or a one-shot)."""
        return self.telemetry.encode(name)

    # -- inbound ---------------------------------------------------------------------------
    def datagram_received(self, data: bytes, addr, now_us: int, wall_s: float | None = None, *,
                          peer: bool = True) -> list[tuple[bytes, tuple]]:
        """``now_us``: sim time; ``wall_s``: the wall clock on arrival (for the ground-link
        timeouts, which count on both clocks), None where there is none. ``peer=False``: the
        sender is answered but not made a telemetry peer (the scripted station in process)."""
        self.now_us = now_us
        self.wall_s = wall_s
        replies: list[bytes] = []
        for msg in self.codec.decode(data):
            self.stats.received += 1
            kind = msg.get_type()
            self.stats.by_type[kind] = self.stats.by_type.get(kind, 0) + 1
            if msg.get_srcSystem() == self.system_id and msg.get_srcComponent() == self.component_id:
                continue  # our own echo
            if self.signing is not None and not self._signature_ok(msg, addr):
                continue
            if peer and getattr(msg, "target_system", 0) in (0, self.system_id):
                self._heard(addr, now_us, self.signing is not None and self._signed_now)
            handler = self.handlers.get(kind)
            if handler is None:
                continue
            try:
                replies.extend(handler(msg, addr))
            except Exception as exc:  # noqa: BLE001 - a hostile message never escapes
                self.stats.rejected += 1
                self.log(f"fcu: ground link: {kind} from {addr} rejected: {exc!r}")
        mission = self.mission
        if mission is not None and self.commander.events:
            # what a command said (an arming refusal's why) goes with its ACK, not at the next
            # poll: before the sim's first state there is none
            self.send_later(mission.events())
        return [(b, addr) for b in replies] + self._flush()

    def for_us(self, msg) -> bool:
        """Addressed to this system and component (or broadcast); else counted as rejected."""
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        ok = ts in (0, self.system_id) and tc in (0, self.component_id)
        if not ok:
            self.stats.rejected += 1
        return ok

    def _heard(self, addr, now_us: int, signed: bool = False) -> None:
        """Every peer that talks to us gets telemetry, at most MAX_PEERS of them: a new one
        beyond that displaces the one silent longest (a flood from many ports cannot grow
        the list or the telemetry it costs). With signing on, a station that signs is never
        displaced by one that does not: an unsigned newcomer displaces only unsigned peers,
        and is not taken when every place is a signed station's."""
        peer = self.peers.get(addr)
        if peer is not None:
            peer.last_heard_us = now_us
            peer.signed = peer.signed or signed
            return
        if len(self.peers) >= MAX_PEERS:
            unsigned = [a for a, p in self.peers.items() if not p.signed]
            if not signed and not unsigned:
                return
            pool = unsigned or list(self.peers)
            del self.peers[min(pool, key=lambda a: self.peers[a].last_heard_us)]
        self.peers[addr] = Peer(addr, now_us, signed)

    def _signature_ok(self, msg, addr) -> bool:
        """With a key: a message signed with it (and new) goes on; an unsigned one only if it
        changes nothing (READ_ONLY), a wrongly signed or replayed one never. Refusals are
        counted (rejected) and logged, the first ten and then every hundredth."""
        kind = msg.get_type()
        why = self.signing.check(msg)
        self._signed_now = why is None
        if why is None or (why == "unsigned" and kind in READ_ONLY):
            return True
        if kind == "SETUP_SIGNING" and self.signing.trusted:
            return True  # a trusted link may set a key without knowing the old one
        self.stats.rejected += 1
        self.signing.count(why)
        n = self.signing.refused
        if n <= 10 or n % 100 == 0:
            self.log(f"fcu: ground link: {why} {kind} from {msg.get_srcSystem()}/{msg.get_srcComponent()} "
                     f"at {addr[0]}:{addr[1]} refused ({n} refused so far)")
        return False

    # -- the link's own messages -----------------------------------------------------------
    def handle_heartbeat(self, msg, addr) -> list[bytes]:
        """A ground station's heartbeat feeds the datalink-loss failsafe (COM_DL_LOSS_T)."""
        if (self.commander is not None and msg.type == M.MAV_TYPE_GCS
                and (self.signing is None or self._signed_now)):
            self.commander.gcs_heartbeat(self.now_us * 1e-6, self.wall_s)
        return []

    def handle_setup_signing(self, msg, addr) -> list[bytes]:
        """A new key (and timestamp) from the ground: only on a link started as trusted
        (--signing-trusted; PX4 and ArduPilot take it over USB only). The key is not logged."""
        if not self.for_us(msg):
            return []
        src = f"{msg.get_srcSystem()}/{msg.get_srcComponent()}"
        if self.signing is None or not self.signing.trusted:
            self.stats.rejected += 1
            self.statustext(M.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused: not a trusted link")
            self.log(f"fcu: SETUP_SIGNING from {src} refused: not a trusted link")
            return []
        key = bytes(msg.secret_key)
        if len(key) != 32 or not any(key):
            self.statustext(M.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused: an all-zero key")
            return []
        self.signing = type(self.signing)(key, self.signing.link_id, trusted=True)
        self.signing.apply_outgoing(self.codec.mav)
        self.codec.mav.signing.timestamp = max(self.codec.mav.signing.timestamp, int(msg.initial_timestamp))
        self.log(f"fcu: signing key set by SETUP_SIGNING from {src} ({self.signing!r})")
        self.statustext(M.MAV_SEVERITY_NOTICE, "signing key changed")
        return []


class VehicleLink(GroundLink):
    """The ground link of a vehicle flown from the ground: the same link with the
    Commander's command, mission and offboard protocols attached."""

    def __init__(self, core, codec, *, commander, **kw) -> None:
        super().__init__(core, codec, commander=commander, **kw)
