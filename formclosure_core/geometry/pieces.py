"""
One rigid body from the pieces of a mesh file: closed pieces united, slits closed, shells kept.

A mesh file (or a URDF link) is one rigid body. Its pieces (``mesh_io``: the file's objects,
split where they share no edge) are sorted into closed ones (watertight, positive volume) and
open ones. Closed pieces are united (manifold3d) into the outer surface of one solid, after the
slits between nearly touching pieces are closed:

- Each closed piece's surface is cut into planar convex polygons (``planar_polygons``: its planar
  faces, as the object's faces are grouped). Two closed pieces A and B *face each other* where a
  polygon of A and a polygon of B have opposite outward normals (within ``tol.coplanar_angle``) and
  B's polygon lies in front of A's plane by at most ``gap`` (``piece_gap`` times the bounding-box
  diagonal; a slight overlap counts too). For every such pair, a *filler* prism is added to the
  union: the overlap of the two polygons, projected onto A's plane, swept along A's outward normal
  from A's plane to B's, reaching ``FILLER_DEPTH`` of the gap into each piece so that the union
  sees overlapping volumes rather than touching ones. A filler lies in the slit, so every point of
  it is within ``gap`` of both pieces: the outer surface moves by at most ``gap`` (the slit's side
  openings are closed by the fillers' side walls), the slit is no surface, and its volume counts
  once. Where the pieces' side faces are coplanar (a solid cut by planes), the walls lie in the
  same planes, so the outer faces keep the file's planes.
- Pieces that still do not touch stay separate *shells* of the same body; ``Body.shell_gap`` is
  the largest gap one must cross to connect them all (the longest edge of the minimum spanning
  tree of the shells' pairwise gaps, ``Manifold.min_gap``).

Open pieces are no solid: they are kept as surface beside the union (their triangles are faces),
and the centre of mass comes from the closed part alone. The union runs on manifold3d's
double-precision meshes (``Mesh64``), not through ``trimesh.boolean.union``, whose float32
meshes would move every new vertex (and so the planes of the faces through it) by about 1e-7 of
the object's size.
"""

from dataclasses import dataclass, field
import math
from typing import Optional

import manifold3d
import numpy as np
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial import ConvexHull
import trimesh

from formclosure_core.errors import MeshError
from formclosure_core.geometry.face_table import boundary_loops_of_faces
from formclosure_core.geometry.faces import (CONVEX_TURN, coplanar_groups, group_planes,
                                             signed_area, triangle_normals)
from formclosure_core.geometry.vectors import cross, norm

# Default ``piece_gap``: slits narrower than this fraction of the bounding-box diagonal are
# closed (decompositions of real assets: 90 % of their gaps are below 4e-4 of the diagonal).
DEFAULT_PIECE_GAP = 1e-3
# How far a filler reaches into each of the two pieces it joins, as a fraction of the gap: more
# than a face's allowed non-planarity (``tol.coplanar_distance``, 1e-5 of L, against 5e-5 of the
# diagonal at the default gap), so that the union sees overlapping volumes, and small enough to
# stay inside the pieces next to their edges.
FILLER_DEPTH = 0.05
# manifold3d >= 4 raises this where 3.x set ``status()``; an empty tuple catches nothing.
_MANIFOLD_ERRORS = tuple(e for e in [getattr(manifold3d, 'ManifoldError', None)] if e)
# A component of the union with less volume than this times the diagonal cubed is a sliver left
# by rounding where fillers meet piece edges, not a shell: it is dropped.
SLIVER_VOLUME = 1e-12


@dataclass(frozen=True)
class PieceRules:
    """
    How the pieces of a mesh file become one rigid body.

    Attributes
    ----------
    piece_gap : float
        Fraction of the bounding-box diagonal, >= 0: slits narrower than this are closed
        (0 turns gap closing off: only overlapping or touching pieces are united).
    require_connected : bool
        Refuse a body that stays in several shells (``MeshError``) instead of warning.

    """

    piece_gap: float = DEFAULT_PIECE_GAP
    require_connected: bool = False


