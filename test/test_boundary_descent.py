"""
Specification of the boundary descent: the margin's gradient, the linearized step, the iterates.

The paper-like cases are read as in test_synthesis (Example 1 Case II: the cube [-2, 2]^3, three
fixed contacts, the free finger on y = -2, whose centre is not closure; Example 2: the corner
tetrahedron, whose closure region on y = 0 is a thin strip away from the start).
"""

from pathlib import Path

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from formclosure_core.closure.lp import lp_margin, lp_margin_dual, reference_closure
from formclosure_core.closure.screen import margin_reaches
from formclosure_core.geometry.object_model import load_object
from formclosure_core.problem import Contact, Problem, Status
from formclosure_core.synthesis import default as method_default
from formclosure_core.synthesis.boundary_descent import closure_iterates, descend, Descent
from formclosure_core.synthesis.boundary_descent import Iterate, linearized_step, margin_gradient
from formclosure_core.synthesis.boundary_descent import PROXIMAL_FRACTION, screened_point
from formclosure_core.synthesis.boundary_descent import SCREEN_BANDS, SCREEN_HALVINGS
from formclosure_core.synthesis.boundary_descent import secant_point, TARGET_BANDS
from formclosure_core.synthesis.context import Objective, prepare
from formclosure_core.synthesis.direction_seeds import direction_seed
from formclosure_core.synthesis.solve import solve
from paper_cases import example1_case2, example2

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def cube4():
    return load_object(ROOT / 'examples' / 'cube.obj', 2.0)


@settings(max_examples=30, deadline=None)
@given(offset=st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)))
def test_margin_gradient_matches_finite_differences(cube4, offset):
    ctx = prepare(example1_case2(cube4, 'default'))
    lam = ctx.start + np.array(offset)
    margin, alpha, dual = lp_margin_dual(ctx.wrenches.at(lam))
    gradient = margin_gradient(ctx.wrenches.slopes, alpha, dual)
    h = 1e-4  # smaller steps see the LP's rounding (about 1e-12 in t*)
    numeric = [(lp_margin(ctx.wrenches.at(lam + h * e))[0]
                - lp_margin(ctx.wrenches.at(lam - h * e))[0]) / (2 * h) for e in np.eye(2)]
    # a kink of t* (a change of optimal basis) inside +-h is the only excuse: then the one-sided
    # differences disagree with each other too
    right = [(lp_margin(ctx.wrenches.at(lam + h * e))[0] - margin) / h for e in np.eye(2)]
    left = [(margin - lp_margin(ctx.wrenches.at(lam - h * e))[0]) / h for e in np.eye(2)]
    if np.allclose(right, left, rtol=1e-2, atol=1e-6):
        np.testing.assert_allclose(gradient, numeric, rtol=1e-4, atol=1e-6)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), k=st.integers(1, 3))
def test_linearized_step_is_the_constrained_minimizer(seed, k):
    """KKT: on the constraint with u's gradient anti-parallel to the margin's, or unconstrained."""
    rng = np.random.default_rng(seed)
    rows = int(rng.integers(1, 3 * k + 1))
    objective = Objective('centroid', rng.normal(size=(rows, 2 * k)), rng.normal(size=rows))
    lam, gradient = rng.normal(size=2 * k), rng.normal(size=2 * k)
    margin, target, rho = float(rng.normal()), float(rng.normal()), 10.0 ** rng.uniform(-3, 0)
    x = linearized_step(objective, lam, margin, gradient, target, rho)
    value = margin + gradient @ (x - lam)
    assert value >= target - 1e-9 * (1 + abs(target))
    grad_f = objective.gradient(x) + 2 * rho * (x - lam)
    if value > target + 1e-9 * (1 + abs(target)):
        np.testing.assert_allclose(grad_f, 0.0, atol=1e-8)  # inactive: the free minimizer
    else:
        multiplier = (grad_f @ gradient) / (gradient @ gradient)
        assert multiplier >= -1e-9  # grad f = multiplier * gradient, multiplier >= 0
        np.testing.assert_allclose(grad_f, multiplier * gradient,
                                   atol=1e-8 * (1 + abs(multiplier)))


