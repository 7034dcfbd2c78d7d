"""
Fingers: the chain from the hand's base to a fingertip pad, its forward kinematics and Jacobian.

A finger's pad is a sphere (``FingerSpec.tip_radius``) centred at ``tip_offset`` in its tip link's
frame. Everything here is in the hand's base frame and mesh units (the URDF's lengths times the
model's scale); ``HandModel`` maps to the object frame with ``base_pose``.
"""

from dataclasses import dataclass
from typing import Tuple

import numpy as np

from formclosure_core.errors import HandError
from formclosure_core.hand.chains import ChainStep, chain_frames


@dataclass(frozen=True)
class FingerSpec:
    """
    A fingertip: its name, the link carrying its pad, the pad sphere's centre and radius.

    ``tip_offset`` (3,) is in the tip link's frame and ``tip_radius`` > 0, both in the URDF's units
    (scaled with the hand by ``HandModel.from_urdf(..., scale)``).
    """

    name: str
    tip_link: str
    tip_offset: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    tip_radius: float = 0.0

    def __post_init__(self):
        offset = np.asarray(self.tip_offset, float).reshape(-1)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise HandError(f'finger {self.name!r}: tip_offset must be 3 finite numbers')
        if not (np.isfinite(self.tip_radius) and self.tip_radius >= 0):
            raise HandError(f'finger {self.name!r}: tip_radius must be finite and >= 0')
        object.__setattr__(self, 'tip_offset', tuple(float(v) for v in offset))
        object.__setattr__(self, 'tip_radius', float(self.tip_radius))


@dataclass(frozen=True, eq=False)
class Finger:
    """
    One finger of a ``HandModel``.

    Attributes
    ----------
    spec : FingerSpec
        As given (URDF units).
    joint_names : tuple of str
        Its movable joints, base to tip.
    joint_indices : (j,) int
        Their positions in ``HandModel.joint_names``.
    length : float
        Mesh units: the lengths of the joint offsets after its first joint, plus the pad's offset
        (the scale of the IK tolerance).
    lower, upper : (j,) float
        Its joint limits (rad; prismatic: mesh units; continuous joints: -pi, pi).
    tip_offset : (3,) float
        The pad centre in the tip link's frame, mesh units.
    tip_radius : float
        The pad radius, mesh units.
    steps : tuple of ChainStep
        The joints from the base link to the tip link.

    """

    spec: FingerSpec
    joint_names: Tuple[str, ...]
    joint_indices: np.ndarray
    length: float
    lower: np.ndarray
    upper: np.ndarray
    tip_offset: np.ndarray
    tip_radius: float
    steps: Tuple[ChainStep, ...]

    @classmethod
    def build(cls, spec, steps, index_of, limits, scale):
        """Make a finger from its chain; HandError when it has no movable joint or no length."""
        movable = [step for step in steps if step.kind != 'fixed']
        if not movable:
            raise HandError(f'finger {spec.name!r}: no movable joint between the base and '
                            f'{spec.tip_link!r}')
        tip_offset = np.asarray(spec.tip_offset, float) * scale
        first = steps.index(movable[0])
        length = float(sum(np.linalg.norm(step.origin[:3, 3]) for step in steps[first + 1:])
                       + np.linalg.norm(tip_offset))
        if length <= 0:
            raise HandError(f'finger {spec.name!r} has zero length (its joints and pad coincide)')
        names = tuple(step.joint for step in movable)
        bounds = np.array([limits[name] for name in names], float)
        return cls(spec, names, np.array([index_of[name] for name in names], int), length,
                   bounds[:, 0], bounds[:, 1], tip_offset, spec.tip_radius * scale,
                   tuple(steps))

    def check_q(self, q):
        """Return q as an (N, j) array; HandError when its last axis is not the finger's j."""
        q = np.asarray(q, float)
        if q.shape[-1:] != (len(self.joint_names),) or q.ndim > 2:
            raise HandError(f'finger {self.spec.name!r} has {len(self.joint_names)} joints; '
                            f'got postures of shape {q.shape}')
        return np.atleast_2d(q)

    def pads(self, q):
        """Return the pad centres (N, 3), base frame, for postures q (N, j)."""
        _, end = chain_frames(self.steps, q)
        return end[:, :3, :3] @ self.tip_offset + end[:, :3, 3]

    def pads_and_jacobians(self, q):
        """
        Return the pad centres (N, 3) and their position Jacobians (N, 3, j), base frame.

        Column i is d pad / d q_i: axis x (pad - joint origin) for a revolute joint, the axis for a
        prismatic one (axes in the base frame).
        """
        joints, end = chain_frames(self.steps, q)
        pad = end[:, :3, :3] @ self.tip_offset + end[:, :3, 3]
        axes = np.stack([joints[:, i, :3, :3] @ step.axis for i, step in enumerate(
            s for s in self.steps if s.kind != 'fixed')], axis=2)          # (N, 3, j)
        lever = pad[:, :, None] - joints[:, :, :3, 3].transpose(0, 2, 1)   # (N, 3, j)
        revolute = np.array([s.kind == 'revolute' for s in self.steps if s.kind != 'fixed'])
        jacobian = np.where(revolute, np.cross(axes, lever, axis=1), axes)
        return pad, jacobian
