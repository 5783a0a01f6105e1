"""The compiled flight core (fcu/core/kernel.py) keeps CPython's float arithmetic, bit for bit.

GIVEN the numba-compiled helpers where LLVM or libm and CPython could part ways (min/max on
ties and signed zeros, math.hypot, the float modulo of wrap_pi, powers with a constant
exponent of 2 or 0.5)
WHEN they are fed awkward values (signed zeros, subnormals, inf, NaN, wide magnitudes)
THEN they return CPython's results exactly; and the law classes, which call the compiled
laws, fly the golden trajectory of tests/unit/test_core_equivalence.py (that test).
"""

from __future__ import annotations

import math
import struct

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from contract.frames import wrap_pi
from fcu.core import kernel as K
from fcu.core.trajectory import PaperTrajectory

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
        out = np.empty(K.N_REF)
        K.paper_sample(np.array(traj.kernel_params()), t, out)
        wz = math.pi / traj.z_half_period_s
        assert _bits(out[8]) == _bits(traj.z_amp_m * wz**2 * math.cos(wz * t))

