"""QGroundControl's download of component metadata, written again for the tests, sans I/O.

What QGC does (src/Vehicle/ComponentInformation/RequestMetaDataTypeStateMachine.cc,
CompInfoGeneral.cc, CompInfoParam.cc, src/Vehicle/FTPManager.cc): MAV_CMD_REQUEST_MESSAGE
COMPONENT_METADATA to component 1, the uri and CRC from the message; FTPManager downloads the
``mftp://`` uri: the scheme cut off keeping its last slash, an optional ``[;comp=N]``
removed; OpenFileRO (session 0) -> ACK with size 4 and the file length; BurstReadFile from
the expected offset with size 239; every request's seq_number is the last reply's + 1 and a
reply must carry the request's + 1; within a burst each ACK's seq follows the last; a gap is
recorded and filled with ReadFile afterwards; a burst_complete ACK asks for the next burst;
the NAK EOF whose seq is the expected one ends the burst phase; ResetSessions closes. On a
timeout the same request goes again with the same seq_number. The general file's
``metadataTypes`` entry of COMP_METADATA_TYPE_PARAMETER (with a ``fileCrc``, else skipped)
names the parameter file's uri, downloaded the same way.

``FtpDownload`` is that FTP state machine: ``start()`` gives the first request payload,
``on_reply(payload)`` the requests it leads to, ``on_timeout()`` the retransmission.
"""

from __future__ import annotations

import re
import struct

HEADER = struct.Struct("<HBBBBBBI")
PAYLOAD_LEN, DATA_MAX = 251, 239
TERMINATE, RESET, OPEN_RO, READ, BURST = 1, 2, 4, 5, 15
ACK, NAK, ERR_EOF = 128, 129, 6
COMP_METADATA_TYPE_PARAMETER = 1
MSG_ID_COMPONENT_METADATA = 397


def parse_uri(uri: str) -> tuple[str, int]:
    """(path on the vehicle, component id) as FTPManager::_parseURI reads an mftp uri."""
    path, comp = uri, 1
    if path.lower().startswith("mftp://"):
        path = path[len("mftp://") - 1:]
    assert "://" not in path, uri
    m = re.match(r"^/??\[;comp=(\d+)\]", path)
    if m:
        comp = int(m.group(1))
        path = re.sub(r"\[;comp=\d+\]", "", path)
    return path, comp


def request(seq: int, opcode: int, *, session: int = 0, size: int = 0, offset: int = 0, data: bytes = b"") -> bytes:
    return (HEADER.pack(seq, session, opcode, size, 0, 0, 0, offset) + data).ljust(PAYLOAD_LEN, b"\0")


def reply_fields(payload) -> dict:
    raw = bytes(payload[:PAYLOAD_LEN]).ljust(PAYLOAD_LEN, b"\0")
    seq, session, opcode, size, req_opcode, burst_complete, _, offset = HEADER.unpack_from(raw)
    return {"seq": seq, "session": session, "opcode": opcode, "size": size, "req_opcode": req_opcode,
            "burst_complete": burst_complete, "offset": offset, "data": raw[HEADER.size:HEADER.size + size]}


def component_metadata_from_frame(frame: bytes) -> tuple[int, str]:
    """(file_crc, uri) of a COMPONENT_METADATA frame (MAVLink 2, trailing zeros dropped)."""
    assert frame[0] == 0xFD and int.from_bytes(frame[7:10], "little") == MSG_ID_COMPONENT_METADATA
    payload = bytes(frame[10:10 + frame[1]]).ljust(108, b"\0")
    _, crc, uri = struct.unpack("<II100s", payload)
    return crc, uri.split(b"\0", 1)[0].decode()


