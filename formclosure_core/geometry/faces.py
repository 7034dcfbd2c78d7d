"""
Planar faces of a triangle mesh and their 2-D frames (the paper's section 3.1).

A face is a set of edge-connected triangles that lie in one plane: the paper's "face", a planar
polygon that may be non-convex or have holes. Single triangles are faces too. Data forms: points
``(..., 3) float`` in the object frame, mesh units; face coordinates ``lam`` ``(..., 2) float``
(lambda1, lambda2) in mesh units.

Coplanarity (``coplanar_groups``). A face's plane is its area-weighted mean unit normal through
its area centroid, and the guarantee is: every triangle normal of the face within
``tol.coplanar_angle`` of the face's normal, and every vertex within ``tol.coplanar_distance * L``
of its plane. Triangles are first joined across shared edges whose two normals differ by less than
``tol.coplanar_angle``, and each such group that meets the guarantee is a face. A group that does
not (a finely tessellated curved surface, where a neighbour-angle test alone lets a "face" bend) is
region-grown: from seeds in order of decreasing area (lowest index on ties), breadth-first,
accepting a neighbour when it fits the plane of the triangles accepted so far; then triangles that
do not fit the final region's plane are dropped (keeping the part connected to its largest
triangle) until all fit. Dropped triangles seed later faces. ``normal`` is outward: the right-hand
rule on the triangles' vertex order.

Ordering (stable indices). Faces are sorted by descending area rounded to
``tol.coplanar_distance * L**2``, then by centroid x, y, z rounded to
``tol.coplanar_distance * L``, then by smallest triangle index. On meshes with distinct face areas
or centroids the order does not depend on the order of the triangles in the file.

Frame (rigid-motion invariant). The outer boundary loop runs counter-clockwise seen from outside;
collinear boundary vertices are merged into straight edges. lambda1 runs along the longest such
edge (lengths within ``tol.coplanar_distance * L`` tie; ties go to the edge whose start vertex has
the lowest mesh index), the origin is that edge's start vertex, and lambda2 = normal x lambda1, so
that lambda1 x lambda2 = outward normal. A point on the face is
``origin + lam1 * axes[0] + lam2 * axes[1]``; the frame's plane passes through the origin vertex,
parallel to the face's plane (within ``tol.coplanar_distance * L`` of it).

Edge constraints. ``G @ lam <= h`` (one row per edge of the convex hull of the outer boundary, CCW,
unit outward row normals, Qhull through scipy) are the paper's f(lambda) <= 0; exact when
``is_convex``, the convex hull's otherwise. ``contains`` is the exact polygon test (holes too).
``contains``, ``clip`` and the distances run on the face's ``PreparedEdges`` (made on first use);
``even_odd``, ``_nearest_on_segments`` and ``clip_to_polygon`` are their plain paths.
"""

from collections import deque
from dataclasses import dataclass, field
from functools import cached_property
import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError

from formclosure_core.errors import MeshError
from formclosure_core.geometry.vectors import cross, cyclic, dot, norm

# ``hull_constraints``: a vertex of a convex outline whose turn's sine is at most this is straight
# (on a hull edge; dropped, as Qhull drops collinear points). A hull edge then differs from
# Qhull's by at most this angle, far below the coplanarity tolerances.
CONVEX_TURN = 1e-9
# ``_ScalarGrower.settle``: a grown region of at most this many triangles is checked against its
# own plane in Python floats before numpy (on scans nearly every grown region has 2 or 3).
SCALAR_SETTLE = 8
# ``PreparedEdges``: one point against a face of at most this many boundary edges is tested with
# Python floats, not numpy. A performance knob: the faces of scans and decompositions have 3 to 30
# edges, where numpy's cost per call (about a microsecond a ufunc, some 25 of them for a clip) is
# nearly all of the work; the start point clips one point per face up to 60 times a request.
SCALAR_EDGES = 24


