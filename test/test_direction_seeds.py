"""
Specification of the direction seeds: one free finger pushing along a fixed pyramid direction.

Example 2 is read as in test_synthesis (the corner tetrahedron, mu = 0.6, the free finger on
y = 0): its closure region is a thin strip away from the u-optimal start, which the boundary
descent from the start cannot enter.
"""

from pathlib import Path

import numpy as np
import pytest
import trimesh

from formclosure_core.closure.batched import batched_closure
from formclosure_core.closure.lp import reference_closure, wrench_rank
from formclosure_core.closure.screen import margin_reaches
from formclosure_core.geometry.object_model import load_object, object_from_mesh
from formclosure_core.problem import Problem, Status
from formclosure_core.synthesis import default as method_default
from formclosure_core.synthesis.boundary_descent import descend, Iterate, secant_point
from formclosure_core.synthesis.boundary_descent import SCREEN_BANDS, SCREEN_HALVINGS, TARGET_BANDS
from formclosure_core.synthesis.context import prepare
from formclosure_core.synthesis.direction_seeds import corner_matrices, deep_points, direction_seed
from formclosure_core.synthesis.direction_seeds import finger_directions, MAX_CORNERS
from formclosure_core.synthesis.solve import solve
from generated_cases import fixed_contact, MESHES, witness_problem
from paper_cases import example2

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def objects():
    return {name: load_object(ROOT / 'examples' / name) for name in MESHES}


def test_directions_are_the_edges_then_the_normal():
    directions = finger_directions(6)
    np.testing.assert_array_equal(directions[:6], np.eye(6))
    np.testing.assert_allclose(directions[6], np.full(6, 1 / 6))


def test_corner_columns_are_the_other_wrenches_then_the_pushed_ones(objects):
    problem = example2(objects['tetrahedron.off'])
    ctx = prepare(problem)
    W, corners = corner_matrices(ctx, ctx.start, 0, finger_directions(problem.m))
    n = 3 * problem.m
    assert W.shape == (problem.m + 1, 6, n + len(corners))
    for i, corner in enumerate(corners):
        at_corner = ctx.wrenches.at(corner)
        np.testing.assert_array_equal(W[:, :, :n], np.broadcast_to(at_corner[:, :n],
                                                                  W[:, :, :n].shape))
        np.testing.assert_allclose(W[:problem.m, :, n + i], at_corner[:, n:].T, atol=1e-14)
        np.testing.assert_allclose(W[problem.m, :, n + i], at_corner[:, n:].mean(axis=1),
                                   atol=1e-14)


def test_corner_matrices_of_a_middle_finger_keep_the_others_at_lam(objects):
    problem, _ = witness_problem(objects['cube.obj'], np.random.default_rng(5), 3)
    ctx = prepare(problem)
    lam = ctx.fingers.centroids()
    m, k = problem.m, 3
    W, corners = corner_matrices(ctx, lam, 1, finger_directions(m))
    full = ctx.wrenches.at(lam)
    block = full.shape[1] - (k - 1) * m
    others = np.delete(full, np.s_[block:block + m], axis=1)
    np.testing.assert_array_equal(W[0, :, :others.shape[1]], others)
    moved = lam.copy()
    moved[2:4] = corners[0]
    np.testing.assert_allclose(W[:m, :, others.shape[1]],
                               ctx.wrenches.at(moved)[:, block:block + m].T, atol=1e-14)


def _generated_deep_points(objects):
    """Yield (problem, ctx, deep, tests) of ``deep_points`` at the start of 24 witness problems."""
    rng = np.random.default_rng(11)
    for trial in range(24):
        problem, _ = witness_problem(objects[MESHES[trial % len(MESHES)]], rng, 1 + trial % 3)
        ctx = prepare(problem)
        yield (problem, ctx) + deep_points(ctx, ctx.start)[:2]


