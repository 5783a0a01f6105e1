"""`quadsitl campaign` as a user runs it: a LocalCluster, Dask's own `dask scheduler` and
`dask worker` processes on 127.0.0.1, a worker SIGKILLed mid-campaign, the campaign itself
SIGKILLed and resumed, and a sample replayed in lockstep by `quadsitl up`.

Every process is started here and stopped by its PID at teardown; every wait is bounded.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from contract.csvlog import read_rows

DASK = str(Path(sys.executable).parent / "dask")
ROOT = Path(__file__).resolve().parents[2]

SPEC = """\
name = "sitl"
scenario = "practical"
controllers = ["ours", "pd"]
seed = 11
draws = {draws}
duration_s = {duration}
[vary]
payload_fraction = {{ grid = [0.2, 0.6] }}
motor_tau_s = {{ grid = [0.01, 0.04] }}
payload_t_s = {{ uniform = [0.8, 1.2] }}
"""


def write_spec(tmp_path: Path, draws: int = 1, duration: float = 2.0) -> Path:
    p = tmp_path / f"spec-{draws}-{duration}.toml"
    p.write_text(SPEC.format(draws=draws, duration=duration))
    return p


class Procs:
    """Processes started by a test, stopped by PID (SIGTERM, then SIGKILL) at teardown."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp = tmp_path
        self.all: list[subprocess.Popen] = []

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = open(self.tmp / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
        p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=ROOT)
        p.log_path = self.tmp / f"{name}.log"
        p.log_file = log
        self.all.append(p)
        return p

    def log(self, p) -> str:
        p.log_file.flush()
        return p.log_path.read_text()

    def stop(self) -> None:
        for p in reversed(self.all):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 15
        for p in reversed(self.all):
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
            p.log_file.close()


@pytest.fixture
def procs(tmp_path):
    ps = Procs(tmp_path)
    yield ps
    ps.stop()


def start_scheduler(procs: Procs, n_workers: int = 2):
    """`dask scheduler` and ``n_workers`` `dask worker` processes (no nanny: the worker's PID
    is the process that flies); returns (address, scheduler, workers)."""
    sched_file = procs.tmp / "scheduler.json"
    sched = procs.start("scheduler", [DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                      "--scheduler-file", str(sched_file)])
    deadline = time.monotonic() + 60
    while not sched_file.exists():
        assert sched.poll() is None and time.monotonic() < deadline, procs.log(sched)
        time.sleep(0.1)
    time.sleep(0.2)  # the file is written whole, but give the writer its close
    addr = json.loads(sched_file.read_text())["address"]
    workers = [procs.start(f"worker{i}", [DASK, "worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                                          "--no-nanny", "--no-dashboard", "--host", "127.0.0.1",
                                          "--name", f"w{i}", "--death-timeout", "60"])
               for i in range(n_workers)]
    from distributed import Client

    with Client(addr, timeout=30) as c:
        c.wait_for_workers(n_workers, timeout=60)
    return addr, sched, workers


def campaign_argv(spec: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "gcs_tools.cli", "campaign", str(spec), "--out", str(out), "--no-progress", *extra]


def rows_of(out: Path) -> list[dict]:
    t = pq.read_table(out / "runs")
    return t.to_pylist()


