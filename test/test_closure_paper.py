"""Tests of the paper's closure test: systems (14)/(15), Proposition 3, agreement with the LP."""

import dataclasses
import doctest

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from formclosure_core.closure import paper as closure_paper
from formclosure_core.closure import emptiness
from formclosure_core.closure import inequality_systems
from formclosure_core.closure.emptiness import is_empty
from formclosure_core.closure.friction import tangent_basis
from formclosure_core.closure.inequality_systems import (lifted_state, lifted_systems,
                                                         projection_spans, proposition3, systems)
from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.paper import paper_closure, paper_closure_reduced
from formclosure_core.closure.reduction import reduce_forces, reduced_points
from formclosure_core.closure.wrench import wrench_matrix
from formclosure_core.tolerances import DEFAULT_TOLERANCES

TOL = DEFAULT_TOLERANCES
OCTAHEDRON = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
# Seven frictionless contacts on the cube [-1, 1]^3 (LP margin 1/8, found by search).
CUBE_SEVEN = np.array([[1.0, 0.5, 0.5], [-1.0, 0.0, -0.5], [0.5, 1.0, 0.0], [0.0, -1.0, -0.5],
                       [-0.5, 0.5, 1.0], [-0.5, 0.0, -1.0], [0.5, 0.0, 1.0]])


class Shape:
    """A convex polyhedron as a scipy hull: faces, centre and characteristic length."""

    def __init__(self, vertices):
        self.hull = ConvexHull(np.asarray(vertices, dtype=float))
        self.center = self.hull.points[self.hull.vertices].mean(axis=0)
        self.length = float(np.max(np.linalg.norm(self.hull.points - self.center, axis=1)))
        tri = self.hull.points[self.hull.simplices]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                                    axis=1)
        self.weights = area / area.sum()
        self.triangles = tri

    def contacts(self, rng, n, facet=None):
        """Return (positions, inward normals) of n random contacts (on one facet if given)."""
        idx = (rng.choice(len(self.weights), size=n, p=self.weights) if facet is None
               else np.full(n, facet))
        bary = rng.dirichlet(np.ones(3), size=n)
        positions = np.einsum('nk,nkc->nc', bary, self.triangles[idx])
        return positions, -self.hull.equations[idx, :3]

    def wrenches(self, rng, n, mu, m, facet=None):
        positions, normals = self.contacts(rng, n, facet)
        return wrench_matrix(positions, normals, mu, m, self.center, self.length)


def box():
    half = np.array([1.0, 0.7, 0.5])
    return Shape(np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * half)


def tetrahedron():
    return Shape([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.3, 2.5, 0.0], [0.4, 0.6, 1.5]])


def random_polyhedron(seed):
    return Shape(np.random.default_rng(seed).normal(size=(14, 3)) * [1.0, 0.8, 0.6])


def test_paper_closure_agrees_with_lp_on_random_grasps():
    # 2,100 grasps (fixed size, about 20 s): 700 on a box, a tetrahedron and a random convex
    # polyhedron each; mu in [0, 1], m in {4, 6, 8}, 3 to 6 contacts. Outside the agreement band
    # around LP margin zero the verdicts must be equal. Every other grasp uses the contact-face
    # pruning (edges_per_contact), the others only merge identical columns.
    rng = np.random.default_rng(20240611)
    counts = {'agree': 0, 'disagree': 0, 'in_band': 0, 'closure': 0, 'not_closure': 0}
    failures = []
    for shape in (box(), tetrahedron(), random_polyhedron(1)):
        for k in range(700):
            n, m, mu = int(rng.integers(3, 7)), int(rng.choice([4, 6, 8])), rng.uniform(0, 1)
            W = shape.wrenches(rng, n, mu, m)
            lp = reference_closure(W, TOL)
            paper = paper_closure(W, TOL, edges_per_contact=m if k % 2 else None)
            assert lp.status != 'numerical_failure'
            counts['closure' if lp.form_closure else 'not_closure'] += 1
            if lp.rank == 6 and abs(lp.margin) <= TOL.agreement_band:
                counts['in_band'] += 1
            elif paper.form_closure == lp.form_closure:
                counts['agree'] += 1
            else:
                counts['disagree'] += 1
                failures.append((n, m, mu, lp.margin, paper.reason))
    assert counts['disagree'] == 0, failures[:5]
    assert counts['closure'] > 300 and counts['not_closure'] > 300, counts
    assert counts['agree'] > 1900, counts
    print('agreement over', sum(counts[c] for c in ('agree', 'disagree', 'in_band')), counts)


