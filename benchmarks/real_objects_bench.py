"""
Benchmark the planner on objects like users' files (issue 20): every figure beside its target.

The objects are ``benchmarks/objects/`` (``make_objects.py`` made them, ``MANIFEST.json`` lists
them): curved one-piece scans of 2,000 to 20,000 noised triangles, CoACD decompositions of random
unions of boxes, cylinders and spheres, and V-HACD hulls of the scans. In one run, with a fixed
seed, after a warm-up, timed by ``time.perf_counter``:

load
    per file, ``object_model.load_object(path)`` (fresh, no cache) against ``trimesh.load(path,
    force='mesh')`` plus ``mesh.facets``, interleaved in ``--load-repeats`` rounds; the ratio of
    the medians per file, its median and maximum by kind (one-piece scans; decompositions:
    CoACD and V-HACD files);
requests
    per file, ``--requests`` feasible requests with a known witness (``synthesis_bench``'s
    generator: a grasp the reference LP confirms, 1 to 3 of its fingers freed onto their faces),
    written as documents (fixed contacts by position, free faces by {normal, point} selectors,
    so that they name the same faces whatever the code's face numbering) and planned through
    the public ``formclosure_core.plan`` with a ``MeshCache``. First requests: the first
    ``--first`` requests of each file, each with a fresh cache (load included). Cached ones:
    every request again on one warm cache per file ("the second request on the same file"),
    with contact regions and, alternately, without them (the request with
    ``"contact_regions": false``; the baseline always has them). Medians and p95 overall, by
    number of free fingers and by kind;
    the parts from ``timings`` (``solve_s``, ``regions_s``, the rest: total minus those two);
    every ``ok`` answer checked by the reference LP (``closure.lp.reference_closure`` on the
    answer's own contacts, centre of mass and L);
infeasible
    ``infeasible_bench``'s ladders of the kinds a document can say (``mu``: friction lowered;
    ``contacts``: fixed contacts moved), each stopping where the whole-face proof refutes closure,
    on ``--infeasible`` problems of each file (k = 1, 2, 3 in turn), ``time_budget_s``
    ``--infeasible-budget`` (5 s): the answers' split, the median time of the ``infeasible``
    ones and the runs that reach the budget (0.95 of it or more); a turned free face (the
    third kind) names no face of the file, so no document can carry it;
batched closure
    grasps drawn from the files' faces (3 to 6 contacts x 4 to 8 edges, ``--grasps`` each, one
    batched call per shape, and ``padded``: ``batched_closure_stacks``, one call per padded
    width; the ratios are the faster one's) against per-grasp reference LP,
    ``scipy.optimize.linprog`` and
    ``scipy.spatial.ConvexHull`` (``closure_bench``'s peers), interleaved rounds;
node (``--node``)
    ``ros_bench.main``: round trips and a burst of 500 of the paper's request
    (``examples/plan_cube.json``, default ``solver_processes``) to the node in a process of its
    own (``--node subprocess``), its RESULT line read back.

``--baseline REV`` also runs load, first and cached requests and the infeasible ladders on an
older revision in the same run, interleaved request by request: ``git worktree add`` of REV into
a temporary folder and this script as a ``--serve`` subprocess with ``PYTHONPATH`` there (JSON
lines on stdin and stdout; times are taken inside it); it prints the new/old ratios, whether
every status is unchanged and whether every ``ok`` of both is confirmed by the reference LP (of
the code running this script), and removes the worktree. So that ``--serve`` runs against the
core ``PYTHONPATH`` gives, this module imports the core and the other benchmarks inside its
functions only.

The last lines are the table of the issue's figures beside their targets (PASS / MISS) and one
machine-readable ``RESULT`` line. The timings depend on the machine's load: the load averages
before and after are printed. The first line names the core measured (its folder and revision,
and whether its ``formclosure_core`` differs from that revision): to measure a commit while the
work tree is being edited, run from a worktree of it, or with ``PYTHONPATH`` pointing to one.

    python benchmarks/real_objects_bench.py [--quick] [--seed 20] [--baseline REV] [--node]
"""

import argparse
from contextlib import redirect_stdout
import io
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

from baseline_server import BaselineServer

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OBJECTS = HERE / 'objects'
KINDS = ('scan', 'coacd', 'vhacd')
ONE_PIECE = ('scan',)
QUICK_FILES = ('capsule_scan.obj', 'icosphere_scan.obj', 'union4_coacd.obj',
               'capsule_vhacd.obj')
LADDER_KINDS = ('mu', 'contacts')
BUDGET_HIT = 0.95  # an answer after this fraction of its time budget ran to the budget
SHAPES = [(c, m) for c in (3, 4, 5, 6) for m in (4, 5, 6, 7, 8)]
BATCHED_MU = (0.3, 1.0)
PARTS = ('solve_s', 'verify_s', 'regions_s', 'quality_s', 'load_s')


