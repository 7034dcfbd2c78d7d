"""Specification of the batched form-closure test: same verdict and margin as the reference LP."""

import dataclasses
import doctest

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from formclosure_core.closure import batched as closure_batched
from formclosure_core.closure.batched import (batched_closure, batched_closure_stacks,
                                              reference_batched_closure, verify_certificates)
from formclosure_core.closure.lp import reference_closure, verify_certificate
from formclosure_core.closure.wrench import wrench_matrix
from formclosure_core.tolerances import DEFAULT_TOLERANCES as TOL

# Margins from HiGHS carry its default primal/dual feasibility tolerance (1e-7); the batched
# margins are compared with them at this tolerance, relative to max(1, |t*|).
MARGIN_AGREEMENT = 1e-6
# Analytic margins are known exactly; both LP paths stop at a relative gap of at most
# ``closure_batched.IPM_STOP`` (1e-8; the vertex path is exact up to rounding), so they must
# match to within this.
ANALYTIC_MARGIN = 1e-8
# The agreement suite must exercise both verdicts in quantity.
MIN_CLASS_COUNT = 300
# A small share of the random grasps may fail to converge (they are then not closure).
MAX_UNCONVERGED_SHARE = 0.005
# A vertex x_B = A_B^-1 b of an orthonormal-row A satisfies A x = b to rounding (times the
# basis's condition number, moderate on random grasps).
VERTEX_RESIDUAL = 1e-10

CUBE_OUTWARD = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
                        dtype=float)


def box_vertices():
    """Return the 8 vertices of the box [-1, 1] x [-0.6, 0.6] x [-0.4, 0.4]."""
    return np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-0.6, 0.6) for z in (-0.4, 0.4)])


def tetrahedron_vertices():
    """Return the 4 vertices of a regular tetrahedron centred at the origin."""
    return np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)


def random_polyhedron_vertices(rng):
    """Return the vertices of the convex hull of 14 random points (a random convex polyhedron)."""
    points = rng.normal(size=(14, 3)) * np.array([1.0, 0.8, 0.6])
    return points[ConvexHull(points).vertices]


SHAPES = {'box': lambda rng: box_vertices(),
          'tetrahedron': lambda rng: tetrahedron_vertices(),
          'polyhedron': random_polyhedron_vertices}


def random_grasps(rng, vertices, count, contacts, m, mu_range=(0.0, 1.0)):
    """
    Return (count, 6, contacts * m) wrench matrices of random grasps on conv(vertices).

    Each contact lies at a uniform point of a hull triangle picked with probability proportional
    to its area; inward normal = minus the facet's outward normal; mu uniform in ``mu_range``.
    """
    hull = ConvexHull(vertices)
    tri = vertices[hull.simplices]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    center = vertices.mean(axis=0)
    length = float(np.max(np.linalg.norm(vertices - center, axis=1)))
    out = []
    for _ in range(count):
        pick = rng.choice(len(tri), size=contacts, p=area / area.sum())
        u = rng.random((contacts, 2))
        u = np.where(u.sum(axis=1, keepdims=True) > 1.0, 1.0 - u, u)
        t = tri[pick]
        p = t[:, 0] + u[:, :1] * (t[:, 1] - t[:, 0]) + u[:, 1:] * (t[:, 2] - t[:, 0])
        mu = rng.uniform(*mu_range)
        out.append(wrench_matrix(p, -hull.equations[pick, :3], mu, m, center, length))
    return np.stack(out)


def cube_wrenches(points, faces, mu, m):
    """Return W for contacts at ``points`` on faces ``faces`` of the cube [-1, 1]^3 (L = 1)."""
    inward = -CUBE_OUTWARD[list(faces)]
    return wrench_matrix(np.asarray(points, dtype=float), inward, mu, m, np.zeros(3), 1.0)


def seven_contact_cube():
    """
    Return a frictionless 7-contact grasp of the cube [-1, 1]^3 and its null vector.

    Derived by hand (wrench (n, p x n)): with weights (1, 1, 2, 1, 1, 1, 1) the three force pairs
    cancel and each torque coordinate sums to 0.5 + 0.5 - 0.5 - 0.5 = 0. The seven wrenches have
    rank 6, so their null space is spanned by that positive vector: form-closure, and the only
    alpha with sum 1 is the weights / 8, so t* = min alpha = 1/8.
    """
    points = [[1, 0.5, 0.5], [1, 0.5, -0.5], [-1, 0, 0], [0.5, 1, 0.5], [-0.5, -1, -0.5],
              [0.5, 0.5, 1], [0.5, -0.5, -1]]
    faces = [0, 0, 1, 2, 3, 4, 5]
    return cube_wrenches(points, faces, 0.0, 1), np.array([1, 1, 2, 1, 1, 1, 1.0])


