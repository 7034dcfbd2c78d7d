"""Specification of Method 2 (potential): lifted obstacles, their depth and its gradient."""

from pathlib import Path

import numpy as np
import pytest

from formclosure_core.closure.inequality_systems import lifted_state, lifted_systems
from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.reduction import reduced_points
from formclosure_core.geometry.object_model import load_object
from formclosure_core.problem import Status
from formclosure_core.synthesis.context import grasp_wrenches, prepare, reduction_of
from formclosure_core.synthesis.potential import _depth_lp, obstacles
from formclosure_core.synthesis.solve import solve
from formclosure_core.tolerances import DEFAULT_TOLERANCES as TOL
from paper_cases import example1_case2

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def cube4():
    return load_object(ROOT / 'examples' / 'cube.obj', 2.0)


def case2(cube4, k=1, **options):
    """The paper's Example 1, Case II, for Method 2 (budget 10 s)."""
    return example1_case2(cube4, 'potential', k, 10.0, options)


def test_obstacle_rows_are_the_reduced_points(cube4):
    rng = np.random.default_rng(2)
    ctx = prepare(case2(cube4, k=2))
    plus, minus = obstacles(ctx)
    reduction = reduction_of(ctx)
    c_plus, k_plus, _, _ = lifted_systems(reduction, ctx.wrenches.base, ctx.wrenches.slopes)
    for _ in range(3):
        lam, z = rng.uniform(0, 4, 4), rng.normal(size=2)
        Q = reduced_points(reduction, grasp_wrenches(ctx.problem, ctx.fingers, lam))
        for obstacle, sign in ((plus, 1.0), (minus, -1.0)):
            A, b, scale = obstacle.rows(lam)
            np.testing.assert_allclose(A, Q[:, :2], atol=1e-12)
            np.testing.assert_allclose(b, sign * Q[:, 2], atol=1e-12)
            np.testing.assert_allclose(scale, np.linalg.norm(Q, axis=1), atol=1e-12)
        np.testing.assert_allclose(c_plus @ lifted_state(lam, z) - k_plus,
                                   Q[:, :2] @ z - Q[:, 2], atol=1e-12)


def test_depth_constraint_generation_equals_full_lp_and_gradient_matches(cube4):
    rng = np.random.default_rng(5)
    ctx = prepare(case2(cube4))
    for obstacle in obstacles(ctx):
        for lam in rng.uniform(0.2, 3.8, (3, 2)):
            depth, gradient, _ = obstacle.depth(lam)
            A, b, scale = obstacle.rows(lam)
            assert depth == pytest.approx(_depth_lp(A, b, scale).x[2], abs=1e-9)
            step = 1e-6
            numeric = [(obstacle.depth(lam + step * e)[0] - obstacle.depth(lam - step * e)[0])
                       / (2 * step) for e in np.eye(2)]
            np.testing.assert_allclose(gradient, numeric, rtol=1e-4, atol=1e-6)


def test_depth_sign_agrees_with_reference_lp_outside_band(cube4):
    rng = np.random.default_rng(13)
    ctx = prepare(case2(cube4))
    pair = obstacles(ctx)
    decided = 0
    for lam in rng.uniform(0, 4, (40, 2)):
        verdict = reference_closure(grasp_wrenches(ctx.problem, ctx.fingers, lam), TOL)
        if abs(verdict.margin) <= TOL.agreement_band:
            continue
        outside = max(obstacle.depth(lam)[0] for obstacle in pair) < 0.0
        assert outside == verdict.form_closure
        decided += 1
    assert decided > 25


def test_potential_escapes_and_descends_case2(cube4):
    problem = case2(cube4)
    result = solve(problem)
    assert result.status is Status.OK
    assert result.search.iterations > 0 and 'potential method' in result.message
    assert result.quality.u > 0.0  # the start (u = 0) is not closure: the point had to move


def test_potential_max_iterations_bounds_the_gradient_steps(cube4):
    for limit in (1, 5):
        result = solve(case2(cube4, step=0.1, max_iterations=limit))
        assert result.status in (Status.OK, Status.NO_SOLUTION)
        assert result.search.iterations <= limit
    finer = solve(case2(cube4, step=0.005, max_iterations=400))
    assert finer.status is Status.OK and finer.search.iterations > 5
