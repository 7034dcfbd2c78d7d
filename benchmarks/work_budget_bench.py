"""
How much work (``formclosure_core.budget`` units) generate items need, and how fast it is done.

Plans ``formclosure generate``-like requests (three free fingers from scratch, 1 and 4 grasps, at
mu 0.5 and 0.05) on the bundled examples and ``benchmarks/objects``, with the time budget alone
(``work_budget`` null, ``--time-budget`` seconds), in this process, each object loaded once
first. For every item it prints the units spent (``face_choice.work_units``), whether the time
budget ended it, and its CPU time (``time.process_time``, which a busy machine inflates less than
the wall clock); then the units that the items the clock did not stop needed (median, p90, max)
and the units per CPU second of the items the clock stopped (median, min, max). The default work
budget of batch items (``documents.batch.WORK_UNITS_PER_SECOND``) is chosen from these.

With ``--work-budget W`` the items run as batch items do (``work_budget`` W, the safety net on
the CPU clock) and the summary counts what ended them: their own end, the work budget, or the
safety net (the time budget, on CPU time; such an item is the one whose answer may depend on
the machine).

    python benchmarks/work_budget_bench.py [--time-budget 1.0] [--work-budget W]
        [--objects GLOB ...]
"""

import argparse
import collections
import glob
import os
from pathlib import Path
import time

import numpy as np

from formclosure_core.budget import safety_clock
from formclosure_core.documents.generate import object_request
from formclosure_core.documents.plan import plan

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OBJECTS = [str(ROOT / 'examples' / f'*.{suffix}') for suffix in ('obj', 'stl', 'off',
                                                                         'urdf')]
DEFAULT_OBJECTS.append(str(ROOT / 'benchmarks' / 'objects' / '*.obj'))
SETTINGS = [(grasps, mu) for grasps in (1, 4) for mu in (0.5, 0.05)]


def measure(path, grasps, mu, seconds, work=None):
    """Return (status, units, ended_by, cpu_s) of one item, its object already loaded."""
    request = object_request(path, 3, grasps, {'time_budget_s': seconds, 'work_budget': work,
                                               'friction_coefficient': mu})
    plan(request)  # loads the object (cached after)
    begin = time.process_time()
    with safety_clock(time.process_time if work is not None else time.perf_counter):
        result = plan(request)
    cpu = time.process_time() - begin
    choice = result['face_choice']
    ended = ''
    if choice['budget_exhausted']:
        ended = 'work' if 'the work budget ended' in result['message'] else 'time'
    return result['status'], choice['work_units'], ended, cpu


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--time-budget', type=float, default=1.0)
    parser.add_argument('--work-budget', type=int, default=None)
    parser.add_argument('--objects', nargs='*', default=DEFAULT_OBJECTS)
    args = parser.parse_args()
    paths = sorted({p for pattern in args.objects for p in glob.glob(pattern)})
    needs, rates, ends = [], [], collections.Counter()
    print(f'{"object":28s} {"G":>2s} {"mu":>5s} {"status":12s} {"units":>6s} {"ended":>5s} '
          f'{"cpu_s":>6s} {"units/cpu_s":>11s}')
    for path in paths:
        for grasps, mu in SETTINGS:
            status, units, ended, cpu = measure(path, grasps, mu, args.time_budget,
                                                args.work_budget)
            ends[ended or 'itself'] += 1
            (rates if ended == 'time' else needs).append(units / cpu if ended == 'time'
                                                         else units)
            print(f'{os.path.basename(path):28s} {grasps:2d} {mu:5.2f} {status:12s} {units:6d} '
                  f'{ended:>5s} {cpu:6.3f} {units / cpu:11.0f}', flush=True)
    print(f'ended by: {dict(ends)}')
    if needs:
        print(f'items the clock did not stop (work-ended ones included): {len(needs)}; units '
              f'median {np.median(needs):.0f}, p90 {np.percentile(needs, 90):.0f}, '
              f'max {max(needs)}')
    if rates:
        print(f'items the clock stopped: {len(rates)}; units per CPU second median '
              f'{np.median(rates):.0f}, min {min(rates):.0f}, max {max(rates):.0f}')


if __name__ == '__main__':
    main()
