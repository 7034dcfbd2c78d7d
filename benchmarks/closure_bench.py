"""
Benchmark the form-closure tests against each other on the same grasps.

Grasps: 4 contacts x 8 pyramid edges (N = 32), contacts at random points of random faces of a box
and of a random convex polyhedron (half each), mu uniform in [0.3, 1.0], so that a good fraction
is form-closure. Methods, all on the same wrench matrices:

- batched: ``closure.batched.batched_closure`` on the whole stack in one call;
- lp: ``closure.lp.reference_closure`` (HiGHS through highspy), one call per grasp;
- hull: ``quality.hull_closure`` (scipy Qhull), one call per grasp;
- paper: ``closure.paper.paper_closure`` (the paper's reduction), one call per grasp, when that
  module exists.

Each method runs once on a few grasps (warm-up), then in ``--repeats`` rounds on all of them,
every round running each method in turn (the batched test, which takes well under a second,
``BATCHED_REPEAT_FACTOR`` times per round). Interleaving spreads every method's runs over the
whole benchmark, so that all of them meet the same load from other processes: timed in one
block, the batched test's half second can fall into a single burst of load while the LP's
seconds average over it (with one block per method, five consecutive runs on a quiet machine
gave ratios from 90 to 160). The
median wall time (``time.perf_counter``) of each method gives tests per second. Prints the
rates, their ratios
to the LP, the agreement counts against the LP, the largest difference between the batched and
the LP margins; then the mixed stacks (``mixed_stacks``: every shape of 3 to 6 contacts x 4 to 8
edges, 150 grasps each, one batched call per stack, and ``padded``: ``batched_closure_stacks``,
the stacks padded to widths of multiples of 10 columns, one call per width; the ratios are the
faster one's) against the peers a user would pick, run in
turn in the same rounds: the reference LP, a per-grasp ``scipy.optimize.linprog`` (HiGHS, the
margin LP in its plainest form: ``linprog_closure``) and a per-grasp ``scipy.spatial.ConvexHull``
test (``qhull_closure``), with their agreement counts; the load averages
(``os.getloadavg``) before and after (the ratios depend on what else the machine runs), and last
a machine-readable line ``RESULT batched_vs_lp=<ratio> paper_vs_lp=<ratio>
batched_vs_linprog=<ratio> batched_vs_qhull=<ratio> mixed_batched_vs_lp=<ratio>`` (the last
three on the mixed stacks).

Contact models (``run_models``, also alone with ``--models-only``): the same grasps (4 contacts x 8
edges) as point contacts (N = 32) and as soft contacts (N = 64: each edge with +-torsion,
``closure.contact_model``, gamma = ``SOFT_GAMMA`` L), and as many grasps of 8 frictionless
contacts (N = 8; fewer than 7 are never closure), the batched test on each stack and the
reference LP per grasp, interleaved; prints tests/s, the soft/point and frictionless/point time
ratios and the line ``RESULT models soft_vs_point_batched=<ratio> soft_vs_point_lp=<ratio>
frictionless_vs_point_batched=<ratio> frictionless_vs_point_lp=<ratio>``.

Run from the project root: ``python benchmarks/closure_bench.py [--grasps N] [--seed S]``.
"""

import argparse
import importlib
import os
import time

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, QhullError

from formclosure_core.closure.batched import batched_closure, batched_closure_stacks
from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.quality import hull_closure
from formclosure_core.closure.wrench import model_wrench_matrix, wrench_matrix
from formclosure_core.problem import ContactModel
from formclosure_core.tolerances import DEFAULT_TOLERANCES

CONTACTS = 4
EDGES = 8
MU_RANGE = (0.3, 1.0)
WARMUP_GRASPS = 10
BATCHED_REPEAT_FACTOR = 10
BOX_HALF_EXTENTS = np.array([1.0, 0.6, 0.4])
POLYHEDRON_POINTS = 14
# The mixed stacks: every shape of 3 to 6 contacts x 4 to 8 edges, this many grasps each.
MIXED_CONTACTS = (3, 4, 5, 6)
MIXED_EDGES = (4, 5, 6, 7, 8)
MIXED_PER_SHAPE = 150
# Soft contacts' torsional friction in the contact-model section, a fraction of L.
SOFT_GAMMA = 0.05
# Frictionless grasps need 7 contacts at least (one column each): their stack has this many.
FRICTIONLESS_CONTACTS = 8


