"""
Certified independent contact regions: how far each contact may slip on its face.

A grasp's contacts i = 1..n sit on planar faces; contact i at face coordinates ``lam_i`` (its
face's ``(lambda1, lambda2)`` frame, mesh units) pushes along fixed unit pyramid edges s_ij, so
its primitive wrenches ``w_ij(lam_i) = (s_ij, (p_i(lam_i) - c) x s_ij / L)`` (``wrench``) are
affine in ``lam_i``, with the force part constant. A *region* R_i is a convex polygon on contact
i's face containing it; the regions are *independent* when every grasp with each contact
anywhere in its own region is form-closure, whatever the others do.

Two certificates, both proofs; the facet one always contains the ball one.

**Wrench-hull facets** (``FACETS``; in the manner of Roa and Suarez, "Computation of independent
contact regions for grasping 3-D objects", IEEE T-RO 25(4), 2009, but with the hyperplanes
through the origin and a floor delta). Let P be the convex hull of the primitive wrenches, with
the origin strictly inside, facets k with unit outward normals a_k and offsets b_k > 0
(``a_k . w <= b_k`` on P), and V its vertices. The normal cone of a vertex v of P is
``N_v = cone{a_k : v in facet k}``, and the N_v cover R^6 (every direction d has a maximizer v
of ``d . w`` over P, and then d is in N_v). Now move every contact; call the moved wrenches w'.
If ``a_k . w'_v >= delta`` for every facet k and every vertex v of it, then for any unit d, with
v such that ``d = sum_k beta_k a_k`` (beta >= 0, k over v's facets),
``max_w' d . w' >= d . w'_v = sum_k beta_k a_k . w'_v >= delta sum_k beta_k >= delta``
(``sum beta_k >= |d| = 1`` since every ``|a_k| = 1``). So the moved wrenches contain the ball
of radius delta about the origin: the grasp is form-closure with epsilon >= delta. Each condition
names one vertex, i.e. one contact, and is linear in that contact's ``lam``: contact i's region is
a polygon inside the intersection of its half-planes ``a_k . w_ij(lam) >= delta`` (over the
vertices w_ij of P and their facets; ``inscribed_polygon``, within 0.12 % of the exact
intersection's slip radius), cut by its face's convex hull and, on a non-convex face, by the
lines of the face edges that cross it (``_inside_face``), so that it lies in the face. A contact
with no vertex of P gets its whole face (convex part): its wrenches only add to a hull that
already holds the ball. The current grasp is inside every region with slack ``b_k - delta``.

The facet list is Qhull's (``scipy.spatial.ConvexHull``); the proof takes it as the whole
boundary of P, which ``supporting_facets`` checks before use: every plane has every wrench on
its inner side, every facet's vertices lie on its plane, every ridge (5 of a simplex facet's 6
vertices) is shared by exactly two facets, i.e. the simplices close up around the origin, so their
cones from the origin cover R^6. When Qhull reports precision trouble, the hull of the wrenches
joggled by at most ``shift`` each (a fixed seed) is used instead: if every moved wrench w'_v
satisfies ``a_k . (w'_v + e_v) >= delta + shift`` with the joggle e_v of vertex v
(``|e_v| <= shift``), the joggled moved wrenches hold the ball of radius ``delta + shift``, so the
moved wrenches themselves hold the ball of radius delta. When that fails too, the ball
certificate is used, with a radius proved from the reference LP's weights (``lp_ball_radius``)
instead of Qhull's epsilon.

**Wrench-space ball** (``BALL``, the bound the issue asks for at least): if the hull contains the
ball of radius epsilon, a grasp whose every wrench moved by less than ``epsilon - delta`` contains
the ball of radius delta. Moving a contact by d on its face moves each of its wrenches by
``|d x s| / L <= |d| / L`` (unit edges). So the disk of radius ``(epsilon - delta) L`` about each
contact, clipped to the face, is a region. Since ``a_k . w_v >= b_k >= epsilon`` for every
vertex, the disk satisfies every facet condition too: the facet region contains it.

delta, the certified epsilon, is ``CERTIFIED_SHARE`` of the grasp's epsilon, raised where needed
to the *reference floor*: a grasp whose hull holds the ball of radius delta has the LP margin
(``lp``) ``t* >= delta / (N max_j |w_j| (1 + delta))`` (write ``-delta w_j / |w_j|`` as a
convex combination of the columns, add ``delta / |w_j|`` of column j, sum over j), so with
``delta >= 2 tol.closure_margin N max|w| (1 + delta)`` every grasp in the regions also passes the
reference test. Where the floor reaches epsilon itself the regions are the contacts alone
(``POINT``).
"""

from dataclasses import dataclass
from functools import lru_cache
from typing import Tuple

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from formclosure_core.closure.quality import SUPPORT_SLACK, WRENCH_DIM
from formclosure_core.closure.wrench import checked_wrench_matrix
from formclosure_core.geometry.vectors import cross, cyclic, dot, norm
from formclosure_core.tolerances import DEFAULT_TOLERANCES

FACETS = 'wrench_hull_facets'
BALL = 'wrench_ball'
POINT = 'contact_points'
# no regions asked for (``Problem.contact_regions`` False): each region is its contact, and
# neither epsilon share nor ball radius is computed
NOT_COMPUTED = 'not_computed'
# delta = CERTIFIED_SHARE * epsilon (unless the reference floor is larger): every grasp in the
# regions keeps at least this share of the answer's epsilon. Smaller shares give larger regions
# (the half-planes move out by (b_k - delta)); a quarter keeps three quarters of the ball bound.
CERTIFIED_SHARE = 0.25
# Joggle of the wrenches (relative to their largest coordinate) when Qhull cannot build their
# hull without merging facets (``supporting_facets``).
JOGGLE = 1e-9
# Polygon vertices may violate a half-plane by this much (relative to L) and count as inside.
CLIP_SLACK = 1e-12
# Rays of the polygon inscribed in a contact's half-planes (``inscribed_polygon``).
RAY_DIRECTIONS = 64
# The exact intersection's dual hull is built from this many nearest half-planes first
# (``intersect_half_planes``); the rest are checked against its corners.
NEAREST_PLANES = 48


