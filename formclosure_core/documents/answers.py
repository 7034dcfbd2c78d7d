"""
Answers to draw: a result document and the object it was planned on (``formclosure show``).

A document to draw is one of three kinds (``document_kind``):

- a ``grasp_result`` document (``status`` and ``contacts``): it does not name its object, so the
  caller gives the request it answers or a mesh (and scale);
- a ``grasp_request`` document (``mesh_path``): planned first (``plan.plan``);
- a line of a ``formclosure batch`` or ``generate`` output (``{key, index, source, result}``):
  its object comes from its ``source`` when no request or mesh is given: ``FILE:LINE`` of a
  JSON-lines file or a ``FILE.json`` of requests (batch), else the object's own path (generate,
  at ``mesh_scale`` 1 unless told otherwise).

Objects are loaded as ``plan`` loads them (``objects.load_document_object``, the process-wide
cache, relative paths against the current folder, the request's centre of mass). Before a
result is drawn on an object, its contacts must lie on that object's surface (within
``on_surface_distance * L``, the planner's own test), so that a result is never drawn on the
wrong object or at the wrong scale. A hand answer (``hand_joint_state``) whose request names its
hand's URDF also carries the hand, drawn at that joint state.
"""

from dataclasses import dataclass
import os
import sys
from typing import Optional

import numpy as np

from formclosure_core.documents import schemas
from formclosure_core.documents.hand_request import hand_of_request
from formclosure_core.documents.objects import load_document_object
from formclosure_core.documents.plan import plan
from formclosure_core.documents.schemas import parse_json
from formclosure_core.errors import FormClosureError, InvalidDocument
from formclosure_core.tolerances import DEFAULT_TOLERANCES

LINE_FIELDS = ('key', 'index', 'source', 'result')
LINES_SUFFIX = '.jsonl'


@dataclass(frozen=True)
class Answer:
    """
    A result and its object.

    Attributes
    ----------
    result : dict
        A valid ``grasp_result`` document.
    obj : ObjectModel
        The object it was planned on (its contacts checked to lie on it).
    name : str
        For titles: the request id, or the line's key.
    hand : (HandModel, (4, 4) base pose) or None
        The hand of a hand answer whose request is known and names its URDF
        (``hand_request.hand_of_request``): the scene draws it at ``hand_joint_state``.

    """

    result: dict
    obj: object
    name: str
    hand: Optional[tuple] = None


def read_document(path, line=None):
    """
    Return the JSON object in a file (``-``: standard input), or on its line ``line``.

    Lines count from 1, blank ones included, as in a batch output's ``FILE:LINE`` sources.

    Raises
    ------
    InvalidDocument
        A file that cannot be read, text that is not JSON, a value that is not an object, a
        line beyond the file or blank, several JSON lines without ``line``.

    """
    try:
        if path == '-':
            text = sys.stdin.read()
        else:
            with open(path, encoding='utf-8') as handle:
                text = handle.read()
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise InvalidDocument(f'cannot read {path}: {reason}') from None
    rows = text.splitlines()
    if line is not None:
        if not 1 <= line <= len(rows) or not rows[line - 1].strip():
            raise InvalidDocument(f'{path} has no JSON on line {line} (of {len(rows)})')
        text = rows[line - 1]
    elif sum(1 for row in rows if row.strip()) > 1 and str(path).endswith(LINES_SUFFIX):
        raise InvalidDocument(f'{path} holds several JSON lines: pick one (--line N)')
    document = parse_json(text)
    if not isinstance(document, dict):
        raise InvalidDocument(f'{path}: the document must be a JSON object')
    return document


def document_kind(document):
    """
    Return ``'line'``, ``'result'`` or ``'request'`` (see the module docstring).

    Raises
    ------
    InvalidDocument
        For anything else, with what was expected.

    Examples
    --------
    >>> document_kind({'key': 'a', 'index': 0, 'source': 'a.obj', 'result': {}})
    'line'

    """
    if isinstance(document, dict):
        if all(name in document for name in LINE_FIELDS):
            return 'line'
        if 'status' in document and 'contacts' in document:
            return 'result'
        if 'mesh_path' in document:
            return 'request'
        error = document.get('error')
        if isinstance(error, dict) and 'status' not in document:
            raise InvalidDocument(f"an error document ({error.get('code')}: "
                                  f"{error.get('message')}), not a result to draw")
    raise InvalidDocument('neither a grasp_result (status, contacts), a grasp_request '
                          '(mesh_path) nor a line of a batch or generate output (key, index, '
                          'source, result)')


