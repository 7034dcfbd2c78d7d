"""Tests of the node's parameter specifications and validators (no node, no rclpy.init)."""

import math
from pathlib import Path

from formclosure_ros import parameters
from formclosure_ros.parameters import (check_combination, check_parameter, check_parameters,
                                        PlannerSettings, SPEC_BY_NAME, SPECS)
from hypothesis import given, settings, strategies as st
import pytest

ISSUE_NAMES = {'friction_coefficient', 'cone_edges', 'method', 'object_frame',
               'allowed_mesh_dirs', 'max_mesh_bytes', 'max_mesh_faces', 'time_budget_s',
               'max_queue', 'publish_markers'}
EXTRA_NAMES = {'solver_processes',  # beyond the issue's list: burst throughput on several cores
               'piece_gap',  # the assets issue (#12): default slit width joined
               'slip_tolerance',  # the contact-regions issue (#13)
               'solver_grace_s',  # issue 19: a deadline for the solver child processes
               'mesh_cache_bytes',  # issue 20: the mesh cache bounded by memory, not count
               'contact_regions',  # issue 20: answers without regions in 40 % less time
               'contact_model', 'torsional_friction',  # issue 23: contact models
               'robot_description_topic', 'joint_states_topic'}  # issue 21: hands


def complete(tmp_path, **changes):
    values = {spec.name: spec.default for spec in SPECS}
    values['allowed_mesh_dirs'] = [str(tmp_path)]
    values.update(changes)
    return values


def test_specs_issue_list_exactly_declared():
    assert {spec.name for spec in SPECS} == ISSUE_NAMES | EXTRA_NAMES
    assert [spec.name for spec in SPECS if spec.read_only] == [
        'solver_processes', 'robot_description_topic', 'joint_states_topic']
    assert all(spec.description.endswith('.') for spec in SPECS)


def test_specs_defaults_valid():
    for spec in SPECS:
        if spec.default is not None:
            assert check_parameter(spec.name, spec.default) is None, spec.name


def test_default_allowed_dirs_only_bundled_examples():
    dirs = parameters.default_allowed_dirs()
    assert len(dirs) == 1 and Path(dirs[0]).name == 'examples'
    assert (Path(dirs[0]) / 'cube.obj').is_file()
    assert check_parameter('allowed_mesh_dirs', dirs) is None


@pytest.mark.parametrize('name, value, fragment', [
    ('friction_coefficient', -0.1, 'must be >= 0.0'),
    ('friction_coefficient', math.nan, 'finite'),
    ('friction_coefficient', math.inf, 'finite'),
    ('friction_coefficient', 10.5, 'must be <= 10.0'),
    ('friction_coefficient', True, 'finite number'),
    ('friction_coefficient', '0.5', 'finite number'),
    ('cone_edges', 2, 'must be >= 3'),
    ('cone_edges', 65, 'must be <= 64'),
    ('cone_edges', 8.0, 'integer'),
    ('method', 'gradient', 'one of default, search, potential'),
    ('method', 3, 'string'),
    ('object_frame', '', 'non-empty'),
    ('object_frame', 'my frame', 'without spaces'),
    ('object_frame', '/object', 'leading slash'),
    ('allowed_mesh_dirs', [], 'at least one'),
    ('allowed_mesh_dirs', ['/no/such/folder/anywhere'], 'not an existing folder'),
    ('allowed_mesh_dirs', [''], 'not an existing folder'),
    ('allowed_mesh_dirs', 'examples', 'list of strings'),
    ('max_mesh_bytes', 0, 'must be >= 1'),
    ('max_mesh_faces', 3, 'must be >= 4'),
    ('mesh_cache_bytes', 1000, 'must be >= 1048576'),
    ('mesh_cache_bytes', 1.5e9, 'must be an integer'),
    ('time_budget_s', 0.0, 'must be > 0.0'),
    ('time_budget_s', 601.0, 'must be <= 600.0'),
    ('max_queue', 0, 'must be >= 1'),
    ('solver_grace_s', 0.0, 'must be > 0.0'),
    ('solver_grace_s', 3601.0, 'must be <= 3600.0'),
    ('solver_grace_s', math.inf, 'finite'),
    ('publish_markers', 1, 'true or false'),
    ('no_such_parameter', 1, 'unknown parameter'),
])
def test_check_parameter_invalid_value_reason(name, value, fragment):
    reason = check_parameter(name, value)
    assert reason is not None
    assert reason.startswith(name + ': ')
    assert fragment in reason


