"""
Specification of planning with a hand (issue 21): the request's ``hand`` block, the faces cut to
the fingers' reach, the exact check of every answer and the answer's joint targets.

Every ``ok`` answer of a hand request is checked from scratch here: forward kinematics of the
returned joints puts each free finger's pad sphere at its contact (contact + radius * outward
normal) within 1e-4 of the finger's length, no link of the hand penetrates the object, and the
reference LP confirms the grasp on a wrench matrix rebuilt from the contact documents.
"""

import copy
import json
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from formclosure_core.documents import generate
from formclosure_core.documents.batch import plan_item
from formclosure_core.documents.plan import plan
from formclosure_core.geometry.faces import signed_area
from formclosure_core.geometry.mesh_cache import shared_loader
from formclosure_core.geometry.pieces import PieceRules
from formclosure_core.hand import FingerSpec, HandModel, pose_matrix
from formclosure_core.tolerances import DEFAULT_TOLERANCES
from reference_check import reference_verdict

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / 'examples' / 'plan_hand.json'
IK_TOLERANCE = DEFAULT_TOLERANCES.ik_residual  # of the finger's length, as the planner's


@pytest.fixture(autouse=True)
def at_root(monkeypatch):
    """Run from the repository root: the example's paths are relative to it."""
    monkeypatch.chdir(ROOT)


def example(**fields):
    request = json.loads(EXAMPLE.read_text())
    request.update(fields)
    return request


def hand_of(request):
    """Return (HandModel, base pose (4, 4)) of a request's hand block, built independently."""
    block = request['hand']
    specs = {n: FingerSpec(n, f['tip_link'], tuple(f.get('tip_offset', (0.0, 0.0, 0.0))),
                           f['tip_radius']) for n, f in block['fingers'].items()}
    model = HandModel.from_urdf((ROOT / block['urdf']).read_text(), specs)
    pose = block['base_pose']
    return model, pose_matrix(pose['position'], pose['orientation'])


def object_of(request):
    return shared_loader(DEFAULT_TOLERANCES)(request['mesh_path'], request['mesh_scale'],
                                             rules=PieceRules(), link=None)


def confirmed(result, contacts):
    """Return the reference verdict of contact documents, W rebuilt from scratch."""
    return reference_verdict(result, contacts)


def assert_reachable_grasp(request, result, contacts, joint_state):
    """Check a hand answer from scratch: pads at the contacts, no penetration, closure."""
    model, base = hand_of(request)
    obj = object_of(request)
    state = dict(zip(joint_state['name'], joint_state['position']))
    assert sorted(state) == sorted(model.joint_names)
    q_full = model.full_posture(state)
    assert np.all(q_full >= model.lower - 1e-9) and np.all(q_full <= model.upper + 1e-9)
    given = request['hand']['joint_positions']
    free = [c for c in contacts if c['role'] == 'free']
    assert free and all('finger_name' in c and 'joint_positions' in c for c in free)
    moved = set()
    for contact in free:
        finger = model.fingers[contact['finger_name']]
        assert sorted(contact['joint_positions']) == sorted(finger.joint_names)
        q = np.array([contact['joint_positions'][n] for n in finger.joint_names])
        np.testing.assert_allclose(q, q_full[list(finger.joint_indices)], atol=0.0)
        pad = model.pad_centres(contact['finger_name'], base, q)
        target = np.array(contact['position']) + finger.tip_radius * np.array(contact['normal'])
        assert np.linalg.norm(pad - target) <= IK_TOLERANCE * finger.length
        moved |= set(finger.joint_names)
    for name in set(model.joint_names) - moved:  # fixed and idle fingers unchanged
        assert state[name] == given[name]
    touching = tuple(c['finger_name'] for c in contacts if 'finger_name' in c)
    limit = DEFAULT_TOLERANCES.on_surface_distance * obj.characteristic_length
    assert model.penetration(base, q_full, obj.mesh, touching=touching) <= limit
    assert confirmed(result, contacts)


def test_plan_hand_example_ok_reachable_and_confirmed():
    request = example()
    result = plan(request)
    assert result['status'] == 'ok', result['message']
    assert [c.get('finger_name') for c in result['contacts']] == ['index', 'middle', 'ring',
                                                                   'thumb']
    assert_reachable_grasp(request, result, result['contacts'], result['hand_joint_state'])
    reach, = result['hand_reach']
    assert reach['finger'] == 'thumb' and reach['face'] == result['contacts'][-1]['face']
    assert 0.0 < reach['fraction'] <= 1.0


