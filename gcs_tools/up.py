"""`quadsitl up`: the fcu and the sim as two child processes, wired on free ports.

The fcu binds an ephemeral port and prints it; the sim is pointed at it. Ctrl-C is
forwarded to both; both are stopped by PID at the end; the exit code is non-zero if either
failed. With ``--out DIR`` the sim's state/truth log and the fcu's log are joined on
time_usec into the same summary.json and CSV as `quadsitl paper`. The launching is
gcs_tools.stack's; Child, cli_argv and zenoh_endpoint are re-exported from there.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from contract.csvlog import read_rows
from gcs_tools.stack import Child, Stack, StackError, cli_argv, fcu_stats, zenoh_endpoint

__all__ = ["Child", "cli_argv", "run_up", "summarise_logs", "zenoh_endpoint"]


def run_up(scenario_path: str, *, speed: float, out: Path | None, echo: bool = True,
           extra_fcu: list[str] = (), extra_sim: list[str] = (), pin_cpu: int | None = None,
           max_wall_s: float = 3600.0, zenoh: bool = True, zenoh_ep: str | None = None) -> dict:
    """Start, wire, wait, stop.

    Returns {"sim_rc", "fcu_rc", "port", "wall_s", "interrupted", "sim_lines", "fcu_lines",
    "sim_stats", "fcu_stats", "summary"?}: the stats are each process's stop statistics
    (--stats-json; the fcu's from its stop line if it wrote none), None if it never got
    that far. With ``zenoh`` the fcu listens on a Zenoh endpoint (printed) that the sim
    connects to. Raises StackError if the fcu does not start.
    """
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    zargs_fcu, zargs_sim = ["--no-zenoh"], ["--no-zenoh"]
    if zenoh:
        ep = zenoh_ep or zenoh_endpoint()
        zargs_fcu, zargs_sim = ["--zenoh-listen", ep], ["--zenoh-connect", ep]
        if echo:
            print(f"up: zenoh on {ep} (watch it: quadsitl watch --zenoh-connect {ep})",
                  file=sys.stderr, flush=True)
    fcu_extra = [*zargs_fcu, *extra_fcu] + (["--log", str(out / "fcu_log.csv")] if out is not None else [])
    sim_extra = [*zargs_sim, *extra_sim] + (["--log", str(out / "sim_log.csv")] if out is not None else [])
    t0 = time.monotonic()
    result: dict = {}
    fcu = sim = None
    # Ctrl-C goes to both children; the sim then stops the run, and both are stopped by PID
    with Stack(echo=echo, cpu=pin_cpu, interrupt=False) as st:
        try:
            fcu, port, _ = st.start_fcu(scenario_path, fcu_extra, stats=True)
            result["port"] = port
            if echo:
                print(f"up: fcu on udp:127.0.0.1:{port} (pid {fcu.proc.pid})", file=sys.stderr, flush=True)
            sim = st.start_sim(scenario_path, port, speed, sim_extra, stats=True)
            if echo:
                print(f"up: sim pid {sim.proc.pid}", file=sys.stderr, flush=True)
            st.wait(sim, max_wall_s)
        finally:
            result["sim_rc"] = st.stop(sim) if sim is not None else None
            result["fcu_rc"] = st.stop(fcu) if fcu is not None else None
            result["wall_s"] = time.monotonic() - t0
            result["interrupted"] = st.interrupted is not None
            result["sim_lines"] = sim.lines if sim is not None else []
            result["fcu_lines"] = fcu.lines if fcu is not None else []
            result["sim_stats"] = sim.stats if sim is not None else None
            result["fcu_stats"] = fcu_stats(fcu) if fcu is not None else None
    if out is not None and result["sim_rc"] == 0:
        result["summary"] = summarise_logs(scenario_path, out, extra_fcu)
    return result


def summarise_logs(scenario_path: str, out: Path, extra_fcu=()) -> dict:
    """Join sim_log.csv and fcu_log.csv on time_usec; write summary.json and <run>.csv."""
    from gcs_tools.inproc import RunResult, join_columns, run_name, scenario_config
    from gcs_tools.paper import _json_safe, summarise, write_csv
    from sim.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    changes = {}
    if "--controller" in extra_fcu:
        changes["controller"] = extra_fcu[list(extra_fcu).index("--controller") + 1]
    config, _ = scenario_config(scenario, **changes)
    _, sim_rows = read_rows(str(out / "sim_log.csv"))
    _, fcu_rows = read_rows(str(out / "fcu_log.csv"))
    cols = join_columns(sim_rows, fcu_rows)
    res = RunResult(run_name(config), scenario.name, config, cols, len(sim_rows) - 1, 0.0)
    summary = {
        "scenario": scenario.name, "preset": config.preset, "source": scenario.source,
        "mode": "lockstep", "duration_s": scenario.duration_s,
        "fitness_window_s": list(scenario.fitness_window_s),
        "runs": [summarise(res, scenario)],
    }
    (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2))
    write_csv(out / f"{res.name}.csv", cols)
    return summary


def cmd_up(args) -> int:
    """`quadsitl up`: run_up on the options, then its exit codes and (with --out) the
    summary tables; 130 if interrupted, 1 if either process failed."""
    from fcu.config import ConfigError
    from gcs_tools.paper import format_tables

    if args.speed < 0:
        raise ConfigError("--speed must be >= 0")
    extra = ["--controller", args.controller] if args.controller else []
    out = Path(args.out) if args.out else None
    try:
        r = run_up(args.scenario, speed=args.speed, out=out, extra_fcu=extra, zenoh=not args.no_zenoh)
    except StackError as exc:
        print(f"up: FAILED: {exc}", file=sys.stderr)
        return 1
    line = f"up: sim exit {r['sim_rc']}, fcu exit {r['fcu_rc']}, {r['wall_s']:.2f} s wall"
    ss, fs = r["sim_stats"], r["fcu_stats"]
    if ss is not None:
        line += (f"; sim {ss['exit']}: {ss['steps']} steps to t = {ss['t_end_s']:.3f} s "
                 f"({ss['steps_per_s']:.0f} steps/s), {ss['resends']} resends")
    if fs is not None:
        line += f"; fcu {fs['steps']} steps, {fs['duplicates']} duplicates, {fs['stale']} stale"
    print(line)
    if "summary" in r:
        print(format_tables(r["summary"]))
        print(f"\nwrote {out}/summary.json and {r['summary']['runs'][0]['run']}.csv")
    if r["interrupted"]:
        return 130
    return 0 if r["sim_rc"] == 0 and r["fcu_rc"] == 0 else 1
