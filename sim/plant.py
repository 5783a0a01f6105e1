"""The paper's 6-DOF quadrotor (eq. 1-5) in the zup/FLU frames, integrated by fixed-step RK4.

    eta1'' = -g z_e + J1(eta2) z_e u / m                         (1), J1 with the fixed 3rd row
    eta2'  = J2(eta2) nu2                                        (4)
    nu2'   = w1 f(nu2) + w2 zeta(t) + w3 tau,  w3 = I_M^-1       (5), (6)

The state is [x, y, z, x', y', z', phi, theta, psi, p, q, r] (zup world velocity, ZYX Euler
of FLU in zup, FLU body rates). The actuator model gives the wrench at any time within a
step; the motor command is held over the control period (zero-order hold) and the period
is split into ``substeps`` RK4 steps. Pure: no I/O, no clock.

The arithmetic lives in sim/plant_kernel.py (numba-compiled, one call per control period on
a preallocated state vector, no per-substep objects); this module holds the parameters and
the Python-facing state. The results are those of the same expressions in plain floats,
bit for bit (tests/unit/test_plant_speed_equivalence.py checks them against the equations).

Optional aerodynamic drag (``Drag``, off by default: with no drag the equations and every
trajectory are exactly the paper's) adds a force at the centre of mass on the air-relative
velocity v_a = eta1' - v_wind (zup), after RotorPy's lumped model (rotorpy/vehicles/
multirotor.py, ``compute_body_wrench``: parasitic drag D = -|v_a| diag(c_Dx, c_Dy, c_Dz) v_a_b
and rotor drag H = -omega_i diag(k_d, k_d, k_z) v_a_b per rotor):

    v_a_b = R^T v_a                          (R = R_zup_flu from the ZYX Euler angles)
    F_b   = -|v_a| diag(c_Dx, c_Dy, c_Dz) v_a_b - s diag(k_d, k_d, k_z) v_a_b
    eta1'' += R F_b / m

where k_d, k_z lump the four rotors' H force at the reference thrust u_ref (the nominal
weight) and s = sqrt(u / u_ref) (rotor speed scales as sqrt(thrust)) or 1. Unlike RotorPy
the rotor drag acts at the centre of mass: no moment from the hub offsets, no blade
flapping, no translational lift. The wind is held over a control period, and every RK4
stage evaluates the drag on its own stage state, so the substeps see one consistent force law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contract.jitcache import lazy_module
from sim.disturbance import Disturbance

Vec3 = tuple[float, float, float]


# sim.plant_kernel, imported when a plant is first built or a read-out first asked for:
# loading a scenario (sim.scenario) does not pull in numba
_kernel = lazy_module("sim.plant_kernel")


GROUND_MODELS = ("rigid", "compliant")
# The compliant ground's defaults (GroundContact.sized_for): sized on the vehicle's weight so
# that any airframe rests the same way. For the 2.33 kg airframe of the shipped scenarios:
# 1 903 N/m and 33.3 N s/m per foot. No linear spring-damper escapes the compromise: a level
# touchdown at v0 peaks near g + v0 sqrt(g / deflection) f(zeta) (f about 0.8 at zeta 0.3, 2
# zeta beyond 0.5), and too little damping bounces. Measured at 0.6 m/s (PX4's landing speed),
# level, on this airframe (the thrust halved at the contact; 0.7 m/s in brackets): 3 mm and
# 0.5 give 4.5 g (5.0) and no bounce; 3 mm and 0.4, 3.9 g but a 0.5 mm hop (1.5); 1 mm needs
# 0.7 against the bounce and peaks at 9.2 g (10.2, a 0.2 mm hop).
GROUND_DEFLECTION_M = 0.003      # the static deflection under the vehicle's weight, m
GROUND_DAMPING_RATIO = 0.5       # of the vehicle's heave on its four feet
GROUND_FRICTION = 0.5            # Coulomb coefficient (rubber or plastic feet on concrete, grass)
GROUND_LEG_HEIGHT_M = 0.1        # the CG's height above the feet, m
RK4_CONTACT_LIMIT = 1.0          # the fastest contact mode's |lambda| h allowed (RK4 is stable to ~2.8)


@dataclass(frozen=True, slots=True)
class GroundContact:
    """A flat ground at z = height_m (zup): where the vehicle's reference point (its CG) is
    when it stands level on it, unloaded.

    ``model = "rigid"``: a vehicle at or below it is put on it at rest after each RK4
    substep (z, velocity and body rates zeroed) until its thrust lifts it. A touchdown stops
    within one substep, which an accelerometer reads as an impact of hundreds of m/s^2.

    ``model = "compliant"``: four feet under the arms (FLU body, at ``leg_radius_m`` from the
    CG on the diagonals of the X frame, ``leg_height_m`` below it) on a surface at
    height_m - leg_height_m. Each foot that penetrates it by pen (m) gets a normal force
    N = max(0, k pen - c v_z) (v_z the foot's vertical velocity, zup) and a friction force
    from a spring k and a damper c (per foot, the same as the normal ones) to an anchor, at
    most mu N: below that the foot sticks (no creep under a steady side force: wind on a
    landed vehicle), beyond it the anchor is dragged along and the foot slides with mu N
    (Coulomb). The forces and their moments about the CG enter eq. (1) and (5) at every RK4
    stage, so a tilted touchdown is set level and a yaw moment is resisted.

    Parameters
    ----------
    height_m : the ground's height (zup, m).
    model : "rigid" or "compliant".
    stiffness_n_per_m : k, per foot, N/m, > 0 (compliant).
    damping_ns_per_m : c, per foot, N s/m, >= 0 (compliant).
    friction : mu, >= 0 (compliant).
    leg_radius_m : the feet's horizontal distance from the CG, m, > 0 (compliant).
    leg_height_m : the CG's height above the feet, m, >= 0 (compliant).
    """

    height_m: float = 0.0
    model: str = "rigid"
    stiffness_n_per_m: float = 0.0
    damping_ns_per_m: float = 0.0
    friction: float = GROUND_FRICTION
    leg_radius_m: float = 0.25
    leg_height_m: float = GROUND_LEG_HEIGHT_M

    def __post_init__(self) -> None:
        if self.model not in GROUND_MODELS:
            raise ValueError(f"model must be one of {GROUND_MODELS}, got {self.model!r}")
        if not math.isfinite(self.height_m):
            raise ValueError(f"height_m must be finite, got {self.height_m!r}")
        if self.model == "rigid":
            return
        for name, positive in (("stiffness_n_per_m", True), ("damping_ns_per_m", False),
                               ("friction", False), ("leg_radius_m", True), ("leg_height_m", False)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                    or v < 0.0 or (positive and v == 0.0):
                raise ValueError(f"{name} must be finite and {'> 0' if positive else '>= 0'}, got {v!r}")

    @classmethod
    def sized_for(cls, mass_kg: float, gravity_mps2: float, leg_radius_m: float, height_m: float = 0.0,
                  **changes) -> GroundContact:
        """A compliant ground with the defaults for a vehicle of mass_kg: the stiffness that
        deflects the four feet by GROUND_DEFLECTION_M under its weight, the damping of
        GROUND_DAMPING_RATIO for its heave on them; ``changes`` override any field."""
        k = mass_kg * gravity_mps2 / (4.0 * GROUND_DEFLECTION_M)
        fields = {"stiffness_n_per_m": k, "damping_ns_per_m": GROUND_DAMPING_RATIO * math.sqrt(k * mass_kg)}
        fields.update(changes)
        return cls(height_m, "compliant", leg_radius_m=leg_radius_m, **fields)

    @property
    def compliant(self) -> bool:
        return self.model == "compliant"

    def feet_flu_m(self) -> tuple[Vec3, Vec3, Vec3, Vec3]:
        """The four feet (FLU body, m, from the CG), under the arms of PX4's quad-X order:
        front right, rear left, front left, rear right."""
        d, h = self.leg_radius_m / math.sqrt(2.0), self.leg_height_m
        return ((d, -d, -h), (-d, d, -h), (d, d, -h), (-d, -d, -h))

    def rest_z_m(self, mass_kg: float, gravity_mps2: float) -> float:
        """The CG's height (zup, m) at rest level on the ground with no thrust."""
        if not self.compliant:
            return self.height_m
        return self.height_m - mass_kg * gravity_mps2 / (4.0 * self.stiffness_n_per_m)

    def fastest_mode_radps(self, mass_kg: float, inertia_kgm2: Vec3) -> float:
        """The largest |eigenvalue| (1/s) of the vehicle resting on the compliant ground,
        from its heave and slide (4k, 4c on the mass), roll and pitch (on the lever arms
        r^2/2 of the normal springs plus h^2 of the friction springs) and yaw (r^2 of the
        friction springs) modes: RK4's step h needs |lambda| h well below 2.8."""
        if not self.compliant:
            return 0.0
        k, c = 4.0 * self.stiffness_n_per_m, 4.0 * self.damping_ns_per_m
        r2, h2 = self.leg_radius_m ** 2, self.leg_height_m ** 2
        ix, iy, iz = inertia_kgm2
        fastest = 0.0
        for arm2, inertia in ((1.0, mass_kg), (0.5 * r2 + h2, min(ix, iy)), (r2, iz)):
            kk, cc = k * arm2, c * arm2
            w = math.sqrt(kk / inertia)
            zeta = cc / (2.0 * math.sqrt(kk * inertia))
            fastest = max(fastest, w * (zeta + math.sqrt(zeta * zeta - 1.0)) if zeta > 1.0 else w)
        return fastest


@dataclass(frozen=True, slots=True)
class Drag:
    """Lumped body and rotor drag (RotorPy's model, see the module docstring).

    Parameters
    ----------
    body_cd_flu_n_per_mps2 : (c_Dx, c_Dy, c_Dz), parasitic drag, FLU body axes, N/(m/s)^2.
    rotor_kd_n_per_mps : k_d, in-plane rotor drag of all rotors together at the reference
        thrust, N/(m/s).
    rotor_kz_n_per_mps : k_z, axial (induced inflow) rotor drag, N/(m/s).
    rotor_thrust_ref_n : u_ref, the collective thrust at which k_d, k_z hold, N, > 0.
    rotor_scales_with_thrust : rotor drag times sqrt(u / u_ref) (True) or constant (False).
    """

    body_cd_flu_n_per_mps2: Vec3 = (0.0, 0.0, 0.0)
    rotor_kd_n_per_mps: float = 0.0
    rotor_kz_n_per_mps: float = 0.0
    rotor_thrust_ref_n: float = 1.0
    rotor_scales_with_thrust: bool = True

    def __post_init__(self) -> None:
        coeffs = (*self.body_cd_flu_n_per_mps2, self.rotor_kd_n_per_mps, self.rotor_kz_n_per_mps)
        if not all(math.isfinite(c) and c >= 0.0 for c in coeffs):
            raise ValueError(f"drag coefficients must be finite and >= 0, got {coeffs!r}")
        if not (math.isfinite(self.rotor_thrust_ref_n) and self.rotor_thrust_ref_n > 0.0):
            raise ValueError(f"rotor_thrust_ref_n must be > 0, got {self.rotor_thrust_ref_n!r}")

    @property
    def active(self) -> bool:
        return any(c != 0.0 for c in (*self.body_cd_flu_n_per_mps2, self.rotor_kd_n_per_mps,
                                      self.rotor_kz_n_per_mps))

    def force_flu_n(self, vair_flu_mps: Vec3, thrust_n: float) -> Vec3:
        """The drag force, FLU body axes, N, on the air-relative velocity v_a_b (FLU, m/s)."""
        vx, vy, vz = vair_flu_mps
        cx, cy, cz = self.body_cd_flu_n_per_mps2
        f = _kernel().drag_force_flu(float(vx), float(vy), float(vz), float(thrust_n), float(cx), float(cy),
                             float(cz), float(self.rotor_kd_n_per_mps), float(self.rotor_kz_n_per_mps),
                             float(self.rotor_thrust_ref_n), 1.0 if self.rotor_scales_with_thrust else 0.0)
        return (f[0], f[1], f[2])


class QuadPlant:
    """The plant. Its arithmetic is sim/plant_kernel.py's (compiled by numba): ``step`` runs
    one kernel call per control period on a preallocated state and parameter vector."""

    def __init__(self, mass_kg: float, inertia_kgm2: Vec3, gravity_mps2: float, actuators,
                 disturbance: Disturbance, ground: GroundContact | None = None,
                 state0: list[float] | None = None, drag: Drag | None = None) -> None:
        self.g = gravity_mps2
        # Inactive drag takes the paper's path: no extra arithmetic, bit-for-bit the same.
        self.drag = drag if drag is not None and drag.active else None
        self.wind_zup_mps: Vec3 = (0.0, 0.0, 0.0)
        self.actuators = actuators
        self.disturbance = disturbance
        self.ground = ground
        self.x = [float(v) for v in state0] if state0 is not None else [0.0] * 12
        self._K = K = _kernel()
        self._s = np.zeros(K.N_STATE)
        self._prm = prm = np.zeros(K.N_PRM)
        prm[K.P_G] = gravity_mps2
        prm[K.P_ZETA] = K.ZETA_CODES.get(disturbance.shape, 0)
        self._w2: Vec3 | None = None
        self._w2_from = self._w2_until = 0.0  # the interval over which self._w2 holds
        if self.drag is not None:
            d = self.drag
            prm[K.P_DRAG_ON] = 1.0
            prm[K.P_CD:K.P_CD + 3] = d.body_cd_flu_n_per_mps2
            prm[K.P_KD], prm[K.P_KZ] = d.rotor_kd_n_per_mps, d.rotor_kz_n_per_mps
            prm[K.P_UREF] = d.rotor_thrust_ref_n
            prm[K.P_SCALES] = 1.0 if d.rotor_scales_with_thrust else 0.0
        if ground is not None and ground.compliant:
            prm[K.P_GROUND_ON], prm[K.P_GROUND_Z] = K.GROUND_COMPLIANT, ground.height_m
            prm[K.P_GK], prm[K.P_GC], prm[K.P_MU] = ground.stiffness_n_per_m, ground.damping_ns_per_m, ground.friction
            prm[K.P_GSURF] = ground.height_m - ground.leg_height_m
            prm[K.P_LEGS:K.P_LEGS + 12] = [v for foot in ground.feet_flu_m() for v in foot]
            prm[K.P_GREACH] = max(math.sqrt(sum(v * v for v in foot)) for foot in ground.feet_flu_m())
        elif ground is not None:
            prm[K.P_GROUND_ON], prm[K.P_GROUND_Z] = K.GROUND_RIGID, ground.height_m
        self.set_mass_properties(mass_kg, inertia_kgm2)
        if ground is not None and ground.compliant:
            # the feet's friction springs start relaxed where the feet are
            self._s[0:12] = self.x
            K.contact_reset(self._s, prm)
            self.on_ground = K.foot_clearance(self._s[0:12], prm) <= 1e-9
        else:
            self.on_ground = ground is not None and self.x[2] <= ground.height_m + 1e-9
        # The first call of a compiled function loads numba's cache (about 0.3 s here, once per
        # process): done now, on scratch copies, so it overlaps whatever starts alongside
        # (in lockstep, the fcu process) instead of delaying the first step.
        z4 = (0.0, 0.0, 0.0, 0.0)
        K.rk4_period_io(np.zeros(K.N_STATE), prm.copy(), tuple(self.x), z4, z4, 0.0, 1e-3, 1)

    def set_mass_properties(self, mass_kg: float, inertia_kgm2: Vec3) -> None:
        """A payload event: the new total mass and diagonal inertia."""
        ix, iy, iz = inertia_kgm2
        self.mass_kg = mass_kg
        self.inertia_kgm2 = (ix, iy, iz)
        self.w1 = ((iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz)
        self.w3 = (1.0 / ix, 1.0 / iy, 1.0 / iz)
        K, prm = self._K, self._prm
        prm[K.P_MASS] = mass_kg
        prm[K.P_W1:K.P_W1 + 3] = self.w1
        prm[K.P_W3:K.P_W3 + 3] = self.w3

    def drag_force_zup_n(self, wind_zup_mps: Vec3 | None = None) -> Vec3:
        """The drag force on the current state and thrust, zup, N (zero without drag), in the
        current wind or in ``wind_zup_mps``."""
        if self.drag is None:
            return (0.0, 0.0, 0.0)
        K = self._K
        self._prm[K.P_WIND:K.P_WIND + 3] = self.wind_zup_mps if wind_zup_mps is None else wind_zup_mps
        f = K.drag_force_zup(np.array(self.x, dtype=float), float(self.actuators.wrench_at(0.0)[0]),
                             self._prm)
        self._prm[K.P_WIND:K.P_WIND + 3] = self.wind_zup_mps
        return (float(f[0]), float(f[1]), float(f[2]))

    def step(self, motor_cmd_n, t_s: float, dt_s: float, substeps: int,
             wind_zup_mps: Vec3 | None = None) -> None:
        """Advance from t_s by dt_s with the motor command held (zero-order hold), in
        ``substeps`` RK4 steps (plant_kernel.rk4_period).

        ``wind_zup_mps`` (zup, m/s) is the air's velocity, held over the period; it acts only
        through the drag. None keeps the last one (still air at first).
        """
        act = self.actuators
        act.command(motor_cmd_n)
        K, prm = self._K, self._prm
        if wind_zup_mps is not None:
            wx, wy, wz = wind_zup_mps
            self.wind_zup_mps = w = (float(wx), float(wy), float(wz))
            prm[K.P_WIND:K.P_WIND + 3] = w
        w2 = self.w2_at(t_s)
        if w2 is not self._w2:
            prm[K.P_W2:K.P_W2 + 3] = w2
            self._w2 = w2
        prm[K.P_TAU_M] = act.tau_s
        prm[K.P_ARM_D], prm[K.P_YAW_C] = act.mixer.d, act.mixer.c
        on, x, motors = K.rk4_period_io(self._s, prm, tuple(self.x), tuple(act.motor_thrust_n),
                                        tuple(act.held_cmd_n), float(t_s), float(dt_s), int(substeps))
        self.x = list(x)
        act.motor_thrust_n = motors
        if on >= 0:
            self.on_ground = on == 1

    def w2_at(self, t_s: float) -> Vec3:
        """The disturbance gain w2 at t_s (``Disturbance.w2_at``, looked up once per interval
        of its schedule)."""
        if not self._w2_from <= t_s < self._w2_until:
            self._w2_span = self.disturbance.w2_span(t_s)
            _, self._w2_from, self._w2_until = self._w2_span
        return self._w2_span[0]

    # --- read-outs -------------------------------------------------------------------
    @property
    def pos_zup_m(self) -> Vec3:
        return (self.x[0], self.x[1], self.x[2])

    @property
    def vel_zup_mps(self) -> Vec3:
        return (self.x[3], self.x[4], self.x[5])

    @property
    def euler_zup_rad(self) -> Vec3:
        return (self.x[6], self.x[7], self.x[8])

    @property
    def rate_flu_radps(self) -> Vec3:
        return (self.x[9], self.x[10], self.x[11])

    def hover_motor_thrust_n(self) -> float:
        return self.mass_kg * self.g / 4.0
