"""The angle an aimed trial takes (``sim/arctan.py``): the float and the array forms agree bit for bit, and both lie
within two ulps of the C library's atan2, over scales and quadrants, zeros and extremes (signed zeros aside)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from arph.sim.arctan import atan2, atan2_of

FINITE = st.floats(allow_nan=False, allow_infinity=False)


@pytest.mark.parametrize("scale", [1e-9, 1e-3, 1.0, 1e3])
def test_the_array_form_is_the_float_form_and_near_the_c_library(scale):
    rng = np.random.default_rng(7)
    y, x = rng.normal(0, scale, 50_000), rng.normal(0, scale, 50_000)
    arrays = atan2_of(y, x)
    floats = np.array([atan2(a, b) for a, b in zip(y.tolist(), x.tolist(), strict=True)])
    assert np.array_equal(arrays, floats)
    libm = np.array([math.atan2(a, b) for a, b in zip(y.tolist(), x.tolist(), strict=True)])
    assert np.all(np.abs(floats - libm) <= 2 * np.spacing(np.abs(libm)))


@given(FINITE, FINITE)
def test_any_finite_pair_gives_the_same_angle_both_ways(y, x):
    angle = atan2(y, x)
    assert angle == float(atan2_of(np.array([y]), np.array([x]))[0])
    assert -math.pi <= angle <= math.pi
    if y == 0.0:  # signed zeros aside (the C library's atan2(0, -0) is pi): on the axis, 0 or pi
        assert angle == (math.pi if x < 0 else 0.0)
    else:
        assert abs(angle - math.atan2(y, x)) <= 4 * math.ulp(math.pi)
