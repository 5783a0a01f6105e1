"""One launcher for the fcu, the sim and their helpers as child processes.

``Stack`` starts children (stdout and stderr merged, echoed with a prefix, scanned for lines),
waits for the fcu's port lines (contract.urls: the fcu prints its ground-link port before
its sim port, so once the sim port is there the ground port is too), forwards SIGINT and
SIGTERM to its children while it runs, and on exit stops every child by PID, SIGTERM then
SIGKILL, in reverse order of start::

    with Stack(echo=True) as st:
        fcu, sim_port, gcs_port = st.start_fcu(scenario, extra=["--no-zenoh"])
        sim = st.start_sim(scenario, sim_port, speed=0.0, extra=["--no-zenoh"])
        st.wait(sim, 600.0)
    fcu.stats, sim.stats  # what each wrote with --stats-json (stats=True), else None
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from contract.urls import GCS_PORT_LINE, SIM_PORT_LINE

COLD_START_S = 240.0  # the bound on an fcu's start on a cold numba cache (start_fcu)


class StackError(RuntimeError):
    """A child did not start as expected (its last lines are in the message)."""


class Tail:
    """The last ``keep`` lines a child printed, indexed as if every line were kept: ``len``
    counts every line ever printed, so ``lines[since:]`` (with ``since`` an earlier
    ``len``) is what came after, and ``lines[-5:]`` the last five. Lines older than the
    last ``keep`` are gone (a vehicle left running for days prints without end). Safe to read
    while the reader thread appends: every read works on a snapshot taken under a lock."""

    def __init__(self, keep: int = 10_000) -> None:
        import collections

        self._kept: collections.deque[str] = collections.deque(maxlen=keep)
        self.dropped = 0  # lines printed before the oldest kept one
        self._lock = threading.Lock()

    def append(self, line: str) -> None:
        with self._lock:
            if len(self._kept) == self._kept.maxlen:
                self.dropped += 1
            self._kept.append(line)

    def _snapshot(self) -> tuple[list[str], int]:
        with self._lock:
            return list(self._kept), self.dropped

    def __len__(self) -> int:
        with self._lock:
            return self.dropped + len(self._kept)

    def __iter__(self):
        return iter(self._snapshot()[0])

    def __reversed__(self):
        return reversed(self._snapshot()[0])

    def __getitem__(self, i):
        kept, dropped = self._snapshot()
        n = dropped + len(kept)
        if isinstance(i, slice):
            start, stop, step = i.indices(n)
            if step != 1:
                raise ValueError("Tail slices take no step")
            return kept[max(start - dropped, 0):max(stop - dropped, 0)]
        j = (i if i >= 0 else n + i) - dropped
        if not 0 <= j < len(kept):
            raise IndexError(f"line {i} is not kept (lines {dropped}..{n - 1} are)")
        return kept[j]

    def __repr__(self) -> str:
        kept, dropped = self._snapshot()
        return f"Tail({kept!r}, dropped={dropped})"


class Child:
    """A child process whose stdout is echoed with a prefix and scanned for a line (the last
    10 000 kept, in ``lines``: a Tail)."""

    def __init__(self, name: str, argv: list[str], *, echo: bool = True, cpu: int | None = None,
                 stdin: bool = False, cwd: str | None = None) -> None:
        self.name = name
        self.argv = argv
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     stdin=subprocess.PIPE if stdin else subprocess.DEVNULL, text=True, bufsize=1,
                                     cwd=cwd)
        if cpu is not None:
            # pinned from the parent once started (a preexec_fn can deadlock the child while
            # other threads of this process, the stdout readers, hold locks: Python's docs)
            os.sched_setaffinity(self.proc.pid, {cpu})
        self.lines = Tail()
        self.stats_path: Path | None = None  # its --stats-json file, if it was given one
        self.stats: dict | None = None  # that file's content once stopped (None: not written)
        self._cv = threading.Condition()
        self._echo = echo
        self._signalled = False
        self._reader = threading.Thread(target=self._read, name=f"{name}-stdout", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            with self._cv:
                self.lines.append(line)
                self._cv.notify_all()
            if self._echo:
                print(f"[{self.name}] {line}", file=sys.stderr, flush=True)

    def send(self, line: str) -> int:
        """Write one line to its stdin (started with stdin=True); returns how many lines it
        has printed so far (to wait for what comes after)."""
        with self._cv:
            seen = len(self.lines)
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return seen

    def wait_line(self, pattern: re.Pattern, timeout_s: float, since: int = 0) -> re.Match | None:
        """The first line from line ``since`` on that matches, waiting up to timeout_s (s)."""
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while True:
                for line in self.lines[since:]:
                    m = pattern.search(line)
                    if m:
                        return m
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None and not self._reader.is_alive():
                    return None
                self._cv.wait(min(left, 0.1))

    def wait(self, timeout_s: float) -> int:
        """Wait up to timeout_s (s) for the process to exit (subprocess.TimeoutExpired if it
        does not), then for its output to be read to the end: ``lines`` is complete."""
        rc = self.proc.wait(timeout_s)
        self._reader.join(timeout_s)
        return rc

    def signal(self, signum: int = signal.SIGTERM) -> None:
        """Ask it to stop (SIGTERM or SIGINT: our processes take both alike), once: a second
        signal would find the sim's default handlers back while it writes its log on the way
        out, and kill it there (a truncated sim_log.csv)."""
        if not self._signalled and self.proc.poll() is None:
            self._signalled = True
            self.proc.send_signal(signum)

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM by PID (unless already signalled), then SIGKILL if it does not go within
        timeout_s (s); returns the exit code. Reads its --stats-json file, if any, into
        ``stats``."""
        if self.proc.poll() is None:
            self.signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout_s)
        self._reader.join(timeout_s)
        if self.stats is None and self.stats_path is not None:
            self.stats = read_stats(self.stats_path)
        return self.proc.returncode