@dataclass(frozen=True)
class ContactRegions:
    """
    Independent contact regions of a form-closure grasp.

    Attributes
    ----------
    certificate : str
        ``FACETS``, ``BALL`` or ``POINT`` (see the module docstring); ``NOT_COMPUTED`` when
        the request turned the regions off.
    epsilon : float
        The grasp's epsilon (dimensionless, torque divided by L): the hull's nearest facet.
    certified_epsilon : float
        delta: every grasp with each contact in its region has at least this epsilon.
    ball_radius : float
        The ball bound's slip radius ``(epsilon - delta) L``, mesh units (before clipping to the
        faces).
    polygons : tuple of (q, 2) float
        Per contact, its region in its face's (lambda1, lambda2) frame, counter-clockwise seen
        from outside the object (the frame is right-handed with the outward normal), mesh units.
        One vertex (the contact) for ``POINT`` and ``NOT_COMPUTED``.
    slip_radii : (n,) float
        Per contact, the radius of the largest disk about it inside its region (hence inside its
        face), mesh units.

    """

    certificate: str
    epsilon: float
    certified_epsilon: float
    ball_radius: float
    polygons: Tuple[np.ndarray, ...]
    slip_radii: np.ndarray


def contact_regions(W, m, faces, lams, length, tol=DEFAULT_TOLERANCES, alpha=None):
    """
    Return certified independent contact regions of a form-closure grasp.

    Parameters
    ----------
    W : (6, N) float
        The grasp's wrench matrix (``wrench``): contact i's columns one after another (with m
        columns a contact, column ``i*m + j`` is contact i's edge j).
    m : int or (n,) int
        Pyramid edges per contact, or each contact's number of columns, one contact's after
        another (``contact_model.column_counts``: a soft contact has 2m, a frictionless one 1).
        The certificate holds for any contact model whose columns are ``(s, ((p - c) x s +
        tau) / L)`` with unit forces s and torques tau that do not move with the contact (a soft
        contact's torsion about its normal): moving the contact changes ``a_k . w`` by the same
        ``x @ axes[:2] . (s x tau_k) / L`` and each wrench by at most ``|x| / L``.
    faces : sequence of PlanarFace
        Contact i's face (its frame ``axes``, polygon and convex hull ``G``, ``h``).
    lams : (n, 2) float
        Contact i's position in its face frame, mesh units (the projection of the contact point
        onto the face plane).
    length : float
        L, the characteristic length that divides the torques, mesh units.
    tol : Tolerances
    alpha : (N,) float, optional
        Strictly positive weights with ``W alpha ~ 0`` (the reference LP's), for the ball bound
        when Qhull's facets fail their checks (``lp_ball_radius``).

    Returns
    -------
    ContactRegions
        ``FACETS`` regions from a checked hull; else ``BALL`` regions from ``lp_ball_radius``;
        ``POINT`` regions when neither leaves room above the reference floor.

    Raises
    ------
    ValueError
        ``m`` does not give W's columns to the contacts (``check_layout``).

    """
    W = checked_wrench_matrix(W)
    lams = np.asarray(lams, dtype=float).reshape(-1, 2)
    check_layout(m, W.shape[1], len(faces), len(lams))
    hull = supporting_facets(W.T)
    slack = CLIP_SLACK * float(length)
    if hull is not None:
        equations, simplices, used, shift = hull
        epsilon = float(np.min(-equations[:, -1])) - shift  # of W itself, joggled or not
        delta = max(CERTIFIED_SHARE * epsilon, reference_floor(W, tol))
        if not delta < epsilon:
            return point_regions(lams, max(epsilon, 0.0))
        duals = facet_dual_points(W, used.T, m, faces, equations, simplices, length,
                                  delta + shift)
        polygons = _regions(faces, lams, duals, slack)
        certificate = FACETS
    else:
        epsilon = lp_ball_radius(W, alpha)
        delta = max(CERTIFIED_SHARE * epsilon, reference_floor(W, tol))
        if not delta < epsilon:
            return point_regions(lams, max(epsilon, 0.0))
        radius = (epsilon - delta) * float(length)
        A, b = disk_half_planes(radius)
        polygons = _regions(faces, lams, [A / b[:, None]] * len(faces), slack)
        certificate = BALL
    radii = np.array([slip_radius(p - lam) for p, lam in zip(polygons, lams)])
    return ContactRegions(certificate, epsilon, delta, (epsilon - delta) * float(length),
                          polygons, radii)


