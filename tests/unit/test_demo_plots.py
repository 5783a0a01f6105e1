"""The demo's figures thin their lines (51,000 samples each) without losing what shows.

GIVEN a long noisy signal with a one-sample spike
WHEN it is thinned for a line plot
THEN every kept point is a sample, in time order, the extremes (the spike) and the last sample
are kept, and about 3000 points remain.
"""

import numpy as np


def test_plot_envelope_keeps_every_bucket_extreme(rng):
    from gcs_tools.analysis.demo import _envelope

    t = np.arange(51_001) * 1e-3
    y = np.cumsum(rng.normal(size=t.size))
    y[12_345] = 1e6  # a spike
    tt, yy = _envelope(t, y)
    assert len(tt) < 3200 and np.all(np.diff(tt) >= 0.0)
    assert yy.max() == y.max() and yy.min() == y.min() and tt[-1] == t[-1]
    assert set(yy) <= set(y)
