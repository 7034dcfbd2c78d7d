"""
Loading and cleaning triangle meshes: one validated, closed-where-possible solid per file.

Data forms: vertices ``(v, 3) float`` and triangles ``(t, 3) int`` in the mesh's own frame, in mesh
units (file units times ``scale``). ``load_mesh`` reads STL, OBJ, PLY, OFF and GLB through trimesh;
``prepare_mesh`` then

1. merges vertices by position only (texture coordinates and vertex normals are dropped: a textured
   OBJ splits vertices at UV seams, and a merge that keeps them leaves a cube open),
2. drops zero-area triangles and repeated triangles,
3. orients every edge-connected piece so that its triangle normals (right-hand rule on the vertex
   order) point out,
4. makes one rigid body of several pieces (a convex decomposition, a CAD export; ``pieces``):
   closed pieces are united, slits narrower than ``piece_gap`` closed, so that faces are the real
   outer surface and overlaps count once in the volume; open pieces stay as surface.

Bad input raises ``errors.MeshNotFound`` or ``errors.MeshError`` (``errors.MeshTooLarge`` for a
triangle budget), never returns a half-valid mesh. Vertex order follows the file (first occurrence)
wherever no union was needed, so rules that break ties by vertex index are invariant under rigid
motions of the input. ``load_mesh`` and ``prepare_mesh`` return the outer surface;
``load_body`` and ``prepare_body`` the whole ``pieces.Body`` (shells, open pieces, the solid).
"""

import io
import math
import os

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
import trimesh

from formclosure_core.errors import InvalidParameter, MeshError, MeshNotFound, MeshTooLarge
from formclosure_core.geometry.pieces import Body, body_from_pieces, PieceRules, zero_area
from formclosure_core.geometry.urdf import part_arrays, read_urdf
from formclosure_core.geometry.vectors import cross, dot
from formclosure_core.tolerances import DEFAULT_TOLERANCES

SUPPORTED_SUFFIXES = ('.stl', '.obj', '.ply', '.off', '.glb')
# ``closed_pieces``: a piece whose volume is at most this times its box diagonal cubed is left to
# trimesh's tests (the sign of so small a volume is rounding's).
SIGN_VOLUME = 1e-9


def load_mesh(path, scale=1.0, max_faces=None, tol=DEFAULT_TOLERANCES):
    """
    Load a mesh file as one clean, validated triangle mesh.

    Parameters
    ----------
    path : str or os.PathLike
        STL, OBJ, PLY, OFF or GLB file. A scene with several geometries is concatenated with
        each geometry's transform applied.
    scale : float
        Factor from file units to mesh units, finite and > 0.
    max_faces : int, optional
        Refuse files with more triangles than this, before any heavy work.
    tol : Tolerances
        ``tol.zero`` decides which triangles have zero area (relative to the squared diagonal).

    Returns
    -------
    trimesh.Trimesh
        Merged, united and oriented mesh (see the module docstring), mesh units.

    Raises
    ------
    MeshNotFound
        The file does not exist.
    MeshTooLarge
        More than ``max_faces`` triangles.
    MeshError
        Unreadable, not a mesh, no faces, non-finite coordinates, zero area.
    InvalidParameter
        ``scale`` is not finite and positive.

    Examples
    --------
    >>> mesh = load_mesh('examples/cube.obj')  # doctest: +SKIP
    >>> len(mesh.vertices), mesh.is_watertight  # doctest: +SKIP
    (8, True)

    """
    return load_body(path, scale=scale, max_faces=max_faces, tol=tol).mesh


def load_body(path, scale=1.0, max_faces=None, tol=DEFAULT_TOLERANCES, rules=PieceRules(),
              link=None, opener=None):
    """
    Load a mesh or URDF file as one rigid body (``pieces.Body``): ``read_mesh``, ``prepare_body``.

    Raises
    ------
    MeshNotFound, MeshTooLarge, MeshError, InvalidParameter
        As ``load_mesh``.

    """
    vertices, faces, groups = read_mesh(path, scale=scale, max_faces=max_faces, link=link,
                                        opener=opener)
    return prepare_body(vertices, faces, tol=tol, rules=rules, groups=groups)


