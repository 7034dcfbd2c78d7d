"""Tests of mesh loading and cleaning (formclosure_core.geometry.mesh_io)."""

import doctest
from pathlib import Path

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import trimesh

from formclosure_core.errors import InvalidParameter, MeshError, MeshNotFound, MeshTooLarge
from formclosure_core.geometry import mesh_io
from formclosure_core.geometry.mesh_io import (load_body, load_mesh, merge_vertices, prepare_mesh,
                                               read_mesh, unique_rows)
from formclosure_core.geometry.pieces import PieceRules

EXAMPLES = Path(__file__).resolve().parents[1] / 'examples'


def _write_obj(path, vertices, faces, objects=None):
    """Write a plain OBJ (1-based indices); ``objects`` splits faces into named objects."""
    lines = ['v ' + ' '.join(repr(float(c)) for c in v) for v in vertices]
    groups = objects or [faces]
    for k, group in enumerate(groups):
        lines.append(f'o piece{k}')
        lines += ['f ' + ' '.join(str(int(i) + 1) for i in f) for f in group]
    path.write_text('\n'.join(lines) + '\n')
    return path


def _boxes_obj(path, bounds_list):
    """Write closed boxes (one OBJ object each) to ``path``."""
    vertices, groups = [], []
    for lo, hi in bounds_list:
        box = trimesh.creation.box(bounds=[lo, hi])
        groups.append(np.asarray(box.faces) + len(vertices))
        vertices += np.asarray(box.vertices).tolist()
    return _write_obj(path, vertices, None, objects=groups)


def test_load_mesh_textured_cube_seams_merged_closed():
    raw = trimesh.load_scene(EXAMPLES / 'cube.obj', process=False)
    (geometry,) = raw.geometry.values()
    assert len(geometry.vertices) == 24 and not geometry.is_watertight  # split at the UV seams
    mesh = load_mesh(EXAMPLES / 'cube.obj')
    assert len(mesh.vertices) == 8 and len(mesh.faces) == 12
    assert mesh.is_watertight and mesh.is_winding_consistent
    np.testing.assert_allclose(mesh.volume, 8.0, rtol=1e-14)
    np.testing.assert_allclose(mesh.center_mass, [0.0, 0.0, 0.0], atol=1e-15)


def test_load_mesh_scale_multiplies_coordinates():
    mesh = load_mesh(EXAMPLES / 'cube.obj', scale=0.25)
    np.testing.assert_allclose(mesh.bounds, [[-0.25] * 3, [0.25] * 3], rtol=1e-15)
    np.testing.assert_allclose(mesh.volume, 0.125, rtol=1e-14)


@pytest.mark.parametrize('scale', [0.0, -1.0, float('nan'), float('inf'), 'big', None])
def test_load_mesh_bad_scale_raises_invalid_parameter(scale):
    with pytest.raises(InvalidParameter, match='scale'):
        load_mesh(EXAMPLES / 'cube.obj', scale=scale)


def test_load_mesh_missing_file_raises_mesh_not_found(tmp_path):
    with pytest.raises(MeshNotFound, match='not found') as info:
        load_mesh(tmp_path / 'nothing.stl')
    assert info.value.code == 'mesh_not_found'


def test_load_mesh_directory_raises_mesh_error(tmp_path):
    folder = tmp_path / 'folder.stl'
    folder.mkdir()
    with pytest.raises(MeshError, match='not a regular file'):
        load_mesh(folder)


def test_load_mesh_unsupported_suffix_raises_mesh_error(tmp_path):
    path = tmp_path / 'cube.txt'
    path.write_text((EXAMPLES / 'cube.obj').read_text())
    with pytest.raises(MeshError, match='unsupported mesh format'):
        load_mesh(path)


@pytest.mark.parametrize('suffix', ['.stl', '.ply', '.glb', '.off', '.obj'])
def test_load_mesh_garbage_bytes_raises_mesh_error(tmp_path, suffix):
    rng = np.random.default_rng(7)
    path = tmp_path / f'garbage{suffix}'
    path.write_bytes(rng.integers(0, 256, size=300, dtype=np.uint8).tobytes())
    with pytest.raises(MeshError) as info:
        load_mesh(path)
    assert not isinstance(info.value, MeshNotFound)


@pytest.mark.parametrize('suffix', ['.obj', '.stl', '.off'])
def test_load_mesh_empty_file_raises_mesh_error(tmp_path, suffix):
    path = tmp_path / f'empty{suffix}'
    path.write_text('')
    with pytest.raises(MeshError):
        load_mesh(path)


def test_load_mesh_vertices_only_raises_no_mesh(tmp_path):
    path = tmp_path / 'points.obj'
    path.write_text('v 0 0 0\nv 1 0 0\nv 0 1 0\n')
    with pytest.raises(MeshError, match='no triangle mesh|no faces'):
        load_mesh(path)