@pytest.fixture(scope='module')
def agreement_suite():
    """Return (W groups, batched verdicts, reference verdicts) on 2,160 random grasps."""
    rng = np.random.default_rng(20240607)
    groups = []
    for shape in SHAPES.values():
        vertices = shape(rng)
        for m in (4, 6, 8):
            for contacts in (3, 4, 5, 6):
                groups.append(random_grasps(rng, vertices, 60, contacts, m))
    fast = [batched_closure(W, TOL) for W in groups]
    slow = [reference_batched_closure(W, TOL) for W in groups]
    return groups, fast, slow


def test_batched_random_grasps_outside_band_agree_with_reference(agreement_suite):
    groups, fast, slow = agreement_suite
    closure = np.concatenate([v.form_closure for v in fast])
    reference = np.concatenate([v.form_closure for v in slow])
    margin = np.concatenate([v.margin for v in slow])
    outside = np.abs(margin) > TOL.agreement_band
    disagreements = np.count_nonzero((closure != reference) & outside)
    assert sum(len(W) for W in groups) >= 2000
    assert disagreements == 0
    assert np.count_nonzero(reference & outside) >= MIN_CLASS_COUNT
    assert np.count_nonzero(~reference & outside) >= MIN_CLASS_COUNT
    # Inside the band the batched test may only be more conservative than its own margin says.
    assert not np.any(closure & ~(np.concatenate([v.margin for v in fast]) > TOL.closure_margin))


def test_batched_random_grasps_margins_match_reference(agreement_suite):
    _, fast, slow = agreement_suite
    t_fast = np.concatenate([v.margin for v in fast])
    t_ref = np.concatenate([v.margin for v in slow])
    converged = np.concatenate([v.converged for v in fast] + [v.converged for v in slow])
    both = (converged[:len(t_ref)] & converged[len(t_ref):]
            & np.isfinite(t_ref) & np.isfinite(t_fast))
    assert np.count_nonzero(both) >= 0.9 * len(t_ref)
    error = np.abs(t_fast[both] - t_ref[both]) / np.maximum(1.0, np.abs(t_ref[both]))
    assert np.max(error) <= MARGIN_AGREEMENT
    # Infeasible LPs (-inf) are recognised by both.
    assert np.array_equal(np.isneginf(t_fast), np.isneginf(t_ref))


def test_batched_random_grasps_ranks_match_reference(agreement_suite):
    _, fast, slow = agreement_suite
    assert all(np.array_equal(f.rank, s.rank) for f, s in zip(fast, slow))


def test_batched_random_grasps_unconverged_are_few_and_not_closure(agreement_suite):
    _, fast, _ = agreement_suite
    unconverged = sum(v.n_unconverged for v in fast)
    assert unconverged <= MAX_UNCONVERGED_SHARE * sum(len(v) for v in fast)
    assert not any(np.any(v.form_closure & ~v.converged) for v in fast)


def test_batched_weights_are_the_verified_certificates(agreement_suite):
    """Where closure: W alpha = 0, sum 1, every weight at least the margin; nan if infeasible."""
    groups, fast, _ = agreement_suite
    assert sum(np.count_nonzero(v.form_closure) for v in fast) >= MIN_CLASS_COUNT
    assert sum(np.count_nonzero(np.isneginf(v.margin)) for v in fast) > 0
    for W, verdict in zip(groups, fast):
        assert verdict.weights.shape == (W.shape[0], W.shape[2])
        alpha, closure = verdict.weights, verdict.form_closure
        np.testing.assert_allclose(np.einsum('bdn,bn->bd', W[closure], alpha[closure]), 0.0,
                                   atol=1e-9)
        np.testing.assert_allclose(alpha[closure].sum(axis=1), 1.0, atol=1e-9)
        assert np.all(alpha[closure].min(axis=1)
                      >= verdict.margin[closure] - TOL.certificate_alpha_slack)
        assert np.all(np.isnan(alpha[np.isneginf(verdict.margin)]))


