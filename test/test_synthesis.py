"""
Specification of grasp synthesis: the joint parameterization, u, the methods, the confirmation.

How the paper's examples are read (its OCR is garbled in places):

- Example 1 (a cube with 4 x 4 faces, mu = 0.3, 8 pyramid edges): ``examples/cube.obj`` scaled by 2
  is [-2, 2]^3 with the centre of mass at the origin (the paper: "the center of the polyhedron").
  Finger 4 goes on the face with outward normal (0, -1, 0) (the paper's nrm_4 and its "left
  face"); the fixed fingers' positions are the paper's r_1, r_2, r_3. Every Case II position lies
  on the cube ([2, 1.5, 1.5] on x = 2, [0.2, 2, -1.5] on y = 2, [-0.5, -0.5, 2] on z = 2), so
  nrm_1 = (0, 0, 1) must be a misprint of (1, 0, 0); in Case I r_2 = (0, 1.5, 0) is inside the
  cube and is read as (0, 2, 0), the centre of the face y = 2 that nrm_2 names. The objective is
  the paper's u = (lambda1 - 2)^2 + (lambda2 - 2)^2, i.e. ``com_projection``: the start is the
  centre of the free face. Our face frame of y = -2 (origin (-2, -2, -2), axes x and z) matches
  the paper's lambdas: its Case II answer lambda = (2.0, 1.5) is the point (0, -2, -0.5), which is
  form-closure in this reading (checked below), while the centre is not (Case II: the search must
  move); in Case I the centre itself is form-closure.
- Example 2 (a tetrahedron, mu = 0.6): ``examples/tetrahedron.off`` is the corner tetrahedron with
  vertices (0,0,0), (3,0,0), (0,3,0), (0,0,3), whose faces have the paper's normals (x = 0,
  y = 0, z = 0 and the face normal to (1, 1, 1)). The paper's Case I positions do not all lie on
  it (r_1 = (0.5, 2.6, -1.0), r_2 = (0.0, 0.6, 3.0)); we read them as (0.5, 2.0, 0.0) on z = 0
  and (0.0, 0.6, 2.0) on x = 0, keep r_3 = (1.2, 1.2, 0.6) on the slanted face, and free finger 4
  on y = 0 (nrm_4). The paper's answer (0.4, 0.0, 0.4) is not form-closure in this reading, so
  the test asks only that a form-closure placement is found and confirmed.
"""

from pathlib import Path

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from formclosure_core.closure import quality
from formclosure_core.closure import regions as regions_module
from formclosure_core.closure.lp import ClosureVerdict, reference_closure
from formclosure_core.closure.quality import centroid_index, com_projection_index
from formclosure_core.closure.wrench import wrench_matrix
from formclosure_core.geometry.object_model import load_object, object_from_mesh
from formclosure_core.problem import Problem, Quality, Status
from formclosure_core.synthesis.context import affine_wrenches, com_projections, FreeFingers
from formclosure_core.synthesis.context import grasp_wrenches, objective_of, prepare
from formclosure_core.synthesis.context import start_point
from formclosure_core.synthesis import robust as robust_module
from formclosure_core.synthesis import solve as solve_module
from formclosure_core.synthesis.solve import answer_warnings, confirm, solve
from formclosure_core.tolerances import DEFAULT_TOLERANCES as TOL
from generated_cases import fixed_contact, MESHES, point_in_face, witness_problem
from paper_cases import example2

ROOT = Path(__file__).resolve().parents[1]
METHODS = ('default', 'search', 'potential')


@pytest.fixture(scope='module')
def objects():
    return {name: load_object(ROOT / 'examples' / name) for name in MESHES}


@pytest.fixture(scope='module')
def cube4():
    return load_object(ROOT / 'examples' / 'cube.obj', 2.0)


@pytest.fixture(scope='module')
def tetra():
    return load_object(ROOT / 'examples' / 'tetrahedron.off')


