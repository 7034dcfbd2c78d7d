"""
Contact models (closure.contact_model): point, soft and frictionless contacts.

The specification: two soft contacts pinching a box at the centres of opposite faces are
form-closure and the same two point contacts are not; seven frictionless contacts in a known
arrangement on a box are, and no six of them are; for soft contacts the reference LP, the batched
test and the regions' certificate agree on random grasps; raising torsional_friction never turns
closure into non-closure; the paper's methods refuse other models; fewer than 7 primitive
wrenches are refused before any search; soft and frictionless requests plan ``ok`` (confirmed
by the reference LP) through the Python API and the command line.
"""

import dataclasses
import itertools
import json
import os
from pathlib import Path
import subprocess
import sys

from hypothesis import example, given, settings, strategies as st
import numpy as np
import pytest
from scipy.integrate import trapezoid

from formclosure_core import check, plan
from formclosure_core.closure import regions
from formclosure_core.closure.batched import batched_closure
from formclosure_core.closure.contact_model import column_counts, contact_columns
from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.quality import epsilon_quality
from formclosure_core.closure.wrench import model_wrench_matrix, wrench_matrix
from formclosure_core.geometry.object_model import load_object
from formclosure_core.problem import ContactModel, Status
from formclosure_core.synthesis.solve import solve
from formclosure_core.tolerances import DEFAULT_TOLERANCES
from reference_check import reference_verdict
from generated_cases import witness_problem

ROOT = Path(__file__).resolve().parents[1]
CUBE = ROOT / 'examples' / 'cube.obj'   # [-1, 1]^3, centre of mass at the origin
L = float(np.sqrt(3.0))                 # its characteristic length
SOFT = ContactModel('soft', 0.1)
POINT = ContactModel('point')
FRICTIONLESS = ContactModel('frictionless')
# Seven frictionless contacts on the cube [-1, 1]^3 (found by a search over a grid of face
# points, checked below without the LP: rank 6 and a strictly positive kernel vector).
SEVEN = np.array([[1.0, -0.5, -0.5], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.5], [0.5, -1.0, -0.5],
                  [-0.5, 0.5, 1.0], [-0.5, -0.5, -1.0], [1.0, 0.0, 0.5]])


def cube_inward(points):
    """Return the inward normal of the cube face each point lies on, (n, 3)."""
    points = np.asarray(points, dtype=float)
    axis = np.argmax(np.abs(points), axis=1)
    normals = np.zeros_like(points)
    normals[np.arange(len(points)), axis] = -np.sign(points[np.arange(len(points)), axis])
    return normals


def pinch(model, mu=0.5, m=8):
    """W of two contacts of ``model`` pinching the cube at the centres of faces +x and -x."""
    points = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]
    return model_wrench_matrix(points, cube_inward(points), mu, m, np.zeros(3), L, [model] * 2)


# --- the wrench sets -------------------------------------------------------------------------

def test_column_counts_are_m_2m_and_1():
    assert column_counts([POINT, SOFT, FRICTIONLESS], 6).tolist() == [6, 12, 1]


def test_soft_columns_are_the_pyramid_edges_with_plus_minus_gamma_normal_force():
    n = np.array([[0.0, 0.0, 1.0]])
    columns = contact_columns(n, 0.5, 4, ContactModel('soft', 0.2), [[1.0, 0.0, 0.0]])
    edges = contact_columns(n, 0.5, 4, POINT, [[1.0, 0.0, 0.0]]).forces
    np.testing.assert_array_equal(columns.forces[0], np.vstack([edges[0], edges[0]]))
    normal_force = 1.0 / np.sqrt(1.0 + 0.5 ** 2)  # of a unit edge at mu 0.5
    np.testing.assert_allclose(columns.torsions[0, :4, 2], 0.2 * normal_force, rtol=1e-15)
    np.testing.assert_allclose(columns.torsions[0, 4:, 2], -0.2 * normal_force, rtol=1e-15)
    assert np.all(columns.torsions[0, :, :2] == 0.0)


