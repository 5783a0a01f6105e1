"""`quadsitl bench campaign`: a campaign's throughput with 1 and 2 workers, Dask's per-task
overhead, and what a cluster would give.

* per worker count N: a LocalCluster of N processes (its start-up timed apart) flies the
  first ``samples`` samples of the SPEC (default the shipped payload_sweep) into a scratch
  directory: runs/s over the wall time from the first submit to the last row stored;
* the per-run cost: the median of the rows' own ``wall_s`` (a flight and its metrics, on the
  worker) and the same samples flown in this process, no Dask;
* the per-task overhead: ``trivial`` tasks (they return their argument) through the same
  submit/as_completed path: one at a time (the round trip a task costs at least), and 2,000
  at once on 2 workers (the scheduler's throughput, tasks/s);
* the scaling estimate: W workers give min(W / (run + round trip), scheduler tasks/s) runs/s,
  an upper bound that assumes one core per worker and a scheduler that is not slower
  than here; what 100 nodes of 2 cores (200 workers) would give is printed with it.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

TRIVIAL_BATCH = 2000
TRIVIAL_SERIAL = 200


def bench_campaign(spec_name: str = "payload_sweep", samples: int = 40, workers=(1, 2)) -> dict:
    from gcs_tools.campaign.runner import open_client, run_campaign
    from gcs_tools.campaign.sample_flight import fly_sample, trivial
    from gcs_tools.campaign.spec import load_spec
    from gcs_tools.campaign.store import RunStore

    spec = load_spec(spec_name)
    samples = min(samples, spec.n_samples)
    out: dict = {"spec": spec.name, "samples": samples, "by_workers": {}}
    t0 = time.perf_counter()
    inproc = [fly_sample(spec, k)["wall_s"] for k in range(min(10, samples))]
    out["inprocess_run_s_median"] = statistics.median(inproc)
    out["inprocess_runs"] = len(inproc)
    out["inprocess_wall_s"] = time.perf_counter() - t0
    for n in workers:
        with tempfile.TemporaryDirectory(prefix="qs-bench-campaign-") as d:
            t0 = time.perf_counter()
            client, cluster = open_client(n)
            startup = time.perf_counter() - t0
            client.close()
            cluster.close()
            counts = run_campaign(spec, Path(d), workers=n, limit=samples, progress=False)
            rows = RunStore(Path(d), spec).table().to_pylist()
            out["by_workers"][n] = {
                "cluster_startup_s": startup, "runs": counts["flown"], "wall_s": counts["wall_s"],
                "runs_per_s": counts["flown"] / counts["wall_s"],
                "run_s_median": statistics.median(r["wall_s"] for r in rows),
            }
    client, cluster = open_client(2)
    try:
        from distributed import as_completed

        client.submit(trivial, -1, pure=False).result()  # warm
        t0 = time.perf_counter()
        for k in range(TRIVIAL_SERIAL):
            client.submit(trivial, k, pure=False).result()
        out["task_round_trip_s"] = (time.perf_counter() - t0) / TRIVIAL_SERIAL
        t0 = time.perf_counter()
        futs = client.map(trivial, range(TRIVIAL_BATCH), pure=False)
        for f in as_completed(futs, loop=client.loop):
            f.release()
        out["scheduler_tasks_per_s"] = TRIVIAL_BATCH / (time.perf_counter() - t0)
    finally:
        client.close()
        cluster.close()
    run = out["by_workers"][max(workers)]["run_s_median"]
    out["estimate"] = {w: min(w / (run + out["task_round_trip_s"]), out["scheduler_tasks_per_s"])
                       for w in (2, 16, 200)}
    return out


def format_campaign(r: dict) -> str:
    lines = [f"campaign bench: {r['samples']} samples of {r['spec']}",
             f"  in this process, no Dask: {r['inprocess_run_s_median'] * 1e3:.0f} ms per run (median of "
             f"{r['inprocess_runs']})"]
    base = None
    for n, b in r["by_workers"].items():
        base = base or b["runs_per_s"]
        lines.append(f"  {n} worker{'s' if n > 1 else ''}: {b['runs_per_s']:.2f} runs/s ({b['runs']} runs in "
                     f"{b['wall_s']:.1f} s; x{b['runs_per_s'] / base:.2f}), {b['run_s_median'] * 1e3:.0f} ms per run "
                     f"on a worker, cluster start-up {b['cluster_startup_s']:.1f} s")
    lines.append(f"  per-task overhead: {r['task_round_trip_s'] * 1e3:.1f} ms round trip (one trivial task at a time), "
                 f"scheduler {r['scheduler_tasks_per_s']:.0f} trivial tasks/s on 2 workers")
    est = ", ".join(f"{w} workers {v:.0f} runs/s" for w, v in r["estimate"].items())
    lines.append(f"  estimate, min(W / (run + round trip), scheduler rate): {est} "
                 f"(100 nodes x 2 cores = 200 workers: {r['estimate'][200] * 3600:.0f} runs/h)")
    return "\n".join(lines)
