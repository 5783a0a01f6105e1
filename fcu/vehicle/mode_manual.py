"""POSCTL and ALTCTL, flown from the sticks (as PX4's position and altitude modes; sans I/O,
on sim time): selecting them, the manual take-off and landing, stick loss. The stick laws
and setpoints are in ``manual``.

As PX4 does it:

- Selecting POSCTL or ALTCTL needs manual control heard within COM_RC_LOSS_T (PX4's mode
  requirements); it is accepted disarmed, armed on the ground and in the air.
- On the ground (armed: the Commander's IDLE or LANDED, the heartbeat saying POSCTL/ALTCTL)
  the motors stay at idle until the throttle stick asks for a takeoff: above 65 %
  (FlightTaskManualAltitude::_checkTakeoff, stick z < -0.3 of [-1, 1]); then the stick's climb
  rate takes it off (TakeoffHandling: ready_for_takeoff -> rampup -> flight).
- Flying, a touchdown with the throttle not asking to climb (the land detector on the ground
  for LAND_CONFIRM) is a landing (TakeoffHandling: flight -> ready_for_takeoff): idle, and
  COM_DISARM_LAND later the Commander disarms, still in POSCTL/ALTCTL.
- Stick loss in the air: NAV_RCL_ACT.
"""

from __future__ import annotations

from fcu.vehicle.commander_config import LinkLossAction
from fcu.vehicle.flight_mode import ModeVehicle
from fcu.vehicle.manual import (
    YAW_LEAD_S,
    AltitudeSetpoint,
    PositionSetpoint,
    StickInput,
    Sticks,
    altitude_command,
    position_command,
)
from fcu.vehicle.modes import MANUAL_MODES, Mode
from fcu.vehicle.results import Result

TAKEOFF_THROTTLE = 0.65  # FlightTaskManualAltitude::_checkTakeoff: stick z < -0.3 (throttle above 65 %)


class ManualMode:
    """POSCTL and ALTCTL (one mode, two stick laws) and the sticks they fly (StickInput)."""

    def __init__(self) -> None:
        self.sticks = StickInput()  # the last MANUAL_CONTROL
        self._steered_t_s = 0.0  # the last tick a manual mode steered its setpoint
        self._refused: tuple | None = None  # the last stick refusal told (why, source)

    def accept(self, v: ModeVehicle, sticks: Sticks, source: tuple[int, int], wall_s: float | None) -> bool:
        """A MANUAL_CONTROL from ``source``; False (with a text, once per source) if
        COM_RC_IN_MODE does not take it."""
        why = self.sticks.accept(sticks, source, v.cfg.rc_in_mode, v.t_s, wall_s)
        if why is not None:
            if self._refused != (why, source):
                self._refused = (why, source)
                v.text(why)
            return False
        return True

    def _lost(self, v: ModeVehicle) -> bool:
        return self.sticks.lost(v.t_s, v.wall_s, v.cfg.rc_loss_s)

    def on_enter(self, v: ModeVehicle, mode: Mode) -> Result:
        """POSCTL or ALTCTL asked for: disarmed, armed on the ground or in the air."""
        if self._lost(v):
            v.text(f"{mode} refused: no manual control (MANUAL_CONTROL) within {v.cfg.rc_loss_s:g} s")
            return Result.TEMPORARILY_REJECTED
        if not v.armed:
            v.set_mode(v.mode, nav_state=mode)  # flown from the ground once armed
            return Result.ACCEPTED
        if v.landed:  # on the ground: idle until the throttle takes it off
            if v.mode in (Mode.IDLE, Mode.LANDED):
                v.set_mode(v.mode, nav_state=mode)
            else:  # taking off (TAKEOFF, OFFBOARD, a manual takeoff) but still on the ground
                v.navigator.rest_on_ground()
                v.set_mode(Mode.IDLE, nav_state=mode)
            return Result.ACCEPTED
        if mode != v.mode:
            self._fly(v, mode)
        return Result.ACCEPTED

    def _fly(self, v: ModeVehicle, mode: Mode, why: str | None = None) -> None:
        """Steer a new setpoint from the sticks, from where the setpoint is now."""
        nav = v.navigator
        now = nav.setpoint_state()
        seg = PositionSetpoint(now, v.t_s) if mode == Mode.POSCTL else AltitudeSetpoint(now, v.t_s)
        nav.follow(seg)
        if isinstance(seg, PositionSetpoint):
            seg.command(now.vel_zup_mps, None)
        elif v.state is not None:
            seg.track(v.state.pos_zup_m, v.state.vel_zup_mps)
        self._steered_t_s = v.t_s
        v.set_mode(mode, why=why)

    def on_ground(self, v: ModeVehicle) -> bool:
        """Armed on the ground (IDLE, LANDED) in POSCTL/ALTCTL: take off once the throttle
        is above TAKEOFF_THROTTLE. True if it did."""
        if v.nav_state not in MANUAL_MODES or self.sticks.sticks is None or self._lost(v):
            return False
        if self.sticks.sticks.throttle <= TAKEOFF_THROTTLE:
            return False
        self._fly(v, v.nav_state, why="throttle up: takeoff")
        return True

    def on_held(self, v: ModeVehicle, t_s: float) -> None:
        """A stick take-off waiting for the motors (the spool-up, the ramp): the sticks lost
        meanwhile call it off, back to idle on the ground."""
        if self.sticks.lost(t_s, v.wall_s, v.cfg.rc_loss_s):
            v.text("manual control lost on the ground: takeoff called off")
            v.navigator.rest_on_ground()
            v.set_mode(Mode.IDLE, nav_state=v.nav_state)

    def on_tick(self, v: ModeVehicle, state, t_s: float) -> None:
        """POSCTL / ALTCTL flying: steer the setpoint from the last sticks; a touchdown with
        the throttle not climbing lands; without sticks for COM_RC_LOSS_T (both clocks),
        NAV_RCL_ACT."""
        cfg = v.cfg
        if self._lost(v):
            action = cfg.rc_loss_action
            v.text(f"manual control lost ({cfg.rc_loss_s:g} s): {action}")
            {LinkLossAction.RTL: v.rtl, LinkLossAction.LAND: v.land}.get(action, v.hold)()
            return
        st = self.sticks.sticks or Sticks()
        nav = v.navigator
        seg = nav.segment
        if isinstance(seg, PositionSetpoint):
            vel, yaw_rate = position_command(st, seg.y[0], cfg, nav.climb_mps)
            climbing = vel[2] > 0.0
            seg.steer(vel, yaw_rate, t_s, cfg.accel_mps2, self._steered_t_s)
        else:
            seg.track(state.pos_zup_m, state.vel_zup_mps)
            acc, vz, yaw_rate = altitude_command(st, seg.yaw_zup_rad, cfg, nav.climb_mps)
            climbing = vz > 0.0
            seg.command(acc, vz, seg.yaw_zup_rad + yaw_rate * YAW_LEAD_S)
        self._steered_t_s = t_s
        if v.landed and not climbing and v.landed_for_s() > cfg.land_confirm_s:
            nav.rest_on_ground()
            v.set_mode(Mode.LANDED, why="touched down")  # still POSCTL/ALTCTL: COM_DISARM_LAND disarms
