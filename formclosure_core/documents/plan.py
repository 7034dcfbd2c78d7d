"""
The plan document layer: grasp_request document -> Problem -> synthesis -> Result -> grasp_result.

Documents are plain dicts defined by ``msg_schemas/grasp_request.schema.json`` and
``msg_schemas/grasp_result.schema.json``; the command line (``formclosure plan``), the Python API
(``formclosure_core.plan``) and the ROS node carry the same ones. Positions are in the object
frame, in mesh units (after ``mesh_scale``); ``normal`` is the OUTWARD surface normal and
``inward_normal`` the direction a fingertip pushes. ``plan`` never raises for bad input: every
``errors.FormClosureError`` becomes a result with ``status: "error"`` and ``error: {code,
message}``, and an unexpected exception becomes code ``internal_error`` (logged with traceback).

A request with ``free_faces: "auto"`` has the planner choose the faces too
(``synthesis.face_choice``): ``auto_request`` turns it into a ``FaceChoiceRequest``, and
``choice_document`` its ``FaceChoice`` into a result whose own contacts are the best grasp's,
with every grasp in ``grasps`` and the search's counts in ``face_choice``.
"""

import dataclasses
import logging
import time

import numpy as np

from formclosure_core.closure.reduction import MAX_REQUEST_COLUMNS
from formclosure_core.closure.wrench import MAX_WRENCH_COLUMNS
from formclosure_core.documents import schemas
from formclosure_core.errors import ContactOffSurface, FormClosureError, InvalidDocument
from formclosure_core.errors import InvalidParameter, UnknownFace
from formclosure_core.documents.objects import load_document_object
from formclosure_core.geometry.pieces import DEFAULT_PIECE_GAP
from formclosure_core.limits import check_field, check_free_fingers
from formclosure_core.problem import Contact, frozen_array, Result, SearchStats, Status
from formclosure_core.problem import Problem, unit_vector
from formclosure_core.synthesis.face_choice import allowed_faces, candidate_faces, choose_faces
from formclosure_core.synthesis.face_choice import FaceChoiceRequest, FORCES, RELAXATION
from formclosure_core.synthesis.solve import solve
from formclosure_core.tolerances import DEFAULT_TOLERANCES

LOGGER = logging.getLogger(__name__)

UNITS = 'mesh units (after mesh_scale); object frame'
# Request fields that a caller (the ROS node's parameters) may give defaults for.
DEFAULT_FIELDS = ('friction_coefficient', 'cone_edges', 'method', 'objective', 'time_budget_s',
                  'piece_gap', 'slip_tolerance')
BUILTIN_DEFAULTS = {'friction_coefficient': 0.5, 'cone_edges': 8, 'method': 'default',
                    'objective': 'centroid', 'time_budget_s': 1.0,
                    'piece_gap': DEFAULT_PIECE_GAP, 'slip_tolerance': 0.0}
AUTO = 'auto'  # free_faces: the planner chooses the faces
# Fields of ``auto`` requests only (refused in others, so those behave exactly as before).
AUTO_FIELDS = ('free_fingers', 'max_grasps', 'exclude_faces', 'approach_direction',
               'approach_cone')
# Two point contacts cannot resist a torque about the line through them (each force passes
# through a point of it), so no grasp of fewer than three contacts is form-closure.
MIN_CONTACTS = 3


