"""MAVLink 2 message signing for the ground link (the MAVLink signing protocol).

A signed frame ends with link_id (1 byte), a 48-bit timestamp (10 us units since
2015-01-01 UTC) and the first 6 bytes of SHA-256(key + the frame up to the signature).
Incoming frames are checked here rather than by pymavlink's parser, which records a
stream's timestamp before it has checked the signature: one forged frame with a large
timestamp would then lock the real ground station out. Here a timestamp only counts once its
signature is good; it must then be newer than the stream's last (a replay is refused), and
a new stream may start at most a minute behind our clock.

The key is never logged or printed: ``repr`` shows its SHA-256 prefix only.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from dataclasses import dataclass, field
from pathlib import Path

EPOCH_2015_S = 1420070400  # 2015-01-01T00:00:00Z
TICKS_PER_S = 100_000  # 10 us
NEW_STREAM_WINDOW = 60 * TICKS_PER_S


class SigningError(ValueError):
    pass


def load_key(path: str | Path) -> bytes:
    """A 32-byte secret key from a file: 32 raw bytes, or 64 hex digits (a newline allowed)."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise SigningError(f"--signing-key {path}: {exc.strerror or exc}") from None
    if len(raw) == 32:
        return raw
    text = raw.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise SigningError(f"--signing-key {path}: expected 32 bytes or 64 hex digits, got {len(raw)} bytes")


def now_ticks() -> int:
    return int((time.time() - EPOCH_2015_S) * TICKS_PER_S)


@dataclass
class Signing:
    """The signing state of one link: the key, our outgoing stream, the streams we heard."""

    key: bytes
    link_id: int = 0
    trusted: bool = False  # SETUP_SIGNING may change the key on this link
    streams: dict = field(default_factory=dict)  # (link_id, sys, comp) -> last good timestamp
    good: int = 0
    refused_unsigned: int = 0
    refused_bad: int = 0
    refused_replay: int = 0

    def __post_init__(self) -> None:
        if len(self.key) != 32:
            raise SigningError("a signing key has 32 bytes")

    def __repr__(self) -> str:
        return f"Signing(key sha256 {hashlib.sha256(self.key).hexdigest()[:8]}..., link_id {self.link_id})"

    def apply_outgoing(self, mav) -> None:
        """Sign what this pymavlink MAVLink object sends. Its parser is told to let every
        frame through: check() decides."""
        mav.signing.secret_key = self.key
        mav.signing.link_id = self.link_id
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = max(mav.signing.timestamp, now_ticks())
        mav.signing.allow_unsigned_callback = lambda _mav, _msg_id: True

    def check(self, msg) -> str | None:
        """None if msg is signed with our key and new (its timestamp is then recorded);
        else why not: "unsigned", "bad signature" or "replay"."""
        buf = bytes(msg.get_msgbuf())
        # the frame's own header says whether it is signed (MAVLINK_IFLAG_SIGNED)
        if len(buf) < 10 + 2 + 13 or buf[0] != 0xFD or not buf[2] & 0x01:
            return "unsigned"
        link_id = buf[-13]
        ts = int.from_bytes(buf[-12:-6], "little")
        expect = hashlib.sha256(self.key + buf[:-6]).digest()[:6]
        if not hmac.compare_digest(expect, buf[-6:]):
            return "bad signature"
        stream = (link_id, msg.get_srcSystem(), msg.get_srcComponent())
        last = self.streams.get(stream)
        if (last is not None and ts <= last) or (last is None and ts + NEW_STREAM_WINDOW < now_ticks()):
            return "replay"
        self.streams[stream] = ts
        self.good += 1
        return None

    def count(self, why: str) -> None:
        """A refusal, by reason."""
        if why == "unsigned":
            self.refused_unsigned += 1
        elif why == "bad signature":
            self.refused_bad += 1
        else:
            self.refused_replay += 1

    @property
    def refused(self) -> int:
        return self.refused_unsigned + self.refused_bad + self.refused_replay
