"""
The reachable part of a face: convex, inside the face, an under-approximation (its vertices, its
edge points and random points inside it are reached by IK), empty for a face out of reach, and
with the fraction of the face's area it covers.
"""

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from formclosure_core.geometry.object_model import load_object
from formclosure_core.hand import pose_matrix
from hand_cases import allegro, cube_pose_scene, three_finger
from asset_cases import EXAMPLES

CUBE_SCALE = 0.025          # the 2 x 2 x 2 example cube as a 5 cm cube
CUBE_IN_BASE = [0.09, 0.0, 0.0]   # the cube's centre in the Allegro base frame, before the palm


@pytest.fixture(scope='module')
def cube():
    return load_object(EXAMPLES / 'cube.obj', scale=CUBE_SCALE)


def face_with_normal(model, normal):
    return next(f for f in (model.faces[i] for i in range(len(model.faces)))
                if np.allclose(f.normal, normal, atol=1e-9))


def allegro_open():
    hand = allegro()
    q = 0.5 * (hand.lower + hand.upper)
    q[hand.fingers['thumb'].joint_indices] = hand.fingers['thumb'].lower
    return hand, q


def points_inside(polygon, count, seed):
    """Random points strictly inside a convex polygon (rejection sampling in its bounding box)."""
    rng = np.random.default_rng(seed)
    hull = ConvexHull(polygon)
    low, high = polygon.min(0), polygon.max(0)
    points = low + rng.random((20 * count, 2)) * (high - low)
    inside = np.all(points @ hull.equations[:, :2].T + hull.equations[:, 2] < -1e-9, axis=1)
    return points[inside][:count]


def assert_reach_is_sound(hand, name, base, q, face, interior=60):
    finger = hand.fingers[name]
    reach = hand.reachable_polygon(name, base, q, face)
    polygon = reach.polygon_lam
    assert polygon.shape[1] == 2 and len(polygon) >= 3
    # convex and counter-clockwise: every turn is to the left
    edges = np.roll(polygon, -1, axis=0) - polygon
    following = np.roll(edges, -1, axis=0)
    turns = edges[:, 0] * following[:, 1] - edges[:, 1] * following[:, 0]
    assert np.all(turns > 0)
    assert np.all(face.contains(polygon, margin=-1e-9))
    area = ConvexHull(polygon).volume
    assert reach.fraction == pytest.approx(area / face.area, rel=1e-9) and 0 < reach.fraction <= 1
    # the under-approximation: vertices and random interior points are all reached
    for lam in np.concatenate([polygon, points_inside(polygon, interior, seed=8)]):
        target = face.point(lam) + finger.tip_radius * face.normal
        solution = hand.solve_ik(name, base, q, target)
        assert solution.reached, (lam, solution.residual / finger.length)
    return reach


@pytest.mark.parametrize('name, normal', [('middle', [0, 0, 1]), ('thumb', [0, 0, -1]),
                                          ('index', [0, 1, 0])])
def test_hand_reach_allegro_on_cube_faces_is_convex_inside_and_reached(cube, name, normal):
    hand, q = allegro_open()
    base = pose_matrix(-np.asarray(CUBE_IN_BASE), [0, 0, 0, 1])
    reach = assert_reach_is_sound(hand, name, base, q, face_with_normal(cube, normal))
    assert reach.fraction > 0.3


def test_hand_reach_three_finger_partial_face_is_reached(cube):
    hand = three_finger()
    q = np.zeros(len(hand.joint_names))
    # the cube's top face 6 cm above the palm: the fingers' pads (9 cm long) reach part of it
    base = pose_matrix([0.0, 0.0, -0.085], [0, 0, 0, 1])
    top = face_with_normal(cube, [0, 0, 1])
    bottom = face_with_normal(cube, [0, 0, -1])
    reach = assert_reach_is_sound(hand, 'finger_0', base, q, bottom)
    assert 0 < reach.fraction < 1
    assert hand.reachable_polygon('finger_0', base, q, top).fraction == 0.0


def test_hand_reach_face_out_of_reach_is_empty(cube):
    hand, q = allegro_open()
    far = pose_matrix([-1.0, 0.0, 0.0], [0, 0, 0, 1])  # the cube a metre in front of the palm
    reach = hand.reachable_polygon('index', far, q, face_with_normal(cube, [-1, 0, 0]))
    assert reach.polygon_lam.shape == (0, 2) and reach.fraction == 0.0


