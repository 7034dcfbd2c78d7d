"""
HandModel's input errors (HandError, code hand_error) and the parametric hand generator.
"""

import numpy as np
import pytest
import yourdfpy
import io
import sys

from formclosure_core.errors import HandError, MeshNotFound
from formclosure_core.hand import FingerSpec, HandModel
from formclosure_core.hand.parametric import parametric_fingers, parametric_hand_urdf
from hand_cases import THREE_FINGER, allegro

TWO_LINKS = '''<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
<joint name="j" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.1"/>
<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
<joint name="k" type="fixed"><parent link="b"/><child link="c"/><origin xyz="0 0 0.1"/></joint>
</robot>'''


@pytest.mark.parametrize('text, fingers, words', [
    ('<robot name="r"><link name="a"/>', {'f': FingerSpec('f', 'a')}, 'cannot read'),
    ('not xml at all <', {'f': FingerSpec('f', 'a')}, 'not XML'),
    ('<robot name="r\x00"><link name="a"/></robot>', {'f': FingerSpec('f', 'a')}, 'cannot read'),
    ('', {'f': FingerSpec('f', 'a')}, 'empty'),
    (TWO_LINKS, {'f': FingerSpec('f', 'nowhere')}, "no link 'nowhere'"),
    (TWO_LINKS, {'f': FingerSpec('f', 'a')}, 'no movable joint'),
    (TWO_LINKS, {'f': FingerSpec('f', 'b', (0, 0, 0.05)), 'g': FingerSpec('g', 'c')},
     "share joint 'j'"),
    (TWO_LINKS, {'f': FingerSpec('f', 'b')}, 'zero length'),
    (TWO_LINKS.replace(' lower="-1" upper="1"', ''), {'f': FingerSpec('f', 'c')}, 'no <limit'),
    (TWO_LINKS, {}, 'at least one finger'),
])
def test_hand_bad_urdf_or_fingers_raise_hand_error(text, fingers, words):
    with pytest.raises(HandError, match=words) as caught:
        HandModel.from_urdf(text, fingers)
    assert caught.value.code == 'hand_error'


@pytest.mark.parametrize('declaration', ['', '<?xml version="1.0"?>\n',
                                         '<?xml version="1.0" encoding="UTF-8"?>\n',
                                         "  <?xml version='1.0' encoding='utf-8' ?>\n"])
def test_hand_urdf_text_may_start_with_an_xml_declaration(declaration):
    # exported URDFs and robot_description strings often name their encoding, which lxml
    # refuses in a str
    hand = HandModel.from_urdf(declaration + TWO_LINKS, {'f': FingerSpec('f', 'c')})
    assert hand.joint_names == ('j',) or list(hand.joint_names) == ['j']


def test_hand_prismatic_values_by_name_are_in_urdf_units_whatever_the_scale():
    # ROS JointState gives a prismatic joint in the URDF's lengths (metres): a hand scaled into
    # mesh units takes and gives its named values so, its arrays in mesh units
    slider = TWO_LINKS.replace('type="revolute"', 'type="prismatic"').replace(
        'xyz="0 1 0"', 'xyz="0 0 1"')
    fingers = {'f': FingerSpec('f', 'c')}
    plain, scaled = (HandModel.from_urdf(slider, fingers, scale=s) for s in (1.0, 2.0))
    q_plain, q_scaled = plain.full_posture({'j': 0.1}), scaled.full_posture({'j': 0.1})
    assert q_plain.tolist() == [0.1] and q_scaled.tolist() == [0.2]
    assert scaled.joint_state(q_scaled)['position'] == pytest.approx([0.1], abs=1e-15)
    assert scaled.upper.tolist() == [2.0] and scaled.lower.tolist() == [-2.0]
    np.testing.assert_allclose(scaled.pad_centres('f', np.eye(4), q_scaled),
                               2.0 * plain.pad_centres('f', np.eye(4), q_plain), atol=1e-15)
    np.testing.assert_allclose(scaled.pad_centres('f', np.eye(4), q_scaled), [0.0, 0.0, 0.6])
    # a revolute joint's value is an angle at any scale
    turned = HandModel.from_urdf(TWO_LINKS, fingers, scale=2.0)
    assert turned.full_posture({'j': 0.1}).tolist() == [0.1]


