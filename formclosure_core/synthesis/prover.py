"""
Branch and prune over the free fingers' faces: a proof that no placement is form-closure.

A *box* is one convex cell (a polygon in the face's (lambda1, lambda2) frame, mesh units) per free
finger; ``lam`` is the joint placement (2k,) and ``W(lam)`` (6, N) the grasp's wrench matrix
(torque divided by L). On a face the force directions of a finger are fixed and its torques are
affine in the contact point, so every column of ``W(lam)`` is an affine function of its finger's
``lam_f``. A box is *pruned* by one of four certificates, each re-checked here in floating point
(no solver's word is taken for it):

``inherited twist``
    The twist of the box's parent (its relaxation LP's, or the reference LP's at its centre)
    strictly separates the box's vertex relaxation (below). No LP is solved.
``vertex relaxation``
    The fixed contacts' columns and, for each finger, its columns at every corner of its cell:
    each column of ``W(lam)`` is a convex combination of these, so a twist c with
    ``c . w < 0`` for all of them separates ``W(lam)`` for every ``lam`` of the box. The reference
    LP (``closure.lp``) finds c (its dual); accepted when its margin is below
    ``-tol.agreement_band`` (or the rank is below 6) and ``max c . w < 0`` holds when recomputed.
``parametric twist``
    A twist affine in one finger's position, ``d(lam) = d0 + sum_a J_a (lam_fa - centre_fa)``
    (``lift``), with ``d(lam) . w_i(lam) < 0`` for every column i and every ``lam`` of the box.
    ``d(lam) . w_i(lam)`` is at most quadratic in ``lam``; it is a linear function of the
    *lifted* vector ``(w_i, (lam_fa - centre_fa) w_i)`` and of ``D = (d0, J)``, and on a
    triangle a quadratic map stays in the convex hull of its degree-2 Bezier control points
    (Bernstein weights are non-negative and sum to 1), so the condition holds on the box iff it
    holds at finitely many lifted control columns: the margin LP on those (the same LP as the
    reference test, on 6 (1 + 2) rows) finds D. This proves what no fixed twist can: a region
    where the margin is exactly 0 (for example a fixed contact and a finger on opposite parallel
    faces squeezing each other: the rotation about the line through them annihilates both, and
    the rotation's axis moves with the finger).
``closure threshold``
    The same parametric twist where it only reaches ``max d . w_i <= S`` with S >= 0 tiny (the
    zero-margin regions above, where S is rounding): at no ``lam`` of the box can the reference
    test accept closure. The proof (``_threshold_holds``): that test calls ``lam`` closure only
    with weights alpha passing ``lp.verify_certificate``: margin m > ``closure_margin``, every
    alpha_i >= m - ``certificate_alpha_slack`` (> 0), ``|sum alpha - 1| <= certificate_sum``
    and ``|W alpha|_inf <= certificate_residual * m * M`` with ``M = max(1, max|W|)``. Let
    ``q_i = d(lam) . w_i(lam) <= U_i`` (its control columns' maximum), ``S = max_i U_i`` and
    ``G = sum_i (S - U_i)``. Then
    ``sum_i alpha_i q_i = S sum alpha - sum_i alpha_i (S - q_i) <= S (1 + certificate_sum)
    - (m - certificate_alpha_slack) G`` and, by Hoelder, ``sum_i alpha_i q_i = d . (W alpha)
    >= -|d|_1 certificate_residual m M``. Both hold only if
    ``m (G - |d|_1 certificate_residual M) <= S (1 + certificate_sum) + certificate_alpha_slack G``;
    so when ``S (1 + certificate_sum) + certificate_alpha_slack G <= closure_margin (G - |d|_1
    certificate_residual M)`` no m > ``closure_margin`` passes: no placement of the box is
    accepted. |d|_1 and M are bounded by their values at the box's corners (convex in lam), and
    S and U_i carry an allowance for rounding in W and in the sums (``_ROUNDING``).

A box that is not pruned has its centre tested (the reference LP on the grasp there): a closure
placement is a *witness*, and the search stops. Otherwise the box is split: the cell with the
longest edge (over all fingers) is cut in two by the perpendicular bisector of that edge. The
search ends with a proof (every box pruned: ``infeasible``), a witness, or, at the budget or
when a cell gets smaller than ``MIN_EDGE_FRACTION`` of L, open, with the fraction of the
placements (the product of the fingers' face areas) pruned so far.

Initial cells: a convex face is one cell; a non-convex face, its triangles (their union is the
face, so the cells never leave it). Each is grown by ``slack`` (mesh units): ``solve.confirm``
counts a finger within ``tol.coplanar_distance * L`` of its face as on it, so the proof covers
every placement an answer could be confirmed at.
"""