@dataclass(frozen=True, eq=False)
class PlanarFace:
    """
    One planar face of a mesh with its frame.

    Attributes
    ----------
    index : int
        Position in the object's face tuple (see the module docstring for the ordering rule).
    normal : (3,) float
        Outward unit normal, object frame.
    origin : (3,) float
        A vertex of the face; lam = (0, 0) there.
    axes : (3, 3) float
        Rows: lambda1 axis, lambda2 axis, outward normal (orthonormal, right-handed).
    area : float
        Mesh units squared.
    centroid : (3,) float
        Area centroid, object frame.
    triangles : (k,) int
        Indices into the mesh's triangles, ascending.
    loops_3d : tuple of (q, 3) float
        Boundary loops, first the outer boundary (counter-clockwise seen from outside), then holes
        (clockwise). Each loop lists its vertices once (not closed by repetition).
    loops_2d : tuple of (q, 2) float
        The same loops in (lambda1, lambda2), mesh units.
    is_convex : bool
        No holes and every outer-boundary vertex on the convex hull's boundary.
    G : (e, 2) float
        Unit outward normals of the convex hull's edges, counter-clockwise.
    h : (e,) float
        Offsets: lam is inside the hull iff ``G @ lam <= h``.
    loop_vertices : tuple of (q,) int
        Mesh vertex indices of ``loops_3d``.

    """

    index: int
    normal: np.ndarray
    origin: np.ndarray
    axes: np.ndarray
    area: float
    centroid: np.ndarray
    triangles: np.ndarray
    loops_3d: tuple
    loops_2d: tuple
    is_convex: bool
    G: np.ndarray
    h: np.ndarray
    loop_vertices: tuple = ()
    _edges: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        for name in ('normal', 'origin', 'axes', 'centroid', 'triangles', 'G', 'h'):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        for name in ('loops_3d', 'loops_2d', 'loop_vertices'):
            object.__setattr__(self, name, tuple(_frozen(a) for a in getattr(self, name)))
        edges = np.concatenate([np.stack([lp, cyclic(lp, 1)], axis=1)
                                for lp in self.loops_2d]) if self.loops_2d else np.zeros((0, 2, 2))
        object.__setattr__(self, '_edges', _frozen(edges))

    @classmethod
    def from_arrays(cls, edges, **fields):
        """
        Return a face from read-only arrays, without copying them (``face_table``'s bulk path).

        ``fields`` are the dataclass fields, each array already read-only (views of the table's
        arrays), ``loops_*`` tuples of them; ``edges`` is ``edges_2d``, (E, 2, 2) float.
        """
        face = object.__new__(cls)
        for name, value in fields.items():
            object.__setattr__(face, name, value)
        object.__setattr__(face, '_edges', edges)
        return face

    def __repr__(self):
        normal = np.round(self.normal, 4).tolist()
        return (f'PlanarFace(index={self.index}, normal={normal}, area={self.area:.6g}, '
                f'triangles={len(self.triangles)}, convex={self.is_convex})')

    @property
    def nbytes(self):
        """Return the bytes of the face's arrays."""
        arrays = [self.normal, self.origin, self.axes, self.centroid, self.triangles, self.G,
                  self.h, self._edges, *self.loops_3d, *self.loops_2d, *self.loop_vertices]
        return int(sum(a.nbytes for a in arrays))

    @property
    def inward_normal(self):
        """Return the inward unit normal (the direction a fingertip pushes), (3,) float."""
        return -self.normal

    @property
    def edges_2d(self):
        """Return every boundary edge, outer and holes, as (E, 2, 2) float (start, end) in lam."""
        return self._edges

    def point(self, lam):
        """
        Map face coordinates to points.

        Parameters
        ----------
        lam : (..., 2) float
            (lambda1, lambda2), mesh units.

        Returns
        -------
        (..., 3) float
            ``origin + lam1 * axes[0] + lam2 * axes[1]``, object frame.

        """
        lam = np.asarray(lam, dtype=float)
        return self.origin + lam @ self.axes[:2]

    def lam(self, points):
        """
        Project points onto the face's plane and return their face coordinates.

        Parameters
        ----------
        points : (..., 3) float
            Object frame, mesh units.

        Returns
        -------
        (..., 2) float
            (lambda1, lambda2); the offset along the normal is dropped.

        """
        points = np.asarray(points, dtype=float)
        return (points - self.origin) @ self.axes[:2].T

    def edge_values(self, lam):
        """Return the paper's f(lambda) = G @ lam - h, (..., e) float (<= 0 inside the hull)."""
        lam = np.asarray(lam, dtype=float)
        return lam @ self.G.T - self.h

    @cached_property
    def prepared_edges(self):
        """Return the boundary edges prepared for point queries (``PreparedEdges``, made once)."""
        return PreparedEdges(self._edges)

    def _inside_hull(self, flat):
        """Return which (n, 2) points lie strictly inside every hull edge (nan: not inside)."""
        if len(flat) == 1:
            x, y = float(flat[0, 0]), float(flat[0, 1])
            return np.array([all(gx * x + gy * y - h < 0.0 for (gx, gy), h in self._hull_rows)])
        return np.max(flat @ self.G.T - self.h, axis=1) < 0.0

    @cached_property
    def _hull_rows(self):
        """Return ``(G, h)`` as a list of ((gx, gy), h) Python floats (one-point hull test)."""
        return list(zip(map(tuple, self.G.tolist()), self.h.tolist()))

    def boundary_distance(self, lam):
        """Return the distance from lam to the nearest boundary edge, (...,) float, mesh units."""
        lam = np.asarray(lam, dtype=float)
        flat = lam.reshape(-1, 2)
        _, _, distance = self.prepared_edges.query(flat, inside=False)
        return distance.reshape(lam.shape[:-1])

    def contains(self, lam, margin=0.0):
        """
        Test whether face coordinates lie in the face (holes excluded).

        Parameters
        ----------
        lam : (..., 2) float
            (lambda1, lambda2), mesh units.
        margin : float
            Mesh units. ``margin > 0`` shrinks the face: a point must also be at least ``margin``
            from every boundary edge. ``margin < 0`` grows it: points within ``-margin`` of the
            boundary count as inside. With 0, points exactly on the boundary count as inside;
            rounded boundary points may not, so pass a small negative margin for those. With
            ``margin <= 0`` on a face flagged ``is_convex`` (outer vertices within
            ``tol.coplanar_distance * L`` of their hull's boundary), a point strictly inside the
            hull counts as inside without the polygon test: exact to that tolerance.

        Returns
        -------
        (...,) bool

        """
        lam = np.asarray(lam, dtype=float)
        flat = lam.reshape(-1, 2)
        result = np.ones(len(flat), dtype=bool)
        rest = np.ones(len(flat), dtype=bool)
        if margin <= 0.0 and self.is_convex and len(self.h):  # strictly inside every hull edge
            rest = ~self._inside_hull(flat)  # nan: the general path
        if rest.any():
            inside, _, distance = self.prepared_edges.query(flat[rest])
            if margin > 0.0:
                result[rest] = inside & (distance >= margin)
            else:
                result[rest] = inside | (distance <= -margin)
        return result.reshape(lam.shape[:-1])

    def outside_distance(self, lam):
        """Return the distance from lam to the face region, 0 inside, (...,) float."""
        lam = np.asarray(lam, dtype=float)
        flat = lam.reshape(-1, 2)
        inside, _, distance = self.prepared_edges.query(flat)
        distance[inside] = 0.0
        return distance.reshape(lam.shape[:-1])

    def clip(self, lam):
        """
        Return the nearest point of the face: lam itself inside, else the nearest boundary point.

        Parameters
        ----------
        lam : (..., 2) float

        Returns
        -------
        (..., 2) float
            Boundary points are exact projections onto an edge and may test outside by rounding
            (see ``contains``). The same as ``clip_to_polygon`` (the plain path) on the face's
            edges, through ``prepared_edges``.

        """
        lam = np.asarray(lam, dtype=float)
        if lam.shape == (2,) and self.prepared_edges.rows is not None:  # one point, few edges
            return self._clip_one(float(lam[0]), float(lam[1]))
        flat = lam.reshape(-1, 2)
        out = flat.copy()
        rest = np.ones(len(flat), dtype=bool)
        if self.is_convex and len(self.h):  # strictly inside every hull edge: inside, unmoved
            rest = ~self._inside_hull(flat)  # nan: the general path
        if rest.any():
            points = flat[rest]
            inside, foot, _ = self.prepared_edges.query(points)
            out[rest] = np.where(inside[:, None], points, foot)
        return out.reshape(lam.shape)

    def _clip_one(self, x, y):
        """Return ``clip`` of one point (Python floats; ``PreparedEdges._one``), (2,) float."""
        if self.is_convex and self._hull_rows and all(
                gx * x + gy * y - h < 0.0 for (gx, gy), h in self._hull_rows):
            return np.array((x, y))
        inside, fx, fy, _ = self.prepared_edges._one(x, y)
        return np.array((x, y) if inside else (fx, fy))


