"""`python -m gcs_tools.analysis.param_sweep`: the range of each QS_* parameter that the vehicle survives.

As PX4 gives each parameter the range a vehicle flies with, this finds the ranges of
fcu.params.PARAMS by flying: for each parameter, with every other one at its default, the
practical preset (sim/scenarios/practical.toml: motor lag 0.02 s, T/W 2.5, inner 1 kHz, outer
250 Hz, one-step delay, the w2 disturbance) flies in process (no sockets) the short *survival
flight*:

- 0 to 1 s: hover at the origin at the nominal mass (2.33 kg), from a start 0.2 m off north
  and west (without an error to correct, the feedforward flies the nominal plant with any
  position gain);
- 1 to 3.5 s: a rest-to-rest step of 1 m up and 1 m north (a polynomial continuous up to
  snap, as the vehicle's planner gives it; peak speed 0.98 m/s, the climb limit);
- 3.5 to 4.3 s: hold at the target;
- 4.3 s: a payload step to 3.495 kg (+50 %, the practical scenario's); hold to 5.5 s.

The vehicle *survives* a value when all of these hold (the thresholds a user would call
"the vehicle flies"):

1. no divergence: the plant stays finite, tilt under 1.5 rad, every position error under 5 m;
2. overshoot of the 1 m step under 0.3 m on each stepped axis (z and x), and the target
   reached within 0.1 m (each axis) over 4.0 to 4.3 s;
3. the mass estimate sane in a still hover: m̂ within 10 % of the true mass over
   0.3 to 1.0 s and over 4.0 to 4.3 s (the estimate neither wanders nor bangs between its
   bounds);
4. the payload held: its sag under 0.3 m (the z dip of gcs_tools.analysis.metrics, README "Metrics":
   the lowest z - z_d over the second after the payload step, against its mean over the
   0.5 s before), and within 0.1 m of the target again over 5.2 to 5.5 s;
5. the command saturated (mixer or lag compensator) in at most 15 % of the periods (the
   defaults: 7 %, from the start offset; a bang-bang loop: 60 to 100 %);
6. no "cannot carry" (FlightCore.status().cannot_carry, what the ground link's monitor
   tells as CRITICAL; checked every period): at 3.495 kg hover needs 60 % of the maximum
   thrust, so any alarm is false.

The search walks out from the default on each side in steps of a half decade
(x 10^+-0.5) up to the parameter's search span (SPANS; by default x 1e-3 .. x 1e3 of the default,
within the old advertised range), stops at the first value the vehicle does not survive
and bisects twice between the last good and the first bad value (to an eighth of a decade).
Parameters whose lower bound may be 0 (the adaptation gains: 0 turns it off) also try 0
once the smallest value of the span survives. The survivable interval is then rounded
*inward* to nice numbers (1, 1.5, 2, 2.5, 3, 4, 5, 6, 8 x 10^k), so every value the new
range admits was flown or lies between flown values.

Per-axis parameters (QS_*_X/Y, _R/_P) are swept in pairs: roll and pitch (X and Y, R and P)
take the same value together (the airframe is symmetric), the third axis alone. Integers
(QS_DELAY_STEPS) and the loop rates (QS_RATE_HZ with the outer loop at 250 Hz, QS_POS_HZ
with the inner at 1 kHz; each a whole number of microseconds and a divisor of the other) are
swept over lists of valid values.

The paper preset (10 kHz, the paper's continuous-time gains; ``--preset paper``) has its own
ranges where its values lie outside the practical vehicle's (fcu.params.PRESET_RANGES). Its
survival flight is the same profile flown on the paper scenario (sim/scenarios/paper.toml:
ideal wrench actuators, the w2 disturbance) with the same step reference and payload step,
two changes: the physics step is 1e-4 s (one RK4 step per 10 kHz period; the paper's 2e-5
costs 5 x the time) and the flight starts on the reference, not 0.2 m off (the paper preset,
w3_hat starting at 0 and no tilt limit, tips over within 0.2 ms from an offset of even
0.01 m; its own scenario starts on the reference too). A 10 kHz flight costs about 5 s, so
``--preset paper`` sweeps only PAPER_SWEPT, the parameters whose paper value lies outside
the practical range; the others keep the practical range (which holds the paper's values).

The practical sweep (about 285 flights of 5.5 s of sim time, two workers) takes about
2 minutes on 2 cores; the paper subset (about 110 flights) about 5 minutes.

Ranges of parameters that scale with the airframe (fcu.params: ``scales``) are found on the
preset's own airframe (2.33 kg) and scaled by fcu.params.range_of for another one.

Usage: ``python -m gcs_tools.analysis.param_sweep [--preset practical|paper] [--only QS_THR_KA,...]
[--workers 2] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from dataclasses import dataclass, field

import numpy as np

from contract.frames import state_from_odometry
from fcu.autopilot import Autopilot
from fcu.config import ConfigError, FlightConfig, paper_preset, practical_preset
from fcu.core.trajectory import FlatOutput
from fcu.flight import FlightCore
from fcu.params import BY_ID, range_of, value_of, with_param
from gcs_tools.analysis.metrics import payload_events, z_dip_mm, z_error_m
from sim.scenario import Scenario, loads_scenario, scenario_variant
from sim.simulation import Simulation

# -- the survival flight -------------------------------------------------------------------
STEP_S = (1.0, 3.5)  # start, end of the rest-to-rest step
STEP_ZUP_M = (1.0, 0.0, 1.0)  # x north, y west, z up
PAYLOAD_S = 4.3
END_S = 5.5
PAYLOAD_KG = 3.495
PAYLOAD_INERTIA = (0.24, 0.24, 0.48)
START_ZUP_M = (0.2, -0.2, 0.0)

# -- what "survives" means -------------------------------------------------------------------
DIVERGED_M = 5.0
OVERSHOOT_MAX_M = 0.3
SETTLED_M = 0.1
SETTLED_WINDOW_S = (4.0, 4.3)
MASS_TOL = 0.10
HOVER_MASS_WINDOW_S = (0.3, 1.0)
DIP_MAX_M = 0.3
RECOVERED_WINDOW_S = (5.2, 5.5)
SATURATED_MAX = 0.15


def _smoothstep(tau: float) -> tuple[float, float, float, float, float]:
    """s(tau) = 126 t^5 - 420 t^6 + 540 t^7 - 315 t^8 + 70 t^9 and its four derivatives:
    0 -> 1 with derivatives 1..4 zero at both ends."""
    if tau <= 0.0:
        return (0.0, 0.0, 0.0, 0.0, 0.0)
    if tau >= 1.0:
        return (1.0, 0.0, 0.0, 0.0, 0.0)
    c = (0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0)
    out = []
    for _ in range(5):
        out.append(sum(a * tau**i for i, a in enumerate(c)))
        c = tuple(i * a for i, a in enumerate(c))[1:]
    return tuple(out)


@dataclass(frozen=True, slots=True)
class StepReference:
    """Hover at the origin, then a rest-to-rest step to ``target_zup_m`` over ``window_s``."""

    target_zup_m: tuple[float, float, float] = STEP_ZUP_M
    window_s: tuple[float, float] = STEP_S

    def sample(self, t_s: float) -> FlatOutput:
        t0, t1 = self.window_s
        T = t1 - t0
        s = _smoothstep((t_s - t0) / T)
        d = [tuple(c * s[k] / T**k for c in self.target_zup_m) for k in range(5)]
        return FlatOutput(d[0], d[1], d[2], d[3], d[4])


PAPER_PHYSICS_DT_S = 1e-4


def survival_scenario(preset: str = "practical") -> Scenario:
    """The preset's scenario, cut to END_S, with the payload step at PAYLOAD_S (the paper's:
    physics step PAPER_PHYSICS_DT_S, starting on the reference; see the module docstring)."""
    changes = {
        "metrics.fitness_window_s": [0.0, END_S],
        "payload": [{"t_s": PAYLOAD_S, "mass_kg": PAYLOAD_KG, "inertia_kgm2": list(PAYLOAD_INERTIA)}],
        "reference": {"kind": "hold"},
        "sim.initial_pos_zup_m": list(START_ZUP_M),
    }
    if preset == "paper":
        changes.update({"sim.initial_pos_zup_m": [0.0, 0.0, 0.0], "sim.physics_dt_s": PAPER_PHYSICS_DT_S})
    elif preset != "practical":
        raise ValueError(f"no survival flight for preset {preset!r}")
    text = scenario_variant(preset, duration_s=END_S, **changes)
    return loads_scenario(text, f"param_sweep_{preset}")


@dataclass
class Verdict:
    survives: bool
    reasons: list[str] = field(default_factory=list)
    metrics: dict = field(default_factory=dict)


def fly(config: FlightConfig, scenario: Scenario | None = None) -> Verdict:
    """Fly the survival flight (of ``config.preset`` unless given) with ``config``; the
    verdict by the module's criteria (verdict)."""
    scenario = scenario or survival_scenario(config.preset)
    sim = Simulation(scenario, config.inner_period_us)
    core = FlightCore(config)
    ref = StepReference()
    ap = Autopilot(core, reference=ref)
    m_true0 = scenario.mass_kg
    target = STEP_ZUP_M
    over = [0.0, 0.0, 0.0]
    settled_err = hover_mass_err = settled_mass_err = recovered_err = 0.0
    max_err = 0.0
    n = n_sat = 0
    carry_at = None
    diverged_at = None
    trace = {"t_s": [], "z_m": [], "z_m_d": [], "mass_true_kg": []}  # for the payload dip
    while True:
        now_us = sim.time_usec
        t = now_us * 1e-6
        state = state_from_odometry(sim.odometry())
        cmd = ap.step(state, now_us)
        p = state.pos_zup_m
        r = ref.sample(t).pos_zup_m
        err = max(abs(a - b) for a, b in zip(p, r, strict=True))
        if not math.isfinite(err) or err > DIVERGED_M:
            diverged_at = t
            break
        max_err = max(max_err, err)
        n += 1
        st = core.status()
        n_sat += st.saturated
        if t >= STEP_S[0]:
            for i in (0, 2):
                over[i] = max(over[i], p[i] - target[i])
        m_hat = st.thrust_law.mass_est_kg
        if HOVER_MASS_WINDOW_S[0] <= t <= HOVER_MASS_WINDOW_S[1]:
            hover_mass_err = max(hover_mass_err, abs(m_hat - m_true0) / m_true0)
        if SETTLED_WINDOW_S[0] <= t <= SETTLED_WINDOW_S[1]:
            settled_err = max(settled_err, err)
            settled_mass_err = max(settled_mass_err, abs(m_hat - m_true0) / m_true0)
        for key, v in zip(trace, (t, p[2], r[2], sim.plant.mass_kg), strict=True):
            trace[key].append(v)
        if RECOVERED_WINDOW_S[0] <= t <= RECOVERED_WINDOW_S[1]:
            recovered_err = max(recovered_err, err)
        if carry_at is None and st.cannot_carry:
            carry_at = t
        if sim.done:
            break
        sim.advance(cmd.motor_thrust_n)
        if sim.diverged():
            diverged_at = sim.time_usec * 1e-6
            break
    return verdict({"overshoot_z_m": over[2], "overshoot_x_m": over[0], "settled_m": settled_err,
                    "hover_mass_err": hover_mass_err, "settled_mass_err": settled_mass_err,
                    "payload_dip_m": _payload_sag_m(trace), "recovered_m": recovered_err,
                    "saturated": n_sat / max(n, 1), "cannot_carry_at_s": carry_at, "max_err_m": max_err,
                    "diverged_at_s": diverged_at})


