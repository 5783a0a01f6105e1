"""Work handed to a forked child so that it runs on the other core: a run's CSV (float
reprs, about a second per 60,000 periods) written while the next run flies. Where there is
no fork (not Linux), ``start`` returns None and the caller does the work itself."""

from __future__ import annotations

import multiprocessing


def fork_context():
    """multiprocessing's fork context, or None where there is no fork."""
    try:
        return multiprocessing.get_context("fork")
    except ValueError:
        return None


def start(target, *args):
    """target(*args) in a forked child, started; None without fork."""
    ctx = fork_context()
    if ctx is None:
        return None
    proc = ctx.Process(target=target, args=args, daemon=True)
    proc.start()
    return proc


def wait_all(procs) -> list[int]:
    """Join every child; their exit codes, in order."""
    codes = []
    for p in procs:
        p.join()
        codes.append(p.exitcode)
    return codes