class PreparedEdges:
    """
    A polygon's edges prepared once for point queries (cached on a face: ``prepared_edges``).

    The fast path of ``even_odd`` and ``_nearest_on_segments`` (the plain paths, which tests
    compare it with). The edge arrays (start, direction, squared length) are split into
    coordinates once, and one point against at most ``SCALAR_EDGES`` edges is answered with
    Python floats in one loop: on the few-edged faces of real objects numpy's per-call cost, not
    the edge count, dominates.
    Both branches evaluate the plain paths' formulas in the same order, so they give the same
    verdicts and the same feet (to rounding).
    """

    def __init__(self, edges):
        edges = np.asarray(edges, dtype=float).reshape(-1, 2, 2)
        self.count = len(edges)
        self.ax, self.ay = edges[:, 0, 0].copy(), edges[:, 0, 1].copy()
        self.bx, self.by = edges[:, 1, 0].copy(), edges[:, 1, 1].copy()
        self.dx, self.dy = self.bx - self.ax, self.by - self.ay
        length2 = self.dx * self.dx + self.dy * self.dy
        self.length2 = np.where(length2 > 0.0, length2, 1.0)
        self.rows = (list(zip(self.ax.tolist(), self.ay.tolist(), self.by.tolist(),
                              self.dx.tolist(), self.dy.tolist(), self.length2.tolist()))
                     if self.count <= SCALAR_EDGES else None)

    @property
    def nbytes(self):
        """Return the bytes of the prepared arrays."""
        return int(sum(a.nbytes for a in (self.ax, self.ay, self.bx, self.by, self.dx, self.dy,
                                          self.length2)))

    def query(self, points, inside=True):
        """
        Return (even-odd inside (n,) bool, nearest edge point (n, 2), its distance (n,)).

        ``points`` is (n, 2) float. With ``inside=False`` the first is None. Without edges the
        nearest point is the point itself at an infinite distance, and nothing is inside.
        """
        if self.count == 0:
            return (np.zeros(len(points), dtype=bool) if inside else None, points.copy(),
                    np.full(len(points), np.inf))
        if len(points) == 1 and self.rows is not None:
            verdict, fx, fy, distance = self._one(float(points[0, 0]), float(points[0, 1]))
            return (np.array([verdict]) if inside else None, np.array([[fx, fy]]),
                    np.array([distance]))
        x, y = points[:, 0:1], points[:, 1:2]
        rx, ry = x - self.ax, y - self.ay
        t = np.clip((rx * self.dx + ry * self.dy) / self.length2, 0.0, 1.0)
        fx, fy = self.ax + t * self.dx, self.ay + t * self.dy
        ex, ey = x - fx, y - fy
        dist = np.sqrt(ex * ex + ey * ey)
        best = np.argmin(dist, axis=1)
        rows = np.arange(len(points))
        foot = np.stack([fx[rows, best], fy[rows, best]], axis=1)
        verdict = None
        if inside:
            straddle = (self.ay > y) != (self.by > y)
            with np.errstate(divide='ignore', invalid='ignore'):
                x_cross = self.ax + (y - self.ay) * self.dx / (self.by - self.ay)
            verdict = (np.count_nonzero(straddle & (x < x_cross), axis=1) % 2) == 1
        return verdict, foot, dist[rows, best]

    def _one(self, x, y):
        """Return (inside, foot x, foot y, distance) of one point, in Python floats."""
        inside, best, fx, fy = False, None, x, y
        for ax, ay, by, dx, dy, length2 in self.rows:
            t = ((x - ax) * dx + (y - ay) * dy) / length2
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
            px, py = ax + t * dx, ay + t * dy
            ex, ey = x - px, y - py
            distance = math.sqrt(ex * ex + ey * ey)
            # the first nearest edge, as numpy's argmin (which takes the first nan)
            if best is None or distance < best or (distance != distance and best == best):
                best, fx, fy = distance, px, py
            if (ay > y) != (by > y) and x < ax + (y - ay) * dx / (by - ay):
                inside = not inside
        return inside, fx, fy, best


def clip_to_polygon(points, edges):
    """
    Return each 2-D point itself when inside the polygon (even-odd), else its nearest edge point.

    The general path of ``PlanarFace.clip`` (any polygon, holes included), (n, 2) float.
    """
    nearest, _ = _nearest_on_segments(points, edges)
    return np.where(even_odd(points, edges)[:, None], points, nearest)


def _frozen(array):
    """Return a read-only copy of ``array``."""
    out = np.array(array)
    out.setflags(write=False)
    return out


def even_odd(points, edges):
    """
    Return whether 2-D points are inside a polygon given by its edges (even-odd rule).

    Hand-written because no polygon library (shapely, matplotlib) is a dependency of the core; a
    horizontal ray to +x is cast from every point against every edge at once with numpy.

    Parameters
    ----------
    points : (n, 2) float
    edges : (E, 2, 2) float
        Segments (start, end); all loops, holes included, in any orientation.

    Returns
    -------
    (n,) bool

    """
    x, y = points[:, 0:1], points[:, 1:2]
    ax, ay = edges[None, :, 0, 0], edges[None, :, 0, 1]
    bx, by = edges[None, :, 1, 0], edges[None, :, 1, 1]
    straddle = (ay > y) != (by > y)
    with np.errstate(divide='ignore', invalid='ignore'):
        x_cross = ax + (y - ay) * (bx - ax) / (by - ay)
    crossings = straddle & (x < x_cross)
    return (np.count_nonzero(crossings, axis=1) % 2) == 1


