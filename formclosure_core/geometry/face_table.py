"""
The planar faces of a mesh built in bulk, as a lazy table (fast path of ``faces.planar_faces``).

Scans and decompositions have thousands of small faces (single triangles, quads of two
triangles), for which the per-face path (``faces._build_face``: boundary loops in Python, a frame,
a hull) costs about a millisecond each, and even making a ``PlanarFace`` costs tens of
microseconds. Here every step runs on arrays over all faces at once:

- the stable order of ``faces.planar_faces`` from the groups' areas, centroids and smallest
  triangles (one ``lexsort``);
- the boundary: a directed edge is on it when its reverse lies in no triangle of the same face;
  each boundary vertex has one outgoing edge on a simple face, so the loop is walked by following
  the edge that starts where the last one ended, for all faces with q boundary edges at once,
  from the face's lowest vertex (as ``faces.boundary_loops`` starts);
- the frame (the longest edge, ties to the lowest start vertex), face coordinates, the hull's
  edge constraints and the convexity flag, per bucket of faces with the same q.

A face takes this path when its outline is one simple loop of at most ``MAX_BULK_EDGES`` corners
that turns counter-clockwise at every vertex by more than the corner tolerance (a convex polygon
without straight vertices: every triangle and nearly every quad of a scan). Any other face (a
hole, a straight vertex to merge, a non-convex outline) is built by ``faces._build_face``, the
reference for every field, so both give the same faces. ``FaceTable`` keeps the faces' normals,
origins, areas and centroids as arrays and makes each ``PlanarFace`` on first access.
"""

from collections.abc import Sequence

import numpy as np

from formclosure_core.geometry.faces import (_build_face, _corner_mask, coplanar_groups,
                                             CONVEX_TURN, group_planes, PlanarFace,
                                             triangle_normals)
from formclosure_core.geometry.vectors import cross, cyclic, dot, norm

# ``_wrapped_hulls``: a point at most this times the outline's size to the right of a hull edge
# lies on it (rounding: 64 units in the last place, about Qhull's own precision in 2-D).
WRAP_ROUNDING = 64.0 * np.finfo(float).eps
# Faces whose outline has more edges than this take the per-face path: the loop walk costs one
# array step per edge for every face of a bucket, and such faces are few.
MAX_BULK_EDGES = 32


class FaceTable(Sequence):
    """
    The planar faces of a mesh, index i at position i, made on first access.

    Attributes
    ----------
    normals, origins, centroids : (F, 3) float
        Outward unit normal, frame origin (a vertex) and area centroid of each face, object frame.
    areas : (F,) float
        Mesh units squared.
    triangle_face : (T,) int
        Face index of each mesh triangle.

    """

    def __init__(self, arrays, batches, built):
        for name in ('normals', 'origins', 'centroids', 'areas', 'triangle_face'):
            setattr(self, name, _readonly(arrays[name]))
        self._members = _readonly(arrays['members'])  # triangles by face, ascending in each
        self._starts = arrays['starts']
        self._batches = batches  # dicts of (k, ...) arrays, one per loop length q
        self._where = arrays['where']  # (F, 2): batch and row, batch -1 for ``built``
        self._faces = [None] * len(self.areas)
        for face in built:
            self._faces[face.index] = face

    def __len__(self):
        return len(self._faces)

    @property
    def nbytes(self):
        """Return the bytes of the table's arrays and of its per-face-path faces' arrays."""
        arrays = [self.normals, self.origins, self.centroids, self.areas, self.triangle_face,
                  self._members, self._starts, self._where]
        arrays += [a for batch in self._batches for a in batch.values()]
        # the per-face-path faces by index (iterating ``_where``'s rows cost 13 ms on 9,000 faces)
        built = sum(self._faces[i].nbytes for i in np.flatnonzero(self._where[:, 0] < 0).tolist())
        return int(sum(a.nbytes for a in arrays) + built)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return tuple(self[i] for i in range(*index.indices(len(self))))
        index = range(len(self))[index]  # negative indices; IndexError beyond
        face = self._faces[index]
        if face is None:
            face = self._faces[index] = self._make(index)
        return face

    def _make(self, index):
        """Return the PlanarFace of a bulk-built face from its batch's arrays."""
        batch, row = self._batches[self._where[index, 0]], self._where[index, 1]
        triangles = self._members[self._starts[index]:self._starts[index + 1]]
        return PlanarFace.from_arrays(
            index=index, normal=self.normals[index], origin=self.origins[index],
            axes=batch['axes'][row], area=float(self.areas[index]),
            centroid=self.centroids[index], triangles=triangles,
            loops_3d=(batch['points'][row],), loops_2d=(batch['lam'][row],),
            is_convex=bool(batch['is_convex'][row]),
            G=batch['G'][row], h=batch['h'][row], loop_vertices=(batch['loops'][row],),
            edges=batch['edges'][row])


