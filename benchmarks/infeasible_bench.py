"""
Benchmark infeasibility proofs: requests whose free faces may admit no form-closure placement.

Problems: ``synthesis_bench``'s generated problems (a form-closure grasp with k free fingers,
1 to 3, so each is feasible to begin with), changed by one of three generator kinds along a
ladder of growing steps:

``mu``
    friction scaled down by 0.5, 0.3, 0.2, 0.1 and 0.05;
``normal``
    one convex free face turned about an axis in its plane through its centroid by 10, 20, 35,
    50, 70, 90, 115 and 140 degrees (the face's polygon, frame and normal turn together; its 2-D
    outline stays);
``contacts``
    every fixed contact moved within its face (a seeded direction per contact, clipped into the
    face) by 0.1, 0.2, 0.35, 0.5, 0.75, 1.0 and 1.5 of sqrt(face area).

A ladder stops at the first step whose vertex relaxation of the whole faces (the second
whole-face proof, ``context.relaxed_wrenches``) refutes closure, that step included: so every
ladder holds the steps just before the whole-face proof settles it, where infeasible problems that
only branch and prune can prove are. Each problem is solved by the default method with
``--budget`` seconds, twice in the same run: with branch and prune (``synthesis.prover``) and
without it (the whole-face proofs only, the baseline).

Prints, per generator kind and per number of free fingers: how the answers split (ok /
infeasible / no_solution), the infeasible ones proved by branch and prune, the share of the
problems not shown feasible that were proved (``infeasible / (infeasible + no_solution)``: a
lower bound of the share of infeasible problems proved, since a no_solution may be feasible),
the median time of the ``infeasible`` answers and the budget hits (answers after 0.95 of the
budget); then one machine-readable line ``RESULT proved=<count> proved_without=<count>
budget_hits=<count> budget_hits_without=<count> infeasible_median_ms=<ms>
proved_share=<fraction> proved_share_k12=<fraction> budget_hits_k12=<count>
infeasible_median_ms_k12=<ms> proved_by_prover=<count> proved_share_<kind>=<fraction>...``.

    python benchmarks/infeasible_bench.py [--problems 60] [--seed 11] [--budget 2.0]
"""

import argparse
from collections import Counter
from dataclasses import replace
import time

import numpy as np

from formclosure_core.closure.lp import reference_closure
from formclosure_core.problem import Contact
from formclosure_core.synthesis import context
from formclosure_core.synthesis.context import FreeFingers, relaxed_wrenches
from formclosure_core.synthesis.prover import Proof
from formclosure_core.synthesis.solve import solve
from formclosure_core.tolerances import DEFAULT_TOLERANCES
import synthesis_bench

FACTORS = (0.5, 0.3, 0.2, 0.1, 0.05)
ANGLES_DEG = (10.0, 20.0, 35.0, 50.0, 70.0, 90.0, 115.0, 140.0)
MOVES = (0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5)
KINDS = ('mu', 'normal', 'contacts')


def _no_prover(ctx, deadline):
    """The baseline: branch and prune switched off (it proves and finds nothing)."""
    return Proof('open', 0, 0, 0.0)


def turned_face(face, axis, angle):
    """
    Return a face turned by ``angle`` (radians) about ``axis`` (unit, in its plane) at its centroid.

    Frame, origin, normal and 3-D loops turn; the 2-D outline (and so ``G``, ``h``) stays.
    """
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    cross = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rotation = np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross
    centre = np.asarray(face.centroid, float)
    return replace(face, normal=rotation @ face.normal,
                   origin=centre + rotation @ (face.origin - centre),
                   axes=np.asarray(face.axes) @ rotation.T,
                   loops_3d=tuple(centre + (np.asarray(loop) - centre) @ rotation.T
                                  for loop in face.loops_3d))


def moved_contact(contact, face, direction, step):
    """Return a fixed contact moved by ``step`` (mesh units) along ``direction`` (2,), clipped."""
    lam = face.clip(np.asarray(contact.lam, float) + step * np.asarray(direction, float))
    return Contact(face.point(lam), face.inward_normal, face.index, lam, face.axes[0])


def ladder(problem, kind, rng):
    """Return the changed problems of one generator kind, step by step (see the docstring)."""
    if kind == 'mu':
        return [replace(problem, mu=problem.mu * factor) for factor in FACTORS]
    if kind == 'normal':
        convex = [i for i, face in enumerate(problem.free_faces) if face.is_convex]
        if not convex:
            return []
        index = int(rng.choice(convex))
        face = problem.free_faces[index]
        axis = np.asarray(face.axes)[:2].T @ rng.normal(size=2)  # in the face's plane
        steps = []
        for angle in ANGLES_DEG:
            faces = list(problem.free_faces)
            faces[index] = turned_face(face, axis, np.radians(angle))
            steps.append(replace(problem, free_faces=tuple(faces)))
        return steps
    faces = [problem.obj.faces[c.face] for c in problem.fixed_contacts]
    directions = [d / np.linalg.norm(d) for d in rng.normal(size=(len(faces), 2))]
    return [replace(problem, fixed_contacts=tuple(
        moved_contact(c, f, d, step * np.sqrt(f.area))
        for c, f, d in zip(problem.fixed_contacts, faces, directions))) for step in MOVES]


