"""
The shared search state of every synthesis method, prepared once per problem (``prepare``).

The joint parameterization (the paper's R^{2n}): the k free fingers are one vector
``lam = (lam1_1, lam2_1, ..., lam1_k, lam2_k)``, ``(2k,) float`` (or ``(..., 2k)`` for a batch),
finger i at ``face_i.origin + lam1_i axes_i[0] + lam2_i axes_i[1]`` (object frame, mesh units). The
free fingers' inward normals, and so their pyramid edges, are constant on a face: only the torque
rows of their wrench columns change with lam, affinely, ``W(lam) = W0 + sum_j lam_j dW_j``
(``AffineWrenches``; columns: fixed contacts in order, each with its model's columns, then free
fingers one after another, each with its own model's q_i columns: m for point contacts, 2m soft, 1
frictionless, ``closure.contact_model.FingerColumns``; a soft contact's torsion does not move with
it, so the slopes are the forces' alone).

The objective u is a convex quadratic ``u(lam) = |J lam + r|^2`` (mesh units squared), either the
paper's 3.4.1 index (``centroid``: squared distance of the centroid of all contacts from the centre
of mass) or its section 4 one (``com_projection``: sum over free fingers of the squared distance to
the centre of mass's projection onto the finger's face plane).

``SearchContext`` holds it all, with the reference LP verdicts (``closure.lp.reference_closure``
on W rebuilt from the contact positions, cached by lam), the paper's reduction of the forces
(``reduction_of``) and the infeasibility proofs (``infeasibility``): a proof for the request's
m-sided pyramids, then the same proofs again for a pyramid that contains the friction cone
(``cone_problem``), so that ``infeasible`` holds for the cone itself. A method returns a
``MethodOutcome``; ``solve.solve`` confirms it.
"""

import copy
from dataclasses import dataclass, field, replace
from functools import cached_property
import math
import time
from typing import Any, Optional, Tuple

import numpy as np

from formclosure_core.budget import Budget
from formclosure_core.closure.batched import batched_closure
from formclosure_core.closure.contact_model import finger_columns, finger_wrenches, FingerColumns
from formclosure_core.closure.lp import lp_margin, reference_closure, wrench_rank
from formclosure_core.closure.quality import centroid_index, com_projection_index
from formclosure_core.closure.reduction import MAX_REQUEST_COLUMNS, reduce_forces
from formclosure_core.closure.wrench import model_wrench_matrix
from formclosure_core.geometry.vectors import cross
from formclosure_core.problem import FRICTIONLESS, MAX_CONE_EDGES, POINT
from formclosure_core.synthesis.prover import branch_and_prune
from formclosure_core.tolerances import DEFAULT_TOLERANCES

# Projected-gradient iterations that move the start from the unconstrained minimizer of u into
# the faces (only the centroid objective with several free fingers needs more than one).
START_ITERATIONS = 60
# Candidates confirmed by the reference LP, best first, before giving up on a method's list.
MAX_CONFIRMATIONS = 8
# Share of the budget left (its work units; its seconds without a work bound) that branch and
# prune may take (``infeasibility``); the default method's margin-guided local search has the
# rest when it proves nothing and finds no placement.
PROVER_SHARE = 0.5
# Edges of the pyramid that contains the friction cone (``cone_problem``): 16 at
# mu / cos(pi / 16) are at most 2 % wider than the cone, whatever their orientation.
CONE_EDGES = 16
# The proofs of ``pyramid_infeasibility``, as the messages name them.
STEP2_EXIT, FORCES_LP, VERTEX_RELAXATION, BRANCH_AND_PRUNE = (
    "the paper's Algorithm 1 step-2 exit", 'the margin LP of the contact forces',
    'the vertex relaxation of the whole faces', 'branch and prune')


