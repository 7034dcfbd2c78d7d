"""
Object assets built for the tests: solids cut into pieces with gaps or overlaps, and their
ground truth (the same solid loaded whole), written as files the planner reads.

A solid cut by the plane ``x[axis] = at`` whose far piece is moved by ``shift`` along the axis
(a gap when > 0, an overlap when < 0) unites, once the slit is closed, into the solid stretched by
``shift`` beyond the cut: ``stretched``. That holds for solids whose faces crossing the cut plane
are parallel to the axis (unions of axis-aligned boxes, cut away from their vertices), which are
the solids used here.
"""

from pathlib import Path

import manifold3d
import numpy as np
import trimesh

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / 'examples'
FIXTURES = ROOT / 'test' / 'fixtures' / 'assets'


def write_pieces(path, pieces):
    """Write meshes as one OBJ file, one object (``o``) per piece; return the path."""
    lines, offset = [], 1
    for k, piece in enumerate(pieces):
        lines.append(f'o piece{k}')
        lines += [f'v {x!r} {y!r} {z!r}' for x, y, z in np.asarray(piece.vertices).tolist()]
        lines += [f'f {a + offset} {b + offset} {c + offset}'
                  for a, b, c in np.asarray(piece.faces).tolist()]
        offset += len(piece.vertices)
    Path(path).write_text('\n'.join(lines) + '\n')
    return Path(path)


def box(low, high):
    """Return the axis-aligned box [low, high] as a closed mesh."""
    low, high = np.asarray(low, float), np.asarray(high, float)
    mesh = trimesh.creation.box(extents=high - low)
    mesh.apply_translation((low + high) / 2.0)
    return mesh


def _manifold(mesh):
    return manifold3d.Manifold(manifold3d.Mesh64(
        vert_properties=np.asarray(mesh.vertices, float),
        tri_verts=np.asarray(mesh.faces, np.uint64)))


def _trimesh(solid):
    out = solid.to_mesh64()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts),
                           process=False)


def cut(mesh, axis, at):
    """Return the two pieces of a closed mesh on either side of ``x[axis] = at`` (exact)."""
    solid = _manifold(mesh)
    low, high = np.asarray(mesh.bounds[0]) - 1.0, np.asarray(mesh.bounds[1]) + 1.0
    near_high, far_low = high.copy(), low.copy()
    near_high[axis] = at
    far_low[axis] = at
    return (_trimesh(solid ^ _manifold(box(low, near_high))),
            _trimesh(solid ^ _manifold(box(far_low, high))))


def cut_apart(mesh, axis, at, shift):
    """Return the pieces of ``cut`` with the far one moved by ``shift`` along the axis."""
    near, far = cut(mesh, axis, at)
    offset = np.zeros(3)
    offset[axis] = shift
    far.apply_translation(offset)
    return [near, far]


def stretched(mesh, axis, at, shift):
    """Return the closed mesh with every vertex beyond ``x[axis] = at`` moved by ``shift``."""
    vertices = np.array(mesh.vertices, dtype=float)
    vertices[vertices[:, axis] > at, axis] += shift
    return trimesh.Trimesh(vertices, np.asarray(mesh.faces), process=False)


def stretched_points(points, axis, at, shift):
    """Return points moved as ``stretched`` moves vertices."""
    points = np.array(points, dtype=float)
    points[points[:, axis] > at, axis] += shift
    return points


def slabs(extents, count, shift, axis=0):
    """Return a box [0, extents] cut into ``count`` equal slabs, each ``shift`` apart."""
    extents = np.asarray(extents, float)
    pieces = []
    for k in range(count):
        low, high = np.zeros(3), extents.copy()
        low[axis] = k * extents[axis] / count + k * shift
        high[axis] = (k + 1) * extents[axis] / count + k * shift
        pieces.append(box(low, high))
    return pieces


def l_block():
    """Return the bundled L-block (examples/l_block.obj) as a closed mesh."""
    return trimesh.load(EXAMPLES / 'l_block.obj', force='mesh')


def largest_faces_request(model, path, time_budget_s=1.0):
    """
    Return a grasp request on a model's four largest faces: three fixed contacts, one free face.

    The fixed contacts lie at the faces' centroids (clipped into non-convex faces). Used by the
    decomposition tests and by benchmarks/synthesis_bench.py (which imports this module).
    """
    largest = sorted(model.faces, key=lambda f: -f.area)[:4]
    points = [f.point(f.clip(f.lam(f.centroid))) for f in largest]
    return {'request_id': Path(path).stem, 'mesh_path': str(path),
            'fixed_contacts': [{'position': p.tolist(), 'face': f.index}
                               for f, p in zip(largest[:3], points)],
            'free_faces': [largest[3].index], 'friction_coefficient': 0.8,
            'time_budget_s': time_budget_s}


def matched_faces(a, b):
    """
    Pair the planar faces of two object models (same normal, nearest centroid).

    Returns
    -------
    list of (PlanarFace, PlanarFace)
        One pair per face of ``a``; raises AssertionError when the counts differ or a face of
        ``a`` has no face of ``b`` with the same normal (to 1e-9).

    """
    assert len(a.faces) == len(b.faces), (len(a.faces), len(b.faces))
    pairs = []
    for face in a.faces:
        same = [f for f in b.faces if np.allclose(f.normal, face.normal, atol=1e-9)]
        assert same, face.normal
        pairs.append((face, min(same, key=lambda f: np.linalg.norm(f.centroid - face.centroid))))
    return pairs
