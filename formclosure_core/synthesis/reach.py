"""
Planning with a hand: the parts of the free faces its fingers reach, and the exact check.

A fingertip is a sphere of radius r about its pad centre; it touches a contact p on a face when
its centre is at ``p + r * outward normal`` (``pad_target``). Frames: the object frame (mesh
units); the hand's ``base_pose`` (4, 4) maps base-frame points into it.

1. **Reach** (``face_reaches``): each free face is clipped to the part its finger's pad can
   touch (``HandModel.reachable_polygon``: sampled forward kinematics over the joint ranges,
   refined, an under-approximation and convex). ``reachable_face`` makes that part a
   ``PlanarFace`` with the face's index and frame, so the methods run unchanged on it and the
   certified regions are cut to it.
2. **Check** (``check_placement``): every answer on the clipped faces is checked exactly: inverse
   kinematics of each free finger to its pad target (the other fingers where they are), residual
   at most ``tol.ik_residual`` of the finger's length, recomputed by forward kinematics of the
   returned joints; every joint within its limits; no hand link (fixed and idle fingers' too)
   penetrating the object by more than ``tol.on_surface_distance * L``; no free pad sphere
   reaching into the object elsewhere (its centre at least r - that tolerance from the
   surface). An answer that fails is not returned (``solve`` shrinks that finger's part and
   tries again).
3. **Face choice** (``reach_table``, ``assign_fingers``): with ``free_faces: "auto"`` the faces
   no free finger reaches are left out before the tuples are formed, and each tuple's fingers
   are assigned to its faces (each finger a face it reaches, the largest total reach).

This module may import the ``hand`` wing; the methods never do.
"""

import collections
from dataclasses import dataclass
import itertools
import threading
from typing import Mapping, Optional, Tuple

import numpy as np

from formclosure_core.geometry.faces import hull_constraints, PlanarFace, signed_area
from formclosure_core.tolerances import DEFAULT_TOLERANCES

# ``solve`` tries a hand problem this many times; after an answer fails the exact check, the
# failing finger's part of its face is shrunk about its centroid by ``SHRINK`` when inverse
# kinematics missed (the reach is sampled, so its rim is where IK misses), or cut away from the
# failed placement when a link penetrated (``CUT_KEEP``), and the methods run again on it.
HAND_ATTEMPTS = 4
SHRINK = 0.7
# After a penetration (a posture problem, not the rim's), the failing finger's part is cut to
# this share of its extent away from the failed placement instead (``face_without``).
CUT_KEEP = 0.6
# Reaches kept (``finger_reach``): the reach of a finger on a face depends only on the model, the
# base pose, that finger's joint values and the face, and costs tens to thousands of
# milliseconds (sampled workspace, IK on the polygon's rim), so a node serving one hand and one
# object computes it once.
REACH_CACHE_ENTRIES = 4096
# Joint values may exceed their limits by this much (radians or mesh units): rounding of the
# solver's clipping, far below any joint's resolution.
LIMIT_SLACK = 1e-9


@dataclass(frozen=True)
class FingerReach:
    """
    How much of a face a finger reaches.

    Attributes
    ----------
    finger : str
    face : int
        Planar face index.
    fraction : float
        In [0, 1]: the reached part's area over the face's.
    polygon : (q, 2) float
        The reached part, convex, counter-clockwise, in the face's lambda frame (mesh units);
        (0, 2) when the finger reaches none of it.

    """

    finger: str
    face: int
    fraction: float
    polygon: np.ndarray

    @property
    def reachable(self):
        """Return whether the reached part is a polygon of positive area."""
        return len(self.polygon) >= 3 and self.fraction > 0.0