def even_odd_reference(points, edges):
    """Return the same as ``even_odd`` with plain loops (the reference path for tests)."""
    result = []
    for px, py in np.asarray(points, dtype=float):
        inside = False
        for (ax, ay), (bx, by) in np.asarray(edges, dtype=float):
            if (ay > py) != (by > py) and px < ax + (py - ay) * (bx - ax) / (by - ay):
                inside = not inside
        result.append(inside)
    return np.array(result, dtype=bool)


def _nearest_on_segments(points, edges):
    """Return the nearest point on any segment, (n, 2), and its distance, (n,)."""
    if len(edges) == 0:
        return points.copy(), np.full(len(points), np.inf)
    a, d = edges[None, :, 0], edges[None, :, 1] - edges[None, :, 0]
    rel = points[:, None, :] - a
    length2 = np.sum(d * d, axis=-1)
    t = np.clip(np.sum(rel * d, axis=-1) / np.where(length2 > 0.0, length2, 1.0), 0.0, 1.0)
    foot = a + t[..., None] * d
    dist = np.linalg.norm(points[:, None, :] - foot, axis=-1)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(points))
    return foot[rows, best], dist[rows, best]


def triangle_normals(mesh, tol, length):
    """
    Return unit normals and areas of a mesh's triangles.

    Returns
    -------
    normals : (t, 3) float
        Right-hand rule on the vertex order, unit.
    areas : (t,) float
        Mesh units squared.

    Raises
    ------
    MeshError
        A triangle's area is at most ``tol.zero * length**2`` (clean the mesh with
        ``mesh_io.prepare_mesh`` first).

    """
    tri = np.asarray(mesh.triangles, dtype=float)
    product = cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    doubled = np.linalg.norm(product, axis=1)
    bad = doubled <= 2.0 * tol.zero * length ** 2
    if bad.any():
        raise MeshError(f'{int(bad.sum())} degenerate triangles (first: {int(np.argmax(bad))}); '
                        'clean the mesh with mesh_io.prepare_mesh')
    return product / doubled[:, None], 0.5 * doubled


def _seed_order(areas):
    """Return triangle indices by decreasing area, ties by ascending index."""
    return np.lexsort((np.arange(len(areas)), -areas))


def _angle_pairs(mesh, normals, tol):
    """Return (p, 2) edge-adjacent triangle pairs whose normals differ by < coplanar_angle."""
    pairs = np.asarray(mesh.face_adjacency, dtype=np.int64).reshape(-1, 2)
    cos = np.einsum('ij,ij->i', normals[pairs[:, 0]], normals[pairs[:, 1]])
    return pairs[cos > math.cos(tol.coplanar_angle)]


def group_planes(tri, normals, areas, labels, count):
    """
    Return each group's plane: area-weighted mean unit normal and area centroid.

    Parameters
    ----------
    tri : (t, 3, 3) float
    normals : (t, 3) float
    areas : (t,) float
    labels : (t,) int
        Group per triangle, 0..count-1.
    count : int

    Returns
    -------
    normal : (count, 3) float
    centre : (count, 3) float

    """
    # bincount sums each group in triangle order, as np.add.at does, at half its cost
    weighted = _group_sums(labels, areas[:, None] * normals, count)
    moment = _group_sums(labels, areas[:, None] * tri.mean(axis=1), count)
    total = np.bincount(labels, weights=areas, minlength=count)
    return (weighted / np.linalg.norm(weighted, axis=1, keepdims=True),
            moment / total[:, None])


def _group_sums(labels, values, count):
    """Return the sum of the (t, 3) ``values`` of each label 0..count-1, (count, 3)."""
    return np.stack([np.bincount(labels, weights=values[:, k], minlength=count)
                     for k in range(3)], axis=1)


def fits_plane(tri, normals, plane_normal, plane_centre, tol, length):
    """
    Return which triangles lie in the given planes (the coplanarity check).

    A triangle fits when its normal is within ``tol.coplanar_angle`` of ``plane_normal`` and its
    three vertices are within ``tol.coplanar_distance * length`` of the plane.

    Parameters
    ----------
    tri : (k, 3, 3) float
    normals : (k, 3) float
    plane_normal, plane_centre : (k, 3) float
        One plane per triangle.

    Returns
    -------
    (k,) bool

    """
    cos = np.einsum('ij,ij->i', normals, plane_normal)
    offsets = np.einsum('ikj,ij->ik', tri - plane_centre[:, None, :], plane_normal)
    near = np.abs(offsets).max(axis=1) <= tol.coplanar_distance * length
    return (cos > math.cos(tol.coplanar_angle)) & near


