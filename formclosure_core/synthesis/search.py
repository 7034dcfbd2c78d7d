"""
The paper's Method 1 (its section 3.4.2 and Algorithm 2): emptiness checks, searched in layers.

Per problem, once: Algorithm 1 on the forces (``context.reduction_of``), which do not depend on
lam; its combinations M give the reduced 3-D points ``Q(lam) = Q0 + sum_j lam_j dQ_j`` (K, 3)
(``reduction.reduced_points`` of the affine wrenches' base and slopes). Per candidate lam: the
paper's Proposition 3 test (``paper.paper_closure_reduced``): the two inequality systems
(14) ``A z <= d`` and (15) ``A z <= -d`` with ``A = Q[:, :2]``, ``d = Q[:, 2]``, in their
non-strict form (Proposition 4: the grasp is not form-closure iff either is consistent) and
relaxed by a conservative margin, must both be empty, each decided by the emptiness check of the
paper's section 3.4.2 (``emptiness.is_empty``), and the projections ``A`` must positively span
R^2 (the case c3 = 0 that neither proposition states; see ``inequality_systems``). The reference
LP confirms the answer afterwards (``solve.solve``).

Search (Algorithm 2): step 1 the start that minimizes u inside the faces; step 2 test it;
step 3 layers r = 0..p: 8 * 2^r directions at radius (r + 1) * ``radius_step`` around the start
(one radius per finger: a direction d of R^{2k} moves finger i by (r + 1) step_i (d_2i, d_2i+1)),
each candidate moved into every face polygon where it left it (the paper's edge constraints
f(lam) <= 0; ``PlanarFace.clip`` projects onto the exact polygon, non-convex faces too). Within
a layer candidates are tested by increasing u, and the first form-closure one ends the search
(the smallest u of its layer). With one free finger the directions are the angles
2 pi j / (8 * 2^r); with k > 1 fingers (lam in R^{2k}) they are 8 * 2^r seeded quasi-uniform
unit vectors of R^{2k} (Gaussian, normalized).

Defaults: ``layers`` p = 6 (1016 directions in all); ``radius_step`` of finger i = the largest
distance from its start to a vertex of its face divided by p + 1, so the last layer reaches every
corner of every face (an explicit ``radius_step`` serves every finger).
"""

import numpy as np

from formclosure_core.closure.paper import paper_closure_reduced
from formclosure_core.closure.reduction import reduced_points
from formclosure_core.synthesis.context import infeasibility, MethodOutcome, reduction_of

DEFAULT_LAYERS = 6
BASE_DIRECTIONS = 8


def directions(count, dim, rng):
    """
    Return ``count`` unit directions of R^dim, (count, dim) float.

    dim = 2: the evenly spaced angles 2 pi j / count; otherwise seeded Gaussian vectors,
    normalized (the paper gives no rule for R^{2k}).

    Examples
    --------
    >>> np.round(directions(4, 2, None), 12).tolist()
    [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [-0.0, -1.0]]

    """
    if dim == 2:
        angles = 2.0 * np.pi * np.arange(count) / count
        return np.column_stack([np.cos(angles), np.sin(angles)])
    vectors = rng.standard_normal((count, dim))
    return vectors / np.linalg.norm(vectors, axis=1, keepdims=True)


def default_radius_steps(ctx, layers):
    """
    Return the default radius step of each finger, (k,) float, mesh units.

    The farthest vertex of the finger's face from its start coordinates, divided by p + 1: the
    last layer reaches every corner of every face.
    """
    per = ctx.fingers.split(ctx.start)
    return np.array([float(np.max(np.linalg.norm(np.asarray(face.loops_2d[0]) - per[i], axis=1)))
                     for i, face in enumerate(ctx.fingers.faces)]) / (layers + 1)


