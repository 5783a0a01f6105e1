"""`quadsitl bench soak`: the sim and the fcu in lockstep at full speed for an hour of sim
time (or any), flown from the ground link throughout, memory, threads and file descriptors
of both watched from /proc, and the checks that nothing was lost or leaked.
"""

from __future__ import annotations

import math
import time

from fcu.vehicle.modes import mode_from_px4, px4_main_sub


def _proc_sample(pid: int) -> dict | None:
    """RSS (kB), threads and open file descriptors of a live process, from /proc."""
    import os

    try:
        with open(f"/proc/{pid}/status") as f:
            status = dict(line.split(":", 1) for line in f if ":" in line)
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except (OSError, ValueError):
        return None  # gone
    if "VmRSS" not in status:
        return None  # exited, not yet reaped
    return {"rss_kb": int(status["VmRSS"].split()[0]), "threads": int(status["Threads"]), "fds": fds}


class _Ground:
    """The soak's ground station: a pymavlink connection and what the vehicle last said
    (armed, PX4 mode, sim time from time_boot_ms). Every wait is bounded in wall time."""

    def __init__(self, conn, sim_alive) -> None:
        self.conn = conn
        self.sim_alive = sim_alive
        self.armed = False
        self.mode = None  # the vehicle's Mode, from its heartbeat
        self.alt_m = 0.0  # above the origin, from LOCAL_POSITION_NED
        self.t_s = 0.0
        self.texts: list[str] = []
        self.counts: dict[str, int] = {}
        self._beat = 0.0

    def count(self, what: str) -> None:
        self.counts[what] = self.counts.get(what, 0) + 1

    def pump(self, wall_s: float) -> None:
        from gcs_tools.ground.mission_client import M

        end = time.monotonic() + wall_s
        for _ in range(100_000):
            now = time.monotonic()
            if now >= end:
                return
            if now - self._beat > 0.5:  # a GCS heartbeat twice a second: the datalink failsafe
                self._beat = now
                self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            m = self.conn.recv_match(blocking=True, timeout=min(0.1, max(end - now, 0.001)))
            if m is None or m.get_srcSystem() != self.conn.target_system:
                continue
            self._seen(m)

    def _seen(self, m) -> None:
        from gcs_tools.ground.mission_client import M

        kind = m.get_type()
        if hasattr(m, "time_boot_ms"):
            self.t_s = max(self.t_s, m.time_boot_ms * 1e-3)
        if kind == "HEARTBEAT":
            self.armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = mode_from_px4(*px4_main_sub(m.custom_mode))
        elif kind == "LOCAL_POSITION_NED":
            self.alt_m = -m.z
        elif kind == "STATUSTEXT" and len(self.texts) < 10_000:
            self.texts.append(m.text)

    def wait(self, cond, sim_s: float, wall_s: float) -> bool:
        """Until cond() holds, at most sim_s of sim time and wall_s of wall time."""
        t0, end = self.t_s, time.monotonic() + wall_s
        while time.monotonic() < end and self.sim_alive():
            if cond():
                return True
            if self.t_s - t0 > sim_s:
                return False
            self.pump(0.05)
        return cond()

    def command(self, name: str, cmd: int, *params: float) -> int | None:
        from gcs_tools.ground.mission_client import M, MissionError, command

        try:
            result = command(self.conn, cmd, *params, timeout_s=3.0)
        except MissionError:
            self.count(f"{name}: no ack")
            return None
        self.count(f"{name}: {M.enums['MAV_RESULT'][result].name.removeprefix('MAV_RESULT_')}")
        return result

    def param_set(self, pid: str, value: float) -> None:
        from gcs_tools.ground.mission_client import M

        self.conn.mav.param_set_send(self.conn.target_system, self.conn.target_component, pid.encode(), value,
                                     M.MAV_PARAM_TYPE_REAL32)
        self.count("param set")
        self.conn.mav.param_request_read_send(self.conn.target_system, self.conn.target_component,
                                              pid.encode(), -1)

    def chatter(self, k: int) -> None:
        """What a ground station does in flight besides commanding: tune, read, rates."""
        from gcs_tools.ground.mission_client import M

        self.param_set("QS_TILT_MAX", 30.0 if k % 2 else 35.0)
        rate_us = 20_000 if k % 2 else 50_000
        self.command("message interval", M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, rate_us)
        if k % 3 == 0:
            self.conn.mav.mission_request_list_send(self.conn.target_system, self.conn.target_component,
                                                    M.MAV_MISSION_TYPE_MISSION)
            self.count("mission request list")


