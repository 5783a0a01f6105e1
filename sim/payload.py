"""Payload events: the mass and inertia of the vehicle change at a time, or on a gripper
command (grab / release, issued by the fcu over the lockstep link)."""

from __future__ import annotations

from dataclasses import dataclass

Vec3 = tuple[float, float, float]

TRIGGERS = ("time", "grab", "release")


@dataclass(frozen=True, slots=True)
class PayloadEvent:
    """From this event on the vehicle has ``mass_kg`` and ``inertia_kgm2`` (diagonal)."""

    mass_kg: float
    inertia_kgm2: Vec3
    trigger: str = "time"
    t_s: float | None = None


class PayloadSchedule:
    """Hands out each time-triggered event once, when its time has come."""

    def __init__(self, events: tuple[PayloadEvent, ...]) -> None:
        self.events = events
        self._timed = sorted((e for e in events if e.trigger == "time"), key=lambda e: e.t_s)
        self._next = 0
        self._used_gripper: set[int] = set()

    def due(self, t_s: float) -> list[PayloadEvent]:
        out = []
        while self._next < len(self._timed) and self._timed[self._next].t_s <= t_s + 1e-12:
            out.append(self._timed[self._next])
            self._next += 1
        return out

    def on_gripper(self, trigger: str) -> PayloadEvent | None:
        """The first event for a gripper action ("grab" or "release") not yet used."""
        for i, e in enumerate(self.events):
            if e.trigger == trigger and i not in self._used_gripper:
                self._used_gripper.add(i)
                return e
        return None
