"""
Branch and prune (``synthesis.prover``): refuted boxes hold no closure placement, feasible
problems are never called infeasible, and cells split into convex halves that cover them.
"""

from dataclasses import replace
from pathlib import Path
import time

import numpy as np
import pytest

from formclosure_core.geometry.faces import signed_area
from formclosure_core.geometry.object_model import load_object
from formclosure_core.synthesis import prover
from formclosure_core.synthesis.context import prepare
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


def test_prover_refuted_boxes_hold_no_closure_placement(objects):
    refuted = 0
    for seed in range(12):
        rng = np.random.default_rng(100 + seed)
        name = MESHES[seed % len(MESHES)]
        problem, _ = witness_problem(objects[name], rng, 1 + seed % 2)
        problem = replace(problem, mu=problem.mu * rng.uniform(0.1, 1.0))
        ctx = prepare(problem)
        fixed, edges = ctx.cache['constant parts']
        for _ in range(20):
            box = tuple(random_cell(face, problem.obj.mesh, rng) for face in ctx.fingers.faces)
            if not prover._refuted(box, ctx.fingers, fixed, edges, problem.obj,
                                   problem.obj.characteristic_length, ctx.tol):
                continue
            refuted += 1
            for _ in range(10):  # random placements in the box: none is form-closure
                lam = np.concatenate([rng.dirichlet(np.ones(len(c))) @ c for c in box])
                assert not ctx.reference(lam).form_closure
    assert refuted >= 20  # the check above ran on enough refuted boxes to mean something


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


def test_prover_budget_end_reported_with_the_pruned_fraction(objects):
    # seed 1's cube grasp with a twentieth of its friction: most cells are refuted, the rest
    # hug the closure boundary (margins within the agreement band), and the budget ends the
    # search; the message says how much of the placements was refuted
    problem, _ = witness_problem(objects['cube.obj'], np.random.default_rng(1), 1)
    result = solve(replace(problem, mu=problem.mu * 0.05, time_budget_s=0.3))
    assert result.status.value == 'no_solution'
    assert 'branch and prune over the free faces refuted' in result.message
    assert '% of the placements) before the time budget ran out' in result.message
