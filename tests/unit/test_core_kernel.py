"""The compiled flight core (fcu/core/kernel.py) keeps CPython's float arithmetic, bit for bit.

GIVEN the numba-compiled helpers where LLVM or libm and CPython could part ways (min/max on
ties and signed zeros, math.hypot, the float modulo of wrap_pi, powers with a constant
exponent of 2 or 0.5)
WHEN they are fed awkward values (signed zeros, subnormals, inf, NaN, wide magnitudes)
THEN they return CPython's results exactly; and the law classes, which call the compiled
laws, fly the golden trajectory of tests/unit/test_core_equivalence.py (that test).

And the buffers' layouts: each law's blocks by name, the cascade's buffers composed of them,
the layouts the Python dataclasses cross the boundary in held to those dataclasses.
"""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from contract.frames import wrap_pi
from fcu.config import FlightConfig, practical_preset
from fcu.core import kernel as K
from fcu.core.mixer import Saturation, saturation_from_slots
from fcu.core.position import AttitudeTarget, target_parts
from fcu.core.trajectory import FlatOutput, PaperTrajectory, flat_output_from_array, reference_slots

_floats = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


@settings(max_examples=2000, deadline=None)
@given(_floats, _floats)
@example(0.0, -0.0)
@example(-0.0, 0.0)
@example(math.nan, 1.0)
@example(1.0, math.nan)
def test_min_max_are_cpythons(a, b):
    assert _bits(K._max(a, b)) == _bits(max(a, b))
    assert _bits(K._min(a, b)) == _bits(min(a, b))


@settings(max_examples=3000, deadline=None)
@given(_floats, _floats)
@example(5e-324, 5e-324)          # subnormal: CPython's vector_norm rescales
@example(1e-310, -3e-311)
@example(3.0, 4.0)
@example(1e308, 1e308)            # overflows to inf
@example(math.inf, math.nan)
@example(0.0, -0.0)
def test_hypot_is_cpythons(x, y):
    assert _bits(K.py_hypot(x, y)) == _bits(math.hypot(x, y))


@settings(max_examples=2000, deadline=None)
@given(st.floats(-1e6, 1e6))
@example(math.pi)
@example(-math.pi)
@example(0.0)
@example(-0.0)
def test_wrap_pi_is_the_frames_one(a):
    assert _bits(K.wrap_pi(a)) == _bits(wrap_pi(a))


def test_paper_reference_squares_are_libm_pow(rng):
    """The paper reference with squares taken by pow (a constant exponent 2.0 would become a
    multiplication) against the same expressions in CPython."""
    for _ in range(200):
        traj = PaperTrajectory(radius_m=rng.uniform(0.1, 2.0), ramp_tau_s=rng.uniform(0.1, 2.0),
                               z_half_period_s=rng.uniform(1.0, 10.0), yaw_freq_radps=rng.uniform(0.1, 2.0))
        t = rng.uniform(0.0, 20.0)
        out = np.empty(K.REF.size)
        K.paper_sample(np.array(traj.kernel_params()), t, out)
        wz = math.pi / traj.z_half_period_s
        assert _bits(out[K.REF.acc_zup_mps2 + 2]) == _bits(traj.z_amp_m * wz**2 * math.cos(wz * t))


def test_a_layout_lays_its_fields_end_to_end_and_packs_by_name():
    # GIVEN a layout of a one-slot field, a three-slot one and one the size of another layout
    inner = K.layout("Inner", "a", "b")
    lay = K.layout("Outer", "x", ("v", 3), ("sub", inner))
    # THEN the offsets follow the declaration, and the size is the sum
    assert (lay.x, lay.v, lay.sub, lay.size) == (0, 1, 4, 6)
    assert K.span(lay, "v") == slice(1, 4)
    # AND a block packs by name, a bool as 1.0 / 0.0, every field once with its length
    assert K.pack(lay, x=True, v=(1, 2, 3), sub=(4.0, 5.0)) == [1.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    with pytest.raises(ValueError, match="missing.*'sub'"):
        K.pack(lay, x=1.0, v=(1, 2, 3))
    with pytest.raises(ValueError, match="unknown.*'w'"):
        K.pack(lay, x=1.0, v=(1, 2, 3), sub=(4.0, 5.0), w=0.0)
    with pytest.raises(ValueError, match=r"Outer\.v: 3 values, got 2"):
        K.pack(lay, x=1.0, v=(1, 2), sub=(4.0, 5.0))


_V = ((1.0, 2.0, 3.0), (4.0, 5.0, 6.0), (7.0, 8.0, 9.0), (10.0, 11.0, 12.0), (13.0, 14.0, 15.0))
_CROSSING = [  # (layout, a sample of its dataclass, the flat block -> the dataclass)
    (K.REF, FlatOutput(*_V, 16.0, 17.0, 18.0), flat_output_from_array),
    (K.TGT, AttitudeTarget(*_V[:4]), lambda a: AttitudeTarget(*target_parts(a))),
    (K.SAT, Saturation(0.5, -1.0, 0.25, True), saturation_from_slots),
]


@pytest.mark.parametrize(("lay", "sample", "read"), _CROSSING)
def test_the_layouts_crossing_into_python_are_their_dataclasses_fields_in_order(lay, sample, read):
    # the reference written in, the target and the saturation read out as flat blocks
    fields = [f.name for f in dataclasses.fields(sample)]
    lengths = [np.atleast_1d(getattr(sample, f)).size for f in fields]
    assert list(type(lay).lengths.items()) == list(zip(fields, lengths, strict=True))
    assert [getattr(lay, f) for f in fields] == np.cumsum([0, *lengths[:-1]]).tolist()
    flat = [float(v) for f in fields for v in np.atleast_1d(getattr(sample, f))]
    assert len(flat) == lay.size and read(np.array(flat)) == sample
    if lay is K.REF:
        assert list(reference_slots(sample)) == flat


@pytest.mark.parametrize("controller", ["ours", "clatc", "asmc", "pd", "px4"])
def test_each_law_adopts_its_named_blocks_of_the_cores_buffers(controller):
    from fcu.flight import FlightCore

    # GIVEN a flight core of the controller (with the lag compensator and the identifier where it has them)
    cfg: FlightConfig = dataclasses.replace(practical_preset(), controller=controller)
    core = FlightCore(cfg)
    laws = {"position": core.position, "angle": core.angle, "lag": core.lag_comp, "inertia_id": core.inertia_id}
    if controller != "px4":  # PX4's laws are its own (fcu/core/px4_cascade.py)
        laws |= {"thrust": core.thrust_law, "rate": core.rate_law}
    for block, law in laws.items():
        if law is None:
            continue
        # THEN its state and parameters are the core's buffers at its blocks, by name
        assert law._s.base is core._x and law._p.base is core._p
        assert law._s.ctypes.data == core._x[getattr(K.X, block):].ctypes.data
        assert law._p.ctypes.data == core._p[getattr(K.P, block):].ctypes.data
    if controller != "px4":
        # AND a slot the law writes by name is the one the cascade reads
        core.thrust_law.frozen = True
        assert core._x[K.X.thrust + K.TS.frozen] == 1.0

