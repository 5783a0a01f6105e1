"""The mass since the last payload event, with its standard deviation (issue 20, item 6).

The adaptive law's m_hat (Theorem 1) is fast and flies the vehicle; it answers "how heavy is
it now", noisily. This answers what a user asks after a pickup: "how heavy is it, and how
sure are you". Sans I/O, on sim time, pure Python at a block rate (BLOCK 50 Hz).

The measurement. Over each block the vehicle's vertical force balance is

    m (z'' + g) = T cos(phi) cos(theta) + D_z + F

with T the collective thrust (the commands sent through the fcu's own first-order motor model,
the lag compensator's time constant, averaged over the block), D_z the vertical drag the airframe's identified model
predicts (kernel.drag_force_z, the thrust law's own), z'' + g the vertical specific force
(the accelerometer, bias-corrected, rotated to the world; on the exact state the velocity's
difference over the block) and F what no model knows: the vertical gusts through the rotors'
axial drag (DESIGN 7b). So y = (T c + D_z) / (z'' + g) is a measurement of the mass whose
error is F / (z'' + g): independent of the adaptive law and with no transient of its own
after an event but the motors' response (GUARD_S left out).

The segment. A payload event starts a new segment: the gripper channel changing (the fcu
knows when it grabs or releases), or a jump in y (a payload the fcu was not told of:
``PayloadMass._detect_step``, the means of DETECT_S before and after against how fast the
disturbance itself changes). The estimate is the mean of y over the
segment since the event (after GUARD_S).

Its uncertainty. The disturbance in y is taken as a first-order (Ornstein-Uhlenbeck) process
of variance sigma_c^2 and correlation time tau (the gusts) plus white noise sigma_w^2 per block
(the accelerometer, what the thrust model misses). The mean of N blocks (a window T) has

    var = sigma_c^2 g(T / tau) + sigma_w^2 / N,   g(x) = 2 (x - 1 + e^-x) / x^2

(g -> 1 for T << tau, -> 2 tau / T for T >> tau: the bound sigma_F / (m g) sqrt(2 tau / T)).
sigma_c, tau and sigma_w are measured from the data: the blocks' deviations from their own
segment's mean over the last HISTORY_S (pooled across segments: the air, not the payload, sets
them), their autocovariances at the lags STATS_LAGS_S (the white part has none) giving tau and
sigma_c, their variance sigma_w; each corrected for the segments' finite length (the same g).
A few seconds of history are few independent samples: tau is drawn towards PRIOR_TAU_S and the
std reported is widened to the Student t of those samples (``_update_statistics``). Until
there is enough history a prior of PRIOR_STD relative per block and PRIOR_TAU_S stands in.

Not modelled: a thrust model error (the thrust is the command; a propeller that gives less
than the model says biases y and m_hat alike) and the drag model's own error (realistic
gives it the plant's coefficients).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

BLOCK_S = 0.02          # measurements are averaged over blocks of this length
GUARD_S = 0.1           # after an event, this long of the motors' response is left out
HISTORY_S = 60.0        # the disturbance statistics come from this much of the past
STATS_EVERY_S = 0.5     # and are recomputed this often
STATS_LAGS_S = (0.1, 0.4)  # the lags whose autocovariances give tau and sigma_c
MIN_SEGMENT_S = 0.3     # shorter segments give no statistics
MIN_STATS_S = 2.0       # this much history before the measured statistics replace the prior
PRIOR_STD = 0.05        # relative std of a block before any statistics (conservative)
PRIOR_TAU_S = 1.0       # the correlation time the statistics are drawn towards ...
PRIOR_WEIGHT = 4.0      # ... as if it were this many independent samples (log tau)
DETECT_S = 0.1          # the two windows before and after a step in mass
DETECT_MIN_STEP = 0.08  # the smallest relative step detected
DETECT_SIGMAS = 3.0     # ... and at least this many sigma of the disturbance's change over DETECT_S
MIN_DETECT_SEGMENT_S = 0.5  # a segment this long before a step in it is looked for
MIN_SPECIFIC_FORCE_MPS2 = 3.0  # blocks with less vertical specific force (free fall) are left out
TAU_RANGE_S = (0.02, 30.0)


class _History:
    """The last ``size`` blocks' (segment id, y), oldest first: a ring of two arrays (the
    statistics read them with numpy, every STATS_EVERY_S)."""

    def __init__(self, size: int) -> None:
        self._sid = np.zeros(size, dtype=np.int64)
        self._y = np.zeros(size)
        self._end = 0  # where the next block goes
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def append(self, sid: int, y: float) -> None:
        size = len(self._y)
        self._sid[self._end] = sid
        self._y[self._end] = y
        self._end = (self._end + 1) % size
        self._n = min(self._n + 1, size)

    def pop(self) -> None:
        """Drop the newest block."""
        if self._n:
            self._end = (self._end - 1) % len(self._y)
            self._n -= 1

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(segment ids, y), oldest first (copies)."""
        size, n, end = len(self._y), self._n, self._end
        start = (end - n) % size
        if start + n <= size:
            return self._sid[start:start + n].copy(), self._y[start:start + n].copy()
        return (np.concatenate((self._sid[start:], self._sid[:end])),
                np.concatenate((self._y[start:], self._y[:end])))