def test_padded_stacks_give_the_verdicts_of_one_call_per_stack(agreement_suite):
    # 36 shapes (3 to 6 contacts x 4, 6, 8 edges) padded by copies of their own columns into a
    # few calls: the same verdicts and ranks as one call per stack outside the band
    groups, fast, slow = agreement_suite
    padded = batched_closure_stacks(groups, TOL)
    assert len({W.shape[2] for W in groups}) > len({-(-W.shape[2] // 10) for W in groups})
    for verdict, plain, reference in zip(padded, fast, slow):
        outside = np.abs(reference.margin) > TOL.agreement_band
        np.testing.assert_array_equal(verdict.form_closure[outside], plain.form_closure[outside])
        np.testing.assert_array_equal(verdict.rank, plain.rank)
    assert sum(np.count_nonzero(v.form_closure) for v in padded) >= MIN_CLASS_COUNT


def test_padded_stacks_margins_bound_the_margin_and_weights_certify_the_own_columns(
        agreement_suite):
    # t' in [t* / 2, t*] (at most 2 copies of a column); the copies' weights summed are a
    # certificate of the unpadded W: W alpha = 0, sum 1, every weight at least t'
    groups, fast, _ = agreement_suite
    for W, verdict, plain in zip(groups, batched_closure_stacks(groups, TOL), fast):
        both = verdict.form_closure & plain.form_closure
        assert np.all(verdict.margin[both] <= plain.margin[both] + 1e-9)
        assert np.all(verdict.margin[both] >= plain.margin[both] / 2.0 - 1e-9)
        alpha = verdict.weights[verdict.form_closure]
        assert alpha.shape[1] == W.shape[2]
        np.testing.assert_allclose(np.einsum('bdn,bn->bd', W[verdict.form_closure], alpha), 0.0,
                                   atol=1e-9)
        np.testing.assert_allclose(alpha.sum(axis=1), 1.0, atol=1e-9)
        assert np.all(alpha.min(axis=1) >= verdict.margin[verdict.form_closure]
                      - TOL.certificate_alpha_slack)


def test_padded_stacks_of_six_columns_or_empty_are_left_as_they_are():
    rng = np.random.default_rng(5)
    stacks = [rng.normal(size=(4, 6, 6)), np.zeros((0, 6, 12)), rng.normal(size=(3, 6, 7))]
    verdicts = batched_closure_stacks(stacks, TOL)
    assert [len(v) for v in verdicts] == [4, 0, 3]
    assert not verdicts[0].form_closure.any()


def test_batched_seven_frictionless_cube_contacts_closure_with_known_margin():
    W, weights = seven_contact_cube()
    assert np.allclose(W @ weights, 0.0, atol=1e-15)  # the hand derivation, checked
    assert np.linalg.matrix_rank(W) == 6
    verdict = batched_closure(W[None], TOL)
    assert verdict.form_closure.tolist() == [True]
    assert verdict.margin[0] == pytest.approx(1.0 / 8.0, abs=ANALYTIC_MARGIN)
    assert verdict.rank.tolist() == [6] and verdict.converged.tolist() == [True]


@pytest.mark.parametrize('W, margin', [
    (np.hstack([np.eye(6), -np.ones((6, 1))]), 1.0 / 7.0),   # unique alpha = 1/7
    (np.hstack([np.eye(6), -np.eye(6)]), 1.0 / 12.0),        # uniform alpha maximizes min
])
def test_batched_simplex_and_cross_polytope_known_margins(W, margin):
    verdict = batched_closure(W[None], TOL)
    assert verdict.form_closure[0]
    assert verdict.margin[0] == pytest.approx(margin, abs=ANALYTIC_MARGIN)


def test_batched_infeasible_elements_among_feasible_ones_keep_exact_margins():
    # When the row sum 1^T is a combination of W's rows, W alpha = 0 forces sum(alpha) = 0: the
    # LP is infeasible (margin -inf), decided before it is solved. [I, e1] (null vector
    # e1 - e7) and [I, I] are such; their places in the batch are taken by stand-ins, and the
    # other elements' margins must come out exact.
    simplex = np.hstack([np.eye(6), -np.ones((6, 1))])                    # t* = 1/7
    cross = np.hstack([np.eye(6), -np.eye(6)])                            # t* = 1/12
    repeated = np.hstack([np.eye(6), np.eye(6)[:, :1]])
    W = np.stack([repeated, simplex, repeated, simplex])
    verdict = batched_closure(W, TOL)
    assert verdict.form_closure.tolist() == [False, True, False, True]
    assert np.isneginf(verdict.margin[[0, 2]]).all()
    assert verdict.margin[[1, 3]] == pytest.approx([1.0 / 7.0] * 2, abs=ANALYTIC_MARGIN)
    mixed = np.stack([cross, np.hstack([np.eye(6), np.eye(6)]), cross])
    verdict = batched_closure(mixed, TOL)
    assert verdict.form_closure.tolist() == [True, False, True]
    assert verdict.margin[[0, 2]] == pytest.approx([1.0 / 12.0] * 2, abs=ANALYTIC_MARGIN)
    assert np.isneginf(verdict.margin[1]) and verdict.converged.all()


def test_batched_two_antipodal_frictional_contacts_never_closure():
    W = np.stack([cube_wrenches([[1, y, z], [-1, y, z]], [0, 1], mu, 8)
                  for mu in (0.1, 0.5, 1.0, 3.0) for y, z in ((0, 0), (0.3, -0.2))])
    verdict = batched_closure(W, TOL)
    assert not np.any(verdict.form_closure)
    assert np.all(verdict.rank < 6)  # no torque about the line through the two contacts


def test_batched_six_frictionless_contacts_never_closure():
    rng = np.random.default_rng(6)
    W = np.concatenate([random_grasps(rng, shape(rng), 40, 6, 1, (0.0, 0.0))
                        for shape in SHAPES.values()])
    verdict = batched_closure(W, TOL)
    assert not np.any(verdict.form_closure)
    # Six columns of rank 6 leave no alpha with sum 1 and W alpha = 0: the LP is infeasible.
    assert np.all(np.isneginf(verdict.margin[verdict.rank == 6]))


def test_batched_contacts_on_a_single_face_never_closure():
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-0.9, 0.9, (5, 2)), np.ones(5)])
    W = np.stack([cube_wrenches(points, [4] * 5, mu, 8) for mu in (0.0, 0.5, 1.0, 2.0)])
    verdict = batched_closure(W, TOL)
    assert not np.any(verdict.form_closure)
    assert np.all(verdict.margin < -TOL.agreement_band)  # every force pushes along -z


