"""What every .ulg a demo writes must satisfy (issue 22's done-means), checked on a demo's
run directory by the demo tests (tests/sitl/test_vehicle.py) so no extra flight is flown:

- the released pyulog reads it, and its command-line tools (ulog_info, ulog_params,
  ulog_messages, ulog2csv) succeed on it;
- the byte rules PlotJuggler enforces: the header, the flag-bits message first and 40 bytes
  long, ``uint64_t timestamp`` the first field of every format;
- every topic's timestamps increase;
- m̂ in the ULog equals MASS_EST in the tlog at the same sim time (float32), and
  vehicle_local_position equals flight.csv's position to float32 precision;
- the STATUSTEXTs the tlog saw are logged strings, every parameter has its value.
"""

from __future__ import annotations

import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

F32 = 2.0 ** -23  # float32's relative resolution


def _bin(tool: str) -> str:
    return str(Path(sys.executable).with_name(tool))


def byte_rules(path: Path) -> None:
    """The header, flag bits first (40 bytes), every format's first field uint64_t timestamp."""
    data = path.read_bytes()
    assert data[:7] == b"ULog\x01\x12\x35", "ULog magic"
    size, kind = struct.unpack_from("<HB", data, 16)
    assert (chr(kind), size) == ("B", 40), "the flag-bits message first, 40 bytes"
    at, formats = 16, 0
    while at + 3 <= len(data):
        size, kind = struct.unpack_from("<HB", data, at)
        payload = data[at + 3:at + 3 + size]
        if chr(kind) == "F":
            name, fields = payload.decode().split(":", 1)
            assert fields.startswith("uint64_t timestamp;"), f"{name}: timestamp first, got {fields[:40]}"
            formats += 1
        at += 3 + size
    assert at == len(data), "whole messages to the end"
    assert formats >= 5


def check_demo_ulog(run: Path, *, sensors: bool) -> None:
    from pymavlink import mavutil
    from pyulog import ULog

    path = run / "vehicle.ulg"
    for part in ("fcu.ulg", "sim.ulg", "vehicle.ulg"):
        byte_rules(run / part)
    for tool, extra in (("ulog_info", []), ("ulog_params", []), ("ulog_messages", []),
                        ("ulog2csv", ["-o", str(run / "ulog_csv")])):
        r = subprocess.run([_bin(tool), *extra, str(path)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, f"{tool}: {r.stderr[-500:]}"
    assert len(list((run / "ulog_csv").glob("*.csv"))) >= 15
    log = ULog(str(path))
    topics = {d.name: d for d in log.data_list}
    for name in ("vehicle_local_position", "vehicle_attitude", "vehicle_local_position_setpoint",
                 "vehicle_attitude_setpoint", "vehicle_rates_setpoint", "vehicle_angular_velocity",
                 "vehicle_thrust_setpoint", "vehicle_torque_setpoint", "actuator_motors", "vehicle_status",
                 "vehicle_land_detected", "quadsitl_adaptation", "quadsitl_lockstep",
                 "vehicle_local_position_groundtruth", "vehicle_attitude_groundtruth", "quadsitl_payload_truth"):
        assert name in topics, f"{name} missing: {sorted(topics)}"
    if sensors:
        for name in ("sensor_combined", "estimator_status"):
            assert name in topics, f"{name} missing in sensor mode"
        assert "vehicle_gps_position" in topics or "vehicle_mocap_odometry" in topics
    for d in log.data_list:
        t = d.data["timestamp"]
        assert np.all(np.diff(t.astype(np.int64)) > 0), f"{d.name}: timestamps must increase"
    for key in ("sys_name", "ver_sw", "ver_hw", "sys_os_name", "sys_uuid", "time_ref_utc", "ver_data_format"):
        assert key in log.msg_info_dict, key
    assert "MPC_XY_CRUISE" in log.initial_parameters and "QS_THR_KA" in log.initial_parameters
    # the vehicle was armed, flew and disarmed: PX4's arming states in vehicle_status
    assert set(np.unique(topics["vehicle_status"].data["arming_state"])) == {1, 2}
    assert topics["vehicle_land_detected"].data["landed"].any()
    assert not topics["vehicle_land_detected"].data["landed"].all()

    # m̂ against the tlog's MASS_EST at the same sim time
    ad = topics["quadsitl_adaptation"].data
    m_by_t = dict(zip(ad["timestamp"].tolist(), ad["mass_est_kg"].tolist(), strict=True))
    conn = mavutil.mavlink_connection(str(run / "ground.tlog"))
    matched = 0
    texts = []
    try:
        for _ in range(2_000_000):
            m = conn.recv_match(type=["NAMED_VALUE_FLOAT", "STATUSTEXT"])
            if m is None:
                break
            if m.get_type() == "STATUSTEXT":
                texts.append(m.text)
            elif m.name == "MASS_EST" and m.time_boot_ms * 1000 in m_by_t:
                assert m_by_t[m.time_boot_ms * 1000] == np.float32(m.value), m.time_boot_ms
                matched += 1
    finally:
        conn.close()
    assert matched >= 20, f"only {matched} MASS_EST samples at a logged time"
    logged = [m.message for m in log.logged_messages]
    assert texts and all(any(t in msg for msg in logged) for t in texts), (texts[:5], logged[:5])

    # vehicle_local_position against flight.csv (the fcu's estimate of it, zup) at the same times
    from contract.csvlog import read_array

    header, arr = read_array(str(run / "flight.csv"))
    c = {name: arr[:, k] for k, name in enumerate(header)}
    t_us = np.rint(c["t_s"] * 1e6).astype(np.int64)
    lp = topics["vehicle_local_position"].data
    ok = lp["xy_valid"].astype(bool)
    common, i_csv, i_log = np.intersect1d(t_us, lp["timestamp"].astype(np.int64)[ok], return_indices=True)
    assert len(common) > 100
    for ned, zup, sign in (("x", "x_m_est", 1.0), ("y", "y_m_est", -1.0), ("z", "z_m_est", -1.0)):
        want = sign * c[zup][i_csv]
        got = lp[ned][ok][i_log].astype(np.float64)
        tol = np.maximum(np.abs(want) * 2 * F32, 1e-6)
        assert np.all(np.abs(got - want) <= tol), (ned, float(np.max(np.abs(got - want))))
    assert math.isfinite(float(np.max(lp["z"][ok])))
