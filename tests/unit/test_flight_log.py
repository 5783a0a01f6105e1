"""The flight log as ULog (fcu.logger), the sim's truth log (sim.truth_log) and their join
(contract.ulog.merge), on flights in process, read back by pyulog: sensor topics on a GPS,
the rate, segments on a restart, STATUSTEXTs and parameter changes, bad input to the join."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyulog import ULog

from contract.ulog import ULogError, merge, read_messages
from fcu.autopilot import Autopilot
from fcu.flight import FlightCore
from fcu.logger import FlightLogger
from gcs_tools.cli import main
from gcs_tools.inproc_runner import _estimator, _fly, compile_flight_core, scenario_config
from sim.scenario import loads_scenario, scenario_variant
from sim.simulation import Simulation
from sim.truth_log import TruthLog


def _flight(tmp, name: str, duration_s: float, *, rate_hz: float = 100.0, during=None):
    """``name`` flown in process for ``duration_s`` with both logs; (fcu.ulg, sim.ulg, steps, logger)."""
    sc = loads_scenario(scenario_variant(name, duration_s=duration_s,
                                         **{"metrics.fitness_window_s": [0.0, duration_s]}), name)
    config, reference = scenario_config(sc)
    compile_flight_core(config, sc)
    sim = Simulation(sc, config.inner_period_us)
    ap = Autopilot(FlightCore(config), reference, estimator=_estimator(sc))
    origin = tuple(sc.sensors.origin_lat_lon_alt) if sim.sensors is not None else None
    fcu_log = FlightLogger(tmp / "fcu.ulg", config, {"QS_THR_KA": 1000.0}, home=origin, rate_hz=rate_hz)
    sim_log = TruthLog(tmp / "sim.ulg", rate_hz=rate_hz)

    def after(t_us):
        fcu_log.step(ap, t_us)
        sim_log.step(sim)
        if during is not None:
            during(fcu_log, t_us)

    res = _fly(sim, ap, config, sc.name, quantise=False, record=False, after=after)
    fcu_log.close()
    sim_log.close()
    return tmp / "fcu.ulg", tmp / "sim.ulg", res.steps, fcu_log


@pytest.fixture(scope="module")
def outdoor(tmp_path_factory):
    """2.5 s of the realistic_outdoor scenario (IMU, GPS, baro, mag; the estimator flies), joined."""
    tmp = tmp_path_factory.mktemp("outdoor")
    fcu, sim, steps, _ = _flight(tmp, "realistic_outdoor", 2.5)
    merge([fcu, sim], tmp / "vehicle.ulg")
    return tmp, ULog(str(tmp / "vehicle.ulg"))


def test_on_a_gps_the_fixes_imu_and_estimator_are_logged_around_home(outdoor):
    tmp, log = outdoor
    d = {x.name: x.data for x in log.data_list}
    gps = d["vehicle_gps_position"]
    # the fixes as they came (5 Hz or more), lat/lon around the scenario's home, a 3D fix
    assert len(gps["timestamp"]) >= 10
    assert np.all(gps["fix_type"] >= 3)
    assert np.all(np.abs(gps["latitude_deg"] - 47.397742) < 1e-3)
    assert np.all(np.abs(gps["longitude_deg"] - 8.545594) < 1e-3)
    assert np.all(np.isfinite(gps["eph"])) and np.all(gps["eph"] > 0)
    # the IMU at the log's rate, specific force about -g at rest (FRD)
    acc_z = d["sensor_combined"]["accelerometer_m_s2[2]"]
    assert 200 <= len(acc_z) <= 260
    assert abs(float(np.median(acc_z)) + 9.8) < 0.5
    assert len(d["estimator_status"]["timestamp"]) >= 5
    # the position is invalid until the estimator has a state, then valid
    lp = d["vehicle_local_position"]
    assert not lp["xy_valid"][0] and lp["xy_valid"][-1]
    assert np.all(np.isnan(lp["x"][~lp["xy_valid"].astype(bool)]))


def test_the_join_holds_both_sides_on_one_clock(outdoor):
    tmp, log = outdoor
    names = {x.name for x in log.data_list}
    assert {"vehicle_local_position", "vehicle_local_position_groundtruth", "quadsitl_payload_truth",
            "quadsitl_adaptation"} <= names
    assert log.msg_info_dict["sys_uuid"].startswith("quadsitl-1-")  # the fcu's info keys win
    assert log.initial_parameters["QS_THR_KA"] == pytest.approx(1000.0)
    for x in log.data_list:
        assert np.all(np.diff(x.data["timestamp"].astype(np.int64)) > 0), x.name
    # the two grids coincide: truth and estimate at the same instants
    t_est = log.get_dataset("vehicle_local_position").data["timestamp"]
    t_true = log.get_dataset("vehicle_local_position_groundtruth").data["timestamp"]
    assert np.array_equal(t_est, t_true)
    # the estimate is near the truth once it exists (a GPS: within metres)
    est = log.get_dataset("vehicle_local_position").data
    ok = est["xy_valid"].astype(bool)
    truth = log.get_dataset("vehicle_local_position_groundtruth").data
    assert np.max(np.abs(est["z"][ok] - truth["z"][ok])) < 3.0


def test_rate_zero_logs_every_period_and_a_restart_starts_a_segment(tmp_path):
    def restart_at_half(logger, t_us):
        if t_us == 150_000:
            logger.statustext(4, "a warning before the restart")
            logger.reset()
            logger.param_changed("QS_THR_KA", 1500.0)
            logger.statustext(6, "after the restart")

    fcu, sim, steps, logger = _flight(tmp_path, "practical", 0.3, rate_hz=0.0, during=restart_at_half)
    assert logger.segments == 1
    seg, cur = ULog(str(tmp_path / "fcu.seg1.ulg")), ULog(str(fcu))
    t_seg = seg.get_dataset("vehicle_local_position").data["timestamp"]
    t_cur = cur.get_dataset("vehicle_local_position").data["timestamp"]
    # every period (rate 0), split at the restart, nothing lost
    assert len(t_seg) + len(t_cur) == steps + 1
    assert t_seg[-1] == 150_000 and t_cur[0] > 150_000
    # MAV_SEVERITY_WARNING (4) and _INFO (6) as ULog's levels '4' and '6'
    assert [(m.log_level, m.message) for m in seg.logged_messages] == [(ord("4"), "a warning before the restart")]
    assert [(m.log_level, m.message) for m in cur.logged_messages] == [(ord("6"), "after the restart")]
    assert cur.msg_info_dict["quadsitl_segment"] == 1
    # the change is a parameter message in the data section, dated by the last sample
    assert [(name, value) for _, name, value in cur.changed_parameters] == [("QS_THR_KA", 1500.0)]


def test_the_normalised_setpoints_are_in_px4s_units(tmp_path):
    fcu, _, _, _ = _flight(tmp_path, "practical", 0.3)
    log = ULog(str(fcu))
    motors = log.get_dataset("actuator_motors").data
    assert np.all((motors["control[0]"] >= 0.0) & (motors["control[0]"] <= 1.0))
    assert np.all(np.isnan(motors["control[4]"]))  # the unused outputs, as PX4 writes them
    thrust = log.get_dataset("vehicle_thrust_setpoint").data["xyz[2]"]
    assert np.all(thrust < 0.0) and np.all(thrust > -1.0)  # FRD: up is -z; 1 is every motor at its limit
    # unsaturated, the four motors share the collective: their mean is the thrust setpoint
    # (to the actuator-lag compensation's lead, a few % while the thrust changes)
    summed = sum(motors[f"control[{i}]"] for i in range(4)) / 4.0
    assert np.allclose(-thrust, summed, rtol=0.03)
    # and the SI wrench beside it: the setpoint times four motors' limit
    wrench = log.get_dataset("quadsitl_wrench").data["thrust_n"]
    ratio = wrench / -thrust
    assert np.allclose(ratio, ratio[0], rtol=1e-5) and ratio[0] > 0


def test_merge_refuses_what_it_cannot_join(tmp_path, capsys):
    fcu, sim, _, _ = _flight(tmp_path, "practical", 0.1)
    # not a ULog file
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"not a log at all")
    with pytest.raises(ULogError, match="not a ULog"):
        merge([fcu, bad], tmp_path / "out.ulg")
    assert main(["log", "merge", str(fcu), str(bad), "--out", str(tmp_path / "out.ulg")]) == 2
    assert "not a ULog" in capsys.readouterr().out
    assert main(["log", "merge", str(fcu)]) == 2  # one file, no --out
    # the same topic with other fields
    with pytest.raises(ULogError, match="other fields"):
        _conflicting(tmp_path, fcu)
    # a file cut short (a killed process) ends at its last whole message, and still joins
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(sim.read_bytes()[:-7])
    _, msgs = read_messages(cut)
    assert sum(1 for _ in msgs) > 10
    assert merge([fcu, cut], tmp_path / "joined.ulg") > 0
    assert ULog(str(tmp_path / "joined.ulg")).get_dataset("vehicle_local_position_groundtruth") is not None


def _conflicting(tmp_path, fcu):
    from contract.ulog import ULogWriter

    other = tmp_path / "other.ulg"
    with ULogWriter(other) as w:
        w.add_format("vehicle_local_position", [("float", "x")])
        w.write(w.subscribe("vehicle_local_position"), 1, math.pi)
    merge([fcu, other], tmp_path / "never.ulg")


def test_the_ground_links_parameter_changes_and_texts_reach_the_log(tmp_path):
    """The service's wiring (fcu.service._flight_logger): every parameter at start, a PARAM_SET
    taken and PREFLIGHT_STORAGE's reset as changes, a refused one not; every STATUSTEXT."""
    from contract.codec import Codec
    from contract.codec import mavlink as M
    from fcu.config import preset
    from fcu.links.ground import GroundLink
    from fcu.service import ServiceOptions, _flight_logger
    from tests.unit.test_ground_link import Gcs

    core = FlightCore(preset("practical"))
    link = GroundLink(core, Codec(1, 1))
    logger = _flight_logger(ServiceOptions("127.0.0.1", 0, ulog_path=str(tmp_path / "fcu.ulg")), core, link,
                            None)
    gcs = Gcs(link)
    start = link.params.values()["QS_POS_KP_X"]
    gcs.param_set("QS_POS_KP_X", start * 1.25)
    gcs.param_set("QS_POS_KP_X", 0.0099)  # out of range: refused with a STATUSTEXT, no change
    assert gcs.command(M.MAV_CMD_PREFLIGHT_STORAGE, 2) == M.MAV_RESULT_ACCEPTED
    logger.close()
    log = ULog(str(tmp_path / "fcu.ulg"))
    assert set(log.initial_parameters) == set(link.params.values())
    assert log.initial_parameters["QS_POS_KP_X"] == pytest.approx(start, rel=1e-6)
    changes = [(name, value) for _, name, value in log.changed_parameters]
    assert changes == [("QS_POS_KP_X", pytest.approx(start * 1.25, rel=1e-6)),
                       ("QS_POS_KP_X", pytest.approx(start, rel=1e-6))]
    texts = [m.message for m in log.logged_messages]
    assert any("out of range" in t for t in texts) and "parameters reset to the start-up values" in texts


