"""Specification of schema loading and strict JSON parsing (shared by CLI, API and node)."""

import json
from pathlib import Path

from hypothesis import given, settings, strategies as st
import numpy as np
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


def _sample_documents():
    """Return (schema name, document) pairs of every kind: examples, and answers to them."""
    import formclosure_core
    examples = Path(__file__).resolve().parents[1] / 'examples'
    pairs = []
    for path in sorted(examples.glob('plan_*.json')):
        request = json.loads(path.read_text())
        request['mesh_path'] = str(examples / Path(request['mesh_path']).name)
        pairs += [('grasp_request', request), ('grasp_result', formclosure_core.plan(request))]
    cube = str(examples / 'cube.obj')
    check = {'mesh_path': cube, 'contacts': [{'position': [1.0, 0.0, 0.0]},
                                             {'position': [-1.0, 0.2, 0.1]}]}
    pairs += [('check_request', check), ('check_result', formclosure_core.check(check)),
              ('faces_result', formclosure_core.list_faces(cube)),
              ('error', {'error': {'code': 'mesh_error', 'message': 'x'}})]
    return pairs


SAMPLES = _sample_documents()
ODD_VALUES = [None, True, False, 0, -1, 2, 4.0, 0.5, -1e-300, 1e12, 'x', '', [], [0.0], [1, 2, 3],
              {}, {'index': 0}, [[0.0, 0.0, 1.0]]]


def _paths(document, prefix=()):
    """Return the paths (key and index tuples) of every value in a JSON document."""
    out = [prefix]
    if isinstance(document, dict):
        for key, value in document.items():
            out += _paths(value, prefix + (key,))
    elif isinstance(document, list):
        for k, value in enumerate(document):
            out += _paths(value, prefix + (k,))
    return out


def _mutated(document, path, action, value):
    """Return a deep copy with the value at ``path`` replaced, removed, or given a new key."""
    import copy
    out = copy.deepcopy(document)
    if not path:
        return value if action == 'replace' else out
    parent = out
    for step in path[:-1]:
        parent = parent[step]
    if action == 'replace':
        parent[path[-1]] = value
    elif action == 'remove':
        del parent[path[-1]]
    elif isinstance(parent[path[-1]], dict):
        parent[path[-1]]['no_such_field'] = value
    return out


@given(st.data())
@settings(max_examples=400, deadline=None)
def test_validate_fast_screen_and_jsonschema_agree_on_mutated_documents(data):
    name, document = data.draw(st.sampled_from(SAMPLES))
    path = data.draw(st.sampled_from(_paths(document)))
    action = data.draw(st.sampled_from(['replace', 'remove', 'add']))
    value = data.draw(st.sampled_from(ODD_VALUES))
    mutated = _mutated(document, path, action, value)
    valid = not list(schemas._validator(name).iter_errors(mutated))
    before = json.dumps(mutated, sort_keys=True)
    assert schemas.fast_accepts(mutated, name) == valid, (name, path, action, value)
    assert json.dumps(mutated, sort_keys=True) == before  # the screen writes nothing in


def test_validate_fast_screen_accepts_every_sample_and_errors_stay_jsonschemas():
    for name, document in SAMPLES:
        before = json.dumps(document, sort_keys=True)
        assert schemas.fast_accepts(document, name), name
        assert json.dumps(document, sort_keys=True) == before, name  # no defaults written in
    request = dict(SAMPLES[0][1], cone_edges='four')
    with pytest.raises(InvalidDocument, match="at cone_edges: 'four' is not of type 'integer'"):
        schemas.validate(request, 'grasp_request')


def test_schemas_use_only_keywords_both_validators_read_alike():
    with pytest.raises(ValueError, match="keyword 'prefixItems' at #/properties/a"):
        schemas.check_keywords({'properties': {'a': {'prefixItems': []}}}, 'test')
    for name in ('grasp_request', 'grasp_result', 'check_request', 'check_result', 'error',
                 'faces_result'):
        schemas.check_keywords(schemas.load_schema(name), name)


@pytest.mark.parametrize('expected, document', [
    (None, {'a': [1.0, 2.0], 'b': {'c': (3.0, 4)}, 'd': 'nan', 'e': None}),
    ('(document)/quality/epsilon', {'quality': {'epsilon': float('nan'), 'u': 1.0}}),
    ('(document)/a/1/1', {'a': [1.0, [2.0, float('inf')]]}),
    ('(document)/a/2', {'a': [1e308, 1e308, float('nan')]}),  # the sum overflows first
    (None, {'a': [1e308, 1e308]}),  # overflows as a sum, every element finite
    ('(document)/0', [float('-inf')]),
    ('(document)/x/2', {'x': [1.0, 2, float('nan')]}),  # an int among the floats
    # values JSON has no form for do not hide a non-finite number, nor make one up
    ('(document)/b', {'a': np.int64(1), 'b': np.float64('nan')}),
    (None, {'a': {1, 2}, 'b': np.float64(1.0)}),
])
def test_non_finite_path_names_the_first_non_finite_number(expected, document):
    assert schemas.non_finite_path(document) == expected
