"""`quadsitl demo --in-process --scenario demo_realistic`: the demo mission flown on sensors
(IMU + mocap through the fcu's estimator), in light turbulence on a 2 m/s wind with drag, with
the gripper's payload grab and release: it flies to the end, lands and disarms, and m_hat
follows each payload event (its mean, not a 2 % band: the vertical gusts make it wander)."""

from __future__ import annotations

import json
import tomllib
from importlib import resources

import pytest

from gcs_tools.analysis.demo import MASS_MEAN_TOL_PCT, resolve_scenario
from gcs_tools.analysis.demo_inproc import run_demo_inprocess
from gcs_tools.ground.mission_client import load_plan
from sim.scenario import load_scenario


def _toml(name: str) -> dict:
    return tomllib.loads(resources.files("sim.scenarios").joinpath(name).read_text(encoding="utf-8"))


def test_demo_realistic_is_demo_with_realistic_options():
    dr, demo, real = _toml("demo_realistic.toml"), _toml("demo.toml"), _toml("realistic.toml")
    for key in ("vehicle", "actuators", "sim", "disturbance", "payload", "reference"):
        assert dr[key] == demo[key], key
    for key in ("wind", "drag", "fcu"):
        assert dr[key] == real[key], key
    # the same sensors: PX4's 16 g accelerometer, which the compliant ground's touchdown does
    # not clip (tests/unit/test_ground_contact.py)
    assert dr["sensors"] == real["sensors"]
    sc = load_scenario(resolve_scenario("demo_realistic"))
    assert not sc.sensors.truth and sc.wind is not None and sc.drag is not None


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo_realistic")
    rc = run_demo_inprocess(out, scenario_path="demo_realistic", plots=False)
    return rc, json.loads((out / "summary.json").read_text())


def test_flies_to_the_end_landed_and_disarmed(flown):
    rc, s = flown
    assert rc == 0
    assert s["scenario"] == "demo_realistic"
    items = load_plan(str(resources.files("sim.scenarios").joinpath("demo.plan")))
    assert [seq for seq, _ in s["reached"]] == list(range(len(items)))
    # landed and disarmed well before the scenario's 90 s bound (measured: 51.0 s)
    assert s["landed_disarmed_s"] is not None and s["landed_disarmed_s"] < 60.0


def test_m_hat_follows_each_payload_event(flown):
    _, s = flown
    events = s["payload_events"]
    assert [(e["mass_before_kg"], e["mass_after_kg"]) for e in events] == [(2.33, 3.13), (3.13, 2.33)]
    for e in events:
        # measured (sensor seed 1, wind seed 2): mean error -2.0 % after both, std ~6 %
        assert abs(e["mhat_err_pct"]) <= MASS_MEAN_TOL_PCT, e
        assert e["first_within_s"] is not None and e["first_within_s"] < 1.0, e
        assert abs(e["z_dip_mm"]) < 50.0, e
        # the end error is signed (an estimate below the truth is negative)
        assert e["mass_est_error_end_pct"] == pytest.approx(100 * (e["mass_est_end_kg"] / e["mass_after_kg"] - 1))
    assert all(leg["rms_error_m"] < 0.2 for leg in s["legs"]), s["legs"]