from dataclasses import dataclass, field
import heapq
import itertools
import time
from typing import Optional

import numpy as np
from scipy.spatial import ConvexHull

from formclosure_core.budget import Budget, spend
from formclosure_core.closure.lp import lp_margin_dual, reference_closure
from formclosure_core.closure.contact_model import FingerColumns, finger_wrenches
from formclosure_core.geometry.faces import signed_area

# ``grow``: a vertex with ``1 + n1 . n2`` below this (a turn sharper than about 151 degrees)
# would put its mitre more than 4 slack away; such cells are grown by an octagon instead.
SHARP_MITRE = 1.0 / 8.0
OCTAGON = 8  # sides of the polygon about the slack disk there (its corners 1.08 slack out)

# Cells whose longest edge is below this fraction of L are not split further: the box stays open.
MIN_EDGE_FRACTION = 1e-4
# Boxes examined at the most (a memory bound on the queue; the budget usually ends first).
MAX_BOXES = 20000
# Relative rounding allowance of a recomputed certificate: a sum of products of n terms of size
# at most s is exact to about n * 1.1e-16 * s; 1e-12 covers every sum here (n <= 1000) with room.
_ROUNDING = 1e-12
# ``_Search.corner_wrenches``: (finger, cell) entries kept, all fingers together, before the store
# is emptied.
CORNER_COLUMNS_KEPT = 4096
# The kinds of certificate, in the order they are tried on a box.
KINDS = ('inherited twist', 'vertex relaxation', 'parametric twist', 'closure threshold')
_ORDER = itertools.count()  # ties in the queue by insertion (boxes themselves do not compare)


@dataclass(frozen=True)
class Proof:
    """
    The outcome of ``branch_and_prune``.

    Attributes
    ----------
    status : str
        ``infeasible`` (every box pruned), ``witness`` (a closure placement found) or ``open``.
    boxes : int
        Boxes examined.
    pruned : int
        Boxes pruned by a certificate.
    pruned_fraction : float
        Fraction of all placements (product measure of the faces' areas) in pruned boxes.
    witness : (2k,) float or None
        A closure placement (``status == 'witness'``), joint lam.
    kinds : dict
        Pruned boxes by certificate kind (``KINDS``).

    """

    status: str
    boxes: int
    pruned: int
    pruned_fraction: float
    witness: Optional[np.ndarray] = None
    kinds: dict = field(default_factory=dict)

    def reason(self):
        """Return the proof as a result message (``status == 'infeasible'``)."""
        used = ', '.join(f'{self.kinds[kind]} by {kind}' for kind in KINDS if self.kinds.get(kind))
        return (f'no placement of the free fingers is form-closure: branch and prune over their '
                f'faces pruned all {self.pruned} cells of {self.boxes} examined ({used}), each by '
                'a separating twist re-checked on its columns or a twist under which the '
                'reference test can accept no placement of the cell')


