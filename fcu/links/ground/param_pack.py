"""The parameters as one packed file, ArduPilot's ``@PARAM/param.pck`` (served over FTP).

MAVProxy's param module asks for ``@PARAM/param.pck?withdefaults=1`` before falling back to
PARAM_REQUEST_LIST, and QGroundControl does for ArduPilot firmware; one FTP download is
much quicker than a PARAM_VALUE per parameter. The format (ArduPilot's
AP_Filesystem_Param, as MAVProxy's lib/param_ftp.py reads it): a header of uint16 magic
(0x671b; 0x671c with defaults), the number of parameters in the file and the total; then per
parameter a type byte (low nibble: 1 int8, 2 int16, 3 int32, 4 float; high nibble flags,
bit 0: a default follows), a byte (high nibble: name length - 1, low nibble: how many
leading characters it shares with the previous name, at most 15), the rest of the name,
the value (little-endian) and, flagged, the default. Zero bytes between entries are padding.
Every parameter here is a float (MAV_PARAM_TYPE_REAL32), in the order PARAM_VALUE indexes
them; the default is the start-up value, written only where it differs from the value
(a reader takes the value as the default otherwise).
"""

from __future__ import annotations

import math
import struct

PATH = "/@PARAM/param.pck"
MAGIC, MAGIC_DEFAULTS = 0x671B, 0x671C
TYPE_FLOAT = 4
FLAG_DEFAULT = 1


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def encode_param_pack(entries: list[tuple[str, float, float]], *, with_defaults: bool) -> bytes:
    """``entries``: (id, value, start-up value) in index order -> the file's bytes."""
    out = bytearray(struct.pack("<HHH", MAGIC_DEFAULTS if with_defaults else MAGIC, len(entries), len(entries)))
    last = b""
    for pid, value, default in entries:
        name = pid.encode()
        if not 1 <= len(name) <= 16:
            raise ValueError(f"parameter id {pid!r}: 1..16 characters")
        common = 0
        while common < min(len(last), len(name) - 1, 15) and last[common] == name[common]:
            common += 1
        flags = FLAG_DEFAULT if with_defaults and not _same(value, default) else 0
        out += bytes([TYPE_FLOAT | flags << 4, (len(name) - common - 1) << 4 | common])
        out += name[common:] + struct.pack("<f", value)
        if flags:
            out += struct.pack("<f", default)
        last = name
    return bytes(out)


class ParamPackFile:
    """``@PARAM/param.pck`` of a ParamProtocol, made when a client opens it (the values then;
    the start-up values as defaults). Called with the query of the path: ``withdefaults=1``
    adds the defaults."""

    def __init__(self, params) -> None:
        self.params = params
        self.startup = {s.id: params.value(s) for s in params.specs}

    def __call__(self, query: str = "") -> bytes:
        options = dict(kv.partition("=")[::2] for kv in query.split("&") if kv)
        entries = [(s.id, self.params.value(s), self.startup[s.id]) for s in self.params.specs]
        return encode_param_pack(entries, with_defaults=options.get("withdefaults") == "1")
