"""Component metadata over MAVLink FTP (fcu.links.ground.component_metadata, .ftp), in process.

The download QGroundControl makes (tests/qgc_metadata_client.py) through a ground link's
``datagram_received``, and the FTP server's edge cases: bad sessions, offsets past the
end, retransmissions answered identically, too many sessions, malformed payloads (a NAK
and a log line, nothing raised).
"""

from __future__ import annotations

import json
import struct
import zlib

import pytest

from contract.codec import Codec  # first: it sets MAVLINK20 before pymavlink loads
from contract.codec import mavlink as M
from fcu.config import preset
from fcu.flight import FlightCore
from fcu.links.ground import GroundLink, VehicleLink
from fcu.links.ground.component_metadata import (
    GENERAL_PATH,
    PARAMETER_PATH,
    decimal_places,
    mavlink_crc32,
)
from fcu.links.ground.ftp import (
    BURST_PACKETS,
    DATA_MAX,
    MAX_SESSIONS,
    SESSION_IDLE_US,
    FtpServer,
)
from fcu.vehicle import Commander
from tests.qgc_metadata_client import (
    ACK,
    BURST,
    NAK,
    OPEN_RO,
    READ,
    RESET,
    TERMINATE,
    FtpDownload,
    assert_matches_params,
    component_metadata_from_frame,
    parameter_uri,
    parse_uri,
    reply_fields,
    request,
)

GCS = ("127.0.0.1", 14550)
ERR_INVALID_DATA_SIZE, ERR_INVALID_SESSION, ERR_NO_SESSIONS, ERR_EOF = 3, 4, 5, 6
ERR_UNKNOWN_COMMAND, ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND = 7, 9, 10
LIST, CRC32, CREATE, WRITE, REMOVE = 3, 14, 6, 7, 8


class Peer:
    """A ground station on a link, FILE_TRANSFER_PROTOCOL payloads in and out."""

    def __init__(self, link, sysid: int = 255, compid: int = 190, addr=GCS) -> None:
        self.link, self.addr = link, addr
        self.mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser = Codec(sysid, compid)
        self.t_us = 1000
        self.frames: list[bytes] = []

    def send(self, msg) -> list:
        self.t_us += 1000
        out = self.link.datagram_received(msg.pack(self.mav), self.addr, self.t_us)
        self.frames += [b for b, _ in out]
        return [m for b, _ in out for m in self.parser.decode(b)]

    def ftp(self, payload: bytes, *, target=(1, 1)) -> list[bytes]:
        msgs = self.send(M.MAVLink_file_transfer_protocol_message(0, *target, list(payload)))
        return [bytes(m.payload) for m in msgs if m.get_type() == "FILE_TRANSFER_PROTOCOL"]

    def download(self, path: str) -> FtpDownload:
        """FTPManager's download, each request answered at once (no timeout needed)."""
        d = FtpDownload(path)
        pending = [d.start()]
        for _ in range(10_000):
            if not pending or d.done or d.error:
                break
            out = []
            for p in pending:
                for r in self.ftp(p):
                    out += d.on_reply(r)
            pending = out
        return d


def _log_link(vehicle: bool):
    core = FlightCore(preset("practical"))
    log: list[str] = []
    if vehicle:
        return VehicleLink(core, Codec(1, 1), commander=Commander(), log=log.append), log
    return GroundLink(core, Codec(1, 1), log=log.append), log