@dataclass(frozen=True)
class FingerTarget:
    """
    A free finger's joint targets.

    Attributes
    ----------
    finger : str
    joint_names : tuple of str
        The finger's joints (``HandModel.fingers[finger].joint_names``).
    q : (j,) float
        Their values, radians or mesh units, within the limits.
    units : (j,) float
        Mesh units per URDF unit of each (``HandModel.joint_units``: the hand's scale for a
        prismatic joint, else 1).
    residual : float
        Mesh units: distance from the pad centre (forward kinematics of ``q``) to the target.

    """

    finger: str
    joint_names: Tuple[str, ...]
    q: np.ndarray
    residual: float
    units: Tuple[float, ...]

    @property
    def joint_positions(self):
        """Return ``{joint name: value}`` of the finger in URDF units (as ``joint_state``)."""
        return {name: float(v) / unit
                for name, v, unit in zip(self.joint_names, self.q, self.units)}


@dataclass(frozen=True)
class HandAnswer:
    """
    The hand part of a result (``Result.hand``).

    Attributes
    ----------
    reaches : tuple of FingerReach
        One per free finger, in ``free_faces`` order.
    targets : tuple of FingerTarget
        With ``ok``: one per free finger, in ``free_faces`` order; else empty.
    joint_state : Mapping or None
        With ``ok``: ``{'name': [...], 'position': [...]}`` of the whole hand
        (``HandModel.joint_state``): fixed and idle fingers unchanged, free ones at their
        targets.
    fixed_fingers : tuple of (str or None)
        The finger of each fixed contact (``HandSetup.fixed_fingers``).

    """

    reaches: Tuple[FingerReach, ...]
    targets: Tuple[FingerTarget, ...] = ()
    joint_state: Optional[Mapping] = None
    fixed_fingers: Tuple[Optional[str], ...] = ()


@dataclass(frozen=True)
class PlacementCheck:
    """
    The outcome of ``check_placement``.

    Attributes
    ----------
    answer : HandAnswer or None
        When every check passed.
    failed : int or None
        Otherwise the index of the free finger to blame (None: no finger's move helps, e.g. a
        fixed finger's link penetrates).
    reason : str
        What failed ('' when passed).
    penetrates : bool
        The blamed finger reached its contact, but only with a link in the object.

    """

    answer: Optional[HandAnswer]
    failed: Optional[int] = None
    reason: str = ''
    penetrates: bool = False


def tip_radius(hand, finger):
    """Return a finger's pad sphere radius, mesh units (the hand's scale applied)."""
    return float(hand.model.fingers[finger].tip_radius)


def pad_target(position, outward_normal, radius):
    """Return the pad centre that touches ``position``: ``position + radius * normal``, (3,)."""
    return np.asarray(position, dtype=float) + radius * np.asarray(outward_normal, dtype=float)


class _ReachCache:
    """An LRU of ``FingerReach`` by (model, finger, base pose, its joints, face), thread-safe."""

    def __init__(self, entries=REACH_CACHE_ENTRIES):
        self.entries, self.items = entries, collections.OrderedDict()
        self.lock = threading.Lock()

    @staticmethod
    def key(hand, finger, face):
        indices = list(hand.model.fingers[finger].joint_indices)
        return (id(hand.model), finger, hand.base_pose.tobytes(),
                np.asarray(hand.posture)[indices].tobytes(), id(face))

    def get(self, hand, finger, face):
        """Return the cached reach, or None (ids checked against the objects kept)."""
        key = self.key(hand, finger, face)
        with self.lock:
            entry = self.items.get(key)
            if entry is None or entry[0] is not hand.model or entry[1] is not face:
                return None
            self.items.move_to_end(key)
            return entry[2]

    def put(self, hand, finger, face, reach):
        with self.lock:
            self.items[self.key(hand, finger, face)] = (hand.model, face, reach)
            while len(self.items) > self.entries:
                self.items.popitem(last=False)


REACHES = _ReachCache()


