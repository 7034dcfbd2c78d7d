"""
The public document API: ``check`` (is this grasp form-closure?) and ``list_faces`` (a mesh's
planar faces).

Both take and return plain dicts, the same documents the command line prints and the ROS node
carries (``msg_schemas/``). Bad input is answered with an error document
``{"error": {"code": ..., "message": ...}}``, never an exception; see ``errors`` for the codes.
Positions are in the object frame in mesh units (after ``mesh_scale``); ``normal`` is the OUTWARD
surface normal, ``inward_normal`` the direction a fingertip pushes.
"""

import logging
import time

import numpy as np

from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.contact_model import column_counts
from formclosure_core.closure.wrench import MAX_WRENCH_COLUMNS, model_wrench_matrix
from formclosure_core.documents import schemas
from formclosure_core.documents.objects import load_document_object
from formclosure_core.documents.request_problem import check_torsion_fields
from formclosure_core.documents.request_problem import torsional_friction_of
from formclosure_core.errors import ContactOffSurface, FormClosureError, InvalidParameter
from formclosure_core.geometry.pieces import DEFAULT_PIECE_GAP
from formclosure_core.limits import check_field
from formclosure_core.problem import ContactModel, POINT, unit_vector
from formclosure_core.tolerances import DEFAULT_TOLERANCES

LOGGER = logging.getLogger(__name__)


def error_document(exc, request_id=None):
    """Return the error document of an exception (``internal_error`` unless FormClosureError)."""
    if isinstance(exc, FormClosureError):
        code, message = exc.code, exc.message
    else:
        code, message = 'internal_error', f'{type(exc).__name__}: {exc}'
    document = {'error': {'code': code, 'message': message}}
    if request_id is not None:
        document['request_id'] = str(request_id)
    return document


def _answer(function, document):
    """Run ``function(document)``; turn any exception into an error document."""
    request_id = document.get('request_id') if isinstance(document, dict) else None
    try:
        return function(document)
    except FormClosureError as exc:
        return error_document(exc, request_id)
    except Exception as exc:  # noqa: BLE001 - every request is answered, never a traceback
        LOGGER.exception('internal error')
        return error_document(exc, request_id)


def check(document, tol=DEFAULT_TOLERANCES):
    """
    Decide whether a given grasp is form-closure (document in, document out).

    Parameters
    ----------
    document : dict
        A ``check_request`` document (``msg_schemas/check_request.schema.json``).
    tol : Tolerances

    Returns
    -------
    dict
        A ``check_result`` document, or an error document.

    Examples
    --------
    >>> doc = {'center_of_mass': [0, 0, 0], 'friction_coefficient': 0.0, 'cone_edges': 3,
    ...        'contacts': [{'position': [1, 0, 0], 'normal': [1, 0, 0]},
    ...                     {'position': [-1, 0, 0], 'normal': [-1, 0, 0]}]}
    >>> check(doc)['form_closure']
    False

    """
    return _answer(lambda d: _check(d, tol), document)


def list_faces(mesh_path, mesh_scale=1.0, tol=DEFAULT_TOLERANCES, piece_gap=DEFAULT_PIECE_GAP,
               link=None):
    """Return the ``faces_result`` document of a mesh or URDF file, or an error document."""
    document = {'mesh_path': mesh_path, 'mesh_scale': mesh_scale, 'piece_gap': piece_gap}
    if link is not None:
        document['link'] = link
    return _answer(lambda d: _faces(d, tol), document)


def _faces(document, tol):
    check_field('piece_gap', document['piece_gap'])
    obj = load_document_object(document, tol=tol)
    return {
        **{k: document[k] for k in ('mesh_path', 'mesh_scale', 'piece_gap', 'link')
           if k in document},
        'watertight': bool(obj.watertight),
        'center_of_mass': obj.center_of_mass.tolist(),
        'characteristic_length': float(obj.characteristic_length),
        'warnings': list(obj.warnings),
        'faces': [_face_entry(face) for face in obj.faces],
    }


def _face_entry(face):
    return {
        'index': int(face.index),
        'normal': face.normal.tolist(),
        'area': float(face.area),
        'centroid': face.centroid.tolist(),
        'origin': face.origin.tolist(),
        'lambda1_axis': face.axes[0].tolist(),
        'lambda2_axis': face.axes[1].tolist(),
        'convex': bool(face.is_convex),
        'loops': [loop.tolist() for loop in face.loops_3d],
    }


def _finite(values, what):
    array = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(array)):
        raise InvalidParameter(f'{what} must be finite numbers, got {values!r}')
    return array


