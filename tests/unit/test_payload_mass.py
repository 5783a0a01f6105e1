"""The mass since the last payload event (fcu/core/payload_mass.py) on synthetic measurements:
a true mass seen through a first-order correlated vertical force, as light turbulence gives;
its 2-sigma interval's coverage, its std against the bound, the segments."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fcu.core.payload_mass import BLOCK_S, GUARD_S, PayloadMass, mean_variance_factor

G = 9.8


def feed(pm: PayloadMass, t0: float, seconds: float, mass: float, rng, sigma_rel: float, tau_s: float,
         state: list | None = None):
    """Blocks of (T c + D, z'' + g) for ``mass``: the specific force g, the force the mass's
    weight times (1 + an OU process of std sigma_rel, correlation tau_s)."""
    a = math.exp(-BLOCK_S / tau_s)
    d = state[0] if state else rng.normal(0.0, sigma_rel)
    t = t0
    for _ in range(round(seconds / BLOCK_S)):
        d = a * d + math.sqrt(1.0 - a * a) * sigma_rel * rng.normal()
        t += BLOCK_S
        pm.add(t, mass * G * (1.0 + d), G)
    if state is not None:
        state[:] = [d]
    return t


def test_mean_variance_factor_has_its_limits():
    assert mean_variance_factor(1e-9) == 1.0
    assert mean_variance_factor(0.01) == pytest.approx(1.0, abs=0.01)
    assert mean_variance_factor(100.0) == pytest.approx(2.0 / 100.0, rel=0.02)  # -> 2 tau / T


def test_the_interval_covers_the_true_mass_as_often_as_it_says():
    # GIVEN 300 flights of 4 s at one mass, then a gripper event and 3 s at another, through a
    # force of 6 % of the weight correlated over 0.6 s (light turbulence's order)
    rng = np.random.default_rng(7)
    hits = {1.0: 0, 2.0: 0, 3.0: 0}
    ratio = []
    n = 300
    for _ in range(n):
        pm = PayloadMass()
        st = [rng.normal(0.0, 0.06)]
        t = feed(pm, 0.0, 4.0, 2.33, rng, 0.06, 0.6, st)
        pm.event(t)
        t_ev = t
        for check in (1.0, 2.0, 3.0):
            t = feed(pm, t, t_ev + check - t, 3.13, rng, 0.06, 0.6, st)
            e = pm.estimate()
            hits[check] += abs(e.mass_kg - 3.13) <= 2.0 * e.std_kg
        window = 3.0 - GUARD_S
        bound = 0.06 * 3.13 * math.sqrt(2.0 * 0.6 / window)
        ratio.append(e.std_kg / bound)
    # THEN the 2-sigma interval holds the truth 90-98 % of the time at 1, 2 and 3 s
    for check, k in hits.items():
        assert 0.90 <= k / n <= 0.98, (check, k / n)
    # ... and its sigma at 3 s is within 1.5x of sigma_F / (m g) sqrt(2 tau / T)
    assert 1 / 1.5 <= np.median(ratio) <= 1.5


def test_the_statistics_are_measured_from_the_flight():
    # GIVEN 30 s at one mass through a 4 % force correlated over 1.2 s
    rng = np.random.default_rng(3)
    pm = PayloadMass()
    feed(pm, 0.0, 30.0, 2.33, rng, 0.04, 1.2)
    e = pm.estimate()
    # THEN its estimate of the force's spread and correlation time is near them
    assert e.disturbance_std_rel == pytest.approx(0.04, rel=0.3)
    assert e.disturbance_tau_s == pytest.approx(1.2, rel=0.5)
    assert e.mass_kg == pytest.approx(2.33, rel=0.02)


def test_a_step_in_mass_is_found_without_being_told_and_dated():
    # GIVEN still air (0.3 % of noise) and a mass that steps +34 % at t = 4 s, no gripper
    rng = np.random.default_rng(1)
    pm = PayloadMass()
    st = [0.0]
    t = feed(pm, 0.0, 4.0, 2.33, rng, 0.003, 0.2, st)
    before = pm.estimate()
    feed(pm, t, 2.0, 3.13, rng, 0.003, 0.2, st)
    e = pm.estimate()
    # THEN a new segment started (detected), dated within a block or two of the step, and
    # its mean is the new mass only: the old one's blocks stay out of it
    assert before.events == 0 and e.events == 1 and e.detected
    assert e.event_t_s == pytest.approx(4.0, abs=2 * BLOCK_S)
    assert e.mass_kg == pytest.approx(3.13, rel=0.003)


def test_a_gripper_event_starts_a_segment_and_its_first_guard_is_left_out():
    # GIVEN a mass, then a gripper event
    rng = np.random.default_rng(2)
    pm = PayloadMass()
    t = feed(pm, 0.0, 3.0, 2.33, rng, 0.003, 0.2)
    pm.event(t)
    # WHEN the motors' response fills the first GUARD_S with nonsense
    for k in range(round(GUARD_S / BLOCK_S) - 1):
        pm.add(t + (k + 1) * BLOCK_S, 50.0, G)
    # THEN there is no estimate yet, and then the new mass's
    assert math.isnan(pm.estimate().mass_kg) and pm.estimate().events == 1 and not pm.estimate().detected
    feed(pm, t + GUARD_S, 1.0, 3.13, rng, 0.003, 0.2)
    assert pm.estimate().mass_kg == pytest.approx(3.13, rel=0.003)


def test_free_fall_and_non_finite_blocks_are_left_out():
    pm = PayloadMass()
    rng = np.random.default_rng(4)
    t = feed(pm, 0.0, 2.0, 2.33, rng, 0.003, 0.2)
    before = pm.estimate().mass_kg
    pm.add(t + BLOCK_S, 1.0, 0.5)  # almost no specific force: a ratio that means nothing
    pm.add(t + 2 * BLOCK_S, math.nan, G)
    assert pm.estimate().mass_kg == before