@dataclass
class _Search:
    """What every box of one search shares: the problem's constant parts and the counters."""

    ctx: object
    fixed: np.ndarray   # (6, sum q_i) the fixed contacts' columns
    edges: FingerColumns  # the fingers' forces and torsions, q_i each (``contact_model``)
    length: float
    boxes: int = 0
    pruned_measure: float = 0.0
    kinds: dict = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    alone: dict = field(default_factory=dict)  # finger -> its own FingerColumns, made once
    at_points: dict = field(default_factory=dict)  # (finger, shape, bytes of points) -> columns

    def corner_wrenches(self, finger, points):
        """
        Return finger ``finger``'s columns at cell points ``(V, 2)``: (V, 6, q_i) float, read-only.

        Kept per (finger, points): a box shares all but one cell with its parent, and the
        relaxation, the bound of ``_largest_entry`` and the lifts ask for the same cells' columns
        (a proof asks 5-6 times a box; the same numbers, made once).
        """
        key = (finger, points.shape, points.tobytes())
        known = self.at_points.get(key)
        if known is not None:
            return known
        fingers = self.ctx.fingers
        positions = fingers.origins[finger] + points @ fingers.axes[finger]
        alone = self.alone.get(finger)
        if alone is None:
            own = self.edges.of(finger)
            alone = self.alone[finger] = FingerColumns.of_counts(own.forces, own.torsions,
                                                                  [len(own.forces)])
        columns = finger_wrenches(positions[:, None, :], alone,
                                  self.ctx.problem.obj.center_of_mass, self.length)
        columns.setflags(write=False)
        if len(self.at_points) >= CORNER_COLUMNS_KEPT:
            self.at_points.clear()  # a memory bound (each entry a few kB)
        self.at_points[key] = columns
        return columns


def initial_cells(face, mesh, slack=0.0):
    """
    Return a face's initial cells: (q, 2) float convex polygons, counter-clockwise, lam frame.

    Parameters
    ----------
    face : PlanarFace
    mesh : trimesh.Trimesh
        The object's mesh (a non-convex face's cells are its triangles).
    slack : float
        Mesh units, >= 0: each cell grown by this (``grow``), so that the cells cover every point
        within ``slack`` of the face.

    """
    if face.is_convex:
        cells = [np.asarray(face.loops_2d[0], dtype=float)]
    else:
        triangles = np.asarray(mesh.triangles, dtype=float)[face.triangles]
        cells = [face.lam(tri) for tri in triangles]
    cells = [cell if signed_area(cell) > 0.0 else cell[::-1] for cell in cells]
    return [grow(cell, slack) for cell in cells] if slack > 0.0 else cells


def grow(cell, slack):
    """
    Return a convex counter-clockwise polygon with every edge moved out by ``slack``.

    The result holds every point within ``slack`` of ``cell``: vertex i moves to where the two
    moved edges through it meet, ``v + slack (n1 + n2) / (1 + n1 . n2)`` (n: unit outward edge
    normals), which is at least ``slack`` from both. Where that mitre would reach far out (a
    vertex sharper than ``SHARP_MITRE`` allows, as at the tip of a sliver triangle of a
    decomposition, where ``1 + n1 . n2`` is 0 and the formula divides by it) or an edge has no
    length, the cell is grown by a circumscribed octagon instead (``_grown_by_octagon``).
    """
    step = np.roll(cell, -1, axis=0) - cell
    length = np.linalg.norm(step, axis=1)
    if np.all(length > 0.0):
        normals = np.stack([step[:, 1], -step[:, 0]], axis=1) / length[:, None]
        before = np.roll(normals, 1, axis=0)  # the edge ending at vertex i
        cosine = np.sum(before * normals, axis=1)
        if np.all(1.0 + cosine >= SHARP_MITRE):
            return cell + slack * (before + normals) / (1.0 + cosine)[:, None]
    return _grown_by_octagon(cell, slack)


def _grown_by_octagon(cell, slack):
    """
    Return the hull of the cell's corners each moved by the eight corners of an octagon.

    The regular octagon of inradius ``slack`` holds the disk of that radius, so the Minkowski sum
    (the hull of every corner plus every octagon corner) holds every point within ``slack`` of
    the cell's hull, whatever the cell's orientation or degeneracy (a sliver triangle of no area
    included). Counter-clockwise (Qhull's 2-D order).
    """
    angles = 2.0 * np.pi * np.arange(OCTAGON) / OCTAGON
    octagon = slack / np.cos(np.pi / OCTAGON) * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    points = (cell[:, None, :] + octagon[None, :, :]).reshape(-1, 2)
    return points[ConvexHull(points).vertices]