def finger_reach(hand, finger, face, stop=None):
    """
    Return the ``FingerReach`` of one finger on one ``PlanarFace`` (cached: ``REACHES``).

    ``stop() -> bool`` (a deadline) may end an uncached reach early: the answer is then None,
    and nothing is cached.
    """
    cached = REACHES.get(hand, finger, face)
    if cached is not None:
        return cached
    found = _finger_reach(hand, finger, face, stop)
    if found is not None:
        REACHES.put(hand, finger, face, found)
    return found


def _finger_reach(hand, finger, face, stop=None):
    """Return the ``FingerReach`` of one finger on one face (``HandModel.reachable_polygon``),
    or None when ``stop`` ended it."""
    reach = hand.model.reachable_polygon(finger, hand.base_pose, hand.posture, face,
                                         tip_radius(hand, finger), stop=stop)
    if reach is None:
        return None
    polygon = np.asarray(reach.polygon_lam, dtype=float).reshape(-1, 2)
    if len(polygon) >= 3 and signed_area(polygon) < 0.0:
        polygon = polygon[::-1]
    fraction = float(np.clip(reach.fraction, 0.0, 1.0))
    polygon = np.array(polygon, dtype=float)
    polygon.setflags(write=False)  # shared through the cache
    return FingerReach(finger, int(face.index), fraction, polygon)


def face_reaches(hand, faces, stop=None):
    """
    Return the ``FingerReach`` of each free finger on its face, in ``free_faces`` order.

    With ``stop`` (a deadline: ``finger_reach``) the tuple ends early, shorter than ``faces``,
    at the first reach it ended.
    """
    found = []
    for finger, face in zip(hand.free_fingers, faces):
        item = finger_reach(hand, finger, face, stop)
        if item is None:
            break
        found.append(item)
    return tuple(found)


def reachable_face(face, polygon):
    """
    Return the part ``polygon`` of ``face`` as a ``PlanarFace`` of the same index and frame.

    Parameters
    ----------
    face : PlanarFace
    polygon : (q, 2) float
        Convex, in the face's lambda frame (mesh units), q >= 3.

    Returns
    -------
    PlanarFace
        ``loops_2d`` the polygon (counter-clockwise), then the face's holes inside it
        (clockwise), ``loops_3d`` the same in the object frame, its area and centroid; convex
        when no hole is inside, ``G @ lam <= h`` the polygon's edges; ``triangles`` the face's
        (the mesh triangles it lies on).

    Raises
    ------
    HoleCrossed
        When the polygon's boundary crosses a hole of the face (``hand.reach``'s polygons never
        do; a shrunk or cut one may).

    """
    ring = np.asarray(polygon, dtype=float).reshape(-1, 2)
    if signed_area(ring) < 0.0:
        ring = ring[::-1]
    G, h = hull_constraints(ring)
    holes = _holes_inside(face, ring, G, h)
    loops = (ring,) + holes
    areas = [signed_area(loop) for loop in loops]  # holes clockwise: negative
    centroid = sum(a * _centroid(loop) for a, loop in zip(areas, loops)) / sum(areas)
    return PlanarFace(index=face.index, normal=face.normal, origin=face.origin, axes=face.axes,
                      area=float(sum(areas)), centroid=face.point(centroid),
                      triangles=face.triangles, loops_3d=tuple(face.point(lp) for lp in loops),
                      loops_2d=loops, is_convex=not holes, G=G, h=h)


def _holes_inside(face, ring, G, h):
    """
    Return the face's holes (clockwise (q, 2) loops) inside the convex ``ring`` (``G lam <= h``).

    A hole wholly inside stays a hole of the reachable face, so that no placement or region lies
    over it; one wholly outside is dropped. The reach polygon of ``hand.reach`` never crosses
    the face's boundary, but a shrunk or cut one may cross a hole: then ``HoleCrossed``.
    """
    holes = []
    for loop in face.loops_2d[1:]:
        loop = np.asarray(loop, dtype=float)
        inside = np.all(G @ loop.T <= h[:, None], axis=0)
        if inside.all():
            holes.append(loop)
        elif inside.any() or _edges_cross(ring, loop) or _inside_loop(ring[0], loop):
            raise HoleCrossed(f'the reachable part of face {face.index} crosses a hole')
    return tuple(holes)


