"""
Penetration of the hand's collision shapes into an object: zero away from it, the true depth for
a pad sphere pushed into a face (analytic), positive for links through the object, and the pads
of touching fingers allowed.
"""

import numpy as np
import pytest
import trimesh

from formclosure_core.errors import MeshNotFound, PathNotAllowed
from formclosure_core.hand import pose_matrix
from formclosure_core.hand.collision import signed_distance, winding_numbers
from asset_cases import EXAMPLES
from hand_cases import allegro, three_finger

BOX = trimesh.creation.box((0.05, 0.05, 0.05))   # a 5 cm cube at the origin


def three_finger_pad_on_top(depth):
    """The three-finger hand's finger_0 straight up (q = 0), its pad `depth` into the box's top."""
    hand = three_finger()
    q = np.zeros(len(hand.joint_names))
    upside_down = pose_matrix([0, 0, 0], [1, 0, 0, 0])  # half a turn about x: fingers point at -z
    pad = hand.pad_centres('finger_0', upside_down, q[hand.fingers['finger_0'].joint_indices])
    radius = hand.fingers['finger_0'].tip_radius
    # the pad's lowest point at z = 0.025 - depth, the pad right above the box's centre
    shift = np.array([-pad[0], -pad[1], 0.025 - depth + radius - pad[2]])
    return hand, q, pose_matrix(shift, [1, 0, 0, 0])


def test_hand_penetration_zero_far_from_the_object():
    hand = allegro()
    q = 0.5 * (hand.lower + hand.upper)
    assert hand.penetration(pose_matrix([0.5, 0.0, 0.0], [0, 0, 0, 1]), q, BOX) == 0.0


def test_hand_penetration_positive_for_a_palm_through_the_object():
    hand = allegro()
    q = 0.5 * (hand.lower + hand.upper)
    # the palm box (x -0.0297..0.0111, z -0.095..0) around the object's centre
    depth = hand.penetration(pose_matrix([0.0, 0.0, 0.05], [0, 0, 0, 1]), q, BOX)
    assert depth > 0.01


def test_hand_penetration_of_a_pad_sphere_is_its_depth():
    for depth in (0.002, 0.005):
        hand, q, base = three_finger_pad_on_top(depth)
        # the pad sphere and the URDF's tip sphere (the same sphere) dip `depth` into the top face
        assert hand.penetration(base, q, BOX) == pytest.approx(depth, abs=1e-9)


def test_hand_penetration_touching_pad_is_allowed():
    hand, q, base = three_finger_pad_on_top(0.002)
    assert hand.penetration(base, q, BOX, touching=('finger_0',)) == 0.0
    # the other fingers' shapes are still checked: touching them too changes nothing here
    hand2, q2, base2 = three_finger_pad_on_top(-0.001)   # 1 mm above the face
    assert hand2.penetration(base2, q2, BOX) == 0.0


def test_hand_penetration_of_a_link_wholly_inside_the_object():
    # a 1 m cube swallows the three-finger hand's palm and fingers: no shape meets a triangle
    big = trimesh.creation.box((1.0, 1.0, 1.0))
    hand = three_finger()
    depth = hand.penetration(np.eye(4), np.zeros(len(hand.joint_names)), big)
    assert depth > 0.35   # the palm's centre is 0.49 from the nearest face


