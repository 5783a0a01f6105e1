"""A streaming ULog writer (PX4's log format, "ULog File Format" in PX4's dev guide), so
that Flight Review, PlotJuggler and pyulog's tools open what quadsitl logs.

No maintained library writes ULog (pyulog reads it; its writer re-writes a log it parsed),
so this is one to the spec, written as the vehicle flies: every message goes to the file
when it is made, through the file's own bounded buffer; nothing is held but the formats.

A file is the 16-byte header, the flag-bits message first (40 bytes, no appended data), the
definitions section (formats, info, multi-info, initial parameters), then the data section
(subscriptions, data, logged strings, sync, parameter changes). Every topic's first field is
``uint64_t timestamp`` (µs), as PlotJuggler and Flight Review read it. Little-endian, fields
packed in the order declared, no implicit padding (as PX4 writes its padded structs, with
the padding spelled out as ``_padding*`` fields, those at the end declared but not written).

Usage::

    with ULogWriter(path, start_us=0) as log:
        log.add_format("vehicle_attitude", [("float[4]", "q")])
        log.info("sys_name", "quadsitl")
        log.parameter("MPC_XY_CRUISE", 5.0)
        att = log.subscribe("vehicle_attitude")
        log.write(att, 1000, (1.0, 0.0, 0.0, 0.0))
        log.log(LogLevel.INFO, 1000, "armed")
"""

from __future__ import annotations

import enum
import math
import platform
import re
import struct
from importlib import metadata
from pathlib import Path

HEADER_MAGIC = b"ULog\x01\x12\x35"
FILE_VERSION = 1
SYNC_MAGIC = b"\x2f\x73\x13\x20\x25\x0c\xbb\x12"
MAX_MSG_BYTES = 0xFFFF  # the message header's uint16 size

# ULog's field types and their struct codes (little-endian, standard sizes)
TYPES = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i",
         "uint32_t": "I", "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d",
         "bool": "?", "char": "c"}
_FIELD = re.compile(r"^([a-z0-9_]+)(?:\[(\d+)\])?$")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class LogLevel(enum.IntEnum):
    """A logged string's level (ULog's 'L' message: the syslog levels, as ASCII digits)."""

    EMERG = ord("0")
    ALERT = ord("1")
    CRIT = ord("2")
    ERR = ord("3")
    WARNING = ord("4")
    NOTICE = ord("5")
    INFO = ord("6")
    DEBUG = ord("7")


class ULogError(ValueError):
    """A format, field, value or call order the ULog format does not allow."""


def _field_code(type_str: str) -> tuple[str, int]:
    """The struct code of one field type (``float``, ``float[3]``, ``char[16]``) and how many
    values it takes (a char array is one bytes value)."""
    m = _FIELD.match(type_str)
    if m is None or m.group(1) not in TYPES:
        raise ULogError(f"unknown ULog field type {type_str!r}; expected one of {sorted(TYPES)} or TYPE[N]")
    base, n = m.group(1), int(m.group(2) or 1)
    if n < 1:
        raise ULogError(f"{type_str!r}: an array of at least one")
    if base == "char":
        return f"{n}s", 1
    return (TYPES[base] * n), n


class _Topic:
    __slots__ = ("name", "fields", "struct", "counts", "written")

    def __init__(self, name: str, fields: list[tuple[str, str]]) -> None:
        self.name, self.fields = name, fields
        # PX4's convention: padding fields (``_padding0``, ...) at the end are declared but not
        # written, and readers (pyulog) expect a sample without them
        written = len(fields)
        while written > 1 and fields[written - 1][1].startswith("_padding"):
            written -= 1
        self.written = written
        codes = [_field_code(t) for t, _ in fields[:written]]
        self.struct = struct.Struct("<" + "".join(c for c, _ in codes))
        self.counts = [n for _, n in codes]


