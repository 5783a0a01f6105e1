"""Every command the ground link takes, with NaN, +-inf, out-of-range and boundary values:
one COMMAND_ACK each, the answer PX4 gives (its commander and mavlink_receiver) or, where
quadsitl refuses more than PX4 does, the refusal and why, and nothing changed by a refusal.

In process, no sockets (as tests/unit/test_ground_link.py): a vehicle on the ground at PX4
SITL's home, armed for the commands that need it.
"""

from __future__ import annotations

import math

import pytest

from contract.codec import mavlink as M
from fcu.links.ground import DEFAULT_HOME, VehicleLink
from fcu.vehicle.speeds import CLIMB_MAX_MPS, DESCENT_MAX_MPS, SPEED_MAX_MPS
from tests.unit.test_ground_link import Gcs, _state, _texts, _vehicle

NAN, INF = math.nan, math.inf
HOME_AMSL_M = DEFAULT_HOME[2]
ACC, DEN, UNS, FAIL = (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED,
                       M.MAV_RESULT_FAILED)
HB, ATT = M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_ATTITUDE


def _target_alt_m(commander) -> float:
    """Where the take-off climbs to (zup m): the pending target while the motors spool up,
    else the leg's end."""
    pending = getattr(commander, "_pending", None)
    return pending[0][2] if pending else commander.navigator.segment.p1[2]


def _armed(link_commander=None):
    link, commander = link_commander or _vehicle()
    assert commander.arm(True) == "ACCEPTED"
    return link, commander


