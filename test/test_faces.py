"""Tests of planar faces and their frames (formclosure_core.geometry.faces)."""

import doctest
import importlib
import math
from pathlib import Path

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import trimesh

from formclosure_core.errors import MeshError
from formclosure_core.geometry.faces import (boundary_loops, clip_to_polygon, coplanar_groups,
                                             coplanar_groups_reference, even_odd,
                                             even_odd_reference, hull_constraints, planar_faces,
                                             PreparedEdges, SCALAR_EDGES)
from formclosure_core.geometry.mesh_io import load_mesh
from formclosure_core.geometry.object_model import object_from_mesh
from formclosure_core.tolerances import DEFAULT_TOLERANCES as TOL

# by module path: the package attribute ``formclosure_core.geometry.faces`` may be the API function
faces_module = importlib.import_module('formclosure_core.geometry.faces')
EXAMPLES = Path(__file__).resolve().parents[1] / 'examples'
EXAMPLE_FILES = ['cube.obj', 'tetrahedron.off', 'l_block.obj', 'prism_open.stl',
                 'two_boxes_overlap.obj', 'cylinder.stl']


def _length(mesh):
    """Return a characteristic length for tests (max vertex distance from the vertex mean)."""
    vertices = np.asarray(mesh.vertices)
    return float(np.linalg.norm(vertices - vertices.mean(axis=0), axis=1).max())


def _faces_of(name):
    mesh = load_mesh(EXAMPLES / name)
    return mesh, planar_faces(mesh, TOL, _length(mesh))


def _shoelace(points):
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _partition(labels):
    """Return a labelling's partition as a set of frozensets (numbering ignored)."""
    return {frozenset(np.flatnonzero(labels == k).tolist()) for k in np.unique(labels)}


def _plate_with_hole():
    plate = trimesh.creation.box(bounds=[[0, 0, 0], [4, 4, 1]])
    drill = trimesh.creation.box(bounds=[[1.5, 1.5, -1], [2.5, 2.5, 2]])
    return trimesh.boolean.difference([plate, drill], engine='manifold')


@pytest.mark.parametrize('name, count', [('cube.obj', 6), ('tetrahedron.off', 4),
                                         ('l_block.obj', 8), ('prism_open.stl', 7),
                                         ('two_boxes_overlap.obj', 11), ('cylinder.stl', 18)])
def test_planar_faces_examples_expected_count(name, count):
    _, faces = _faces_of(name)
    assert len(faces) == count
    assert [f.index for f in faces] == list(range(count))


def test_planar_faces_cylinder_caps_one_face_each_sides_sixteen():
    _, faces = _faces_of('cylinder.stl')
    caps = [f for f in faces if abs(f.normal[2]) > 0.5]
    sides = [f for f in faces if abs(f.normal[2]) < 1e-12]
    assert len(caps) == 2 and len(sides) == 16
    regular_16gon = 8.0 * math.sin(2.0 * math.pi / 16)  # (n / 2) r^2 sin(2 pi / n), r = 1
    for cap in caps:
        np.testing.assert_allclose(cap.area, regular_16gon, rtol=1e-14)
        assert cap.is_convex and len(cap.loops_3d) == 1 and len(cap.loops_3d[0]) == 16
        assert len(cap.h) == 16
    side_width = 2.0 * math.sin(math.pi / 16)
    np.testing.assert_allclose([s.area for s in sides], 2.0 * side_width, rtol=1e-14)


def test_planar_faces_tetrahedron_single_triangle_faces():
    _, faces = _faces_of('tetrahedron.off')
    assert all(len(f.triangles) == 1 for f in faces)
    slanted = faces[0]  # largest area first: the x + y + z = 3 face
    np.testing.assert_allclose(slanted.normal, np.ones(3) / math.sqrt(3), rtol=1e-14)
    np.testing.assert_allclose(slanted.area, 4.5 * math.sqrt(3), rtol=1e-14)
    np.testing.assert_allclose(slanted.centroid, [1.0, 1.0, 1.0], rtol=1e-14)


