"""Shared test data: the paper's Example 1 Case II and Example 2, read as in test_synthesis."""

import numpy as np

from formclosure_core.problem import Contact, Problem

CASE2_FIXED = ((2, 1.5, 1.5), (0.2, 2, -1.5), (-0.5, -0.5, 2))
EXAMPLE2_FIXED = ((0.5, 2.0, 0.0), (0.0, 0.6, 2.0), (1.2, 1.2, 0.6))


def example1_case2(cube4, method, k=1, budget_s=1.0, options=None):
    """Return Case II with k free fingers on the face y = -2 (objective com_projection)."""
    contacts = []
    for p in CASE2_FIXED:
        _, _, index = cube4.closest_point(np.asarray(p, float)[None, :])
        face = cube4.faces[int(index[0])]
        contacts.append(Contact(p, face.inward_normal, face.index, face.lam(p), face.axes[0]))
    face = cube4.select_face({'normal': [0, -1, 0], 'point': [0, -2, 0]})
    return Problem(cube4, tuple(contacts), (face,) * k, 0.3, 8, method, 'com_projection',
                   budget_s, options or {})


def example2(tetra, method='default', budget_s=2.0, options=None):
    """Return Example 2 on the corner tetrahedron, the free finger on y = 0 (com_projection)."""
    contacts = []
    for p in EXAMPLE2_FIXED:
        _, _, index = tetra.closest_point(np.asarray(p, float)[None, :])
        face = tetra.faces[int(index[0])]
        contacts.append(Contact(p, face.inward_normal, face.index, face.lam(p), face.axes[0]))
    face = tetra.select_face({'normal': [0, -1, 0], 'point': [1, 0, 1]})
    return Problem(tetra, tuple(contacts), (face,), 0.6, 8, method, 'com_projection', budget_s,
                   options or {})