def test_load_mesh_nan_vertex_raises_non_finite(tmp_path):
    path = _write_obj(tmp_path / 'nan.obj', [[0, 0, 0], [1, 0, 0], [0, float('nan'), 0]],
                      [[0, 1, 2]])
    with pytest.raises(MeshError, match='non-finite'):
        load_mesh(path)


def test_load_mesh_zero_area_raises_mesh_error(tmp_path):
    path = _write_obj(tmp_path / 'flat.obj', [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]],
                      [[0, 1, 2], [1, 2, 3]])
    with pytest.raises(MeshError, match='zero area'):
        load_mesh(path)


def test_load_mesh_overlapping_boxes_united_volume_counts_overlap_once():
    mesh = load_mesh(EXAMPLES / 'two_boxes_overlap.obj')
    # A = [0,2]^3 (8) and B = [1,3] x [0.5,1.5]^2 (2) overlap in [1,2] x [0.5,1.5]^2 (1)
    assert mesh.is_watertight and mesh.is_winding_consistent
    np.testing.assert_allclose(mesh.volume, 9.0, rtol=1e-12)
    np.testing.assert_allclose(mesh.center_mass, [(8 * 1.0 + 1 * 2.5) / 9, 1.0, 1.0], rtol=1e-12)
    # the outer surface only: no vertex strictly inside A
    inside = np.all((mesh.vertices > 1e-9) & (mesh.vertices < 2 - 1e-9), axis=1)
    assert not inside.any()


def test_load_mesh_union_keeps_input_vertices_exact():
    mesh = load_mesh(EXAMPLES / 'two_boxes_overlap.obj', scale=0.1)
    raw = trimesh.load_scene(EXAMPLES / 'two_boxes_overlap.obj', process=False)
    (geometry,) = raw.geometry.values()
    original = {tuple(v) for v in (np.asarray(geometry.vertices) * 0.1).tolist()}
    exact = sum(tuple(v) in original for v in mesh.vertices.tolist())
    assert exact == 12  # A's 8 corners and B's 4 outer corners survive bit for bit


def test_load_body_disjoint_boxes_two_shells_with_gap(tmp_path):
    path = _boxes_obj(tmp_path / 'apart.obj', [([0, 0, 0], [1, 1, 1]), ([3, 0, 0], [4, 1, 1])])
    body = load_body(path)
    assert body.shells == 2 and body.shell_gap == pytest.approx(2.0, rel=1e-12)
    np.testing.assert_allclose(body.solid.volume, 2.0, rtol=1e-12)
    (warning,) = body.warnings(float(np.linalg.norm(np.ptp(body.mesh.vertices, axis=0))))
    assert '2 separate shells' in warning and 'largest gap' in warning
    assert '2 mesh units' in warning


def test_load_body_disjoint_boxes_refused_when_connection_required(tmp_path):
    path = _boxes_obj(tmp_path / 'apart.obj', [([0, 0, 0], [1, 1, 1]), ([3, 0, 0], [4, 1, 1])])
    with pytest.raises(MeshError, match='2 pieces that stay disconnected'):
        load_body(path, rules=PieceRules(require_connected=True))


def test_load_body_three_shells_largest_gap_joins_them_all(tmp_path):
    # gaps between neighbours: 3.5 (second box to the third) and 3.0 (third to the fourth)
    bounds = [([0, 0, 0], [1, 1, 1]), ([0.5, 0.5, 0.5], [1.5, 1.5, 1.5]), ([5, 0, 0], [6, 1, 1]),
              ([9, 0, 0], [10, 1, 1])]
    body = load_body(_boxes_obj(tmp_path / 'apart3.obj', bounds))
    assert body.shells == 3 and body.shell_gap == pytest.approx(3.5, rel=1e-12)
    with pytest.raises(MeshError, match='3 pieces that stay disconnected'):
        load_body(tmp_path / 'apart3.obj', rules=PieceRules(require_connected=True))


def test_load_body_open_piece_beside_closed_one_kept_as_surface(tmp_path):
    box = trimesh.creation.box()
    faces = np.asarray(box.faces)
    other = faces[:-2] + 8  # a second box with one side missing
    vertices = np.vstack([box.vertices, np.asarray(box.vertices) + [3.0, 0.0, 0.0]])
    path = _write_obj(tmp_path / 'open_pieces.obj', vertices, None, objects=[faces, other])
    body = load_body(path)
    assert body.pieces == 2 and body.open_pieces == 1 and not body.closed
    assert len(body.mesh.faces) == 12 + 10
    np.testing.assert_allclose(body.solid.center_mass, [0.0, 0.0, 0.0], atol=1e-12)
    (warning,) = body.warnings(1.0)
    assert '1 of the 2 pieces are open' in warning and 'centre of mass' in warning