def test_planar_faces_cube_normals_areas_centroids():
    _, faces = _faces_of('cube.obj')
    normals = sorted(tuple(np.round(f.normal, 12) + 0.0) for f in faces)
    expected = sorted(tuple(float(s) * e) for e in np.eye(3) for s in (-1, 1))
    assert normals == [tuple(n) for n in expected]
    for face in faces:
        np.testing.assert_allclose(face.area, 4.0, rtol=1e-14)
        np.testing.assert_allclose(face.centroid, face.normal, atol=1e-15)


def test_planar_faces_l_block_cap_non_convex_contains_notch_false():
    _, faces = _faces_of('l_block.obj')
    top = next(f for f in faces if f.normal[2] > 0.5)
    assert not top.is_convex and len(top.loops_3d[0]) == 6
    np.testing.assert_allclose(top.area, 3.0, rtol=1e-14)
    arm_x, arm_y, corner = [1.5, 0.5, 1.0], [0.5, 1.5, 1.0], [0.5, 0.5, 1.0]
    notch = [1.5, 1.5, 1.0]
    assert top.contains(top.lam([arm_x, arm_y, corner])).all()
    assert not top.contains(top.lam(notch))
    # the hull constraints G lam <= h admit the notch: they are the convex hull's
    assert np.all(top.edge_values(top.lam(notch)) <= 1e-12)


def test_planar_faces_plate_with_hole_has_hole_loop():
    mesh = _plate_with_hole()
    model = object_from_mesh(mesh)
    top = model.select_face({'normal': [0, 0, 1], 'point': [0.5, 0.5, 1.0]})
    assert len(top.loops_3d) == 2 and not top.is_convex
    np.testing.assert_allclose(top.area, 15.0, rtol=1e-12)
    np.testing.assert_allclose(_shoelace(top.loops_2d[0]), 16.0, rtol=1e-12)
    np.testing.assert_allclose(_shoelace(top.loops_2d[1]), -1.0, rtol=1e-6)  # float32 union
    assert top.contains(top.lam([[0.5, 0.5, 1.0], [3.0, 2.0, 1.0]])).all()
    assert not top.contains(top.lam([2.0, 2.0, 1.0]))
    inner = [f for f in model.faces if f.area == pytest.approx(1.0, rel=1e-6)
             and abs(f.normal[2]) < 1e-9]
    assert len(inner) == 4  # the hole's walls


def test_planar_faces_two_boxes_outer_face_has_hole():
    _, faces = _faces_of('two_boxes_overlap.obj')
    face = next(f for f in faces if f.normal[0] > 0.5 and abs(f.centroid[0] - 2.0) < 1e-12)
    assert len(face.loops_3d) == 2
    np.testing.assert_allclose(face.area, 3.0, rtol=1e-12)
    assert not face.contains(face.lam([2.0, 1.0, 1.0]))
    assert face.contains(face.lam([2.0, 0.25, 1.0]))


@pytest.mark.parametrize('name', EXAMPLE_FILES)
def test_face_frame_examples_orthonormal_right_handed_round_trip(name):
    mesh, faces = _faces_of(name)
    rng = np.random.default_rng(3)
    for face in faces:
        np.testing.assert_allclose(face.axes @ face.axes.T, np.eye(3), atol=1e-14)
        np.testing.assert_allclose(np.cross(face.axes[0], face.axes[1]), face.normal, atol=1e-14)
        np.testing.assert_array_equal(face.axes[2], face.normal)
        assert any(np.array_equal(face.origin, v) for v in face.loops_3d[0])
        np.testing.assert_allclose(face.lam(face.origin), [0.0, 0.0], atol=1e-15)
        lam = rng.uniform(-2.0, 2.0, size=(20, 2))
        np.testing.assert_allclose(face.lam(face.point(lam)), lam, atol=1e-13)
        p = face.point(lam)
        np.testing.assert_allclose(face.point(face.lam(p)), p, atol=1e-13)
        np.testing.assert_allclose(face.inward_normal, -face.normal)