class _Grower:
    """Region growing of planar faces over a triangle graph (plain Python, one face at a time)."""

    def __init__(self, tri, normals, areas, neighbours, tol, length):
        self.tri, self.normals, self.areas = tri, normals, areas
        self.centroids = tri.mean(axis=1)
        self.neighbours, self.tol, self.length = neighbours, tol, length

    def run(self, candidates, labels, next_label, lonely=None):
        """
        Label every triangle of ``candidates`` (in seed order); return the next free label.

        ``lonely`` ((t,) bool, optional, ``lonely_triangles``): seeds whose growth stops at
        themselves, labelled alone without growing (the same labels, faster).
        """
        for seed in candidates:
            if lonely is not None and lonely[seed] and labels[seed] < 0:
                labels[seed] = next_label
                next_label += 1
            while labels[seed] < 0:
                members = self.settle(self.grow(seed, labels))
                labels[members] = next_label
                next_label += 1
        return next_label

    def grow(self, seed, labels):
        """Grow breadth-first from ``seed``, testing each triangle against the running plane."""
        members, taken = [seed], {seed}
        weighted = self.areas[seed] * self.normals[seed]
        moment, total = self.areas[seed] * self.centroids[seed], self.areas[seed]
        queue = deque([seed])
        while queue:
            for u in self.neighbours[queue.popleft()]:
                if labels[u] >= 0 or u in taken:
                    continue
                normal = weighted / np.linalg.norm(weighted)
                if fits_plane(self.tri[u:u + 1], self.normals[u:u + 1], normal[None],
                              (moment / total)[None], self.tol, self.length)[0]:
                    members.append(u)
                    taken.add(u)
                    queue.append(u)
                    weighted = weighted + self.areas[u] * self.normals[u]
                    moment = moment + self.areas[u] * self.centroids[u]
                    total += self.areas[u]
        return np.array(members, dtype=np.int64)

    def settle(self, members):
        """Shrink a grown region until every triangle fits the region's own plane."""
        while len(members) > 1:
            normal, centre = group_planes(self.tri[members], self.normals[members],
                                          self.areas[members], np.zeros(len(members), int), 1)
            ok = fits_plane(self.tri[members], self.normals[members],
                            np.repeat(normal, len(members), 0), np.repeat(centre, len(members), 0),
                            self.tol, self.length)
            if ok.all():
                break
            kept = members[ok]
            if len(kept) == 0:
                return members[:1]
            members = self.connected(kept, kept[_seed_order(self.areas[kept])[0]])
        return members

    def connected(self, members, start):
        """Return the members edge-connected to ``start`` through members."""
        inside, seen, queue = set(members.tolist()), {int(start)}, deque([int(start)])
        while queue:
            for u in self.neighbours[queue.popleft()]:
                if u in inside and u not in seen:
                    seen.add(u)
                    queue.append(u)
        return np.array(sorted(seen), dtype=np.int64)


class _ScalarGrower(_Grower):
    """
    ``_Grower`` with the breadth-first growth in Python floats (the fast path's grower).

    ``_Grower.grow`` calls numpy on one triangle at a time, where a call costs more than the
    arithmetic: here the running plane and the fit test of each neighbour (the same formulas as
    ``fits_plane``) are plain floats, on lists made once. ``coplanar_groups_reference`` keeps
    ``_Grower``; a test compares the two.
    """

    def __init__(self, tri, normals, areas, neighbours, tol, length):
        super().__init__(tri, normals, areas, neighbours, tol, length)
        # flat lists (triangle u at 9 u, normal and centroid at 3 u): nested ones cost 5x as much
        self._tri, self._normals = tri.ravel().tolist(), normals.ravel().tolist()
        self._areas, self._centroids = areas.tolist(), self.centroids.ravel().tolist()
        self._cos = math.cos(tol.coplanar_angle)
        self._eps = tol.coplanar_distance * length

    def run(self, candidates, labels, next_label, lonely=None):
        """As ``_Grower.run``, with Python lists for the bookkeeping."""
        self._done = (labels >= 0).tolist()
        alone = [False] * len(self._done) if lonely is None else lonely.tolist()
        for seed in candidates.tolist():
            if alone[seed] and not self._done[seed]:
                labels[seed] = next_label
                self._done[seed] = True
                next_label += 1
            while not self._done[seed]:
                members = self.settle(self.grow(seed, labels))
                labels[members] = next_label
                for m in members.tolist():
                    self._done[m] = True
                next_label += 1
        return next_label

    def grow(self, seed, labels):
        """Grow breadth-first from ``seed``, testing each triangle against the running plane."""
        done, tri, normals, areas, centroids = (self._done, self._tri, self._normals,
                                                self._areas, self._centroids)
        members, taken = [seed], {seed}
        a, i = areas[seed], 3 * seed
        w0, w1, w2 = a * normals[i], a * normals[i + 1], a * normals[i + 2]
        m0, m1, m2 = a * centroids[i], a * centroids[i + 1], a * centroids[i + 2]
        total = a
        queue = deque([seed])
        while queue:
            for u in self.neighbours[queue.popleft()]:
                if done[u] or u in taken:
                    continue
                scale = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
                n0, n1, n2 = w0 / scale, w1 / scale, w2 / scale
                c0, c1, c2 = m0 / total, m1 / total, m2 / total
                i, j = 3 * u, 9 * u
                x0, x1, x2 = normals[i], normals[i + 1], normals[i + 2]
                if x0 * n0 + x1 * n1 + x2 * n2 <= self._cos:
                    continue
                if max(abs((tri[j] - c0) * n0 + (tri[j + 1] - c1) * n1 + (tri[j + 2] - c2) * n2),
                       abs((tri[j + 3] - c0) * n0 + (tri[j + 4] - c1) * n1
                           + (tri[j + 5] - c2) * n2),
                       abs((tri[j + 6] - c0) * n0 + (tri[j + 7] - c1) * n1
                           + (tri[j + 8] - c2) * n2)) > self._eps:
                    continue
                members.append(u)
                taken.add(u)
                queue.append(u)
                a = areas[u]
                w0, w1, w2 = w0 + a * x0, w1 + a * x1, w2 + a * x2
                m0, m1, m2 = (m0 + a * centroids[i], m1 + a * centroids[i + 1],
                              m2 + a * centroids[i + 2])
                total += a
        return np.array(members, dtype=np.int64)

    def settle(self, members):
        """As ``_Grower.settle``; a small region that fits its own plane is told in Python floats."""
        if 1 < len(members) <= SCALAR_SETTLE and self._fits_own_plane(members.tolist()):
            return members
        return super().settle(members)

    def _fits_own_plane(self, members):
        """
        Return whether every member fits the members' plane (``group_planes``, ``fits_plane``).

        The same formulas; the three-term dot products are summed left to right, where numpy's
        ``einsum`` may take another order, so a triangle within an ulp of a tolerance may be
        told otherwise than by ``fits_plane`` (either answer meets the guarantee to rounding).
        """
        tri, normals, areas, centroids = self._tri, self._normals, self._areas, self._centroids
        w0 = w1 = w2 = m0 = m1 = m2 = total = 0.0
        for u in members:
            a, i = areas[u], 3 * u
            w0, w1, w2 = w0 + a * normals[i], w1 + a * normals[i + 1], w2 + a * normals[i + 2]
            m0, m1, m2 = (m0 + a * centroids[i], m1 + a * centroids[i + 1],
                          m2 + a * centroids[i + 2])
            total += a
        scale = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        n0, n1, n2 = w0 / scale, w1 / scale, w2 / scale
        c0, c1, c2 = m0 / total, m1 / total, m2 / total
        for u in members:
            i, j = 3 * u, 9 * u
            if normals[i] * n0 + normals[i + 1] * n1 + normals[i + 2] * n2 <= self._cos:
                return False
            for v in (j, j + 3, j + 6):
                if abs((tri[v] - c0) * n0 + (tri[v + 1] - c1) * n1
                       + (tri[v + 2] - c2) * n2) > self._eps:
                    return False
        return True


