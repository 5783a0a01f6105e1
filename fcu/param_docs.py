"""What each parameter of fcu.params means, for a ground station's parameter editor.

``DOCS`` maps every parameter id of fcu.params (PARAMS, VEHICLE_PARAMS, LINK_PARAMS) to
``ParamDoc(short, long)``: a label (QGroundControl shows it instead of the id) and a sentence
or two on what the value does and where it acts. The unit, range, default and whether a
change needs a restart come from the parameter table itself; a test keeps the two tables in
step (an id here for every parameter, none for a parameter that is not there). It is a
table of its own so that text edits and range edits to fcu.params do not meet.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ParamDoc:
    short: str  # a label, at most 60 characters
    long: str  # what it does, where it acts

    def __post_init__(self) -> None:
        if not self.short or len(self.short) > 60:
            raise ValueError(f"a parameter's label must have 1..60 characters, got {self.short!r}")


_NED = {"X": "x (north)", "Y": "y (east)", "Z": "z (down)"}  # the position loop's axes
_BODY = {"R": "roll", "P": "pitch", "Y": "yaw"}  # the attitude loops' axes
_BODY_XYZ = {"X": "roll (x)", "Y": "pitch (y)", "Z": "yaw (z)"}  # body axes named X Y Z


def _family(prefix: str, axes: dict[str, str], short: str, long: str) -> dict[str, ParamDoc]:
    """One entry per axis letter of ``axes``, ``{axis}`` in the texts replaced by its name."""
    return {f"{prefix}_{a}": ParamDoc(short.format(axis=name), long.format(axis=name)) for a, name in axes.items()}


def _some(names: dict[str, str], letters: str) -> dict[str, str]:
    return {a: names[a] for a in letters}


DOCS: dict[str, ParamDoc] = {
    # -- the position loop, eq. 9/19 --------------------------------------------------------
    **_family("QS_POS_KP", _some(_NED, "XY"), "Position gain, {axis}",
              "Proportional gain of the position loop (eq. 9/19) on the {axis} axis: the commanded "
              "acceleration per metre of position error."),
    "QS_POS_KP_Z": ParamDoc("Position gain, z (down)",
                            "Proportional gain of the position loop on the vertical axis. The altitude is "
                            "flown by the adaptive thrust law (QS_THR_KA, QS_THR_KB), so this gain shapes "
                            "the attitude target only."),
    **_family("QS_POS_KD", _some(_NED, "XY"), "Velocity gain, {axis}",
              "Derivative (velocity) gain of the position loop (eq. 9/19) on the {axis} axis: the "
              "commanded acceleration per m/s of velocity error."),
    "QS_POS_KD_Z": ParamDoc("Velocity gain, z (down)",
                            "Derivative gain of the position loop on the vertical axis (see QS_POS_KP_Z)."),
    "QS_TILT_MAX": ParamDoc("Maximum tilt",
                            "Limit on the roll and pitch the position loop may command (NaN: no limit, "
                            "the paper)."),
    # -- the adaptive thrust law, Theorem 1 ---------------------------------------------------
    "QS_THR_KA": ParamDoc("Thrust law altitude gain",
                          "Gain k_a of the adaptive thrust law (Theorem 1, eq. 24-25) on the altitude error. "
                          "Its range scales with the airframe's mass."),
    "QS_THR_KB": ParamDoc("Thrust law climb-rate gain",
                          "Gain k_b of the adaptive thrust law (Theorem 1) on the vertical-speed error. Its "
                          "range scales with the airframe's mass."),
    "QS_MASS_GAMMA": ParamDoc("Mass adaptation rate",
                              "Adaptation gain gamma of the mass estimate m_hat (Theorem 1): larger follows a "
                              "payload change faster and is noisier."),
    "QS_MASS_Q1": ParamDoc("Mass law Lyapunov weight, position",
                           "First diagonal entry of Q in P A + A^T P = -Q, the Lyapunov mass law's weight on "
                           "the altitude error."),
    "QS_MASS_Q2": ParamDoc("Mass law Lyapunov weight, velocity",
                           "Second diagonal entry of Q, the Lyapunov mass law's weight on the vertical-speed "
                           "error."),
    "QS_MASS_LAW": ParamDoc("Mass adaptation law",
                            "How m_hat adapts: the Lyapunov law (0) or the paper's law as printed (1)."),
    "QS_MASS_MIN": ParamDoc("Mass estimate lower bound",
                            "Projection bound: m_hat never goes below this. Its range scales with the "
                            "airframe's mass."),
    "QS_MASS_MAX": ParamDoc("Mass estimate upper bound",
                            "Projection bound: m_hat never goes above this. Its range scales with the "
                            "airframe's mass."),
    # -- the angle loop ----------------------------------------------------------------------
    **_family("QS_ANG_K", _some(_BODY, "RP"), "Angle gain, {axis}",
              "Gain K_eta of the kinematic angle loop on {axis}: the commanded body rate per radian "
              "of angle error."),
    "QS_ANG_K_Y": ParamDoc("Angle gain, yaw", "Gain K_eta of the kinematic angle loop on yaw."),
    # -- the adaptive rate law, Theorem 2 -----------------------------------------------------
    **_family("QS_RATE_K", _some(_BODY, "RP"), "Rate gain, {axis}",
              "Gain K of the adaptive rate law (Theorem 2, eq. 32-33) on the {axis} rate error."),
    "QS_RATE_K_Y": ParamDoc("Rate gain, yaw", "Gain K of the adaptive rate law on the yaw rate error."),
    **_family("QS_RATE_G1", _BODY, "Gyroscopic adaptation rate, {axis}",
              "Adaptation gain Gamma1 of w1_hat (eq. 33), the coefficient of the gyroscopic coupling "
              "f = (qr, pr, pq) on {axis}; 0 stops that estimate."),
    **_family("QS_RATE_G2", _some(_BODY, "RP"), "Disturbance adaptation rate, {axis}",
              "Adaptation gain Gamma2 of w2_hat (eq. 33), the disturbance estimate on {axis}; 0 stops "
              "that estimate."),
    "QS_RATE_G2_Y": ParamDoc("Disturbance adaptation rate, yaw",
                             "Adaptation gain Gamma2 of w2_hat (eq. 33), the disturbance estimate on yaw; 0 "
                             "stops that estimate."),
    **_family("QS_RATE_G3", _BODY, "Inertia adaptation rate, {axis}",
              "Adaptation gain Gamma3 of w3_hat (eq. 33), the inertia estimate on {axis}; 0 stops it. Its "
              "range scales with the airframe's inertia on that axis."),
    "QS_LAG_TAU": ParamDoc("Motor lag compensation time constant",
                           "The first-order motor model the lag compensator inverts after the mixer. Only on "
                           "a flight core built with lag compensation (NaN: off)."),
    "QS_LAG_BOOST": ParamDoc("Motor lag compensation gain cap",
                             "Cap on the lag compensator's high-frequency gain (NaN: the exact one-period "
                             "inversion)."),
    # -- the inertia identifier ---------------------------------------------------------------
    "QS_INID_ON": ParamDoc("Inertia identifier",
                           "Take w3_hat (the inertia) from the identifier's least-squares fit instead of "
                           "eq. 33's tracking error."),
    "QS_INID_SWEEP": ParamDoc("Identify during sweeps only",
                              "The identifier fits only while a system-identification sweep excites the axis; "
                              "otherwise whenever the excitation check passes."),
    "QS_INID_TAU": ParamDoc("Identifier motor time constant",
                            "The first-order motor model the identifier sends the commanded torque through."),
    "QS_INID_LP": ParamDoc("Identifier low-pass",
                           "Second-order low-pass of the identifier's band-pass, on both sides of the fit."),
    "QS_INID_HP": ParamDoc("Identifier high-pass",
                           "First-order high-pass of the identifier's band-pass; below QS_INID_LP."),
    "QS_INID_MEM": ParamDoc("Identifier memory",
                            "How long the least-squares fit remembers while it runs (its forgetting)."),
    "QS_INID_EXC": ParamDoc("Identifier excitation threshold",
                            "The fit runs only while the filtered angular acceleration's rms exceeds this "
                            "(persistence of excitation)."),
    # -- the system-identification sweep (MAV_CMD_DO_AUTOTUNE_ENABLE), ArduPilot's SID_* -------
    "QS_SID_AXIS": ParamDoc("Sweep axis",
                            "The axis a sweep excites when MAV_CMD_DO_AUTOTUNE_ENABLE names none."),
    "QS_SID_MAGNITUDE": ParamDoc("Sweep magnitude",
                                 "Amplitude of the sine added to the body-rate target."),
    "QS_SID_F_START": ParamDoc("Sweep start frequency",
                               "The sweep dwells two cycles here, then sweeps exponentially to QS_SID_F_STOP."),
    "QS_SID_F_STOP": ParamDoc("Sweep stop frequency", "The frequency the sweep reaches at its end."),
    "QS_SID_T_FADE_IN": ParamDoc("Sweep fade-in time", "The sweep's amplitude rises over this."),
    "QS_SID_T_REC": ParamDoc("Sweep duration",
                             "From the sweep's start to its end; longer than the dwell at QS_SID_F_START."),
    "QS_SID_T_FADEOUT": ParamDoc("Sweep fade-out time", "The sweep's amplitude falls over its last part."),
    # -- the airframe (restart only) ----------------------------------------------------------
    "QS_MASS_NOM": ParamDoc("Nominal mass",
                            "The airframe's nominal mass: the start of m_hat and the scale of the mass-scaled "
                            "ranges. Takes effect with a restart."),
    **_family("QS_INERTIA_NOM", _BODY_XYZ, "Nominal inertia, {axis}",
              "The airframe's nominal moment of inertia about {axis}: the start of w3_hat. Takes effect "
              "with a restart."),
    "QS_MOT_TMAX": ParamDoc("Motor maximum thrust",
                            "Each motor's thrust limit (NaN: ideal actuators without a limit). Takes effect "
                            "with a restart."),
    "QS_RATE_HZ": ParamDoc("Inner loop rate",
                           "Rate of the attitude and rate loops. Takes effect with a restart."),
    "QS_POS_HZ": ParamDoc("Outer loop rate",
                          "Rate of the position and thrust loops. Takes effect with a restart."),
    "QS_DELAY_STEPS": ParamDoc("Actuator delay",
                               "Inner-loop periods between a motor command and the motors (a transport delay "
                               "the sim models). Takes effect with a restart."),
    # -- the vehicle (flown from the ground), PX4's names and meanings ------------------------
    "COM_DL_LOSS_T": ParamDoc("Datalink loss timeout",
                              "No ground-station heartbeat for this long (sim and wall time) starts the "
                              "datalink-loss failsafe."),
    "NAV_DLL_ACT": ParamDoc("Datalink loss action",
                            "What the datalink-loss failsafe does after COM_FAIL_ACT_T: nothing, hold, return "
                            "or land."),
    "COM_FAIL_ACT_T": ParamDoc("Failsafe action delay",
                               "A failsafe holds this long before its action."),
    "COM_OF_LOSS_T": ParamDoc("Offboard loss timeout",
                              "No offboard setpoint for this long in OFFBOARD: the vehicle holds."),
    "GF_ACTION": ParamDoc("Geofence action",
                          "What a geofence breach does: none, warn, hold, return, terminate or land."),
    "GF_MAX_HOR_DIST": ParamDoc("Geofence radius",
                                "Horizontal distance from home the fence allows; 0: no limit."),
    "GF_MAX_VER_DIST": ParamDoc("Geofence height", "Height above home the fence allows; 0: no limit."),
    "MPC_XY_CRUISE": ParamDoc("Cruise speed",
                              "The default horizontal speed of missions and goto (DO_CHANGE_SPEED overrides it)."),
    "MPC_Z_VEL_MAX_UP": ParamDoc("Vertical speed limit", "The vertical speed limit, climbing and descending."),
    "MPC_LAND_SPEED": ParamDoc("Landing speed", "The descent speed of the final landing."),
    "MPC_ACC_HOR": ParamDoc("Horizontal acceleration", "Peak horizontal acceleration of a trajectory segment."),
    "MPC_JERK_AUTO": ParamDoc("Jerk limit", "Peak jerk of a trajectory segment."),
    "NAV_ACC_RAD": ParamDoc("Acceptance radius", "A waypoint is reached within this distance."),
    "RTL_RETURN_ALT": ParamDoc("Return altitude", "Height above home a return flies at."),
    "MIS_TAKEOFF_ALT": ParamDoc("Take-off altitude",
                                "Height above the ground of a take-off that names none (and the least one)."),
    "COM_DISARM_LAND": ParamDoc("Disarm after landing", "Landed this long: the motors disarm."),
    "COM_SPOOLUP_TIME": ParamDoc("Motor spool-up time",
                                 "After arming the motors rise to idle over this; a take-off waits for it."),
    "MPC_TKO_RAMP_T": ParamDoc("Take-off ramp time",
                               "The motors rise from idle to the controller's thrust over this before the "
                               "climb; 0: at once."),
    "COM_RC_IN_MODE": ParamDoc("Stick input mode",
                               "Where stick input comes from (there is no RC here, MANUAL_CONTROL is the "
                               "joystick): RC, joystick, fallback, keep the first, disabled."),
    "COM_RC_LOSS_T": ParamDoc("Stick input loss timeout",
                              "No MANUAL_CONTROL for this long in POSCTL or ALTCTL starts the stick-loss "
                              "failsafe."),
    "NAV_RCL_ACT": ParamDoc("Stick input loss action", "What the stick-loss failsafe does: hold, return or land."),
    "MPC_VEL_MANUAL": ParamDoc("Manual speed", "POSCTL's horizontal speed at full stick."),
    "MPC_MAN_TILT_MAX": ParamDoc("Manual tilt", "ALTCTL's tilt at full stick."),
    "MPC_MAN_Y_MAX": ParamDoc("Manual yaw rate", "The yaw rate at full stick."),
    "MPC_HOLD_DZ": ParamDoc("Stick deadzone", "Stick deflection (fraction of full) that counts as centred."),
    "MPC_XY_MAN_EXPO": ParamDoc("Horizontal stick expo", "Expo of the horizontal sticks: 0 linear, 1 cubic."),
    "MPC_Z_MAN_EXPO": ParamDoc("Vertical stick expo", "Expo of the throttle stick: 0 linear, 1 cubic."),
    "MPC_YAW_EXPO": ParamDoc("Yaw stick expo", "Expo of the yaw stick: 0 linear, 1 cubic."),
    "MPC_XY_VEL_MAX": ParamDoc("Horizontal speed limit",
                               "Every speed request is capped at this (read-only here)."),
    # -- the ground link's monitor ------------------------------------------------------------
    "QS_EST_PIN_T": ParamDoc("Pinned estimate warning time",
                             "An adaptive estimate at its projection bound this long: a warning STATUSTEXT."),
    "QS_REJ_TEXT_T": ParamDoc("Rejected packets report interval",
                              "At most one \"rejected packets\" STATUSTEXT per this (sim time)."),
}


def doc_of(spec) -> ParamDoc:
    """The doc of a parameter of any table: its own, or for ArduCopter's name of one of ours
    (fcu.params.ARDUPILOT_PARAMS, the same config field) the doc of ours with the alias said."""
    doc = DOCS.get(spec.id)
    if doc is not None:
        return doc
    from fcu.params import LINK_PARAMS, PARAMS, VEHICLE_PARAMS

    for twin in (*PARAMS, *VEHICLE_PARAMS, *LINK_PARAMS):
        if (twin.owner, twin.path, twin.index) == (spec.owner, spec.path, spec.index):
            return ParamDoc(DOCS[twin.id].short, f"{DOCS[twin.id].long} ArduCopter's name for {twin.id}, "
                                                 f"in {spec.unit}.")
    raise KeyError(f"{spec.id}: no description (fcu.param_docs.DOCS) and no parameter of ours it names")
