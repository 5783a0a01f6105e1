"""`quadsitl bench fuzz` (issue 21, item 7) at a small scale: its seeded corpus is hostile and
varied, and the bench's own checks hold on a short flight (the million is the bench's)."""

from __future__ import annotations

from gcs_tools.bench.fuzz import corpus, format_fuzz, run_fuzz


def test_the_corpus_is_seeded_and_covers_the_dialect_both_versions_and_garbage():
    a, b = corpus(3000, seed=5), corpus(3000, seed=5)
    assert a == b and a != corpus(3000, seed=6) and len(a) == 3000
    v2 = [d for d in a if d[:1] == b"\xfd" and len(d) >= 10]
    v1 = [d for d in a if d[:1] == b"\xfe" and len(d) >= 6]
    ids = {int.from_bytes(d[7:10], "little") for d in v2}
    assert len(ids) > 150 and len(v1) > 200  # most of common.xml, and MAVLink 1 frames
    assert len(a) - len(v1) - len(v2) > 200  # random bytes and frames cut before their header


def test_a_small_fuzz_run_leaves_the_flight_byte_identical_and_every_process_up():
    r = run_fuzz(6000, rate_hz=10_000.0, duration_s=4.0)
    print(format_fuzz(r))
    assert r["ok"], r["checks"]
    assert r["sent"] >= 6000 and r["logs_identical"]
    assert r["pair"]["fcu"]["ground_rejected"] > 0 and r["pair"]["sim"]["foreign"] > 0
    assert r["px4"]["udp_rejected"] > 0 and r["px4"]["tcp_rejected"] > 0
