"""Specification of Method 1 (search): directions, layers, reduced points, the emptiness test."""

from pathlib import Path

import numpy as np
import pytest

from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.reduction import reduced_points
from formclosure_core.geometry.object_model import load_object
from formclosure_core.synthesis.context import grasp_wrenches, prepare, reduction_of
from formclosure_core.synthesis.search import default_radius_steps, directions, layer_candidates
from formclosure_core.synthesis.search import ReducedPoints, systems_empty
from formclosure_core.tolerances import DEFAULT_TOLERANCES as TOL
from paper_cases import example1_case2

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def cube4():
    return load_object(ROOT / 'examples' / 'cube.obj', 2.0)


def case2(cube4, k=1):
    """The paper's Example 1, Case II, for Method 1 (budget 1 s)."""
    return example1_case2(cube4, 'search', k, 1.0)


def test_directions_plane_evenly_spaced_unit():
    d = directions(16, 2, np.random.default_rng(0))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    angles = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi)
    np.testing.assert_allclose(np.diff(np.sort(angles)), 2 * np.pi / 16, atol=1e-12)


def test_directions_higher_dimension_unit_and_seeded():
    a = directions(32, 6, np.random.default_rng(4))
    b = directions(32, 6, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0)


def test_default_radius_step_last_layer_reaches_farthest_corner(cube4):
    ctx = prepare(case2(cube4, k=2))
    steps = default_radius_steps(ctx, 6)
    # start (2, 2) on a 4 x 4 face: the farthest corner is 2 sqrt(2) away
    np.testing.assert_allclose(7 * steps, [2 * np.sqrt(2)] * 2)


def test_layer_candidates_inside_faces_and_sorted_by_u(cube4):
    ctx = prepare(case2(cube4, k=2))
    lam = layer_candidates(ctx, 1.5, 64)
    assert 0 < len(lam) <= 64
    assert np.all(ctx.fingers.contains(lam))
    u = ctx.objective.value(lam)
    assert np.all(np.diff(u) >= 0)


def test_reduced_points_affine_agrees_with_reduction_of_rebuilt_w(cube4):
    rng = np.random.default_rng(8)
    ctx = prepare(case2(cube4, k=2))
    reduction = reduction_of(ctx)
    points = ReducedPoints(ctx, reduction)
    for _ in range(4):
        lam = rng.uniform(0, 4, 4)
        expected = reduced_points(reduction, grasp_wrenches(ctx.problem, ctx.fingers, lam))
        np.testing.assert_allclose(points.at(lam), expected, atol=1e-12)


def test_systems_empty_agrees_with_reference_lp_outside_band(cube4):
    rng = np.random.default_rng(21)
    ctx = prepare(case2(cube4))
    points = ReducedPoints(ctx, reduction_of(ctx))
    decided = 0
    for lam in rng.uniform(0, 4, (60, 2)):
        verdict = reference_closure(grasp_wrenches(ctx.problem, ctx.fingers, lam), TOL)
        if abs(verdict.margin) <= TOL.agreement_band:
            continue
        assert systems_empty(points.at(lam), TOL) == verdict.form_closure
        decided += 1
    assert decided > 40


def test_search_reference_veto_continues_to_next_candidate(cube4, monkeypatch):
    ctx = prepare(case2(cube4))
    genuine = type(ctx).reference
    vetoed = []

    def veto_first(self, lam):
        verdict = genuine(self, lam)
        if verdict.form_closure and not vetoed:
            vetoed.append(np.array(lam))
            return verdict.__class__(False, verdict.margin, verdict.rank, None, 'ok')
        return verdict
    monkeypatch.setattr(type(ctx), 'reference', veto_first)
    from formclosure_core.synthesis.search import search
    outcome = search(ctx)
    assert len(vetoed) == 1 and len(outcome.candidates) == 1
    assert not np.allclose(outcome.candidates[0], vetoed[0])  # went on past the veto
    assert genuine(ctx, outcome.candidates[0]).form_closure
