"""`quadsitl demo --in-process`: the demo mission in one process, on sim time, no sockets.

The same demo.toml and demo.plan as `quadsitl demo`, flown by a scripted ground station
(sim/scenarios/demo_script.toml: upload, arm, start) through the vehicle's ground-link
protocol and the one vehicle tick; the same summary, summary.json, flight.csv, vehicle.ulg
(fcu.ulg and sim.ulg joined, as the processes of a lockstep demo write them) and figures.
Deterministic: run it twice, get the same numbers; run the script with `quadsitl fcu
--script` in lockstep, get the same trajectory.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from gcs_tools.files import shipped, write_json


class StreamedFlight:
    """flight.csv and the figures made by a forked child from the rows as the flight makes
    them: the float reprs (about a second of a demo's CPU) and the plotting library's
    import run beside the flight, the figures once it has ended. The CSV's bytes are those
    of contract.csvlog.write_rows. ``rows(sim_rows, fcu_rows)`` is _fly's rows_out,
    ``close()`` ends the stream, ``wait()`` is the child's exit code. ``start`` returns None
    where there is no fork; the caller then writes and plots itself."""

    def __init__(self, proc, send) -> None:
        self._proc, self._send = proc, send

    @classmethod
    def start(cls, out: Path, plots: bool) -> StreamedFlight | None:
        from gcs_tools.background import fork_context

        ctx = fork_context()
        if ctx is None:
            return None
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_write_streamed, args=(out, plots, recv, send), daemon=True)
        proc.start()
        recv.close()
        return cls(proc, send)

    def rows(self, sim_rows: list[tuple], fcu_rows: list[tuple]) -> None:
        self._send.send((sim_rows, fcu_rows))

    def close(self) -> None:
        self._send.close()

    def wait(self) -> int:
        self.close()
        self._proc.join()
        return self._proc.exitcode

    def kill(self) -> None:
        self.close()
        self._proc.kill()
        self._proc.join()


def _write_streamed(out: Path, plots: bool, recv, send) -> None:
    """The child of StreamedFlight: flight.csv (COLUMNS of the joined sim and fcu rows, each
    value the repr of its float64) until the parent closes the pipe, then the figures."""
    from contract.csvlog import write_rows
    from fcu.flight import FCU_COLUMNS
    from gcs_tools.inproc_runner import COLUMNS
    from sim.simulation import SIM_COLUMNS

    send.close()
    if plots:  # imported while the flight goes on
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401
    names = (*SIM_COLUMNS, *FCU_COLUMNS[1:])
    order = [names.index(c) for c in COLUMNS]
    chunks = []
    with open(out / "flight.csv", "w", newline="") as fh:
        fh.write(",".join(COLUMNS) + "\n")
        while True:
            try:
                sim_rows, fcu_rows = recv.recv()
            except EOFError:
                break
            rows = np.column_stack((np.array(sim_rows, dtype=float).reshape(-1, len(SIM_COLUMNS)),
                                    np.array(fcu_rows, dtype=float).reshape(-1, len(FCU_COLUMNS))[:, 1:]))
            rows = rows[:, order]
            write_rows(fh, None, rows)
            chunks.append(rows)
    if plots:
        rows = np.concatenate(chunks) if chunks else np.empty((0, len(COLUMNS)))
        _plot_on_two_cores({c: rows[:, j] for j, c in enumerate(COLUMNS)}, out)


def _plot_on_two_cores(cols: dict, out: Path) -> None:
    """The figures, half of them in a forked grandchild (the flight is over: both cores are
    free), the rest here; SystemExit(1) if the grandchild failed. os.fork, not
    multiprocessing: a daemonic process may not start one."""
    import os

    from gcs_tools.analysis.demo import FLIGHT_FIGURES, plot_flight

    half = len(FLIGHT_FIGURES) // 2
    pid = os.fork()
    if pid == 0:  # the grandchild: its figures, then out without running the parent's exit hooks
        code = 1
        try:
            plot_flight(cols, out, FLIGHT_FIGURES[half:])
            code = 0
        finally:
            os._exit(code)
    try:
        plot_flight(cols, out, FLIGHT_FIGURES[:half])
    finally:
        _, status = os.waitpid(pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(1)


def run_demo_inprocess(out: Path, *, scenario_path: str | None = None, script_path: str | None = None,
                       plots: bool = True) -> int:
    from contract.csvlog import write_rows
    from fcu.script import ScriptError, load_script
    from gcs_tools.analysis.demo import (
        demo_ok,
        format_summary,
        plot_flight,
        resolve_scenario,
        summarise_flight,
    )
    from gcs_tools.inproc_runner import COLUMNS, run_ground_inproc
    from sim.scenario import load_scenario

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        scenario = load_scenario(resolve_scenario(scenario_path))
    except (OSError, ValueError) as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 2
    try:
        steps = load_script(script_path or shipped("demo_script.toml"))
    except ScriptError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 2
    print(f"demo: in process on sim time, scenario {scenario.name}, mission {Path(shipped('demo.plan')).name} "
          f"with a payload pickup and drop", flush=True)
    texts: list[str] = []
    child = StreamedFlight.start(out, plots)
    try:
        run, record = run_ground_inproc(scenario, steps, log=texts.append,
                                        rows_out=child.rows if child is not None else None, ulog_dir=out)
    except BaseException:
        if child is not None:
            child.kill()
        raise
    if child is not None:
        child.close()
    refused = [(t, what, r) for t, what, r in record.results if not r.endswith("ACCEPTED")]
    for t, what, r in refused:
        print(f"demo: FAILED: script step {what} at t = {t:.2f} s: {r}", file=sys.stderr)
    if run.diverged_at_s is not None:
        print(f"demo: FAILED: the vehicle diverged at t = {run.diverged_at_s:.3f} s", file=sys.stderr)
    cols = run.cols
    summary = summarise_flight(cols, record)
    summary["mode"] = "in-process"
    summary["scenario"] = scenario.name
    summary["wall_s"] = time.perf_counter() - t0
    write_json(out / "summary.json", summary)
    print(f"flew {cols['t_s'][-1]:.2f} s of sim time in {run.wall_s:.2f} s wall ({run.steps} steps)")
    print(format_summary(summary), flush=True)
    if child is None:
        write_rows(str(out / "flight.csv"), COLUMNS, np.column_stack([cols[c] for c in COLUMNS]))
        if plots:
            plot_flight(cols, out)
    elif (code := child.wait()) != 0:
        print(f"demo: writing flight.csv or the figures failed (exit {code})", file=sys.stderr)
        return 1
    from gcs_tools.analysis.ulog_convert import join_ulogs

    join_ulogs(out, [""], "demo")
    print(f"demo: wrote {out}: summary.json, flight.csv, vehicle.ulg{', *.png' if plots else ''}")
    ok = (not refused and run.diverged_at_s is None and demo_ok(summary, not scenario.sensors.truth)
          and summary["landed_disarmed_s"] is not None)
    return 0 if ok else 1
