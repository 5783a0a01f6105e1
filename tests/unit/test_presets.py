"""Presets scaled to the declared airframe (fcu.config.scaled_to_vehicle)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from fcu.config import VehicleModel, flight_config_from_table, preset, scaled_to_vehicle

VEHICLES = Path(__file__).resolve().parents[2] / "fcu" / "vehicles"


def _fcu_table(name: str) -> dict:
    return tomllib.loads((VEHICLES / name).read_text())["fcu"]


@pytest.mark.parametrize("name", ["paper", "practical"])
def test_the_preset_own_vehicle_is_the_identity_bit_for_bit(name):
    # GIVEN a preset and its own vehicle, WHEN scaled to it, THEN nothing changes (repr: bits)
    cfg = preset(name)
    assert repr(scaled_to_vehicle(cfg, cfg.vehicle)) == repr(cfg)
    assert repr(flight_config_from_table({"preset": name, "vehicle": {"mass_nominal_kg": 2.33}})) == repr(
        flight_config_from_table({"preset": name}))


def test_the_generic_vehicle_toml_gives_the_unscaled_preset():
    table = _fcu_table("generic_quad_x.toml")
    cfg = flight_config_from_table(table)
    base = preset("practical")
    assert repr(cfg.thrust) == repr(base.thrust)
    assert repr(cfg.rate) == repr(base.rate)
    assert repr(cfg.initial) == repr(base.initial)


def test_the_crazyflie_toml_scales_gains_bounds_and_the_initial_mass():
    cfg = flight_config_from_table(_fcu_table("crazyflie.toml"))
    base = preset("practical")
    km = 0.03 / 2.33
    assert cfg.initial.mass_kg == pytest.approx(0.03, rel=1e-12)
    assert cfg.thrust.mass_bounds_kg == pytest.approx((0.25 * 0.03, 3.0 * 0.03), rel=1e-12)
    assert cfg.thrust.ka_n_per_m == pytest.approx(base.thrust.ka_n_per_m * km, rel=1e-12)
    assert cfg.thrust.kb_ns_per_m == pytest.approx(base.thrust.kb_ns_per_m * km, rel=1e-12)
    assert cfg.thrust.gamma == pytest.approx(base.thrust.gamma * km, rel=1e-12)
    assert cfg.initial.w3_kgm2 == pytest.approx((1.43e-5, 1.43e-5, 2.89e-5), rel=1e-12)  # the nominal inertia
    assert cfg.rate.gamma3[2] == pytest.approx(base.rate.gamma3[2] * 2.89e-5 / 0.32, rel=1e-12)
    # per unit mass or inertia: unchanged
    assert cfg.position == base.position and cfg.rate.k_per_s == base.rate.k_per_s
    assert cfg.vehicle.motor_thrust_max_n == 0.14375  # as declared


def test_an_undeclared_thrust_limit_scales_with_the_mass():
    cfg = flight_config_from_table({"preset": "practical", "vehicle": {"mass_nominal_kg": 1.165}})
    assert cfg.vehicle.motor_thrust_max_n == pytest.approx(0.5 * preset("practical").vehicle.motor_thrust_max_n)
    assert cfg.initial.mass_kg == pytest.approx(1.165)


def test_the_scaled_loop_keeps_its_poles():
    # ka/m and kb/m, hence A_m and the Lyapunov P_m, are those of the preset
    from fcu.core.thrust import lyapunov_p

    base = preset("practical")
    cfg = scaled_to_vehicle(base, VehicleModel(mass_nominal_kg=0.5, inertia_nominal_kgm2=(0.01, 0.01, 0.02)))
    p0 = lyapunov_p(base.thrust.ka_n_per_m, base.thrust.kb_ns_per_m, 2.33, base.thrust.q_diag)
    p1 = lyapunov_p(cfg.thrust.ka_n_per_m, cfg.thrust.kb_ns_per_m, 0.5, cfg.thrust.q_diag)
    assert p1 == pytest.approx(p0, rel=1e-9)
