"""The demo's flight.csv from the two logs' text (gcs_tools.analysis.demo.write_flight_csv): the same
bytes as the numbers parsed and written again, and a clear error for logs that do not pair."""

from __future__ import annotations

import numpy as np
import pytest

from contract.csvlog import write_rows
from fcu.flight import FCU_COLUMNS
from gcs_tools.analysis.demo import join_logs, write_flight_csv
from gcs_tools.inproc_runner import COLUMNS
from sim.simulation import SIM_COLUMNS


def _logs(tmp_path, n=200, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    sim = rng.normal(size=(n, len(SIM_COLUMNS))) * 10.0 ** rng.integers(-300, 300, size=(n, len(SIM_COLUMNS)))
    fcu = rng.normal(size=(n, len(FCU_COLUMNS)))
    sim[:, 0] = fcu[:, 0] = t
    sim[5, 3], sim[6, 4], fcu[7, 2], fcu[8, 5] = np.nan, -0.0, np.inf, 1e-320  # the reprs' odd cases
    fcu[:, FCU_COLUMNS.index("saturated")] = 1.0  # a held value
    # the sim logged two periods the fcu never answered, the fcu one the sim had not logged
    sim_rows = np.vstack([sim, [[0.5, *sim[0, 1:]], [0.6, *sim[1, 1:]]]])
    fcu_rows = np.vstack([[[-1.0, *fcu[0, 1:]]], fcu])
    write_rows(str(tmp_path / "sim_log.csv"), SIM_COLUMNS, [tuple(r) for r in sim_rows.tolist()])
    write_rows(str(tmp_path / "fcu_log.csv"), FCU_COLUMNS, [tuple(r) for r in fcu_rows.tolist()])


def test_flight_csv_from_the_logs_text_is_the_csv_of_their_numbers(tmp_path):
    _logs(tmp_path)
    write_flight_csv(tmp_path)
    cols = join_logs(tmp_path)
    assert len(cols["t_s"]) == 200
    write_rows(str(tmp_path / "expected.csv"), COLUMNS, np.column_stack([cols[c] for c in COLUMNS]))
    assert (tmp_path / "flight.csv").read_bytes() == (tmp_path / "expected.csv").read_bytes()


def test_logs_that_do_not_pair_are_refused(tmp_path):
    _logs(tmp_path)
    (tmp_path / "fcu_log.csv").write_text("t_s,x\n0.0,1.0\n")
    with pytest.raises(ValueError, match="not an fcu log"):
        write_flight_csv(tmp_path)
    _logs(tmp_path)
    lines = (tmp_path / "sim_log.csv").read_text().splitlines()
    lines[10] = lines[10] + ",1.0"  # a row one field too long
    (tmp_path / "sim_log.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match="fields"):
        write_flight_csv(tmp_path)
