"""
The scene of an answer: the object and every contact as coloured triangle meshes (no rendering).

``build_scene`` turns a ``grasp_result`` document and its ``ObjectModel`` into a ``Scene``: plain
arrays that the renderers of ``views`` draw (a PNG through matplotlib, a glTF scene and an HTML
page through trimesh). Data flows one way: result document -> scene -> file.

Every ``Part`` is a triangle mesh in the object frame (mesh units), placed at its ``origin``
(vertices are relative to it, so a contact's sphere sits exactly at the contact position):

- ``object``: the object's mesh (decimated only when the caller asks, for a picture);
- ``contacts``: a small sphere at each contact, fixed and free fingers in two colours;
- ``normals``: an arrow along the inward normal, from outside the object to the contact;
- ``cones``: the friction cone's m-sided pyramid (``friction_coefficient``, ``cone_edges`` and
  the first edge towards ``lambda1_axis``, as the planner builds it), drawn outside the object
  with its apex at the contact: the lines along which the fingertip may push. Each contact is
  drawn by its ``contact_model``: a point contact has its pyramid, a soft one its pyramid and a
  torsion mark (``torsions``), a frictionless one no pyramid (its normal arrow is its wrench);
- ``torsions``: a soft contact's torsional friction, a ring about its normal just outside the
  face with two arrow heads turning either way (the torque it resists in both senses), of radius
  ``torsional_friction`` (gamma is a length: the torque per unit normal force, the lever of the
  friction at the rim of an equivalent ring) kept between ``TORSION_RADII`` L so that it shows;
- ``regions``: the contact's certified region, a convex polygon lifted a little off its face
  (``outline`` is set: its vertices in order are the polygon's corners);
- ``hand`` (a hand answer, when the caller gives its hand: ``hand_parts``): the hand at the
  result's ``hand_joint_state``, every collision shape of its URDF placed by forward kinematics
  (boxes, spheres, cylinders; a collision mesh as the bounding box the planner checks), in a
  translucent colour of its own, and each finger's pad sphere in another.

Sizes are fractions of the object's characteristic length L. The view is given as (azimuth,
elevation) in degrees, matplotlib's convention: the camera lies in the direction
(cos e cos a, cos e sin a, sin e) from the object, z up.
"""

from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np
import trimesh

from formclosure_core.closure.friction import pyramid_edges

GROUPS = ('object', 'contacts', 'normals', 'cones', 'torsions', 'regions', 'hand')
OBJECT_COLOUR = (0.74, 0.76, 0.80, 1.0)
FIXED_COLOUR = (0.13, 0.36, 0.85, 1.0)   # blue
FREE_COLOUR = (0.95, 0.45, 0.05, 1.0)    # orange
NORMAL_COLOUR = (0.15, 0.15, 0.15, 1.0)
CONE_ALPHA, REGION_ALPHA = 0.30, 0.55
HAND_COLOUR = (0.55, 0.30, 0.70, 0.30)   # translucent purple: the contacts show through
PAD_COLOUR = (0.10, 0.62, 0.30, 0.85)    # green
CYLINDER_SECTIONS = 16
# Glyph sizes, fractions of L: big enough to see on the whole object, small beside its faces.
SPHERE_RADIUS, ARROW_LENGTH, ARROW_RADIUS = 0.035, 0.36, 0.006
CONE_HEIGHT, REGION_LIFT = 0.22, 0.004
# The torsion ring: its radius gamma kept in these fractions of L, its tube and lift off the face.
TORSION_RADII, TORSION_TUBE, TORSION_LIFT = (0.05, 0.3), 0.006, 0.02
# Used only when a result does not echo them (error results): the planner's defaults.
DEFAULT_MU, DEFAULT_EDGES = 0.5, 8
# A contact faces away from the camera when cos(normal, camera direction) is at most this.
FACING_COS = 0.05
SQUARE_SLACK = 0.1  # views within this cosine of seeing the worst-seen contact most squarely
DEFAULT_VIEW = (-60.0, 30.0)  # matplotlib's own default, for an answer without contacts


@dataclass(frozen=True)
class Part:
    """
    One coloured triangle mesh of a scene.

    Attributes
    ----------
    name : str
        Unique in the scene, e.g. ``'contact 2 (free)'``.
    group : str
        One of ``GROUPS``.
    vertices : (v, 3) float
        Object frame, mesh units, relative to ``origin``.
    faces : (t, 3) int
        Counter-clockwise seen from outside.
    colour : (4,) float
        RGBA in [0, 1].
    origin : (3,) float
        Where the part is placed (object frame, mesh units).
    outline : bool
        The vertices, in order, are the corners of one convex polygon (a region).

    """

    name: str
    group: str
    vertices: np.ndarray
    faces: np.ndarray
    colour: tuple
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    outline: bool = False