@dataclass(frozen=True)
class FreeFingers:
    """
    The joint parameterization of k free fingers, ``lam (..., 2k) -> positions (..., k, 3)``.

    Attributes
    ----------
    faces : tuple of PlanarFace
    origins : (k, 3) float
        Face frame origins (object frame, mesh units).
    axes : (k, 2, 3) float
        Rows: lambda1 and lambda2 axes of each face (unit, orthogonal).
    inward_normals : (k, 3) float
        Unit, into the object.

    """

    faces: Tuple[Any, ...]
    origins: np.ndarray
    axes: np.ndarray
    inward_normals: np.ndarray

    @classmethod
    def from_faces(cls, faces):
        """Return the parameterization of fingers on ``faces`` (one per finger)."""
        origins = np.array([f.origin for f in faces], dtype=float).reshape(-1, 3)
        axes = np.array([np.asarray(f.axes)[:2] for f in faces], dtype=float).reshape(-1, 2, 3)
        inward = np.array([f.inward_normal for f in faces], dtype=float).reshape(-1, 3)
        for array in (origins, axes, inward):
            array.setflags(write=False)
        return cls(tuple(faces), origins, axes, inward)

    @property
    def k(self):
        """Return the number of free fingers."""
        return len(self.faces)

    @property
    def first_tangents(self):
        """Return each finger's first pyramid tangent (its face's lambda1 axis), (k, 3) float."""
        return self.axes[:, 0]

    def split(self, lam):
        """Return ``lam (..., 2k)`` as per-finger coordinates ``(..., k, 2)``."""
        lam = np.asarray(lam, dtype=float)
        return lam.reshape(lam.shape[:-1] + (self.k, 2))

    def positions(self, lam):
        """Return the finger positions ``(..., k, 3)`` (object frame) of ``lam (..., 2k)``."""
        per = self.split(lam)
        return self.origins + np.einsum('...ka,kad->...kd', per, self.axes)

    def positions_reference(self, lam):
        """Return the positions of one ``lam (2k,)`` through ``PlanarFace.point`` (plain path)."""
        per = self.split(lam)
        return np.array([face.point(per[i]) for i, face in enumerate(self.faces)])

    def contains(self, lam, margin=0.0):
        """Return whether every finger lies in its face polygon (``margin`` inset), (...,) bool."""
        per = self.split(lam)
        inside = [np.asarray(face.contains(per[..., i, :], margin), dtype=bool)
                  for i, face in enumerate(self.faces)]
        return np.logical_and.reduce(inside)

    def clip(self, lam):
        """Return ``lam`` with every finger moved into its face polygon, (..., 2k) float."""
        per = self.split(lam).copy()
        for i, face in enumerate(self.faces):
            per[..., i, :] = face.clip(per[..., i, :])
        return per.reshape(np.shape(lam))

    def centroids(self):
        """Return the lam of every face's centroid, (2k,) float."""
        return np.concatenate([face.lam(face.centroid) for face in self.faces])


@dataclass(frozen=True)
class AffineWrenches:
    """
    The wrench matrix as an affine function of lam: ``W(lam) = base + sum_j lam_j slopes[j]``.

    Attributes
    ----------
    base : (6, N) float
        W at lam = 0 (torque divided by L); N = (fixed + k) m, fixed columns first.
    slopes : (2k, 6, N) float
        d W / d lam_j: zero except the torque rows of finger j // 2's m columns.

    """

    base: np.ndarray
    slopes: np.ndarray

    def at(self, lam):
        """Return W(lam), ``(..., 6, N)`` for ``lam (..., 2k)``."""
        lam = np.asarray(lam, dtype=float)
        # a matmul on the flattened slopes: the same sums as tensordot, without its 7 us of
        # Python set-up (one call: 2.6 against 9.7 us)
        change = lam @ self.slopes.reshape(len(self.slopes), -1)
        return self.base + change.reshape(lam.shape[:-1] + self.base.shape)

    @property
    def forces(self):
        """Return the force rows (constant in lam), (3, N) float."""
        return self.base[:3]


def fixed_arrays(problem):
    """Return the fixed contacts' (positions, inward normals, first tangents), each (n, 3)."""
    contacts = problem.fixed_contacts
    positions = np.array([c.position for c in contacts], dtype=float).reshape(-1, 3)
    normals = np.array([c.inward_normal for c in contacts], dtype=float).reshape(-1, 3)
    tangents = np.array([c.first_tangent for c in contacts], dtype=float).reshape(-1, 3)
    return positions, normals, tangents


