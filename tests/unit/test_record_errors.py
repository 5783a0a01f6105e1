"""`quadsitl record` to a path it cannot write: one line, exit 2, and no hang (the output is
opened before the Zenoh session, whose subscriber threads would keep the process alive)."""

from __future__ import annotations

import subprocess
import sys


def _record(tmp_path, out: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gcs_tools.cli", "record", "--out", out, "--duration", "30",
         "--zenoh-listen", "tcp/127.0.0.1:0", "--zenoh-connect", "tcp/127.0.0.1:9"],
        capture_output=True, text=True, timeout=20, cwd=tmp_path)


def test_record_to_a_missing_directory_fails_at_once_with_one_line(tmp_path):
    # GIVEN an output in a directory that does not exist
    out = str(tmp_path / "missing" / "dir" / "x.jsonl")
    # WHEN recording to it THEN the command exits 2 within the timeout, one line, no traceback
    proc = _record(tmp_path, out)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("quadsitl: error: record: cannot write --out") and out in lines[0]


def test_record_csv_into_a_missing_directory_fails_the_same_way(tmp_path):
    out = str(tmp_path / "missing" / "x.csv")
    proc = _record(tmp_path, out)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
