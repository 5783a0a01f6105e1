"""`quadsitl bench robustness` (gcs_tools.bench.robustness) on a tiny grid of a shortened
realistic.toml: the metrics' shapes and values, determinism, a lost run recorded, bad options
refused, the CLI's help."""

import json

import pytest

from fcu.config import ConfigError
from gcs_tools.bench import robustness as rb

# realistic.toml shortened to 4.5 s: the grab at 1.5 s, the release at 3 s.
SHORT = {
    "duration_s": 4.5,
    "metrics.fitness_window_s": [0.5, 4.5],
    "payload": [{"t_s": 1.5, "mass_kg": 3.13, "inertia_kgm2": [0.19, 0.19, 0.37]},
                {"t_s": 3.0, "mass_kg": 2.33, "inertia_kgm2": [0.16, 0.16, 0.32]}],
}


def _strip(summary):
    """The figures without the wall times (which differ from run to run)."""
    return [{k: v for k, v in r.items() if k not in ("wall_s", "index")} for r in summary["runs"]]


@pytest.fixture(scope="module")
def tiny():
    return rb.run_robustness("realistic", "ours", "0,1", "none", workers=2, changes=SHORT, progress=False)


def test_tiny_grid_gives_every_metric(tiny):
    assert tiny["n_runs"] == 2 and tiny["n_diverged"] == 0
    assert tiny["payload_events_s"] == [1.5, 3.0]
    assert [(r["controller"], r["noise"], r["wind"]) for r in tiny["runs"]] == [("nested-adaptive", 0.0, "none"),
                                                                                ("nested-adaptive", 1.0, "none")]
    for r in tiny["runs"]:
        assert r["run"] == "nested-adaptive-lyapunov" and not r["diverged"] and r["error"] is None
        assert r["steps"] == 4500
        assert set(r["fitness_pct"]) == {"p", "q", "r", "phi", "theta", "x", "y", "z", "avg"}
        assert 0.0 < r["fitness_avg_pct"] <= 100.0
        assert set(r["effort"]) == {"u", "tau_p", "tau_q", "tau_r", "tau"}
        assert all(v > 0 for v in r["effort"].values())
        assert 0.0 < r["peak_tilt_deg"] < 30.0
        grab, release = r["events"]
        assert (grab["kind"], grab["mass_after_kg"]) == ("grab", 3.13)
        assert (release["kind"], release["mass_after_kg"]) == ("release", 2.33)
        assert -100.0 < grab["z_dip_mm"] < 0.0 < release["z_dip_mm"] < 100.0  # a sag, then a rise
        for e in (grab, release):
            assert e["settle_s"] is None or 0.0 <= e["settle_s"] < 1.5
            assert abs(e["mhat_err_pct"]) < 10.0 and 0.0 <= e["mhat_std_pct"] < 5.0
    quiet, noisy = tiny["runs"]
    std = [sum(e["mhat_std_pct"] for e in r["events"]) for r in (quiet, noisy)]
    assert std[1] > std[0]  # the noise shows in m_hat
    assert noisy["effort"]["tau"] > quiet["effort"]["tau"]  # and in the torques
    from gcs_tools.files import json_safe

    assert json.loads(json.dumps(json_safe(tiny)))["n_runs"] == 2
    md = rb.format_markdown(tiny)
    assert md.count("| nested-adaptive-lyapunov |") == 2 and "| ×0 | none |" in md and "runs/s" in md


def test_same_seed_same_numbers_serial_or_parallel(tiny):
    again = rb.run_robustness("realistic", "ours", "0,1", "none", workers=1, changes=SHORT, progress=False)
    assert _strip(again) == _strip(tiny)


def test_noise_scale_and_wind_reach_the_scenario():
    from sim.scenario import loads_scenario, scenario_variant

    base = loads_scenario(scenario_variant("realistic"), "realistic")
    sc = loads_scenario(scenario_variant("realistic", **rb.cell_changes(base, 2.0, "none", 7)))
    assert sc.sensors.imu.gyro_noise_density_radps_rthz == pytest.approx(2 * base.sensors.imu.gyro_noise_density_radps_rthz)
    assert sc.sensors.mocap.pos_std_m == pytest.approx(2 * base.sensors.mocap.pos_std_m)
    assert sc.sensors.mocap.latency_s == base.sensors.mocap.latency_s and not sc.sensors.truth
    assert sc.sensors.seed == 7 and sc.wind is None
    sc = loads_scenario(scenario_variant("realistic", **rb.cell_changes(base, 0.0, "moderate", None)))
    assert sc.sensors.imu.accel_random_walk_mps3_rthz == 0.0 and sc.sensors.mocap.att_std_rad == 0.0
    assert sc.wind.turbulence == "moderate" and sc.wind.steady_zup_mps == base.wind.steady_zup_mps


