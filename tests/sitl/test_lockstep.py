"""The lockstep SITL with real processes: equality with the in-process run, loss, restarts."""

from __future__ import annotations

import re
import signal
import time

import numpy as np
import pytest

from contract.csvlog import read_rows
from contract.urls import PX4_PORT_LINE
from gcs_tools.inproc_runner import run_inproc, scenario_config
from gcs_tools.launch.up import FREE_GROUND, run_up
from sim.scenario import load_scenario
from sim.simulation import SIM_COLUMNS

from .conftest import LossyRelay, scenario_file, start_fcu


def test_lockstep_run_is_bit_identical_to_the_quantised_inprocess_run(tmp_path):
    # GIVEN the practical scenario (payload step, delay_steps = 1, quad_x motors)
    path = scenario_file(tmp_path, "practical")
    # WHEN it is flown by two processes over UDP
    r = run_up(path, speed=0.0, out=tmp_path / "out", echo=False, ground_bind=FREE_GROUND)
    assert r["sim_rc"] == 0 and r["fcu_rc"] == 0, r["sim_lines"][-3:] + r["fcu_lines"][-3:]
    lock = read_rows(str(tmp_path / "out" / "nested-adaptive-lyapunov.csv"))
    # THEN it equals the in-process run that rounds to float32 where the wire does, bit for bit
    sc = load_scenario(path)
    cfg, ref = scenario_config(sc)
    inproc = run_inproc(sc, cfg, ref, quantise=True)
    header, rows = lock
    arr = np.array(rows)
    assert len(arr) == 6001
    for i, name in enumerate(header):
        assert np.array_equal(arr[:, i], inproc.cols[name], equal_nan=True), name
    # ... and the unquantised run to float32 precision; the summary agrees to 0.01 points.
    plain = run_inproc(sc, cfg, ref)
    assert np.abs(arr[:, header.index("z_m")] - plain.cols["z_m"]).max() < 1e-4
    fit = r["summary"]["runs"][0]["fitness_pct"]["avg"]
    from gcs_tools.analysis.metrics import fitness_table

    assert abs(fit - fitness_table(plain.cols, sc.fitness_window_s)["avg"]) < 0.01


def _sim_log(procs, scenario, port, log, *extra):
    sim = procs("sim", "sim", "--scenario", scenario, "--fcu", f"udp:127.0.0.1:{port}", "--log", str(log),
                "--no-zenoh", *extra)
    sim.wait(120)
    assert sim.proc.returncode == 0, sim.lines
    return np.array(read_rows(str(log))[1]), sim


def test_spinning_sim_and_fcu_fly_the_same_trajectory(tmp_path):
    # GIVEN both processes busy-polling their sockets (--spin) instead of sleeping in the kernel
    path = scenario_file(tmp_path, "practical", 1.0)
    r = run_up(path, speed=0.0, out=tmp_path / "out", echo=False, ground_bind=FREE_GROUND,
               extra_fcu=["--spin"], extra_sim=["--spin"], zenoh=False)
    assert r["sim_rc"] == 0 and r["fcu_rc"] == 0, r["sim_lines"][-3:] + r["fcu_lines"][-3:]
    # THEN the flight is the quantised in-process one, bit for bit: only the waiting changed
    header, rows = read_rows(str(tmp_path / "out" / "nested-adaptive-lyapunov.csv"))
    sc = load_scenario(path)
    cfg, ref = scenario_config(sc)
    inproc = run_inproc(sc, cfg, ref, quantise=True)
    arr = np.array(rows)
    assert len(arr) == 1001
    for i, name in enumerate(header):
        assert np.array_equal(arr[:, i], inproc.cols[name], equal_nan=True), name
    # (resends: none on an idle machine, but two spinning processes on a loaded one may
    # wait out the 20 ms resend; a resend changes nothing, the equality above is the check)
    assert r["fcu_stats"]["steps"] == 1001


def test_lossy_link_changes_wall_time_never_the_trajectory(tmp_path, procs):
    path = scenario_file(tmp_path, "practical", 1.0)
    fcu, port = start_fcu(procs, path)
    clean, _ = _sim_log(procs, path, port, tmp_path / "clean.csv", "--reset-counter", "1")
    fcu2, port2 = start_fcu(procs, path)
    with LossyRelay(port2, drop=0.05, dup=0.02, reorder=0.03) as relay:
        lossy, sim = _sim_log(procs, path, relay.port, tmp_path / "lossy.csv", "--resend-ms", "5",
                              "--reset-counter", "2")
    assert relay.counts["dropped"] > 50 and relay.counts["duplicated"] > 10 and relay.counts["reordered"] > 20
    summary = sim.lines[-1]
    assert int(re.search(r"(\d+) resends", summary).group(1)) > 0
    assert lossy.shape == clean.shape == (1001, len(SIM_COLUMNS))
    assert np.array_equal(lossy, clean, equal_nan=True)


