"""
The object model: a clean mesh with its planar faces, centre of mass and characteristic length.

Everything is in the object frame (the mesh's own frame), mesh units. The object is the rigid body
of a mesh file (``pieces.Body``). The centre of mass is that of its solid (uniform density: the
united closed pieces) when it has one; otherwise it is the area-weighted centroid of the surface
and a warning says so. A caller may override it. The characteristic length L is the radius of the
smallest sphere about the centre of mass that contains every vertex (the largest vertex distance
from it); it divides torques in wrenches and scales the geometric tolerances.

Closest points are computed with trimesh's vectorized point-triangle routine
(``trimesh.triangles.closest_point``) against the triangles that bounds cannot rule out (the
plane's and a bounding sphere's distance), found with scipy k-d trees of the triangle centres;
``trimesh.proximity.closest_point`` needs rtree, which is not a dependency.
``closest_point_reference`` uses trimesh's naive routine (one point at a time) and is the
reference the fast path is tested against; ``_closest_block_bounds`` (every triangle's bounds)
the plain path of the candidate search.
"""

from dataclasses import dataclass, field, replace
from functools import cached_property
import math
import numbers
from typing import Optional

import numpy as np
from scipy.optimize import nnls
from scipy.spatial import cKDTree
import trimesh

from formclosure_core.errors import AmbiguousFace, InvalidParameter, UnknownFace
from formclosure_core.geometry.face_table import face_table, FaceTable
from formclosure_core.geometry.mesh_io import load_body, prepare_body
from formclosure_core.geometry.pieces import Body, PieceRules
from formclosure_core.geometry.vectors import cross, dot, norm
from formclosure_core.problem import unit_vector
from formclosure_core.tolerances import DEFAULT_TOLERANCES, Tolerances

# ``ObjectModel.nbytes``: the memory of one face object beyond its arrays, bytes (a frozen
# dataclass of 14 fields, its tuples and array views: 1.73 kB a face, measured with tracemalloc
# over the 4,608 faces of a torus; the whole estimate was then within 9 % of the traced memory).
FACE_OVERHEAD = 1800
# Point-triangle pairs handled per vectorized batch in ``closest_point`` (bounds memory to about
# 100 MB of temporaries; a performance knob, not a tolerance).
CLOSEST_POINT_BATCH = 1 << 18
# ``ObjectModel._triangle_index``: triangles are put in classes of bounding radius within this
# factor of each other, at most ``RADIUS_CLASSES`` of them (performance knobs: a ball query is as
# wide as its class's largest triangle).
RADIUS_CLASS = 4.0
RADIUS_CLASSES = 6
# ``select_face``: faces whose normal's cosine with the selector's is below cos(angle) by more than
# this are not candidates, without their arccos (far above the rounding of a cosine).
SELECTOR_SLACK = 1e-9

SURFACE_COM_WARNING = ('mesh is not closed (watertight): the centre of mass is the area-weighted '
                       'centroid of the surface, not of a solid; pass center_of_mass to override')