def face_table(mesh, tol, length):
    """
    Return the planar faces of a mesh as a ``FaceTable`` (the faces of ``faces.planar_faces``).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Clean mesh (no zero-area triangles), consistently wound with outward normals.
    tol : Tolerances
    length : float
        Characteristic length L, mesh units.

    Returns
    -------
    FaceTable

    Examples
    --------
    >>> import trimesh
    >>> from formclosure_core.tolerances import DEFAULT_TOLERANCES
    >>> faces = face_table(trimesh.creation.box(), DEFAULT_TOLERANCES, 1.0)
    >>> len(faces), [round(f.area, 6) for f in faces[:2]]
    (6, [1.0, 1.0])

    """
    labels = coplanar_groups(mesh, tol, length)
    normals, areas = triangle_normals(mesh, tol, length)
    tri = np.asarray(mesh.triangles, dtype=float)
    face_of, count = _stable_order(labels, areas, tri.mean(axis=1), tol, length)
    members = np.lexsort((np.arange(len(face_of)), face_of))  # by face, ascending in each
    starts = np.searchsorted(face_of[members], np.arange(count + 1))
    arrays = _face_arrays(tri, normals, areas, face_of, members, starts, count)
    arrays.update(triangle_face=face_of, members=members, starts=starts)
    loops = boundary_loops_of_faces(np.asarray(mesh.faces, dtype=np.int64), face_of, count)
    vertices = np.asarray(mesh.vertices, dtype=float)
    batches, where = [], np.full((count, 2), -1, dtype=np.int64)
    for _, (indices, loop) in sorted(loops.items()):
        for rows, batch in _bulk_frames(vertices[loop], loop, arrays['normals'][indices],
                                        tol.coplanar_distance * length):
            where[indices[rows], 0] = len(batches)
            where[indices[rows], 1] = np.arange(len(rows))
            arrays['origins'][indices[rows]] = batch.pop('origin')
            batches.append({name: _readonly(value) for name, value in batch.items()})
    arrays['where'] = where
    rest = np.flatnonzero(where[:, 0] < 0)
    built = [_build_face(int(i), mesh, members[starts[i]:starts[i + 1]], normals, areas, tol,
                         length) for i in rest]
    for face in built:  # the reference's own plane and frame origin for these faces
        arrays['normals'][face.index] = face.normal
        arrays['origins'][face.index] = face.origin
    return FaceTable(arrays, batches, built)


def _stable_order(labels, areas, centroids, tol, length):
    """Return each triangle's face index by ``faces.planar_faces``'s ordering rule, and F."""
    groups, label_of = np.unique(labels, return_inverse=True)
    count = len(groups)
    area = np.bincount(label_of, weights=areas, minlength=count)
    moment = np.stack([np.bincount(label_of, weights=areas * centroids[:, k], minlength=count)
                       for k in range(3)], axis=1)
    rounded = np.round(moment / area[:, None] / (tol.coplanar_distance * length))
    smallest = np.full(count, len(labels), dtype=np.int64)
    np.minimum.at(smallest, label_of, np.arange(len(labels)))
    ranking = np.lexsort((smallest, rounded[:, 2], rounded[:, 1], rounded[:, 0],
                          -np.round(area / (tol.coplanar_distance * length ** 2))))
    rank = np.empty(count, dtype=np.int64)
    rank[ranking] = np.arange(count)
    return rank[label_of], count


