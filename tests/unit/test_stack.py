"""gcs_tools.launch.stack: children started, their port lines read, signals forwarded, every child
stopped by PID in reverse order; and the sim's --stats-json."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap

import pytest

from gcs_tools.launch.stack import Stack, StackError

# a stand-in fcu: prints the ground-link line, then the sim-port line, then records which
# signal stopped it (and when) to a file, so the order of stopping can be read back
FAKE = textwrap.dedent("""
    import signal, sys, time
    name, log = sys.argv[1], sys.argv[2]
    def bye(signum, frame):
        with open(log, "a") as f:
            f.write(f"{name} {signal.Signals(signum).name} {time.monotonic()}\\n")
        sys.exit(0)
    signal.signal(signal.SIGTERM, bye)
    signal.signal(signal.SIGINT, bye)
    print("fcu: ground link on udp:127.0.0.1:4321 (MAVLink 2), telemetry to none", flush=True)
    print("fcu: listening for the sim on udp:127.0.0.1:1234", flush=True)
    while True:
        time.sleep(0.05)
""")


def _fake(tmp_path, name):
    script = tmp_path / "fake.py"
    script.write_text(FAKE)
    return [sys.executable, str(script), name, str(tmp_path / "stops.log")]


def _stops(tmp_path):
    return [line.split()[:2] for line in (tmp_path / "stops.log").read_text().splitlines()]


def test_children_are_stopped_by_pid_last_started_first(tmp_path):
    # GIVEN three children that wrote their port lines
    with Stack() as st:
        kids = [st.start(n, _fake(tmp_path, n)) for n in ("a", "b", "c")]
        for k in kids:
            assert k.wait_line(re.compile("listening"), 10.0)
    # WHEN the stack closes THEN each got SIGTERM, c first, a last, and all have exited
    assert _stops(tmp_path) == [["c", "SIGTERM"], ["b", "SIGTERM"], ["a", "SIGTERM"]]
    assert all(k.proc.poll() is not None for k in kids)
    assert st.exit_codes == {"a": 0, "b": 0, "c": 0}


def test_a_signal_to_the_launcher_is_forwarded_to_every_child(tmp_path):
    # GIVEN two children under a stack that forwards without raising (SIGINT's handler before
    # it: Python's default, or SIG_IGN when this runs as a background job of a shell)
    before = signal.getsignal(signal.SIGINT)
    with Stack(interrupt=False) as st:
        kids = [st.start(n, _fake(tmp_path, n)) for n in ("a", "b")]
        for k in kids:
            assert k.wait_line(re.compile("listening"), 10.0)
        # WHEN this process gets SIGINT
        os.kill(os.getpid(), signal.SIGINT)
        # THEN both children got it and exit by themselves
        assert all(st.wait(k, 10.0) == 0 for k in kids)
        assert st.interrupted == signal.SIGINT
    assert sorted(_stops(tmp_path)) == [["a", "SIGINT"], ["b", "SIGINT"]]
    assert signal.getsignal(signal.SIGINT) is before  # restored


def test_the_fcu_ports_are_read_from_the_contract_lines(tmp_path, monkeypatch):
    monkeypatch.setattr("gcs_tools.launch.stack.cli_argv", lambda *args: _fake(tmp_path, "fcu"))
    with Stack() as st:
        fcu, sim_port, gcs_port = st.start_fcu("practical")
    assert (sim_port, gcs_port) == (1234, 4321)


def test_an_fcu_that_never_says_its_port_is_an_error_naming_its_last_lines(monkeypatch):
    monkeypatch.setattr("gcs_tools.launch.stack.cli_argv",
                        lambda *args: [sys.executable, "-c", "print('fcu: broken config')"])
    with Stack() as st, pytest.raises(StackError, match="broken config"):
        st.start_fcu("practical", timeout_s=5.0)


def test_the_sim_writes_its_stop_statistics_as_json(tmp_path):
    # GIVEN a sim pointed at a port where no fcu answers, giving up after 0.3 s
    stats = tmp_path / "sim.json"
    proc = subprocess.run(
        [sys.executable, "-m", "gcs_tools.cli", "sim", "--scenario", "practical", "--fcu", "udp:127.0.0.1:9",
         "--fcu-timeout", "0.3", "--no-zenoh", "--stats-json", str(stats)],
        capture_output=True, text=True, timeout=60)
    # THEN it failed, and the JSON says so in numbers, as the stop line does
    assert proc.returncode == 3, proc.stderr
    s = json.loads(stats.read_text())
    assert s["exit"] == "failed" and "no reply from the fcu" in s["failure"]
    assert s["steps"] == 0 and s["t_end_s"] == 0.0 and s["resends"] > 0 and s["wall_s"] >= 0.3
    assert {"replies_dropped", "rejected", "foreign", "handler_errors", "steps_per_s"} <= set(s)
    assert f"{s['resends']} resends" in proc.stdout


def test_the_sim_binds_the_port_it_is_given_and_refuses_a_taken_one():
    import socket

    from gcs_tools.launch.stack import free_port, port_free

    # GIVEN a free port for the sim's own socket
    port = free_port()
    proc = subprocess.run(
        [sys.executable, "-m", "gcs_tools.cli", "sim", "--scenario", "practical", "--fcu", "udp:127.0.0.1:9",
         "--bind", f"udp:127.0.0.1:{port}", "--fcu-timeout", "0.3", "--no-zenoh"],
        capture_output=True, text=True, timeout=60)
    # THEN it sends from there (and gives up on the silent fcu as before)
    assert proc.returncode == 3 and f"lockstep socket on udp:127.0.0.1:{port}," in proc.stderr, proc.stderr
    # GIVEN the port held by another socket THEN the sim says so and exits 2
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))
        assert not port_free(port)
        proc = subprocess.run(
            [sys.executable, "-m", "gcs_tools.cli", "sim", "--scenario", "practical", "--fcu", "udp:127.0.0.1:9",
             "--bind", f"udp:127.0.0.1:{port}", "--no-zenoh"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and f"udp:127.0.0.1:{port}" in proc.stderr and "--bind" in proc.stderr, proc.stderr



def test_children_stopped_together_are_signalled_once(tmp_path):
    """A second SIGTERM would find the sim's default handlers back while it writes its log
    on the way out (sim.lockstep_server restores them when its loop ends) and kill it there: the
    demo once read a sim_log.csv cut at 0.53 s. Each child gets one signal, however stopped."""
    with Stack() as st:
        kids = [st.start(n, _fake(tmp_path, n)) for n in ("sim", "fcu")]
        sent: dict[str, list[int]] = {"sim": [], "fcu": []}
        for k in kids:
            assert k.wait_line(re.compile("listening"), 10.0)
            real = k.proc.send_signal
            k.proc.send_signal = lambda signum, real=real, name=k.name: (sent[name].append(signum), real(signum))
        # WHEN a signal is forwarded to one, then both are stopped together, then the stack closes
        kids[0].signal(signal.SIGINT)
        codes = st.stop_together(kids)
    # THEN each got exactly one signal and exited by its handler
    assert sent == {"sim": [signal.SIGINT], "fcu": [signal.SIGTERM]}
    assert codes == {"sim": 0, "fcu": 0}
    assert sorted(_stops(tmp_path)) == [["fcu", "SIGTERM"], ["sim", "SIGINT"]]