class HoleCrossed(ValueError):
    """A convex part of a face whose boundary crosses one of the face's holes."""


def _edges_cross(ring, loop):
    """Return whether an edge of ``ring`` (q, 2) properly crosses an edge of ``loop`` (p, 2)."""
    a, b = ring, np.roll(ring, -1, axis=0)
    c, d = loop, np.roll(loop, -1, axis=0)

    def side(p, q, r):  # sign of the turn p -> q -> r, broadcast (q, p)
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))
    A, B, C, D = a[:, None], b[:, None], c[None], d[None]
    return bool(np.any((side(A, B, C) * side(A, B, D) < 0) & (side(C, D, A) * side(C, D, B) < 0)))


def _inside_loop(point, loop):
    """Return whether ``point`` (2,) lies inside the simple polygon ``loop`` (even-odd rule)."""
    x, y = point
    a, b = loop, np.roll(loop, -1, axis=0)
    up = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide='ignore', invalid='ignore'):
        at = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return bool(np.count_nonzero(up & (x < at)) % 2)


def shrunk_face(face, factor=SHRINK):
    """
    Return ``reachable_face`` shrunk about its centroid by ``factor`` (0, 1), None when the
    shrunk part would cross a hole of the face.
    """
    ring = np.asarray(face.loops_2d[0], dtype=float)
    centre = _centroid(ring)
    try:
        return reachable_face(face, centre + factor * (ring - centre))
    except HoleCrossed:
        return None


def face_without(face, lam, keep=CUT_KEEP):
    """
    Return a convex ``reachable_face`` cut so that it leaves out the failed placement ``lam``.

    The cut is the line across the polygon, perpendicular to the direction d from ``lam`` to the
    polygon's vertex farthest from it, at ``1 - keep`` of the way along d: the part towards that
    vertex (a ``keep`` share of the polygon's extent along d) is kept. So the next search looks
    away from where the check failed, wherever in the polygon that was (a shrink about the
    centroid would keep a failed centroid). None when nothing of positive area is left, or when
    the part would cross a hole of the face.
    """
    ring = np.asarray(face.loops_2d[0], dtype=float)
    lam = np.asarray(lam, dtype=float)
    far = ring[int(np.argmax(np.linalg.norm(ring - lam, axis=1)))]
    reach_along = float(np.linalg.norm(far - lam))
    if reach_along <= 0.0:
        return None
    d = (far - lam) / reach_along
    offset = float(lam @ d) + (1.0 - keep) * reach_along
    part = clip_half_plane(ring, d, offset)
    if len(part) < 3 or abs(signed_area(part)) <= 1e-12 * max(1.0, reach_along) ** 2:
        return None
    try:
        return reachable_face(face, part)
    except HoleCrossed:
        return None


def clip_half_plane(ring, direction, offset):
    """
    Return the part of a convex polygon (q, 2) where ``x . direction >= offset``, (p, 2).

    Sutherland-Hodgman against one line: written out because it is six lines and the polygons
    are small (scipy has no polygon clipping).
    """
    values = ring @ direction - offset
    out = []
    for i in range(len(ring)):
        j = (i + 1) % len(ring)
        if values[i] >= 0.0:
            out.append(ring[i])
        if (values[i] >= 0.0) != (values[j] >= 0.0):
            t = values[i] / (values[i] - values[j])
            out.append(ring[i] + t * (ring[j] - ring[i]))
    return np.array(out, dtype=float).reshape(-1, 2)


