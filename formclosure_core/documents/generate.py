"""
Grasps for whole objects: one ``free_faces: "auto"`` request per object (``formclosure generate``).

Input: mesh or URDF files, a number of free fingers k, a number of grasps G and optional request
fields shared by every object (``friction_coefficient``, ``time_budget_s``, ``exclude_faces``,
...; not ``mesh_path``, ``free_faces``, ``free_fingers``, ``max_grasps`` or ``request_id``, which
are set here). Each object is a ``batch.Item`` whose document is its grasp request: the path,
made absolute against the current folder (so every worker reads the same file), with
``free_faces: "auto"``, ``free_fingers: k``, ``max_grasps: G`` and the object's path as given
(normalized) as ``request_id``, ``key`` and ``source``; a path named twice is one item.

Output: ``batch.run_batch`` with ``generate_item`` as its task, so the engines, the output file,
``--resume`` and the progress bar are the batch's. One line per object::

    {"key": PATH, "index": ..., "source": PATH, "result": <a grasp_result document>}

whose result has the object's ranked ``grasps`` and its ``face_choice`` counts, or is its error
result (a missing file is ``mesh_not_found``, an object too small for k fingers from scratch
``invalid_request``, ...).

Pictures (``--views DIR``): each item then carries the folder, and the worker that planned the
object also draws its best grasp there (``views.write_answer_view``, the PNG of ``formclosure
show``), named by ``view_file_name``; the pictures are drawn in parallel, as the plans are. A
picture that cannot be drawn adds a warning to the object's result (not to an error result,
whose line says what went wrong already).
"""

from dataclasses import dataclass
import logging
import os
import re

from formclosure_core.documents.batch import Item, plan_item
from formclosure_core.errors import InvalidDocument

LOGGER = logging.getLogger(__name__)

# Request fields this module sets itself; the shared fields may not override them.
SET_HERE = ('request_id', 'mesh_path', 'free_faces', 'free_fingers', 'max_grasps')


def object_request(path, fingers, grasps, fields=None, base=None):
    """
    Return the ``free_faces: "auto"`` grasp request of one object.

    Parameters
    ----------
    path : str
        Mesh or URDF file; relative paths are taken against ``base``.
    fingers : int or list of str
        Free fingers k (1 to 4; checked by the planner), or with a ``hand`` in ``fields`` the
        names of the free fingers (``free_fingers``: only faces they reach are chosen).
    grasps : int
        ``max_grasps`` G.
    fields : dict, optional
        Further request fields, shared by every object.
    base : str, optional
        Folder for relative paths (default: the current folder).

    Raises
    ------
    InvalidDocument
        When ``fields`` is not an object or names a field of ``SET_HERE``.

    Examples
    --------
    >>> request = object_request('cube.obj', 3, 2, base='/meshes')
    >>> request['mesh_path'], request['free_faces'], request['max_grasps']
    ('/meshes/cube.obj', 'auto', 2)

    """
    fields = {} if fields is None else fields
    if not isinstance(fields, dict):
        raise InvalidDocument(f'the shared request fields must be a JSON object, got {fields!r}')
    clash = [name for name in SET_HERE if name in fields]
    if clash:
        raise InvalidDocument(f'{", ".join(clash)}: set by generate for every object, not in '
                              'the shared request fields')
    base = os.getcwd() if base is None else base
    return {**fields, 'request_id': os.path.normpath(path),
            'mesh_path': os.path.join(base, os.path.normpath(path)), 'free_faces': 'auto',
            'free_fingers': fingers, 'max_grasps': grasps}


@dataclass(frozen=True)
class ObjectItem(Item):
    """
    A ``batch.Item`` of one object, with the folder its picture goes to.

    Attributes
    ----------
    views : str or None
        Folder for the object's PNG (``--views``), or None for no picture.

    """

    views: str = None


def view_file_name(key):
    """
    Return the picture's file name of an object (its key, made one safe file name, + ``.png``).

    Examples
    --------
    >>> view_file_name('meshes/mugs/mug 1.obj')
    'meshes_mugs_mug_1.obj.png'

    """
    return re.sub(r'[^A-Za-z0-9._-]+', '_', key.replace(os.sep, '_')).strip('_.') + '.png'


def object_items(paths, fingers, grasps, fields=None, base=None, views=None):
    """
    Return one item (an ``ObjectItem``) per object, in the order given (repeated paths once).

    Parameters
    ----------
    paths : list of str
        Mesh or URDF files.
    fingers, grasps, fields, base
        See ``object_request``.
    views : str, optional
        Folder for each object's picture (see the module docstring).

    Raises
    ------
    InvalidDocument
        See ``object_request``.

    """
    items, seen = [], set()
    for path in paths:
        name = os.path.normpath(path)
        if name in seen:
            continue
        seen.add(name)
        items.append(ObjectItem(name, len(items), name,
                                object_request(path, fingers, grasps, fields, base),
                                views=views))
    return items


def generate_item(item):
    """
    Plan one object's grasps: the task function of ``formclosure generate`` (runs in a worker).

    Parameters
    ----------
    item : Item
        From ``object_items``: its document is the object's ``auto`` request.

    Returns
    -------
    dict
        A ``grasp_result`` document with ``grasps`` and ``face_choice``, or the object's error
        result; ``batch.run_batch`` puts it in the object's line. Never raises.

    """
    result = plan_item(item)
    if getattr(item, 'views', None) is not None:
        write_object_view(item, result)
    return result


def write_object_view(item, result):
    """
    Draw an object's best grasp into its item's ``views`` folder; a failure becomes a warning.

    An error result (e.g. an object that could not be loaded) whose picture fails gets no
    warning: its line says what went wrong already. An error result on an object that loads is
    drawn: the object alone, the error code in the title.
    """
    from formclosure_core.documents import answers, views  # the pictures, only when asked
    path = os.path.join(item.views, view_file_name(item.key))
    try:
        views.write_answer_view(result, answers.object_of(item.document), path, name=item.key)
    except Exception as exc:  # noqa: BLE001 - a picture never costs the object its line
        if result['status'] == 'error':
            return  # e.g. the object could not be loaded: its line says why
        LOGGER.debug('picture of %s not drawn', item.key, exc_info=True)
        result['warnings'].append(f'picture {path} not drawn: {type(exc).__name__}: {exc}')
