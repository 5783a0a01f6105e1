"""The flight core flies bit for bit as it did before its hot path was rewritten (issue 13).

GIVEN a short in-process flight of the practical and the paper scenario
WHEN every period's sim and fcu rows (and the status at the end) are recorded
THEN they equal the golden values frozen from the original algorithm, exactly: a SHA-256
over the float64 bytes of every row, and a readable excerpt of rows to show where a
difference starts.

tests/unit/data/core_golden.json was written by ``python -m tests.unit.test_core_equivalence``
from the code before the change; regenerate it only for an intended change of the laws.

Regenerated once since, for issue 20 item 5 (the practical preset's w3_hat from the inertia
identifier, starting at the nominal inertia, K = 100 on roll and pitch): practical-ours and
practical-clatc changed, every other run kept its bytes. The "-old-w3" runs fly the
practical preset with the identifier off, the former initial w3_hat and the former K = 60:
their golden values are the former practical-ours and practical-clatc ones, unchanged, so
the option off is the old law bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import struct
from pathlib import Path

import pytest

from fcu.core.trajectory import FlatOutput
from fcu.flight import FCU_LAW_COLUMNS
from gcs_tools.inproc_runner import _fly, run_inproc, scenario_config  # noqa: F401
from sim.scenario import loads_scenario, scenario_variant
from sim.simulation import SIM_LAW_COLUMNS

GOLDEN = Path(__file__).with_name("data") / "core_golden.json"
# (scenario, controller, sim seconds[, scenario changes]): a few thousand periods each
OLD_W3 = {"fcu.rate.inertia_id.enabled": False, "fcu.initial.w3_kgm2": [0.08, 0.08, 0.16],
          "fcu.rate.k_per_s": [60.0, 60.0, 60.0]}
RUNS = {
    "practical-ours": ("practical", "ours", 1.0),
    "practical-ours-old-w3": ("practical", "ours", 1.0, OLD_W3),
    "practical-clatc-old-w3": ("practical", "clatc", 0.5, OLD_W3),
    "paper-ours": ("paper", "ours", 0.2),
    "paper-asmc": ("paper", "asmc", 0.1),
    "practical-clatc": ("practical", "clatc", 0.5),
    "practical-px4": ("practical", "px4", 0.5),
    "paper-pd": ("paper", "pd", 0.05),
}
EXCERPT_ROWS = 3
N_LAW, N_SIM = len(FCU_LAW_COLUMNS), len(SIM_LAW_COLUMNS)


def _fly_rows(scenario_name: str, controller: str, duration_s: float, changes: dict | None = None):
    from contract.frames import state_from_odometry
    from fcu.autopilot import Autopilot
    from fcu.flight import FlightCore
    from sim.simulation import Simulation

    text = scenario_variant(scenario_name, duration_s=duration_s,
                            **{"metrics.fitness_window_s": [0.0, duration_s], **(changes or {})})
    scenario = loads_scenario(text, scenario_name)
    config, reference = scenario_config(scenario, controller=controller)
    sim = Simulation(scenario, config.inner_period_us)
    ap = Autopilot(FlightCore(config), reference=reference)
    rows = []
    statuses = []
    while True:
        cmd = ap.step(state_from_odometry(sim.odometry()), sim.time_usec)
        # the columns the rows were frozen with (the state estimate columns came later)
        rows.append(tuple(sim.row())[:N_SIM] + tuple(ap.row())[:N_LAW] + tuple(cmd.motor_thrust_n))
        if sim.step_index % 97 == 0:
            statuses.append(repr(ap.status()))
        if sim.done:
            break
        sim.advance(cmd.motor_thrust_n)
    statuses.append(repr(ap.status()))
    return rows, statuses


def _digest(rows) -> str:
    h = hashlib.sha256()
    for r in rows:
        h.update(struct.pack(f"<{len(r)}d", *(float(x) for x in r)))
    return h.hexdigest()


def _record(name: str) -> dict:
    rows, statuses = _fly_rows(*RUNS[name])
    every = max(1, len(rows) // EXCERPT_ROWS)
    return {
        "rows": len(rows),
        "sha256": _digest(rows),
        "excerpt": {str(i): [float(x).hex() for x in rows[i]] for i in range(0, len(rows), every)},
        "status_sha256": hashlib.sha256("\n".join(statuses).encode()).hexdigest(),
        "status_last": statuses[-1],
    }


@pytest.fixture(scope="module")
def golden() -> dict:
    return json.loads(GOLDEN.read_text())


@pytest.mark.parametrize("name", list(RUNS))
def test_rows_and_status_are_bit_for_bit_the_golden_flight(golden, name):
    # GIVEN the golden flight of the original core
    want = golden[name]
    # WHEN the current core flies it
    rows, statuses = _fly_rows(*RUNS[name])
    # THEN every row and every status sample is the same, bit for bit
    assert len(rows) == want["rows"]
    for i, hex_row in want["excerpt"].items():
        got = [float(x).hex() for x in rows[int(i)]]
        assert got == hex_row, f"row {i} differs"
    assert _digest(rows) == want["sha256"]
    assert statuses[-1] == want["status_last"]
    assert hashlib.sha256("\n".join(statuses).encode()).hexdigest() == want["status_sha256"]


def test_status_types_are_kept():
    # GIVEN a short flight WHEN its status is asked THEN it still carries the value types
    from fcu.core.attitude import RateStatus
    from fcu.core.mixer import Saturation
    from fcu.core.position import AttitudeTarget
    from fcu.core.thrust import ThrustStatus
    from fcu.flight import FlightStatus

    text = scenario_variant("practical", duration_s=0.02, **{"metrics.fitness_window_s": [0.0, 0.02]})
    scenario = loads_scenario(text, "practical")
    config, reference = scenario_config(scenario)
    res = run_inproc(scenario, config, reference)
    assert res.steps > 0
    from contract.frames import state_from_odometry
    from fcu.autopilot import Autopilot
    from fcu.flight import FlightCore
    from sim.simulation import Simulation

    sim = Simulation(scenario, config.inner_period_us)
    ap = Autopilot(FlightCore(config), reference=reference)
    ap.step(state_from_odometry(sim.odometry()), sim.time_usec)
    st = ap.status()
    assert isinstance(st, FlightStatus)
    assert isinstance(st.reference, FlatOutput)
    assert isinstance(st.attitude_target, AttitudeTarget)
    assert isinstance(st.thrust_law, ThrustStatus)
    assert isinstance(st.rate_law, RateStatus)
    assert isinstance(st.saturation, Saturation)


if __name__ == "__main__":
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps({name: _record(name) for name in RUNS}, indent=1) + "\n")
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size} bytes)")
