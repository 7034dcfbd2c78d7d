"""
A grasp request's direction: a validated request document (defaults filled in) -> ``Problem``.

Positions are in the object frame, in mesh units (after ``mesh_scale``); a document's ``normal``
is the OUTWARD surface normal, a ``Contact`` carries the inward one. A request with
``free_faces: "auto"`` has the planner choose the faces too (``synthesis.face_choice``):
``auto_request`` turns it into a ``FaceChoiceRequest``. A request with a ``hand`` block gets its
``HandSetup`` from ``hand_request.hand_setup``, passed in here as ``hand``: a fixed contact may
then name its finger instead of a position, and the faces no free finger reaches are left out
of an ``auto`` choice.
"""

from dataclasses import replace
import time

import numpy as np

from formclosure_core.closure.contact_model import column_counts, patch_torsional_friction
from formclosure_core.closure.reduction import MAX_REQUEST_COLUMNS
from formclosure_core.closure.wrench import MAX_WRENCH_COLUMNS
from formclosure_core.documents.hand_request import finger_contact
from formclosure_core.documents.objects import load_document_object
from formclosure_core.errors import ContactOffSurface, InvalidDocument, InvalidParameter
from formclosure_core.errors import UnknownFace
from formclosure_core.limits import check_field, check_free_fingers, free_finger_range
from formclosure_core.problem import all_finite, check_method_models, check_regions_use, Contact
from formclosure_core.problem import ContactModel, FRICTIONLESS
from formclosure_core.problem import frozen_array, Problem, SOFT, unit_vector
from formclosure_core.synthesis.face_choice import allowed_faces, candidate_faces
from formclosure_core.synthesis.face_choice import FaceChoiceRequest
from formclosure_core.synthesis.reach import reach_table, reached_faces
from formclosure_core.tolerances import DEFAULT_TOLERANCES

AUTO = 'auto'  # free_faces: the planner chooses the faces
# Fields of ``auto`` requests only (refused in others, so those behave exactly as before).
AUTO_FIELDS = ('free_fingers', 'max_grasps', 'exclude_faces', 'approach_direction',
               'approach_cone')
