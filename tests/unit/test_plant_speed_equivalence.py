"""The compiled plant (sim/plant_kernel.py behind QuadPlant.step) against a straightforward
reference written here from the paper's equations (1)-(5), RotorPy's lumped drag, the exact
first-order motor lag, the rigid ground and the compliant one (four feet, spring-damper
normal forces, friction springs to anchors capped at mu N): the same trajectory to 1e-12
relative."""

import math

import numpy as np
import pytest

from sim.actuators import ActuatorSpec, make_actuators
from sim.disturbance import Disturbance
from sim.plant import Drag, GroundContact, QuadPlant

G = 9.8
ARM, YAW_C = 0.25, 0.016
W2_SCHEDULE = ((0.0, (0.2, 0.4, 0.1)), (0.06, (0.45, 0.9, 0.225)))


def _rot(phi, th, psi):
    cx, sx, cy, sy, cz, sz = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


class Reference:
    """The plant as the equations read, numpy vectors and matrices, no shared code.
    ``ground``: False, True (rigid) or a dict of the compliant ground's k, c, mu, feet (4x3,
    FLU) and surface height."""

    def __init__(self, mass, inertia, x0, thrust0, tau_m, tmax, drag, ground):
        self.m, self.inertia = mass, np.array(inertia, float)
        self.x = np.array(x0, float)
        self.thrust = np.array(thrust0, float)
        self.tau_m, self.tmax, self.drag, self.ground = tau_m, tmax, drag, ground
        self.on_ground = False
        self.soft = isinstance(ground, dict)
        if self.soft:
            self.anchors = np.array([self.foot(self.x, b)[0][:2] for b in ground["feet"]])

    def foot(self, x, b):
        """Foot b (FLU): position and velocity, zup; its lever arm from the CG, zup."""
        r = _rot(*x[6:9])
        arm = r @ np.asarray(b, float)
        return x[0:3] + arm, x[3:6] + np.cross(r @ x[9:12], arm), arm

    def contact(self, x):
        """The compliant ground's force (zup) and moment about the CG (FLU body)."""
        gd = self.ground
        force, moment = np.zeros(3), np.zeros(3)
        for i, b in enumerate(gd["feet"]):
            pos, vel, arm = self.foot(x, b)
            pen = gd["surface"] - pos[2]
            n = max(0.0, gd["k"] * pen - gd["c"] * vel[2]) if pen > 0 else 0.0
            if n == 0.0:
                continue
            t = -gd["k"] * (pos[:2] - self.anchors[i]) - gd["c"] * vel[:2]
            if np.linalg.norm(t) > gd["mu"] * n:
                t = t * gd["mu"] * n / np.linalg.norm(t)
            f = np.array([t[0], t[1], n])
            force += f
            moment += np.cross(arm, f)
        return force, _rot(*x[6:9]).T @ moment

    def settle(self):
        """After a substep: the anchors of unloaded feet under them, of sliding ones mu N / k
        behind; on the ground if a foot is in it."""
        gd = self.ground
        self.on_ground = False
        for i, b in enumerate(gd["feet"]):
            pos, vel, _ = self.foot(self.x, b)
            pen = gd["surface"] - pos[2]
            self.on_ground |= pen > 0
            n = max(0.0, gd["k"] * pen - gd["c"] * vel[2]) if pen > 0 else 0.0
            d = pos[:2] - self.anchors[i]
            lim = gd["mu"] * n / gd["k"]
            if n == 0.0:
                self.anchors[i] = pos[:2]
            elif np.linalg.norm(d) > lim:
                self.anchors[i] = pos[:2] - d * lim / np.linalg.norm(d)

    def wrench(self, t):
        t1, t2, t3, t4 = t
        d = ARM / math.sqrt(2.0)
        return sum(t), np.array([d * (-t1 + t2 + t3 - t4), d * (-t1 + t2 - t3 + t4), YAW_C * (-t1 - t2 + t3 + t4)])

    def rhs(self, x, thrusts, t, w2, wind, shape):
        u, tau = self.wrench(thrusts)
        phi, th, psi = x[6:9]
        nu = x[9:12]
        r = _rot(phi, th, psi)
        acc = r[:, 2] * u / self.m - np.array([0.0, 0.0, G])  # (1), J1's third column
        if self.drag is not None:
            cd, kd, kz, uref = self.drag
            va = x[3:6] - wind
            vb = r.T @ va
            s = math.sqrt(max(u, 0.0) / uref)
            fb = -np.linalg.norm(va) * np.array(cd) * vb - s * np.array([kd, kd, kz]) * vb
            acc = acc + r @ fb / self.m
        j2 = np.array([[1.0, math.sin(phi) * math.tan(th), math.cos(phi) * math.tan(th)],
                       [0.0, math.cos(phi), -math.sin(phi)],
                       [0.0, math.sin(phi) / math.cos(th), math.cos(phi) / math.cos(th)]])
        ix, iy, iz = self.inertia
        f = np.array([(iy - iz) / ix * nu[1] * nu[2], (iz - ix) / iy * nu[0] * nu[2],
                      (ix - iy) / iz * nu[0] * nu[1]])
        zeta = np.array([math.sin(t), math.sin(t), math.cos(t)]) if shape == "eq37" else np.zeros(3)
        if self.soft:
            fc, mc = self.contact(x)
            acc = acc + fc / self.m
            tau = tau + mc
        nudot = f + np.array(w2) * zeta + tau / self.inertia  # (5)
        return np.concatenate([x[3:6], acc, j2 @ nu, nudot])  # (4)

    def step(self, cmd, t_s, dt, n, wind, shape):
        cmd = np.array(cmd, float) if self.tmax is None else np.clip(np.array(cmd, float), 0.0, self.tmax)
        w2 = [w for t, w in W2_SCHEDULE if t <= t_s][-1]
        t0 = self.thrust.copy()

        def thrust(s):  # the lag solved exactly from the start of the period
            return cmd if self.tau_m is None else cmd + (t0 - cmd) * math.exp(-s / self.tau_m)

        h = dt / n
        wind = np.array(wind, float)
        for k in range(n):
            ta = k * h
            x = self.x
            k1 = self.rhs(x, thrust(ta), t_s + ta, w2, wind, shape)
            k2 = self.rhs(x + h / 2 * k1, thrust(ta + h / 2), t_s + ta + h / 2, w2, wind, shape)
            k3 = self.rhs(x + h / 2 * k2, thrust(ta + h / 2), t_s + ta + h / 2, w2, wind, shape)
            k4 = self.rhs(x + h * k3, thrust(ta + h), t_s + ta + h, w2, wind, shape)
            self.x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if self.soft:
                self.settle()
            elif self.ground and self.x[2] <= 0.0:
                self.x[2] = 0.0
                self.x[3:6] = 0.0
                self.x[9:12] = 0.0
                self.on_ground = True
            elif self.ground:
                self.on_ground = False
        self.thrust = thrust(dt)


