"""Flying on sensors in one process: realistic.toml's IMU + mocap through the fcu's
estimator (Autopilot.step_measurements), with and without the wind and the drag."""

from __future__ import annotations

import numpy as np

from gcs_tools.inproc_runner import run_inproc, scenario_config
from sim.scenario import loads_scenario, scenario_variant

GRAB_S = 4.0


def _fly(duration_s: float = 5.0, **changes):
    text = scenario_variant("realistic", duration_s=duration_s,
                            **{"metrics.fitness_window_s": [0.0, duration_s]}, **changes)
    sc = loads_scenario(text, "realistic")
    cfg, ref = scenario_config(sc)
    return run_inproc(sc, cfg, ref, quantise=True)


def test_flies_on_imu_and_mocap_through_the_payload_grab_in_still_air():
    # GIVEN realistic.toml without wind and drag (sensor noise, latency and the grab only)
    run = _fly(wind=None, drag=None)
    c, t = run.cols, run.cols["t_s"]
    # THEN it flies: no divergence, tracking within a few cm
    assert run.diverged_at_s is None
    w = t >= 0.5
    err = np.sqrt((c["x_m"] - c["x_m_d"]) ** 2 + (c["y_m"] - c["y_m_d"]) ** 2 + (c["z_m"] - c["z_m_d"]) ** 2)
    assert np.max(err[w]) < 0.05
    assert np.sqrt(np.mean(err[w] ** 2)) < 0.01
    # ... and m_hat is within a few % of the true mass half a second after the grab
    after = t >= GRAB_S + 0.5
    m_true = c["mass_true_kg"][after]
    assert m_true[0] > 3.0
    assert np.max(np.abs(c["mass_est_kg"][after] / m_true - 1.0)) < 0.03


def test_flies_in_turbulence_with_drag_on_sensors():
    # GIVEN realistic.toml as shipped (light turbulence on 2 m/s, drag, sensors)
    run = _fly()
    c, t = run.cols, run.cols["t_s"]
    # THEN no divergence, height within a few cm once airborne (lift-off from the ground
    # contact lags the reference by ~0.9 s here, 8 cm at worst, while m_hat grows against the
    # climb's rotor drag); the horizontal offset is the PD outer loop's against the drag (no
    # integral action), the same on the truth (measured 0.19 m RMS)
    assert run.diverged_at_s is None
    w = t >= 1.5
    assert np.max(np.abs(c["z_m"] - c["z_m_d"])[w]) < 0.03
    assert np.max(np.hypot(c["x_m"] - c["x_m_d"], c["y_m"] - c["y_m_d"])[w]) < 0.4
    assert np.all(np.isfinite(c["mass_est_kg"]))


def test_same_seed_same_flight_other_seed_another():
    a = _fly(1.0)
    b = _fly(1.0)
    other = _fly(1.0, **{"sensors.seed": 5})
    for name in ("x_m", "z_m", "phi_rad", "mass_est_kg", "motor1_cmd_n"):
        assert np.array_equal(a.cols[name], b.cols[name], equal_nan=True), name
    assert not np.array_equal(a.cols["motor1_cmd_n"], other.cols["motor1_cmd_n"])
    # the first periods, before the first mocap fix initialises the estimator, command nothing
    assert a.cols["motor1_cmd_n"][0] == 0.0 and np.isnan(a.cols["x_m_d"][0])
