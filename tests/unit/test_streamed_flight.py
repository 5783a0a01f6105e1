"""demo --in-process writes flight.csv in a forked child from the rows as the flight makes
them (gcs_tools.analysis.demo_inproc.StreamedFlight): the same bytes as writing the joined columns.

GIVEN a short in-process flight whose rows are handed out in chunks as they accumulate
WHEN the child writes them and the run's columns are written the ordinary way
THEN the two files are byte for byte the same.
"""

import numpy as np

from contract.csvlog import write_rows
from fcu.autopilot import Autopilot
from fcu.flight import FlightCore
from gcs_tools import inproc_runner as inproc
from gcs_tools.analysis.demo_inproc import StreamedFlight
from gcs_tools.inproc_runner import COLUMNS, _fly, scenario_config
from sim.scenario import loads_scenario, scenario_variant
from sim.simulation import Simulation


def test_streamed_csv_is_the_joined_columns_csv(tmp_path, monkeypatch):
    monkeypatch.setattr(inproc, "ROWS_CHUNK", 300)  # several chunks and a remainder
    scenario = loads_scenario(scenario_variant("practical", duration_s=1.0,
                                               **{"metrics.fitness_window_s": [0.0, 1.0]}), "practical")
    config, reference = scenario_config(scenario)
    sim = Simulation(scenario, config.inner_period_us)
    child = StreamedFlight.start(tmp_path, plots=False)
    assert child is not None
    run = _fly(sim, Autopilot(FlightCore(config), reference), config, scenario.name, quantise=True,
               rows_out=child.rows)
    assert child.wait() == 0
    write_rows(str(tmp_path / "joined.csv"), COLUMNS, np.column_stack([run.cols[c] for c in COLUMNS]))
    streamed = (tmp_path / "flight.csv").read_bytes()
    assert streamed == (tmp_path / "joined.csv").read_bytes()
    assert streamed.count(b"\n") == run.steps + 2  # the header and every period, the last included


def test_streamed_figures_are_all_drawn_half_of_them_by_a_grandchild(tmp_path):
    # GIVEN a short flight streamed to the child with plots on
    scenario = loads_scenario(scenario_variant("practical", duration_s=0.5,
                                               **{"metrics.fitness_window_s": [0.0, 0.5]}), "practical")
    config, reference = scenario_config(scenario)
    sim = Simulation(scenario, config.inner_period_us)
    child = StreamedFlight.start(tmp_path, plots=True)
    assert child is not None
    _fly(sim, Autopilot(FlightCore(config), reference), config, scenario.name, quantise=True, rows_out=child.rows)
    # WHEN it has ended; THEN every figure is a PNG, the grandchild's half included, exit 0
    assert child.wait() == 0
    from gcs_tools.analysis.demo import FLIGHT_FIGURES

    for name in FLIGHT_FIGURES:
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
