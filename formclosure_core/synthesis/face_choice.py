"""
Automatic face choice: the planner picks the free fingers' faces as well as their points.

A **face tuple** is a multiset of k face indices, stored sorted ascending (a ``tuple`` of k
ints): the fingers are interchangeable, so a permutation is never solved twice. Free finger i of
a tuple's answer goes on its i-th face. A face may carry several free fingers, and a free finger
may share a face with a fixed contact: a second contact on a planar face adds no force direction
(its friction pyramid is the same), but it adds torques about a new point, and that can be what
closure lacks. On a cube with three fingers from scratch, two fingers on one face against a
thumb on the opposite face is form-closure, and so is one finger on each of three faces of
which two are opposite, while three fingers on one face never are. Where a repeated face cannot
help, the prunes below say so without solving: a multiset's forces and its vertex relaxation are
those of its distinct faces, so every multiset over a refuted set of faces is refuted at once.

The search, cheapest first (``choose_faces``):

1. **Candidates**: the allowed faces (``allowed_faces``: not excluded, inward normal within the
   approach cone), the largest first (face indices are in area order), as many as keep the
   number of multisets within ``MAX_TUPLES``; the others are left out and reported.
2. **Order**: every multiset gets a cheap score (``tuple_scores``: opposition of the inward
   normals of all contacts, room on the free faces, a small penalty per repeated face); the
   multisets are taken best first, in chunks of ``CHUNK``.
3. **Prunes** (``refutation``, cached by the set of distinct faces), each a proof: (a) the
   contact forces, the fixed contacts' pyramid edges and the free faces' (constant on a face),
   do not positively span R^3: an LP on the three force rows alone; (b) the vertex relaxation of
   the whole faces (``context.relaxed_wrenches``, each free finger at every vertex of its face at
   once) does not positively span R^6 by the reference LP (rank below 6, or margin below
   ``-tol.agreement_band``): no placement on these faces is form-closure with the request's
   pyramids, so they are not solved. Within a chunk the survivors are solved in order of the
   relaxation's LP margin (times its number of columns, so that faces with more corners
   compare), largest first.
4. **Solve**: ``solve.solve`` on each survivor with its share of the budget (a
   ``SOLVE_SLOTS``-th of it, or what is left when less: of the work units when the template has
   a ``work_budget``, every solve then keeping the time left as its safety net; else of the
   time); the search stops when the budget is spent, when every multiset has been
   considered, or once ``max_grasps`` answers are found
   and ``max(max_grasps, MIN_WINDOW)`` more tuples have been solved after the last of them (so
   the ranking chooses among more answers than it returns).

**Infeasible** means for the friction cone: the choice says so only when every multiset was
refuted, by ``solve``'s proof (which holds for the cone) or by a prune that holds for the
pyramid containing the cone too (``context.cone_problem``: the prunes run again on it, only then,
for every pruned set of faces, within the budget); a prune of the request's pyramids alone makes
the answer ``no_solution``, saying that more cone edges may find a grasp.

**With a hand** (``template.hand``): the faces no free finger reaches are left out of the
candidates (``auto_request``, through ``reach.reached_faces``), and each tuple's fingers are
assigned to its faces (``reach.assign_fingers``: each finger a face it reaches); a tuple without
such an assignment is counted as pruned (``ChoiceCounts.unassigned``; not a proof: the reach is
sampled, so such a choice is never called infeasible). The prunes (a), (b) run without the hand
(the whole faces), and each survivor is solved with its fingers by ``solve`` (on the reachable
parts, checked by the hand's kinematics).

**Ranking** of the ``ok`` answers (their quality): the smallest certified slip radius of the free
fingers (``Result.regions``, mesh units), largest first; ties by epsilon (``Quality.epsilon``),
then by the order they were found. Without regions (``Problem.contact_regions`` False) every slip
radius is 0, so epsilon ranks them. The first ``max_grasps`` are returned, one per face tuple.
"""

from dataclasses import dataclass, field, replace
import itertools
import math
import time
from typing import Mapping, Optional, Tuple

import numpy as np

