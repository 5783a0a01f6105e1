"""`quadsitl sim`: the plant as a process, the lockstep server (sim.lockstep_server) on its options."""

from __future__ import annotations

import argparse

from fcu.config import ConfigError
from gcs_tools.cli_options import zenoh_options


def cmd_sim(args: argparse.Namespace) -> int:
    """Check the options, take the control period from the scenario's [fcu] table unless
    --step-us gives it, and serve until done, failed or signalled."""
    from contract.urls import parse_udp_url
    from sim.lockstep_server import run_sim_process
    from sim.scenario import load_scenario

    for opt, url in (("--fcu", args.fcu), ("--bind", args.bind)):
        try:
            parse_udp_url(url)
        except ValueError as exc:
            raise ConfigError(f"{opt}: {exc}") from None
    if args.duration is not None and not args.duration >= 0:
        raise ConfigError("--duration must be >= 0 (s of sim time; 0 = no end)")
    if args.speed < 0 or (args.no_lockstep and args.speed == 0):
        raise ConfigError("--speed must be >= 0 (and > 0 with --no-lockstep)")
    if not args.step_us:
        from fcu.config import flight_config_from_table

        args.step_us = flight_config_from_table(load_scenario(args.scenario).fcu_table).inner_period_us
    args.zenoh = zenoh_options(args)
    return run_sim_process(args)
