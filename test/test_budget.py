"""
Specification of the work budget (``budget``, the request field ``work_budget``): a search bounded
by units of deterministic work stops at the same place every time, says that the work budget
ended it, and keeps ``time_budget_s`` as the safety net.
"""

import doctest
import json
from pathlib import Path

import pytest

from formclosure_core import budget
from formclosure_core.budget import Budget, metered, safety_clock, spend
from formclosure_core.documents.batch import with_work_budget, WORK_UNITS_PER_SECOND
from formclosure_core.documents.plan import BUILTIN_DEFAULTS, plan, plan_text
from formclosure_core.errors import InvalidParameter
from formclosure_core.geometry.object_model import load_object
from formclosure_core.problem import Problem

ROOT = Path(__file__).resolve().parents[1]
CUBE_REQUEST = json.loads((ROOT / 'examples' / 'plan_cube.json').read_text())
CUBE_REQUEST['mesh_path'] = str(ROOT / CUBE_REQUEST['mesh_path'])
# three fingers from scratch on the L-block at low friction: no tuple closes within 30 units
L_BLOCK_AUTO = {'request_id': 'l', 'mesh_path': str(ROOT / 'examples' / 'l_block.obj'),
                'free_faces': 'auto', 'free_fingers': 3, 'max_grasps': 2,
                'friction_coefficient': 0.05, 'work_budget': 30}


def without_timings(result):
    """Return a result document without its timings (the only part that may differ)."""
    return {key: value for key, value in result.items() if key != 'timings'}


class FakeClock:
    """A clock that moves only when told (seconds)."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_budget_work_bound_ends_at_its_units_not_at_the_clock():
    clock = FakeClock()
    with metered() as meter, safety_clock(clock):
        bounded = Budget.start(1.0, work_budget=3)
        spend(2)
        assert not bounded.exhausted() and bounded.work_left() == 1
        spend(1)
        assert bounded.exhausted() and bounded.work_exhausted() and bounded.spent == 3
        assert bounded.ending('; time') == '; the work budget ended the search after 3 units'
    assert meter.units == 3 and budget.current_meter() is None


def test_budget_clock_is_the_safety_net_of_a_work_bound():
    clock = FakeClock()
    with metered(), safety_clock(clock):
        bounded = Budget.start(1.0, work_budget=10)
        clock.now = 1.5
        assert bounded.exhausted() and not bounded.work_exhausted()
        assert bounded.ending('; time') == '; time'


def test_budget_shares_divide_the_work_and_keep_the_deadline():
    clock = FakeClock()
    with metered(), safety_clock(clock):
        whole = Budget.start(2.0, work_budget=80)
        spend(20)
        half = whole.share(0.5)
        assert half.work_left() == 30 and half.deadline == whole.deadline
        assert whole.slot(2.0, 80, 8) == (2.0, 10)
        spend(55)
        assert whole.slot(2.0, 80, 8) == (2.0, 5)  # at most what is left
        spend(5)
        assert whole.slot(2.0, 80, 8) is None


def test_budget_without_work_bound_shares_the_time():
    clock = FakeClock()
    with safety_clock(clock):
        timed = Budget.start(2.0)
        clock.now = 1.0
        assert timed.share(0.5).deadline == 1.5 and timed.slot(2.0, None, 8) == (0.25, None)
        assert timed.kind == 'time' and not timed.exhausted()


def test_budget_nested_scopes_share_one_meter():
    with metered() as outer:
        spend(1)
        with metered() as inner:
            spend(2)
        assert inner is outer and outer.units == 3
    spend(5)  # outside a scope: counted nowhere
    assert outer.units == 3


def test_budget_work_bound_outside_a_scope_refused():
    with pytest.raises(RuntimeError, match='metered'):
        Budget.start(1.0, work_budget=5)


def test_work_budget_small_auto_search_stops_with_the_work_message_same_twice():
    first, second = plan(L_BLOCK_AUTO), plan(L_BLOCK_AUTO)
    assert first['status'] == 'no_solution', first['message']
    units = first['face_choice']['work_units']
    assert 30 <= units < 40 and first['face_choice']['budget_exhausted']
    assert first['message'].endswith(f'the work budget ended the search after {units} units')
    assert 'time budget' not in first['message']
    assert without_timings(first) == without_timings(second)


def test_work_budget_ends_the_paper_method_one_same_twice():
    request = {**CUBE_REQUEST, 'method': 'search', 'work_budget': 3}
    first, second = plan(request), plan(request)
    assert first['status'] == 'no_solution'
    assert '3 placements tested by the emptiness check' in first['message']
    assert first['message'].endswith('; the work budget ended the search after 3 units')
    assert without_timings(first) == without_timings(second)


def test_work_budget_large_enough_gives_the_time_budget_answer():
    # a time budget far beyond what the cube needs (about 10 ms), so that load cannot end it
    roomy = {**CUBE_REQUEST, 'time_budget_s': 60.0}
    timed, bounded = plan(roomy), plan({**roomy, 'work_budget': 1000})
    assert timed['status'] == bounded['status'] == 'ok'
    assert timed['contacts'] == bounded['contacts']
    assert timed['search'] == bounded['search']  # work_units counted either way
    assert timed['search']['work_units'] > 0


def test_work_budget_safety_net_the_time_budget_still_ends_a_search():
    request = {**L_BLOCK_AUTO, 'work_budget': 10 ** 9, 'time_budget_s': 1e-3}
    result = plan(request)
    assert result['status'] == 'no_solution'
    assert result['message'].endswith('; the time budget ended the search')


@pytest.mark.parametrize('value', [0, -1, -0.5, 2.5, 10 ** 9 + 1, 1e12, float('nan'),
                                   float('inf'), True, '100'])
def test_work_budget_out_of_range_is_invalid_request(value):
    result = plan({**CUBE_REQUEST, 'work_budget': value})
    assert result['error']['code'] == 'invalid_request'
    assert 'work_budget' in result['error']['message']


def test_work_budget_nan_in_json_text_is_invalid_request():
    text = json.dumps(CUBE_REQUEST)[:-1] + ', "work_budget": NaN}'
    assert plan_text(text)['error']['code'] == 'invalid_request'


@pytest.mark.parametrize('value, fragment', [(0, 'must be >= 1'), (10 ** 9 + 1, 'must be <='),
                                             (float('nan'), 'must be finite'),
                                             (2.5, 'must be an integer')])
def test_work_budget_problem_checks_the_table(value, fragment):
    cube = load_object(str(ROOT / 'examples' / 'cube.obj'))
    with pytest.raises(InvalidParameter, match=f'work_budget {fragment}'):
        Problem(cube, (), cube.faces[:3], 0.5, 4, work_budget=value)
    assert Problem(cube, (), cube.faces[:3], 0.5, 4, work_budget=5.0).work_budget == 5


def test_work_budget_batch_default_follows_the_time_budget_single_requests_have_none():
    assert BUILTIN_DEFAULTS['work_budget'] is None
    assert with_work_budget({})['work_budget'] == WORK_UNITS_PER_SECOND  # 1 s by default
    assert with_work_budget({'time_budget_s': 4})['work_budget'] == 4 * WORK_UNITS_PER_SECOND
    assert with_work_budget({'work_budget': 7}) == {'work_budget': 7}
    assert with_work_budget({'time_budget_s': -1}) == {'time_budget_s': -1}  # plan refuses it


def test_docstring_examples_run():
    assert doctest.testmod(budget).failed == 0