def lp_ball_radius(W, alpha):
    """
    Return a radius r such that the hull of W's columns surely holds the ball of radius r about 0.

    From weights ``alpha > 0`` with ``sum(alpha) = 1`` and a residual ``rho = W alpha`` (the
    reference LP's, re-checked here): leaving out column k, ``(rho - alpha_k w_k) / (1 -
    alpha_k)`` is in the hull, and so, with ``c = t / (1 - t)`` (t = min alpha), are points
    within ``eta = |rho| / (1 - max alpha)`` of ``c w_k`` and of ``-c w_k`` (the hull holds
    rho and every w_k). Their hull, ``c conv(+-W)``, holds the ball of radius
    ``c min_|d|=1 |W^T d|_inf >= c sigma_6(W) / sqrt(N)``; hence ``r = c sigma_6 / sqrt(N) -
    eta``. No hull is built: it stands where Qhull's facets cannot be trusted, much smaller than
    epsilon but a proof. 0 without usable weights.
    """
    if alpha is None:
        return 0.0
    alpha = np.asarray(alpha, dtype=float)
    total = float(np.sum(alpha))
    if alpha.shape != (W.shape[1],) or not total > 0.0 or not np.min(alpha) > 0.0:
        return 0.0
    alpha = alpha / total
    t, top = float(np.min(alpha)), float(np.max(alpha))
    if top >= 1.0:
        return 0.0
    sigma = float(np.linalg.svd(W, compute_uv=False)[WRENCH_DIM - 1])
    eta = float(np.linalg.norm(W @ alpha)) / (1.0 - top)
    return max(0.0, t / (1.0 - t) * sigma / np.sqrt(W.shape[1]) - eta)


def reference_floor(W, tol=DEFAULT_TOLERANCES):
    """
    Return the smallest delta whose ball guarantees the reference LP a margin of 2 closure_margin.

    ``t* >= delta / (N max|w| (1 + delta))`` (module docstring), solved for
    ``t* = 2 tol.closure_margin`` (dimensionless).
    """
    scale = W.shape[1] * float(np.max(np.linalg.norm(W, axis=0)))
    target = 2.0 * tol.closure_margin * scale
    return target / (1.0 - target) if target < 1.0 else np.inf


def supporting_facets(points):
    """
    Return Qhull's facets of the hull of ``points`` (P, 6), checked, or None.

    Qhull without facet merging ('Q0', triangulated by scipy), kept only when every plane
    supports the points (the test of ``quality.planes_support``), every facet's vertices lie on
    its plane and the facets close up (``ridges_closed``). When Qhull meets precision trouble
    (points on a common facet plane, as symmetric grasps give), the points are joggled by at most
    ``JOGGLE`` of their size in each coordinate (a fixed seed: answers stay reproducible) and
    the joggled hull is used with the same checks; ``contact_regions`` then asks every
    half-plane for ``shift`` more, the most a joggle moves a point (see the module docstring).
    Qhull's merged facets are never used: their triangulation does not close up, so the list
    could not be checked.

    Returns
    -------
    (equations (F, 7), simplices (F, 6) int, used (P, 6), shift float) or None
        ``normal . x + offset <= 0`` inside ``used`` (the points, or the joggled ones), unit
        outward normals; ``shift`` bounds ``|used - points|`` per point (0 without a joggle).
        None for a flat hull, fewer than 7 points, or both tries failing.

    """
    if len(points) <= WRENCH_DIM:
        return None
    size = max(1.0, float(np.max(np.abs(points))))
    slack = SUPPORT_SLACK * size
    for joggle in (0.0, JOGGLE * size):
        used = points if joggle == 0.0 else points + np.random.default_rng(0).uniform(
            -joggle, joggle, size=points.shape)
        try:
            hull = ConvexHull(used, qhull_options='Q0')
        except QhullError:
            continue
        equations, simplices = hull.equations, hull.simplices
        # every point's value on every plane (P, F), once: the support check reads all of them
        # (``quality.planes_support``'s test), the on-plane check the facets' own vertices
        values = used @ equations[:, :-1].T + equations[:, -1]
        on_plane = values[simplices, np.arange(len(simplices))[:, None]]  # (F, 6)
        if np.max(values) <= slack and ridges_closed(simplices) and \
                np.max(np.abs(on_plane)) <= 1e3 * slack:
            return equations, simplices, used, joggle * np.sqrt(WRENCH_DIM)
    return None


