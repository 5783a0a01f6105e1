"""`quadsitl bench all`: every speed figure of issue 13 in one run, as ratios where they are.

In process: the paper preset (seconds per run, control periods/s) and the practical preset
(control periods/s). Lockstep: the floor and sim + fcu, free and pinned to one core, and
both with --spin (free), the median of ``runs`` each and the ratio of the medians; Zenoh on
(with a `quadsitl record` subscribed, so the samples go somewhere) against off (medians).
`quadsitl demo` and `quadsitl demo --in-process` as a user runs them, each a fresh process
(cold start included), the demo's first run after a checkout (an empty numba cache of its
own: every kernel compiled), and the cold start alone (a fresh interpreter importing the fcu
and the sim). Floor and sim + fcu runs alternate and fly as many periods. Memory: the
in-process run's peak RSS. Nothing here is a test: the figures go in the note and the README.
"""

from __future__ import annotations

import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gcs_tools.bench.inproc import bench_inproc
from gcs_tools.bench.lockstep import bench_floor
from gcs_tools.launch.up import FREE_GROUND


def _lockstep_rate(path: str, cpu: int | None, zenoh: bool, spin: bool = False, watched: bool = False) -> float:
    """Sim + fcu steps/s of one lockstep run. ``watched``: with Zenoh, a `quadsitl record`
    subscribed to every key meanwhile (monitoring that someone watches: without a
    subscriber Zenoh routes the samples nowhere)."""
    from gcs_tools.launch.stack import Stack, free_port
    from gcs_tools.launch.up import run_up

    flag = ["--spin"] if spin else []
    ep = f"tcp/127.0.0.1:{free_port(kind=socket.SOCK_STREAM)}" if zenoh else None
    with Stack(echo=False) as stack, tempfile.TemporaryDirectory() as tmp:
        if watched:
            stack.start_cli("record", "record", "--out", str(Path(tmp) / "zenoh.jsonl"), "--duration", "600",
                         "--zenoh-connect", ep)
        r = run_up(path, speed=0.0, out=None, echo=False, ground_bind=FREE_GROUND, pin_cpu=cpu, zenoh=zenoh,
                   zenoh_ep=ep, extra_fcu=flag, extra_sim=flag)
    st = r["sim_stats"]
    if st is None or st["exit"] != "done":
        raise RuntimeError("the lockstep run failed: " + " | ".join(r["sim_lines"][-2:] + r["fcu_lines"][-2:]))
    return st["steps"] / st["wall_s"]


def _timed(argv: list[str], timeout_s: float, env: dict | None = None) -> float:
    """Wall time (s) of a fresh process, which must exit 0."""
    t0 = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s, env=env)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} exited {done.returncode}: {done.stderr[-300:]}")
    return wall