def parse_args(argv=None):
    """Return the command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--grasps', type=int, default=1500, help='number of grasps (B)')
    parser.add_argument('--seed', type=int, default=20240607, help='random seed')
    parser.add_argument('--repeats', type=int, default=3, help='timed repeats per method')
    parser.add_argument('--models-only', action='store_true',
                        help='run only the contact-model section (soft beside point contacts)')
    return parser.parse_args(argv)


def box_vertices():
    """Return the 8 vertices (8, 3) of a box centred at the origin."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return signs * BOX_HALF_EXTENTS


def random_grasps(rng, vertices, count, contacts=CONTACTS, edges=EDGES):
    """
    Return wrench matrices (count, 6, contacts * edges) of random grasps on a convex hull.

    Each contact picks a hull triangle with probability proportional to its area and a uniform
    point in it; its inward normal is minus the facet's outward normal. Centre of mass: the mean
    vertex; L: the largest vertex distance from it.
    """
    positions, normals, center, length, mus = random_contacts(rng, vertices, count, contacts)
    return np.stack([wrench_matrix(p, n, mu, edges, center, length)
                     for p, n, mu in zip(positions, normals, mus)])


def random_contacts(rng, vertices, count, contacts):
    """Return (positions, inward normals, centre, L, mus) of ``random_grasps``'s grasps."""
    hull = ConvexHull(vertices)
    tri = vertices[hull.simplices]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    pick = rng.choice(len(tri), size=(count, contacts), p=area / area.sum())
    u = rng.random((count, contacts, 2))
    u = np.where(u.sum(axis=-1, keepdims=True) > 1.0, 1.0 - u, u)
    t = tri[pick]
    positions = (t[..., 0, :] + u[..., :1] * (t[..., 1, :] - t[..., 0, :])
                 + u[..., 1:] * (t[..., 2, :] - t[..., 0, :]))
    normals = -hull.equations[pick, :3]
    center = vertices.mean(axis=0)
    length = float(np.max(np.linalg.norm(vertices - center, axis=1)))
    mus = rng.uniform(*MU_RANGE, size=count)
    return positions, normals, center, length, mus


def sample_grasps(count, seed):
    """Return (count, 6, 32) wrench matrices, half on a box and half on a random polyhedron."""
    rng = np.random.default_rng(seed)
    polyhedron = rng.normal(size=(POLYHEDRON_POINTS, 3)) * BOX_HALF_EXTENTS
    half = count // 2
    return np.concatenate([random_grasps(rng, box_vertices(), half),
                           random_grasps(rng, polyhedron, count - half)])


def mixed_stacks(seed, per_shape=MIXED_PER_SHAPE):
    """
    Return stacks of wrench matrices, one per grasp shape (contacts x edges), ``per_shape`` each.

    Shapes: 3 to 6 contacts x 4 to 8 pyramid edges; grasps half on the box, half on a random
    polyhedron, as ``sample_grasps``.
    """
    rng = np.random.default_rng(seed)
    polyhedron = rng.normal(size=(POLYHEDRON_POINTS, 3)) * BOX_HALF_EXTENTS
    half = per_shape // 2
    return [np.concatenate([random_grasps(rng, box_vertices(), half, c, m),
                            random_grasps(rng, polyhedron, per_shape - half, c, m)])
            for c in MIXED_CONTACTS for m in MIXED_EDGES]


def linprog_closure(W, tol):
    """
    The peer a user would write first: the margin LP in its plainest form, by scipy's linprog.

    max t subject to W alpha = 0, sum(alpha) = 1, alpha_i >= t (HiGHS through
    ``scipy.optimize.linprog``), plus rank(W) = 6 (numpy); closure when t > tol.closure_margin.
    """
    n = W.shape[1]
    cost = np.zeros(n + 1)
    cost[-1] = -1.0  # maximize t
    equalities = np.vstack([np.hstack([W, np.zeros((6, 1))]), np.append(np.ones(n), 0.0)])
    inequalities = np.hstack([-np.eye(n), np.ones((n, 1))])  # t - alpha_i <= 0
    result = linprog(cost, A_ub=inequalities, b_ub=np.zeros(n), A_eq=equalities,
                     b_eq=np.append(np.zeros(6), 1.0), bounds=[(None, None)] * (n + 1),
                     method='highs')
    return bool(result.status == 0 and -result.fun > tol.closure_margin
                and np.linalg.matrix_rank(W) == 6)