def constant_parts(problem, fingers):
    """
    Return the parts of a grasp's W that do not depend on lam, from ``grasp_wrenches``'s functions.

    Returns
    -------
    fixed : (6, sum q_i) float
        The fixed contacts' columns (``wrench.model_wrench_matrix``, each with its own model).
    columns : contact_model.FingerColumns
        The free fingers' columns, finger after finger, each with its own model
        (``problem.finger_models``; q_i = m for a point contact, whose forces are the pyramid
        edges): their faces' normals are fixed, and the torsions do not depend on the position.

    """
    obj = problem.obj
    positions, normals, tangents = fixed_arrays(problem)
    fixed = model_wrench_matrix(positions, normals, problem.mu, problem.m,
                                np.asarray(obj.center_of_mass, float), obj.characteristic_length,
                                [c.model for c in problem.fixed_contacts], tangents)
    columns = finger_columns(fingers.inward_normals, problem.mu, problem.m,
                             problem.finger_models, fingers.first_tangents)
    return fixed, columns


def affine_wrenches(problem, fingers, parts=None):
    """
    Return the ``AffineWrenches`` of a problem's grasp.

    Parameters
    ----------
    problem : Problem
    fingers : FreeFingers
    parts : tuple, optional
        ``constant_parts(problem, fingers)``, when the caller has them.

    Returns
    -------
    AffineWrenches

    """
    obj = problem.obj
    center, length = np.asarray(obj.center_of_mass, float), float(obj.characteristic_length)
    fixed, columns = constant_parts(problem, fingers) if parts is None else parts
    free = finger_wrenches(fingers.origins, columns, center, length)
    base = np.concatenate([fixed, free], axis=1)
    slopes = np.zeros((2 * fingers.k,) + base.shape)
    offset = fixed.shape[1]
    for i in range(fingers.k):
        own = columns.block(i)
        block = slice(offset + own.start, offset + own.stop)
        for a in range(2):  # the torsions do not move with the finger
            slopes[2 * i + a, 3:, block] = cross(fingers.axes[i, a], columns.forces[own]).T \
                / length
    return AffineWrenches(base, slopes)


def grasp_wrenches(problem, fingers, lam):
    """Return W of the grasp with the free fingers at ``lam (2k,)``, rebuilt from scratch."""
    obj = problem.obj
    positions, normals, tangents = fixed_arrays(problem)
    positions = np.vstack([positions, fingers.positions_reference(lam)])
    normals = np.vstack([normals, fingers.inward_normals])
    tangents = np.vstack([tangents, fingers.first_tangents])
    return model_wrench_matrix(positions, normals, problem.mu, problem.m,
                               np.asarray(obj.center_of_mass, float), obj.characteristic_length,
                               problem.models, tangents)


