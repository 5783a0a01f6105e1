"""SITL fixtures: real processes on 127.0.0.1, ephemeral ports, stopped by PID at teardown."""

from __future__ import annotations

import os
import random
import socket
import threading
import time
from pathlib import Path

import pytest

from contract.urls import SIM_PORT_LINE
from gcs_tools.launch.stack import Child, Stack
from sim.scenario import scenario_variant

PORT_LINE = SIM_PORT_LINE  # group 1 host, group 2 port


def scenario_file(tmp_path: Path, name: str = "practical", duration_s: float | None = None) -> str:
    """A shipped scenario (or a file) written to tmp_path, shortened to ``duration_s`` (s)
    with the fitness window over all of it."""
    changes = {} if duration_s is None else {"duration_s": duration_s,
                                             "metrics.fitness_window_s": [0.0, duration_s]}
    path = tmp_path / f"{Path(name).stem}-{duration_s}.toml"
    path.write_text(scenario_variant(name, **changes))
    return str(path)


def read_record(path: Path) -> dict[str, list[dict]]:
    """A `quadsitl record` JSONL file: quadsitl/<sysid>/<key> -> its samples in arrival order."""
    import json

    out: dict[str, list[dict]] = {}
    for line in Path(path).read_text().splitlines():
        d = json.loads(line)
        out.setdefault(d.pop("key"), []).append(d)
    return out


@pytest.fixture
def procs():
    """Start `quadsitl` children through this (``procs(name, *cli_args)``); every one is
    stopped by PID at teardown, last started first. ``procs.stack`` is the Stack."""
    # pytest handles Ctrl-C itself; the stack only stops the children at teardown
    with Stack(echo=False, interrupt=True) as stack:

        def start(name: str, *args: str) -> Child:
            return stack.start_cli(name, *args)

        start.stack = stack
        yield start


def start_fcu(procs, scenario: str, *extra: str) -> tuple[Child, int]:
    """An fcu on a free port; without Zenoh unless ``extra`` asks for it (tests run many),
    with a ground link on a free port unless ``extra`` sets one."""
    if not any(a.startswith("--zenoh") for a in extra):
        extra = (*extra, "--no-zenoh")
    if not any(a.startswith("--gcs") for a in extra):
        extra = (*extra, "--gcs-bind", "udp:127.0.0.1:0", "--gcs", "udp:127.0.0.1:9")
    fcu, sim_port, _ = procs.stack.start_fcu(scenario, extra)
    return fcu, sim_port


class LossyRelay:
    """A UDP relay between the sim and the fcu that drops, duplicates and reorders."""

    def __init__(self, fcu_port: int, *, drop: float, dup: float, reorder: float, seed: int = 7):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self.fcu = ("127.0.0.1", fcu_port)
        self.sim = None
        self.rng = random.Random(seed)
        self.drop, self.dup, self.reorder = drop, dup, reorder
        self.held: dict = {}
        self.counts = {"forwarded": 0, "dropped": 0, "duplicated": 0, "reordered": 0}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(5.0)
        self.sock.close()

    def _send(self, data, dest):
        r = self.rng.random()
        if r < self.drop:
            self.counts["dropped"] += 1
            return
        if r < self.drop + self.reorder and dest not in self.held:
            self.held[dest] = data  # released after the next datagram to the same side
            self.counts["reordered"] += 1
            return
        self.sock.sendto(data, dest)
        self.counts["forwarded"] += 1
        if dest in self.held:
            self.sock.sendto(self.held.pop(dest), dest)
        if self.rng.random() < self.dup:
            self.sock.sendto(data, dest)
            self.counts["duplicated"] += 1

    def _run(self):
        for _ in range(10_000_000):
            if self._stop.is_set():
                return
            try:
                data, addr = self.sock.recvfrom(4096)
            except TimeoutError:
                for dest in list(self.held):  # nothing else is coming: let held ones go
                    self.sock.sendto(self.held.pop(dest), dest)
                continue
            if addr == self.fcu:
                if self.sim is not None:
                    self._send(data, self.sim)
            else:
                self.sim = addr
                self._send(data, self.fcu)


@pytest.fixture
def px4_default_ports():
    """Held while a test binds PX4's fixed multi-vehicle ports (18570+N, 14540+N, 14550):
    an exclusive lock shared by every pytest worker on this machine, so two test files on
    two workers never take them from each other (bounded: a test waits at most 600 s)."""
    import fcntl
    import tempfile

    path = os.path.join(tempfile.gettempdir(), "quadsitl-px4-default-ports.lock")
    with open(path, "w") as fh:
        end = time.monotonic() + 600.0
        while True:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > end:
                    raise TimeoutError(f"{path}: held by another test for 600 s") from None
                time.sleep(0.1)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