@dataclass(frozen=True, eq=False)
class Body:
    """
    The rigid body of a mesh file.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        Its outer surface, mesh units: the united closed pieces, then the open pieces (the
        union's zero-area needles left out, so it may not be watertight to the letter).
    solid : trimesh.Trimesh or None
        The united closed pieces (the volume: centre of mass), None when every piece is open.
    pieces, open_pieces : int
        Edge-connected pieces in the file, and how many of them are open.
    shells : int
        Separate shells of the solid (1 when connected; 0 without a closed piece).
    shell_gap : float
        Mesh units: the largest gap between neighbouring shells (0 with one shell).
    slits : int
        Filler prisms added to close slits.
    slit_gap : float
        Mesh units: the widest slit that was closed (``piece_gap`` times the diagonal) when a
        filler was added, else 0. Near a closed slit the outer surface may lie this far from
        the pieces' own faces.
    slit_bounds : (s, 2, 3) float
        Object frame, mesh units: the bounding box (low, high corner) of each filler prism.
    source : trimesh.Trimesh or None
        The pieces as given (before the union), for telling a point between pieces from a
        point off the object; None when the file is one piece.

    """

    mesh: trimesh.Trimesh
    solid: Optional[trimesh.Trimesh]
    pieces: int = 1
    open_pieces: int = 0
    shells: int = 1
    shell_gap: float = 0.0
    slits: int = 0
    source: Optional[trimesh.Trimesh] = None
    slit_gap: float = 0.0
    slit_bounds: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)), repr=False)

    def near_slit(self, point):
        """Return whether a point (3,) lies within ``slit_gap`` of a filler's bounding box."""
        low, high = self.slit_bounds[:, 0] - self.slit_gap, self.slit_bounds[:, 1] + self.slit_gap
        return bool(np.any(np.all((low <= point) & (point <= high), axis=1)))

    @property
    def closed(self):
        """Return whether the body is a solid bounded by its surface (no open piece)."""
        return self.solid is not None and self.open_pieces == 0

    def warnings(self, diagonal):
        """Return the warnings every result on this body carries (diagonal: mesh units)."""
        notes = []
        if self.shells > 1:
            notes.append(f'the object is {self.shells} separate shells of one rigid body (the '
                         f'largest gap between neighbouring shells is {self.shell_gap:.3g} mesh '
                         f'units, {self.shell_gap / diagonal:.3g} of the bounding-box diagonal); '
                         'set require_connected to refuse such files')
        if self.open_pieces:
            closed = self.pieces - self.open_pieces
            notes.append(f'{self.open_pieces} of the {self.pieces} pieces are open (not '
                         'watertight): they are planned on as surface, and the centre of mass is '
                         f'that of the {closed} closed piece(s)')
        return tuple(notes)


def body_from_pieces(pieces, rules, tol, source, closed=None):
    """
    Return the ``Body`` of a mesh file's pieces.

    Parameters
    ----------
    pieces : list of trimesh.Trimesh
        The edge-connected pieces, cleaned and oriented (``mesh_io``), mesh units.
    rules : PieceRules
    tol : Tolerances
        ``coplanar_angle``, ``coplanar_distance``: the planar polygons and how parallel two facing
        ones must be; ``zero``: the union's needles of no area left out.
    source : trimesh.Trimesh
        All pieces in one mesh (``Body.source``).
    closed : (k,) bool, optional
        Pieces known to be closed solids (``mesh_io.closed_pieces``); the others, and all when
        not given, are tested one by one (``_solid``).

    Raises
    ------
    MeshError
        ``rules.require_connected`` and the solid stays in several shells, or the union fails.

    """
    known = np.zeros(len(pieces), dtype=bool) if closed is None else np.asarray(closed, bool)
    is_solid = [bool(ok) or _solid(piece) for piece, ok in zip(pieces, known)]
    closed = [piece for piece, ok in zip(pieces, is_solid) if ok]
    surfaces = [piece for piece, ok in zip(pieces, is_solid) if not ok]
    diagonal = float(np.linalg.norm(np.ptp(source.vertices, axis=0)))
    gap = float(rules.piece_gap) * diagonal
    fillers = slit_fillers(closed, gap, tol, diagonal) if gap > 0.0 and len(closed) > 1 else []
    solid, shells, shell_gap = None, 0, 0.0
    if closed:
        solid, shells, shell_gap = unite(closed + fillers, diagonal)
    if shells > 1 and rules.require_connected:
        raise MeshError(f'mesh has {shells} pieces that stay disconnected after the union of its '
                        f'{len(closed)} closed pieces (largest gap {shell_gap:.3g} mesh units); '
                        'they are not one rigid body (require_connected)')
    outer = trimesh.util.concatenate([m for m in [solid] + surfaces if m is not None])
    # needles of no area where fillers meet piece edges are no surface (no face, no contact)
    keep = ~zero_area(outer.vertices, outer.faces, tol)
    outer = trimesh.Trimesh(outer.vertices, outer.faces[keep], process=False)
    bounds = np.array([filler.bounds for filler in fillers], dtype=float).reshape(-1, 2, 3)
    return Body(mesh=outer, solid=solid, pieces=len(pieces), open_pieces=len(surfaces),
                shells=shells, shell_gap=shell_gap, slits=len(fillers), source=source,
                slit_gap=gap if fillers else 0.0, slit_bounds=bounds)


