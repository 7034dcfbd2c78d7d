"""Tests of the object model (formclosure_core.geometry.object_model)."""

import doctest
import importlib
import math
from pathlib import Path

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import trimesh

from asset_cases import box
from formclosure_core.errors import AmbiguousFace, InvalidParameter, UnknownFace
from formclosure_core.geometry.object_model import (face_distance, load_object, object_from_mesh,
                                                    SURFACE_COM_WARNING)
from formclosure_core.tolerances import DEFAULT_TOLERANCES as TOL

object_model_module = importlib.import_module('formclosure_core.geometry.object_model')
EXAMPLES = Path(__file__).resolve().parents[1] / 'examples'


@pytest.fixture(scope='module')
def cube():
    return load_object(EXAMPLES / 'cube.obj')


@pytest.fixture(scope='module')
def l_block():
    return load_object(EXAMPLES / 'l_block.obj')


def test_load_object_cube_closed_centre_length(cube):
    assert cube.watertight and cube.warnings == ()
    np.testing.assert_allclose(cube.center_of_mass, [0.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(cube.characteristic_length, math.sqrt(3.0), rtol=1e-15)
    np.testing.assert_allclose(cube.mesh.volume, 8.0, rtol=1e-14)
    assert len(cube.faces) == 6 and cube.source.endswith('cube.obj')


def test_load_object_tetrahedron_centroid_and_length():
    model = load_object(EXAMPLES / 'tetrahedron.off')
    np.testing.assert_allclose(model.center_of_mass, [0.75, 0.75, 0.75], rtol=1e-14)
    # farthest vertex from (3/4, 3/4, 3/4): any of (3, 0, 0), (0, 3, 0), (0, 0, 3)
    np.testing.assert_allclose(model.characteristic_length,
                               math.sqrt(2.25 ** 2 + 2 * 0.75 ** 2), rtol=1e-14)


def test_load_object_two_boxes_united_centre_counts_overlap_once():
    model = load_object(EXAMPLES / 'two_boxes_overlap.obj')
    assert model.watertight and len(model.faces) == 11
    np.testing.assert_allclose(model.center_of_mass, [10.5 / 9.0, 1.0, 1.0], rtol=1e-12)


def test_load_object_open_prism_surface_centroid_with_warning():
    model = load_object(EXAMPLES / 'prism_open.stl')
    assert not model.watertight
    assert SURFACE_COM_WARNING in model.warnings
    cap = 1.5 * math.sqrt(3.0)  # regular hexagon, circumradius 1, at z = -1
    sides = 6 * 2.0  # six 1 x 2 rectangles centred at z = 0
    np.testing.assert_allclose(model.center_of_mass, [0.0, 0.0, -cap / (cap + sides)],
                               atol=1e-15)


def test_load_object_centre_override_kept_and_scales_length():
    model = load_object(EXAMPLES / 'prism_open.stl', center_of_mass=[0.0, 0.0, 0.5])
    np.testing.assert_array_equal(model.center_of_mass, [0.0, 0.0, 0.5])
    assert SURFACE_COM_WARNING not in model.warnings
    np.testing.assert_allclose(model.characteristic_length, math.sqrt(1.0 + 1.5 ** 2),
                               rtol=1e-14)


@pytest.mark.parametrize('com', [[0.0, 0.0], [0.0, float('nan'), 0.0], 'middle'])
def test_load_object_bad_centre_override_raises_invalid_parameter(com):
    with pytest.raises((InvalidParameter, ValueError)):
        load_object(EXAMPLES / 'cube.obj', center_of_mass=com)


def test_object_from_mesh_input_not_modified():
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    faces = np.asarray(box.faces)[:, ::-1].copy()  # inside out
    mesh = trimesh.Trimesh(box.vertices, faces, process=False)
    before = np.array(mesh.faces)
    model = object_from_mesh(mesh)
    np.testing.assert_array_equal(mesh.faces, before)
    np.testing.assert_allclose(model.mesh.volume, 6.0, rtol=1e-14)


def test_object_model_arrays_read_only(cube):
    for array in (cube.center_of_mass, cube.triangle_face, cube.mesh.vertices, cube.mesh.faces):
        with pytest.raises(ValueError):
            array[0] = 0


def test_face_of_triangle_scalar_and_array_match_faces(cube):
    for face in cube.faces:
        for t in face.triangles:
            assert cube.face_of_triangle(int(t)) == face.index
    every = cube.face_of_triangle(np.arange(12))
    assert sorted(np.bincount(every).tolist()) == [2] * 6


@pytest.mark.parametrize('point, expected, distance', [
    ([3.0, 0.2, -0.4], [1.0, 0.2, -0.4], 2.0),  # facing the +x face
    ([2.0, 2.0, 0.5], [1.0, 1.0, 0.5], math.sqrt(2.0)),  # facing the +x/+y edge
    ([2.0, -3.0, 4.0], [1.0, -1.0, 1.0], math.sqrt(1 + 4 + 9)),  # facing a corner
    ([0.2, 0.1, 0.7], [0.2, 0.1, 1.0], 0.3),  # inside, nearest the +z face
    ([-1.0, 0.3, 0.3], [-1.0, 0.3, 0.3], 0.0),  # on the surface
])
def test_closest_point_cube_analytic(cube, point, expected, distance):
    closest, dist, face = cube.closest_point(point)
    np.testing.assert_allclose(closest[0], expected, atol=1e-14)
    np.testing.assert_allclose(dist[0], distance, atol=1e-14)
    assert cube.faces[face[0]].contains(cube.faces[face[0]].lam(closest[0]), margin=-1e-12)


def test_closest_point_cube_edge_tie_lowest_face(cube):
    _, _, face = cube.closest_point([2.0, 2.0, 0.5])
    touching = [f.index for f in cube.faces if f.normal[0] > 0.5 or f.normal[1] > 0.5]
    assert face[0] == min(touching)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       name=st.sampled_from(['l_block.obj', 'two_boxes_overlap.obj', 'cylinder.stl']))
def test_closest_point_random_points_agree_with_reference(seed, name):
    rng = np.random.default_rng(seed)
    model = load_object(EXAMPLES / name)
    lo, hi = model.mesh.bounds
    points = rng.uniform(lo - 1.0, hi + 1.0, size=(30, 3))
    closest, distance, face = model.closest_point(points)
    ref_closest, ref_distance, _ = model.closest_point_reference(points)
    np.testing.assert_allclose(distance, ref_distance, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(closest - points, axis=1), distance, atol=1e-12)
    tie = TOL.coplanar_distance * model.characteristic_length  # the documented tie rule
    for p, d, f in zip(points, distance, face):  # the reported face is at that distance
        assert d - 1e-12 <= face_distance(model.faces[f], p) <= d + tie


def _mixed_sizes():
    """A fine noised icosphere on a coarse box: triangles of very different sizes, curved parts."""
    rng = np.random.default_rng(3)
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.6)
    ball.vertices += rng.normal(scale=1e-3, size=ball.vertices.shape)
    ball.apply_translation([0.0, 0.0, 1.2])
    return object_from_mesh(trimesh.util.concatenate([trimesh.creation.box((2.0, 2.0, 1.0)),
                                                      ball]))


