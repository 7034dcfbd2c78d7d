"""Specification of the linearized friction cones and the primitive wrenches."""

import numpy as np
from hypothesis import given, settings, strategies as st

from formclosure_core.closure.friction import pyramid_edges, tangent_basis
from formclosure_core.closure.wrench import wrench_matrix

unit_vectors = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).map(
    np.array).filter(lambda v: np.linalg.norm(v) > 0.1).map(lambda v: v / np.linalg.norm(v))


@settings(max_examples=50, deadline=None)
@given(unit_vectors, st.floats(0.0, 2.0), st.integers(3, 12))
def test_pyramid_edges_on_cone_surface_unit_length(normal, mu, m):
    edges = pyramid_edges(normal[None], mu, m)[0]
    assert edges.shape == (m, 3)
    np.testing.assert_allclose(np.linalg.norm(edges, axis=1), 1.0, rtol=1e-12)
    # angle to the normal is atan(mu): every edge lies on the Coulomb cone (inscribed pyramid)
    np.testing.assert_allclose(np.arccos(np.clip(edges @ normal, -1, 1)), np.arctan(mu),
                               atol=1e-7)


def test_pyramid_edges_mu_zero_all_equal_normal():
    edges = pyramid_edges([[0.0, 1.0, 0.0]], 0.0, 5)[0]
    np.testing.assert_allclose(edges, np.tile([0.0, 1.0, 0.0], (5, 1)))


def test_pyramid_edges_start_at_first_tangent_counterclockwise():
    edges = pyramid_edges([[0.0, 0.0, 1.0]], 1.0, 4, first_tangents=[[1.0, 0.0, 0.0]])[0]
    s = np.sqrt(0.5)
    np.testing.assert_allclose(edges, [[s, 0, s], [0, s, s], [-s, 0, s], [0, -s, s]],
                               atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(unit_vectors)
def test_tangent_basis_right_handed_orthonormal(normal):
    t1, t2 = tangent_basis(normal[None])
    frame = np.stack([t1[0], t2[0], normal])
    np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(frame) > 0


def test_wrench_matrix_columns_are_force_and_scaled_torque():
    positions = np.array([[1.0, 2.0, 0.0], [0.0, -1.0, 3.0]])
    normals = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    center, length = np.array([0.5, 0.5, 0.5]), 2.0
    W = wrench_matrix(positions, normals, 0.4, 6, center, length)
    assert W.shape == (6, 12)
    edges = pyramid_edges(normals, 0.4, 6)
    for i in range(2):
        for j in range(6):
            column = W[:, i * 6 + j]
            np.testing.assert_allclose(column[:3], edges[i, j])
            expected = np.cross(positions[i] - center, edges[i, j]) / length
            np.testing.assert_allclose(column[3:], expected)


def test_wrench_matrix_batched_equals_loop():
    rng = np.random.default_rng(3)
    positions = rng.normal(size=(5, 4, 3))
    normals = rng.normal(size=(5, 4, 3))
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    batched = wrench_matrix(positions, normals, 0.7, 8, np.zeros(3), 1.5)
    assert batched.shape == (5, 6, 32)
    for b in range(5):
        np.testing.assert_allclose(batched[b], wrench_matrix(positions[b], normals[b], 0.7, 8,
                                                             np.zeros(3), 1.5))
