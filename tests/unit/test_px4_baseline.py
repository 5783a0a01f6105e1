"""The PX4-style baseline (controller "px4", fcu/core/px4_cascade.py) flown in process on the
practical scenario: hover, a 1 m step, the +50 % payload step with its hover-thrust estimate,
and its pure pieces (the hover-thrust EKF, ControlMath, the rate PID)."""

import dataclasses
import math

import numpy as np
import pytest

from fcu.config import ConfigError, Px4Gains, VehicleModel, practical_preset
from fcu.core.px4_cascade import (
    HoverThrustEkf,
    Px4Airframe,
    Px4AttitudeControl,
    quat_between,
    qzaxis,
    thrust_to_attitude,
)
from fcu.core.trajectory import FlatOutput
from gcs_tools.inproc_runner import run_inproc, scenario_config
from sim.scenario import load_scenario


class _Step:
    """Hold the origin, then a setpoint step (no feed-forward) to ``target`` at ``t0_s``."""

    def __init__(self, target, t0_s):
        self.target, self.t0_s = target, t0_s

    def sample(self, t_s):
        return FlatOutput(self.target if t_s >= self.t0_s else (0.0, 0.0, 0.0))


def _fly(reference=None, duration_s=6.0, payload=True, **changes):
    sc = load_scenario("practical")
    sc = dataclasses.replace(sc, duration_s=duration_s, fitness_window_s=(2.0, min(6.0, duration_s)))
    if not payload:
        sc = dataclasses.replace(sc, payload=())
    cfg, ref = scenario_config(sc, controller="px4", **changes)
    return run_inproc(sc, cfg, reference or ref)


def test_px4_hovers_on_the_practical_preset():
    # GIVEN the practical airframe holding the origin, no payload WHEN px4 flies 4 s
    r = _fly(_Step((0.0, 0.0, 0.0), 0.0), duration_s=4.0, payload=False)
    # THEN it stays within 2 cm and its hover-thrust mass stays the nominal within 1 %
    assert r.diverged_at_s is None
    c = r.cols
    err = np.sqrt(c["x_m"] ** 2 + c["y_m"] ** 2 + c["z_m"] ** 2)
    assert err.max() < 0.02
    assert c["mass_est_kg"][-1] == pytest.approx(2.33, rel=0.01)


def test_px4_one_metre_step_has_small_overshoot():
    # GIVEN a 1 m setpoint step up at 1 s WHEN px4 flies it THEN it overshoots under 5 %
    r = _fly(_Step((0.0, 0.0, 1.0), 1.0), duration_s=6.0, payload=False)
    assert r.diverged_at_s is None
    c = r.cols
    late = c["t_s"] > 5.0
    assert c["z_m"].max() < 1.05
    assert np.abs(c["z_m"][late] - 1.0).max() < 0.03  # PX4's I term creeps the last cm


@pytest.fixture(scope="module")
def payload_run():
    return _fly(duration_s=30.0)


def test_px4_hover_thrust_converges_after_the_payload_step(payload_run):
    # GIVEN the +50 % payload at 4 s (2.33 -> 3.495 kg) WHEN px4 flies the paper trajectory
    r = payload_run
    c = r.cols
    t, m = c["t_s"], c["mass_est_kg"]
    assert r.diverged_at_s is None
    # THEN the equivalent mass m = h 4 T_max / g moves monotonically (1 mg slack) towards the
    # new mass and is within 5 % of it 26 s later (3.3 % measured); PX4's EKF is slow on noise-free data
    # (its variance collapses, the NIS gate rarely rejects): the time is reported, not hidden.
    after = m[t >= 4.0]
    assert np.all(np.diff(after) > -1e-3)
    assert m[-1] == pytest.approx(3.495, rel=0.05)
    # AND the altitude dip stays bounded and the vehicle comes back
    ez = c["z_m"] - c["z_m_d"]
    assert ez[t >= 4.0].min() > -1.0
    assert np.abs(ez[t > 25.0]).max() < 0.05


def test_hover_thrust_ekf_converges_from_the_initial_guess():
    # GIVEN the EKF started at PX4's default 0.5 while the vehicle hovers at 0.4
    ekf = HoverThrustEkf(Px4Gains(), 0.5, 9.8)
    rng = np.random.default_rng(1)
    for _ in range(500):  # 2 s at 250 Hz
        ekf.predict(0.004)
        ekf.fuse_acc_z(float(rng.normal(0.0, 0.5)), 0.4)
    # THEN it converges to 0.4 within 1 %
    assert ekf.hover_thr == pytest.approx(0.4, rel=0.01)


def test_airframe_conversion():
    v = practical_preset().vehicle
    af = Px4Airframe.of(Px4Gains(), v)
    assert af.hover_thrust_nominal == pytest.approx(0.4)
    assert af.mass_equivalent_kg(0.4) == pytest.approx(2.33)
    # reference scaling: x500's per-unit angular acceleration times our inertia
    alpha = 2 * 8.54858 * 0.174 / 0.0216667
    assert af.torque_per_unit_nm[0] == pytest.approx(alpha * 0.16)
    mx = Px4Airframe.of(Px4Gains(torque_scaling="max_torque"), v)
    assert mx.torque_per_unit_nm[0] == pytest.approx(2 * v.motor_thrust_max_n * 0.25 / math.sqrt(2))


def test_thrust_to_attitude_and_the_attitude_p():
    # the body z of the attitude setpoint is the thrust direction, at the commanded yaw
    thr = (0.1, -0.05, 0.4)
    qd = thrust_to_attitude(thr, 0.3)
    n = math.sqrt(sum(x * x for x in thr))
    assert qzaxis(qd) == pytest.approx(tuple(x / n for x in thr), abs=1e-12)
    # at the setpoint the attitude P commands no rate; tilted, it rotates back
    att = Px4AttitudeControl(Px4Gains())
    assert att.update(qd, qd, 0.0) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    level = (1.0, 0.0, 0.0, 0.0)
    tilt = quat_between((0.0, 0.0, 1.0), (math.sin(0.1), 0.0, math.cos(0.1)))  # pitched +0.1
    assert att.update(tilt, level, 0.0)[1] == pytest.approx(-6.5 * 2 * math.sin(0.05), rel=1e-9)


def test_bad_px4_gains_are_refused_with_the_field_named():
    with pytest.raises(ConfigError, match="px4.thr_hover"):
        Px4Gains(thr_hover=0.95)
    with pytest.raises(ConfigError, match="px4.yaw_weight"):
        Px4Gains(yaw_weight=0.0)
    assert VehicleModel()  # untouched
