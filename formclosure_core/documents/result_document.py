"""
A grasp answer's direction: a synthesis ``Result`` (or a face choice) -> ``grasp_result`` document.

Positions are in the object frame, in mesh units (after ``mesh_scale``); ``normal`` is the
OUTWARD surface normal and ``inward_normal`` the direction a fingertip pushes. ``choice_document``
turns a ``free_faces: "auto"`` request's ``FaceChoice`` into a result whose own contacts are the
best grasp's, with every grasp in ``grasps`` and the search's counts in ``face_choice``.
With a hand (``Result.hand``): every free contact carries ``finger_name`` and
``joint_positions`` (its finger's joints), a fixed contact named by a finger its
``finger_name``; the result carries ``hand_reach`` (how much of its face each free finger
reaches) and, with ``ok``, ``hand_joint_state`` (the whole hand: fixed fingers unchanged, free
ones at their targets).
"""

import dataclasses

import numpy as np

from formclosure_core.problem import Result, SearchStats, Status
from formclosure_core.synthesis.face_choice import FORCES, RELAXATION

UNITS = 'mesh units (after mesh_scale); object frame'


def _contact_entries(result):
    """Return the result's contacts as documents, each with its region when there are any."""
    entries = [_contact_entry(c, 'fixed' if i < result.fixed_count else 'free', i,
                              result.regions.contacts[i] if result.regions else None)
               for i, c in enumerate(result.contacts)]
    hand = result.hand
    if hand is not None and entries:
        for entry, finger in zip(entries, hand.fixed_fingers):
            if finger is not None:
                entry['finger_name'] = finger
        for entry, target in zip(entries[result.fixed_count:], hand.targets):
            entry['finger_name'] = target.finger
            entry['joint_positions'] = target.joint_positions
    return entries


def _hand_entries(result, answer):
    """Add ``hand_reach`` and (with ``ok``) ``hand_joint_state`` of a hand result to a document."""
    hand = result.hand
    if hand is None:
        return answer
    answer['hand_reach'] = [{'finger': r.finger, 'face': r.face, 'fraction': r.fraction}
                            for r in hand.reaches]
    if hand.joint_state is not None:
        answer['hand_joint_state'] = {'name': list(hand.joint_state['name']),
                                      'position': list(hand.joint_state['position'])}
    return answer


def _contact_entry(contact, role, finger, region=None):
    entry = {'role': role, 'finger': finger, 'face': int(contact.face),
             'position': contact.position.tolist(), 'normal': contact.normal.tolist(),
             'inward_normal': contact.inward_normal.tolist(),
             'lambda1_axis': contact.first_tangent.tolist(), 'lambda': contact.lam.tolist(),
             'contact_model': contact.model.name,
             'torsional_friction': contact.model.torsional_friction}
    if region is not None:
        entry['region'] = {'points': region.points.tolist(), 'lambda': region.lam.tolist()}
        entry['slip_radius'] = region.slip_radius
    return entry


def _certificate_entry(regions):
    return {'kind': regions.certificate, 'certified_epsilon': regions.certified_epsilon,
            'ball_radius': regions.ball_radius}


def model_warnings(problem):
    """Return a warning naming the soft contacts without torsional friction (point contacts)."""
    idle = [i for i, model in enumerate(problem.models) if model.idle_torsion]
    if not idle:
        return []
    return [f'{len(idle)} soft contact(s) (contacts {idle}, fixed ones first) have '
            'torsional_friction 0 and apply a point contact\'s wrenches: give torsional_friction '
            'or patch_radius for a torque about the normal']


