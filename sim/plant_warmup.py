"""`python -m sim.plant_warmup SCENARIO`: build the scenario's Simulation and take one odometry,
which compiles (or loads) the plant's and the frames' compiled code into numba's cache, then
exit. A launcher runs it next to a cold fcu (gcs_tools.kernel_warmup), so the sim it starts next
loads the plant in milliseconds. Exit 0, or 2 with the reason (the sim itself reports a bad
scenario again)."""

from __future__ import annotations

import sys


def warm(scenario) -> None:
    """Compile (or load) what a Simulation of ``scenario`` (a sim.scenario.Scenario) runs:
    its plant, and in truth mode the odometry conversion."""
    from sim.simulation import Simulation

    sim = Simulation(scenario, 1000)
    if sim.sensors is None:
        sim.odometry()


def main(argv: list[str]) -> int:
    from sim.scenario import ScenarioError, load_scenario

    if len(argv) != 1:
        print("usage: python -m sim.plant_warmup SCENARIO", file=sys.stderr)
        return 2
    try:
        warm(load_scenario(argv[0]))
    except (ScenarioError, OSError, ValueError) as exc:
        print(f"sim.plant_warmup: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
