"""Vehicles on other hosts (issue "Campaigns beyond one machine", part 3): network namespaces
joined by veth pairs stand for hosts. In each vehicle namespace a sim and an fcu fly in
lockstep over that namespace's 127.0.0.1; the fcu (and the sim) publish on Zenoh as clients
of a `quadsitl zenoh-router` in the watcher namespace, and the fcu's ground link sends
MAVLink telemetry across the veth. In the watcher namespace one `quadsitl record` and one
MAVLink listener see it all. Rates are checked in Hz of sim time against the payloads' own
time stamps; m_hat on Zenoh against MASS_EST on MAVLink at the same sim times. Root only
(the namespaces); every process stopped by PID, every wait bounded. `quadsitl zenoh-router`
itself is tested on 127.0.0.1 (no root needed)."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from contract.monitoring import ZenohOptions, open_session
from contract.urls import SIM_PORT_LINE
from gcs_tools.launch.stack import Child, Stack, cli_argv
from gcs_tools.launch.zenoh_router import READY_LINE

from .conftest import read_record, scenario_file
from .netns import LISTENER_LINE, Lab, netns_argv

HELPER = str(Path(__file__).with_name("netns.py"))
ROUTER_PORT = 7447  # inside a private namespace: the default port is free
SIM_BIND = "udp:127.0.0.1:4560"  # each vehicle namespace has its own loopback
GROUND_PORT = 18570
QGC_PORT = 14550
ZENOH_RATE_HZ = 50.0  # given to the fcu and the sim, Hz of sim time
# every key a vehicle publishes, and its rate (contract/monitoring.py), Hz of sim time
RATES_HZ = {"fcu/adaptation": ZENOH_RATE_HZ, "fcu/tracking": ZENOH_RATE_HZ, "fcu/control": ZENOH_RATE_HZ,
            "fcu/health": 1.0, "sim/truth": ZENOH_RATE_HZ}
DURATION_S = 6.0  # the practical scenario: payload step (2.33 -> 3.495 kg) at 4 s
PAYLOAD_T_S, MASS_BEFORE_KG, MASS_AFTER_KG = 4.0, 2.33, 3.495
START_S = 30.0  # wall s for any process to come up
RUN_S = 45.0  # wall s for a flight to end


# --- fixtures and helpers ------------------------------------------------------------------
@pytest.fixture
def hosts():
    """(Lab, Stack): namespaces removed after every process in them is stopped by PID."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces (ip netns add) need root")
    if shutil.which("ip") is None:
        pytest.skip("network namespaces need iproute2's ip (.ci/run installs it)")
    with Lab() as lab, Stack(echo=False, interrupt=True, stop_timeout_s=10.0) as st:
        yield lab, st


def _fail(child: Child, what: str) -> str:
    return f"{child.name}: {what}; its last lines: " + " | ".join(child.lines[-6:])


def start_router(st: Stack, ns: str, endpoints: list[str]) -> Child:
    argv = cli_argv("zenoh-router", *[a for ep in endpoints for a in ("--listen", ep)])
    router = st.start("router", netns_argv(ns, argv))
    assert router.wait_line(re.compile(re.escape(READY_LINE)), START_S), _fail(router, "not listening")
    return router


def start_record(st: Stack, ns: str, router_ep: str, out: Path, *extra: str) -> Child:
    """`quadsitl record` in ``ns``, a Zenoh client of the router, to ``out`` (JSONL)."""
    return st.start("record", netns_argv(ns, cli_argv(
        "record", "--zenoh-mode", "client", "--zenoh-connect", router_ep, "--out", str(out),
        *extra, "--duration", str(RUN_S + START_S))))


def start_listener(st: Stack, ns: str, url: str, out: Path) -> Child:
    lis = st.start("mass-est", netns_argv(ns, [sys.executable, HELPER, "mass-est", url, str(out),
                                               "--duration", str(RUN_S + START_S)]))
    assert lis.wait_line(re.compile(re.escape(LISTENER_LINE)), START_S), _fail(lis, "not listening")
    return lis


