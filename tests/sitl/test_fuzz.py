"""Fuzzing (issue 6, part 1): hostile datagrams on every UDP port of the fcu and the sim.

In process, the sans-I/O cores take hypothesis-generated datagrams: nothing escapes, nothing
hostile moves the clock, the flight core or its config, and every refusal is counted. Then a
flying fcu + sim pair takes the same on its three sockets (the fcu's sim and ground ports,
the sim's own socket), a bounded random-bytes run and a flood of 10k packets/s for 2 s to
each: both keep flying, the trajectory equals the quantised in-process run bit for bit, and
the rejected counters of the stop lines went up. Hypothesis runs derandomized (a fixed
seed), with bounded examples and no deadline.
"""

from __future__ import annotations

import dataclasses
import math
import os
import random
import re
import signal
import socket
import time

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.strategies import SearchStrategy  # noqa: E402
from pymavlink.dialects.v10 import common as mavlink1  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from contract.codec import FCU_COMPONENT_ID, SIM_COMPONENT_ID, Codec  # noqa: E402
from contract.csvlog import read_rows  # noqa: E402
from contract.frames import VehicleState  # noqa: E402
from contract.urls import GCS_PORT_LINE
from fcu.autopilot import Autopilot  # noqa: E402
from fcu.flight import FCU_COLUMNS, FlightCore  # noqa: E402
from fcu.links.lockstep_client import LockstepClient  # noqa: E402
from fcu.params import BY_ID  # noqa: E402
from gcs_tools.inproc_runner import run_inproc, scenario_config  # noqa: E402
from sim.lockstep_server import LockstepServer  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402
from sim.simulation import SIM_COLUMNS, Simulation  # noqa: E402

from .conftest import scenario_file, start_fcu  # noqa: E402

M = mavlink2


def fuzz(max_examples: int):
    return settings(max_examples=max_examples, derandomize=True, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))


# --- hostile datagrams ----------------------------------------------------------------------
NAN, INF = math.nan, math.inf
F32_MAX = 3.4028234663852886e38
HOSTILE_FLOATS = st.sampled_from([NAN, INF, -INF, 1e30, -1e30, F32_MAX, -F32_MAX, -1.0, 0.0]) | st.floats(width=32)
_INT = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
        "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
        "int64_t": (-2**63, 2**63 - 1)}
# who a frame says it is from: a GCS, the fcu (1/1), the sim (1/200), other systems
SENDERS = st.sampled_from([(255, 190), (1, FCU_COMPONENT_ID), (1, SIM_COMPONENT_ID), (2, SIM_COMPONENT_ID),
                           (0, 0)]) | st.tuples(st.integers(0, 255), st.integers(0, 255))
TARGETS = st.sampled_from([0, 1, 2, 255])


def _field(ftype: str, n: int) -> SearchStrategy:
    if ftype == "char":  # char[n]: n bytes, no terminator needed (or given)
        return st.binary(min_size=max(n, 1), max_size=max(n, 1))
    if ftype == "float":
        base = HOSTILE_FLOATS
    elif ftype == "double":
        base = st.floats()
    else:
        lo, hi = _INT[ftype]
        base = st.sampled_from([lo, hi, 0, 1]) | st.integers(lo, hi)
    return st.lists(base, min_size=n, max_size=n) if n else base


def message_of(cls, **fixed) -> SearchStrategy:
    """Any instance of a pymavlink message class: every field from its wire type (floats
    hostile: NaN, +-inf, 1e30, float32 extremes), or as given (a value or a strategy)."""
    fields = {}
    for i, (name, ftype) in enumerate(zip(cls.fieldnames, cls.fieldtypes, strict=True)):
        v = fixed.get(name)
        if v is None:
            fields[name] = _field(ftype, cls.array_lengths[cls.orders[i]])
        else:
            fields[name] = v if isinstance(v, SearchStrategy) else st.just(v)
    return st.fixed_dictionaries(fields).map(lambda kw: cls(**kw))


def pack(msg, sender: tuple[int, int], v1: bool = False) -> bytes:
    dialect = mavlink1 if v1 else mavlink2
    return msg.pack(dialect.MAVLink(None, srcSystem=sender[0], srcComponent=sender[1]))


def _classes(dialect, exclude=()):
    return sorted({c for c in dialect.mavlink_map.values() if c.msgname not in exclude}, key=lambda c: c.id)