def test_batched_origin_exactly_on_a_facet_not_closure():
    # All columns have x6 >= 0 and the origin is on the facet x6 = 0: t* = 0 exactly.
    W = np.hstack([np.eye(6)[:, :5], -np.eye(6)[:, :5], np.eye(6)[:, 5:]])
    verdict = batched_closure(W[None], TOL)
    assert not verdict.form_closure[0]
    assert verdict.rank[0] == 6
    assert abs(verdict.margin[0]) <= ANALYTIC_MARGIN


def test_batched_empty_batch_returns_empty_arrays():
    verdict = batched_closure(np.zeros((0, 6, 32)), TOL)
    assert len(verdict) == 0 and verdict.n_unconverged == 0
    for field in (verdict.form_closure, verdict.margin, verdict.rank, verdict.converged):
        assert field.shape == (0,)


def test_batched_single_grasp_matches_reference():
    W, _ = seven_contact_cube()
    W = W + 0.05 * np.random.default_rng(3).normal(size=W.shape)
    fast, slow = batched_closure(W[None], TOL), reference_closure(W, TOL)
    assert fast.form_closure[0] == slow.form_closure
    assert fast.margin[0] == pytest.approx(slow.margin, abs=MARGIN_AGREEMENT)


@pytest.mark.parametrize('columns', [0, 1, 3, 6])
def test_batched_fewer_than_seven_columns_not_closure(columns):
    rng = np.random.default_rng(columns)
    W = rng.normal(size=(5, 6, columns))
    verdict = batched_closure(W, TOL)
    assert not np.any(verdict.form_closure)
    assert np.all(verdict.rank <= columns)
    assert np.array_equal(verdict.rank, reference_batched_closure(W, TOL).rank)


def test_batched_duplicate_columns_keep_verdict_and_agree_with_reference():
    rng = np.random.default_rng(11)
    W = random_grasps(rng, box_vertices(), 120, 4, 4)
    doubled = np.repeat(W, 2, axis=2)
    fast, slow = batched_closure(doubled, TOL), reference_batched_closure(doubled, TOL)
    outside = np.abs(slow.margin) > TOL.agreement_band
    assert np.array_equal(fast.form_closure[outside], slow.form_closure[outside])
    original = batched_closure(W, TOL)
    clear = np.abs(original.margin) > TOL.agreement_band
    assert np.array_equal(fast.form_closure[clear], original.form_closure[clear])


