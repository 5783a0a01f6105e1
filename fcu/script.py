"""A scripted ground station on sim time, sans I/O: missions flown without a socket.

A script is a list of steps, each at a sim time: upload a mission file (QGC .plan or WPL),
arm, disarm, takeoff, land, rtl, hold, mission_start, gripper grab/release, mode NAME. The
ground station turns each step into the MAVLink frames a GCS would send (COMMAND_LONG,
DO_SET_MODE in PX4's encoding, the MISSION_COUNT / MISSION_ITEM_INT handshake) and feeds them
to the vehicle's ground link (fcu.links.ground) at the step's sim time, before that
period's vehicle tick. So a scripted flight goes through the same protocol code as a flight
from QGroundControl, and it is deterministic: the in-process runner and the lockstep fcu
(`quadsitl fcu --script FILE`) deliver the same frames at the same sim times and fly the
same trajectory.

Script file (TOML)::

    [[step]]
    t_s = 0.0
    do = "upload"
    mission = "demo.plan"       # relative to the script file
    [[step]]
    t_s = 0.0
    do = "arm"
    [[step]]
    t_s = 0.5
    do = "mission_start"

Other steps: ``do = "takeoff"`` with ``alt_m`` (relative to home), ``do = "gripper"`` with
``grab = true|false``, ``do = "mode"`` with ``mode = "HOLD"|"RTL"|"LAND"|"MISSION"|...``,
``do = "param"`` with ``name`` and ``value`` (a PARAM_SET), ``do = "sysid"`` with ``axes``
(roll, pitch, yaw in turn; left out: QS_SID_AXIS) and ``enable = false`` to stop
(MAV_CMD_DO_AUTOTUNE_ENABLE).
Any step may say ``wait = "armable"``: from its ``t_s`` it waits until the vehicle's pre-arm
check passes (what SYS_STATUS reports, as `quadsitl fly` and MAVSDK's examples wait for
health), at most ``WAIT_MAX_S`` of sim time; every later step is delayed by that wait.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from contract.codec import Codec
from contract.codec import mavlink as M
from contract.missionfile import Item, MissionFileError, load_mission
from fcu.vehicle import PX4_MODE

GCS_SYSTEM_ID, GCS_COMPONENT_ID = 255, 190  # QGroundControl's ids
ADDR = ("127.0.0.1", 9)  # the scripted station's address as the link sees it (never sent to)
ACTIONS = ("upload", "arm", "disarm", "takeoff", "land", "rtl", "hold", "mission_start", "gripper", "mode",
           "param", "sysid")
SYSID_AXES = {"roll": 1, "pitch": 2, "yaw": 4}  # MAV_AUTOTUNE_AXIS
WAITS = ("armable",)
WAIT_MAX_S = 60.0  # a step waits for its condition this long (sim s), then goes anyway


class ScriptError(ValueError):
    """A broken script: names the file, the step and the field."""


@dataclass(frozen=True, slots=True)
class Step:
    t_s: float
    do: str
    alt_m: float | None = None  # takeoff: relative to home
    grab: bool | None = None  # gripper
    mode: str | None = None  # mode: a Mode name
    mission: tuple[Item, ...] = ()  # upload: the items, read when the script is loaded
    wait: str | None = None  # "armable": from t_s, until the pre-arm check passes
    name: str | None = None  # param: its id
    value: float | None = None  # param: its value (the parameter's unit)
    axes: tuple[str, ...] = ()  # sysid: the axes in turn; (): the configured one
    enable: bool = True  # sysid: False stops it


def load_script(path: str | Path) -> list[Step]:
    """Read and check a script file; mission files are read now, relative to it."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ScriptError(f"{path}: cannot be read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScriptError(f"{path}: not valid TOML: {exc}") from None
    return steps_from_table(data.get("step"), str(path), path.parent)