def read_stats(path: Path) -> dict | None:
    """A --stats-json file, or None if it was not written (or is not JSON)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def cli_argv(*args: str) -> list[str]:
    """The `quadsitl` command line with this interpreter."""
    return [sys.executable, "-m", "gcs_tools.cli", *args]


def port_free(port: int, host: str = "127.0.0.1", kind: int = socket.SOCK_DGRAM) -> bool:
    """Whether (host, port) can be bound now (UDP by default; ``kind`` SOCK_STREAM for TCP)."""
    with socket.socket(socket.AF_INET, kind) as s:
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as a listener would
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def free_port(host: str = "127.0.0.1", kind: int = socket.SOCK_DGRAM) -> int:
    """A port the system says is free now (UDP by default), for a child to bind next."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def zenoh_endpoint() -> str:
    """tcp/127.0.0.1:7447 if it is free (so `quadsitl watch` finds it by default), else a
    free port."""
    for port in (7447, 0):
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as a listener would
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return f"tcp/127.0.0.1:{s.getsockname()[1]}"
    raise RuntimeError("no free TCP port for zenoh")


class Stack:
    """Children started together and stopped together (a context manager).

    Parameters
    ----------
    echo : echo every child's lines to stderr, prefixed with its name (default for all).
    cpu : pin every child to this CPU (None: not pinned).
    interrupt : after forwarding SIGINT/SIGTERM to the children, raise KeyboardInterrupt
        in the main thread so the with-block unwinds; False: only forward and let the
        caller see the children exit (``interrupted`` says a signal came).
    stop_timeout_s : per child, from SIGTERM to SIGKILL (s).
    """

    def __init__(self, *, echo: bool = False, cpu: int | None = None, interrupt: bool = True,
                 stop_timeout_s: float = 10.0) -> None:
        self.echo = echo
        self.cpu = cpu
        self.interrupt = interrupt
        self.stop_timeout_s = stop_timeout_s
        self.children: list[Child] = []
        self.exit_codes: dict[str, int | None] = {}
        self.interrupted: int | None = None  # the signal number forwarded, if any
        self._old: dict[int, object] = {}
        self._tmp: tempfile.TemporaryDirectory | None = None
        self._warmup: Child | bool | None = None  # the sim's cold-cache compile (start_fcu); False: none needed

    # -- lifetime ------------------------------------------------------------------------
    def __enter__(self) -> Stack:
        if threading.current_thread() is threading.main_thread():
            self._old = {s: signal.signal(s, self._forward) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.stop_all()
        finally:
            for s, h in self._old.items():
                signal.signal(s, h)
            self._old = {}
            if self._tmp is not None:
                self._tmp.cleanup()
                self._tmp = None

    def _forward(self, signum, frame) -> None:
        first = self.interrupted is None
        self.interrupted = signum
        for c in self.children:
            c.signal(signum)
        if self.interrupt and first:
            raise KeyboardInterrupt

    def stop(self, child: Child) -> int:
        """Stop one child now (SIGTERM, then SIGKILL); its exit code."""
        rc = child.stop(self.stop_timeout_s)
        self.exit_codes[child.name] = rc
        return rc

    def stop_together(self, children) -> dict[str, int]:
        """SIGTERM to each of ``children`` at once, then each waited for (and SIGKILLed as
        ``stop`` does): processes that write their logs on the way out write them side by
        side. Their exit codes by name."""
        for c in children:
            c.signal(signal.SIGTERM)
        return {c.name: self.stop(c) for c in children}

    def stop_all(self) -> None:
        """Every child by PID, last started first."""
        for c in self.children[::-1]:
            self.stop(c)

    def wait(self, child: Child, timeout_s: float) -> int | None:
        """Wait up to timeout_s (s) for a child to exit by itself; its exit code, or None."""
        try:
            return child.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stats_file(self, name: str) -> Path:
        """A fresh path for a child's --stats-json, removed with the stack."""
        if self._tmp is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="quadsitl-stack-")
        return Path(self._tmp.name) / f"{name}-{len(self.children)}.json"

    # -- starting ------------------------------------------------------------------------
    def start(self, name: str, argv: list[str], *, echo: bool | None = None, cpu: int | None = None,
              stdin: bool = False, cwd: str | None = None) -> Child:
        """Any child process; stopped with the stack."""
        child = Child(name, argv, echo=self.echo if echo is None else echo,
                      cpu=self.cpu if cpu is None else cpu, stdin=stdin, cwd=cwd)
        self.children.append(child)
        return child

    def start_cli(self, name: str, *args: str, stats: bool = False, **kw) -> Child:
        """A `quadsitl` subcommand; with ``stats`` it is given a --stats-json file, read into
        ``child.stats`` when it is stopped."""
        path = self.stats_file(name) if stats else None
        child = self.start(name, cli_argv(*args, *(["--stats-json", str(path)] if path else [])), **kw)
        child.stats_path = path
        return child

    def start_fcu(self, scenario: str, extra: list[str] | tuple[str, ...] = (), *, name: str = "fcu",
                  sim_url: str = "udp:127.0.0.1:0", stats: bool = False, timeout_s: float = 30.0,
                  **kw) -> tuple[Child, int, int | None]:
        """`quadsitl fcu --scenario SCENARIO --sim udp:127.0.0.1:0 EXTRA...`, waited for until
        it prints its sim port. Returns (child, sim_port, gcs_port or None without a ground
        link). StackError if it does not get that far within timeout_s (s)."""
        from gcs_tools.kernel_warmup import core_is_cold

        if core_is_cold():
            # a cold numba cache: the fcu compiles its core before it binds (about 3 s alone,
            # far more with both cores busy: a fresh clone's test run starts two at once)
            timeout_s = max(timeout_s, COLD_START_S)
        fcu = self.start_cli(name, "fcu", "--scenario", scenario, "--sim", sim_url, *extra, stats=stats, **kw)
        if self._warmup is None:
            # a cold numba cache: the plant compiles now, while the fcu compiles its core
            # (gcs_tools.kernel_warmup), not after it; the first sim waits for it (start_sim)
            from gcs_tools.kernel_warmup import sim_is_cold, sim_warmup_argv

            self._warmup = (self.start("sim-warmup", sim_warmup_argv(scenario), echo=False, cpu=kw.get("cpu"))
                            if sim_is_cold() else False)
        m_sim = fcu.wait_line(SIM_PORT_LINE, timeout_s)
        if m_sim is None:
            raise StackError(f"the {name} did not start: " + " | ".join(fcu.lines[-5:]))
        m_gcs = fcu.wait_line(GCS_PORT_LINE, 0.0)  # printed before the sim port, if at all
        return fcu, int(m_sim.group(2)), int(m_gcs.group(2)) if m_gcs else None

    def start_sim(self, scenario: str, sim_port: int, speed: float = 0.0,
                  extra: list[str] | tuple[str, ...] = (), *, name: str = "sim", host: str = "127.0.0.1",
                  stats: bool = False, **kw) -> Child:
        """`quadsitl sim --scenario SCENARIO --fcu udp:HOST:SIM_PORT --speed SPEED EXTRA...`."""
        if self._warmup:  # its compile, started with the fcu: finished by now, or soon
            self.wait(self._warmup, 120.0)
        return self.start_cli(name, "sim", "--scenario", scenario, "--fcu", f"udp:{host}:{sim_port}",
                              "--speed", repr(float(speed)), *extra, stats=stats, **kw)


# --- the fcu's stop line, until every fcu writes --stats-json ---------------------------------
_FCU_STOP = re.compile(
    r"fcu: stopped: (\d+) steps to t = ([\d.]+) s in ([\d.]+) s wall, (\d+) duplicates answered from cache, "
    r"(\d+) stale dropped, (\d+) rejected, (?:(\d+) from other addresses, )?(\d+) sim restarts, "
    r"(\d+) handler errors")


def fcu_stats(child: Child) -> dict | None:
    """The fcu's stop statistics: its --stats-json file if it wrote one, else read from its
    stop line (the keys both have in common); None if neither is there."""
    if child.stats is not None:
        return child.stats
    m = next((m for line in reversed(child.lines) if (m := _FCU_STOP.search(line))), None)
    if m is None:
        return None
    steps, t_end, wall, dup, stale, rej, foreign, restarts, errors = m.groups()
    return {"steps": int(steps), "t_end_s": float(t_end), "wall_s": float(wall), "duplicates": int(dup),
            "stale": int(stale), "rejected": int(rej), "foreign": int(foreign or 0),
            "restarts": int(restarts), "handler_errors": int(errors)}
