"""Closed-loop runs of the shipped scenarios, in process: stability, convergence, determinism."""

import dataclasses

import numpy as np
import pytest

from gcs_tools.analysis.metrics import fitness_table, settle_time_s
from gcs_tools.analysis.paper import paper_law
from gcs_tools.inproc_runner import run_inproc, scenario_config
from sim.scenario import load_scenario


def _run(name, duration=None, *, tau_m=None, **changes):
    sc = load_scenario(name)
    if duration is not None:
        sc = dataclasses.replace(sc, duration_s=duration, fitness_window_s=(duration / 2, duration))
    if tau_m is not None:
        sc = dataclasses.replace(sc, actuators=dataclasses.replace(sc.actuators, motor_tau_s=tau_m))
    cfg, ref = scenario_config(sc, **changes)
    return sc, run_inproc(sc, cfg, ref)


@pytest.fixture(scope="module")
def practical():
    return _run("practical")


def test_practical_preset_tracks_and_estimates_the_mass(practical):
    sc, r = practical
    assert r.diverged_at_s is None
    fit = fitness_table(r.cols, sc.fitness_window_s)
    assert fit["avg"] >= 99.0
    settle = settle_time_s(r.cols["t_s"], r.cols["mass_est_kg"], r.cols["mass_true_kg"], 4.0)
    assert settle is not None and settle <= 0.5
    assert r.cols["mass_est_kg"][-1] == pytest.approx(3.495, rel=0.02)


def test_runs_are_deterministic(practical):
    sc, r = practical
    _, again = _run("practical")
    for name, col in r.cols.items():
        assert np.array_equal(col, again.cols[name], equal_nan=True), name


@pytest.mark.parametrize("rates", [(1000.0, 250.0), (500.0, 100.0)])
@pytest.mark.parametrize("tau_m", [0.0, 0.008, 0.01, 0.03, 0.05])
def test_practical_preset_holds_across_motor_lags_and_rates(tau_m, rates):
    sc, r = _run("practical", tau_m=tau_m, inner_rate_hz=rates[0], outer_rate_hz=rates[1])
    assert r.diverged_at_s is None
    fit = fitness_table(r.cols, sc.fitness_window_s)
    assert fit["avg"] > 98.5 and min(fit[k] for k in ("p", "q", "r")) > 96.0, fit  # no ringing
    assert np.abs(r.cols["z_m"] - r.cols["z_m_d"]).max() < 0.1


def test_paper_preset_holds_the_first_second():
    # The paper's gains at 10 kHz; a sampled copy at 1 kHz would diverge (DESIGN 3).
    sc, r = _run("paper", 1.0)
    assert r.diverged_at_s is None
    assert np.abs(r.cols["z_m"] - r.cols["z_m_d"]).max() < 0.01
    assert np.abs(r.cols["phi_rad"] - r.cols["phi_rad_d"]).max() < 0.01


def test_paper_gains_diverge_at_1khz():
    sc, r = _run("paper", 0.5, inner_rate_hz=1000.0, outer_rate_hz=1000.0)
    assert r.diverged_at_s is not None or np.abs(r.cols["p_radps"]).max() > 10.0


def test_fixed_mass_pd_shows_the_z_offset_after_the_step(practical):
    sc, r = _run("practical", controller="pd")
    t = r.cols["t_s"]
    late = t > 5.0
    e_pd = np.mean(r.cols["z_m"][late] - r.cols["z_m_d"][late])
    _, ours = practical
    e_ours = np.mean(ours.cols["z_m"][late] - ours.cols["z_m_d"][late])
    # u = -ka e1 + m0 g balances (m0 + dm) g at e1 = -dm g / ka
    assert e_pd == pytest.approx(-(3.495 - 2.33) * 9.8 / 1200.0, rel=0.1)
    assert abs(e_ours) < 0.1 * abs(e_pd)


def test_paper_mass_law_stays_biased(practical):
    sc = load_scenario("practical")
    cfg, ref = scenario_config(sc)
    r = run_inproc(sc, paper_law(cfg), ref)
    assert r.diverged_at_s is None
    assert abs(r.cols["mass_est_kg"][-1] - 3.495) > 0.05 * 3.495