def ridges_closed(simplices):
    """
    Return whether every ridge (facet minus one vertex) of ``simplices (F, d)`` is in two facets.

    Each ridge's sorted vertex indices are packed into one integer (base: the largest index + 1;
    at most 256 wrenches of 6 coordinates make 5 digits below 2^41), so one 1-D sort counts them.
    """
    count, d = simplices.shape
    base = int(simplices.max()) + 1
    # the facet's sorted digits d_0 < ... < d_{d-1} as one number, sum_j d_j base^(d-1-j); ridge
    # r (d_r dropped) is sum_{j<r} d_j base^(d-2-j) + sum_{j>r} d_j base^(d-1-j), i.e. with the
    # prefix sums S_r = sum_{j<r} d_j base^(d-1-j): S_r / base (exact: every term has a factor
    # base) + S_d - S_{r+1}; the same keys as packing each ridge's digits, in a few (F, d) steps
    terms = np.sort(simplices, axis=1).astype(np.int64) * base ** np.arange(
        d - 1, -1, -1, dtype=np.int64)
    prefix = np.zeros((count, d + 1), dtype=np.int64)
    np.cumsum(terms, axis=1, out=prefix[:, 1:])
    keys = np.sort((prefix[:, :-1] // base + prefix[:, -1:] - prefix[:, 1:]).reshape(-1))
    # every key twice: sorted, the keys pair up (0 with 1, 2 with 3, ...) and no pair repeats
    # the one before it (the counts of ``numpy.unique`` without its bookkeeping)
    return bool(len(keys) % 2 == 0 and np.all(keys[0::2] == keys[1::2])
                and np.all(keys[2::2] != keys[1:-1:2]))


def facet_half_planes(W, hulled, m, faces, equations, simplices, length, floor):
    """
    Return each contact's half-planes ``A x <= b`` in ``x = lam - lam_i`` (face frame offsets).

    The condition ``a_k . w_v(lam) >= floor`` for every facet k and vertex v of it, with the
    values at x = 0 taken on the hulled points (``hulled``: W, or W joggled) and the slopes on W:
    with ``w_v = (s, (p - c) x s / L)`` and ``p = p_i + x @ axes[:2]``, ``a_k . w_v`` changes by
    ``x @ axes[:2] . (s x tau_k) / L`` (tau_k: a_k's torque part), so
    ``A = -axes[:2] @ (s x tau_k) / L`` and ``b = a_k . hulled_v - floor``.

    Returns
    -------
    list of (A (r, 2), b (r,)) per contact

    """
    facet = np.repeat(np.arange(len(simplices)), simplices.shape[1])
    vertex = simplices.reshape(-1)
    normals = equations[facet, :-1]
    values = np.einsum('rd,dr->r', normals, hulled[:, vertex]) - floor
    turn = cross(W[:3, vertex].T, normals[:, 3:]) / float(length)  # s x tau_k, (r, 3)
    contact = column_contacts(m, W.shape[1])[vertex]
    # all rows at once, grouped by contact in their order (a stable sort), then split
    order = np.argsort(contact, kind='stable')
    axes = np.array([np.asarray(face.axes, dtype=float)[:2] for face in faces])  # (n, 2, 3)
    A = -np.einsum('rk,rjk->rj', turn[order], axes[contact[order]])
    bounds = np.searchsorted(contact[order], np.arange(len(faces) + 1))
    values = values[order]
    return [(A[bounds[i]:bounds[i + 1]], values[bounds[i]:bounds[i + 1]])
            for i in range(len(faces))]


def facet_dual_points(W, hulled, m, faces, equations, simplices, length, floor):
    """
    Return each contact's dual points ``A_r / b_r`` of ``facet_half_planes``' rows, (r_i, 2).

    The same half-planes, by dense products instead of one per row: the values
    ``a_k . hulled_v`` are the (N, F) product of the points and the facet normals, and since
    ``axes_j . (s_v x tau_k) = tau_k . (axes_j x s_v)`` the slopes are the (2N, F) product of
    ``axes_j x s_v / L`` (2 rows a column) with the normals' torque parts. The rows (vertex v,
    facet k of it) are the incidence's nonzero entries ``v F + k`` in ascending order: grouped by
    column, hence by contact, without a sort. ``facet_half_planes`` is the plain path (a test
    compares them); ``inscribed_polygons_of_duals`` takes these.
    """
    count, facets = W.shape[1], len(simplices)
    contact = column_contacts(m, count)
    axes = np.array([np.asarray(face.axes, dtype=float)[:2] for face in faces])  # (n, 2, 3)
    turns = cross(axes[contact], W[:3].T[:, None, :]) / float(length)  # (N, 2, 3) axes_j x s_v
    slopes = turns.reshape(-1, 3) @ equations[:, 3:-1].T  # (2N, F): (axes_j x s_v) . tau_k / L
    values = (hulled.T @ equations[:, :-1].T).reshape(-1)  # (N F,): a_k . hulled_v at v F + k
    incidence = np.zeros((count, facets), dtype=bool)
    incidence[simplices, np.arange(facets)[:, None]] = True
    rows = np.flatnonzero(incidence)  # v F + k, ascending
    b = values.take(rows) - floor
    dual = np.empty((len(rows), 2))
    np.divide(-slopes[0::2].reshape(-1).take(rows), b, out=dual[:, 0])
    np.divide(-slopes[1::2].reshape(-1).take(rows), b, out=dual[:, 1])
    first_columns = np.searchsorted(contact, np.arange(len(faces) + 1))
    bounds = np.searchsorted(rows, first_columns * facets)
    return [dual[bounds[i]:bounds[i + 1]] for i in range(len(faces))]


def check_layout(layout, n_columns, n_faces, n_lams):
    """
    Raise ValueError unless ``layout`` gives ``n_columns`` columns to ``n_faces`` contacts.

    ``layout``: m columns a contact (an int) or each contact's count; a layout that does not add
    up would give columns to the wrong contacts (``column_contacts``), and so a wrong certificate.
    """
    counts = np.full(n_faces, int(layout)) if np.ndim(layout) == 0 else np.asarray(layout)
    if len(counts) != n_faces or n_lams != n_faces or int(np.sum(counts)) != n_columns \
            or np.any(counts < 1):
        raise ValueError(f'column layout {np.asarray(layout).tolist()} does not give the '
                         f'{n_columns} wrench columns to {n_faces} contacts ({n_lams} positions)')


def column_contacts(layout, n_columns):
    """
    Return the contact of every column, ``(N,) int``.

    ``layout``: m columns for every contact (an int), or each contact's count in order.
    """
    if np.ndim(layout) == 0:
        return np.arange(n_columns) // int(layout)
    return np.repeat(np.arange(len(layout)), np.asarray(layout, dtype=int))


def disk_half_planes(radius, sides=32):
    """Return ``A x <= b`` of the regular ``sides``-gon inscribed in the disk of ``radius``."""
    angles = 2.0 * np.pi * (np.arange(sides) + 0.5) / sides
    A = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return A, np.full(sides, radius * np.cos(np.pi / sides))


def _regions(faces, lams, duals, slack):
    """
    Return every contact's region (q, 2) in face coordinates: the half-planes, the face's hull,
    the face.

    Contact i's half-planes ``A x <= b`` in offsets ``x = lam' - lam_i`` from the contact, every
    ``b > 0`` (the contact satisfies each with room), are given by their dual points ``A_r / b_r``
    (``duals[i]``): a polygon inscribed in their intersection (``inscribed_polygons_of_duals``,
    every contact's at once; its cap is the outer loop's reach, which is its convex hull's) is
    cut by the face's convex hull (``face.G``, ``face.h``, a few edges; ``clip_polygons``, every
    contact's at once), then by a non-convex face's crossing edges (``_inside_face``).
    """
    outlines = [np.asarray(face.loops_2d[0]) - lam for face, lam in zip(faces, lams)]
    inscribed = inscribed_polygons_of_duals(duals, outlines)
    hulls = [(face.G, face.h - face.G @ lam) for face, lam in zip(faces, lams)]
    clipped = clip_polygons(inscribed, hulls, slack)
    return tuple(_inside_of_face(face, lam, polygon, slack)
                 for face, lam, polygon in zip(faces, lams, clipped))


def _inside_of_face(face, lam, polygon, slack):
    """Return a region cut by its face's hull (offsets from ``lam``) cut to the face, in face
    coordinates; a region with nothing left is the contact alone."""
    if len(polygon) and not face.is_convex:
        polygon = _inside_face(polygon, np.asarray(face.edges_2d) - lam, slack)
    return polygon + lam if len(polygon) else lam[None, :].copy()


def inscribed_polygon(A, b, outline, directions=RAY_DIRECTIONS):
    """
    Return a polygon inside ``{x : A x <= b}`` (every ``b > 0``): its boundary points on rays.

    Along ``directions`` rays from x = 0 (evenly turning counter-clockwise), the farthest point
    that satisfies every half-plane, ``min_r b_r / (A_r . u)`` over the half-planes the ray
    meets, capped at twice the outline's reach (the caller cuts the polygon down to the face).
    The points lie in the convex intersection, so their polygon does too; taken in angular order
    around an interior point of a convex set they are its corners, counter-clockwise. Where the
    boundary is at distance d from x = 0, the polygon's edges between neighbouring rays stay
    within ``d cos(pi / directions)`` of it: the slip radius loses at most 1 - cos(pi / 64) =
    0.12 %. One (r, directions) product, no hull: the exact intersection
    (``intersect_half_planes``, Qhull's dual hull) costs about five times as much here, for
    regions hardly larger.

    Parameters
    ----------
    A : (r, 2) float
    b : (r,) float, all > 0
    outline : (q, 2) float
        The face's convex outline in the same offsets (x = 0 is the contact).

    Returns
    -------
    (directions, 2) float

    """
    return inscribed_polygon_of_dual(A / b[:, None], outline, directions)


def inscribed_polygon_of_dual(dual, outline, directions=RAY_DIRECTIONS):
    """
    Return ``inscribed_polygon``'s polygon from the dual points ``A_r / b_r`` (r, 2).

    Ray u stops at ``min b_r / (A_r . u)`` over ``A_r . u > 0``, i.e. at ``1 / max_r dual_r . u``:
    one product of the dual points that reach within the cap (the others stop no ray before it)
    and one maximum. Of many points, the ``NEAREST_PLANES`` longest are taken first: a ray whose
    maximum over them is m(u) has at least that maximum over all, and it stops at the cap unless
    its maximum exceeds 1 / cap; so a point shorter than ``low = min_u max(m(u), 1 / cap)`` is
    the maximum of no ray that stops before the cap and is left out, which changes no ray.
    """
    rays = _rays(directions)
    cap = 2.0 * float(np.sqrt(np.max(np.einsum('qd,qd->q', outline, outline)))) or 1.0
    reach2 = np.einsum('rd,rd->r', dual, dual)
    near = reach2 * cap * cap > 1.0
    dual, reach2 = dual[near], reach2[near]
    if len(dual) > 2 * NEAREST_PLANES:
        longest = np.argpartition(reach2, -NEAREST_PLANES)[-NEAREST_PLANES:]
        low = float(np.min(np.maximum((dual[longest] @ rays).max(axis=0), 1.0 / cap)))
        dual = dual[reach2 >= low * low * (1.0 - 1e-9)]  # the margin: rounding of d . u
    rate = (dual @ rays).max(axis=0, initial=0.0)
    reach = np.full(directions, cap)
    np.divide(1.0, rate, out=reach, where=rate > 1.0 / cap)
    return without_straight_corners((reach * rays).T)


def inscribed_polygons_of_duals(duals, outlines, directions=RAY_DIRECTIONS):
    """
    Return ``inscribed_polygon_of_dual`` of every contact, all contacts' dual points at once.

    The same steps on the contacts' points stacked (the caps, the points within reach, the
    ``NEAREST_PLANES`` longest of a contact with more than twice that many, the low bound, the
    ray maxima per contact by ``maximum.reduceat``): the same rays as one contact at a time, but
    for the last bits of the products (BLAS multiplies one point or a stack of them with other
    kernels: within 1e-15 relative, tested), at the cost of one contact's calls.

    Parameters
    ----------
    duals : sequence of (r_i, 2) float
    outlines : sequence of (q_i, 2) float

    Returns
    -------
    list of (q'_i, 2) float

    """
    rays = _rays(directions)
    n = len(duals)
    corners = np.concatenate(outlines)
    first_corner = np.cumsum([0] + [len(o) for o in outlines[:-1]])
    cap = 2.0 * np.sqrt(np.maximum.reduceat(dot(corners, corners), first_corner))
    cap[cap == 0.0] = 1.0
    dual = np.concatenate(duals)
    owner = np.repeat(np.arange(n), [len(d) for d in duals])
    reach2 = dot(dual, dual)
    near = reach2 * cap[owner] * cap[owner] > 1.0
    dual, reach2, owner = dual[near], reach2[near], owner[near]
    counts = np.bincount(owner, minlength=n)
    crowded = counts > 2 * NEAREST_PLANES
    if crowded.any():
        start = np.cumsum(counts) - counts
        longest = np.concatenate([start[i] + np.argpartition(
            reach2[start[i]:start[i] + counts[i]], -NEAREST_PLANES)[-NEAREST_PLANES:]
            for i in np.flatnonzero(crowded)])
        tops = (dual[longest] @ rays).reshape(-1, NEAREST_PLANES, directions).max(axis=1)
        low = np.zeros(n)
        low[crowded] = np.min(np.maximum(tops, 1.0 / cap[crowded, None]), axis=1)
        keep = reach2 >= low[owner] * low[owner] * (1.0 - 1e-9)  # every point where not crowded
        dual, owner = dual[keep], owner[keep]
        counts = np.bincount(owner, minlength=n)
    rate = np.zeros((n, directions))
    filled = counts > 0
    if filled.any():
        starts = (np.cumsum(counts) - counts)[filled]
        # rays by points, so that each contact's maximum runs along contiguous memory
        rate[filled] = np.maximum(np.maximum.reduceat(rays.T @ dual.T, starts, axis=1).T, 0.0)
    reach = np.repeat(cap[:, None], directions, axis=1)
    np.divide(1.0, rate, out=reach, where=rate > 1.0 / cap[:, None])
    polygons = reach[:, :, None] * rays.T[None]  # (n, directions, 2)
    keep = _not_straight(polygons)
    return [polygon[k] if np.count_nonzero(k) >= 3 else polygon
            for polygon, k in zip(polygons, keep)]


def inscribed_polygon_reference(A, b, outline, directions=RAY_DIRECTIONS):
    """Return ``inscribed_polygon``'s polygon by the per-ray quotients (the plain path)."""
    angles = 2.0 * np.pi * np.arange(directions) / directions
    rays = np.stack([np.cos(angles), np.sin(angles)])  # (2, directions)
    cap = 2.0 * float(np.max(np.linalg.norm(outline, axis=1))) or 1.0
    near = b < cap * np.linalg.norm(A, axis=1)  # the others stop no ray before the cap
    A, b = A[near], b[near]
    rate = A @ rays
    steps = np.full(rate.shape, np.inf)
    np.divide(b[:, None], rate, out=steps, where=rate > 0.0)
    reach = np.minimum(steps.min(axis=0, initial=np.inf), cap)
    return without_straight_corners((reach * rays).T)


@lru_cache(maxsize=8)
def _rays(directions):
    """Return ``directions`` unit rays turning counter-clockwise from +x, (2, d), read-only."""
    angles = 2.0 * np.pi * np.arange(directions) / directions
    rays = np.stack([np.cos(angles), np.sin(angles)])
    rays.setflags(write=False)
    return rays


def without_straight_corners(polygon, relative=1e-12):
    """Return a convex polygon (q, 2) without the corners that lie on the line of their neighbours."""
    keep = _not_straight(polygon, relative)
    return polygon[keep] if np.count_nonzero(keep) >= 3 else polygon


def _not_straight(polygons, relative=1e-12):
    """Return which corners of polygons (..., q, 2) turn (``without_straight_corners``), (..., q)."""
    after = cyclic(polygons, 1, axis=-2) - polygons  # to the next corner
    before = -cyclic(after, -1, axis=-2)  # to the previous one
    turn = before[..., 0] * after[..., 1] - before[..., 1] * after[..., 0]
    length = norm(after)
    return np.abs(turn) > relative * length * cyclic(length, -1, axis=-1)


def intersect_half_planes(A, b, outline, slack=0.0):
    """
    Return the polygon ``{x : A x <= b}`` within a box around ``outline``, counter-clockwise.

    Every ``b > 0``: x = 0 satisfies each half-plane strictly, so the polygon is the polar dual
    of the points ``A_r / b_r``: its edges lie on the lines of the dual hull's vertices, in the
    same counter-clockwise order, and its corners are where consecutive ones meet. The hull
    (Qhull, ``scipy.spatial.ConvexHull``) is taken of the ``NEAREST_PLANES`` half-planes nearest
    to x = 0 (the largest ``|A_r| / b_r``) and the box's; the half-planes that cut off one of its
    corners join them and the hull is built again, until none does: the result is exact
    whichever were left out at first. The box (the outline's bounding box grown by its size, plus the origin) keeps the
    polygon bounded; the caller cuts it down to the face.

    Parameters
    ----------
    A : (r, 2) float
    b : (r,) float, all > 0
    outline : (q, 2) float
        The face's convex outline in the same offsets.
    slack : float
        Corners may violate a half-plane by this much.

    Returns
    -------
    (p, 2) float

    """
    low = np.minimum(outline.min(axis=0), 0.0)
    high = np.maximum(outline.max(axis=0), 0.0)
    size = float(np.max(high - low)) or 1.0
    box_A = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    box_b = np.concatenate([high + size, -(low - size)])
    dual = A / b[:, None]
    reach = np.einsum('rd,rd->r', dual, dual)
    chosen = np.zeros(len(b), dtype=bool)
    chosen[np.argsort(-reach)[:NEAREST_PLANES]] = True
    chosen &= reach > 0.0  # a zero row holds everywhere
    box_dual = box_A / box_b[:, None]
    while True:
        corners = _dual_polygon(np.vstack([dual[chosen], box_dual]))
        if corners is None:  # flat dual points: cut the box by every half-plane instead
            a, c = low - size, high + size
            box = np.array([[a[0], a[1]], [c[0], a[1]], [c[0], c[1]], [a[0], c[1]]])
            return clip_polygon(box, A, b, slack)
        missed = ~chosen & np.any(corners @ A.T - b > slack, axis=0)
        if not missed.any():
            return corners
        chosen |= missed  # the corners they cut off: add them, build the dual hull again


def _dual_polygon(points):
    """
    Return ``{x : points_r . x <= 1}`` (counter-clockwise corners), or None for flat points.

    The corners are where the lines of consecutive vertices of the points' hull meet (Qhull's
    2-D vertices come counter-clockwise); x = 0 must lie strictly inside.
    """
    try:
        order = ConvexHull(points).vertices
    except QhullError:
        return None
    lines = points[order]
    following = np.roll(lines, -1, axis=0)
    return np.linalg.solve(np.stack([lines, following], axis=1),
                           np.ones((len(lines), 2, 1)))[..., 0]


def edge_half_planes(polygon):
    """Return ``A x <= b`` of a convex counter-clockwise polygon's edges (zero edges dropped)."""
    along = np.concatenate([polygon[1:], polygon[:1]]) - polygon
    normal = np.stack([along[:, 1], -along[:, 0]], axis=1)  # right of the edge: outside
    length = np.linalg.norm(normal, axis=1)
    good = length > 0.0
    normal = normal[good] / length[good, None]
    return normal, np.einsum('qd,qd->q', normal, polygon[good])


def clip_polygon(polygon, A, b, slack=0.0):
    """
    Return the convex polygon cut by every half-plane ``A x <= b`` (counter-clockwise kept).

    Cuts by the most violated half-plane first, until no vertex violates any by more than
    ``slack``: of thousands of half-planes (a hull's facets) only a few touch the polygon, and one
    (q, r) evaluation a cut finds them. Hand-written because the library route
    (``scipy.spatial.HalfspaceIntersection``) needs a strictly interior point, i.e. another LP,
    which a contact on its face's edge does not give.

    Parameters
    ----------
    polygon : (q, 2) float
        Convex, counter-clockwise.
    A : (r, 2) float
    b : (r,) float
    slack : float

    Returns
    -------
    (q', 2) float
        Empty (0, 2) when nothing is left.

    """
    while len(polygon) >= 3 and len(b):
        worst = np.max(_values(polygon, A, b), axis=0)
        # a half-plane the polygon satisfies stays satisfied: cuts only shrink the polygon; one
        # that has cut is satisfied too, but for rounding, which must not make it cut again
        live = worst > slack
        if not live.any():
            break
        k = int(np.argmax(worst))
        polygon = cut(polygon, A[k], b[k])
        live[k] = False
        A, b = A[live], b[live]
    return polygon if len(polygon) >= 3 else np.zeros((0, 2))


def _values(points, A, b):
    """
    Return ``A_r . x - b_r`` of every point and half-plane, ``(..., q, r)``.

    Written out (``x0 a0 + x1 a1 - b``), so that ``clip_polygons``' batches and ``clip_polygon``
    compute every value with the same operations, hence the same bits.
    """
    return (points[..., :, 0, None] * A[..., None, :, 0] + points[..., :, 1, None]
            * A[..., None, :, 1]) - b[..., None, :]


def cut(polygon, a, b):
    """Return the convex polygon ``(q, 2)`` intersected with ``a . x <= b`` (Sutherland-Hodgman)."""
    value = _values(polygon, a[None, :], np.asarray(b, dtype=float)[None])[:, 0]
    after = np.concatenate([polygon[1:], polygon[:1]])
    value_after = np.concatenate([value[1:], value[:1]])
    crossing = ((value < 0.0) & (value_after > 0.0)) | ((value > 0.0) & (value_after < 0.0))
    share = np.zeros(len(value))
    np.divide(value, value - value_after, out=share, where=crossing)  # the others stay 0
    entry = polygon + share[:, None] * (after - polygon)
    # each vertex when kept, then the crossing on the edge that leaves it, in order
    points = np.stack([polygon, entry], axis=1).reshape(-1, 2)
    keep = np.stack([value <= 0.0, crossing], axis=1).reshape(-1)
    return points[keep]


def clip_polygons(polygons, half_planes, slack=0.0):
    """
    Return ``clip_polygon`` of every polygon by its own half-planes, all polygons at once.

    The same steps on a padded batch (every polygon's corners in the first ``count`` slots of a
    row): each round finds every polygon's most violated half-plane (as ``clip_polygon``:
    ``_values``, the largest over the corners, the first of the largest), drops the half-planes
    it satisfies within ``slack`` and cuts each polygon that still has one by it
    (``cut``'s Sutherland-Hodgman steps on every row, the kept points moved to the front), until
    no polygon has any: the same points, bit for bit, as one polygon at a time, in a few rounds
    of numpy steps instead of a few per cut per polygon (tested).

    Parameters
    ----------
    polygons : sequence of (q_i, 2) float
        Convex, counter-clockwise.
    half_planes : sequence of (A_i (r_i, 2), b_i (r_i,))
    slack : float

    Returns
    -------
    list of (q'_i, 2) float
        Empty (0, 2) where nothing is left.

    """
    n = len(polygons)
    if n == 0:
        return []
    count = np.array([len(p) for p in polygons])
    width = max(int(count.max()), 1)
    corners = np.zeros((n, width, 2))
    for i, polygon in enumerate(polygons):
        corners[i, :count[i]] = polygon
    rows = max(max(len(b) for _, b in half_planes), 1)
    A, b = np.zeros((n, rows, 2)), np.zeros((n, rows))
    live = np.zeros((n, rows), dtype=bool)
    for i, (A_i, b_i) in enumerate(half_planes):
        A[i, :len(b_i)], b[i, :len(b_i)], live[i, :len(b_i)] = A_i, b_i, True
    while True:
        live &= (count >= 3)[:, None]
        if not live.any():
            break
        slot = np.arange(corners.shape[1])
        values = _values(corners, A, b)  # (n, width, rows)
        values[slot[None, :] >= count[:, None]] = -np.inf  # padding is no corner
        worst = np.where(live, values.max(axis=1), -np.inf)
        live &= worst > slack
        cutting = np.flatnonzero(live.any(axis=1))
        if not len(cutting):
            break
        k = np.argmax(worst[cutting], axis=1)
        live[cutting, k] = False
        corners, count = _cut_rows(corners, count, cutting, values[cutting, :, k])
    return [corners[i, :count[i]].copy() if count[i] >= 3 else np.zeros((0, 2))
            for i in range(n)]


def _cut_rows(corners, count, cutting, value):
    """
    Return the batch with rows ``cutting`` cut (``cut``'s steps, ``value`` their (m, width)).

    Row i's corner j is followed by corner ``(j + 1) % count_i``; the kept points (each kept
    corner, then the crossing on the edge that leaves it) move to the front of the row.
    """
    polygon, q = corners[cutting], count[cutting]
    m, width = value.shape
    slot = np.arange(width)
    row = np.arange(m)[:, None]
    following = np.where(slot[None, :] + 1 < q[:, None], slot[None, :] + 1, 0)
    after, value_after = polygon[row, following], value[row, following]
    inside = slot[None, :] < q[:, None]  # the padding (value -inf) crosses nothing
    crossing = inside & (((value < 0.0) & (value_after > 0.0))
                         | ((value > 0.0) & (value_after < 0.0)))
    share = np.zeros(value.shape)
    np.divide(value, value - value_after, out=share, where=crossing)
    points = np.empty((m, width, 2, 2))  # each corner, then the crossing after it
    points[:, :, 0] = polygon
    points[:, :, 1] = polygon + share[:, :, None] * (after - polygon)
    keep = np.empty((m, width, 2), dtype=bool)
    np.less_equal(value, 0.0, out=keep[:, :, 0])
    keep[:, :, 0] &= inside
    keep[:, :, 1] = crossing
    keep = keep.reshape(m, -1)
    kept = keep.sum(axis=1)
    if int(kept.max()) > corners.shape[1]:  # rounding may add a corner: widen the batch
        corners = np.concatenate([corners, np.zeros(
            (len(corners), int(kept.max()) - corners.shape[1], 2))], axis=1)
    rows, _ = np.nonzero(keep)  # row-major: each row's kept points in order
    columns = (np.cumsum(keep, axis=1) - 1)[keep]
    corners[cutting[rows], columns] = points.reshape(m, -1, 2)[keep]
    count = count.copy()
    count[cutting] = kept
    return corners, count


def _inside_face(polygon, edges, slack):
    """
    Cut a convex region (around x = 0) by the lines of face edges crossing it, nearest first.

    When no edge of a simple polygon (with holes) crosses a convex region's interior and the
    region holds a point of the face (the contact, x = 0), the region lies in the face. Each cut
    keeps the side of x = 0 (the face's inner side when x = 0 is on the edge's line).
    """
    for _ in range(len(edges)):  # each edge's line cuts at most once
        crossing = _crossing_edges(polygon, edges, slack)
        if not crossing.any():
            break
        start, end = edges[crossing, 0], edges[crossing, 1]
        along = end - start
        normal = np.stack([along[:, 1], -along[:, 0]], axis=1)  # right of the edge: outside
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        offset = np.einsum('ed,ed->e', normal, start)  # normal . x <= offset is the inner side
        k = int(np.argmin(np.abs(offset)))  # the line nearest the contact
        a, b = (normal[k], offset[k]) if offset[k] >= -slack else (-normal[k], -offset[k])
        polygon = cut(polygon, a, max(b, 0.0))
        edges = np.delete(edges, np.flatnonzero(crossing)[k], axis=0)
        if len(polygon) < 3:
            return np.zeros((0, 2))
    return polygon


def _crossing_edges(polygon, edges, slack):
    """Return which edges (E, 2, 2) meet the interior of the convex polygon, (E,) bool."""
    normal, offset = edge_half_planes(polygon)  # inside: normal . x <= offset
    start, step = edges[:, 0], edges[:, 1] - edges[:, 0]
    at_start = start @ normal.T - offset  # (E, q)
    rate = step @ normal.T
    with np.errstate(divide='ignore', invalid='ignore'):
        t = -at_start / rate
    enter = np.where(rate < 0.0, t, -np.inf).max(axis=1, initial=0.0)
    leave = np.where(rate > 0.0, t, np.inf).min(axis=1, initial=1.0)
    parallel_out = np.any((rate == 0.0) & (at_start >= -slack), axis=1)
    middle = start + 0.5 * (enter + leave)[:, None] * step
    deep = np.max(middle @ normal.T - offset, axis=1) < -slack
    return (leave - enter > 0.0) & ~parallel_out & deep


def slip_radius(polygon):
    """Return the distance from x = 0 to the boundary of a convex polygon (q, 2), 0 outside."""
    if len(polygon) < 3:
        return 0.0
    along = np.concatenate([polygon[1:], polygon[:1]]) - polygon
    length = np.sqrt(np.einsum('qd,qd->q', along, along))
    good = length > 0.0
    # counter-clockwise: the inner side of edge (p, q) is on its left; distance of 0 from it
    inside = (polygon[good, 0] * along[good, 1] - polygon[good, 1] * along[good, 0]) / length[good]
    return float(max(0.0, np.min(inside)))


def point_regions(lams, epsilon, certificate=POINT):
    """Return the ``POINT`` (or ``NOT_COMPUTED``) regions: each contact's region is itself."""
    return ContactRegions(certificate, float(epsilon), float(epsilon), 0.0,
                          tuple(lam[None, :].copy() for lam in lams), np.zeros(len(lams)))
