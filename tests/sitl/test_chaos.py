"""Chaos (issue 21, item 7): `quadsitl up --vehicles 3` flying a scripted flight each while a
random child (a sim or an fcu of any vehicle) is SIGKILLed every few seconds.

Each vehicle either flies on after its restart (a new sim: the fcu sees the time go back and
its script flies again; a new fcu: both anew) or, past `--restarts`, stops with a clear
error while the others fly on. Nothing hangs (up ends by itself, bounded), every child is
reaped by up as soon as it dies, and no process up started outlives it. Real processes on
127.0.0.1, ports of their own (instances 60..62), everything stopped by PID.
"""

from __future__ import annotations

import os
import random
import re
import signal
import time

from contract.csvlog import read_array, segment_paths
from sim.scenario import scenario_variant

VEHICLE_PIDS = re.compile(r"up: vehicle sysid (\d+) \(instance \d+\): .*; fcu pid (\d+), sim pid (\d+)")
RESTART = re.compile(r"up: sysid (\d+): the (fcu|sim) was killed by signal 9; restarting")
ERROR = re.compile(r"up: sysid (\d+): ERROR: the (fcu|sim) was killed by signal 9 after 2 restarts")
DONE = re.compile(r"up: sysid (\d+): sim exit 0, fcu exit 0; sim done: 10000 steps to t = 40\.000 s")
SCRIPT = """
[[step]]
t_s = 0.2
do = "arm"
wait = "armable"
[[step]]
t_s = 0.5
do = "takeoff"
alt_m = 3.0
[[step]]
t_s = 14.0
do = "land"
"""
KILL_EVERY_S = 2.5  # wall
RESTARTS = 2


def _state(pid: int) -> str | None:
    """The process state letter from /proc (Z: a zombie nobody reaped), None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return None


def _current(lines) -> dict[int, tuple[int, int]]:
    """sysid -> (fcu pid, sim pid), from the latest line up printed for each vehicle."""
    now: dict[int, tuple[int, int]] = {}
    for line in lines:
        if m := VEHICLE_PIDS.search(line):
            now[int(m.group(1))] = (int(m.group(2)), int(m.group(3)))
    return now


def test_random_kills_under_up_vehicles_3_restart_or_stop_each_vehicle_and_reap_every_child(procs, tmp_path):
    # GIVEN three vehicles on the ground scenario (its loops at 250 Hz, physics at 1 ms: a
    # quarter of the CPU), each flying a script (arm, take off to 3 m, land at 14 s) for 40 s
    # of sim time at twice real time, up restarting a vehicle at most twice
    script = tmp_path / "flight.toml"
    script.write_text(SCRIPT)
    scenario = tmp_path / "ground.toml"
    scenario.write_text(scenario_variant("ground", **{"fcu.inner_rate_hz": 250.0, "fcu.outer_rate_hz": 125.0,
                                                       "sim.physics_dt_s": 1e-3}))
    out = tmp_path / "out"
    up = procs("up", "up", "--scenario", str(scenario), "--vehicles", "3", "--instance", "60", "--speed", "2",
               "--duration", "40",
               "--script", str(script), "--no-zenoh", "--gcs", "udp:127.0.0.1:9", "--out", str(out),
               "--restarts", str(RESTARTS))
    assert up.wait_line(re.compile(r"up: 3 vehicles up"), 60.0), list(up.lines)
    started: set[int] = {pid for pair in _current(up.lines).values() for pid in pair}
    killed: list[tuple[int, str, int]] = []
    # WHEN a child is SIGKILLed every 2.5 s of wall time, five times, in a random order (seeded)
    # that kills an fcu and a sim and one vehicle three times, one more than its restarts
    plan = [(61, "fcu"), (62, "sim"), (63, "sim"), (63, "fcu"), (63, "sim")]
    random.Random(21).shuffle(plan)
    for sysid, side in plan:
        time.sleep(KILL_EVERY_S)
        pid = _current(up.lines)[sysid][0 if side == "fcu" else 1]
        assert _state(pid) not in (None, "Z") and up.proc.poll() is None, (sysid, side, list(up.lines)[-10:])
        os.kill(pid, signal.SIGKILL)
        killed.append((sysid, side, pid))
        # THEN up reaps it within a bounded time (no zombie) and says what it does
        end = time.monotonic() + 10.0
        while _state(pid) is not None and time.monotonic() < end:
            time.sleep(0.05)
        assert _state(pid) is None, (pid, _state(pid), list(up.lines)[-10:])
        started |= {p for pair in _current(up.lines).values() for p in pair}
    assert len(killed) == len(plan)
    # ... nothing hangs: up ends by itself once every vehicle has flown its time or stopped
    rc = up.wait(180.0)
    lines = list(up.lines)
    started |= {p for pair in _current(lines).values() for p in pair}
    # ... no process it started outlives it
    assert all(_state(pid) is None for pid in started), [(p, _state(p)) for p in started]
    restarts = [(int(m.group(1)), m.group(2)) for line in lines if (m := RESTART.search(line))]
    errors = {int(m.group(1)) for line in lines if (m := ERROR.search(line))}
    done = {int(m.group(1)) for line in lines if (m := DONE.search(line))}
    # every kill was answered: a restart, or (past the budget) the vehicle stopped with its reason

    print("kills", killed, "restarts", restarts, "stopped", sorted(errors), "done", sorted(done))
    per = {s: sum(1 for k in killed if k[0] == s) for s in (61, 62, 63)}
    assert len(restarts) + len(errors) == len(killed), (killed, restarts, errors)
    assert errors == {63}, (errors, lines[-8:])  # killed once more than its restarts
    for sysid, n in per.items():
        assert (sysid in errors) == (n > RESTARTS), (sysid, n, errors)
        assert (sysid in done) != (sysid in errors), (sysid, done, errors)
    assert rc == (1 if errors else 0), (rc, lines[-8:])
    # ... and each vehicle that finished flew its script after its last restart: its latest
    # logs (the sim's truth, the fcu's view) reach 3 m and come back down, the earlier
    # flights kept beside them as segments
    for sysid in done:
        cols, sim = read_array(str(out / f"sim{sysid}_log.csv"))
        z = sim[:, cols.index("z_m")]
        assert sim[-1, 0] == 40.0 and z.max() > 2.5 and z[-1] < 0.2, (sysid, z.max(), z[-1])
        n_restarts = sum(1 for s, _ in restarts if s == sysid)
        assert len(segment_paths(str(out / f"sim{sysid}_log.csv"))) == n_restarts
        assert len(segment_paths(str(out / f"fcu{sysid}_log.csv"))) == n_restarts
        cols, fcu = read_array(str(out / f"fcu{sysid}_log.csv"))
        assert fcu[-1, 0] == 40.0 and fcu[:, cols.index("z_m_est")].max() > 2.5