from formclosure_core.budget import Budget, metered, work_ended
from formclosure_core.closure.lp import lp_margin, reference_closure, wrench_rank
from formclosure_core.problem import Status
from formclosure_core.synthesis.context import cone_problem, constant_parts, fixed_arrays
from formclosure_core.synthesis.context import FreeFingers
from formclosure_core.synthesis.context import relaxed_wrenches
from formclosure_core.synthesis.reach import assign_fingers
from formclosure_core.synthesis.solve import solve
from formclosure_core.tolerances import DEFAULT_TOLERANCES

# Most multisets enumerated and scored: 20000 allows every face for k = 1, the 199 largest for
# k = 2, 48 for k = 3 and 24 for k = 4 (scoring them all takes a few milliseconds).
MAX_TUPLES = 20000
# Tuples whose prunes are run before the survivors among them are solved, best margin first.
CHUNK = 16
# Tuples solved after the last of the ``max_grasps`` answers wanted came in, at least: the
# ranking then chooses among more answers than it returns.
MIN_WINDOW = 4
# Each solve has this fraction of the whole budget (its work units with a work budget, else its
# seconds; or what is left, when less): a tuple that is not closure may use all of its share
# (the infeasibility proof and the local search run to it), so at least this many are tried; an
# answer takes a few milliseconds, leaving the rest.
SOLVE_SLOTS = 8
# Weights of the cheap score: opposition is in [0, 1], room in [0, 1], per repeated face.
ROOM_WEIGHT = 0.25
REPEAT_PENALTY = 0.05
FORCES, RELAXATION = 'forces', 'relaxation'


@dataclass(frozen=True)
class FaceChoiceRequest:
    """
    What to choose faces for.

    Attributes
    ----------
    template : Problem
        The settings of every tuple's problem (object, fixed contacts, mu, m, method,
        objective, slip tolerance, options, ids) and the whole search's ``time_budget_s`` and
        ``work_budget`` (``budget``: with one, the work bounds the search, the time is the
        safety net); its ``free_faces`` are replaced by each tuple's faces (any k faces will do
        here).
    candidates : tuple of int
        Face indices the free fingers may go on, ascending.
    k : int
        Free fingers (``limits.FIELD_RANGES['free_fingers']``).
    max_grasps : int
        Answers wanted, each on a different face tuple.
    left_out : int
        Allowed faces not among ``candidates`` (``candidate_faces``'s cap), for the report.
    reach : Mapping or None
        With a hand (``template.hand``, whose ``free_fingers`` are the fingers to place):
        ``{(face index, finger): reach.FingerReach}`` of every candidate face
        (``reach.reach_table``).
    unreached : int
        Allowed faces left out because no free finger reaches them.

    """

    template: object
    candidates: Tuple[int, ...]
    k: int
    max_grasps: int = 1
    left_out: int = 0
    reach: Optional[Mapping] = None
    unreached: int = 0


@dataclass(frozen=True)
class Grasp:
    """
    One ``ok`` answer of the face choice.

    Attributes
    ----------
    faces : tuple of int
        The free fingers' faces, ascending (free finger i on ``faces[i]``).
    problem : Problem
        The problem solved (``template`` with these free faces and its share of the budget).
    result : Result
        Its ``ok`` result (contacts, quality, regions).

    """

    faces: Tuple[int, ...]
    problem: object
    result: object

    @property
    def slip_radius(self):
        """Return the smallest free-finger slip radius, mesh units (the ranking's first key)."""
        return float(self.result.regions.slip_radii(self.result.fixed_count).min())

    @property
    def epsilon(self):
        """Return the answer's epsilon (dimensionless, torque divided by L; the second key)."""
        return float(self.result.quality.epsilon)


