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
in contact order (``column_counts``); for point contacts that is ``wrench``'s ``i*m + j``.
"""

import math
from typing import NamedTuple

import numpy as np

from formclosure_core.closure.friction import pyramid_edges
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