def read_mesh(path, scale=1.0, max_faces=None, link=None, opener=None):
    """
    Read a mesh or URDF file into raw vertex and triangle arrays (transforms applied, scaled).

    Parameters
    ----------
    path : str or os.PathLike
        A mesh file (``SUPPORTED_SUFFIXES``) or a URDF (``.urdf``: its link's collision
        geometry, ``urdf``).
    scale : float
        Factor from file units to mesh units, finite and > 0.
    max_faces : int, optional
        Refuse more triangles than this (all of a URDF's parts together).
    link : str, optional
        URDF files: the object's link.
    opener : callable, optional
        ``opener(path) -> binary file object``, used for every file read (the URDF and the meshes
        it names); default ``open_file``. ``mesh_cache`` passes one that confines paths.

    Returns
    -------
    vertices : (v, 3) float
        Mesh units, possibly with duplicates.
    faces : (t, 3) int
    groups : (t,) int
        The file's object of each triangle: a scene geometry (an OBJ ``o``, a GLB node), a
        URDF collision's too. Pieces never span two objects (``face_components``).

    Raises
    ------
    MeshNotFound, MeshTooLarge, MeshError, InvalidParameter
        As ``load_mesh``.

    """
    scale = _check_scale(scale)
    path = os.fspath(path)
    opener = open_file if opener is None else opener
    if os.path.splitext(path)[1].lower() == '.urdf':
        with opener(path) as handle:
            parts = read_urdf(handle, path, link)
        arrays = [part_arrays(part, lambda name: _read_scene(name, opener, max_faces))
                  for part in parts]
        offsets = np.cumsum([0] + [len(v) for v, _, _ in arrays[:-1]])
        group_offsets = np.cumsum([0] + [g.max() + 1 for _, _, g in arrays[:-1]])
        vertices = np.concatenate([v for v, _, _ in arrays])
        faces = np.concatenate([f + o for (_, f, _), o in zip(arrays, offsets)])
        groups = np.concatenate([g + o for (_, _, g), o in zip(arrays, group_offsets)])
    else:
        vertices, faces, groups = _read_scene(path, opener, max_faces)
    if max_faces is not None and len(faces) > max_faces:
        raise MeshTooLarge(f'mesh {path!r} has {len(faces)} triangles, more than the '
                           f'allowed {max_faces}')
    return vertices * scale, faces, groups


def open_file(path):
    """
    Open a mesh or URDF file for reading, binary.

    Raises
    ------
    MeshNotFound
        No such file.
    MeshError
        Not a regular file.

    """
    if not os.path.exists(path):
        raise MeshNotFound(f'mesh file not found: {path!r}')
    if not os.path.isfile(path):
        raise MeshError(f'mesh path is not a regular file: {path!r}')
    return open(path, 'rb')


def _read_scene(path, opener, max_faces):
    """Read one mesh file (through ``opener``): (vertices, faces, groups), transforms applied."""
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise MeshError(f'unsupported mesh format {suffix!r} in {path!r}; '
                        f'supported: {", ".join(SUPPORTED_SUFFIXES + (".urdf",))}')
    with opener(path) as handle:
        data = io.BytesIO(handle.read())  # the bytes of the file opened: nothing is read twice
    try:
        # an OBJ's objects ("o") and groups ("g") are its pieces; materials play no part
        options = ({'split_objects': True, 'split_groups': True, 'group_material': False}
                   if suffix == '.obj' else {})
        scene = trimesh.load_scene(data, file_type=suffix[1:], process=False, **options)
    except ImportError as exc:  # e.g. text that is not UTF-8: trimesh's encoding guesser
        raise MeshError(f'cannot read mesh file {path!r}: trimesh needs the optional '
                        f'package {exc.name!r} for this file (is it a valid {suffix} '
                        'file?)') from exc
    except Exception as exc:  # trimesh's parsers raise many types on bad bytes
        raise MeshError(f'cannot read mesh file {path!r}: {type(exc).__name__}: '
                        f'{exc}') from exc
    triangles = _scene_triangle_count(scene)
    if max_faces is not None and triangles > max_faces:  # before instances are multiplied out
        raise MeshTooLarge(f'mesh {path!r} has {triangles} triangles, more than the '
                           f'allowed {max_faces}')
    return _scene_arrays(scene, path)


def _scene_triangle_count(scene):
    """Return the number of triangles a scene expands to (every instance of every mesh)."""
    count = 0
    for node in scene.graph.nodes_geometry:
        geometry = scene.geometry[scene.graph[node][1]]
        if isinstance(geometry, trimesh.Trimesh):
            count += len(geometry.faces)
    return count


