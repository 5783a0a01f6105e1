"""The control laws, each alone: derivatives, Lyapunov properties, convergence."""

import math

import numpy as np
import pytest

from fcu.config import AngleGains, RateGains, ThrustGains
from fcu.core.attitude import AdaptiveRateLaw, AngleLoop
from fcu.core.mixer import LagCompensator, QuadXMixer
from fcu.core.position import AttitudeTarget, attitude_from_accel
from fcu.core.thrust import AdaptiveThrust, lyapunov_p
from fcu.core.trajectory import PaperTrajectory


def _fd(f, t, h=1e-5):
    a, b = np.array(f(t + h)), np.array(f(t - h))
    return (a - b) / (2 * h)


def test_paper_trajectory_derivatives_and_rest_start():
    tr = PaperTrajectory()
    for t in (0.3, 1.7, 4.2):
        s = tr.sample(t)
        assert np.allclose(_fd(lambda x: tr.sample(x).pos_zup_m, t), s.vel_zup_mps, atol=1e-7)
        assert np.allclose(_fd(lambda x: tr.sample(x).vel_zup_mps, t), s.acc_zup_mps2, atol=1e-7)
        assert np.allclose(_fd(lambda x: tr.sample(x).acc_zup_mps2, t), s.jerk_zup_mps3, atol=1e-6)
        assert np.allclose(_fd(lambda x: tr.sample(x).jerk_zup_mps3, t), s.snap_zup_mps4, atol=1e-5)
        assert _fd(lambda x: tr.sample(x).yaw_zup_rad, t) == pytest.approx(s.yaw_rate_zup_radps, abs=1e-8)
    s0 = tr.sample(0.0)
    assert s0.pos_zup_m == (0.0, 0.0, 0.0)
    assert np.allclose([*s0.vel_zup_mps[:2], *s0.acc_zup_mps2[:2], *s0.jerk_zup_mps3[:2]], 0.0)


def test_eq19_attitude_points_thrust_along_commanded_acceleration(rng):
    from contract.frames import rotation_from_euler

    for _ in range(100):
        U = tuple(rng.normal(scale=3.0, size=3))
        psi = rng.uniform(-3, 3)
        e, _, _ = attitude_from_accel(U, (0, 0, 0), (0, 0, 0), (psi, 0.0, 0.0), 9.8)
        thrust_dir = np.array(rotation_from_euler(e))[:, 2]
        want = np.array([U[0], U[1], U[2] + 9.8])
        assert np.allclose(thrust_dir, want / np.linalg.norm(want), atol=1e-9)


def test_eq19_chain_rule_derivatives_match_finite_differences():
    def U(t):
        return (1.3 * math.sin(2 * t) + 0.2, -0.7 * math.cos(3 * t), 0.5 * math.sin(t))

    def dU(t):
        return (2.6 * math.cos(2 * t), 2.1 * math.sin(3 * t), 0.5 * math.cos(t))

    def ddU(t):
        return (-5.2 * math.sin(2 * t), 6.3 * math.cos(3 * t), -0.5 * math.sin(t))

    def yaw(t):
        return (0.8 * math.sin(t), 0.8 * math.cos(t), -0.8 * math.sin(t))

    def f(t):
        return attitude_from_accel(U(t), dU(t), ddU(t), yaw(t), 9.8)

    for t in (0.1, 0.7, 2.0):
        _, d, dd = f(t)
        assert np.allclose(_fd(lambda x: f(x)[0], t), d, atol=1e-7)
        assert np.allclose(_fd(lambda x: f(x)[1], t), dd, atol=1e-6)


def test_angle_loop_chain_rule_matches_derivative_of_desired_rate():
    # GIVEN a smooth attitude and target trajectory
    loop = AngleLoop(AngleGains(k_eta_per_s=(5.0, 7.0, 3.0)))

    def eta(t):
        return (0.3 * math.sin(t), 0.2 * math.cos(1.3 * t), 0.5 * t)

    def eta_dot(t):
        return (0.3 * math.cos(t), -0.26 * math.sin(1.3 * t), 0.5)

    def target(t):
        return AttitudeTarget((0.1 * math.sin(2 * t), 0.05 * t, 0.4 * t),
                              (0.2 * math.cos(2 * t), 0.05, 0.4), (-0.4 * math.sin(2 * t), 0.0, 0.0),
                              (0.0, 0.0, 0.0))

    def rates(t):  # nu2 = W(eta) eta'
        ph, th, _ = eta(t)
        d = eta_dot(t)
        return (d[0] - math.sin(th) * d[2],
                math.cos(ph) * d[1] + math.sin(ph) * math.cos(th) * d[2],
                -math.sin(ph) * d[1] + math.cos(ph) * math.cos(th) * d[2])

    def rate_d(t):
        return loop.update(eta(t), rates(t), target(t), 1e-3)[0]

    for t in (0.2, 1.1):
        _, rate_dot = loop.update(eta(t), rates(t), target(t), 1e-3)
        assert np.allclose(_fd(rate_d, t), rate_dot, atol=1e-6)