@dataclass(frozen=True)
class Scene:
    """
    Everything a renderer draws.

    Attributes
    ----------
    parts : tuple of Part
    title : str
        One line: the name, status, epsilon, the smallest free slip radius, decimation.
    view : (2,) float
        (azimuth, elevation) in degrees (see the module docstring).
    length : float
        The object's characteristic length L, mesh units (glyph sizes are fractions of it).
    triangles : int
        The object's triangles in the file it came from (before any decimation).
    drawn_triangles : int
        The object's triangles in ``parts``.
    status : str
        The result's status.
    error_code : str or None
        The result's error code, when its status is ``error``.

    """

    parts: tuple
    title: str
    view: Tuple[float, float]
    length: float
    triangles: int
    drawn_triangles: int
    status: str
    error_code: Optional[str] = None

    def group(self, name):
        """Return the parts of one group, in order."""
        return [part for part in self.parts if part.group == name]

    def bounds(self):
        """Return the (2, 3) box around every part's vertices (object frame)."""
        points = np.vstack([part.vertices + part.origin for part in self.parts])
        return np.array([points.min(axis=0), points.max(axis=0)])


def grasp_contacts(result, grasp=0):
    """
    Return ``(contacts, quality)`` of grasp ``grasp`` of a result (0: the result's own, the best).

    Raises
    ------
    IndexError
        When ``grasp`` is beyond the result's ``grasps``.

    """
    grasps = result.get('grasps') or []
    if grasp == 0 and not grasps:
        return result.get('contacts', []), result.get('quality')
    if not 0 <= grasp < max(1, len(grasps)):
        raise IndexError(f'grasp {grasp}: the result has {len(grasps)} grasp(s)')
    return grasps[grasp]['contacts'], grasps[grasp]['quality']


def build_scene(result, obj, *, grasp=0, name=None, view=None, max_triangles=None, hand=None):
    """
    Return the ``Scene`` of one grasp of a ``grasp_result`` document on its object.

    Parameters
    ----------
    result : dict
        A ``grasp_result`` document (any status: without contacts only the object is drawn).
    obj : ObjectModel
        The object the result was planned on.
    grasp : int
        Which of the result's ``grasps`` (0, the default, is the best and the result's own).
    name : str, optional
        Shown first in the title (default: the result's ``request_id``).
    view : (azimuth, elevation), optional
        Degrees; default ``best_view`` of the contacts' outward normals.
    max_triangles : int, optional
        Decimate the object's mesh to at most this many triangles (pictures only).
    hand : (HandModel, (4, 4) base pose), optional
        The hand of a hand answer (``hand_request.hand_of_request``): drawn at the result's
        ``hand_joint_state`` (grasp 0 only: the other grasps carry no joint state).

    Raises
    ------
    IndexError
        See ``grasp_contacts``.

    Examples
    --------
    >>> from formclosure_core.geometry.object_model import object_from_mesh
    >>> scene = build_scene({'status': 'no_solution', 'contacts': []},
    ...                     object_from_mesh(trimesh.creation.box()))
    >>> [part.group for part in scene.parts], scene.title
    (['object'], 'no_solution')

    """
    contacts, quality = grasp_contacts(result, grasp)
    length = float(obj.characteristic_length)
    vertices, faces = np.asarray(obj.mesh.vertices, float), np.asarray(obj.mesh.faces, int)
    if max_triangles is not None and len(faces) > max_triangles:
        vertices, faces = decimate(vertices, faces, max_triangles)
    parts = [Part('object', 'object', vertices, faces, OBJECT_COLOUR)]
    mu = float(result.get('friction_coefficient', DEFAULT_MU))
    edges = int(result.get('cone_edges', DEFAULT_EDGES))
    for index, contact in enumerate(contacts):
        parts += contact_parts(index, contact, mu, edges, length)
    if hand is not None and grasp == 0 and result.get('hand_joint_state'):
        parts += hand_parts(hand[0], hand[1], result['hand_joint_state'])
    normals = [contact['normal'] for contact in contacts]
    error = result.get('error') or {}
    title = scene_title(result, name, contacts, quality, grasp, (len(obj.mesh.faces), len(faces)))
    return Scene(tuple(parts), title, tuple(view) if view is not None else best_view(normals),
                 length, len(obj.mesh.faces), len(faces), result.get('status', 'error'),
                 error.get('code'))