def steps_from_table(raw, source: str, base: Path) -> list[Step]:
    if not isinstance(raw, list) or not raw:
        raise ScriptError(f"{source}: no [[step]] tables")
    steps = []
    for i, t in enumerate(raw):
        where = f"{source}: step {i}"
        if not isinstance(t, dict):
            raise ScriptError(f"{where}: not a table")
        unknown = set(t) - {"t_s", "do", "alt_m", "grab", "mode", "mission", "wait", "name", "value", "axes", "enable"}
        if unknown:
            raise ScriptError(f"{where}: unknown field {sorted(unknown)[0]!r}")
        t_s, do = t.get("t_s"), t.get("do")
        if isinstance(t_s, bool) or not isinstance(t_s, int | float) or not math.isfinite(t_s) or t_s < 0:
            raise ScriptError(f"{where}.t_s: a sim time >= 0 in seconds, got {t_s!r}")
        if do not in ACTIONS:
            raise ScriptError(f"{where}.do: one of {', '.join(ACTIONS)}, got {do!r}")
        if steps and t_s < steps[-1].t_s:
            raise ScriptError(f"{where}.t_s: {t_s} is before the previous step's {steps[-1].t_s}")
        kw = {}
        if "wait" in t:
            if t["wait"] not in WAITS:
                raise ScriptError(f"{where}.wait: one of {', '.join(WAITS)}, got {t['wait']!r}")
            kw["wait"] = t["wait"]
        if do == "upload":
            try:
                kw["mission"] = tuple(load_mission(base / str(t.get("mission", ""))))
            except (MissionFileError, OSError) as exc:
                raise ScriptError(f"{where}.mission: {exc}") from None
        elif do == "takeoff" and "alt_m" in t:
            kw["alt_m"] = float(t["alt_m"])
        elif do == "gripper":
            if not isinstance(t.get("grab"), bool):
                raise ScriptError(f"{where}.grab: true or false")
            kw["grab"] = t["grab"]
        elif do == "mode":
            if t.get("mode") not in {str(m) for m in PX4_MODE}:
                raise ScriptError(f"{where}.mode: one of {', '.join(str(m) for m in PX4_MODE)}, got {t.get('mode')!r}")
            kw["mode"] = t["mode"]
        elif do == "param":
            name, value = t.get("name"), t.get("value")
            if not isinstance(name, str) or not 0 < len(name) <= 16:
                raise ScriptError(f"{where}.name: a parameter id of 1 to 16 characters, got {name!r}")
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ScriptError(f"{where}.value: a finite number, got {value!r}")
            kw["name"], kw["value"] = name, float(value)
        elif do == "sysid":
            axes = t.get("axes", [])
            if not isinstance(axes, list) or any(a not in SYSID_AXES for a in axes) or len(set(axes)) != len(axes):
                raise ScriptError(f"{where}.axes: a list of distinct {', '.join(SYSID_AXES)}, got {axes!r}")
            if not isinstance(t.get("enable", True), bool):
                raise ScriptError(f"{where}.enable: true or false")
            kw["axes"], kw["enable"] = tuple(axes), t.get("enable", True)
        steps.append(Step(float(t_s), do, **kw))
    return steps


@dataclass
class FlightRecord:
    """What the scripted station saw, as a GCS would (fly()'s FlightLog)."""

    reached: list[tuple[int, float]] = field(default_factory=list)  # (seq, sim s)
    results: list[tuple[float, str, str]] = field(default_factory=list)  # (sim s, step, MAV_RESULT / mission result)
    texts: list[tuple[float, str]] = field(default_factory=list)
    mass: list[tuple[float, float]] = field(default_factory=list)
    # NAMED_VALUE_FLOAT MASS_SEG / MASS_STD: the mass since the last payload event, its std
    mass_segment: list[tuple[float, str, float]] = field(default_factory=list)
    gps_raw: tuple[int, int] | None = None  # the last GPS_RAW_INT's (fix_type, satellites)
    landed_disarmed_s: float | None = None
    armed_seen: bool = False


