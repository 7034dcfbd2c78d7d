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
   checked by IK (and by ``face.contains`` on a non-convex face, whose boundary no edge of the
   answer may cross; optionally by a collision test);
   the vertices of each failing point's edge move ``SHRINK`` of the way towards the mean of the
   passing points (inside the polygon), and the hull of the moved vertices (inside the old
   polygon) is checked again, until every checked point passes or ``ROUNDS`` rounds are spent
   (then the answer is empty).

The checks run fast by default: each checked point's IK gets one more start, the workspace
sample whose pad is nearest its target (a k-d tree over the samples of stage 1), and a start that
stops progressing stops (``ik``'s ``extra`` and ``stall``). ``fast=False`` is the reference path
(``ik``'s plain starts, every start run to its end); ``test_hand_reach`` holds that both give the
same polygon within a small share of the face.

So every vertex and every checked edge point of the answer is reachable; points strictly inside
are not checked (a workspace may have holes). On the bundled hands' answers in ``test_hand_reach``
(four faces) every one of 60 random interior points a face is reached, and the test holds that.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from formclosure_core.geometry.faces import signed_area
from formclosure_core.hand import ik

SAMPLES = 20000
BAND = 0.01
MAX_BAND = 0.08
EDGE_POINTS = 3
SHRINK = 0.15
ROUNDS = 25
STALL = 12  # the fast path: a start whose residual stalls this many IK steps stops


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


def reachable_polygon(finger, to_base, face, radius, q_current, accept=None, fast=True,
                      stop=None):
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
    accept : callable, optional
        ``accept(targets (T, 3) base frame, extra (T, j) or None, stall int) -> (T,) bool``
        replaces the IK test of the checked points (``HandModel`` passes one that also wants the
        finger's links out of the object); ``extra`` and ``stall`` are ``ik``'s options.
    fast : bool
        The nearest sample's start and the stall stop (the module docstring); False: the
        reference path.
    stop : callable, optional
        ``stop() -> bool``, asked before each refinement round: True ends the work and the
        answer is None (unfinished; a caller's deadline).

    """
    from_base = np.linalg.inv(to_base)
    grid, in_base, tree = _workspace(finger) if fast else (joint_grid(finger), None, None)
    if in_base is None:
        in_base = finger.pads(grid)
    pads = in_base @ from_base[:3, :3].T + from_base[:3, 3]
    height = (pads - face.origin) @ face.normal - radius
    for band in _bands(finger.length):
        near = np.abs(height) <= band
        if near.sum() >= 3:
            break
    lam = face.lam(pads[near])
    polygon = _clip(_hull(lam), face.G, face.h)
    check = _checker(finger, q_current, accept, (grid, tree) if fast else None)
    for _ in range(ROUNDS):
        if len(polygon) < 3:
            return EMPTY
        if stop is not None and stop():
            return None
        failing, anchor = _failing_edges(finger, to_base, face, radius, polygon, check)
        if not failing.any():
            return Reach(polygon, min(1.0, signed_area(polygon) / face.area))
        polygon = _shrink(polygon, failing, anchor)
    return EMPTY


def _workspace(finger):
    """Return the finger's joint grid, its pads (base frame) and their k-d tree, computed once
    per finger (they depend on it alone: the fast path's reaches on many faces share them)."""
    cached = finger.__dict__.get('_workspace')
    if cached is None:
        from scipy.spatial import cKDTree
        grid = joint_grid(finger)
        pads = finger.pads(grid)
        for array in (grid, pads):
            array.setflags(write=False)
        cached = (grid, pads, cKDTree(pads))
        object.__setattr__(finger, '_workspace', cached)  # a frozen dataclass: its own cache
    return cached


def _checker(finger, q_current, accept, samples):
    """Return ``check(targets (T, 3) base frame) -> (T,) bool``: IK (or ``accept``) per target."""
    if samples is not None:
        grid, tree = samples
    reached = ik.REACHED * finger.length

    def check(targets):
        extra = None if samples is None else grid[tree.query(targets)[1]]
        stall = 0 if samples is None else STALL
        if accept is not None:
            return np.asarray(accept(targets, extra, stall), bool)
        _, residual = ik.solve_many(finger, targets, q_current, extra=extra, stall=stall)
        return residual <= reached
    return check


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


def _failing_edges(finger, to_base, face, radius, polygon, check):
    """Return per polygon vertex whether it must move, and where to (the passing points' mean)."""
    points, owners = _check_points(polygon)
    centres = face.point(points) + radius * face.normal
    passed = check(centres @ to_base[:3, :3].T + to_base[:3, 3])
    bad = ~passed | ~face.contains(points, margin=-1e-9 * finger.length)
    move = np.zeros(len(polygon), bool)
    if not face.is_convex:  # an edge may cross a notch or hole between its checked points
        move |= _crossing_edges(polygon, face.edges_2d, 1e-9 * finger.length)
    for owner, is_vertex, failed in zip(owners, np.arange(len(points)) < len(polygon), bad):
        if failed:
            move[owner] = True
            if not is_vertex:
                move[(owner + 1) % len(polygon)] = True
    anchor = points[~bad].mean(axis=0) if (~bad).any() else polygon.mean(axis=0)
    return move, anchor


def _crossing_edges(polygon, boundary, slack):
    """Return per vertex whether an edge from it crosses a boundary edge (start, end) (E, 2, 2)."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    c, d = boundary[:, 0], boundary[:, 1]

    def side(p, q, r):  # (q - p) x (r - p); rows: polygon edges, columns: boundary edges
        return ((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    ab_c = side(a[:, None], b[:, None], c[None])
    ab_d = side(a[:, None], b[:, None], d[None])
    cd_a = side(c[None], d[None], a[:, None])
    cd_b = side(c[None], d[None], b[:, None])
    tol = slack * np.maximum(1.0, np.abs(polygon).max())
    crossing = ((ab_c * ab_d < -tol ** 2) & (cd_a * cd_b < -tol ** 2)).any(axis=1)
    return crossing | np.roll(crossing, 1)   # both ends of a crossing edge


def _shrink(polygon, move, anchor):
    moved = np.where(move[:, None], polygon + SHRINK * (anchor - polygon), polygon)
    return _hull(moved)
