"""Flights of a bench in worker processes: one function for every bench that flies a grid
(outdoor, turbulence, robustness)."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable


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