def start_fcu(st: Stack, ns: str, scenario: str, sysid: int, veh_ip: str, wat_ip: str, router_ep: str):
    """The vehicle's fcu, a Zenoh client of the router, its ground link on the veth address;
    (child, its sim port)."""
    fcu = st.start(f"fcu{sysid}", netns_argv(ns, cli_argv(
        "fcu", "--scenario", scenario, "--instance", str(sysid - 1), "--sim", "udp:127.0.0.1:0",
        "--sim-peer", SIM_BIND, "--gcs-bind", f"udp:{veh_ip}:{GROUND_PORT}", "--gcs", f"udp:{wat_ip}:{QGC_PORT}",
        "--insecure",  # the namespaces' private network: unsigned on purpose
        "--zenoh-mode", "client", "--zenoh-connect", router_ep, "--zenoh-rate", str(ZENOH_RATE_HZ))))
    m = fcu.wait_line(SIM_PORT_LINE, START_S)
    assert m is not None, _fail(fcu, "no sim port")
    return fcu, int(m.group(2))


def start_sim(st: Stack, ns: str, scenario: str, sysid: int, fcu_port: int, router_ep: str) -> Child:
    return st.start(f"sim{sysid}", netns_argv(ns, cli_argv(
        "sim", "--scenario", scenario, "--fcu", f"udp:127.0.0.1:{fcu_port}", "--bind", SIM_BIND,
        "--sysid", str(sysid), "--speed", "0", "--zenoh-mode", "client", "--zenoh-connect", router_ep,
        "--zenoh-rate", str(ZENOH_RATE_HZ))))


def wait_exit(child: Child, timeout_s: float) -> int:
    try:
        return child.wait(timeout_s)
    except subprocess.TimeoutExpired:
        pytest.fail(_fail(child, f"still running after {timeout_s:g} s"))


def stop(child: Child, signum: int = signal.SIGTERM, timeout_s: float = 15.0) -> int:
    """Signal by PID and wait (bounded); the fixture's teardown SIGKILLs what is left."""
    if child.proc.poll() is None:
        child.proc.send_signal(signum)
    return wait_exit(child, timeout_s)


def fcus_seen(st: Stack, ns: str, router_ep: str, sysids: list[int]) -> dict:
    """The helper's view through the router: the fcus alive and their params queryable."""
    probe = st.start("fcus", netns_argv(ns, [sys.executable, HELPER, "fcus", router_ep, "--sysids",
                                             ",".join(map(str, sysids)), "--timeout", "15"]))
    assert wait_exit(probe, START_S) == 0, _fail(probe, "did not see the fcus")  # its output read to the end
    return json.loads(probe.lines[-1])


def check_rates(samples: dict[str, list[dict]], sysid: int) -> None:
    """Every key at its rate in sim time over the whole flight: counted against the span of
    its own time stamps (1 % + 1 sample), no interval outside 0.5..1.5 periods."""
    for name, rate_hz in RATES_HZ.items():
        key = f"quadsitl/{sysid}/{name}"
        assert key in samples, f"{key} never arrived at the watcher; got {sorted(samples)}"
        t_s = [s["time_usec"] * 1e-6 for s in samples[key]]
        period_s = 1.0 / rate_hz
        gaps = [b - a for a, b in zip(t_s, t_s[1:], strict=False)]
        assert all(0.5 * period_s <= g <= 1.5 * period_s for g in gaps), (key, [g for g in gaps if not
                                                                              0.5 * period_s <= g <= 1.5 * period_s])
        span_s = t_s[-1] - t_s[0]
        expected = span_s * rate_hz + 1
        assert abs(len(t_s) - expected) <= 1 + 0.01 * expected, (key, len(t_s), expected)
        assert t_s[0] <= 0.2 and t_s[-1] >= DURATION_S - max(0.2, period_s), (key, t_s[0], t_s[-1])


