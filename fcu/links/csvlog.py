"""Per-period logs as CSV, every float written with repr so a log reads back bit-exact."""

from __future__ import annotations

import csv


def write_rows(path: str, columns, rows) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([repr(float(v)) for v in r])


def read_rows(path: str) -> tuple[list[str], list[tuple[float, ...]]]:
    with open(path, newline="") as fh:
        r = csv.reader(fh)
        header = next(r)
        return header, [tuple(float(v) for v in row) for row in r]
