"""
Forward kinematics of the hand wing: the vectorized chains agree with yourdfpy's scene graph (the
reference path) on random postures, and pad centres move with the base pose.
"""

import numpy as np
import pytest
import yourdfpy

from formclosure_core.hand import pose_matrix
from hand_cases import ALLEGRO, THREE_FINGER, allegro, random_postures, three_finger

HANDS = [(ALLEGRO, allegro), (THREE_FINGER, three_finger)]


@pytest.mark.parametrize('path, model', HANDS, ids=['allegro', 'three_finger'])
def test_hand_fk_matches_yourdfpy_on_random_postures(path, model):
    hand = model()
    reference = yourdfpy.URDF.load(str(path), load_meshes=False)
    postures = random_postures(hand.lower, hand.upper, 40, seed=3)
    frames_worst = pads_worst = 0.0
    for q in postures:
        reference.update_cfg(dict(zip(hand.joint_names, q)))
        frames = hand.link_frames(np.eye(4), q)
        for link, frame in frames.items():
            expected = reference.get_transform(link, reference.base_link)
            frames_worst = max(frames_worst, np.abs(frame - expected).max())
        for name, finger in hand.fingers.items():
            expected = reference.get_transform(finger.spec.tip_link, reference.base_link)
            pad = expected[:3, :3] @ finger.tip_offset + expected[:3, 3]
            pads_worst = max(pads_worst, np.abs(
                hand.pad_centres(name, np.eye(4), q[finger.joint_indices]) - pad).max())
    assert frames_worst <= 1e-9 and pads_worst <= 1e-9, (frames_worst, pads_worst)


def test_hand_fk_vectorized_equals_one_posture_at_a_time():
    hand = allegro()
    finger = hand.fingers['thumb']
    q = random_postures(finger.lower, finger.upper, 50, seed=4)
    base = pose_matrix([0.1, -0.2, 0.3], [0.2, -0.1, 0.3, 0.927])
    together = hand.pad_centres('thumb', base, q)
    one_by_one = np.array([hand.pad_centres('thumb', base, row) for row in q])
    assert together.shape == (50, 3) and one_by_one.shape == (50, 3)
    np.testing.assert_allclose(together, one_by_one, atol=1e-12)


def test_hand_base_pose_moves_pads_rigidly():
    hand = three_finger()
    finger = hand.fingers['finger_1']
    q = random_postures(finger.lower, finger.upper, 10, seed=5)
    base = pose_matrix([1.0, 2.0, 3.0], [0.0, 0.0, np.sin(0.5), np.cos(0.5)])  # 1 rad about z
    moved, local = hand.pad_centres('finger_1', base, q), hand.pad_centres('finger_1', np.eye(4), q)
    np.testing.assert_allclose(moved, local @ base[:3, :3].T + base[:3, 3], atol=1e-12)
    assert np.isclose(base[0, 0], np.cos(1.0)) and np.isclose(base[1, 0], np.sin(1.0))


def test_hand_finger_lengths_and_joints_of_the_bundled_hands():
    hand = allegro()
    assert len(hand.joint_names) == 16
    assert {name: len(f.joint_names) for name, f in hand.fingers.items()} == {
        'index': 4, 'middle': 4, 'ring': 4, 'thumb': 4}
    # index: 16.4 + 54 + 38.4 + 26.7 mm after its first joint; thumb: 17.7 + 51.4 + 42.3 mm plus
    # the 27 / 5 / 39.9 mm offset of joint 13 (sqrt(0.027^2 + 0.005^2 + 0.0399^2))
    assert hand.fingers['index'].length == pytest.approx(0.1355)
    assert hand.fingers['thumb'].length == pytest.approx(
        0.0177 + 0.0514 + 0.0423 + np.sqrt(0.027 ** 2 + 0.005 ** 2 + 0.0399 ** 2))
    np.testing.assert_allclose(hand.lower[hand.fingers['thumb'].joint_indices],
                               [0.263, -0.105, -0.189, -0.162])


def test_hand_joint_state_and_full_posture_round_trip():
    hand = three_finger()
    q = random_postures(hand.lower, hand.upper, 1, seed=6)[0]
    state = hand.joint_state(q)
    assert state['name'] == list(hand.joint_names)
    np.testing.assert_array_equal(hand.full_posture(dict(zip(state['name'], state['position']))), q)


def test_hand_pose_matrix_is_geometry_msgs_convention():
    matrix = pose_matrix([1, 2, 3], [0, 0, np.sqrt(0.5), np.sqrt(0.5)])  # 90 degrees about z
    np.testing.assert_allclose(matrix @ [1, 0, 0, 1], [1, 3, 3, 1], atol=1e-12)


def test_hand_fk_fast_chain_equals_plain_matrix_products():
    from formclosure_core.hand.chains import chain_frames, chain_frames_plain
    hand = allegro()
    for finger in hand.fingers.values():
        q = random_postures(finger.lower, finger.upper, 100, seed=9)
        _, fast = chain_frames(finger.steps, q)
        np.testing.assert_allclose(fast, chain_frames_plain(finger.steps, q), atol=1e-14)


def test_hand_fk_prismatic_joint_moves_along_its_axis():
    from formclosure_core.hand import FingerSpec, HandModel
    text = '''<robot name="p"><link name="a"/><link name="b"/>
    <joint name="slide" type="prismatic"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.1" rpy="0 0 1.5707963267948966"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.05" effort="1" velocity="1"/></joint></robot>'''
    hand = HandModel.from_urdf(text, {'f': FingerSpec('f', 'b', (0, 0, 0.02), 0.01)})
    # the joint frame is turned 90 degrees about z, so its x axis is the base's y axis
    np.testing.assert_allclose(hand.pad_centres('f', np.eye(4), [0.03]), [0, 0.03, 0.12],
                               atol=1e-12)
    solution = hand.solve_ik('f', np.eye(4), [0.0], [0, 0.04, 0.12])
    assert solution.reached and solution.q[0] == pytest.approx(0.04, abs=1e-5)


def test_hand_link_frames_shared_and_kept_equal_each_chain_on_its_own():
    # the links' frames compose each joint once (shared prefixes) and are kept per joint values:
    # the same numbers as each link's chain composed alone, at every posture and base pose, with
    # one finger moved at a time as the planner's penetration tests do
    from formclosure_core.hand import chains
    hand = allegro()
    rng = np.random.default_rng(5)
    q = random_postures(hand.lower, hand.upper, 1, seed=6)[0]
    thumb = list(hand.fingers['thumb'].joint_indices)
    for trial in range(30):
        if trial % 3:
            q = q.copy()
            q[thumb] = rng.uniform(hand.lower[thumb], hand.upper[thumb])
        turn = rng.normal(size=4)
        base = pose_matrix(rng.normal(size=3) * 0.1, turn / np.linalg.norm(turn))
        frames = hand.link_frames(base, q)
        assert sorted(frames) == sorted(hand._link_chains)
        for link, (steps, indices) in hand._link_chains.items():
            _, end = chains.chain_frames(steps, q[indices][None], with_joints=False)
            assert np.array_equal(frames[link], base @ end[0]), link
