"""The parameter table: every gain and limit as a MAVLink parameter (16-char PX4-like ids).

Each parameter is declared once, with the config field it maps to, its unit, its range and
whether it can change in flight. The wrapper converts units (degrees on the wire for tilt),
so the laws never see a parameter name. A PARAM_SET builds a new FlightConfig with
``dataclasses.replace``; FlightCore applies it between ticks.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import struct
from dataclasses import dataclass

from fcu.config import ConfigError, FlightConfig, VehicleModel, preset
from fcu.vehicle.commander_config import (
    TAKEOFF_ALT_RANGE_M,
    FenceAction,
    LinkLossAction,
    StickInputMode,
)


@dataclass(frozen=True, slots=True)
class ParamSpec:
    id: str
    path: str  # dotted config path, e.g. "rate.k_per_s"
    index: int | None  # element of a tuple field, or None
    unit: str
    lo: float  # the practical preset's range on its own airframe; the range checked is range_of()
    hi: float
    live: bool = True  # False: needs a restart (rates, delay, airframe)
    scale: float = 1.0  # wire value = config value * scale (e.g. rad -> deg)
    choices: tuple = ()  # an enum field (its StrEnum's members, or the values): wire value is the index
    owner: str = "flight"  # whose field: "flight" (FlightConfig), "commander" (CommanderConfig), "link"
    # the FlightCore attribute this parameter tunes ("lag_comp"): without it (None) the
    # parameter would be accepted and do nothing, so the ground link refuses it
    needs: str = ""
    # the range scales with the airframe as scaled_to_vehicle scales the value: "mass"
    # (x m / m0) or "inertia" (x I / I0 of the axis ``index``); "" stays
    scales: str = ""

    def __post_init__(self) -> None:
        if len(self.id) > 16:
            raise ValueError(f"param id {self.id!r} is longer than 16 characters")


def _one(pid: str, path: str, unit: str, lo: float, hi: float, index: int | None = None, **kw) -> ParamSpec:
    return ParamSpec(pid, path, index, unit, lo, hi, **kw)


def _axes(prefix: str, path: str, unit: str, lo: float, hi: float, names: str = "RPY", **kw):
    return [ParamSpec(f"{prefix}_{n}", path, i, unit, lo, hi, **kw) for i, n in enumerate(names)]


# The ranges a vehicle survives (issue 10.8), found by `python -m gcs_tools.analysis.param_sweep`: the
# practical preset flown in process through a hover, a 1 m step and a payload step with one
# parameter moved at a time (criteria in that module). The ranges below are the practical
# preset's on its own airframe (2.33 kg, 1 kHz); PRESET_RANGES holds where the paper preset
# (10 kHz, its continuous-time gains) differs, found by `python -m gcs_tools.analysis.param_sweep
# --preset paper` (the same flight on the paper scenario, ideal actuators; the parameters whose
# paper value lies above the practical range). ``scales``: ranges of parameters that
# scaled_to_vehicle scales with the airframe (mass; per axis inertia) scale by the same factor
# relative to the preset's own airframe (range_of). The airframe description (QS_MASS_NOM,
# QS_INERTIA_NOM_*, QS_MOT_TMAX; restart-only) is not a gain: it keeps wide absolute ranges,
# a Crazyflie (0.03 kg, 1.43e-5 kg m^2, 0.14 N) to a heavy lifter, unswept.
# Swept again for issue 20 item 5 (w3_hat from the inertia identifier, K = 100 on roll and
# pitch): the rate gains' ranges shrank (QS_RATE_K_R/P 2 -> 2.5 at the bottom, QS_RATE_K_Y
# [0.06, 600] -> [1, 400]: eq. 33's w3_hat had moved the loop gain back from an extreme K),
# and QS_POS_KD_X/Y 40 -> 15, QS_ANG_K_Y 30 -> 25 (saturation above 15 % of the periods at
# the old ends with the stiffer rate loop); the others held.
PARAMS: tuple[ParamSpec, ...] = (
    *_axes("QS_POS_KP", "position.kp_per_s2", "1/s^2", 2.0, 20.0, "XY"),
    _one("QS_POS_KP_Z", "position.kp_per_s2", "1/s^2", 0.02, 2000.0, 2),  # z flies on QS_THR_*
    *_axes("QS_POS_KD", "position.kd_per_s", "1/s", 0.6, 15.0, "XY"),
    _one("QS_POS_KD_Z", "position.kd_per_s", "1/s", 0.01, 250.0, 2),
    _one("QS_TILT_MAX", "position.tilt_max_rad", "deg", 8.0, 80.0, scale=180.0 / math.pi),
    _one("QS_THR_KA", "thrust.ka_n_per_m", "N/m", 300.0, 1e4, scales="mass"),
    _one("QS_THR_KB", "thrust.kb_ns_per_m", "N s/m", 25.0, 500.0, scales="mass"),
    _one("QS_MASS_GAMMA", "thrust.gamma", "", 0.2, 2000.0, scales="mass"),
    _one("QS_MASS_Q1", "thrust.q_diag", "", 0.5, 4000.0, 0),
    _one("QS_MASS_Q2", "thrust.q_diag", "", 1e-3, 40.0, 1),
    _one("QS_MASS_LAW", "thrust.mass_law", "enum", 0, 1, choices=("lyapunov", "paper")),
    _one("QS_MASS_MIN", "thrust.mass_bounds_kg", "kg", 0.25, 2.0, 0, scales="mass"),
    _one("QS_MASS_MAX", "thrust.mass_bounds_kg", "kg", 2.5, 10.0, 1, scales="mass"),
    *_axes("QS_ANG_K", "angle.k_eta_per_s", "1/s", 0.3, 8.0, "RP"),
    _one("QS_ANG_K_Y", "angle.k_eta_per_s", "1/s", 0.01, 25.0, 2),
    *_axes("QS_RATE_K", "rate.k_per_s", "1/s", 2.5, 150.0, "RP"),
    _one("QS_RATE_K_Y", "rate.k_per_s", "1/s", 1.0, 400.0, 2),
    *_axes("QS_RATE_G1", "rate.gamma1", "", 0.0, 1e5),
    *_axes("QS_RATE_G2", "rate.gamma2", "", 0.0, 6000.0, "RP"),
    _one("QS_RATE_G2_Y", "rate.gamma2", "", 0.0, 1e4, 2),
    *_axes("QS_RATE_G3", "rate.gamma3", "", 0.0, 1e6, scales="inertia"),
    _one("QS_LAG_TAU", "rate.lag_comp_tau_s", "s", 1e-4, 0.1, needs="lag_comp"),
    _one("QS_LAG_BOOST", "rate.lag_comp_boost_max", "", 1.0, 100.0, needs="lag_comp"),
    # The inertia identifier (fcu.config.InertiaIdGains) and the system-identification sweep a
    # ground station starts (MAV_CMD_DO_AUTOTUNE_ENABLE; fcu.config.Sweep, after ArduPilot's
    # SID_* parameters). Not from the sweep of gcs_tools.analysis.param_sweep: they act only while a
    # sweep runs; the ranges are ArduPilot's SID_* ranges where it has them, else what the
    # identifier's filters and fit stay meaningful at (issue 20 item 5).
    _one("QS_INID_ON", "rate.inertia_id.enabled", "enum", 0, 1, choices=(False, True), needs="inertia_id"),
    _one("QS_INID_SWEEP", "rate.inertia_id.sweep_only", "enum", 0, 1, choices=(False, True), needs="inertia_id"),
    _one("QS_INID_TAU", "rate.inertia_id.motor_tau_s", "s", 0.002, 0.2, needs="inertia_id"),
    _one("QS_INID_LP", "rate.inertia_id.lowpass_hz", "Hz", 0.5, 50.0, needs="inertia_id"),
    _one("QS_INID_HP", "rate.inertia_id.highpass_hz", "Hz", 0.01, 5.0, needs="inertia_id"),
    _one("QS_INID_MEM", "rate.inertia_id.memory_s", "s", 0.2, 60.0, needs="inertia_id"),
    _one("QS_INID_EXC", "rate.inertia_id.excitation_min_radps2", "rad/s^2", 0.01, 10.0, needs="inertia_id"),
    _one("QS_SID_AXIS", "sysid.axis", "enum", 0, 2, choices=("roll", "pitch", "yaw")),
    _one("QS_SID_MAGNITUDE", "sysid.magnitude_radps", "deg/s", 0.5, 180.0, scale=180.0 / math.pi),
    _one("QS_SID_F_START", "sysid.f_start_hz", "Hz", 0.01, 100.0),
    _one("QS_SID_F_STOP", "sysid.f_stop_hz", "Hz", 0.01, 100.0),
    _one("QS_SID_T_FADE_IN", "sysid.t_fade_in_s", "s", 0.0, 20.0),
    _one("QS_SID_T_REC", "sysid.t_record_s", "s", 0.1, 255.0),
    _one("QS_SID_T_FADEOUT", "sysid.t_fade_out_s", "s", 0.0, 5.0),
    # the airframe description (restart-only, absolute; the practical vehicle is not protected
    # by these: below its 2.5 m0 g / 4 = 14.27 N the controller limits itself short of the motors)
    _one("QS_MASS_NOM", "vehicle.mass_nominal_kg", "kg", 0.01, 100.0, live=False),
    *_axes("QS_INERTIA_NOM", "vehicle.inertia_nominal_kgm2", "kg m^2", 1e-6, 10.0, "XYZ", live=False),
    _one("QS_MOT_TMAX", "vehicle.motor_thrust_max_n", "N", 0.01, 1000.0, live=False),
    _one("QS_RATE_HZ", "inner_rate_hz", "Hz", 250.0, 1e4, live=False),
    _one("QS_POS_HZ", "outer_rate_hz", "Hz", 20.0, 1000.0, live=False),
    _one("QS_DELAY_STEPS", "delay_steps", "", 0, 4, live=False),
)
# Where a preset's range differs from the table's (the practical preset's): the paper preset's
# from `python -m gcs_tools.analysis.param_sweep --preset paper` (86 flights, 290 s on 2 cores), on its
# own airframe. "span": nothing failed within the search span (x 1e-3 .. x 1e3 of the paper
# value, within the pre-sweep range), so that end is the span's, not a failure.
_PAPER = {
    **dict.fromkeys(("QS_POS_KP_X", "QS_POS_KP_Y"), (0.5, 2000.0)),  # span both ends
    **dict.fromkeys(("QS_POS_KD_X", "QS_POS_KD_Y"), (80.0, 500.0)),  # diverges at 67 and 670
    "QS_POS_KD_Z": (400.0, 600.0),  # diverges at 375 and 670
    "QS_MASS_Q2": (150.0, 1.5e5),  # m_hat off 12 % at 100; diverges at 1.8e5
    **dict.fromkeys(("QS_ANG_K_R", "QS_ANG_K_P", "QS_ANG_K_Y"), (0.1, 1000.0)),  # span
    **dict.fromkeys(("QS_RATE_K_R", "QS_RATE_K_P", "QS_RATE_K_Y"), (1.0, 1e4)),  # span
    **dict.fromkeys(("QS_RATE_G2_R", "QS_RATE_G2_P", "QS_RATE_G2_Y"), (0.0, 1e6)),  # span (0: off)
    "QS_POS_HZ": (1e4, 1e4),  # 5 kHz diverges (the paper's gains are continuous-time)
}
PRESET_RANGES: dict[str, dict[str, tuple[float, float]]] = {"paper": _PAPER}
# The vehicle's own settings (fcu.vehicle.CommanderConfig), PX4's names; flown from the
# ground only.
VEHICLE_PARAMS: tuple[ParamSpec, ...] = tuple(ParamSpec(*a, owner="commander", **kw) for *a, kw in (
    ("COM_DL_LOSS_T", "dl_loss_s", None, "s", 1.0, 300.0, {}),
    ("NAV_DLL_ACT", "dl_action", None, "enum", 0, 3, {"choices": tuple(LinkLossAction)}),
    ("COM_FAIL_ACT_T", "failsafe_act_s", None, "s", 0.0, 60.0, {}),
    ("COM_OF_LOSS_T", "offboard_timeout_s", None, "s", 0.1, 60.0, {}),
    ("GF_ACTION", "fence_action", None, "enum", 0, 5, {"choices": tuple(FenceAction)}),
    ("GF_MAX_HOR_DIST", "fence_radius_m", None, "m", 0.0, 1e4, {}),
    ("GF_MAX_VER_DIST", "fence_alt_m", None, "m", 0.0, 1e4, {}),
    ("MPC_XY_CRUISE", "speed_mps", None, "m/s", 0.1, 20.0, {}),
    ("MPC_Z_VEL_MAX_UP", "climb_mps", None, "m/s", 0.1, 10.0, {}),
    ("MPC_LAND_SPEED", "land_mps", None, "m/s", 0.1, 5.0, {}),
    ("MPC_ACC_HOR", "accel_mps2", None, "m/s^2", 0.1, 20.0, {}),
    ("MPC_JERK_AUTO", "jerk_mps3", None, "m/s^3", 0.5, 200.0, {}),
    ("NAV_ACC_RAD", "acceptance_m", None, "m", 0.05, 50.0, {}),
    ("RTL_RETURN_ALT", "rtl_alt_m", None, "m", 0.5, 500.0, {}),
    ("MIS_TAKEOFF_ALT", "takeoff_alt_m", None, "m", *TAKEOFF_ALT_RANGE_M, {}),
    ("COM_DISARM_LAND", "disarm_after_land_s", None, "s", 0.0, 60.0, {}),
    # the take-off (fcu.vehicle.takeoff): PX4's ranges and defaults (1 s, 3 s)
    ("COM_SPOOLUP_TIME", "spoolup_s", None, "s", 0.0, 30.0, {}),
    ("MPC_TKO_RAMP_T", "takeoff_ramp_s", None, "s", 0.0, 5.0, {}),
    # stick input (MANUAL_CONTROL) and POSCTL / ALTCTL (fcu.vehicle.manual)
    ("COM_RC_IN_MODE", "rc_in_mode", None, "enum", 0, 4, {"choices": tuple(StickInputMode)}),
    ("COM_RC_LOSS_T", "rc_loss_s", None, "s", 0.1, 35.0, {}),
    ("NAV_RCL_ACT", "rc_loss_action", None, "enum", 1, 3, {"choices": tuple(LinkLossAction)}),
    ("MPC_VEL_MANUAL", "manual_speed_mps", None, "m/s", 0.5, 20.0, {}),
    ("MPC_MAN_TILT_MAX", "manual_tilt_max_rad", None, "deg", 1.0, 85.0, {"scale": 180.0 / math.pi}),
    ("MPC_MAN_Y_MAX", "manual_yaw_rate_max_radps", None, "deg/s", 1.0, 400.0, {"scale": 180.0 / math.pi}),
    ("MPC_HOLD_DZ", "stick_deadzone", None, "", 0.0, 0.5, {}),
    ("MPC_XY_MAN_EXPO", "stick_expo_xy", None, "", 0.0, 1.0, {}),
    ("MPC_Z_MAN_EXPO", "stick_expo_z", None, "", 0.0, 1.0, {}),
    ("MPC_YAW_EXPO", "stick_expo_yaw", None, "", 0.0, 1.0, {}),
)) + (
    # read-only (owner "fixed", refused by PARAM_SET with a STATUSTEXT): the horizontal speed
    # limit every speed request is capped at; QGC's PX4 path looks for it before it offers to
    # change the speed (DO_CHANGE_SPEED). A vehicle's only, like the rest of this table.
    ParamSpec("MPC_XY_VEL_MAX", "speed_max_mps", None, "m/s", 0.0, 100.0, owner="fixed"),
)
# The ground link's own monitor (fcu.links.ground.LinkConfig).
LINK_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("QS_EST_PIN_T", "est_pin_s", None, "s", 0.1, 600.0, owner="link"),
    ParamSpec("QS_REJ_TEXT_T", "rejected_text_s", None, "s", 0.5, 600.0, owner="link"),
)
BY_ID = {p.id: p for p in (*PARAMS, *VEHICLE_PARAMS, *LINK_PARAMS)}
# ArduCopter's names for the same fields, in its units (cm, cm/s, centidegrees: ``scale``),
# listed beside the others by a ground link speaking ArduCopter's dialect (--autopilot
# ardupilot) only; the PX4 and QS_ names stay in both. Names and units as ArduCopter's
# parameter docs (WPNAV_*, RTL_ALT, LAND_SPEED, ANGLE_MAX, FENCE_*, FS_GCS_TIMEOUT,
# GUID_TIMEOUT, DISARM_DELAY, PILOT_TKOFF_ALT, LOIT_SPEED); the ranges are ours.
_CM = 100.0
ARDUPILOT_PARAMS: tuple[ParamSpec, ...] = tuple(ParamSpec(*a, owner="commander", **kw) for *a, kw in (
    ("WPNAV_SPEED", "speed_mps", None, "cm/s", 10.0, 2000.0, {"scale": _CM}),
    ("WPNAV_SPEED_UP", "climb_mps", None, "cm/s", 10.0, 1000.0, {"scale": _CM}),
    ("WPNAV_ACCEL", "accel_mps2", None, "cm/s/s", 10.0, 2000.0, {"scale": _CM}),
    ("WPNAV_RADIUS", "acceptance_m", None, "cm", 5.0, 5000.0, {"scale": _CM}),
    ("LAND_SPEED", "land_mps", None, "cm/s", 10.0, 500.0, {"scale": _CM}),
    ("RTL_ALT", "rtl_alt_m", None, "cm", 50.0, 50000.0, {"scale": _CM}),
    ("PILOT_TKOFF_ALT", "takeoff_alt_m", None, "cm", TAKEOFF_ALT_RANGE_M[0] * _CM, TAKEOFF_ALT_RANGE_M[1] * _CM,
     {"scale": _CM}),
    ("LOIT_SPEED", "manual_speed_mps", None, "cm/s", 50.0, 2000.0, {"scale": _CM}),
    ("DISARM_DELAY", "disarm_after_land_s", None, "s", 0.0, 60.0, {}),
    ("FS_GCS_TIMEOUT", "dl_loss_s", None, "s", 1.0, 300.0, {}),
    ("GUID_TIMEOUT", "offboard_timeout_s", None, "s", 0.1, 60.0, {}),
    ("FENCE_RADIUS", "fence_radius_m", None, "m", 0.0, 1e4, {}),
    ("FENCE_ALT_MAX", "fence_alt_m", None, "m", 0.0, 1e4, {}),
)) + (
    ParamSpec("ANGLE_MAX", "position.tilt_max_rad", None, "cdeg", 800.0, 8000.0, scale=18000.0 / math.pi),
)


@functools.cache
def _preset_vehicle(name: str) -> VehicleModel | None:
    try:
        return preset(name).vehicle
    except ConfigError:
        return None


def airframe_factor(spec: ParamSpec, config) -> float:
    """What scaled_to_vehicle multiplies ``spec``'s value by to move ``config``'s preset from
    its own airframe to ``config.vehicle``: m / m0, I / I0 of the axis, or 1.0 (exactly 1.0 on
    the preset's own airframe, and for a parameter that does not scale)."""
    ref = _preset_vehicle(getattr(config, "preset", None) or "") if spec.scales else None
    if ref is None:
        return 1.0
    if spec.scales == "mass":
        return config.vehicle.mass_nominal_kg / ref.mass_nominal_kg
    if spec.scales == "inertia":
        return config.vehicle.inertia_nominal_kgm2[spec.index] / ref.inertia_nominal_kgm2[spec.index]
    raise ValueError(f"{spec.id}: unknown scaling {spec.scales!r}")


def range_of(spec: ParamSpec, config) -> tuple[float, float]:
    """The range (lo, hi, wire units) ``spec`` is checked against on ``config``: the preset's
    own (PRESET_RANGES, else the table's), scaled to the config's airframe (airframe_factor)."""
    if spec.owner != "flight":
        return spec.lo, spec.hi
    lo, hi = PRESET_RANGES.get(getattr(config, "preset", ""), {}).get(spec.id, (spec.lo, spec.hi))
    k = airframe_factor(spec, config)
    return lo * k, hi * k


def _get(config, path: str):
    obj = config
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _set(config, path: str, value):
    head, _, rest = path.partition(".")
    if not rest:
        return dataclasses.replace(config, **{head: value})
    return dataclasses.replace(config, **{head: _set(getattr(config, head), rest, value)})


def value_of(config: FlightConfig, spec: ParamSpec) -> float:
    """The parameter's wire value (float), or NaN when the option is off (None)."""
    v = _get(config, spec.path)
    if spec.choices:
        return float(spec.choices.index(v))
    if v is None:
        return float("nan")
    if spec.index is not None:
        v = v[spec.index]
    return float(v) * spec.scale


def float32(x: float) -> float:
    """``x`` rounded to the nearest float32, as PARAM_VALUE and PARAM_SET carry it."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def with_param(config: FlightConfig, spec: ParamSpec, wire_value: float, *,
               bounds: tuple[float, float] | None = None) -> FlightConfig:
    """A new config with the parameter set; ConfigError (naming the id) if the value is
    not finite, out of range, or makes the config invalid. The old config is untouched.

    The range is ``range_of(spec, config)`` (``bounds`` instead, if given: the sweep's
    (-inf, inf)), checked against the bounds rounded to float32: a ground station sends back
    the advertised bound (0.01 becomes 0.009999999776), which must be accepted; a value in
    range only by that rounding is stored as the bound itself."""
    if not math.isfinite(wire_value):
        raise ConfigError(f"{spec.id}: {wire_value!r} is not a finite number")
    lo, hi = range_of(spec, config) if bounds is None else bounds
    if not float32(lo) <= wire_value <= float32(hi):
        raise ConfigError(f"{spec.id}: {wire_value:g} out of range [{lo:g}, {hi:g}] {spec.unit}")
    wire_value = min(max(wire_value, lo), hi)
    if spec.choices:
        if wire_value != int(wire_value):
            raise ConfigError(f"{spec.id}: {wire_value:g} is not one of 0..{len(spec.choices) - 1}")
        value = spec.choices[int(wire_value)]
    elif spec.path == "delay_steps":
        if wire_value != int(wire_value):
            raise ConfigError(f"{spec.id}: {wire_value:g} is not a whole number")
        value = int(wire_value)
    else:
        value = wire_value / spec.scale
        if spec.index is not None:
            current = _get(config, spec.path)
            if current is None:
                raise ConfigError(f"{spec.id}: the option is off in this preset")
            current = list(current)
            current[spec.index] = value
            value = tuple(current)
    try:
        return _set(config, spec.path, value)
    except (ConfigError, TypeError, ValueError) as exc:
        raise ConfigError(f"{spec.id}: {exc}") from None


# -- the parameter file (QGroundControl's .params format; MAVProxy's "NAME VALUE" lines too) --
MAV_PARAM_TYPE_REAL32 = 9


def params_text(owners: dict, specs=PARAMS, system_id: int = 1, component_id: int = 1) -> str:
    """Every parameter that has a value, as QGroundControl writes a parameter file.
    ``owners`` maps an owner name ("flight", "commander", "link") to its config object; a
    bare FlightConfig stands for {"flight": it}."""
    owners = owners if isinstance(owners, dict) else {"flight": owners}
    lines = [f"# Onboard parameters for Vehicle {system_id} (quadsitl)", "#",
             "# Vehicle-Id Component-Id Name Value Type"]
    for spec in specs:
        if spec.owner not in owners:
            continue
        v = value_of(owners[spec.owner], spec)
        if math.isfinite(v):
            lines.append(f"{system_id}\t{component_id}\t{spec.id}\t{v:.9g}\t{MAV_PARAM_TYPE_REAL32}")
    return "\n".join(lines) + "\n"


def apply_params_text(owners, text: str, source: str = "<params>", *, live_only: bool = False,
                      refuse=None, by_id: dict | None = None) -> tuple[object, list[str], list[str]]:
    """Apply a parameter file: (new owners, ids applied, one error per bad line). ``owners``
    as in params_text (a bare FlightConfig in, a FlightConfig out). A bad line (unknown id,
    not a number, out of range; with live_only, a restart-only parameter) is reported and
    skipped; the others still apply. Values equal to the current one (to 7 digits) are left
    alone and not counted; ids of an owner not given are refused. ``refuse(spec)``, if
    given, returns why a parameter may not be set here (or None). ``by_id``: the ids known
    (default BY_ID; a ground link passes its own table, ArduCopter's names included)."""
    by_id = BY_ID if by_id is None else by_id
    bare = not isinstance(owners, dict)
    owners = dict({"flight": owners} if bare else owners)
    applied, errors = [], []
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.replace(",", " ").split()
        if len(fields) >= 4 and fields[0].isdigit() and fields[1].isdigit():
            pid, value = fields[2], fields[3]  # QGC: sysid compid name value type
        elif len(fields) == 2:
            pid, value = fields  # MAVProxy: name value
        else:
            errors.append(f"{source}:{n}: expected 'NAME VALUE' or QGC's 5 columns, got {raw!r}")
            continue
        spec = by_id.get(pid)
        if spec is None or spec.owner not in owners:
            errors.append(f"{source}:{n}: unknown parameter {pid!r}")
            continue
        try:
            wire = float(value)
        except ValueError:
            errors.append(f"{source}:{n}: {pid}: {value!r} is not a number")
            continue
        obj = owners[spec.owner]
        if math.isclose(wire, value_of(obj, spec), rel_tol=1e-7, abs_tol=1e-12):
            continue  # as it is (the file keeps 9 significant digits)
        if live_only and not spec.live:
            errors.append(f"{source}:{n}: {pid} takes effect only with a restart; kept")
            continue
        why = refuse(spec) if refuse is not None else None
        if why is not None:
            errors.append(f"{source}:{n}: {why}; kept")
            continue
        try:
            owners[spec.owner] = with_param(obj, spec, wire)
        except ConfigError as exc:
            errors.append(f"{source}:{n}: {exc}")
            continue
        applied.append(pid)
    return (owners["flight"] if bare else owners), applied, errors
