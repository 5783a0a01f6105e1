"""The advertised parameter ranges are ranges the vehicle survives (issue 10.8).

The ranges of fcu.params.PARAMS (the practical preset's) and PRESET_RANGES (the paper
preset's, where they differ) come from `python -m gcs_tools.analysis.param_sweep [--preset paper]`;
these cases fly the practical survival flight (hover, a 1 m step up and north, a +50 %
payload step; its criteria in the module docstring) at both ends of the riskiest parameters'
ranges, check that each preset refuses what breaks the other's vehicle but takes its own
values, and that the ranges follow the declared airframe (fcu.config.scaled_to_vehicle).
"""

import math
import tomllib
from pathlib import Path

import pytest

from fcu.config import ConfigError, flight_config_from_table, paper_preset, practical_preset, preset
from fcu.params import (
    BY_ID,
    PARAMS,
    PRESET_RANGES,
    airframe_factor,
    float32,
    range_of,
    value_of,
    with_param,
)
from gcs_tools.analysis.param_sweep import fly

RISKY = ("QS_THR_KA", "QS_THR_KB", "QS_MASS_GAMMA", "QS_MASS_Q1", "QS_MASS_Q2", "QS_MASS_MIN",
         "QS_MASS_MAX", "QS_POS_KP_Z", "QS_RATE_K_R", "QS_RATE_K_P", "QS_RATE_K_Y")
VEHICLES = Path(__file__).resolve().parents[2] / "fcu" / "vehicles"


def _crazyflie():
    return flight_config_from_table(tomllib.loads((VEHICLES / "crazyflie.toml").read_text())["fcu"])


def _ends():
    cfg = practical_preset()
    for pid in RISKY:
        lo, hi = range_of(BY_ID[pid], cfg)
        yield pytest.param(pid, lo, id=f"{pid}-lo")
        yield pytest.param(pid, hi, id=f"{pid}-hi")


@pytest.mark.parametrize(("pid", "value"), list(_ends()))
def test_the_practical_vehicle_survives_each_end_of_the_range(pid, value):
    # GIVEN the practical preset with one parameter at an end of its advertised range
    cfg = with_param(practical_preset(), BY_ID[pid], float32(value))  # as the wire carries it
    # WHEN it flies the survival flight
    verdict = fly(cfg)
    # THEN it survives
    assert verdict.survives, f"{pid} = {value:g}: {verdict.reasons}"


@pytest.mark.parametrize(("pid", "value"), [("QS_THR_KA", 1e5), ("QS_MASS_Q2", 1e6), ("QS_RATE_K_R", 1e4)])
def test_the_old_range_ends_break_the_vehicle_and_are_refused(pid, value):
    # GIVEN a value the old table accepted (issue 10.8)
    spec, cfg = BY_ID[pid], practical_preset()
    # THEN the new table refuses it
    with pytest.raises(ConfigError, match="out of range"):
        with_param(cfg, spec, value)
    # and the vehicle flown with it (the range check bypassed) does not survive
    assert not fly(with_param(cfg, spec, value, bounds=(-math.inf, math.inf))).survives


@pytest.mark.parametrize("pid", ["QS_MASS_Q2", "QS_RATE_K_R", "QS_RATE_K_P", "QS_RATE_K_Y", "QS_POS_KP_X",
                                 "QS_ANG_K_R", "QS_RATE_G2_Y"])
def test_the_paper_preset_values_are_refused_on_the_practical_vehicle_and_taken_on_the_paper(pid):
    # GIVEN a paper preset value above what the practical vehicle survives
    spec = BY_ID[pid]
    paper_value = value_of(paper_preset(), spec)
    assert paper_value > range_of(spec, practical_preset())[1]
    # THEN the practical preset refuses it, the paper preset takes it
    with pytest.raises(ConfigError, match=pid):
        with_param(practical_preset(), spec, paper_value)
    assert value_of(with_param(paper_preset(), spec, paper_value), spec) == paper_value