def _t975(nu: float) -> float:
    """The 97.5 % quantile of Student's t with nu degrees of freedom (a Cornish-Fisher
    expansion, good to a few per cent from nu = 3; 1.96 for nu = inf)."""
    return 1.959964 + 2.37 / nu + 2.8 / (nu * nu)


def mean_variance_factor(x: float) -> float:
    """g(x) = var(mean of an OU process over T) / var, x = T / tau (module docstring)."""
    if x <= 1e-6:
        return 1.0
    return 2.0 * (x - 1.0 + math.exp(-x)) / (x * x)


@dataclass(frozen=True, slots=True)
class MassEstimate:
    """The mass since the last payload event.

    mass_kg : the segment's mean (NaN until GUARD_S after its start, or with no measurement).
    std_kg : its standard deviation (NaN likewise).
    since_event_s : the segment's length so far (s).
    event_t_s : when the segment started (sim s): the last event, or the first measurement.
    events : payload events so far (gripper or detected).
    detected : the last event was detected (a step in mass), not told by the gripper.
    disturbance_std_rel : sigma_y / mass, the measured spread of one block.
    disturbance_tau_s : the measured correlation time.
    """

    mass_kg: float
    std_kg: float
    since_event_s: float
    event_t_s: float
    events: int
    detected: bool
    disturbance_std_rel: float
    disturbance_tau_s: float