# (what, command, params, armed first, expected result, check(commander) -> bool or None)
CASES = [
    # COMPONENT_ARM_DISARM: PX4 rounds param1 (lroundf) and takes 1 or 0 only, else
    # "Unsupported ARM_DISARM param" and its default answer, UNSUPPORTED
    ("arm 1", M.MAV_CMD_COMPONENT_ARM_DISARM, (1,), False, ACC, lambda c: c.armed),
    ("arm 0.5 rounds to 1", M.MAV_CMD_COMPONENT_ARM_DISARM, (0.5,), False, ACC, lambda c: c.armed),
    ("arm 0.49 rounds to 0", M.MAV_CMD_COMPONENT_ARM_DISARM, (0.49,), False, ACC, lambda c: not c.armed),
    ("arm NaN", M.MAV_CMD_COMPONENT_ARM_DISARM, (NAN,), False, UNS, lambda c: not c.armed),
    ("arm +inf", M.MAV_CMD_COMPONENT_ARM_DISARM, (INF,), False, UNS, lambda c: not c.armed),
    ("arm 2", M.MAV_CMD_COMPONENT_ARM_DISARM, (2,), False, UNS, lambda c: not c.armed),
    ("arm 1.5 rounds to 2", M.MAV_CMD_COMPONENT_ARM_DISARM, (1.5,), False, UNS, lambda c: not c.armed),
    ("arm -1", M.MAV_CMD_COMPONENT_ARM_DISARM, (-1,), False, UNS, lambda c: not c.armed),
    ("disarm NaN while armed", M.MAV_CMD_COMPONENT_ARM_DISARM, (NAN,), True, UNS, lambda c: c.armed),
    ("disarm -inf while armed", M.MAV_CMD_COMPONENT_ARM_DISARM, (-INF,), True, UNS, lambda c: c.armed),
    ("disarm 0 while armed", M.MAV_CMD_COMPONENT_ARM_DISARM, (0,), True, ACC, lambda c: not c.armed),
    ("arm, param2 NaN: not forced", M.MAV_CMD_COMPONENT_ARM_DISARM, (1, NAN), False, ACC, lambda c: c.armed),
    # NAV_TAKEOFF, a PX4 vehicle: param7 AMSL; NaN or inf the default (MIS_TAKEOFF_ALT);
    # below home + MIS_TAKEOFF_ALT raised to it; beyond the take-off range refused
    ("takeoff NaN", M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, NAN), True, ACC,
     lambda c: _target_alt_m(c) == pytest.approx(c.cfg.takeoff_alt_m)),
    ("takeoff +inf", M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, INF), True, ACC,
     lambda c: _target_alt_m(c) == pytest.approx(c.cfg.takeoff_alt_m)),
    ("takeoff AMSL home + 40", M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, HOME_AMSL_M + 40), True, ACC,
     lambda c: _target_alt_m(c) == pytest.approx(40.0, abs=0.01)),
    ("takeoff 40 (relative meant): PX4's minimum", M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, 40.0), True,
     ACC, lambda c: _target_alt_m(c) == pytest.approx(c.cfg.takeoff_alt_m)),
    ("takeoff AMSL home + 1000", M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, HOME_AMSL_M + 1000), True, DEN,
     lambda c: c.mode.name == "IDLE"),
    ("takeoff disarmed", M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN, NAN, NAN, NAN), False, DEN,
     lambda c: not c.armed),
    # DO_CHANGE_SPEED: capped at each parameter's top, refused for a non-finite speed
    ("speed 100 m/s", M.MAV_CMD_DO_CHANGE_SPEED, (1, 100), False, ACC, lambda c: c.navigator.speed_mps == SPEED_MAX_MPS),
    ("climb 15 m/s", M.MAV_CMD_DO_CHANGE_SPEED, (2, 15), False, ACC, lambda c: c.navigator.climb_mps == CLIMB_MAX_MPS),
    ("descent 15 m/s", M.MAV_CMD_DO_CHANGE_SPEED, (3, 15), False, ACC, lambda c: c.navigator.land_mps == DESCENT_MAX_MPS),
    ("descent 5 m/s: the boundary", M.MAV_CMD_DO_CHANGE_SPEED, (3, 5), False, ACC,
     lambda c: c.navigator.land_mps == DESCENT_MAX_MPS),
    ("speed NaN", M.MAV_CMD_DO_CHANGE_SPEED, (1, NAN), False, DEN, lambda c: c.navigator.speed_mps == c.cfg.speed_mps),
    ("speed +inf", M.MAV_CMD_DO_CHANGE_SPEED, (1, INF), False, DEN, lambda c: c.navigator.speed_mps == c.cfg.speed_mps),
    ("speed -inf", M.MAV_CMD_DO_CHANGE_SPEED, (1, -INF), False, DEN, lambda c: c.navigator.speed_mps == c.cfg.speed_mps),
    ("speed type 7", M.MAV_CMD_DO_CHANGE_SPEED, (7, 3), False, DEN, lambda c: c.navigator.speed_mps == c.cfg.speed_mps),
    # DO_GRIPPER: param2 0 release, 1 grab, else refused
    ("gripper NaN", M.MAV_CMD_DO_GRIPPER, (1, NAN), True, DEN, None),
    ("gripper 2", M.MAV_CMD_DO_GRIPPER, (1, 2), True, DEN, None),
    # DO_SET_MISSION_CURRENT, MISSION_START, DO_REPOSITION with nothing to fly / no position
    ("mission current NaN", M.MAV_CMD_DO_SET_MISSION_CURRENT, (NAN,), False, DEN, None),
    ("reposition NaN lat/lon", M.MAV_CMD_DO_REPOSITION, (-1, 0, 0, NAN, NAN, NAN, NAN), True, DEN, None),
    ("reposition +inf lat", M.MAV_CMD_DO_REPOSITION, (-1, 0, 0, NAN, INF, 8.5, NAN), True, DEN, None),
    # DO_SET_MODE: an unknown mode is UNSUPPORTED, NaN too
    ("set mode NaN", M.MAV_CMD_DO_SET_MODE, (NAN, NAN, NAN), False, UNS, lambda c: c.mode.name == "DISARMED"),
    # DO_AUTOTUNE_ENABLE (system identification): 1 or 0 only, on the ground refused
    ("autotune NaN", M.MAV_CMD_DO_AUTOTUNE_ENABLE, (NAN, 0), True, DEN, None),
    ("autotune 1 on the ground", M.MAV_CMD_DO_AUTOTUNE_ENABLE, (1, 0), True, DEN, None),
    # SET_MESSAGE_INTERVAL: HEARTBEAT refused (PX4: FAILED), whatever the interval
    ("heartbeat interval -1", M.MAV_CMD_SET_MESSAGE_INTERVAL, (HB, -1), False, FAIL, None),
    ("heartbeat interval 60 s", M.MAV_CMD_SET_MESSAGE_INTERVAL, (HB, 60e6), False, FAIL, None),
    ("heartbeat interval 0 (default)", M.MAV_CMD_SET_MESSAGE_INTERVAL, (HB, 0), False, FAIL, None),
    ("attitude interval NaN", M.MAV_CMD_SET_MESSAGE_INTERVAL, (ATT, NAN), False, DEN, None),
    ("attitude interval +inf", M.MAV_CMD_SET_MESSAGE_INTERVAL, (ATT, INF), False, DEN, None),
    ("attitude interval 1 ms: the boundary", M.MAV_CMD_SET_MESSAGE_INTERVAL, (ATT, 1000), False, ACC, None),
    # below 1 ms: PX4 accepts and caps the rate at what the link takes; quadsitl refuses it
    ("attitude interval 999 us", M.MAV_CMD_SET_MESSAGE_INTERVAL, (ATT, 999), False, DEN, None),
    ("attitude interval 60 s: the boundary", M.MAV_CMD_SET_MESSAGE_INTERVAL, (ATT, 60e6), False, ACC, None),
    ("message id NaN", M.MAV_CMD_SET_MESSAGE_INTERVAL, (NAN, 1000), False, DEN, None),
    ("message id 1e9", M.MAV_CMD_SET_MESSAGE_INTERVAL, (1e9, 1000), False, UNS, None),
    ("request message NaN", M.MAV_CMD_REQUEST_MESSAGE, (NAN,), False, DEN, None),
]