@pytest.mark.parametrize('mu', [0.3, 1.0, 2.0])
def test_paper_closure_two_antipodal_contacts_never(mu):
    positions = np.array([[1.0, 0.2, -0.1], [-1.0, 0.2, -0.1]])
    normals = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    W = wrench_matrix(positions, normals, mu, 8, np.zeros(3), np.sqrt(3.0))
    verdict = paper_closure(W)
    assert not verdict.form_closure and not reference_closure(W).form_closure


def test_paper_closure_two_contacts_never():
    rng = np.random.default_rng(12)
    shape = random_polyhedron(3)
    for _ in range(50):
        W = shape.wrenches(rng, 2, rng.uniform(0.0, 2.0), int(rng.choice([4, 8])))
        assert not paper_closure(W).form_closure


def test_paper_closure_six_frictionless_never():
    rng = np.random.default_rng(13)
    for shape in (box(), tetrahedron(), random_polyhedron(4)):
        for _ in range(40):
            verdict = paper_closure(shape.wrenches(rng, 6, 0.0, int(rng.choice([1, 4]))))
            assert not verdict.form_closure


def test_paper_closure_seven_frictionless_cube_grasp_is_closure():
    normals = -np.trunc(CUBE_SEVEN)
    for m in (1, 8):
        W = wrench_matrix(CUBE_SEVEN, normals, 0.0, m, np.zeros(3), np.sqrt(3.0))
        assert reference_closure(W).margin > 0.1 / m  # m identical columns per contact
        verdict = paper_closure(W)
        assert verdict.form_closure and verdict.reason == 'ok'
        assert verdict.reduced_points > 0
    # Drop any one contact: six frictionless contacts are never closure.
    for k in range(7):
        rest = np.delete(np.arange(7), k)
        W = wrench_matrix(CUBE_SEVEN[rest], normals[rest], 0.0, 1, np.zeros(3), np.sqrt(3.0))
        assert not paper_closure(W).form_closure


def test_paper_closure_contacts_on_one_face_never():
    rng = np.random.default_rng(14)
    shape = random_polyhedron(5)
    for _ in range(40):
        facet = int(rng.integers(len(shape.weights)))
        W = shape.wrenches(rng, int(rng.integers(3, 7)), rng.uniform(0.0, 1.0), 8, facet=facet)
        verdict = paper_closure(W)
        assert not verdict.form_closure
        assert verdict.code in ('forces_not_spanning', 'rank_deficient')


def test_paper_closure_exact_boundary_grasp_not_closure():
    # Two frictional contacts on the x-axis resist no torque about it; four frictionless ones
    # all turn the object the same way about it (torque_x = +0.5 each). The origin lies on the
    # boundary of the wrench hull (c = -e4 touches the first two), so: not form-closure.
    positions = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.5],
                          [0.0, -1.0, -0.5], [0.0, -0.5, 1.0], [0.0, 0.5, -1.0]])
    normals = -np.trunc(positions)
    edges = wrench_matrix(positions[:2], normals[:2], 0.5, 8, np.zeros(3), np.sqrt(3.0))
    points = wrench_matrix(positions[2:], normals[2:], 0.0, 1, np.zeros(3), np.sqrt(3.0))
    W = np.hstack([edges, points])
    np.testing.assert_allclose(points[3], 0.5 / np.sqrt(3.0))
    np.testing.assert_allclose(edges[3], 0.0, atol=1e-15)
    lp = reference_closure(W)
    assert lp.rank == 6 and abs(lp.margin) <= TOL.agreement_band
    verdict = paper_closure(W)
    assert not verdict.form_closure
    assert verdict.code in ('system_14_consistent', 'system_15_consistent',
                            'projection_not_spanning')


