import dataclasses
import math

import numpy as np
import pytest

from sim.actuators import ActuatorSpec, make_actuators
from sim.disturbance import Disturbance
from sim.plant import GroundContact, QuadPlant
from sim.scenario import load_scenario
from sim.simulation import Simulation


def _plant(kind="ideal", tau=0.0, ground=None, z0=1.0, dist=None):
    act = make_actuators(ActuatorSpec(kind, 0.25, 0.016, 15.0 if kind == "quad_x" else None, tau))
    x0 = [0.0] * 12
    x0[2] = z0
    return QuadPlant(2.33, (0.16, 0.16, 0.32), 9.8, act, dist or Disturbance(), ground, x0)


def test_hover_holds_and_free_fall_falls():
    p = _plant()
    hover = (2.33 * 9.8 / 4,) * 4
    for k in range(1000):
        p.step(hover, k * 1e-3, 1e-3, 2)
    assert np.allclose(p.x, [0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0], atol=1e-9)
    q = _plant()
    q.step((0.0,) * 4, 0.0, 0.5, 50)
    assert q.x[2] == pytest.approx(1.0 - 0.5 * 9.8 * 0.25, rel=1e-9)


def test_rk4_is_fourth_order():
    def final(substeps):
        p = _plant(dist=Disturbance("eq37", ((0.0, (0.2, 0.4, 0.1)),)))
        cmd = (6.0, 5.5, 5.8, 5.4)
        for k in range(10):
            p.step(cmd, k * 0.05, 0.05, substeps)
        return np.array(p.x)

    ref = final(400)
    e1 = np.abs(final(5) - ref).max()
    e2 = np.abs(final(10) - ref).max()
    assert e1 / e2 > 12  # 2^4 = 16 for a fourth-order method


def test_motor_lag_is_first_order_and_limited():
    p = _plant("quad_x", tau=0.02)
    p.actuators.initialise((0.0,) * 4)
    p.step((20.0, 20.0, 20.0, 20.0), 0.0, 0.02, 20)  # one time constant, clipped to 15 N
    assert p.actuators.motor_thrust_n[0] == pytest.approx(15.0 * (1 - math.exp(-1)), rel=1e-9)


def test_ground_contact_holds_until_thrust_exceeds_weight():
    p = _plant(ground=GroundContact(0.0), z0=0.0)
    assert p.on_ground
    p.step((5.0,) * 4, 0.0, 0.5, 50)  # 20 N < 22.8 N weight
    assert p.x[2] == 0.0 and p.on_ground
    p.step((7.0,) * 4, 0.5, 0.5, 50)  # 28 N lifts it
    assert p.x[2] > 0.01 and not p.on_ground


def test_payload_event_changes_truth_at_its_time():
    sc = load_scenario("paper")
    sim = Simulation(dataclasses.replace(sc, duration_s=4.001), 1000)
    hover = (2.33 * 9.8 / 4,) * 4
    while sim.time_usec < 3_999_000:
        sim.advance(hover)
    assert sim.truth().mass_kg == 2.33
    sim.advance(hover)
    assert sim.time_usec == 4_000_000
    assert sim.truth().mass_kg == pytest.approx(3.495)
    assert sim.truth().inertia_kgm2 == pytest.approx((0.24, 0.24, 0.48))
    assert sim.truth().w2_radps2 == pytest.approx((0.45, 0.9, 0.225))
