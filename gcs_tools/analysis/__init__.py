"""Analysis and reports: the paper's comparison, the demo, metrics, plots, sweeps."""