@st.composite
def any_v2_message(draw, exclude=("ODOMETRY",)) -> bytes:
    """A valid MAVLink 2 frame of any message in the common dialect, fields hostile."""
    cls = draw(st.sampled_from(_classes(mavlink2, exclude)))
    return pack(draw(message_of(cls)), draw(SENDERS))


@st.composite
def any_v1_message(draw) -> bytes:
    cls = draw(st.sampled_from(_classes(mavlink1)))
    return pack(draw(message_of(cls)), draw(SENDERS), v1=True)


@st.composite
def unknown_id(draw) -> bytes:
    """A MAVLink 2 frame with a message id nobody defines (its CRC cannot be right either)."""
    msgid = draw(st.integers(0, 2**24 - 1).filter(lambda i: i not in mavlink2.mavlink_map))
    payload = draw(st.binary(max_size=255))
    return (bytes([0xFD, len(payload), 0, 0, draw(st.integers(0, 255)), 255, 190]) + msgid.to_bytes(3, "little")
            + payload + draw(st.binary(min_size=2, max_size=2)))


def _odometry_fields(t_usec: int = 0) -> dict:
    return dict(time_usec=t_usec, frame_id=M.MAV_FRAME_LOCAL_NED, child_frame_id=M.MAV_FRAME_BODY_FRD,
                x=0.0, y=0.0, z=-1.0, q=[1.0, 0.0, 0.0, 0.0], vx=0.0, vy=0.0, vz=0.0, rollspeed=0.0,
                pitchspeed=0.0, yawspeed=0.0, pose_covariance=[NAN] * 21, velocity_covariance=[NAN] * 21,
                reset_counter=7, estimator_type=M.MAV_ESTIMATOR_TYPE_MOCAP, quality=100)


def valid_odometry(t_usec: int, reset_counter: int = 7) -> bytes:
    f = _odometry_fields(t_usec)
    f["reset_counter"] = reset_counter
    return pack(M.MAVLink_odometry_message(**f), (1, SIM_COMPONENT_ID))


@st.composite
def hostile_odometry(draw) -> bytes:
    """ODOMETRY as the sim sends it, with at least one thing the fcu must refuse."""
    f = _odometry_fields(draw(st.sampled_from([0, 1000, 2000, 10**9]) | st.integers(0, 2**64 - 1)))
    f["reset_counter"] = draw(st.integers(0, 255))
    sender = (1, SIM_COMPONENT_ID)
    scalars = ["x", "y", "z", "vx", "vy", "vz", "rollspeed", "pitchspeed", "yawspeed"]
    for how in draw(st.lists(st.sampled_from(["nonfinite", "huge", "quaternion", "frame", "source"]),
                             min_size=1, max_size=3, unique=True)):
        if how == "nonfinite":
            value = draw(st.sampled_from([NAN, INF, -INF]))
            if draw(st.booleans()):
                f[draw(st.sampled_from(scalars))] = value
            else:
                f["q"] = list(f["q"])
                f["q"][draw(st.integers(0, 3))] = value
        elif how == "huge":
            f[draw(st.sampled_from(scalars))] = draw(st.sampled_from([1e30, -1e30, F32_MAX, 1e6, -2e5]))
        elif how == "quaternion":
            scale = draw(st.sampled_from([0.0, 0.5, 0.98, 1.01, 2.0, 1e30]))
            f["q"] = [scale * c for c in draw(st.sampled_from([[1.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.5, 0.5]]))]
        elif how == "frame":
            f["frame_id"] = draw(st.integers(0, 255).filter(lambda v: v != M.MAV_FRAME_LOCAL_NED))
            f["child_frame_id"] = draw(st.integers(0, 255))
        else:
            sender = draw(st.tuples(st.integers(0, 255), st.integers(0, 255)).filter(lambda s: s != (1, SIM_COMPONENT_ID)))
    return pack(M.MAVLink_odometry_message(**f), sender)


def valid_reply(t_usec: int, motors=(5.7, 5.7, 5.7, 5.7)) -> bytes:
    return Codec(1, FCU_COMPONENT_ID).encode_actuators(t_usec, motors)


def odometry_with(sender=(1, SIM_COMPONENT_ID), **changes) -> bytes:
    f = _odometry_fields(1000)
    f.update(changes)
    return pack(M.MAVLink_odometry_message(**f), sender)


def reply_with(sender=(1, FCU_COMPONENT_ID), v1=False, time_usec=0, flags=1, motors=(5.7,) * 4) -> bytes:
    cls = (mavlink1 if v1 else mavlink2).MAVLink_hil_actuator_controls_message
    return pack(cls(time_usec, [*motors] + [0.0] * 12, 0, flags), sender, v1=v1)


