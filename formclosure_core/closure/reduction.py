"""
Algorithm 1 of the paper: the recursive reduction of the wrench hull from R^6 to R^3.

Data forms
----------
- ``W`` (6, N) float: primitive wrenches as columns, forces in rows 0-2, torques divided by L in
  rows 3-5 (see ``wrench``). ``F = W[:3]`` (3, N) are the forces, ``T = W[3:]`` the torques / L.
- A reduced point is a convex combination ``q = W alpha`` (alpha >= 0, sum 1) with ``F alpha = 0``;
  its torque part ``T alpha`` (3,) is the paper's 3-D point.
- ``Reduction.combination`` ``M`` (K, N) float: row r is the alpha of reduced point r (at most 4
  nonzeros, all >= 0, summing to 1). The reduced points are ``Q = M @ W[3:6].T`` (K, 3).

The method (paper section 3.2)
------------------------------
Theorem 1: the origin is strictly inside conv(W) iff W has points with x1 > 0 and x1 < 0 and the
origin is strictly inside (relative to the hyperplane) the slice conv(W) n {x1 = 0}. Proposition 2:
the slice is the hull of the points where the segments between the x1 > 0 and x1 < 0 points cross
x1 = 0, together with the points already on it. Algorithm 1 applies this to x1, x2, x3 in turn,
and stops early when a side is empty (then the forces do not positively span R^3 and no grasp
with these force directions is form-closure).

The key fact: x1, x2, x3 are FORCE coordinates. The forces of a contact do not depend on where it
sits on its face (the paper's lambda); only the torques do. So every sign and every segment
parameter of the recursion is independent of lambda, and every reduced point is a FIXED convex
combination alpha of the original columns: ``Q(lambda) = M @ T(lambda).T``, affine in lambda
(the paper's remark after Algorithm 1). ``reduce_forces`` runs the combinatorics once per problem;
``reduced_points`` then evaluates Q for any W (or a batch of them) by a gather of at most four
columns per point.

Keeping the point count tractable
---------------------------------
The literal algorithm keeps every crossing segment: 32 wrenches -> ~256 -> ~16k -> ~10^7 points
(the paper's "negative effect"). Exact reductions keep only what matters:

(a) Duplicate columns are merged before slicing. Columns that share a ``group`` label (e.g. the
    contact index) and have the same force are the same wrench for every lambda (same point, same
    force), e.g. the m identical edges of a frictionless contact. One representative is kept.
(b) After slicing k coordinates only the VERTICES of the slice are kept. The slice of conv(W) by
    {x1 = .. = xk = 0} is the image under W of the polytope A_k = {alpha in simplex : F_1..k alpha
    = 0}, so its vertices are images of vertices of A_k. A vertex of A_k (k + 1 equalities,
    counting sum(alpha) = 1) has a support (columns with nonzero weight) of at most k + 1 columns
    whose lifted columns (F_1..k w, 1) are linearly independent, and it is the only point of A_k
    with that support. Every point the recursion makes lies in A_k and carries the union of its
    parents' supports. A point that is not a vertex has a dependent support, so moving along the
    dependence until a weight vanishes writes it as a convex combination of points of A_k with
    strictly smaller supports, hence of vertices with strictly smaller supports, which the
    recursion also makes (every vertex of A_k is a vertex of A_(k-1) on the hyperplane or the
    crossing of an edge of A_(k-1), and edges join vertices of opposite signs). A vertex never
    strictly contains another point's support (two points of A_k whose supports nest differ by a
    dependence). Hence the exact rule, applied after each slice: drop a point whose support
    strictly contains the support of another point, drop points with more than k + 1 columns
    (they always contain one), and keep one point per support. What remains is exactly the
    vertex set of A_k, independent of lambda; the final M lists the vertices of
    {alpha in simplex : F alpha = 0}. Supports are combinatorial (unions of parents' supports),
    so the pruning uses no tolerance; only the sign tests do (``tol.zero`` on force coordinates,
    which are dimensionless: combinations of unit edge directions).

(c) Optionally (``edges_per_contact``), after the last slice, points are kept per face of the
    contacts' friction pyramids; see ``reduce_forces``. This one needs the columns' layout.

Pairs whose union of supports would exceed k + 1 columns are never formed: two supports have a
small enough union iff they share enough columns, so pairs are found by a join on shared column
subsets instead of the full cross product E+ x E-. Measured (random grasps on a box, a
tetrahedron and a random polyhedron, mu = 0.5): 4 contacts x 8 edges give K ~ 2,000-3,300
points (the literal algorithm: 1.5-23 million), ~600-850 with (c); 3 x 8 give ~100-1,300
(~25-120 with (c)); 7 frictionless contacts give 4-8; 6 x 8 give ~12,000-21,000.
``reduce_forces_reference`` is the literal, unpruned Algorithm 1 (small N only), kept beside the
fast path and tested to span the same hull.
"""

