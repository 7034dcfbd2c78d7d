"""
Solve a grasp-synthesis problem: run its method, confirm the answer, measure its quality.

``solve`` dispatches on ``problem.method`` (``default``, ``search``: the paper's Method 1,
``potential``: its Method 2), then confirms the method's candidates, best first, with the
reference LP test (``closure.lp.reference_closure``) on a wrench matrix rebuilt from the contact
positions (``SearchContext.rebuilt_wrenches``): nothing is called ``ok`` that this confirmation
rejects. The confirmed answer is then settled (``robust.settle``): its certified contact
regions are computed (unless ``problem.contact_regions`` is False), and the free fingers moved deeper into them when the objective is
``robust`` or a ``slip_tolerance`` asks for more room. Infeasibility is claimed only with a proof
that holds for the friction cone (``context.infeasibility``); a proof for the request's pyramids
alone gives ``no_solution`` saying so (``context.pyramid_only``). This is the only module of the
wing that knows the methods; they import ``context``, never this one.

A problem with a hand (``Problem.hand``) is solved on the parts of its free faces the fingers
reach, and every answer is checked by the hand's kinematics (``reach``, ``solve_with_hand``).
"""

from dataclasses import replace
import time

import numpy as np

from formclosure_core.budget import Budget, metered
from formclosure_core.closure.quality import centroid_index, epsilon_quality
from formclosure_core.closure.regions import FACETS
from formclosure_core.problem import Contact, ContactRegion, POINT_CONTACT, Quality, Regions
from formclosure_core.problem import Result
from formclosure_core.problem import SearchStats, Status
from formclosure_core.synthesis import reach
from formclosure_core.synthesis.context import fixed_arrays, infeasibility, MAX_CONFIRMATIONS
from formclosure_core.synthesis.context import prepare, pyramid_only
from formclosure_core.synthesis.default import default_method
from formclosure_core.synthesis.potential import potential
from formclosure_core.synthesis.robust import settle
from formclosure_core.synthesis.search import search
from formclosure_core.tolerances import DEFAULT_TOLERANCES

# The methods by ``problem.method`` (``problem.METHODS``).
METHODS = {'default': default_method, 'search': search, 'potential': potential}


def confirm(ctx, candidates):
    """
    Return the first candidate the reference LP confirms, with its verdict, or (None, None).

    Candidates outside the face polygons are never confirmed; a point on an edge (the clipped
    start, say) counts as inside within ``tol.coplanar_distance * L`` (``PlanarFace.contains``
    with a negative margin, as its rounding note advises). At most ``MAX_CONFIRMATIONS``
    reference tests are run.
    """
    tried = 0
    for lam in candidates:
        lam = np.asarray(lam, dtype=float)
        if not bool(ctx.fingers.contains(lam, ctx.face_slack)):
            continue
        verdict = ctx.reference(lam)
        if verdict.form_closure:
            return lam, verdict
        tried += 1
        if tried >= MAX_CONFIRMATIONS:
            break
    return None, None


def free_contacts(fingers, lam, models=None):
    """
    Return the free fingers at ``lam (2k,)`` as ``Contact`` objects, in order.

    ``models`` gives each finger's ``ContactModel`` (``Problem.finger_models``); None: point
    contacts.
    """
    per = fingers.split(lam)
    positions = fingers.positions_reference(lam)
    models = (POINT_CONTACT,) * fingers.k if models is None else tuple(models)
    return tuple(Contact(position=positions[i], inward_normal=fingers.inward_normals[i],
                         face=face.index, lam=per[i], first_tangent=fingers.first_tangents[i],
                         model=models[i])
                 for i, face in enumerate(fingers.faces))


