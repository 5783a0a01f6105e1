"""The Zenoh monitoring plane with real processes: completeness, equality, liveliness,
queryable, no effect on the flight, sessions closed."""

from __future__ import annotations

import json
import re
import signal
import threading

import numpy as np

from contract.csvlog import read_rows
from contract.monitoring import ZenohOptions, open_session
from contract.urls import GCS_PORT_LINE
from gcs_tools.launch.up import run_up

from .conftest import read_record, scenario_file, start_fcu


def _free_endpoint() -> str:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def test_a_subscriber_in_another_process_gets_every_key_equal_to_the_fcu_log(tmp_path, procs):
    path = scenario_file(tmp_path, "practical", 1.0)
    ep = _free_endpoint()
    (tmp_path / "run").mkdir()
    fcu, port = start_fcu(procs, path, "--zenoh-listen", ep, "--log", str(tmp_path / "run" / "fcu_log.csv"))
    # the recorder stops by itself once every key has reached the flight's end (1 s of sim time)
    rec = procs("record", "record", "--out", str(tmp_path / "rec.jsonl"), "--until-sim", "1.0",
                "--duration", "60", "--zenoh-connect", ep)
    assert rec.wait_line(re.compile("fcu/alive is alive"), 20.0), rec.lines  # subscribed before the run
    sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--zenoh-connect", ep,
                "--log", str(tmp_path / "run" / "sim_log.csv"))
    sim.wait(60)
    assert sim.proc.returncode == 0
    rec.wait(60)
    assert rec.proc.returncode == 0, rec.lines
    fcu.proc.send_signal(signal.SIGTERM)
    fcu.wait(15)
    assert fcu.proc.returncode == 0
    samples = read_record(tmp_path / "rec.jsonl")
    fcu_keys = {f"quadsitl/1/fcu/{k}" for k in ("adaptation", "tracking", "control")}
    assert fcu_keys | {"quadsitl/1/sim/truth"} <= set(samples)
    for k in fcu_keys:
        assert [s["time_usec"] for s in samples[k]] == list(range(0, 1_000_001, 20_000)), k
    health = samples["quadsitl/1/fcu/health"]
    assert [s["time_usec"] for s in health] == [0, 1_000_000]
    assert health[-1]["sim_rejected_packets"] == 0 and health[-1]["sim_lost"] is False
    header, rows = read_rows(str(tmp_path / "run" / "fcu_log.csv"))
    by_t = {round(row[0] * 1e6): dict(zip(header, row, strict=True)) for row in rows}
    for s in samples["quadsitl/1/fcu/adaptation"]:
        row = by_t[s["time_usec"]]
        assert s["mass_est_kg"] == row["mass_est_kg"]
        for a in "pqr":
            assert s[f"w1_hat_{a}"] == row[f"w1_hat_{a}"]
            assert s[f"w2_hat_{a}_radps2"] == row[f"w2_hat_{a}"]
            assert s[f"w3_hat_{a}_kgm2"] == row[f"w3_hat_{a}"]
    for s in samples["quadsitl/1/fcu/control"]:
        row = by_t[s["time_usec"]]
        assert s["thrust_n"] == row["u_n"] and s["torque_p_flu_nm"] == row["tau_p_nm"]
        assert s["motor1_cmd_n"] == row["motor1_cmd_n"]
    for s in samples["quadsitl/1/fcu/tracking"]:
        row = by_t[s["time_usec"]]
        assert s["pos_d_z_zup_m"] == row["z_m_d"] and s["rate_d_q_flu_radps"] == row["q_radps_d"]
    sh, srows = read_rows(str(tmp_path / "run" / "sim_log.csv"))
    sim_by_t = {round(row[0] * 1e6): dict(zip(sh, row, strict=True)) for row in srows}
    truth = samples["quadsitl/1/sim/truth"]
    assert len(truth) >= 50
    for s in truth:
        assert s["mass_kg"] == sim_by_t[s["time_usec"]]["mass_true_kg"]
        assert s["pos_z_zup_m"] == sim_by_t[s["time_usec"]]["z_m"]