def test_descent_case2_reaches_closure_and_beats_sampling(cube4):
    problem = example1_case2(cube4, 'default')
    ctx = prepare(problem)
    start = ctx.reference(ctx.start)
    assert not start.form_closure
    iterates = descend(ctx, ctx.start, method_default.DESCENT_STEPS, first=start).iterates
    found = closure_iterates(iterates)
    assert found and len(iterates) <= method_default.DESCENT_STEPS
    for lam in found:  # every iterate the descent calls closure is, by the reference test
        assert reference_closure(ctx.rebuilt_wrenches(lam)).form_closure
    u = [float(ctx.objective.value(lam)) for lam in found]
    assert u == sorted(u)
    sampled = solve(example1_case2(cube4, 'default', options={'descent_steps': 0}))
    described = solve(problem)
    assert described.status is Status.OK and 'boundary-descent' in described.message
    # measured: u 0.133 by descent against 0.212 by sampling and refinement
    assert described.quality.u < sampled.quality.u
    assert described.quality.lp_margin > ctx.tol.agreement_band


@pytest.fixture(scope='module')
def tetra():
    return load_object(ROOT / 'examples' / 'tetrahedron.off')


def test_descent_gives_up_on_example2_and_the_search_goes_on(tetra):
    problem = example2(tetra)
    ctx = prepare(problem)
    start = ctx.reference(ctx.start)
    iterates = descend(ctx, ctx.start, method_default.DESCENT_STEPS, first=start).iterates
    assert not closure_iterates(iterates)
    assert len(iterates) < method_default.DESCENT_STEPS  # the stall rule stopped it early
    result = solve(problem)
    assert result.status is Status.OK and 'that found none' in result.message
    assert reference_closure(ctx.rebuilt_wrenches(result.contacts[-1].lam)).form_closure


def test_screened_point_keeps_a_passing_step_and_bisects_a_failing_one(tetra):
    problem = example2(tetra)
    ctx = prepare(problem)
    target = SCREEN_BANDS * ctx.tol.agreement_band
    inside, _, _ = direction_seed(ctx)  # deep in the thin closure strip
    assert margin_reaches(ctx.wrenches.at(inside), target).reached
    assert screened_point(ctx, inside, inside, target) == (pytest.approx(inside), 1)
    point, screens = screened_point(ctx, inside, ctx.start, target)  # the start is outside
    assert screens == 1 + SCREEN_HALVINGS
    share = (point - inside) / (ctx.start - inside)
    assert share[0] == pytest.approx(share[1]) and share[0] > 0.0
    assert share[0] * 2 ** SCREEN_HALVINGS == pytest.approx(round(share[0] * 2 ** SCREEN_HALVINGS))
    beyond = inside + (share[0] + 0.5 ** SCREEN_HALVINGS) * (ctx.start - inside)
    assert margin_reaches(ctx.wrenches.at(point), target).reached
    assert not margin_reaches(ctx.wrenches.at(beyond), target).reached
    # from a point that fails too there is nothing to keep
    assert screened_point(ctx, ctx.start, 2 * ctx.start - inside, target) == (
        None, 1 + SCREEN_HALVINGS)


def test_screened_point_rejects_points_off_the_faces(tetra):
    """The affine wrenches go on past a face's edge; the margin there means nothing."""
    ctx = prepare(example2(tetra))
    target = SCREEN_BANDS * ctx.tol.agreement_band
    inside, _, _ = direction_seed(ctx)  # 0.02 above the face's edge lambda2 = 0
    far = inside + np.array([0.05, -0.1])
    assert not ctx.fingers.contains(far) and margin_reaches(ctx.wrenches.at(far), target).reached
    point, screens = screened_point(ctx, inside, far, target)
    assert screens == 1 + SCREEN_HALVINGS
    assert ctx.fingers.contains(point) and margin_reaches(ctx.wrenches.at(point), target).reached


