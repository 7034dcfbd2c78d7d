"""
One rigid body per mesh file (``geometry.pieces``): slits closed, shells kept, open pieces kept.

Ground truth: a solid cut into pieces that are moved apart by a gap below ``piece_gap`` (or into
each other) loads with the faces, centre of mass and grasp verdicts of the same solid loaded
whole, stretched by the gap (``asset_cases``). Tolerances: face areas to 1e-6 relative, the
centre of mass to 1e-6 of L, planes to 1e-9 of L (the issue's), closure margins to 1e-6.
"""

import json

from hypothesis import example, given, settings, strategies as st
import numpy as np
import pytest
from scipy.spatial import ConvexHull
import trimesh

from asset_cases import (box, cut_apart, EXAMPLES, FIXTURES, l_block, largest_faces_request,
                         matched_faces, ROOT, slabs, stretched, stretched_points, write_pieces)
import formclosure_core
from formclosure_core.errors import UnknownFace
from formclosure_core.geometry.mesh_cache import MeshCache
from formclosure_core.geometry.object_model import load_object, object_from_mesh
from formclosure_core.geometry.mesh_io import load_mesh
from formclosure_core.geometry.pieces import (convex_intersection, convex_intersection_reference,
                                              PieceRules, planar_polygons, planar_polygons_of,
                                              planar_polygons_reference)
from formclosure_core.tolerances import DEFAULT_TOLERANCES

EXTENTS = np.array([3.0, 1.0, 2.0])
DIAGONAL = float(np.linalg.norm(EXTENTS))
# Two more fixed contacts on the first slab (faces y = 0 and z = 0), whatever the second's shift:
# a request needs three contacts (two point contacts are refused before the mesh is loaded).
SLAB_CONTACTS = [{'position': [0.5, 0.0, 1.0]}, {'position': [0.5, 0.5, 0.0]}]
# The same on examples/two_boxes_overlap.obj (box A = [0, 2]^3, faces x = 0 and y = 0).
OVERLAP_CONTACTS = [{'position': [0.0, 1.0, 1.0]}, {'position': [1.0, 0.0, 1.0]}]
FRACTIONS = [1e-6, 1e-5, 1e-4, 9e-4]  # gaps, as fractions of the diagonal: all below 1e-3


def assert_same_object(united, whole):
    """Faces (normals, areas, planes), centre of mass and L of two models agree."""
    length = whole.characteristic_length
    for face, expected in matched_faces(united, whole):
        assert face.area == pytest.approx(expected.area, rel=1e-6)
        corners = np.asarray(united.mesh.vertices)[np.unique(united.mesh.faces[face.triangles])]
        heights = (corners - expected.origin) @ expected.normal
        assert np.abs(heights).max() <= 1e-9 * length  # the file's plane, kept
    np.testing.assert_allclose(united.center_of_mass, whole.center_of_mass, atol=1e-6 * length)
    assert united.characteristic_length == pytest.approx(length, rel=1e-6)


def grasp_document(model, positions):
    """
    A check document of contacts at ``positions`` with the model's face normals and centre.

    Normals are rounded to 12 digits: without a face, ``friction.tangent_basis`` takes a
    pyramid's first edge from the world axis least aligned with the normal, and a rounding-level
    coordinate (1e-17 where the other model has 0) picks another axis and turns the pyramid.
    """
    _, distance, faces = model.closest_point(positions)
    assert distance.max() <= 1e-9 * model.characteristic_length
    normals = [np.round(model.faces[f].normal, 12) + 0.0 for f in faces]
    return {'center_of_mass': model.center_of_mass.tolist(), 'friction_coefficient': 0.6,
            'cone_edges': 6, 'contacts': [{'position': p.tolist(), 'normal': n.tolist()}
                                          for p, n in zip(positions, normals)]}


