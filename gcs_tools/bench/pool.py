"""Flights of a bench in worker processes: one function for every bench that flies a grid
(outdoor, turbulence, robustness)."""

from __future__ import annotations

import multiprocessing
import sys
from collections.abc import Callable, Iterable
from pathlib import Path


def map_jobs(fn: Callable, jobs: list, workers: int) -> Iterable:
    """fn(job) for every job, in completion order: in this process with one worker (or one
    job), else in a pool of forked workers (spawned where fork is missing), one job each."""
    if workers == 1 or len(jobs) <= 1:
        for j in jobs:
            yield fn(j)
        return
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    with ctx.Pool(min(workers, len(jobs))) as pool:
        yield from pool.imap_unordered(fn, jobs, chunksize=1)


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