@pytest.mark.parametrize('name', EXAMPLE_FILES)
def test_face_loops_examples_areas_agree_with_triangles(name):
    mesh, faces = _faces_of(name)
    for face in faces:
        for loop_3d, loop_2d in zip(face.loops_3d, face.loops_2d):
            np.testing.assert_allclose(face.lam(loop_3d), loop_2d, atol=1e-14)
        signed = [_shoelace(lp) for lp in face.loops_2d]
        assert signed[0] > 0.0 and all(s < 0.0 for s in signed[1:])
        np.testing.assert_allclose(sum(signed), face.area, rtol=1e-6)
        plane = np.asarray(mesh.vertices)[np.asarray(mesh.faces)[face.triangles]] - face.centroid
        assert np.abs(plane @ face.normal).max() <= TOL.coplanar_distance * _length(mesh)


@pytest.mark.parametrize('name', EXAMPLE_FILES)
def test_face_constraints_examples_hull_contains_face(name):
    mesh, faces = _faces_of(name)
    for face in faces:
        np.testing.assert_allclose(np.linalg.norm(face.G, axis=1), 1.0, rtol=1e-14)
        corners = face.lam(np.asarray(mesh.vertices)[np.asarray(mesh.faces)[face.triangles]])
        assert np.all(face.edge_values(corners.reshape(-1, 2)) <= 1e-12)
        if face.is_convex:  # every boundary vertex on some edge line
            on_edge = np.max(face.edge_values(face.loops_2d[0]), axis=1)
            np.testing.assert_allclose(on_edge, 0.0, atol=1e-12)


def test_face_contains_square_margin_shrinks_and_grows():
    _, faces = _faces_of('cube.obj')
    face = faces[0]
    lam_in = face.lam(face.centroid + 0.9 * face.axes[0])  # 0.1 from an edge
    assert face.contains(lam_in) and face.contains(lam_in, margin=0.05)
    assert not face.contains(lam_in, margin=0.2)
    lam_out = face.lam(face.centroid + 1.01 * face.axes[0])  # 0.01 outside
    assert not face.contains(lam_out)
    assert face.contains(lam_out, margin=-0.02) and not face.contains(lam_out, margin=-0.005)
    assert face.contains(np.zeros(2))  # a vertex exactly on the boundary
    assert face.contains(np.zeros((4, 3, 2))).shape == (4, 3)


def test_face_clip_outside_to_boundary_inside_unchanged():
    _, faces = _faces_of('cube.obj')
    face = faces[0]
    c = face.lam(face.centroid)
    outside = c + [3.0, 0.25]
    np.testing.assert_allclose(face.clip(outside), c + [1.0, 0.25], atol=1e-14)
    corner = c + [5.0, 4.0]
    np.testing.assert_allclose(face.clip(corner), c + [1.0, 1.0], atol=1e-14)
    inside = c + [0.3, -0.2]
    np.testing.assert_array_equal(face.clip(inside), inside)
    clipped = face.clip(np.stack([outside, corner, inside]))
    assert face.contains(clipped, margin=-1e-12).all()


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), mesh=st.sampled_from(['cube.obj', 'cylinder.stl',
                                                              'tetrahedron.off', 'l_block.obj']))
def test_face_clip_convex_fast_path_agrees_with_general_path(seed, mesh):
    """Inside, outside, on and near the boundary: the same points as the general path."""
    rng = np.random.default_rng(seed)
    _, faces = _faces_of(mesh)
    convex = [face for face in faces if face.is_convex]
    assert convex
    face = convex[int(rng.integers(len(convex)))]
    outer = np.asarray(face.loops_2d[0])
    low, high = outer.min(axis=0), outer.max(axis=0)
    span = high - low
    points = [rng.uniform(low - 0.5 * span, high + 0.5 * span, size=(60, 2)), outer,
              outer + rng.normal(scale=1e-13, size=outer.shape),
              0.5 * (outer + np.roll(outer, 1, axis=0))]
    points = np.concatenate(points)
    np.testing.assert_allclose(face.clip(points), clip_to_polygon(points, face.edges_2d),
                               rtol=0.0, atol=1e-12 * (1.0 + np.abs(points).max()))


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), mesh=st.sampled_from(['cube.obj', 'cylinder.stl',
                                                              'tetrahedron.off', 'l_block.obj']),
       margin=st.sampled_from([0.0, -1e-9, -0.05, 0.05]))
