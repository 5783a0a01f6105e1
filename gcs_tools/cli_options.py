"""What several `quadsitl` commands read from their parsed options alike."""

from __future__ import annotations

from fcu.config import ConfigError


def zenoh_options(args):
    """The --zenoh-* options -> contract.monitoring.ZenohOptions (ConfigError if invalid)."""
    from contract.monitoring import options_from_args

    try:
        return options_from_args(args, sysid=args.sysid)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def scenario_for(args):
    """--scenario FILE|NAME, else the shipped scenario named by --preset (default paper)."""
    from sim.scenario import load_scenario

    return load_scenario(args.scenario if args.scenario else args.preset or "paper")