# One of each refusal, always tried on top of what hypothesis draws.
HOSTILE_ODOMETRY_CASES = [
    odometry_with(q=[0.0, 0.0, 0.0, 0.0]), odometry_with(q=[0.5, 0.5, 0.5, 0.4]), odometry_with(vx=1e30),
    odometry_with(x=-2e5), odometry_with(yawspeed=5e3), odometry_with(z=NAN), odometry_with(q=[INF, 0, 0, 0]),
    odometry_with(frame_id=M.MAV_FRAME_LOCAL_FRD), odometry_with(child_frame_id=M.MAV_FRAME_LOCAL_NED),
    odometry_with(sender=(2, SIM_COMPONENT_ID)), odometry_with(sender=(1, 1)), b"",
]
HOSTILE_REPLY_CASES = [
    reply_with(v1=True), reply_with(sender=(2, FCU_COMPONENT_ID)), reply_with(sender=(1, 2)),
    reply_with(motors=(NAN, 5.7, 5.7, 5.7)), reply_with(motors=(5.7, 5.7, 5.7, -INF)), reply_with(time_usec=1000),
    reply_with(flags=0), pack(M.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3), (1, FCU_COMPONENT_ID)), b"",
]


def examples(cases):
    def decorate(test):
        for data in cases:
            test = example(data=data)(test)
        return test

    return decorate


@st.composite
def hostile_reply(draw, t_usec: int = 0) -> tuple[str, bytes]:
    """HIL_ACTUATOR_CONTROLS for the step the sim waits on, as the fcu sends it, with at least
    one thing the sim must refuse; with what the sim must count it as."""
    controls = [5.7] * 4 + [0.0] * 12
    time_usec, flags, sender, v1 = t_usec, 1, (1, FCU_COMPONENT_ID), False
    hows = draw(st.lists(st.sampled_from(["nonfinite", "source", "mavlink1", "time", "flags"]), min_size=1,
                         max_size=3, unique=True))
    for how in hows:
        if how == "nonfinite":
            controls[draw(st.integers(0, 3))] = draw(st.sampled_from([NAN, INF, -INF]))
        elif how == "source":
            sender = draw(st.tuples(st.integers(0, 255), st.integers(0, 255)).filter(lambda s: s != (1, FCU_COMPONENT_ID)))
        elif how == "mavlink1":
            v1 = True
        elif how == "time":
            time_usec = draw(st.integers(0, 2**64 - 1).filter(lambda t: t != t_usec))
        else:
            flags = draw(st.integers(0, 2**64 - 1).filter(lambda f: not f & 1))
    cls = (mavlink1 if v1 else mavlink2).MAVLink_hil_actuator_controls_message
    kind = "rejected" if {"nonfinite", "source", "mavlink1"} & set(hows) else "dropped"
    return kind, pack(cls(time_usec, controls, 0, flags), sender, v1=v1)


def mangled(frames: SearchStrategy) -> SearchStrategy:
    """Valid frames truncated, bit-flipped (up to 3 bits: CRC-16 catches them all), with a
    bad CRC, or with junk inside; then with junk around them."""

    @st.composite
    def mangle(draw) -> bytes:
        frame = bytearray(draw(frames))
        how = draw(st.sampled_from(["truncate", "flip", "crc", "insert"]))
        if how == "truncate":
            frame = frame[: draw(st.integers(1, len(frame) - 1))]
        elif how == "flip":
            for i in draw(st.lists(st.integers(1, len(frame) - 1), min_size=1, max_size=3, unique=True)):
                frame[i] ^= 1 << draw(st.integers(0, 7))
        elif how == "crc":
            frame[-1] ^= draw(st.integers(1, 255))
        else:
            i = draw(st.integers(10, len(frame) - 2))
            frame[i:i] = draw(st.binary(min_size=1, max_size=8))
        if draw(st.booleans()):
            return draw(st.binary(max_size=20).filter(lambda b: b"\xfd" not in b and b"\xfe" not in b)) + bytes(frame)
        return bytes(frame)

    return mangle()


GARBAGE = st.one_of(
    st.binary(max_size=600),  # random bytes, empty included
    st.binary(max_size=300).map(lambda b: b"\xfd" + b),  # a MAVLink 2 start, then noise
    st.binary(max_size=300).map(lambda b: b"\xfe" + b),  # a MAVLink 1 start, then noise
    unknown_id(),
    mangled(st.sampled_from([valid_odometry(0), valid_odometry(5000), valid_reply(0), valid_reply(5000)])),
    mangled(any_v2_message()),
)


