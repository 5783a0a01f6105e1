"""The ground link in process (fcu.links.ground): packed MAVLink frames in, frames out.

No sockets: each case builds a link on a FlightCore (and a Commander for a vehicle), feeds
it ``datagram_received`` as a ground station would and reads the replies and polls.
"""

from __future__ import annotations

import pytest

from contract.codec import Codec  # first: it sets MAVLINK20 before pymavlink loads
from contract.codec import mavlink as M
from contract.frames import VehicleState, pos_zup_to_ned
from fcu.config import preset
from fcu.flight import FlightCore
from fcu.links.ground import DEFAULT_HOME, GroundLink, VehicleLink
from fcu.params import BY_ID, float32
from fcu.vehicle import Commander

GCS = ("127.0.0.1", 14550)
OTHER = ("127.0.0.1", 14551)
HOME_LAT_E7, HOME_LON_E7 = round(DEFAULT_HOME[0] * 1e7), round(DEFAULT_HOME[1] * 1e7)


def _state(pos_zup_m=(0.0, 0.0, 0.0)) -> VehicleState:
    return VehicleState(pos_zup_m, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


class Gcs:
    """A ground station: packs messages from (sysid, compid), decodes what comes back."""

    def __init__(self, link, sysid: int = 255, compid: int = 190, addr=GCS) -> None:
        self.link, self.addr = link, addr
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser = Codec(sysid, compid)
        self.t_us = 1000

    def send(self, msg) -> list:
        self.t_us += 1000
        out = self.link.datagram_received(msg.pack(self.mav), self.addr, self.t_us)
        return [m for b, _ in out for m in self.parser.decode(b)]

    def command(self, cmd: int, *params: float) -> int:
        p = [*params, *[0.0] * (7 - len(params))]
        acks = [m for m in self.send(M.MAVLink_command_long_message(1, 1, cmd, 0, *p)) if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1
        return acks[0].result

    def param_set(self, pid: str, value: float) -> list:
        return self.send(M.MAVLink_param_set_message(1, 1, pid.encode(), value, M.MAV_PARAM_TYPE_REAL32))


def _param(msgs, pid: str) -> float:
    values = [m.param_value for m in msgs if m.get_type() == "PARAM_VALUE" and m.param_id == pid]
    assert values, msgs
    return values[-1]


def _texts(msgs) -> list[str]:
    """The STATUSTEXTs, chunks joined."""
    out: list[str] = []
    for m in msgs:
        if m.get_type() == "STATUSTEXT":
            if m.id and m.chunk_seq > 0 and out:
                out[-1] += m.text
            else:
                out.append(m.text)
    return out


@pytest.fixture
def ground():
    core = FlightCore(preset("practical"))
    return GroundLink(core, Codec(1, 1))


def _vehicle(preset_name: str = "practical", pos_zup_m=(0.0, 0.0, 0.0)):
    core = FlightCore(preset(preset_name))
    commander = Commander()
    commander.update(_state(pos_zup_m), 0.0)
    return VehicleLink(core, Codec(1, 1), commander=commander), commander


def _fly(commander, pos_zup_m) -> None:
    """Armed on the ground at the commander's state, then in the air at ``pos_zup_m``."""
    assert commander.arm(True) == "ACCEPTED"
    commander.update(_state(pos_zup_m), 0.1)
    assert not commander.landed


# -- 1. PREFLIGHT_STORAGE param1 = 2 -----------------------------------------------------
def test_storage_reset_restores_a_parameter_changed_before_the_first_storage_command(ground):
    # GIVEN a link whose QS_POS_KP_X was changed before any storage command
    gcs = Gcs(ground)
    start = _param(gcs.send(M.MAVLink_param_request_read_message(1, 1, b"QS_POS_KP_X", -1)), "QS_POS_KP_X")
    assert _param(gcs.param_set("QS_POS_KP_X", start * 1.25), "QS_POS_KP_X") == pytest.approx(start * 1.25)
    # WHEN the ground asks for the start-up values
    assert gcs.command(M.MAV_CMD_PREFLIGHT_STORAGE, 2) == M.MAV_RESULT_ACCEPTED
    # THEN the parameter is back at its start-up value
    now = _param(gcs.send(M.MAVLink_param_request_read_message(1, 1, b"QS_POS_KP_X", -1)), "QS_POS_KP_X")
    assert now == pytest.approx(start, rel=1e-6)


# -- 2. COMMAND_INT's frame ------------------------------------------------------------------
def test_command_int_reposition_in_a_relative_frame_is_above_home():
    # GIVEN a vehicle in the air 3 m above home
    link, commander = _vehicle()
    _fly(commander, (0.0, 0.0, 3.0))
    gcs = Gcs(link)

    def reposition(frame: int, z: float) -> int:
        msg = M.MAVLink_command_int_message(1, 1, frame, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, float("nan"),
                                            HOME_LAT_E7, HOME_LON_E7, z)
        return [m.result for m in gcs.send(msg) if m.get_type() == "COMMAND_ACK"][0]

    # WHEN it is sent 10 m above home in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    # THEN it is accepted, and the target is 10 m above home
    assert reposition(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 10.0) == M.MAV_RESULT_ACCEPTED
    assert commander.navigator.segment.p1[2] == pytest.approx(10.0, abs=1e-6)
    # and the same altitude as AMSL in MAV_FRAME_GLOBAL_INT is the same point
    assert reposition(M.MAV_FRAME_GLOBAL_INT, DEFAULT_HOME[2] + 12.0) == M.MAV_RESULT_ACCEPTED
    assert commander.navigator.segment.p1[2] == pytest.approx(12.0, abs=1e-3)


# -- 3. mission altitudes by frame ----------------------------------------------------------
def _item(seq: int, frame: int, z: float):
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0,
                                              float("nan"), HOME_LAT_E7 + 1000, HOME_LON_E7, z, 0)


def _upload_one(gcs, frame: int, z: float) -> int:
    gcs.send(M.MAVLink_mission_count_message(1, 1, 1, 0))
    acks = [m.type for m in gcs.send(_item(0, frame, z)) if m.get_type() == "MISSION_ACK"]
    assert len(acks) == 1
    return acks[0]


@pytest.mark.parametrize(("frame", "z", "accepted"), [
    (M.MAV_FRAME_GLOBAL_INT, 0.0, False),  # 488 m below home
    (M.MAV_FRAME_GLOBAL_INT, DEFAULT_HOME[2] + 600.0, True),
    (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 600.0, True),
    (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 1001.0, False),
    (M.MAV_FRAME_GLOBAL_INT, DEFAULT_HOME[2] - 101.0, False),
])
def test_mission_altitudes_are_checked_from_home_in_the_item_frame(frame, z, accepted):
    # GIVEN a vehicle on the ground at home
    link, commander = _vehicle()
    # WHEN a one-item mission comes in this frame at this altitude
    result = _upload_one(Gcs(link), frame, z)
    # THEN it is accepted within -100..1000 m of home, else refused and nothing stored
    assert (result == M.MAV_MISSION_ACCEPTED) is accepted
    assert len(commander.mission) == (1 if accepted else 0)
    if accepted:
        assert commander.mission[0].pos_zup_m[2] == pytest.approx(600.0, abs=1e-3)


# -- 4. long STATUSTEXT -------------------------------------------------------------------
def test_a_long_statustext_goes_in_chunks_with_one_id(ground):
    # GIVEN a text longer than one STATUSTEXT
    text = "cannot carry the payload: hover needs 95 % of max thrust, and a bit more than that"
    ground.outputs = (GCS,)
    # WHEN it is sent
    ground.statustext(M.MAV_SEVERITY_CRITICAL, text)
    msgs = [m for b, _ in ground.poll(0) for m in Codec(255, 190).decode(b) if m.get_type() == "STATUSTEXT"]
    # THEN it arrives whole, in chunks 0, 1, .. sharing one nonzero id, the last one shorter
    assert [m.chunk_seq for m in msgs] == list(range(len(msgs))) and len(msgs) == 2
    assert len({m.id for m in msgs}) == 1 and msgs[0].id != 0
    assert "".join(m.text for m in msgs) == text
    # and a short one is a single message with id 0
    ground.statustext(M.MAV_SEVERITY_INFO, "short")
    short = [m for b, _ in ground.poll(1) for m in Codec(255, 190).decode(b) if m.get_type() == "STATUSTEXT"]
    assert [(m.text, m.id) for m in short] == [("short", 0)]


def test_the_vehicle_event_texts_are_chunked_too():
    link, commander = _vehicle()
    link.outputs = (GCS,)
    text = "x" * 50 + "y" * 20
    commander.events.append(("text", text))
    msgs = [m for b, _ in link.poll(0) for m in Codec(255, 190).decode(b) if m.get_type() == "STATUSTEXT"]
    assert "".join(m.text for m in msgs) == text and len(msgs) == 2


# -- 5. HOME_POSITION -------------------------------------------------------------------------
def test_home_position_is_the_arming_point_of_the_vehicle():
    # GIVEN a vehicle armed 50 m from the configured origin
    link, commander = _vehicle(pos_zup_m=(40.0, 30.0, 2.0))
    commander.update(_state((40.0, 30.0, 0.0)), 0.0)
    assert commander.arm(True) == "ACCEPTED"
    commander.update(_state((40.0, 30.0, 0.0)), 0.1)
    # WHEN the ground asks for HOME_POSITION
    gcs = Gcs(link)
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
    home = [m for m in gcs.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)) if m.get_type() == "HOME_POSITION"]
    home = home or [m for b, _ in link.poll(0) for m in gcs.parser.decode(b) if m.get_type() == "HOME_POSITION"]
    # THEN it is the Commander's home, local (NED) and geodetic
    h = home[0]
    ned = pos_zup_to_ned((40.0, 30.0, 0.0))
    assert (h.x, h.y, h.z) == pytest.approx(ned, abs=1e-3)
    lat, lon, alt = link.origin.geodetic_from_ned(ned)
    assert (h.latitude, h.longitude, h.altitude) == (round(lat * 1e7), round(lon * 1e7), round(alt * 1000))
    assert h.latitude != HOME_LAT_E7