@pytest.mark.parametrize("what, cmd, params, armed, expected, check", CASES, ids=[c[0] for c in CASES])
def test_each_command_with_bad_and_boundary_values(what, cmd, params, armed, expected, check):
    link, commander = _armed() if armed else _vehicle()
    gcs = Gcs(link)
    # WHEN the ground station sends it: one ACK, the expected result
    assert gcs.command(cmd, *params) == expected, what
    # THEN the vehicle is where the answer says
    if check is not None:
        assert check(commander), what
    # ... and the link still answers (nothing escaped its receive path)
    assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACC


def test_an_unsupported_arm_param_is_reported_as_px4_reports_it():
    link, _ = _vehicle()
    gcs = Gcs(link)
    out = gcs.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, NAN, 0, 0, 0, 0, 0, 0))
    # the why goes with the ACK
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [UNS]
    texts = _texts(out)
    assert any("Unsupported ARM_DISARM param: nan" in t for t in texts), texts


def test_a_heartbeat_interval_request_leaves_every_station_its_heartbeat():
    # GIVEN a vehicle streaming to a ground station
    link, _ = _vehicle()
    gcs = Gcs(link)
    # WHEN a peer asks to stop, then to slow the heartbeat: refused
    assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, HB, -1) == FAIL
    assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, HB, 60e6) == FAIL
    # THEN it still goes out at 1 Hz: 3 in 3 s of sim time (positive control: the streams run)
    t0 = 1_000_000
    sent = [m.get_type() for t in range(t0, t0 + 3_000_000, 1000)
            for b, _ in link.poll(t) for m in gcs.parser.decode(b)]
    assert sent.count("HEARTBEAT") == 3, sent.count("HEARTBEAT")


def test_a_generic_autopilot_takes_off_to_a_relative_altitude():
    # GIVEN a vehicle announcing MAV_AUTOPILOT_GENERIC (ArduPilot's and MAVSDK's relative take-off)
    from contract.codec import Codec
    from fcu.config import preset
    from fcu.flight import FlightCore
    from fcu.vehicle import Commander

    commander = Commander()
    commander.update(_state(), 0.0)
    link = VehicleLink(FlightCore(preset("practical")), Codec(1, 1), commander=commander, autopilot="generic")
    assert commander.arm(True) == "ACCEPTED"
    # WHEN param7 is 4 m
    assert Gcs(link).command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 4.0) == ACC
    # THEN it climbs to 4 m above home
    assert _target_alt_m(commander) == pytest.approx(4.0, abs=0.01)


def test_the_speed_caps_are_the_parameters_tops():
    from fcu.params import BY_ID

    assert BY_ID["MPC_Z_VEL_MAX_UP"].hi == CLIMB_MAX_MPS
    assert BY_ID["MPC_LAND_SPEED"].hi == DESCENT_MAX_MPS
