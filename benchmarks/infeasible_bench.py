"""
Benchmark infeasibility proofs: requests whose free faces may admit no form-closure placement.

Problems: ``synthesis_bench``'s generated problems (a form-closure grasp with k free fingers,
1 to 3), each with its friction coefficient scaled down by 0.5, 0.3, 0.2, 0.1 and 0.05, which
makes many of them infeasible. Each is solved by the default method with ``--budget`` seconds,
twice in the same run: with branch and prune (``synthesis.prover``) and without it (the two
whole-face proofs only, the baseline). Prints, per number of free fingers, how the answers split
(ok / infeasible / no_solution), how many ran into the budget, and the median time of the
``infeasible`` answers, then one machine-readable line
``RESULT proved=<count> proved_without=<count> budget_hits=<count> budget_hits_without=<count>
infeasible_median_ms=<ms>``.

    python benchmarks/infeasible_bench.py [--problems 60] [--seed 11] [--budget 2.0]
"""

import argparse
from collections import Counter
from dataclasses import replace
import time

import numpy as np

from formclosure_core.synthesis import context
from formclosure_core.synthesis.prover import Proof
from formclosure_core.synthesis.solve import solve
import synthesis_bench

FACTORS = (0.5, 0.3, 0.2, 0.1, 0.05)


def _no_prover(ctx, deadline):
    """The baseline: branch and prune switched off (it proves and finds nothing)."""
    return Proof('open', 0, 0, 0.0)


def answer_all(problems, budget):
    """Return (k, status, seconds, message) of every problem and factor."""
    rows = []
    for _, problem in problems:
        for factor in FACTORS:
            weak = replace(problem, mu=problem.mu * factor, time_budget_s=budget)
            start = time.perf_counter()
            result = solve(weak)
            rows.append((weak.n_free, result.status.value, time.perf_counter() - start,
                         result.message))
    return rows


def summary(rows, budget):
    """Print the split per k; return (proved, budget hits, infeasible times)."""
    proved, hits, times = 0, 0, []
    for k in sorted({row[0] for row in rows}):
        mine = [row for row in rows if row[0] == k]
        split = Counter(row[1] for row in mine)
        at_budget = sum(row[2] >= 0.95 * budget for row in mine)
        infeasible = [row[2] for row in mine if row[1] == 'infeasible']
        by_prover = sum('branch and prune' in row[3] for row in mine if row[1] == 'infeasible')
        median = f'{1e3 * np.median(infeasible):.1f} ms' if infeasible else '-'
        print(f'  k={k}: {dict(split)}; {at_budget} at the budget; infeasible median {median} '
              f'({by_prover} proved by branch and prune)')
        proved += len(infeasible)
        hits += at_budget
        times += infeasible
    return proved, hits, times


def main(argv=None):
    """Run the benchmark and print the tables and the RESULT line."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--problems', type=int, default=60)
    parser.add_argument('--seed', type=int, default=11)
    parser.add_argument('--budget', type=float, default=2.0, help='time_budget_s per problem')
    args = parser.parse_args(argv)
    problems = synthesis_bench.generate(args.problems, args.seed, args.budget)
    print(f'{len(problems)} generated problems x {len(FACTORS)} friction factors, seed '
          f'{args.seed}, budget {args.budget:g} s')
    solve(problems[0][1])  # warm-up
    print('with branch and prune:')
    proved, hits, times = summary(answer_all(problems, args.budget), args.budget)
    real = context.branch_and_prune
    context.branch_and_prune = _no_prover
    try:
        print('without (the whole-face proofs only):')
        proved_without, hits_without, _ = summary(answer_all(problems, args.budget), args.budget)
    finally:
        context.branch_and_prune = real
    median = 1e3 * np.median(times) if times else float('nan')
    print(f'RESULT proved={proved} proved_without={proved_without} budget_hits={hits} '
          f'budget_hits_without={hits_without} infeasible_median_ms={median:.1f}')


if __name__ == '__main__':
    main()