def quality_of(ctx, chosen, objective):
    """
    Return the ``Quality`` of a settled placement (``robust.Placement``).

    Epsilon is the nearest facet of the wrench hull the regions were cut from (the same W the
    reference test confirmed, ``SearchContext.rebuilt_wrenches``); when that hull could not be
    used (regions ``wrench_ball`` or ``contact_points``), Qhull again through
    ``epsilon_quality`` (merged facets allowed), started from the reference test's twist.
    """
    problem, lam, verdict = ctx.problem, chosen.lam, chosen.verdict
    positions, _, _ = fixed_arrays(problem)
    everything = np.vstack([positions, ctx.fingers.positions_reference(lam)])
    center = np.asarray(problem.obj.center_of_mass, dtype=float)
    epsilon = chosen.regions.epsilon
    if chosen.regions.certificate != FACETS:  # regions' epsilon is the LP bound, or none
        epsilon = epsilon_quality(ctx.rebuilt_wrenches(lam), verdict.dual)
    return Quality(lp_margin=float(verdict.margin), epsilon=float(epsilon), u=float(chosen.u),
                   objective=objective, u_centroid=float(centroid_index(everything, center)))


def regions_of(ctx, contacts, chosen):
    """Return the ``Regions`` document of a settled placement, corners in 3-D as well."""
    found = chosen.regions
    regions = []
    for contact, polygon, radius in zip(contacts, found.polygons, found.slip_radii):
        face = ctx.problem.obj.faces[contact.face]
        points = contact.position + (polygon - contact.lam) @ np.asarray(face.axes)[:2]
        regions.append(ContactRegion(polygon, points, radius))
    return Regions(found.certificate, found.certified_epsilon, found.ball_radius,
                   tuple(regions))


def solve(problem, tol=DEFAULT_TOLERANCES):
    """
    Find a form-closure placement of the free fingers, within its budget (with a hand:
    ``solve_with_hand``).

    The search stops when ``problem.time_budget_s`` is spent, or, with ``problem.work_budget``,
    when that many units of work (``budget``) are, the time budget then being only the safety
    net: the outcome depends on the problem alone. The work is counted in a ``budget.metered``
    scope (the caller's, when it has one: the face choice's).

    Parameters
    ----------
    problem : Problem
    tol : Tolerances

    Returns
    -------
    Result
        ``ok`` only when the reference LP test confirms the placement; ``infeasible`` only with a
        proof that holds for the friction cone (see ``infeasibility``); otherwise
        ``no_solution`` with what was searched (and, when a proof holds for the request's
        pyramids only, that note first: more cone edges may find a grasp).
        ``ok`` carries ``Result.regions`` (``robust.settle``), and a placement found that misses
        ``problem.slip_tolerance`` gives ``no_solution`` with the best slip radius.
        ``timings``: ``solve_s`` (the method), ``verify_s`` (the reference confirmation),
        ``regions_s`` (the contact regions, and the moves for slip room when asked),
        ``quality_s`` (epsilon, u and the regions in 3-D, with ``ok``), ``total_s``, and
        ``reference_s``: the part of ``solve_s + verify_s`` spent in reference LP tests (a
        method may run them itself, e.g. on the u-optimal start).
        ``search.work_units``: the units of work spent (``budget``), whether bounded or not.

    """
    with metered():
        if problem.hand is not None:
            return solve_with_hand(problem, tol)
        return _solve_on_faces(problem, tol)