def _cmd(k, hover):
    """Lift off on 1.45 x hover (through the motor lag), a differential torque, then cut."""
    if k >= 70:
        return (0.2 * hover,) * 4
    s = 1.45 * hover
    return (s + 0.2 * math.sin(0.3 * k), s - 0.15, s + 0.1 * math.cos(0.2 * k), s + 0.05)


@pytest.mark.parametrize("with_drag", [True, False])
def test_plant_matches_the_equations_with_drag_wind_ground_and_payload(with_drag):
    mass, inertia, tau_m, tmax = 2.33, (0.16, 0.16, 0.32), 0.02, 14.2695
    drag = ((0.1, 0.12, 0.2), 0.3, 0.5, mass * G) if with_drag else None
    act = make_actuators(ActuatorSpec("quad_x", ARM, YAW_C, tmax, tau_m))
    x0 = [0.0] * 12
    x0[6], x0[7], x0[8] = 0.02, -0.03, 0.4  # a tilted start, so the body axes matter
    plant = QuadPlant(mass, inertia, G, act, Disturbance("eq37", W2_SCHEDULE), GroundContact(0.0), x0,
                      drag=Drag(*drag) if drag else None)
    act.initialise((0.0,) * 4)
    ref = Reference(mass, inertia, x0, (0.0,) * 4, tau_m, tmax, drag, True)
    dt, n = 1e-3, 4
    hover = mass * G / 4
    flags = []
    for k in range(160):  # 640 substeps
        t_s = k * dt
        if k == 45:  # a payload step in the air
            plant.set_mass_properties(3.13, (0.19, 0.19, 0.37))
            ref.m, ref.inertia = 3.13, np.array([0.19, 0.19, 0.37])
        wind = (2.0 + 0.5 * math.sin(10 * t_s), -1.0, 0.3)
        plant.step(_cmd(k, hover), t_s, dt, n, wind)
        ref.step(_cmd(k, hover), t_s, dt, n, wind, "eq37")
        # 1e-12 relative, and 1e-12 absolute for the entries near zero (the states are O(1))
        np.testing.assert_allclose(plant.x, ref.x, rtol=1e-12, atol=1e-12, err_msg=f"period {k}")
        np.testing.assert_allclose(plant.actuators.motor_thrust_n, ref.thrust, rtol=1e-12, atol=1e-12)
        assert plant.on_ground == ref.on_ground
        flags.append(plant.on_ground)
    # the run took off, flew and landed again: every branch of the contact was exercised
    assert flags[0] and not all(flags) and flags[-1]
    assert max(abs(v) for v in plant.x[3:6]) == 0.0  # at rest on the ground at the end


