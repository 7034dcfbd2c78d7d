"""
Benchmark hand-aware planning (issue 21): requests with a hand, hand and object cached, beside
the same requests without the hand.

Requests: ``examples/plan_hand.json`` (the bundled cube, 6 cm, held by index, middle and ring of
the Allegro hand, the thumb free on the bottom face: one free finger) and the same with the ring
finger free on the top face too (two free fingers). The baseline of each is the same request
without the hand: the fixed contacts at the positions the hand request's answer gave them, the
free faces without fingers (what the planner did before hands). Each request is planned once to
warm the caches (object, hand model, reaches), then ``--repeats`` times alternately with its
baseline (``documents.plan.plan``, the whole document path), by ``time.perf_counter``.

Prints per request: the hand request's median and p95 (ms), its median split into the stages
of its ``timings`` (the reach (cached), the exact hand check (IK, limits, penetration), the
method and regions), the baseline's median and the ratio, and the first (cold) request's time;
then one machine-readable line ``RESULT one_free_ms=<ms> two_free_ms=<ms> one_free_ratio=<x>
two_free_ratio=<x> cold_one_free_ms=<ms>``.

    python benchmarks/hand_bench.py [--repeats 20]
"""

import argparse
import copy
import json
from pathlib import Path
import statistics
import time

from formclosure_core.documents.plan import plan

ROOT = Path(__file__).resolve().parents[1]
TARGET_MS = 50.0  # the target for a cached hand-aware request


def one_free():
    request = json.loads((ROOT / 'examples' / 'plan_hand.json').read_text())
    request['mesh_path'] = str(ROOT / request['mesh_path'])
    request['hand']['urdf'] = str(ROOT / request['hand']['urdf'])
    return request


def two_free():
    request = one_free()
    request['request_id'] = 'cube-allegro-ring-thumb'
    request['fixed_contacts'] = request['fixed_contacts'][:2]  # index, middle
    request['free_faces'] = [{'normal': [0.0, 0.0, 1.0], 'point': [0.0, 0.0, 0.03],
                              'finger': 'ring'}] + request['free_faces']
    return request


def without_hand(request, answer):
    """Return the request without its hand: fixed contacts where the answer put them."""
    plain = copy.deepcopy(request)
    del plain['hand']
    fixed = len(request['fixed_contacts'])
    plain['fixed_contacts'] = [{'position': c['position'], 'normal': c['normal']}
                               for c in answer['contacts'][:fixed]]
    plain['free_faces'] = [{k: v for k, v in face.items() if k != 'finger'}
                           for face in request['free_faces']]
    return plain


def timed(document):
    start = time.perf_counter()
    answer = plan(document)
    return 1e3 * (time.perf_counter() - start), answer


def measure(name, request, repeats):
    """Print one request's figures; return (median ms, ratio to the baseline, cold ms)."""
    cold, answer = timed(request)
    if answer['status'] != 'ok':
        raise SystemExit(f'{name}: {answer["status"]}: {answer["message"]}')
    baseline = without_hand(request, answer)
    timed(baseline)
    hand_ms, plain_ms, stages = [], [], []
    for _ in range(repeats):
        ms, answer = timed(request)
        assert answer['status'] == 'ok', answer['message']
        hand_ms.append(ms)
        stages.append(answer['timings'])
        ms, plain = timed(baseline)
        assert plain['status'] == 'ok', plain['message']
        plain_ms.append(ms)
    median, plain_median = statistics.median(hand_ms), statistics.median(plain_ms)
    p95 = sorted(hand_ms)[int(0.95 * (len(hand_ms) - 1))]
    split = {key: 1e3 * statistics.median(t.get(key, 0.0) for t in stages)
             for key in ('reach_s', 'hand_check_s', 'solve_s', 'regions_s', 'hand_s')}
    print(f'{name}: median {median:.1f} ms, p95 {p95:.1f} ms (target {TARGET_MS:g} ms); '
          + ', '.join(f'{k[:-2]} {v:.1f}' for k, v in split.items())
          + f' ms; without the hand {plain_median:.1f} ms ({median / plain_median:.2f}x); '
          f'first request (cold reach and hand model) {cold:.0f} ms')
    return median, median / plain_median, cold


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=20)
    args = parser.parse_args(argv)
    one = measure('one free finger (thumb)', one_free(), args.repeats)
    two = measure('two free fingers (ring, thumb)', two_free(), args.repeats)
    print(f'RESULT one_free_ms={one[0]:.1f} two_free_ms={two[0]:.1f} '
          f'one_free_ratio={one[1]:.2f} two_free_ratio={two[1]:.2f} '
          f'cold_one_free_ms={one[2]:.0f}')


if __name__ == '__main__':
    main()
