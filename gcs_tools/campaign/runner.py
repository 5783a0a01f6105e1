"""Run a campaign's samples on dask.distributed and store each row as it finishes.

A LocalCluster of worker processes (one thread each: the flights are CPU-bound Python) by
default, or the workers of an existing scheduler (``scheduler="tcp://HOST:PORT"``), which
must have quadsitl installed. The SPEC is sent to every worker once (``scatter``); a task is
``fly_sample(spec, k)``, its key ``fly-<digest>-<k>``, so a scheduler shared by several
campaigns never mixes them. The samples already in DIR are not submitted (resume); a worker
that dies mid-flight has its task flown again elsewhere by Dask, and the store keeps one row
per sample. A task Dask gives up on (KilledWorker after ``distributed.scheduler.allowed-failures``
deaths) is recorded as an error row, like a flight that raises.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable
from pathlib import Path

from gcs_tools.campaign.sample_flight import ROW_FIELDS, fly_sample
from gcs_tools.campaign.spec import Spec, SpecError, sample
from gcs_tools.campaign.store import RunStore

DEFAULT_WORKERS = 2
CONNECT_TIMEOUT_S = 20.0


def _refused_at_once(scheduler: str) -> None:
    """A tcp:// address where nothing listens is an error now (SpecError), not after Dask's
    retries for CONNECT_TIMEOUT_S; an address that does not answer is left to Dask's timeout,
    other schemes (tls://, ...) to Dask alone."""
    import socket
    from urllib.parse import urlsplit

    if not scheduler.startswith("tcp://"):
        return
    try:
        u = urlsplit(scheduler)
        host, port = u.hostname, u.port
    except ValueError:
        return  # Dask says what is wrong with it
    if host is None or port is None:
        return
    try:
        with socket.create_connection((host, port), timeout=1.0):
            pass
    except ConnectionRefusedError:
        raise SpecError(f"--scheduler {scheduler}: cannot connect: connection refused (nothing listens "
                        "there: is `dask scheduler` running?)") from None
    except OSError:
        return  # unreachable or slow: Dask retries until its timeout


def open_client(workers: int | None = None, scheduler: str | None = None):
    """(client, cluster or None): a LocalCluster's, or a scheduler's at ``scheduler``."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        if workers is not None:
            raise SpecError("--workers and --scheduler: give one (the scheduler's workers fly the samples)")
        _refused_at_once(scheduler)
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise SpecError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
    n = DEFAULT_WORKERS if workers is None else workers
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SpecError(f"--workers: must be an integer >= 1, got {workers!r}")
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=logging.ERROR)
    try:
        return Client(cluster, timeout=CONNECT_TIMEOUT_S, set_as_default=False), cluster
    except BaseException:
        cluster.close()
        raise


def run_campaign(spec: Spec, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
                 limit: int | None = None, progress: bool = True,
                 on_row: Callable[[dict], None] | None = None) -> dict:
    """Fly the samples of ``spec`` not yet in ``out`` (at most ``limit``); returns the counts.

    ``on_row(row)`` is called for every new row (after it is stored)."""
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise SpecError(f"--limit: must be an integer >= 1, got {limit!r}")
    store = RunStore(out, spec)
    done = store.done()
    todo = [k for k in range(spec.n_samples) if k not in done]
    if limit is not None:
        todo = todo[:limit]
    counts = {"n_samples": spec.n_samples, "already_done": len(done), "submitted": len(todo),
              "flown": 0, "duplicates": 0, "lost_tasks": 0, "wall_s": 0.0, "workers": None}
    if not todo:
        return counts
    t0 = time.perf_counter()
    client, cluster = open_client(workers, scheduler)
    bar = _bar(len(todo), len(done), spec.n_samples) if progress else None
    futures = []
    try:
        counts["workers"] = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        spec_f = client.scatter(spec, broadcast=True, hash=False)
        keys = [f"fly-{spec.digest}-{k}" for k in todo]
        futures = client.map(fly_sample, [spec_f] * len(todo), todo, key=keys, pure=False)
        index = {f.key: k for f, k in zip(futures, todo, strict=True)}
        from distributed import as_completed

        for fut in as_completed(futures, loop=client.loop):
            k = index[fut.key]
            try:
                row = fut.result()
            except Exception as exc:  # Dask gave up on the task (KilledWorker, ...): a row, not fatal
                row = _lost_row(spec, k, exc)
                counts["lost_tasks"] += 1
            fut.release()
            if store.add(row):
                counts["flown"] += 1
                if on_row is not None:
                    on_row(row)
            else:
                counts["duplicates"] += 1
            if bar is not None:
                bar.advance(row)
    finally:
        store.flush()
        if bar is not None:
            bar.stop()
        for f in futures:
            with contextlib.suppress(Exception):
                f.cancel()
        client.close(timeout=10)
        if cluster is not None:
            cluster.close(timeout=10)
    counts["wall_s"] = time.perf_counter() - t0
    return counts


def _lost_row(spec: Spec, k: int, exc: BaseException) -> dict:
    row = {name: None for name, _ in ROW_FIELDS}
    s = sample(spec, k)
    row.update(sample=k, controller=s.controller, grid_index=s.grid_index, draw=s.draw, status="error",
               success=False, crashed=False, reason="the task was lost", error=f"{type(exc).__name__}: {exc}")
    row.update({f"p_{name}": v for name, v in s.values.items()})
    return row


class _bar:
    def __init__(self, total: int, done: int, n: int) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.p = Progress(TextColumn("campaign"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                          TimeRemainingColumn(), TextColumn("{task.description}"), console=Console(stderr=True))
        self.p.start()
        self.task = self.p.add_task(f"({done} of {n} done before)" if done else "", total=total)
        self.failed = 0

    def advance(self, row: dict) -> None:
        self.failed += not row.get("success")
        state = row["status"] if row["status"] != "ok" else ("ok" if row["success"] else "failed")
        self.p.update(self.task, advance=1, description=f"#{row['sample']} {row['controller']}: {state}; "
                                                        f"{self.failed} not successful")

    def stop(self) -> None:
        self.p.stop()