def qhull_closure(W, tol):
    """
    The other first peer: the origin strictly inside scipy's ConvexHull of the columns.

    Closure when every facet plane lies farther than ``tol.hull_margin`` from the origin on the
    outer side; a flat or degenerate hull (QhullError) is not closure.
    """
    try:
        hull = ConvexHull(W.T)
    except QhullError:
        return False
    return bool(np.all(hull.equations[:, -1] < -tol.hull_margin))


def load_paper_test():
    """Return ``closure.paper.paper_closure``, or None when that module is not there yet."""
    try:
        module = importlib.import_module('formclosure_core.closure.paper')
    except ImportError:
        return None
    return getattr(module, 'paper_closure', None)


def as_bool(verdict):
    """Return the closure verdict of a test's result (an object with form_closure, or a bool)."""
    return bool(getattr(verdict, 'form_closure', verdict))


def per_grasp(test, tol):
    """Return a function that applies ``test(W, tol)`` to each grasp and returns the results."""
    def run(W):
        return [test(w, tol) for w in W]
    return run


def timed_rounds(methods, W, repeats):
    """
    Return ({name: median seconds}, {name: last output}) of interleaved timed runs.

    After a warm-up on a few grasps, ``repeats`` rounds each run every method on all of ``W``
    in turn (``'batched'`` ``BATCHED_REPEAT_FACTOR`` times), so that the methods' runs are
    spread alike over the benchmark's duration.
    """
    for run in methods.values():
        run(W[:WARMUP_GRASPS])
    times = {name: [] for name in methods}
    outputs = {}
    for _ in range(repeats):
        for name, run in methods.items():
            for _ in range(BATCHED_REPEAT_FACTOR if name == 'batched' else 1):
                start = time.perf_counter()
                outputs[name] = run(W)
                times[name].append(time.perf_counter() - start)
    return {name: float(np.median(t)) for name, t in times.items()}, outputs


def print_agreement(outputs, tol):
    """Print how many grasps the reference LP calls closure and each test's agreement with it."""
    margin = np.array([v.margin for v in outputs['lp']])
    lp = np.array([v.form_closure for v in outputs['lp']])
    verdicts = {name: np.concatenate([v.form_closure for v in outputs[name]])
                for name in ('batched', 'padded') if name in outputs}
    verdicts.update(linprog=np.array(outputs['linprog']), qhull=np.array(outputs['qhull']))
    print(f'  closure by lp: {np.count_nonzero(lp)} of {len(lp)}')
    for name, verdict in verdicts.items():
        print(agreement_line(name, verdict, lp, margin, tol.agreement_band))


def agreement_line(name, verdict, ref_verdict, ref_margin, band):
    """Return a line of agree / disagree counts (outside the band) and the in-band count."""
    outside = np.abs(ref_margin) > band
    agree = np.count_nonzero((verdict == ref_verdict) & outside)
    disagree = np.count_nonzero((verdict != ref_verdict) & outside)
    return (f'  {name:8s} vs lp: agree {agree}, disagree {disagree} (|t*| > {band:g}), '
            f'in band {np.count_nonzero(~outside)}')


def report_agreement(outputs, tol):
    """Print the closure count and each method's agreement with the LP (from the timed runs)."""
    ref_margin = np.array([v.margin for v in outputs['lp']])
    verdicts = {name: np.array([as_bool(v) for v in out], dtype=bool)
                for name, out in outputs.items() if name != 'batched'}
    verdicts['batched'] = outputs['batched'].form_closure
    print(f'closure by lp: {np.count_nonzero(verdicts["lp"])} of {len(ref_margin)}')
    print('agreement:')
    for name, verdict in verdicts.items():
        if name != 'lp':
            print(agreement_line(name, verdict, verdicts['lp'], ref_margin, tol.agreement_band))
    print(f'batched not converged: {outputs["batched"].n_unconverged}')
    batched_margin = outputs['batched'].margin
    both = np.isfinite(ref_margin) & np.isfinite(batched_margin)
    if np.any(both):
        print(f'batched margin vs lp: max |difference| '
              f'{np.max(np.abs(batched_margin[both] - ref_margin[both])):.2e} '
              f'over {np.count_nonzero(both)} finite margins')