def contact_parts(index, contact, mu, edges, length):
    """
    Return the parts of one contact: its sphere, normal arrow, pyramid, torsion ring and region.

    By the contact's ``contact_model`` (default ``point``): a point contact has the pyramid, a
    soft one the pyramid and the ring (``torsion_ring``, radius from its ``torsional_friction``),
    a frictionless one neither (the normal arrow alone).

    Parameters
    ----------
    index : int
        The contact's position in the result.
    contact : dict
        A result contact (``position``, ``inward_normal``, ``lambda1_axis``, ``role``,
        ``contact_model`` and ``torsional_friction``, and ``region`` when the status is ok).
    mu : float
        Friction coefficient.
    edges : int
        The pyramid's edges m.
    length : float
        The object's L, mesh units.

    """
    role = contact.get('role', 'free')
    colour = FIXED_COLOUR if role == 'fixed' else FREE_COLOUR
    position = np.asarray(contact['position'], dtype=float)
    inward = np.asarray(contact['inward_normal'], dtype=float)
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=SPHERE_RADIUS * length)
    parts = [Part(f'contact {index} ({role})', 'contacts', np.asarray(sphere.vertices),
                  np.asarray(sphere.faces), colour, position)]
    arrow_v, arrow_f = arrow(inward, ARROW_LENGTH * length, ARROW_RADIUS * length,
                             SPHERE_RADIUS * length)
    parts.append(Part(f'normal {index}', 'normals', arrow_v, arrow_f, NORMAL_COLOUR, position))
    model = contact.get('contact_model', 'point')
    if model != 'frictionless':
        cone_v, cone_f = pyramid(inward, contact['lambda1_axis'], mu, edges,
                                 CONE_HEIGHT * length)
        parts.append(Part(f'cone {index}', 'cones', cone_v, cone_f, colour[:3] + (CONE_ALPHA,),
                          position))
    if model == 'soft':
        ring_v, ring_f = torsion_ring(inward, float(contact.get('torsional_friction', 0.0)),
                                      length)
        parts.append(Part(f'torsion {index}', 'torsions', ring_v, ring_f, colour, position))
    corners = np.asarray((contact.get('region') or {}).get('points', []), dtype=float)
    if len(corners) >= 3:
        lifted = corners - position - REGION_LIFT * length * inward  # off the face, outwards
        fan = np.array([[0, i, i + 1] for i in range(1, len(corners) - 1)], dtype=int)
        parts.append(Part(f'region {index}', 'regions', lifted, fan,
                          colour[:3] + (REGION_ALPHA,), position, outline=True))
    return parts


def hand_parts(model, base_pose, joint_state):
    """
    Return the parts of a hand at a joint state: its collision shapes, then its pad spheres.

    Parameters
    ----------
    model : HandModel
    base_pose : (4, 4) float
        The hand's base link in the object frame (the request's ``hand.base_pose``).
    joint_state : dict
        ``{'name': [...], 'position': [...]}`` naming every movable joint of the hand (a
        result's ``hand_joint_state``).

    Each part sits at its shape's place (``origin``, object frame), its vertices turned by the
    shape's rotation; a pad sphere is centred on the pad (``HandModel.pad_centres``).
    """
    q_full = model.full_posture(dict(zip(joint_state['name'], joint_state['position'])))
    parts = []
    fingers = tuple(model.fingers)
    for index, (shape, pose) in enumerate(model.placed_shapes(base_pose, q_full, fingers)):
        mesh = _shape_mesh(shape)
        parts.append(Part(f'hand {shape.link} {index}', 'hand',
                          np.asarray(mesh.vertices) @ pose[:3, :3].T, np.asarray(mesh.faces),
                          HAND_COLOUR, pose[:3, 3].copy()))
    for name, finger in model.fingers.items():
        centre = model.pad_centres(name, base_pose, q_full[finger.joint_indices])
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=finger.tip_radius)
        parts.append(Part(f'pad {name}', 'hand', np.asarray(sphere.vertices),
                          np.asarray(sphere.faces), PAD_COLOUR, np.asarray(centre, float)))
    return parts


def _shape_mesh(shape):
    """Return a collision shape (``hand.collision.Shape``) as a mesh in its own frame."""
    if shape.kind == 'box':
        return trimesh.creation.box(extents=shape.size)
    if shape.kind == 'sphere':
        return trimesh.creation.icosphere(subdivisions=2, radius=shape.size[0])
    return trimesh.creation.cylinder(radius=shape.size[0], height=shape.size[1],
                                     sections=CYLINDER_SECTIONS)


