"""
Direction seeds: closure placements found by fixing the direction one free finger pushes.

One free finger at lam_i pushing along a fixed direction f of its friction pyramid (an edge, or
the inward normal) exerts the wrench w_f(lam_i) = (f, (p(lam_i) - c) x f / L), affine in lam_i
(``synthesis.AffineWrenches``; a direction is a weight vector x over the finger's m edge columns,
w_f = W_i(lam_i) x). Hold every other contact where it is: the fixed contacts and the other free
fingers (at the u-optimal start). If those balance w_f with strictly positive weights on all
their columns, and their columns span R^6, then -w_f(lam_i) is inside the cone K of their
wrenches and the grasp is form-closure (for any wrench v, v - s w_f lies in K for s large enough).
For a fixed f that set of lam_i is convex: the region P_f.

Finding a point of P_f is one margin LP (``closure.lp``): a point of the face is a convex
combination lam_i = sum_j g_j v_j of the vertices v_j of its outer loop, and w_f is affine, so
w_f(lam_i) = sum_j g_j w_f(v_j). The margin LP on the columns [other wrenches | w_f(v_1) ..
w_f(v_q)] is positive exactly when weights beta > 0 and g > 0 exist with
G beta + sum_j g_j w_f(v_j) = 0, i.e. when P_f meets the inside of the face's convex hull, and
its weights give that point, lam_i = sum_j g_j v_j / sum_j g_j (deep inside P_f: every weight is
at least the margin). Most of these corner matrices have no such weights (on Example 2, 8 of
9), so each is first screened (``closure.screen``, one NNLS: does its margin reach
``tol.agreement_band``?), and only those that pass are solved for their deep points: one by one
with the reference LP when there are at most ``ONE_BY_ONE``, else by one batched test
(``closure.batched``, whose verified weights give the points). On Example 2 that is 9 screens and
one LP where the batched test of all 9 took 1.1-1.5 ms.

The regions P_f of the pyramid's edges and normal cover only part of the closure region (other
directions are mixtures, and the other fingers may move too), but where the closure region lies
away from the u-optimal start, out of reach of local steps from it (the paper's Example 2 as
read in test/test_synthesis.py: a thin strip), a seed in it lets ``boundary_descent`` slide along
its boundary towards small u. A seed is only a start: the descent decides every iterate with the
LP on the whole grasp, and ``solve.confirm`` checks the answer with the reference test.
"""

import numpy as np

from formclosure_core.closure.batched import batched_closure
from formclosure_core.closure.contact_model import column_counts
from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.screen import margin_reaches

# At most this many vertices of a face's outer loop become corner columns (a finely tessellated
# round cap would otherwise make the batched test's matrices wide); fewer vertices span a smaller
# polygon inside the face's convex hull, so a deep point stays a valid seed.
MAX_CORNERS = 32
# Corner matrices that pass the screen are solved by the reference LP one by one up to this many
# (about 0.3 ms each), by the batched test when more pass (about 0.9 ms for one, 1.3 ms for 32).
ONE_BY_ONE = 2


def free_columns(ctx):
    """Return the number of columns q_i of every free finger, ``(k,) int`` (its own model's)."""
    return column_counts(ctx.problem.finger_models, ctx.problem.m)


def finger_block(ctx, finger):
    """Return the slice of W's columns that are free finger ``finger``'s (after the fixed)."""
    counts = free_columns(ctx)
    start = ctx.wrenches.base.shape[1] - int(counts[finger:].sum())
    return slice(start, start + int(counts[finger]))


def finger_directions(m):
    """
    Return the pushing directions tried, as weights over a finger's m columns, (m + 1, m).

    m is the finger's own number of columns (``free_columns``). Rows 0 .. m - 1 are the
    columns (the pyramid's edges; for a soft finger, each edge with either torsion; for a
    frictionless one, its normal), row m the inward normal (all columns equally: their sum is
    along the normal, and a soft finger's torsions cancel).
    """
    return np.vstack([np.eye(m), np.full((1, m), 1.0 / m)])


