"""
``HandModel``: a hand read from its URDF, with fingertip pads, kinematics, reach and collisions.

Frames: the hand's base frame is the URDF's root link (lengths times ``scale``: mesh units);
``base_pose`` (4, 4) maps base-frame points into the object frame. Joint values are radians
(prismatic: mesh units), in ``joint_names`` order for a whole-hand posture ``q_full``; named
values (``full_posture``'s input, ``joint_state``'s output, what documents and ROS JointState
carry) are in the URDF's own units: a prismatic joint's in the URDF's lengths, its mesh units
divided by ``scale`` (``joint_units``).
"""

from dataclasses import dataclass
import os
import threading
from types import MappingProxyType
from typing import Mapping, Optional

import numpy as np

from formclosure_core.errors import HandError
from formclosure_core.hand import chains, collision, ik, reach
from formclosure_core.hand.fingers import Finger, FingerSpec
from formclosure_core.hand.poses import check_pose, rigid_inverse


# Link frames kept per model (``HandModel._link_end``): a few requests' penetration tests.
LINK_FRAMES_KEPT = 4096


@dataclass(frozen=True)
class IKSolution:
    """
    ``q`` (j,) the joints; ``residual`` mesh units; ``reached``; ``distance`` (0 if reached).

    ``penetration`` (mesh units) is the depth of the finger's links in the object when ``solve_ik``
    was given a mesh (None otherwise).
    """

    q: np.ndarray
    residual: float
    reached: bool
    distance: float
    penetration: Optional[float] = None


