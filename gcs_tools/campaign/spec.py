"""A campaign SPEC: a base scenario, the controllers, and the parameters to vary.

SPEC.toml::

    name = "payload_sweep"
    scenario = "practical"          # a shipped scenario by name, or a file relative to the SPEC
    script = "demo_script.toml"     # only for a scenario flown from the ground ([reference]
                                    # kind = "ground"): the ground station's steps (fcu.script)
    controllers = ["nested-adaptive", "px4-cascade"]
    seed = 2026                     # the draws of sample k come from numpy's default_rng((seed, g, d))
    draws = 4                       # random draws per grid point (default 1)
    duration_s = 6.0                # optional: the scenario's duration_s otherwise

    [vary]
    payload_fraction = { grid = [0.1, 0.3, 0.5] }
    motor_tau_s = { grid = [0.01, 0.02, 0.04] }
    payload_t_s = { uniform = [3.0, 4.5] }
    thrust_to_weight = 2.5          # a bare value: the same in every sample

The samples are the grid's cartesian product (axes in the order written) x ``draws`` x the
controllers, the controller varying fastest: every controller flies the same draw (the same
payload, lag, seeds), so the comparison is paired. Sample k's values depend only on the SPEC
and k, never on which worker flies it or when: a campaign is reproducible and resumable.

Distributions: ``{ grid = [...] }``, ``{ uniform = [lo, hi] }``, ``{ loguniform = [lo, hi] }``,
``{ normal = [mean, std] }``, ``{ randint = [lo, hi] }`` (inclusive), ``{ choice = [...] }``,
or a bare value. The parameters (PARAMETERS) act on the base scenario as described there;
anything else is refused with the field named.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from fcu.config import CONTROLLERS, ConfigError, controller_named

WIND_LEVELS = ("none", "light", "moderate", "severe")
# At most this many samples a SPEC: the store reads the samples done and the report every row
# into memory (campaign/store.py), about 1 GB at this size; larger studies are several SPECs.
MAX_SAMPLES = 10_000_000
DISTRIBUTIONS = ("grid", "uniform", "loguniform", "normal", "randint", "choice")


@dataclass(frozen=True)
class Parameter:
    """One thing a campaign can vary: its unit, its valid range, what it does."""

    name: str
    unit: str
    lo: float | None
    hi: float | None
    doc: str
    kind: str = "float"  # float | int | level


PARAMETERS = {p.name: p for p in (
    Parameter("payload_fraction", "1", 0.0, 5.0,
              "payload mass / vehicle mass at each grab: every payload event heavier than the vehicle "
              "gets mass m0 (1 + f) and its inertia increment scaled by f / f_scenario"),
    Parameter("inertia_scale", "1", 0.0, 10.0,
              "multiplies each grab's inertia increment (I_event - I0); 1 = the scenario's"),
    Parameter("payload_t_s", "s", 0.0, None,
              "time of the first payload event (trigger = time); the later ones move with it"),
    Parameter("motor_tau_s", "s", 0.0, 1.0, "the motors' first-order lag (actuators.motor_tau_s)"),
    Parameter("thrust_to_weight", "1", 1.05, 20.0,
              "all motors' thrust / the empty vehicle's weight (sets actuators.motor_thrust_max_n)"),
    Parameter("disturbance_scale", "1", 0.0, 100.0, "multiplies every w2 of [disturbance] (w2 zeta(t))"),
    Parameter("noise_scale", "1", 0.0, 100.0,
              "multiplies every noise density, bias walk, turn-on bias and std of [sensors] "
              "(a scenario with sensors, truth = false)"),
    Parameter("wind", "level", None, None,
              "none (no [wind] table: still air) or the Dryden level light, moderate, severe",
              kind="level"),
    Parameter("seed", "1", 0, 2**31 - 1,
              "the sensors' seed, and the wind's seed + 1 (a scenario with sensors or wind)", kind="int"),
)}


@dataclass(frozen=True)
class Axis:
    """One [vary] entry: a parameter and how its values are chosen."""

    name: str
    dist: str  # one of DISTRIBUTIONS, or "fixed"
    args: tuple

    @property
    def is_grid(self) -> bool:
        return self.dist == "grid"

    def draw(self, rng: np.random.Generator):
        a = self.args
        if self.dist == "fixed":
            return a[0]
        if self.dist == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.dist == "loguniform":
            return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        if self.dist == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.dist == "randint":
            return int(rng.integers(a[0], a[1], endpoint=True))
        if self.dist == "choice":
            return a[int(rng.integers(0, len(a)))]
        raise AssertionError(self.dist)


@dataclass(frozen=True)
class Spec:
    name: str
    source: str
    scenario_source: str
    scenario_text: str
    controllers: tuple[str, ...]
    axes: tuple[Axis, ...]
    seed: int
    draws: int
    duration_s: float | None = None
    description: str = ""
    script_source: str | None = None
    steps: tuple = ()  # the script's fcu.script Steps, read with the SPEC
    text: str = field(default="", repr=False)

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.is_grid)

    @property
    def n_grid(self) -> int:
        return math.prod(len(a.args) for a in self.grid_axes)

    @property
    def n_samples(self) -> int:
        return self.n_grid * self.draws * len(self.controllers)

    @property
    def digest(self) -> str:
        """What makes two campaigns the same: the SPEC's content and its scenario's."""
        h = hashlib.sha256()
        for part in (self.text, self.scenario_text, json.dumps([(s.t_s, s.do) for s in self.steps])):
            h.update(part.encode())
            h.update(b"\0")
        return h.hexdigest()[:16]


class SpecError(ConfigError):
    """A bad SPEC: the message names the file and the field."""


# ---------------------------------------------------------------------------------------------
# reading

def shipped_spec(name: str) -> Path | None:
    f = resources.files("sim.campaigns").joinpath(f"{name}.toml")
    return Path(str(f)) if f.is_file() else None


def load_spec(path: str | Path) -> Spec:
    p = Path(path)
    if not p.exists() and not p.suffix and shipped_spec(str(path)) is not None:
        p = shipped_spec(str(path))
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError(f"campaign SPEC {str(path)!r} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"campaign SPEC {str(path)!r} cannot be read: {exc}") from None
    return loads_spec(text, str(p), p.parent)


def loads_spec(text: str, source: str = "<spec>", base: Path | None = None,
               scenario: tuple[str, str] | None = None) -> Spec:
    """The SPEC in ``text``; its scenario and script relative to ``base``. ``scenario``:
    (text, source) of the base scenario instead of the file the SPEC names (a replay)."""
    from sim.scenario import ScenarioError, loads_scenario, scenario_text

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{source}: not valid TOML: {exc}") from None
    base = base or Path(".")
    known = {"name", "description", "scenario", "script", "controllers", "seed", "draws", "duration_s", "vary"}
    for key in data:
        if key not in known:
            raise SpecError(f"{source}: unknown field {key!r}; expected some of {', '.join(sorted(known))}")

    def need(key, types, what):
        if key not in data:
            raise SpecError(f"{source}: missing field {key!r} ({what})")
        v = data[key]
        if not isinstance(v, types) or isinstance(v, bool) and bool not in types:
            raise SpecError(f"{source}: field {key!r} must be {what}, got {v!r}")
        return v

    name = need("name", (str,), "a string")
    description = data.get("description", "")
    scen = need("scenario", (str,), "a shipped scenario name or a TOML file")
    scen_path = scen if (base / scen).suffix == "" and not (base / scen).exists() else str(base / scen)
    if scenario is not None:
        scen_text, scen_path = scenario
    try:
        if scenario is None:
            scen_text = scenario_text(scen_path)
        scenario = loads_scenario(scen_text, scen_path)
    except ScenarioError as exc:
        raise SpecError(f"{source}: field 'scenario': {exc}") from None

    ctrls = _controllers(need("controllers", (list,), f"a list of controllers from {', '.join(CONTROLLERS)}"),
                         source)
    seed, draws, duration = _counts(data, source)

    ground = scenario.reference_table.get("kind") == "ground"
    script_source, steps = None, ()
    if "script" in data:
        script_source, steps = _script(data["script"], base, source)
    if ground and not steps:
        raise SpecError(f"{source}: field 'script' is required: scenario {scen!r} is flown from the ground "
                        "([reference] kind = \"ground\"), the script is its ground station")
    if steps and not ground:
        raise SpecError(f"{source}: field 'script' needs a scenario flown from the ground ([reference] kind = "
                        f"\"ground\"); {scen!r} flies a scripted reference")

    vary = data.get("vary", {})
    if not isinstance(vary, dict):
        raise SpecError(f"{source}: [vary] must be a table")
    axes = tuple(_axis(k, v, source) for k, v in vary.items())
    spec = Spec(name=name, source=source, scenario_source=scen_path, scenario_text=scen_text,
                controllers=tuple(ctrls), axes=axes, seed=seed, draws=draws,
                duration_s=float(duration) if duration is not None else None,
                description=str(description), script_source=script_source, steps=steps, text=text)
    if spec.n_samples > MAX_SAMPLES:
        raise SpecError(f"{source}: {spec.n_samples} samples; at most {MAX_SAMPLES:,}")
    # every parameter must make sense on this scenario: check the extremes of each axis now,
    # so a bad SPEC is refused before the first flight, not in the middle of a campaign
    _check_on_scenario(spec, scenario)
    return spec


def _controllers(ctrls: list, source: str) -> list:
    """The SPEC's controllers, each known and named once (SpecError otherwise)."""
    if not ctrls:
        raise SpecError(f"{source}: field 'controllers' is empty")
    try:
        ctrls = [str(controller_named(c)) for c in ctrls]
    except ConfigError as exc:
        raise SpecError(f"{source}: field 'controllers': {exc}") from None
    if len(set(ctrls)) != len(ctrls):
        raise SpecError(f"{source}: field 'controllers' names a controller twice")
    return ctrls