def test_lyapunov_p_solves_the_equation():
    ka, kb, m = 1200.0, 105.0, 2.33
    P = lyapunov_p(ka, kb, m, (454.0, 1.0))
    A = np.array([[0, 1], [-ka / m, -kb / m]])
    assert np.allclose(P @ A + A.T @ P, -np.diag([454.0, 1.0]), atol=1e-9)
    assert np.all(np.linalg.eigvalsh(P) > 0)


def _fly_z(mass_law: str, steps: int = 40000, dt: float = 1e-4):
    """z-only closed loop (eq. 20) with the thrust law, mass true 3.0, nominal 2.33."""
    g, m_true = 9.8, 3.0
    law = AdaptiveThrust(ThrustGains(ka_n_per_m=500, kb_ns_per_m=500, gamma=100, mass_law=mass_law,
                                     q_diag=(430.0, 430.0)), 2.33, g, 2.33)
    z = vz = 0.0
    for _ in range(steps):
        u = law.update(z - 0.0, vz, 0.0, 1.0, dt)
        az = u / m_true - g
        z += vz * dt + 0.5 * az * dt * dt
        vz += az * dt
    return law.mass_est_kg, z


def test_lyapunov_mass_law_converges_and_paper_law_is_biased():
    m_lyap, z_lyap = _fly_z("lyapunov")
    m_paper, z_paper = _fly_z("paper")
    # THEN the Lyapunov law finds the mass and removes the offset ...
    assert m_lyap == pytest.approx(3.0, rel=2e-3)
    assert abs(z_lyap) < 1e-4
    # ... while P_m = I settles biased, with the steady z offset the paper reports.
    assert abs(m_paper - 3.0) > 0.005 * 3.0
    assert abs(z_paper) > 2e-4 and abs(z_paper) > 10 * abs(z_lyap)


def test_mass_projection_holds_bounds():
    law = AdaptiveThrust(ThrustGains(mass_bounds_kg=(1.0, 4.0)), 2.33, 9.8, 2.33)
    for _ in range(1000):
        law.update(-1.0, -1.0, 0.0, 1.0, 1e-3)  # far below: m_hat is driven up
    assert law.mass_est_kg == 4.0 and law.status().at_bound
    law.frozen = True
    before = law.mass_est_kg
    law.update(1.0, 1.0, 0.0, 1.0, 1e-3)
    assert law.mass_est_kg == before


def _gyro_f(rate_flu_radps):
    """f(nu2) = (q r, p r, p q) of eq. (6): the plant's, written here apart from the law's."""
    p, q, r = rate_flu_radps
    return (q * r, p * r, p * q)


def _rate_step(nu, tau, zeta, w1, w2, inertia, dt):
    """eq. (5) over dt by the midpoint rule, torque held."""

    def f(n):
        return (np.array(w1) * np.array(_gyro_f(tuple(n))) + np.array(w2) * np.array(zeta)
                + tau / np.array(inertia))

    return nu + dt * f(nu + 0.5 * dt * f(nu))


def test_theorem2_lyapunov_function_does_not_grow():
    """With the exact laws (no projection) and constant truth, V of eq. (35) is
    non-increasing along the closed loop, up to integration error."""
    inertia = (0.16, 0.16, 0.32)
    w1 = ((inertia[1] - inertia[2]) / inertia[0], (inertia[2] - inertia[0]) / inertia[1],
          (inertia[0] - inertia[1]) / inertia[2])
    w2 = (0.2, 0.4, 0.1)
    gains = RateGains(k_per_s=(20.0, 20.0, 20.0), gamma1=(5.0, 5.0, 5.0), gamma2=(5.0, 5.0, 5.0),
                      gamma3=(0.05, 0.05, 0.05))
    law = AdaptiveRateLaw(gains, inertia, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.1, 0.12, 0.25))
    dt = 2e-5
    nu = np.array([0.5, -0.4, 0.3])
    vs = []
    for k in range(50000):
        t = k * dt
        nu_d = np.array([0.6 * math.sin(2 * t), 0.5 * math.cos(t), 0.3 * math.sin(0.5 * t)])
        nu_d_dot = np.array([1.2 * math.cos(2 * t), -0.5 * math.sin(t), 0.15 * math.cos(0.5 * t)])
        zeta = (math.sin(t), math.sin(t), math.cos(t))
        vs.append(law.lyapunov_v(tuple(nu - nu_d), w1, w2, inertia))
        tau = np.array(law.update(tuple(nu), tuple(nu_d), tuple(nu_d_dot), zeta, dt))
        nu = _rate_step(nu, tau, zeta, w1, w2, inertia, dt)
    vs = np.array(vs)
    assert vs[-1] < 0.6 * vs[0]  # it does decrease (the parameter part need not vanish)
    assert np.max(np.diff(vs)) <= 1e-4 * vs[0]  # and never grows beyond integration error