def _face_arrays(tri, normals, areas, face_of, members, starts, count):
    """Return each face's plane normal, area and area centroid (as the per-face path has them)."""
    plane, _ = group_planes(tri[members], normals[members], areas[members], face_of[members],
                            count)
    single = np.diff(starts) == 1
    plane[single] = normals[members[starts[:-1][single]]]  # a triangle's own normal, exactly
    area = np.bincount(face_of, weights=areas, minlength=count)
    centre = tri.mean(axis=1)
    centroid = np.stack([np.bincount(face_of, weights=areas * centre[:, k], minlength=count)
                         for k in range(3)], axis=1) / area[:, None]
    return {'normals': plane, 'areas': area, 'centroids': centroid,
            'origins': np.zeros((count, 3))}


def boundary_loops_of_faces(triangles, face_of, count):
    """
    Return the outline of every simple face: {q: (faces (k,), vertex loops (k, q))}.

    A face is simple when each of its boundary vertices starts exactly one boundary edge and the
    edges form one loop of at most ``MAX_BULK_EDGES``; the loop starts at its lowest vertex and
    follows the triangles' winding.
    """
    directed = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    owner = np.tile(face_of, 3)
    span = int(triangles.max()) + 1
    key = directed[:, 0] * span + directed[:, 1]
    order = np.argsort(key, kind='stable')
    sorted_key = key[order]
    reverse = directed[:, 1] * span + directed[:, 0]
    at = np.minimum(np.searchsorted(sorted_key, reverse), len(key) - 1)
    interior = (sorted_key[at] == reverse) & (owner[order[at]] == owner)
    simple = np.ones(count, dtype=bool)
    repeated = np.flatnonzero(sorted_key[1:] == sorted_key[:-1])  # a non-manifold edge
    simple[owner[order[np.concatenate([repeated, repeated + 1])]]] = False
    edge = np.flatnonzero(~interior)
    start_key = owner[edge] * span + directed[edge, 0]
    by_start = np.argsort(start_key, kind='stable')
    edge, start_key = edge[by_start], start_key[by_start]
    simple[owner[edge[np.flatnonzero(start_key[1:] == start_key[:-1])]]] = False
    end_key = owner[edge] * span + directed[edge, 1]
    follow = np.minimum(np.searchsorted(start_key, end_key), len(edge) - 1)
    simple[owner[edge[start_key[follow] != end_key]]] = False
    first = np.searchsorted(owner[edge], np.arange(count))
    q = np.bincount(owner[edge], minlength=count)
    simple &= (q >= 3) & (q <= MAX_BULK_EDGES)
    loops = {}
    for size in np.unique(q[simple]):
        indices = np.flatnonzero(simple & (q == size))
        walk = np.empty((len(indices), size), dtype=np.int64)
        walk[:, 0] = first[indices]
        for step in range(1, size):
            walk[:, step] = follow[walk[:, step - 1]]
        closed = (follow[walk[:, -1]] == walk[:, 0]) & np.all(walk[:, 1:] != walk[:, :1], axis=1)
        indices, walk = indices[closed], walk[closed]
        loops[int(size)] = (indices, directed[edge[walk], 0])
    return loops


