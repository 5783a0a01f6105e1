"""The campaign SPEC, its samples, one sample's flight and the Parquet store (no Dask here)."""

from __future__ import annotations

import itertools
import textwrap

import numpy as np
import pytest

from gcs_tools.campaign.sample_flight import fly_sample
from gcs_tools.campaign.spec import SpecError, load_spec, loads_spec, sample, variant_text
from gcs_tools.campaign.store import RunStore
from sim.scenario import loads_scenario

BASE = """\
name = "t"
scenario = "practical"
controllers = ["ours", "pd"]
seed = 7
draws = 2
duration_s = 1.5
[vary]
payload_fraction = { grid = [0.2, 0.5] }
motor_tau_s = { grid = [0.01, 0.03, 0.05] }
payload_t_s = { uniform = [0.5, 1.0] }
disturbance_scale = { normal = [1.0, 0.1] }
thrust_to_weight = 2.5
"""


def spec_of(text: str = BASE, **edits):
    return loads_spec(textwrap.dedent(text), "<t>")


def test_the_samples_are_the_grid_times_the_draws_times_the_controllers_paired():
    # GIVEN a SPEC of a 2 x 3 grid, 2 draws and 2 controllers
    spec = spec_of()
    assert spec.n_samples == 2 * 3 * 2 * 2
    samples = [sample(spec, k) for k in range(spec.n_samples)]
    # THEN every grid point appears draws x controllers times, the last axis fastest
    points = [(s.values["payload_fraction"], s.values["motor_tau_s"]) for s in samples]
    assert sorted(set(points)) == sorted(itertools.product([0.2, 0.5], [0.01, 0.03, 0.05]))
    assert points[:4] == [(0.2, 0.01)] * 4 and points[4] == (0.2, 0.03)
    # ... both controllers fly the same draw (a paired comparison), draws differ
    for a, b in zip(samples[::2], samples[1::2], strict=True):
        assert (a.controller, b.controller) == ("nested-adaptive", "pd") and a.values == b.values
    assert samples[0].values["payload_t_s"] != samples[2].values["payload_t_s"]
    # ... and within the distributions' ranges, the fixed value everywhere
    assert all(0.5 <= s.values["payload_t_s"] <= 1.0 and s.values["thrust_to_weight"] == 2.5 for s in samples)


def test_a_sample_is_the_same_whoever_draws_it_and_whenever():
    spec_a, spec_b = spec_of(), spec_of()
    assert [sample(spec_a, k) for k in (17, 3, 0)] == [sample(spec_b, k) for k in (17, 3, 0)]
    assert spec_a.digest == spec_b.digest
    assert spec_of(BASE.replace("seed = 7", "seed = 8")).digest != spec_a.digest
    assert sample(spec_of(BASE.replace("seed = 7", "seed = 8")), 0).values != sample(spec_a, 0).values


def test_the_parameters_change_the_scenario_as_documented():
    # GIVEN practical (2.33 kg; its grab: 3.495 kg, inertia 0.24/0.24/0.48 at t = 4 s)
    spec = spec_of(BASE.replace("duration_s = 1.5", "duration_s = 6.0")
                   .replace("payload_t_s = { uniform = [0.5, 1.0] }", "payload_t_s = 4.0"))
    s = sample(spec, 2 * 3 * 2 * 2 - 1)  # payload_fraction 0.5, motor_tau 0.05
    sc = loads_scenario(variant_text(spec, s))
    # THEN f = 0.5 is the shipped payload exactly, the lag and the thrust limit as asked
    (ev,) = sc.payload
    assert ev.mass_kg == pytest.approx(3.495) and np.allclose(ev.inertia_kgm2, [0.24, 0.24, 0.48])
    assert ev.t_s == 4.0
    assert sc.actuators.motor_tau_s == 0.05
    assert sc.actuators.motor_thrust_max_n == pytest.approx(2.5 * 2.33 * 9.8 / 4)
    k = s.values["disturbance_scale"]
    assert np.allclose(sc.disturbance.schedule[1][1], np.array([0.3, 0.6, 0.15]) * k)
    assert sc.fcu_table["controller"] == "pd"
    # ... and f = 0.2 scales the mass and inertia increments by 0.2 / 0.5
    sc2 = loads_scenario(variant_text(spec, sample(spec, 0)))
    assert sc2.payload[0].mass_kg == pytest.approx(2.33 * 1.2)
    assert np.allclose(sc2.payload[0].inertia_kgm2, [0.16 + 0.08 * 0.4, 0.16 + 0.08 * 0.4, 0.32 + 0.16 * 0.4])


