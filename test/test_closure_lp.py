"""Specification of the reference form-closure test (HiGHS LP margin, rank 6, certificate)."""

import dataclasses
import threading

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from formclosure_core.closure import lp as closure_lp
from formclosure_core.closure.lp import reference_closure, verify_certificate, wrench_rank
from formclosure_core.closure.wrench import wrench_matrix
from formclosure_core.tolerances import DEFAULT_TOLERANCES as TOL

CUBE_NORMALS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
                        dtype=float)  # outward, cube [-1, 1]^3
L_CUBE = np.sqrt(3.0)


def cube_grasp(points, faces, mu, m):
    """Return W for contacts at ``points`` on the cube faces ``faces`` (outward normal index)."""
    normals = CUBE_NORMALS[list(faces)]
    return wrench_matrix(np.asarray(points, float), -normals, mu, m, np.zeros(3), L_CUBE)


def random_cube_grasp(rng, k, mu, m):
    """Return (positions, outward normals) of k random contacts on the cube's faces."""
    faces = rng.integers(0, 6, k)
    points = rng.uniform(-0.9, 0.9, (k, 3))
    for i, f in enumerate(faces):
        axis = int(np.argmax(np.abs(CUBE_NORMALS[f])))
        points[i, axis] = CUBE_NORMALS[f, axis]
    return points, CUBE_NORMALS[faces]


def qhull_strictly_inside(W):
    """Independent check: the origin is strictly inside the hull of the columns (Qhull)."""
    try:
        hull = ConvexHull(W.T)
    except QhullError:
        return False
    return bool(np.all(hull.equations[:, -1] < -1e-9))


def test_reference_two_antipodal_frictional_contacts_not_closure():
    for mu in (0.1, 0.5, 1.0, 3.0):
        W = cube_grasp([[1, 0, 0], [-1, 0, 0]], [0, 1], mu, 8)
        verdict = reference_closure(W)
        assert not verdict.form_closure
        assert verdict.rank < 6  # no torque about the contact line


def test_reference_three_frictional_contacts_on_cube_closure():
    W = cube_grasp([[0.0, 0.6, 1.0], [-0.4, -0.5, 1.0], [-0.2, 0.1, -1.0]], [4, 4, 5], 0.5, 8)
    verdict = reference_closure(W)
    assert verdict.form_closure and verdict.rank == 6
    assert qhull_strictly_inside(W)


def test_reference_four_frictional_contacts_on_cube_closure():
    # the paper's Example 1, Case I, read with the cube [0, 4]^3 moved to [-1, 1]^3
    # (see test_synthesis)
    W = cube_grasp([[0.0, 0.2, 1.0], [0.3, 1.0, 0.0], [0.0, -0.3, -1.0], [0.0, -1.0, 0.0]],
                   [4, 2, 5, 3], 0.3, 8)
    verdict = reference_closure(W)
    assert verdict.form_closure
    assert qhull_strictly_inside(W)


def test_reference_six_frictionless_contacts_never_closure():
    rng = np.random.default_rng(6)
    for _ in range(200):
        points, normals = random_cube_grasp(rng, 6, 0.0, 3)
        W = wrench_matrix(points, -normals, 0.0, 3, np.zeros(3), L_CUBE)
        assert not reference_closure(W).form_closure  # 6 distinct wrenches cannot span R^6


def test_reference_seven_frictionless_contacts_on_cube_closure():
    points = [[0.1, 1.0, 0.0], [-0.2, 0.8, 1.0], [0.6, 0.3, -1.0], [-0.3, -1.0, -0.1],
              [0.4, -1.0, -0.4], [-1.0, -0.5, 0.5], [1.0, -0.3, -0.4]]
    W = cube_grasp(points, [2, 4, 5, 3, 3, 1, 0], 0.0, 3)
    verdict = reference_closure(W)
    assert verdict.form_closure
    assert qhull_strictly_inside(W[:, ::3])  # the 7 distinct wrenches