@pytest.mark.parametrize('fraction', FRACTIONS + [-f for f in FRACTIONS])
@pytest.mark.parametrize('count', [2, 4])
def test_pieces_slabs_across_small_gaps_unite_into_the_whole_box(tmp_path, fraction, count):
    shift = fraction * DIAGONAL
    path = write_pieces(tmp_path / 'slabs.obj', slabs(EXTENTS, count, shift))
    united = load_object(path)
    whole_extents = EXTENTS + [(count - 1) * shift, 0.0, 0.0]
    whole = object_from_mesh(box([0, 0, 0], whole_extents))
    assert united.body.pieces == count and united.body.shells == 1
    assert united.watertight and united.warnings == ()
    assert len(united.faces) == 6
    assert_same_object(united, whole)
    np.testing.assert_allclose(united.body.solid.volume, np.prod(whole_extents), rtol=1e-9)


def test_pieces_gap_wider_than_piece_gap_leaves_two_shells(tmp_path):
    shift = 2e-3 * DIAGONAL
    path = write_pieces(tmp_path / 'apart.obj', slabs(EXTENTS, 2, shift))
    model = load_object(path)
    assert model.body.shells == 2 and model.body.slits == 0
    assert model.body.shell_gap == pytest.approx(shift, rel=1e-9)
    assert len(model.faces) == 12 and any('2 separate shells' in w for w in model.warnings)
    closed = load_object(path, rules=PieceRules(piece_gap=3e-3))
    assert closed.body.shells == 1 and len(closed.faces) == 6


def test_pieces_piece_gap_zero_joins_no_gap(tmp_path):
    path = write_pieces(tmp_path / 'near.obj', slabs(EXTENTS, 2, 1e-5 * DIAGONAL))
    assert load_object(path, rules=PieceRules(piece_gap=0.0)).body.shells == 2
    assert load_object(path).body.shells == 1


def test_pieces_two_shells_ten_percent_apart_planned_with_warning(tmp_path):
    pieces = [box([0, 0, 0], [1, 1, 1]), box([1.1, 0, 0], [2.1, 1, 1])]
    path = write_pieces(tmp_path / 'two_shells.obj', pieces)
    request = {'request_id': 'shells', 'mesh_path': str(path),
               'fixed_contacts': [{'position': [0.0, 0.5, 0.5]}, {'position': [2.1, 0.5, 0.5]},
                                  {'position': [0.5, 0.5, 1.0]}, {'position': [1.6, 0.5, 0.0]}],
               'free_faces': [{'normal': [0, -1, 0], 'point': [0.5, 0.0, 0.5]}],
               'time_budget_s': 5.0}
    result = formclosure_core.plan(request)
    assert result['status'] in ('ok', 'no_solution', 'infeasible'), result.get('error')
    assert any('2 separate shells' in w and '0.1 mesh units' in w for w in result['warnings'])
    refused = formclosure_core.plan({**request, 'require_connected': True})
    assert refused['error']['code'] == 'mesh_error'
    assert '2 pieces that stay disconnected' in refused['error']['message']


def test_pieces_open_piece_beside_closed_ones_is_surface_with_closed_centre(tmp_path):
    closed = [box([0, 0, 0], [1, 1, 1]), box([1, 0, 0], [2, 1, 1])]
    sheet = trimesh.Trimesh([[0, 0, 2], [2, 0, 2], [2, 1, 2], [0, 1, 2]], [[0, 1, 2], [0, 2, 3]])
    path = write_pieces(tmp_path / 'open_beside.obj', closed + [sheet])
    faces = formclosure_core.list_faces(str(path))
    assert 'error' not in faces and not faces['watertight']
    np.testing.assert_allclose(faces['center_of_mass'], [1.0, 0.5, 0.5], atol=1e-12)
    assert any('1 of the 3 pieces are open' in w for w in faces['warnings'])
    normals = {tuple(np.round(f['normal'], 9)) for f in faces['faces']}
    assert len(faces['faces']) == 7 and (0.0, 0.0, 1.0) in normals  # the box's 6 and the sheet


