"""
The linearized wrench sets of the contact models (``problem.ContactModel``).

A contact at p (object frame, mesh units) with unit inward normal n applies wrenches
``(f, (p - c) x f / L + tau / L)``: a force f and, for a soft contact, a pure torque tau about n
that does not depend on where the contact is. Each model's set is the cone of q *columns*
(``Columns``): unit force directions ``forces`` and their position-independent torques
``torsions`` (mesh units, per unit force; zero except for soft contacts):

- ``point`` (q = m): Coulomb's cone ``|f_t| <= mu f_n`` replaced by the m-sided pyramid inscribed
  in it (``friction.pyramid_edges``), the paper's model. No torsion.
- ``soft`` (q = 2m, the soft-finger contact of Murray, Li and Sastry, *A Mathematical
  Introduction to Robotic Manipulation*, 1994, sec. 5.2: ``|f_t| <= mu f_n``, ``|tau_n| <= gamma
  f_n``): each pyramid edge e_j combined with each end of the torsion interval, columns
  ``(e_j, +gamma (n . e_j) n)`` for j = 0..m-1, then ``(e_j, -gamma (n . e_j) n)``; ``n . e_j``
  is the edge's normal force. Their cone is exactly {f in the pyramid, |tau| <= gamma f_n}: the
  product of the inscribed pyramid and the exact torsion interval, so it is inscribed in the
  product of the friction cone and the interval (the model above). It is NOT inscribed in the
  ellipsoidal limit surface ``|f_t|^2 / mu^2 + tau^2 / gamma^2 <= f_n^2`` (Howe and Cutkosky),
  whose section is the ellipse inside the product's rectangle: for that model pass mu / sqrt(2)
  and gamma / sqrt(2), whose product lies inside the ellipsoid.
- ``frictionless`` (q = 1): the inward normal alone, whatever mu is.

A soft contact's gamma may come from the radius a of a circular contact patch
(``patch_torsional_friction``): the torque at full slip is the integral of ``mu p(r) r`` over the
patch, ``gamma = 3 pi mu a / 16`` under the Hertzian pressure ``p ~ sqrt(1 - r^2 / a^2)`` (the
pressure of Hertz contact, K. L. Johnson, *Contact Mechanics*, 1985, ch. 4; a uniform pressure
would give ``2 mu a / 3``).

Column layout of W (``wrench.model_wrench_matrix``): contact i's q_i columns one after another,
in contact order (``column_counts``); for point contacts that is ``wrench``'s ``i*m + j``. The
free fingers of a synthesis may each have their own model: ``finger_columns`` lays out their
columns the same way, finger after finger (``FingerColumns``).
"""

import math
from typing import NamedTuple

import numpy as np

from formclosure_core.closure.friction import pyramid_edges
from formclosure_core.geometry.vectors import cross
from formclosure_core.problem import FRICTIONLESS, POINT, POINT_CONTACT, SOFT


class Columns(NamedTuple):
    """
    A contact model's columns at one or more contacts.

    Attributes
    ----------
    forces : (..., q, 3) float
        Unit force directions, object frame.
    torsions : (..., q, 3) float
        Torque of each column that does not depend on the position (mesh units per unit force):
        ``+-gamma (n . f) n`` for soft contacts, zero otherwise.

    """

    forces: np.ndarray
    torsions: np.ndarray


def patch_torsional_friction(mu, patch_radius):
    """
    Return gamma of a circular patch of radius a (mesh units) under Hertzian pressure.

    ``gamma = 3 pi mu a / 16`` (module docstring), mesh units.

    Examples
    --------
    >>> round(patch_torsional_friction(0.5, 0.016), 6)
    0.004712

    """
    return 3.0 * math.pi * float(mu) * float(patch_radius) / 16.0


def column_count(model, m):
    """
    Return how many columns a contact of ``model`` has with m-sided pyramids.

    Examples
    --------
    >>> from formclosure_core.problem import ContactModel
    >>> [column_count(ContactModel(name), 8) for name in ('point', 'soft', 'frictionless')]
    [8, 16, 1]

    """
    return {POINT: m, SOFT: 2 * m, FRICTIONLESS: 1}[model.name]


def column_counts(models, m):
    """Return each contact's column count, ``(n,) int`` (``column_count``)."""
    return np.array([column_count(model, m) for model in models], dtype=int)


def contact_columns(inward_normals, mu, m, model=POINT_CONTACT, first_tangents=None):
    """
    Return the columns of contacts that share one model.

    Parameters
    ----------
    inward_normals : (..., 3) float
        Unit inward normals, object frame.
    mu : float
        Coulomb friction coefficient (ignored by ``frictionless``).
    m : int
        Pyramid edges, >= 3 (ignored by ``frictionless``).
    model : ContactModel
    first_tangents : (..., 3) float, optional
        See ``friction.tangent_basis``.

    Returns
    -------
    Columns
        ``(..., q, 3)`` each, q = ``column_count(model, m)``.

    Examples
    --------
    >>> from formclosure_core.problem import ContactModel
    >>> c = contact_columns([[0.0, 0.0, 1.0]], 0.0, 3, ContactModel('soft', 0.5))
    >>> c.forces.shape, c.torsions[0, 0].tolist(), (c.torsions[0, 3] + 0.0).tolist()
    ((1, 6, 3), [0.0, 0.0, 0.5], [0.0, 0.0, -0.5])

    """
    n = np.asarray(inward_normals, dtype=float)
    if model.name == FRICTIONLESS:
        forces = n[..., None, :]
        return Columns(forces, np.zeros_like(forces))
    edges = pyramid_edges(n, mu, m, first_tangents)
    if model.name == POINT:
        return Columns(edges, np.zeros_like(edges))
    # soft: the normal force of each unit edge times gamma, about the normal, with both signs
    twist = model.torsional_friction * np.sum(edges * n[..., None, :], axis=-1,
                                              keepdims=True) * n[..., None, :]
    return Columns(np.concatenate([edges, edges], axis=-2),
                   np.concatenate([twist, -twist], axis=-2))