def branch_and_prune(ctx, budget):
    """
    Prove that no placement is form-closure, or find one, before ``budget`` is spent.

    Parameters
    ----------
    ctx : SearchContext
    budget : Budget or float
        Checked before each box (``Budget.exhausted``: its work units, or its clock); a float
        is a ``time.perf_counter()`` deadline (the time alone).

    Returns
    -------
    Proof

    """
    if not isinstance(budget, Budget):
        budget = Budget.start(budget - time.perf_counter())
    fixed, edges = ctx.cache['constant parts']
    obj = ctx.problem.obj
    search = _Search(ctx, fixed, edges, float(obj.characteristic_length))
    total = float(np.prod([face.area for face in ctx.fingers.faces]))
    slack = -ctx.face_slack
    roots = [initial_cells(face, obj.mesh, slack) for face in ctx.fingers.faces]
    queue = []  # the largest box first, so that the pruned fraction grows evenly
    for box in _products(roots):
        _push(queue, box, ())
    unresolved = 0
    while queue and not budget.exhausted() and search.boxes < MAX_BOXES:
        measure, _, box, inherited = heapq.heappop(queue)
        search.boxes += 1
        spend(1)  # a box is a unit of search work (``budget``), beside the LPs it solves
        outcome, twists = _examine(search, box, inherited)
        if isinstance(outcome, str):  # 'pruned'
            search.pruned_measure -= measure
            continue
        if outcome is not None:  # a witness
            return _proof(search, 'witness', total, outcome)
        finger, edge = _longest_edge(box)
        cell = box[finger]
        if np.linalg.norm(cell[(edge + 1) % len(cell)] - cell[edge]) < MIN_EDGE_FRACTION * \
                search.length:
            unresolved += 1  # too small to split: no proof, but other boxes may hold a witness
            continue
        for half in split(cell, edge):
            _push(queue, box[:finger] + (half,) + box[finger + 1:], twists)
    status = 'infeasible' if not queue and not unresolved else 'open'
    return _proof(search, status, total)


def _proof(search, status, total, witness=None):
    """Return the ``Proof`` of a search (pruned fraction of ``total``, the faces' area product)."""
    pruned = sum(search.kinds.values())
    # pruned boxes are disjoint up to boundaries, but grown initial cells overlap and exceed the
    # faces: cap the fraction at 1
    fraction = min(1.0, search.pruned_measure / total)
    return Proof(status, search.boxes, pruned, fraction, witness, dict(search.kinds))


def _examine(search, box, inherited):
    """
    Try the certificates on a box, the cheap ones before its centre, the parametric after.

    Returns
    -------
    outcome : str, (2k,) float or None
        ``'pruned'``, a witness placement, or None (split the box).
    twists : tuple
        Twists to hand to the box's children (tried on them before any LP).

    """
    kind, twists = _cheap_certificate(search, box, inherited)
    if kind is not None:
        return _prune(search, kind), ()
    ctx = search.ctx
    centre = ctx.fingers.clip(np.concatenate([cell.mean(axis=0) for cell in box]))
    at_centre = ctx.reference(centre)
    if at_centre.form_closure:
        return centre, ()
    if at_centre.dual is not None:
        twists += (('plain', at_centre.dual),)
    kind, lifted = _parametric_certificate(search, box, inherited)
    if kind is not None:
        return _prune(search, kind), ()
    return None, twists + lifted


def certificate(ctx, box):
    """
    Return the kind of certificate that prunes a box (``KINDS``), or None.

    The certificates ``branch_and_prune`` tries, without the parent's twists and without the
    test at the box's centre.

    Parameters
    ----------
    ctx : SearchContext
    box : tuple of (q, 2) float
        One convex counter-clockwise cell per free finger (lam frame, mesh units).

    """
    fixed, edges = ctx.cache['constant parts']
    search = _Search(ctx, fixed, edges, float(ctx.problem.obj.characteristic_length))
    kind, _ = _cheap_certificate(search, box, ())
    return kind if kind is not None else _parametric_certificate(search, box, ())[0]


