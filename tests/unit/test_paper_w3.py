"""Issue 12, "also on the paper preset": why w3_hat_p jumps at the payload step.

The outer loop's analytic eta2_d', eta2_d'' go through the acceleration and jerk predicted
from u / m_hat. Wherever m_hat is not the mass (m_hat starts at half the nominal mass; at
the +50 % step it is still the old one) the prediction is off by u (1/m_hat - 1/m), 3-5 m/s^2,
amplified by K_D = 500 into U' and U'': nu2_d' is wrong, v = K e + ... - nu2_d' is wrong and
w3_hat adapts on it (Gamma3 e v). The angle loop's ``target_derivative = "difference"``
differentiates eta2_d itself and follows the real acceleration.
"""

import dataclasses
import functools
import math

import numpy as np
import pytest

import fcu.flight
from fcu.config import AngleGains, paper_preset
from fcu.core.attitude import AngleLoop
from fcu.core.position import AttitudeTarget
from gcs_tools.inproc_runner import run_inproc, scenario_config
from sim.scenario import load_scenario


def _target(t, rate_bias=0.0, acc_bias=0.0):
    e = (0.1 * math.sin(3 * t), -0.05 * math.cos(2 * t), 0.2 * t)
    d = (0.3 * math.cos(3 * t), 0.1 * math.sin(2 * t), 0.2)
    dd = (-0.9 * math.sin(3 * t), 0.2 * math.cos(2 * t), 0.0)
    return AttitudeTarget(e, tuple(x + rate_bias for x in d), tuple(x + acc_bias for x in dd), (0.0, 0.0, 0.0))


def test_difference_mode_follows_eta2_d_not_the_targets_derivatives():
    dt = 1e-4
    gains = AngleGains(k_eta_per_s=(100.0, 100.0, 100.0))
    exact, diff = AngleLoop(gains), AngleLoop(gains, target_derivative="difference")
    eta, nu = (0.02, -0.01, 0.1), (0.01, 0.02, -0.03)
    for k in range(50):
        t = k * dt
        ref = exact.update(eta, nu, _target(t), dt)
        # the target's own derivatives carry a bias (a mispredicted acceleration): ignored
        got = diff.update(eta, nu, _target(t, rate_bias=0.5, acc_bias=20.0), dt)
    assert np.allclose(got[0], ref[0], atol=1e-4)  # nu2_d: eta2_d' to O(dt)
    assert np.allclose(got[1], ref[1], atol=2e-3)  # nu2_d': eta2_d'' to O(dt)


def test_difference_mode_first_calls_use_the_target_and_reset_forgets():
    gains = AngleGains()
    loop = AngleLoop(gains, target_derivative="difference")
    tgt = _target(0.0)
    first = loop.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), tgt, 1e-4)
    assert first == AngleLoop(gains).update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), tgt, 1e-4)
    loop.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), _target(1e-4), 1e-4)
    loop.reset()
    assert loop.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), tgt, 1e-4) == first
    with pytest.raises(ValueError, match="target_derivative"):
        AngleLoop(gains, target_derivative="chain")


def _w3p_peak(monkeypatch, mode: str) -> float:
    """Peak w3_hat_p over the paper preset's first 0.1 s (m_hat from 0.5 m0 to ~0.94 m)."""
    monkeypatch.setattr(fcu.flight, "AngleLoop", functools.partial(AngleLoop, target_derivative=mode))
    sc = dataclasses.replace(load_scenario("sim/scenarios/paper.toml"), duration_s=0.1)
    config, reference = scenario_config(sc)
    assert config.preset == "paper" and config.initial == paper_preset().initial
    run = run_inproc(sc, config, reference)
    assert run.diverged_at_s is None
    return float(run.cols["w3_hat_p"].max())


def test_predicted_acceleration_drives_w3_off_while_m_hat_is_wrong(monkeypatch):
    # true I_p = 0.16. Analytic (u / m_hat): w3_hat_p overshoots to ~0.41 by 0.05 s and
    # then sits near 0.10 until the step; differences: it stays at 0.16-0.17.
    assert _w3p_peak(monkeypatch, "analytic") > 0.35
    assert _w3p_peak(monkeypatch, "difference") < 0.2


def test_the_share_of_the_run_at_a_projection_bound():
    from fcu.config import preset
    from gcs_tools.analysis.paper import _w3_at_bound_pct

    cfg = preset("practical")  # bounds 0.5-2 x (0.16, 0.16, 0.32)
    n = 8
    cols = {"w3_hat_p": np.full(n, 0.16), "w3_hat_q": np.full(n, 0.16), "w3_hat_r": np.full(n, 0.32)}
    cols["w3_hat_p"][:2] = 0.08   # at the lower bound a quarter of the run
    cols["w3_hat_q"][:4] = 0.32   # at the upper bound half of it
    cols["w3_hat_r"][:1] = 0.3201  # near a bound is not at it
    assert _w3_at_bound_pct(cols, cfg) == [25.0, 50.0, 0.0]
