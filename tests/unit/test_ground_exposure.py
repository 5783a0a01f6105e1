"""A ground link that lets no one in (issue 21): a bind outside loopback needs a signing key
or an explicit --insecure, for `quadsitl fcu` and `quadsitl up`; with signing on, unsigned
senders never displace a signed station from the telemetry peers."""

from __future__ import annotations

import subprocess
import sys

import pytest

from contract.codec import Codec
from contract.codec import mavlink as M
from fcu.config import ConfigError, preset
from fcu.flight import FlightCore
from fcu.links.ground import GroundLink
from fcu.links.ground.link import MAX_PEERS
from fcu.links.signing import Signing, now_ticks
from gcs_tools.launch.fcu_main import check_exposure, is_loopback

KEY = bytes(range(32))


@pytest.mark.parametrize("host, loopback", [("127.0.0.1", True), ("127.3.0.9", True), ("::1", True),
                                            ("localhost", True), ("0.0.0.0", False), ("::", False),
                                            ("192.168.1.5", False), ("vehicle.lan", False)])
def test_loopback_is_only_this_machine(host, loopback):
    assert is_loopback(host) is loopback


def test_a_bind_outside_loopback_needs_a_key_or_insecure():
    check_exposure(("127.0.0.1", 14580), signed=False, insecure=False)
    check_exposure(None, signed=False, insecure=False)  # no ground link
    with pytest.raises(ConfigError, match="--signing-key FILE .* or --insecure"):
        check_exposure(("0.0.0.0", 14580), signed=False, insecure=False)
    check_exposure(("0.0.0.0", 14580), signed=True, insecure=False)
    check_exposure(("0.0.0.0", 14580), signed=False, insecure=True)


def _cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gcs_tools.cli", *args], capture_output=True, text=True,
                          timeout=120, stdin=subprocess.DEVNULL)


def test_the_fcu_and_up_refuse_an_unsigned_network_bind_before_anything_starts():
    # the refusal comes before any socket is bound (this test binds nothing outside loopback)
    fcu = _cli("fcu", "--preset", "practical", "--gcs-bind", "udp:0.0.0.0:0", "--no-zenoh")
    assert fcu.returncode == 2 and "--signing-key FILE" in fcu.stderr and "--insecure" in fcu.stderr, fcu.stderr
    assert "listening" not in fcu.stdout + fcu.stderr
    up = _cli("up", "--ground-host", "0.0.0.0", "--duration", "1", "--no-zenoh")
    assert up.returncode == 2 and "--signing-key FILE" in up.stderr, up.stderr
    assert "sim" not in up.stdout  # nothing started


class _Station:
    def __init__(self, link, port: int, key: bytes | None) -> None:
        self.link, self.addr = link, ("127.0.0.1", port)
        self.mav = M.MAVLink(None, srcSystem=200 + port % 50, srcComponent=190)
        if key is not None:
            self.mav.signing.secret_key, self.mav.signing.sign_outgoing = key, True
            self.mav.signing.timestamp = now_ticks()
            self.mav.signing.link_id = port % 256

    def heartbeat(self, t_us: int) -> None:
        msg = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        self.link.datagram_received(msg.pack(self.mav), self.addr, t_us)


def test_unsigned_senders_never_displace_a_signed_station():
    # GIVEN a signed link and one signed ground station heard first
    link = GroundLink(FlightCore(preset("practical")), Codec(1, 1), signing=Signing(KEY))
    signed = _Station(link, 14550, KEY)
    signed.heartbeat(1000)
    assert link.peers[signed.addr].signed
    # WHEN 3 x MAX_PEERS unsigned senders (read-only heartbeats, which signing lets through)
    # come from as many ports, after it
    for k in range(3 * MAX_PEERS):
        _Station(link, 20000 + k, None).heartbeat(2000 + k)
    # THEN the signed station still gets telemetry; the peers stay bounded
    assert signed.addr in link.peers and len(link.peers) == MAX_PEERS
    # ... and with every place a signed station's, an unsigned newcomer is not taken
    for k in range(MAX_PEERS - 1):
        _Station(link, 30000 + k, KEY).heartbeat(100_000 + k)
    assert all(p.signed for p in link.peers.values())
    _Station(link, 40000, None).heartbeat(200_000)
    assert ("127.0.0.1", 40000) not in link.peers and signed.addr in link.peers


def test_without_signing_the_longest_silent_peer_makes_room():
    link = GroundLink(FlightCore(preset("practical")), Codec(1, 1))
    first = _Station(link, 14550, None)
    first.heartbeat(1000)
    for k in range(MAX_PEERS):
        _Station(link, 20000 + k, None).heartbeat(2000 + k)
    assert first.addr not in link.peers and len(link.peers) == MAX_PEERS