def _cheap_certificate(search, box, inherited):
    """Return (kind or None, twists for the children) of the inherited and relaxation twists."""
    columns = _relaxation(search, box)
    for twist in inherited:
        if twist[0] == 'plain' and _separates(twist[1], columns):
            return 'inherited twist', ()
    verdict = reference_closure(columns, search.ctx.tol)
    dual = _twist_of(verdict.margin, verdict.dual, columns)
    if verdict.rank < 6 or (verdict.margin < -search.ctx.tol.agreement_band and dual is not None
                            and _separates(dual, columns)):
        return 'vertex relaxation', ()
    return None, (('plain', dual),) if dual is not None else ()


def _parametric_certificate(search, box, inherited):
    """Return (kind or None, lifted twists for the children): a twist following each finger."""
    twists = ()
    for finger in range(len(box)):
        previous = next((t[2:] for t in inherited if t[0] == 'lifted' and t[1] == finger), None)
        kind, lifted_twist = _lifted(search, box, finger, previous)
        if kind is not None:
            return kind, ()
        if lifted_twist is not None:
            twists += (('lifted', finger, lifted_twist, box[finger].mean(axis=0)),)
    return None, twists


def _prune(search, kind):
    """Count a pruned box by its certificate's kind."""
    search.kinds[kind] += 1
    return 'pruned'


def _relaxation(search, box):
    """Return the vertex relaxation of a box: fixed columns, then each finger at each corner."""
    blocks = [search.fixed]
    for finger, cell in enumerate(box):
        corners = search.corner_wrenches(finger, cell)  # (V, 6, q_i)
        blocks.append(np.moveaxis(corners, 1, 0).reshape(6, -1))
    return np.concatenate(blocks, axis=1)


def _separates(twist, columns):
    """Return whether ``twist . w < 0`` for every column, beyond rounding (a certificate)."""
    values = twist @ columns
    rounding = _ROUNDING * float(np.max(np.abs(twist) @ np.abs(columns)))
    return bool(np.max(values) + rounding < 0.0)


def _twist_of(margin, dual, columns):
    """
    Return the LP's twist; when the margin LP was infeasible (``-inf``: no weights at all with
    ``W alpha = 0`` and ``sum alpha = 1``, so 1 is outside the row space of W), the
    least-squares twist with every ``twist . w = -1``; None when the solver failed.
    """
    if dual is not None:
        return dual
    if margin == -np.inf:
        return np.linalg.lstsq(columns.T, -np.ones(columns.shape[1]), rcond=None)[0]
    return None


def _lifted(search, box, finger, previous):
    """
    Try a twist affine in finger ``finger``'s position on a box (``parametric twist``).

    Parameters
    ----------
    search : _Search
    box : tuple of (q, 2) float
    finger : int
        The finger whose position the twist follows.
    previous : ((18,) float, (2,) float) or None
        The parent's lifted twist for the same finger and the centre it was taken about, tried
        (moved to this box's centre) before solving the LP.

    Returns
    -------
    kind : str or None
        ``'parametric twist'``, ``'closure threshold'`` or None.
    twist : (18,) float or None
        The LP's lifted twist D = (d0, J_1, J_2) (for the children), when it was solved.

    """
    lifted, groups, corners = lift(search, box, finger)
    if previous is not None:
        kind = _lifted_kind(search, box, lifted, groups, corners,
                            _recentred(*previous, box[finger].mean(axis=0)))
        if kind is not None:
            return kind, None
    # unscaled: the twist is only a candidate, ``_lifted_kind`` checks it with its own bounds
    margin, _, twist = lp_margin_dual(lifted, scaled=False)
    twist = _twist_of(margin, twist, lifted)
    if twist is None:
        return None, None
    return _lifted_kind(search, box, lifted, groups, corners, twist), twist