def _payload_sag_m(trace: dict[str, list[float]]) -> float:
    """How far the payload step pulled the vehicle below its target: minus the z dip of
    gcs_tools.analysis.metrics (its sag over DIP_WINDOW_S against the DIP_BASELINE_S before), m; 0
    before the step (a flight that diverged first)."""
    cols = {k: np.asarray(v, dtype=float) for k, v in trace.items()}
    events = payload_events(cols) if len(cols["t_s"]) > 1 else []
    dip_mm = z_dip_mm(cols["t_s"], z_error_m(cols), events[0]) if events else None
    return 0.0 if dip_mm is None else max(0.0, -dip_mm * 1e-3)


def verdict(m: dict) -> Verdict:
    """Whether a survival flight's figures ``m`` (fly) pass the module's criteria, and why not."""
    why = []
    if m["diverged_at_s"] is not None:
        why.append(f"diverged at {m['diverged_at_s']:.2f} s")
    else:
        over = max(m["overshoot_z_m"], m["overshoot_x_m"])
        mass_err = max(m["hover_mass_err"], m["settled_mass_err"])
        if over >= OVERSHOOT_MAX_M:
            why.append(f"overshoot {over:.2f} m")
        if m["settled_m"] >= SETTLED_M:
            why.append(f"not settled ({m['settled_m']:.2f} m)")
        if mass_err >= MASS_TOL:
            why.append(f"m_hat off by {100 * mass_err:.0f} % in hover")
        if m["payload_dip_m"] >= DIP_MAX_M:
            why.append(f"payload dip {m['payload_dip_m']:.2f} m")
        if m["recovered_m"] >= SETTLED_M:
            why.append(f"not recovered after payload ({m['recovered_m']:.2f} m)")
    if m["saturated"] > SATURATED_MAX:
        why.append(f"saturated {100 * m['saturated']:.0f} %")
    if m["cannot_carry_at_s"] is not None:
        why.append(f"false 'cannot carry' at {m['cannot_carry_at_s']:.2f} s")
    return Verdict(not why, why, m)