class ULogWriter:
    """Writes one ULog file as it is made. ``target`` a path (opened and owned) or a binary
    file object (left open on close); ``start_us`` the header's timestamp (µs)."""

    def __init__(self, target, start_us: int = 0) -> None:
        if isinstance(target, (str, Path)):
            self._file, self._owned = open(target, "wb"), True  # noqa: SIM115 - closed by close()
        else:
            self._file, self._owned = target, False
        self._topics: dict[str, _Topic] = {}
        self._subscribed: list[_Topic] = []
        self._in_data = False
        self.bytes_written = 0
        self._write(HEADER_MAGIC + bytes([FILE_VERSION]) + struct.pack("<Q", int(start_us)))
        # flag bits: no compat or incompat flag (no appended data), no appended offsets
        self._message("B", bytes(8) + bytes(8) + struct.pack("<3Q", 0, 0, 0))

    # -- the definitions section ---------------------------------------------------------------
    def add_format(self, name: str, fields: list[tuple[str, str]]) -> None:
        """Define topic ``name``; ``fields`` its (type, name) pairs after the ``uint64_t
        timestamp`` every topic starts with (given or not). Definitions come before the first
        ``subscribe``."""
        self._definitions(f"add_format({name!r})")
        if not _NAME.match(name) or name in self._topics:
            raise ULogError(f"topic name {name!r}: an identifier, defined once")
        fields = list(fields)
        if fields[:1] != [("uint64_t", "timestamp")]:
            fields.insert(0, ("uint64_t", "timestamp"))
        names = [f for _, f in fields]
        if len(set(names)) != len(names) or not all(_NAME.match(f) for f in names):
            raise ULogError(f"{name}: field names must be identifiers, each once: {names}")
        topic = _Topic(name, fields)
        self._message("F", (f"{name}:" + "".join(f"{t} {f};" for t, f in fields)).encode())
        self._topics[name] = topic

    def info(self, key: str, value, type_str: str | None = None) -> None:
        """An information message: ``key`` = ``value`` (a str as char[len], an int as int32_t,
        a float as float, or ``type_str`` given)."""
        self._definitions(f"info({key!r})")
        self._message("I", self._key_value(key, value, type_str))

    def info_multiple(self, key: str, value, continued: bool = False, type_str: str | None = None) -> None:
        """A multi-information message (one piece of a long value, ``continued`` after the first)."""
        self._definitions(f"info_multiple({key!r})")
        self._message("M", bytes([1 if continued else 0]) + self._key_value(key, value, type_str))

    def parameter(self, name: str, value) -> None:
        """A parameter's value: an int as int32_t, anything else as float (PX4's two types).
        In the data section it is a change, which readers date by the last sample written
        before it (a 'P' carries no time)."""
        type_str = "int32_t" if isinstance(value, int) and not isinstance(value, bool) else "float"
        self._message("P", self._key_value(name, value, type_str))

    # -- the data section ------------------------------------------------------------------------
    def subscribe(self, name: str, multi_id: int = 0) -> int:
        """Start logging topic ``name`` (instance ``multi_id``); its msg_id for ``write``."""
        topic = self._topics.get(name)
        if topic is None:
            raise ULogError(f"subscribe({name!r}): no such format (add_format first)")
        if not 0 <= multi_id <= 255:
            raise ULogError(f"multi_id must be 0..255, got {multi_id}")
        msg_id = len(self._subscribed)
        if msg_id > 0xFFFF:
            raise ULogError("too many subscriptions (msg_id is uint16)")
        self._in_data = True
        self._message("A", struct.pack("<BH", multi_id, msg_id) + name.encode())
        self._subscribed.append(topic)
        return msg_id

    def write(self, msg_id: int, timestamp_us: int, *values) -> None:
        """One sample of a subscribed topic: its timestamp (µs) and one value per field after
        it (a sequence for an array field, bytes or str for a char array)."""
        try:
            topic = self._subscribed[msg_id]
        except (IndexError, TypeError):
            raise ULogError(f"write: msg_id {msg_id!r} is not subscribed") from None
        if len(values) != len(topic.fields) - 1:
            raise ULogError(f"{topic.name}: {len(topic.fields) - 1} values after the timestamp, got {len(values)}")
        flat = [int(timestamp_us)]
        for (type_str, fname), n, v in zip(topic.fields[1:topic.written], topic.counts[1:],
                                           values[:topic.written - 1], strict=True):
            if type_str.startswith("char"):
                flat.append(v.encode() if isinstance(v, str) else bytes(v))
            elif n == 1:
                flat.append(v)
            else:
                vs = list(v)
                if len(vs) != n:
                    raise ULogError(f"{topic.name}.{fname}: {n} values, got {len(vs)}")
                flat.extend(vs)
        try:
            payload = topic.struct.pack(*flat)
        except struct.error as exc:
            raise ULogError(f"{topic.name}: {exc}") from None
        self._message("D", struct.pack("<H", msg_id) + payload)

    def packer(self, msg_id: int):
        """A fast ``write`` for one subscribed topic, for a logger that writes every control
        period: ``pack(timestamp_us, *values)`` with the values flattened in field order (an
        array element by element); only struct checks them (a wrong count or type raises
        struct.error). ``write`` is the checked way."""
        try:
            topic = self._subscribed[msg_id]
        except (IndexError, TypeError):
            raise ULogError(f"packer: msg_id {msg_id!r} is not subscribed") from None
        head = struct.pack("<HBH", 2 + topic.struct.size, ord("D"), msg_id)
        size = len(head) + topic.struct.size
        pack, write = topic.struct.pack, self._file.write

        def packed(timestamp_us: int, *values) -> None:
            write(head + pack(timestamp_us, *values))
            self.bytes_written += size

        return packed

    def log(self, level: LogLevel | int, timestamp_us: int, text: str) -> None:
        """A logged string (STATUSTEXT's place in a log), at ``level``."""
        lvl = int(level)
        if lvl not in set(LogLevel):
            raise ULogError(f"log level must be a LogLevel ('0'..'7'), got {level!r}")
        self._in_data = True
        self._message("L", struct.pack("<BQ", lvl, int(timestamp_us)) + text.encode())

    def sync(self) -> None:
        """A sync message: where a reader that lost its place finds the next message."""
        self._in_data = True
        self._message("S", SYNC_MAGIC)

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        if self._owned and not self._file.closed:
            self._file.close()
        elif not self._owned:
            self._file.flush()

    def __enter__(self) -> ULogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- internals -------------------------------------------------------------------------------
    def _definitions(self, what: str) -> None:
        if self._in_data:
            raise ULogError(f"{what}: definitions come before the first subscription or logged message")

    @staticmethod
    def _key_value(key: str, value, type_str: str | None) -> bytes:
        if type_str is None:
            if isinstance(value, str):
                type_str = f"char[{len(value.encode())}]"
            elif isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ULogError(f"{key}: give a str, an int or a float (or type_str), got {value!r}")
            else:
                type_str = "int32_t" if isinstance(value, int) else "float"
        code, n = _field_code(type_str)
        if type_str.startswith("char"):
            raw = value.encode() if isinstance(value, str) else bytes(value)
            if len(raw) != int(code[:-1]):
                raise ULogError(f"{key}: {type_str} holds {code[:-1]} bytes, got {len(raw)}")
            data = raw
        else:
            if n != 1:
                raise ULogError(f"{key}: an info or parameter value is one value, not {type_str}")
            if isinstance(value, float) and not math.isfinite(value) and code in "bBhHiIqQ":
                raise ULogError(f"{key}: {value!r} is not an integer")
            try:
                data = struct.pack("<" + code, value)
            except struct.error as exc:
                raise ULogError(f"{key}: {exc}") from None
        k = f"{type_str} {key}".encode()
        if len(k) > 255 or not _NAME.match(key):
            raise ULogError(f"key {key!r}: an identifier, at most 255 bytes with its type")
        return bytes([len(k)]) + k + data

    def _message(self, kind: str, payload: bytes) -> None:
        if len(payload) > MAX_MSG_BYTES:
            raise ULogError(f"a {kind!r} message of {len(payload)} bytes: at most {MAX_MSG_BYTES}")
        self._write(struct.pack("<HB", len(payload), ord(kind)) + payload)

    def _write(self, data: bytes) -> None:
        self._file.write(data)
        self.bytes_written += len(data)


