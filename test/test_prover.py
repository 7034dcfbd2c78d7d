"""
Branch and prune (``synthesis.prover``): certified boxes hold no placement the reference test
accepts, known-infeasible problems are proved (also where the whole-face proofs say nothing),
feasible problems are never called infeasible, and the geometry under it (halves cover their
cell, grown cells cover the slack around it, lifted control columns bound the parametric twist).
"""

from dataclasses import replace
from pathlib import Path
import time

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from formclosure_core.closure.lp import reference_closure
from formclosure_core.documents.plan import plan
from formclosure_core.geometry.faces import signed_area
from formclosure_core.geometry.object_model import load_object
from formclosure_core.problem import Contact, Problem
from formclosure_core.synthesis import prover
from formclosure_core.synthesis.context import prepare, relaxed_wrenches
from formclosure_core.synthesis.solve import solve
from generated_cases import MESHES, witness_problem

EXAMPLES = Path(__file__).resolve().parents[1] / 'examples'


@pytest.fixture(scope='module')
def objects():
    return {name: load_object(EXAMPLES / name) for name in MESHES}


def random_cell(face, mesh, rng):
    """A random triangle inside a face's first initial cell (so inside the face)."""
    cell = prover.initial_cells(face, mesh)[0]
    tri = rng.dirichlet(np.ones(len(cell)), size=3) @ cell
    return tri if signed_area(tri) > 0 else tri[::-1]


def contact(obj, face_index, lam):
    face = obj.faces[face_index]
    lam = np.asarray(lam, float)
    return Contact(face.point(lam), face.inward_normal, face.index, lam, face.axes[0])


def antipodal_problem(obj, name):
    """
    Known-infeasible single-finger problems the whole-face relaxation does not refute.

    A fixed contact and the free finger on opposite parallel faces squeeze each other (the line
    through them inside both cones for much of the face): there the margin is exactly 0, the
    rotation about that line annihilating both; the third contact cannot close the grasp.
    """
    if name == 'cube':  # fixed on x = -1 and y = -1, the finger on x = +1
        fixed = (contact(obj, 0, (1.054, 1.896)), contact(obj, 1, (0.558, 1.846)))
        return Problem(obj, fixed, (obj.faces[5],), 0.25, 8, 'default', 'com_projection', 2.0)
    fixed = (contact(obj, 3, (0.665, 0.454)), contact(obj, 1, (1.639, 0.761)))  # hexagonal prism
    return Problem(obj, fixed, (obj.faces[4],), 0.387, 6, 'default', 'centroid', 2.0)


@pytest.mark.parametrize('seed', range(6))
def test_prover_split_halves_are_convex_and_cover_the_cell(seed):
    rng = np.random.default_rng(seed)
    angles = np.sort(rng.uniform(0, 2 * np.pi, size=int(rng.integers(3, 9))))
    cell = np.stack([np.cos(angles), np.sin(angles)], axis=1) * rng.uniform(0.5, 2.0)
    for edge in range(len(cell)):
        left, right = prover.split(cell, edge)
        assert signed_area(left) > 0 and signed_area(right) > 0
        assert signed_area(left) + signed_area(right) == pytest.approx(signed_area(cell),
                                                                          rel=1e-12)
        a, b = cell[edge], cell[(edge + 1) % len(cell)]
        for half in (left, right):  # both hold one half of the cut edge
            assert np.any(np.all(np.isclose(half, 0.5 * (a + b)), axis=1))


def assert_holds_the_slack(cell, grown, slack, rng):
    """Every point at distance slack from the cell (corners and inside) is in ``grown``."""
    directions = rng.normal(size=(400, 2))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    starts = rng.dirichlet(np.ones(len(cell)), size=400) @ cell
    starts[:len(cell)] = cell
    points = starts + slack * directions
    step = np.roll(grown, -1, axis=0) - grown
    offset = points[:, None, :] - grown[None, :, :]
    inward = step[None, :, 0] * offset[..., 1] - step[None, :, 1] * offset[..., 0]  # >= 0: inside
    assert np.all(np.isfinite(grown))
    assert np.all(inward >= -1e-12 * np.max(np.abs(grown)))


