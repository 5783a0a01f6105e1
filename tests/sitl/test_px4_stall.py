"""--plant px4 over TCP against a simulator that stops reading (issue 21, item 2): the fcu's
writes to it are bounded (fcu/px4_sim_service.py: 64 KB queued, then at most 5 s for the
simulator to read), after which the connection is dropped with the reason and the fcu waits
for the simulator again; its memory never grows with what the simulator does not read."""

from __future__ import annotations

import os
import re
import socket
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from fcu.px4_sim_service import DRAIN_TIMEOUT_S, WRITE_BOUND_BYTES  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
VEHICLE = str(ROOT / "fcu" / "vehicles" / "crazyflie.toml")
STALLED = re.compile(r"the simulator reads nothing \((\d+) bytes queued for ([\d.]+) s\)")


def _step(mav, t_us: int) -> bytes:
    """One simulator step at rest on the ground: HIL_STATE_QUATERNION then HIL_SENSOR."""
    state = mav.hil_state_quaternion_encode(t_us, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0, 0, 0,
                                            0, 0, 0, 0, 0, 0, 0, -1000).pack(mav)
    sensor = mav.hil_sensor_encode(t_us, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 25.0,
                                   7 | 56, 0).pack(mav)
    return state + sensor


def test_a_simulator_that_stops_reading_is_dropped_at_the_bound_and_found_again(procs):
    # GIVEN a TCP "simulator" with a small receive buffer that accepts the fcu, then sends
    # lockstep steps and never reads the fcu's answers
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as ls:
        ls.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        ls.bind(("127.0.0.1", 0))
        ls.listen(2)
        ls.settimeout(30.0)
        fcu = procs("fcu", "fcu", "--plant", "px4", "--sim", f"tcp:127.0.0.1:{ls.getsockname()[1]}",
                    "--vehicle", VEHICLE)
        conn, _ = ls.accept()
        mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        sent, stalled, deadline = 0, None, time.monotonic() + 60.0
        with conn:
            conn.settimeout(0.2)
            # WHEN it sends until the fcu gives up on it (bounded in steps and wall time)
            for k in range(2_000_000):
                try:
                    conn.sendall(_step(mav, k * 1000))
                    sent += 1
                except TimeoutError:  # the fcu waits on its own writes, reading nothing meanwhile
                    if fcu.wait_line(STALLED, 0.0) or time.monotonic() > deadline:
                        break
                except OSError:
                    break  # it closed the connection
                if k % 500 == 0 and (fcu.wait_line(STALLED, 0.0) or time.monotonic() > deadline):
                    break
            stalled = fcu.wait_line(STALLED, DRAIN_TIMEOUT_S + 10.0)
            # THEN it said why, with what it had queued: past the bound by at most the answers
            # to one read (64 KB of steps, each answered by fewer bytes than it takes)
            assert stalled, (sent, list(fcu.lines)[-5:])
            queued, waited = int(stalled.group(1)), float(stalled.group(2))
            assert WRITE_BOUND_BYTES < queued < 2 * WRITE_BOUND_BYTES and waited == DRAIN_TIMEOUT_S, stalled.group(0)
            assert sent > 100  # it was answering steps before the stall
        # ... it is still up, and connects again to the simulator it lost
        assert fcu.proc.poll() is None, list(fcu.lines)[-5:]
        again, _ = ls.accept()
        again.close()
    assert fcu.wait_line(re.compile("connected to the simulator"), 10.0, since=0)
    assert sum("connected to the simulator on" in line for line in fcu.lines) >= 2, list(fcu.lines)[-5:]