@pytest.mark.parametrize('shift', [0.0, 1e-4 * DIAGONAL])  # touching, and a slit closed
def test_pieces_selector_on_a_removed_face_is_unknown_inside_the_united_body(tmp_path, shift):
    path = write_pieces(tmp_path / 'slabs.obj', slabs(EXTENTS, 2, shift))
    request = {'request_id': 'removed', 'mesh_path': str(path),
               'fixed_contacts': [{'position': [0.0, 0.5, 1.0]}] + SLAB_CONTACTS,
               'free_faces': [{'normal': [1, 0, 0], 'point': [1.5, 0.5, 1.0]}]}  # the cut face
    result = formclosure_core.plan(request)
    assert result['error']['code'] == 'unknown_face', result.get('error')
    message = result['error']['message']
    assert 'the nearest face with that normal is' in message
    assert 'an interface between pieces, inside the united body' in message
    outer = load_object(path).select_face({'normal': [1, 0, 0], 'point': [3.0 + shift, 0.5, 1.0]})
    assert f'is {outer.index}, {1.5 + shift:.6g} mesh units from the point' in message


@pytest.mark.parametrize('shift', [0.0, 1e-4 * DIAGONAL])
def test_pieces_selector_on_a_face_the_union_enlarged_picks_it(tmp_path, shift):
    model = load_object(write_pieces(tmp_path / 'slabs.obj', slabs(EXTENTS, 2, shift)))
    top = model.select_face({'normal': [0, 0, 1], 'point': [0.5, 0.5, 2.0]})
    assert top.area == pytest.approx(3.0 + shift, rel=1e-9)
    assert model.select_face({'normal': [0, 0, 1], 'point': [2.5 + shift, 0.5, 2.0]}) is top


def test_pieces_selector_near_a_closed_slit_allows_the_slits_width(tmp_path):
    model = load_object(write_pieces(tmp_path / 'slabs.obj', slabs(EXTENTS, 2, 1e-4 * DIAGONAL)))
    gap = model.body.slit_gap
    diagonal = np.linalg.norm(np.ptp(model.body.source.vertices, axis=0))
    assert model.body.slits > 0 and gap == pytest.approx(1e-3 * diagonal, rel=1e-12)
    assert gap > model.tol.face_selector_distance * model.characteristic_length
    top = model.select_face({'normal': [0, 0, 1], 'point': [0.5, 0.5, 2.0]})
    assert model.select_face({'normal': [0, 0, 1], 'point': [1.5, 0.5, 2.0 + 0.5 * gap]}) is top
    with pytest.raises(UnknownFace, match='the nearest face with that normal is'):
        model.select_face({'normal': [0, 0, 1], 'point': [0.2, 0.5, 2.0 + 0.5 * gap]})


def test_pieces_contact_between_pieces_is_inside_the_united_body(tmp_path):
    path = write_pieces(tmp_path / 'slabs.obj', slabs(EXTENTS, 2, 1e-4 * DIAGONAL))
    request = {'request_id': 'inside', 'mesh_path': str(path),
               'fixed_contacts': [{'position': [1.5, 0.5, 1.0]}] + SLAB_CONTACTS,  # the cut face
               'free_faces': [0]}
    result = formclosure_core.plan(request)
    assert result['error']['code'] == 'contact_off_surface'
    assert 'inside the united body' in result['error']['message']
    overlap = {'request_id': 'overlap', 'mesh_path': str(EXAMPLES / 'two_boxes_overlap.obj'),
               'fixed_contacts': [{'position': [2.0, 1.0, 1.0]}] + OVERLAP_CONTACTS,
               'free_faces': [0]}
    message = formclosure_core.plan(overlap)['error']['message']
    assert 'inside the united body' in message  # A's face x = 2, inside B
    outside = formclosure_core.plan({**request, 'fixed_contacts': [{'position': [1.5, 5.0, 1.0]}]
                                     + SLAB_CONTACTS})
    assert outside['error']['code'] == 'contact_off_surface'
    assert 'inside' not in outside['error']['message']


CUTS = st.tuples(st.sampled_from([0, 1, 2]), st.floats(0.1, 0.9),
                 st.sampled_from(FRACTIONS + [-f for f in FRACTIONS[:3]]))


