"""csvlog.write_rows: every value is the repr of its float64, however the array is written.

GIVEN a log with columns of many and of few distinct values (held parameters, flags), signed
zeros, NaN and infinities
WHEN it is written as an array (column by column, each distinct bit pattern formatted once)
THEN the file is byte for byte the row-by-row repr of every value, and reads back bit-exact.
"""

import numpy as np

from contract.csvlog import read_array, write_rows


def test_array_log_is_the_repr_of_every_value(tmp_path, rng):
    n = 5000
    a = np.column_stack([
        rng.normal(size=n) * 10.0 ** rng.integers(-12, 12, size=n),   # all distinct
        np.repeat([2.33, 3.495, 2.33], [2000, 2000, 1000]),             # a truth that steps
        np.where(rng.random(n) < 0.5, 0.0, -0.0),                        # signed zeros
        np.where(rng.random(n) < 0.1, 1.0, 0.0),                          # a flag
        np.full(n, np.nan),
        np.where(rng.random(n) < 0.5, np.inf, -np.inf),
        np.arange(n) * 1e-3,
    ])
    cols = [f"c{i}" for i in range(a.shape[1])]
    write_rows(str(tmp_path / "a.csv"), cols, a)
    expected = ",".join(cols) + "\n" + "".join(",".join(map(repr, r)) + "\n" for r in a.tolist())
    assert (tmp_path / "a.csv").read_text() == expected
    _, back = read_array(str(tmp_path / "a.csv"))
    assert np.array_equal(back.view(np.int64)[:, [0, 1, 2, 3, 5, 6]], a.view(np.int64)[:, [0, 1, 2, 3, 5, 6]])
