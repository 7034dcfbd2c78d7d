"""
Benchmark the synthesis methods on generated problems that have a known witness.

With a fixed seed, each problem is made by sampling a form-closure grasp on a mesh (contacts at
random points of random faces, area-weighted, confirmed by the reference LP) and then freeing k of
its fingers (1 to 3) onto their faces: a placement is known to exist (the witness), any
form-closure placement counts as a success. Meshes: the examples (a cube, a 16-sided cylinder, a
non-convex L-block, an open (non-watertight) prism, a tetrahedron, a non-convex union of two
boxes). Times are per problem with the mesh already loaded (``synthesis.solve.solve``: search,
reference-LP confirmation and quality), by ``time.perf_counter``, after a warm-up.

Prints, for each method, the success rate, the median and 95th-percentile time, the median u,
then the paper-like cases (its Example 1 Cases I and II, Example 2; see test/test_synthesis.py for
how they were read) with their time split into search (the method without its reference tests),
confirm (every reference LP test, ``timings['reference_s']``) and quality (epsilon and u), with
two measures timed alongside in the same loop: the case's time in reference LP tests (a yardstick
for the machine's speed of the moment, which varies by 2x here) and the ratio to the default
method without its boundary descent (sampling and refinement only), then
the whole document path on ``examples/plan_cube.json`` (``documents.plan.plan`` with a warm
``MeshCache``: validation, problem, solve, result document), then the decomposition assets of
``test/fixtures/assets`` (CoACD output, 2 to 40 pieces) side by side: load time (the first
request on a file) and planning time (the same request with the object cached), and last one
machine-readable line: ``RESULT default_success=<fraction> default_median_ms=<ms>
default_p95_ms=<ms> paper_max_ms=<ms> plan_cube_ms=<ms> asset_load_median_ms=<ms>
asset_load_<N>pieces_ms=<ms> asset_plan_median_ms=<ms> hard_success=<fraction>
hard_median_ms=<ms> hard_p95_ms=<ms> regions_median_ms=<ms> no_regions_median_ms=<ms>
regions_added_ms=<ms> robust_success=<fraction> robust_median_ms=<ms>`` (N: the most pieces of a
fixture; ``hard_*``: the harder problems, ``generate_hard``, on the fixtures with 1 to 3 free
fingers, 4 to 8 edges, mu 0.2 to 1.0, reported by number of free fingers; ``regions_*``: the
default method on the generated problems with contact regions and, alternately, without them,
``regions_added_ms`` the median of the per-problem differences; ``robust_*``: the same problems
with the robust objective).

Contact models (``run_models_pair``, also alone with ``--models-only``): the same generated
problems as point contacts and with every contact soft (torsional friction ``SOFT_GAMMA`` L, each
pyramid edge with +-torsion: twice the columns), solved alternately by the default method;
and with every free finger frictionless (``Problem.free_models``; the fixed contacts stay point
contacts), in turn; prints success, medians and the median per-problem soft/point and
frictionless/point time ratios, then the line ``RESULT models soft_success=<fraction>
soft_median_ms=<ms> point_median_ms=<ms> soft_vs_point=<ratio> frictionless_free_ok=<fraction>
frictionless_free_median_ms=<ms> frictionless_free_vs_point=<ratio>``. A witness of the point
problem is one of the soft problem (the soft set contains the point set), so every soft problem
is solvable; the frictionless fingers' problems need not be (their ok and infeasible fractions).

    python benchmarks/synthesis_bench.py [--problems 240] [--seed 7] [--budget 1.0]
                                         [--methods default,search,potential] [--repeats 20]
                                         [--models-only]
"""

import argparse
from dataclasses import replace
import json
import os
from pathlib import Path
import sys
import time

import numpy as np

from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.wrench import wrench_matrix
from formclosure_core.documents.plan import plan
from formclosure_core.geometry.mesh_cache import MeshCache
from formclosure_core.geometry.object_model import load_object
from formclosure_core.problem import Contact, ContactModel, Problem, Status
from formclosure_core.synthesis.context import prepare
from formclosure_core.synthesis.solve import solve
from formclosure_core.tolerances import DEFAULT_TOLERANCES