def _recentred(twist, centre, new_centre):
    """Return a lifted twist about ``centre`` as the same d(lam) about ``new_centre``."""
    moved = np.array(twist, dtype=float)
    moved[:6] += (new_centre - centre) @ moved[6:].reshape(2, 6)
    return moved


def _lifted_kind(search, box, lifted, groups, corners, twist):
    """Return the certificate a lifted twist gives on a box (see the module docstring), or None."""
    values = twist @ lifted
    rounding = _ROUNDING * float(np.max(np.abs(twist) @ np.abs(lifted)))
    upper = np.maximum.reduceat(values, groups) + rounding  # U_i, (N,)
    if np.max(upper) < 0.0:
        return 'parametric twist'
    d_norm = float(np.max(np.abs(twist[:6] + corners @ twist[6:].reshape(2, 6)).sum(axis=1)))
    if _threshold_holds(upper, d_norm, _largest_entry(search, box), search.ctx.tol):
        return 'closure threshold'
    return None


def _threshold_holds(upper, d_norm, largest, tol):
    """
    Return whether no placement can pass the reference test under a twist (module docstring).

    Parameters
    ----------
    upper : (N,) float
        U_i: bounds of ``d(lam) . w_i(lam)`` over the box, rounding allowance included.
    d_norm : float
        A bound of ``|d(lam)|_1`` over the box.
    largest : float
        A bound of ``max(1, max|W(lam)|)`` over the box (``_largest_entry``), with rounding.
    tol : Tolerances

    """
    top = max(0.0, float(np.max(upper)))
    gap = float(np.sum(top - upper))  # G
    usable = gap - d_norm * tol.certificate_residual * largest
    needed = top * (1.0 + tol.certificate_sum) + tol.certificate_alpha_slack * gap
    return usable > 0.0 and needed <= tol.closure_margin * usable


def _largest_entry(search, box):
    """
    Return a bound of ``max(1, max|W(lam)|)`` over a box, W as the reference test builds it.

    Every entry is affine in lam, so its largest magnitude is at a corner; ``1 + _ROUNDING``
    covers the reference path's rounding of the same products.
    """
    largest = max(1.0, float(np.max(np.abs(search.fixed))) if search.fixed.size else 1.0)
    for finger, cell in enumerate(box):
        largest = max(largest, float(np.max(np.abs(search.corner_wrenches(finger, cell)))))
    return largest * (1.0 + _ROUNDING)


def lift(search, box, finger):
    """
    Return the lifted control columns of a box for a twist affine in one finger's position.

    With ``delta = lam_f - centre_f`` (2,) (f = ``finger``, centre: its cell's corner mean) and
    ``D = (d0, J_1, J_2)`` (18,), ``d(lam) . w_i(lam) = D . (w_i, delta_1 w_i, delta_2 w_i)``.
    Each column i of ``W(lam)`` gets control columns whose convex hull holds that lifted vector
    for every lam of the box:

    - fixed contacts (w constant): the lifted vector is affine in delta; the cell's corners;
    - another finger g (w affine in lam_g): bilinear in (lam_g, delta); each pair of corners;
    - finger f itself (quadratic in delta): on each triangle of a fan of its cell, the degree-2
      Bezier control points: the corners, and for each edge (u, v) of the triangles
      ``2 F(mid) - (F(u) + F(v)) / 2``.

    Returns
    -------
    lifted : (18, C) float
    groups : (N,) int
        Start of each column i's control columns in ``lifted`` (``numpy.maximum.reduceat``).
    corners : (V, 2) float
        delta at the cell's corners (where ``|d(lam)|_1`` is largest).

    """
    cell = box[finger]
    corners = cell - cell.mean(axis=0)
    blocks = [_lifted_affine(search.fixed[:, None, :], corners)]  # (18, V, n m)
    for other in range(len(box)):
        if other == finger:
            blocks.append(_lifted_own(search, finger, cell, corners))
        else:
            own = search.corner_wrenches(other, box[other])  # (Vg, 6, q_g)
            w = np.moveaxis(own, 1, 0)  # (6, Vg, m)
            lifted = _lifted_affine(w[:, :, None, :], corners)  # (18, Vg, V, m)
            blocks.append(lifted.reshape(18, -1, w.shape[-1]))
    sizes = [block.shape[1] for block in blocks]
    columns = np.concatenate([np.moveaxis(block, 1, 2).reshape(18, -1) for block in blocks], axis=1)
    starts, offset = [], 0
    for block, size in zip(blocks, sizes):
        count = block.shape[2]
        starts.append(offset + size * np.arange(count))
        offset += size * count
    return columns, np.concatenate(starts), corners