def recheck(problem, result):
    """Independently re-verify an ok result: on the faces, in order, closure by the reference."""
    assert result.status is Status.OK and result.form_closure
    contacts = result.contacts
    assert len(contacts) == problem.n_contacts
    assert contacts[:len(problem.fixed_contacts)] == problem.fixed_contacts
    for contact, face in zip(contacts[len(problem.fixed_contacts):], problem.free_faces):
        assert contact.face == face.index
        assert face.contains(contact.lam, -1e-9 * problem.obj.characteristic_length)
        np.testing.assert_allclose(contact.position, face.point(contact.lam), atol=1e-12)
        np.testing.assert_allclose(contact.inward_normal, face.inward_normal, atol=1e-12)
    W = wrench_matrix([c.position for c in contacts], [c.inward_normal for c in contacts],
                      problem.mu, problem.m, problem.obj.center_of_mass,
                      problem.obj.characteristic_length, [c.first_tangent for c in contacts])
    verdict = reference_closure(W)
    assert verdict.form_closure and verdict.rank == 6
    assert result.quality.lp_margin == pytest.approx(verdict.margin, rel=1e-6, abs=1e-12)
    assert result.quality.epsilon > 0.0


def example1(cube4, case, method='default'):
    fixed = {1: ((2, 0, 0), (0, 2, 0), (0, 0, 2)),
             2: ((2, 1.5, 1.5), (0.2, 2, -1.5), (-0.5, -0.5, 2))}[case]
    face = cube4.select_face({'normal': [0, -1, 0], 'point': [0, -2, 0]})
    return Problem(cube4, tuple(fixed_contact(cube4, p) for p in fixed), (face,), 0.3, 8,
                   method, 'com_projection', 10.0)


# ---------------------------------------------------------------------------------------------
# joint parameterization, affine wrenches, objective, start


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), k=st.integers(1, 4))
def test_fingers_positions_fast_path_agrees_with_face_point(objects, seed, k):
    rng = np.random.default_rng(seed)
    obj = objects[MESHES[seed % len(MESHES)]]
    fingers = FreeFingers.from_faces([obj.faces[i] for i in rng.integers(len(obj.faces), size=k)])
    lam = rng.uniform(-2.0, 2.0, (5, 2 * k))
    fast = fingers.positions(lam)
    for b in range(5):
        np.testing.assert_allclose(fast[b], fingers.positions_reference(lam[b]), atol=1e-13)
    np.testing.assert_array_equal(fingers.split(lam).reshape(5, -1), lam)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_affine_wrenches_agree_with_rebuilt_wrench_matrix(objects, seed):
    rng = np.random.default_rng(seed)
    problem, witness = witness_problem(objects[MESHES[seed % len(MESHES)]], rng,
                                       1 + seed % 3)
    fingers = FreeFingers.from_faces(problem.free_faces)
    model = affine_wrenches(problem, fingers)
    for lam in (witness, witness + rng.normal(size=witness.shape)):
        np.testing.assert_allclose(model.at(lam), grasp_wrenches(problem, fingers, lam),
                                   atol=1e-12)
    batch = rng.normal(size=(3,) + witness.shape)
    np.testing.assert_allclose(model.at(batch)[2], grasp_wrenches(problem, fingers, batch[2]),
                               atol=1e-12)


@pytest.mark.parametrize('objective', ['centroid', 'com_projection'])
def test_objective_quadratic_agrees_with_quality_indices(objects, objective):
    rng = np.random.default_rng(11)
    for trial in range(12):
        problem, witness = witness_problem(objects[MESHES[trial % len(MESHES)]], rng,
                                           1 + trial % 3)
        problem = Problem(problem.obj, problem.fixed_contacts, problem.free_faces, problem.mu,
                          problem.m, objective=objective)
        fingers = FreeFingers.from_faces(problem.free_faces)
        u = objective_of(problem, fingers)
        lam = witness + rng.normal(size=witness.shape)
        free = fingers.positions_reference(lam)
        center = problem.obj.center_of_mass
        if objective == 'centroid':
            fixed = [c.position for c in problem.fixed_contacts]
            expected = centroid_index(np.vstack([fixed, free]), center)
        else:
            faces = problem.free_faces
            projections = [f.point(f.lam(center)) for f in faces]  # in-plane foot of c
            expected = com_projection_index(free, projections)
        assert float(u.value(lam)) == pytest.approx(expected, rel=1e-12, abs=1e-14)
        step = 1e-6
        numeric = [(u.value(lam + step * e) - u.value(lam - step * e)) / (2 * step)
                   for e in np.eye(len(lam))]
        np.testing.assert_allclose(u.gradient(lam), numeric, rtol=1e-6, atol=1e-8)