# the decomposition fixtures and the request built on them are the tests' (one definition)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
from asset_cases import largest_faces_request  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# CoACD decompositions (test/fixtures/make_assets.py makes them)
ASSETS = ROOT / 'test' / 'fixtures' / 'assets'
MESHES = ('cube.obj', 'cylinder.stl', 'l_block.obj', 'prism_open.stl', 'tetrahedron.off',
          'two_boxes_overlap.obj')
# Witness contacts keep this fraction of sqrt(face area) from the face's edges.
WITNESS_INSET = 0.05
WITNESS_TRIES = 400
# Soft contacts' torsional friction in the contact-model section, a fraction of L.
SOFT_GAMMA = 0.05


def point_in_face(face, rng, inset_fraction=WITNESS_INSET):
    """Return a uniform random lam inside a face, inset from its edges (rejection sampling)."""
    outer = np.asarray(face.loops_2d[0])
    low, high = outer.min(axis=0), outer.max(axis=0)
    for _ in range(1000):
        lam = rng.uniform(low, high)
        if face.contains(lam, inset_fraction * np.sqrt(face.area)):
            return lam
    return face.lam(face.centroid)


def contact_on(face, lam):
    """Return the Contact of a finger at ``lam`` on ``face``."""
    return Contact(face.point(lam), face.inward_normal, face.index, lam, face.axes[0])


def witness_grasp(obj, rng, n, mu, m, tol=DEFAULT_TOLERANCES):
    """Return n contacts forming a form-closure grasp (reference LP), or None after many tries."""
    areas = np.array([face.area for face in obj.faces])
    for _ in range(WITNESS_TRIES):
        faces = [obj.faces[i] for i in rng.choice(len(areas), n, p=areas / areas.sum())]
        contacts = [contact_on(face, point_in_face(face, rng)) for face in faces]
        W = wrench_matrix([c.position for c in contacts], [c.inward_normal for c in contacts],
                          mu, m, obj.center_of_mass, obj.characteristic_length,
                          [c.first_tangent for c in contacts])
        if reference_closure(W, tol).form_closure:
            return contacts
    return None


def witness_problem(obj, rng, k, method, budget, tol=DEFAULT_TOLERANCES, mu_range=(0.3, 0.8),
                    edges=(4, 6, 8)):
    """
    Return a generated ``Problem`` with k free fingers and a known witness, or None.

    Returns
    -------
    (Problem, witness lam (2k,)) or None

    """
    n = k + int(rng.integers(1, 4))
    mu = float(rng.uniform(*mu_range))
    m = int(rng.choice(edges))
    contacts = witness_grasp(obj, rng, max(n, 3), mu, m, tol)
    if contacts is None:
        return None
    free = np.sort(rng.choice(len(contacts), k, replace=False))
    fixed = tuple(c for i, c in enumerate(contacts) if i not in set(free))
    objective = 'centroid' if rng.random() < 0.5 else 'com_projection'
    problem = Problem(obj, fixed, tuple(obj.faces[contacts[i].face] for i in free), mu, m,
                      method, objective, budget)
    return problem, np.concatenate([contacts[i].lam for i in free])