MIXED = _mixed_sizes()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(['mixed', 'l_block.obj',
                                                              'cylinder.stl']))
def test_closest_point_tree_candidates_same_as_bounds_of_every_triangle(seed, name):
    """The k-d tree path gives exactly the plain path's answers: near, far, on the surface."""
    rng = np.random.default_rng(seed)
    model = MIXED if name == 'mixed' else load_object(EXAMPLES / name)
    lo, hi = model.mesh.bounds
    surface, _ = trimesh.sample.sample_surface(model.mesh, 20, seed=int(rng.integers(2**31)))
    points = np.concatenate([rng.uniform(lo - 0.2, hi + 0.2, size=(30, 3)),
                             rng.uniform(lo - 10.0, hi + 10.0, size=(5, 3)), surface,
                             model.mesh.vertices[rng.integers(len(model.mesh.vertices), size=5)]])
    triangles = np.asarray(model.mesh.triangles, dtype=float)
    for fast, plain in zip(model._closest_block(triangles, points),
                           model._closest_block_bounds(triangles, points)):
        np.testing.assert_array_equal(fast, plain)


def test_closest_point_many_points_batched_same_as_one_by_one(cube, monkeypatch):
    rng = np.random.default_rng(11)
    points = rng.uniform(-2.0, 2.0, size=(50, 3))
    whole = cube.closest_point(points)
    monkeypatch.setattr(object_model_module, 'CLOSEST_POINT_BATCH', 12 * 7)  # 7 points a batch
    batched = cube.closest_point(points)
    for a, b in zip(whole, batched):
        np.testing.assert_array_equal(a, b)