class FtpDownload:
    """One FTPManager download of ``path``: ``data`` once ``done``, ``error`` if it failed."""

    MAX_RETRY = 6

    def __init__(self, path: str) -> None:
        self.path = path
        self.expected_seq = 0  # FTPManager's _expectedIncomingSeqNumber (starts at 0)
        self.state = "open"
        self.session = None
        self.file_size = None
        self.buf = bytearray()
        self.expected_offset = 0
        self.missing: list[tuple[int, int]] = []  # (offset, bytes)
        self.retries = 0
        self.last: bytes | None = None
        self.done = False
        self.error: str | None = None
        self.replies = 0
        self.requests = 0

    def _send(self, opcode: int, **kw) -> bytes:
        seq = (self.expected_seq + 1) & 0xFFFF  # outgoing is one past the last incoming
        self.expected_seq = (self.expected_seq + 2) & 0xFFFF
        self.last = request(seq, opcode, **kw)
        self.requests += 1
        return self.last

    def start(self) -> bytes:
        path = self.path.encode()
        return self._send(OPEN_RO, size=len(path), data=path)

    def on_timeout(self) -> list[bytes]:
        """The same request again, with the same seq_number (FTPManager's *_Timeout)."""
        self.retries += 1
        if self.retries > self.MAX_RETRY or self.last is None:
            self.error = f"{self.state}: retries exceeded"
            return []
        return [self.last]

    def _burst(self) -> bytes:
        return self._send(BURST, session=self.session, size=DATA_MAX, offset=self.expected_offset)

    def _write(self, offset: int, data: bytes) -> None:
        if len(self.buf) < offset + len(data):
            self.buf.extend(bytes(offset + len(data) - len(self.buf)))
        self.buf[offset:offset + len(data)] = data

    def _fill_or_reset(self) -> list[bytes]:
        if self.missing:
            offset, n = self.missing[0]
            self.state = "fill"
            return [self._send(READ, session=self.session, size=min(n, DATA_MAX), offset=offset)]
        self.state = "reset"
        return [self._send(RESET)]

    def on_reply(self, payload) -> list[bytes]:
        r = reply_fields(payload)
        self.replies += 1
        if self.done or self.error:
            return []
        if self.state == "open":
            if r["req_opcode"] != OPEN_RO or r["seq"] != self.expected_seq:
                return []
            if r["opcode"] == NAK:
                self.error = f"open NAK {r['data'][:1].hex()}"
                return []
            assert r["size"] == 4, r
            self.session, self.file_size = r["session"], struct.unpack("<I", r["data"])[0]
            self.state, self.retries = "burst", 0
            return [self._burst()]
        if self.state == "burst":
            if r["req_opcode"] != BURST or r["session"] != self.session:
                return []
            if r["opcode"] == ACK:
                if r["seq"] < self.expected_seq:
                    return []
                if r["offset"] != self.expected_offset:
                    if r["offset"] < self.expected_offset:
                        return []
                    self.missing.append((self.expected_offset, r["offset"] - self.expected_offset))
                self._write(r["offset"], r["data"])
                self.expected_offset = r["offset"] + r["size"]
                if r["burst_complete"]:
                    self.expected_seq = r["seq"]
                    self.retries = 0
                    return [self._burst()]
                self.expected_seq = (r["seq"] + 1) & 0xFFFF
                return []
            if r["data"][:1] == bytes([ERR_EOF]):
                if r["seq"] != self.expected_seq:  # data lost at the end: again from the expected offset
                    self.expected_seq = r["seq"]
                    return [self._burst()]
                return self._fill_or_reset()
            self.error = f"burst NAK {r['data'][:1].hex()}"
            return []
        if self.state == "fill":
            if r["req_opcode"] != READ or r["seq"] != self.expected_seq or r["session"] != self.session:
                return []
            if r["opcode"] != ACK:
                self.error = f"read NAK {r['data'][:1].hex()}"
                return []
            self._write(r["offset"], r["data"])
            offset, n = self.missing.pop(0)
            if n > r["size"]:
                self.missing.insert(0, (offset + r["size"], n - r["size"]))
            return self._fill_or_reset()
        if self.state == "reset":
            if r["req_opcode"] != RESET or r["seq"] != self.expected_seq:
                return []
            self.done = True
            return []
        return []

    @property
    def data(self) -> bytes:
        assert self.done and self.error is None, self.error
        return bytes(self.buf)


def parameter_uri(general: dict) -> str:
    """The parameter file's uri in a general metadata file, as CompInfoGeneral::setJson
    takes it: version 1, and an entry without fileCrc is skipped."""
    assert general["version"] == 1
    uris = [t["uri"] for t in general["metadataTypes"]
            if t.get("type") == COMP_METADATA_TYPE_PARAMETER and t.get("uri") and "fileCrc" in t]
    assert len(uris) == 1, general
    return uris[0]


def assert_matches_params(doc: dict, specs, configs: dict) -> None:
    """Every parameter of ``specs`` (fcu.params.ParamSpec), in order, described as fcu.params
    and fcu.param_docs say: name, type, default (the start-up value of its owner in
    ``configs``; none when that is NaN), min/max (range_of), units, label and description,
    rebootRequired for a restart-only one, an enum's values."""
    import math

    from fcu.param_docs import DOCS
    from fcu.params import range_of, value_of

    assert doc["version"] == 1  # CompInfoParam::setJson refuses any other
    entries = doc["parameters"]
    assert [e["name"] for e in entries] == [s.id for s in specs]
    for spec, e in zip(specs, entries, strict=True):
        config = configs[spec.owner]
        assert e["type"] == "Float", e  # PARAM_VALUE carries MAV_PARAM_TYPE_REAL32
        default = value_of(config, spec)
        if math.isnan(default):
            assert "default" not in e, e
        else:
            assert e["default"] == default, (spec.id, e["default"], default)
        assert (e["min"], e["max"]) == range_of(spec, config), spec.id
        assert e.get("units", "") == ("" if spec.unit == "enum" else spec.unit), spec.id
        assert (e["shortDesc"], e["longDesc"]) == (DOCS[spec.id].short, DOCS[spec.id].long), spec.id
        assert e.get("rebootRequired", False) == (not spec.live), spec.id
        assert isinstance(e["decimalPlaces"], int), spec.id  # QGC reads a missing one as 0
        if spec.choices:
            lo, hi = range_of(spec, config)
            assert [v["value"] for v in e["values"]] == [i for i in range(len(spec.choices)) if lo <= i <= hi]
