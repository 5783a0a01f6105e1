"""Scenarios as TOML (DESIGN 7): the plant's truth, its events and the run's length.

The sim reads the tables it owns (``vehicle``, ``actuators``, ``sim``, ``disturbance``,
``payload``, ``metrics``) and keeps ``fcu`` and ``reference`` as raw tables for the flight
controller, which parses them itself (``fcu.config.flight_config_from_table``): the sim never
imports the controller. Every error names the field it is about.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from sim.actuators import ActuatorSpec
from sim.disturbance import ZETA_SHAPES, Disturbance
from sim.payload import TRIGGERS, PayloadEvent
from sim.plant import RK4_CONTACT_LIMIT, Drag, GroundContact
from sim.sensor_models import (
    GPS_MODELS,
    BaroConfig,
    GpsConfig,
    ImuConfig,
    MagConfig,
    MocapConfig,
    SensorConfig,
)
from sim.wind import TURBULENCE, Gust, WindConfig

Vec3 = tuple[float, float, float]


class ScenarioError(ValueError):
    """A scenario file is unreadable or a field in it is invalid; the message names it."""


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    source: str
    duration_s: float
    mass_kg: float
    inertia_kgm2: Vec3
    gravity_mps2: float
    actuators: ActuatorSpec
    physics_dt_s: float
    ground: GroundContact | None  # None: no ground ([sim] ground_contact = false)
    initial_pos_zup_m: Vec3
    initial_yaw_zup_rad: float
    disturbance: Disturbance
    payload: tuple[PayloadEvent, ...]
    fitness_window_s: tuple[float, float]
    fcu_table: dict[str, Any] = field(default_factory=dict)
    reference_table: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    sensors: SensorConfig = field(default_factory=SensorConfig)
    wind: WindConfig | None = None  # None: still air (no [wind] table)
    drag: Drag | None = None  # None: no drag (no [drag] table), the paper's plant

    def payload_step_times_s(self) -> list[float]:
        return [e.t_s for e in self.payload if e.trigger == "time"]


class _Table:
    """Typed reads from a TOML table that name the field on error."""

    def __init__(self, data: Any, where: str) -> None:
        if not isinstance(data, dict):
            raise ScenarioError(f"{where or 'scenario'} must be a table")
        self.data = data
        self.where = where
        self.used: set[str] = set()

    def _path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def _get(self, key: str, default: Any) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                raise ScenarioError(f"missing field {self._path(key)!r}")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = None, *, positive: bool = False,
               non_negative: bool = False) -> float:
        v = self._get(key, default)
        if v is None:
            return v
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ScenarioError(f"field {self._path(key)!r} must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise ScenarioError(f"field {self._path(key)!r} must be > 0, got {v!r}")
        if non_negative and v < 0:
            raise ScenarioError(f"field {self._path(key)!r} must be >= 0, got {v!r}")
        return float(v)

    def vec(self, key: str, default: Any = None, n: int = 3, *, positive: bool = False) -> tuple:
        v = self._get(key, default)
        if v is None:
            return v
        if not isinstance(v, list | tuple) or len(v) != n:
            raise ScenarioError(f"field {self._path(key)!r} must be an array of {n} numbers, got {v!r}")
        out = []
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise ScenarioError(f"field {self._path(key)}[{i}] must be a finite number, got {x!r}")
            if positive and x <= 0:
                raise ScenarioError(f"field {self._path(key)}[{i}] must be > 0, got {x!r}")
            out.append(float(x))
        return tuple(out)

    def string(self, key: str, default: Any = None, choices: tuple[str, ...] = ()) -> str:
        v = self._get(key, default)
        if not isinstance(v, str):
            raise ScenarioError(f"field {self._path(key)!r} must be a string, got {v!r}")
        if choices and v not in choices:
            raise ScenarioError(f"field {self._path(key)!r} must be one of {choices}, got {v!r}")
        return v

    def boolean(self, key: str, default: Any = None) -> bool:
        v = self._get(key, default)
        if not isinstance(v, bool):
            raise ScenarioError(f"field {self._path(key)!r} must be true or false, got {v!r}")
        return v

    def table(self, key: str) -> _Table:
        return _Table(self._get(key, {}), self._path(key))

    def array_of_tables(self, key: str) -> list[_Table]:
        v = self._get(key, [])
        if not isinstance(v, list):
            raise ScenarioError(f"field {self._path(key)!r} must be an array of tables")
        return [_Table(item, f"{self._path(key)}[{i}]") for i, item in enumerate(v)]

    def raw(self, key: str) -> dict[str, Any]:
        v = self._get(key, {})
        if not isinstance(v, dict):
            raise ScenarioError(f"field {self._path(key)!r} must be a table")
        return v

    def check_unknown(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise ScenarioError(f"unknown field {self._path(extra[0])!r}")


_REQUIRED = object()


def parse_scenario(data: dict[str, Any], source: str = "<string>") -> Scenario:
    top = _Table(data, "")
    name = top.string("name", _REQUIRED)
    description = top.string("description", "")
    duration = top.number("duration_s", _REQUIRED, positive=True)

    veh = top.table("vehicle")
    mass = veh.number("mass_kg", _REQUIRED, positive=True)
    inertia = veh.vec("inertia_kgm2", _REQUIRED, positive=True)
    gravity = veh.number("gravity_mps2", 9.8, positive=True)
    arm = veh.number("arm_length_m", 0.25, positive=True)
    yaw_c = veh.number("yaw_moment_per_thrust_m", 0.016, positive=True)
    veh.check_unknown()

    act = top.table("actuators")
    kind = act.string("kind", "ideal", ("ideal", "quad_x"))
    tmax = act.number("motor_thrust_max_n", None, positive=True)
    tau_m = act.number("motor_tau_s", 0.0, non_negative=True)
    act.check_unknown()
    if kind == "quad_x" and tmax is None:
        raise ScenarioError("field 'actuators.motor_thrust_max_n' is required for kind = 'quad_x'")
    actuators = ActuatorSpec(kind, arm, yaw_c, tmax, tau_m)

    sim = top.table("sim")
    physics_dt = sim.number("physics_dt_s", 1e-4, positive=True)
    ground_model = _ground_model(sim)
    pos0 = sim.vec("initial_pos_zup_m", [0.0, 0.0, 0.0])
    yaw0 = sim.number("initial_yaw_zup_rad", 0.0)
    ground = _parse_ground(sim, ground_model, mass, gravity, arm)
    sim.check_unknown()
    if ground is not None and pos0[2] < 0.0:
        raise ScenarioError("field 'sim.initial_pos_zup_m'[2] is below the ground")

    disturbance = _parse_disturbance(top.table("disturbance"))
    events = _parse_payload(top)

    if ground is not None:
        _check_ground_step(ground, physics_dt, mass, inertia, events)

    met = top.table("metrics")
    window = met.vec("fitness_window_s", [2.0, duration], n=2)
    met.check_unknown()
    if not 0.0 <= window[0] < window[1] <= duration + 1e-9:
        raise ScenarioError(f"field 'metrics.fitness_window_s' must lie within [0, duration_s], got {list(window)}")

    sensors = _parse_sensors(top.table("sensors"))
    wind = _parse_wind(top.table("wind")) if "wind" in data else None
    drag = _parse_drag(top.table("drag"), mass * gravity) if "drag" in data else None

    fcu_table = top.raw("fcu")
    reference_table = top.raw("reference")
    top.check_unknown()
    return Scenario(
        name=name, source=source, duration_s=duration, mass_kg=mass, inertia_kgm2=inertia,
        gravity_mps2=gravity, actuators=actuators, physics_dt_s=physics_dt,
        ground=ground, initial_pos_zup_m=pos0, initial_yaw_zup_rad=yaw0,
        disturbance=disturbance, payload=events,
        fitness_window_s=window, fcu_table=fcu_table, reference_table=reference_table,
        description=description, sensors=sensors, wind=wind, drag=drag,
    )


def _parse_disturbance(dist: _Table) -> Disturbance:
    """[disturbance]: zeta's shape and the w2 schedule (sorted by t_s)."""
    shape = dist.string("zeta", "none", ZETA_SHAPES)
    sched = []
    for entry in dist.array_of_tables("w2"):
        t = entry.number("t_s", _REQUIRED, non_negative=True)
        w2 = entry.vec("w2_radps2", _REQUIRED)
        entry.check_unknown()
        sched.append((t, w2))
    dist.check_unknown()
    times = [t for t, _ in sched]
    if times != sorted(times):
        raise ScenarioError("field 'disturbance.w2' must be sorted by t_s")
    return Disturbance(shape, tuple(sched))


