"""
formclosure_core: 3-D frictional form-closure grasps of polyhedral objects.

Pure Python (numpy, scipy, trimesh, jsonschema); no ROS import anywhere below this package.
The document API: ``check(document) -> dict`` (is this grasp form-closure?) and
``plan(document) -> dict`` (find contacts on the free faces); the documents are in
``msg_schemas/``.
"""

from formclosure_core.api import check, list_faces


def plan(document, **options):
    """Plan a grasp: a ``grasp_request`` document in, a ``grasp_result`` document out."""
    from formclosure_core.planning import plan as _plan
    return _plan(document, **options)


__all__ = ['check', 'list_faces', 'plan']