def test_closest_point_bad_shape_raises_invalid_parameter(cube):
    with pytest.raises(InvalidParameter):
        cube.closest_point([[0.0, 1.0]])


def test_select_face_index_returns_face(cube):
    assert cube.select_face(3) is cube.faces[3]
    assert cube.select_face(np.int64(2)) is cube.faces[2]


@pytest.mark.parametrize('index', [-1, 6, 100])
def test_select_face_unknown_index_lists_range(cube, index):
    with pytest.raises(UnknownFace, match=r'valid range is 0\.\.5'):
        cube.select_face(index)


def test_select_face_normal_point_picks_matching_face(cube):
    face = cube.select_face({'normal': [0.0, 0.0, 1.0], 'point': [0.3, -0.2, 1.0]})
    np.testing.assert_allclose(face.normal, [0.0, 0.0, 1.0], atol=1e-15)
    tilted = [math.sin(math.radians(3.0)), 0.0, math.cos(math.radians(3.0))]
    assert cube.select_face({'normal': tilted, 'point': [0.0, 0.0, 1.0]}) is face


@settings(max_examples=40, deadline=None)
@given(tilt=st.floats(-1e-6, 1e-6), turn=st.floats(0.0, 2.0 * math.pi),
       model=st.sampled_from(['cube', 'mixed']))
def test_select_face_normal_at_the_angle_limit_same_as_every_angle_rule(tilt, turn, model):
    """A selector normal at the angle tolerance (+- 1e-6 rad): the candidates of arccos of all."""
    model = load_object(EXAMPLES / 'cube.obj') if model == 'cube' else MIXED
    face = max(model.faces, key=lambda f: f.area)
    angle = TOL.face_selector_angle + tilt
    sideways = math.cos(turn) * face.axes[0] + math.sin(turn) * face.axes[1]
    normal = math.cos(angle) * face.normal + math.sin(angle) * sideways
    normals = np.array([f.normal for f in model.faces])
    plain = np.flatnonzero(np.arccos(np.clip(normals @ normal, -1.0, 1.0))
                           <= TOL.face_selector_angle)
    try:
        chosen = model.select_face({'normal': normal.tolist(), 'point': face.centroid.tolist()})
    except UnknownFace:
        assert face.index not in plain
    else:
        assert chosen.index == face.index in plain


def test_select_face_point_beside_the_face_on_its_plane_picks_it(cube):
    top = cube.select_face({'normal': [0, 0, 1], 'point': [0.0, 0.0, 1.0]})
    assert cube.select_face({'normal': [0, 0, 1], 'point': [3.0, -2.0, 1.0]}) is top


def test_select_face_point_off_the_plane_within_tolerance_picks_it(cube):
    top = cube.select_face({'normal': [0, 0, 1], 'point': [0.0, 0.0, 1.0]})
    off = 0.9 * TOL.face_selector_distance * cube.characteristic_length
    assert cube.select_face({'normal': [0, 0, 1], 'point': [0.2, 0.1, 1.0 + off]}) is top
    assert cube.select_face({'normal': [0, 0, 1], 'point': [0.2, 0.1, 1.0 - off]}) is top


