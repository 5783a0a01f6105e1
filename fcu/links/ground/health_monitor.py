"""The ground link's health monitor: what the operator should hear about, as STATUSTEXT.

At 10 Hz of sim time: an estimate pinned at its projection bound for QS_EST_PIN_T, a payload
the vehicle cannot carry (told once, again after 5 % of thrust margin came back), and a
rate-limited count of rejected packets (QS_REJ_TEXT_T).
"""

from __future__ import annotations

from dataclasses import dataclass

from contract.codec import mavlink

M = mavlink
PERIOD_US = 100_000
CARRY_HYSTERESIS = 0.15  # thrust margin at which "cannot carry" may be told again


@dataclass
class LinkConfig:
    """The ground link's own monitor (parameters QS_EST_PIN_T, QS_REJ_TEXT_T)."""

    est_pin_s: float = 2.0  # an estimate at its projection bound this long: a warning
    rejected_text_s: float = 5.0  # at most one "rejected packets" STATUSTEXT per this (sim s)


class HealthMonitor:
    """``link`` gives link_cfg, statustext and rejected_total; ``core`` its status()."""

    def __init__(self, link, core) -> None:
        self.link, self.core = link, core
        self._pinned_since: dict[str, float] = {}  # estimate -> sim time it reached its bound
        self._pinned_told: set[str] = set()
        self._rejected_told = 0
        self._rejected_text_us = -(1 << 62)
        self.due_at_us = 0  # nothing to check before this sim time (GroundLink.poll skips it)
        self._overload_told = False

    def update(self, now_us: int) -> None:
        if now_us < self.due_at_us:
            return
        self.due_at_us = now_us - now_us % PERIOD_US + PERIOD_US
        st = self.core.status()
        self._pinned(st, now_us * 1e-6)
        self._carry(st)
        self._rejected(now_us)

    def _pinned(self, st, t_s: float) -> None:
        pinned = {"mass": st.thrust_law.at_bound}
        for axis, b in zip("pqr", st.rate_law.w3_at_bound, strict=True):
            pinned[f"inertia_{axis}"] = b
        for name, at in pinned.items():
            if not at:
                self._pinned_since.pop(name, None)
                self._pinned_told.discard(name)
                continue
            since = self._pinned_since.setdefault(name, t_s)
            if t_s - since >= self.link.link_cfg.est_pin_s and name not in self._pinned_told:
                self._pinned_told.add(name)
                self.link.statustext(M.MAV_SEVERITY_WARNING,
                                     f"{name} estimate pinned at its bound {t_s - since:.1f} s")

    def _carry(self, st) -> None:
        c = self.link.commander
        if c is not None and c.adaptation_frozen:
            return  # on the ground or taking off: the ground carries part of the weight, no verdict
        if st.cannot_carry and not self._overload_told:
            self._overload_told = True
            margin = ("" if st.thrust_margin is None
                      else f": hover needs {100 * (1 - st.thrust_margin):.0f} % of max thrust")
            self.link.statustext(M.MAV_SEVERITY_CRITICAL, f"cannot carry the payload{margin}")
        elif (not st.cannot_carry and self._overload_told
              and (st.thrust_margin is None or st.thrust_margin > CARRY_HYSTERESIS)):
            self._overload_told = False  # told again if it comes back

    def _rejected(self, now_us: int) -> None:
        n = self.link.rejected_total()
        if n > self._rejected_told and now_us - self._rejected_text_us >= self.link.link_cfg.rejected_text_s * 1e6:
            self.link.statustext(M.MAV_SEVERITY_NOTICE, f"{n - self._rejected_told} packets rejected ({n} in all)")
            self._rejected_told, self._rejected_text_us = n, now_us