def test_every_deep_point_inside_the_faces_is_form_closure(objects):
    """The region theorem: a closure corner matrix gives a closure grasp at its weights' point."""
    checked = 0
    for problem, ctx, deep, _ in _generated_deep_points(objects):
        for finger in range(ctx.k):
            m = problem.m
            block = ctx.wrenches.base.shape[1] - (ctx.k - finger) * m
            others = np.delete(ctx.wrenches.at(ctx.start), np.s_[block:block + m], axis=1)
            if wrench_rank(others, ctx.tol) < 6:
                continue
            for lam in deep[finger]:
                if np.isfinite(lam[0]) and ctx.fingers.contains(lam):
                    assert reference_closure(ctx.rebuilt_wrenches(lam)).form_closure
                    checked += 1
    # measured: 241 deep points inside the faces on 20 of the 24 problems (13 more lie outside a
    # non-convex face, in its hull; 6 fingers have other wrenches of rank < 6)
    assert checked >= 150


def test_screened_regions_are_the_regions_the_batched_test_calls_closure(objects):
    """The plain path: every corner matrix through the batched test, no screen, no padding."""
    regions = 0
    for problem, ctx, deep, tests in _generated_deep_points(objects):
        found = np.isfinite(deep[..., 0])
        assert tests >= found.size + np.count_nonzero(found)  # a screen each, an LP per pass
        for finger in range(ctx.k):
            W, _ = corner_matrices(ctx, ctx.start, finger, finger_directions(problem.m))
            verdict = batched_closure(W, ctx.tol)
            decided = np.abs(verdict.margin) > ctx.tol.agreement_band
            assert np.array_equal(found[finger][decided], verdict.form_closure[decided])
            regions += np.count_nonzero(verdict.form_closure)
    assert regions >= 200  # measured: 268 regions, every one found through the screen


def test_a_many_sided_cap_gives_at_most_max_corners_columns():
    """A 100-gon cap: every 4th vertex (25 corners); the deep points (measured: 7) are closure."""
    obj = object_from_mesh(trimesh.creation.cylinder(radius=1.0, height=1.0, sections=100))
    cap = obj.select_face({'normal': [0, 0, 1], 'point': [0, 0, 0.5]})
    assert len(cap.loops_2d[0]) == 100
    sides = [max(obj.faces, key=lambda f: f.normal @ axis) for axis in ([1, 0, 0], [-1, 0, 0])]
    bottom = obj.select_face({'normal': [0, 0, -1], 'point': [0, 0, -0.5]})
    fixed = tuple(fixed_contact(obj, face.centroid) for face in [bottom] + sides)
    problem = Problem(obj, fixed, (cap,), 0.8, 6, 'default', 'centroid', 1.0)
    ctx = prepare(problem)
    W, corners = corner_matrices(ctx, ctx.start, 0, finger_directions(problem.m))
    assert len(corners) == 25 <= MAX_CORNERS
    np.testing.assert_array_equal(corners, np.asarray(cap.loops_2d[0])[::4])
    deep = deep_points(ctx, ctx.start)[0][0]
    found = deep[np.isfinite(deep[:, 0])]
    assert len(found)
    for lam in found:
        assert reference_closure(ctx.rebuilt_wrenches(lam)).form_closure


def test_no_seed_for_a_lone_finger(objects):
    cube = objects['cube.obj']
    top = cube.select_face({'normal': [0, 0, 1], 'point': [0.5, 0.5, 1]})
    alone = Problem(cube, (), (top,), 0.5, 6, 'default', 'centroid', 1.0)
    seed, tests, margin = direction_seed(prepare(alone))
    assert (seed, tests) == (None, 0) and np.isnan(margin)


def test_example2_seed_descent_finds_the_strip(objects):
    problem = example2(objects['tetrahedron.off'])
    ctx = prepare(problem)
    start = ctx.reference(ctx.start)
    from_start = descend(ctx, ctx.start, method_default.DESCENT_STEPS, first=start).iterates
    assert not any(it.closure for it in from_start)
    seed, tested, margin = direction_seed(ctx)
    assert tested == (problem.m + 1) + 1  # every direction screened, the one that passes solved
    assert reference_closure(ctx.rebuilt_wrenches(seed)).form_closure
    result = solve(problem)
    assert result.status is Status.OK and 'direction seed' in result.message
    assert 'sampled' not in result.message
    # measured: u 0.8197 in 4 LPs, 19 screens and one corner LP (24 closure tests; before the
    # screens u 0.8202 in 9 LPs and a batched test of 9); sampling and refinement (298 tests)
    # gave 0.8192, the best point of a 120 x 120 grid 0.8126
    assert result.quality.u < 0.83
    assert result.search.iterations <= 8 and result.search.closure_evaluations <= 24