# -- 6. a parameter of a component the core lacks ---------------------------------------------
def test_the_lag_compensator_parameter_is_refused_without_a_compensator():
    # GIVEN the paper preset, which has no lag compensator
    link, _ = _vehicle("paper")
    assert link.core.lag_comp is None
    gcs = Gcs(link)
    # WHEN QS_LAG_TAU is set
    msgs = gcs.param_set("QS_LAG_TAU", 0.03)
    # THEN it is refused with a reason, the old value (off) kept and reported
    assert link.core.config.rate.lag_comp_tau_s is None
    assert any("QS_LAG_TAU" in t and "lag_comp" in t and t.endswith("kept nan") for t in _texts(msgs)), _texts(msgs)
    assert _param(msgs, "QS_LAG_TAU") != _param(msgs, "QS_LAG_TAU")  # NaN: off


def test_the_lag_compensator_parameter_is_taken_with_one():
    link, _ = _vehicle("practical")
    assert link.core.lag_comp is not None
    assert _param(Gcs(link).param_set("QS_LAG_TAU", 0.04), "QS_LAG_TAU") == pytest.approx(0.04)
    assert link.core.lag_comp.tau_s == pytest.approx(0.04)


# -- 7. float32 bounds ----------------------------------------------------------------------
@pytest.mark.parametrize("pid", ["QS_POS_KP_X", "QS_MASS_GAMMA", "QS_LAG_TAU"])
def test_a_value_at_the_advertised_lower_bound_is_accepted(ground, pid):
    spec = BY_ID[pid]
    # WHEN the ground sends the lower bound, as a float32 on the wire
    msgs = Gcs(ground).param_set(pid, spec.lo)
    # THEN it is taken (no refusal), and reads back as that float32
    assert not _texts(msgs), _texts(msgs)
    assert _param(msgs, pid) == float32(spec.lo)