def _lifted_affine(w, deltas):
    """Return ``(w, delta_1 w, delta_2 w)``, (18, ..., V, n), of w (6, ..., 1, n), deltas (V, 2)."""
    shape = np.broadcast_shapes(w.shape, (6,) + w.shape[1:-2] + (len(deltas), w.shape[-1]))
    w = np.broadcast_to(w, shape)
    d = deltas.T.reshape((2,) + (1,) * (w.ndim - 3) + (len(deltas), 1))
    return np.concatenate([w, d[0] * w, d[1] * w], axis=0)


def _lifted_own(search, finger, cell, corners):
    """Return the Bezier control columns of finger ``finger``'s own lifted map: (18, A, m)."""
    pairs = [(i, (i + 1) % len(cell)) for i in range(len(cell))]
    pairs += [(0, j) for j in range(2, len(cell) - 1)]  # the fan's diagonals
    first, second = np.array(pairs).T
    at_corners = search.corner_wrenches(finger, cell)  # (V, 6, q_i)
    middles = 0.5 * (cell[first] + cell[second])
    at_middles = search.corner_wrenches(finger, middles)  # (E, 6, q_i)

    def part(deltas, w):  # F = delta (x) w: (P, 12, m)
        return np.concatenate([deltas[:, 0, None, None] * w, deltas[:, 1, None, None] * w], axis=1)

    own_corners = part(corners, at_corners)
    own_middles = 2.0 * part(middles - cell.mean(axis=0), at_middles) \
        - 0.5 * (own_corners[first] + own_corners[second])
    controls = np.concatenate([np.concatenate([at_corners, own_corners], axis=1),
                               np.concatenate([at_middles, own_middles], axis=1)])  # (A, 18, m)
    return np.moveaxis(controls, 1, 0)


def _push(queue, box, twists):
    """Queue a box by decreasing measure (the product of its cells' areas), with its twists."""
    measure = float(np.prod([signed_area(cell) for cell in box]))
    heapq.heappush(queue, (-measure, next(_ORDER), box, twists))


def _products(roots):
    """Return every combination of one initial cell per finger."""
    combos = [()]
    for cells in roots:
        combos = [combo + (cell,) for combo in combos for cell in cells]
    return combos


def _longest_edge(box):
    """Return (finger, edge index) of the longest cell edge of a box."""
    best = (-1.0, 0, 0)
    for finger, cell in enumerate(box):
        lengths = np.linalg.norm(np.roll(cell, -1, axis=0) - cell, axis=1)
        k = int(np.argmax(lengths))
        best = max(best, (float(lengths[k]), finger, k))
    return best[1], best[2]


def split(cell, edge):
    """
    Cut a convex polygon by the perpendicular bisector of one of its edges.

    Returns
    -------
    tuple of two (q, 2) float
        Convex, counter-clockwise; their union is ``cell``.

    """
    a, b = cell[edge], cell[(edge + 1) % len(cell)]
    middle, direction = 0.5 * (a + b), b - a
    side = (cell - middle) @ direction
    return _clip(cell, side), _clip(cell, -side)


def _clip(cell, side):
    """Return the part of a convex polygon where ``side`` (one value per corner, affine) <= 0."""
    points = []
    for i in range(len(cell)):
        j = (i + 1) % len(cell)
        if side[i] <= 0.0:
            points.append(cell[i])
        if (side[i] < 0.0 < side[j]) or (side[j] < 0.0 < side[i]):
            points.append(cell[i] + (cell[j] - cell[i]) * (side[i] / (side[i] - side[j])))
    return np.array(points)
