"""Every parameter has its label and description for a ground station (fcu.param_docs)."""

from __future__ import annotations

from fcu.param_docs import DOCS
from fcu.params import LINK_PARAMS, PARAMS, VEHICLE_PARAMS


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
