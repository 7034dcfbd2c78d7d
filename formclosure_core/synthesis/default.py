"""
The default synthesis method: boundary descent from the u-optimal start, else batched sampling.

The paper's methods test one candidate at a time along a fixed pattern (Method 1) or a gradient
path (Method 2). Here many joint candidates lam (B, 2k) are decided at once by the batched closure
test (``batched.batched_closure``, the same verdict as the reference LP), which costs
about as much for 32 candidates as the reference LP for one. Stages:

1. The u-optimal start (``context.start_point``), tested by the reference LP: when it is
   form-closure it is the answer (no placement in the faces has a smaller u).
2. Boundary descent from the start (``boundary_descent``): one LP a step, each giving the margin
   and its gradient; steps minimize u subject to the linearized margin. When an iterate is
   closure, the closure iterates are the answer (best u first). The descent is local: it gives up
   when its margin stalls (it circles a region it cannot enter) or after ``DESCENT_STEPS`` LPs.
   Then a direction seed (``direction_seeds``: screens, then an LP for each region that passes,
   find where one free finger pushing along one pyramid edge, or its normal, is balanced by the
   other contacts, the other free fingers at the start) gives a closure placement away from the
   start, and the descent runs again from it, its first step back towards the start.
3. Global candidates: per finger, a shifted Halton sample of its face polygon, inset from the
   edges by ``INSET_FRACTION`` of the face's size, plus the face centroid and the start; joint
   placements are seeded random combinations (every sample when k = 1), sorted by u and tested in
   chunks (a small first one, then the rest), smallest u first. The first closure placement
   found has the smallest u of the whole sample.
4. When the sample holds none: ``context.infeasibility`` looks for a proof (for the friction
   cone); when it proves only that the request's pyramids as oriented admit no placement
   (``context.pyramid_only``), the method stops there, with nothing to find; failing both, a
   margin-guided local search (the candidates with the largest LP margin, negative but
   informative, are perturbed at shrinking radii) runs until a closure placement turns up or the
   budget is spent, with a fresh global sample whenever the radius collapses.
5. Refinement towards small u: points on the segment from the best closure placement to the start
   (u is convex, so it decreases along it) and Gaussian perturbations at halving radii, in one
   batch per round; a candidate is accepted when it is closure and has a smaller u. Then a short
   boundary descent from the best placement (``POLISH_STEPS`` LPs).

Candidates are returned best first; ``solve.solve`` confirms them with the reference LP.
"""

import numpy as np

from formclosure_core.geometry.face_sampling import face_samples
from formclosure_core.synthesis.boundary_descent import closure_iterates, descend
from formclosure_core.synthesis.context import infeasibility, MAX_CONFIRMATIONS, MethodOutcome
from formclosure_core.synthesis.context import pyramid_only
from formclosure_core.synthesis.direction_seeds import direction_seed

# LPs of the boundary descent from the u-optimal start (``boundary_descent``), before sampling,
# and from the best placement after refinement (on the benchmark's 240 problems the latter
# lowered the sum of u from 16.10 to 15.48; where it finds nothing it costs one LP).
DESCENT_STEPS = 8
POLISH_STEPS = 4
DEFAULT_SAMPLES = 256
DEFAULT_ROUNDS = 1
# Chunk sizes of stage 2. A batched call's cost is mostly fixed (4 contacts of 8 edges: 1, 32 and
# 258 candidates cost about 0.9, 1.7 and 3.8 ms), so the number of calls matters more than their
# size: a first chunk of FIRST_CHUNK holds the first closure placement of about 70% of the
# generated problems whose start is not closure (benchmarks/synthesis_bench.py), and the rest of
# the sample follows in chunks of LATER_CHUNK (one call for the default 256 samples).
FIRST_CHUNK = 32
LATER_CHUNK = 512
# Points on the segment from the best placement to the start, per refinement round.
SEGMENT_POINTS = 24
# Gaussian perturbations per refinement round, and their first radius as a fraction of the
# distance from the best placement to the start.
LOCAL_POINTS = 24
LOCAL_RADIUS_FRACTION = 0.25
# Margin-guided search: elite size, children per elite, first radius (fraction of sqrt(area)),
# and the radius (same unit) below which a fresh global sample is drawn.
ELITE = 8
CHILDREN = 8
CLIMB_RADIUS = 0.25
CLIMB_RADIUS_MIN = 1e-3