def result_document(result, problem):
    """
    Return the ``grasp_result`` document of a synthesis ``Result``.

    Parameters
    ----------
    result : Result
    problem : Problem
        The problem solved (for the echoed fields, units and parameters).

    Returns
    -------
    dict

    """
    obj = problem.obj
    answer = {
        'request_id': problem.request_id, 'status': result.status.value,
        'form_closure': result.form_closure, 'message': result.message, 'units': UNITS,
        'center_of_mass': np.asarray(obj.center_of_mass, dtype=float).tolist(),
        'characteristic_length': float(obj.characteristic_length),
        'friction_coefficient': problem.mu, 'cone_edges': problem.m,
        'contacts': _contact_entries(result),
        'search': {'method': result.search.method, 'iterations': result.search.iterations,
                   'closure_evaluations': result.search.closure_evaluations,
                   'searched': result.search.searched,
                   'work_units': result.search.work_units},
        'timings': dict(result.timings),
        'warnings': list(obj.warnings) + list(result.warnings) + model_warnings(problem),
    }
    if problem.frame_id is not None:
        answer['frame_id'] = problem.frame_id
    if result.quality is not None:
        answer['quality'] = dataclasses.asdict(result.quality)
    if result.regions is not None:
        answer['region_certificate'] = _certificate_entry(result.regions)
    return _hand_entries(result, answer)


def grasp_entry(grasp):
    """Return one entry of an ``auto`` result's ``grasps`` (a ``face_choice.Grasp``)."""
    result = grasp.result
    entry = {'faces': list(grasp.faces), 'contacts': _contact_entries(result),
             'quality': dataclasses.asdict(result.quality),
             'region_certificate': _certificate_entry(result.regions),
             'slip_radius': grasp.slip_radius}
    return _hand_entries(result, entry)


def face_choice_entry(choice, left_out):
    """Return the ``face_choice`` summary of an ``auto`` result."""
    counts = choice.counts
    return {'faces': counts.faces, 'tuples': counts.tuples, 'considered': counts.considered,
            'pruned': counts.total_pruned,
            'pruned_by': _pruned_by(counts, choice.request),
            'solved': counts.solved, 'ok': counts.ok, 'proved_infeasible': counts.infeasible,
            'left_out': left_out, 'budget_exhausted': counts.budget_exhausted,
            'work_units': counts.work_units,
            **({'unreached': choice.request.unreached} if choice.request.reach is not None
               else {})}


def _pruned_by(counts, request):
    """Return ``face_choice.pruned_by`` (with ``reach`` when the request has a hand)."""
    entry = {'forces': counts.pruned[FORCES], 'relaxation': counts.pruned[RELAXATION]}
    if request.reach is not None:
        entry['reach'] = counts.unassigned
    return entry


def choice_document(choice):
    """
    Return the ``grasp_result`` document of a face choice (``face_choice.FaceChoice``).

    With answers, the result is the best grasp's (its contacts, quality, regions, search and
    warnings), its message prefixed by the choice's, with every grasp in ``grasps``; without,
    a ``no_solution`` or ``infeasible`` result saying what was considered. ``timings`` are the
    choice's (``prune_s``, ``solve_s``, ``choice_s``); ``face_choice`` has its counts.
    """
    request = choice.request
    if choice.grasps:
        best = choice.grasps[0]
        answer = result_document(best.result, best.problem)
        answer['message'] = (f'{choice.message}; best faces {list(best.faces)}: '
                             f'{best.result.message}')
    else:
        template = request.template
        stats = SearchStats(template.method, 0, 0, choice.message, choice.counts.work_units)
        message = choice.message if choice.status is Status.INFEASIBLE else (
            f'no form-closure grasp found: {choice.message}')
        result = Result(choice.status, (), None, stats, message, {'total_s': 0.0}, (),
                        len(template.fixed_contacts))
        answer = result_document(result, template)
    answer['grasps'] = [grasp_entry(grasp) for grasp in choice.grasps]
    answer['face_choice'] = face_choice_entry(choice, request.left_out)
    answer['timings'] = dict(choice.timings)
    if request.left_out:
        answer['warnings'].append(f'face choice: {request.left_out} of the smallest allowed faces '
                                  'were left out (too many face tuples); exclude_faces or an '
                                  'approach cone narrows the choice')
    return answer