def _check_scale(scale):
    """Return ``scale`` as a float, refusing non-finite and non-positive values."""
    try:
        value = float(scale)
    except (TypeError, ValueError) as exc:
        raise InvalidParameter(f'mesh scale must be a number, got {scale!r}') from exc
    if not math.isfinite(value) or value <= 0.0:
        raise InvalidParameter(f'mesh scale must be finite and > 0, got {scale!r}')
    return value


def _scene_arrays(scene, path):
    """
    Concatenate the triangle geometries of a loaded scene, each with its node transform applied.

    Transforms are applied here rather than by ``Scene.dump``, which copies visuals (textures need
    Pillow, which the core does not require).
    """
    vertices, faces, groups, kinds, offset = [], [], [], set(), 0
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        geometry = scene.geometry[name]
        if not isinstance(geometry, trimesh.Trimesh):
            kinds.add(type(geometry).__name__)
            continue
        points = np.asarray(geometry.vertices, dtype=float).reshape(-1, 3)
        vertices.append(trimesh.transformations.transform_points(points, transform))
        faces.append(np.asarray(geometry.faces, dtype=np.int64).reshape(-1, 3) + offset)
        groups.append(np.full(len(faces[-1]), len(groups), dtype=np.int64))
        offset += len(points)
    if not vertices:
        found = ', '.join(sorted(kinds)) or 'nothing'
        raise MeshError(f'{path!r} holds no triangle mesh (found: {found})')
    vertices, faces = np.concatenate(vertices), np.concatenate(faces)
    if len(faces) == 0:
        raise MeshError(f'mesh {path!r} has no faces')
    return vertices, faces, np.concatenate(groups)


def prepare_mesh(vertices, faces, tol=DEFAULT_TOLERANCES):
    """
    Merge, clean, unite and orient raw mesh arrays into one solid (or one open surface).

    Parameters
    ----------
    vertices : (v, 3) float
        Mesh units.
    faces : (t, 3) int
        Triangles, indices into ``vertices``.
    tol : Tolerances
        ``tol.zero``: a triangle whose area is at most ``tol.zero`` times the squared bounding-box
        diagonal has zero area and is dropped.

    Returns
    -------
    trimesh.Trimesh
        With ``process=False`` semantics: exactly the cleaned arrays, no visuals.

    Raises
    ------
    MeshError
        No faces, bad indices, non-finite coordinates, zero total area, or a union that fails.

    Examples
    --------
    A cube given as a triangle soup (every corner repeated per triangle) comes out closed:

    >>> soup = trimesh.creation.box().triangles.reshape(-1, 3)
    >>> mesh = prepare_mesh(soup, np.arange(len(soup)).reshape(-1, 3))
    >>> len(mesh.vertices), mesh.is_watertight, round(float(mesh.volume), 12)
    (8, True, 1.0)

    """
    return prepare_body(vertices, faces, tol=tol).mesh


def prepare_body(vertices, faces, tol=DEFAULT_TOLERANCES, rules=PieceRules(), groups=None):
    """
    Merge and clean raw mesh arrays, then make one rigid body of their pieces.

    Steps 1 to 3 of the module docstring here; step 4 (several pieces) is
    ``pieces.body_from_pieces`` with ``rules``. ``groups`` ((t,) int, optional) names the
    file's object of each triangle (``read_mesh``): no piece spans two objects.

    Returns
    -------
    pieces.Body

    Raises
    ------
    MeshError
        As ``prepare_mesh``; a body in several shells with ``rules.require_connected``.

    """
    vertices, faces = _validate_arrays(vertices, faces)
    groups = np.zeros(len(faces), np.int64) if groups is None else np.asarray(groups, np.int64)
    vertices, faces = merge_vertices(vertices, faces, tol)
    kept = _kept_triangles(vertices, faces, groups, tol)
    faces, groups = faces[kept], groups[kept]
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    labels = face_components(mesh, groups)
    if labels.max() == 0:
        orient_outward(mesh)
        closed = mesh.is_watertight
        return Body(mesh=mesh, solid=mesh if closed else None, open_pieces=int(not closed),
                    shells=int(closed))
    pieces = split_pieces(mesh, labels)
    closed = closed_pieces(mesh, labels)
    for piece, ok in zip(pieces, closed):
        if not ok:  # open, inconsistently wound or inside out: trimesh's repairs
            orient_outward(piece)
    return body_from_pieces(pieces, rules, tol, source=mesh, closed=closed)