OPEN_MESH_WARNING = ('mesh is not closed (watertight): outward normals follow the triangle '
                     'winding, oriented by a guess')


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """
    A polyhedral object ready for grasp computations.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        Clean mesh, object frame, mesh units; triangle normals point out.
    faces : FaceTable or tuple of PlanarFace
        Face i at position i (a ``face_table.FaceTable`` when loaded: its faces are made on
        first access).
    center_of_mass : (3,) float
        Object frame, mesh units.
    characteristic_length : float
        L, mesh units: the largest distance from the centre of mass to a vertex.
    watertight : bool
        Closed, consistently wound, positive volume.
    warnings : tuple of str
        To be copied into every result computed with this object.
    source : str
        File path, or ``'<memory>'``.
    tol : Tolerances
        The tolerances the faces were built with; also used by ``closest_point`` and
        ``select_face``.
    triangle_face : (t,) int
        Face index of each mesh triangle.
    body : pieces.Body, optional
        The rigid body the mesh came from (shells, open pieces, the pieces as given).

    """

    mesh: trimesh.Trimesh
    faces: tuple
    center_of_mass: np.ndarray
    characteristic_length: float
    watertight: bool
    warnings: tuple
    source: str
    tol: Tolerances = DEFAULT_TOLERANCES
    triangle_face: np.ndarray = field(default=None, repr=False)
    body: Optional[Body] = field(default=None, repr=False)

    def __post_init__(self):
        com = np.array(self.center_of_mass, dtype=float)
        com.setflags(write=False)
        object.__setattr__(self, 'center_of_mass', com)
        object.__setattr__(self, 'warnings', tuple(self.warnings))
        table = self.faces if isinstance(self.faces, FaceTable) else None
        if table is None:
            object.__setattr__(self, 'faces', tuple(self.faces))
        if self.triangle_face is not None:
            lookup = np.array(self.triangle_face, dtype=np.int64)
        elif table is not None:
            lookup = np.array(table.triangle_face)
        else:
            lookup = np.full(len(self.mesh.faces), -1, dtype=np.int64)
            for face in self.faces:
                lookup[face.triangles] = face.index
        lookup.setflags(write=False)
        object.__setattr__(self, 'triangle_face', lookup)
        if table is not None:  # the table's arrays: no face is made to read its plane
            planes = np.hstack([table.origins, table.normals])
        else:
            planes = np.array([np.concatenate([face.origin, face.normal]) for face in self.faces],
                              dtype=float).reshape(-1, 6)
        planes.setflags(write=False)
        object.__setattr__(self, '_planes', planes)  # (F, 6): origin, outward normal per face

    def __repr__(self):
        return (f'ObjectModel(source={self.source!r}, faces={len(self.faces)}, '
                f'watertight={self.watertight}, L={self.characteristic_length:.6g})')

    @property
    def nbytes(self):
        """
        Return an estimate of the model's memory, bytes (what ``MeshCache`` counts).

        The arrays of its meshes (the surface, the solid, the pieces as given) and of its faces
        (a ``FaceTable``'s, or every face's), and about ``FACE_OVERHEAD`` bytes a face object.
        """
        meshes = [self.mesh]
        if self.body is not None:
            meshes += [m for m in (self.body.solid, self.body.source) if m is not None]
        total = sum(_mesh_nbytes(m) for m in {id(m): m for m in meshes}.values())
        total += self.triangle_face.nbytes + self._planes.nbytes
        if isinstance(self.faces, FaceTable):
            total += self.faces.nbytes
        else:
            total += sum(face.nbytes for face in self.faces)
        return int(total + FACE_OVERHEAD * len(self.faces))

    def face_of_triangle(self, tri_index):
        """
        Return the face index of mesh triangle(s).

        Parameters
        ----------
        tri_index : int or (n,) int

        Returns
        -------
        int or (n,) int

        """
        result = self.triangle_face[np.asarray(tri_index, dtype=np.int64)]
        return int(result) if np.ndim(result) == 0 else result

    def with_center_of_mass(self, center):
        """
        Return this model with another centre of mass (object frame, mesh units).

        L follows the same rule (the largest vertex distance from the centre of mass), and the
        warning that the centre is only the surface centroid is dropped; the faces are kept.

        Raises
        ------
        InvalidParameter
            When ``center`` is not a finite 3-vector, or every vertex is at it.

        """
        com = _as_points(center)[0]
        length = float(np.linalg.norm(np.asarray(self.mesh.vertices) - com, axis=1).max())
        if not length > 0.0:
            raise InvalidParameter('center_of_mass: every vertex is at the centre of mass')
        com.setflags(write=False)
        warnings = tuple(w for w in self.warnings if w != SURFACE_COM_WARNING)
        return replace(self, center_of_mass=com, characteristic_length=length,
                       warnings=warnings)

    def contact_normal(self, position, face_index, given=None, what='contact'):
        """
        Return the outward unit normal of a contact at ``position`` on face ``face_index``.

        Without ``given`` it is the face's normal. A given normal (outward, unit within
        ``tol.unit_normal``) must lie in the surface's outward normal cone at the position: a
        nonnegative combination of the normals of the faces within ``tol.on_surface_distance * L``
        (one face inside it, several on an edge or a vertex), within ``tol.face_selector_angle``.
        A flipped or tangential normal would make the fingertip pull or slide, not push.

        Raises
        ------
        InvalidParameter
            When the given normal is not unit, or not an outward normal of the surface there.

        """
        face = self.faces[int(face_index)]
        if given is None:
            return face.normal
        normal = unit_vector(given, f'{what} normal', self.tol)
        point = _as_points(position)[0]
        limit = self.tol.on_surface_distance * self.characteristic_length
        near = [self.faces[i].normal for i in self.faces_near(point, limit)] or [face.normal]
        _, residual = nnls(np.array(near).T, normal)
        if residual > math.sin(self.tol.face_selector_angle):
            raise InvalidParameter(
                f'{what} normal {np.round(normal, 6).tolist()} is not an outward normal of the '
                f'surface at {point.tolist()} (face {face.index} has outward normal '
                f'{np.round(face.normal, 6).tolist()})')
        return normal

    def faces_near(self, point, limit):
        """
        Return the indices of the faces within ``limit`` (mesh units) of a 3-D point, ascending.

        The plane offsets of all faces are computed at once (a face is never nearer than its
        plane); only faces whose plane is within ``limit`` get the exact ``face_distance``.
        """
        point = _as_points(point)[0]
        offsets = np.abs(np.einsum('fk,fk->f', point - self._planes[:, :3], self._planes[:, 3:]))
        return [int(i) for i in np.flatnonzero(offsets <= limit)
                if face_distance(self.faces[i], point) <= limit]

    def closest_point(self, points):
        """
        Return the closest surface point, its distance and its face for each query point.

        Parameters
        ----------
        points : (n, 3) or (3,) float
            Object frame, mesh units.

        Returns
        -------
        closest : (n, 3) float
            Nearest points on the surface.
        distance : (n,) float
            Mesh units, >= 0.
        face_index : (n,) int
            Planar face of the nearest point. Where several faces are within
            ``tol.coplanar_distance * L`` of the nearest distance (a point nearest to an edge
            between faces), the lowest face index wins; the returned point may then lie on the
            neighbouring face, within that tolerance of the chosen one.

        """
        points = _as_points(points)
        triangles = np.asarray(self.mesh.triangles, dtype=float)
        closest = np.empty_like(points)
        distance = np.empty(len(points))
        face_index = np.empty(len(points), dtype=np.int64)
        step = max(1, CLOSEST_POINT_BATCH // len(triangles))
        for start in range(0, len(points), step):
            block = slice(start, start + step)
            closest[block], distance[block], face_index[block] = self._closest_block(
                triangles, points[block])
        return closest, distance, face_index

    def distance_to_pieces(self, points):
        """
        Return the distance of each point to the file's pieces as given, before the union.

        A point on a piece but off the outer surface lies inside the united body: on a face
        that the union or the closing of a slit removed (``pieces``). For a file of one piece
        this is the distance to the surface.

        Returns
        -------
        (n,) float
            Mesh units.

        """
        points = _as_points(points)
        source = self.mesh if self.body is None or self.body.source is None else self.body.source
        triangles = np.asarray(source.triangles, dtype=float)
        step = max(1, CLOSEST_POINT_BATCH // len(triangles))
        distance = np.empty(len(points))
        for start in range(0, len(points), step):
            block = points[start:start + step]
            n, t = len(block), len(triangles)
            feet = trimesh.triangles.closest_point(
                np.broadcast_to(triangles, (n, t, 3, 3)).reshape(-1, 3, 3),
                np.repeat(block, t, axis=0)).reshape(n, t, 3)
            distance[start:start + step] = np.linalg.norm(feet - block[:, None], axis=-1).min(1)
        return distance

    def _closest_block(self, triangles, points):
        """
        Return ``closest_point``'s outputs for one batch of points.

        Exact point-triangle distances are computed only for the triangles that a lower bound
        cannot rule out: those within the tie tolerance of an upper bound (the distance to the
        nearest triangle centre, a point of that triangle, ``_triangle_index``) by the
        distance to their bounding sphere, found by ball queries of k-d trees of the triangle
        centres (one tree per class of radii), then narrowed by the plane's and the sphere's
        distance. Every triangle that could be nearest, or tie with the nearest, is among them
        (any upper bound keeps them), so the answer is the one all triangles give, at a few
        triangles' cost. ``_closest_block_bounds`` is the plain path (the bounds of every
        triangle).
        """
        rows, tris = self._candidates(triangles, points)
        return self._nearest_of(triangles, points, rows, tris)

    def _candidates(self, triangles, points):
        """Return (point row, triangle) pairs that may be nearest, sorted by row then triangle."""
        centres, radii, normals, offsets = self._triangle_bounds
        everything, classes = self._triangle_index
        tie = self.tol.coplanar_distance * self.characteristic_length
        # a triangle's centre (its centroid) is a point of it: the distance to the nearest centre
        # bounds the distance to the surface from above, and the ball queries below find only
        # the triangles whose bounding spheres come within it
        reach, _ = everything.query(points, k=1)
        upper = np.asarray(reach, dtype=float).reshape(len(points))
        rows, tris = [], []
        for tree, members, radius in classes:
            hits = tree.query_ball_point(points, upper + tie + radius, return_sorted=False)
            counts = [len(h) for h in hits]
            rows.append(np.repeat(np.arange(len(points)), counts))
            tris.append(members[np.concatenate(hits).astype(np.int64)] if sum(counts)
                        else np.zeros(0, dtype=np.int64))
        rows, tris = np.concatenate(rows), np.concatenate(tris)
        lower = np.maximum(np.abs(np.einsum('ij,ij->i', points[rows], normals[tris])
                                  - offsets[tris]),
                           np.linalg.norm(points[rows] - centres[tris], axis=1) - radii[tris])
        keep = lower <= upper[rows] + tie
        rows, tris = rows[keep], tris[keep]
        order = np.lexsort((tris, rows))
        return rows[order], tris[order]

    def _closest_block_bounds(self, triangles, points):
        """Return ``_closest_block``'s outputs bounding every triangle (the plain path)."""
        n = len(points)
        centres, radii, normals, offsets = self._triangle_bounds
        lower = np.maximum(np.abs(points @ normals.T - offsets),
                           np.linalg.norm(points[:, None, :] - centres[None], axis=-1) - radii)
        tie = self.tol.coplanar_distance * self.characteristic_length
        few = np.argsort(lower, axis=1, kind='stable')[:, :min(4, len(triangles))]
        upper = np.linalg.norm(trimesh.triangles.closest_point(
            triangles[few].reshape(-1, 3, 3), np.repeat(points, few.shape[1], axis=0))
            - np.repeat(points, few.shape[1], axis=0), axis=1).reshape(n, -1).min(axis=1)
        rows, tris = np.nonzero(lower <= upper[:, None] + tie)  # row-major: by point, then index
        return self._nearest_of(triangles, points, rows, tris)

    def _nearest_of(self, triangles, points, rows, tris):
        """
        Return the nearest point, distance and face per point among candidate pairs.

        ``rows`` ascending, every point with at least one candidate; ties: see ``closest_point``.
        """
        tie = self.tol.coplanar_distance * self.characteristic_length
        feet = trimesh.triangles.closest_point(triangles[tris], points[rows])
        dist = np.linalg.norm(feet - points[rows], axis=1)
        starts = np.searchsorted(rows, np.arange(len(points)))
        best = np.minimum.reduceat(dist, starts)
        near = np.where(dist <= best[rows] + tie, self.triangle_face[tris], np.iinfo(np.int64).max)
        first = np.lexsort((tris, dist, rows))[starts]  # nearest, lowest triangle index on ties
        return feet[first], dist[first], np.minimum.reduceat(near, starts)

    @cached_property
    def _triangle_index(self):
        """
        Return a k-d tree of all triangle centres, and [(tree, members, largest radius)] per class.

        The classes split the triangles by bounding radius into factors of ``RADIUS_CLASS`` (the
        smallest class takes the rest), so that one large triangle does not widen every ball
        query to the whole mesh.
        """
        centres, radii, _, _ = self._triangle_bounds
        top = float(radii.max())
        level = np.minimum(np.floor(np.log(top / np.maximum(radii, top * 1e-300))
                                    / math.log(RADIUS_CLASS)), RADIUS_CLASSES - 1).astype(int)
        everything = cKDTree(centres)
        classes = []
        for k in np.unique(level):
            members = np.flatnonzero(level == k)
            # one class (a scan's even triangles): its tree is the tree of all centres
            tree = everything if len(members) == len(centres) else cKDTree(centres[members])
            classes.append((tree, members, float(radii[members].max())))
        return everything, classes

    @cached_property
    def _triangle_bounds(self):
        """Return each triangle's centroid, bounding radius about it, unit normal and offset."""
        triangles = np.asarray(self.mesh.triangles, dtype=float)
        corner = triangles[:, 0]
        # the corners summed as ``mean(axis=1)`` sums them (bitwise its centres), the squared
        # distances' maximum rooted once (sqrt is monotone: the radii of the norms' maximum),
        # the written-out vector helpers: about 3 ms for a 19,040-triangle scan, paid by its
        # first request (about twice that with ``numpy.linalg.norm`` and ``mean``)
        centres = (corner + triangles[:, 1] + triangles[:, 2]) / 3.0
        offsets = triangles - centres[:, None, :]
        radii = np.sqrt(dot(offsets, offsets).max(axis=1))
        normals = cross(triangles[:, 1] - corner, triangles[:, 2] - corner)
        normals /= norm(normals)[:, None]
        return centres, radii, normals, dot(normals, corner)

    def closest_point_reference(self, points):
        """Return nearest points, distances and faces by trimesh's naive per-point routine."""
        points = _as_points(points)
        closest, distance, tri = trimesh.proximity.closest_point_naive(self.mesh, points)
        return closest, distance, self.triangle_face[tri]

    def select_face(self, selector):
        """
        Return the planar face picked by an index or by ``{"normal": n, "point": p}``.

        Parameters
        ----------
        selector : int or dict
            An index, or a dict with the outward unit normal ``"normal"`` (3 numbers, norm within
            ``tol.unit_normal`` of 1) and a point ``"point"`` (object frame, mesh units). Of the
            faces whose outward normal is within ``tol.face_selector_angle`` of ``normal`` and
            whose plane passes within ``selector_distance(point)`` of ``point``, the one that
            contains the point, or lies nearest to it in that plane, is returned.

        Returns
        -------
        PlanarFace

        Raises
        ------
        UnknownFace
            Index out of range, no face with a matching normal, or none whose plane passes
            near the point (the message names the nearest such face and its distance, and
            says when the point lies on a piece face inside the united body).
        AmbiguousFace
            Two matching faces on the point's plane within ``tol.coplanar_distance * L`` of the
            nearest in-plane distance.
        InvalidParameter
            Malformed selector.

        """
        if isinstance(selector, numbers.Integral) and not isinstance(selector, bool):
            return self._face_by_index(int(selector))
        if isinstance(selector, dict) and set(selector) == {'index'}:
            return self.select_face(selector['index'])
        if not isinstance(selector, dict) or not {'normal', 'point'} <= set(selector):
            raise InvalidParameter('a face selector is an index or {"normal": [x, y, z], '
                                   f'"point": [x, y, z]}}, got {selector!r}')
        normal = unit_vector(selector['normal'], 'face selector normal', self.tol)
        point = _as_points(selector['point'])[0]
        return self._face_by_normal_point(normal, point)

    def _face_by_index(self, index):
        """Return face ``index`` or raise UnknownFace naming the valid range."""
        if not 0 <= index < len(self.faces):
            raise UnknownFace(f'face index {index} does not exist; valid range is '
                              f'0..{len(self.faces) - 1}')
        return self.faces[index]

    def _face_by_normal_point(self, normal, point):
        """Return the face matching ``normal`` on whose plane ``point`` lies (``select_face``)."""
        normals = self._planes[:, 3:]
        cosines = normals @ normal
        # the angle only where the cosine can pass (arccos of every face costs 10x the product);
        # the slack keeps the rounding of cos(angle) out of the verdict, which arccos decides
        near = np.flatnonzero(cosines >= math.cos(self.tol.face_selector_angle) - SELECTOR_SLACK)
        near_angles = np.arccos(np.clip(cosines[near], -1.0, 1.0))
        candidates = near[near_angles <= self.tol.face_selector_angle]
        if len(candidates) == 0:
            angles = np.arccos(np.clip(cosines, -1.0, 1.0))
            nearest = np.argsort(angles)[:3]
            listing = ', '.join(f'{i} (normal {np.round(normals[i], 4).tolist()}, '
                                f'{math.degrees(angles[i]):.1f} deg)' for i in nearest)
            raise UnknownFace(f'no face has an outward normal within '
                              f'{math.degrees(self.tol.face_selector_angle):.3g} deg of '
                              f'{np.round(normal, 4).tolist()}; nearest: {listing}')
        # the plane first, vectorized: a face elsewhere that shares the normal is never chosen
        offsets = np.abs(np.einsum('fk,fk->f', point - self._planes[candidates, :3],
                                   normals[candidates]))
        on_plane = candidates[offsets <= self.selector_distance(point)]
        if len(on_plane) == 0:
            raise UnknownFace(self._off_plane_message(normal, point, candidates))
        planar = np.array([self.faces[i].outside_distance(self.faces[i].lam(point))
                           for i in on_plane])
        eps = self.tol.coplanar_distance * self.characteristic_length
        tied = on_plane[planar <= planar.min() + eps]
        if len(tied) > 1:
            raise AmbiguousFace(f'faces {tied.tolist()} match normal '
                                f'{np.round(normal, 4).tolist()}, lie on the plane of point '
                                f'{point.tolist()} and are all {planar.min():.6g} from it; '
                                'select by index or move the point')
        return self.faces[int(tied[0])]

    def selector_distance(self, point):
        """
        Return how far (mesh units) a selector's point may lie from the plane of its face.

        ``tol.face_selector_distance * L``; within a closed slit's width of a filler
        (``pieces.Body.near_slit``) at least that width, since the union's outer surface may
        lie that far from the pieces' faces there.
        """
        limit = self.tol.face_selector_distance * self.characteristic_length
        if self.body is not None and self.body.slit_gap > 0.0 and self.body.near_slit(point):
            limit = max(limit, self.body.slit_gap)
        return limit

    def _off_plane_message(self, normal, point, candidates):
        """Return the ``unknown_face`` message of a selector point on no matching face's plane."""
        distance = np.array([face_distance(self.faces[i], point) for i in candidates])
        nearest = int(candidates[np.argmin(distance)])
        text = (f'no face with outward normal {np.round(normal, 4).tolist()} lies on the plane '
                f'of point {point.tolist()} (within {self.selector_distance(point):.3g} mesh '
                f'units); the nearest face with that normal is {nearest}, '
                f'{distance.min():.6g} mesh units from the point')
        limit = self.tol.on_surface_distance * self.characteristic_length
        if (self.body is not None and self.body.source is not None
                and self.distance_to_pieces(point)[0] <= limit
                and self.closest_point(point)[1][0] > limit):
            text += ('; the point lies on a face of the file that is an interface between '
                     'pieces, inside the united body')
        return text


def _mesh_nbytes(mesh):
    """Return the bytes of a trimesh's vertex and face arrays and of the arrays it cached."""
    cached = getattr(getattr(mesh, '_cache', None), 'cache', {})
    arrays = [mesh.vertices, mesh.faces] + [v for v in cached.values() if hasattr(v, 'nbytes')]
    return sum(int(np.asarray(a).nbytes) for a in arrays)


def face_distance(face, point):
    """
    Return the distance from a 3-D point to a planar face (polygon with holes).

    Parameters
    ----------
    face : PlanarFace
    point : (3,) float
        Object frame.

    Returns
    -------
    float
        Mesh units: sqrt(offset from the plane ** 2 + in-plane distance to the polygon ** 2).

    """
    offset = float((np.asarray(point, dtype=float) - face.origin) @ face.normal)
    planar = float(face.outside_distance(face.lam(point)))
    return math.hypot(offset, planar)


def _as_points(points):
    """Return finite (n, 3) float points or raise InvalidParameter."""
    array = np.array(points, dtype=float)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 3:
        raise InvalidParameter(f'points must be (n, 3) or (3,), got shape {array.shape}')
    if not np.isfinite(array).all():
        raise InvalidParameter('points must be finite')
    return array


def is_closed(mesh):
    """Return whether a mesh is watertight, consistently wound and of positive volume."""
    return bool(mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0.0)


def surface_centroid(mesh):
    """Return the area-weighted centroid of a mesh's surface, (3,) float."""
    tri = np.asarray(mesh.triangles, dtype=float)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return (area[:, None] * tri.mean(axis=1)).sum(axis=0) / area.sum()


def _center_of_mass(body, override):
    """Return the centre of mass and the warnings it brings (see the module docstring)."""
    warnings = [OPEN_MESH_WARNING] if body.open_pieces else []
    if override is not None:
        com = _as_points(override)[0]
    elif body.solid is not None and is_closed(body.solid):
        com = np.asarray(body.solid.center_mass, dtype=float)
    else:
        com = surface_centroid(body.mesh)
        warnings.append(SURFACE_COM_WARNING)
    return com, warnings


def _build(body, center_of_mass, tol, source):
    """Return the ObjectModel of a rigid body (``pieces.Body``)."""
    mesh = body.mesh
    closed = body.closed and is_closed(body.solid)
    com, warnings = _center_of_mass(body, center_of_mass)
    warnings = list(body.warnings(float(np.linalg.norm(np.ptp(mesh.vertices, axis=0))))) + warnings
    length = float(np.linalg.norm(np.asarray(mesh.vertices) - com, axis=1).max())
    if not length > 0.0:
        raise InvalidParameter('characteristic length is zero (every vertex at the centre of '
                               'mass)')
    faces = face_table(mesh, tol, length)
    for array in (mesh.vertices, mesh.faces):
        array.setflags(write=False)
    return ObjectModel(mesh=mesh, faces=faces, center_of_mass=com, characteristic_length=length,
                       watertight=closed, warnings=tuple(warnings), source=source, tol=tol,
                       body=body)


def object_from_mesh(mesh, center_of_mass=None, tol=DEFAULT_TOLERANCES, source='<memory>',
                     rules=PieceRules()):
    """
    Build the object model of an in-memory mesh (cleaned as ``mesh_io.prepare_mesh`` does).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Not modified; its visuals are ignored.
    center_of_mass : (3,) float, optional
        Override, object frame.
    tol : Tolerances
    source : str
    rules : PieceRules
        How the mesh's pieces become one rigid body (``pieces``).

    Returns
    -------
    ObjectModel

    Raises
    ------
    MeshError
        See ``mesh_io.prepare_mesh``.
    InvalidParameter
        A malformed centre of mass.

    Examples
    --------
    >>> model = object_from_mesh(trimesh.creation.box(extents=(2.0, 2.0, 2.0)))
    >>> len(model.faces), model.watertight, round(model.characteristic_length ** 2, 9)
    (6, True, 3.0)

    """
    return _build(prepare_body(mesh.vertices, mesh.faces, tol=tol, rules=rules), center_of_mass,
                  tol, source)


def load_object(path, scale=1.0, center_of_mass=None, tol=DEFAULT_TOLERANCES, max_faces=None,
                rules=PieceRules(), link=None, opener=None):
    """
    Load a mesh file and build its object model.

    Parameters
    ----------
    path : str or os.PathLike
        STL, OBJ, PLY, OFF or GLB, or URDF (``urdf``).
    scale : float
        File units to mesh units.
    center_of_mass : (3,) float, optional
        Override, object frame, mesh units.
    tol : Tolerances
    max_faces : int, optional
        Triangle budget, checked before the union and the faces (``MeshTooLarge``).
    rules : PieceRules
        How the file's pieces become one rigid body (``pieces``).
    link : str, optional
        URDF files: the object's link.
    opener : callable, optional
        Opens every file read (``mesh_io.read_mesh``).

    Returns
    -------
    ObjectModel

    Raises
    ------
    MeshNotFound, MeshTooLarge, MeshError, InvalidParameter
        See ``mesh_io.load_mesh``.

    """
    body = load_body(path, scale=scale, max_faces=max_faces, tol=tol, rules=rules, link=link,
                     opener=opener)
    return _build(body, center_of_mass, tol, str(path))
