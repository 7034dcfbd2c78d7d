"""
Branch and prune over the free fingers' faces: a proof that no placement is form-closure.

A *box* is one convex cell (a polygon in the face's (lambda1, lambda2) frame, mesh units) per free
finger. On a face the force directions of a finger are fixed and its torques are affine in the
contact point, so wherever the finger is in its cell, each of its wrench columns is a convex
combination of the columns at the cell's corners. Hence, if the *vertex relaxation* of a box
(the fixed contacts' columns and, for each finger, its columns at every corner of its cell) does
not positively span R^6, no placement in the box is form-closure: the reference LP
(``closure.lp``) gives a separating hyperplane, a twist c with c . w <= 0 for every column,
which we accept when its margin is below ``-tol.agreement_band`` (or the rank is below 6). Such a
box is *pruned*.

A box that is not pruned has its centre tested (the reference LP on the grasp there): a closure
placement is a *witness*, and the search stops. Otherwise the box is split: the cell with the
longest edge (over all fingers) is cut in two by the perpendicular bisector of that edge. The
search ends with a proof (every box pruned: ``infeasible``), a witness, or, at the time budget or
when a cell gets smaller than ``MIN_EDGE_FRACTION`` of L, open, with the fraction of the
placements (the product of the fingers' face areas) pruned so far.

Initial cells: a convex face is one cell; a non-convex face, its triangles (their union is the
face, so the cells never leave it).
"""

from dataclasses import dataclass
import heapq
import itertools
import time
from typing import Optional

import numpy as np

from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.wrench import wrenches_from_edges
from formclosure_core.geometry.faces import signed_area

# Cells whose longest edge is below this fraction of L are not split further: the box stays open.
MIN_EDGE_FRACTION = 1e-4
# Boxes examined at the most (a memory bound on the queue; the time budget usually ends first).
MAX_BOXES = 20000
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
        Boxes examined (one relaxation LP each).
    pruned : int
        Boxes pruned by a certificate.
    pruned_fraction : float
        Fraction of all placements (product measure of the faces' areas) in pruned boxes.
    witness : (2k,) float or None
        A closure placement (``status == 'witness'``), joint lam.

    """

    status: str
    boxes: int
    pruned: int
    pruned_fraction: float
    witness: Optional[np.ndarray] = None

    def reason(self):
        """Return the proof as a result message (``status == 'infeasible'``)."""
        return (f'no placement of the free fingers is form-closure: branch and prune over their '
                f'faces pruned all {self.pruned} cells of {self.boxes} examined, each by a '
                'separating-hyperplane certificate of its vertex relaxation (reference LP '
                'margin below the agreement band, or rank < 6)')


def initial_cells(face, mesh):
    """Return a face's initial cells: (q, 2) float polygons, counter-clockwise, lam frame."""
    if face.is_convex:
        outline = np.asarray(face.loops_2d[0], dtype=float)
        return [outline if signed_area(outline) > 0.0 else outline[::-1]]
    triangles = np.asarray(mesh.triangles, dtype=float)[face.triangles]
    cells = [face.lam(tri) for tri in triangles]
    return [cell if signed_area(cell) > 0.0 else cell[::-1] for cell in cells]


def branch_and_prune(ctx, deadline):
    """
    Prove that no placement is form-closure, or find one, before ``deadline``.

    Parameters
    ----------
    ctx : SearchContext
    deadline : float
        ``time.perf_counter()`` value.

    Returns
    -------
    Proof

    """
    fingers, tol = ctx.fingers, ctx.tol
    fixed, edges = ctx.cache['constant parts']
    obj = ctx.problem.obj
    length = float(obj.characteristic_length)
    total = float(np.prod([face.area for face in fingers.faces]))
    roots = [initial_cells(face, obj.mesh) for face in fingers.faces]
    queue = []  # the largest box first, so that the pruned fraction grows evenly
    for box in _products(roots):
        _push(queue, box)
    boxes = pruned = unresolved = 0
    pruned_measure = 0.0
    while queue and time.perf_counter() < deadline and boxes < MAX_BOXES:
        measure, _, box = heapq.heappop(queue)
        boxes += 1
        if _refuted(box, fingers, fixed, edges, obj, length, tol):
            pruned += 1
            pruned_measure -= measure
            continue
        centre = np.concatenate([cell.mean(axis=0) for cell in box])
        if ctx.reference(centre).form_closure:
            return Proof('witness', boxes, pruned, pruned_measure / total, centre)
        finger, edge = _longest_edge(box)
        cell = box[finger]
        if np.linalg.norm(cell[(edge + 1) % len(cell)] - cell[edge]) < MIN_EDGE_FRACTION * length:
            unresolved += 1  # too small to split: no proof, but other boxes may hold a witness
            continue
        for half in split(cell, edge):
            _push(queue, box[:finger] + (half,) + box[finger + 1:])
    status = 'infeasible' if not queue and not unresolved else 'open'
    return Proof(status, boxes, pruned, pruned_measure / total)


def _push(queue, box):
    """Queue a box by decreasing measure (the product of its cells' areas)."""
    measure = float(np.prod([signed_area(cell) for cell in box]))
    heapq.heappush(queue, (-measure, next(_ORDER), box))


def _products(roots):
    """Return every combination of one initial cell per finger."""
    combos = [()]
    for cells in roots:
        combos = [combo + (cell,) for combo in combos for cell in cells]
    return combos


def _refuted(box, fingers, fixed, edges, obj, length, tol):
    """Return whether a box's vertex relaxation is robustly not form-closure (a certificate)."""
    blocks = [fixed]
    for i, cell in enumerate(box):
        corners = fingers.origins[i] + cell @ fingers.axes[i]
        repeated = np.broadcast_to(edges[i], (len(corners),) + edges[i].shape)
        blocks.append(wrenches_from_edges(corners, repeated, obj.center_of_mass, length))
    verdict = reference_closure(np.concatenate(blocks, axis=1), tol)
    return verdict.rank < 6 or verdict.margin < -tol.agreement_band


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

