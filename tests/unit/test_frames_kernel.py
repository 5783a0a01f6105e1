"""The wire's float32 rounding in the compiled odometry path (contract.frames_kernel.f32) is
struct's, bit for bit.

GIVEN doubles across float32's range and beyond: random magnitudes, float32 values, the exact
midpoints between neighbours (the ties), one ulp off them, subnormals, the edges of overflow
WHEN each is rounded by f32 and by struct's "f" format
THEN the results are the same bits (inf where struct refuses a value beyond float32).
"""

import math
import struct

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from contract import frames_kernel as K


def _struct_f32(x: float) -> float:
    try:
        return struct.unpack("<f", struct.pack("<f", x))[0]
    except OverflowError:
        return math.inf


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


@settings(max_examples=3000, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False, allow_subnormal=True))
@example(0.0)
@example(-0.0)
@example(2.0**-150)                # a tie between 0 and the least subnormal: to even, 0
@example(-(2.0**-150))
@example(3 * 2.0**-151)            # just above half the least subnormal
@example(3.4028234663852886e38)    # FLT_MAX
@example(3.4028235677973366e38)    # the tie above FLT_MAX: overflows
def test_f32_is_structs(x):
    assert _bits(K.f32(x)) == _bits(_struct_f32(x))


def test_f32_rounds_ties_to_even(rng):
    f = rng.integers(0, 2**31 - 2**23, size=20000, dtype=np.uint32).view(np.float32)
    g = np.nextafter(f, np.float32(np.inf))
    mid = (f.astype(float) + g.astype(float)) / 2  # exact in double
    for x in (*mid, *np.nextafter(mid, np.inf), *np.nextafter(mid, -np.inf), *(-mid)):
        assert _bits(K.f32(float(x))) == _bits(_struct_f32(float(x)))
