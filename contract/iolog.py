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