# -- what is swept ----------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Sweep:
    """One sweep: the ids set together (a roll/pitch pair) and where to search."""

    ids: tuple[str, ...]
    span: tuple[float, float]  # search limits (wire units)
    zero_ok: bool = False  # try 0 below the span (an adaptation gain: 0 turns it off)
    values: tuple[float, ...] = ()  # a list of valid values instead of a log grid
    preset: str = "practical"  # whose defaults, and whose survival flight


M0 = 2.33
PRESETS = {"practical": practical_preset, "paper": paper_preset}
# Swept on the paper preset: where its value lies outside the practical range.
PAPER_SWEPT = ("QS_POS_KP_X", "QS_POS_KD_X", "QS_POS_KD_Z", "QS_MASS_Q2", "QS_ANG_K_R", "QS_ANG_K_Y",
               "QS_RATE_K_R", "QS_RATE_K_Y", "QS_RATE_G2_R", "QS_RATE_G2_Y", "QS_POS_HZ")


def _spans(preset: str = "practical") -> list[Sweep]:
    sweeps = _all_spans(preset)
    if preset == "paper":
        sweeps = [s for s in sweeps if s.ids[0] in PAPER_SWEPT]
    return sweeps


def _all_spans(preset: str) -> list[Sweep]:
    cfg = PRESETS[preset]()

    def around(pid: str, lo_f: float = 1e-3, hi_f: float = 1e3) -> tuple[float, float]:
        d = value_of(cfg, BY_ID[pid])
        return (max(d * lo_f, OLD_RANGES[pid][0]), min(d * hi_f, OLD_RANGES[pid][1]))

    out: list[Sweep] = []
    pairs = {"QS_POS_KP": "XYZ", "QS_POS_KD": "XYZ", "QS_ANG_K": "RPY", "QS_RATE_K": "RPY",
             "QS_RATE_G1": "RPY", "QS_RATE_G2": "RPY", "QS_RATE_G3": "RPY"}
    for prefix, axes in pairs.items():
        a, b, c = (f"{prefix}_{n}" for n in axes)
        zero = prefix.startswith("QS_RATE_G")
        out.append(Sweep((a, b), around(a), zero))
        out.append(Sweep((c,), around(c), zero))
    out.append(Sweep(("QS_TILT_MAX",), OLD_RANGES["QS_TILT_MAX"]))
    for pid in ("QS_THR_KA", "QS_THR_KB", "QS_MASS_GAMMA", "QS_MASS_Q1", "QS_MASS_Q2"):
        out.append(Sweep((pid,), around(pid)))
    # a projection bound beyond 5 x the airframe's mass (it lifts 2.5 x) bounds nothing
    out.append(Sweep(("QS_MASS_MIN",), (0.1 * M0, 5.0 * M0)))
    out.append(Sweep(("QS_MASS_MAX",), (0.1 * M0, 5.0 * M0)))
    out.append(Sweep(("QS_LAG_TAU",), OLD_RANGES["QS_LAG_TAU"]))
    out.append(Sweep(("QS_LAG_BOOST",), OLD_RANGES["QS_LAG_BOOST"]))
    # restart-only: the airframe model and the loops
    out.append(Sweep(("QS_MASS_NOM",), (0.1 * M0, 10.0 * M0)))
    out.append(Sweep(("QS_INERTIA_NOM_X", "QS_INERTIA_NOM_Y"), around("QS_INERTIA_NOM_X", 1e-2, 1e2)))
    out.append(Sweep(("QS_INERTIA_NOM_Z",), around("QS_INERTIA_NOM_Z", 1e-2, 1e2)))
    out.append(Sweep(("QS_MOT_TMAX",), around("QS_MOT_TMAX", 1e-2, 1e2)))
    out.append(Sweep(("QS_RATE_HZ",), (250.0, 10000.0),
                     values=(250.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0)))
    # the outer rate: a divisor of the inner (1 kHz practical, 10 kHz paper)
    out.append(Sweep(("QS_POS_HZ",), (10.0, cfg.inner_rate_hz), values=tuple(
        v for v in (10.0, 20.0, 25.0, 40.0, 50.0, 100.0, 125.0, 200.0, 250.0, 500.0, 1000.0, 2000.0, 2500.0,
                    5000.0, 10000.0) if v <= cfg.inner_rate_hz)))
    out.append(Sweep(("QS_DELAY_STEPS",), (0.0, 20.0), values=(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 15.0, 20.0)))
    return [dataclasses.replace(sw, preset=preset) for sw in out]