def _solid(piece):
    """Return whether a piece bounds a volume: watertight, consistently wound, volume > 0."""
    return bool(piece.is_watertight and piece.is_winding_consistent and piece.volume > 0.0)


def zero_area(vertices, faces, tol):
    """
    Return which triangles have zero area, (t,) bool.

    Zero: at most ``tol.zero`` times the squared bounding-box diagonal of ``vertices``.
    """
    tri = np.asarray(vertices, dtype=float)[np.asarray(faces)]
    doubled = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    diagonal = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    return doubled <= 2.0 * tol.zero * diagonal ** 2


def unite(meshes, diagonal):
    """
    Unite closed meshes in double precision; return (solid, shells, largest shell gap).

    Returns
    -------
    solid : trimesh.Trimesh
        Outward oriented, every shell of the union.
    shells : int
    shell_gap : float
        Mesh units, see ``Body.shell_gap``.

    Raises
    ------
    MeshError
        manifold3d refuses a piece (not a closed manifold) or the union is empty.

    """
    solids = [_manifold(mesh) for mesh in meshes]
    union = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add)
    # the union can leave slivers of no volume where fillers meet piece edges: not shells
    shells = [s for s in union.decompose() if s.volume() > SLIVER_VOLUME * diagonal ** 3]
    if not shells:
        raise MeshError(f'the union of {len(meshes)} closed pieces has no volume')
    solid = _concatenate([shell.to_mesh64() for shell in shells])
    return solid, len(shells), _shell_gap(shells, diagonal)


def _manifold(mesh):
    """
    Return a closed mesh as a manifold3d solid, or raise MeshError.

    manifold3d 3.x reports a mesh that is not a closed manifold by ``status()``; 4.x raises
    ``ManifoldError`` from the constructor instead. Both become the same MeshError.
    """
    try:
        solid = manifold3d.Manifold(manifold3d.Mesh64(
            vert_properties=np.asarray(mesh.vertices, dtype=float),
            tri_verts=np.asarray(mesh.faces, dtype=np.uint64)))
    except _MANIFOLD_ERRORS as error:
        raise MeshError(f'a closed piece is not a manifold solid ({error})') from error
    if solid.status() != manifold3d.Error.NoError:
        raise MeshError(f'a closed piece is not a manifold solid ({solid.status()})')
    return solid


def _concatenate(meshes):
    """
    Return the disjoint shells (manifold3d ``Mesh64``) as one trimesh, vertices unmerged.

    Stacking the arrays replaces ``Manifold.compose`` (deprecated in manifold3d 3.4, gone in
    4.0): the shells are disjoint, so no boolean is needed to put them in one mesh.
    """
    vertices = [np.asarray(m.vert_properties, dtype=float)[:, :3] for m in meshes]
    offsets = np.cumsum([0] + [len(v) for v in vertices[:-1]])
    triangles = [np.asarray(m.tri_verts, dtype=np.int64) + offset
                 for m, offset in zip(meshes, offsets)]
    return trimesh.Trimesh(np.vstack(vertices), np.vstack(triangles), process=False)


