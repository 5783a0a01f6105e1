"""`quadsitl paper`'s summary reports every payload event, not only the first."""

from __future__ import annotations

from gcs_tools.analysis.paper import format_tables, summarise
from gcs_tools.inproc_runner import run_inproc, scenario_config
from sim.scenario import loads_scenario, scenario_variant


def test_a_grab_and_a_release_are_each_reported_with_their_settling():
    # GIVEN practical shortened to 4 s with a grab at 1 s and a release at 2.5 s
    text = scenario_variant("practical", duration_s=4.0, **{
        "metrics.fitness_window_s": [0.0, 4.0],
        "payload": [{"t_s": 1.0, "mass_kg": 3.495, "inertia_kgm2": [0.24, 0.24, 0.48]},
                    {"t_s": 2.5, "mass_kg": 2.33, "inertia_kgm2": [0.16, 0.16, 0.32]}]})
    sc = loads_scenario(text)
    cfg, ref = scenario_config(sc)
    s = summarise(run_inproc(sc, cfg, ref), sc)
    # THEN both events are there, in order, each settled before the next
    grab, release = s["payload_events"]
    assert (grab["kind"], grab["t_s"], grab["mass_after_kg"]) == ("grab", 1.0, 3.495)
    assert (release["kind"], release["t_s"], release["mass_after_kg"]) == ("release", 2.5, 2.33)
    assert 0.0 < grab["settle_s"] < 1.0 and 0.0 < release["settle_s"] < 1.0
    assert grab["z_dip_mm"] < 0.0 < release["z_dip_mm"]
    assert abs(grab["mhat_err_pct"]) < 1.0 and abs(release["mhat_err_pct"]) < 1.0
    # ... and the table prints a line per event
    table = format_tables({"runs": [s], "fitness_window_s": [0.0, 4.0], "scenario": sc.name, "preset": "practical"})
    assert "grab at 1.00 s (true 3.495 kg): within 2 % in" in table
    assert "release at 2.50 s (true 2.330 kg): within 2 % in" in table
