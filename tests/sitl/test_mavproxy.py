"""MAVProxy against the fcu: connect, list and set parameters, load a waypoint file, arm.

MAVProxy's full dependency set pulls in vtk and opencv; the README's test command installs
it with ``pip install --no-deps MAVProxy`` (its light dependencies are in the test extras).
Its ``--cmd`` runs before the first heartbeat, so the commands go in on stdin, each after
the output of the one before.
"""

from __future__ import annotations

import re
import shutil
import sys
from pathlib import Path

from contract.urls import GCS_PORT_LINE
from fcu.params import LINK_PARAMS, PARAMS, VEHICLE_PARAMS
from gcs_tools.up import Child

from .conftest import start_fcu

WAYPOINTS = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488\t1
1\t0\t3\t22\t0\t0\t0\t0\t47.397742\t8.545594\t2\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.397800\t8.545594\t2\t1
3\t0\t3\t21\t0\t0\t0\t0\t47.397800\t8.545594\t0\t1
"""


def _mavproxy() -> str:
    exe = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
    assert exe, "MAVProxy is missing: the README's test command installs it (pip install --no-deps MAVProxy)"
    return exe


def test_mavproxy_lists_sets_params_loads_waypoints_and_arms(tmp_path, procs):
    fcu, port = start_fcu(procs, "demo", "--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    assert m, fcu.lines
    procs("sim", "sim", "--scenario", "demo", "--fcu", f"udp:127.0.0.1:{port}", "--speed", "1", "--no-zenoh")
    (tmp_path / "m.waypoints").write_text(WAYPOINTS)
    mp = Child("mavproxy", [sys.executable, _mavproxy(), "--master", f"udpout:127.0.0.1:{m.group(2)}"], echo=False, stdin=True, cwd=str(tmp_path))
    try:
        assert mp.wait_line(re.compile(r"Detected vehicle 1:1"), 30.0), mp.lines

        def do(cmd: str, expect: str, timeout_s: float = 20.0) -> re.Match:
            found = mp.wait_line(re.compile(expect), timeout_s, since=mp.send(cmd))
            assert found, (cmd, mp.lines[-30:], fcu.lines[-10:])
            return found

        got = do("param fetch", r"Received (\d+) parameters", 30.0)
        assert int(got.group(1)) == len(PARAMS) + len(LINK_PARAMS) + len(VEHICLE_PARAMS)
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
        do("arm throttle", r"^ARMED")
        do("disarm", r"DISARMED")
        mp.proc.stdin.close()  # end of input: MAVProxy quits
    finally:
        mp.stop()
        (tmp_path / "mavproxy.out").write_text("\n".join(mp.lines))  # kept for a failure's reader
    assert fcu.proc.poll() is None
    assert any(re.search(r"param QS_TILT_MAX = 30 \(was 35\)", line) for line in fcu.lines), fcu.lines[-20:]