def lonely_triangles(tri, normals, areas, pairs, tol, length):
    """
    Return which triangles no neighbour over ``pairs`` fits as a face seeded by them, (t,) bool.

    The test is the first step of ``_ScalarGrower.grow`` from a seed s: each neighbour against
    the plane of s alone (its normal through its centroid), the same Python-float operations
    in the same order as numpy arrays, so that the verdicts are bitwise those of the growth. A
    lonely seed grows to itself alone: on curved scans 95 % or more of the region-grown faces
    are such single triangles, which ``run`` then labels without growing.

    Parameters
    ----------
    tri : (t, 3, 3) float
    normals : (t, 3) float
        Unit outward normals.
    areas : (t,) float
    pairs : (p, 2) int
        Neighbouring triangles (both directions are tested).

    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    seed = np.concatenate([pairs[:, 0], pairs[:, 1]])
    other = np.concatenate([pairs[:, 1], pairs[:, 0]])
    a = areas[seed]
    w = a[:, None] * normals[seed]
    n = w / norm(w)[:, None]  # ``dot`` and ``norm`` sum left to right, as the grower does
    c = (a[:, None] * tri.mean(axis=1)[seed]) / a[:, None]  # the grower's centroids
    fits = dot(normals[other], n) > math.cos(tol.coplanar_angle)
    offsets = dot(tri[other] - c[:, None, :], n[:, None, :])
    fits &= np.abs(offsets).max(axis=1) <= tol.coplanar_distance * length
    return np.bincount(seed[fits], minlength=len(tri)) == 0


def _neighbour_lists(pairs, count, allowed=None):
    """
    Return adjacency lists over ``pairs``, keeping only pairs inside the ``allowed`` mask.

    Each list holds a triangle's neighbours in the order of ``pairs`` (the order the growth
    visits them), built by one stable sort instead of a Python loop over the pairs.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if allowed is not None:
        pairs = pairs[allowed[pairs[:, 0]] & allowed[pairs[:, 1]]]
    source = np.concatenate([pairs[:, 0], pairs[:, 1]])
    target = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.lexsort((np.tile(np.arange(len(pairs)), 2), source))
    bounds = np.searchsorted(source[order], np.arange(count + 1)).tolist()
    flat = target[order].tolist()
    return [flat[bounds[k]:bounds[k + 1]] for k in range(count)]


def coplanar_groups_reference(mesh, tol, length):
    """
    Label triangles by planar face with region growing alone (the plain reference path).

    Returns
    -------
    (t,) int
        Group label per triangle (numbering arbitrary; ``planar_faces`` orders the faces).

    """
    tri = np.asarray(mesh.triangles, dtype=float)
    normals, areas = triangle_normals(mesh, tol, length)
    neighbours = _neighbour_lists(_angle_pairs(mesh, normals, tol), len(tri))
    labels = np.full(len(tri), -1, dtype=np.int64)
    _Grower(tri, normals, areas, neighbours, tol, length).run(_seed_order(areas), labels, 0)
    return labels


def coplanar_groups(mesh, tol, length):
    """
    Label triangles by planar face (fast path of ``coplanar_groups_reference``).

    Every component of the neighbour-angle graph is checked against its own plane at once
    (vectorized); only the components that fail are region-grown triangle by triangle. On meshes
    whose faces are planar to well within the tolerance both paths give the same partition.

    Returns
    -------
    (t,) int
        Group label per triangle (numbering arbitrary).

    """
    tri = np.asarray(mesh.triangles, dtype=float)
    normals, areas = triangle_normals(mesh, tol, length)
    pairs = _angle_pairs(mesh, normals, tol)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(tri), len(tri)))
    count, comp = connected_components(graph, directed=False)
    plane_normal, plane_centre = group_planes(tri, normals, areas, comp, count)
    ok = fits_plane(tri, normals, plane_normal[comp], plane_centre[comp], tol, length)
    bad_comp = np.bincount(comp[~ok], minlength=count) > 0
    labels = np.where(bad_comp[comp], -1, comp).astype(np.int64)
    if bad_comp.any():
        # grown on the failed components' triangles alone, renumbered in the same order (the
        # seed order and every neighbour list stay those of the whole mesh)
        grown = np.flatnonzero(bad_comp[comp])
        local = np.full(len(tri), -1, dtype=np.int64)
        local[grown] = np.arange(len(grown))
        pairs = local[pairs[bad_comp[comp[pairs[:, 0]]] & bad_comp[comp[pairs[:, 1]]]]]
        tri, normals, areas = tri[grown], normals[grown], areas[grown]
        neighbours = _neighbour_lists(pairs, len(grown))
        lonely = lonely_triangles(tri, normals, areas, pairs, tol, length)
        part = np.full(len(grown), -1, dtype=np.int64)
        _ScalarGrower(tri, normals, areas, neighbours, tol, length).run(
            _seed_order(areas), part, count, lonely)
        labels[grown] = part
    return labels