def test_sim_killed_then_restarted_is_detected_and_flown_again(tmp_path, procs):
    path = scenario_file(tmp_path, "practical", 1.0)
    fcu_log = tmp_path / "fcu_log.csv"
    fcu, port = start_fcu(procs, path, "--sim-timeout", "0.3", "--log", str(fcu_log))
    long_path = scenario_file(tmp_path, "practical", 30.0)
    sim = procs("sim", "sim", "--scenario", long_path, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "1", "--no-zenoh",
                "--reset-counter", "10")
    assert fcu.wait_line(re.compile("sim connected"), 20.0)
    time.sleep(0.5)
    sim.proc.send_signal(signal.SIGKILL)
    sim.wait(10)
    assert fcu.wait_line(re.compile("sim link lost"), 10.0), fcu.lines
    assert fcu.proc.poll() is None  # the fcu keeps running
    log, sim2 = _sim_log(procs, path, port, tmp_path / "again.csv", "--reset-counter", "11")
    assert fcu.wait_line(re.compile(r"sim restarted \(reset_counter 10 -> 11"), 5.0), fcu.lines
    assert len(log) == 1001 and "done" in sim2.lines[-1]
    assert fcu.proc.poll() is None
    # the fcu's log streamed as it flew: the flight before the restart is its first segment,
    # on disk before the fcu stops; the flight after it the log itself, at exit
    first = tmp_path / "fcu_log.seg1.csv"
    _, before = read_rows(str(first))
    assert len(before) > 0 and before[-1][0] > before[0][0]
    fcu.proc.send_signal(signal.SIGINT)
    assert fcu.wait(10) == 0
    _, after = read_rows(str(fcu_log))
    assert len(after) == 1001 and after[0][0] < before[-1][0]  # time started again


def test_fcu_killed_sim_waits_reports_and_exits_cleanly(tmp_path, procs):
    path = scenario_file(tmp_path, "practical", 30.0)
    fcu, port = start_fcu(procs, path)
    sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "1", "--no-zenoh",
                "--fcu-timeout", "1.5")
    assert fcu.wait_line(re.compile("sim connected"), 20.0)
    fcu.proc.send_signal(signal.SIGKILL)
    fcu.wait(10)
    sim.wait(15)
    assert sim.proc.returncode == 3
    assert sim.wait_line(re.compile("no reply from the fcu for 1.0 s"), 1.0)
    assert re.search(r"sim: FAILED: no reply from the fcu .* giving up", sim.lines[-1])


def test_speed_one_paces_to_real_time(tmp_path):
    # Paced, never faster than real time: the sim waits for each step's deadline. How close
    # to 1.00 it stays is the machine's load, a bench figure (quadsitl bench lockstep), not
    # a test's: a busy core only makes it slower.
    path = scenario_file(tmp_path, "practical", 2.0)
    r = run_up(path, speed=1.0, out=None, echo=False, ground_bind=FREE_GROUND)
    assert r["sim_rc"] == 0
    line = r["sim_lines"][-1]
    sim_s, wall_s = map(float, re.search(r"([\d.]+) s sim time in ([\d.]+) s wall", line).groups())
    assert sim_s == pytest.approx(2.0)
    assert wall_s >= sim_s - 0.02, line  # (the line rounds to 10 ms); a free-running sim takes a fraction


def test_wall_clock_fcu_flies_a_free_running_sim(tmp_path):
    # --clock wall: the fcu runs its loops on wall deadlines, the sim free-runs in real time.
    path = scenario_file(tmp_path, "practical", 1.5)
    log = tmp_path / "wall_sim.csv"
    r = run_up(path, speed=1.0, out=None, echo=False, ground_bind=FREE_GROUND, extra_fcu=["--clock", "wall"],
               extra_sim=["--no-lockstep", "--log", str(log)])
    assert r["sim_rc"] == 0, r["sim_lines"][-3:]
    assert any("wall clock:" in ln for ln in r["fcu_lines"]), r["fcu_lines"][-3:]
    header, rows = read_rows(str(log))
    arr = np.array(rows)
    z = arr[:, header.index("z_m")]
    t = arr[:, header.index("t_s")]
    from fcu.core.trajectory import PaperTrajectory

    z_d = np.array([PaperTrajectory().sample(ti).pos_zup_m[2] for ti in t])
    # flown, not fallen: the loop closed over the wall clock (how well depends on the machine
    # keeping its deadlines: `quadsitl bench lockstep` reports the tracking and the jitter)
    assert np.abs(z - z_d).max() < 0.3 and z.max() > 0.5 * z_d.max() > 0.1