@pytest.mark.parametrize('cell', [
    # a sliver triangle of a decomposition (benchmarks/objects/union5_coacd.obj): its tip turns
    # back by nearly 180 degrees, where the mitre formula divided by zero
    [[-4.3193484602218324e-07, 0.0001514282233934377],
     [-4.323137115092349e-07, 0.0001515610465080412],
     [-0.009812028185221885, 0.29051922988829026]],
    [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]],  # a repeated corner: an edge of no length
    [[0.0, 0.0], [1.0, 1e-13], [2.0, 0.0]],  # nearly flat, turning the other way
])
def test_prover_grown_degenerate_cell_is_finite_and_holds_the_slack(cell):
    cell = np.array(cell)
    slack = 1.084148750703684e-05
    grown = prover.grow(cell, slack)
    assert_holds_the_slack(cell, grown, slack, np.random.default_rng(7))
    assert signed_area(grown) > 0.0


def test_prover_sliver_cells_of_a_decomposition_get_an_answer():
    # found by benchmarks/real_objects_bench.py: internal_error (W not finite) before the fix
    request = {
        'request_id': 'union5_coacd-1-mu-0',
        'mesh_path': str(EXAMPLES.parent / 'benchmarks' / 'objects' / 'union5_coacd.obj'),
        'fixed_contacts': [{'position': [-0.8953690002639012, -0.6128560026982856,
                                         -0.3634967578992965]},
                           {'position': [-0.009771389668808195, 0.4470965747136435,
                                         0.4851387534517859]}],
        'free_faces': [
            {'normal': [-0.5333842145270973, -0.8366244777924057, 0.1247427867730066],
             'point': [-0.3222074040671008, -0.3152147553596689, 0.4116687790781479]},
            {'normal': [-0.4371321628928031, 0.28741408344169156, -0.852237418096643],
             'point': [-0.016017658770421515, -0.2631292319105373, -0.9662371471413582]},
            {'normal': [0.8178131584884649, -0.4721755546013533, 0.32898614475388643],
             'point': [0.23055039484234757, -0.427802735123956, -0.1437297035400787]}],
        'friction_coefficient': 0.34768254181480773, 'cone_edges': 8,
        'objective': 'com_projection', 'time_budget_s': 5.0}
    result = plan(request)
    assert result['status'] in ('infeasible', 'no_solution', 'ok'), result.get('error')


@pytest.mark.parametrize('seed', range(6))
def test_prover_grown_cell_holds_every_point_within_the_slack(seed):
    rng = np.random.default_rng(50 + seed)
    angles = np.sort(rng.uniform(0, 2 * np.pi, size=int(rng.integers(3, 9))))
    cell = np.stack([np.cos(angles), np.sin(angles)], axis=1) * rng.uniform(0.5, 2.0)
    slack = 10.0 ** rng.uniform(-6, -1)
    grown = prover.grow(cell, slack)
    # points at distance exactly slack from the cell: from each corner and along each edge
    assert_holds_the_slack(cell, grown, slack, rng)
    assert signed_area(grown) > signed_area(cell)


def test_prover_lifted_columns_bound_the_parametric_twist(objects):
    # for random lifted twists D and placements of random boxes, d(lam) . w_i(lam) never
    # exceeds the largest value of D on column i's control columns (the Bezier hull argument)
    rng = np.random.default_rng(7)
    checked = 0
    for seed in range(6):
        problem, _ = witness_problem(objects[MESHES[seed]], np.random.default_rng(seed),
                                     1 + seed % 3)
        ctx = prepare(problem)
        fixed, edges = ctx.cache['constant parts']
        search = prover._Search(ctx, fixed, edges, float(problem.obj.characteristic_length))
        for _ in range(4):
            box = tuple(random_cell(face, problem.obj.mesh, rng) for face in ctx.fingers.faces)
            for finger in range(len(box)):
                lifted, groups, _ = prover.lift(search, box, finger)
                assert len(groups) == fixed.shape[1] + len(box) * problem.m
                for _ in range(10):
                    twist = rng.normal(size=18)
                    upper = np.maximum.reduceat(twist @ lifted, groups)
                    lam = [rng.dirichlet(np.ones(len(c))) @ c for c in box]
                    W = ctx.rebuilt_wrenches(np.concatenate(lam))
                    delta = lam[finger] - box[finger].mean(axis=0)
                    d = twist[:6] + delta @ twist[6:].reshape(2, 6)
                    scale = np.max(np.abs(twist)) * np.max(np.abs(lifted))
                    assert np.all(d @ W <= upper + 1e-12 * scale)
                    checked += 1
    assert checked >= 200