def test_plan_hand_example_from_the_command_line_ok():
    done = subprocess.run([sys.executable, '-m', 'formclosure_core', 'plan', str(EXAMPLE)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result['status'] == 'ok' and result['form_closure'], result['message']
    assert result['contacts'][-1]['finger_name'] == 'thumb'


def test_fixed_contacts_by_finger_are_the_pads_projected_on_the_surface():
    request = example()
    model, base = hand_of(request)
    result = plan(request)
    q_full = model.full_posture(request['hand']['joint_positions'])
    for contact in result['contacts'][:3]:
        finger = model.fingers[contact['finger_name']]
        pad = model.pad_centres(contact['finger_name'], base, q_full[list(finger.joint_indices)])
        # the sphere touches the surface: the contact is the pad less its radius along normal
        np.testing.assert_allclose(np.array(contact['position'])
                                   + finger.tip_radius * np.array(contact['normal']), pad,
                                   atol=1e-6)
        assert 'joint_positions' not in contact


def test_free_face_out_of_reach_says_which_finger_and_how_much():
    # the thumb works below the palm; the cube's top face (+z) is the fingers' side
    request = example(free_faces=[{'normal': [0.0, 0.0, 1.0], 'point': [0.0, 0.0, 0.03],
                                   'finger': 'thumb'}])
    result = plan(request)
    assert result['status'] == 'no_solution' and not result['form_closure']
    assert "finger 'thumb' reaches 0.0 % of face" in result['message']
    reach, = result['hand_reach']
    assert reach == {'finger': 'thumb', 'face': reach['face'], 'fraction': 0.0}
    assert 'hand_joint_state' not in result and result['contacts'] == []


def test_auto_faces_with_hand_only_reachable_grasps():
    request = example(free_faces='auto', free_fingers=['thumb'], max_grasps=3)
    result = plan(request)
    assert result['status'] == 'ok', result['message']
    assert result['face_choice']['unreached'] >= 1  # e.g. the top face, the fingers' side
    assert result['face_choice']['pruned_by']['reach'] >= 0
    for grasp in result['grasps']:
        assert_reachable_grasp(request, result, grasp['contacts'], grasp['hand_joint_state'])


def test_generate_with_a_hand_gives_only_reachable_grasps():
    fields = {k: v for k, v in example().items() if k not in generate.SET_HERE}
    items = generate.object_items(['examples/cube.obj'], ['thumb'], 2, fields, base=str(ROOT))
    item, = items
    result = plan_item(item)
    assert result['status'] == 'ok', result['message']
    assert result['grasps']
    for grasp in result['grasps']:
        assert_reachable_grasp(item.document, result, grasp['contacts'],
                               grasp['hand_joint_state'])


def _with_hand(change):
    request = example()
    change(request)
    return request


BAD_HANDS = [
    ('unknown free finger', lambda r: r['free_faces'][0].update(finger='pinky'),
     'hand_error', "unknown finger 'pinky'"),
    ('unknown fixed finger', lambda r: r['fixed_contacts'][0].update(finger='pinky'),
     'hand_error', "unknown finger 'pinky'"),
    ('unknown tip link', lambda r: r['hand']['fingers']['thumb'].update(tip_link='no_link'),
     'hand_error', 'no_link'),
    ('missing joints', lambda r: r['hand']['joint_positions'].pop('joint_13.0'),
     'hand_error', 'joint_13.0'),
    ('unknown joint', lambda r: r['hand']['joint_positions'].update({'elbow': 0.0}),
     'hand_error', 'elbow'),
    ('NaN position', lambda r: r['hand']['base_pose'].update(position=[math.nan, 0.0, 0.0]),
     'invalid_parameter', 'base_pose position'),
    ('zero quaternion', lambda r: r['hand']['base_pose'].update(orientation=[0, 0, 0, 0]),
     'hand_error', 'unit quaternion'),
    ('no urdf, no description', lambda r: r['hand'].pop('urdf'),
     'invalid_request', 'robot_description'),
    ('free face without finger', lambda r: r['free_faces'][0].pop('finger'),
     'invalid_request', 'names its finger'),
    ('missing urdf file', lambda r: r['hand'].update(urdf='examples/hands/none.urdf'),
     'mesh_not_found', 'none.urdf'),
]


@pytest.mark.parametrize('name, change, code, words', BAD_HANDS, ids=[b[0] for b in BAD_HANDS])
def test_bad_hand_block_gives_a_clear_error_document(name, change, code, words):
    result = plan(_with_hand(change))
    assert result['status'] == 'error' and result['error']['code'] == code, result['message']
    assert words in result['error']['message']


def test_finger_named_without_a_hand_block_is_invalid_request():
    request = example()
    del request['hand']
    result = plan(request)
    assert result['error']['code'] == 'invalid_request'
    assert 'no hand block' in result['error']['message']


def test_fixed_finger_off_the_surface_says_how_far():
    request = example()
    request['hand']['joint_positions']['joint_3.0'] -= 0.3  # the index lifts off the top face
    result = plan(request)
    assert result['error']['code'] == 'contact_off_surface'
    assert "fixed_contacts[0]: finger 'index'" in result['error']['message']
    assert 'short of the surface' in result['error']['message']


def test_node_inputs_fill_in_the_urdf_and_missing_joints():
    request = example()
    joints = request['hand'].pop('joint_positions')
    text = (ROOT / request['hand'].pop('urdf')).read_text()
    request['hand']['joint_positions'] = {'joint_0.0': joints['joint_0.0']}
    others = dict(joints, **{'joint_0.0': 5.0, 'arm_joint': 1.0})  # request wins; others ignored
    result = plan(request, robot_description=text, joint_positions=others)
    assert result['status'] == 'ok', result['message']
    state = dict(zip(result['hand_joint_state']['name'], result['hand_joint_state']['position']))
    assert state['joint_0.0'] == joints['joint_0.0']


def test_plan_without_hand_has_no_hand_fields():
    result = plan(json.loads((ROOT / 'examples' / 'plan_cube.json').read_text()))
    assert result['status'] == 'ok'
    assert not {'hand_reach', 'hand_joint_state'} & set(result)
    assert all('finger_name' not in c for c in result['contacts'])


def test_certified_regions_lie_in_the_reached_part():
    request = example()
    result = plan(request)
    model, base = hand_of(request)
    free = result['contacts'][-1]
    q_full = model.full_posture(dict(zip(result['hand_joint_state']['name'],
                                         result['hand_joint_state']['position'])))
    finger = model.fingers['thumb']
    for corner in free['region']['points']:  # each corner of the region: IK reaches it
        target = np.array(corner) + finger.tip_radius * np.array(free['normal'])
        assert model.solve_ik('thumb', base, q_full, target).reached


def test_hand_request_document_unchanged_by_planning():
    request = example()
    kept = copy.deepcopy(request)
    plan(request)
    assert request == kept


def test_cli_generate_with_a_hand_and_finger_names(tmp_path):
    from formclosure_core.documents.cli import main
    fields = {k: v for k, v in example().items() if k not in generate.SET_HERE}
    fields['hand']['urdf'] = str(ROOT / fields['hand']['urdf'])
    out = tmp_path / 'grasps.jsonl'
    status = main(['generate', str(ROOT / 'examples' / 'cube.obj'), '--fingers', 'thumb',
                   '--grasps', '2', '--fields', json.dumps(fields), '--out', str(out),
                   '--workers', '1', '--no-progress'])
    assert status == 0
    line, = [json.loads(text) for text in out.read_text().splitlines()]
    result = line['result']
    assert result['status'] == 'ok', result['message']
    request = dict(fields, mesh_path=str(ROOT / 'examples' / 'cube.obj'))
    for grasp in result['grasps']:
        assert grasp['contacts'][-1]['finger_name'] == 'thumb'
        assert_reachable_grasp(request, result, grasp['contacts'], grasp['hand_joint_state'])


# The example's hand 1 cm lower and nearer (base at (-0.08, 0, -0.02)), the three fingers again
# on the top face by inverse kinematics: the thumb reaches the bottom face, and the posture its
# inverse kinematics finds first puts the distal link's collision box (wider than the pad sphere)
# into the cube; another posture reaching the same contact misses it.
LOWER_HAND = {'joint_0.0': -0.429906, 'joint_1.0': 0.402033, 'joint_2.0': 0.944286,
              'joint_3.0': 0.768797, 'joint_4.0': 0.0, 'joint_5.0': 0.493876,
              'joint_6.0': 0.807257, 'joint_7.0': 0.772932, 'joint_8.0': 0.429907,
              'joint_9.0': 0.458643, 'joint_10.0': 0.785566, 'joint_11.0': 0.984316,
              'joint_12.0': 0.8295, 'joint_13.0': 0.529, 'joint_14.0': 0.7275,
              'joint_15.0': 0.7785}
THUMB_DISTAL_BOX = ('<collision><origin xyz="0 0 0.02115" rpy="0 0 0"/><geometry>'
                    '<box size="0.0196 0.0275 0.0423"/></geometry></collision>')


def test_a_posture_whose_links_miss_the_object_is_found_among_the_ik_solutions():
    request = example()
    request['hand']['base_pose']['position'] = [-0.08, 0.0, -0.02]
    request['hand']['joint_positions'] = dict(LOWER_HAND)
    result = plan(request)
    assert result['status'] == 'ok', result['message']
    assert_reachable_grasp(request, result, result['contacts'], result['hand_joint_state'])
    # the first posture of the plain inverse kinematics is the one that penetrates
    model, base = hand_of(request)
    obj = object_of(request)
    thumb = result['contacts'][-1]
    finger = model.fingers['thumb']
    q_full = model.full_posture(request['hand']['joint_positions'])
    target = np.array(thumb['position']) + finger.tip_radius * np.array(thumb['normal'])
    plain = model.solve_ik('thumb', base, q_full, target)
    assert plain.reached
    q_full[list(finger.joint_indices)] = plain.q
    limit = DEFAULT_TOLERANCES.on_surface_distance * obj.characteristic_length
    assert model.penetration(base, q_full, obj.mesh, touching=('index', 'middle', 'ring')) > limit


def test_answer_whose_links_penetrate_is_not_returned(tmp_path):
    # the thumb's distal box reaching 1.8 cm past its pad centre: with the pad on the bottom
    # face the box dips into the cube in every posture, so no answer may be returned
    urdf = (ROOT / 'examples' / 'hands' / 'allegro_right.urdf').read_text()
    assert urdf.count(THUMB_DISTAL_BOX) == 1
    longer = THUMB_DISTAL_BOX.replace('0 0 0.02115', '0 0 0.03').replace('0.0423', '0.06')
    (tmp_path / 'long_thumb.urdf').write_text(urdf.replace(THUMB_DISTAL_BOX, longer))
    request = example()
    request['hand']['urdf'] = str(tmp_path / 'long_thumb.urdf')
    result = plan(request)
    assert result['status'] == 'no_solution' and result['contacts'] == []
    assert 'none passed the hand check' in result['message']
    assert 'penetrates the object' in result['message']
    assert 'in every posture that reaches it' in result['message']
    assert result['hand_reach'][0]['fraction'] > 0.5  # reached, but not without a collision


def test_reachable_face_keeps_index_and_frame_and_assignment_maximizes_reach(cube):
    from formclosure_core.synthesis import reach
    face = cube.faces[0]
    ring = np.array(face.loops_2d[0])
    part = ring.mean(axis=0) + 0.5 * (ring - ring.mean(axis=0))
    clipped = reach.reachable_face(face, part[::-1])  # clockwise in: made counter-clockwise
    assert clipped.index == face.index
    np.testing.assert_array_equal(clipped.axes, face.axes)
    np.testing.assert_array_equal(clipped.origin, face.origin)
    assert clipped.area == pytest.approx(face.area / 4)
    assert clipped.contains(part.mean(axis=0)) and not clipped.contains(ring[0])
    assert reach.shrunk_face(clipped, 0.5).area == pytest.approx(face.area / 16)
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    none = np.zeros((0, 2))
    table = {(0, 'a'): reach.FingerReach('a', 0, 0.9, square),
             (0, 'b'): reach.FingerReach('b', 0, 0.5, square),
             (1, 'a'): reach.FingerReach('a', 1, 0.6, square),
             (1, 'b'): reach.FingerReach('b', 1, 0.0, none)}
    assert reach.assign_fingers(table, (0, 1), ('a', 'b')) == ('b', 'a')  # b cannot take 1
    assert reach.assign_fingers(table, (1, 1), ('a', 'b')) is None
    assert reach.reached_faces(table, (0, 1), ('b',)) == (0,)
    half = reach.clip_half_plane(square, np.array([1.0, 0.0]), 0.25)  # x >= 0.25
    assert abs(signed_area(half)) == pytest.approx(0.75)
    assert half[:, 0].min() == pytest.approx(0.25)
    # cut away from a failed placement at the centre: the part towards the farthest corner
    failed = np.array(face.loops_2d[0]).mean(axis=0)
    rest = reach.face_without(face, failed)
    assert rest.index == face.index and not rest.contains(failed)
    assert 0.0 < rest.area < face.area


@pytest.fixture
def cube():
    return object_of({'mesh_path': str(ROOT / 'examples' / 'cube.obj'), 'mesh_scale': 1.0})


def three_finger_request(seed):
    """
    Return an ``auto`` request of the parametric three-finger hand on a 3 cm cube above its palm.

    The base pose is perturbed (``default_rng(seed)``: 2 mm, 0.05 rad); fingers f0 and f1 are put
    on the +x and +y faces by inverse kinematics (their pads touching), f2 is free.
    """
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(seed)
    text = (ROOT / 'examples' / 'hands' / 'three_finger.urdf').read_text()
    tips = {f'f{k}': f'finger_{k}_tip' for k in range(3)}
    model = HandModel.from_urdf(text, {n: FingerSpec(n, t, (0.0, 0.0, 0.0), 0.01)
                                       for n, t in tips.items()})
    centre = np.array([0.0, 0.0, 0.08]) + rng.uniform(-0.002, 0.002, 3)
    turn = Rotation.from_rotvec(rng.uniform(-0.05, 0.05, 3)).inv()
    base = np.eye(4)
    base[:3, :3], base[:3, 3] = turn.as_matrix(), -turn.apply(centre)
    q = (model.lower + model.upper) / 2
    for name, contact, normal in (('f0', [0.015, 0.0, 0.004], [1.0, 0.0, 0.0]),
                                  ('f1', [-0.01, 0.015, 0.004], [0.0, 1.0, 0.0])):
        solution = model.solve_ik(name, base, q, np.add(contact, 0.01 * np.array(normal)))
        assert solution.reached
        q[list(model.fingers[name].joint_indices)] = solution.q
    return {'request_id': f'three-{seed}', 'mesh_path': 'examples/cube.obj', 'mesh_scale': 0.015,
            'hand': {'urdf': 'examples/hands/three_finger.urdf',
                     'base_pose': {'position': base[:3, 3].tolist(),
                                   'orientation': Rotation.from_matrix(base[:3, :3]).as_quat()
                                   .tolist()},
                     'fingers': {n: {'tip_link': t, 'tip_radius': 0.01} for n, t in tips.items()},
                     'joint_positions': dict(zip(model.joint_names, q.tolist()))},
            'fixed_contacts': [{'finger': 'f0'}, {'finger': 'f1'}],
            'free_faces': 'auto', 'free_fingers': ['f2'], 'max_grasps': 2, 'time_budget_s': 5.0}


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_three_finger_hand_auto_every_answer_reachable(seed):
    request = three_finger_request(seed)
    result = plan(request)
    assert result['status'] == 'ok', result['message']
    assert result['face_choice']['unreached'] >= 1  # the top face, above the fingertips
    for grasp in result['grasps']:
        assert grasp['contacts'][-1]['finger_name'] == 'f2'
        assert_reachable_grasp(request, result, grasp['contacts'], grasp['hand_joint_state'])


def hand_fixture_request(**fields):
    """Return a request of ``examples/hands/allegro_cube_pose.json`` (the hand wing's fixture):
    thumb, ring and index fixed by finger, the middle finger free on the face it reaches."""
    pose = json.loads((ROOT / 'examples' / 'hands' / 'allegro_cube_pose.json').read_text())
    free = pose['free_finger']
    request = {'request_id': 'allegro-cube-fixture', 'mesh_path': 'examples/cube.obj',
               'mesh_scale': pose['mesh_scale'],
               'hand': dict(pose['hand'], urdf='examples/hands/' + pose['hand']['urdf']),
               'fixed_contacts': [{'finger': f} for f in pose['fixed_contacts']],
               'free_faces': [{'normal': free['normal'], 'point': free['example_contact'],
                               'finger': free['finger']}],
               'friction_coefficient': 0.5, 'time_budget_s': 5.0}
    request.update(fields)
    return request


@pytest.mark.parametrize('fields', [{}, {'free_faces': 'auto', 'free_fingers': ['middle'],
                                         'max_grasps': 3}], ids=['named face', 'auto'])
def test_hand_wing_cube_fixture_plans_reachable_grasps(fields):
    request = hand_fixture_request(**fields)
    result = plan(request)
    assert result['status'] == 'ok', result['message']
    grasps = result.get('grasps') or [dict(result, contacts=result['contacts'])]
    for grasp in grasps:
        assert grasp['contacts'][-1]['finger_name'] == 'middle'
        assert_reachable_grasp(request, result, grasp['contacts'], grasp['hand_joint_state'])


def test_auto_with_hand_computes_reach_of_the_largest_faces_only(monkeypatch):
    from formclosure_core.documents import request_problem
    monkeypatch.setattr(request_problem, 'MAX_REACH_FACES', 3)
    result = plan(example(free_faces='auto', free_fingers=['thumb']))
    choice = result['face_choice']
    assert choice['left_out'] == 3  # of the cube's 6 faces
    assert choice['faces'] + choice['unreached'] == 3
    assert result['status'] == 'ok', result['message']  # the bottom face is among them
    assert [g['faces'] for g in result['grasps']] == [[2]]


def test_problem_refuses_a_hand_with_another_number_of_free_fingers():
    from formclosure_core.errors import InvalidParameter
    from formclosure_core.problem import HandSetup, Problem
    request = example()
    model, base = hand_of(request)
    obj = object_of(request)
    hand = HandSetup(model, base, np.zeros(len(model.joint_names)), ('thumb',))
    Problem(obj, (), obj.faces[:1], 0.5, 8, hand=hand)  # one face, one finger: accepted
    with pytest.raises(InvalidParameter, match='3 free faces but 1 free fingers'):
        Problem(obj, (), obj.faces[:3], 0.5, 8, hand=hand)


def test_reachable_part_of_a_face_with_a_hole_keeps_the_hole():
    import trimesh
    from formclosure_core.geometry.object_model import object_from_mesh
    from formclosure_core.synthesis.reach import face_without, reachable_face, shrunk_face
    plate = trimesh.creation.box(bounds=[[0, 0, 0], [4, 4, 1]])
    drill = trimesh.creation.box(bounds=[[1.5, 1.5, -1], [2.5, 2.5, 2]])
    model = object_from_mesh(trimesh.boolean.difference([plate, drill], engine='manifold'))
    top = model.select_face({'normal': [0, 0, 1], 'point': [0.5, 0.5, 1.0]})
    hole_centre, solid = top.lam([[2.0, 2.0, 1.0], [0.7, 2.0, 1.0]])
    outer = np.asarray(top.loops_2d[0])
    part = reachable_face(top, outer)  # a reach polygon around the hole
    assert len(part.loops_2d) == 2 and not part.is_convex
    np.testing.assert_allclose(part.area, top.area, rtol=1e-6)
    assert not part.contains(hole_centre) and part.contains(solid)
    # a part beside the hole has none of it
    beside = [[0.2, 0.2, 1], [1.2, 0.2, 1], [1.2, 3.8, 1], [0.2, 3.8, 1]]
    side = reachable_face(top, top.lam(beside))
    assert len(side.loops_2d) == 1 and side.is_convex
    # shrunk about the centre the part still holds the whole hole; a cut through the hole is
    # refused (None), not made into a face over the hole
    smaller = shrunk_face(part, 0.6)
    assert len(smaller.loops_2d) == 2 and not smaller.contains(hole_centre)
    corner = top.lam([[0.0, 0.0, 1.0]])[0]
    assert face_without(part, corner, keep=0.55) is None
    assert face_without(part, corner, keep=0.2) is not None  # beyond the hole: a convex part


def _cold_reaches():
    from formclosure_core.synthesis import reach
    reach.REACHES.items.clear()
    return reach.REACHES


def test_time_budget_counts_the_reach_and_stops_it_with_a_clear_answer():
    reaches = _cold_reaches()
    result = plan(example(time_budget_s=1e-6))
    assert result['status'] == 'no_solution'
    assert "ended while computing the reach of finger 'thumb'" in result['message']
    assert result['hand_reach'] == [] and len(reaches.items) == 0  # nothing unfinished kept
    again = plan(example())  # the next request with a budget computes it and answers
    assert again['status'] == 'ok', again['message']
    assert again['timings']['reach_s'] < example()['time_budget_s']


def test_with_a_work_budget_the_reach_runs_to_its_end_and_the_answer_is_the_clocks_free():
    _cold_reaches()
    cold = plan(example(work_budget=400))
    assert cold['status'] == 'ok', cold['message']
    warm = plan(example(work_budget=400))   # the reaches cached: the same answer
    assert [c['position'] for c in cold['contacts']] == [c['position'] for c in warm['contacts']]
    assert cold['hand_joint_state'] == warm['hand_joint_state']
    _cold_reaches()
    # a clock budget shorter than the reach: with work_budget the reach is not cut short
    short = plan(example(work_budget=400, time_budget_s=1e-6))
    assert short['hand_reach'] == cold['hand_reach']
    assert 'while computing the reach' not in short['message']


def test_hand_attempts_share_one_work_budget_and_report_all_their_work(monkeypatch):
    from formclosure_core.budget import current_meter, metered
    from formclosure_core.synthesis import reach
    calls = []

    def failing_check(problem, free_contacts, tol, reaches):  # every placement refused
        calls.append(current_meter().units)
        return reach.PlacementCheck(None, 0, 'forced failure')
    monkeypatch.setattr(reach, 'check_placement', failing_check)
    with metered() as meter:
        result = plan(example(work_budget=5, time_budget_s=30.0))
    assert result['status'] == 'no_solution' and calls  # the check ran, and refused
    assert result['search']['work_units'] == meter.units  # all attempts' work, not the last's
    assert meter.units <= 5 + 3  # one budget for all attempts (a few units past it at most)
    twice = plan(example(work_budget=5, time_budget_s=30.0))
    assert twice['message'] == result['message']  # deterministic under a work budget


def test_hand_request_without_python_fcl_is_an_error_document_naming_the_extra(monkeypatch):
    request = example()
    # a text no other test uses: the model cache holds no model of it
    text = (ROOT / request['hand'].pop('urdf')).read_text() + '<!-- without fcl -->\n'
    monkeypatch.setitem(sys.modules, 'fcl', None)
    result = plan(request, robot_description=text)
    assert result['status'] == 'error' and result['error']['code'] == 'hand_error', result
    assert "pip install '.[hand]'" in result['error']['message']


@pytest.fixture
def confined(tmp_path, monkeypatch):
    """An allowed folder with the example's cube and a hand URDF whose content is a path, a
    valid hand URDF outside it, a node-like confined loader, and every path opened recorded."""
    import builtins
    import os
    import shutil
    from formclosure_core.geometry.mesh_cache import MeshCache
    allowed, outside = tmp_path / 'allowed', tmp_path / 'outside'
    allowed.mkdir(), outside.mkdir()
    shutil.copy(ROOT / 'examples' / 'cube.obj', allowed / 'cube.obj')
    secret = outside / 'hand.urdf'
    secret.write_text((ROOT / 'examples' / 'hands' / 'allegro_right.urdf').read_text())
    (allowed / 'pointer.urdf').write_text(str(secret))
    opened = []
    real_open, real_os_open = builtins.open, os.open
    monkeypatch.setattr(builtins, 'open',
                        lambda file, *a, **k: opened.append(str(file)) or real_open(file, *a, **k))
    monkeypatch.setattr(os, 'open',
                        lambda file, *a, **k: opened.append(str(file)) or real_os_open(file, *a,
                                                                                        **k))
    request = example(mesh_path=str(allowed / 'cube.obj'))
    loader = MeshCache(allowed_dirs=[str(allowed)]).load
    return request, loader, secret, outside, opened


def test_a_robot_description_that_is_a_path_is_an_error_and_opens_nothing(confined):
    request, loader, secret, outside, opened = confined
    del request['hand']['urdf']
    result = plan(request, mesh_loader=loader, robot_description=str(secret))
    assert result['status'] == 'error' and result['error']['code'] == 'hand_error', result
    assert 'not XML' in result['error']['message']
    assert not [path for path in opened if str(outside) in path]


def test_a_hand_urdf_file_holding_a_path_is_an_error_and_opens_nothing_else(confined):
    request, loader, secret, outside, opened = confined
    request['hand']['urdf'] = str(secret.parents[1] / 'allowed' / 'pointer.urdf')
    result = plan(request, mesh_loader=loader)
    assert result['status'] == 'error' and result['error']['code'] == 'hand_error', result
    assert not [path for path in opened if str(outside) in path]
    # the hand file itself outside the folders: refused before it is opened
    request['hand']['urdf'] = str(secret)
    result = plan(request, mesh_loader=loader)
    assert result['error']['code'] == 'path_not_allowed', result
    assert not [path for path in opened if str(outside) in path]


def test_a_loader_of_unknown_confinement_reads_no_hand_file(confined):
    from formclosure_core.geometry.mesh_cache import ConfinedOpener
    request, loader, secret, outside, opened = confined
    request['hand']['urdf'] = str(secret)

    def custom(*args, **kwargs):  # says nothing of the folders it allows
        return loader(*args, **kwargs)

    result = plan(request, mesh_loader=custom)
    assert result['error']['code'] == 'path_not_allowed', result
    assert 'no hand file is read' in result['error']['message']
    assert not [path for path in opened if str(outside) in path]
    # with an opener it says which: that opener reads the hand file
    custom.opener = ConfinedOpener((str(outside.resolve()),))
    result = plan(request, mesh_loader=custom)
    assert result['status'] == 'ok', result['message']
    assert [path for path in opened if str(outside) in path]


@pytest.mark.parametrize('count', [5, 6, 7])
def test_finger_assignment_of_many_frictionless_fingers_matches_enumeration(count):
    from formclosure_core.synthesis import reach
    rng = np.random.default_rng(count)
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    fingers = tuple(f'f{k}' for k in range(count))
    for trial in range(20):
        faces = tuple(int(i) for i in rng.integers(0, count + 2, count))
        table = {}
        for face in set(faces):
            for finger in fingers:
                fraction = float(rng.random()) if rng.random() < 0.6 else 0.0
                table[(face, finger)] = reach.FingerReach(finger, face, fraction,
                                                          square if fraction else np.zeros((0, 2)))
        fast = reach.assign_fingers(table, faces, fingers)
        slow = reach.assign_by_enumeration(table, faces, fingers)
        assert (fast is None) == (slow is None)
        if slow is not None:
            assert sorted(fast) == sorted(fingers)
            assert all(table[(f, g)].reachable for f, g in zip(faces, fast))
            total = [sum(table[(f, g)].fraction for f, g in zip(faces, order))
                     for order in (fast, slow)]
            assert total[0] == pytest.approx(total[1], abs=1e-12)


def test_a_fixed_contact_with_a_position_and_a_finger_must_be_where_the_finger_touches():
    answer = plan(example())
    assert answer['status'] == 'ok', answer['message']
    index = next(c for c in answer['contacts'] if c.get('finger_name') == 'index')
    fixed = example()['fixed_contacts']
    # the position where the index pad touches: the same answer
    at_pad = example(fixed_contacts=[{'position': index['position'], 'finger': 'index'}]
                     + fixed[1:])
    same = plan(at_pad)
    assert same['status'] == 'ok', same['message']
    assert [c.get('finger_name') for c in same['contacts']] == \
        [c.get('finger_name') for c in answer['contacts']]
    # a point of another face, where the index pad is not: refused, naming where it touches
    elsewhere = plan(example(fixed_contacts=[{'position': [0.03, 0.0, 0.0], 'finger': 'index'}]
                             + fixed[1:]))
    assert elsewhere['error']['code'] == 'contact_off_surface', elsewhere['message']
    assert "finger 'index''s pad touches the surface at" in elsewhere['message']
    # a finger without a hand block
    request = example(fixed_contacts=[{'position': index['position'], 'finger': 'index'}]
                      + [{'position': c['position']} for c in answer['contacts'][1:3]])
    del request['hand']
    request['free_faces'] = [{k: v for k, v in request['free_faces'][0].items() if k != 'finger'}]
    refused = plan(request)
    assert refused['error']['code'] == 'invalid_request', refused['message']
    assert 'no hand block' in refused['message']
