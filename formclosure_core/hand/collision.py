"""
Collision shapes of a hand and their penetration into an object.

Shapes come from the URDF's ``<collision>`` elements: boxes, spheres, cylinders (capsules are
written as a cylinder and two spheres), and meshes, which are replaced by their axis-aligned
bounding box in the mesh's frame (larger than the mesh: a collision found may be a near miss,
never the other way round); plus each finger's pad sphere. Mesh files are read through the
caller's ``opener`` (``path -> binary file``: the node's ``ConfinedOpener``, so that a hand URDF
cannot make it read a file outside its allowed folders), as an object URDF's meshes are.

Penetration (mesh units) is measured in two stages. python-fcl first tells, for each shape, whether
it meets the object (a boolean test; exact for these primitives against the object's triangles).
For the shapes that do, and for shapes lying wholly inside the object (which meet no triangle),
the depth is ``max(signed_distance(s) + radius(s))`` over sample points s of the shape: a sphere's
centre with its radius (exact for a sphere: r - d outside, r + d inside), points along a
cylinder's axis with the radius of the largest ball about them in the cylinder, and a grid on the
surface of boxes and cylinders with radius 0 (a lower bound, short of the true depth by at most
about the grid's spacing, a sixth of the shape's longest side). So a box or cylinder that fcl
says meets the object gets its sampled depth plus the grid's spacing (``Shape.spacing``) as its
depth (``hit_depths``), at least the true one: an object's corner poking into a face between the
samples, which they see as no depth or a sliver, counts as that much, so a collision is never
reported as a depth within the contact tolerance unless it is one; a sphere keeps its exact
depth. Measured alternative: fcl's own
contact depths for primitives against a mesh were wrong in sign and size on a 2 x 2 x 2 cube
(a sphere 0.2 deep: -0.2; a box 0.05 deep: 0.141; a capsule 0.05 deep: 0.064), so they are not used.
The signed distance is positive inside: the generalized winding number says inside (the mesh
should be closed), the distance is the nearest of trimesh's closest points on every triangle
(all point-triangle pairs in one vectorized call: trimesh's ``closest_point_naive`` loops over
the points in Python, 100 times slower here, and its fast path needs rtree, not a dependency).
"""

from dataclasses import dataclass
import io
import os

import numpy as np

from formclosure_core.errors import HandError

GRID = 6  # samples per side of a box face or along a cylinder


def require_fcl():
    """Return the ``fcl`` module (python-fcl); HandError naming the ``hand`` extra without it."""
    try:
        import fcl
    except ImportError as exc:  # None in sys.modules gives ImportError too
        raise HandError("hands need python-fcl for their collision tests: install the 'hand' "
                        "extra (pip install '.[hand]')") from exc
    return fcl


@dataclass(frozen=True, eq=False)
class Shape:
    """One convex collision shape: its link, kind, (4, 4) pose in the link frame, size."""

    link: str
    kind: str            # 'box' (3 side lengths), 'sphere' (radius), 'cylinder' (radius, length)
    origin: np.ndarray
    size: tuple
    samples: np.ndarray  # (s, 3) points in the shape's frame
    radii: np.ndarray    # (s,) the radius of a ball about each sample inside the shape

    @property
    def bound(self):
        """The radius of a ball about the shape's origin holding it (mesh units)."""
        if self.kind == 'sphere':
            return self.size[0]
        if self.kind == 'box':
            return 0.5 * float(np.linalg.norm(self.size))
        return float(np.hypot(self.size[0], 0.5 * self.size[1]))

    @property
    def spacing(self):
        """The largest gap between neighbouring samples (mesh units; 0 for a sphere, whose one
        sample gives its exact depth): the sampled depth is short of the true one by at most
        about this."""
        if self.kind == 'sphere':
            return 0.0
        if self.kind == 'box':
            return max(self.size) / GRID
        return max(self.size[1] / GRID, np.pi * self.size[0] / GRID)

    def fcl_geometry(self):
        """Return the python-fcl geometry of this shape."""
        import fcl
        if self.kind == 'box':
            return fcl.Box(*self.size)
        if self.kind == 'sphere':
            return fcl.Sphere(self.size[0])
        return fcl.Cylinder(*self.size)


def make_shape(link, kind, origin, size):
    """Return a Shape with its sample points (see the module docstring)."""
    size = tuple(float(v) for v in size)
    if kind == 'sphere':
        samples, radii = np.zeros((1, 3)), np.array([size[0]])
    elif kind == 'box':
        samples, radii = _box_samples(np.asarray(size) / 2.0)
    else:
        samples, radii = _cylinder_samples(*size)
    return Shape(link, kind, np.asarray(origin, float), size, samples, radii)


