"""`quadsitl bench`: speed and memory benchmarks, not tests.

inproc (one process, no sockets), robustness (controllers x sensor noise x wind, the
metrics of the paper and of the payload events; gcs_tools.bench.robustness), lockstep (the floor of two processes doing nothing, the
sim and the fcu in lockstep, Zenoh's cost, the wall clock's jitter) and soak (an hour of
sim time flown from the ground, RSS, threads and file descriptors watched).
"""

from gcs_tools.bench.inproc import bench_inproc, format_inproc
from gcs_tools.bench.lockstep import bench_floor, bench_lockstep, bench_wall_clock, format_lockstep
from gcs_tools.bench.soak import format_soak, run_soak

__all__ = ["bench_floor", "bench_inproc", "cmd_bench", "bench_lockstep", "bench_wall_clock", "format_inproc",
           "format_lockstep", "format_soak", "run_soak"]


def cmd_bench(args) -> int:
    """`quadsitl bench inproc|lockstep|soak|robustness`: run one, print it, --json writes the figures."""
    import json
    import sys
    from pathlib import Path

    if args.what == "campaign":
        from gcs_tools.bench.campaign import bench_campaign, format_campaign

        r = bench_campaign(args.scenario or "payload_sweep", samples=args.samples)
        print(format_campaign(r))
        if args.json:
            Path(args.json).write_text(json.dumps(r, indent=2))
        return 0
    if args.what == "robustness":
        from gcs_tools.bench.robustness import cmd_robustness

        return cmd_robustness(args)
    if args.what == "outdoor":
        from gcs_tools.bench.outdoor import cmd_outdoor

        return cmd_outdoor(args)
    if args.what == "turbulence":
        from gcs_tools.bench.turbulence import cmd_turbulence

        return cmd_turbulence(args)
    if args.what == "all":
        from gcs_tools.bench.bench_all import bench_all, format_all

        if args.runs < 1:
            print("quadsitl: error: --runs must be at least 1", file=sys.stderr)
            return 2
        r = bench_all(args.runs, round((args.duration or 20.0) * 1000))
        print(format_all(r))
    elif args.what == "lockstep":
        r = bench_lockstep(args.duration or 20.0)
        print(format_lockstep(r))
    elif args.what == "inproc":
        r = bench_inproc(args.scenario or "paper", args.duration, profile=args.profile)
        print(format_inproc(r))
    elif args.what == "fuzz":
        from gcs_tools.bench.fuzz import format_fuzz, run_fuzz
        from gcs_tools.launch.stack import StackError

        try:
            r = run_fuzz(args.datagrams, rate_hz=args.rate)
        except ValueError as exc:
            print(f"quadsitl: error: {exc}", file=sys.stderr)
            return 2
        except StackError as exc:
            print(f"bench fuzz: FAILED: {exc}", file=sys.stderr)
            return 1
        print(format_fuzz(r))
    elif args.up:
        from gcs_tools.bench.soak import format_up_soak, run_up_soak

        r = run_up_soak(args.sim_seconds, out_dir=args.out, zenoh=not args.no_zenoh, max_wall_s=args.max_wall,
                        echo=True)
        print(format_up_soak(r))
        r = {k: v for k, v in r.items() if k != "samples"} | {"samples_n": len(r.get("samples", []))}
    else:
        r = run_soak(args.sim_seconds, inner_rate_hz=args.rate_hz)
        print(format_soak(r))
    if args.json:
        Path(args.json).write_text(json.dumps({k: v for k, v in r.items() if k != "profile"}, indent=2))
    return 0 if r.get("ok", True) else 1
