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

``--baseline REV`` adds the cold figures paired with an older revision in the same run
(``git worktree add`` of REV into a temporary folder, this script as a ``--serve`` subprocess
with ``PYTHONPATH`` there, JSON lines on stdin and stdout, times taken inside it), interleaved
item by item: the cold reach (``HandModel.reachable_polygon``, a fresh hand model each time) of
every finger on every face of the example's cube; the fixture's free finger
(``examples/hands/allegro_cube_pose.json``: the middle finger on face 0) with and without
``mesh=``; and the first request of each hand request (hand models and reaches cleared, the
object kept loaded) beside the cached medians. It prints old and new medians and totals, their
ratios, and whether the results agree (the same statuses; reached fractions within
``FRACTION_AGREEMENT``); then ``RESULT_BASELINE ...``.

    python benchmarks/hand_bench.py [--repeats 20] [--baseline REV] [--cold-repeats 5]
"""

import argparse
import copy
import json
from pathlib import Path
import statistics
import sys
import time

from baseline_server import BaselineServer

ROOT = Path(__file__).resolve().parents[1]
HANDS = ROOT / 'examples' / 'hands'
TARGET_MS = 50.0  # the target for a cached hand-aware request
# Old and new reaches agree when their fractions of the face are this close (the fast path's IK
# starts differ, so a rim point may pass in one and not the other: ``hand.reach``).
FRACTION_AGREEMENT = 0.01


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
    from formclosure_core.documents.plan import plan  # the core PYTHONPATH gives (--serve)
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


# --- cold figures, paired with a baseline revision ------------------------------------------

def reach_scenes():
    """Return {name: (document, free finger or None)}: the example and the cube fixture."""
    fixture = json.loads((HANDS / 'allegro_cube_pose.json').read_text())
    fixture['mesh_path'] = str(HANDS / fixture['mesh_path'])
    fixture['hand']['urdf'] = str(HANDS / fixture['hand']['urdf'])
    return {'example': one_free(), 'fixture': fixture}


class Reacher:
    """Cold reaches and cold requests in the code of this process (``--serve``: an old one)."""

    def __init__(self):
        from formclosure_core.geometry.object_model import load_object
        from formclosure_core.hand import FingerSpec, pose_matrix
        self.scenes = {}
        for name, document in reach_scenes().items():
            block = document['hand']
            specs = {n: FingerSpec(n, f['tip_link'], tuple(f.get('tip_offset', (0, 0, 0))),
                                   f['tip_radius']) for n, f in block['fingers'].items()}
            pose = block['base_pose']
            obj = load_object(document['mesh_path'], scale=document['mesh_scale'])
            self.scenes[name] = (block, specs, pose_matrix(pose['position'], pose['orientation']),
                                 obj)

    def reach(self, scene, finger, face, mesh):
        """Return (seconds, fraction) of one cold reach (a fresh model: no workspace kept)."""
        from formclosure_core.hand import HandModel
        block, specs, base, obj = self.scenes[scene]
        # a baseline revision may predate from_urdf_file (its from_urdf took a path too)
        read = getattr(HandModel, 'from_urdf_file', HandModel.from_urdf)
        model = read(block['urdf'], specs)
        q = model.full_posture(block['joint_positions'])
        touching = tuple(n for n in specs if n != finger)
        options = {'mesh': obj.mesh, 'touching': touching} if mesh else {}
        start = time.perf_counter()
        found = model.reachable_polygon(finger, base, q, obj.faces[face], **options)
        return time.perf_counter() - start, float(found.fraction)

    @staticmethod
    def cold_plan(document):
        """Return (seconds, status) of a request with the hand models and reaches cleared."""
        from formclosure_core.documents import hand_request
        from formclosure_core.synthesis import reach
        hand_request.MODELS.models.clear()
        reach.REACHES.items.clear()
        seconds, answer = timed(document)
        return seconds / 1e3, answer['status']


def serve():
    """Answer JSON lines (``reach``, ``cold_plan``, ``plan``) on stdin, one line each."""
    import formclosure_core
    reacher = Reacher()
    print(json.dumps({'ready': str(Path(formclosure_core.__file__).resolve())}), flush=True)
    for line in sys.stdin:
        command = json.loads(line)
        if command['op'] == 'reach':
            reply = reacher.reach(command['scene'], command['finger'], command['face'],
                                  command['mesh'])
        elif command['op'] == 'cold_plan':
            reply = reacher.cold_plan(command['document'])
        elif command['op'] == 'plan':
            ms, answer = timed(command['document'])
            reply = (ms / 1e3, answer['status'])
        else:
            break
        print(json.dumps(reply), flush=True)


class Baseline(BaselineServer):
    """This script with ``--serve`` in a worktree of an older revision (run there: the scenes'
    paths are relative to it)."""

    def __init__(self, rev):
        super().__init__(__file__, rev, prefix='formclosure-hand-baseline-', in_worktree=True)

    def ask(self, **command):
        return super().ask(command)


def paired(label, items, new, old):
    """Run (new, old) item by item, alternately; print and return (old total, new total) s."""
    times = {'old': [], 'new': []}
    agree, spread = True, 0.0
    for i, item in enumerate(items):
        order = (('new', new), ('old', old)) if i % 2 == 0 else (('old', old), ('new', new))
        got = {}
        for side, run in order:
            got[side] = run(item)
            times[side].append(got[side][0])
        if isinstance(got['new'][1], float):  # reached fractions of the face
            spread = max(spread, abs(got['new'][1] - got['old'][1]))
            agree &= spread <= FRACTION_AGREEMENT
        else:
            agree &= got['new'][1] == got['old'][1]
    old_total, new_total = sum(times['old']), sum(times['new'])
    print(f'{label}: {len(items)} cold, median old {1e3 * statistics.median(times["old"]):.1f} '
          f'ms, new {1e3 * statistics.median(times["new"]):.1f} ms; total old '
          f'{old_total:.2f} s, new {new_total:.2f} s ({old_total / new_total:.2f}x faster); '
          f'max old {1e3 * max(times["old"]):.0f} ms, new {1e3 * max(times["new"]):.0f} ms; '
          + (f'fractions within {spread:.4f} of each other; ' if spread else '')
          + f'{"agree" if agree else "DISAGREE"}')
    return 1e3 * statistics.median(times['old']), 1e3 * statistics.median(times['new']), agree


def cached_paired(request, baseline, repeats):
    """Return the median ms of cached requests, (old, new), alternately."""
    timed(request), baseline.ask(op='plan', document=request)
    old, new = [], []
    for _ in range(repeats):
        new.append(timed(request)[0])
        old.append(1e3 * baseline.ask(op='plan', document=request)[0])
    return statistics.median(old), statistics.median(new)


def with_baseline(rev, repeats, cold_repeats):
    reacher = Reacher()
    baseline = Baseline(rev)
    try:
        print(f'baseline {baseline.rev}: old = the baseline revision, new = this tree')
        faces = range(len(reacher.scenes['example'][3].faces))
        fingers = list(reacher.scenes['example'][1])
        items = [(f, k) for f in fingers for k in faces]
        reach_all = paired(
            f'reach, every finger x face of the example ({len(fingers)} x {len(faces)})', items,
            lambda it: reacher.reach('example', it[0], it[1], False),
            lambda it: tuple(baseline.ask(op='reach', scene='example', finger=it[0],
                                          face=it[1], mesh=False)))
        meshed = paired(
            'reach with mesh=, fixture middle finger on face 0', [None] * cold_repeats,
            lambda _: reacher.reach('fixture', 'middle', 0, True),
            lambda _: tuple(baseline.ask(op='reach', scene='fixture', finger='middle', face=0,
                                         mesh=True)))
        figures = {'reach_ms': reach_all, 'mesh_reach_ms': meshed}
        for name, request in (('one_free', one_free()), ('two_free', two_free())):
            cold = paired(f'{name} request, cold (hand model and reaches cleared)',
                          [request] * cold_repeats, Reacher.cold_plan,
                          lambda doc: tuple(baseline.ask(op='cold_plan', document=doc)))
            old, new = cached_paired(request, baseline, repeats)
            print(f'{name} request, cached: median old {old:.1f} ms, new {new:.1f} ms')
            figures[f'{name}_cold_ms'] = cold
            figures[f'{name}_cached_ms'] = (old, new, True)
        print('RESULT_BASELINE ' + ' '.join(f'{k}={v[0]:.1f}/{v[1]:.1f}'
                                            for k, v in figures.items())
              + f' agree={all(v[2] for v in figures.values())}')
    finally:
        baseline.close()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=20)
    parser.add_argument('--baseline', metavar='REV', help='cold figures paired with REV too')
    parser.add_argument('--cold-repeats', type=int, default=5)
    parser.add_argument('--serve', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.serve:
        return serve()
    one = measure('one free finger (thumb)', one_free(), args.repeats)
    two = measure('two free fingers (ring, thumb)', two_free(), args.repeats)
    print(f'RESULT one_free_ms={one[0]:.1f} two_free_ms={two[0]:.1f} '
          f'one_free_ratio={one[1]:.2f} two_free_ratio={two[1]:.2f} '
          f'cold_one_free_ms={one[2]:.0f}')
    if args.baseline:
        with_baseline(args.baseline, args.repeats, args.cold_repeats)


if __name__ == '__main__':
    main()
