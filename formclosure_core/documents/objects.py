"""
The object a document names: how ``mesh_path`` and its companion fields become an ObjectModel.

Fields (``grasp_request`` and ``check_request``): ``mesh_path`` (a mesh or URDF file),
``mesh_scale``, ``piece_gap``, ``require_connected`` and ``link``, with the schemas' defaults.
The Python API loads through a process-wide cache (``mesh_cache.shared_loader``); the ROS node
passes its own, confined one.
"""

from formclosure_core.geometry.mesh_cache import shared_loader
from formclosure_core.geometry.pieces import DEFAULT_PIECE_GAP, PieceRules
from formclosure_core.limits import check_field
from formclosure_core.tolerances import DEFAULT_TOLERANCES


def load_options(document):
    """
    Return how a document's object file is loaded: ``(scale, {'rules': ..., 'link': ...})``.

    The arguments every mesh loader takes after the path (``mesh_cache.MeshCache.load``,
    ``object_model.load_object``). A ``mesh_scale`` outside ``limits.FIELD_RANGES`` (the CLI's
    ``--scale``, which no schema checks first) raises ``InvalidParameter``.
    """
    rules = PieceRules(piece_gap=float(document.get('piece_gap', DEFAULT_PIECE_GAP)),
                       require_connected=bool(document.get('require_connected', False)))
    scale = float(check_field('mesh_scale', document.get('mesh_scale', 1.0)))
    return scale, {'rules': rules, 'link': document.get('link')}


def load_document_object(document, mesh_loader=None, tol=DEFAULT_TOLERANCES):
    """
    Return the ObjectModel of ``document['mesh_path']``.

    Parameters
    ----------
    document : dict
        Validated; the fields of the module docstring.
    mesh_loader : callable, optional
        ``(path, scale, *, rules, link) -> ObjectModel``; default ``shared_loader(tol)``.
    tol : Tolerances

    Raises
    ------
    PathNotAllowed, MeshNotFound, MeshTooLarge, MeshError, InvalidParameter
        From the loader.

    """
    loader = shared_loader(tol) if mesh_loader is None else mesh_loader
    scale, options = load_options(document)
    return loader(document['mesh_path'], scale, **options)
