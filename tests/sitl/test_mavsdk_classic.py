"""MAVSDK-Python's classic examples (``mavsdk`` < 4, the gRPC API most users' scripts are
written for) flown against real sim and fcu processes.

``mavsdk`` 4.x (the test extras) is another API under the same import name, so the classic
one gets a venv of its own in the clone (``.venv-mavsdk3``), made by the README's test
command (and `.ci/run`) before pytest starts, never during a test: without it these tests
fail at once, with the command that makes it. The flows are in tests/sitl/mavsdk_classic_flows.py, written
with that API as the examples use it; each run prints one RESULT line that is checked here.
"""

from __future__ import annotations

import json
import re
import socket
import subprocess
from pathlib import Path

import pytest

from gcs_tools.launch.stack import Child, Stack

from .conftest import scenario_file, start_fcu

ROOT = Path(__file__).resolve().parents[2]
VENV = ROOT / ".venv-mavsdk3"
FLOWS = Path(__file__).with_name("mavsdk_classic_flows.py")
PIN = "mavsdk>=3,<4"


def _free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


MAKE_VENV = f"python3 -m venv .venv-mavsdk3 && .venv-mavsdk3/bin/pip install -q '{PIN}'"


@pytest.fixture(scope="session")
def classic_python() -> str:
    """The python of the clone's venv with ``mavsdk<4``; a failure naming the command that
    makes it if it is missing (nothing is installed here)."""
    py = VENV / "bin" / "python"
    probe = [str(py), "-c", "import importlib.metadata as m; v = m.version('mavsdk'); assert v < '4', v"]
    got = subprocess.run(probe, capture_output=True, text=True, timeout=60) if py.exists() else None
    if got is None or got.returncode != 0:
        why = "missing" if got is None else f"without {PIN}: {got.stderr.strip().splitlines()[-1:]}"
        pytest.fail(f"{VENV} is {why}; the README's test command makes it: {MAKE_VENV}", pytrace=False)
    return str(py)


# every flow, in one client process against one vehicle (a vehicle, a mavsdk_server and its
# connection each cost seconds to start): each flow ends landed and disarmed at home (the
# mission returns there), so the next one starts where a fresh vehicle would; each test
# below checks its own flows' results, and a flow that fails names itself in "error" and
# stops the ones after it
FLOWS_TAKEOFF = ["telemetry", "takeoff_and_land", "goto", "return_to_launch"]
FLOWS_MISSION = ["mission"]
FLOWS_OFFBOARD = ["offboard_position_ned", "offboard_velocity_ned"]
ALL_FLOWS = FLOWS_TAKEOFF + FLOWS_MISSION + FLOWS_OFFBOARD


def _run_flows(procs, tmp_path, python: str, flows: list[str], speed: float = 2.0,
               timeout_s: float = 720.0) -> dict:
    api_port = _free_port()
    scenario = scenario_file(tmp_path, "demo", duration_s=3600.0)  # the flows end the run, not the sim
    fcu, port = start_fcu(procs, scenario, "--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0",
                          "--gcs", f"udp:127.0.0.1:{api_port}")
    assert fcu.wait_line(re.compile("ground link on"), 10.0), fcu.lines
    procs("sim", "sim", "--scenario", scenario, "--fcu", f"udp:127.0.0.1:{port}", "--speed", str(speed),
          "--no-zenoh")
    client = Child("mavsdk3", [python, str(FLOWS), "--port", str(api_port), "--grpc-port",
                               str(_free_port(socket.SOCK_STREAM)), *flows], echo=False)
    try:
        line = client.wait_line(re.compile(r"^RESULT (.*)"), timeout_s)
    finally:
        client.stop()
        print("\n".join(client.lines[-40:]))  # shown on a failure
        print("\n".join(fcu.lines[-30:]))
    assert line is not None, client.lines[-20:]
    out = json.loads(line.group(1))
    out["fcu_alive"] = fcu.proc.poll() is None
    return out


@pytest.fixture(scope="module")
def flown(classic_python, tmp_path_factory) -> dict:
    """ALL_FLOWS flown once by one client (its RESULT), for every test of this module."""
    with Stack(echo=False, interrupt=True) as stack:

        def procs(name: str, *args: str) -> Child:
            return stack.start_cli(name, *args)

        procs.stack = stack
        yield _run_flows(procs, tmp_path_factory.mktemp("classic"), classic_python, ALL_FLOWS, speed=0.0)


def _check_flown(out: dict, flows: list[str]) -> None:
    """What each run was checked for: the flows flown to their end, and the fcu still up."""
    done = out.get("done", [])
    assert all(f in done for f in flows), (flows, done, out.get("error"))
    assert out["fcu_alive"]


def test_classic_takeoff_and_land_goto_return_to_launch_telemetry(flown):
    out = flown
    _check_flown(out, FLOWS_TAKEOFF)
    tel = out["telemetry"]
    assert tel["in_air"] is False and tel["satellites"] > 0 and tel["battery_pct"] > 0
    assert abs(tel["abs_alt_m"] - 488.0) < 0.5  # PX4 SITL's home
    assert out["takeoff_alt_m"] == pytest.approx(3.0, abs=0.2)  # set_takeoff_altitude
    assert out["goto_north_m"] == pytest.approx(4.0, abs=0.3)
    assert out["rtl_mode"] == "RETURN_TO_LAUNCH"
    assert out["rtl_landed_from_home_m"] < 0.5


def test_classic_offboard_position_and_velocity_from_the_ground(flown):
    out = flown
    _check_flown(out, FLOWS_OFFBOARD)
    assert out.get("offboard_error") is None and out["offboard_started_on_ground"] is True
    assert len(out["offboard_heading_deg"]) == 2  # both flows turned to face East


def test_classic_mission_until_finished_then_rtl(flown):
    out = flown
    _check_flown(out, FLOWS_MISSION)
    assert out["mission_finished"] is True
    total = out["progress"][-1][1]
    assert out["progress"][-1] == [total, total] and total >= 3
    assert out["mission_landed_from_home_m"] < 0.5  # set_return_to_launch_after_mission