from dataclasses import dataclass
import itertools

import numpy as np

from formclosure_core.tolerances import DEFAULT_TOLERANCES

FORCE_DIM = 3
# Most columns (contacts x cone edges) the reduction is run on for a request. Its point count grows
# steeply with them (measured, mu = 0.5: 6 x 8 -> 12-21k points in ~20 ms, 8 x 8 -> 77k in 0.25 s,
# 6 x 16 -> 177k in 0.8 s and 430 MB, 11 x 16 -> over 5 GB).
MAX_REQUEST_COLUMNS = 64
MAX_SUPPORT = FORCE_DIM + 1
# Supports are encoded as integers in base (R + 1) with MAX_SUPPORT digits; this bound on the
# number of distinct columns keeps the codes inside int64.
MAX_COLUMNS = 2 ** 15 - 2
# Containment is tested with bit masks for all (row, smaller support) pairs at once when there
# are at most this many pairs (memory bound: 32 MB of uint64 per mask word).
DENSE_ENTRIES = 2 ** 22
STATUS_OK = 'ok'
STATUS_INFEASIBLE = 'infeasible'


@dataclass(frozen=True)
class Reduction:
    """
    The lambda-independent result of Algorithm 1 for one set of force directions.

    Attributes
    ----------
    combination : (K, N) float
        Row r is the alpha of reduced point r: nonnegative, summing to 1, at most 4 nonzeros,
        with ``F @ alpha = 0``. Empty (0, N) when ``status`` is ``'infeasible'``. Read-only.
    support : (K, 4) int
        Column indices of the nonzeros of each row, ascending, padded with -1. Read-only.
    weights : (K, 4) float
        The matching weights, padded with 0. Read-only.
    status : str
        ``'ok'`` or ``'infeasible'`` (a group E+ or E- was empty: the forces do not positively
        span R^3, so no placement of these contacts is form-closure).
    reason : str
        Human-readable explanation of ``status``.
    level_counts : tuple of int
        Number of points kept after slicing x1, x2, x3 (fewer entries when stopped early).
    n_columns : int
        N, the number of columns of the input.

    """

    combination: np.ndarray
    support: np.ndarray
    weights: np.ndarray
    status: str
    reason: str
    level_counts: tuple
    n_columns: int

    @property
    def n_points(self):
        """Return K, the number of reduced points."""
        return int(self.combination.shape[0])

    @property
    def feasible(self):
        """Return True when the reduction completed (the forces positively span R^3)."""
        return self.status == STATUS_OK


def _readonly(array):
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


def _representatives(F, groups):
    """
    Return the first column of each class of interchangeable columns, ascending.

    Columns are interchangeable when they have the same group label and bit-identical forces.
    """
    n = F.shape[1]
    if groups is None or n == 0:
        return np.arange(n)
    groups = np.asarray(groups)
    if groups.shape != (n,):
        raise ValueError('groups must have one label per column')
    _, labels = np.unique(groups, return_inverse=True)
    rows = np.concatenate([labels[:, None].astype(float), F.T], axis=1)
    _, first = np.unique(rows, axis=0, return_index=True)
    return np.sort(first)