def test_reference_contacts_on_single_face_never_closure():
    rng = np.random.default_rng(7)
    for _ in range(50):
        points = rng.uniform(-0.9, 0.9, (5, 3))
        points[:, 2] = 1.0
        W = wrench_matrix(points, np.tile([0, 0, -1.0], (5, 1)), 1.0, 8, np.zeros(3), L_CUBE)
        assert not reference_closure(W).form_closure  # every force has f_z < 0


def test_reference_boundary_grasp_not_closure():
    # Two antipodal contacts on the x axis plus contacts whose torques about the x axis all
    # have the same sign: the origin lies on the boundary of the hull (margin 0).
    points = [[1, 0, 0], [-1, 0, 0], [0.0, 1.0, 0.5], [0.0, -1.0, -0.5]]
    W = cube_grasp(points, [0, 1, 2, 3], 0.0, 3)
    verdict = reference_closure(W)
    assert not verdict.form_closure
    assert verdict.margin <= TOL.closure_margin


def test_reference_closure_certificate_verified():
    W = cube_grasp([[0.0, 0.6, 1.0], [-0.4, -0.5, 1.0], [-0.2, 0.1, -1.0]], [4, 4, 5], 0.5, 8)
    verdict = reference_closure(W)
    alpha = verdict.alpha
    assert np.all(alpha > 0) and np.isclose(alpha.sum(), 1.0)
    np.testing.assert_allclose(W @ alpha, 0.0, atol=1e-9)
    assert wrench_rank(W) == 6
    assert verify_certificate(W, alpha, verdict.margin)
    assert not verify_certificate(W, alpha + 0.1, verdict.margin)  # W alpha != 0 now


@pytest.mark.parametrize('field, value, change', [
    # W = [I, -1]: alpha = 1/7 each is the exact certificate of margin 1/7 (analytic).
    ('certificate_alpha_slack', 1e-10, lambda a, t: (a, t + 5e-10)),   # margin over-claimed
    ('certificate_sum', 1e-7, lambda a, t: (a * (1.0 + 5e-7), t)),      # sum(alpha) = 1 + 5e-7
    ('certificate_residual', 1e-8, lambda a, t: (a + 1e-8 * np.eye(7)[0], t)),  # |W a| = 1e-8
])
def test_verify_certificate_each_condition_reads_its_tolerance_field(field, value, change):
    W = np.hstack([np.eye(6), -np.ones((6, 1))])
    alpha, margin = change(np.full(7, 1.0 / 7.0), 1.0 / 7.0)
    assert verify_certificate(W, alpha, margin, TOL)
    assert not verify_certificate(W, alpha, margin, dataclasses.replace(TOL, **{field: value}))
    assert verify_certificate(W, alpha, margin, dataclasses.replace(TOL, closure_margin=0.1))
    assert not verify_certificate(W, alpha, margin, dataclasses.replace(TOL, closure_margin=0.2))


def test_reference_not_closure_has_separating_direction():
    # Farkas: without closure some c != 0 has c . w <= 0 for every column.
    from scipy.optimize import linprog
    rng = np.random.default_rng(8)
    checked = 0
    for _ in range(60):
        points, normals = random_cube_grasp(rng, 3, 0.3, 4)
        W = wrench_matrix(points, -normals, 0.3, 4, np.zeros(3), L_CUBE)
        if reference_closure(W).form_closure:
            continue
        # find c in [-1, 1]^6 with W^T c <= 0 maximizing sum(-W^T c) + a nonzero component
        res = linprog(-np.ones(W.shape[1]) @ -W.T, A_ub=W.T, b_ub=np.zeros(W.shape[1]),
                      bounds=[(-1, 1)] * 6, method='highs')
        assert res.status == 0
        c = res.x
        if np.linalg.norm(c) < 1e-9:  # LP may pick c = 0 when only W^T c = 0 works
            _, _, vt = np.linalg.svd(W.T)
            c = vt[-1]
        assert np.all(W.T @ c <= 1e-9) and np.linalg.norm(c) > 1e-9
        checked += 1
    assert checked > 20