def _box_samples(half):
    ticks = np.linspace(-1.0, 1.0, GRID + 1)
    grid = np.stack(np.meshgrid(ticks, ticks, ticks, indexing='ij'), -1).reshape(-1, 3)
    surface = grid[np.abs(grid).max(axis=1) == 1.0] * half
    centre = np.zeros((1, 3))
    return np.concatenate([centre, surface]), np.concatenate([[half.min()], np.zeros(len(surface))])


def _cylinder_samples(radius, length):
    z = np.linspace(-length / 2, length / 2, GRID + 1)
    axis = np.stack([np.zeros_like(z), np.zeros_like(z), z], 1)
    axis_radii = np.minimum(radius, length / 2 - np.abs(z))
    angle = np.linspace(0, 2 * np.pi, 2 * GRID, endpoint=False)
    ring = np.stack([radius * np.cos(angle), radius * np.sin(angle)], 1)
    barrel = np.concatenate([np.column_stack([ring, np.full(len(ring), level)]) for level in z])
    return np.concatenate([axis, barrel]), np.concatenate([axis_radii, np.zeros(len(barrel))])


def link_shapes(link, base_dir, scale, opener=None):
    """
    Return the Shapes of a yourdfpy link (lengths times scale); HandError if unusable.

    ``opener(path) -> binary file`` reads collision mesh files (default ``mesh_io.open_file``:
    any path); its own errors (``PathNotAllowed``, ``MeshNotFound``, ``MeshTooLarge``,
    ``MeshError``) pass through unchanged.
    """
    shapes = []
    for collision in link.collisions:
        origin = np.eye(4) if collision.origin is None else np.array(collision.origin, float)
        origin[:3, 3] *= scale
        geometry = collision.geometry
        if geometry.box is not None:
            shapes.append(make_shape(link.name, 'box', origin,
                                     _positive(geometry.box.size, 3, link) * scale))
        elif geometry.sphere is not None:
            shapes.append(make_shape(link.name, 'sphere', origin,
                                     _positive([geometry.sphere.radius], 1, link) * scale))
        elif geometry.cylinder is not None:
            sizes = _positive([geometry.cylinder.radius, geometry.cylinder.length], 2, link)
            shapes.append(make_shape(link.name, 'cylinder', origin, sizes * scale))
        elif geometry.mesh is not None:
            shapes.append(_mesh_box(link, origin, geometry.mesh, base_dir, scale, opener))
        else:
            raise HandError(f'link {link.name!r}: a collision of an unsupported geometry type')
    return shapes


def _positive(values, count, link):
    try:
        sizes = np.asarray(values, float).reshape(-1)
    except (TypeError, ValueError):
        sizes = np.full(0, np.nan)
    if sizes.shape != (count,) or not np.all(np.isfinite(sizes) & (sizes > 0)):
        raise HandError(f'link {link.name!r}: collision sizes must be {count} positive numbers, '
                        f'got {values!r}')
    return sizes


def _mesh_box(link, origin, mesh, base_dir, scale, opener=None):
    import trimesh
    from formclosure_core.geometry.mesh_io import open_file
    from formclosure_core.geometry.urdf import resolve_filename
    opener = open_file if opener is None else opener
    folder = os.getcwd() if base_dir is None else str(base_dir)
    path = resolve_filename(mesh.filename, folder)  # MeshNotFound: an unknown package
    with opener(path) as handle:  # confinement first: nothing is parsed before it is checked
        data = io.BytesIO(handle.read())
    try:
        loaded = trimesh.load(data, file_type=os.path.splitext(path)[1].lstrip('.').lower(),
                              force='mesh')
        low, high = np.asarray(loaded.bounds, float)
    except Exception as exc:  # trimesh's parsers raise many types on bad bytes
        raise HandError(f'link {link.name!r}: cannot read collision mesh {mesh.filename!r}: '
                        f'{type(exc).__name__}: {exc}') from exc
    factors = np.broadcast_to(1.0 if mesh.scale is None else mesh.scale, (3,)) * scale
    low, high = np.minimum(low * factors, high * factors), np.maximum(low * factors,
                                                                      high * factors)
    centre = np.eye(4)
    centre[:3, 3] = (low + high) / 2
    return make_shape(link.name, 'box', origin @ centre, np.maximum(high - low, 1e-9))