def bench_all(runs: int = 5, floor_steps: int = 20000) -> dict:
    """The figures, each lockstep one the median of ``runs`` runs of ``floor_steps`` periods
    (the floor's, and sim + fcu flying that many 1 ms periods of the practical scenario)."""
    from sim.scenario import scenario_variant

    out: dict = {"runs": runs}
    paper = bench_inproc("paper")
    practical = bench_inproc("practical")
    out["paper_s_per_run"] = paper["wall_s"]
    out["paper_steps_per_s"] = paper["steps_per_s"]
    out["practical_steps_per_s"] = practical["steps_per_s"]
    out["inproc_max_rss_mb"] = max(paper["max_rss_mb"], practical["max_rss_mb"])
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "practical.toml"
        lockstep_s = floor_steps * 1e-3
        path.write_text(scenario_variant("practical", duration_s=lockstep_s,
                                         **{"metrics.fitness_window_s": [0.0, lockstep_s]}))
        # floor and sim + fcu alternated, so a slow spell of the machine (single runs swing by
        # +-10 % here) hits both alike; the same number of periods each
        for label, cpu in (("free", None), ("pinned", 0)):
            floors, steps = [], []
            for _ in range(runs):
                floors.append(bench_floor(floor_steps, cpu))
                steps.append(_lockstep_rate(str(path), cpu, zenoh=False))
            out[f"floor_{label}"] = statistics.median(floors)
            out[f"lockstep_{label}"] = statistics.median(steps)
            out[f"ratio_{label}"] = out[f"lockstep_{label}"] / out[f"floor_{label}"]
            out[f"runs_{label}"] = {"floor": floors, "lockstep": steps}
        # --spin: both processes busy-poll (free only: two spinners on one core starve each other)
        floors, steps = [], []
        for _ in range(runs):
            floors.append(bench_floor(floor_steps, None, spin=True))
            steps.append(_lockstep_rate(str(path), None, zenoh=False, spin=True))
        out["floor_spin"], out["lockstep_spin"] = statistics.median(floors), statistics.median(steps)
        out["ratio_spin"] = out["lockstep_spin"] / out["floor_spin"]
        out["runs_spin"] = {"floor": floors, "lockstep": steps}
        offs, ons = [], []
        # alternated, so load drifts hit both alike; at least 9 pairs: single runs swing by
        # +-7 % here, more than the cost measured
        for _ in range(max(runs, 9)):
            offs.append(_lockstep_rate(str(path), None, zenoh=False))
            ons.append(_lockstep_rate(str(path), None, zenoh=True, watched=True))
        out["zenoh_off"], out["zenoh_on"] = statistics.median(offs), statistics.median(ons)
        out["zenoh_cost_pct"] = 100.0 * (1.0 - out["zenoh_on"] / out["zenoh_off"])
        exe = [sys.executable, "-m", "gcs_tools.cli"]
        out["demo_s"] = _timed([*exe, "demo", "--out", str(Path(tmp) / "demo")], 600.0)
        out["demo_inproc_s"] = _timed([*exe, "demo", "--in-process", "--out", str(Path(tmp) / "demo_ip")], 600.0)
        # the first run after a checkout: every kernel compiled (an empty numba cache of its
        # own, so this machine's cache is left as it is)
        cold = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba-cold")}
        out["demo_first_run_s"] = _timed([*exe, "demo", "--out", str(Path(tmp) / "demo_cold")], 600.0, env=cold)
    out["cold_start_s"] = _timed([sys.executable, "-c", "import fcu.service, sim.lockstep_server, gcs_tools.cli"], 120.0)
    return out


def format_all(r: dict) -> str:
    n = r["runs"]
    return "\n".join([
        "quadsitl bench all (one run, this machine)",
        f"  in process  paper preset {r['paper_s_per_run']:.2f} s per run ({r['paper_steps_per_s']:.0f} periods/s), "
        f"practical {r['practical_steps_per_s']:.0f} periods/s, max RSS {r['inproc_max_rss_mb']:.0f} MB",
        *(f"  lockstep {label:<6} floor {r[f'floor_{label}']:7.0f} steps/s, sim+fcu {r[f'lockstep_{label}']:7.0f} "
          f"steps/s, ratio {r[f'ratio_{label}']:.2f} (medians of {n})" for label in ("free", "pinned")),
        f"  lockstep --spin floor {r['floor_spin']:7.0f} steps/s, sim+fcu {r['lockstep_spin']:7.0f} steps/s, ratio "
        f"{r['ratio_spin']:.2f}, x{r['lockstep_spin'] / r['lockstep_free']:.2f} the default (free, medians of {n})",
        f"  Zenoh      off {r['zenoh_off']:.0f}, on {r['zenoh_on']:.0f} steps/s: costs {r['zenoh_cost_pct']:.1f} % "
        f"(medians of {max(n, 9)} alternated pairs; on: a `quadsitl record` subscribed to every key)",
        f"  demo       lockstep {r['demo_s']:.1f} s, in process {r['demo_inproc_s']:.1f} s (fresh processes, "
        f"cold start included); cold start alone {r['cold_start_s']:.2f} s; the first run after a checkout "
        f"(an empty numba cache: every kernel compiled) {r['demo_first_run_s']:.1f} s",
    ])
