"""
Grasp quality measures: the Ferrari-Canny epsilon, a convex-hull closure test, the paper's index u.

Data forms: W is a (6, N) float wrench matrix as in ``wrench`` (columns are the primitive wrenches
of unit-length pyramid edges, w = (f, (p - c) x f / L), dimensionless). Positions and centres are
(n, 3) / (3,) float in the object frame, mesh units.

The hull-based functions use Qhull through ``scipy.spatial.ConvexHull``. Qhull reports each facet
as ``normal . x + offset <= 0`` for points inside, with a unit outward normal, so ``-offset`` is
the signed distance from the origin to the facet's plane (positive when the origin is on the
inner side). Flat or degenerate hulls make Qhull raise ``QhullError``; here that means "no
full-dimensional hull", i.e. not form-closure, and never escapes these functions.
"""

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from formclosure_core.closure.wrench import checked_wrench_matrix
from formclosure_core.tolerances import DEFAULT_TOLERANCES

WRENCH_DIM = 6
# Rounding allowed in Qhull's plane equations when re-checking them (relative to max |W|).
SUPPORT_SLACK = 1e-12
# Epsilon's constraint generation (``_inscribed_radius``) starts from every SUBSET_STRIDE-th
# wrench and the SUBSET_ALONG_TWIST share of them farthest along a weak twist when one is given
# (every SUBSET_STRIDE_ALONE-th otherwise), and leaves it to the whole hull after SUBSET_ROUNDS
# planes (on the benchmark's answers: at most 4 were needed). Measured on those 243 answers
# (total epsilon time, interleaved): share 0.3 and stride 4 took 131-133 ms, 1/3 and 3 155-161
# ms, 1/4 and 4 155 ms, strides 5 and 6 163-180 ms; the whole hull 363-399 ms.
SUBSET_STRIDE = 4
SUBSET_ALONG_TWIST = 0.3
SUBSET_STRIDE_ALONE = 2
SUBSET_ROUNDS = 8


def _facet_distances(W):
    """
    Return the signed distances from the origin to the hull's facet planes, or None.

    Parameters
    ----------
    W : (6, N) float

    Returns
    -------
    (F,) float or None
        ``-offset`` per facet (positive: origin on the inner side of that facet). None when the
        hull is not full-dimensional (fewer than 7 columns, or Qhull reports a flat or
        degenerate input).

    """
    if W.shape[1] <= WRENCH_DIM:
        return None
    planes = _hull_planes(W.T)
    return None if planes is None else -planes[:, -1]


def _hull_planes(points):
    """
    Return the facet planes (F, 7) of the hull of ``points`` (P, 6), or None when it is flat.

    Qhull without facet merging ('Q0') first, kept only when every plane re-checks
    (``planes_support``); after precision trouble there, Qhull's default options decide.
    """
    try:
        equations = ConvexHull(points, qhull_options='Q0').equations
        if planes_support(points, equations):
            return equations
    except QhullError:
        pass
    try:
        return ConvexHull(points).equations
    except QhullError:
        return None


def planes_support(points, equations):
    """
    Return whether every plane ``n . x + offset = 0`` has all points on its inner side.

    Then each is a supporting plane of the hull and the smallest origin distance among planes that
    cover the boundary is exactly the inscribed radius, merged facets or not. Qhull without
    merging ('Q0') is 2-3x faster here (measured: 4.3-6.0 ms -> 1.5-1.8 ms for 32 wrenches;
    epsilon equal to 1.6e-16) but may leave a plane that cuts off a point; such a hull is not
    used.
    """
    slack = SUPPORT_SLACK * max(1.0, float(np.max(np.abs(points))))
    return bool(np.max(points @ equations[:, :-1].T + equations[:, -1]) <= slack)


def _first_subset(points, twist):
    """
    Return the columns the constraint generation starts from, (P,) bool.

    Every ``SUBSET_STRIDE``-th point, and the ``SUBSET_ALONG_TWIST`` share with the largest
    ``twist . w``: a weak twist of the grasp (e.g. the margin LP's dual, along which every
    wrench is small) points roughly at the nearest facet, whose vertices are then among them.
    Without a twist, every ``SUBSET_STRIDE_ALONE``-th point.
    """
    chosen = np.zeros(len(points), dtype=bool)
    if twist is None:
        chosen[::SUBSET_STRIDE_ALONE] = True
        return chosen
    chosen[::SUBSET_STRIDE] = True
    chosen[np.argsort(-(points @ twist))[:int(SUBSET_ALONG_TWIST * len(points))]] = True
    return chosen


def _inscribed_radius(W, twist=None):
    """
    Return the smallest origin distance of the hull's facet planes from hulls of subsets, or None.

    Constraint generation, exact: for a subset S of the columns, hull(S) lies inside hull(W), so
    the nearest facet plane of hull(S) (distance e, unit normal d) gives epsilon(W) >= e; if no
    column lies beyond that plane (d . w <= e for all w), it supports hull(W) too and
    epsilon(W) <= e, so epsilon(W) = e. Otherwise the columns beyond it are added to hull(S)
    (Qhull's incremental mode: no hull is built twice) and its new nearest plane decides. Qhull's
    time goes with the number of facets, and a hull of half the wrenches has about a fifth of
    them.

    Parameters
    ----------
    W : (6, N) float
    twist : (6,) float, optional
        A weak twist of the grasp (``_first_subset``); it only decides where to start.

    Returns
    -------
    float or None
        e (negative when the origin is outside the hull). None when the first subset has at
        most 6 points, Qhull reports precision trouble or a plane that cuts off a point
        (``planes_support``), or after ``SUBSET_ROUNDS`` planes: the whole hull decides then.

    """
    points = W.T
    slack = SUPPORT_SLACK * max(1.0, float(np.max(np.abs(points))))
    chosen = _first_subset(points, twist)
    if np.count_nonzero(chosen) <= WRENCH_DIM:
        return None
    try:
        hull = ConvexHull(points[chosen], qhull_options='Q0', incremental=True)
    except QhullError:
        return None
    try:
        for _ in range(SUBSET_ROUNDS):
            planes = hull.equations
            if not planes_support(points[chosen], planes):
                return None
            nearest = planes[np.argmax(planes[:, -1])]  # the largest offset: the nearest plane
            beyond = points @ nearest[:-1] + nearest[-1] > slack
            if not np.any(beyond):
                return float(-nearest[-1])
            hull.add_points(points[beyond & ~chosen])
            chosen |= beyond
    except QhullError:
        return None
    finally:
        hull.close()
    return None