@pytest.mark.parametrize("vehicle", [False, True], ids=["scenario", "vehicle"])
def test_qgc_fetches_the_parameter_metadata_as_its_sources_do(vehicle):
    # GIVEN the ground link of an fcu (a scenario flight, or a vehicle flown from the ground)
    link, log = _log_link(vehicle)
    gcs = Peer(link)
    # WHEN QGC asks for COMPONENT_METADATA, then downloads the general file and the file it names
    acks = [m for m in gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 397,
                                                               0, 0, 0, 0, 0, 0))
            if m.get_type() == "COMMAND_ACK"]
    assert [a.result for a in acks] == [M.MAV_RESULT_ACCEPTED]
    (frame,) = [f for f in gcs.frames if f[0] == 0xFD and int.from_bytes(f[7:10], "little") == 397]
    crc, uri = component_metadata_from_frame(frame)
    path, comp = parse_uri(uri)
    assert (path, comp) == (GENERAL_PATH, 1)
    general_dl = gcs.download(path)
    general = general_dl.data
    parameters_dl = gcs.download(parse_uri(parameter_uri(json.loads(general)))[0])
    # THEN the CRCs are MAVLink's CRC-32 of what came, the JSON is every parameter as
    # fcu.params declares it, and the sessions are closed again
    assert crc == mavlink_crc32(general)
    entry = json.loads(general)["metadataTypes"][0]
    assert entry["fileCrc"] == mavlink_crc32(parameters_dl.data)
    assert_matches_params(json.loads(parameters_dl.data), link.params.specs, link.params.configs())
    assert len(parameters_dl.data) > BURST_PACKETS * DATA_MAX  # more than one burst was needed
    assert link.metadata.files[PARAMETER_PATH] == parameters_dl.data
    assert link.handlers["FILE_TRANSFER_PROTOCOL"].__self__.server.sessions == {}  # QGC's ResetSessions
    assert not [ln for ln in log if "ftp" in ln]  # nothing went wrong


def test_component_information_points_to_the_same_file():
    link, _ = _log_link(False)
    gcs = Peer(link)
    gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 395, 0, 0, 0, 0, 0, 0))
    (frame,) = [f for f in gcs.frames if f[0] == 0xFD and int.from_bytes(f[7:10], "little") == 395]
    _, general_crc, _, general_uri, _ = struct.unpack("<III100s100s", frame[10:10 + frame[1]].ljust(212, b"\0"))
    assert general_uri.rstrip(b"\0") == b"mftp://etc/extras/component_general.json"
    assert general_crc == mavlink_crc32(link.metadata.files[GENERAL_PATH])