def _shell_gap(shells, diagonal):
    """Return the longest edge of the minimum spanning tree of the shells' pairwise gaps."""
    if len(shells) < 2:
        return 0.0
    n = len(shells)
    gaps = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            # min_gap answers at most its search length; the diagonal bounds every gap
            gaps[i, j] = max(shells[i].min_gap(shells[j], diagonal), np.finfo(float).tiny)
    return float(minimum_spanning_tree(gaps).max())


def slit_fillers(pieces, gap, tol, length):
    """
    Return the filler prisms that close the slits between closed pieces (module docstring).

    Parameters
    ----------
    pieces : list of trimesh.Trimesh
        Closed, outward oriented, mesh units.
    gap : float
        Mesh units, > 0: the widest slit closed.
    tol : Tolerances
    length : float
        Mesh units: the length the coplanarity tolerance is relative to.

    Returns
    -------
    list of trimesh.Trimesh
        Closed convex prisms, outward oriented.

    """
    boxes = np.array([piece.bounds for piece in pieces])
    near = (np.all(boxes[:, None, 0] - gap <= boxes[None, :, 1], axis=2)
            & np.all(boxes[None, :, 0] - gap <= boxes[:, None, 1], axis=2))
    pairs = [(i, j) for i, j in zip(*np.nonzero(np.triu(near, 1)))]
    # the polygons of the pieces with a near neighbour only, all in one pass
    used = sorted({k for pair in pairs for k in pair})
    polygons = dict(zip(used, (_Polygons(*arrays) for arrays in planar_polygons_of(
        [pieces[k] for k in used], tol, length))))
    fillers = []
    for i, j in pairs:
        fillers.extend(_pair_fillers(polygons[i], polygons[j], gap, tol))
    return fillers


class _Polygons:
    """A piece's ``planar_polygons`` with each polygon's plane offset and bounding box."""

    def __init__(self, points, normals, starts):
        self.points, self.normals, self.starts = points, normals, starts
        self.ends = np.append(starts[1:], len(points))
        self.offsets = np.sum(normals * points[starts], axis=1)
        self.low = np.minimum.reduceat(points, starts)
        self.high = np.maximum.reduceat(points, starts)

    def near(self, low, high, gap):
        """Return the polygons whose boxes come within ``gap`` of the box [low, high], (q,) int."""
        return np.flatnonzero(np.all((self.low - gap <= high) & (low - gap <= self.high), axis=1))

    def polygon(self, i):
        """Return polygon i's corners, (c, 3) float."""
        return self.points[self.starts[i]:self.ends[i]]


def _pair_fillers(a, b, gap, tol):
    """
    Return the fillers between two pieces (their ``_Polygons``): one per facing pair.

    Only polygons whose boxes come within ``gap`` of the other piece's box can face one of its
    polygons, so the pairs are sought among those (the same pairs, in the same order, as over
    every polygon).
    """
    rows = a.near(b.low.min(axis=0), b.high.max(axis=0), gap)
    cols = b.near(a.low.min(axis=0), a.high.max(axis=0), gap)
    if not len(rows) or not len(cols):
        return []
    normals_a, normals_b = a.normals[rows], b.normals[cols]
    # B's polygon j in front of A's polygon i: opposite normals, B's corners at heights in
    # [-gap, gap] above A's plane, boxes within gap of each other
    opposite = normals_a @ normals_b.T <= -np.cos(tol.coplanar_angle)
    corners = np.concatenate([np.arange(b.starts[j], b.ends[j]) for j in cols])
    starts_b = np.cumsum(np.concatenate([[0], (b.ends - b.starts)[cols][:-1]]))
    heights = normals_a @ b.points[corners].T - a.offsets[rows, None]
    near = ((np.minimum.reduceat(heights, starts_b, axis=1) >= -gap)
            & (np.maximum.reduceat(heights, starts_b, axis=1) <= gap))
    boxes = np.all((a.low[rows, None] - gap <= b.high[None, cols])
                   & (b.low[None, cols] - gap <= a.high[rows, None]), axis=2)
    fillers = []
    for i, j in zip(*np.nonzero(opposite & near & boxes)):
        prism = _filler(a.polygon(rows[i]), normals_a[i], b.polygon(cols[j]), normals_b[j], gap)
        if prism is not None:
            fillers.append(prism)
    return fillers