def test_proposition3_octahedron_and_missing_vertices():
    # Without +-e1 or +-e2 a horizontal c separates (c3 = 0); without +e3, c = (0, 0, 1) does
    # (c3 > 0: system (15), A z <= -d); without -e3, c = (0, 0, -1) (system (14), A z <= d).
    assert proposition3(OCTAHEDRON).closure
    reasons = [proposition3(np.delete(OCTAHEDRON, k, axis=0)).reason for k in range(6)]
    assert reasons == ['projection_not_spanning'] * 4 + ['system_15_consistent',
                                                         'system_14_consistent']


def test_proposition3_needs_the_c3_zero_case():
    # Both non-strict systems are inconsistent (z2 <= -1 and z2 >= 1), but the points lie in
    # the plane x1 = 0: not closure, caught only by the projection test.
    Q = np.array([[0.0, 1, 1], [0, -1, 1], [0, 1, -1], [0, -1, -1]])
    A, d = systems(Q)
    assert is_empty(A, d, strict=False) and is_empty(A, -d, strict=False)
    assert not projection_spans(A, 0.0)
    assert proposition3(Q).reason == 'projection_not_spanning'


def test_proposition3_strict_systems_miss_the_boundary():
    # The origin is on the hull's facet z = 0. The paper's strict (14) and (15) are both
    # inconsistent (its Proposition 3 read literally would say closure); the non-strict (14)
    # holds at z = 0, so not closure.
    Q = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]])
    A, d = systems(Q)
    assert is_empty(A, d, strict=True) and is_empty(A, -d, strict=True)
    assert not is_empty(A, d, strict=False)
    assert proposition3(Q).reason == 'system_14_consistent'


@pytest.mark.parametrize('gap, expected', [(1e-3, True), (1e-5, True), (1e-9, False),
                                           (0.0, False), (-1e-6, False)])
def test_proposition3_margin_near_boundary(gap, expected):
    # Octahedron shifted up by 1 - gap: the origin is at depth gap / sqrt(3) below its lowest
    # vertex region; within tol.paper_margin of the point scale it is not called closure.
    shifted = OCTAHEDRON + [0.0, 0.0, 1.0 - gap]
    assert proposition3(shifted).closure == expected
    assert proposition3(1e-6 * shifted).closure == expected        # scale invariant
    assert proposition3(1e6 * shifted).closure == expected


def test_proposition3_margin_is_paper_margin_not_closure_margin():
    # Depth about 1e-5 / sqrt(3) at point scale about 2: clear of 1e-7, inside 1e-4.
    shifted = OCTAHEDRON + [0.0, 0.0, 1.0 - 1e-5]
    assert proposition3(shifted, TOL).closure
    assert not proposition3(shifted, dataclasses.replace(TOL, paper_margin=1e-4)).closure
    assert proposition3(shifted, dataclasses.replace(TOL, closure_margin=1e-4)).closure


def test_proposition3_matches_hull_facets_on_random_points():
    # Independent method: the origin is strictly inside conv(Q) iff every facet's offset (Qhull
    # plane equations, unit normals) is negative. Compare where the depth is clear.
    rng = np.random.default_rng(21)
    seen = {True: 0, False: 0}
    for _ in range(600):
        k = int(rng.integers(4, 60))
        Q = rng.normal(size=(k, 3)) + rng.normal(size=3) * rng.uniform(0, 1.5)
        depth = -ConvexHull(Q).equations[:, 3].max()
        if abs(depth) < 1e-6 * np.linalg.norm(Q, axis=1).max():
            continue
        assert proposition3(Q).closure == (depth > 0)
        seen[depth > 0] += 1
    assert min(seen.values()) > 100, seen