def test_autopilot_version_offers_ftp():
    # the spec's discovery bit; QGC's metadata download, MAVProxy's and MAVSDK's clients do
    # not gate on it (QGC tries @PARAM/param.pck for ArduPilot firmware only, whatever the bit)
    link, _ = _log_link(False)
    (version,) = [m for m in Peer(link).send(M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
        if m.get_type() == "AUTOPILOT_VERSION"]
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_FTP


def test_mavlink_crc32_is_the_unreflected_zlib_crc():
    # PX4's crc32part / ArduPilot's crc_crc32: zlib's CRC-32 without the two inversions
    data = bytes(range(256)) * 3
    assert mavlink_crc32(data) == zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF
    assert mavlink_crc32(b"") == 0
    # the check string, as the table-driven crc32part computes it (no inversions), and in parts
    assert mavlink_crc32(b"123456789") == 0x2DFD2D88 == mavlink_crc32(b"456789", mavlink_crc32(b"123"))


def test_decimal_places_show_three_digits_of_the_smallest_value():
    assert decimal_places(0.02, 2000.0) == 4
    assert decimal_places(2.5, 150.0) == 2
    assert decimal_places(300.0, 1e4) == 0
    assert decimal_places(1e-9) == 7


# -- the server's edge cases (sans I/O) ------------------------------------------------------
FILES = {"/etc/extras/a.json": bytes(range(256)) * 4 + b"end", "/etc/extras/b.json": b"{}", "/top.txt": b"x"}
A = "/etc/extras/a.json"


def _open(server, path=A, seq=0, session=0, client="c", now_us=0) -> dict:
    replies, _ = server.handle(request(seq, OPEN_RO, session=session, size=len(path), data=path.encode()), client,
                               now_us)
    (r,) = replies
    return reply_fields(r)


def _one(server, payload, client="c", now_us=0) -> tuple[dict, list[str]]:
    replies, errors = server.handle(payload, client, now_us)
    (r,) = replies
    return reply_fields(r), errors


def _error(r: dict) -> int | None:
    return r["data"][0] if r["opcode"] == NAK else None


def test_open_acks_with_the_length_and_reads_follow_the_spec():
    s = FtpServer(FILES)
    r = _open(s, seq=41)
    assert (r["opcode"], r["seq"], r["req_opcode"], r["size"]) == (ACK, 42, OPEN_RO, 4)
    assert struct.unpack("<I", r["data"])[0] == len(FILES[A])
    r, _ = _one(s, request(43, READ, session=r["session"], size=100, offset=1000))
    assert (r["opcode"], r["seq"], r["offset"], r["data"]) == (ACK, 44, 1000, FILES[A][1000:1100])
    # a short read at the end, then EOF at and past the end
    r, _ = _one(s, request(45, READ, size=239, offset=len(FILES[A]) - 3))
    assert r["data"] == b"end"
    for offset in (len(FILES[A]), len(FILES[A]) + 1, 0xFFFFFFFF):
        r, errors = _one(s, request(47 + offset % 7, READ, offset=offset))
        assert _error(r) == ERR_EOF and r["size"] == 1 and errors == []  # EOF is no error to log


def test_a_burst_streams_consecutive_seqs_and_ends_with_eof():
    s = FtpServer(FILES)
    _open(s)
    replies, _ = s.handle(request(10, BURST, size=239), "c", 0)
    fields = [reply_fields(r) for r in replies]
    assert [f["seq"] for f in fields] == list(range(11, 11 + len(fields)))
    data = b"".join(f["data"] for f in fields if f["opcode"] == ACK)
    assert data == FILES[A]
    assert _error(fields[-1]) == ERR_EOF and fields[-1]["offset"] == len(FILES[A])
    assert not any(f["burst_complete"] for f in fields)
    # a burst of small packets stops at BURST_PACKETS, the last one says so
    replies, _ = s.handle(request(100, BURST, size=8), "c", 0)
    fields = [reply_fields(r) for r in replies]
    assert len(fields) == BURST_PACKETS and fields[-1]["burst_complete"] == 1
    assert sum(f["size"] for f in fields) == 8 * BURST_PACKETS
    # a burst from past the end: EOF at once
    (r,), _ = s.handle(request(200, BURST, offset=5000), "c", 0)
    assert (_error(reply_fields(r)), reply_fields(r)["seq"]) == (ERR_EOF, 201)


def test_bad_sessions_are_refused():
    s = FtpServer(FILES)
    for payload in (request(1, READ, session=3), request(2, BURST, session=3), request(3, TERMINATE, session=3)):
        r, errors = _one(s, payload)
        assert _error(r) == ERR_INVALID_SESSION and errors and "InvalidSession" in errors[0]
    sid = _open(s)["session"]
    assert _error(_one(s, request(5, TERMINATE, session=sid))[0]) is None
    assert _error(_one(s, request(7, READ, session=sid))[0]) == ERR_INVALID_SESSION  # closed by the terminate
    sid = _open(s, seq=9)["session"]
    assert _one(s, request(11, RESET))[0]["opcode"] == ACK
    assert _error(_one(s, request(13, READ, session=sid))[0]) == ERR_INVALID_SESSION  # closed by the reset


def test_a_retransmission_is_answered_identically():
    s = FtpServer(FILES)
    first = s.handle(request(0, OPEN_RO, size=len(A), data=A.encode()), "c", 0)[0]
    again = s.handle(request(0, OPEN_RO, size=len(A), data=A.encode()), "c", 0)[0]
    assert again == first and len(s.sessions) == 1 and s.retransmissions == 1  # not a second session
    burst = s.handle(request(2, BURST, size=239), "c", 0)[0]
    assert s.handle(request(2, BURST, size=239), "c", 0)[0] == burst  # QGC's burst retry: the same seq
    term = s.handle(request(4, TERMINATE), "c", 0)[0]
    assert s.handle(request(4, TERMINATE), "c", 0)[0] == term  # ACKed again, not InvalidSession
    assert reply_fields(term[0])["opcode"] == ACK
    # another client's same seq is its own request; a new seq from the same client is new too
    assert _error(reply_fields(s.handle(request(4, TERMINATE), "other", 0)[0][0])) == ERR_INVALID_SESSION
    assert _error(reply_fields(s.handle(request(6, TERMINATE), "c", 0)[0][0])) == ERR_INVALID_SESSION


def test_a_repeated_open_whose_session_was_closed_by_another_client_opens_again():
    s = FtpServer(FILES)
    first = reply_fields(s.handle(request(0, OPEN_RO, size=len(A), data=A.encode()), "c", 0)[0][0])
    s.handle(request(0, RESET), "other", 0)
    again = reply_fields(s.handle(request(0, OPEN_RO, size=len(A), data=A.encode()), "c", 0)[0][0])
    assert again["opcode"] == ACK and again["session"] in s.sessions and first["seq"] == again["seq"]


def test_sessions_are_bounded_and_an_idle_one_is_given_up():
    s = FtpServer(FILES)
    sids = [_open(s, seq=2 * k, client=f"c{k}", now_us=k)["session"] for k in range(MAX_SESSIONS)]
    assert sorted(sids) == list(range(MAX_SESSIONS))
    r, errors = _one(s, request(0, OPEN_RO, size=len(A), data=A.encode()), "late", now_us=1000)
    assert _error(r) == ERR_NO_SESSIONS and "NoSessionsAvailable" in errors[0]
    # the sessions in use stay; one idle for SESSION_IDLE_US goes to the next open
    for k in range(1, MAX_SESSIONS):
        s.handle(request(100 + k, READ, session=sids[k]), f"c{k}", SESSION_IDLE_US)
    r = _open(s, seq=50, client="late", now_us=SESSION_IDLE_US + 1)
    assert r["opcode"] == ACK and r["session"] == sids[0] and len(s.sessions) == MAX_SESSIONS


def test_the_session_a_client_asks_for_is_the_one_it_gets_if_free():
    s = FtpServer(FILES)
    assert _open(s, session=77, client="mavproxy")["session"] == 77  # MAVProxy picks its own ids
    assert _open(s, session=77, client="qgc")["session"] == 0  # taken: the lowest free one


def test_list_directory_and_crc():
    s = FtpServer(FILES)
    r, _ = _one(s, request(0, LIST, size=1, data=b"/"))
    assert r["data"].split(b"\0")[:-1] == [b"Detc", b"Ftop.txt\t1"]
    r, _ = _one(s, request(2, LIST, size=11, data=b"/etc/extras"))
    assert r["data"].split(b"\0")[:-1] == [f"Fa.json\t{len(FILES[A])}".encode(), b"Fb.json\t2"]
    r, _ = _one(s, request(4, LIST, size=11, offset=1, data=b"/etc/extras"))
    assert r["data"].split(b"\0")[:-1] == [b"Fb.json\t2"]
    assert _error(_one(s, request(6, LIST, size=11, offset=2, data=b"/etc/extras"))[0]) == ERR_EOF
    assert _error(_one(s, request(8, LIST, size=4, data=b"/var"))[0]) == ERR_FILE_NOT_FOUND
    r, _ = _one(s, request(10, CRC32, size=len(A), data=A.encode()))
    assert struct.unpack("<I", r["data"])[0] == mavlink_crc32(FILES[A])
    assert _error(_one(s, request(12, CRC32, size=4, data=b"/nope"))[0]) == ERR_FILE_NOT_FOUND


@pytest.mark.parametrize("payload, error", [
    (request(0, OPEN_RO, size=15, data=b"/fs/microsd/log"), ERR_FILE_NOT_FOUND),  # PX4's, not here
    (request(0, OPEN_RO, size=11, data=b"/@PARAM/x.y"), ERR_FILE_NOT_FOUND),
    (request(0, OPEN_RO, size=0), ERR_FILE_NOT_FOUND),  # no path
    (request(0, OPEN_RO, size=4, data=b"\xff\xfe/x"), ERR_FILE_NOT_FOUND),  # not UTF-8
    (request(0, OPEN_RO, size=240, data=b"a" * 239), ERR_INVALID_DATA_SIZE),  # size beyond the payload
    (request(0, READ, size=255), ERR_INVALID_DATA_SIZE),
    (request(0, 99), ERR_UNKNOWN_COMMAND),
    (request(0, 16, size=1, data=b"/"), ERR_UNKNOWN_COMMAND),  # ListDirectoryWithTime: not offered
    (request(0, CREATE, size=6, data=b"/x.txt"), ERR_FILE_PROTECTED),
    (request(0, WRITE, size=3, data=b"abc"), ERR_FILE_PROTECTED),
    (request(0, REMOVE, size=len(A), data=A.encode()), ERR_FILE_PROTECTED),
], ids=["px4-log", "param-dir", "empty", "utf8", "size-open", "size-read", "unknown", "list-time", "create", "write",
        "remove"])
def test_malformed_and_refused_requests_get_a_nak_and_a_log_line(payload, error):
    link, log = _log_link(True)
    (r,) = Peer(link).ftp(payload)
    f = reply_fields(r)
    assert (f["opcode"], f["size"], f["data"][0], f["seq"]) == (NAK, 1, error, 1)
    assert len([ln for ln in log if "ftp" in ln and "NAK" in ln]) == 1, log


@pytest.mark.parametrize("payload", [b"", b"\x01", bytes(251), bytes([0xFF] * 251), b"\x00\x00\x00\x80" + bytes(20),
                                     b"\x00\x00\x00\x81\x01"])
def test_odd_payloads_never_raise(payload):
    # GIVEN a vehicle's link WHEN a payload of any length and content comes THEN no handler
    # broke on it (an ACK or a NAK sent to the server is a reply: not answered, logged)
    link, log = _log_link(True)
    replies = Peer(link).ftp(payload.ljust(251, b"\0") if len(payload) < 251 else payload)
    assert not [ln for ln in log if "rejected:" in ln]
    assert len(replies) <= 1
    if payload[3:4] in (b"\x80", b"\x81"):
        assert replies == [] and any("ignored" in ln for ln in log)


def test_an_ftp_request_for_another_system_is_not_answered():
    link, _ = _log_link(False)
    before = link.stats.rejected
    assert Peer(link).ftp(request(0, OPEN_RO, size=len(GENERAL_PATH), data=GENERAL_PATH.encode()), target=(7, 1)) == []
    assert link.stats.rejected == before + 1


# -- @PARAM/param.pck (fcu.links.ground.param_pack) ------------------------------------------
@pytest.mark.parametrize("query, with_defaults", [("?withdefaults=1", True), ("", False)],
                         ids=["mavproxy", "qgc-ardupilot"])
def test_the_parameters_as_arduPilots_packed_file_read_back_by_mavproxy(query, with_defaults):
    param_ftp = pytest.importorskip("MAVProxy.modules.lib.param_ftp")
    # GIVEN a vehicle whose QS_TILT_MAX was set after start-up
    link, _ = _log_link(True)
    gcs = Peer(link)
    gcs.send(M.MAVLink_param_set_message(1, 1, b"QS_TILT_MAX", 30.0, M.MAV_PARAM_TYPE_REAL32))
    # WHEN MAVProxy's param module (QGC's for ArduPilot, without defaults) downloads the file
    d = gcs.download("@PARAM/param.pck" + query)
    # THEN it decodes to every parameter's value now, in index order, and the start-up defaults
    pdata = param_ftp.ftp_param_decode(d.data)
    specs = link.params.specs
    assert [n.decode() for n, _, _ in pdata.params] == [s.id for s in specs]
    values = {n.decode(): v for n, v, _ in pdata.params}
    assert all(t == 4 for _, _, t in pdata.params)  # float
    for spec in specs:
        now = link.params.value(spec)
        assert values[spec.id] == pytest.approx(now, rel=1e-7, nan_ok=True), spec.id
    assert values["QS_TILT_MAX"] == 30.0
    if with_defaults:
        defaults = {n.decode(): v for n, v, _ in pdata.defaults}
        assert defaults["QS_TILT_MAX"] == pytest.approx(35.0) and defaults["QS_RATE_K_R"] == values["QS_RATE_K_R"]
    else:
        assert pdata.defaults is None


def test_a_packed_file_is_one_snapshot_per_session():
    # GIVEN the packed file opened WHEN a parameter is set before it is read THEN the read is
    # the file as it was opened; a new open has the new value
    link, _ = _log_link(False)
    gcs = Peer(link)
    make = link.metadata.files["/@PARAM/param.pck"]
    before = make("")
    (opened,) = gcs.ftp(request(0, OPEN_RO, size=17, data=b"/@PARAM/param.pck"))
    assert struct.unpack("<I", reply_fields(opened)["data"])[0] == len(before)
    gcs.send(M.MAVLink_param_set_message(1, 1, b"QS_TILT_MAX", 30.0, M.MAV_PARAM_TYPE_REAL32))
    data = b"".join(reply_fields(r)["data"] for r in gcs.ftp(request(2, BURST, size=239))
                    if reply_fields(r)["opcode"] == ACK)
    assert data == before and make("") != before
    # not listed, as ArduPilot's @PARAM is not
    (listing,) = gcs.ftp(request(4, LIST, size=1, data=b"/"))
    assert b"@PARAM" not in reply_fields(listing)["data"]
