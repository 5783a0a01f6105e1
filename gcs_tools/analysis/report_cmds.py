"""`quadsitl paper` and `quadsitl demo`: the two reports, each from its options."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from fcu.config import CONTROLLERS, ConfigError, Controller, controller_named
from gcs_tools.cli_options import scenario_for


def cmd_paper(args: argparse.Namespace) -> int:
    """The paper's Section 4 comparison in one process; exit 1 if the nested adaptive controller diverged."""
    from gcs_tools.analysis.paper import format_tables, run_paper

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if not controllers:
        raise ConfigError(f"--controllers: give at least one of {','.join(CONTROLLERS)}")
    try:
        controllers = [controller_named(c) for c in controllers]
    except ConfigError as exc:
        raise ConfigError(f"--controllers: {exc}") from None
    scenario = scenario_for(args)
    if args.duration is not None:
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
    return 0 if all(r["diverged_at_s"] is None for r in summary["runs"] if r["controller"] == Controller.NESTED_ADAPTIVE) else 1