def parse_args(argv=None):
    """Return the command-line options (``--quick`` lowers the counts)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--quick', action='store_true', help='4 files, few requests (< 1 min)')
    parser.add_argument('--seed', type=int, default=20)
    parser.add_argument('--requests', type=int, help='feasible requests per file (24)')
    parser.add_argument('--first', type=int, help='first requests (fresh cache) per file (3)')
    parser.add_argument('--load-repeats', type=int, help='load rounds per file (3)')
    parser.add_argument('--infeasible', type=int, help='problems laddered per file (2)')
    parser.add_argument('--infeasible-budget', type=float, default=5.0)
    parser.add_argument('--budget', type=float, default=1.0, help='time_budget_s, feasible')
    parser.add_argument('--grasps', type=int, help='batched closure: grasps per shape (150)')
    parser.add_argument('--closure-repeats', type=int, help='batched closure rounds (3)')
    parser.add_argument('--baseline', metavar='REV', help='also run on this git revision')
    parser.add_argument('--node', action='store_true', help='also run ros_bench (rclpy)')
    parser.add_argument('--serve', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    full = {'requests': 24, 'first': 3, 'load_repeats': 3, 'infeasible': 2, 'grasps': 150,
            'closure_repeats': 3}
    quick = {'requests': 3, 'first': 1, 'load_repeats': 1, 'infeasible': 1, 'grasps': 20,
             'closure_repeats': 1}
    for name, value in (quick if args.quick else full).items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    return args


def ms(values, q=50):
    """Return the q-th percentile of seconds in milliseconds (nan when empty)."""
    values = np.asarray(values, dtype=float)
    return 1e3 * float(np.percentile(values, q)) if values.size else float('nan')


def load_line(when):
    """Return the 1, 5 and 15 minute load averages as a line."""
    return f'load average {when}: ' + ' '.join(f'{v:.2f}' for v in os.getloadavg())


# --- the planners: this process's core, or an older revision's in a subprocess ----------------

def slim(answer):
    """Return the parts of a ``grasp_result`` the benchmark reads (small enough for a pipe)."""
    keep = ('status', 'friction_coefficient', 'cone_edges', 'center_of_mass',
            'characteristic_length', 'timings', 'message')
    out = {key: answer[key] for key in keep if key in answer}
    out['contacts'] = [{key: c[key] for key in ('position', 'inward_normal', 'lambda1_axis')}
                       for c in answer.get('contacts', [])]
    if 'error' in answer:
        out['error'] = answer['error']['code']
    return out


class Planner:
    """The core on ``sys.path``: fresh loads and plans with a cache it keeps (or renews)."""

    def __init__(self):
        from formclosure_core import MeshCache, plan  # the public API
        from formclosure_core.geometry.object_model import load_object
        self._plan, self._cache_type, self._load = plan, MeshCache, load_object
        self.cache = MeshCache()

    def load(self, path):
        """Return the seconds of one fresh ``load_object``."""
        start = time.perf_counter()
        self._load(path)
        return time.perf_counter() - start

    def plan(self, document, fresh=False, regions=True):
        """
        Return (seconds, slim answer) of ``plan``; ``fresh``: with a new, empty cache.

        ``regions`` False: the request with ``"contact_regions": false`` (this code's field).
        """
        if fresh:
            self.cache = self._cache_type()
        if not regions:
            document = {**document, 'contact_regions': False}
        start = time.perf_counter()
        answer = self._plan(document, mesh_loader=self.cache.load)
        seconds = time.perf_counter() - start
        return seconds, slim(answer)

    def close(self):
        """Nothing to release."""


def serve():
    """Answer JSON-line commands on stdin with a ``Planner`` (the ``--serve`` subprocess)."""
    import formclosure_core
    planner = Planner()
    print(json.dumps({'ready': formclosure_core.__file__}), flush=True)
    for line in sys.stdin:
        command = json.loads(line)
        if command['op'] == 'load':
            try:
                reply = {'s': planner.load(command['path'])}
            except Exception as exc:  # noqa: BLE001 - an old revision may fail on a file
                reply = {'s': float('nan'), 'error': f'{type(exc).__name__}: {exc}'}
        elif command['op'] == 'plan':
            seconds, answer = planner.plan(command['document'], command['fresh'])
            reply = {'s': seconds, 'answer': answer}
        else:
            break
        print(json.dumps(reply), flush=True)


class RemotePlanner(BaselineServer):
    """An older revision's planner: this script with ``--serve`` in a worktree of ``rev``."""

    def __init__(self, rev):
        super().__init__(__file__, rev)

    def load(self, path):
        """Return the seconds of one fresh ``load_object`` in the old code."""
        return self.ask({'op': 'load', 'path': str(path)})['s']

    def plan(self, document, fresh=False, regions=True):
        """Return (seconds, slim answer) of the old code's ``plan`` (regions always on)."""
        reply = self.ask({'op': 'plan', 'document': document, 'fresh': fresh})
        return reply['s'], reply['answer']


def code_line():
    """Return which core this process runs: its folder, revision and whether it is modified."""
    import formclosure_core
    folder = Path(formclosure_core.__file__).resolve().parents[1]
    git = ['git', '-C', str(folder)]
    rev = subprocess.run(git + ['rev-parse', '--short', 'HEAD'], capture_output=True,
                         text=True).stdout.strip()
    dirty = subprocess.run(git + ['status', '--porcelain', 'formclosure_core'],
                           capture_output=True, text=True).stdout.strip()
    return f'core: {folder} at {rev or "?"}{" (modified)" if dirty else " (clean)"}'


# --- the objects ---------------------------------------------------------------------------

def object_files(quick):
    """Return [(path, manifest entry)] of the benchmark objects (``QUICK_FILES`` if quick)."""
    manifest = json.loads((OBJECTS / 'MANIFEST.json').read_text())['files']
    names = [n for n in QUICK_FILES if n in manifest] if quick else sorted(
        manifest, key=lambda n: (KINDS.index(manifest[n]['kind']), n))
    return [(OBJECTS / name, manifest[name]) for name in names]


def trimesh_seconds(path):
    """Return the seconds of ``trimesh.load(path, force='mesh')`` plus ``mesh.facets``."""
    import trimesh
    start = time.perf_counter()
    mesh = trimesh.load(path, force='mesh')
    mesh.facets
    return time.perf_counter() - start


def time_loads(files, planners, repeats):
    """Return {name: {'trimesh': [s], planner: [s]}}, interleaved file by file, round by round."""
    times = {path.name: {'trimesh': [], **{p: [] for p in planners}} for path, _ in files}
    for _ in range(repeats):
        for path, _ in files:
            times[path.name]['trimesh'].append(trimesh_seconds(path))
            for name, planner in planners.items():
                times[path.name][name].append(planner.load(path))
    return times


def report_loads(files, times, models, planners):
    """Print the load table; return {kind group: [ratio per file]} of the new code."""
    old = 'old' in planners
    print(f'load (medians; ratio = load_object / (trimesh.load + facets), same run'
          f'{"; old = the baseline" if old else ""}):')
    ratios = {'one-piece': [], 'decomposition': []}
    for path, entry in files:
        row = times[path.name]
        base, new = np.median(row['trimesh']), np.median(row['new'])
        group = 'one-piece' if entry['kind'] in ONE_PIECE else 'decomposition'
        ratios[group].append(new / base)
        extra = (f'  old {1e3 * np.median(row["old"]):8.1f} ms, new/old '
                 f'{new / np.median(row["old"]):.2f}') if old else ''
        print(f'  {path.name:<20} {entry["kind"]:<5} {entry["pieces"]:3d} pieces '
              f'{entry["triangles"]:6d} tri {len(models[path.name].faces):6d} faces  trimesh '
              f'{1e3 * base:6.1f} ms  load {1e3 * new:8.1f} ms  ratio {new / base:6.1f}x{extra}')
    for group, values in ratios.items():
        if values:
            print(f'  {group}: ratio median {np.median(values):.1f}x, max {max(values):.1f}x '
                  f'over {len(values)} files')
    return ratios


# --- the requests ----------------------------------------------------------------------------

def request_document(problem, path, points, request_id):
    """
    Return the ``grasp_request`` of a generated problem.

    Fixed contacts by position (the planner finds their faces), free faces by {normal (outward),
    point (the witness finger's, inside the face)} selectors.
    """
    fixed = [{'position': c.position.tolist()} for c in problem.fixed_contacts]
    free = [{'normal': face.normal.tolist(), 'point': point.tolist()}
            for face, point in zip(problem.free_faces, points)]
    return {'request_id': request_id, 'mesh_path': str(path), 'fixed_contacts': fixed,
            'free_faces': free, 'friction_coefficient': float(problem.mu),
            'cone_edges': int(problem.m), 'objective': problem.objective,
            'time_budget_s': float(problem.time_budget_s)}


def on_faces(problem, lam):
    """Return whether every witness contact lies in its face (fixed ones and the freed ones)."""
    fixed = all(bool(problem.obj.faces[c.face].contains(c.lam)) for c in problem.fixed_contacts)
    return fixed and all(bool(face.contains(lam[2 * i:2 * i + 2]))
                         for i, face in enumerate(problem.free_faces))


def generate_requests(path, obj, count, rng, budget):
    """
    Return ``count`` (k, Problem, free points, document) with a witness on one file.

    A witness with a contact outside its face is drawn again: ``synthesis_bench.point_in_face``
    falls back to the face's centroid, which lies outside a thin ring-shaped face (decompositions
    have them), off the surface.
    """
    import synthesis_bench
    made = []
    while len(made) < count:
        k = 1 + len(made) % 3
        witness = synthesis_bench.witness_problem(obj, rng, k, 'default', budget)
        if witness is None or not on_faces(*witness):
            continue
        problem, lam = witness
        points = [face.point(lam[2 * i:2 * i + 2]) for i, face in enumerate(problem.free_faces)]
        document = request_document(problem, path, points, f'{path.stem}-{len(made)}')
        made.append((k, problem, points, document))
    return made


def confirmed(answer, tol=None):
    """Return whether the reference LP confirms an ``ok`` answer on its own contacts."""
    from formclosure_core.closure.lp import reference_closure
    from formclosure_core.closure.wrench import wrench_matrix
    from formclosure_core.tolerances import DEFAULT_TOLERANCES
    contacts = answer['contacts']
    W = wrench_matrix([c['position'] for c in contacts], [c['inward_normal'] for c in contacts],
                      answer['friction_coefficient'], answer['cone_edges'],
                      answer['center_of_mass'], answer['characteristic_length'],
                      [c['lambda1_axis'] for c in contacts])
    return bool(reference_closure(W, tol or DEFAULT_TOLERANCES).form_closure)


def row(document, kind, k, seconds, answer):
    """Return one planned request as a dict."""
    return {'file': Path(document['mesh_path']).name, 'id': document['request_id'],
            'kind': kind, 'k': k, 's': seconds, 'answer': answer}


def unexpected_lines(rows, expected, shown=5):
    """Return a line for each of the first ``shown`` rows whose status is not ``expected``."""
    odd = [r for r in rows if r['answer']['status'] not in expected]
    return [f"    {r['id']} (k={r['k']}): {r['answer']['status']} "
            f"{r['answer'].get('error', '')}: {r['answer'].get('message', '')[:300]}"
            for r in odd[:shown]] + ([f'    ... {len(odd) - shown} more'] if len(odd) > shown
                                     else [])


def run_first(files, requests, planners, count):
    """Plan the first ``count`` requests of every file, each with a fresh cache (load included)."""
    rows = {name: [] for name in planners}
    for path, entry in files:
        for k, _, _, document in requests[path.name][:count]:
            for name, planner in planners.items():
                seconds, answer = planner.plan(document, fresh=True)
                rows[name].append(row(document, entry['kind'], k, seconds, answer))
    return rows


def run_cached(files, requests, planners):
    """
    Plan every request on a warm cache per file; return {mode: rows}.

    Modes: ``new`` (regions), ``new_no_regions`` (alternately, same cache), and ``old`` when a
    baseline runs. The cache is warmed by the file's first request (not timed here).
    """
    modes = [('new', 'new', True), ('new_no_regions', 'new', False)]
    modes += [('old', 'old', True)] if 'old' in planners else []
    rows = {mode: [] for mode, _, _ in modes}
    for path, entry in files:
        items = requests[path.name]
        for planner in planners.values():
            planner.plan(items[0][3], fresh=True)
        for k, _, _, document in items:
            for mode, name, regions in modes:
                seconds, answer = planners[name].plan(document, regions=regions)
                rows[mode].append(row(document, entry['kind'], k, seconds, answer))
    return rows


def statuses(rows):
    """Return the status split of some rows (errors by code)."""
    split = {}
    for r in rows:
        status = r['answer']['status']
        key = f'error:{r["answer"].get("error")}' if status == 'error' else status
        split[key] = split.get(key, 0) + 1
    return dict(sorted(split.items()))


def check_oks(rows):
    """Return (ok answers, those confirmed by the reference LP)."""
    oks = [r for r in rows if r['answer']['status'] == 'ok']
    return len(oks), sum(confirmed(r['answer']) for r in oks)


def parts(rows):
    """Return the medians (ms) of the timings' parts, the rest (total - solve - regions)."""
    timings = [r['answer']['timings'] for r in rows]
    out = {name: ms([t.get(name, 0.0) for t in timings]) for name in PARTS}
    out['rest'] = ms([t['total_s'] - t.get('solve_s', 0.0) - t.get('regions_s', 0.0)
                      for t in timings])
    return out


def summary_line(label, rows):
    """Return '<label>: n, median, p95' of some rows."""
    times = [r['s'] for r in rows]
    return (f'{label}: {len(rows)} requests, median {ms(times):7.2f} ms, '
            f'p95 {ms(times, 95):7.2f} ms')


def report_requests(first, cached):
    """Print the first and cached requests' figures (new code)."""
    print('first request on a file (fresh cache, load included):')
    print('  ' + summary_line('all', first['new']) + f'; statuses {statuses(first["new"])}')
    for line in unexpected_lines(first['new'], ('ok',)):
        print(line)
    for kind in KINDS:
        mine = [r for r in first['new'] if r['kind'] == kind]
        if mine:
            print('  ' + summary_line(kind, mine))
    print('cached requests (the same requests again, warm cache per file):')
    for mode, label in (('new', 'with regions'), ('new_no_regions', 'without regions')):
        rows = cached[mode]
        ok, good = check_oks(rows)
        print(f'  {label}: ' + summary_line('all', rows)
              + f'; statuses {statuses(rows)}; ok confirmed by the reference LP {good}/{ok}')
        for line in unexpected_lines(rows, ('ok',)):
            print(line)
        for k in (1, 2, 3):
            print('    ' + summary_line(f'k={k}', [r for r in rows if r['k'] == k]))
        for kind in KINDS:
            print('    ' + summary_line(kind, [r for r in rows if r['kind'] == kind]))
        shown = ', '.join(f'{n} {v:.2f}' for n, v in parts(rows).items())
        print(f'    parts, medians (ms): {shown}')


# --- infeasible -------------------------------------------------------------------------------

def ladder_requests(files, requests, per_file, budget, seed):
    """Return (file, kind, k, ladder kind, document) of every kept ladder step."""
    from dataclasses import replace
    import infeasible_bench
    rng = np.random.default_rng(seed)
    out = []
    for index, (path, entry) in enumerate(files):
        items = requests[path.name]
        # the i-th file's problems start at its i-th request, so that k = 1, 2, 3 all come up
        for j in range(min(per_file, len(items))):
            k, problem, points, _ = items[(index + j) % len(items)]
            for kind in LADDER_KINDS:
                steps = infeasible_bench.ladder(replace(problem, time_budget_s=budget), kind, rng)
                for i, step in enumerate(steps):
                    document = request_document(step, path, points,
                                                f'{path.stem}-{j}-{kind}-{i}')
                    out.append((path.name, entry['kind'], k, kind, document))
                    if infeasible_bench.whole_face_refutes(step):
                        break
    return out


def run_infeasible(steps, planners):
    """Plan every ladder step on a warm cache per file; return {planner: rows}."""
    rows = {name: [] for name in planners}
    for file, kind, k, ladder, document in steps:
        for name, planner in planners.items():
            seconds, answer = planner.plan(document)
            rows[name].append(dict(row(document, kind, k, seconds, answer), ladder=ladder))
    return rows


def infeasible_figures(rows, budget):
    """Return (median ms of the infeasible answers, runs at the budget)."""
    proved = [r['s'] for r in rows if r['answer']['status'] == 'infeasible']
    return ms(proved), sum(r['s'] >= BUDGET_HIT * budget for r in rows)


def report_infeasible(rows, budget):
    """Print the ladders' split, the infeasible median and the budget hits, per ladder and k."""
    print(f'infeasible ladders ({len(rows)} steps, time_budget_s {budget:g}):')
    for ladder in LADDER_KINDS:
        for k in (1, 2, 3):
            mine = [r for r in rows if r['ladder'] == ladder and r['k'] == k]
            if mine:
                median, hits = infeasible_figures(mine, budget)
                print(f'  {ladder:<8} k={k}: {statuses(mine)}; infeasible median {median:.1f} ms;'
                      f' {hits} at the budget')
    median, hits = infeasible_figures(rows, budget)
    print(f'  all: {statuses(rows)}; infeasible median {median:.1f} ms; {hits} at the budget')
    for line in unexpected_lines(rows, ('ok', 'infeasible', 'no_solution')):
        print(line)
    for r in [r for r in rows if r['s'] >= BUDGET_HIT * budget]:
        print(f"    at the budget: {r['id']} (k={r['k']}) {r['answer']['status']} "
              f"{1e3 * r['s']:.0f} ms: {r['answer'].get('message', '')[:300]}")
    return median, hits


# --- batched closure ------------------------------------------------------------------------

def object_grasps(models, rng, per_shape):
    """Return a stack of wrench matrices per shape (contacts x edges) drawn from the objects."""
    from formclosure_core.closure.wrench import wrench_matrix
    import synthesis_bench
    objects = list(models.values())
    stacks = []
    for contacts, edges in SHAPES:
        stack = []
        for _ in range(per_shape):
            obj = objects[int(rng.integers(len(objects)))]
            areas = np.array([face.area for face in obj.faces])
            faces = [obj.faces[i] for i in rng.choice(len(areas), contacts, p=areas / areas.sum())]
            points = [face.point(synthesis_bench.point_in_face(face, rng)) for face in faces]
            stack.append(wrench_matrix(points, [f.inward_normal for f in faces],
                                       float(rng.uniform(*BATCHED_MU)), edges,
                                       obj.center_of_mass, obj.characteristic_length,
                                       [f.axes[0] for f in faces]))
        stacks.append(np.stack(stack))
    return stacks


def time_closure(stacks, repeats):
    """Return ({method: median s}, {method: outputs}) of interleaved rounds (after a warm-up)."""
    from formclosure_core.closure.batched import batched_closure, batched_closure_stacks
    from formclosure_core.closure.lp import reference_closure
    from formclosure_core.tolerances import DEFAULT_TOLERANCES as tol
    import closure_bench
    grasps = [w for stack in stacks for w in stack]
    methods = {'batched': lambda s, g: [batched_closure(stack, tol) for stack in s],
               'padded': lambda s, g: batched_closure_stacks(s, tol),
               'lp': lambda s, g: [reference_closure(w, tol) for w in g],
               'linprog': lambda s, g: [closure_bench.linprog_closure(w, tol) for w in g],
               'qhull': lambda s, g: [closure_bench.qhull_closure(w, tol) for w in g]}
    for run in methods.values():
        run([stacks[0][:10]], grasps[:10])
    times, outputs = {name: [] for name in methods}, {}
    for _ in range(repeats):
        for name, run in methods.items():
            start = time.perf_counter()
            outputs[name] = run(stacks, grasps)
            times[name].append(time.perf_counter() - start)
    return {name: float(np.median(t)) for name, t in times.items()}, outputs


def report_closure(models, args):
    """Time and print the batched closure on grasps from the files; return its ratios."""
    import closure_bench
    from formclosure_core.tolerances import DEFAULT_TOLERANCES as tol
    stacks = object_grasps(models, np.random.default_rng(args.seed), args.grasps)
    count = sum(len(s) for s in stacks)
    seconds, outputs = time_closure(stacks, args.closure_repeats)
    print(f'batched closure: {len(stacks)} shapes (3-6 contacts x 4-8 edges) x {args.grasps} '
          f'grasps from the files = {count}, median of {args.closure_repeats} rounds:')
    for name, s in seconds.items():
        print(f'  {name:8s} {count / s:10.1f} tests/s ({1e6 * s / count:7.1f} us a grasp)')
    closure_bench.print_agreement(outputs, tol)
    return closure_bench.batched_ratios(seconds)


# --- the node ---------------------------------------------------------------------------------

NODE_COMMAND = ('ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST python benchmarks/ros_bench.py '
                '--burst 500 --node subprocess')


def run_node(quick):
    """Run ``ros_bench.main`` (the paper's request, burst of 500); return its RESULT numbers."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='formclosure-ros-log-'))
    import ros_bench
    text = io.StringIO()
    # the node in a process of its own, as ``ros2 run`` starts it: in this process it would share
    # the interpreter lock with the benchmark's client and executor threads (measured: its plans
    # 14.5 against 10.9 ms, the burst 70 against 88 requests/s)
    with redirect_stdout(text):
        ros_bench.main(['--requests', '50' if quick else '200', '--burst', '500',
                        '--node', 'subprocess'])
    print('node (ros_bench.py --node subprocess, the paper\'s request, solver_processes 1):')
    for line in text.getvalue().splitlines():
        print('  ' + line)
    result = [line for line in text.getvalue().splitlines() if line.startswith('RESULT')][-1]
    return {k: float(v) for k, v in (item.split('=') for item in result.split()[1:])}


# --- the baseline -------------------------------------------------------------------------

def compare(label, new_rows, old_rows):
    """Print the new/old ratios of median and p95, the status changes and the LP checks."""
    new, old = [r['s'] for r in new_rows], [r['s'] for r in old_rows]
    changed = [(n['id'], n['answer'].get('status'), o['answer'].get('status'))
               for n, o in zip(new_rows, old_rows)
               if n['answer']['status'] != o['answer']['status']]
    checks = [check_oks(new_rows), check_oks(old_rows)]
    # the ratio of medians jumps where a set is bimodal (first requests: scans near 60 ms, CoACD
    # files near 250 ms, the median between them); the paired one compares each request with itself
    paired = float(np.median(np.array(new) / np.array(old)))
    print(f'  {label}: new/old median {ms(new) / ms(old):.2f} ({ms(new):.2f} / {ms(old):.2f} ms), '
          f'p95 {ms(new, 95) / ms(old, 95):.2f}, paired (median of per-request ratios) '
          f'{paired:.2f}; statuses changed {len(changed)} of '
          f'{len(new_rows)}{" (id, new, old) " + str(changed[:5]) if changed else ""}; ok '
          f'confirmed new '
          f'{checks[0][1]}/{checks[0][0]}, old {checks[1][1]}/{checks[1][0]}')
    return not changed and all(good == ok for ok, good in checks)


def compare_parts(new_rows, old_rows):
    """Print the medians of the cached requests' parts, new and old (always True)."""
    new, old = parts(new_rows), parts(old_rows)
    print('  cached parts, medians new / old (ms): ' + ', '.join(
        f'{name} {new[name]:.2f} / {old[name]:.2f}' for name in ('solve_s', 'regions_s', 'rest')))
    return True


def report_baseline(rev, loads, files, first, cached, infeasible, budget):
    """Print the baseline comparison; return whether the answers are unchanged and confirmed."""
    print(f'baseline {rev} (old), interleaved with this code (new):')
    ratios = [np.median(loads[p.name]['new']) / np.median(loads[p.name]['old']) for p, _ in files]
    print(f'  load: new/old median {np.median(ratios):.2f}, min {min(ratios):.2f}, max '
          f'{max(ratios):.2f} over {len(ratios)} files')
    same = [compare('first requests', first['new'], first['old']),
            compare('cached requests', cached['new'], cached['old']),
            compare_parts(cached['new'], cached['old']),
            compare('infeasible ladders', infeasible['new'], infeasible['old'])]
    for name in ('new', 'old'):
        median, hits = infeasible_figures(infeasible[name], budget)
        print(f'    {name}: {statuses(infeasible[name])}; infeasible median {median:.1f} ms; '
              f'{hits} at the budget')
    print(f'  answers unchanged and every ok confirmed: {all(same)}')
    return all(same)


# --- the table -------------------------------------------------------------------------------

def verdict(value, target, larger=False):
    """Return PASS or MISS (nan: not measured)."""
    if value is None or np.isnan(value):
        return '-'
    return 'PASS' if (value >= target if larger else value <= target) else 'MISS'


def table(figures):
    """Print the issue's figures beside their targets."""
    print('figures against the targets of issue 20:')
    for label, measured, target, verdicts in figures:
        print(f'  {label:<62} {measured:<22} {target:<20} {" / ".join(verdicts)}')


def figures_of(f):
    """Return the table rows from the collected figures ``f`` (a dict)."""
    node = f.get('node')
    node_row = (('node: burst of 500 (requests/s); overhead median (ms)',
                 f'{node["burst_rps"]:.1f}; {node["ros_overhead_median_ms"]:.2f}',
                 '>= 150; <= 2', [verdict(node['burst_rps'], 150, True),
                                  verdict(node['ros_overhead_median_ms'], 2)])
                if node else ('node: burst of 500; overhead', 'not run (--node)',
                              '>= 150/s; <= 2 ms', ['-']))
    return [
        ('cached request, median / p95 (ms)', f'{f["cached_med"]:.2f} / {f["cached_p95"]:.2f}',
         '<= 5 / <= 30', [verdict(f['cached_med'], 5), verdict(f['cached_p95'], 30)]),
        ('  its parts, medians (ms): solve_s / regions_s / rest',
         f'{f["solve"]:.2f} / {f["regions"]:.2f} / {f["rest"]:.2f}', 'regions <= 2',
         [verdict(f['regions'], 2)]),
        ('  the same with "contact_regions": false, median / p95 (ms)',
         f'{f["bare_med"]:.2f} / {f["bare_p95"]:.2f}', '(<= 5 / <= 30)',
         [verdict(f['bare_med'], 5), verdict(f['bare_p95'], 30)]),
        ('first request (load included), median / p95 (ms)',
         f'{f["first_med"]:.1f} / {f["first_p95"]:.1f}', '<= 50 / <= 150',
         [verdict(f['first_med'], 50), verdict(f['first_p95'], 150)]),
        ('load / (trimesh.load + facets), one-piece: max (median)',
         f'{f["load_one_max"]:.1f}x ({f["load_one_med"]:.1f}x)', '<= 3x',
         [verdict(f['load_one_max'], 3)]),
        ('load / (trimesh.load + facets), decompositions: max (median)',
         f'{f["load_dec_max"]:.1f}x ({f["load_dec_med"]:.1f}x)', '<= 10x',
         [verdict(f['load_dec_max'], 10)]),
        ('infeasible: median (ms); runs to the budget',
         f'{f["infeasible_med"]:.1f}; {f["budget_hits"]}', '<= 50; none',
         [verdict(f['infeasible_med'], 50), verdict(f['budget_hits'], 0)]),
        node_row,
        ('batched closure vs per-grasp linprog / Qhull',
         f'{f["vs_linprog"]:.0f}x / {f["vs_qhull"]:.0f}x', '>= 150x / >= 300x',
         [verdict(f['vs_linprog'], 150, True), verdict(f['vs_qhull'], 300, True)]),
    ]


# --- the run ----------------------------------------------------------------------------------

def warm_up(planners, files, requests):
    """Plan the first file's first request once on every planner (imports, solver set-up)."""
    document = requests[files[0][0].name][0][3]
    for planner in planners.values():
        planner.plan(document, fresh=True)
        planner.plan(document)


def measure(args, planners, files):
    """Run load, requests and infeasible ladders; return the collected rows."""
    from formclosure_core.geometry.object_model import load_object
    loads = time_loads(files, planners, args.load_repeats)
    models = {path.name: load_object(path) for path, _ in files}
    rng = np.random.default_rng(args.seed)
    requests = {path.name: generate_requests(path, models[path.name], args.requests, rng,
                                             args.budget) for path, _ in files}
    warm_up(planners, files, requests)
    first = run_first(files, requests, planners, args.first)
    cached = run_cached(files, requests, planners)
    steps = ladder_requests(files, requests, args.infeasible, args.infeasible_budget, args.seed)
    infeasible = run_infeasible(steps, planners)
    return loads, models, first, cached, infeasible


def median_or_nan(values):
    """Return the median of some values, nan when there are none."""
    return float(np.median(values)) if len(values) else float('nan')


def collect(first, cached, ratios, infeasible, closure, node):
    """Return the figures of the table (new code) as a dict."""
    with_regions = parts(cached['new'])
    cached_s, first_s = [r['s'] for r in cached['new']], [r['s'] for r in first['new']]
    bare_s = [r['s'] for r in cached['new_no_regions']]
    return {'cached_med': ms(cached_s), 'cached_p95': ms(cached_s, 95),
            'bare_med': ms(bare_s), 'bare_p95': ms(bare_s, 95),
            'solve': with_regions['solve_s'], 'regions': with_regions['regions_s'],
            'rest': with_regions['rest'], 'first_med': ms(first_s),
            'first_p95': ms(first_s, 95),
            'load_one_max': max(ratios['one-piece'], default=float('nan')),
            'load_one_med': median_or_nan(ratios['one-piece']),
            'load_dec_max': max(ratios['decomposition'], default=float('nan')),
            'load_dec_med': median_or_nan(ratios['decomposition']),
            'infeasible_med': infeasible[0], 'budget_hits': infeasible[1],
            'vs_linprog': closure['linprog'], 'vs_qhull': closure['qhull'], 'node': node}


def main(argv=None):
    """Run the benchmark; print the sections, the table and the RESULT line."""
    args = parse_args(argv)
    if args.serve:
        return serve()
    began = time.perf_counter()
    files = object_files(args.quick)
    print(f'{len(files)} files of benchmarks/objects, seed {args.seed}; {code_line()}')
    print(load_line('before'))
    planners = {'new': Planner()}
    if args.baseline:
        planners['old'] = RemotePlanner(args.baseline)
        print(f'baseline: {args.baseline} = {planners["old"].rev}, core {planners["old"].core}')
    try:
        loads, models, first, cached, infeasible = measure(args, planners, files)
    finally:
        if 'old' in planners:
            planners['old'].close()
    ratios = report_loads(files, loads, models, planners)
    report_requests(first, cached)
    infeasible_med, hits = report_infeasible(infeasible['new'], args.infeasible_budget)
    unchanged = (report_baseline(planners['old'].rev, loads, files, first, cached, infeasible,
                                 args.infeasible_budget) if args.baseline else None)
    closure = report_closure(models, args)
    node = run_node(args.quick) if args.node else None
    if node is None:
        print(f'node: not run (--node), or separately: {NODE_COMMAND}')
    f = collect(first, cached, ratios, (infeasible_med, hits), closure, node)
    table(figures_of(f))
    print(load_line('after'))
    print(f'run took {time.perf_counter() - began:.0f} s')
    print(' '.join(['RESULT'] + [f'{k}={v:.3f}' if isinstance(v, float) else f'{k}={v}'
                                 for k, v in f.items() if k != 'node'])
          + (f' burst_rps={node["burst_rps"]:.1f}' if node else '')
          + ('' if unchanged is None else f' baseline_unchanged={unchanged}'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
