"""The sim's ULog (``sim --ulog FILE``): the truth as PX4 SITL logs it, with the same topic
names and fields, so that ``quadsitl log merge`` can join it to the fcu's flight log (the
fcu never receives the truth, DESIGN 4). Streamed at the fcu log's rate and on its grid of
sim time (``--ulog-rate-hz``, default 100 Hz; 0: every step), in NED/FRD:

- ``vehicle_local_position_groundtruth`` (x, y, z, vx, vy, vz, heading),
  ``vehicle_attitude_groundtruth`` (q), ``vehicle_angular_velocity_groundtruth`` (xyz);
- ``quadsitl_payload_truth`` (the true mass, w1, w2, inertia diagonal),
  ``quadsitl_motors_delivered`` (each motor's thrust, N, PX4's quad-X order),
  ``quadsitl_disturbance`` (the turbulence's vertical force, N zup; the last GPS fix's error, m NED).
"""

from __future__ import annotations

import math
import uuid

from contract.csvlog import keep_segment
from contract.frames import euler_zup_to_ned, flip_yz, quat_from_euler
from contract.ulog import ULogWriter, write_info
from sim.simulation import SIM_COLUMNS

TRUTH_TOPICS: dict[str, list[tuple[str, str]]] = {
    "vehicle_local_position_groundtruth": [("float", "x"), ("float", "y"), ("float", "z"), ("float", "vx"),
                                           ("float", "vy"), ("float", "vz"), ("float", "heading")],
    "vehicle_attitude_groundtruth": [("float[4]", "q")],
    "vehicle_angular_velocity_groundtruth": [("float[3]", "xyz")],
    "quadsitl_payload_truth": [("float", "mass_kg"), ("float[3]", "w1"), ("float[3]", "w2_radps2"),
                               ("float[3]", "inertia_kgm2")],
    "quadsitl_motors_delivered": [("float[4]", "thrust_n")],
    "quadsitl_disturbance": [("float", "force_z_up_n"), ("float[3]", "gps_error_ned_m")],
}


_C = {name: k for k, name in enumerate(SIM_COLUMNS)}
_POS = slice(_C["x_m"], _C["z_m"] + 1)
_EULER = slice(_C["phi_rad"], _C["psi_rad"] + 1)
_RATE = slice(_C["p_radps"], _C["r_radps"] + 1)
_PAYLOAD = slice(_C["mass_true_kg"], _C["inertia_true_r"] + 1)
_MOTORS = slice(_C["motor1_n"], _C["motor4_n"] + 1)
_GPS_ERR = slice(_C["gps_err_x_m"], _C["gps_err_z_m"] + 1)
_FZ = _C["dist_force_z_n"]


class TruthLog:
    """A sim monitor (``step(sim)`` after each step) writing the truth to ``path``."""

    def __init__(self, path, sysid: int = 1, rate_hz: float = 100.0, rotate_bytes: int | None = None) -> None:
        if not (rate_hz >= 0.0 and math.isfinite(rate_hz)):
            raise ValueError(f"the log rate must be >= 0 Hz (0: every step), got {rate_hz!r}")
        if rotate_bytes is not None and rotate_bytes <= 0:
            raise ValueError(f"rotate_bytes must be positive, got {rotate_bytes}")
        self.path, self.sysid, self.rotate_bytes = str(path), sysid, rotate_bytes
        self.segments = 0
        # on the fcu's grid (fcu.logger): every interval_us of sim time from 0 (0: every step)
        self.interval_us = round(1e6 / rate_hz) if rate_hz > 0 else 0
        self._due_us = 0
        self._open()

    def _open(self) -> None:
        self.log = log = ULogWriter(self.path)
        for name, fields in TRUTH_TOPICS.items():
            log.add_format(name, fields)
        write_info(log, sys_uuid=f"quadsitl-sim-{self.sysid}-{uuid.uuid4().hex[:12]}",
                   extra={"quadsitl_source": "sim", "quadsitl_segment": self.segments})
        self._p = {name: log.packer(log.subscribe(name)) for name in TRUTH_TOPICS}

    def step(self, sim) -> None:
        p, t = self._p, sim.time_usec
        if t < self._due_us:
            return
        self._due_us = t - t % self.interval_us + self.interval_us if self.interval_us else t
        r = sim.row()
        euler = euler_zup_to_ned(r[_EULER])
        p["vehicle_local_position_groundtruth"](t, *flip_yz(r[_POS]), *flip_yz(sim.plant.vel_zup_mps), euler[2])
        p["vehicle_attitude_groundtruth"](t, *quat_from_euler(euler))
        p["vehicle_angular_velocity_groundtruth"](t, *flip_yz(r[_RATE]))
        p["quadsitl_payload_truth"](t, *r[_PAYLOAD])
        p["quadsitl_motors_delivered"](t, *r[_MOTORS])
        p["quadsitl_disturbance"](t, r[_FZ], *flip_yz(r[_GPS_ERR]))
        if self.rotate_bytes is not None and self.log.bytes_written >= self.rotate_bytes:
            self.log.close()  # rotation: this file becomes the next segment beside it
            self.segments += 1
            keep_segment(self.path)
            self._open()

    def close(self) -> None:
        self.log.close()