def test_reference_rejects_bad_shapes_and_nan():
    with pytest.raises(ValueError):
        reference_closure(np.zeros((5, 10)))
    W = np.hstack([np.eye(6), -np.ones((6, 1))])
    W[0, 0] = np.nan
    with pytest.raises(ValueError):
        reference_closure(W)


def test_reference_empty_and_tiny_inputs_not_closure():
    assert not reference_closure(np.zeros((6, 0))).form_closure
    assert not reference_closure(np.zeros((6, 7))).form_closure
    assert not reference_closure(np.eye(6)).form_closure


def test_reference_does_not_modify_input():
    W = cube_grasp([[0.0, 0.6, 1.0], [-0.4, -0.5, 1.0], [-0.2, 0.1, -1.0]], [4, 4, 5], 0.5, 8)
    before = W.copy()
    reference_closure(W)
    np.testing.assert_array_equal(W, before)


grasp_params = st.tuples(st.integers(0, 2**31 - 1), st.integers(2, 6),
                         st.floats(0.0, 1.0), st.sampled_from([4, 6, 8]))


def _grasp(seed, k, mu, m):
    rng = np.random.default_rng(seed)
    points, normals = random_cube_grasp(rng, k, mu, m)
    return rng, points, normals


def _outside_band(verdict):
    return abs(verdict.margin) > TOL.agreement_band if np.isfinite(verdict.margin) else True


def _well_conditioned(verdict):
    # Margins far below zero (|t*| >> 1/N) come from nearly singular [W; 1] (e.g. mu ~ 1e-8):
    # their value is ill-conditioned and only says "far from closure"; compare the rest.
    return np.isfinite(verdict.margin) and abs(verdict.margin) <= 1.0


@settings(max_examples=60, deadline=None)
@given(grasp_params)
def test_reference_verdict_invariant_under_rigid_motion(params):
    seed, k, mu, m = params
    rng, points, normals = _grasp(seed, k, mu, m)
    tangents = np.cross(normals, [0.3, 0.5, 0.8])
    W = wrench_matrix(points, -normals, mu, m, np.zeros(3), L_CUBE, first_tangents=tangents)
    rot = Rotation.random(random_state=seed % 1000).as_matrix()
    shift = rng.uniform(-5, 5, 3)
    W2 = wrench_matrix(points @ rot.T + shift, -normals @ rot.T, mu, m, shift, L_CUBE,
                       first_tangents=tangents @ rot.T)
    v1, v2 = reference_closure(W), reference_closure(W2)
    if _outside_band(v1):
        assert v1.form_closure == v2.form_closure
    if _well_conditioned(v1):
        assert v2.margin == pytest.approx(v1.margin, rel=1e-6, abs=1e-7)


@settings(max_examples=60, deadline=None)
@given(grasp_params, st.floats(0.01, 100.0))
def test_reference_verdict_invariant_under_permutation_and_scaling(params, scale):
    seed, k, mu, m = params
    rng, points, normals = _grasp(seed, k, mu, m)
    v1 = reference_closure(wrench_matrix(points, -normals, mu, m, np.zeros(3), L_CUBE))
    order = rng.permutation(k)
    v2 = reference_closure(wrench_matrix(points[order] * scale, -normals[order], mu, m,
                                         np.zeros(3), L_CUBE * scale))
    assert v1.form_closure == v2.form_closure or not _outside_band(v1)
    if _well_conditioned(v1):
        assert v2.margin == pytest.approx(v1.margin, rel=1e-6, abs=1e-7)


@settings(max_examples=60, deadline=None)
@given(grasp_params)
def test_reference_adding_contact_never_destroys_closure(params):
    seed, k, mu, m = params
    rng, points, normals = _grasp(seed, k, mu, m)
    v1 = reference_closure(wrench_matrix(points, -normals, mu, m, np.zeros(3), L_CUBE))
    extra_p, extra_n = random_cube_grasp(rng, 1, mu, m)
    v2 = reference_closure(wrench_matrix(np.vstack([points, extra_p]),
                                         -np.vstack([normals, extra_n]), mu, m, np.zeros(3),
                                         L_CUBE))
    if v1.form_closure and _outside_band(v1):
        assert v2.form_closure


