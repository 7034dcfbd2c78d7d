"""Tests of Algorithm 1 (the recursive reduction) and its vertex pruning."""

import doctest
import itertools

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.optimize import nnls
from scipy.spatial import ConvexHull, QhullError

from formclosure_core.closure import reduction
from formclosure_core.closure.reduction import (contact_faces, groups_from_wrenches, reduce_forces,
                                                reduce_forces_reference, reduced_points)
from formclosure_core.closure.wrench import wrench_matrix


def supports(red):
    """Return the set of supports (tuples of column indices) of a reduction."""
    return {tuple(int(c) for c in row[row >= 0]) for row in red.support}


def brute_force_vertex_supports(F):
    """
    Return the supports of the vertices of {alpha in simplex : F alpha = 0}, by enumeration.

    Independent of Algorithm 1: a support T (|T| <= 4) is a vertex support iff the lifted columns
    (F_T; 1) are linearly independent and (F_T; 1) alpha = (0, 0, 0, 1) has a positive solution.
    """
    lifted = np.vstack([F, np.ones(F.shape[1])])
    rhs = np.array([0.0, 0.0, 0.0, 1.0])
    out = set()
    for size in range(1, 5):
        for cols in itertools.combinations(range(F.shape[1]), size):
            block = lifted[:, cols]
            if np.linalg.matrix_rank(block, tol=1e-9) < size:
                continue
            alpha = np.linalg.lstsq(block, rhs, rcond=None)[0]
            if np.abs(block @ alpha - rhs).max() < 1e-9 and np.all(alpha > 1e-12):
                out.add(cols)
    return out


def random_unit_forces(rng, n):
    f = rng.normal(size=(3, n))
    return f / np.linalg.norm(f, axis=0)


def random_grasp_wrenches(rng, n, m, mu):
    """Return W of n contacts near a unit sphere with random inward normals."""
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    positions = -normals + 0.3 * rng.normal(size=(n, 3))
    return wrench_matrix(positions, normals, mu, m, np.zeros(3), 1.5)


def test_reduce_forces_octahedron_gives_three_antipodal_midpoints():
    F = np.array([[1.0, -1.0, 0, 0, 0, 0], [0, 0, 1.0, -1.0, 0, 0], [0, 0, 0, 0, 1.0, -1.0]])
    red = reduce_forces(F)
    assert red.status == 'ok' and red.feasible
    assert supports(red) == {(0, 1), (2, 3), (4, 5)}
    np.testing.assert_array_equal(np.sort(red.combination, axis=1)[:, -2:], 0.5)
    assert red.level_counts == (5, 4, 3)  # x1: {0, 1} and four on x1 = 0; x2: ...; x3: three


@pytest.mark.parametrize('F, side', [
    (np.array([[1.0, 0.5, 0.0], [0.0, 1.0, -1.0], [1.0, 0.0, 0.5]]), 'x1 < 0'),
    (np.array([[1.0, -1.0, 1.0, -1.0], [0.0, 0.0, 1.0, 1.0], [1.0, 1.0, 0.0, 0.0]]), 'x2 < 0'),
    (np.array([[1.0, -1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -1.0], [0.0, 0.0, 0.0, 0.0]]), 'x3 > 0'),
])
def test_reduce_forces_empty_side_infeasible_with_reason(F, side):
    red = reduce_forces(F)
    assert red.status == 'infeasible' and not red.feasible
    assert side in red.reason and 'positively span' in red.reason
    assert red.n_points == 0 and red.combination.shape == (0, F.shape[1])


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(5, 14))
def test_reduce_forces_random_matches_brute_force_vertices(seed, n):
    F = random_unit_forces(np.random.default_rng(seed), n)
    red = reduce_forces(F)
    expected = brute_force_vertex_supports(F)
    if red.feasible:
        assert supports(red) == expected
    else:
        assert not expected or _forces_fail_to_span(F)


def _forces_fail_to_span(F):
    """Return True when some c != 0 has c . f <= 0 for every column (by the 3-D hull)."""
    try:
        hull = ConvexHull(F.T)
    except QhullError:  # coplanar forces: Qhull refuses, and they do not span R^3
        return True
    return bool(np.any(hull.equations[:, 3] >= -1e-12))


def test_reduce_forces_degenerate_coplanar_and_antipodal_matches_brute_force():
    # Exactly degenerate: antipodal pairs, and four coplanar forces with the origin inside.
    F = np.array([[1, -1, 0, 0, 0, 0, 1, -1],
                  [0, 0, 1, -1, 0, 0, 1, -1],
                  [0, 0, 0, 0, 1, -1, 0, 0]], dtype=float)
    red = reduce_forces(F)
    assert supports(red) == brute_force_vertex_supports(F)
    sets = [set(s) for s in supports(red)]
    assert not any(a < b for a in sets for b in sets)  # no support strictly inside another
    assert (0, 1, 2, 3) not in supports(red)             # coplanar quadruple is not a vertex


