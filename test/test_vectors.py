"""Specification of the vector helpers: the same numbers as numpy's, on every broadcast shape."""

from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays, broadcastable_shapes
import numpy as np
import pytest

from formclosure_core.geometry.vectors import cross, cyclic, dot, norm

FINITE = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), shape=broadcastable_shapes((4, 3), min_dims=1, max_dims=3))
def test_cross_equals_numpy_cross(data, shape):
    shape = shape[:-1] + (3,)
    a = data.draw(arrays(float, shape, elements=FINITE))
    b = data.draw(arrays(float, (4, 3), elements=FINITE))
    np.testing.assert_array_equal(cross(a, b), np.cross(a, b))  # the same operations
    np.testing.assert_array_equal(cross(b, a), -cross(a, b))


def test_cross_right_handed_basis():
    x, y, z = np.eye(3)
    np.testing.assert_array_equal(cross(x, y), z)
    np.testing.assert_array_equal(cross(y, z), x)
    np.testing.assert_array_equal(cross(z, x), y)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), width=st.sampled_from([2, 3]),
       shape=broadcastable_shapes((4, 3), min_dims=1, max_dims=3))
def test_dot_and_norm_agree_with_numpy_over_the_last_axis(data, width, shape):
    a = data.draw(arrays(float, shape[:-1] + (width,), elements=FINITE))
    b = data.draw(arrays(float, (4, width), elements=FINITE))
    expected = np.einsum('...i,...i->...', *np.broadcast_arrays(a, b))
    # the sum of two or three products, only its rounding order may differ from numpy's
    np.testing.assert_allclose(dot(a, b), expected, rtol=1e-12,
                               atol=1e-12 * float(np.abs(a).max() * np.abs(b).max() + 1.0))
    np.testing.assert_allclose(norm(a), np.linalg.norm(a, axis=-1), rtol=1e-14)
    assert np.all(norm(a) >= 0.0)


@pytest.mark.parametrize('shape', [(3, 2), (64, 2), (5, 64, 2), (1, 8, 2), (4,)])
def test_cyclic_is_numpy_roll(shape):
    array = np.random.default_rng(1).random(shape)
    for shift in (1, -1, 2, 7):
        for axis in range(-len(shape), 0):
            np.testing.assert_array_equal(cyclic(array, shift, axis),
                                          np.roll(array, -shift, axis=axis))