def test_paper_closure_reduced_matches_paper_closure():
    rng = np.random.default_rng(22)
    shape = box()
    for _ in range(30):
        n, m = int(rng.integers(3, 6)), 4
        W = shape.wrenches(rng, n, rng.uniform(0.3, 1.0), m)
        red = reduce_forces(W[:3], TOL, groups=np.repeat(np.arange(n), m))
        full = paper_closure(W)
        if not red.feasible:
            assert full.code in ('forces_not_spanning', 'rank_deficient')
            continue
        reduced = paper_closure_reduced(reduced_points(red, W))
        assert reduced.form_closure == full.form_closure
        if full.code != 'rank_deficient':
            assert reduced.reduced_points == full.reduced_points


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_paper_closure_invariant_under_rigid_motion_and_permutation(seed):
    rng = np.random.default_rng(seed)
    shape = box()
    n, m, mu = int(rng.integers(3, 6)), int(rng.choice([4, 6])), rng.uniform(0.2, 1.0)
    positions, normals = shape.contacts(rng, n)
    tangents = tangent_basis(normals)[0]  # moved with the grasp, so the pyramids move too
    W = wrench_matrix(positions, normals, mu, m, shape.center, shape.length, tangents)
    lp = reference_closure(W)
    if abs(lp.margin) <= TOL.agreement_band:
        return
    base = paper_closure(W).form_closure
    assert base == lp.form_closure
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    shift = rng.normal(size=3)
    moved = wrench_matrix(positions @ rot.T + shift, normals @ rot.T, mu, m,
                          shape.center @ rot.T + shift, shape.length, tangents @ rot.T)
    assert paper_closure(moved).form_closure == base
    assert paper_closure(W[:, rng.permutation(W.shape[1])]).form_closure == base
    assert paper_closure(3.7 * W).form_closure == base


def test_lifted_systems_equal_direct_inequalities():
    rng = np.random.default_rng(23)
    n, m = 4, 4
    red = None
    while red is None or not red.feasible:
        positions, normals = box().contacts(rng, n)
        W0 = wrench_matrix(positions, normals, 0.7, m, np.zeros(3), 1.2)
        red = reduce_forces(W0[:3], groups=np.repeat(np.arange(n), m))
    P = 2 * n
    dW = np.zeros((P, 6, n * m))
    dW[:, 3:] = rng.normal(size=(P, 3, n * m))
    c_plus, k_plus, c_minus, k_minus = lifted_systems(red, W0, dW)
    assert c_plus.shape == c_minus.shape == (red.n_points, 6 * n + 2)
    for _ in range(20):
        lam, z = rng.normal(size=P), rng.normal(size=2)
        y = lifted_state(lam, z)
        assert y.shape == (6 * n + 2,)
        A, d = systems(reduced_points(red, W0 + np.tensordot(lam, dW, axes=1)))
        np.testing.assert_allclose(c_plus @ y - k_plus, A @ z - d, rtol=0, atol=1e-12)
        np.testing.assert_allclose(c_minus @ y - k_minus, A @ z + d, rtol=0, atol=1e-12)


def test_lifted_systems_reject_force_slopes_and_foreign_reduction():
    W0 = wrench_matrix(CUBE_SEVEN, -np.trunc(CUBE_SEVEN), 0.0, 1, np.zeros(3), 1.0)
    red = reduce_forces(W0[:3])
    dW = np.zeros((2, 6, 7))
    dW[0, 0, 0] = 1.0
    with pytest.raises(ValueError, match='force rows'):
        lifted_systems(red, W0, dW)
    other = W0.copy()
    other[:3] = np.roll(other[:3], 1, axis=1)
    with pytest.raises(ValueError, match='reduction'):
        lifted_systems(red, other, np.zeros((2, 6, 7)))
    loose = dataclasses.replace(TOL, force_residual=10.0)     # |M F^T| of unit forces is <= ~2
    assert len(lifted_systems(red, other, np.zeros((2, 6, 7)), loose)) == 4
    with pytest.raises(ValueError, match='W0 must be'):
        lifted_systems(red, W0[:, :5], np.zeros((2, 6, 5)))


def test_paper_closure_bad_input_raises():
    with pytest.raises(ValueError, match='W must be'):
        paper_closure(np.zeros((5, 7)))
    with pytest.raises(ValueError, match='Q must be'):
        paper_closure_reduced(np.zeros((4, 2)))


@pytest.mark.parametrize('module', [closure_paper, emptiness, inequality_systems])
def test_docstring_examples_run(module):
    assert doctest.testmod(module, raise_on_error=False).failed == 0
