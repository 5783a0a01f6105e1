"""`quadsitl up`: the fcu and the sim as two child processes, wired on free ports.

The fcu binds an ephemeral port and prints it; the sim is pointed at it. Ctrl-C is
forwarded to both; both are stopped by PID at the end; the exit code is non-zero if either
failed. With ``--out DIR`` the sim's state/truth log and the fcu's log are joined on
time_usec into the same summary.json and CSV as `quadsitl paper`.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from contract.csvlog import read_rows

_PORT_LINE = re.compile(r"fcu: listening for the sim on udp:([\d.]+):(\d+)")


class Child:
    """A child process whose stdout is echoed with a prefix and scanned for a line."""

    def __init__(self, name: str, argv: list[str], *, echo: bool = True, cpu: int | None = None,
                 stdin: bool = False, cwd: str | None = None) -> None:
        self.name = name
        preexec = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     stdin=subprocess.PIPE if stdin else subprocess.DEVNULL, text=True, bufsize=1,
                                     preexec_fn=preexec, cwd=cwd)
        self.lines: list[str] = []
        self._cv = threading.Condition()
        self._echo = echo
        self._reader = threading.Thread(target=self._read, daemon=True)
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
        """The first line from line ``since`` on that matches, waiting up to timeout_s."""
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

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM by PID, then SIGKILL if it does not go; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout_s)
        self._reader.join(timeout_s)
        return self.proc.returncode


def cli_argv(*args: str) -> list[str]:
    return [sys.executable, "-m", "gcs_tools.cli", *args]


def zenoh_endpoint() -> str:
    """tcp/127.0.0.1:7447 if it is free (so `quadsitl watch` finds it by default), else a
    free port."""
    import socket

    for port in (7447, 0):
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as a listener would
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return f"tcp/127.0.0.1:{s.getsockname()[1]}"
    raise RuntimeError("no free TCP port for zenoh")


def run_up(scenario_path: str, *, speed: float, out: Path | None, echo: bool = True,
           extra_fcu: list[str] = (), extra_sim: list[str] = (), pin_cpu: int | None = None,
           max_wall_s: float = 3600.0, zenoh: bool = True, zenoh_ep: str | None = None) -> dict:
    """Start, wire, wait, stop. Returns {"sim_rc", "fcu_rc", "port", "wall_s", "summary"?}.
    With ``zenoh`` the fcu listens on a Zenoh endpoint (printed) that the sim connects to."""
    logs = out if out is not None else None
    if logs is not None:
        logs.mkdir(parents=True, exist_ok=True)
    zargs_fcu, zargs_sim = ["--no-zenoh"], ["--no-zenoh"]
    if zenoh:
        ep = zenoh_ep or zenoh_endpoint()
        zargs_fcu, zargs_sim = ["--zenoh-listen", ep], ["--zenoh-connect", ep]
        if echo:
            print(f"up: zenoh on {ep} (watch it: quadsitl watch --zenoh-connect {ep})",
                  file=sys.stderr, flush=True)
    fcu_argv = cli_argv("fcu", "--scenario", scenario_path, "--sim", "udp:127.0.0.1:0", *zargs_fcu,
                        *extra_fcu)
    if logs is not None:
        fcu_argv += ["--log", str(logs / "fcu_log.csv")]
    fcu = Child("fcu", fcu_argv, echo=echo, cpu=pin_cpu)
    sim = None
    interrupted = {"flag": False}

    def forward(signum, frame):
        interrupted["flag"] = True
        for c in (fcu, sim):
            if c is not None and c.proc.poll() is None:
                c.proc.send_signal(signal.SIGINT)

    old = signal.signal(signal.SIGINT, forward)
    t0 = time.monotonic()
    result: dict = {}
    try:
        m = fcu.wait_line(_PORT_LINE, 30.0)
        if m is None:
            raise RuntimeError("the fcu did not start: " + " | ".join(fcu.lines[-5:]))
        port = int(m.group(2))
        result["port"] = port
        if echo:
            print(f"up: fcu on udp:127.0.0.1:{port} (pid {fcu.proc.pid})", file=sys.stderr, flush=True)
        sim_argv = cli_argv("sim", "--scenario", scenario_path, "--fcu", f"udp:127.0.0.1:{port}",
                            "--speed", repr(speed), *zargs_sim, *extra_sim)
        if logs is not None:
            sim_argv += ["--log", str(logs / "sim_log.csv")]
        sim = Child("sim", sim_argv, echo=echo, cpu=pin_cpu)
        if echo:
            print(f"up: sim pid {sim.proc.pid}", file=sys.stderr, flush=True)
        try:
            sim.proc.wait(max_wall_s)
        except subprocess.TimeoutExpired:
            pass
    finally:
        signal.signal(signal.SIGINT, old)
        result["sim_rc"] = sim.stop() if sim is not None else None
        result["fcu_rc"] = fcu.stop()
        result["wall_s"] = time.monotonic() - t0
        result["interrupted"] = interrupted["flag"]
        result["sim_lines"] = sim.lines if sim is not None else []
        result["fcu_lines"] = fcu.lines
    if logs is not None and result["sim_rc"] == 0:
        result["summary"] = summarise_logs(scenario_path, logs, extra_fcu)
    return result


def summarise_logs(scenario_path: str, out: Path, extra_fcu=()) -> dict:
    """Join sim_log.csv and fcu_log.csv on time_usec; write summary.json and <run>.csv."""
    from gcs_tools.inproc import RunResult, join_columns, run_name, scenario_config
    from gcs_tools.paper import _json_safe, summarise, write_csv
    from sim.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    changes = {}
    if "--controller" in extra_fcu:
        changes["controller"] = extra_fcu[list(extra_fcu).index("--controller") + 1]
    config, _ = scenario_config(scenario, **changes)
    _, sim_rows = read_rows(str(out / "sim_log.csv"))
    _, fcu_rows = read_rows(str(out / "fcu_log.csv"))
    cols = join_columns(sim_rows, fcu_rows)
    res = RunResult(run_name(config), scenario.name, config, cols, len(sim_rows) - 1, 0.0)
    summary = {
        "scenario": scenario.name, "preset": config.preset, "source": scenario.source,
        "mode": "lockstep", "duration_s": scenario.duration_s,
        "fitness_window_s": list(scenario.fitness_window_s),
        "runs": [summarise(res, scenario)],
    }
    (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2))
    write_csv(out / f"{res.name}.csv", cols)
    return summary
