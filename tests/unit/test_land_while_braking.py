"""A LAND (or any long leg) planned while the setpoint is still braking goes straight: the
braking motion is not carried metres aside by a long polynomial (found by three vehicles
landing right after a DO_REPOSITION: one flew 4.5 m past its target while descending)."""

from __future__ import annotations

import math

import pytest

from contract.frames import VehicleState
from fcu.vehicle.commander import Commander
from fcu.vehicle.setpoints import FlatOutput, SetpointLimits, plan_leg


def _lateral_peak(seg, p0, t0_s: float, t1_s: float, n: int = 400) -> float:
    return max(math.hypot(seg.sample(t0_s + (t1_s - t0_s) * k / n).pos_zup_m[0] - p0[0],
                          seg.sample(t0_s + (t1_s - t0_s) * k / n).pos_zup_m[1] - p0[1]) for k in range(n + 1))


@pytest.mark.parametrize("before_end_s", [0.3, 0.5, 0.7])
def test_a_landing_leg_from_a_braking_setpoint_is_refused_so_the_vehicle_stops_first(before_end_s):
    lim = SetpointLimits(1.0, 2.0, 8.0)
    rep = plan_leg(FlatOutput((0.0, 0.0, 2.5), yaw_zup_rad=0.0), (4.0, 0.0, 3.0), None, 0.0, 2.0, lim)
    t = rep.t0_s + rep.duration_s - before_end_s
    now = rep.sample(t)
    p = now.pos_zup_m
    assert 1e-3 < math.hypot(*now.vel_zup_mps) < 0.2  # slowing down near the target
    # the old plan went on to x = 7.2 m while descending; now there is no such leg
    assert plan_leg(now, (p[0], p[1], -0.3), None, t, 0.6, lim) is None


def test_commander_land_while_braking_comes_down_within_a_few_centimetres_of_where_it_stopped():
    def S(pos, vel):  # the vehicle exactly on its setpoint
        return VehicleState(tuple(pos), tuple(vel), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    c = Commander()
    c.update(S((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), 0.0)
    assert c.arm(True) == "ACCEPTED"
    c.navigator.fly_to((0.0, 0.0, 2.5))
    c.set_mode("HOLD")
    t = 0.0
    for _ in range(200):  # climb
        t += 0.05
        sp = c.navigator.sample(t)
        c.update(S(sp.pos_zup_m, sp.vel_zup_mps), t)
    c.navigator.fly_to((4.0, 0.0, 3.0), speed=2.0)
    t_end = t + c.navigator.segment.duration_s
    while t < t_end - 0.7:
        t += 0.01
        sp = c.navigator.sample(t)
        c.update(S(sp.pos_zup_m, sp.vel_zup_mps), t)
    stop_x = sp.pos_zup_m[0]
    assert c.land() == "ACCEPTED"
    peak = 0.0
    for _ in range(4000):  # 40 s: the brake, then the descent to the ground
        t += 0.01
        sp = c.navigator.sample(t)
        c.update(S(sp.pos_zup_m, sp.vel_zup_mps), t)
        peak = max(peak, abs(sp.pos_zup_m[0] - stop_x), abs(sp.pos_zup_m[1]))
        if sp.pos_zup_m[2] < 0.05:
            break
    assert sp.pos_zup_m[2] < 0.05  # it came down
    assert peak < 0.3  # and straight: at most the brake's few centimetres aside