@dataclass
class ChoiceCounts:
    """
    What the face choice did; ``considered = pruned + solved + waiting``.

    Attributes
    ----------
    faces : int
        Candidate faces.
    tuples : int
        Multisets of k candidate faces.
    considered : int
        Tuples whose prunes were run.
    pruned : dict of str to int
        Tuples refuted by each prune (``forces``, ``relaxation``).
    unassigned : int
        With a hand: tuples whose faces the free fingers cannot share out, each on a face it
        reaches (counted among the pruned, though not a proof).
    solved : int
        Tuples handed to ``solve``.
    ok : int
        Of those, ``ok`` answers.
    infeasible : int
        Of those, proved infeasible by ``solve`` (for the friction cone).
    budget_exhausted : bool
        The budget ended the search before every tuple was considered or enough answers
        were found.
    ended_by : str
        With ``budget_exhausted``: ``'work'`` (the work budget) or ``'time'``; else ``''``.
    work_units : int
        Units of work the whole choice spent (``budget``), prunes and solves.
    as_oriented : int
        Pruned tuples whose prune fails for the pyramid containing the friction cone (counted
        only when every tuple was refuted; see ``cone_check``).
    cone_check : str
        The prunes run again for the pyramid containing the cone, which happens only when every
        tuple was refuted: ``''`` (not run), ``'done'`` or ``'budget'`` (the budget ended it;
        ``ended_by`` says which).

    """

    faces: int = 0
    tuples: int = 0
    considered: int = 0
    pruned: dict = field(default_factory=lambda: {FORCES: 0, RELAXATION: 0})
    unassigned: int = 0
    solved: int = 0
    ok: int = 0
    infeasible: int = 0
    budget_exhausted: bool = False
    ended_by: str = ''
    work_units: int = 0
    as_oriented: int = 0
    cone_check: str = ''

    @property
    def total_pruned(self):
        """Return the number of tuples refuted by the prunes (and left unassigned)."""
        return sum(self.pruned.values()) + self.unassigned


@dataclass(frozen=True)
class FaceChoice:
    """
    The outcome of ``choose_faces``.

    Attributes
    ----------
    request : FaceChoiceRequest
    status : Status
        ``OK`` with at least one grasp; ``INFEASIBLE`` when every multiset of the allowed faces
        was refuted for the friction cone (by a prune that holds for the pyramid containing it,
        or by ``solve``'s proof) and none was left out; else ``NO_SOLUTION``.
    grasps : tuple of Grasp
        Ranked (see the module docstring), at most ``max_grasps``.
    counts : ChoiceCounts
    message : str
        What was considered, pruned and solved.
    timings : dict of str to float
        Seconds: ``prune_s`` (scores and prunes), ``solve_s`` (the solves), ``choice_s``
        (everything).

    """

    request: FaceChoiceRequest
    status: Status
    grasps: Tuple[Grasp, ...]
    counts: ChoiceCounts
    message: str
    timings: dict


def allowed_faces(obj, exclude=(), approach=None, cone=None, tol=DEFAULT_TOLERANCES):
    """
    Return the indices of the faces a free finger may go on, ascending.

    Parameters
    ----------
    obj : ObjectModel
    exclude : iterable of int
        Face indices the hand cannot reach.
    approach : (3,) float, optional
        Unit direction the hand moves in as it approaches the object (object frame).
    cone : float, optional
        Radians, 0 to pi: with ``approach``, only faces whose INWARD normal (the fingertip's
        push) is within this angle of ``approach`` are allowed (``tol.zero`` of rounding on the
        cosine, so a face exactly on the cone's boundary is in).

    Returns
    -------
    tuple of int

    """
    excluded = {int(i) for i in exclude}
    keep = [face.index for face in obj.faces if face.index not in excluded]
    if approach is not None:
        limit = math.cos(float(cone)) - tol.zero
        direction = np.asarray(approach, dtype=float)
        keep = [i for i in keep if float(obj.faces[i].inward_normal @ direction) >= limit]
    return tuple(keep)


def candidate_faces(allowed, k, max_tuples=MAX_TUPLES):
    """
    Return (candidates, left_out): the first allowed faces whose multisets of k stay in bounds.

    Face indices are in area order (largest first), so the candidates are the largest allowed
    faces, as many as keep ``comb(count + k - 1, k) <= max_tuples``; ``left_out`` counts the
    rest.
    """
    allowed = sorted(allowed)
    count = len(allowed)
    while count > 1 and math.comb(count + k - 1, k) > max_tuples:
        count -= 1
    return tuple(allowed[:count]), len(allowed) - count


def face_tuples(candidates, k):
    """Return every multiset of k of ``candidates`` as rows, (T, k) int, each row ascending."""
    rows = list(itertools.combinations_with_replacement(sorted(candidates), k))
    return np.array(rows, dtype=int).reshape(-1, k)


