"""Config errors name the field once, by its full path (not "fcu.thrust.thrust.ka_n_per_m")."""

from __future__ import annotations

import dataclasses

import pytest

from fcu.config import ConfigError, flight_config_from_table
from gcs_tools.cli import main


@pytest.mark.parametrize("table, message", [
    ({"thrust": {"ka_n_per_m": -1.0}}, "fcu.thrust.ka_n_per_m must be positive"),
    ({"position": {"tilt_max_rad": 3.0}}, "fcu.position.tilt_max_rad must be in (0, pi/2)"),
    ({"thrust": {"q_diag": [1.0]}}, "fcu.thrust.q_diag must have 2 elements"),
    ({"thrust": {"bogus": 1.0}}, "unknown field 'fcu.thrust.bogus'"),
    ({"controller": "nope"}, "fcu.controller must be one of"),
])
def test_a_bad_fcu_field_is_named_once_by_its_full_path(table, message):
    # GIVEN an [fcu] table with one bad field WHEN it is parsed
    with pytest.raises(ConfigError) as exc:
        flight_config_from_table(table)
    # THEN the message starts with the field's full path, and no part of it is repeated
    assert str(exc.value).startswith(message), str(exc.value)
    path = str(exc.value).split()[0].strip("'") if not message.startswith("unknown") else "fcu.thrust.bogus"
    parts = path.split(".")
    assert len(parts) == len(set(parts)), path


def test_the_fcu_command_reports_a_bad_gain_once(tmp_path, capsys):
    # GIVEN a scenario whose [fcu.thrust] table has a negative gain
    from sim.scenario import scenario_variant

    path = tmp_path / "bad.toml"
    path.write_text(scenario_variant("practical", **{"fcu.thrust.ka_n_per_m": -5.0}))
    # WHEN the fcu is started on it THEN it exits 2 with one line naming the field once
    rc = main(["fcu", "--scenario", str(path), "--no-zenoh", "--no-gcs"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.strip() == "quadsitl: error: fcu.thrust.ka_n_per_m must be positive and finite, got -5.0"


@pytest.mark.parametrize(("given", "taken"), [("ours", "nested-adaptive"), ("px4", "px4-cascade"),
                                              ("nested-adaptive", "nested-adaptive"), ("pd", "pd")])
def test_a_controller_is_taken_by_its_name_or_its_earlier_one(given, taken):
    """Issue 23: the controllers' names say what they are; the earlier "ours" and "px4" (in
    users' scenarios, specs and scripts) still name the same law, and what is written (the
    config, run names, summaries) is the new name."""
    from fcu.config import Controller, FlightConfig, controller_named, preset

    cfg = dataclasses.replace(preset("practical"), controller=given)
    assert cfg.controller is Controller(taken) and controller_named(given) is Controller(taken)
    assert isinstance(cfg.controller, str) and cfg.controller == taken
    assert FlightConfig is type(cfg)


def test_the_cli_takes_the_earlier_controller_names_and_offers_the_new(capsys):
    from gcs_tools.cli import main

    # an unknown name: exit 2 with the new names listed
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--in-process", "--controller", "lqr"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "nested-adaptive" in err and "px4-cascade" in err
