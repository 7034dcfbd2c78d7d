"""Specification of the plan document layer: requests, results, defaults and every error code."""

import json
import logging
from pathlib import Path

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from formclosure_core.documents import schemas
from formclosure_core.documents.plan import BUILTIN_DEFAULTS, DEFAULT_FIELDS, error_result
from formclosure_core.documents.plan import merged_request, plan, plan_text
from formclosure_core.documents.request_problem import fixed_contact, problem_from_request
from formclosure_core.documents.schemas import load_schema, validate
from formclosure_core.errors import InvalidDocument, MeshTooLarge, PathNotAllowed
from formclosure_core.geometry.object_model import load_object
from formclosure_core.geometry.pieces import PieceRules

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / 'examples').glob('plan_*.json'))


@pytest.fixture(autouse=True)
def at_root(monkeypatch):
    """Run from the repository root: example mesh paths are relative to it."""
    monkeypatch.chdir(ROOT)


def cube_request(**fields):
    request = json.loads((ROOT / 'examples' / 'plan_cube.json').read_text())
    request.update(fields)
    return request


def with_two_valid_contacts(first):
    """
    Return ``[first]`` and the bundled cube request's last two fixed contacts (valid ones).

    A request needs three contacts (two point contacts are refused before the mesh is loaded),
    so a test of a bad first contact keeps two good ones beside it and the free finger.
    """
    return [first] + cube_request()['fixed_contacts'][1:]


def assert_result(document):
    validate(document, 'grasp_result')
    return document


def assert_error(document, code):
    assert_result(document)
    assert document['status'] == 'error' and not document['form_closure']
    assert document['error']['code'] == code, document['error']
    assert document['message'] and document['contacts'] == []
    return document


@pytest.mark.parametrize('path', EXAMPLES, ids=lambda p: p.name)
def test_plan_examples_ok_and_valid(path):
    request = json.loads(path.read_text())
    validate(request, 'grasp_request')
    result = assert_result(plan(request))
    assert result['status'] == 'ok' and result['form_closure'], result['message']
    assert json.loads(json.dumps(result, allow_nan=False)) == result  # strict JSON
    assert result['request_id'] == request['request_id']
    assert result['frame_id'] == request['frame_id']
    fixed = request.get('fixed_contacts', [])
    roles = [c['role'] for c in result['contacts']]
    assert roles == ['fixed'] * len(fixed) + ['free'] * len(request['free_faces'])
    assert [c['finger'] for c in result['contacts']] == list(range(len(roles)))
    for given, contact in zip(fixed, result['contacts']):
        if 'position' in given:  # else a finger's pad (test_hand_planning)
            assert contact['position'] == pytest.approx(given['position'])
    for contact in result['contacts']:
        normal, inward = np.array(contact['normal']), np.array(contact['inward_normal'])
        axis = np.array(contact['lambda1_axis'])
        np.testing.assert_allclose(normal, -inward)
        assert np.linalg.norm(axis) == pytest.approx(1.0) and abs(axis @ inward) < 1e-12
    assert set(result['quality']) >= {'lp_margin', 'epsilon', 'u', 'objective'}
    assert result['quality']['lp_margin'] > 0.0
    assert {'total_s', 'load_s', 'solve_s', 'verify_s'} <= set(result['timings'])


def test_plan_cube_free_finger_on_selected_face_with_lambda():
    result = plan(cube_request())
    free = result['contacts'][-1]
    assert free['face'] == 1 and free['position'][1] == pytest.approx(-2.0)
    assert free['normal'] == pytest.approx([0.0, -1.0, 0.0])
    # lambda is the position in the face frame: origin (-2, -2, -2), axes x and z
    assert free['lambda'] == pytest.approx([free['position'][0] + 2, free['position'][2] + 2])
    assert result['units'].startswith('mesh units')
    assert result['friction_coefficient'] == 0.3 and result['cone_edges'] == 8


def test_plan_defaults_fill_missing_fields_and_request_overrides():
    request = cube_request()
    del request['friction_coefficient']
    low = plan(request, defaults={'friction_coefficient': 0.0, 'time_budget_s': 0.3})
    assert low['friction_coefficient'] == 0.0 and low['status'] in ('infeasible', 'no_solution')
    request['friction_coefficient'] = 0.3
    high = plan(request, defaults={'friction_coefficient': 0.0})
    assert high['friction_coefficient'] == 0.3 and high['status'] == 'ok'