def _check(document, tol):
    start = time.perf_counter()
    schemas.validate(document, 'check_request')
    mu = float(_finite(document.get('friction_coefficient', 0.5), 'friction_coefficient'))
    m = int(document.get('cone_edges', 8))
    positions = _finite([c['position'] for c in document['contacts']], 'contact positions')
    models = [_contact_model(c, document) for c in document['contacts']]
    columns = int(sum(column_counts(models, m)))
    if columns > MAX_WRENCH_COLUMNS:
        raise InvalidParameter(f'{len(positions)} contacts make {columns} primitive wrenches '
                               f'(cone_edges each, twice that for soft contacts, 1 for '
                               f'frictionless ones), more than {MAX_WRENCH_COLUMNS}')
    given = [c.get('normal') for c in document['contacts']]
    if 'mesh_path' in document:
        contacts, com, length, warnings = _contacts_on_mesh(document, positions, given, tol)
    else:
        contacts, com, length, warnings = _contacts_without_mesh(document, positions, given, tol)
    inward = np.array([-c['normal'] for c in contacts])
    tangents = np.array([c['tangent'] for c in contacts])
    W = model_wrench_matrix(positions, inward, mu, m, com, length, models, tangents)
    verdict = reference_closure(W, tol)
    from formclosure_core.closure.quality import centroid_index, epsilon_quality
    epsilon = epsilon_quality(W, verdict.dual) if verdict.form_closure else 0.0
    margin = verdict.margin if np.isfinite(verdict.margin) else None
    result = {
        'form_closure': bool(verdict.form_closure), 'lp_margin': margin, 'rank': verdict.rank,
        'epsilon': float(epsilon), 'u': float(centroid_index(positions, com)),
        'center_of_mass': com.tolist(), 'characteristic_length': float(length),
        'contacts': [_contact_entry(c, p, model)
                     for c, p, model in zip(contacts, positions, models)],
        'friction_coefficient': mu, 'cone_edges': m, 'warnings': warnings,
        'timings': {'total_s': time.perf_counter() - start},
    }
    if 'request_id' in document:
        result['request_id'] = document['request_id']
    return result


def _contact_model(entry, document):
    """Return a contact's ``ContactModel``: its own fields, else the document's, else point."""
    name = entry.get('contact_model', document.get('contact_model', POINT))
    check_torsion_fields(document, 'the document')
    request = {'torsional_friction': 0.0, **document,
               'friction_coefficient': document.get('friction_coefficient', 0.5)}
    return ContactModel(name, torsional_friction_of(entry, request))


def _contact_entry(contact, position, model):
    return {
        'position': position.tolist(), 'normal': contact['normal'].tolist(),
        'inward_normal': (0.0 - contact['normal']).tolist(), 'face': contact['face'],
        'distance_to_surface': contact['distance'], 'contact_model': model.name,
        'torsional_friction': model.torsional_friction,
    }


def _contacts_on_mesh(document, positions, given, tol):
    obj = load_document_object(document, tol=tol)
    if document.get('center_of_mass') is not None:
        obj = obj.with_center_of_mass(_finite(document['center_of_mass'], 'center_of_mass'))
    length = obj.characteristic_length
    _, distance, face_index = obj.closest_point(positions)
    contacts = []
    for i, (normal, dist, face_i) in enumerate(zip(given, distance, face_index)):
        if dist > tol.on_surface_distance * length:
            raise ContactOffSurface(
                f'contact {i} at {positions[i].tolist()} is {dist:.6g} from the surface '
                f'(tolerance {tol.on_surface_distance * length:.6g} mesh units)')
        face = obj.faces[int(face_i)]
        normal = obj.contact_normal(positions[i], face_i, normal, f'contact {i}')
        contacts.append({'normal': np.asarray(normal, dtype=float), 'face': int(face_i),
                         'distance': float(dist), 'tangent': face.axes[0]})
    return contacts, np.asarray(obj.center_of_mass, dtype=float), length, list(obj.warnings)


def _contacts_without_mesh(document, positions, given, tol):
    if 'center_of_mass' not in document or any(n is None for n in given):
        raise InvalidParameter('without mesh_path, center_of_mass and every contact normal '
                               'are required')
    com = _finite(document['center_of_mass'], 'center_of_mass')
    from formclosure_core.closure.friction import tangent_basis
    contacts = []
    for i, normal in enumerate(given):
        n = unit_vector(normal, f'contact {i} normal', tol)
        t1, _ = tangent_basis(-n)
        contacts.append({'normal': n, 'face': None, 'distance': None, 'tangent': t1})
    length = float(np.max(np.linalg.norm(positions - com, axis=1)))
    warnings = ['no mesh: L is the largest contact distance from the centre of mass']
    return contacts, com, (length if length > tol.zero else 1.0), warnings
