import numpy as np
import pytest

# The test files that take longest, longest first (wall s with -n 0 on the 2-core machine,
# 2026-12-22, rounded). `--dist loadfile` gives a worker a whole file at a time, so these
# start first and the many short files fill in at the end, where a long one would leave the
# other worker idle; pyproject's --no-loadscope-reorder keeps this order (xdist's own puts
# the files with the most tests first: it ran the long one-test files last). A file not
# listed keeps its place in the collection order after these; a stale entry costs balance,
# never a test.
SLOW_FILES = (
    "tests/sitl/test_vehicle.py",  # 103
    "tests/sitl/test_mavsdk_classic.py",  # 78
    "tests/sitl/test_campaign.py",  # 76
    "tests/sitl/test_lockstep.py",  # 50
    "tests/sitl/test_multi_vehicle.py",  # 47
    "tests/sitl/test_ardupilot.py",  # 45 (measured in the full run, the two tests)
    "tests/sitl/test_netns.py",  # 46
    "tests/sitl/test_px4_plant.py",  # 44
    "tests/sitl/test_failsafes.py",  # 41
    "tests/sitl/test_chaos.py",  # 40
    "tests/sitl/test_px4_modes.py",  # 38
    "tests/sitl/test_mavsdk.py",  # 36
    "tests/sitl/test_fuzz.py",  # 34
    "tests/unit/test_sensors.py",  # 33
    "tests/sitl/test_zenoh.py",  # 32
    "tests/unit/test_demo_outdoor.py",  # 31
    "tests/unit/test_warmup.py",  # 31
    "tests/sitl/test_ground.py",  # 25
    "tests/sitl/test_up.py",  # 24
    "tests/unit/test_inertia_identification.py",  # 21
    "tests/sitl/test_mavproxy.py",  # 21
    "tests/unit/test_param_ranges.py",  # 21
    "tests/sitl/test_sensor_lockstep.py",  # 19
    "tests/unit/test_demo_realistic.py",  # 18
    "tests/sitl/test_pymavlink.py",  # 18
    "tests/unit/test_robust_adaptation.py",  # 17
)


def pytest_collection_modifyitems(session, config, items):
    rank = {path: i for i, path in enumerate(SLOW_FILES)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::", 1)[0], len(rank)))  # stable


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240114)