# Two point contacts cannot resist a torque about the line through them (each force passes
# through a point of it), so no grasp of fewer than three contacts is form-closure.
MIN_CONTACTS = 3
# Unless one is a soft contact: its torsion about its normal resists that spin (two soft fingers
# pinching a box at the centres of opposite faces are form-closure).
MIN_SOFT_CONTACTS = 2
# Positively spanning R^6 takes at least 7 wrenches: 7 frictionless contacts (one column each).
MIN_WRENCHES = 7
# The wrenches one contact can apply span at most this many dimensions (``wrench_span``): a
# point contact's forces (their torques follow from them), a soft one's with its torsion about
# the normal, a frictionless one's normal force; together they must span the 6 of R^6.
POINT_SPAN, SOFT_SPAN, FRICTIONLESS_SPAN = 3, 4, 1
WRENCH_DIMENSIONS = 6
# With a hand and ``auto``: the reach is computed for at most this many allowed faces, the
# largest (face indices are in area order); the others count as left out (``left_out``). Each
# reach costs tens of milliseconds to seconds (``HandModel.reachable_polygon``), so a scan with
# thousands of faces would otherwise spend minutes before the choice begins.
MAX_REACH_FACES = 64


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
        mu, cone_edges, the number of free fingers, the time or work budget (or an ``auto``
        request's max_grasps, approach_cone) outside ``limits.FIELD_RANGES``; more primitive
        wrenches than ``wrench.MAX_WRENCH_COLUMNS`` (than ``reduction.MAX_REQUEST_COLUMNS``
        for the paper's methods).
    InvalidDocument
        An ``auto`` request's fields misused (``free_finger_count``); a soft or frictionless
        contact with ``search`` or ``potential`` (``problem.check_method_models``); fewer than
        ``MIN_CONTACTS`` contacts (``MIN_SOFT_CONTACTS`` with a soft one) or fewer than
        ``MIN_WRENCHES`` primitive wrenches in all (``check_contact_count``,
        ``check_wrench_count``: fewer than 7 frictionless contacts); ``contact_regions``
        false with objective ``robust`` or a slip_tolerance (``problem.check_regions_use``).

    """
    for name in ('friction_coefficient', 'cone_edges', 'time_budget_s', 'piece_gap',
                 'slip_tolerance', 'torsional_friction'):
        check_field(name, request[name])
    if request.get('work_budget') is not None:
        check_field('work_budget', request['work_budget'])
    m, count = request['cone_edges'], free_finger_count(request)
    models = request_models(request, count)
    check_method_models(request['method'], models)
    check_regions_use(request['contact_regions'], request['objective'], request['slip_tolerance'])
    check_contact_count(models, len(request.get('fixed_contacts', [])))
    check_wrench_count(models, m)
    columns = int(sum(column_counts(models, m)))
    if columns > MAX_WRENCH_COLUMNS:
        raise InvalidParameter(f'{columns} primitive wrenches (contacts x their columns: '
                               f'cone_edges, twice that for soft contacts, 1 for frictionless '
                               f'ones) exceed {MAX_WRENCH_COLUMNS}')
    if request.get('method') in ('search', 'potential') and columns > MAX_REQUEST_COLUMNS:
        raise InvalidParameter(f"method {request['method']!r} (the paper's reduction) handles at "
                               f'most {MAX_REQUEST_COLUMNS} primitive wrenches, got {columns}; '
                               "use method 'default'")
    return count


def contact_model_of(entry, request):
    """
    Return the ``ContactModel`` of a contact entry: its own fields, else the request's defaults.

    ``contact_model`` and ``torsional_friction`` (or ``patch_radius``) of a ``fixed_contacts``
    entry or of a ``free_faces`` selector object override the request's; ``{}`` (or a face
    index) gives the request's default.
    """
    if not isinstance(entry, dict):  # a free face by its index: the request's default
        entry = {}
    return ContactModel(entry.get('contact_model', request['contact_model']),
                        torsional_friction_of(entry, request))


def torsional_friction_of(entry, request):
    """
    Return a contact's torsional friction: its own, from its ``patch_radius``, or the request's.

    The order: the entry's ``torsional_friction``, the entry's ``patch_radius``, the request's
    ``patch_radius``, the request's ``torsional_friction`` (which may be a default: a request
    document that gives both is refused by ``check_torsion_fields``). A patch radius a gives
    ``contact_model.patch_torsional_friction(mu, a)`` (Hertzian pressure, 3 pi mu a / 16).

    Raises
    ------
    InvalidDocument
        An entry with both ``torsional_friction`` and ``patch_radius``.
    InvalidParameter
        A ``patch_radius`` outside ``limits.FIELD_RANGES``.

    """
    check_torsion_fields(entry, 'a contact entry')
    if 'torsional_friction' in entry:
        return entry['torsional_friction']
    for source in (entry, request):
        if 'patch_radius' in source:
            radius = check_field('patch_radius', source['patch_radius'])
            return patch_torsional_friction(request['friction_coefficient'], radius)
    return request['torsional_friction']


def check_torsion_fields(fields, what):
    """Raise ``InvalidDocument`` when ``fields`` give both torsional_friction and patch_radius."""
    if 'torsional_friction' in fields and 'patch_radius' in fields:
        raise InvalidDocument(f'{what} gives both torsional_friction and patch_radius: give one '
                              '(patch_radius a means torsional_friction 3 pi mu a / 16)')


def request_models(request, count):
    """Return every contact's model: the fixed contacts', then ``count`` free fingers'."""
    fixed = [contact_model_of(entry, request) for entry in request.get('fixed_contacts', [])]
    return fixed + list(free_models(request, count))


def free_models(request, count):
    """
    Return each free finger's model: its ``free_faces`` entry's own, else the request's.

    With ``free_faces: "auto"``, ``count`` fingers with the request's default.
    """
    if is_auto(request):
        return (contact_model_of({}, request),) * count
    return tuple(contact_model_of(entry, request) for entry in request['free_faces'])


def check_contact_count(models, fixed):
    """
    Raise unless there are enough contacts for form-closure: 3, or 2 when one is soft.

    ``models`` every contact's (``request_models``), the first ``fixed`` of them fixed. Then
    their wrenches must be able to span R^6: the sum of ``wrench_span`` is at least 6 (a soft
    and a frictionless contact, or a point and two frictionless ones, never are).

    Raises
    ------
    InvalidDocument
        Fewer than ``MIN_CONTACTS`` contacts, ``MIN_SOFT_CONTACTS`` when one is soft (two point
        contacts cannot resist a torque about the line through them); spans summing to less
        than 6.

    """
    soft = any(model.name == SOFT for model in models)
    needed = MIN_SOFT_CONTACTS if soft else MIN_CONTACTS
    if len(models) < needed:
        raise InvalidDocument(f'{fixed} fixed contact(s) and {len(models) - fixed} free '
                              f'finger(s) make {len(models)} contact(s): form-closure needs at '
                              f'least {needed}, since two point contacts cannot resist a torque '
                              'about the line through them (two soft contacts can)')
    span = sum(wrench_span(model) for model in models)
    if span < WRENCH_DIMENSIONS:
        raise InvalidDocument(
            f"{len(models)} contact(s) ({', '.join(model.name for model in models)}) apply "
            f'wrenches spanning at most {span} of the {WRENCH_DIMENSIONS} dimensions of wrench '
            f'space (a point contact {POINT_SPAN}, a soft one with torsional friction '
            f'{SOFT_SPAN}, a frictionless one {FRICTIONLESS_SPAN}): no grasp of them can be '
            'form-closure')


