import re
import subprocess
import sys
from pathlib import Path

import pytest

from fcu.config import ConfigError, flight_config_from_table
from gcs_tools.inproc_runner import scenario_config
from sim.scenario import ScenarioError, load_scenario, loads_scenario, scenario_variant

PAPER = Path(__file__).resolve().parents[2] / "sim" / "scenarios" / "paper.toml"


def test_shipped_scenarios_load():
    paper, practical = load_scenario("paper"), load_scenario("practical")
    assert paper.mass_kg == 2.33 and paper.payload[0].mass_kg == pytest.approx(1.5 * 2.33)
    assert paper.duration_s == 6.0 and paper.actuators.kind == "ideal"
    assert practical.actuators.kind == "quad_x" and practical.actuators.motor_tau_s == 0.02
    t_w = 4 * practical.actuators.motor_thrust_max_n / (practical.mass_kg * practical.gravity_mps2)
    assert t_w == pytest.approx(2.5, rel=1e-3)
    cfg, _ = scenario_config(practical)
    assert (cfg.inner_rate_hz, cfg.outer_rate_hz, cfg.delay_steps) == (1000.0, 250.0, 1)
    cfg, _ = scenario_config(paper)
    assert (cfg.inner_rate_hz, cfg.outer_rate_hz, cfg.delay_steps) == (10000.0, 10000.0, 0)


@pytest.mark.parametrize("old,new,field", [
    ('mass_kg = 2.33', 'mass_kg = -2.33', "vehicle.mass_kg"),
    ('mass_kg = 2.33', 'mass_kg = "heavy"', "vehicle.mass_kg"),
    ('inertia_kgm2 = [0.16, 0.16, 0.32]', 'inertia_kgm2 = [0.16, 0.16]', "vehicle.inertia_kgm2"),
    ('kind = "ideal"', 'kind = "magic"', "actuators.kind"),
    ('kind = "ideal"', 'kind = "quad_x"', "actuators.motor_thrust_max_n"),
    ('duration_s = 6.0', 'duration_s = 0', "duration_s"),
    ('t_s = 4.0\nmass_kg', 'mass_kg', "payload[0].t_s"),
    ('zeta = "eq37"', 'zeta = "eq38"', "disturbance.zeta"),
    ('physics_dt_s = 2e-5', 'physics_dt_s = 2e-5\nwarp = 9', "sim.warp"),
    ('fitness_window_s = [2.0, 6.0]', 'fitness_window_s = [2.0, 60.0]', "metrics.fitness_window_s"),
])
def test_broken_scenario_names_the_field(old, new, field):
    text = PAPER.read_text()
    assert old in text
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
        loads_scenario(text.replace(old, new, 1), "broken.toml")


def test_not_toml_and_missing_file():
    with pytest.raises(ScenarioError, match="not valid TOML"):
        loads_scenario("name = [", "x.toml")
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario("/nonexistent/scenario.toml")


@pytest.mark.parametrize("table,field", [
    ({"preset": "fast"}, "unknown preset"),
    ({"rate": {"k_per_s": [1.0, 2.0]}}, "fcu.rate.k_per_s"),
    ({"rate": {"k_pers": [1.0, 2.0, 3.0]}}, "fcu.rate.k_pers"),
    ({"inner_rate_hz": 1000.0, "outer_rate_hz": 400.0}, "whole multiple"),
    ({"thrust": {"mass_law": "magic"}}, "thrust.mass_law"),
    ({"rate": {"gamma1": [-1.0, 1.0, 1.0]}}, "rate.gamma1"),
])
def test_broken_fcu_table_names_the_field(table, field):
    with pytest.raises(ConfigError, match=field):
        flight_config_from_table(table)


def test_cli_reports_a_broken_scenario_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER.read_text().replace("mass_kg = 2.33", "mass_kg = -1", 1))
    proc = subprocess.run([sys.executable, "-m", "gcs_tools.cli", "paper", "--scenario", str(bad),
                           "--no-progress", "--no-plots"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "vehicle.mass_kg" in proc.stderr and "Traceback" not in proc.stderr


def test_a_variant_applies_dotted_changes_and_loads_back():
    # GIVEN the practical scenario, shortened, coarser physics and another inner rate

    text = scenario_variant("practical", duration_s=5.0, **{
        "metrics.fitness_window_s": [0.0, 5.0], "sim.physics_dt_s": 1e-3, "fcu.inner_rate_hz": 500.0})
    # THEN it is TOML of the same scenario with exactly those fields changed
    s, base = loads_scenario(text), load_scenario("practical")
    assert (s.duration_s, s.fitness_window_s, s.physics_dt_s) == (5.0, (0.0, 5.0), 1e-3)
    assert s.fcu_table == {**base.fcu_table, "inner_rate_hz": 500.0}
    assert (s.mass_kg, s.payload, s.disturbance, s.actuators) == (base.mass_kg, base.payload, base.disturbance,
                                                                  base.actuators)


def test_a_variant_replaces_an_array_of_tables():

    text = scenario_variant("practical", payload=[{"t_s": 1.0, "mass_kg": 6.291, "inertia_kgm2": [0.4, 0.4, 0.8]}])
    (event,) = loads_scenario(text).payload
    assert (event.t_s, event.mass_kg) == (1.0, 6.291)


@pytest.mark.parametrize("changes, field", [
    ({"duration_s": 1.0}, "metrics.fitness_window_s"),  # the window no longer fits
    ({"sim.physics_dt_s": -1e-3}, "sim.physics_dt_s"),
    ({"vehicle.mass_kilograms": 2.0}, "vehicle.mass_kilograms"),
    ({"duration_s.x": 1.0}, "duration_s"),
])
def test_a_bad_variant_is_refused_naming_the_field(changes, field):

    with pytest.raises(ScenarioError, match=re.escape(repr(field))):
        scenario_variant("practical", **changes)