def test_a_campaign_on_a_local_cluster_writes_every_sample_once_and_a_summary(tmp_path):
    # GIVEN a SPEC of 2 x 2 grid points, 2 draws, 2 controllers (16 flights of 2 s)
    spec = write_spec(tmp_path, draws=2)
    out = tmp_path / "out"
    # WHEN it runs on a LocalCluster of 2 workers
    r = subprocess.run(campaign_argv(spec, out, "--workers", "2"), capture_output=True, text=True, timeout=300,
                       cwd=ROOT, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stdout + r.stderr
    # THEN every sample is in the Parquet rows once, flown by two processes
    rows = rows_of(out)
    assert sorted(x["sample"] for x in rows) == list(range(16))
    assert len({x["worker"] for x in rows}) == 2
    assert all(x["status"] == "ok" for x in rows), [(x["sample"], x["reason"], x["error"]) for x in rows]
    # ... the nested adaptive controller ("ours" in the SPEC: its earlier name) holds every payload and settles m_hat; pd has no estimate to settle
    ours = [x for x in rows if x["controller"] == "nested-adaptive"]
    assert all(x["success"] and x["mhat_settled"] for x in ours)
    assert not any(x["mhat_settled"] for x in rows if x["controller"] == "pd")
    # ... the summary and the figures are written, the summary counts what the rows hold
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_rows"] == 16 and summary["controllers"]["nested-adaptive"]["success"] == 8
    assert (out / "success_rate.png").stat().st_size > 0 and (out / "distributions.png").stat().st_size > 0
    assert "flew 16 samples" in r.stdout
    # ... a worker's row is the row this process computes for the same sample
    from gcs_tools.campaign import load_spec
    from gcs_tools.campaign.sample_flight import fly_sample

    mine = fly_sample(load_spec(spec), 5)
    theirs = next(x for x in rows if x["sample"] == 5)
    for k in ("fitness_avg_pct", "grab_settle_s", "grab_z_dip_mm", "peak_tilt_deg", "p_payload_t_s"):
        assert theirs[k] == mine[k], k
    # ... and running it again flies nothing
    again = subprocess.run(campaign_argv(spec, out, "--workers", "1", "--no-plots"), capture_output=True,
                           text=True, timeout=120, cwd=ROOT, stdin=subprocess.DEVNULL)
    assert again.returncode == 0 and "nothing to fly" in again.stdout, again.stdout + again.stderr
    assert len(rows_of(out)) == 16


def test_a_worker_killed_mid_campaign_on_a_scheduler_loses_no_sample(tmp_path, procs):
    # GIVEN `dask scheduler` and two `dask worker` processes, and 64 flights of 6 s
    addr, _, workers = start_scheduler(procs)
    spec = write_spec(tmp_path, draws=8, duration=6.0)
    out = tmp_path / "out"
    camp = procs.start("campaign", campaign_argv(spec, out, "--scheduler", addr, "--no-plots"))
    # WHEN one worker is SIGKILLed while it flies a sample
    from distributed import Client

    victim = workers[0]
    with Client(addr, timeout=30) as c:
        deadline = time.monotonic() + 60
        busy = False
        while time.monotonic() < deadline and camp.poll() is None:
            info = c.scheduler_info(n_workers=-1)["workers"]
            addr_of = {w["name"]: a for a, w in info.items()}
            processing = c.processing()
            if "w0" in addr_of and processing.get(addr_of["w0"]):
                busy = True  # a flight on it now, most of the 64 still to come
                break
            time.sleep(0.05)
    assert busy and camp.poll() is None, procs.log(camp)
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=10)
    # THEN the campaign completes on the other worker, every sample exactly once
    assert camp.wait(timeout=240) == 0, procs.log(camp)
    rows = rows_of(out)
    samples = [x["sample"] for x in rows]
    assert sorted(samples) == list(range(64)), samples
    assert all(x["status"] == "ok" for x in rows), [(x["sample"], x["error"]) for x in rows if x["status"] != "ok"]
    pids = {int(x["worker"].rsplit(":", 1)[1]) for x in rows}
    assert workers[1].pid in pids