def test_a_value_below_the_lower_bound_is_still_refused(ground):
    msgs = Gcs(ground).param_set("QS_POS_KP_X", 0.0099)
    assert any("out of range" in t for t in _texts(msgs))


# -- 8. the mission transfer is bound to its partner -------------------------------------------
def test_a_second_sender_cannot_join_or_restart_a_running_upload():
    # GIVEN an upload of 2 items from one ground station, item 0 in
    link, commander = _vehicle()
    first, second = Gcs(link), Gcs(link, sysid=254, compid=190, addr=OTHER)
    req = first.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
    assert [m.seq for m in req if m.get_type() == "MISSION_REQUEST_INT"] == [0]
    assert [m.seq for m in first.send(_item(0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 5.0))
            if m.get_type() == "MISSION_REQUEST_INT"] == [1]
    # WHEN another sender sends item 1, then a count of its own
    denied = [m.type for m in second.send(_item(1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 7.0))
              if m.get_type() == "MISSION_ACK"]
    denied += [m.type for m in second.send(M.MAVLink_mission_count_message(1, 1, 1, 0))
               if m.get_type() == "MISSION_ACK"]
    # THEN both are refused with MAV_MISSION_DENIED
    assert denied == [M.MAV_MISSION_DENIED, M.MAV_MISSION_DENIED]
    # and the first upload goes on to the end, with its own items
    acks = [m.type for m in first.send(_item(1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 6.0))
            if m.get_type() == "MISSION_ACK"]
    assert acks == [M.MAV_MISSION_ACCEPTED]
    assert [round(it.pos_zup_m[2], 3) for it in commander.mission] == [5.0, 6.0]