class HandModel:
    """A hand: its movable joints, their limits, fingers and collision shapes (module docstring)."""

    def __init__(self, robot, fingers, base_dir=None, scale=1.0, opener=None):
        if not (np.isfinite(scale) and scale > 0):
            raise HandError(f'the hand scale must be positive, got {scale!r}')
        collision.require_fcl()  # before any work: the collision tests need it
        self.scale = float(scale)
        self.base_link = chains.root_link(robot)
        movable = [j for j in robot.joints if j.type in chains.MOVABLE]
        self.joint_names = tuple(j.name for j in movable)
        limits = {j.name: chains.joint_limits(j, self.scale) for j in movable}
        # mesh units per URDF unit of each joint's value: scale for a prismatic joint, else 1
        self.joint_units = np.array([self.scale if j.type == 'prismatic' else 1.0
                                     for j in movable])
        self.lower = np.array([limits[n][0] for n in self.joint_names])
        self.upper = np.array([limits[n][1] for n in self.joint_names])
        index_of = {name: i for i, name in enumerate(self.joint_names)}
        self.fingers = MappingProxyType(self._fingers(robot, fingers, index_of, limits))
        self._link_chains = {}
        self._shapes = []
        for link in robot.links:
            shapes = collision.link_shapes(link, base_dir, self.scale, opener)
            if shapes:
                self._link_chains[link.name] = self._chain(robot, link.name, index_of)
                self._shapes.extend(shapes)
        for finger in self.fingers.values():
            self._link_chains.setdefault(finger.spec.tip_link, self._chain(
                robot, finger.spec.tip_link, index_of))
        self._link_ends = {}  # (link, its joint values) -> frame in the base frame (``_link_end``)
        self._fcl = {}  # id(mesh) -> (mesh, its fcl object), at most 4; a node plans on threads
        self._fcl_lock = threading.Lock()

    @classmethod
    def from_urdf(cls, urdf_text: str, fingers: Mapping[str, FingerSpec], base_dir=None,
                  scale=1.0, opener=None):
        """
        Read a hand from its URDF text (never a path: ``from_urdf_file`` reads a file).

        ``fingers`` maps each name to its ``FingerSpec``; ``base_dir`` resolves relative collision
        mesh names (default: the current folder); ``scale`` multiplies every URDF length (URDF
        units to mesh units); ``opener`` (``path -> binary file``, e.g.
        ``mesh_cache.ConfinedOpener``) reads the collision meshes (default: any path). Raises
        HandError for a text that is not XML (a path given as the text too), a malformed URDF,
        an unknown tip link, a finger without joints, two fingers sharing a joint; the opener's
        errors (``PathNotAllowed``, ...) as they are.
        """
        if isinstance(urdf_text, str) and urdf_text.strip() and \
                not urdf_text.lstrip('\ufeff \t\r\n').startswith('<'):
            shown = urdf_text.strip()[:60]
            raise HandError(f'the hand URDF text is not XML (it begins {shown!r}); a URDF is '
                            'given as its text, a file by the request\'s hand.urdf')
        return cls(chains.parse_urdf(urdf_text), fingers, base_dir, scale, opener)

    @classmethod
    def from_urdf_file(cls, path, fingers: Mapping[str, FingerSpec], base_dir=None, scale=1.0,
                       opener=None):
        """
        Read a hand from a .urdf file (the Python API; documents read the file themselves,
        confined, and give ``from_urdf`` its text).

        ``opener`` (``path -> binary file``; default ``mesh_io.open_file``: any path) reads the
        file and its collision meshes; ``base_dir`` defaults to the file's folder. Raises as
        ``from_urdf``, HandError for a file that is not UTF-8, the opener's errors
        (``MeshNotFound``, ``PathNotAllowed``, ...) as they are.
        """
        from formclosure_core.geometry.mesh_io import open_file
        path = os.fspath(path)
        with (open_file if opener is None else opener)(path) as handle:
            data = handle.read()
        try:
            text = data.decode('utf-8')
        except UnicodeDecodeError:
            raise HandError(f'the hand URDF {path!r} is not UTF-8 text') from None
        if base_dir is None:
            base_dir = os.path.dirname(os.path.abspath(path))
        return cls.from_urdf(text, fingers, base_dir, scale, opener)

    def _fingers(self, robot, specs, index_of, limits):
        if not specs:
            raise HandError('a hand needs at least one finger')
        fingers, owner = {}, {}
        for name, spec in specs.items():
            if not isinstance(spec, FingerSpec):
                raise HandError(f'finger {name!r}: expected a FingerSpec')
            steps = chains.chain_to(robot, spec.tip_link, self.scale)
            finger = Finger.build(spec, steps, index_of, limits, self.scale)
            for joint in finger.joint_names:
                if joint in owner:
                    raise HandError(f'fingers {owner[joint]!r} and {name!r} share joint {joint!r}')
                owner[joint] = name
            fingers[name] = finger
        return fingers

    def _chain(self, robot, link, index_of):
        steps = chains.chain_to(robot, link, self.scale)
        return steps, np.array([index_of[s.joint] for s in steps if s.kind != 'fixed'], int)

    # --- postures -------------------------------------------------------------------------

    def finger(self, name):
        """Return the Finger called name; HandError naming the known ones otherwise."""
        try:
            return self.fingers[name]
        except KeyError:
            raise HandError(f'no finger {name!r}; fingers: {", ".join(self.fingers)}') from None

    def full_posture(self, joint_positions: Mapping[str, float]):
        """
        Return q_full (n,) from name -> value in URDF units; HandError for unknown or missing joints.

        A prismatic joint's value (the URDF's length unit, as a ROS JointState gives it) is
        multiplied by ``scale`` into mesh units (``joint_units``).
        """
        unknown = sorted(set(joint_positions) - set(self.joint_names))
        missing = [name for name in self.joint_names if name not in joint_positions]
        if unknown or missing:
            raise HandError('joint positions: ' + '; '.join(filter(None, [
                unknown and f'unknown joints {unknown}', missing and f'missing joints {missing}'])))
        q = np.array([float(joint_positions[name]) for name in self.joint_names])
        if not np.all(np.isfinite(q)):
            raise HandError('joint positions must be finite')
        return q * self.joint_units

    def joint_state(self, q_full):
        """
        Return ``{'name': [...], 'position': [...]}`` in ``joint_names`` order, URDF units.

        ``full_posture``'s inverse: prismatic values divided by ``scale``.
        """
        q_full = self._check_full(q_full)
        return {'name': list(self.joint_names),
                'position': [float(v) for v in q_full / self.joint_units]}

    def _check_full(self, q_full):
        q_full = np.asarray(q_full, float)
        if q_full.shape != (len(self.joint_names),):
            raise HandError(f'a hand posture has {len(self.joint_names)} joint values; got '
                            f'shape {q_full.shape}')
        return q_full

    # --- kinematics -----------------------------------------------------------------------

    def pad_centres(self, finger_name, base_pose, q):
        """Return the pad centres (N, 3) (or (3,) for q (j,)), object frame, of q (N, j)."""
        finger = self.finger(finger_name)
        base_pose = check_pose(base_pose)
        single = np.ndim(q) == 1
        pads = finger.pads(finger.check_q(q)) @ base_pose[:3, :3].T + base_pose[:3, 3]
        return pads[0] if single else pads

    def solve_ik(self, finger_name, base_pose, q_full, target, mesh=None, touching=()):
        """
        Put a finger's pad centre at ``target`` (3,) (object frame) within the joint limits.

        Damped least squares from several starts (``ik``): q_full's values of this finger, the
        middle of its limits and seeded random ones. ``reached`` when the residual is <=
        1e-4 * finger.length; otherwise ``distance`` is the residual of the best start. With a
        ``mesh`` (object frame) every start runs to its end and, of the reached ones (best
        residual first), the first whose links miss the mesh is returned (else the one that
        penetrates least): ``penetration`` says how deep. The finger's own pad and the pads of
        ``touching`` may touch.
        """
        finger = self.finger(finger_name)
        to_base = rigid_inverse(check_pose(base_pose))
        target = np.asarray(target, float).reshape(-1)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise HandError('an IK target is 3 finite numbers')
        q_full = self._check_full(q_full)
        in_base = (target @ to_base[:3, :3].T + to_base[:3, 3])[None]
        depth = None
        if mesh is None:
            q, residual = ik.solve_many(finger, in_base, q_full[finger.joint_indices])
        else:
            q, residual, depth = self._collision_free_ik(finger, base_pose, q_full, in_base, mesh,
                                                         touching)
            depth = float(depth[0])
        reached = bool(residual[0] <= ik.REACHED * finger.length)
        return IKSolution(q[0], float(residual[0]), reached,
                          0.0 if reached else float(residual[0]), depth)

    def _collision_free_ik(self, finger, base_pose, q_full, targets, mesh, touching=(),
                           extra=None, stall=0, batched=True):
        """Return q (T, j), residual (T,), penetration (T,): per target, a reached start whose
        links miss the mesh if there is one (best residual first), else the shallowest (inf:
        not reached). ``extra``, ``stall``: ``ik``'s options; ``batched``: every candidate's
        penetration in one ``penetrations`` call, else one ``penetration`` call each until a
        clear one (the reference path; both choose the same)."""
        q, residual = ik.solve_starts(finger, targets, q_full[finger.joint_indices],
                                      extra=extra, stall=stall)
        allowed = tuple(touching) + (finger.spec.name,)
        rows = np.arange(len(q))
        first = np.argmin(residual, axis=1)
        best_q, best_r, best_d = q[rows, first], residual[rows, first], np.full(len(q), np.inf)
        candidates = [self._distinct_reached(finger, q[t], residual[t]) for t in rows]
        if batched:
            flat = [(t, k) for t in rows for k in candidates[t]]
            if not flat:
                return best_q, best_r, best_d
            trials = np.broadcast_to(q_full, (len(flat), len(q_full))).copy()
            trials[:, finger.joint_indices] = [q[t, k] for t, k in flat]
            depths = self.penetrations(base_pose, trials, mesh, touching=allowed,
                                       only=(finger.spec.name,))
            by_target = {}
            for (t, k), depth in zip(flat, depths):
                by_target.setdefault(t, []).append((k, depth))
            for t, tried in by_target.items():
                k, depth = min(tried, key=lambda item: item[1])  # the first of the shallowest
                best_q[t], best_r[t], best_d[t] = q[t, k], residual[t, k], depth
            return best_q, best_r, best_d
        for t in rows:
            for k in candidates[t]:
                trial = q_full.copy()
                trial[finger.joint_indices] = q[t, k]
                depth = self.penetration(base_pose, trial, mesh, touching=allowed,
                                         only=(finger.spec.name,))
                if depth < best_d[t]:
                    best_q[t], best_r[t], best_d[t] = q[t, k], residual[t, k], depth
                if depth == 0.0:
                    break
        return best_q, best_r, best_d

    @staticmethod
    def _distinct_reached(finger, q, residual):
        """Return the starts (indices) that reached their target, best residual first, one of
        each solution (starts within 1e-3 in every joint found the same one)."""
        kept = []
        for k in np.argsort(residual, kind='stable'):
            if residual[k] > ik.REACHED * finger.length:
                break
            if not any(np.abs(q[k] - q[other]).max() < 1e-3 for other in kept):
                kept.append(int(k))
        return kept

    def reachable_polygon(self, finger_name, base_pose, q_full, face, radius=None, mesh=None,
                          touching=(), fast=True, stop=None):
        """
        Return the ``Reach`` of a finger on a ``PlanarFace``: the convex part of the face (lam
        coordinates, mesh units, counter-clockwise) whose contacts p have p + radius * normal
        reachable by the pad centre, and its fraction of the face's area (``reach``'s docstring:
        an under-approximation whose vertices and edge samples are checked by IK). ``radius``
        defaults to the finger's pad radius. With a ``mesh`` (the object, object frame) a checked
        point counts only when ``solve_ik(..., mesh, touching)`` finds a posture whose links miss
        the mesh (slower: a penetration test per checked point and IK solution, batched:
        ``penetrations``). ``fast=False`` is the reference path (``reach``'s docstring).
        ``stop() -> bool``, asked before each refinement round, ends the work early: the answer
        is then None (a caller's deadline).
        """
        finger = self.finger(finger_name)
        base_pose = check_pose(base_pose)
        to_base = rigid_inverse(base_pose)
        radius = finger.tip_radius if radius is None else float(radius)
        q_full = self._check_full(q_full)

        def collision_free(targets, extra=None, stall=0):
            _, residual, depth = self._collision_free_ik(finger, base_pose, q_full, targets,
                                                         mesh, touching, extra, stall, fast)
            return (residual <= ik.REACHED * finger.length) & (depth == 0.0)
        return reach.reachable_polygon(finger, to_base, face, radius,
                                       q_full[finger.joint_indices],
                                       None if mesh is None else collision_free, fast, stop)

    # --- collisions -----------------------------------------------------------------------

    def link_frames(self, base_pose, q_full, links=None):
        """Return {link: (4, 4) frame in the object frame} for the links with shapes or pads
        (or for ``links`` among them)."""
        base_pose, q_full = check_pose(base_pose), self._check_full(q_full)
        frames, shared = {}, {}  # shared: the links' chains share their first joints
        for link, (steps, indices) in self._link_chains.items():
            if links is None or link in links:
                frames[link] = base_pose @ self._link_end(link, steps, q_full[indices], shared)
        return frames

    def _link_end(self, link, steps, q, shared):
        """Return a link's (4, 4) frame in the base frame at its chain's joint values ``q``.

        Kept by (link, q) (``LINK_FRAMES_KEPT`` at the most, then forgotten at once): the
        penetration tests of one request move one finger at a time, so the palm's and the other
        fingers' links come again with the same values. A race between threads at worst
        composes a frame twice."""
        key = (link, q.tobytes())
        end = self._link_ends.get(key)
        if end is None:
            _, ends = chains.chain_frames(steps, q[None], with_joints=False, shared=shared)
            end = ends[0]
            if len(self._link_ends) >= LINK_FRAMES_KEPT:
                self._link_ends.clear()
            self._link_ends[key] = end
        return end

    def placed_shapes(self, base_pose, q_full, touching=(), only=None):
        """
        Return [(Shape, (4, 4) object-frame pose)]: the URDF's shapes and the pad spheres.

        Left out: the pads of the ``touching`` fingers and any collision sphere inside them; with
        ``only`` (finger names), every shape not moved by those fingers' joints (the palm too).
        """
        chosen, links, touching_fingers = self._selection(touching, only)
        frames = self.link_frames(base_pose, q_full, None if links is None else links | {
            f.spec.tip_link for f in touching_fingers})
        pads = [(frames[f.spec.tip_link][:3, :3] @ f.tip_offset + frames[f.spec.tip_link][:3, 3],
                 f) for f in touching_fingers]
        placed = []
        for shape in self._shapes:
            if links is not None and shape.link not in links:
                continue
            pose = frames[shape.link] @ shape.origin
            if not any(_inside_pad(shape, pose, centre, finger) for centre, finger in pads):
                placed.append((shape, pose))
        for shape in self._pad_spheres(touching, chosen):
            placed.append((shape, frames[shape.link] @ shape.origin))
        return placed

    def _selection(self, touching, only):
        """Return (the ``only`` fingers by name or None, the links they move or None, the
        touching fingers): what ``placed_shapes`` and ``_placed_batch`` check."""
        chosen = None if only is None else {name: self.finger(name) for name in only}
        links = None if only is None else set().union(
            *(self._moved_links(finger) for finger in chosen.values()))
        return chosen, links, [self.finger(name) for name in touching]

    def _pad_spheres(self, touching, chosen):
        """Return the pad spheres checked (those of fingers neither touching nor left out by
        ``chosen``), each a sphere Shape on its tip link at the pad offset."""
        shapes = []
        for name, finger in self.fingers.items():
            if name in touching or finger.tip_radius <= 0 or (chosen is not None
                                                               and name not in chosen):
                continue
            pad = np.eye(4)
            pad[:3, 3] = finger.tip_offset
            shapes.append(collision.make_shape(finger.spec.tip_link, 'sphere', pad,
                                               (finger.tip_radius,)))
        return shapes

    def _moved_links(self, finger):
        """Return the links (with shapes or pads) that a finger's joints move."""
        joints = set(finger.joint_indices.tolist())
        return {link for link, (_, indices) in self._link_chains.items()
                if joints & set(indices.tolist())}

    def penetration(self, base_pose, q_full, mesh, touching=(), only=None):
        """
        Return the largest penetration depth (mesh units, >= 0) of the hand's shapes into a mesh.

        The shapes are the URDF's collisions and every finger's pad sphere; for the fingers named
        in ``touching`` the pad sphere, and any collision sphere inside it, are left out (they may
        touch). ``only`` (finger names) checks just the shapes those fingers move (e.g. the one
        finger being placed). See ``collision`` for how depth is measured.
        """
        import fcl
        placed = self.placed_shapes(base_pose, q_full, touching, only)
        if not placed:
            return 0.0
        target = self._object_bvh(mesh)
        request = fcl.CollisionRequest()
        centres = np.array([pose[:3, 3] for _, pose in placed])
        inside = collision.winding_numbers(mesh, centres) > 0.5
        hits = []
        for i, (shape, pose) in enumerate(placed):
            if inside[i]:
                hits.append(i)
                continue
            body = fcl.CollisionObject(shape.fcl_geometry(), fcl.Transform(pose[:3, :3],
                                                                           pose[:3, 3]))
            if fcl.collide(body, target, request, fcl.CollisionResult()):
                hits.append(i)
        if not hits:
            return 0.0
        depths = collision.hit_depths(mesh, [placed[i][0] for i in hits],
                                      [placed[i][1] for i in hits])
        return float(depths.max())

    def penetrations(self, base_pose, q_fulls, mesh, touching=(), only=None):
        """
        Return ``penetration`` of each of many postures q_fulls (P, n), (P,) float >= 0.

        The same shapes, tests and depths as ``penetration`` (the reference path, one posture a
        call; ``test_hand_collision`` holds that they agree), batched: forward kinematics of each
        link for all postures in one call, the wholly-inside test of every placed shape's centre
        in one call, python-fcl's boolean test only for shapes whose bounding sphere meets the
        object's bounding box, and the sampled depths of all hits at once (``collision``'s fast
        inside test and depths: face planes on a convex object, equal to rounding).
        """
        import fcl
        base_pose = check_pose(base_pose)
        q_fulls = np.asarray(q_fulls, float)
        if q_fulls.ndim != 2 or q_fulls.shape[1] != len(self.joint_names):
            raise HandError(f'hand postures are (P, {len(self.joint_names)}); got shape '
                            f'{q_fulls.shape}')
        shapes, poses, kept = self._placed_batch(base_pose, q_fulls, touching, only)
        count = len(q_fulls)
        if not shapes:
            return np.zeros(count)
        centres = poses[:, :, :3, 3]                                     # (S, P, 3)
        inside = collision.inside_points(mesh, centres.reshape(-1, 3), fast=True).reshape(
            centres.shape[:2]) & kept
        low, high = mesh.bounds
        gap = np.linalg.norm(np.maximum(0.0, np.maximum(low - centres, centres - high)), axis=2)
        near = kept & ~inside & (gap <= np.array([s.bound for s in shapes])[:, None])
        hits = inside.copy()
        target, request = self._object_bvh(mesh), fcl.CollisionRequest()
        for i, p in zip(*np.nonzero(near)):
            pose = poses[i, p]
            body = fcl.CollisionObject(shapes[i].fcl_geometry(),
                                       fcl.Transform(pose[:3, :3], pose[:3, 3]))
            hits[i, p] = fcl.collide(body, target, request, fcl.CollisionResult()) > 0
        out = np.zeros(count)
        pairs = list(zip(*np.nonzero(hits)))
        if pairs:
            depths = collision.hit_depths(mesh, [shapes[i] for i, _ in pairs],
                                          [poses[i, p] for i, p in pairs], fast=True)
            np.maximum.at(out, [p for _, p in pairs], depths)
        return out

    def _placed_batch(self, base_pose, q_fulls, touching=(), only=None):
        """Return (shapes, poses (S, P, 4, 4), kept (S, P) bool): ``placed_shapes`` for many
        postures (a collision sphere inside a touching pad is not kept in that posture)."""
        chosen, links, touching_fingers = self._selection(touching, only)
        wanted = None if links is None else links | {f.spec.tip_link for f in touching_fingers}
        frames, shared = {}, {}
        for link, (steps, indices) in self._link_chains.items():
            if wanted is None or link in wanted:
                _, end = chains.chain_frames(steps, q_fulls[:, indices], with_joints=False,
                                             shared=shared)
                frames[link] = base_pose @ end
        pads = [(frames[f.spec.tip_link][:, :3, :3] @ f.tip_offset
                 + frames[f.spec.tip_link][:, :3, 3], f) for f in touching_fingers]
        shapes, poses, kept = [], [], []
        for shape in self._shapes:
            if links is not None and shape.link not in links:
                continue
            pose = frames[shape.link] @ shape.origin
            out = np.zeros(len(q_fulls), bool)
            for centre, finger in pads:
                out |= _inside_pad(shape, pose, centre, finger)
            shapes.append(shape), poses.append(pose), kept.append(~out)
        for shape in self._pad_spheres(touching, chosen):
            shapes.append(shape)
            poses.append(frames[shape.link] @ shape.origin)
            kept.append(np.ones(len(q_fulls), bool))
        if not shapes:
            return [], np.zeros((0, len(q_fulls), 4, 4)), np.zeros((0, len(q_fulls)), bool)
        return shapes, np.stack(poses), np.stack(kept)

    def _object_bvh(self, mesh):
        import fcl
        import trimesh.collision
        key = id(mesh)
        with self._fcl_lock:  # the node's threads share models (``documents.hand_request``)
            cached = self._fcl.get(key)
            if cached is None or cached[0] is not mesh:
                if len(self._fcl) >= 4:
                    self._fcl.pop(next(iter(self._fcl)))
                cached = (mesh, fcl.CollisionObject(trimesh.collision.mesh_to_BVH(mesh),
                                                    fcl.Transform()))
                self._fcl[key] = cached
            return cached[1]


def _inside_pad(shape, pose, centre, finger):
    """Whether a sphere shape placed at pose(s) (..., 4, 4) lies within a touching finger's pad
    sphere about centre(s) (..., 3): bool, or (...,) bool for many postures."""
    if shape.kind != 'sphere':
        return False
    slack = 1e-6 * finger.length
    gap = np.linalg.norm(pose[..., :3, 3] - centre, axis=-1)
    return gap + shape.size[0] <= finger.tip_radius + slack