def test_point_model_matrix_is_todays_wrench_matrix_bit_for_bit():
    rng = np.random.default_rng(3)
    points = rng.uniform(-1, 1, (4, 3))
    normals = rng.normal(size=(4, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    old = wrench_matrix(points, normals, 0.4, 6, np.zeros(3), 2.0)
    new = model_wrench_matrix(points, normals, 0.4, 6, np.zeros(3), 2.0, [POINT] * 4)
    np.testing.assert_array_equal(old, new)


def test_frictionless_column_is_the_inward_normal_whatever_mu():
    W = model_wrench_matrix([[1.0, 0.0, 0.0]], [[-1.0, 0.0, 0.0]], 0.9, 8, np.zeros(3), 1.0,
                            [FRICTIONLESS])
    assert W.shape == (6, 1)
    np.testing.assert_array_equal(W[:, 0] + 0.0, [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0])


# --- analytic cases --------------------------------------------------------------------------

def test_two_soft_contacts_pinching_a_box_are_closure_two_point_contacts_are_not():
    soft, point = reference_closure(pinch(SOFT)), reference_closure(pinch(POINT))
    assert soft.form_closure and soft.rank == 6
    assert not point.form_closure and point.rank == 5  # nothing resists the spin about x
    assert batched_closure(pinch(SOFT)[None]).form_closure.tolist() == [True]
    assert batched_closure(pinch(POINT)[None]).form_closure.tolist() == [False]


def test_two_soft_contacts_without_torsion_are_not_closure():
    assert not reference_closure(pinch(ContactModel('soft', 0.0))).form_closure


def seven_frictionless(points=SEVEN):
    return model_wrench_matrix(points, cube_inward(points), 0.5, 8, np.zeros(3), L,
                               [FRICTIONLESS] * len(points))


def test_seven_frictionless_contacts_in_the_known_arrangement_are_closure():
    W = seven_frictionless()
    # without the LP: 7 vectors of rank 6 positively span R^6 iff their kernel vector has one sign
    _, singular, vt = np.linalg.svd(W)
    assert singular[-1] > 1e-3
    kernel = vt[-1] * np.sign(vt[-1][0])
    assert np.all(kernel > 1e-3)
    assert reference_closure(W).form_closure
    assert batched_closure(W[None]).form_closure[0]


@pytest.mark.parametrize('left_out', range(7))
def test_any_six_of_the_seven_frictionless_contacts_are_not_closure(left_out):
    six = np.delete(SEVEN, left_out, axis=0)
    verdict = reference_closure(seven_frictionless(six))
    assert not verdict.form_closure
    assert not batched_closure(seven_frictionless(six)[None]).form_closure[0]


# --- agreement and monotonicity (random grasps on the cube) ----------------------------------

def random_grasp(rng, n):
    """n random points on the cube's faces and their inward normals."""
    axis = rng.integers(3, size=n)
    points = rng.uniform(-1.0, 1.0, (n, 3))
    points[np.arange(n), axis] = rng.choice([-1.0, 1.0], size=n)
    return points, cube_inward(points)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(2, 4), m=st.sampled_from([3, 4, 6]),
       mu=st.floats(0.05, 1.0), gamma=st.floats(0.0, 0.5))
def test_soft_reference_lp_and_batched_test_agree(seed, n, m, mu, gamma):
    rng = np.random.default_rng(seed)
    stack = []
    for _ in range(8):
        points, normals = random_grasp(rng, n)
        stack.append(model_wrench_matrix(points, normals, mu, m, np.zeros(3), L,
                                         [ContactModel('soft', gamma)] * n))
    batch = batched_closure(np.stack(stack))
    band = DEFAULT_TOLERANCES.agreement_band
    for W, verdict in zip(stack, batch.form_closure):
        reference = reference_closure(W)
        if abs(reference.margin) > band:
            assert bool(verdict) == reference.form_closure
        elif verdict:  # inside the band the batched test is conservative
            assert reference.form_closure


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(2, 4), mu=st.floats(0.0, 1.0),
       low=st.floats(0.0, 0.3), raise_by=st.floats(0.0, 0.5))
def test_raising_torsional_friction_never_breaks_closure(seed, n, mu, low, raise_by):
    # Each column at gamma is a convex combination of the two at gamma' >= gamma (weights
    # (1 +- gamma / gamma') / 2), so the LP's weights at gamma carry over to gamma' with the same
    # W alpha and no smaller minimum: the margin cannot fall and the rank cannot drop.
    points, normals = random_grasp(np.random.default_rng(seed), n)
    high = low + raise_by
    W = [model_wrench_matrix(points, normals, mu, 4, np.zeros(3), L,
                             [ContactModel('soft', g)] * n) for g in (low, high)]
    verdicts = [reference_closure(w) for w in W]
    band = DEFAULT_TOLERANCES.agreement_band
    assert verdicts[1].rank >= verdicts[0].rank
    margins = [v.margin for v in verdicts]
    assert not np.any(np.isnan(margins))  # the LP always answers (closure.lp's retries)
    # where both are finite: -inf against a finite margin is the solvers' feasibility tolerance
    # on LPs whose weights run to 1e7 (closure.lp's docstring), far from closure either way
    if np.isfinite(margins[0]) and np.isfinite(margins[1]):
        assert margins[1] >= margins[0] - band * max(1.0, abs(margins[0]))
    if verdicts[0].rank == 6 and verdicts[0].margin > DEFAULT_TOLERANCES.closure_margin + band:
        assert verdicts[0].form_closure and verdicts[1].form_closure
    if verdicts[0].form_closure and high > 0.0:  # the carried-over weights, checked directly
        alpha = verdicts[0].alpha.reshape(n, 2, 4)  # contact, +-torsion, edge
        r = low / high
        moved = np.stack([(1 + r) / 2 * alpha[:, 0] + (1 - r) / 2 * alpha[:, 1],
                          (1 - r) / 2 * alpha[:, 0] + (1 + r) / 2 * alpha[:, 1]], axis=1)
        np.testing.assert_allclose(W[1] @ moved.reshape(-1), W[0] @ verdicts[0].alpha,
                                   atol=1e-12)
        assert moved.min() >= alpha.min() - 1e-15