def test_hand_error_for_a_missing_file_and_unknown_names():
    with pytest.raises(MeshNotFound, match='no/such/hand.urdf'):
        HandModel.from_urdf_file('no/such/hand.urdf', {'f': FingerSpec('f', 'a')})
    hand = allegro()
    with pytest.raises(HandError, match="no finger 'pinky'"):
        hand.pad_centres('pinky', np.eye(4), np.zeros(4))
    with pytest.raises(HandError, match=r"missing joints \['joint_1.0'"):
        hand.full_posture({'joint_0.0': 0.0})
    with pytest.raises(HandError, match='unknown joints'):
        hand.full_posture({**dict.fromkeys(hand.joint_names, 0.0), 'wrist': 0.0})
    with pytest.raises(HandError, match='4 joints'):
        hand.pad_centres('index', np.eye(4), np.zeros(3))
    with pytest.raises(HandError, match='rigid'):
        hand.pad_centres('index', 2 * np.eye(4), np.zeros(4))


def test_hand_finger_spec_validates_its_pad():
    with pytest.raises(HandError, match='tip_offset'):
        FingerSpec('f', 'a', (0.0, 0.0), 0.01)
    with pytest.raises(HandError, match='tip_radius'):
        FingerSpec('f', 'a', (0.0, 0.0, 0.0), -0.01)


def test_hand_scale_multiplies_lengths():
    metres = HandModel.from_urdf(TWO_LINKS, {'f': FingerSpec('f', 'c', (0, 0, 0.01), 0.005)})
    millimetres = HandModel.from_urdf(TWO_LINKS, {'f': FingerSpec('f', 'c', (0, 0, 0.01), 0.005)},
                                      scale=1000.0)
    assert millimetres.fingers['f'].length == pytest.approx(1000 * metres.fingers['f'].length)
    assert metres.fingers['f'].length == pytest.approx(0.11)
    assert millimetres.fingers['f'].tip_radius == pytest.approx(5.0)
    q = np.array([0.7])
    np.testing.assert_allclose(millimetres.pad_centres('f', np.eye(4), q),
                               1000 * metres.pad_centres('f', np.eye(4), q))


@pytest.mark.parametrize('fingers, joints', [(3, 3), (2, 4), (5, 2)])
def test_hand_parametric_generator_gives_the_joint_counts_asked(fingers, joints):
    text = parametric_hand_urdf(fingers=fingers, joints=joints)
    robot = yourdfpy.URDF.load(io.StringIO(text), load_meshes=False)
    assert len(robot.actuated_joint_names) == fingers * joints
    hand = HandModel.from_urdf(text, parametric_fingers(fingers))
    assert len(hand.fingers) == fingers
    assert all(len(f.joint_names) == joints for f in hand.fingers.values())


def test_hand_parametric_bundled_file_is_the_generators_default():
    assert THREE_FINGER.read_text() == parametric_hand_urdf()


def test_hand_without_python_fcl_is_a_hand_error_naming_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, 'fcl', None)  # `import fcl` now raises ImportError
    with pytest.raises(HandError, match=r"pip install '\.\[hand\]'") as caught:
        HandModel.from_urdf(TWO_LINKS, {'f': FingerSpec('f', 'c')})
    assert 'python-fcl' in caught.value.message


@pytest.mark.parametrize('text', [str(THREE_FINGER), 'examples/hands/three_finger.urdf\n',
                                  'hand\x00.urdf'])
def test_hand_urdf_text_that_is_not_xml_is_a_hand_error_and_no_file_is_opened(text, monkeypatch):
    import builtins
    opened = []
    real_open = builtins.open
    monkeypatch.setattr(builtins, 'open', lambda *a, **k: opened.append(a[0]) or real_open(*a, **k))
    with pytest.raises(HandError, match='not XML') as caught:
        HandModel.from_urdf(text, {'f': FingerSpec('f', 'finger_0_tip')})
    assert caught.value.code == 'hand_error'
    assert opened == []
    assert HandModel.from_urdf_file(THREE_FINGER, {'f': FingerSpec('f', 'finger_0_tip')}).fingers
