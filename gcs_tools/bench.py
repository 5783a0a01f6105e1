"""`quadsitl bench inproc`: speed and memory of the in-process run. A benchmark, not a test.
`quadsitl bench lockstep` and `quadsitl bench soak` (run_soak) are below.

Physics (Simulation.advance: RK4 substeps) and control (FlightCore.step) are timed apart
with perf_counter around each call. Peak memory is the process's max RSS; tracemalloc slows
allocation-heavy Python several times over, so it is not on during the timed run.
"""

from __future__ import annotations

import cProfile
import io
import math
import pstats
import resource
import time

from contract.frames import state_from_odometry
from fcu.flight import FlightCore
from gcs_tools.inproc import scenario_config
from sim.scenario import load_scenario
from sim.simulation import Simulation


def bench_inproc(scenario_name: str = "paper", duration_s: float | None = None,
                 profile: bool = False) -> dict:
    import dataclasses

    scenario = load_scenario(scenario_name)
    if duration_s is not None:
        scenario = dataclasses.replace(scenario, duration_s=duration_s,
                                       fitness_window_s=(0.0, duration_s))
    config, reference = scenario_config(scenario)
    sim = Simulation(scenario, config.inner_period_us)
    core = FlightCore(config)
    t_ctrl = t_phys = 0.0
    pc = time.perf_counter
    prof = cProfile.Profile() if profile else None
    if prof:
        prof.enable()
    t0 = pc()
    while True:
        a = pc()
        cmd = core.step(state_from_odometry(sim.odometry()), sim.time_usec, reference)
        b = pc()
        t_ctrl += b - a
        if sim.done:
            break
        sim.advance(cmd.motor_thrust_n)
        t_phys += pc() - b
    wall = pc() - t0
    if prof:
        prof.disable()
    steps = sim.step_index
    out = {
        "scenario": scenario.name,
        "sim_s": steps * sim.step_us * 1e-6,
        "control_periods": steps,
        "physics_substeps_per_period": sim.substeps,
        "wall_s": wall,
        "steps_per_s": steps / wall,
        "realtime_factor": steps * sim.step_us * 1e-6 / wall,
        "control_us_per_step": 1e6 * t_ctrl / (steps + 1),
        "physics_us_per_period": 1e6 * t_phys / steps,
        "physics_us_per_substep": 1e6 * t_phys / (steps * sim.substeps),
        "control_updates_per_s": (steps + 1) / t_ctrl,
        "physics_substeps_per_s": steps * sim.substeps / t_phys,
        "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    if prof:
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(12)
        out["profile"] = s.getvalue()
    return out


def format_inproc(r: dict) -> str:
    lines = [
        f"in-process {r['scenario']}: {r['sim_s']:.2f} s of sim time, {r['control_periods']} control periods "
        f"x {r['physics_substeps_per_period']} RK4 substeps, {r['wall_s']:.2f} s wall",
        f"  overall   {r['steps_per_s']:10.0f} control periods/s  (x{r['realtime_factor']:.2f} real time)",
        f"  control   {r['control_updates_per_s']:10.0f} FlightCore.step/s  ({r['control_us_per_step']:.1f} us each)",
        f"  physics   {r['physics_substeps_per_s']:10.0f} RK4 substeps/s    ({r['physics_us_per_substep']:.1f} us each, "
        f"{r['physics_us_per_period']:.1f} us per period)",
        f"  memory    max RSS {r['max_rss_mb']:.1f} MB",
    ]
    if "profile" in r:
        lines += ["", r["profile"]]
    return "\n".join(lines)


# --- lockstep -----------------------------------------------------------------------------
class _NullSimulation:
    """Duck-types sim.simulation.Simulation with no physics: the floor's plant."""

    def __init__(self, n_steps: int, step_us: int) -> None:
        from contract.frames import Odometry

        self.n_steps, self.step_us = n_steps, step_us
        self.step_index = 0
        self.time_usec = 0
        self._odo = Odometry
        self.scenario = None
        self.actuators = type("NullActuators", (), {"motor_thrust_n": (5.7, 5.7, 5.7, 5.7)})()

    @property
    def done(self) -> bool:
        return self.step_index >= self.n_steps

    def odometry(self):
        return self._odo(self.time_usec, (0.0, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def row(self) -> tuple:
        return ()

    def advance(self, motors) -> None:
        self.step_index += 1
        self.time_usec = self.step_index * self.step_us

    def diverged(self) -> bool:
        return False


class _NullCore:
    """Duck-types FlightCore: a constant command, no control."""

    def step(self, state, now_us, reference):
        from fcu.flight import ActuatorCommand

        return ActuatorCommand(now_us, (5.7, 5.7, 5.7, 5.7))

    def reset(self) -> None:
        pass

    def row(self) -> tuple:
        return ()


def _pin(cpu: int | None) -> None:
    import os

    if cpu is not None:
        os.sched_setaffinity(0, {cpu})


def _floor_fcu(port_q, cpu) -> None:
    import asyncio

    from fcu.service import ServiceOptions, run_service

    _pin(cpu)
    asyncio.run(run_service(_NullCore(), None, ServiceOptions("127.0.0.1", 0, sim_timeout_s=5.0),
                            announce=lambda host, port: port_q.put(port)))


def _floor_sim(port: int, n_steps: int, cpu, out_q) -> None:
    from contract.codec import Codec
    from sim.lockstep import LockstepServer, serve

    _pin(cpu)
    server = LockstepServer(_NullSimulation(n_steps, 1000), Codec(1, 200), reset_counter=1)
    t0 = time.perf_counter()
    serve(server, ("127.0.0.1", port), max_wall_s=120.0)
    out_q.put((server.stats.steps, time.perf_counter() - t0))


def bench_floor(n_steps: int, cpu: int | None) -> float:
    import multiprocessing as mp
    import os
    import signal

    ctx = mp.get_context("spawn")
    port_q, out_q = ctx.Queue(), ctx.Queue()
    fcu = ctx.Process(target=_floor_fcu, args=(port_q, cpu))
    fcu.start()
    try:
        port = port_q.get(timeout=30)
        sim = ctx.Process(target=_floor_sim, args=(port, n_steps, cpu, out_q))
        sim.start()
        for _ in range(1800):  # bounded: 180 s, failing fast if the child dies
            try:
                steps, wall = out_q.get(timeout=0.1)
                break
            except Exception:  # noqa: BLE001 - queue.Empty
                if not sim.is_alive():
                    raise RuntimeError(f"the floor sim died (exit {sim.exitcode})") from None
        else:
            raise RuntimeError("the floor run did not finish in 180 s")
        sim.join(30)
    finally:
        if fcu.is_alive():
            os.kill(fcu.pid, signal.SIGTERM)
        fcu.join(10)
        if fcu.is_alive():
            fcu.kill()
    return steps / wall


def bench_lockstep(duration_s: float = 6.0, floor_steps: int = 20000) -> dict:
    import dataclasses
    import re
    import tempfile
    from pathlib import Path

    from gcs_tools.inproc import run_inproc, scenario_config
    from gcs_tools.up import run_up
    from sim.scenario import scenario_text

    out: dict = {"scenario": "practical", "sim_s": duration_s}
    with tempfile.TemporaryDirectory() as tmp:
        text = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {duration_s}", scenario_text("practical"))
        text = re.sub(r"(?m)^fitness_window_s = .*$", f"fitness_window_s = [0.0, {duration_s}]", text)
        path = Path(tmp) / "practical.toml"
        path.write_text(text)
        def lockstep_rate(cpu, zenoh: bool) -> float:
            r = run_up(str(path), speed=0.0, out=None, echo=False, pin_cpu=cpu, zenoh=zenoh)
            m = re.search(r"(\d+) steps, [\d.]+ s sim time in ([\d.]+) s wall", r["sim_lines"][-1])
            return int(m.group(1)) / float(m.group(2))

        for label, cpu in (("free", None), ("pinned", 0)):
            out[f"floor_{label}_steps_per_s"] = bench_floor(floor_steps, cpu)
            out[f"lockstep_{label}_steps_per_s"] = lockstep_rate(cpu, zenoh=False)
            out[f"ratio_{label}"] = out[f"lockstep_{label}_steps_per_s"] / out[f"floor_{label}_steps_per_s"]
        # Zenoh's cost, measured in this run: alternate off/on, best of three each.
        offs, ons = [], []
        for _ in range(3):
            offs.append(lockstep_rate(None, zenoh=False))
            ons.append(lockstep_rate(None, zenoh=True))
        out["zenoh_off_steps_per_s"], out["zenoh_on_steps_per_s"] = max(offs), max(ons)
        from sim.scenario import loads_scenario

        sc = loads_scenario(text, str(path))
        cfg, ref = scenario_config(sc)
        res = run_inproc(sc, cfg, ref, record=False)
        out["inproc_steps_per_s"] = res.steps / res.wall_s
        del dataclasses
    out["wall_clock"] = [bench_wall_clock(1000.0), bench_wall_clock(500.0)]
    return out


def format_lockstep(r: dict) -> str:
    lines = [f"lockstep benchmark, {r['scenario']} scenario, {r['sim_s']:.1f} s of sim time at 1 kHz"]
    for label in ("free", "pinned"):
        lines.append(
            f"  {label:<6}  floor {r[f'floor_{label}_steps_per_s']:8.0f} steps/s   "
            f"sim+fcu {r[f'lockstep_{label}_steps_per_s']:8.0f} steps/s   ratio {r[f'ratio_{label}']:.2f}")
    lines.append(f"  in-process (one process, no sockets) {r['inproc_steps_per_s']:8.0f} steps/s")
    lines.append(f"  Zenoh (fcu publishing at 50 Hz of sim time, sim truth, free): off "
                 f"{r['zenoh_off_steps_per_s']:.0f} steps/s, on {r['zenoh_on_steps_per_s']:.0f} steps/s "
                 f"({100 * (r['zenoh_on_steps_per_s'] / r['zenoh_off_steps_per_s'] - 1):+.1f} %)")
    lines.append("  --clock wall, inner-loop period start error against its deadline:")
    for w in r.get("wall_clock", []):
        if "error" in w:
            lines.append(f"    {w['rate_hz']:.0f} Hz: failed: {w['error']}")
        else:
            lines.append(f"    {w['rate_hz']:6.0f} Hz  p50 {w['p50_us']:5d} us  p99 {w['p99_us']:5d} us  "
                         f"max {w['max_us']:6d} us  ({w['periods']} periods)")
    return "\n".join(lines)


def bench_wall_clock(rate_hz: float, seconds: float = 3.0) -> dict:
    """--clock wall: the fcu's loop on wall deadlines against a sim free-running in real
    time; returns the inner-loop period start error (p50, p99, max, in us)."""
    import re
    import tempfile
    from pathlib import Path

    from gcs_tools.up import run_up
    from sim.scenario import scenario_text

    with tempfile.TemporaryDirectory() as tmp:
        text = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {seconds}", scenario_text("practical"))
        text = re.sub(r"(?m)^fitness_window_s = .*$", f"fitness_window_s = [0.0, {seconds}]", text)
        text = text.replace('preset = "practical"', f'preset = "practical"\ninner_rate_hz = {rate_hz}\n'
                            f'outer_rate_hz = {rate_hz / 4 if rate_hz == 1000 else rate_hz / 5}')
        path = Path(tmp) / "wall.toml"
        path.write_text(text)
        r = run_up(str(path), speed=1.0, out=None, echo=False, extra_fcu=["--clock", "wall"],
                   extra_sim=["--no-lockstep", "--step-us", str(round(1e6 / rate_hz))])
    line = next((ln for ln in r["fcu_lines"] if "wall clock:" in ln), "")
    m = re.search(r"(\d+) periods of (\d+) us, start error p50 (\d+) us, p99 (\d+) us, max (\d+) us", line)
    if not m:
        return {"rate_hz": rate_hz, "error": " | ".join(r["fcu_lines"][-3:] + r["sim_lines"][-2:])}
    n, period, p50, p99, mx = map(int, m.groups())
    return {"rate_hz": rate_hz, "periods": n, "p50_us": p50, "p99_us": p99, "max_us": mx}


# --- soak ---------------------------------------------------------------------------------
_SIM_PORT_LINE = r"fcu: listening for the sim on udp:[\d.]+:(\d+)"
_GCS_PORT_LINE = r"ground link on udp:[\d.]+:(\d+)"
_FCU_STOP = (r"fcu: stopped: (\d+) steps to t = ([\d.]+) s .*?, (\d+) duplicates answered from cache, "
             r"(\d+) stale dropped, (\d+) rejected, (?:\d+ from other addresses, )?(\d+) sim restarts, "
             r"(\d+) handler errors")
_SIM_STOP = r"sim: (.*?): (\d+) steps, ([\d.]+) s sim time in ([\d.]+) s wall"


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
        self.mode = (0, 0)
        self.alt_m = 0.0  # above the origin, from LOCAL_POSITION_NED
        self.t_s = 0.0
        self.texts: list[str] = []
        self.counts: dict[str, int] = {}
        self._beat = 0.0

    def count(self, what: str) -> None:
        self.counts[what] = self.counts.get(what, 0) + 1

    def pump(self, wall_s: float) -> None:
        from gcs_tools.mission import M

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
        from gcs_tools.mission import M

        kind = m.get_type()
        if hasattr(m, "time_boot_ms"):
            self.t_s = max(self.t_s, m.time_boot_ms * 1e-3)
        if kind == "HEARTBEAT":
            self.armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = ((m.custom_mode >> 16) & 0xFF, (m.custom_mode >> 24) & 0xFF)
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
        from gcs_tools.mission import M, MissionError, command

        try:
            result = command(self.conn, cmd, *params, timeout_s=3.0)
        except MissionError:
            self.count(f"{name}: no ack")
            return None
        self.count(f"{name}: {M.enums['MAV_RESULT'][result].name.removeprefix('MAV_RESULT_')}")
        return result

    def param_set(self, pid: str, value: float) -> None:
        from gcs_tools.mission import M

        self.conn.mav.param_set_send(self.conn.target_system, self.conn.target_component, pid.encode(), value,
                                     M.MAV_PARAM_TYPE_REAL32)
        self.count("param set")
        self.conn.mav.param_request_read_send(self.conn.target_system, self.conn.target_component,
                                              pid.encode(), -1)

    def chatter(self, k: int) -> None:
        """What a ground station does in flight besides commanding: tune, read, rates."""
        from gcs_tools.mission import M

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
    from gcs_tools.mission import M, MissionError, upload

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
        g.wait(lambda: g.alt_m > 2.3 and g.mode == (4, 3), 20.0, 60.0)  # up, AUTO.LOITER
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
    import re
    import subprocess
    import tempfile
    import threading
    from importlib import resources
    from pathlib import Path

    from gcs_tools.mission import MissionError, connect, load_plan
    from gcs_tools.up import Child, cli_argv

    text = resources.files("sim.scenarios").joinpath("demo.toml").read_text()
    text = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {sim_seconds}", text)
    text = re.sub(r"(?m)^fitness_window_s = .*$", f"fitness_window_s = [0.0, {sim_seconds}]", text)
    if inner_rate_hz is not None:
        text = text.replace("[fcu]\n", f"[fcu]\ninner_rate_hz = {inner_rate_hz}\nouter_rate_hz = {inner_rate_hz / 2}\n")
    if physics_dt_s is not None:
        text = re.sub(r"(?m)^physics_dt_s = .*$", f"physics_dt_s = {physics_dt_s}", text)
    items = load_plan(resources.files("sim.scenarios").joinpath("demo.plan"))
    warmup_s = min(60.0, sim_seconds / 5) if warmup_s is None else warmup_s
    max_wall_s = max_wall_s if max_wall_s is not None else 600.0 + 20.0 * sim_seconds
    out: dict = {"sim_seconds": sim_seconds, "scenario": "demo", "warmup_s": warmup_s}
    samples: list[dict] = []
    children: list[Child] = []
    stop = threading.Event()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "soak.toml"
        path.write_text(text)
        try:
            fcu = Child("fcu", cli_argv("fcu", "--scenario", str(path), "--reference", "ground", "--sim",
                                        "udp:127.0.0.1:0", "--gcs-bind", "udp:127.0.0.1:0", "--gcs",
                                        "udp:127.0.0.1:9", "--no-zenoh"), echo=echo)
            children.append(fcu)
            m_sim, m_gcs = fcu.wait_line(re.compile(_SIM_PORT_LINE), 30.0), fcu.wait_line(re.compile(_GCS_PORT_LINE), 30.0)
            if m_sim is None or m_gcs is None:
                raise RuntimeError("the fcu did not start: " + " | ".join(fcu.lines[-5:]))
            sim = Child("sim", cli_argv("sim", "--scenario", str(path), "--fcu", f"udp:127.0.0.1:{m_sim.group(1)}",
                                        "--speed", "0", "--no-zenoh"), echo=echo)
            children.append(sim)
            conn = connect(f"udpout:127.0.0.1:{m_gcs.group(1)}", timeout_s=30.0)
            g = _Ground(conn, lambda: sim.proc.poll() is None)
            t0 = time.monotonic()

            def sample() -> None:
                for _ in range(int(max_wall_s / sample_s) + 1):
                    fs, ss = _proc_sample(fcu.proc.pid), _proc_sample(sim.proc.pid)
                    if fs is None or ss is None:
                        return
                    samples.append({"wall_s": time.monotonic() - t0, "sim_s": g.t_s, "fcu": fs, "sim": ss})
                    if stop.wait(sample_s):
                        return

            sampler = threading.Thread(target=sample, name="soak-sampler", daemon=True)
            sampler.start()
            try:
                home = (items[0].lat_e7 * 1e-7, items[0].lon_e7 * 1e-7, 488.0)
                for k in range(100_000):
                    if sim.proc.poll() is not None or time.monotonic() - t0 > max_wall_s:
                        break
                    _fly_cycle(g, k, items, home)
                try:
                    sim.proc.wait(max(1.0, max_wall_s - (time.monotonic() - t0)))
                except subprocess.TimeoutExpired:
                    out["error"] = f"the sim did not finish within {max_wall_s:.0f} s of wall time"
            finally:
                stop.set()
                sampler.join(5.0)
                conn.close()
            out["wall_s"] = time.monotonic() - t0
            out["ground"] = dict(sorted(g.counts.items()))
        except MissionError as exc:
            out["error"] = str(exc)
        finally:
            for c in children[::-1]:
                c.stop()
    out["sim_line"] = sim.lines[-1] if len(children) > 1 and sim.lines else ""
    out["fcu_line"] = fcu.lines[-1] if children and fcu.lines else ""
    out["samples"] = samples
    return _soak_checks(out, sim_seconds, inner_rate_hz)


def _soak_checks(out: dict, sim_seconds: float, inner_rate_hz: float | None) -> dict:
    import re

    from fcu.config import flight_config_from_table
    from sim.scenario import load_scenario

    step_us = flight_config_from_table(load_scenario("demo").fcu_table).inner_period_us
    if inner_rate_hz is not None:
        step_us = round(1e6 / inner_rate_hz)
    expected = round(sim_seconds * 1e6 / step_us)
    checks: dict[str, bool] = {}
    sm, fm = re.search(_SIM_STOP, out["sim_line"]), re.search(_FCU_STOP, out["fcu_line"])
    if sm and fm:
        sim_steps, sim_s, wall = int(sm.group(2)), float(sm.group(3)), float(sm.group(4))
        fcu_steps, fcu_t = int(fm.group(1)), float(fm.group(2))
        dup, stale, rejected, restarts, errors = (int(x) for x in fm.groups()[2:])
        out.update(step_us=step_us, expected_steps=expected, sim_steps=sim_steps, fcu_steps=fcu_steps,
                   fcu_last_t_s=fcu_t, duplicates=dup, stale=stale, rejected=rejected, restarts=restarts,
                   handler_errors=errors, steps_per_s=sim_steps / max(wall, 1e-9),
                   realtime_factor=sim_s / max(wall, 1e-9))
        checks["sim done"] = sm.group(1) == "done"
        checks["no lost steps"] = (sim_steps == expected and fcu_steps == sim_steps + 1
                                   and abs(fcu_t - sim_s) < 1e-6 and stale == restarts == errors == 0)
    else:
        checks["stop lines"] = False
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
