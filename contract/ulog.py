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
import re
import struct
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
