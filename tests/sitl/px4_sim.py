"""A small simulator that speaks PX4 SITL's simulator_mavlink protocol, for the tests.

It is the TCP server (as Gazebo or jMAVSim are for PX4), or over UDP it sends first. Each
step: HIL_STATE_QUATERNION (ground truth) then HIL_SENSOR (id 0, the lockstep tick), then it
waits for HIL_ACTUATOR_CONTROLS with the same time_usec and the lockstep flag, maps the
normalised commands to thrust with its own motor model, and steps our plant. Its clock
starts at an offset, as a real simulator's may.

usage: python px4_sim.py SCENARIO {tcp|udp} [FCU_PORT] LOG_CSV
"""

import math
import os
import socket
import sys

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from contract.csvlog import write_rows  # noqa: E402
from contract.frames import FlatEarth, quat_from_euler  # noqa: E402
from sim.scenario import load_scenario  # noqa: E402
from sim.simulation import SIM_COLUMNS, Simulation  # noqa: E402

HOME = FlatEarth(47.397742, 8.545594, 488.0)
T_MAX, F = 14.2695, 0.5
T0_US = 1_000_000_000


def main() -> int:
    scenario_path, mode = sys.argv[1], sys.argv[2]
    log = sys.argv[-1]
    sim = Simulation(load_scenario(scenario_path), 1000)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=51)
    mav.robust_parsing = True
    if mode == "tcp":
        srv = socket.socket()
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)
        srv.settimeout(30)
        print(f"px4_sim: listening on tcp:127.0.0.1:{srv.getsockname()[1]}", flush=True)
        conn, _ = srv.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(10)
        send = conn.sendall
        recv = lambda: conn.recv(65536)  # noqa: E731
    else:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.05)
        fcu = ("127.0.0.1", int(sys.argv[3]))
        send = lambda b: sock.sendto(b, fcu)  # noqa: E731
        recv = lambda: sock.recvfrom(65536)[0]  # noqa: E731
    rows, got_hello = [], False
    for _ in range(sim.n_steps + 1):
        s = sim.state()
        euler_ned = (s.euler_zup_rad[0], -s.euler_zup_rad[1], -s.euler_zup_rad[2])
        lat, lon, alt = HOME.geodetic_from_ned((s.pos_zup_m[0], -s.pos_zup_m[1], -s.pos_zup_m[2]))
        v = s.vel_zup_mps
        t_us = T0_US + sim.time_usec
        state = mav.hil_state_quaternion_encode(
            t_us, list(quat_from_euler(euler_ned)), s.rate_flu_radps[0], -s.rate_flu_radps[1],
            -s.rate_flu_radps[2], round(lat * 1e7), round(lon * 1e7), round(alt * 1e3),
            round(v[0] * 100), round(-v[1] * 100), round(-v[2] * 100), 0, 0, 0, 0, -1000).pack(mav)
        sensor = mav.hil_sensor_encode(t_us, 0, 0, -9.8, s.rate_flu_radps[0], -s.rate_flu_radps[1],
                                       -s.rate_flu_radps[2], 0.2, 0.0, 0.4, 1013.0, 0.0, 0.0, 20.0,
                                       0x1FFF, 0).pack(mav)
        rows.append(sim.row())
        controls = None
        for _attempt in range(200):
            send(state + sensor)
            for _read in range(20):
                try:
                    data = recv()
                except TimeoutError:
                    break
                for m in mav.parse_buffer(data) or []:
                    kind = m.get_type()
                    got_hello |= kind == "HEARTBEAT"
                    if kind == "HIL_ACTUATOR_CONTROLS" and m.time_usec == t_us and m.flags & 1:
                        controls = m.controls
                if controls is not None:
                    break
            if controls is not None:
                break
        if controls is None:
            print("px4_sim: FAILED: no HIL_ACTUATOR_CONTROLS", flush=True)
            return 3
        if sim.done:
            break
        thrust = [T_MAX * ((1 - F) * u + F * u * u) for u in controls[0:4]]
        if not all(math.isfinite(x) for x in thrust):
            return 4
        sim.advance(thrust)
    write_rows(log, SIM_COLUMNS, rows)
    print(f"px4_sim: done: {sim.step_index} steps, heartbeat {'seen' if got_hello else 'missing'}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
