"""
The node with a hand (issue 21): ``robot_description`` and ``joint_states`` in, the answer's
joint targets out on ``grasp_joint_state`` (sensor_msgs/JointState), pad spheres in the markers.

Launch-free, as ``test_node_inprocess`` (whose harness is reused): each test in its own Context
and namespace, waits with timeouts.
"""

import json
from pathlib import Path
import threading

from formclosure_core.documents.schemas import validate
from formclosure_ros.conversions import joint_state_message, pad_markers
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String
from test_node_inprocess import EXAMPLES, Harness, LISTEN_QOS  # noqa: F401 - fixtures below

ROOT = Path(__file__).resolve().parents[1]
DESCRIPTION_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             history=HistoryPolicy.KEEP_LAST, depth=1)


def hand_request(request_id):
    """Return examples/plan_hand.json with absolute paths."""
    request = json.loads((EXAMPLES / 'plan_hand.json').read_text())
    request['request_id'] = request_id
    request['mesh_path'] = str(ROOT / request['mesh_path'])
    request['hand']['urdf'] = str(ROOT / request['hand']['urdf'])
    return request


@pytest.fixture
def hand_harness(ros_context, ros_namespace):
    harness = Harness(ros_context, ros_namespace, {'allowed_mesh_dirs': [str(EXAMPLES)]})
    states = []
    cond = threading.Condition()

    def record(msg):
        with cond:
            states.append(msg)
            cond.notify_all()
    harness.probe.create_subscription(JointState, 'grasp_joint_state', record, LISTEN_QOS)
    harness.joint_states = states
    yield harness
    harness.close()


def test_node_plans_the_hand_example_ok_with_its_joint_state(hand_harness):
    request = hand_request('hand-example')
    result, poses, flag, markers = hand_harness.answer(request)
    validate(result, 'grasp_result')
    assert result['status'] == 'ok' and flag.data, result['message']
    assert hand_harness.wait(lambda: len(hand_harness.joint_states) >= 1)
    state = hand_harness.joint_states[-1]
    assert state.header.stamp == poses.header.stamp  # one stamp for every output
    assert list(state.name) == result['hand_joint_state']['name']
    assert list(state.position) == pytest.approx(result['hand_joint_state']['position'], abs=0)
    pads = [m for m in markers.markers if m.ns == 'finger_pads']
    assert len(pads) == 4  # three fixed fingers and the thumb
    for pad, contact in zip(pads, result['contacts']):
        centre = np.array(contact['position']) + 0.012 * np.array(contact['normal'])
        p = pad.pose.position
        np.testing.assert_allclose([p.x, p.y, p.z], centre, atol=1e-12)
        assert pad.scale.x == pytest.approx(0.024)


def test_node_request_without_urdf_and_joints_uses_robot_description_and_joint_states(
        hand_harness):
    request = hand_request('hand-from-topics')
    joints = request['hand'].pop('joint_positions')
    text = Path(request['hand'].pop('urdf')).read_text()
    probe = hand_harness.probe
    description = probe.create_publisher(String, 'robot_description', DESCRIPTION_QOS)
    states = probe.create_publisher(JointState, 'joint_states', 10)
    node = hand_harness.node
    assert hand_harness.wait(lambda: description.get_subscription_count() > 0
                             and states.get_subscription_count() > 0)
    description.publish(String(data=text))
    names = sorted(joints)
    half = len(names) // 2  # two messages, each naming some joints: both are kept
    for part in (names[:half], names[half:]):
        states.publish(JointState(name=part, position=[joints[n] for n in part]))
    assert hand_harness.wait(lambda: len(node.hand_inputs({'hand': {}})['joint_positions'])
                             == len(names) and node.hand_inputs({'hand': {}})[
                                 'robot_description'] == text)
    result, poses, flag, _ = hand_harness.answer(request)
    assert result['status'] == 'ok' and flag.data, result['message']
    assert hand_harness.wait(lambda: len(hand_harness.joint_states) >= 1)
    state = hand_harness.joint_states[-1]
    assert state.header.stamp == poses.header.stamp
    by_name = dict(zip(state.name, state.position))
    thumb = result['contacts'][-1]['joint_positions']
    for name in names:  # the fixed fingers as published, the thumb at its target
        assert by_name[name] == (thumb[name] if name in thumb else joints[name])