def _parse_payload(top: _Table) -> tuple[PayloadEvent, ...]:
    """[[payload]]: the payload events (a time trigger needs its t_s)."""
    events = []
    for entry in top.array_of_tables("payload"):
        trig = entry.string("trigger", "time", TRIGGERS)
        t = entry.number("t_s", None, non_negative=True)
        if trig == "time" and t is None:
            raise ScenarioError(f"missing field '{entry.where}.t_s' (trigger = 'time')")
        m = entry.number("mass_kg", _REQUIRED, positive=True)
        j = entry.vec("inertia_kgm2", _REQUIRED, positive=True)
        entry.check_unknown()
        events.append(PayloadEvent(m, j, trig, t))
    return tuple(events)


_GROUND_FIELDS = ("ground_stiffness_n_per_m", "ground_damping_ns_per_m", "ground_friction",
                  "ground_leg_radius_m", "ground_leg_height_m")


def _ground_model(sim: _Table) -> str | None:
    """``[sim] ground_contact``: true or "compliant" (four feet on springs, the default
    meaning), "rigid" (the vehicle stopped dead at the ground, for reproducing older runs),
    false (no ground)."""
    v = sim._get("ground_contact", False)
    if v is True:
        return "compliant"
    if v is False:
        return None
    if v in ("compliant", "rigid"):
        return v
    raise ScenarioError(f"field 'sim.ground_contact' must be true, false, \"compliant\" or \"rigid\", got {v!r}")


