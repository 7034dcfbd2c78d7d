"""
Kinematic chains of a hand read from its URDF, and their forward kinematics over many postures.

The URDF is parsed by yourdfpy (no meshes loaded). Each joint on the path from the root link (the
hand's base frame) to a link becomes a ``ChainStep``: its fixed origin (4 x 4, parent link frame)
followed by its motion (revolute/continuous: rotation about ``axis``; prismatic: translation along
it; fixed: none). Own code, not yourdfpy's ``update_cfg``/``get_transform``: yourdfpy evaluates one
posture at a time through its scene graph (0.5-2 ms a posture in
``benchmarks/hand_kinematics_bench.py``), while the workspace sampling needs tens of thousands at
once; ``test_hand_kinematics`` checks these products against yourdfpy's forward kinematics (the
reference path) to 1e-9.
"""

from dataclasses import dataclass
import io
import re
from typing import Tuple

import numpy as np

from formclosure_core.errors import HandError
# yourdfpy logs a parse error before raising it (the HandError says it): importing
# ``geometry.urdf`` puts its filter on yourdfpy's logger, which turns those lines into debug lines
# (a filter, not a level set and restored around each parse: the node parses on several threads)
import formclosure_core.geometry.urdf  # noqa: F401

MOVABLE = ('revolute', 'continuous', 'prismatic')


@dataclass(frozen=True)
class ChainStep:
    """One joint of a chain: ``origin`` (4, 4) then ``kind`` motion about the unit ``axis``."""

    joint: str
    kind: str           # 'revolute' (continuous too), 'prismatic' or 'fixed'
    origin: np.ndarray  # (4, 4), scaled to mesh units
    axis: np.ndarray    # (3,) unit vector in the joint frame

    @property
    def rodrigues_parts(self):
        """Return (k k^T, I - k k^T, [k]x), the constant parts of a rotation about the axis."""
        parts = self.__dict__.get('_parts')
        if parts is None:
            k = self.axis
            outer = np.outer(k, k)
            cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
            parts = (outer, np.eye(3) - outer, cross)
            object.__setattr__(self, '_parts', parts)
        return parts


# A leading XML declaration: lxml refuses a str that names its encoding (it is text already).
XML_DECLARATION = re.compile(r'^\s*<\?xml[^>]*\?>')


def parse_urdf(urdf_text):
    """
    Return yourdfpy's ``Robot`` of a URDF text; HandError when it is not a readable URDF.

    A leading ``<?xml ... encoding="UTF-8"?>`` (as exported URDFs and ``robot_description``
    strings often start) is dropped first: the text is decoded already.
    """
    import yourdfpy  # only hands need it (and lxml)
    if not isinstance(urdf_text, str) or not urdf_text.strip():
        raise HandError('the hand URDF is empty')
    try:
        robot = yourdfpy.URDF.load(io.StringIO(XML_DECLARATION.sub('', urdf_text, count=1)),
                                   build_scene_graph=False,
                                   load_meshes=False, load_collision_meshes=False).robot
    except Exception as exc:  # yourdfpy and lxml raise many types on bad XML
        raise HandError(f'cannot read the hand URDF: {type(exc).__name__}: {exc}') from exc
    if not robot.links:
        raise HandError('the hand URDF has no link')
    return robot


def root_link(robot):
    """Return the name of the one link that is no joint's child (the hand's base frame)."""
    children = {joint.child for joint in robot.joints}
    roots = [link.name for link in robot.links if link.name not in children]
    if len(roots) != 1:
        raise HandError(f'the hand URDF must form one tree; root links: {roots}')
    return roots[0]


def chain_to(robot, link, scale=1.0) -> Tuple[ChainStep, ...]:
    """Return the steps from the root link to ``link``, root first; HandError if unknown."""
    names = {item.name for item in robot.links}
    if link not in names:
        raise HandError(f'the hand URDF has no link {link!r}')
    by_child = {joint.child: joint for joint in robot.joints}
    steps = []
    while link in by_child:
        joint = by_child[link]
        if joint.type not in MOVABLE + ('fixed',):
            raise HandError(f'joint {joint.name!r} has type {joint.type!r}; a hand may have '
                            f'revolute, continuous, prismatic and fixed joints')
        if joint.mimic is not None:
            raise HandError(f'joint {joint.name!r} mimics another joint; mimic joints are not '
                            f'supported')
        steps.append(_step(joint, scale))
        link = joint.parent
        if len(steps) > len(robot.joints):
            raise HandError('the hand URDF has a cycle of joints')
    return tuple(reversed(steps))


def _step(joint, scale):
    origin = np.eye(4) if joint.origin is None else np.array(joint.origin, float)
    origin[:3, 3] *= scale
    kind = 'fixed' if joint.type == 'fixed' else (
        'prismatic' if joint.type == 'prismatic' else 'revolute')
    axis = np.array([1.0, 0.0, 0.0]) if joint.axis is None else np.asarray(joint.axis, float)
    norm = np.linalg.norm(axis)
    if kind != 'fixed' and not (np.isfinite(norm) and norm > 0):
        raise HandError(f'joint {joint.name!r} has a zero axis')
    return ChainStep(joint.name, kind, origin, axis / norm if norm > 0 else axis)


