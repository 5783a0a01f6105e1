"""A scripted mission flown in one process and over lockstep gives the same trajectory.

The same script (sim/scenarios/demo_script.toml: upload demo.plan, arm, start) is fed to the
vehicle's ground link on sim time, once by the in-process runner and once by `quadsitl fcu
--script` flying a `quadsitl sim` over UDP; every column of every common period is equal."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from contract.csvlog import read_array
from fcu.script import load_script
from gcs_tools.inproc_runner import COLUMNS, join_columns, run_ground_inproc
from sim.scenario import load_scenario

from .conftest import scenario_file, start_fcu

SCRIPT = str(resources.files("sim.scenarios").joinpath("demo_script.toml"))


def _lockstep_cols(out: Path) -> dict:
    _, srows = read_array(str(out / "sim.csv"))
    _, frows = read_array(str(out / "fcu.csv"))
    common = np.intersect1d(srows[:, 0], frows[:, 0])
    return join_columns(srows[np.isin(srows[:, 0], common)], frows[np.isin(frows[:, 0], common)])


def test_scripted_mission_in_process_and_in_lockstep_fly_the_same_trajectory(procs, tmp_path):
    # GIVEN the demo flight cut at 20 s of sim time: the spool-up and take-off ramp (4 s),
    # takeoff, two legs and the payload grab (at 18.3 s)
    path = scenario_file(tmp_path, "demo", duration_s=20.0)
    steps = load_script(SCRIPT)
    inproc, record = run_ground_inproc(load_scenario(path), steps, stop_when_landed=False)
    assert [r for _, _, r in record.results] == ["MAV_MISSION_ACCEPTED", "MAV_RESULT_ACCEPTED", "MAV_RESULT_ACCEPTED"]
    assert inproc.cols["mass_true_kg"][-1] > inproc.cols["mass_true_kg"][0]  # the grab happened
    # WHEN the same script is flown over lockstep by real processes
    fcu, port = start_fcu(procs, path, "--reference", "ground", "--script", SCRIPT, "--log", str(tmp_path / "fcu.csv"))
    sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--no-zenoh",
                "--log", str(tmp_path / "sim.csv"))
    assert sim.wait(120) == 0, sim.lines[-5:]
    assert fcu.stop() == 0, fcu.lines[-5:]
    lock = _lockstep_cols(tmp_path)
    # THEN every period both ran is the same, bit for bit
    n = len(lock["t_s"])
    assert n >= len(inproc.cols["t_s"]) - 1
    for c in COLUMNS:
        a, b = inproc.cols[c][:n], lock[c]
        assert np.array_equal(a, b, equal_nan=True), (c, float(np.max(np.abs(a - b))))
