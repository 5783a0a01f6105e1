"""Sensor mode over lockstep flies the same trajectory as in one process, bit for bit.

realistic.toml (IMU + mocap with latency, turbulence, drag, payload grab) cut to a few
seconds: the sim sends HIL_SENSOR and mocap ODOMETRY, the fcu runs its estimator on them;
the in-process run sends the same Measurements through the same codec
(``run_inproc(quantise=True)``). Every column of every common period is equal, and the
fcu's estimator deduplicates the sim's resends through a lossy relay."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from contract.csvlog import read_array
from gcs_tools.inproc_runner import COLUMNS, join_columns, run_inproc, scenario_config
from sim.scenario import load_scenario

from .conftest import LossyRelay, scenario_file, start_fcu


def _lockstep_cols(sim_csv: Path, fcu_csv: Path) -> dict:
    _, srows = read_array(str(sim_csv))
    _, frows = read_array(str(fcu_csv))
    common = np.intersect1d(srows[:, 0], frows[:, 0])
    return join_columns(srows[np.isin(srows[:, 0], common)], frows[np.isin(frows[:, 0], common)])


def _assert_same(inproc: dict, lock: dict) -> None:
    n = len(lock["t_s"])
    assert n >= len(inproc["t_s"]) - 1
    for c in COLUMNS:
        a, b = inproc[c][:n], lock[c]
        assert np.array_equal(a, b, equal_nan=True), (c, float(np.nanmax(np.abs(a - b))))


def test_sensor_mode_in_process_and_in_lockstep_fly_the_same_trajectory(procs, tmp_path):
    # GIVEN realistic.toml cut at 4.5 s (through the payload grab at 4 s)
    path = scenario_file(tmp_path, "realistic", 4.5)
    sc = load_scenario(path)
    cfg, ref = scenario_config(sc)
    inproc = run_inproc(sc, cfg, ref, quantise=True)
    assert inproc.diverged_at_s is None
    assert inproc.cols["mass_true_kg"][-1] > inproc.cols["mass_true_kg"][0]  # the grab happened
    # WHEN it is flown by two processes, the second time through a lossy relay
    fcu, port = start_fcu(procs, path, "--log", str(tmp_path / "fcu.csv"))
    sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--no-zenoh",
                "--log", str(tmp_path / "sim.csv"))
    assert sim.wait(120) == 0, sim.lines[-5:]
    assert fcu.stop() == 0, fcu.lines[-5:]
    assert any("sensor mode" in line for line in fcu.lines), fcu.lines[-5:]
    # THEN every period both ran is the same, bit for bit
    _assert_same(inproc.cols, _lockstep_cols(tmp_path / "sim.csv", tmp_path / "fcu.csv"))

    fcu2, port2 = start_fcu(procs, path, "--log", str(tmp_path / "fcu2.csv"))
    with LossyRelay(port2, drop=0.05, dup=0.02, reorder=0.03) as relay:
        sim2 = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{relay.port}", "--no-zenoh",
                     "--log", str(tmp_path / "sim2.csv"), "--resend-ms", "5")
        assert sim2.wait(180) == 0, sim2.lines[-5:]
    assert fcu2.stop() == 0, fcu2.lines[-5:]
    # ... and loss, duplication and reordering change nothing (a resend is not stepped twice)
    _assert_same(inproc.cols, _lockstep_cols(tmp_path / "sim2.csv", tmp_path / "fcu2.csv"))