def test_select_face_point_off_every_plane_raises_unknown_naming_nearest(cube):
    top = cube.select_face({'normal': [0, 0, 1], 'point': [0.0, 0.0, 1.0]})
    off = 1.1 * TOL.face_selector_distance * cube.characteristic_length
    for z in (5.0, 1.0 + off, 0.0):
        with pytest.raises(UnknownFace, match=f'nearest face with that normal is {top.index}, '
                                              f'{abs(z - 1.0):.6g} mesh units') as info:
            cube.select_face({'normal': [0, 0, 1], 'point': [0.0, 0.0, z]})
        assert 'inside the united body' not in str(info.value)


def test_select_face_l_block_picks_the_parallel_face_on_the_points_plane(l_block):
    outer = l_block.select_face({'normal': [1, 0, 0], 'point': [2.0, 0.5, 0.5]})
    inner = l_block.select_face({'normal': [1, 0, 0], 'point': [1.0, 1.5, 0.5]})
    np.testing.assert_allclose(outer.centroid, [2.0, 0.5, 0.5], atol=1e-15)
    np.testing.assert_allclose(inner.centroid, [1.0, 1.5, 0.5], atol=1e-15)
    # on the outer face's plane but beside it, nearer to the inner face: still the outer one
    assert l_block.select_face({'normal': [1, 0, 0], 'point': [2.0, 1.5, 0.5]}) is outer
    with pytest.raises(UnknownFace, match='lies on the plane'):
        l_block.select_face({'normal': [1, 0, 0], 'point': [1.5, 1.0, 0.5]})


def test_select_face_two_coplanar_faces_equally_near_raises_ambiguous():
    two = object_from_mesh(trimesh.util.concatenate([box([0, 0, 0], [1, 1, 1]),
                                                     box([2, 0, 0], [3, 1, 1])]))
    tops = sorted(f.index for f in two.faces if f.normal[2] > 0.5)
    with pytest.raises(AmbiguousFace) as info:
        two.select_face({'normal': [0, 0, 1], 'point': [1.5, 0.5, 1.0]})
    assert f'faces {tops}' in str(info.value)
    assert two.select_face({'normal': [0, 0, 1], 'point': [1.4, 0.5, 1.0]}).centroid[0] < 1.0


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 5), st.floats(-3.0, 3.0), st.floats(-3.0, 3.0),
       st.floats(-0.9, 0.9))
def test_select_face_selected_face_lies_on_the_points_plane(l_block, which, u, v, off):
    # any point (on or beside a face, on its plane give or take the tolerance) with that face's
    # normal selects a face on that plane, or is refused as ambiguous: never a face elsewhere
    face = l_block.faces[which]
    limit = TOL.face_selector_distance * l_block.characteristic_length
    point = (face.centroid + u * face.axes[0] + v * face.axes[1] + off * limit * face.normal)
    try:
        chosen = l_block.select_face({'normal': face.normal.tolist(),
                                            'point': point.tolist()})
    except AmbiguousFace:
        return
    assert abs(float((point - chosen.origin) @ chosen.normal)) <= limit
    np.testing.assert_allclose(chosen.normal, face.normal, atol=1e-12)


@pytest.mark.parametrize('selector', [True, 'top', {'normal': [0, 0, 1]}, [0, 0, 1],
                                      {'normal': [0, 0, 2], 'point': [0, 0, 1]},
                                      {'normal': [0, 0, 1], 'point': [0, 1]}])
def test_select_face_malformed_selector_raises_invalid_parameter(cube, selector):
    with pytest.raises(InvalidParameter):
        cube.select_face(selector)


def test_object_model_docstring_examples_pass():
    result = doctest.testmod(object_model_module)
    assert result.attempted > 0 and result.failed == 0


def test_load_object_scale_scales_length_and_faces():
    model = load_object(EXAMPLES / 'l_block.obj', scale=0.001)
    ref = load_object(EXAMPLES / 'l_block.obj')
    np.testing.assert_allclose(model.characteristic_length, 0.001 * ref.characteristic_length,
                               rtol=1e-14)
    np.testing.assert_allclose([f.area for f in model.faces],
                               [1e-6 * f.area for f in ref.faces], rtol=1e-12)
    assert TOL.coplanar_distance > 0  # the same relative tolerances apply at every scale


