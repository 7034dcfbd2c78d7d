"""
Hands under the node's threads: hand models are shared between requests planned at once
(``documents.hand_request``'s cache), so their caches and the URDF parse must be thread-safe.
"""

import copy
import json
import logging
from pathlib import Path
import threading

import numpy as np
import pytest
import trimesh
import yourdfpy

from formclosure_core.documents.plan import plan
from formclosure_core.hand import chains
from hand_cases import three_finger

ROOT = Path(__file__).resolve().parents[1]
URDF = (ROOT / 'examples' / 'hands' / 'three_finger.urdf').read_text()


def test_parses_on_two_threads_at_once_leave_yourdfpy_logging_as_it_was(monkeypatch, caplog):
    # the second parse starts inside the first and ends after it: a level saved and restored
    # around each parse would be left at the one the first parse had set
    logger = logging.getLogger('yourdfpy.urdf')
    before = logger.level
    real = yourdfpy.URDF.load
    first_in, second_in, first_out = threading.Event(), threading.Event(), threading.Event()
    calls = []

    def load(*args, **kwargs):
        calls.append(threading.current_thread().name)
        if len(calls) == 1:
            first_in.set()
            second_in.wait(5)
        else:
            second_in.set()
            first_out.wait(5)
        return real(*args, **kwargs)

    monkeypatch.setattr(yourdfpy.URDF, 'load', staticmethod(load))

    def first():
        chains.parse_urdf(URDF)
        first_out.set()

    def second():
        first_in.wait(5)
        chains.parse_urdf(URDF)

    threads = [threading.Thread(target=first), threading.Thread(target=second)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(10)
    assert len(calls) == 2 and first_out.is_set()
    assert logger.level == before
    # yourdfpy's own error lines on a bad URDF still stay off the user's log (a debug line)
    monkeypatch.setattr(yourdfpy.URDF, 'load', real)
    with caplog.at_level(logging.INFO):
        with pytest.raises(Exception, match='cannot read the hand URDF'):
            chains.parse_urdf('<robot name="r"><link name="a"/>')
    assert not [r for r in caplog.records if r.name.startswith('yourdfpy')]


class _RacingEvictions(dict):
    """A cache dict whose ``pop`` waits (up to 1 s) until two threads are in it at once."""

    def __init__(self, *args):
        super().__init__(*args)
        self.barrier = threading.Barrier(2)

    def pop(self, key, *default):
        try:
            self.barrier.wait(timeout=1)
        except threading.BrokenBarrierError:  # one thread at a time: the other waited outside
            pass
        return super().pop(key, *default)


def test_the_object_cache_of_a_model_shared_by_two_threads_evicts_safely():
    hand = three_finger()
    meshes = [trimesh.creation.box((0.05, 0.05, 0.05)) for _ in range(6)]
    # full (4 objects): each of two new objects evicts the oldest
    hand._fcl = _RacingEvictions({id(m): (m, None) for m in meshes[:4]})
    errors, got = [], {}

    def look_up(mesh):
        try:
            got[id(mesh)] = hand._object_bvh(mesh)
        except Exception as exc:  # noqa: BLE001 - reported by the assertion below
            errors.append(exc)

    threads = [threading.Thread(target=look_up, args=(m,)) for m in meshes[4:]]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(10)
    assert errors == []
    assert len(hand._fcl) == 4 and {id(m) for m in meshes[4:]} <= set(hand._fcl)
    assert all(hand._fcl[key][1] is value for key, value in got.items())


def _answer(result):
    """The parts of an answer that must not depend on other requests planned at the same time."""
    result = copy.deepcopy(result)
    result.pop('timings', None)
    return json.dumps(result, sort_keys=True)


def test_hand_requests_planned_on_several_threads_answer_as_one_at_a_time(monkeypatch):
    from formclosure_core.documents import hand_request
    from formclosure_core.synthesis import reach
    monkeypatch.chdir(ROOT)
    example = json.loads((ROOT / 'examples' / 'plan_hand.json').read_text())
    requests = []
    for k, variant in enumerate([{}, {'free_faces': 'auto', 'free_fingers': ['thumb'],
                                      'max_grasps': 2}]):
        request = dict(copy.deepcopy(example), request_id=f'thread-{k}', work_budget=400,
                       **variant)
        requests.append(request)
    # a robot_description of its own: the hand parsed on the threads, not taken from the cache
    text = (ROOT / example['hand']['urdf']).read_text() + '<!-- threads -->\n'

    def cold():
        hand_request.MODELS.models.clear()
        reach.REACHES.items.clear()

    cold()
    alone = [_answer(plan(r)) for r in requests]
    alone_described = _answer(plan(_without_urdf(requests[0]), robot_description=text))
    assert all(json.loads(a)['status'] == 'ok' for a in alone + [alone_described])
    cold()
    jobs = [(r, None) for r in requests] * 2 + [(_without_urdf(requests[0]), text)] * 2
    answers = [None] * len(jobs)
    start = threading.Barrier(len(jobs))

    def run(i):
        request, description = jobs[i]
        start.wait(10)
        answers[i] = _answer(plan(request, robot_description=description))

    threads = [threading.Thread(target=run, args=(i,)) for i in range(len(jobs))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(120)
    assert answers == alone * 2 + [alone_described] * 2
    assert logging.getLogger('yourdfpy.urdf').level == logging.NOTSET


def _without_urdf(request):
    request = copy.deepcopy(request)
    del request['hand']['urdf']
    return request