def plan(document, *, mesh_loader=None, defaults=None, tol=DEFAULT_TOLERANCES):
    """
    Plan the free fingers of a grasp request (document in, document out).

    Parameters
    ----------
    document : dict
        A ``grasp_request`` document.
    mesh_loader : callable, optional
        ``(path: str, scale: float, *, rules: PieceRules, link: str or None) -> ObjectModel``
        (``objects.load_options``); default: a process-wide cache of loaded objects
        (``mesh_cache.shared_loader``), so that a second request on an unchanged file does not
        load it again. The ROS node passes a cache that enforces allowed folders and size
        limits.
    defaults : dict, optional
        Defaults for the fields in ``DEFAULT_FIELDS``; the request's own fields override them.
    tol : Tolerances

    Returns
    -------
    dict
        A ``grasp_result`` document (``status`` ok, no_solution, infeasible or error).

    Examples
    --------
    >>> plan({'request_id': 'r1'})['error']['code']
    'invalid_request'

    """
    start = time.perf_counter()
    request_id, frame_id = _echo(document)
    timings = {}
    try:
        request = merged_request(document, defaults)
        obj = load_request_object(request, mesh_loader, tol, timings)
        if is_auto(request):
            answer = choice_document(choose_faces(auto_request(request, obj, tol), tol))
        else:
            problem = problem_from_request(request, obj, tol)
            answer = result_document(solve(problem, tol), problem)
        answer['timings'].update(timings)
    except FormClosureError as exc:
        answer = error_result(request_id, exc.code, exc.message, frame_id)
    except Exception as exc:  # noqa: BLE001 - every request is answered, never a traceback
        LOGGER.exception('internal error planning request %r', request_id)
        answer = error_result(request_id, 'internal_error', f'{type(exc).__name__}: {exc}',
                              frame_id)
    answer['timings']['total_s'] = time.perf_counter() - start
    return finite_answer(answer, request_id, frame_id)


def finite_answer(answer, request_id, frame_id=None):
    """
    Return ``answer``, or an ``internal_error`` one when it holds a non-finite number.

    The request schemas bound every magnitude (``limits.FIELD_RANGES``), so this should never
    fire; it keeps a result that JSON cannot carry from ever leaving the planner.
    """
    where = schemas.non_finite_path(answer)
    if where is None:
        return answer
    LOGGER.error('request %r: non-finite number at %s in the result', request_id, where)
    return error_result(request_id, 'internal_error',
                        f'the result held a non-finite number at {where}', frame_id)


def plan_text(text, **kw):
    """
    Parse a JSON text (NaN and Infinity rejected) and plan it; see ``plan``.

    Malformed JSON, or JSON that is not an object, is answered with code ``invalid_request`` and
    ``request_id`` ``''``.
    """
    try:
        document = schemas.parse_json(text)
    except FormClosureError as exc:
        return error_result('', exc.code, exc.message)
    return plan(document, **kw)


def error_result(request_id, code, message, frame_id=None):
    """Return a ``grasp_result`` document with status ``error`` and ``error: {code, message}``."""
    answer = {'request_id': request_id, 'status': 'error', 'form_closure': False,
              'message': message, 'contacts': [], 'warnings': [],
              'timings': {'total_s': 0.0}, 'error': {'code': code, 'message': message}}
    if frame_id is not None:
        answer['frame_id'] = frame_id
    return answer


def _echo(document):
    """Return (request_id, frame_id) to echo, as far as they can be read."""
    if not isinstance(document, dict):
        return '', None
    request_id = document.get('request_id')
    frame_id = document.get('frame_id')
    return (request_id if isinstance(request_id, str) else '',
            frame_id if isinstance(frame_id, str) else None)


def merged_request(document, defaults=None):
    """
    Return the request with defaults filled in, validated against ``grasp_request``.

    Raises
    ------
    InvalidDocument
        When the document (or a default) violates the schema.
    InvalidParameter
        When ``defaults`` names a field outside ``DEFAULT_FIELDS``.

    """
    extra = sorted(set(defaults or {}) - set(DEFAULT_FIELDS))
    if extra or not isinstance(document, dict):
        schemas.validate(document, 'grasp_request')  # a bad document is reported first
    if extra:
        raise InvalidParameter(f'defaults may only set {DEFAULT_FIELDS}, got {extra}')
    # One validation of the merged request covers the document too: the schema checks each
    # top-level property on its own, and the merge only adds properties the document lacks, none
    # of them required (test_planning checks both), so the merged request is valid iff the
    # document and the defaults it takes are.
    request = {**BUILTIN_DEFAULTS, **(defaults or {}), **document}
    schemas.validate(request, 'grasp_request')
    check_parameters(request)
    return request