def winding_numbers(mesh, points):
    """Return the generalized winding number of each point (1 inside a closed mesh, 0 outside)."""
    triangles = mesh.triangles
    total = np.zeros(len(points))
    for start in range(0, len(triangles), 4096):  # bounded memory on large meshes
        chunk = triangles[start:start + 4096]
        a, b, c = (chunk[None, :, i, :] - points[:, None, :] for i in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
        numerator = np.einsum('pti,pti->pt', a, np.cross(b, c))
        denominator = (la * lb * lc + np.einsum('pti,pti->pt', a, b) * lc
                       + np.einsum('pti,pti->pt', a, c) * lb + np.einsum('pti,pti->pt', b, c) * la)
        total += 2.0 * np.arctan2(numerator, denominator).sum(axis=1)
    return total / (4.0 * np.pi)


def surface_distance(mesh, points, pairs=200000):
    """Return each point's distance to the nearest triangle, (P,) float (every pair, in chunks)."""
    from trimesh.triangles import closest_point
    triangles = mesh.triangles
    count = len(triangles)
    out = np.empty(len(points))
    step = max(1, pairs // count)
    for start in range(0, len(points), step):
        chunk = points[start:start + step]
        near = closest_point(np.tile(triangles, (len(chunk), 1, 1)), np.repeat(chunk, count, 0))
        gap = np.linalg.norm(near - np.repeat(chunk, count, 0), axis=1).reshape(len(chunk), count)
        out[start:start + step] = gap.min(axis=1)
    return out


def signed_distance(mesh, points):
    """Return the distance of each point to the mesh's surface, positive inside, (P,) float."""
    points = np.asarray(points, float).reshape(-1, 3)
    distance = surface_distance(mesh, points)
    inside = winding_numbers(mesh, points) > 0.5
    return np.where(inside, distance, -distance)


def inside_points(mesh, points, fast=False):
    """
    Return whether each point is inside a closed mesh, (P,) bool.

    Plain: the generalized winding number > 0.5. ``fast``: points outside the mesh's bounding box
    are outside without it, and a convex mesh (``trimesh``'s ``is_convex``) is tested against its
    face planes (``_convex_depth``); the winding number is left for the rest.
    """
    points = np.asarray(points, float).reshape(-1, 3)
    if not fast:
        return winding_numbers(mesh, points) > 0.5
    if mesh.is_convex:
        return _convex_depth(mesh, points) > 0.0
    low, high = mesh.bounds
    boxed = np.all((points >= low) & (points <= high), axis=1)
    inside = np.zeros(len(points), bool)
    if boxed.any():
        inside[boxed] = winding_numbers(mesh, points[boxed]) > 0.5
    return inside


def _convex_depth(mesh, points):
    """Return min over the face planes of (offset - n . x): the distance to the surface of a
    convex mesh for a point inside (> 0), <= 0 outside (outward face normals)."""
    normals = np.asarray(mesh.face_normals, float)
    offsets = np.einsum('fi,fi->f', normals, np.asarray(mesh.triangles[:, 0], float))
    return (offsets[None, :] - points @ normals.T).min(axis=1)


def hit_depths(mesh, shapes, transforms, fast=False):
    """
    Return a bound on the penetration depth of each shape known to meet the object (fcl's test,
    or wholly inside), at least the true depth: a sphere's exact ``shape_depths``; a box's or
    cylinder's sampled depth plus ``Shape.spacing``, the most the samples can fall short by (so
    a box or cylinder that fcl finds in collision has depth >= its spacing, however little it
    penetrates, and one whose samples see a sliver is not taken for a graze).
    """
    depths = shape_depths(mesh, shapes, transforms, fast)
    return depths + np.array([shape.spacing for shape in shapes])


def shape_depths(mesh, shapes, transforms, fast=False):
    """
    Return the sampled penetration depth (>= 0) of each shape placed at its (4, 4) transform.

    ``fast`` (``HandModel.penetrations``) gives the same depths (to rounding) with less work:
    ``inside_points``'s fast test, on a convex mesh the inside points' distance from the face
    planes, and no surface distance for an outside ball farther from the bounding box than its
    radius (it adds nothing).
    """
    points = np.concatenate([t[:3, :3] @ s.samples.T for s, t in zip(shapes, transforms)], axis=1)
    offsets = np.concatenate([np.repeat(t[None, :3, 3], len(s.samples), 0)
                              for s, t in zip(shapes, transforms)])
    points = points.T + offsets
    radii = np.concatenate([s.radii for s in shapes])
    inside = inside_points(mesh, points, fast)
    # an outside sample without a ball about it adds nothing: its distance is not needed
    need = inside | (radii > 0)
    depth = np.zeros(len(points))
    if fast:
        low, high = mesh.bounds
        gap = np.linalg.norm(np.maximum(0.0, np.maximum(low - points, points - high)), axis=1)
        need &= inside | (gap < radii)
        convex = mesh.is_convex
    else:
        convex = False
    if convex:
        inner = need & inside
        depth[inner] = _convex_depth(mesh, points[inner]) + radii[inner]
        need &= ~inside
    distance = surface_distance(mesh, points[need])
    depth[need] = np.where(inside[need], distance, -distance) + radii[need]
    bounds = np.cumsum([0] + [len(s.samples) for s in shapes])
    return np.array([max(0.0, depth[a:b].max()) for a, b in zip(bounds[:-1], bounds[1:])])