@st.composite
def hostile_ground_message(draw) -> bytes:
    """What a ground station could send, with hostile fields or for someone else; never a
    valid command that changes the flight (a PARAM_SET that would apply is for another system)."""
    gcs = draw(SENDERS)
    kind = draw(st.sampled_from(["command_long", "command_int", "param_set", "param_read", "setpoint",
                                 "mission_count", "mission_item", "ftp"]))
    commands = st.sampled_from([M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE,
                                M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_PREFLIGHT_STORAGE,
                                M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
                                M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_MISSION_START, M.MAV_CMD_DO_REPOSITION,
                                M.MAV_CMD_DO_SET_MISSION_CURRENT, M.MAV_CMD_DO_GRIPPER]) | st.integers(0, 65535)
    if kind == "command_long":
        msg = draw(message_of(M.MAVLink_command_long_message, command=commands, target_system=TARGETS,
                              target_component=TARGETS))
    elif kind == "command_int":
        msg = draw(message_of(M.MAVLink_command_int_message, command=commands, target_system=TARGETS,
                              target_component=TARGETS))
    elif kind == "param_set":
        spec = BY_ID[draw(st.sampled_from(sorted(BY_ID)))]
        how = draw(st.sampled_from(["hostile value", "for someone else", "unterminated id"]))
        ts, tc = draw(TARGETS), draw(TARGETS)
        pid, value = spec.id.encode(), draw(st.sampled_from([NAN, INF, -INF, 1e30, -1e30, F32_MAX]))
        if how == "for someone else":
            value = (spec.lo + spec.hi) / 2
            ts, tc = draw(st.sampled_from([(2, 1), (1, 2), (255, 0), (7, 190)]))
        elif how == "unterminated id":
            pid = draw(st.text("ABCDEFGHIJKLMNOPQRSTUVWXYZ_0123456789", min_size=16, max_size=16)).encode()
            value = draw(HOSTILE_FLOATS)
            if pid.decode() in BY_ID:
                pid = b"Z" * 16
        msg = M.MAVLink_param_set_message(ts, tc, pid, value, draw(st.integers(0, 255)))
    elif kind == "param_read":
        msg = draw(message_of(M.MAVLink_param_request_read_message, target_system=TARGETS,
                              target_component=TARGETS, param_index=st.sampled_from([-1, -32768, 32767, 9999])))
    elif kind == "setpoint":
        msg = draw(message_of(M.MAVLink_set_position_target_local_ned_message, target_system=TARGETS,
                              target_component=TARGETS))
    elif kind == "mission_count":  # a "negative" count is 65535 on the wire
        msg = draw(message_of(M.MAVLink_mission_count_message, target_system=TARGETS, target_component=TARGETS,
                              count=st.sampled_from([65535, 65534, 501, 0, 1, 3])))
    elif kind == "mission_item":  # seq far beyond any count
        msg = draw(message_of(M.MAVLink_mission_item_int_message, target_system=TARGETS, target_component=TARGETS,
                              seq=st.sampled_from([65535, 500, 7]) | st.integers(0, 65535)))
    else:
        msg = draw(message_of(M.MAVLink_file_transfer_protocol_message, target_system=TARGETS))
    return pack(msg, gcs)


@st.composite
def several(draw, one: SearchStrategy) -> bytes:
    return b"".join(draw(st.lists(one, min_size=2, max_size=5)))


HOSTILE = st.one_of(GARBAGE, any_v1_message(), any_v2_message(), hostile_ground_message(), hostile_odometry(),
                    hostile_reply().map(lambda kd: kd[1]))
HOSTILE_ANY = st.one_of(HOSTILE, several(HOSTILE))


# --- the sans-I/O cores in process --------------------------------------------------------------
@fuzz(200)
@given(data=st.one_of(unknown_id(), GARBAGE))
def test_the_codec_counts_every_undecodable_frame_and_unknown_message_id(data):
    codec = Codec(1, 1)
    msgs = codec.decode(data)
    assert codec.rejected >= 1 or msgs
    assert all(m.get_type() != "BAD_DATA" and not m.get_type().startswith("UNKNOWN") for m in msgs)
    if data[:1] == b"\xfd" and len(data) > 10 and int.from_bytes(data[7:10], "little") not in mavlink2.mavlink_map:
        assert msgs == [] and codec.rejected >= 1  # an id nobody defines: not a message