@settings(max_examples=12, deadline=None)
@given(cut=CUTS)
def test_pieces_cut_solid_keeps_faces_and_closure_verdicts(tmp_path_factory, cut):
    axis, where, fraction = cut
    mesh = l_block()
    low, high = mesh.bounds[0][axis], mesh.bounds[1][axis]
    at = low + where * (high - low)
    if np.min(np.abs(np.asarray(mesh.vertices)[:, axis] - at)) < 0.05:
        at += 0.1  # keep the cut away from the block's vertices (both sides stay boxes)
    shift = fraction * float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    folder = tmp_path_factory.mktemp('cut')
    pieces_path = write_pieces(folder / 'pieces.obj', cut_apart(mesh, axis, at, shift))
    whole_path = write_pieces(folder / 'whole.obj', [stretched(mesh, axis, at, shift)])
    united, whole = load_object(pieces_path), load_object(whole_path)
    assert united.body.shells == 1 and united.watertight
    assert_same_object(united, whole)
    # the same grasps on both: contacts at face points of the whole, with each model's own
    # normals and centre of mass (the pyramids' first edge follows the normal alone, so that
    # the two face frames, which may break ties differently, play no part)
    rng = np.random.default_rng(int(1e6 * where) + axis)
    inner = [f for f in whole.faces if f.contains(f.lam(f.centroid), 0.05)]  # interior points
    for _ in range(3):
        faces = [inner[i] for i in rng.choice(len(inner), size=4, replace=False)]
        positions = np.array([f.centroid for f in faces])
        verdicts = [formclosure_core.check(grasp_document(model, positions))
                    for model in (united, whole)]
        assert verdicts[0]['form_closure'] == verdicts[1]['form_closure']
        if verdicts[1]['lp_margin'] is not None:
            assert verdicts[0]['lp_margin'] == pytest.approx(verdicts[1]['lp_margin'], abs=1e-6)


def test_pieces_cut_l_block_plans_as_the_whole(tmp_path):
    mesh, axis, at, shift = l_block(), 0, 0.5, 2e-4 * 3.0
    pieces_path = write_pieces(tmp_path / 'pieces.obj', cut_apart(mesh, axis, at, shift))
    whole_path = write_pieces(tmp_path / 'whole.obj', [stretched(mesh, axis, at, shift)])
    request = json.loads((EXAMPLES / 'plan_l_block.json').read_text())
    for entry in request['fixed_contacts'] + request['free_faces']:
        key = 'position' if 'position' in entry else 'point'
        entry[key] = stretched_points([entry[key]], axis, at, shift)[0].tolist()
    answers = [formclosure_core.plan({**request, 'mesh_path': str(p)})
               for p in (pieces_path, whole_path)]
    assert answers[1]['status'] == 'ok'
    assert answers[0]['status'] == answers[1]['status']
    for a, b in zip(answers[0]['contacts'], answers[1]['contacts']):
        np.testing.assert_allclose(a['position'], b['position'], atol=1e-6)
    assert answers[0]['quality']['u'] == pytest.approx(answers[1]['quality']['u'], abs=1e-6)


FIXTURE_FILES = sorted(FIXTURES.glob('*_coacd.obj'))


def assert_fixtures_listed():
    manifest = json.loads((FIXTURES / 'MANIFEST.json').read_text())
    assert sorted(manifest) == [p.name for p in FIXTURE_FILES]
    return manifest


@pytest.mark.parametrize('path', FIXTURE_FILES, ids=lambda p: p.stem)
def test_pieces_coacd_decomposition_is_one_closed_body(path):
    pieces = assert_fixtures_listed()[path.name]['pieces']
    model = load_object(path)
    assert model.body.pieces == pieces and model.body.open_pieces == 0
    assert model.body.shells == 1 and model.watertight and model.warnings == ()
    assert model.body.solid.volume > 0.0