def test_com_projections_lie_on_face_planes(objects):
    obj = objects['tetrahedron.off']
    fingers = FreeFingers.from_faces(obj.faces)
    feet = com_projections(obj.center_of_mass, fingers)
    for face, foot in zip(obj.faces, feet):
        assert (foot - face.origin) @ face.normal == pytest.approx(0.0, abs=1e-12)
        offset = obj.center_of_mass - foot
        assert np.linalg.norm(np.cross(offset, face.normal)) == pytest.approx(0.0, abs=1e-12)


def test_start_point_cube_face_centre(cube4):
    problem = example1(cube4, 2)
    fingers = FreeFingers.from_faces(problem.free_faces)
    start = start_point(objective_of(problem, fingers), fingers)
    np.testing.assert_allclose(start, [2.0, 2.0], atol=1e-12)  # the paper's (2, 2)
    np.testing.assert_allclose(fingers.positions(start)[0], [0.0, -2.0, 0.0], atol=1e-12)


def test_start_point_centroid_objective_not_beaten_by_samples(objects):
    rng = np.random.default_rng(5)
    for trial in range(6):
        problem, _ = witness_problem(objects[MESHES[trial]], rng, 2 + trial % 2)
        problem = Problem(problem.obj, problem.fixed_contacts, problem.free_faces, problem.mu,
                          problem.m, objective='centroid')
        fingers = FreeFingers.from_faces(problem.free_faces)
        u = objective_of(problem, fingers)
        start = start_point(u, fingers)
        assert fingers.contains(start, -1e-9)
        samples = np.array([np.concatenate([point_in_face(f, rng, 0.0) for f in fingers.faces])
                            for _ in range(300)])
        assert u.value(start) <= u.value(samples).min() + 1e-9


def test_start_point_resolution_stops_at_first_small_gain(objects):
    rng = np.random.default_rng(5)
    steps = 0
    for trial in range(12):
        problem, _ = witness_problem(objects[MESHES[trial % len(MESHES)]], rng, 2 + trial % 2)
        problem = Problem(problem.obj, problem.fixed_contacts, problem.free_faces, problem.mu,
                          problem.m, objective='centroid')
        fingers = FreeFingers.from_faces(problem.free_faces)
        u = objective_of(problem, fingers)
        none = start_point(u, fingers, iterations=0)
        one = start_point(u, fingers, iterations=1)
        np.testing.assert_array_equal(start_point(u, fingers, resolution=np.inf), one)
        fine = start_point(u, fingers, resolution=1e-10 * problem.obj.characteristic_length ** 2)
        assert u.value(start_point(u, fingers)) <= u.value(fine) <= u.value(one) <= u.value(none)
        steps += not np.array_equal(one, none)
    assert steps > 0  # some starts took a projected-gradient step


# ---------------------------------------------------------------------------------------------
# the paper's examples


