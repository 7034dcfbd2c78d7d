"""
Slip-tolerant placements: certified contact regions of a placement, and moves deeper into them.

Every confirmed answer gets independent contact regions (``closure.regions``): convex polygons on
the contacts' faces such that every grasp with each contact anywhere in its own region is
form-closure (unless the request turns them off, ``Problem.contact_regions``: then each region is
its contact). A free finger's *slip radius* is the radius of the largest disk about it inside its
region (mesh units). ``settle`` turns the method's answer into the one ``solve`` reports:

- objective ``centroid`` or ``com_projection`` with ``slip_tolerance`` 0 (the paper's behaviour):
  the answer itself, with its regions;
- a ``slip_tolerance`` the answer's free fingers do not all meet: ``deepen`` from the answer, then
  a bisection back towards the answer along the segment to the first placement that meets it, so
  that u grows no more than needed;
- objective ``robust``: the largest smallest free-finger slip radius found by ``deepen`` from the
  answer and from the face centres, ties broken by u (the centroid index).

``deepen`` is a fixed-point iteration: move every free finger to the centre of the largest disk
inside its current region (the polygon's Chebyshev centre, a 3-variable LP). The moved grasp lies
in the regions, so it is form-closure by their certificate (the reference LP still confirms it);
then its own regions are computed and the move repeats until the smallest slip radius stalls or
the time budget ends. Every placement ``settle`` returns is confirmed by the reference LP.
"""

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import linprog

from formclosure_core.budget import spend
from formclosure_core.closure.contact_model import column_counts
from formclosure_core.closure.regions import contact_regions, edge_half_planes, NOT_COMPUTED
from formclosure_core.closure.regions import point_regions
from formclosure_core.synthesis.context import objective_reference

# deepen: at most this many moves, stopping after STALL_ROUNDS moves that raise the smallest
# free-finger slip radius by less than STALL_GAIN (relative).
MAX_ROUNDS = 30
STALL_ROUNDS = 2
STALL_GAIN = 1e-3
# Bisection steps along the segment from the answer to a placement that meets slip_tolerance.
BISECTIONS = 8
# Slip radii closer than this (relative to L) count as equal for the robust objective's ties.
TIE_FRACTION = 1e-9


@dataclass(frozen=True)
class Placement:
    """
    A confirmed placement of the free fingers with its regions.

    Attributes
    ----------
    lam : (2k,) float
        The free fingers' face coordinates (``context`` joint form), mesh units.
    verdict : lp.ClosureVerdict
        The reference LP's (form-closure).
    regions : closure.regions.ContactRegions
        Of every contact, fixed first.
    slip : float
        The smallest free-finger slip radius, mesh units.
    u : float
        The problem's index u at ``lam`` (the centroid one for ``robust``), mesh units squared.

    """

    lam: np.ndarray
    verdict: Any
    regions: Any
    slip: float
    u: float


@dataclass(frozen=True)
class Settled:
    """``settle``'s outcome: the placement to answer with, or the best one when it falls short."""

    placement: Placement
    meets_tolerance: bool
    tried: int


def placement_regions(ctx, lam):
    """
    Return the contact regions of the placement ``lam (2k,)`` (cached per lam).

    Contacts in ``Result`` order: the fixed ones at their faces' coordinates, then the free
    fingers; the wrenches are the reference test's (``SearchContext.rebuilt_wrenches``). With
    ``problem.contact_regions`` False, each region is its contact (``point_regions``, kind
    ``NOT_COMPUTED``, no epsilon: ``solve.quality_of`` takes it from the wrench hull).
    """
    lam = np.asarray(lam, dtype=float)
    key = ('regions', lam.tobytes())
    if key not in ctx.cache:
        problem = ctx.problem
        lams = np.concatenate([np.array([c.lam for c in problem.fixed_contacts],
                                        dtype=float).reshape(-1, 2),
                               ctx.fingers.split(lam)])
        if not problem.contact_regions:
            ctx.cache[key] = point_regions(lams, 0.0, NOT_COMPUTED)
            return ctx.cache[key]
        faces = [problem.obj.faces[c.face] for c in problem.fixed_contacts] + \
            list(ctx.fingers.faces)
        layout = column_counts(problem.models, problem.m)  # each contact's columns
        ctx.cache[key] = contact_regions(ctx.rebuilt_wrenches(lam), layout, faces, lams,
                                         problem.obj.characteristic_length, ctx.tol,
                                         ctx.reference(lam).alpha)
    return ctx.cache[key]


def placement(ctx, lam, verdict):
    """Return the ``Placement`` of a confirmed ``lam``."""
    regions = placement_regions(ctx, lam)
    fixed = len(ctx.problem.fixed_contacts)
    return Placement(np.asarray(lam, dtype=float), verdict, regions,
                     float(np.min(regions.slip_radii[fixed:])),
                     objective_reference(ctx.problem, ctx.fingers, lam))