def test_plan_unknown_default_is_invalid_parameter():
    assert_error(plan(cube_request(), defaults={'mesh_path': 'x'}), 'invalid_parameter')


def test_plan_uses_given_mesh_loader_and_center_override():
    calls = []

    def loader(path, scale, *, rules, link):
        calls.append((path, scale, rules, link))
        return load_object(path, scale, rules=rules, link=link)
    result = plan(cube_request(center_of_mass=[0.1, 0.0, 0.0], piece_gap=0.002),
                  mesh_loader=loader)
    assert calls == [('examples/cube.obj', 2.0, PieceRules(piece_gap=0.002), None)]
    assert result['center_of_mass'] == [0.1, 0.0, 0.0]


def test_merged_request_schema_shape_makes_one_validation_enough():
    # merged_request validates only the merged request; that covers the document because the
    # schema checks each top-level property on its own and no default field is required
    schema = load_schema('grasp_request')
    assert not set(DEFAULT_FIELDS) & set(schema['required'])
    assert set(BUILTIN_DEFAULTS) == set(DEFAULT_FIELDS) <= set(schema['properties'])
    combining = {'if', 'then', 'else', 'allOf', 'anyOf', 'oneOf', 'not', 'dependentRequired',
                 'dependentSchemas', 'dependencies', 'patternProperties', 'propertyNames',
                 'minProperties', 'maxProperties', 'unevaluatedProperties'}
    assert not combining & set(schema)


def test_merged_request_valid_document_validated_once(monkeypatch):
    calls = []
    original = schemas.validate

    def counting(document, name):
        calls.append(name)
        return original(document, name)
    monkeypatch.setattr(schemas, 'validate', counting)
    request = merged_request(cube_request(), {'method': 'search'})
    assert calls == ['grasp_request']
    assert request['method'] == 'default' and request['objective'] == 'com_projection'


@pytest.mark.parametrize('document, defaults, error', [
    (cube_request(cone_edges='eight'), None, InvalidDocument),
    (cube_request(cone_edges='eight'), {'mesh_path': 'x'}, InvalidDocument),
    ([1, 2], None, InvalidDocument),
    ({k: v for k, v in cube_request().items() if k != 'friction_coefficient'},
     {'friction_coefficient': 'high'}, InvalidDocument),
    (cube_request(), {'mesh_path': 'x'}, ValueError),
])
def test_merged_request_bad_document_reported_before_bad_defaults(document, defaults, error):
    with pytest.raises(error) as caught:
        merged_request(document, defaults)
    if error is InvalidDocument:
        assert 'grasp_request' in str(caught.value)
    else:
        assert 'defaults may only set' in str(caught.value)


def test_problem_fixed_contacts_one_nearest_query_same_as_one_by_one():
    obj = load_object(ROOT / 'examples' / 'cube.obj', 2.0)
    top = obj.select_face({'normal': [0.0, 1.0, 0.0], 'point': [0.0, 2.0, 0.0]}).index
    request = merged_request(cube_request(fixed_contacts=[
        {'position': [2.0, 1.5, 1.5]}, {'position': [0.2, 2.0, -1.5], 'face': top},
        {'position': [-0.5, -0.5, 2.0], 'normal': [0.0, 0.0, 1.0]},
        {'position': [2.0, 2.0, 2.0]}]))
    problem = problem_from_request(request, obj)
    for i, (entry, contact) in enumerate(zip(request['fixed_contacts'], problem.fixed_contacts)):
        alone = fixed_contact(obj, entry, i)
        assert contact.face == alone.face
        for a, b in ((contact.position, alone.position), (contact.lam, alone.lam),
                     (contact.inward_normal, alone.inward_normal),
                     (contact.first_tangent, alone.first_tangent)):
            np.testing.assert_array_equal(a, b)


def test_plan_error_document_is_a_valid_result():
    assert_error(error_result('r', 'busy', 'queue full', 'object'), 'busy')
    assert error_result('r', 'busy', 'queue full', 'object')['frame_id'] == 'object'


@pytest.mark.parametrize('document', [
    [1, 2],
    {'request_id': 'r'},
    {'request_id': 'r', 'mesh_path': 'examples/cube.obj', 'free_faces': []},
    {'request_id': 'r', 'mesh_path': 'examples/cube.obj', 'free_faces': ['top']},
    {'request_id': 'r', 'mesh_path': 'examples/cube.obj', 'free_faces': [0], 'colour': 'red'},
    {'request_id': 'r', 'mesh_path': 'examples/cube.obj', 'free_faces': [0], 'method': 'fast'},
])
def test_plan_malformed_document_invalid_request(document):
    result = assert_error(plan(document), 'invalid_request')
    assert result['request_id'] == (document.get('request_id', '') if isinstance(document, dict)
                                    else '')


