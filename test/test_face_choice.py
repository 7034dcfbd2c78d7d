"""
Specification of the automatic face choice (``free_faces: "auto"``, ``synthesis.face_choice``).

Expected face sets come from geometry (opposite faces of a cube), not from the prunes under
test; every grasp is confirmed again by the reference LP on wrenches rebuilt from its contact
documents.
"""

import itertools
import math
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.wrench import wrench_matrix
from formclosure_core.documents.plan import plan
from formclosure_core.geometry.object_model import load_object
from formclosure_core.problem import Contact, Problem, Status
from formclosure_core.synthesis import face_choice
from formclosure_core.synthesis.face_choice import FaceChoiceRequest, refutation
from generated_cases import MESHES, point_in_face, witness_problem

ROOT = Path(__file__).resolve().parents[1]
CUBE = str(ROOT / 'examples' / 'cube.obj')  # [-1, 1]^3, centre of mass at the origin
BUDGET_S = 20.0  # generous: the searches end by their own limits, not a loaded machine's clock


@pytest.fixture(scope='module')
def objects():
    return {name: load_object(ROOT / 'examples' / name) for name in MESHES}


@pytest.fixture(scope='module')
def cube():
    return load_object(CUBE)


def auto_request(**fields):
    request = {'request_id': 'auto', 'mesh_path': CUBE, 'free_faces': 'auto',
               'free_fingers': 3, 'friction_coefficient': 0.5, 'time_budget_s': BUDGET_S}
    request.update(fields)
    return request


def grasp_verdict(result, contacts):
    """Return the reference verdict of contact documents, W rebuilt from scratch."""
    W = wrench_matrix([c['position'] for c in contacts], [c['inward_normal'] for c in contacts],
                      result['friction_coefficient'], result['cone_edges'],
                      result['center_of_mass'], result['characteristic_length'],
                      [c['lambda1_axis'] for c in contacts])
    return reference_closure(W)


def opposite_pair(obj, faces):
    """Return whether two of the faces have opposite normals (geometry, not an LP)."""
    return any(np.allclose(obj.faces[a].normal, -obj.faces[b].normal)
               for a, b in itertools.combinations(faces, 2))


def test_cube_three_fingers_from_scratch_closure_exactly_with_an_opposite_pair(cube):
    # With mu = 0.5 the friction pyramids of two opposite faces already positively span the
    # forces; three faces with no opposite pair leave every force in a half-space.
    result = plan(auto_request(max_grasps=64))
    assert result['status'] == 'ok'
    expected = {faces for faces in itertools.combinations_with_replacement(range(6), 3)
                if opposite_pair(cube, faces)}
    assert len(expected) == 18
    assert {tuple(g['faces']) for g in result['grasps']} == expected
    counts = result['face_choice']
    assert counts['tuples'] == counts['considered'] == math.comb(6 + 2, 3)
    assert counts['pruned'] + counts['solved'] == counts['tuples']
    assert counts['ok'] == 18 and not counts['budget_exhausted']


def test_cube_every_grasp_confirmed_by_reference_lp():
    result = plan(auto_request(max_grasps=6))
    assert result['status'] == 'ok' and result['grasps']
    for grasp in result['grasps']:
        assert grasp_verdict(result, grasp['contacts']).form_closure, grasp['faces']
        free = [c for c in grasp['contacts'] if c['role'] == 'free']
        assert [c['face'] for c in free] == grasp['faces']
        assert grasp['slip_radius'] == min(c['slip_radius'] for c in free)


def test_top_level_contacts_and_quality_are_the_first_grasps():
    result = plan(auto_request(max_grasps=3))
    first = result['grasps'][0]
    assert result['contacts'] == first['contacts']
    assert result['quality'] == first['quality']
    assert result['region_certificate'] == first['region_certificate']


def test_grasps_distinct_tuples_ranked_by_slip_radius_then_epsilon():
    result = plan(auto_request(max_grasps=5))
    grasps = result['grasps']
    assert 1 <= len(grasps) <= 5
    tuples = [tuple(g['faces']) for g in grasps]
    assert len(set(tuples)) == len(tuples)
    assert all(list(t) == sorted(t) for t in tuples)
    keys = [(-g['slip_radius'], -g['quality']['epsilon']) for g in grasps]
    assert keys == sorted(keys)