def _centroid(ring):
    """Return the area centroid of a simple polygon (q, 2), its vertex mean when degenerate."""
    x, y = ring[:, 0], ring[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2.0
    if abs(area) <= np.finfo(float).eps * max(1.0, float(np.abs(ring).max())) ** 2:
        return ring.mean(axis=0)
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)


def out_of_reach_message(reaches):
    """Say which fingers reach how much of their faces (the ones that reach too little first)."""
    parts = [f'finger {r.finger!r} reaches {100.0 * r.fraction:.1f} % of face {r.face}'
             for r in sorted(reaches, key=lambda r: r.reachable)]
    return 'out of reach: ' + '; '.join(parts) + ' (from the base pose, the other fingers where ' \
        'they are)'


def check_placement(problem, free_contacts, tol=DEFAULT_TOLERANCES, reaches=()):
    """
    Check a placement of the free fingers exactly (the module docstring's step 2).

    Parameters
    ----------
    problem : Problem
        With ``problem.hand``; ``free_contacts`` in its ``free_faces`` order.
    free_contacts : sequence of Contact
    tol : Tolerances
        ``ik_residual``, ``on_surface_distance``.
    reaches : tuple of FingerReach
        Carried into the answer.

    Returns
    -------
    PlacementCheck

    """
    hand = problem.hand
    model = hand.model
    limit = tol.on_surface_distance * float(problem.obj.characteristic_length)
    solved = {}  # the first finger's plain IK comes again below: solved once
    q_full, targets = _first_postures(problem, free_contacts, limit, tol, solved)
    if targets is None:  # some link penetrates: each finger in turn, from several starts
        q_full, targets = np.array(hand.posture, dtype=float), []
        for i, (finger, contact) in enumerate(zip(hand.free_fingers, free_contacts)):
            target, reason, penetrated = _placed_finger(problem, finger, contact, q_full, limit,
                                                        tol, solved)
            if target is None:
                return _blame(problem, i, reason, limit, penetrated)
            q_full[np.asarray(model.fingers[finger].joint_indices, dtype=int)] = target.q
            targets.append(target)
    failed, reason = _pads_clear(problem, targets, free_contacts, q_full, limit)
    if failed is not None:
        return PlacementCheck(None, failed, reason)
    state = model.joint_state(q_full)
    answer = HandAnswer(tuple(reaches), tuple(targets),
                        {'name': list(state['name']),
                         'position': [float(v) for v in state['position']]},
                        hand.fixed_fingers)
    return PlacementCheck(answer)


def _first_postures(problem, free_contacts, limit, tol, solved):
    """
    Return (q_full, targets) with every free finger at its first IK solution, when they pass
    ``_finger_target`` and the whole hand stays within ``limit`` of penetration (one test for
    all the fingers: the common case); else (None, None).
    """
    hand = problem.hand
    q_full, targets = np.array(hand.posture, dtype=float), []
    for finger, contact in zip(hand.free_fingers, free_contacts):
        target, _ = _finger_target(hand, finger, contact, q_full, tol, None, solved)
        if target is None:
            return None, None
        q_full[np.asarray(hand.model.fingers[finger].joint_indices, dtype=int)] = target.q
        targets.append(target)
    depth = float(hand.model.penetration(hand.base_pose, q_full, problem.obj.mesh,
                                         touching=hand.touching))
    return (q_full, targets) if depth <= limit else (None, None)


def _blame(problem, i, reason, limit, penetrated=False):
    """
    Return the failed check of free finger i, or of the hand when its current posture already
    penetrates the object (then no placement of the free fingers can help: ``failed`` None).
    """
    hand = problem.hand
    depth = float(hand.model.penetration(hand.base_pose, hand.posture, problem.obj.mesh,
                                         touching=hand.touching))
    if depth > limit:
        return PlacementCheck(None, None, f'at the current posture a link of the hand '
                              f'penetrates the object by {depth:.6g} mesh units (tolerance '
                              f'{limit:.6g})')
    return PlacementCheck(None, i, reason, penetrated)