def _forces_of(F, idx, wt):
    """Return the forces (P, 3) of points given by padded supports ``idx`` and weights ``wt``."""
    padded = np.concatenate([F, np.zeros((F.shape[0], 1))], axis=1)
    return np.einsum('ps,cps->pc', wt, padded[:, idx])


def _cross(a, b):
    """Return all pairs (a_i, b_j) of two index arrays, as two flat arrays."""
    return np.repeat(a, b.size), np.tile(b, a.size)


def _subset_codes(idx, size, need, base):
    """
    Return the codes of all ``need``-subsets of the first ``size`` entries of each row.

    Returns
    -------
    codes, owner : (P * C(size, need),) int64
        Subset code and the row it came from.

    """
    codes, owner = [], []
    rows = np.arange(idx.shape[0])
    for combo in itertools.combinations(range(size), need):
        codes.append(_keys(idx[:, list(combo)], base))
        owner.append(rows)
    return np.concatenate(codes), np.concatenate(owner)


def _join(codes_a, codes_b):
    """Return index arrays (ia, ib) of all pairs with ``codes_a[ia] == codes_b[ib]``."""
    order = np.argsort(codes_b, kind='stable')
    sorted_b = codes_b[order]
    left = np.searchsorted(sorted_b, codes_a, side='left')
    count = np.searchsorted(sorted_b, codes_a, side='right') - left
    ia = np.repeat(np.arange(codes_a.size), count)
    start = np.repeat(left - np.concatenate([[0], np.cumsum(count)[:-1]]), count)
    return ia, order[start + np.arange(ia.size)]


def _compatible_pairs(idx, ip, im, limit, sentinel):
    """
    Return the pairs (i in ip, j in im) whose union of supports has at most ``limit`` columns.

    Hand-written join instead of the full cross product E+ x E-: two supports of sizes s1, s2
    have a union of at most ``limit`` columns iff they share a subset of ``need = s1 + s2 -
    limit`` columns, so pairs are found by matching the codes of those subsets (a sort-merge
    join), which costs about as much as the output instead of |E+| |E-|.
    """
    size = np.sum(idx < sentinel, axis=1)
    base = sentinel + 1
    out_i, out_j = [np.zeros(0, dtype=np.int64)], [np.zeros(0, dtype=np.int64)]
    for s1 in np.unique(size[ip]):
        group_p = ip[size[ip] == s1]
        for s2 in np.unique(size[im]):
            group_m = im[size[im] == s2]
            need = int(s1 + s2 - limit)
            if need <= 0:
                i, j = _cross(group_p, group_m)
            else:
                codes_p, owner_p = _subset_codes(idx[group_p], s1, need, base)
                codes_m, owner_m = _subset_codes(idx[group_m], s2, need, base)
                a, b = _join(codes_p, codes_m)
                pair = np.unique(group_p[owner_p[a]] * idx.shape[0] + group_m[owner_m[b]])
                i, j = np.divmod(pair, idx.shape[0])
            out_i.append(i)
            out_j.append(j)
    return np.concatenate(out_i), np.concatenate(out_j)


def _sort_small(keys, vals):
    """
    Sort the columns of small (w, C) key rows ascending, carrying ``vals``; in place.

    Hand-written odd-even transposition network: w is at most 6, and w rounds of vectorized
    compare-exchanges over contiguous rows beat ``argsort`` along a short axis.
    """
    width = keys.shape[0]
    for r in range(width):
        for a in range(r % 2, width - 1, 2):
            ka, kb, va, vb = keys[a], keys[a + 1], vals[a], vals[a + 1]
            swap = ka > kb
            low_v, high_v = np.where(swap, vb, va), np.where(swap, va, vb)
            keys[a], keys[a + 1] = np.minimum(ka, kb), np.maximum(ka, kb)
            vals[a], vals[a + 1] = low_v, high_v