def joint_limits(joint, scale=1.0):
    """Return (lower, upper) of a movable yourdfpy joint (continuous: -pi, pi; prismatic scaled)."""
    if joint.type == 'continuous':
        return -np.pi, np.pi
    limit = joint.limit
    if limit is None or limit.lower is None or limit.upper is None:
        raise HandError(f'joint {joint.name!r} has no <limit lower upper>')
    lower, upper = float(limit.lower), float(limit.upper)
    if joint.type == 'prismatic':
        lower, upper = lower * scale, upper * scale
    if not (np.isfinite(lower) and np.isfinite(upper) and lower <= upper):
        raise HandError(f'joint {joint.name!r} has limits [{lower}, {upper}]')
    return lower, upper


def motion(step, q):
    """Return the (N, 4, 4) motions of a movable step for joint values q (N,)."""
    q = np.asarray(q, float)
    out = np.zeros(q.shape + (4, 4))
    out[..., 3, 3] = 1.0
    if step.kind == 'prismatic':
        out[..., 0, 0] = out[..., 1, 1] = out[..., 2, 2] = 1.0
        out[..., :3, 3] = q[..., None] * step.axis
        return out
    # Rodrigues: R = I cos q + sin q [k]x + (1 - cos q) k k^T
    k = step.axis
    c, s = np.cos(q)[..., None, None], np.sin(q)[..., None, None]
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    out[..., :3, :3] = c * np.eye(3) + s * cross + (1.0 - c) * np.outer(k, k)
    return out


def chain_frames(steps, q, with_joints=True, shared=None):
    """
    Return every joint frame of a chain and the end frame, vectorized.

    Frames are carried as rotations (N, 3, 3) and translations (N, 3); a joint's origin multiplies
    them as one constant matrix, a revolute joint's motion as the stacked rotations of Rodrigues'
    formula R(q) = cos q I + sin q [k]x + (1 - cos q) k k^T. ``chain_frames_plain`` (4 x 4
    ``motion`` matrices composed step by step) is the plain path it must equal
    (``test_hand_kinematics``).

    Parameters
    ----------
    steps : tuple of ChainStep
    q : (N, j) float
        The values of the chain's movable steps, in chain order.
    shared : dict, optional
        Without ``with_joints``: the frames after each prefix of steps (keyed by their joint
        names), kept across calls for chains of one tree at one set of postures (the links of
        a hand: ``HandModel.link_frames``), so that a joint common to many links' chains is
        composed once; the same operations in the same order, so the same numbers.

    Returns
    -------
    joints : (N, j, 4, 4)
        The frame of each movable joint (after its origin, before its motion), base frame;
        (N, 0, 4, 4) without ``with_joints``.
    end : (N, 4, 4)
        The end link's frame, base frame.

    """
    q = np.atleast_2d(np.asarray(q, float))
    n = q.shape[0]
    rotation, translation = np.broadcast_to(np.eye(3), (n, 3, 3)), np.zeros((n, 3))
    joints = []
    column = 0
    if shared is not None and not with_joints:
        return joints, _shared_end(steps, q, shared, rotation, translation)
    for step in steps:
        translation = translation + rotation @ step.origin[:3, 3]
        rotation = rotation @ step.origin[:3, :3]
        if step.kind != 'fixed':
            if with_joints:
                joints.append(_homogeneous(rotation, translation))
            if step.kind == 'prismatic':
                translation = translation + q[:, column, None] * (rotation @ step.axis)
            else:
                rotation = rotation @ _rodrigues(step, q[:, column])
            column += 1
    stacked = np.stack(joints, axis=1) if joints else np.zeros((n, 0, 4, 4))
    return stacked, _homogeneous(rotation, translation)


def _shared_end(steps, q, shared, rotation, translation):
    """Return ``chain_frames``' end frame, reading and filling ``shared`` by prefix."""
    key, column = (), 0
    for step in steps:
        key += (step.joint,)
        known = shared.get(key)
        if known is None:
            translation = translation + rotation @ step.origin[:3, 3]
            rotation = rotation @ step.origin[:3, :3]
            if step.kind == 'prismatic':
                translation = translation + q[:, column, None] * (rotation @ step.axis)
            elif step.kind != 'fixed':
                rotation = rotation @ _rodrigues(step, q[:, column])
            shared[key] = rotation, translation
        else:
            rotation, translation = known
        column += step.kind != 'fixed'
    return _homogeneous(rotation, translation)


def _rodrigues(step, angle):
    """Return the (N, 3, 3) rotations by angle (N,) about a step's unit axis."""
    outer, rest, cross = step.rodrigues_parts
    return outer + np.cos(angle)[:, None, None] * rest + np.sin(angle)[:, None, None] * cross


def _homogeneous(rotation, translation):
    out = np.zeros(rotation.shape[:-2] + (4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def chain_frames_plain(steps, q):
    """Return the end frames (N, 4, 4) by composing 4 x 4 ``motion`` matrices (the plain path)."""
    q = np.atleast_2d(np.asarray(q, float))
    frame = np.broadcast_to(np.eye(4), (len(q), 4, 4))
    column = 0
    for step in steps:
        frame = frame @ step.origin
        if step.kind != 'fixed':
            frame = frame @ motion(step, q[:, column])
            column += 1
    return frame