def test_paper_plant_matches_the_equations():
    """The paper preset's plant: ideal wrench, eq. (37) disturbance, no drag, no ground."""
    mass, inertia = 2.33, (0.16, 0.16, 0.32)
    act = make_actuators(ActuatorSpec("ideal", ARM, YAW_C))
    x0 = [0.1, -0.2, 1.0, 0.0, 0.0, 0.0, 0.05, 0.02, 0.3, 0.1, -0.2, 0.05]
    plant = QuadPlant(mass, inertia, G, act, Disturbance("eq37", W2_SCHEDULE), None, x0)
    ref = Reference(mass, inertia, x0, (0.0,) * 4, None, None, None, False)
    hover = mass * G / 4
    for k in range(100):  # 500 substeps of 2e-5 s
        t_s = k * 1e-4
        cmd = (hover + 0.3 * math.sin(50 * t_s), hover - 0.2, hover + 0.1, hover + 0.25 * math.cos(80 * t_s))
        if k == 50:
            plant.set_mass_properties(3.495, (0.24, 0.24, 0.48))
            ref.m, ref.inertia = 3.495, np.array([0.24, 0.24, 0.48])
        plant.step(cmd, t_s, 1e-4, 5)
        ref.step(cmd, t_s, 1e-4, 5, (0.0, 0.0, 0.0), "eq37")
        np.testing.assert_allclose(plant.x, ref.x, rtol=1e-12, atol=1e-12, err_msg=f"period {k}")


@pytest.mark.parametrize("with_drag", [True, False])
def test_plant_matches_the_equations_on_the_compliant_ground(with_drag):
    """A tilted, yawing touchdown that slides (friction at its limit), rocks onto all feet,
    lifts off and comes down again: every branch of the compliant contact."""
    mass, inertia, tau_m, tmax = 2.33, (0.16, 0.16, 0.32), 0.02, 14.2695
    drag = ((0.1, 0.12, 0.2), 0.3, 0.5, mass * G) if with_drag else None
    ground = GroundContact.sized_for(mass, G, ARM, friction=0.3)
    act = make_actuators(ActuatorSpec("quad_x", ARM, YAW_C, tmax, tau_m))
    x0 = [0.0] * 12
    x0[2], x0[3], x0[5] = 0.05, 0.8, -0.5  # coming down fast and sideways
    x0[6], x0[7], x0[8], x0[11] = 0.08, -0.05, 0.4, 0.5  # tilted, yawing
    plant = QuadPlant(mass, inertia, G, act, Disturbance("eq37", W2_SCHEDULE), ground, x0,
                      drag=Drag(*drag) if drag else None)
    act.initialise((0.0,) * 4)
    gd = {"k": ground.stiffness_n_per_m, "c": ground.damping_ns_per_m, "mu": ground.friction,
          "feet": ground.feet_flu_m(), "surface": ground.height_m - ground.leg_height_m}
    ref = Reference(mass, inertia, x0, (0.0,) * 4, tau_m, tmax, drag, gd)
    dt, n = 1e-3, 2
    hover = mass * G / 4
    flags = []
    for k in range(400):
        t_s = k * dt
        cmd = _cmd(k - 200, hover) if 200 <= k < 330 else (0.3 * hover,) * 4  # down, up, down
        wind = (2.0 + 0.5 * math.sin(10 * t_s), -1.0, 0.3)
        plant.step(cmd, t_s, dt, n, wind)
        ref.step(cmd, t_s, dt, n, wind, "eq37")
        np.testing.assert_allclose(plant.x, ref.x, rtol=1e-12, atol=1e-12, err_msg=f"period {k}")
        assert plant.on_ground == ref.on_ground
        flags.append(plant.on_ground)
    # down at 40 ms (sliding: 0.8 m/s sideways, mu 0.3), lifted off at 244 ms, down again at 382 ms
    assert not flags[0] and all(flags[60:240]) and not all(flags[240:]) and flags[-1]