def planar_polygons(piece, tol, length):
    """
    Return a closed piece's surface as planar convex polygons (fast path of the reference).

    ``planar_polygons_of`` for one piece: see there.
    """
    return planar_polygons_of([piece], tol, length)[0]


def planar_polygons_of(pieces, tol, length):
    """
    Return each closed piece's surface as planar convex polygons (fast path of the reference).

    The same polygons as ``planar_polygons_reference``, in the same order, without a Qhull call
    per face: the outlines of all faces come from ``face_table.boundary_loops_of_faces`` at once,
    and a face whose outline is one loop turning counter-clockwise at every corner (a convex
    polygon: every face of a convex piece) is that loop without its straight vertices, projected
    onto the face's plane (its corners may start at another corner than Qhull's). Any other face
    takes the reference's per-face test.

    All pieces are grouped in one pass, as one mesh of disjoint pieces: faces never span two
    pieces, and within each piece the groups, their order and their arithmetic are those of the
    piece alone (``coplanar_groups`` labels components by their lowest triangle and grows in
    seed order, and trimesh lists adjacent triangles in the order of their shared edge's vertex
    indices: stacking the pieces keeps all three orders within each piece).

    Parameters
    ----------
    pieces : list of trimesh.Trimesh
        Closed, outward oriented, mesh units.
    tol : Tolerances
    length : float
        Mesh units: the length the coplanarity tolerance is relative to.

    Returns
    -------
    list of (points, normals, starts)
        Per piece, as ``planar_polygons_reference``.

    """
    if not pieces:
        return []
    sizes = [len(piece.vertices) for piece in pieces]
    offsets = np.cumsum([0] + sizes[:-1])
    stacked = trimesh.Trimesh(
        np.vstack([np.asarray(piece.vertices, dtype=float) for piece in pieces]),
        np.vstack([np.asarray(piece.faces, dtype=np.int64) + offset
                   for piece, offset in zip(pieces, offsets)]), process=False)
    piece_of = np.repeat(np.arange(len(pieces)), [len(piece.faces) for piece in pieces])
    triangles = np.asarray(stacked.triangles, dtype=float)
    normals, areas = triangle_normals(stacked, tol, length)
    _, labels = np.unique(coplanar_groups(stacked, tol, length), return_inverse=True)
    count = int(labels.max()) + 1
    plane_normals, centres = group_planes(triangles, normals, areas, labels, count)
    outlines = [None] * count
    vertices = np.asarray(stacked.vertices, dtype=float)
    corners = np.asarray(stacked.faces, dtype=np.int64)  # vertex indices of each triangle
    for groups, loops in boundary_loops_of_faces(corners, labels, count).values():
        for group, outline in zip(groups.tolist(), _convex_loops(
                vertices[loops], plane_normals[groups], centres[groups])):
            outlines[group] = outline
    order = np.argsort(labels, kind='stable')
    bounds = np.searchsorted(labels[order], np.arange(count + 1))
    group_piece = np.zeros(count, dtype=np.int64)
    group_piece[labels] = piece_of
    arrays = (triangles, normals, plane_normals, centres, outlines, order, bounds)
    return [_piece_polygons(np.flatnonzero(group_piece == k), arrays)
            for k in range(len(pieces))]


def _piece_polygons(groups, arrays):
    """Return one piece's polygons from its groups (ascending labels) of the stacked mesh."""
    triangles, normals, plane_normals, centres, outlines, order, bounds = arrays
    polygons, polygon_normals = [], []
    for group in groups.tolist():
        outline = outlines[group]
        members = order[bounds[group]:bounds[group + 1]]
        if outline is None:
            normal, centre = plane_normals[group], centres[group]
            flat = triangles[members] - np.sum((triangles[members] - centre) * normal, axis=-1,
                                               keepdims=True) * normal
            outline = _convex_outline(flat, normal)
        if outline is not None:
            polygons.append(outline)
            polygon_normals.append(plane_normals[group])
            continue
        polygons.extend(triangles[members])
        polygon_normals.extend(normals[members])
    starts = np.cumsum([0] + [len(p) for p in polygons[:-1]])
    return np.vstack(polygons), np.array(polygon_normals), starts