def test_rejected_packets_are_counted_on_zenoh(tmp_path, procs):
    import socket

    path = scenario_file(tmp_path, "practical", 3.0)
    ep = _free_endpoint()
    fcu, port = start_fcu(procs, path, "--zenoh-listen", ep, "--gcs-bind", "udp:127.0.0.1:0")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    rec = procs("record", "record", "--out", str(tmp_path / "rec.jsonl"), "--until-sim", "3.0",
                "--duration", "60", "--zenoh-connect", ep)
    assert rec.wait_line(re.compile("fcu/alive is alive"), 20.0), rec.lines
    sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "2", "--no-zenoh")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for i in range(20):  # garbage, and a MAVLink 2 start byte with nothing valid after it
            raw.sendto(b"\xfd" + bytes([i]) * 30, ("127.0.0.1", int(m.group(2))))
            raw.sendto(b"not mavlink at all", ("127.0.0.1", port))
    sim.wait(60)
    assert rec.wait(60) == 0, rec.lines  # by itself: the health sample at 3 s is in
    fcu.proc.send_signal(signal.SIGTERM)
    fcu.wait(15)
    health = [json.loads(line) for line in (tmp_path / "rec.jsonl").read_text().splitlines()]
    health = [h for h in health if h["key"] == "quadsitl/1/fcu/health"]
    last = health[-1]
    assert last["time_usec"] == 3_000_000
    assert last["ground_rejected_packets"] >= 20
    assert last["sim_rejected_packets"] + last["sim_foreign_packets"] >= 20  # not the sim's address: foreign
    stop = next(line for line in fcu.lines if line.startswith("fcu: stopped:"))
    m = re.search(r"(\d+) rejected, (\d+) from other addresses", stop)
    assert m and int(m[1]) + int(m[2]) >= 20, stop


def test_liveliness_and_queryable_follow_the_fcu_and_it_exits_cleanly(tmp_path, procs):
    path = scenario_file(tmp_path, "practical", 1.0)
    ep = _free_endpoint()
    events: list[str] = []
    changed = threading.Event()

    def on_alive(sample):  # zenoh thread
        events.append(str(sample.kind).rsplit(".", 1)[-1])
        changed.set()

    session = open_session(ZenohOptions(connect=(ep,)))
    sub = session.liveliness().declare_subscriber("quadsitl/*/fcu/alive", on_alive, history=True)
    try:
        fcu, _ = start_fcu(procs, path, "--zenoh-listen", ep)
        for _ in range(100):
            if "PUT" in events:
                break
            changed.wait(0.1)
            changed.clear()
        assert events[:1] == ["PUT"]
        replies = list(session.get("quadsitl/1/fcu/params", timeout=5.0))
        assert len(replies) == 1
        body = json.loads(replies[0].ok.payload.to_bytes())
        assert body["params"]["thrust"]["mass_law"] == "lyapunov"
        assert body["params"]["inner_rate_hz"] == 1000.0 and "latest" in body
        fcu.proc.send_signal(signal.SIGTERM)
        fcu.wait(15)  # a session left open with a callback would hang here
        assert fcu.proc.returncode == 0
        for _ in range(100):
            if "DELETE" in events:
                break
            changed.wait(0.1)
            changed.clear()
        assert events == ["PUT", "DELETE"]
    finally:
        sub.undeclare()
        session.close()


def test_the_flight_is_the_same_with_zenoh_on_off_and_without_a_peer(tmp_path, procs):
    path = scenario_file(tmp_path, "practical", 1.0)
    logs = {}
    for label, zenoh in (("on", True), ("off", False)):
        out = tmp_path / label
        r = run_up(path, speed=0.0, out=out, echo=False, zenoh=zenoh, ground_bind="udp:127.0.0.1:0")
        assert r["sim_rc"] == 0 and r["fcu_rc"] == 0
        logs[label] = np.array(read_rows(str(out / "sim_log.csv"))[1])
    # no peer: the fcu's session connects to nobody and listens where no one comes
    fcu, port = start_fcu(procs, path, "--zenoh-connect", _free_endpoint(), "--zenoh-listen",
                          _free_endpoint())
    sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--no-zenoh",
                "--log", str(tmp_path / "alone.csv"))
    sim.wait(60)
    assert sim.proc.returncode == 0
    logs["alone"] = np.array(read_rows(str(tmp_path / "alone.csv"))[1])
    assert np.array_equal(logs["on"], logs["off"], equal_nan=True) and np.array_equal(logs["on"], logs["alone"], equal_nan=True)
    fcu.proc.send_signal(signal.SIGTERM)
    fcu.wait(15)
    assert fcu.proc.returncode == 0
    assert re.search(r"\d+ zenoh samples", fcu.lines[-1])


