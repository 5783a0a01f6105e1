"""The figures of a flight, each defined once (README "Metrics"): payload-event detection,
m_hat's settling time, the altitude dip, m_hat's mean error and spread, the control effort
and the fitness (eq. 38), the peak tilt, and the inertia estimate after an identification
sweep. The demo summary, `quadsitl paper`, the benches and the campaign rows all read them
from here, with the windows below.

Pure: the COLUMNS of a flight table (gcs_tools.inproc_runner: ``t_s``, the truth, the setpoints,
the estimates; one row per control period) in, numbers out.
"""

from __future__ import annotations

import enum
import math
from dataclasses import asdict, dataclass

import numpy as np

FITNESS_STATES = ("p", "q", "r", "phi", "theta", "x", "y", "z")
STATE_COLUMNS = {
    "x": "x_m", "y": "y_m", "z": "z_m",
    "phi": "phi_rad", "theta": "theta_rad", "psi": "psi_rad",
    "p": "p_radps", "q": "q_radps", "r": "r_radps",
}
EFFORT_COLUMNS = {"u": "u_n", "tau_p": "tau_p_nm", "tau_q": "tau_q_nm", "tau_r": "tau_r_nm"}
EFFORT_KEYS = (*EFFORT_COLUMNS, "tau")

SETTLE_TOL = 0.02
"""m_hat is settled within +-2 % of the true mass: the band the demo, the paper's comparison
and the campaigns judge the mass estimate by (a 2 % mass error is a 2 % thrust error)."""

DIP_WINDOW_S = 1.0
"""The dip is looked for over [t_e, t_e + 1 s). The sag a payload event causes peaks within
it: 0.13 s after the grab and the release for the nested adaptive controller in the demo and on sensors. A longer window
lets in what the event did not cause: on a GPS the receiver's drift (a bias correlated over
12 s: the demo's old 3 s window read 58 mm where the flown state dipped 4 mm), in turbulence
the gusts, on a scripted reference the next manoeuvre. For a slow estimator (px4's
hover-thrust EKF takes seconds) the sag still grows after it: the figure is the first second's."""

DIP_BASELINE_S = 0.5
"""The dip is measured against the mean altitude error over the 0.5 s before the event: it
removes a constant offset (on a GPS the origin's height error, metres) without reaching back
into the manoeuvre before it (the demo holds its point about 3 s before each event)."""

SETTLED_AFTER_S = 1.0
"""m_hat's mean error, spread and worst error are taken from t_e + 1 s to the segment's end:
m_hat settles within 2 % in 0.1-0.4 s in every figure of the README, so from 1 s on they
describe the settled estimate, not its convergence (issue 20's target: within 2 % within
1.0 s). Also where the demo's hold statistics start."""

TOUCHDOWN_GUARD_S = 2.0
"""A flight that lands and disarms is judged up to 2 s before the disarm: the touchdown's
ground reaction is not a mass (it froze the sensor demo's m_hat in its band, a "settling"
17 s after the release), and it comes about 1.5 s before the disarm (the land detector's
land_confirm_s 0.3 s plus disarm_after_land_s 1.0 s, fcu.vehicle.commander_config, after the last
8 cm of descent)."""

INERTIA_TOL = 0.15
"""w3_hat within 15 % of the true inertia: an identification sweep's settling band."""


class EventKind(enum.StrEnum):
    GRAB = "grab"  # the true mass went up
    RELEASE = "release"  # ... down


@dataclass(frozen=True, slots=True)
class PayloadEvent:
    """A change of the true mass and the part of the flight judged by it.

    ``start`` is the index of the first sample with the new mass (its time ``t_s``), ``stop``
    one past the segment's last: the next event's start, or the end of the flight judged
    (judged_until_s).
    """

    start: int
    stop: int
    t_s: float
    mass_before_kg: float
    mass_after_kg: float

    @property
    def kind(self) -> EventKind:
        return EventKind.GRAB if self.mass_after_kg > self.mass_before_kg else EventKind.RELEASE


def judged_until_s(landed_disarmed_s: float | None) -> float | None:
    """The end of the flight its payload events are judged over: TOUCHDOWN_GUARD_S before a
    disarm after landing; None (the run's end) for a flight that did not land."""
    return None if landed_disarmed_s is None else landed_disarmed_s - TOUCHDOWN_GUARD_S


def payload_events(cols: dict[str, np.ndarray], end_s: float | None = None) -> list[PayloadEvent]:
    """The payload events of a flight table: every sample where the true mass
    (``mass_true_kg``, the sim's) differs from the one before. One detection for a scheduled
    event and the gripper's alike: a scenario's event at t_e shows as the first sample at
    t = t_e. Samples from ``end_s`` on (judged_until_s) are not judged; an event there is
    left out, as one after the run's end."""
    t, m = cols["t_s"], cols["mass_true_kg"]
    n = len(t) if end_s is None else int(np.searchsorted(t, end_s - 1e-9))
    starts = [int(i) + 1 for i in np.nonzero(np.diff(m[:n]) != 0.0)[0]]
    return [PayloadEvent(i, starts[k + 1] if k + 1 < len(starts) else n, float(t[i]), float(m[i - 1]), float(m[i]))
            for k, i in enumerate(starts)]