def _fly_cycle(g: _Ground, k: int, items, home) -> None:
    """One flight: even cycles upload the mission and fly it; odd ones take off, reposition,
    return. Both end landed and disarmed (or at the end of the sim time)."""
    from gcs_tools.ground.mission_client import M, MissionError, upload

    if k % 2 == 0:
        try:
            upload(g.conn, items, timeout_s=10.0)
            g.count("mission upload")
        except MissionError:
            g.count("mission upload failed")
    g.wait(lambda: not g.armed, 30.0, 30.0)
    if g.command("arm", M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != M.MAV_RESULT_ACCEPTED:
        return
    g.wait(lambda: g.armed, 5.0, 30.0)  # the heartbeat says so (1 Hz of sim time)
    if k % 2 == 0:
        g.command("mission start", M.MAV_CMD_MISSION_START, 0, 0)
    else:
        g.command("takeoff", M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
        g.wait(lambda: g.alt_m > 2.3 and g.mode == "HOLD", 20.0, 60.0)  # up, AUTO.LOITER
        lat, lon, alt = home
        g.command("reposition", M.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, lat + 4.0 / 111_320, lon, alt + 3.0)
        g.wait(lambda: False, 8.0, 60.0)
        g.param_set("QS_TILT_MAX", 30.0)
        g.command("rtl", M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    for j in range(1000):  # chatter every 3 s of sim time until landed and disarmed
        if g.wait(lambda: not g.armed, 3.0, 60.0) or not g.sim_alive():
            break
        g.chatter(j)
        if j == 60:  # 3 minutes and still flying: bring it down
            g.command("land", M.MAV_CMD_NAV_LAND)
    g.count("cycle")


class _Sampler:
    """/proc samples of ``pids`` ({name: pid}) every ``every_s`` of wall time, at most ``n``,
    appended to ``rows`` as {"wall_s", "sim_s", name: sample...} by a daemon thread until
    ``stop()`` or a process is gone."""

    def __init__(self, pids: dict[str, int], rows: list[dict], sim_s, t0: float, every_s: float, n: int) -> None:
        import threading

        self._pids, self._rows, self._sim_s, self._t0, self._every_s, self._n = pids, rows, sim_s, t0, every_s, n
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="soak-sampler", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        for _ in range(self._n):
            row = {name: _proc_sample(pid) for name, pid in self._pids.items()}
            if any(v is None for v in row.values()):
                return
            self._rows.append({"wall_s": time.monotonic() - self._t0, "sim_s": self._sim_s(), **row})
            if self._stop.wait(self._every_s):
                return

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)


def run_soak(sim_seconds: float = 3600.0, *, inner_rate_hz: float | None = None,
             physics_dt_s: float | None = None, warmup_s: float | None = None, sample_s: float = 1.0,
             echo: bool = False, max_wall_s: float | None = None) -> dict:
    """`quadsitl bench soak`: the sim and the fcu in lockstep at full speed for ``sim_seconds``
    of sim time, flown from the ground link throughout (missions, arm, takeoff, reposition,
    RTL, parameter sets, stream rates, mission downloads), RSS, threads and file descriptors
    of both sampled from /proc every ``sample_s`` of wall time.

    Returns the figures and the checks: no lost steps (the sim ran exactly sim_seconds / dt
    steps, the fcu answered each once: its steps are the sim's plus the last state, to the
    sim's end time, none stale, no restart, no handler error), RSS growth under 20 MB from
    the sample at ``warmup_s`` of sim time (default a fifth of the run, at most 60 s) to the
    end, threads and file descriptors no more at the end than then. ``inner_rate_hz`` (with
    the outer loop at half of it) and ``physics_dt_s`` coarsen the demo scenario for a
    bounded run."""
    import tempfile
    from importlib import resources
    from pathlib import Path

    from gcs_tools.ground.mission_client import MissionError, connect, load_plan
    from gcs_tools.launch.stack import Stack, StackError, fcu_stats
    from sim.scenario import scenario_variant

    changes = {"duration_s": sim_seconds, "metrics.fitness_window_s": [0.0, sim_seconds]}
    if inner_rate_hz is not None:
        changes |= {"fcu.inner_rate_hz": inner_rate_hz, "fcu.outer_rate_hz": inner_rate_hz / 2}
    if physics_dt_s is not None:
        changes["sim.physics_dt_s"] = physics_dt_s
    text = scenario_variant("demo", **changes)
    items = load_plan(resources.files("sim.scenarios").joinpath("demo.plan"))
    warmup_s = min(60.0, sim_seconds / 5) if warmup_s is None else warmup_s
    max_wall_s = max_wall_s if max_wall_s is not None else 600.0 + 20.0 * sim_seconds
    out: dict = {"sim_seconds": sim_seconds, "scenario": "demo", "warmup_s": warmup_s}
    samples: list[dict] = []
    fcu = sim = None
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "soak.toml"
        path.write_text(text)
        with Stack(echo=echo) as st:
            try:
                fcu, sim_port, gcs_port = st.start_fcu(
                    str(path), ["--reference", "ground", "--gcs-bind", "udp:127.0.0.1:0", "--gcs",
                                "udp:127.0.0.1:9", "--no-zenoh"], stats=True)
                if gcs_port is None:
                    raise StackError("the fcu has no ground link: " + " | ".join(fcu.lines[-5:]))
                sim = st.start_sim(str(path), sim_port, 0.0, ["--no-zenoh"], stats=True)
                conn = connect(f"udpout:127.0.0.1:{gcs_port}", timeout_s=30.0)
                g = _Ground(conn, lambda: sim.proc.poll() is None)
                t0 = time.monotonic()
                sampler = _Sampler({"fcu": fcu.proc.pid, "sim": sim.proc.pid}, samples, lambda: g.t_s, t0,
                                   sample_s, int(max_wall_s / sample_s) + 1)
                try:
                    home = (items[0].lat_e7 * 1e-7, items[0].lon_e7 * 1e-7, 488.0)
                    for k in range(100_000):
                        if sim.proc.poll() is not None or time.monotonic() - t0 > max_wall_s:
                            break
                        _fly_cycle(g, k, items, home)
                    if st.wait(sim, max(1.0, max_wall_s - (time.monotonic() - t0))) is None:
                        out["error"] = f"the sim did not finish within {max_wall_s:.0f} s of wall time"
                finally:
                    sampler.stop()
                    conn.close()
                out["wall_s"] = time.monotonic() - t0
                out["ground"] = dict(sorted(g.counts.items()))
            except (MissionError, StackError) as exc:
                out["error"] = str(exc)
    # stopped by PID (sim first) when the stack closed; their --stats-json files were read then
    out["sim_stats"] = sim.stats if sim is not None else None
    out["fcu_stats"] = fcu_stats(fcu) if fcu is not None else None
    out["sim_line"] = sim.lines[-1] if sim is not None and sim.lines else ""
    out["fcu_line"] = fcu.lines[-1] if fcu is not None and fcu.lines else ""
    out["samples"] = samples
    return _soak_checks(out, sim_seconds, inner_rate_hz)


def _soak_checks(out: dict, sim_seconds: float, inner_rate_hz: float | None) -> dict:
    from fcu.config import flight_config_from_table
    from sim.scenario import load_scenario

    step_us = flight_config_from_table(load_scenario("demo").fcu_table).inner_period_us
    if inner_rate_hz is not None:
        step_us = round(1e6 / inner_rate_hz)
    expected = round(sim_seconds * 1e6 / step_us)
    checks: dict[str, bool] = {}
    ss, fs = out.get("sim_stats"), out.get("fcu_stats")
    if ss and fs:
        sim_steps, sim_s, wall = ss["steps"], ss["t_end_s"], ss["wall_s"]
        fcu_steps, fcu_t = fs["steps"], fs["t_end_s"]
        stale, restarts, errors = fs["stale"], fs["restarts"], fs["handler_errors"]
        out.update(step_us=step_us, expected_steps=expected, sim_steps=sim_steps, fcu_steps=fcu_steps,
                   fcu_last_t_s=fcu_t, duplicates=fs["duplicates"], stale=stale, rejected=fs["rejected"],
                   restarts=restarts, handler_errors=errors, steps_per_s=sim_steps / max(wall, 1e-9),
                   realtime_factor=sim_s / max(wall, 1e-9))
        checks["sim done"] = ss["exit"] == "done"
        checks["no lost steps"] = (sim_steps == expected and fcu_steps == sim_steps + 1
                                   and abs(fcu_t - sim_s) < 1e-6 and stale == restarts == errors == 0)
    else:
        checks["stop statistics"] = False
    samples = out["samples"]
    base = next((s for s in samples if s["sim_s"] >= out["warmup_s"]), None)
    if base is None or len(samples) < 3 or base is samples[-1]:
        checks["samples"] = False
    else:
        end = samples[-1]
        for proc in ("fcu", "sim"):
            series = [s[proc] for s in samples]
            r = {"rss_start_mb": series[0]["rss_kb"] / 1024, "rss_base_mb": base[proc]["rss_kb"] / 1024,
                 "rss_end_mb": end[proc]["rss_kb"] / 1024, "rss_max_mb": max(x["rss_kb"] for x in series) / 1024,
                 "threads_base": base[proc]["threads"], "threads_end": end[proc]["threads"],
                 "threads_max": max(x["threads"] for x in series), "fds_base": base[proc]["fds"],
                 "fds_end": end[proc]["fds"], "fds_max": max(x["fds"] for x in series)}
            r["rss_growth_mb"] = r["rss_end_mb"] - r["rss_base_mb"]
            out[proc] = r
            checks[f"{proc} RSS growth < 20 MB"] = r["rss_growth_mb"] < 20.0
            checks[f"{proc} threads not growing"] = r["threads_end"] <= r["threads_base"]
            checks[f"{proc} fds not growing"] = r["fds_end"] <= r["fds_base"]
        out["samples_n"] = len(samples)
    checks["ground script ran"] = out.get("ground", {}).get("cycle", 0) >= 1 and "error" not in out
    out["checks"] = checks
    out["ok"] = all(checks.values())
    return out


def format_soak(r: dict) -> str:
    lines = [f"soak: {r['sim_seconds']:.0f} s of sim time, demo scenario flown from the ground, lockstep at "
             f"full speed, {r.get('wall_s', 0.0):.0f} s wall"]
    if "sim_steps" in r:
        lines.append(f"  steps     sim {r['sim_steps']} (expected {r['expected_steps']} of {r['step_us']} us), "
                     f"fcu {r['fcu_steps']} to t = {r['fcu_last_t_s']:.3f} s; {r['duplicates']} duplicates, "
                     f"{r['stale']} stale, {r['restarts']} restarts, {r['handler_errors']} handler errors, "
                     f"{r['rejected']} rejected")
        lines.append(f"  speed     {r['steps_per_s']:.0f} steps/s (x{r['realtime_factor']:.2f} real time)")
    for proc in ("fcu", "sim"):
        if proc in r:
            p = r[proc]
            lines.append(f"  {proc:<4} RSS {p['rss_start_mb']:.1f} MB at start, {p['rss_base_mb']:.1f} MB after "
                         f"warm-up ({r['warmup_s']:.0f} s sim), {p['rss_end_mb']:.1f} MB at the end "
                         f"(growth {p['rss_growth_mb']:+.2f} MB, max {p['rss_max_mb']:.1f}); threads "
                         f"{p['threads_base']} -> {p['threads_end']} (max {p['threads_max']}); fds "
                         f"{p['fds_base']} -> {p['fds_end']} (max {p['fds_max']})")
    if r.get("ground"):
        lines.append("  ground    " + ", ".join(f"{k} {n}" for k, n in r["ground"].items()))
    if "error" in r:
        lines.append(f"  error     {r['error']}")
    lines.append("  checks    " + ", ".join(f"{k}: {'ok' if v else 'FAILED'}" for k, v in r["checks"].items()))
    return "\n".join(lines)


# --- the soak of `quadsitl up --out`, as a user leaves it running ---------------------------
_UP_PIDS = r"up: vehicle sysid \d+ \(instance \d+\): .*; fcu pid (\d+), sim pid (\d+)"


def _log_rows(path, step_s: float) -> dict:
    """Rows, first and last time of a --log CSV (and its segments), and the rows whose time
    does not follow the previous row's by one step (a gap or a repeat), read as a stream."""
    import os

    from contract.csvlog import segment_paths

    rows, gaps, first, last, files = 0, 0, None, None, 0
    paths = [f for f in [*segment_paths(path), str(path)] if os.path.exists(f)]
    for f in paths:
        files += 1
        with open(f) as fh:
            next(fh, None)  # the header
            prev = None
            for line in fh:
                comma = line.find(",")
                try:
                    t = float(line[:comma])
                except ValueError:  # a cut last line (a process killed mid-write): not a row
                    gaps += 1
                    continue
                if prev is not None and abs(t - prev - step_s) > 1e-6:
                    gaps += 1
                prev, rows = t, rows + 1
                first = t if first is None else first
            last = prev if prev is not None else last
    return {"files": files, "rows": rows, "first_t_s": first, "last_t_s": last, "gaps": gaps,
            "bytes": sum(os.path.getsize(f) for f in paths)}


def _station_minute(url: str, k: int, items, home, minute_s: float, sim_t: list[float], alive) -> dict:
    """One ground station's visit: connect, see the vehicle, do this minute's part of the
    flights (start a mission or a take-off when landed, a reposition or RTL when holding),
    chatter (parameters, stream rates, mission downloads) for ``minute_s`` of sim time, leave."""
    from gcs_tools.ground.mission_client import M, MissionError, connect, upload

    counts: dict[str, int] = {}
    try:
        conn = connect(url, timeout_s=30.0)
    except MissionError:
        return {"connect failed": 1}
    g = _Ground(conn, alive)
    try:
        g.pump(0.3)
        if not g.armed:
            if k % 2 == 0:
                try:
                    upload(conn, items, timeout_s=10.0)
                    g.count("mission upload")
                except MissionError:
                    g.count("mission upload failed")
            if g.command("arm", M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED:
                if k % 2 == 0:
                    g.command("mission start", M.MAV_CMD_MISSION_START, 0, 0)
                else:
                    g.command("takeoff", M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
        elif g.mode == "HOLD":
            if k % 4 == 1:
                lat, lon, alt = home
                g.command("reposition", M.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, lat + 4.0 / 111_320, lon,
                          alt + 3.0)
            else:
                g.command("rtl", M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        elif k % 5 == 4:
            g.command("land", M.MAV_CMD_NAV_LAND)  # a flight that has gone on too long
        start, end_wall = g.t_s, time.monotonic() + 600.0  # a visit is bounded in wall time too
        for j in range(1000):
            if g.t_s - start >= minute_s or not alive() or time.monotonic() > end_wall:
                break
            g.wait(lambda: False, 3.0, 30.0)
            sim_t[0] = max(sim_t[0], g.t_s)
            g.chatter(j)
        counts = g.counts | {"visit": 1}
    finally:
        conn.close()
    return counts


def run_up_soak(sim_seconds: float = 86_400.0, *, instance: int = 9, out_dir: str | None = None,
                station_every_s: float = 60.0, sample_s: float = 10.0, flat_after_s: float = 60.0,
                zenoh: bool = True, max_wall_s: float | None = None, echo: bool = False) -> dict:
    """`quadsitl bench soak --up`: ``quadsitl up --out DIR --speed 0 --duration sim_seconds`` on
    the ground scenario (the default vehicle) as a separate process, a ground station that
    connects, flies its part and leaves every ``station_every_s`` of sim time, the RSS,
    threads and descriptors of up, its fcu and its sim sampled every ``sample_s`` of wall
    time; then the logs read back from disk.

    Checks: up exits 0 with both children done; every process's RSS within ±10 MB of its
    value at ``flat_after_s`` of sim time for the rest of the run; threads and descriptors
    no more at the end than then; both logs complete (one row per step from 0 to the end,
    no gap, no repeat)."""
    import re
    import shutil
    import tempfile
    from importlib import resources
    from pathlib import Path

    from gcs_tools.ground.mission_client import load_plan
    from gcs_tools.launch.stack import Stack, cli_argv

    items = load_plan(resources.files("sim.scenarios").joinpath("demo.plan"))
    home = (items[0].lat_e7 * 1e-7, items[0].lon_e7 * 1e-7, 488.0)
    max_wall_s = max_wall_s if max_wall_s is not None else 600.0 + sim_seconds
    tmp = None if out_dir else tempfile.mkdtemp(prefix="quadsitl-soak-")
    out = Path(out_dir or tmp)
    r: dict = {"sim_seconds": sim_seconds, "scenario": "ground", "out": str(out), "instance": instance,
               "station_every_s": station_every_s, "flat_after_s": flat_after_s, "zenoh": zenoh}
    samples: list[dict] = []
    ground: dict[str, int] = {}
    sim_t = [0.0]
    argv = ["up", "--out", str(out), "--speed", "0", "--duration", repr(float(sim_seconds)),
            "--instance", str(instance), "--gcs", "udp:127.0.0.1:9", *([] if zenoh else ["--no-zenoh"])]
    r["command"] = "quadsitl " + " ".join(argv)
    t0 = time.monotonic()
    try:
        with Stack(echo=echo) as st:
            up = st.start("up", cli_argv(*argv))
            m = up.wait_line(re.compile(_UP_PIDS), 60.0)
            if m is None:
                r["error"] = "up did not start its vehicle: " + " | ".join(up.lines[-5:])
            else:
                pids = {"up": up.proc.pid, "fcu": int(m.group(1)), "sim": int(m.group(2))}
                sampler = _Sampler(pids, samples, lambda: sim_t[0], t0, sample_s, int(max_wall_s / sample_s) + 2)
                url = f"udpout:127.0.0.1:{18570 + instance}"
                try:
                    for k in range(1_000_000):
                        if up.proc.poll() is not None or time.monotonic() - t0 > max_wall_s:
                            break
                        visit = _station_minute(url, k, items, home, station_every_s, sim_t,
                                                lambda: up.proc.poll() is None)
                        for key, n in visit.items():
                            ground[key] = ground.get(key, 0) + n
                        if echo and k % 10 == 0:
                            print(f"soak: visit {k}, {time.monotonic() - t0:.0f} s wall", flush=True)
                    rc = st.wait(up, max(1.0, max_wall_s - (time.monotonic() - t0)))
                    r["up_rc"] = rc
                    if rc is None:
                        r["error"] = f"up did not finish within {max_wall_s:.0f} s of wall time"
                finally:
                    sampler.stop()
            r["up_lines"] = [line for line in up.lines if line.startswith("up: ")][-6:]
        r["wall_s"] = time.monotonic() - t0
        r["ground"] = dict(sorted(ground.items()))
        r["samples"] = samples
        from fcu.config import flight_config_from_table
        from sim.scenario import load_scenario

        # both logs have a row per inner period of the ground scenario's fcu
        r["step_us"] = flight_config_from_table(load_scenario("ground").fcu_table).inner_period_us
        r["logs"] = {side: _log_rows(out / f"{side}_log.csv", r["step_us"] * 1e-6) for side in ("fcu", "sim")}
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return _up_soak_checks(r)


def _up_soak_checks(r: dict) -> dict:
    checks: dict[str, bool] = {"up exit 0": r.get("up_rc") == 0 and "error" not in r}
    samples = r.get("samples", [])
    base_i = next((i for i, s in enumerate(samples) if s["sim_s"] >= r["flat_after_s"]), None)
    if base_i is None or len(samples) - base_i < 3:
        checks["samples"] = False
    else:
        base, rest = samples[base_i], samples[base_i:]
        for proc in ("up", "fcu", "sim"):
            rss = [s[proc]["rss_kb"] / 1024 for s in rest]
            p = {"rss_start_mb": samples[0][proc]["rss_kb"] / 1024, "rss_base_mb": rss[0], "rss_end_mb": rss[-1],
                 "rss_min_mb": min(rss), "rss_max_mb": max(rss), "threads_base": base[proc]["threads"],
                 "threads_end": rest[-1][proc]["threads"], "fds_base": base[proc]["fds"],
                 "fds_end": rest[-1][proc]["fds"]}
            p["rss_dev_mb"] = max(abs(x - rss[0]) for x in rss)
            r[proc] = p
            checks[f"{proc} RSS within 10 MB"] = p["rss_dev_mb"] <= 10.0
            checks[f"{proc} threads, fds not growing"] = (p["threads_end"] <= p["threads_base"]
                                                          and p["fds_end"] <= p["fds_base"])
    for side, log in r.get("logs", {}).items():
        n = round(r["sim_seconds"] * 1e6 / r["step_us"])
        checks[f"{side} log complete"] = (log["gaps"] == 0 and log["first_t_s"] == 0.0
                                          and log["last_t_s"] is not None
                                          and abs(log["last_t_s"] - r["sim_seconds"]) < 1e-6
                                          and log["rows"] == n + 1)
    checks["stations visited"] = r.get("ground", {}).get("visit", 0) >= 1
    r["checks"] = checks
    r["ok"] = all(checks.values())
    return r


def format_up_soak(r: dict) -> str:
    lines = [f"soak: {r['command']}: {r['sim_seconds']:.0f} s of sim time in {r.get('wall_s', 0.0):.0f} s wall, "
             f"a ground station every {r['station_every_s']:.0f} s of sim time"]
    for proc in ("up", "fcu", "sim"):
        if proc in r:
            p = r[proc]
            lines.append(f"  {proc:<4} RSS {p['rss_start_mb']:.1f} MB at start, {p['rss_base_mb']:.1f} MB at "
                         f"{r['flat_after_s']:.0f} s sim, then {p['rss_min_mb']:.1f}..{p['rss_max_mb']:.1f} MB "
                         f"(at most {p['rss_dev_mb']:.2f} MB away), {p['rss_end_mb']:.1f} MB at the end; threads "
                         f"{p['threads_base']} -> {p['threads_end']}, fds {p['fds_base']} -> {p['fds_end']}")
    for side, log in r.get("logs", {}).items():
        lines.append(f"  {side:<4} log {log['rows']} rows in {log['files']} file(s), {log['bytes'] / 1e6:.0f} MB, "
                     f"t {log['first_t_s']} .. {log['last_t_s']} s, {log['gaps']} gaps")
    if r.get("ground"):
        lines.append("  ground    " + ", ".join(f"{k} {n}" for k, n in r["ground"].items()))
    lines += [f"  {line}" for line in r.get("up_lines", [])]
    if "error" in r:
        lines.append(f"  error     {r['error']}")
    lines.append("  checks    " + ", ".join(f"{k}: {'ok' if v else 'FAILED'}" for k, v in r["checks"].items()))
    return "\n".join(lines)