@pytest.mark.parametrize('contacts', [7, 9, 12])
def test_batched_frictionless_grasps_agree_with_reference(contacts):
    rng = np.random.default_rng(contacts)
    W = random_grasps(rng, box_vertices(), 60, contacts, 3, (0.0, 0.0))
    fast, slow = batched_closure(W, TOL), reference_batched_closure(W, TOL)
    outside = np.abs(slow.margin) > TOL.agreement_band
    assert np.array_equal(fast.form_closure[outside], slow.form_closure[outside])
    assert np.array_equal(fast.rank, slow.rank)


def test_batched_input_not_modified_and_read_only_accepted():
    rng = np.random.default_rng(13)
    W = random_grasps(rng, box_vertices(), 30, 4, 8)
    copy = W.copy()
    W.setflags(write=False)
    batched_closure(W, TOL)
    assert np.array_equal(W, copy)


@pytest.mark.parametrize('bad', [np.zeros((6, 8)), np.zeros((2, 5, 8)),
                                 np.full((1, 6, 8), np.nan), np.full((1, 6, 8), np.inf)])
def test_batched_malformed_input_raises_value_error(bad):
    with pytest.raises(ValueError, match='finite'):
        batched_closure(bad, TOL)


def decline_all(A, b):
    """Stand in for the vertex path (batch axis last): accept nothing, so the IPM takes all."""
    return np.full(A.shape[1:], np.nan), np.zeros(A.shape[-1], dtype=bool)


def standard_form(W, full_rank_only=False):
    """Return (A (F, k, N), b (F, k), removed (F, k)) of W's feasible LPs, batch axis first."""
    _, rows, removed = closure_batched._row_space(W, TOL)
    r, ones_out = closure_batched._ones_outside(rows)
    keep = closure_batched._feasible(ones_out, TOL)
    if full_rank_only:
        keep &= ~removed.any(axis=1)
    A, b = closure_batched._standard_form(rows[..., keep], r[:, keep], ones_out[:, keep])
    return np.moveaxis(A, -1, 0), b.T, removed[keep]


def test_batched_iteration_limit_reached_not_closure_and_counted(monkeypatch):
    monkeypatch.setattr(closure_batched, '_vertex_lps', decline_all)
    monkeypatch.setattr(closure_batched, 'IPM_MAX_ITERATIONS', 1)
    W = np.stack([np.hstack([np.eye(6), -np.ones((6, 1))]), seven_contact_cube()[0]])
    verdict = batched_closure(W, TOL)
    assert not np.any(verdict.form_closure)
    assert verdict.n_unconverged == 2
    assert np.all(np.isnan(verdict.margin))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_batched_column_permutation_and_rotation_keep_margin(seed):
    rng = np.random.default_rng(seed)
    W = random_grasps(rng, box_vertices(), 8, 4, 6, (0.2, 1.0))
    rotation = Rotation.random(random_state=rng).as_matrix()
    spin = np.kron(np.eye(2), rotation)  # rotates force and torque alike
    moved = np.einsum('ij,bjn->bin', spin, W)[:, :, rng.permutation(W.shape[2])]
    before, after = batched_closure(W, TOL), batched_closure(moved, TOL)
    ok = before.converged & after.converged & np.isfinite(before.margin)
    assert np.allclose(before.margin[ok], after.margin[ok], atol=MARGIN_AGREEMENT)
    clear = np.abs(before.margin) > TOL.agreement_band
    assert np.array_equal(before.form_closure[clear], after.form_closure[clear])


@pytest.mark.parametrize('contacts, m, mu, squeeze', [
    (4, 8, (0.0, 1.0), 1.0), (2, 8, (0.2, 1.0), 1.0),      # rank 6; rank 5 (line contact)
    (5, 3, (0.0, 0.0), 1.0), (3, 4, (0.0, 0.0), 1.0),      # frictionless: duplicate columns
    (4, 8, (0.2, 1.0), 1e-4), (4, 8, (0.2, 1.0), 1e-8),    # ill-conditioned: 2 passes; SVD
])
def test_row_space_fast_path_matches_svd_including_rank_deficient(contacts, m, mu, squeeze):
    rng = np.random.default_rng(14)
    W = random_grasps(rng, box_vertices(), 50, contacts, m, mu)
    W[:, 5] *= squeeze
    rank, rows, _ = closure_batched._row_space(W, TOL)
    rank_svd, rows_svd, _ = closure_batched._row_space_svd(W, TOL)
    assert np.array_equal(rank, rank_svd)
    projector = np.einsum('knb,kmb->bnm', rows, rows)     # the fast path is batch-last
    projector_svd = np.einsum('bkn,bkm->bnm', rows_svd, rows_svd)
    assert np.allclose(projector, projector_svd, atol=1e-9)