def _solve_on_faces(problem, tol):
    """Run the method on the problem's faces, confirm, settle (``solve`` without a hand)."""
    run = METHODS[problem.method]
    start = time.perf_counter()
    # the methods minimize a paper index; ``robust`` starts from the centroid one's answer
    searched = replace(problem, objective='centroid') if problem.objective == 'robust' else problem
    ctx = prepare(searched, tol)
    outcome = run(ctx)
    solved = time.perf_counter()
    lam, verdict = (None, None) if outcome.infeasible else confirm(ctx, outcome.candidates)
    verified = time.perf_counter()
    stats = SearchStats(problem.method, outcome.iterations, outcome.evaluations,
                        outcome.searched)
    timings = {'solve_s': solved - start, 'verify_s': verified - solved,
               'reference_s': ctx.clock['reference_s']}
    if lam is not None:
        settled = settle(ctx, lam, verdict, problem.objective, problem.slip_tolerance)
        stats = replace(stats, work_units=ctx.budget.spent)
        timings['regions_s'] = time.perf_counter() - verified
        if settled.meets_tolerance:
            return _ok_result(ctx, problem, outcome, settled, stats, timings, start)
        timings['total_s'] = time.perf_counter() - start
        return Result(Status.NO_SOLUTION, (), None, stats, _short_message(problem, settled),
                      timings, (), len(problem.fixed_contacts))
    reason = outcome.infeasible or infeasibility(ctx)
    stats = replace(stats, work_units=ctx.budget.spent)
    timings['total_s'] = time.perf_counter() - start
    if reason is not None:
        notes = (_proof_note(ctx.cache.get('proof'))
                 + _proof_note(ctx.cache.get('cone proof'), ' for the friction cone'))
        stats = replace(stats, searched=stats.searched + notes)
        return Result(Status.INFEASIBLE, (), None, stats, f'infeasible: {reason}', timings, (),
                      len(problem.fixed_contacts))
    message = f'no form-closure placement found: {outcome.searched}'
    if pyramid_only(ctx) is not None:
        message = f'{pyramid_only(ctx)}; searched: {outcome.searched}'
    proof = ctx.cache.get('proof')
    if proof is not None and proof.status == 'open' and proof.boxes:
        message += (f'; branch and prune over the free faces refuted {proof.pruned} of '
                    f'{proof.boxes} cells ({100.0 * proof.pruned_fraction:.1f} % of the '
                    f'placements) before the {ctx.budget.kind} budget ran out')
    if outcome.candidates:
        message += (f'; {len(outcome.candidates)} candidate(s) passed the method\'s test but '
                    'not the reference LP confirmation')
    return Result(Status.NO_SOLUTION, (), None, stats, message, timings, (),
                  len(problem.fixed_contacts))


def _ok_result(ctx, problem, outcome, settled, stats, timings, start):
    """Return the ``ok`` Result of a settled placement (quality, regions, warnings, timings)."""
    chosen = settled.placement
    contacts = problem.fixed_contacts + free_contacts(ctx.fingers, chosen.lam,
                                                      problem.finger_models)
    begin = time.perf_counter()
    quality = quality_of(ctx, chosen, problem.objective)
    regions = regions_of(ctx, contacts, chosen)
    timings['quality_s'] = time.perf_counter() - begin
    timings['total_s'] = time.perf_counter() - start
    return Result(Status.OK, contacts, quality, stats, _ok_message(outcome, quality, settled),
                  timings, answer_warnings(ctx, chosen.lam, quality), len(problem.fixed_contacts),
                  regions)


def _proof_note(proof, which=''):
    """The ``search`` note of a branch-and-prune proof (``which`` one), cells and certificates."""
    if proof is None or proof.status != 'infeasible':
        return ''
    kinds = ', '.join(f'{count} by {kind}' for kind, count in proof.kinds.items() if count)
    return f'; branch and prune{which}: {proof.boxes} cells, pruned {kinds}'


def _short_message(problem, settled):
    """The no_solution message when closure was found but no placement tolerates the slip."""
    return (f'form-closure placements exist, but none found lets every free finger slip '
            f'{problem.slip_tolerance:g} mesh units (slip_tolerance): the best smallest '
            f'free-finger slip radius found is {settled.placement.slip:.6g} mesh units, over '
            f'{settled.tried} certified placement(s)')


