"""The Zenoh payloads: flat JSON, every field named with its unit (README schema)."""

import json
import re

from contract.frames import VehicleState
from contract.monitoring import (
    adaptation_payload,
    control_payload,
    params_payload,
    tracking_payload,
)
from fcu.config import practical_preset
from fcu.core.trajectory import PaperTrajectory
from fcu.flight import FlightCore

UNIT = re.compile(r"_(m|mps|rad|radps|radps2|kg|kgm2|n|nm|s|usec)$")
UNITLESS = re.compile(r"^(w1_hat_[pqr]|w3_at_bound_[pqr]|mass_at_bound|frozen|saturated|controller|mass_law)$")


def test_payloads_name_their_units_and_round_trip_through_json():
    core = FlightCore(practical_preset())
    s = VehicleState((0.1, -0.2, 0.3), (0.0, 0.1, 0.0), (0.01, 0.02, 0.03), (0.1, 0.0, -0.1))
    for k in range(10):
        core.step(s, k * 1000, PaperTrajectory())
    st = core.status()
    for payload in (adaptation_payload(st, core.config), tracking_payload(st, core.last_state),
                    control_payload(st)):
        assert payload["time_usec"] == 9000
        for name in payload:
            assert UNIT.search(name) or UNITLESS.match(name), name
        assert json.loads(json.dumps(payload)) == payload
    tk = tracking_payload(st, core.last_state)
    assert tk["pos_err_z_zup_m"] == 0.3 - tk["pos_d_z_zup_m"]
    assert params_payload(core.config)["rate"]["k_per_s"] == list(core.config.rate.k_per_s)
