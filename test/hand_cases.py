"""The bundled hands (examples/hands/) as HandModels, and random postures within their limits."""

import functools
import json
from pathlib import Path

import numpy as np

from formclosure_core.geometry.object_model import load_object
from formclosure_core.hand import FingerSpec, HandModel, pose_matrix
from formclosure_core.hand.parametric import parametric_fingers

HANDS = Path(__file__).resolve().parents[1] / 'examples' / 'hands'
ALLEGRO = HANDS / 'allegro_right.urdf'
THREE_FINGER = HANDS / 'three_finger.urdf'
CUBE_POSE = HANDS / 'allegro_cube_pose.json'
ALLEGRO_TIPS = {'index': 'link_3.0_tip', 'middle': 'link_7.0_tip', 'ring': 'link_11.0_tip',
                'thumb': 'link_15.0_tip'}
ALLEGRO_PAD_RADIUS = 0.012


def allegro_fingers():
    """Return the Allegro hand's FingerSpecs: the 12 mm sphere at each tip link's origin."""
    return {name: FingerSpec(name, link, (0.0, 0.0, 0.0), ALLEGRO_PAD_RADIUS)
            for name, link in ALLEGRO_TIPS.items()}


@functools.lru_cache(maxsize=None)
def allegro():
    """Return the bundled Allegro hand (metres)."""
    return HandModel.from_urdf_file(str(ALLEGRO), allegro_fingers())


@functools.lru_cache(maxsize=None)
def three_finger():
    """Return the bundled parametric three-finger hand (metres)."""
    return HandModel.from_urdf_file(str(THREE_FINGER), parametric_fingers(3))


def random_postures(lower, upper, count, seed):
    """Return (count, n) postures uniformly within [lower, upper]."""
    rng = np.random.default_rng(seed)
    return lower + rng.random((count, len(lower))) * (upper - lower)


def cube_pose_scene():
    """Return (document, HandModel, base pose, posture q_full, cube ObjectModel) of the Allegro
    cube fixture (examples/hands/allegro_cube_pose.json), each built from the document."""
    document = json.loads(CUBE_POSE.read_text())
    block = document['hand']
    hand = HandModel.from_urdf_file(str(HANDS / block['urdf']),
                                    {n: FingerSpec(n, **v) for n, v in block['fingers'].items()})
    base = pose_matrix(block['base_pose']['position'], block['base_pose']['orientation'])
    cube = load_object(HANDS / document['mesh_path'], scale=document['mesh_scale'])
    return document, hand, base, hand.full_posture(block['joint_positions']), cube
