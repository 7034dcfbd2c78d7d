"""Face sampling: the Halton sequence against the textbook digit loop, and its block cache."""

import numpy as np
import pytest

from formclosure_core.geometry import face_sampling


def _radical_inverse_scalar(n, base):
    """Van der Corput radical inverse of one integer (the textbook digit loop)."""
    value, scale = 0.0, 1.0 / base
    while n:
        n, digit = divmod(n, base)
        value += digit * scale
        scale /= base
    return value


class _NoShift:
    def random(self, n):
        return np.zeros(n)


@pytest.mark.parametrize('count, start', [(7, 1), (300, 1), (300, 301), (20000, 5)])
def test_halton_cached_blocks_match_digit_loop(count, start):
    expected = [[_radical_inverse_scalar(i, 2), _radical_inverse_scalar(i, 3)]
                for i in range(start, start + count)]
    first = face_sampling.halton(count, _NoShift(), start)
    np.testing.assert_array_equal(first, expected)
    again = face_sampling.halton(count, _NoShift(), start)  # from the cache when small
    np.testing.assert_array_equal(again, expected)
    cached = (count, start) in face_sampling._HALTON_CACHE
    assert cached == (count <= face_sampling.HALTON_CACHE_POINTS)
    if cached:
        assert not face_sampling._HALTON_CACHE[(count, start)].flags.writeable
    shifted = face_sampling.halton(count, np.random.default_rng(4), start)
    shift = np.random.default_rng(4).random(2)
    np.testing.assert_allclose(shifted, np.mod(np.array(expected) + shift, 1.0), atol=1e-15)
