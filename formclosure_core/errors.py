"""
Errors raised by the core for bad input.

Every error has a stable machine-readable ``code`` (the word used in error documents) and a human
message. "Not form-closure" and solver trouble are never errors: they are result statuses.
"""


class FormClosureError(Exception):
    """Base of every error formclosure raises on purpose."""

    code = 'error'

    def __init__(self, message, code=None):
        super().__init__(message)
        if code is not None:
            self.code = code

    @property
    def message(self):
        """Return the human-readable message."""
        return str(self)


class InvalidDocument(FormClosureError, ValueError):
    """A request document is not valid JSON or violates its schema."""

    code = 'invalid_request'


class MeshError(FormClosureError, ValueError):
    """A mesh file is missing, unreadable, not a mesh, degenerate or not one rigid body."""

    code = 'mesh_error'


class MeshNotFound(MeshError, FileNotFoundError):
    """The mesh file does not exist."""

    code = 'mesh_not_found'


class PathNotAllowed(FormClosureError, PermissionError):
    """A mesh path resolves outside the allowed folders."""

    code = 'path_not_allowed'


class MeshTooLarge(MeshError):
    """A mesh file is larger than allowed (bytes or faces)."""

    code = 'mesh_too_large'


class ContactOffSurface(FormClosureError, ValueError):
    """A contact position lies farther from the mesh surface than the tolerance."""

    code = 'contact_off_surface'


class UnknownFace(FormClosureError, ValueError):
    """A face index does not exist, or a face selector matches no face."""

    code = 'unknown_face'


class AmbiguousFace(FormClosureError, ValueError):
    """A face selector matches more than one face equally well."""

    code = 'ambiguous_face'


class InvalidParameter(FormClosureError, ValueError):
    """A numeric parameter is out of range (mu < 0, cone_edges < 3, NaN, too many fingers)."""

    code = 'invalid_parameter'


class HandError(FormClosureError, ValueError):
    """A hand description is unusable: a malformed URDF, an unknown link, a finger without joints."""

    code = 'hand_error'