def settle(ctx, lam, verdict, objective, slip_tolerance):
    """
    Return the placement ``solve`` answers with, starting from the method's confirmed answer.

    Parameters
    ----------
    ctx : SearchContext
        Prepared with the index u the method minimized (``centroid`` for ``robust``).
    lam : (2k,) float
        The confirmed answer.
    verdict : lp.ClosureVerdict
    objective : str
        The request's objective.
    slip_tolerance : float
        Mesh units.

    Returns
    -------
    Settled
        ``meets_tolerance`` False: no placement found whose free fingers all have slip radius
        >= ``slip_tolerance``; ``placement`` is then the one with the largest.

    """
    answer = placement(ctx, lam, verdict)
    if objective != 'robust' and answer.slip >= slip_tolerance:
        return Settled(answer, True, 1)
    seen = [answer] + deepen(ctx, answer)
    if objective == 'robust':
        for start in _centre_starts(ctx):
            seen += [start] + deepen(ctx, start)
        best = max(seen, key=lambda p: _robust_key(ctx, p))
        return Settled(best, best.slip >= slip_tolerance, len(seen))
    good = [p for p in seen if p.slip >= slip_tolerance]
    if not good:
        return Settled(max(seen, key=lambda p: p.slip), False, len(seen))
    closer = _bisect_towards(ctx, answer, good[0], slip_tolerance)
    good += closer
    return Settled(min(good, key=lambda p: p.u), True, len(seen) + len(closer))


def deepen(ctx, start):
    """
    Return the placements met moving every free finger to its region's Chebyshev centre.

    Stops after ``MAX_ROUNDS`` moves, ``STALL_ROUNDS`` moves without a relative gain of
    ``STALL_GAIN`` in the smallest free slip radius, a move the reference LP does not confirm
    (the certificate says it cannot happen; the reference test has the last word) or the time
    budget.
    """
    found, current, best, stalled = [], start, start.slip, 0
    fixed = len(ctx.problem.fixed_contacts)
    for _ in range(MAX_ROUNDS):
        if ctx.expired():
            break
        polygons = current.regions.polygons[fixed:]
        centres = [chebyshev_centre(polygon) for polygon in polygons]
        if any(c is None for c in centres):
            break
        lam = np.concatenate(centres)
        verdict = ctx.reference(lam)
        if not verdict.form_closure or not bool(ctx.fingers.contains(lam, ctx.face_slack)):
            break
        current = placement(ctx, lam, verdict)
        found.append(current)
        stalled = stalled + 1 if current.slip <= best * (1.0 + STALL_GAIN) else 0
        best = max(best, current.slip)
        if stalled >= STALL_ROUNDS:
            break
    return found


def chebyshev_centre(polygon):
    """
    Return the centre of the largest disk inside a convex polygon (q, 2), or None.

    The LP ``max r  s.t.  n_e . x + r <= o_e`` over the polygon's edges (unit outward normals
    ``n_e``), solved by HiGHS (``scipy.optimize.linprog``). None for fewer than 3 corners or a
    solver failure.
    """
    polygon = np.asarray(polygon, dtype=float)
    if len(polygon) < 3:
        return None
    normals, offsets = edge_half_planes(polygon)
    A = np.column_stack([normals, np.ones(len(normals))])
    spend(1)  # one unit of search work (``budget``)
    result = linprog([0.0, 0.0, -1.0], A_ub=A, b_ub=offsets,
                     bounds=[(None, None), (None, None), (0.0, None)], method='highs')
    return result.x[:2] if result.status == 0 else None


def _centre_starts(ctx):
    """Return the confirmed placements with every free finger at its face's Chebyshev centre."""
    centres = [chebyshev_centre(face.loops_2d[0]) if face.is_convex else None
               for face in ctx.fingers.faces]
    if any(c is None for c in centres) or ctx.expired():
        return []
    lam = np.concatenate(centres)
    verdict = ctx.reference(lam)
    return [placement(ctx, lam, verdict)] if verdict.form_closure else []


def _robust_key(ctx, p):
    """Larger is better: the slip radius (ties within ``TIE_FRACTION * L``), then a smaller u."""
    step = TIE_FRACTION * float(ctx.problem.obj.characteristic_length)
    return (np.floor(p.slip / step), -p.u)


def _bisect_towards(ctx, answer, good, slip_tolerance):
    """
    Return the placements between ``answer`` and ``good`` that meet the tolerance (bisection).

    The point ``answer + t (good - answer)`` with the smallest t found whose free fingers all
    meet ``slip_tolerance``, after ``BISECTIONS`` halvings of [0, 1]; u is convex along the
    segment and smallest near the answer, so a smaller t usually means a smaller u.
    """
    low, high, found = 0.0, 1.0, []
    for _ in range(BISECTIONS):
        if ctx.expired():
            break
        t = 0.5 * (low + high)
        lam = answer.lam + t * (good.lam - answer.lam)
        verdict = ctx.reference(lam)
        candidate = None
        if verdict.form_closure and bool(ctx.fingers.contains(lam, ctx.face_slack)):
            candidate = placement(ctx, lam, verdict)
        if candidate is not None and candidate.slip >= slip_tolerance:
            found.append(candidate)
            high = t
        else:
            low = t
    return found