@settings(max_examples=60, deadline=None)
@given(grasp_params, st.floats(0.0, 1.0))
def test_reference_raising_mu_or_doubling_edges_never_destroys_closure(params, extra_mu):
    seed, k, mu, m = params
    _, points, normals = _grasp(seed, k, mu, m)
    v1 = reference_closure(wrench_matrix(points, -normals, mu, m, np.zeros(3), L_CUBE))
    if not (v1.form_closure and _outside_band(v1)):
        return
    higher_mu = wrench_matrix(points, -normals, mu + extra_mu, m, np.zeros(3), L_CUBE)
    finer = wrench_matrix(points, -normals, mu, 2 * m, np.zeros(3), L_CUBE)  # closer to the cone
    assert reference_closure(higher_mu).form_closure
    assert reference_closure(finer).form_closure


def _margin_cases(rng, count):
    """Random wrench matrices: centred (often closure), shifted (often not), low rank, tiny."""
    for i in range(count):
        n = int(rng.integers(7, 40))
        W = rng.normal(size=(6, n))
        if i % 3 == 0:
            W += rng.normal(size=(6, 1)) * rng.uniform(0.0, 3.0)
        if i % 5 == 0:
            W[5] = W[4]  # rank 5
        yield W * 10.0 ** rng.uniform(-3, 3)


def test_highspy_and_linprog_front_ends_solve_the_same_lp():
    rng = np.random.default_rng(11)
    signs = set()
    for W in _margin_cases(rng, 300):
        fast, alpha_fast = closure_lp.lp_margin_highspy(W)
        slow, alpha_slow = closure_lp.lp_margin_linprog(W)
        assert fast == pytest.approx(slow, rel=1e-9, abs=1e-12)
        assert alpha_fast.sum() == pytest.approx(1.0)
        assert np.min(alpha_fast) == pytest.approx(fast, rel=1e-9, abs=1e-12)
        signs.add(bool(fast > 0))
    assert signs == {True, False}  # both closure and non-closure cases were compared


@pytest.mark.parametrize('columns', [500, 2256])
def test_highspy_and_linprog_agree_on_lifted_sizes(columns):
    # the proofs' lifted LPs have 1,100-4,900 columns: the array passModel carries them whole
    rng = np.random.default_rng(columns)
    for closure in (True, False):
        W = rng.normal(size=(6, columns))
        if not closure:
            W[0] = np.abs(W[0])  # every column on one side of a plane through 0
        fast, alpha_fast = closure_lp.lp_margin_highspy(W)
        slow, _ = closure_lp.lp_margin_linprog(W)
        assert fast == pytest.approx(slow, rel=1e-9, abs=1e-12)
        assert (fast > 0) == closure
        assert len(alpha_fast) == columns and alpha_fast.sum() == pytest.approx(1.0)


def test_the_unscaled_solve_gives_the_margin_and_a_valid_twist_and_leaves_the_scaled_one():
    # the proofs' lifted LPs are solved with HiGHS's scaling off; the closure tests keep it
    rng = np.random.default_rng(8)
    for closure in (True, False):
        W = rng.normal(size=(6, 1200))
        if not closure:
            W[0] = np.abs(W[0])
        margin, alpha, twist = closure_lp.lp_margin_dual(W)
        unscaled, alpha_u, twist_u = closure_lp.lp_margin_dual(W, scaled=False)
        # both optimal within HiGHS's feasibility tolerances (1e-7): no closer agreement is owed
        assert unscaled == pytest.approx(margin, rel=1e-7, abs=1e-7)
        assert (unscaled > 0) == (margin > 0) == closure
        assert alpha_u.sum() == pytest.approx(1.0)
        # the twist of either solve bounds every column by the margin (the dual's meaning)
        assert np.max(twist_u @ W) <= unscaled + 1e-7
        assert np.max(twist @ W) <= margin + 1e-7
    assert closure_lp._thread_solver(scaled=False).getOptionValue('simplex_scale_strategy')[1] == 0
    assert closure_lp._thread_solver().getOptionValue('simplex_scale_strategy')[1] != 0