def test_prover_corner_columns_kept_per_cell_are_the_ones_made_fresh(objects):
    # the store gives, for a cell asked again, the very columns a fresh search makes, read-only
    rng = np.random.default_rng(12)
    problem, _ = witness_problem(objects[MESHES[0]], np.random.default_rng(3), 2)
    ctx = prepare(problem)
    fixed, edges = ctx.cache['constant parts']
    length = float(problem.obj.characteristic_length)
    search = prover._Search(ctx, fixed, edges, length)
    cells = [random_cell(face, problem.obj.mesh, rng) for face in ctx.fingers.faces]
    for finger, cell in enumerate(cells):
        first = search.corner_wrenches(finger, cell)
        assert search.corner_wrenches(finger, cell.copy()) is first  # the same cell: kept
        fresh = prover._Search(ctx, fixed, edges, length).corner_wrenches(finger, cell)
        np.testing.assert_array_equal(first, fresh)
        assert not first.flags.writeable
    other = search.corner_wrenches(0, cells[0] + 1e-3)  # another cell: made anew
    assert not np.array_equal(other, search.corner_wrenches(0, cells[0]))


def test_prover_certified_boxes_hold_no_accepted_placement(objects):
    # random boxes, on generated problems with friction lowered and on the known-infeasible
    # antipodal ones; wherever a certificate prunes a box, no placement in it (random points,
    # corners, edge midpoints) passes the reference test
    kinds = dict.fromkeys(prover.KINDS, 0)
    cases = []
    for seed in range(12):
        rng = np.random.default_rng(100 + seed)
        problem, _ = witness_problem(objects[MESHES[seed % len(MESHES)]], rng, 1 + seed % 2)
        cases.append((replace(problem, mu=problem.mu * rng.uniform(0.05, 1.0)), rng))
    for name, mesh in (('cube', 'cube.obj'), ('prism', 'prism_open.stl')):
        cases.append((antipodal_problem(objects[mesh], name), np.random.default_rng(len(cases))))
    for problem, rng in cases:
        ctx = prepare(problem)
        for _ in range(20):
            box = tuple(random_cell(face, problem.obj.mesh, rng) for face in ctx.fingers.faces)
            kind = prover.certificate(ctx, box)
            if kind is None:
                continue
            kinds[kind] += 1
            placements = [np.concatenate([rng.dirichlet(np.ones(len(c))) @ c for c in box])
                          for _ in range(10)]
            placements.append(np.concatenate([c[0] for c in box]))
            placements.append(np.concatenate([0.5 * (c[0] + c[1]) for c in box]))
            for lam in placements:
                assert not ctx.reference(lam).form_closure
    # the checks above ran on enough pruned boxes of the two main kinds to mean something
    assert kinds['vertex relaxation'] >= 20
    assert kinds['closure threshold'] >= 10


@pytest.mark.parametrize('name,mesh', [('cube', 'cube.obj'), ('prism', 'prism_open.stl')])
def test_prover_proves_the_antipodal_problems(objects, name, mesh):
    problem = antipodal_problem(objects[mesh], name)
    ctx = prepare(problem)
    whole = reference_closure(relaxed_wrenches(problem, ctx.fingers), ctx.tol)
    assert whole.rank == 6 and whole.margin > 0  # the whole-face proofs say nothing here
    face = problem.free_faces[0]
    outline = np.asarray(face.loops_2d[0])
    steps = np.linspace(0.05, 0.95, 10)
    grid = [outline.min(axis=0) + np.array([a, b]) * np.ptp(outline, axis=0)
            for a in steps for b in steps]
    margins = [ctx.reference(lam).margin for lam in grid if face.contains(lam)]
    assert max(margins) <= 0.0 and min(abs(m) for m in margins) <= 1e-12  # a zero-margin region
    result = solve(problem)
    assert result.status.value == 'infeasible'
    assert 'branch and prune' in result.message and 'by closure threshold' in result.message
    proof = ctx_proof(problem)
    assert proof.status == 'infeasible' and proof.kinds['closure threshold'] >= 1
    # every box examined was pruned or split in two: the leaves are the pruned ones
    assert proof.boxes == 2 * proof.pruned - 1 and proof.pruned_fraction == pytest.approx(1.0)


