"""--plant px4 against a simulator that sends what RotorPy 3.x sends (tests/sitl/px4_sim.py),
with RotorPy's Crazyflie: the vehicle TOML alone flies it, over TCP and UDP, whichever side
starts first, and again from its first state after the simulator restarts."""

from __future__ import annotations

import re
import socket
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from contract.csvlog import read_rows
from fcu.core.trajectory import PaperTrajectory
from gcs_tools.launch.up import Child

from .px4_sim import crazyflie_scenario

ROOT = Path(__file__).resolve().parents[2]
VEHICLE = str(ROOT / "fcu" / "vehicles" / "crazyflie.toml")
PLANT_PY = str(Path(__file__).with_name("px4_sim.py"))
LISTEN = re.compile(r"px4_sim: listening on (?:tcp|udp):127.0.0.1:(\d+)")
DURATION_S = 3.0
RMS_MAX_M = 0.02  # the paper's path (0.5 m circle, 1.5 m climb) on a 0.03 kg vehicle
MASS_TOL = 0.1  # m_hat within 10 % of 0.03 kg at the end
REPLY_WAIT_MS = "5000"  # px4_sim's wait for each answer (RotorPy's own: 10 ms)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _plant(tmp_path: Path, name: str, mode: str, duration_s: float, *extra: str) -> Child:
    scenario = tmp_path / f"crazyflie-{duration_s}.toml"
    scenario.write_text(crazyflie_scenario(duration_s))
    # RotorPy steps with zero motors when no answer comes within 10 ms of wall time: a race a
    # loaded machine loses now and then (a 0.03 kg vehicle falls), not a property of the
    # protocol, so the plant here waits for every answer (REPLY_WAIT_MS)
    return Child(name, [sys.executable, PLANT_PY, str(scenario), mode, str(tmp_path / f"{name}.csv"),
                        "--crazyflie", "--reply-timeout-ms", REPLY_WAIT_MS, *extra], echo=False)


def _done(plant: Child, timeout_s: float = 120.0) -> None:
    try:
        plant.wait(timeout_s)
    finally:
        plant.stop()
    assert plant.proc.returncode == 0, plant.lines[-5:]
    print(plant.lines[-1])


def _tracking_rms_m(tmp_path: Path, name: str) -> float:
    header, rows = read_rows(str(tmp_path / f"{name}.csv"))
    arr = np.array(rows)
    assert len(arr) == round(DURATION_S * 1000) + 1  # every step flown
    ref = np.array([PaperTrajectory().sample(t).pos_zup_m for t in arr[:, 0]])
    err = np.linalg.norm(arr[:, 1:4] - ref, axis=1)
    return float(np.sqrt(np.mean(err**2)))


def _fcu_rows(fcu: Child, log: Path) -> tuple[list[str], np.ndarray]:
    assert fcu.stop() == 0, fcu.lines[-5:]
    header, rows = read_rows(str(log))
    return header, np.array(rows)


def _fcu(procs, sim_url: str, log: Path) -> Child:
    return procs("fcu", "fcu", "--plant", "px4", "--sim", sim_url, "--vehicle", VEHICLE, "--log", str(log))


def _check_flight(tmp_path: Path, plant_name: str, header, arr: np.ndarray) -> None:
    rms = _tracking_rms_m(tmp_path, plant_name)
    m_hat = arr[-1, header.index("mass_est_kg")]
    print(f"crazyflie: tracking RMS {rms * 1000:.1f} mm, m_hat {m_hat:.4f} kg", plant_name)
    assert rms < RMS_MAX_M, rms
    assert abs(m_hat - 0.03) < MASS_TOL * 0.03, m_hat


def test_crazyflie_over_tcp_from_the_vehicle_toml_alone(tmp_path, procs):
    # GIVEN RotorPy's Crazyflie listening on TCP (tcpin, waiting for a heartbeat)
    plant = _plant(tmp_path, "sim", "tcp", DURATION_S)
    m = plant.wait_line(LISTEN, 20.0)
    assert m, plant.lines
    # WHEN the fcu connects with only the vehicle TOML
    log = tmp_path / "fcu.csv"
    fcu = _fcu(procs, f"tcp:127.0.0.1:{m.group(1)}", log)
    _done(plant)
    # THEN every step is flown, on the path, and m_hat finds the 0.03 kg
    assert "heartbeat seen" in plant.lines[-1]
    header, arr = _fcu_rows(fcu, log)
    _check_flight(tmp_path, "sim", header, arr)


@pytest.mark.parametrize("first", ["fcu", "sim"])
def test_crazyflie_over_udp_whichever_side_starts_first(tmp_path, procs, first):
    # GIVEN RotorPy's udpin (binds, waits for a heartbeat) and the fcu sending to it
    port = _free_udp_port()
    log = tmp_path / "fcu.csv"
    if first == "fcu":
        fcu = _fcu(procs, f"udpout:127.0.0.1:{port}", log)
        assert fcu.wait_line(re.compile(r"sending heartbeats to the simulator"), 20.0), fcu.lines
        time.sleep(1.5)  # the fcu has been calling an empty port for a while
        plant = _plant(tmp_path, "sim", "udpin", DURATION_S, "--port", str(port))
    else:
        plant = _plant(tmp_path, "sim", "udpin", DURATION_S, "--port", str(port))
        assert plant.wait_line(LISTEN, 20.0), plant.lines
        time.sleep(0.5)
        fcu = _fcu(procs, f"udpout:127.0.0.1:{port}", log)
    # WHEN the simulator runs its course
    _done(plant)
    # THEN it was flown all the way
    header, arr = _fcu_rows(fcu, log)
    _check_flight(tmp_path, "sim", header, arr)


@pytest.mark.parametrize("mode", ["tcp", "udpin"])
def test_a_restarted_simulator_is_flown_from_its_first_state(tmp_path, procs, mode):
    # GIVEN a simulator that stops after 0.7 s (mid-climb) and is started again on the same port
    port = _free_udp_port() if mode == "udpin" else 0
    first = _plant(tmp_path, "first", mode, 0.7, "--port", str(port))
    m = first.wait_line(LISTEN, 20.0)
    assert m, first.lines
    port = int(m.group(1))
    log = tmp_path / "fcu.csv"
    scheme = "tcp" if mode == "tcp" else "udpout"
    fcu = _fcu(procs, f"{scheme}:127.0.0.1:{port}", log)
    _done(first)
    second = _plant(tmp_path, "second", mode, DURATION_S, "--port", str(port))
    # WHEN the second run is over
    _done(second)
    # THEN the fcu saw the restart, started over (time, origin, estimates) and flew the
    # second run as well as a first one
    header, arr = _fcu_rows(fcu, log)
    assert any("1 simulator restarts" in ln for ln in fcu.lines), fcu.lines
    # the log holds the second run from its first state; the first run's is kept beside it
    # (--log streams: a restart closes it as a segment)
    first_header, before = read_rows(str(tmp_path / "fcu.seg1.csv"))
    assert first_header == header and len(before) > 0
    t = arr[:, header.index("t_s")]
    assert t[0] == 0.0 and np.all(np.diff(t) > 0) and before[-1][header.index("t_s")] > 0.5
    assert arr[0, header.index("mass_est_kg")] == before[0][header.index("mass_est_kg")]
    _check_flight(tmp_path, "second", header, arr)