def pyramid(inward_normal, first_tangent, mu, edges, height):
    """
    Return the friction pyramid as a mesh with its apex at the origin, outside the object.

    Parameters
    ----------
    inward_normal, first_tangent : (3,) float
        The contact's inward normal and ``lambda1_axis`` (object frame).
    mu : float
    edges : int
        m >= 3.
    height : float
        Distance of the base from the apex along the normal, mesh units.

    Returns
    -------
    vertices : (m + 1, 3) float
        The apex, then the base corners at ``-height * e_j / (e_j . n)``: edge j of
        ``pyramid_edges`` traced back from the contact to where the fingertip comes from.
    faces : (m, 3) int
        The side triangles (the base is left open).

    """
    normal = np.asarray(inward_normal, dtype=float)
    tips = pyramid_edges(normal[None, :], mu, edges,
                         np.asarray(first_tangent, dtype=float)[None, :])[0]
    base = -height * tips / (tips @ normal)[:, None]
    vertices = np.vstack([np.zeros(3), base])
    faces = np.array([[0, 1 + (j + 1) % edges, 1 + j] for j in range(edges)], dtype=int)
    return vertices, faces


def torsion_radius(gamma, length):
    """Return the torsion ring's radius: gamma (mesh units) kept in ``TORSION_RADII`` times L."""
    low, high = TORSION_RADII
    return float(np.clip(gamma, low * length, high * length))


def torsion_ring(inward_normal, gamma, length, sections=32):
    """
    Return a soft contact's torsion mark as a mesh about the origin (the contact).

    A ring (a thin torus) about the normal, ``TORSION_LIFT * L`` outside the face, of radius
    ``torsion_radius(gamma, L)``, with two arrow heads on it, at opposite points and pointing the
    same way in space, so turning opposite ways about the normal: the torque is resisted in both
    senses, up to gamma times the normal force.

    Parameters
    ----------
    inward_normal : (3,) float
        Unit, object frame.
    gamma : float
        The contact's torsional friction, mesh units.
    length : float
        The object's L, mesh units.

    Returns
    -------
    vertices : (v, 3) float
    faces : (t, 3) int

    """
    outward = -np.asarray(inward_normal, dtype=float)
    radius, tube = torsion_radius(gamma, length), TORSION_TUBE * length
    ring = trimesh.creation.torus(major_radius=radius, minor_radius=tube,
                                  major_sections=sections, minor_sections=8)
    heads = []
    for x in (radius, -radius):  # both point along +y of the ring's frame
        head = trimesh.creation.cone(radius=3.0 * tube, height=8.0 * tube, sections=8)
        turn = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
        turn[:3, 3] = [x, -4.0 * tube, 0.0]  # centred on the ring
        head.apply_transform(turn)
        heads.append(head)
    both = trimesh.util.concatenate([ring] + heads)
    both.apply_transform(_z_to(outward, TORSION_LIFT * length * outward))
    return np.asarray(both.vertices), np.asarray(both.faces)


def arrow(inward_normal, length, radius, gap=0.0, sides=8):
    """
    Return an arrow along ``inward_normal`` whose tip stops ``gap`` short of the origin.

    Its tail lies outside the object, ``length`` from the origin; ``gap`` is the contact
    sphere's radius, so that the head shows.

    Returns
    -------
    vertices : (v, 3) float
    faces : (t, 3) int

    """
    normal = np.asarray(inward_normal, dtype=float)
    head = 0.2 * length
    shaft = trimesh.creation.cylinder(radius=radius, segment=[-length * normal,
                                                              -(gap + head) * normal],
                                      sections=sides)
    tip = trimesh.creation.cone(radius=3.0 * radius, height=head, sections=sides)
    tip.apply_transform(_z_to(normal, -(gap + head) * normal))
    both = trimesh.util.concatenate([shaft, tip])
    return np.asarray(both.vertices), np.asarray(both.faces)


def _z_to(direction, origin):
    """Return the 4x4 transform taking +z to ``direction`` and the origin to ``origin``."""
    transform = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], direction)
    transform[:3, 3] = origin
    return transform


def view_direction(view):
    """Return the unit vector from the object towards the camera of (azimuth, elevation)."""
    azimuth, elevation = np.radians(view)
    return np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                     np.sin(elevation)])