def load_line(when):
    """Return the 1, 5 and 15 minute load averages as a line (or a note where unavailable)."""
    try:
        return f'load average {when}: ' + ' '.join(f'{v:.2f}' for v in os.getloadavg())
    except OSError:
        return f'load average {when}: unavailable'



def main(argv=None):
    """Run the benchmark and print its report."""
    args = parse_args(argv)
    tol = DEFAULT_TOLERANCES
    if args.models_only:
        print(load_line('before'))
        run_models(args, tol)
        print(load_line('after'))
        return
    W = sample_grasps(args.grasps, args.seed)
    print(f'grasps: {len(W)} ({CONTACTS} contacts x {EDGES} edges, N = {W.shape[2]}), '
          f'seed {args.seed}, repeats {args.repeats} (batched x{BATCHED_REPEAT_FACTOR})')
    print(load_line('before'))
    methods = {'batched': lambda w: batched_closure(w, tol),
               'lp': per_grasp(reference_closure, tol),
               'hull': per_grasp(hull_closure, tol)}
    paper = load_paper_test()
    if paper is not None:
        methods['paper'] = per_grasp(paper, tol)
    seconds, outputs = timed_rounds(methods, W, args.repeats)
    for name in methods:
        print(f'{name:8s}: {len(W) / seconds[name]:12.1f} tests/s  (median {seconds[name]:.4f} s)')
    if paper is None:
        print('paper: not available')
    ratio = {name: seconds['lp'] / seconds[name] for name in seconds}
    print('ratios to lp (tests/s): ' + ', '.join(f'{n} {r:.2f}' for n, r in ratio.items()))
    report_agreement(outputs, tol)
    mixed = run_mixed(args, tol)
    run_models(args, tol)
    print(load_line('after'))
    print(f'RESULT batched_vs_lp={ratio["batched"]:.2f} '
          f'paper_vs_lp={ratio.get("paper", np.nan):.2f} '
          f'batched_vs_linprog={mixed["linprog"]:.2f} batched_vs_qhull={mixed["qhull"]:.2f} '
          f'mixed_batched_vs_lp={mixed["lp"]:.2f}')


def run_mixed(args, tol):
    """Time the mixed stacks (per stack, and padded); print and return the faster one's ratios."""
    stacks = mixed_stacks(args.seed)
    grasps = [w for stack in stacks for w in stack]
    print(f'mixed stacks: {len(stacks)} shapes (3-6 contacts x 4-8 edges) x {MIXED_PER_SHAPE} '
          f'grasps = {len(grasps)}')
    methods = {'batched': lambda _: [batched_closure(s, tol) for s in stacks],
               'padded': lambda _: batched_closure_stacks(stacks, tol),
               'lp': lambda _: [reference_closure(w, tol) for w in grasps],
               'linprog': lambda _: [linprog_closure(w, tol) for w in grasps],
               'qhull': lambda _: [qhull_closure(w, tol) for w in grasps]}
    for run in methods.values():  # warm-up
        run(None)
    times = {name: [] for name in methods}
    outputs = {}
    for _ in range(args.repeats):
        for name, run in methods.items():
            start = time.perf_counter()
            outputs[name] = run(None)
            times[name].append(time.perf_counter() - start)
    seconds = {name: float(np.median(t)) for name, t in times.items()}
    for name in methods:
        per_grasp_us = 1e6 * seconds[name] / len(grasps)
        print(f'  {name:8s}: {len(grasps) / seconds[name]:12.1f} tests/s  '
              f'(median {seconds[name]:.4f} s; {per_grasp_us:.1f} us a grasp)')
    print_agreement(outputs, tol)
    return batched_ratios(seconds)


def batched_ratios(seconds):
    """Print and return the faster batched way's ratios (one call per shape, or ``padded``)."""
    best = min(('batched', 'padded'), key=seconds.__getitem__)
    ratios = {name: seconds[name] / seconds[best] for name in ('lp', 'linprog', 'qhull')}
    print(f'  padded (batched_closure_stacks) is {seconds["batched"] / seconds["padded"]:.2f}x '
          f'one call per shape; {best} is ' + ', '.join(f'{r:.1f}x {n}'
                                                         for n, r in ratios.items()))
    return ratios