def check_parameters(request):
    """
    Check the numeric ranges of a request (before any mesh is loaded).

    Returns
    -------
    int
        The number of free fingers.

    Raises
    ------
    InvalidParameter
        mu, cone_edges, the number of free fingers, the time budget (or an ``auto`` request's
        max_grasps, approach_cone) outside ``limits.FIELD_RANGES``; more primitive wrenches
        than ``wrench.MAX_WRENCH_COLUMNS`` (than ``reduction.MAX_REQUEST_COLUMNS`` for the
        paper's methods).
    InvalidDocument
        An ``auto`` request's fields misused (``free_finger_count``).

    """
    for name in ('friction_coefficient', 'cone_edges', 'time_budget_s', 'piece_gap',
                 'slip_tolerance'):
        check_field(name, request[name])
    m, count = request['cone_edges'], free_finger_count(request)
    columns = (len(request.get('fixed_contacts', [])) + count) * m
    if columns > MAX_WRENCH_COLUMNS:
        raise InvalidParameter(f'{columns} primitive wrenches (contacts x cone_edges) exceed '
                               f'{MAX_WRENCH_COLUMNS}')
    if request.get('method') in ('search', 'potential') and columns > MAX_REQUEST_COLUMNS:
        raise InvalidParameter(f"method {request['method']!r} (the paper's reduction) handles at "
                               f'most {MAX_REQUEST_COLUMNS} primitive wrenches, got {columns}; '
                               "use method 'default'")
    return count


def is_auto(request):
    """Return whether a request leaves the choice of faces to the planner."""
    return request.get('free_faces') == AUTO


def free_finger_count(request):
    """
    Return the number of free fingers of a request, after checking its ``auto`` fields.

    Raises
    ------
    InvalidDocument
        ``AUTO_FIELDS`` without ``free_faces: "auto"``, ``auto`` without ``free_fingers``,
        ``approach_direction`` without ``approach_cone`` or the other way round, fewer than
        ``MIN_CONTACTS`` contacts in all.
    InvalidParameter
        ``free_fingers``, ``max_grasps`` or ``approach_cone`` outside ``limits.FIELD_RANGES``.

    """
    if not is_auto(request):
        given = [name for name in AUTO_FIELDS if name in request]
        if given:
            raise InvalidDocument(f'{", ".join(given)}: only with free_faces "auto"')
        return check_free_fingers(len(request['free_faces']))
    if 'free_fingers' not in request:
        raise InvalidDocument('free_faces "auto" needs free_fingers: how many free fingers the '
                              'planner places (1 to 4)')
    count = check_field('free_fingers', request['free_fingers'])
    check_field('max_grasps', request.get('max_grasps', 1))
    if ('approach_direction' in request) != ('approach_cone' in request):
        raise InvalidDocument('approach_direction and approach_cone go together: the cone of '
                              'allowed inward face normals about the direction')
    if 'approach_cone' in request:
        check_field('approach_cone', request['approach_cone'])
    fixed = len(request.get('fixed_contacts', []))
    if fixed + count < MIN_CONTACTS:
        raise InvalidDocument(f'{fixed} fixed contact(s) and {count} free finger(s) make '
                              f'{fixed + count} contact(s): form-closure needs at least '
                              f'{MIN_CONTACTS}, since two point contacts cannot resist a torque '
                              'about the line through them')
    return count


def load_request_object(request, mesh_loader, tol, timings):
    """Load the object, apply the centre-of-mass override; record ``load_s``."""
    start = time.perf_counter()
    obj = load_document_object(request, mesh_loader, tol)
    if 'center_of_mass' in request:
        obj = obj.with_center_of_mass(request['center_of_mass'])
    timings['load_s'] = time.perf_counter() - start
    return obj


def problem_from_request(request, obj, tol=DEFAULT_TOLERANCES):
    """
    Turn a validated request (defaults filled in) and its object into a ``Problem``.

    Raises
    ------
    UnknownFace, AmbiguousFace
        A face index or selector that names no face, or several.
    ContactOffSurface
        A fixed contact farther from the surface (or from its given face) than the tolerance.
    InvalidParameter
        A field outside ``limits.FIELD_RANGES`` (``check_parameters``), a non-unit normal.

    """
    check_parameters(request)
    return _problem(request, obj, fixed_contacts(obj, request, tol), free_faces(obj, request, tol))


def fixed_contacts(obj, request, tol=DEFAULT_TOLERANCES):
    """Return the ``Contact`` of every ``fixed_contacts`` entry, in request order."""
    entries = request.get('fixed_contacts', [])
    nearest = _nearest_faces(obj, entries)
    return tuple(fixed_contact(obj, entry, i, tol, nearest.get(i))
                 for i, entry in enumerate(entries))