def tuple_scores(obj, fixed_normals, tuples):
    """
    Return the cheap score of every face tuple, (T,) float (larger is more promising).

    Parameters
    ----------
    obj : ObjectModel
    fixed_normals : (n, 3) float
        Inward unit normals of the fixed contacts.
    tuples : (T, k) int
        Face indices, each row ascending (``face_tuples``).

    Notes
    -----
    Opposition, ``1 - |sum of the inward normals of all contacts| / (n + k)`` in [0, 1]: contact
    forces that push against each other are what closure needs (it is 1 when the normals cancel,
    0 when they are all alike); room, the mean over the free faces of
    ``min(1, sqrt(area) / L)`` (a larger face leaves more placements), weighted by
    ``ROOM_WEIGHT``; minus ``REPEAT_PENALTY`` per finger on a face already holding a free finger,
    so that at otherwise equal scores the fingers are spread.

    """
    normals = np.array([f.inward_normal for f in obj.faces], dtype=float)
    areas = np.array([f.area for f in obj.faces], dtype=float)
    length = float(obj.characteristic_length)
    fixed_normals = np.asarray(fixed_normals, dtype=float).reshape(-1, 3)
    total = normals[tuples].sum(axis=1) + fixed_normals.sum(axis=0)
    opposition = 1.0 - np.linalg.norm(total, axis=1) / (len(fixed_normals) + tuples.shape[1])
    room = np.minimum(1.0, np.sqrt(areas[tuples]) / length).mean(axis=1)
    repeats = np.sum(tuples[:, 1:] == tuples[:, :-1], axis=1)  # rows are ascending
    return opposition + ROOM_WEIGHT * room - REPEAT_PENALTY * repeats


def contact_forces(problem):
    """
    Return the forces of every contact's columns, fixed then free, as force columns (3, N).

    Unit vectors, object frame: the fixed contacts' and the free faces' (constant on a face):
    pyramid edges (twice for a soft contact), the inward normal for a frictionless one.
    """
    fixed, columns = constant_parts(problem, FreeFingers.from_faces(problem.free_faces))
    return np.concatenate([fixed[:3], columns.forces.T], axis=1)


def refutation(problem, tol=DEFAULT_TOLERANCES):
    """
    Return why no placement on the problem's free faces is form-closure, or None; and a score.

    Parameters
    ----------
    problem : Problem
        Its ``free_faces`` are the tuple's faces.
    tol : Tolerances
        ``agreement_band``, ``rank_relative``, ``zero``.

    Returns
    -------
    prune : str or None
        ``FORCES`` (the contact forces do not positively span R^3) or ``RELAXATION`` (the vertex
        relaxation of the whole faces does not positively span R^6), each a proof for the
        problem's pyramids (for the friction cone when given ``context.cone_problem``'s); None
        when neither refutes the faces.
    margin : float
        The relaxation's reference LP margin times its number of columns (dimensionless, at
        most 1; ``-inf`` when a prune refuted the faces): how far the whole faces are inside
        closure.

    """
    forces = contact_forces(problem)
    margin, _ = lp_margin(forces)
    if wrench_rank(forces, tol) < 3 or margin < -tol.agreement_band:  # -inf: LP infeasible
        return FORCES, -math.inf
    relaxed = relaxed_wrenches(problem, FreeFingers.from_faces(problem.free_faces))
    verdict = reference_closure(relaxed, tol)
    if verdict.rank < 6 or verdict.margin < -tol.agreement_band:
        return RELAXATION, -math.inf
    # t* <= 1 / N: times N, margins of relaxations with different numbers of columns (faces
    # with more corners, a multiset's repeated face counted once) compare
    return None, float(verdict.margin) * relaxed.shape[1] if math.isfinite(verdict.margin) else 0.0


