"""
The part of a planar face that a finger's pad sphere can touch: a convex under-approximation.

A contact p on a face (outward normal n) is reachable when IK puts the pad centre at p + r n
(``ik.REACHED``). Three stages:

1. Workspace samples: forward kinematics over a grid of the finger's joint ranges (about
   ``SAMPLES`` postures, vectorized); the pad centres within a band of the offset plane
   {x : (x - origin) . n = r} (``BAND`` * finger length, widened up to ``MAX_BAND`` when too few
   fall in it) are projected to face coordinates.
2. Their convex hull, clipped to the face's convex hull (``G lam <= h``).
3. Refinement: the polygon's vertices and points along its edges (``EDGE_POINTS`` an edge) are
   checked by IK (and by ``face.contains`` on a non-convex face); the vertices of each failing
   point's edge move ``SHRINK`` of the way towards the polygon's centroid, and the hull of the
   moved vertices (inside the old polygon) is checked again, until every checked point passes or
   ``ROUNDS`` rounds are spent (then the answer is empty).

So every vertex and every checked edge point of the answer is reachable; points strictly inside
are not checked (a workspace may have holes), and ``test_hand_reach`` measures the rate on random
interior points of the bundled hands' answers.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from formclosure_core.hand import ik

SAMPLES = 20000
BAND = 0.01
MAX_BAND = 0.08
EDGE_POINTS = 3
SHRINK = 0.15
ROUNDS = 25


@dataclass(frozen=True)
class Reach:
    """``polygon_lam`` (q, 2) counter-clockwise lam, or (0, 2); ``fraction`` of the face's area."""

    polygon_lam: np.ndarray
    fraction: float


EMPTY = Reach(np.zeros((0, 2)), 0.0)


def joint_grid(finger, samples=SAMPLES):
    """Return a grid of postures over the finger's joint ranges, (<= samples, j)."""
    j = len(finger.joint_names)
    per_axis = max(2, int(np.floor(samples ** (1.0 / j))))
    axes = [np.linspace(lo, hi, per_axis) for lo, hi in zip(finger.lower, finger.upper)]
    return np.stack(np.meshgrid(*axes, indexing='ij'), -1).reshape(-1, j)


def reachable_polygon(finger, to_base, face, radius, q_current):
    """
    Return the ``Reach`` of a finger on a face (see the module docstring).

    Parameters
    ----------
    finger : Finger
    to_base : (4, 4) float
        Maps object-frame points into the hand's base frame (the inverse of base_pose).
    face : PlanarFace
        Object frame.
    radius : float
        The pad sphere's radius, mesh units.
    q_current : (j,) float
        The finger's current joints (IK's first start).

    """
    from_base = np.linalg.inv(to_base)
    pads = finger.pads(joint_grid(finger)) @ from_base[:3, :3].T + from_base[:3, 3]
    height = (pads - face.origin) @ face.normal - radius
    for band in _bands(finger.length):
        near = np.abs(height) <= band
        if near.sum() >= 3:
            break
    lam = face.lam(pads[near])
    polygon = _clip(_hull(lam), face.G, face.h)
    for _ in range(ROUNDS):
        if len(polygon) < 3:
            return EMPTY
        failing = _failing_edges(finger, to_base, face, radius, q_current, polygon)
        if not failing.any():
            return Reach(polygon, min(1.0, _area(polygon) / face.area))
        polygon = _shrink(polygon, failing)
    return EMPTY


def _bands(length):
    band = BAND * length
    while band < MAX_BAND * length:
        yield band
        band *= 2
    yield MAX_BAND * length


def _hull(points):
    """Return the counter-clockwise convex hull of 2-D points, (q, 2) (q < 3: degenerate)."""
    if len(points) < 3:
        return np.zeros((0, 2))
    try:
        hull = ConvexHull(points)
    except QhullError:  # collinear or coincident samples
        return np.zeros((0, 2))
    return points[hull.vertices]  # Qhull lists 2-D hull vertices counter-clockwise


def _clip(polygon, normals, offsets):
    """Clip a convex polygon to {lam : normals @ lam <= offsets} (Sutherland-Hodgman)."""
    for g, h in zip(normals, offsets):
        if len(polygon) == 0:
            break
        value = polygon @ g - h
        kept = []
        for i in range(len(polygon)):
            a, b, va, vb = polygon[i - 1], polygon[i], value[i - 1], value[i]
            if (va <= 0) != (vb <= 0):
                kept.append(a + (b - a) * (va / (va - vb)))
            if vb <= 0:
                kept.append(b)
        polygon = np.array(kept).reshape(-1, 2)
    return _hull(polygon) if len(polygon) >= 3 else np.zeros((0, 2))


def _check_points(polygon):
    """Return the points checked by IK (vertices, then EDGE_POINTS an edge) and their edges."""
    following = np.roll(polygon, -1, axis=0)
    t = np.arange(1, EDGE_POINTS + 1) / (EDGE_POINTS + 1)
    along = polygon[:, None, :] + t[None, :, None] * (following - polygon)[:, None, :]
    edges = np.arange(len(polygon))
    points = np.concatenate([polygon, along.reshape(-1, 2)])
    # a vertex belongs to the edges on both sides of it; an edge point to its own edge
    owners = np.concatenate([edges, np.repeat(edges, EDGE_POINTS)])
    return points, owners


def _failing_edges(finger, to_base, face, radius, q_current, polygon):
    """Return, per polygon vertex, whether it must move (a checked point near it failed)."""
    points, owners = _check_points(polygon)
    centres = face.point(points) + radius * face.normal
    targets = centres @ to_base[:3, :3].T + to_base[:3, 3]
    _, residual = ik.solve_many(finger, targets, q_current)
    outside = ~face.contains(points, margin=-1e-9 * finger.length)
    bad = (residual > ik.REACHED * finger.length) | outside
    move = np.zeros(len(polygon), bool)
    for owner, is_vertex, failed in zip(owners, np.arange(len(points)) < len(polygon), bad):
        if failed:
            move[owner] = True
            if not is_vertex:
                move[(owner + 1) % len(polygon)] = True
    return move


def _shrink(polygon, move):
    centre = polygon.mean(axis=0)
    moved = np.where(move[:, None], polygon + SHRINK * (centre - polygon), polygon)
    return _hull(moved)


def _area(polygon):
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