def test_cube_four_fixed_contacts_on_one_face_one_finger_only_the_opposite_face(cube):
    # All four fixed forces lie in the pyramid about +z (the bottom face pushes up): only a
    # finger on the top face, pushing down, can oppose them.
    fixed = [{'position': [x, y, -1.0]} for x in (-0.5, 0.5) for y in (-0.5, 0.5)]
    result = plan(auto_request(free_fingers=1, fixed_contacts=fixed, max_grasps=6))
    bottom = [f.index for f in cube.faces if np.allclose(f.normal, [0, 0, -1])]
    top = [f.index for f in cube.faces if np.allclose(f.normal, [0, 0, 1])]
    assert result['status'] == 'ok'
    assert [g['faces'] for g in result['grasps']] == [top]
    assert result['face_choice']['pruned'] == 5 and bottom[0] != top[0]
    assert grasp_verdict(result, result['contacts']).form_closure


@pytest.mark.parametrize('fields, fragment', [
    ({'free_fingers': 2}, 'at least 3'),
    ({'free_fingers': 1, 'fixed_contacts': [{'position': [1.0, 0.0, 0.0]}]}, 'at least 3'),
    ({'free_fingers': None}, 'needs free_fingers'),
    ({'approach_direction': [0.0, 0.0, 1.0]}, 'go together'),
])
def test_auto_request_misused_invalid_request(fields, fragment):
    request = {k: v for k, v in auto_request(**fields).items() if v is not None}
    result = plan(request)
    assert result['status'] == 'error' and result['error']['code'] == 'invalid_request'
    assert fragment in result['error']['message']
    assert 'line through them' in result['error']['message'] or fragment != 'at least 3'


@pytest.mark.parametrize('field, value', [('max_grasps', 2), ('free_fingers', 1),
                                          ('exclude_faces', [0]), ('approach_cone', 0.5)])
def test_auto_fields_refused_without_auto(field, value):
    request = {'request_id': 'r', 'mesh_path': CUBE, 'free_faces': [0], field: value,
               'fixed_contacts': [{'position': [1.0, 0.0, 0.0]}]}
    result = plan(request)
    assert result['error']['code'] == 'invalid_request'
    assert field in result['error']['message'] and 'auto' in result['error']['message']


@pytest.mark.parametrize('fields, code', [
    ({'free_fingers': 5}, 'invalid_parameter'), ({'max_grasps': 65}, 'invalid_parameter'),
    ({'approach_direction': [0.0, 0.0, 1.0], 'approach_cone': 3.2}, 'invalid_parameter'),
    ({'approach_direction': [0.0, 0.0, 2.0], 'approach_cone': 1.0}, 'invalid_parameter'),
    ({'exclude_faces': [6]}, 'unknown_face'),
    ({'exclude_faces': list(range(6))}, 'invalid_parameter'),
])
def test_auto_request_out_of_range_answered_with_its_code(fields, code):
    result = plan(auto_request(**fields))
    assert result['status'] == 'error' and result['error']['code'] == code


def test_exclude_faces_never_used(cube):
    excluded = [f.index for f in cube.faces if f.normal[0] != 0.0]  # the x = +-1 faces
    result = plan(auto_request(max_grasps=8, exclude_faces=excluded))
    assert result['status'] == 'ok' and result['face_choice']['faces'] == 4
    for grasp in result['grasps']:
        assert not set(grasp['faces']) & set(excluded)


def test_approach_cone_only_faces_whose_inward_normal_is_inside(cube):
    # A hand from above (moving along -z) with a cone of 90 degrees: the top face and the four
    # sides, never the bottom one (whose inward normal points up, against the hand).
    direction = np.array([0.0, 0.0, -1.0])
    result = plan(auto_request(max_grasps=8, approach_direction=direction.tolist(),
                               approach_cone=math.pi / 2))
    assert result['status'] == 'ok' and result['face_choice']['faces'] == 5
    for grasp in result['grasps']:
        for contact in grasp['contacts']:
            assert np.dot(contact['inward_normal'], direction) >= -1e-12


def test_allowed_faces_cone_boundary_and_exclusion(cube):
    up = [f.index for f in cube.faces if np.allclose(f.inward_normal, [0, 0, 1])]
    assert face_choice.allowed_faces(cube, (), [0.0, 0.0, 1.0], 0.0) == tuple(up)
    assert len(face_choice.allowed_faces(cube, (), [0.0, 0.0, 1.0], math.pi / 2)) == 5
    assert face_choice.allowed_faces(cube, range(6)) == ()
    assert face_choice.allowed_faces(cube, (), [0.0, 0.0, 1.0], math.pi) == tuple(range(6))