def load_answer(document, *, request=None, mesh=None, scale=None, mesh_loader=None,
                tol=DEFAULT_TOLERANCES):
    """
    Return the ``Answer`` of a document to draw (planning a request first).

    Parameters
    ----------
    document : dict
        A result, a request or an output line (``document_kind``).
    request : dict, optional
        The request the result answers (its object, scale and centre of mass).
    mesh : str, optional
        The object's mesh or URDF file, instead of a request.
    scale : float, optional
        ``mesh_scale`` with ``mesh``, or for a generate line's object (default 1).
    mesh_loader : callable, optional
        As ``plan.plan``'s.
    tol : Tolerances

    Raises
    ------
    FormClosureError
        A document of no known kind, a malformed result, a request answered with an error
        (its code), an object that cannot be loaded or does not carry the contacts.

    """
    kind = document_kind(document)
    if kind == 'request':
        result = plan(document, mesh_loader=mesh_loader, tol=tol)
        if result['status'] == 'error':
            raise FormClosureError(result['error']['message'], code=result['error']['code'])
        request, name = document, result['request_id'] or 'request'
    elif kind == 'line':
        result, name = document['result'], str(document['key'])
        if not isinstance(result, dict):
            raise InvalidDocument('the line\'s "result" must be a grasp_result object')
    else:
        result, name = document, document.get('request_id') or 'result'
    schemas.validate(result, 'grasp_result')
    if mesh is not None:
        request = {'mesh_path': mesh, 'mesh_scale': 1.0 if scale is None else scale}
    elif request is None and kind == 'line':
        request = line_request(document, scale)
    elif request is None:
        raise InvalidDocument('a grasp_result does not name its object: give the request it '
                              'answers (--request REQUEST.json) or its mesh (--mesh MESH '
                              '[--scale S])')
    obj = object_of(request, mesh_loader, tol)
    check_contacts_on(result, obj, tol)
    hand = hand_of_request(request, mesh_loader) if result.get('hand_joint_state') else None
    return Answer(result, obj, name, hand)


def object_of(request, mesh_loader=None, tol=DEFAULT_TOLERANCES):
    """
    Return the ObjectModel of a request (or any document with ``mesh_path``), as ``plan`` would.

    Raises
    ------
    FormClosureError
        From validation and loading.

    """
    if not isinstance(request, dict) or not isinstance(request.get('mesh_path'), str):
        raise InvalidDocument('the request must be a JSON object with a "mesh_path"')
    obj = load_document_object(request, mesh_loader, tol)
    if 'center_of_mass' in request:  # as the planner does: L and the cone sizes follow it
        obj = obj.with_center_of_mass(request['center_of_mass'])
    return obj


def line_request(line, scale=None, base=None):
    """
    Return the request behind an output line, as far as its ``source`` tells (module docstring).

    Parameters
    ----------
    line : dict
        ``{key, index, source, result}``.
    scale : float, optional
        ``mesh_scale`` when the source is the object's path (generate).
    base : str, optional
        Folder that relative paths are taken against (default: the current folder).

    Raises
    ------
    InvalidDocument
        When a batch source's line cannot be read.

    """
    base = os.getcwd() if base is None else base
    source = str(line['source'])
    path, _, number = source.rpartition(':')
    if number.isdigit() and path.endswith(LINES_SUFFIX) and os.path.isfile(
            os.path.join(base, path)):
        return read_document(os.path.join(base, path), int(number))
    if source.endswith('.json') and os.path.isfile(os.path.join(base, source)):
        return read_document(os.path.join(base, source))
    request = {'mesh_path': os.path.join(base, source)}
    if scale is not None:
        request['mesh_scale'] = scale
    return request


def all_contacts(result):
    """Return every contact of a result: its own and those of its ``grasps``."""
    return list(result.get('contacts', [])) + [
        contact for grasp in result.get('grasps') or [] for contact in grasp['contacts']]


def check_contacts_on(result, obj, tol=DEFAULT_TOLERANCES):
    """
    Check that a result's contacts lie on the object's surface (``on_surface_distance * L``).

    Raises
    ------
    InvalidDocument
        Naming the farthest contact's distance: the result was planned on another object, or
        at another scale.

    """
    contacts = all_contacts(result)
    if not contacts:
        return
    positions = np.array([contact['position'] for contact in contacts], dtype=float)
    _, distance, _ = obj.closest_point(positions)
    limit = tol.on_surface_distance * obj.characteristic_length
    worst = int(np.argmax(distance))
    if distance[worst] > limit:
        raise InvalidDocument(
            f'the result\'s contacts do not lie on {obj.source}: a contact at '
            f'{np.round(positions[worst], 6).tolist()} is {distance[worst]:.3g} mesh units off '
            f'its surface (at most {limit:.3g}): give the object the result was planned on '
            '(--request, or --mesh and --scale)')
