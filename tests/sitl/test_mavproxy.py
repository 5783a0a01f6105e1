"""MAVProxy against the fcu, as a PX4 SITL user drives it: connect (the mode by PX4 name, no
fence breach without a fence), list and set parameters, load a waypoint file, list the
modes, select modes by name, arm, take off, fly the mission, RTL in the air, land.

MAVProxy's full dependency set pulls in vtk and opencv; the README's test command installs
it with ``pip install --no-deps MAVProxy`` (its light dependencies are in the test extras).
Its ``--cmd`` runs before the first heartbeat, so the commands go in on stdin, each after
the output of the one before.

What MAVProxy (1.8.75, pymavlink 2.4.50) itself cannot do for a PX4 autopilot, against PX4
SITL as here (read in its sources, seen in this test):

- ``mode NAME`` (and ``rtl``, ``loiter``, any mode name typed as a command) looks the name up
  in pymavlink's ``px4_map``, whose values are (base_mode, main, sub) tuples, and hands the
  tuple to ``set_mode``, which packs it as param1: "ERROR in command ...: required argument
  is not a float", nothing is sent. The test then sends what that lookup meant, the
  DO_SET_MODE of ``px4_map[NAME]``, with ``long DO_SET_MODE`` (a user's workaround too).
- ``auto`` is not in ``px4_map`` (PX4 has MISSION, not AUTO): "Unknown command 'auto'".
- ``land`` sends MAV_CMD_DO_LAND_START (ArduPilot's landing sequence); with no DO_LAND_START
  item this fcu lands where it is (PX4 would refuse), so ``land`` lands a multicopter.
"""

from __future__ import annotations

import re
import shutil
import sys
from pathlib import Path

from pymavlink import mavutil

from contract.urls import GCS_PORT_LINE
from fcu.params import LINK_PARAMS, PARAMS, VEHICLE_PARAMS
from gcs_tools.launch.up import Child

from .conftest import scenario_file, start_fcu

# item 0 is flown by PX4 (no ArduPilot home item): a takeoff here; then three waypoints
# 2 m above home, the last 8 m east of home so that the way back takes a while
WAYPOINTS = """QGC WPL 110
0\t1\t3\t22\t0\t0\t0\t0\t47.397742\t8.545594\t2\t1
1\t0\t3\t16\t0\t0\t0\t0\t47.397778\t8.545594\t2\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.397778\t8.545647\t2\t1
3\t0\t3\t16\t0\t0\t0\t0\t47.397742\t8.545700\t2\t1
"""
PX4_MODES = ("MANUAL", "STABILIZED", "ACRO", "ALTCTL", "POSCTL", "LOITER", "MISSION", "RTL", "LAND",
             "OFFBOARD", "TAKEOFF")
# pymavlink's set_mode given px4_map's (base_mode, main, sub) tuple
TUPLE_BUG = r"ERROR in command.*required argument is not a float"


def _mavproxy() -> str:
    exe = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
    assert exe, "MAVProxy is missing: the README's test command installs it (pip install --no-deps MAVProxy)"
    return exe


class MavproxyConsole:
    """MAVProxy as a user runs it (its own process, commands on stdin), for the tests:
    ``do(cmd, expect)`` types a command and waits for a line matching ``expect``, ``wait``
    waits for one since line ``since``; both fail with MAVProxy's and the fcu's last lines."""

    def __init__(self, port: int, cwd, fcu) -> None:
        self.fcu = fcu
        self.child = Child("mavproxy", [sys.executable, _mavproxy(), "--master", f"udpout:127.0.0.1:{port}"],
                           echo=False, stdin=True, cwd=str(cwd))
        self.lines = self.child.lines

    def send(self, cmd: str) -> int:
        return self.child.send(cmd)

    def wait_line(self, pattern, timeout_s: float, since: int = 0):
        return self.child.wait_line(pattern, timeout_s, since=since)

    def wait(self, expect: str, since: int, timeout_s: float) -> re.Match:
        found = self.child.wait_line(re.compile(expect), timeout_s, since=since)
        assert found, (expect, self.child.lines[-30:], self.fcu.lines[-10:])
        return found

    def do(self, cmd: str, expect: str, timeout_s: float = 20.0) -> re.Match:
        found = self.child.wait_line(re.compile(expect), timeout_s, since=self.child.send(cmd))
        assert found, (cmd, self.child.lines[-30:], self.fcu.lines[-10:])
        return found

    def end_input(self) -> None:
        self.child.proc.stdin.close()

    def stop(self) -> None:
        self.child.stop()