def settle_time_s(t_s: np.ndarray, est: np.ndarray, true: np.ndarray, after_s: float,
                  tol: float = SETTLE_TOL) -> float | None:
    """Time from ``after_s`` until |est - true| <= tol |true| for the rest of the samples
    given: the first sample of the last stay in the band. None if the samples end outside
    it (never settled, or left again), or an error is not finite; 0.0 if never outside."""
    sel = t_s >= after_s - 1e-9
    tt, err = t_s[sel], np.abs(est[sel] - true[sel]) / np.abs(true[sel])
    if len(tt) == 0 or not np.all(np.isfinite(err)) or err[-1] > tol:
        return None
    outside = np.nonzero(err > tol)[0]
    if len(outside) == 0:
        return 0.0
    return float(tt[outside[-1] + 1] - after_s) if outside[-1] + 1 < len(tt) else None


def z_dip_mm(t_s: np.ndarray, z_err_m: np.ndarray, ev: PayloadEvent) -> float | None:
    """The dip of the altitude error ``z_err_m`` (z - z_d, m) after ``ev``: its extreme over
    [t_e, t_e + DIP_WINDOW_S) (within the event's segment) in the direction the event pushes
    (the minimum after a grab, the maximum after a release) against its mean over the
    DIP_BASELINE_S before; signed, mm (a grab's sag is negative). None without a finite sample."""
    te = ev.t_s
    ok = np.isfinite(z_err_m)
    idx = np.arange(len(t_s))
    seg = ok & (t_s >= te - 1e-9) & (t_s < te + DIP_WINDOW_S) & (idx < ev.stop)
    if not seg.any():
        return None
    pre = ok & (t_s >= te - DIP_BASELINE_S) & (t_s < te - 1e-9)
    offset = float(np.mean(z_err_m[pre])) if pre.any() else 0.0
    extreme = z_err_m[seg].min() if ev.kind is EventKind.GRAB else z_err_m[seg].max()
    return float(extreme - offset) * 1e3


def z_error_m(cols: dict[str, np.ndarray], z_col: str = "z_m") -> np.ndarray:
    """z - z_d in the setpoints' frame (m): the truth less the fcu's local origin (a GPS
    estimator moves it to its first fix; zero otherwise), or an estimate (``z_m_est``) as is."""
    z = cols[z_col] - cols.get("z_m_origin", 0.0) if z_col == "z_m" else cols[z_col]
    return z - cols["z_m_d"]


@dataclass(frozen=True, slots=True)
class EventMetrics:
    """The figures of one payload event (README "Metrics"); None where there is no sample
    to say. mseg_*: the mass since the event (fcu.core.payload_mass) and its std at the
    segment's last sample, and its error (None without that measurement)."""

    t_s: float
    kind: EventKind
    mass_before_kg: float
    mass_after_kg: float
    z_dip_mm: float | None
    settle_s: float | None
    first_within_s: float | None
    mhat_err_pct: float | None
    mhat_std_pct: float | None
    mhat_max_err_pct: float | None
    mseg_kg: float | None
    mseg_std_kg: float | None
    mseg_err_pct: float | None

    def as_dict(self) -> dict:
        return asdict(self)


def mhat_stats_pct(t_s: np.ndarray, m_hat: np.ndarray, ev: PayloadEvent) -> tuple[float | None, ...]:
    """m_hat's mean error, standard deviation and largest |error| over [t_e + SETTLED_AFTER_S,
    the segment's end), % of the true mass; Nones without a sample there."""
    i, j = ev.start, ev.stop
    win = t_s[i:j] >= ev.t_s + SETTLED_AFTER_S - 1e-9
    if not win.any():
        return None, None, None
    m, mt = m_hat[i:j][win], ev.mass_after_kg
    return (float((m.mean() / mt - 1.0) * 100.0), float(m.std() / mt * 100.0),
            float(np.max(np.abs(m - mt)) / mt * 100.0))


def _segment_mass(cols: dict[str, np.ndarray], ev: PayloadEvent) -> tuple[float | None, ...]:
    if "mass_seg_kg" not in cols:
        return None, None, None
    k = ev.stop - 1
    seg_kg, seg_std = float(cols["mass_seg_kg"][k]), float(cols["mass_seg_std_kg"][k])
    if not math.isfinite(seg_kg):
        return None, None, None
    return seg_kg, seg_std, (seg_kg / ev.mass_after_kg - 1.0) * 100.0


