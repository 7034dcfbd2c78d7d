"""
Batch benchmark: grasps per second per worker, and the speed-up from 1 to 2 workers.

The items are ``--items`` grasp requests drawn (``--seed``) from the bundled example requests
(``examples/plan_*.json``: cube, L-block, open prism, tetrahedron, URDF object; 1 to 3 free
fingers), each with its own ``request_id``. In one run, on the same items, it times the whole
batch path (``batch.run_batch``: engine, task, one JSON line appended per item, to a temporary
file):

1. the baseline: ``plan`` on every item in this process, one after the other;
2. the process engine with 1 and with 2 workers (both pools kept open, rounds alternated so that
   both see the same machine load);
3. Ray with 1 and with 2 CPUs (a local Ray each, ``num_cpus`` = workers), after the process
   rounds. Ray's start-up (``ray.init`` up to the first tasks answered) and
   shut-down are timed apart and reported separately.

The machine's own ceiling is measured alongside: a pure-Python loop in 1 and in 2 processes at
once (``machine_speedup``); on 2 idle cores it is about 2, and when other work shares the cores it
shows how much of the engines' speed-up the machine allowed (``process_speedup /
machine_speedup``).

Every timed round comes after a warm-up round on the same engine (workers started, modules
imported, each worker's mesh cache filled); the figure is the median of ``--repeats`` rounds.
Reported: items per second, grasps (status ``ok``) per second per worker, and the speed-up
(2-worker rate / 1-worker rate; target >= 1.8 on a 2-core machine).
The last line is ``RESULT machine_speedup=<m> serial_rps=<x> process_1_rps=<a>
process_2_rps=<b> process_speedup=<b/a> ray_1_rps=<c> ray_2_rps=<d> ray_speedup=<d/c>
ray_start_s=<s> ray_shutdown_s=<t>``.
"""

import argparse
import collections
from concurrent.futures import ProcessPoolExecutor
import json
import os
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

from formclosure_core.documents.batch import Item, Output, plan_item, run_batch
from formclosure_core.documents.engines import ProcessEngine, RayEngine

ROOT = Path(__file__).resolve().parents[1]


def parse_args(argv=None):
    """Parse the benchmark's options."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--items', type=int, default=600, help='requests per round')
    parser.add_argument('--repeats', type=int, default=5, help='timed rounds per engine')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--no-ray', action='store_true', help='the process engine only')
    return parser.parse_args(argv)


def make_items(count, rng):
    """Return ``count`` items drawn from the example requests (absolute mesh paths)."""
    templates = []
    for path in sorted((ROOT / 'examples').glob('plan_*.json')):
        document = json.loads(path.read_text(encoding='utf-8'))
        document['mesh_path'] = str(ROOT / document['mesh_path'])
        templates.append(document)
    picks = rng.integers(len(templates), size=count)
    return [Item(f'bench-{i}', i, f'bench:{i}', dict(templates[k], request_id=f'bench-{i}'))
            for i, k in enumerate(picks)]


SPIN_LOOPS = 10_000_000  # about 0.4 s of pure Python here


def spin(loops):
    """Count up ``loops`` times (pure Python, one core); return the seconds taken."""
    start, total = time.perf_counter(), 0
    for i in range(loops):
        total += i
    return time.perf_counter() - start


def machine_speedup(repeats):
    """Return the median speed-up of ``spin`` run in 2 processes at once over 1 process."""
    ratios = []
    with ProcessPoolExecutor(2) as pool:
        list(pool.map(spin, [SPIN_LOOPS // 10] * 2))  # warm-up: both processes started
        for _ in range(repeats):
            one = pool.submit(spin, SPIN_LOOPS).result()
            start = time.perf_counter()
            list(pool.map(spin, [SPIN_LOOPS] * 2))
            ratios.append(2 * one / (time.perf_counter() - start))
    return float(np.median(ratios))


def timed_round(engine, items, folder):
    """Run one batch into a fresh file; return (seconds, outcome counts)."""
    path = Path(folder) / f'{engine.name}-{time.perf_counter_ns()}.jsonl'
    output = Output(path)
    start = time.perf_counter()
    summary = run_batch(items, output, engine, progress=False)
    seconds = time.perf_counter() - start
    output.close()
    os.remove(path)
    if summary.done != len(items):
        raise RuntimeError(f'benchmark: {summary.done} of {len(items)} items done')
    return seconds, summary.outcomes


def serial_round(items):
    """Plan every item in this process; return (seconds, outcome counts) (the baseline)."""
    start = time.perf_counter()
    outcomes = collections.Counter(plan_item(item)['status'] for item in items)
    return time.perf_counter() - start, outcomes


def process_rounds(items, repeats, folder):
    """Return {workers: [(seconds, ok)]} of the process engine, 1 and 2 workers alternated."""
    rounds = {1: [], 2: []}
    with ProcessEngine(1) as one, ProcessEngine(2) as two:
        engines = {1: one, 2: two}
        for engine in engines.values():
            timed_round(engine, items, folder)  # warm-up
        for _ in range(repeats):
            for workers, engine in engines.items():
                rounds[workers].append(timed_round(engine, items, folder))
    return rounds


def ray_rounds(items, repeats, folder, workers):
    """Return ([(seconds, ok)], start-up s, shut-down s) of a local Ray with ``workers``."""
    start = time.perf_counter()
    engine = RayEngine(workers).__enter__()
    timed_round(engine, items[:workers], folder)  # the first tasks answered
    started = time.perf_counter() - start
    timed_round(engine, items, folder)  # warm-up
    rounds = [timed_round(engine, items, folder) for _ in range(repeats)]
    start = time.perf_counter()
    engine.close()
    return rounds, started, time.perf_counter() - start


def rate(rounds, count):
    """Return (items per second, grasps ok per second) of the median round."""
    seconds = float(np.median([s for s, _ in rounds]))
    ok = float(np.median([outcomes['ok'] for _, outcomes in rounds]))
    return count / seconds, ok / seconds


def outcomes_text(rounds):
    """Return the outcome counts of all rounds together, e.g. ``ok 3000``."""
    total = collections.Counter()
    for _, outcomes in rounds:
        total.update(outcomes)
    return ', '.join(f'{k} {v}' for k, v in sorted(total.items()))


def report_engine(name, rounds, count):
    """Print one engine's rates per worker count; return {workers: items/s}."""
    rates = {}
    for workers, values in sorted(rounds.items()):
        items_s, ok_s = rate(values, count)
        rates[workers] = items_s
        spread = [count / s for s, _ in values]
        print(f'{name:8s} {workers} worker(s): {items_s:7.1f} items/s '
              f'(rounds {min(spread):.1f}-{max(spread):.1f}), {ok_s / workers:7.1f} grasps/s '
              f'per worker; {outcomes_text(values)}')
    print(f'{name:8s} speed-up 1 -> 2 workers: {rates[2] / rates[1]:.2f}x')
    return rates