@pytest.mark.parametrize('name, value', [
    ('friction_coefficient', 0.0), ('friction_coefficient', 1), ('friction_coefficient', 10.0),
    ('cone_edges', 3), ('cone_edges', 64), ('method', 'search'), ('method', 'potential'),
    ('object_frame', 'base_link'), ('max_mesh_bytes', 1), ('time_budget_s', 600.0),
    ('max_queue', 1), ('publish_markers', False), ('allowed_mesh_dirs', ['.']),
    ('solver_grace_s', 0.25), ('solver_grace_s', 3600.0),
])
def test_check_parameter_valid_value_none(name, value):
    assert check_parameter(name, value) is None


def test_check_parameters_two_invalid_both_reasons():
    reason = check_parameters({'cone_edges': 1, 'method': 'x', 'max_queue': 4})
    assert 'cone_edges' in reason and 'method' in reason and 'max_queue' not in reason


def test_check_parameters_all_valid_none(tmp_path):
    assert check_parameters(complete(tmp_path)) is None


@settings(max_examples=60, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True))
def test_check_parameter_friction_any_float_matches_range(value):
    valid = math.isfinite(value) and 0.0 <= value <= 10.0
    assert (check_parameter('friction_coefficient', value) is None) == valid


@settings(max_examples=60, deadline=None)
@given(st.integers(min_value=-10, max_value=200))
def test_check_parameter_cone_edges_any_int_matches_range(value):
    assert (check_parameter('cone_edges', value) is None) == (3 <= value <= 64)


def test_settings_from_mapping_resolves_dirs_and_defaults(tmp_path):
    link = tmp_path / 'link'
    link.symlink_to(tmp_path)
    s = PlannerSettings.from_mapping(complete(tmp_path, allowed_mesh_dirs=[str(link)],
                                              friction_coefficient=1, time_budget_s=2,
                                              solver_grace_s=3))
    assert s.allowed_mesh_dirs == (str(tmp_path.resolve()),)
    assert isinstance(s.friction_coefficient, float) and s.friction_coefficient == 1.0
    assert isinstance(s.solver_grace_s, float) and s.solver_grace_s == 3.0
    assert s.planner_defaults() == {'friction_coefficient': 1.0, 'cone_edges': 8,
                                    'method': 'default', 'time_budget_s': 2.0,
                                    'piece_gap': 1e-3, 'slip_tolerance': 0.0,
                                    'contact_model': 'point', 'torsional_friction': 0.0,
                                    'contact_regions': True}


def test_settings_from_mapping_invalid_raises_with_reason(tmp_path):
    with pytest.raises(ValueError, match='max_queue: must be >= 1'):
        PlannerSettings.from_mapping(complete(tmp_path, max_queue=0))


def test_settings_from_mapping_missing_raises(tmp_path):
    values = complete(tmp_path)
    del values['method']
    with pytest.raises(ValueError, match='missing: method'):
        PlannerSettings.from_mapping(values)


def test_specs_ranges_match_request_schema():
    """The node's ranges agree with the request schema's documented defaults."""
    from formclosure_core.documents.schemas import load_schema
    props = load_schema('grasp_request')['properties']
    for name in ('friction_coefficient', 'cone_edges', 'method', 'time_budget_s'):
        assert SPEC_BY_NAME[name].default == props[name]['default'], name


@pytest.mark.parametrize('values, fragment', [
    ({'contact_regions': False, 'slip_tolerance': 0.5}, 'refused: slip_tolerance 0.5 bounds'),
    ({'method': 'search', 'contact_model': 'soft'}, "refused: method 'search'"),
    ({'method': 'potential', 'contact_model': 'frictionless'}, "refused: method 'potential'"),
])
def test_combinations_that_refuse_every_request(values, fragment):
    reason = check_combination(values)
    assert fragment in reason and reason.startswith(('contact_regions: ', 'method: '))
    assert check_parameters(values) == reason


@pytest.mark.parametrize('values', [
    {'contact_regions': False, 'slip_tolerance': 0.0},
    {'contact_regions': True, 'slip_tolerance': 0.5},
    {'method': 'search', 'contact_model': 'point'}, {'method': 'default', 'contact_model': 'soft'},
    {'contact_regions': False}, {'method': 'search'},
])
def test_combinations_that_serve(values):
    assert check_combination(values) is None and check_parameters(values) is None


def test_settings_from_mapping_refuses_a_combination(tmp_path):
    with pytest.raises(ValueError, match='contact_regions: every request relying on these'):
        PlannerSettings.from_mapping(complete(tmp_path, contact_regions=False, slip_tolerance=0.1))