@pytest.fixture(scope='module')
def cube():
    return load_object(str(CUBE))


@settings(max_examples=60, deadline=None)  # about a third of them are closure (measured)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(2, 5), mu=st.floats(0.2, 1.0),
       gamma=st.floats(0.02, 0.3), mixed=st.booleans())
# found by hypothesis: two grasps in the regions whose simplex weights lie 6e-8 below their margin
# (HiGHS's tolerance 1e-7), which the certificate refused; closure.lp's REFINED solve confirms them
@example(seed=292453067, n=4, mu=0.99999, gamma=0.25, mixed=False)
def test_regions_of_random_soft_grasps_hold_no_false_closure(cube, seed, n, mu, gamma, mixed):
    # soft contacts (and, mixed, a point and a frictionless one among them): where the reference
    # LP says closure, the certified regions (each contact's own column count) and the batched
    # test agree with it at every sampled grasp inside them
    rng = np.random.default_rng(seed)
    points, _ = random_grasp(rng, n)
    models = [ContactModel('soft', gamma)] * n
    if mixed and n >= 3:
        models = [POINT, FRICTIONLESS] + models[2:]
    _, _, indices = cube.closest_point(points)
    faces = [cube.faces[int(i)] for i in indices]
    def W_at(positions):
        return model_wrench_matrix(positions, [f.inward_normal for f in faces], mu, 4,
                                   cube.center_of_mass, cube.characteristic_length, models,
                                   [f.axes[0] for f in faces])
    verdict = reference_closure(W_at(points))
    if not verdict.form_closure:
        return
    found = regions.contact_regions(W_at(points), column_counts(models, 4), faces,
                                    [f.lam(p) for f, p in zip(faces, points)],
                                    cube.characteristic_length, DEFAULT_TOLERANCES, verdict.alpha)
    batch = []
    for _ in range(30):
        positions = [f.point(rng.dirichlet(np.full(len(poly), 0.3)) @ poly)
                     for f, poly in zip(faces, found.polygons)]
        batch.append(W_at(positions))
        assert reference_closure(batch[-1]).form_closure
    assert np.all(batched_closure(np.stack(batch)).form_closure)


def soft_problem(problem, gamma):
    """The same problem with every contact soft (a point witness stays one: monotonicity)."""
    model = ContactModel('soft', gamma)
    fixed = tuple(dataclasses.replace(c, model=model) for c in problem.fixed_contacts)
    return dataclasses.replace(problem, fixed_contacts=fixed, contact_model=model)


@pytest.fixture(scope='module')
def soft_answers():
    rng = np.random.default_rng(11)
    found = []
    for name in ('cube.obj', 'l_block.obj', 'cylinder.stl'):
        obj = load_object(str(ROOT / 'examples' / name))
        for k in (1, 2):
            point, _ = witness_problem(obj, rng, k)
            problem = soft_problem(point, 0.05 * float(obj.characteristic_length))
            result = solve(problem)
            assert result.status is Status.OK, result.message
            found.append((problem, result))
    return found


def contact_wrenches(problem, positions, contacts):
    return model_wrench_matrix(positions, [c.inward_normal for c in contacts], problem.mu,
                               problem.m, problem.obj.center_of_mass,
                               problem.obj.characteristic_length, [c.model for c in contacts],
                               [c.first_tangent for c in contacts])


def test_soft_answers_carry_the_model_and_pass_the_reference_lp(soft_answers):
    for problem, result in soft_answers:
        assert all(c.model == problem.contact_model for c in result.contacts)
        W = contact_wrenches(problem, [c.position for c in result.contacts], result.contacts)
        assert W.shape[1] == 2 * problem.m * len(result.contacts)
        assert reference_closure(W).form_closure
        # quality on the soft columns: epsilon of that W, at least the regions' certified one
        assert epsilon_quality(W) >= result.regions.certified_epsilon > 0.0
        assert result.quality.epsilon == pytest.approx(epsilon_quality(W), rel=1e-6)


