"""Every parameter has its label and description for a ground station (fcu.param_docs)."""

from __future__ import annotations

from fcu.param_docs import DOCS, doc_of
from fcu.params import ARDUPILOT_PARAMS, LINK_PARAMS, PARAMS, VEHICLE_PARAMS


def test_every_parameter_and_only_the_parameters_have_a_description():
    ids = [p.id for p in (*PARAMS, *VEHICLE_PARAMS, *LINK_PARAMS)]
    assert set(DOCS) == set(ids)
    labels = [DOCS[i].short for i in ids]
    assert len(set(labels)) == len(labels), "two parameters share a label"
    assert all(DOCS[i].long.endswith(".") for i in ids)


def test_an_axis_family_names_its_axes():
    assert DOCS["QS_POS_KP_Y"].short == "Position gain, y (east)"
    assert DOCS["QS_RATE_G3_Y"].short == "Inertia adaptation rate, yaw"
    assert "pitch (y)" in DOCS["QS_INERTIA_NOM_Y"].long


def test_arducopters_names_carry_the_doc_of_the_parameter_they_name():
    for spec in ARDUPILOT_PARAMS:
        doc = doc_of(spec)
        assert "ArduCopter's name for" in doc.long and doc.long.endswith("."), spec.id
    assert doc_of(next(s for s in ARDUPILOT_PARAMS if s.id == "RTL_ALT")).long.endswith(
        "ArduCopter's name for RTL_RETURN_ALT, in cm.")