def _placed_finger(problem, finger, contact, q_full, limit, tol, solved):
    """
    Return (FingerTarget, '', False) for a free finger at its contact with no link in the object.

    The finger's inverse kinematics first (``HandModel.solve_ik``: its starts stop once one is
    there); when that posture passes ``_finger_target`` but puts a link of the hand (this
    finger moved, the others as in ``q_full``) deeper than ``limit`` into the object, the
    collision-aware solve once more: every start (``hand.ik.STARTS``) runs to its end and, of the
    distinct postures that reach the contact, the first whose moved links miss the object is
    taken (a redundant finger reaches a target in many postures, and some put a distal link
    wider than its pad into the face), checked again with the whole hand. Else (None, the
    reason, whether a posture reached the contact but penetrated).
    """
    hand = problem.hand
    model = hand.model
    indices = np.asarray(model.fingers[finger].joint_indices, dtype=int)
    mesh = problem.obj.mesh
    depth = None
    for avoid in (False, True):
        target, reason = _finger_target(hand, finger, contact, q_full, tol,
                                        mesh if avoid else None, solved)
        if target is None:
            return None, reason, depth is not None
        seeded = np.array(q_full, dtype=float)
        seeded[indices] = target.q
        depth = float(model.penetration(hand.base_pose, seeded, mesh, touching=hand.touching))
        if depth <= limit:
            return target, '', False
    where = np.round(np.asarray(contact.position, dtype=float), 6).tolist()
    return None, (f'finger {finger!r} at {where} on face {contact.face}: a link of the hand '
                  f'penetrates the object by {depth:.6g} mesh units (tolerance {limit:.6g}) '
                  'in every posture that reaches it (every inverse kinematics start run to '
                  'its end)'), True


def _finger_target(hand, finger, contact, q_full, tol, mesh, solved):
    """
    Return (FingerTarget, '') for a free finger at its contact, or (None, why not).

    With ``mesh``, the collision-aware inverse kinematics (``HandModel.solve_ik``'s: of the
    reached postures, the first whose moved links miss it; the pads of ``hand.touching`` and
    this finger's own may touch). ``solved``: a dict of the solutions found for one placement,
    by finger, posture, target and mesh (the solve is deterministic).
    """
    model = hand.model
    spec = model.fingers[finger]
    radius = tip_radius(hand, finger)
    target = pad_target(contact.position, contact.normal, radius)
    key = (finger, np.asarray(q_full, dtype=float).tobytes(), target.tobytes(), mesh is None)
    solution = solved.get(key)
    if solution is None:
        solution = solved[key] = model.solve_ik(finger, hand.base_pose, q_full, target,
                                                mesh=mesh, touching=hand.touching)
    q = np.asarray(solution.q, dtype=float).reshape(-1)
    allowed = tol.ik_residual * float(spec.length)
    if not solution.reached:
        return None, (f'finger {finger!r} cannot reach its contact on face {contact.face}: '
                      f'inverse kinematics misses by {float(solution.distance):.6g} mesh units '
                      f'(tolerance {allowed:.6g})')
    indices = np.asarray(spec.joint_indices, dtype=int)
    lower = np.asarray(model.lower, dtype=float)[indices]
    upper = np.asarray(model.upper, dtype=float)[indices]
    outside = np.flatnonzero((q < lower - LIMIT_SLACK) | (q > upper + LIMIT_SLACK))
    if len(outside):
        names = [spec.joint_names[j] for j in outside]
        return None, f'finger {finger!r}: joints {names} outside their limits'
    centre = np.asarray(model.pad_centres(finger, hand.base_pose, q), dtype=float).reshape(3)
    residual = float(np.linalg.norm(centre - target))
    if not residual <= allowed:
        return None, (f'finger {finger!r}: forward kinematics of its joints puts the pad '
                      f'{residual:.6g} mesh units from its target (tolerance {allowed:.6g})')
    units = tuple(float(u) for u in np.asarray(model.joint_units, dtype=float)[indices])
    return FingerTarget(finger, tuple(spec.joint_names), q, residual, units), ''


