"""The parameter protocol (DESIGN 5): PARAM_REQUEST_LIST/READ/SET with PARAM_VALUE, and
MAV_CMD_PREFLIGHT_STORAGE through an injected store.

Parameters belong to owners: "flight" (the FlightCore's config), "link" (the monitor's
LinkConfig) and, with a vehicle, "commander" (CommanderConfig). A PARAM_SET builds a new
config (fcu.params.with_param) or keeps the old value and says why in a STATUSTEXT: out of
range, restart-only, or tuning a component this flight core does not have (``spec.needs``).
The start-up values (PREFLIGHT_STORAGE param1 = 2) are captured when the protocol is made.
"""

from __future__ import annotations

from dataclasses import dataclass

from contract.codec import mavlink
from fcu.params import ParamSpec, apply_params_text, params_text, value_of, with_param
from fcu.vehicle.speeds import SPEED_MAX_MPS

M = mavlink
FIXED = "fixed"  # the owner of read-only parameters


@dataclass(frozen=True, slots=True)
class FixedLimits:
    """Limits a ground station reads as parameters but cannot set (owner "fixed")."""

    speed_max_mps: float = SPEED_MAX_MPS  # MPC_XY_VEL_MAX: DO_CHANGE_SPEED and goto speeds are capped here


def param_id(raw) -> str:
    """A param_id field: 16 chars, NUL-terminated unless all 16 are used."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0][:16]


class ParamProtocol:
    """``owners``: name -> (get, set) of that owner's config object. ``store``: an object
    with read() -> str and write(text), raising OSError (fcu.links.param_store), or None."""

    def __init__(self, link, core, specs: tuple[ParamSpec, ...], owners: dict, store=None) -> None:
        self.link, self.core, self.specs, self.store = link, core, specs, store
        self._owners = owners
        self._by_id = {s.id: s for s in specs}
        self.defaults = params_text(self.configs(), specs)  # the start-up values
        self.listeners: list = []  # told (id, value) of every parameter that changed (the flight log)

    def values(self) -> dict[str, float]:
        """Every parameter's current wire value, by id."""
        configs = self.configs()
        return {s.id: value_of(configs[s.owner], s) for s in self.specs}

    def _changed(self, ids) -> None:
        for pid in ids:
            value = self.value(self._by_id[pid])
            for listener in self.listeners:
                listener(pid, value)

    def configs(self) -> dict:
        return {name: get() for name, (get, _) in self._owners.items()}

    def _apply(self, configs: dict) -> None:
        for name, obj in configs.items():
            get, put = self._owners[name]
            if obj is not get():
                put(obj)

    def missing(self, spec: ParamSpec) -> str | None:
        """Why ``spec`` cannot take a value on this vehicle, or None."""
        if spec.owner == FIXED:
            return f"{spec.id} is read-only here"
        if spec.needs and getattr(self.core, spec.needs, None) is None:
            return f"{spec.id} does nothing on this vehicle (its flight core has no {spec.needs})"
        return None

    def value(self, spec: ParamSpec) -> float:
        return value_of(self.configs()[spec.owner], spec)

    def _param_value(self, index: int) -> bytes:
        spec, mav = self.specs[index], self.link.codec.mav
        return mav.param_value_encode(spec.id.encode(), self.value(spec), M.MAV_PARAM_TYPE_REAL32,
                                      len(self.specs), index).pack(mav)

    def _spec(self, pid: str) -> ParamSpec | None:
        return self._by_id.get(pid)

    # -- messages ----------------------------------------------------------------------------
    def handle_param_request_list(self, msg, addr) -> list[bytes]:
        if not self.link.for_us(msg):
            return []
        return [self._param_value(i) for i in range(len(self.specs))]

    def handle_param_request_read(self, msg, addr) -> list[bytes]:
        if not self.link.for_us(msg):
            return []
        if 0 <= msg.param_index < len(self.specs):
            return [self._param_value(msg.param_index)]
        spec = self._spec(param_id(msg.param_id))
        if spec is None:
            self.link.statustext(M.MAV_SEVERITY_WARNING, f"unknown parameter {param_id(msg.param_id)!r}")
            return []
        return [self._param_value(self.specs.index(spec))]

    def handle_param_set(self, msg, addr) -> list[bytes]:
        link = self.link
        if not link.for_us(msg):
            return []
        pid = param_id(msg.param_id)
        spec = self._spec(pid)
        if spec is None:
            link.stats.param_refused += 1
            link.statustext(M.MAV_SEVERITY_WARNING, f"PARAM_SET: unknown parameter {pid!r}")
            return []
        index = self.specs.index(spec)
        old = self.value(spec)
        try:
            if not spec.live:
                raise ValueError(f"{pid} takes effect only with a restart")
            why = self.missing(spec)
            if why is not None:
                raise ValueError(why)
            self._apply({spec.owner: with_param(self.configs()[spec.owner], spec, float(msg.param_value))})
        except ValueError as exc:  # ConfigError included: the old value stays
            link.stats.param_refused += 1
            link.statustext(M.MAV_SEVERITY_WARNING, f"{exc}; kept {old:g}")
            return [self._param_value(index)]
        link.stats.param_sets += 1
        self._changed((pid,))
        link.log(f"fcu: param {pid} = {self.value(spec):g} (was {old:g}) "
                 f"from {msg.get_srcSystem()}/{msg.get_srcComponent()}")
        return [self._param_value(index)]

    # -- MAV_CMD_PREFLIGHT_STORAGE -----------------------------------------------------------
    def _load(self, text: str, source: str) -> tuple[list[str], list[str]]:
        configs, applied, errors = apply_params_text(self.configs(), text, source, live_only=True,
                                                     refuse=self.missing, by_id=self._by_id)
        self._apply(configs)
        self._changed(applied)
        return applied, errors

    def handle_cmd_preflight_storage(self, cmd) -> int:
        """param1: 0 read the parameter file, 1 write it, 2 reset to the start-up values (as
        PX4: the mission storage in param2 is not kept across restarts here)."""
        link, action = self.link, cmd.params[0]
        if action == 2:
            self._load(self.defaults, "defaults")
            commander = getattr(link, "commander", None)
            if commander is not None:
                commander.reset_overrides()  # a DO_CHANGE_SPEED too: back to MPC_XY_CRUISE
            link.statustext(M.MAV_SEVERITY_INFO, "parameters reset to the start-up values")
            return M.MAV_RESULT_ACCEPTED
        if action not in (0, 1):
            return M.MAV_RESULT_DENIED
        if self.store is None:
            link.statustext(M.MAV_SEVERITY_WARNING, "no parameter file: start the fcu with --params FILE")
            return M.MAV_RESULT_DENIED
        try:
            if action == 1:
                self.store.write(params_text(self.configs(), self.specs, link.system_id, link.component_id))
                link.statustext(M.MAV_SEVERITY_INFO, f"parameters saved ({len(self.specs)})")
                link.log(f"fcu: parameters written to {self.store}")
                return M.MAV_RESULT_ACCEPTED
            text = self.store.read()
        except OSError as exc:
            link.statustext(M.MAV_SEVERITY_ERROR, f"parameter file: {exc.strerror or exc}")
            link.log(f"fcu: parameter file {self.store}: {exc}")
            return M.MAV_RESULT_FAILED
        applied, errors = self._load(text, str(self.store))
        for e in errors:
            link.log(f"fcu: WARNING: {e}")
        link.statustext(M.MAV_SEVERITY_INFO if not errors else M.MAV_SEVERITY_WARNING,
                        f"parameters loaded: {len(applied)} set, {len(errors)} refused")
        return M.MAV_RESULT_ACCEPTED