def test_the_upload_requests_go_to_the_partner_on_a_timeout():
    link, _ = _vehicle()
    first = Gcs(link)
    first.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
    again = link.poll(first.t_us + 1_500_000)
    reqs = [(m.seq, addr) for b, addr in again for m in first.parser.decode(b) if m.get_type() == "MISSION_REQUEST_INT"]
    assert reqs == [(0, GCS)]


# -- the public surface ---------------------------------------------------------------------
def test_params_path_is_a_file_store(tmp_path, ground):
    path = tmp_path / "p.params"
    link = GroundLink(ground.core, Codec(1, 1), params_path=str(path))
    gcs = Gcs(link)
    assert gcs.command(M.MAV_CMD_PREFLIGHT_STORAGE, 1) == M.MAV_RESULT_ACCEPTED
    assert "QS_POS_KP_X" in path.read_text()
    assert not (tmp_path / "p.params.tmp").exists()
    assert gcs.command(M.MAV_CMD_PREFLIGHT_STORAGE, 0) == M.MAV_RESULT_ACCEPTED


def test_do_change_speed_follows_its_definition_and_storage_reset_clears_it():
    from fcu.vehicle import CommanderConfig

    # GIVEN a vehicle link; MPC_XY_CRUISE (the commander's speed_mps) is the default
    link, commander = _vehicle()
    gcs = Gcs(link)
    cruise = commander.cfg.speed_mps
    # WHEN a ground speed of 1e-12 m/s is asked: refused (below the floor), nothing sticks
    assert gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 1e-12) == M.MAV_RESULT_DENIED
    assert commander.navigator.speed_mps == cruise
    # a climb speed never sets the horizontal one
    assert gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 2, 0.5) == M.MAV_RESULT_ACCEPTED
    assert commander.navigator.speed_mps == cruise
    # -1: no change; a ground speed sticks; -2: back to the default
    assert gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0) == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, -1) == M.MAV_RESULT_ACCEPTED
    assert commander.navigator.speed_mps == 3.0
    assert gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, -2) == M.MAV_RESULT_ACCEPTED
    assert commander.navigator.speed_mps == cruise
    # THEN MPC_XY_CRUISE stays live, and PREFLIGHT_STORAGE 2 clears an override
    assert gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 4.0) == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_PREFLIGHT_STORAGE, 2) == M.MAV_RESULT_ACCEPTED
    assert commander.navigator.speed_mps == cruise
    assert isinstance(commander.cfg, CommanderConfig)


