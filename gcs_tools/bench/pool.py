"""Flights of a bench in worker processes: one function for every bench that flies a grid
(outdoor, turbulence, robustness)."""

from __future__ import annotations

import multiprocessing
import sys
import threading
from collections.abc import Callable, Iterable
from pathlib import Path


def map_jobs(fn: Callable, jobs: list, workers: int) -> Iterable:
    """fn(job) for every job, in completion order: in this process with one worker (or one
    job), else in a pool of worker processes, one job each: forked from this process when it
    runs no other thread; else from a fork server (or spawned), since a fork copies the locks
    other threads hold (a pytest-xdist worker's channel thread: a pool worker once hung on
    one for good)."""
    if workers == 1 or len(jobs) <= 1:
        for j in jobs:
            yield fn(j)
        return
    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and threading.active_count() == 1:
        method = "fork"
    else:
        method = "forkserver" if "forkserver" in methods else "spawn"
    ctx = multiprocessing.get_context(method)
    with ctx.Pool(min(workers, len(jobs))) as pool:
        yield from pool.imap_unordered(fn, jobs, chunksize=1)


def map_jobs_in_order(fn: Callable, jobs: list[dict], workers: int, desc: str, progress: bool) -> list[dict]:
    """map_jobs's results sorted by each job's ``index``, with a progress bar (``desc``) on
    stderr if ``progress``."""
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc=desc, file=sys.stderr)
    out = []
    try:
        for r in map_jobs(fn, jobs, workers):
            out.append(r)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    out.sort(key=lambda f: f["index"])
    return out


def report_cli(args, run: Callable[[], dict], format_report: Callable[[dict], str]) -> int:
    """A target-checking bench's command: run it (a ValueError is a bad option, exit 2), print
    the report, write --json (NaN as null) and --markdown; exit 0 if its targets were met,
    else 1."""
    from gcs_tools.files import write_json

    try:
        summary = run()
    except ValueError as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 2
    text = format_report(summary)
    print(text)
    if args.json:
        write_json(args.json, summary)
    if args.markdown:
        Path(args.markdown).write_text(text + "\n")
    return 0 if summary["aggregate"]["targets_met"] else 1
