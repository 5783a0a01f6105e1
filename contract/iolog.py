"""Errors an I/O shell keeps going through (a send to a port nobody listens on, an ICMP
unreachable, a refused datagram), counted and logged at a bounded rate: never silenced,
never a flood. One standard for every shell (the fcu's sim and ground sockets, the
PX4-plant link, the sim's lockstep socket)."""

from __future__ import annotations

import time
from collections.abc import Callable


class ErrorLog:
    """``note(what, exc)``: count it under ``what``; log the first ``first`` of each kind,
    then at most one line per ``every_s`` (wall) per kind, saying how many came since.

    counts : errors by kind, for the stop statistics.
    """

    def __init__(self, log: Callable[[str], None], prefix: str, *, first: int = 3, every_s: float = 10.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.log, self.prefix, self.first, self.every_s, self.clock = log, prefix, first, every_s, clock
        self.counts: dict[str, int] = {}
        self._logged_at: dict[str, float] = {}
        self._since: dict[str, int] = {}

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def note(self, what: str, exc: BaseException | str) -> None:
        n = self.counts[what] = self.counts.get(what, 0) + 1
        now = self.clock()
        if n <= self.first:
            self._logged_at[what] = now
            self.log(f"{self.prefix}: {what}: {exc}" + (" (further ones are counted, one line per "
                                                        f"{self.every_s:g} s)" if n == self.first else ""))
            return
        self._since[what] = self._since.get(what, 0) + 1
        if now - self._logged_at.get(what, -1e18) >= self.every_s:
            self.log(f"{self.prefix}: {what}: {exc} ({self._since[what]} since the last line, {n} in all)")
            self._logged_at[what] = now
            self._since[what] = 0


class DatagramShell:
    """The one standard for a UDP shell (an ``asyncio.DatagramProtocol``, or a socket read by
    hand: ``feed``): every datagram goes to ``handle(data, addr)``, which returns the
    ``(data, addr)`` pairs to send back; an exception there is counted (``errors``) and logged
    at a bounded rate, never escapes the receive loop; a send that fails and a socket error
    (ICMP unreachable, ECONNREFUSED) are counted in ``socket_errors`` and logged at a bounded
    rate, never silenced. Subclasses write ``handle`` and nothing else of this.

    Used by the fcu's sim and ground sockets, its PX4-plant UDP link and its --spin reader.
    """

    def __init__(self, log: Callable[[str], None], prefix: str) -> None:
        self.transport = None
        self.errors = 0
        self.socket_errors = ErrorLog(log, prefix)
        self.handler_errors = ErrorLog(log, prefix)

    # asyncio.DatagramProtocol's interface
    def connection_made(self, transport) -> None:
        self.transport = transport

    def connection_lost(self, exc) -> None:
        if exc is not None:
            self.socket_errors.note("socket closed", exc)

    def error_received(self, exc) -> None:
        self.socket_errors.note("socket error", exc)

    def datagram_received(self, data: bytes, addr) -> None:
        try:
            replies = self.handle(data, addr)
        except Exception as exc:  # noqa: BLE001 - one datagram never stops the link
            self.errors += 1
            self.handler_errors.note("error handling a datagram", f"from {addr}: {exc!r}")
            return
        self.send(replies or ())

    def send(self, pairs) -> None:
        for data, addr in pairs:
            try:
                self.transport.sendto(data, addr)
            except OSError as exc:
                self.socket_errors.note(f"send to {addr[0]}:{addr[1]} failed", exc)

    def handle(self, data: bytes, addr):  # pragma: no cover - the subclass's
        raise NotImplementedError
