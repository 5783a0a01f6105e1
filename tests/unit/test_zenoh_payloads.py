"""The Zenoh payloads: flat JSON, every field named with its unit (README schema)."""

import json
import re

import pytest

from contract.frames import VehicleState
from contract.monitoring import (
    adaptation_payload,
    control_payload,
    params_payload,
    tracking_payload,
)
from fcu.config import practical_preset
from fcu.core.trajectory import PaperTrajectory
from fcu.flight import FlightCore

UNIT = re.compile(r"_(m|mps|rad|radps|radps2|kg|kgm2|n|nm|s|usec)$")
UNITLESS = re.compile(r"^(w1_hat_[pqr]|w3_at_bound_[pqr]|w3_identifying_[pqr]|mass_at_bound|frozen|saturated|"
                      r"controller|mass_law|sweep_axis)$")


def test_payloads_name_their_units_and_round_trip_through_json():
    core = FlightCore(practical_preset())
    s = VehicleState((0.1, -0.2, 0.3), (0.0, 0.1, 0.0), (0.01, 0.02, 0.03), (0.1, 0.0, -0.1))
    for k in range(10):
        core.step(s, k * 1000, PaperTrajectory())
    st = core.status()
    for payload in (adaptation_payload(st, core.config), tracking_payload(st, core.last_state),
                    control_payload(st), adaptation_payload(st, core.config, core.inertia_id_status(),
                                                            core.config.sysid)):
        assert payload["time_usec"] == 9000
        for name in payload:
            assert UNIT.search(name) or UNITLESS.match(name), name
        assert json.loads(json.dumps(payload)) == payload
    tk = tracking_payload(st, core.last_state)
    assert tk["pos_err_z_zup_m"] == 0.3 - tk["pos_d_z_zup_m"]
    assert params_payload(core.config)["rate"]["k_per_s"] == list(core.config.rate.k_per_s)


# --- the publisher thread: a bounded queue, drop-oldest, counted; the loop never waits --------
import threading  # noqa: E402

from contract.monitoring import BackgroundPublisher, ZenohOptions  # noqa: E402
from fcu.links.zenoh_link import FcuMonitor  # noqa: E402


class _BlockingPub:
    """A publisher whose put() blocks until released (a stalled Zenoh), recording payloads."""

    def __init__(self, fail: bool = False) -> None:
        self.entered, self.release = threading.Event(), threading.Event()
        self.got: list[dict] = []
        self.fail = fail

    def put(self, payload: str) -> None:
        self.entered.set()
        assert self.release.wait(30.0), "never released"
        if self.fail:
            raise RuntimeError("zenoh is gone")
        self.got.append(json.loads(payload))

    def undeclare(self) -> None:
        pass


class _FakeSession:
    def __init__(self) -> None:
        self.pubs: dict[str, _BlockingPub] = {}

    def declare_publisher(self, key, **kw):
        return self.pubs.setdefault(key, _BlockingPub())

    def liveliness(self):
        return self

    def declare_token(self, key):
        return _BlockingPub()

    def declare_queryable(self, key, cb):
        return _BlockingPub()


def test_a_blocked_put_drops_the_oldest_counts_them_and_never_blocks_the_loop():
    pub = _BlockingPub()
    bg = BackgroundPublisher("test", maxlen=4, log=lambda msg: None)
    bg.submit([(pub, {"time_usec": 0})])
    assert pub.entered.wait(10.0)  # the thread is stuck in put() with sample 0
    for t in range(1, 101):  # the loop goes on: every submit returns while put() is blocked
        bg.submit([(pub, {"time_usec": t})])
    assert not pub.release.is_set() and pub.got == []
    assert bg.dropped == 100 - 4 and bg.max_queued == 4  # 1..96 dropped, the newest 4 kept
    pub.release.set()
    assert bg.stop(10.0)
    assert [p["time_usec"] for p in pub.got] == [0, 97, 98, 99, 100]  # oldest dropped, order kept
    assert bg.stats() == {"submitted": 101, "published": 5, "dropped": 96, "put_errors": 0, "max_queued": 4}
    assert bg.stop(1.0)  # idempotent


def test_put_errors_are_counted_and_logged_once_and_a_stuck_put_bounds_the_stop():
    logged: list[str] = []
    pub = _BlockingPub(fail=True)
    pub.release.set()
    bg = BackgroundPublisher("test", maxlen=8, log=logged.append)
    for t in range(5):
        bg.submit([(pub, {"time_usec": t})])
    assert bg.stop(10.0)
    assert bg.put_errors == 5 and bg.published == 0 and len(logged) == 1 and "zenoh is gone" in logged[0]
    stuck = _BlockingPub()
    bg = BackgroundPublisher("test", maxlen=8, log=logged.append)
    for t in range(3):
        bg.submit([(stuck, {"time_usec": t})])
    assert stuck.entered.wait(10.0)
    assert bg.stop(0.2) is False  # bounded: gives up, counts what is left, says so
    assert bg.dropped == 2 and "did not drain" in logged[-1]
    stuck.release.set()


def test_the_fcu_monitor_samples_at_its_rate_and_its_loop_never_waits_for_zenoh():
    core = FlightCore(practical_preset())
    s = VehicleState((0.1, -0.2, 0.3), (0.0, 0.1, 0.0), (0.01, 0.02, 0.03), (0.1, 0.0, -0.1))
    session = _FakeSession()
    mon = FcuMonitor(session, ZenohOptions(rate_hz=50.0), core.config, queue_len=3)
    mon.health = lambda: {"sim_lost": False}
    adaptation = session.pubs["quadsitl/1/fcu/adaptation"]
    sent_mass = {}
    for k in range(201):  # 0.2 s of sim time at 1 kHz, every put blocked
        core.step(s, k * 1000, PaperTrajectory())
        mon.step(core, k * 1000)
        if k % 20 == 0:  # the value at the sampled time, whatever the core does afterwards
            sent_mass[k * 1000] = core.status().thrust_law.mass_est_kg
    assert mon.published == 11 and not adaptation.release.is_set()
    for p in session.pubs.values():
        p.release.set()
    assert mon.stop(10.0)
    got = adaptation.got
    assert [p["time_usec"] for p in got][-2:] == [180_000, 200_000]
    assert all(p["mass_est_kg"] == sent_mass[p["time_usec"]] for p in got)
    # 11 samples of 3 keys and a health sample: at most 1 in put() and 3 queued, the rest dropped
    assert mon.dropped > 0 and mon.put_errors == 0
    assert mon.dropped + sum(len(p.got) for p in session.pubs.values()) == 11 * 3 + 1
    mon.close()


def test_unthreaded_publishes_in_submit_with_the_same_counts():
    pub = _BlockingPub(fail=False)
    pub.release.set()
    bg = BackgroundPublisher("test", threaded=False, log=lambda msg: None)
    bg.submit([(pub, {"time_usec": 1}), (pub, {"time_usec": 2})])
    assert [p["time_usec"] for p in pub.got] == [1, 2] and bg.published == 1 and bg.stop(0.1)


def test_payloads_are_valid_json_for_any_subscriber():
    import numpy as np

    from contract.monitoring import dumps

    # a non-finite float is null (json.dumps would write NaN, which only Python reads), a
    # numpy float a number, tuples lists
    text = dumps({"m_hat_kg": float("nan"), "x": np.float64(1.25), "q": (1.0, 0.0), "n": 3}).decode()
    assert json.loads(text, parse_constant=lambda c: pytest.fail(f"not JSON: {c}")) == {
        "m_hat_kg": None, "x": 1.25, "q": [1.0, 0.0], "n": 3}