@pytest.mark.parametrize('text', ['{"request_id": "r", ', '{"request_id": "r", "x": NaN}',
                                  '[Infinity]'])
def test_plan_text_bad_json_invalid_request(text):
    result = assert_error(plan_text(text), 'invalid_request')
    assert result['request_id'] == ''


def test_plan_text_parses_and_plans():
    result = assert_result(plan_text((ROOT / 'examples' / 'plan_cube.json').read_text()))
    assert result['status'] == 'ok'


def test_plan_missing_mesh_mesh_not_found():
    assert_error(plan(cube_request(mesh_path='examples/no_such_mesh.obj')), 'mesh_not_found')


def test_plan_garbage_mesh_mesh_error(tmp_path):
    garbage = tmp_path / 'garbage.obj'
    garbage.write_text('this is not a mesh\n')
    assert_error(plan(cube_request(mesh_path=str(garbage))), 'mesh_error')


@pytest.mark.parametrize('error, code', [(PathNotAllowed('outside'), 'path_not_allowed'),
                                         (MeshTooLarge('too big'), 'mesh_too_large')])
def test_plan_loader_errors_keep_their_codes(error, code):
    def loader(path, scale, **options):
        raise error
    assert_error(plan(cube_request(), mesh_loader=loader), code)


def test_plan_unexpected_exception_internal_error_logged(caplog):
    def loader(path, scale, **options):
        raise RuntimeError('disk on fire')
    with caplog.at_level(logging.ERROR, logger='formclosure_core.documents.plan'):
        result = assert_error(plan(cube_request(), mesh_loader=loader), 'internal_error')
    assert 'disk on fire' in result['error']['message']
    assert any(record.exc_info for record in caplog.records)


@pytest.mark.parametrize('fields', [
    {'free_faces': [6]},
    {'free_faces': [-1]},
    {'free_faces': [{'normal': [0.6, 0.8, 0.0], 'point': [0.0, 0.0, 0.0]}]},
    {'fixed_contacts': with_two_valid_contacts({'position': [2.0, 0.0, 0.0], 'face': 17})},
])
def test_plan_unknown_face(fields):
    result = assert_error(plan(cube_request(**fields)), 'unknown_face')
    assert 'face' in result['message']


def test_plan_selector_between_parallel_faces_is_unknown_naming_the_nearest():
    request = json.loads((ROOT / 'examples' / 'plan_l_block.json').read_text())
    request['free_faces'] = [{'normal': [0.0, 1.0, 0.0], 'point': [1.0, 1.5, 0.5]}]
    result = assert_error(plan(request), 'unknown_face')
    assert 'lies on the plane of point [1.0, 1.5, 0.5]' in result['message']
    assert 'nearest face with that normal is' in result['message']


def test_plan_ambiguous_selector_lists_candidates(tmp_path):
    import trimesh
    boxes = [trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]]),
             trimesh.creation.box(bounds=[[2, 0, 0], [3, 1, 1]])]  # two shells, tops coplanar
    path = tmp_path / 'two_shells.obj'
    trimesh.util.concatenate(boxes).export(path)
    tops = sorted(f.index for f in load_object(path).faces if f.normal[2] > 0.5)
    request = {'request_id': 'tie', 'mesh_path': str(path),
               'fixed_contacts': [{'position': [0.0, 0.5, 0.5]}, {'position': [3.0, 0.5, 0.5]},
                                  {'position': [0.5, 0.0, 0.5]}],
               'free_faces': [{'normal': [0.0, 0.0, 1.0], 'point': [1.5, 0.5, 1.0]}]}
    result = assert_error(plan(request), 'ambiguous_face')
    assert f'faces {tops}' in result['message']


@pytest.mark.parametrize('contact', [
    {'position': [0.0, 0.0, 0.0]},
    {'position': [2.5, 0.0, 0.0]},
    {'position': [2.0, 0.0, 0.0], 'face': 1},
])
def test_plan_contact_off_surface(contact):
    result = assert_error(plan(cube_request(fixed_contacts=with_two_valid_contacts(contact))),
                          'contact_off_surface')
    assert 'fixed_contacts[0]' in result['message']