class PayloadMass:
    """The segment estimator. ``add(t_s, thrust_n, vertical_force_n, specific_force_z_mps2)``
    once per block (the caller averages), ``event(t_s)`` on a gripper change, ``estimate()``
    whenever. ``vertical_force_n`` is T cos(phi) cos(theta) + D_z (N), the specific force
    z'' + g (zup, m/s^2)."""

    def __init__(self) -> None:
        self._hist = _History(int(round(HISTORY_S / BLOCK_S)))  # (segment id, y) per block
        self._seg = 0
        self._seg_t0: float | None = None
        self._seg_n = 0            # blocks in the segment's mean (after the guard)
        self._seg_sum = 0.0
        self._seg_recent: deque[tuple[float, float]] = deque()  # (t, y) of the last DETECT_S
        self._events = 0
        self._detected = False

        self._sigma_rel = PRIOR_STD
        self._tau = PRIOR_TAU_S
        self._sigma_w_rel = 0.0  # the white part of the disturbance (relative, per block)
        # the RMS difference of two adjacent DETECT_S means of the disturbance alone (relative)
        self._jump_rel = PRIOR_STD * math.sqrt(2.0 * (1.0 - math.exp(-DETECT_S / PRIOR_TAU_S)))
        self._inflate = 1.0  # the statistics' own uncertainty (their sample's size)
        self._stats_t: float | None = None
        self._t = 0.0

    def reset(self) -> None:
        self.__init__()

    # -- inputs ----------------------------------------------------------------------------
    def event(self, t_s: float) -> None:
        """A payload event the vehicle knows of (the gripper): a new segment from t_s."""
        self._new_segment(t_s, detected=False)

    def add(self, t_s: float, vertical_force_n: float, specific_force_z_mps2: float) -> None:
        """One block's averages, ending at t_s."""
        self._t = t_s
        if self._seg_t0 is None:
            self._seg_t0 = t_s
        if not (math.isfinite(vertical_force_n) and math.isfinite(specific_force_z_mps2)
                and specific_force_z_mps2 > MIN_SPECIFIC_FORCE_MPS2):
            return
        y = vertical_force_n / specific_force_z_mps2
        if t_s - self._seg_t0 < GUARD_S:
            return
        if self._detect_step(t_s, y):
            return
        self._seg_n += 1
        self._seg_sum += y
        self._hist.append(self._seg, y)
        if self._stats_t is None or t_s - self._stats_t >= STATS_EVERY_S:
            self._stats_t = t_s
            self._update_statistics()

    # -- the segment ---------------------------------------------------------------------
    def _new_segment(self, t_s: float, detected: bool) -> None:
        self._seg += 1
        self._seg_t0 = t_s
        self._seg_n = 0
        self._seg_sum = 0.0
        self._seg_recent.clear()
        self._events += 1
        self._detected = detected

    def _detect_step(self, t_s: float, y: float) -> bool:
        """A jump in y: True if a new segment started with this block (this block and the
        DETECT_S before it are its first, past GUARD_S).

        A payload's mass changes y at once, a gust only as fast as the disturbance changes: the
        means of the two DETECT_S windows before and after a block boundary differ, for the
        disturbance alone, by what the history's same differences measure (their RMS,
        ``_jump_rel``); a difference past DETECT_SIGMAS of that, and at least DETECT_MIN_STEP of
        the mass, is an event, dated to the boundary."""
        recent = self._seg_recent
        recent.append((t_s, y))
        n_win = round(DETECT_S / BLOCK_S)
        while len(recent) > 2 * n_win:
            recent.popleft()
        if self._seg_n * BLOCK_S < MIN_DETECT_SEGMENT_S or len(recent) < 2 * n_win:
            return False
        ys = [v for _, v in recent]
        before = sum(ys[:n_win]) / n_win
        after = sum(ys[n_win:]) / n_win
        mean = self._seg_sum / self._seg_n
        if abs(after - before) <= max(DETECT_MIN_STEP, DETECT_SIGMAS * self._jump_rel) * mean:
            return False
        window = list(recent)
        # dated to the after-window's first block past half the jump; the blocks from there
        # went into the old segment (all but this one): out again
        jump = after - before
        j = n_win + next(i for i, (_, v) in enumerate(window[n_win:]) if (v - before) * jump > 0.5 * jump * jump)
        for _, v in window[j:-1]:
            self._seg_n -= 1
            self._seg_sum -= v
        for _ in range(min(len(window) - 1 - j, len(self._hist))):
            self._hist.pop()
        t_change = window[j][0] - BLOCK_S
        self._new_segment(t_change, detected=True)
        for tv, v in window[j:]:
            recent.append((tv, v))
            if tv - t_change >= GUARD_S:
                self._seg_n += 1
                self._seg_sum += v
                self._hist.append(self._seg, v)
        return True

    # -- the disturbance's statistics ------------------------------------------------------
    def _update_statistics(self) -> None:
        """The disturbance as a first-order correlated process (sigma_c, tau) plus white
        noise (sigma_w: the accelerometer's, what the thrust model misses) from the history's
        within-segment deviations: its autocovariances at lags STATS_LAGS_S give tau and
        sigma_c (the white part has none), the variance sigma_w; each corrected for the
        segments' finite length (their mean removed: - sigma_c^2 g(T / tau))."""
        sid, ys = self._hist.arrays()
        l1, l2 = (max(1, round(lag / BLOCK_S)) for lag in STATS_LAGS_S)
        min_n = max(l2 + 2, round(MIN_SEGMENT_S / BLOCK_S))
        # the segments are runs of one id (ids only grow): split where the id changes
        cuts = np.flatnonzero(np.diff(sid)) + 1
        usable = [v for v in np.split(ys, cuts) if len(v) >= min_n]
        n_total = sum(len(v) for v in usable)
        if n_total * BLOCK_S < MIN_STATS_S:
            return
        sums = [0.0, 0.0, 0.0]
        counts = [0, 0, 0]
        lengths = []
        n_win = round(DETECT_S / BLOCK_S)
        jump_ss, jump_n = 0.0, 0
        for v in usable:
            m = float(v.mean())
            d = (v - m) / m
            c = np.concatenate(((0.0,), np.cumsum(d)))
            if len(d) >= 2 * n_win:  # adjacent window means' differences
                jd = (c[2 * n_win:] - 2.0 * c[n_win:len(c) - n_win] + c[:len(c) - 2 * n_win]) / n_win
                jump_ss += float(jd @ jd)
                jump_n += len(jd)
            for k, lag in enumerate((0, l1, l2)):
                sums[k] += float(d[:len(d) - lag] @ d[lag:])
                counts[k] += len(d) - lag
            lengths.append(len(d) * BLOCK_S)
        c0, c1, c2 = (s_ / n for s_, n in zip(sums, counts, strict=True))
        tau, var_c = self._tau, max(c1, 1e-12)
        t1, t2 = l1 * BLOCK_S, l2 * BLOCK_S
        for _ in range(6):  # the segments' mean removal, corrected with the current tau
            gbar = sum(n * mean_variance_factor(n / tau) for n in lengths) / sum(lengths)
            a1, a2 = c1 + var_c * gbar, c2 + var_c * gbar
            if a1 <= 0.0:
                break
            rho = min(0.999, max(1e-3, a2 / a1))
            tau = min(TAU_RANGE_S[1], max(TAU_RANGE_S[0], (t2 - t1) / -math.log(rho)))
            var_c = a1 * math.exp(t1 / tau)
        gbar = sum(n * mean_variance_factor(n / tau) for n in lengths) / sum(lengths)
        var_w = max(0.0, c0 + var_c * gbar - var_c)
        # a few seconds of history are few independent samples, N_eff = T / (2 tau): tau is
        # drawn towards PRIOR_TAU_S as if it were PRIOR_WEIGHT more of them (in log), and the
        # std reported is widened so that 2 std is the two-sided 95 % of a Student t with
        # N_eff degrees of freedom (what a variance measured on them leaves)
        n_eff = n_total * BLOCK_S / (2.0 * tau)
        tau = math.exp((n_eff * math.log(tau) + PRIOR_WEIGHT * math.log(PRIOR_TAU_S)) / (n_eff + PRIOR_WEIGHT))
        n_eff = n_total * BLOCK_S / (2.0 * tau)
        self._sigma_rel = math.sqrt(var_c)
        self._sigma_w_rel = math.sqrt(var_w)
        if jump_n:
            self._jump_rel = math.sqrt(jump_ss / jump_n)
        self._tau = tau
        self._inflate = _t975(max(n_eff, 1.0)) / _t975(math.inf)

    def _mean_std_rel(self, n_blocks: int) -> float:
        """The relative std of a mean of n_blocks of the disturbance (module docstring)."""
        var = (self._sigma_rel ** 2 * mean_variance_factor(n_blocks * BLOCK_S / self._tau)
               + self._sigma_w_rel ** 2 / max(1, n_blocks))
        return self._inflate * math.sqrt(var)

    # -- output ----------------------------------------------------------------------------
    def estimate(self) -> MassEstimate:
        t0 = self._seg_t0 if self._seg_t0 is not None else self._t
        since = max(0.0, self._t - t0)
        nan = math.nan
        if self._seg_n == 0:
            return MassEstimate(nan, nan, since, t0, self._events, self._detected, self._sigma_rel, self._tau)
        mean = self._seg_sum / self._seg_n
        std = mean * self._mean_std_rel(self._seg_n)
        return MassEstimate(mean, std, since, t0, self._events, self._detected, self._sigma_rel, self._tau)