def _parse_ground(sim: _Table, model: str | None, mass: float, gravity: float, arm: float) -> GroundContact | None:
    """The ground of ``[sim]``: the compliant one's fields (sim.plant.GroundContact), each
    defaulting to GroundContact.sized_for the vehicle (its weight, its arms)."""
    given = [f for f in _GROUND_FIELDS if f in sim.data]
    if model != "compliant":
        if given:
            raise ScenarioError(f"field 'sim.{given[0]}' needs ground_contact = true (the compliant ground), "
                                f"got ground_contact = {sim.data.get('ground_contact', False)!r}")
        return None if model is None else GroundContact(0.0, "rigid")
    base = GroundContact.sized_for(mass, gravity, arm)
    changes = {}
    for f, positive in zip(_GROUND_FIELDS, (True, False, False, True, False), strict=True):
        v = sim.number(f, None, positive=positive, non_negative=not positive)
        if v is not None:
            changes[f.removeprefix("ground_")] = v
    try:
        return GroundContact(**{**{f: getattr(base, f) for f in GroundContact.__slots__}, **changes})
    except ValueError as exc:  # GroundContact's own checks (already made above, field by field)
        raise ScenarioError(f"[sim] ground: {exc}") from None


def _check_ground_step(ground: GroundContact, physics_dt: float, mass: float, inertia: Vec3,
                       events: list[PayloadEvent]) -> None:
    """The compliant ground's fastest mode, on the lightest mass and inertia the scenario
    flies, must be slow for RK4 at physics_dt_s (RK4_CONTACT_LIMIT)."""
    masses = [mass, *(e.mass_kg for e in events)]
    inertias = [inertia, *(e.inertia_kgm2 for e in events)]
    lam = max(ground.fastest_mode_radps(m, j) for m in masses for j in inertias)
    if lam * physics_dt > RK4_CONTACT_LIMIT:
        raise ScenarioError(
            f"field 'sim.ground_stiffness_n_per_m' ({ground.stiffness_n_per_m:g} N/m, damping "
            f"{ground.damping_ns_per_m:g} N s/m) gives a contact mode of {lam:.0f} 1/s, too fast for "
            f"sim.physics_dt_s = {physics_dt:g} (needs |lambda| dt <= {RK4_CONTACT_LIMIT:g}: "
            f"physics_dt_s <= {RK4_CONTACT_LIMIT / lam:.3g}, or a softer ground)")


def _outages(t: _Table, key: str) -> tuple[tuple[float, float], ...]:
    v = t._get(key, [])
    if not isinstance(v, list):
        raise ScenarioError(f"field {t._path(key)!r} must be an array of [start_s, end_s]")
    out = []
    for i, item in enumerate(v):
        if (not isinstance(item, list) or len(item) != 2
                or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in item)):
            raise ScenarioError(f"field '{t._path(key)}[{i}]' must be [start_s, end_s], got {item!r}")
        out.append((float(item[0]), float(item[1])))
    return tuple(out)


