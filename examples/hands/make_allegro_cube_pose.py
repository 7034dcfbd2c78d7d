"""
Find and write ``allegro_cube_pose.json``: the bundled cube (``examples/cube.obj`` at mesh_scale
0.025, a 5 cm cube centred at the origin) held by three fingers of the bundled Allegro hand, the
fourth finger free to reach a fourth face.

The grasp (object frame = the cube's): the thumb pushes the -z face against the ring finger on
the +z face, the index finger presses the +y face, and the middle finger, free and straight,
reaches the -x face. In the hand's base frame (the fingers rise along +z and curl towards +x) the
cube is turned 45 degrees about the base's x axis (``CUBE_TURN``), its centre at
``CUBE_IN_BASE`` in front of the palm, so that its +y and +z faces form a roof the index and ring
fingertips press from above and the thumb comes from below. (With the cube's faces aligned to the
palm, the finger boxes, 27.5 mm wide for a 24 mm pad, penetrate any side face a pad touches.)

For each fixed finger, forward kinematics over a grid of its joint ranges gives pad centres near
the face's offset plane (contact + 12 mm x outward normal); of those, nearest the face's middle
first, the first whose finger does not penetrate the cube once IK has put its pad exactly on the
plane is taken. Deterministic: run from the project root,
``python examples/hands/make_allegro_cube_pose.py``.
"""

import json
from pathlib import Path

import numpy as np

from formclosure_core.geometry.object_model import load_object
from formclosure_core.hand import FingerSpec, HandModel, pose_matrix
from formclosure_core.hand.reach import joint_grid

HERE = Path(__file__).resolve().parent
TIPS = {'index': 'link_3.0_tip', 'middle': 'link_7.0_tip', 'ring': 'link_11.0_tip',
        'thumb': 'link_15.0_tip'}
PAD_RADIUS = 0.012
MESH_SCALE = 0.025
CUBE_IN_BASE = np.array([0.09, 0.0, 0.03])
CUBE_TURN = np.radians(45.0)   # about the base's x axis
FIXED = {'thumb': (0, 0, -1), 'ring': (0, 0, 1), 'index': (0, 1, 0)}
FREE = ('middle', (-1, 0, 0))
BAND = 0.003   # pad centres within this of the offset plane are candidates (m)


def face_with_normal(model, normal):
    return next(f for f in (model.faces[i] for i in range(len(model.faces)))
                if np.allclose(f.normal, normal, atol=1e-9))


def place(hand, cube, base, q, name, face):
    """Return the finger's joints with its pad on the face, no link in the cube; and the contact."""
    finger = hand.fingers[name]
    grid = joint_grid(finger, 30000)
    pads = hand.pad_centres(name, base, grid)
    height = (pads - face.origin) @ face.normal - PAD_RADIUS
    lam = face.lam(pads)
    near = np.flatnonzero((np.abs(height) <= BAND) & face.contains(lam, margin=0.004))
    middle = face.lam(face.centroid)
    for i in near[np.argsort(np.linalg.norm(lam[near] - middle, axis=1))]:
        contact = face.point(lam[i])
        trial = q.copy()
        trial[finger.joint_indices] = grid[i]
        solution = hand.solve_ik(name, base, trial, contact + PAD_RADIUS * face.normal)
        if not solution.reached:
            continue
        trial[finger.joint_indices] = solution.q
        if hand.penetration(base, trial, cube.mesh, touching=(name,), only=(name,)) == 0.0:
            return trial, contact
    raise RuntimeError(f'no collision-free placement of {name} on face {face.index}')


def free_contact(hand, cube, base, q, name, face, reach):
    """Return a contact in the free finger's reachable polygon reached with no link in the cube."""
    finger = hand.fingers[name]
    centre = reach.polygon_lam.mean(axis=0)
    touching = tuple(FIXED) + (name,)
    for t in np.linspace(0.0, 0.9, 10):   # from the polygon's centre towards each vertex
        for vertex in reach.polygon_lam:
            contact = face.point(centre + t * (vertex - centre))
            solution = hand.solve_ik(name, base, q, contact + PAD_RADIUS * face.normal)
            trial = q.copy()
            trial[finger.joint_indices] = solution.q
            if solution.reached and hand.penetration(base, trial, cube.mesh, touching) == 0.0:
                return contact
    raise RuntimeError(f'no collision-free contact of {name} on face {face.index}')


def main():
    fingers = {n: FingerSpec(n, t, (0.0, 0.0, 0.0), PAD_RADIUS) for n, t in TIPS.items()}
    hand = HandModel.from_urdf_file(str(HERE / 'allegro_right.urdf'), fingers)
    cube = load_object(HERE.parent / 'cube.obj', scale=MESH_SCALE)
    # the cube's pose in the base frame, inverted: base_pose maps base-frame points to the cube's
    cube_in_base = pose_matrix(CUBE_IN_BASE, [np.sin(CUBE_TURN / 2), 0.0, 0.0,
                                              np.cos(CUBE_TURN / 2)])
    base = np.linalg.inv(cube_in_base)
    orientation = [-np.sin(CUBE_TURN / 2), 0.0, 0.0, np.cos(CUBE_TURN / 2)]
    assert np.allclose(pose_matrix(base[:3, 3], orientation), base)
    q = 0.5 * (hand.lower + hand.upper)
    free = hand.fingers[FREE[0]]
    q[free.joint_indices] = np.clip(0.0, free.lower, free.upper)  # straight up
    contacts = {}
    for name, normal in FIXED.items():
        face = face_with_normal(cube, normal)
        q, contact = place(hand, cube, base, q, name, face)
        contacts[name] = {'face': face.index, 'normal': list(normal),
                          'position': [round(float(v), 9) for v in contact]}
    depth = hand.penetration(base, q, cube.mesh, touching=tuple(FIXED))
    assert depth == 0.0, depth
    free_face = face_with_normal(cube, FREE[1])
    reach = hand.reachable_polygon(FREE[0], base, q, free_face)
    example = free_contact(hand, cube, base, q, FREE[0], free_face, reach)
    document = {
        'comment': 'written by examples/hands/make_allegro_cube_pose.py; lengths in metres '
                   '(the cube at mesh_scale 0.025), angles in radians',
        'mesh_path': '../cube.obj', 'mesh_scale': MESH_SCALE,
        'hand': {
            'urdf': 'allegro_right.urdf',
            'base_pose': {'position': [round(float(v), 9) for v in base[:3, 3]],
                          'orientation': [round(float(v), 12) for v in orientation]},
            'fingers': {n: {'tip_link': s.tip_link, 'tip_offset': list(s.tip_offset),
                            'tip_radius': s.tip_radius} for n, s in fingers.items()},
            'joint_positions': {n: round(float(v), 9) for n, v in zip(hand.joint_names, q)},
        },
        'fixed_contacts': contacts,
        'free_finger': {'finger': FREE[0], 'face': free_face.index, 'normal': list(FREE[1]),
                        'reach_fraction': round(reach.fraction, 4),
                        'example_contact': [round(float(v), 9) for v in example]},
    }
    (HERE / 'allegro_cube_pose.json').write_text(json.dumps(document, indent=2) + '\n')
    print(json.dumps(document['fixed_contacts']), document['free_finger'])


if __name__ == '__main__':
    main()