# The advertised ranges before this sweep (issue 10.8): the search never leaves them.
OLD_RANGES: dict[str, tuple[float, float]] = {
    **{f"QS_POS_KP_{n}": (0.01, 2000.0) for n in "XYZ"},
    **{f"QS_POS_KD_{n}": (0.01, 2000.0) for n in "XYZ"},
    "QS_TILT_MAX": (1.0, 89.0),
    "QS_THR_KA": (0.1, 1e5), "QS_THR_KB": (0.1, 1e5), "QS_MASS_GAMMA": (1e-3, 1e5),
    "QS_MASS_Q1": (1e-3, 1e6), "QS_MASS_Q2": (1e-3, 1e6),
    "QS_MASS_MIN": (0.01, 1000.0), "QS_MASS_MAX": (0.01, 1000.0),
    **{f"QS_ANG_K_{n}": (0.01, 1000.0) for n in "RPY"},
    **{f"QS_RATE_K_{n}": (0.01, 1e4) for n in "RPY"},
    **{f"QS_RATE_G{k}_{n}": (0.0, 1e6) for k in "123" for n in "RPY"},
    "QS_LAG_TAU": (1e-4, 1.0), "QS_LAG_BOOST": (1.0, 100.0),
    "QS_MASS_NOM": (0.01, 1000.0), **{f"QS_INERTIA_NOM_{n}": (1e-5, 100.0) for n in "XYZ"},
    "QS_MOT_TMAX": (0.01, 1e4), "QS_RATE_HZ": (1.0, 1e5), "QS_POS_HZ": (1.0, 1e5),
    "QS_DELAY_STEPS": (0, 100),
}


