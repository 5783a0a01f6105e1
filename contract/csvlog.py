"""Per-period logs as CSV, every float written with repr so a log reads back bit-exact."""

from __future__ import annotations

import csv
import os

import numpy as np


def write_rows(path, columns, rows) -> None:
    """rows: a 2-D array or an iterable of rows of numbers. Each value is written as the
    shortest repr of its float64, which reads back bit for bit. ``path``: a file name, or
    an open text file to append to; ``columns`` None writes no header (a later chunk)."""
    if not isinstance(path, str):
        _write(path, columns, rows)
        return
    with open(path, "w", newline="") as fh:
        _write(fh, columns, rows)


class RowLog:
    """A per-period CSV log streamed to disk as it is made: rows go to a bounded buffer
    (``flush_rows``) written in chunks by ``write_rows``, so memory stays flat however long
    the vehicle runs, and what has been flown is on disk if the process dies. The chunks are
    small (a 37-column fcu row formats in about 24 µs, so 100 rows stall the loop about
    2.4 ms, well inside the lockstep's 20 ms resend; the cost per row is the same as a
    write at exit, now paid while flying).

    Segments: ``new_segment()`` (a sim restart, whose time starts again) closes the current
    file as ``<stem>.segN<suffix>`` (N = 1, 2, ...) and starts ``path`` afresh with its
    header, so ``path`` always holds the latest flight (what ``quadsitl up --out`` joins) and
    nothing earlier is lost. ``rotate_bytes``: a segment that reaches this size starts the
    next one (rotation; None: never).
    """

    def __init__(self, path: str, columns, *, flush_rows: int = 100, rotate_bytes: int | None = None) -> None:
        if rotate_bytes is not None and rotate_bytes <= 0:
            raise ValueError(f"rotate_bytes must be positive, got {rotate_bytes}")
        self.path, self.columns = str(path), tuple(columns)
        self.flush_rows, self.rotate_bytes = flush_rows, rotate_bytes
        self.segments = 0  # earlier segments closed beside path
        self.rows_written = 0
        self._buf: list = []
        self._fh = open(self.path, "w", newline="")  # noqa: SIM115 - closed by close()
        _write(self._fh, self.columns, ())

    def append(self, row) -> None:
        self._buf.append(row)
        if len(self._buf) >= self.flush_rows:
            self.flush()

    def _drain(self) -> None:
        if self._buf:
            _write(self._fh, None, self._buf)
            self.rows_written += len(self._buf)
            self._buf.clear()

    def flush(self) -> None:
        if self._fh is None:
            return
        self._drain()
        self._fh.flush()
        if self.rotate_bytes is not None and self._fh.tell() >= self.rotate_bytes:
            self.new_segment()

    def new_segment(self) -> None:
        """Close this segment beside ``path`` and start ``path`` again (header first)."""
        if self._fh is None:
            return
        self._drain()
        self._fh.close()
        self.segments += 1
        keep_segment(self.path)
        self._fh = open(self.path, "w", newline="")  # noqa: SIM115 - closed by close()
        _write(self._fh, self.columns, ())

    def close(self) -> None:
        if self._fh is None:
            return
        try:
            self._drain()
        finally:
            self._fh.close()
            self._fh = None

    def __len__(self) -> int:
        return self.rows_written + len(self._buf)

    def __enter__(self) -> RowLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def segment_paths(path) -> list[str]:
    """A log's closed segments beside it (``<stem>.segN<suffix>``), in order of N."""
    import glob
    import re

    stem, dot, suffix = str(path).rpartition(".")
    base, tail = (stem, "." + suffix) if dot else (str(path), "")
    found = []
    for f in glob.glob(glob.escape(base) + ".seg*" + glob.escape(tail)):
        m = re.fullmatch(re.escape(base) + r"\.seg(\d+)" + re.escape(tail), f)
        if m:
            found.append((int(m.group(1)), f))
    return [f for _, f in sorted(found)]


def keep_segment(path) -> str | None:
    """Move a log to its next free segment name beside it (one more than any there, so a
    restarted process never overwrites an earlier one's segments); the new name, or None if
    there was no log."""
    if not os.path.exists(path):
        return None
    stem, dot, suffix = str(path).rpartition(".")
    base, tail = (stem, "." + suffix) if dot else (str(path), "")
    existing = segment_paths(path)
    n = 1 + (int(existing[-1][len(base) + 4:len(existing[-1]) - len(tail)]) if existing else 0)
    closed = f"{base}.seg{n}{tail}"
    os.replace(path, closed)
    return closed


def _write(fh, columns, rows) -> None:
    if columns is not None:
        fh.write(",".join(columns) + "\n")
    if isinstance(rows, np.ndarray) and rows.ndim == 2 and rows.dtype == np.float64:
        if rows.shape[0] == 0:
            return
        text = [_column_reprs(np.ascontiguousarray(rows[:, j])) for j in range(rows.shape[1])]
        fh.writelines(",".join(r) + "\n" for r in zip(*text, strict=True))
        return
    if isinstance(rows, np.ndarray):
        rows = rows.tolist()  # Python floats: repr without a per-value numpy conversion
    fh.writelines(",".join(map(repr, map(float, r))) + "\n" for r in rows)


def _column_reprs(col: np.ndarray) -> list[str]:
    """repr of each value of a float64 column. The repr (shortest round trip) is most of a
    log's writing time, so a column of few distinct values (a held parameter, a flag, a
    truth that steps) has each distinct bit pattern formatted once (bits, not values: -0.0
    and 0.0 print apart)."""
    values = col.tolist()
    bits, inverse = np.unique(col.view(np.int64), return_inverse=True)
    if 4 * len(bits) > len(col):
        return list(map(repr, values))
    reprs = list(map(repr, bits.view(np.float64).tolist()))
    return [reprs[i] for i in inverse.tolist()]


def read_rows(path: str) -> tuple[list[str], list[tuple[float, ...]]]:
    with open(path, newline="") as fh:
        r = csv.reader(fh)
        header = next(r)
        return header, [tuple(float(v) for v in row) for row in r]


def read_array(path: str) -> tuple[list[str], np.ndarray]:
    """The header and an (n, columns) float64 array (numpy's C parser: several times faster
    than read_rows on a long log)."""
    with open(path, newline="") as fh:
        header = next(csv.reader(fh))
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=float)
    return header, data.reshape(-1, len(header))