def test_face_tuples_are_multisets_each_once():
    rows = face_choice.face_tuples((4, 1, 7, 2), 3)
    assert len(rows) == math.comb(4 + 2, 3)
    assert all(list(row) == sorted(row) for row in rows.tolist())
    assert len({tuple(row) for row in rows.tolist()}) == len(rows)


@pytest.mark.parametrize('k, faces', [(1, 20000), (2, 199), (3, 48), (4, 24)])
def test_candidate_faces_cap_keeps_tuples_within_bound(k, faces):
    candidates, left_out = face_choice.candidate_faces(range(30000), k)
    assert len(candidates) == faces and left_out == 30000 - faces
    assert math.comb(faces + k - 1, k) <= face_choice.MAX_TUPLES
    assert math.comb(faces + k, k) > face_choice.MAX_TUPLES
    assert candidates == tuple(range(faces))  # the largest faces: indices are in area order


def frictionless_centres(cube):
    """Return the six frictionless contacts at the cube's face centres: no torque at all."""
    return tuple(Contact(f.centroid, f.inward_normal, f.index, f.lam(f.centroid), f.axes[0])
                 for f in cube.faces)


def test_relaxation_prune_refutes_a_finger_that_cannot_add_the_missing_torque(cube):
    # Six frictionless pushes through the centre of mass give no torque; one more frictionless
    # finger on a face can never turn the object about its own normal.
    template = Problem(cube, frictionless_centres(cube), (cube.faces[0],), 0.0, 4,
                       time_budget_s=BUDGET_S)
    choice = face_choice.choose_faces(FaceChoiceRequest(template, tuple(range(6)), 1, 1))
    assert choice.status is Status.INFEASIBLE and not choice.grasps
    assert choice.counts.pruned == {'forces': 0, 'relaxation': 6}
    assert choice.message.startswith('infeasible')


def test_relaxation_prune_is_a_proof_no_sampled_placement_is_closure(cube):
    rng = np.random.default_rng(5)
    fixed = frictionless_centres(cube)
    for face in cube.faces:
        problem = Problem(cube, fixed, (face,), 0.0, 4)
        assert refutation(problem)[0] == face_choice.RELAXATION
        for _ in range(20):
            lam = point_in_face(face, rng, inset=0.0)
            positions = [c.position for c in fixed] + [face.point(lam)]
            normals = [c.inward_normal for c in fixed] + [face.inward_normal]
            W = wrench_matrix(positions, normals, 0.0, 4, cube.center_of_mass,
                              cube.characteristic_length)
            assert not reference_closure(W).form_closure


def test_forces_prune_refutes_three_faces_without_an_opposite_pair(cube):
    faces = [f for f in cube.faces if np.all(f.normal <= 0.0)]  # the -x, -y, -z faces
    problem = Problem(cube, (), tuple(faces), 0.5, 8)
    assert refutation(problem) == (face_choice.FORCES, -math.inf)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), k=st.integers(1, 3))
def test_prunes_never_refute_faces_with_a_known_witness(objects, seed, k):
    rng = np.random.default_rng(seed)
    problem, _ = witness_problem(objects[MESHES[seed % len(MESHES)]], rng, k)
    prune, margin = refutation(problem)
    assert prune is None and margin > -1e-5
    # the multiset, not the order: the sorted faces give the same verdict
    ordered = tuple(sorted(problem.free_faces, key=lambda f: f.index))
    assert refutation(Problem(problem.obj, problem.fixed_contacts, ordered, problem.mu,
                              problem.m))[0] is None


def test_time_budget_ends_the_search():
    result = plan(auto_request(time_budget_s=1e-6))
    assert result['status'] == 'no_solution' and result['grasps'] == []
    counts = result['face_choice']
    assert counts['budget_exhausted'] and counts['considered'] < counts['tuples']
    assert 'time budget' in result['message']


@pytest.mark.parametrize('mesh, k', [('cylinder.stl', 3), ('l_block.obj', 4),
                                     ('tetrahedron.off', 3), ('two_boxes_overlap.obj', 3)])
def test_examples_auto_grasps_confirmed_and_counted(mesh, k):
    result = plan(auto_request(mesh_path=str(ROOT / 'examples' / mesh), free_fingers=k,
                               max_grasps=3))
    assert result['status'] == 'ok', result['message']
    counts = result['face_choice']
    assert counts['considered'] >= counts['pruned'] + counts['solved']
    assert counts['ok'] >= len(result['grasps']) >= 1
    for grasp in result['grasps']:
        assert len(grasp['faces']) == k
        assert grasp_verdict(result, grasp['contacts']).form_closure