def test_node_hand_request_without_urdf_before_any_description_is_invalid_request(
        hand_harness):
    request = hand_request('hand-no-description')
    request['hand'].pop('urdf')
    result, _, flag, _ = hand_harness.answer(request)
    assert result['status'] == 'error' and result['error']['code'] == 'invalid_request'
    assert 'robot_description' in result['error']['message'] and flag.data is False
    assert hand_harness.joint_states == []


def test_node_hand_urdf_outside_allowed_dirs_is_refused(hand_harness, tmp_path):
    request = hand_request('hand-outside')
    outside = tmp_path / 'hand.urdf'
    outside.write_text(Path(request['hand']['urdf']).read_text())
    request['hand']['urdf'] = str(outside)
    result, _, _, _ = hand_harness.answer(request)
    assert result['error']['code'] == 'path_not_allowed', result['message']


def test_node_hand_urdf_naming_a_mesh_outside_allowed_dirs_is_refused_and_node_answers_on(
        ros_context, ros_namespace, tmp_path):
    import trimesh
    allowed, outside = tmp_path / 'allowed', tmp_path / 'outside'
    allowed.mkdir(), outside.mkdir()
    trimesh.creation.box((0.01, 0.01, 0.01)).export(outside / 'palm.stl')
    text = Path(hand_request('x')['hand']['urdf']).read_text().replace(
        '<link name="base_link">', '<link name="base_link"><collision><geometry><mesh filename='
        f'"{outside / "palm.stl"}"/></geometry></collision>', 1)
    (allowed / 'hand.urdf').write_text(text)
    harness = Harness(ros_context, ros_namespace,
                      {'allowed_mesh_dirs': [str(EXAMPLES), str(allowed)]})
    try:
        from_file = hand_request('mesh-outside-file')
        from_file['hand']['urdf'] = str(allowed / 'hand.urdf')
        result, _, flag, _ = harness.answer(from_file)
        validate(result, 'grasp_result')
        assert result['error']['code'] == 'path_not_allowed' and flag.data is False
        assert 'palm.stl' in result['error']['message']
        description = harness.probe.create_publisher(String, 'robot_description',
                                                     DESCRIPTION_QOS)
        assert harness.wait(lambda: description.get_subscription_count() > 0)
        description.publish(String(data=text))
        assert harness.wait(lambda: harness.node.hand_inputs({'hand': {}})[
            'robot_description'] == text)
        from_topic = hand_request('mesh-outside-topic')
        from_topic['hand'].pop('urdf')
        result, _, flag, _ = harness.answer(from_topic)
        assert result['error']['code'] == 'path_not_allowed' and flag.data is False
        result, _, flag, _ = harness.answer(hand_request('after-refusals'))  # still serving
        assert result['status'] == 'ok' and flag.data, result['message']
    finally:
        harness.close()


def test_joint_state_message_and_pads_only_for_hand_results():
    header = Header(frame_id='object')
    assert joint_state_message({'status': 'ok'}, header) is None
    msg = joint_state_message({'hand_joint_state': {'name': ['a', 'b'], 'position': [1, 2.5]}},
                              header)
    assert list(msg.name) == ['a', 'b'] and list(msg.position) == [1.0, 2.5]
    contacts = [{'position': [0, 0, 1], 'normal': [0, 0, 1], 'finger_name': 'f'},
                {'position': [0, 0, -1], 'normal': [0, 0, -1]}]
    pad, = pad_markers(header, contacts, {'f': 0.5})
    assert (pad.pose.position.z, pad.scale.x, pad.id) == (1.5, 1.0, 0)