def answer_warnings(ctx, lam, quality):
    """
    Return warnings about a confirmed placement a hand controller should know of.

    An epsilon below ``tol.on_surface_distance`` (closure rests on lever arms shorter than the
    contact position tolerance, e.g. a finger a hair's breadth from a fixed one), a margin inside
    ``tol.agreement_band`` (the placement is at the edge of closure: a small slip may break it)
    and a free finger on an edge of its face (within
    ``tol.coplanar_distance * L``: the clipped u-optimal start can be there).
    """
    warnings = []
    if quality.epsilon < ctx.tol.on_surface_distance:
        # epsilon ~ (weakest lever arm) / L: below the contact position tolerance (a fraction
        # of L), a slip within that tolerance may break closure although the LP margin is large
        warnings.append(f'epsilon {quality.epsilon:.3g} is below {ctx.tol.on_surface_distance:g}: '
                        'closure rests on lever arms shorter than the contact position '
                        'tolerance; a small slip may break it')
    if quality.lp_margin <= ctx.tol.agreement_band:
        warnings.append(f'LP margin {quality.lp_margin:.3g} is within {ctx.tol.agreement_band:g} '
                        'of the closure boundary: a small slip may break form-closure')
    edge = ctx.tol.coplanar_distance * float(ctx.problem.obj.characteristic_length)
    per = ctx.fingers.split(lam)
    for i, face in enumerate(ctx.fingers.faces):
        if float(face.boundary_distance(per[i])) <= edge:
            warnings.append(f'free finger {i} lies on an edge of face {face.index}')
    return tuple(warnings)


def _ok_message(outcome, quality, settled):
    moved = '' if settled.tried == 1 else (f'; settled among {settled.tried} certified '
                                           'placements for slip room')
    return (f'form-closure placement found and confirmed by the reference LP (margin '
            f'{quality.lp_margin:.3g}, u {quality.u:.4g}); {outcome.searched}{moved}')


def solve_with_hand(problem, tol=DEFAULT_TOLERANCES):
    """
    Solve a problem with a hand: on the reachable parts of the faces, each answer checked.

    Every free finger's face is clipped to the part its pad reaches (``reach.face_reaches``);
    a finger that reaches none of its face gives ``no_solution`` saying which finger reaches how
    much of which face. The methods then run unchanged on the clipped faces (so the certified
    regions are cut to them), and an ``ok`` answer is returned only when ``reach.check_placement``
    passes (inverse kinematics within ``tol.ik_residual`` of each finger's length, joint
    limits, no penetration); otherwise the failing finger's part is shrunk (or, after a
    penetration, cut away from the failed placement: ``reach.face_without``) and the search runs
    again, ``reach.HAND_ATTEMPTS`` times in all. ``infeasible`` on the clipped faces is reported
    as ``no_solution`` (the reach is sampled, an under-approximation).

    The budget: without ``work_budget``, ``time_budget_s`` bounds the whole solve, the reach
    included: the reach stops between its refinement rounds once the budget is spent (then
    ``no_solution`` saying so; nothing unfinished is cached), and the search gets what is left.
    With ``work_budget`` the reach, geometry and not counted work, always runs to its end (the
    answer must not depend on the clock) and the clock, the safety net, starts after it. The
    attempts share one ``budget.Budget`` (each gets what the earlier ones left, on the scope's
    safety clock), and ``search.work_units`` counts them all.

    Returns
    -------
    Result
        ``Result.hand`` is a ``reach.HandAnswer`` (with ``ok``: joint targets and the hand's
        joint state). ``timings`` add ``reach_s`` (the clipping) and ``hand_check_s``.

    """
    start = time.perf_counter()
    hand, fixed = problem.hand, len(problem.fixed_contacts)
    by_time = problem.work_budget is None
    deadline = start + problem.time_budget_s
    reaches = reach.face_reaches(hand, problem.free_faces,
                                 (lambda: time.perf_counter() >= deadline) if by_time else None)
    timings = {'reach_s': time.perf_counter() - start, 'hand_check_s': 0.0}
    stats = SearchStats(problem.method, 0, 0, 'reach of the free fingers')
    if len(reaches) < len(problem.free_faces):
        timings['total_s'] = time.perf_counter() - start
        return Result(Status.NO_SOLUTION, (), None, stats, _reach_timeout_message(
            problem, reaches, timings['reach_s']), timings, (), fixed,
            hand=reach.HandAnswer(reaches, (), None, hand.fixed_fingers))
    if not all(r.reachable for r in reaches):
        timings['total_s'] = time.perf_counter() - start
        return Result(Status.NO_SOLUTION, (), None, stats, reach.out_of_reach_message(reaches),
                      timings, (), fixed, hand=reach.HandAnswer(reaches, (), None,
                                                                 hand.fixed_fingers))
    faces = [reach.reachable_face(face, r.polygon)
             for face, r in zip(problem.free_faces, reaches)]
    failures, result = [], None
    # One budget for every attempt (each gets what the earlier ones left): by time what the
    # reach left; by work the request's units, the safety net's clock starting after the reach.
    seconds = problem.time_budget_s - (time.perf_counter() - start if by_time else 0.0)
    budget = Budget.start(seconds, problem.work_budget)
    for _ in range(reach.HAND_ATTEMPTS):
        seconds, units = budget.seconds_left(), budget.work_left()
        if seconds <= 0.0 or units == 0:
            break
        result = _solve_on_faces(replace(problem, free_faces=tuple(faces), hand=None,
                                         time_budget_s=seconds, work_budget=units), tol)
        result = replace(result, search=replace(result.search, work_units=budget.spent))
        if result.status is not Status.OK:
            break
        begin = time.perf_counter()
        check = reach.check_placement(problem, result.contacts[fixed:], tol, reaches)
        timings['hand_check_s'] += time.perf_counter() - begin
        if check.answer is not None:
            return _timed(replace(result, hand=check.answer), timings, start)
        failures.append(check.reason)
        if check.failed is None:
            break
        failed = faces[check.failed]
        cut = reach.face_without(failed, result.contacts[fixed + check.failed].lam) \
            if check.penetrates else None
        smaller = cut if cut is not None else reach.shrunk_face(failed)
        result = None
        if smaller is None:  # nothing left, or the smaller part would cross a hole
            break
        faces[check.failed] = smaller
    stats = replace(stats, work_units=budget.spent)
    return _timed(_hand_failure(problem, result, reaches, failures, stats, budget), timings,
                  start)