def test_an_lp_highs_refuses_is_a_solver_failure_not_an_exception():
    # an entry HiGHS will not take (infinite) gives the nan margin of a failed solve
    W = np.random.default_rng(2).normal(size=(6, 24))
    W[0, 0] = np.inf
    for scaled in (True, False):
        margin, alpha, twist = closure_lp.lp_margin_dual(W, scaled=scaled)
        assert np.isnan(margin) and alpha is None and twist is None


def test_reference_uses_highspy_when_installed():
    assert closure_lp.LP_BACKEND == 'highspy'
    W = np.hstack([np.eye(6), -np.ones((6, 1))])
    (margin, alpha), (fast, alpha_fast) = closure_lp.lp_margin(W), closure_lp.lp_margin_highspy(W)
    assert margin == fast and np.array_equal(alpha, alpha_fast)


def test_highspy_solver_is_per_thread_and_carries_nothing_between_calls():
    rng = np.random.default_rng(5)
    matrices = list(_margin_cases(rng, 40))
    expected = [closure_lp.lp_margin_highspy(W)[0] for W in matrices]
    assert [closure_lp.lp_margin_highspy(W)[0] for W in matrices[::-1]] == expected[::-1]
    results = {}

    def run(name, order):
        results[name] = {i: closure_lp.lp_margin_highspy(matrices[i])[0] for i in order}

    threads = [threading.Thread(target=run, args=(name, order)) for name, order in
               (('forward', range(40)), ('backward', range(39, -1, -1)))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for margins in results.values():
        assert [margins[i] for i in range(40)] == expected


def test_lp_twist_bounds_every_wrench_by_the_margin_and_front_ends_agree():
    """d . w_i <= t* for every column, equal where alpha_i > t* (complementary slackness)."""
    rng = np.random.default_rng(13)
    for W in _margin_cases(rng, 200):
        margin, alpha, dual = closure_lp.lp_margin_dual(W)
        scale = np.max(np.abs(W)) * np.linalg.norm(dual)
        products = dual @ W
        assert np.max(products) <= margin + 1e-9 * scale
        loose = alpha > margin + 1e-9
        np.testing.assert_allclose(products[loose], margin, atol=1e-9 * scale)
        _, _, slow = closure_lp._margin_linprog(W)
        np.testing.assert_allclose(dual, slow, rtol=1e-7, atol=1e-12 * np.linalg.norm(dual))


def test_reference_verdict_of_non_closure_carries_a_separating_twist():
    W = np.hstack([np.eye(6), np.ones((6, 1))])  # all in the closed positive orthant: not closure
    verdict = reference_closure(W)
    assert not verdict.form_closure and verdict.margin < 0.0
    assert np.max(verdict.dual @ W) <= verdict.margin + 1e-12 < 0.0


# --- degenerate LPs: nearly equal columns (HiGHS's kUnknown, solved again) ---------------------

def _soft_grasp(points, gamma, mu):
    """W of soft contacts (4 edges) at cube-face points, L = sqrt(3) (test_contact_models)."""
    from formclosure_core.closure.wrench import model_wrench_matrix
    from formclosure_core.problem import ContactModel
    points = np.asarray(points, dtype=float)
    axis = np.argmax(np.abs(points), axis=1)
    normals = np.zeros_like(points)
    normals[np.arange(len(points)), axis] = -np.sign(points[np.arange(len(points)), axis])
    return model_wrench_matrix(points, normals, mu, 4, np.zeros(3), np.sqrt(3.0),
                               [ContactModel('soft', gamma)] * len(points))


# Found by the hypothesis test of test_contact_models (raising torsional_friction): soft contacts
# whose +-gamma columns (and, at mu ~ 1e-9, pyramid edges) are nearly equal. The first rank 6,
# the second rank 3.
DEGENERATE = [
    _soft_grasp([[-0.6213592309204774, 1.0, -0.300221518808085],
                 [-1.0, 0.34089148554556936, -0.769841235753105],
                 [0.7926187474093609, 0.7162609781678178, 1.0]], gamma=1e-7, mu=0.0),
    _soft_grasp([[-0.4604265724722594, -0.9180529521276106, 1.0],
                 [0.6265404784005448, 1.0, 0.21327155153435973]], gamma=1e-9, mu=1e-9),
]


@pytest.mark.parametrize('W', DEGENERATE, ids=['rank-6-gamma-1e-7', 'rank-3-gamma-1e-9'])
def test_bug_23_nearly_equal_columns_are_answered_not_numerical_failure(W):
    # with the pinned HiGHS (constraints.txt) the first solve (dual simplex, presolve off) ends
    # kUnknown on both; before the retries the verdict was numerical_failure with margin nan
    pytest.importorskip('highspy')
    solver = closure_lp._thread_solver()
    verdict = reference_closure(W)
    assert verdict.status != 'numerical_failure' and not np.isnan(verdict.margin)
    assert not verdict.form_closure
    linprog_margin = closure_lp.lp_margin_linprog(W)[0]
    assert not np.isnan(linprog_margin)
    assert verdict.margin == pytest.approx(linprog_margin, rel=1e-6) or \
        verdict.margin == linprog_margin == -np.inf
    # the retries leave the thread's solver as it was: dual simplex, presolve off
    for name, value in (('presolve', 'off'), ('solver', 'choose')):
        got = solver.getOptionValue(name)
        assert (got[1] if isinstance(got, tuple) else got) == value


def test_a_solve_that_ends_unknown_is_tried_again_and_verified(monkeypatch):
    pytest.importorskip('highspy')
    from highspy import _core as highs
    W = np.hstack([np.eye(6), -np.ones((6, 1))])  # closure
    original, calls = closure_lp._solve, []

    def first_gives_up(solver, model, options=None):
        calls.append(options)
        status = original(solver, model, options)
        return highs.HighsModelStatus.kUnknown if options is None else status
    monkeypatch.setattr(closure_lp, '_solve', first_gives_up)
    verdict = reference_closure(W)
    assert calls == [None, closure_lp.RETRIES[0]]  # the first retry answers
    assert verdict.form_closure and verdict.status == 'ok'  # its certificate re-checked


def test_retries_change_no_lp_the_first_solve_answers():
    rng = np.random.default_rng(23)
    for _ in range(20):
        W = rng.normal(size=(6, 24))
        solver = closure_lp._thread_solver()
        model = closure_lp._thread_template(solver, W)
        model.values = closure_lp._column_values(W)
        closure_lp._solve(solver, model)
        first = np.array(solver.getSolution().col_value)
        margin, alpha = closure_lp.lp_margin_highspy(W)
        assert margin == first[-1]
        np.testing.assert_array_equal(alpha, first[:-1] + first[-1])


def test_a_closure_whose_certificate_fails_is_solved_again_with_tight_tolerances(monkeypatch):
    W = np.hstack([np.eye(6), -np.ones((6, 1))])  # closure
    original, calls = closure_lp.lp_margin_dual, []

    def first_overstated(W, options=None):
        calls.append(options)
        margin, alpha, dual = original(W, options)
        if options is None:  # weights 1e-7 below the margin: the certificate refuses them
            return margin + 1e-7, alpha, dual
        return margin, alpha, dual
    monkeypatch.setattr(closure_lp, 'lp_margin_dual', first_overstated)
    verdict = reference_closure(W)
    assert calls == [None, closure_lp.REFINED]
    assert verdict.form_closure and verdict.status == 'ok'
    assert verify_certificate(W, verdict.alpha, verdict.margin)