@pytest.mark.parametrize('fields, words', [
    ({'friction_coefficient': -0.1}, 'friction_coefficient'),
    ({'cone_edges': 2}, 'cone_edges'),
    ({'cone_edges': 65}, 'cone_edges'),
    ({'free_faces': [0, 1, 2, 3, 4]}, 'free fingers'),
    ({'time_budget_s': 0.0}, 'time_budget_s'),
    ({'fixed_contacts': with_two_valid_contacts({'position': [2.0, 0.0, 0.0],
                                                 'normal': [2.0, 0.0, 0.0]})}, 'unit'),
    ({'free_faces': [{'normal': [0.0, -0.5, 0.0], 'point': [0.0, -2.0, 0.0]}]}, 'unit'),
])
def test_plan_bad_parameter_invalid_parameter(fields, words):
    result = assert_error(plan(cube_request(**fields)), 'invalid_parameter')
    assert words in result['message']


def test_result_schema_error_codes_match_error_schema():
    codes = load_schema('grasp_result')['properties']['error']['properties']['code']['enum']
    assert codes == load_schema('error')['properties']['error']['properties']['code']['enum']


def test_plan_request_schema_describes_units_and_normals():
    schema = load_schema('grasp_request')
    assert 'OUTWARD' in schema['description'] and 'mesh units' in schema['description']
    result = load_schema('grasp_result')
    assert 'inward_normal' in result['description']


def test_plan_center_override_recomputes_length_and_drops_surface_warning():
    request = json.loads((ROOT / 'examples' / 'plan_prism_open.json').read_text())
    given = plan(request)
    loaded = load_object(request['mesh_path'], 1.0, request['center_of_mass'])
    assert given['characteristic_length'] == pytest.approx(loaded.characteristic_length)
    assert list(loaded.warnings) == given['warnings']
    assert not any('centroid of the surface' in w for w in given['warnings'])
    del request['center_of_mass']
    default = plan(request)
    assert any('centroid of the surface' in w for w in default['warnings'])


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10)
    | st.floats(-5, 5, allow_nan=False) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner,
                                                                  max_size=3),
    max_leaves=8)
FIELDS = sorted(load_schema('grasp_request')['properties'])


@settings(max_examples=40, deadline=None)
@given(base=st.booleans(), changes=st.dictionaries(st.sampled_from(FIELDS), JSON_VALUES,
                                                   max_size=3))
def test_plan_any_document_answers_with_a_valid_result(base, changes):
    document = cube_request(time_budget_s=0.2) if base else {}
    document.update(changes)
    result = assert_result(plan(document))
    assert result['status'] in ('ok', 'no_solution', 'infeasible', 'error')
    assert (result['status'] == 'ok') == result['form_closure']


def _cube_request(**changes):
    request = {'request_id': 'cap', 'mesh_path': str(ROOT / 'examples' / 'cube.obj'),
               'fixed_contacts': [{'position': [1.0, 0.1, 0.2]},
                                  {'position': [-1.0, -0.2, 0.1]},
                                  {'position': [0.1, -1.0, -0.3]}],
               'free_faces': [{'normal': [0.0, 1.0, 0.0], 'point': [0.0, 1.0, 0.0]}]}
    request.update(changes)
    return request


@pytest.mark.parametrize('changes, fragment', [
    ({'cone_edges': 64, 'free_faces': [0, 1, 2, 3], 'fixed_contacts': [
        {'position': [1.0, 0.1 * k, 0.2]} for k in range(-1, 2)]}, 'exceed 256'),
    ({'cone_edges': 32, 'method': 'search'}, "use method 'default'"),
    ({'cone_edges': 32, 'method': 'potential'}, "use method 'default'"),
])
def test_plan_too_many_wrenches_invalid_parameter(changes, fragment):
    result = plan(_cube_request(**changes))
    assert result['status'] == 'error' and result['error']['code'] == 'invalid_parameter'
    assert fragment in result['error']['message']


@pytest.mark.parametrize('normal', [[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
def test_plan_fixed_contact_normal_not_outward_invalid_parameter(normal):
    request = _cube_request()
    request['fixed_contacts'][0]['normal'] = normal  # contact inside face x = +1
    result = plan(request)
    assert result['status'] == 'error' and result['error']['code'] == 'invalid_parameter'
    assert 'not an outward normal' in result['error']['message']