def planar_faces(mesh, tol, length):
    """
    Return the planar faces of a mesh, ordered by the module's stable rule.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Clean mesh (no zero-area triangles), consistently wound with outward normals.
    tol : Tolerances
        ``coplanar_angle``, ``coplanar_distance`` (fraction of ``length``), ``zero``.
    length : float
        Characteristic length L, mesh units.

    Returns
    -------
    tuple of PlanarFace
        Face i has ``index == i``; every triangle is in exactly one face.

    Examples
    --------
    >>> import trimesh
    >>> from formclosure_core.tolerances import DEFAULT_TOLERANCES
    >>> faces = planar_faces(trimesh.creation.box(), DEFAULT_TOLERANCES, 1.0)
    >>> len(faces), [round(f.area, 6) for f in faces[:2]]
    (6, [1.0, 1.0])

    """
    labels = coplanar_groups(mesh, tol, length)
    normals, areas = triangle_normals(mesh, tol, length)
    tri = np.asarray(mesh.triangles, dtype=float)
    groups = _ordered_groups(labels, areas, tri.mean(axis=1), tol, length)
    single = np.array([len(g) == 1 for g in groups], dtype=bool)
    faces = [None] * len(groups)
    if single.any():
        positions = np.flatnonzero(single)
        members = np.array([groups[i][0] for i in positions], dtype=np.int64)
        for i, face in zip(positions, triangle_faces(positions, members, mesh, normals, areas,
                                                     tol, length)):
            faces[i] = face
    for i in np.flatnonzero(~single):
        faces[i] = _build_face(int(i), mesh, groups[i], normals, areas, tol, length)
    return tuple(faces)


def _ordered_groups(labels, areas, centroids, tol, length):
    """Return member arrays of each label, sorted by the stable face ordering rule."""
    order = np.argsort(labels, kind='stable')
    splits = np.flatnonzero(np.diff(labels[order])) + 1
    groups = np.split(order, splits)
    keys = []
    for members in groups:
        area = areas[members].sum()
        centroid = (areas[members, None] * centroids[members]).sum(axis=0) / area
        rounded = np.round(centroid / (tol.coplanar_distance * length)).astype(np.int64)
        keys.append((-round(area / (tol.coplanar_distance * length ** 2)),
                     *rounded.tolist(), int(members.min())))
    ranking = sorted(range(len(groups)), key=keys.__getitem__)
    return [np.sort(groups[k]) for k in ranking]


def _build_face(index, mesh, members, normals, areas, tol, length):
    """Assemble one PlanarFace from its triangle indices (the plain path for any face)."""
    if len(members) == 1:
        normal = normals[members[0]]
    else:
        tri = np.asarray(mesh.triangles, dtype=float)[members]
        normal = group_planes(tri, normals[members], areas[members],
                              np.zeros(len(members), dtype=np.int64), 1)[0][0]
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)[members]
    loops = boundary_loops(faces)
    eps = tol.coplanar_distance * length
    outer, holes = _classify_loops(loops, vertices, normal)
    origin_vertex, axis1 = _frame_edge(outer, vertices, normal, eps)
    axes = np.stack([axis1, cross(normal, axis1), normal])
    origin = vertices[origin_vertex]
    ordered = [outer] + holes
    loops_3d = [vertices[lp] for lp in ordered]
    loops_2d = [(lp - origin) @ axes[:2].T for lp in loops_3d]
    G, h = hull_constraints(loops_2d[0])
    convex = not holes and bool(np.all(np.max(loops_2d[0] @ G.T - h, axis=1) >= -eps))
    tri = vertices[faces]
    centroid = (areas[members, None] * tri.mean(axis=1)).sum(axis=0) / areas[members].sum()
    return PlanarFace(index=index, normal=normal, origin=origin, axes=axes,
                      area=float(areas[members].sum()), centroid=centroid, triangles=members,
                      loops_3d=tuple(loops_3d), loops_2d=tuple(loops_2d), is_convex=convex,
                      G=G, h=h, loop_vertices=tuple(ordered))


def boundary_loops(faces):
    """
    Chain the boundary edges of a triangle set into closed loops.

    Parameters
    ----------
    faces : (k, 3) int
        Consistently wound triangles (vertex indices).

    Returns
    -------
    list of (q,) int
        Vertex index loops, each following the triangles' winding. A directed edge is on the
        boundary when its reverse is not in the set. At a vertex where several loops touch, the
        outgoing edge with the lowest end vertex index is taken first.

    """
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    forward = {tuple(e) for e in directed.tolist()}
    boundary = sorted(e for e in forward if (e[1], e[0]) not in forward)
    outgoing = {}
    for a, b in boundary:
        outgoing.setdefault(a, []).append(b)
    loops = []
    for start in sorted(outgoing):
        while outgoing.get(start):
            loop, current = [start], outgoing[start].pop(0)
            while current != start and outgoing.get(current):
                loop.append(current)
                current = outgoing[current].pop(0)
            loops.append(np.array(loop, dtype=np.int64))
    return loops


def signed_area(points_2d):
    """Return the shoelace signed area of a closed 2-D polygon (CCW positive)."""
    x, y = points_2d[:, 0], points_2d[:, 1]
    return 0.5 * float(np.sum(x * cyclic(y, 1) - cyclic(x, 1) * y))


def _classify_loops(loops, vertices, normal):
    """Split loops into the outer one (largest signed area about ``normal``) and holes."""
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    u = cross(normal, helper)
    u /= np.linalg.norm(u)
    basis = np.stack([u, cross(normal, u)])
    signed = [signed_area(vertices[lp] @ basis.T) for lp in loops]
    k = int(np.argmax(signed))
    holes = [lp for i, lp in enumerate(loops) if i != k]
    holes.sort(key=lambda lp: int(lp.min()))
    return loops[k], holes


def _corner_mask(points, eps):
    """
    Return which loop vertices are corners (not within ``eps`` of their neighbours' chord).

    ``points`` is ``(..., q, 3)``: one loop, or a batch of loops of equal length.
    """
    prev, nxt = cyclic(points, -1, axis=-2), cyclic(points, 1, axis=-2)
    chord = nxt - prev
    length = np.linalg.norm(chord, axis=-1)
    rel = points - prev
    t = np.einsum('...ij,...ij->...i', rel, chord) / np.where(length > 0.0, length ** 2, 1.0)
    off = np.linalg.norm(rel - t[..., None] * chord, axis=-1)
    straight = (length > 0.0) & (off <= eps) & (t > 0.0) & (t < 1.0)
    return ~straight


