"""watch and record with several vehicles (up --vehicles K): every sample keyed by its
vehicle's sysid, so one vehicle's m_hat is never compared with another's truth."""

from __future__ import annotations

import json

from gcs_tools.ground import zenoh_tools as monitor
from gcs_tools.ground.zenoh_tools import _plain_lines, _take, load_jsonl, sysid_of


def _samples():
    # vehicle 1 carries 2.33 kg, vehicle 2 3.13 kg; their samples interleave
    return [("quadsitl/1/fcu/adaptation", {"t_s": 1.0, "mass_est_kg": 2.331}),
            ("quadsitl/2/fcu/adaptation", {"t_s": 1.0, "mass_est_kg": 3.129}),
            ("quadsitl/2/sim/truth", {"t_s": 1.0, "mass_kg": 3.13}),
            ("quadsitl/1/sim/truth", {"t_s": 1.0, "mass_kg": 2.33}),
            ("quadsitl/2/fcu/alive", {monitor._ALIVE: True})]


def test_the_sysid_is_read_from_the_key():
    assert sysid_of("quadsitl/12/fcu/adaptation") == 12
    assert sysid_of("quadsitl/fcu") is None


def test_watch_keeps_each_vehicle_apart():
    latest, alive = {}, {}
    for item in _samples():
        _take(item, latest, alive)
    assert latest[1]["adaptation"]["mass_est_kg"] == 2.331 and latest[1]["truth"]["mass_kg"] == 2.33
    assert latest[2]["adaptation"]["mass_est_kg"] == 3.129 and latest[2]["truth"]["mass_kg"] == 3.13
    lines = _plain_lines(latest, alive)
    assert lines == ["watch: vehicle 1 fcu waiting t=1.00 s m_hat=2.3310 kg mass=2.3300 kg",
                     "watch: vehicle 2 fcu alive t=1.00 s m_hat=3.1290 kg mass=3.1300 kg"]
    # the live table renders one table per vehicle
    from rich.console import Console

    console = Console(record=True, width=120)
    console.print(monitor._watch_tables(latest, alive))
    text = console.export_text()
    assert "vehicle 1" in text and "vehicle 2" in text and "+0.04 %" in text and "-0.03 %" in text


class _FakeFeed:
    dropped = 0

    def __init__(self, opts, sysid="*") -> None:
        self.items = _samples()

    def get(self, timeout_s):
        return self.items.pop(0) if self.items else None

    def close(self):
        pass


def test_record_says_which_vehicle_on_every_row(tmp_path, monkeypatch):
    monkeypatch.setattr(monitor, "Feed", _FakeFeed)
    out = tmp_path / "rec.jsonl"
    monitor.record(None, out, duration_s=0.3)
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [(r["key"].split("/")[1], r["sysid"]) for r in rows] == [("1", 1), ("2", 2), ("2", 2), ("1", 1)]
    # ... and the CSV form has a sysid column
    monitor.record(None, tmp_path / "rec.csv", duration_s=0.3)
    truth = (tmp_path / "rec-truth.csv").read_text().splitlines()
    assert truth[0].startswith("sysid,") and truth[1].startswith("2,") and truth[2].startswith("1,")
    # the plot reads one vehicle: the first, or the one asked for
    assert load_jsonl(out)["truth"]["mass_kg"] == [2.33]
    assert load_jsonl(out, sysid=2)["truth"]["mass_kg"] == [3.13]
