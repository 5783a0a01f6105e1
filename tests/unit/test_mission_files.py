"""QGroundControl .plan and QGC WPL 110 files: round trips and broken files."""

import json
import math

import pytest

from gcs_tools.ground.mission_client import (
    Item,
    MissionFileError,
    load_mission,
    load_plan,
    load_wpl,
    save_plan,
    save_wpl,
)

HOME = (47.397742, 8.545594, 488.0)
ITEMS = [
    Item(6, 22, (0.0, 0.0, 0.0, math.nan), 473977420, 85455940, 3.0),
    Item(2, 178, (1.0, 3.0, -1.0, math.nan), 0, 0, 0.0),
    Item(6, 16, (0.0, 0.0, 0.0, math.nan), 473978139, 85455940, 3.0),
    Item(2, 211, (1.0, 1.0, 0.0, math.nan), 0, 0, 0.0),
    Item(2, 20, (0.0, 0.0, 0.0, 0.0), 0, 0, 0.0),
]


def _same(a, b):
    return (a.frame, a.command, a.lat_e7, a.lon_e7, a.alt_m) == (b.frame, b.command, b.lat_e7, b.lon_e7, b.alt_m) and all(
        (math.isnan(x) and math.isnan(y)) or x == y for x, y in zip(a.params, b.params, strict=True))


@pytest.mark.parametrize("save,load,name", [(save_plan, load_plan, "m.plan"), (save_wpl, load_wpl, "m.waypoints")])
def test_round_trip(tmp_path, save, load, name):
    save(tmp_path / name, ITEMS, HOME)
    back = load(tmp_path / name)
    assert len(back) == len(ITEMS) and all(_same(a, b) for a, b in zip(back, ITEMS, strict=True))
    assert all(_same(a, b) for a, b in zip(load_mission(tmp_path / name), ITEMS, strict=True))


def test_the_shipped_demo_plan_parses():
    from importlib import resources

    items = load_plan(str(resources.files("sim.scenarios").joinpath("demo.plan")))
    assert [i.command for i in items][:2] == [22, 178] and sum(i.command == 211 for i in items) == 2


@pytest.mark.parametrize("text,match", [
    ("{", "not valid JSON"),
    (json.dumps({"fileType": "Fence"}), "not a QGroundControl plan"),
    (json.dumps({"fileType": "Plan", "mission": {}}), "mission.items is missing"),
    (json.dumps({"fileType": "Plan", "mission": {"items": [{"type": "ComplexItem"}]}}), "only SimpleItem"),
    (json.dumps({"fileType": "Plan", "mission": {"items": [{"type": "SimpleItem", "command": 16, "frame": 3,
                                                           "params": [0, 0, 0]}]}}), "params must be a list of 7"),
    (json.dumps({"fileType": "Plan", "mission": {"items": [{"type": "SimpleItem", "command": 16, "frame": 3,
                                                           "params": [0, 0, 0, 0, 95.0, 8.5, 3]}]}}), "out of range"),
    (json.dumps({"fileType": "Plan", "mission": {"items": [{"type": "SimpleItem", "command": 16, "frame": 3,
                                                           "params": [0, 0, 0, 0, "x", 8.5, 3]}]}}), "is not a number"),
])
def test_broken_plan_files_name_the_problem(tmp_path, text, match):
    (tmp_path / "bad.plan").write_text(text)
    with pytest.raises(MissionFileError, match=match):
        load_plan(tmp_path / "bad.plan")


@pytest.mark.parametrize("text,match", [
    ("QGC WPL 100\n", "not a QGC WPL 110"),
    ("QGC WPL 110\n1\t0\t3\t16\t0\t0\t0\n", "expected 12 fields"),
    ("QGC WPL 110\n1\t0\t3\t16\ta\t0\t0\t0\t47.3\t8.5\t3\t1\n", "not numbers"),
])
def test_broken_wpl_files_name_the_problem(tmp_path, text, match):
    (tmp_path / "bad.waypoints").write_text(text)
    with pytest.raises(MissionFileError, match=match):
        load_wpl(tmp_path / "bad.waypoints")
