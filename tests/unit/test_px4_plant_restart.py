"""The PX4-plant client's restart policy, sans I/O (issue 21): a restart is a time that goes
back a long way (a new run), not a datagram a few steps late (UDP reordering) and not a new
source address."""

from __future__ import annotations

import types

from contract.codec import Codec
from contract.codec import mavlink as M
from fcu.links.px4_sim_link import RESTART_BACK_US, Px4Motors, Px4PlantClient


class _Tick:
    """The vehicle tick as the client uses it: steps counted, resets counted."""

    config = types.SimpleNamespace(inner_period_us=4000)

    def __init__(self) -> None:
        self.steps, self.resets = [], 0

    def step(self, state, t_us):
        self.steps.append(t_us)
        return types.SimpleNamespace(motor_thrust_n=(1.0, 1.0, 1.0, 1.0))

    def reset(self) -> None:
        self.resets += 1

    def row(self):
        return (0.0,)


def _sim_frames(t_us: int) -> bytes:
    mav = M.MAVLink(None, srcSystem=1, srcComponent=51)
    state = mav.hil_state_quaternion_encode(t_us, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 473977420, 85455940, 488000,
                                            0, 0, 0, 0, 0, 0, 0, -1000).pack(mav)
    sensor = mav.hil_sensor_encode(t_us, 0, 0, -9.81, 0, 0, 0, 0, 0, 0, 0, 0, 0, 25.0, 7 | 56, 0).pack(mav)
    return state + sensor


def _client():
    tick = _Tick()
    return Px4PlantClient(tick, Codec(1, 1), Px4Motors(thrust_max_n=10.0)), tick


def test_a_reordered_hil_sensor_is_stale_not_a_restart():
    client, tick = _client()
    for t in (4000, 8000, 12000):
        assert client.received(_sim_frames(t), stream=False)
    # WHEN a datagram one step late arrives (UDP reordering)
    assert client.received(_sim_frames(8000), stream=False) == b""
    # THEN it is dropped and counted; the flight goes on from where it was
    assert client.stale == 1 and client.restarts == 0 and tick.resets == 0
    assert client.received(_sim_frames(16000), stream=False)
    assert tick.steps == [0, 4000, 8000, 12000]


def test_a_time_that_goes_back_a_long_way_is_a_restart():
    client, tick = _client()
    t = 4000
    for _ in range(200):  # 0.8 s of a first run
        client.received(_sim_frames(t), stream=False)
        t += 4000
    # WHEN the simulator starts again from its beginning
    assert t - 4000 > RESTART_BACK_US
    client.received(_sim_frames(4000), stream=False)
    client.received(_sim_frames(8000), stream=False)
    # THEN the flight starts over: reset, flown from its first full state on
    assert client.restarts == 1 and tick.resets == 1 and tick.steps[-1] == 0


def test_a_new_connection_restarts_the_flight_at_its_first_message_not_before():
    # GIVEN a flight flown on one connection
    client, tick = _client()
    for t in (4000, 8000, 12000):
        client.received(_sim_frames(t), stream=True)
    # WHEN the shell connects again and the connection says nothing (a simulator's listening
    # socket still open while it exits: connected, then closed) ...
    client.reconnected()
    assert client.received(b"", stream=True) == b""
    # THEN nothing is reset; the next connection's first message starts the new flight
    assert client.restarts == 0 and tick.resets == 0
    client.reconnected()
    assert client.received(_sim_frames(4000), stream=True)  # flown from its first state
    assert client.restarts == 1 and tick.resets == 1 and tick.steps[-1] == 0