def test_sampling_inside_certified_soft_regions_gives_no_false_closure(soft_answers):
    rng = np.random.default_rng(0)
    violations, tested = [], 0
    for problem, result in soft_answers:
        faces = [problem.obj.faces[c.face] for c in result.contacts]
        batch = []
        for s in range(200):
            positions = []
            for region, contact, face in zip(result.regions.contacts, result.contacts, faces):
                if s < 8:  # corners first
                    positions.append(region.points[s % len(region.points)])
                    continue
                lam = rng.dirichlet(np.full(len(region.lam), 0.2)) @ region.lam
                positions.append(contact.position + (lam - contact.lam) @ face.axes[:2])
            batch.append(contact_wrenches(problem, positions, result.contacts))
        for W in batch:
            tested += 1
            if not reference_closure(W).form_closure:
                violations.append(W)
        assert np.all(batched_closure(np.stack(batch)).form_closure)
    assert tested == 200 * len(soft_answers)
    assert violations == []


# --- requests --------------------------------------------------------------------------------

def pinch_request(model, **fields):
    return {'request_id': f'pinch-{model}', 'mesh_path': str(CUBE), 'center_of_mass': [0, 0, 0],
            'fixed_contacts': [{'position': [1.0, 0.0, 0.0]}],
            'free_faces': [{'normal': [-1.0, 0.0, 0.0], 'point': [-1.0, 0.0, 0.0]}],
            'friction_coefficient': 0.5, 'cone_edges': 8, 'contact_model': model,
            'torsional_friction': 0.1, **fields}


def frictionless_request(**fields):
    free = [{'normal': n, 'point': n} for n in ([0, -1, 0], [0, 0, 1], [0, 0, -1], [1, 0, 0])]
    return {'request_id': 'seven', 'mesh_path': str(CUBE), 'center_of_mass': [0, 0, 0],
            'fixed_contacts': [{'position': p} for p in SEVEN[:3].tolist()],
            'free_faces': free, 'contact_model': 'frictionless', 'time_budget_s': 5.0, **fields}


def assert_confirmed(result):
    """An ``ok`` answer: closure by the reference LP on W rebuilt from the document."""
    assert result['status'] == 'ok', result['message']
    assert reference_verdict(result)


def test_soft_pinch_plans_ok_through_the_api():
    result = plan(pinch_request('soft'))
    assert_confirmed(result)
    assert [c['contact_model'] for c in result['contacts']] == ['soft', 'soft']
    assert [c['torsional_friction'] for c in result['contacts']] == [0.1, 0.1]


def test_seven_frictionless_contacts_plan_ok_through_the_api():
    result = plan(frictionless_request())
    assert_confirmed(result)
    assert {c['contact_model'] for c in result['contacts']} == {'frictionless'}
    assert {c['torsional_friction'] for c in result['contacts']} == {0.0}


def test_per_contact_model_overrides_the_request_default():
    request = pinch_request('soft')
    request['fixed_contacts'][0]['contact_model'] = 'point'
    result = plan(request)
    assert [c['contact_model'] for c in result['contacts']] == ['point', 'soft']
    assert_confirmed(result)  # one soft contact's torsion resists the spin both ways


@pytest.mark.parametrize('method', ['search', 'potential'])
@pytest.mark.parametrize('model', ['soft', 'frictionless'])
def test_paper_methods_refuse_other_models(method, model):
    request = pinch_request(model, method=method) if model == 'soft' else \
        frictionless_request(method=method)
    result = plan(request)
    assert result['error']['code'] == 'invalid_request'
    assert 'point contacts with friction only' in result['message'] and model in \
        result['message']


def test_a_fixed_soft_contact_alone_is_refused_by_the_paper_methods():
    request = pinch_request('point', method='search')
    request['fixed_contacts'][0]['contact_model'] = 'soft'
    assert plan(request)['error']['code'] == 'invalid_request'


def test_fewer_than_seven_frictionless_contacts_refused_before_any_search():
    request = frictionless_request(mesh_path=str(ROOT / 'no_such_mesh.obj'))
    request['free_faces'] = request['free_faces'][:3]
    result = plan(request)  # the mesh is never opened: not mesh_not_found
    assert result['error']['code'] == 'invalid_request'
    assert '6 contact(s), 6 of them frictionless' in result['message'] and \
        'at least 7' in result['message']


def test_two_soft_auto_fingers_allowed_two_point_fingers_refused():
    auto = {'free_faces': 'auto', 'free_fingers': 2, 'fixed_contacts': [], 'time_budget_s': 5.0}
    point = plan(pinch_request('point', **auto))
    assert point['error']['code'] == 'invalid_request'
    assert 'two point contacts cannot resist' in point['message']
    soft = plan(pinch_request('soft', **auto))
    assert_confirmed(soft)
    assert len(soft['contacts']) == 2


