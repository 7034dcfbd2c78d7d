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
