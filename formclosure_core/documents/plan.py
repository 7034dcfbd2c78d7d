"""
The plan document layer: grasp_request document -> Problem -> synthesis -> Result -> grasp_result.

Documents are plain dicts defined by ``msg_schemas/grasp_request.schema.json`` and
``msg_schemas/grasp_result.schema.json``; the command line (``formclosure plan``), the Python API
(``formclosure_core.plan``) and the ROS node carry the same ones. Positions are in the object
frame, in mesh units (after ``mesh_scale``); ``normal`` is the OUTWARD surface normal and
``inward_normal`` the direction a fingertip pushes. ``plan`` never raises for bad input: every
``errors.FormClosureError`` becomes a result with ``status: "error"`` and ``error: {code,
message}``, and an unexpected exception becomes code ``internal_error`` (logged with traceback).

This module is the route: the request's direction (document -> ``Problem``) is
``request_problem``, the answer's (``Result`` -> document) is ``result_document``.
"""

import logging
import time

from formclosure_core.documents import schemas
from formclosure_core.documents.hand_request import hand_setup, urdf_opener
from formclosure_core.documents.request_problem import auto_request, check_parameters, is_auto
from formclosure_core.documents.request_problem import check_torsion_fields
from formclosure_core.documents.request_problem import load_request_object, problem_from_request
from formclosure_core.documents.result_document import choice_document, result_document
from formclosure_core.errors import FormClosureError, InvalidDocument, InvalidParameter
from formclosure_core.geometry.pieces import DEFAULT_PIECE_GAP
from formclosure_core.problem import check_method_models, check_regions_use, CONTACT_MODELS
from formclosure_core.problem import ContactModel
from formclosure_core.synthesis.face_choice import choose_faces
from formclosure_core.synthesis.solve import solve
from formclosure_core.tolerances import DEFAULT_TOLERANCES

LOGGER = logging.getLogger(__name__)

# Request fields that a caller (the ROS node's parameters) may give defaults for.
DEFAULT_FIELDS = ('friction_coefficient', 'cone_edges', 'method', 'objective', 'time_budget_s',
                  'piece_gap', 'slip_tolerance', 'work_budget', 'contact_model',
                  'torsional_friction', 'contact_regions')
# work_budget None: the time budget alone (``batch`` items default to a work budget)
BUILTIN_DEFAULTS = {'friction_coefficient': 0.5, 'cone_edges': 8, 'method': 'default',
                    'objective': 'centroid', 'time_budget_s': 1.0,
                    'piece_gap': DEFAULT_PIECE_GAP, 'slip_tolerance': 0.0, 'work_budget': None,
                    'contact_model': 'point', 'torsional_friction': 0.0,
                    'contact_regions': True}


def conflicting_defaults(defaults):
    """
    Return why request defaults cannot serve together: ``[(field, reason)]``, empty if they can.

    A request relying on them would be refused every time (``invalid_request``, from
    ``request_problem.check_parameters``): ``contact_regions`` false with a ``slip_tolerance``
    above 0 or objective ``robust`` (``problem.check_regions_use``), or a method of the paper's
    reduction with a contact model other than ``point`` (``problem.check_method_models``). Fields
    not in ``defaults`` take their built-in defaults.

    Examples
    --------
    >>> conflicting_defaults({'contact_regions': False, 'slip_tolerance': 0.0})
    []
    >>> [field for field, _ in conflicting_defaults({'method': 'search', 'contact_model': 'soft'})]
    ['method']

    """
    values = {**BUILTIN_DEFAULTS, **defaults}
    found = []
    try:
        check_regions_use(values['contact_regions'], values['objective'], values['slip_tolerance'])
    except InvalidDocument as exc:
        found.append(('contact_regions', exc.message))
    if values['contact_model'] in CONTACT_MODELS:
        try:
            check_method_models(values['method'], [ContactModel(values['contact_model'])])
        except InvalidDocument as exc:
            found.append(('method', exc.message))
    return found


def plan(document, *, mesh_loader=None, defaults=None, tol=DEFAULT_TOLERANCES,
         robot_description=None, joint_positions=None):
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
    robot_description : str, optional
        The hand's URDF text, for a request whose ``hand`` block has no ``urdf`` (the node's
        latest ``robot_description``).
    joint_positions : Mapping of str to float, optional
        Joint values for the joints the request's ``hand.joint_positions`` leaves out (the
        node's latest ``joint_states``); joints the hand does not have are ignored.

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
        begin = time.perf_counter()
        hand = hand_setup(request, robot_description, joint_positions, urdf_opener(mesh_loader))
        if hand is not None:
            timings['hand_s'] = time.perf_counter() - begin
        if is_auto(request):
            answer = choice_document(choose_faces(auto_request(request, obj, tol, hand), tol))
        else:
            problem = problem_from_request(request, obj, tol, hand)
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
    check_torsion_fields(document, 'the request')  # before a default torsional_friction joins
    request = {**BUILTIN_DEFAULTS, **(defaults or {}), **document}
    schemas.validate(request, 'grasp_request')
    check_parameters(request)
    return request
