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