def _four_pieces():
    """A closed box, an inside-out one, an open one, one with a flipped triangle: one mesh."""
    box = trimesh.creation.box()
    faces = np.asarray(box.faces)
    inverted, flipped = faces[:, ::-1] + 8, faces.copy() + 24
    flipped[0] = flipped[0, ::-1]
    vertices = np.vstack([np.asarray(box.vertices) + [3.0 * k, 0.0, 0.0] for k in range(4)])
    mesh = trimesh.Trimesh(vertices, np.vstack([faces, inverted, faces[:-2] + 16, flipped]),
                           process=False)
    return mesh, mesh_io.face_components(mesh)


def test_closed_pieces_are_what_trimesh_calls_closed_and_orient_leaves_alone():
    from formclosure_core.geometry.pieces import _solid
    mesh, labels = _four_pieces()
    pieces = mesh_io.split_pieces(mesh, labels)
    plain = [mesh.submesh([np.flatnonzero(labels == k)], append=True) for k in range(4)]
    for fast, slow in zip(pieces, plain):  # the same arrays as trimesh's submesh
        np.testing.assert_array_equal(fast.vertices, slow.vertices)
        np.testing.assert_array_equal(fast.faces, slow.faces)
    closed = mesh_io.closed_pieces(mesh, labels)
    assert closed.tolist() == [True, False, False, False]
    assert closed.tolist() == [_solid(piece) for piece in plain]  # trimesh's own tests
    mesh_io.orient_outward(plain[0])
    np.testing.assert_array_equal(plain[0].faces, pieces[0].faces)  # nothing to repair


def test_prepare_body_repairs_only_the_pieces_that_are_not_closed():
    # the same body as orienting every piece with trimesh and testing each (the plain path)
    from formclosure_core.geometry.pieces import body_from_pieces, PieceRules as Rules
    mesh, labels = _four_pieces()
    body = mesh_io.prepare_body(mesh.vertices, mesh.faces)
    plain = [mesh.submesh([np.flatnonzero(labels == k)], append=True) for k in range(4)]
    for piece in plain:
        mesh_io.orient_outward(piece)
    expected = body_from_pieces(plain, Rules(), mesh_io.DEFAULT_TOLERANCES,
                                source=trimesh.Trimesh(mesh.vertices, mesh.faces, process=False))
    assert (body.pieces, body.open_pieces, body.shells) == (4, 1, 3)
    assert (expected.pieces, expected.open_pieces, expected.shells) == (4, 1, 3)
    np.testing.assert_array_equal(body.mesh.vertices, expected.mesh.vertices)
    np.testing.assert_array_equal(body.mesh.faces, expected.mesh.faces)


def test_load_mesh_max_faces_refused_before_union(tmp_path, monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError('union reached')

    monkeypatch.setattr(mesh_io, 'body_from_pieces', fail)
    with pytest.raises(MeshTooLarge, match='24 triangles'):
        load_mesh(EXAMPLES / 'two_boxes_overlap.obj', max_faces=23)


def test_load_mesh_glb_scene_concatenated_with_transforms(tmp_path):
    scene = trimesh.Scene()
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    scene.add_geometry(box, node_name='a', geom_name='a')
    moved = trimesh.transformations.translation_matrix([1.0, 0.0, 0.0])
    scene.add_geometry(box.copy(), node_name='b', geom_name='b', transform=moved)
    path = tmp_path / 'scene.glb'
    path.write_bytes(scene.export(file_type='glb'))
    mesh = load_mesh(path)
    # [-1,1]^3 and [0,2] x [-1,1]^2 unite into [-1,2] x [-1,1]^2
    np.testing.assert_allclose(mesh.bounds, [[-1, -1, -1], [2, 1, 1]], atol=1e-6)
    np.testing.assert_allclose(mesh.volume, 12.0, rtol=1e-6)


@pytest.mark.parametrize('file_type', ['ply', 'off', 'stl', 'stl_ascii', 'obj'])
def test_load_mesh_formats_round_trip_same_solid(tmp_path, file_type):
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    suffix = 'stl' if file_type.startswith('stl') else file_type
    path = tmp_path / f'box.{suffix}'
    data = box.export(file_type=file_type)
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    mesh = load_mesh(path)
    assert len(mesh.vertices) == 8 and mesh.is_watertight
    np.testing.assert_allclose(mesh.volume, 6.0, rtol=1e-6)


def test_load_mesh_inverted_winding_reoriented(tmp_path):
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    path = _write_obj(tmp_path / 'inverted.obj', box.vertices, np.asarray(box.faces)[:, ::-1])
    mesh = load_mesh(path)
    np.testing.assert_allclose(mesh.volume, 8.0, rtol=1e-14)


def test_load_mesh_inconsistent_winding_fixed(tmp_path):
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    faces = np.asarray(box.faces).copy()
    faces[[1, 4, 7]] = faces[[1, 4, 7]][:, ::-1]
    path = _write_obj(tmp_path / 'mixed.obj', box.vertices, faces)
    mesh = load_mesh(path)
    assert mesh.is_winding_consistent
    np.testing.assert_allclose(mesh.volume, 8.0, rtol=1e-14)


def test_load_mesh_open_prism_kept_open_normals_out():
    mesh = load_mesh(EXAMPLES / 'prism_open.stl')
    assert not mesh.is_watertight and mesh.is_winding_consistent
    assert len(mesh.faces) == 16 and len(mesh.vertices) == 12
    centres = mesh.triangles_center
    outward = np.einsum('ij,ij->i', mesh.face_normals, centres - [0.0, 0.0, 0.0])
    assert np.all(outward > 0.0)


def test_load_mesh_open_prism_inverted_file_flipped_out(tmp_path):
    raw = load_mesh(EXAMPLES / 'prism_open.stl')
    path = _write_obj(tmp_path / 'inside_out.obj', raw.vertices, np.asarray(raw.faces)[:, ::-1])
    mesh = load_mesh(path)
    outward = np.einsum('ij,ij->i', mesh.face_normals, mesh.triangles_center)
    assert np.all(outward > 0.0)


def test_prepare_mesh_bad_indices_raises_mesh_error():
    with pytest.raises(MeshError, match='out of range'):
        prepare_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]])