def test_object_with_center_of_mass_override_recomputes_length_and_warnings():
    obj = load_object(str(EXAMPLES / 'prism_open.stl'))
    assert any('surface' in w for w in obj.warnings)
    moved = obj.with_center_of_mass([0.0, 0.0, 0.5])
    np.testing.assert_allclose(moved.center_of_mass, [0.0, 0.0, 0.5])
    expected = np.linalg.norm(np.asarray(obj.mesh.vertices) - [0.0, 0.0, 0.5], axis=1).max()
    assert moved.characteristic_length == pytest.approx(expected)
    assert not any('centroid' in w for w in moved.warnings)
    assert moved.faces is obj.faces
    with pytest.raises(InvalidParameter):
        obj.with_center_of_mass([np.nan, 0.0, 0.0])


@pytest.mark.parametrize('name', ['cube.obj', 'l_block.obj', 'cylinder.stl', 'prism_open.stl'])
def test_faces_near_matches_the_plain_loop_over_every_face(name):
    obj = load_object(EXAMPLES / name)
    rng = np.random.default_rng(3)
    vertices = np.asarray(obj.mesh.vertices)
    # points on the surface, on edges and vertices, and a little off it
    points = np.vstack([obj.closest_point(rng.uniform(vertices.min(0), vertices.max(0),
                                                      (60, 3)))[0],
                        vertices[rng.integers(len(vertices), size=20)]])
    points += rng.normal(scale=2e-4 * obj.characteristic_length, size=points.shape)
    limit = TOL.on_surface_distance * obj.characteristic_length
    found_several = False
    for point in points:
        expected = [f.index for f in obj.faces if face_distance(f, point) <= limit]
        assert obj.faces_near(point, limit) == expected
        found_several |= len(expected) > 1
    assert found_several  # edges and vertices were among the points


def _closest_all_triangles(model, points):
    """The plain path: exact distances to every triangle, the same tie rule as closest_point."""
    triangles = np.asarray(model.mesh.triangles, dtype=float)
    n, t = len(points), len(triangles)
    feet = trimesh.triangles.closest_point(np.broadcast_to(triangles, (n, t, 3, 3)).reshape(
        -1, 3, 3), np.repeat(points, t, axis=0)).reshape(n, t, 3)
    dist = np.linalg.norm(feet - points[:, None, :], axis=-1)
    tie = TOL.coplanar_distance * model.characteristic_length
    near = dist <= dist.min(axis=1, keepdims=True) + tie
    face = np.where(near, model.triangle_face[None, :], np.iinfo(np.int64).max).min(axis=1)
    pick = np.argmin(dist, axis=1)
    return feet[np.arange(n), pick], dist[np.arange(n), pick], face


@pytest.mark.parametrize('path', [EXAMPLES.parent / 'benchmarks' / 'objects' / 'icosphere_scan.obj',
                                  EXAMPLES.parent / 'test' / 'fixtures' / 'assets' /
                                  'cup_coacd.obj', EXAMPLES / 'l_block.obj'])
def test_closest_point_pruned_agrees_with_every_triangle(path):
    model = load_object(path)
    rng = np.random.default_rng(3)
    vertices = np.asarray(model.mesh.vertices)
    scale = float(np.ptp(vertices, axis=0).max())
    edges = vertices[np.asarray(model.mesh.edges_unique)].mean(axis=1)  # ties between faces
    points = np.vstack([vertices[rng.integers(len(vertices), size=40)],
                        edges[rng.integers(len(edges), size=40)],
                        rng.uniform(*model.mesh.bounds, size=(40, 3))])
    points = points + rng.normal(scale=1e-3 * scale, size=points.shape) * (rng.random(120) < 0.5)[
        :, None]
    closest, distance, face = model.closest_point(points)
    plain = _closest_all_triangles(model, points)
    np.testing.assert_array_equal(face, plain[2])
    np.testing.assert_allclose(distance, plain[1], rtol=0.0, atol=1e-15 * scale)
    np.testing.assert_allclose(closest, plain[0], rtol=0.0, atol=1e-12 * scale)