def _counts(data: dict, source: str) -> tuple[int, int, float | None]:
    """The SPEC's seed (>= 0), draws (1..1000000) and duration_s (> 0 or None), checked."""
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise SpecError(f"{source}: field 'seed' must be an integer >= 0, got {seed!r}")
    draws = data.get("draws", 1)
    if not isinstance(draws, int) or isinstance(draws, bool) or not 1 <= draws <= 1_000_000:
        raise SpecError(f"{source}: field 'draws' must be an integer in 1..1000000, got {draws!r}")
    duration = data.get("duration_s")
    if duration is not None and (not isinstance(duration, int | float) or isinstance(duration, bool)
                                 or not math.isfinite(duration) or duration <= 0):
        raise SpecError(f"{source}: field 'duration_s' must be a number > 0 (s), got {duration!r}")
    return seed, draws, duration


def _script(value, base: Path, source: str):
    from fcu.script import ScriptError, load_script

    if not isinstance(value, str):
        raise SpecError(f"{source}: field 'script' must be a file name, got {value!r}")
    p = base / value
    if not p.exists():
        shipped = resources.files("sim.scenarios").joinpath(value)
        if shipped.is_file():
            p = Path(str(shipped))
    try:
        return str(p), tuple(load_script(p))
    except ScriptError as exc:
        raise SpecError(f"{source}: field 'script': {exc}") from None


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _axis(name: str, raw, source: str) -> Axis:
    def at(sub: str = "") -> str:
        return f"{source}: field 'vary.{name}{sub}'"

    where = at()
    if name not in PARAMETERS:
        raise SpecError(f"{where}: unknown parameter; expected one of {', '.join(PARAMETERS)}")
    par = PARAMETERS[name]
    if isinstance(raw, dict):
        if len(raw) != 1 or next(iter(raw)) not in DISTRIBUTIONS:
            raise SpecError(f"{where}: give one of {', '.join(DISTRIBUTIONS)} (e.g. {{ grid = [...] }}), got {raw!r}")
        dist, args = next(iter(raw.items()))
        if not isinstance(args, list) or not args:
            raise SpecError(f"{at('.' + dist)}: must be a non-empty list, got {args!r}")
    else:
        dist, args = "fixed", [raw]
    if dist in ("uniform", "loguniform", "normal", "randint"):
        if len(args) != 2 or not all(_number(a) for a in args):
            raise SpecError(f"{at('.' + dist)}: must be two numbers, got {args!r}")
        if par.kind == "level":
            raise SpecError(f"{where}: {name} is a level ({', '.join(WIND_LEVELS)}); use grid or choice")
        if dist in ("uniform", "loguniform", "randint") and not args[0] <= args[1]:
            raise SpecError(f"{at('.' + dist)}: needs lo <= hi, got {args!r}")
        if dist == "loguniform" and args[0] <= 0:
            raise SpecError(f"{at('.loguniform')}: needs lo > 0, got {args!r}")
        if dist == "normal" and args[1] < 0:
            raise SpecError(f"{at('.normal')}: needs std >= 0, got {args!r}")
        if dist == "randint" and not all(float(a).is_integer() for a in args):
            raise SpecError(f"{at('.randint')}: must be two integers, got {args!r}")
        if par.kind == "int" and dist != "randint":
            raise SpecError(f"{where}: {name} is an integer; use grid, choice or randint")
        values = args if dist != "normal" else []  # a normal's tails are checked per draw
    else:
        values = args
    for v in values:
        _check_value(par, v, where)
    if dist == "grid" and len(set(map(json.dumps, args))) != len(args):
        raise SpecError(f"{at('.grid')}: a value is given twice: {args!r}")
    return Axis(name, dist, tuple(args))