def generate(count, seed, budget):
    """Return ``count`` (mesh name, Problem) pairs, generated with ``default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    objects = {name: load_object(ROOT / 'examples' / name) for name in MESHES}
    problems = []
    while len(problems) < count:
        name = MESHES[len(problems) % len(MESHES)]
        made = witness_problem(objects[name], rng, 1 + len(problems) % 3, 'default', budget)
        if made is not None:
            problems.append((name, made[0]))
    return problems


def generate_hard(count, seed, budget):
    """
    Return ``count`` (asset name, Problem) pairs on the decomposition fixtures (``ASSETS``).

    The harder set: real-object meshes with tens to thousands of faces, 1 to 3 free fingers,
    4 to 8 pyramid edges, mu uniform in [0.2, 1.0]; every problem has a witness.
    """
    rng = np.random.default_rng(seed)
    objects = {path.stem: load_object(path) for path in sorted(ASSETS.glob('*_coacd.obj'))}
    names = sorted(objects)
    problems = []
    while len(problems) < count:
        name = names[len(problems) % len(names)]
        made = witness_problem(objects[name], rng, 1 + len(problems) % 3, 'default', budget,
                               mu_range=(0.2, 1.0), edges=(4, 5, 6, 7, 8))
        if made is not None:
            problems.append((name, made[0]))
    return problems


def run(problems, method):
    """Solve every problem with ``method``; return (successes, times (s), u of successes)."""
    solve(replace(problems[0][1], method=method))  # warm-up (imports, caches)
    ok, times, u = [], [], []
    for _, problem in problems:
        problem = replace(problem, method=method)
        start = time.perf_counter()
        result = solve(problem)
        times.append(time.perf_counter() - start)
        ok.append(result.status is Status.OK)
        if result.status is Status.OK:
            u.append(result.quality.u)
    return np.array(ok), np.array(times), np.array(u)


def run_regions_pair(problems):
    """
    Solve every problem with and without contact regions, alternately; return both time arrays.

    Without: ``Problem.contact_regions`` False, so that the answer's quality takes the path it
    took before regions existed (Qhull through ``epsilon_quality``).
    """
    solve(problems[0][1])
    with_regions, without = [], []
    for _, problem in problems:
        for timed, regions in ((with_regions, True), (without, False)):
            asked = replace(problem, contact_regions=regions)
            start = time.perf_counter()
            solve(asked)
            timed.append(time.perf_counter() - start)
    return np.array(with_regions), np.array(without)


def run_robust(problems):
    """Solve every problem with the robust objective; return (ok, times, smallest free slip / L)."""
    ok, times, slip = [], [], []
    for _, problem in problems:
        problem = replace(problem, objective='robust')
        start = time.perf_counter()
        result = solve(problem)
        times.append(time.perf_counter() - start)
        ok.append(result.status is Status.OK)
        if result.status is Status.OK:
            radii = result.regions.slip_radii(result.fixed_count)
            slip.append(float(np.min(radii)) / float(problem.obj.characteristic_length))
    return np.array(ok), np.array(times), np.array(slip)


def soft_version(problem, gamma):
    """Return ``problem`` with every contact (fixed and free) soft, torsional friction gamma."""
    model = ContactModel('soft', gamma)
    fixed = tuple(replace(c, model=model) for c in problem.fixed_contacts)
    return replace(problem, fixed_contacts=fixed, contact_model=model)


def frictionless_fingers_version(problem):
    """Return ``problem`` with every free finger frictionless (its own model), the rest kept."""
    return replace(problem, free_models=(ContactModel('frictionless'),) * problem.n_free)


def run_models_pair(problems):
    """
    Solve every problem as point contacts, as soft contacts and with frictionless free fingers.

    In turn for each problem; print and return the figures. The frictionless free fingers
    (``Problem.free_models``: 1 column each beside the fixed contacts' m) are not always
    solvable: their success is the fraction planned ``ok``, with the fraction proved
    ``infeasible`` beside it.

    Returns
    -------
    (soft ok (n,) bool, soft times (n,), point times (n,)) in seconds

    """
    pairs = [(problem, soft_version(problem, SOFT_GAMMA * problem.obj.characteristic_length),
              frictionless_fingers_version(problem)) for _, problem in problems]
    solve(pairs[0][1])  # warm-up
    solve(pairs[0][2])
    soft_ok, soft_times, point_times = [], [], []
    bare_status, bare_times = [], []
    for point, soft, bare in pairs:
        for timed, problem in ((point_times, point), (soft_times, soft), (bare_times, bare)):
            start = time.perf_counter()
            result = solve(problem)
            timed.append(time.perf_counter() - start)
            if problem is soft:
                soft_ok.append(result.status is Status.OK)
            if problem is bare:
                bare_status.append(result.status)
    soft_ok, soft_times, point_times = map(np.array, (soft_ok, soft_times, point_times))
    bare_times = np.array(bare_times)
    bare_ok = np.array([status is Status.OK for status in bare_status])
    bare_infeasible = np.array([status is Status.INFEASIBLE for status in bare_status])
    bare_ratio = float(np.median(bare_times / point_times))
    ratio = float(np.median(soft_times / point_times))
    print(f'contact models (default method, {len(pairs)} problems as point and as soft contacts, '
          f'gamma {SOFT_GAMMA} L, alternately): soft success {soft_ok.mean():.3f}, median '
          f'{1e3 * np.median(soft_times):.2f} ms (p95 {1e3 * np.percentile(soft_times, 95):.2f}) '
          f'against point {1e3 * np.median(point_times):.2f} ms (p95 '
          f'{1e3 * np.percentile(point_times, 95):.2f}); median soft / point per problem '
          f'{ratio:.2f}')
    print(f'  frictionless free fingers (fixed contacts as point contacts): ok '
          f'{bare_ok.mean():.3f}, infeasible {bare_infeasible.mean():.3f}, median '
          f'{1e3 * np.median(bare_times):.2f} ms (p95 {1e3 * np.percentile(bare_times, 95):.2f});'
          f' median frictionless / point per problem {bare_ratio:.2f}')
    print(f'RESULT models soft_success={soft_ok.mean():.4f} '
          f'soft_median_ms={1e3 * np.median(soft_times):.2f} '
          f'point_median_ms={1e3 * np.median(point_times):.2f} soft_vs_point={ratio:.2f} '
          f'frictionless_free_ok={bare_ok.mean():.4f} '
          f'frictionless_free_median_ms={1e3 * np.median(bare_times):.2f} '
          f'frictionless_free_vs_point={bare_ratio:.2f}')
    return soft_ok, soft_times, point_times


def paper_cases():
    """Return the paper-like problems (name, Problem) as read in test/test_synthesis.py."""
    cube = load_object(ROOT / 'examples' / 'cube.obj', 2.0)
    tetra = load_object(ROOT / 'examples' / 'tetrahedron.off')
    cases = []
    for name, fixed in (('example1_case1', ((2, 0, 0), (0, 2, 0), (0, 0, 2))),
                        ('example1_case2', ((2, 1.5, 1.5), (0.2, 2, -1.5), (-0.5, -0.5, 2)))):
        contacts = tuple(_fixed(cube, p) for p in fixed)
        face = cube.select_face({'normal': [0, -1, 0], 'point': [0, -2, 0]})
        cases.append((name, Problem(cube, contacts, (face,), 0.3, 8, 'default',
                                    'com_projection', 1.0)))
    contacts = tuple(_fixed(tetra, p) for p in ((0.5, 2.0, 0.0), (0.0, 0.6, 2.0),
                                                (1.2, 1.2, 0.6)))
    face = tetra.select_face({'normal': [0, -1, 0], 'point': [1, 0, 1]})
    cases.append(('example2_case1', Problem(tetra, contacts, (face,), 0.6, 8, 'default',
                                            'com_projection', 1.0)))
    return cases


def _fixed(obj, position):
    _, _, index = obj.closest_point(np.asarray(position, float)[None, :])
    face = obj.faces[int(index[0])]
    return Contact(np.asarray(position, float), face.inward_normal, face.index,
                   face.lam(position), face.axes[0])


def time_paper_case(problem, repeats):
    """
    Return (result, median total ms, median [search, confirm, quality] ms, median LP ms,
    median sampling-only ms) of ``solve``.

    Search is the method and the confirmation without their reference LP tests, confirm is the
    reference tests (``timings['reference_s']``, the start's test included), quality is
    ``timings['quality_s']``. Interleaved with each solve, in the same loop so that the machine's
    speed of the moment weighs on all alike: one reference LP test at the start (a yardstick) and
    the same case without the boundary descent (``descent_steps`` 0, the default method of
    before it: sampling and refinement only).
    """
    baseline = replace(problem, options={'descent_steps': 0})
    ctx = prepare(problem)
    W = ctx.rebuilt_wrenches(ctx.start)
    solve(problem)
    solve(baseline)
    times, parts, lp, sampled = [], [], [], []
    for _ in range(repeats):
        start = time.perf_counter()
        result = solve(problem)
        times.append(time.perf_counter() - start)
        t = result.timings
        parts.append([t['solve_s'] + t['verify_s'] - t['reference_s'], t['reference_s'],
                      t.get('quality_s', 0.0)])
        start = time.perf_counter()
        reference_closure(W)
        lp.append(time.perf_counter() - start)
        start = time.perf_counter()
        solve(baseline)
        sampled.append(time.perf_counter() - start)
    return (result, 1e3 * np.median(times), 1e3 * np.median(parts, axis=0),
            1e3 * np.median(lp), 1e3 * np.median(sampled))


def time_plan_cube(repeats):
    """Return (status, median ms) of ``documents.plan.plan`` on ``examples/plan_cube.json``."""
    document = json.loads((ROOT / 'examples' / 'plan_cube.json').read_text())
    cache = MeshCache()
    here = os.getcwd()
    os.chdir(ROOT)  # the example's mesh path is relative to the repository root
    try:
        plan(document, mesh_loader=cache.load)
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            answer = plan(document, mesh_loader=cache.load)
            times.append(time.perf_counter() - start)
    finally:
        os.chdir(here)
    return answer['status'], 1e3 * np.median(times)


def time_assets(repeats):
    """
    Return, per decomposition fixture, (name, pieces, triangles, load ms, plan ms, status).

    Load: the first request on the file with a fresh ``MeshCache`` (its ``timings['load_s']``),
    median of ``repeats`` fresh caches. Plan: the same request with the object cached (the whole
    ``plan``, load included, which is then a cache lookup), median of ``repeats``.
    """
    rows = []
    for path in sorted(ASSETS.glob('*_coacd.obj')):
        request = largest_faces_request(load_object(path), path)
        loads = []
        for _ in range(repeats):
            answer = plan(request, mesh_loader=MeshCache().load)
            loads.append(answer['timings']['load_s'])
        cache = MeshCache()
        plan(request, mesh_loader=cache.load)
        plans = []
        for _ in range(repeats):
            start = time.perf_counter()
            answer = plan(request, mesh_loader=cache.load)
            plans.append(time.perf_counter() - start)
        model = cache.load(path)
        rows.append((path.stem, model.body.pieces, int(sum(1 for _ in open(path)
                                                        if _.startswith('f '))),
                     1e3 * np.median(loads), 1e3 * np.median(plans), answer['status']))
    return rows


def _row(name, ok, times, u):
    median_u = f'{np.median(u):10.4f}' if len(u) else f'{"-":>10}'
    return (f'{name:<12} {ok.mean():8.3f} {1e3 * np.median(times):11.2f} '
            f'{1e3 * np.percentile(times, 95):9.2f} {median_u}')


def main(argv=None):
    """Run the benchmark and print the table and the RESULT line."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--problems', type=int, default=240)
    parser.add_argument('--hard', type=int, default=120,
                        help='problems on the decomposition fixtures (the harder set)')
    parser.add_argument('--seed', type=int, default=7)
    parser.add_argument('--budget', type=float, default=1.0, help='time_budget_s per problem')
    parser.add_argument('--methods', default='default,search,potential')
    parser.add_argument('--repeats', type=int, default=20,
                        help='timed solves per paper-like case and plans of plan_cube.json')
    parser.add_argument('--models-only', action='store_true',
                        help='run only the contact-model section (soft beside point contacts)')
    args = parser.parse_args(argv)
    problems = generate(args.problems, args.seed, args.budget)
    if args.models_only:
        run_models_pair(problems)
        return
    print(f'{len(problems)} problems with a witness over {len(MESHES)} meshes, seed {args.seed}, '
          f'budget {args.budget:g} s')
    print(f'{"method":<12} {"success":>8} {"median ms":>11} {"p95 ms":>9} {"median u":>10}')
    results = {}
    for method in args.methods.split(','):
        results[method] = run(problems, method)
        print(_row(method, *results[method]), flush=True)
    print(f'paper-like cases (default method; ms per case, median of {args.repeats}; search = '
          'method without reference tests, confirm = reference LP tests, quality = epsilon '
          '(Qhull) and u; LP = one reference LP test, timed alongside; ratio = sampling only '
          '(descent_steps 0) / default, timed alongside):')
    paper_ms = []
    for name, problem in paper_cases():
        result, total, (search, confirm, quality), lp, sampled = time_paper_case(problem,
                                                                               args.repeats)
        paper_ms.append(total)
        print(f'  {name:<16} {result.status.value:<4} {total:7.2f} ms '
              f'(search {search:.2f}, confirm {confirm:.2f}, quality {quality:.2f} ms; '
              f'{result.search.closure_evaluations} placements tested; u {result.quality.u:.4f}) '
              f'= {total / lp:.1f} LPs of {lp:.2f} ms; ratio {sampled / total:.2f}')
    status, plan_ms = time_plan_cube(args.repeats)
    print(f'plan() on examples/plan_cube.json (warm mesh cache, median of {args.repeats}): '
          f'{status}, {plan_ms:.2f} ms = {1e3 / plan_ms:.0f} requests/s in-process')
    assets = time_assets(max(3, args.repeats // 4))
    print('decomposition assets (load = first request, fresh cache; plan = the same request, '
          'object cached; medians):')
    for name, pieces, triangles, load_ms, plan_ms_asset, status in assets:
        print(f'  {name:<18} {pieces:3d} pieces {triangles:5d} triangles  load {load_ms:8.2f} ms  '
              f'plan {plan_ms_asset:7.2f} ms  {status}')
    largest = max(assets, key=lambda row: row[1])
    hard = generate_hard(args.hard, args.seed, args.budget)
    hard_ok, hard_times, _ = run(hard, 'default')
    print(f'harder problems ({len(hard)} on the decomposition fixtures, mesh cached, default '
          'method; 1-3 free fingers, 4-8 edges, mu 0.2-1.0):')
    for k in (1, 2, 3):
        mine = np.array([problem.n_free == k for _, problem in hard])
        print(f'  k={k}: {np.count_nonzero(mine)} problems, success {hard_ok[mine].mean():.3f}, '
              f'median {1e3 * np.median(hard_times[mine]):.2f} ms, '
              f'p95 {1e3 * np.percentile(hard_times[mine], 95):.2f} ms')
    timed_with, timed_without = run_regions_pair(problems)
    added = timed_with - timed_without
    print(f'contact regions (default method, the same problems with and without, alternately): '
          f'median {1e3 * np.median(timed_with):.2f} ms with, {1e3 * np.median(timed_without):.2f} '
          f'ms without; median difference per problem {1e3 * np.median(added):.2f} ms')
    robust_ok, robust_times, robust_slip = run_robust(problems)
    print(f'objective robust: success {robust_ok.mean():.3f}, median '
          f'{1e3 * np.median(robust_times):.2f} ms, p95 {1e3 * np.percentile(robust_times, 95):.2f} '
          f'ms; smallest free slip radius / L: median {np.median(robust_slip):.4f}')
    run_models_pair(problems)
    ok, times, _ = results.get('default', run(problems, 'default'))
    print(f'RESULT default_success={ok.mean():.4f} default_median_ms={1e3 * np.median(times):.2f} '
          f'default_p95_ms={1e3 * np.percentile(times, 95):.2f} '
          f'paper_max_ms={max(paper_ms):.2f} plan_cube_ms={plan_ms:.2f} '
          f'asset_load_median_ms={np.median([row[3] for row in assets]):.2f} '
          f'asset_load_{largest[1]}pieces_ms={largest[3]:.2f} '
          f'asset_plan_median_ms={np.median([row[4] for row in assets]):.2f} '
          f'hard_success={hard_ok.mean():.4f} hard_median_ms={1e3 * np.median(hard_times):.2f} '
          f'hard_p95_ms={1e3 * np.percentile(hard_times, 95):.2f} '
          f'regions_median_ms={1e3 * np.median(timed_with):.2f} '
          f'no_regions_median_ms={1e3 * np.median(timed_without):.2f} '
          f'regions_added_ms={1e3 * np.median(added):.2f} '
          f'robust_success={robust_ok.mean():.4f} '
          f'robust_median_ms={1e3 * np.median(robust_times):.2f}')


if __name__ == '__main__':
    main()
