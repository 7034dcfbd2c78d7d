"""
A bounded, thread-safe cache of object models, with path and size checks for untrusted requests.

Used by the ROS node, where mesh paths come from untrusted request documents. A path is resolved
(``os.path.realpath``: symlinks too) and must lie inside one of the allowed folders (also
resolved), so a symlink cannot escape them. File size is checked before reading, the triangle count
before the heavy work (union, faces). Entries are keyed by (real path, size, mtime_ns, scale):
editing a file invalidates its entry. Eviction is least recently used.
"""

from collections import OrderedDict
import os
import threading

from formclosure_core.errors import MeshNotFound, MeshTooLarge, PathNotAllowed
from formclosure_core.geometry.object_model import load_object
from formclosure_core.tolerances import DEFAULT_TOLERANCES


def _resolved_dirs(allowed_dirs):
    """Return the real paths of the allowed folders, or None when any folder is allowed."""
    if allowed_dirs is None:
        return None
    if isinstance(allowed_dirs, (str, bytes, os.PathLike)):
        allowed_dirs = [allowed_dirs]
    return tuple(os.path.realpath(os.fspath(d)) for d in allowed_dirs)


def _inside(path, folder):
    """Return whether real path ``path`` is ``folder`` itself or below it."""
    try:
        return os.path.commonpath([path, folder]) == folder
    except ValueError:  # different drives on Windows
        return False


def check_mesh_path(path, allowed_dirs=None, max_bytes=None):
    """
    Resolve a mesh path and check it against the allowed folders and the size limit.

    Parameters
    ----------
    path : str or os.PathLike
        Relative paths are taken against the current directory.
    allowed_dirs : sequence of str, optional
        Folders the real path must lie in (resolved too). None allows any folder.
    max_bytes : int, optional
        Largest file size allowed, in bytes.

    Returns
    -------
    str
        The real path (symlinks resolved).

    Raises
    ------
    PathNotAllowed
        The real path is outside every allowed folder (checked before existence, so that
        requests cannot probe for files outside them).
    MeshNotFound
        No such file.
    MeshTooLarge
        The file is larger than ``max_bytes``.

    """
    real = os.path.realpath(os.fspath(path))
    folders = _resolved_dirs(allowed_dirs)
    if folders is not None and not any(_inside(real, folder) for folder in folders):
        raise PathNotAllowed(f'mesh path {os.fspath(path)!r} resolves outside the allowed '
                             f'folders')
    if not os.path.isfile(real):
        raise MeshNotFound(f'mesh file not found: {os.fspath(path)!r}')
    size = os.path.getsize(real)
    if max_bytes is not None and size > max_bytes:
        raise MeshTooLarge(f'mesh file {os.fspath(path)!r} has {size} bytes, more than the '
                           f'allowed {max_bytes}')
    return real


class MeshCache:
    """
    Least-recently-used cache of ``ObjectModel`` s loaded from files.

    Parameters
    ----------
    max_entries : int
        Models kept, >= 1.
    allowed_dirs : sequence of str, optional
        See ``check_mesh_path``.
    max_bytes : int, optional
        See ``check_mesh_path``.
    max_faces : int, optional
        Largest triangle count of a file (``MeshTooLarge`` before the heavy work).
    tol : Tolerances
        Passed to ``object_model.load_object``.

    Examples
    --------
    >>> cache = MeshCache(max_entries=2, allowed_dirs=['examples'])
    >>> model = cache.load('examples/cube.obj')  # doctest: +SKIP
    >>> cache.load('examples/cube.obj') is model  # doctest: +SKIP
    True

    """

    def __init__(self, max_entries=16, allowed_dirs=None, max_bytes=None, max_faces=None,
                 tol=DEFAULT_TOLERANCES):
        if int(max_entries) < 1:
            raise ValueError(f'max_entries must be >= 1, got {max_entries!r}')
        self.max_entries = int(max_entries)
        self.allowed_dirs = _resolved_dirs(allowed_dirs)
        self.max_bytes = max_bytes
        self.max_faces = max_faces
        self.tol = tol
        self.hits = 0
        self.misses = 0
        self._entries = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self):
        with self._lock:
            return len(self._entries)

    def load(self, path, scale=1.0):
        """
        Return the object model of a mesh file, from the cache when the file is unchanged.

        Parameters
        ----------
        path : str or os.PathLike
        scale : float
            File units to mesh units (part of the key).

        Returns
        -------
        ObjectModel

        Raises
        ------
        PathNotAllowed, MeshNotFound, MeshTooLarge, MeshError, InvalidParameter
            See ``check_mesh_path`` and ``object_model.load_object``.

        """
        real = check_mesh_path(path, self.allowed_dirs, self.max_bytes)
        stat = os.stat(real)
        key = (real, stat.st_size, stat.st_mtime_ns, float(scale))
        with self._lock:
            model = self._entries.get(key)
            if model is not None:
                self._entries.move_to_end(key)
                self.hits += 1
                return model
            self.misses += 1
        # loaded outside the lock so that one slow mesh does not block other requests; two
        # threads missing on the same key both load it, and the second result replaces the first
        model = load_object(real, scale=scale, tol=self.tol, max_faces=self.max_faces)
        with self._lock:
            self._entries[key] = model
            self._entries.move_to_end(key)
            while len(self._entries) > self.max_entries:
                self._entries.popitem(last=False)
        return model

    def clear(self):
        """Drop every entry."""
        with self._lock:
            self._entries.clear()
