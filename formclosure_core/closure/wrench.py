"""
Primitive contact wrenches and the wrench matrix W.

A primitive wrench of contact i and pyramid edge j is ``w_ij = (s_ij, (p_i - c) x s_ij / L)``
(the paper's eqs. (3)-(6)): force s_ij (unit edge direction, object frame), torque about the centre
of mass c, divided by the characteristic length L so that all six coordinates are dimensionless.
Dividing by L changes no closure verdict; it makes margins and epsilon comparable across objects.
W is (6, n*m): column ``i*m + j`` is w_ij. Batched forms put the batch axis first.

Other contact models (``closure.contact_model``): a soft contact's columns add a torque about its
normal that does not depend on its position, ``w = (f, ((p - c) x f + tau) / L)``
(``column_wrenches``); ``model_wrench_matrix`` builds W of contacts with any models, contact i's
columns one after another.
"""

import numpy as np

from formclosure_core.closure.contact_model import contact_columns
from formclosure_core.closure.friction import pyramid_edges
from formclosure_core.geometry.vectors import cross
from formclosure_core.problem import POINT

# Most primitive wrenches (contacts x cone edges) a request may ask for. The epsilon quality's
# Qhull hull in 6-D grows fast with the columns (measured here: 32 -> 9 ms, 128 -> 60-200 ms,
# 768 -> 25 s) and the solver thread must not be held for minutes by one request.
MAX_WRENCH_COLUMNS = 256


def checked_wrench_matrix(W):
    """
    Return W as a float array, or raise ValueError unless it is a finite (6, N) wrench matrix.

    The one input check that the closure tests and the quality measures share.
    """
    W = np.asarray(W, dtype=float)
    if W.ndim != 2 or W.shape[0] != 6 or not np.all(np.isfinite(W)):
        raise ValueError('W must be a finite (6, N) array')
    return W


def wrenches_from_edges(positions, edges, center, length):
    """
    Return wrench columns for contacts at ``positions`` pushing along ``edges``.

    Parameters
    ----------
    positions : (..., n, 3) float
        Contact points, object frame, mesh units.
    edges : (..., n, m, 3) float
        Force directions per contact (unit), object frame.
    center : (3,) float
        Centre of mass, object frame.
    length : float
        Characteristic length L (mesh units) dividing the torques.

    Returns
    -------
    (..., 6, n*m) float

    """
    p = np.asarray(positions, dtype=float) - np.asarray(center, dtype=float)
    e = np.asarray(edges, dtype=float)
    torques = cross(p[..., :, None, :], e) / float(length)
    w = np.concatenate([e, torques], axis=-1)  # (..., n, m, 6)
    w = w.reshape(w.shape[:-3] + (-1, 6))
    return np.swapaxes(w, -1, -2)


def wrench_matrix(positions, inward_normals, mu, m, center, length, first_tangents=None):
    """
    Return the wrench matrix W of a grasp.

    Parameters
    ----------
    positions : (..., n, 3) float
        Contact points, object frame, mesh units.
    inward_normals : (..., n, 3) float
        Unit inward normals (direction the fingertip pushes).
    mu : float
        Coulomb friction coefficient.
    m : int
        Pyramid edges per contact.
    center : (3,) float
        Centre of mass, object frame.
    length : float
        Characteristic length L, mesh units.
    first_tangents : (..., n, 3) float, optional
        First tangent per contact, see ``friction.tangent_basis``.

    Returns
    -------
    (..., 6, n*m) float
        Column ``i*m + j`` is the primitive wrench of contact i, edge j.

    Examples
    --------
    >>> W = wrench_matrix([[1.0, 0, 0]], [[-1.0, 0, 0]], 0.0, 3, [0, 0, 0], 1.0)
    >>> W.shape, (W[:, 0] + 0.0).tolist()
    ((6, 3), [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0])

    """
    edges = pyramid_edges(inward_normals, mu, m, first_tangents)
    return wrenches_from_edges(positions, edges, center, length)


def column_wrenches(positions, columns, center, length):
    """
    Return the wrench columns of contacts at ``positions`` with ``columns`` (``Columns``).

    Parameters
    ----------
    positions : (..., n, 3) float
        Contact points, object frame, mesh units.
    columns : Columns
        ``forces`` and ``torsions``, (..., n, q, 3) each.
    center : (3,) float
    length : float
        L, mesh units.

    Returns
    -------
    (..., 6, n*q) float
        ``wrenches_from_edges`` of the forces, the torsions / L added to the torque rows.

    """
    W = wrenches_from_edges(positions, columns.forces, center, length)
    t = np.asarray(columns.torsions, dtype=float) / float(length)
    if np.any(t):
        t = t.reshape(t.shape[:-3] + (-1, 3))
        W[..., 3:, :] += np.swapaxes(t, -1, -2)
    return W


def model_wrench_matrix(positions, inward_normals, mu, m, center, length, models,
                        first_tangents=None):
    """
    Return W of one grasp whose contacts have the given models, (6, sum q_i) float.

    Contact i's ``column_count(models[i], m)`` columns one after another (for point contacts
    only, the same matrix as ``wrench_matrix``).

    Parameters
    ----------
    positions, inward_normals : (n, 3) float
        Object frame; inward normals unit.
    mu : float
    m : int
    center : (3,) float
    length : float
    models : sequence of ContactModel
        One per contact.
    first_tangents : (n, 3) float, optional

    Examples
    --------
    >>> from formclosure_core.problem import ContactModel
    >>> W = model_wrench_matrix([[1.0, 0, 0]] * 2, [[-1.0, 0, 0]] * 2, 0.5, 4, [0, 0, 0], 1.0,
    ...                         [ContactModel('frictionless'), ContactModel('soft', 0.1)])
    >>> W.shape, (W[:, 0] + 0.0).tolist()
    ((6, 9), [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0])

    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    normals = np.asarray(inward_normals, dtype=float).reshape(-1, 3)
    if all(model.name == POINT for model in models):  # today's matrix, bit for bit
        return wrench_matrix(positions, normals, mu, m, center, length,
                             first_tangents).reshape(6, -1)
    tangents = None if first_tangents is None else \
        np.asarray(first_tangents, dtype=float).reshape(-1, 3)
    blocks = []
    for i, model in enumerate(models):
        tangent = None if tangents is None else tangents[i:i + 1]
        columns = contact_columns(normals[i:i + 1], mu, m, model, tangent)
        blocks.append(column_wrenches(positions[i:i + 1], columns, center, length))
    return np.concatenate(blocks, axis=-1) if blocks else np.zeros((6, 0))