def _types(pairs) -> list[str]:
    return [m.get_type() for b, _ in pairs for m in Codec(255, 190).decode(b)]


def test_streams_keep_their_rates_when_most_polls_find_nothing_due():
    # GIVEN a link polled every 1 ms of sim time for 2 s
    link = GroundLink(FlightCore(preset("practical")), Codec(1, 1), outputs=(GCS,))
    sent = _types(p for t_us in range(0, 2_000_000, 1000) for p in link.poll(t_us))
    # THEN each stream comes at its rate (no state yet: the state streams wait for one):
    # NAMED_VALUE_FLOAT (m_hat) at 10 Hz, HEARTBEAT at 1 Hz, HOME_POSITION at 0.5 Hz
    assert sent.count("NAMED_VALUE_FLOAT") == 20
    assert sent.count("HEARTBEAT") == 2
    assert sent.count("HOME_POSITION") == 1
    # and a STATUSTEXT queued between two due times goes out on the next poll
    link.statustext(M.MAV_SEVERITY_INFO, "between", log=False)
    assert _types(link.poll(1_999_500)) == ["STATUSTEXT"]


def test_streams_start_again_when_sim_time_goes_back():
    # GIVEN a link that streamed up to t = 5 s
    link = GroundLink(FlightCore(preset("practical")), Codec(1, 1), outputs=(GCS,))
    for t_us in range(0, 5_000_000, 1000):
        link.poll(t_us)
    # WHEN a restarted sim starts again at t = 0
    again = _types(link.poll(0))
    # THEN the streams are due from there, not from where the old sim stopped
    assert "HEARTBEAT" in again and "NAMED_VALUE_FLOAT" in again
    assert _types(p for t_us in range(1000, 1_000_000, 1000) for p in link.poll(t_us)).count("NAMED_VALUE_FLOAT") == 9


def _prearm_healthy(link) -> bool:
    (sys_status,) = [m for b in link.encode("SYS_STATUS") for m in Codec(255, 190).decode(b)]
    assert sys_status.onboard_control_sensors_present & M.MAV_SYS_STATUS_PREARM_CHECK
    return bool(sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)


def test_arming_before_the_first_state_is_refused_with_its_reason_and_the_prearm_check_says_so():
    # GIVEN a vehicle whose commander has had no state yet (the sim not stepping, or the
    # estimator not initialised)
    link = VehicleLink(FlightCore(preset("practical")), Codec(1, 1), commander=Commander())
    gcs = Gcs(link)
    assert not _prearm_healthy(link)
    # WHEN a ground station arms, forced or not
    out = gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    # THEN it is refused as PX4 refuses a failing pre-arm check, and the why comes with the ACK
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [M.MAV_RESULT_TEMPORARILY_REJECTED]
    assert any(t.startswith("Arming denied: no vehicle state yet") for t in _texts(out))
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert not link.commander.armed
    # and once a state is there, the pre-arm check is healthy and arming is accepted
    link.commander.update(_state(), 0.0)
    assert _prearm_healthy(link)
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    # and a lost sim makes it unhealthy again
    link.set_sim_lost(True)
    assert not _prearm_healthy(link)