def _bulk_frames(points, loops, normals, eps):
    """
    Return the frame fields of faces with one loop each, in batches of equal hull size.

    Parameters
    ----------
    points : (k, q, 3) float
        Each face's outline (``boundary_loops_of_faces``), object frame.
    loops : (k, q) int
        Its mesh vertex indices.
    normals : (k, 3) float
        Outward plane normals.
    eps : float
        Mesh units: ``tol.coplanar_distance * L``.

    Returns
    -------
    list of (rows (n,) int, dict of (n, ...) arrays)
        ``axes``, ``points``, ``lam``, ``G``, ``h``, ``loops``, ``edges`` as ``PlanarFace`` has
        them, and ``origin``, for the rows (of the k faces) that this path is exact for: the
        outline convex and counter-clockwise (``faces.hull_constraints`` takes its corners as the
        hull, without Qhull: a non-convex face needs Qhull and takes the per-face path), every
        vertex within ``eps`` of the hull. Fewer than three corners (a face not much larger than
        ``eps``): every vertex is one, as in ``faces._frame_edge``.

    """
    rows = np.arange(len(loops))
    if points.shape[1] == 3:  # a triangle: three corners, or fewer and then all three
        corner = np.ones(loops.shape, dtype=bool)
    else:
        corner = _corner_mask(points, eps)
        corner = np.where(corner.sum(axis=1, keepdims=True) >= 3, corner, True)  # as reference
    following = cyclic(points, 1, axis=1) if corner.all() else _cyclic_next(points, corner)
    k = _frame_corner(points, following, loops, normals, corner, eps)
    axis1 = following[rows, k] - points[rows, k]
    axis1 -= dot(axis1, normals)[:, None] * normals
    axis1 /= norm(axis1)[:, None]
    axes = np.stack([axis1, cross(normals, axis1), normals], axis=1)
    origin = points[rows, k]
    lam = np.matmul(points - origin[:, None, :], axes[:, :2].transpose(0, 2, 1))
    ring, size = _hull_rings(lam, k)
    edges = np.stack([lam, cyclic(lam, 1, axis=1)], axis=2)
    fields = {'axes': axes, 'points': points, 'lam': lam, 'loops': loops, 'edges': edges,
              'origin': origin}
    out = []
    for e in np.unique(size[size >= 3]):
        chosen = np.flatnonzero(size == e)
        G, h, convex = _hull_rows(lam[chosen], ring[chosen, :e], eps)
        batch = {name: value[chosen] for name, value in fields.items()}
        batch.update(G=G, h=h, is_convex=convex)
        out.append((chosen, batch))
    return out


def _hull_rings(lam, k):
    """
    Return the convex hull of every outline as loop positions, counter-clockwise, and its size.

    As ``faces.hull_constraints``: a convex outline (every turn counter-clockwise or straight,
    total turning 2 pi) is its own hull without its straight vertices (turn sine at most
    ``CONVEX_TURN``), started at the origin (position ``k``); any other counter-clockwise
    outline is wrapped (``_wrapped_hulls``). Size 0 marks an outline this path does not take
    (clockwise, or a hull of fewer than three corners).
    """
    n, q = lam.shape[:2]
    incoming = lam - cyclic(lam, -1, axis=1)
    outgoing = cyclic(lam, 1, axis=1) - lam
    turns = incoming[..., 0] * outgoing[..., 1] - incoming[..., 1] * outgoing[..., 0]
    scale = norm(incoming) * norm(outgoing)
    corner = np.abs(turns) > CONVEX_TURN * scale  # ``faces._convex_corners``'s corners
    winding = np.arctan2(turns, dot(incoming, outgoing)).sum(axis=1)
    ccw = np.abs(winding - 2.0 * np.pi) <= 1e-6
    convex = ccw & np.all(~corner | (turns > 0.0), axis=1) & corner[np.arange(n), k]
    ring = np.zeros((n, q), dtype=np.int64)
    size = np.where(convex, corner.sum(axis=1), 0)
    positions = np.where(corner, np.arange(q), 3 * q)  # 3 q: no corner, sorted last
    positions = np.sort(np.where(positions >= k[:, None], positions, positions + q), axis=1) % q
    ring[convex] = positions[convex]  # corners in loop order from the origin, then filler
    wrap = np.flatnonzero(ccw & ~convex)
    if len(wrap):
        ring[wrap], size[wrap] = _wrapped_hulls(lam[wrap])
    return ring, np.where(size >= 3, size, 0)