def test_face_contains_convex_fast_path_agrees_with_general_path(seed, mesh, margin):
    """Even-odd and the distance to the edges decide wherever the hull test is not sure."""
    rng = np.random.default_rng(seed)
    _, faces = _faces_of(mesh)
    face = [face for face in faces if face.is_convex][0]
    outer = np.asarray(face.loops_2d[0])
    low, high = outer.min(axis=0), outer.max(axis=0)
    span = high - low
    points = np.concatenate([rng.uniform(low - 0.5 * span, high + 0.5 * span, size=(80, 2)),
                             outer + rng.normal(scale=1e-6, size=outer.shape)])
    _, distance = faces_module._nearest_on_segments(points, face.edges_2d)
    inside = even_odd(points, face.edges_2d)
    general = inside & (distance >= margin) if margin > 0 else inside | (distance <= -margin)
    clear = distance > 1e-12  # on the boundary itself either answer is rounding
    np.testing.assert_array_equal(face.contains(points, margin)[clear], general[clear])


@pytest.mark.parametrize('margin', [0.0, -1e-9])
def test_face_contains_non_finite_points_false_on_convex_faces(margin):
    _, faces = _faces_of('cube.obj')
    face = faces[0]
    assert face.is_convex
    points = np.array([[np.nan, 0.5], [np.inf, 0.5], [0.5, -np.inf]])
    with np.errstate(invalid='ignore'):
        assert not face.contains(points, margin).any()


def test_face_clip_in_hole_to_hole_boundary():
    model = object_from_mesh(_plate_with_hole())
    top = model.select_face({'normal': [0, 0, 1], 'point': [0.5, 0.5, 1.0]})
    lam = top.lam([2.4, 2.0, 1.0])
    np.testing.assert_allclose(top.point(top.clip(lam)), [2.5, 2.0, 1.0], atol=1e-6)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_even_odd_random_points_agrees_with_reference(seed):
    rng = np.random.default_rng(seed)
    model = object_from_mesh(_plate_with_hole())
    face = model.faces[0]
    points = rng.uniform(-1.0, 5.0, size=(40, 2))
    np.testing.assert_array_equal(even_odd(points, face.edges_2d),
                                  even_odd_reference(points, face.edges_2d))


def _star(rng, count, radii, centre=(0.0, 0.0)):
    """Return a star-shaped loop (non-convex for uneven radii) of ``count`` vertices, CCW."""
    angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, count))
    radius = rng.uniform(*radii, count)
    return np.asarray(centre) + radius[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1)


def _edges(loops):
    return np.concatenate([np.stack([lp, np.roll(lp, -1, axis=0)], axis=1) for lp in loops])


