"""Specification of schema loading and strict JSON parsing (shared by CLI, API and node)."""

import json
from pathlib import Path

import pytest

from formclosure_core.documents import schemas
from formclosure_core.errors import InvalidDocument


ROOT = Path(__file__).resolve().parents[1]


def test_schema_dir_every_schema_valid_draft_2020_12():
    names = sorted(p.name.split('.')[0] for p in schemas.schema_dir().glob('*.schema.json'))
    assert {'check_request', 'check_result', 'error', 'faces_result', 'grasp_request',
            'grasp_result'} <= set(names)
    for name in names:
        assert schemas.load_schema(name)['$schema'].endswith('2020-12/schema')


@pytest.mark.parametrize('text', ['{"a": NaN}', '{"a": Infinity}', '{"a": -Infinity}', '{',
                                  '[' * 100000, b'\xff\xfe{}'])
def test_parse_json_rejects_non_json_with_invalid_document(text):
    with pytest.raises(InvalidDocument, match='not JSON'):
        schemas.parse_json(text)


def test_parse_json_rejects_overflowing_number():
    with pytest.raises(InvalidDocument, match='overflows'):
        schemas.parse_json('{"options": {"radius_step": 1e400}}')


def test_parse_json_plain_document_roundtrip():
    assert schemas.parse_json(json.dumps({'a': [1, 2.5]})) == {'a': [1, 2.5]}


def test_validate_reports_path_of_violation():
    with pytest.raises(InvalidDocument, match='contacts/0/position'):
        schemas.validate({'contacts': [{'position': [0, 0]}]}, 'check_request')


def test_example_documents_valid():
    for path in sorted((ROOT / 'examples').glob('plan_*.json')):
        schemas.validate(json.loads(path.read_text()), 'grasp_request')
    schemas.validate(json.loads((ROOT / 'examples' / 'check_cube.json').read_text()),
                     'check_request')


def test_every_in_process_result_of_the_suite_is_validated():
    # conftest wraps the document functions: a result that is not valid JSON for its schema
    # fails the test that produced it, whatever that test asserts
    from formclosure_core.documents import check as check_module, plan as plan_module
    import formclosure_core
    assert plan_module.plan.validates == 'grasp_result'
    assert check_module.check.validates == 'check_result'
    assert formclosure_core.plan is plan_module.plan and formclosure_core.check is check_module.check


@pytest.mark.parametrize('field, value', [('center_of_mass', [1e300, 0.0, 0.0]),
                                          ('center_of_mass', [0.0, -2e9, 0.0]),
                                          ('mesh_scale', 1e300)])
def test_huge_magnitudes_are_invalid_requests(field, value):
    from formclosure_core import plan
    request = {'request_id': 'huge', 'mesh_path': str(ROOT / 'examples' / 'cube.obj'),
               'fixed_contacts': [{'position': [1.0, 0.0, 0.0]}], 'free_faces': [0, 1, 2],
               field: value}
    answer = plan(request)
    assert answer['status'] == 'error' and answer['error']['code'] == 'invalid_request'
    json.dumps(answer, allow_nan=False)


def test_check_without_mesh_refuses_huge_centre_of_mass():
    from formclosure_core import check
    answer = check({'contacts': [{'position': [1.0, 0.0, 0.0], 'normal': [1.0, 0.0, 0.0]}],
                    'center_of_mass': [1e300, 0.0, 0.0]})
    assert answer['error']['code'] == 'invalid_request'


def test_a_non_finite_result_becomes_internal_error():
    from formclosure_core.documents.plan import finite_answer
    answer = finite_answer({'request_id': 'r', 'status': 'ok', 'quality': {'u': float('inf')}},
                           'r')
    assert answer['status'] == 'error' and answer['error']['code'] == 'internal_error'
    assert '/quality/u' in answer['error']['message']
