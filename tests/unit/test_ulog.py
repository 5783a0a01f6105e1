"""The ULog writer (contract/ulog.py), read back by pyulog, PX4's own reader (what Flight
Review and ulog2csv use): every message type we write, and the errors it refuses."""

from __future__ import annotations

import io
import struct

import numpy as np
import pytest
from pyulog import ULog

from contract.ulog import SYNC_MAGIC, LogLevel, ULogError, ULogWriter


def _flight_log(path) -> None:
    with ULogWriter(path, start_us=1234) as log:
        log.add_format("vehicle_local_position", [("float", "x"), ("float", "y"), ("float", "z"),
                                                  ("bool", "xy_valid"), ("uint8_t[2]", "_padding0")])
        log.add_format("vehicle_attitude", [("uint64_t", "timestamp"), ("float[4]", "q")])
        log.add_format("quadsitl_adaptation", [("double", "mass_est_kg"), ("char[8]", "law")])
        log.info("sys_name", "quadsitl")
        log.info("ver_data_format", 1, "uint32_t")
        log.info("time_ref_utc", 0)
        log.info_multiple("perf_top", "part one; ")
        log.info_multiple("perf_top", "part two", continued=True)
        log.parameter("MPC_XY_CRUISE", 5.0)
        log.parameter("COM_DISARM_LAND", 2)
        pos = log.subscribe("vehicle_local_position")
        att = log.subscribe("vehicle_attitude")
        att1 = log.subscribe("vehicle_attitude", multi_id=1)
        ad = log.subscribe("quadsitl_adaptation")
        for k in range(5):
            t = 1000 * k
            log.write(pos, t, 0.5 * k, -1.0, -2.0 - k, True, (0, 0))
            log.write(att, t, (1.0, 0.0, 0.0, 0.25 * k))
            log.write(att1, t + 1, (0.0, 1.0, 0.0, 0.0))
            log.write(ad, t, 2.33 + 0.1 * k, "lyapunov")
        log.log(LogLevel.WARNING, 2500, "payload grabbed")
        log.parameter("MPC_XY_CRUISE", 7.5)  # a change in flight
        log.sync()


def test_pyulog_reads_every_message_we_write(tmp_path):
    # GIVEN a log with formats, info, multi-info, parameters, data of two instances, a string, a sync
    path = tmp_path / "f.ulg"
    _flight_log(path)
    # WHEN PX4's reader opens it
    ulog = ULog(str(path))
    # THEN the header, the info and the parameters are what was written
    assert ulog.start_timestamp == 1234
    assert ulog.msg_info_dict["sys_name"] == "quadsitl" and ulog.msg_info_dict["ver_data_format"] == 1
    assert ulog.msg_info_multiple_dict["perf_top"] == [["part one; ", "part two"]]
    assert ulog.initial_parameters["MPC_XY_CRUISE"] == 5.0 and ulog.initial_parameters["COM_DISARM_LAND"] == 2
    # a change in flight is dated by the sample before it (ULog has no time on a 'P')
    assert [(t, n, v) for t, n, v in ulog.changed_parameters] == [(4001, "MPC_XY_CRUISE", 7.5)]
    # ... every sample of every topic and instance, timestamp first
    by = {(d.name, d.multi_id): d.data for d in ulog.data_list}
    pos = by[("vehicle_local_position", 0)]
    assert list(pos["timestamp"]) == [0, 1000, 2000, 3000, 4000]
    np.testing.assert_array_equal(pos["z"], np.float32([-2.0, -3.0, -4.0, -5.0, -6.0]))
    assert list(pos["xy_valid"]) == [1] * 5
    att = by[("vehicle_attitude", 0)]
    np.testing.assert_array_equal(att["q[3]"], np.float32([0.0, 0.25, 0.5, 0.75, 1.0]))
    assert list(by[("vehicle_attitude", 1)]["timestamp"]) == [1, 1001, 2001, 3001, 4001]
    assert by[("quadsitl_adaptation", 0)]["mass_est_kg"][2] == 2.33 + 0.2  # doubles exact
    # ... and the logged string with its level
    (msg,) = ulog.logged_messages
    assert (msg.timestamp, msg.message, msg.log_level) == (2500, "payload grabbed", LogLevel.WARNING)
    # no dropouts, no corruption
    assert ulog.dropouts == [] and not ulog.file_corruption


def test_the_file_starts_as_the_spec_says_and_syncs_with_its_magic(tmp_path):
    path = tmp_path / "f.ulg"
    _flight_log(path)
    raw = path.read_bytes()
    assert raw[:7] == b"ULog\x01\x12\x35" and raw[7] == 1 and struct.unpack("<Q", raw[8:16])[0] == 1234
    size, kind = struct.unpack("<HB", raw[16:19])
    assert (size, chr(kind)) == (40, "B") and raw[19:59] == bytes(40)  # flag bits first, no appended data
    assert raw.endswith(struct.pack("<HB", 8, ord("S")) + SYNC_MAGIC)


def test_it_streams_to_a_file_object_and_leaves_it_open():
    buf = io.BytesIO()
    log = ULogWriter(buf)
    log.add_format("t", [("float", "v")])
    tid = log.subscribe("t")
    before = buf.tell()
    log.write(tid, 5, 1.5)
    # each sample is in the file as it is written: header(3) + msg_id(2) + timestamp(8) + float(4)
    assert buf.tell() - before == 3 + 2 + 8 + 4 == log.bytes_written - before
    log.close()
    assert not buf.closed


@pytest.mark.parametrize(("call", "message"), [
    (lambda w: w.add_format("bad name", [("float", "v")]), "topic name"),
    (lambda w: w.add_format("t", [("float", "v")]), "defined once"),
    (lambda w: w.add_format("u", [("float16", "v")]), "unknown ULog field type"),
    (lambda w: w.add_format("u", [("float", "v"), ("float", "v")]), "each once"),
    (lambda w: w.subscribe("nope"), "no such format"),
    (lambda w: w.write(7, 0, 1.0), "not subscribed"),
    (lambda w: w.write(w.subscribe("t"), 0), "1 values after the timestamp"),
    (lambda w: w.write(w.subscribe("t"), -1, 1.0), "t:"),
    (lambda w: w.info("k", None), "give a str, an int or a float"),
    (lambda w: w.parameter("P", float("nan")) or w.info("n", float("inf"), "int32_t"), "not an integer"),
    (lambda w: w.log(9, 0, "x"), "log level"),
    (lambda w: (w.subscribe("t"), w.info("late", 1)), "definitions come before"),
    (lambda w: w.info("big", "x" * 70000), "at most 65535"),
])
def test_what_the_format_does_not_allow_is_refused_with_the_reason(call, message):
    w = ULogWriter(io.BytesIO())
    w.add_format("t", [("float", "v")])
    with pytest.raises(ULogError, match=message):
        call(w)
