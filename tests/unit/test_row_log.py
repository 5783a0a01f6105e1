"""contract.csvlog.RowLog: per-period logs streamed to disk through a bounded buffer, in
segments (a sim restart, a rotation), read back bit for bit."""

from __future__ import annotations

import math

import pytest

from contract.csvlog import RowLog, read_rows, write_rows


def _rows(n: int, t0: int = 0):
    return [(float(t0 + k), math.pi * k, -0.0 if k % 2 else 1e-300) for k in range(n)]


def test_rows_reach_the_disk_as_they_are_made_and_memory_stays_bounded(tmp_path):
    # GIVEN a log flushed every 100 rows
    path = tmp_path / "log.csv"
    log = RowLog(str(path), ("t", "a", "b"), flush_rows=100)
    # WHEN 10 050 rows go in
    for r in _rows(10_050):
        log.append(r)
        assert len(log._buf) < 100  # never more than one chunk in memory
    # THEN every full chunk is on disk before the log is closed ...
    _, on_disk = read_rows(str(path))
    assert len(on_disk) == 10_000 and len(log) == 10_050
    log.close()
    # ... and all of them after, the same bytes as write_rows of the whole list
    ref = tmp_path / "ref.csv"
    write_rows(str(ref), ("t", "a", "b"), _rows(10_050))
    assert path.read_bytes() == ref.read_bytes()


def test_a_new_segment_keeps_the_flight_before_it(tmp_path):
    # GIVEN a log with 250 rows of a first flight
    path = tmp_path / "fcu_log.csv"
    with RowLog(str(path), ("t", "a", "b"), flush_rows=100) as log:
        for r in _rows(250):
            log.append(r)
        # WHEN the sim restarts (time starts again) and a second flight is logged
        log.new_segment()
        for r in _rows(30):
            log.append(r)
    # THEN the first flight is beside the log, whole, and the log holds the second
    header, first = read_rows(str(tmp_path / "fcu_log.seg1.csv"))
    assert header == ["t", "a", "b"] and first == _rows(250)
    assert read_rows(str(path))[1] == _rows(30)
    assert log.segments == 1


def test_rotation_starts_a_segment_past_its_size_and_loses_no_row(tmp_path):
    path = tmp_path / "sim_log.csv"
    with RowLog(str(path), ("t", "a", "b"), flush_rows=50, rotate_bytes=20_000) as log:
        for r in _rows(3_000):
            log.append(r)
    segs = sorted(tmp_path.glob("sim_log.seg*.csv"), key=lambda p: int(p.name.split(".seg")[1].split(".")[0]))
    assert len(segs) == log.segments >= 3
    assert all(p.stat().st_size < 20_000 + 5_000 for p in segs)  # a chunk past the limit at most
    got = [row for p in [*segs, path] for row in read_rows(str(p))[1]]
    assert got == _rows(3_000)


def test_a_bad_rotation_size_is_refused(tmp_path):
    with pytest.raises(ValueError, match="rotate_bytes"):
        RowLog(str(tmp_path / "x.csv"), ("t",), rotate_bytes=0)


def test_a_restarted_process_keeps_every_earlier_segment(tmp_path):
    # GIVEN a first process whose log has one closed segment and a current file
    from contract.csvlog import keep_segment, segment_paths

    path = tmp_path / "fcu_log.csv"
    with RowLog(str(path), ("t", "a", "b")) as log:
        for r in _rows(5):
            log.append(r)
        log.new_segment()
        for r in _rows(7, 100):
            log.append(r)
    # WHEN it dies, `up` keeps its log as the next segment and a new process logs, and restarts
    assert keep_segment(str(path)).endswith("fcu_log.seg2.csv")
    with RowLog(str(path), ("t", "a", "b")) as log:
        for r in _rows(3, 200):
            log.append(r)
        log.new_segment()  # its own sim restart: seg3, not its own first
        for r in _rows(2, 300):
            log.append(r)
    # THEN every flight is there, in order (seg1 .. seg3, then the log itself), none overwritten
    segs = segment_paths(str(path))
    assert [p.rsplit("/", 1)[1] for p in segs] == ["fcu_log.seg1.csv", "fcu_log.seg2.csv", "fcu_log.seg3.csv"]
    got = [row for p in [*segs, str(path)] for row in read_rows(p)[1]]
    assert got == _rows(5) + _rows(7, 100) + _rows(3, 200) + _rows(2, 300)
    assert keep_segment(str(tmp_path / "none.csv")) is None
