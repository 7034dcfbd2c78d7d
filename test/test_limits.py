"""
One table of request-field ranges (``limits.FIELD_RANGES``): the schemas, the planner, the problem
and the node's parameters all answer from it, with the same reason for the same value.
"""

import copy
import json
from pathlib import Path

import pytest

import formclosure_core
from formclosure_core.documents.schemas import check_field_ranges, load_schema
from formclosure_core.errors import InvalidParameter
from formclosure_core.limits import check_field, FIELD_RANGES, Range
from formclosure_ros.parameters import check_parameter, SPEC_BY_NAME

ROOT = Path(__file__).resolve().parents[1]
REQUEST = json.loads((ROOT / 'examples' / 'plan_cube.json').read_text())
OUTSIDE = [('friction_coefficient', -0.1), ('friction_coefficient', 10.5), ('cone_edges', 2),
           ('cone_edges', 65), ('time_budget_s', 0.0), ('time_budget_s', 600.5)]
INSIDE = [('friction_coefficient', 0.0), ('friction_coefficient', 10.0), ('cone_edges', 3),
          ('cone_edges', 64), ('time_budget_s', 1e-3), ('time_budget_s', 600.0)]


@pytest.mark.parametrize('name, value', OUTSIDE)
def test_limits_same_reason_from_planner_and_parameters(name, value):
    reason = FIELD_RANGES[name].reason(value)
    assert reason is not None
    result = formclosure_core.plan({**REQUEST, name: value})
    assert result['error']['code'] == 'invalid_parameter'
    assert result['error']['message'] == f'{name} {reason}'
    assert check_parameter(name, value) == f'{name}: {reason}'


@pytest.mark.parametrize('name, value', INSIDE)
def test_limits_bounds_accepted_by_table_and_parameters(name, value):
    assert check_field(name, value) == value
    assert check_parameter(name, value) is None


@pytest.mark.parametrize('name', ['friction_coefficient', 'cone_edges', 'time_budget_s'])
def test_limits_node_parameter_uses_the_table(name):
    assert SPEC_BY_NAME[name].limits is FIELD_RANGES[name]


def test_limits_free_fingers_counted_from_free_faces():
    result = formclosure_core.plan({**REQUEST, 'free_faces': [0, 1, 2, 3, 4]})
    assert result['error']['code'] == 'invalid_parameter'
    message = result['error']['message']
    assert 'free fingers' in message and 'must be <= 4' in message


def test_limits_check_request_schema_states_the_table():
    properties = load_schema('check_request')['properties']
    for name in ('friction_coefficient', 'cone_edges'):
        limits = FIELD_RANGES[name].schema_keywords()
        assert {k: properties[name][k] for k in limits} == limits


def test_limits_grasp_request_schema_names_each_range():
    properties = load_schema('grasp_request')['properties']
    for name in ('friction_coefficient', 'cone_edges', 'time_budget_s'):
        assert FIELD_RANGES[name].text(name) in properties[name]['description']


def test_limits_schema_disagreeing_with_table_refused():
    schema = copy.deepcopy(load_schema('check_request'))
    schema['properties']['cone_edges']['maximum'] = 65
    with pytest.raises(ValueError, match='cone_edges'):
        check_field_ranges(schema, 'check_request')
    schema = copy.deepcopy(load_schema('grasp_request'))
    schema['properties']['time_budget_s']['description'] = 'Seconds, 0 < t <= 900.'
    with pytest.raises(ValueError, match='0 < time_budget_s <= 600'):
        check_field_ranges(schema, 'grasp_request')


@pytest.mark.parametrize('value, fragment', [(True, 'number'), ('3', 'number'),
                                             (float('nan'), 'finite'), (3.5, 'integer')])
def test_limits_range_refuses_non_numbers(value, fragment):
    with pytest.raises(InvalidParameter, match=fragment):
        Range(3, 64, integer=True).check('cone_edges', value)
