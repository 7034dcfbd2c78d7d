"""Specification of the quality measures: Ferrari-Canny epsilon, hull closure, the paper's u."""

import dataclasses
import doctest

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from formclosure_core.closure import quality
from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.quality import (centroid_index, com_projection_index,
                                              epsilon_quality, hull_closure)
from formclosure_core.tolerances import DEFAULT_TOLERANCES as TOL
from generated_cases import box_grasps

# Expected epsilons below are exact (square roots of integers); Qhull's facet equations carry
# rounding of a few ulps, so analytic cases are compared this tightly.
ANALYTIC = 1e-12
# Epsilons of the same hull computed from differently ordered or rotated input: Qhull rounds
# differently, nothing more.
INVARIANCE = 1e-9


def test_epsilon_cross_polytope_is_one_over_sqrt6():
    # conv{+-e_i} in R^6: facets sum_i s_i x_i = 1 (s in {-1, 1}^6), at distance 1 / |s| = 1/sqrt6.
    W = np.hstack([np.eye(6), -np.eye(6)])
    assert epsilon_quality(W) == pytest.approx(1.0 / np.sqrt(6.0), abs=ANALYTIC)


def test_epsilon_simplex_is_one_over_sqrt41():
    # conv{e_1..e_6, -1}: the facet through e_i (i != j) and -1 is a.x = 1 with a_i = 1 (i != j)
    # and a_j = -6 (from a.(-1) = 1), at distance 1/sqrt(5 + 36); the facet opposite -1,
    # sum x = 1, is farther (1/sqrt6).
    W = np.hstack([np.eye(6), -np.ones((6, 1))])
    assert epsilon_quality(W) == pytest.approx(1.0 / np.sqrt(41.0), abs=ANALYTIC)


def test_epsilon_positive_scaling_scales_epsilon():
    W = np.hstack([np.eye(6), -np.eye(6)])
    assert epsilon_quality(2.5 * W) == pytest.approx(2.5 / np.sqrt(6.0), abs=ANALYTIC)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_epsilon_column_permutation_and_rotation_invariant(seed):
    rng = np.random.default_rng(seed)
    W = box_grasps(rng, 1, 4, 4, (0.3, 1.0))[0]
    spin = np.kron(np.eye(2), Rotation.random(random_state=rng).as_matrix())
    moved = (spin @ W)[:, rng.permutation(W.shape[1])]
    assert epsilon_quality(moved) == pytest.approx(epsilon_quality(W), abs=INVARIANCE)
    assert epsilon_quality(W[:, ::-1]) == pytest.approx(epsilon_quality(W), abs=INVARIANCE)


def test_hull_closure_margin_is_hull_margin_not_closure_margin():
    # The cross-polytope's facets are at 1/sqrt6 ~ 0.408 from the origin (analytic, see above).
    W = np.hstack([np.eye(6), -np.eye(6)])
    assert hull_closure(W, dataclasses.replace(TOL, hull_margin=0.4))
    assert not hull_closure(W, dataclasses.replace(TOL, hull_margin=0.41))
    assert hull_closure(W, dataclasses.replace(TOL, closure_margin=0.41))


def test_epsilon_and_hull_closure_agree_with_reference_outside_band():
    rng = np.random.default_rng(7)
    groups = [box_grasps(rng, 150, 4, 4, (0.0, 1.0)), box_grasps(rng, 100, 3, 6, (0.3, 1.0)),
              box_grasps(rng, 60, 7, 1, (0.0, 0.0))]
    counts = {'closure': 0, 'not': 0}
    for w in (w for W in groups for w in W):
        verdict = reference_closure(w, TOL)
        if abs(verdict.margin) <= TOL.agreement_band:
            continue
        counts['closure' if verdict.form_closure else 'not'] += 1
        assert (epsilon_quality(w) > 0.0) == verdict.form_closure
        assert hull_closure(w, TOL) == verdict.form_closure
    assert min(counts.values()) >= 50


@pytest.mark.parametrize('W', [
    np.zeros((6, 0)),                                       # no contacts
    np.hstack([np.eye(6), -np.ones((6, 1))])[:, :6],        # six columns: never full-dimensional
    np.zeros((6, 12)),                                      # coincident points
    np.repeat(np.hstack([np.eye(6), -np.ones((6, 1))])[:, :3], 5, axis=1),  # flat: 3 distinct
    np.vstack([np.hstack([np.eye(5), -np.eye(5)]), np.zeros((1, 10))]),     # flat: x6 = 0
    np.hstack([np.eye(6), np.eye(6)]),                      # origin outside (all coords >= 0)
])
def test_epsilon_degenerate_or_open_grasps_zero_without_raising(W):
    assert epsilon_quality(W) == 0.0
    assert hull_closure(W, TOL) is False


def test_epsilon_frictionless_few_contacts_zero():
    rng = np.random.default_rng(8)
    for W in box_grasps(rng, 20, 6, 4, (0.0, 0.0)):   # mu = 0: 4 equal edges per contact
        assert epsilon_quality(W) == 0.0
        assert not hull_closure(W, TOL)


def test_epsilon_origin_on_a_facet_zero_and_hull_not_closure():
    W = np.hstack([np.eye(6)[:, :5], -np.eye(6)[:, :5], np.eye(6)[:, 5:]])
    assert epsilon_quality(W) == pytest.approx(0.0, abs=ANALYTIC)
    assert not hull_closure(W, TOL)


@pytest.mark.parametrize('bad', [np.zeros((3, 8)), np.zeros((6,)), np.full((6, 8), np.nan)])
def test_epsilon_malformed_input_raises_value_error(bad):
    with pytest.raises(ValueError, match='finite'):
        epsilon_quality(bad)
    with pytest.raises(ValueError, match='finite'):
        hull_closure(bad, TOL)