@st.composite
def polygons_with_points(draw):
    """A random polygon (star-shaped outline, maybe non-convex, maybe holes) and query points."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    count = draw(st.sampled_from([3, 4, 5, 8, SCALAR_EDGES, SCALAR_EDGES + 1, 60]))
    loops = [_star(rng, count, (1.0, draw(st.sampled_from([1.0001, 1.5, 3.0]))))]
    for k in range(draw(st.integers(0, 2))):  # holes inside the outline's inner radius: CW
        loops.append(_star(rng, draw(st.integers(3, 9)), (0.1, 0.3), (0.5 * (-1) ** k, 0.0))
                     [::-1])
    edges = _edges(loops)
    outer = loops[0]
    points = np.concatenate([rng.uniform(-3.5, 3.5, size=(40, 2)), outer, edges.mean(axis=1),
                             outer + rng.normal(scale=1e-9, size=outer.shape)])
    return edges, points


@settings(max_examples=60, deadline=None)
@given(case=polygons_with_points())
def test_prepared_edges_agree_with_plain_paths_on_random_polygons(case):
    """The prepared query, point by point (the scalar branch) and all at once, is the plain one."""
    edges, points = case
    prepared = PreparedEdges(edges)
    foot, distance = faces_module._nearest_on_segments(points, edges)
    inside = even_odd(points, edges)
    together = prepared.query(points)
    singly = [prepared.query(p[None, :]) for p in points]
    scale = 1e-12 * (1.0 + np.abs(points).max())
    for verdict, near, dist in (together, [np.concatenate(part) for part in zip(*singly)]):
        np.testing.assert_array_equal(verdict, inside)
        np.testing.assert_allclose(near, foot, rtol=0.0, atol=scale)
        np.testing.assert_allclose(dist, distance, rtol=0.0, atol=scale)
    np.testing.assert_array_equal(inside, even_odd_reference(points, edges))
    assert prepared.query(points, inside=False)[0] is None


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(['l_block.obj', 'cylinder.stl']),
       margin=st.sampled_from([0.0, -1e-9, 0.05]))
def test_face_queries_one_point_agree_with_plain_paths(seed, name, margin):
    """clip, contains, outside and boundary distance of one point (scalar branch) = the plain."""
    rng = np.random.default_rng(seed)
    if name == 'l_block.obj':
        faces = object_from_mesh(_plate_with_hole()).faces  # a hole, and non-convex faces
    else:
        _, faces = _faces_of(name)
    face = faces[int(rng.integers(len(faces)))]
    outer = np.asarray(face.loops_2d[0])
    low, high = outer.min(axis=0), outer.max(axis=0)
    points = np.concatenate([rng.uniform(low - (high - low), high + (high - low), (30, 2)),
                             outer])
    edges = face.edges_2d
    foot, distance = faces_module._nearest_on_segments(points, edges)
    inside = even_odd(points, edges)
    scale = 1e-12 * (1.0 + np.abs(points).max())
    for i, p in enumerate(points):
        np.testing.assert_allclose(face.clip(p), clip_to_polygon(p[None], edges)[0], rtol=0.0,
                                   atol=scale)
        np.testing.assert_allclose(face.boundary_distance(p), distance[i], rtol=0.0, atol=scale)
        np.testing.assert_allclose(face.outside_distance(p), 0.0 if inside[i] else distance[i],
                                   rtol=0.0, atol=scale)
        if abs(distance[i] - abs(margin)) > 1e-9:  # on the margin itself: rounding decides
            plain = (inside[i] & (distance[i] >= margin) if margin > 0
                     else inside[i] | (distance[i] <= -margin))
            assert bool(face.contains(p, margin)) == bool(plain)


def test_boundary_loops_square_one_loop_in_winding():
    loops = boundary_loops(np.array([[0, 1, 2], [0, 2, 3]]))
    assert len(loops) == 1 and loops[0].tolist() == [0, 1, 2, 3]


def test_planar_faces_degenerate_triangle_raises_mesh_error():
    mesh = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], [[0, 1, 2], [0, 1, 3]],
                           process=False)
    with pytest.raises(MeshError, match='degenerate'):
        planar_faces(mesh, TOL, 1.0)


def _fine_cylinder(sections):
    return trimesh.creation.cylinder(radius=1.0, height=2.0, sections=sections)


def test_coplanar_groups_fine_cylinder_side_does_not_bend():
    mesh = _fine_cylinder(1000)  # neighbouring sides differ by 0.36 deg < coplanar_angle
    length = _length(mesh)
    faces = planar_faces(mesh, TOL, length)
    assert len(faces) > 3  # an angle test alone would make the whole side one face
    vertices, tris = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    for face in faces:
        offsets = (vertices[tris[face.triangles]] - face.centroid) @ face.normal
        assert np.abs(offsets).max() <= TOL.coplanar_distance * length


@pytest.mark.parametrize('name', EXAMPLE_FILES)
def test_coplanar_groups_examples_fast_agrees_with_reference(name):
    mesh = load_mesh(EXAMPLES / name)
    length = _length(mesh)
    assert _partition(coplanar_groups(mesh, TOL, length)) == \
        _partition(coplanar_groups_reference(mesh, TOL, length))


@pytest.mark.parametrize('sections', [200, 1000])
def test_coplanar_groups_fine_cylinder_fast_agrees_with_reference(sections):
    mesh = _fine_cylinder(sections)
    length = _length(mesh)
    assert _partition(coplanar_groups(mesh, TOL, length)) == \
        _partition(coplanar_groups_reference(mesh, TOL, length))


SCAN_OBJECTS = Path(__file__).resolve().parents[1] / 'benchmarks' / 'objects'


@pytest.mark.parametrize('name', ['torus_scan.obj', 'union4_coacd.obj', 'capsule_vhacd.obj'])
def test_coplanar_groups_scalar_grower_agrees_with_array_grower(name, monkeypatch):
    # the fast path's region growing in Python floats labels exactly as the numpy grower does,
    # on a noised curved scan and on the unions of decompositions (thousands of grown faces)
    model = object_from_mesh(load_mesh(SCAN_OBJECTS / name))
    args = (model.mesh, TOL, model.characteristic_length)
    fast = coplanar_groups(*args)
    # against the numpy grower alone: every seed grown, every region settled by numpy
    monkeypatch.setattr(faces_module, '_ScalarGrower', faces_module._Grower)
    monkeypatch.setattr(faces_module, 'lonely_triangles',
                        lambda tri, *rest: np.zeros(len(tri), dtype=bool))
    np.testing.assert_array_equal(fast, coplanar_groups(*args))
    assert len(np.unique(fast)) > 100


def _scan_growth(name):
    """A scan's model, a fresh Python-float grower over its angle pairs, the pairs, the lonely."""
    model = object_from_mesh(load_mesh(SCAN_OBJECTS / name))
    tri = np.asarray(model.mesh.triangles, dtype=float)
    normals, areas = faces_module.triangle_normals(model.mesh, TOL, model.characteristic_length)
    pairs = faces_module._angle_pairs(model.mesh, normals, TOL)
    neighbours = faces_module._neighbour_lists(pairs, len(tri))
    grower = faces_module._ScalarGrower(tri, normals, areas, neighbours, TOL,
                                        model.characteristic_length)
    grower._done = [False] * len(tri)  # nothing labelled yet (``run`` sets this)
    lonely = faces_module.lonely_triangles(tri, normals, areas, pairs, TOL,
                                           model.characteristic_length)
    return model, grower, pairs, lonely