def check_mass_matches(samples: dict[str, list[dict]], mass_est: list[dict], sysid: int) -> None:
    """MASS_EST (float32, time_boot_ms of sim time, 10 Hz) equals the adaptation payload's
    mass_est_kg (float64, 50 Hz) at the same sim time, to float32 rounding; the payload step
    shows on both (m_hat rises from about 2.33 to about 3.495 kg)."""
    zenoh = {s["time_usec"]: s["mass_est_kg"] for s in samples[f"quadsitl/{sysid}/fcu/adaptation"]}
    mav = [m for m in mass_est if m["sysid"] == sysid]
    assert len(mav) >= 0.9 * DURATION_S * 10, (sysid, len(mav))
    after = 0
    for m in mav:
        t_us = m["time_boot_ms"] * 1000  # both on sim time: the 10 Hz grid lies on the 50 Hz one
        assert t_us in zenoh, (sysid, m, "no Zenoh sample at that sim time")
        z = zenoh[t_us]
        assert abs(m["mass_est_kg"] - z) <= 2.0**-23 * abs(z), (sysid, t_us, m["mass_est_kg"], z)
        after += t_us > PAYLOAD_T_S * 1e6
    assert after >= 15, (sysid, after)
    before_kg = [m["mass_est_kg"] for m in mav if m["time_boot_ms"] < PAYLOAD_T_S * 1000]
    end_kg = [m["mass_est_kg"] for m in mav if m["time_boot_ms"] >= (DURATION_S - 0.5) * 1000]
    assert before_kg and end_kg, sysid
    assert all(abs(v - MASS_BEFORE_KG) < 0.02 * MASS_BEFORE_KG for v in before_kg), (sysid, before_kg)
    assert all(abs(v - MASS_AFTER_KG) < 0.02 * MASS_AFTER_KG for v in end_kg), (sysid, end_kg)