def _practical():
    cfg, ref = scenario_config(load_scenario("practical"))
    return cfg, ref


def _reply_time(reply: bytes) -> int:
    return Codec(1, 200).decode(reply)[0].time_usec


@fuzz(400)
@examples(HOSTILE_ODOMETRY_CASES)
@given(data=st.one_of(HOSTILE_ANY, hostile_odometry(), several(hostile_odometry())))
def test_the_fcu_lockstep_client_refuses_and_counts_every_hostile_datagram(data):
    # GIVEN a client that has flown step 0 of a sim
    cfg, ref = _practical()
    client = LockstepClient(Autopilot(FlightCore(cfg), ref), Codec(1, 1))
    assert _reply_time(client.datagram_received(valid_odometry(0))[0]) == 0
    rejected = client.stats.rejected + client.codec.rejected
    # WHEN a hostile datagram comes
    replies = client.datagram_received(data)
    # THEN no reply, no step, no restart, and it is counted
    assert replies == []
    assert (client.stats.steps, client.stats.restarts, client.last_time_usec, client.reset_counter) == (1, 0, 0, 7)
    assert client.stats.rejected + client.codec.rejected > rejected
    # ... and the next step is the one an undisturbed core takes, bit for bit
    clean = LockstepClient(Autopilot(FlightCore(cfg), ref), Codec(1, 1))
    clean.datagram_received(valid_odometry(0))
    assert client.datagram_received(valid_odometry(1000)) == clean.datagram_received(valid_odometry(1000))


def _server():
    sc = dataclasses.replace(load_scenario("practical"), duration_s=0.01, fitness_window_s=(0.0, 0.01))
    cfg, _ = scenario_config(sc)
    return LockstepServer(Simulation(sc, cfg.inner_period_us), Codec(1, 200), reset_counter=3, resend_s=0.01)


@fuzz(400)
@examples(HOSTILE_REPLY_CASES)
@given(data=st.one_of(hostile_reply().map(lambda kd: kd[1]), HOSTILE_ANY, several(hostile_reply().map(lambda kd: kd[1]))))
def test_the_sim_lockstep_server_never_advances_on_a_hostile_reply(data):
    # GIVEN a sim waiting for the reply to step 0
    server = _server()
    assert len(server.poll(0.0)) == 1 and server.waiting_for_reply
    counted = server.stats.rejected + server.stats.replies_dropped + server.codec.rejected
    # WHEN a hostile datagram comes from the fcu's address
    server.datagram_received(data, 0.001)
    # THEN the sim still waits on step 0, and counted it
    assert server.sim.step_index == 0 and server.waiting_for_reply and server.failure is None
    assert server.stats.rejected + server.stats.replies_dropped + server.codec.rejected > counted
    # ... and the fcu's real reply moves it one step
    server.datagram_received(valid_reply(0), 0.002)
    assert server.sim.step_index == 1


def _pack_gcs(msg) -> bytes:
    return pack(msg, (255, 190))