class ReducedPoints:
    """Q(lam) = Q0 + sum_j lam_j dQ_j, the reduced points as an affine function of lam."""

    def __init__(self, ctx, reduction):
        self.base = reduced_points(reduction, ctx.wrenches.base)
        self.slopes = reduced_points(reduction, ctx.wrenches.slopes)

    def at(self, lam):
        """Return Q(lam), (K, 3) float (torque / L)."""
        return self.base + np.tensordot(np.asarray(lam, dtype=float), self.slopes, axes=1)


def systems_empty(Q, tol):
    """
    Return whether reduced points Q (K, 3) pass the Proposition 3 test.

    Systems (14) and (15) (non-strict, relaxed by the conservative margin) both empty and the
    2-D projection positively spanning R^2: ``paper.paper_closure_reduced``.
    """
    return bool(paper_closure_reduced(Q, tol).form_closure)


def layer_candidates(ctx, radius, count):
    """
    Return one layer's candidates in the faces, by increasing u, (n, 2k) float.

    Points outside a face are moved to its nearest point (``PlanarFace.clip``), so they meet the
    edge constraints; repeats are dropped.

    Parameters
    ----------
    radius : float or (k,) float
        Mesh units; one per finger scales that finger's part of each direction.
    count : int
        Directions in R^{2k}.

    """
    scale = np.repeat(np.broadcast_to(np.asarray(radius, dtype=float), (ctx.k,)), 2)
    lam = ctx.start + scale * directions(count, 2 * ctx.k, ctx.rng)
    lam = np.unique(ctx.fingers.clip(lam), axis=0)
    return lam[np.argsort(ctx.objective.value(lam), kind='stable')]


def search(ctx):
    """
    Run the paper's Method 1 on a prepared ``synthesis.SearchContext``.

    Options: ``layers`` (p, default 6), ``radius_step`` (mesh units, for every finger; default
    one per finger, see the module docstring), ``seed``.

    Returns
    -------
    synthesis.MethodOutcome

    """
    reduction = reduction_of(ctx)
    if not reduction.feasible:
        return MethodOutcome((), 0, 0, 'search method: Algorithm 1 stopped early',
                             infeasibility(ctx))
    points = ReducedPoints(ctx, reduction)
    layers = int(ctx.option('layers', DEFAULT_LAYERS))
    step = np.broadcast_to(ctx.option('radius_step', default_radius_steps(ctx, layers)),
                           (ctx.k,)).astype(float)
    evaluations = 1
    if _accepted(ctx, points, ctx.start):
        return MethodOutcome((ctx.start,), 0, 1, 'search method: the u-optimal start is '
                             'form-closure by the emptiness check')
    for r in range(layers + 1):
        for lam in layer_candidates(ctx, (r + 1) * step, BASE_DIRECTIONS * 2 ** r):
            if ctx.expired():
                return MethodOutcome((), r, evaluations,
                                     _searched(r, step, evaluations, ctx.budget))
            evaluations += 1
            if _accepted(ctx, points, lam):
                return MethodOutcome((lam,), r + 1, evaluations,
                                     _searched(r, step, evaluations))
    return MethodOutcome((), layers + 1, evaluations, _searched(layers, step, evaluations))


def _accepted(ctx, points, lam):
    """
    Return whether ``lam`` is form-closure by the emptiness check and not vetoed by the LP.

    The emptiness check of systems (14)/(15) decides, as in the paper. A placement it accepts is
    also put to the reference LP (cached: the very test the final confirmation makes), which can
    only veto a disagreement inside the tolerance band; the search then goes on rather than
    ending with a placement that the confirmation would refuse.
    """
    return systems_empty(points.at(lam), ctx.tol) and ctx.reference(lam).form_closure


def _searched(layer, step, evaluations, ended=None):
    """The search's account; ``ended``: the ``Budget`` that stopped it, if one did."""
    steps = ', '.join(f'{s:.4g}' for s in step)
    text = (f'search method: the u-optimal start and layers 0..{layer} (8 * 2^r directions at '
            f'radius (r + 1) * [{steps}]), {evaluations} placements tested by the emptiness '
            f'check of systems (14) and (15) on the reduced points')
    return text + ('' if ended is None else ended.ending('; the time budget ran out'))