def test_hand_reach_on_a_non_convex_face_stays_inside_it():
    # the L-block's bottom face (an L, 8 x 8 cm less a 4 x 4 cm corner) above the three-finger
    # hand, whose palm sits under the missing corner: the reach must keep out of the notch
    block = load_object(EXAMPLES / 'l_block.obj', scale=0.04)
    bottom = face_with_normal(block, [0, 0, -1])
    assert not bottom.is_convex
    hand = three_finger()
    q = np.zeros(len(hand.joint_names))
    base = pose_matrix([0.06, 0.06, -0.04], [0, 0, 0, 1])
    reached = 0
    for name in hand.fingers:
        reach = hand.reachable_polygon(name, base, q, bottom)
        polygon = reach.polygon_lam
        if len(polygon) == 0:
            continue
        reached += reach.fraction > 0.1
        edges = np.roll(polygon, -1, axis=0) - polygon
        along = polygon[:, None] + np.linspace(0, 1, 50)[None, :, None] * edges[:, None]
        assert np.all(bottom.contains(along.reshape(-1, 2), margin=-1e-9))
        inner = points_inside(polygon, 40, seed=11)
        assert np.all(bottom.contains(inner))
        finger = hand.fingers[name]
        for lam in inner:
            target = bottom.point(lam) + finger.tip_radius * bottom.normal
            assert hand.solve_ik(name, base, q, target).reached
    assert reached == 2   # finger_2 bends towards the palm's axis, under the notch


# the fast path (nearest workspace sample as an IK start, stalled starts stopped) against the
# reference path: the same part of the face, to this share of its area
FAST_AGREEMENT = 0.01


@pytest.mark.parametrize('name, normal', [('middle', [0, 0, 1]), ('thumb', [0, 0, -1]),
                                          ('index', [0, 1, 0]), ('ring', [-1, 0, 0]),
                                          ('thumb', [0, -1, 0])])
def test_hand_reach_fast_path_agrees_with_the_reference(cube, name, normal):
    hand, q = allegro_open()
    base = pose_matrix(-np.asarray(CUBE_IN_BASE), [0, 0, 0, 1])
    face = face_with_normal(cube, normal)
    fast = hand.reachable_polygon(name, base, q, face)
    reference = hand.reachable_polygon(name, base, q, face, fast=False)
    assert abs(fast.fraction - reference.fraction) <= FAST_AGREEMENT
    assert (fast.fraction > 0) == (reference.fraction > 0)
    if reference.fraction > 0:
        overlap = _intersection_area(fast.polygon_lam, reference.polygon_lam) / face.area
        assert overlap >= reference.fraction - FAST_AGREEMENT


def test_hand_reach_with_mesh_fast_path_agrees_with_the_reference():
    document, hand, base, q, cube = cube_pose_scene()
    touching = tuple(document['fixed_contacts'])
    fast = hand.reachable_polygon('middle', base, q, cube.faces[0], mesh=cube.mesh,
                                  touching=touching)
    reference = hand.reachable_polygon('middle', base, q, cube.faces[0], mesh=cube.mesh,
                                       touching=touching, fast=False)
    assert 0 < reference.fraction < hand.reachable_polygon('middle', base, q,
                                                           cube.faces[0]).fraction
    assert abs(fast.fraction - reference.fraction) <= FAST_AGREEMENT
    # every vertex of the fast answer: reached with the finger's links out of the cube
    finger = hand.fingers['middle']
    for lam in fast.polygon_lam:
        target = cube.faces[0].point(lam) + finger.tip_radius * cube.faces[0].normal
        solution = hand.solve_ik('middle', base, q, target, mesh=cube.mesh, touching=touching)
        assert solution.reached and solution.penetration == 0.0


def _intersection_area(a, b):
    """The area of the intersection of two convex counter-clockwise polygons (clip a by b)."""
    from formclosure_core.geometry.faces import signed_area
    from formclosure_core.hand.reach import _clip
    edges = np.roll(b, -1, axis=0) - b
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])  # outward for counter-clockwise
    clipped = _clip(a, normals, np.einsum('ij,ij->i', normals, b))
    return signed_area(clipped) if len(clipped) >= 3 else 0.0


def test_collision_free_ik_batched_chooses_as_the_reference_loop():
    from formclosure_core.hand.poses import rigid_inverse
    document, hand, base, q, cube = cube_pose_scene()
    face, finger = cube.faces[0], hand.fingers['middle']
    lam = np.random.default_rng(2).uniform(-0.03, 0.03, (40, 2))  # some beyond the face
    centres = face.point(lam) + finger.tip_radius * face.normal
    to_base = rigid_inverse(base)
    targets = centres @ to_base[:3, :3].T + to_base[:3, 3]
    touching = tuple(document['fixed_contacts'])
    fast = hand._collision_free_ik(finger, base, q, targets, cube.mesh, touching)
    plain = hand._collision_free_ik(finger, base, q, targets, cube.mesh, touching,
                                    batched=False)
    depth = fast[2]
    assert np.any(depth == 0.0) and np.any(np.isfinite(depth) & (depth > 0.0))
    assert np.any(np.isinf(depth))  # every kind of target: clear, penetrating, unreached
    for a, b in zip(fast, plain):
        np.testing.assert_array_equal(a, b)
