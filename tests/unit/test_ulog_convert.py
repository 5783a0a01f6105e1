"""`quadsitl log convert`: a flight table as ULog, read back by pyulog (PX4's reader): PX4's
topic names in NED/FRD, the truth as *_groundtruth, quadsitl's adaptation states."""

from __future__ import annotations

import numpy as np
import pytest
from pyulog import ULog

from contract.frames import euler_zup_to_ned, quat_from_euler
from gcs_tools.analysis.paper import write_csv
from gcs_tools.cli import main
from gcs_tools.inproc_runner import run_inproc, scenario_config
from sim.scenario import loads_scenario, scenario_variant


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A 0.6 s practical flight in process, as flight.csv."""
    sc = loads_scenario(scenario_variant("practical", duration_s=0.6, **{"metrics.fitness_window_s": [0.0, 0.6]}),
                        "practical")
    config, reference = scenario_config(sc)
    res = run_inproc(sc, config, reference)
    run = tmp_path_factory.mktemp("run")
    write_csv(run / "flight.csv", res.cols)
    return run, res.cols


def test_a_run_converts_to_a_ulog_pyulog_reads_in_ned(flight, capsys):
    run, cols = flight
    # WHEN the run directory is converted
    assert main(["log", "convert", str(run)]) == 0
    assert f"wrote {run / 'flight.ulg'}" in capsys.readouterr().out
    ulog = ULog(str(run / "flight.ulg"))
    assert not ulog.file_corruption and ulog.dropouts == []
    topics = {d.name: d.data for d in ulog.data_list}
    # THEN every period is a sample of every topic, timestamped in µs of sim time
    t_us = np.rint(cols["t_s"] * 1e6)
    for name in ("vehicle_local_position", "vehicle_local_position_setpoint", "vehicle_attitude_setpoint",
                 "vehicle_rates_setpoint", "vehicle_local_position_groundtruth", "vehicle_attitude_groundtruth",
                 "vehicle_angular_velocity_groundtruth", "vehicle_attitude", "quadsitl_adaptation"):
        np.testing.assert_array_equal(topics[name]["timestamp"], t_us, err_msg=name)
    # ... positions in NED (z down), the attitude as PX4's q (NED <- FRD), rates FRD
    gt = topics["vehicle_local_position_groundtruth"]
    np.testing.assert_array_equal(gt["z"], np.float32(-cols["z_m"]))
    np.testing.assert_array_equal(gt["y"], np.float32(-cols["y_m"]))
    k = len(t_us) // 2
    q = quat_from_euler(euler_zup_to_ned((cols["phi_rad"][k], cols["theta_rad"][k], cols["psi_rad"][k])))
    got = [topics["vehicle_attitude_groundtruth"][f"q[{i}]"][k] for i in range(4)]
    np.testing.assert_allclose(got, q, atol=1e-7)
    np.testing.assert_array_equal(topics["vehicle_angular_velocity_groundtruth"]["xyz[2]"], np.float32(-cols["r_radps"]))
    np.testing.assert_array_equal(topics["vehicle_local_position_setpoint"]["z"], np.float32(-cols["z_m_d"]))
    # ... the fcu flew the exact state here, so vehicle_attitude is the truth and the position valid
    assert ulog.msg_info_dict["quadsitl_state"] == "truth" and ulog.msg_info_dict["sys_name"] == "quadsitl"
    assert topics["vehicle_local_position"]["xy_valid"].all()
    # ... and m_hat follows the payload step as the CSV has it
    np.testing.assert_array_equal(topics["quadsitl_adaptation"]["mass_est_kg"], np.float32(cols["mass_est_kg"]))
    np.testing.assert_array_equal(topics["quadsitl_payload_truth"]["mass_kg"], np.float32(cols["mass_true_kg"]))


def test_what_is_not_a_flight_table_is_refused_with_the_reason(tmp_path, capsys):
    assert main(["log", "convert", str(tmp_path / "nope")]) == 2
    assert "no flight table" in capsys.readouterr().out
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    assert main(["log", "convert", str(bad)]) == 2
    assert "missing ['t_s'" in capsys.readouterr().out
    junk = tmp_path / "junk.csv"
    junk.write_text("t_s,x_m\nnot,numbers\n")
    assert main(["log", "convert", str(junk)]) == 2
    assert "not a flight table" in capsys.readouterr().out
