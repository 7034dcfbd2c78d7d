"""Tests of the result-document -> message conversions (pure: no node, no rclpy.init)."""

import json
import math

from builtin_interfaces.msg import Time
from formclosure_core.documents.plan import error_result
from formclosure_core.documents.schemas import parse_json, validate
from formclosure_core.tolerances import DEFAULT_TOLERANCES
from formclosure_ros import conversions
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from visualization_msgs.msg import Marker

TOL = DEFAULT_TOLERANCES
S2 = math.sqrt(0.5)


def rotate(q, v):
    """Rotate v by the unit quaternion q = (x, y, z, w) (Rodrigues form, written out here)."""
    u, w = np.asarray(q[:3], dtype=float), float(q[3])
    v = np.asarray(v, dtype=float)
    return v + 2.0 * w * np.cross(u, v) + 2.0 * np.cross(u, np.cross(u, v))


def contact(role, finger, face, position, inward, axis, half=0.1):
    """A contact at lambda (0.5, 0.5) with the square region of ``half`` side about it."""
    second = np.cross(-np.asarray(inward, float), axis)  # lambda2 axis: outward normal x lambda1
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]  # counter-clockwise seen from outside
    points = [(np.asarray(position) + half * (a * np.asarray(axis) + b * second)).tolist()
              for a, b in corners]
    return {'role': role, 'finger': finger, 'face': face, 'position': list(position),
            'normal': [-c for c in inward], 'inward_normal': list(inward),
            'lambda1_axis': list(axis), 'lambda': [0.5, 0.5],
            'region': {'points': points,
                       'lambda': [[0.5 + half * a, 0.5 + half * b] for a, b in corners]},
            'slip_radius': half}


def cube_result():
    """Return a hand-made ok result on the cube [-1, 1]^3: a fixed and a free contact."""
    return {'request_id': 'r1', 'frame_id': 'cube', 'status': 'ok', 'form_closure': True,
            'message': 'hand-made', 'units': 'mesh units (after mesh_scale); object frame',
            'friction_coefficient': 0.5, 'cone_edges': 4, 'characteristic_length': 2.0,
            'contacts': [contact('fixed', 0, 0, (1.0, 0.2, 0.0), (-1.0, 0.0, 0.0), (0, 1, 0)),
                         contact('free', 1, 3, (0.0, -1.0, 0.1), (0.0, 1.0, 0.0), (0, 0, 1))],
            'quality': {'lp_margin': 0.01, 'epsilon': 0.1, 'u': 0.2, 'objective': 'centroid'},
            'region_certificate': {'kind': 'wrench_hull_facets', 'certified_epsilon': 0.025,
                                   'ball_radius': 0.15},
            'search': {'method': 'default', 'iterations': 1, 'closure_evaluations': 2,
                       'searched': 'hand'},
            'timings': {'total_s': 0.001}, 'warnings': []}


def header():
    return conversions.make_header(Time(sec=12, nanosec=34), 'cube')


unit3 = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array).filter(
    lambda v: np.linalg.norm(v) > 0.1).map(lambda v: v / np.linalg.norm(v))


