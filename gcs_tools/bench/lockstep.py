"""`quadsitl bench lockstep`: what two processes in lockstep cost.

The floor (a sim with no physics against an fcu with no control: the sockets and the
codec alone), the sim and the fcu in lockstep (free and pinned to one CPU), Zenoh on and
off, the in-process rate for scale, and the fcu's --clock wall jitter at 1 kHz and 500 Hz.
"""

from __future__ import annotations

import time

from gcs_tools.launch.up import FREE_GROUND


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

    def apply_gripper_channel(self, channel: float) -> None:
        return None  # no payload: the gripper changes nothing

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


def _floor_fcu(port_q, cpu, spin: bool = False) -> None:
    import asyncio

    from fcu.service import ServiceOptions, run_service

    _pin(cpu)
    asyncio.run(run_service(_NullCore(), None, ServiceOptions("127.0.0.1", 0, sim_timeout_s=5.0, spin=spin),
                            announce=lambda host, port: port_q.put(port)))


def _floor_sim(port: int, n_steps: int, cpu, out_q, spin: bool = False) -> None:
    from contract.codec import Codec
    from sim.lockstep_server import LockstepServer, serve

    _pin(cpu)
    server = LockstepServer(_NullSimulation(n_steps, 1000), Codec(1, 200), reset_counter=1)
    t0 = time.perf_counter()
    serve(server, ("127.0.0.1", port), max_wall_s=120.0, spin=spin)
    out_q.put((server.stats.steps, time.perf_counter() - t0))


def bench_floor(n_steps: int, cpu: int | None, spin: bool = False) -> float:
    import multiprocessing as mp
    import os
    import signal

    ctx = mp.get_context("spawn")
    port_q, out_q = ctx.Queue(), ctx.Queue()
    fcu = ctx.Process(target=_floor_fcu, args=(port_q, cpu, spin))
    fcu.start()
    try:
        port = port_q.get(timeout=30)
        sim = ctx.Process(target=_floor_sim, args=(port, n_steps, cpu, out_q, spin))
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
    if steps == 0:
        raise RuntimeError("the floor run made no step (the sim took no reply: see its handler errors)")
    return steps / wall


def bench_lockstep(duration_s: float = 20.0) -> dict:
    """The practical scenario for ``duration_s`` of sim time (s) in lockstep, and the floor
    for as many 1 ms periods; steps per second of each (from the sim's --stats-json)."""
    import tempfile
    from pathlib import Path

    from gcs_tools.inproc_runner import run_inproc, scenario_config
    from gcs_tools.launch.up import run_up
    from sim.scenario import loads_scenario, scenario_variant

    floor_steps = round(duration_s * 1000)
    out: dict = {"scenario": "practical", "sim_s": duration_s}
    with tempfile.TemporaryDirectory() as tmp:
        text = scenario_variant("practical", duration_s=duration_s,
                                **{"metrics.fitness_window_s": [0.0, duration_s]})
        path = Path(tmp) / "practical.toml"
        path.write_text(text)

        def lockstep_rate(cpu, zenoh: bool, spin: bool = False) -> float:
            flag = ["--spin"] if spin else []
            r = run_up(str(path), speed=0.0, out=None, echo=False, ground_bind=FREE_GROUND, pin_cpu=cpu, zenoh=zenoh,
                       extra_fcu=flag, extra_sim=flag)
            st = r["sim_stats"]
            if st is None or st["exit"] != "done":
                raise RuntimeError("the lockstep run failed: " + " | ".join(r["sim_lines"][-2:] + r["fcu_lines"][-2:]))
            return st["steps"] / st["wall_s"]

        for label, cpu in (("free", None), ("pinned", 0)):
            out[f"floor_{label}_steps_per_s"] = bench_floor(floor_steps, cpu)
            out[f"lockstep_{label}_steps_per_s"] = lockstep_rate(cpu, zenoh=False)
            out[f"ratio_{label}"] = out[f"lockstep_{label}_steps_per_s"] / out[f"floor_{label}_steps_per_s"]
        # --spin (both processes busy-poll; free only: two spinners on one core starve each other)
        out["floor_spin_steps_per_s"] = bench_floor(floor_steps, None, spin=True)
        out["lockstep_spin_steps_per_s"] = lockstep_rate(None, zenoh=False, spin=True)
        out["ratio_spin"] = out["lockstep_spin_steps_per_s"] / out["floor_spin_steps_per_s"]
        # Zenoh's cost, measured in this run: alternate off/on, best of three each.
        offs, ons = [], []
        for _ in range(3):
            offs.append(lockstep_rate(None, zenoh=False))
            ons.append(lockstep_rate(None, zenoh=True))
        out["zenoh_off_steps_per_s"], out["zenoh_on_steps_per_s"] = max(offs), max(ons)
        sc = loads_scenario(text, str(path))
        cfg, ref = scenario_config(sc)
        res = run_inproc(sc, cfg, ref, record=False)
        out["inproc_steps_per_s"] = res.steps / res.wall_s
    out["wall_clock"] = [bench_wall_clock(1000.0), bench_wall_clock(500.0)]
    return out