def test_standard_form_orthonormal_rows_and_same_constraints():
    rng = np.random.default_rng(16)
    W = random_grasps(rng, random_polyhedron_vertices(rng), 40, 4, 8)
    _, rows, removed = closure_batched._row_space(W, TOL)
    r, ones_out = closure_batched._ones_outside(rows)
    rows, r, ones_out = np.moveaxis(rows, -1, 0), r.T, ones_out.T    # batch axis first, as W
    A, b = closure_batched._standard_form(np.moveaxis(rows.copy(), 0, -1), r.T, ones_out.T)
    A, b = np.moveaxis(A, -1, 0), b.T
    gram = np.einsum('bin,bjn->bij', A, A)
    assert np.allclose(gram, np.eye(6)[None] * ~removed[:, None, :], atol=1e-10)
    # Same solution set as (R - r 1^T / N) s = -r / N: the same row space, and a common point,
    # s0 = q / |q|^2 (R s0 = 0 since q is outside the row space, and 1^T s0 = 1).
    centred = rows - r[..., None] / W.shape[2]
    assert np.allclose(np.einsum('bin,bjn,bjm->bim', centred, A, A), centred, atol=1e-9)
    s0 = ones_out / np.sum(ones_out * ones_out, axis=1, keepdims=True)
    assert np.allclose(np.einsum('bkn,bn->bk', centred, s0), -r / W.shape[2], atol=1e-12)
    assert np.allclose(np.einsum('bkn,bn->bk', A, s0), b, atol=1e-9)


def test_solve_standard_lps_matches_highs_objective():
    rng = np.random.default_rng(17)
    W = random_grasps(rng, box_vertices(), 30, 4, 6, (0.2, 1.0))
    A, b, removed = standard_form(W)
    x, converged, iterations = closure_batched.solve_standard_lps(A, b, removed)
    assert converged.all() and iterations.max() <= closure_batched.IPM_MAX_ITERATIONS
    for Ai, bi, xi in zip(A, b, x):
        res = linprog(np.ones(Ai.shape[1]), A_eq=Ai, b_eq=bi, bounds=(0, None), method='highs')
        assert res.status == 0
        assert xi.sum() == pytest.approx(res.fun, rel=MARGIN_AGREEMENT, abs=MARGIN_AGREEMENT)
        assert np.all(xi >= 0.0)


def test_solve_vertex_lps_matches_highs_objective_and_vertex_form():
    rng = np.random.default_rng(18)
    W = np.concatenate([random_grasps(rng, box_vertices(), 30, 4, 6, (0.2, 1.0)),
                        random_grasps(rng, random_polyhedron_vertices(rng), 30, 6, 4)])
    A, b, _ = standard_form(W, full_rank_only=True)
    x, accepted = closure_batched.solve_vertex_lps(A, b)
    assert len(A) >= 50 and accepted.all()
    for Ai, bi, xi in zip(A, b, x):
        res = linprog(np.ones(Ai.shape[1]), A_eq=Ai, b_eq=bi, bounds=(0, None), method='highs')
        assert res.status == 0
        assert xi.sum() == pytest.approx(res.fun, rel=MARGIN_AGREEMENT, abs=MARGIN_AGREEMENT)
        assert np.all(xi >= 0.0) and np.count_nonzero(xi) <= Ai.shape[0]   # a vertex
        assert np.abs(Ai @ xi - bi).max() <= VERTEX_RESIDUAL


def test_solve_vertex_lps_agrees_with_interior_point():
    rng = np.random.default_rng(19)
    W = random_grasps(rng, random_polyhedron_vertices(rng), 200, 4, 8)
    A, b, removed = standard_form(W, full_rank_only=True)
    x, accepted = closure_batched.solve_vertex_lps(A, b)
    x_ipm, converged, _ = closure_batched.solve_standard_lps(A, b, removed)
    both = accepted & converged
    assert both.sum() >= 0.99 * len(A)
    # The IPM stops at a relative gap of IPM_STOP; the vertex is exact up to rounding.
    gap = np.abs(x[both].sum(axis=1) - x_ipm[both].sum(axis=1))
    assert np.all(gap <= 10.0 * closure_batched.IPM_STOP * (1.0 + x_ipm[both].sum(axis=1)))