def model_stacks(seed, count):
    """
    Return random grasps by contact model: {'point': W, 'soft': W, 'frictionless': W}.

    The same grasps of ``CONTACTS`` contacts as point and as soft contacts; frictionless ones
    of ``FRICTIONLESS_CONTACTS`` contacts (fewer than 7 are never closure), on the same objects.
    """
    rng = np.random.default_rng(seed)
    polyhedron = rng.normal(size=(POLYHEDRON_POINTS, 3)) * BOX_HALF_EXTENTS
    stacks = {'point': [], 'soft': [], 'frictionless': []}
    for vertices, size in ((box_vertices(), count // 2), (polyhedron, count - count // 2)):
        positions, normals, center, length, mus = random_contacts(rng, vertices, size, CONTACTS)
        for name, model in (('point', ContactModel('point')),
                            ('soft', ContactModel('soft', SOFT_GAMMA * length))):
            stacks[name] += [model_wrench_matrix(p, n, mu, EDGES, center, length,
                                                 [model] * CONTACTS)
                             for p, n, mu in zip(positions, normals, mus)]
        positions, normals, center, length, mus = random_contacts(rng, vertices, size,
                                                                  FRICTIONLESS_CONTACTS)
        stacks['frictionless'] += [
            model_wrench_matrix(p, n, mu, EDGES, center, length,
                                [ContactModel('frictionless')] * FRICTIONLESS_CONTACTS)
            for p, n, mu in zip(positions, normals, mus)]
    return {name: np.stack(Ws) for name, Ws in stacks.items()}


def run_models(args, tol):
    """Time the batched test and the reference LP on point and soft stacks; print ratios."""
    stacks = model_stacks(args.seed, args.grasps)
    print(f'contact models: {args.grasps} grasps, {CONTACTS} contacts x {EDGES} edges, as point '
          f'(N = {stacks["point"].shape[2]}) and soft (N = {stacks["soft"].shape[2]}, gamma '
          f'{SOFT_GAMMA} L) contacts; {args.grasps} grasps of {FRICTIONLESS_CONTACTS} '
          f'frictionless contacts (N = {stacks["frictionless"].shape[2]})')
    methods = {f'{kind} {name}': (lambda run, W: lambda: run(W))(run, W)
               for name, W in stacks.items()
               for kind, run in (('batched', lambda W: batched_closure(W, tol)),
                                 ('lp', lambda W: [reference_closure(w, tol) for w in W]))}
    for run in methods.values():  # warm-up
        run()
    times = {name: [] for name in methods}
    outputs = {}
    for _ in range(args.repeats):
        for name, run in methods.items():
            start = time.perf_counter()
            outputs[name] = run()
            times[name].append(time.perf_counter() - start)
    seconds = {name: float(np.median(t)) for name, t in times.items()}
    for name in methods:
        print(f'  {name:20s}: {args.grasps / seconds[name]:12.1f} tests/s  '
              f'({1e6 * seconds[name] / args.grasps:.1f} us a grasp)')
    for name in stacks:
        lp = outputs[f'lp {name}']
        margin = np.array([v.margin for v in lp])
        verdict = np.array([v.form_closure for v in lp])
        print(f'  {name}: closure by lp {np.count_nonzero(verdict)} of {len(lp)};'
              + agreement_line('batched', outputs[f'batched {name}'].form_closure, verdict,
                               margin, tol.agreement_band)[1:])
    ratios = {kind: seconds[f'{kind} soft'] / seconds[f'{kind} point']
              for kind in ('batched', 'lp')}
    frictionless = {kind: seconds[f'{kind} frictionless'] / seconds[f'{kind} point']
                    for kind in ('batched', 'lp')}
    print('  soft / point time: ' + ', '.join(f'{k} {r:.2f}x' for k, r in ratios.items()))
    print('  frictionless / point time: '
          + ', '.join(f'{k} {r:.2f}x' for k, r in frictionless.items()))
    print(f'RESULT models soft_vs_point_batched={ratios["batched"]:.2f} '
          f'soft_vs_point_lp={ratios["lp"]:.2f} '
          f'frictionless_vs_point_batched={frictionless["batched"]:.2f} '
          f'frictionless_vs_point_lp={frictionless["lp"]:.2f}')
    return ratios


if __name__ == '__main__':
    main()
