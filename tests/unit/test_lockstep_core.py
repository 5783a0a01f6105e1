"""The lockstep client and server, sans I/O: datagrams pumped between two in-memory peers."""

import dataclasses

from contract.codec import Codec
from fcu.autopilot import Autopilot
from fcu.flight import FlightCore
from fcu.links.lockstep_client import LockstepClient
from gcs_tools.inproc_runner import scenario_config
from sim.lockstep_server import LockstepServer
from sim.scenario import load_scenario
from sim.simulation import Simulation


def _pair(duration_s=0.05, reset_counter=5):
    sc = dataclasses.replace(load_scenario("practical"), duration_s=duration_s,
                             fitness_window_s=(0.0, duration_s))
    cfg, ref = scenario_config(sc)
    server = LockstepServer(Simulation(sc, cfg.inner_period_us), Codec(1, 200),
                            reset_counter=reset_counter, resend_s=0.01)
    client = LockstepClient(Autopilot(FlightCore(cfg), ref), Codec(1, 1), record=True)
    return server, client


def _pump(server, client, mangle=lambda d: [d], max_rounds=10_000):
    now = 0.0
    for _ in range(max_rounds):
        if server.done:
            return
        for d in server.poll(now):
            for d2 in mangle(d):
                for reply in client.datagram_received(d2):
                    for r2 in mangle(reply):
                        server.datagram_received(r2, now)
        now += 0.011  # past the resend timeout: every silence is healed by a resend
    raise AssertionError("did not finish")


def test_in_memory_lockstep_matches_and_survives_duplicates_and_garbage():
    ref_server, ref_client = _pair()
    _pump(ref_server, ref_client)
    server, client = _pair()
    toggle = {"n": 0}

    def mangle(d):
        toggle["n"] += 1
        if toggle["n"] % 7 == 0:
            return []  # lost: healed by the resend
        if toggle["n"] % 5 == 0:
            return [d, d, b"\xfd\x09garbage", d[:-3]]  # duplicated, hostile, truncated
        return [d]

    _pump(server, client, mangle)
    assert server.failure is None and server.stats.resends > 0
    assert client.stats.duplicates > 0 and client.codec.rejected > 0
    assert server.rows == ref_server.rows
    assert client.rows == ref_client.rows
    assert client.stats.steps == ref_client.stats.steps == 51


def test_new_reset_counter_resets_the_core():
    server, client = _pair(0.01, reset_counter=1)
    _pump(server, client)
    assert client.stats.steps == 11
    server2, _ = _pair(0.01, reset_counter=2)
    _pump(server2, client)
    assert client.stats.restarts == 1 and client.stats.steps == 22 and len(client.rows) == 11


def test_the_lockstep_floor_bench_pair_steps():
    # GIVEN the floor bench's stand-ins (no physics, no control) behind the real link ends
    from gcs_tools.bench.lockstep import _NullCore, _NullSimulation

    server = LockstepServer(_NullSimulation(20, 1000), Codec(1, 200), reset_counter=1, resend_s=0.01)
    client = LockstepClient(Autopilot(_NullCore()), Codec(1, 1))
    # WHEN they are pumped THEN every step is taken once: the stand-ins still fit the real ends
    _pump(server, client)
    assert (server.stats.steps, client.stats.steps, client.stats.duplicates) == (20, 21, 0)


class _NoFixYet:
    """A vehicle tick whose estimator has no fix for its first ``n`` measurements."""

    def __init__(self, n: int) -> None:
        self.n, self.calls, self.resets = n, 0, 0

    def estimate(self, meas):
        self.calls += 1
        return None if self.calls <= self.n else ("state at", meas.time_usec)

    def reset(self) -> None:
        self.resets += 1


def test_wall_clock_sensor_mode_survives_a_first_fix_later_than_the_link_timeout():
    # GIVEN --clock wall in sensor mode, the estimator without a fix for three datagrams
    logs = []
    client = LockstepClient(_NoFixYet(3), Codec(1, 1), step_on_receive=False, log=logs.append)
    meas = [type("Meas", (), {"time_usec": t})() for t in (1000, 2000, 3000, 4000, 5000)]
    client._on_odometry(meas[0], None, 0)
    assert client.latest_state is None and client.last_time_usec == 1000  # alive, no state
    # WHEN the watchdog declares the link lost before the first fix, and datagrams go on
    client.link_lost = True
    for m in meas[1:]:
        client._on_odometry(m, None, 0)
    # THEN no comparison with a missing time (it raised TypeError on every datagram), no
    # restart, and the state follows the estimator once it has a fix
    assert not client.link_lost and client.stats.restarts == 0
    assert client.latest_state == ("state at", 5000) and client.last_time_usec == 5000
    # ... and a time that goes back after a lost link is a restart
    client.link_lost = True
    client._on_odometry(meas[0], None, 0)
    assert client.stats.restarts == 1 and client.autopilot.resets == 1