def corner_wrenches(points, columns, finger, center, length):
    """
    Return finger ``finger``'s columns with the finger at each of ``points``.

    Parameters
    ----------
    points : (V, 3) float
        Positions of the finger, object frame, mesh units.
    columns : contact_model.FingerColumns
    finger : int
    center : (3,) float
    length : float
        L, mesh units.

    Returns
    -------
    (6, V * q_i) float
        Point after point, the finger's q_i columns at each.

    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    own = columns.of(finger)
    q = len(own.forces)
    at = FingerColumns.of_counts(np.tile(own.forces, (len(points), 1)),
                                 np.tile(own.torsions, (len(points), 1)), [q] * len(points))
    return finger_wrenches(points, at, center, length)


@dataclass(frozen=True)
class Objective:
    """
    The index u as a quadratic in lam: ``u(lam) = |lam @ jacobian.T + offset|^2``.

    Attributes
    ----------
    name : str
        ``centroid`` or ``com_projection``.
    jacobian : (r, 2k) float
    offset : (r,) float
        Mesh units; u is in mesh units squared.

    """

    name: str
    jacobian: np.ndarray
    offset: np.ndarray

    def residual(self, lam):
        """Return ``lam @ J.T + offset``, (..., r) float."""
        return np.asarray(lam, dtype=float) @ self.jacobian.T + self.offset

    def value(self, lam):
        """Return u(lam), (...,) float."""
        return np.sum(self.residual(lam) ** 2, axis=-1)

    def gradient(self, lam):
        """Return du/dlam, (..., 2k) float."""
        return 2.0 * self.residual(lam) @ self.jacobian

    @cached_property
    def curvature(self):
        """Return the largest eigenvalue of J^T J (half u's largest curvature), computed once."""
        return float(np.linalg.norm(self.jacobian, 2)) ** 2


def com_projections(center, fingers):
    """Return the centre of mass projected onto each free finger's face plane, (k, 3) float."""
    n = fingers.inward_normals
    depth = np.sum((np.asarray(center, float) - fingers.origins) * n, axis=1)
    return np.asarray(center, float) - depth[:, None] * n


def objective_of(problem, fingers):
    """
    Return the problem's ``Objective``.

    ``centroid``: u = |(sum of fixed positions + sum of free positions) / n - c|^2 with n all
    contacts. ``com_projection``: u = sum_i |p_i(lam) - proj_i(c)|^2 over the free fingers.
    """
    center = np.asarray(problem.obj.center_of_mass, dtype=float)
    k = fingers.k
    if problem.objective == 'centroid':
        n = problem.n_contacts
        positions, _, _ = fixed_arrays(problem)
        jacobian = fingers.axes.reshape(2 * k, 3).T / n
        offset = (positions.sum(axis=0) + fingers.origins.sum(axis=0)) / n - center
    else:
        jacobian = np.zeros((3 * k, 2 * k))
        for i in range(k):
            jacobian[3 * i:3 * i + 3, 2 * i:2 * i + 2] = fingers.axes[i].T
        offset = (fingers.origins - com_projections(center, fingers)).reshape(-1)
    return Objective(problem.objective, jacobian, offset)


def objective_reference(problem, fingers, lam):
    """Return u at ``lam (2k,)`` through ``quality``'s index functions (plain path)."""
    center = np.asarray(problem.obj.center_of_mass, dtype=float)
    free = fingers.positions_reference(lam)
    if problem.objective == 'centroid':
        positions, _, _ = fixed_arrays(problem)
        return float(centroid_index(np.vstack([positions, free]), center))
    return float(com_projection_index(free, com_projections(center, fingers)))


def start_point(objective, fingers, iterations=START_ITERATIONS, resolution=0.0):
    """
    Return the lam minimizing u with every finger in its face (the paper's Algorithm 2 step 1).

    The unconstrained minimizer nearest to the face centroids (least-norm step), clipped into the
    faces, then projected-gradient steps (step 1 / (2 |J|^2), clipping after each) where clipping
    broke optimality; the best iterate is returned. Exact for ``com_projection`` on convex faces
    (u separates into per-finger squared distances in the plane), where no step is taken; the
    steps stop at the first one that lowers u by ``resolution`` or less.

    Parameters
    ----------
    objective : Objective
    fingers : FreeFingers
    iterations : int
        At most this many projected-gradient steps.
    resolution : float
        Mesh units squared, >= 0. ``prepare`` passes ``(tol.coplanar_distance * L)^2``: where u
        tends to 0 the steps would otherwise go on lowering it geometrically below any geometric
        meaning until ``iterations`` run out.

    Returns
    -------
    (2k,) float

    """
    center = fingers.centroids()
    free = center - np.linalg.pinv(objective.jacobian) @ objective.residual(center)
    lam = fingers.clip(free)
    best, best_u = lam, float(objective.value(lam))
    norm = float(np.linalg.norm(objective.jacobian, 2)) ** 2
    if norm <= 0.0 or objective.name == 'com_projection' or np.array_equal(lam, free):
        return best  # separable (clipping is exact per finger) or already inside
    for _ in range(iterations):
        lam = fingers.clip(lam - objective.gradient(lam) / (2.0 * norm))
        value = float(objective.value(lam))
        if not value < best_u:
            break
        best, best_u, gain = lam, value, best_u - value
        if gain <= resolution:
            break
    return best


@dataclass(frozen=True)
class SearchContext:
    """
    Everything a method needs, prepared once per problem.

    Attributes
    ----------
    problem : Problem
    tol : Tolerances
    fingers : FreeFingers
    wrenches : AffineWrenches
    objective : Objective
    start : (2k,) float
        The u-optimal start inside the faces.
    budget : Budget
        When the search stops (``budget``: its work units, and its clock as the safety net).
    rng : numpy.random.Generator
        Seeded by ``options['seed']`` (default 0).
    cache : dict
        Reference verdicts and the wrench matrices they were decided on, by lam (filled by
        ``reference``), the ``constant_parts`` of those matrices, the reduction and the
        infeasibility proof.
    clock : dict
        Seconds spent so far in reference tests (``'reference_s'``), for ``Result.timings``.

    """

    problem: Any
    tol: Any
    fingers: FreeFingers
    wrenches: AffineWrenches
    objective: Objective
    start: np.ndarray
    budget: Budget
    rng: np.random.Generator
    cache: dict = field(default_factory=dict)
    clock: dict = field(default_factory=lambda: {'reference_s': 0.0})

    def expired(self):
        """Return whether the budget is spent (its work, or its time: ``Budget.exhausted``)."""
        return self.budget.exhausted()

    @property
    def face_slack(self):
        """
        Return how far off its face polygon a free finger may lie and still count as on it.

        Mesh units, negative (``PlanarFace.contains``'s margin): ``tol.coplanar_distance * L``,
        for boundary points that rounding puts just outside (a clipped start, say).
        """
        return -self.tol.coplanar_distance * float(self.problem.obj.characteristic_length)

    def option(self, name, default):
        """Return ``problem.options[name]``, or ``default``."""
        return self.problem.options.get(name, default)

    def batched(self, lam):
        """Return the batched closure verdict of candidates ``lam (B, 2k)``."""
        return batched_closure(self.wrenches.at(np.asarray(lam, float).reshape(-1, 2 * self.k)),
                               self.tol)

    def reference(self, lam):
        """Return the reference LP verdict at ``lam (2k,)`` (rebuilt W; cached)."""
        lam = np.asarray(lam, dtype=float)
        key = ('reference', lam.tobytes())
        if key not in self.cache:
            start = time.perf_counter()
            W = self.rebuilt_wrenches(lam)
            self.cache[key] = reference_closure(W, self.tol)
            self.clock['reference_s'] += time.perf_counter() - start
        return self.cache[key]

    def rebuilt_wrenches(self, lam):
        """
        Return W at ``lam (2k,)`` rebuilt from the contact positions, once per lam.

        The plain path's numbers (``grasp_wrenches``, bit for bit: every column is computed row
        by row), with what does not depend on lam built once (``constant_parts``, shared with
        ``AffineWrenches``: the same function's output, whichever uses it).

        The reference test and the quality of a confirmed answer then see the same matrix.
        """
        lam = np.asarray(lam, dtype=float)
        key = ('wrenches', lam.tobytes())
        if key not in self.cache:
            if 'constant parts' not in self.cache:  # ``prepare`` puts them there
                self.cache['constant parts'] = constant_parts(self.problem, self.fingers)
            fixed, columns = self.cache['constant parts']
            free = finger_wrenches(self.fingers.positions_reference(lam), columns,
                                   self.problem.obj.center_of_mass,
                                   self.problem.obj.characteristic_length)
            W = np.concatenate([fixed, free], axis=1)
            W.setflags(write=False)
            self.cache[key] = W
        return self.cache[key]

    @property
    def k(self):
        """Return the number of free fingers."""
        return self.fingers.k


@dataclass(frozen=True)
class MethodOutcome:
    """
    What a method returns to ``solve``.

    Attributes
    ----------
    candidates : tuple of (2k,) float
        Placements the method's own test calls form-closure, best (smallest u) first.
    iterations : int
    evaluations : int
        Closure tests run by the method.
    searched : str
        What was searched (for the result's message).
    infeasible : str or None
        A proof that no placement exists, when the method found one.

    """

    candidates: Tuple[np.ndarray, ...]
    iterations: int
    evaluations: int
    searched: str
    infeasible: Optional[str] = None


def prepare(problem, tol=DEFAULT_TOLERANCES, budget=None):
    """
    Return the ``SearchContext`` of a problem.

    The start is ``start_point`` with the resolution ``(tol.coplanar_distance * L)^2``. The
    budget, unless given, starts now: ``problem.time_budget_s`` and ``problem.work_budget``
    (``Budget.start``; a work budget needs ``budget.metered``, which ``solve`` opens).
    """
    if budget is None:
        budget = Budget.start(problem.time_budget_s, problem.work_budget)
    fingers = FreeFingers.from_faces(problem.free_faces)
    objective = objective_of(problem, fingers)
    seed = int(problem.options.get('seed', 0))
    resolution = (tol.coplanar_distance * float(problem.obj.characteristic_length)) ** 2
    parts = constant_parts(problem, fingers)
    ctx = SearchContext(problem, tol, fingers, affine_wrenches(problem, fingers, parts),
                        objective, start_point(objective, fingers, resolution=resolution),
                        budget, np.random.default_rng(seed))
    ctx.cache['constant parts'] = parts
    return ctx


def relaxed_wrenches(problem, fingers):
    """
    Return the wrenches of the fixed contacts plus every free finger at every vertex of its face.

    A point of a face is a convex combination of the face's outer-loop vertices and the torque is
    linear in the point, so each free finger's wrench columns, wherever it goes on its face, are
    non-negative combinations of these columns: if they do not positively span R^6, no placement
    does (a proof of infeasibility).

    Returns
    -------
    (6, N') float

    """
    obj = problem.obj
    center, length = np.asarray(obj.center_of_mass, float), float(obj.characteristic_length)
    fixed, columns = constant_parts(problem, fingers)
    blocks = [fixed]
    for i, face in enumerate(fingers.faces):
        corners = np.asarray(face.loops_3d[0], dtype=float)
        blocks.append(corner_wrenches(corners, columns, i, center, length))
    return np.concatenate(blocks, axis=1)


def reduction_of(ctx):
    """
    Return the paper's Algorithm 1 on the problem's (constant) forces, computed once per context.

    Columns of one contact with equal forces are merged (``groups`` = contact index) and the
    points are pruned by contact faces (``edges_per_contact`` = m: the columns are pyramid edges
    in ``wrench``'s order); neither changes the cone the points span for any lam
    (``reduction.reduce_forces``).
    """
    if 'reduction' not in ctx.cache:
        m = ctx.problem.m
        groups = np.repeat(np.arange(ctx.problem.n_contacts), m)
        ctx.cache['reduction'] = reduce_forces(ctx.wrenches.forces, ctx.tol, groups=groups,
                                               edges_per_contact=m)
    return ctx.cache['reduction']


def cone_problem(problem):
    """
    Return a copy of a problem whose pyramids contain its friction cones, in any orientation.

    ``CONE_EDGES`` edges at ``mu' = mu / cos(pi / CONE_EDGES)`` about each inward normal: at unit
    normal force the section of such a pyramid is the regular polygon with vertex radius mu',
    whose inscribed circle has radius ``mu' cos(pi / CONE_EDGES) = mu``, the cone's section. So the
    pyramid holds the cone whatever its first tangent, and with it every pyramid inscribed in the
    cone (any m, any orientation); its wrenches hold theirs at every placement, and a proof that
    its wrenches cannot positively span R^6 is one for them all. The first tangents stay the
    request's. mu' may exceed the request's range (``limits``) by the factor 1 / cos(pi / 16),
    about 1.02; the copy is the proof's wrench set, not a request, so ``Problem``'s checks are not
    run on it.

    Other contact models keep their own: a soft contact's columns become the wide pyramid's 16
    edges each with ``+-gamma f_n`` (``contact_model``), whose cone is the wide pyramid times the
    exact torsion interval, so it contains the friction cone times the interval (the soft model
    itself, and every soft column set inscribed in it): the torsion needs no enlarging, it is
    not linearized. A frictionless contact's normal is its exact set for any pyramid.
    """
    wide = copy.copy(problem)
    object.__setattr__(wide, 'mu', problem.mu / math.cos(math.pi / CONE_EDGES))
    object.__setattr__(wide, 'm', CONE_EDGES)
    return wide


def cone_context(ctx):
    """
    Return ``ctx`` on ``cone_problem(ctx.problem)``: its own wrenches and cache, the same budget.

    The fingers, the objective and the start are those of ``ctx``; the clock is shared, so that
    the reference tests of a proof on the copy count in ``Result.timings['reference_s']``.
    """
    problem = cone_problem(ctx.problem)
    parts = constant_parts(problem, ctx.fingers)
    return replace(ctx, problem=problem, wrenches=affine_wrenches(problem, ctx.fingers, parts),
                   cache={'constant parts': parts})


def pyramid_infeasibility(ctx, share=PROVER_SHARE, paper_exit=True):
    """
    Return a proof that no placement is form-closure with the context's own pyramids, or None.

    Three proofs, tried in turn: (1) the contact forces (constant in lam) cannot positively span
    R^3: with ``paper_exit``, by the paper's Algorithm 1 step-2 exit (they leave E+ or E- empty
    at some force coordinate; tried up to ``reduction.MAX_REQUEST_COLUMNS`` wrenches), else by
    their margin LP (rank below 3 or margin below ``-tol.agreement_band``; for the cone's 16
    edges a contact, where the reduction would cost 50-100 ms whenever it does not exit); (2) the
    vertex relaxation of the whole faces (``relaxed_wrenches``) has rank below 6 or a reference
    LP margin below ``-tol.agreement_band`` (robustly not positively spanning); (3) branch and
    prune over the faces (``prover.branch_and_prune``), for ``share`` of the budget left, which
    prunes every cell by a certificate: a twist separating its vertex relaxation (its parent's or
    the reference LP's), a twist affine in a finger's position separating every placement of the
    cell, or such a twist under which the reference test can accept no placement of the cell
    (zero-margin regions; the proof is in ``prover``'s docstring). The cells cover the faces
    grown by ``face_slack``, so the proof holds for every placement ``solve.confirm`` would count
    as on the faces. Its ``Proof`` is kept in ``ctx.cache['proof']``: a witness it found (a
    closure placement) or, when the budget ended it, how much it pruned.

    Returns
    -------
    (str, str) or None
        The proof's kind (``STEP2_EXIT``, ``FORCES_LP``, ``VERTEX_RELAXATION``,
        ``BRANCH_AND_PRUNE``) and its reason (for the message); cached in ``ctx.cache``.

    """
    if 'pyramid proof' not in ctx.cache:
        forces = _step2_proof(ctx) if paper_exit else _forces_proof(ctx)
        ctx.cache['pyramid proof'] = forces or _whole_face_proof(ctx) or \
            _prune_proof(ctx, share)
    return ctx.cache['pyramid proof']


def _step2_proof(ctx):
    """Return (kind, reason) of the paper's step-2 exit, or None (the forces' LP, not point)."""
    if any(model.name != POINT for model in ctx.problem.models):
        return _forces_proof(ctx)  # the reduction reads m pyramid edges a contact
    small = ctx.problem.n_contacts * ctx.problem.m <= MAX_REQUEST_COLUMNS
    reduction = reduction_of(ctx) if small else None  # its size grows steeply with the columns
    if reduction is None or reduction.feasible:
        return None
    return STEP2_EXIT, ('the contact forces cannot positively span R^3 wherever the free '
                        "fingers go (the paper's Algorithm 1 step-2 exit; "
                        f'{reduction.reason})')


def _forces_proof(ctx):
    """Return (kind, reason) of the forces' margin LP (they cannot span R^3), or None."""
    forces = ctx.wrenches.forces
    margin, _ = lp_margin(forces)  # -inf: no weights at all balance them
    if wrench_rank(forces, ctx.tol) < 3 or margin < -ctx.tol.agreement_band:
        return FORCES_LP, ('the contact forces cannot positively span R^3 wherever the free '
                           f'fingers go (their margin LP: {margin:.3g} < 0)')
    return None


def _whole_face_proof(ctx):
    """Return (kind, reason) of the vertex relaxation, or None."""
    verdict = reference_closure(relaxed_wrenches(ctx.problem, ctx.fingers), ctx.tol)
    if verdict.rank < 6:
        return VERTEX_RELAXATION, (f'the wrenches span only a rank-{verdict.rank} subspace '
                                   'wherever the free fingers go (even with each finger at every '
                                   'vertex of its face at once)')
    if verdict.margin < -ctx.tol.agreement_band:
        return VERTEX_RELAXATION, ('no form-closure even with each free finger at every vertex '
                                   f'of its face at once (reference LP margin '
                                   f'{verdict.margin:.3g} < 0)')
    return None


def _prune_proof(ctx, share):
    """Return (kind, reason) of branch and prune for ``share`` of the budget left, or None."""
    proof = ctx.cache['proof'] = branch_and_prune(ctx, ctx.budget.share(share))
    return (BRANCH_AND_PRUNE, proof.reason()) if proof.status == 'infeasible' else None


def infeasibility(ctx):
    """
    Return a proof that no placement of the free fingers is form-closure, or None.

    ``infeasible`` is claimed for the friction cone, not only for the request's pyramid: first
    ``pyramid_infeasibility`` on the problem's own pyramids (the cheap filter, as it always
    was); when it proves, the same proofs again on ``cone_context(ctx)``, whose pyramids contain
    the cones (``cone_problem``), with all the time left. Only when that holds too is the proof
    returned: then no orientation and no finer pyramid can do better. Every certificate of the
    second proof is a twist d with ``d . w < 0`` for all the wide pyramids' wrenches (or
    ``d . w = 0``: rank below 6), and so for every wrench of the cones (non-negative
    combinations of them), except branch and prune's closure threshold: in zero-margin regions
    its d holds the cones' wrenches at most at rounding above zero, so there the cone grasp is at
    best at margin zero. Frictionless problems skip the second proof (the cone is the inward
    normal's ray, which every pyramid is; so do problems whose contacts are all frictionless, and
    their columns are the normals whatever mu is). When only the first holds, the answer is None and
    ``pyramid_only(ctx)`` says why (for ``no_solution``). The second proof's ``Proof``, if it
    ran branch and prune, is in ``ctx.cache['cone proof']``.
    """
    if 'infeasible' not in ctx.cache:
        ctx.cache['infeasible'] = _cone_infeasibility(ctx)
    return ctx.cache['infeasible']


def _cone_infeasibility(ctx):
    """Return the proof for the cone (``infeasibility``), recording a pyramid-only one."""
    found = pyramid_infeasibility(ctx)
    if found is None:
        return None
    reason = found[1]
    if ctx.problem.mu == 0.0 or all(m.name == FRICTIONLESS for m in ctx.problem.models):
        return (f'{reason}; proved for the friction cone (frictionless: every pyramid is the '
                'inward normal, the cone itself)')
    wide = cone_context(ctx)
    # all the time left: the request's pyramids have no placement, there is nothing to search
    cone = pyramid_infeasibility(wide, share=1.0, paper_exit=False)
    ctx.cache['cone proof'] = wide.cache.get('proof')
    if cone is None:
        ctx.cache['pyramid only'] = _as_oriented(ctx, reason, wide.cache.get('proof'))
        return None
    return (f'{reason}; proved for the friction cone: {cone[0]} refutes the {CONE_EDGES}-edged '
            f'pyramid at mu / cos(pi/{CONE_EDGES}) = {wide.problem.mu:.4g} too, which contains '
            'the cone, so no orientation and no finer pyramid can do better')


def _as_oriented(ctx, reason, proof):
    """Return the no_solution note of a proof that holds for the request's pyramid only."""
    m, wide = ctx.problem.m, f'the {CONE_EDGES}-edged pyramid that contains it'
    if not proof.boxes:  # the whole-face proofs failed, so branch and prune ran (or had no time)
        why = f'the {ctx.budget.kind} budget ran out before the proof for {wide} could run'
    elif proof.status == 'witness':
        why = f'with {wide}, branch and prune found a form-closure placement'
    else:  # open: the time budget, or cells at the size limit
        why = (f'branch and prune for {wide} refuted only {100.0 * proof.pruned_fraction:.1f} % '
               'of the placements before it stopped')
    more = 'try more cone_edges' if m < MAX_CONE_EDGES else (
        f'cone_edges is already at its most, {MAX_CONE_EDGES}')
    return (f'no form-closure with the {m}-edged pyramid as oriented ({reason}); the friction '
            f'cone itself may allow one ({why}): {more}')


def pyramid_only(ctx):
    """
    Return the note of a proof that holds for the request's pyramids only, or None.

    Set by ``infeasibility`` when no placement is form-closure with the m-sided pyramids as
    oriented, but the proof fails for the pyramid that contains the friction cone: the answer
    is ``no_solution``, and nothing more is to be found with these pyramids.
    """
    return ctx.cache.get('pyramid only')