def config_with(values: dict[str, float], base: FlightConfig | None = None) -> FlightConfig:
    """The preset (practical unless given) with the parameters set (wire units), ignoring the
    advertised ranges (the sweep looks beyond them); ConfigError if the config is invalid."""
    cfg = base or practical_preset()
    for pid, v in values.items():
        cfg = with_param(cfg, BY_ID[pid], v, bounds=(-math.inf, math.inf))
    return cfg


def survives(values: dict[str, float], preset: str = "practical") -> Verdict:
    try:
        cfg = config_with(values, PRESETS[preset]())
    except ConfigError as exc:
        return Verdict(False, [f"invalid: {exc}"])
    return fly(cfg)


# -- the search ----------------------------------------------------------------------------
def _grid_side(d: float, limit: float, up: bool) -> list[float]:
    """Half-decade steps from ``d`` towards ``limit`` (inclusive)."""
    out, k = [], 1
    while True:
        v = d * 10.0 ** (0.5 * k if up else -0.5 * k)
        if (up and v >= limit) or (not up and v <= limit):
            out.append(limit)
            return out
        out.append(v)
        k += 1


@dataclass
class SweepResult:
    ids: tuple[str, ...]
    default: float
    lo: float  # survivable interval found
    hi: float
    lo_why: str  # what failed below lo ("span": nothing did)
    hi_why: str
    flights: int
    wall_s: float
    preset: str = "practical"


def sweep_one(sw: Sweep) -> SweepResult:
    t0 = time.perf_counter()
    cfg = PRESETS[sw.preset]()
    d = value_of(cfg, BY_ID[sw.ids[0]])
    flights = 0

    def ok(v: float) -> Verdict:
        nonlocal flights
        flights += 1
        return survives({pid: v for pid in sw.ids}, sw.preset)

    ends, whys = [], []
    for up in (False, True):
        limit = sw.span[1] if up else sw.span[0]
        if sw.values:
            cand = sorted((v for v in sw.values if (v > d if up else v < d)), reverse=not up)
        else:
            cand = _grid_side(d, limit, up)
        good, why = d, "span"
        for v in cand:
            verdict = ok(v)
            if verdict.survives:
                good = v
                continue
            why = "; ".join(verdict.reasons)
            bad = v
            for _ in range(0 if sw.values else REFINE):  # bisect (geometric) between good and bad
                mid = math.sqrt(good * bad) if good > 0 and bad > 0 else 0.5 * (good + bad)
                vm = ok(mid)
                if vm.survives:
                    good = mid
                else:
                    bad, why = mid, "; ".join(vm.reasons)
            break
        else:
            if not up and sw.zero_ok and good > 0.0:
                if ok(0.0).survives:
                    good = 0.0
        ends.append(good)
        whys.append(why)
    return SweepResult(sw.ids, d, ends[0], ends[1], whys[0], whys[1], flights, time.perf_counter() - t0,
                       sw.preset)