def ctx_proof(problem):
    ctx = prepare(problem)
    return prover.branch_and_prune(ctx, time.perf_counter() + 60.0)


def test_prover_proves_what_the_relaxation_alone_proves(objects):
    # a feasible grasp made infeasible by lowering friction: with branch and prune the planner
    # answers infeasible on every such generated case it proves without it too
    proved = 0
    for seed in range(8):
        rng = np.random.default_rng(300 + seed)
        problem, _ = witness_problem(objects[MESHES[seed % len(MESHES)]], rng, 1 + seed % 2)
        weak = replace(problem, mu=problem.mu * 0.05)
        ctx = prepare(weak)
        proof = prover.branch_and_prune(ctx, time.perf_counter() + 60.0)
        if proof.status == 'infeasible':
            proved += 1
            assert sum(proof.kinds.values()) == proof.pruned
            assert proof.pruned_fraction == pytest.approx(1.0)
        else:
            assert proof.status == 'witness' and ctx.reference(proof.witness).form_closure
    assert proved >= 2


@pytest.mark.parametrize('seed', range(16))
def test_prover_never_calls_a_feasible_problem_infeasible(objects, seed):
    rng = np.random.default_rng(200 + seed)
    name = MESHES[seed % len(MESHES)]
    problem, witness = witness_problem(objects[name], rng, 1 + seed % 2)
    ctx = prepare(problem)
    assert ctx.reference(witness).form_closure
    proof = prover.branch_and_prune(ctx, time.perf_counter() + 5.0)
    assert proof.status != 'infeasible'
    if proof.status == 'witness':
        assert ctx.reference(proof.witness).form_closure
        assert bool(ctx.fingers.contains(proof.witness, ctx.face_slack))


def barely_feasible(problem, witness):
    """Return the problem with the least friction (of a few) at which the witness is closure."""
    best = problem
    for factor in (0.7, 0.5, 0.35, 0.25, 0.15, 0.1):
        weaker = replace(problem, mu=problem.mu * factor)
        if not prepare(weaker).reference(witness).form_closure:
            break
        best = weaker
    return best


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), k=st.integers(1, 2), mesh=st.sampled_from(MESHES))
def test_prover_property_feasible_near_the_boundary_never_infeasible(objects, seed, k, mesh):
    # generated feasible problems with a witness, friction lowered as far as the witness stays
    # closure (where certificates are nearest to being wrong): never proved infeasible
    problem, witness = witness_problem(objects[mesh], np.random.default_rng(seed), k)
    problem = barely_feasible(problem, witness)
    ctx = prepare(problem)
    assert ctx.reference(witness).form_closure
    proof = prover.branch_and_prune(ctx, time.perf_counter() + 1.0)
    assert proof.status != 'infeasible'
    tiny = tuple(lam + 1e-3 * np.array([[-1.0, -1.0], [1.0, -1.0], [0.0, 1.0]])
                 for lam in ctx.fingers.split(witness))
    assert prover.certificate(ctx, tiny) is None  # a box around a closure placement is not pruned


def test_prover_budget_end_reported_with_the_pruned_fraction(objects):
    # a cylinder grasp (synthesis_bench's seed-11 problem 43) with a twentieth of its friction,
    # two free fingers: a fixed contact on the top squeezes the finger on the bottom (a
    # zero-margin region) and the other finger's cells straddle where that ends, which no single
    # twist covers; the budget ends the search and the message says how much was refuted
    obj = objects['cylinder.stl']
    fixed = (contact(obj, 1, (0.0453, 0.6878)), contact(obj, 9, (1.8483, 0.3040)),
             contact(obj, 5, (0.2159, 0.3006)))
    problem = Problem(obj, fixed, (obj.faces[0], obj.faces[9]), 0.6171 * 0.05, 4, 'default',
                      'centroid', 0.3)
    result = solve(problem)
    assert result.status.value == 'no_solution'
    assert 'branch and prune over the free faces refuted' in result.message
    assert '% of the placements) before the time budget ran out' in result.message