def _problem(request, obj, fixed, faces):
    return Problem(obj=obj, fixed_contacts=fixed, free_faces=faces,
                   mu=request['friction_coefficient'], m=request['cone_edges'],
                   method=request['method'], objective=request['objective'],
                   time_budget_s=request['time_budget_s'],
                   slip_tolerance=request['slip_tolerance'], options=request.get('options', {}),
                   request_id=request['request_id'], frame_id=request.get('frame_id'))


def auto_request(request, obj, tol=DEFAULT_TOLERANCES):
    """
    Turn a validated ``free_faces: "auto"`` request and its object into a ``FaceChoiceRequest``.

    The template problem carries the request's settings and fixed contacts, with the first
    candidate face for every free finger (``choose_faces`` replaces them by each tuple's).

    Raises
    ------
    UnknownFace
        An ``exclude_faces`` index that names no face.
    InvalidParameter
        A non-unit ``approach_direction``; no face left once ``exclude_faces`` and the approach
        cone have been applied; the errors of ``problem_from_request``.

    """
    count = check_parameters(request)
    for i, index in enumerate(request.get('exclude_faces', [])):
        _check_index(obj, index, f'exclude_faces[{i}]')
    approach = None
    if 'approach_direction' in request:
        approach = unit_vector(request['approach_direction'], 'approach_direction', tol)
    allowed = allowed_faces(obj, request.get('exclude_faces', []), approach,
                            request.get('approach_cone'), tol)
    if not allowed:
        raise InvalidParameter(f'no face is left for the free fingers: exclude_faces and the '
                               f'approach cone rule out all {len(obj.faces)} planar faces')
    candidates, left_out = candidate_faces(allowed, count)
    template = _problem(request, obj, fixed_contacts(obj, request, tol),
                        (obj.faces[candidates[0]],) * count)
    return FaceChoiceRequest(template, candidates, count, request.get('max_grasps', 1), left_out)


def free_faces(obj, request, tol=DEFAULT_TOLERANCES):
    """Return the PlanarFace of every ``free_faces`` entry (index or {normal, point} selector)."""
    faces = []
    for i, entry in enumerate(request['free_faces']):
        if isinstance(entry, dict):
            entry = {'normal': unit_vector(entry['normal'], f'free_faces[{i}] normal', tol),
                     'point': frozen_array(entry['point'], (3,), f'free_faces[{i}] point')}
        else:
            _check_index(obj, entry, f'free_faces[{i}]')
        faces.append(obj.select_face(entry))
    return tuple(faces)


def _off_surface_message(obj, position, distance, entry, face, i, limit):
    """Say where an off-surface contact is: inside the united body (between pieces), or off it."""
    where = f'fixed_contacts[{i}] at {position.tolist()}'
    if 'face' not in entry and float(obj.distance_to_pieces(position)[0]) <= limit:
        return (f'{where} lies inside the united body: on a face of a piece of the mesh file '
                'that the union of its pieces (or the closing of a slit between them) removed, '
                f'{distance:.6g} mesh units from the outer surface (tolerance {limit:.6g})')
    target = f'face {face.index}' if 'face' in entry else 'the surface'
    return f'{where} is {distance:.6g} from {target} (tolerance {limit:.6g} mesh units)'


def _check_index(obj, index, what):
    if not 0 <= int(index) < len(obj.faces):
        raise UnknownFace(f'{what}: face {index} does not exist (the mesh has '
                          f'{len(obj.faces)} planar faces, 0..{len(obj.faces) - 1})')


def _nearest_faces(obj, entries):
    """
    Return ``{i: (face index, distance)}`` of the entries without a face, in one query.

    One ``ObjectModel.closest_point`` call for every such entry whose position is a finite
    3-vector (the others are left to ``fixed_contact``, which reports them in request order).
    """
    wanted, points = [], []
    for i, entry in enumerate(entries):
        try:
            position = np.asarray(entry['position'], dtype=float)
        except (KeyError, TypeError, ValueError):
            continue
        if 'face' not in entry and position.shape == (3,) and np.all(np.isfinite(position)):
            wanted.append(i)
            points.append(position)
    if not wanted:
        return {}
    _, distances, indices = obj.closest_point(np.array(points))
    return {i: (int(f), float(d)) for i, f, d in zip(wanted, indices, distances)}