@pytest.mark.parametrize("edit, field", [
    (("payload_fraction = { grid = [0.2, 0.5] }", "payload_fraction = { grid = [0.2, -1.0] }"), "vary.payload_fraction"),
    (("payload_fraction = { grid = [0.2, 0.5] }", "payload_mass = { grid = [0.2] }"), "vary.payload_mass"),
    (("payload_t_s = { uniform = [0.5, 1.0] }", "payload_t_s = { uniform = [1.0, 0.5] }"), "vary.payload_t_s.uniform"),
    (("payload_t_s = { uniform = [0.5, 1.0] }", "payload_t_s = { beta = [1.0, 0.5] }"), "vary.payload_t_s"),
    (("payload_t_s = { uniform = [0.5, 1.0] }", "payload_t_s = 9.0"), "vary.payload_t_s"),  # beyond duration_s
    (('controllers = ["ours", "pd"]', 'controllers = ["ours", "lqr"]'), "controllers"),
    (('controllers = ["ours", "pd"]', 'controllers = []'), "controllers"),
    (('scenario = "practical"', 'scenario = "nosuch.toml"'), "scenario"),
    (("draws = 2", "draws = 0"), "draws"),
    (("seed = 7", "seed = -1"), "seed"),
    (("seed = 7", "seeds = 7"), "seeds"),
    (("thrust_to_weight = 2.5", "thrust_to_weight = 0.9"), "vary.thrust_to_weight"),
    (("thrust_to_weight = 2.5", "noise_scale = 2.0"), "vary.noise_scale"),  # practical flies on truth
    (("thrust_to_weight = 2.5", 'wind = { grid = ["light", "gale"] }'), "vary.wind"),
    (("duration_s = 1.5", "duration_s = 1.5\n[[x]]"), "x"),
    (("name = \"t\"", "name = "), "TOML"),
])
def test_a_bad_spec_is_refused_with_the_field_named(edit, field):
    with pytest.raises(SpecError, match=field.replace(".", r"\.").replace("[", r"\[")):
        spec_of(BASE.replace(*edit))


def test_a_ground_scenario_needs_its_script_and_a_scripted_one_refuses_it(tmp_path):
    ground = BASE.replace('scenario = "practical"', 'scenario = "demo"').split("[vary]")[0]
    with pytest.raises(SpecError, match="'script' is required"):
        spec_of(ground)
    spec = spec_of(ground + 'script = "demo_script.toml"\n')
    assert spec.steps and spec.n_samples == 4
    with pytest.raises(SpecError, match="'script' needs a scenario flown from the ground"):
        spec_of(BASE.split("[vary]")[0] + 'script = "demo_script.toml"\n')


def test_the_shipped_sweep_has_200_samples_over_payload_and_lag():
    spec = load_spec("payload_sweep")
    assert spec.n_samples == 200
    assert [a.name for a in spec.grid_axes] == ["payload_fraction", "motor_tau_s"]


def test_one_sample_flies_and_its_row_has_the_metrics_of_the_run():
    # GIVEN a 1.5 s sample of ours with a grab at 0.5-1.0 s
    spec = spec_of()
    row = fly_sample(spec, 0)
    # THEN it flew to the end, held its reference, m_hat settled, the parameters are in the row
    assert row["status"] == "ok" and row["success"] and row["crashed"] is False, row
    assert row["steps"] == 1500 and row["sim_t_end_s"] == pytest.approx(1.5)
    # the event where the table shows it: the first 1 ms period at or after its scheduled time
    assert row["p_payload_t_s"] - 1e-9 <= row["grab_t_s"] < row["p_payload_t_s"] + 1e-3
    assert row["grab_z_dip_mm"] < 0.0 and row["grab_settle_s"] is not None and row["mhat_settled"]
    assert row["p_payload_fraction"] == 0.2 and row["p_motor_tau_s"] == 0.01
    assert 90.0 < row["fitness_avg_pct"] <= 100.0 and row["peak_tilt_deg"] > 0.0
    # ... and the same sample flown again gives the same row but for where and how long
    again = fly_sample(spec, 0)
    strip = {"wall_s", "worker"}
    assert {k: v for k, v in row.items() if k not in strip} == {k: v for k, v in again.items() if k not in strip}


