"""SITL fixtures: real processes on 127.0.0.1, ephemeral ports, stopped by PID at teardown."""

from __future__ import annotations

import random
import re
import socket
import threading
from pathlib import Path

import pytest

from gcs_tools.up import Child, cli_argv
from sim.scenario import scenario_text

PORT_LINE = re.compile(r"fcu: listening for the sim on udp:([\d.]+):(\d+)")


def scenario_file(tmp_path: Path, name: str = "practical", duration_s: float | None = None) -> str:
    text = scenario_text(name)
    if duration_s is not None:
        text = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {duration_s}", text)
        text = re.sub(r"(?m)^fitness_window_s = .*$", f"fitness_window_s = [0.0, {duration_s}]", text)
    path = tmp_path / f"{name}-{duration_s}.toml"
    path.write_text(text)
    return str(path)


@pytest.fixture
def procs():
    """Start children through this; every one is stopped by PID at teardown."""
    started: list[Child] = []

    def start(name: str, *args: str) -> Child:
        child = Child(name, cli_argv(*args), echo=False)
        started.append(child)
        return child

    yield start
    for c in started:
        c.stop(timeout_s=10.0)


def start_fcu(procs, scenario: str, *extra: str) -> tuple[Child, int]:
    """An fcu on a free port; without Zenoh unless ``extra`` asks for it (tests run many)."""
    if not any(a.startswith("--zenoh") for a in extra):
        extra = (*extra, "--no-zenoh")
    if not any(a.startswith("--gcs") for a in extra):
        extra = (*extra, "--gcs-bind", "udp:127.0.0.1:0", "--gcs", "udp:127.0.0.1:9")
    fcu = procs("fcu", "fcu", "--scenario", scenario, "--sim", "udp:127.0.0.1:0", *extra)
    m = fcu.wait_line(PORT_LINE, 30.0)
    assert m is not None, fcu.lines
    return fcu, int(m.group(2))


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
