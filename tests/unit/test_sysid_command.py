"""Issue 20 item 5: system identification from the ground link.

MAV_CMD_DO_AUTOTUNE_ENABLE (param1 1 start / 0 stop, param2 the MAV_AUTOTUNE_AXIS bitmask:
roll 1, pitch 2, yaw 4, 0 = QS_SID_AXIS) starts the sweeps the QS_SID_* parameters shape
(ArduPilot's SYSTEMID and its SID_* parameters, as a command a pymavlink user can send);
it is ACKed, and refused disarmed or on the ground with a STATUSTEXT that says why.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from contract.codec import Codec
from contract.codec import mavlink as M
from contract.frames import VehicleState
from fcu.autopilot import Autopilot
from fcu.config import preset
from fcu.flight import FlightCore
from fcu.links.ground import VehicleLink
from fcu.params import BY_ID, value_of
from fcu.script import ScriptError, steps_from_table
from fcu.vehicle import Commander
from gcs_tools.inproc_runner import run_ground_inproc
from sim.scenario import loads_scenario, scenario_variant

AUTOTUNE = M.MAV_CMD_DO_AUTOTUNE_ENABLE


def _state(z: float) -> VehicleState:
    return VehicleState((0.0, 0.0, z), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


class _Vehicle:
    """A FlightCore, its Commander and ground link, and a GCS talking to it in memory."""

    def __init__(self, controller: str = "ours") -> None:
        self.core = FlightCore(replace(preset("practical"), controller=controller))
        self.commander = Commander()
        self.autopilot = Autopilot(self.core, commander=self.commander)
        self.link = VehicleLink(self.core, Codec(1, 1), commander=self.commander)
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = Codec(255, 190)
        self.t_us = 0

    def tick(self, z: float = 0.0, n: int = 1) -> None:
        for _ in range(n):
            self.t_us += 1000
            self.autopilot.step(_state(z), self.t_us)

    def command(self, command: int, *params: float) -> tuple[int, list[str]]:
        p = (list(params) + [0.0] * 7)[:7]
        msg = M.MAVLink_command_long_message(1, 1, command, 0, *p)
        out = self.link.datagram_received(msg.pack(self.mav), ("127.0.0.1", 14550), self.t_us)
        msgs = [m for b, _ in out for m in self.parser.decode(b)]
        acks = [m.result for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == command]
        assert len(acks) == 1
        return acks[0], [m.text for m in msgs if m.get_type() == "STATUSTEXT"]

    def in_air(self) -> None:
        self.tick(0.0)
        assert self.commander.arm(True) == "ACCEPTED"
        self.tick(0.0)
        assert self.commander.takeoff(2.0) == "ACCEPTED"
        self.tick(2.0, 200)
        assert not self.commander.landed


def test_refused_disarmed_and_on_the_ground_with_the_reason_in_a_statustext():
    v = _Vehicle()
    v.tick()
    # GIVEN a disarmed vehicle WHEN a GCS starts a roll sweep THEN DENIED, and why
    result, texts = v.command(AUTOTUNE, 1, 1)
    assert result == M.MAV_RESULT_DENIED and "SystemID refused: disarmed" in texts
    # GIVEN armed on the ground THEN DENIED too
    assert v.commander.arm(True) == "ACCEPTED"
    v.tick()
    result, texts = v.command(AUTOTUNE, 1, 1)
    assert result == M.MAV_RESULT_DENIED and "SystemID refused: on the ground" in texts
    assert not v.core.sweeps_pending(v.t_us)


def test_in_the_air_it_is_accepted_and_runs_the_qs_sid_sweep_on_each_axis_in_turn():
    v = _Vehicle()
    v.in_air()
    # GIVEN QS_SID_* as set by the ground station
    spec = BY_ID["QS_SID_MAGNITUDE"]
    v.core.apply_config(replace(v.core.config, sysid=replace(v.core.config.sysid, magnitude_radps=math.radians(10.0))))
    assert value_of(v.core.config, spec) == pytest.approx(10.0)
    # WHEN roll and yaw are asked (bits 1 | 4)
    result, _ = v.command(AUTOTUNE, 1, 5)
    assert result == M.MAV_RESULT_ACCEPTED
    v.tick(2.0)
    # THEN the roll sweep runs now with the QS_SID_* shape and the yaw sweep follows it
    sweep = v.core.sweep_running(v.t_us)
    assert sweep is not None and sweep.axis == "roll" and sweep.magnitude_radps == pytest.approx(math.radians(10.0))
    v.tick(2.0, round((sweep.t_record_s + 0.6) * 1000))
    assert v.core.sweep_running(v.t_us).axis == "yaw"
    # AND param1 = 0 stops it at once, said in a STATUSTEXT
    result, texts = v.command(AUTOTUNE, 0, 0)
    v.tick(2.0)
    assert result == M.MAV_RESULT_ACCEPTED and "SystemID stopped" in texts
    assert not v.core.sweeps_pending(v.t_us)


@pytest.mark.parametrize("params", [(1, 8), (2, 1), (1, 1.5), (1, math.nan)])
def test_a_malformed_request_is_denied(params):
    v = _Vehicle()
    v.in_air()
    result, _ = v.command(AUTOTUNE, *params)
    assert result == M.MAV_RESULT_DENIED and not v.commander.sysid_active


def test_the_px4_controller_refuses_sweeps():
    v = _Vehicle("px4")
    v.in_air()
    result, texts = v.command(AUTOTUNE, 1, 1)
    assert result == M.MAV_RESULT_DENIED and "SystemID refused: no sweeps with this controller" in texts


def test_a_ground_script_identifies_the_inertia_through_the_command():
    # GIVEN the demo airframe flown from the ground (truth), w3_hat from half the inertia,
    # a script that tries too early, takes off, sets QS_SID_* and asks for a pitch sweep
    raw = [
        {"t_s": 0.2, "do": "sysid", "axes": ["pitch"]},
        {"t_s": 0.5, "do": "arm"},
        {"t_s": 0.6, "do": "takeoff", "alt_m": 1.5},
        {"t_s": 7.5, "do": "param", "name": "QS_SID_T_REC", "value": 6.0},
        {"t_s": 8.0, "do": "sysid", "axes": ["pitch"]},  # airborne: after the spool-up and the ramp (4 s)
        {"t_s": 15.0, "do": "land"},
    ]
    steps = steps_from_table(raw, "test", Path("."))
    sc = loads_scenario(scenario_variant("demo", duration_s=20.0, **{
        "metrics.fitness_window_s": [0.0, 20.0], "fcu.initial.w3_kgm2": [0.08, 0.08, 0.16]}), "demo-sysid")
    # WHEN it flies in process through the ground link's protocol
    run, record = run_ground_inproc(sc, steps)
    results = [(step, res) for _, step, res in record.results]
    texts = [t for _, t in record.texts]
    # THEN the early request is refused and said why, the one in the air accepted and done
    assert results[0] == ("sysid", "MAV_RESULT_DENIED") and "SystemID refused: disarmed" in texts
    assert ("param", "ACCEPTED") in results and results[4] == ("sysid", "MAV_RESULT_ACCEPTED")
    assert "SystemID finished" in texts
    # AND the pitch inertia is identified (within 15 %), the others left where they were
    c = run.cols
    k = int(14.5 * 1000)
    assert abs(c["w3_hat_q"][k] / c["inertia_true_q"][k] - 1.0) < 0.15
    assert c["w3_hat_p"][k] == 0.08 and c["w3_hat_r"][k] == 0.16


def test_script_sysid_and_param_steps_are_checked():
    with pytest.raises(ScriptError, match="axes"):
        steps_from_table([{"t_s": 0.0, "do": "sysid", "axes": ["roll", "roll"]}], "s", Path("."))
    with pytest.raises(ScriptError, match="value"):
        steps_from_table([{"t_s": 0.0, "do": "param", "name": "QS_SID_T_REC"}], "s", Path("."))
    (step,) = steps_from_table([{"t_s": 1.0, "do": "sysid", "enable": False}], "s", Path("."))
    assert step.axes == () and step.enable is False
