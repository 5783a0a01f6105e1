"""The parameter metadata fetched from a running vehicle as QGroundControl's sources do it.

A real `quadsitl fcu --reference ground` and sim on 127.0.0.1; a pymavlink client does what
QGC's ComponentInformationManager and FTPManager do, by hand (tests/qgc_metadata_client.py):
REQUEST_MESSAGE COMPONENT_METADATA -> its mftp uri -> OpenFileRO and BurstReadFile of the
general metadata -> the parameter file's uri -> the same download -> JSON, checked against
fcu/params.py for every parameter, and against the values PARAM_REQUEST_LIST reads.
"""

from __future__ import annotations

import json
import math
import os
import time
import tomllib

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from contract.urls import GCS_PORT_LINE  # noqa: E402
from fcu.config import flight_config_from_table  # noqa: E402
from fcu.links.ground import LinkConfig  # noqa: E402
from fcu.links.ground.component_metadata import mavlink_crc32  # noqa: E402
from fcu.links.ground.mavlink_params import FixedLimits  # noqa: E402
from fcu.params import LINK_PARAMS, PARAMS, VEHICLE_PARAMS, float32  # noqa: E402
from fcu.vehicle.commander_config import CommanderConfig  # noqa: E402
from sim.scenario import scenario_text  # noqa: E402
from tests.qgc_metadata_client import (  # noqa: E402
    FtpDownload,
    assert_matches_params,
    component_metadata_from_frame,
    parameter_uri,
    parse_uri,
)

from .conftest import scenario_file, start_fcu  # noqa: E402

M = mavutil.mavlink


@pytest.fixture
def vehicle(tmp_path, procs):
    path = scenario_file(tmp_path, "practical", 60.0)
    fcu, port = start_fcu(procs, path, "--reference", "ground")
    m = fcu.wait_line(GCS_PORT_LINE, 10.0)
    assert m, fcu.lines
    procs("sim", "sim", "--scenario", path, "--fcu", f"udp:127.0.0.1:{port}", "--speed", "1", "--no-zenoh")
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{m.group(2)}", source_system=255, source_component=190)
    gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    try:
        yield gcs, fcu, path
    finally:
        gcs.close()


def _component_metadata(gcs, timeout_s: float = 10.0) -> tuple[int, str]:
    """REQUEST_MESSAGE COMPONENT_METADATA (resent each second until answered, as QGC's
    requestMessage retries): the ACK's result and the message's (file_crc, uri)."""
    end, ack, found, next_send = time.monotonic() + timeout_s, None, None, 0.0
    while time.monotonic() < end and (ack is None or found is None):
        if time.monotonic() >= next_send:
            gcs.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 397, 0, 0, 0, 0, 0, 0)
            next_send = time.monotonic() + 1.0
        m = gcs.recv_match(type=["COMMAND_ACK", "UNKNOWN_397"], blocking=True, timeout=0.2)
        if m is None:
            continue
        if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_REQUEST_MESSAGE and m.get_srcSystem() == 1:
            ack = m.result
        elif m.get_type() == "UNKNOWN_397" and bytes(m.data)[5] == 1:  # pymavlink keeps no header of it
            found = component_metadata_from_frame(bytes(m.data))
    assert ack == M.MAV_RESULT_ACCEPTED and found is not None, (ack, found)
    return found


def _download(gcs, path: str, comp: int = 1, timeout_s: float = 30.0) -> FtpDownload:
    """FTPManager's download over the socket: a reply, or a retransmission after 0.5 s."""
    d = FtpDownload(path)

    def send(payloads):
        for p in payloads:
            gcs.mav.file_transfer_protocol_send(0, 1, comp, list(p))

    send([d.start()])
    end = time.monotonic() + timeout_s
    while not (d.done or d.error) and time.monotonic() < end:
        m = gcs.recv_match(type="FILE_TRANSFER_PROTOCOL", blocking=True, timeout=0.5)
        if m is None:
            send(d.on_timeout())
        elif m.get_srcSystem() == 1 and m.get_srcComponent() == comp and m.target_system == 255:
            send(d.on_reply(bytes(m.payload)))
    assert d.done, (path, d.error, d.state, d.replies)
    return d


def _param_values(gcs, n: int, timeout_s: float = 10.0) -> dict[str, float]:
    gcs.mav.param_request_list_send(1, 1)
    seen: dict[str, float] = {}
    end = time.monotonic() + timeout_s
    while len(seen) < n and time.monotonic() < end:
        p = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if p is not None:
            seen[p.param_id] = p.param_value
    return seen


def test_qgc_fetches_every_parameters_metadata_from_a_running_vehicle(vehicle):
    gcs, fcu, scenario = vehicle
    # WHEN the ground station asks for COMPONENT_METADATA and follows its uris over FTP
    crc, uri = _component_metadata(gcs)
    path, comp = parse_uri(uri)
    general = _download(gcs, path, comp)
    general_doc = json.loads(general.data)
    params_path, params_comp = parse_uri(parameter_uri(general_doc))
    parameters = _download(gcs, params_path, params_comp)
    doc = json.loads(parameters.data)
    # THEN every parameter is there as fcu/params.py declares it on this vehicle's config
    specs = (*PARAMS, *LINK_PARAMS, *VEHICLE_PARAMS)
    configs = {"flight": flight_config_from_table(tomllib.loads(scenario_text(scenario))["fcu"]),
               "link": LinkConfig(), "commander": CommanderConfig()}
    configs["fixed"] = FixedLimits()  # the read-only limits' owner
    assert_matches_params(doc, specs, configs)
    # and each default is the value PARAM_VALUE reads now (nothing was set)
    values = _param_values(gcs, len(specs))
    assert set(values) == {s.id for s in specs}
    for entry in doc["parameters"]:
        v = values[entry["name"]]
        if "default" in entry:
            assert float32(entry["default"]) == v, entry["name"]
        else:
            assert math.isnan(v), entry["name"]
    # the file came in more than one burst, without a retransmission, and the CRCs match
    assert parameters.retries == 0 and general.retries == 0
    assert crc == mavlink_crc32(general.data)
    assert general_doc["metadataTypes"][0]["fileCrc"] == mavlink_crc32(parameters.data)
    assert not [ln for ln in fcu.lines if "ftp" in ln and "NAK" in ln], fcu.lines[-20:]
