"""MAVLink FTP, read-only, for a few virtual files (the component metadata), sans I/O.

``FtpServer`` answers one FILE_TRANSFER_PROTOCOL payload with the payloads to send back;
``FtpProtocol`` is its ground-link adapter (``handle_file_transfer_protocol``). What it
follows (MAVLink's FTP service page, and the two implementations ground stations are
written against, PX4's mavlink_ftp.cpp and QGC's FTPManager.cc):

- the payload: seq_number (uint16), session, opcode, size, req_opcode, burst_complete,
  padding, offset (uint32), data[239]; a reply carries the request's seq_number + 1, its
  session and offset, and req_opcode = the request's opcode;
- a request with the same sequence number (and content) as the last one from that client is
  a retransmission: the reply it got is sent again, not recomputed (the spec: "the drone
  must re-send its response"; QGC resends a timed-out BurstReadFile with the same seq);
- OpenFileRO: ACK with the session and size 4, data the file's length (uint32); the session
  the client asked for if free (MAVProxy chooses its own ids and routes replies by them),
  else the lowest free one (QGC reads it from the ACK); at most MAX_SESSIONS open, a session
  idle for SESSION_IDLE_US given up for a new open, else NAK NoSessionsAvailable;
- ReadFile: up to ``size`` bytes (0 or more than 239: 239) from ``offset``; at or past the
  end NAK EOF; BurstReadFile: ACKs with seq_number request + 1, + 2, ... at consecutive
  offsets, burst_complete on the last one of a burst that stopped at BURST_PACKETS, and
  where the file ends a NAK EOF carrying the end offset as the next packet (PX4's; QGC ends
  a download on the EOF NAK whose seq it expects, MAVProxy on its offset);
- TerminateSession: ACK, NAK InvalidSession for a session not open; ResetSessions: ACK,
  every session closed (QGC sends it after each download); None: ACK;
- ListDirectory: entries ``F<name>\\t<size>`` / ``D<name>``, NUL-separated, from the entry
  index ``offset``; past the last one NAK EOF; CalcFileCRC32: ACK with MAVLink's CRC-32 of
  the file (component_metadata.mavlink_crc32);
- a file may be made when it is opened, from the query after ``?`` in its path (ArduPilot's
  ``@PARAM/param.pck?withdefaults=1``, fcu.links.ground.param_pack): the session keeps what
  was made, so every read of it sees one snapshot;
- NAKs: FileNotFound for a path that is not here (a client that looks for a file over FTP,
  QGC and MAVProxy for the parameters, falls back on it at once: QGC on "File Not Found"
  without a retry), FileProtected for anything that writes, UnknownCommand for any other
  opcode, InvalidDataSize for a size beyond 239. ACK and NAK opcodes are replies, not
  requests: ignored (two servers never answer each other).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from fcu.links.ground.component_metadata import mavlink_crc32

# opcodes and errors (MAVLink's MAV_FTP_OPCODE and MAV_FTP_ERR)
NONE, TERMINATE, RESET, LIST, OPEN_RO, READ, CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO, TRUNCATE, RENAME, \
    CRC32, BURST = range(16)
LIST_WITH_TIME = 16
ACK, NAK = 128, 129
ERR_FAIL, ERR_INVALID_DATA_SIZE, ERR_INVALID_SESSION, ERR_NO_SESSIONS = 1, 3, 4, 5
ERR_EOF, ERR_UNKNOWN_COMMAND, ERR_FILE_PROTECTED, ERR_FILE_NOT_FOUND = 6, 7, 9, 10
WRITES = frozenset({CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO, TRUNCATE, RENAME})
OPCODE_NAMES = {NONE: "None", TERMINATE: "TerminateSession", RESET: "ResetSessions", LIST: "ListDirectory",
                OPEN_RO: "OpenFileRO", READ: "ReadFile", CREATE: "CreateFile", WRITE: "WriteFile",
                REMOVE: "RemoveFile", MKDIR: "CreateDirectory", RMDIR: "RemoveDirectory", OPEN_WO: "OpenFileWO",
                TRUNCATE: "TruncateFile", RENAME: "Rename", CRC32: "CalcFileCRC32", BURST: "BurstReadFile",
                LIST_WITH_TIME: "ListDirectoryWithTime"}
ERROR_NAMES = {ERR_FAIL: "Fail", ERR_INVALID_DATA_SIZE: "InvalidDataSize", ERR_INVALID_SESSION: "InvalidSession",
               ERR_NO_SESSIONS: "NoSessionsAvailable", ERR_EOF: "EOF", ERR_UNKNOWN_COMMAND: "UnknownCommand",
               ERR_FILE_PROTECTED: "FileProtected", ERR_FILE_NOT_FOUND: "FileNotFound"}

PAYLOAD_LEN = 251  # FILE_TRANSFER_PROTOCOL.payload
HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst_complete, padding, offset
DATA_MAX = PAYLOAD_LEN - HEADER.size  # 239
MAX_SESSIONS = 4
SESSION_IDLE_US = 5_000_000  # a session unused this long (link time) may be given to a new open
BURST_PACKETS = 64  # data packets per BurstReadFile (15 KB; PX4 bursts 35 KB)
MAX_CLIENTS = 16  # clients whose last reply is kept for a retransmission


@dataclass(frozen=True, slots=True)
class Request:
    seq: int
    session: int
    opcode: int
    size: int
    offset: int
    data: bytes  # all 239 data bytes (``size`` of them meant)

    @classmethod
    def decode(cls, payload: bytes) -> Request:
        """A payload of any length: a MAVLink 2 frame drops trailing zeros, so what is missing
        is zero."""
        raw = bytes(payload[:PAYLOAD_LEN]).ljust(PAYLOAD_LEN, b"\0")
        seq, session, opcode, size, _, _, _, offset = HEADER.unpack_from(raw)
        return cls(seq, session, opcode, size, offset, raw[HEADER.size:])

    def path(self) -> str | None:
        """The path in ``data`` (``size`` bytes, up to a NUL), normalised: no leading or
        doubled slashes; None if it is not UTF-8."""
        raw = self.data[:min(self.size, DATA_MAX)].split(b"\0", 1)[0]
        try:
            text = raw.decode()
        except UnicodeDecodeError:
            return None
        return "/" + "/".join(p for p in text.split("/") if p)


def encode_reply(req: Request, opcode: int, data: bytes = b"", *, seq: int | None = None, offset: int | None = None,
                 burst_complete: bool = False) -> bytes:
    seq = (req.seq + 1) & 0xFFFF if seq is None else seq & 0xFFFF
    header = HEADER.pack(seq, req.session, opcode, len(data), req.opcode, int(burst_complete), 0,
                         req.offset if offset is None else offset)
    return (header + data).ljust(PAYLOAD_LEN, b"\0")


def nak(req: Request, error: int, **kw) -> bytes:
    return encode_reply(req, NAK, bytes([error]), **kw)


def error_of(reply: bytes) -> int | None:
    """The error code of a NAK payload, None for an ACK."""
    return reply[HEADER.size] if reply[3] == NAK else None


@dataclass
class Session:
    path: str
    data: bytes
    last_used_us: int


@dataclass
class _Last:
    request: bytes  # the payload as received (zero-padded to 251 bytes)
    replies: list[bytes]


class FtpServer:
    """A read-only MAVLink FTP server over ``files``, sans I/O: path -> content, or -> a
    callable of the path's query (after ``?``) that makes the content when the file is
    opened (not listed: ArduPilot's ``@PARAM`` files are not either).

    ``handle(payload, client, now_us) -> (replies, errors)``: the reply payloads (251 bytes
    each, in order) and, per NAK that is not a plain EOF, a line saying why (for the log).
    ``client``: a hashable id of the sender (its address and MAVLink ids), for the
    retransmission cache. Nothing here raises on any payload.
    """

    def __init__(self, files: dict) -> None:
        self.files = {"/" + p.strip("/"): d if callable(d) else bytes(d) for p, d in files.items()}
        self.sessions: dict[int, Session] = {}
        self._last: dict[object, _Last] = {}
        self.retransmissions = 0

    # -- the tree of the virtual files ------------------------------------------------------
    def _entries(self, directory: str) -> list[str] | None:
        """The entries of ``directory`` (``D<name>`` / ``F<name>\\t<size>``, sorted), None if
        there is no such directory."""
        prefix = directory.rstrip("/") + "/"
        dirs, files = set(), {}
        for path, data in self.files.items():
            if not path.startswith(prefix) or callable(data):
                continue
            head, _, rest = path[len(prefix):].partition("/")
            if rest:
                dirs.add(head)
            else:
                files[head] = len(data)
        if not dirs and not files and directory != "/":
            return None
        return [f"D{d}" for d in sorted(dirs)] + [f"F{f}\t{n}" for f, n in sorted(files.items())]

    # -- requests ---------------------------------------------------------------------------
    def handle(self, payload: bytes, client, now_us: int) -> tuple[list[bytes], list[str]]:
        raw = bytes(payload[:PAYLOAD_LEN]).ljust(PAYLOAD_LEN, b"\0")
        req = Request.decode(raw)
        if req.opcode in (ACK, NAK):
            return [], [f"a {'NAK' if req.opcode == NAK else 'ACK'} sent to the server (seq {req.seq}): ignored"]
        last = self._last.get(client)
        if last is not None and last.request == raw and self._still_valid(req, last.replies):
            self.retransmissions += 1
            return list(last.replies), []
        replies = self._execute(req, now_us)
        self._last.pop(client, None)
        self._last[client] = _Last(raw, replies)
        if len(self._last) > MAX_CLIENTS:
            del self._last[next(iter(self._last))]  # the client heard from longest ago
        errors = [f"{OPCODE_NAMES.get(req.opcode, req.opcode)} {self._what(req)}: NAK "
                  f"{ERROR_NAMES.get(error_of(r), error_of(r))}"
                  for r in replies if error_of(r) not in (None, ERR_EOF)]
        return replies, errors

    def _what(self, req: Request) -> str:
        if req.opcode in (OPEN_RO, LIST, CRC32, *WRITES):
            return repr(req.path())
        return f"session {req.session} offset {req.offset} size {req.size}"

    def _still_valid(self, req: Request, replies: list[bytes]) -> bool:
        """An open's ACK names a session: sent again only while that session is still the
        one it opened (else the open runs again)."""
        if req.opcode != OPEN_RO or error_of(replies[0]) is not None:
            return True
        s = self.sessions.get(replies[0][2])
        return s is not None and s.path == req.path()

    def _execute(self, req: Request, now_us: int) -> list[bytes]:
        if req.size > DATA_MAX:
            return [nak(req, ERR_INVALID_DATA_SIZE)]
        op = req.opcode
        if op == NONE:
            return [encode_reply(req, ACK)]
        if op == TERMINATE:
            if self.sessions.pop(req.session, None) is None:
                return [nak(req, ERR_INVALID_SESSION)]
            return [encode_reply(req, ACK)]
        if op == RESET:
            self.sessions.clear()
            return [encode_reply(req, ACK)]
        if op == OPEN_RO:
            return [self._open(req, now_us)]
        if op == READ:
            return [self._read(req, now_us)]
        if op == BURST:
            return self._burst(req, now_us)
        if op == LIST:
            return [self._list(req)]
        if op == CRC32:
            data = self._content(req.path())
            if data is None:
                return [nak(req, ERR_FILE_NOT_FOUND)]
            return [encode_reply(req, ACK, struct.pack("<I", mavlink_crc32(data)))]
        if op in WRITES:
            return [nak(req, ERR_FILE_PROTECTED)]
        return [nak(req, ERR_UNKNOWN_COMMAND)]

    def _content(self, path: str | None) -> bytes | None:
        """The content of ``path`` (a query after ``?`` goes to a made file), None if none."""
        if path is None:
            return None
        name, _, query = path.partition("?")
        data = self.files.get(name)
        return data(query) if callable(data) else data

    def _open(self, req: Request, now_us: int) -> bytes:
        path = req.path()
        data = self._content(path)
        if data is None:
            return nak(req, ERR_FILE_NOT_FOUND)
        if len(self.sessions) >= MAX_SESSIONS:
            sid, idle = min(self.sessions.items(), key=lambda kv: kv[1].last_used_us)
            if now_us - idle.last_used_us < SESSION_IDLE_US:
                return nak(req, ERR_NO_SESSIONS)
            del self.sessions[sid]  # abandoned by a client that went away
        sid = req.session if req.session not in self.sessions else min(set(range(256)) - set(self.sessions))
        self.sessions[sid] = Session(path, data, now_us)
        reply = encode_reply(req, ACK, struct.pack("<I", len(data)))
        return reply[:2] + bytes([sid]) + reply[3:]

    def _session(self, req: Request, now_us: int) -> Session | None:
        s = self.sessions.get(req.session)
        if s is not None:
            s.last_used_us = now_us
        return s

    @staticmethod
    def _chunk(req: Request) -> int:
        return req.size if 0 < req.size <= DATA_MAX else DATA_MAX

    def _read(self, req: Request, now_us: int) -> bytes:
        s = self._session(req, now_us)
        if s is None:
            return nak(req, ERR_INVALID_SESSION)
        if req.offset >= len(s.data):
            return nak(req, ERR_EOF)
        return encode_reply(req, ACK, s.data[req.offset:req.offset + self._chunk(req)])

    def _burst(self, req: Request, now_us: int) -> list[bytes]:
        s = self._session(req, now_us)
        if s is None:
            return [nak(req, ERR_INVALID_SESSION)]
        chunk, offset, out = self._chunk(req), req.offset, []
        seq = req.seq + 1
        while offset < len(s.data) and len(out) < BURST_PACKETS:
            data = s.data[offset:offset + chunk]
            out.append(encode_reply(req, ACK, data, seq=seq, offset=offset))
            offset += len(data)
            seq += 1
        if offset >= len(s.data):
            out.append(nak(req, ERR_EOF, seq=seq, offset=offset))
        else:  # the burst's last packet says so: the client asks for the next one
            last = bytearray(out[-1])
            last[6] = 1
            out[-1] = bytes(last)
        return out

    def _list(self, req: Request) -> bytes:
        path = req.path()
        entries = self._entries(path) if path is not None else None
        if entries is None:
            return nak(req, ERR_FILE_NOT_FOUND)
        if req.offset >= len(entries):
            return nak(req, ERR_EOF)
        data = b""
        for e in entries[req.offset:]:
            b = e.encode() + b"\0"
            if len(data) + len(b) > DATA_MAX:
                break
            data += b
        return encode_reply(req, ACK, data)


class FtpProtocol:
    """FILE_TRANSFER_PROTOCOL on the ground link: ``files`` (path -> content) served
    read-only by an FtpServer; replies go to the sender only."""

    def __init__(self, link, files: dict[str, bytes]) -> None:
        self.link = link
        self.server = FtpServer(files)

    def handle_file_transfer_protocol(self, msg, addr) -> list[bytes]:
        link = self.link
        if msg.target_system not in (0, link.system_id) or msg.target_component not in (0, link.component_id):
            link.stats.rejected += 1
            return []
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        replies, errors = self.server.handle(bytes(msg.payload), (addr, *src), link.now_us)
        for e in errors:
            link.log(f"fcu: ftp from {src[0]}/{src[1]}: {e}")
        mav = link.codec.mav
        return [mav.file_transfer_protocol_encode(0, src[0], src[1], list(r)).pack(mav) for r in replies]