def test_hand_signed_distance_inside_positive_outside_negative():
    points = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.02], [0.0, 0.0, 0.1]])
    np.testing.assert_allclose(winding_numbers(BOX, points), [1.0, 1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(signed_distance(BOX, points), [0.025, 0.005, -0.075], atol=1e-12)


def test_hand_penetration_only_checks_the_named_fingers():
    hand = allegro()
    q = 0.5 * (hand.lower + hand.upper)
    palm_through = pose_matrix([0.0, 0.0, 0.05], [0, 0, 0, 1])
    # the palm and the fingers' first links are in the box; the thumb's links are outside it
    assert hand.penetration(palm_through, q, BOX) > 0.01
    thumb = hand.penetration(palm_through, q, BOX, only=('thumb',))
    links = {shape.link for shape, _ in hand.placed_shapes(palm_through, q, only=('thumb',))}
    assert links == {'link_12.0', 'link_13.0', 'link_14.0', 'link_15.0', 'link_15.0_tip'}
    assert thumb < hand.penetration(palm_through, q, BOX)


def test_hand_collision_mesh_becomes_its_bounding_box(tmp_path):
    from formclosure_core.errors import HandError
    from formclosure_core.hand import FingerSpec, HandModel
    trimesh.creation.box((0.02, 0.04, 0.06)).export(tmp_path / 'link.stl')
    text = '''<robot name="m"><link name="a"/><link name="b">
    <collision><origin xyz="0 0 0.05"/><geometry><mesh filename="link.stl" scale="2 1 1"/>
    </geometry></collision></link>
    <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'''
    (tmp_path / 'hand.urdf').write_text(text)
    hand = HandModel.from_urdf_file(str(tmp_path / 'hand.urdf'),
                               {'f': FingerSpec('f', 'b', (0, 0, 0.1), 0.01)})
    (shape, pose), = [(s, p) for s, p in hand.placed_shapes(np.eye(4), [0.0]) if s.kind == 'box']
    assert shape.size == pytest.approx((0.04, 0.04, 0.06))
    np.testing.assert_allclose(pose[:3, 3], [0, 0, 0.05], atol=1e-12)
    with pytest.raises(MeshNotFound, match='link.stl'):
        HandModel.from_urdf(text, {'f': FingerSpec('f', 'b', (0, 0, 0.1), 0.01)},
                            base_dir=tmp_path / 'elsewhere')
    (tmp_path / 'bad.stl').write_bytes(b'solid nothing but noise')
    with pytest.raises(HandError, match="cannot read collision mesh 'bad.stl'"):
        HandModel.from_urdf(text.replace('link.stl', 'bad.stl'),
                            {'f': FingerSpec('f', 'b', (0, 0, 0.1), 0.01)}, base_dir=tmp_path)


def test_hand_collision_meshes_are_read_through_the_callers_opener(tmp_path):
    from formclosure_core.geometry.mesh_cache import ConfinedOpener
    from formclosure_core.hand import FingerSpec, HandModel
    allowed, outside = tmp_path / 'allowed', tmp_path / 'outside'
    allowed.mkdir(), outside.mkdir()
    trimesh.creation.box((0.02, 0.04, 0.06)).export(outside / 'link.stl')
    (allowed / 'link.stl').symlink_to(outside / 'link.stl')  # a link out of the folder
    fingers = {'f': FingerSpec('f', 'b', (0, 0, 0.1), 0.01)}
    for name in (str(outside / 'link.stl'), 'link.stl', '../outside/link.stl',
                 f'file://{outside / "link.stl"}'):
        text = f'''<robot name="m"><link name="a"/><link name="b">
        <collision><geometry><mesh filename="{name}"/></geometry></collision></link>
        <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'''
        opener = ConfinedOpener((str(allowed.resolve()),))
        with pytest.raises(PathNotAllowed, match='outside the allowed folders'):
            HandModel.from_urdf(text, fingers, base_dir=allowed, opener=opener)
        assert opener.opened == []
        HandModel.from_urdf(text, fingers, base_dir=allowed)  # unconfined: any path


@pytest.mark.parametrize('touching, only', [((), None), (('index', 'thumb'), None),
                                            (('thumb',), ('thumb',)), (('middle',), ('index',))])
def test_hand_batched_penetrations_equal_the_reference_per_posture(touching, only):
    # random postures of the Allegro hand about the 5 cm box: most put some link into it
    hand = allegro()
    rng = np.random.default_rng(3)
    postures = hand.lower + rng.random((120, len(hand.joint_names))) * (hand.upper - hand.lower)
    base = pose_matrix([-0.09, 0.0, -0.03], [0, 0, 0, 1])
    reference = np.array([hand.penetration(base, q, BOX, touching, only) for q in postures])
    batched = hand.penetrations(base, postures, BOX, touching, only)
    assert 0.0 < np.mean(reference > 0) < 1.0  # both kinds of posture are present
    np.testing.assert_allclose(batched, reference, rtol=0, atol=1e-12)
    assert np.array_equal(batched == 0.0, reference == 0.0)


def test_hand_fast_inside_and_depths_equal_the_winding_numbers_on_convex_and_non_convex():
    from formclosure_core.hand.collision import inside_points, make_shape, shape_depths
    l_block = trimesh.load(EXAMPLES / 'l_block.obj', force='mesh')
    rng = np.random.default_rng(5)
    for mesh in (BOX, l_block):
        low, high = mesh.bounds
        points = low - 0.2 * (high - low) + rng.random((4000, 3)) * 1.4 * (high - low)
        assert np.array_equal(inside_points(mesh, points, fast=True), inside_points(mesh, points))
        size = 0.3 * float(np.max(high - low))
        shapes = [make_shape('l', kind, np.eye(4), dims) for kind, dims in
                  (('box', (size, size / 2, size / 3)), ('sphere', (size / 2,)),
                   ('cylinder', (size / 4, size)))] * 20
        poses = [pose_matrix(low + rng.random(3) * (high - low), q / np.linalg.norm(q))
                 for q in rng.normal(size=(len(shapes), 4))]
        np.testing.assert_allclose(shape_depths(mesh, shapes, poses, fast=True),
                                   shape_depths(mesh, shapes, poses), rtol=0, atol=1e-12)


PLATE_HAND = '''<robot name="plate"><link name="palm">
<collision><geometry><box size="0.2 0.2 0.02"/></geometry></collision></link>
<link name="b"/>
<joint name="j" type="revolute"><parent link="palm"/><child link="b"/><origin xyz="0 0 -0.3"/>
<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'''


def corner_into_plate(depth, at=(0.0167, 0.0167)):
    """A 5 cm cube, a corner pointing down, that corner ``depth`` into the plate's top face
    (z = 0.01) at (x, y) = ``at``: by default midway between the plate's surface samples (0.0333
    apart), where they see no depth."""
    cube = trimesh.creation.box((0.05, 0.05, 0.05))
    cube.apply_transform(trimesh.geometry.align_vectors([1.0, 1.0, 1.0], [0.0, 0.0, 1.0]))
    corner = cube.vertices[np.argmin(cube.vertices[:, 2])]
    cube.apply_translation(np.array([at[0], at[1], 0.01 - depth]) - corner)
    return cube


# midway between the samples (they see none); 1 cm off one (they see a sliver, 7e-18 m before
# the depth bound held)
@pytest.mark.parametrize('at', [(0.0167, 0.0167), (0.010, 0.0)])
def test_hand_a_corner_poking_into_a_box_link_between_its_samples_is_penetration(at):
    from formclosure_core.hand import FingerSpec, HandModel
    hand = HandModel.from_urdf(PLATE_HAND, {'f': FingerSpec('f', 'b', (0, 0, -0.05), 0.01)})
    cube = corner_into_plate(0.005, at)
    # a bound of the depth, never below it: the corner is 5 mm in
    assert hand.penetration(np.eye(4), [0.0], cube) >= 0.005
    assert hand.penetrations(np.eye(4), [[0.0], [0.0]], cube).min() >= 0.005
    # the same cube 5 mm above the plate is clear
    clear = corner_into_plate(-0.005, at)
    assert hand.penetration(np.eye(4), [0.0], clear) == 0.0
    assert hand.penetrations(np.eye(4), [[0.0]], clear)[0] == 0.0
