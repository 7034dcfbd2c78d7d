"""
Direction seeds: closure placements of one free finger found by fixing the direction it pushes.

One free finger (k = 1) at lam pushing along a fixed direction f of its friction pyramid (an edge,
or the inward normal) exerts the wrench w_f(lam) = (f, (p(lam) - c) x f / L), affine in lam
(``synthesis.AffineWrenches``; a direction is a weight vector x over the finger's m edge columns,
w_f = W_free(lam) x). If the fixed contacts balance it with strictly positive weights on all their
columns, and their columns span R^6, then -w_f(lam) is inside the cone K of the fixed wrenches and
the grasp is form-closure (for any wrench v, v - s w_f lies in K for s large enough). For a fixed
f that set of lam is convex: the region P_f.

Finding a point of P_f is one margin LP (``closure_lp``): a point of the face is a convex
combination lam = sum_i g_i v_i of the vertices v_i of its outer loop, and w_f is affine, so
w_f(lam) = sum_i g_i w_f(v_i). The margin LP on the columns [fixed wrenches | w_f(v_1) .. w_f(v_q)]
is positive exactly when fixed weights beta > 0 and corner weights g > 0 exist with
G beta + sum_i g_i w_f(v_i) = 0, i.e. when P_f meets the inside of the face's convex hull, and
its weights give that point, lam = sum_i g_i v_i / sum_i g_i (deep inside P_f: every weight is at
least the margin). All directions are decided by one batched test (``closure_batched``, whose
verified weights give the points).

The regions P_f of the pyramid's edges and normal cover only part of the closure region (other
directions are mixtures), but where the closure region is a thin strip that local steps from the
u-optimal start cannot find (the paper's Example 2 as read in test/test_synthesis.py), a seed in
it lets ``boundary_descent`` slide along its boundary towards small u. A seed is only a start:
the descent decides every iterate with the LP on the whole grasp, and ``synthesis.confirm``
checks the answer with the reference test.
"""

import numpy as np

from formclosure_core.closure_batched import batched_closure


def finger_directions(m):
    """
    Return the pushing directions tried, as weights over a finger's m edge columns, (m + 1, m).

    Rows 0 .. m - 1 are the pyramid's edges, row m the inward normal (all edges equally: their sum
    is along the normal).
    """
    return np.vstack([np.eye(m), np.full((1, m), 1.0 / m)])


def corner_matrices(ctx, directions):
    """
    Return the wrench matrices of the fixed contacts plus one direction at the face's corners.

    Parameters
    ----------
    ctx : synthesis.SearchContext
        One free finger (k = 1).
    directions : (D, m) float
        Weights over the free finger's edge columns.

    Returns
    -------
    W : (D, 6, n + q) float
        The n fixed columns, then w_f(v_i) at the q vertices of the face's outer loop.
    corners : (q, 2) float
        Those vertices, lam frame (mesh units).

    """
    m = ctx.problem.m
    n = ctx.wrenches.base.shape[1] - m
    corners = np.asarray(ctx.fingers.faces[0].loops_2d[0], dtype=float)
    base = ctx.wrenches.base[:, n:] @ directions.T                       # (6, D)
    slope = np.einsum('aim,dm->dai', ctx.wrenches.slopes[:, :, n:], directions)  # (D, 2, 6)
    pushed = base.T[:, :, None] + np.einsum('qa,dai->diq', corners, slope)      # (D, 6, q)
    fixed = np.broadcast_to(ctx.wrenches.base[:, :n], (len(directions), 6, n))
    return np.concatenate([fixed, pushed], axis=2), corners


def deep_points(ctx):
    """
    Return the deep point of every direction's region, from one batched test.

    Parameters
    ----------
    ctx : synthesis.SearchContext
        One free finger (k = 1) and at least one fixed contact.

    Returns
    -------
    (m + 1, 2) float
        Per ``finger_directions`` row: lam = sum_i g_i v_i / sum_i g_i from the corner matrix's
        verified LP weights (in the face's convex hull, not clipped), nan where the batched
        test does not call the corner matrix form-closure.

    """
    W, corners = corner_matrices(ctx, finger_directions(ctx.problem.m))
    verdict = batched_closure(W, ctx.tol)
    weights = verdict.weights[:, W.shape[2] - len(corners):]
    deep = weights @ corners / weights.sum(axis=1, keepdims=True)
    deep[~verdict.form_closure] = np.nan
    return deep


def direction_seed(ctx):
    """
    Return the deep point with the smallest u, clipped into the face, or None.

    Parameters
    ----------
    ctx : synthesis.SearchContext

    Returns
    -------
    seed : (2,) float or None
        None when k != 1, there are no fixed contacts, or no direction's region meets the face.
    tested : int
        Corner matrices tested (closure-test evaluations).

    """
    if ctx.k != 1 or not ctx.problem.fixed_contacts:
        return None, 0
    deep = deep_points(ctx)
    found = deep[np.isfinite(deep[:, 0])]
    if not len(found):
        return None, len(deep)
    seed = ctx.fingers.clip(found[int(np.argmin(ctx.objective.value(found)))])
    return seed, len(deep)