def _convex_loops(points, normals, centres):
    """
    Return the convex outline of each face from its boundary loop, or None where not convex.

    Parameters
    ----------
    points : (k, q, 3) float
        Each face's boundary loop (counter-clockwise about its outward normal).
    normals, centres : (k, 3) float
        Each face's plane.

    Returns
    -------
    list of (c, 3) float arrays or None
        The loop projected onto the plane without its straight vertices (turn sine at most
        ``faces.CONVEX_TURN``, as ``face_table._hull_rings`` drops them), where every other turn
        is counter-clockwise, the loop winds once and keeps at least three corners.

    """
    flat = points - np.einsum('kqj,kj->kq', points - centres[:, None, :], normals)[..., None] \
        * normals[:, None, :]
    first = flat[:, 1] - flat[:, 0]
    u = first - np.einsum('kj,kj->k', first, normals)[:, None] * normals
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = cross(normals, u)
    lam = np.stack([np.einsum('kqj,kj->kq', flat, u), np.einsum('kqj,kj->kq', flat, v)], axis=-1)
    incoming = lam - np.roll(lam, 1, axis=1)
    outgoing = np.roll(lam, -1, axis=1) - lam
    turns = incoming[..., 0] * outgoing[..., 1] - incoming[..., 1] * outgoing[..., 0]
    scale = np.linalg.norm(incoming, axis=-1) * np.linalg.norm(outgoing, axis=-1)
    corner = np.abs(turns) > CONVEX_TURN * scale
    winding = np.arctan2(turns, np.einsum('kqa,kqa->kq', incoming, outgoing)).sum(axis=1)
    convex = ((np.abs(winding - 2.0 * np.pi) <= 1e-6) & np.all(~corner | (turns > 0.0), axis=1)
              & (corner.sum(axis=1) >= 3))
    return [flat[row][corner[row]] if ok else None for row, ok in enumerate(convex.tolist())]


def planar_polygons_reference(piece, tol, length):
    """
    Return a closed piece's surface as planar convex polygons, one after another.

    Triangles are grouped into planar faces as the object's faces are (``faces.coplanar_groups``,
    with ``tol.coplanar_angle`` and ``tol.coplanar_distance * length``); a group whose union is
    convex becomes one polygon (its 2-D convex hull in the group's plane), every triangle of any
    other group a polygon of its own. The convex pieces of a decomposition then give one polygon
    per planar face.

    Returns
    -------
    points : (p, 3) float
        The polygons' corners, polygon after polygon, counter-clockwise about the normal (in the
        polygon's plane: corners projected onto it).
    normals : (q, 3) float
        Outward unit normal of each polygon.
    starts : (q,) int
        Index in ``points`` of each polygon's first corner.

    """
    triangles = np.asarray(piece.triangles, dtype=float)
    normals, areas = triangle_normals(piece, tol, length)
    labels = coplanar_groups(piece, tol, length)
    _, labels = np.unique(labels, return_inverse=True)
    count = int(labels.max()) + 1
    plane_normals, centres = group_planes(triangles, normals, areas, labels, count)
    polygons, polygon_normals = [], []
    for group in range(count):
        members = np.flatnonzero(labels == group)
        normal, centre = plane_normals[group], centres[group]
        flat = triangles[members] - np.sum((triangles[members] - centre) * normal, axis=-1,
                                           keepdims=True) * normal
        outline = _convex_outline(flat, normal)
        if outline is not None:
            polygons.append(outline)
            polygon_normals.append(normal)
            continue
        for k in members:
            polygons.append(triangles[k])
            polygon_normals.append(normals[k])
    starts = np.cumsum([0] + [len(p) for p in polygons[:-1]])
    return np.vstack(polygons), np.array(polygon_normals), starts