def _parse_sensors(t: _Table) -> SensorConfig:
    """The ``[sensors]`` table (sim.sensor_models): absent or ``truth = true``, no sensors."""
    try:
        truth = t.boolean("truth", True)
        seed = t._get("seed", 0)
        position = t.string("position", "mocap", ("mocap", "gps", "none"))
        origin = t.vec("origin_lat_lon_alt", list(SensorConfig().origin_lat_lon_alt))
        imu_t = t.table("imu")
        imu = ImuConfig(**{f: imu_t.number(f, getattr(ImuConfig(), f)) for f in ImuConfig.__slots__})
        imu_t.check_unknown()
        baro_t = t.table("baro")
        baro_on = baro_t.boolean("enabled", True)
        baro = BaroConfig(**{f: baro_t.number(f, getattr(BaroConfig(), f)) for f in BaroConfig.__slots__})
        baro_t.check_unknown()
        mocap_t = t.table("mocap")
        d = MocapConfig()
        mocap = MocapConfig(
            rate_hz=mocap_t.number("rate_hz", d.rate_hz), pos_std_m=mocap_t.number("pos_std_m", d.pos_std_m),
            latency_s=mocap_t.number("latency_s", d.latency_s),
            dropout_prob=mocap_t.number("dropout_prob", d.dropout_prob),
            outages_s=_outages(mocap_t, "outages_s"), attitude=mocap_t.boolean("attitude", d.attitude),
            att_std_rad=mocap_t.number("att_std_rad", d.att_std_rad))
        mocap_t.check_unknown()
        gps_t = t.table("gps")
        dg = GpsConfig()
        gps = GpsConfig(model=gps_t.string("model", dg.model, GPS_MODELS),
                        satellites=gps_t._get("satellites", dg.satellites),
                        fix_type=gps_t._get("fix_type", dg.fix_type),
                        outages_s=_outages(gps_t, "outages_s"),
                        **{f: gps_t.number(f, getattr(dg, f)) for f in GpsConfig.__slots__
                           if f not in ("model", "satellites", "fix_type", "outages_s")})
        gps_t.check_unknown()
        mag = None
        if "mag" in t.data:
            mag_t = t.table("mag")
            dm = MagConfig()
            mag = MagConfig(**{f: mag_t.number(f, getattr(dm, f)) for f in MagConfig.__slots__
                               if f != "field_ned_gauss"},
                            field_ned_gauss=tuple(mag_t.vec("field_ned_gauss", list(dm.field_ned_gauss))))
            mag_t.check_unknown()
        t.check_unknown()
        return SensorConfig(truth=truth, seed=seed, position=position, imu=imu,
                            baro=baro if baro_on else None, mocap=mocap, gps=gps,
                            origin_lat_lon_alt=origin, mag=mag)
    except ScenarioError:
        raise
    except ValueError as exc:  # the configs' own checks name the field
        raise ScenarioError(str(exc)) from None


def _parse_wind(t: _Table) -> WindConfig:
    """The ``[wind]`` table (sim.wind): zup, m/s, s; ``[[wind.gust]]`` one table per gust."""
    seed = t._get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"field 'wind.seed' must be an integer >= 0, got {seed!r}")
    steady = t.vec("steady_zup_mps", [0.0, 0.0, 0.0])
    turbulence = t.string("turbulence", "none", TURBULENCE)
    sigma = t.vec("sigma_uvw_mps", None)
    if sigma is not None and min(sigma) < 0.0:
        raise ScenarioError(f"field 'wind.sigma_uvw_mps' must be >= 0, got {list(sigma)}")
    if turbulence == "custom" and sigma is None:
        raise ScenarioError("field 'wind.sigma_uvw_mps' is required for turbulence = 'custom'")
    if turbulence != "custom" and sigma is not None:
        raise ScenarioError("field 'wind.sigma_uvw_mps' needs turbulence = 'custom' "
                            f"(got turbulence = {turbulence!r})")
    lengths = t.vec("scale_length_uvw_m", None, positive=True)
    v_min = t.number("airspeed_min_mps", 1.0, positive=True)
    gusts = []
    for g in t.array_of_tables("gust"):
        start = g.number("t_s", _REQUIRED, non_negative=True)
        amp = g.number("amplitude_mps", _REQUIRED, non_negative=True)
        direction = g.vec("direction_zup", _REQUIRED)
        if not any(direction):
            raise ScenarioError(f"field '{g.where}.direction_zup' must be a non-zero vector")
        dur = g.number("duration_s", _REQUIRED, positive=True)
        hold = g.number("hold_s", 0.0, non_negative=True)
        g.check_unknown()
        gusts.append(Gust(start, amp, direction, dur, hold))
    t.check_unknown()
    return WindConfig(seed, steady, turbulence, sigma, lengths, v_min, tuple(gusts))