# the practical preset's rate law before issue 20 item 5 (eq. 33's w3_hat from its lower
# bound, K = 60), which absurd Gamma1 and Gamma2 flip within 2 s (the identifier's does not)
FORMER_RATE_LAW = {"fcu.rate.inertia_id.enabled": False, "fcu.initial.w3_kgm2": [0.08, 0.08, 0.16],
                   "fcu.rate.k_per_s": [60.0, 60.0, 60.0]}


def test_lost_and_raising_runs_are_recorded_not_raised():
    short = {**SHORT, "duration_s": 2.0, "metrics.fitness_window_s": [0.5, 2.0],
             "payload": [{"t_s": 1.0, "mass_kg": 3.13, "inertia_kgm2": [0.19, 0.19, 0.37]}]}
    s = rb.run_robustness("realistic", "ours", "0", "none", workers=1, progress=False,
                          changes={**short, "fcu.rate.gamma1": [1e12] * 3, "fcu.rate.gamma2": [1e12] * 3,
                                   **FORMER_RATE_LAW})
    (r,) = s["runs"]
    assert r["diverged"] and r["diverged_at_s"] < 2.0 and r["diverged_reason"] and s["n_diverged"] == 1
    s = rb.run_robustness("realistic", "pd", "0", "none", workers=1, progress=False,
                          changes={**short, "fcu.position.kp_per_s2": [-1.0, 1.0, 1.0]})
    (r,) = s["runs"]
    assert r["diverged"] and "kp_per_s2" in r["error"]
    assert "yes" in rb.table_rows(s)[0][-1]


@pytest.mark.parametrize("kw, message", [
    ({"controllers": "ours,foo"}, "--controllers: unknown controller 'foo'"),
    ({"noise": "0,-1"}, "--noise: the noise scale must be a finite number >= 0, got -1"),
    ({"noise": "0,x"}, "--noise: 'x' is not a number"),
    ({"wind": "calm"}, "--wind: unknown wind 'calm'"),
    ({"controllers": ""}, "--controllers: give at least one value"),
    ({"workers": 0}, "--workers: must be an integer >= 1"),
])
def test_bad_options_are_refused_with_the_option_named(kw, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        rb.run_robustness(**{"scenario": "realistic", "progress": False, **kw})


def test_a_truth_scenario_is_refused():
    with pytest.raises(ConfigError, match="truth"):
        rb.run_robustness("practical", progress=False)


def test_cli_refuses_bad_values_and_documents_the_options(capsys):
    from gcs_tools.cli import build_parser, main

    assert main(["bench", "robustness", "--controllers", "ours,nope", "--no-progress"]) == 2
    assert "--controllers: unknown controller 'nope'" in capsys.readouterr().err
    assert main(["bench", "robustness", "--noise", "-2", "--no-progress"]) == 2
    assert "--noise" in capsys.readouterr().err
    bench = build_parser()._subparsers._group_actions[0].choices["bench"]
    text = bench.format_help()
    assert "robustness" in text
    for opt, default in (("--controllers", "nested-adaptive,px4-cascade,pd"), ("--noise", "0,1,2,4"),
                         ("--wind", "none,light,moderate"), ("--workers", "2"), ("--seed", "scenario's"),
                         ("--markdown", "none"), ("--json", "none"), ("--scenario", "realistic")):
        assert opt in text, opt
        action = next(a for a in bench._actions if opt in a.option_strings)
        assert default in action.help % {"default": action.default}, opt


def test_cli_runs_a_tiny_grid(tmp_path, capsys):
    from gcs_tools.cli import main

    out, md = tmp_path / "r.json", tmp_path / "r.md"
    assert main(["bench", "robustness", "--controllers", "pd", "--noise", "1", "--wind", "light",
                 "--duration", "1.0", "--workers", "1", "--no-progress", "--json", str(out),
                 "--markdown", str(md)]) == 0
    printed = capsys.readouterr().out
    assert "robustness" in printed and "runs/s" in printed and "pd" in printed
    summary = json.loads(out.read_text())
    assert summary["n_runs"] == 1 and summary["duration_s"] == 1.0 and summary["wind"] == ["light"]
    assert "| pd | ×1 | light |" in md.read_text()