@pytest.mark.parametrize('method', METHODS)
def test_example1_case1_start_is_closure_found_at_once(cube4, method):
    problem = example1(cube4, 1, method)
    result = solve(problem)
    recheck(problem, result)
    np.testing.assert_allclose(result.contacts[-1].lam, [2.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(result.contacts[-1].position, [0.0, -2.0, 0.0], atol=1e-12)
    assert result.quality.u == pytest.approx(0.0, abs=1e-20)
    assert result.search.closure_evaluations == 1


@pytest.mark.parametrize('method', METHODS)
def test_example1_case2_search_moves_and_is_confirmed(cube4, method):
    problem = example1(cube4, 2, method)
    ctx = prepare(problem)
    assert not ctx.reference(ctx.start).form_closure  # the centre is not closure
    paper = grasp_wrenches(problem, ctx.fingers, np.array([2.0, 1.5]))
    assert reference_closure(paper).form_closure  # the paper's answer is, in our reading
    result = solve(problem)
    recheck(problem, result)
    assert result.search.closure_evaluations > 1
    assert 0.0 < result.quality.u <= 0.25 + 1e-9  # at least as good as the paper's (2.0, 1.5)


@pytest.mark.parametrize('method', METHODS)
def test_example2_tetrahedron_found_and_confirmed(tetra, method):
    problem = example2(tetra, method)
    fixed, face = problem.fixed_contacts, problem.free_faces[0]
    result = solve(problem)
    if method == 'potential' and result.status is Status.NO_SOLUTION:
        # The closure region is small here (4 of 121 grid points of the face) and the potential
        # descent can end in a local minimum of the obstacles' depth at a corner of the face;
        # it must then say so, never claim closure.
        assert not result.contacts and 'potential method' in result.message
    else:
        recheck(problem, result)
    paper = np.vstack([[c.position for c in fixed], [[0.4, 0.0, 0.4]]])
    W = wrench_matrix(paper, [c.inward_normal for c in fixed] + [face.inward_normal], 0.6, 8,
                      tetra.center_of_mass, tetra.characteristic_length,
                      [c.first_tangent for c in fixed] + [face.axes[0]])
    assert not reference_closure(W).form_closure  # documented above: the paper's answer is not


# ---------------------------------------------------------------------------------------------
# generated problems with a known witness, infeasible problems


@pytest.mark.parametrize('method', METHODS)
def test_generated_witness_problems_all_found_and_confirmed(objects, method):
    rng = np.random.default_rng(2024)
    for trial in range(18):
        problem, _ = witness_problem(objects[MESHES[trial % len(MESHES)]], rng, 1 + trial % 3,
                                     method)
        result = solve(problem)
        recheck(problem, result)


def test_default_method_is_deterministic_for_a_seed(objects):
    problem, _ = witness_problem(objects['l_block.obj'], np.random.default_rng(3), 2)
    first, second = solve(problem), solve(problem)
    for a, b in zip(first.contacts, second.contacts):
        np.testing.assert_array_equal(a.position, b.position)


def parallel_faces_problem(cube4, method, mu):
    """Every contact on the faces x = +-2: forces never span R^3."""
    fixed = tuple(fixed_contact(cube4, p) for p in ((2, 0.5, 0.5), (2, -1, 0), (-2, 1, -1)))
    face = cube4.select_face({'normal': [-1, 0, 0], 'point': [-2, 0, 0]})
    return Problem(cube4, fixed, (face, face), mu, 8, method, 'centroid', 0.5)


@pytest.mark.parametrize('method', METHODS)
def test_parallel_faces_frictionless_infeasible_by_algorithm1(cube4, method):
    result = solve(parallel_faces_problem(cube4, method, 0.0))
    assert result.status is Status.INFEASIBLE and not result.contacts
    assert 'Algorithm 1' in result.message and 'R^3' in result.message


@pytest.mark.parametrize('method', METHODS)
def test_six_frictionless_contacts_never_ok(cube4, method):
    fixed = tuple(fixed_contact(cube4, p) for p in ((2, 0.5, 0.5), (-2, -1, 0), (1, 2, 0),
                                                    (0, -2, 1), (0.5, 0.5, 2)))
    face = cube4.select_face({'normal': [0, 0, -1], 'point': [0, 0, -2]})
    problem = Problem(cube4, fixed, (face,), 0.0, 4, method, 'centroid', 0.3)
    result = solve(problem)
    assert result.status in (Status.INFEASIBLE, Status.NO_SOLUTION) and not result.contacts
    assert result.message


def test_relaxation_proof_when_one_free_face_cannot_help(cube4):
    # two frictional contacts on x = 2 and one free finger on the same face: all forces push -x
    fixed = tuple(fixed_contact(cube4, p) for p in ((2, 0.5, 0.5), (2, -1, 0)))
    face = cube4.select_face({'normal': [1, 0, 0], 'point': [2, 0, 0]})
    result = solve(Problem(cube4, fixed, (face,), 0.5, 8, 'default', 'centroid', 0.5))
    assert result.status is Status.INFEASIBLE and 'R^3' in result.message


def test_default_answer_invariant_under_rigid_motion(cube4):
    rotation = Rotation.from_rotvec([0.3, -0.5, 0.9]).as_matrix()
    shift = np.array([0.7, -1.2, 3.0])
    mesh = cube4.mesh.copy()
    mesh.apply_transform(np.block([[rotation, shift[:, None]], [np.zeros((1, 3)), 1.0]]))
    moved = object_from_mesh(mesh, center_of_mass=rotation @ cube4.center_of_mass + shift)
    results = []
    for obj, move in ((cube4, lambda p: np.asarray(p, float)),
                      (moved, lambda p: rotation @ np.asarray(p, float) + shift)):
        fixed = tuple(fixed_contact(obj, move(p))
                      for p in ((2, 1.5, 1.5), (0.2, 2, -1.5), (-0.5, -0.5, 2)))
        face = obj.select_face({'normal': rotation @ [0, -1, 0] if obj is moved else [0, -1, 0],
                                'point': move([0, -2, 0])})
        problem = Problem(obj, fixed, (face,), 0.3, 8, 'default', 'com_projection', 2.0)
        results.append(solve(problem))
        recheck(problem, results[-1])
    original, rotated = results
    np.testing.assert_allclose(rotated.contacts[-1].lam, original.contacts[-1].lam, atol=1e-9)
    np.testing.assert_allclose(rotated.contacts[-1].position,
                               rotation @ original.contacts[-1].position + shift, atol=1e-9)
    assert rotated.quality.u == pytest.approx(original.quality.u, rel=1e-9)


def test_confirm_accepts_clipped_edge_points_rejects_outside(tetra):
    # a point clipped onto a slanted edge may test outside by rounding; it is on the face
    face = tetra.faces[2]
    problem = Problem(tetra, (), (face,), 0.5, 4, 'default', 'centroid', 1.0)
    ctx = prepare(problem)
    on_edge = ctx.fingers.clip(np.array([5.0, 3.0]))
    outward = on_edge + 1e-3 * tetra.characteristic_length * np.array([1.0, 1.0]) / np.sqrt(2)
    assert face.boundary_distance(on_edge) < 1e-12 and not face.contains(outward)
    for lam in (on_edge, outward):  # pretend the reference LP said closure at both
        ctx.cache[('reference', lam.tobytes())] = ClosureVerdict(True, 0.1, 6, None, 'ok')
    assert confirm(ctx, [outward])[0] is None
    np.testing.assert_array_equal(confirm(ctx, [outward, on_edge])[0], on_edge)


def test_answer_warnings_small_margin_and_edge_contact_named(cube4):
    fixed = tuple(fixed_contact(cube4, p) for p in ((2, 1.5, 1.5), (0.2, 2, -1.5),
                                                    (-0.5, -0.5, 2)))
    face = cube4.select_face({'normal': [0, -1, 0], 'point': [0, -2, 0]})
    problem = Problem(cube4, fixed, (face,), 0.3, 8, 'default', 'centroid', 10.0)
    ctx = prepare(problem)
    corner = np.asarray(face.loops_2d[0][0], dtype=float)  # a vertex: on two edges
    inside = np.mean(np.asarray(face.loops_2d[0], dtype=float), axis=0)
    weak = Quality(TOL.agreement_band / 2, 1e-6, 1.0, 'centroid', 1.0)
    strong = Quality(10 * TOL.agreement_band, 1e-2, 1.0, 'centroid', 1.0)
    warnings = answer_warnings(ctx, corner, weak)
    assert any('closure boundary' in w for w in warnings)
    assert any('lever arms shorter' in w for w in warnings)
    assert any(f'free finger 0 lies on an edge of face {face.index}' in w for w in warnings)
    assert answer_warnings(ctx, inside, strong) == ()


def test_solve_warning_on_edge_matches_answer(cube4):
    # the centroid optimum of Case II's free finger is beyond the edge z = -2 of face y = -2
    fixed = tuple(fixed_contact(cube4, p) for p in ((2, 1.5, 1.5), (0.2, 2, -1.5),
                                                    (-0.5, -0.5, 2)))
    face = cube4.select_face({'normal': [0, -1, 0], 'point': [0, -2, 0]})
    problem = Problem(cube4, fixed, (face,), 0.3, 8, 'default', 'centroid', 10.0)
    assert face.boundary_distance(prepare(problem).start) < 1e-12  # clipped onto the edge
    result = solve(problem)
    recheck(problem, result)
    on_edge = face.boundary_distance(result.contacts[-1].lam) < 1e-9
    assert on_edge == any('on an edge' in w for w in result.warnings)


# ---------------------------------------------------------------------------------------------
# work done once per answer


@pytest.mark.parametrize('method', METHODS)
@pytest.mark.parametrize('case', [1, 2])
def test_solve_epsilon_is_the_regions_hull_of_the_confirmed_matrix(cube4, monkeypatch, method,
                                                                   case):
    # one hull per answer: the regions' (on the reference test's W); epsilon is its nearest
    # facet, equal to the plain epsilon_quality of that W, which is not run again
    seen = []

    def counting(W, *args, **kw):
        seen.append(np.array(W))
        return regions_module.contact_regions(W, *args, **kw)
    monkeypatch.setattr(robust_module, 'contact_regions', counting)
    monkeypatch.setattr(solve_module, 'epsilon_quality', None)  # a call would raise
    problem = example1(cube4, case, method)
    result = solve(problem)
    recheck(problem, result)
    assert len(seen) == 1
    contacts = result.contacts
    W = wrench_matrix([c.position for c in contacts], [c.inward_normal for c in contacts],
                      problem.mu, problem.m, cube4.center_of_mass, cube4.characteristic_length,
                      [c.first_tangent for c in contacts])
    np.testing.assert_allclose(seen[0], W, atol=1e-14)
    assert result.regions.certificate == regions_module.FACETS
    assert result.quality.epsilon == pytest.approx(quality.epsilon_quality(W), abs=1e-15)


def test_solve_no_epsilon_without_an_answer(cube4, monkeypatch):
    def forbidden(W, twist=None):
        raise AssertionError('epsilon computed for a result that is not ok')
    monkeypatch.setattr(solve_module, 'epsilon_quality', forbidden)
    for method in METHODS:
        result = solve(parallel_faces_problem(cube4, method, 0.0))
        assert result.status is Status.INFEASIBLE


def test_rebuilt_wrenches_built_once_read_only_equal_to_grasp_wrenches(cube4):
    problem = example1(cube4, 2)
    ctx = prepare(problem)
    lam = np.array([1.0, 2.5])
    first = ctx.rebuilt_wrenches(lam)
    assert ctx.rebuilt_wrenches(lam.copy()) is first and not first.flags.writeable
    np.testing.assert_array_equal(first, grasp_wrenches(problem, ctx.fingers, lam))
    verdict = ctx.reference(lam)
    assert ctx.rebuilt_wrenches(lam) is first
    fresh = reference_closure(grasp_wrenches(problem, ctx.fingers, lam))
    assert (verdict.form_closure, verdict.margin) == (fresh.form_closure, fresh.margin)


def test_rebuilt_wrenches_equal_grasp_wrenches_bit_for_bit_on_generated_problems(objects):
    """The constant parts (fixed columns, free edges) are built once; the numbers do not change."""
    rng = np.random.default_rng(29)
    for trial in range(12):
        problem, _ = witness_problem(objects[MESHES[trial % len(MESHES)]], rng, 1 + trial % 3)
        ctx = prepare(problem)
        for lam in (ctx.start, ctx.fingers.centroids()):
            np.testing.assert_array_equal(ctx.rebuilt_wrenches(lam),
                                          grasp_wrenches(problem, ctx.fingers, lam))


@pytest.mark.parametrize('case', [1, 2])
def test_solve_reference_time_is_part_of_search_and_confirmation(cube4, case):
    result = solve(example1(cube4, case))
    timings = result.timings
    assert 0.0 < timings['reference_s'] <= timings['solve_s'] + timings['verify_s']
    assert timings['quality_s'] > 0.0 and timings['total_s'] >= timings['quality_s']