def split_pieces(mesh, labels):
    """
    Return the mesh's pieces, label 0..k-1, as ``mesh.submesh`` with ``append=True`` makes them.

    Each piece keeps its triangles in mesh order and its vertices in index order (the same
    arrays as trimesh's, tested), made by one sort instead of trimesh's per-piece bookkeeping
    (11 ms for the 38 pieces of a CoACD file).
    """
    faces = np.asarray(mesh.faces, dtype=np.int64)
    vertices = np.asarray(mesh.vertices, dtype=float)
    order = np.argsort(labels, kind='stable')
    bounds = np.searchsorted(labels[order], np.arange(int(labels.max()) + 2))
    pieces = []
    for k in range(len(bounds) - 1):
        own = faces[order[bounds[k]:bounds[k + 1]]]
        used, local = np.unique(own, return_inverse=True)
        pieces.append(trimesh.Trimesh(vertices[used], local.reshape(-1, 3), process=False))
    return pieces


def closed_pieces(mesh, labels):
    """
    Return which pieces are closed solids as oriented: (k,) bool, all pieces at once.

    Closed: watertight (each edge of the piece in exactly two of its triangles), consistently
    wound (no directed edge twice) and of positive volume, i.e. trimesh's ``is_watertight``,
    ``is_winding_consistent`` and ``volume > 0`` of the piece (``pieces._solid``); such a piece
    is what ``orient_outward`` leaves as it is. A volume too small to tell its sign from
    rounding (``SIGN_VOLUME`` of the piece's box) counts as not closed here, so that trimesh
    decides it.
    """
    faces = np.asarray(mesh.faces, dtype=np.int64)
    vertices = np.asarray(mesh.vertices, dtype=float)
    count = int(labels.max()) + 1
    owner = np.repeat(labels, 3)
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    _, inverse, counts = unique_rows(np.column_stack([owner, np.sort(directed, axis=1)]))
    bad = counts[inverse] != 2
    _, inverse, counts = unique_rows(np.column_stack([owner, directed]))
    bad |= counts[inverse] != 1
    tri = vertices[faces]
    volume = np.bincount(labels, weights=dot(tri[:, 0], cross(tri[:, 1], tri[:, 2])),
                         minlength=count) / 6.0
    low = np.full((count, 3), np.inf)
    high = np.full((count, 3), -np.inf)
    np.minimum.at(low, np.repeat(labels, 3), tri.reshape(-1, 3))
    np.maximum.at(high, np.repeat(labels, 3), tri.reshape(-1, 3))
    size = np.linalg.norm(high - low, axis=1)
    return ((np.bincount(owner[bad], minlength=count) == 0)
            & (volume > SIGN_VOLUME * size ** 3))


def _validate_arrays(vertices, faces):
    """Check shapes, indices and finiteness; return float and int64 copies."""
    vertices = np.array(vertices, dtype=float)
    faces = np.array(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise MeshError(f'vertices must be (v, 3), got shape {vertices.shape}')
    if faces.size == 0:
        raise MeshError('mesh has no faces')
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(f'faces must be (t, 3) triangles, got shape {faces.shape}')
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f'face indices out of range 0..{len(vertices) - 1}')
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise MeshError(f'mesh has {int(bad.sum())} vertices with non-finite coordinates '
                        f'(first: index {int(np.flatnonzero(bad)[0])})')
    return vertices, faces


def merge_vertices(vertices, faces, tol=DEFAULT_TOLERANCES):
    """
    Merge vertices at the same position (texture coordinates and normals play no part).

    Positions are rounded to ``tol.merge_distance`` times the bounding-box diagonal. The merged
    vertex keeps the position of its first occurrence, merged vertices keep the order of their
    first occurrence, and unreferenced vertices are dropped.

    Returns
    -------
    vertices : (u, 3) float
    faces : (t, 3) int

    """
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    diagonal = float(np.linalg.norm(np.ptp(vertices[used], axis=0)))
    quantum = tol.merge_distance * diagonal if diagonal > 0.0 else 1.0
    keys = np.round(vertices / quantum).astype(np.int64)
    keys[~used] = np.iinfo(np.int64).min  # unreferenced vertices gather in one dropped group
    first, inverse, _ = unique_rows(keys)
    order = np.argsort(first, kind='stable')  # groups in order of first occurrence
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    new_index = rank[inverse]
    new_faces = new_index[faces]
    kept = np.unique(new_index[used])
    renumber = np.full(len(order), -1, dtype=np.int64)
    renumber[kept] = np.arange(len(kept))
    return vertices[first[order][kept]], renumber[new_faces]


