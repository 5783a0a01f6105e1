"""The signing key file and the signature check (fcu/links/signing.py)."""

import os

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from fcu.links.signing import Signing, SigningError, load_key, now_ticks  # noqa: E402

KEY = bytes(range(32))


def test_a_key_file_holds_32_raw_bytes_or_64_hex_digits(tmp_path):
    (tmp_path / "raw").write_bytes(KEY)
    (tmp_path / "hex").write_text(KEY.hex() + "\n")
    (tmp_path / "short").write_bytes(KEY[:31])
    assert load_key(tmp_path / "raw") == KEY == load_key(tmp_path / "hex")
    with pytest.raises(SigningError, match="32 bytes or 64 hex"):
        load_key(tmp_path / "short")
    with pytest.raises(SigningError, match="No such file"):
        load_key(tmp_path / "missing")
    assert KEY.hex() not in repr(Signing(KEY)) and "sha256" in repr(Signing(KEY))


def _frames(key):
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.timestamp = key, True, now_ticks()
    return mav


def _parse(data):
    rx = mavlink2.MAVLink(None)
    rx.signing.secret_key, rx.signing.allow_unsigned_callback = b"\0" * 32, lambda *_: True
    return rx.parse_buffer(data)[0]


def test_check_refuses_unsigned_bad_and_replayed_and_a_forgery_does_not_lock_out():
    s = Signing(KEY)
    good, bad, plain = _frames(KEY), _frames(bytes(32)), _frames(None)
    first = good.param_set_encode(1, 1, b"QS_TILT_MAX", 30.0, 9).pack(good)
    second = good.param_set_encode(1, 1, b"QS_TILT_MAX", 31.0, 9).pack(good)
    assert s.check(_parse(plain.heartbeat_encode(6, 8, 0, 0, 0).pack(plain))) == "unsigned"
    # a forged frame with a huge timestamp and a wrong signature changes nothing ...
    bad.signing.timestamp = 2**47
    assert s.check(_parse(bad.param_set_encode(1, 1, b"QS_TILT_MAX", 1.0, 9).pack(bad))) == "bad signature"
    # ... so the real stream still gets through, in order; a replay does not
    assert s.check(_parse(first)) is None
    assert s.check(_parse(second)) is None
    assert s.check(_parse(first)) == "replay"
    # a new stream that starts more than a minute in the past is a replay too
    stale = _frames(KEY)
    stale.signing.timestamp = now_ticks() - 120 * 100_000
    stale.srcSystem = 200
    assert s.check(_parse(stale.heartbeat_encode(6, 8, 0, 0, 0).pack(stale))) == "replay"
