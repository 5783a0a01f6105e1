import csv
import json
import subprocess
import sys

from gcs_tools.inproc import COLUMNS

REQUIRED = ["t_s", "x_m", "y_m", "z_m", "phi_rad", "theta_rad", "psi_rad", "p_radps", "q_radps",
            "r_radps"]
REQUIRED += [c + "_d" for c in REQUIRED[1:]]
REQUIRED += ["u_n", "tau_p_nm", "tau_q_nm", "tau_r_nm", "mass_est_kg", "mass_true_kg"]
REQUIRED += [f"w{i}_hat_{a}" for i in (1, 2, 3) for a in "pqr"]


def test_paper_command_writes_summary_csvs_and_figures(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "gcs_tools.cli", "paper", "--preset", "practical", "--duration", "0.5",
         "--controllers", "ours,pd", "--out", str(out), "--no-progress"],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Table 2" in proc.stdout and "Table 3" in proc.stdout and "paper:ours" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "practical" and summary["preset"] == "practical"
    runs = {r["run"]: r for r in summary["runs"]}
    assert set(runs) == {"ours-lyapunov", "ours-paper", "pd"}
    for r in runs.values():
        assert set(r["fitness_pct"]) == {"p", "q", "r", "phi", "theta", "x", "y", "z", "avg"}
        assert set(r["effort"]) == {"u", "tau_p", "tau_q", "tau_r"}
        assert {"controller", "mass_law", "mass_settle_s", "wall_s", "steps"} <= set(r)
        assert r["steps"] == 500
    with (out / "ours-lyapunov.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0][: len(COLUMNS)] == list(COLUMNS)
    assert set(REQUIRED) <= set(rows[0])
    assert len(rows) == 502  # header + t = 0 .. 0.5 s
    for fig in ("fig02_rates.png", "fig07_path3d.png", "fig08_mass.png", "fig11_w3_hat.png"):
        assert (out / fig).stat().st_size > 10_000


def _options(parser):
    """(subcommand, action) for every option of every subcommand, but the shared Zenoh group."""
    import argparse

    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        for group in p._action_groups:
            if group.title == "zenoh":
                continue
            for a in group._group_actions:
                if not isinstance(a, argparse._HelpAction):
                    yield name, a


def test_every_option_says_what_it_is_and_its_default():
    from gcs_tools.cli import build_parser

    missing = [(cmd, a.dest) for cmd, a in _options(build_parser())
               if not a.help or not ("default" in a.help or "required" in a.help or not a.option_strings)]
    assert missing == []


def test_demo_in_process_runs_the_in_process_demo(tmp_path, monkeypatch):
    # GIVEN the in-process demo replaced by a stand-in that records its output directory
    import gcs_tools.demo_inproc
    from gcs_tools.cli import main

    seen = []
    monkeypatch.setattr(gcs_tools.demo_inproc, "run_demo_inprocess", lambda out: seen.append(out) or 7)
    # WHEN `quadsitl demo --in-process --out DIR` runs THEN it is called with DIR, its code returned
    assert main(["demo", "--in-process", "--out", str(tmp_path / "d")]) == 7
    assert seen == [tmp_path / "d"]


def test_the_fcu_takes_stats_json_and_script(tmp_path, monkeypatch):
    # GIVEN the service replaced by a stand-in that keeps its options
    import fcu.service
    from gcs_tools.cli import main

    seen = {}

    async def fake_service(core, reference, opts, **kw):
        seen["opts"] = opts
        return 0

    monkeypatch.setattr(fcu.service, "run_service", fake_service)
    stats, script = str(tmp_path / "s.json"), str(tmp_path / "script.toml")
    # WHEN the fcu starts with --stats-json and --script THEN the service is given both
    assert main(["fcu", "--scenario", "demo", "--no-zenoh", "--gcs-bind", "udp:127.0.0.1:0",
                 "--stats-json", stats, "--script", script]) == 0
    assert (seen["opts"].stats_json, seen["opts"].script_path) == (stats, script)
    # and a script without a vehicle flown from the ground is refused before anything starts
    seen.clear()
    assert main(["fcu", "--scenario", "practical", "--no-zenoh", "--no-gcs", "--script", script]) == 2
    assert seen == {}