def test_pieces_coacd_decompositions_are_planned():
    statuses = {}
    for path in FIXTURE_FILES:
        result = formclosure_core.plan(largest_faces_request(load_object(path), path, 2.0))
        assert result['status'] != 'error', (path.name, result.get('error'))
        statuses[path.stem] = result['status']
    assert list(statuses.values()).count('ok') >= len(statuses) - 2, statuses


def test_pieces_cache_keys_carry_the_piece_rules(tmp_path):
    path = write_pieces(tmp_path / 'slabs.obj', slabs(EXTENTS, 2, 2e-3 * DIAGONAL))
    cache = MeshCache()
    apart = cache.load(path)
    assert cache.load(path) is apart and cache.hits == 1
    joined = cache.load(path, rules=PieceRules(piece_gap=3e-3))
    assert joined is not apart and joined.body.shells == 1 and apart.body.shells == 2


def test_pieces_python_api_loads_an_unchanged_file_once(tmp_path, monkeypatch):
    from formclosure_core.geometry import mesh_cache
    path = write_pieces(tmp_path / 'once.obj', slabs(EXTENTS, 2, 1e-4 * DIAGONAL))
    calls = []
    real = mesh_cache.load_object

    def counting(*args, **kwargs):
        calls.append(args[0])
        return real(*args, **kwargs)
    monkeypatch.setattr(mesh_cache, 'load_object', counting)
    request = {'request_id': 'once', 'mesh_path': str(path),
               'fixed_contacts': [{'position': [0.0, 0.5, 1.0]}] + SLAB_CONTACTS,
               'free_faces': [0]}
    first, second = formclosure_core.plan(request), formclosure_core.plan(request)
    assert first['status'] == second['status'] != 'error'
    assert len(calls) == 1
    write_pieces(path, slabs(EXTENTS, 2, 2e-4 * DIAGONAL))  # changed: loaded again
    formclosure_core.plan(request)
    assert len(calls) == 2


def test_pieces_convex_intersection_of_squares():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    moved = square + 1.0
    overlap = convex_intersection(square, moved[::-1])  # either orientation
    assert overlap is not None
    np.testing.assert_allclose(sorted(map(tuple, overlap)), [(1, 1), (1, 2), (2, 1), (2, 2)])
    assert convex_intersection(square, square + 3.0) is None
    assert convex_intersection(square, square + [2.0, 0.0]) is None  # touching: no area


def test_pieces_cut_at_an_eighth_of_the_height_keeps_the_faces_but_a_last_sliver(tmp_path):
    # found by hypothesis in test_pieces_cut_solid_keeps_faces_and_closure_verdicts: with
    # manifold3d 3.5 (not 3.0, not 4.0) this cut leaves a 1.3e-8 sliver triangle on the x = 2
    # plane that no edge joins to its face (a T-junction of the union), one face more than the
    # whole. Harmless: faces are indexed by area, so the sliver is the last face and no index
    # moves; a selector picks it only for a point inside it
    mesh, axis, at = l_block(), 2, 0.125
    diagonal = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    shift = 1e-4 * diagonal
    united = load_object(write_pieces(tmp_path / 'pieces.obj', cut_apart(mesh, axis, at, shift)))
    whole = load_object(write_pieces(tmp_path / 'whole.obj', [stretched(mesh, axis, at, shift)]))
    slivers = [f.index for f in united.faces if f.area < 1e-6 * diagonal ** 2]
    assert len(slivers) <= 1 and len(united.faces) - len(slivers) == len(whole.faces)
    assert slivers in ([], [len(united.faces) - 1])
    kept = [f.area for f in united.faces if f.index not in slivers]
    np.testing.assert_allclose(kept, [f.area for f in whole.faces], rtol=1e-6)


def _polygons(points, normals, starts):
    """Split ``planar_polygons``' arrays into (corners, normal) per polygon."""
    ends = np.append(starts[1:], len(points))
    return [(points[a:b], n) for a, b, n in zip(starts, ends, normals)]


