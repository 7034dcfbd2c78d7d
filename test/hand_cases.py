"""The bundled hands (examples/hands/) as HandModels, and random postures within their limits."""

import functools
from pathlib import Path

import numpy as np

from formclosure_core.hand import FingerSpec, HandModel
from formclosure_core.hand.parametric import parametric_fingers

HANDS = Path(__file__).resolve().parents[1] / 'examples' / 'hands'
ALLEGRO = HANDS / 'allegro_right.urdf'
THREE_FINGER = HANDS / 'three_finger.urdf'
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
