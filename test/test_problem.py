"""Specification of the synthesis data types: Contact, Problem, Result, Status."""

from pathlib import Path

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from formclosure_core.documents.schemas import load_schema
from formclosure_core.errors import InvalidParameter
from formclosure_core.geometry.object_model import load_object
from formclosure_core.problem import Contact, MAX_FREE_FINGERS, Problem, Quality, Result
from formclosure_core.problem import all_finite, ContactRegion, Regions, SearchStats, Status
from formclosure_core.problem import SMALL_ARRAY

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def cube():
    return load_object(ROOT / 'examples' / 'cube.obj')


def contact(position=(1.0, 0.0, 0.0), normal=(-1.0, 0.0, 0.0), tangent=(0.0, 1.0, 0.0)):
    return Contact(position, normal, 0, (0.5, 0.5), tangent)


def test_contact_arrays_read_only_and_normalized():
    c = Contact([1.0, 0.2, 0.0], [-1.0005, 0.0, 0.0], 3, [0.5, 0.25], [0.1, 1.0, 0.0])
    assert np.linalg.norm(c.inward_normal) == pytest.approx(1.0, abs=1e-15)
    assert c.first_tangent @ c.inward_normal == pytest.approx(0.0, abs=1e-15)
    assert c.first_tangent.tolist() == pytest.approx([0.0, 1.0, 0.0])
    assert c.normal.tolist() == pytest.approx([1.0, 0.0, 0.0])
    for array in (c.position, c.inward_normal, c.lam, c.first_tangent):
        with pytest.raises(ValueError):
            array[0] = 7.0
    assert c.face == 3 and isinstance(c.face, int)


@settings(max_examples=200, deadline=None)
@given(size=st.integers(0, 2 * SMALL_ARRAY), seed=st.integers(0, 2**32 - 1),
       odd=st.sampled_from([np.nan, np.inf, -np.inf, 1e308, None]))
def test_all_finite_same_as_numpy_on_small_and_large_arrays(size, seed, odd):
    """The Python-float path (small arrays) and numpy's answer alike, NaN and +-inf anywhere."""
    rng = np.random.default_rng(seed)
    array = rng.normal(scale=1e3, size=size)
    if odd is not None and size:
        array[rng.integers(size, size=int(rng.integers(1, 3)))] = odd
    for shaped in (array, array.reshape(-1, 1), array[::-1]):
        assert all_finite(shaped) == bool(np.all(np.isfinite(shaped)))


def test_contact_input_not_aliased():
    position = np.array([1.0, 0.0, 0.0])
    c = Contact(position, [-1.0, 0, 0], 0, None, [0, 1.0, 0])
    position[0] = 5.0
    assert c.position[0] == 1.0


@pytest.mark.parametrize('kwargs', [
    {'position': (1.0, 0.0)},
    {'position': (np.nan, 0.0, 0.0)},
    {'normal': (-2.0, 0.0, 0.0)},
    {'normal': (0.0, 0.0, 0.0)},
    {'tangent': (-3.0, 0.0, 0.0)},
])
def test_contact_malformed_raises(kwargs):
    with pytest.raises(InvalidParameter):
        contact(**kwargs)


def problem(cube, **kwargs):
    fields = dict(obj=cube, fixed_contacts=(contact(),), free_faces=(cube.faces[0],), mu=0.5,
                  m=8)
    fields.update(kwargs)
    return Problem(**fields)


def test_problem_defaults_and_read_only_options(cube):
    p = problem(cube, options={'seed': 3})
    assert (p.method, p.objective, p.time_budget_s, p.n_free, p.n_contacts) == (
        'default', 'centroid', 1.0, 1, 2)
    with pytest.raises(TypeError):
        p.options['seed'] = 4
    assert isinstance(p.fixed_contacts, tuple) and isinstance(p.free_faces, tuple)


@pytest.mark.parametrize('kwargs, words', [
    ({'mu': -0.1}, 'friction_coefficient'),
    ({'mu': float('nan')}, 'friction_coefficient'),
    ({'m': 2}, 'cone_edges'),
    ({'m': 65}, 'cone_edges'),
    ({'free_faces': ()}, 'free fingers'),
    ({'method': 'magic'}, 'method'),
    ({'objective': 'nearest'}, 'objective'),
    ({'time_budget_s': 0.0}, 'time_budget_s'),
])
def test_problem_bad_parameter_raises_invalid_parameter(cube, kwargs, words):
    with pytest.raises(InvalidParameter, match=words):
        problem(cube, **kwargs)


def test_problem_too_many_free_fingers_raises(cube):
    with pytest.raises(InvalidParameter, match='free fingers'):
        problem(cube, free_faces=(cube.faces[0],) * (MAX_FREE_FINGERS + 1))
    assert problem(cube, free_faces=(cube.faces[0],) * MAX_FREE_FINGERS).n_free == 4


def test_status_values_are_the_result_schema_words():
    words = load_schema('grasp_result')['properties']['status']['enum']
    assert sorted(s.value for s in Status) == sorted(words)


def test_result_ok_requires_quality_contacts_and_regions():
    stats = SearchStats('default')
    quality = Quality(0.01, 0.02, 0.5, 'centroid', 0.5)
    c = contact()
    regions = Regions('contact_points', 0.02, 0.0,
                      (ContactRegion([[0.0, 0.0]], [c.position], 0.0),))
    ok = Result(Status.OK, (c,), quality, stats, 'found', {'total_s': 0.1}, regions=regions)
    assert ok.form_closure and ok.timings['total_s'] == 0.1
    assert ok.regions.slip_radii().tolist() == [0.0]
    with pytest.raises(ValueError):
        Result(Status.OK, (c,), quality, stats, 'found', {'total_s': 0.1})
    with pytest.raises(ValueError):
        Result(Status.OK, (c,), None, stats, 'found', {'total_s': 0.1}, regions=regions)
    with pytest.raises(ValueError):
        Result(Status.NO_SOLUTION, (), quality, stats, 'none', {'total_s': 0.1})
    with pytest.raises(ValueError):
        Result(Status.NO_SOLUTION, (), None, stats, 'none', {})
    none = Result('no_solution', (), None, stats, 'none', {'total_s': 0.1}, ['w'])
    assert none.status is Status.NO_SOLUTION and not none.form_closure
    assert none.warnings == ('w',)


def test_docstring_examples_run():
    # every module of the core, so that a moved or new module's examples are run too
    import doctest
    import importlib
    import pkgutil
    import formclosure_core
    attempted = {}
    for info in pkgutil.walk_packages(formclosure_core.__path__, 'formclosure_core.'):
        if info.name.endswith('__main__'):
            continue
        result = doctest.testmod(importlib.import_module(info.name))
        assert result.failed == 0, info.name
        attempted[info.name] = result.attempted
    for name in ('problem', 'documents.plan', 'synthesis.search', 'geometry.face_sampling'):
        assert attempted['formclosure_core.' + name] > 0, name
