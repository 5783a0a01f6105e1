"""Issue 20 item 5: an inertia estimate that means something.

eq. (33)'s w3_hat' = Gamma3 e v banged between its projection bounds on realistic.toml
(still air and truth included): on a real airframe the rate error e is not made by the
inertia but by the attitude target's derivatives predicted from the thrust alone while the
rotors' drag pushes too (the feed-forward nu2_d' off by ~1 rad/s^2, which K e cancels), and
by sensor noise, whose K e^2 only ever pushes w3_hat up. The practical preset's w3_hat now
comes from the inertia identifier (fcu.core.attitude.InertiaIdentifier): a least-squares fit
of I (filtered angular acceleration) = (filtered torque of the motor commands as sent),
run only while a system-identification sweep (fcu.config.Sweep, ArduPilot SYSTEMID's chirp)
excites the axis. Without one it holds; with one it identifies the inertia, before and
after a payload event changes it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fcu.config import ConfigError, Sweep, flight_config_from_table
from fcu.core.attitude import sweep_sample
from gcs_tools.analysis.metrics import INERTIA_TOL, sweep_metrics
from gcs_tools.inproc_runner import run_inproc, scenario_config
from sim.scenario import loads_scenario, scenario_variant

STILL = {"wind.steady_zup_mps": [0.0, 0.0, 0.0], "wind.turbulence": "none"}
# the practical preset before: eq. 33's w3_hat from the lower bound, K = 60
OLD_LAW = {"fcu.rate.inertia_id.enabled": False, "fcu.initial.w3_kgm2": [0.08, 0.08, 0.16],
           "fcu.rate.k_per_s": [60.0, 60.0, 60.0]}
SETTLE_MAX_S = 10.0  # identified within 15 % at most this long after the sweep started


def _fly(name: str, **changes):
    sc = loads_scenario(scenario_variant(name, **changes), f"{name}-test")
    cfg, ref = scenario_config(sc)
    run = run_inproc(sc, cfg, ref)
    assert run.diverged_at_s is None
    return sc, cfg, run.cols


def _at_bound_pct(cfg, c) -> list[float]:
    lo, hi = cfg.rate.inertia_bounds_scale
    nom = cfg.vehicle.inertia_nominal_kgm2
    return [100.0 * float(np.mean((c[f"w3_hat_{a}"] <= lo * nom[i]) | (c[f"w3_hat_{a}"] >= hi * nom[i])))
            for i, a in enumerate("pqr")]


@pytest.mark.parametrize("variant", [
    pytest.param({"sensors.truth": True, **STILL}, id="truth-still-air"),
    pytest.param({"sensors.truth": False, **STILL}, id="sensors-still-air"),
    pytest.param({}, id="as-shipped"),
])
def test_without_excitation_w3_hat_stays_off_its_bounds_and_quiet(variant):
    # GIVEN realistic.toml (the practical preset: drag, a 0.02 s motor lag, one step of delay)
    # WHEN it flies its 12 s, payload events at 4 s and 8 s, with no sweep
    _, cfg, c = _fly("realistic", **variant)
    # THEN no inertia estimate sits at a projection bound more than 1 % of the time (the
    # tracking-error law: 36 to 84 %), and each holds its initial value: nothing to fit
    assert max(_at_bound_pct(cfg, c)) < 1.0
    for i, a in enumerate("pqr"):
        assert np.all(c[f"w3_hat_{a}"] == cfg.initial.w3_kgm2[i])


def test_the_tracking_error_law_bangs_between_its_bounds_on_the_same_flight():
    # GIVEN the same still-air flight on the truth with the former preset's rate law (eq. 33's
    # w3_hat line, Gamma3 = 1000, from the lower bound, K = 60)
    _, cfg, c = _fly("realistic", **{"sensors.truth": True, **STILL, **OLD_LAW})
    # THEN roll and pitch sit at a bound a third of the time or more: what the fix removes
    p, q, _ = _at_bound_pct(cfg, c)
    assert p > 30.0 and q > 30.0


def _sweeps_flight(truth: bool, duration_s: float, still: bool):
    # from half the inertia (the projection's lower bound): the sweeps must find it
    return _fly("sysid", duration_s=duration_s, **{"sensors.truth": truth, **(STILL if still else {}),
                                                   "metrics.fitness_window_s": [2.0, duration_s],
                                                   "fcu.initial.w3_kgm2": [0.08, 0.08, 0.16]})


@pytest.mark.parametrize(("truth", "duration_s", "still"), [
    pytest.param(True, 79.0, True, id="truth-still-air-grab-and-release"),
    pytest.param(False, 53.0, True, id="sensors-still-air-grab"),
    pytest.param(True, 79.0, False, id="truth-turbulence-grab-and-release"),
])
def test_sweeps_identify_the_inertia_before_and_after_a_payload_event(truth, duration_s, still):
    # GIVEN sysid.toml: roll, pitch and yaw sweeps, then the grab (inertia 0.16/0.16/0.32 ->
    # 0.19/0.19/0.37 kg m^2), the sweeps again (and the release, the sweeps again)
    sc, cfg, c = _sweeps_flight(truth, duration_s, still)
    # WHEN each sweep's estimate is read against the truth up to the next payload event
    events = sweep_metrics(c, cfg.excitation)
    assert len(events) == (9 if duration_s > 53.5 else 6)
    # THEN every inertia estimate is within 15 % of the truth at the end of its sweep and
    # stays there, from at most 10 s after the sweep started, before and after each event
    for e in events:
        assert abs(e["err_end_pct"]) < 100.0 * INERTIA_TOL, e
        assert abs(e["err_window_end_pct"]) < 100.0 * INERTIA_TOL, e
        assert e["settle_s"] is not None and e["settle_s"] <= SETTLE_MAX_S, e
    # AND once its axis has been identified, no estimate touches a projection bound again
    t = c["t_s"]
    lo, hi = cfg.rate.inertia_bounds_scale
    for e in events[:3]:
        i = ("roll", "pitch", "yaw").index(e["axis"])
        a, nom = "pqr"[i], cfg.vehicle.inertia_nominal_kgm2[i]
        later = t >= e["t_s"] + e["settle_s"]
        assert np.all((c[f"w3_hat_{a}"][later] > lo * nom) & (c[f"w3_hat_{a}"][later] < hi * nom)), a
    # AND between the last sweep and the grab (no excitation) every estimate holds exactly
    quiet = (t > 18.0 + 8.0 + 0.3) & (t < 27.5)
    for a in "pqr":
        assert np.ptp(c[f"w3_hat_{a}"][quiet]) == 0.0


def test_the_sweep_is_ardupilots_chirp_with_its_derivative():
    # GIVEN ArduPilot SYSTEMID's waveform: two cycles at the start frequency, then an
    # exponential sweep to the stop frequency by the end of the record, in a cosine window
    sw = Sweep(axis="pitch", magnitude_radps=0.5, f_start_hz=0.7, f_stop_hz=2.0, t_fade_in_s=1.0,
               t_record_s=8.0, t_fade_out_s=1.0)
    start = 3.0
    # THEN it is zero before its start and after its record, at full magnitude mid-record
    assert sweep_sample(sw, start, start) == (0.0, 0.0)
    assert sweep_sample(sw, start, start + 8.0 + 1e-3) == (0.0, 0.0)
    peak = max(abs(sweep_sample(sw, start, start + t)[0]) for t in np.arange(2.0, 6.0, 1e-3))
    assert peak == pytest.approx(0.5, abs=1e-4)
    # AND the dwell is ArduPilot's sin(w0 t - w0 T_c), T_c = 2 / f_start, windowed
    t = 0.5
    w0 = 2.0 * math.pi * 0.7
    win = 0.5 - 0.5 * math.cos(math.pi * t / 1.0)
    assert sweep_sample(sw, start, start + t)[0] == pytest.approx(0.5 * win * math.sin(w0 * t - w0 * 2.0 / 0.7),
                                                                   rel=1e-12)
    # AND its derivative is the waveform's, to the finite difference's accuracy, everywhere
    h = 1e-6
    for tt in np.arange(0.05, 8.0, 0.137):
        v, dv = sweep_sample(sw, start, start + tt)
        fd = (sweep_sample(sw, start, start + tt + h)[0] - sweep_sample(sw, start, start + tt - h)[0]) / (2 * h)
        assert dv == pytest.approx(fd, rel=1e-5, abs=1e-6)


@pytest.mark.parametrize(("entry", "message"), [
    ({"axis": "roll"}, "missing field fcu.excitation[0].t_s"),
    ({"t_s": 1.0, "axis": "x"}, "fcu.excitation[0].axis must be one of"),
    ({"t_s": 1.0, "bogus": 1}, "unknown field 'fcu.excitation[0].bogus'"),
    ({"t_s": 1.0, "f_start_hz": 0.1, "t_record_s": 10.0}, "fcu.excitation[0].t_record_s"),
    ({"t_s": -1.0}, "fcu.excitation[0].t_s must be a finite number >= 0"),
])
def test_a_broken_excitation_entry_is_refused_naming_its_field(entry, message):
    # GIVEN a scenario [fcu] table with one bad [[fcu.excitation]] entry
    # WHEN it is read THEN the error names the entry and its field
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        flight_config_from_table({"preset": "practical", "excitation": [entry]})


def test_the_schedule_is_sorted_and_the_paper_preset_has_the_identifier_off():
    cfg = flight_config_from_table({"preset": "practical", "excitation": [
        {"t_s": 9.0, "axis": "pitch"}, {"t_s": 1.0, "axis": "yaw", "magnitude_radps": 0.15}]})
    assert [(e.t_s, e.sweep.axis) for e in cfg.excitation] == [(1.0, "yaw"), (9.0, "pitch")]
    assert cfg.rate.inertia_id.enabled
    paper = flight_config_from_table({"preset": "paper"})
    assert not paper.rate.inertia_id.enabled and paper.excitation == ()


def test_qs_inid_on_switches_between_the_identifier_and_eq33_in_flight():
    from fcu.config import practical_preset
    from fcu.flight import FlightCore
    from fcu.params import BY_ID, with_param

    core = FlightCore(practical_preset())
    g3 = core.rate_law.param_slots("gamma3")  # the kernel's Gamma3 (a view: it follows the law)
    # GIVEN the practical preset: the identifier moves w3_hat, eq. 33's line is off
    assert core.rate_law.inertia_identified and list(g3) == [0.0, 0.0, 0.0]
    # WHEN QS_INID_ON = 0 arrives THEN eq. 33's Gamma3 is back and the identifier is off
    core.apply_config(with_param(core.config, BY_ID["QS_INID_ON"], 0.0))
    assert not core.rate_law.inertia_identified and list(g3) == [1000.0, 1000.0, 1000.0]
    assert core.inertia_id_status() is None
    # AND back on
    core.apply_config(with_param(core.config, BY_ID["QS_INID_ON"], 1.0))
    assert core.rate_law.inertia_identified and list(g3) == [0.0, 0.0, 0.0]