def _frame_edge(outer, vertices, normal, eps):
    """Return the origin vertex index and unit lambda1 axis by the frame rule."""
    points = vertices[outer]
    corners = outer[_corner_mask(points, eps)]
    if len(corners) < 3:
        corners = outer
    start, end = vertices[corners], vertices[cyclic(corners, 1)]
    direction = end - start
    direction -= np.outer(direction @ normal, normal)
    lengths = np.linalg.norm(direction, axis=1)
    tied = np.flatnonzero(lengths >= lengths.max() - eps)
    k = tied[np.argmin(corners[tied])]
    return int(corners[k]), direction[k] / lengths[k]


def _convex_corners(points_2d):
    """
    Return a closed 2-D outline's corners when it is convex, else None.

    Hand-written beside Qhull because a face outline is usually convex already, and Qhull's set-up
    costs more than the rest of a face. Corners: the vertices whose turn's sine (cross product
    over the product of the two edges' lengths) exceeds ``CONVEX_TURN`` in size; straighter
    vertices lie on an edge of the hull, where Qhull drops them too. Convex: every corner turns
    the same way, and the outline goes round once (total turning 2 pi).
    """
    points = np.asarray(points_2d, dtype=float)
    incoming = points - cyclic(points, -1)
    outgoing = cyclic(points, 1) - points
    turns = incoming[:, 0] * outgoing[:, 1] - incoming[:, 1] * outgoing[:, 0]
    scale = np.linalg.norm(incoming, axis=1) * np.linalg.norm(outgoing, axis=1)
    corner = np.abs(turns) > CONVEX_TURN * scale
    if corner.sum() < 3 or not (np.all(turns[corner] > 0) or np.all(turns[corner] < 0)):
        return None
    dots = np.einsum('ij,ij->i', incoming, outgoing)
    if abs(abs(np.arctan2(turns, dots).sum()) - 2.0 * np.pi) > 1e-6:
        return None  # a star-shaped or self-overlapping outline: not its own hull
    return points[corner]


def hull_constraints(points_2d):
    """
    Return the convex hull of 2-D points as ``G @ lam <= h``.

    Parameters
    ----------
    points_2d : (q, 2) float

    Returns
    -------
    G : (e, 2) float
        Unit outward edge normals, edges counter-clockwise starting at the hull vertex nearest
        to lam = (0, 0).
    h : (e,) float

    """
    if len(points_2d) == 3:  # a triangle is its own hull (and Qhull refuses thin ones)
        ring = np.asarray(points_2d, dtype=float)
    elif (corners := _convex_corners(points_2d)) is not None:
        ring = corners  # the outline is its own hull, without its straight vertices: no Qhull
    else:
        try:
            ring = points_2d[ConvexHull(points_2d).vertices]  # counter-clockwise in 2-D
        except QhullError:  # nearly collinear outline: joggled input, exact points kept
            ring = points_2d[ConvexHull(points_2d, qhull_options='QJ').vertices]
    if signed_area(ring) < 0.0:
        ring = ring[::-1]
    ring = cyclic(ring, int(np.argmin(np.linalg.norm(ring, axis=1))))
    d = cyclic(ring, 1) - ring
    length = np.linalg.norm(d, axis=1)
    # a repeated corner (a triangle with two equal vertices) is an edge of no length and no
    # direction: it bounds nothing, so it is dropped (rounding-sized ones too)
    keep = length > np.finfo(float).eps * max(1.0, float(np.abs(ring).max()))
    G = np.stack([d[keep, 1], -d[keep, 0]], axis=1) / length[keep, None]
    return G, np.einsum('ij,ij->i', G, ring[keep])


def triangle_faces(indices, members, mesh, normals, areas, tol, length):
    """
    Build single-triangle faces in one vectorized pass (fast path of ``_build_face``).

    Dense meshes of curved objects are mostly single-triangle faces, where the per-face plain path
    costs about a millisecond each. Triangles thinner than the corner tolerance go through the
    plain path, to keep one rule.

    Parameters
    ----------
    indices : (k,) int
        Face indices to give.
    members : (k,) int
        The triangle of each face.

    Returns
    -------
    list of PlanarFace

    """
    tris = np.asarray(mesh.faces, dtype=np.int64)[members]
    start = np.argmin(tris, axis=1)  # boundary_loops starts a loop at its lowest vertex
    loops = np.take_along_axis(tris, (start[:, None] + np.arange(3)) % 3, axis=1)
    points = np.asarray(mesh.vertices, dtype=float)[loops]
    n = normals[members]
    eps = tol.coplanar_distance * length
    direction = cyclic(points, 1, axis=1) - points
    direction -= np.einsum('kij,kj->ki', direction, n)[..., None] * n[:, None, :]
    lengths = np.linalg.norm(direction, axis=-1)
    tied = lengths >= lengths.max(axis=1, keepdims=True) - eps
    k = np.argmin(np.where(tied, loops, np.iinfo(np.int64).max), axis=1)
    rows = np.arange(len(members))
    axis1 = direction[rows, k] / lengths[rows, k][:, None]
    axes = np.stack([axis1, cross(n, axis1), n], axis=1)
    origin = points[rows, k]
    lam = np.einsum('kqj,kaj->kqa', points - origin[:, None, :], axes[:, :2])
    ring = lam[rows[:, None], (k[:, None] + np.arange(3)) % 3]
    d = cyclic(ring, 1, axis=1) - ring
    G = np.stack([d[..., 1], -d[..., 0]], axis=-1) / np.linalg.norm(d, axis=-1)[..., None]
    h = np.einsum('kij,kij->ki', G, ring)
    thin = ~_corner_mask(points, eps).all(axis=1)
    out = []
    for r in range(len(members)):
        if thin[r]:
            out.append(_build_face(int(indices[r]), mesh, members[r:r + 1], normals, areas, tol,
                                   length))
            continue
        out.append(PlanarFace(index=int(indices[r]), normal=n[r], origin=origin[r], axes=axes[r],
                              area=float(areas[members[r]]), centroid=points[r].mean(axis=0),
                              triangles=members[r:r + 1], loops_3d=(points[r],),
                              loops_2d=(lam[r],), is_convex=True, G=G[r], h=h[r],
                              loop_vertices=(loops[r],)))
    return out