REFINE = 2  # bisections after the first failure: to an eighth of a decade


NICE = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)


def nice_inward(v: float, up: bool) -> float:
    """The nice number (1, 1.5, 2, 2.5, 3, 4, 5, 6, 8 x 10^k) nearest ``v`` on the inside:
    the smallest >= v for a lower end (up=True), the largest <= v for an upper end."""
    if v <= 0.0:
        return 0.0
    e = math.floor(math.log10(v))
    cands = sorted(m * 10.0**k for k in (e - 1, e, e + 1) for m in NICE)
    eps = 1e-9 * v
    if up:
        return min(c for c in cands if c >= v - eps)
    return max(c for c in cands if c <= v + eps)


def proposed_ranges(results: list[SweepResult]) -> dict[str, dict]:
    """Per id: the survivable interval (of the preset the results were flown on) rounded
    inward, never excluding the preset's own value."""
    out = {}
    for r in results:
        if len(r.ids) == 1 and r.ids[0] in ("QS_RATE_HZ", "QS_POS_HZ", "QS_DELAY_STEPS"):
            lo, hi = r.lo, r.hi  # flown values, already "nice"
        else:
            lo = nice_inward(r.lo, True) if r.lo > 0 else 0.0
            hi = nice_inward(r.hi, False)
            lo = min(lo, r.default)  # rounding never excludes the default
            hi = max(hi, r.default)
        for pid in r.ids:
            out[pid] = {"lo": lo, "hi": hi, "survive_lo": r.lo, "survive_hi": r.hi, "default": r.default,
                        "preset": r.preset, "lo_why": r.lo_why, "hi_why": r.hi_why}
    return out


def run(only: list[str] | None = None, workers: int = 2, preset: str = "practical"
        ) -> tuple[list[SweepResult], float]:
    sweeps = [s for s in _spans(preset) if not only or any(i in only for i in s.ids)]
    t0 = time.perf_counter()
    if workers > 1 and len(sweeps) > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(workers) as pool:
            results = pool.map(sweep_one, sweeps, chunksize=1)
    else:
        results = [sweep_one(s) for s in sweeps]
    return results, time.perf_counter() - t0


def _first(why: str) -> str:
    return why.split("; ")[0]


def _fmt(v: float) -> str:
    return f"{v:g}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gcs_tools.analysis.param_sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="practical", choices=tuple(PRESETS),
                    help="whose defaults and survival flight (paper: PAPER_SWEPT only)")
    ap.add_argument("--only", default="", help="comma-separated ids (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=None, help="write the results here")
    args = ap.parse_args(argv)
    only = [s for s in args.only.split(",") if s] or None
    results, wall = run(only, args.workers, args.preset)
    ranges = proposed_ranges(results)
    from rich.console import Console
    from rich.table import Table

    cfg = PRESETS[args.preset]()
    t = Table(title=f"survivable ranges ({args.preset} preset), {sum(r.flights for r in results)} flights, "
                    f"{wall:.0f} s wall")
    for col in ("id", "default", "advertised", "survives", "new", "fails below", "fails above"):
        t.add_column(col)
    for pid, r in ranges.items():
        lo, hi = range_of(BY_ID[pid], cfg)
        t.add_row(pid, _fmt(r["default"]), f"[{_fmt(lo)}, {_fmt(hi)}]",
                  f"[{r['survive_lo']:.4g}, {r['survive_hi']:.4g}]", f"[{_fmt(r['lo'])}, {_fmt(r['hi'])}]",
                  _first(r["lo_why"]), _first(r["hi_why"]))
    Console(width=220).print(t)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"wall_s": wall, "ranges": ranges,
                       "sweeps": [dataclasses.asdict(r) for r in results]}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
