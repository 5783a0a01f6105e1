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


DIP_WINDOW_S = 1.0  # z dip: over [t_e, t_e + 1 s)
SETTLED_AFTER_S = 1.0  # m_hat statistics: from t_e + 1 s to the next event
SETTLE_TOL = 0.02


def payload_event_metrics(cols: dict[str, np.ndarray], times_s) -> list[dict]:
    """Per payload event at t_e (the next at t_n, or the run's end): ``kind`` (grab or
    release), ``mass_true_kg`` after it, ``z_dip_mm`` (the extreme of z - z_d over
    [t_e, t_e + 1 s) in the direction the event pushes: the minimum after a grab, the maximum
    after a release, against its mean over the 0.5 s before), ``settle_s`` (until m_hat stays within 2 % up to t_n; None: not by
    then), ``mhat_err_pct`` and ``mhat_std_pct`` (m_hat's mean error and spread over
    [t_e + 1 s, t_n), % of the true mass), ``mseg_kg``, ``mseg_std_kg``, ``mseg_err_pct`` (the
    mass since the event and its std, fcu.core.payload_mass, just before t_n; None without).
    Events after the run's end are left out."""
    t = cols["t_s"]
    # the truth in the setpoints' frame (a GPS estimator moves its origin to its first fix)
    ez = cols["z_m"] - cols.get("z_m_origin", 0.0) - cols["z_m_d"]
    m_hat, m_true = cols["mass_est_kg"], cols["mass_true_kg"]
    times = [te for te in sorted(times_s) if te < t[-1]]  # within the run
    events = []
    for i, te in enumerate(times):
        tn = times[i + 1] if i + 1 < len(times) else float(t[-1]) + 1e-9
        before = m_true[max(0, np.searchsorted(t, te - 1e-9) - 1)]
        k_after = min(len(t) - 1, int(np.searchsorted(t, te + 0.01)))
        mt = float(m_true[k_after])
        seg = (t >= te - 1e-9) & (t < te + DIP_WINDOW_S)
        # against the altitude error's mean over the 0.5 s before: the dip the event caused
        # (on a GPS the truth sits a constant height off the setpoints' frame)
        pre = (t >= te - 0.5) & (t < te - 1e-9)
        offset = float(np.mean(ez[pre])) if pre.any() else 0.0
        dip = None
        if seg.any():
            dip = float((ez[seg].min() if mt >= before else ez[seg].max()) - offset) * 1e3
        cut = t < tn - 1e-9
        settle = settle_time_s(t[cut], m_hat[cut], m_true[cut], te, SETTLE_TOL)
        win = (t >= te + SETTLED_AFTER_S - 1e-9) & (t < tn - 1e-9)
        err = std = None
        if win.any():
            m = m_hat[win]
            err = float((m.mean() / mt - 1.0) * 100.0)
            std = float(m.std() / mt * 100.0)
        # the mass since the event with its std (fcu.core.payload_mass) at the segment's end
        seg_kg = seg_std = seg_err = None
        if "mass_seg_kg" in cols:
            k_end = max(0, int(np.searchsorted(t, tn - 1e-9)) - 1)
            if t[k_end] >= te and np.isfinite(cols["mass_seg_kg"][k_end]):
                seg_kg, seg_std = float(cols["mass_seg_kg"][k_end]), float(cols["mass_seg_std_kg"][k_end])
                seg_err = (seg_kg / mt - 1.0) * 100.0
        events.append({"t_s": te, "mass_true_kg": mt, "kind": "grab" if mt >= before else "release",
                       "z_dip_mm": dip, "settle_s": settle, "mhat_err_pct": err, "mhat_std_pct": std,
                       "mseg_kg": seg_kg, "mseg_std_kg": seg_std, "mseg_err_pct": seg_err})
    return events


INERTIA_TOL = 0.15  # w3_hat within 15 % of the true inertia


def sweep_metrics(cols: dict[str, np.ndarray], sweeps, payload_times_s=(), tol: float = INERTIA_TOL) -> list[dict]:
    """Per system-identification sweep (``sweeps``: fcu.config.ScheduledSweep) on axis a
    (p, q, r for roll, pitch, yaw) started at t_s: its window runs to the next payload event
    (or the run's end), since the inertia it identifies holds until then. ``err_end_pct``:
    w3_hat_a's error against the true inertia at the end of the sweep's record and at the
    window's end (``err_window_end_pct``), % of the truth; ``settle_s``: from t_s until
    |error| <= tol for the rest of the window (None: not by then). Sweeps after the run's
    end are left out."""
    t = cols["t_s"]
    events = sorted(payload_times_s)
    out = []
    for e in sweeps:
        if e.t_s >= t[-1]:
            continue
        a = "pqr"[("roll", "pitch", "yaw").index(e.sweep.axis)]
        est, true = cols[f"w3_hat_{a}"], cols[f"inertia_true_{a}"]
        t_end = next((te for te in events if te > e.t_s), float(t[-1]) + 1e-9)
        cut = t < t_end - 1e-9
        k_rec = min(int(np.searchsorted(t, e.t_s + e.sweep.t_record_s)), int(cut.sum()) - 1)
        k_win = int(cut.sum()) - 1
        out.append({
            "t_s": e.t_s, "axis": e.sweep.axis, "inertia_true_kgm2": float(true[k_rec]),
            "w3_hat_kgm2": float(est[k_rec]), "err_end_pct": float((est[k_rec] / true[k_rec] - 1.0) * 100.0),
            "err_window_end_pct": float((est[k_win] / true[k_win] - 1.0) * 100.0),
            "settle_s": settle_time_s(t[cut], est[cut], true[cut], e.t_s, tol),
        })
    return out