def test_contact_quaternions_aligned_frame_identity():
    q = conversions.contact_quaternions([[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(q, [[0.0, 0.0, 0.0, 1.0]], atol=1e-15)


def test_contact_quaternions_x_face_expected_axes():
    # inward -x, lambda1 +y: x -> (0,1,0), z -> (-1,0,0), y = z cross x = (0,0,-1).
    q = conversions.contact_quaternions([[-1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])[0]
    np.testing.assert_allclose(rotate(q, [1, 0, 0]), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(rotate(q, [0, 1, 0]), [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(rotate(q, [0, 0, 1]), [-1, 0, 0], atol=1e-12)


def test_contact_quaternions_half_turn_about_x_expected_value():
    # z -> -z with x kept: a half turn about x, q = (1, 0, 0, 0).
    q = conversions.contact_quaternions([[0.0, 0.0, -1.0]], [[1.0, 0.0, 0.0]])[0]
    np.testing.assert_allclose(np.abs(q), [1.0, 0.0, 0.0, 0.0], atol=1e-12)


@settings(max_examples=80, deadline=None)
@given(unit3, unit3)
def test_contact_quaternions_random_frames_axes_match(normal, other):
    tangent = np.cross(normal, other)
    if np.linalg.norm(tangent) < 0.1:
        return
    tangent /= np.linalg.norm(tangent)
    q = conversions.contact_quaternions(normal[None], tangent[None])[0]
    assert abs(np.linalg.norm(q) - 1.0) < 1e-12 and q[3] >= 0.0
    np.testing.assert_allclose(rotate(q, [0, 0, 1]), normal, atol=1e-9)
    np.testing.assert_allclose(rotate(q, [1, 0, 0]), tangent, atol=1e-9)
    np.testing.assert_allclose(rotate(q, [0, 1, 0]), np.cross(normal, tangent), atol=1e-9)


def test_contact_rotations_batch_equals_one_by_one():
    rng = np.random.default_rng(7)
    normals = rng.normal(size=(20, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    axes = np.cross(normals, rng.normal(size=(20, 3)))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    batch = conversions.contact_rotations(normals, axes)
    for i in range(20):
        np.testing.assert_allclose(batch[i], conversions.contact_rotations(normals[i], axes[i])[0])
        np.testing.assert_allclose(batch[i].T @ batch[i], np.eye(3), atol=1e-12)
        assert np.linalg.det(batch[i]) == pytest.approx(1.0)


@pytest.mark.parametrize('normal, axis, fragment', [
    ([0.0, 0.0, 2.0], [1.0, 0.0, 0.0], 'inward_normal is not a unit'),
    ([0.0, 0.0, 1.0], [0.5, 0.0, 0.0], 'lambda1_axis is not a unit'),
    ([0.0, 0.0, 1.0], [S2, 0.0, S2], 'not perpendicular'),
])
def test_contact_rotations_bad_axes_raise(normal, axis, fragment):
    with pytest.raises(ValueError, match=fragment):
        conversions.contact_rotations([normal], [axis], TOL)


def test_contacts_to_pose_array_cube_positions_and_axes():
    result = cube_result()
    msg = conversions.contacts_to_pose_array(result, header())
    assert msg.header.frame_id == 'cube' and msg.header.stamp.sec == 12
    assert len(msg.poses) == 2
    for pose, c in zip(msg.poses, result['contacts']):
        p, o = pose.position, pose.orientation
        assert [p.x, p.y, p.z] == c['position']
        q = [o.x, o.y, o.z, o.w]
        np.testing.assert_allclose(rotate(q, [0, 0, 1]), c['inward_normal'], atol=1e-12)
        np.testing.assert_allclose(rotate(q, [1, 0, 0]), c['lambda1_axis'], atol=1e-12)


def test_contacts_to_pose_array_no_contacts_empty():
    result = dict(cube_result(), status='no_solution', form_closure=False, contacts=[])
    assert conversions.contacts_to_pose_array(result, header()).poses == []


@pytest.mark.parametrize('status, flag, expected', [
    ('ok', True, True), ('no_solution', False, False), ('error', True, False),
    ('ok', False, False),
])
def test_closure_to_bool_status_and_flag_expected(status, flag, expected):
    assert conversions.closure_to_bool({'status': status, 'form_closure': flag}).data is expected


def test_result_to_string_round_trip_strict_json():
    result = cube_result()
    result['quality']['lp_margin'] = np.float64(0.25)
    result['contacts'][0]['face'] = np.int64(0)
    text = conversions.result_to_string(result).data
    back = parse_json(text)
    assert back['quality']['lp_margin'] == 0.25 and back['contacts'][0]['face'] == 0
    assert back['request_id'] == 'r1'


def test_result_to_string_non_finite_becomes_null():
    text = conversions.result_to_string({'a': math.nan, 'b': [1.0, math.inf]}).data
    assert parse_json(text) == {'a': None, 'b': [1.0, None]}


def test_hand_made_result_valid_against_schema():
    validate(cube_result(), 'grasp_result')


@pytest.mark.parametrize('code', ['busy', 'invalid_request', 'internal_error'])
def test_result_to_string_error_result_round_trip(code):
    doc = error_result('abc', code, 'why', frame_id='cube')
    validate(doc, 'grasp_result')
    assert json.loads(conversions.result_to_string(doc).data) == doc


def test_pyramid_segments_known_pyramid_expected_ends():
    # n = +z, t1 = +x, mu = 1, m = 4: edges (+-1, 0, 1)/sqrt2 and (0, +-1, 1)/sqrt2.
    p = np.array([0.0, 0.0, -1.0])
    seg = conversions.pyramid_segments([p], [[0, 0, 1]], [[1, 0, 0]], 1.0, 4, 2.0)
    assert seg.shape == (8, 2, 3)
    expected_ends = p - 2.0 * np.array([[S2, 0, S2], [0, S2, S2], [-S2, 0, S2], [0, -S2, S2]])
    np.testing.assert_allclose(seg[:4, 0], expected_ends, atol=1e-12)
    np.testing.assert_allclose(seg[:4, 1], np.tile(p, (4, 1)))
    np.testing.assert_allclose(seg[4:, 0], expected_ends, atol=1e-12)
    np.testing.assert_allclose(seg[4:, 1], np.roll(expected_ends, -1, axis=0), atol=1e-12)


def test_pyramid_segments_frictionless_spokes_along_normal():
    seg = conversions.pyramid_segments([[1.0, 2.0, 3.0]], [[0, 1, 0]], [[0, 0, 1]], 0.0, 5, 0.5)
    np.testing.assert_allclose(seg[:5, 0], np.tile([1.0, 1.5, 3.0], (5, 1)), atol=1e-12)


def test_result_to_markers_ok_result_all_namespaces():
    result = cube_result()
    tri = np.array([[[-1, -1, -1], [1, -1, -1], [1, -1, 1]]], dtype=float)
    msg = conversions.result_to_markers(result, header(), mu=0.5, cone_edges=4, size=0.1,
                                        face_triangles={3: tri, 5: tri})
    markers = msg.markers
    assert markers[0].action == Marker.DELETEALL
    by_ns = {m.ns: m for m in markers[1:]}
    assert set(by_ns) == {'contacts', 'friction_pyramids', 'contact_regions', 'free_faces'}
    strips = [m for m in markers if m.ns == 'contact_regions']
    assert [m.id for m in strips] == [0, 1] and all(m.type == Marker.LINE_STRIP for m in strips)
    for strip, entry in zip(strips, result['contacts']):
        ends = np.array([[p.x, p.y, p.z] for p in strip.points])
        assert len(ends) == 5 and np.allclose(ends[0], ends[-1])  # the square, closed
        lift = (ends[:4] - np.array(entry['region']['points'])) @ np.array(entry['normal'])
        np.testing.assert_allclose(lift, strip.scale.x)  # above the face, outward
    spheres = by_ns['contacts']
    assert spheres.type == Marker.SPHERE_LIST and len(spheres.points) == 2
    assert spheres.colors[0] != spheres.colors[1]  # fixed and free differ
    assert len(by_ns['friction_pyramids'].points) == 2 * 2 * 4 * 2
    assert len(by_ns['free_faces'].points) == 3  # only face 3 holds a free contact
    assert all(m.header.stamp.sec == 12 and m.header.frame_id == 'cube' for m in markers)


def marker_points(marker):
    return np.array([[p.x, p.y, p.z] for p in marker.points])


def test_result_to_markers_frictionless_contact_only_its_normal_arrow():
    result = cube_result()
    result['contacts'][1]['contact_model'] = 'frictionless'
    msg = conversions.result_to_markers(result, header(), mu=0.5, cone_edges=4, size=0.1)
    lines = next(m for m in msg.markers if m.ns == 'friction_pyramids')
    near = marker_points(lines).reshape(2, 4, 2, 3)[:, :, 0] - result['contacts'][0]['position']
    assert len(lines.points) == 2 * 4 * 2  # only the point contact's pyramid: 4 spokes, 4 rim
    assert np.all(np.linalg.norm(np.cross(near, result['contacts'][0]['inward_normal']),
                                 axis=-1) > 1e-3)  # its spokes lean out of the normal
    arrows = [m for m in msg.markers if m.ns == 'contact_normals']
    assert [(m.id, m.type) for m in arrows] == [(1, Marker.ARROW)]
    tail, tip = marker_points(arrows[0])
    entry = result['contacts'][1]
    np.testing.assert_allclose(tip, entry['position'], atol=1e-12)
    push = (tip - tail) / np.linalg.norm(tip - tail)
    np.testing.assert_allclose(push, entry['inward_normal'], atol=1e-12)  # the way it pushes
    assert not [m for m in msg.markers if m.ns == 'torsion_rings']


def test_result_to_markers_soft_contact_pyramid_and_torsion_ring():
    result = cube_result()
    gamma = 0.2  # within scene.TORSION_RADII of L = 2: the ring's radius is gamma itself
    result['contacts'][0].update(contact_model='soft', torsional_friction=gamma)
    msg = conversions.result_to_markers(result, header(), mu=0.5, cone_edges=4, size=0.1)
    lines = next(m for m in msg.markers if m.ns == 'friction_pyramids')
    assert len(lines.points) == 2 * 2 * 4 * 2  # the soft contact keeps its pyramid
    rings = [m for m in msg.markers if m.ns == 'torsion_rings']
    assert [(m.id, m.type) for m in rings] == [(0, Marker.LINE_STRIP)]
    entry = result['contacts'][0]
    ring = marker_points(rings[0])
    np.testing.assert_allclose(ring[0], ring[-1], atol=1e-12)  # closed
    offset = ring - entry['position']
    along = offset @ np.asarray(entry['normal'], float)
    np.testing.assert_allclose(along, rings[0].scale.x, atol=1e-12)  # one width above the face
    radial = offset - np.outer(along, entry['normal'])
    np.testing.assert_allclose(np.linalg.norm(radial, axis=1), gamma, atol=1e-12)
    assert not [m for m in msg.markers if m.ns == 'contact_normals']


def test_result_to_markers_torsion_ring_radius_kept_visible():
    result = cube_result()
    result['contacts'][1].update(contact_model='soft', torsional_friction=0.0)
    msg = conversions.result_to_markers(result, header(), mu=0.5, cone_edges=4, size=0.1)
    ring = marker_points(next(m for m in msg.markers if m.ns == 'torsion_rings'))
    radii = np.linalg.norm((ring - result['contacts'][1]['position'])[:, [0, 2]], axis=1)
    np.testing.assert_allclose(radii, 0.05 * 2.0, atol=1e-12)  # TORSION_RADII[0] * L


def test_result_to_markers_point_contacts_no_rings_no_arrows():
    msg = conversions.result_to_markers(cube_result(), header(), mu=0.5, cone_edges=4, size=0.1)
    assert not {m.ns for m in msg.markers} & {'torsion_rings', 'contact_normals'}


def test_result_to_markers_all_frictionless_no_pyramid_marker():
    result = cube_result()
    for entry in result['contacts']:
        entry['contact_model'] = 'frictionless'
    msg = conversions.result_to_markers(result, header(), mu=0.5, cone_edges=4, size=0.1)
    names = [m.ns for m in msg.markers]
    assert 'friction_pyramids' not in names and names.count('contact_normals') == 2


def test_result_to_markers_no_contacts_only_delete_all():
    result = dict(cube_result(), status='no_solution', form_closure=False, contacts=[])
    msg = conversions.result_to_markers(result, header(), mu=0.5, cone_edges=8, size=0.1)
    assert [m.action for m in msg.markers] == [Marker.DELETEALL]


@settings(max_examples=80, deadline=None)
@given(unit3, unit3)
def test_contact_quaternion_plain_equals_scipy_reference(normal, other):
    tangent = np.cross(normal, other)
    if np.linalg.norm(tangent) < 0.1:
        return
    tangent /= np.linalg.norm(tangent)
    plain = conversions.contact_quaternion(normal.tolist(), tangent.tolist())
    reference = conversions.contact_quaternions(normal[None], tangent[None])[0]
    if abs(reference[3]) < 1e-9:  # w = 0: q and -q are the same rotation
        reference = reference * np.sign(np.dot(reference, plain))
    np.testing.assert_allclose(plain, reference, atol=1e-12)


@pytest.mark.parametrize('normal, axis', [
    ([0, 0, 1], [1, 0, 0]), ([0, 0, -1], [1, 0, 0]), ([0, 0, -1], [0, 1, 0]),
    ([1, 0, 0], [0, 0, -1]), ([0, -1, 0], [-1, 0, 0]), ([-1, 0, 0], [0, -1, 0]),
    ([0, 0, 1], [-1, 0, 0]),
])
def test_contact_quaternion_axis_aligned_every_branch_agrees(normal, axis):
    """Half turns and quarter turns reach every branch of the matrix -> quaternion step."""
    q = conversions.contact_quaternion(normal, axis)
    np.testing.assert_allclose(rotate(q, [0, 0, 1]), normal, atol=1e-12)
    np.testing.assert_allclose(rotate(q, [1, 0, 0]), axis, atol=1e-12)


@pytest.mark.parametrize('normal, axis, fragment', [
    ([0.0, 0.0, 2.0], [1.0, 0.0, 0.0], 'inward_normal is not a unit'),
    ([0.0, 0.0, 1.0], [S2, 0.0, S2], 'not perpendicular'),
])
def test_contact_quaternion_bad_axes_raise(normal, axis, fragment):
    with pytest.raises(ValueError, match=fragment):
        conversions.contact_quaternion(normal, axis, TOL)