def test_a_sample_that_raises_is_a_row_not_an_exception(monkeypatch):
    import gcs_tools.inproc_runner as inproc

    def boom(*a, **k):
        raise FloatingPointError("the plant blew up")

    monkeypatch.setattr(inproc, "run_inproc", boom)
    row = fly_sample(spec_of(), 1)
    assert row["status"] == "error" and row["success"] is False
    assert row["error"] == "FloatingPointError: the plant blew up" and row["controller"] == "pd"


def test_a_thrust_limit_that_cannot_carry_the_payload_is_recorded_not_fatal():
    # GIVEN T/W 1.05 empty and a payload of +50 %: the vehicle cannot hold its altitude
    spec = spec_of(BASE.replace("thrust_to_weight = 2.5", "thrust_to_weight = 1.05")
                   .replace("duration_s = 1.5", "duration_s = 3.0"))
    row = fly_sample(spec, 2 * 3 * 2 * 2 - 2)  # ours, payload_fraction 0.5
    assert row["status"] in ("ok", "diverged") and not row["success"], row
    assert row["saturated_s"] is None or row["saturated_s"] > 0.0


def test_the_store_keeps_each_sample_once_and_resumes(tmp_path):
    spec = spec_of()
    store = RunStore(tmp_path, spec)
    rows = [fly_sample(spec, k) for k in (0, 1)]
    assert store.add(rows[0]) and store.add(rows[1])
    assert not store.add(rows[0])  # flown twice (a worker died after it), kept once
    store.flush()
    # WHEN the campaign is opened again (a resume)
    again = RunStore(tmp_path, spec)
    assert again.done() == {0, 1}
    assert not again.add(rows[1])
    table = again.table()
    assert table.column("sample").to_pylist() == [0, 1]
    assert table.column("p_motor_tau_s").to_pylist() == [0.01, 0.01]
    assert not list((tmp_path / "runs").glob(".*.tmp"))
    # ... and another SPEC in the same directory is refused
    with pytest.raises(SpecError, match="another SPEC"):
        RunStore(tmp_path, spec_of(BASE.replace("seed = 7", "seed = 9")))


def test_a_mission_sample_is_flown_by_its_script_and_lands():
    # GIVEN the demo mission (pickup and drop by the gripper) with a heavier payload
    spec = spec_of("""\
name = "m"
scenario = "demo"
script = "demo_script.toml"
controllers = ["ours"]
[vary]
payload_fraction = 0.5
""")
    row = fly_sample(spec, 0)
    # THEN it flew the mission to the end, landed and disarmed; both gripper events are measured
    assert row["status"] == "ok" and row["landed"] is True and row["success"], row
    assert row["grab_t_s"] is not None and row["release_t_s"] > row["grab_t_s"]
    assert row["grab_settle_s"] < 1.0 and row["release_settle_s"] < 1.0 and row["mhat_settled"]
    assert row["grab_z_dip_mm"] < 0.0 < row["release_z_dip_mm"]


def test_seed_sets_the_sensors_and_the_wind_that_is_on():
    spec = spec_of("""\
name = "s"
scenario = "realistic"
controllers = ["ours"]
duration_s = 2.0
[vary]
wind = { grid = ["none", "light"] }
seed = { grid = [5] }
""")
    calm, light = (loads_scenario(variant_text(spec, sample(spec, k))) for k in (0, 1))
    assert calm.wind is None and calm.sensors.seed == 5
    assert light.wind.turbulence == "light" and light.wind.seed == 6 and light.sensors.seed == 5