def test_lonely_triangles_are_the_seeds_whose_growth_stops_at_themselves():
    # lonely means: grown as the first seed, the face is the seed alone; checked by growing
    _, grower, pairs, lonely = _scan_growth('torus_scan.obj')
    seeds = np.unique(pairs)[::4]  # every triangle with an angle neighbour, a quarter of them
    unlabelled = np.full(len(lonely), -1, dtype=np.int64)
    grown_alone = np.array([len(grower.grow(int(s), unlabelled)) == 1 for s in seeds])
    np.testing.assert_array_equal(lonely[seeds], grown_alone)
    assert grown_alone.sum() > 100 and (~grown_alone).sum() > 10  # both kinds are tested


def test_coplanar_groups_lonely_shortcut_changes_no_label(monkeypatch):
    # labelling lonely seeds without growing them gives the labels of growing every seed
    model, *_ = _scan_growth('torus_scan.obj')
    args = (model.mesh, TOL, model.characteristic_length)
    fast = coplanar_groups(*args)
    monkeypatch.setattr(faces_module, 'lonely_triangles',
                        lambda tri, *rest: np.zeros(len(tri), dtype=bool))
    np.testing.assert_array_equal(fast, coplanar_groups(*args))


def _neighbour_loop(pairs, count, allowed=None):
    """The plain loop the adjacency lists replaced."""
    neighbours = [[] for _ in range(count)]
    for a, b in pairs.tolist():
        if allowed is None or (allowed[a] and allowed[b]):
            neighbours[a].append(b)
            neighbours[b].append(a)
    return neighbours


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40).flatmap(lambda n: st.tuples(
    st.just(n), st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=80),
    st.lists(st.booleans(), min_size=n, max_size=n))))
def test_neighbour_lists_keep_the_order_of_the_pairs(case):
    count, pairs, allowed = case
    pairs, allowed = np.array(pairs, dtype=np.int64).reshape(-1, 2), np.array(allowed)
    assert faces_module._neighbour_lists(pairs, count) == _neighbour_loop(pairs, count)
    assert (faces_module._neighbour_lists(pairs, count, allowed)
            == _neighbour_loop(pairs, count, allowed))