class _Search:
    """The state of one face choice: prune cache, counts, answers, clock."""

    def __init__(self, request, tol):
        self.request, self.tol = request, tol
        self.start = time.perf_counter()
        template = request.template
        self.budget = Budget.start(template.time_budget_s, template.work_budget)
        self.cache = {}
        self.cone_cache = {}
        self.pruned_tuples = []
        self.counts = ChoiceCounts(faces=len(request.candidates))
        self.found = []
        self.solved_since_enough = 0
        self.clock = {'prune_s': 0.0, 'solve_s': 0.0}

    def problem(self, faces, share=None, fingers=None):
        """
        Return the template on ``faces``; ``share``: its (seconds, units) of the budget; with a
        hand, ``fingers`` on the faces (else no hand).
        """
        template = self.request.template
        seconds, units = (template.time_budget_s, template.work_budget) if share is None \
            else share
        hand = None if fingers is None else replace(template.hand, free_fingers=fingers)
        return replace(template, free_faces=tuple(template.obj.faces[i] for i in faces),
                       time_budget_s=seconds, work_budget=units, hand=hand)

    def fingers(self, faces):
        """Return the free fingers assigned to ``faces`` (None: no assignment; () no hand)."""
        if self.request.reach is None:
            return ()
        return assign_fingers(self.request.reach, faces, self.request.template.hand.free_fingers)

    def prune(self, faces):
        """Return (prune or None, margin) of a tuple, by its set of distinct faces (cached)."""
        key = tuple(sorted(set(faces)))
        if key not in self.cache:
            self.cache[key] = refutation(self.problem(key), self.tol)
        return self.cache[key]

    def cone_refuted(self, faces):
        """Return whether a pruned tuple's prune holds for the cone too (cached by face set)."""
        key = tuple(sorted(set(faces)))
        if key not in self.cone_cache:
            problem = self.problem(key)
            # frictionless: the cone is the normal's ray, which the request's pyramid is
            self.cone_cache[key] = problem.mu == 0.0 or \
                refutation(cone_problem(problem), self.tol)[0] is not None
        return self.cone_cache[key]

    def enough(self):
        """Return whether ``max_grasps`` answers are in and the window after them is solved."""
        wanted = self.request.max_grasps
        return (len(self.found) >= wanted
                and self.solved_since_enough >= max(wanted, MIN_WINDOW))

    def expired(self):
        return self.budget.exhausted()

    def solve_one(self, faces, fingers=()):
        """Solve one tuple with its share of the budget (``SOLVE_SLOTS``), at most what is left."""
        begin = time.perf_counter()
        template = self.request.template
        share = self.budget.slot(template.time_budget_s, template.work_budget, SOLVE_SLOTS)
        if share is None:
            return
        problem = self.problem(faces, share, fingers or None)
        result = solve(problem, self.tol)
        self.counts.solved += 1
        if len(self.found) >= self.request.max_grasps:
            self.solved_since_enough += 1
        if result.status is Status.OK:
            self.found.append(Grasp(tuple(int(i) for i in faces), problem, result))
            self.counts.ok += 1
        elif result.status is Status.INFEASIBLE:
            self.counts.infeasible += 1
        self.clock['solve_s'] += time.perf_counter() - begin


def choose_faces(request, tol=DEFAULT_TOLERANCES):
    """
    Choose the free fingers' faces and solve them (the module docstring's search).

    Parameters
    ----------
    request : FaceChoiceRequest
    tol : Tolerances

    Returns
    -------
    FaceChoice

    """
    with metered():
        return _choose_faces(request, tol)


def _choose_faces(request, tol):
    """Return ``choose_faces``'s FaceChoice, counting the work on the current meter."""
    search = _Search(request, tol)
    begin = time.perf_counter()
    fixed_normals = fixed_arrays(request.template)[1]
    tuples = face_tuples(request.candidates, request.k)
    order = np.argsort(-tuple_scores(request.template.obj, fixed_normals, tuples), kind='stable')
    search.counts.tuples = len(tuples)
    search.clock['prune_s'] += time.perf_counter() - begin
    for first in range(0, len(order), CHUNK):
        if search.expired() or search.enough():
            break
        survivors = _pruned_chunk(search, [tuples[i] for i in order[first:first + CHUNK]])
        for _, faces, fingers in survivors:
            if search.expired() or search.enough():
                break
            search.solve_one(faces, fingers)
    return _outcome(search)