def _kept_triangles(vertices, faces, groups, tol):
    """
    Return the indices of the triangles kept: not of zero area, not repeated; refuse no area.

    Repeated: the same corners, in the same object (``groups``) and cyclic order. Two objects'
    triangles on the same corners are kept: two pieces of a decomposition that share a face
    (each its own side of it).
    """
    keep = np.flatnonzero(~zero_area(vertices, faces, tol))
    if not len(keep):
        raise MeshError(f'mesh has zero area ({len(faces)} triangles, all degenerate)')
    kept = faces[keep]
    first = np.argmin(kept, axis=1)  # rotate each triangle to start at its smallest index
    rotated = kept[np.arange(len(kept))[:, None], (first[:, None] + np.arange(3)) % 3]
    keys = np.column_stack([groups[keep], rotated])
    unique, _, _ = unique_rows(keys)
    return keep[np.sort(unique)]


def unique_rows(rows):
    """
    Return ``numpy.unique(rows, axis=0)``'s first indices, inverse and counts, faster.

    ``numpy.unique`` with ``axis=0`` sorts rows as opaque records; here each row of integers is
    packed into one int64 key (offsets from the columns' minima, mixed radix) when the ranges
    allow, so that one stable 1-D sort finds the groups (6x faster on a mesh's 57,000 edges),
    and the rows are sorted by ``numpy.lexsort`` otherwise. Groups come in the same order
    (rows ascending lexicographically), each first index is the group's first row.

    Parameters
    ----------
    rows : (n, k) int

    Returns
    -------
    first : (u,) int
    inverse : (n,) int
    counts : (u,) int

    """
    rows = np.asarray(rows, dtype=np.int64)
    if len(rows) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
    low, high = rows.min(axis=0).tolist(), rows.max(axis=0).tolist()
    spans = [b - a + 1 for a, b in zip(low, high)]  # Python integers: no overflow
    if math.prod(spans) < 2 ** 62:
        key = np.zeros(len(rows), dtype=np.int64)
        for column, (start, span) in enumerate(zip(low, spans)):
            key = key * span + (rows[:, column] - start)
        order = np.argsort(key, kind='stable')
        ordered = key[order]
        new = np.concatenate([[True], ordered[1:] != ordered[:-1]])
    else:
        order = np.lexsort(rows.T[::-1])
        ordered = rows[order]
        new = np.concatenate([[True], np.any(ordered[1:] != ordered[:-1], axis=1)])
    inverse = np.empty(len(rows), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    starts = np.flatnonzero(new)
    return order[starts], inverse, np.diff(np.append(starts, len(rows)))


def face_components(mesh, groups=None):
    """
    Label the edge-connected components of a mesh's triangles (pieces).

    Two triangles are connected through an edge that exactly these two share within one object
    of the file (``groups``, (t,) int; default: one object): pieces of a decomposition stay
    pieces of their own where they touch along an edge or share a face.

    Returns
    -------
    (t,) int
        Component label per triangle, 0..k-1, numbered by first triangle.

    """
    faces = np.asarray(mesh.faces, dtype=np.int64)
    n = len(faces)
    groups = np.zeros(n, np.int64) if groups is None else np.asarray(groups, np.int64)
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    edges = np.column_stack([np.repeat(groups, 3), edges])
    _, inverse, counts = unique_rows(edges)
    manifold = counts[inverse] == 2
    order = np.argsort(inverse[manifold], kind='stable')
    owners = (np.flatnonzero(manifold) // 3)[order].reshape(-1, 2)  # the two triangles per edge
    pairs = owners
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))
    return rank[inverse.reshape(-1)]


def orient_outward(mesh):
    """
    Make triangle winding consistent and normals point out (in place).

    A closed mesh is fixed by trimesh (``repair.fix_normals``: winding, then the sign of the
    volume). An open mesh gets consistent winding and is flipped when its signed volume about its
    area centroid is negative: a guess that is right for nearly closed surfaces (a missing cap)
    and leaves flat sheets as they are.
    """
    trimesh.repair.fix_winding(mesh)
    if mesh.is_watertight:
        trimesh.repair.fix_inversion(mesh)
        return
    if open_signed_volume(mesh) < 0.0:
        mesh.invert()


def open_signed_volume(mesh):
    """Return the signed volume of the cone from the area centroid over the surface."""
    tri = np.asarray(mesh.triangles, dtype=float)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    centre = (area[:, None] * tri.mean(axis=1)).sum(axis=0) / area.sum()
    return float(np.sum(np.einsum('ij,ij->i', tri[:, 0] - centre, cross)) / 6.0)