def test_wall_clock_fcu_flies_on_sensors_through_its_estimator(tmp_path):
    # GIVEN the realistic scenario (IMU + mocap, wind) free-running at real time, 2 s of it,
    # and an fcu on wall-clock deadlines: the IMU arrives when it arrives, not on its step
    path = scenario_file(tmp_path, "realistic", 2.0)
    log = tmp_path / "wall_sim.csv"
    stats = tmp_path / "fcu_stats.json"
    r = run_up(path, speed=1.0, out=None, echo=False, ground_bind=FREE_GROUND,
               extra_fcu=["--clock", "wall", "--stats-json", str(stats)],
               extra_sim=["--no-lockstep", "--log", str(log)])
    assert r["sim_rc"] == 0 and r["fcu_rc"] == 0, r["sim_lines"][-3:] + r["fcu_lines"][-3:]
    assert any("wall clock:" in ln for ln in r["fcu_lines"]), r["fcu_lines"][-3:]
    # THEN it flew the reference on its estimate (the true state): in process the climb-out
    # error is 8 cm at 0.95 s (m_hat and the integrator settling), then mm; here, on wall-clock
    # deadlines, the bound is what a loaded machine still keeps (`quadsitl bench lockstep`
    # reports the wall clock's tracking on this machine)
    header, rows = read_rows(str(log))
    arr = np.array(rows)
    t, z = arr[:, header.index("t_s")], arr[:, header.index("z_m")]
    from fcu.core.trajectory import PaperTrajectory

    z_d = np.array([PaperTrajectory().sample(ti).pos_zup_m[2] for ti in t])
    err = np.abs(z - z_d)
    assert t[-1] > 1.9 and err.max() < 0.4 and err[t >= 1.5].max() < 0.1, (err.max(), err[t >= 1.5].max())


@pytest.mark.parametrize("transport", ["tcp", "udp"])
def test_px4_plant_mode_flies_a_simulator_written_for_px4(tmp_path, procs, transport):
    import sys
    from pathlib import Path

    from gcs_tools.launch.up import Child

    path = scenario_file(tmp_path, "practical", 2.0)
    vehicle = str(Path(__file__).resolve().parents[2] / "fcu" / "vehicles" / "generic_quad_x.toml")
    plant_py = str(Path(__file__).with_name("px4_sim.py"))
    log = tmp_path / "px4_sim.csv"
    # every answer waited for (RotorPy's 10 ms of wall time is a race a loaded machine loses)
    wait = ["--reply-timeout-ms", "5000"]
    if transport == "tcp":
        plant = Child("px4_sim", [sys.executable, plant_py, path, "tcp", str(log), *wait], echo=False)
        m = plant.wait_line(re.compile(r"listening on tcp:127.0.0.1:(\d+)"), 20.0)
        assert m, plant.lines
        fcu = procs("fcu", "fcu", "--plant", "px4", "--sim", f"tcp:127.0.0.1:{m.group(1)}",
                    "--vehicle", vehicle)
    else:
        fcu = procs("fcu", "fcu", "--plant", "px4", "--sim", "udp:127.0.0.1:0", "--vehicle", vehicle)
        m = fcu.wait_line(PX4_PORT_LINE, 20.0)
        assert m, fcu.lines
        plant = Child("px4_sim", [sys.executable, plant_py, path, "udp", m.group(2), str(log), *wait], echo=False)
    try:
        plant.wait(120)
    finally:
        plant.stop()
    assert plant.proc.returncode == 0, plant.lines + fcu.lines[-5:]
    assert "heartbeat seen" in plant.lines[-1]
    header, rows = read_rows(str(log))
    arr = np.array(rows)
    from fcu.core.trajectory import PaperTrajectory

    ref = [PaperTrajectory().sample(t).pos_zup_m for t in arr[:, 0]]
    err = np.abs(arr[:, 1:4] - np.array(ref)).max(axis=0)
    assert len(arr) == 2001 and np.all(err < 0.03), err  # tracked to cm despite 1e-7 deg GPS steps


def test_wall_clock_fcu_flies_a_ground_scenario_and_logs_its_rows(tmp_path, procs):
    # GIVEN a ground scenario (demo: the Commander decides) flown with --clock wall; before the
    # one vehicle tick this loop never called the Commander and died on its first period
    path = scenario_file(tmp_path, "demo", 2.0)
    fcu_log = tmp_path / "fcu_wall.csv"
    fcu, port = start_fcu(procs, path, "--clock", "wall", "--log", str(fcu_log))
    sim = procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--no-lockstep",
                "--speed", "1", "--no-zenoh")
    # WHEN the sim has run its 2 s and the fcu is stopped
    assert sim.wait(30) == 0, sim.lines[-3:]
    assert fcu.stop() == 0, fcu.lines[-5:]
    # THEN the loop ran to the end (no task died) and --log has its rows: disarmed on the
    # ground, zero motors, nothing saturated, the setpoint on the ground
    assert any("wall clock:" in ln for ln in fcu.lines), fcu.lines[-5:]
    header, rows = read_rows(str(fcu_log))
    arr = np.array(rows)
    assert len(arr) > 100  # 2 s at 1 kHz of wall clock gives ~2000; a loaded machine fewer
    assert np.all(arr[:, header.index("motor1_cmd_n")] == 0.0)
    assert np.all(arr[:, header.index("saturated")] == 0.0)
    assert np.all(arr[:, header.index("u_n")] == 0.0)
    assert arr[:, header.index("z_m_d")].min() >= 0.0