def event_metrics(cols: dict[str, np.ndarray], ev: PayloadEvent) -> EventMetrics:
    """The figures of ``ev`` (payload_events) in the flight table ``cols``."""
    t, m_hat = cols["t_s"], cols["mass_est_kg"]
    i, j = ev.start, ev.stop
    seg_t, seg_m, seg_true = t[i:j], m_hat[i:j], cols["mass_true_kg"][i:j]
    inside = np.nonzero(np.abs(seg_m - seg_true) / np.abs(seg_true) <= SETTLE_TOL)[0]
    err, std, worst = mhat_stats_pct(t, m_hat, ev)
    return EventMetrics(
        t_s=ev.t_s, kind=ev.kind, mass_before_kg=ev.mass_before_kg, mass_after_kg=ev.mass_after_kg,
        z_dip_mm=z_dip_mm(t, z_error_m(cols), ev),
        settle_s=settle_time_s(seg_t, seg_m, seg_true, ev.t_s),
        first_within_s=float(seg_t[inside[0]] - ev.t_s) if len(inside) else None,
        mhat_err_pct=err, mhat_std_pct=std, mhat_max_err_pct=worst,
        **dict(zip(("mseg_kg", "mseg_std_kg", "mseg_err_pct"), _segment_mass(cols, ev), strict=True)))


def payload_event_metrics(cols: dict[str, np.ndarray], end_s: float | None = None) -> list[EventMetrics]:
    """event_metrics of every payload event of the flight judged up to ``end_s``
    (judged_until_s; None: the run's end)."""
    return [event_metrics(cols, ev) for ev in payload_events(cols, end_s)]


def fitness_pct(actual: np.ndarray, desired: np.ndarray) -> float:
    """eq. (38): 100 (1 - ||i_d - i|| / ||i - E(i)||) over the samples given."""
    spread = np.linalg.norm(actual - actual.mean())
    if not np.isfinite(spread) or spread == 0.0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(desired - actual) / spread))


def fitness_table(cols: dict[str, np.ndarray], window_s: tuple[float, float]) -> dict[str, float]:
    """eq. (38) per state of FITNESS_STATES over the samples in ``window_s`` (the scenario's
    ``[metrics] fitness_window_s``, both ends included) and their average (``avg``)."""
    t = cols["t_s"]
    sel = (t >= window_s[0] - 1e-9) & (t <= window_s[1] + 1e-9)
    out = {}
    for name in FITNESS_STATES:
        c = STATE_COLUMNS[name]
        out[name] = fitness_pct(cols[c][sel], cols[c + "_d"][sel])
    out["avg"] = float(np.mean([out[n] for n in FITNESS_STATES]))
    return out


def effort_table(cols: dict[str, np.ndarray], dt_s: float) -> dict[str, float]:
    """Table 3's control effort over the whole run: the time integral of the square of u and
    of each torque, each sample held for its period ``dt_s``; ``tau`` the torques' total."""
    out = {k: float(np.sum(cols[c][:-1] ** 2) * dt_s) for k, c in EFFORT_COLUMNS.items()}
    out["tau"] = out["tau_p"] + out["tau_q"] + out["tau_r"]
    return out


def tilt_deg(cols: dict[str, np.ndarray]) -> np.ndarray:
    """The tilt of the body's z axis from the vertical, acos(cos phi cos theta), per sample."""
    return np.degrees(np.arccos(np.clip(np.cos(cols["phi_rad"]) * np.cos(cols["theta_rad"]), -1.0, 1.0)))


def finite_or_none(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def run_metrics(cols: dict[str, np.ndarray], fitness_window_s: tuple[float, float], dt_s: float,
                end_s: float | None = None) -> dict:
    """The figures of one run, as the robustness bench and the campaign rows give them:
    ``fitness_avg_pct`` and ``fitness_pct`` (eq. 38 over ``fitness_window_s``; NaN -> None),
    ``events`` (payload_event_metrics up to ``end_s``, as dicts), ``peak_tilt_deg`` over the
    run, ``effort`` (effort_table)."""
    fit = fitness_table(cols, fitness_window_s)
    return {"fitness_avg_pct": finite_or_none(fit["avg"]),
            "fitness_pct": {k: finite_or_none(v) for k, v in fit.items()},
            "events": [e.as_dict() for e in payload_event_metrics(cols, end_s)],
            "peak_tilt_deg": float(np.max(tilt_deg(cols))), "effort": effort_table(cols, dt_s)}


def sweep_metrics(cols: dict[str, np.ndarray], sweeps, tol: float = INERTIA_TOL) -> list[dict]:
    """Per system-identification sweep (``sweeps``: fcu.config.ScheduledSweep) on axis a
    (p, q, r for roll, pitch, yaw) started at t_s: its window runs to the next payload event
    (payload_events) or the run's end, since the inertia it identifies holds until then.
    ``err_end_pct``: w3_hat_a's error against the true inertia at the end of the sweep's
    record and at the window's end (``err_window_end_pct``), % of the truth; ``settle_s``:
    from t_s until |error| <= tol for the rest of the window (None: not by then). Sweeps
    after the run's end are left out."""
    t = cols["t_s"]
    events = [ev.t_s for ev in payload_events(cols)]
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