def assert_same_polygons(fast, reference):
    """The same polygons in the same order, each the same corners from some first corner."""
    fast, reference = _polygons(*fast), _polygons(*reference)
    assert len(fast) == len(reference)
    for (corners, normal), (expected, expected_normal) in zip(fast, reference):
        assert len(corners) == len(expected)
        np.testing.assert_allclose(normal, expected_normal, rtol=0.0, atol=1e-15)
        assert any(np.allclose(np.roll(corners, r, axis=0), expected, rtol=0.0, atol=1e-12)
                   for r in range(len(corners)))


@pytest.mark.parametrize('name', ['l_block_coacd.obj', 'torus_fine_coacd.obj', 'cup_coacd.obj'])
def test_pieces_planar_polygons_fast_agrees_with_reference_on_decompositions(name):
    mesh = trimesh.load(FIXTURES / name, force='mesh')
    length = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    for piece in mesh.split(only_watertight=False):
        args = (piece, DEFAULT_TOLERANCES, length)
        assert_same_polygons(planar_polygons(*args), planar_polygons_reference(*args))


@pytest.mark.parametrize('name', ['union4_coacd.obj', 'torus_vhacd.obj'])
def test_pieces_planar_polygons_of_all_pieces_at_once_agrees_with_each_alone(name):
    # one pass over the stacked pieces gives each piece the polygons of the reference on it
    mesh = trimesh.load(ROOT / 'benchmarks' / 'objects' / name, force='mesh')
    length = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    pieces = mesh.split(only_watertight=False)
    assert len(pieces) > 10
    for piece, arrays in zip(pieces, planar_polygons_of(pieces, DEFAULT_TOLERANCES, length)):
        assert_same_polygons(arrays, planar_polygons_reference(piece, DEFAULT_TOLERANCES, length))


@pytest.mark.parametrize('name', ['l_block.obj', 'cylinder.stl', 'two_boxes_overlap.obj'])
def test_pieces_planar_polygons_fast_agrees_with_reference_on_non_convex_solids(name):
    mesh = load_mesh(EXAMPLES / name)
    args = (mesh, DEFAULT_TOLERANCES, float(np.linalg.norm(np.ptp(mesh.vertices, axis=0))))
    assert_same_polygons(planar_polygons(*args), planar_polygons_reference(*args))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(5, 40))
@example(768, 23)  # a corner of turn sine 4.4e-10 that Qhull kept and the loop walk dropped
def test_pieces_planar_polygons_fast_agrees_with_reference_on_random_hulls(seed, count):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(count, 3)) * rng.uniform(0.1, 3.0, size=3)
    if rng.uniform() < 0.5 and np.count_nonzero(points[:, 2] < 0.0) >= 4:
        # a cut hull (points below the plane z = 0 and their shadows on it): a large planar
        # face with many corners
        points = np.vstack([points[points[:, 2] < 0.0], points * [1.0, 1.0, 0.0]])
    hull = trimesh.convex.convex_hull(points)
    args = (hull, DEFAULT_TOLERANCES, float(np.linalg.norm(np.ptp(hull.vertices, axis=0))))
    assert_same_polygons(planar_polygons(*args), planar_polygons_reference(*args))


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(['random', 'same', 'reversed', 'inside']))
def test_pieces_convex_intersection_fast_gives_the_reference_points(seed, kind):
    # the clip on Python floats does the reference's arithmetic: the same points, bit for bit
    rng = np.random.default_rng(seed)
    hull = ConvexHull(rng.normal(size=(rng.integers(3, 14), 2)))
    p = hull.points[hull.vertices]
    q = {'random': lambda: rng.normal(size=(12, 2)) * rng.uniform(0.2, 2.0) + rng.normal(size=2),
         'same': lambda: p.copy(), 'reversed': lambda: p[::-1].copy(),
         'inside': lambda: 0.5 * p + 0.25 * p.mean(axis=0)}[kind]()
    q = q[ConvexHull(q).vertices]
    fast, reference = convex_intersection(p, q), convex_intersection_reference(p, q)
    assert (fast is None) == (reference is None)
    if reference is not None:
        np.testing.assert_array_equal(fast, reference)