def test_epsilon_input_not_modified():
    W = np.hstack([np.eye(6), -np.eye(6)])
    copy = W.copy()
    W.setflags(write=False)
    epsilon_quality(W)
    hull_closure(W, TOL)
    assert np.array_equal(W, copy)


@pytest.mark.parametrize('positions, center, expected', [
    ([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]], [0.0, 0.0, 0.0], 0.0),
    ([[2.0, 0.0, 0.0], [0.0, 2.0, 0.0]], [0.0, 0.0, 0.0], 2.0),          # centroid (1, 1, 0)
    ([[1.0, 2.0, 3.0]], [0.0, 0.0, 1.0], 9.0),                            # 1 + 4 + 4
    ([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 3.0, 0.0]], [1.0, 1.0, 1.0], 1.0),
])
def test_centroid_index_hand_computed_values(positions, center, expected):
    assert centroid_index(positions, center) == pytest.approx(expected, abs=1e-15)


def test_centroid_index_permutation_invariant_and_scales_quadratically():
    rng = np.random.default_rng(9)
    p, c = rng.normal(size=(5, 3)), rng.normal(size=3)
    u = centroid_index(p, c)
    assert centroid_index(p[::-1], c) == pytest.approx(u, rel=1e-14)
    assert centroid_index(3.0 * p, 3.0 * c) == pytest.approx(9.0 * u, rel=1e-14)


@pytest.mark.parametrize('positions, center', [(np.zeros((0, 3)), np.zeros(3)),
                                                (np.zeros((2, 2)), np.zeros(3)),
                                                (np.zeros((2, 3)), np.zeros(2))])
def test_centroid_index_malformed_input_raises_value_error(positions, center):
    with pytest.raises(ValueError):
        centroid_index(positions, center)


def test_com_projection_index_paper_example_and_sum_over_fingers():
    # The paper's example: a 4 x 4 face with the projection at (2, 2); u = (l1-2)^2 + (l2-2)^2.
    face_point = np.array([[-2.0, 3.0, 0.5]])      # (lambda1, lambda2) = (3, 0.5) on x = -2
    projection = np.array([[-2.0, 2.0, 2.0]])
    assert com_projection_index(face_point, projection) == pytest.approx(1.0 + 2.25)
    two = com_projection_index(np.vstack([face_point, [[0, 0, 0]]]),
                               np.vstack([projection, [[0, 0, 2]]]))
    assert two == pytest.approx(3.25 + 4.0)


def test_com_projection_index_empty_is_zero_and_mismatch_raises():
    assert com_projection_index(np.zeros((0, 3)), np.zeros((0, 3))) == 0.0
    with pytest.raises(ValueError):
        com_projection_index(np.zeros((2, 3)), np.zeros((1, 3)))


def test_quality_docstring_examples_run():
    result = doctest.testmod(quality)
    assert result.attempted > 0 and result.failed == 0


def test_facet_distances_fast_path_equals_default_qhull():
    rng = np.random.default_rng(17)
    grasps = box_grasps(rng, 150, 4, 8, (0.0, 1.0))
    for W in grasps:
        fast = quality._facet_distances(W)
        try:
            plain = -ConvexHull(W.T).equations[:, -1]
        except QhullError:  # no full-dimensional hull
            plain = None
        if plain is None:
            assert fast is None
        else:
            assert fast is not None and fast.min() == pytest.approx(plain.min(), abs=1e-12)


def _whole_hull_epsilon(W):
    """The plain path: the nearest facet plane of the whole hull (0 when none or outside)."""
    distances = quality._facet_distances(W)
    return 0.0 if distances is None else max(0.0, float(distances.min()))


def test_epsilon_from_subset_hulls_equals_whole_hull():
    # Constraint generation (hulls of subsets, certified by a plane no wrench lies beyond) against
    # the whole hull, started without a twist and from the reference LP's dual twist.
    rng = np.random.default_rng(23)
    grasps = [*box_grasps(rng, 120, 4, 8, (0.0, 1.0)), *box_grasps(rng, 60, 3, 6, (0.2, 1.0))]
    from_subsets = {'none': 0, 'dual': 0}
    for W in grasps:
        expected = _whole_hull_epsilon(W)
        for name, twist in (('none', None), ('dual', reference_closure(W, TOL).dual)):
            radius = quality._inscribed_radius(W, twist)
            if radius is not None:
                from_subsets[name] += 1
                assert max(0.0, radius) == pytest.approx(expected, abs=1e-12)
            assert epsilon_quality(W, twist) == pytest.approx(expected, abs=1e-12)
    # the subset path decides most grasps (it falls back to the whole hull on Qhull trouble)
    assert min(from_subsets.values()) >= 0.8 * len(grasps)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_epsilon_does_not_depend_on_the_twist_hint(seed):
    rng = np.random.default_rng(seed)
    W = box_grasps(rng, 1, 4, 6, (0.0, 1.0))[0]
    expected = _whole_hull_epsilon(W)
    dual = reference_closure(W, TOL).dual  # None when the LP is infeasible
    for twist in (rng.normal(size=6), np.zeros(6)) + ((-dual,) if dual is not None else ()):
        assert epsilon_quality(W, twist) == pytest.approx(expected, abs=1e-12)


def test_epsilon_with_twist_zero_when_origin_outside():
    W = np.hstack([np.eye(6), np.eye(6) + 0.1])          # every coordinate >= 0
    assert epsilon_quality(W, np.ones(6)) == 0.0
    assert epsilon_quality(W, -np.ones(6)) == 0.0