def _reach_timeout_message(problem, reaches, seconds):
    """Say that the time budget ended while the free fingers' reach was computed."""
    finger = problem.hand.free_fingers[len(reaches)]
    face = problem.free_faces[len(reaches)].index
    return (f'the time budget ({problem.time_budget_s:g} s) ended while computing the reach of '
            f'finger {finger!r} on face {face} ({seconds:.3g} s spent on the reach; reaches '
            'finished are kept for the next request)')


def _hand_failure(problem, result, reaches, failures, stats, budget):
    """The ``no_solution`` Result of a hand problem without a checked answer."""
    fixed = len(problem.fixed_contacts)
    answer = reach.HandAnswer(reaches, (), None, problem.hand.fixed_fingers)
    share = '; '.join(f'finger {r.finger!r} reaches {100.0 * r.fraction:.1f} % of face {r.face}'
                      for r in reaches)
    if failures:
        message = (f'form-closure placements found on the reachable parts of the faces '
                   f'({share}), but none passed the hand check: ' + '; '.join(failures))
        return Result(Status.NO_SOLUTION, (), None, result.search if result else stats,
                      message, {'total_s': 0.0}, (), fixed, hand=answer)
    if result is None:
        ended = 'the work budget' if budget.work_exhausted() else 'the time budget'
        return Result(Status.NO_SOLUTION, (), None, stats, f'{ended} ended before a placement '
                      f'on the reachable parts was found ({share})', {'total_s': 0.0},
                      (), fixed, hand=answer)
    message = result.message
    if result.status is Status.INFEASIBLE:
        message = (f'no form-closure placement on the reachable parts of the faces ({share}): '
                   f'{result.message}; the reach is sampled (an under-approximation), so '
                   'placements just outside it are not ruled out')
    else:
        message = f'on the reachable parts of the faces ({share}): {message}'
    return replace(result, status=Status.NO_SOLUTION, message=message, hand=answer)


def _timed(result, timings, start):
    """Return ``result`` with the hand's timings added and ``total_s`` from ``start``."""
    merged = dict(result.timings)
    merged.update(timings)
    merged['total_s'] = time.perf_counter() - start
    return replace(result, timings=merged)