class FingerColumns(NamedTuple):
    """
    The columns of k contacts whose models may differ, finger after finger (``finger_columns``).

    Attributes
    ----------
    forces : (Q, 3) float
        Unit force directions, object frame; Q = sum of the fingers' q_i.
    torsions : (Q, 3) float
        Their position-independent torques (mesh units per unit force), as in ``Columns``.
    starts : (k + 1,) int
        Finger i's columns are ``starts[i]:starts[i + 1]``.
    owners : (Q,) int
        The finger of every column (ascending), ``starts`` spelled out.

    """

    forces: np.ndarray
    torsions: np.ndarray
    starts: np.ndarray
    owners: np.ndarray

    @classmethod
    def of_counts(cls, forces, torsions, counts):
        """Return the columns ``forces``, ``torsions`` (Q, 3) of fingers with ``counts`` each."""
        counts = np.asarray(counts, dtype=int)
        starts = np.concatenate([[0], np.cumsum(counts)]).astype(int)
        return cls(forces, torsions, starts, np.repeat(np.arange(len(counts)), counts))

    def block(self, finger):
        """Return finger ``finger``'s column slice (of these columns, not of W)."""
        return slice(int(self.starts[finger]), int(self.starts[finger + 1]))

    def of(self, finger):
        """Return finger ``finger``'s ``Columns``, ``(q_i, 3)`` each."""
        block = self.block(finger)
        return Columns(self.forces[block], self.torsions[block])


def finger_columns(inward_normals, mu, m, models, first_tangents=None):
    """
    Return the ``FingerColumns`` of k contacts, contact i with ``models[i]``.

    Parameters
    ----------
    inward_normals : (k, 3) float
        Unit inward normals, object frame.
    mu : float
    m : int
    models : sequence of ContactModel
        One per contact.
    first_tangents : (k, 3) float, optional

    Examples
    --------
    >>> from formclosure_core.problem import ContactModel
    >>> c = finger_columns([[0.0, 0.0, 1.0]] * 2, 0.5, 4,
    ...                    [ContactModel('soft', 0.1), ContactModel('frictionless')])
    >>> c.forces.shape, c.starts.tolist(), c.owners.tolist()[-2:]
    ((9, 3), [0, 8, 9], [0, 1])

    """
    normals = np.asarray(inward_normals, dtype=float).reshape(-1, 3)
    tangents = None if first_tangents is None else \
        np.asarray(first_tangents, dtype=float).reshape(-1, 3)
    counts = column_counts(models, m)
    if len(set(models)) <= 1:  # one model: one vectorized call (the stacked (k, q, 3) columns)
        model = models[0] if len(models) else POINT_CONTACT
        stacked = contact_columns(normals, mu, m, model, tangents)
        return FingerColumns.of_counts(stacked.forces.reshape(-1, 3),
                                       stacked.torsions.reshape(-1, 3), counts)
    parts = [contact_columns(normals[i], mu, m, model,
                             None if tangents is None else tangents[i])
             for i, model in enumerate(models)]
    return FingerColumns.of_counts(np.concatenate([p.forces for p in parts]).reshape(-1, 3),
                                   np.concatenate([p.torsions for p in parts]).reshape(-1, 3),
                                   counts)


def finger_wrenches(positions, columns, center, length):
    """
    Return the wrench columns of k contacts at ``positions`` with ``FingerColumns``.

    Parameters
    ----------
    positions : (..., k, 3) float
        Contact points, object frame, mesh units.
    columns : FingerColumns
    center : (3,) float
        Centre of mass, object frame.
    length : float
        L, mesh units (dividing the torques).

    Returns
    -------
    (..., 6, Q) float
        Column j: ``(f_j, ((p_i - c) x f_j + tau_j) / L)`` with i the finger of column j: the
        same numbers, bit for bit, as ``wrench.column_wrenches`` (and so ``model_wrench_matrix``)
        gives each contact.

    """
    p = np.asarray(positions, dtype=float) - np.asarray(center, dtype=float)
    p = p[..., columns.owners, :]                                         # (..., Q, 3)
    W = np.empty(p.shape[:-2] + (6, p.shape[-2]))
    W[..., :3, :] = columns.forces.T
    W[..., 3:, :] = np.swapaxes(cross(p, columns.forces) / float(length), -1, -2)
    t = np.asarray(columns.torsions, dtype=float) / float(length)
    if np.any(t):
        W[..., 3:, :] += t.T
    return W