def global_candidates(ctx, samples):
    """
    Return joint candidates (P, 2k) sorted by u, with their u (P,).

    Per finger: ``samples`` Halton points, its centroid and its start coordinates; for k > 1,
    ``samples`` seeded random combinations plus the all-centroid and all-start combinations.
    """
    fingers, k = ctx.fingers, ctx.k
    start = fingers.split(ctx.start)
    centroids = fingers.split(fingers.centroids())
    per = [np.vstack([face_samples(face, samples, ctx.rng), centroids[i], start[i]])
           for i, face in enumerate(fingers.faces)]
    if k == 1:
        joint = per[0]
    else:
        picks = [ctx.rng.integers(len(p), size=samples) for p in per]
        joint = np.hstack([p[idx] for p, idx in zip(per, picks)])
        joint = np.vstack([joint, centroids.reshape(1, -1), start.reshape(1, -1)])
    joint = joint.reshape(-1, 2 * k)
    joint = joint[fingers.contains(joint)]
    u = ctx.objective.value(joint)
    order = np.argsort(u, kind='stable')
    return joint[order], u[order]


class _Tally:
    """Count batched evaluations and keep every placement found closure (plain bookkeeping)."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.evaluations = 0
        self.found = []

    def test(self, lam):
        """Return the batched verdict of ``lam (B, 2k)``; remember the closure ones."""
        lam = np.asarray(lam, dtype=float).reshape(-1, 2 * self.ctx.k)
        verdict = self.ctx.batched(lam)
        self.evaluations += len(lam)
        self.found.extend(lam[verdict.form_closure])
        return verdict

    def best(self):
        """Return the closure placements found, by increasing u, without repeats."""
        if not self.found:
            return []
        lam = np.unique(np.array(self.found), axis=0)
        order = np.argsort(self.ctx.objective.value(lam), kind='stable')
        return list(lam[order])


def first_closure(tally, pool):
    """
    Test ``pool`` (sorted by u) in chunks; return the index of the first closure.

    Chunks of ``FIRST_CHUNK``, then ``LATER_CHUNK`` candidates, the budget checked between them.

    The first chunk is tested whatever the budget says, so that a tight budget still searches.

    Returns
    -------
    index : int or None
        Into ``pool``; None when no candidate is closure or the budget ran out.
    margins : (P,) float
        LP margins of the tested candidates (nan where untested).

    """
    margins = np.full(len(pool), np.nan)
    begin, size = 0, FIRST_CHUNK
    while begin < len(pool) and (begin == 0 or not tally.ctx.expired()):
        verdict = tally.test(pool[begin:begin + size])
        margins[begin:begin + len(verdict)] = verdict.margin
        hits = np.flatnonzero(verdict.form_closure)
        if hits.size:
            return begin + int(hits[0]), margins
        begin, size = begin + size, LATER_CHUNK
    return None, margins


def _sizes(fingers):
    """Return sqrt(area) per lam coordinate, (2k,) float (the scale of each finger's moves)."""
    return np.repeat([np.sqrt(face.area) for face in fingers.faces], 2)


def climb(tally, pool, margins):
    """
    Search for a closure placement by perturbing the candidates of largest LP margin.

    Returns
    -------
    (2k,) float or None
        A placement the batched test calls closure, or None when the budget ran out.

    """
    ctx = tally.ctx
    scale = _sizes(ctx.fingers)
    tested = np.isfinite(margins)
    elite, score = pool[tested], margins[tested]
    radius = CLIMB_RADIUS
    while not ctx.expired():
        if radius < CLIMB_RADIUS_MIN or not len(elite):
            elite, _ = global_candidates(ctx, DEFAULT_SAMPLES)
            score, radius = np.full(len(elite), -np.inf), CLIMB_RADIUS
        top = np.argsort(-score, kind='stable')[:ELITE]
        parents = np.repeat(elite[top], CHILDREN, axis=0)
        children = parents + radius * scale * ctx.rng.standard_normal(parents.shape)
        children = children[ctx.fingers.contains(children, 0.0)]
        if not len(children):
            radius *= 0.5
            continue
        verdict = tally.test(children)
        if verdict.form_closure.any():
            return children[np.flatnonzero(verdict.form_closure)[0]]
        child_score = np.where(np.isnan(verdict.margin), -np.inf, verdict.margin)
        improved = child_score.max() > score[top].max()
        elite = np.vstack([elite[top], children])
        score = np.concatenate([score[top], child_score])
        radius = radius if improved else 0.5 * radius
    return None


def refine(tally, best, rounds):
    """
    Lower u from a closure placement ``best (2k,)``; return the best closure placement found.

    Each round tests, in one batch, points on the segment from ``best`` to the start and
    Gaussian perturbations of ``best`` (radius halving each round).
    """
    ctx = tally.ctx
    u_best = float(ctx.objective.value(best))
    radius = LOCAL_RADIUS_FRACTION * float(np.linalg.norm(ctx.start - best))
    t = np.linspace(0.0, 1.0, SEGMENT_POINTS + 2)[1:-1, None]
    for _ in range(rounds):
        if ctx.expired() or radius <= 0.0:
            break
        segment = best + t * (ctx.start - best)
        noise = ctx.rng.standard_normal((LOCAL_POINTS, 2 * ctx.k)) / np.sqrt(2 * ctx.k)
        batch = np.vstack([segment, best + radius * noise])
        batch = batch[ctx.fingers.contains(batch) & (ctx.objective.value(batch) < u_best)]
        if len(batch):
            verdict = tally.test(batch)
            good = batch[verdict.form_closure & (verdict.margin > ctx.tol.agreement_band)]
            if len(good):
                u = ctx.objective.value(good)
                best, u_best = good[int(np.argmin(u))], float(u.min())
        radius *= 0.5
    return best


def default_method(ctx):
    """
    Run the default method on a prepared ``synthesis.SearchContext``.

    Options: ``descent_steps`` (LPs of each boundary descent, from the start and from a direction
    seed, default 8, and at most ``POLISH_STEPS`` after refinement; 0 skips them and the seed),
    ``samples`` (joint candidates per global sample, default 256), ``rounds`` (refinement
    rounds, default 1), ``seed``.

    Returns
    -------
    synthesis.MethodOutcome

    """
    verdict = ctx.reference(ctx.start)
    if verdict.form_closure:
        return MethodOutcome((ctx.start,), 0, 1, 'the u-optimal start is form-closure')
    steps = int(ctx.option('descent_steps', DESCENT_STEPS))
    found, tested, stage, iterations = _descents(ctx, verdict, steps)
    if found is not None:
        return MethodOutcome((found,), iterations, tested,
                             f'default method: the u-optimal start, {stage}; '
                             f'{tested} placements tested')
    samples = int(ctx.option('samples', DEFAULT_SAMPLES))
    rounds = int(ctx.option('rounds', DEFAULT_ROUNDS))
    tally = _Tally(ctx)
    tally.evaluations = tested - 1  # every test since the start's
    pool, _ = global_candidates(ctx, samples)
    index, margins = first_closure(tally, pool)
    stage = ', then '.join([stage] * bool(stage) + [f'{len(pool)} sampled joint placements'])
    if index is None:
        reason = None if ctx.expired() else infeasibility(ctx)
        if reason is not None:
            return MethodOutcome((), 1, tally.evaluations + 1, stage, reason)
        if pyramid_only(ctx) is not None:  # proved: these pyramids admit no placement
            return MethodOutcome((), 1, tally.evaluations + 1, stage)
        proof = ctx.cache.get('proof')
        if proof is not None and proof.witness is not None:
            found = proof.witness  # confirmed by the reference test at the cell's centre
            tally.found.append(found)
            stage += f', then branch and prune ({proof.boxes} cells) found a placement'
        else:
            found = climb(tally, pool, margins)
            stage += ', then a margin-guided local search'
        if found is None:
            return _outcome(tally, 1, stage + ctx.budget.ending(' until the time budget ran out'))
        best = found
    else:
        best = pool[index]
    refine(tally, best, rounds)
    polish_steps = min(POLISH_STEPS, steps)
    polish = descend(ctx, tally.best()[0], polish_steps) if tally.found and polish_steps else None
    stage += f', then {rounds} refinement rounds'
    if polish is not None:
        tally.evaluations += polish.tests
        tally.found.extend(closure_iterates(polish.iterates))
        stage += f' and a boundary descent of {len(polish.iterates)} LPs'
    return _outcome(tally, 1 + rounds, stage)


def _descents(ctx, verdict, steps):
    """
    Run the boundary descent from the start, then from a direction seed when it found nothing.

    Parameters
    ----------
    ctx : synthesis.SearchContext
    verdict : lp.ClosureVerdict
        The reference test at the start (not closure).
    steps : int
        LPs of each descent (``descent_steps``); 0 runs neither, nor the seed.

    Returns
    -------
    found : (2k,) float or None
        The best closure iterate the reference test confirms.
    tested : int
        Closure tests so far, the start's included.
    stage : str
        What was run and found, for the result's message ('' when nothing ran).
    iterations : int
        Descent iterates (LPs), the start's included.

    """
    if steps <= 0:
        return None, 1, '', 0
    start = descend(ctx, ctx.start, steps, first=verdict)
    found = _confirmed(ctx, start.iterates)
    if found is not None:
        return (found, start.tests, f'then {_steps(len(start.iterates) - 1)} (linearized LP '
                'margin)' + _screened(start), len(start.iterates))
    parts = [f'{_steps(len(start.iterates) - 1)}{_screened(start)} that found none'] * (
        len(start.iterates) > 1)
    seed, seed_tests, seed_margin = direction_seed(ctx)
    seeded = (descend(ctx, seed, steps, outside=start.iterates[0], seed_margin=seed_margin)
              if seed is not None else None)
    found = _confirmed(ctx, seeded.iterates) if seeded is not None else None
    where = f'{seed_tests} closure tests of one pushing direction at the face corners'
    if seeded is not None:
        parts.append(f'a direction seed ({where}) and {_steps(seeded.lps)} from it'
                     + _screened(seeded) + ('' if found is not None else ' that found none'))
    elif seed_tests:
        parts.append(f'no direction seed ({where})')
    tested = start.tests + seed_tests + (seeded.tests if seeded is not None else 0)
    iterations = start.lps + (seeded.lps if seeded is not None else 0)
    return found, tested, ', then '.join(parts), iterations


def _steps(count):
    """Return 'N boundary-descent step(s)'."""
    return f'{count} boundary-descent step' + 's' * (count != 1)


def _screened(descent):
    """Return ' (N screened placements)' for a descent that screened its steps, else ''."""
    return f' ({descent.screens} screened placements)' if descent.screens else ''


def _confirmed(ctx, iterates):
    """
    Return the best closure iterate the reference test confirms, or None.

    The reference test here is cached for ``solve.confirm``; should it reject every closure
    iterate, the method goes on searching.
    """
    return next((lam for lam in closure_iterates(iterates) if ctx.reference(lam).form_closure),
                None)


def _outcome(tally, iterations, stage):
    searched = (f'default method: the u-optimal start, {stage}; '
                f'{tally.evaluations + 1} placements tested')
    return MethodOutcome(tuple(tally.best()[:MAX_CONFIRMATIONS]), iterations,
                         tally.evaluations + 1, searched)