def _parse_drag(t: _Table, weight_n: float) -> Drag:
    """The ``[drag]`` table (sim.plant.Drag), RotorPy's lumped coefficients; all zero by default."""
    cd = t.vec("body_cd_flu_n_per_mps2", [0.0, 0.0, 0.0])
    for i, c in enumerate(cd):
        if c < 0.0:
            raise ScenarioError(f"field drag.body_cd_flu_n_per_mps2[{i}] must be >= 0, got {c!r}")
    kd = t.number("rotor_kd_n_per_mps", 0.0, non_negative=True)
    kz = t.number("rotor_kz_n_per_mps", 0.0, non_negative=True)
    ref = t.number("rotor_thrust_ref_n", weight_n, positive=True)
    scaled = t.boolean("rotor_scales_with_thrust", True)
    t.check_unknown()
    return Drag(cd, kd, kz, ref, scaled)


def scenario_text(path: str | Path) -> str:
    """The text of a scenario file, or of a shipped one by name ("paper", "practical")."""
    p = Path(path)
    if not p.exists() and not p.suffix:
        shipped = resources.files("sim.scenarios").joinpath(f"{path}.toml")
        if shipped.is_file():
            return shipped.read_text(encoding="utf-8")
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {str(path)!r} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario file {str(path)!r} cannot be read: {exc}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario from a file path, or a shipped one by name ("paper", "practical")."""
    return loads_scenario(scenario_text(path), str(path))


def loads_scenario(text: str, source: str = "<string>") -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    try:
        return parse_scenario(data, source)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


_DELETE = None  # a change to None removes the key (the field's default applies)


def scenario_variant(name_or_path: str | Path, **changes: Any) -> str:
    """The TOML text of a scenario with ``changes`` applied, checked by loading it back.

    Parameters
    ----------
    name_or_path : a scenario file, or a shipped scenario by name ("practical").
    **changes : dotted keys into the scenario's tables and their new values, in the file's
        units (``duration_s=5.0``; through a dict for dotted keys:
        ``**{"metrics.fitness_window_s": [0.0, 5.0], "sim.physics_dt_s": 1e-3,
        "fcu.inner_rate_hz": 500.0}``). A whole array of tables is replaced by a list of
        dicts (``payload=[{...}]``); ``None`` removes the key so its default applies.

    Returns
    -------
    The TOML text (the shipped file's comments are not kept).

    Raises
    ------
    ScenarioError naming the field, if a change does not fit the scenario's tables or makes
    a field invalid (``duration_s`` shorter than ``metrics.fitness_window_s``, say).
    """
    return scenario_text_variant(scenario_text(name_or_path), str(name_or_path), **changes)


def scenario_text_variant(text: str, source: str, **changes: Any) -> str:
    """scenario_variant of a scenario's TOML ``text`` (``source`` names it in errors)."""
    import tomli_w

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    for dotted, value in changes.items():
        *tables, key = dotted.split(".")
        node = data
        for i, name in enumerate(tables):
            node = node.setdefault(name, {})
            if not isinstance(node, dict):
                raise ScenarioError(f"{source}: field {'.'.join(tables[:i + 1])!r} is not a table; "
                                    f"cannot set {dotted!r}")
        if value is _DELETE:
            node.pop(key, None)
        else:
            node[key] = list(value) if isinstance(value, tuple) else value
    try:
        text = tomli_w.dumps(data)
    except TypeError as exc:
        raise ScenarioError(f"{source}: a change cannot be written as TOML: {exc}") from None
    loads_scenario(text, f"{source} (variant)")
    return text
