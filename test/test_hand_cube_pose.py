"""
The bundled Allegro cube fixture (examples/hands/allegro_cube_pose.json; not the pose of
examples/plan_hand.json: examples/hands/README.md tells the two apart):
the three fixed fingers' pads touch their cube faces, no link penetrates the cube, the free finger
reaches a fourth face, and the fixed contacts with a contact on that face can be form-closure.
"""

import numpy as np
import pytest

from scipy.spatial import ConvexHull

import formclosure_core
from formclosure_core.hand import collision
from formclosure_core.hand.ik import REACHED
from hand_cases import cube_pose_scene, HANDS


@pytest.fixture(scope='module')
def scene():
    return cube_pose_scene()


def test_hand_cube_pose_fixed_pads_touch_three_faces(scene):
    document, hand, base, q, cube = scene
    faces = set()
    for name, contact in document['fixed_contacts'].items():
        finger = hand.fingers[name]
        face = cube.faces[contact['face']]
        np.testing.assert_allclose(face.normal, contact['normal'], atol=1e-12)
        position = np.asarray(contact['position'])
        pad = hand.pad_centres(name, base, q[finger.joint_indices])
        # touching as IK reaches: the pad centre within 1e-4 of the finger's length of its target
        assert np.linalg.norm(pad - (position + finger.tip_radius * face.normal)) <= (
            REACHED * finger.length)
        assert abs((position - face.origin) @ face.normal) <= 1e-12
        assert face.contains(face.lam(position))
        faces.add(contact['face'])
    assert len(faces) == 3
    assert 0.0 <= np.min(q - hand.lower) and np.max(q - hand.upper) <= 0.0


def test_hand_cube_pose_no_link_penetrates(scene):
    document, hand, base, q, cube = scene
    assert hand.penetration(base, q, cube.mesh, touching=tuple(document['fixed_contacts'])) == 0.0
    # the pads do touch: each dips 1 mm into the cube once the hand moves 1 mm along -normal
    # (its sphere's exact depth; the finger's whole depth is a bound, at least that)
    for name, contact in document['fixed_contacts'].items():
        moved = base.copy()
        moved[:3, 3] -= 0.001 * np.asarray(contact['normal'], float)
        others = tuple(n for n in document['fixed_contacts'] if n != name)
        tip = hand.fingers[name]
        pads = [(shape, pose) for shape, pose in hand.placed_shapes(moved, q, touching=others,
                                                                    only=(name,))
                if shape.kind == 'sphere' and shape.link == tip.spec.tip_link
                and shape.size[0] == tip.tip_radius
                and np.allclose(shape.origin[:3, 3], tip.tip_offset)]
        assert len(pads) >= 1  # the pad (and the URDF's own sphere where it has one there)
        depth = max(collision.shape_depths(cube.mesh, [shape], [pose])[0] for shape, pose in pads)
        assert depth == pytest.approx(0.001, abs=REACHED * tip.length)
        assert hand.penetration(moved, q, cube.mesh, touching=others, only=(name,)) >= depth


def test_hand_cube_pose_free_finger_reaches_a_fourth_face(scene):
    document, hand, base, q, cube = scene
    free = document['free_finger']
    assert free['face'] not in {c['face'] for c in document['fixed_contacts'].values()}
    face = cube.faces[free['face']]
    reach = hand.reachable_polygon(free['finger'], base, q, face)
    assert reach.fraction == pytest.approx(free['reach_fraction'], abs=1e-4)
    assert reach.fraction > 0.5
    # the fixture's example contact on that face is reached with no link in the cube
    finger = hand.fingers[free['finger']]
    position = np.asarray(free['example_contact'])
    assert face.contains(face.lam(position), margin=1e-9)
    solution = hand.solve_ik(free['finger'], base, q, position + finger.tip_radius * face.normal)
    assert solution.reached
    placed = q.copy()
    placed[finger.joint_indices] = solution.q
    touching = tuple(document['fixed_contacts']) + (free['finger'],)
    assert hand.penetration(base, placed, cube.mesh, touching=touching) == 0.0


def test_hand_cube_pose_fixed_contacts_complete_to_form_closure(scene):
    document, *_ = scene
    result = formclosure_core.plan({
        'request_id': 'allegro-cube', 'mesh_path': str(HANDS / document['mesh_path']),
        'mesh_scale': document['mesh_scale'],
        'fixed_contacts': [{'position': c['position'], 'normal': c['normal']}
                           for c in document['fixed_contacts'].values()],
        'free_faces': [document['free_finger']['face']], 'friction_coefficient': 0.5})
    assert result['status'] == 'ok', result.get('message')


def test_hand_cube_pose_example_contact_makes_a_form_closure_grasp(scene):
    document, *_ = scene
    contacts = [{'position': c['position'], 'normal': c['normal']}
                for c in document['fixed_contacts'].values()]
    contacts.append({'position': document['free_finger']['example_contact'],
                     'normal': document['free_finger']['normal']})
    checked = formclosure_core.check({
        'request_id': 'allegro-cube-example', 'mesh_path': str(HANDS / document['mesh_path']),
        'mesh_scale': document['mesh_scale'], 'contacts': contacts, 'friction_coefficient': 0.3})
    assert 'error' not in checked and checked['form_closure'], checked


def test_hand_cube_pose_collision_aware_reach_keeps_links_out(scene):
    document, hand, base, q, cube = scene
    free = document['free_finger']
    face = cube.faces[free['face']]
    touching = tuple(document['fixed_contacts'])
    finger = hand.fingers[free['finger']]
    kinematic = hand.reachable_polygon(free['finger'], base, q, face)
    clear = hand.reachable_polygon(free['finger'], base, q, face, mesh=cube.mesh,
                                   touching=touching)
    assert 0.05 < clear.fraction < kinematic.fraction
    # a contact the finger reaches only by folding into the cube: reached, but penetrating,
    # and outside the collision-aware polygon
    folded = np.array([0.026, 0.005])
    solution = hand.solve_ik(free['finger'], base, q,
                             face.point(folded) + finger.tip_radius * face.normal,
                             mesh=cube.mesh, touching=touching)
    assert solution.reached and solution.penetration > 0.001
    equations = ConvexHull(clear.polygon_lam).equations
    assert np.max(equations[:, :2] @ folded + equations[:, 2]) > 0.0   # outside
    # its vertices and random points inside are reached with every link out of the cube
    rng = np.random.default_rng(10)
    weights = rng.dirichlet(np.ones(len(clear.polygon_lam)), 25)
    for lam in np.concatenate([clear.polygon_lam, weights @ clear.polygon_lam]):
        solution = hand.solve_ik(free['finger'], base, q,
                                 face.point(lam) + finger.tip_radius * face.normal,
                                 mesh=cube.mesh, touching=touching)
        assert solution.reached and solution.penetration == 0.0, lam