def _convex_outline(triangles, normal):
    """
    Return the convex outline of coplanar triangles (counter-clockwise), or None if not.

    Qhull's 2-D hull without its straight corners: a hull vertex whose turn's sine is at most
    ``faces.CONVEX_TURN`` is dropped, the rule of ``_convex_loops`` (Qhull itself keeps a vertex
    that turns by more than its own rounding, far less; measured: a corner with sine 4.4e-10 on a
    random cut hull).
    """
    if len(triangles) == 1:
        return triangles[0]
    u, v = _plane_axes(normal, triangles[0, 1] - triangles[0, 0])
    flat = np.stack([triangles @ u, triangles @ v], axis=-1)  # (n, 3, 2)
    hull = ConvexHull(flat.reshape(-1, 2))
    edge1, edge2 = flat[:, 1] - flat[:, 0], flat[:, 2] - flat[:, 0]
    area = 0.5 * np.abs(edge1[:, 0] * edge2[:, 1] - edge1[:, 1] * edge2[:, 0]).sum()
    if not np.isclose(hull.volume, area, rtol=1e-9):
        return None  # a non-convex face: its triangles stay polygons of their own
    ring = flat.reshape(-1, 2)[hull.vertices]  # Qhull lists 2-D hulls counter-clockwise
    incoming = ring - np.roll(ring, 1, axis=0)
    outgoing = np.roll(ring, -1, axis=0) - ring
    turns = incoming[:, 0] * outgoing[:, 1] - incoming[:, 1] * outgoing[:, 0]
    corner = np.abs(turns) > CONVEX_TURN * norm(incoming) * norm(outgoing)
    vertices = hull.vertices[corner] if np.count_nonzero(corner) >= 3 else hull.vertices
    return triangles.reshape(-1, 3)[vertices]


def _plane_axes(normal, first):
    """
    Return unit axes u, v of a plane (u along ``first``), u x v = normal.

    In Python floats: numpy's per-call cost made this 60 us of three-vector arithmetic, called
    for every facing polygon pair of a decomposition's slit fillers.
    """
    n0, n1, n2 = np.asarray(normal, dtype=float).tolist()
    f0, f1, f2 = np.asarray(first, dtype=float).tolist()
    along = f0 * n0 + f1 * n1 + f2 * n2
    u0, u1, u2 = f0 - along * n0, f1 - along * n1, f2 - along * n2
    size = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0, u1, u2 = u0 / size, u1 / size, u2 / size
    return (np.array([u0, u1, u2]),
            np.array([n1 * u2 - n2 * u1, n2 * u0 - n0 * u2, n0 * u1 - n1 * u0]))


def _filler(polygon_a, normal_a, polygon_b, normal_b, gap):
    """
    Return the filler prism of two facing convex polygons, or None when they do not overlap.

    The overlap of the polygons projected onto A's plane (2-D frame ``u``, ``v`` in the plane,
    ``normal_a`` out of A) is swept along ``normal_a`` from FILLER_DEPTH * gap inside A to
    FILLER_DEPTH * gap inside B (beyond B's plane).
    """
    u, v = _plane_axes(normal_a, polygon_a[1] - polygon_a[0])
    origin = polygon_a[0]
    frame = np.array([u, v])
    overlap = convex_intersection((polygon_a - origin) @ frame.T, (polygon_b - origin) @ frame.T)
    if overlap is None:
        return None
    base = origin + overlap @ frame
    depth = FILLER_DEPTH * gap
    # distance along normal_a from A's plane to B's plane at each base point (B's plane through
    # polygon_b[0] with normal normal_b, nearly -normal_a)
    reach = ((polygon_b[0] - base) @ normal_b) / (normal_a @ normal_b)
    if reach.min() < -depth:
        return None  # the pieces overlap there already: the union joins them
    bottom = base - depth * normal_a
    top = base + (reach + depth)[:, None] * normal_a
    return _prism(bottom, top)