def _check_value(par: Parameter, v, where: str) -> None:
    if par.kind == "level":
        if v not in WIND_LEVELS:
            raise SpecError(f"{where}: {v!r} is not one of {', '.join(WIND_LEVELS)}")
        return
    if not _number(v):
        raise SpecError(f"{where}: {v!r} is not a finite number ({par.unit})")
    if par.kind == "int" and not float(v).is_integer():
        raise SpecError(f"{where}: {v!r} is not an integer")
    if (par.lo is not None and v < par.lo) or (par.hi is not None and v > par.hi):
        rng = f"[{par.lo if par.lo is not None else '-inf'}, {par.hi if par.hi is not None else 'inf'}]"
        raise SpecError(f"{where}: {v!r} is outside {rng} ({par.unit}): {par.doc}")


def _check_on_scenario(spec: Spec, scenario) -> None:
    names = {a.name for a in spec.axes}
    where = f"{spec.source}: field 'vary"
    grabs = [e for e in scenario.payload if e.mass_kg > scenario.mass_kg * (1 + 1e-9)]
    if names & {"payload_fraction", "inertia_scale"} and not grabs:
        raise SpecError(f"{where}.{sorted(names & {'payload_fraction', 'inertia_scale'})[0]}': scenario "
                        f"{scenario.name!r} has no payload event heavier than the vehicle to scale")
    if "payload_t_s" in names:
        if not scenario.payload or scenario.payload[0].trigger != "time":
            raise SpecError(f"{where}.payload_t_s': scenario {scenario.name!r} has no payload event on time "
                            "(trigger = \"time\") first")
        axis = next(a for a in spec.axes if a.name == "payload_t_s")
        latest = axis.args[0] + 4 * axis.args[1] if axis.dist == "normal" else max(axis.args)
        duration = spec.duration_s or scenario.duration_s
        if latest >= duration:
            raise SpecError(f"{where}.payload_t_s': up to {latest:g} s, not before the end of the flight "
                            f"(duration_s = {duration:g} s)")
    if "thrust_to_weight" in names and scenario.actuators.kind != "quad_x":
        raise SpecError(f"{where}.thrust_to_weight': scenario {scenario.name!r} has ideal actuators (no "
                        "thrust limit); it needs [actuators] kind = \"quad_x\"")
    if "noise_scale" in names and scenario.sensors.truth:
        raise SpecError(f"{where}.noise_scale': scenario {scenario.name!r} flies on the truth ([sensors] "
                        "truth = true); the noise scale needs sensors, such as realistic")
    if "seed" in names and scenario.sensors.truth and "wind" not in names and scenario.wind is None:
        raise SpecError(f"{where}.seed': scenario {scenario.name!r} has no sensors and no wind: a seed "
                        "changes nothing")
    # build the variants at every grid corner (and the first draw) and load them: a value that
    # fits its range but not this scenario (a payload time beyond the duration, a lag the
    # physics step cannot hold) is refused here, naming the sample
    for k in sorted({0, spec.n_samples - 1}):
        s = sample(spec, k)
        try:
            variant_text(spec, s)
        except (ConfigError, ValueError) as exc:
            raise SpecError(f"{spec.source}: sample {k} ({format_values(s.values)}): {exc}") from None


