"""One set of metrics (gcs_tools.analysis.metrics, README "Metrics"): for the same flight the demo
summary, `quadsitl paper`'s summary, the robustness bench and a campaign row give the same
settling time, dip, mean error and spread of m_hat as a hand computation of the README's
definitions; and those definitions' edges on made-up tables."""

from __future__ import annotations

import numpy as np
import pytest

from fcu.script import FlightRecord
from gcs_tools.analysis.demo import summarise_flight
from gcs_tools.analysis.metrics import (
    judged_until_s,
    payload_event_metrics,
    payload_events,
    settle_time_s,
)
from gcs_tools.analysis.paper import summarise
from gcs_tools.bench.robustness import run_cell
from gcs_tools.campaign.sample_flight import row_metrics
from gcs_tools.inproc_runner import run_inproc, scenario_config
from sim.scenario import loads_scenario, scenario_variant

# practical shortened to 4 s: a grab at 1 s, a release at 2.5 s (as test_paper_events)
TEXT = scenario_variant("practical", duration_s=4.0, **{
    "metrics.fitness_window_s": [0.0, 4.0],
    "payload": [{"t_s": 1.0, "mass_kg": 3.495, "inertia_kgm2": [0.24, 0.24, 0.48]},
                {"t_s": 2.5, "mass_kg": 2.33, "inertia_kgm2": [0.16, 0.16, 0.32]}]})
KEYS = ("settle_s", "z_dip_mm", "mhat_err_pct", "mhat_std_pct")


def _by_hand(cols) -> list[dict]:
    """The README's definitions, written out sample by sample with no gcs_tools code."""
    t, m, mh = cols["t_s"], cols["mass_true_kg"], cols["mass_est_kg"]
    ez = cols["z_m"] - cols["z_m_d"]  # on the truth: no estimator origin
    starts = [k for k in range(1, len(t)) if m[k] != m[k - 1]]
    out = []
    for n, k0 in enumerate(starts):
        k1 = starts[n + 1] if n + 1 < len(starts) else len(t)
        te, grab = t[k0], m[k0] > m[k0 - 1]
        # settling: back from the segment's last sample while within 2 %
        within = [abs(mh[k] - m[k]) <= 0.02 * abs(m[k]) for k in range(k0, k1)]
        settle = None
        if within[-1]:
            k = len(within) - 1
            while k > 0 and within[k - 1]:
                k -= 1
            settle = t[k0 + k] - te
        # dip: the extreme of z - z_d over [t_e, t_e + 1 s) against its mean over [t_e - 0.5 s, t_e)
        pre = [ez[k] for k in range(len(t)) if te - 0.5 <= t[k] < te]
        win = [ez[k] for k in range(k0, k1) if t[k] < te + 1.0]
        dip = ((min(win) if grab else max(win)) - sum(pre) / len(pre)) * 1e3
        # m_hat's mean error and spread over [t_e + 1 s, the next event)
        rel = [mh[k] / m[k0] - 1.0 for k in range(k0, k1) if t[k] >= te + 1.0]
        mean = sum(rel) / len(rel)
        std = (sum((r - mean) ** 2 for r in rel) / len(rel)) ** 0.5
        out.append({"t_s": te, "kind": "grab" if grab else "release", "settle_s": settle, "z_dip_mm": dip,
                    "mhat_err_pct": 100 * mean, "mhat_std_pct": 100 * std})
    return out


@pytest.fixture(scope="module")
def flown():
    sc = loads_scenario(TEXT)
    cfg, ref = scenario_config(sc)
    return sc, run_inproc(sc, cfg, ref)


def test_the_demo_the_paper_the_bench_and_a_campaign_row_agree_with_the_definitions(flown):
    # GIVEN one flight with a grab and a release, and the README's definitions by hand
    sc, run = flown
    hand = _by_hand(run.cols)
    assert [(e["kind"], e["t_s"]) for e in hand] == [("grab", 1.0), ("release", 2.5)]
    assert all(e["settle_s"] is not None for e in hand)
    assert hand[0]["z_dip_mm"] < 0.0 < hand[1]["z_dip_mm"]
    # WHEN each tool summarises it (the bench flies the same scenario text itself)
    demo = summarise_flight(run.cols, FlightRecord())["payload_events"]
    paper = summarise(run, sc)["payload_events"]
    bench = run_cell({"index": 0, "controller": "ours", "noise": 1.0, "wind": "none", "text": TEXT,
                      "source": "practical"})["events"]
    row = row_metrics(run.cols, sc.fitness_window_s, run.dt_s)
    campaign = [{key: row[f"{kind}_{key}"] for key in ("t_s", *KEYS)} for kind in ("grab", "release")]
    # THEN every one gives the hand computation's figures, event by event
    for name, events in (("demo", demo), ("paper", paper), ("bench", bench), ("campaign", campaign)):
        assert len(events) == 2, name
        for got, want in zip(events, hand, strict=True):
            assert got["t_s"] == want["t_s"], name
            for key in KEYS:
                assert got[key] == pytest.approx(want[key], rel=1e-9, abs=1e-12), (name, key, got[key], want[key])
    assert row["mhat_settled"]


def _table(t_s, m_true, m_hat, z=None):
    z = np.zeros_like(t_s) if z is None else z
    return {"t_s": t_s, "mass_true_kg": m_true, "mass_est_kg": m_hat, "z_m": z, "z_m_d": np.zeros_like(t_s)}


def test_settling_is_the_last_entry_into_the_band_and_none_if_the_run_ends_outside():
    t = np.arange(0.0, 3.0, 0.01)
    true = np.full_like(t, 3.0)
    # GIVEN m_hat inside 2 % from 0.5 s, out again at 1.2-1.3 s, back in to the end
    est = np.where(t < 0.5, 2.0, 3.0)
    est[(t >= 1.2) & (t < 1.3)] = 3.1
    assert settle_time_s(t, est, true, 0.0) == pytest.approx(1.3)
    # ... never outside: 0; outside at the end: None (not settled, whatever came before)
    assert settle_time_s(t, np.full_like(t, 3.05), true, 0.0) == 0.0
    est[-1] = 3.1
    assert settle_time_s(t, est, true, 0.0) is None


def test_events_come_from_the_truth_and_a_landed_flight_is_judged_to_before_its_touchdown():
    t = np.arange(0.0, 20.0, 0.001)
    m_true = np.where(t < 5.0, 2.0, np.where(t < 12.0, 3.0, 2.0))
    # GIVEN m_hat that follows the mass in 0.2 s and drifts off in the last 1.5 s (on the ground)
    m_hat = np.where(t < 5.2, 2.0, np.where(t < 12.2, 3.0, 2.0))
    m_hat[t >= 18.5] = 1.5
    cols = _table(t, m_true, m_hat)
    # WHEN the flight ran to its end: the release's segment ends outside the band
    grab, release = payload_event_metrics(cols)
    assert (grab.kind, grab.t_s, grab.mass_before_kg, grab.mass_after_kg) == ("grab", 5.0, 2.0, 3.0)
    assert grab.settle_s == pytest.approx(0.2) and release.settle_s is None
    # ... but it landed and disarmed at 20 s: judged to TOUCHDOWN_GUARD_S before, it settled
    end_s = judged_until_s(20.0)
    assert end_s == pytest.approx(18.0)
    _, release = payload_event_metrics(cols, end_s)
    assert release.settle_s == pytest.approx(0.2)
    # ... and an event after the end judged is left out
    assert len(payload_events(cols, 11.0)) == 1