def wrench_span(model):
    """
    Return the most dimensions the wrenches of one contact of ``model`` can span.

    A point contact's forces span 3 (its torques about the centre of mass are linear in them),
    a soft one's torsion about its normal adds 1 when its torsional friction is above 0 (with 0
    it applies a point contact's wrenches), a frictionless one pushes along one line. A bound
    for any mu: with mu = 0 every pyramid is the normal, which the proofs settle.
    """
    if model.name == FRICTIONLESS:
        return FRICTIONLESS_SPAN
    if model.name == SOFT and not model.idle_torsion:
        return SOFT_SPAN
    return POINT_SPAN


def check_wrench_count(models, m):
    """
    Raise unless the contacts have at least ``MIN_WRENCHES`` primitive wrenches in all.

    Raises
    ------
    InvalidDocument
        Fewer than 7 columns: no grasp of these contacts can be form-closure (7 frictionless
        contacts at least; the message gives the numbers).

    """
    columns = int(sum(column_counts(models, m)))
    if columns >= MIN_WRENCHES:
        return
    frictionless = sum(model.name == FRICTIONLESS for model in models)
    raise InvalidDocument(f'{len(models)} contact(s), {frictionless} of them frictionless, give '
                          f'{columns} primitive wrench(es): form-closure needs at least '
                          f'{MIN_WRENCHES} (a frictionless contact applies one wrench, so at '
                          f'least {MIN_WRENCHES} frictionless contacts)')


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
        ``approach_direction`` without ``approach_cone`` or the other way round.
    InvalidParameter
        ``free_fingers``, ``max_grasps`` or ``approach_cone`` outside ``limits.FIELD_RANGES``
        (up to 7 when every free finger is frictionless).

    """
    if not is_auto(request):
        given = [name for name in AUTO_FIELDS if name in request]
        if given:
            raise InvalidDocument(f'{", ".join(given)}: only with free_faces "auto"')
        return check_free_fingers(len(request['free_faces']), _frictionless_fingers(request))
    if 'free_fingers' not in request:
        raise InvalidDocument('free_faces "auto" needs free_fingers: how many free fingers the '
                              'planner places (1 to 4)')
    names = request['free_fingers']
    count = free_finger_range(_frictionless_fingers(request)).check(
        'free_fingers', len(names) if isinstance(names, list) else names)
    check_field('max_grasps', request.get('max_grasps', 1))
    if ('approach_direction' in request) != ('approach_cone' in request):
        raise InvalidDocument('approach_direction and approach_cone go together: the cone of '
                              'allowed inward face normals about the direction')
    if 'approach_cone' in request:
        check_field('approach_cone', request['approach_cone'])
    return count


def _frictionless_fingers(request):
    """Return whether every free finger is frictionless (their limit is 7, not 4)."""
    if is_auto(request):
        return request['contact_model'] == FRICTIONLESS
    return all(model.name == FRICTIONLESS for model in free_models(request, 0))


def load_request_object(request, mesh_loader, tol, timings):
    """Load the object, apply the centre-of-mass override; record ``load_s``."""
    start = time.perf_counter()
    obj = load_document_object(request, mesh_loader, tol)
    if 'center_of_mass' in request:
        obj = obj.with_center_of_mass(request['center_of_mass'])
    timings['load_s'] = time.perf_counter() - start
    return obj


def problem_from_request(request, obj, tol=DEFAULT_TOLERANCES, hand=None):
    """
    Turn a validated request (defaults filled in) and its object into a ``Problem``.

    ``hand`` is the request's ``HandSetup`` (``hand_request.hand_setup``), or None.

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
    return _problem(request, obj, fixed_contacts(obj, request, tol, hand),
                    free_faces(obj, request, tol), hand)


def fixed_contacts(obj, request, tol=DEFAULT_TOLERANCES, hand=None):
    """
    Return the ``Contact`` of every ``fixed_contacts`` entry, in request order.

    An entry with a ``finger`` and no ``position`` is that finger's pad at the hand's posture,
    projected onto the surface (``hand_request.finger_contact``); with both, the pad must touch
    the surface at the position (``check_finger_at``).
    """
    entries = request.get('fixed_contacts', [])
    nearest = _nearest_faces(obj, entries)
    contacts = []
    for i, entry in enumerate(entries):
        if 'position' in entry:
            contact = fixed_contact(obj, entry, i, tol, nearest.get(i))
            if 'finger' in entry:
                check_finger_at(obj, hand, entry['finger'], contact, i, tol)
        elif hand is None or 'finger' not in entry:
            raise InvalidDocument(f'fixed_contacts[{i}] needs a position, or a finger of the '
                                  "request's hand block")
        else:
            contact = finger_contact(obj, hand, entry['finger'], i, tol)
        contacts.append(replace(contact, model=contact_model_of(entry, request)))
    return tuple(contacts)