def quadsitl_version() -> str:
    try:
        return metadata.version("quadsitl")
    except metadata.PackageNotFoundError:
        return "unknown"


def write_info(log: ULogWriter, *, sys_uuid: str, extra: dict | None = None) -> None:
    """The info keys Flight Review reads (sys_name, ver_hw, ver_sw, sys_os_name, sys_uuid,
    time_ref_utc, ver_data_format) and ``extra`` (quadsitl_* keys)."""
    log.info("sys_name", "quadsitl")
    log.info("ver_hw", "SITL")
    log.info("ver_sw", quadsitl_version())
    log.info("sys_os_name", platform.system())
    log.info("sys_uuid", sys_uuid)
    log.info("time_ref_utc", 0)  # no UTC offset: sim time is the log's clock
    log.info("ver_data_format", 1)
    for key, value in (extra or {}).items():
        log.info(key, value)


# -- reading back and joining (our own files: ``quadsitl log merge``) -------------------------
_DATA_KINDS = frozenset(b"ADLCSOR")  # what starts the data section


def read_messages(path):
    """The header's timestamp and an iterator of ``(kind, payload)`` of a ULog file, in file
    order (``kind`` the message type byte). A file cut short (a killed process) ends at its
    last whole message."""
    f = open(path, "rb")  # noqa: SIM115 - closed when the iterator ends
    head = f.read(16)
    if len(head) < 16 or head[:7] != HEADER_MAGIC:
        f.close()
        raise ULogError(f"{path}: not a ULog file (no ULog header)")
    start_us = struct.unpack_from("<Q", head, 8)[0]

    def messages():
        with f:
            while True:
                h = f.read(3)
                if len(h) < 3:
                    return
                size, kind = struct.unpack("<HB", h)
                payload = f.read(size)
                if len(payload) < size:
                    return
                yield kind, payload

    return start_us, messages()