def read_mass_est(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


# --- the router alone, on 127.0.0.1 ------------------------------------------------------
def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _bounded(fn, timeout_s: float):
    """fn() on a daemon thread, waited for up to timeout_s (s): a client session's open
    waits for its router, and a test must not."""
    box: dict = {}
    t = threading.Thread(target=lambda: box.setdefault("v", fn()), daemon=True)
    t.start()
    t.join(timeout_s)
    assert "v" in box, f"no result within {timeout_s:g} s"
    return box["v"]


def test_the_router_relays_between_clients_and_stops_on_sigint(procs):
    ep = f"tcp/127.0.0.1:{_free_tcp_port()}"
    router = procs("router", "zenoh-router", "--listen", ep)
    assert router.wait_line(re.compile(re.escape(f"{READY_LINE}{ep}")), START_S), router.lines
    got: list[str] = []
    arrived = threading.Event()

    def on_sample(sample) -> None:  # zenoh thread
        got.append(sample.payload.to_string())
        arrived.set()

    client = ZenohOptions(mode="client", connect=(ep,))  # clients talk only through the router
    sub_s = _bounded(lambda: open_session(client), 10.0)
    try:
        pub_s = _bounded(lambda: open_session(client), 10.0)
        try:
            sub = sub_s.declare_subscriber("quadsitl/test/**", on_sample)
            for _ in range(50):  # the subscription reaches the publisher's side through the router
                pub_s.put("quadsitl/test/ping", "hello")
                if arrived.wait(0.1):
                    break
            sub.undeclare()
        finally:
            pub_s.close()
    finally:
        sub_s.close()
    assert got and got[0] == "hello"
    router.proc.send_signal(signal.SIGINT)
    assert wait_exit(router, 10.0) == 0, router.lines
    assert router.wait_line(re.compile("^zenoh-router: stopped$"), 5.0), router.lines


def test_an_unusable_router_endpoint_is_one_line_and_exit_2():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        busy = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        for ep in (busy, "tcp/127.0.0.1", "tcp/127.0.0.1:99999"):
            r = subprocess.run(cli_argv("zenoh-router", "--listen", ep, "--duration", "5"),
                               capture_output=True, text=True, timeout=30)
            assert r.returncode == 2, (ep, r.stdout, r.stderr)
            assert r.stdout == "" and len(r.stderr.splitlines()) == 1 and ep in r.stderr, (ep, r.stderr)
            assert "Traceback" not in r.stderr
        r = subprocess.run(cli_argv("zenoh-router", "--listen", busy, "--duration", "5"),
                           capture_output=True, text=True, timeout=30)
        assert "Address already in use" in r.stderr, r.stderr


# --- one vehicle on another host -----------------------------------------------------------
def test_a_vehicle_on_another_host_reaches_the_watcher_on_zenoh_and_mavlink(tmp_path, hosts):
    lab, st = hosts
    wat, veh = lab.netns("watcher"), lab.netns("vehicle")
    wat_ip, veh_ip = lab.link(wat, veh)
    scenario = scenario_file(tmp_path, "practical")
    ep = f"tcp/{wat_ip}:{ROUTER_PORT}"
    router = start_router(st, wat, [ep])
    rec = start_record(st, wat, ep, tmp_path / "rec.jsonl", "--until-gone")
    lis = start_listener(st, wat, f"udpin:{wat_ip}:{QGC_PORT}", tmp_path / "mass.jsonl")
    fcu, fcu_port = start_fcu(st, veh, scenario, 1, veh_ip, wat_ip, ep)
    # the record is subscribed (it sees the fcu's token) before the flight starts
    assert rec.wait_line(re.compile(r"quadsitl/1/fcu/alive is alive"), START_S), _fail(rec, "no fcu")
    sim = start_sim(st, veh, scenario, 1, fcu_port, ep)
    assert wait_exit(sim, RUN_S) == 0, _fail(sim, "failed")
    assert sim.wait_line(re.compile(rf"done: {round(DURATION_S * 1000)} steps"), 5.0), sim.lines
    seen = fcus_seen(st, wat, ep, [1])  # the queryable answers across the router too
    assert seen == {"alive": [1], "params": {"1": "nested-adaptive"}}, seen
    assert stop(fcu) == 0, _fail(fcu, "bad exit")
    assert wait_exit(rec, 20.0) == 0, _fail(rec, "bad exit")  # --until-gone: the fcu's token went
    assert stop(lis, signal.SIGINT) == 0, _fail(lis, "bad exit")
    assert stop(router) == 0, _fail(router, "bad exit on SIGTERM")
    samples = read_record(tmp_path / "rec.jsonl")
    assert {k.split("/")[1] for k in samples} == {"1"}
    check_rates(samples, 1)
    check_mass_matches(samples, read_mass_est(tmp_path / "mass.jsonl"), 1)


# --- three vehicles on three hosts -----------------------------------------------------------
def test_one_router_and_one_record_see_three_vehicles_on_three_hosts(tmp_path, hosts):
    lab, st = hosts
    sysids = (1, 2, 3)
    wat = lab.netns("watcher")
    vehicles = {}
    for sysid in sysids:  # each its own /30 to the watcher, which listens on all three
        ns = lab.netns(f"vehicle{sysid}")
        wat_ip, veh_ip = lab.link(wat, ns)
        vehicles[sysid] = (ns, wat_ip, veh_ip, f"tcp/{wat_ip}:{ROUTER_PORT}")
    scenario = scenario_file(tmp_path, "practical")
    start_router(st, wat, [v[3] for v in vehicles.values()])
    ep = vehicles[1][3]
    rec = start_record(st, wat, ep, tmp_path / "rec.jsonl")
    lis = start_listener(st, wat, f"udpin:0.0.0.0:{QGC_PORT}", tmp_path / "mass.jsonl")
    fcus = {s: start_fcu(st, ns, scenario, s, veh_ip, wat_ip, rep) for s, (ns, wat_ip, veh_ip, rep) in vehicles.items()}
    assert rec.wait_line(re.compile(r"fcu/alive is alive"), START_S), _fail(rec, "no fcu")
    seen = fcus_seen(st, wat, ep, list(sysids))  # every fcu's token through the router: all connected
    assert seen == {"alive": [1, 2, 3], "params": {"1": "nested-adaptive", "2": "nested-adaptive", "3": "nested-adaptive"}}, seen
    sims = [start_sim(st, vehicles[s][0], scenario, s, fcus[s][1], vehicles[s][3]) for s in sysids]
    for sim in sims:
        assert wait_exit(sim, RUN_S) == 0, _fail(sim, "failed")
    for fcu, _ in fcus.values():
        assert stop(fcu) == 0, _fail(fcu, "bad exit")  # its last samples are drained before it exits
    assert stop(rec, signal.SIGINT) == 0, _fail(rec, "bad exit")
    assert stop(lis, signal.SIGINT) == 0, _fail(lis, "bad exit")
    samples = read_record(tmp_path / "rec.jsonl")
    assert {k.split("/")[1] for k in samples} == {"1", "2", "3"}, sorted(samples)
    mass_est = read_mass_est(tmp_path / "mass.jsonl")
    assert {m["sysid"] for m in mass_est} == set(sysids)
    for sysid in sysids:
        check_rates(samples, sysid)
        check_mass_matches(samples, mass_est, sysid)


# --- `quadsitl up` on another host -----------------------------------------------------------
def test_up_brings_two_vehicles_on_another_host_to_the_router_and_the_ground(tmp_path, hosts):
    # GIVEN a router and a watcher in one namespace, `quadsitl up --vehicles 2` in another,
    # its fcus and sims Zenoh clients of the router, ground links on the vehicle host's address
    lab, st = hosts
    wat, veh = lab.netns("watcher"), lab.netns("vehicle")
    wat_ip, veh_ip = lab.link(wat, veh)
    scenario = scenario_file(tmp_path, "practical")
    ep = f"tcp/{wat_ip}:{ROUTER_PORT}"
    start_router(st, wat, [ep])
    rec = start_record(st, wat, ep, tmp_path / "rec.jsonl")
    lis = start_listener(st, wat, f"udpin:{wat_ip}:{QGC_PORT}", tmp_path / "mass.jsonl")
    up = st.start("up", netns_argv(veh, cli_argv(
        "up", "--scenario", scenario, "--vehicles", "2", "--speed", "0", "--zenoh-router", ep,
        "--ground-host", veh_ip, "--insecure", "--gcs", f"udp:{wat_ip}:{QGC_PORT}")))
    # WHEN the two flights end by themselves
    assert wait_exit(up, RUN_S + START_S) == 0, _fail(up, "failed")
    assert up.wait_line(re.compile(rf"ground link udp:{re.escape(veh_ip)}:{GROUND_PORT}"), 1.0), up.lines
    assert stop(rec, signal.SIGINT) == 0, _fail(rec, "bad exit")
    assert stop(lis, signal.SIGINT) == 0, _fail(lis, "bad exit")
    # THEN the watcher saw both vehicles' keys through the router, each at its rate (from
    # when the record's subscription reached the router: `up` does not wait for watchers)
    samples = read_record(tmp_path / "rec.jsonl")
    assert {k.split("/")[1] for k in samples} == {"1", "2"}, sorted(samples)
    mass_est = read_mass_est(tmp_path / "mass.jsonl")
    for sysid in (1, 2):
        for name in ("fcu/adaptation", "fcu/tracking", "fcu/control", "sim/truth"):
            t_us = [s["time_usec"] for s in samples[f"quadsitl/{sysid}/{name}"]]
            assert t_us[-1] >= (DURATION_S - 0.1) * 1e6 and len(t_us) >= 0.5 * DURATION_S * ZENOH_RATE_HZ, name
            assert all(b - a == 1_000_000 // ZENOH_RATE_HZ for a, b in zip(t_us, t_us[1:], strict=False)), name
        # ... and MASS_EST from each ground link equals m_hat on Zenoh at the same sim time
        zenoh = {s["time_usec"]: s["mass_est_kg"] for s in samples[f"quadsitl/{sysid}/fcu/adaptation"]}
        both = [(m["mass_est_kg"], zenoh[m["time_boot_ms"] * 1000]) for m in mass_est
                if m["sysid"] == sysid and m["time_boot_ms"] * 1000 in zenoh]
        assert len(both) >= 30 and all(abs(a - b) <= 2.0**-23 * abs(b) for a, b in both), (sysid, len(both))
        assert abs(both[-1][1] - MASS_AFTER_KG) < 0.02 * MASS_AFTER_KG