def test_check_document_takes_contact_models():
    document = {'mesh_path': str(CUBE), 'center_of_mass': [0, 0, 0], 'cone_edges': 8,
                'contacts': [{'position': [1.0, 0.0, 0.0]}, {'position': [-1.0, 0.0, 0.0]}]}
    assert check(document)['form_closure'] is False
    soft = check({**document, 'contact_model': 'soft', 'torsional_friction': 0.1})
    assert soft['form_closure'] is True
    assert [c['contact_model'] for c in soft['contacts']] == ['soft', 'soft']
    seven = {'mesh_path': str(CUBE), 'center_of_mass': [0, 0, 0], 'contact_model': 'frictionless',
             'contacts': [{'position': p} for p in SEVEN.tolist()]}
    assert check(seven)['form_closure'] is True
    for six in itertools.combinations(SEVEN.tolist(), 6):
        assert check({**seven, 'contacts': [{'position': p} for p in six]})['form_closure'] \
            is False


def test_soft_pinch_plans_ok_through_the_cli(tmp_path):
    path = tmp_path / 'soft.json'
    path.write_text(json.dumps(pinch_request('soft')))
    env = {**os.environ, 'PYTHONPATH': str(ROOT)}
    run = subprocess.run([sys.executable, '-m', 'formclosure_core', 'plan', str(path)],
                         capture_output=True, text=True, env=env, timeout=120, check=False)
    assert run.returncode == 0, run.stderr
    assert_confirmed(json.loads(run.stdout))


def test_seven_frictionless_auto_fingers_plan_ok_and_the_limit_is_for_that_model_only():
    auto = {'request_id': 'auto-7', 'mesh_path': str(CUBE), 'center_of_mass': [0, 0, 0],
            'free_faces': 'auto', 'free_fingers': 7, 'contact_model': 'frictionless',
            'time_budget_s': 5.0}
    result = plan(auto)
    assert_confirmed(result)
    assert len(result['contacts']) == 7
    assert plan({**auto, 'free_fingers': 8})['error']['code'] == 'invalid_parameter'
    point = plan({**auto, 'contact_model': 'point'})
    assert point['error']['code'] == 'invalid_parameter' and 'free_fingers' in point['message']


@pytest.mark.parametrize('m', [3, 4, 8, 64])
def test_the_cone_proofs_soft_columns_contain_every_soft_column_set(m):
    # the infeasibility re-proof (context.cone_problem) is sound for soft contacts: the wide
    # pyramid's 16 edges with +-gamma f_n hold the request's soft columns, in any orientation
    from scipy.optimize import nnls
    from formclosure_core.synthesis.context import CONE_EDGES, cone_problem
    problem = plan_problem(pinch_request('soft', cone_edges=m))
    wide = cone_problem(problem)
    assert (wide.m, wide.contact_model) == (CONE_EDGES, problem.contact_model)
    n = np.array([[0.0, 0.0, 1.0]])
    rng = np.random.default_rng(m)
    for _ in range(5):
        tangent = np.append(rng.normal(size=2), 0.0)
        mine = contact_columns(n, problem.mu, m, problem.contact_model, tangent[None])
        theirs = contact_columns(n, wide.mu, wide.m, wide.contact_model, [[1.0, 0.0, 0.0]])
        stack = np.hstack([theirs.forces[0], theirs.torsions[0]]).T  # (6, 32): force, torsion
        for force, torsion in zip(mine.forces[0], mine.torsions[0]):
            _, residual = nnls(stack, np.concatenate([force, torsion]))
            assert residual < 1e-12


def plan_problem(request):
    from formclosure_core.documents.plan import merged_request
    from formclosure_core.documents.request_problem import load_request_object
    from formclosure_core.documents.request_problem import problem_from_request
    request = merged_request(request)
    return problem_from_request(request, load_request_object(request, None,
                                                             DEFAULT_TOLERANCES, {}))


def test_soft_infeasible_is_proved_for_the_cone_with_the_torsion():
    request = pinch_request('soft', time_budget_s=5.0)
    request['fixed_contacts'] = [{'position': [1.0, 0.5, 0.0]}, {'position': [1.0, -0.5, 0.2]}]
    request['free_faces'] = [{'normal': [1.0, 0.0, 0.0], 'point': [1.0, 0.0, 0.0]}]
    result = plan(request)  # every force pushes towards -x: nothing resists a push along +x
    assert result['status'] == 'infeasible', result['message']
    assert 'proved for the friction cone' in result['message']