def test_batched_pivot_limit_hands_elements_to_ipm_with_same_verdicts(monkeypatch):
    rng = np.random.default_rng(20)
    W = random_grasps(rng, box_vertices(), 150, 4, 8)
    before = batched_closure(W, TOL)
    monkeypatch.setattr(closure_batched, 'SIMPLEX_MAX_PIVOTS', 0)   # crash vertex or IPM
    calls = []
    ipm = closure_batched.solve_standard_lps
    monkeypatch.setattr(closure_batched, 'solve_standard_lps',
                        lambda A, b, removed: calls.append(len(A)) or ipm(A, b, removed))
    after = batched_closure(W, TOL)
    assert sum(calls) >= 30    # elements that needed pivots went to the IPM
    assert np.array_equal(before.form_closure, after.form_closure)
    assert np.allclose(before.margin, after.margin, atol=MARGIN_AGREEMENT, rtol=0.0)


def test_batched_no_bounding_row_hands_elements_to_ipm(monkeypatch):
    # With an absurd pivot threshold no row bounds a crash step or a pivot: every element is
    # declined by the vertex path (crash failed, pivots stuck) and solved by the IPM instead.
    rng = np.random.default_rng(21)
    W = random_grasps(rng, box_vertices(), 60, 4, 6)
    before = batched_closure(W, TOL)
    monkeypatch.setattr(closure_batched, 'SIMPLEX_PIVOT', 1e3)
    A, b, _ = standard_form(W)
    A, b = np.ascontiguousarray(np.moveaxis(A, 0, -1)), np.ascontiguousarray(b.T)
    assert not np.any(closure_batched._vertex_lps(A, b)[1])
    after = batched_closure(W, TOL)
    assert np.array_equal(before.form_closure, after.form_closure)
    assert np.allclose(before.margin, after.margin, atol=MARGIN_AGREEMENT, rtol=0.0)


def test_batched_chunks_give_the_same_verdicts(monkeypatch):
    rng = np.random.default_rng(22)
    W = random_grasps(rng, random_polyhedron_vertices(rng), 50, 4, 8)
    whole = batched_closure(W, TOL)
    monkeypatch.setattr(closure_batched, 'BATCH_CHUNK', 7)
    chunked = batched_closure(W, TOL)
    assert np.array_equal(whole.form_closure, chunked.form_closure)
    assert np.array_equal(whole.rank, chunked.rank)
    assert np.allclose(whole.margin, chunked.margin, atol=1e-12, rtol=0.0)


def test_verify_certificates_matches_plain_check():
    rng = np.random.default_rng(15)
    W = random_grasps(rng, box_vertices(), 40, 5, 4, (0.5, 1.0))
    verdicts = [reference_closure(w, TOL) for w in W]
    closure = [i for i, v in enumerate(verdicts) if v.form_closure]
    assert len(closure) >= 10
    alpha = np.stack([verdicts[i].alpha for i in closure])
    margin = np.array([verdicts[i].margin for i in closure])
    cases = [(alpha, margin), (alpha + 1e-3, margin), (alpha, np.full_like(margin, 1e-9)),
             (alpha[::-1], margin), (alpha * (1.0 + 5e-7), margin), (alpha, margin + 5e-10)]
    # Both checks read the same Tolerances fields: tightening any one changes both alike.
    variants = [TOL] + [dataclasses.replace(TOL, **{field: value}) for field, value in (
        ('certificate_alpha_slack', 1e-10), ('certificate_sum', 1e-7),
        ('certificate_residual', 1e-16), ('closure_margin', 0.02))]
    for tol in variants:
        for a, t in cases:
            fast = verify_certificates(W[closure], a, t, tol)
            plain = [verify_certificate(w, ai, ti, tol) for w, ai, ti in zip(W[closure], a, t)]
            assert fast.tolist() == plain
    assert verify_certificates(W[closure], alpha, margin, TOL).all()


def test_batched_docstring_examples_run():
    result = doctest.testmod(closure_batched)
    assert result.attempted > 0 and result.failed == 0


