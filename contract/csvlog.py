"""Per-period logs as CSV, every float written with repr so a log reads back bit-exact."""

from __future__ import annotations

import csv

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