def test_the_practical_vehicle_refuses_what_only_the_paper_takes():
    # the two cases of issue 10.8's follow-up: Q2 = 430 and K = 1000 break the practical vehicle
    for pid, value in (("QS_MASS_Q2", 430.0), ("QS_RATE_K_R", 1000.0)):
        with pytest.raises(ConfigError, match="out of range"):
            with_param(practical_preset(), BY_ID[pid], value)
        with_param(paper_preset(), BY_ID[pid], value)


def test_the_paper_preset_survives_the_top_of_its_widest_ranges():
    # the paper survival flight (10 kHz, about 5 s each): the ends the paper table opens most
    cfg = paper_preset()
    for pid in ("QS_MASS_Q2", "QS_RATE_K_R"):
        hi = range_of(BY_ID[pid], cfg)[1]
        verdict = fly(with_param(cfg, BY_ID[pid], float32(hi)))
        assert verdict.survives, f"paper {pid} = {hi:g}: {verdict.reasons}"


def test_preset_ranges_name_known_flight_parameters_and_hold_the_preset_value():
    for name, table in PRESET_RANGES.items():
        cfg = preset(name)
        for pid, (lo, hi) in table.items():
            assert BY_ID[pid].owner == "flight" and lo <= value_of(cfg, BY_ID[pid]) <= hi, (name, pid)


@pytest.mark.parametrize("make", [practical_preset, paper_preset, _crazyflie],
                         ids=["practical", "paper", "crazyflie"])
def test_every_preset_value_lies_inside_its_range(make):
    cfg = make()
    for spec in PARAMS:
        v = value_of(cfg, spec)
        if math.isfinite(v):
            lo, hi = range_of(spec, cfg)
            assert lo <= v <= hi, f"{cfg.preset}: {spec.id} = {v:g} outside [{lo:g}, {hi:g}]"


@pytest.mark.parametrize("name", ["practical", "paper"])
def test_on_the_preset_own_airframe_the_ranges_are_not_scaled(name):
    cfg = preset(name)
    for spec in PARAMS:
        assert airframe_factor(spec, cfg) == 1.0
        assert range_of(spec, cfg) == PRESET_RANGES.get(name, {}).get(spec.id, (spec.lo, spec.hi))


def test_a_crazyflie_takes_its_own_values_and_refuses_twice_its_scaled_bound():
    # GIVEN the practical preset scaled to the Crazyflie (0.03 kg)
    cfg = _crazyflie()
    base = practical_preset()
    for spec in PARAMS:
        lo, hi = range_of(spec, cfg)
        v = value_of(cfg, spec)
        # the mass-scaled ranges are the practical ones times m / m0 (inertia: per axis)
        if spec.scales:
            k = (0.03 / 2.33 if spec.scales == "mass"
                 else cfg.vehicle.inertia_nominal_kgm2[spec.index] / base.vehicle.inertia_nominal_kgm2[spec.index])
            assert (lo, hi) == pytest.approx((spec.lo * k, spec.hi * k), rel=1e-12), spec.id
        if math.isfinite(v):
            # THEN a PARAM_SET of its own current value (as the wire carries it) is taken
            back = with_param(cfg, spec, float32(v))
            assert value_of(back, spec) == pytest.approx(v, rel=1e-6), spec.id
        # and twice the scaled upper bound is refused
        with pytest.raises(ConfigError, match=spec.id):
            with_param(cfg, spec, 2.0 * hi if hi > 0 else 1.0)


def test_the_crazyflie_mass_ranges_refuse_the_full_size_values():
    # the 2.33 kg airframe's ka and gamma would be 78 x the Crazyflie's own: refused
    cfg = _crazyflie()
    for pid in ("QS_THR_KA", "QS_MASS_GAMMA", "QS_MASS_MAX"):
        with pytest.raises(ConfigError, match="out of range"):
            with_param(cfg, BY_ID[pid], value_of(practical_preset(), BY_ID[pid]))