def _combine(parent_i, parent_j, ti, tj, width, sentinel):
    """
    Return supports and weights (C, width) of ti alpha_i + tj alpha_j for pairs of points.

    The parents' entries are sorted together, a column present in both parents gets the sum of
    its two weights (weights are positive, so the support is the union), and the surviving
    entries are packed to the left, ascending, padded with ``sentinel``.
    """
    (idx_i, wt_i), (idx_j, wt_j) = parent_i, parent_j
    keys = np.concatenate([idx_i.T, idx_j.T])
    vals = np.concatenate([wt_i.T * ti, wt_j.T * tj])
    _sort_small(keys, vals)
    repeat = np.zeros(keys.shape, dtype=bool)
    repeat[1:] = keys[1:] == keys[:-1]
    vals[:-1] += np.where(repeat[1:], vals[1:], 0.0)
    keep = ~repeat & (keys < sentinel)
    pos = np.cumsum(keep, axis=0) - 1
    slot, row = np.nonzero(keep)
    idx = np.full((keys.shape[1], width), sentinel)
    wt = np.zeros((keys.shape[1], width))
    idx[row, pos[slot, row]] = keys[slot, row]
    wt[row, pos[slot, row]] = vals[slot, row]
    return idx, wt


def _keys(idx, base):
    """Encode sorted, sentinel-padded supports (P, s) as int64 codes in base ``base``."""
    key = np.zeros(idx.shape[0], dtype=np.int64)
    for col in idx.T:
        key = key * base + col
    return key


def prune_to_vertices(idx, wt, sentinel):
    """
    Keep one point per support and drop every point whose support strictly contains another's.

    Parameters
    ----------
    idx : (P, s) int
        Supports, ascending, padded with ``sentinel``.
    wt : (P, s) float
        Matching weights.
    sentinel : int
        The padding index (the number of columns).

    Returns
    -------
    idx, wt : (P', s)
        The surviving points, ordered by support code. See the module docstring for why this
        keeps exactly the vertices of A_k.

    """
    base = sentinel + 1
    width = idx.shape[1]
    keys, first = np.unique(_keys(idx, base), return_index=True)
    idx, wt = idx[first], wt[first]
    size = np.sum(idx < sentinel, axis=1)
    present = np.unique(size)
    drop = np.zeros(idx.shape[0], dtype=bool)
    masks = _bitmasks(idx, sentinel) if present.size > 1 else None
    for s in present:
        rows = np.nonzero(size == s)[0]
        for sub in present[present < s]:
            small = np.nonzero(size == sub)[0]
            if small.size * rows.size <= DENSE_ENTRIES:
                # Few smaller supports: test containment with bit masks, all pairs at once.
                inside = (masks[rows, None, :] & masks[None, small, :]) == masks[None, small, :]
                drop[rows[np.any(np.all(inside, axis=2), axis=1)]] = True
                continue
            codes, owner = _subset_codes(idx[rows], s, sub, base)
            # Pad the subset's code to the full width, as the keys of the present points are.
            codes = codes * base ** (width - sub) + _keys(np.full((1, width - sub), sentinel),
                                                          base)[0]
            pos = np.minimum(np.searchsorted(keys, codes), keys.size - 1)
            drop[rows[owner[keys[pos] == codes]]] = True
    return idx[~drop], wt[~drop]