def test_the_readme_subscriber_example_runs_as_printed(tmp_path, procs):
    import subprocess
    import sys
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", readme, re.S).group(1)
    ep = _free_endpoint()
    code = code.replace("tcp/127.0.0.1:7447", ep).replace("time.sleep(10.0)", "time.sleep(4.0)")
    (tmp_path / "example.py").write_text(code)
    path = scenario_file(tmp_path, "practical", 30.0)
    fcu, port = start_fcu(procs, path, "--zenoh-listen", ep)
    procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "1", "--no-zenoh")
    out = subprocess.run([sys.executable, str(tmp_path / "example.py")], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("quadsitl/1/fcu/adaptation t=")]
    assert len(lines) > 20 and "m_hat=2.3" in lines[-1]


def test_an_unusable_zenoh_endpoint_is_reported_and_the_fcu_flies_on(tmp_path, procs):
    import socket

    path = scenario_file(tmp_path, "practical", 0.5)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        ep = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        fcu, port = start_fcu(procs, path, "--zenoh-listen", ep)
        assert fcu.wait_line(re.compile("ERROR: no zenoh session"), 10.0), fcu.lines
        sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--no-zenoh")
        sim.wait(60)
    assert sim.proc.returncode == 0 and "done: 500 steps" in sim.lines[-1]


def test_on_sensors_the_estimator_is_published_and_its_health_counted(tmp_path, procs):
    # GIVEN the realistic scenario (IMU + 100 Hz mocap, 10 ms late), 2 s of it
    path = scenario_file(tmp_path, "realistic", 2.0)
    ep = _free_endpoint()
    fcu, port = start_fcu(procs, path, "--zenoh-listen", ep)
    rec = procs("record", "record", "--out", str(tmp_path / "rec.jsonl"), "--until-sim", "2.0",
                "--duration", "60", "--zenoh-connect", ep)
    assert rec.wait_line(re.compile("fcu/alive is alive"), 20.0), rec.lines
    sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--no-zenoh")
    sim.wait(60)
    assert sim.proc.returncode == 0
    rec.wait(60)  # by itself, every key at 2 s of sim time
    assert rec.proc.returncode == 0, rec.lines
    fcu.proc.send_signal(signal.SIGTERM)
    fcu.wait(15)
    samples = read_record(tmp_path / "rec.jsonl")
    # THEN quadsitl/1/fcu/estimator comes with the other keys, at every 20 ms of sim time
    est = samples["quadsitl/1/fcu/estimator"]
    assert [s["time_usec"] for s in est] == [s["time_usec"] for s in samples["quadsitl/1/fcu/adaptation"]]
    last = est[-1]
    # ... initialised from the first mocap fix, healthy, fusing 100 fixes a second, none rejected
    assert last["initialised"] and last["healthy"]
    assert 150 <= last["fixes_fused"] <= 200 and last["fixes_rejected"] == 0
    assert [s["fixes_fused"] for s in est] == sorted(s["fixes_fused"] for s in est)
    # ... its position std within a few mm, innovations at the mocap's mm, its delay the fusion delay
    assert max(last[f"pos_var_{a}_ned_m2"] for a in "ned") ** 0.5 < 0.005
    assert max(abs(last[f"innov_pos_{a}_ned_m"]) for a in "ned") < 0.01
    assert abs(last["delay_s"] - 0.02) < 0.0021 and last["time_since_fix_s"] < 0.05
    # ... and the 1 Hz health carries its summary
    health = samples["quadsitl/1/fcu/health"][-1]
    assert health["estimator_initialised"] and health["estimator_healthy"]
    assert health["estimator_fixes_fused"] > 0 and health["estimator_fixes_rejected"] == 0