def _wrapped_hulls(points):
    """
    Return the convex hull of each point set by gift wrapping, all sets at once.

    Hand-written beside Qhull (``faces.hull_constraints``'s path for a non-convex outline)
    because Qhull's set-up costs more than the rest of a small face, once per face; here one
    array step per hull vertex serves every face. Point m is on the left of (or on) the line
    from the current vertex to p when it is at most ``WRAP_ROUNDING`` times the points' size to
    its right (rounding, as Qhull's own precision: a corner farther out is kept); the next vertex
    is the farthest p with every point so (points on an edge are no corners, as in Qhull). The
    hull starts at the vertex nearest to lam = (0, 0), counter-clockwise.

    Parameters
    ----------
    points : (n, q, 2) float

    Returns
    -------
    ring : (n, q) int
        Hull vertex positions, the first ``size`` of each row.
    size : (n,) int
        Hull vertices (0 where the wrap did not close within q steps).

    """
    n, q = points.shape[:2]
    rows = np.arange(n)
    start = np.lexsort((points[..., 1], points[..., 0]), axis=-1)[:, 0]  # lowest x, then y
    ring = np.zeros((n, q), dtype=np.int64)
    size = np.zeros(n, dtype=np.int64)
    current = start.copy()
    size_of = np.abs(points).max(axis=(1, 2))
    wrapping = rows  # the sets whose wrap has not closed: each step works on these alone
    for step in range(q):
        if not len(wrapping):
            break
        ring[wrapping, step] = current[wrapping]
        sets = points[wrapping]
        d = sets - sets[np.arange(len(wrapping)), current[wrapping]][:, None, :]
        length = norm(d)
        area = (d[:, :, None, 0] * d[:, None, :, 1] - d[:, :, None, 1] * d[:, None, :, 0])
        left = area >= -WRAP_ROUNDING * size_of[wrapping, None, None] * length[:, :, None]
        valid = np.all(left, axis=2) & (length > 0.0)
        following = np.argmax(np.where(valid, length, -1.0), axis=1)
        closed = (following == start[wrapping]) & valid.any(axis=1)
        size[wrapping[closed]] = step + 1
        current[wrapping] = following
        wrapping = wrapping[~closed]
    nearest = np.argmin(np.where(np.arange(q) < size[:, None],
                                 norm(points[rows[:, None], ring]), np.inf), axis=1)
    shift = (nearest[:, None] + np.arange(q)) % np.maximum(size, 1)[:, None]
    return np.take_along_axis(ring, shift, axis=1), size


def _frame_corner(points, following, loops, normals, corner, eps):
    """
    Return the position of each face's frame origin in its loop, (k,) int.

    As ``faces._frame_edge``: the corner starting the longest corner-to-corner edge (lengths in
    the plane; within ``eps`` of the longest tie, and the lowest mesh vertex index wins).
    ``following`` is the next corner's point at every loop position (``_cyclic_next``).
    """
    direction = following - points
    direction -= dot(direction, normals[:, None, :])[..., None] * normals[:, None, :]
    lengths = np.where(corner, norm(direction), -np.inf)
    tied = corner & (lengths >= lengths.max(axis=1, keepdims=True) - eps)
    return np.argmin(np.where(tied, loops, np.iinfo(np.int64).max), axis=1)


def _cyclic_next(points, corner):
    """Return, at every loop position, the point of the next corner after it (cyclically)."""
    q = corner.shape[1]
    position = np.where(corner, np.arange(q), 2 * q)
    doubled = np.concatenate([position, np.where(corner, np.arange(q) + q, 2 * q)], axis=1)
    after = np.minimum.accumulate(doubled[:, ::-1], axis=1)[:, ::-1]  # first corner at or after
    following = np.concatenate([after[:, 1:], np.full((len(corner), 1), 2 * q)], axis=1)[:, :q]
    return np.take_along_axis(points, (following % q)[..., None], axis=1)


def _hull_rows(lam, ring, eps):
    """
    Return ``G``, ``h`` (the hull's edges from ``ring``'s first vertex, as
    ``faces.hull_constraints``) and the reference's convex flag: every loop vertex within ``eps``
    of the hull's boundary.
    """
    ring = np.take_along_axis(lam, ring[..., None], axis=1)
    d = cyclic(ring, 1, axis=1) - ring
    G = np.stack([d[..., 1], -d[..., 0]], axis=-1) / norm(d)[..., None]
    h = dot(G, ring)
    inside = np.matmul(lam, G.transpose(0, 2, 1)) - h[:, None, :]
    return G, h, np.all(inside.max(axis=2) >= -eps, axis=1)


def _readonly(array):
    """Return ``array`` marked read-only (no copy)."""
    array = np.asarray(array)
    array.setflags(write=False)
    return array