def test_mavproxy_params_waypoints_modes_mission_rtl_land(tmp_path, procs):
    scenario = scenario_file(tmp_path, "demo", duration_s=3600.0)  # the vehicle outlives the session
    fcu, port = start_fcu(procs, scenario, "--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    assert m, fcu.lines
    procs("sim", "sim", "--scenario", scenario, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "2", "--no-zenoh")
    (tmp_path / "m.waypoints").write_text(WAYPOINTS)
    mp = MavproxyConsole(int(m.group(2)), tmp_path, fcu)
    do, wait = mp.do, mp.wait
    workarounds = []
    try:
        assert mp.wait_line(re.compile(r"Detected vehicle 1:1"), 30.0), mp.lines

        def mode(cmd: str, name: str) -> str:
            """``cmd`` (``mode NAME`` or a mode typed as a command); if MAVProxy fails on it
            before sending, the DO_SET_MODE it meant. The COMMAND_ACK's result."""
            got = do(cmd, rf"Got COMMAND_ACK: DO_SET_MODE: (\w+)|{TUPLE_BUG}")
            if got.group(1) is None:
                workarounds.append(cmd)
                base, main, sub = mavutil.px4_map[name]
                got = do(f"long DO_SET_MODE {base} {main} {sub}", r"Got COMMAND_ACK: DO_SET_MODE: (\w+)")
            return got.group(1)

        # GIVEN a vehicle on the ground, disarmed: its mode by PX4 name (AUTO.LOITER)
        wait(r"Mode LOITER", 0, 15.0)
        got = do("param fetch", r"Received (\d+) parameters( \(ftp\))?", 30.0)
        assert int(got.group(1)) == len(PARAMS) + len(LINK_PARAMS) + len(VEHICLE_PARAMS)
        assert got.group(2), got.group(0)  # as one file over MAVLink FTP, @PARAM/param.pck
        mp.send("param set QS_TILT_MAX 30")
        shown = []
        for _ in range(10):  # ask the vehicle (MAVProxy's cache can lag a set: it retries)
            got = do("param fetch QS_TILT_MAX", r"QS_TILT_MAX = (\S+)", 5.0)
            shown.append(float(got.group(1)))
            if shown[-1] == 30.0:
                break
        assert shown[-1] == 30.0, (shown, mp.lines[-40:], fcu.lines[-15:])
        do("param show QS_TILT_MAX", r"QS_TILT_MAX\s+30(\.0+)?\b")
        # out of range: the fcu keeps its value and says why (STATUSTEXT, shown as "AP: ...")
        do("param set QS_TILT_MAX 200", r"AP: .*QS_TILT_MAX")
        do("wp load m.waypoints", r"Sent all 4 waypoints")
        do("wp list", r"Saved 4 waypoints")

        # `mode` lists PX4's modes (pymavlink's px4_map, chosen by MAV_AUTOPILOT_PX4)
        listed = do("mode", r"Available modes:\s+(.*)").group(1).replace(" ", "").split(",")
        assert set(PX4_MODES) <= set(listed) and "GUIDED" not in listed, listed
        # WHEN modes are selected by name on the ground
        assert mode("mode LOITER", "LOITER") == "ACCEPTED"  # HOLD on the ground: stays there
        # POSCTL flies sticks: refused without MANUAL_CONTROL, and the vehicle says why
        since = len(mp.lines)
        assert mode("mode POSCTL", "POSCTL") == "TEMPORARILY_REJECTED"
        wait(r"AP: POSCTL refused", since, 10.0)

        # arm, take off (MAVProxy's param7 is relative: 2 m above home)
        do("arm throttle", r"^ARMED")
        do("takeoff 2", r"Got COMMAND_ACK: NAV_TAKEOFF: ACCEPTED")
        assert fcu.wait_line(re.compile(r"mode TAKEOFF -> HOLD"), 30.0), fcu.lines[-10:]

        # the mission: `auto` is ArduPilot's name; PX4's is MISSION
        since = mp.send("auto")
        auto = mp.wait_line(re.compile(r"Got COMMAND_ACK: (DO_SET_MODE|MISSION_START): (\w+)|Unknown command 'auto'"),
                            10.0, since=since)
        assert auto, mp.lines[-10:]
        if auto.group(1) is None:
            workarounds.append("auto")
            assert mode("mode MISSION", "MISSION") == "ACCEPTED"
        else:
            assert auto.group(2) == "ACCEPTED"
        wait(r"Mode MISSION", since, 15.0)
        wait(r"waypoint 3", since, 40.0)  # MISSION_CURRENT of the last item
        wait(r"AP: mission complete", since, 30.0)  # past the last item: HOLD there

        # THEN `rtl` in the air: RTL, not OFFBOARD
        since = len(mp.lines)
        assert mode("rtl", "RTL") == "ACCEPTED"
        wait(r"Mode RTL", since, 10.0)
        # and `land` (DO_LAND_START) lands on the way home
        do("land", r"Got COMMAND_ACK: DO_LAND_START: ACCEPTED")
        wait(r"Mode LAND", since, 10.0)
        wait(r"^DISARMED", since, 40.0)  # touched down, auto-disarmed
        mp.end_input()  # end of input: MAVProxy quits
    finally:
        mp.stop()
        (tmp_path / "mavproxy.out").write_text("\n".join(mp.lines))  # kept for a failure's reader
    print("MAVProxy could not itself send:", workarounds)
    assert fcu.proc.poll() is None
    assert any(re.search(r"param QS_TILT_MAX = 30 \(was 35\)", line) for line in fcu.lines), fcu.lines[-20:]
    assert not any("fence breach" in line for line in mp.lines), "no fence, no breach"
    assert not any("Mode(" in line for line in mp.lines)  # every mode had its PX4 name
    modes = [line.removeprefix("fcu: mode ") for line in fcu.lines if line.startswith("fcu: mode ")]
    # the ground's LOITER and POSCTL requests changed nothing; never OFFBOARD
    assert modes == ["DISARMED -> IDLE", "IDLE -> TAKEOFF", "TAKEOFF -> HOLD", "HOLD -> MISSION", "MISSION -> HOLD",
                     "HOLD -> RTL", "RTL -> LAND", "LAND -> LANDED", "LANDED -> DISARMED"], modes