def corner_matrices(ctx, lam, finger, directions):
    """
    Return the wrench matrices of every other contact plus one finger's directions at its corners.

    Parameters
    ----------
    ctx : synthesis.SearchContext
    lam : (2k,) float
        Where the other free fingers stay (their columns join the fixed contacts').
    finger : int
        The free finger that pushes along ``directions``.
    directions : (D, q_f) float
        Weights over that finger's q_f columns (its model's: ``free_columns``).

    Returns
    -------
    W : (D, 6, N - q_f + q) float
        The other N - q_f columns of W(lam), then w_f(v_i) at q vertices of the finger's face's
        outer loop (all of them, or every j-th when there are more than ``MAX_CORNERS``).
    corners : (q, 2) float
        Those vertices, the face's lam frame (mesh units).

    """
    block = finger_block(ctx, finger)
    others = np.delete(ctx.wrenches.at(lam), block, axis=1)
    loop = np.asarray(ctx.fingers.faces[finger].loops_2d[0], dtype=float)
    corners = loop[::-(-len(loop) // MAX_CORNERS)]  # every j-th vertex: a polygon in the face
    base = ctx.wrenches.base[:, block] @ directions.T                                 # (6, D)
    slopes = ctx.wrenches.slopes[2 * finger:2 * finger + 2, :, block]                  # (2, 6, m)
    slope = np.einsum('aim,dm->dai', slopes, directions)                              # (D, 2, 6)
    pushed = base.T[:, :, None] + np.einsum('qa,dai->diq', corners, slope)           # (D, 6, q)
    fixed = np.broadcast_to(others, (len(directions),) + others.shape)
    return np.concatenate([fixed, pushed], axis=2), corners


def deep_points(ctx, lam):
    """
    Return the deep point of every finger's and direction's region, and the tests run.

    Finger i pushes along each ``finger_directions`` row with the other free fingers at ``lam``.
    The corner matrices of all fingers are made one width, for one screen and one batched test:
    the corner lists of different faces are padded to one length by repeating a vertex, and
    where fingers have different numbers of columns (their models), the other contacts' columns
    of a finger with fewer are padded by repeating the first of them (a repeated column changes
    no verdict and no point: its weight may be split between the copies).

    Parameters
    ----------
    ctx : synthesis.SearchContext
        With at least one contact besides each free finger.
    lam : (2k,) float

    Returns
    -------
    deep : (k, d, 2k) float
        d = the largest number of directions of a finger (q_i + 1). ``lam`` with finger i at
        lam_i = sum_j g_j v_j / sum_j g_j from the corner matrix's verified LP weights (in the
        face's convex hull, not clipped); nan where the corner matrix fails the screen or is not
        form-closure, and past a finger's own directions. The LP's optimal weights need not be
        unique (only the smallest is fixed), so the reference LP and the batched test may give
        different deep points of one region.
    tests : int
        Screens (one per corner matrix) and LPs (one per matrix that passed).
    margins : (k, d) float
        The corner matrices' LP margins where ``deep`` is finite, else nan.

    """
    counts = free_columns(ctx)
    blocks = [corner_matrices(ctx, lam, i, finger_directions(int(counts[i])))
              for i in range(ctx.k)]
    q = max(len(corners) for _, corners in blocks)
    others = [w.shape[2] - len(c) for w, c in blocks]
    most = max(others)
    W = np.concatenate([np.concatenate([w[:, :, :1].repeat(most - o, axis=2), w,
                                        np.repeat(w[:, :, -1:], q - len(c), axis=2)], axis=2)
                        for (w, c), o in zip(blocks, others)])
    corners = np.stack([np.vstack([c, np.repeat(c[-1:], q - len(c), axis=0)]) for _, c in blocks])
    rows = counts + 1  # directions of each finger
    finger_of = np.repeat(np.arange(ctx.k), rows)
    direction_of = np.concatenate([np.arange(r) for r in rows])
    passed = np.flatnonzero([margin_reaches(w, ctx.tol.agreement_band).reached for w in W])
    weights, margins = _verified_weights(ctx, W[passed])
    moved = np.full((len(W), 2), np.nan)
    corner_weights = weights[:, W.shape[2] - q:]
    moved[passed] = (np.einsum('pq,pqa->pa', corner_weights, corners[finger_of[passed]])
                     / corner_weights.sum(axis=1, keepdims=True))
    found = np.flatnonzero(np.isfinite(moved[:, 0]))
    d = int(rows.max())
    deep = np.full((ctx.k, d, ctx.k, 2), np.nan)
    deep[finger_of[found], direction_of[found]] = ctx.fingers.split(lam)
    deep[finger_of[found], direction_of[found], finger_of[found]] = moved[found]
    all_margins = np.full(len(W), np.nan)
    all_margins[passed] = margins
    kept = np.full((ctx.k, d), np.nan)
    kept[finger_of[found], direction_of[found]] = all_margins[found]
    return deep.reshape(ctx.k, d, 2 * ctx.k), len(W) + len(passed), kept


def _verified_weights(ctx, W):
    """
    Return the verified LP weights (P, N) and margins (P,) of corner matrices W (P, 6, N).

    nan where not closure. The reference LP one by one for at most ``ONE_BY_ONE`` matrices, else
    the batched test.
    """
    if len(W) > ONE_BY_ONE:
        verdict = batched_closure(W, ctx.tol)
        closure = verdict.form_closure
        return (np.where(closure[:, None], verdict.weights, np.nan),
                np.where(closure, verdict.margin, np.nan))
    weights, margins = np.full(W.shape[::2], np.nan), np.full(len(W), np.nan)
    for i, w in enumerate(W):
        verdict = reference_closure(w, ctx.tol)
        if verdict.form_closure:
            weights[i], margins[i] = verdict.alpha, verdict.margin
    return weights, margins


def direction_seed(ctx):
    """
    Return the deep point with the smallest u, clipped into the faces, or None.

    The other free fingers stay at the u-optimal start.

    Parameters
    ----------
    ctx : synthesis.SearchContext

    Returns
    -------
    seed : (2k,) float or None
        None when a free finger is the only contact or no region meets its face.
    tested : int
        Closure tests run (``deep_points``).
    margin : float
        The LP margin of the seed's corner matrix (nan without a seed): how deep the seed lies
        in its region, a stand-in for the whole grasp's margin there.

    """
    if ctx.problem.n_contacts < 2:
        return None, 0, np.nan
    deep, tests, margins = deep_points(ctx, ctx.start)
    deep, margins = deep.reshape(-1, 2 * ctx.k), margins.ravel()
    found = np.flatnonzero(np.isfinite(deep[:, 0]))
    if not len(found):
        return None, tests, np.nan
    best = found[int(np.argmin(ctx.objective.value(deep[found])))]
    return ctx.fingers.clip(deep[best]), tests, float(margins[best])
