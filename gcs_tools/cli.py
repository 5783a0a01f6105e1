"""The `quadsitl` command."""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
from pathlib import Path

from fcu.config import CONTROLLERS, PRESETS, ConfigError


def _scenario_for(args):
    from sim.scenario import load_scenario

    return load_scenario(args.scenario if args.scenario else args.preset or "paper")


def cmd_paper(args) -> int:
    from gcs_tools.paper import format_tables, run_paper

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers:
        raise ConfigError(f"--controllers: unknown {bad}; choose from {','.join(CONTROLLERS)}")
    scenario = _scenario_for(args)
    if args.duration is not None:
        import dataclasses

        if not args.duration > 0:
            raise ConfigError("--duration must be > 0")
        w0, w1 = scenario.fitness_window_s
        scenario = dataclasses.replace(scenario, duration_s=args.duration,
                                       fitness_window_s=(min(w0, args.duration / 2), min(w1, args.duration)))
    out = Path(args.out) if args.out else None
    summary = run_paper(scenario, args.preset, controllers, out, plots=not args.no_plots,
                        progress=not args.no_progress)
    print(format_tables(summary))
    if out is not None:
        print(f"\nwrote {out}/summary.json, one CSV per run" + ("" if args.no_plots else " and figures"))
    return 0 if all(r["diverged_at_s"] is None for r in summary["runs"] if r["controller"] == "ours") else 1


def cmd_demo(args) -> int:
    # Until the lockstep SITL exists the demo is the in-process practical scenario.
    out = Path(args.out) if args.out else Path("runs") / _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    ns = argparse.Namespace(scenario=None, preset="practical", controllers="ours,clatc,asmc,pd",
                            out=str(out), no_plots=False, no_progress=args.no_progress, duration=None)
    return cmd_paper(ns)


def cmd_bench(args) -> int:
    from gcs_tools.bench import bench_inproc, format_inproc

    if args.what == "inproc":
        r = bench_inproc(args.scenario or "paper", args.duration, profile=args.profile)
        print(format_inproc(r))
        if args.json:
            Path(args.json).write_text(json.dumps({k: v for k, v in r.items() if k != "profile"}, indent=2))
        return 0
    raise ConfigError(f"unknown benchmark {args.what!r}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="quadsitl", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    pp = sub.add_parser("paper", help="reproduce the paper's Section 4 comparison in one process")
    pp.add_argument("--preset", choices=PRESETS, default=None,
                    help="paper (10 kHz, ideal wrench) or practical (1 kHz/250 Hz, motors); picks the shipped scenario of that name")
    pp.add_argument("--scenario", help="a scenario TOML file (default: the preset's shipped scenario)")
    pp.add_argument("--controllers", default="ours,clatc,asmc,pd",
                    help="comma-separated from ours,clatc,asmc,pd (ours runs both mass laws)")
    pp.add_argument("--out", help="write summary.json, CSVs and figures here")
    pp.add_argument("--duration", type=float, help="shorten the run (s)")
    pp.add_argument("--no-plots", action="store_true")
    pp.add_argument("--no-progress", action="store_true")
    pp.set_defaults(func=cmd_paper)

    pd = sub.add_parser("demo", help="the main job: fly the practical scenario and report")
    pd.add_argument("--out", help="output directory (default runs/<timestamp>)")
    pd.add_argument("--no-progress", action="store_true")
    pd.set_defaults(func=cmd_demo)

    pb = sub.add_parser("bench", help="benchmarks (speed and memory; not tests)")
    pb.add_argument("what", choices=["inproc"])
    pb.add_argument("--scenario", help="scenario name or file (default paper)")
    pb.add_argument("--duration", type=float, help="sim seconds to run (default: the scenario's)")
    pb.add_argument("--profile", action="store_true", help="also print a cProfile of the loop")
    pb.add_argument("--json", help="write the figures to this JSON file")
    pb.set_defaults(func=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    from sim.scenario import ScenarioError

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, ConfigError) as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("quadsitl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