def test_soft_pinch_off_line_is_proved_infeasible_for_the_cone_by_its_soft_columns():
    # two soft fingers on the L-block's opposite faces x = 0 and x = 2 whose normals' lines are
    # 0.8 or more apart (the x = 2 face ends at y = 1): the forces span R^3 (opposite cones),
    # so the forces' LP cannot refute it; the pinch's couple about z needs mu >= 0.4 of friction
    # (2 mu f_n >= 0.8 f_n), which no torsion about x gives. The vertex relaxation refutes the
    # cone's 16-edged pyramid with the soft columns below that, and a grasp exists above it.
    request = {'request_id': 'soft-offset', 'mesh_path': str(ROOT / 'examples' / 'l_block.obj'),
               'fixed_contacts': [{'position': [0.0, 1.8, 0.5]}],
               'free_faces': [{'normal': [1.0, 0.0, 0.0], 'point': [2.0, 0.5, 0.5]}],
               'cone_edges': 8, 'contact_model': 'soft', 'torsional_friction': 0.1,
               'time_budget_s': 5.0}
    for mu in (0.2, 0.3):
        result = plan({**request, 'friction_coefficient': mu})
        assert result['status'] == 'infeasible', result['message']
        assert 'proved for the friction cone: the vertex relaxation' in result['message']
        assert 'forces' not in result['message']
    assert_confirmed(plan({**request, 'friction_coefficient': 0.5}))


def test_docstring_examples_run():
    import doctest
    from formclosure_core import problem
    from formclosure_core.closure import contact_model, wrench
    for module in (contact_model, wrench, problem):
        assert doctest.testmod(module, raise_on_error=False).failed == 0


def test_patch_radius_gives_the_hertzian_torsional_friction():
    # the torque at full slip of a Hertzian patch: integral of mu p r dA over P, by quadrature
    mu, a = 0.5, 0.2
    r = np.linspace(0.0, a, 200001)
    pressure = np.sqrt(np.clip(1.0 - (r / a) ** 2, 0.0, None))
    ring = 2.0 * np.pi * r * pressure
    gamma = mu * trapezoid(ring * r, r) / trapezoid(ring, r)  # scipy's: numpy 1.26 has none
    request = pinch_request('soft', patch_radius=a)
    del request['torsional_friction']
    result = plan(request)
    assert_confirmed(result)
    assert result['contacts'][0]['torsional_friction'] == pytest.approx(gamma, rel=1e-6)
    assert result['contacts'][0]['torsional_friction'] == pytest.approx(3 * np.pi * mu * a / 16,
                                                                        rel=1e-12)
    both = plan(pinch_request('soft', patch_radius=a))  # torsional_friction too
    assert both['error']['code'] == 'invalid_request' and 'patch_radius' in both['message']
    own = pinch_request('soft')
    own['fixed_contacts'][0]['patch_radius'] = 0.4
    contacts = plan(own)['contacts']
    assert [c['torsional_friction'] for c in contacts] == pytest.approx(
        [3 * np.pi * mu * 0.4 / 16, 0.1], rel=1e-12)
    checked = check({'mesh_path': str(CUBE), 'center_of_mass': [0, 0, 0], 'contact_model': 'soft',
                     'patch_radius': a, 'friction_coefficient': mu,
                     'contacts': [{'position': [1.0, 0.0, 0.0]}, {'position': [-1.0, 0.0, 0.0]}]})
    assert checked['form_closure'] is True
    assert checked['contacts'][1]['torsional_friction'] == pytest.approx(gamma, rel=1e-6)


@pytest.mark.parametrize('model', [SOFT, FRICTIONLESS, POINT])
def test_affine_wrenches_agree_with_the_rebuilt_plain_path(model):
    # the fast path (W affine in lam: the torsion constant, only the forces' moments move) and
    # the plain path (every column rebuilt from the contact positions) give the same W
    from formclosure_core.synthesis.context import prepare
    third = {'fixed_contacts': [{'position': [1.0, 0.0, 0.0]}, {'position': [0.0, 1.0, 0.2]}]}
    problem = plan_problem(frictionless_request() if model is FRICTIONLESS else
                           pinch_request(model.name, **(third if model is POINT else {})))
    assert_affine_wrenches_are_the_plain_ones(problem, prepare(problem), seed=2)