def main(argv=None):
    """Run the benchmark; return 0."""
    options = parse_args(argv)
    items = make_items(options.items, np.random.default_rng(options.seed))
    print(f'{options.items} items, {options.repeats} timed rounds each, '
          f'{os.cpu_count()} cores')
    serial_round(items)  # warm-up: imports, this process's mesh cache
    serial = [serial_round(items) for _ in range(options.repeats)]
    serial_rps, serial_ok = rate(serial, options.items)
    print(f'serial   in this process: {serial_rps:7.1f} items/s, {serial_ok:7.1f} grasps/s; '
          f'{outcomes_text(serial)}')
    machine = machine_speedup(options.repeats)
    print(f'machine  a pure-Python loop in 2 processes at once / in 1: {machine:.2f}x '
          f'(the ceiling of the speed-ups below; about 2 on 2 idle cores)')
    with tempfile.TemporaryDirectory() as folder:
        process = report_engine('process', process_rounds(items, options.repeats, folder),
                                options.items)
        line = (f'RESULT machine_speedup={machine:.2f} serial_rps={serial_rps:.1f} '
                f'process_1_rps={process[1]:.1f} process_2_rps={process[2]:.1f} '
                f'process_speedup={process[2] / process[1]:.2f}')
        if not options.no_ray:
            line += ' ' + ray_figures(items, options.repeats, folder)
    print(line)
    return 0


def ray_figures(items, repeats, folder):
    """Run and report the Ray rounds; return their part of the RESULT line."""
    rounds, starts, stops = {}, {}, {}
    for workers in (1, 2):
        rounds[workers], starts[workers], stops[workers] = ray_rounds(items, repeats, folder,
                                                                      workers)
    rates = report_engine('ray', rounds, len(items))
    for workers in (1, 2):
        print(f'ray      start-up with {workers} CPU(s): {starts[workers]:.2f} s (ray.init to '
              f'the first tasks answered), shut-down {stops[workers]:.2f} s')
    return (f'ray_1_rps={rates[1]:.1f} ray_2_rps={rates[2]:.1f} '
            f'ray_speedup={rates[2] / rates[1]:.2f} ray_start_s={starts[2]:.2f} '
            f'ray_shutdown_s={stops[2]:.2f}')


if __name__ == '__main__':
    sys.exit(main())