def _random_motion(rng):
    rotation = trimesh.transformations.random_rotation_matrix(rng.uniform(size=3))
    rotation[:3, 3] = rng.uniform(-5.0, 5.0, size=3)
    return rotation


def _match(face, candidates, motion):
    """Return the candidate whose normal and centroid are the moved ones of ``face``."""
    normal = motion[:3, :3] @ face.normal
    centroid = motion[:3, :3] @ face.centroid + motion[:3, 3]
    for other in candidates:
        if np.allclose(other.normal, normal, atol=1e-9) and \
                np.allclose(other.centroid, centroid, atol=1e-9):
            return other
    raise AssertionError(f'no moved match for {face}')


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       name=st.sampled_from(['l_block.obj', 'two_boxes_overlap.obj', 'tetrahedron.off',
                             'cylinder.stl']))
def test_planar_faces_rigid_motion_frames_move_with_mesh(seed, name):
    rng = np.random.default_rng(seed)
    mesh = load_mesh(EXAMPLES / name)
    motion = _random_motion(rng)
    moved = mesh.copy()
    moved.apply_transform(motion)
    length = _length(mesh)
    before, after = planar_faces(mesh, TOL, length), planar_faces(moved, TOL, length)
    assert len(before) == len(after)
    rotation, shift = motion[:3, :3], motion[:3, 3]
    for face in before:
        other = _match(face, after, motion)
        np.testing.assert_allclose(other.area, face.area, rtol=1e-12)
        np.testing.assert_allclose(other.origin, rotation @ face.origin + shift, atol=1e-12)
        np.testing.assert_allclose(other.axes, face.axes @ rotation.T, atol=1e-12)
        np.testing.assert_allclose(other.G, face.G, atol=1e-12)
        np.testing.assert_allclose(other.h, face.h, atol=1e-12)
        assert other.is_convex == face.is_convex


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       name=st.sampled_from(['l_block.obj', 'two_boxes_overlap.obj', 'cylinder.stl',
                             'tetrahedron.off']))
def test_planar_faces_triangle_permutation_same_order(seed, name):
    rng = np.random.default_rng(seed)
    mesh = load_mesh(EXAMPLES / name)
    tris = np.asarray(mesh.faces)[rng.permutation(len(mesh.faces))]
    tris = np.array([np.roll(t, rng.integers(3)) for t in tris])  # same winding, other start
    shuffled = trimesh.Trimesh(mesh.vertices, tris, process=False)
    length = _length(mesh)
    before, after = planar_faces(mesh, TOL, length), planar_faces(shuffled, TOL, length)
    assert len(before) == len(after)
    for a, b in zip(before, after):
        np.testing.assert_allclose(b.normal, a.normal, atol=1e-14)
        np.testing.assert_allclose(b.area, a.area, rtol=1e-14)
        np.testing.assert_allclose(b.centroid, a.centroid, atol=1e-14)
        np.testing.assert_array_equal(b.origin, a.origin)  # vertex indices unchanged


def test_planar_face_arrays_read_only():
    _, faces = _faces_of('l_block.obj')
    face = faces[0]
    for array in (face.normal, face.origin, face.axes, face.G, face.h, face.triangles,
                  face.loops_3d[0], face.loops_2d[0]):
        with pytest.raises(ValueError):
            array[0] = 0


def test_faces_module_docstring_examples_pass():
    result = doctest.testmod(faces_module)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize('make', [lambda: trimesh.creation.icosphere(2),
                                  lambda: load_mesh(EXAMPLES / 'tetrahedron.off'),
                                  lambda: _fine_cylinder(40)])