def test_rate_law_projection_and_freeze():
    gains = RateGains(inertia_bounds_scale=(0.5, 2.0))
    law = AdaptiveRateLaw(gains, (0.16, 0.16, 0.32), (0, 0, 0), (0, 0, 0), (0.0, 0.0, 0.0))
    # initial guess below the bound is projected onto it
    assert law.status().w3_hat_kgm2 == (0.08, 0.08, 0.16)
    for _ in range(2000):
        law.update((1.0, 1.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1e-3)
    st = law.status()
    assert st.w3_hat_kgm2 == pytest.approx((0.32, 0.32, 0.64)) and all(st.w3_at_bound)
    law.frozen = True
    w1 = law.status().w1_hat
    law.update((1.0, 2.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 1e-3)
    assert law.status().w1_hat == w1


def test_mixer_round_trip_and_px4_motor_layout(rng):
    mix = QuadXMixer(0.25, 0.016)
    for _ in range(100):
        u, tau = rng.uniform(5, 40), tuple(rng.normal(scale=0.5, size=3))
        u2, tau2 = mix.wrench_from_motors(mix.motors_from_wrench(u, tau))
        assert u2 == pytest.approx(u) and np.allclose(tau2, tau)
    # A positive roll torque in FLU (right side down is -roll in FLU... ) comes from the
    # left motors: PX4 quad-X motor 2 (rear-left) and 3 (front-left).
    m = mix.motors_from_wrench(20.0, (0.5, 0.0, 0.0))
    assert m[1] > 5 and m[2] > 5 and m[0] < 5 and m[3] < 5
    # Nose-down pitch (+q in FLU) comes from the rear motors 2 and 4.
    m = mix.motors_from_wrench(20.0, (0.0, 0.5, 0.0))
    assert m[1] > 5 and m[3] > 5
    # +yaw (counter-clockwise seen from above, zup) from the CW motors 3 and 4.
    m = mix.motors_from_wrench(20.0, (0.0, 0.0, 0.05))
    assert m[2] > 5 and m[3] > 5


@pytest.mark.parametrize("boost", [None, 5.0])
def test_lag_compensator_reaches_steady_state_and_respects_limits(boost):
    comp = LagCompensator(0.03, 10.0, boost)
    comp.update((5.0,) * 4, 1e-3)
    out = None
    for _ in range(2000):
        out = comp.update((6.0,) * 4, 1e-3)
    assert out == pytest.approx((6.0,) * 4, abs=1e-6)
    jump = comp.update((9.5,) * 4, 1e-3)
    assert all(0.0 <= x <= 10.0 for x in jump) and jump[0] > 9.5
    if boost is not None:
        comp2 = LagCompensator(0.03, None, boost)
        comp2.update((0.0,) * 4, 1e-3)
        step = comp2.update((1.0,) * 4, 1e-3)
        assert step[0] <= boost + 1e-9


def test_tilt_limit_scales_the_horizontal_thrust_and_differentiates_through_it():
    from fcu.core.position import limit_tilt
    g, tilt = 9.81, 0.5

    def U(t):
        return ([6 * math.sin(t) + 3, 4 * math.cos(2 * t), 1.5 * math.sin(3 * t)],
                [6 * math.cos(t), -8 * math.sin(2 * t), 4.5 * math.cos(3 * t)],
                [-6 * math.sin(t), -16 * math.cos(2 * t), -13.5 * math.sin(3 * t)])

    limited = 0
    for t in np.linspace(0.0, 6.0, 61):
        u, du, _ = limit_tilt(*U(t), tilt, g)
        raw = U(t)[0]
        assert math.atan2(math.hypot(u[0], u[1]), u[2] + g) <= tilt + 1e-12
        assert u[2] == raw[2]  # altitude first: the vertical part is never scaled
        assert u[0] * raw[1] - u[1] * raw[0] == pytest.approx(0.0, abs=1e-12)  # same direction
        limited += math.hypot(u[0], u[1]) < math.hypot(raw[0], raw[1])
        h = 1e-6
        num = (np.array(limit_tilt(*U(t + h), tilt, g)[0]) - np.array(limit_tilt(*U(t - h), tilt, g)[0])) / (2 * h)
        np.testing.assert_allclose(du, num, rtol=1e-5, atol=1e-5)
    assert 10 < limited < 61  # both sides of the limit were exercised