def whole_face_refutes(problem, tol=DEFAULT_TOLERANCES):
    """Return whether the vertex relaxation of the whole faces refutes closure."""
    verdict = reference_closure(relaxed_wrenches(problem, FreeFingers.from_faces(
        problem.free_faces)), tol)
    return verdict.rank < 6 or verdict.margin < -tol.agreement_band


def generate(problems, seed, budget):
    """Return (kind, Problem) of every ladder step kept (see the module docstring)."""
    rng = np.random.default_rng(seed)
    out = []
    for _, problem in problems:
        for kind in KINDS:
            for step in ladder(replace(problem, time_budget_s=budget), kind, rng):
                out.append((kind, step))
                if whole_face_refutes(step):
                    break
    return out


def answer_all(cases):
    """Return (kind, k, status, seconds, message) of every case."""
    rows = []
    for kind, problem in cases:
        start = time.perf_counter()
        result = solve(problem)
        rows.append((kind, problem.n_free, result.status.value, time.perf_counter() - start,
                     result.message))
    return rows


def tally(rows, budget):
    """Return the counts of some rows: a dict (see ``summary``)."""
    split = Counter(row[2] for row in rows)
    infeasible = [row[3] for row in rows if row[2] == 'infeasible']
    open_ = split['infeasible'] + split['no_solution']
    return {'n': len(rows), 'split': dict(split), 'proved': len(infeasible),
            'by_prover': sum('branch and prune' in row[4] for row in rows
                             if row[2] == 'infeasible'),
            'share': split['infeasible'] / open_ if open_ else float('nan'),
            'hits': sum(row[3] >= 0.95 * budget for row in rows),
            'median_ms': 1e3 * np.median(infeasible) if infeasible else float('nan'),
            'times': infeasible}


def summary(rows, budget):
    """Print the split per generator kind and k; return the tallies (all, k <= 2, per kind)."""
    for kind in KINDS:
        for k in sorted({row[1] for row in rows}):
            mine = tally([row for row in rows if row[0] == kind and row[1] == k], budget)
            if not mine['n']:
                continue
            print(f'  {kind:<8} k={k}: {mine["split"]}; proved {mine["proved"]} '
                  f'({mine["by_prover"]} by branch and prune), share {mine["share"]:.3f} of '
                  f'those not shown feasible; infeasible median {mine["median_ms"]:.1f} ms; '
                  f'{mine["hits"]} at the budget')
    overall = tally(rows, budget)
    low = tally([row for row in rows if row[1] <= 2], budget)
    kinds = {kind: tally([row for row in rows if row[0] == kind], budget) for kind in KINDS}
    return overall, low, kinds


def main(argv=None):
    """Run the benchmark and print the tables and the RESULT line."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--problems', type=int, default=60)
    parser.add_argument('--seed', type=int, default=11)
    parser.add_argument('--budget', type=float, default=2.0, help='time_budget_s per problem')
    args = parser.parse_args(argv)
    problems = synthesis_bench.generate(args.problems, args.seed, args.budget)
    cases = generate(problems, args.seed, args.budget)
    counts = Counter(kind for kind, _ in cases)
    print(f'{len(problems)} generated problems, {len(cases)} ladder steps ({dict(counts)}), seed '
          f'{args.seed}, budget {args.budget:g} s')
    solve(problems[0][1])  # warm-up
    print('with branch and prune:')
    overall, low, kinds = summary(answer_all(cases), args.budget)
    real = context.branch_and_prune
    context.branch_and_prune = _no_prover
    try:
        print('without (the whole-face proofs only):')
        without, _, _ = summary(answer_all(cases), args.budget)
    finally:
        context.branch_and_prune = real
    shares = ' '.join(f'proved_share_{kind}={kinds[kind]["share"]:.4f}' for kind in KINDS)
    print(f'RESULT proved={overall["proved"]} proved_without={without["proved"]} '
          f'budget_hits={overall["hits"]} budget_hits_without={without["hits"]} '
          f'infeasible_median_ms={overall["median_ms"]:.1f} '
          f'proved_share={overall["share"]:.4f} proved_share_k12={low["share"]:.4f} '
          f'budget_hits_k12={low["hits"]} infeasible_median_ms_k12={low["median_ms"]:.1f} '
          f'proved_by_prover={overall["by_prover"]} {shares}')


if __name__ == '__main__':
    main()
