"""`quadsitl bench outdoor` (gcs_tools.bench.outdoor): the three position sources as scenario
variants, one short flight's figures, the targets' verdicts and the report."""

from __future__ import annotations

import copy

import pytest

from gcs_tools.bench import outdoor as ob
from sim.scenario import loads_scenario, scenario_variant


def test_each_source_is_demo_outdoor_with_its_position_source():
    jobs = ob.jobs_for(2, ["nested-adaptive", "px4-cascade"])
    assert [(j["source"], j["controller"], j["seed"]) for j in jobs[:4]] == [
        ("gps", "nested-adaptive", 1), ("gps", "nested-adaptive", 2), ("gps", "px4-cascade", 1), ("gps", "px4-cascade", 2)]
    assert len(jobs) == 3 * 2 * 2
    by = {(j["source"], j["controller"], j["seed"]): loads_scenario(j["text"], "demo_outdoor") for j in jobs}
    gps, rtk, mocap = by[("gps", "nested-adaptive", 1)], by[("rtk", "nested-adaptive", 1)], by[("mocap", "px4-cascade", 2)]
    assert gps.sensors.position == "gps" and gps.sensors.gps.noise_scale == 1.0
    assert gps.fcu_table["estimator"]["height_ref"] == "baro"
    # RTK: the receiver's noise and its reported accuracy x0.02, the EKF told so, GPS height
    assert rtk.sensors.gps.noise_scale == ob.RTK_SCALE
    assert rtk.fcu_table["estimator"]["gps_pos_noise_m"] == ob.RTK_SCALE
    assert rtk.fcu_table["estimator"]["height_ref"] == "gps"
    assert mocap.sensors.position == "mocap" and mocap.fcu_table["controller"] == "px4-cascade"
    assert mocap.sensors.seed == 2 and rtk.sensors.seed == 1


def test_one_short_flight_gives_its_figures():
    # the mission's first 24 s (take-off, the grab at ~18.5 s), not to the landing
    text = scenario_variant("demo_outdoor", duration_s=24.0, **{"metrics.fitness_window_s": [0.0, 24.0]})
    f = ob.fly_job({"index": 0, "source": "gps", "controller": "nested-adaptive", "seed": 1, "scenario": "demo_outdoor",
                    "text": text})
    assert f["error"] is None and f["diverged_at_s"] is None and f["landed_s"] is None
    assert 0.0 < f["hover_m"] < 0.1 and 0.0 < f["moving_m"] < 0.3
    assert f["gps_xy_m"] > 0.3  # the receiver's own metre-class error
    (grab,) = f["events"]
    assert grab["mass_after_kg"] == pytest.approx(3.13)
    assert grab["first_within_s"] < 1.0 and grab["mseg_hold_std_kg"] > 0.0
    # a broken job is a result, not an exception
    bad = ob.fly_job({"index": 1, "source": "gps", "controller": "nested-adaptive", "seed": 1, "scenario": "x",
                      "text": "not toml ["})
    assert bad["error"] is not None


def _flight(source, ctrl, seed, hover=0.04, moving=0.05, dip=0.02, first=0.3, std=0.5):
    ev = {"t_s": 18.5, "mass_after_kg": 3.13, "z_dip_mm": -1e3 * dip, "z_dip_est_mm": -1e3 * dip / 2,
          "first_within_s": first, "mhat_max_err_hold_pct": 1.0, "mhat_std_pct": std,
          "mhat_err_pct": 0.1, "mseg_hold_kg": 3.12, "mseg_hold_std_kg": 0.01}
    return {"index": 0, "source": source, "controller": ctrl, "seed": seed, "error": None, "landed_s": 55.0,
            "diverged_at_s": None, "hover_m": hover, "moving_m": moving, "nav_xy_m": 1.9, "nav_z_m": 1.0,
            "gps_xy_m": 1.9, "gps_z_m": 2.7, "events": [ev, copy.deepcopy(ev)], "wall_s": 1.0}


def test_the_targets_and_the_report():
    flights = [_flight(s, "nested-adaptive", k) for s in ob.SOURCES for k in (1, 2)]
    a = ob.aggregate(flights)
    assert a["targets_met"], a["checks"]
    assert a["rtk_to_mocap"]["hover_m"] == pytest.approx(1.0)
    # RTK three times as far off in hover as mocap: missed; a flight that did not land: missed
    flights[2]["hover_m"] = flights[3]["hover_m"] = 0.12
    flights[0]["landed_s"] = None
    a = ob.aggregate(flights)
    missed = [what for what, ok in a["checks"] if not ok]
    assert any("rtk/nested-adaptive against mocap/nested-adaptive, hover_m" in m for m in missed)
    assert any("gps/nested-adaptive: every flight lands" in m for m in missed)
    assert not a["targets_met"]
    text = ob.format_report({"scenario": "demo_outdoor", "seeds": 2, "flights": flights, "wall_s": 3.0,
                             "workers": 2, "aggregate": a})
    assert "| rtk | nested-adaptive | 2/2 | 120 (120) |" in text and "targets: NOT met" in text


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="--seeds"):
        ob.run_outdoor(seeds=0)
    with pytest.raises(ValueError, match="--controllers"):
        ob.run_outdoor(seeds=1, controllers="ours,nope")