def test_rotation_closes_whole_ulogs_beside_the_log(tmp_path):
    """--ulog-rotate-mb: past the size each side's file is closed as NAME.segN.ulg, a whole
    ULog (definitions, parameters), and NAME.ulg starts again; nothing is lost."""
    sc = loads_scenario(scenario_variant("practical", duration_s=0.5, **{"metrics.fitness_window_s": [0.0, 0.5]}),
                        "practical")
    config, reference = scenario_config(sc)
    sim = Simulation(sc, config.inner_period_us)
    ap = Autopilot(FlightCore(config), reference)
    fcu_log = FlightLogger(tmp_path / "fcu.ulg", config, {"QS_THR_KA": 1000.0}, rate_hz=0.0, rotate_bytes=60_000)
    sim_log = TruthLog(tmp_path / "sim.ulg", rate_hz=0.0, rotate_bytes=40_000)

    def after(t_us):
        fcu_log.step(ap, t_us)
        sim_log.step(sim)

    res = _fly(sim, ap, config, sc.name, quantise=False, record=False, after=after)
    fcu_log.close()
    sim_log.close()
    for name, logger, topic in (("fcu", fcu_log, "vehicle_local_position"),
                                ("sim", sim_log, "vehicle_local_position_groundtruth")):
        assert logger.segments >= 2
        files = [tmp_path / f"{name}.seg{k}.ulg" for k in range(1, logger.segments + 1)] + [tmp_path / f"{name}.ulg"]
        stamps = []
        for f in files:
            log = ULog(str(f))
            assert log.msg_info_dict["quadsitl_segment"] == files.index(f)
            if name == "fcu":
                assert log.initial_parameters["QS_THR_KA"] == pytest.approx(1000.0)
            stamps.append(log.get_dataset(topic).data["timestamp"].astype(np.int64))
        joined = np.concatenate(stamps)
        assert len(joined) == res.steps + 1 and np.all(np.diff(joined) > 0)
    # a size that is not one is refused before anything starts
    for argv in (["fcu", "--ulog", "x.ulg", "--ulog-rotate-mb", "0"], ["sim", "--ulog-rotate-mb", "-1"],
                 ["fcu", "--ulog-rate-hz", "nan"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
