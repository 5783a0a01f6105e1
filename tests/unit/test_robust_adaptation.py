"""Issue 12 item 4: drag and wind on realistic.toml, and the options that counter them.

The 2 m/s wind and the rotor drag bias m_hat by +7 % before the grab (the axial rotor drag
k_z (v_a . z_b) of a rotor tilted into the wind and climbing, absorbed as mass) and leave a
~19 cm offset against the PD. ``thrust.drag_*`` (the identified rotor-drag model) and
``position.ki_per_s3`` (integral action) remove most of both, and with integral action the
wind no longer biases the attitude targets. What they do not remove: the vertical Dryden
gusts through k_z, a real vertical force (README, the robustness table).
"""

import math
import re

import numpy as np
import pytest

from fcu.config import ConfigError, PositionGains, ThrustGains, flight_config_from_table, preset
from gcs_tools.analysis.metrics import settle_time_s
from gcs_tools.inproc_runner import run_inproc, scenario_config
from sim.scenario import loads_scenario, scenario_text

OPTIONS = re.compile(r"\n\[fcu\.position\]\n.*?(?=\n\[fcu\.estimator\])", re.S)


def _fly(duration_s: float, options: bool, turbulence: str = "light", axial_drag: bool = True):
    text = scenario_text("realistic").replace("duration_s = 12.0", f"duration_s = {duration_s}")
    text = text.replace("fitness_window_s = [2.0, 12.0]", f"fitness_window_s = [2.0, {duration_s}]")
    text = text.replace('turbulence = "light"', f'turbulence = "{turbulence}"')
    if not axial_drag:  # the rotors' axial drag (k_z) off, in the plant and in the fcu's model
        text, n = re.subn(r"(rotor_kz_n_per_mps|drag_kz_n_per_mps) = [0-9.]+", r"\1 = 0.0", text)
        assert n == 2
    if not options:
        text, n = OPTIONS.subn("\n", text)
        assert n == 1
    sc = loads_scenario(text, "realistic-test")
    cfg, ref = scenario_config(sc)
    r = run_inproc(sc, cfg, ref)
    assert r.diverged_at_s is None
    return r.cols


def _mass_err(c, lo, hi):
    t = c["t_s"]
    w = (t >= lo) & (t < hi)
    return c["mass_est_kg"][w].mean() / c["mass_true_kg"][w].mean() - 1.0


def _rms_3d(c, lo):
    t = c["t_s"]
    e2 = sum((c[f"{a}_m"] - c[f"{a}_m_d"]) ** 2 for a in "xyz")
    return math.sqrt(float(np.mean(e2[t >= lo])))


@pytest.fixture(scope="module")
def hover_runs():
    return _fly(4.0, False), _fly(4.0, True)


def test_options_off_reproduce_the_drag_bias(hover_runs):
    off, _ = hover_runs
    assert _mass_err(off, 2.0, 4.0) > 0.05  # measured +6.96 %
    assert _rms_3d(off, 2.0) > 0.15  # measured ~0.19 m, the PD's offset against the drag


def test_options_on_hold_position(hover_runs):
    _, on = hover_runs
    assert _rms_3d(on, 2.0) < 0.11


def test_without_the_axial_drag_light_turbulence_leaves_mass_unbiased():
    # The vertical gusts act through the rotors' axial drag (k_z), a real vertical force m_hat
    # can not tell from mass; without it, light turbulence (its horizontal gusts, the steady
    # wind, the in-plane and body drag) leaves m_hat within 1 % and spread under 1 %.
    c = _fly(8.0, True, "light", axial_drag=False)
    t = c["t_s"]
    cut = t < 8.0 - 1e-9
    st = settle_time_s(t[cut], c["mass_est_kg"][cut], c["mass_true_kg"][cut], 4.0)
    assert st is not None and st < 0.5  # measured 0.29 s
    assert abs(_mass_err(c, 2.0, 4.0)) < 0.01 and abs(_mass_err(c, 4.5, 8.0)) < 0.01  # measured +0.67 % after
    w = (t >= 4.5) & (t < 8.0)
    assert c["mass_est_kg"][w].std() / 3.13 < 0.01  # measured 0.44 %


def test_the_attitude_reaches_its_target_in_a_steady_wind():
    # With integral action, the push it holds against counts in the predicted acceleration,
    # so eq. 19's attitude-target derivatives are not biased by the wind: pitch trailed its
    # target by 6.7 deg on average in the 2 m/s wind before (0.2 deg in still air).
    c = _fly(8.0, True, "none")
    t = c["t_s"]
    w = t >= 2.0
    assert abs(np.degrees(c["theta_rad"][w] - c["theta_rad_d"][w]).mean()) < 0.5  # measured 0.07 deg
    assert abs(np.degrees(c["phi_rad"][w] - c["phi_rad_d"][w]).mean()) < 0.5


def test_grab_settles_fast_without_vertical_gusts():
    # turbulence off (the steady wind and the drag stay): the gust-free target is met.
    c = _fly(8.0, True, "none")
    t = c["t_s"]
    cut = t < 8.0 - 1e-9  # before the release
    st = settle_time_s(t[cut], c["mass_est_kg"][cut], c["mass_true_kg"][cut], 4.0)
    assert st is not None and st < 0.5  # measured 0.29 s
    assert abs(_mass_err(c, 5.0, 8.0)) < 0.01  # measured +0.15 %
    seg = (t >= 4.0) & (t < 5.0)
    assert (c["z_m"] - c["z_m_d"])[seg].min() > -0.02  # z dip under 20 mm


def test_defaults_are_off_in_the_presets():
    for name in ("paper", "practical"):
        cfg = preset(name)
        assert cfg.position.ki_per_s3 is None
        assert cfg.thrust.drag_kd_n_per_mps is None and cfg.thrust.drag_kz_n_per_mps is None


@pytest.mark.parametrize("table, field", [
    ({"position": {"ki_per_s3": [1.0, -1.0, 0.0]}}, "position.ki_per_s3"),
    ({"position": {"ki_per_s3": [1.0, 1.0]}}, "position.ki_per_s3"),
    ({"position": {"integral_max_mps2": 0.0}}, "position.integral_max_mps2"),
    ({"thrust": {"drag_kd_n_per_mps": 1.0}}, "thrust.drag_kd_n_per_mps"),
    ({"thrust": {"drag_kd_n_per_mps": -1.0, "drag_kz_n_per_mps": 2.0}}, "thrust.drag_kd_n_per_mps"),
    ({"thrust": {"drag_kd_n_per_mps": 1.0, "drag_kz_n_per_mps": float("nan")}}, "thrust.drag_kz_n_per_mps"),
])
def test_bad_values_are_refused_with_the_field(table, field):
    with pytest.raises(ConfigError, match=re.escape(field)):
        flight_config_from_table({"preset": "practical", **table})


def test_gains_validate_directly():
    with pytest.raises(ConfigError, match="position.ki_per_s3"):
        PositionGains(ki_per_s3=(1.0, 1.0, math.inf))
    with pytest.raises(ConfigError, match="drag_kz_n_per_mps"):
        ThrustGains(drag_kz_n_per_mps=1.0)