def check_finger_at(obj, hand, finger, contact, i, tol=DEFAULT_TOLERANCES):
    """
    Raise unless fixed contact i's ``finger`` touches the surface at its given position.

    Its pad at the hand's posture, projected onto the surface (``finger_contact``, which raises
    when the pad does not touch), must lie within ``tol.on_surface_distance * L`` of the
    contact: else the answer would name a finger that is elsewhere, and the penetration check
    would leave out a pad that is not at the contact.

    Raises
    ------
    InvalidDocument
        A finger without the request's hand block.
    ContactOffSurface
        The pad elsewhere on (or off) the surface.

    """
    if hand is None:
        raise InvalidDocument(f'fixed_contacts[{i}] names finger {finger!r}, but the request has '
                              'no hand block')
    touching = finger_contact(obj, hand, finger, i, tol)
    apart = float(np.linalg.norm(touching.position - contact.position))
    limit = tol.on_surface_distance * float(obj.characteristic_length)
    if apart > limit:
        raise ContactOffSurface(f'fixed_contacts[{i}]: finger {finger!r}\'s pad touches the '
                                f'surface at {np.round(touching.position, 9).tolist()} (face '
                                f'{touching.face}), {apart:.6g} mesh units from the given '
                                f'position (tolerance {limit:.6g})')


def _problem(request, obj, fixed, faces, hand=None):
    """Return the ``Problem``; each free finger's own model unless ``free_faces`` is auto."""
    models = () if is_auto(request) else free_models(request, len(faces))
    return Problem(obj=obj, fixed_contacts=fixed, free_faces=faces,
                   mu=request['friction_coefficient'], m=request['cone_edges'],
                   method=request['method'], objective=request['objective'],
                   time_budget_s=request['time_budget_s'], work_budget=request.get('work_budget'),
                   slip_tolerance=request['slip_tolerance'], options=request.get('options', {}),
                   request_id=request['request_id'], frame_id=request.get('frame_id'),
                   contact_model=contact_model_of({}, request), hand=hand,
                   free_models=models, contact_regions=request['contact_regions'])


def auto_request(request, obj, tol=DEFAULT_TOLERANCES, hand=None):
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
        cone have been applied, or with a ``hand`` no allowed face that a free finger reaches;
        the errors of ``problem_from_request``.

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
    table, unreached, beyond = None, 0, 0
    if hand is not None:
        # the largest allowed faces only: a finger's reach of a face costs up to seconds
        allowed, beyond = tuple(sorted(allowed)[:MAX_REACH_FACES]), max(
            0, len(allowed) - MAX_REACH_FACES)
        table = reach_table(hand, [obj.faces[i] for i in allowed], hand.free_fingers)
        reached = reached_faces(table, allowed, hand.free_fingers)
        if not reached:
            raise InvalidParameter(_unreached_message(table, allowed, hand.free_fingers))
        allowed, unreached = reached, len(allowed) - len(reached)
    candidates, left_out = candidate_faces(allowed, count)
    left_out += beyond
    template = _problem(request, obj, fixed_contacts(obj, request, tol, hand),
                        (obj.faces[candidates[0]],) * count, hand)
    return FaceChoiceRequest(template, candidates, count, request.get('max_grasps', 1), left_out,
                             table, unreached)


def _unreached_message(table, allowed, fingers):
    """Say that no free finger reaches any allowed face, with the best reach of each finger."""
    best = {f: max(allowed, key=lambda i: table[(i, f)].fraction) for f in fingers}
    return ('no allowed face is reached by a free finger ' + ', '.join(fingers)
            + ' (the largest reach of each: '
            + '; '.join(f'{f!r} {100.0 * table[(best[f], f)].fraction:.1f} % of face {best[f]}'
                        for f in fingers) + ')')


def free_faces(obj, request, tol=DEFAULT_TOLERANCES):
    """Return the PlanarFace of every ``free_faces`` entry (index or {normal, point} selector)."""
    faces = []
    for i, entry in enumerate(request['free_faces']):
        if isinstance(entry, dict) and 'face' in entry:  # {"face": index, "finger": name}
            entry = entry['face']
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
        if 'face' not in entry and position.shape == (3,) and all_finite(position):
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