def format_lockstep(r: dict) -> str:
    lines = [f"lockstep benchmark, {r['scenario']} scenario, {r['sim_s']:.1f} s of sim time at 1 kHz"]
    for label in ("free", "pinned"):
        lines.append(
            f"  {label:<6}  floor {r[f'floor_{label}_steps_per_s']:8.0f} steps/s   "
            f"sim+fcu {r[f'lockstep_{label}_steps_per_s']:8.0f} steps/s   ratio {r[f'ratio_{label}']:.2f}")
    if "ratio_spin" in r:
        lines.append(f"  --spin  floor {r['floor_spin_steps_per_s']:8.0f} steps/s   sim+fcu "
                     f"{r['lockstep_spin_steps_per_s']:8.0f} steps/s   ratio {r['ratio_spin']:.2f}   "
                     f"(x{r['lockstep_spin_steps_per_s'] / r['lockstep_free_steps_per_s']:.2f} the default, free)")
    lines.append(f"  in-process (one process, no sockets) {r['inproc_steps_per_s']:8.0f} steps/s")
    lines.append(f"  Zenoh (fcu publishing at 50 Hz of sim time, sim truth, free): off "
                 f"{r['zenoh_off_steps_per_s']:.0f} steps/s, on {r['zenoh_on_steps_per_s']:.0f} steps/s "
                 f"({100 * (r['zenoh_on_steps_per_s'] / r['zenoh_off_steps_per_s'] - 1):+.1f} %)")
    lines.append("  --clock wall, inner-loop period start error against its deadline:")
    for w in r.get("wall_clock", []):
        if "error" in w:
            lines.append(f"    {w['rate_hz']:.0f} Hz: failed: {w['error']}")
        else:
            pace = "" if w.get("wall_over_sim") is None else f", --speed 1 paced at {w['wall_over_sim']:.3f} s wall per s"
            lines.append(f"    {w['rate_hz']:6.0f} Hz  p50 {w['p50_us']:5d} us  p99 {w['p99_us']:5d} us  "
                         f"max {w['max_us']:6d} us  ({w['periods']} periods{pace}"
                         + (f"; the paper's path tracked to {1000 * w['track_max_m']:.1f} mm at worst"
                            if w.get("track_max_m") is not None else "") + ")")
    return "\n".join(lines)


def bench_wall_clock(rate_hz: float, seconds: float = 3.0) -> dict:
    """--clock wall: the fcu's loop on wall deadlines against a sim free-running in real
    time; returns the inner-loop period start error (p50, p99, max, in us)."""
    import re
    import tempfile
    from pathlib import Path

    from gcs_tools.launch.up import run_up
    from sim.scenario import scenario_variant

    outer_hz = rate_hz / 4 if rate_hz == 1000 else rate_hz / 5
    with tempfile.TemporaryDirectory() as tmp:
        text = scenario_variant("practical", duration_s=seconds, **{
            "metrics.fitness_window_s": [0.0, seconds], "fcu.inner_rate_hz": rate_hz,
            "fcu.outer_rate_hz": outer_hz})
        path = Path(tmp) / "wall.toml"
        path.write_text(text)
        log = Path(tmp) / "sim.csv"
        r = run_up(str(path), speed=1.0, out=None, echo=False, ground_bind=FREE_GROUND, extra_fcu=["--clock", "wall"],
                   extra_sim=["--no-lockstep", "--step-us", str(round(1e6 / rate_hz)), "--log", str(log)])
        track = _tracking_m(log) if log.exists() else None
    # the jitter is not a stop statistic: it has its own line
    line = next((ln for ln in r["fcu_lines"] if "wall clock:" in ln), "")
    m = re.search(r"(\d+) periods of (\d+) us, start error p50 (\d+) us, p99 (\d+) us, max (\d+) us", line)
    if not m:
        return {"rate_hz": rate_hz, "error": " | ".join(r["fcu_lines"][-3:] + r["sim_lines"][-2:])}
    n, period, p50, p99, mx = map(int, m.groups())
    # --speed 1's pacing: the sim's wall time over its sim time (1.00 on an idle machine; the
    # tests check only that it is never faster than real time)
    pace = re.search(r"([\d.]+) s sim time in ([\d.]+) s wall", r["sim_lines"][-1] if r["sim_lines"] else "")
    ratio = float(pace.group(2)) / float(pace.group(1)) if pace and float(pace.group(1)) > 0 else None
    return {"rate_hz": rate_hz, "periods": n, "p50_us": p50, "p99_us": p99, "max_us": mx,
            "wall_over_sim": ratio, "track_max_m": track}


def _tracking_m(log) -> float:
    """The largest 3-D distance of the sim's truth from the paper's trajectory (m)."""
    import numpy as np

    from contract.csvlog import read_array
    from fcu.core.trajectory import PaperTrajectory

    cols, a = read_array(str(log))
    pos = a[:, [cols.index("x_m"), cols.index("y_m"), cols.index("z_m")]]
    ref = np.array([PaperTrajectory().sample(t).pos_zup_m for t in a[:, cols.index("t_s")]])
    return float(np.linalg.norm(pos - ref, axis=1).max())