def _bitmasks(idx, n_columns):
    """Return (P, n_words) uint64 bit masks of supports; the padding ``n_columns`` is skipped."""
    n_words = max(1, -(-n_columns // 64))
    masks = np.zeros((idx.shape[0], n_words), dtype=np.uint64)
    for col in idx.T:
        valid = col < n_columns
        bit = np.left_shift(np.uint64(1), (col % 64).astype(np.uint64))
        for w in range(n_words):
            masks[:, w] |= np.where(valid & (col // 64 == w), bit, np.uint64(0))
    return masks


def _slice(F, idx, wt, coord, tol):
    """
    Slice the current points by x_coord = 0 (steps 2-3 of Algorithm 1) and prune.

    Returns
    -------
    (idx, wt) of the new points, or ``None`` and the name of the empty side.

    """
    sentinel = F.shape[1]
    x = _forces_of(F, idx, wt)[:, coord]
    plus, minus = x > tol.zero, x < -tol.zero
    if not plus.any() or not minus.any():
        return None, 'x{} > 0'.format(coord + 1) if not plus.any() else 'x{} < 0'.format(coord + 1)
    width = coord + 2
    i, j = _compatible_pairs(idx, np.nonzero(plus)[0], np.nonzero(minus)[0], width, sentinel)
    xi, xj = x[i], x[j]
    ti, tj = -xj / (xi - xj), xi / (xi - xj)  # both in (0, 1), ti xi + tj xj = 0
    new_idx, new_wt = _combine((idx[i], wt[i]), (idx[j], wt[j]), ti, tj, width, sentinel)
    zero = np.nonzero(~(plus | minus))[0]
    all_idx = np.full((zero.size + new_idx.shape[0], width), sentinel)
    all_wt = np.zeros(all_idx.shape)
    all_idx[:zero.size, :idx.shape[1]], all_wt[:zero.size, :idx.shape[1]] = idx[zero], wt[zero]
    all_idx[zero.size:], all_wt[zero.size:] = new_idx, new_wt
    return prune_to_vertices(all_idx, all_wt, sentinel), None


def _finish(reps, n, idx, wt, status, reason, counts):
    """
    Build a ``Reduction`` from supports over representatives ``reps`` of N columns.

    ``reps`` is ascending and supports are ascending with the padding last, so mapping them to
    original columns keeps them sorted.
    """
    k, width = idx.shape
    sentinel = reps.size
    valid = idx < sentinel
    support = np.full((k, MAX_SUPPORT), -1, dtype=np.int64)
    weights = np.zeros((k, MAX_SUPPORT))
    if k:
        support[:, :width] = np.where(valid, reps[np.minimum(idx, sentinel - 1)], -1)
        weights[:, :width] = np.where(valid, wt, 0.0)
    combination = np.zeros((k, n))
    rows, slots = np.nonzero(support >= 0)
    combination[rows, support[rows, slots]] = weights[rows, slots]  # distinct columns per row
    return Reduction(_readonly(combination), _readonly(support), _readonly(weights), status,
                     reason, tuple(counts), n)


def contact_faces(columns, edges_per_contact):
    """
    Return the face dimension sum and the face key of points given by their supports.

    With m = ``edges_per_contact``, column ``i*m + j`` is edge j of contact i's m-sided pyramid,
    edges in cyclic order (as ``friction.pyramid_edges`` makes them, mu > 0). The edges of one
    contact in a support pick the minimal face of its cone that holds the contact's force: one
    edge (dimension 1), two cyclically adjacent edges (a facet, 2), otherwise the interior (3).

    Parameters
    ----------
    columns : (K, s) int
        Supports as original column indices, padded with -1.
    edges_per_contact : int
        m >= 3.

    Returns
    -------
    dims : (K,) int
        Sum over contacts of the face dimensions.
    keys : (K,) int64
        Equal exactly for points with the same (contact, face) tuple.

    """
    m = int(edges_per_contact)
    valid = columns >= 0
    contact = np.where(valid, columns // m, -1)
    edge = columns % m
    same = (contact[:, :, None] == contact[:, None, :]) & valid[:, :, None] & valid[:, None, :]
    count = same.sum(axis=2)
    step = (edge[:, None, :] - edge[:, :, None]) % m              # partner minus self
    adjacent = same & ((step == 1) | (step == m - 1))
    facet = (count == 2) & adjacent.any(axis=2)
    dim = np.where(valid, np.where(count == 1, 1, np.where(facet, 2, 3)), 0)
    dims = np.rint(np.sum(dim / np.maximum(count, 1), axis=1)).astype(np.int64)
    partner = np.sum(np.where(same & ~np.eye(columns.shape[1], dtype=bool), edge[:, None, :],
                              0), axis=2)
    lower = np.where((partner - edge) % m == 1, edge, partner)    # first edge of the facet
    # Face codes: edge j -> j, facet (j, j + 1) -> m + j, interior -> 2 m.
    code = np.where(count == 1, edge, np.where(facet, m + lower, 2 * m))
    n_labels = (int(contact.max(initial=0)) + 1) * (2 * m + 1)
    labels = np.where(valid, contact * (2 * m + 1) + code, n_labels)
    labels = np.sort(labels, axis=1)
    labels[:, 1:] = np.where(labels[:, 1:] == labels[:, :-1], n_labels, labels[:, 1:])
    return dims, _keys(np.sort(labels, axis=1), n_labels + 1)


def _prune_by_faces(idx, wt, reps, edges_per_contact):
    """
    Keep one point per (contact, face) tuple among those with face dimensions summing to <= 4.

    See ``reduce_forces``: the reduced point depends on alpha only through the contact forces,
    and only extreme rays of the cone of equilibrium contact forces are needed.
    """
    sentinel = reps.size
    columns = np.where(idx < sentinel, reps[np.minimum(idx, sentinel - 1)], -1)
    dims, keys = contact_faces(columns, edges_per_contact)
    size = np.sum(idx < sentinel, axis=1)
    ok = np.nonzero(dims <= MAX_SUPPORT)[0]
    order = ok[np.lexsort((size[ok], keys[ok]))]
    _, first = np.unique(keys[order], return_index=True)
    keep = np.sort(order[first])
    return idx[keep], wt[keep]


def reduce_forces(F, tol=DEFAULT_TOLERANCES, groups=None, edges_per_contact=None):
    """
    Run Algorithm 1 on the force rows once; the result serves every lambda.

    Parameters
    ----------
    F : (3, N) float
        Force directions of the primitive wrenches (``W[:3]``), object frame, dimensionless.
    tol : Tolerances
        ``tol.zero`` decides the sign classes E+, E0, E- of a force coordinate.
    groups : (N,) int, optional
        Columns with equal label and identical force are merged (one representative is used):
        pass the contact index of each column (``np.repeat(np.arange(n), m)``) so that the m
        identical edges of a frictionless contact count once. Default: no merging, or the
        contact index when ``edges_per_contact`` is given.
    edges_per_contact : int, optional
        m, when the columns are contacts' pyramid edges in ``wrench``'s order (column i*m + j,
        edges j in cyclic order, mu > 0 or merged duplicates). Then the final points are pruned
        further, exactly: a reduced point is T alpha = sum_i [p_i - c]x f_i / L, a function of
        the contact forces f_i = sum_j alpha_ij s_ij alone, and the cone of contact forces in
        equilibrium (f_i in cone_i, sum_i f_i = 0) is generated by its extreme rays. An extreme
        ray lies in a product of faces of the cones whose dimensions sum to at most 4 (one per
        equation plus its own), and it is the only ray of that face product; each has a vertex
        of {alpha in simplex : F alpha = 0} above it. So points with face dimensions summing to
        more than 4 are dropped (``contact_faces``) and one point per face tuple is kept. The
        reduced points then span the same cone for every lambda.

    Returns
    -------
    Reduction
        ``status`` ``'infeasible'`` (with the empty side in ``reason``) when Algorithm 1 stops
        early; otherwise ``combination`` holds the vertices of {alpha in simplex : F alpha = 0}
        (a subset of them with ``edges_per_contact``).

    Raises
    ------
    ValueError
        When F is not a finite (3, N) array or has too many columns.

    Examples
    --------
    >>> F = np.array([[1.0, -1.0, 0, 0, 0, 0], [0, 0, 1.0, -1.0, 0, 0], [0, 0, 0, 0, 1.0, -1.0]])
    >>> red = reduce_forces(F)
    >>> red.status, red.n_points, red.combination[0].tolist()
    ('ok', 3, [0.5, 0.5, 0.0, 0.0, 0.0, 0.0])

    """
    F = np.asarray(F, dtype=float)
    if F.ndim != 2 or F.shape[0] != FORCE_DIM or not np.all(np.isfinite(F)):
        raise ValueError('F must be a finite (3, N) array')
    n = F.shape[1]
    if n > MAX_COLUMNS:
        raise ValueError(f'at most {MAX_COLUMNS} columns are supported, got {n}')
    if edges_per_contact is not None:
        if edges_per_contact < 3 or n % edges_per_contact:
            raise ValueError('edges_per_contact must be >= 3 and divide the number of columns')
        if groups is None:
            groups = np.arange(n) // edges_per_contact
    reps = _representatives(F, groups)
    fr = F[:, reps]
    idx = np.arange(reps.size)[:, None]
    wt = np.ones((reps.size, 1))
    counts = []
    for coord in range(FORCE_DIM):
        (new, empty_side) = _slice(fr, idx, wt, coord, tol)
        if new is None:
            reason = (f'forces do not positively span R^3: after slicing {coord} coordinate(s) '
                      f'no reduced point has {empty_side}')
            empty = np.zeros((0, coord + 1), dtype=np.int64)
            return _finish(reps, n, empty, np.zeros((0, coord + 1)), STATUS_INFEASIBLE,
                           reason, counts)
        idx, wt = new
        counts.append(int(idx.shape[0]))
    if edges_per_contact is not None:
        idx, wt = _prune_by_faces(idx, wt, reps, edges_per_contact)
    return _finish(reps, n, idx, wt, STATUS_OK, 'ok', counts)


def reduce_forces_reference(F, tol=DEFAULT_TOLERANCES):
    """
    Run the literal Algorithm 1 (every crossing segment, no merging, no pruning).

    The plain path beside ``reduce_forces``; its point count explodes, so use small N only.

    Parameters
    ----------
    F : (3, N) float
        Force directions.
    tol : Tolerances
        ``tol.zero`` for the sign classes.

    Returns
    -------
    alphas : (P, N) float or None
        Dense convex combinations (rows), or None when a group E+ or E- is empty.

    """
    F = np.asarray(F, dtype=float)
    alphas = np.eye(F.shape[1])
    for coord in range(FORCE_DIM):
        x = alphas @ F[coord]
        plus, minus = alphas[x > tol.zero], alphas[x < -tol.zero]
        if plus.shape[0] == 0 or minus.shape[0] == 0:
            return None
        xp, xm = plus @ F[coord], minus @ F[coord]
        tp = (-xm[None, :] / (xp[:, None] - xm[None, :]))[..., None]
        new = tp * plus[:, None, :] + (1.0 - tp) * minus[None, :, :]
        alphas = np.concatenate([alphas[np.abs(x) <= tol.zero], new.reshape(-1, F.shape[1])])
    return alphas


def reduced_points(reduction, W):
    """
    Evaluate the reduced 3-D points Q = M @ T.T for one wrench matrix or a batch of them.

    Parameters
    ----------
    reduction : Reduction
        From ``reduce_forces`` on the force rows of ``W`` (the forces must be the same; only
        the torque rows may differ, e.g. when contacts slide on their faces).
    W : (..., 6, N) float
        Wrench matrices (torque divided by L); only rows 3-5 are read.

    Returns
    -------
    (..., K, 3) float
        Reduced points (torque / L, object frame): slice of conv(W) by {f = 0}.

    Raises
    ------
    ValueError
        When the column count differs from the reduction's.

    """
    W = np.asarray(W, dtype=float)
    if W.shape[-2:] != (6, reduction.n_columns):
        raise ValueError(f'W must be (..., 6, {reduction.n_columns}), got {W.shape}')
    # A gather of the (at most 4) columns per point: cheaper than the dense product with M.
    support = np.maximum(reduction.support, 0)
    torques = W[..., FORCE_DIM:, :][..., support]                 # (..., 3, K, 4)
    return np.einsum('kp,...ckp->...kc', reduction.weights, torques)


def groups_from_wrenches(W):
    """
    Return labels (N,) int that are equal exactly for bit-identical columns of W (6, N).

    Pass them as ``groups`` to ``reduce_forces`` to merge duplicate wrenches of one matrix.
    """
    W = np.asarray(W, dtype=float)
    if W.shape[1] == 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(W.T, axis=0, return_inverse=True)[1].ravel()