def fixed_contact(obj, entry, i, tol=DEFAULT_TOLERANCES, nearest=None):
    """
    Return the ``Contact`` of a ``fixed_contacts`` entry.

    The face is the given one, or the one nearest to the position; the position must lie within
    ``tol.on_surface_distance * L`` of that face. The normal is the given outward one (checked
    unit) or the face's; the first tangent is the face's lambda1 axis. ``nearest`` is the
    (face index, distance) of the position when already known (``_nearest_faces``).
    """
    position = frozen_array(entry['position'], (3,), f'fixed_contacts[{i}] position')
    limit = tol.on_surface_distance * obj.characteristic_length
    if 'face' in entry:
        _check_index(obj, entry['face'], f'fixed_contacts[{i}] face')
        face = obj.faces[int(entry['face'])]
        distance = float(np.linalg.norm(face.point(face.clip(face.lam(position))) - position))
    else:
        if nearest is None:
            _, distances, indices = obj.closest_point(position[None, :])
            nearest = int(indices[0]), float(distances[0])
        face, distance = obj.faces[nearest[0]], nearest[1]
    if distance > limit:
        raise ContactOffSurface(_off_surface_message(obj, position, distance, entry, face, i,
                                                     limit))
    normal = obj.contact_normal(position, face.index, entry.get('normal'),
                                f'fixed_contacts[{i}]')
    return Contact(position=position, inward_normal=-np.asarray(normal), face=face.index,
                   lam=face.lam(position), first_tangent=face.axes[0])


def _contact_entries(result):
    """Return the result's contacts as documents, each with its region when there are any."""
    return [_contact_entry(c, 'fixed' if i < result.fixed_count else 'free', i,
                           result.regions.contacts[i] if result.regions else None)
            for i, c in enumerate(result.contacts)]


def _contact_entry(contact, role, finger, region=None):
    entry = {'role': role, 'finger': finger, 'face': int(contact.face),
             'position': contact.position.tolist(), 'normal': contact.normal.tolist(),
             'inward_normal': contact.inward_normal.tolist(),
             'lambda1_axis': contact.first_tangent.tolist(), 'lambda': contact.lam.tolist()}
    if region is not None:
        entry['region'] = {'points': region.points.tolist(), 'lambda': region.lam.tolist()}
        entry['slip_radius'] = region.slip_radius
    return entry


def _certificate_entry(regions):
    return {'kind': regions.certificate, 'certified_epsilon': regions.certified_epsilon,
            'ball_radius': regions.ball_radius}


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
                   'searched': result.search.searched},
        'timings': dict(result.timings),
        'warnings': list(obj.warnings) + list(result.warnings),
    }
    if problem.frame_id is not None:
        answer['frame_id'] = problem.frame_id
    if result.quality is not None:
        answer['quality'] = dataclasses.asdict(result.quality)
    if result.regions is not None:
        answer['region_certificate'] = _certificate_entry(result.regions)
    return answer


def grasp_entry(grasp):
    """Return one entry of an ``auto`` result's ``grasps`` (a ``face_choice.Grasp``)."""
    result = grasp.result
    return {'faces': list(grasp.faces), 'contacts': _contact_entries(result),
            'quality': dataclasses.asdict(result.quality),
            'region_certificate': _certificate_entry(result.regions),
            'slip_radius': grasp.slip_radius}


def face_choice_entry(choice, left_out):
    """Return the ``face_choice`` summary of an ``auto`` result."""
    counts = choice.counts
    return {'faces': counts.faces, 'tuples': counts.tuples, 'considered': counts.considered,
            'pruned': counts.total_pruned,
            'pruned_by': {'forces': counts.pruned[FORCES],
                          'relaxation': counts.pruned[RELAXATION]},
            'solved': counts.solved, 'ok': counts.ok, 'proved_infeasible': counts.infeasible,
            'left_out': left_out, 'budget_exhausted': counts.budget_exhausted}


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
        stats = SearchStats(template.method, 0, 0, choice.message)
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