def test_residual_stall_spares_the_lp_the_margin_rule_would_have_stopped_at(tetra):
    ctx = prepare(example2(tetra))
    start = ctx.reference(ctx.start)
    run = descend(ctx, ctx.start, method_default.DESCENT_STEPS, first=start)
    first, last = run.iterates  # the start, one step, then the screens ended it
    assert not last.closure and last.margin > first.margin and run.screens == 2
    # the step the screens judged: the LP there is no better, so the margin rule agrees
    _, alpha, dual = lp_margin_dual(ctx.wrenches.at(last.lam))
    J = ctx.objective.jacobian
    rho = PROXIMAL_FRACTION * np.linalg.norm(J, 2) ** 2
    spared = ctx.fingers.clip(linearized_step(
        ctx.objective, last.lam, last.margin, margin_gradient(ctx.wrenches.slopes, alpha, dual),
        TARGET_BANDS * ctx.tol.agreement_band, rho))
    assert lp_margin(ctx.wrenches.at(spared))[0] <= last.margin


def test_points_placed_by_the_screen_are_decided_by_the_reference_test(tetra):
    ctx = prepare(example2(tetra))
    start = ctx.reference(ctx.start)
    outside = Iterate(ctx.start, start.margin, float(ctx.objective.value(ctx.start)), False)
    seed, _, _ = direction_seed(ctx)
    run = descend(ctx, seed, method_default.DESCENT_STEPS, outside=outside)
    decided = [('reference', it.lam.tobytes()) in ctx.cache for it in run.iterates]
    assert decided == [False] + [True] * (len(run.iterates) - 1)  # the seed's LP is not
    for it in run.iterates[1:]:
        verdict = ctx.reference(it.lam)  # cached: the descent's own LP
        assert it.margin == verdict.margin and it.closure == verdict.form_closure


def test_descent_never_calls_a_rank_deficient_grasp_closure(cube4):
    """Two frictional contacts: the margin LP can be positive, the rank is 5 at most."""
    fixed_face = cube4.select_face({'normal': [1, 0, 0], 'point': [2, 0, 0]})
    free_face = cube4.select_face({'normal': [-1, 0, 0], 'point': [-2, 0, 0]})
    p = np.array([2.0, 0.0, 0.0])
    fixed = (Contact(p, fixed_face.inward_normal, fixed_face.index, fixed_face.lam(p),
                     fixed_face.axes[0]),)
    problem = Problem(cube4, fixed, (free_face,), 0.5, 8, 'default', 'com_projection', 0.2)
    ctx = prepare(problem)
    start = ctx.reference(ctx.start)
    assert start.rank < 6 and start.margin > ctx.tol.agreement_band
    iterates = descend(ctx, ctx.start, 4, first=start).iterates
    assert not closure_iterates(iterates) and not any(it.closure for it in iterates)


def test_descent_steps_option_zero_skips_the_descent(cube4):
    result = solve(example1_case2(cube4, 'default', options={'descent_steps': 0}))
    assert result.status is Status.OK and 'boundary-descent' not in result.message


def test_secant_point_interpolates_the_margin_and_stays_inside_the_segment():
    inside = Iterate(np.array([2.0, 0.0]), 6e-3, 0.5, True)
    outside = Iterate(np.array([0.0, 0.0]), -4e-3, 0.05, False)
    point = secant_point(inside, outside, 1e-3)  # margin 1e-3 at half of the drop: 0.5
    np.testing.assert_allclose(point, [1.0, 0.0])
    near = secant_point(inside, Iterate(outside.lam, -1e3, 0.05, False), 0.0)
    np.testing.assert_allclose(near, [2.0 - 2.0 * 0.05, 0.0])  # at least SECANT_LIMITS[0]
    lost = secant_point(inside, Iterate(outside.lam, np.nan, 0.05, False), 0.0)
    np.testing.assert_allclose(lost, [1.0, 0.0])  # no margin to interpolate: the middle


def test_sampling_still_runs_when_the_reference_rejects_the_descent(cube4, monkeypatch):
    """A descent 'closure' that the reference test rejects is not the end of the search."""
    def wrong(ctx, lam, steps, first=None, outside=None, seed_margin=None):
        # the start is not closure
        return Descent((Iterate(np.asarray(ctx.start, float), 1.0, 0.0, True),), 0)
    monkeypatch.setattr(method_default, 'descend', wrong)
    result = solve(example1_case2(cube4, 'default'))
    assert result.status is Status.OK and 'sampled joint placements' in result.message
    assert result.quality.u > 0.0  # not the start