def test_a_campaign_killed_then_rerun_resumes_and_flies_each_sample_once(tmp_path, procs):
    # GIVEN a scheduler with two workers and a campaign of 160 flights of 2 s (rows are
    # flushed every 2 s or 50 rows: the first part comes with 110 or more still to fly,
    # however fast they are)
    addr, _, _ = start_scheduler(procs)
    spec = write_spec(tmp_path, draws=20, duration=2.0)
    out = tmp_path / "out"
    camp = procs.start("campaign1", campaign_argv(spec, out, "--scheduler", addr, "--no-plots"))
    # WHEN the campaign process is SIGKILLed once its first rows are on disk
    deadline = time.monotonic() + 120
    while not list((out / "runs").glob("part-*.parquet")) if (out / "runs").exists() else True:
        assert camp.poll() is None and time.monotonic() < deadline, procs.log(camp)
        time.sleep(0.05)
    camp.send_signal(signal.SIGKILL)
    camp.wait(timeout=10)
    first = {x["sample"] for x in rows_of(out)}
    assert 0 < len(first) < 160
    # THEN the same command again flies the rest only, and every sample is there once
    r = subprocess.run(campaign_argv(spec, out, "--scheduler", addr, "--no-plots"), capture_output=True,
                       text=True, timeout=240, cwd=ROOT, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"flew {160 - len(first)} samples" in r.stdout and f"{len(first)} were done before" in r.stdout, r.stdout
    samples = [x["sample"] for x in rows_of(out)]
    assert sorted(samples) == list(range(160))


def test_a_replayed_sample_flies_the_same_trajectory_in_lockstep(tmp_path):
    # GIVEN a campaign of 8 flights, and the scenario file of one of pd's samples
    spec = write_spec(tmp_path, draws=1, duration=2.0)
    out = tmp_path / "out"
    r = subprocess.run(campaign_argv(spec, out, "--workers", "1", "--no-plots"), capture_output=True, text=True,
                       timeout=300, cwd=ROOT, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run([sys.executable, "-m", "gcs_tools.cli", "campaign", "replay", str(out), "--sample", "7"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stdout + r.stderr
    replay = out / "replay" / "sample-7.toml"
    assert f"quadsitl up --scenario {replay}" in r.stdout
    # WHEN `quadsitl up` flies it: a sim and an fcu in lockstep over UDP
    from gcs_tools.launch.up import FREE_GROUND, run_up

    res = run_up(str(replay), speed=0.0, out=tmp_path / "up", echo=False, ground_bind=FREE_GROUND, zenoh=False)
    assert res["sim_rc"] == 0 and res["fcu_rc"] == 0, res["sim_lines"][-3:] + res["fcu_lines"][-3:]
    header, data = read_rows(str(tmp_path / "up" / "pd.csv"))
    cols = {h: np.array(data)[:, i] for i, h in enumerate(header)}
    # THEN its metrics are the campaign's row for that sample, exactly: the same trajectory
    from gcs_tools.analysis.metrics import run_metrics
    from sim.scenario import load_scenario

    row = next(x for x in rows_of(out) if x["sample"] == 7)
    assert row["controller"] == "pd"
    sc = load_scenario(replay)
    m = run_metrics(cols, sc.fitness_window_s, 1e-3)
    assert m["fitness_avg_pct"] == row["fitness_avg_pct"]
    assert m["events"][0]["z_dip_mm"] == row["grab_z_dip_mm"]
    assert float(np.max(m["peak_tilt_deg"])) == row["peak_tilt_deg"]


def test_a_bad_spec_is_refused_before_anything_starts(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text(SPEC.format(draws=1, duration=2.0).replace("motor_tau_s", "motor_lag"))
    r = subprocess.run(campaign_argv(spec, tmp_path / "out"), capture_output=True, text=True, timeout=60,
                       cwd=ROOT, stdin=subprocess.DEVNULL)
    assert r.returncode == 2 and "vary.motor_lag" in r.stderr and "unknown parameter" in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()
    env = dict(os.environ)
    r = subprocess.run(campaign_argv(write_spec(tmp_path), tmp_path / "out2", "--scheduler", "tcp://127.0.0.1:9"),
                       capture_output=True, text=True, timeout=120, cwd=ROOT, stdin=subprocess.DEVNULL, env=env)
    assert r.returncode == 2 and "cannot connect" in r.stderr, r.stderr
