"""Specification of the check and faces documents (formclosure_core.check / faces)."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest

import formclosure_core
from formclosure_core.documents import schemas

ROOT = Path(__file__).resolve().parents[1]
CUBE = str(ROOT / 'examples' / 'cube.obj')
CLOSURE_DOC = {
    'request_id': 'r1', 'mesh_path': CUBE, 'friction_coefficient': 0.5, 'cone_edges': 8,
    'contacts': [{'position': [0.0, 0.6, 1.0]}, {'position': [-0.4, -0.5, 1.0]},
                 {'position': [-0.2, 0.1, -1.0], 'normal': [0.0, 0.0, -1.0]}],
}


def _doc(**changes):
    document = copy.deepcopy(CLOSURE_DOC)
    document.update(changes)
    return document


def _error_code(result):
    schemas.validate(result, 'error')
    return result['error']['code']


def test_check_three_contacts_on_cube_mesh_closure():
    result = formclosure_core.check(_doc())
    schemas.validate(result, 'check_result')
    assert result['form_closure'] is True and result['request_id'] == 'r1'
    assert result['lp_margin'] > 0 and result['epsilon'] > 0 and result['rank'] == 6
    np.testing.assert_allclose(result['center_of_mass'], [0, 0, 0], atol=1e-12)
    centroid = np.mean([c['position'] for c in CLOSURE_DOC['contacts']], axis=0)
    assert result['u'] == pytest.approx(float(centroid @ centroid))
    for contact in result['contacts']:
        np.testing.assert_allclose(contact['inward_normal'], -np.asarray(contact['normal']))
    # normals taken from the mesh point outward from the top face
    np.testing.assert_allclose(result['contacts'][0]['normal'], [0, 0, 1], atol=1e-12)


def test_check_two_contacts_not_closure_zero_epsilon():
    result = formclosure_core.check(_doc(contacts=CLOSURE_DOC['contacts'][:2]))
    schemas.validate(result, 'check_result')
    assert result['form_closure'] is False and result['epsilon'] == 0.0


def test_check_without_mesh_uses_given_normals():
    document = _doc(center_of_mass=[0, 0, 0], contacts=[
        {'position': c['position'], 'normal': [0, 0, 1.0 if c['position'][2] > 0 else -1.0]}
        for c in CLOSURE_DOC['contacts']])
    del document['mesh_path']
    result = formclosure_core.check(document)
    schemas.validate(result, 'check_result')
    assert result['form_closure'] is True
    assert result['contacts'][0]['face'] is None


@pytest.mark.parametrize('changes, code', [
    ({'mesh_path': 'no/such/mesh.stl'}, 'mesh_not_found'),
    ({'contacts': [{'position': [0.0, 0.0, 1.5]}]}, 'contact_off_surface'),
    ({'friction_coefficient': -0.1}, 'invalid_request'),
    ({'cone_edges': 2}, 'invalid_request'),
    ({'contacts': []}, 'invalid_request'),
    ({'unknown_field': 1}, 'invalid_request'),
    ({'contacts': [{'position': [0.0, 0.6, 1.0], 'normal': [0, 0, 2.0]}]}, 'invalid_parameter'),
    ({'friction_coefficient': float('nan')}, 'invalid_parameter'),
    ({'cone_edges': 64, 'contacts': CLOSURE_DOC['contacts'] * 2}, 'invalid_parameter'),
])
def test_check_bad_input_error_document(changes, code):
    result = formclosure_core.check(_doc(**changes))
    assert _error_code(result) == code
    assert result['request_id'] == 'r1' and result['error']['message']


def test_check_without_mesh_or_normals_error():
    document = _doc()
    del document['mesh_path']
    assert _error_code(formclosure_core.check(document)) == 'invalid_parameter'


def test_check_not_a_dict_error():
    assert _error_code(formclosure_core.check([1, 2, 3])) == 'invalid_request'


def test_faces_cube_document_valid():
    document = formclosure_core.list_faces(CUBE)
    schemas.validate(document, 'faces_result')
    assert len(document['faces']) == 6
    assert sum(f['area'] for f in document['faces']) == pytest.approx(24.0)
    json.dumps(document)  # plain JSON types only


def test_faces_missing_mesh_error():
    assert _error_code(formclosure_core.list_faces('missing.obj')) == 'mesh_not_found'


@pytest.mark.parametrize('normal', [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
def test_check_normal_not_outward_at_contact_invalid_parameter(normal):
    # contact inside face x = +1: only (1, 0, 0) is an outward normal there
    document = _doc(contacts=[{'position': [1.0, 0.2, 0.3], 'normal': normal}])
    result = formclosure_core.check(document)
    assert _error_code(result) == 'invalid_parameter'
    assert 'not an outward normal' in result['error']['message']


def test_check_normal_on_edge_may_lie_between_faces():
    s = np.sqrt(0.5)
    document = _doc(contacts=[{'position': [1.0, 1.0, 0.3], 'normal': [s, s, 0.0]}])
    result = formclosure_core.check(document)
    schemas.validate(result, 'check_result')
    np.testing.assert_allclose(result['contacts'][0]['inward_normal'], [-s, -s, 0.0])


def test_public_names_all_resolve_and_unknown_names_raise():
    for name in formclosure_core.__all__:
        assert getattr(formclosure_core, name) is not None, name
    assert formclosure_core.plan is formclosure_core.documents.plan.plan
    with pytest.raises(AttributeError, match='no attribute'):
        formclosure_core.not_a_public_name  # noqa: B018
