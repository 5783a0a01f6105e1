"""The paper's metrics: fitness (eq. 38), control effort, and the mass-estimate settling time."""

from __future__ import annotations

import numpy as np

FITNESS_STATES = ("p", "q", "r", "phi", "theta", "x", "y", "z")
STATE_COLUMNS = {
    "x": "x_m", "y": "y_m", "z": "z_m",
    "phi": "phi_rad", "theta": "theta_rad", "psi": "psi_rad",
    "p": "p_radps", "q": "q_radps", "r": "r_radps",
}
EFFORT_COLUMNS = {"u": "u_n", "tau_p": "tau_p_nm", "tau_q": "tau_q_nm", "tau_r": "tau_r_nm"}


def fitness_pct(actual: np.ndarray, desired: np.ndarray) -> float:
    """eq. (38): 100 (1 - ||i_d - i|| / ||i - E(i)||) over the samples given."""
    spread = np.linalg.norm(actual - actual.mean())
    if not np.isfinite(spread) or spread == 0.0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(desired - actual) / spread))


def fitness_table(cols: dict[str, np.ndarray], window_s: tuple[float, float]) -> dict[str, float]:
    t = cols["t_s"]
    sel = (t >= window_s[0] - 1e-9) & (t <= window_s[1] + 1e-9)
    out = {}
    for name in FITNESS_STATES:
        c = STATE_COLUMNS[name]
        out[name] = fitness_pct(cols[c][sel], cols[c + "_d"][sel])
    out["avg"] = float(np.mean([out[n] for n in FITNESS_STATES]))
    return out


def effort_table(cols: dict[str, np.ndarray], dt_s: float) -> dict[str, float]:
    """Time integral of the square of each control signal (held over each period)."""
    return {k: float(np.sum(cols[c][:-1] ** 2) * dt_s) for k, c in EFFORT_COLUMNS.items()}


def settle_time_s(t_s: np.ndarray, est: np.ndarray, true: np.ndarray, after_s: float,
                  tol: float = 0.02) -> float | None:
    """Time from ``after_s`` until |est - true| <= tol |true| for the rest of the run
    (None if it never settles, or the run ends outside the band)."""
    sel = t_s >= after_s - 1e-9
    tt, err = t_s[sel], np.abs(est[sel] - true[sel]) / np.abs(true[sel])
    if len(tt) == 0 or not np.all(np.isfinite(err)) or err[-1] > tol:
        return None
    outside = np.nonzero(err > tol)[0]
    if len(outside) == 0:
        return 0.0
    return float(tt[outside[-1] + 1] - after_s) if outside[-1] + 1 < len(tt) else None