def test_prepare_mesh_duplicate_triangles_dropped():
    box = trimesh.creation.box()
    faces = np.vstack([box.faces, box.faces[:3]])
    mesh = prepare_mesh(box.vertices, faces)
    assert len(mesh.faces) == 12 and mesh.is_watertight


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_merge_vertices_duplicated_shuffled_input_same_triangles(seed):
    rng = np.random.default_rng(seed)
    box = trimesh.creation.box(extents=rng.uniform(0.5, 3.0, size=3))
    corners = np.asarray(box.triangles).reshape(-1, 3)  # one copy per triangle corner
    order = rng.permutation(len(corners))
    vertices = corners[order]
    faces = np.argsort(order).reshape(-1, 3)  # the same triangles, through the shuffle
    merged_vertices, merged_faces = merge_vertices(vertices, faces)
    assert len(merged_vertices) == 8
    np.testing.assert_array_equal(merged_vertices[merged_faces], box.triangles)
    first_seen = [tuple(v) for v in vertices.tolist()]
    positions = [first_seen.index(tuple(v)) for v in merged_vertices.tolist()]
    assert positions == sorted(positions)  # first-occurrence order kept


def test_mesh_io_docstring_examples_pass():
    result = doctest.testmod(mesh_io)
    assert result.attempted > 0 and result.failed == 0


def test_read_mesh_instanced_scene_counts_faces_before_expanding(tmp_path):
    # one 12-triangle box used by 50 nodes: 600 triangles once multiplied out
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(), geom_name='box', node_name='n0')
    for i in range(1, 50):
        scene.graph.update(frame_to=f'n{i}', frame_from=scene.graph.base_frame, geometry='box',
                           matrix=trimesh.transformations.translation_matrix([3.0 * i, 0, 0]))
    assert len(scene.geometry) == 1 and len(scene.graph.nodes_geometry) == 50
    path = tmp_path / 'instanced.glb'
    scene.export(str(path))
    with pytest.raises(MeshTooLarge, match='600 triangles'):
        read_mesh(path, max_faces=599)
    _, faces, _ = read_mesh(path, max_faces=600)
    assert len(faces) == 600


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 60), st.integers(1, 4),
       st.sampled_from([3, 40, 2**40]))
def test_unique_rows_is_numpy_unique_of_rows(seed, count, width, spread):
    # packed keys where the ranges allow (3, 40), lexsort beyond (2**40 in 4 columns)
    rows = np.random.default_rng(seed).integers(-spread, spread, size=(count, width))
    first, inverse, counts = unique_rows(rows)
    if count == 0:
        assert len(first) == len(inverse) == len(counts) == 0
        return
    _, expected_first, expected_inverse, expected_counts = np.unique(
        rows, axis=0, return_index=True, return_inverse=True, return_counts=True)
    np.testing.assert_array_equal(first, expected_first)
    np.testing.assert_array_equal(inverse, expected_inverse.reshape(-1))
    np.testing.assert_array_equal(counts, expected_counts)