def best_view(outward_normals):
    """
    Return the (azimuth, elevation) that the fewest contacts face away from, in degrees.

    Candidates every 10 degrees (elevations -60 to 80). Of those that the fewest contacts face
    away from, the ones that see their worst-seen contact within ``SQUARE_SLACK`` (in cosine) of
    the most squarely are kept, and the one nearest matplotlib's default (-60, 30) is taken: a
    view from a little above, unless the contacts need another.

    Examples
    --------
    >>> best_view([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    (-60.0, 30.0)

    """
    normals = np.asarray(outward_normals, dtype=float).reshape(-1, 3)
    if len(normals) == 0:
        return DEFAULT_VIEW
    azimuths, elevations = np.meshgrid(np.arange(-180.0, 180.0, 10.0),
                                       np.arange(-60.0, 81.0, 10.0))
    views = np.column_stack([azimuths.ravel(), elevations.ravel()])
    cosines = normals @ np.array([view_direction(v) for v in views]).T  # (contacts, views)
    facing = cosines > FACING_COS
    away = np.sum(~facing, axis=0)
    worst = np.where(facing, cosines, np.inf).min(axis=0)
    worst = np.where(np.isfinite(worst), worst, -1.0)
    fewest = away == away.min()
    kept = fewest & (worst >= worst[fewest].max() - SQUARE_SLACK)
    turn = np.abs((views[:, 0] - DEFAULT_VIEW[0] + 180.0) % 360.0 - 180.0)
    nearness = np.where(kept, np.abs(views[:, 1] - DEFAULT_VIEW[1]) + turn / 10.0, np.inf)
    return tuple(float(x) for x in views[int(np.argmin(nearness))])


def decimate(vertices, faces, max_triangles, rounds=16):
    """
    Return a coarser mesh of at most ``max_triangles`` triangles, by vertex clustering.

    Vertices in one cell of a grid are merged into their mean; triangles that lose a corner
    are dropped. The cell size is bisected (log scale) for the finest grid within the bound.
    For pictures only: the result is no longer the planned object.

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (t, 3) int
    max_triangles : int
    rounds : int
        Bisection steps.

    Returns
    -------
    vertices : (w, 3) float
    faces : (s, 3) int
        ``s <= max_triangles``; orientation kept.

    """
    span = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    low, high = np.log(span / 4096.0), np.log(span)  # cell sizes: fine to one cell
    best = _cluster(vertices, faces, span)
    for _ in range(rounds):
        middle = 0.5 * (low + high)
        trial = _cluster(vertices, faces, float(np.exp(middle)))
        if len(trial[1]) <= max_triangles:
            best, high = trial, middle
        else:
            low = middle
    return best


def _cluster(vertices, faces, cell):
    """Return the mesh with the vertices of each grid cell of size ``cell`` merged."""
    keys = np.floor((vertices - vertices.min(axis=0)) / cell).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    counts = np.bincount(inverse)
    merged = np.zeros((len(counts), 3))
    np.add.at(merged, inverse, vertices)
    merged /= counts[:, None]
    mapped = inverse[faces]
    keep = ((mapped[:, 0] != mapped[:, 1]) & (mapped[:, 1] != mapped[:, 2])
            & (mapped[:, 0] != mapped[:, 2]))
    mapped = mapped[keep]
    _, first = np.unique(np.sort(mapped, axis=1), axis=0, return_index=True)
    mapped = mapped[np.sort(first)]
    used, compact = np.unique(mapped, return_inverse=True)
    return merged[used], compact.reshape(-1, 3)


def scene_title(result, name, contacts, quality, grasp, triangles):
    """
    Return the title line: name, status, epsilon, smallest free slip radius, decimation.

    Parameters
    ----------
    result : dict
    name : str or None
    contacts : list of dict
        The drawn grasp's contacts.
    quality : dict or None
        The drawn grasp's quality.
    grasp : int
    triangles : (int, int)
        The object's triangles, and those drawn.

    """
    words = [name if name is not None else result.get('request_id') or '']
    status = result.get('status', 'error')
    error = result.get('error') or {}
    words.append(f"error {error['code']}" if status == 'error' and 'code' in error else status)
    if quality is not None:
        words.append(f"epsilon {quality['epsilon']:.3g}")
    slips = [c['slip_radius'] for c in contacts if c.get('role') == 'free' and
             'slip_radius' in c]
    if slips:
        words.append(f'smallest free slip radius {min(slips):.3g}')
    count = len(result.get('grasps') or [])
    if count > 1:
        words.append(f'grasp {grasp + 1} of {count}')
    title = ', '.join(w for w in words[:1] if w)
    title = (title + ': ' if title else '') + ', '.join(words[1:])
    if triangles[1] < triangles[0]:
        title += f'; {triangles[1]:,} of {triangles[0]:,} triangles drawn (decimated)'
    return title
