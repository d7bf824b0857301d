"""The numba exact distance transform (lidarnav.world.edt) against scipy's, value for value."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from lidarnav.world.edt import distance_to


@settings(max_examples=150, deadline=None)
@given(h=st.integers(1, 40), w=st.integers(1, 40), density=st.floats(0.0, 1.0), seed=st.integers(0, 2**31),
       scale=st.sampled_from([1.0, 0.05, 0.1, 0.37]))
def test_equals_scipy_bit_for_bit(h, w, density, seed, scale):
    mask = np.random.default_rng(seed).random((h, w)) < density
    got = distance_to(mask, scale)
    if not mask.any():
        assert np.isinf(got).all()
        return
    want = ndimage.distance_transform_edt(~mask) * scale
    assert got.shape == want.shape and np.array_equal(got, want)


def test_known_values_and_a_large_sparse_grid():
    m = np.zeros((5, 7), bool)
    m[2, 3] = True
    d = distance_to(m)
    assert d[2, 3] == 0.0 and d[2, 6] == 3.0 and d[0, 0] == np.sqrt(4 + 9) and d[4, 5] == np.sqrt(8)
    big = np.zeros((400, 1500), bool)
    big[np.random.default_rng(1).integers(0, 400, 300), np.random.default_rng(2).integers(0, 1500, 300)] = True
    assert np.array_equal(distance_to(big, 0.05), ndimage.distance_transform_edt(~big) * 0.05)


@pytest.mark.parametrize("shape", [(0, 4), (3, 0)])
def test_empty_grid(shape):
    assert distance_to(np.zeros(shape, bool)).shape == shape


def test_not_2d_is_refused():
    with pytest.raises(ValueError, match="2D mask"):
        distance_to(np.zeros((2, 2, 2), bool))
