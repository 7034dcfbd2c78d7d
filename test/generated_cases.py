"""Shared test data: generated problems with a known witness, and random box grasps."""

import numpy as np
from scipy.spatial import ConvexHull

from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.wrench import wrench_matrix
from formclosure_core.problem import Contact, Problem

MESHES = ('cube.obj', 'cylinder.stl', 'l_block.obj', 'prism_open.stl', 'tetrahedron.off',
          'two_boxes_overlap.obj')


def fixed_contact(obj, position):
    """Return the fixed Contact at ``position`` on its nearest face."""
    position = np.asarray(position, dtype=float)
    _, distance, index = obj.closest_point(position[None, :])
    assert distance[0] < 1e-9
    face = obj.faces[int(index[0])]
    return Contact(position, face.inward_normal, face.index, face.lam(position), face.axes[0])


def point_in_face(face, rng, inset=0.05):
    outer = np.asarray(face.loops_2d[0])
    while True:
        lam = rng.uniform(outer.min(axis=0), outer.max(axis=0))
        if face.contains(lam, inset * np.sqrt(face.area)):
            return lam


def witness_problem(obj, rng, k, method='default', budget=10.0):
    """
    Sample a form-closure grasp on obj, free k of its fingers; return (Problem, witness lam).

    The budget is generous: the methods stop at their first confirmed answer, so the tests end
    by the methods' own limits, not by the clock of a loaded machine.
    """
    areas = np.array([f.area for f in obj.faces])
    while True:
        n = max(3, k + int(rng.integers(1, 4)))
        mu, m = float(rng.uniform(0.3, 0.8)), int(rng.choice([4, 6, 8]))
        faces = [obj.faces[i] for i in rng.choice(len(areas), n, p=areas / areas.sum())]
        lams = [point_in_face(f, rng) for f in faces]
        W = wrench_matrix([f.point(lam) for f, lam in zip(faces, lams)],
                          [f.inward_normal for f in faces], mu, m, obj.center_of_mass,
                          obj.characteristic_length, [f.axes[0] for f in faces])
        if reference_closure(W).form_closure:
            break
    free = set(rng.choice(n, k, replace=False).tolist())
    fixed = tuple(Contact(f.point(lam), f.inward_normal, f.index, lam, f.axes[0])
                  for i, (f, lam) in enumerate(zip(faces, lams)) if i not in free)
    objective = ('centroid', 'com_projection')[int(rng.integers(2))]
    problem = Problem(obj, fixed, tuple(faces[i] for i in sorted(free)), mu, m, method,
                      objective, budget)
    return problem, np.concatenate([lams[i] for i in sorted(free)])


def box_grasps(rng, count, contacts, m, mu_range):
    """Return (count, 6, contacts * m) wrench matrices of random grasps on a box's faces."""
    vertices = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-0.6, 0.6) for z in (-0.4, 0.4)])
    hull = ConvexHull(vertices)
    tri = vertices[hull.simplices]
    length = float(np.max(np.linalg.norm(vertices, axis=1)))
    out = []
    for _ in range(count):
        pick = rng.choice(len(tri), size=contacts)
        u = rng.random((contacts, 2))
        u = np.where(u.sum(axis=1, keepdims=True) > 1.0, 1.0 - u, u)
        t = tri[pick]
        p = t[:, 0] + u[:, :1] * (t[:, 1] - t[:, 0]) + u[:, 1:] * (t[:, 2] - t[:, 0])
        out.append(wrench_matrix(p, -hull.equations[pick, :3], rng.uniform(*mu_range), m,
                                 np.zeros(3), length))
    return np.stack(out)