def _ground_link(kind: str):
    """A ground link in process; a vehicle's has a one-waypoint mission uploaded."""
    from fcu.links.ground import GroundLink, VehicleLink
    from fcu.vehicle import Commander

    cfg, ref = _practical()
    core = FlightCore(cfg)
    hover = VehicleState((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    core.step(hover, 0, ref)
    log: list[str] = []
    if kind == "vehicle":
        commander = Commander(log=log.append)
        commander.update(hover, 0.0)
        link = VehicleLink(core, Codec(1, 1), commander=commander, log=log.append)
        link.datagram_received(_pack_gcs(M.MAVLink_mission_count_message(1, 1, 1, 0)), ("127.0.0.1", 1), 0)
        link.datagram_received(_pack_gcs(WAYPOINT), ("127.0.0.1", 1), 0)
        assert len(commander.mission) == 1
        return link, log
    return GroundLink(core, Codec(1, 1), log=log.append), log


WAYPOINT = M.MAVLink_mission_item_int_message(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 0, 1, 0, 0, 0,
                                              NAN, 473977420, 85455940, 3.0, 0)
_HANDLER_ERROR = re.compile(r"fcu: ground link: \w+ from .* rejected: ")


@fuzz(500)
@given(data=HOSTILE_ANY)
def test_the_ground_link_of_a_scenario_flight_is_not_moved_by_hostile_messages(data):
    # GIVEN the ground link of an fcu flying the scenario's reference (no Commander)
    link, log = _ground_link("ground")
    config = link.core.config
    # WHEN a hostile datagram comes (replies and telemetry polled as the service does)
    link.datagram_received(data, ("127.0.0.1", 40000), 1000)
    link.poll(2000)
    # THEN the flight config is the same, and no handler broke on it
    assert link.core.config == config
    assert not [ln for ln in log if _HANDLER_ERROR.search(ln)]


@fuzz(300)
@given(data=st.one_of(GARBAGE, hostile_ground_message()))
def test_the_ground_link_counts_undecodable_frames_and_frames_for_someone_else(data):
    link, _ = _ground_link("ground")
    msgs = Codec(1, 1).decode(data)
    before = link.stats.rejected + link.codec.rejected
    link.datagram_received(data, ("127.0.0.1", 40000), 1000)

    def for_someone_else(m) -> bool:  # a message the link handles, addressed elsewhere
        handled = hasattr(link, f"handle_{m.get_type().lower()}") and m.get_type() != "FILE_TRANSFER_PROTOCOL"
        echo = (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)
        return handled and not echo and not (m.target_system in (0, 1) and m.target_component in (0, 1))

    if not msgs or any(for_someone_else(m) for m in msgs):
        assert link.stats.rejected + link.codec.rejected > before


@fuzz(300)
@given(datagrams=st.lists(st.one_of(hostile_ground_message(), GARBAGE, any_v2_message()), min_size=1, max_size=8))
def test_a_vehicle_link_takes_a_mission_only_with_an_accepted_ack(datagrams):
    # GIVEN the ground link of a vehicle flown from the ground, on the ground, a mission stored
    link, log = _ground_link("vehicle")
    parser = Codec(255, 190)
    for k, data in enumerate(datagrams):
        before = list(link.commander.mission)
        # WHEN hostile mission, command and parameter traffic comes
        out = link.datagram_received(data, ("127.0.0.1", 40000), 1000 * (k + 1))
        link.poll(1000 * (k + 1) + 500)
        acks = [m for b, _ in out for m in parser.decode(b) if m.get_type() == "MISSION_ACK"]
        # THEN the mission changes only with a MISSION_ACK ACCEPTED, and no handler broke
        if link.commander.mission != before:
            assert any(a.type == M.MAV_MISSION_ACCEPTED for a in acks), acks
    assert not [ln for ln in log if _HANDLER_ERROR.search(ln)]


def test_a_vehicle_link_refuses_a_hostile_mission_upload():
    link, _ = _ground_link("vehicle")
    stored = list(link.commander.mission)
    parser = Codec(255, 190)

    def send(msg):
        out = link.datagram_received(_pack_gcs(msg), ("127.0.0.1", 40000), 1000)
        return [m for b, _ in out for m in parser.decode(b)]

    def acks(msgs):
        return [m.type for m in msgs if m.get_type() == "MISSION_ACK"]

    # a "negative" count (65535 on the wire): no space, nothing asked for
    assert acks(send(M.MAVLink_mission_count_message(1, 1, 65535, 0))) == [M.MAV_MISSION_NO_SPACE]
    # an item beyond the announced count: the upload ends, the stored mission stays
    got = send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    assert [m.seq for m in got if m.get_type() == "MISSION_REQUEST_INT"] == [0]
    item = M.MAVLink_mission_item_int_message(*(getattr(WAYPOINT, f) for f in WAYPOINT.fieldnames))
    item.seq = 7
    assert acks(send(item)) == [M.MAV_MISSION_INVALID_SEQUENCE]
    # an item with a NaN altitude: refused
    send(M.MAVLink_mission_count_message(1, 1, 1, 0))
    item.seq, item.z = 0, NAN
    assert acks(send(item)) not in ([], [M.MAV_MISSION_ACCEPTED])
    # for another system: not answered, counted
    rejected = link.stats.rejected
    assert send(M.MAVLink_mission_count_message(7, 1, 1, 0)) == []
    assert link.stats.rejected == rejected + 1
    assert link.commander.mission == stored


# --- real processes ---------------------------------------------------------------------------
GCS_LINE = GCS_PORT_LINE
SIM_SOCKET = re.compile(r"sim: lockstep socket on udp:127\.0\.0\.1:(\d+)")
FCU_STOP = re.compile(r"fcu: stopped: (\d+) steps to t = ([\d.]+) s .*?, (\d+) stale dropped, (\d+) rejected, "
                      r"(\d+) from other addresses, (\d+) sim restarts, (\d+) handler errors.*ground link: .* "
                      r"(\d+) rejected, (\d+) handler errors")
SIM_STOP = re.compile(r"sim: (.*?): (\d+) steps, .* (\d+) rejected, (\d+) from other addresses, (\d+) handler errors")


def _send(sock: socket.socket, data: bytes, port: int) -> None:
    try:
        sock.sendto(data, ("127.0.0.1", port))
    except OSError:  # a full send buffer, or ICMP from a socket gone: the flood goes on
        pass


def _reference(scenario_path: str, n_rows: int):
    """The quantised in-process run of the first n_rows control periods."""
    sc = load_scenario(scenario_path)
    cfg, ref = scenario_config(sc)
    d = (n_rows - 1) * cfg.inner_period_us * 1e-6
    sc = dataclasses.replace(sc, duration_s=d, fitness_window_s=(0.0, d))
    return run_inproc(sc, cfg, ref, quantise=True).cols


def _plausible_odometry(k: int) -> bytes:
    """A well-formed ODOMETRY as the sim sends it, from the sim's system and component, far
    ahead in time (and now and then with another reset_counter): what a third party could
    inject into the fcu's lockstep if it listened to anyone."""
    from contract.frames import Odometry

    odo = Odometry(10**9 + k * 1000, (0.0, 0.0, -5.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    return Codec(1, SIM_COMPONENT_ID).encode_odometry(odo, 7 if k % 3 else 8)


def _plausible_replies(t_connected: float, k: int) -> bytes:
    """A reply, as the fcu would send it, for a step near the one the sim (at real time) is
    on: what a third party could inject into the lockstep if the sim listened to anyone."""
    t_us = max(0, round((time.monotonic() - t_connected) * 1e3) + 20 - k % 60) * 1000
    return valid_reply(t_us, (0.0, 0.0, 0.0, 0.0))


def test_fuzzing_every_port_of_a_flying_pair_changes_nothing(tmp_path, procs):
    # GIVEN an fcu and a sim flying the practical scenario at real time, both logging
    path = scenario_file(tmp_path, "practical", 60.0)
    fcu_log, sim_log = tmp_path / "fcu.csv", tmp_path / "sim.csv"
    fcu, fcu_sim_port = start_fcu(procs, path, "--log", str(fcu_log))
    m = fcu.wait_line(GCS_LINE, 10.0)
    assert m, fcu.lines
    ground_port = int(m.group(2))
    sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{fcu_sim_port}", "--speed", "1",
                "--log", str(sim_log), "--no-zenoh", "--reset-counter", "9")
    m = sim.wait_line(SIM_SOCKET, 20.0)
    assert m, sim.lines
    ports = (fcu_sim_port, ground_port, int(m.group(1)))
    assert fcu.wait_line(re.compile("sim connected"), 20.0), fcu.lines
    t_connected = time.monotonic()
    corpus: list[bytes] = []

    def alive() -> bool:
        return fcu.proc.poll() is None and sim.proc.poll() is None

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))

        # WHEN every port gets hypothesis' hostile datagrams ...
        @fuzz(250)
        @given(data=HOSTILE_ANY)
        def each(data):
            corpus.append(data)
            for port in ports:
                _send(s, data, port)
            assert alive()

        each()
        # ... a bounded run of random bytes ...
        rng = random.Random(6)
        for _ in range(3000):
            data = rng.randbytes(rng.randrange(0, 400))
            for port in ports:
                _send(s, data, port)
        assert alive()
        # ... and a flood of 10k packets/s for 2 s to each port (plausible replies among them)
        n, rate_hz = 20_000, 10_000.0
        t0 = time.monotonic()
        for i in range(n):
            data = corpus[i % len(corpus)]
            _send(s, _plausible_odometry(i) if i % 4 == 1 else data, ports[0])
            _send(s, data, ports[1])
            _send(s, _plausible_replies(t_connected, i) if i % 2 else data, ports[2])
            if i % 100 == 99:
                delay = t0 + (i + 1) / rate_hz - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
        flood_s = time.monotonic() - t0
        assert alive()
    time.sleep(1.0)  # a stretch undisturbed
    assert alive(), (fcu.lines[-5:], sim.lines[-5:])
    sim.proc.send_signal(signal.SIGINT)
    sim.wait(30)
    fcu.stop()
    # THEN both stopped cleanly, no handler broke, the refusals were counted ...
    assert sim.proc.returncode == 0, sim.lines[-5:]
    fm = FCU_STOP.search(fcu.lines[-1])
    sm = SIM_STOP.search(sim.lines[-1])
    assert fm and sm, (fcu.lines[-1], sim.lines[-1])
    print(f"flood: {n} x 3 datagrams in {flood_s:.2f} s", fcu.lines[-1], sim.lines[-1], sep="\n")
    steps, _, stale, rejected, foreign, restarts, errors, ground_rejected, ground_errors = (
        int(float(g)) for g in fm.groups())
    assert (stale, restarts, errors, ground_errors) == (0, 0, 0, 0), fcu.lines[-1]
    assert "UNKNOWN" not in fcu.lines[-1]  # message ids nobody defines are refused, not tallied
    # the fcu's sim port hears only the sim's address: the rest is dropped unread and counted
    assert foreign > 1000 and ground_rejected > 1000, fcu.lines[-1]
    assert int(sm.group(4)) > 10_000 and int(sm.group(5)) == 0, sim.lines[-1]
    # ... and the trajectory is the undisturbed one, bit for bit (sim state and fcu outputs)
    sim_header, sim_rows = read_rows(str(sim_log))
    fcu_header, fcu_rows = read_rows(str(fcu_log))
    assert len(sim_rows) > 1000 and steps == len(fcu_rows) >= len(sim_rows) - 1
    ref = _reference(path, len(sim_rows))
    for name, col in zip(sim_header, np.array(sim_rows).T, strict=True):
        assert np.array_equal(col, ref[name], equal_nan=True), name
    for name, col in zip(fcu_header, np.array(fcu_rows).T, strict=True):
        assert np.array_equal(col, ref[name][: len(fcu_rows)], equal_nan=True), name
    assert tuple(sim_header) == SIM_COLUMNS and tuple(fcu_header) == FCU_COLUMNS


def _odometry_times(sock: socket.socket, seconds: float) -> list[int]:
    codec, times = Codec(1, 1), []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            data, _ = sock.recvfrom(4096)
        except TimeoutError:
            continue
        times += [m.time_usec for m in codec.decode(data) if m.get_type() == "ODOMETRY"]
    return times


def test_the_sim_hears_only_the_fcu_and_only_its_valid_replies(tmp_path, procs):
    # GIVEN a sim whose fcu is this test's socket, waiting on its first step
    path = scenario_file(tmp_path, "practical", 1.0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as fake_fcu, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        fake_fcu.bind(("127.0.0.1", 0))
        fake_fcu.settimeout(0.05)
        sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{fake_fcu.getsockname()[1]}",
                    "--no-zenoh", "--fcu-timeout", "60", "--reset-counter", "4")
        m = sim.wait_line(SIM_SOCKET, 20.0)
        assert m, sim.lines
        sim_addr = ("127.0.0.1", int(m.group(1)))
        assert _odometry_times(fake_fcu, 0.2)[:1] == [0]
        # WHEN a valid reply comes from another address, and hostile ones from the fcu's own
        other.sendto(valid_reply(0), sim_addr)
        counts = {"rejected": 0, "dropped": 0}
        must = [("dropped" if data in (reply_with(time_usec=1000), reply_with(flags=0)) else "rejected", data)
                for data in HOSTILE_REPLY_CASES if data]

        @fuzz(200)
        @given(kind_data=hostile_reply())
        def each(kind_data):
            kind, data = kind_data
            counts[kind] += 1
            fake_fcu.sendto(data, sim_addr)

        for kind, data in must:
            counts[kind] += 1
            fake_fcu.sendto(data, sim_addr)
        each()
        # THEN the sim resends step 0, never more; the fcu's real reply moves it one step
        times = _odometry_times(fake_fcu, 0.3)
        assert times and set(times) == {0}
        fake_fcu.sendto(valid_reply(0), sim_addr)
        assert 1000 in _odometry_times(fake_fcu, 0.3)
    sim.proc.send_signal(signal.SIGINT)
    sim.wait(30)
    sm = SIM_STOP.search(sim.lines[-1])
    assert sm, sim.lines[-3:]
    assert int(sm.group(2)) == 1
    assert int(sm.group(3)) >= counts["rejected"] and int(sm.group(4)) >= 1 and int(sm.group(5)) == 0
    dropped = int(re.search(r"(\d+) replies dropped", sim.lines[-1]).group(1))
    assert dropped >= counts["dropped"], sim.lines[-1]