def _pruned_chunk(search, chunk):
    """Return the survivors of a chunk as (margin, faces, fingers), largest margin first."""
    begin = time.perf_counter()
    survivors = []
    for faces in chunk:
        search.counts.considered += 1
        fingers = search.fingers(faces)
        if fingers is None:
            search.counts.unassigned += 1
            continue
        prune, margin = search.prune(faces)
        if prune is None:
            survivors.append((margin, faces, fingers))
        else:
            search.counts.pruned[prune] += 1
            search.pruned_tuples.append(faces)
    survivors.sort(key=lambda entry: -entry[0])  # stable: equal margins keep the score order
    search.clock['prune_s'] += time.perf_counter() - begin
    return survivors


def ranked(grasps, count):
    """Return the best ``count`` grasps: largest smallest free slip radius, then epsilon."""
    return tuple(sorted(grasps, key=lambda g: (-g.slip_radius, -g.epsilon))[:count])


def _outcome(search):
    counts, request = search.counts, search.request
    complete = counts.considered == counts.tuples
    counts.budget_exhausted = not complete and not search.enough()
    grasps = ranked(search.found, request.max_grasps)
    refuted = counts.total_pruned + counts.infeasible
    status = Status.OK if grasps else Status.NO_SOLUTION
    if not grasps and complete and refuted == counts.tuples and request.left_out == 0 and \
            request.reach is None:
        status = _cone_status(search)
    counts.work_units = search.budget.spent
    if counts.budget_exhausted or counts.cone_check == 'budget':
        counts.ended_by = 'work' if search.budget.work_exhausted() else 'time'
    timings = dict(search.clock, choice_s=time.perf_counter() - search.start)
    return FaceChoice(request, status, grasps, counts, choice_message(counts, request, status),
                      timings)


def _cone_status(search):
    """
    Return ``INFEASIBLE`` when every prune of a refuted search holds for the cone, else not.

    Every tuple was refuted; the pruned ones are checked again with ``cone_problem``'s pyramids
    (``ChoiceCounts.as_oriented`` counts those whose prune fails), within the budget.
    """
    counts, begin = search.counts, time.perf_counter()
    counts.cone_check = 'done'
    for faces in search.pruned_tuples:
        if search.expired():
            counts.cone_check = 'budget'
            break
        counts.as_oriented += not search.cone_refuted(faces)
    search.clock['prune_s'] += time.perf_counter() - begin
    done = counts.cone_check == 'done' and counts.as_oriented == 0
    return Status.INFEASIBLE if done else Status.NO_SOLUTION


def choice_message(counts, request, status):
    """Return the human summary of a face choice."""
    text = (f'face choice: {counts.considered} of {counts.tuples} face tuples ({request.k} '
            f'free finger(s) on {counts.faces} candidate faces) considered, '
            f'{counts.total_pruned} pruned ({counts.pruned[FORCES]} by the contact forces, '
            f'{counts.pruned[RELAXATION]} by the vertex relaxation'
            + (f', {counts.unassigned} by the fingers\' reach' if request.reach is not None
               else '')
            + f'), {counts.solved} solved, {counts.ok} form-closure')
    if counts.infeasible:
        text += f', {counts.infeasible} proved infeasible by the solver'
    if request.unreached:
        text += f'; {request.unreached} allowed faces no free finger reaches were left out'
    if request.left_out:
        text += (f'; {request.left_out} smaller allowed faces left out (at most {MAX_TUPLES} '
                 'tuples)')
    if counts.budget_exhausted:
        text += ('; ' + work_ended(counts.work_units) if counts.ended_by == 'work'
                 else '; the time budget ended the search')
    if counts.as_oriented:
        text += (f'; {counts.as_oriented} of the pruned tuples are refuted only for the '
                 f'{request.template.m}-edged pyramid as oriented, not for the friction cone: '
                 'more cone_edges may find a grasp')
    elif counts.cone_check == 'budget':
        text += (f'; the {counts.ended_by} budget ended before the prunes were proved for the '
                 'friction cone too')
    if status is Status.INFEASIBLE:
        text = ('infeasible: no multiset of the allowed faces admits a form-closure grasp '
                '(proved for the friction cone); ' + text)
    return text
