"""
Inverse kinematics of a fingertip pad: targets made by forward kinematics of random postures are
reached within 1e-4 of the finger's length and within the joint limits; targets beyond the
finger's reach are refused with their distance.
"""

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from formclosure_core.hand import pose_matrix
from formclosure_core.hand.ik import REACHED
from hand_cases import allegro, random_postures, three_finger

BASE = pose_matrix([0.02, -0.01, 0.05], [0.1, 0.2, -0.3, 0.927])


@pytest.mark.parametrize('model, finger_name', [(allegro, 'index'), (allegro, 'thumb'),
                                                (three_finger, 'finger_2')])
def test_hand_ik_reaches_random_reachable_targets(model, finger_name):
    hand = model()
    finger = hand.fingers[finger_name]
    current = 0.5 * (hand.lower + hand.upper)
    for q in random_postures(finger.lower, finger.upper, 15, seed=7):
        target = hand.pad_centres(finger_name, BASE, q)
        solution = hand.solve_ik(finger_name, BASE, current, target)
        assert solution.reached, (q, solution)
        assert solution.residual <= REACHED * finger.length and solution.distance == 0.0
        assert np.all(solution.q >= finger.lower) and np.all(solution.q <= finger.upper)
        # the answer's own FK is at the target (the residual is honest)
        reached_at = hand.pad_centres(finger_name, BASE, solution.q)
        assert np.linalg.norm(reached_at - target) == pytest.approx(solution.residual, abs=1e-12)


@settings(max_examples=20, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_hand_ik_property_any_allegro_index_posture_is_recovered(a, b, c, d):
    hand = allegro()
    finger = hand.fingers['index']
    q = finger.lower + np.array([a, b, c, d]) * (finger.upper - finger.lower)
    target = hand.pad_centres('index', np.eye(4), q)
    solution = hand.solve_ik('index', np.eye(4), hand.lower, target)
    assert solution.reached and solution.residual <= REACHED * finger.length


def test_hand_ik_refuses_a_target_beyond_reach_with_its_distance():
    hand = three_finger()
    finger = hand.fingers['finger_0']
    current = np.zeros(len(hand.joint_names))
    # finger_0's first joint sits at (0.04, 0, 0) in the base frame and its pad is 0.09 from it,
    # so a target 0.5 straight up is at least 0.5 - 0.09 away from every pad position
    mount = np.array([0.04, 0.0, 0.0])
    target = mount + [0.0, 0.0, 0.5]
    solution = hand.solve_ik('finger_0', np.eye(4), current, target)
    assert not solution.reached
    assert solution.distance == solution.residual
    assert solution.distance >= 0.5 - finger.length - 1e-12
    # the straight finger (all flexion 0) is the nearest pose: exactly 0.5 - 0.09
    assert solution.distance == pytest.approx(0.5 - finger.length, abs=1e-6)


def test_hand_ik_refuses_a_target_that_needs_joints_beyond_their_limits():
    # a point the finger would reach only bent backwards past its lower limit (-0.3 rad)
    hand = three_finger()
    finger = hand.fingers['finger_0']
    mount = np.array([0.04, 0.0, 0.0])
    behind = mount + 0.09 * np.array([np.sin(1.2), 0.0, np.cos(1.2)])  # leaning outwards 1.2 rad
    solution = hand.solve_ik('finger_0', np.eye(4), np.zeros(len(hand.joint_names)), behind)
    assert not solution.reached and solution.distance > 1e-3
    assert np.all(solution.q >= finger.lower) and np.all(solution.q <= finger.upper)


def test_hand_ik_extra_starts_and_stall_keep_reached_targets_and_honest_residuals():
    # the reach's options: a start per target (here a posture near the one that made it) and
    # the stop of stalled starts; targets beyond the finger stay unreached, their residual true
    from formclosure_core.hand import ik
    hand = allegro()
    finger = hand.fingers['index']
    postures = random_postures(finger.lower, finger.upper, 30, seed=11)
    near = np.clip(postures + 0.05, finger.lower, finger.upper)
    targets = finger.pads(postures)
    far = targets[:5] * 3.0   # three times as far from the base: out of reach
    goal = np.concatenate([targets, far])
    q, residual = ik.solve_many(finger, goal, 0.5 * (finger.lower + finger.upper),
                                extra=np.concatenate([near, near[:5]]), stall=12)
    np.testing.assert_allclose(residual, np.linalg.norm(finger.pads(q) - goal, axis=1),
                               rtol=0, atol=1e-15)
    assert np.all(residual[:30] <= REACHED * finger.length)
    assert np.all(residual[30:] > 0.01)
    assert np.all(q >= finger.lower) and np.all(q <= finger.upper)