def test_centred_form_same_lp_as_plain_form_and_unsure_where_infeasible():
    # The fast path's A, b span the same constraint set as the plain path's (equal projectors
    # A^T A and equal A^T b: the same affine set {A s = b}), and it declines exactly the elements
    # whose certainty it cannot prove: here the infeasible ones among random grasps (columns
    # that are all unit vectors: y = 1 gives y^T W = 1^T, so sum(alpha) = 0 where W alpha = 0).
    rng = np.random.default_rng(23)
    W = random_grasps(rng, random_polyhedron_vertices(rng), 60, 4, 8)
    cycle = np.eye(6)[:, np.arange(W.shape[2]) % 6]
    W = np.concatenate([W, np.stack([cycle, 2.0 * cycle[:, ::-1]])])
    A, b, sure = closure_batched._centred_form(W, TOL)
    rank, feasible, removed, A_plain, b_plain = closure_batched._plain_form(W, TOL)
    assert not sure[-2:].any() and not feasible[-2:].any()
    # where sure, the plain path agrees: rank 6, feasible, no row removed; most are sure
    assert np.all(feasible[sure] & (rank[sure] == 6) & ~removed[sure].any(axis=1))
    assert np.count_nonzero(sure) >= 0.8 * len(W)
    assert np.count_nonzero(sure) == np.count_nonzero(feasible & (rank == 6))
    A, b, A_plain, b_plain = A[..., sure], b[:, sure], A_plain[..., sure], b_plain[:, sure]
    assert np.allclose(np.einsum('knb,kmb->bnm', A, A), np.einsum('knb,kmb->bnm', A_plain, A_plain),
                       atol=1e-10)
    assert np.allclose(np.einsum('knb,kb->bn', A, b), np.einsum('knb,kb->bn', A_plain, b_plain),
                       atol=1e-10)
    assert np.allclose(np.einsum('knb,mnb->bkm', A, A), np.eye(6)[None], atol=1e-10)
    assert np.allclose(A.sum(axis=1), 0.0, atol=1e-12)


def test_centred_form_ill_conditioned_takes_second_pass_or_declines(monkeypatch):
    # Squeezed torques make the centred wrenches ill-conditioned: a second Cholesky QR pass
    # restores orthonormal rows, or certainty is declined; the verdicts are the plain path's.
    rng = np.random.default_rng(24)
    W = random_grasps(rng, box_vertices(), 40, 4, 8, (0.2, 1.0))
    W[:, 3:] *= 1e-3
    A, b, sure = closure_batched._centred_form(W, TOL)
    assert sure.any()
    gram = np.einsum('knb,mnb->bkm', A[..., sure], A[..., sure])
    assert np.allclose(gram, np.eye(6)[None], atol=1e-10)
    fast = batched_closure(W, TOL)
    monkeypatch.setattr(closure_batched, '_centred_form',
                        lambda W, tol: (None, None, np.zeros(W.shape[0], dtype=bool)))
    monkeypatch.setattr(closure_batched, '_lp_form', closure_batched._plain_form)
    plain = batched_closure(W, TOL)
    assert np.array_equal(fast.form_closure, plain.form_closure)
    assert np.array_equal(fast.rank, plain.rank)
    assert np.allclose(fast.margin, plain.margin, atol=1e-9, rtol=0.0)


@pytest.mark.parametrize('batch', [3, 40, 300])
def test_inverse_cholesky_routes_agree_including_replaced_pivots(batch):
    # LAPACK's route (small batches) and the column loop give the same inverse factor and flag
    # the same numerically singular matrices (pivot replaced), which the LAPACK route hands on.
    rng = np.random.default_rng(25)
    X = rng.normal(size=(batch, 6, 9))
    X[::3, 5] = X[::3, 4]                      # every third Gram matrix singular
    M = np.matmul(X, np.swapaxes(X, 1, 2))
    inv, replaced = closure_batched._inverse_cholesky(M)
    inv_loop, replaced_loop = closure_batched._inverse_cholesky_by_columns(M)
    assert np.array_equal(replaced, replaced_loop)
    assert np.array_equal(replaced, np.arange(batch) % 3 == 0)
    ok = ~replaced
    assert np.allclose(inv[..., ok], inv_loop[..., ok], rtol=1e-9, atol=1e-12)
    L = np.linalg.inv(np.moveaxis(inv[..., ok], -1, 0))
    assert np.allclose(L @ np.swapaxes(L, 1, 2), M[ok], rtol=1e-9, atol=1e-9)
    L_lapack = np.linalg.cholesky(M[ok][:2])
    assert np.allclose(np.moveaxis(inv[..., ok][..., :2], -1, 0) @ L_lapack, np.eye(6), atol=1e-9)