def test_a_seed_with_its_corner_margin_costs_no_lp(objects):
    """The seed's secant step uses its corner matrix's margin; its own LP is spared."""
    problem = example2(objects['tetrahedron.off'])
    ctx = prepare(problem)
    start = ctx.reference(ctx.start)
    outside = Iterate(ctx.start, start.margin, float(ctx.objective.value(ctx.start)), False)
    seed, _, margin = direction_seed(ctx)
    assert 0.0 < margin < 1.0 / 27  # a margin of the 24 + 3 corner columns
    run = descend(ctx, seed, method_default.DESCENT_STEPS, outside=outside, seed_margin=margin)
    first, second = run.iterates[:2]
    assert not first.lp and first.closure and first.margin == margin
    assert all(it.lp for it in run.iterates[1:]) and run.lps == len(run.iterates) - 1
    secant = secant_point(first, outside, TARGET_BANDS * ctx.tol.agreement_band)
    share = (second.lam - seed) / (secant - seed)
    assert 0.0 < share[0] <= 1.0 and share[1] == pytest.approx(share[0], rel=1e-12)
    assert second.closure and run.tests == run.lps + run.screens
    # the seed is a candidate like any closure iterate: the reference test confirms it
    assert reference_closure(ctx.rebuilt_wrenches(seed)).form_closure


def test_descent_from_a_seed_first_steps_back_towards_the_known_outside(objects):
    ctx = prepare(example2(objects['tetrahedron.off']))
    start = ctx.reference(ctx.start)
    outside = Iterate(ctx.start, start.margin, float(ctx.objective.value(ctx.start)), False)
    seed, _, _ = direction_seed(ctx)
    run = descend(ctx, seed, 2, outside=outside)
    first, second = run.iterates
    assert first.closure and second.closure
    # the secant point towards the start, cut back by the screen to a point on that segment
    secant = secant_point(first, outside, TARGET_BANDS * ctx.tol.agreement_band)
    share = (second.lam - first.lam) / (secant - first.lam)
    assert 0.0 < share[0] <= 1.0 and share[1] == pytest.approx(share[0], rel=1e-12)
    screen_target = SCREEN_BANDS * ctx.tol.agreement_band
    assert margin_reaches(ctx.wrenches.at(second.lam), screen_target).reached
    assert run.screens == 1 + SCREEN_HALVINGS and run.tests == 2 + run.screens


def test_secant_point_bisects_a_flat_far_side_only_after_a_missed_secant():
    inside = Iterate(np.array([2.0, 0.0]), 4e-3, 0.5, True)
    flat = Iterate(np.array([0.0, 0.0]), -0.0, 0.05, False)
    np.testing.assert_allclose(secant_point(inside, flat, 1e-4), [0.1, 0.0])  # 95 % of the way
    np.testing.assert_allclose(secant_point(inside, flat, 1e-4, bisect=True), [1.0, 0.0])
    sloped = Iterate(np.array([0.0, 0.0]), -4e-3, 0.05, False)
    np.testing.assert_allclose(secant_point(inside, sloped, 0.0, bisect=True), [1.0, 0.0])
    np.testing.assert_allclose(secant_point(inside, sloped, 2e-3, bisect=True), [1.5, 0.0])


def test_seed_disabled_with_descent_steps_zero(objects):
    result = solve(example2(objects['tetrahedron.off'], options={'descent_steps': 0}))
    assert result.status is Status.OK and 'direction seed' not in result.message


def test_without_a_seed_the_sampling_finds_the_strip(objects, monkeypatch):
    monkeypatch.setattr(method_default, 'direction_seed', lambda ctx: (None, 9, np.nan))
    result = solve(example2(objects['tetrahedron.off']))
    assert result.status is Status.OK
    assert 'no direction seed (9 closure tests' in result.message
    assert 'sampled joint placements' in result.message