@settings(max_examples=20, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_reduce_forces_rows_are_convex_combinations_with_zero_force(seed):
    rng = np.random.default_rng(seed)
    W = random_grasp_wrenches(rng, int(rng.integers(3, 6)), int(rng.choice([3, 4, 6])),
                              rng.uniform(0.2, 1.0))
    red = reduce_forces(W[:3])
    if not red.feasible:
        return
    M = red.combination
    assert np.all(M >= 0) and np.allclose(M.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert np.all(np.count_nonzero(M, axis=1) <= 4)
    assert np.abs(M @ W[:3].T).max() < 1e-12
    rebuilt = np.zeros_like(M)
    for r, (cols, wts) in enumerate(zip(red.support, red.weights)):
        rebuilt[r, cols[cols >= 0]] = wts[cols >= 0]
    np.testing.assert_array_equal(rebuilt, M)
    assert not M.flags.writeable


def test_reduce_forces_literal_algorithm_spans_same_hull():
    # The literal Algorithm 1 keeps every crossing; its points and the pruned ones must have the
    # same hull in alpha space, seen through random torque rows.
    rng = np.random.default_rng(5)
    checked = 0
    while checked < 5:
        F = random_unit_forces(rng, 8)
        red = reduce_forces(F)
        literal = reduce_forces_reference(F)
        if not red.feasible:
            assert literal is None
            continue
        assert literal.shape[0] > red.n_points
        # Every pruned row is one of the literal points.
        distance = np.abs(red.combination[:, None, :] - literal[None, :, :]).max(axis=2)
        assert np.all(distance.min(axis=1) < 1e-12)
        T = rng.normal(size=(3, 8))
        hull_pruned = ConvexHull(red.combination @ T.T)
        hull_literal = ConvexHull(literal @ T.T)
        assert hull_pruned.volume == pytest.approx(hull_literal.volume, rel=1e-9)
        checked += 1


@settings(max_examples=20, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_reduce_forces_vertex_set_invariant_under_rotation_and_permutation(seed):
    # The vertices of {alpha in simplex : F alpha = 0} do not depend on the frame nor on the
    # column order, although the slicing order (x1, x2, x3) sees different coordinates.
    rng = np.random.default_rng(seed)
    F = random_unit_forces(rng, int(rng.integers(6, 16)))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    perm = rng.permutation(F.shape[1])
    base, turned, shuffled = reduce_forces(F), reduce_forces(q @ F), reduce_forces(F[:, perm])
    assert base.feasible == turned.feasible == shuffled.feasible
    assert supports(base) == supports(turned)
    assert supports(base) == {tuple(sorted(int(perm[c]) for c in s)) for s in supports(shuffled)}


def test_reduce_forces_frictionless_duplicates_merged_by_groups():
    positions = np.array([[1.0, 0.5, 0.5], [-1.0, 0.0, -0.5], [0.5, 1.0, 0.0], [0.0, -1.0, -0.5],
                          [-0.5, 0.5, 1.0], [-0.5, 0.0, -1.0], [0.5, 0.0, 1.0]])  # cube faces
    normals = -np.trunc(positions)  # inward normals of the faces x, y, z = +-1
    W1 = wrench_matrix(positions, normals, 0.0, 1, np.zeros(3), 1.0)
    W8 = wrench_matrix(positions, normals, 0.0, 8, np.zeros(3), 1.0)
    merged = reduce_forces(W8[:3], groups=np.repeat(np.arange(7), 8))
    single = reduce_forces(W1[:3])
    assert merged.feasible and single.feasible
    assert merged.n_points == single.n_points
    assert merged.level_counts == single.level_counts
    q1 = np.unique(np.round(reduced_points(single, W1), 12), axis=0)
    q8 = np.unique(np.round(reduced_points(merged, W8), 12), axis=0)
    np.testing.assert_array_equal(q1, q8)
    assert np.array_equal(groups_from_wrenches(W8), np.repeat(groups_from_wrenches(W1), 8))


def test_reduce_forces_without_groups_keeps_duplicates_apart():
    F = np.array([[1.0, 1.0, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    red = reduce_forces(np.hstack([F, [[0, 0], [1, -1], [0, 0]], [[0, 0], [0, 0], [1, -1]]]))
    assert {(0, 2), (1, 2)} <= supports(red)


def test_reduced_points_batch_and_affine_in_lambda():
    rng = np.random.default_rng(9)
    W0 = random_grasp_wrenches(rng, 4, 4, 0.6)
    red = reduce_forces(W0[:3])
    assert red.feasible
    dW = np.zeros((3, 6, W0.shape[1]))
    dW[:, 3:] = rng.normal(size=(3, 3, W0.shape[1]))
    lam = rng.normal(size=(5, 3))
    batch = W0[None] + np.einsum('bp,pcn->bcn', lam, dW)
    Q = reduced_points(red, batch)
    assert Q.shape == (5, red.n_points, 3)
    base, slopes = reduced_points(red, W0), reduced_points(red, dW)
    for b in range(5):
        np.testing.assert_allclose(Q[b], reduced_points(red, batch[b]), rtol=0, atol=1e-14)
        np.testing.assert_allclose(Q[b], base + np.tensordot(lam[b], slopes, axes=1),
                                   rtol=0, atol=1e-12)


def test_reduced_points_are_in_the_slice_of_the_hull():
    # Each reduced point is W alpha with F alpha = 0: a point of conv(W) on {f = 0}.
    rng = np.random.default_rng(4)
    W = random_grasp_wrenches(rng, 4, 6, 0.8)
    red = reduce_forces(W[:3])
    assert red.feasible
    Q = reduced_points(red, W)
    np.testing.assert_allclose(red.combination @ W.T, np.hstack([np.zeros_like(Q), Q]),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize('F', [np.zeros((2, 4)), np.full((3, 2), np.nan), np.zeros(3)])
def test_reduce_forces_bad_input_raises(F):
    with pytest.raises(ValueError, match='F must be'):
        reduce_forces(F)


def test_reduced_points_wrong_columns_raises():
    red = reduce_forces(np.array([[1.0, -1.0], [0.0, 0.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match='W must be'):
        reduced_points(red, np.zeros((6, 3)))


def test_reduce_forces_groups_length_checked():
    with pytest.raises(ValueError, match='groups'):
        reduce_forces(np.eye(3), groups=[0, 1])


def test_contact_faces_dimensions_and_distinct_keys():
    m = 8
    rows = np.array([[0, -1, -1, -1],      # one edge: 1
                     [0, 1, -1, -1],       # adjacent edges: a facet, 2
                     [0, 7, -1, -1],       # adjacent across the wrap: 2
                     [0, 2, -1, -1],       # not adjacent: interior, 3
                     [9, 11, 13, -1],      # three edges of contact 1: interior, 3
                     [0, 8, -1, -1],       # two contacts, one edge each: 2
                     [0, 1, 8, 16],        # facet + edge + edge: 4
                     [0, 8, 9, 16],        # edge + facet + edge: 4 (another face tuple)
                     [2, 6, 9, -1],        # interior of contact 0 (via 2, 6) + edge 1 of 1
                     [3, 5, 9, -1],        # interior of contact 0 (via 3, 5) + edge 1 of 1
                     [1, 3, 5, -1]])       # interior of contact 0 again (three edges)
    dims, keys = contact_faces(rows, m)
    assert dims.tolist() == [1, 2, 2, 3, 3, 2, 4, 4, 4, 4, 3]
    assert keys[8] == keys[9]                              # same face tuple
    assert len(set(keys[:8].tolist())) == 8               # all other tuples differ
    assert keys[10] == keys[3]                             # keys compare within one call


def test_reduce_forces_contact_faces_keep_the_cone_for_every_lambda():
    # Pruned by faces, the reduced points still span the cone of the unpruned ones wherever
    # the contacts sit (forces fixed, positions moved): every unpruned point is a nonnegative
    # combination of the pruned ones.
    rng = np.random.default_rng(31)
    tried = 0
    while tried < 6:
        n, m = int(rng.integers(3, 5)), int(rng.choice([3, 4, 6]))
        normals = rng.normal(size=(n, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        mu = rng.uniform(0.2, 1.0)
        W = wrench_matrix(-normals, normals, mu, m, np.zeros(3), 1.0)
        full = reduce_forces(W[:3], groups=np.repeat(np.arange(n), m))
        faces = reduce_forces(W[:3], edges_per_contact=m)
        if not full.feasible:
            assert not faces.feasible
            continue
        tried += 1
        assert faces.n_points <= full.n_points
        for _ in range(4):
            moved = wrench_matrix(-normals + rng.normal(size=(n, 3)), normals, mu, m,
                                  np.zeros(3), 1.0)
            q_full, q_faces = reduced_points(full, moved), reduced_points(faces, moved)
            for q in q_full:
                residual = nnls(q_faces.T, q)[1]
                assert residual <= 1e-9 * max(1.0, np.linalg.norm(q))


@pytest.mark.parametrize('m', [2, 5])
def test_reduce_forces_edges_per_contact_checked(m):
    with pytest.raises(ValueError, match='edges_per_contact'):
        reduce_forces(np.ones((3, 8)), edges_per_contact=m)


def test_reduction_docstring_examples_run():
    assert doctest.testmod(reduction, raise_on_error=False).failed == 0