def epsilon_quality(W, twist=None):
    """
    Return the Ferrari-Canny L1 epsilon quality of a grasp.

    The L1 variant: the radius of the largest origin-centred ball inside the convex hull of the
    primitive wrenches themselves (W's columns: unit-length pyramid edges, torque divided by L),
    i.e. the wrenches resistible when the contact force magnitudes sum to at most 1. It is the
    smallest distance from the origin to a facet plane of that hull, found from hulls of subsets
    of the wrenches where that is certain (``_inscribed_radius``), else from the whole hull
    (``_facet_distances``, the plain path); the two agree to rounding.

    Parameters
    ----------
    W : (6, N) float
        Wrench matrix (dimensionless).
    twist : (6,) float, optional
        A twist along which the grasp is weak, e.g. the margin LP's dual
        (``lp.ClosureVerdict.dual``): it makes the subsets smaller, never the answer
        different.

    Returns
    -------
    float
        Epsilon, dimensionless (force per unit total force; torque per unit total force and L).
        0.0 when the origin is not strictly inside the hull (not form-closure), including flat
        hulls, coincident contacts and fewer than 7 columns; never raises for those.

    Raises
    ------
    ValueError
        When W is not a finite (6, N) array.

    Examples
    --------
    >>> import numpy as np
    >>> round(epsilon_quality(np.hstack([np.eye(6), -np.eye(6)])) * 6 ** 0.5, 12)
    1.0

    """
    W = checked_wrench_matrix(W)
    if twist is not None:
        twist = np.asarray(twist, dtype=float).reshape(WRENCH_DIM)
    radius = _inscribed_radius(W, twist) if W.shape[1] > WRENCH_DIM else None
    if radius is None:
        distances = _facet_distances(W)
        if distances is None:
            return 0.0
        radius = np.min(distances)
    return float(max(0.0, radius))


def hull_closure(W, tol=DEFAULT_TOLERANCES):
    """
    Decide form-closure by the convex hull of the primitive wrenches.

    Form-closure iff the origin is strictly inside the hull: every facet plane lies farther than
    ``tol.hull_margin`` from the origin on its outer side (every Qhull offset < -margin). The
    per-grasp baseline for the batched and LP tests.

    Parameters
    ----------
    W : (6, N) float
        Wrench matrix (dimensionless).
    tol : Tolerances
        ``hull_margin``, a distance in wrench space.

    Returns
    -------
    bool
        False also when the hull is flat or degenerate (Qhull error) or N < 7.

    Examples
    --------
    >>> import numpy as np
    >>> hull_closure(np.hstack([np.eye(6), -np.ones((6, 1))])), hull_closure(np.eye(6))
    (True, False)

    """
    distances = _facet_distances(checked_wrench_matrix(W))
    return bool(distances is not None and np.all(distances > tol.hull_margin))


def centroid_index(positions, center):
    """
    Return the paper's performance index u (its section 3.4.1).

    u is the squared distance between the centroid of the contact points and the centre of mass;
    smaller is better (the contacts are centred about the centre of mass).

    Parameters
    ----------
    positions : (n, 3) float
        Contact points, object frame, mesh units; n >= 1.
    center : (3,) float
        Centre of mass, object frame, mesh units.

    Returns
    -------
    float
        u, in mesh units squared.

    Examples
    --------
    >>> centroid_index([[1.0, 0.0, 0.0], [-1.0, 2.0, 0.0]], [0.0, 0.0, 0.0])
    1.0

    """
    p = np.asarray(positions, dtype=float)
    c = np.asarray(center, dtype=float)
    if p.ndim != 2 or p.shape[0] == 0 or p.shape[1] != 3 or c.shape != (3,):
        raise ValueError('positions must be (n, 3) with n >= 1 and center (3,)')
    offset = p.mean(axis=0) - c
    return float(offset @ offset)


def com_projection_index(positions, projections):
    """
    Return the objective of the paper's section 4 for the free fingers.

    Sum over the free fingers of the squared distance between each finger's contact point and
    the projection of the centre of mass onto that finger's face plane: the paper's
    ``u = (lambda1 - 2)^2 + (lambda2 - 2)^2`` for one finger on a 4 x 4 face whose centre-of-mass
    projection is at (2, 2) in face coordinates, summed over fingers. 0 when every free finger
    sits at its projection (the paper's starting point).

    Parameters
    ----------
    positions : (k, 3) float
        Free fingers' contact points, object frame, mesh units.
    projections : (k, 3) float
        For each finger, the centre of mass projected onto its face's plane (same frame, units).

    Returns
    -------
    float
        Mesh units squared; 0.0 for k = 0.

    Examples
    --------
    >>> com_projection_index([[0.0, 1.0, 2.0]], [[0.0, 2.0, 2.0]])
    1.0

    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    q = np.asarray(projections, dtype=float).reshape(-1, 3)
    if p.shape != q.shape:
        raise ValueError('positions and projections must both be (k, 3)')
    return float(np.sum((p - q) ** 2))