def assert_affine_wrenches_are_the_plain_ones(problem, ctx, seed):
    """W affine in lam (the search's fast path) and rebuilt from the positions equal the plain
    columns (``grasp_wrenches``) at random placements of the free fingers."""
    from formclosure_core.synthesis.context import grasp_wrenches
    rng = np.random.default_rng(seed)
    for _ in range(5):
        lam = ctx.fingers.clip(rng.uniform(-2.0, 2.0, 2 * ctx.k))
        plain = grasp_wrenches(problem, ctx.fingers, lam)
        np.testing.assert_allclose(ctx.wrenches.at(lam), plain, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(ctx.rebuilt_wrenches(lam), plain)


def test_bundled_soft_example_plans_ok(monkeypatch):
    monkeypatch.chdir(ROOT)  # its mesh path is relative to the repository root
    request = json.loads((ROOT / 'examples' / 'soft_pinch_cube.json').read_text())
    result = plan(request)
    assert_confirmed(result)
    assert {c['contact_model'] for c in result['contacts']} == {'soft'}


def test_frictionless_infeasible_needs_no_cone_proof():
    request = frictionless_request(friction_coefficient=0.8)
    plus_x = {'normal': [1.0, 0.0, 0.0], 'point': [1.0, 0.0, 0.0]}
    request['free_faces'] = [plus_x] * 4  # with fixed contacts on +x, -x and +y: nothing pulls -y
    result = plan(request)
    assert result['status'] == 'infeasible', result['message']
    assert 'proved for the friction cone (frictionless' in result['message']


# --- each free finger its own model ----------------------------------------------------------

def finger(normal, **model):
    """A free face of the cube by its outward normal, with the finger's own model fields."""
    return {'normal': normal, 'point': normal, **model}


def mixed_request(**fields):
    """A soft and a point free finger pinching the cube (no fixed contacts), point default."""
    return {'request_id': 'mixed', 'mesh_path': str(CUBE), 'center_of_mass': [0, 0, 0],
            'free_faces': [finger([1.0, 0.0, 0.0], contact_model='soft', torsional_friction=0.1),
                           finger([-1.0, 0.0, 0.0])],
            'friction_coefficient': 0.5, 'cone_edges': 8, 'time_budget_s': 5.0, **fields}


def test_a_soft_and_a_point_free_finger_plan_ok_each_with_its_model():
    result = plan(mixed_request())
    assert_confirmed(result)  # the reference LP on W rebuilt with each contact's model
    assert [c['contact_model'] for c in result['contacts']] == ['soft', 'point']
    assert [c['torsional_friction'] for c in result['contacts']] == [0.1, 0.0]


def test_the_same_two_free_fingers_as_point_contacts_are_refused_before_any_search():
    request = mixed_request(mesh_path=str(ROOT / 'no_such_mesh.obj'))
    request['free_faces'][0] = finger([1.0, 0.0, 0.0])
    result = plan(request)  # the mesh is never opened: not mesh_not_found
    assert result['error']['code'] == 'invalid_request'
    assert '0 fixed contact(s) and 2 free finger(s) make 2 contact(s)' in result['message']
    assert 'two point contacts cannot resist a torque about the line through them' in \
        result['message']


@pytest.mark.parametrize('selector', ['index', 'face_object'])
def test_every_free_face_form_carries_its_model(selector):
    obj = load_object(CUBE)
    plus_x = obj.select_face({'normal': [1.0, 0.0, 0.0], 'point': [1.0, 0.0, 0.0]}).index
    minus_x = obj.select_face({'normal': [-1.0, 0.0, 0.0], 'point': [-1.0, 0.0, 0.0]}).index
    soft = {'face': plus_x, 'contact_model': 'soft', 'patch_radius': 0.4}
    other = minus_x if selector == 'index' else {'face': minus_x}
    result = plan(mixed_request(free_faces=[soft, other]))
    assert_confirmed(result)
    assert [c['contact_model'] for c in result['contacts']] == ['soft', 'point']
    assert result['contacts'][0]['torsional_friction'] == pytest.approx(3 * np.pi * 0.5 * 0.4 / 16)


def test_a_soft_and_a_frictionless_free_finger_beside_a_point_one_plan_ok():
    # uneven column counts 16, 8 and 1 through the default method's context, seeds and prover
    request = mixed_request()
    request['free_faces'].append(finger([0.0, 0.0, 1.0], contact_model='frictionless'))
    for objective in ('centroid', 'robust'):
        result = plan({**request, 'objective': objective})
        assert_confirmed(result)
        assert [c['contact_model'] for c in result['contacts']] == \
            ['soft', 'point', 'frictionless']


def test_the_request_default_applies_to_free_fingers_without_their_own():
    request = mixed_request(contact_model='soft', torsional_friction=0.05)
    request['free_faces'][0]['contact_model'] = 'point'
    del request['free_faces'][0]['torsional_friction']
    result = plan(request)
    assert_confirmed(result)
    assert [(c['contact_model'], c['torsional_friction']) for c in result['contacts']] == \
        [('point', 0.0), ('soft', 0.05)]


def test_mixed_free_fingers_affine_wrenches_agree_with_the_rebuilt_plain_path():
    from formclosure_core.synthesis.context import prepare
    request = mixed_request()
    request['free_faces'].append(finger([0.0, 0.0, 1.0], contact_model='frictionless'))
    problem = plan_problem(request)
    assert problem.finger_models == (SOFT, POINT, FRICTIONLESS)
    assert problem.models == problem.finger_models  # no fixed contacts
    ctx = prepare(problem)
    assert ctx.wrenches.base.shape == (6, 16 + 8 + 1)
    assert_affine_wrenches_are_the_plain_ones(problem, ctx, seed=3)


def test_mixed_free_fingers_direction_seeds_are_closure_where_they_lie_on_the_faces():
    from formclosure_core.synthesis.context import prepare
    from formclosure_core.synthesis.direction_seeds import corner_matrices, deep_points
    from formclosure_core.synthesis.direction_seeds import finger_directions
    request = mixed_request(fixed_contacts=[{'position': [0.0, 0.3, 1.0]}])
    problem = plan_problem(request)
    ctx = prepare(problem)
    deep, _, margins = deep_points(ctx, ctx.start)
    assert deep.shape == (2, 17, 4)  # the soft finger's 16 columns and its normal
    assert np.all(np.isnan(deep[1, 9:]))  # the point finger has 9 directions
    for i, q in enumerate((16, 8)):
        W, _ = corner_matrices(ctx, ctx.start, i, finger_directions(q))
        assert W.shape[:2] == (q + 1, 6)
    checked = 0
    for lam in deep.reshape(-1, 4):
        if np.isfinite(lam[0]) and ctx.fingers.contains(lam):
            assert reference_closure(ctx.rebuilt_wrenches(lam)).form_closure
            checked += 1
    assert checked > 0 and np.isfinite(margins).sum() >= checked


def test_free_finger_limit_is_seven_only_when_every_free_finger_is_frictionless():
    faces = [finger(n) for n in ([0, -1, 0], [0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0])]
    request = {'request_id': 'five', 'mesh_path': str(CUBE), 'center_of_mass': [0, 0, 0],
               'fixed_contacts': [{'position': p} for p in SEVEN[:2].tolist()],
               'free_faces': [dict(f, contact_model='frictionless') for f in faces],
               'time_budget_s': 5.0}
    assert_confirmed(plan(request))  # 5 frictionless free fingers (and 2 fixed point ones)
    request['free_faces'][0]['contact_model'] = 'point'
    result = plan(request)
    assert result['error']['code'] == 'invalid_parameter' and 'free fingers' in result['message']


def test_branch_and_prune_on_mixed_free_fingers_finds_a_closure_witness():
    from formclosure_core.synthesis.context import prepare
    from formclosure_core.synthesis.prover import branch_and_prune
    request = mixed_request()
    request['free_faces'].append(finger([0.0, 0.0, 1.0], contact_model='frictionless'))
    ctx = prepare(plan_problem(request))
    proof = branch_and_prune(ctx, ctx.budget)
    assert proof.status == 'witness', proof
    assert reference_closure(ctx.rebuilt_wrenches(proof.witness)).form_closure
    # and the same fingers all on one face: every box is pruned (the forces cannot span R^3)
    request['free_faces'] = [dict(f, normal=[1.0, 0.0, 0.0], point=[1.0, 0.0, 0.0])
                             for f in request['free_faces']]
    ctx = prepare(plan_problem(request))
    proof = branch_and_prune(ctx, ctx.budget)
    assert proof.status == 'infeasible' and proof.pruned == proof.boxes


@pytest.mark.parametrize('fixed_model, free_models', [
    ('soft', ['frictionless']),                   # 4 + 1 dimensions
    ('point', ['frictionless', 'frictionless']),  # 3 + 1 + 1
    ('soft', ['frictionless', 'frictionless'])])  # 4 + 1 + 1 = 6: allowed, the control
def test_contacts_that_cannot_span_wrench_space_are_refused_before_any_search(fixed_model,
                                                                               free_models):
    request = pinch_request(fixed_model, mesh_path=str(ROOT / 'no_such_mesh.obj'))
    faces = ([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    request['free_faces'] = [finger(n, contact_model=model)
                             for n, model in zip(faces, free_models)]
    result = plan(request)  # the mesh is never opened: not mesh_not_found, unless allowed
    if len(free_models) == 2 and fixed_model == 'soft':
        assert result['error']['code'] == 'mesh_not_found', result['message']
        return
    assert result['error']['code'] == 'invalid_request'
    assert 'spanning at most 5 of the 6 dimensions' in result['message'], result['message']


def test_a_soft_contact_without_torsional_friction_counts_as_a_point_contact():
    # a soft fixed contact with gamma 0 and two frictionless fingers: 3 + 1 + 1 dimensions
    request = pinch_request('soft', torsional_friction=0.0,
                            mesh_path=str(ROOT / 'no_such_mesh.obj'))
    request['free_faces'] = [finger(n, contact_model='frictionless')
                             for n in ([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0])]
    result = plan(request)
    assert result['error']['code'] == 'invalid_request'
    assert 'spanning at most 5' in result['message']
    # planned, its answer says why the soft contacts cannot twist
    answer = plan({**pinch_request('soft', torsional_friction=0.0), 'time_budget_s': 0.2})
    assert answer['status'] != 'ok'
    assert any('torsional_friction 0' in w and 'contacts [0, 1]' in w
               for w in answer['warnings']), answer['warnings']
    with_torsion = plan(pinch_request('soft'))
    assert not any('torsional_friction 0' in w for w in with_torsion['warnings'])
