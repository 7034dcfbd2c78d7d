"""
Quasi-random points inside a planar face polygon, in its (lambda1, lambda2) frame (mesh units).

A shifted 2-D Halton sequence over the face's bounding box, kept where it falls inside the
polygon (``PlanarFace.contains``, inset from the edges), for the synthesis methods' candidates.
"""

import numpy as np

# Candidate points keep this fraction of sqrt(face area) away from the face's edges, so that a
# fingertip is not placed on an edge (where the face normal is undefined).
INSET_FRACTION = 0.02
# Rejection sampling in a face's bounding box: draws per round are count * (box area / face
# area, at most MAX_BOX_RATIO) * OVERSAMPLE + MIN_DRAW, for at most SAMPLE_ROUNDS rounds.
SAMPLE_ROUNDS = 8
OVERSAMPLE = 1.5
MAX_BOX_RATIO = 1e4
MIN_DRAW = 8
# Unshifted Halton blocks kept between requests (a memory bound, not a tolerance): at most
# HALTON_CACHE_BLOCKS blocks of at most HALTON_CACHE_POINTS points each (16 bytes a point).
HALTON_CACHE_POINTS = 1 << 14
HALTON_CACHE_BLOCKS = 256
_HALTON_CACHE = {}


def halton(count, rng, start=1):
    """
    Return ``count`` points of the 2-D Halton sequence (bases 2 and 3), randomly shifted mod 1.

    Hand-written (a radical inverse, as in the textbooks) because ``scipy.stats.qmc`` costs about a
    second to import, more than a typical time budget; the random shift (Cranley-Patterson
    rotation, seeded by ``rng``) plays the role of scrambling.

    Returns
    -------
    (count, 2) float
        In [0, 1)^2.

    Examples
    --------
    >>> class NoShift:
    ...     def random(self, n):
    ...         return np.zeros(n)
    >>> halton(3, NoShift()).tolist()
    [[0.5, 0.3333333333333333], [0.25, 0.6666666666666666], [0.75, 0.1111111111111111]]

    """
    return np.mod(_radical_inverse(count, start) + rng.random(2), 1.0)


def _radical_inverse(count, start):
    """
    Return points ``start .. start + count - 1`` of the unshifted Halton sequence, (count, 2).

    Blocks of at most ``HALTON_CACHE_POINTS`` points are kept (read-only) in ``_HALTON_CACHE``:
    they depend on nothing but (count, start), and every request draws the same few.
    """
    key = (int(count), int(start))
    points = _HALTON_CACHE.get(key)
    if points is not None:
        return points
    index = np.arange(start, start + count)
    points = np.zeros((count, 2))
    for axis, base in enumerate((2, 3)):
        n, scale = index.copy(), 1.0
        while np.any(n > 0):
            scale /= base
            points[:, axis] += scale * (n % base)
            n //= base
    points.setflags(write=False)
    if count <= HALTON_CACHE_POINTS and len(_HALTON_CACHE) < HALTON_CACHE_BLOCKS:
        _HALTON_CACHE[key] = points
    return points


def face_samples(face, count, rng, inset_fraction=INSET_FRACTION):
    """
    Return up to ``count`` quasi-random points inside a face polygon, in its lam frame.

    Parameters
    ----------
    face : PlanarFace
    count : int
    rng : numpy.random.Generator
        Seeds the shift of the Halton sequence.
    inset_fraction : float
        Points keep ``inset_fraction * sqrt(face.area)`` from the edges (0 when that leaves none).

    Returns
    -------
    (n, 2) float
        n <= count points (mesh units, face frame), at least the clipped centroid.

    """
    outer = np.asarray(face.loops_2d[0], dtype=float)
    low, high = outer.min(axis=0), outer.max(axis=0)
    tiny = np.finfo(float).tiny
    box = float(np.prod(np.maximum(high - low, tiny)))
    ratio = min(box / max(face.area, tiny), MAX_BOX_RATIO)
    draw = int(np.ceil(count * ratio * OVERSAMPLE)) + MIN_DRAW
    for inset in (inset_fraction * np.sqrt(face.area), 0.0):
        found = []
        for round_ in range(SAMPLE_ROUNDS):
            points = low + (high - low) * halton(draw, rng, 1 + round_ * draw)
            found.append(points[face.contains(points, inset)])
            if sum(len(f) for f in found) >= count:
                break
        points = np.concatenate(found)[:count]
        if len(points):
            return points
    return face.clip(face.lam(face.centroid))[None, :]