# ---------------------------------------------------------------------------------------------
# the samples

@dataclass(frozen=True)
class Sample:
    index: int
    grid_index: int
    draw: int
    controller: str
    values: dict[str, Any]


def sample(spec: Spec, k: int) -> Sample:
    """Sample ``k`` of ``spec`` (0 <= k < spec.n_samples): the same values on every machine."""
    if not 0 <= k < spec.n_samples:
        raise SpecError(f"{spec.source}: sample {k} does not exist (0..{spec.n_samples - 1})")
    nc = len(spec.controllers)
    controller = spec.controllers[k % nc]
    rest = k // nc
    draw, g = rest % spec.draws, rest // spec.draws
    values: dict[str, Any] = {}
    grid = spec.grid_axes
    sizes = [len(a.args) for a in grid]
    idx = []
    for size in reversed(sizes):  # the last axis varies fastest, as itertools.product
        idx.append(g % size)
        g //= size
    for axis, i in zip(grid, reversed(idx), strict=True):
        values[axis.name] = axis.args[i]
    rng = np.random.default_rng((spec.seed, rest // spec.draws, draw))
    for axis in spec.axes:
        if not axis.is_grid:
            values[axis.name] = axis.draw(rng)
    values = {a.name: values[a.name] for a in spec.axes}  # the SPEC's order
    for a in spec.axes:
        if a.dist == "normal":
            _check_value(PARAMETERS[a.name], values[a.name], f"{spec.source}: sample {k}: vary.{a.name}")
    return Sample(k, rest // spec.draws, draw, controller, values)


def format_values(values: dict) -> str:
    return ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items())


def scenario_changes(spec: Spec, scenario, values: dict) -> dict:
    """scenario_text_variant changes making the base scenario into the sample's."""
    from gcs_tools.bench.robustness import noise_changes

    ch: dict[str, Any] = {}
    if spec.duration_s is not None:
        ch["duration_s"] = spec.duration_s
        w0, w1 = scenario.fitness_window_s
        if w1 > spec.duration_s:
            ch["metrics.fitness_window_s"] = [min(w0, spec.duration_s / 2), spec.duration_s]
    m0, i0 = scenario.mass_kg, np.asarray(scenario.inertia_kgm2, dtype=float)
    if values.keys() & {"payload_fraction", "inertia_scale", "payload_t_s"}:
        events = []
        t_first = next((e.t_s for e in scenario.payload if e.trigger == "time"), None)
        shift = values["payload_t_s"] - t_first if "payload_t_s" in values else 0.0
        for e in scenario.payload:
            m, j = e.mass_kg, np.asarray(e.inertia_kgm2, dtype=float)
            if m > m0 * (1 + 1e-9):  # a grab: scale its increments
                f_file = m / m0 - 1.0
                f = values.get("payload_fraction", f_file)
                s = values.get("inertia_scale", 1.0)
                m = m0 * (1.0 + f)
                j = i0 + (j - i0) * (f / f_file) * s
            entry = {"trigger": e.trigger, "mass_kg": float(m), "inertia_kgm2": [float(x) for x in j]}
            if e.t_s is not None:
                entry["t_s"] = float(e.t_s + shift)
            events.append(entry)
        ch["payload"] = events
    if "motor_tau_s" in values:
        ch["actuators.motor_tau_s"] = float(values["motor_tau_s"])
    if "thrust_to_weight" in values:
        ch["actuators.motor_thrust_max_n"] = float(values["thrust_to_weight"]) * m0 * scenario.gravity_mps2 / 4.0
    if "disturbance_scale" in values:
        k = float(values["disturbance_scale"])
        ch["disturbance.w2"] = [{"t_s": t, "w2_radps2": [float(x) * k for x in w]}
                                for t, w in scenario.disturbance.schedule]
    if "noise_scale" in values:
        ch.update(noise_changes(scenario, float(values["noise_scale"])))
    if "wind" in values:
        if values["wind"] == "none":
            ch["wind"] = None
        else:
            ch["wind.turbulence"] = values["wind"]
    if "seed" in values:
        seed = int(values["seed"])
        if not scenario.sensors.truth:
            ch["sensors.seed"] = seed
        wind_on = values["wind"] != "none" if "wind" in values else scenario.wind is not None
        if wind_on:
            ch["wind.seed"] = seed + 1
    return ch


def variant_text(spec: Spec, s: Sample) -> str:
    """The TOML text of sample ``s``'s scenario, its controller in [fcu] (checked by loading)."""
    from sim.scenario import ScenarioError, loads_scenario, scenario_text_variant

    base = loads_scenario(spec.scenario_text, spec.scenario_source)
    ch = scenario_changes(spec, base, s.values)
    ch["fcu.controller"] = s.controller
    ch["name"] = f"{spec.name}-{s.index}"
    ch["description"] = (f"campaign {spec.name} sample {s.index}: {s.controller}, {format_values(s.values)} "
                         f"(base {base.name})")
    try:
        text = scenario_text_variant(spec.scenario_text, spec.scenario_source, **ch)
    except ScenarioError as exc:
        raise SpecError(str(exc)) from None
    from fcu.config import flight_config_from_table

    flight_config_from_table(loads_scenario(text, f"{spec.name} sample {s.index}").fcu_table)
    return text