def test_triangle_faces_batched_agrees_with_plain_path(make):
    mesh = make()
    length = _length(mesh)
    normals, areas = faces_module.triangle_normals(mesh, TOL, length)
    members = np.arange(len(mesh.faces))
    batched = faces_module.triangle_faces(members, members, mesh, normals, areas, TOL, length)
    for t, fast in zip(members, batched):
        plain = faces_module._build_face(int(t), mesh, members[t:t + 1], normals, areas, TOL,
                                         length)
        for name in ('normal', 'origin', 'axes', 'centroid', 'G', 'h'):
            np.testing.assert_allclose(getattr(fast, name), getattr(plain, name), atol=1e-14)
        np.testing.assert_allclose(fast.loops_2d[0], plain.loops_2d[0], atol=1e-14)
        np.testing.assert_array_equal(fast.loop_vertices[0], plain.loop_vertices[0])
        assert fast.area == plain.area and fast.is_convex == plain.is_convex


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_planar_faces_noise_below_tolerance_same_faces(seed):
    rng = np.random.default_rng(seed)
    mesh = load_mesh(EXAMPLES / 'l_block.obj').subdivide().subdivide()
    length = _length(mesh)
    noise = 0.1 * TOL.coplanar_distance * length
    jitter = rng.uniform(-noise, noise, (len(mesh.vertices), 3))
    noisy = trimesh.Trimesh(np.asarray(mesh.vertices) + jitter,
                            mesh.faces, process=False)
    faces = planar_faces(noisy, TOL, length)
    assert len(faces) == 8
    np.testing.assert_allclose(sorted(f.area for f in faces), [1, 1, 1, 1, 2, 2, 3, 3], rtol=1e-5)


def _qhull_constraints(points_2d):
    """G, h by Qhull alone (the plain path the convex-outline shortcut must agree with)."""
    from scipy.spatial import ConvexHull
    ring = points_2d[ConvexHull(points_2d).vertices]
    ring = np.roll(ring, -int(np.argmin(np.linalg.norm(ring, axis=1))), axis=0)
    d = np.roll(ring, -1, axis=0) - ring
    G = np.stack([d[:, 1], -d[:, 0]], axis=1) / np.linalg.norm(d, axis=1)[:, None]
    return G, np.einsum('ij,ij->i', G, ring)


@pytest.mark.parametrize('seed', range(20))
def test_hull_constraints_convex_outline_shortcut_matches_qhull(seed):
    rng = np.random.default_rng(seed)
    from scipy.spatial import ConvexHull
    points = rng.normal(size=(12, 2))
    ring = points[ConvexHull(points).vertices]  # a convex outline, counter-clockwise
    with_straight = []
    for a, b in zip(ring, np.roll(ring, -1, axis=0)):  # straight vertices on some edges
        with_straight.append(a)
        if rng.random() < 0.5:
            with_straight.append(a + rng.uniform(0.2, 0.8) * (b - a))
    outline = np.roll(np.array(with_straight), int(rng.integers(len(with_straight))), axis=0)
    for candidate in (outline, outline[::-1]):
        G, h = hull_constraints(candidate)
        G_ref, h_ref = _qhull_constraints(candidate)
        np.testing.assert_allclose(G, G_ref, atol=1e-12)
        np.testing.assert_allclose(h, h_ref, atol=1e-12)


def test_hull_constraints_non_convex_outline_takes_qhull():
    notch = np.array([[0, 0], [2, 0], [2, 2], [1, 1], [0, 2]], dtype=float)
    G, h = hull_constraints(notch)
    G_ref, h_ref = _qhull_constraints(notch)
    np.testing.assert_allclose(G, G_ref, atol=1e-12)
    np.testing.assert_allclose(h, h_ref, atol=1e-12)
    assert len(G) == 4  # the notch vertex is inside the hull


def test_hull_constraints_repeated_corner_drops_the_zero_length_edge():
    # a triangle with two equal vertices has one edge of no length: no divide by zero, and
    # the two real edges (a segment's two sides) remain
    with np.errstate(all='raise'):
        G, h = hull_constraints(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]]))
    assert len(G) == 2 and np.all(np.isfinite(G)) and np.all(np.isfinite(h))
    np.testing.assert_allclose(np.linalg.norm(G, axis=1), 1.0, rtol=1e-15)
    np.testing.assert_allclose(sorted(G[:, 1]), [-1.0, 1.0], atol=1e-15)