def _stamp(kind: int, payload: bytes) -> int | None:
    if kind == ord("D"):
        return struct.unpack_from("<Q", payload, 2)[0]
    if kind == ord("L"):
        return struct.unpack_from("<Q", payload, 1)[0]
    if kind == ord("C"):
        return struct.unpack_from("<Q", payload, 3)[0]
    return None


def merge(paths, out) -> int:
    """Join ULog files of one flight on one clock (the fcu's log and the sim's truth) into
    ``out``: the first file's info keys win, each topic is defined once (the same name with
    other fields is an error), the data sections are interleaved by timestamp (a message
    without one keeps its place after the one before it in its file) and the subscriptions
    renumbered. Streams: memory holds one message per file. Returns the messages written."""
    opened = [read_messages(p) for p in paths]
    formats: dict[bytes, bytes] = {}
    seen_keys: set[bytes] = set()
    definitions: list[tuple[int, bytes]] = []
    heads: list = []
    for (_, msgs), path in zip(opened, paths, strict=True):
        first_data = None
        for kind, payload in msgs:
            if kind == ord("B"):
                continue
            if kind in _DATA_KINDS:
                first_data = (kind, payload)
                break
            if kind == ord("F"):
                name = payload.split(b":", 1)[0]
                if name in formats:
                    if formats[name] != payload:
                        raise ULogError(f"{path}: topic {name.decode()} defined with other fields than before")
                    continue
                formats[name] = payload
            elif kind in (ord("I"), ord("P")):
                key = payload[1:1 + payload[0]].split(b" ", 1)[-1]
                if (kind, key) in seen_keys:
                    continue
                seen_keys.add((kind, key))
            definitions.append((kind, payload))
        heads.append([first_data, msgs, 0])
    written = 0
    with open(out, "wb") as f:
        f.write(HEADER_MAGIC + bytes([FILE_VERSION]) + struct.pack("<Q", min(s for s, _ in opened)))
        flags = bytes(8) + bytes(8) + struct.pack("<3Q", 0, 0, 0)
        for kind, payload in [(ord("B"), flags), *definitions]:
            f.write(struct.pack("<HB", len(payload), kind) + payload)
            written += 1
        ids: dict[tuple[int, int], int] = {}
        while True:
            best = None
            for k, (msg, _, last) in enumerate(heads):
                if msg is None:
                    continue
                t = _stamp(*msg)
                key = last if t is None else t
                if best is None or key < best[0]:
                    best = (key, k)
            if best is None:
                break
            head = heads[best[1]]
            kind, payload = head[0]
            t = _stamp(kind, payload)
            if t is not None:
                head[2] = t
            if kind == ord("A"):
                multi_id, msg_id = struct.unpack_from("<BH", payload)
                new = ids[(best[1], msg_id)] = len(ids)
                payload = struct.pack("<BH", multi_id, new) + payload[3:]
            elif kind in (ord("D"), ord("R")):
                at = 0 if kind == ord("D") else 1
                old = struct.unpack_from("<H", payload, at)[0]
                new = ids.get((best[1], old))
                if new is None:
                    raise ULogError(f"{paths[best[1]]}: data for msg_id {old}, never subscribed")
                payload = payload[:at] + struct.pack("<H", new) + payload[at + 2:]
            if kind != ord("S"):  # the sync markers of the inputs mark nothing in the join
                f.write(struct.pack("<HB", len(payload), kind) + payload)
                written += 1
            head[0] = next(head[1], None)
    return written