def _prism(bottom, top):
    """Return the closed prism over a convex polygon (counter-clockwise about its sweep)."""
    n = len(bottom)
    vertices = np.vstack([bottom, top])
    caps = [[0, k + 1, k] for k in range(1, n - 1)] + [[n, n + k, n + k + 1]
                                                       for k in range(1, n - 1)]
    sides = []
    for k in range(n):
        nxt = (k + 1) % n
        sides += [[k, nxt, n + nxt], [k, n + nxt, n + k]]
    return trimesh.Trimesh(vertices, np.array(caps + sides), process=False)


def convex_intersection(p, q):
    """
    Return the intersection of two convex polygons (2-D, (n, 2) float), or None when thin.

    Sutherland-Hodgman clipping of ``p`` by every edge of ``q``, hand-written because none of
    the core's dependencies clips polygons (trimesh's path module needs shapely). Both are
    oriented counter-clockwise first; the result is counter-clockwise. Returns None when the
    intersection has (nearly) no area: less than 1e-12 of the smaller polygon's. The clip runs
    on Python floats (numpy's per-element indexing costs more than the arithmetic on polygons
    of a few corners), with the arithmetic of ``convex_intersection_reference``: the same
    points.
    """
    p, area_p = _counter_clockwise_area(p)
    q, area_q = _counter_clockwise_area(q)
    out = p.tolist()
    corners = q.tolist()
    for k in range(len(corners)):
        if not out:
            return None
        (ax, ay), (bx, by) = corners[k], corners[(k + 1) % len(corners)]
        ex, ey = bx - ax, by - ay
        side = [ex * (y - ay) - ey * (x - ax) for x, y in out]  # > 0: inside
        clipped = []
        for m, (x, y) in enumerate(out):
            s_cur, s_nxt = side[m], side[(m + 1) % len(out)]
            if s_cur >= 0.0:
                clipped.append((x, y))
            if (s_cur >= 0.0) != (s_nxt >= 0.0):
                nx, ny = out[(m + 1) % len(out)]
                t = s_cur / (s_cur - s_nxt)
                clipped.append((x + (nx - x) * t, y + (ny - y) * t))
        out = clipped
    out = np.array(out, dtype=float).reshape(-1, 2)
    if len(out) < 3 or signed_area(out) <= 1e-12 * min(area_p, area_q):
        return None
    return out


def _counter_clockwise_area(polygon):
    """Return a 2-D polygon counter-clockwise and its area (one shoelace sum)."""
    polygon = np.asarray(polygon, dtype=float)
    area = signed_area(polygon)
    return (polygon, area) if area >= 0.0 else (polygon[::-1], -area)


def convex_intersection_reference(p, q):
    """
    Return the intersection of two convex polygons (2-D, (n, 2) float), or None when thin.

    Sutherland-Hodgman clipping of ``p`` by every edge of ``q``, hand-written because none of
    the core's dependencies clips polygons (trimesh's path module needs shapely). Both are
    oriented counter-clockwise first; the result is counter-clockwise. Returns None when the
    intersection has (nearly) no area: less than 1e-12 of the smaller polygon's. The plain
    per-vertex loop: the reference of ``convex_intersection``.
    """
    p, q = _counter_clockwise(p), _counter_clockwise(q)
    out = p
    for k in range(len(q)):
        if len(out) == 0:
            return None
        a, b = q[k], q[(k + 1) % len(q)]
        edge = b - a
        side = edge[0] * (out[:, 1] - a[1]) - edge[1] * (out[:, 0] - a[0])  # > 0: inside
        points = []
        for m in range(len(out)):
            cur, nxt = out[m], out[(m + 1) % len(out)]
            s_cur, s_nxt = side[m], side[(m + 1) % len(out)]
            if s_cur >= 0.0:
                points.append(cur)
            if (s_cur >= 0.0) != (s_nxt >= 0.0):
                points.append(cur + (nxt - cur) * (s_cur / (s_cur - s_nxt)))
        out = np.array(points).reshape(-1, 2)
    if len(out) < 3 or signed_area(out) <= 1e-12 * min(abs(signed_area(p)), abs(signed_area(q))):
        return None
    return out


def _counter_clockwise(polygon):
    polygon = np.asarray(polygon, dtype=float)
    return polygon if signed_area(polygon) >= 0.0 else polygon[::-1]