class ScriptedGround:
    """Feeds a script to a ground link; call ``before_step(link, now_us)`` before each vehicle
    tick and ``observe(pairs, now_us)`` with what the link sent (optional)."""

    def __init__(self, steps: list[Step], system_id: int = 1, log=None) -> None:
        self.steps = list(steps)
        self.next = 0
        self.target = system_id
        self.codec = Codec(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self.log = log or (lambda msg: None)
        self.record = FlightRecord()
        self.delay_s = 0.0  # what the waits have delayed the schedule by
        self._waiting_since_s: float | None = None

    @property
    def done(self) -> bool:
        return self.next >= len(self.steps)

    def reset(self) -> None:
        """From the first step again: a restarted sim is a new flight from the ground, and
        the script flies it as it flew the first (what it did before stays in ``record``)."""
        self.next, self.delay_s, self._waiting_since_s = 0, 0.0, None

    def before_step(self, link, now_us: int, wall_s: float | None = None) -> None:
        """Deliver every step due at sim time now_us (us)."""
        t_s = now_us * 1e-6
        while self.next < len(self.steps) and self.steps[self.next].t_s + self.delay_s <= t_s + 1e-9:
            step = self.steps[self.next]
            if step.wait == "armable" and not link.telemetry.armable():
                if self._waiting_since_s is None:
                    self._waiting_since_s = t_s
                    self.log(f"fcu: script t = {t_s:.3f} s: {step.do} waits until the vehicle is armable")
                if t_s - self._waiting_since_s < WAIT_MAX_S:
                    return
            if self._waiting_since_s is not None:
                self.delay_s += t_s - self._waiting_since_s
                self._waiting_since_s = None
            self.next += 1
            if step.do == "upload":
                result = self._upload(link, step, now_us, wall_s)
            elif step.do == "param":
                result = self._param(link, step, now_us, wall_s)
            else:
                result = self._command(link, step, now_us, wall_s)
            self.record.results.append((t_s, step.do, result))
            self.log(f"fcu: script t = {t_s:.3f} s: {step.do}: {result}")

    def _send(self, link, msg, now_us: int, wall_s: float | None) -> list:
        # answered, but not a telemetry peer: over a socket it reaches the station as its output
        replies = link.datagram_received(msg.pack(self.codec.mav), ADDR, now_us, wall_s, peer=False)
        return [m for data, addr in replies if addr == ADDR for m in self.codec.decode(data)]

    def _command(self, link, step: Step, now_us: int, wall_s: float | None) -> str:
        nan = math.nan
        if step.do in ("arm", "disarm"):
            cmd, p = M.MAV_CMD_COMPONENT_ARM_DISARM, [1.0 if step.do == "arm" else 0.0] + [0.0] * 6
        elif step.do == "takeoff":
            # param7 AMSL: the vehicle's home (HOME_POSITION's altitude, as QGroundControl
            # adds its relative takeoff altitude to), not the configured one: on a GPS home
            # is where the receiver put the vehicle, metres off the configured altitude
            alt = nan if step.alt_m is None else link.telemetry.home()[0][2] + step.alt_m
            cmd, p = M.MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, nan, nan, nan, alt]
        elif step.do == "land":
            cmd, p = M.MAV_CMD_NAV_LAND, [0.0, 0.0, 0.0, nan, nan, nan, nan]
        elif step.do == "rtl":
            cmd, p = M.MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0] * 7
        elif step.do == "mission_start":
            cmd, p = M.MAV_CMD_MISSION_START, [0.0] * 7
        elif step.do == "gripper":
            cmd, p = M.MAV_CMD_DO_GRIPPER, [1.0, 1.0 if step.grab else 0.0] + [0.0] * 5
        elif step.do == "sysid":
            bits = sum(SYSID_AXES[a] for a in step.axes)
            cmd, p = M.MAV_CMD_DO_AUTOTUNE_ENABLE, [1.0 if step.enable else 0.0, float(bits)] + [0.0] * 5
        else:  # hold and mode: DO_SET_MODE in PX4's custom-mode encoding
            main, sub = PX4_MODE[step.mode or "HOLD"]
            cmd, p = M.MAV_CMD_DO_SET_MODE, [float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)] + [0.0] * 4
        msg = self.codec.mav.command_long_encode(self.target, 1, cmd, 0, *p)
        result = "NO_ACK"
        for m in self._send(link, msg, now_us, wall_s):
            if m.get_type() == "COMMAND_ACK" and m.command == cmd:
                result = M.enums["MAV_RESULT"][m.result].name
            elif m.get_type() == "STATUSTEXT":  # the why of a refusal comes with its ACK
                self.record.texts.append((now_us * 1e-6, m.text))
        return result

    def _param(self, link, step: Step, now_us: int, wall_s: float | None) -> str:
        """PARAM_SET: "ACCEPTED" if the PARAM_VALUE that answers carries the value, else
        "REFUSED" (the link kept the old value and said why in a STATUSTEXT)."""
        msg = self.codec.mav.param_set_encode(self.target, 1, step.name.encode(), step.value,
                                              M.MAV_PARAM_TYPE_REAL32)
        for m in self._send(link, msg, now_us, wall_s):
            if m.get_type() == "PARAM_VALUE" and m.param_id == step.name:
                return "ACCEPTED" if math.isclose(m.param_value, step.value, rel_tol=1e-6) else "REFUSED"
        return "NO_REPLY"

    def _upload(self, link, step: Step, now_us: int, wall_s: float | None) -> str:
        mav, items = self.codec.mav, step.mission
        replies = self._send(link, mav.mission_count_encode(self.target, 1, len(items), 0), now_us, wall_s)
        for _ in range(len(items) + 2):
            nxt = None
            for m in replies:
                kind = m.get_type()
                if kind == "MISSION_ACK":
                    return M.enums["MAV_MISSION_RESULT"][m.type].name
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and 0 <= m.seq < len(items):
                    nxt = m.seq
            if nxt is None:
                return "NO_REPLY"
            it = items[nxt]
            msg = mav.mission_item_int_encode(self.target, 1, nxt, it.frame, it.command, 0, it.autocontinue,
                                              *it.params, it.lat_e7, it.lon_e7, it.alt_m, 0)
            replies = self._send(link, msg, now_us, wall_s)
        return "NO_ACK"

    def observe(self, pairs, now_us: int) -> None:
        """What the link sent to the station: mission progress, texts, m_hat, arming."""
        rec, t_s = self.record, now_us * 1e-6
        for data, addr in pairs:
            if addr != ADDR:
                continue
            for m in self.codec.decode(data):
                kind = m.get_type()
                if kind == "MISSION_ITEM_REACHED":
                    rec.reached.append((m.seq, t_s))
                elif kind == "STATUSTEXT":
                    rec.texts.append((t_s, m.text))
                elif kind == "NAMED_VALUE_FLOAT" and m.name == "MASS_EST":
                    rec.mass.append((t_s, m.value))
                elif kind == "NAMED_VALUE_FLOAT" and m.name in ("MASS_SEG", "MASS_STD"):
                    rec.mass_segment.append((t_s, m.name, m.value))
                elif kind == "GPS_RAW_INT":
                    rec.gps_raw = (m.fix_type, m.satellites_visible)
                elif kind == "HEARTBEAT":
                    armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                    rec.armed_seen |= armed
                    if rec.armed_seen and not armed and rec.landed_disarmed_s is None:
                        rec.landed_disarmed_s = t_s