def _pads_clear(problem, targets, contacts, q_full, limit):
    """Return (None, '') when no free pad sphere reaches into the object, else (finger, why)."""
    hand = problem.hand
    centres = np.array([np.asarray(hand.model.pad_centres(t.finger, hand.base_pose, t.q),
                                   dtype=float).reshape(3) for t in targets])
    _, distances, _ = problem.obj.closest_point(centres)
    for i, (target, contact) in enumerate(zip(targets, contacts)):
        radius = tip_radius(hand, target.finger)
        # the centre is outside (on the outward side of its face) and no nearer the surface
        # than its radius, less the contact position tolerance
        outside = float((centres[i] - contact.position) @ contact.normal) > 0.0
        if not outside or float(distances[i]) < radius - limit:
            return i, (f'finger {target.finger!r}: its pad sphere reaches into the object '
                       f'({float(distances[i]):.6g} mesh units from the surface, radius '
                       f'{radius:.6g})')
    return None, ''


def reach_table(hand, faces, fingers):
    """
    Return ``{(face index, finger): FingerReach}`` of every finger on every face.

    Parameters
    ----------
    hand : HandSetup
    faces : sequence of PlanarFace
    fingers : sequence of str

    """
    return {(int(face.index), finger): finger_reach(hand, finger, face)
            for face in faces for finger in fingers}


def reached_faces(table, candidates, fingers):
    """Return the candidate face indices at least one of ``fingers`` reaches, ascending."""
    return tuple(i for i in sorted(candidates)
                 if any(table[(int(i), f)].reachable for f in fingers))


# Assignments of at most this many fingers are enumerated (4! = 24: every frictional request);
# more (frictionless contacts allow 7 free fingers: 5,040 orders) are solved as an assignment
# problem (scipy's ``linear_sum_assignment``), the same best total.
ENUMERATED_FINGERS = 4
# The cost of an unreachable (face, finger) pair: more than any total of fractions (each <= 1)
UNREACHED_COST = 1e6


def assign_fingers(table, faces, fingers):
    """
    Return the fingers for ``faces`` (in order), each reaching its face, or None.

    Of the assignments of distinct ``fingers`` to the faces, the one with the largest total
    reached fraction. For ``len(faces) <= ENUMERATED_FINGERS`` (at most 24 orders) every
    assignment is tried, ties going to the first in ``itertools.permutations`` order
    (``assign_by_enumeration``, the reference); for more (up to 7 frictionless fingers: 5,040
    orders, per face tuple) scipy's ``linear_sum_assignment`` finds one of the same best total
    (``test_hand_planning`` holds that they agree). Both are deterministic.
    """
    if len(faces) <= ENUMERATED_FINGERS:
        return assign_by_enumeration(table, faces, fingers)
    from scipy.optimize import linear_sum_assignment
    reaches = [[table[(int(face), finger)] for finger in fingers] for face in faces]
    cost = np.array([[-r.fraction if r.reachable else UNREACHED_COST for r in row]
                     for row in reaches])
    rows, columns = linear_sum_assignment(cost)
    if len(rows) < len(faces) or not all(reaches[i][j].reachable
                                          for i, j in zip(rows, columns)):
        return None
    return tuple(fingers[j] for j in columns)


def assign_by_enumeration(table, faces, fingers):
    """``assign_fingers`` by trying every order of the fingers (the reference path)."""
    best, best_total = None, -1.0
    for order in itertools.permutations(fingers, len(faces)):
        reaches = [table[(int(face), finger)] for face, finger in zip(faces, order)]
        if all(r.reachable for r in reaches):
            total = sum(r.fraction for r in reaches)
            if total > best_total:
                best, best_total = tuple(order), total
    return best
