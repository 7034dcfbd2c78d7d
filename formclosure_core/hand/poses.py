"""Rigid poses as 4 x 4 matrices (geometry_msgs/Pose convention: position, quaternion x y z w)."""

import numpy as np

from formclosure_core.errors import HandError


def pose_matrix(position, orientation_xyzw):
    """
    Return the (4, 4) homogeneous matrix of a pose.

    Parameters
    ----------
    position : (3,) float
        Translation, mesh units.
    orientation_xyzw : (4,) float
        Unit quaternion (x, y, z, w) as in geometry_msgs/Pose; normalized here (HandError when its
        norm is not within 1e-3 of 1, or not finite).

    Returns
    -------
    (4, 4) float
        Maps points of the pose's child frame (the hand's base frame) into its parent frame.

    """
    position = np.asarray(position, float).reshape(-1)
    quaternion = np.asarray(orientation_xyzw, float).reshape(-1)
    if position.shape != (3,) or quaternion.shape != (4,):
        raise HandError('a pose needs a position [x, y, z] and an orientation [x, y, z, w]')
    norm = np.linalg.norm(quaternion)
    if not (np.all(np.isfinite(position)) and np.isfinite(norm) and abs(norm - 1.0) <= 1e-3):
        raise HandError(f'a pose needs a finite position and a unit quaternion (norm {norm:.6g})')
    x, y, z, w = quaternion / norm
    matrix = np.eye(4)
    matrix[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    matrix[:3, 3] = position
    return matrix


def rigid_inverse(matrix):
    """Return the inverse of a rigid (4, 4) transform."""
    inverse = np.eye(4)
    inverse[:3, :3] = matrix[:3, :3].T
    inverse[:3, 3] = -matrix[:3, :3].T @ matrix[:3, 3]
    return inverse


def check_pose(base_pose):
    """Return base_pose as a (4, 4) float array; HandError unless it is a finite rigid transform."""
    base_pose = np.asarray(base_pose, float)
    if base_pose.shape != (4, 4) or not np.all(np.isfinite(base_pose)):
        raise HandError('base_pose must be a finite 4 x 4 matrix')
    rotation = base_pose[:3, :3]
    if (np.abs(rotation.T @ rotation - np.eye(3)).max() > 1e-6 or np.linalg.det(rotation) <= 0
            or np.abs(base_pose[3] - [0, 0, 0, 1]).max() > 0):
        raise HandError('base_pose must be a rigid transform (a rotation and a translation)')
    return base_pose
