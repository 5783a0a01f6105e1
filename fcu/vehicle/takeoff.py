"""The motors' spool-up after arming and the take-off ramp (as PX4's mc_pos_control
Takeoff/Takeoff.cpp, TakeoffHandling), sans I/O, on sim time.

PX4's states, in order: DISARMED -> (armed) SPOOLUP -> (COM_SPOOLUP_TIME after arming)
READY_FOR_TAKEOFF -> (a take-off is wanted) RAMPUP -> (MPC_TKO_RAMP_T later) FLIGHT ->
(landed) READY_FOR_TAKEOFF; disarming goes back to DISARMED from anywhere. Several steps may
happen in one update (PX4's fall-through), so with both times 0 a take-off asked for on
arming flies at once.

What the Commander does in each (fcu.vehicle.commander):

- SPOOLUP: the motors rise from 0 to idle over COM_SPOOLUP_TIME (PX4: "motors and
  propellers spool up to idle speed before getting commanded to spin faster"); a take-off,
  mission start, offboard or stick take-off asked for meanwhile waits for it.
- READY_FOR_TAKEOFF: idle.
- RAMPUP: every motor goes from idle to the flight core's own command, idle + p (law - idle)
  with p from 0 to 1 over MPC_TKO_RAMP_T, while the setpoint waits on the ground; at the end
  the take-off's climb starts from there. PX4 ramps its velocity loop's upward limit from
  -g / MPC_Z_VEL_P_ACC (zero thrust) to the climb speed instead: the adaptive thrust law has
  no velocity loop, so the collective itself is what ramps. Either way the thrust grows
  smoothly from where the ground left it instead of stepping to the hover thrust.
- FLIGHT: the flight core's command.

The adaptation (m_hat, and the rate law's estimates, which PX4's rate controller likewise
counts as spooled up only COM_SPOOLUP_TIME after arming) is frozen before FLIGHT: the motors
are limited and the ground carries the vehicle, so the laws' errors are not the vehicle's.
"""

from __future__ import annotations

import enum


class TakeoffState(enum.IntEnum):
    """PX4's TakeoffState, ordered as it is (``state < FLIGHT``: not taken off)."""

    DISARMED = 0
    SPOOLUP = 1
    READY_FOR_TAKEOFF = 2
    RAMPUP = 3
    FLIGHT = 4


class TakeoffHandling:
    """The spool-up and take-off ramp's state (PX4's TakeoffHandling) and their progress."""

    def __init__(self) -> None:
        self.state = TakeoffState.DISARMED
        self.armed_at_s = 0.0  # sim time the spool-up started
        self.ramp_from_s = 0.0  # sim time the take-off ramp started

    def arm(self, t_s: float) -> None:
        """Armed at sim time t_s (s): the spool-up starts."""
        self.state, self.armed_at_s = TakeoffState.SPOOLUP, t_s

    def update(self, t_s: float, armed: bool, want_takeoff: bool, on_ground: bool, spoolup_s: float,
               ramp_s: float) -> TakeoffState:
        """One tick at sim time t_s (s).

        Parameters
        ----------
        armed : the motors are armed.
        want_takeoff : a mode that leaves the ground was selected on the ground.
        on_ground : the Commander is in a ground state (armed idle, or landed): a flight ends.
        spoolup_s : COM_SPOOLUP_TIME (s, >= 0).
        ramp_s : MPC_TKO_RAMP_T (s, >= 0; 0: no ramp).
        """
        S = TakeoffState
        if not armed:
            self.state = S.DISARMED
            return self.state
        if self.state == S.DISARMED:  # armed since the last update
            self.arm(t_s)
        if self.state == S.SPOOLUP and t_s - self.armed_at_s >= spoolup_s:
            self.state = S.READY_FOR_TAKEOFF
        if self.state == S.READY_FOR_TAKEOFF and want_takeoff:
            self.state, self.ramp_from_s = S.RAMPUP, t_s
        if self.state == S.RAMPUP:
            if not want_takeoff:  # the take-off was called off (hold, setpoints lost, disarm)
                self.state = S.READY_FOR_TAKEOFF
            elif t_s - self.ramp_from_s >= ramp_s:
                self.state = S.FLIGHT
        elif self.state == S.FLIGHT and on_ground:
            self.state = S.READY_FOR_TAKEOFF
        return self.state

    def spoolup_fraction(self, t_s: float, spoolup_s: float) -> float:
        """How far the spool-up is (0 at arming, 1 at idle), at sim time t_s."""
        if self.state != TakeoffState.SPOOLUP or spoolup_s <= 0.0:
            return 1.0
        return min(max((t_s - self.armed_at_s) / spoolup_s, 0.0), 1.0)

    def ramp_fraction(self, t_s: float, ramp_s: float) -> float | None:
        """During RAMPUP, p in [0, 1): the share of the flight core's command above idle the
        motors get; None otherwise."""
        if self.state != TakeoffState.RAMPUP:
            return None
        if ramp_s <= 0.0:
            return 1.0
        return min(max((t_s - self.ramp_from_s) / ramp_s, 0.0), 1.0)
